"""`dtrs diagnose` end to end with the FEM on a tiny data set, and its input errors."""

import json

import pytest

from compare.cli import main

GRITS = ("grit:h_um=250,size_um=550", "grit:h_um=300,size_um=550")


def _csv(tmp_path, rows):
    p = tmp_path / "measured.csv"
    p.write_text("case,quantity,value,std,n,note\n"
                 + "".join(f'"{c}",{q},{v},{s},{n},test\n' for c, q, v, s, n in rows))
    return p


@pytest.mark.slow
def test_diagnose_end_to_end_fem(tmp_path, capsys):
    csv = _csv(tmp_path, [(GRITS[0], "critical_force_n", 60.0, 3.0, 10), (GRITS[1], "critical_force_n", 58.0, 3.0, 10)])
    out, store = tmp_path / "out", tmp_path / "store"
    argv = ["diagnose", str(csv), "--solver", "fem", "--mechanisms", "shear_weak_interface",
            "--layout-seeds", "1", "--no-grit-orientations", "--refine-cases", "0", "--bootstrap", "99",
            "--store", str(store), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    j = json.loads((out / "diagnosis.json").read_text())
    assert j["runs"]["computed"] > 0
    # adaptive screening (the default): the far end first, the rest of the grid only for a leading candidate
    grid = j["settings"]["screen_grid"]["shear_weak_interface"]
    assert len(grid) == (3 if j["settings"]["leading"] == ["shear_weak_interface"] else 2)
    for key in ("discrepancy", "cause", "verdict", "candidates", "rmse_baseline", "rmse_extended"):
        assert key in j
    assert isinstance(j["discrepancy"], bool) and isinstance(j["verdict"], str) and j["verdict"]
    assert [c["name"] for c in j["candidates"]] == ["shear_weak_interface"]
    c = j["candidates"][0]
    assert 0 < c["p_value"] <= 1 and "theta" in c["fitted"]
    assert j["rmse_baseline"] > 0 and j["rmse_extended"] > 0
    # the baseline in the report is the stored FEM record of that case
    from cases import get_layout
    from compare.diagnose.runs import model_run, solver_params

    for r in j["rows"]:
        rec, reused = model_run(get_layout(r["case"]), "fem", "grit_shear", "coarse", solver_params("fem"), store)
        assert reused and rec.critical_force_n == pytest.approx(r["baseline"], rel=1e-12)
        assert r["residual"] == pytest.approx(r["value"] - r["baseline"])
    # the runs are entries of the one result store (compare.store, keyed by layout, solver, test, resolution,
    # parameters, seed and code), and a second call with the full store recomputes nothing
    from compare.store import Store

    entries = Store(store).entries()
    assert entries and all(e.finished and e.current and e.folder.startswith("fem/") for e in entries)
    from compare.store import run_key

    for r in j["rows"]:   # found under the key another command asks for (the shipped parameters, params=None)
        assert Store(store).get(run_key(get_layout(r["case"]), "fem", "grit_shear", "coarse", 0, None)) is not None
    assert main(argv) == 0
    j2 = json.loads((out / "diagnosis.json").read_text())
    assert j2["runs"]["computed"] == 0 and j2["runs"]["reused"] == j2["runs"]["model_runs"] == j["runs"]["model_runs"]
    assert j2["verdict"] == j["verdict"] and j2["rmse_baseline"] == j["rmse_baseline"]
    assert len(Store(store).entries()) == len(entries)
    html = (out / "diagnosis.html").read_text()
    assert "data:image/png;base64," in html and "src='http" not in html and 'src="http' not in html
    assert j["verdict"] in (out / "diagnosis.md").read_text()


@pytest.mark.parametrize("extra, match", [
    (["--mechanisms", "gremlins"], "gremlins"),
    (["--layout-seeds", "0"], "layout_seeds"),
    (["--bootstrap", "5"], "--bootstrap"),
])
def test_diagnose_bad_input_exits_2(tmp_path, capsys, extra, match):
    csv = _csv(tmp_path, [(GRITS[0], "critical_force_n", 60.0, 3.0, 10), (GRITS[1], "critical_force_n", 58.0, 3.0, 10)])
    rc = main(["diagnose", str(csv), "--out", str(tmp_path / "o")] + extra)
    assert rc == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "o" / "store").exists()  # refused before any run


def test_diagnose_only_calibration_rows_exits_2(tmp_path, capsys):
    csv = _csv(tmp_path, [("matrix", "trs_mpa", 1120, "", 10), ("grit-h230", "critical_force_n", 70.5, "", 10)])
    assert main(["diagnose", str(csv), "--out", str(tmp_path / "o")]) == 2
    assert "calibration target" in capsys.readouterr().err


def test_diagnose_missing_file_exits_2(tmp_path, capsys):
    assert main(["diagnose", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.slow
def test_diagnose_on_a_dask_scheduler(tmp_path):
    """`--scheduler ADDRESS`: the model runs go to the cluster at that address (a LocalCluster this test
    starts, one single-thread worker in this process), land in the result store, and a call without the
    scheduler then finds every run there."""
    from compare.sweep import local_cluster

    csv = _csv(tmp_path, [(GRITS[0], "critical_force_n", 60.0, 3.0, 10), (GRITS[1], "critical_force_n", 58.0, 3.0, 10)])
    store, out = tmp_path / "store", tmp_path / "out"
    argv = ["diagnose", str(csv), "--solver", "fem", "--mechanisms", "porous_halo", "--screen", "far",
            "--layout-seeds", "1", "--no-grit-orientations", "--refine-cases", "0", "--bootstrap", "99",
            "--store", str(store), "--out", str(out), "--quiet"]
    with local_cluster(1, tmp_path, processes=False) as cluster:
        assert main(argv + ["--scheduler", cluster.scheduler_address]) == 0
        (worker,) = cluster.workers.values()
        executed = worker.state.executed_count
    j = json.loads((out / "diagnosis.json").read_text())
    assert j["runs"]["computed"] == j["runs"]["model_runs"] >= 4   # 2 baselines, 2 screening runs (+ a rerun)
    assert executed == j["runs"]["model_runs"]                      # every run went to the cluster's worker
    assert main(argv) == 0                                          # in this process, the same store
    j2 = json.loads((out / "diagnosis.json").read_text())
    assert j2["runs"]["computed"] == 0 and j2["runs"]["reused"] == j["runs"]["model_runs"]
    assert [r["baseline"] for r in j2["rows"]] == [r["baseline"] for r in j["rows"]]
    assert j2["verdict"] == j["verdict"]
