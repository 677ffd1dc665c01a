"""The DEM's elastic stiffening by the grains: segment / matrix pin-travel stiffness, every bond intact.

    PYTHONPATH=. python bench/dem_elastic_ratio.py [--case verify-30-40-c50] [--level coarse] [--seeds 8]
                                                  [--params FILE] [--softening] [--out bench/dem_elastic_ratio.json]

For each packing (seed) an unbreakable bend (every strength 1e30 Pa, dem.params.unbreakable_level) of the
matrix bar and of the case, 0.8 mm of pin travel, the calibration's elastic protocol (dem.calibrate); the
stiffness is the least-squares slope of force against loading-pin travel over 10-40 % of each specimen's
lab peak force (the record's window, read on a bar that cannot debond). Written: per seed k_matrix, k_case,
their ratio, and the mean ratio with its standard error over packings. The perfectly bonded elastic FEM
reference of the same layout is the FEM's (issue 18: DEM within 5 % of it on the packing mean).
``--variants default,series`` runs the case once per variant of the boundary's stiffness rule (``series``:
``series_stiffness`` 1 on the boundary family, dem.params; docs/model-dem.md, "Boundary stiffness") against one
matrix run per packing (the matrix bar has no boundary pairs, so the rule does not change it).
``--softening`` gives the matrix the softening law's G_f first, as the calibration's moduli step does, so
that its matrix runs are found in the calibration's run cache (the elastic numbers do not depend on G_f).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
import subprocess
import sys
from pathlib import Path

#: lab TRS (MPa) whose 10-40 % of the peak force is the fit window: the matrix (Table 1), the Table 5 segment
LAB_TRS_MPA = {"matrix": 1120.0, "verify-30-40-c50": 786.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="verify-30-40-c50", choices=sorted(set(LAB_TRS_MPA) - {"matrix"}))
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--params", default=None)
    ap.add_argument("--softening", action="store_true")
    ap.add_argument("--variants", default="default", help="comma-separated: default (the file's rule), series")
    ap.add_argument("--out", default=str(Path(__file__).with_name("dem_elastic_ratio.json")))
    a = ap.parse_args(argv)
    from cases import atomic_write_text, get_layout
    from dem import params as P
    from dem.api import run
    from dem.calibrate import default_cache_dir, matrix_fracture_energy_j_m2
    from dem.virtual.bend import BendProtocol, pin_stiffness_elastic
    doc, _ = P.load(a.params, level=a.level)
    level = doc["levels"][a.level]
    if a.softening:
        level["matrix"]["pb_fracture_energy_j_m2"] = matrix_fracture_energy_j_m2()
    variants = a.variants.split(",")
    for v in variants:
        if v not in ("default", "series"):
            raise SystemExit(f"--variants: {v!r}; allowed default, series")

    def elastic(variant):
        lv = P.unbreakable_level(level)
        if variant == "series":
            lv["boundary"]["series_stiffness"] = 1.0
        return {"format": P.FORMAT, "version": P.VERSION, "provenance": {}, "levels": {a.level: lv}}

    def stiffness(name, sd, variant):
        lay = get_layout(name)
        rec = run(lay, test="bend", resolution=a.level, seed=sd, params=elastic(variant), progress=False, vtk=False,
                  protocol=BendProtocol(max_travel_mm=0.8), cache_dir=default_cache_dir())
        f_peak = lay.specimen.force_from_trs_n(LAB_TRS_MPA[name])
        return pin_stiffness_elastic(rec, 0.1 * f_peak, 0.4 * f_peak)

    rows = []
    for sd in range(a.seeds):
        row = {"seed": sd, "k_matrix": stiffness("matrix", sd, "default")}
        for v in variants:
            key = "" if v == "default" else f"_{v}"
            row[f"k_case{key}"] = stiffness(a.case, sd, v)
            row[f"ratio{key}"] = row[f"k_case{key}"] / row["k_matrix"]
        rows.append(row)
        print(f"seed {sd}: k_matrix {row['k_matrix']:.1f} N/mm, " + ", ".join(
            f"{v}: k_{a.case} {row['k_case' + ('' if v == 'default' else '_' + v)]:.1f} N/mm, ratio "
            f"{row['ratio' + ('' if v == 'default' else '_' + v)]:.4f}" for v in variants), flush=True)
    summary = {}
    for v in variants:
        key = "ratio" + ("" if v == "default" else f"_{v}")
        ratios = [r[key] for r in rows]
        summary[v] = {"ratio_mean": statistics.fmean(ratios),
                      "ratio_standard_error": statistics.stdev(ratios) / len(ratios) ** 0.5 if len(ratios) > 1 else None}
    # the perfectly bonded elastic FEM reference of the same layout (P2, conforming; tests/fem/test_elastic_verification.py)
    from fem.bonded import bonded_gauge_stiffness
    from fem.params import load as fem_load
    fp = fem_load(None)[0]
    ref = (bonded_gauge_stiffness(get_layout(a.case), fp, "coarse")["k_line_n_per_mm2"]
           / bonded_gauge_stiffness(get_layout("matrix"), fp, "coarse")["k_line_n_per_mm2"])
    for sm in summary.values():
        sm["miss_vs_reference"] = sm["ratio_mean"] / ref - 1.0
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    out = {"case": a.case, "level": a.level, "params": a.params or "shipped", "softening_gf": a.softening,
           "window": "10-40 % of each specimen's lab peak force, pin travel, unbreakable bonds",
           "bonded_fem_reference_ratio": ref, "variants": summary, "per_seed": rows,
           "command": " ".join(sys.argv), "commit": commit,
           "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    print(f"bonded FEM reference ratio {ref:.4f}")
    for v, sm in summary.items():
        print(f"{v}: mean ratio {sm['ratio_mean']:.4f}" + (f" +- {sm['ratio_standard_error']:.4f}"
                                                          if sm["ratio_standard_error"] else "")
              + f", {100 * sm['miss_vs_reference']:+.1f} % from the reference")
    atomic_write_text(Path(a.out), json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
