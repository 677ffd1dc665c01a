"""Benchmark of the DEM whole step (bonds, contacts, walls, integration) at about 20k and 80k discs.

    .venv/bin/python bench/dem_kernels.py [--out bench/dem_kernels.json] [--steps 2000]

A matrix-only 30 x 6 mm bar at the ``default`` (~18k discs) and ``fine``
(~74k discs) packings, unbreakable bonds, the loading pin moving down at
0.5 m/s (so walls and contacts are live), on 1 and 2 numba threads. Reports
bond-steps/s and particle-steps/s of the whole step, after a warm-up that
includes JIT compilation. Not a timed test: the machine has 2 cores and is
shared with other work, so numbers are noisy (the load average is recorded).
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


def bench_one(resolution: str, threads: int, steps: int) -> dict:
    doc = P.unbreakable(P.starting_params())
    layout = get_layout("matrix")
    t0 = time.perf_counter()
    sim = make_simulation(layout, doc["levels"][resolution], resolution, 0)
    build_s = time.perf_counter() - t0
    sim.threads = threads
    spec = layout.specimen
    pins = spec.pin_centres_mm()
    sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3, spec.pin_radius_mm * 1e-3, (0.0, -0.5))
    sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, spec.pin_radius_mm * 1e-3)
    sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, spec.pin_radius_mm * 1e-3)
    sim.run_steps(200)                                  # warm-up (JIT, caches)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    sim.run_steps(steps)
    wall = time.perf_counter() - t0
    return {"resolution": resolution, "threads": threads, "n_particles": sim.n, "n_bonds": int(len(sim.bi)),
            "n_contacts": int(len(sim.ci)), "steps": steps, "wall_s": wall, "build_s": build_s,
            "bond_steps_per_s": len(sim.bi) * steps / wall, "particle_steps_per_s": sim.n * steps / wall,
            "loadavg_1min_before": load0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "dem_kernels.json"))
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--resolutions", default="default,fine")
    args = ap.parse_args(argv)
    rows = []
    for res in args.resolutions.split(","):
        for threads in (1, 2):
            if threads > numba.config.NUMBA_NUM_THREADS:
                continue
            r = bench_one(res, threads, args.steps)
            rows.append(r)
            print(f"{res:8s} threads={threads} n={r['n_particles']:6d} bonds={r['n_bonds']:6d}  "
                  f"{r['bond_steps_per_s'] / 1e6:6.1f} M bond-steps/s  {r['particle_steps_per_s'] / 1e6:6.1f} M "
                  f"particle-steps/s  (load avg {r['loadavg_1min_before']:.2f})", flush=True)
    out = {"benchmark": "dem whole step", "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "numba": numba.__version__,
                       "threading_layer": numba.config.THREADING_LAYER},
           "note": "shared 2-core machine; other work ran at the same time: numbers are noisy",
           "rows": rows}
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
