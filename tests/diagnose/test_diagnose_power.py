"""What the stored cases can tell apart (compare.diagnose.stats.separability on tests/diagnose/data/fem_runs.json).

The planted truths (the full FEM with each mechanism at its hidden value) against the null and against every
mechanism's surrogate, noise-free, at the planted tests' sigma (1 % measurement noise and the runs' jitter). The
numbers these tests pin are the reasons docs/diagnosis.md gives for the planted tests' verdicts."""

import numpy as np
from scipy.stats import chi2

from compare.diagnose import stats

REL_NOISE = 0.01  # as in test_diagnose_planted.py
BOTH = ("trs_mpa", "stiffness_n_per_mm")


def _table(st):
    sigma = np.sqrt((REL_NOISE * st.b) ** 2 + (st.jitter_rel() * st.b) ** 2)
    truth = {m: st.hidden(m) for m in st.data["hidden"] if st.hidden(m) is not None}
    return stats.separability(truth, st.b, sigma, st.surrogates())


def _nearest(r, a):
    others = {m: v for m, v in r["mimic"][a].items() if m != a}
    m = min(others, key=others.get)
    return m, others[m]


def test_separability_basics(stored):
    r = _table(stored)
    assert len(r["detect"]) == 7
    for a, row in r["mimic"].items():
        # the grid holds the null: no mechanism fits worse than the baseline; all misfits are chi2s
        assert all(0.0 <= v <= r["detect"][a] + 1e-9 for v in row.values()), (a, row)


def test_twelve_cases_see_every_mechanism(stored):
    """On the twelve TRS rows every planted effect is far beyond the scatter (the grain size, face distance and
    clustering of the cases give each mechanism something to act on), and size_dependent_interface, stiff_matrix,
    tensile_face_grains and clustered_grains are reproduced by no other mechanism within ten times the ambiguity
    bar."""
    r = _table(stored)
    bar = stats.AMBIGUOUS_DCHI2
    assert all(d > 5 * chi2.ppf(0.95, len(stored.b)) for d in r["detect"].values()), r["detect"]
    for a in ("size_dependent_interface", "stiff_matrix", "tensile_face_grains", "clustered_grains"):
        assert _nearest(r, a)[1] > 10 * bar, (a, _nearest(r, a))


def test_trs_rows_barely_tell_the_halo_from_the_shear_weak_interface(stored):
    """porous_halo and shear_weak_interface both weaken every interface; on TRS rows each is the other's nearest
    mimic, within a few times the ambiguity bar (noisy data then come out 'ambiguous')."""
    r = _table(stored)
    bar = stats.AMBIGUOUS_DCHI2
    m, v = _nearest(r, "shear_weak_interface")
    assert m == "porous_halo" and v < 3 * bar, (m, v)
    m, v = _nearest(r, "porous_halo")
    assert m == "shear_weak_interface" and v < 10 * bar, (m, v)


def test_stiffness_rows_tell_the_halo_from_the_shear_weak_interface(stored):
    """With each case's bend stiffness as a second row the two separate: the shear-weak interface starts to
    debond early and lowers the FEM's stiffness (a secant up to the first damage) by 5-13 %, the halo by 0-4 %."""
    r = _table(stored.subset(quantities=BOTH))
    bar = stats.AMBIGUOUS_DCHI2
    assert r["mimic"]["porous_halo"]["shear_weak_interface"] > 10 * bar
    assert r["mimic"]["shear_weak_interface"]["porous_halo"] > 10 * bar
