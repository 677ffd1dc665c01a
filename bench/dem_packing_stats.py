"""Packing statistics of a DEM bend: TRS (and peak, stiffness) over packings, mean, std and CV.

    PYTHONPATH=. python bench/dem_packing_stats.py run --case matrix --level coarse --seeds 8
                                                   [--params FILE] [--cache DIR] [--out bench/dem_packing_stats.json]
    PYTHONPATH=. python bench/dem_packing_stats.py cache [DIR] [--case matrix] [--level coarse]
                                                   [--hash PREFIX --label L [--out FILE]]

``run`` makes the bends (``dtrs run CASE --solver dem --seed N`` for N = 0 .. seeds-1; with ``--cache`` each
finished record is kept, so a rerun resumes) and writes one row to the JSON file (appended, keyed by the
parameter hash). ``cache`` reads the bend records a calibration left in its run cache (default
dem.calibrate.default_cache_dir()) and prints the same statistics for each parameter set it finds there:
the calibration's TRS iterates, per packing, without rerunning anything; with ``--label`` it also writes the
set whose params_hash starts with ``--hash`` to the JSON file as a row (its per-seed records, the law read from
the record's matrix family where the cache knows it, else as labelled), so that sets of several caches compare
in one file.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
import sys
from pathlib import Path


def stats(recs: list) -> dict:
    """Mean, sample std and CV of TRS, peak force and stiffness over the records (one per packing)."""
    out = {"n": len(recs), "seeds": [r["seed"] for r in recs]}
    for q in ("trs_mpa", "peak_force_n", "stiffness_n_per_mm"):
        vals = [r[q] for r in recs]
        out[q] = vals
        if any(v is None for v in vals) or len(vals) < 2:
            continue
        m = statistics.fmean(vals)
        s = statistics.stdev(vals)
        out[q + "_mean"] = m
        out[q + "_std"] = s
        out[q + "_cv"] = s / m
        out[q + "_standard_error_rel"] = s / m / len(vals) ** 0.5
    return out


def _row(rec) -> dict:
    soft = (rec.extra or {}).get("softening_bonds") or {}
    return {"seed": rec.seed, "trs_mpa": rec.trs_mpa, "peak_force_n": rec.peak_force_n,
            "stiffness_n_per_mm": rec.stiffness_n_per_mm, "params_hash": rec.params_hash,
            "n_broken_bonds": rec.extra.get("n_broken_bonds"), "softening_bonds": soft, "wall_s": rec.wall_s}


def _print(label, st):
    cells = " / ".join("-" if v is None else f"{v:.0f}" for v in st["trs_mpa"])
    cv = st.get("trs_mpa_cv")
    print(f"{label}: n = {st['n']}, TRS {cells} MPa" + (f"; mean {st['trs_mpa_mean']:.1f}, CV {100 * cv:.1f} %, "
                                                         f"standard error {100 * st['trs_mpa_standard_error_rel']:.1f} %"
                                                         if cv is not None else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    r = sub.add_parser("run")
    r.add_argument("--case", default="matrix")
    r.add_argument("--level", default="coarse")
    r.add_argument("--seeds", type=int, default=8)
    r.add_argument("--params", default=None)
    r.add_argument("--cache", default=None)
    r.add_argument("--out", default=str(Path(__file__).with_name("dem_packing_stats.json")))
    c = sub.add_parser("cache")
    c.add_argument("dir", nargs="?", default=None)
    c.add_argument("--case", default="matrix")
    c.add_argument("--level", default="coarse")
    c.add_argument("--hash", default="", help="params_hash prefix of the set to write (with --label)")
    c.add_argument("--label", default=None, help="write the set --hash names to --out under this label")
    c.add_argument("--out", default=str(Path(__file__).with_name("dem_packing_stats.json")))
    a = ap.parse_args(argv)
    from cases import ResultRecord, atomic_write_text, get_layout
    if a.mode == "cache":
        from dem.calibrate import default_cache_dir
        d = Path(a.dir) if a.dir else default_cache_dir()
        label = get_layout(a.case).label
        groups: dict = {}
        for p in sorted(d.glob("bend-*.json")):
            rec = ResultRecord.load(p)
            if rec.case != label or rec.resolution != a.level:
                continue
            groups.setdefault(rec.params_hash, []).append(_row(rec))
        for h, rows in groups.items():
            rows.sort(key=lambda x: x["seed"])
            soft = rows[0]["softening_bonds"].get("n", 0)
            _print(f"{h[:12]} ({'softening' if soft else 'brittle'})", stats(rows))
        if a.label is not None:
            match = [h for h in groups if h.startswith(a.hash)]
            if len(match) != 1:
                ap.error(f"--hash {a.hash!r} matches {len(match)} parameter sets in {d}: {[h[:12] for h in match]}")
            rows = groups[match[0]]
            st = stats(rows)
            if len(rows) >= 2 and all(x["trs_mpa"] is not None for x in rows):
                st["trs_mpa_min"], st["trs_mpa_max"] = min(st["trs_mpa"]), max(st["trs_mpa"])
            out = Path(a.out)
            doc = json.loads(out.read_text()) if out.exists() else {"runs": []}
            doc["runs"] = [x for x in doc["runs"] if x.get("label") != a.label]
            doc["runs"].append({"label": a.label, "case": a.case, "level": a.level, "cache": str(d),
                                "params_hash": match[0], "command": " ".join(sys.argv),
                                "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                                "per_seed": rows, **{k: v for k, v in st.items() if k not in ("seeds",)}})
            atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
            print(f"wrote {a.label!r} to {out}")
        return 0
    from dem.api import run
    rows = []
    for sd in range(a.seeds):
        rec = run(get_layout(a.case), test="bend", resolution=a.level, seed=sd, params=a.params, progress=False,
                  vtk=False, cache_dir=a.cache)
        rows.append(_row(rec))
        print(f"seed {sd}: TRS {rec.trs_mpa} MPa, {rec.wall_s:.0f} s", flush=True)
    st = stats(rows)
    _print(a.case, st)
    out = Path(a.out)
    doc = json.loads(out.read_text()) if out.exists() else {"runs": []}
    doc["runs"].append({"case": a.case, "level": a.level, "params": a.params or "shipped",
                        "params_hash": rows[0]["params_hash"], "command": " ".join(sys.argv),
                        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                        "per_seed": rows, **{k: v for k, v in st.items() if k not in ("seeds",)}})
    atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
