"""Where and how the DEM matrix bar starts to break, packing by packing, and what is special about the weak ones.

    PYTHONPATH=. python bench/dem_first_breaks.py run [--params FILE] [--seeds 0-7] [--cache DIR] [--label L]
    PYTHONPATH=. python bench/dem_first_breaks.py cache DIR [--hash PREFIX] [--packing stratified] [--label L]
    ... [--level coarse] [--first 5] [--out bench/dem_first_breaks.json]

``run`` makes the bends (``dtrs run matrix --solver dem --seed N``, the shipped parameters unless ``--params``;
each record kept in ``--cache`` so that a rerun resumes); ``cache`` reads bend records of the matrix bar left
in a run cache (a calibration's, or ``run``'s), one parameter set (``--hash``, a params_hash prefix) at a time.
For each packing it prints and writes (one row per packing, appended to the JSON file under ``--label``):

* TRS, peak force, pin travel at the peak;
* the first ``--first`` broken bonds in time: position in the undeformed bar (mm; midspan x = 15, supports at
  x = 2.5 and 27.5, tension face y = 0, loading pin on y = 6), where that is (tension face / under the loading
  pin / at a support / inside), failure mode, pin travel and force when it broke (fraction of the peak), the
  bond's geometry (disc radii and bond radius R = lambda min(r_A, r_B) over the mean radius) and the packing
  around it (porosity and coordination of the discs within 0.5 mm);
* the loosest 1 mm window of the packing where the nominal bending stress is at least half its peak (a void
  near the tension face acts as a notch);
* the packing's tension face under the middle third of the span (where M > 2/3 M_mid): its discs' porosity, its
  bonds' radii, the largest disc on it; and how the loading pin and the supports seat (how many surface discs
  lie within 1 / 5 um of the first one a pin touches).

Pin travel at a time t of the bend: v (t - t_ramp / 2) after the velocity ramp (dem.virtual.bend.BendProtocol:
v = 0.25 m/s, ramp 0.5 ms, no slow phase in the shipped protocol), v t^2 / (2 t_ramp) during it.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
import sys
from pathlib import Path

import numpy as np

MM = 1e-3
NEAR_MM = 0.5          # radius of the neighbourhood of a break (mm)


def travel_mm(t_s: float, protocol: dict) -> float:
    """Pin travel (mm) at time t of a bend with a linear velocity ramp (the protocol's velocity, ramp_s)."""
    v, tr = protocol["velocity_m_s"], protocol["ramp_s"]
    if protocol.get("slow_factor", 1.0) != 1.0:
        raise ValueError("travel_mm: a protocol with a slow phase (slow_factor != 1) is not supported here")
    return (v * t_s * t_s / (2.0 * tr) if t_s < tr else v * (t_s - 0.5 * tr)) / MM


def where(x_mm: float, y_mm: float, spec) -> str:
    """Which part of the bar a point of its undeformed shape is in (bands along the faces, mm)."""
    h = spec.height_mm
    if y_mm > h - 1.0 and abs(x_mm - 0.5 * spec.length_mm) < 2.0:
        return "under the loading pin"
    if y_mm < 1.0 and min(abs(x_mm - s) for s in spec.support_x_mm) < 2.0:
        return "at a support"
    if y_mm < 0.5:
        return "tension face"
    if y_mm < 1.5:
        return "0.5-1.5 mm above the tension face"
    if y_mm > h - 1.0:
        return "compression face"
    return "inside"


def _neighbourhood(model, p, rad_mm=NEAR_MM) -> dict:
    """Porosity (disc area of the discs whose centres lie within rad of p over that circle's area inside the
    bar: a coarse estimate, +-5 %) and coordination (bonds per disc) of the discs within rad of p (mm)."""
    x, r = model.x / MM, model.r / MM
    d = np.hypot(x[:, 0] - p[0], x[:, 1] - p[1])
    sel = np.nonzero(d < rad_mm)[0]
    # area of the circle inside the bar (y in [0, h]), by sampling
    g = np.linspace(-rad_mm, rad_mm, 201)
    gx, gy = np.meshgrid(g, g)
    inside = (gx**2 + gy**2 < rad_mm**2) & (p[1] + gy >= 0) & (p[1] + gy <= model.height / MM) \
        & (p[0] + gx >= 0) & (p[0] + gx <= model.width / MM)
    area = inside.mean() * (2 * rad_mm) ** 2
    sel_set = np.zeros(len(r), bool)
    sel_set[sel] = True
    nb = np.sum(sel_set[model.bi] & sel_set[model.bj])
    return {"porosity": float(1.0 - np.sum(np.pi * r[sel] ** 2) / area),
            "coordination": float(2 * nb / max(len(sel), 1)), "n_discs": int(len(sel))}


def _match_bonds(model):
    """Contact point of every bond in the undeformed bar (mm), as dem.virtual.common.broken_bond_table writes it."""
    x, r = model.x / MM, model.r / MM
    i, j = model.bi, model.bj
    return x[i] + (x[j] - x[i]) * (r[i] / (r[i] + r[j]))[:, None]


def _seating(model, centre_mm, rp_mm) -> dict:
    """How a pin seats on the bar: the surface gaps |x - c| - r - r_p of the discs nearest the pin (um, relative
    to the smallest), how many lie within 1 and 5 um of the first contact, and the first disc's radius."""
    x, r = model.x / MM, model.r / MM
    c = np.asarray(centre_mm, float)
    gap = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1]) - r - rp_mm
    order = np.argsort(gap)[:8]
    rel = (gap[order] - gap[order[0]]) * 1e3
    return {"gaps_um": [float(v) for v in rel], "within_1um": int(np.sum(rel <= 1.0)),
            "within_5um": int(np.sum(rel <= 5.0)),
            "first_disc_r_over_mean": float(r[order[0]] / (model.mean_radius / MM)),
            "first_disc_x_mm": float(x[order[0], 0])}


def _face(model, spec) -> dict:
    """The tension face under the middle third of the span: discs whose bottom lies within one mean radius of y = 0
    and |x - mid| < S / 6 (M > 2/3 M_mid); their porosity band and the radii of the bonds among them."""
    x, r = model.x / MM, model.r / MM
    rm = model.mean_radius / MM
    mid = 0.5 * spec.length_mm
    face = (x[:, 1] - r < rm) & (np.abs(x[:, 0] - mid) < spec.span_mm / 6.0)
    band = (np.abs(x[:, 0] - mid) < spec.span_mm / 6.0) & (x[:, 1] < 4 * rm)
    both = face[model.bi] & face[model.bj]
    rb = np.minimum(r[model.bi], r[model.bj])[both] / rm
    area = (spec.span_mm / 3.0) * 4 * rm
    return {"n_face_discs": int(face.sum()), "n_face_bonds": int(both.sum()),
            "face_bond_r_min_over_mean": float(rb.min()) if len(rb) else None,
            "face_bond_r_mean_over_mean": float(rb.mean()) if len(rb) else None,
            "face_disc_r_max_over_mean": float(r[face].max() / rm),
            "band_porosity_4rm": float(1.0 - np.sum(np.pi * r[band] ** 2) / area)}


def loosest_window(model, spec, side_mm: float = 1.0, min_stress: float = 0.5) -> dict:
    """The loosest square window (side 1 mm, centres on a 0.5 mm grid) where the nominal bending stress of the
    bar is at least ``min_stress`` of its peak (sigma / sigma_max = M(x) / M_mid * (1 - 2 y / h) at the window's
    centre, tension side): its porosity (disc area of the centres inside over the window), coordination,
    position and stress factor. A void there is a notch on the tension side."""
    x, r = model.x / MM, model.r / MM
    h = spec.height_mm
    mid = 0.5 * spec.length_mm
    deg = np.bincount(model.bi, minlength=len(r)) + np.bincount(model.bj, minlength=len(r))
    best = None
    for cx in np.arange(side_mm / 2, spec.length_mm - side_mm / 2 + 1e-9, 0.5):
        for cy in np.arange(side_mm / 2, h / 2 + 1e-9, 0.5):
            fac = max(0.0, 1.0 - abs(cx - mid) / (0.5 * spec.span_mm)) * (1.0 - 2.0 * cy / h)
            if fac < min_stress:
                continue
            s = (np.abs(x[:, 0] - cx) < side_mm / 2) & (np.abs(x[:, 1] - cy) < side_mm / 2)
            phi = 1.0 - np.sum(np.pi * r[s] ** 2) / side_mm**2
            if best is None or phi > best["porosity"]:
                best = {"porosity": float(phi), "coordination": float(deg[s].mean()), "x_mm": float(cx),
                        "y_mm": float(cy), "stress_factor": float(fac)}
    return best


def analyse(rec, n_first: int) -> dict:
    from cases import get_layout
    from dem.model import build_model
    layout = get_layout("matrix")
    spec = layout.specimen
    # the generator the record's level named (dem.packing.METHODS; records before the choice: poisson)
    packing = (rec.extra.get("model") or {}).get("packing", "poisson")
    model = build_model(layout, rec.resolution, rec.seed, packing=packing)
    cp = _match_bonds(model)
    rm = model.mean_radius / MM
    r = model.r / MM
    prot = rec.extra["protocol"]
    force = np.asarray(rec.force_n)
    defl = np.asarray(rec.deflection_mm)
    k = int(np.argmax(force))
    row = {"seed": rec.seed, "trs_mpa": rec.trs_mpa, "peak_force_n": rec.peak_force_n,
           "travel_at_peak_mm": float(defl[k]), "params_hash": rec.params_hash,
           "n_broken_bonds": rec.extra.get("n_broken_bonds"), "first_breaks": []}
    for b in sorted(rec.extra["broken_bonds"], key=lambda b: b["time_s"])[:n_first]:
        p = np.array([b["x_mm"], b["y_mm"]])
        m = int(np.argmin(np.hypot(*(cp - p).T)))
        ra, rb = r[model.bi[m]], r[model.bj[m]]
        tr = travel_mm(b["time_s"], prot)
        f_at = float(np.interp(tr, defl, force))           # the pin travel rises monotonically
        row["first_breaks"].append({
            "x_mm": b["x_mm"], "y_mm": b["y_mm"], "where": where(b["x_mm"], b["y_mm"], spec), "mode": b["mode"],
            "family": b["family"], "travel_mm": tr, "force_over_peak": f_at / rec.peak_force_n,
            "moment_over_midspan": max(0.0, 1.0 - abs(b["x_mm"] - 0.5 * spec.length_mm) / (0.5 * spec.span_mm)),
            "match_mm": float(np.hypot(*(cp[m] - p))), "r_a_over_mean": float(ra / rm), "r_b_over_mean": float(rb / rm),
            "bond_r_over_mean": float(min(ra, rb) / rm), "near": _neighbourhood(model, p)})
    pins = spec.pin_centres_mm()
    rp = spec.pin_radius_mm
    row["load_pin"] = _seating(model, pins["load"], rp)
    row["supports"] = {k_: _seating(model, pins[k_], rp) for k_ in ("support_left", "support_right")}
    row["tension_face_middle_third"] = _face(model, spec)
    row["packing"] = {"porosity": model.stats["porosity"], "coordination": model.stats["coordination"]}
    row["loosest_window_in_tension"] = loosest_window(model, spec)
    return row


def _spearman(a, b):
    from scipy.stats import spearmanr
    ok = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
    if len(ok) < 4:
        return None
    res = spearmanr([o[0] for o in ok], [o[1] for o in ok])
    return {"rho": float(res.statistic), "p": float(res.pvalue), "n": len(ok)}


def summarise(rows: list) -> dict:
    trs = [r["trs_mpa"] for r in rows]
    fb = [r["first_breaks"][0] if r["first_breaks"] else {} for r in rows]
    out = {"n": len(rows), "trs_mpa": trs}
    if len(trs) >= 2 and all(t is not None for t in trs):
        out["trs_mean_mpa"] = statistics.fmean(trs)
        out["trs_cv"] = statistics.stdev(trs) / out["trs_mean_mpa"]
    out["first_break_where"] = [f.get("where") for f in fb]
    out["first_break_mode"] = [f.get("mode") for f in fb]
    feats = {
        "first_break_travel_mm": [f.get("travel_mm") for f in fb],
        "first_break_force_over_peak": [f.get("force_over_peak") for f in fb],
        "first_break_moment_over_midspan": [f.get("moment_over_midspan") for f in fb],
        "first_break_bond_r_over_mean": [f.get("bond_r_over_mean") for f in fb],
        "first_break_near_porosity": [f.get("near", {}).get("porosity") for f in fb],
        "first_break_near_coordination": [f.get("near", {}).get("coordination") for f in fb],
        "face_bond_r_min_over_mean": [r["tension_face_middle_third"]["face_bond_r_min_over_mean"] for r in rows],
        "face_disc_r_max_over_mean": [r["tension_face_middle_third"]["face_disc_r_max_over_mean"] for r in rows],
        "face_band_porosity": [r["tension_face_middle_third"]["band_porosity_4rm"] for r in rows],
        "load_pin_within_5um": [r["load_pin"]["within_5um"] for r in rows],
        "packing_porosity": [r["packing"]["porosity"] for r in rows],
        "loosest_window_porosity": [r["loosest_window_in_tension"]["porosity"] for r in rows],
        "loosest_window_porosity_x_stress": [r["loosest_window_in_tension"]["porosity"]
                                             * r["loosest_window_in_tension"]["stress_factor"] for r in rows],
    }
    out["features"] = feats
    out["spearman_with_trs"] = {k: _spearman(v, trs) for k, v in feats.items()}
    return out


def _print(rows, summ):
    for r in rows:
        f = r["first_breaks"][0] if r["first_breaks"] else None
        line = f"seed {r['seed']}: TRS {r['trs_mpa']:7.1f} MPa, peak at {r['travel_at_peak_mm']:.2f} mm"
        if f:
            fo = f"{f['force_over_peak']:.2f}"
            line += (f"; first break ({f['x_mm']:.2f}, {f['y_mm']:.2f}) mm {f['where']}, {f['mode']}, at "
                     f"{f['travel_mm']:.2f} mm ({fo} of peak), M/M_mid {f['moment_over_midspan']:.2f}, bond R/r_mean "
                     f"{f['bond_r_over_mean']:.2f} (discs {f['r_a_over_mean']:.2f} / {f['r_b_over_mean']:.2f}), "
                     f"porosity near {f['near']['porosity']:.3f}, coordination {f['near']['coordination']:.2f}")
        print(line)
        print("    next: " + "; ".join(f"({b['x_mm']:.2f}, {b['y_mm']:.2f}) {b['where']} {b['mode']} "
                                      f"{b['travel_mm']:.2f} mm" for b in r["first_breaks"][1:]))
        lp = r["load_pin"]
        print(f"    load pin: {lp['within_1um']} / {lp['within_5um']} discs within 1 / 5 um of first contact; face "
              f"(middle third): bond R_min/r_mean {r['tension_face_middle_third']['face_bond_r_min_over_mean']:.2f}, "
              f"largest disc {r['tension_face_middle_third']['face_disc_r_max_over_mean']:.2f} r_mean, band porosity "
              f"{r['tension_face_middle_third']['band_porosity_4rm']:.3f}")
        lw = r["loosest_window_in_tension"]
        print(f"    loosest 1 mm window where sigma >= 0.5 sigma_max: porosity {lw['porosity']:.3f} (bar "
              f"{r['packing']['porosity']:.3f}), coordination {lw['coordination']:.2f}, at ({lw['x_mm']:.1f}, "
              f"{lw['y_mm']:.1f}) mm, sigma / sigma_max {lw['stress_factor']:.2f}")
    if "trs_cv" in summ:
        print(f"TRS mean {summ['trs_mean_mpa']:.1f} MPa, CV {100 * summ['trs_cv']:.1f} %")
    for k, v in summ["spearman_with_trs"].items():
        if v:
            print(f"  Spearman rho (TRS, {k}) = {v['rho']:+.2f} (p {v['p']:.2f}, n {v['n']})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    r = sub.add_parser("run")
    r.add_argument("--params", default=None)
    r.add_argument("--seeds", default="0-7", help="first-last packing seeds (default 0-7)")
    r.add_argument("--cache", default=None)
    c = sub.add_parser("cache")
    c.add_argument("dir")
    c.add_argument("--hash", default="", help="params_hash prefix of the set to read (default: the only one)")
    c.add_argument("--packing", choices=("shipped", "stratified"), default="shipped",
                   help="stratified: the records are bench/dem_stratified_bends.py's (its jittered start); records "
                        "of a level with a packing field are read on their own generator")
    for p_ in (r, c):
        p_.add_argument("--level", default="coarse")
        p_.add_argument("--first", type=int, default=5)
        p_.add_argument("--label", default=None)
        p_.add_argument("--out", default=str(Path(__file__).with_name("dem_first_breaks.json")))
    a = ap.parse_args(argv)
    from cases import ResultRecord, atomic_write_text, get_layout
    if a.mode == "run":
        from dem.api import run
        try:
            lo, hi = (int(s) for s in a.seeds.split("-"))
        except ValueError:
            ap.error(f"--seeds {a.seeds!r}: allowed FIRST-LAST, e.g. 0-7")
        recs = [run(get_layout("matrix"), test="bend", resolution=a.level, seed=sd, params=a.params, progress=False,
                    vtk=False, cache_dir=a.cache) for sd in range(lo, hi + 1)]
    else:
        label = get_layout("matrix").label
        recs = [ResultRecord.load(p) for p in sorted(Path(a.dir).glob("bend-*.json"))]
        recs = [x for x in recs if x.case == label and x.resolution == a.level and x.trs_mpa is not None
                and x.params_hash.startswith(a.hash)]
        hashes = sorted({x.params_hash for x in recs})
        if len(hashes) != 1:
            ap.error(f"{a.dir}: {len(hashes)} parameter sets with TRS records match --hash {a.hash!r}: "
                     f"{[h[:12] for h in hashes]}; name one")
        recs.sort(key=lambda x: x.seed)
    if getattr(a, "packing", "shipped") == "stratified":
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from dem import model as M
        from dem_packing_voids import stratified_packing
        M.pack_box_cached = lambda w, h, rm, q, sd, max_iter, **kw: stratified_packing(w, h, rm, q, sd, max_iter)
    rows = [analyse(x, a.first) for x in recs]
    summ = summarise(rows)
    _print(rows, summ)
    out = Path(a.out)
    doc = json.loads(out.read_text()) if out.exists() else {"study": __doc__.splitlines()[0], "sets": []}
    doc["sets"] = [s for s in doc["sets"] if s.get("label") != a.label or a.label is None]
    doc["sets"].append({"label": a.label, "level": a.level, "params_hash": rows[0]["params_hash"] if rows else None,
                        "command": " ".join(sys.argv),
                        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                        "summary": summ, "per_seed": rows})
    atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
