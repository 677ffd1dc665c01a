"""The DEM's elastic stiffening by the grains: segment / matrix pin-travel stiffness, every bond intact.

    PYTHONPATH=. python bench/dem_elastic_ratio.py [--case verify-30-40-c50] [--level coarse] [--seeds 8]
                                                  [--params FILE] [--softening] [--out bench/dem_elastic_ratio.json]

For each packing (seed) an unbreakable bend (every strength 1e30 Pa, dem.params.unbreakable_level) of the
matrix bar and of the case, 0.8 mm of pin travel, the calibration's elastic protocol (dem.calibrate); the
stiffness is the least-squares slope of force against loading-pin travel over 10-40 % of each specimen's
lab peak force (the record's window, read on a bar that cannot debond). Written: per seed k_matrix, k_case,
their ratio, and the mean ratio with its standard error over packings. The perfectly bonded elastic FEM
reference of the same layout is the FEM's (issue 18: DEM within 5 % of it on the packing mean).
``--softening`` gives the matrix the softening law's G_f first, as the calibration's moduli step does, so
that its matrix runs are found in the calibration's run cache (the elastic numbers do not depend on G_f).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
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
    elastic = {"format": P.FORMAT, "version": P.VERSION, "provenance": {},
               "levels": {a.level: P.unbreakable_level(level)}}
    rows = []
    for sd in range(a.seeds):
        row = {"seed": sd}
        for name in ("matrix", a.case):
            lay = get_layout(name)
            rec = run(lay, test="bend", resolution=a.level, seed=sd, params=elastic, progress=False, vtk=False,
                      protocol=BendProtocol(max_travel_mm=0.8), cache_dir=default_cache_dir())
            f_peak = lay.specimen.force_from_trs_n(LAB_TRS_MPA[name])
            row["k_matrix" if name == "matrix" else "k_case"] = pin_stiffness_elastic(rec, 0.1 * f_peak, 0.4 * f_peak)
        row["ratio"] = row["k_case"] / row["k_matrix"]
        rows.append(row)
        print(f"seed {sd}: k_matrix {row['k_matrix']:.1f}, k_{a.case} {row['k_case']:.1f} N/mm, ratio "
              f"{row['ratio']:.4f}", flush=True)
    ratios = [r["ratio"] for r in rows]
    out = {"case": a.case, "level": a.level, "params": a.params or "shipped", "softening_gf": a.softening,
           "window": "10-40 % of each specimen's lab peak force, pin travel, unbreakable bonds",
           "command": " ".join(sys.argv), "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "per_seed": rows, "ratio_mean": statistics.fmean(ratios),
           "ratio_standard_error": statistics.stdev(ratios) / len(ratios) ** 0.5 if len(ratios) > 1 else None}
    print(f"mean ratio {out['ratio_mean']:.4f}" + (f" +- {out['ratio_standard_error']:.4f}"
                                                   if out["ratio_standard_error"] else ""))
    atomic_write_text(Path(a.out), json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
