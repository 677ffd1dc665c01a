"""`dtrs diagnose`: from measured rows to a diagnosis (runs, uncertainty, selection, gain, rerun).

Steps (docs/diagnosis.md):

1. rows: the measured rows of a quantity this module can model (:data:`MODELLED`); calibration
   targets of the solver's parameter file are reported but kept out of the test (they agree by
   construction); the rest are listed as not modelled.
2. the baseline on every case, at ``layout_seeds`` layouts of the case's recipe (the lab's grain
   placement is unknown; a grit case: its six orientations): the mean is the prediction, its
   uncertainty std / sqrt(K) (plus std / sqrt(n) where the row reports no std);
   the numerical uncertainty from a rerun of ``refine_cases`` cases one resolution finer.
3. screening: every mechanism at its grid (:data:`compare.diagnose.screen.SCREEN_GRID`) on
   every case, a surrogate per mechanism.
4. the selection and the held-out gain (:mod:`compare.diagnose.stats`).
5. the full rerun of the chosen cause at its fitted value on every case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cases import CasesError, get_layout
from cases.mechanisms import MECHANISMS, extend
from cases.measured import Measurement
from cases.spec import format_spec, parse_spec

from . import stats
from .runs import base_constants, model_run, run_inputs, solver_params
from .screen import SCREEN_GRID, Surrogate, theta_nodes


class DiagnoseError(CasesError):
    """Bad input to the diagnosis (found before any run)."""


#: measured quantity -> (test, record field)
MODELLED = {"trs_mpa": ("bend", "trs_mpa"), "stiffness_n_per_mm": ("bend", "stiffness_n_per_mm"),
            "critical_force_n": ("grit_shear", "critical_force_n")}

#: the parameter files' calibration targets as measured rows (case, quantity)
CALIBRATION_ROWS = {
    "fem": {("matrix", "e_gpa"), ("matrix", "trs_mpa"), ("grit-h230", "critical_force_n")},
    # dem/params/default.json: fit_ucs false, grit H = 280 um a verification (dem/calibrate.py)
    "dem": {("matrix", "e_gpa"), ("matrix", "trs_mpa"), ("grit-h230", "critical_force_n")},
}
FINER = {"coarse": "default", "default": "fine"}


@dataclass
class Row:
    case: str
    quantity: str
    value: float
    sem: float | None
    source: str
    test: str
    field: str
    role: str = "test"  # "test" or "calibration"
    n: int | None = None
    reported_std: float | None = None
    baseline: float = float("nan")
    s_layout: float = 0.0
    s_num: float = 0.0
    layouts: list = field(default_factory=list)  # baseline values per layout seed


def _seeded_specs(case: str, k: int, grit_orientations: bool = True) -> list[str]:
    """The case and k - 1 further layouts of its recipe (random and mix specs: other seeds); a grit case
    and its other orientations (``grit_orientations``)."""
    lay = get_layout(case)
    spec = lay.spec or case
    try:
        p = parse_spec(spec)
    except CasesError:
        return [case]
    if p.kind == "grit" and grit_orientations:
        # a grit test's unknown layout is its orientation: always the set the calibration averages over (the
        # model's grit force is defined as that mean)
        from cases.generators import GRIT_ANGLES_DEG

        base = {q: v for q, v in p.params.items() if q != "angle_deg"}
        first = float(p.params.get("angle_deg", 0.0))
        return [case] + [format_spec(type(p)("grit", {**base, "angle_deg": float(a)})) for a in GRIT_ANGLES_DEG
                         if abs(float(a) - first) > 1e-9]
    if p.kind not in ("random", "mix"):
        return [case]
    seed = int(p.params.get("seed", 0))
    out = [case]
    for j in range(1, k):
        q = dict(p.params)
        q["seed"] = seed + 7919 * j  # far from the neighbouring seeds a user would list as other cases
        out.append(format_spec(type(p)(p.kind, q)))
    return out


def _value(rec, fld: str) -> float:
    v = getattr(rec, fld)
    if v is None or not math.isfinite(v):
        raise RuntimeError(f"run of {rec.case}: {fld} is {v!r}")
    return float(v)


# ------------------------------------------------------------------ running
def _job(job):
    """One model run (module level so that dask can ship it): (the record's value, the extension's fixture
    compliance lever or None, whether the store already held the run)."""
    case, mech, theta, solver, test, resolution, store, fld = job
    lay, params, ext = run_inputs(get_layout(case), mech, theta, solver, resolution)
    rec, reused = model_run(lay, solver, test, resolution, params, store)
    return _value(rec, fld), (None if ext is None else ext.levers.fixture_compliance_factor), reused


def run_jobs(jobs: list, scheduler: str | None = None, workers: int | None = None, progress: bool = True,
             scratch_root: str | Path = ".") -> list:
    """Values of the jobs in order: in this process, on a local dask cluster (workers > 1, its scratch space
    in ``scratch_root/.dask-scratch``) or at scheduler."""
    if not jobs:
        return []
    if scheduler is None and (workers or 1) <= 1:
        out = []
        for k, j in enumerate(jobs, 1):
            out.append(_job(j))
            if progress:
                print(f"  run {k}/{len(jobs)}: {j[0]} {j[1] or 'baseline'} {j[2] if j[2] is not None else ''}",
                      flush=True)
        return out
    from dask.distributed import Client

    from compare.sweep import local_cluster

    cluster = None
    if scheduler is None:
        cluster = local_cluster(workers, scratch_root)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futs = client.map(_job, jobs, pure=False)
        return client.gather(futs)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _no_op(layout, mech, theta, solver, params, resolution) -> bool:
    ext = extend(layout, mech, theta, base_constants(solver, params, resolution))
    lv = ext.levers
    return (ext.layout == layout and lv.interface_stiffness_factor == 1.0 and lv.matrix_modulus_factor == 1.0
            and lv.fixture_compliance_factor == 0.0)


#: adaptive screening: mechanisms whose first-stage (far-end, linear surrogate) single p-value is below LEAD_P
#: are the leading candidates, at most LEAD_MAX of them by score; only they get the rest of the grid
LEAD_P = 0.2
LEAD_MAX = 2


def leading_candidates(selection) -> list[str]:
    """The adaptive screening's leading candidates of a first selection: single p below LEAD_P, best score first,
    at most LEAD_MAX."""
    lead = sorted((c for c in selection.candidates if c.p_single < LEAD_P), key=lambda c: -c.score)
    return [c.name for c in lead[:LEAD_MAX]]


def _nodes(m: str, screen: str) -> np.ndarray:
    if screen == "all":
        return theta_nodes(m)
    return np.array(sorted((MECHANISMS[m].fitted.null, float(SCREEN_GRID[m][-1]))), float)


SCREENS = ("all", "far", "adaptive")


def _separability(b, sigma, surrogates) -> dict:
    """Which mechanisms these rows can tell apart: each mechanism's effect at the far end of its screening grid
    (its screened runs) against the null and against every other mechanism fitted to it
    (:func:`compare.diagnose.stats.separability`); pairs whose mimic is below the verdict's ambiguity bar."""
    truth = {}
    for m, s in surrogates.items():
        far = int(np.argmin(np.abs(s.nodes - float(SCREEN_GRID[m][-1]))))
        truth[m] = b * (1.0 + s.rel[far])
    r = stats.separability(truth, b, sigma, surrogates)
    r["at"] = {m: float(SCREEN_GRID[m][-1]) for m in surrogates}
    r["cannot_tell_apart"] = [[a, m] for a in truth for m in truth
                              if m != a and r["mimic"][a][m] < stats.AMBIGUOUS_DCHI2]
    r["bar"] = stats.AMBIGUOUS_DCHI2
    return r


def _screen_jobs(rows, m, values, solver, params, resolution, store, where):
    """Screening jobs of mechanism m at the given values on every test row (a run that cannot change a case
    is skipped: its effect is zero)."""
    jobs = []
    for v in values:
        if v == MECHANISMS[m].fitted.null:
            continue
        for k, r in enumerate(rows):
            if r.role != "test":
                continue
            if _no_op(get_layout(r.case), m, float(v), solver, params, resolution):
                continue
            jobs.append((r.case, m, float(v), solver, r.test, resolution, str(store), r.field))
            where.append(("scr", m, float(v), k))
    return jobs


# ------------------------------------------------------------------ features
FEATURES = ("concentration_pct", "mean_size_um", "tensile_face_distance_mm", "nearest_neighbour_mean_mm")


def layout_features(case) -> list[float]:
    """The catch-all's features of a case (a name, a spec or a Layout): FEATURES, in that order."""
    lay = case if not isinstance(case, str) else get_layout(case)
    s = lay.summary()
    if lay.count == 0:
        return [0.0, 0.0, lay.specimen.height_mm, lay.specimen.length_mm]
    return [s["concentration_pct"], float(np.mean([g.size_um for g in lay.grains])),
            s["tensile_face_distance_mm"] or lay.specimen.height_mm,
            s["nearest_neighbour_mean_mm"] or lay.specimen.length_mm]


# ------------------------------------------------------------------ the run
@dataclass
class Diagnosis:
    solver: str
    resolution: str
    rows: list[Row]
    not_modelled: list[dict]
    selection: stats.Selection | None
    surrogates: dict
    gain: dict
    rerun: dict
    notes: list[str]
    settings: dict
    runs: dict = field(default_factory=dict)  # model_runs, reused (found in the store), computed
    separability: dict = field(default_factory=dict)


def prepare_rows(measured: list[Measurement], solver: str, assumed_cv: float | None) -> tuple[list[Row], list[dict]]:
    rows, skipped = [], []
    for m in measured:
        if m.quantity not in MODELLED:
            skipped.append({"case": m.case, "quantity": m.quantity, "why": "not a quantity the diagnosis models "
                                                                          f"(allowed {list(MODELLED)})"})
            continue
        test, fld = MODELLED[m.quantity]
        sem = m.sem
        if sem is None and assumed_cv is not None:
            sem = assumed_cv * abs(m.value) / math.sqrt(m.n or 1)
        role = "calibration" if (m.case, m.quantity) in CALIBRATION_ROWS.get(solver, set()) else "test"
        rows.append(Row(m.case, m.quantity, m.value, sem, m.source, test, fld, role, n=m.n, reported_std=m.std))
    return rows, skipped


def diagnose(measured: list[Measurement], solver: str = "fem", resolution: str = "coarse", store: str | Path = ".",
             mechanisms: list[str] | None = None, layout_seeds: int = 2, refine_cases: int = 1,
             assumed_cv: float | None = None, scheduler: str | None = None, workers: int | None = None,
             bootstrap: int = stats.BOOTSTRAP, seed: int = 0, progress: bool = True, screen: str = "adaptive",
             numerical_rel: float | None = None, grit_orientations: bool = True,
             scratch_root: str | Path | None = None) -> Diagnosis:
    """The whole diagnosis of measured rows (see the module docstring); ``screen``: "all" runs every value of
    the screening grid, "far" only its far end (a linear surrogate, half the screening runs), "adaptive" the far
    end first and the rest of the grid only for the leading candidates (:data:`LEAD_P`, :data:`LEAD_MAX`);
    ``scratch_root``:
    where a local dask cluster keeps its scratch space (``scratch_root/.dask-scratch``; default the store)."""
    if screen not in SCREENS:
        raise DiagnoseError(f"screen = {screen!r}: allowed {list(SCREENS)}")
    if solver not in ("fem", "dem"):
        raise DiagnoseError(f"solver = {solver!r}: allowed ['dem', 'fem']")
    mechanisms = list(MECHANISMS) if mechanisms is None else list(mechanisms)
    for m in mechanisms:
        if m not in MECHANISMS:
            raise DiagnoseError(f"mechanism {m!r}: not in the catalogue; allowed {list(MECHANISMS)}")
    if isinstance(layout_seeds, bool) or not isinstance(layout_seeds, int) or layout_seeds < 1:
        raise DiagnoseError(f"layout_seeds = {layout_seeds!r}: allowed an integer >= 1")
    if isinstance(refine_cases, bool) or not isinstance(refine_cases, int) or refine_cases < 0:
        raise DiagnoseError(f"refine_cases = {refine_cases!r}: allowed an integer >= 0")
    if numerical_rel is not None and not (0 <= numerical_rel < 1):
        raise DiagnoseError(f"numerical_rel = {numerical_rel!r}: allowed a number in [0, 1)")
    if numerical_rel is not None:
        refine_cases = 0
    if assumed_cv is not None and not (0 < assumed_cv < 1):
        raise DiagnoseError(f"assumed_cv = {assumed_cv!r}: allowed a number in (0, 1)")
    rows, skipped = prepare_rows(measured, solver, assumed_cv)
    notes = []
    test_rows = [r for r in rows if r.role == "test"]
    if not test_rows:
        raise DiagnoseError("no measured row the diagnosis can test: every modelled row is a calibration target "
                            f"of the {solver} parameter file, or no row has a modelled quantity ({list(MODELLED)})")
    missing = [r for r in test_rows if r.sem is None]
    if missing:
        notes.append(f"{len(missing)} row(s) report no scatter (std or n empty): their measurement uncertainty is "
                     "taken as 0, so the test rests on the numerical and layout uncertainty alone; pass "
                     "--assumed-cv to state one")
    params = solver_params(solver, resolution)
    store = Path(store)
    rng = np.random.default_rng(seed)

    # 2. baseline at several layouts, numerical refinement
    jobs, where = [], []
    for k, r in enumerate(rows):
        if r.role != "test":
            continue  # a calibration target agrees by construction: not rerun, not tested
        for spec in _seeded_specs(r.case, layout_seeds, grit_orientations):
            jobs.append((spec, None, None, solver, r.test, resolution, str(store), r.field))
            where.append(k)
    refine = [k for k, r in enumerate(rows) if r.role == "test"][:refine_cases]
    if refine and resolution not in FINER:
        notes.append(f"no resolution finer than {resolution!r}: numerical uncertainty not estimated")
        refine = []
    for k in refine:
        jobs.append((rows[k].case, None, None, solver, rows[k].test, FINER[resolution], str(store), rows[k].field))
        where.append(("fine", k))
    # 3. screening jobs (adaptive: the far end first)
    first = "far" if screen == "adaptive" else screen
    nodes_of = {m: _nodes(m, first) for m in mechanisms}
    for m in mechanisms:
        jobs += _screen_jobs(rows, m, nodes_of[m], solver, params, resolution, store, where)
    needs_matrix = any(r.field == "stiffness_n_per_mm" for r in test_rows) and "stiff_matrix" in mechanisms
    if needs_matrix:
        jobs.append(("matrix", None, None, solver, "bend", resolution, str(store), "stiffness_n_per_mm"))
        where.append(("kmatrix",))
    if progress:
        print(f"diagnose: {len(jobs)} model runs (stored ones are reused) in {store}", flush=True)
    scratch_root = store if scratch_root is None else scratch_root
    values = run_jobs(jobs, scheduler, workers, progress, scratch_root)
    runs = {"model_runs": len(values), "reused": sum(1 for v in values if v[2])}

    k_matrix = None
    fine = {}
    screened = {}
    per_layout: dict[int, list[float]] = {}
    for w, (val, comp, _) in zip(where, values):
        if isinstance(w, int):
            per_layout.setdefault(w, []).append(val)
        elif w[0] == "fine":
            fine[w[1]] = val
        elif w[0] == "scr":
            screened[(w[1], w[2], w[3])] = (val, comp)
        else:
            k_matrix = val
    for k, r in enumerate(rows):
        if r.role != "test":
            continue
        r.layouts = per_layout[k]
        # the prediction of a mean over the lab's specimens (layouts unknown) is the ensemble mean; its
        # Monte-Carlo error std / sqrt(K); where the row reports no std, the lab mean's own layout scatter
        # std / sqrt(n) is added (the only handle on it)
        kk = len(per_layout[k])
        r.baseline = float(np.mean(per_layout[k]))
        if kk > 1:
            sd = float(np.std(per_layout[k], ddof=1))
            own = sd**2 / (r.n or 1) if r.reported_std is None else 0.0
            r.s_layout = math.sqrt(sd**2 / kk + own)
    rel_num = max((abs(fine[k] - rows[k].layouts[0]) / abs(rows[k].layouts[0]) for k in fine), default=0.0)
    if numerical_rel is not None:
        rel_num = numerical_rel
        notes.append(f"numerical uncertainty: {100 * rel_num:.2g} % of each value, as given (--numerical-rel)")
    for r in test_rows:
        r.s_num = rel_num * abs(r.baseline)
    if refine:
        notes.append(f"numerical uncertainty: {100 * rel_num:.2g} % of each value (largest relative change "
                     f"{resolution} -> {FINER[resolution]} over {len(refine)} case(s))")

    # surrogates on the test rows
    idx = [k for k, r in enumerate(rows) if r.role == "test"]

    def surrogate(m):
        nodes = nodes_of[m]
        rel = np.zeros((nodes.size, len(idx)))
        for a, v in enumerate(nodes):
            for c, k in enumerate(idx):
                if (m, float(v), k) in screened:
                    val, comp = screened[(m, float(v), k)]
                    if comp and rows[k].field == "stiffness_n_per_mm":
                        val = 1.0 / (1.0 / val + comp / k_matrix)
                    rel[a, c] = val / rows[k].layouts[0] - 1.0  # the effect on the first layout
        return Surrogate(m, nodes, rel)

    surrogates = {m: surrogate(m) for m in mechanisms}
    y = np.array([rows[k].value for k in idx])
    b = np.array([rows[k].baseline for k in idx])
    sig = np.array([math.sqrt((rows[k].sem or 0.0) ** 2 + rows[k].s_num ** 2 + rows[k].s_layout ** 2) for k in idx])
    if np.any(sig <= 0):
        bad = [rows[idx[i]].case for i in np.flatnonzero(sig <= 0)]
        raise DiagnoseError(f"rows {bad}: total uncertainty 0 (no scatter reported, one layout, no refinement); "
                            "pass --assumed-cv, --layout-seeds >= 2 or --refine-cases >= 1")
    feats = np.array([layout_features(rows[k].case) + [float(rows[k].quantity == q) for q in
                                                       sorted({rows[j].quantity for j in idx})[1:]] for k in idx])
    leading = []
    if screen == "adaptive" and mechanisms:
        # the first stage's selection on the linear surrogates picks the leading candidates; only they are
        # run at the rest of their grid (the final selection, its bootstrap and the gain use the result)
        first_sel = stats.select(y, b, sig, surrogates, feats, np.random.default_rng(seed), bootstrap)
        leading = leading_candidates(first_sel)
        where2 = []
        jobs2 = []
        for m in leading:
            rest = [v for v in theta_nodes(m) if float(v) not in set(nodes_of[m].tolist())]
            jobs2 += _screen_jobs(rows, m, rest, solver, params, resolution, store, where2)
            nodes_of[m] = theta_nodes(m)
        if progress:
            print(f"diagnose: leading candidates {leading or 'none'}: {len(jobs2)} more screening runs", flush=True)
        values2 = run_jobs(jobs2, scheduler, workers, progress, scratch_root)
        runs = {"model_runs": runs["model_runs"] + len(values2), "reused": runs["reused"] + sum(v[2] for v in values2)}
        for w, (val, comp, _) in zip(where2, values2):
            screened[(w[1], w[2], w[3])] = (val, comp)
        for m in leading:
            surrogates[m] = surrogate(m)
    sel = stats.select(y, b, sig, surrogates, feats, rng, bootstrap)
    separability = _separability(b, sig, surrogates)
    rb, re_, folds, pred_cv = stats.held_out_gain(y, b, sig, surrogates, feats, rng, bootstrap)
    gain = {"rmse_baseline": rb, "rmse_extended": re_, "folds": folds, "pred_extended_cv": pred_cv.tolist(),
            "method": "leave-one-out over the test rows; the whole selection redone in each fold"}

    # 5. full rerun of the cause at its fitted value
    rerun = {}
    if sel.cause is not None:
        c = next(c for c in sel.candidates if c.name == sel.cause)
        theta = c.fitted["theta"]
        jobs = [(rows[k].case, sel.cause, theta, solver, rows[k].test, resolution, str(store), rows[k].field)
                for k in idx]
        vals = run_jobs(jobs, scheduler, workers, progress, scratch_root)
        runs = {"model_runs": runs["model_runs"] + len(vals), "reused": runs["reused"] + sum(1 for v in vals if v[2])}
        full = []
        for (val, comp, _), k in zip(vals, idx):
            if comp and rows[k].field == "stiffness_n_per_mm":
                val = 1.0 / (1.0 / val + comp / k_matrix)
            full.append(val)
        full = np.array(full)
        rerun = {"mechanism": sel.cause, "theta": theta, "values": full.tolist(),
                 "surrogate_values": c.pred.tolist(),
                 "rmse_in_sample_rerun": float(np.sqrt(np.mean((y - full) ** 2))),
                 "surrogate_error_max_rel": float(np.max(np.abs(full / c.pred - 1.0)))}
    settings = {"mechanisms": mechanisms, "layout_seeds": layout_seeds, "refine_cases": refine_cases,
                "assumed_cv": assumed_cv, "numerical_rel": numerical_rel,
                "grit_orientations": grit_orientations, "screen": screen, "bootstrap": bootstrap,
                "alpha": stats.ALPHA, "seed": seed,
                "store": str(store), "features": list(FEATURES),
                "screen_grid": {m: nodes_of[m].tolist() for m in mechanisms}, "leading": leading}
    runs["computed"] = runs["model_runs"] - runs["reused"]
    return Diagnosis(solver, resolution, rows, skipped, sel, surrogates, gain, rerun, notes, settings, runs,
                     separability)
