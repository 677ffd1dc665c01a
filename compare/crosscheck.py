"""The cross-check of one case: both solvers, the matrix-only bar for
sigma0, the paper's lab and PFC2D numbers beside ours.

    D_TRS = (sigma0 - sigma) / sigma0 * 100 %

with sigma0 the TRS each solver gives for the matrix-only bar (so each
model's D_TRS is relative to its own matrix, as the paper's is to its
1046 MPa). The four runs go through :func:`compare.sweep.sweep`, so they
are written atomically and a rerun reuses them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cases import ResultRecord, atomic_write_text, get_layout
from cases.measured import lookup, paper_lab, paper_pfc2d

from .agreement import d_trs_pct, debond_jaccard, path_distance, relative_difference, stiffness_difference
from .solvers import solver_api
from .sweep import case_dir_name, sweep


@dataclass
class SolverSummary:
    solver: str
    trs_mpa: float | None
    sigma0_mpa: float | None
    d_trs_pct: float | None
    stiffness_n_per_mm: float | None
    e_app_gpa: float | None            # apparent bending modulus of the segment from that stiffness
    matrix_e_app_gpa: float | None     # the same for the matrix-only bar (lab Table 1: 13.8 GPa)
    peak_force_n: float | None
    debonded_grains: int
    wall_s: float | None
    # over packings (the DEM with several seeds): the values above are means over ``seeds`` (D_TRS of the
    # mean TRS against the mean sigma0, as a lab reports a batch), the lists hold each seed's run (None
    # where it failed), the std are sample standard deviations (None with one seed)
    seeds: list = field(default_factory=lambda: [0])
    trs_per_seed: list = field(default_factory=list)
    sigma0_per_seed: list = field(default_factory=list)
    d_trs_per_seed: list = field(default_factory=list)
    stiffness_per_seed: list = field(default_factory=list)
    trs_std_mpa: float | None = None
    sigma0_std_mpa: float | None = None
    d_trs_std_pct: float | None = None


@dataclass
class CrossCheck:
    case: str
    resolution: str
    solvers: dict[str, SolverSummary]
    stiffness_dem_vs_fem: float | None = None       # (K_dem - K_fem) / K_fem
    trs_dem_vs_fem: float | None = None
    crack_path_mean_mm: float | None = None
    crack_path_hausdorff_mm: float | None = None
    debond_jaccard: float | None = None
    paper: dict = field(default_factory=dict)        # lab and PFC2D numbers for this case, where published
    failures: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def _paper_numbers(case: str) -> dict:
    out = {}
    for source, rows in (("lab", paper_lab()), ("pfc2d", paper_pfc2d())):
        for q in ("trs_mpa", "d_trs_pct", "stiffness_as_printed"):  # Table 5's "Ec": read as GPa, see format
            row = lookup(rows, case, q)
            if row is not None:
                out[f"{source}_{q}"] = row.value
        e = lookup(rows, "matrix", "e_gpa")
        if e is not None:
            out[f"{source}_matrix_e_gpa"] = e.value
        m = lookup(rows, "matrix", "trs_mpa")
        if m is not None and f"{source}_trs_mpa" in out:
            out[f"{source}_sigma0_mpa"] = m.value
            out.setdefault(f"{source}_d_trs_pct", float(d_trs_pct(out[f"{source}_trs_mpa"], m.value)))
    return out




def _mean(vals):
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def _std(vals):
    vals = [v for v in vals if v is not None]
    return float(np.std(vals, ddof=1)) if len(vals) > 1 else None


def crosscheck(case: str = "verify-30-40-c50", resolution: str = "coarse", out_root: str | Path = "out/crosscheck",
               solvers: tuple[str, ...] = ("dem", "fem"), workers: int | None = None, progress: bool = True,
               processes: bool = True, run=None, seeds: tuple[int, ...] = (0,)) -> CrossCheck:
    """Run case and matrix with each solver, and set the results side by side.

    ``seeds``: the DEM's packings (each solver whose api is ``SEEDED`` runs every seed; its summary holds
    the means, each seed's values and their spread); the FEM runs once. One coarse DEM packing is one
    draw: the matrix bar's TRS scatters by about +-27 % between packings (docs/validation.md, Packing statistics)."""
    seeds = tuple(seeds)
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds = {list(seeds)!r}: allowed one or more distinct integers >= 0")
    layout = get_layout(case)
    out_root = Path(out_root)
    cases = [case] if case == "matrix" else [case, "matrix"]  # the segment is the slow run: start it first
    per_solver = {s: (seeds if solver_api(s).SEEDED else (0,)) for s in solvers}
    items = sweep(cases, list(solvers), out_root, resolution=resolution, seeds=per_solver, workers=workers,
                  progress=progress, processes=processes, run=run)
    failures = {}
    for it in items:
        if it.status == "failed":
            failures[f"{it.solver}/{it.case}" + (f"/seed-{it.seed}" if len(per_solver[it.solver]) > 1 else "")] = it.error
    records: dict[tuple[str, str, int], ResultRecord] = {}
    for it in items:
        if it.status != "failed":
            records[(it.solver, it.case, it.seed)] = ResultRecord.load(Path(it.out_dir) / "result.json")

    def e_app(k):
        return layout.specimen.flexural_modulus_gpa(k) if k else None

    summaries = {}
    for s in solvers:
        sds = per_solver[s]
        recs = [records.get((s, case, sd)) for sd in sds]
        mats = [records.get((s, "matrix", sd)) for sd in sds]
        trs = [r.trs_mpa if r else None for r in recs]
        sig0 = [m.trs_mpa if m else None for m in mats]
        dts = [float(d_trs_pct(t, z)) if t is not None and z else None for t, z in zip(trs, sig0)]
        stiff = [r.stiffness_n_per_mm if r else None for r in recs]
        m_trs, m_sig0 = _mean(trs), _mean(sig0)
        m_stiff = _mean(stiff)
        first = next((r for r in recs if r is not None), None)
        summaries[s] = SolverSummary(
            s, m_trs, m_sig0, float(d_trs_pct(m_trs, m_sig0)) if m_trs is not None and m_sig0 else None,
            m_stiff, e_app(m_stiff), e_app(_mean([m.stiffness_n_per_mm if m else None for m in mats])),
            _mean([r.peak_force_n if r else None for r in recs]),
            len(first.debonded_grains) if first else 0, _mean([r.wall_s if r else None for r in recs]),
            seeds=list(sds), trs_per_seed=trs, sigma0_per_seed=sig0, d_trs_per_seed=dts, stiffness_per_seed=stiff,
            trs_std_mpa=_std(trs), sigma0_std_mpa=_std(sig0), d_trs_std_pct=_std(dts))
    result = CrossCheck(layout.label, resolution, summaries, paper=_paper_numbers(case), failures=failures)
    b = records.get(("fem", case, 0))
    dem = [records.get(("dem", case, sd)) for sd in per_solver.get("dem", ())]
    dem = [a for a in dem if a is not None]
    if dem and b is not None:
        sd_dem, sd_fem = summaries["dem"], summaries["fem"]
        with_k = [a for a in dem if a.stiffness_n_per_mm]
        if with_k and b.stiffness_n_per_mm:
            for a in with_k:
                stiffness_difference(a, b)          # raises unless both use the same deflection definition
            result.stiffness_dem_vs_fem = relative_difference(_mean([a.stiffness_n_per_mm for a in with_k]),
                                                              b.stiffness_n_per_mm)
        if sd_dem.trs_mpa and sd_fem.trs_mpa:
            result.trs_dem_vs_fem = (sd_dem.trs_mpa - sd_fem.trs_mpa) / sd_fem.trs_mpa
        # crack paths and debonded grains: each DEM packing against the FEM, averaged
        dists = [path_distance(a.crack_path_mm, b.crack_path_mm) for a in dem if a.crack_path_mm and b.crack_path_mm]
        if dists:
            result.crack_path_mean_mm = float(np.mean([d.mean_mm for d in dists]))
            result.crack_path_hausdorff_mm = float(np.mean([d.hausdorff_mm for d in dists]))
        result.debond_jaccard = float(np.mean([debond_jaccard(a.debonded_grains, b.debonded_grains) for a in dem]))
    report_dir = out_root / case_dir_name(case)
    atomic_write_text(report_dir / "crosscheck.json", json.dumps(result.to_dict(), indent=1))
    if records:
        curves = {}
        for s in solvers:
            for sd in per_solver[s]:
                rec = records.get((s, case, sd))
                if rec is not None:
                    curves[s if len(per_solver[s]) == 1 else f"{s} seed {sd}"] = rec
        plot_crosscheck(layout, curves, report_dir / "crosscheck.png")
    return result


def plot_crosscheck(layout, records: dict, path: Path) -> Path:
    """Force-deflection curves of the solvers, and their crack paths over the layout."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from cases.plot import plot_layout

    fig, (ax_f, ax_l) = plt.subplots(2, 1, figsize=(10, 9), gridspec_kw=dict(height_ratios=[1, 1.2]))
    colours = {"dem": "tab:red", "fem": "tab:blue"}
    dashes = ("-", "--", ":", "-.")

    def style(s):
        """Colour by solver; one line style per seed of a solver run on several ("dem seed 1")."""
        name, _, seed = s.partition(" seed ")
        return dict(color=colours.get(name), linestyle=dashes[int(seed) % len(dashes)] if seed else "-")

    for s, rec in records.items():
        if rec is None or not rec.force_n:
            continue
        trs = "no failure" if rec.trs_mpa is None else f"TRS {rec.trs_mpa:.0f} MPa"
        ax_f.plot(rec.deflection_mm, rec.force_n, label=f"{s}: {trs}", lw=1.2, **style(s))
    ax_f.set_xlabel("loading-pin travel (mm)")
    ax_f.set_ylabel(f"force (N, {layout.specimen.thickness_mm:g} mm wide bar)")
    ax_f.legend()
    ax_f.grid(alpha=0.3)
    plot_layout(layout, ax=ax_l)
    for s, rec in records.items():
        if rec is not None and rec.crack_path_mm:
            p = list(zip(*rec.crack_path_mm))
            ax_l.plot(p[0], p[1], lw=2, label=f"{s} crack", **style(s))
    ax_l.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def format_crosscheck(c: CrossCheck) -> str:
    def f(v, spec=".1f"):
        return "-" if v is None else format(v, spec)

    packs = ", ".join(f"{s} on {len(v.seeds)} packings (seeds {', '.join(map(str, v.seeds))}): means"
                      for s, v in c.solvers.items() if len(v.seeds) > 1)
    lines = [f"cross-check of {c.case} ({c.resolution})" + (f"; {packs}" if packs else ""), "",
             f"{'':24s}" + "".join(f"{s:>12s}" for s in c.solvers) + f"{'lab':>12s}{'PFC2D':>12s}"]
    rows = (("TRS (MPa)", "trs_mpa", "trs_mpa"), ("sigma0 matrix (MPa)", "sigma0_mpa", "sigma0_mpa"),
            ("D_TRS (%)", "d_trs_pct", "d_trs_pct"))
    multi = any(len(v.seeds) > 1 for v in c.solvers.values())
    for label, attr, key in rows:
        lines.append(f"{label:24s}" + "".join(f"{f(getattr(v, attr)):>12s}" for v in c.solvers.values())
                     + f"{f(c.paper.get('lab_' + key)):>12s}{f(c.paper.get('pfc2d_' + key)):>12s}")
        if multi:
            std = {"trs_mpa": "trs_std_mpa", "sigma0_mpa": "sigma0_std_mpa", "d_trs_pct": "d_trs_std_pct"}[attr]
            lines.append(f"{'  std over packings':24s}" + "".join(f"{f(getattr(v, std)):>12s}" for v in c.solvers.values()))
    lines.append(f"{'stiffness (N/mm)':24s}" + "".join(f"{f(v.stiffness_n_per_mm, '.0f'):>12s}"
                                                       for v in c.solvers.values()))
    lines.append(f"{'apparent E (GPa) *':24s}" + "".join(f"{f(v.e_app_gpa):>12s}" for v in c.solvers.values())
                 + f"{f(c.paper.get('lab_stiffness_as_printed')):>12s}{f(c.paper.get('pfc2d_stiffness_as_printed')):>12s}")
    lines.append(f"{'  matrix bar (GPa)':24s}" + "".join(f"{f(v.matrix_e_app_gpa):>12s}" for v in c.solvers.values())
                 + f"{f(c.paper.get('lab_matrix_e_gpa')):>12s}{f(c.paper.get('pfc2d_matrix_e_gpa')):>12s}")
    lines.append(f"{'debonded grains':24s}" + "".join(f"{v.debonded_grains:>12d}" for v in c.solvers.values()))
    lines.append(f"{'wall (s)':24s}" + "".join(f"{f(v.wall_s):>12s}" for v in c.solvers.values()))
    lines.append("* E = k L^3 / (4 b h^3) from the loading-pin-travel stiffness k; the lab and PFC2D columns are")
    lines.append("  Table 5's 'Ec' (unit printed as N, read here as GPa) and Table 1's matrix E.")
    lines.append("")
    if c.stiffness_dem_vs_fem is not None:
        lines.append(f"stiffness DEM vs FEM      {c.stiffness_dem_vs_fem * 100:+.1f} %  (loading-pin travel)")
    if c.trs_dem_vs_fem is not None:
        lines.append(f"TRS DEM vs FEM            {c.trs_dem_vs_fem * 100:+.1f} %")
    if c.crack_path_mean_mm is not None:
        lines.append(f"crack paths apart         mean {c.crack_path_mean_mm:.2f} mm, worst {c.crack_path_hausdorff_mm:.2f} mm")
    if c.debond_jaccard is not None:
        lines.append(f"same grains debonded      Jaccard {c.debond_jaccard:.2f}")
    for k, v in c.failures.items():
        lines.append(f"FAILED {k}: {v}")
    return "\n".join(lines)
