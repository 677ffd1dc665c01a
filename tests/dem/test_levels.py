"""dem.levels: the drift and refinement tables read from a parameter file's own history."""
import copy
import json

import pytest

from dem import params as P
from dem.levels import main, report


def _doc():
    doc = P.starting_params(("coarse", "default"))
    doc["levels"]["default"]["matrix"]["pb_tensile_pa"] = 1.5 * doc["levels"]["coarse"]["matrix"]["pb_tensile_pa"]
    doc["provenance"] = {"history": {"coarse": {"result": {"trs_mpa": 1120.0 * 0.9,
                                                          "segment": {"trs_mpa": 786.0}}},
                                     "default": {"result": {"trs_mpa": 1120.0}}}}
    return doc


def test_report_gives_the_drift_ratio_and_the_errors():
    text = report(_doc())
    row = next(line for line in text.splitlines() if line.startswith("| matrix sigma_pb"))
    assert "(x1.500)" in row                                  # the planted drift
    row = next(line for line in text.splitlines() if line.startswith("| matrix TRS"))
    assert "1008 (-10.0 %)" in row and "1120 (+0.0 %)" in row
    row = next(line for line in text.splitlines() if line.startswith("| Table 5 segment TRS"))
    assert row.count("-") >= 1 and "786 (+0.0 %)" in row      # default has no segment result: "-"
    row = next(line for line in text.splitlines() if line.startswith("| matrix E_c"))
    assert "(x1.000)" in row                                  # no drift planted, none reported


def test_main_reads_a_file_and_names_a_bad_one(tmp_path, capsys):
    f = tmp_path / "p.json"
    f.write_text(json.dumps(_doc()))
    assert main([str(f)]) == 0
    assert "Drift of the calibrated micro-parameters" in capsys.readouterr().out
    assert main([str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err


def test_grit_table_lists_every_run_and_the_means():
    from dem.levels import grit_table
    doc = _doc()
    runs = [{"angle_deg": a, "critical_force_n": 10.0 + a, "critical_by": "drop", "n_boundary_bonds": 20 + k}
            for k, a in enumerate((0.0, 30.0))]
    doc["provenance"]["history"]["coarse"]["result"]["grit_h230"] = {
        "mean_n": 25.0, "std_all_n": 15.0, "per_seed": {"0": {"mean_n": 25.0, "std_n": 15.0, "per_angle": runs}}}
    text = grit_table(doc, "coarse")
    assert "| 230 um | 0 | 10.0 d | 40.0 d | 25.0 | 15.0 | 20-21 |" in text
    assert "**25.0**" in text and "280 um" not in text


def test_packing_standard_error_is_over_packing_means():
    """Three packings with means 40 / 60 / 80 N: std 20, standard error 20 / sqrt(3); one packing: none."""
    from dem.levels import packing_standard_error
    assert packing_standard_error([40.0, 60.0, 80.0]) == pytest.approx(20.0 / 3**0.5)
    assert packing_standard_error([50.0]) is None
