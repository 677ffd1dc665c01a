"""Matrix-bar bends on the stratified packing of bench/dem_packing_voids.py (a candidate remedy for the voids).

    PYTHONPATH=. python bench/dem_stratified_bends.py --seeds 7,5,0,1 --cache DIR [--params FILE] [--level coarse]

Runs ``dtrs run matrix --solver dem --seed N`` with dem.model's packing replaced by
bench.dem_packing_voids.stratified_packing (the same disc count and radii, centres on a jittered grid, the same
overlap removal), the shipped parameters unless ``--params``. The records go to ``--cache`` (required: the run
cache key does not know about the packing, so they must not share a cache with the solver's own runs; a rerun
resumes there) and their TRS statistics are read with ``bench/dem_packing_stats.py cache DIR``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4,5,6,7")
    ap.add_argument("--cache", required=True)
    ap.add_argument("--params", default=None)
    ap.add_argument("--level", default="coarse")
    a = ap.parse_args(argv)
    from cases import get_layout
    from dem import model as M
    from dem.api import run
    from dem_packing_voids import stratified_packing
    M.pack_box_cached = lambda w, h, rm, q, sd, max_iter, **kw: stratified_packing(w, h, rm, q, sd, max_iter)
    for sd in [int(s) for s in a.seeds.split(",")]:
        t = time.time()
        rec = run(get_layout("matrix"), test="bend", resolution=a.level, seed=sd, params=a.params, progress=False,
                  vtk=False, cache_dir=a.cache)
        print(f"seed {sd}: TRS {rec.trs_mpa} MPa, E_app {rec.extra['e_app_pin_travel_gpa']:.2f} GPa, "
              f"{time.time() - t:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
