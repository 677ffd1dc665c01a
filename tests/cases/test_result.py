"""The result record: JSON round trip, validation, atomic save."""

import json

import pytest

from cases import ResultError, ResultRecord, get_layout


def make(**kw):
    layout = get_layout("conc-25")
    base = dict(test="bend", solver="dem", case="conc-25", resolution="coarse", layout_hash=layout.content_hash(),
                thickness_mm=12.0, deflection_mm=[0.0, 0.01, 0.02], force_n=[0.0, 120.0, 230.5],
                peak_force_n=230.5, trs_mpa=layout.specimen.trs_mpa(230.5), stiffness_n_per_mm=12000.0,
                stiffness_definition="load_pin_travel", crack_path_mm=[[15.0, 0.0], [15.2, 3.1]],
                debonded_grains=[3, 7], wall_s=1.5, seed=0, versions={"dtrs": "0.1.0"}, extra={"broken": 12})
    base.update(kw)
    return ResultRecord(**base)


def test_json_round_trip(tmp_path):
    rec = make()
    assert ResultRecord.from_json(rec.to_json()) == rec
    path = rec.save(tmp_path / "out" / "result.json")
    assert ResultRecord.load(path) == rec
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]
    data = json.loads(path.read_text())
    for key in ("trs_mpa", "peak_force_n", "stiffness_n_per_mm", "crack_path_mm", "debonded_grains", "wall_s"):
        assert key in data


@pytest.mark.parametrize("kw, fragment", [
    (dict(test="tension"), "ResultRecord.test = 'tension'"),
    (dict(solver="abaqus"), "ResultRecord.solver = 'abaqus'"),
    (dict(resolution="medium"), "ResultRecord.resolution = 'medium'"),
    (dict(stiffness_definition="crosshead"), "stiffness_definition = 'crosshead'"),
    (dict(stiffness_definition=None), "required when stiffness_n_per_mm is set"),
    (dict(force_n=[0.0]), "deflection_mm has 3 points but force_n has 1"),
    (dict(crack_path_mm=[[1.0, 2.0, 3.0]]), "must be [x_mm, y_mm]"),
    (dict(trs_mpa=float("nan")), "ResultRecord.trs_mpa"),
    (dict(thickness_mm=0), "thickness_mm = 0"),
    (dict(case=None), "ResultRecord.case = None"),
])
def test_validation(kw, fragment):
    with pytest.raises(ResultError) as info:
        make(**kw)
    assert fragment in str(info.value)


def test_unknown_field_and_schema_version():
    data = make().to_dict()
    with pytest.raises(ResultError, match="unknown field"):
        ResultRecord.from_dict({**data, "colour": 1})
    with pytest.raises(ResultError, match="schema_version"):
        ResultRecord.from_dict({**data, "schema_version": 99})


def test_saved_record_is_readable_by_others(tmp_path):
    import os
    import stat

    umask = os.umask(0o022)
    try:
        path = make().save(tmp_path / "result.json")
    finally:
        os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
