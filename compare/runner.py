"""Run one virtual test with a chosen solver, resuming finished work.

The solver is reached through :func:`compare.solvers.solver_api`; its
``params_hash(params, resolution)`` is the hash its records carry. Rerunning
with the same inputs (layout, test, resolution, seed and parameter content)
returns the record already on disk instead of recomputing (records are written
atomically, so a record on disk is a finished one); ``force=True`` recomputes.

Each solver's ``code_hash(test)`` is the hash of its sources that decide the
numbers (kept in the record's ``versions``); a record is reused only when it
matches too: the rule of the result store, compare/store.py.

A run into ``out_dir`` holds the folder for its whole length and writes its
outputs there as one set (:mod:`cases.outdir`: a lock, a staging folder, a
journalled commit), so a second run into the same folder is refused and an
interrupted ``force`` leaves the old complete set or a marked-incomplete one.
"""

from __future__ import annotations

from pathlib import Path

from cases import CasesError, Layout, ResultRecord, get_layout
from cases import outdir
from cases.result import RESOLUTIONS, TESTS

from .solvers import RunError, solver_api

__all__ = ["RESULT_FILE", "RunError", "check_run_args", "finished_record", "run_case"]

RESULT_FILE = "result.json"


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
    if not path.is_file() or outdir.is_incomplete(out_dir):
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
    if out_dir is None:
        rec = api.run(layout, test=test, resolution=resolution, seed=seed, params=params, out_dir=None,
                      progress=progress, vtk=vtk)
        rec.versions = {**rec.versions, "code_hash": code}
        return rec, False
    # the hash of the parameters' content, so a recalibrated default file is not mistaken for the old one, and
    # of the solver's code, so an edited solver never serves a stale record (the store's rule); the parameters
    # are read before the folder is touched, so a bad parameter file writes nothing
    params_hash = api.params_hash(params, resolution)
    with outdir.writer(out_dir) as out:        # one writer; an interrupted commit finished first
        if not force:
            rec = finished_record(Path(out_dir), layout, solver, test, resolution, seed, params_hash, code)
            if rec is not None:
                return rec, True
        staging = out.begin()
        rec = api.run(layout, test=test, resolution=resolution, seed=seed, params=params,
                      out_dir=staging, progress=progress, vtk=vtk)
        rec.versions = {**rec.versions, "code_hash": code}
        rec.save(staging / RESULT_FILE)
        out.commit()
    return rec, False
