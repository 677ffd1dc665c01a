"""dem.api: input checks before expensive work, records, same seed -> same result."""

import copy
import json

import pytest

from cases import ResultRecord
from dem import params as P
from dem.api import run
from dem.virtual.compression import CompressionProtocol


def test_unknown_resolution_is_a_clear_value_error(start_params):
    with pytest.raises(ValueError, match=r"resolution = 'ultra'.*allowed \['coarse', 'default', 'fine'\]"):
        run("matrix", resolution="ultra", params=start_params)


def test_unknown_test_is_a_clear_value_error(start_params):
    with pytest.raises(ValueError, match=r"test = 'torsion'"):
        run("matrix", test="torsion", params=start_params)


def test_params_missing_field_names_it(start_params, tmp_path):
    doc = copy.deepcopy(start_params)
    del doc["levels"]["coarse"]["boundary"]["pb_shear_pa"]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"params.levels.coarse.boundary.pb_shear_pa: missing"):
        run("matrix", params=str(path))


def test_params_bad_value_names_field_value_and_allowed(start_params):
    doc = copy.deepcopy(start_params)
    doc["levels"]["coarse"]["matrix"]["friction"] = -1
    with pytest.raises(ValueError, match=r"matrix.friction = -1: allowed >= 0"):
        run("matrix", params=doc)


def test_level_missing_from_file(start_params):
    doc = copy.deepcopy(start_params)
    del doc["levels"]["fine"]
    with pytest.raises(ValueError, match=r"params.levels.fine: missing"):
        run("matrix", resolution="fine", params=doc)


def test_grit_shear_needs_a_grit_layout(start_params):
    with pytest.raises(ValueError, match="grit layout"):
        run("conc-50", test="grit_shear", params=start_params)


def test_shipped_default_file_was_written_by_calibrate():
    doc, source = P.load(None, level="coarse")
    assert doc["provenance"]["written_by"] == "dem.calibrate.calibrate"
    assert "history" in doc["provenance"]


def _small_compression(params, seed, tmp_path=None):
    return run("matrix", test="compression", params=params, seed=seed, progress=False, vtk=tmp_path is not None,
               out_dir=tmp_path, protocol=CompressionProtocol(side_mm=3.0, max_strain=0.05))


def test_same_seed_same_result_and_record_round_trip(start_params, tmp_path):
    a = _small_compression(start_params, 3, tmp_path)
    b = _small_compression(start_params, 3)
    c = _small_compression(start_params, 4)
    assert a.force_n == b.force_n and a.ucs_mpa == b.ucs_mpa
    assert a.force_n != c.force_n
    rec = ResultRecord.load(tmp_path / "result.json")
    assert rec.solver == "dem" and rec.test == "compression" and rec.e_gpa == a.e_gpa
    assert rec.params_hash == P.params_hash(start_params["levels"]["coarse"])
    assert (tmp_path / "dem_compression_particles.pvd").is_file()
    assert any(tmp_path.glob("dem_compression_bonds_*.vtp"))


def test_shipped_grit_numbers_are_reproduced_by_the_shipped_code():
    """The shipped file's calibration record of grit shear at H = 230 um, packing seed 0 (six
    orientations), rerun with the shipped parameters and code. Deterministic runs: equal to round-off;
    the tolerance (3 %) allows only for kernel changes that reorder floating-point sums (a changed
    tool, rule or parameter moves these numbers by far more: the flat tool moved them 50 %)."""
    from dem.calibrate import orientation_mean
    doc, _ = P.load(None, level="coarse")
    rec = doc["provenance"]["history"]["coarse"]["result"]["grit_h230"]["per_seed"]["0"]
    now = orientation_mean("grit-h230", params=None, seed=0)
    want = [r["critical_force_n"] for r in rec["per_angle"]]
    got = [r["critical_force_n"] for r in now["per_angle"]]
    assert [r["angle_deg"] for r in now["per_angle"]] == [r["angle_deg"] for r in rec["per_angle"]]
    assert got == pytest.approx(want, rel=0.03), (got, want)


def test_run_cache_returns_the_written_record_and_keys_on_the_inputs(start_params, tmp_path):
    """The calibration's run cache (a rerun resumes): a hit is the record as written; another seed or
    protocol is another key, so a cached record is never served for other inputs."""
    from dem.record import run_cache_key
    proto = CompressionProtocol(side_mm=3.0, max_strain=0.01)
    a = run("matrix", test="compression", params=start_params, progress=False, vtk=False, protocol=proto,
            cache_dir=tmp_path)
    files = list(tmp_path.glob("compression-*.json"))
    assert len(files) == 1
    b = run("matrix", test="compression", params=start_params, progress=False, vtk=False, protocol=proto,
            cache_dir=tmp_path)
    assert b.to_dict() == a.to_dict()
    from cases import get_layout
    level = start_params["levels"]["coarse"]
    lay = get_layout("matrix")
    k = run_cache_key(lay, "compression", "coarse", 0, level, "clump", proto)
    assert files[0].name == f"compression-{k}.json"
    assert run_cache_key(lay, "compression", "coarse", 1, level, "clump", proto) != k
    assert run_cache_key(lay, "compression", "coarse", 0, level, "clump",
                         CompressionProtocol(side_mm=3.0, max_strain=0.02)) != k


def test_calibrate_start_from_needs_a_level_of_the_file(tmp_path):
    from dem.calibrate import calibrate
    with pytest.raises(ValueError, match=r"start_from = 'coarse': not a level of .* \(it has \[\]\)"):
        calibrate(tmp_path / "new.json", resolutions=("default",), start_from="coarse", log=lambda *a: None)
    other = tmp_path / "other.json"
    other.write_text(json.dumps(P.starting_params()))
    with pytest.raises(ValueError, match=r"was not written by dem.calibrate.calibrate"):
        calibrate(other, resolutions=("default",), log=lambda *a: None)


def test_run_cache_key_hashes_every_module_a_run_computes_with():
    """dem.record's code hash covers every dem module that a run imports, except the ones listed as
    unable to change its numbers: a new kernel module left out of the list would let the run cache
    serve records of the old code."""
    import subprocess
    import sys

    from dem import record
    code = ("import sys, dem.engine, dem.virtual.bend, dem.virtual.compression, dem.virtual.grit_shear;"
            "print(' '.join(sorted(m.__file__ for n, m in sys.modules.items() if n.startswith('dem.') and"
            " getattr(m, '__file__', None))))")
    files = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    root = str(__import__("pathlib").Path(record.__file__).parent)
    imported = {f[len(root) + 1:] for f in files if f.startswith(root) and not f.endswith("__init__.py")}
    listed = set(record._COMMON_SOURCES) | set(record._TEST_SOURCES.values()) | set(record._NUMBERLESS_SOURCES)
    left_out = imported - listed
    assert left_out == set(), f"modules a run imports that the cache's code hash leaves out: {left_out}"
