"""One FEM virtual test, from its checked inputs to the :class:`cases.ResultRecord`.

:func:`run` is the function ``fem.api.run`` fronts; it lives here, below the front door, so that the
calibration (:mod:`fem.calibrate`) can run tests without importing :mod:`fem.api`, which imports it.

Bad input raises ValueError (:class:`fem.errors.FEMInputError`) naming the
field, the value and what is allowed, before any mesh is built.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from cases import Layout, ResultRecord, get_layout, outdir

from . import params as params_mod
from .errors import FEMInputError
from .mesh import RESOLUTIONS

TESTS = ("bend", "grit_shear")


def versions() -> dict:
    """The versions of the libraries that compute a run, for the record's provenance."""
    import meshio
    import scipy
    import skfem
    import triangle

    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "scikit-fem": skfem.__version__, "triangle": getattr(triangle, "__version__", "?"),
            "meshio": meshio.__version__}


def _check(layout, test, resolution, seed):
    if test not in TESTS:
        extra = " (compression is not implemented in fem yet)" if test == "compression" else ""
        raise FEMInputError(f"test = {test!r}: allowed {list(TESTS)}{extra}")
    if resolution not in RESOLUTIONS:
        raise FEMInputError(f"resolution = {resolution!r}: allowed {list(RESOLUTIONS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise FEMInputError(f"seed = {seed!r}: must be an integer (the FEM is deterministic; it is recorded)")
    if isinstance(layout, str):
        layout = get_layout(layout)
    if not isinstance(layout, Layout):
        raise FEMInputError(f"layout = {layout!r}: expected a cases.Layout or a case name / spec string")
    if test == "grit_shear" and not (layout.allow_surface_cut and len(layout.grains) == 1):
        raise FEMInputError(f"test = 'grit_shear' needs a grit layout (one exposed grain); got {layout.name!r}")
    if test == "bend" and layout.allow_surface_cut:
        raise FEMInputError(f"test = 'bend' needs a bend layout; {layout.name!r} is a grit block")
    h = RESOLUTIONS[resolution]["h_grain"]
    layout.check_resolvable(h, f"the FEM at {resolution} (elements of {h:g} mm at grains, fem/mesh.py)")
    return layout


def run(layout, test="bend", resolution="coarse", seed=0, params=None, out_dir=None, progress=True,
        vtk=True) -> ResultRecord:
    """Run one virtual test and return (and, with ``out_dir``, save) its ResultRecord.

    ``params``: None (the shipped fem/params/default.json), a path, or a dict.
    ``out_dir``: writes ``result.json`` and, if ``vtk``, ``fem.pvd`` + ``fem_NNNN.vtu``, through
    :func:`cases.outdir.writer` (one writer, refused with OutputBusyError while another run holds it; staged in
    ``out_dir/.dtrs-staging`` and committed as one set when complete).
    """
    layout = _check(layout, test, resolution, seed)
    p, source = params_mod.load(params)
    if out_dir is not None and not outdir.is_held_staging(out_dir):
        # a direct call: one writer, the run staged and committed as one set (cases/outdir.py), as the CLI's
        # runs are; the runner and the store hold the folder themselves and pass their staging folder
        with outdir.writer(out_dir, what="out_dir") as held:
            rec = run(layout, test, resolution, seed, params, held.begin(), progress, vtk)
            held.commit()
        return rec
    t0 = time.perf_counter()
    writer = None
    if out_dir is not None and vtk:
        from .vtk import VTKSeries  # meshio only where files are written

        writer = VTKSeries(out_dir, None)
    if test == "bend":
        rec = _run_bend(layout, p, resolution, progress, writer)
    else:
        rec = _run_grit(layout, p, resolution, progress, writer)
    rec.wall_s = time.perf_counter() - t0
    rec.seed = int(seed)
    rec.params_hash = params_mod.params_hash(p)
    rec.params_source = source
    rec.versions = versions()
    rec.validate()
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        rec.save(Path(out_dir) / "result.json")
    return rec


class _Frames:
    """Write VTK frames sparingly: every ``spacing`` of travel, or when the summed damage has grown
    by a quarter since the last frame; at most ``max_frames`` (the final state is written apart)."""

    def __init__(self, writer, spacing, max_frames: int = 40):
        self.writer, self.spacing, self.max_frames = writer, spacing, max_frames
        self.last_t, self.last_d = -np.inf, 0.0

    def __call__(self, k, model, info, res, t=None):
        if self.writer is None:
            return
        if self.writer.fmesh is None:
            self.writer.fmesh = res.fmesh
        t = res.travel_mm[-1] if t is None else t
        dsum = float(np.sum(model.damage)) + (float(np.sum(model.coh_damage)) if model.coh_damage is not None else 0)
        if len(self.writer.entries) >= self.max_frames:
            return
        if t - self.last_t >= self.spacing or dsum > 1.25 * self.last_d + 1.0:
            self.writer.write(t, model)
            self.last_t, self.last_d = t, dsum


def _run_bend(layout, p, resolution, progress, writer) -> ResultRecord:
    from .bend import run_bend

    sp = layout.specimen
    f_est = 2.0 * sp.height_mm**2 * p["matrix"]["ft_mpa"] / (3.0 * sp.span_mm)
    frames = _Frames(writer, spacing=0.1 * f_est / 600.0)
    order = DebondOrder()

    def on_step(k, model, info, res):
        frames(k, model, info, res)
        order(k, model, info, res)

    res = run_bend(layout, p, resolution, progress=progress, on_step=on_step)
    res.debond_order, res.onset_index = order.events, order.onset_index
    if writer is not None:
        writer.write(res.travel_mm[-1], res.model)  # the final state, always
    return _run_bend_record(layout, p, res, resolution)


class DebondOrder:
    """The debonding sequence: (grain, pin travel mm, line force N/mm) when each grain first counts as
    debonded (:meth:`fem.cohesive.CohesiveOperator.debonded_grains`), in the order it happened; and
    ``onset_index``, the last recorded point before any damage (an interface point with D > 0 or a
    matrix element with d > 0), the end of the elastic stiffness window."""

    def __init__(self):
        self.events: list[dict] = []
        self._seen: set[int] = set()
        self.onset_index: int | None = None

    def __call__(self, k, model, info, res):
        if self.onset_index is None:
            damaged = (model.damage.size and float(model.damage.max()) > 0.0) or (
                model.coh_damage is not None and model.coh_damage.size and float(model.coh_damage.max()) > 0.0)
            if damaged:
                self.onset_index = len(res.travel_mm) - 2
        if model.cohesive is None or model.coh_damage is None:
            return
        for g in model.cohesive.debonded_grains(model.coh_damage):
            if g not in self._seen:
                self._seen.add(g)
                self.events.append({"grain": int(g), "travel_mm": float(res.travel_mm[-1]),
                                    "line_force_n_per_mm": float(res.line_force_n_per_mm[-1])})


def _run_bend_record(layout, p, res, resolution) -> ResultRecord:
    """The ResultRecord of a finished :func:`fem.bend.run_bend`."""
    from cases.result import STIFFNESS_WINDOW_RULE, secant_stiffness, stiffness_window_forces

    from .post import crack_branches_mm, crack_path_mm, crack_points_mm, initial_stiffness

    sp = layout.specimen
    b = sp.thickness_mm
    f3d = [float(f * b) for f in res.line_force_n_per_mm]
    peak_line = res.peak_line_force
    model, fmesh = res.model, res.fmesh
    points = crack_points_mm(model, fmesh)
    path, spread = crack_path_mm(points)
    branches = crack_branches_mm(points)
    debonded = model.cohesive.debonded_grains(model.coh_damage) if model.cohesive is not None else []
    ipeak = int(np.argmax(res.line_force_n_per_mm))
    onset = getattr(res, "onset_index", None)
    onset_n = f3d[onset] if onset is not None and onset < ipeak else None
    lo_n, hi_n = stiffness_window_forces(peak_line * b, onset_n)
    k_pin = secant_stiffness(res.travel_mm, f3d, lo_n, hi_n)
    k_gauge = secant_stiffness(res.gauge_mm, f3d, lo_n, hi_n)
    window = {"lo_force_n": lo_n, "hi_force_n": hi_n, "rule": STIFFNESS_WINDOW_RULE,
              "damage_onset_force_n": onset_n,
              "points_in_window": int(np.count_nonzero((np.array(f3d[: ipeak + 1]) >= lo_n)
                                                       & (np.array(f3d[: ipeak + 1]) <= hi_n)))}
    return ResultRecord(
        test="bend", solver="fem", case=layout.label, resolution=_res_name(resolution),
        layout_hash=layout.content_hash(), thickness_mm=b,
        deflection_mm=[float(x) for x in res.travel_mm], force_n=f3d,
        peak_force_n=float(peak_line * b), trs_mpa=float(sp.trs_from_line_force_mpa(peak_line)),
        stiffness_n_per_mm=k_pin, stiffness_definition="load_pin_travel", stiffness_window=window,
        crack_path_mm=path, debonded_grains=debonded,
        extra={
            "stiffness_midspan_gauge_n_per_mm": k_gauge,
            # the legacy definition (10-40 % of the peak), kept beside the record's elastic window
            "stiffness_10_40_pct_n_per_mm": initial_stiffness(res.travel_mm, f3d),
            "midspan_gauge_mm": [float(x) for x in res.gauge_mm],
            "peak_travel_mm": float(res.travel_mm[ipeak]),
            "termination": res.termination,
            "imex_capped_steps": int(getattr(res, "imex_capped_steps", 0)),
            "steps": len(res.travel_mm) - 1,
            "debond_order": [dict(e, force_n=e["line_force_n_per_mm"] * b)
                             for e in getattr(res, "debond_order", [])],
            "crack_path_spread_mm": spread,
            "crack_branches_mm": branches,
            "crack_branches_definition": "connected groups of crack points (link 0.3 mm), largest first; "
                                         "crack_path_mm averages all of them",
            "mesh": {k: v for k, v in fmesh.stats.items() if k != "cut_grains"},
            "elastic_only_elements": int(getattr(model, "elastic_only_elements", 0)),
            "line_force_unit": "force_n = line force (N/mm) x thickness_mm",
            "units_inside": "mm, N, MPa",
            "linear_solver": model.linear.name,
            "step_solves": int(res.solves),
            "factorizations": int(res.factorizations),
            "fallbacks_to_superlu": int(model.linear.fallbacks),
            "solve_s": float(sum(s["solve_s"] for s in res.steps)),
            "assemble_s": float(sum(s["assemble_s"] for s in res.steps)),
        },
    )


def _run_grit(layout, p, resolution, progress, writer) -> ResultRecord:
    from .grit import run_grit

    def on_step(k, model, info, res):
        if writer is not None:
            if writer.fmesh is None:
                writer.fmesh = res.fmesh
            writer.write(res.push_mm[-1], model)

    res = run_grit(layout, p, resolution, progress=progress, on_step=on_step)
    b = layout.specimen.thickness_mm
    f3d = [float(f * b) for f in res.line_force_n_per_mm]
    debonded = res.model.cohesive.debonded_grains(res.model.coh_damage)
    return ResultRecord(
        test="grit_shear", solver="fem", case=layout.label, resolution=_res_name(resolution),
        layout_hash=layout.content_hash(), thickness_mm=b, deflection_mm=[float(x) for x in res.push_mm],
        force_n=f3d, peak_force_n=float(max(f3d)), critical_force_n=float(res.critical_line_force * b),
        debonded_grains=debonded,
        extra={"critical_definition": "first drop of the push force (paper, Fig. 1d)",
               "push_height_mm": res.model.push_height_mm, "termination": res.termination,
               "deflection": "pusher travel (mm)"},
    )


def _res_name(resolution) -> str:
    return resolution if isinstance(resolution, str) else "coarse"
