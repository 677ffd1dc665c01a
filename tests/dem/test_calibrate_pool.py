"""The calibration's independent runs on dask.distributed (dtrs calibrate dem --workers N / --scheduler):
the same numbers as one process, the order of the serial calibration kept, bad input refused first."""

import json

import pytest

import dem.calibrate as C
from dem import params as P

from .test_calibrate_procedure import _synthetic


@pytest.fixture
def thread_pool():
    """A two-worker LocalCluster of threads (the synthetic model below is monkeypatched into this process)."""
    from dask.distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_the_procedure_on_workers_gives_what_one_process_gives(monkeypatch, thread_pool):
    """Synthetic model (tests/dem/test_calibrate_procedure.py), three packings: every step's history,
    the fitted level and the result are equal with the packings' runs on two workers."""
    _synthetic(monkeypatch, ratio_floor=1.0)
    serial = C.calibrate_level("coarse", log=lambda *a: None, fit_ucs=True, packings=3)
    monkeypatch.setitem(C._POOL, "client", thread_pool)
    pooled = C.calibrate_level("coarse", log=lambda *a: None, fit_ucs=True, packings=3)
    assert json.dumps(pooled, sort_keys=True, default=str) == json.dumps(serial, sort_keys=True, default=str)


def test_a_deferred_run_takes_its_arguments_as_they_were_when_it_was_made():
    level = {"x": 1}
    run = C._submit(lambda lv: lv["x"], level)
    level["x"] = 2
    assert run.result() == 1


def test_serial_grit_mean_stops_at_the_first_packing_without_debonding(monkeypatch):
    seen = []

    def fake(case, params=None, resolution="coarse", seed=0, cache_dir=None, **kw):
        seen.append(seed)
        return {"mean_n": None if seed == 1 else 50.0, "per_angle": []}

    monkeypatch.setattr(C, "orientation_mean", fake)
    m = C.grit_mean("grit-h230", "coarse", C.start_level("pb_only"), seeds=(0, 1, 2, 3))
    assert m["mean_n"] is None and seen == [0, 1] and set(m["per_seed"]) == {"0", "1"}


@pytest.mark.slow
def test_grit_mean_on_two_worker_processes_equals_one_process(tmp_path):
    """Real coarse grit runs (shipped parameters, packings 0 and 1, six orientations each): the mean, the
    per-packing and per-angle forces are bit-equal, and the workers wrote their records to the run cache."""
    from dask.distributed import Client, LocalCluster
    level = P.load()[0]["levels"]["coarse"]
    serial = C.grit_mean("grit-h230", "coarse", level, seeds=(0, 1))
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    try:
        C._POOL["client"], C._CACHE["dir"] = client, tmp_path
        pooled = C.grit_mean("grit-h230", "coarse", level, seeds=(0, 1))
    finally:
        C._POOL["client"], C._CACHE["dir"] = None, None
        client.close()
        cluster.close()
    assert pooled == serial
    assert len(list(tmp_path.glob("grit_shear-*.json"))) == 12


def test_runs_on_workers_show_one_bar_over_them(monkeypatch, thread_pool, capsys):
    monkeypatch.setitem(C._POOL, "client", thread_pool)
    monkeypatch.setitem(C._POOL, "progress", True)
    assert C._map(pow, [(2, 3), (3, 2), (5, 1)]) == [8, 9, 5]
    assert "pow on workers" in capsys.readouterr().err


@pytest.mark.parametrize("kw, match", [
    ({"workers": 0}, "workers = 0: allowed an integer >= 1"),
    ({"workers": "2"}, "workers = '2'"),
    ({"workers": 2, "scheduler": "tcp://x:8786"}, "allowed one of them"),
    ({"scheduler": ""}, "scheduler = ''"),
])
def test_bad_pool_arguments_are_refused_before_any_run(tmp_path, monkeypatch, kw, match):
    monkeypatch.setattr(C, "calibrate_level", lambda *a, **k: pytest.fail("ran before checking its input"))
    with pytest.raises(ValueError, match=match):
        C.calibrate(tmp_path / "p.json", log=lambda *a: None, cache_dir=None, **kw)


def test_cli_refuses_workers_for_the_fem(tmp_path, capsys):
    from compare.cli import main
    assert main(["calibrate", "fem", "--out", str(tmp_path / "f.json"), "--workers", "2"]) == 2
    assert "--workers" in capsys.readouterr().err
