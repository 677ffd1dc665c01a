"""What one coarse FEM bend costs and where: the facts behind the diagnosis's speed (issue 19).

    PYTHONPATH=$PWD python bench/fem_run_cost.py --store DIR [DIR ...] [--profile CASE] [--linear-system CASE]
        [--ab-base ROOT --ab-case CASE] [--out bench/fem_run_cost.json]

From finished coarse FEM bend records in the given stores (``compare.store`` folders; each distinct
(layout, parameters, curve length) counted once): load steps per run, the share of the steps that come after
the peak, and, for a run that would stop as soon as the force falls below ``f`` x the running peak instead of
the shipped 0.5 (``fem.bend.run_bend``'s ``drop_fraction``), the share of the steps it keeps and in how many
runs its peak (the TRS) would differ from the full run's. ``--linear-system CASE``: the first Newton system of
CASE's coarse bend, factorised and solved by PARDISO ten times each with MKL's default two iterative refinement
steps and without (what ``fem.linsolve`` does), CPU per call and relative residuals. ``--ab-base ROOT``: the
coarse bend of ``--ab-case`` run by the checkout at ROOT and by this one, alternately, two rounds, each in a
fresh process at one thread: CPU and wall time, TRS, factorisations. ``--profile CASE``: one coarse bend of CASE under
cProfile in this process (one thread), its CPU and wall time and the time in PARDISO, in building the model
and in the Newton loop's assembly. Prints its row and appends it to ``--out`` (``runs``).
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


def linear_system(case: str, repeat: int = 10) -> dict:
    import pypardiso
    import scipy.sparse as sp

    from cases import get_layout
    from compare.diagnose.runs import solver_params
    from fem.bend import build_bend_model
    from fem.linsolve import solver_threads

    model, _ = build_bend_model(get_layout(case), solver_params("fem"), "coarse")
    _, k, _ = model.evaluate(np.zeros(model.bulk.ndofs), {"load": 1e-3 * get_layout(case).specimen.height_mm})
    rows = np.repeat(np.arange(k.shape[0]), np.diff(k.indptr))
    upper = k.indices >= rows
    mat = sp.csr_matrix((k.data[upper], k.indices[upper], np.concatenate(
        ([0], np.cumsum(np.bincount(rows[upper], minlength=k.shape[0]))))), shape=k.shape)
    rhs = np.random.default_rng(0).standard_normal((k.shape[0], 1))
    out = {"case": case, "ndofs": int(k.shape[0]), "nnz": int(k.nnz)}
    ps = pypardiso.PyPardisoSolver(mtype=2)
    with solver_threads():
        ps.set_phase(11)
        ps._call_pardiso(mat, rhs)
        out["nnz_factor"] = int(ps.iparm[17])
        for label, (i0, i7) in (("mkl_defaults", (0, None)), ("no_refinement", (1, 0))):
            if i7 is not None:
                ps.iparm[0], ps.iparm[7] = i0, i7
            ps.set_phase(22)
            c0 = time.process_time()
            for _ in range(repeat):
                ps._call_pardiso(mat, rhs)
            fac = (time.process_time() - c0) / repeat
            ps.set_phase(33)
            c0 = time.process_time()
            for _ in range(repeat):
                x = ps._call_pardiso(mat, rhs)
            out[label] = {"factorize_cpu_s": fac, "solve_cpu_s": (time.process_time() - c0) / repeat,
                          "refinement_steps_done": int(ps.iparm[6]),
                          "relative_residual": float(np.linalg.norm(k @ x - rhs) / np.linalg.norm(rhs))}
        ps.set_phase(-1)
        ps._call_pardiso(mat, rhs)
    return out


AB_CHILD = """
import json, os, time
from fem.record import run
c0, t0 = time.process_time(), time.perf_counter()
r = run({case!r}, progress=False, vtk=False)
print(json.dumps({{"cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0, "trs_mpa": r.trs_mpa,
                  "factorizations": r.extra["factorizations"], "step_solves": r.extra["step_solves"],
                  "load_average": os.getloadavg()[0]}}))
"""


def ab(base: str, case: str, rounds: int = 2) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = {"case": case, "base_root": base,
           "base_commit": subprocess.run(["git", "rev-parse", "HEAD"], cwd=base, capture_output=True,
                                         text=True).stdout.strip(), "base": [], "this": []}
    for _ in range(rounds):
        for label, root in (("base", base), ("this", str(ROOT))):
            p = subprocess.run([sys.executable, "-c", AB_CHILD.format(case=case)], cwd=root, capture_output=True,
                               text=True, env=dict(env, PYTHONPATH=root), check=True)
            out[label].append(json.loads(p.stdout.strip().splitlines()[-1]))
    return out


def main(argv=None):
    from benchjson import append_run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", nargs="+", required=True)
    ap.add_argument("--profile")
    ap.add_argument("--linear-system")
    ap.add_argument("--ab-base")
    ap.add_argument("--ab-case", default="random:conc_pct=50,size_um=550,seed=33")
    ap.add_argument("--out", default=str(ROOT / "bench" / "fem_run_cost.json"))
    args = ap.parse_args(argv)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip())
    row = {"date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "commit": commit,
           "worktree_dirty": dirty,
           "stores": args.store, "early_stop": early_stop(stored_runs(args.store)),
           "threads": {v: os.environ.get(v) for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
           "load_average_start": os.getloadavg()}
    if args.linear_system:
        row["linear_system"] = linear_system(args.linear_system)
    if args.ab_base:
        row["ab"] = ab(args.ab_base, args.ab_case)
    if args.profile:
        row["profile"] = profile(args.profile)
    row["load_average_end"] = os.getloadavg()
    print(json.dumps(row, indent=1))
    append_run(args.out, row)


if __name__ == "__main__":
    main()
