"""The diamond family's calibration (Table 2) by compression of a diamond block, and its record."""

import copy

import pytest

from dem import params as P
from dem.calibrate import DIAMOND_TARGETS, calibrate_diamond


def test_diamond_block_calibration_reaches_table2_from_table4():
    """From Table 4's diamond values (E 901 GPa, nu 0.073, UCS 11.9 GPa on the coarse 3 mm block) the
    three fits reach Table 2 (E 940 GPa, nu 0.095, UCS 4853 MPa) within their tolerances: nu and UCS
    2 % (solve_scale's tol), E 1 % (half of it). About 10 s at coarse."""
    level = copy.deepcopy(P.starting_params()["levels"]["coarse"])
    before = copy.deepcopy(level["diamond"])
    hist = calibrate_diamond("coarse", level, log=lambda *a: None)
    res = hist["result"]
    assert res["e_gpa"] == pytest.approx(DIAMOND_TARGETS["e_gpa"], rel=0.01)
    assert res["nu"] == pytest.approx(DIAMOND_TARGETS["nu"], rel=0.02)
    assert res["ucs_mpa"] == pytest.approx(DIAMOND_TARGETS["ucs_mpa"], rel=0.02)
    # the fitted values are the level's now, and the other families were not touched
    assert level["diamond"] == res["values"] and level["diamond"] != before
    start = P.starting_params()["levels"]["coarse"]
    assert level["matrix"] == start["matrix"] and level["boundary"] == start["boundary"]
    # the first measured iterate is Table 4's value: the fit had something to do
    assert abs(hist["nu"][0]["nu"] / DIAMOND_TARGETS["nu"] - 1) > 0.1
