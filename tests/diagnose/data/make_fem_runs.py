"""Make the stored FEM runs the diagnosis tests plant effects with (writes fem_runs.json beside this file).

For each case below: the baseline, every mechanism of the catalogue at its screening grid and at one
further value the tests keep to themselves (``hidden``), and one effect outside the catalogue (the
matrix's tensile strength times OUTSIDE_FT_FACTOR). Runs are cached per input in --store, so an
interrupted make resumes; the JSON is rewritten after every finished run.

    PYTHONPATH=$PWD python tests/diagnose/data/make_fem_runs.py --store /tmp/diag-store --workers 2
"""

from __future__ import annotations

import argparse
import copy
import datetime
import json
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from cases import Specimen, atomic_write_text  # noqa: E402
from cases import generators as G  # noqa: E402
from compare.diagnose.runs import model_run, run_extension, solver_params  # noqa: E402
from compare.diagnose.screen import SCREEN_GRID  # noqa: E402

#: a half-size bar (15 x 3 mm, span 12.5 mm): the same physics and mesh sizes at a quarter of the cost
SPECIMEN = Specimen(length_mm=15.0, height_mm=3.0, span_mm=12.5, pin_radius_mm=1.25, thickness_mm=12.0)
#: the planted tests' cases (docs/diagnosis.md, "Tests"): seeds used nowhere else; chosen so that the mechanisms'
#: signatures differ: two grain sizes (550, 700 um: the size law acts on 700), grains within 0.5 mm of the tensile
#: face and none, touching grains (gap 0.05 mm, flats facing) near the face and away from it, a sparse and a dense
#: case. "matrix" is not a row: its stiffness is the fixture-compliance reference of stiff_matrix's stiffness rows.
CASES = {
    "r25-550": lambda: G.random(conc_pct=25, size_um=550, seed=19201, specimen=SPECIMEN, name="r25-550"),
    "r50-550": lambda: G.random(conc_pct=50, size_um=550, seed=19202, specimen=SPECIMEN, name="r50-550"),
    "row-face": lambda: G.rows(n_rows=1, count=5, size_um=550, edge_mm=0.4, specimen=SPECIMEN, name="row-face"),
    "rows-deep": lambda: G.rows(n_rows=2, count=10, size_um=550, edge_mm=0.9, v_pitch_mm=1.2, specimen=SPECIMEN,
                                name="rows-deep"),
    "cluster-face": lambda: G.rows(n_rows=1, count=4, size_um=550, edge_mm=0.4, h_pitch_mm=0.6, angle_deg=30,
                                   grain_gap_mm=0.02, specimen=SPECIMEN, name="cluster-face"),
    "cluster-deep": lambda: G.rows(n_rows=2, count=8, size_um=550, edge_mm=0.85, v_pitch_mm=0.66, h_pitch_mm=0.6,
                                   angle_deg=30, grain_gap_mm=0.02, specimen=SPECIMEN, name="cluster-deep"),
    # grains above the size law's reference (550 um): the size signature
    "r35-700": lambda: G.random(conc_pct=35, size_um=700, seed=19206, specimen=SPECIMEN, name="r35-700"),
    "r20-700": lambda: G.random(conc_pct=20, size_um=700, seed=19207, specimen=SPECIMEN, name="r20-700"),
    "mix-700-550": lambda: G.mixed({700.0: 4, 550.0: 6}, seed=19208, specimen=SPECIMEN, name="mix-700-550"),
    "row-face-700": lambda: G.rows(n_rows=1, count=5, size_um=700, edge_mm=0.45, specimen=SPECIMEN,
                                   name="row-face-700"),
    "row-700": lambda: G.rows(n_rows=1, count=5, size_um=700, edge_mm=0.9, specimen=SPECIMEN, name="row-700"),
    "sparse": lambda: G.random(count=3, size_um=550, seed=19205, specimen=SPECIMEN, name="sparse"),
    "matrix": lambda: G.matrix(specimen=SPECIMEN, name="matrix"),
}
#: values the tests plant (never on the screening grid)
HIDDEN = {"thermal_residual": 0.0095, "porous_halo": 0.45, "size_dependent_interface": 1.1,
          "shear_weak_interface": 0.3, "stiff_matrix": 5.0, "tensile_face_grains": 0.2,
          "clustered_grains": 0.2}
OUTSIDE_FT_FACTOR = 0.9
JITTER_MISFIT = 1e-5
OUT = Path(__file__).with_name("fem_runs.json")


def _one(job):
    case, mech, theta, role, store = job
    layout = CASES[case]()
    t0 = time.perf_counter()
    if role == "outside":
        p = solver_params("fem")
        p = copy.deepcopy(p)
        p["matrix"]["ft_mpa"] *= OUTSIDE_FT_FACTOR
        rec, _ = model_run(layout, "fem", "bend", "coarse", p, store)
    else:
        rec, _ = run_extension(layout, mech, theta, "fem", "bend", "coarse", store)
    return dict(case=case, mechanism=mech, theta=theta, role=role, trs_mpa=rec.trs_mpa,
                stiffness_n_per_mm=rec.stiffness_n_per_mm, wall_s=rec.wall_s,
                termination=rec.extra.get("termination"), elapsed_s=time.perf_counter() - t0)


def _stored(job) -> bool:
    """Whether the store holds the finished run of job (compare.store's key)."""
    from compare.diagnose.runs import is_stored, run_inputs

    case, mech, theta, role, store = job
    layout, p = CASES[case](), solver_params("fem")
    if role == "outside":
        p = copy.deepcopy(p)
        p["matrix"]["ft_mpa"] *= OUTSIDE_FT_FACTOR
    elif mech is not None:
        layout, p, _ = run_inputs(layout, mech, theta, "fem", "coarse", p)
    return is_stored(layout, "fem", "bend", "coarse", p, store)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", required=True)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stored-only", action="store_true",
                    help="write the JSON from the runs already in --store; run nothing")
    ap.add_argument("--out", default=str(OUT), help=f"the JSON written (default {OUT.name} beside this script)")
    ap.add_argument("--runs-note", default="", help="provenance of stored runs made by other code, recorded as is")
    ap.add_argument("--only", metavar="CASE,...", help="run these cases only; the other cases' rows are kept from the "
                                                      "existing --out (their provenance under 'earlier')")
    args = ap.parse_args(argv)
    only = list(CASES) if not args.only else args.only.split(",")
    for c in only:
        if c not in CASES:
            raise SystemExit(f"--only: case {c!r} not in {list(CASES)}")
    earlier, kept = None, []
    if args.only and Path(args.out).is_file():
        old = json.loads(Path(args.out).read_text())
        earlier = [old["provenance"]] + old["provenance"].get("earlier", [])
        kept = [r for r in old["runs"] if r["case"] not in only]
    # in the order they are needed, so that an interrupted make leaves the most useful set
    jobs = [(c, None, None, "baseline", args.store) for c in only]
    jobs += [(c, None, None, "outside", args.store) for c in only]
    # numerical jitter: a physically negligible change (clamping 0.13 MPa on a 631 MPa interface) whose TRS
    # change shows the run-to-run noise of the load-step control
    jobs += [(c, "thermal_residual", JITTER_MISFIT, "jitter", args.store) for c in only]
    for m, grid in SCREEN_GRID.items():
        jobs += [(c, m, float(grid[-1]), "grid", args.store) for c in only]
        jobs += [(c, m, HIDDEN[m], "hidden", args.store) for c in only]
    for m, grid in SCREEN_GRID.items():
        jobs += [(c, m, float(v), "grid", args.store) for c in only for v in grid[:-1]]
    # a mechanism that leaves a case unchanged (e.g. the size effect on one grain size) is the baseline run
    from cases.mechanisms import extend
    from compare.diagnose.runs import base_constants
    base = base_constants("fem", solver_params("fem"))
    keep = []
    for j in jobs:
        if j[1] is not None:
            lay = CASES[j[0]]()
            ext = extend(lay, j[1], j[2], base)
            if ext.layout == lay and all(abs(getattr(ext.levers, f) - n) < 1e-12 for f, n in
                                         (("interface_stiffness_factor", 1), ("matrix_modulus_factor", 1))):
                keep.append(("same", j))
                continue
        keep.append(("run", j))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain"], capture_output=True,
                                text=True).stdout.strip())
    rows = list(kept)
    for kind, j in keep:
        if kind == "same":
            rows.append(dict(case=j[0], mechanism=j[1], theta=j[2], role=j[3], same_as_baseline=True))

    def write():
        data = {"provenance": {"written_by": "tests/diagnose/data/make_fem_runs.py", "commit": head,
                               "worktree_dirty": dirty, "command": " ".join(sys.argv),
                               "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                               "solver": "fem", "resolution": "coarse", "test": "bend",
                               "outside_effect": f"matrix.ft_mpa x {OUTSIDE_FT_FACTOR}",
                               "stored_only": args.stored_only, "runs_note": args.runs_note,
                               "cases_run": only, **({"earlier": earlier} if earlier else {})},
                "cases": {k: f().to_dict() for k, f in CASES.items()}, "hidden": HIDDEN, "jitter_misfit": JITTER_MISFIT,
                "runs": rows}
        atomic_write_text(Path(args.out), json.dumps(data, indent=1))

    todo = [j for kind, j in keep if kind == "run"]
    if args.stored_only:
        todo = [j for j in todo if _stored(j)]
    print(f"{len(todo)} runs, {len(keep) - len(todo)} equal to the baseline", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        futs = {pool.submit(_one, j): j for j in todo}
        for k, f in enumerate(as_completed(futs), 1):
            j = futs[f]
            try:
                row = f.result()
            except Exception as exc:  # a failed run is recorded, never silently dropped
                row = dict(case=j[0], mechanism=j[1], theta=j[2], role=j[3], error=f"{type(exc).__name__}: {exc}")
            rows.append(row)
            print(k, row, flush=True)
            write()
    write()


if __name__ == "__main__":
    main()
