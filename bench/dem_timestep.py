"""What the spectral timestep rule buys and what it changes: the same bends under both rules.

    .venv/bin/python bench/dem_timestep.py [--layouts matrix,verify-30-40-c50] [--resolution coarse]
                                           [--out bench/dem_timestep.json]

For each layout: the two stable-timestep bounds (PFC's per-particle estimate, and velocity-Verlet's
2 / omega_max of the bonded packing with contacts and a wall spring on every disc, dem.stability) and
how long the eigenvalue took; then the three-point bend of dem.virtual.bend under each rule at its
own safety factor (0.8 x PFC, 0.7 x spectral): steps, wall time, peak force, TRS, pin-travel and
midspan-gauge stiffness, broken bonds. The differences are to be read against the bend's own
reproducibility (a 0.1 nm perturbation of the discs moves the peak 0.1-0.2 %, bench/dem_rate_chaos.py).
Shipped parameters (dem/params/default.json) at the level asked; one numba thread.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numba

from cases import atomic_write_text, get_layout
from dem import params as P
from dem.virtual.bend import BendProtocol, run_bend
from dem.virtual.common import make_simulation


def bend(layout_name: str, resolution: str, rule: str) -> dict:
    doc, _ = P.load(None)
    layout = get_layout(layout_name)
    t0 = time.perf_counter()
    sim = make_simulation(layout, doc["levels"][resolution], resolution, 0, timestep=rule)
    setup_s = time.perf_counter() - t0
    sim.threads = 1
    t0 = time.perf_counter()
    out = run_bend(sim, layout, BendProtocol(), progress=False)
    wall = time.perf_counter() - t0
    row = {"layout": layout_name, "resolution": resolution, "rule": rule, "dt_s": sim.dt,
           "dt_limit_s": sim.dt_crit, "dt_pfc_s": sim.dt_pfc, "setup_s": setup_s, "steps": sim.step,
           "wall_s": wall, "peak_force_n": out["peak_force_n"], "trs_mpa": out["trs_mpa"],
           "stiffness_n_per_mm": out["stiffness_n_per_mm"],
           "stiffness_midspan_gauge_n_per_mm": out["stiffness_midspan_gauge_n_per_mm"],
           "broken_bonds": len(out["broken_bonds"])}
    if sim.spectral is not None:
        row["spectral"] = sim.spectral
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", default="matrix,verify-30-40-c50")
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "dem_timestep.json"))
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    rows = []
    for name in a.layouts.split(","):
        pair = {}
        for rule in ("pfc", "spectral"):
            row = bend(name, a.resolution, rule)
            pair[rule] = row
            rows.append(row)
            print(f"{name:18s} {rule:9s} dt {row['dt_s']:.3e} s (limit {row['dt_limit_s']:.3e}) "
                  f"{row['steps']:7d} steps {row['wall_s']:6.1f} s  peak {row['peak_force_n']:8.1f} N  "
                  f"k_pin {row['stiffness_n_per_mm']:6.0f}  k_gauge {row['stiffness_midspan_gauge_n_per_mm']:6.0f} N/mm  "
                  f"broken {row['broken_bonds']}", flush=True)
        p, s = pair["pfc"], pair["spectral"]
        print(f"{name:18s} spectral / pfc: steps x{s['steps'] / p['steps']:.3f}, wall x{s['wall_s'] / p['wall_s']:.3f}, "
              f"peak {100 * (s['peak_force_n'] / p['peak_force_n'] - 1):+.2f} %, "
              f"k_pin {100 * (s['stiffness_n_per_mm'] / p['stiffness_n_per_mm'] - 1):+.2f} %, "
              f"k_gauge {100 * (s['stiffness_midspan_gauge_n_per_mm'] / p['stiffness_midspan_gauge_n_per_mm'] - 1):+.2f} %",
              flush=True)
    doc = {"benchmark": "dem timestep rule", "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "loadavg": os.getloadavg(), "numba": numba.__version__, "rows": rows}
    atomic_write_text(a.out, json.dumps(doc, indent=1))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
