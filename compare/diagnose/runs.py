"""Model runs for the diagnosis: the baseline and the extended models, cached on disk.

:func:`model_run` is the one place that decides where a run is stored and whether a stored
one is reused: ``compare.runner.run_case`` with one out folder per distinct input (layout
content, solver, test, resolution and parameter content); run_case reuses a record only if the
solver's code hash matches too. Repointing it at ``compare.store.Store`` is a change of this
function alone.
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

from cases import Layout, ResultRecord
from cases.mechanisms import (Base, Extension, dem_base, dem_params, extend, fem_base, fem_params)

QUANTITY_FIELDS = {"trs_mpa": "trs_mpa", "stiffness_n_per_mm": "stiffness_n_per_mm",
                   "critical_force_n": "critical_force_n", "peak_force_n": "peak_force_n"}
TEST_OF = {"trs_mpa": "bend", "stiffness_n_per_mm": "bend", "peak_force_n": "bend", "critical_force_n": "grit_shear"}


def solver_params(solver: str, resolution: str = "coarse") -> dict:
    """The solver's calibrated parameter set (the shipped default file) as a dict."""
    from compare.solvers import solver_api

    return solver_api(solver).shipped_params()


def base_constants(solver: str, params: dict, resolution: str = "coarse") -> Base:
    if solver == "fem":
        return fem_base(params)
    return dem_base(params["levels"][resolution])


def extended_params(solver: str, params: dict, ext: Extension, resolution: str = "coarse") -> dict:
    if solver == "fem":
        return fem_params(params, ext.levers)
    p = copy.deepcopy(params)
    p["levels"][resolution] = dem_params(params["levels"][resolution], ext.levers)
    return p


def _key(layout: Layout, solver: str, test: str, resolution: str, params: dict) -> str:
    text = json.dumps({"layout": layout.content_hash(), "solver": solver, "test": test, "res": resolution,
                       "params": {k: v for k, v in params.items() if k != "provenance"}}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def model_run(layout: Layout, solver: str, test: str, resolution: str, params: dict, store: str | Path,
              scheduler=None) -> tuple[ResultRecord, bool]:
    """Run (or reuse from ``store``) one test; returns (record, reused)."""
    from compare.runner import run_case

    out = Path(store) / f"{solver}-{test}-{resolution}-{_key(layout, solver, test, resolution, params)}"
    return run_case(layout, solver, test=test, resolution=resolution, params=params, out_dir=out,
                    progress=False, vtk=False)


def run_extension(layout: Layout, mechanism: str | None, theta, solver: str, test: str, resolution: str,
                  store: str | Path, params: dict | None = None) -> tuple[ResultRecord, Extension | None]:
    """The baseline (mechanism None) or the model extended by a mechanism at theta, run or reused."""
    params = params if params is not None else solver_params(solver, resolution)
    if mechanism is None:
        rec, _ = model_run(layout, solver, test, resolution, params, store)
        return rec, None
    ext = extend(layout, mechanism, theta, base_constants(solver, params, resolution))
    rec, _ = model_run(ext.layout, solver, test, resolution, extended_params(solver, params, ext, resolution),
                       store)
    return rec, ext
