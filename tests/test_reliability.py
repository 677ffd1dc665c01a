"""Issue 21: bad input exits 2 in bounded time, one writer per --out, a consistent folder after any interrupt.

Each test reproduces a defect the issue found (a hang, a traceback, two writers, a mixed folder) and
holds its mend. The CLI runs in subprocesses with a timeout, so a hang fails the test instead of
stalling the suite.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cases import ResultRecord, get_layout
from cases import outdir
from compare import runner

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": "1"}
CLI = [sys.executable, "-m", "compare.cli"]


def _cli_all(argvs, timeout_s=60.0):
    """Run several CLI calls side by side; (rc, stdout, stderr, seconds) each, killed at ``timeout_s``."""
    procs = [(subprocess.Popen(CLI + a, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True), time.perf_counter()) for a in argvs]
    out = []
    for p, t0 in procs:
        try:
            so, se = p.communicate(timeout=max(1.0, timeout_s - (time.perf_counter() - t0)))
        except subprocess.TimeoutExpired:
            p.kill()
            so, se = p.communicate()
            out.append((None, so, se, time.perf_counter() - t0))
            continue
        out.append((p.returncode, so, se, time.perf_counter() - t0))
    return out


# the issue's commands, each with what the message must name
REFUSED = [
    (["cases", "show", "random:count=100000,size_um=50"], "count = 100000: allowed at most MAX_GRAINS = 1000"),
    (["cases", "show", "random:conc_pct=50,size_um=5"], "size_um = 5: allowed >= MIN_GRAIN_SIZE_UM = 10"),
    (["cases", "show", "random:conc_pct=50,size_um=1e-3"], "size_um = 0.001: allowed >="),
    (["cases", "show", "random:conc_pct=50,size_um=1e-9"], "size_um = 1e-09: allowed >="),
    (["cases", "show", "random:conc_pct=50,size_um=10000"], "size_um = 10000: a grain wider than"),
    (["cases", "show", "random:count=5,,seed=1"], "item 2 is empty"),
    (["cases", "show", "uniform:count=5,angle_deg=1e308"], "angle_deg = 1e+308: allowed -360 .. 360"),
    (["cases", "show", "random:conc_pct=0.1,size_um=550"], "rounds to 0 grains"),
    (["sweep", "matrix", "--solver", "fem", "--workers", "-1", "--out", "{tmp}/s"], "--workers: -1: allowed 1 .."),
    (["sweep", "matrix", "--solver", "fem", "--workers", "0", "--out", "{tmp}/s"], "--workers: 0: allowed 1 .."),
    (["run", "matrix", "--solver", "fem", "--out", "{tmp}/a_file"], "exists and is not a folder"),
    (["sweep", "matrix", "--solver", "fem", "--out", "{tmp}/a_file"], "exists and is not a folder"),
]


def test_the_issues_inputs_exit_2_with_a_message_in_bounded_time(tmp_path):
    """Before: the first two and the --workers -1 sweep hung, 1e-3 / 1e-9 ended in OverflowError /
    MemoryError, 10000 um gave 0 grains with exit 0, ',,' and 1e308 passed, --workers 0 ran one worker,
    an --out naming a file ended in FileExistsError. Now each exits 2 naming field, value and what is
    allowed, and writes nothing (the sweep's folder is never made)."""
    (tmp_path / "a_file").write_text("not a folder")
    argvs = [[a.format(tmp=tmp_path) for a in argv] for argv, _ in REFUSED]
    results = _cli_all(argvs, timeout_s=90.0)
    for (argv, fragment), (rc, so, se, secs) in zip(REFUSED, results):
        assert rc == 2, (argv, rc, se[-400:])
        assert fragment in se, (argv, se)
        assert "Traceback" not in se and so == "", argv
        # bounded: the process start (imports) and the check; a hang was killed at 90 s
        assert secs < 60, (argv, secs)
    assert not (tmp_path / "s").exists()


def test_a_closed_pipe_ends_quietly(tmp_path):
    """``dtrs cases | head -1``: before, a BrokenPipeError traceback. The reader closes at once."""
    p = subprocess.Popen(CLI + ["cases"], cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    _, err = p.communicate(timeout=60)
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err
    assert p.returncode in (0, 141)


# ----------------------------------------------------------------- one writer
def test_a_second_writer_is_refused_and_a_dead_ones_lock_is_taken_over(tmp_path, capsys):
    out = tmp_path / "run"
    with outdir.writer(out):
        # another process: the CLI refuses at once (before: both computed in full, overwriting frames)
        ((rc, so, se, secs),) = _cli_all([["run", "matrix", "--solver", "fem", "--quiet", "--out", str(out)]])
        assert rc == 2 and "another dtrs run is writing there (pid " + str(os.getpid()) in se, se
        # and in this process too (the lock is per open file, not per process)
        with pytest.raises(outdir.OutputBusyError, match="another dtrs run is writing there"):
            with outdir.writer(out):
                pass
    assert not (out / "result.json").exists()
    # a lock file a killed run left: its pid is gone, the kernel dropped its flock; the next run takes it
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    import socket
    (out / outdir.LOCK_FILE).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(),
                                                     "since_utc": "then"}))
    with outdir.writer(out):
        pass
    assert f"the lock of pid {dead.pid} (no longer running) was stale; taken over" in capsys.readouterr().err


# ------------------------------------------------------ consistent after a kill
class _Interrupt(BaseException):
    pass


def _fake_api(frames: int, stop_after_frame: int | None = None, tag: str = "new"):
    """A solver whose run writes ``frames`` VTK frames and a .pvd as the FEM's writer does (one .vtu per
    step, the .pvd rewritten after each), then returns a record; optionally interrupted after a frame."""
    class Api:
        @staticmethod
        def params_hash(params, resolution):
            return "p"

        @staticmethod
        def code_hash(test):
            return "c"

        @staticmethod
        def run(layout, test, resolution, seed, params, out_dir, progress, vtk):
            d = Path(out_dir)
            names = []
            for k in range(frames):
                names.append(f"fem_{k:04d}.vtu")
                (d / names[-1]).write_text(f"{tag} frame {k}")
                rows = "".join(f'<DataSet timestep="{j}" part="0" file="{n}"/>\n' for j, n in enumerate(names))
                (d / "fem.pvd").write_text(f"<VTKFile><Collection>\n{rows}</Collection></VTKFile>\n")
                if stop_after_frame is not None and k == stop_after_frame:
                    raise _Interrupt
            return ResultRecord(test="bend", solver="fem", case=layout.label, resolution=resolution,
                                layout_hash=layout.content_hash(), thickness_mm=12.0, seed=seed, params_hash="p",
                                extra={"tag": tag})
    return Api


def _state(out: Path) -> dict:
    return {p.name: p.read_text() for p in sorted(out.iterdir()) if p.is_file() and not p.name.startswith(".")}


def _consistent(out: Path) -> None:
    """The .pvd lists exactly the frames in the folder, all of one run, the run result.json names."""
    files = _state(out)
    tag = json.loads(files["result.json"])["extra"]["tag"]
    listed = outdir._pvd_files(out / "fem.pvd")
    assert listed == {n for n in files if n.endswith(".vtu") and outdir.OUTPUT_NAME.fullmatch(n)}
    assert all(files[n].startswith(tag) for n in listed)


def test_an_interrupted_force_leaves_the_old_set_or_a_marked_incomplete_one(tmp_path, monkeypatch):
    """Before: an interrupted --force left the old result.json beside a .pvd of 2 of 22 frames and a mix
    of old and new .vtu files, and the next plain run reused that result and never repaired the VTK."""
    out = tmp_path / "case"
    out.mkdir()
    mine = {"notes.txt": "the user's", "my_mesh.vtu": "the user's"}   # not a run's: never touched
    for name, text in mine.items():
        (out / name).write_text(text)
    layout = get_layout("matrix")
    monkeypatch.setattr(runner, "solver_api", lambda s: _fake_api(22, tag="old"))
    runner.run_case(layout, "fem", out_dir=out, progress=False)
    _consistent(out)
    old = _state(out)

    # 1. killed while computing (after 2 of 22 frames): the folder keeps the old complete set
    monkeypatch.setattr(runner, "solver_api", lambda s: _fake_api(22, stop_after_frame=1))
    with pytest.raises(_Interrupt):
        runner.run_case(layout, "fem", out_dir=out, force=True, progress=False)
    assert _state(out) == old and not outdir.is_incomplete(out)
    rec, reused = runner.run_case(layout, "fem", out_dir=out, progress=False)     # a plain rerun reuses it
    assert reused and rec.extra["tag"] == "old"

    # 2. killed in the middle of the commit (after 5 of the moves): marked incomplete, never reused;
    #    the next plain run finishes the commit first and then finds the new set complete
    monkeypatch.setattr(runner, "solver_api", lambda s: _fake_api(22))
    real_replace, moves = os.replace, {"n": 0}

    def replace(src, dst):
        moves["n"] += 1
        if moves["n"] == 6 and Path(src).parent.name == outdir.STAGING_DIR:
            raise _Interrupt
        return real_replace(src, dst)

    monkeypatch.setattr(outdir.os, "replace", replace)
    with pytest.raises(_Interrupt):
        runner.run_case(layout, "fem", out_dir=out, force=True, progress=False)
    monkeypatch.setattr(outdir.os, "replace", real_replace)
    assert outdir.is_incomplete(out)
    assert not (out / "result.json").exists()               # no old record beside the new frames
    assert runner.finished_record(out, layout, "fem", "bend", "coarse", 0, "p") is None
    rec, reused = runner.run_case(layout, "fem", out_dir=out, progress=False)
    assert reused and rec.extra["tag"] == "new" and not outdir.is_incomplete(out)
    _consistent(out)
    assert not (out / outdir.STAGING_DIR).exists()
    assert {n: _state(out)[n] for n in mine} == mine


@pytest.mark.slow
def test_sigint_to_a_running_fem_sweep_with_force_keeps_the_old_set(tmp_path):
    """A real SIGINT to ``dtrs sweep conc-50 --solver fem --force`` while its run writes frames: exit 130
    with the FEM's own message (before: it spoke of DEM checkpoints), and the case folder holds its old
    complete set byte for byte, or the new one whole where the worker committed it during the shutdown
    (before: old result.json, a .pvd of the new frames, a mix of .vtu). The 50 % segment, not the matrix
    bar: a coarse matrix bar can finish between its second frame and the signal."""
    case = tmp_path / "fem" / "conc-50"
    case.mkdir(parents=True)
    old = {"result.json": "{}", "fem.pvd": '<VTKFile><Collection>\n<DataSet timestep="0" part="0" '
                                          'file="fem_0000.vtu"/>\n</Collection></VTKFile>\n', "fem_0000.vtu": "old"}
    for name, text in old.items():
        (case / name).write_text(text)
    p = subprocess.Popen(CLI + ["sweep", "conc-50", "--solver", "fem", "--force", "--quiet", "--out", str(tmp_path)],
                         cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staged = case / outdir.STAGING_DIR / "fem_0001.vtu"
    t0 = time.perf_counter()
    while not staged.exists() and p.poll() is None and time.perf_counter() - t0 < 120:
        time.sleep(0.1)
    assert staged.exists(), "the run never wrote its second frame"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-600:]
    assert "an FEM run in progress is lost (the FEM keeps no checkpoint)" in err and "DEM" not in err
    assert not outdir.is_incomplete(case)
    state = _state(case)
    if state != old:
        # the worker process finished and committed its run while the cluster shut down (a fast
        # factorisation gets there first): then the folder holds the new set whole, never a mix
        rec = ResultRecord.load(case / "result.json")
        listed = outdir._pvd_files(case / "fem.pvd")
        frames = {n for n in state if n.endswith(".vtu") and outdir.OUTPUT_NAME.fullmatch(n)}
        assert rec.solver == "fem" and listed == frames and len(frames) > 2
        assert all(state[n] != "old" for n in frames)


def test_the_interrupt_message_names_what_each_command_keeps():
    from compare.cli import _interrupt_message, build_parser

    def msg(*argv):
        return _interrupt_message(build_parser().parse_args(list(argv)))

    assert "DEM" not in msg("sweep", "matrix", "--solver", "fem", "--out", "x")
    assert "DEM" not in msg("run", "matrix", "--solver", "fem", "--out", "x")
    assert "checkpoint at most 5 minutes old" in msg("run", "matrix", "--solver", "dem", "--out", "x")
    both = msg("compare")
    assert "DEM run in progress saved a checkpoint" in both and "FEM run in progress is lost" in both


def test_sweep_refuses_workers_below_one_before_starting_a_cluster(tmp_path):
    from compare.sweep import sweep

    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match=f"workers = {bad!r}: allowed an integer >= 1"):
            sweep(["matrix"], ["fem"], tmp_path, workers=bad)
    assert list(tmp_path.iterdir()) == []


def test_fem_params_with_an_unknown_key_are_refused(tmp_path):
    """A misspelt ft_mpaa was ignored (ft_mpa kept its value) where the DEM refuses it."""
    from fem import params as fp

    doc = json.loads(fp.DEFAULT_PATH.read_text())
    doc["matrix"]["ft_mpaa"] = 900.0
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['matrix.ft_mpaa'\]; allowed in matrix"):
        fp.load(path)
    doc["matrix"].pop("ft_mpaa")
    doc["thermal"] = {}
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"unknown group\(s\) \['thermal'\]"):
        fp.load(path)


def test_dask_scratch_goes_inside_the_out_tree(tmp_path):
    """A sweep's dask workers keep their scratch space under OUT/.dask-scratch, not the system temp folder."""
    from compare.sweep import sweep

    def fake_run(case, solver, **kw):       # (dask copies the task: its answer comes back as the error text)
        from distributed import get_worker
        raise RuntimeError(get_worker().local_directory)

    (item,) = sweep(["matrix"], ["fem"], tmp_path, run=fake_run, progress=False, processes=False)
    scratch = Path(item.error.removeprefix("RuntimeError: "))
    assert scratch.resolve().is_relative_to((tmp_path / ".dask-scratch").resolve()), item.error


def test_a_killed_dem_run_goes_on_from_its_staged_checkpoint(tmp_path, monkeypatch):
    """Through the runner the DEM writes into the staging folder: killed, the out folder holds nothing of the
    run, its checkpoint waits in OUT/.dtrs-staging, and the same call goes on from it and commits a set whose
    .pvd lists exactly the frames in the folder."""
    from dem.engine import Simulation

    class Killed(Exception):
        pass

    monkeypatch.setenv("DTRS_CHECKPOINT_S", "0")
    real, calls = Simulation.run_steps, {"n": 0}

    def killed_at_10(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 10:
            raise Killed
        return real(self, *a, **k)

    monkeypatch.setattr(Simulation, "run_steps", killed_at_10)
    out = tmp_path / "grit"
    with pytest.raises(Killed):
        runner.run_case("grit-h230", "dem", test="grit_shear", out_dir=out, progress=False)
    assert _state(out) == {} and (out / outdir.STAGING_DIR / "checkpoint_grit_shear.npz").is_file()
    monkeypatch.setattr(Simulation, "run_steps", real)
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "1e9")          # the rerun writes no checkpoint of its own
    rec, reused = runner.run_case("grit-h230", "dem", test="grit_shear", out_dir=out, progress=False)
    assert not reused and rec.extra["checkpoint"]["resumed_from_step"] is not None
    files = _state(out)
    assert set(files) >= {"result.json", "dem_grit_shear_particles.pvd", "dem_grit_shear_bonds.pvd"}
    listed = (outdir._pvd_files(out / "dem_grit_shear_particles.pvd")
              | outdir._pvd_files(out / "dem_grit_shear_bonds.pvd"))
    assert listed == {n for n in files if n.endswith(".vtp")} and listed
    assert not (out / outdir.STAGING_DIR).exists()


def test_a_finished_run_leaves_no_holder_in_its_lock(tmp_path, capsys):
    """Only a killed run's pid stays in the lock file: after a normal finish the next run takes the lock
    without calling it stale."""
    out = tmp_path / "run"
    with outdir.writer(out):
        assert json.loads((out / outdir.LOCK_FILE).read_text())["pid"] == os.getpid()
    assert (out / outdir.LOCK_FILE).read_text() == ""
    with outdir.writer(out):
        pass
    assert "stale" not in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["binary", "typo"])
def test_a_bad_parameter_file_is_named_and_writes_nothing(tmp_path, kind, capsys):
    """A binary --params file ended in a bare UnicodeDecodeError message that did not name the file; a bad
    file of either kind is refused before the out folder is made."""
    from compare.cli import main
    from fem import params as fp

    path = tmp_path / "p.json"
    if kind == "binary":
        path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xf0\x9f" + bytes(range(128, 256)))
    else:
        doc = json.loads(fp.DEFAULT_PATH.read_text())
        doc["interface"]["bk_etta"] = 2.0
        path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    assert main(["run", "matrix", "--solver", "fem", "--params", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and ("not UTF-8 text" in err if kind == "binary" else "interface.bk_etta" in err)
    assert not out.exists()


def test_a_binary_measured_file_is_named(tmp_path):
    from cases.measured import load_measured
    from cases.errors import MeasuredDataError

    path = tmp_path / "lab.xlsx"
    path.write_bytes(b"PK\x03\x04\x14\x00\x06\x00" + bytes(64))
    with pytest.raises(MeasuredDataError, match=r"measured data '.*lab\.xlsx': not a text CSV"):
        load_measured(path)


# ------------------------------------------------- library callers, the run cache, diagnose's scratch space
class _Killed(BaseException):
    """An interrupt in the middle of a run (a BaseException, as KeyboardInterrupt is, but one pytest lets by)."""

def _old_set(out: Path, names) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    for n in names:
        (out / n).write_text(f"old {n}")
    return {n: (out / n).read_text() for n in names}


@pytest.mark.parametrize("solver", ["fem", "dem"])
def test_a_direct_api_run_with_out_dir_is_one_staged_writer(tmp_path, monkeypatch, solver):
    """``fem.api.run`` / ``dem.api.run`` called with ``out_dir`` (not through the CLI): refused while another
    run holds the folder, before any work; and a run interrupted after writing frames leaves the folder's old
    set as it was (before: no lock, frames written over the old ones in place)."""
    import dem.virtual.common
    import dem.virtual.compression
    import fem.record

    if solver == "fem":
        from fem.api import run as api_run
        names = ["result.json", "fem.pvd", "fem_0000.vtu"]
        call = dict(layout="grit-h230", test="grit_shear")

        def half_run(layout, p, resolution, progress, writer):   # frames written, then the interrupt
            (writer.dir / "fem_0000.vtu").write_text("new")
            (writer.dir / "fem.pvd").write_text("new")
            raise _Killed

        monkeypatch.setattr(fem.record, "_run_grit", half_run)
    else:
        from dem.api import run as api_run
        names = ["result.json", "dem_compression_particles.pvd", "dem_compression_particles_0000.vtp"]
        call = dict(layout="matrix", test="compression")

        def half_run(sim, proto, progress, frame, checkpoint=None):
            (frame.dir / "dem_compression_particles_0000.vtp").write_text("new")
            (frame.dir / "dem_compression_particles.pvd").write_text("new")
            raise _Killed

        monkeypatch.setattr(dem.virtual.common, "make_simulation", lambda *a, **k: None)
        monkeypatch.setattr(dem.virtual.compression, "run_compression", half_run)
    out = tmp_path / "run"
    old = _old_set(out, names)
    with outdir.writer(out):
        with pytest.raises(outdir.OutputBusyError, match="another dtrs run is writing there.*choose another out_dir"):
            api_run(**call, out_dir=out, progress=False)
    with pytest.raises(_Killed):
        api_run(**call, out_dir=out, progress=False)
    assert {n: (out / n).read_text() for n in names} == old
    assert not outdir.is_incomplete(out)
    assert (out / outdir.STAGING_DIR / names[2]).read_text() == "new"     # the half run stayed in staging


def test_a_direct_fem_run_commits_its_set_and_the_runner_is_not_locked_twice(tmp_path):
    """A finished direct call replaces the old set as one (the stale frame goes); through the runner (which
    holds the folder and passes its staging folder) the same call is not refused by its own lock."""
    from fem.api import run as api_run

    out = tmp_path / "run"
    _old_set(out, ["fem_0099.vtu"])
    rec = api_run("grit-h230", test="grit_shear", out_dir=out, progress=False)
    assert ResultRecord.load(out / "result.json").critical_force_n == rec.critical_force_n
    frames = {p.name for p in out.glob("fem_*.vtu")}
    assert frames and "fem_0099.vtu" not in frames and not (out / outdir.STAGING_DIR).exists()
    r2, reused = runner.run_case(get_layout("grit-h230"), "fem", test="grit_shear", out_dir=tmp_path / "r",
                                 progress=False, vtk=False)
    assert not reused and r2.critical_force_n == rec.critical_force_n
    assert (tmp_path / "r" / "result.json").is_file() and not (tmp_path / "r" / outdir.STAGING_DIR).exists()


def test_two_calibrations_never_compute_one_cache_entry(tmp_path, monkeypatch, capsys):
    """The DEM run cache: while one process computes an entry, another asking for it waits (saying so) and
    then returns that record instead of computing it again and overwriting it."""
    import threading

    import dem.virtual.common
    from dem import params as P
    from dem.record import run, run_cache_key
    from dem.virtual.compression import CompressionProtocol

    def computed(*a, **k):
        raise AssertionError("the entry was computed a second time")

    monkeypatch.setattr(dem.virtual.common, "make_simulation", computed)
    proto = CompressionProtocol(side_mm=3.0, max_strain=0.01)
    level = P.load(None, level="coarse")[0]["levels"]["coarse"]
    lay = get_layout("matrix")
    key = run_cache_key(lay, "compression", "coarse", 0, level, "clump", proto)
    theirs = ResultRecord(test="compression", solver="dem", case="matrix", resolution="coarse",
                          layout_hash=lay.content_hash(), thickness_mm=lay.specimen.thickness_mm, peak_force_n=1.0,
                          ucs_mpa=100.0, e_gpa=50.0, nu=0.2, seed=0)
    got = {}

    def second():
        try:
            got["rec"] = run("matrix", test="compression", progress=False, vtk=False, protocol=proto,
                             cache_dir=tmp_path)
        except BaseException as exc:        # noqa: BLE001 (reported by the assertion below)
            got["error"] = exc

    import fcntl

    fd = os.open(tmp_path / f"compression-{key}.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)           # the first calibration, computing the entry
    try:
        t = threading.Thread(target=second)
        t.start()
        t.join(1.0)
        assert t.is_alive(), got             # waiting, not computing
        theirs.save(tmp_path / f"compression-{key}.json")
    finally:
        os.close(fd)                         # its record written, it lets go
    t.join(30.0)
    assert not t.is_alive() and "error" not in got, got
    assert got["rec"].to_dict() == theirs.to_dict()
    assert "waiting for it" in capsys.readouterr().err


def test_diagnose_dask_scratch_goes_inside_the_out_tree(tmp_path, monkeypatch):
    """`dtrs diagnose --workers N`: the local cluster's scratch space is OUT/.dask-scratch (before: the system
    temp folder), through the sweep's cluster helper; the command passes its --out."""
    from compare.cli import main
    from compare.diagnose import pipeline

    def where(job):                          # (a nested function: dask ships it by value)
        from distributed import get_worker
        return get_worker().local_directory

    monkeypatch.setattr(pipeline, "_job", where)
    dirs = pipeline.run_jobs([1, 2], workers=2, progress=False, scratch_root=tmp_path / "out")
    for d in dirs:
        assert Path(d).resolve().is_relative_to((tmp_path / "out" / ".dask-scratch").resolve()), d
    seen = {}

    def fake_diagnose(rows, **kw):
        seen.update(kw)
        raise pipeline.DiagnoseError("stopped by the test")

    monkeypatch.setattr(pipeline, "diagnose", fake_diagnose)
    csv = tmp_path / "measured.csv"
    csv.write_text('case,quantity,value,std,n,note\n"grit:h_um=250,size_um=550",critical_force_n,60,3,10,t\n')
    assert main(["diagnose", str(csv), "--workers", "2", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert Path(seen["scratch_root"]) == tmp_path / "o"
