"""Matrix-bar TRS over packings for each packing generator and matrix bond law (the packing-scatter table).

    PYTHONPATH=. python bench/dem_packing_laws.py [--packing stratified] [--laws brittle,softening,plateau]
        [--seeds 0-7] [--level coarse] [--cache DIR] [--out bench/dem_packing_laws.json] [--from-cache]

For each law, the bends ``dtrs run matrix --solver dem --seed N`` (N in ``--seeds``) on the shipped parameter
file's level with its packing generator set to ``--packing`` (``levels.<level>.packing``, dem.packing.METHODS)
and its matrix family's bond law set to

* ``brittle``: as shipped (PC2004's brittle parallel bond);
* ``softening``: ``pb_fracture_energy_j_m2`` = :data:`G_F` (linear softening from the peak, docs/dem-softening.md);
* ``plateau``: the same G_f with ``pb_plateau_fraction`` = 1 (constant stress to a limit opening, then a break).

G_F is the upper bound the lab's data allow, the value the earlier law studies used (docs/validation-dem.md,
Packing statistics), so the rows compare with theirs. Strengths and moduli stay the shipped ones: the table
measures the scatter between packings (CV), not the calibrated mean. The records go to ``--cache`` (a rerun
resumes there: the run cache key holds the parameter block, packing generator included, and the code hash).
All seeds run in one process so that numba compiles once. ``--from-cache`` runs nothing: it reads the records
of ``--seeds`` that ``--cache`` holds for each law (the matrix bar's bends at the level with the law's
params_hash, whatever code made them: name that code's commit with ``--commit``) and writes the entry over
those it found (``seeds_missing`` names the others), for a table written before every bend is done.
Writes (merges into) one JSON document: per law the per-seed TRS and pin-travel modulus, mean, sample CV;
the commit, the command and the date.
"""

from __future__ import annotations

import argparse
import copy
import datetime as _dt
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: G_f of the softening and plateau rows, J/m^2 (docs/validation-dem.md, Packing statistics)
G_F = 126250.0
LAWS = {"brittle": {}, "softening": {"pb_fracture_energy_j_m2": G_F},
        "plateau": {"pb_fracture_energy_j_m2": G_F, "pb_plateau_fraction": 1.0}}


def params_for(level: str, packing: str, law: str) -> dict:
    from dem import params as P
    doc, _ = P.load(None)
    doc = copy.deepcopy(doc)
    lv = doc["levels"][level]
    lv["matrix"].update(LAWS[law])
    if packing != "poisson":
        lv["packing"] = packing
    doc["levels"] = {level: lv}
    return P.validate(doc)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except Exception:
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packing", default="stratified")
    ap.add_argument("--laws", default="brittle,softening,plateau")
    ap.add_argument("--seeds", default="0-7")
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--cache", default=None)
    ap.add_argument("--out", default=str(Path(__file__).with_name("dem_packing_laws.json")))
    ap.add_argument("--from-cache", action="store_true")
    ap.add_argument("--commit", default=None, help="the commit that made the records (default: HEAD)")
    a = ap.parse_args(argv)
    if a.from_cache and a.cache is None:
        ap.error("--from-cache needs --cache DIR")
    lo, hi = (int(s) for s in a.seeds.split("-"))
    laws = a.laws.split(",")
    for law in laws:
        if law not in LAWS:
            raise SystemExit(f"--laws: {law!r} unknown; allowed {list(LAWS)}")
    from cases import ResultRecord, atomic_write_text, get_layout
    from dem import params as P
    from dem.api import run
    layout = get_layout("matrix")
    out = Path(a.out)
    for law in laws:
        doc = params_for(a.level, a.packing, law)
        rows, missing = [], []
        found = {}
        if a.from_cache:
            want = P.params_hash(doc["levels"][a.level])
            for path in sorted(Path(a.cache).glob("bend-*.json")):
                rec = ResultRecord.load(path)
                if rec.case == layout.label and rec.resolution == a.level and rec.params_hash == want:
                    found[rec.seed] = rec
        for sd in range(lo, hi + 1):
            t = time.time()
            if a.from_cache:
                if sd not in found:
                    missing.append(sd)
                    continue
                rec = found[sd]
            else:
                rec = run(layout, test="bend", resolution=a.level, seed=sd, params=doc, progress=False, vtk=False,
                          cache_dir=a.cache)
            rows.append({"seed": sd, "trs_mpa": rec.trs_mpa, "e_app_pin_travel_gpa": rec.extra["e_app_pin_travel_gpa"],
                         "params_hash": rec.params_hash, "wall_s": rec.wall_s})
            print(f"{a.packing} {law} seed {sd}: TRS {rec.trs_mpa:.1f} MPa, E_app "
                  f"{rec.extra['e_app_pin_travel_gpa']:.2f} GPa ({time.time() - t:.0f} s)", flush=True)
        trs = [r["trs_mpa"] for r in rows]
        e = [r["e_app_pin_travel_gpa"] for r in rows]
        entry = {"packing": a.packing, "law": law, "level": a.level, "matrix_changes": LAWS[law],
                 "params_hash": P.params_hash(doc["levels"][a.level]), "rows": rows, "seeds_missing": missing,
                 "trs_mean_mpa": statistics.fmean(trs), "trs_cv": statistics.stdev(trs) / statistics.fmean(trs),
                 "trs_min_mpa": min(trs), "trs_max_mpa": max(trs),
                 "e_app_mean_gpa": statistics.fmean(e), "e_app_cv": statistics.stdev(e) / statistics.fmean(e),
                 "commit": a.commit or _commit(), "command": " ".join(sys.argv),
                 "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        print(f"{a.packing} {law}: TRS mean {entry['trs_mean_mpa']:.1f} MPa, CV {100 * entry['trs_cv']:.1f} % "
              f"({entry['trs_min_mpa']:.0f} / {entry['trs_max_mpa']:.0f}); E_app CV {100 * entry['e_app_cv']:.1f} %",
              flush=True)
        # merge: the document keeps one entry per (packing, law, level); another process may write other laws
        whole = json.loads(out.read_text()) if out.is_file() else {"study": __doc__.splitlines()[0], "entries": []}
        whole["entries"] = [x for x in whole["entries"]
                            if (x["packing"], x["law"], x["level"]) != (a.packing, law, a.level)] + [entry]
        atomic_write_text(out, json.dumps(whole, indent=1) + "\n")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
