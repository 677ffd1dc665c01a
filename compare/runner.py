"""Run one virtual test with a chosen solver, resuming finished work.

The solvers never import each other; this module is the one place that
picks a solver by name. Each solver package exposes ``<solver>.api.run``
and ``<solver>.api.calibrate`` with the signatures below.

Each solver also exposes ``<solver>.api.params_hash(params, resolution)``,
the hash its records carry, and ``<solver>.api.code_hash(test)``, the hash of
its sources that decide the numbers (kept in the record's ``versions``).
Rerunning with the same inputs (layout, test, resolution, seed, parameter
content and solver code: the rule of the result store, compare/store.py)
returns the record already on disk instead of recomputing (records are written atomically, so a record on disk is a
finished one); ``force=True`` recomputes.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from cases import CasesError, Layout, ResultRecord, get_layout
from cases.result import RESOLUTIONS, SOLVERS, TESTS

RESULT_FILE = "result.json"


class RunError(CasesError):
    """Bad arguments to a run, found before any expensive work."""


def solver_api(solver: str):
    if solver not in SOLVERS:
        raise RunError(f"solver = {solver!r}: allowed {list(SOLVERS)}")
    return importlib.import_module(f"{solver}.api")


def check_run_args(test: str, resolution: str, seed) -> None:
    if test not in TESTS:
        raise RunError(f"test = {test!r}: allowed {list(TESTS)}")
    if resolution not in RESOLUTIONS:
        raise RunError(f"resolution = {resolution!r}: allowed {list(RESOLUTIONS)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise RunError(f"seed = {seed!r}: must be an integer >= 0")


def finished_record(out_dir: Path, layout: Layout, solver: str, test: str, resolution: str, seed: int,
                    params_hash: str, code_hash: str | None = None) -> ResultRecord | None:
    """The record in out_dir if it was made from exactly these inputs (layout, solver, test,
    resolution, seed, the content of the parameters and, given ``code_hash``, the solver's code: the
    result store's rule, compare/store.py), else None."""
    path = Path(out_dir) / RESULT_FILE
    if not path.is_file():
        return None
    try:
        rec = ResultRecord.load(path)
    except (CasesError, ValueError):
        return None
    same = (rec.layout_hash == layout.content_hash() and rec.solver == solver and rec.test == test
            and rec.resolution == resolution and rec.seed == seed and rec.params_hash == params_hash
            and (code_hash is None or rec.versions.get("code_hash") == code_hash))
    return rec if same else None


def run_case(case: str | Layout, solver: str, test: str = "bend", resolution: str = "coarse", seed: int = 0,
             params: str | Path | dict | None = None, out_dir: str | Path | None = None, force: bool = False,
             progress: bool = True, vtk: bool = True) -> tuple[ResultRecord, bool]:
    """Run (or resume) one test; returns the record and whether it was reused from disk."""
    check_run_args(test, resolution, seed)
    layout = case if isinstance(case, Layout) else get_layout(case)
    api = solver_api(solver)
    code = api.code_hash(test)
    if out_dir is not None and not force:
        # the hash of the parameters' content, so a recalibrated default file is not mistaken for the old one,
        # and of the solver's code, so an edited solver never serves a stale record (the store's rule)
        rec = finished_record(Path(out_dir), layout, solver, test, resolution, seed,
                              api.params_hash(params, resolution), code)
        if rec is not None:
            return rec, True
    rec = api.run(layout, test=test, resolution=resolution, seed=seed, params=params,
                  out_dir=out_dir, progress=progress, vtk=vtk)
    rec.versions = {**rec.versions, "code_hash": code}
    if out_dir is not None:
        rec.save(Path(out_dir) / RESULT_FILE)
    return rec, False
