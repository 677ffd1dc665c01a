"""The dtrs command line, driven as a user would (in-process for speed, plus one subprocess)."""

import json
import subprocess
import sys

import pytest

from compare.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cases_lists_the_catalogue(capsys):
    code, out, _ = run(capsys, "cases")
    assert code == 0
    for name in ("matrix", "verify-30-40-c50", "conc-100", "size-270", "mix-S4", "dist-D4", "rows-6", "random-f"):
        assert name in out
    assert "concentration (4)" in out


def test_cases_json(capsys):
    code, out, _ = run(capsys, "cases", "--json", "--series", "concentration")
    rows = json.loads(out)
    assert [r["name"] for r in rows] == ["conc-25", "conc-50", "conc-75", "conc-100"]
    assert [r["count"] for r in rows] == [43, 88, 129, 172]
    for key in ("count", "concentration_pct", "area_fraction", "l_total_mm", "tensile_face_distance_mm"):
        assert key in rows[0]


def test_show_spec_json_and_plot(capsys, tmp_path):
    png = tmp_path / "layout.png"
    code, out, _ = run(capsys, "cases", "show", "rows:n_rows=4,size_um=550,count=90", "--json", "--plot", str(png))
    assert code == 0
    s = json.loads(out)
    assert s["count"] == 90 and s["tensile_face_distance_mm"] == pytest.approx(0.75)
    assert png.stat().st_size > 10_000


def test_show_text(capsys):
    code, out, _ = run(capsys, "cases", "show", "dist-D3")
    assert code == 0 and "tensile_face_distance_mm 1.000" in out and "l_total_mm" in out


@pytest.mark.parametrize("argv, fragment", [
    (["cases", "show", "conc-33"], "case 'conc-33': not in the catalogue"),
    (["cases", "show", "random:count=3,sise_um=5"], "unknown key 'sise_um'"),
    (["cases", "show", "random:conc_pct=300,size_um=550"], "jams at 0.547"),
        (["cases", "show", "random:conc_pct=175,size_um=550"], "placed"),
    (["measured", "/no/such.csv"], "no such file"),
    (["compare", "--packings", "0"], "--packings = 0: allowed an integer >= 1"),
])
def test_bad_input_exits_nonzero_with_a_message(capsys, argv, fragment):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert fragment in err and err.startswith("dtrs: error:")


def test_measured_prints_the_paper_lab_data(capsys):
    code, out, _ = run(capsys, "measured")
    assert code == 0 and "70.5" in out and "7 rows, all valid" in out


@pytest.mark.parametrize("argv", [["--help"], ["cases", "--help"], ["cases", "show", "--help"],
                                  ["measured", "--help"], ["run", "--help"], ["sweep", "--help"],
                                  ["calibrate", "--help"]])
def test_help_on_every_subcommand(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0
    assert "usage: dtrs" in capsys.readouterr().out


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "compare.cli", "cases", "show", "nonsense"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "not in the catalogue" in proc.stderr


def test_run_reuses_a_finished_result(capsys, tmp_path):
    from cases import ResultRecord, get_layout
    from fem.api import code_hash, params_hash

    layout = get_layout("conc-25")
    # the reuse rule is the store's: layout, test, resolution, seed, parameters and the solver's code
    ResultRecord(test="bend", solver="fem", case="conc-25", resolution="coarse", layout_hash=layout.content_hash(),
                 thickness_mm=12.0, trs_mpa=800.0, peak_force_n=9000.0, stiffness_n_per_mm=5000.0,
                 stiffness_definition="load_pin_travel", seed=0, params_hash=params_hash(),
                 versions={"code_hash": code_hash("bend")}).save(tmp_path / "result.json")
    code, out, _ = run(capsys, "run", "conc-25", "--solver", "fem", "--out", str(tmp_path))
    assert code == 0 and "reused the finished result" in out and "800" in out


@pytest.mark.parametrize("argv", [["run", "matrix", "--solver", "dem", "--resolution", "medium", "--out", "x"],
                                  ["run", "matrix", "--solver", "abaqus", "--out", "x"],
                                  ["calibrate", "ansys", "--out", "x.json"]])
def test_run_and_calibrate_reject_bad_choices(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_calibrate_fem_refuses_the_dem_only_options(capsys, tmp_path):
    code, _, err = run(capsys, "calibrate", "fem", "--out", str(tmp_path / "p.json"), "--start-from", "coarse")
    assert code == 2 and "--start-from" in err and "'fem'" in err


def test_run_bad_case_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "run", "conc-33", "--solver", "dem", "--out", str(tmp_path))
    assert code == 2 and "conc-33" in err


def test_grit_check_runs_the_fem_over_orientation(capsys, tmp_path):
    # the real FEM grit model at coarse (about 1 s a run): twelve runs, the report and a rerun that reuses them
    code, out, _ = run(capsys, "grit", "--solver", "fem", "--out", str(tmp_path), "--workers", "1", "--quiet", "--json")
    assert code == 0
    g = json.loads(out)
    for name, lab in (("grit-h230", 70.5), ("grit-h280", 67.3)):
        fem = g["cases"][name]["solvers"]["fem"]
        assert g["cases"][name]["lab_n"] == lab
        assert len(fem["critical_force_n"]) == 6 and all(f is not None and f > 0 for f in fem["critical_force_n"])
        assert fem["min_n"] <= fem["mean_n"] <= fem["max_n"]
    assert (tmp_path / "gritcheck.png").exists()
    code, out, _ = run(capsys, "grit", "--solver", "fem", "--out", str(tmp_path), "--workers", "1", "--quiet")
    assert code == 0 and "mean" in out and "grit-h280" in out


def test_an_interrupt_exits_130_with_how_to_resume(capsys, monkeypatch):
    """Ctrl-C in any subcommand: no traceback, exit 130, and how to go on from the checkpoint."""
    import argparse

    import compare.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    def parser():
        p = argparse.ArgumentParser()
        p.set_defaults(func=interrupted, command="run")
        return p

    monkeypatch.setattr(cli, "build_parser", parser)
    code = cli.main([])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err and "rerun the same command" in err


def test_run_threads_out_of_range_is_refused_before_any_work(capsys, tmp_path):
    code, _, err = run(capsys, "run", "matrix", "--solver", "dem", "--threads", "0", "--out", str(tmp_path))
    assert code == 2 and "--threads = 0" in err and "allowed" in err
    assert not (tmp_path / "result.json").exists()


@pytest.mark.slow
def test_run_threads_2_runs_the_dem_on_two_threads(tmp_path):
    """A fresh process (the wait policy is read when dem is imported): the record says 2 threads."""
    import os

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core")
    proc = subprocess.run([sys.executable, "-m", "compare.cli", "run", "grit-h230", "--solver", "dem", "--test",
                           "grit_shear", "--threads", "2", "--no-vtk", "--quiet", "--json", "--out", str(tmp_path)],
                          capture_output=True, text=True, env={k: v for k, v in os.environ.items()
                                                               if k not in ("DTRS_DEM_THREADS", "OMP_WAIT_POLICY")})
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert rec["extra"]["threads"] == 2 and rec["critical_force_n"] > 0
