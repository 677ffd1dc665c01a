"""Sweeps of many cases over dask.distributed.

One task per (solver, case, seed); each task writes its own record
atomically under ``out_root/<solver>/<case>[/seed-N]/result.json``, so a
sweep that dies keeps every finished result and a rerun only computes the
rest. On one machine a ``LocalCluster`` of worker processes is started; pass
``scheduler`` (an address such as ``tcp://10.0.0.5:8786``) to run on a
cluster that outgrows it.
"""

from __future__ import annotations

import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from cases import SERIES, check_case_or_spec

from .runner import check_run_args, run_case
from .solvers import solver_api


def local_cluster(workers: int, root, processes: bool = True):
    """A dask LocalCluster of ``workers`` single-thread workers whose scratch space is ``root/.dask-scratch``:
    inside the command's output tree, not the system's temp folder (docs/reliability.md)."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes, dashboard_address=None,
                        local_directory=str(Path(root) / ".dask-scratch"))


@dataclass
class SweepItem:
    solver: str
    case: str
    seed: int
    out_dir: str
    status: str  # "done", "reused" or "failed"
    trs_mpa: float | None = None
    stiffness_n_per_mm: float | None = None
    wall_s: float | None = None
    error: str | None = None


def case_dir_name(case: str) -> str:
    """A folder name for a case or spec string (specs keep their text, made file-safe)."""
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", case).strip("_")


def expand_cases(names: list[str]) -> list[str]:
    """Series names expand to their cases; cases and specs are checked (cheaply) here."""
    out: list[str] = []
    for name in names:
        for case in SERIES.get(name, [name]):
            check_case_or_spec(case)
            if case not in out:
                out.append(case)
    return out


def _task(solver, case, test, resolution, seed, params, out_dir, force, run=None):
    t0 = time.perf_counter()
    try:
        rec, reused = (run or run_case)(case, solver, test=test, resolution=resolution, seed=seed, params=params,
                                        out_dir=out_dir, force=force, progress=False)
    except Exception as exc:  # a failed case must not stop the sweep; its message is kept
        return SweepItem(solver, case, seed, str(out_dir), "failed", wall_s=time.perf_counter() - t0,
                         error=f"{type(exc).__name__}: {exc}")
    return SweepItem(solver, case, seed, str(out_dir), "reused" if reused else "done", rec.trs_mpa,
                     rec.stiffness_n_per_mm, rec.wall_s)


def sweep(cases: list[str], solvers: list[str], out_root: str | Path, test: str = "bend",
          resolution: str = "coarse", seeds: tuple[int, ...] | dict = (0,), params: dict | None = None,
          workers: int | None = None, scheduler: str | None = None, force: bool = False,
          progress: bool = True, processes: bool = True, run=None) -> list[SweepItem]:
    """Run every (solver, case, seed) on dask.distributed; returns one SweepItem each.

    ``seeds``: the seeds of every solver, or a dict solver -> its seeds (the cross-check runs the DEM
    on several packings and the deterministic FEM once); a solver with more than one seed writes to
    ``seed-N`` subfolders.
    ``params`` maps a solver name to its parameter file (None: the shipped default).
    ``processes=False`` runs the local workers as threads; ``run`` replaces
    :func:`compare.runner.run_case` (same signature), for tests of the scheduling.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        # 0 once ran one worker silently and -1 hung in LocalCluster
        raise ValueError(f"workers = {workers!r}: allowed an integer >= 1 (or None: one)")
    cases = expand_cases(cases)
    if isinstance(seeds, dict):
        missing = [sv for sv in solvers if sv not in seeds]
        if missing:
            raise ValueError(f"seeds: no seeds given for solver(s) {missing}; allowed a dict with every solver "
                             f"of {list(solvers)}, or one tuple for all")
        per_solver = {sv: tuple(seeds[sv]) for sv in solvers}
    else:
        per_solver = {sv: tuple(seeds) for sv in solvers}
    for sv, sds in per_solver.items():
        if not sds:
            raise ValueError(f"seeds of {sv}: empty; allowed one or more integers")
        for seed in sds:
            check_run_args(test, resolution, seed)
    if run is None:
        for solver in solvers:
            solver_api(solver)  # fail now on an unknown or broken solver, not in a worker
    params = params or {}
    out_root = Path(out_root)
    jobs = []
    for solver in solvers:
        for case in cases:
            for seed in per_solver[solver]:
                d = out_root / solver / case_dir_name(case)
                if len(per_solver[solver]) > 1:
                    d = d / f"seed-{seed}"
                jobs.append((solver, case, test, resolution, seed, params.get(solver), d, force))
    # submit case by case (each case with every solver) so the solvers of one case run side by side
    # and the slow runs of the last case do not start alone at the end; results come back solver by solver
    submit_order = sorted(jobs, key=lambda j: (cases.index(j[1]), j[4], solvers.index(j[0])))
    results = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(submit_order), desc="sweep", unit="run")

    def done(item):
        results.append(item)
        if bar is not None:
            bar.set_postfix_str(f"{item.solver} {item.case}: {item.status}")
            bar.update()

    run_tasks([(_task, job, {"run": run}) for job in submit_order], done, scheduler, workers, out_root, processes)
    if bar is not None:
        bar.close()
    order = {(j[0], j[1], j[4]): k for k, j in enumerate(jobs)}
    results.sort(key=lambda it: order[(it.solver, it.case, it.seed)])
    return results


def run_tasks(calls: list, on_result, scheduler: str | None, workers: int | None, scratch: str | Path,
              processes: bool) -> None:
    """Run ``calls`` ((function, args, kwargs) each, the first at the highest priority) on dask.distributed:
    the cluster at ``scheduler``, or a local one of ``workers`` (:func:`local_cluster`, scratch space under
    ``scratch``); ``on_result(result)`` as each one finishes. The client and a local cluster are closed
    whatever happens."""
    from dask.distributed import Client, as_completed

    cluster = None
    if scheduler is None:
        cluster = local_cluster(workers or 1, scratch, processes)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(fn, *args, pure=False, priority=-k, **kwargs)
                   for k, (fn, args, kwargs) in enumerate(calls)]
        for fut in as_completed(futures):
            on_result(fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def summary_rows(items: list[SweepItem]) -> list[dict]:
    return [asdict(it) for it in items]
