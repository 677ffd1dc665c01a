"""Model runs for the diagnosis: the baseline and the extended models, through the one result store.

Every run goes through :class:`compare.store.Store` (the store ``dtrs compare`` and ``dtrs series`` use): an
entry is keyed by the layout's content, solver, test, resolution, seed, the parameters' content and the hash of
the solver's code, so a run the diagnosis made is found by any other command and the other way round, and a
rerun with a full store recomputes nothing. An extended model is a layout (its per-grain levers) and a parameter
set (its global levers): both enter the key, so each mechanism value is its own entry.
"""

from __future__ import annotations

import copy
from pathlib import Path

from cases import Layout, ResultRecord
from cases.mechanisms import (Base, Extension, dem_base, dem_params, extend, fem_base, fem_params)

QUANTITY_FIELDS = {"trs_mpa": "trs_mpa", "stiffness_n_per_mm": "stiffness_n_per_mm",
                   "critical_force_n": "critical_force_n", "peak_force_n": "peak_force_n"}
TEST_OF = {"trs_mpa": "bend", "stiffness_n_per_mm": "bend", "peak_force_n": "bend", "critical_force_n": "grit_shear"}
#: the diagnosis's runs use one seed per layout (the layout spread comes from other layouts of the recipe)
SEED = 0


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


def run_inputs(layout: Layout, mechanism: str | None, theta, solver: str, resolution: str,
               params: dict | None = None) -> tuple[Layout, dict, Extension | None]:
    """What a run of the baseline (mechanism None) or of the extended model at theta is given: the layout,
    the parameter set and the extension (None for the baseline)."""
    params = params if params is not None else solver_params(solver, resolution)
    if mechanism is None:
        return layout, params, None
    ext = extend(layout, mechanism, theta, base_constants(solver, params, resolution))
    return ext.layout, extended_params(solver, params, ext, resolution), ext


def model_run(layout: Layout, solver: str, test: str, resolution: str, params: dict, store: str | Path,
              scheduler=None) -> tuple[ResultRecord, bool]:
    """Run (or reuse from the store at ``store``) one test; returns (record, reused)."""
    from compare.store import Store

    rec, reused, _ = Store(store).run(layout, solver, test=test, resolution=resolution, seed=SEED, params=params,
                                      progress=False, vtk=False)
    return rec, reused


def is_stored(layout: Layout, solver: str, test: str, resolution: str, params: dict, store: str | Path) -> bool:
    """Whether the store at ``store`` holds this run finished (by the current code and parameters)."""
    from compare.store import Store, run_key

    return Store(store).get(run_key(layout, solver, test, resolution, SEED, params)) is not None


def run_extension(layout: Layout, mechanism: str | None, theta, solver: str, test: str, resolution: str,
                  store: str | Path, params: dict | None = None) -> tuple[ResultRecord, Extension | None]:
    """The baseline (mechanism None) or the model extended by a mechanism at theta, run or reused."""
    lay, p, ext = run_inputs(layout, mechanism, theta, solver, resolution, params)
    rec, _ = model_run(lay, solver, test, resolution, p, store)
    return rec, ext
