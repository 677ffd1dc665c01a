"""Entry points the CLI calls: ``run`` a virtual test, ``calibrate`` the parameter file.

    from dem.api import run
    rec = run(get_layout("conc-50"), test="bend", resolution="coarse", seed=0, out_dir="out/")

The front door of the DEM: ``run`` (from :mod:`dem.record`, which checks the input before any
expensive work and builds the record), ``calibrate`` (:mod:`dem.calibrate`) and ``params_hash``.
Nothing in ``dem`` imports this module.
"""

from __future__ import annotations

from . import params as P
from .packing import check_resolution
from .record import GRAIN_MODELS, TESTS, _check_inputs, _code_hash, run, run_cache_key

__all__ = ["GRAIN_MODELS", "TESTS", "calibrate", "code_hash", "params_hash", "run", "run_cache_key", "run_key"]


def calibrate(out_path, resolutions=("coarse",), progress=True, *, start_from=None, cache=True, only=None,
              fit_ucs=False, packings=None, workers=None, scheduler=None) -> dict:
    """Run the calibration (dem.calibrate) and write the parameter file to ``out_path``.

    Levels of an existing file at out_path that are not recalibrated are kept; ``start_from`` names one
    of them to start from instead of Table 4; ``cache`` keeps every finished run so a rerun resumes;
    ``only="diamond"`` runs just the diamond family's step (Table 2) on levels the file holds;
    ``fit_ucs`` fits the matrix's tau_pb / sigma_pb to the lab's UCS / TRS (off by default: at coarse
    it costs the Table 5 segment a quarter of its strength, docs/dem.md); ``packings`` fits the matrix
    bar's E and TRS on their mean over that many packings (None: the level's default,
    :data:`dem.calibrate.DEFAULT_PACKINGS`, what the shipped file used: 3 at coarse, 1 at default);
    ``workers`` / ``scheduler``: the independent runs on a dask LocalCluster of that many processes or on
    the cluster at that address (the same numbers as one process)."""
    from .calibrate import calibrate as _calibrate
    return _calibrate(out_path, resolutions=resolutions, progress=progress, start_from=start_from,
                      cache_dir="default" if cache else None, only=only, fit_ucs=fit_ucs, packings=packings,
                      workers=workers, scheduler=scheduler)


def params_hash(params=None, resolution="coarse") -> str:
    """The params_hash a run with these parameters at this level records (for resuming work)."""
    check_resolution(resolution)
    doc, _ = P.load(params, level=resolution)
    return P.params_hash(doc["levels"][resolution])


def code_hash(test: str = "bend") -> str:
    """Hash of the DEM sources that decide a ``test`` run's numbers (the ``code`` field of
    :func:`run_cache_key`); compare.store keys its DEM entries on it."""
    return _code_hash(test)


def run_key(layout, test="bend", resolution="coarse", seed=0, params=None) -> str:
    """:func:`run_cache_key` of a :func:`run` with the default grain model and protocol (the key
    compare.store files the run under, so the store and the calibration's run cache share one rule)."""
    layout, level, _ = _check_inputs(layout, test, resolution, seed, params, "clump")
    return run_cache_key(layout, test, resolution, seed, level, "clump", None)
