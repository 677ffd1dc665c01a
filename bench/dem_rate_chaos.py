"""Is the DEM bend's peak chaotic? The matrix bar at one pin speed, on the same packing, with every
disc moved by a random 0.1 nm (1e-6 of the coarse mean radius; seed 0 = unperturbed).

    python bench/dem_rate_chaos.py --velocity 0.5 --seeds 0,1,2 [--params FILE] [--layout NAME]
                                   [--timestep pfc|spectral] [--alpha A] [--inertia-scale F]

Prints a row per run and writes bench/dem_rate_chaos.json (rows keyed by velocity and seed; a rerun
adds to the file). docs/model-dem.md (Loading rate) has the numbers, the parameter file they were
measured with, and why the bend loads at 0.25 m/s.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from cases import atomic_write_text, get_layout
from dem import params as P
from dem.virtual.bend import BendProtocol, run_bend
from dem.virtual.common import make_simulation

OUT = Path(__file__).with_name("dem_rate_chaos.json")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--velocity", type=float, default=BendProtocol().velocity_m_s, help="pin speed, m/s")
    ap.add_argument("--seeds", default="0,1,2", help="perturbation seeds (0: none)")
    ap.add_argument("--params", default=None, help="DEM parameter file (default: the shipped one)")
    ap.add_argument("--amplitude-m", type=float, default=1e-10, help="std of the position perturbation")
    ap.add_argument("--layout", default="matrix", help="case name (default the matrix bar)")
    ap.add_argument("--timestep", default=None, choices=("pfc", "spectral"), help="timestep rule (default: dem's)")
    ap.add_argument("--alpha", type=float, default=BendProtocol().local_damping, help="local damping of the bend")
    ap.add_argument("--inertia-scale", type=float, default=BendProtocol().inertia_scale,
                    help="rotational density scaling of the discs")
    args = ap.parse_args(argv)
    doc, source = P.load(args.params, level="coarse")
    level = doc["levels"]["coarse"]
    lay = get_layout(args.layout)
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    for k in [int(a) for a in args.seeds.split(",")]:
        sim = make_simulation(lay, level, "coarse", 0, timestep=args.timestep, inertia_scale=args.inertia_scale)
        if k > 0:
            sim.x[:] += np.random.default_rng(k).normal(0.0, args.amplitude_m, sim.x.shape)
        t = time.perf_counter()
        proto = BendProtocol(velocity_m_s=args.velocity, local_damping=args.alpha, inertia_scale=args.inertia_scale)
        r = run_bend(sim, lay, proto, progress=False)
        first = min((b["time_s"] for b in r["broken_bonds"] if b["family"] == "matrix"), default=None)
        row = {"layout": args.layout, "timestep_rule": sim.timestep_rule, "dt_s": sim.dt,
               "velocity_m_s": args.velocity, "local_damping": args.alpha, "inertia_scale": args.inertia_scale,
               "steps": sim.step, "perturbation_seed": k, "amplitude_m": args.amplitude_m,
               "params": source, "params_hash": P.params_hash(level), "peak_force_n": r["peak_force_n"],
               "trs_mpa": r["trs_mpa"], "stiffness_n_per_mm": r["stiffness_n_per_mm"],
               "first_break_time_s": first, "wall_s": time.perf_counter() - t}
        print(json.dumps(row), flush=True)
        key = f"{args.velocity}-{k}-{row['params_hash'][:8]}"
        if args.layout != "matrix" or sim.timestep_rule != "pfc":
            key = f"{args.layout}-{sim.timestep_rule}-{key}"
        if args.alpha != 0.7 or args.inertia_scale != 1.0:
            key = f"{key}-a{args.alpha:g}-i{args.inertia_scale:g}"
        out[key] = row
        atomic_write_text(OUT, json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
