"""Single-grit shear, cross-checked over grain orientation.

The lab critical force (Table 3: 70.5 N at H = 230 um, 67.3 N at 280 um) is
for real, 3D grits at whatever orientation they were set. A 2D hexagon's
critical force depends strongly on whether its widest section lies below
the bond level (the matrix then undercuts it) or above it, so one
orientation is an arbitrary choice. This check runs every solver over
:func:`cases.catalogue.grit_orientation_set` (one 60-degree period) at each
exposure and compares the MEAN critical force with the lab's; the spread
over orientation is reported beside it, because it says how much a single
2D grain can be trusted. The DEM is also run on several packings (seeds), as
many as its calibration uses at that level (twelve at coarse and default,
three at fine: :func:`default_seeds`): at coarse resolution which boundary
bonds sit where the tool pulls moves its critical force by a factor of two.

Runs go through :func:`compare.sweep.sweep` (dask), so every run is written
atomically and a rerun reuses what is finished.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cases import ResultRecord, atomic_write_text
from cases.catalogue import grit_orientation_set
from cases.grit import force_summary, packing_standard_error
from cases.measured import lookup, paper_lab, paper_pfc2d

from .solvers import SOLVERS, solver_api
from .sweep import sweep

#: the grit cases of the paper's Table 3
GRIT_CASES = ("grit-h230", "grit-h280")

def default_seeds(resolution: str) -> dict:
    """The seeds each solver runs the grit check on, as the solver says (``default_seeds("grit", ...)``): the
    DEM's critical force depends on which boundary bonds the packing puts where the tool pulls, so it is
    averaged over the packings its calibration uses at that level; the FEM runs once."""
    return {name: solver_api(name).default_seeds("grit", resolution) for name in SOLVERS}


@dataclass
class GritSolverResult:
    solver: str
    angles_deg: list[float]
    critical_force_n: list[float | None]      # per angle, mean over seeds; None where every run failed
    seeds: list[int] = field(default_factory=lambda: [0])
    per_seed_n: list[list[float | None]] = field(default_factory=list)   # [seed][angle]
    mean_n: float | None = None
    std_n: float | None = None
    min_n: float | None = None
    max_n: float | None = None
    error_pct: float | None = None            # (mean - lab) / lab
    # standard error of the mean over packings (the packing is the independent draw: within one the
    # orientations are close, between packings the means differ by up to 2 x); None with one seed
    se_n: float | None = None


@dataclass
class GritCase:
    case: str
    lab_n: float | None
    pfc2d_n: float | None
    solvers: dict[str, GritSolverResult]


@dataclass
class GritCheck:
    resolution: str
    cases: dict[str, GritCase]
    failures: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def summarise(forces: list[float | None], lab: float | None) -> dict:
    """Mean, sample std, range (:func:`cases.grit.force_summary`) and error of the mean over the runs that
    gave a force; {} where none did."""
    s = force_summary(v for v in forces if v is not None)
    if s["mean_n"] is None:
        return {}
    return {**s, "error_pct": None if not lab else 100.0 * (s["mean_n"] - lab) / lab}


def grit_check(cases: tuple[str, ...] = GRIT_CASES, solvers: tuple[str, ...] = ("dem", "fem"),
               resolution: str = "coarse", out_root: str | Path = "out/grit", angles_deg=None,
               seeds: dict | None = None, workers: int | None = None, progress: bool = True,
               processes: bool = True, run=None) -> GritCheck:
    """Every solver on every orientation (and packing seed) of every grit case; writes
    gritcheck.json and gritcheck.png. ``seeds`` maps a solver to its seeds (default :func:`default_seeds`)."""
    out_root = Path(out_root)
    seeds = {**default_seeds(resolution), **(seeds or {})}
    sets = {c: grit_orientation_set(c, angles_deg) for c in cases}
    specs = [lay.label for c in cases for lay in sets[c]]
    items = []
    for s in solvers:  # one sweep per solver: each has its own seeds
        items += sweep(specs, [s], out_root, test="grit_shear", resolution=resolution,
                       seeds=tuple(seeds.get(s, (0,))), workers=workers, progress=progress,
                       processes=processes, run=run)
    by_key = {(it.solver, it.case, it.seed): it for it in items}
    failures = {f"{it.solver}/{it.case}/seed-{it.seed}": it.error for it in items if it.status == "failed"}
    lab_rows, pfc_rows = paper_lab(), paper_pfc2d()
    out = {}
    for c in cases:
        lab = lookup(lab_rows, c, "critical_force_n")
        pfc = lookup(pfc_rows, c, "critical_force_n")
        lab_n = lab.value if lab is not None else None
        per_solver = {}
        for s in solvers:
            s_seeds = list(seeds.get(s, (0,)))
            angles = [lay.grains[0].angle_deg for lay in sets[c]]
            per_seed = []
            for seed in s_seeds:
                row = []
                for lay in sets[c]:
                    it = by_key.get((s, lay.label, seed))
                    f = None
                    if it is not None and it.status != "failed":
                        f = ResultRecord.load(Path(it.out_dir) / "result.json").critical_force_n
                    row.append(f)
                per_seed.append(row)
            per_angle = []
            for k in range(len(angles)):
                vals = [r[k] for r in per_seed if r[k] is not None]
                per_angle.append(float(np.mean(vals)) if vals else None)
            every = [v for r in per_seed for v in r]
            seed_means = [float(np.mean([v for v in r if v is not None])) for r in per_seed if any(v is not None for v in r)]
            per_solver[s] = GritSolverResult(s, angles, per_angle, s_seeds, per_seed, **summarise(every, lab_n),
                                             se_n=packing_standard_error(seed_means))
        out[c] = GritCase(c, lab_n, pfc.value if pfc is not None else None, per_solver)
    result = GritCheck(resolution, out, failures)
    atomic_write_text(out_root / "gritcheck.json", json.dumps(result.to_dict(), indent=1))
    plot_grit(result, out_root / "gritcheck.png")
    return result


def plot_grit(check: GritCheck, path: Path) -> Path:
    """Critical force against orientation, one panel per exposure, lab and PFC2D as lines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    colours = {"dem": "tab:red", "fem": "tab:blue"}
    fig, axes = plt.subplots(1, len(check.cases), figsize=(5.2 * len(check.cases), 4), squeeze=False, sharey=True)
    for ax, (name, gc) in zip(axes[0], check.cases.items()):
        for s, r in gc.solvers.items():
            pts = [(a, f) for a, f in zip(r.angles_deg, r.critical_force_n) if f is not None]
            if pts:
                a, f = zip(*pts)
                n = f" ({len(r.seeds)} packings)" if len(r.seeds) > 1 else ""
                ax.plot(a, f, "o-", color=colours.get(s), label=f"{s}{n}: mean {r.mean_n:.1f} N")
                for row in r.per_seed_n if len(r.seeds) > 1 else []:
                    pts_s = [(a_, f_) for a_, f_ in zip(r.angles_deg, row) if f_ is not None]
                    if pts_s:
                        ax.plot(*zip(*pts_s), ".", color=colours.get(s), alpha=0.4, ms=5)
                ax.axhline(r.mean_n, color=colours.get(s), ls=":", lw=1)
        if gc.lab_n is not None:
            ax.axhline(gc.lab_n, color="k", lw=1.5, label=f"lab {gc.lab_n:g} N")
        if gc.pfc2d_n is not None:
            ax.axhline(gc.pfc2d_n, color="0.5", ls="--", lw=1, label=f"paper PFC2D {gc.pfc2d_n:g} N")
        ax.set_title(name)
        ax.set_xlabel("grain orientation (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel("critical force at first drop (N)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def format_grit(check: GritCheck) -> str:
    def f(v, spec=".1f"):
        return "-" if v is None else format(v, spec)

    lines = [f"single-grit shear over orientation ({check.resolution})"]
    for name, gc in check.cases.items():
        angles = next(iter(gc.solvers.values())).angles_deg if gc.solvers else []
        lines += ["", f"{name}: lab {f(gc.lab_n)} N, paper PFC2D {f(gc.pfc2d_n)} N",
                  f"{'angle (deg)':14s}" + "".join(f"{a:>8.0f}" for a in angles)
                  + f"{'mean':>9s}{'std':>7s}{'se':>6s}{'vs lab':>9s}"]
        if any(len(r.seeds) > 1 for r in gc.solvers.values()):
            lines.append("(xN: per-angle mean over N packings; mean and std over every run; se: standard error "
                         "of the mean over the packings)")
        for s, r in gc.solvers.items():
            err = "-" if r.error_pct is None else f"{r.error_pct:+.1f}%"
            label = f"{s} (N)" if len(r.seeds) == 1 else f"{s} x{len(r.seeds)} (N)"
            lines.append(f"{label:14s}" + "".join(f"{f(v):>8s}" for v in r.critical_force_n)
                         + f"{f(r.mean_n):>9s}{f(r.std_n):>7s}{f(r.se_n):>6s}{err:>9s}")
    for k, v in check.failures.items():
        lines.append(f"FAILED {k}: {v}")
    return "\n".join(lines)
