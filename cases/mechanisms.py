"""The catalogue of model-error mechanisms: physical effects the baseline models lack.

Each mechanism is ONE definition that both solvers honour. It maps a layout, the
baseline's material constants (:class:`Base`) and its parameter values to
:class:`Levers`: dimensionless factors on quantities both solvers already have,

- ``normal_factor[g]``, ``shear_factor[g]``: the strength of grain g's diamond/matrix
  interface in tension and in shear, relative to the calibrated interface
  (FEM: the cohesive law's normal / shear strength of that grain's interface elements;
  DEM: the boundary bonds' tensile / shear strengths of the discs of that grain);
- ``interface_stiffness_factor``: the interface's normal and shear stiffness
  (FEM: the cohesive penalty K; DEM: the boundary bonds' moduli);
- ``matrix_modulus_factor``: the matrix's Young's modulus (FEM: ``matrix.e_mpa``;
  DEM: the matrix and boundary contact and parallel-bond moduli);
- ``fixture_compliance_factor``: a compliance in series with the specimen, as a
  fraction of the baseline matrix bar's compliance (changes only the stiffness a
  test reads, never the stresses).

Per-grain factors travel as ``Grain.props`` (keys in :data:`GRAIN_KEYS`, so a layout's
content hash, and with it every cached run, tells an extended model from the
baseline); the global factors as parameter overrides each solver applies to its own
parameter file (:func:`fem_params`, :func:`dem_params`). The physics, equations and
sources of every mechanism are in docs/mechanisms.md.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import CasesError
from .grain import Grain
from .layout import Layout


class MechanismError(CasesError):
    """An unknown mechanism, or a parameter outside its bounds."""


#: Grain.props keys the solvers read (factors on the calibrated interface strengths)
GRAIN_KEYS = ("itf_normal_factor", "itf_shear_factor")

#: hot-pressing temperature (paper Sec. 2.1) and room temperature, C
SINTER_C, ROOM_C = 810.0, 20.0


@dataclass(frozen=True)
class Base:
    """The baseline constants a mechanism may need, in the FEM's units (MPa).

    ``matrix_e_mpa``, ``matrix_nu``, ``matrix_ft_mpa``: the matrix; ``diamond_e_mpa``,
    ``diamond_nu``; ``normal_mpa``, ``shear_mpa``: the calibrated interface strengths;
    ``k_n_per_mm3``: the interface stiffness (FEM penalty; the DEM passes its boundary
    bond stiffness per area)."""

    matrix_e_mpa: float
    matrix_nu: float
    matrix_ft_mpa: float
    diamond_e_mpa: float
    diamond_nu: float
    normal_mpa: float
    shear_mpa: float
    k_n_per_mm3: float


@dataclass(frozen=True)
class Parameter:
    name: str
    unit: str
    lower: float
    upper: float
    null: float  # the value at which the mechanism does nothing (the baseline)
    default: float  # the value held when this parameter is not fitted
    fitted: bool = True
    meaning: str = ""

    def check(self, value: float, mech: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise MechanismError(f"mechanism {mech!r}: {self.name} = {value!r} is not a finite number")
        if not (self.lower - 1e-12 <= value <= self.upper + 1e-12):
            raise MechanismError(f"mechanism {mech!r}: {self.name} = {value!r} {self.unit}: allowed "
                                 f"[{self.lower:g}, {self.upper:g}]")
        return float(value)


@dataclass
class Levers:
    """What a mechanism changes (see the module docstring); factor 1 everywhere is the baseline."""

    normal_factor: np.ndarray
    shear_factor: np.ndarray
    interface_stiffness_factor: float = 1.0
    matrix_modulus_factor: float = 1.0
    fixture_compliance_factor: float = 0.0

    @classmethod
    def neutral(cls, n_grains: int) -> "Levers":
        return cls(np.ones(n_grains), np.ones(n_grains))


@dataclass(frozen=True)
class Mechanism:
    name: str
    title: str
    parameters: tuple[Parameter, ...]
    levers_fn: object = field(repr=False, compare=False, default=None)
    source: str = ""

    @property
    def fitted(self) -> Parameter:
        """The one parameter the diagnosis fits (the others are held at their defaults)."""
        return next(p for p in self.parameters if p.fitted)

    def values(self, theta: dict | float | None) -> dict:
        """Full, checked parameter values: a number sets the fitted parameter; missing keys take defaults."""
        if theta is None:
            theta = {}
        if not isinstance(theta, dict):
            theta = {self.fitted.name: theta}
        names = {p.name for p in self.parameters}
        unknown = set(theta) - names
        if unknown:
            raise MechanismError(f"mechanism {self.name!r}: unknown parameter(s) {sorted(unknown)}; "
                                 f"allowed {sorted(names)}")
        return {p.name: p.check(theta.get(p.name, p.default), self.name) for p in self.parameters}

    def levers(self, layout: Layout, base: Base, theta: dict | float | None) -> Levers:
        return self.levers_fn(layout, base, self.values(theta))


# ------------------------------------------------------------------ the laws
def clamping_pressure_mpa(mismatch_strain: float, base: Base) -> float:
    """Interface pressure of a circular elastic disc shrink-fitted into an infinite plate (plane stress):

        p = eps* / ((1 + nu_m) / E_m + (1 - nu_d) / E_d)          [MPa]

    eps* = (alpha_m - alpha_d) dT, the free misfit strain of the cool-down (Timoshenko & Goodier,
    Theory of Elasticity, 3rd ed., Sec. 33, the shrink-fit problem in plane stress)."""
    return mismatch_strain / ((1.0 + base.matrix_nu) / base.matrix_e_mpa + (1.0 - base.diamond_nu) / base.diamond_e_mpa)


def _thermal(layout, base, v):
    # the radial compression p must be overcome before the interface opens: N' = N + p (shear unchanged)
    lev = Levers.neutral(layout.count)
    p = clamping_pressure_mpa(v["mismatch_strain"], base)
    lev.normal_factor[:] = (base.normal_mpa + p) / base.normal_mpa
    return lev


def _halo(layout, base, v):
    # a thin porous layer (width w, strength and modulus s times the matrix's) between grain and matrix:
    # the interface fails at min(N, s ft_m) (tension) and min(S, s ft_m) (shear: a Rankine matrix fails in
    # pure shear at tau = ft); the layer adds the compliance w / (s E_m) - w / E_m (it replaces matrix of
    # width w) in series with the interface's 1 / K
    lev = Levers.neutral(layout.count)
    s, w = v["strength_factor"], v["width_mm"]
    lev.normal_factor[:] = min(base.normal_mpa, s * base.matrix_ft_mpa) / base.normal_mpa
    lev.shear_factor[:] = min(base.shear_mpa, s * base.matrix_ft_mpa) / base.shear_mpa
    lev.interface_stiffness_factor = 1.0 / (1.0 + base.k_n_per_mm3 * w * (1.0 - s) / (s * base.matrix_e_mpa))
    return lev


#: grain size of the interface calibration (the single-grit tests, 30/40 US mesh)
SIZE_REF_UM = 550.0


def _size(layout, base, v):
    # Weibull-type size effect of the interface: strength ~ (d / d_ref)^(-m) in both modes
    lev = Levers.neutral(layout.count)
    d = np.array([g.size_um for g in layout.grains], float)
    f = (d / SIZE_REF_UM) ** (-v["exponent"])
    lev.normal_factor[:] = f
    lev.shear_factor[:] = f
    return lev


def _shear(layout, base, v):
    lev = Levers.neutral(layout.count)
    lev.shear_factor[:] = v["shear_ratio"] * base.normal_mpa / base.shear_mpa
    return lev


def _stiff(layout, base, v):
    # a true matrix modulus f E_app behind a fixture whose compliance keeps the matrix bar's apparent one:
    # 1 / k_app = 1 / (f k_m) + c_f with c_f = (1 - 1 / f) / k_m (k_m: the baseline matrix bar's stiffness)
    lev = Levers.neutral(layout.count)
    f = v["modulus_factor"]
    lev.matrix_modulus_factor = f
    lev.fixture_compliance_factor = 1.0 - 1.0 / f
    return lev


def _face(layout, base, v):
    # grains whose lowest point lies within depth of the tensile face (y = 0): machining damage and
    # a thin matrix ligament; their interfaces carry s times the calibrated strength in both modes
    lev = Levers.neutral(layout.count)
    if layout.count:
        ymin = layout.vertices_mm()[:, :, 1].min(axis=1)
        near = ymin < v["depth_mm"]
        lev.normal_factor[near] = v["strength_factor"]
        lev.shear_factor[near] = v["strength_factor"]
    return lev


def cluster_members(layout: Layout, gap_mm: float) -> np.ndarray:
    """Mask of grains whose surface-to-surface gap to some other grain is below gap_mm."""
    out = np.zeros(layout.count, bool)
    if layout.count < 2:
        return out
    i, j, _ = layout._close_pairs(layout.vertices_mm(), gap_mm)
    out[i] = True
    out[j] = True
    return out


def _cluster(layout, base, v):
    # touching or near-touching grains: the thin matrix bridge between them is poorly densified
    # (hot pressing fills it last), so their interfaces carry s times the calibrated strength
    lev = Levers.neutral(layout.count)
    near = cluster_members(layout, v["gap_mm"])
    lev.normal_factor[near] = v["strength_factor"]
    lev.shear_factor[near] = v["strength_factor"]
    return lev


_MISFIT_MAX = (17e-6 - 1e-6) * (SINTER_C - ROOM_C)

MECHANISMS: dict[str, Mechanism] = {m.name: m for m in (
    Mechanism("thermal_residual", "residual clamping stress from the cool-down after hot pressing",
              (Parameter("mismatch_strain", "-", 0.0, _MISFIT_MAX, 0.0, 0.5 * _MISFIT_MAX,
                         meaning="(alpha_m - alpha_d) dT retained after relaxation; full elastic misfit at "
                                 "alpha_m = 17e-6/K"),),
              _thermal, "Timoshenko & Goodier Sec. 33; CTEs: diamond ~1e-6/K, Co-Cu-Sn 12-17e-6/K"),
    Mechanism("porous_halo", "a weak porous matrix halo around each grain",
              (Parameter("strength_factor", "-", 0.2, 1.0, 1.0, 0.6, meaning="halo strength and modulus / matrix"),
               Parameter("width_mm", "mm", 0.005, 0.1, 0.0, 0.02, fitted=False, meaning="halo width")),
              _halo, "thin interphase as a cohesive layer: K_layer = E_layer / w"),
    Mechanism("size_dependent_interface", "interface strength that falls with grain size",
              (Parameter("exponent", "-", 0.0, 1.5, 0.0, 0.5, meaning="m in (d / 550 um)^(-m)"),),
              _size, "Weibull 1951 weakest link over the interface length"),
    Mechanism("shear_weak_interface", "an interface weak in shear against tension",
              (Parameter("shear_ratio", "-", 0.1, 1.0, 1.0, 0.5, meaning="tau_c / sigma_c of the interface"),),
              _shear, "DEM H = 280 um miss at tau/sigma = 0.25 (bench/dem_grit_packings.py)"),
    Mechanism("stiff_matrix", "a stiffer true matrix modulus behind a compliant fixture",
              (Parameter("modulus_factor", "-", 1.0, 8.0, 1.0, 4.0, meaning="E_true / E_apparent"),),
              _stiff, "sintered Co-Cu-Sn E ~100 GPa against the bend-apparent 13.8 GPa"),
    Mechanism("tensile_face_grains", "grains near or cut by the tensile face",
              (Parameter("strength_factor", "-", 0.05, 1.0, 1.0, 0.3, meaning="interface strength / calibrated"),
               Parameter("depth_mm", "mm", 0.05, 1.5, 0.0, 0.5, fitted=False,
                         meaning="grains whose lowest point is closer than this to y = 0")),
              _face, "surface damage of ground faces; ligament between grain and face"),
    Mechanism("clustered_grains", "touching or clustered grains acting as one flaw",
              (Parameter("strength_factor", "-", 0.05, 1.0, 1.0, 0.3, meaning="interface strength / calibrated"),
               Parameter("gap_mm", "mm", 0.05, 0.5, 0.0, 0.15, fitted=False,
                         meaning="grains closer than this to a neighbour")),
              _cluster, "poor densification of thin matrix bridges"),
)}


def get_mechanism(name: str) -> Mechanism:
    if name not in MECHANISMS:
        raise MechanismError(f"mechanism {name!r}: not in the catalogue; allowed {list(MECHANISMS)}")
    return MECHANISMS[name]


# -------------------------------------------------------------- application
def apply_to_layout(layout: Layout, levers: Levers) -> Layout:
    """The layout with the per-grain factors as Grain.props (only grains whose factors differ from 1)."""
    grains = []
    for g, fn, fs in zip(layout.grains, levers.normal_factor, levers.shear_factor):
        props = {k: v for k, v in g.props.items() if k not in GRAIN_KEYS}
        if abs(fn - 1.0) > 1e-12:
            props["itf_normal_factor"] = float(fn)
        if abs(fs - 1.0) > 1e-12:
            props["itf_shear_factor"] = float(fs)
        grains.append(Grain(g.x_mm, g.y_mm, g.size_um, g.angle_deg, props))
    return Layout(specimen=layout.specimen, grains=tuple(grains), surface_gap_mm=layout.surface_gap_mm,
                  grain_gap_mm=layout.grain_gap_mm, allow_surface_cut=layout.allow_surface_cut,
                  name=layout.name, spec=layout.spec)


def fem_base(params: dict) -> Base:
    m, d, i = params["matrix"], params["diamond"], params["interface"]
    return Base(m["e_mpa"], m["nu"], m["ft_mpa"], d["e_mpa"], d["nu"], i["normal_strength_mpa"],
                i["shear_strength_mpa"], i["k_n_per_mm3"])


def fem_params(params: dict, levers: Levers) -> dict:
    """The FEM parameter set with the global levers applied (the per-grain ones travel in the layout)."""
    p = copy.deepcopy(params)
    p["matrix"]["e_mpa"] = params["matrix"]["e_mpa"] * levers.matrix_modulus_factor
    p["interface"]["k_n_per_mm3"] = params["interface"]["k_n_per_mm3"] * levers.interface_stiffness_factor
    return p


def dem_base(level: dict) -> Base:
    """Base constants from one level of a DEM parameter file (SI -> MPa; interface strengths are the
    boundary parallel bond's; the interface 'stiffness' is the boundary bond modulus per a unit length)."""
    m, b = level["matrix"], level["boundary"]
    d = level["diamond"]
    return Base(m["pb_modulus_pa"] * 1e-6, 0.3, m["pb_tensile_pa"] * 1e-6, d["pb_modulus_pa"] * 1e-6, 0.095,
                b["pb_tensile_pa"] * 1e-6, b["pb_shear_pa"] * 1e-6, b["pb_modulus_pa"] * 1e-6)


def dem_params(level: dict, levers: Levers) -> dict:
    """One DEM level with the global levers applied: matrix moduli (contact and parallel bond) times the
    modulus factor, boundary moduli times the modulus factor and the interface stiffness factor."""
    p = copy.deepcopy(level)
    for fam in ("matrix", "boundary"):
        f = levers.matrix_modulus_factor * (levers.interface_stiffness_factor if fam == "boundary" else 1.0)
        p[fam]["contact_modulus_pa"] = level[fam]["contact_modulus_pa"] * f
        p[fam]["pb_modulus_pa"] = level[fam]["pb_modulus_pa"] * f
    return p


@dataclass(frozen=True)
class Extension:
    """A mechanism at given parameter values, applied: the layout to run and the global levers."""

    mechanism: str
    values: dict
    layout: Layout
    levers: Levers

    def stiffness(self, k_model: float, k_matrix_bar: float) -> float:
        """The stiffness a test reads: the model's in series with the fixture compliance lever."""
        c = self.levers.fixture_compliance_factor / k_matrix_bar
        return 1.0 / (1.0 / k_model + c)


def extend(layout: Layout, mechanism: str, theta: dict | float | None, base: Base) -> Extension:
    mech = get_mechanism(mechanism)
    values = mech.values(theta)
    lev = mech.levers(layout, base, values)
    return Extension(mechanism, values, apply_to_layout(layout, lev), lev)
