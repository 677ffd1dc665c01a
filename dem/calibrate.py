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
travel at 1.37e9 and 1.52e9 Pa, so 1120 MPa was out of reach (docs/dem.md).

1. **Moduli.** The lab E is a bending modulus (Table 1, "Ec" from the
   three-point bend), so the packing's bending modulus is fitted: an elastic
   (unbreakable) bend of the matrix bar gives the midspan-gauge stiffness,
   Timoshenko's beam turns it into E (nu from an elastic compression), and
   the matrix contact and parallel-bond moduli are scaled together by
   E_target / E (exact: the elastic response is linear in them). The boundary
   family takes the matrix moduli. The compression E is reported: it is
   larger, because the contact springs add to the bonds in compression only
   (a bimodular packing).
2. **Strength.** All matrix strengths are scaled together (their ratios
   kept) to hit the matrix bar's TRS, by :func:`solve_scale` (power-law
   steps, then bisection once bracketed; the file keeps the best *measured*
   iterate, never an extrapolated one).
3. **UCS**, measured with those parameters and reported; not fitted (the
   circular bonded-particle model is not expected to hit UCS and TRS
   together; see docs/dem.md).
4. **Boundary strength** scaled the same way to the grit-shear critical
   force at H = 230 um.
5. **Verification**: grit shear at H = 280 um, no refit.

Diamond grains are rigid clumps in the default grain model; the ``diamond``
family keeps Table 4's values and is marked uncalibrated in the provenance.
"""

from __future__ import annotations

import copy
import datetime as _dt
import json
import math
from pathlib import Path

from cases import atomic_write_text, get_layout

from . import params as P

TARGETS = {"e_gpa": 13.8, "trs_mpa": 1120.0, "ucs_mpa": 1681.0, "grit_h230_n": 70.5, "grit_h280_n": 67.3}


def _doc(levels: dict, provenance: dict) -> dict:
    return {"format": P.FORMAT, "version": P.VERSION, "provenance": provenance, "levels": levels}


def _run(layout, test, level_name, level, seed, progress, protocol=None):
    from .api import run
    return run(layout, test=test, resolution=level_name, seed=seed, params=_doc({level_name: level}, {}),
               progress=progress, vtk=False, protocol=protocol)


def _bending_e(level_name, level, seed, progress):
    """Bending modulus of the packing: the E for which Timoshenko's beam matches the elastic
    midspan-gauge stiffness of the matrix bar (nu from an elastic compression); returns (E GPa, nu)."""
    from .virtual.bend import BendProtocol, gauge_stiffness_elastic, modulus_from_line_stiffness
    e_c, nu = _elastic_e(level_name, level, seed, progress)
    layout = get_layout("matrix")
    rec = _run(layout, "bend", level_name, P.unbreakable_level(level), seed, progress, BendProtocol(max_travel_mm=0.8))
    spec = layout.specimen
    k_line = gauge_stiffness_elastic(rec) / (1e-6 * spec.thickness_mm)    # N/mm (3D) -> N/m per m
    return modulus_from_line_stiffness(k_line, nu, spec.span_mm * 1e-3, spec.height_mm * 1e-3) / 1e9, nu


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


def solve_scale(measure, s0: float, target: float, tol: float, max_iter: int, log=print, label=""):
    """Find s with measure(s) ~ target for an increasing response (None = no failure: too strong).

    Steps: proportional (power law with the last measured log-slope, clipped to 0.2-2) while the
    target is not bracketed; geometric bisection once it is. Returns (best s, history) where best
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
            slope = 1.0
            if len(meas) >= 2 and meas[-1]["s"] != meas[-2]["s"]:
                slope = math.log(meas[-1]["value"] / meas[-2]["value"]) / math.log(meas[-1]["s"] / meas[-2]["s"])
                slope = min(max(slope, 0.2), 2.0)
            s = meas[-1]["s"] * (target / meas[-1]["value"]) ** (1.0 / slope)
        else:
            low = min(h["s"] for h in above)
            known = [h for h in above if h["value"] is not None and h["s"] == low]
            s = low * (target / known[0]["value"] if known else 0.5)
    measured = [h for h in hist if h["value"] is not None]
    if not measured:
        raise RuntimeError(f"{label}: no iterate failed within the test's limits; history {hist}")
    best = min(measured, key=lambda h: abs(math.log(h["value"] / target)))
    return best["s"], best["value"], hist


def start_level(structure: str) -> dict:
    """Table 4 starting values, in one of the bond structures.

    ``table4``: Table 4 as read (stiff weak contact bonds, E_c = 10 E_pb, plus strong soft parallel
    bonds); ``pb_only``: no contact bonds and E_pb = E_c, the remedy we use (docs/dem.md: with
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
                    log=print, structure: str = "pb_only") -> tuple[dict, dict]:
    """Calibrate one level; returns (family blocks, history)."""
    level = start_level(structure)
    hist: dict = {"targets": TARGETS, "structure": structure, "steps": []}
    # 1. moduli (matrix; the boundary takes the matrix moduli), to the lab's *bending* modulus
    e_b0, nu0 = _bending_e(level_name, level, seed, progress)
    f = TARGETS["e_gpa"] / e_b0
    for k in ("contact_modulus_pa", "pb_modulus_pa"):
        level["matrix"][k] *= f
        level["boundary"][k] = level["matrix"][k]
    e_b1, nu1 = _bending_e(level_name, level, seed, progress)
    e_c1, _ = _elastic_e(level_name, level, seed, progress)
    hist["steps"].append({"step": "moduli", "e_bending_start_gpa": e_b0, "scale": f, "e_bending_after_gpa": e_b1,
                          "nu_compression": nu1, "e_compression_after_gpa": e_c1})
    log(f"[{level_name}] moduli x{f:.4g}: E(bending) {e_b0:.4g} -> {e_b1:.4g} GPa (target {TARGETS['e_gpa']}), "
        f"E(compression) {e_c1:.4g} GPa, nu {nu1:.3g}")
    # 2. matrix strength from the TRS of the matrix bar
    matrix = get_layout("matrix")

    def trs_of(s):
        _set_strength(level["matrix"], s)
        rec = _run(matrix, "bend", level_name, level, seed, progress)
        hist["steps"].append({"step": "trs", "pb_tensile_pa": s, "trs_mpa": rec.trs_mpa,
                              "peak_force_n": rec.peak_force_n, "stiffness_n_per_mm": rec.stiffness_n_per_mm,
                              "wall_s": rec.wall_s})
        return rec.trs_mpa

    s_best, trs, _ = solve_scale(trs_of, level["matrix"]["pb_tensile_pa"], TARGETS["trs_mpa"], tol, max_iter, log,
                                 f"[{level_name}] TRS")
    _set_strength(level["matrix"], s_best)
    # the boundary starts at the matrix strengths
    for k in STRENGTH_KEYS:
        level["boundary"][k] = level["matrix"][k]
    # 3. UCS, reported, not fitted
    rec = _run(matrix, "compression", level_name, level, seed, progress)
    hist["steps"].append({"step": "ucs", "ucs_mpa": rec.ucs_mpa, "e_gpa": rec.e_gpa, "nu": rec.nu})
    log(f"[{level_name}] UCS {rec.ucs_mpa} MPa (lab {TARGETS['ucs_mpa']}), E(10-40 % of peak) {rec.e_gpa} GPa")
    hist["result"] = {"e_bending_gpa": e_b1, "e_compression_elastic_gpa": e_c1, "nu_elastic": nu1, "trs_mpa": trs, "ucs_mpa": rec.ucs_mpa,
                      "e_compression_secant_gpa": rec.e_gpa}
    # 4. boundary strength from grit shear at H = 230 um
    grit = get_layout("grit-h230")

    def grit_of(s):
        _set_strength(level["boundary"], s)
        r = _run(grit, "grit_shear", level_name, level, seed, progress)
        hist["steps"].append({"step": "grit_h230", "boundary_pb_tensile_pa": s, "critical_force_n": r.critical_force_n,
                              "peak_force_n": r.peak_force_n})
        return r.critical_force_n

    # the grit response is rough (few boundary bonds at coarse): more, cheap iterations
    s_best, fc, _ = solve_scale(grit_of, level["boundary"]["pb_tensile_pa"], TARGETS["grit_h230_n"], tol,
                                2 * max_iter, log, f"[{level_name}] grit H=230")
    _set_strength(level["boundary"], s_best)
    hist["result"]["grit_h230_n"] = fc
    # 5. verification, no refit
    rec = _run(get_layout("grit-h280"), "grit_shear", level_name, level, seed, progress)
    hist["result"]["grit_h280_n"] = rec.critical_force_n
    log(f"[{level_name}] verification grit H=280: F_crit {rec.critical_force_n} N (lab {TARGETS['grit_h280_n']})")
    return level, hist


def calibrate(out_path, resolutions=("coarse",), progress=True, seed: int = 0, log=print,
              structure: str = "pb_only") -> dict:
    """Calibrate each level in ``resolutions`` and write the parameter file (atomically) to out_path."""
    for lvl in resolutions:
        if lvl not in P.LEVELS:
            raise ValueError(f"resolutions: {lvl!r} unknown; allowed {list(P.LEVELS)}")
    levels, history = {}, {}
    for lvl in resolutions:
        levels[lvl], history[lvl] = calibrate_level(lvl, seed=seed, progress=progress, log=log, structure=structure)
    from .api import _versions
    provenance = {
        "written_by": "dem.calibrate.calibrate", "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "seed": seed, "structure": structure, "versions": _versions(), "targets": TARGETS, "history": history,
        "uncalibrated": {"diamond": "Table 4 starting values; grains are rigid clumps in the default grain model"},
        "source": "Chen et al. 2018 Tables 1-4 (targets, starting values); Potyondy & Cundall 2004 (model)",
    }
    doc = _doc(levels, provenance)
    P.validate(doc)
    atomic_write_text(Path(out_path), json.dumps(doc, indent=1))
    return doc
