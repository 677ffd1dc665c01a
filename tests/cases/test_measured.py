"""Measured-data loader: the shipped paper data and every error path."""

import pytest

from cases import MeasuredDataError
from cases.measured import QUANTITIES, load_measured, lookup, paper_lab, paper_materials, paper_pfc2d

HEADER = "case,quantity,value,std,n,note\n"


def test_paper_lab_data_as_published():
    rows = paper_lab()
    # Table 1, 3, 5 of Chen et al. (2018)
    assert lookup(rows, "matrix", "trs_mpa").value == 1120
    assert lookup(rows, "matrix", "e_gpa").value == 13.8
    assert lookup(rows, "matrix", "ucs_mpa").value == 1681
    assert lookup(rows, "grit-h230", "critical_force_n").value == 70.5
    assert lookup(rows, "grit-h280", "critical_force_n").value == 67.3
    assert lookup(rows, "verify-30-40-c50", "trs_mpa").value == 786
    # the paper publishes no scatter: std stays empty, it is not invented
    assert all(r.std is None for r in rows)
    assert all(r.n == 10 for r in rows)


def test_paper_pfc2d_d_trs_is_consistent_with_its_trs():
    rows = paper_pfc2d()
    sigma0 = lookup(rows, "matrix", "trs_mpa").value
    for d in ("D1", "D2", "D3", "D4"):
        trs = lookup(rows, f"dist-{d}", "trs_mpa").value
        d_trs = lookup(rows, f"dist-{d}", "d_trs_pct").value
        # Table 7 rounds to 0.1 % (D4: (1046 - 916) / 1046 = 12.4 %, printed 12.3 %)
        assert (sigma0 - trs) / sigma0 * 100 == pytest.approx(d_trs, abs=0.15)


def test_paper_materials():
    m = paper_materials()
    assert m["diamond_table2"]["pfc2d"]["e_gpa"] == 940
    assert "source" in m


def test_valid_file_with_specs_and_empty_scatter(tmp_path):
    p = tmp_path / "lab.csv"
    p.write_text("# my lab\n" + HEADER + 'conc-50,trs_mpa,800,35,10,mean\n'
                 '"random:conc_pct=50,size_um=550,seed=3",trs_mpa,790,,1,one bar\n')
    rows = load_measured(p)
    assert rows[0].sem == pytest.approx(35 / 10**0.5)
    assert rows[1].case == "random:conc_pct=50,size_um=550,seed=3" and rows[1].std is None
    assert rows[1].sem is None and rows[1].unit == "MPa"


@pytest.mark.parametrize("body, fragment", [
    ("case,quantity,value,std,n\n", "missing column(s) ['note']"),
    ("case,quantity,value,std,n,note,lab\n", "unknown column(s) ['lab']"),
    (HEADER + "conc-33,trs_mpa,800,,,\n", "line 2, column 'case': case 'conc-33'"),
    (HEADER + "random:count=3,sise_um=5,trs_mpa,800,,,\n", "quote a spec string"),
    (HEADER + '"random:count=3,sise_um=5",trs_mpa,800,,,\n', "column 'case': spec"),
    (HEADER + "matrix,trs,800,,,\n", "column 'quantity': 'trs' is not known; allowed: trs_mpa"),
    (HEADER + "matrix,trs_mpa,high,,,\n", "column 'value': 'high' is not a number"),
    (HEADER + "matrix,trs_mpa,nan,,,\n", "column 'value': 'nan' must be finite"),
    (HEADER + "matrix,trs_mpa,800,-3,,\n", "column 'std': '-3': must be >= 0"),
    (HEADER + "matrix,trs_mpa,800,x,,\n", "column 'std': 'x' is not a number"),
    (HEADER + "matrix,trs_mpa,800,,0,\n", "column 'n': 0: must be >= 1"),
    (HEADER + "matrix,trs_mpa,800,,2.5,\n", "column 'n': '2.5' is not a whole number"),
    ("# nothing\n", "no header line"),
])
def test_errors_name_row_column_and_problem(tmp_path, body, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(MeasuredDataError) as info:
        load_measured(p)
    assert fragment in str(info.value)


def test_missing_file():
    with pytest.raises(MeasuredDataError, match="no such file"):
        load_measured("/no/such.csv")


def test_quantities_have_units():
    assert all(unit for unit, _ in QUANTITIES.values())
