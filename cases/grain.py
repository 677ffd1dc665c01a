"""A diamond grain: a regular hexagon in the plane of the model.

Size is the width across flats d (um at the edges, mm inside geometry).
Circumradius R = d / sqrt(3); perimeter P = 6 R = 2 sqrt(3) d; area
A = (3 sqrt(3) / 2) R^2 = (sqrt(3) / 2) d^2.

Orientation: vertex k sits at angle_deg + 60 k degrees counter-clockwise
from +x, so angle 0 puts a vertex on +x and two flat sides horizontal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import LayoutError

SQRT3 = math.sqrt(3.0)

#: the smallest grain (across flats, um): below the finest level of both solvers (DEM fine discs 25 um mean
#: radius, dem/packing.py; FEM fine elements 30 um at grains, fem/mesh.py), so no level could resolve it
#: (tests/cases/test_bounds.py holds it to both); each solver also checks its own level's size
MIN_GRAIN_SIZE_UM = 10.0
#: the largest |rotation| a grain may carry (deg): a hexagon repeats every 60 deg, and cos/sin of a huge
#: angle (1e308) lose every digit
MAX_ANGLE_DEG = 360.0


@dataclass(frozen=True)
class Grain:
    """One hexagonal grain.

    ``props`` holds per-grain properties that model extensions set (for
    example an interface-strength factor); both solvers read the same keys.
    Values must be numbers so that they survive a JSON round trip.
    """

    x_mm: float
    y_mm: float
    size_um: float
    angle_deg: float = 0.0
    props: dict = field(default_factory=dict, compare=True, hash=False)

    def __post_init__(self) -> None:
        for name in ("x_mm", "y_mm", "size_um", "angle_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise LayoutError(f"Grain.{name} = {value!r}: must be a finite number")
        if self.size_um < MIN_GRAIN_SIZE_UM:
            raise LayoutError(f"Grain.size_um = {self.size_um!r}: allowed >= MIN_GRAIN_SIZE_UM = {MIN_GRAIN_SIZE_UM:g}"
                              f" (um, across flats; smaller than any solver level resolves)")
        if abs(self.angle_deg) > MAX_ANGLE_DEG:
            raise LayoutError(f"Grain.angle_deg = {self.angle_deg!r}: allowed -{MAX_ANGLE_DEG:g} .. {MAX_ANGLE_DEG:g} "
                              f"(a hexagon repeats every 60 deg)")
        for key, value in self.props.items():
            if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, (int, float)):
                raise LayoutError(
                    f"Grain.props[{key!r}] = {value!r}: keys must be strings and values numbers"
                )

    # geometry, mm
    @property
    def size_mm(self) -> float:
        return self.size_um * 1e-3

    @property
    def circumradius_mm(self) -> float:
        return self.size_mm / SQRT3

    @property
    def inradius_mm(self) -> float:
        return self.size_mm / 2.0

    @property
    def perimeter_mm(self) -> float:
        """Perimeter of the across-flats hexagon, 2 sqrt(3) d."""
        return 2.0 * SQRT3 * self.size_mm

    @property
    def circle_perimeter_mm(self) -> float:
        """pi d: the paper's L_total figures are close to this (docs/user-guide.md, The specimen)."""
        return math.pi * self.size_mm

    @property
    def area_mm2(self) -> float:
        return 0.5 * SQRT3 * self.size_mm**2

    def vertices_mm(self) -> np.ndarray:
        """(6, 2) array of vertex coordinates, counter-clockwise from angle_deg."""
        angles = np.deg2rad(self.angle_deg + 60.0 * np.arange(6))
        r = self.circumradius_mm
        return np.column_stack((self.x_mm + r * np.cos(angles), self.y_mm + r * np.sin(angles)))

    def extent_y_mm(self) -> tuple[float, float]:
        """Lowest and highest y of the hexagon."""
        v = self.vertices_mm()
        return float(v[:, 1].min()), float(v[:, 1].max())

    def to_dict(self) -> dict:
        data = {"x_mm": self.x_mm, "y_mm": self.y_mm, "size_um": self.size_um, "angle_deg": self.angle_deg}
        if self.props:
            data["props"] = dict(self.props)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "Grain":
        allowed = {"x_mm", "y_mm", "size_um", "angle_deg", "props"}
        unknown = set(data) - allowed
        if unknown:
            raise LayoutError(f"Grain: unknown field(s) {sorted(unknown)}; allowed {sorted(allowed)}")
        return cls(**data)

    def with_props(self, **props: float) -> "Grain":
        merged = dict(self.props)
        merged.update(props)
        return Grain(self.x_mm, self.y_mm, self.size_um, self.angle_deg, merged)
