"""The bend specimen: the 2D model section, its supports and the 3D conversion.

Coordinates (mm): x along the bar, 0 <= x <= length; y through the height,
0 <= y <= height. The loading pin presses on the top face (y = height) at
midspan; the two supports touch the bottom face (y = 0), which is the
tensile face in three-point bending.

TRS in three-point bending (ISO 3325 / elementary beam theory):

    TRS = 3 F L / (2 b h^2)          [MPa with F in N, L, b, h in mm]

F the total force on a bar of width b (out-of-plane thickness), L the span,
h the height. A 2D model gives the line force F/b (N/mm), so the TRS does not
depend on b; b only converts line forces to the 3D forces a test machine
reads. The lab bars of the paper are 30 x 12 x 6 mm, hence b = 12 mm.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .errors import LayoutError


@dataclass(frozen=True)
class Specimen:
    """Geometry of the bend specimen, all lengths in mm.

    Defaults are the paper's model (Chen et al. 2018): a 30 x 6 mm section,
    25 mm span, lab bars 12 mm wide. The pin radius is not given in the
    paper; 1.6 mm (a 3.2 mm roller, the ISO 3325 fixture) is our default.
    """

    length_mm: float = 30.0
    height_mm: float = 6.0
    span_mm: float = 25.0
    pin_radius_mm: float = 1.6
    thickness_mm: float = 12.0

    def __post_init__(self) -> None:
        for name in ("length_mm", "height_mm", "span_mm", "pin_radius_mm", "thickness_mm"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise LayoutError(f"Specimen.{name} = {value!r}: must be a finite number > 0 (mm)")
        if self.span_mm >= self.length_mm:
            raise LayoutError(
                f"Specimen.span_mm = {self.span_mm}: must be shorter than length_mm = {self.length_mm}"
            )
        overhang = (self.length_mm - self.span_mm) / 2.0
        if self.pin_radius_mm > overhang:
            raise LayoutError(
                f"Specimen.pin_radius_mm = {self.pin_radius_mm}: a support must sit on the bar; "
                f"allowed at most (length - span)/2 = {overhang} mm"
            )

    @property
    def area_mm2(self) -> float:
        return self.length_mm * self.height_mm

    @property
    def midspan_x_mm(self) -> float:
        return self.length_mm / 2.0

    @property
    def support_x_mm(self) -> tuple[float, float]:
        """x of the two support contact points on the bottom face."""
        half = self.span_mm / 2.0
        return (self.midspan_x_mm - half, self.midspan_x_mm + half)

    def pin_centres_mm(self) -> dict[str, tuple[float, float]]:
        """Centres of the three pins touching the undeformed bar."""
        r = self.pin_radius_mm
        left, right = self.support_x_mm
        return {
            "load": (self.midspan_x_mm, self.height_mm + r),
            "support_left": (left, -r),
            "support_right": (right, -r),
        }

    def trs_mpa(self, force_n: float) -> float:
        """TRS (MPa) from the total 3D force (N) on a bar of width thickness_mm."""
        return 3.0 * force_n * self.span_mm / (2.0 * self.thickness_mm * self.height_mm**2)

    def trs_from_line_force_mpa(self, line_force_n_per_mm: float) -> float:
        """TRS (MPa) from a 2D line force (N per mm of out-of-plane thickness)."""
        return 3.0 * line_force_n_per_mm * self.span_mm / (2.0 * self.height_mm**2)

    def force_from_trs_n(self, trs_mpa: float) -> float:
        """Inverse of :meth:`trs_mpa`: the 3D force (N) that gives this TRS."""
        return trs_mpa * 2.0 * self.thickness_mm * self.height_mm**2 / (3.0 * self.span_mm)

    def flexural_modulus_gpa(self, stiffness_n_per_mm: float) -> float:
        """Apparent bending modulus (GPa) from a three-point-bend stiffness (N/mm, 3D force).

        Euler-Bernoulli midspan deflection of a simply supported beam,
        d = F L^3 / (48 E I) with I = b h^3 / 12, so E = k L^3 / (4 b h^3).
        Read from loading-pin travel it is the lab's "bending E" (an
        apparent modulus: shear, indentation at the pins and, in the lab,
        fixture compliance all lower it; docs/user-guide.md).
        """
        return stiffness_n_per_mm * self.span_mm**3 / (4.0 * self.thickness_mm * self.height_mm**3) * 1e-3

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "Specimen":
        allowed = set(cls.__dataclass_fields__)
        unknown = set(data) - allowed
        if unknown:
            raise LayoutError(f"Specimen: unknown field(s) {sorted(unknown)}; allowed {sorted(allowed)}")
        return cls(**data)
