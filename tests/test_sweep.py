"""Sweeps on dask.distributed: every job runs once, failures are kept, reruns resume.

The scheduling is tested with a light run function of the same signature as
compare.runner.run_case (the solvers' own runs are tested in tests/dem and
tests/fem); resuming is tested on compare.runner.run_case itself.
"""

import json

import pytest

from cases import ResultRecord, get_layout
from compare.runner import RunError, finished_record, run_case
from compare.sweep import case_dir_name, expand_cases, sweep


def light_run(case, solver, test, resolution, seed, params, out_dir, force, progress):
    layout = get_layout(case)
    if layout.count > 100:
        raise RuntimeError(f"{case}: planted failure")
    path = out_dir / "result.json"
    if path.exists() and not force:
        return ResultRecord.load(path), True
    # TRS of a pretend model: sigma0 = 1000 MPa less 1 MPa per mm of contact length
    trs = 1000.0 - layout.l_total_mm
    rec = ResultRecord(test=test, solver=solver, case=layout.label, resolution=resolution,
                       layout_hash=layout.content_hash(), thickness_mm=12.0, trs_mpa=trs, seed=seed, wall_s=0.0)
    rec.save(path)
    return rec, False


def test_expand_series_and_check_cases():
    assert expand_cases(["concentration", "conc-50", "matrix"]) == ["conc-25", "conc-50", "conc-75", "conc-100",
                                                                   "matrix"]
    with pytest.raises(Exception, match="conc-33"):
        expand_cases(["conc-33"])
    assert case_dir_name("random:conc_pct=50,size_um=550,seed=3") == "random_conc_pct=50_size_um=550_seed=3"


def test_sweep_runs_all_keeps_failures_and_resumes(tmp_path):
    items = sweep(["concentration"], ["dem", "fem"], tmp_path, workers=2, processes=False, run=light_run,
                  progress=False)
    assert [(it.solver, it.case) for it in items] == [(s, f"conc-{p}") for s in ("dem", "fem")
                                                      for p in (25, 50, 75, 100)]
    failed = [it for it in items if it.status == "failed"]
    assert {it.case for it in failed} == {"conc-75", "conc-100"}  # 129 and 172 grains
    assert all("planted failure" in it.error for it in failed)
    done = [it for it in items if it.status == "done"]
    assert len(done) == 4
    for it in done:
        rec = json.loads((tmp_path / it.solver / it.case / "result.json").read_text())
        assert rec["trs_mpa"] == pytest.approx(1000.0 - get_layout(it.case).l_total_mm)
    again = sweep(["concentration"], ["dem", "fem"], tmp_path, workers=1, processes=False, run=light_run,
                  progress=False)
    assert sorted(it.status for it in again) == ["failed"] * 4 + ["reused"] * 4


def test_run_case_checks_arguments_before_work(tmp_path):
    with pytest.raises(RunError, match="resolution = 'medium'"):
        run_case("matrix", "dem", resolution="medium", out_dir=tmp_path)
    with pytest.raises(RunError, match="solver = 'abaqus'"):
        run_case("matrix", "abaqus", out_dir=tmp_path)
    with pytest.raises(RunError, match="test = 'torsion'"):
        run_case("matrix", "fem", test="torsion", out_dir=tmp_path)


def test_run_case_reuses_only_a_matching_record(tmp_path):
    from dem.api import code_hash, params_hash

    layout = get_layout("conc-25")
    h = params_hash(None, "coarse")
    rec = ResultRecord(test="bend", solver="dem", case="conc-25", resolution="coarse",
                       layout_hash=layout.content_hash(), thickness_mm=12.0, trs_mpa=800.0, seed=0, params_hash=h,
                       versions={"code_hash": code_hash("bend")})
    rec.save(tmp_path / "result.json")
    assert finished_record(tmp_path, layout, "dem", "bend", "coarse", 0, h) == rec
    assert finished_record(tmp_path, layout, "dem", "bend", "coarse", 0, h, code_hash("bend")) == rec
    assert finished_record(tmp_path, layout, "dem", "bend", "coarse", 0, h, "edited-solver") is None
    assert finished_record(tmp_path, layout, "dem", "bend", "default", 0, h) is None
    assert finished_record(tmp_path, layout, "dem", "bend", "coarse", 1, h) is None
    assert finished_record(tmp_path, layout, "dem", "bend", "coarse", 0, "recalibrated") is None
    assert finished_record(tmp_path, get_layout("conc-50"), "dem", "bend", "coarse", 0, h) is None
    again, reused = run_case("conc-25", "dem", out_dir=tmp_path)
    assert reused and again == rec


def test_sweep_on_a_named_scheduler_runs_there_resumes_and_leaves_it_running(tmp_path):
    """--scheduler ADDRESS: the jobs run on that cluster (its workers, not a local cluster of ours), a rerun
    on it reuses what finished, and the user's cluster is left running (only our client is closed)."""
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        items = sweep(["conc-25", "conc-50"], ["fem"], tmp_path, scheduler=cluster.scheduler_address,
                      run=light_run, progress=False)
        assert [it.status for it in items] == ["done", "done"]
        assert "task" in cluster.scheduler.task_prefixes   # the jobs (compare.sweep._task) went through it
        with Client(cluster.scheduler_address) as client:   # and it is still up with its worker
            assert len(client.scheduler_info()["workers"]) == 1
        again = sweep(["conc-25", "conc-50"], ["fem"], tmp_path, scheduler=cluster.scheduler_address,
                      run=light_run, progress=False)
        assert [it.status for it in again] == ["reused", "reused"]
