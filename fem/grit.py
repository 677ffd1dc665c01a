"""Single-grit shear test (paper sec. 2.3, Fig. 1 and 6): the calibration of the interface.

A 4 x 2 mm matrix block (``cases`` layout ``grit-h230``/``grit-h280``) with
one 550 um hexagonal grain exposed H above the top face. The block's bottom
face is clamped; a pusher drives the grain sideways (+x) at LH = 100 um
above the bond level (the block's top face): the horizontal displacement of
the grain's left-flank node at that height is prescribed, its vertical
displacement is free (a frictionless pusher). The critical force is the
first drop of the push force (interface debonding), as in the paper; the
2D line force is turned into a 3D force with the layout's thickness (the
grain width, 0.55 mm: see cases.generators.grit).

The matrix is elastic here (no crack band): the lab reads the first drop
as debonding, and the block is far from its strength.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from cases import Layout
from cases.grit import force_summary, orientation_mean

from .errors import FEMConvergenceError, FEMInputError
from .mesh import FEMMesh, build_mesh, check_resolution
from .operators import material_operators
from .solve import Model

PUSH_HEIGHT_MM = 0.1  # LH in the paper: 100 um above the bond level


@dataclass
class GritResult:
    push_mm: list = field(default_factory=list)
    line_force_n_per_mm: list = field(default_factory=list)
    critical_line_force: float | None = None
    critical_index: int | None = None
    model: Model | None = None
    fmesh: FEMMesh | None = None
    wall_s: float = 0.0
    termination: str = ""


#: segments per hexagon edge of the bend levels the grit mesh is derived from (the counts it was calibrated
#: with, kept when the bend levels moved to an interface length, fem.mesh.RESOLUTIONS)
GRIT_EDGE_BASE = {"coarse": 3, "default": 5, "fine": 10}


def grit_resolution(resolution) -> dict:
    """The bend size field with finer interface segments (the pusher node needs a vertex near LH)."""
    sizes = dict(check_resolution(resolution))
    base = GRIT_EDGE_BASE[resolution] if isinstance(resolution, str) else int(sizes["grain_edge_segments"])
    sizes["grain_edge_segments"] = max(base, 4) * 3     # 12 / 15 / 30 per edge
    sizes["h_interface_mm"] = float("inf")
    sizes["h_grain"] = min(sizes["h_grain"], 0.04)
    return sizes


def build_grit_model(layout: Layout, params: dict, resolution="coarse"):
    if len(layout.grains) != 1 or not layout.allow_surface_cut:
        raise FEMInputError(f"grit shear: layout {layout.name!r} must have exactly one exposed grain "
                            "(a grit:h_um=...,size_um=... layout)")
    fmesh = build_mesh(layout, grit_resolution(resolution))
    mesh = fmesh.mesh
    bulk, coh, is_matrix = material_operators(fmesh, params, layout)
    bottom, _ = fmesh.boundary_nodes(0.0)
    # pusher node: on the grain's boundary, left of the centre, nearest to the push height
    top = layout.specimen.height_mm
    g = layout.grains[0]
    grain_nodes = np.unique(mesh.t[:, fmesh.grain_of_element == 0])
    bnd = np.unique(mesh.facets[:, mesh.boundary_facets()])
    cand = np.intersect1d(grain_nodes, bnd)
    cand = cand[(mesh.p[0, cand] < g.x_mm) & (mesh.p[1, cand] > top + 1e-9)]
    if cand.size == 0:
        raise FEMInputError("grit shear: no exposed grain flank found above the bond level")
    push = int(cand[np.argmin(np.abs(mesh.p[1, cand] - (top + PUSH_HEIGHT_MM)))])
    dirichlet = np.concatenate((2 * bottom, 2 * bottom + 1, [2 * push]))
    nfix = 2 * bottom.size

    def values(control):
        v = np.zeros(dirichlet.size)
        v[nfix] = control["push"]
        return v

    model = Model(bulk=bulk, cohesive=coh, contact=None, crack_band=None, matrix_mask=is_matrix,
                  element_size_mm=fmesh.element_size_mm(), dirichlet_dofs=dirichlet, dirichlet_values=values)
    model.push_dof = 2 * push
    model.push_height_mm = float(mesh.p[1, push] - top)
    return model, fmesh


#: first drop = the push force falls more than this fraction below its running maximum; the
#: critical force is that maximum (docs/model-fem.md: the critical forces move < 0.5 % between 1 % and 5 %)
DROP_FRACTION = 0.02


def first_drop(force, drop_fraction: float = DROP_FRACTION):
    """(index of the critical point, its force) of a force history: the running maximum at the first
    step whose force lies more than ``drop_fraction`` below it; (None, None) without such a drop.

    A relative threshold, not ``f[k] < f[k-1]``: a single interface point that debonds dips the force
    by a fraction of a percent and the grain carries on (the lab reads the drop that the grain's
    debonding makes)."""
    if not 0.0 < drop_fraction < 1.0:
        raise FEMInputError(f"drop_fraction = {drop_fraction!r}: must lie in (0, 1)")
    f = np.asarray(force, dtype=float)
    best, ib = -np.inf, None
    for i, v in enumerate(f):
        if v > best:
            best, ib = v, i
        elif best > 0 and v < (1.0 - drop_fraction) * best:
            return ib, float(best)
    return None, None


def run_grit(layout: Layout, params: dict, resolution="coarse", progress: bool = False, on_step=None,
             max_push_mm: float = 0.05, damage_step_tol: float = 0.05, post_drop_steps: int = 3,
             drop_fraction: float = DROP_FRACTION) -> GritResult:
    """Push the grain until its force first drops (by ``drop_fraction`` below its running maximum);
    return the critical force (N/mm of thickness)."""
    if not 0.0 < drop_fraction < 1.0:
        raise FEMInputError(f"drop_fraction = {drop_fraction!r}: must lie in (0, 1)")
    t_start = time.perf_counter()
    model, fmesh = build_grit_model(layout, params, resolution)
    res = GritResult(model=model, fmesh=fmesh)
    res.push_mm.append(0.0)
    res.line_force_n_per_mm.append(0.0)
    dstep = max_push_mm / 100.0
    d_min = dstep * 1e-3
    push, last_dstep = 0.0, dstep
    u_prev = model.u.copy()
    after = 0
    while push < max_push_mm:
        trial = push + dstep
        model.set_explicit(dstep / last_dstep)
        guess = model.u + (model.u - u_prev) * (dstep / last_dstep) if push > 0 else None
        ok, u, info, st = model.solve_step({"push": trial}, u0=guess)
        err = 0.0
        if ok:
            implicit = model.implicit_histories(u)
            err = float(np.max(np.abs(implicit[2] - model.coh_explicit)))
            if err > damage_step_tol and dstep > d_min * 1.01:
                ok = False
        if not ok:
            if dstep <= d_min * 1.01:
                raise FEMConvergenceError(f"grit shear: step to push {trial:.5g} mm did not converge "
                                          f"(residual {st.residual:.3g})")
            dstep = max(0.5 * dstep, d_min)
            continue
        u_prev = model.u
        model.commit(u, info, implicit)
        last_dstep, push = dstep, trial
        r, _, _ = model.evaluate(u, {"push": trial})
        force = float(r[model.push_dof])  # reaction at the pusher = internal force there
        res.push_mm.append(push)
        res.line_force_n_per_mm.append(force)
        if on_step:
            on_step(len(res.push_mm) - 1, model, info, res)
        if res.critical_index is None:
            res.critical_index, res.critical_line_force = first_drop(res.line_force_n_per_mm, drop_fraction)
        if res.critical_index is not None:
            after += 1
            if after >= post_drop_steps:
                break
        if err < 0.25 * damage_step_tol:
            dstep = min(1.5 * dstep, max_push_mm / 50.0)
    if res.critical_index is None:
        raise FEMConvergenceError(f"grit shear: no force drop up to a push of {max_push_mm} mm; "
                                  "the interface never debonded (strengths too high?)")
    res.termination = "first_drop"
    res.wall_s = time.perf_counter() - t_start
    return res


@dataclass
class GritMean:
    """Critical forces (3D, N) of one exposure over the orientation set, their mean and spread
    (:func:`cases.grit.force_summary`)."""

    angles_deg: list
    critical_n: list
    wall_s: float

    @property
    def mean_n(self) -> float:
        return force_summary(self.critical_n)["mean_n"]

    @property
    def spread_n(self) -> float:
        """Sample standard deviation over the orientations (N)."""
        return force_summary(self.critical_n)["std_n"]

    def as_dict(self) -> dict:
        return {"angles_deg": self.angles_deg, "critical_n": self.critical_n, **force_summary(self.critical_n)}


def run_grit_mean(case: str, params: dict, resolution="coarse", angles_deg=None,
                  drop_fraction: float = DROP_FRACTION) -> GritMean:
    """The grit-shear test of ``case`` (``grit-h230``, ``grit:h_um=...``) at every orientation of
    :func:`cases.catalogue.grit_orientation_set` (0, 10, ..., 50 deg: one period of the hexagon);
    the calibration and verification use the mean (a 2D hexagon's critical force depends on how its
    widest section sits against the bond level, real grits lie at random orientations)."""
    t0 = time.perf_counter()

    def critical_force(layout):
        g = run_grit(layout, params, resolution, drop_fraction=drop_fraction)
        return float(g.critical_line_force * layout.specimen.thickness_mm), {}

    rows = orientation_mean(case, critical_force, angles_deg)["per_angle"]
    return GritMean([r["angle_deg"] for r in rows], [r["critical_force_n"] for r in rows], time.perf_counter() - t0)
