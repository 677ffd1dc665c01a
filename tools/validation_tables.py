"""Write docs/validation.md's tables from what the calibrations and benchmarks wrote, never by hand.

    python tools/validation_tables.py          # rewrite the block between the markers in docs/validation.md
    python tools/validation_tables.py --print  # print the tables only

Sources: the shipped parameter files' provenance (dem/params/default.json through ``python -m dem.levels``,
fem/params/default.json's ``by_resolution``) and bench/dem_grit_packings.json (the grit means over packings).
Nothing is rerun: recalibrate or rerun the benchmark, then this script.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import docblock

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DOC = ROOT / "docs" / "validation.md"
BEGIN, END = docblock.markers("tools/validation_tables.py", "validation-tables")


def dem_tables() -> str:
    from dem import params as P
    from dem.levels import report
    doc = json.loads(P.DEFAULT_PATH.read_text())
    return "### DEM (`python -m dem.levels`, from `dem/params/default.json`)\n\n" + report(doc)


def _pct(model, lab) -> str:
    return "-" if model is None or not lab else f"{100.0 * (model - lab) / lab:+.1f} %"


def fem_table() -> str:
    doc = json.loads((ROOT / "fem" / "params" / "default.json").read_text())
    by_res = doc["provenance"]["by_resolution"]
    levels = list(by_res)
    rows = [("matrix E on pin travel (MPa)", "fit", "matrix_e_mpa", "e_flex_from_fracture_run_mpa", "lab_mpa",
             "fitted"),
            ("matrix TRS (MPa)", "fit", "matrix_trs_mpa", "model", "lab", "fitted"),
            ("grit shear H = 230 um, mean (N)", "fit", "grit_h230_critical_n", "model", "lab", "fitted"),
            ("grit shear H = 280 um, mean (N)", "verification", "grit_h280_critical_n", "model", "lab", "verification"),
            ("Table 5 segment TRS (MPa)", "verification", "segment_50pct_trs_mpa", "model", "lab", "verification")]
    out = [f"### FEM (`fem/params/default.json`, written {doc['provenance'].get('date_utc', '?')}; the file's "
           f"parameters are the `{doc['provenance'].get('resolution')}` fit)", "",
           "| quantity | lab | " + " | ".join(levels) + " | how |", "|---|---|" + "---|" * len(levels) + "---|"]
    for label, part, key, model_key, lab_key, how in rows:
        first = by_res[levels[0]][part][key]
        cells = []
        for lvl in levels:
            e = by_res[lvl][part][key]
            cells.append(f"{e[model_key]:.5g} ({_pct(e[model_key], e[lab_key])})")
        out.append(f"| {label} | {first[lab_key]:g} | " + " | ".join(cells) + f" | {how} |")
    seg = [by_res[lvl]["verification"]["segment_50pct_trs_mpa"].get("stiffness_n_per_mm") for lvl in levels]
    out.append("| Table 5 segment, pin-travel stiffness (N/mm) | - | " + " | ".join(
        "-" if v is None else f"{v:.0f}" for v in seg) + " | reported |")
    return "\n".join(out)


def grit_packings() -> str:
    rows = []
    for name in ("dem_grit_packings.json", "dem_grit_packings_tau0.25.json"):
        path = ROOT / "bench" / name
        if not path.is_file():
            continue
        d = json.loads(path.read_text())
        rows.append(f"| `{name}` | {d['resolution']} | {d.get('shear_ratio', 'shipped')} | {d['packings']} | "
                    f"{d['h230_mean_n']:.1f} +- {d['h230_se_n']:.1f} | "
                    f"{d['h280_mean_n']:.1f} +- {d['h280_se_n']:.1f} | "
                    f"{d['ratio']:.3f} +- {d['ratio_se']:.3f} |")
    head = ["### DEM grit shear over packings (`bench/dem_grit_packings.py`; mean +- standard error over packings)",
            "", "| file | level | tau / sigma of the boundary | packings | H = 230 um (N) | H = 280 um (N) | "
            "H280 / H230 |", "|---|---|---|---|---|---|---|"]
    return "\n".join(head + rows + ["", "Lab: 70.5 N and 67.3 N, a ratio of 0.955 (Table 3)."])


def elastic_ratio() -> str:
    """The DEM's elastic stiffening by the grains against the bonded FEM reference (bench/dem_elastic_ratio.json)."""
    path = ROOT / "bench" / "dem_elastic_ratio.json"
    if not path.is_file():
        return ""
    d = json.loads(path.read_text())
    if "variants" not in d:
        return ""
    rule = {"default": "whole length at the boundary modulus", "series": "halves in series, `series_stiffness` 1"}
    rows = [f"| {v} ({rule.get(v, v)}) | {len(d['per_seed'])} | {s['ratio_mean']:.4f} +- "
            f"{s['ratio_standard_error'] or 0:.4f} | {d['bonded_fem_reference_ratio']:.4f} | "
            f"{100 * s['miss_vs_reference']:+.1f} % |" for v, s in d["variants"].items()]
    head = ["### DEM elastic stiffening by the grains", "",
            f"`bench/dem_elastic_ratio.py` (`bench/dem_elastic_ratio.json`, commit {d.get('commit', '?')}, "
            f"{d['date_utc'][:10]}): `{d['case']}` over the matrix bar, {d['level']}, every bond unbreakable, the same packing for both, "
            f"{d['window']}; reference: the perfectly bonded P2 FEM of the same layout (gauge). Target: within 5 % "
            "on the packing mean.", "",
            "| boundary stiffness | packings | ratio, mean +- s.e. | bonded FEM reference | miss |",
            "|---|---|---|---|---|"]
    return "\n".join(head + rows)


def tables() -> str:
    return "\n\n".join(t for t in (dem_tables(), fem_table(), grit_packings(), elastic_ratio()) if t)


def main(argv=None) -> int:
    return docblock.main(argv, __doc__.splitlines()[0], DOC, BEGIN, END, tables)


if __name__ == "__main__":
    sys.exit(main())
