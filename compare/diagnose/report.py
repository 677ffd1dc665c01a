"""diagnosis.json, diagnosis.md and a self-contained diagnosis.html (plots embedded as PNG data)."""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from cases import atomic_write_text


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def to_dict(d) -> dict:
    sel = d.selection
    test = [r for r in d.rows if r.role == "test"]
    cands = [{"name": c.name, "score": c.score, "p_value": c.p_value, "p_single": c.p_single,
              "p_bh": _f(c.p_bh), "fitted": c.fitted, "chi2_fit": c.chi2_fit} for c in sel.candidates]
    return {
        "format": "dtrs-diagnosis", "version": 1, "solver": d.solver, "resolution": d.resolution,
        "discrepancy": bool(sel.discrepancy), "chi2": sel.chi2, "p_discrepancy": sel.p_discrepancy,
        "cause": sel.cause, "verdict": sel.verdict, "verdict_kind": sel.kind, "ambiguous_with": sel.ambiguous_with,
        "candidates": cands,
        "catch_all": {"name": sel.catch_all.name, "score": _f(sel.catch_all.score),
                      "p_value": _f(sel.catch_all.p_value)},
        "chi2_after": _f(sel.chi2_after), "p_after": _f(sel.p_after),
        "rmse_baseline": d.gain["rmse_baseline"], "rmse_extended": d.gain["rmse_extended"],
        "gain": d.gain, "rerun": d.rerun,
        "rows": [{"case": r.case, "quantity": r.quantity, "value": r.value, "role": r.role,
                  "baseline": _f(r.baseline), "residual": _f(r.value - r.baseline), "sem": r.sem, "s_num": r.s_num,
                  "s_layout": r.s_layout,
                  "baseline_layouts": r.layouts, "source": r.source} for r in d.rows],
        "test_rows": len(test), "not_modelled": d.not_modelled, "notes": d.notes, "settings": d.settings,
        "runs": d.runs, "separability": d.separability,
    }


def _plot_png(d) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    test = [r for r in d.rows if r.role == "test"]
    y = np.array([r.value for r in test])
    b = np.array([r.baseline for r in test])
    sig = np.array([math.sqrt((r.sem or 0) ** 2 + r.s_num**2 + r.s_layout**2) for r in test])
    cands = {c.name: c for c in d.selection.candidates}
    names = list(d.surrogates)
    ncol = 3
    nrow = max(1, math.ceil(len(names) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.3 * nrow), squeeze=False)
    for ax, m in zip(axes.ravel(), names):
        s = d.surrogates[m]
        sig_x = 100 * s.rel[-1] if abs(s.nodes[-1] - s.nodes[0]) > 0 else np.zeros(len(y))
        far = s.rel[0] if abs(s.rel[0]).sum() > abs(s.rel[-1]).sum() else s.rel[-1]
        sig_x = 100 * far
        before = (y - b) / sig
        after = (y - cands[m].pred) / sig
        ax.axhline(0, color="0.6", lw=0.6)
        ax.errorbar(sig_x, before, yerr=1.0, fmt="o", ms=4, color="C0", label="baseline", capsize=2)
        ax.plot(sig_x, after, "x", color="C3", ms=6, label=f"fitted (theta={cands[m].fitted['theta']:.3g})")
        ax.set_title(f"{m}\nscore {cands[m].score:.2f}, p_fw {cands[m].p_value:.2g}", fontsize=8)
        ax.set_xlabel("signature: effect at the grid's far end (%)", fontsize=7)
        ax.set_ylabel("residual / sigma", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def _num(x, spec):
    return "-" if x is None else format(x, spec)


def to_markdown(d) -> str:
    j = to_dict(d)
    lines = [f"# Diagnosis ({d.solver}, {d.resolution})", "", f"**Verdict:** {j['verdict']}", "",
             f"- discrepancy beyond scatter: {j['discrepancy']} (chi2 = {j['chi2']:.3g} on {j['test_rows']} rows, "
             f"p = {j['p_discrepancy']:.3g})",
             f"- held-out RMSE (leave-one-out, selection redone per fold): baseline {j['rmse_baseline']:.4g}, "
             f"extended {j['rmse_extended']:.4g}", ""]
    lines += ["## Rows", "", "| case | quantity | measured | baseline | residual | s_meas | s_num | s_layout | role |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in j["rows"]:
        sem = "-" if r["sem"] is None else f"{r['sem']:.3g}"
        if r["role"] != "test":
            lines.append(f"| {r['case']} | {r['quantity']} | {r['value']:.4g} | - | - | {sem} | - | - | "
                         f"calibration target (not rerun, not tested) |")
            continue
        lines.append(f"| {r['case']} | {r['quantity']} | {r['value']:.4g} | {r['baseline']:.4g} | "
                     f"{r['residual']:+.4g} | {sem} | {r['s_num']:.3g} | {r['s_layout']:.3g} | {r['role']} |")
    lines += ["", "## Candidates (out-of-sample score; family-wise p by bootstrap under the null)", "",
              "| mechanism | score | p (family-wise) | p (alone) | p (BH) | theta | 1-sigma range | chi2 fit |",
              "|---|---|---|---|---|---|---|---|"]
    for c in j["candidates"]:
        f = c["fitted"]
        lines.append(f"| {c['name']} | {c['score']:.3f} | {c['p_value']:.3g} | {c['p_single']:.3g} | "
                     f"{c['p_bh']:.3g} | {f['theta']:.4g} | {f['lower']:.4g} .. {f['upper']:.4g} | "
                     f"{c['chi2_fit']:.3g} |")
    ca = j["catch_all"]
    lines += [f"| catch-all (ridge in the layout features) | {_num(ca['score'], '.3f')} | {_num(ca['p_value'], '.3g')} "
              "| | | | | |", ""]
    if j["rerun"]:
        rr = j["rerun"]
        lines += [f"Full rerun of {rr['mechanism']} at theta = {rr['theta']:.4g}: in-sample RMSE "
                  f"{rr['rmse_in_sample_rerun']:.4g}; surrogate against rerun, largest relative difference "
                  f"{100 * rr['surrogate_error_max_rel']:.2g} %.", ""]
    sp = j.get("separability") or {}
    if sp.get("detect"):
        names = list(sp["detect"])
        lines += ["## What these rows can tell apart", "",
                  "Each mechanism at the far end of its screening grid (rows) against the null (detect: its chi2 "
                  "without the mechanism) and against each mechanism fitted to it (columns: the smallest chi2 that "
                  f"one reaches); below {sp['bar']:g} the two are not told apart on these rows, noise-free.", "",
                  "| planted at | detect | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]
        for a in names:
            lines.append(f"| {a} = {sp['at'][a]:.4g} | {sp['detect'][a]:.3g} | "
                         + " | ".join(f"{sp['mimic'][a][m]:.3g}" for m in names) + " |")
        lines.append("")
    if j["not_modelled"]:
        lines += ["## Rows not modelled", ""]
        lines += [f"- {r['case']} {r['quantity']}: {r['why']}" for r in j["not_modelled"]]
        lines.append("")
    if j["notes"]:
        lines += ["## Notes", ""] + [f"- {n}" for n in j["notes"]] + [""]
    return "\n".join(lines)


def to_html(d) -> str:
    md = to_markdown(d)
    png = _plot_png(d)
    body = "<pre style='white-space:pre-wrap;font-family:monospace'>" + html.escape(md) + "</pre>"
    img = (f"<h2>Residuals against each mechanism's signature, before (o, baseline) and after (x, that mechanism "
           f"fitted)</h2><img alt='residual plots' src='data:image/png;base64,{png}'/>")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>dtrs diagnosis</title></head><body>"
            + body + img + "</body></html>")


def write(d, out: str | Path) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    j = to_dict(d)
    atomic_write_text(out / "diagnosis.json", json.dumps(j, indent=1))
    atomic_write_text(out / "diagnosis.md", to_markdown(d))
    atomic_write_text(out / "diagnosis.html", to_html(d))
    return j
