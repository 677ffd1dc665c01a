"""The FEM's golden bend records: the matrix bar and the Table 5 segment at coarse with the shipped
parameters must give the pinned TRS, peak force, stiffness and debonded-grain count within the
tolerances written beside them (tests/fem/golden/fem_golden.json, made by make_golden.py, which
records the commit, command and date). A change that moves them fails here; regenerating the file is
a deliberate commit."""

import json
from pathlib import Path

import pytest

from fem import api
from fem.params import load, params_hash

GOLDEN = json.loads((Path(__file__).parent / "golden" / "fem_golden.json").read_text())


def test_golden_file_names_its_origin():
    for key in ("written_by", "command", "commit", "date_utc", "tolerances_relative", "params_hash"):
        assert GOLDEN[key], key
    assert set(GOLDEN["records"]) == {"matrix", "verify-30-40-c50"}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(GOLDEN["records"]))
def test_bend_record_matches_golden(case):
    if params_hash(load(None)[0]) != GOLDEN["params_hash"]:
        pytest.fail("fem/params/default.json changed since the golden records were written: "
                    "rerun tests/fem/golden/make_golden.py and commit the new values deliberately")
    want = GOLDEN["records"][case]
    tol = GOLDEN["tolerances_relative"]
    rec = api.run(case, test="bend", resolution=GOLDEN["resolution"], progress=False, vtk=False)
    for key in ("trs_mpa", "peak_force_n", "stiffness_n_per_mm"):
        got = getattr(rec, key)
        assert got == pytest.approx(want[key], rel=tol[key]), f"{case} {key}: {got} against golden {want[key]}"
    assert len(rec.debonded_grains) == want["n_debonded"], (case, rec.debonded_grains, want["debonded_grains"])
    # the stiffness is read on the elastic part: the window ends before the first damage
    w = rec.stiffness_window
    assert w["hi_force_n"] <= 0.4 * rec.peak_force_n + 1e-9
    if w["damage_onset_force_n"] is not None:
        assert w["hi_force_n"] <= w["damage_onset_force_n"] + 1e-9
