"""Benchmark of a whole DEM three-point bend of a segment: wall time after JIT, on 1 and 2 threads.

    .venv/bin/python bench/dem_bend.py [--case verify-30-40-c50] [--resolutions coarse,default]
                                       [--threads 1,2] [--repeat 3] [--root CHECKOUT] [--out bench/dem_bend.json]

Issue 3's targets: the coarse bend of a 50 % segment in under 20 s of wall time after JIT
compilation on 2 cores, the default one in under 3 minutes. Each (resolution, threads) runs in
its own process, because the thread count and OpenMP's wait policy are fixed when ``dem`` is
imported (DTRS_DEM_THREADS, dem/__init__.py). In that process a short unbreakable bend of the
same layout first compiles (or loads from numba's cache) every kernel the test uses, and the
packing is built (or loaded from the packing cache); then ``dem.api.run`` is timed, the same call
``dtrs run CASE --solver dem`` makes, on the shipped parameters. The record's TRS, step count and
stiffness are kept beside the time, so a faster run that changed the numbers shows.

Not a timed test: the machine is shared, so the 1-minute load average before and after each run
is recorded; a run with another busy process on the other core is not a 2-core measurement. Each
(resolution, threads) runs ``--repeat`` times (3) and the target is judged on the median: this VM
has spells 20-40 % slower that last tens of seconds, and a single run may land in one.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

from cases import atomic_write_text

_CHILD = r"""
import json, os, sys, time
t_import = time.perf_counter()
import numpy as np
from cases import get_layout
from dem import api, params as P
from dem.virtual.common import make_simulation
case, res = sys.argv[1], sys.argv[2]
layout = get_layout(case)
# warm-up: the same layout with unbreakable bonds and the pins, a few hundred steps (JIT, packing cache)
doc = P.load()[0]
level = P.unbreakable(doc)["levels"][res]
sim = make_simulation(layout, level, res, 0)
spec = layout.specimen
pins = spec.pin_centres_mm()
sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3, spec.pin_radius_mm * 1e-3, (0.0, -0.5))
sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, spec.pin_radius_mm * 1e-3)
sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, spec.pin_radius_mm * 1e-3)
sim.run_steps(400)
warm = time.perf_counter() - t_import
load0 = os.getloadavg()[0]
rec = api.run(layout, "bend", res, 0, progress=False, vtk=False, checkpoint=None)
import dem as _dem
print(json.dumps({"dem_file": _dem.__file__, "wall_s": rec.wall_s, "warmup_s": warm, "trs_mpa": rec.trs_mpa,
                  "peak_force_n": rec.peak_force_n,
                  "stiffness_n_per_mm": rec.stiffness_n_per_mm, "steps": rec.extra["steps"],
                  "n_particles": rec.extra["model"].get("n_particles"), "threads": rec.extra["threads"],
                  "loadavg_1min_before": load0, "loadavg_1min_after": os.getloadavg()[0],
                  "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY")}))
"""

TARGET_S = {"coarse": 20.0, "default": 180.0}     # issue 3, on 2 cores after JIT


def bench_one(case: str, resolution: str, threads: int, root: str | None = None) -> dict:
    env = dict(os.environ, DTRS_DEM_THREADS=str(threads), NUMBA_NUM_THREADS=str(max(threads, 1)))
    root = root or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    # cwd=root: ``python -c`` puts the working directory first on sys.path, ahead of PYTHONPATH, so
    # run from another checkout the child would import that checkout's dem
    proc = subprocess.run([sys.executable, "-c", _CHILD, case, resolution], env=env, capture_output=True, text=True,
                          cwd=root)
    if proc.returncode != 0:
        raise RuntimeError(f"bend {case} {resolution} on {threads} threads failed:\n{proc.stderr[-3000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["dem_imported_from"] = row.pop("dem_file", None)
    row.update({"case": case, "resolution": resolution, "threads_asked": threads,
                "target_s": TARGET_S.get(resolution) if threads == 2 else None})
    row["steps_per_s"] = row["steps"] / row["wall_s"]
    return row


def _print_run(case, res, threads, r):
    tgt = "" if r["target_s"] is None else (f"  target {r['target_s']:.0f} s: "
                                           + ("met" if r["wall_s"] < r["target_s"] else "NOT met"))
    print(f"{case} {res:8s} threads={threads} n={r['n_particles']} steps={r['steps']}  "
          f"wall {r['wall_s']:7.1f} s ({r['steps_per_s']:.0f} steps/s)  TRS {r['trs_mpa']:.2f} MPa{tgt}"
          f"  (load avg {r['loadavg_1min_before']:.2f} -> {r['loadavg_1min_after']:.2f})", flush=True)


def _summary(res, threads, walls, target):
    """The repeated runs of one (resolution, threads): median, range, the target judged on the median."""
    import statistics
    med = statistics.median(walls)
    row = {"resolution": res, "threads": threads, "runs": len(walls), "median_wall_s": med,
           "min_wall_s": min(walls), "max_wall_s": max(walls), "target_s": target,
           "target_met_on_median": None if target is None else med < target,
           "runs_over_target": None if target is None else sum(w >= target for w in walls)}
    if len(walls) > 1:
        print(f"  {res} threads={threads}: median of {len(walls)} {med:.1f} s (min {min(walls):.1f}, max "
              f"{max(walls):.1f})" + ("" if target is None else f"; target {target:.0f} s "
                                      + ("met" if med < target else "NOT met") + " on the median, "
                                      f"{row['runs_over_target']} run(s) over"), flush=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="verify-30-40-c50")
    ap.add_argument("--resolutions", default="coarse,default")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--root", default=None, help="time another checkout of dtrs (default: this one)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each (resolution, threads), one after the other; the target is judged on their "
                         "median (this VM has spells 20-40 %% slower lasting tens of seconds: one run can land in one)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "dem_bend.json"))
    args = ap.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit(f"--repeat {args.repeat}: allowed a positive integer")
    rows, summary = [], []
    for res in args.resolutions.split(","):
        for threads in (int(t) for t in args.threads.split(",")):
            walls = []
            for rep in range(args.repeat):
                r = bench_one(args.case, res, threads, args.root)
                r.update(root=args.root or "", repeat=rep)
                rows.append(r)
                walls.append(r["wall_s"])
                _print_run(args.case, res, threads, r)
            summary.append(_summary(res, threads, walls, r["target_s"]))
    out = {"benchmark": "dem segment three-point bend, wall time after JIT",
           "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
           "note": "shared 2-core machine: see each row's load average; the target is judged on each summary "
                   "row's median of the repeated runs", "summary": summary, "rows": rows}
    atomic_write_text(args.out, json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
