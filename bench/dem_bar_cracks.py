"""Where the matrix bar breaks, packing by packing: TRS and the first broken bond of each seed's bend.

    .venv/bin/python bench/dem_bar_cracks.py [--resolution coarse] [--seeds 0,1,2] [--out FILE]

The DEM bar's TRS scatters by about +-26 % between packings at coarse and at default
(docs/validation.md). This prints, for each packing, the TRS, where and when the first
bond broke (initial position, mm; the midspan is at x = 15 mm, the supports at 2.5 and 27.5 mm), the
ratio of the bending moment there to the midspan's, and the crack path's ends; and writes them as
JSON (default ``bench/dem_bar_cracks_<resolution>.json``). Shipped parameters, the CLI's bend.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def moment_ratio(x_mm: float, span_mm: float, centre_mm: float) -> float:
    """M(x) / M(midspan) of a simply supported beam under a central load: 1 - |x - c| / (L / 2), >= 0."""
    return max(0.0, 1.0 - abs(x_mm - centre_mm) / (0.5 * span_mm))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="coarse", choices=("coarse", "default", "fine"))
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated packing seeds (default 0,1,2)")
    ap.add_argument("--out", default=None, help="JSON file (default bench/dem_bar_cracks_<resolution>.json)")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        ap.error(f"--seeds {args.seeds!r}: allowed comma-separated integers >= 0")
    if not seeds or min(seeds) < 0:
        ap.error(f"--seeds {args.seeds!r}: allowed comma-separated integers >= 0")
    out = args.out or os.path.join(os.path.dirname(os.path.abspath(__file__)), f"dem_bar_cracks_{args.resolution}.json")

    from cases import get_layout
    from dem.api import run
    spec = get_layout("matrix").specimen
    centre = 0.5 * spec.length_mm
    rows = []
    for seed in seeds:
        rec = run("matrix", test="bend", resolution=args.resolution, seed=seed, progress=False, vtk=False,
                  checkpoint=None)
        first = min(rec.extra["broken_bonds"], key=lambda b: b["time_s"])
        row = {"seed": seed, "trs_mpa": rec.trs_mpa, "first_break_x_mm": first["x_mm"],
               "first_break_y_mm": first["y_mm"], "first_break_t_ms": first["time_s"] * 1e3,
               "first_break_mode": first["mode"],
               "moment_ratio_at_first_break": moment_ratio(first["x_mm"], spec.span_mm, centre),
               "crack_start_mm": rec.crack_path_mm[0], "crack_end_mm": rec.crack_path_mm[-1],
               "n_broken_bonds": rec.extra["n_broken_bonds"]}
        rows.append(row)
        print(f"seed {seed}: TRS {row['trs_mpa']:7.1f} MPa, first break at x = {row['first_break_x_mm']:5.2f} mm "
              f"(M / M_mid = {row['moment_ratio_at_first_break']:.2f}), t = {row['first_break_t_ms']:.3f} ms, "
              f"{row['n_broken_bonds']} bonds broken", flush=True)
    doc = {"study": "matrix bar: where it breaks, per packing", "resolution": args.resolution,
           "midspan_x_mm": centre, "span_mm": spec.span_mm, "rows": rows}
    with open(out, "w") as fh:
        json.dump(doc, fh, indent=1)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
