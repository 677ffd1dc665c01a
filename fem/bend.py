"""Three-point bending of a layout: model assembly, adaptive loading, results.

The loading pin (rigid cylinder, radius ``pin_radius_mm``) travels down by
delta; the two supports are fixed rigid cylinders; all three touch the bar
through frictionless penalty contact (:mod:`fem.contact`). One horizontal
DOF (the node under the loading pin) is fixed to remove the rigid-body
translation that frictionless contact leaves free.

Adaptive steps (``step_control="proportional"``, the default): the IMEX
damage gap of a step grows about linearly with the step, so a rejected step
is retried at 0.8 x bound / gap of its size (between 0.1x and 0.5x) and an
accepted one sets the next step the same way (between 0.5x and 1.5x; no
growth after more than 6 Newton iterations); ``"halving"`` is the earlier
controller (halve on rejection, grow 1.5x below a quarter of the bound);
measured differences in docs/model-fem.md. Near the peak the step is small. A step
that fails at the smallest size stops the run with
:class:`fem.errors.FEMConvergenceError` -- unless the matrix crack was
running unstably (snap-back of a brittle bar under pin-travel control: the
bar breaks, as in the lab), which ends the test and is recorded as
``termination = "unstable_crack_growth"``.

Results per step: pin travel (mm), line force on the loading pin (N/mm),
midspan gauge (bottom-face deflection at midspan relative to the supports).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from cases import Layout

from .contact import ContactOperator, RigidPin
from .errors import FEMConvergenceError
from .mesh import FEMMesh, build_mesh
from .operators import material_operators
from .models import crack_band_exponential
from .solve import Model

log = logging.getLogger(__name__)


@dataclass
class BendResult:
    travel_mm: list = field(default_factory=list)
    gauge_mm: list = field(default_factory=list)
    line_force_n_per_mm: list = field(default_factory=list)
    termination: str = ""
    steps: list = field(default_factory=list)  # per-step stats
    model: Model | None = None
    fmesh: FEMMesh | None = None
    wall_s: float = 0.0
    solves: int = 0  # load-step solutions tried, rejected ones included
    factorizations: int = 0  # of the tried steps, rejected ones included

    @property
    def peak_line_force(self) -> float:
        return float(max(self.line_force_n_per_mm)) if self.line_force_n_per_mm else 0.0


def build_bend_model(layout: Layout, params: dict, resolution="coarse", fracture: bool = True,
                     fmesh: FEMMesh | None = None, solver: str = "auto",
                     model_options: dict | None = None) -> tuple[Model, FEMMesh]:
    """The bend model of a layout; ``model_options``: extra :class:`fem.solve.Model` fields
    (``reuse_factorization``, ``pcg_maxiter``, ``nonlocal_method``, ...)."""
    from .linsolve import resolve

    resolve(solver)  # an unknown or missing backend is refused before the mesh is built
    sp = layout.specimen
    fmesh = fmesh or build_mesh(layout, resolution)
    mesh = fmesh.mesh
    bulk, coh, is_matrix = material_operators(fmesh, params, layout)
    mat = params["matrix"]
    pins = []
    centres = sp.pin_centres_mm()
    r = sp.pin_radius_mm
    for name, (cx, cy) in centres.items():
        y_face = sp.height_mm if name == "load" else 0.0
        nodes, w = fmesh.boundary_nodes(y_face, (cx - r, cx + r))
        direction = np.array([0.0, -1.0]) if name == "load" else np.zeros(2)
        pins.append(RigidPin(name, np.array([cx, cy]), r, nodes, w, direction))
    kp = params["contact"]["penalty_factor"] * mat["e_mpa"] / fmesh.sizes["h_contact"]
    contact = ContactOperator(pins, mesh.p, kp, bulk.ndofs, smoothing_mm=1e-3 * fmesh.sizes["h_contact"])
    top, _ = fmesh.boundary_nodes(sp.height_mm)
    j = top[np.argmin(np.abs(mesh.p[0, top] - sp.midspan_x_mm))]
    dirichlet = np.array([2 * j])
    cb = crack_band_exponential(mat["e_mpa"], mat["ft_mpa"], mat["gc_n_per_mm"],
                                mat["nonlocal_length_mm"]) if fracture else None
    model = Model(bulk=bulk, cohesive=coh, contact=contact, crack_band=cb, matrix_mask=is_matrix,
                  element_size_mm=fmesh.element_size_mm(), dirichlet_dofs=dirichlet,
                  dirichlet_values=lambda control: np.zeros(1), solver=solver, **(model_options or {}))
    return model, fmesh


def gauge_nodes(fmesh: FEMMesh, layout: Layout) -> tuple[int, int, int]:
    """Bottom-face nodes at midspan and at the two support contact points."""
    sp = layout.specimen
    bottom, _ = fmesh.boundary_nodes(0.0)
    x = fmesh.mesh.p[0, bottom]
    pick = lambda x0: int(bottom[np.argmin(np.abs(x - x0))])  # noqa: E731
    return pick(sp.midspan_x_mm), pick(sp.support_x_mm[0]), pick(sp.support_x_mm[1])


def run_bend(layout: Layout, params: dict, resolution="coarse", fracture: bool = True, progress: bool = False,
             on_step=None, max_travel_factor: float = 4.0, drop_fraction: float = 0.5, solver: str = "auto",
             fmesh: FEMMesh | None = None, elastic_travel_mm: float | None = None,
             damage_step_tol: float = 0.02, interface_step_tol: float = 0.3, min_step_fraction: float = 5e-5,
             max_steps: int = 2000, broken_fraction: float = 0.8, jump_restores_step: bool = True,
             model_options: dict | None = None, step_control: str = "proportional") -> BendResult:
    """Load the bar by pin travel until the force drops below ``drop_fraction`` of the peak.

    ``fracture=False`` (or ``elastic_travel_mm``): an elastic run to that travel
    in a few steps (for stiffness checks). ``on_step(k, model, info, record)``
    is called after every converged step (VTK output).
    """
    if step_control not in ("halving", "proportional"):
        raise ValueError(f"step_control = {step_control!r}: allowed ['halving', 'proportional']")
    proportional = step_control == "proportional"
    t_start = time.perf_counter()
    model, fmesh = build_bend_model(layout, params, resolution, fracture=fracture, fmesh=fmesh, solver=solver,
                                    model_options=model_options)
    sp = layout.specimen
    mid, sl, sr = gauge_nodes(fmesh, layout)
    res = BendResult(model=model, fmesh=fmesh)

    def record(u, info, travel, st):
        f = float(info["pin_forces"]["load"][1])
        g = -(u[2 * mid + 1] - 0.5 * (u[2 * sl + 1] + u[2 * sr + 1]))
        res.travel_mm.append(float(travel))
        res.gauge_mm.append(float(g))
        res.line_force_n_per_mm.append(f)
        res.steps.append(dict(travel_mm=float(travel), iterations=st.iterations, factorizations=st.factorizations,
                              pcg_iterations=st.pcg_iterations,
                              assemble_s=st.assemble_s,
                              solve_s=st.solve_s, residual=st.residual))
        return f

    mat = params["matrix"]
    # elastic estimate of the peak travel: beam-theory force at the matrix strength over the
    # first step's stiffness (only to size the steps; it never enters a result)
    f_est = 2.0 * sp.height_mm**2 * mat["ft_mpa"] / (3.0 * sp.span_mm)
    t0 = 1e-3 * sp.height_mm
    ok, u, info, st = model.solve_step({"load": t0})
    if not ok:
        raise FEMConvergenceError(f"bend: the first (elastic) step at travel {t0} mm did not converge "
                                  f"(residual {st.residual:.3g})")
    res.travel_mm.append(0.0), res.gauge_mm.append(0.0), res.line_force_n_per_mm.append(0.0)
    model.commit(u, info)
    f0 = record(u, info, t0, st)
    k0 = f0 / t0
    if on_step:
        on_step(len(res.travel_mm) - 1, model, info, res)
    if elastic_travel_mm is not None or not fracture:
        target = elastic_travel_mm if elastic_travel_mm is not None else f_est / k0
        for trav in np.linspace(t0, target, 4)[1:]:
            ok, u, info, st = model.solve_step({"load": float(trav)}, u0=model.u * (trav / res.travel_mm[-1]))
            if not ok:
                raise FEMConvergenceError(f"bend (elastic): step at travel {trav:.4g} mm did not converge")
            model.commit(u, info)
            record(u, info, trav, st)
        res.termination = "elastic"
        res.wall_s = time.perf_counter() - t_start
        return res

    travel_peak_est = f_est / k0
    d_max = travel_peak_est / 12.0
    d_min = travel_peak_est * min_step_fraction
    dstep = d_max
    travel = t0
    last_dstep = t0
    peak = f0
    u_prev, travel_prev = np.zeros_like(model.u), 0.0
    res.imex_capped_steps = 0
    rejected_err = None
    rejected_dstep = None
    jump = False
    bar = _progress(progress, travel_peak_est)
    try:
        while True:
            trial = travel + dstep
            model.set_explicit(dstep / last_dstep)
            # linear extrapolation of the last increment as predictor
            guess = model.u + (model.u - u_prev) * (dstep / (travel - travel_prev))
            ok, u, info, st = model.solve_step({"load": trial}, u0=guess)
            res.solves += 1
            res.factorizations += st.factorizations
            at_min = dstep <= d_min * 1.01
            err = 0.0
            if ok:
                implicit = model.implicit_histories(u)
                err = imex_error(model, implicit, damage_step_tol / interface_step_tol)
                # a gap that does not shrink with the step is a local snap-back (a cohesive point or
                # an element whose damage jumps whatever the step), not a discretisation error:
                # accept it instead of halving down to the smallest step
                jump = rejected_err is not None and err > 0.7 * rejected_err
                if err > damage_step_tol and not at_min and not jump:
                    rejected_err = err
                    if rejected_dstep is None or proportional:
                        rejected_dstep = dstep
                    ok = False
                else:
                    rejected_err = None
            if not ok:
                log.info("bend: step to %.6g mm rejected (converged=%s, iterations %d, residual %.3g, "
                         "imex damage error %.3g)", trial, st.residual < model.tol, st.iterations, st.residual, err)
                if at_min and res.line_force_n_per_mm[-1] < broken_fraction * peak:
                    # past the peak, the cracked bar has separated: the pins can no longer hold it
                    res.termination = "broken_after_peak"
                    break
                if at_min:
                    raise FEMConvergenceError(
                        f"bend: load step at pin travel {trial:.5g} mm did not converge at the smallest step "
                        f"{dstep:.3g} mm (relative residual {st.residual:.3g} after {st.iterations} iterations, "
                        f"tolerance {model.tol:g})"
                    )
                shrink = 0.5
                if proportional and err > damage_step_tol:
                    # the IMEX gap grows about linearly with the step: aim at 0.8 of the bound
                    shrink = min(0.5, max(0.1, 0.8 * damage_step_tol / err))
                dstep = max(shrink * dstep, d_min)
                continue
            if err > damage_step_tol:
                res.imex_capped_steps += 1
            u_prev, travel_prev = model.u, travel
            model.commit(u, info, implicit)
            travel = trial
            last_dstep = dstep
            f = record(u, info, travel, st)
            res.steps[-1]["imex_error"] = err
            if on_step:
                on_step(len(res.travel_mm) - 1, model, info, res)
            if bar is not None:
                bar.update(max(0.0, min(travel, bar.total) - bar.n))
                bar.set_postfix(force=f"{f:.4g} N/mm", it=st.iterations)
            peak = max(peak, f)
            if f < drop_fraction * peak:
                res.termination = "force_drop"
                break
            if travel > max_travel_factor * travel_peak_est:
                raise FEMConvergenceError(
                    f"bend: no peak up to pin travel {travel:.4g} mm ({max_travel_factor} x the elastic estimate "
                    f"{travel_peak_est:.4g} mm); check the strengths"
                )
            if len(res.travel_mm) > max_steps:
                raise FEMConvergenceError(f"bend: {max_steps} load steps without the force dropping to "
                                          f"{drop_fraction} x peak; last travel {travel:.4g} mm")
            if jump and jump_restores_step:
                # the gap did not shrink with the step: a local snap-back, not a discretisation error;
                # go on with the step that was tried (first; with proportional control: last) instead
                dstep = rejected_dstep
            elif proportional:
                g = 1.5 if err <= 0 else min(1.5, max(0.5, 0.8 * damage_step_tol / err))
                if st.iterations > 6:
                    g = min(g, 1.0)
                dstep = min(max(g * dstep, d_min), d_max)
            elif err < 0.25 * damage_step_tol and st.iterations <= 6:
                dstep = min(1.5 * dstep, d_max)
            elif err > 0.7 * damage_step_tol:
                dstep = max(0.5 * dstep, d_min)
            rejected_dstep = None
    finally:
        if bar is not None:
            bar.close()
    res.wall_s = time.perf_counter() - t_start
    return res


def imex_error(model: Model, implicit, interface_weight: float = 1.0) -> float:
    """Largest gap between the explicit (extrapolated) and the implicit damage of a step.

    The interface gap counts ``interface_weight`` times (interfaces may run
    with a looser bound than the matrix: interface_weight = bulk tol / interface tol)."""
    kappa, d, coh = implicit
    err = float(np.max(np.abs(d - model.damage_explicit))) if d.size else 0.0
    if coh is not None and coh.size:
        err = max(err, interface_weight * float(np.max(np.abs(coh - model.coh_explicit))))
    return err


def _progress(progress: bool, total: float):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="mm", desc="fem bend", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} mm {postfix}")
