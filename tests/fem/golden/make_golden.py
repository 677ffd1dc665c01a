"""Write the FEM's golden bend records (tests/fem/golden/fem_golden.json): the matrix bar and the Table 5
segment (``verify-30-40-c50``) at coarse with the shipped parameter file, run through ``fem.api.run``.

    PYTHONPATH=$PWD python tests/fem/golden/make_golden.py

Regenerating is a deliberate commit: run this script, look at what moved (it prints old -> new), and
commit the JSON with the reason. ``tests/fem/test_golden.py`` reruns both and fails when a change of
code or parameters moves a value beyond its tolerance.

Tolerances (relative; the debonded count is exact): TRS and peak force 1e-3, stiffness 1e-3. The
sparse backends (PARDISO, CHOLMOD, QDLDL, SuperLU) give the same peaks to ~1e-11 relative and the BLAS
thread count moves them by ~1e-12 (docs/speed.md), so 1e-3 is far above round-off and far below
what a change of the laws or the step control does (0.1-2 %, docs/model-fem.md).
"""

from __future__ import annotations

import datetime
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
OUT = Path(__file__).with_name("fem_golden.json")
CASES = ("matrix", "verify-30-40-c50")
RESOLUTION = "coarse"
TOLERANCES = {"trs_mpa": 1e-3, "peak_force_n": 1e-3, "stiffness_n_per_mm": 1e-3, "n_debonded": 0}


def golden_values(rec) -> dict:
    """The pinned numbers of one ResultRecord."""
    return {"trs_mpa": rec.trs_mpa, "peak_force_n": rec.peak_force_n, "stiffness_n_per_mm": rec.stiffness_n_per_mm,
            "stiffness_window": rec.stiffness_window, "n_debonded": len(rec.debonded_grains),
            "debonded_grains": rec.debonded_grains}


def _git(*args) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, cwd=ROOT).stdout.strip()


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from fem import api
    from fem.params import DEFAULT_PATH, load, params_hash

    old = json.loads(OUT.read_text())["records"] if OUT.is_file() else {}
    records = {}
    for case in CASES:
        rec = api.run(case, test="bend", resolution=RESOLUTION, progress=False, vtk=False)
        records[case] = dict(golden_values(rec), linear_solver=rec.extra["linear_solver"], wall_s=rec.wall_s)
        for k in TOLERANCES:
            if case in old:
                print(f"{case} {k}: {old[case].get(k)} -> {records[case][k]}")
    doc = {
        "written_by": "tests/fem/golden/make_golden.py",
        "command": "PYTHONPATH=$PWD python " + " ".join(sys.argv),
        "commit": _git("rev-parse", "HEAD"),
        "worktree_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "params_file": str(DEFAULT_PATH.relative_to(ROOT)),
        "params_hash": params_hash(load(None)[0]),
        "resolution": RESOLUTION,
        "tolerances_relative": TOLERANCES,
        "records": records,
    }
    from cases.result import atomic_write_text

    atomic_write_text(OUT, json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
