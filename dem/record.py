"""One DEM virtual test, from its checked inputs to the :class:`cases.ResultRecord` (and the run cache).

:func:`run` is the function ``dem.api.run`` fronts; it lives here, below the front door, so that the
calibration (:mod:`dem.calibrate`) can run tests without importing :mod:`dem.api`, which imports it.

Input is checked before any expensive work: an unknown test or resolution,
or a parameter file missing a field, raises ``ValueError`` naming the field,
its value and what is allowed. An unstable run raises
:class:`dem.errors.DemInstabilityError`; it never returns a number.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import time
from pathlib import Path

from cases import Layout, ResultRecord, get_layout, outdir

from . import params as P
from .packing import RESOLUTIONS as PACKING_LEVELS
from .packing import check_resolution

TESTS = ("bend", "compression", "grit_shear")
GRAIN_MODELS = ("clump", "cluster")


def versions() -> dict:
    """The versions of dtrs and of the libraries that compute a run, for the record's provenance."""
    import numba
    import numpy
    import scipy

    try:
        from importlib.metadata import version
        dtrs = version("dtrs")
    except Exception:
        dtrs = "unknown"
    return {"dtrs": dtrs, "numpy": numpy.__version__, "numba": numba.__version__, "scipy": scipy.__version__}


def _check_inputs(layout, test, resolution, seed, params, grain_model):
    if test not in TESTS:
        raise ValueError(f"test = {test!r}: allowed {list(TESTS)}")
    check_resolution(resolution)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r}: allowed an integer >= 0")
    if grain_model not in GRAIN_MODELS:
        raise ValueError(f"grain_model = {grain_model!r}: allowed {list(GRAIN_MODELS)}")
    if isinstance(layout, str):
        layout = get_layout(layout)
    if not isinstance(layout, Layout):
        raise ValueError(f"layout = {layout!r}: allowed a cases.Layout or a case name / spec string")
    if test == "grit_shear" and (len(layout.grains) != 1 or not layout.allow_surface_cut):
        raise ValueError(f"test = 'grit_shear' needs a grit layout (one exposed grain, e.g. 'grit-h230'); "
                         f"got {layout.name!r} with {len(layout.grains)} grains")
    disc_mm = 2.0 * PACKING_LEVELS[resolution]["mean_radius_mm"]
    layout.check_resolvable(disc_mm, f"the DEM at {resolution} (discs of {disc_mm:g} mm mean diameter, dem/packing.py)")
    if test == "compression" and layout.grains:
        raise ValueError(f"test = 'compression' runs on the matrix only (layout 'matrix'); "
                         f"got {layout.name!r} with {len(layout.grains)} grains")
    doc, source = P.load(params, level=resolution)
    return layout, doc["levels"][resolution], source


#: files whose source decides a run's numbers (the run cache's key includes their hash): those every
#: test uses, and each test's own driver (an edit of one driver keeps the other tests' records)
_COMMON_SOURCES = ("bonds.py", "bundles.py", "contacts.py", "engine.py", "integrate.py", "kick.py", "mechanisms.py",
                   "model.py", "owned.py", "packing.py", "params.py", "stability.py", "virtual/common.py")
#: modules a run imports that cannot change its numbers (tests/dem/test_api.py holds the two lists
#: to every dem module a run imports)
_NUMBERLESS_SOURCES = ("checkpoint.py", "errors.py")
_TEST_SOURCES = {"bend": "virtual/bend.py", "compression": "virtual/compression.py",
                 "grit_shear": "virtual/grit_shear.py"}


@functools.lru_cache(maxsize=None)
def _code_hash(test: str) -> str:
    """Hash of the sources that decide a ``test`` run's numbers, read once per process (at the first
    run), so that a long calibration keys its cache on the code it started with even if the files are
    edited meanwhile."""
    h = hashlib.sha256()
    root = Path(__file__).parent
    for name in _COMMON_SOURCES + (_TEST_SOURCES[test],):
        h.update(name.encode())
        h.update((root / name).read_bytes())
    # of this module, the functions that make the record (not the calibrate wrapper or the docs)
    for fn in (_check_inputs, run):
        h.update(inspect.getsource(fn).encode())
    return h.hexdigest()[:16]


def run_cache_key(layout: Layout, test, resolution, seed, level: dict, grain_model, protocol) -> str:
    """Key of one run in a run cache: the layout's content hash, the test, level, seed, parameter block,
    grain model, protocol (its dataclass repr) and the hash of the DEM sources that decide the numbers,
    so an edit of the engine never serves a stale record."""
    text = json.dumps({"layout": layout.content_hash(), "test": test, "resolution": resolution, "seed": seed,
                       "params": P.params_hash(level), "grain_model": grain_model, "protocol": repr(protocol),
                       "code": _code_hash(test)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def run(layout, test="bend", resolution="coarse", seed=0, params=None, out_dir=None, progress=True, vtk=True,
        *, grain_model="clump", protocol=None, cache_dir=None, checkpoint="auto") -> ResultRecord:
    """Run one virtual test and return the shared :class:`cases.ResultRecord`.

    layout: a Layout or a case name / spec; params: None (dem/params/default.json), a path or a dict;
    out_dir: where result.json and the VTK series go (VTK only if ``vtk``), through :func:`cases.outdir.writer`
    (one writer, refused with OutputBusyError while another run holds it; written to ``out_dir/.dtrs-staging``
    and committed as one set when complete);
    cache_dir: a run cache (used by the calibration so that a rerun resumes): a record found under
    :func:`run_cache_key` is returned as it was written, a new one is written there atomically, one
    process per entry (another waits for it, then reuses its record);
    checkpoint: where a long run saves its state every few minutes (:mod:`dem.checkpoint`) so that the
    same call, rerun after an interruption, goes on from there: "auto" (the default) puts it beside the
    run cache's record or in ``out_dir`` (no checkpoint if neither is given), None turns it off, a path
    names the file. The file is deleted once the record is written."""
    layout, level, source = _check_inputs(layout, test, resolution, seed, params, grain_model)
    if not (checkpoint is None or checkpoint == "auto" or isinstance(checkpoint, (str, Path))):
        raise ValueError(f"checkpoint = {checkpoint!r}: allowed 'auto', None or a file path")
    if out_dir is not None and not outdir.is_held_staging(out_dir):
        # a direct call: one writer, the run staged and committed as one set (cases/outdir.py), as the CLI's
        # runs are; the runner and the store hold the folder themselves and pass their staging folder
        with outdir.writer(out_dir, what="out_dir") as held:
            staging = held.begin()
            rec = run(layout, test, resolution, seed, params, staging, progress, vtk, grain_model=grain_model,
                      protocol=protocol, cache_dir=cache_dir, checkpoint=checkpoint)
            held.commit()
        return rec
    key = run_cache_key(layout, test, resolution, seed, level, grain_model, protocol)
    if cache_dir is not None:
        path = Path(cache_dir) / f"{test}-{key}.json"
        # one writer per entry: a second calibration into the same cache waits, then reuses the record
        with outdir.entry_lock(cache_dir, f"{test}-{key}.lock"):
            if path.exists():
                rec = ResultRecord.load(path)
                if out_dir is not None:
                    rec.save(Path(out_dir) / "result.json")
                return rec
            if checkpoint == "auto":
                checkpoint = Path(cache_dir) / f"{test}-{key}.checkpoint.npz"
            rec = run(layout, test, resolution, seed, params, out_dir, progress, vtk, grain_model=grain_model,
                      protocol=protocol, checkpoint=checkpoint)
            rec.save(path)
        return rec
    if checkpoint == "auto":
        checkpoint = None if out_dir is None else Path(out_dir) / f"checkpoint_{test}.npz"
    ck = None
    if checkpoint is not None:
        from .checkpoint import Checkpoint
        ck = Checkpoint(checkpoint, key)
    from .virtual.bend import BendProtocol, run_bend
    from .virtual.common import make_simulation
    from .virtual.compression import CompressionProtocol, run_compression
    from .virtual.grit_shear import run_grit_shear

    t0 = time.perf_counter()
    frame = None
    if out_dir is not None and vtk:
        from .vtk import VtkSeries
        frame = VtkSeries(out_dir, prefix=f"dem_{test}")
    spec = layout.specimen
    if test == "bend":
        proto = protocol or BendProtocol()
        sim = make_simulation(layout, level, resolution, seed, grain_model, inertia_scale=proto.inertia_scale)
        out = run_bend(sim, layout, proto, progress, frame, checkpoint=ck)
    elif test == "compression":
        proto = protocol or CompressionProtocol()
        sim = make_simulation(None, level, resolution, seed, grain_model, box_mm=(proto.side_mm, proto.side_mm))
        out = run_compression(sim, proto, progress, frame, checkpoint=ck)
    else:
        from .virtual.grit_shear import GRIT_RADIUS_SCALE
        sim = make_simulation(layout, level, resolution, seed, grain_model, radius_scale=GRIT_RADIUS_SCALE)
        out = run_grit_shear(sim, layout, protocol, progress, frame, checkpoint=ck)
    wall = time.perf_counter() - t0
    if ck is not None:
        wall += ck.wall_before_s      # the earlier processes' share of a resumed run
    if frame is not None:
        frame.close()
    extra = {k: v for k, v in out.items() if k not in ("deflection_mm", "force_n", "peak_force_n", "trs_mpa",
                                                         "stiffness_n_per_mm", "crack_path_mm", "debonded_grains",
                                                         "ucs_mpa", "e_gpa", "nu", "critical_force_n")}
    extra.update({"energies_j_per_m": sim.energies(), "dt_s": sim.dt, "dt_crit_s": sim.dt_crit,
                  "timestep_rule": sim.timestep_rule, "steps": sim.step,
                  "model": sim.model.stats, "grain_model": grain_model, "local_damping": sim.alpha,
                  "n_broken_bonds": int(len(sim.broken())), "threads": sim.threads,
                  # the softening parallel bonds (dem.bonds.bond_law): how many there are, how many would snap
                  # back (brittle at their peak instead), how many are softened but intact at the end
                  "softening_bonds": {"n": sim.n_softening_bonds, "n_snapback": sim.n_snapback_bonds,
                                      "n_softened_intact": int(((sim.pb_kap > 1.0) & (sim.pb_ok == 1)).sum())}})
    if ck is not None:
        extra["checkpoint"] = ck.info()
    if test == "compression":
        rec = ResultRecord(test=test, solver="dem", case=layout.label, resolution=resolution,
                           layout_hash=layout.content_hash(), thickness_mm=spec.thickness_mm,
                           deflection_mm=out["deflection_mm"],
                           force_n=[f * spec.thickness_mm for f in out["force_n_per_mm"]],
                           peak_force_n=max(out["force_n_per_mm"]) * spec.thickness_mm,
                           ucs_mpa=out["ucs_mpa"], e_gpa=out["e_gpa"], nu=out["nu"])
    else:
        rec = ResultRecord(test=test, solver="dem", case=layout.label, resolution=resolution,
                           layout_hash=layout.content_hash(), thickness_mm=spec.thickness_mm,
                           deflection_mm=out["deflection_mm"], force_n=out["force_n"],
                           peak_force_n=out["peak_force_n"], trs_mpa=out.get("trs_mpa"),
                           stiffness_n_per_mm=out.get("stiffness_n_per_mm"),
                           stiffness_definition="load_pin_travel" if out.get("stiffness_n_per_mm") is not None else None,
                           critical_force_n=out.get("critical_force_n"),
                           crack_path_mm=out.get("crack_path_mm", []), debonded_grains=out.get("debonded_grains", []))
    rec.wall_s = wall
    rec.seed = seed
    rec.params_hash = P.params_hash(level)
    rec.params_source = source
    rec.versions = versions()
    rec.extra = extra
    rec.validate()
    if out_dir is not None:
        rec.save(Path(out_dir) / "result.json")
    if ck is not None:
        ck.clear()
    return rec
