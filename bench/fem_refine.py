"""FEM refinement study: bend cases at several resolution levels (or interface refinements) with one
parameter file; each finished run is kept (``--store DIR/<case>-<level>.json``, a ResultRecord), so a
killed study resumes where it stopped, and the table is written as JSON.

    PYTHONPATH=$PWD python bench/fem_refine.py --case verify-30-40-c50 --case conc-50 \
        --level coarse --level default --level fine --store out/fem-refine --out bench/fem_refine.json

A level is a resolution name (``coarse``, ``default``, ``fine``) or ``NAME+eK``: that level with K
segments on every hexagon edge (instead of its interface element length), everything else unchanged.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path


def level_sizes(level: str):
    from fem.mesh import RESOLUTIONS, check_resolution

    base, _, edge = level.partition("+e")
    if base not in RESOLUTIONS:
        raise SystemExit(f"--level {level!r}: allowed {list(RESOLUTIONS)} or NAME+eK")
    sizes = check_resolution(base)
    if edge:
        sizes["grain_edge_segments"] = int(edge)
        sizes["h_interface_mm"] = float("inf")     # K segments on every edge, whatever its length
    return base, sizes


def run_one(case: str, level: str, params=None) -> dict:
    from cases import get_layout
    from fem import api
    from fem.bend import run_bend
    from fem.params import load

    base, sizes = level_sizes(level)
    if "+e" not in level:
        rec = api.run(case, test="bend", resolution=base, params=params, progress=False, vtk=False)
        return rec.to_dict()
    # interface-only refinement: the bend driver on a custom size dict, the record made by api's builder
    from fem.record import DebondOrder, _run_bend_record

    p, _ = load(params)
    t0 = time.perf_counter()
    order = DebondOrder()
    res = run_bend(get_layout(case), p, sizes, on_step=order)
    res.debond_order, res.onset_index = order.events, order.onset_index
    rec = _run_bend_record(get_layout(case), p, res, base)
    rec.wall_s = time.perf_counter() - t0
    return rec.to_dict()


def row(case: str, level: str, rec: dict) -> dict:
    ex = rec.get("extra", {})
    return {"case": case, "level": level, "trs_mpa": rec["trs_mpa"], "peak_force_n": rec["peak_force_n"],
            "stiffness_n_per_mm": rec["stiffness_n_per_mm"], "stiffness_window": rec.get("stiffness_window"),
            "stiffness_10_40_pct_n_per_mm": ex.get("stiffness_10_40_pct_n_per_mm"),
            "debonded_grains": rec["debonded_grains"], "n_debonded": len(rec["debonded_grains"]),
            "debond_order": ex.get("debond_order"),
            "dofs": 2 * ex.get("mesh", {}).get("nodes", 0), "interface_elements": ex.get("mesh", {}).get(
                "interface_elements"), "steps": ex.get("steps"), "factorizations": ex.get("factorizations"),
            "termination": ex.get("termination"), "wall_s": rec.get("wall_s")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", required=True)
    ap.add_argument("--level", action="append", required=True)
    ap.add_argument("--params", default=None)
    ap.add_argument("--store", default="out/fem-refine")
    ap.add_argument("--out", default="bench/fem_refine.json")
    a = ap.parse_args(argv)
    store = Path(a.store)
    store.mkdir(parents=True, exist_ok=True)
    from cases.result import atomic_write_text

    out = Path(a.out)
    table = json.loads(out.read_text()) if out.is_file() else {"rows": []}
    for case in a.case:
        for level in a.level:
            path = store / f"{case}-{level}.json"
            if path.is_file():
                rec = json.loads(path.read_text())
            else:
                load0 = os.getloadavg()[0]
                rec = run_one(case, level, a.params)
                rec.setdefault("extra", {})["load_before"] = load0
                atomic_write_text(path, json.dumps(rec, indent=1))
            r = row(case, level, rec)
            print(json.dumps({k: r[k] for k in ("case", "level", "trs_mpa", "stiffness_n_per_mm", "n_debonded",
                                                "dofs", "steps", "wall_s")}), flush=True)
            table["rows"] = [x for x in table["rows"] if (x["case"], x["level"]) != (case, level)] + [r]
            table["commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                             cwd=Path(__file__).parent).stdout.strip()
            table["machine"] = platform.node()
            atomic_write_text(out, json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
