"""What the stored cases can tell apart (compare.diagnose.stats.separability on tests/diagnose/data/fem_runs.json).

The planted truths (the full FEM with each mechanism at its hidden value) against the null and against every
mechanism's surrogate, noise-free, at the planted tests' sigma (1 % measurement noise and the runs' jitter). The
numbers these tests pin are the reasons docs/diagnosis.md gives for the planted tests' expected failures."""

import numpy as np

from compare.diagnose import stats

FOUR = ["r25-550", "r50-550", "mix-550-270", "row-face"]
SIX = FOUR + ["r60-800", "r35-700"]
REL_NOISE = 0.01  # as in test_diagnose_planted.py


def _table(st):
    sigma = np.sqrt((REL_NOISE * st.b) ** 2 + (st.jitter_rel() * st.b) ** 2)
    truth = {m: st.hidden(m) for m in st.data["hidden"] if st.hidden(m) is not None}
    return stats.separability(truth, st.b, sigma, st.surrogates())


def test_separability_basics(stored_all):
    st = stored_all.subset(FOUR)
    r = _table(st)
    bar = stats.AMBIGUOUS_DCHI2
    for a, row in r["mimic"].items():
        # the grid holds the null: no mechanism fits worse than the baseline; all misfits are chi2s
        assert all(0.0 <= v <= r["detect"][a] + 1e-9 for v in row.values()), (a, row)
    # stiff_matrix is told apart from every other mechanism on these four cases: its planted data fit no other
    assert all(v > 100 * bar for m, v in r["mimic"]["stiff_matrix"].items() if m != "stiff_matrix")
    assert r["mimic"]["stiff_matrix"]["stiff_matrix"] < bar


def test_four_cases_cannot_tell_the_interface_weakenings_apart(stored_all):
    """porous_halo, shear_weak_interface and tensile_face_grains all weaken the interface of the grains on the
    tensile side; on the four cases each of the first two is fitted by the other two within the ambiguity bar
    (the planted tests' 'ambiguous'); size_dependent_interface has no effect there and clustered_grains one at
    the scatter (its detect below the chi2 95 % point of four rows)."""
    from scipy.stats import chi2

    r = _table(stored_all.subset(FOUR))
    bar = stats.AMBIGUOUS_DCHI2
    for a, others in (("porous_halo", ("shear_weak_interface", "tensile_face_grains")),
                      ("shear_weak_interface", ("porous_halo", "tensile_face_grains"))):
        assert r["detect"][a] > 50 * bar                      # a large effect ...
        assert all(r["mimic"][a][b] < bar for b in others)    # ... that the others reproduce
    assert r["detect"]["size_dependent_interface"] < 1e-6
    assert r["detect"]["clustered_grains"] < chi2.ppf(0.95, len(FOUR))


def test_grains_above_550_um_separate_the_size_law(stored_all):
    """Two cases with 800 and 700 um grains (the size law's reference is 550 um) give size_dependent_interface a
    signature no other mechanism reproduces, and tell tensile_face_grains from porous_halo and
    shear_weak_interface; porous_halo and shear_weak_interface stay within the ambiguity bar of each other and
    clustered_grains at the scatter."""
    from scipy.stats import chi2

    r = _table(stored_all.subset(SIX))
    bar = stats.AMBIGUOUS_DCHI2
    size = r["mimic"]["size_dependent_interface"]
    assert r["detect"]["size_dependent_interface"] > 50 * bar
    assert size["size_dependent_interface"] < bar and all(v > bar for m, v in size.items()
                                                           if m != "size_dependent_interface")
    face = r["mimic"]["tensile_face_grains"]
    assert face["porous_halo"] > 2 * bar and face["shear_weak_interface"] > 2 * bar
    assert r["mimic"]["porous_halo"]["shear_weak_interface"] < bar
    assert r["mimic"]["shear_weak_interface"]["porous_halo"] < bar
    assert r["detect"]["clustered_grains"] < chi2.ppf(0.95, len(SIX))
