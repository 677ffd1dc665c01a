"""Entry points the CLI calls: ``run`` a virtual test, ``calibrate`` the parameter file.

    from dem.api import run
    rec = run(get_layout("conc-50"), test="bend", resolution="coarse", seed=0, out_dir="out/")

The front door of the DEM: ``run`` (from :mod:`dem.record`, which checks the input before any
expensive work and builds the record), ``calibrate`` (:mod:`dem.calibrate`), ``params_hash``, and what
the command line asks of a solver (:class:`compare.solvers.SolverApi`): the seeds a check runs, the
DEM's own options and its thread count. Nothing in ``dem`` imports this module.
"""

from __future__ import annotations

import os

from . import params as P
from .packing import check_resolution
from .record import GRAIN_MODELS, TESTS, _check_inputs, _code_hash, run, run_cache_key

__all__ = ["COMPARE_PACKINGS", "GRAIN_MODELS", "SEEDED", "TESTS", "add_cli_options", "calibrate", "cli_options",
           "code_hash", "default_seeds", "params_hash", "run", "run_cache_key", "run_key", "set_threads",
           "shipped_params"]

#: a run's numbers depend on its seed: the seed draws the packing
SEEDED = True

#: packings (seeds 0 .. N-1) of the bend cross-check (``dtrs compare``) by level: the matrix bar's TRS
#: scatters by about +-26 % between packings at coarse and at default (its modulus by 1.9 %;
#: docs/validation-dem.md), so both run three, as their calibrations do; fine runs one (a fine bend
#: takes about an hour on two threads)
COMPARE_PACKINGS = {"coarse": 3, "default": 3}


def calibrate(out_path, resolutions=("coarse",), progress=True, *, start_from=None, cache=True, only=None,
              fit_ucs=False, packings=None, workers=None, scheduler=None, softening=True,
              series_boundary=False) -> dict:
    """Run the calibration (dem.calibrate) and write the parameter file to ``out_path``.

    Levels of an existing file at out_path that are not recalibrated are kept; ``start_from`` names one
    of them to start from instead of Table 4; ``cache`` keeps every finished run so a rerun resumes;
    ``only="diamond"`` runs just the diamond family's step (Table 2) on levels the file holds;
    ``fit_ucs`` fits the matrix's tau_pb / sigma_pb to the lab's UCS / TRS (off by default: at coarse
    it costs the Table 5 segment a quarter of its strength, docs/validation-dem.md); ``packings`` fits the matrix
    bar's E and TRS on their mean over that many packings (None: the level's default,
    :data:`dem.calibrate.DEFAULT_PACKINGS`);
    ``workers`` / ``scheduler``: the independent runs on a dask LocalCluster of that many processes or on
    the cluster at that address (the same numbers as one process); ``softening``: the matrix bonds soften
    with the lab-derived fracture energy (docs/model-dem.md; False: brittle); ``series_boundary``: the boundary
    pairs' two halves in series (docs/model-dem.md, "Boundary stiffness"; False: the whole length at the boundary
    modulus)."""
    from .calibrate import calibrate as _calibrate
    return _calibrate(out_path, resolutions=resolutions, progress=progress, start_from=start_from,
                      cache_dir="default" if cache else None, only=only, fit_ucs=fit_ucs, packings=packings,
                      workers=workers, scheduler=scheduler, softening=softening, series_boundary=series_boundary)


def params_hash(params=None, resolution="coarse") -> str:
    """The params_hash a run with these parameters at this level records (for resuming work)."""
    check_resolution(resolution)
    doc, _ = P.load(params, level=resolution)
    return P.params_hash(doc["levels"][resolution])


def shipped_params() -> dict:
    """The shipped parameter file (dem/params/default.json) as it is written, all its levels."""
    from cases.paramfile import read_params
    return read_params(None, P.DEFAULT_PATH)[0]


def default_seeds(check: str, resolution: str) -> tuple[int, ...]:
    """The packings (seeds) the check ``"compare"`` (the bend cross-check, :data:`COMPARE_PACKINGS`) or
    ``"grit"`` (the grit-shear check, the calibration's :data:`dem.calibrate.GRIT_PACKINGS`) runs."""
    check_resolution(resolution)
    if check == "compare":
        return tuple(range(COMPARE_PACKINGS.get(resolution, 1)))
    if check == "grit":
        from .calibrate import grit_seeds
        return grit_seeds(resolution)
    raise ValueError(f"check = {check!r}: allowed 'compare' or 'grit'")


def set_threads(threads: int) -> None:
    """Run the DEM on ``threads`` numba threads in this process (and the processes it starts): sets
    ``DTRS_DEM_THREADS`` (:func:`dem.engine.threads_for`) and, unless the user set it, the OpenMP wait
    policy that goes with it (dem/__init__.py: two threads spin). Call it before the first run: the
    OpenMP runtime reads the policy when numba starts its threads."""
    import numba.np.ufunc.parallel as numba_parallel

    from . import WAIT_POLICY_GIVEN

    cores = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= cores:
        raise ValueError(f"--threads = {threads}: allowed 1 .. {cores} (the cores of this machine)")
    os.environ["DTRS_DEM_THREADS"] = str(threads)
    if WAIT_POLICY_GIVEN:
        return
    policy = "ACTIVE" if threads >= 2 else "PASSIVE"
    if numba_parallel._is_initialized and os.environ.get("OMP_WAIT_POLICY") != policy:
        import warnings
        warnings.warn(f"dem: numba's threads were started before set_threads({threads}); they keep the wait "
                      f"policy {os.environ.get('OMP_WAIT_POLICY')} (two sleeping threads are slower)",
                      stacklevel=2)
    os.environ["OMP_WAIT_POLICY"] = policy


def add_cli_options(command: str, parser) -> list:
    """Add the DEM's own options of ``dtrs COMMAND`` to ``parser`` (an argparse parser or argument group);
    returns the actions added (the command line refuses them when another solver is chosen)."""
    from .calibrate import DEFAULT_PACKINGS

    add = parser.add_argument
    if command == "run":
        return [add("--threads", type=int, default=None, metavar="N",
                    help="DEM threads (default 1, or DTRS_DEM_THREADS); 2 pays off only on an otherwise idle "
                         "machine (docs/speed.md)")]
    if command == "compare":
        shown = ", ".join(f"{n} at {lvl}" for lvl, n in COMPARE_PACKINGS.items())
        return [add("--packings", type=int, default=None, metavar="N",
                    help=f"run the DEM on N packings (seeds 0 .. N-1) and report means and their spread; "
                         f"the FEM runs once. Default {shown} (one packing is one draw: the matrix bar's TRS "
                         f"scatters by about +-26 %% between packings), 1 at the other levels")]
    if command == "calibrate":
        shown = ", ".join(f"{n} at {lvl}" for lvl, n in DEFAULT_PACKINGS.items())
        return [
            add("--start-from", metavar="LEVEL", choices=P.LEVELS, default=None,
                help="start from this level of --out instead of Table 4 (e.g. coarse for default)"),
            add("--diamond-only", action="store_true",
                help="run only the diamond family's step (Table 2) on the levels --out holds"),
            add("--fit-ucs", action="store_true",
                help="fit the matrix's tau_pb / sigma_pb to the lab's UCS / TRS (off: UCS reported)"),
            add("--series-boundary", action="store_true",
                help="give a diamond/matrix pair its two halves in series, each at its own material's modulus "
                     "(boundary series_stiffness 1; off: the whole length at the boundary modulus)"),
            add("--no-cache", action="store_true",
                help="do not keep finished runs (by default a rerun resumes from them)"),
            add("--packings", type=int, default=None, metavar="N",
                help=f"fit the matrix bar's E and TRS on the mean over N packings (default "
                     f"dem.calibrate.DEFAULT_PACKINGS: {shown})"),
            add("--workers", type=int, default=None, metavar="N",
                help="run the independent runs (packings, grit packings) side by side on a dask LocalCluster "
                     "of N single-thread processes (default: one process)"),
            add("--scheduler", default=None, metavar="ADDR",
                help="... or on the dask cluster at ADDR (e.g. tcp://10.0.0.5:8786)"),
        ]
    return []


def cli_options(command: str, args) -> dict:
    """The keyword arguments of the library call behind ``dtrs COMMAND`` made of the DEM's own options in
    ``args`` (checked here); ``run`` sets the thread count of this process instead (:func:`set_threads`)."""
    if command == "run":
        if args.threads is not None:
            set_threads(args.threads)
        return {}
    if command == "compare":
        packings = args.packings if args.packings is not None else len(default_seeds("compare", args.resolution))
        if isinstance(packings, bool) or not isinstance(packings, int) or packings < 1:
            raise ValueError(f"--packings = {packings}: allowed an integer >= 1")
        return {"seeds": tuple(range(packings))}
    if command == "calibrate":
        return {"start_from": args.start_from, "cache": not args.no_cache,
                "only": "diamond" if args.diamond_only else None, "fit_ucs": args.fit_ucs,
                "series_boundary": args.series_boundary,
                "packings": args.packings, "workers": args.workers, "scheduler": args.scheduler}
    return {}

def code_hash(test: str = "bend") -> str:
    """Hash of the DEM sources that decide a ``test`` run's numbers (the ``code`` field of
    :func:`run_cache_key`); compare.store keys its DEM entries on it."""
    return _code_hash(test)


def run_key(layout, test="bend", resolution="coarse", seed=0, params=None) -> str:
    """:func:`run_cache_key` of a :func:`run` with the default grain model and protocol (the key
    compare.store files the run under, so the store and the calibration's run cache share one rule)."""
    layout, level, _ = _check_inputs(layout, test, resolution, seed, params, "clump")
    return run_cache_key(layout, test, resolution, seed, level, "clump", None)
