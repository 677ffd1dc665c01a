"""Effects hidden in synthetic measured data made with the full extended FEM (stored runs).

The data: for each case of tests/diagnose/data/fem_runs.json, the FEM's TRS with a mechanism at
a value the pipeline never sees (``hidden``; not on the screening grid), plus measurement noise of
REL_NOISE of the value (the standard error of 10 specimens at a 3 % coefficient of variation,
3 / sqrt(10) ~ 1 %). The pipeline's sigma adds the runs' numerical noise, measured by the stored
jitter runs (a physically negligible perturbation of every case). The pipeline gets the baseline,
the surrogates from the grid runs and the layouts' features; it must name the mechanism and cut
the held-out error at least in half. Redrawing the noise reuses the stored runs, so many draws are cheap.
"""

import numpy as np
import pytest
from scipy.stats import binom

from compare.diagnose import stats

REL_NOISE = 0.01
BOOT = 200
#: test-own seeds (not used elsewhere)
SEED = 190_421


def _data(stored, truth, seed):
    """Measured values with noise, and the total sigma the pipeline gets: the measurement's and the
    runs' numerical noise (the stored jitter runs), as the CLI would from a refinement."""
    rng = np.random.default_rng(seed)
    s_meas = REL_NOISE * truth
    y = truth + s_meas * rng.standard_normal(truth.size)
    return y, np.sqrt(s_meas**2 + (stored.jitter_rel() * stored.b) ** 2), rng


def _diagnose(stored, y, sigma, rng, gain=True):
    surr = stored.surrogates()
    sel = stats.select(y, stored.b, sigma, surr, stored.features, rng, BOOT)
    out = {"sel": sel}
    if gain:
        out["gain"] = stats.held_out_gain(y, stored.b, sigma, surr, stored.features, rng, BOOT)
    return out


def test_stored_runs_sane(stored):
    assert not stored.errors, stored.errors
    assert len(stored.cases) >= 8
    assert stored.outside() is not None and stored.jitter_rel() is not None
    assert len(stored.surrogates()) >= 1


#: planted mechanisms the pipeline does not find on the twelve cases, with what was measured
#: (tests/diagnose/data/fem_runs.json; docs/diagnosis.md, "Tests"). None is strict: each outcome sits at a
#: threshold (an ambiguity bar, a gain near one half, a remaining-discrepancy p near alpha) and may flip with
#: floating-point detail or another noise draw.
STRICT: set[str] = set()
KNOWN_MISSES: dict[str, str] = {
    "thermal_residual": "named in all 12 folds, but the held-out RMSE only 42.2 -> 22.2 MPa (0.525): the FEM's TRS "
                        "is not monotone in the misfit strain (r50-550: -7.8 / -1.1 / -0.2 % at 0.0063 / 0.0095 / "
                        "0.0126), so the three-node surrogate misses between its nodes",
    "porous_halo": "ambiguous: shear_weak_interface or porous_halo (scores 0.88 / 0.87): on TRS rows both weaken "
                   "every interface and their signatures differ by a few scatters only (noise-free mimic 10.9)",
    "shear_weak_interface": "ambiguous: shear_weak_interface or porous_halo (noise-free mimic of halo 2.8); the "
                            "held-out RMSE 151.9 -> 35.9 MPa",
    "clustered_grains": "outside the catalogue: clustered_grains scores 0.84 (p = 0.005) but its fit leaves chi2 = "
                        "21.4 on 11 dof (p = 0.03): the FEM's TRS is not monotone in the strength factor "
                        "(cluster-face: -3.0 / -4.8 / -2.1 % at 0.05 / 0.2 / 0.5), a miss of 3 sigma on that row",
}
MECHANISMS = ["thermal_residual", "porous_halo", "size_dependent_interface", "shear_weak_interface", "stiff_matrix",
              "tensile_face_grains", "clustered_grains"]


#: the same planted data with each case's bend stiffness as a second row (a bend test measures both); the FEM's
#: stiffness is a secant up to the first damage (fem/record.py), so it reads when damage starts. Held-out error:
#: the RMS of (y - prediction) / baseline over the rows (the two quantities have different units)
KNOWN_MISSES_WITH_STIFFNESS: dict[str, str] = {
    "thermal_residual": "named in all 24 folds, held-out relative RMSE 2.98 -> 1.59 % (0.53): the TRS surrogate "
                        "misses between its nodes, as on the TRS rows",
    "shear_weak_interface": "outside the catalogue: shear_weak_interface scores 0.80 (p = 0.005), its fit leaves "
                            "chi2 = 42 on 23 dof (p = 0.009): the FEM's stiffness is not monotone in the shear ratio "
                            "(cluster-deep: -13.7 / -6.0 / -6.0 % at 0.1 / 0.3 / 0.55)",
    "clustered_grains": "outside the catalogue: clustered_grains scores 0.92 (p = 0.005), its fit leaves chi2 = 38.8 "
                        "on 23 dof (p = 0.02): the FEM's response is not monotone in the strength factor",
}


def _planted(stored, mech):
    truth = stored.hidden(mech)
    if truth is None or mech not in stored.surrogates():
        pytest.skip(f"fem_runs.json holds no complete runs of {mech} yet (make_fem_runs.py was cut short)")
    y, sigma, rng = _data(stored, truth, SEED + 10 * sorted(stored.data["hidden"]).index(mech))
    r = _diagnose(stored, y, sigma, rng)
    sel = r["sel"]
    # named, not "ambiguous: A or B" (an ambiguous selection carries its best-scoring member as cause)
    assert sel.kind == "named" and sel.cause == mech, (sel.verdict, [(c.name, round(c.score, 3), c.p_value)
                                                                     for c in sel.candidates])
    return y, r["gain"]


@pytest.mark.slow
@pytest.mark.parametrize("mech", [pytest.param(m, marks=pytest.mark.xfail(strict=m in STRICT, reason=KNOWN_MISSES[m]))
                                  if m in KNOWN_MISSES else m for m in MECHANISMS])
def test_planted_mechanism_is_named_and_gain_halved(stored, mech):
    _, (rb, re_, folds, _) = _planted(stored, mech)
    assert re_ <= 0.5 * rb, (rb, re_, folds)


@pytest.mark.slow
@pytest.mark.parametrize("mech", [pytest.param(m, marks=pytest.mark.xfail(reason=KNOWN_MISSES_WITH_STIFFNESS[m]))
                                  if m in KNOWN_MISSES_WITH_STIFFNESS else m for m in MECHANISMS])
def test_planted_mechanism_with_stiffness_rows(stored, mech):
    st = stored.subset(quantities=("trs_mpa", "stiffness_n_per_mm"))
    y, (_, _, folds, pred) = _planted(st, mech)
    rel_b = np.sqrt(np.mean(((y - st.b) / st.b) ** 2))
    rel_e = np.sqrt(np.mean(((y - pred) / st.b) ** 2))
    assert rel_e <= 0.5 * rel_b, (rel_b, rel_e, folds)


def test_noise_only_names_nothing(stored):
    y, sigma, rng = _data(stored, stored.b, SEED + 1)
    sel = _diagnose(stored, y, sigma, rng, gain=False)["sel"]
    assert sel.cause is None and sel.kind in ("none", "outside"), sel.verdict


def test_effect_outside_the_catalogue(stored):
    truth = stored.outside()
    y, sigma, rng = _data(stored, truth, SEED + 2)
    sel = _diagnose(stored, y, sigma, rng, gain=False)["sel"]
    assert sel.discrepancy
    assert sel.kind == "outside" and sel.cause is None, sel.verdict


@pytest.mark.slow
def test_false_positive_rate_over_noise_seeds(stored):
    """Noise-only data sets over many seeds: the share that names a cause stays at the promised level."""
    draws, boot = 100, 100
    named = 0
    for k in range(draws):
        y, sigma, rng = _data(stored, stored.b, SEED + 1000 + k)
        sel = stats.select(y, stored.b, sigma, stored.surrogates(), stored.features, rng, boot)
        named += sel.cause is not None
    # one-sided binomial bound: with a true rate ALPHA, more than this many in 100 happens with p < 0.001
    assert named <= binom.ppf(0.999, draws, stats.ALPHA), named


def test_adaptive_screening_keeps_the_verdicts(stored):
    """--screen adaptive (the default): a first selection on the far-end (two-node) surrogates picks the leading
    candidates, and only they get the rest of the grid. On every planted data set the planted mechanism, where
    it has an effect, is among them, and the verdict is the full grid's: the same kind, the same named cause,
    and where ambiguous the planted mechanism among those not told apart (planted shear_weak_interface: "shear or
    face" adaptive, "halo or shear or face" with the full grid)."""
    from cases.mechanisms import MECHANISMS as CATALOGUE
    from compare.diagnose.pipeline import leading_candidates
    from compare.diagnose.screen import SCREEN_GRID, Surrogate

    full = stored.surrogates()
    far = {}
    for m, s in full.items():
        keep = [i for i, t in enumerate(s.nodes) if t in (CATALOGUE[m].fitted.null, float(SCREEN_GRID[m][-1]))]
        far[m] = Surrogate(m, s.nodes[keep], s.rel[keep])
    for mech in MECHANISMS + [None]:
        truth = stored.b if mech is None else stored.hidden(mech)
        seed = SEED + 1 if mech is None else SEED + 10 * sorted(stored.data["hidden"]).index(mech)
        y, sigma, rng = _data(stored, truth, seed)
        lead = leading_candidates(stats.select(y, stored.b, sigma, far, stored.features, rng, BOOT))
        if mech is not None and np.max(np.abs(truth / stored.b - 1)) > 0.05:
            assert mech in lead, (mech, lead)
        adaptive = {m: full[m] if m in lead else far[m] for m in full}
        a = stats.select(y, stored.b, sigma, adaptive, stored.features, np.random.default_rng(seed), BOOT)
        f = stats.select(y, stored.b, sigma, full, stored.features, np.random.default_rng(seed), BOOT)
        assert a.kind == f.kind, (mech, lead, a.verdict, f.verdict)
        if f.kind == "named":
            assert a.cause == f.cause, (mech, lead, a.verdict, f.verdict)
        if f.kind == "ambiguous":   # the same planted mechanism among the ones not told apart
            assert mech in set(a.ambiguous_with) | {a.cause} and mech in set(f.ambiguous_with) | {f.cause}
