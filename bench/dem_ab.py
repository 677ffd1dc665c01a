"""A/B of the DEM step against another checkout's, interleaved in one process.

    .venv/bin/python bench/dem_ab.py --base-root /path/to/other/checkout
        [--cases verify-30-40-c50:coarse,verify-30-40-c50:default,matrix:default,matrix:fine]
        [--threads 2] [--rounds 8] [--out bench/dem_ab.json]
    .venv/bin/python bench/dem_ab.py --base-root /path/to/other/checkout --bend verify-30-40-c50:coarse
        [--rounds 3] [--out bench/dem_ab_bend.json]

Whole-run timings on this shared VM move by up to 40 % between minutes (docs/speed.md), more
than most changes to the step. This benchmark removes most of that: the other checkout's ``dem``
is copied into a temporary folder as package ``dem_base`` (its imports are relative, so it runs
beside this checkout's ``dem``), both build the same layout at the same level (shipped parameters
of this checkout, pins moving down at 0.05 m/s), warm up 3000 steps, and then run alternately, a
block of steps at a time, for ``--rounds`` rounds. The result is the median of the per-round
ratios this / base of the time per step, with each round's times and the load average; the two
states (``STATE``) are checked equal at the end (both steps are bit-identical to the reference,
tests/dem/test_kernels_equivalence.py).
Prints and writes JSON. The thread count is set before dem is imported (DTRS_DEM_THREADS).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

from cases import atomic_write_text

BLOCK = {"coarse": 2000, "default": 500, "fine": 150}
#: the state compared at the end, bit for bit
STATE = ("x", "v", "th", "w", "f", "tq", "pb_fs", "pb_m", "pb_kap", "c_fs", "pb_ok", "cb_ok", "brk_step", "brk_mode",
         "released", "cfs", "wforce", "cx", "cv", "cw")


def commit_of(root: str) -> str:
    """The checkout's commit (short hash), with "+dirty" when tracked files under dem/ differ from it."""
    def git(*a):
        return subprocess.run(["git", "-C", root, *a], capture_output=True, text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no", "--", "dem") else "")


def provenance(args) -> dict:
    """What both checkouts were, for the JSON (docs/speed.md's A/B table reads these fields)."""
    return {"base_root": os.path.abspath(args.base_root), "base_commit": commit_of(args.base_root),
            "this_commit": commit_of(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-root", required=True, help="the other checkout (its dem/ is timed as the base)")
    ap.add_argument("--cases", default="verify-30-40-c50:coarse,verify-30-40-c50:default,matrix:default,matrix:fine")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--bend", default=None, metavar="CASE:RES",
                    help="instead of blocks of steps: whole bends (dem.api.run, as `dtrs run`) alternately, --rounds "
                         "each, their wall times and records compared (default file bench/dem_ab_bend.json)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    args.provenance = provenance(args)      # the commits as the run starts (not as it ends)
    here = os.path.dirname(os.path.abspath(__file__))
    args.out = args.out or os.path.join(here, "dem_ab_bend.json" if args.bend else "dem_ab.json")
    src = os.path.join(args.base_root, "dem")
    if not os.path.isfile(os.path.join(src, "engine.py")):
        raise SystemExit(f"--base-root {args.base_root!r}: no dem/engine.py there; allowed a dtrs checkout")
    if args.rounds < 1 or args.threads < 1:
        raise SystemExit(f"--rounds {args.rounds}, --threads {args.threads}: allowed positive integers")
    cases = []
    for item in args.cases.split(","):
        name, _, res = item.partition(":")
        if res not in BLOCK:
            raise SystemExit(f"--cases item {item!r}: resolution {res!r}; allowed {sorted(BLOCK)}")
        cases.append((name, res))
    os.environ["DTRS_DEM_THREADS"] = str(args.threads)
    tmp = tempfile.mkdtemp(prefix="dem_ab_")
    shutil.copytree(src, os.path.join(tmp, "dem_base"), ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, tmp)
    import numpy as np

    import dem.virtual.common as new_common
    import dem_base.virtual.common as base_common
    from cases import get_layout
    from dem import params as P

    if args.bend:
        return _bends(args, tmp)
    doc = P.load()[0]
    rows = []
    load_start = os.getloadavg()
    for name, res in cases:
        layout = get_layout(name)
        spec = layout.specimen
        pins = spec.pin_centres_mm()
        sims = []
        for common in (base_common, new_common):
            sim = common.make_simulation(layout, doc["levels"][res], res, 0)
            sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3, spec.pin_radius_mm * 1e-3, (0.0, -0.05))
            sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, spec.pin_radius_mm * 1e-3)
            sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, spec.pin_radius_mm * 1e-3)
            sim.threads = args.threads
            sim.run_steps(3000)
            sims.append(sim)
        n = BLOCK[res]
        times = []
        for _ in range(args.rounds):
            t = []
            for sim in sims:
                t0 = time.perf_counter()
                sim.run_steps(n)
                t.append((time.perf_counter() - t0) / n * 1e6)
            times.append(t)
        times = np.array(times)
        same = all(np.array_equal(getattr(sims[0], a), getattr(sims[1], a)) for a in STATE)
        ratio = float(np.median(times[:, 1] / times[:, 0]))
        row = {"case": name, "resolution": res, "threads": args.threads, "loadavg_1_5_15": os.getloadavg(),
               "n_particles": int(sims[1].n),
               "n_bonds": int(len(sims[1].bi)), "block_steps": n, "base_us_per_step": np.round(times[:, 0], 2).tolist(),
               "this_us_per_step": np.round(times[:, 1], 2).tolist(), "median_ratio_this_over_base": ratio,
               "min_base_us": float(times[:, 0].min()), "min_this_us": float(times[:, 1].min()),
               "bond_steps_per_s_this_best": float(len(sims[1].bi) / times[:, 1].min() * 1e6),
               "states_equal": same}
        rows.append(row)
        print(f"{name}:{res:8s} threads={args.threads} n={row['n_particles']}  this/base {ratio:.3f} (median of "
              f"{args.rounds})  min {row['min_this_us']:.1f} / {row['min_base_us']:.1f} us a step  "
              f"states equal: {same}", flush=True)
    out = {"benchmark": "dem step A/B, interleaved in one process", **args.provenance, "threads": args.threads,
           "loadavg_1_5_15_start": load_start, "loadavg_1_5_15_end": os.getloadavg(), "rows": rows}
    atomic_write_text(args.out, json.dumps(out, indent=1))
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {args.out}")


def _bends(args, tmp):
    """Whole bends of the two checkouts' dem, alternately in this process (after one of each for the
    caches); the records must be equal (TRS, steps, the force curve)."""
    import dem.api as new_api
    import dem_base.api as base_api
    from cases import get_layout
    name, _, res = args.bend.partition(":")
    if res not in BLOCK:
        raise SystemExit(f"--bend {args.bend!r}: resolution {res!r}; allowed {sorted(BLOCK)}")
    layout = get_layout(name)
    for api in (base_api, new_api):
        api.run(layout, "bend", res, 0, progress=False, vtk=False, checkpoint=None)
    walls = {"base": [], "this": []}
    recs = {}
    for _ in range(args.rounds):
        for key, api in (("base", base_api), ("this", new_api)):
            t0 = time.perf_counter()
            recs[key] = api.run(layout, "bend", res, 0, progress=False, vtk=False, checkpoint=None)
            walls[key].append(time.perf_counter() - t0)
            print(f"{key:4s} {walls[key][-1]:7.2f} s  TRS {recs[key].trs_mpa}", flush=True)
    same = (recs["base"].trs_mpa == recs["this"].trs_mpa and recs["base"].extra["steps"] == recs["this"].extra["steps"]
            and recs["base"].force_n == recs["this"].force_n)
    ratios = [a / b for a, b in zip(walls["this"], walls["base"])]
    import numpy as np
    out = {"benchmark": "dem whole bends A/B, alternated in one process", **args.provenance, "case": name,
           "resolution": res, "threads": args.threads,
           "base_wall_s": walls["base"], "this_wall_s": walls["this"],
           "median_ratio_this_over_base": float(np.median(ratios)), "records_equal": bool(same),
           "trs_mpa": recs["this"].trs_mpa, "steps": recs["this"].extra["steps"]}
    print(f"{args.bend} threads={args.threads}: this/base {out['median_ratio_this_over_base']:.3f} (median of "
          f"{args.rounds}), this {min(walls['this']):.2f}-{max(walls['this']):.2f} s, base "
          f"{min(walls['base']):.2f}-{max(walls['base']):.2f} s, records equal: {same}")
    atomic_write_text(args.out, json.dumps(out, indent=1))
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
