"""Layout generators, reproducible by seed.

- :func:`matrix`: no grains (the matrix-only bar, sigma0 of D_TRS).
- :func:`uniform`: the most even spread of one size (the paper's D1): a
  staggered lattice, adjacent rows shifted by half a pitch, the number of
  rows chosen to maximise the smallest centre-to-centre distance.
- :func:`random`: non-overlapping grains placed by random sequential
  addition (RSA) for a target concentration or count, with uniformly random
  rotations; a clear :class:`PackingError` when the target cannot be packed.
- :func:`rows`: aligned rows as in the paper's Fig. 11 (number of rows,
  vertical and horizontal pitch, edge distance).
- :func:`mixed`: several sizes by count (Table 6), RSA, largest first.
- :func:`from_csv`: explicit grains from a file.
- :func:`grit`: one exposed grain in a matrix block, for the single-grit shear test.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .errors import LayoutError, PackingError
from .geometry import hexagon_vertices, kdtree, polygon_gaps, surface_gaps
from .grain import Grain
from .layout import (
    DEFAULT_GRAIN_GAP_MM,
    DEFAULT_SURFACE_GAP_MM,
    MAX_GRAINS,
    MIN_GRAIN_SIZE_UM,
    RSA_JAMMING_FRACTION,
    Layout,
    concentration_to_area_fraction,
    grain_count_for_concentration,
)
from .specimen import Specimen


def _resolve_count(count, conc_pct, size_um, specimen, who: str) -> int:
    if (count is None) == (conc_pct is None):
        raise LayoutError(f"{who}: give exactly one of count and conc_pct (got count={count!r}, conc_pct={conc_pct!r})")
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise LayoutError(f"{who}: count = {count!r}: must be an integer >= 0")
        if count > MAX_GRAINS:
            raise LayoutError(f"{who}: count = {count}: allowed at most MAX_GRAINS = {MAX_GRAINS}")
        _check_area(int(count), size_um, specimen, who)
        return int(count)
    if not isinstance(conc_pct, (int, float)) or not math.isfinite(conc_pct) or conc_pct < 0:
        raise LayoutError(f"{who}: conc_pct = {conc_pct!r}: must be a number >= 0 (100 % = 25 vol %)")
    if concentration_to_area_fraction(conc_pct) >= 1.0:
        raise PackingError(f"{who}: conc_pct = {conc_pct}: means an area fraction >= 1; allowed < 400 %")
    n = grain_count_for_concentration(conc_pct, size_um, specimen)
    if n == 0 and conc_pct > 0:
        # a recipe that asks for diamond must not come back as a matrix bar labelled with its concentration
        one = 100.0 * 0.5 * math.sqrt(3.0) * (size_um * 1e-3) ** 2 / specimen.area_mm2 / 0.25
        raise LayoutError(f"{who}: conc_pct = {conc_pct:g} with size_um = {size_um:g} rounds to 0 grains in "
                          f"{specimen.length_mm:g} x {specimen.height_mm:g} mm; allowed conc_pct >= {one / 2:.3g} "
                          f"(half a grain), conc_pct = 0 or count")
    _check_area(n, size_um, specimen, who)
    return n


def _check_area(n: int, size_um: float, specimen: Specimen, who: str) -> None:
    """The grains' own area must fit the specimen (the area fraction below 1)."""
    frac = n * 0.5 * math.sqrt(3.0) * (size_um * 1e-3) ** 2 / specimen.area_mm2
    if frac >= 1.0:
        raise PackingError(f"{who}: {n} grains of {size_um:g} um cover an area fraction {frac:.3g} of the "
                           f"{specimen.length_mm:g} x {specimen.height_mm:g} mm specimen; allowed below 1 "
                           f"(fewer or smaller grains)")


def _check_rsa_room(sizes_um: list[float], specimen: Specimen, surface_gap_mm: float, grain_gap_mm: float,
                    who: str) -> None:
    """Refuse before trying a random packing that cannot succeed: the grains with half the grain gap around
    each, over the area their centres may reach, above RSA's jamming fraction."""
    if not sizes_um:
        return
    L, H = specimen.length_mm, specimen.height_mm
    room = max(L - 2 * surface_gap_mm, 0.0) * max(H - 2 * surface_gap_mm, 0.0)
    need = sum(0.5 * math.sqrt(3.0) * (s * 1e-3 + grain_gap_mm) ** 2 for s in sizes_um)
    frac = need / room if room > 0 else math.inf
    if frac > RSA_JAMMING_FRACTION:
        own = sum(0.5 * math.sqrt(3) * (s * 1e-3) ** 2 for s in sizes_um) / (L * H)
        raise PackingError(
            f"{who}: {len(sizes_um)} grains ({own:.3f} area fraction) with grain_gap_mm = {grain_gap_mm:g} need "
            f"{frac:.3f} of the room inside the surface gap; random sequential addition jams at "
            f"{RSA_JAMMING_FRACTION} (Feder 1980): allowed at most that. "
            f"Lower count/conc_pct or grain_gap_mm, or use uniform/rows")


def _check_size(size_um, who: str, specimen: Specimen | None = None) -> float:
    """A grain size (um across flats) in MIN_GRAIN_SIZE_UM .. what fits the specimen's height (or length)."""
    if isinstance(size_um, bool) or not isinstance(size_um, (int, float)) or not math.isfinite(size_um) or size_um <= 0:
        raise LayoutError(f"{who}: size_um = {size_um!r}: must be a number > 0 (across flats, um)")
    if size_um < MIN_GRAIN_SIZE_UM:
        raise LayoutError(f"{who}: size_um = {size_um:g}: allowed >= MIN_GRAIN_SIZE_UM = {MIN_GRAIN_SIZE_UM:g} um "
                          f"(smaller than any solver level resolves)")
    if specimen is not None and size_um * 1e-3 >= min(specimen.length_mm, specimen.height_mm):
        raise LayoutError(f"{who}: size_um = {size_um:g}: a grain wider than the {specimen.length_mm:g} x "
                          f"{specimen.height_mm:g} mm specimen; allowed below "
                          f"{min(specimen.length_mm, specimen.height_mm) * 1e3:g} um")
    return float(size_um)


def _check_angle(angle_deg, who: str) -> None:
    from .grain import MAX_ANGLE_DEG
    if angle_deg is None:
        return
    if isinstance(angle_deg, bool) or not isinstance(angle_deg, (int, float)) or not abs(angle_deg) <= MAX_ANGLE_DEG:
        raise LayoutError(f"{who}: angle_deg = {angle_deg!r}: allowed a number in -{MAX_ANGLE_DEG:g} .. "
                          f"{MAX_ANGLE_DEG:g} (a hexagon repeats every 60 deg)")


def matrix(specimen: Specimen | None = None, **layout_kw) -> Layout:
    """The matrix-only specimen."""
    return Layout(specimen=specimen or Specimen(), grains=(), **layout_kw)


# --------------------------------------------------------------------- uniform
def _staggered_centres(count: int, n_rows: int, specimen: Specimen) -> np.ndarray:
    """Row r holds count // n_rows grains (the first count % n_rows rows one more) at pitch L / m, shifted
    by -1/4 or +1/4 pitch on alternate rows; rows at (r + 1/2) h / n_rows. Row-major order, as arrays (a
    Python loop over rows made 1000 grains of 10 um take seconds over the ~600 row counts tried)."""
    rows = np.arange(n_rows)
    per_row = count // n_rows + (rows < count % n_rows)
    r = np.repeat(rows, per_row)
    m = per_row[r]
    i = np.arange(count) - np.repeat(np.cumsum(per_row) - per_row, per_row)
    shift = np.where(r % 2 == 0, -0.25, 0.25)
    x = (i + 0.5 + shift) * (specimen.length_mm / m)
    y = (r + 0.5) * (specimen.height_mm / n_rows)
    return np.column_stack((x, y))


def uniform(
    count: int | None = None,
    conc_pct: float | None = None,
    size_um: float = 550.0,
    angle_deg: float = 0.0,
    specimen: Specimen | None = None,
    surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM,
    grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM,
    **layout_kw,
) -> Layout:
    """Even spread: a staggered lattice with the number of rows that maximises the
    smallest nearest-neighbour distance among the lattices that fit."""
    specimen = specimen or Specimen()
    size_um = _check_size(size_um, "uniform", specimen)
    _check_angle(angle_deg, "uniform")
    n = _resolve_count(count, conc_pct, size_um, specimen, "uniform")
    if n == 0:
        return Layout(specimen, (), surface_gap_mm, grain_gap_mm, **layout_kw)
    best, best_nn = None, -1.0
    for n_rows in range(1, n + 1):
        if specimen.height_mm / n_rows < size_um * 1e-3:
            break
        centres = _staggered_centres(n, n_rows, specimen)
        nn = kdtree(centres).query(centres, k=2)[0][:, 1].min() if n > 1 else math.inf
        if nn <= best_nn:
            continue
        grains = tuple(Grain(float(x), float(y), size_um, angle_deg) for x, y in centres)
        try:
            layout = Layout(specimen, grains, surface_gap_mm, grain_gap_mm, **layout_kw)
        except LayoutError:
            continue
        best, best_nn = layout, nn
    if best is None:
        raise PackingError(
            f"uniform: {n} grains of {size_um:g} um do not fit a staggered lattice in "
            f"{specimen.length_mm} x {specimen.height_mm} mm with surface_gap_mm={surface_gap_mm}, "
            f"grain_gap_mm={grain_gap_mm}; lower count/conc_pct or use random"
        )
    return best


# ---------------------------------------------------------------------- random
def _rsa(
    sizes_um: list[float],
    rng: np.random.Generator,
    specimen: Specimen,
    surface_gap_mm: float,
    grain_gap_mm: float,
    angle_deg: float | None,
    max_attempts: int,
    who: str,
) -> tuple[Grain, ...]:
    """Random sequential addition, largest grains first."""
    order = sorted(range(len(sizes_um)), key=lambda i: -sizes_um[i])
    placed_xy = np.zeros((0, 2))
    placed_r = np.zeros(0)
    placed_v = np.zeros((0, 6, 2))
    placed: list[Grain] = []
    batch = 64
    L, H = specimen.length_mm, specimen.height_mm
    for k, idx in enumerate(order):
        size = sizes_um[idx]
        d = size * 1e-3
        R = d / math.sqrt(3.0)
        lo = d / 2.0 + surface_gap_mm  # inradius: the closest any rotation can be to a face
        if 2 * lo >= min(L, H):
            raise PackingError(f"{who}: a {size:g} um grain with surface_gap_mm={surface_gap_mm} does not fit "
                               f"in {L} x {H} mm")
        ok_grain = None
        tree = None                   # of the placed centres, built at the first batch that needs it
        for _ in range(max(1, max_attempts // batch)):
            xs = rng.uniform(lo, L - lo, batch)
            ys = rng.uniform(lo, H - lo, batch)
            ang = rng.uniform(0.0, 60.0, batch) if angle_deg is None else np.full(batch, float(angle_deg))
            cand_v = hexagon_vertices(xs, ys, np.full(batch, d), ang)
            valid = surface_gaps(cand_v, L, H) >= surface_gap_mm
            if placed_r.size and valid.any():
                # candidates near a placed grain, through a k-d tree of the placed centres (a dense candidate x
                # placed distance matrix made 1000 grains take seconds)
                if tree is None:
                    tree = kdtree(placed_xy)
                cand = np.flatnonzero(valid)
                near = tree.query_ball_point(np.column_stack((xs[cand], ys[cand])), R + placed_r.max() + grain_gap_mm)
                ci = np.repeat(cand, [len(n) for n in near])
                pj = np.fromiter((j for n in near for j in n), dtype=np.int64, count=len(ci))
                if ci.size:
                    dist = np.hypot(xs[ci] - placed_xy[pj, 0], ys[ci] - placed_xy[pj, 1])
                    close = dist < R + placed_r[pj] + grain_gap_mm
                    ci, pj = ci[close], pj[close]
                if ci.size:
                    gaps = polygon_gaps(cand_v[ci], placed_v[pj])
                    bad = ci[gaps < grain_gap_mm]
                    valid[bad] = False
            hits = np.flatnonzero(valid)
            if hits.size:
                h = int(hits[0])
                ok_grain = Grain(float(xs[h]), float(ys[h]), size, float(ang[h]))
                placed_xy = np.vstack((placed_xy, [[xs[h], ys[h]]]))
                placed_r = np.append(placed_r, R)
                placed_v = np.concatenate((placed_v, cand_v[h : h + 1]))
                break
        if ok_grain is None:
            frac = sum(math.sqrt(3) / 2 * (s * 1e-3) ** 2 for s in sizes_um) / specimen.area_mm2
            raise PackingError(
                f"{who}: placed {k} of {len(sizes_um)} grains ({frac * 400:.1f} % concentration asked, "
                f"area fraction {frac:.3f}); no room for a {size:g} um grain after {max_attempts} random tries. "
                f"Random sequential addition jams well below a full tiling: lower the count or conc_pct, "
                f"reduce grain_gap_mm (now {grain_gap_mm}), or use uniform/rows"
            )
        placed.append((idx, ok_grain))
    placed.sort(key=lambda t: t[0])
    return tuple(g for _, g in placed)


def random(
    count: int | None = None,
    conc_pct: float | None = None,
    size_um: float = 550.0,
    seed: int = 0,
    angle_deg: float | None = None,
    specimen: Specimen | None = None,
    surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM,
    grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM,
    max_attempts: int = 4096,
    **layout_kw,
) -> Layout:
    """Random non-overlapping grains of one size; rotations uniform in [0, 60) deg
    unless angle_deg fixes them."""
    specimen = specimen or Specimen()
    size_um = _check_size(size_um, "random", specimen)
    _check_angle(angle_deg, "random")
    n = _resolve_count(count, conc_pct, size_um, specimen, "random")
    _check_rsa_room([size_um] * n, specimen, surface_gap_mm, grain_gap_mm, "random")
    rng = np.random.default_rng(seed)
    grains = _rsa([size_um] * n, rng, specimen, surface_gap_mm, grain_gap_mm, angle_deg, max_attempts, "random")
    return Layout(specimen, grains, surface_gap_mm, grain_gap_mm, **layout_kw)


def mixed(
    counts: dict[float, int],
    seed: int = 0,
    angle_deg: float | None = None,
    specimen: Specimen | None = None,
    surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM,
    grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM,
    max_attempts: int = 4096,
    **layout_kw,
) -> Layout:
    """Several sizes by count, {size_um: count}, placed at random (largest first)."""
    specimen = specimen or Specimen()
    if not counts:
        raise LayoutError("mix: give at least one size_um=count pair, e.g. mix:550=29,380=31")
    _check_angle(angle_deg, "mix")
    sizes: list[float] = []
    for size, n in counts.items():
        _check_size(size, "mix", specimen)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise LayoutError(f"mix: count for {size:g} um = {n!r}: must be an integer >= 0")
        if len(sizes) + n > MAX_GRAINS:
            raise LayoutError(f"mix: {len(sizes) + n} grains in all; allowed at most MAX_GRAINS = {MAX_GRAINS}")
        sizes += [float(size)] * int(n)
    _check_rsa_room(sizes, specimen, surface_gap_mm, grain_gap_mm, "mix")
    rng = np.random.default_rng(seed)
    grains = _rsa(sizes, rng, specimen, surface_gap_mm, grain_gap_mm, angle_deg, max_attempts, "mix")
    return Layout(specimen, grains, surface_gap_mm, grain_gap_mm, **layout_kw)


# ------------------------------------------------------------------------ rows
def rows(
    n_rows: int,
    count: int | None = None,
    conc_pct: float | None = None,
    size_um: float = 550.0,
    v_pitch_mm: float | None = None,
    h_pitch_mm: float | None = None,
    edge_mm: float | None = None,
    angle_deg: float = 0.0,
    specimen: Specimen | None = None,
    surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM,
    grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM,
    **layout_kw,
) -> Layout:
    """Aligned rows (Fig. 11 of the paper).

    Rows sit at y = edge + r * v_pitch from the tensile face. Defaults centre
    the rows in the height: v_pitch = h / n_rows and edge = v_pitch / 2, which
    gives the paper's V = 2, 1.5, 1.2, 1 mm and L = 1, 0.75, 0.6, 0.5 mm for
    3..6 rows. Grains are shared out as evenly as possible (lower rows take the
    remainder); each row is centred on midspan at pitch h_pitch, by default
    length / grains-in-row (a periodic spread with half a pitch at each end).
    """
    specimen = specimen or Specimen()
    size_um = _check_size(size_um, "rows", specimen)
    _check_angle(angle_deg, "rows")
    if isinstance(n_rows, bool) or not isinstance(n_rows, (int, np.integer)) or n_rows < 1:
        raise LayoutError(f"rows: n_rows = {n_rows!r}: must be an integer >= 1")
    n = _resolve_count(count, conc_pct, size_um, specimen, "rows")
    H = specimen.height_mm
    if v_pitch_mm is not None and edge_mm is not None:
        pass
    elif v_pitch_mm is not None:
        edge_mm = (H - (n_rows - 1) * v_pitch_mm) / 2.0
    elif edge_mm is not None:
        v_pitch_mm = (H - 2.0 * edge_mm) / (n_rows - 1) if n_rows > 1 else 0.0
    else:
        v_pitch_mm = H / n_rows
        edge_mm = v_pitch_mm / 2.0
    for name, value in (("v_pitch_mm", v_pitch_mm), ("edge_mm", edge_mm)):
        if not math.isfinite(value) or value < 0:
            raise LayoutError(f"rows: {name} = {value!r}: must be >= 0 and let {n_rows} rows fit in h = {H} mm")
    if h_pitch_mm is not None and (not math.isfinite(h_pitch_mm) or h_pitch_mm <= 0):
        raise LayoutError(f"rows: h_pitch_mm = {h_pitch_mm!r}: must be > 0")
    per_row = [n // n_rows + (1 if r < n % n_rows else 0) for r in range(n_rows)]
    grains = []
    for r, m in enumerate(per_row):
        pitch = h_pitch_mm if h_pitch_mm is not None else specimen.length_mm / max(m, 1)
        y = edge_mm + r * v_pitch_mm
        for i in range(m):
            x = specimen.midspan_x_mm + (i - (m - 1) / 2.0) * pitch
            grains.append(Grain(float(x), float(y), size_um, angle_deg))
    return Layout(specimen, tuple(grains), surface_gap_mm, grain_gap_mm, **layout_kw)


# ------------------------------------------------------------------------- CSV
CSV_COLUMNS = ("x_mm", "y_mm", "size_um", "angle_deg")


def read_grains_csv(path: str | Path) -> tuple[Grain, ...]:
    """Grains from a CSV file with columns x_mm, y_mm, size_um, angle_deg.

    Lines starting with # are comments. Further numeric columns become
    per-grain properties (``Grain.props``).
    """
    path = Path(path)
    if not path.is_file():
        raise LayoutError(f"file: {str(path)!r} does not exist or is not a file")
    # a grain line is well under 200 bytes: a file far beyond MAX_GRAINS lines is refused unread
    limit = 200 * (MAX_GRAINS + 1) + 65536
    if path.stat().st_size > limit:
        raise LayoutError(f"file: {str(path)!r} is {path.stat().st_size:,} bytes; a grains CSV of at most "
                          f"MAX_GRAINS = {MAX_GRAINS} grains is allowed up to {limit:,} bytes")
    raw = path.read_bytes()
    if b"\0" in raw:
        raise LayoutError(f"file: {str(path)!r} is not a text CSV (it holds NUL bytes: a binary file?); expected "
                          f"columns {', '.join(CSV_COLUMNS)}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LayoutError(f"file: {str(path)!r} is not UTF-8 text (byte {exc.start}: "
                          f"{raw[exc.start:exc.start + 1]!r}); "
                          f"expected a CSV with columns {', '.join(CSV_COLUMNS)}") from None
    lines = [(no, line) for no, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise LayoutError(f"{path}: no header line; expected columns {', '.join(CSV_COLUMNS)}")
    if len(lines) - 1 > MAX_GRAINS:
        raise LayoutError(f"{path}: {len(lines) - 1} grain rows; allowed at most MAX_GRAINS = {MAX_GRAINS}")
    reader = csv.reader([line for _, line in lines])
    header = [h.strip() for h in next(reader)]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise LayoutError(f"{path} line {lines[0][0]}: column(s) {twice} given more than once; each column once")
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise LayoutError(f"{path} line {lines[0][0]}: missing column(s) {missing}; expected {list(CSV_COLUMNS)}"
                          f" (extra numeric columns become grain properties)")
    grains = []
    for (no, _), row in zip(lines[1:], reader):
        if len(row) != len(header):
            raise LayoutError(f"{path} line {no}: {len(row)} fields, the header has {len(header)}")
        values = {}
        for col, text in zip(header, row):
            try:
                values[col] = float(text)
            except ValueError:
                raise LayoutError(f"{path} line {no}, column {col!r}: {text.strip()!r} is not a number") from None
        props = {k: v for k, v in values.items() if k not in CSV_COLUMNS}
        try:
            grains.append(Grain(values["x_mm"], values["y_mm"], values["size_um"], values["angle_deg"], props))
        except LayoutError as exc:
            raise LayoutError(f"{path} line {no}: {exc}") from None
    return tuple(grains)


def write_grains_csv(layout: Layout, path: str | Path) -> Path:
    """Write a layout's grains in the format :func:`read_grains_csv` reads."""
    path = Path(path)
    prop_keys = sorted({k for g in layout.grains for k in g.props})
    with path.open("w", newline="") as fh:
        fh.write(f"# dtrs grains; specimen {layout.specimen.length_mm} x {layout.specimen.height_mm} mm\n")
        w = csv.writer(fh)
        w.writerow(list(CSV_COLUMNS) + prop_keys)
        for g in layout.grains:
            w.writerow([repr(g.x_mm), repr(g.y_mm), repr(g.size_um), repr(g.angle_deg)]
                       + [repr(g.props.get(k, float("nan"))) for k in prop_keys])
    return path


def from_csv(path: str | Path, specimen: Specimen | None = None,
             surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM, grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM,
             **layout_kw) -> Layout:
    return Layout(specimen or Specimen(), read_grains_csv(path), surface_gap_mm, grain_gap_mm, **layout_kw)


# ------------------------------------------------------------------------ grit
#: matrix block of the single-grit shear model (mm); the span and pins of a
#: Specimen are not used by that test.
GRIT_BLOCK = dict(length_mm=4.0, height_mm=2.0, span_mm=3.0, pin_radius_mm=0.5)


#: orientations of the grit-shear orientation set (deg). A hexagon repeats
#: every 60 deg, and the shear load comes from one side, so +a and -a differ:
#: six angles cover one period evenly.
GRIT_ANGLES_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)


def grit(h_um: float, size_um: float = 550.0, angle_deg: float = 0.0, **layout_kw) -> Layout:
    """One grain at the middle of the top face of a matrix block, exposed h_um.

    Exposure H is the height of the grain's highest point above the bond
    level (the block's top face), whatever the orientation: the centre sits
    at bond level + H - (top of the rotated hexagon above its centre). At
    angle 0 two flats are horizontal and the top is d/2 above the centre; at
    30 deg a vertex points up, d/sqrt(3) above it. The out-of-plane thickness
    used to turn the 2D line force into a 3D force is the grain's own width
    d (a grain as thick as it is wide); a modelling choice, documented in
    docs/user-guide.md.
    """
    size_um = _check_size(size_um, "grit")
    _check_angle(angle_deg, "grit")
    probe = Grain(0.0, 0.0, size_um, angle_deg)
    top_um = float(probe.vertices_mm()[:, 1].max()) * 1e3
    bottom_um = -float(probe.vertices_mm()[:, 1].min()) * 1e3
    if not isinstance(h_um, (int, float)) or not (0 < h_um < top_um + bottom_um):
        raise LayoutError(f"grit: h_um = {h_um!r}: must be > 0 and below the grain's height "
                          f"{top_um + bottom_um:.1f} um at angle_deg = {angle_deg:g}")
    spec = Specimen(thickness_mm=size_um * 1e-3, **GRIT_BLOCK)
    y = spec.height_mm + (h_um - top_um) * 1e-3
    # the embedded part must sit inside the block, clear of its sides and bottom: a grain wider than the block
    # or buried deeper than it is no single-grit test (the property test found size_um=5999 accepted)
    lo = probe.vertices_mm() + np.array([spec.midspan_x_mm, y])
    if lo[:, 1].min() < DEFAULT_SURFACE_GAP_MM or lo[:, 0].min() < DEFAULT_SURFACE_GAP_MM \
            or lo[:, 0].max() > spec.length_mm - DEFAULT_SURFACE_GAP_MM:
        raise LayoutError(f"grit: size_um = {size_um:g} with h_um = {h_um:g}: the grain reaches "
                          f"{(spec.height_mm - lo[:, 1].min()) * 1e3:.0f} um deep and {np.ptp(lo[:, 0]) * 1e3:.0f} um "
                          f"wide; allowed inside the {spec.length_mm:g} x {spec.height_mm:g} mm block, "
                          f"{DEFAULT_SURFACE_GAP_MM:g} mm from its sides and bottom")
    g = Grain(spec.midspan_x_mm, y, size_um, angle_deg)
    return Layout(spec, (g,), allow_surface_cut=True, **layout_kw)


def grit_orientations(h_um: float, size_um: float = 550.0,
                      angles_deg: tuple[float, ...] = GRIT_ANGLES_DEG, **layout_kw) -> tuple[Layout, ...]:
    """The grit layout at each orientation of ``angles_deg``, same exposure H.

    Real grits are 3D and lie at random orientations; a 2D hexagon's
    critical force depends strongly on whether its widest section sits
    below the bond level (undercut) or above it. Calibrating and verifying
    on the mean over one period of orientations removes that arbitrary
    choice (docs/user-guide.md has the measured spread).
    """
    if not angles_deg:
        raise LayoutError("grit_orientations: angles_deg is empty: give at least one angle")
    return tuple(grit(h_um, size_um, float(a), **layout_kw) for a in angles_deg)
