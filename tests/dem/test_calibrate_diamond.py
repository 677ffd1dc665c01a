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


def test_diamond_only_step_keeps_the_other_levels_and_marks_what_is_uncalibrated(tmp_path):
    """calibrate(only="diamond") on one level of a file this calibration wrote: that level's diamond
    block is fitted, everything else (the other level, the other families) is kept as it was."""
    import json

    from dem.calibrate import calibrate
    doc = P.starting_params(levels=("coarse", "default"))
    doc["provenance"] = {"written_by": "dem.calibrate.calibrate", "history": {"coarse": {"note": "kept"}}}
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    calibrate(path, resolutions=("coarse",), only="diamond", cache_dir=None, log=lambda *a: None)
    new = json.loads(path.read_text())
    # the same parameters (an optional field at its default may be written or left out: params_hash)
    assert P.params_hash(new["levels"]["default"]) == P.params_hash(doc["levels"]["default"])
    assert (P.params_hash({"matrix": new["levels"]["coarse"]["matrix"]})
            == P.params_hash({"matrix": doc["levels"]["coarse"]["matrix"]}))
    assert new["levels"]["coarse"]["diamond"] != doc["levels"]["coarse"]["diamond"]
    hist = new["provenance"]["history"]["coarse"]
    assert hist["note"] == "kept" and hist["diamond"]["result"]["nu"] == pytest.approx(0.095, rel=0.02)
    assert list(new["provenance"]["uncalibrated"]) == ["default.diamond"]
    with pytest.raises(ValueError, match=r"levels \['fine'\] are not in"):
        calibrate(path, resolutions=("fine",), only="diamond", cache_dir=None, log=lambda *a: None)
