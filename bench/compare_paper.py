"""Cost per stage of ``dtrs compare paper``: from the store as found (empty for a fresh --out) and a rerun
with the full store.

    PYTHONPATH=$PWD python bench/compare_paper.py --resolution coarse --out /tmp/paper-bench
    PYTHONPATH=$PWD python bench/compare_paper.py --out out/paper --solver fem   # time an existing tree

Stages: expansion (spec parsing), runs (dask, through the store; each solver's summed run wall time and count
beside the stage's wall time), aggregation, report (figures, pyvista renders, agreement.json, report.md,
report.html). The issue's targets: under 30 minutes from an empty store on 2 cores, under 30 s with a full
store. Prints a table and writes JSON (``--json``, default bench/compare_paper.json).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from cases import atomic_write_text


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished children (a local cluster's workers, once closed)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def one_pass(args, label: str) -> dict:
    from compare.report import write_report
    from compare.series import aggregate, expand, run_plan
    from compare.store import Store

    store = Store.at(args.out)
    before = [e for e in store.entries() if e.finished]
    t, cpu = {}, {}
    t0, c0 = time.perf_counter(), _cpu_s()
    plan = expand(args.names, layout_seeds=args.layout_seeds, packings=args.packings)
    t["expand_s"] = time.perf_counter() - t0
    t1, c1 = time.perf_counter(), _cpu_s()
    cpu["expand_s"] = c1 - c0
    from compare.series import render_layout

    items = run_plan(plan, tuple(args.solver), store, resolution=args.resolution, workers=args.workers,
                     progress=not args.quiet, vtk=(render_layout(plan),), compute=not args.stored_only)
    t["runs_s"] = time.perf_counter() - t1
    t2, c2 = time.perf_counter(), _cpu_s()
    cpu["runs_s"] = c2 - c1     # the local cluster's workers included (closed by then)
    res = aggregate(plan, tuple(args.solver), items, args.resolution)
    t["aggregate_s"] = time.perf_counter() - t2
    t3, c3 = time.perf_counter(), _cpu_s()
    cpu["aggregate_s"] = c3 - c2
    res.wall_s = time.perf_counter() - t0
    write_report(res, args.out)
    t["report_s"] = time.perf_counter() - t3
    t["total_s"] = time.perf_counter() - t0
    cpu["report_s"] = _cpu_s() - c3
    cpu["total_s"] = _cpu_s() - c0
    per_solver = {}
    for s in args.solver:
        done = [it for it in items if it.solver == s and it.status == "done"]
        recs = [res.records[(it.solver, it.member, it.seed)] for it in done]
        per_solver[s] = {"computed": len(done),
                         "missing": sum(1 for it in items if it.solver == s and it.status == "missing"),
                         "reused": sum(1 for it in items if it.solver == s and it.status == "reused"),
                         "failed": sum(1 for it in items if it.solver == s and it.status == "failed"),
                         "run_wall_sum_s": sum(r.wall_s or 0.0 for r in recs),
                         "run_cpu_sum_s": sum(it.cpu_s or 0.0 for it in done),
                         "run_cpu_median_s": (sorted(it.cpu_s or 0.0 for it in done)[len(done) // 2]
                                              if done else None),
                         "run_wall_median_s": sorted(r.wall_s or 0.0 for r in recs)[len(recs) // 2] if recs else None}
    return {"pass": label, "store_finished_before": len(before), "stages": t, "cpu_s": cpu,
            "load_avg_at_end": os.getloadavg(), "solvers": per_solver}


def cli_pass(args) -> dict:
    """The user's rerun: ``python -m compare.cli compare ...`` in a fresh process (imports, layout generation,
    store look-ups and the report included), timed from outside."""
    cmd = [sys.executable, "-m", "compare.cli", "compare", *args.names, "--resolution", args.resolution,
           "--layout-seeds", str(args.layout_seeds), "--workers", str(args.workers), "--out", args.out, "--quiet"]
    cmd += [f"--solver={s}" for s in args.solver] + (["--packings", str(args.packings)] if "dem" in args.solver else [])
    if args.stored_only:
        cmd.append("--stored-only")
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    wall = time.perf_counter() - t0
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        print(proc.stderr[-2000:], file=sys.stderr)
    return {"pass": "cli, full store", "command": " ".join(cmd[1:]), "rc": proc.returncode, "wall_s": wall,
            "cpu_s": (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime), "load_avg_at_end": os.getloadavg(),
            "runs_line": next((ln for ln in proc.stdout.splitlines() if ln.startswith("runs:")), None)}


def estimate_level(args) -> dict:
    """One case at ``args.estimate_level`` through the store, in this process on one thread (its CPU seconds
    are this process's), beside the same case at coarse; the plan's cost at that level is estimated as the
    coarse plan's summed run CPU seconds times the case's CPU ratio between the levels."""
    from compare.store import Store

    store = Store.at(args.out)
    out = {"case": args.estimate_case, "level": args.estimate_level}
    for level in ("coarse", args.estimate_level):
        t0, c0 = time.perf_counter(), time.process_time()
        # coarse recomputed (force) so that both CPU times are measured here, not read from a record's wall
        rec, reused, _ = store.run(args.estimate_case, "fem", test="bend", resolution=level, seed=0,
                                   force=level == "coarse", progress=False, vtk=False)
        out[level] = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "reused": reused,
                      "trs_mpa": rec.trs_mpa, "record_wall_s": rec.wall_s,
                      "triangles": (rec.extra or {}).get("mesh", {}).get("triangles"),
                      "interface_elements": (rec.extra or {}).get("mesh", {}).get("interface_elements"),
                      "steps": (rec.extra or {}).get("steps")}
    out["load_avg_at_end"] = os.getloadavg()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", default=["paper"], help="series / cases (default: paper)")
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--solver", action="append", default=None, help="repeatable; default both")
    ap.add_argument("--layout-seeds", type=int, default=3)
    ap.add_argument("--packings", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True, help="output tree (its store: OUT/store unless DTRS_STORE is set)")
    ap.add_argument("--no-rerun", action="store_true", help="skip the second pass with the full store")
    ap.add_argument("--stored-only", action="store_true",
                    help="run nothing: time the passes over what the store holds (the rerun path of a partial store)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", default=str(Path(__file__).with_suffix(".json")))
    ap.add_argument("--estimate-case", default=None,
                    help="instead of the passes: run this case with the FEM at coarse and at --estimate-level "
                         "(through the store, one thread) and add the level's estimated plan cost to --json")
    ap.add_argument("--estimate-level", default="default")
    args = ap.parse_args(argv)
    args.solver = args.solver or ["dem", "fem"]
    if args.estimate_case:
        doc = json.loads(Path(args.json).read_text()) if Path(args.json).is_file() else {}
        est = estimate_level(args)
        coarse_cpu = None
        for p in doc.get("passes", []):
            if p["pass"] == "as found" and "fem" in p["solvers"] and p["solvers"]["fem"]["computed"]:
                coarse_cpu = p["solvers"]["fem"]["run_cpu_sum_s"], p["solvers"]["fem"]["computed"]
        if est[args.estimate_level]["reused"]:
            raise SystemExit(f"{args.estimate_case} at {args.estimate_level} came from the store: no CPU time "
                             "measured; use a store without it")
        ratio = est[args.estimate_level]["cpu_s"] / est["coarse"]["cpu_s"]
        est["cpu_ratio"] = ratio
        if coarse_cpu:
            total, n = coarse_cpu
            est["plan_estimate"] = {"coarse_fem_runs": n, "coarse_run_cpu_sum_s": total,
                                    f"{args.estimate_level}_run_cpu_sum_s": total * ratio,
                                    "one_core_hours": total * ratio / 3600, "two_core_hours": total * ratio / 7200}
        doc[f"estimate_{args.estimate_level}"] = est
        atomic_write_text(args.json, json.dumps(doc, indent=1))
        print(json.dumps(est, indent=1))
        return 0
    passes = [one_pass(args, "as found")]
    if not args.no_rerun:
        passes.append(one_pass(args, "full store"))
        cli = cli_pass(args)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent).stdout.strip()
    except OSError:
        commit = None
    row = {"names": args.names, "resolution": args.resolution, "solvers": args.solver, "stored_only": args.stored_only,
           "layout_seeds": args.layout_seeds, "packings": args.packings, "workers": args.workers,
           "cpus": os.cpu_count(), "load_avg_at_end": os.getloadavg(), "python": platform.python_version(),
           "commit": commit, "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "passes": passes,
           "cli_rerun": None if args.no_rerun else cli,
           "targets": {"empty_store_s": 1800, "full_store_s": 30}}
    for p in passes:
        st = p["stages"]
        print(f"{p['pass']:12s} (store held {p['store_finished_before']} finished runs): wall " +
              ", ".join(f"{k} {v:.1f}" for k, v in st.items()) + "; CPU " +
              ", ".join(f"{k} {v:.1f}" for k, v in p["cpu_s"].items()))
        for s, v in p["solvers"].items():
            print(f"  {s}: {v['computed']} computed ({v['run_wall_sum_s']:.0f} s wall, {v['run_cpu_sum_s']:.0f} CPU-s "
                  f"summed), {v['reused']} reused, "
                  f"{v['failed']} failed, {v['missing']} not run")
    if not args.no_rerun:
        print(f"cli rerun with the full store: wall {cli['wall_s']:.1f} s, CPU {cli['cpu_s']:.1f} s, rc {cli['rc']}; "
              f"{cli['runs_line']}")
    prev = Path(args.json)
    if prev.is_file():
        # the default-level estimates (--estimate-case) are kept beside the new passes
        row.update({k: v for k, v in json.loads(prev.read_text()).items() if k.startswith("estimate_")})
    atomic_write_text(args.json, json.dumps(row, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
