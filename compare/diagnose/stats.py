"""The statistics of the diagnosis, on arrays: discrepancy test, out-of-sample scores, the
selection bootstrapped under the null, verdicts and the held-out gain.

Notation (one entry per measured row i = 1..N): y the measured value, b the baseline model's
prediction, sigma the total standard uncertainty sqrt(s_meas^2 + s_num^2 + s_layout^2). A
mechanism m predicts b_i (1 + d_mi(theta)), d from its surrogate (:mod:`compare.diagnose.screen`)
on a grid of theta; fitting theta is a grid search of the weighted misfit

    chi2_m(theta) = sum_i ((y_i - b_i (1 + d_mi(theta))) / sigma_i)^2.

Scores are leave-one-out (LOO): theta refitted without row i, row i predicted; the score is the
fraction of the null's misfit the mechanism removes out of sample,

    score_m = 1 - CV_m / CV_0,   CV_0 = sum_i ((y_i - b_i) / sigma_i)^2.

The catch-all is a ridge regression of the relative residual (y - b) / b on the layout's
features (standardised, with an unpenalised intercept), weighted by (b / sigma)^2, with the same
LOO (exact, from the hat matrix). A mechanism's rows are weighted by sigma combined with its
surrogate's uncertainty (:func:`mechanism_sigma`), its null's misfit too.

False positives over the whole catalogue: the statistic of every mechanism is recomputed on B
parametric-bootstrap replicates y* = b + sigma eps under the null; the family-wise p-value of
mechanism m is the share of replicates whose largest score over the catalogue reaches score_m
(the max-T method, Westfall & Young 1993), so naming any mechanism on noise happens with
probability at most ALPHA. Benjamini-Hochberg adjusted values of the single-mechanism p-values
(statsmodels) are reported beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2 as chi2_dist
from statsmodels.stats.multitest import multipletests

#: the promised family-wise false-positive level of naming a cause
ALPHA = 0.05
#: two mechanisms whose all-data fits differ by less than this in chi2 (one parameter each) are not told
#: apart: Delta AIC < 2, "substantial support" for both (Burnham & Anderson 2002, Sec. 2.6)
AMBIGUOUS_DCHI2 = 2.0
#: ridge penalty of the catch-all, on weights normalised to mean 1 (an effective 2-3 parameters on 12 rows)
RIDGE_ALPHA = 1.0
BOOTSTRAP = 400
CATCH_ALL = "catch_all"


# ---------------------------------------------------------------- basic tests
def discrepancy_test(y, b, sigma) -> tuple[float, float]:
    """(chi2, p) of H0: y_i - b_i ~ N(0, sigma_i^2) independently (no discrepancy beyond the scatter)."""
    z = (np.asarray(y) - np.asarray(b)) / np.asarray(sigma)
    c = float(np.sum(z**2))
    return c, float(chi2_dist.sf(c, z.size))


def misfit_table(y, b, sigma, d_grid):
    """T[..., g, i] = ((y_i - b_i (1 + d_gi)) / sigma_i)^2 for y of shape (..., N), d_grid (G, N)."""
    y = np.asarray(y, float)
    pred = b[None, :] * (1.0 + d_grid)  # (G, N)
    return ((y[..., None, :] - pred) / sigma) ** 2


def fit_grid(y, b, sigma, d_grid, mask=None):
    """Index of the best grid theta over the rows in mask (all by default); y may be (..., N)."""
    t = misfit_table(y, b, sigma, d_grid)
    if mask is not None:
        t = t[..., mask]
    return np.argmin(t.sum(axis=-1), axis=-1)


def loo_misfit(y, b, sigma, d_grid):
    """Per-row LOO misfit ((y_i - pred_i^(-i)) / sigma_i)^2 of a grid-fitted mechanism, (..., N)."""
    t = misfit_table(y, b, sigma, d_grid)  # (..., G, N)
    loo = t.sum(axis=-1, keepdims=True) - t  # misfit without row i, (..., G, N)
    g = np.argmin(loo, axis=-2)  # (..., N)
    return np.take_along_axis(t, g[..., None, :], axis=-2)[..., 0, :]


def _design(features, n):
    x = np.asarray(features, float).reshape(n, -1)
    if x.shape[1]:
        sd = x.std(axis=0)
        x = (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)
    return np.column_stack((np.ones(n), x))


def catch_all_hat(b, sigma, features, alpha=RIDGE_ALPHA):
    """Hat matrix of the catch-all: weighted ridge of q = (y - b) / b on [1, standardised features],
    weights w = (b / sigma)^2 / mean, intercept unpenalised. In the whitened variables
    u = sqrt(w) q, A = sqrt(w) X: u_hat = H u with H = A (A^T A + alpha P)^-1 A^T, P = diag(0, 1, ..., 1)."""
    n = len(b)
    x = _design(features, n)
    w = (b / sigma) ** 2
    w = w / w.mean()
    a = np.sqrt(w)[:, None] * x
    p = np.eye(x.shape[1])
    p[0, 0] = 0.0
    return a @ np.linalg.solve(a.T @ a + alpha * p, a.T), np.sqrt(w)


def catch_all_loo(y, b, sigma, features, alpha=RIDGE_ALPHA):
    """Per-row LOO misfit ((y_i - pred_i^(-i)) / sigma_i)^2 of the catch-all, (..., N) like y.

    Exact leave-one-out of a linear smoother from one fit: e_loo,i = e_i / (1 - H_ii) (the PRESS
    residual; Allen 1974, Technometrics 16:125), in the whitened variables of :func:`catch_all_hat`;
    tests/diagnose check it against scikit-learn's Ridge refitted without each row."""
    y = np.asarray(y, float)
    h, sw = catch_all_hat(b, sigma, features, alpha)
    u = sw * (y - b) / b  # (..., N)
    e = u - u @ h.T
    lev = 1.0 - np.diag(h)
    if np.any(lev < 1e-9):  # a row the fit reproduces whatever its value (too few rows): no LOO score
        return np.full(np.shape(y), np.nan)
    e_loo = e / lev
    # back from the whitened relative residual to (y - pred) / sigma: q = u / sqrt(w), y - pred = b q
    return (e_loo / sw * b / sigma) ** 2


def catch_all_fit(y, b, sigma, features, alpha=RIDGE_ALPHA):
    """The catch-all fitted on all rows: its prediction b (1 + q_hat) per row."""
    h, sw = catch_all_hat(b, sigma, features, alpha)
    u = sw * (np.asarray(y, float) - b) / b
    return b * (1.0 + (h @ u) / sw)


# ----------------------------------------------------------------- selection
@dataclass
class Candidate:
    name: str
    score: float  # 1 - CV_m / CV_0 (out of sample)
    p_value: float  # family-wise (max-T over the catalogue), bootstrap under the null
    p_single: float  # this mechanism alone, bootstrap under the null
    p_bh: float = float("nan")  # Benjamini-Hochberg adjusted p_single
    fitted: dict = field(default_factory=dict)
    chi2_fit: float = float("nan")  # all-data fit
    pred: np.ndarray | None = None  # all-data fitted prediction


@dataclass
class Selection:
    chi2: float
    p_discrepancy: float
    discrepancy: bool
    candidates: list[Candidate]
    catch_all: Candidate
    cause: str | None
    verdict: str
    kind: str  # "named" / "ambiguous" / "none" / "outside"
    ambiguous_with: list[str] = field(default_factory=list)
    chi2_after: float = float("nan")
    p_after: float = float("nan")


def mechanism_sigma(b, sigma, surrogate):
    """sigma of the rows for one mechanism: the rows' own and its surrogate's, sqrt(sigma^2 + (b e)^2)."""
    return np.sqrt(sigma**2 + (b * surrogate.error) ** 2)


def _scores(y, b, sigma, surrogates, features):
    """score per mechanism (dict) and for the catch-all; y may carry leading replicate axes. Each
    mechanism's misfits, its null's included, are weighted by its own sigma (mechanism_sigma)."""
    y = np.asarray(y)
    out = {}
    for m, s in surrogates.items():
        sm = mechanism_sigma(b, sigma, s)
        cv0 = np.sum(((y - b) / sm) ** 2, axis=-1)
        out[m] = 1.0 - loo_misfit(y, b, sm, s.on_grid).sum(axis=-1) / cv0
    cv0 = np.sum(((y - b) / sigma) ** 2, axis=-1)
    ca = 1.0 - catch_all_loo(y, b, sigma, features).sum(axis=-1) / cv0 if features is not None else None
    return out, ca


def separability(truth: dict, b, sigma, surrogates: dict) -> dict:
    """How well rows with these sigma tell each planted effect from the baseline and from every other mechanism,
    noise-free (the expected misfits; noise adds about one per row to each):

        detect[A]  = sum_i ((t_Ai - b_i) / sigma_i)^2                        (the null's misfit of truth t_A)
        mimic[A][B] = min_theta sum_i ((t_Ai - b_i (1 + d_Bi(theta))) / sigma_i)^2

    ``truth``: mechanism -> the values the full model gives with it (one per row). A mimic below
    AMBIGUOUS_DCHI2 (B weighted by its surrogate error too, as in the fit) means B fits A's data about as well
    as A itself can: the rows cannot tell them apart (the
    verdict's "ambiguous"); a detect of the order of the rows' count means the effect is at the scatter."""
    b, sigma = np.asarray(b, float), np.asarray(sigma, float)
    out = {"detect": {}, "mimic": {}}
    for a, t in truth.items():
        t = np.asarray(t, float)
        out["detect"][a] = float(np.sum(((t - b) / sigma) ** 2))
        out["mimic"][a] = {m: float(misfit_table(t, b, mechanism_sigma(b, sigma, s), s.on_grid).sum(axis=-1).min())
                           for m, s in surrogates.items()}
    return out


def select(y, b, sigma, surrogates: dict, features, rng, bootstrap=BOOTSTRAP, alpha=ALPHA) -> Selection:
    """The whole selection on rows (y, b, sigma): discrepancy test, scores, bootstrap, verdict."""
    y, b, sigma = (np.asarray(a, float) for a in (y, b, sigma))
    n = y.size
    chi2, p_disc = discrepancy_test(y, b, sigma)
    obs, obs_ca = _scores(y, b, sigma, surrogates, features)
    ystar = b + sigma * rng.standard_normal((bootstrap, n))
    boot, boot_ca = _scores(ystar, b, sigma, surrogates, features)
    names = list(surrogates)
    bm = np.column_stack([boot[m] for m in names]) if names else np.zeros((bootstrap, 0))
    bmax = bm.max(axis=1) if names else np.zeros(bootstrap)
    cands = []
    for k, m in enumerate(names):
        s = surrogates[m]
        sm = mechanism_sigma(b, sigma, s)
        g = int(fit_grid(y, b, sm, s.on_grid))
        pred = b * (1.0 + s.on_grid[g])
        prof = misfit_table(y, b, sm, s.on_grid).sum(axis=-1)
        inside = s.grid[prof <= prof[g] + 1.0]  # profile chi2 + 1: one standard error (one parameter)
        fitted = {"theta": float(s.grid[g]), "lower": float(inside.min()), "upper": float(inside.max()),
                  "grid_span": [float(s.grid[0]), float(s.grid[-1])],
                  "at_grid_edge": bool(g in (0, len(s.grid) - 1))}
        cands.append(Candidate(m, float(obs[m]), float((1 + np.sum(bmax >= obs[m])) / (bootstrap + 1)),
                               float((1 + np.sum(bm[:, k] >= obs[m])) / (bootstrap + 1)), fitted=fitted,
                               chi2_fit=float(prof[g]), pred=pred))
    if cands:
        _, pbh, _, _ = multipletests([c.p_single for c in cands], method="fdr_bh")
        for c, p in zip(cands, pbh):
            c.p_bh = float(p)
    ca_ok = obs_ca is not None and np.isfinite(obs_ca)
    ca = Candidate(CATCH_ALL, float(obs_ca) if ca_ok else float("nan"),
                   float((1 + np.sum(boot_ca >= obs_ca)) / (bootstrap + 1)) if ca_ok else float("nan"),
                   float("nan"))
    return _verdict(chi2, p_disc, cands, ca, n, alpha)


def _verdict(chi2, p_disc, cands, ca, n, alpha) -> Selection:
    disc = p_disc < alpha
    sig = sorted((c for c in cands if c.p_value < alpha), key=lambda c: -c.score)
    cands = sorted(cands, key=lambda c: -c.score)
    sel = Selection(chi2, p_disc, disc, cands, ca, None, "", "none")
    if not sig:
        if disc:
            sel.kind, sel.verdict = "outside", (
                f"outside the catalogue: a discrepancy beyond scatter (chi2 = {chi2:.3g} on {n} rows, "
                f"p = {p_disc:.3g}) that no mechanism explains out of sample at the family-wise level {alpha}")
        else:
            sel.kind, sel.verdict = "none", (f"no discrepancy beyond scatter (chi2 = {chi2:.3g} on {n} rows, "
                                             f"p = {p_disc:.3g}); no mechanism clears the family-wise level {alpha}")
        return sel
    best = sig[0]
    sel.chi2_after = best.chi2_fit
    sel.p_after = float(chi2_dist.sf(best.chi2_fit, max(n - 1, 1)))
    if np.isfinite(ca.score) and ca.score > best.score:
        sel.kind, sel.verdict = "outside", (
            f"outside the catalogue: {best.name} explains {100 * best.score:.0f} % of the misfit out of "
            f"sample, the generic correction in the layout features {100 * ca.score:.0f} %")
        return sel
    if sel.p_after < alpha:
        sel.kind, sel.verdict = "outside", (
            f"outside the catalogue: {best.name} is the best mechanism (score {best.score:.2f}) but leaves a "
            f"discrepancy beyond scatter (chi2 = {best.chi2_fit:.3g} on {n - 1} dof, p = {sel.p_after:.3g})")
        return sel
    twins = [c.name for c in sig[1:] if c.chi2_fit - best.chi2_fit < AMBIGUOUS_DCHI2]
    if twins:
        sel.kind, sel.ambiguous_with = "ambiguous", twins
        sel.cause = best.name
        sel.verdict = "ambiguous: " + " or ".join([best.name] + twins)
        return sel
    sel.kind, sel.cause = "named", best.name
    f = best.fitted
    sel.verdict = (f"{best.name}: theta = {f['theta']:.4g} (profile 1-sigma {f['lower']:.4g} .. {f['upper']:.4g}); "
                   f"out-of-sample score {best.score:.2f}, family-wise p = {best.p_value:.3g}")
    return sel


# ----------------------------------------------------------------- the gain
def held_out_gain(y, b, sigma, surrogates, features, rng, bootstrap=BOOTSTRAP, alpha=ALPHA):
    """LOO over rows with the whole selection redone in every fold: (rmse_baseline, rmse_extended, folds).

    In fold j the selection runs on the other rows; if it names a cause (or an ambiguous pair: its
    best member), theta is fitted on the other rows and row j predicted; otherwise the baseline."""
    y, b, sigma = (np.asarray(a, float) for a in (y, b, sigma))
    n = y.size
    pred = b.copy()
    folds = []
    for j in range(n):
        keep = np.arange(n) != j
        subs = {m: s.subset(keep) for m, s in surrogates.items()}
        sel = select(y[keep], b[keep], sigma[keep], subs, features[keep] if features is not None else None,
                     rng, bootstrap, alpha)
        chosen = sel.cause
        if chosen is not None:
            s = surrogates[chosen]
            sm = mechanism_sigma(b, sigma, s)
            g = int(fit_grid(y[keep], b[keep], sm[keep], s.on_grid[:, keep]))
            pred[j] = b[j] * (1.0 + s.on_grid[g, j])
            folds.append({"held_out": j, "cause": chosen, "theta": float(s.grid[g]), "kind": sel.kind})
        else:
            folds.append({"held_out": j, "cause": None, "theta": None, "kind": sel.kind})
    rmse_b = float(np.sqrt(np.mean((y - b) ** 2)))
    rmse_e = float(np.sqrt(np.mean((y - pred) ** 2)))
    return rmse_b, rmse_e, folds, pred
