"""Calibration of the micro-parameters, by code: this module WRITES the parameter file.

Targets (the paper's Tables 1 and 3, lab values): matrix E = 13.8 GPa
(bending), TRS = 1120 MPa, UCS = 1681 MPa; grit-shear critical force at
H = 230 um = 70.5 N. Verification without refitting: H = 280 um (67.3 N).

Procedure per resolution level, starting from Table 4 (dem.params.TABLE4_START)
in one of two bond structures (:func:`start_level`): ``pb_only`` (default:
parallel bonds only, E_pb = E_c) or ``table4`` (Table 4 as read: stiff, weak
contact bonds with E_c = 10 E_pb beside soft, strong parallel bonds). With
``table4`` the coarse matrix bar's TRS went 245 / 531 / 614 MPa at
sigma_pb = 3e8 / 6.8e8 / 7.6e8 Pa and did not fail within 6 mm of pin
travel at 1.37e9 and 1.52e9 Pa, so 1120 MPa was out of reach (docs/model-dem.md, Parameter file).

1. **Moduli.** The lab E is a bending modulus read from the crosshead
   (loading-pin) travel of the three-point bend (Table 1, "Ec"), so the
   model is read the same way: an elastic (unbreakable) bend of the matrix
   bar gives the pin-travel stiffness k over the force band the record's
   10-40 %-of-peak secant covers at the lab's peak (TRS 1120 MPa), and the
   apparent modulus E_app = k L^3 / (48 I) = k L^3 / (4 b h^3) (the formula
   fem.calibrate uses) is brought to 13.8 GPa by scaling the matrix contact
   and parallel-bond moduli together (the elastic response is linear in
   them, but the pin-travel reading is not quite: at a given force a
   stiffer packing has fewer surface discs touching a pin; so power-law
   corrections with the measured exponent until E_app is within 0.5 %, at
   most MAX_E_STEPS). The boundary family takes the matrix
   moduli. Reported beside it: the midspan-gauge stiffness and the
   Timoshenko E it implies (the previous calibration's definition), and the
   compression E (larger: the contact springs add to the bonds in
   compression only, a bimodular packing).
2. **Strength.** All matrix strengths are scaled together (their ratios
   kept) to hit the matrix bar's TRS, by :func:`solve_scale` (power-law
   steps, then bisection once bracketed; the file keeps the best *measured*
   iterate, never an extrapolated one).
3. **UCS / TRS**, fitted by the matrix's parallel-bond shear / tensile
   strength ratio (the bend fails in tension, the compression in shear
   bands: with Table 4's ratio of 1 the coarse UCS was 3107 MPa, 1.85 x the
   lab, at the lab TRS); then the strengths are refitted to the TRS at that
   ratio and the UCS measured there. The boundary keeps its own ratio.
4. **Boundary strength** scaled the same way to the grit-shear critical
   force at H = 230 um, on the MEAN over the six orientations of
   ``cases.catalogue.grit_orientation_set`` and the level's packings
   ``GRIT_PACKINGS`` (twelve at coarse: a coarse grain holds 9-21 boundary
   bonds, so one packing is one noisy draw, and three left a standard error
   of 8 N; ``python -m dem.levels --grit LEVEL`` prints the per-angle, per-packing numbers).

The matrix steps 1-2 run on ``DEFAULT_PACKINGS`` of the level (three at
coarse and default) unless ``packings`` says otherwise: their readings are means over
the packings.
5. **Verification**, no refit: the same mean at H = 280 um, and the Table 5
   segment (``verify-30-40-c50``, lab TRS 786 MPa, the paper's PFC2D 743).

6. **Diamond** (:func:`calibrate_diamond`): kn/ks to nu, moduli to E, strengths to UCS of Table 2,
   by compressing a block of diamond-bonded discs. Diamond grains are rigid clumps in the default
   grain model, so only ``grain_model="cluster"`` uses these bonds.
"""

from __future__ import annotations

import copy
import datetime as _dt
import json
import math
from pathlib import Path

import numpy as np

from cases import atomic_write_text, get_layout

from . import params as P

TARGETS = {"e_gpa": 13.8, "trs_mpa": 1120.0, "ucs_mpa": 1681.0, "grit_h230_n": 70.5, "grit_h280_n": 67.3}
#: the diamond family (Table 2, lab): E, nu, UCS; fitted by compression of a diamond block (calibrate_diamond)
DIAMOND_TARGETS = {"e_gpa": 940.0, "nu": 0.095, "ucs_mpa": 4853.0}
#: side of the diamond block compressed for the diamond family (mm); the discs are the level's own
DIAMOND_BOX_MM = 3.0
VERIFY = {"segment_case": "verify-30-40-c50", "segment_trs_mpa": 786.0, "segment_trs_paper_pfc2d_mpa": 743.0,
          "grit_h280_paper_pfc2d_n": 68.0}
#: packings (seeds) the grit-shear mean runs over, each at the six orientations, by level. The packing is
#: the independent draw: at coarse the packings' means scatter with a std of 14 N (12 packings),
#: so three give a standard error of 8 N (11 % of the 70.5 N target) and twelve 4 N (docs/validation.md,
#: Packing statistics); a default grit run costs about 4 x a coarse one (twelve packings on two workers: 72
#: runs an iterate in about 4 minutes), a fine one 16 x
GRIT_PACKINGS = {"coarse": 12, "default": 12, "fine": 3}


def grit_seeds(level_name: str) -> tuple[int, ...]:
    """The packings the grit mean of ``level_name`` runs over (:data:`GRIT_PACKINGS`)."""
    return tuple(range(GRIT_PACKINGS[level_name]))
E_TOL = 0.005
MAX_E_STEPS = 4


def _doc(levels: dict, provenance: dict) -> dict:
    return {"format": P.FORMAT, "version": P.VERSION, "provenance": provenance, "levels": levels}


#: the run cache of the calibration in progress (set by :func:`calibrate`; None: no cache)
_CACHE: dict = {"dir": None}


def default_cache_dir() -> Path:
    """Where the calibration keeps each finished run (``$DTRS_CACHE/calibration/dem``), so that an
    interrupted calibration resumes: every run is written atomically, keyed by its inputs and the hash
    of the DEM sources (dem.record.run_cache_key)."""
    from .packing import cache_dir
    return cache_dir().parent / "calibration" / "dem"


#: where the calibration's independent runs go (set by :func:`calibrate`): None, this process, one run
#: after the other; else a dask.distributed Client (a LocalCluster of worker processes, or a cluster)
_POOL: dict = {"client": None, "progress": False}


class _Deferred:
    """A run for this process, made when its result is asked for (the serial stand-in of a dask future,
    so that the order and the early exits of the serial calibration are kept). Its arguments are copied
    when it is made: a level edited afterwards does not change it."""

    def __init__(self, fn, args):
        self._fn, self._args, self._done, self._value = fn, copy.deepcopy(args), False, None

    def result(self):
        if not self._done:
            self._value, self._done = self._fn(*self._args), True
        return self._value


def _in_worker(cache_dir, fn, args):
    """``fn(*args)`` in a dask worker, with the calibration's run cache (each worker process has its
    own copy of this module; a thread worker shares the caller's, and sets the same value)."""
    before = _CACHE["dir"]
    _CACHE["dir"] = cache_dir
    try:
        return fn(*args)
    finally:
        _CACHE["dir"] = before


def _submit(fn, *args):
    """Start ``fn(*args)`` where :data:`_POOL` says; returns something with ``.result()``."""
    client = _POOL["client"]
    if client is None:
        return _Deferred(fn, args)
    return client.submit(_in_worker, _CACHE["dir"], fn, args, pure=False)


def _map(fn, arg_tuples):
    """``[fn(*a) for a in arg_tuples]``, the runs side by side on the pool's workers if there is one
    (with a bar over the runs when the calibration shows progress: the workers' own bars are off)."""
    futures = [_submit(fn, *a) for a in arg_tuples]
    _show_progress(futures, fn.__name__.strip("_"))
    return [f.result() for f in futures]


def _show_progress(futures, label: str) -> None:
    """A bar over futures on the pool's workers as they finish (nothing serially: each run has its own)."""
    if _POOL["client"] is None or not _POOL["progress"] or len(futures) < 2:
        return
    from dask.distributed import as_completed
    from tqdm import tqdm
    with tqdm(total=len(futures), desc=f"{label} on workers", unit="task") as bar:
        for _ in as_completed(futures):
            bar.update()


def _bar(progress: bool) -> bool:
    """Progress bars only when the runs are made in this process (workers' bars would interleave)."""
    return progress and _POOL["client"] is None


def _run(layout, test, level_name, level, seed, progress, protocol=None):
    from .record import run
    return run(layout, test=test, resolution=level_name, seed=seed, params=_doc({level_name: level}, {}),
               progress=progress, vtk=False, protocol=protocol, cache_dir=_CACHE["dir"])


def _elastic_bend(level_name, level, seed, progress):
    from .virtual.bend import BendProtocol
    return _run(get_layout("matrix"), "bend", level_name, P.unbreakable_level(level), seed, progress,
                BendProtocol(max_travel_mm=0.8))


def _moduli_readings(level_name, level, seed, progress, compression=True) -> dict:
    """Elastic readings of the matrix bar: pin-travel E_app (the fitted one), midspan gauge and Timoshenko E."""
    from .virtual.bend import apparent_modulus_gpa, gauge_stiffness_elastic, pin_stiffness_elastic
    spec = get_layout("matrix").specimen
    f_peak = spec.force_from_trs_n(TARGETS["trs_mpa"])
    rec = _elastic_bend(level_name, level, seed, progress)
    k_pin = pin_stiffness_elastic(rec, 0.1 * f_peak, 0.4 * f_peak)
    k_gauge = gauge_stiffness_elastic(rec)
    out = {"k_pin_n_per_mm": k_pin, "e_app_pin_travel_gpa": apparent_modulus_gpa(k_pin, spec),
           "k_gauge_n_per_mm": k_gauge, "e_app_midspan_gauge_gpa": apparent_modulus_gpa(k_gauge, spec),
           "force_band_n": [0.1 * f_peak, 0.4 * f_peak]}
    if compression:
        _add_compression(out, level_name, level, seed, progress)
    return out


def _check_packings(packings) -> None:
    if not (isinstance(packings, int) and packings >= 1):
        raise ValueError(f"packings = {packings!r}: allowed an integer >= 1")


def _mean_readings(level_name, level, seeds, progress) -> dict:
    """:func:`_moduli_readings` (no compression) averaged over packings ``seeds``; one seed: that reading."""
    each = _map(_moduli_readings, [(level_name, level, sd, _bar(progress), False) for sd in seeds])
    if len(each) == 1:
        return each[0]
    out = {k: (float(np.mean([e[k] for e in each])) if isinstance(v, float) else v) for k, v in each[0].items()}
    out["per_seed"] = {str(sd): e for sd, e in zip(seeds, each)}
    return out


def _add_compression(reading, level_name, level, seed, progress):
    """Add the elastic compression E and nu, and the Timoshenko E of the gauge stiffness, to a reading."""
    from .virtual.bend import modulus_from_line_stiffness
    spec = get_layout("matrix").specimen
    e_c, nu = _elastic_e(level_name, level, seed, progress)
    k_line = reading["k_gauge_n_per_mm"] / (1e-6 * spec.thickness_mm)          # N/mm (3D) -> N/m per m
    reading["e_timoshenko_gauge_gpa"] = modulus_from_line_stiffness(k_line, nu, spec.span_mm * 1e-3,
                                                                    spec.height_mm * 1e-3) / 1e9
    reading["e_compression_elastic_gpa"] = e_c
    reading["nu_compression"] = nu


def _elastic_e(level_name, level, seed, progress):
    from .virtual.compression import CompressionProtocol
    rec = _run(get_layout("matrix"), "compression", level_name, P.unbreakable_level(level), seed, progress,
               CompressionProtocol(max_strain=0.004))
    return rec.e_gpa, rec.nu


STRENGTH_KEYS = ("pb_tensile_pa", "pb_shear_pa", "cb_tensile_pa", "cb_shear_pa")
STRUCTURES = ("pb_only", "table4")


def _set_strength(block: dict, pb_tensile_pa: float) -> None:
    """Scale all strengths of a family so that its parallel-bond tensile strength is pb_tensile_pa
    (ratios between the strengths kept)."""
    f = pb_tensile_pa / block["pb_tensile_pa"]
    for k in STRENGTH_KEYS:
        block[k] *= f


def _log_slope(a: dict, others: list) -> float:
    """d log(value) / d log(s) between iterate a and the first of others (1 if there is none), clipped
    to 0.2-2 so that one noisy pair cannot send the next step far off."""
    if not others or others[0]["s"] == a["s"]:
        return 1.0
    b = others[0]
    slope = math.log(a["value"] / b["value"]) / math.log(a["s"] / b["s"])
    return min(max(slope, 0.2), 2.0)


def solve_scale(measure, s0: float, target: float, tol: float, max_iter: int, log=print, label=""):
    """Find s with measure(s) ~ target for an increasing response (None = no failure: too strong).

    Steps: proportional (power law with the log-slope of the two measured iterates nearest the target
    on its side, clipped to 0.2-2) while the target is not bracketed; geometric bisection once it is. Returns (best s, history) where best
    is the measured iterate closest to the target in log: the file only ever holds measured values."""
    hist = []
    s = s0
    for it in range(max_iter):
        val = measure(s)
        hist.append({"iteration": it, "s": s, "value": val})
        log(f"{label} iteration {it}: s = {s:.4g} -> {val} (target {target})")
        if val is not None and abs(val / target - 1) <= tol:
            break
        below = [h for h in hist if h["value"] is not None and h["value"] < target]
        above = [h for h in hist if h["value"] is None or h["value"] > target]
        if below and above:
            lo = max(h["s"] for h in below)
            hi = min(h["s"] for h in above)
            s = math.sqrt(lo * hi)
        elif below:
            meas = sorted(below, key=lambda h: h["s"])
            s = meas[-1]["s"] * (target / meas[-1]["value"]) ** (1.0 / _log_slope(meas[-1], meas[-2:-1]))
        else:
            low = min(h["s"] for h in above)
            known = sorted((h for h in above if h["value"] is not None), key=lambda h: h["s"])
            if known and known[0]["s"] == low:
                s = low * (target / known[0]["value"]) ** (1.0 / _log_slope(known[0], known[1:2]))
            else:
                s = 0.5 * low      # the smallest s did not fail at all: halve it
    measured = [h for h in hist if h["value"] is not None]
    if not measured:
        raise RuntimeError(f"{label}: no iterate failed within the test's limits; history {hist}")
    best = min(measured, key=lambda h: abs(math.log(h["value"] / target)))
    return best["s"], best["value"], hist


def matrix_fracture_energy_j_m2(targets: dict = TARGETS) -> float:
    """The matrix bonds' fracture energy G_f (J/m^2), from the lab's matrix bend alone (docs/model-dem.md):
    G_f = TRS^2 S / (18 E) = TRS eps_TRS S / 18, the elastic energy the lab's bar holds at its peak per unit of
    its cross-section b h (W = F^2 / (2 k), F = 2 TRS b h^2 / (3 S), k = 48 E I / S^3, I = b h^3 / 12), with
    eps_TRS = TRS / E = 8.1 % the lab's strain at rupture and S = 25 mm its span. The lab's bar breaks at its
    peak, unstably, so a crack through it cannot have consumed more: an upper bound on G_f (126 kJ/m^2), the
    most the data allow the matrix to redistribute. It is a material constant: the same at every level."""
    spec = get_layout("matrix").specimen
    trs = targets["trs_mpa"] * 1e6
    return trs * trs * spec.span_mm * 1e-3 / (18.0 * targets["e_gpa"] * 1e9)


def start_level(structure: str) -> dict:
    """Table 4 starting values, in one of the bond structures.

    ``table4``: Table 4 as read (stiff weak contact bonds, E_c = 10 E_pb, plus strong soft parallel
    bonds); ``pb_only``: no contact bonds and E_pb = E_c, the remedy we use (docs/model-dem.md, Parameter file: with
    Table 4's structure the TRS saturated far below 1120 MPa within 6 mm of pin travel)."""
    if structure not in STRUCTURES:
        raise ValueError(f"structure = {structure!r}: allowed {list(STRUCTURES)}")
    level = copy.deepcopy(P.TABLE4_START)
    if structure == "pb_only":
        for fam in ("matrix", "boundary"):
            level[fam]["cb_tensile_pa"] = 0.0
            level[fam]["cb_shear_pa"] = 0.0
            level[fam]["pb_modulus_pa"] = level[fam]["contact_modulus_pa"]
    return level


def calibrate_level(level_name: str, seed: int = 0, tol: float = 0.02, max_iter: int = 5, progress: bool = True,
                    log=print, structure: str = "pb_only", start: dict | None = None,
                    start_label: str = "Table 4", fit_ucs: bool = False, packings: int = 1,
                    softening: bool = True, series_boundary: bool = False) -> tuple[dict, dict]:
    """Calibrate one level; returns (family blocks, history).

    series_boundary: the boundary family's series_stiffness (dem.params; docs/model-dem.md, "Boundary
    stiffness"): 1 gives a diamond/matrix pair its two halves in series; it is set before the first run,
    so every step, the grit fit included, reads it.

    packings: the matrix bar's E and TRS (steps 1 and 2) are fitted on their mean over this many packings
    (seeds ``seed`` .. ``seed + packings - 1``); 1, a single packing, is what the shipped file used. At
    coarse the bending reading scatters by 8 % between packings and seed 0 is the softest of four
    (docs/validation.md, Packing statistics), so one packing fits the moduli to its own draw.

    start: the family blocks to start from (default Table 4 in ``structure``), e.g. a coarser level's
    calibrated values: the same steps run from there (fewer iterations); the history says where it
    started. With a start, the boundary strength keeps the start's boundary / matrix ratio when the
    matrix strength moves (step 2), instead of restarting at the matrix strength."""
    _check_packings(packings)
    seeds = tuple(range(seed, seed + packings))
    level = copy.deepcopy(start) if start is not None else start_level(structure)
    # the matrix bonds soften with the lab-derived fracture energy (softening=False: brittle, G_f = 0); the
    # boundary and diamond bonds stay brittle (their own laws)
    level["matrix"]["pb_fracture_energy_j_m2"] = matrix_fracture_energy_j_m2() if softening else 0.0
    for fam in ("boundary", "diamond"):
        level[fam]["pb_fracture_energy_j_m2"] = 0.0
    level["boundary"]["series_stiffness"] = 1.0 if series_boundary else 0.0
    b_over_m = (level["boundary"]["pb_tensile_pa"] / level["matrix"]["pb_tensile_pa"]) if start is not None else 1.0
    from .engine import DEFAULT_TIMESTEP
    hist: dict = {"targets": TARGETS, "structure": structure, "start": start_label, "fit_ucs": fit_ucs,
                  "series_boundary": series_boundary,
                  "matrix_fracture_energy_j_m2": level["matrix"]["pb_fracture_energy_j_m2"],
                  "matrix_fracture_energy_rule": ("TRS^2 S / (18 E) of the lab's matrix bend "
                                                  "(dem.calibrate.matrix_fracture_energy_j_m2)") if softening
                  else "0: brittle",
                  "timestep_rule": DEFAULT_TIMESTEP, "start_values": copy.deepcopy(level), "steps": [],
                  "matrix_seeds": list(seeds)}
    # 1. moduli (matrix; the boundary takes the matrix moduli), to the lab's bending modulus read on
    #    the loading-pin travel (Euler-Bernoulli), as the lab and the FEM read it
    readings = [_mean_readings(level_name, level, seeds, progress)]
    scales = [1.0]
    for _ in range(MAX_E_STEPS):
        r = readings[-1]["e_app_pin_travel_gpa"]
        if abs(r / TARGETS["e_gpa"] - 1) <= E_TOL:
            break
        # E_app ~ scale^a: a = 1 for a linear elastic bar; less, because the number of surface discs
        # touching a pin at a given force falls as the packing stiffens (measured a ~ 0.8-0.9)
        a = 1.0
        if len(readings) >= 2:
            a = math.log(r / readings[-2]["e_app_pin_travel_gpa"]) / math.log(scales[-1] / scales[-2])
            a = min(max(a, 0.3), 1.5)
        f = (TARGETS["e_gpa"] / r) ** (1.0 / a)
        scales.append(scales[-1] * f)
        for k in ("contact_modulus_pa", "pb_modulus_pa"):
            level["matrix"][k] *= f
            level["boundary"][k] = level["matrix"][k]
        readings.append(_mean_readings(level_name, level, seeds, progress))
    _add_compression(readings[-1], level_name, level, seed, progress)
    scale = scales[-1]
    mod = readings[-1]
    hist["steps"].append({"step": "moduli", "definition": "E_app = k L^3 / (4 b h^3), k on loading-pin travel",
                          "scale": scale, "readings": readings})
    log(f"[{level_name}] moduli x{scale:.4g}: E_app(pin travel) {readings[0]['e_app_pin_travel_gpa']:.4g} -> "
        f"{mod['e_app_pin_travel_gpa']:.4g} GPa (target {TARGETS['e_gpa']}); midspan gauge E_app "
        f"{mod['e_app_midspan_gauge_gpa']:.4g}, Timoshenko {mod['e_timoshenko_gauge_gpa']:.4g}, "
        f"compression {mod['e_compression_elastic_gpa']:.4g} GPa, nu {mod['nu_compression']:.3g}")
    # 2. matrix strength from the TRS of the matrix bar
    matrix = get_layout("matrix")
    trs_recs = {}

    def trs_of(s):
        _set_strength(level["matrix"], s)
        recs = _map(_run, [(matrix, "bend", level_name, level, sd, _bar(progress)) for sd in seeds])
        trs_each = [r.trs_mpa for r in recs]
        trs_mean = None if any(t is None for t in trs_each) else float(np.mean(trs_each))

        def mean(get):
            vals = [get(r) for r in recs]
            return None if any(v is None for v in vals) else float(np.mean(vals))
        hist["steps"].append({"step": "trs", "pb_tensile_pa": s, "trs_mpa": trs_mean,
                              "pb_shear_over_tensile": level["matrix"]["pb_shear_pa"] / level["matrix"]["pb_tensile_pa"],
                              "peak_force_n": mean(lambda r: r.peak_force_n),
                              "stiffness_n_per_mm": mean(lambda r: r.stiffness_n_per_mm),
                              "e_app_pin_travel_gpa": mean(lambda r: r.extra["e_app_pin_travel_gpa"]),
                              "stiffness_midspan_gauge_n_per_mm": mean(lambda r: r.extra["stiffness_midspan_gauge_n_per_mm"]),
                              "e_app_midspan_gauge_gpa": mean(lambda r: r.extra["e_app_midspan_gauge_gpa"]),
                              "wall_s": sum(r.wall_s for r in recs),
                              **({"trs_mpa_per_seed": trs_each} if len(seeds) > 1 else {})})
        trs_recs[s] = hist["steps"][-1]
        return trs_mean

    s_best, trs, _ = solve_scale(trs_of, level["matrix"]["pb_tensile_pa"], TARGETS["trs_mpa"], tol, max_iter, log,
                                 f"[{level_name}] TRS")
    _set_strength(level["matrix"], s_best)
    # the boundary starts at the matrix tensile strength (from Table 4), or keeps the start's ratio to
    # it; its shear / tensile ratio is its own (Table 4's 1, or the start's), not the matrix's
    b_shear_ratio = level["boundary"]["pb_shear_pa"] / level["boundary"]["pb_tensile_pa"]
    for k in STRENGTH_KEYS:
        level["boundary"][k] = level["matrix"][k] * b_over_m
    level["boundary"]["pb_shear_pa"] = level["boundary"]["pb_tensile_pa"] * b_shear_ratio
    # 3. UCS / TRS, fitted by the matrix's parallel-bond shear / tensile strength ratio r: the bend
    #    fails in tension (its TRS did not move when r went from 1 to 0.5: 1161.38 MPa both), the
    #    compression in shear bands, so r sets UCS / TRS; below r ~ 0.3 shear bonds break in the bend
    #    too and TRS falls with UCS (coarse: TRS 1104 -> 1027 MPa at r = 0.30), so r is fitted on the
    #    RATIO (both measured at the same strengths; the ratio hardly depends on their scale), then the
    #    strengths are refitted to the TRS at that r and the UCS is measured there and reported. Where
    #    the ratio cannot reach the lab's (the coarse packing levels off near 1.6), the measured r
    #    closest to it is kept (solve_scale keeps measured iterates only).
    ucs_recs = {}
    ratio_target = TARGETS["ucs_mpa"] / TARGETS["trs_mpa"]

    def ucs_of(r):
        level["matrix"]["pb_shear_pa"] = r * level["matrix"]["pb_tensile_pa"]
        rec = _run(matrix, "compression", level_name, level, seed, progress)
        hist["steps"].append({"step": "ucs", "pb_shear_over_tensile": r,
                              "pb_tensile_pa": level["matrix"]["pb_tensile_pa"], "ucs_mpa": rec.ucs_mpa,
                              "e_gpa": rec.e_gpa, "nu": rec.nu})
        ucs_recs[r] = rec
        return rec.ucs_mpa

    def ratio_of(r):
        u = ucs_of(r)
        t = trs_of(level["matrix"]["pb_tensile_pa"])
        hist["steps"].append({"step": "ucs_over_trs", "pb_shear_over_tensile": r, "ucs_mpa": u, "trs_mpa": t,
                              "ratio": None if (u is None or t is None) else u / t})
        return None if (u is None or t is None) else u / t

    r_best = level["matrix"]["pb_shear_pa"] / level["matrix"]["pb_tensile_pa"]
    if fit_ucs:
        r_best, ratio, _ = solve_scale(ratio_of, r_best, ratio_target, tol, max_iter, log,
                                       f"[{level_name}] UCS / TRS (tau_pb / sigma_pb)")
        level["matrix"]["pb_shear_pa"] = r_best * level["matrix"]["pb_tensile_pa"]
        trs = trs_of(level["matrix"]["pb_tensile_pa"])
        if trs is None or abs(trs / TARGETS["trs_mpa"] - 1) > tol:
            s_best, trs, _ = solve_scale(trs_of, level["matrix"]["pb_tensile_pa"], TARGETS["trs_mpa"], tol, max_iter,
                                         log, f"[{level_name}] TRS (refit at tau_pb / sigma_pb = {r_best:.4g})")
            _set_strength(level["matrix"], s_best)
        s_best = level["matrix"]["pb_tensile_pa"]
        trs = trs_recs[s_best]["trs_mpa"]
    ucs_of(r_best)
    rec = ucs_recs[r_best]
    log(f"[{level_name}] UCS {rec.ucs_mpa} MPa (lab {TARGETS['ucs_mpa']}) at tau_pb / sigma_pb = {r_best:.4g}, "
        f"E(10-40 % of peak) {rec.e_gpa} GPa")
    best = trs_recs[s_best]
    hist["result"] = {"e_app_pin_travel_elastic_gpa": mod["e_app_pin_travel_gpa"],
                      "e_app_pin_travel_trs_run_gpa": best["e_app_pin_travel_gpa"],
                      "stiffness_pin_travel_n_per_mm": best["stiffness_n_per_mm"],
                      "stiffness_midspan_gauge_n_per_mm": best["stiffness_midspan_gauge_n_per_mm"],
                      "e_app_midspan_gauge_trs_run_gpa": best["e_app_midspan_gauge_gpa"],
                      "e_timoshenko_gauge_gpa": mod["e_timoshenko_gauge_gpa"],
                      "e_compression_elastic_gpa": mod["e_compression_elastic_gpa"],
                      "nu_elastic": mod["nu_compression"], "trs_mpa": trs, "ucs_mpa": rec.ucs_mpa,
                      "matrix_pb_shear_over_tensile": r_best, "e_compression_secant_gpa": rec.e_gpa}
    # 4. boundary strength from grit shear at H = 230 um: mean over orientations and packings
    def grit_of(s):
        _set_strength(level["boundary"], s)
        m = grit_mean("grit-h230", level_name, level)
        hist["steps"].append({"step": "grit_h230", "boundary_pb_tensile_pa": s, **m})
        return m["mean_n"]

    # the grit response is rough (few boundary bonds at coarse): more, cheap iterations
    s_best, fc, _ = solve_scale(grit_of, level["boundary"]["pb_tensile_pa"], TARGETS["grit_h230_n"], tol,
                                2 * max_iter, log, f"[{level_name}] grit H=230 (mean)")
    _set_strength(level["boundary"], s_best)
    hist["result"]["grit_h230_n"] = fc
    hist["result"]["grit_h230"] = next(h for h in hist["steps"] if h["step"] == "grit_h230"
                                       and h["boundary_pb_tensile_pa"] == s_best)
    # 5. verification, no refit (the segment bend beside the grit runs when there are workers)
    seg_run = _submit(_run, get_layout(VERIFY["segment_case"]), "bend", level_name, level, seed, _bar(progress))
    m = grit_mean("grit-h280", level_name, level)
    hist["result"]["grit_h280_n"] = m["mean_n"]
    hist["result"]["grit_h280"] = m
    log(f"[{level_name}] verification grit H=280: mean F_crit {m['mean_n']} N (lab {TARGETS['grit_h280_n']})")
    seg = seg_run.result()
    hist["result"]["segment"] = {
        "case": VERIFY["segment_case"], "trs_mpa": seg.trs_mpa, "lab_trs_mpa": VERIFY["segment_trs_mpa"],
        "paper_pfc2d_trs_mpa": VERIFY["segment_trs_paper_pfc2d_mpa"], "peak_force_n": seg.peak_force_n,
        "stiffness_pin_travel_n_per_mm": seg.stiffness_n_per_mm,
        "stiffness_midspan_gauge_n_per_mm": seg.extra["stiffness_midspan_gauge_n_per_mm"],
        "e_app_pin_travel_gpa": seg.extra["e_app_pin_travel_gpa"], "debonded_grains": len(seg.debonded_grains),
        "n_broken_bonds": seg.extra["n_broken_bonds"], "wall_s": seg.wall_s}
    log(f"[{level_name}] verification {VERIFY['segment_case']}: TRS {seg.trs_mpa} MPa (lab {VERIFY['segment_trs_mpa']}), "
        f"k_pin {seg.stiffness_n_per_mm} N/mm")
    # 6. the diamond family (Table 2), independent of the rest (the clump model does not use its bonds)
    hist["diamond"] = calibrate_diamond(level_name, level, seed, tol, progress=progress, log=log)
    return level, hist


def _diamond_block_level(level: dict) -> dict:
    """A level whose matrix family is the diamond family (bonds and density): a diamond block."""
    out = copy.deepcopy(level)
    out["matrix"] = copy.deepcopy(level["diamond"])
    return out


def _diamond_compression(level_name, level, seed, progress, elastic: bool):
    from .virtual.compression import CompressionProtocol
    block = _diamond_block_level(level)
    if elastic:
        return _run(get_layout("matrix"), "compression", level_name, P.unbreakable_level(block), seed, progress,
                    CompressionProtocol(side_mm=DIAMOND_BOX_MM, max_strain=0.004))
    return _run(get_layout("matrix"), "compression", level_name, block, seed, progress,
                CompressionProtocol(side_mm=DIAMOND_BOX_MM, max_strain=0.05))


def calibrate_diamond(level_name: str, level: dict, seed: int = 0, tol: float = 0.02, max_iter: int = 6,
                      progress: bool = False, log=print) -> dict:
    """Fit the diamond family to Table 2 (E 940 GPa, nu 0.095, UCS 4853 MPa) by compressing a
    DIAMOND_BOX_MM square block of diamond-bonded discs (the level's disc sizes) between frictionless
    platens, the matrix's compression test on the diamond family. Modifies ``level["diamond"]``.

    1. nu: in a bonded disc packing nu is set by the stiffness ratio kn/ks (contact and parallel bond
       together), not by the modulus; solved on the elastic (unbreakable) block by solve_scale.
    2. E: the contact and parallel-bond moduli scaled together (their ratio kept) to the elastic
       compression E (10-40 % of the peak); the response is linear in them, so one correction and a check.
    3. UCS: all strengths scaled together to the block's peak stress, solve_scale.
    The diamond bonds act only in ``grain_model="cluster"``; the default clump model uses the density."""
    d = level["diamond"]
    hist: dict = {"step": "diamond", "targets": DIAMOND_TARGETS, "box_mm": DIAMOND_BOX_MM,
                  "start": copy.deepcopy(d), "nu": [], "e": [], "ucs": []}

    def nu_of(ratio):
        d["contact_kn_ks"] = d["pb_kn_ks"] = ratio
        rec = _diamond_compression(level_name, level, seed, progress, elastic=True)
        hist["nu"].append({"kn_ks": ratio, "nu": rec.nu, "e_gpa": rec.e_gpa})
        return rec.nu

    r_best, nu, _ = solve_scale(nu_of, d["pb_kn_ks"], DIAMOND_TARGETS["nu"], tol, max_iter, log,
                                f"[{level_name}] diamond nu (kn/ks)")
    d["contact_kn_ks"] = d["pb_kn_ks"] = r_best
    e_now = next(h["e_gpa"] for h in hist["nu"] if h["kn_ks"] == r_best)
    for _ in range(3):
        hist["e"].append({"contact_modulus_pa": d["contact_modulus_pa"], "pb_modulus_pa": d["pb_modulus_pa"],
                          "e_gpa": e_now})
        if abs(e_now / DIAMOND_TARGETS["e_gpa"] - 1) <= 0.5 * tol:
            break
        f = DIAMOND_TARGETS["e_gpa"] / e_now
        d["contact_modulus_pa"] *= f
        d["pb_modulus_pa"] *= f
        e_now = _diamond_compression(level_name, level, seed, progress, elastic=True).e_gpa
    log(f"[{level_name}] diamond E {e_now:.4g} GPa (target {DIAMOND_TARGETS['e_gpa']}), nu {nu:.3g} at kn/ks {r_best:.3g}")
    ucs_recs = {}

    def ucs_of(s):
        _set_strength(d, s)
        rec = _diamond_compression(level_name, level, seed, progress, elastic=False)
        hist["ucs"].append({"pb_tensile_pa": s, "ucs_mpa": rec.ucs_mpa, "e_gpa": rec.e_gpa, "nu": rec.nu})
        ucs_recs[s] = rec
        return rec.ucs_mpa

    s_best, ucs, _ = solve_scale(ucs_of, d["pb_tensile_pa"], DIAMOND_TARGETS["ucs_mpa"], tol, max_iter, log,
                                 f"[{level_name}] diamond UCS")
    _set_strength(d, s_best)
    hist["result"] = {"e_gpa": e_now, "nu": nu, "ucs_mpa": ucs, "e_secant_strength_run_gpa": ucs_recs[s_best].e_gpa,
                      "values": copy.deepcopy(d)}
    log(f"[{level_name}] diamond UCS {ucs} MPa (target {DIAMOND_TARGETS['ucs_mpa']})")
    return hist


def orientation_mean(case: str, params=None, resolution: str = "coarse", seed: int = 0, angles_deg=None,
                     protocol=None, progress: bool = False, cache_dir=None) -> dict:
    """The DEM grit-shear critical force of ``case`` (e.g. ``grit-h230``) over its orientations
    (:func:`cases.grit.orientation_mean`: the quantity the calibration fits and verifies), on packing
    ``seed``; ``protocol``: a :class:`dem.virtual.grit_shear.GritShearProtocol` (None: its defaults).

    Returns {"mean_n", "std_n", "min_n", "max_n", "per_angle": [{angle_deg, critical_force_n,
    critical_by, peak_force_n, n_boundary_bonds, n_boundary_broken}]}; the mean is None where a run
    found no debonding within the protocol's travel."""
    from cases.grit import orientation_mean as summarise_orientations

    from .record import run

    def critical_force(layout):
        rec = run(layout, test="grit_shear", resolution=resolution, seed=seed, params=params, progress=progress,
                  vtk=False, protocol=protocol, cache_dir=cache_dir)
        return rec.critical_force_n, {"critical_by": rec.extra["critical_by"], "peak_force_n": rec.peak_force_n,
                                      "n_boundary_bonds": rec.extra["n_boundary_bonds"],
                                      "n_boundary_broken": rec.extra["n_boundary_broken"]}

    return summarise_orientations(case, critical_force, angles_deg)


def _orientation_mean(case, level_name, level, seed):
    return orientation_mean(case, params=_doc({level_name: level}, {}), resolution=level_name, seed=seed,
                            cache_dir=_CACHE["dir"])


def grit_mean(case: str, level_name: str, level: dict, seeds=None) -> dict:
    """Mean grit-shear critical force of ``case`` over the six orientations and ``seeds`` (packings; None:
    :func:`grit_seeds` of the level); None if any run found no debonding. Per-seed, per-angle numbers
    kept, and the standard error over packings (:func:`cases.grit.packing_standard_error`)."""
    from cases.grit import force_summary, packing_standard_error

    seeds = grit_seeds(level_name) if seeds is None else tuple(seeds)
    per_seed = {}
    runs = [_submit(_orientation_mean, case, level_name, level, sd) for sd in seeds]
    _show_progress(runs, f"{case} packings")
    for sd, fut in zip(seeds, runs):
        per_seed[str(sd)] = fut.result()
        if per_seed[str(sd)]["mean_n"] is None:
            break          # the mean is None: the later packings are not asked for (nor, serially, run)
    means = [v["mean_n"] for v in per_seed.values()]
    if any(m is None for m in means):
        return {"mean_n": None, "per_seed": per_seed}
    every = force_summary(r["critical_force_n"] for v in per_seed.values() for r in v["per_angle"])
    return {"mean_n": every["mean_n"], "seed_means_n": means, "std_all_n": every["std_n"],
            "standard_error_over_packings_n": packing_standard_error(means), "per_seed": per_seed}


def _existing(out_path) -> dict | None:
    """The DEM parameter file already at out_path (validated), or None if there is none."""
    path = Path(out_path)
    if not path.exists():
        return None
    doc, _ = P.load(path)
    if doc.get("provenance", {}).get("written_by") != "dem.calibrate.calibrate":
        raise ValueError(f"out = {str(path)!r}: exists and was not written by dem.calibrate.calibrate; "
                         f"allowed a new path or a file this calibration wrote (its other levels are kept)")
    return doc


#: packings the matrix bar's E and TRS are fitted on, by level, when ``packings`` is not given (what the
#: shipped file used): at coarse the bar's TRS scatters by +-27 % between packings and seed 0 is the
#: weakest of three (docs/validation.md, Packing statistics); at default the bending stiffness scatters by
#: 1.9 % but the TRS by +-26 % (three packings: 929 / 1463 / 972 MPa), so default is fitted on three as well.
#: With the softening matrix bond (docs/validation-dem.md) the fit runs on eight packings at coarse and default:
#: a mean known to 2 % needs a packing CV up to 5.7 % on eight
DEFAULT_PACKINGS = {"coarse": 8, "default": 8, "fine": 1}


def calibrate(out_path, resolutions=("coarse",), progress=True, seed: int = 0, log=print,
              structure: str = "pb_only", start_from: str | None = None, cache_dir="default",
              only: str | None = None, fit_ucs: bool = False, packings: int | None = None,
              workers: int | None = None, scheduler: str | None = None, softening: bool = True,
              series_boundary: bool = False) -> dict:
    """Calibrate each level in ``resolutions`` and write the parameter file (atomically) to out_path.

    softening: the matrix bonds soften with the fracture energy :func:`matrix_fracture_energy_j_m2` (False:
    brittle, G_f = 0, the model before the softening law).

    If out_path already holds a file this calibration wrote, its levels not in ``resolutions`` are kept
    (values and history, read when the file is written), so the levels can be calibrated one at a time,
    also at the same time in two processes. start_from: a level of that
    file to start from instead of Table 4 (e.g. "coarse" when calibrating "default"). cache_dir: the
    run cache that makes a rerun resume ("default": :func:`default_cache_dir`; None: no cache).
    only="diamond": run just the diamond step (Table 2) on levels the file already holds, keeping
    everything else of them. packings: the matrix fit's packings at every level calibrated (None: each
    level's :data:`DEFAULT_PACKINGS`).

    workers / scheduler: the runs that do not depend on each other (the packings of one iterate, the
    grit packings, the verification segment beside the H = 280 um grit runs) go to dask.distributed:
    a LocalCluster of ``workers`` single-thread processes, or the cluster at ``scheduler`` (an address
    such as ``tcp://10.0.0.5:8786``). None / 1 and no scheduler: one process, one run after the other.
    The fitted numbers do not depend on it (each run is the same deterministic function of its inputs;
    tests/dem/test_calibrate_pool.py); the iterations of each step stay one after the other."""
    for lvl in resolutions:
        if lvl not in P.LEVELS:
            raise ValueError(f"resolutions: {lvl!r} unknown; allowed {list(P.LEVELS)}")
    if structure not in STRUCTURES:
        raise ValueError(f"structure = {structure!r}: allowed {list(STRUCTURES)}")
    if only not in (None, "diamond"):
        raise ValueError(f"only = {only!r}: allowed None (every step) or 'diamond'")
    if packings is not None:
        _check_packings(packings)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers = {workers!r}: allowed an integer >= 1 (worker processes of a local cluster)")
    if scheduler is not None and workers not in (None, 1):
        raise ValueError(f"workers = {workers!r} with scheduler = {scheduler!r}: allowed one of them (a "
                         f"cluster's workers are its own)")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ValueError(f"scheduler = {scheduler!r}: allowed an address such as 'tcp://host:8786'")
    per_level = {lvl: packings if packings is not None else DEFAULT_PACKINGS[lvl] for lvl in resolutions}
    old = _existing(out_path)
    if only == "diamond":
        missing = [lvl for lvl in resolutions if old is None or lvl not in old["levels"]]
        if missing:
            have = sorted(old["levels"]) if old else []
            raise ValueError(f"only = 'diamond': levels {missing} are not in {str(out_path)!r} (it has {have}); "
                             f"calibrate them first")
    start = None
    if start_from is not None:
        if old is None or start_from not in old["levels"]:
            have = sorted(old["levels"]) if old else []
            raise ValueError(f"start_from = {start_from!r}: not a level of {str(out_path)!r} (it has {have})")
        start = old["levels"][start_from]
    levels, history, dates = {}, {}, {}
    run_cache = None if cache_dir is None else Path(default_cache_dir() if cache_dir == "default" else cache_dir)
    _CACHE["dir"] = run_cache
    cluster = client = None
    if scheduler is not None or (workers or 1) > 1:
        from dask.distributed import Client, LocalCluster
        if scheduler is None:
            import dask
            # no heartbeat deadline: a run holds its worker for up to an hour, and a worker paused or starved
            # on a loaded machine for longer than dask's default 5 minutes would be restarted and its run
            # begun again from its last checkpoint (seen on this 2-core machine with SIGSTOPped workers)
            with dask.config.set({"distributed.scheduler.worker-ttl": None}):
                # dask's scratch space beside the run cache (or the parameter file), not the system's temp folder
                scratch = (run_cache if run_cache is not None else Path(out_path).resolve().parent) / ".dask-scratch"
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, local_directory=str(scratch))
            client = Client(cluster)
        else:
            client = Client(scheduler)
        _POOL["client"], _POOL["progress"] = client, progress
        log(f"calibration runs on dask: {client}")
    try:
        for lvl in resolutions:
            if only == "diamond":
                levels[lvl] = copy.deepcopy(old["levels"][lvl])
                history[lvl] = copy.deepcopy(old["provenance"].get("history", {}).get(lvl) or {})
                history[lvl]["diamond"] = calibrate_diamond(lvl, levels[lvl], seed, progress=progress, log=log)
                dates[lvl] = old["provenance"].get("level_dates_utc", {}).get(lvl, old["provenance"].get("date_utc"))
                history[lvl]["diamond"]["date_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
                continue
            levels[lvl], history[lvl] = calibrate_level(
                lvl, seed=seed, progress=progress, log=log, structure=structure, start=start,
                start_label=f"level {start_from!r} of {out_path}" if start is not None else "Table 4",
                fit_ucs=fit_ucs, packings=per_level[lvl], softening=softening, series_boundary=series_boundary)
            dates[lvl] = _dt.datetime.now(_dt.timezone.utc).isoformat()
    finally:
        _CACHE["dir"] = None
        _POOL["client"], _POOL["progress"] = None, False
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    # the other levels are taken from the file as it is NOW (another calibration of another level may
    # have written it meanwhile), not as it was at the start
    now = _existing(out_path)
    if now is not None:
        for lvl, block in now["levels"].items():
            if lvl not in resolutions:
                levels[lvl] = block
                history[lvl] = now["provenance"].get("history", {}).get(lvl)
                dates[lvl] = now["provenance"].get("level_dates_utc", {}).get(lvl, now["provenance"].get("date_utc"))
                log(f"[{lvl}] kept from {out_path}")
    levels = {lvl: levels[lvl] for lvl in P.LEVELS if lvl in levels}
    # the per-level provenance of the levels kept, as the file had it (a calibration of one level must
    # not drop the other levels' packings and grit seeds)
    kept = now["provenance"] if now is not None else {}
    matrix_packings, seeds_used = {}, {}
    for lvl in levels:
        if lvl in resolutions:
            matrix_packings[lvl], seeds_used[lvl] = per_level[lvl], list(grit_seeds(lvl))
        else:
            if lvl in (kept.get("matrix_packings") or {}):
                matrix_packings[lvl] = kept["matrix_packings"][lvl]
            if lvl in (kept.get("grit_seeds") or {}):
                seeds_used[lvl] = kept["grit_seeds"][lvl]
    from .record import versions
    provenance = {
        "written_by": "dem.calibrate.calibrate", "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "level_dates_utc": dates, "run_cache": None if run_cache is None else str(run_cache),
        "seed": seed, "matrix_packings": matrix_packings, "structure": structure, "fit_ucs": fit_ucs, "versions": versions(), "targets": TARGETS, "history": history,
        "uncalibrated": {f"{lvl}.diamond": "Table 4 starting values; grains are rigid clumps in the default grain "
                                           "model" for lvl in levels if "diamond" not in (history.get(lvl) or {})},
        "verification_targets": VERIFY, "grit_seeds": seeds_used,
        "source": "Chen et al. 2018 Tables 1-4 (targets, starting values); Potyondy & Cundall 2004 (model)",
    }
    doc = _doc(levels, provenance)
    P.validate(doc)
    atomic_write_text(Path(out_path), json.dumps(doc, indent=1))
    return doc
