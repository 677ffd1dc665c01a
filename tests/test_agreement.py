"""Agreement measures against closed forms."""

import numpy as np
import pytest

from cases import ResultError, ResultRecord
from compare.agreement import (d_trs_pct, debond_jaccard, path_distance, rank_agreement, stiffness_difference,
                               trend)


def rec(stiffness, definition="load_pin_travel", solver="dem"):
    return ResultRecord(test="bend", solver=solver, case="matrix", resolution="coarse", layout_hash="x",
                        thickness_mm=12.0, stiffness_n_per_mm=stiffness, stiffness_definition=definition)


def test_stiffness_difference_needs_same_definition():
    assert stiffness_difference(rec(110.0), rec(100.0, solver="fem")) == pytest.approx(0.1)
    with pytest.raises(ResultError, match="definitions differ"):
        stiffness_difference(rec(110.0), rec(100.0, "midspan_gauge"))


def test_path_distance_of_parallel_and_identical_paths():
    a = [[15.0, 0.0], [15.0, 6.0]]
    assert path_distance(a, a).mean_mm == pytest.approx(0.0, abs=1e-12)
    d = path_distance(a, [[15.3, 0.0], [15.3, 6.0]])
    assert d.mean_mm == pytest.approx(0.3) and d.hausdorff_mm == pytest.approx(0.3)
    # a path that stops half way: the missing half counts in the Hausdorff distance
    half = path_distance(a, [[15.0, 0.0], [15.0, 3.0]])
    assert half.hausdorff_mm == pytest.approx(3.0, abs=0.03)
    assert 0.0 < half.mean_mm < half.hausdorff_mm


def test_path_distance_of_a_kinked_path():
    straight = [[15.0, 0.0], [15.0, 6.0]]
    kinked = [[15.0, 0.0], [15.0, 3.0], [16.0, 6.0]]
    d = path_distance(straight, kinked, step_mm=0.001)
    # the kinked leg leaves the straight path linearly to 1 mm: mean over both ways is analytic
    length_kink = np.hypot(1.0, 3.0)
    mean_kinked_to_straight = (0.0 * 3.0 + 0.5 * length_kink) / (3.0 + length_kink)
    mean_straight_to_kinked = np.mean(np.where(np.linspace(0, 6, 6001) <= 3, 0.0,
                                               (np.linspace(0, 6, 6001) - 3) / 3 * 1.0 * 3 / length_kink))
    assert d.mean_mm == pytest.approx(0.5 * (mean_kinked_to_straight + mean_straight_to_kinked), rel=2e-3)
    assert d.hausdorff_mm == pytest.approx(1.0, rel=1e-3)


def test_jaccard_and_d_trs():
    assert debond_jaccard([1, 2, 3], [2, 3, 4]) == pytest.approx(0.5)
    assert debond_jaccard([], []) == 1.0
    # Table 7 of the paper: D1 788 MPa against sigma0 1046 MPa -> 24.7 %
    assert d_trs_pct(788.0, 1046.0) == pytest.approx(24.67, abs=0.01)


def test_trend_and_ranks():
    l_total = np.array([77.0, 154.0, 231.0, 308.0])
    t = trend(l_total, 0.1 * l_total + 2.0)
    assert t.slope == pytest.approx(0.1) and t.slope_stderr == pytest.approx(0.0, abs=1e-12)
    assert rank_agreement([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert rank_agreement([1, 2, 3, 4], [40, 30, 20, 10]) == pytest.approx(-1.0)
    with pytest.raises(ResultError):
        trend([1, 2], [1, 2])
