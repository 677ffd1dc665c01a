"""How uncertain is a DEM grit-shear mean, and is the H = 280 um miss beyond it? Both exposures of
Table 3 on N packings (seeds 0 .. N-1), six orientations each, one parameter level.

    python bench/dem_grit_packings.py [--packings 12] [--resolution coarse] [--params FILE]
                                      [--shear-ratio R [--write-params FILE]]

``--shear-ratio R`` first sets the diamond/matrix boundary's tau_pb = R sigma_pb and scales both until
the H = 230 um mean over the packings is the lab's 70.5 N (dem.calibrate.solve_scale, within 2 %,
at most four iterates), then runs H = 280 um; ``--write-params`` saves that parameter file
(for ``dtrs run verify-30-40-c50 --solver dem --params FILE``). A diagnosis of the H = 280 um miss, not a
calibration: R = 0.25 brings the ratio to 0.984 +- 0.072 (docs/validation.md).

Prints each packing's means, then the means over packings with their standard errors
(dem.levels.packing_standard_error: the packing is the independent draw), the force ratio
F(280) / F(230) with its standard error (first-order propagation of the two) and a bootstrap 95 %
interval, against the lab's 67.3 / 70.5 = 0.955. Writes bench/dem_grit_packings.json. Runs go to a run
cache ($DTRS_CACHE/calibration/dem, as the calibration's), so a rerun resumes. The measured numbers are in
bench/dem_grit_packings.json and docs/validation.md.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from cases import atomic_write_text
from dem import calibrate as C
from dem import params as P
from dem.levels import packing_standard_error

OUT = Path(__file__).with_name("dem_grit_packings.json")   # --shear-ratio R: dem_grit_packings_tau<R>.json
LAB = {"grit-h230": 70.5, "grit-h280": 67.3}   # Table 3 (cases.measured)


def summarise(rows: dict, n_boot: int = 20000, seed: int = 0) -> dict:
    """Means over packings, their standard errors, the ratio F(280) / F(230) and its bootstrap interval."""
    a = np.array([rows[k]["grit-h230"] for k in sorted(rows, key=int)])
    b = np.array([rows[k]["grit-h280"] for k in sorted(rows, key=int)])
    se_a, se_b = packing_standard_error(a), packing_standard_error(b)
    ratio = float(b.mean() / a.mean())
    se_r = ratio * float(np.hypot(se_a / a.mean(), se_b / b.mean())) if se_a and se_b else None
    rng = np.random.default_rng(seed)
    boot = [b[rng.integers(0, len(b), len(b))].mean() / a[rng.integers(0, len(a), len(a))].mean()
            for _ in range(n_boot)]
    lab_ratio = LAB["grit-h280"] / LAB["grit-h230"]
    return {"packings": len(a), "h230_mean_n": float(a.mean()), "h230_se_n": se_a, "h280_mean_n": float(b.mean()),
            "h280_se_n": se_b, "ratio": ratio, "ratio_se": se_r,
            "ratio_bootstrap_95": [float(v) for v in np.percentile(boot, [2.5, 97.5])],
            "lab_ratio": lab_ratio, "z_lab": None if not se_r else (lab_ratio - ratio) / se_r}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packings", type=int, default=12)
    ap.add_argument("--resolution", default="coarse", choices=list(P.LEVELS))
    ap.add_argument("--params", default=None, help="DEM parameter file (default: the shipped one)")
    ap.add_argument("--shear-ratio", type=float, default=None, metavar="R",
                    help="boundary tau_pb / sigma_pb, refitted to H = 230 um first (a diagnosis)")
    ap.add_argument("--write-params", default=None, metavar="FILE", help="with --shear-ratio: save the refitted file")
    a = ap.parse_args(argv)
    if a.packings < 2:
        raise SystemExit(f"--packings = {a.packings}: allowed an integer >= 2 (a standard error needs two)")
    if a.shear_ratio is not None and not 0 < a.shear_ratio <= 1:
        raise SystemExit(f"--shear-ratio = {a.shear_ratio}: allowed 0 < R <= 1")
    doc, source = P.load(a.params, level=a.resolution)
    level = doc["levels"][a.resolution]
    C._CACHE["dir"] = C.default_cache_dir()
    seeds = tuple(range(a.packings))
    rows = {}
    try:
        refit = None
        if a.shear_ratio is not None:
            def h230(s):
                level["boundary"]["pb_tensile_pa"], level["boundary"]["pb_shear_pa"] = s, a.shear_ratio * s
                return C.grit_mean("grit-h230", a.resolution, level, seeds=seeds)["mean_n"]

            s, _, refit = C.solve_scale(h230, level["boundary"]["pb_tensile_pa"], LAB["grit-h230"], 0.02, 4,
                                        label=f"tau / sigma {a.shear_ratio}: sigma")
            h230(s)          # the best measured iterate (cached)
            if a.write_params:
                atomic_write_text(Path(a.write_params), json.dumps({**doc, "levels": {a.resolution: level}}, indent=1))
        for sd in range(a.packings):
            rows[str(sd)] = {case: C.grit_mean(case, a.resolution, level, seeds=(sd,))["mean_n"] for case in LAB}
            print(f"packing {sd}: H = 230 um {rows[str(sd)]['grit-h230']:.1f} N, "
                  f"H = 280 um {rows[str(sd)]['grit-h280']:.1f} N", flush=True)
    finally:
        C._CACHE["dir"] = None
    out = {"params": source, "resolution": a.resolution, "params_hash": P.params_hash(level), "shear_ratio": a.shear_ratio,
           "refit": refit, "per_packing_n": rows, **summarise(rows)}
    print(f"H = 230 um {out['h230_mean_n']:.1f} +- {out['h230_se_n']:.1f} N, H = 280 um {out['h280_mean_n']:.1f} "
          f"+- {out['h280_se_n']:.1f} N; ratio {out['ratio']:.3f} +- {out['ratio_se']:.3f} (bootstrap 95 % "
          f"{out['ratio_bootstrap_95'][0]:.3f}-{out['ratio_bootstrap_95'][1]:.3f}), lab {out['lab_ratio']:.3f}")
    path = OUT if a.shear_ratio is None else OUT.with_name(f"dem_grit_packings_tau{a.shear_ratio:g}.json")
    atomic_write_text(path, json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
