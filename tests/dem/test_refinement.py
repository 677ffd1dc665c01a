"""Refinement over the shipped file's three calibrated levels, read from the calibration's own history.

Nothing is rerun: the numbers are what `dtrs calibrate dem` measured at each level and wrote into
dem/params/default.json (provenance.history.<level>.result). The targets are the lab's (Chen et al.
2018, Tables 1-3, dem.calibrate.TARGETS / DIAMOND_TARGETS) and the tolerances the calibration's own
(dem.calibrate: E_TOL on the bending modulus, 2 % on the strengths). docs/validation.md
and Verification / Refinement, has the tables these tests guard.
"""
import pytest

from dem import calibrate as C
from dem import params as P

LEVELS = ("coarse", "default", "fine")
#: a refinement step "converges" when it changes the reading by less than this and by less than half
#: the step before it. 10 %: about the packing-to-packing scatter of the segment's TRS at default
#: (8 %, three packings, docs/validation.md) and three times its stiffness scatter (3.5 %)
STEP_TOL = 0.10


def _history():
    doc, _ = P.load(None)
    hist = doc["provenance"]["history"]
    missing = [lvl for lvl in LEVELS if lvl not in doc["levels"] or "result" not in (hist.get(lvl) or {})]
    assert not missing, f"levels {missing} are not calibrated in the shipped file"
    return hist


def _converges(values):
    """(last step's relative change, previous step's) and whether the sequence converges by STEP_TOL."""
    prev = abs(values[1] / values[0] - 1)
    last = abs(values[2] / values[1] - 1)
    return last, prev, last < STEP_TOL and last < 0.5 * prev


@pytest.mark.parametrize("level", LEVELS)
def test_each_level_meets_its_fitted_targets(level):
    hist = _history()[level]
    res = hist["result"]
    assert res["e_app_pin_travel_elastic_gpa"] == pytest.approx(C.TARGETS["e_gpa"], rel=C.E_TOL)
    assert res["trs_mpa"] == pytest.approx(C.TARGETS["trs_mpa"], rel=0.02)
    assert res["grit_h230_n"] == pytest.approx(C.TARGETS["grit_h230_n"], rel=0.02)
    dia = hist["diamond"]["result"]
    assert dia["e_gpa"] == pytest.approx(C.DIAMOND_TARGETS["e_gpa"], rel=0.01)    # E fitted to half the tolerance
    assert dia["nu"] == pytest.approx(C.DIAMOND_TARGETS["nu"], rel=0.02)
    assert dia["ucs_mpa"] == pytest.approx(C.DIAMOND_TARGETS["ucs_mpa"], rel=0.02)


def test_stiffness_converges_under_refinement():
    """From the calibration history: the segment's stiffness (Table 5, seed 0) on pin travel converges
    (:func:`_converges`), and the matrix bar's midspan gauge (its pin-travel E is fitted at every level, so
    this is the check of a second reading) spreads less than 2 % over the levels."""
    hist = _history()
    seg = [hist[lvl]["result"]["segment"]["stiffness_pin_travel_n_per_mm"] for lvl in LEVELS]
    last, prev, ok = _converges(seg)
    assert ok, f"segment stiffness {seg} N/mm: last step {last:.1%}, the one before {prev:.1%}"
    gauge = [hist[lvl]["result"]["stiffness_midspan_gauge_n_per_mm"] for lvl in LEVELS]
    assert max(gauge) / min(gauge) - 1 < 0.02, gauge


@pytest.mark.xfail(strict=True, reason="brittle bonds make the bar and the segment weakest links: the segment's "
                   "TRS reads 532 / 699 / 619 MPa at coarse / default / fine (seed 0; lab 786), -11.6 % in the "
                   "last step (docs/validation.md). Strict: should it converge, this test says so")
def test_segment_trs_converges_under_refinement():
    hist = _history()
    trs = [hist[lvl]["result"]["segment"]["trs_mpa"] for lvl in LEVELS]
    last, prev, ok = _converges(trs)
    assert ok, f"segment TRS {trs} MPa: last step {last:.1%}, the one before {prev:.1%}"
