"""FEM benchmark: assembly and solve time per load step, the sparse solvers compared, whole bend runs.

    PYTHONPATH=$PWD python bench/fem_bench.py [--resolutions coarse,default] [--case conc-50]
        [--runs coarse/pardiso,coarse/qdldl,...] [--out bench/fem_bench.json] [--no-run] [--amg]

Part 1 (every resolution): one Newton system K_ff du = -r of the bend model at
an early load step, factorised and solved by each backend of :mod:`fem.linsolve`
that imports here (PARDISO from the mkl wheel, CHOLMOD from an apt SuiteSparse,
QDLDL from its wheel, SuperLU from scipy), as fem runs it: the first
factorisation with the symbolic analysis, then the numeric refactorisation of
the same pattern (what each later load step pays), the back-solve, and the
solution's difference from SuperLU's; SuperLU with scipy's default options
beside; CHOLMOD once more without the thread cap; ``--amg``: pyamg SA + CG.
Part 2: whole bend runs of the case per resolution and backend
(``--runs level/solver,...``): wall time, steps, factorisations, assembly and
solve time per step, peak force and stiffness (a backend changes the cost,
not the result). Timings on a shared 2-core machine are noisy: each piece of
part 1 is repeated and the minimum kept; the load average is recorded.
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

    return load(None)[0]


def best_of(fn, repeat=3):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def solver_table(kff, rhs, amg: bool = False):
    """Each installed backend of :mod:`fem.linsolve` on one Newton system, as fem runs it: the first
    factorisation (with the symbolic analysis), then the numeric refactorisation of the same pattern
    (what every later load step costs), the back-solve, and the solution's difference from SuperLU's.
    CHOLMOD is also timed without the thread cap; ``amg``: smoothed-aggregation AMG + CG (pyamg)."""
    from fem.linsolve import AUTO_ORDER, PACKAGES, Solver, available

    rows = {}
    kff = kff.tocsc()
    t, lu = best_of(lambda: spla.splu(kff, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}))
    ref = lu.solve(rhs)
    t, lu2 = best_of(lambda: spla.splu(kff), repeat=1)
    rows["superlu_scipy_default_options"] = {
        "factor_s": t, "rel_diff": float(np.linalg.norm(lu2.solve(rhs) - ref) / np.linalg.norm(ref))}
    have = available()
    for name in AUTO_ORDER:
        if not have[name]:
            rows[name] = f"not installed ({PACKAGES[name]})"
            continue
        s = Solver(name)
        t0 = time.perf_counter()
        s.factorize(kff)
        t_first = time.perf_counter() - t0
        t_num, fac = best_of(lambda: s.factorize(kff))
        x = fac(rhs)
        rows[name] = {"first_factor_s": t_first, "factor_s": t_num, "solve_s": best_of(lambda: fac(rhs))[0],
                      "fallbacks_to_superlu": s.fallbacks,
                      "rel_diff": float(np.linalg.norm(x - ref) / np.linalg.norm(ref))}
    if have["cholmod"]:
        import warnings

        from sksparse.cholmod import analyze

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            an = analyze(kff, mode="supernodal")
            # without the cap: CHOLMOD's compiled-in num_threads(4) OpenMP regions and the OpenBLAS's own
            # thread count (docs/speed.md)
            t_free, fac_free = best_of(lambda: an.cholesky(kff))
        rows["cholmod"]["factor_s_uncapped_threads"] = t_free
        rows["cholmod"]["factor_nnz"] = int(fac_free.L().nnz)
    if amg:
        try:
            import pyamg

            def run_amg():
                ml = pyamg.smoothed_aggregation_solver(kff.tocsr(), B=None)
                return ml.solve(rhs, tol=1e-10, accel="cg", maxiter=500)

            t, x = best_of(run_amg, repeat=1)
            rows["pyamg_cg"] = {"setup_plus_solve_s": t,
                                "rel_diff": float(np.linalg.norm(x - ref) / np.linalg.norm(ref))}
        except ImportError:
            rows["pyamg_cg"] = "not installed (pip install pyamg)"
    return rows


def bend_run(layout, params, res_name, solver):
    """One whole bend run; ``solver`` may end in ``+noreuse`` (every Newton system factorised afresh,
    no PCG on the last factorisation)."""
    from fem.bend import run_bend
    from fem.post import initial_stiffness

    opts = {}
    if solver.endswith("+noreuse"):
        solver, opts = solver[: -len("+noreuse")], {"reuse_factorization": False}
    load0 = os.getloadavg()
    t = time.perf_counter()
    res = run_bend(layout, params, res_name, solver=solver, model_options=opts)
    wall = time.perf_counter() - t
    n = len(res.steps)
    b = layout.specimen.thickness_mm
    return {"solver": res.model.linear.name, "reuse_factorization": res.model.reuse_factorization, "wall_s": wall,
            "load_average_before": load0,
            "step_solves": res.solves, "factorizations_all": res.factorizations, "steps": n,
            "termination": res.termination,
            "iterations": int(sum(s["iterations"] for s in res.steps)),
            "factorizations": int(sum(s["factorizations"] for s in res.steps)),
            "pcg_iterations": int(sum(s.get("pcg_iterations", 0) for s in res.steps)),
            "fallbacks_to_superlu": int(res.model.linear.fallbacks),
            "assemble_s_per_step": float(sum(s["assemble_s"] for s in res.steps) / n),
            "solve_s_per_step": float(sum(s["solve_s"] for s in res.steps) / n),
            "peak_force_n": res.peak_line_force * b,
            "trs_mpa": layout.specimen.trs_from_line_force_mpa(res.peak_line_force),
            "stiffness_n_per_mm": initial_stiffness(res.travel_mm, [f * b for f in res.line_force_n_per_mm])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolutions", default="coarse,default", help="levels of part 1 (one Newton system)")
    ap.add_argument("--case", default="conc-50")
    ap.add_argument("--runs", default="coarse/pardiso,coarse/qdldl,coarse/superlu,default/pardiso,default/qdldl",
                    help="whole bend runs of part 2: level/solver pairs")
    ap.add_argument("--out", default="bench/fem_bench.json")
    ap.add_argument("--no-run", action="store_true", help="skip part 2")
    ap.add_argument("--amg", action="store_true", help="also time pyamg (it does not converge on these systems)")
    a = ap.parse_args(argv)

    from cases import get_layout
    from fem.bend import build_bend_model
    from fem.linsolve import CHOLMOD_THREADS, available

    params = _trial_params()
    layout = get_layout(a.case)
    report = {"case": a.case, "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                          "load_average_start": os.getloadavg(),
                                          "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
                                          "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                                          "fem_solver_threads": CHOLMOD_THREADS},
              "backends_installed": available(), "resolutions": {}}
    for res_name in a.resolutions.split(","):
        t0 = time.perf_counter()
        model, fmesh = build_bend_model(layout, params, res_name)
        t_build = time.perf_counter() - t0
        u = model.u.copy()
        u[1::2] = -1e-3  # the bar pressed onto its supports: every pin in contact
        t_asm, (r, kff, info) = best_of(lambda: model.evaluate(u, {"load": 0.01}))
        t_res, _ = best_of(lambda: model.evaluate(u, {"load": 0.01}, tangent=False))
        t_bulk, _ = best_of(lambda: model.bulk.stiffness(np.zeros(model.bulk.mesh.t.shape[1])))
        t_hist, _ = best_of(lambda: model.implicit_histories(u))
        entry = {"dofs": int(model.bulk.ndofs), "free_nnz": int(model.pattern.nnz),
                 "mesh": {k_: v for k_, v in fmesh.stats.items() if k_ != "cut_grains"},
                 "build_s": t_build, "assemble_tangent_cached_bulk_s": t_asm, "assemble_residual_only_s": t_res,
                 "bulk_stiffness_rebuild_s": t_bulk, "implicit_histories_s": t_hist,
                 "solvers": solver_table(kff, -r[model.free], a.amg)}
        report["resolutions"][res_name] = entry
        print(json.dumps({res_name: entry}, indent=1), flush=True)
    if not a.no_run:
        report["bend_runs"] = {}
        for pair in a.runs.split(","):
            res_name, solver = pair.split("/")
            row = bend_run(layout, params, res_name, solver)
            row["load_average_after"] = os.getloadavg()
            report["bend_runs"][pair] = row
            print(json.dumps({pair: row}, indent=1), flush=True)
    report["machine"]["load_average_end"] = os.getloadavg()
    from cases.result import atomic_write_text

    atomic_write_text(a.out, json.dumps(report, indent=1))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
