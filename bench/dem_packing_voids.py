"""Voids in the DEM packing of the matrix bar: the packing generator's own draw against a stratified start.

    PYTHONPATH=. python bench/dem_packing_voids.py [--level coarse] [--seeds 0-7] [--out bench/dem_packing_voids.json]

dem.packing draws the disc centres uniformly at random (a Poisson draw) and only removes overlaps: the
Poisson draw's empty regions stay loose, as clusters of discs that touch nothing (bond gap above 0.1 r_mean,
dem.model.BOND_GAP). bench/dem_first_breaks.py found the weakest coarse bars' first breaks in such a region on
the tension side. This measures, per seed, the loosest 1 mm window of the bar where the nominal bending stress
is at least half its peak (bench.dem_first_breaks.loosest_window), the discs with fewer than two bonds, and the
bar's porosity, for

* ``shipped``: the bar's packing as every run builds it (dem.packing.pack_box_cached);
* ``stratified``: the same number and radii of discs (the same draw of radii), centres one per cell of a
  jittered grid (uniform in each cell), then the same overlap removal (dem.packing._relax, the same tolerance
  and sweep limit). The first try of the remedy, kept here so that its rows reproduce;
* ``library``: dem.packing's ``"stratified"`` generator (stratified radii of exact total area, a jittered
  grid with the spare cells spread over the rows; the level's ``packing`` field selects it).

Writes one JSON document (rows per seed and method) and prints a table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def stratified_packing(width, height, mean_radius, radius_ratio, seed, max_iter):
    """dem.packing._pack_once's disc count and radii, centres on a jittered grid, the same relaxation."""
    from dem import packing as K
    rng = np.random.default_rng(seed)
    r_min = 2.0 * mean_radius / (1.0 + radius_ratio)
    r_max = r_min * radius_ratio
    mean_r2 = (r_max**3 - r_min**3) / (3.0 * (r_max - r_min))
    n = int(round(K.SOLID_FRACTION * width * height / (math.pi * mean_r2)))
    r = rng.uniform(r_min, r_max, n)
    ny = max(1, int(round(math.sqrt(n * height / width))))
    nx = int(math.ceil(n / ny))
    cells = rng.permutation(nx * ny)[:n]
    cx, cy = cells % nx, cells // nx
    x = np.column_stack(((cx + rng.uniform(0, 1, n)) * width / nx, (cy + rng.uniform(0, 1, n)) * height / ny))
    iters, worst = K._relax(x, r, width, height, 2.0 * r_max, max_iter, K.OVERLAP_TOL * r_min)
    if worst >= K.OVERLAP_TOL * r_min:
        raise RuntimeError(f"stratified packing seed {seed}: largest overlap {worst / r_min:.3g} r_min")
    return K.Packing(x=x, r=r, width=width, height=height, seed=seed, iterations=int(iters), max_overlap=float(worst))


def model_of(layout, level, seed, method):
    """dem.model.build_model with the shipped packing or the stratified one (patched in for this call)."""
    from dem import model as M
    if method == "shipped":
        return M.build_model(layout, level, seed)
    if method == "library":
        return M.build_model(layout, level, seed, packing="stratified")
    orig = M.pack_box_cached
    M.pack_box_cached = lambda w, h, rm, q, sd, max_iter, **kw: stratified_packing(w, h, rm, q, sd, max_iter)
    try:
        return M.build_model(layout, level, seed)
    finally:
        M.pack_box_cached = orig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--seeds", default="0-7")
    ap.add_argument("--methods", default="shipped,stratified")
    ap.add_argument("--out", default=str(Path(__file__).with_name("dem_packing_voids.json")))
    a = ap.parse_args(argv)
    lo, hi = (int(s) for s in a.seeds.split("-"))
    from cases import atomic_write_text, get_layout
    from dem_first_breaks import _face, loosest_window
    layout = get_layout("matrix")
    rows = []
    for method in a.methods.split(","):
        for sd in range(lo, hi + 1):
            m = model_of(layout, a.level, sd, method)
            deg = np.bincount(m.bi, minlength=len(m.r)) + np.bincount(m.bj, minlength=len(m.r))
            lw = loosest_window(m, layout.specimen)
            face = _face(m, layout.specimen)
            row = {"method": method, "seed": sd, "porosity": m.stats["porosity"],
                   "coordination": m.stats["coordination"], "discs_with_fewer_than_2_bonds": int(np.sum(deg < 2)),
                   "loosest_window_in_tension": lw, "face_band_porosity_4rm": face["band_porosity_4rm"],
                   "n_face_bonds_middle_third": face["n_face_bonds"]}
            rows.append(row)
            print(f"{method:10s} seed {sd}: porosity {row['porosity']:.3f}, coordination {row['coordination']:.2f}, "
                  f"{row['discs_with_fewer_than_2_bonds']} discs with < 2 bonds; loosest window in tension: "
                  f"porosity {lw['porosity']:.3f}, coordination {lw['coordination']:.2f} at ({lw['x_mm']:.1f}, "
                  f"{lw['y_mm']:.1f}) mm; face band porosity {row['face_band_porosity_4rm']:.3f}", flush=True)
    summary = {}
    for method in a.methods.split(","):
        v = [r["loosest_window_in_tension"]["porosity"] for r in rows if r["method"] == method]
        summary[method] = {"loosest_window_porosity_mean": statistics.fmean(v), "loosest_window_porosity_max": max(v)}
        print(f"{method}: loosest-window porosity mean {summary[method]['loosest_window_porosity_mean']:.3f}, "
              f"max {summary[method]['loosest_window_porosity_max']:.3f}")
    doc = {"study": __doc__.splitlines()[0], "level": a.level, "command": " ".join(sys.argv),
           "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "summary": summary,
           "rows": rows}
    atomic_write_text(Path(a.out), json.dumps(doc, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
