"""Calibration of the FEM parameters; WRITES the parameter file (never hand-edit it).

Targets (paper, Tables 1 and 3):

1. Matrix E: the lab's bending modulus 13.8 GPa. The lab reads E from the
   three-point bend curve; we read the model the same way, Euler-Bernoulli
   on the loading-pin travel, E_flex = k L^3 / (4 b h^3), and scale the model
   modulus until E_flex = 13.8 GPa, with k the record's stiffness (the
   secant over 10-40 % of the peak, the definition the DEM and the
   cross-check use). All stiffnesses of the matrix-only model (bulk and
   contact penalty) are proportional to E, so the factor is exact: an
   elastic run to 0.3 mm gives the first estimate (its secant from zero
   reads ~6 % lower: contact seating), the fracture run at the fitted ft
   the correction, then ft is fitted again at the corrected E.
2. Matrix strength: the crack-band tensile strength ft such that the
   matrix-only bar's TRS = 3 F_peak L / (2 b h^2) = 1120 MPa (secant
   iterations on ft, 0.5 % tolerance). The matrix fracture energy Gc is an
   input, not a fit (Table 1 holds no toughness): ``ASSUMED["gc_n_per_mm"]``.
3. Interface strength: the normal = shear strength s of the cohesive law such
   that the MEAN grit-shear critical force over the six orientations of
   ``cases.catalogue.grit_orientation_set("grit-h230")`` (0, 10, ..., 50 deg,
   exposure H = 230 um to the rotated grain's top) is 70.5 N (secant on s).
   The critical force is the first drop of the push force by more than
   ``fem.grit.DROP_FRACTION`` (2 %) below its running maximum. Penalty
   stiffness, fracture energies and BK exponent are inputs (``ASSUMED``).

Verification without refitting: the mean grit-shear critical force at
H = 280 um (lab 67.3 N) and the 50 % segment of Table 5 (lab TRS 786 MPa).
All numbers (per orientation too) go into the file's ``provenance``.
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

from cases import atomic_write_text, get_layout

from .errors import FEMInputError
from .mesh import RESOLUTIONS
from .params import validate

LAB = {
    "matrix_e_mpa": 13800.0,  # Table 1, Ec
    "matrix_trs_mpa": 1120.0,  # Table 1
    "grit_h230_critical_n": 70.5,  # Table 3 (calibration)
    "grit_h280_critical_n": 67.3,  # Table 3 (verification)
    "segment_50pct_trs_mpa": 786.0,  # Table 5 (verification)
}

#: inputs that are not fitted; each with its reason
ASSUMED = {
    "matrix_nu": (0.3, "a Co-Cu-Sn alloy; not in the paper"),
    "diamond_e_mpa": (940000.0, "Table 2 (paper's DEM value, inside the 900-1000 GPa of its ref.)"),
    "diamond_nu": (0.095, "Table 2"),
    "gc_n_per_mm": (30.0, "matrix fracture energy 30 kJ/m^2 (K_Ic = sqrt(E Gc) ~ 20 MPa m^0.5, a sintered "
                          "Co-bronze); not in the paper. With 10 kJ/m^2 the damage band 2 l would have to be "
                          "below 2 E Gc / ft^2 = 0.28 mm, too fine for the coarse mesh"),
    "nonlocal_length_mm": (0.25, "averaging length l of the matrix damage (band 2 l = 0.5 mm); elements <= l"),
    "k_n_per_mm3": (1e7, "penalty: -0.14 % on the elastic bend stiffness of a 90-grain beam against a perfect bond "
                            "(1e5: -9.2 %, 1e6: -1.3 %)"),
    "g1c_n_per_mm": (0.1, "interface mode-I energy, 0.1 kJ/m^2; not in the paper"),
    "g2c_n_per_mm": (0.1, "interface mode-II energy, 0.1 kJ/m^2; not in the paper"),
    "bk_eta": (1.45, "Camanho & Davila 2002 default"),
    "shear_to_normal": (1.0, "interface shear strength = normal strength (one fitted strength)"),
    "penalty_factor": (10.0, "contact kp = 10 E / h_contact"),
}


def base_params(e_mpa: float, ft_mpa: float, s_mpa: float) -> dict:
    a = {k: v for k, (v, _) in ASSUMED.items()}
    return {
        "matrix": {"e_mpa": e_mpa, "nu": a["matrix_nu"], "ft_mpa": ft_mpa, "gc_n_per_mm": a["gc_n_per_mm"],
                   "nonlocal_length_mm": a["nonlocal_length_mm"]},
        "diamond": {"e_mpa": a["diamond_e_mpa"], "nu": a["diamond_nu"]},
        "interface": {"k_n_per_mm3": a["k_n_per_mm3"], "normal_strength_mpa": s_mpa,
                      "shear_strength_mpa": a["shear_to_normal"] * s_mpa, "g1c_n_per_mm": a["g1c_n_per_mm"],
                      "g2c_n_per_mm": a["g2c_n_per_mm"], "bk_eta": a["bk_eta"]},
        "contact": {"penalty_factor": a["penalty_factor"]},
    }


def _secant(f, x0, x1, target, rtol, max_iter=8, log=None):
    """Solve f(x) = target by secant iterations (f roughly proportional to x)."""
    y0 = f(x0)
    history = [(x0, y0)]
    y1 = f(x1)
    history.append((x1, y1))
    for _ in range(max_iter):
        if abs(y1 - target) <= rtol * target:
            return x1, y1, history
        if y1 == y0:
            x2 = x1 * target / y1
        else:
            x2 = x1 + (target - y1) * (x1 - x0) / (y1 - y0)
        x2 = min(max(x2, 0.5 * x1), 2.0 * x1)
        x0, y0, x1 = x1, y1, x2
        y1 = f(x1)
        history.append((x1, y1))
        if log:
            log(f"  x = {x1:.6g} -> {y1:.6g} (target {target:.6g})")
    if abs(y1 - target) > rtol * target:
        raise RuntimeError(f"calibration did not reach {target} within {rtol:.1%}: history {history}")
    return x1, y1, history


def calibrate(out_path, resolutions=("coarse",), progress=True) -> dict:
    """Fit E, ft and the interface strength at the first resolution; verify; write ``out_path``.

    With more than one resolution, the fit is repeated at each and all are
    recorded (a parameter that moves with the resolution is a mesh
    dependence, reported in ``provenance.by_resolution``); the file's
    parameters are those of the first resolution.
    """
    from .record import run
    from .bend import run_bend
    from .grit import DROP_FRACTION, run_grit_mean
    from .post import initial_stiffness

    for r in resolutions:
        if r not in RESOLUTIONS:
            raise FEMInputError(f"resolutions: {r!r} not allowed; allowed {list(RESOLUTIONS)}")
    log = print if progress else None
    by_res = {}
    matrix = get_layout("matrix")
    sp = matrix.specimen
    for res_name in resolutions:
        # 1. E from the bending modulus (Euler-Bernoulli on the pin travel, as the lab)
        e0 = LAB["matrix_e_mpa"]
        p0 = base_params(e0, LAB["matrix_trs_mpa"], 300.0)
        el = run_bend(matrix, p0, res_name, fracture=False, elastic_travel_mm=0.3)
        k_pin = el.line_force_n_per_mm[-1] / el.travel_mm[-1]  # N/mm per mm of thickness
        e_flex0 = k_pin * sp.span_mm**3 / (4.0 * sp.height_mm**3)
        e_model = e0 * LAB["matrix_e_mpa"] / e_flex0
        if log:
            log(f"[{res_name}] E: model E {e0:.0f} MPa reads E_flex {e_flex0:.0f} MPa -> E = {e_model:.0f} MPa")

        # 2. ft from the matrix TRS
        runs = {}

        def trs_of(ft):
            res = run_bend(matrix, base_params(e_model, ft, 300.0), res_name)
            trs = sp.trs_from_line_force_mpa(res.peak_line_force)
            runs[ft] = res
            if log:
                log(f"[{res_name}] ft = {ft:.2f} MPa -> TRS {trs:.1f} MPa ({res.termination}, {res.wall_s:.1f} s)")
            return trs

        target = LAB["matrix_trs_mpa"]
        ft, trs, hist_ft = _secant(trs_of, 0.9 * target, 0.85 * target, target, rtol=5e-3, log=None)
        best = runs[ft]
        b = sp.thickness_mm

        def e_flex_record(res):
            # the record's definition (fem.post.initial_stiffness: secant over 10-40 % of the peak on
            # loading-pin travel, as the DEM and the cross-check read it), as E = k L^3 / (4 b h^3)
            k3d = initial_stiffness(res.travel_mm, [f * b for f in res.line_force_n_per_mm])
            return k3d / b * sp.span_mm**3 / (4.0 * sp.height_mm**3)

        # 2b. the elastic run's secant from zero to 0.3 mm and the record's 10-40 %-of-peak secant differ
        # (contact seating: the pin stiffness grows with force); refit E on the record's definition, which
        # scales linearly with E, then ft again at that E
        e_flex_fracture_run = e_flex_record(best)
        e_model_elastic = e_model
        e_model = e_model * LAB["matrix_e_mpa"] / e_flex_fracture_run
        if log:
            log(f"[{res_name}] E: the record's 10-40 % secant reads {e_flex_fracture_run:.0f} MPa at E = "
                f"{e_model_elastic:.0f} MPa -> E = {e_model:.0f} MPa; ft again")
        runs.clear()
        ft, trs, hist_ft2 = _secant(trs_of, ft, 0.98 * ft, target, rtol=5e-3, log=None)
        hist_ft = list(hist_ft) + list(hist_ft2)
        best = runs[ft]
        e_flex_final = e_flex_record(best)

        # 3. interface strength from the mean grit-shear critical force over the orientations, H = 230 um
        means = {}

        def crit_of(s):
            g = run_grit_mean("grit-h230", base_params(e_model, ft, s), res_name)
            means[s] = g
            if log:
                log(f"[{res_name}] interface strength {s:.2f} MPa -> grit H230 critical forces "
                    f"{[round(c, 1) for c in g.critical_n]} N, mean {g.mean_n:.2f} N")
            return g.mean_n

        s, crit230, hist_s = _secant(crit_of, 500.0, 600.0, LAB["grit_h230_critical_n"], rtol=5e-3)
        params = base_params(e_model, ft, s)
        # verification, no refit
        g280 = run_grit_mean("grit-h280", params, res_name)
        crit280 = g280.mean_n
        seg = run(get_layout("verify-30-40-c50"), "bend", res_name, params=params, progress=False, vtk=False)
        by_res[res_name] = {
            "params": params,
            "fit": {
                "matrix_e_mpa": {"model_e_flex_mpa_at_e0": e_flex0, "e0_mpa": e0,
                                 "e_model_from_elastic_run_mpa": e_model_elastic,
                                 "e_flex_from_fracture_run_at_that_e_mpa": e_flex_fracture_run,
                                 "e_model_mpa": e_model,
                                 "e_flex_from_fracture_run_mpa": e_flex_final,
                                 "definition": "E = k L^3 / (4 b h^3), k the record's 10-40 %-of-peak secant "
                                               "on loading-pin travel",
                                 "lab_mpa": LAB["matrix_e_mpa"]},
                "matrix_trs_mpa": {"model": trs, "lab": target, "ft_mpa": ft,
                                   "history": [[x, y] for x, y in hist_ft]},
                "grit_h230_critical_n": {"model": crit230, "lab": LAB["grit_h230_critical_n"],
                                         "what": "mean over the orientations", "drop_fraction": DROP_FRACTION,
                                         "per_orientation": means[s].as_dict(),
                                         "history": [[x, y] for x, y in hist_s]},
            },
            "verification": {
                "grit_h280_critical_n": {"model": crit280, "lab": LAB["grit_h280_critical_n"],
                                         "paper_dem": 68.0, "what": "mean over the orientations",
                                         "per_orientation": g280.as_dict(),
                                         "error_pct": 100 * (crit280 - LAB["grit_h280_critical_n"])
                                         / LAB["grit_h280_critical_n"]},
                "segment_50pct_trs_mpa": {"model": seg.trs_mpa, "lab": LAB["segment_50pct_trs_mpa"],
                                          "paper_dem": 743.0, "case": "verify-30-40-c50",
                                          "error_pct": 100 * (seg.trs_mpa - LAB["segment_50pct_trs_mpa"])
                                          / LAB["segment_50pct_trs_mpa"],
                                          "stiffness_n_per_mm": seg.stiffness_n_per_mm,
                                          "debonded_grains": len(seg.debonded_grains)},
            },
        }
        if log:
            log(json.dumps(by_res[res_name]["verification"], indent=1))
    first = by_res[resolutions[0]]
    out = dict(first["params"])
    out["provenance"] = {
        "written_by": "fem.calibrate.calibrate",
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "resolution": resolutions[0],
        "lab_targets": LAB,
        "assumed": {k: {"value": v, "why": why} for k, (v, why) in ASSUMED.items()},
        "by_resolution": {r: {"fit": v["fit"], "verification": v["verification"],
                              "params": v["params"]} for r, v in by_res.items()},
    }
    validate(out, where="calibrated parameters")
    atomic_write_text(Path(out_path), json.dumps(out, indent=1))
    return out
