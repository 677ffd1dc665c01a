"""Golden regression records of the DEM at coarse: what tests/dem/test_goldens.py holds the solver to.

    PYTHONPATH=. python bench/dem_goldens.py [--out tests/dem/goldens_coarse.json] [--only NAME ...]

Runs, on the shipped parameter file (dem/params/default.json, level coarse), packing seed 0, one thread:

* ``matrix_bend``: the matrix bar's three-point bend (``dtrs run matrix --solver dem``);
* ``segment_bend``: the Table 5 segment's bend (``verify-30-40-c50``);
* ``matrix_ucs``: the matrix block's compression (UCS and E).

and writes each one's TRS, peak force, pin-travel stiffness (the record's 10-40 %-of-peak secant),
debonded-grain count, broken bonds, UCS and E, with the commit (and whether the tree had uncommitted
changes), the command, the date, the parameter hash and the tolerances below. Regenerating the file is a
deliberate commit: a change that moves a number past its tolerance must say why in that commit.

Tolerances (relative unless named): a run is deterministic, bit for bit, on one machine and any thread
count (tests/dem/test_kernels_equivalence.py), so they only cover another CPU or compiler version
reordering floating-point operations. The matrix bar's peak moves by 0.2 % when every disc is moved by
0.1 nm, the segment's by 1.5 % (docs/model-dem.md, Timestep: its grains debond in an order a nanometre can change),
so 1 % and 3 %; stiffness 1 %; UCS and E 2 %; the debonded-grain count +-2 grains.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "tests" / "dem" / "goldens_coarse.json"
RESOLUTION = "coarse"
SEED = 0
#: name -> (case, test)
RUNS = {"matrix_bend": ("matrix", "bend"), "segment_bend": ("verify-30-40-c50", "bend"),
        "matrix_ucs": ("matrix", "compression")}
#: quantity -> ("rel", fraction) or ("abs", amount)
TOLERANCES = {
    "matrix_bend": {"trs_mpa": ("rel", 0.01), "peak_force_n": ("rel", 0.01), "stiffness_n_per_mm": ("rel", 0.01),
                    "debonded_grains": ("abs", 2)},
    "segment_bend": {"trs_mpa": ("rel", 0.03), "peak_force_n": ("rel", 0.03), "stiffness_n_per_mm": ("rel", 0.01),
                     "debonded_grains": ("abs", 2)},
    "matrix_ucs": {"ucs_mpa": ("rel", 0.02), "e_gpa": ("rel", 0.02)},
}


def measure(name: str, out_dir=None) -> dict:
    """Run golden ``name`` (:data:`RUNS`) on the shipped parameters; the quantities the golden holds."""
    return quantities(name, run_golden(name, out_dir))


def run_golden(name: str, out_dir=None):
    """The ResultRecord of golden ``name``'s run; with ``out_dir`` its result.json and VTK series go there
    (the outputs do not change the run)."""
    from cases import get_layout
    from dem.api import run
    case, test = RUNS[name]
    return run(get_layout(case), test=test, resolution=RESOLUTION, seed=SEED, progress=False,
               vtk=out_dir is not None, out_dir=out_dir)


def quantities(name: str, rec) -> dict:
    """The quantities golden ``name`` holds, read from its run's record."""
    _, test = RUNS[name]
    out = {"params_hash": rec.params_hash, "wall_s": rec.wall_s, "steps": rec.extra["steps"],
           "n_broken_bonds": rec.extra["n_broken_bonds"]}
    if test == "bend":
        out.update(trs_mpa=rec.trs_mpa, peak_force_n=rec.peak_force_n, stiffness_n_per_mm=rec.stiffness_n_per_mm,
                   stiffness_definition=f"{rec.stiffness_definition}, 10-40 % of the peak (secant)",
                   debonded_grains=len(rec.debonded_grains))
    else:
        out.update(ucs_mpa=rec.ucs_mpa, e_gpa=rec.e_gpa, nu=rec.nu)
    return out


def compare(name: str, got: dict, golden: dict) -> list[str]:
    """The quantities of ``got`` outside the golden's tolerance, as messages (empty: all within)."""
    bad = []
    for q, (kind, tol) in golden["tolerances"].items():
        ref, val = golden["values"][q], got[q]
        if ref is None or val is None:
            if ref != val:
                bad.append(f"{name}.{q} = {val!r}, golden {ref!r}")
            continue
        off = abs(val - ref) if kind == "abs" else abs(val / ref - 1.0)
        if off > tol:
            unit = "" if kind == "abs" else " (relative)"
            bad.append(f"{name}.{q} = {val:.6g}, golden {ref:.6g}: off by {off:.4g}{unit}, tolerance {tol}")
    return bad


def _git(*args) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument("--only", nargs="*", choices=sorted(RUNS), help="regenerate these goldens only (others kept)")
    a = ap.parse_args(argv)
    from cases import atomic_write_text
    out = Path(a.out)
    doc = json.loads(out.read_text()) if out.exists() else {"format": "dtrs-dem-goldens", "version": 1, "runs": {}}
    for name in a.only or sorted(RUNS):
        got = measure(name)
        case, test = RUNS[name]
        doc["runs"][name] = {
            "case": case, "test": test, "resolution": RESOLUTION, "seed": SEED,
            "params_hash": got.pop("params_hash"),
            "commit": _git("rev-parse", "HEAD"), "tree_dirty": bool(_git("status", "--porcelain", "--", "dem")),
            "command": " ".join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]]),
            "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "threads": int(os.environ.get("DTRS_DEM_THREADS", "1")),
            "tolerances": {q: list(t) for q, t in TOLERANCES[name].items()},
            "values": {q: got[q] for q in TOLERANCES[name]},
            "also": {k: v for k, v in got.items() if k not in TOLERANCES[name]},
        }
        print(name, json.dumps(doc["runs"][name]["values"]), flush=True)
    atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
