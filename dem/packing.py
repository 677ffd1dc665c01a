"""Dense polydisperse disc packing of a rectangle, reproducible by seed.

Two generators (:data:`METHODS`); a level's parameter block selects one (``levels.<level>.packing``,
:func:`dem.params.packing_method`; absent: ``"poisson"``, so the files and goldens made before the choice
existed read as they did).

``"poisson"`` (a geometric variant of the PFC radius-expansion method, Potyondy & Cundall 2004 Sec. 3.1):
draw ``n`` centres uniformly in the box and radii uniformly in [r_min, r_max] (r_max / r_min =
``radius_ratio``), with ``n`` chosen so that the discs' expected total area is ``solid_fraction`` of the box;
then remove the overlaps by Gauss-Seidel sweeps that push every overlapping pair apart along its centre line
(half the overlap each, applied at once) and push discs back inside the box, until the largest overlap is
below ``overlap_tol * r_min``. The uniform draw's empty regions survive the overlap removal as loose
clusters: on the coarse matrix bar, 1 mm windows on the tension side up to 49 % porosity, and the bar's TRS
follows the loosest of them (docs/validation-dem.md, Where the weak bars break).

``"stratified"`` (:func:`_pack_stratified`): the same overlap removal from a start without those voids and
without a random total area: the radii are one draw per quantile stratum of the same uniform distribution
(a Latin-hypercube draw, in random order), scaled so that their total area is exactly ``solid_fraction`` of
the box (a uniform draw moves the coarse bar's porosity over 0.177-0.186 between seeds 0-7, and its TRS with
it), and the centres are one per cell of a grid of about square cells, uniform inside the cell (a jittered
grid), with the grid's spare cells spread evenly along the rows. On the coarse bar's seeds 0-7 its loosest
tension-side 1 mm window reads 0.24-0.30 porosity (bench/dem_packing_voids.py, method ``library``); the bar's
TRS still scatters by about 16 % between packings (docs/validation-dem.md, Packing generators and bond laws).

No forces are involved, so either result is a pure function of its arguments. Measured porosity and
coordination numbers: :func:`packing_stats` (each record's ``extra["model"]``).

Lengths in m inside (the module is SI like the solver); `*_mm` at the edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

# Resolution levels: mean disc radius, radius ratio, and the Gauss-Seidel sweeps allowed before the solid
# fraction steps down. r_mean 0.1 mm at coarse gives about 30 discs through the 6 mm height. The sweeps
# needed grow with the number of discs: the 30 x 6 mm bar converged at 0.82 in 5,703 sweeps at coarse
# (4,604 discs) and 7,036 at default (18,415), but not in 8,000 at fine (73,660 discs; the largest overlap
# still 0.040 r_min, falling ~25 % per 2,000 sweeps), which then stepped down to a looser 0.81 (porosity
# 0.190 against 0.181, coordination 4.23 against 4.32): a softer bar, not a finer one (docs/model-dem.md,
# Packing). Hence 40,000 at fine. At coarse the bar's seeds 1 and 2 need 22,518 and 11,581 sweeps (seed 0:
# 5,703) and several grit boxes more than 8,000 too, so the multi-packing fit (dtrs calibrate dem --packings 3)
# runs on 40,000 there as well, and so does default.
DEFAULT_MAX_SWEEPS = 8000
RESOLUTIONS = {
    "coarse": dict(mean_radius_mm=0.10, radius_ratio=1.66, max_sweeps=40000),
    "default": dict(mean_radius_mm=0.05, radius_ratio=1.66, max_sweeps=40000),
    "fine": dict(mean_radius_mm=0.025, radius_ratio=1.66, max_sweeps=40000),
}
SOLID_FRACTION = 0.82    # disc area / box area (2D random close packing is about 0.84)
OVERLAP_TOL = 1e-2       # largest overlap left, as a fraction of r_min (bonds take d0 as reference, so no locked-in force)
#: packing generators (module docstring); the first is the one a level without a ``packing`` field gets
METHODS = ("poisson", "stratified")
DEFAULT_METHOD = METHODS[0]


def check_method(method) -> str:
    if method not in METHODS:
        raise ValueError(f"packing = {method!r}: allowed {list(METHODS)}")
    return method


def check_resolution(resolution) -> dict:
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution = {resolution!r}: allowed {list(RESOLUTIONS)}")
    return RESOLUTIONS[resolution]


@dataclass
class Packing:
    """Disc centres (n, 2) and radii (n,) in m, inside the box [0, width] x [0, height]."""

    x: np.ndarray
    r: np.ndarray
    width: float
    height: float
    seed: int
    iterations: int
    max_overlap: float


@njit(cache=True)
def _relax(x, r, width, height, cell, max_iter, tol):
    """Gauss-Seidel overlap removal on a cell grid; returns (iterations, largest overlap)."""
    n = r.shape[0]
    nx = max(1, int(width / cell))
    ny = max(1, int(height / cell))
    head = np.empty(nx * ny, np.int64)
    nxt = np.empty(n, np.int64)
    disp = np.zeros((n, 2))
    worst = 0.0
    it = 0
    for it in range(max_iter):
        head[:] = -1
        for i in range(n):
            cx = min(nx - 1, max(0, int(x[i, 0] / cell)))
            cy = min(ny - 1, max(0, int(x[i, 1] / cell)))
            c = cy * nx + cx
            nxt[i] = head[c]
            head[c] = i
        disp[:] = 0.0
        worst = 0.0
        for i in range(n):
            cx = min(nx - 1, max(0, int(x[i, 0] / cell)))
            cy = min(ny - 1, max(0, int(x[i, 1] / cell)))
            for oy in range(-1, 2):
                yy = cy + oy
                if yy < 0 or yy >= ny:
                    continue
                for ox in range(-1, 2):
                    xx = cx + ox
                    if xx < 0 or xx >= nx:
                        continue
                    j = head[yy * nx + xx]
                    while j >= 0:
                        if j > i:
                            dx = x[j, 0] - x[i, 0]
                            dy = x[j, 1] - x[i, 1]
                            d = math.sqrt(dx * dx + dy * dy)
                            ov = r[i] + r[j] - d
                            if ov > 0.0:
                                if ov > worst:
                                    worst = ov
                                if d < 1e-15:
                                    dx, dy, d = 1.0, 0.0, 1.0
                                s = 0.5 * ov / d
                                x[i, 0] -= s * dx
                                x[i, 1] -= s * dy
                                x[j, 0] += s * dx
                                x[j, 1] += s * dy
                        j = nxt[j]
            # the box: a disc must lie inside
            for k in range(2):
                lo = r[i] - x[i, k]
                if lo > 0.0:
                    disp[i, k] += lo
                    worst = max(worst, lo)
                hi = x[i, k] + r[i] - (width if k == 0 else height)
                if hi > 0.0:
                    disp[i, k] -= hi
                    worst = max(worst, hi)
        if worst < tol:
            break
        for i in range(n):
            x[i, 0] += disp[i, 0]
            x[i, 1] += disp[i, 1]
    return it + 1, worst


def pack_box(width_m: float, height_m: float, mean_radius_m: float, radius_ratio: float, seed: int,
             solid_fraction: float = SOLID_FRACTION, max_iter: int = DEFAULT_MAX_SWEEPS,
             method: str = DEFAULT_METHOD) -> Packing:
    """Pack the box [0, width] x [0, height] (m) with discs of the given mean radius (m) by ``method``
    (:data:`METHODS`, module docstring)."""
    if not (radius_ratio >= 1.0):
        raise ValueError(f"radius_ratio = {radius_ratio!r}: allowed >= 1")
    once = {"poisson": _pack_once, "stratified": _pack_stratified}[check_method(method)]
    # small boxes jam earlier (wall effect): step the fraction down until the overlaps go (large boxes need
    # more sweeps, max_iter, before they converge; RESOLUTIONS)
    for attempt in range(10):
        try:
            return once(width_m, height_m, mean_radius_m, radius_ratio, seed, solid_fraction - 0.01 * attempt,
                        max_iter)
        except ValueError:
            if attempt == 9:
                raise


def _pack_once(width_m, height_m, mean_radius_m, radius_ratio, seed, solid_fraction, max_iter) -> Packing:
    rng = np.random.default_rng(seed)
    r_min = 2.0 * mean_radius_m / (1.0 + radius_ratio)
    r_max = r_min * radius_ratio
    # E[r^2] of the uniform distribution on [r_min, r_max]
    mean_r2 = (r_max**3 - r_min**3) / (3.0 * (r_max - r_min)) if r_max > r_min else r_min**2
    n = int(round(solid_fraction * width_m * height_m / (math.pi * mean_r2)))
    r = rng.uniform(r_min, r_max, n)
    x = np.column_stack((rng.uniform(0.0, width_m, n), rng.uniform(0.0, height_m, n)))
    iters, worst = _relax(x, r, width_m, height_m, 2.0 * r_max, max_iter, OVERLAP_TOL * r_min)
    if worst >= OVERLAP_TOL * r_min:
        raise ValueError(f"packing did not converge: largest overlap {worst / r_min:.3g} r_min after {iters} iterations")
    return Packing(x=x, r=r, width=width_m, height=height_m, seed=seed, iterations=int(iters), max_overlap=float(worst))


def _pack_stratified(width_m, height_m, mean_radius_m, radius_ratio, seed, solid_fraction, max_iter) -> Packing:
    """The ``"stratified"`` generator (module docstring): stratified radii of exact total area, centres on a
    jittered grid, then :func:`_relax` as for ``"poisson"``."""
    rng = np.random.default_rng(seed)
    r_min = 2.0 * mean_radius_m / (1.0 + radius_ratio)
    r_max = r_min * radius_ratio
    mean_r2 = (r_max**3 - r_min**3) / (3.0 * (r_max - r_min)) if r_max > r_min else r_min**2
    area = solid_fraction * width_m * height_m
    n = int(round(area / (math.pi * mean_r2)))
    # one radius per quantile stratum of U(r_min, r_max), in random order, then the exact total area
    r = r_min + (r_max - r_min) * (np.arange(n) + rng.uniform(0.0, 1.0, n)) / n
    r = rng.permutation(r)
    r *= math.sqrt(area / float(np.sum(np.pi * r**2)))
    # a grid of about square cells with at least n cells; the spare ones spread evenly over the rows, each
    # row's at random columns, so that no row and no region is short of discs
    ny = max(1, int(round(math.sqrt(n * height_m / width_m))))
    nx = int(math.ceil(n / ny))
    spare = nx * ny - n
    per_row = np.full(ny, spare // ny)
    per_row[rng.permutation(ny)[: spare % ny]] += 1
    cx, cy = [], []
    for row in range(ny):
        cols = np.sort(rng.permutation(nx)[: nx - per_row[row]])
        cx.append(cols)
        cy.append(np.full(len(cols), row))
    cx, cy = np.concatenate(cx), np.concatenate(cy)
    x = np.column_stack(((cx + rng.uniform(0.0, 1.0, n)) * (width_m / nx),
                         (cy + rng.uniform(0.0, 1.0, n)) * (height_m / ny)))
    iters, worst = _relax(x, r, width_m, height_m, 2.0 * float(r.max()), max_iter, OVERLAP_TOL * r_min)
    if worst >= OVERLAP_TOL * r_min:
        raise ValueError(f"packing did not converge: largest overlap {worst / r_min:.3g} r_min "
                         f"after {iters} iterations")
    return Packing(x=x, r=r, width=width_m, height=height_m, seed=seed, iterations=int(iters), max_overlap=float(worst))


def packing_stats(x: np.ndarray, r: np.ndarray, width_m: float, height_m: float, bond_pairs: np.ndarray) -> dict:
    """Porosity of the box and mean coordination number (bonds per disc)."""
    solid = float(np.sum(np.pi * r**2))
    n = r.shape[0]
    return {
        "n_particles": int(n),
        "porosity": 1.0 - solid / (width_m * height_m),
        "coordination": 2.0 * len(bond_pairs) / max(n, 1),
    }


def cache_dir():
    import os
    from pathlib import Path
    base = os.environ.get("DTRS_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "dtrs")
    return Path(base) / "dem_packings"


def pack_box_cached(width_m: float, height_m: float, mean_radius_m: float, radius_ratio: float, seed: int,
                    max_iter: int = DEFAULT_MAX_SWEEPS, method: str = DEFAULT_METHOD) -> Packing:
    """:func:`pack_box`, memoised on disk (the packing is a pure function of its arguments; the key names the
    method unless it is the default, so that the files cached before the choice existed stay valid)."""
    check_method(method)
    key = f"w{width_m:.9g}_h{height_m:.9g}_r{mean_radius_m:.9g}_q{radius_ratio:.6g}_f{SOLID_FRACTION:g}_t{OVERLAP_TOL:g}_s{seed}"
    if max_iter != DEFAULT_MAX_SWEEPS:
        key += f"_i{max_iter}"
    if method != DEFAULT_METHOD:
        key += f"_m{method}"
    path = cache_dir() / f"{key}.npz"
    if path.is_file():
        try:
            z = np.load(path)
            return Packing(x=z["x"], r=z["r"], width=width_m, height=height_m, seed=seed,
                           iterations=int(z["iterations"]), max_overlap=float(z["max_overlap"]))
        except Exception:  # a torn cache file is simply rebuilt
            pass
    p = pack_box(width_m, height_m, mean_radius_m, radius_ratio, seed, max_iter=max_iter, method=method)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{np.random.default_rng().integers(1 << 30)}.tmp.npz")
        np.savez(tmp, x=p.x, r=p.r, iterations=p.iterations, max_overlap=p.max_overlap)
        tmp.replace(path)
    except OSError:
        pass
    return p
