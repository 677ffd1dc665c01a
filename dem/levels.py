"""How the calibrated levels of a DEM parameter file compare: parameter drift and what each level reproduces.

    python -m dem.levels [FILE]          (default: the shipped dem/params/default.json)
    python -m dem.levels [FILE] --grit LEVEL    the grit-shear runs of one level, per angle and packing

Bonded-particle strength depends on the particle size, so each resolution level has its own
calibrated micro-parameters (dem.calibrate). This reads what the calibration wrote (the values and
its own history of measured results; nothing is rerun) and prints two Markdown tables:

* **drift**: each calibrated micro-parameter per level and its ratio to the coarsest level's;
* **reproduced**: the calibration targets and verifications per level beside the lab and the
  paper's PFC2D, with errors, i.e. the refinement trend of the fitted and the verified quantities.
"""

from __future__ import annotations

import argparse
import sys

from cases.grit import packing_standard_error
from cases.paramfile import read_params

from . import params as P

# (label, family, field, scale to the printed unit, unit)
DRIFT_ROWS = (
    ("matrix E_c = E_pb", "matrix", "pb_modulus_pa", 1e-9, "GPa"),
    ("matrix sigma_pb = tau_pb", "matrix", "pb_tensile_pa", 1e-9, "GPa"),
    ("boundary sigma_pb = tau_pb", "boundary", "pb_tensile_pa", 1e-9, "GPa"),
    ("diamond E_pb", "diamond", "pb_modulus_pa", 1e-9, "GPa"),
    ("diamond kn/ks", "diamond", "pb_kn_ks", 1.0, ""),
    ("diamond sigma_pb", "diamond", "pb_tensile_pa", 1e-9, "GPa"),
)

# (label, getter on the level's history "result", lab, paper PFC2D, unit, how)
def _seg(key):
    return lambda r: (r.get("segment") or {}).get(key)


RESULT_ROWS = (
    ("matrix E on pin travel (elastic bend)", lambda r: r.get("e_app_pin_travel_elastic_gpa"), 13.8, 12.8, "GPa", "fitted"),
    ("matrix TRS", lambda r: r.get("trs_mpa"), 1120.0, 1046.0, "MPa", "fitted"),
    ("matrix UCS", lambda r: r.get("ucs_mpa"), 1681.0, 1842.0, "MPa", "reported"),
    ("grit shear H = 230 um (mean)", lambda r: r.get("grit_h230_n"), 70.5, 71.1, "N", "fitted"),
    ("grit shear H = 280 um (mean)", lambda r: r.get("grit_h280_n"), 67.3, 68.0, "N", "verification"),
    ("Table 5 segment TRS", _seg("trs_mpa"), 786.0, 743.0, "MPa", "verification"),
    ("Table 5 segment, pin-travel stiffness", _seg("stiffness_pin_travel_n_per_mm"), None, None, "N/mm", "reported"),
    ("matrix midspan-gauge stiffness", lambda r: r.get("stiffness_midspan_gauge_n_per_mm"), None, None, "N/mm",
     "reported"),
    ("matrix E, compression (elastic)", lambda r: r.get("e_compression_elastic_gpa"), None, None, "GPa", "reported"),
)


def _fmt(v, unit=""):
    if v is None:
        return "-"
    a = abs(v)
    s = f"{v:.4g}" if a < 1e4 else f"{v:.0f}"
    return f"{s} {unit}".strip()


def _err(v, ref):
    if v is None or ref is None:
        return ""
    return f" ({100.0 * (v / ref - 1.0):+.1f} %)"


def report(doc: dict) -> str:
    """Markdown tables of the levels a parameter document holds (see the module docstring)."""
    doc = P.validate(doc) | {"provenance": doc.get("provenance", {})}
    levels = [lvl for lvl in P.LEVELS if lvl in doc["levels"]]
    hist = doc["provenance"].get("history", {})
    dates = doc["provenance"].get("level_dates_utc", {})
    base = levels[0]
    out = ["Levels: " + ", ".join(f"{lvl} (calibrated {dates.get(lvl, '?')})" for lvl in levels), "",
           "**Drift of the calibrated micro-parameters** (ratio to " + base + " in brackets)", "",
           "| parameter | " + " | ".join(levels) + " |", "|---|" + "---|" * len(levels)]
    for label, fam, field, scale, unit in DRIFT_ROWS:
        cells = []
        b = doc["levels"][base][fam][field]
        for lvl in levels:
            v = doc["levels"][lvl][fam][field]
            cells.append(_fmt(v * scale, unit) + ("" if lvl == base else f" (x{v / b:.3f})"))
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out += ["", "**What each level reproduces** (error against the lab in brackets)", "",
            "| quantity | lab | paper PFC2D | " + " | ".join(levels) + " | how |",
            "|---|---|---|" + "---|" * len(levels) + "---|"]
    for label, get, lab, pfc, unit, how in RESULT_ROWS:
        cells = []
        for lvl in levels:
            res = (hist.get(lvl) or {}).get("result") or {}
            v = get(res)
            cells.append(_fmt(v) + _err(v, lab))
        out.append(f"| {label} ({unit}) | {_fmt(lab)} | {_fmt(pfc)}{_err(pfc, lab)} | " + " | ".join(cells)
                   + f" | {how} |")
    return "\n".join(out)


def grit_table(doc: dict, level: str) -> str:
    """Markdown table of the calibration's grit-shear runs at one level: critical force per orientation
    and packing (c: the cluster event, d: the drop event), per-packing and overall means."""
    res = (doc.get("provenance", {}).get("history", {}).get(level) or {}).get("result") or {}
    rows = []
    for key, h in (("grit_h230", "230 um"), ("grit_h280", "280 um")):
        g = res.get(key)
        if not g:
            continue
        angles = [a["angle_deg"] for a in next(iter(g["per_seed"].values()))["per_angle"]]
        if not rows:
            rows = ["| H | packing (seed) | " + " | ".join(f"{a:g} deg" for a in angles)
                    + " | mean | std | boundary bonds |", "|---|---|" + "---|" * (len(angles) + 3)]
        for seed, ps in g["per_seed"].items():
            cells = [f"{a['critical_force_n']:.1f} {a['critical_by'][0]}" for a in ps["per_angle"]]
            nb = [a["n_boundary_bonds"] for a in ps["per_angle"]]
            rows.append(f"| {h} | {seed} | " + " | ".join(cells) + f" | {ps['mean_n']:.1f} | {ps['std_n']:.1f} | "
                        f"{min(nb)}-{max(nb)} |")
        rows.append(f"| {h} | all {sum(len(p['per_angle']) for p in g['per_seed'].values())} | "
                    + " | ".join("" for _ in angles) + f" | **{g['mean_n']:.1f}** | {g['std_all_n']:.1f} | |")
        se = packing_standard_error([p["mean_n"] for p in g["per_seed"].values()])
        if se is not None:
            rows.append(f"| {h} | standard error over packings | " + " | ".join("" for _ in angles)
                        + f" | +-{se:.1f} | | |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=None, help="DEM parameter file (default: the shipped one)")
    ap.add_argument("--grit", metavar="LEVEL", help="print the grit-shear runs of LEVEL instead")
    a = ap.parse_args(argv)
    try:
        doc, _ = read_params(a.file, P.DEFAULT_PATH)
    except ValueError as exc:
        print(f"dem.levels: {exc}", file=sys.stderr)
        return 2
    print(grit_table(doc, a.grit) if a.grit else report(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
