"""Benchmark of `dtrs diagnose`: a 12-case data set, the whole catalogue, coarse, wall time.

    PYTHONPATH=$PWD python bench/diagnose_bench.py --solver fem [--workers 2] [--store DIR]
        [--cases 12] [--screen adaptive|all|far] [--out bench/diagnose_bench.json]

The measured data are synthetic and only there to be diagnosed (the benchmark times the work, not
the verdict): TRS rows of twelve layouts (random at 25 / 50 / 75 % concentration, 380 um grains,
two mixes of sizes, a row near the tensile face) with std 40 MPa and n = 10. The targets
(issue 19): under 15 minutes on 2 cores with the FEM, under 60 with the DEM. A first call fills
the store; ``--store`` an existing one times the reuse (the second number the JSON records).
Writes the wall time and this process's CPU time (with ``--workers``/``--scheduler`` the runs' CPU is the
workers'), the number of model runs (computed, reused), the sum of the stored runs' own wall times, the load
average and the machine. On a shared machine the CPU time is the number to compare with a target on
idle cores; the wall time says what the load made of it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES = (
    "random:conc_pct=25,size_um=550,seed=31", "random:conc_pct=25,size_um=550,seed=32",
    "random:conc_pct=50,size_um=550,seed=33", "random:conc_pct=50,size_um=550,seed=34",
    "random:conc_pct=75,size_um=550,seed=35", "random:conc_pct=75,size_um=550,seed=36",
    "random:conc_pct=25,size_um=380,seed=37", "random:conc_pct=50,size_um=380,seed=38",
    "mix:550=20,380=20,seed=39", "mix:550=10,270=60,seed=40",
    "rows:n_rows=1,count=20,size_um=550,edge_mm=0.4", "rows:n_rows=4,count=60,size_um=550",
)


def main(argv=None):
    from benchjson import append_run
    from cases.measured import load_measured
    from compare.diagnose.pipeline import diagnose
    from compare.diagnose.report import write
    from compare.store import Store

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", choices=("fem", "dem"), default="fem")
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--screen", choices=("all", "far", "adaptive"), default="adaptive")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--scheduler")
    ap.add_argument("--store")
    ap.add_argument("--mechanisms")
    ap.add_argument("--out", default=str(ROOT / "bench" / "diagnose_bench.json"))
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="diag-bench-"))
    csv = tmp / "measured.csv"
    csv.write_text("case,quantity,value,std,n,note\n" + "".join(
        f'"{c}",trs_mpa,900,40,10,synthetic (benchmark)\n' for c in CASES[:args.cases]))
    store = Path(args.store) if args.store else tmp / "runs"
    mechs = args.mechanisms.split(",") if args.mechanisms else None
    # the code that runs is the checkout at the start (a commit made while the benchmark runs is not in it)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip())
    store_empty = not any(e.finished for e in Store(store).entries())
    load0 = os.getloadavg()
    t0, c0 = time.perf_counter(), time.process_time()
    d = diagnose(load_measured(csv), solver=args.solver, resolution="coarse", store=store, mechanisms=mechs,
                 layout_seeds=2, refine_cases=1, workers=args.workers, scheduler=args.scheduler, screen=args.screen)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    j = write(d, tmp / "out")
    n_runs = sum(1 for e in Store(store).entries() if e.finished)
    row = {"date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "commit": commit, "worktree_dirty": dirty, "store_was_empty": store_empty,
           "threads": {v: os.environ.get(v) for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
           "solver": args.solver, "cases": args.cases, "screen": args.screen, "workers": args.workers,
           "mechanisms": d.settings["mechanisms"], "wall_s": wall, "cpu_s": cpu, "model_runs_in_store": n_runs,
           "run_wall_s_in_store": sum(e.wall_s or 0.0 for e in Store(store).entries() if e.finished),
           "runs": d.runs,
           "store": str(store), "verdict": j["verdict"], "target_s": 900 if args.solver == "fem" else 3600,
           "met": wall <= (900 if args.solver == "fem" else 3600),
           "load_average_start": load0, "load_average_end": os.getloadavg(),
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    print(json.dumps(row, indent=1))
    append_run(args.out, row)


if __name__ == "__main__":
    main()
