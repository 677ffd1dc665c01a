"""What one coarse FEM bend costs and where: the facts behind the diagnosis's speed (issue 19).

    PYTHONPATH=$PWD python bench/fem_run_cost.py --store DIR [DIR ...] [--profile CASE] [--out bench/fem_run_cost.json]

From finished coarse FEM bend records in the given stores (``compare.store`` folders; each distinct
(layout, parameters, curve length) counted once): load steps per run, the share of the steps that come after
the peak, and, for a run that would stop as soon as the force falls below ``f`` x the running peak instead of
the shipped 0.5 (``fem.bend.run_bend``'s ``drop_fraction``), the share of the steps it keeps and in how many
runs its peak (the TRS) would differ from the full run's. ``--profile CASE``: one coarse bend of CASE under
cProfile in this process (one thread), its CPU and wall time and the time in PARDISO, in building the model
and in the Newton loop's assembly. Prints the JSON it writes.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import json
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DROP_FRACTIONS = (0.95, 0.9, 0.8, 0.7, 0.6)


def stored_runs(stores) -> list[dict]:
    seen = {}
    for store in stores:
        for path in Path(store).glob("fem/bend-*/result.json"):
            try:
                r = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if r.get("resolution") != "coarse" or not r.get("force_n"):
                continue
            seen[(r["layout_hash"], r["params_hash"], len(r["force_n"]))] = r
    return list(seen.values())


def early_stop(runs: list[dict]) -> dict:
    steps = np.array([len(r["force_n"]) for r in runs])
    peak_at = np.array([int(np.argmax(r["force_n"])) for r in runs])
    out = {"runs": len(runs), "steps_median": float(np.median(steps)), "steps_min": int(steps.min()),
           "steps_max": int(steps.max()), "share_of_steps_after_peak": float(1 - (peak_at + 1).sum() / steps.sum()),
           "stop_below": {}}
    for f in DROP_FRACTIONS:
        kept = changed = 0
        worst = 1.0
        for r in runs:
            force = np.asarray(r["force_n"], float)
            running = np.maximum.accumulate(force)
            # the first points are the elastic start (force 0, then the first step): never a drop
            hit = np.nonzero((force < f * running) & (np.arange(force.size) > 2))[0]
            stop = int(hit[0]) if hit.size else force.size - 1
            kept += stop + 1
            ratio = force[:stop + 1].max() / force.max()
            changed += ratio < 1 - 1e-9
            worst = min(worst, ratio)
        out["stop_below"][str(f)] = {"share_of_steps_kept": float(kept / steps.sum()),
                                     "runs_with_other_peak": int(changed), "lowest_peak_ratio": float(worst)}
    return out


def profile(case: str) -> dict:
    from fem.record import run

    prof = cProfile.Profile()
    t0, c0 = time.perf_counter(), time.process_time()
    prof.enable()
    rec = run(case, progress=False, vtk=False)
    prof.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = pstats.Stats(prof).stats

    def cum(fn_name, file_part):
        return sum(v[3] for k, v in st.items() if k[2] == fn_name and file_part in k[0])

    def calls(fn_name, file_part):
        return sum(v[1] for k, v in st.items() if k[2] == fn_name and file_part in k[0])

    return {"case": case, "wall_s": wall, "cpu_s": cpu, "trs_mpa": rec.trs_mpa, "steps": rec.extra["steps"],
            "step_solves": rec.extra["step_solves"], "factorizations": rec.extra["factorizations"],
            "peak_index": int(np.argmax(rec.force_n)), "points": len(rec.force_n),
            "triangles": rec.extra["mesh"]["triangles"],
            "profile_wall_s": {  # cumulative wall time under cProfile, so shares, not CPU
                "pardiso_calls": cum("_call_pardiso", "pypardiso"),
                "factorize": cum("factorize", "fem/linsolve.py"),
                "back_solves": cum("solve", "fem/linsolve.py"),
                "build_bend_model": cum("build_bend_model", "fem/bend.py"),
                "backend_lookup": cum("resolve", "fem/linsolve.py"),
                "newton_assembly": cum("evaluate", "fem/solve.py"),
                "implicit_histories": cum("implicit_histories", "fem/solve.py"),
            },
            "calls": {"factorize": calls("factorize", "fem/linsolve.py"),
                      "solve_step": calls("solve_step", "fem/solve.py")}}


def main(argv=None):
    from cases import atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", nargs="+", required=True)
    ap.add_argument("--profile")
    ap.add_argument("--out", default=str(ROOT / "bench" / "fem_run_cost.json"))
    args = ap.parse_args(argv)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    row = {"date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "commit": commit,
           "stores": args.store, "early_stop": early_stop(stored_runs(args.store)),
           "threads": {v: os.environ.get(v) for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
           "load_average_start": os.getloadavg()}
    if args.profile:
        row["profile"] = profile(args.profile)
    row["load_average_end"] = os.getloadavg()
    print(json.dumps(row, indent=1))
    atomic_write_text(Path(args.out), json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
