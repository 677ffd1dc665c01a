"""Benchmark of the DEM whole step (bonds, contacts, walls, integration) at about 20k and 80k discs.

    .venv/bin/python bench/dem_kernels.py [--out bench/dem_kernels.json] [--steps 2000]

A matrix-only 30 x 6 mm bar at the ``default`` (~18k discs) and ``fine``
(~74k discs) packings, the shipped parameters with unbreakable bonds, the loading pin moving down at
0.5 m/s (so walls and contacts are live), on 1 and 2 numba threads. Reports
bond-steps/s and particle-steps/s of the whole step (``run_steps``: the contact
list rebuilds and stability checks between chunks included), best and median
of ``--repeats`` timed runs, after a warm-up of ``--warmup`` steps that includes
JIT compilation. Not a timed test: the machine has 2 cores and is shared with
other work, so numbers are noisy (the load average is recorded).

The warm-up is long on purpose (3000 steps, was 200): a stress wave starting
from rest leaves subnormal numbers (|v| < 2.2e-308) ahead of its front, and
x86 arithmetic on subnormals is about 100 times slower; until the front has
crossed the bar, steps cost up to ten times more, whatever the kernel. That
start-up transient is a few thousand steps of a ~170k-step bend test.

    --tree-label base   to label rows when run with PYTHONPATH on another checkout

Targets (issue 3): >= 40 M bond-steps/s on one core, 70 M on two threads.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numba
import numpy as np

from cases import get_layout
from dem import params as P
from dem.virtual.common import make_simulation


def _pinned_simulation(layout_name: str, resolution: str, threads: int):
    """An unbreakable bar of the layout at a level, with the three pins (loading pin at 0.5 m/s);
    returns it and the build time (s)."""
    # the shipped parameters made unbreakable: what the virtual tests run (no contact bonds, so every
    # bond's contact takes the compression-only, Coulomb-slip path; the starting parameters' contact
    # bonds skipped it and measured 25 % faster than real runs). A level the file does not hold yet
    # (fine) takes the default level's numbers: the same kernel work, on the finer packing.
    doc = P.unbreakable(P.load()[0])
    level = doc["levels"].get(resolution, doc["levels"]["default"])
    layout = get_layout(layout_name)
    t0 = time.perf_counter()
    sim = make_simulation(layout, level, resolution, 0)
    build_s = time.perf_counter() - t0
    sim.threads = threads
    spec = layout.specimen
    pins = spec.pin_centres_mm()
    sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3, spec.pin_radius_mm * 1e-3, (0.0, -0.5))
    sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, spec.pin_radius_mm * 1e-3)
    sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, spec.pin_radius_mm * 1e-3)
    return sim, build_s


def bench_one(resolution: str, threads: int, steps: int, warmup: int = 3000, repeats: int = 3) -> dict:
    sim, build_s = _pinned_simulation("matrix", resolution, threads)
    sim.run_steps(warmup)                               # warm-up (JIT, caches, the wave front's subnormals)
    load0 = os.getloadavg()[0]
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.run_steps(steps)
        walls.append(time.perf_counter() - t0)
    best = min(walls)
    med = float(np.median(walls))
    return {"resolution": resolution, "threads": threads, "n_particles": sim.n, "n_bonds": int(len(sim.bi)),
            "n_contacts": int(len(sim.ci)), "steps": steps, "warmup_steps": warmup, "repeats": repeats,
            "wall_s": best, "wall_s_all": walls, "build_s": build_s,
            "bond_steps_per_s": len(sim.bi) * steps / best, "particle_steps_per_s": sim.n * steps / best,
            "bond_steps_per_s_median": len(sim.bi) * steps / med, "particle_steps_per_s_median": sim.n * steps / med,
            "loadavg_1min_before": load0, "loadavg_1min_after": os.getloadavg()[0]}


def _reference_stepper(sim):
    """A function (nsteps) -> None running the step as it was before the fast path
    (dem.reference.run_steps_reference, the old array layout), on the same Simulation."""
    from dem.reference import run_steps_reference

    def run(nsteps, chunk=200):
        before = numba.get_num_threads()
        numba.set_num_threads(sim.threads)
        try:
            run_steps_reference(sim, nsteps, chunk)
        finally:
            numba.set_num_threads(before)
        sim._rebuild(sim.skin)          # back to the fast path's contact arrays
    return run


def ab_one(resolution: str, threads: int, steps: int, warmup: int = 3000, rounds: int = 5,
           layout_name: str = "matrix") -> dict:
    """Old step (advance_reference) against the new one on the same Simulation, interleaved
    round by round, so both see the same machine load: the speed-up is robust where the
    absolute rates on a shared machine are not."""
    sim, _ = _pinned_simulation(layout_name, resolution, threads)
    ref = _reference_stepper(sim)
    sim.run_steps(warmup)
    ref(200)
    t_old, t_new = [], []
    load0 = os.getloadavg()[0]
    for _ in range(rounds):
        t0 = time.perf_counter()
        ref(steps)
        t_old.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim.run_steps(steps)
        t_new.append(time.perf_counter() - t0)
    nb = len(sim.bi)
    ratio = [a / b for a, b in zip(t_old, t_new)]
    return {"layout": layout_name, "resolution": resolution, "threads": threads, "n_particles": sim.n, "n_bonds": nb,
            "steps": steps, "rounds": rounds,
            "old_bond_steps_per_s": nb * steps / min(t_old), "new_bond_steps_per_s": nb * steps / min(t_new),
            "old_bond_steps_per_s_median": nb * steps / float(np.median(t_old)),
            "new_bond_steps_per_s_median": nb * steps / float(np.median(t_new)),
            "speedup_median": float(np.median(ratio)), "speedup_all": ratio,
            "loadavg_1min_before": load0, "loadavg_1min_after": os.getloadavg()[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="default bench/dem_kernels.json (--ab: bench/dem_kernels_ab.json)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--resolutions", default="default,fine")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--warmup", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tree-label", default="")
    ap.add_argument("--ab", action="store_true",
                    help="old step (advance_reference) against the new one, interleaved, same process")
    ap.add_argument("--ab-layouts", default="matrix:default,matrix:fine,verify-30-40-c50:coarse")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "dem_kernels_ab.json" if args.ab else "dem_kernels.json")
    rows = []
    if args.ab:
        for item in args.ab_layouts.split(","):
            name, res = item.split(":")
            for threads in (int(t) for t in args.threads.split(",")):
                if threads > numba.config.NUMBA_NUM_THREADS:
                    continue
                r = ab_one(res, threads, args.steps, args.warmup, args.repeats, name)
                rows.append(r)
                print(f"A/B {name:18s} {res:8s} threads={threads} n={r['n_particles']:6d} bonds={r['n_bonds']:6d}  "
                      f"old {r['old_bond_steps_per_s'] / 1e6:5.1f} M (median {r['old_bond_steps_per_s_median'] / 1e6:5.1f})  "
                      f"new {r['new_bond_steps_per_s'] / 1e6:5.1f} M (median {r['new_bond_steps_per_s_median'] / 1e6:5.1f}) "
                      f"bond-steps/s  speed-up x{r['speedup_median']:.2f}  (load avg {r['loadavg_1min_before']:.2f}"
                      f" -> {r['loadavg_1min_after']:.2f})", flush=True)
        rows_ab = rows
        rows = []
    else:
        rows_ab = None
    for res in ([] if args.ab else args.resolutions.split(",")):
        for threads in (int(t) for t in args.threads.split(",")):
            if threads > numba.config.NUMBA_NUM_THREADS:
                continue
            r = bench_one(res, threads, args.steps, args.warmup, args.repeats)
            r["tree"] = args.tree_label
            rows.append(r)
            print(f"{args.tree_label:5s} {res:8s} threads={threads} n={r['n_particles']:6d} bonds={r['n_bonds']:6d}  "
                  f"{r['bond_steps_per_s'] / 1e6:6.1f} M bond-steps/s (median {r['bond_steps_per_s_median'] / 1e6:5.1f})  "
                  f"{r['particle_steps_per_s'] / 1e6:6.1f} M particle-steps/s  (load avg {r['loadavg_1min_before']:.2f}"
                  f" -> {r['loadavg_1min_after']:.2f})", flush=True)
    out = {"benchmark": "dem whole step", "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "numba": numba.__version__,
                       "threading_layer": numba.config.THREADING_LAYER},
           "note": "shared 2-core machine; other work ran at the same time: numbers are noisy",
           "rows": rows}
    if rows_ab is not None:
        out = {"benchmark": "dem whole step, old (advance_reference) vs new (advance), interleaved",
               "date_utc": out["date_utc"], "machine": out["machine"], "note": out["note"], "ab_rows": rows_ab}
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
