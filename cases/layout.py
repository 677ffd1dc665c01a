"""Layout: a specimen with its grains, validated on construction.

Concentration (diamond-tool convention): 100 % = 25 vol % diamond. In the
2D section the volume fraction is read as the area fraction of the
hexagons, which reproduces the paper's counts (43 grains of 550 um at 25 %
in a 30 x 6 mm section).

Total contact length L_total: the code reports the true perimeter of the
across-flats hexagons, sum 2 sqrt(3) d (``l_total_mm``), and beside it the
circle convention sum pi d (``l_total_circle_mm``) that the paper's figures
are close to (within about 4 %; see docs/user-guide.md).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import LayoutError
from .geometry import hexagon_vertices, kdtree, polygon_gaps, surface_gaps
from .grain import MAX_ANGLE_DEG, MIN_GRAIN_SIZE_UM, Grain  # noqa: F401  (the bounds, re-exported)
from .specimen import Specimen

#: area (volume) fraction of diamond at 100 % concentration
FRACTION_AT_100_PCT = 0.25
DEFAULT_SURFACE_GAP_MM = 0.05
DEFAULT_GRAIN_GAP_MM = 0.05

#: the most grains a layout may hold: 5.8 x the largest model the paper ran (172 grains, conc-100); the FEM
#: meshes every boundary and the DEM clusters every grain, so a count far beyond is a typo, not a study
MAX_GRAINS = 1000
#: random sequential addition of equal discs jams at an area fraction of 0.547 (Feder 1980, J. Theor. Biol.
#: 87:237); the random and mix generators refuse a request above it (gaps included) instead of trying for long
RSA_JAMMING_FRACTION = 0.547


def concentration_to_area_fraction(conc_pct: float) -> float:
    return conc_pct / 100.0 * FRACTION_AT_100_PCT


def area_fraction_to_concentration(fraction: float) -> float:
    return fraction / FRACTION_AT_100_PCT * 100.0


def grain_count_for_concentration(conc_pct: float, size_um: float, specimen: Specimen) -> int:
    """Number of grains of one size that gives the concentration (rounded); LayoutError beyond MAX_GRAINS."""
    grain_area = 0.5 * math.sqrt(3.0) * (size_um * 1e-3) ** 2
    exact = concentration_to_area_fraction(conc_pct) * specimen.area_mm2 / grain_area
    if not exact <= MAX_GRAINS + 0.5:
        raise LayoutError(f"conc_pct = {conc_pct:g} with size_um = {size_um:g} asks for {exact:.4g} grains; allowed "
                          f"at most MAX_GRAINS = {MAX_GRAINS} (a larger size_um or a lower conc_pct)")
    return int(round(exact))


@dataclass(frozen=True)
class Layout:
    """A specimen and its grains.

    Validated on construction: every grain lies inside the specimen at least
    ``surface_gap_mm`` from each face (unless ``allow_surface_cut``, where a
    grain only needs to be partly embedded, as an exposed grit in a shear test),
    no two grains overlap, and neighbouring grains keep ``grain_gap_mm``.
    """

    specimen: Specimen = field(default_factory=Specimen)
    grains: tuple[Grain, ...] = ()
    surface_gap_mm: float = DEFAULT_SURFACE_GAP_MM
    grain_gap_mm: float = DEFAULT_GRAIN_GAP_MM
    allow_surface_cut: bool = False
    name: str | None = None
    spec: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "grains", tuple(self.grains))
        for g in self.grains:
            if not isinstance(g, Grain):
                raise LayoutError(f"Layout.grains: expected Grain objects, got {type(g).__name__}")
        for name in ("surface_gap_mm", "grain_gap_mm"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise LayoutError(f"Layout.{name} = {value!r}: must be a finite number >= 0 (mm)")
            if value >= min(self.specimen.length_mm, self.specimen.height_mm) / 2:
                raise LayoutError(f"Layout.{name} = {value!r} mm: allowed below half the specimen's height "
                                  f"({min(self.specimen.length_mm, self.specimen.height_mm) / 2:g} mm)")
        if len(self.grains) > MAX_GRAINS:
            raise LayoutError(f"Layout: {len(self.grains)} grains; allowed at most MAX_GRAINS = {MAX_GRAINS}")
        self._validate()

    # ------------------------------------------------------------------ checks
    def _validate(self) -> None:
        if not self.grains:
            return
        sp = self.specimen
        verts = self.vertices_mm()
        if self.allow_surface_cut:
            lo, hi = verts.min(axis=1), verts.max(axis=1)
            outside = np.flatnonzero((hi[:, 0] <= 0) | (lo[:, 0] >= sp.length_mm)
                                     | (hi[:, 1] <= 0) | (lo[:, 1] >= sp.height_mm))
            if outside.size:
                i = int(outside[0])
                g = self.grains[i]
                raise LayoutError(
                    f"grain {i} at ({g.x_mm:.4g}, {g.y_mm:.4g}) mm lies wholly outside the "
                    f"{sp.length_mm} x {sp.height_mm} mm specimen; a cut grain must be partly embedded"
                )
        else:
            gaps = surface_gaps(verts, sp.length_mm, sp.height_mm)
            bad = np.flatnonzero(~(gaps >= self.surface_gap_mm - 1e-9))
            if bad.size:
                i = int(bad[0])
                g = self.grains[i]
                raise LayoutError(
                    f"grain {i} at ({g.x_mm:.4g}, {g.y_mm:.4g}) mm, {g.size_um:g} um: "
                    f"{gaps[i]:.4g} mm from the specimen surface; allowed >= surface_gap_mm = "
                    f"{self.surface_gap_mm} mm (pass allow_surface_cut=True for grains cut by the surface)"
                )
        i, j, gaps = self._close_pairs(verts, self.grain_gap_mm)
        if i.size:
            k = int(np.argmin(gaps))
            a, b = int(i[k]), int(j[k])
            what = "overlaps" if gaps[k] < 0 else f"is {gaps[k]:.4g} mm from"
            raise LayoutError(
                f"grain {a} at ({self.grains[a].x_mm:.4g}, {self.grains[a].y_mm:.4g}) mm {what} grain {b} "
                f"at ({self.grains[b].x_mm:.4g}, {self.grains[b].y_mm:.4g}) mm; allowed gap >= "
                f"grain_gap_mm = {self.grain_gap_mm} mm"
            )

    def _close_pairs(self, verts: np.ndarray, min_gap: float):
        """Pairs of grains closer than min_gap, with their gaps (-1 where overlapping)."""
        centres = self.centres_mm()
        radii = self.sizes_mm() / math.sqrt(3.0)
        tree = kdtree(centres)
        pairs = tree.query_pairs(2.0 * radii.max() + min_gap, output_type="ndarray")
        if pairs.size == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(centres[i] - centres[j], axis=1)
        near = d < radii[i] + radii[j] + min_gap
        i, j = i[near], j[near]
        gaps = polygon_gaps(verts[i], verts[j])
        close = ~(gaps >= min_gap - 1e-9)
        return i[close], j[close], gaps[close]

    # ------------------------------------------------------------ arrays (mm)
    def centres_mm(self) -> np.ndarray:
        return np.array([(g.x_mm, g.y_mm) for g in self.grains], dtype=float).reshape(-1, 2)

    def sizes_mm(self) -> np.ndarray:
        return np.array([g.size_mm for g in self.grains], dtype=float)

    def angles_deg(self) -> np.ndarray:
        return np.array([g.angle_deg for g in self.grains], dtype=float)

    def vertices_mm(self) -> np.ndarray:
        """(N, 6, 2) hexagon vertices, counter-clockwise."""
        if not self.grains:
            return np.zeros((0, 6, 2))
        c = self.centres_mm()
        return hexagon_vertices(c[:, 0], c[:, 1], self.sizes_mm(), self.angles_deg())

    # --------------------------------------------------------------- derived
    @property
    def label(self) -> str:
        """What a result record calls this layout: its catalogue name, else its spec, else 'custom'."""
        return self.name or self.spec or "custom"

    @property
    def count(self) -> int:
        return len(self.grains)

    @property
    def area_fraction(self) -> float:
        return sum(g.area_mm2 for g in self.grains) / self.specimen.area_mm2

    @property
    def concentration_pct(self) -> float:
        return area_fraction_to_concentration(self.area_fraction)

    @property
    def l_total_mm(self) -> float:
        """Total diamond/matrix contact length: sum of hexagon perimeters 2 sqrt(3) d."""
        return sum(g.perimeter_mm for g in self.grains)

    @property
    def l_total_circle_mm(self) -> float:
        """The paper's convention, sum pi d (its figures lie within ~4 % of this)."""
        return sum(g.circle_perimeter_mm for g in self.grains)

    def nearest_neighbour_mm(self) -> np.ndarray:
        """Centre-to-centre distance of each grain to its nearest neighbour (mm)."""
        if self.count < 2:
            return np.full(self.count, np.nan)
        d, _ = kdtree(self.centres_mm()).query(self.centres_mm(), k=2)
        return d[:, 1]

    @property
    def tensile_face_distance_mm(self) -> float | None:
        """Distance of the centre of the grain nearest to the tensile face (y = 0)."""
        if not self.grains:
            return None
        return float(self.centres_mm()[:, 1].min())

    @property
    def sizes_um(self) -> dict[float, int]:
        counts: dict[float, int] = {}
        for g in self.grains:
            counts[g.size_um] = counts.get(g.size_um, 0) + 1
        return dict(sorted(counts.items(), reverse=True))

    def summary(self) -> dict:
        """Derived numbers under the names the CLI's --json prints."""
        nn = self.nearest_neighbour_mm()
        return {
            "name": self.name,
            "spec": self.spec,
            "count": self.count,
            "concentration_pct": self.concentration_pct,
            "area_fraction": self.area_fraction,
            "l_total_mm": self.l_total_mm,
            "l_total_circle_mm": self.l_total_circle_mm,
            "tensile_face_distance_mm": self.tensile_face_distance_mm,
            "nearest_neighbour_mean_mm": float(np.mean(nn)) if self.count >= 2 else None,
            "nearest_neighbour_min_mm": float(np.min(nn)) if self.count >= 2 else None,
            "sizes_um": {f"{k:g}": v for k, v in self.sizes_um.items()},
            "specimen": self.specimen.to_dict(),
        }

    # ------------------------------------------------------------ serialise
    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "spec": self.spec,
            "specimen": self.specimen.to_dict(),
            "surface_gap_mm": self.surface_gap_mm,
            "grain_gap_mm": self.grain_gap_mm,
            "allow_surface_cut": self.allow_surface_cut,
            "grains": [g.to_dict() for g in self.grains],
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Layout":
        allowed = {"name", "spec", "specimen", "surface_gap_mm", "grain_gap_mm", "allow_surface_cut", "grains"}
        unknown = set(data) - allowed
        if unknown:
            raise LayoutError(f"Layout: unknown field(s) {sorted(unknown)}; allowed {sorted(allowed)}")
        return cls(
            specimen=Specimen.from_dict(data.get("specimen", {})),
            grains=tuple(Grain.from_dict(g) for g in data.get("grains", [])),
            surface_gap_mm=data.get("surface_gap_mm", DEFAULT_SURFACE_GAP_MM),
            grain_gap_mm=data.get("grain_gap_mm", DEFAULT_GRAIN_GAP_MM),
            allow_surface_cut=data.get("allow_surface_cut", False),
            name=data.get("name"),
            spec=data.get("spec"),
        )

    def check_resolvable(self, min_size_mm: float, who: str) -> None:
        """Refuse grains smaller across flats than ``min_size_mm``: what a solver's level can resolve (one
        DEM disc across, one FEM element at a grain). ``who`` names the solver and level in the message."""
        if not self.grains:
            return
        sizes = self.sizes_mm()
        i = int(np.argmin(sizes))
        if sizes[i] < min_size_mm:
            raise LayoutError(f"grain {i} at ({self.grains[i].x_mm:.4g}, {self.grains[i].y_mm:.4g}) mm: size_um = "
                              f"{self.grains[i].size_um:g}; {who} resolves grains of at least {min_size_mm * 1e3:g} um "
                              f"across flats (use a finer resolution or larger grains)")

    def content_hash(self) -> str:
        """sha256 of the geometry (specimen and grains, not the name), for result records."""
        payload = {k: v for k, v in self.to_dict().items() if k not in ("name", "spec")}
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()
