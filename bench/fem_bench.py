"""FEM benchmark: assembly and solve time per load step, sparse solvers compared, whole bend runs.

    .venv/bin/python bench/fem_bench.py [--resolutions coarse,default] [--case conc-50] [--out bench/fem_bench.json]
                                        [--no-run]

Prints a table and writes JSON. Solvers: scipy SuperLU (default options and the
SymmetricMode/MMD options fem uses), plus pypardiso and pyamg when installed
(they are not dependencies; the JSON says which were found). Timings on a
shared 2-core machine are noisy: each solve is repeated and the minimum kept.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import scipy.sparse.linalg as spla


def _trial_params():
    from fem.params import load

    try:
        return load(None)[0]
    except ValueError:  # no calibrated file yet: the test parameters
        return {"matrix": {"e_mpa": 13800.0, "nu": 0.3, "ft_mpa": 1000.0, "gc_n_per_mm": 30.0,
                   "nonlocal_length_mm": 0.25},
                "diamond": {"e_mpa": 940000.0, "nu": 0.095},
                "interface": {"k_n_per_mm3": 1e7, "normal_strength_mpa": 300.0, "shear_strength_mpa": 300.0,
                              "g1c_n_per_mm": 0.1, "g2c_n_per_mm": 0.1, "bk_eta": 1.45},
                "contact": {"penalty_factor": 10.0}}


def best_of(fn, repeat=3):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def solver_table(kff, rhs):
    rows = {}
    t, lu = best_of(lambda: spla.splu(kff.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}))
    rows["superlu_mmd_symmetric"] = {"factor_s": t, "solve_s": best_of(lambda: lu.solve(rhs))[0]}
    t, lu2 = best_of(lambda: spla.splu(kff.tocsc()), repeat=1)
    rows["superlu_default"] = {"factor_s": t, "solve_s": best_of(lambda: lu2.solve(rhs))[0]}
    ref = lu.solve(rhs)
    try:
        import pypardiso

        t, x = best_of(lambda: pypardiso.spsolve(kff.tocsr(), rhs))
        rows["pardiso"] = {"factor_plus_solve_s": t, "rel_err": float(np.linalg.norm(x - ref) / np.linalg.norm(ref))}
    except ImportError:
        rows["pardiso"] = "not installed (pip install pypardiso)"
    try:
        import pyamg

        def amg():
            ml = pyamg.smoothed_aggregation_solver(kff.tocsr(), B=None)
            return ml.solve(rhs, tol=1e-10, accel="cg", maxiter=500)

        t, x = best_of(amg, repeat=1)
        rows["pyamg_cg"] = {"setup_plus_solve_s": t, "rel_err": float(np.linalg.norm(x - ref) / np.linalg.norm(ref))}
    except ImportError:
        rows["pyamg_cg"] = "not installed (pip install pyamg)"
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolutions", default="coarse")
    ap.add_argument("--case", default="conc-50")
    ap.add_argument("--out", default="bench/fem_bench.json")
    ap.add_argument("--no-run", action="store_true", help="skip the whole bend runs")
    a = ap.parse_args(argv)

    from cases import get_layout
    from fem.bend import build_bend_model, run_bend

    params = _trial_params()
    layout = get_layout(a.case)
    report = {"case": a.case, "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
              "resolutions": {}}
    for res_name in a.resolutions.split(","):
        t0 = time.perf_counter()
        model, fmesh = build_bend_model(layout, params, res_name)
        t_build = time.perf_counter() - t0
        t_asm, (r, k, info) = best_of(lambda: model.evaluate(model.u + 1e-3, {"load": 0.01}))
        t_bulk, _ = best_of(lambda: model.bulk.stiffness(np.zeros(model.bulk.mesh.t.shape[1])))
        kff = k[model.free][:, model.free]
        entry = {"dofs": int(model.bulk.ndofs), "mesh": {k_: v for k_, v in fmesh.stats.items() if k_ != "cut_grains"},
                 "build_s": t_build, "assemble_all_s": t_asm, "bulk_stiffness_cached_s": t_bulk,
                 "solvers": solver_table(kff, -r[model.free])}
        if not a.no_run:
            t = time.perf_counter()
            res = run_bend(layout, params, res_name)
            wall = time.perf_counter() - t
            n = len(res.steps)
            entry["bend"] = {"wall_s": wall, "steps": n, "termination": res.termination,
                             "iterations": int(sum(s["iterations"] for s in res.steps)),
                             "factorizations": int(sum(s["factorizations"] for s in res.steps)),
                             "assemble_s_per_step": float(sum(s["assemble_s"] for s in res.steps) / n),
                             "solve_s_per_step": float(sum(s["solve_s"] for s in res.steps) / n),
                             "peak_line_force_n_per_mm": res.peak_line_force}
        report["resolutions"][res_name] = entry
        print(json.dumps({res_name: entry}, indent=1))
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(report, fh, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
