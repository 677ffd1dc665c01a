"""fem.api: input checks before any work, the record, the files, determinism."""

import json

import pytest

from cases import ResultRecord, get_layout
from fem import api
from fem.params import DEFAULT_PATH, load


def test_bad_resolution_names_the_value_and_the_choices(trial_params):
    with pytest.raises(ValueError, match=r"resolution = 'medium'.*coarse"):
        api.run(get_layout("matrix"), resolution="medium", params=trial_params)


def test_bad_test_and_compression(trial_params):
    with pytest.raises(ValueError, match="compression is not implemented"):
        api.run(get_layout("matrix"), test="compression", params=trial_params)


def test_params_missing_field_is_named(tmp_path, trial_params):
    bad = dict(trial_params)
    bad["interface"] = {k: v for k, v in trial_params["interface"].items() if k != "bk_eta"}
    path = tmp_path / "p.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"interface\.bk_eta"):
        api.run(get_layout("matrix"), params=str(path))
    bad["interface"] = dict(trial_params["interface"], k_n_per_mm3=-1.0)
    with pytest.raises(ValueError, match=r"interface\.k_n_per_mm3 = -1\.0"):
        api.run(get_layout("matrix"), params=bad)


def test_grit_wrong_layout():
    with pytest.raises(ValueError, match="grit layout"):
        api.run(get_layout("matrix"), test="grit_shear", params=None)


def test_shipped_params_file_is_valid_and_was_written_by_calibrate():
    p, src = load(None)
    assert src == str(DEFAULT_PATH)
    raw = json.loads(DEFAULT_PATH.read_text())
    assert raw["provenance"]["written_by"] == "fem.calibrate.calibrate"


def test_grit_run_writes_record_and_vtk_and_is_deterministic(tmp_path, trial_params):
    rec = api.run("grit-h230", test="grit_shear", params=trial_params, out_dir=tmp_path, progress=False)
    assert (tmp_path / "result.json").is_file()
    assert (tmp_path / "fem.pvd").is_file()
    assert len(list(tmp_path.glob("fem_*.vtu"))) >= 3
    back = ResultRecord.load(tmp_path / "result.json")
    assert back.critical_force_n == rec.critical_force_n > 0
    assert back.solver == "fem" and back.test == "grit_shear"
    again = api.run("grit-h230", test="grit_shear", params=trial_params, progress=False, vtk=False)
    assert again.force_n == rec.force_n
    import meshio

    m = meshio.read(sorted(tmp_path.glob("fem_*.vtu"))[-1])
    assert {"displacement_mm", "interface_opening_mm", "interface_damage"} <= set(m.point_data)
    assert {"stress_mpa", "damage", "grain"} <= set(m.cell_data)
