"""Calibration of the micro-parameters, by code: this module WRITES the parameter file.

Targets (the paper's Tables 1 and 3, lab values): matrix E = 13.8 GPa
(bending), TRS = 1120 MPa, UCS = 1681 MPa; grit-shear critical force at
H = 230 um = 70.5 N. Verification without refitting: H = 280 um (67.3 N).

Procedure per resolution level, starting from Table 4 (dem.params.TABLE4_START):

1. **Moduli.** An elastic (unbreakable) uniaxial compression gives the
   packing's E; the contact and parallel-bond moduli of the matrix are
   scaled together by E_target / E (exact: the response is linear in them),
   keeping Table 4's ratio E_c / E_pb = 10. The boundary family takes the
   matrix moduli.
2. **Strength.** The matrix strengths (parallel bond sigma_c = tau_c and the
   contact bond at Table 4's 0.2 of them) are scaled by TRS_target / TRS
   from a bend of the matrix bar, repeated (secant on log strength) until
   within ``tol`` (2 %) or ``max_iter``.
3. **UCS**, measured with those parameters and reported; the circular
   bonded-particle model is not expected to hit UCS and TRS together (see
   docs/dem.md); no parameter is changed to force it.
4. **Boundary strength.** The diamond/matrix bond strengths are scaled by
   F_target / F_crit from the grit-shear test at H = 230 um until within ``tol``.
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


def _elastic_e(level_name, level, seed, progress):
    from .virtual.compression import CompressionProtocol
    rec = _run(get_layout("matrix"), "compression", level_name, P.unbreakable_level(level), seed, progress,
               CompressionProtocol(max_strain=0.004))
    return rec.e_gpa, rec.nu


def _scale_strengths(block: dict, factor: float) -> None:
    for k in ("pb_tensile_pa", "pb_shear_pa", "cb_tensile_pa", "cb_shear_pa"):
        block[k] *= factor


def calibrate_level(level_name: str, seed: int = 0, tol: float = 0.02, max_iter: int = 5, progress: bool = True,
                    log=print) -> tuple[dict, dict]:
    """Calibrate one level; returns (family blocks, history)."""
    level = copy.deepcopy(P.TABLE4_START)
    hist: dict = {"targets": TARGETS, "steps": []}
    # 1. moduli
    e0, nu0 = _elastic_e(level_name, level, seed, progress)
    f = TARGETS["e_gpa"] / e0
    for fam in ("matrix", "boundary"):
        level[fam]["contact_modulus_pa"] = level["matrix"]["contact_modulus_pa"] * f if fam == "matrix" else \
            level["matrix"]["contact_modulus_pa"]
        level[fam]["pb_modulus_pa"] = level["matrix"]["pb_modulus_pa"] * f if fam == "matrix" else \
            level["matrix"]["pb_modulus_pa"]
    e1, nu1 = _elastic_e(level_name, level, seed, progress)
    hist["steps"].append({"step": "moduli", "e_start_gpa": e0, "scale": f, "e_after_gpa": e1, "nu": nu1})
    log(f"[{level_name}] moduli x{f:.4g}: E {e0:.3g} -> {e1:.4g} GPa (target {TARGETS['e_gpa']}), nu {nu1:.3g}")
    # 2. matrix strength from TRS (secant on log strength, first step proportional)
    matrix = get_layout("matrix")
    pts = []
    trs = None
    for it in range(max_iter):
        rec = _run(matrix, "bend", level_name, level, seed, progress)
        trs = rec.trs_mpa
        s = level["matrix"]["pb_tensile_pa"]
        hist["steps"].append({"step": "trs", "iteration": it, "pb_tensile_pa": s, "trs_mpa": trs,
                              "peak_force_n": rec.peak_force_n, "stiffness_n_per_mm": rec.stiffness_n_per_mm,
                              "wall_s": rec.wall_s})
        log(f"[{level_name}] TRS iteration {it}: sigma_pb {s:.4g} Pa -> TRS {trs} MPa (target {TARGETS['trs_mpa']})")
        if trs is None:
            factor = 0.5     # did not fail within the travel limit: weaken
        else:
            pts.append((math.log(s), math.log(trs)))
            if abs(trs / TARGETS["trs_mpa"] - 1) <= tol:
                break
            if len(pts) >= 2 and abs(pts[-1][1] - pts[-2][1]) > 1e-6:
                slope = (pts[-1][1] - pts[-2][1]) / (pts[-1][0] - pts[-2][0])
                slope = min(max(slope, 0.2), 2.0)
            else:
                slope = 1.0
            factor = math.exp((math.log(TARGETS["trs_mpa"]) - pts[-1][1]) / slope)
        for fam in ("matrix",):
            _scale_strengths(level[fam], factor)
    # boundary starts at the matrix strengths
    for k in ("pb_tensile_pa", "pb_shear_pa", "cb_tensile_pa", "cb_shear_pa"):
        level["boundary"][k] = level["matrix"][k]
    # 3. UCS, reported
    rec = _run(matrix, "compression", level_name, level, seed, progress)
    hist["steps"].append({"step": "ucs", "ucs_mpa": rec.ucs_mpa, "e_gpa": rec.e_gpa, "nu": rec.nu})
    log(f"[{level_name}] UCS {rec.ucs_mpa} MPa (lab {TARGETS['ucs_mpa']}), E {rec.e_gpa} GPa")
    hist["result"] = {"e_gpa": rec.e_gpa, "nu": rec.nu, "ucs_mpa": rec.ucs_mpa, "trs_mpa": trs}
    # 4. boundary from grit shear at H = 230 um
    grit = get_layout("grit-h230")
    fc = None
    for it in range(max_iter):
        rec = _run(grit, "grit_shear", level_name, level, seed, progress)
        fc = rec.critical_force_n
        s = level["boundary"]["pb_tensile_pa"]
        hist["steps"].append({"step": "grit_h230", "iteration": it, "boundary_pb_tensile_pa": s,
                              "critical_force_n": fc, "peak_force_n": rec.peak_force_n})
        log(f"[{level_name}] grit H=230 iteration {it}: boundary sigma {s:.4g} Pa -> F_crit {fc} N "
            f"(target {TARGETS['grit_h230_n']})")
        if fc is None:
            factor = 0.5
        else:
            if abs(fc / TARGETS["grit_h230_n"] - 1) <= tol:
                break
            factor = TARGETS["grit_h230_n"] / fc
        _scale_strengths(level["boundary"], factor)
    hist["result"]["grit_h230_n"] = fc
    # 5. verification, no refit
    rec = _run(get_layout("grit-h280"), "grit_shear", level_name, level, seed, progress)
    hist["result"]["grit_h280_n"] = rec.critical_force_n
    log(f"[{level_name}] verification grit H=280: F_crit {rec.critical_force_n} N (lab {TARGETS['grit_h280_n']})")
    return level, hist


def calibrate(out_path, resolutions=("coarse",), progress=True, seed: int = 0, log=print) -> dict:
    """Calibrate each level in ``resolutions`` and write the parameter file (atomically) to out_path."""
    for lvl in resolutions:
        if lvl not in P.LEVELS:
            raise ValueError(f"resolutions: {lvl!r} unknown; allowed {list(P.LEVELS)}")
    levels, history = {}, {}
    for lvl in resolutions:
        levels[lvl], history[lvl] = calibrate_level(lvl, seed=seed, progress=progress, log=log)
    from .api import _versions
    provenance = {
        "written_by": "dem.calibrate.calibrate", "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "seed": seed, "versions": _versions(), "targets": TARGETS, "history": history,
        "uncalibrated": {"diamond": "Table 4 starting values; grains are rigid clumps in the default grain model"},
        "source": "Chen et al. 2018 Tables 1-4 (targets, starting values); Potyondy & Cundall 2004 (model)",
    }
    doc = _doc(levels, provenance)
    P.validate(doc)
    atomic_write_text(Path(out_path), json.dumps(doc, indent=1))
    return doc
