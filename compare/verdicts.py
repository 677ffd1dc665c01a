"""A verdict per claim of the paper, from each solver, on intervals.

The paper's six claims (Chen et al. 2018, Sec. 4 and 5):

1. D_TRS rises with concentration (Sec. 4.1, Fig. 7).
2. At fixed concentration it falls as grains get larger (Sec. 4.2, Fig. 8).
3. It rises with L_total across series (Sec. 5).
4. At the same L_total, concentration and distribution the size mix has no effect (Sec. 4.2, Table 6).
5. The spatial distribution strongly affects it (Sec. 4.3, Table 7, Fig. 12); D4 (six rows) against D3
   (three rows) is read both ways by the paper (``cases/data/paper_inconsistencies.json``).
6. Random layouts of one recipe give different D_TRS (Appendix A, Fig. A2): by how much.

Each verdict is ``supported``, ``contradicted`` or ``undecided`` (the spread is larger than the effect), or
``not run`` (the cases are missing), with the numbers behind it. The rules:

- A trend (claims 1-3) is a least-squares slope over every independent value (a layout's mean, or a packing
  where the case has one layout) with its 95 % t-interval (n - 2 degrees of freedom): supported when the
  interval lies on the paper's side of zero, contradicted when on the other side, else undecided.
- A difference between two cases is called only when it exceeds the combined half-width of their 95 %
  intervals, sqrt(h_a^2 + h_b^2) (layout seeds and DEM packings); a case whose spread was not measured (one
  DEM run) makes every difference with it undecided.
- "No effect" (claim 4) is an equivalence: contradicted when any pair differs (as above), supported when every
  pair's difference plus its combined half-width stays under :data:`EFFECT_MARGIN_PCT`, else undecided.
- "Strongly affects" (claim 5): supported when some called difference is at least the margin, contradicted
  when every pair stays under it with its spread, else undecided.
- Scatter between layouts (claim 6): a deterministic solver's layouts differ when their values are not all
  equal; for a solver with packings, a one-way ANOVA of the layouts with the packings as replicates
  (:func:`scipy.stats.f_oneway`, p < 0.05). The numbers say by how much (std and range over layouts).

sigma0's own spread shifts every D_TRS of one solver together, so it does not enter these differences.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from importlib import resources
from itertools import combinations

import numpy as np
from scipy import stats

from .series import PAPER_SERIES, interval, layout_of, seeded

#: the smallest D_TRS difference the paper reads as an effect: D1 against D2, 5.1 percentage points
#: (Sec. 4.3: "The 5.1% difference in D_TRS of distributions D1 and D2 is caused by the spatial difference");
#: an equivalence ("no effect") needs the difference and its spread under it, "strongly" at least it
EFFECT_MARGIN_PCT = 5.1
#: confidence of every interval here
CONFIDENCE = 0.95

#: the "solver" name of the paper's printed PFC2D values
PAPER = "paper"

CLAIMS = {
    1: "D_TRS rises with diamond concentration (Sec. 4.1, Fig. 7)",
    2: "at fixed concentration D_TRS falls as the grains get larger (Sec. 4.2, Fig. 8)",
    3: "D_TRS rises with L_total across the series (Sec. 5)",
    4: "at the same L_total, concentration and distribution the size mix has no effect (S1-S4, Table 6)",
    5: "the spatial distribution strongly affects D_TRS (D1-D4, Table 7; rows, Fig. 12)",
    6: "random layouts of one recipe give different D_TRS (Fig. A2): by how much",
}


@dataclass
class CaseData:
    """What a verdict needs of one case: its geometry and, per solver, D_TRS of each layout and packing."""

    name: str
    series: list[str]
    l_total_mm: float
    concentration_pct: float
    mean_size_um: float
    n_rows: int | None = None
    groups: dict[str, list[list[float]]] = field(default_factory=dict)  # solver -> layouts -> packings
    layouts: tuple = ()   # its layouts' content hashes: cases of the same layouts (D3, rows-3) count once when pooled

    def values(self, solver: str) -> list[float]:
        """The independent values behind the case's interval: layout means, or packings of one layout."""
        g = [[v for v in lay if v is not None] for lay in self.groups.get(solver, [])]
        g = [lay for lay in g if lay]
        if len(g) > 1:
            return [float(np.mean(lay)) for lay in g]
        return list(g[0]) if g else []

    def interval(self, solver: str):
        # the paper's numbers are one PFC2D run each (a DEM: its packing spread is not printed), so they are
        # not points
        deterministic = not seeded(solver) and solver != PAPER and len(self.layouts) <= 1
        basis = "layouts" if len(self.groups.get(solver, [])) > 1 else "packings"
        return interval(self.values(solver), basis, deterministic=deterministic)


@dataclass
class Verdict:
    claim: int
    solver: str
    verdict: str                  # supported / contradicted / undecided / not run
    reason: str
    numbers: dict = field(default_factory=dict)
    reading: str | None = None    # which reading of a paper inconsistency the numbers support


def paper_inconsistencies() -> list[dict]:
    """The paper's self-contradictions as shipped (cases/data/paper_inconsistencies.json)."""
    text = resources.files("cases").joinpath("data", "paper_inconsistencies.json").read_text()
    return json.loads(text)["inconsistencies"]


def _t(dof: int) -> float:
    return float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof))


def slope_interval(x, y) -> dict | None:
    """Least-squares slope of y on x with its standard error and 95 % t-interval; None when fewer than three
    points or x does not vary."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or np.ptp(x) == 0:
        return None
    fit = stats.linregress(x, y)
    h = _t(len(x) - 2) * fit.stderr
    return {"slope": float(fit.slope), "stderr": float(fit.stderr), "lo": float(fit.slope - h),
            "hi": float(fit.slope + h), "n": int(len(x)), "r": float(fit.rvalue)}


def _points(cases: list[CaseData], solver: str, xattr: str):
    xs, ys = [], []
    for c in cases:
        for v in c.values(solver):
            xs.append(getattr(c, xattr))
            ys.append(v)
    return xs, ys


def trend_verdict(claim: int, cases: list[CaseData], solver: str, xattr: str, sign: int, unit: str) -> Verdict:
    """A slope claim: ``sign`` +1 when the paper says D_TRS rises with ``xattr``, -1 when it falls."""
    xs, ys = _points(cases, solver, xattr)
    fit = slope_interval(xs, ys)
    if fit is None:
        return Verdict(claim, solver, "not run" if not ys else "undecided",
                       f"values: {len(ys)}, over {len(set(xs))} distinct {xattr}; a slope with an interval needs "
                       f"three values and two distinct {xattr}", {"n": len(ys)})
    nums = {f"slope_pct_per_{unit}": fit["slope"], "stderr": fit["stderr"], "ci95": [fit["lo"], fit["hi"]],
            "n": fit["n"], "cases": [c.name for c in cases]}
    side = "rises" if sign > 0 else "falls"
    needs = f"the paper's claim: slope {'>' if sign > 0 else '<'} 0"
    if sign * fit["lo"] > 0 and sign * fit["hi"] > 0:
        return Verdict(claim, solver, "supported", f"D_TRS {side} with {xattr}: slope {fit['slope']:+.3g} %/{unit}, "
                       f"95 % interval [{fit['lo']:+.3g}, {fit['hi']:+.3g}] excludes 0 ({fit['n']} values)", nums)
    if sign * fit["lo"] < 0 and sign * fit["hi"] < 0:
        return Verdict(claim, solver, "contradicted", f"D_TRS {'falls' if sign > 0 else 'rises'} with {xattr}: slope "
                       f"{fit['slope']:+.3g} %/{unit}, 95 % interval [{fit['lo']:+.3g}, {fit['hi']:+.3g}] ({needs}; "
                       f"{fit['n']} values)", nums)
    return Verdict(claim, solver, "undecided", f"slope {fit['slope']:+.3g} %/{unit}, 95 % interval "
                   f"[{fit['lo']:+.3g}, {fit['hi']:+.3g}] contains 0 ({needs}; {fit['n']} values): the spread is "
                   f"larger than the trend", nums)


def difference(a: CaseData, b: CaseData, solver: str) -> dict:
    """a - b of mean D_TRS with the combined half-width; ``called`` when it exceeds it (None: spread unknown)."""
    ia, ib = a.interval(solver), b.interval(solver)
    if ia is None or ib is None:
        return {"a": a.name, "b": b.name, "diff": None, "half": None, "called": None}
    d = ia.mean - ib.mean
    if ia.half is None or ib.half is None:
        return {"a": a.name, "b": b.name, "diff": d, "half": None, "called": None}
    h = float(np.hypot(ia.half, ib.half))
    return {"a": a.name, "b": b.name, "diff": d, "half": h, "called": bool(abs(d) > h)}


def _spread_text(half: float) -> str:
    """A combined half-width in words; 0 is two fixed layouts run by a deterministic solver (nothing drawn)."""
    return f"{half:.1f} %" if half > 0 else "none: fixed layouts, deterministic runs"


def _pairs(cases, solver):
    return [difference(a, b, solver) for a, b in combinations(cases, 2)]


def _means(cases, solver):
    out = {}
    for c in cases:
        iv = c.interval(solver)
        out[c.name] = None if iv is None else {"mean": iv.mean, "ci95": [iv.lo, iv.hi], "n": iv.n, "basis": iv.basis}
    return out


def null_verdict(claim: int, cases: list[CaseData], solver: str, margin: float = EFFECT_MARGIN_PCT) -> Verdict:
    """'No effect' between the cases: an equivalence within ``margin`` percentage points."""
    pairs = _pairs(cases, solver)
    nums = {"cases": _means(cases, solver), "pairs": pairs, "margin_pct": margin}
    if len(cases) < 2 or all(p["diff"] is None for p in pairs):
        return Verdict(claim, solver, "not run", "fewer than two cases with results", nums)
    called = [p for p in pairs if p["called"]]
    if called:
        worst = max(called, key=lambda p: abs(p["diff"]))
        return Verdict(claim, solver, "contradicted", f"{worst['a']} - {worst['b']} = {worst['diff']:+.1f} % exceeds "
                       f"its combined 95 % spread ({_spread_text(worst['half'])})", nums)
    if any(p["called"] is None for p in pairs):
        return Verdict(claim, solver, "undecided", "a case's spread is not measured (one run): no difference can "
                       "be called either way", nums)
    bound = max(abs(p["diff"]) + p["half"] for p in pairs)
    nums["largest_diff_plus_spread_pct"] = bound
    if bound < margin:
        return Verdict(claim, solver, "supported", f"every difference with its spread stays under {margin:g} % "
                       f"(largest {bound:.1f} %)", nums)
    return Verdict(claim, solver, "undecided", f"no difference exceeds its spread, but difference + spread reaches "
                   f"{bound:.1f} % >= {margin:g} %: the spread is too large to call 'no effect'", nums)


def strong_effect_verdict(claim: int, cases: list[CaseData], solver: str, margin: float = EFFECT_MARGIN_PCT) -> Verdict:
    """'Strongly affects': some called difference is at least ``margin`` percentage points."""
    pairs = _pairs(cases, solver)
    nums = {"cases": _means(cases, solver), "pairs": pairs, "margin_pct": margin}
    if len(cases) < 2 or all(p["diff"] is None for p in pairs):
        return Verdict(claim, solver, "not run", "fewer than two cases with results", nums)
    strong = [p for p in pairs if p["called"] and abs(p["diff"]) >= margin]
    if strong:
        top = max(strong, key=lambda p: abs(p["diff"]))
        return Verdict(claim, solver, "supported", f"{top['a']} - {top['b']} = {top['diff']:+.1f} % beyond its spread "
                       f"({_spread_text(top['half'])}) and at least {margin:g} %", nums)
    known = [p for p in pairs if p["half"] is not None]
    if len(known) == len(pairs) and all(abs(p["diff"]) + p["half"] < margin for p in pairs):
        return Verdict(claim, solver, "contradicted", f"every difference with its spread stays under {margin:g} %",
                       nums)
    return Verdict(claim, solver, "undecided", f"no difference of at least {margin:g} % beyond its spread", nums)


def reading_of(inconsistency: dict, by_name: dict[str, CaseData], solver: str) -> tuple[str | None, dict]:
    """Which reading of a two-case inconsistency (``sign`` of a - b) a solver's difference supports."""
    a, b = inconsistency["cases"]
    if a not in by_name or b not in by_name or not inconsistency["readings"]:
        return None, {}
    d = difference(by_name[a], by_name[b], solver)
    if not d["called"]:
        return "neither (within the spread)" if d["called"] is False else None, d
    sign = 1 if d["diff"] > 0 else -1
    for name, r in inconsistency["readings"].items():
        if r["sign"] == sign:
            return name, d
    return None, d


def scatter_verdict(claim: int, case: CaseData, solver: str) -> Verdict:
    """Layouts of one recipe: do they differ, and by how much."""
    groups = [[v for v in g if v is not None] for g in case.groups.get(solver, [])]
    groups = [g for g in groups if g]
    means = [float(np.mean(g)) for g in groups]
    nums = {"case": case.name, "layouts": len(groups), "layout_means": means}
    if len(groups) < 2:
        return Verdict(claim, solver, "not run", f"{len(groups)} layouts with results; scatter needs two", nums)
    nums.update(std_over_layouts=float(np.std(means, ddof=1)), range=[min(means), max(means)])
    how = (f"std {nums['std_over_layouts']:.1f} %, range {min(means):.1f} to {max(means):.1f} % "
           f"over {len(means)} layouts")
    if not seeded(solver):
        if np.ptp(means) > 0:
            return Verdict(claim, solver, "supported", f"layouts differ (deterministic runs): {how}", nums)
        return Verdict(claim, solver, "contradicted", f"every layout gives the same D_TRS: {how}", nums)
    if min(len(g) for g in groups) < 2:
        return Verdict(claim, solver, "undecided", f"{how}; one packing per layout cannot tell the layout's share "
                       "from the packing's", nums)
    f = stats.f_oneway(*groups)
    within = float(np.sqrt(np.mean([np.var(g, ddof=1) for g in groups])))
    nums.update(anova_f=float(f.statistic), anova_p=float(f.pvalue), std_within_layout=within)
    if f.pvalue < 1 - CONFIDENCE:
        return Verdict(claim, solver, "supported", f"{how}; layouts differ beyond the packings' scatter "
                       f"({within:.1f} %): ANOVA p = {f.pvalue:.3g}", nums)
    return Verdict(claim, solver, "undecided", f"{how}; not beyond the packings' scatter ({within:.1f} %): "
                   f"ANOVA p = {f.pvalue:.3g}", nums)


def _unique(cases: list[CaseData]) -> list[CaseData]:
    """Cases once each, and once per set of layouts (D3 and rows-3 are one layout)."""
    seen, out = set(), []
    for c in cases:
        key = c.layouts or (c.name,)
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out


def verdicts(cases: dict[str, CaseData], series: dict[str, list[str]], solvers) -> list[Verdict]:
    """Every claim for every solver, and claims 4 and 5 on the paper's own printed numbers (solver 'paper',
    Tables 6 and 7): one PFC2D run per case, so their spread is unknown and no difference can be called on
    intervals; the D3/D4 reading of the paper is that of its printed table."""
    out: list[Verdict] = []

    def of(name):
        return [cases[c] for c in series.get(name, []) if c in cases]

    incons = {i["id"]: i for i in paper_inconsistencies()}
    for s in solvers:
        out.append(trend_verdict(1, of("concentration"), s, "concentration_pct", +1, "conc_pct"))
        out.append(trend_verdict(2, of("size"), s, "mean_size_um", -1, "um"))
        pooled = _unique([c for ser in PAPER_SERIES for c in of(ser)])
        out.append(trend_verdict(3, pooled, s, "l_total_mm", +1, "mm"))
        out.append(null_verdict(4, of("mix"), s))
        dist = _unique(of("distribution") + of("rows"))
        v5 = strong_effect_verdict(5, dist, s)
        reading, d = reading_of(incons["d3-d4-rows"], cases, s)
        v5.reading = reading
        v5.numbers["d3_minus_d4"] = d
        rows = of("rows")
        fit = slope_interval(*_points(rows, s, "n_rows")) if rows else None
        v5.numbers["rows_slope_pct_per_row"] = fit
        out.append(v5)
        rnd = of("random")
        out.append(scatter_verdict(6, rnd[0], s) if rnd else Verdict(6, s, "not run", "the random series did not run"))
    if PAPER in {s for c in cases.values() for s in c.groups}:
        out.append(null_verdict(4, of("mix"), PAPER))
        v5 = strong_effect_verdict(5, of("distribution"), PAPER)
        inc = incons["d3-d4-rows"]
        a, b = inc["cases"]
        if a in cases and b in cases and cases[a].values(PAPER) and cases[b].values(PAPER):
            d = cases[a].values(PAPER)[0] - cases[b].values(PAPER)[0]
            v5.numbers["d3_minus_d4"] = {"a": a, "b": b, "diff": d, "half": None, "called": None}
            v5.reading = next((f"{k} (as printed, no spread)" for k, r in inc["readings"].items()
                               if r["sign"] == np.sign(d)), None)
        out.append(v5)
    return out


def verdict_dict(v: Verdict) -> dict:
    return {**asdict(v), "claim_text": CLAIMS[v.claim]}


def from_series(res) -> dict[str, CaseData]:
    """CaseData of every case of a :class:`compare.series.SeriesResult`, with the paper's PFC2D D_TRS
    (Tables 5, 6, 7) as the solver 'paper' where it prints them."""
    out = {}
    for name, cr in res.cases.items():
        c = cr.case
        groups = {s: [p["d_trs_per_packing"] for p in sc.per_layout] for s, sc in cr.solvers.items()}
        if "pfc2d_d_trs_pct" in cr.paper:  # printed, or from the printed TRS against the paper's 1046 MPa
            groups["paper"] = [[float(cr.paper["pfc2d_d_trs_pct"])]]
        out[name] = CaseData(name, list(c.series), c.l_total_mm, c.concentration_pct, c.mean_size_um, c.n_rows,
                             groups, tuple(layout_of(m).content_hash() for m in c.members))
    return out
