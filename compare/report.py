"""The series cross-check's report: ``agreement.json``, ``report.md``, a self-contained ``report.html`` (every
picture embedded as a PNG data URI, so it opens offline), the figures, and the console summary.

Figures (matplotlib, Agg; pyvista off screen for the damage fields):

- ``force_<series>.png``: force against loading-pin travel of both solvers, one panel per case (the case's
  own layout: FEM solid, each DEM packing dashed);
- ``dtrs_vs_ltotal.png``: D_TRS against L_total per solver with 95 % intervals, the paper's PFC2D values
  where it prints them (Tables 5-7) and the lab's (Table 5), at the case's L_total;
- ``cracks_<series>.png``: both solvers' crack paths over each case's layout;
- ``damage_<solver>.png``: each solver's damage field at the frame nearest its peak force, Table 5 case.

``write_results_md`` writes ``docs/results.md`` from the same data (:data:`RESULTS_COMMAND` regenerates it).
"""

from __future__ import annotations

import base64
import html
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cases import atomic_write_bytes, atomic_write_text

from .agreement import dtrs_slope_per_mm, kendall_tau
from .series import PAPER_SERIES, RANDOM_SERIES_SEEDS, SeriesResult, interval_dict, layout_of, render_layout
from .verdicts import CLAIMS, EFFECT_MARGIN_PCT, from_series, paper_inconsistencies, verdict_dict, verdicts

#: the one command that regenerates docs/results.md (named in that file)
RESULTS_COMMAND = ("PYTHONPATH=$PWD python -m compare.cli compare paper --resolution coarse --layout-seeds 3 "
                   "--packings 3 --out out/paper --results-md docs/results.md")
COLOURS = {"dem": "tab:red", "fem": "tab:blue", "paper": "k", "lab": "tab:green"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _f(v, spec=".1f"):
    return "-" if v is None else format(v, spec)


# ------------------------------------------------------------------ agreement.json
def series_agreement(res: SeriesResult, cdata: dict) -> dict:
    """Per series: each solver's D_TRS slope against L_total (with its standard error) and Kendall tau between
    the solvers and with the paper (over the case means, where both have them)."""
    out = {}
    for ser, names in res.plan.series.items():
        entry = {"cases": names, "dtrs_slope_per_mm": {}, "kendall_tau": {}}
        for s in res.solvers:
            xs, ys = [], []
            for n in names:
                for v in cdata[n].values(s):
                    xs.append(cdata[n].l_total_mm)
                    ys.append(v)
            sl = dtrs_slope_per_mm(xs, ys)
            entry["dtrs_slope_per_mm"][s] = None if sl is None else {"slope": sl.slope_per_mm, "stderr": sl.stderr,
                                                                     "n": sl.n}
        means = {s: [cdata[n].interval(s).mean if cdata[n].interval(s) else None for n in names]
                 for s in list(res.solvers) + ["paper"]}
        pairs = [(a, b) for i, a in enumerate(list(res.solvers)) for b in list(res.solvers)[i + 1:]]
        pairs += [(s, "paper") for s in res.solvers]
        for a, b in pairs:
            ok = [(x, y) for x, y in zip(means[a], means[b]) if x is not None and y is not None]
            k = kendall_tau([x for x, _ in ok], [y for _, y in ok]) if len(ok) >= 3 else None
            entry["kendall_tau"][f"{a}_vs_{b}"] = None if k is None else {"tau": k.tau, "p_value": k.p_value, "n": k.n}
        out[ser] = entry
    return out


def agreement_dict(res: SeriesResult) -> dict:
    cdata = from_series(res)
    cases = {}
    for name, cr in res.cases.items():
        c = cr.case
        cases[name] = {
            "series": c.series, "members": c.members, "layout_seeds": c.layout_seeds, "random": c.random,
            "count": c.count, "concentration_pct": c.concentration_pct, "l_total_mm": c.l_total_mm,
            "l_total_circle_mm": c.l_total_circle_mm, "mean_size_um": c.mean_size_um, "n_rows": c.n_rows,
            "solvers": {s: {"trs_mpa": interval_dict(sc.trs), "dtrs_pct": interval_dict(sc.d_trs),
                            "stiffness_n_per_mm": sc.stiffness_n_per_mm, "sigma0_mpa": sc.sigma0_mpa,
                            "sigma0_std_mpa": sc.sigma0_std_mpa, "per_layout": sc.per_layout, "failed": sc.failed}
                        for s, sc in cr.solvers.items()},
            "stiffness_ratio": cr.stiffness_ratio, "crack_path_mean_mm": cr.crack_path_mean_mm,
            "crack_path_hausdorff_mm": cr.crack_path_hausdorff_mm, "debonded_jaccard": cr.debonded_jaccard,
            "paper": cr.paper,
        }
    from .store import code_hash

    counts = {k: sum(1 for it in res.items if it.status == k) for k in ("done", "reused", "failed", "missing")}
    return {
        "resolution": res.resolution, "solvers": list(res.solvers), "layout_seeds": res.plan.layout_seeds,
        "code_hash": {s: code_hash(s, "bend") for s in res.solvers},
        "packings": res.plan.packings, "wall_s": res.wall_s, "runs": counts,
        "stiffness_definition": "load_pin_travel; stiffness_ratio = K_dem / K_fem",
        "dtrs_definition": "(sigma0 - sigma) / sigma0 * 100 %, sigma0 each solver's own matrix bar; intervals 95 % "
                           "(Student t) over layout means, else packings; 'point' = one deterministic run",
        "l_total_definition": "hexagon perimeters 2 sqrt(3) d (l_total_circle_mm: N pi d, the paper's convention)",
        "matrix": {s: interval_dict(iv) for s, iv in res.matrix.items()},
        "failures": [{"solver": it.solver, "layout": it.member, "seed": it.seed, "error": it.error}
                     for it in res.items if it.status == "failed"],
        "missing": [{"solver": it.solver, "layout": it.member, "seed": it.seed}
                    for it in res.items if it.status == "missing"],
        "cases": cases,
        "series": series_agreement(res, cdata),
        "verdicts": [verdict_dict(v) for v in verdicts(cdata, res.plan.series, res.solvers)],
        "effect_margin_pct": EFFECT_MARGIN_PCT,
        "paper_inconsistencies": paper_inconsistencies(),
    }


# ------------------------------------------------------------------ figures
def _series_groups(res: SeriesResult) -> dict[str, list[str]]:
    groups = {s: list(n) for s, n in res.plan.series.items()}
    rest = [n for n in res.cases if not any(n in v for v in groups.values())]
    if rest:
        groups["other"] = rest
    return groups


def _runs_of(res: SeriesResult, solver: str, member: str):
    h = layout_of(member).content_hash()
    return sorted(((sd, rec) for (s, m, sd), rec in res.records.items() if s == solver and rec.layout_hash == h),
                  key=lambda t: t[0])


def plot_forces(res: SeriesResult, names: list[str], path: Path) -> Path:
    plt = _plt()
    n = len(names)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, name in zip(axes.ravel(), names):
        member = res.cases[name].case.members[0]
        for s in res.solvers:
            for k, (sd, rec) in enumerate(_runs_of(res, s, member)):
                if rec.force_n:
                    ax.plot(rec.deflection_mm, rec.force_n, color=COLOURS.get(s), lw=1.1,
                            ls="-" if s == "fem" else ("--", ":", "-.")[k % 3],
                            label=f"{s}" + (f" packing {sd}" if s == "dem" else "")
                            + f" ({_f(rec.trs_mpa, '.0f')} MPa)")
        ax.set_title(member if member == name else f"{name}: {member}", fontsize=8)
        ax.set_xlabel("loading-pin travel (mm)", fontsize=8)
        ax.set_ylabel("force (N)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
        else:
            ax.text(0.5, 0.5, "not run", transform=ax.transAxes, ha="center")
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_dtrs_vs_ltotal(res: SeriesResult, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    offset = {"dem": -1.2, "fem": 1.2}
    marker_of = {ser: m for ser, m in zip(list(PAPER_SERIES) + ["other"], "osD^vPX")}
    groups = _series_groups(res)
    for ser, names in groups.items():
        for s in res.solvers:
            known = {True: ([], [], [], []), False: ([], [], [], [])}   # spread measured (or a point) / not
            for n in names:
                iv = res.cases[n].solvers[s].d_trs
                if iv is None:
                    continue
                xs, ys, lo, hi = known[iv.lo is not None]
                xs.append(res.cases[n].case.l_total_mm + offset.get(s, 0.0))
                ys.append(iv.mean)
                lo.append(iv.mean - (iv.lo if iv.lo is not None else iv.mean))
                hi.append((iv.hi if iv.hi is not None else iv.mean) - iv.mean)
            for measured, (xs, ys, lo, hi) in known.items():
                if xs:
                    ax.errorbar(xs, ys, yerr=[lo, hi], fmt=marker_of.get(ser, "o"), color=COLOURS.get(s), ms=5,
                                capsize=3, lw=1, mfc=None if measured else "none",
                                label=f"{s}: {ser}" + ("" if measured else " (one layout: spread not measured)"))
    px, py, lx, ly = [], [], [], []
    for n, cr in res.cases.items():
        if "pfc2d_d_trs_pct" in cr.paper:
            px.append(cr.case.l_total_mm)
            py.append(cr.paper["pfc2d_d_trs_pct"])
        if "lab_d_trs_pct" in cr.paper:
            lx.append(cr.case.l_total_mm)
            ly.append(cr.paper["lab_d_trs_pct"])
    if px:
        ax.plot(px, py, "kx", ms=8, mew=1.5, label="paper PFC2D (Tables 5-7)")
    if lx:
        ax.plot(lx, ly, "*", color=COLOURS["lab"], ms=12, label="lab (Table 5)")
    ax.set_xlabel("L_total (mm, hexagon perimeters)")
    ax.set_ylabel("D_TRS (%)")
    ax.set_title(f"D_TRS against L_total, {res.resolution}; bars: 95 % intervals; open: spread not measured",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_cracks(res: SeriesResult, names: list[str], path: Path) -> Path:
    from cases.plot import plot_layout

    plt = _plt()
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.4 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        member = res.cases[name].case.members[0]
        plot_layout(layout_of(member), ax=ax)
        for s in res.solvers:
            for k, (sd, rec) in enumerate(_runs_of(res, s, member)):
                if rec.crack_path_mm:
                    p = np.asarray(rec.crack_path_mm)
                    ax.plot(p[:, 0], p[:, 1], color=COLOURS.get(s), lw=1.8,
                            ls="-" if s == "fem" else ("--", ":", "-.")[k % 3],
                            label=f"{s} crack" + (f" (packing {sd})" if s == "dem" else ""))
        ax.set_title(member if member == name else f"{name}: {member}", fontsize=8)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _pvd_frames(pvd: Path) -> list[tuple[float, Path]]:
    root = ET.parse(pvd).getroot()
    return [(float(d.get("timestep")), pvd.parent / d.get("file")) for d in root.iter("DataSet")]


def render_damage(folder: str | Path, solver: str, rec, path: Path) -> Path | None:
    """Off-screen pyvista picture of a run's damage field at the frame nearest its peak force: the FEM's
    matrix damage (cells), the DEM's share of broken bonds per disc. None when the run wrote no VTK."""
    folder = Path(folder)
    if not rec.force_n:
        return None
    ipk = int(np.argmax(rec.force_n))
    if solver == "fem":
        pvd = folder / "fem.pvd"
        if not pvd.is_file():
            return None
        frames = _pvd_frames(pvd)
        t_peak = rec.deflection_mm[ipk]          # the FEM's frames are timed by pin travel (mm)
    else:
        pvd = folder / "dem_bend_particles.pvd"
        if not pvd.is_file():
            return None
        frames = _pvd_frames(pvd)
        # the DEM's frames are timed in seconds; its force is recorded every record_every steps, so the
        # peak's time is the last frame's time times (peak index + 1) / number of records
        t_peak = frames[-1][0] * (ipk + 1) / len(rec.force_n)
    t, file = min(frames, key=lambda f: abs(f[0] - t_peak))
    import pyvista as pv

    pv.OFF_SCREEN = True
    mesh = pv.read(file)
    pl = pv.Plotter(off_screen=True, window_size=(1600, 480))
    # the colour scale runs to the frame's largest damage (at the peak it is local and often far below 1)
    top = float(np.max(mesh["damage"])) if mesh["damage"].size else 0.0
    clim = (0.0, max(top, 1e-6))
    if solver == "fem":
        pl.add_mesh(mesh, scalars="damage", cmap="hot_r", clim=clim, show_edges=False,
                    scalar_bar_args={"title": f"FEM matrix damage (max {top:.2g})", "position_x": 0.05,
                                     "width": 0.4})
        if "grain" in mesh.cell_data and np.any(mesh["grain"] >= 0):
            grains = mesh.threshold(-0.5, scalars="grain")   # the diamonds (grain index >= 0), drawn over
            pl.add_mesh(grains, color="#4a6fa5", show_edges=False)
        if "interface_damage" in mesh.point_data and np.any(mesh["interface_damage"] > 0):
            # the cohesive interfaces' damage at their nodes (before the peak the diamonds debond first)
            hit = mesh["interface_damage"] > 0
            itf = pv.PolyData(mesh.points[hit])
            itf["interface damage"] = mesh["interface_damage"][hit]
            pl.add_mesh(itf, scalars="interface damage", cmap="cool", clim=(0, 1), point_size=4,
                        render_points_as_spheres=True,
                        scalar_bar_args={"title": "interface damage", "position_x": 0.55, "width": 0.4})
    else:
        pl.add_mesh(mesh, scalars="damage", cmap="hot_r", clim=clim, point_size=3,
                    render_points_as_spheres=True, scalar_bar_args={"title": f"DEM broken-bond share (max {top:.2g})"})
    pl.view_xy()
    pl.camera.zoom(2.2)
    pl.add_text(f"{solver} {rec.case}: frame at {t:.4g} {'mm' if solver == 'fem' else 's'} (peak)", font_size=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    pl.screenshot(str(path))
    pl.close()
    return path


def make_figures(res: SeriesResult, fig_dir: Path) -> dict[str, Path]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = {}
    figs["dtrs_vs_ltotal"] = plot_dtrs_vs_ltotal(res, fig_dir / "dtrs_vs_ltotal.png")
    for ser, names in _series_groups(res).items():
        figs[f"force_{ser}"] = plot_forces(res, names, fig_dir / f"force_{ser}.png")
        figs[f"cracks_{ser}"] = plot_cracks(res, names, fig_dir / f"cracks_{ser}.png")
    member = render_layout(res.plan)
    if member is not None:
        for s in res.solvers:
            runs = _runs_of(res, s, member)
            if not runs:
                continue
            sd, rec = runs[0]
            folder = next((res.folders[k] for k in res.folders if k[0] == s and k[2] == sd
                           and res.records[k].layout_hash == rec.layout_hash), None)
            p = render_damage(folder, s, rec, fig_dir / f"damage_{s}.png") if folder else None
            if p is not None:
                figs[f"damage_{s}"] = p
    return figs


# ------------------------------------------------------------------ text
def _iv_text(iv: dict | None) -> str:
    if iv is None:
        return "-"
    if iv["lo"] is None:
        return f"{iv['mean']:.1f} (1 run)"
    if iv["basis"] == "point":
        return f"{iv['mean']:.1f}"
    return f"{iv['mean']:.1f} [{iv['lo']:.1f}, {iv['hi']:.1f}]"


def summary_table(agr: dict) -> str:
    """The console summary: D_TRS per case and solver with intervals, the paper beside."""
    sv = agr["solvers"]
    head = (f"{'case':38s} {'L_tot':>6s} " + " ".join(f"{s + ' D_TRS %':>22s}" for s in sv)
            + f" {'PFC2D':>6s} {'K d/f':>6s}")
    lines = [head, "-" * len(head)]
    for name, c in agr["cases"].items():
        lines.append(f"{name[:38]:38s} {c['l_total_mm']:6.0f} "
                     + " ".join(f"{_iv_text(c['solvers'][s]['dtrs_pct']):>22s}" for s in sv)
                     + f" {_f(c['paper'].get('pfc2d_d_trs_pct')):>6s} {_f(c['stiffness_ratio'], '.2f'):>6s}")
    lines.append("")
    for v in agr["verdicts"]:
        lines.append(f"claim {v['claim']} [{v['solver']}] {v['verdict']:12s} {v['reason']}"
                     + (f"; D3/D4 reading: {v['reading']}" if v.get("reading") else ""))
    r = agr["runs"]
    lines.append(f"\nruns: {r['done']} computed, {r['reused']} reused, {r['failed']} failed, "
                 f"{r.get('missing', 0)} not run (not in the store); "
                 f"wall {_f(agr['wall_s'], '.0f')} s")
    return "\n".join(lines)


def _md_cell(text: str) -> str:
    """Text for a markdown table cell: its ``|`` escaped (the HTML page escapes the rest)."""
    return text.replace("|", "\\|")


def _solver_label(s: str) -> str:
    return "paper (PFC2D as printed)" if s == "paper" else s


def _layouts_run(c: dict) -> str:
    """'n of m': the case's layouts with a D_TRS from some solver, of the layouts its plan holds."""
    done = sum(1 for k in range(len(c["members"]))
               if any(sc["per_layout"][k]["d_trs_pct"] is not None for sc in c["solvers"].values()))
    return str(done) if done == len(c["members"]) else f"{done} of {len(c['members'])}"


def _md_tables(agr: dict) -> list[str]:
    sv = agr["solvers"]
    both = "dem" in sv and "fem" in sv    # the DEM/FEM agreement columns need both solvers
    out = ["| case | series | grains | L_total mm | layouts | " + " | ".join(f"{s} TRS MPa | {s} D_TRS %" for s in sv)
           + " | PFC2D D_TRS % | lab D_TRS % |" + (" K dem/fem | crack apart mm | Jaccard |" if both else ""),
           "|---|---|---|---|---|" + "---|---|" * len(sv) + "---|---|" + ("---|---|---|" if both else "")]
    for name, c in agr["cases"].items():
        cells = []
        for s in sv:
            cells += [_iv_text(c["solvers"][s]["trs_mpa"]), _iv_text(c["solvers"][s]["dtrs_pct"])]
        out.append(f"| {name} | {', '.join(c['series']) or '-'} | {c['count']} | {c['l_total_mm']:.0f} | "
                   f"{_layouts_run(c)} | " + " | ".join(cells)
                   + f" | {_f(c['paper'].get('pfc2d_d_trs_pct'))} | {_f(c['paper'].get('lab_d_trs_pct'))} |"
                   + (f" {_f(c['stiffness_ratio'], '.2f')} | {_f(c['crack_path_mean_mm'], '.2f')} | "
                      f"{_f(c['debonded_jaccard'], '.2f')} |" if both else ""))
    out += ["", "Matrix bar (sigma0): " + "; ".join(f"{s} {_iv_text(iv)} MPa" for s, iv in agr["matrix"].items()), ""]
    out += ["| series | " + " | ".join(f"{s} D_TRS slope against L_total, %/mm (se)" for s in sv)
            + " | Kendall tau (case means) |",
            "|---|" + "---|" * len(sv) + "---|"]
    for ser, e in agr["series"].items():
        sl = [("-" if e["dtrs_slope_per_mm"][s] is None else
               f"{e['dtrs_slope_per_mm'][s]['slope']:+.3f} ({e['dtrs_slope_per_mm'][s]['stderr']:.3f})") for s in sv]
        taus = ", ".join(f"{k.replace('_vs_', ' vs ')} {v['tau']:+.2f} (p {v['p_value']:.2f})"
                         for k, v in e["kendall_tau"].items() if v is not None) or "-"
        out.append(f"| {ser} | " + " | ".join(sl) + f" | {taus} |")
    out += ["", "| claim | solver | verdict | numbers |", "|---|---|---|---|"]
    for v in agr["verdicts"]:
        out.append(f"| {v['claim']}. {v['claim_text']} | {_solver_label(v['solver'])} | **{v['verdict']}** | "
                   + _md_cell(v["reason"] + (f"; D3/D4: {v['reading']}" if v.get("reading") else "")) + " |")
    return out


def report_md(agr: dict, figs: dict[str, Path], base: Path) -> str:
    r = agr["runs"]
    lines = [f"# D_TRS series cross-check ({agr['resolution']})", "",
             f"Solvers {', '.join(agr['solvers'])}; {agr['layout_seeds']} layout seeds per random case"
             + (f"; the DEM on {agr['packings']} packings" if "dem" in agr["solvers"] else "")
             + f". Runs: {r['done']} computed, {r['reused']} reused from the store, {r['failed']} failed, "
             f"{r.get('missing', 0)} not run (not in the store).", "",
             f"D_TRS: {agr['dtrs_definition']}. L_total: {agr['l_total_definition']}. Verdict rules: "
             f"compare/verdicts.py (effect margin {agr['effect_margin_pct']} %).", ""]
    lines += _md_tables(agr)
    if agr["failures"]:
        lines += ["", "Failed runs:", ""] + [f"- {f['solver']} {f['layout']} seed {f['seed']}: {f['error']}"
                                            for f in agr["failures"]]
    lines += _md_closing(agr, {k: Path(p).relative_to(base).as_posix() if Path(p).is_relative_to(base) else str(p)
                               for k, p in figs.items()})
    return "\n".join(lines) + "\n"


def _md_closing(agr: dict, links: dict[str, str]) -> list[str]:
    """The closing sections of a markdown report: the paper's inconsistencies, then the figures (name -> link)."""
    lines = ["", "## The paper's inconsistencies", ""]
    for i in agr["paper_inconsistencies"]:
        lines.append(f"- **{i['id']}**: {i['about']}" + "".join(
            f"; reading *{k}* ({r_['says']}): " + " / ".join(r_["where"]) for k, r_ in i["readings"].items()))
    lines += ["", "## Figures", ""]
    for k, link in links.items():
        lines += [f"{figure_caption(k)}", "", f"![{k}]({link})", ""]
    return lines


def figure_caption(key: str) -> str:
    """One line under a figure's name: what it shows (the keys of :func:`make_figures`)."""
    kind, _, what = key.partition("_")
    if key == "dtrs_vs_ltotal":
        return ("D_TRS against L_total per solver with 95 % intervals (open marks: one layout, spread not "
                "measured), the paper's PFC2D values where it prints them (Tables 5-7) and the lab's (Table 5).")
    if kind == "force":
        return f"Force against loading-pin travel, series {what}: each case's own layout (FEM solid, DEM dashed)."
    if kind == "cracks":
        return f"Crack paths over each case's own layout, series {what}."
    if kind == "damage":
        return f"The {what.upper()}'s damage field at the frame nearest its peak force, the Table 5 segment."
    return key


def _inline_md(text: str) -> str:
    text = html.escape(text, quote=False)
    return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", text)


def report_html(agr: dict, figs: dict[str, Path]) -> str:
    """A self-contained page: tables from the markdown, every figure as a PNG data URI."""
    body = []
    in_table = False
    for line in report_md(agr, {}, Path(".")).splitlines():
        if line.startswith("|"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
            if all(set(c) <= set("-") for c in cells):
                continue
            if not in_table:
                body.append("<table>")
                in_table = True
                body.append("<tr>" + "".join(f"<th>{_inline_md(c)}</th>" for c in cells) + "</tr>")
            else:
                body.append("<tr>" + "".join(f"<td>{_inline_md(c)}</td>" for c in cells) + "</tr>")
            continue
        if in_table:
            body.append("</table>")
            in_table = False
        if line.startswith("# "):
            body.append(f"<h1>{_inline_md(line[2:])}</h1>")
        elif line.startswith("## "):
            if line[3:] == "Figures":
                continue
            body.append(f"<h2>{_inline_md(line[3:])}</h2>")
        elif line.startswith("- "):
            body.append(f"<p>&bull; {_inline_md(line[2:])}</p>")
        elif line.strip():
            body.append(f"<p>{_inline_md(line)}</p>")
    if in_table:
        body.append("</table>")
    body.append("<h2>Figures</h2>")
    for k, p in figs.items():
        data = base64.b64encode(Path(p).read_bytes()).decode()
        body.append(f"<figure><img alt='{k}' src='data:image/png;base64,{data}'/><figcaption>{k}</figcaption></figure>")
    style = ("body{font-family:sans-serif;max-width:1400px;margin:1em auto;font-size:13px}"
             "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px}"
             "th{background:#eee}img{max-width:100%}")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>dtrs series cross-check</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def write_report(res: SeriesResult, out: str | Path) -> dict[str, Path]:
    """agreement.json, report.md, report.html and the figures under ``out``; returns their paths."""
    out = Path(out)
    agr = agreement_dict(res)
    figs = make_figures(res, out / "figures")
    paths = {"agreement": atomic_write_text(out / "agreement.json", json.dumps(agr, indent=1, default=float)),
             "md": atomic_write_text(out / "report.md", report_md(agr, figs, out)),
             "html": atomic_write_bytes(out / "report.html", report_html(agr, figs).encode())}
    paths.update(figs)
    return paths


# ------------------------------------------------------------------ docs/results.md
def write_results_md(agr: dict, figs: dict[str, Path], path: str | Path, out: str | Path,
                     command: str = RESULTS_COMMAND) -> Path:
    """docs/results.md from one series run: what ran, the tables, the verdicts, the figures (copied next to
    it under results/), and what has not run."""
    import shutil

    path = Path(path)
    fig_dir = path.parent / "results"
    fig_dir.mkdir(parents=True, exist_ok=True)
    local = {}
    for k, p in figs.items():
        dst = fig_dir / Path(p).name
        shutil.copyfile(p, dst)
        local[k] = dst
    r = agr["runs"]
    ran = {s: sum(1 for c in agr["cases"].values() if c["solvers"][s]["dtrs_pct"] is not None)
           for s in agr["solvers"]}
    missing = [s for s in ("dem", "fem") if s not in agr["solvers"]]
    lines = ["# Results: the paper's series in both solvers", "",
             "Generated; do not edit by hand. Regenerate from the repository root with the command below: it reuses "
             "the result store under its `--out` tree and runs what the store lacks for the current code (add "
             "`--stored-only` to report the store as it stands without running anything).", "",
             f"    {command}",
             "", "Made by the solvers' code of hash " + ", ".join(f"{s} `{h}`" for s, h in agr["code_hash"].items())
             + " (compare.store.code_hash; a change of the solver's sources changes it and the command recomputes).",
             "", "## What this file holds", "",
             f"Resolution {agr['resolution']}; solvers {', '.join(agr['solvers'])}; {agr['layout_seeds']} layout "
             f"seeds per random case (the random series: {RANDOM_SERIES_SEEDS} or more)"
             + (f"; DEM packings {agr['packings']}" if "dem" in agr["solvers"] else "")
             + f". {r['done'] + r['reused']} runs finished, "
             f"{r['failed']} failed, {r.get('missing', 0)} not run. Cases with a D_TRS: "
             + ", ".join(f"{s} {n} of {len(agr['cases'])}" for s, n in ran.items()) + ".", ""]
    if missing:
        lines.append(f"- **The {' and the '.join(m.upper() for m in missing)} did not run for this file** (made "
                     f"with `--solver {' --solver '.join(agr['solvers'])}`): every verdict below is the "
                     f"{' and the '.join(s.upper() for s in agr['solvers'])}'s alone, and the DEM/FEM agreement "
                     "(stiffness ratio, crack "
                     "paths, debonded-grain Jaccard) is not measured. The DEM's series wait on its packing spread "
                     "(docs/validation-dem.md): one packing is one draw, and the spread between packings is still "
                     "larger than the D_TRS differences the claims turn on.")
    if agr.get("missing"):
        per = {}
        for m in agr["missing"]:
            per.setdefault(m["solver"], []).append(m["layout"] + (f" (packing {m['seed']})" if m["solver"] == "dem"
                                                                 else ""))
        for s_, lays in per.items():
            lines.append(f"- {s_}: {len(lays)} of the plan's runs are not in the store yet (this file was written "
                         f"with --stored-only), so the cases they belong to rest on fewer layouts (each "
                         f"interval's n in agreement.json): " + ", ".join(lays) + ".")
    if agr["failures"]:
        lines.append("- failed runs (listed, never filled in): " + "; ".join(
            f"{f['solver']} {f['layout']} seed {f['seed']}: {f['error']}" for f in agr["failures"]) + ".")
    if agr["resolution"] == "coarse":
        lines.append("- Resolution default: not in this file (coarse only).")
    lines += ["- The paper prints PFC2D D_TRS only in Tables 5-7 (the Table 5 segment, S1-S4, D1-D4: the PFC2D "
              "column); for the concentration, size and rows series it plots them (Figs. 7, 8, 12) and states a "
              "direction, which claims 1, 2 and 5 test. The lab's D_TRS is the Table 5 segment's alone.",
              f"- D_TRS: {agr['dtrs_definition']}.",
              f"- L_total: {agr['l_total_definition']}; the paper's 77 / 154 / 231 / 308 mm (Sec. 4.1) are N pi d.",
              "- Whether the FEM's size trend follows the grains or its nonlocal averaging length: "
              "docs/validation-fem.md, section \"The size trend against the nonlocal length\" "
              "(bench/fem_nonlocal_size.py)."]
    lines += ["", "## Verdicts, solver by solver", ""]
    by_claim = {}
    for v in agr["verdicts"]:
        by_claim.setdefault(v["claim"], {})[v["solver"]] = v
    for k in sorted(by_claim):
        vs = by_claim[k]
        got = {s: vs[s]["verdict"] for s in agr["solvers"] if s in vs}
        real = {s: g for s, g in got.items() if g != "not run"}
        agree = "" if len(real) < 2 else " (the solvers agree)" if len(set(real.values())) == 1 else \
            " (the solvers differ)"
        lines.append(f"- **Claim {k}**, {CLAIMS[k]}: " + "; ".join(f"{s} **{g}**" for s, g in got.items()) + agree
                     + "".join(f"; {_solver_label(s)} {vs[s]['verdict'] if s not in got else ''}: {vs[s]['reason']}"
                               .replace("  :", ":").replace(" :", ":")
                               + (f" [D3/D4 reading: {vs[s]['reading']}]" if vs[s].get('reading') else "")
                               for s in vs))
    both = [c for c in agr["cases"].values() if c["stiffness_ratio"] is not None]
    if both:
        import statistics

        apart = [c["crack_path_mean_mm"] for c in both if c["crack_path_mean_mm"] is not None]
        lines += ["", f"Stiffness K_dem / K_fem over {len(both)} cases: median "
                      f"{statistics.median(c['stiffness_ratio'] for c in both):.2f}"
                  + (f"; crack paths apart (mean distance) median {statistics.median(apart):.2f} mm."
                     if apart else ".")]
    lines += ["", "## Per case, per series, per claim", ""] + _md_tables(agr)
    lines += _md_closing(agr, {k: f"results/{p.name}" for k, p in local.items()})
    return atomic_write_text(path, "\n".join(lines) + "\n")
