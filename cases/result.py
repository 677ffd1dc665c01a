"""The result record both solvers return, with a JSON round trip.

One record per virtual test. Field names are the same whichever solver made
it, so ``compare`` can set a DEM and an FEM record side by side.

Forces: the 2D models compute line forces (N per mm of out-of-plane
thickness). The record stores 3D-equivalent forces, line force times
``thickness_mm`` (12 mm for the paper's lab bars), so ``peak_force_n`` reads
like a test machine; ``trs_mpa`` does not depend on the thickness.

Crack path: ``crack_path_mm`` is a polyline in the *undeformed* (reference)
coordinates of the specimen, mm, from the tensile face up, so paths of two
solvers compare without their (different) deflections.

Stiffness: ``stiffness_n_per_mm`` is the initial slope of the 3D-equivalent
force against the deflection named in ``stiffness_definition``:
``"load_pin_travel"`` (travel of the loading pin, what a crosshead reads) or
``"midspan_gauge"`` (midspan deflection of the bottom face relative to the
supports). Both solvers must report the same definition for a comparison.

Stiffness window (``stiffness_window``, optional; a record without it used the legacy window, the
secant between 10 % and 40 % of the peak force): the secant is read over the *elastic* part of the
curve only, between ``lo_force_n`` and ``hi_force_n`` (3D N), by :func:`stiffness_window_forces`:
from 10 % of the peak to the last recorded point before the first damage (an interface point or a
matrix element softening in the FEM, a bond breaking in the DEM), at most 40 % of the peak; if the
damage starts below 20 % of the peak the window is [onset / 4, onset]. In a segment whose
interfaces start to debond at 15-25 % of the peak, the 10-40 % secant reads a bar already losing
stiffness (2-3 % below a bonded elastic reference in the FEM); the window ending at the onset does not.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from .errors import ResultError

SCHEMA_VERSION = 1
TESTS = ("bend", "compression", "grit_shear")
SOLVERS = ("dem", "fem")
RESOLUTIONS = ("coarse", "default", "fine")
STIFFNESS_DEFINITIONS = ("load_pin_travel", "midspan_gauge")


@dataclass
class ResultRecord:
    """Outcome of one virtual test; SI inside, unit-suffixed names here."""

    test: str
    solver: str
    case: str
    resolution: str
    layout_hash: str
    thickness_mm: float
    # curve: deflection of the chosen definition (mm) and 3D-equivalent force (N)
    deflection_mm: list[float] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)
    peak_force_n: float | None = None
    trs_mpa: float | None = None
    stiffness_n_per_mm: float | None = None
    stiffness_definition: str | None = None
    # the force band (3D N) the secant was read over and the rule that chose it; None: legacy 10-40 %
    stiffness_window: dict | None = None
    ucs_mpa: float | None = None
    e_gpa: float | None = None
    nu: float | None = None
    critical_force_n: float | None = None
    crack_path_mm: list[list[float]] = field(default_factory=list)
    debonded_grains: list[int] = field(default_factory=list)
    wall_s: float | None = None
    seed: int | None = None
    params_hash: str | None = None
    params_source: str | None = None
    versions: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        checks = (("test", TESTS), ("solver", SOLVERS), ("resolution", RESOLUTIONS))
        for name, allowed in checks:
            value = getattr(self, name)
            if value not in allowed:
                raise ResultError(f"ResultRecord.{name} = {value!r}: allowed {list(allowed)}")
        if not isinstance(self.case, str) or not self.case:
            raise ResultError(f"ResultRecord.case = {self.case!r}: must be a catalogue name or spec string")
        if self.stiffness_definition is not None and self.stiffness_definition not in STIFFNESS_DEFINITIONS:
            raise ResultError(
                f"ResultRecord.stiffness_definition = {self.stiffness_definition!r}: "
                f"allowed {list(STIFFNESS_DEFINITIONS)}"
            )
        if self.stiffness_n_per_mm is not None and self.stiffness_definition is None:
            raise ResultError("ResultRecord.stiffness_definition: required when stiffness_n_per_mm is set")
        if self.stiffness_window is not None:
            w = self.stiffness_window
            lo, hi = (w.get("lo_force_n"), w.get("hi_force_n")) if isinstance(w, dict) else (None, None)
            if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and 0 <= lo < hi):
                raise ResultError(f"ResultRecord.stiffness_window = {w!r}: need a dict with numbers "
                                  f"0 <= lo_force_n < hi_force_n (3D N) and a 'rule'")
        if len(self.deflection_mm) != len(self.force_n):
            raise ResultError(
                f"ResultRecord: deflection_mm has {len(self.deflection_mm)} points but force_n has "
                f"{len(self.force_n)}; they must be the same length"
            )
        for p in self.crack_path_mm:
            if len(p) != 2:
                raise ResultError(f"ResultRecord.crack_path_mm: point {p!r} must be [x_mm, y_mm]")
        for name in ("peak_force_n", "trs_mpa", "stiffness_n_per_mm", "ucs_mpa", "e_gpa", "critical_force_n",
                     "wall_s"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(float(value)):
                raise ResultError(f"ResultRecord.{name} = {value!r}: must be finite or None")
        if self.thickness_mm <= 0:
            raise ResultError(f"ResultRecord.thickness_mm = {self.thickness_mm!r}: must be > 0")

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ResultRecord":
        allowed = {f.name for f in fields(cls)}
        unknown = set(data) - allowed
        if unknown:
            raise ResultError(f"ResultRecord: unknown field(s) {sorted(unknown)}; allowed {sorted(allowed)}")
        version = data.get("schema_version", SCHEMA_VERSION)
        if version != SCHEMA_VERSION:
            raise ResultError(f"ResultRecord.schema_version = {version!r}: this dtrs reads {SCHEMA_VERSION}")
        return cls(**data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> "ResultRecord":
        return cls.from_dict(json.loads(text))

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temporary file + rename): a crash never leaves half a record."""
        return atomic_write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ResultRecord":
        return cls.from_json(Path(path).read_text())


#: the window rule's fractions of the peak force (see the module docstring)
STIFFNESS_WINDOW_LO, STIFFNESS_WINDOW_HI, STIFFNESS_WINDOW_MIN_ONSET = 0.1, 0.4, 0.2
STIFFNESS_WINDOW_RULE = ("secant from 10 % of the peak force to the last point before the first damage, "
                         "at most 40 % of the peak; [onset / 4, onset] if the damage starts below 20 % of the peak")


def stiffness_window_forces(peak_force_n: float, onset_force_n: float | None = None) -> tuple[float, float]:
    """(lo, hi) force band (N) of the elastic stiffness window: see the module docstring.

    ``onset_force_n``: the force of the last recorded point before the first damage (None: no damage
    before the peak, the 10-40 % window)."""
    hi = STIFFNESS_WINDOW_HI * peak_force_n
    if onset_force_n is not None:
        hi = min(hi, float(onset_force_n))
    lo = STIFFNESS_WINDOW_LO * peak_force_n
    if hi < STIFFNESS_WINDOW_MIN_ONSET * peak_force_n:
        lo = 0.25 * hi
    return float(lo), float(hi)


def secant_stiffness(deflection_mm, force_n, lo_force_n: float, hi_force_n: float) -> float:
    """Secant slope (N/mm) of force against deflection between the forces lo and hi, each located on the
    rising branch (up to the peak) by linear interpolation between recorded points."""
    d = np.asarray(deflection_mm, float)
    f = np.asarray(force_n, float)
    k = int(np.argmax(f))
    if k < 2:
        raise ResultError("secant_stiffness: need at least three points up to the peak")
    d, f = d[: k + 1], np.maximum.accumulate(f[: k + 1])  # a monotone branch for the interpolation
    a, b = np.interp(lo_force_n, f, d), np.interp(hi_force_n, f, d)
    if not b > a:
        raise ResultError(f"secant_stiffness: the window {lo_force_n:.4g}..{hi_force_n:.4g} N spans no deflection")
    return float((hi_force_n - lo_force_n) / (b - a))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write text to path through a temporary file in the same folder and os.replace."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write bytes to path through a temporary file in the same folder and os.replace (a kill during the
    write leaves the old file whole)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # mkstemp makes the file 0600; give it the mode a plain open() would (0666 less the umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
