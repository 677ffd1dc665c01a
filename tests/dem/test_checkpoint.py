"""An interrupted run, rerun, goes on from its checkpoint and writes the record an uninterrupted run writes."""

import numpy as np
import pytest

from cases.outdir import STAGING_DIR

from dem import checkpoint as C
from dem.api import run
from dem.engine import Simulation
from dem.virtual.bend import BendProtocol
from dem.virtual.compression import CompressionProtocol


class Killed(Exception):
    pass


def _kill_after(monkeypatch, calls):
    """Make Simulation.run_steps raise (a kill) on its ``calls``-th call from now on."""
    real = Simulation.run_steps
    count = {"n": 0}

    def wrapped(self, *a, **k):
        count["n"] += 1
        if count["n"] == calls:
            raise Killed
        return real(self, *a, **k)

    monkeypatch.setattr(Simulation, "run_steps", wrapped)
    return lambda: monkeypatch.setattr(Simulation, "run_steps", real)


def _same_record(a, b):
    assert a.deflection_mm == b.deflection_mm
    assert a.force_n == b.force_n
    assert a.peak_force_n == b.peak_force_n
    for name in ("trs_mpa", "ucs_mpa", "e_gpa", "nu", "stiffness_n_per_mm", "crack_path_mm"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("broken_bonds", "energies_j_per_m", "steps", "n_broken_bonds"):
        assert a.extra[name] == b.extra[name], name


def test_compression_killed_after_failure_began_resumes_to_the_same_record(tmp_path, monkeypatch):
    """A 3 mm block crushed to failure (bonds break, new contacts form), killed two thirds of the way
    (after bonds had broken), rerun: the same record, bit for bit, as the run never stopped."""
    proto = CompressionProtocol(side_mm=3.0)
    ref = run("matrix", test="compression", progress=False, vtk=False, protocol=proto, checkpoint=None)
    n_records = len(ref.deflection_mm) - 1
    assert ref.ucs_mpa is not None and ref.extra["n_broken_bonds"] > 0
    first_break = min(b["time_s"] for b in ref.extra["broken_bonds"])
    kill_at = int(0.67 * n_records)
    assert kill_at * proto.record_every * ref.extra["dt_s"] > first_break     # killed after the damage began

    monkeypatch.setenv("DTRS_CHECKPOINT_S", "0")           # a checkpoint at every record
    restore = _kill_after(monkeypatch, kill_at)
    out = tmp_path / "run"
    with pytest.raises(Killed):
        run("matrix", test="compression", progress=False, vtk=True, protocol=proto, out_dir=out)
    ck = out / STAGING_DIR / "checkpoint_compression.npz"     # a direct run with out_dir is staged
    assert ck.is_file() and not (out / "result.json").exists()
    saved_sim, _ = C.load_state(ck)
    assert saved_sim["step"] == (kill_at - 1) * proto.record_every
    assert int(np.sum(saved_sim["brk_step"] >= 0)) > 0
    restore()

    rec = run("matrix", test="compression", progress=False, vtk=True, protocol=proto, out_dir=out)
    _same_record(rec, ref)
    assert rec.extra["checkpoint"]["resumed_from_step"] == (kill_at - 1) * proto.record_every
    assert not ck.exists()                                  # deleted once the record is written
    assert (out / "result.json").is_file()
    # the VTK series spans the whole run: frames from before the kill are kept in the .pvd
    pvd = (out / "dem_compression_particles.pvd").read_text()
    assert pvd.count("<DataSet") == len(list(out.glob("dem_compression_particles_*.vtp")))


@pytest.mark.parametrize("saved_threads", [None, "more"])
def test_bend_resumes_from_a_run_cache_checkpoint(tmp_path, monkeypatch, saved_threads):
    """The calibration's path: a run cache. An elastic stretch of the coarse bar, killed, rerun.

    saved_threads="more": the checkpoint says it was saved on more threads than this process's numba
    has (a calibration paused on two threads and resumed on one); the run goes on with this process's
    thread count, to the same record. Before the fix it stopped in numba.set_num_threads ("The number
    of threads must be between 1 and 1")."""
    import numba
    proto = BendProtocol(max_travel_mm=0.01)
    ref = run("matrix", test="bend", progress=False, vtk=False, protocol=proto, checkpoint=None)
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "0")
    restore = _kill_after(monkeypatch, 20)
    with pytest.raises(Killed):
        run("matrix", test="bend", progress=False, protocol=proto, cache_dir=tmp_path)
    (ck,) = tmp_path.glob("bend-*.checkpoint.npz")
    restore()
    if saved_threads == "more":
        head = C.load_header(ck)
        sim_state, driver = C.load_state(ck)
        sim_state["threads"] = numba.config.NUMBA_NUM_THREADS + 1
        C.save_state(ck, head["key"], sim_state, driver, head["wall_s"])
    rec = run("matrix", test="bend", progress=False, protocol=proto, cache_dir=tmp_path)
    _same_record(rec, ref)
    assert rec.extra["checkpoint"]["resumed_from_step"] == 19 * proto.record_every
    assert rec.extra["threads"] <= numba.config.NUMBA_NUM_THREADS
    assert list(tmp_path.glob("*.checkpoint.npz")) == []
    assert len(list(tmp_path.glob("bend-*.json"))) == 1


def test_a_checkpoint_of_another_run_is_ignored_with_a_warning(tmp_path, monkeypatch):
    proto = BendProtocol(max_travel_mm=0.005)
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "0")
    restore = _kill_after(monkeypatch, 10)
    with pytest.raises(Killed):
        run("matrix", test="bend", progress=False, vtk=False, protocol=proto, out_dir=tmp_path)
    restore()
    other = BendProtocol(max_travel_mm=0.004)          # another protocol: another key
    with pytest.warns(UserWarning, match="belongs to another run"):
        rec = run("matrix", test="bend", progress=False, vtk=False, protocol=other, out_dir=tmp_path)
    assert rec.extra["checkpoint"]["resumed_from_step"] is None
    (tmp_path / STAGING_DIR).mkdir(exist_ok=True)         # removed when the last run committed
    (tmp_path / STAGING_DIR / "checkpoint_bend.npz").write_bytes(b"not a zip")
    with pytest.warns(UserWarning, match="unreadable"):
        run("matrix", test="bend", progress=False, vtk=False, protocol=other, out_dir=tmp_path)


def test_checkpoint_inputs_are_checked(monkeypatch):
    with pytest.raises(ValueError, match="checkpoint = 3"):
        run("matrix", test="bend", progress=False, checkpoint=3)
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "soon")
    with pytest.raises(ValueError, match="DTRS_CHECKPOINT_S = 'soon'"):
        C.default_every_s()
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "-1")
    with pytest.raises(ValueError, match="DTRS_CHECKPOINT_S"):
        C.default_every_s()


def test_grit_shear_killed_after_the_first_drop_resumes_to_the_same_record(tmp_path, monkeypatch):
    """The grit-shear driver carries its first-drop rule across the restart: killed after the rule has
    seen boundary damage, the resumed run finds the same critical force."""
    ref = run("grit-h230", test="grit_shear", progress=False, vtk=False, checkpoint=None)
    n_records = len(ref.deflection_mm) - 1
    kill_at = int(0.8 * n_records)
    monkeypatch.setenv("DTRS_CHECKPOINT_S", "0")
    restore = _kill_after(monkeypatch, kill_at)
    with pytest.raises(Killed):
        run("grit-h230", test="grit_shear", progress=False, vtk=False, out_dir=tmp_path)
    _, driver = C.load_state(tmp_path / STAGING_DIR / "checkpoint_grit_shear.npz")
    assert driver["rule"].running > 0
    restore()
    rec = run("grit-h230", test="grit_shear", progress=False, vtk=False, out_dir=tmp_path)
    _same_record(rec, ref)
    assert rec.critical_force_n == ref.critical_force_n and rec.extra["critical_by"] == ref.extra["critical_by"]


class _Payload:
    """A pickle whose loading runs code: it writes a marker file (the issue's reproduction also exited 42)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        import os
        return (os.system, (f"touch {self.marker}",))


def test_a_pickle_payload_in_the_out_folder_is_never_executed(tmp_path):
    """A crafted pickle under every name a checkpoint ever had, dropped in the out folder: the run
    warns that it ignores the old pickle, never loads it (the payload would write ``marker``), and
    finishes. A checkpoint is an .npz of arrays and a JSON header, loaded with allow_pickle=False."""
    import pickle
    marker = tmp_path / "payload-ran"
    out = tmp_path / "run"
    (out / STAGING_DIR).mkdir(parents=True)
    # in the folder and in its staging folder, where a direct run with out_dir keeps its checkpoint
    for folder in (out, out / STAGING_DIR):
        for name in ("checkpoint_bend.pkl", "checkpoint_bend.npz"):
            (folder / name).write_bytes(pickle.dumps(_Payload(marker)))
    proto = BendProtocol(max_travel_mm=0.002)
    with pytest.warns(UserWarning) as caught:
        rec = run("matrix", test="bend", progress=False, vtk=False, protocol=proto, out_dir=out)
    text = " ".join(str(w.message) for w in caught)
    assert "checkpoint_bend.pkl: a pickle from an older dtrs; not opened" in text
    assert "checkpoint_bend.npz: unreadable" in text
    assert not marker.exists()
    assert rec.extra["checkpoint"]["resumed_from_step"] is None


def test_an_npz_with_a_pickled_object_array_is_refused_unread(tmp_path):
    """The .npz route: an object array (np.save pickles it) under the right key is not loaded
    (allow_pickle=False): the run warns and starts afresh, the payload never runs."""
    import io
    import json
    marker = tmp_path / "payload-ran"
    path = tmp_path / "checkpoint_bend.npz"
    key = "this-run"
    head = {"format": C.FORMAT, "key": key, "wall_s": 0.0, "sim": {"step": 0, "x": {"$a": "a0"}}, "driver": {}}
    buf = io.BytesIO()
    np.savez(buf, **{C.HEADER: np.frombuffer(json.dumps(head).encode(), np.uint8)},
             a0=np.array([_Payload(marker)], dtype=object))
    path.write_bytes(buf.getvalue())
    ck = C.Checkpoint(path, key)
    with pytest.warns(UserWarning, match="unreadable"):
        assert ck.restore(object.__new__(Simulation)) is None
    assert not marker.exists()


def test_views_and_shared_arrays_survive_a_round_trip(tmp_path):
    """The simulation's bforce / btorque are views of bft (the kernel writes bft): restored, they are views
    of the restored bft still (a pickle made them copies), and one array held under two names stays one."""
    bft = np.arange(12.0).reshape(3, 4)
    ci = np.array([1, 2, 3])
    state = {"bft": bft, "bforce": bft[:, 0:2], "btorque": bft[:, 2:4], "ci": ci, "_cl_of": ci, "step": 7,
             "spectral": {"dt": np.float64(1.5), 3: (1, "a")}, "model": object()}
    C.save_state(tmp_path / "c.npz", "k", state, {"rule": None, "t": 0.25})
    sim, driver = C.load_state(tmp_path / "c.npz")
    assert "model" not in sim and driver == {"rule": None, "t": 0.25}
    sim["bft"][1, 0] = -1.0
    sim["bft"][2, 3] = -2.0
    assert sim["bforce"][1, 0] == -1.0 and sim["btorque"][2, 1] == -2.0
    assert sim["_cl_of"] is sim["ci"]
    assert sim["spectral"] == {"dt": 1.5, 3: (1, "a")} and type(sim["spectral"]["dt"]) is np.float64
