"""The paper's series in both solvers: expansion into layouts, the runs, and D_TRS per case with intervals.

Expansion (:func:`expand`): a series name (``concentration``, ``size``, ``mix``, ``distribution``, ``rows``,
``random``) gives its catalogue cases, ``paper`` all six plus the Table 5 segment; a catalogue name gives
itself; a spec string gives itself. The matrix bar (sigma0) is always added. A *random* case (a catalogue case
whose layout is drawn, ``random:`` or ``mix:``, or a spec of those kinds without ``seed``) is an ensemble of
M layout seeds: the catalogue's own seed s0 and s0 + 1 .. s0 + M - 1 (a spec without seed: 0 .. M - 1), so
one layout never stands for its recipe (one 50 % layout read 13.0 %, another of the same recipe 25.8 %; issue
17). The ``random`` series is the paper's six realisations of one recipe (Fig. A1) as one ensemble of
max(6, M) seeds. Members shared between cases (D2 is random-a) run once: the store keys runs by content.

Runs: every member layout with each solver; the DEM on N packings (its seeds 0 .. N - 1), the FEM once (its
mesh does not depend on a seed). All go through :class:`compare.store.Store` on dask.distributed, so a rerun
computes only what is missing and a killed sweep loses no finished run.

D_TRS per case and solver, ``(sigma0 - sigma) / sigma0 * 100 %`` with sigma0 that solver's matrix bar (the
mean over its packings). Its interval is the 95 % confidence interval of the mean (Student t): over the
layouts' means when the case has several layouts (each layout mean averages its packings, so the packing
scatter is inside the layout scatter), else over the packings; a deterministic run of a fixed layout (the FEM
on D1, D3, rows ...) is a point (no spread measured). sigma0's own spread shifts every case of a solver
together, so it does not enter differences between cases; it is reported beside (``sigma0_std_mpa``).
"""

from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from cases import CASES, SERIES, CasesError, format_spec, get_layout, parse_spec

from .agreement import d_trs_pct, debond_jaccard, path_distance

#: the series of the paper, in the order of its sections
PAPER_SERIES = ("concentration", "size", "mix", "distribution", "rows", "random")
#: the Table 5 verification segment (its force-deflection, damage render and lab TRS)
TABLE5_CASE = "verify-30-40-c50"
#: layout kinds whose grain positions are drawn from a seed
RANDOM_KINDS = ("random", "mix")
def seeded(solver: str) -> bool:
    """Whether a solver's runs differ by its own seed (the DEM's packing: its api's SEEDED); such a solver
    runs every packing, the others once. Names that are no solver (the paper's printed values) are not."""
    from .solvers import SOLVERS, solver_api

    return solver in SOLVERS and bool(solver_api(solver).SEEDED)
#: the random series: the paper's six realisations (Fig. A1)
RANDOM_SERIES_SEEDS = 6


@functools.lru_cache(maxsize=None)
def layout_of(member: str):
    """The layout of a case name or spec (generated once per process: a random layout's placement is the
    costly part of keying a run, and every member is keyed, aggregated and drawn)."""
    return get_layout(member)


class SeriesError(CasesError):
    """A bad series request, found before any run."""


@dataclass
class SeriesCase:
    """One case of a series: a layout, or an ensemble of layouts of one recipe."""

    name: str                      # catalogue name, or the spec / recipe text
    series: list[str]              # the series it belongs to (D2 is in 'distribution'; rows-3 is D3's layout)
    members: list[str]             # case names / spec strings of its layouts, the catalogue's own first
    layout_seeds: list[int | None]
    random: bool                   # members differ by layout seed
    l_total_mm: float = 0.0        # hexagon perimeters (the code's convention); paper's figures are ~ N pi d
    l_total_circle_mm: float = 0.0
    concentration_pct: float = 0.0
    count: int = 0
    mean_size_um: float = 0.0
    n_rows: int | None = None


@dataclass
class Plan:
    cases: dict[str, SeriesCase]
    series: dict[str, list[str]]   # series name -> case names, in order
    layout_seeds: int
    packings: int


def _with_seed(spec_text: str, seed: int) -> str:
    p = parse_spec(spec_text)
    return format_spec(type(p)(p.kind, {**p.params, "seed": seed}, p.path))


def _case(name: str, series: str | None, layout_seeds: int) -> SeriesCase:
    """A catalogue case or spec string as a SeriesCase (an ensemble when its layout is drawn)."""
    spec_text = CASES[name].spec if name in CASES else format_spec(parse_spec(name))
    spec = parse_spec(spec_text)
    is_random = spec.kind in RANDOM_KINDS
    if not is_random:
        members, seeds = [name], [None]
    elif name in CASES:
        s0 = spec.params.get("seed", 0)
        members = [name] + [_with_seed(spec_text, s0 + k) for k in range(1, layout_seeds)]
        seeds = [s0 + k for k in range(layout_seeds)]
    elif "seed" in spec.params:
        members, seeds, is_random = [spec_text], [spec.params["seed"]], False
    else:
        members = [_with_seed(spec_text, k) for k in range(layout_seeds)]
        seeds = list(range(layout_seeds))
    return SeriesCase(name, [series] if series else [], members, seeds, is_random and len(members) > 1)


def _random_series(layout_seeds: int) -> SeriesCase:
    names = SERIES["random"]
    recipe = CASES[names[0]].spec
    seeds = [parse_spec(CASES[n].spec).params["seed"] for n in names]
    members = list(names)
    for k in range(max(0, layout_seeds - len(names))):
        seeds.append(max(seeds) + 1)
        members.append(_with_seed(recipe, seeds[-1]))
    recipe_text = format_spec(type(parse_spec(recipe))("random", {k: v for k, v in parse_spec(recipe).params.items()
                                                                  if k != "seed"}))
    return SeriesCase(f"random ({recipe_text})", ["random"], members, seeds, True)


def expand(names: list[str], layout_seeds: int = 3, packings: int = 3) -> Plan:
    """The cases, their layouts and the series of a request (cheap: spec parsing only)."""
    if isinstance(layout_seeds, bool) or not isinstance(layout_seeds, int) or layout_seeds < 1:
        raise SeriesError(f"--layout-seeds = {layout_seeds!r}: allowed an integer >= 1")
    if isinstance(packings, bool) or not isinstance(packings, int) or packings < 1:
        raise SeriesError(f"--packings = {packings!r}: allowed an integer >= 1")
    if not names:
        raise SeriesError("compare: no series or case given; allowed 'paper', a series "
                          f"({', '.join(PAPER_SERIES)}), a catalogue case or a spec string")
    wanted: list[tuple[str, str | None]] = []
    for name in names:
        if name == "paper":
            wanted += [(s, s) for s in PAPER_SERIES] + [(TABLE5_CASE, None)]
        elif name in PAPER_SERIES:
            wanted.append((name, name))
        elif name == "verify":
            wanted += [(c, None) for c in SERIES[name]]
        elif name in ("grit",) or name.startswith("grit"):
            raise SeriesError(f"compare: {name!r} is a grit-shear case; the series compare bends "
                              "(use 'dtrs grit' for Table 3)")
        else:
            wanted.append((name, None))
    cases: dict[str, SeriesCase] = {}
    series: dict[str, list[str]] = {}
    for name, ser in wanted:
        if ser is not None:
            if ser == "random":
                items = [_random_series(layout_seeds)]
            else:
                items = [_case(c, ser, layout_seeds) for c in SERIES[ser]]
            for it in items:
                if it.name in cases:
                    cases[it.name].series.append(ser)
                else:
                    cases[it.name] = it
                series.setdefault(ser, []).append(it.name)
        else:
            if name not in CASES and ":" not in name and name != "matrix":
                get_layout(name)  # raises the catalogue's message with close names
            if name == "matrix":
                continue
            it = _case(name, None, layout_seeds)
            cases.setdefault(it.name, it)
    for it in cases.values():
        lay = layout_of(it.members[0])  # every member of an ensemble has the same count and sizes
        it.l_total_mm, it.l_total_circle_mm = lay.l_total_mm, lay.l_total_circle_mm
        it.concentration_pct, it.count = lay.concentration_pct, lay.count
        it.mean_size_um = float(np.mean([g.size_um for g in lay.grains])) if lay.grains else 0.0
        spec = parse_spec(CASES[it.members[0]].spec if it.members[0] in CASES else it.members[0])
        it.n_rows = spec.params.get("n_rows") if spec.kind == "rows" else None
    return Plan(cases, series, layout_seeds, packings)


def render_layout(plan: Plan) -> str | None:
    """The layout whose damage field the report renders: the Table 5 case's own, else the first case's."""
    name = TABLE5_CASE if TABLE5_CASE in plan.cases else next(iter(plan.cases), None)
    return None if name is None else plan.cases[name].members[0]


def jobs_of(plan: Plan, solvers: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """(solver, member, solver seed) of every run the plan needs, each layout once, in the order a sweep
    stopped early leaves the most behind: the matrix bar (sigma0) first, then every case's first layout
    with each solver's first seed, then the second layouts, ... and the DEM's further packings last."""
    rank: dict[str, tuple[int, int]] = {"matrix": (0, 0)}
    seen = {layout_of("matrix").content_hash(): "matrix"}
    for c, it in enumerate(plan.cases.values()):
        for k, m in enumerate(it.members):
            h = layout_of(m).content_hash()
            if h not in seen:
                seen[h] = m
                rank[m] = (k + 1, c)
    out = []
    for m in rank:
        for solver in solvers:
            for seed in (range(plan.packings) if seeded(solver) else (0,)):
                out.append((solver, m, seed))
    out.sort(key=lambda j: (min(j[2], 1), rank[j[1]], j[2], solvers.index(j[0])))
    return out


@dataclass
class RunItem:
    solver: str
    member: str
    seed: int
    status: str                  # "done", "reused", "failed" or "missing" (not in the store, not run)
    folder: str | None = None
    wall_s: float | None = None
    error: str | None = None
    cpu_s: float | None = None   # CPU seconds of the worker process over the run (all its threads)


def _task(store_root, solver, member, test, resolution, seed, params, force, vtk):
    from .store import Store

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        rec, reused, folder = Store(store_root).run(member, solver, test=test, resolution=resolution, seed=seed,
                                                    params=params, force=force, progress=False, vtk=vtk)
    except Exception as exc:  # a failed run must not stop the series; its message is kept
        return RunItem(solver, member, seed, "failed", wall_s=time.perf_counter() - t0,
                       error=f"{type(exc).__name__}: {exc}", cpu_s=time.process_time() - c0)
    return RunItem(solver, member, seed, "reused" if reused else "done", str(folder), time.perf_counter() - t0,
                   cpu_s=time.process_time() - c0)


def run_plan(plan: Plan, solvers: tuple[str, ...], store, resolution: str = "coarse", params: dict | None = None,
             workers: int | None = None, scheduler: str | None = None, force: bool = False, progress: bool = True,
             processes: bool = True, vtk=(TABLE5_CASE,), compute: bool = True) -> list[RunItem]:
    """Every run of the plan through the store on dask.distributed (a LocalCluster of ``workers`` processes,
    or the cluster at ``scheduler``); finished runs are reused, failures kept with their message.

    ``vtk``: the layouts (case names / specs) whose runs write VTK files, True for all (a coarse FEM bend
    writes about 100 MB of frames; the report renders only the Table 5 case's).
    ``compute=False``: no run at all; what the store lacks comes back with status "missing"."""
    from .solvers import solver_api

    for s in solvers:
        solver_api(s)  # an unknown or broken solver fails here, not in a worker
    params = params or {}
    jobs = jobs_of(plan, solvers)
    # finished runs are read here, without a cluster (a rerun with a full store starts no worker)
    results, todo = [], []
    from .store import run_key

    for solver, member, seed in jobs:
        key = run_key(layout_of(member), solver, "bend", resolution, seed, params.get(solver))
        rec = None if force else store.get(key)
        if rec is not None:
            results.append(RunItem(solver, member, seed, "reused", str(store.entry_dir(key)), 0.0))
        elif compute:
            todo.append((solver, member, seed))
        else:
            results.append(RunItem(solver, member, seed, "missing"))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=len(results), desc="compare", unit="run")
    if todo:
        from .sweep import run_tasks

        def done(item):
            results.append(item)
            if bar is not None:
                bar.set_postfix_str(f"{item.solver} {item.member}: {item.status}")
                bar.update()

        # in the plan's order, the matrix bars first: a sweep stopped early leaves whole cases and sigma0;
        # a local cluster's scratch space inside the store
        run_tasks([(_task, (str(store.root), s, m, "bend", resolution, sd, params.get(s), force,
                            vtk is True or m in vtk), {}) for s, m, sd in todo],
                  done, scheduler, workers, store.root, processes)
    if bar is not None:
        bar.close()
    pos = {j: k for k, j in enumerate(jobs)}
    results.sort(key=lambda it: pos[(it.solver, it.member, it.seed)])
    return results


# ------------------------------------------------------------------ aggregation
@dataclass
class Interval:
    """A mean with its 95 % confidence interval; ``basis`` says over what it was taken."""

    mean: float
    lo: float | None
    hi: float | None
    n: int
    std: float | None
    basis: str           # "layouts", "packings", "point" (deterministic, one run) or "one run" (spread unknown)

    @property
    def half(self) -> float | None:
        return None if self.lo is None else 0.5 * (self.hi - self.lo)


def interval(values, basis: str, deterministic: bool = False) -> Interval | None:
    """Mean and 95 % t-interval of independent values; one value: a point if ``deterministic``, else no
    interval (the spread is not measured)."""
    v = np.asarray([x for x in values if x is not None], float)
    if len(v) == 0:
        return None
    m = float(v.mean())
    if len(v) == 1:
        return Interval(m, m, m, 1, 0.0, "point") if deterministic else Interval(m, None, None, 1, None, "one run")
    s = float(v.std(ddof=1))
    h = float(stats.t.ppf(0.975, len(v) - 1) * s / np.sqrt(len(v)))
    return Interval(m, m - h, m + h, len(v), s, basis)


@dataclass
class SolverCase:
    d_trs: Interval | None
    trs: Interval | None
    stiffness_n_per_mm: float | None
    sigma0_mpa: float | None
    sigma0_std_mpa: float | None
    per_layout: list[dict] = field(default_factory=list)   # member, layout_seed, trs per packing, d_trs mean
    failed: list[str] = field(default_factory=list)


@dataclass
class CaseResult:
    case: SeriesCase
    solvers: dict[str, SolverCase]
    stiffness_ratio: float | None = None        # K_dem / K_fem on the loading-pin travel, means over runs
    crack_path_mean_mm: float | None = None     # each DEM packing against the FEM of the same layout, averaged
    crack_path_hausdorff_mm: float | None = None
    debonded_jaccard: float | None = None
    paper: dict = field(default_factory=dict)


@dataclass
class SeriesResult:
    plan: Plan
    resolution: str
    solvers: tuple[str, ...]
    cases: dict[str, CaseResult]
    matrix: dict[str, Interval | None]
    records: dict = field(default_factory=dict)       # (solver, member, seed) -> ResultRecord
    folders: dict = field(default_factory=dict)       # (solver, member, seed) -> store folder
    items: list[RunItem] = field(default_factory=list)
    wall_s: float | None = None


def _paper_case_numbers(name: str) -> dict:
    from .crosscheck import _paper_numbers

    return _paper_numbers(name) if name in CASES else {}


def aggregate(plan: Plan, solvers: tuple[str, ...], items: list[RunItem], resolution: str) -> SeriesResult:
    """D_TRS, TRS and agreement per case from the finished runs (failed runs are listed, never filled in)."""
    from cases import ResultRecord

    records, folders = {}, {}
    for it in items:
        if it.status in ("done", "reused"):
            records[(it.solver, it.member, it.seed)] = ResultRecord.load(Path(it.folder) / "result.json")
            folders[(it.solver, it.member, it.seed)] = it.folder
    failed = {(it.solver, it.member, it.seed): it.error or "not run" for it in items
              if it.status in ("failed", "missing")}
    seeds_of = {s: list(range(plan.packings)) if seeded(s) else [0] for s in solvers}

    matrix = {}
    sigma0 = {}
    for s in solvers:
        vals = [records[(s, "matrix", sd)].trs_mpa for sd in seeds_of[s] if (s, "matrix", sd) in records]
        matrix[s] = interval(vals, "packings", deterministic=not seeded(s))
        sigma0[s] = matrix[s].mean if matrix[s] else None

    by_hash = {}
    for (s, m, sd), rec in records.items():
        by_hash[(s, rec.layout_hash, sd)] = rec
    hash_of = {}

    def rec_of(s, member, sd):
        if member not in hash_of:
            hash_of[member] = layout_of(member).content_hash()
        return by_hash.get((s, hash_of[member], sd))

    out = {}
    for name, it in plan.cases.items():
        per = {}
        for s in solvers:
            per_layout, fails = [], []
            for member, lseed in zip(it.members, it.layout_seeds):
                trs = []
                for sd in seeds_of[s]:
                    r = rec_of(s, member, sd)
                    if r is None or r.trs_mpa is None:
                        fails.append(f"{member} seed {sd}: " + (failed.get((s, member, sd)) or "no TRS"))
                    trs.append(r.trs_mpa if r is not None else None)
                good = [t for t in trs if t is not None]
                dts = [float(d_trs_pct(t, sigma0[s])) for t in good] if sigma0[s] else []
                per_layout.append({"member": member, "layout_seed": lseed, "trs_per_packing": trs,
                                   "d_trs_pct": float(np.mean(dts)) if dts else None,
                                   "d_trs_per_packing": dts})
            # a random case is never a point: its layouts are a sample of its recipe, even with one finished
            det = not seeded(s) and not it.random
            layout_means = [p["d_trs_pct"] for p in per_layout if p["d_trs_pct"] is not None]
            if len(it.members) > 1:
                d_int = interval(layout_means, "layouts", deterministic=det)
                trs_means = [float(np.mean([t for t in p["trs_per_packing"] if t is not None]))
                             for p in per_layout if any(t is not None for t in p["trs_per_packing"])]
                t_int = interval(trs_means, "layouts", deterministic=det)
            else:
                d_int = interval(per_layout[0]["d_trs_per_packing"], "packings", deterministic=det)
                t_int = interval([t for t in per_layout[0]["trs_per_packing"] if t is not None], "packings",
                                 deterministic=det)
            stiff = [r.stiffness_n_per_mm for m in it.members for sd in seeds_of[s]
                     if (r := rec_of(s, m, sd)) is not None and r.stiffness_n_per_mm]
            per[s] = SolverCase(d_int, t_int, float(np.mean(stiff)) if stiff else None, sigma0[s],
                                matrix[s].std if matrix[s] else None, per_layout, fails)
        cr = CaseResult(it, per, paper=_paper_case_numbers(name))
        if "dem" in solvers and "fem" in solvers:
            kd, kf = per["dem"].stiffness_n_per_mm, per["fem"].stiffness_n_per_mm
            cr.stiffness_ratio = kd / kf if kd and kf else None
            dists, jac = [], []
            for m in it.members:
                b = rec_of("fem", m, 0)
                for sd in seeds_of["dem"]:
                    a = rec_of("dem", m, sd)
                    if a is None or b is None:
                        continue
                    if a.crack_path_mm and b.crack_path_mm:
                        dists.append(path_distance(a.crack_path_mm, b.crack_path_mm))
                    jac.append(debond_jaccard(a.debonded_grains, b.debonded_grains))
            if dists:
                cr.crack_path_mean_mm = float(np.mean([d.mean_mm for d in dists]))
                cr.crack_path_hausdorff_mm = float(np.mean([d.hausdorff_mm for d in dists]))
            if jac:
                cr.debonded_jaccard = float(np.mean(jac))
        out[name] = cr
    return SeriesResult(plan, resolution, tuple(solvers), out, matrix, records, folders, items)


def run_series(names: list[str], solvers: tuple[str, ...] = ("dem", "fem"), resolution: str = "coarse",
               out: str | Path = "out/compare", layout_seeds: int = 3, packings: int = 3, workers: int | None = 2,
               scheduler: str | None = None, force: bool = False, progress: bool = True, processes: bool = True,
               params: dict | None = None, vtk="auto", compute: bool = True) -> SeriesResult:
    """Expand, run (or reuse) and aggregate; the report is :func:`compare.report.write_report`.

    ``vtk``: "auto" writes VTK for the layout whose damage field the report renders (the Table 5 case's own
    layout, else the first case's), True for every run, or a tuple of layouts."""
    from .store import Store

    t0 = time.perf_counter()
    plan = expand(list(names), layout_seeds=layout_seeds, packings=packings)
    if vtk == "auto":
        vtk = (render_layout(plan),) if plan.cases else ()
    store = Store.at(out)
    items = run_plan(plan, tuple(solvers), store, resolution=resolution, params=params, workers=workers,
                     scheduler=scheduler, force=force, progress=progress, processes=processes, vtk=vtk,
                     compute=compute)
    res = aggregate(plan, tuple(solvers), items, resolution)
    res.wall_s = time.perf_counter() - t0
    return res


def interval_dict(iv: Interval | None) -> dict | None:
    return None if iv is None else {**asdict(iv), "half": iv.half}
