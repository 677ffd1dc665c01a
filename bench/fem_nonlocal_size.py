"""The FEM's D_TRS-against-grain-size trend (the ``size`` series) at several nonlocal averaging lengths.

The FEM's smallest grains (270 um) are about its nonlocal averaging length l (``matrix.nonlocal_length_mm``,
0.25 mm in fem/params/default.json, assumed, not measured). Its size trend runs against the paper's (Fig. 8:
D_TRS rises as the grains get smaller). This runs the size series (550 / 380 / 270 um at 25 %, each an
ensemble of layout seeds) and the matrix bar with l varied and every other parameter as shipped, to say
whether the trend follows the grains or l. Each length is a parameter file derived from the shipped one
(written under OUT/params/; the store keys runs on its physical content, so the shipped length reuses the
runs of ``dtrs compare paper`` in the same store). Nothing is recalibrated: sigma0 is each length's own
matrix bar, so a length that moves the bar's strength is seen in TRS, and D_TRS stays relative to it.

    PYTHONPATH=$PWD python bench/fem_nonlocal_size.py --out out/nonlocal --store out/paper/store

Resumable: every run goes through the result store (compare/store.py); a rerun computes only what is missing
(``--stored-only`` computes nothing). Prints a table, writes JSON (``--json``, default
bench/fem_nonlocal_size.json) and prints the markdown table of docs/validation-fem.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from cases import atomic_write_text

#: the lengths tried by default (mm): half, the shipped value, twice
LENGTHS = (0.125, 0.25, 0.5)


def derived_params(length_mm: float, folder: Path) -> Path:
    """The shipped FEM parameter file with ``matrix.nonlocal_length_mm`` set to ``length_mm``."""
    from fem.params import DEFAULT_PATH

    doc = json.loads(Path(DEFAULT_PATH).read_text())
    shipped = doc["matrix"]["nonlocal_length_mm"]
    doc["matrix"]["nonlocal_length_mm"] = float(length_mm)
    doc["provenance"] = {"derived_from": str(DEFAULT_PATH), "by": "bench/fem_nonlocal_size.py",
                         "changed": {"matrix.nonlocal_length_mm": [shipped, float(length_mm)]},
                         "shipped_provenance": doc.get("provenance")}
    path = folder / f"fem_l{length_mm:g}mm.json"
    atomic_write_text(path, json.dumps(doc, indent=1))
    return path


def one_length(length_mm: float, args, store) -> dict:
    from compare.series import aggregate, expand, layout_of, run_plan
    from compare.verdicts import from_series, trend_verdict

    pfile = derived_params(length_mm, Path(args.out) / "params")
    plan = expand(["size"], layout_seeds=args.layout_seeds, packings=1)
    t0 = time.perf_counter()
    items = run_plan(plan, ("fem",), store, resolution=args.resolution, params={"fem": str(pfile)},
                     workers=args.workers, progress=not args.quiet, vtk=(), compute=not args.stored_only)
    wall = time.perf_counter() - t0
    res = aggregate(plan, ("fem",), items, args.resolution)
    cdata = from_series(res)
    v = trend_verdict(2, [cdata[n] for n in plan.series["size"]], "fem", "mean_size_um", -1, "um")
    by_hash = {rec.layout_hash: rec for rec in res.records.values()}
    cases = {}
    for name in plan.series["size"]:
        cr = res.cases[name]
        sc = cr.solvers["fem"]
        recs = [r for r in (by_hash.get(layout_of(m).content_hash()) for m in cr.case.members) if r is not None]
        cases[name] = {
            "mean_size_um": cr.case.mean_size_um, "count": cr.case.count, "l_total_mm": cr.case.l_total_mm,
            "dtrs_pct": None if sc.d_trs is None else {"mean": sc.d_trs.mean, "lo": sc.d_trs.lo, "hi": sc.d_trs.hi,
                                                       "n": sc.d_trs.n},
            "dtrs_per_layout_pct": [p["d_trs_pct"] for p in sc.per_layout],
            "trs_per_layout_mpa": [p["trs_per_packing"][0] for p in sc.per_layout],
            "debonded_grains_per_layout": [len(r.debonded_grains or []) for r in recs],
            "elastic_only_elements_per_layout": [(r.extra or {}).get("elastic_only_elements") for r in recs],
            "wall_s_per_layout": [r.wall_s for r in recs],
        }
    mrec = res.records.get(("fem", "matrix", 0))
    st = {k: sum(1 for it in items if it.status == k) for k in ("done", "reused", "failed", "missing")}
    return {"nonlocal_length_mm": length_mm, "params_file": str(pfile), "sigma0_mpa": None if mrec is None else
            mrec.trs_mpa, "matrix_elastic_only_elements": None if mrec is None else
            (mrec.extra or {}).get("elastic_only_elements"), "cases": cases,
            "claim2_verdict": v.verdict, "claim2_reason": v.reason, "slope": v.numbers,
            "runs": st, "wall_s": wall,
            "failures": [f"{it.member}: {it.error}" for it in items if it.status == "failed"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lengths", type=float, nargs="+", default=list(LENGTHS), help="nonlocal lengths l (mm)")
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--layout-seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True, help="folder of the derived parameter files (and OUT/store)")
    ap.add_argument("--store", default=None, help="result store (default: $DTRS_STORE, else OUT/store)")
    ap.add_argument("--stored-only", action="store_true", help="run nothing; tabulate what the store holds")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", default=str(Path(__file__).with_suffix(".json")))
    args = ap.parse_args(argv)
    from compare.store import Store

    for length in args.lengths:
        if not (np.isfinite(length) and length > 0):
            ap.error(f"--lengths: {length!r}; allowed finite numbers > 0 (mm)")
    store = Store(args.store) if args.store else Store.at(args.out)
    rows = [one_length(length, args, store) for length in args.lengths]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent).stdout.strip()
    except OSError:
        commit = None
    from compare.store import code_hash

    doc = {"series": "size", "solver": "fem", "resolution": args.resolution, "layout_seeds": args.layout_seeds,
           "fem_code_hash": code_hash("fem", "bend"), "commit": commit, "python": platform.python_version(),
           "cpus": os.cpu_count(), "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "paper": "Fig. 8: D_TRS rises as the grains get smaller (claim 2: slope against mean size < 0)",
           "lengths": rows}
    print(f"{'l mm':>6s} {'sigma0':>7s} " + " ".join(f"{n:>22s}" for n in rows[0]["cases"])
          + "  slope %/um [95 %]  verdict")
    for r in rows:
        cells = []
        for c in r["cases"].values():
            d = c["dtrs_pct"]
            cells.append("-" if d is None else f"{d['mean']:.1f} [{_f(d['lo'])}, {_f(d['hi'])}]")
        s = r["slope"]
        sl = (f"{s['slope_pct_per_um']:+.4f} [{s['ci95'][0]:+.4f}, {s['ci95'][1]:+.4f}]"
              if "slope_pct_per_um" in s else "-")
        print(f"{r['nonlocal_length_mm']:6.3f} {_f(r['sigma0_mpa'], '.0f'):>7s} "
              + " ".join(f"{c:>22s}" for c in cells) + f"  {sl}  {r['claim2_verdict']}")
    atomic_write_text(args.json, json.dumps(doc, indent=1))
    print(f"wrote {args.json}\n")
    print(markdown_table(doc))
    return 0


def markdown_table(doc: dict) -> str:
    """The table docs/validation-fem.md prints: per length sigma0, each size's D_TRS (mean [95 %], layouts)
    with the layouts' values, the slope against size and the claim-2 verdict."""
    rows = doc["lengths"]
    names = list(rows[0]["cases"])
    head = ("| l (mm) | sigma0 MPa | " + " | ".join(f"{n} D_TRS % (layouts)" for n in names)
            + " | slope %/um [95 %] | claim 2 | elastic-only elements (matrix bar; per size) |")
    out = [head, "|" + "---|" * (4 + len(names) + 1)]
    for r in rows:
        cells = []
        for n in names:
            c = r["cases"][n]
            d = c["dtrs_pct"]
            vals = " / ".join(_f(v) for v in c["dtrs_per_layout_pct"])
            if d is None:
                cells.append("-")
            elif d["lo"] is None:
                cells.append(f"{d['mean']:.1f} ({vals})")
            else:
                cells.append(f"{d['mean']:.1f} [{d['lo']:.1f}, {d['hi']:.1f}] ({vals})")
        s = r["slope"]
        sl = (f"{s['slope_pct_per_um']:+.4f} [{s['ci95'][0]:+.4f}, {s['ci95'][1]:+.4f}], n {s['n']}"
              if "slope_pct_per_um" in s else "-")
        eo = "; ".join("/".join(str(e) for e in r["cases"][n]["elastic_only_elements_per_layout"]) for n in names)
        out.append(f"| {r['nonlocal_length_mm']:g} | {_f(r['sigma0_mpa'])} | " + " | ".join(cells)
                   + f" | {sl} | {r['claim2_verdict']} | {r['matrix_elastic_only_elements']}; {eo} |")
    return "\n".join(out)


def _f(v, spec=".1f"):
    return "-" if v is None else format(v, spec)


if __name__ == "__main__":
    raise SystemExit(main())
