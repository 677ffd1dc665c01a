"""The statistics of the diagnosis against brute force and library references (no model runs)."""

import numpy as np
import pytest
from scipy.stats import chi2
from sklearn.linear_model import Ridge

from compare.diagnose import stats
from compare.diagnose.screen import Surrogate


def _problem(seed=3, n=7):
    rng = np.random.default_rng(seed)
    b = rng.uniform(800, 1100, n)
    sigma = rng.uniform(0.01, 0.03, n) * b
    feats = rng.normal(size=(n, 3))
    y = b * (1 + rng.normal(0, 0.03, n))
    return rng, y, b, sigma, feats


def test_discrepancy_test_is_the_chi2_tail():
    _, y, b, sigma, _ = _problem()
    c, p = stats.discrepancy_test(y, b, sigma)
    assert c == pytest.approx(np.sum(((y - b) / sigma) ** 2))
    assert p == pytest.approx(chi2.sf(c, len(y)))


def test_catch_all_loo_matches_sklearn_ridge_refits():
    _, y, b, sigma, feats = _problem()
    got = stats.catch_all_loo(y, b, sigma, feats)
    n = len(y)
    x = (feats - feats.mean(0)) / feats.std(0)
    q = (y - b) / b
    w = (b / sigma) ** 2
    w = w / w.mean()
    want = np.empty(n)
    for i in range(n):
        k = np.arange(n) != i
        m = Ridge(alpha=stats.RIDGE_ALPHA).fit(x[k], q[k], sample_weight=w[k])
        want[i] = ((y[i] - b[i] * (1 + m.predict(x[i:i + 1])[0])) / sigma[i]) ** 2
    # sklearn centres with the weights of the training rows and leaves the intercept unpenalised, as we do
    assert np.allclose(got, want, rtol=1e-8)


def test_mechanism_loo_matches_brute_force():
    rng, y, b, sigma, _ = _problem()
    nodes = np.array([0.0, 0.5, 1.0])
    rel = np.outer(nodes**1.3, rng.normal(-0.1, 0.05, len(y)))
    s = Surrogate("x", nodes, rel)
    got = stats.loo_misfit(y, b, sigma, s.on_grid)
    want = []
    for i in range(len(y)):
        k = np.arange(len(y)) != i
        sse = [np.sum(((y[k] - b[k] * (1 + d[k])) / sigma[k]) ** 2) for d in s.on_grid]
        d = s.on_grid[int(np.argmin(sse))]
        want.append(((y[i] - b[i] * (1 + d[i])) / sigma[i]) ** 2)
    assert np.allclose(got, want)


def test_exact_mechanism_is_named_and_gain_measured():
    rng, _, b, sigma, feats = _problem(n=8)
    nodes = np.array([0.0, 0.5, 1.0])
    sig_a = rng.normal(-0.15, 0.08, 8)
    sig_b = rng.normal(0.0, 0.1, 8)
    surr = {"a": Surrogate("a", nodes, np.outer(nodes, sig_a)), "b": Surrogate("b", nodes, np.outer(nodes, sig_b))}
    y = b * (1 + 0.7 * sig_a) + sigma * rng.standard_normal(8) * 0.3
    sel = stats.select(y, b, sigma, surr, feats, rng, bootstrap=200)
    assert sel.cause == "a" and sel.kind == "named"
    rb, re_, folds, _ = stats.held_out_gain(y, b, sigma, surr, feats, rng, bootstrap=200)
    assert re_ < 0.5 * rb
