"""Checkpoints of a running virtual test, so that an interrupted long run resumes where it stopped.

A fine-level bend takes one to two hours on one core, longer than a session
may last. Every ``every_s`` seconds of wall time (default 300 s,
``DTRS_CHECKPOINT_S``), at a record boundary, the driver hands its loop
state and the whole :class:`dem.engine.Simulation` to :meth:`Checkpoint.tick`,
which pickles both to ``path`` atomically (a temporary file in the same
folder, then ``os.replace``: a kill during the write leaves the previous
checkpoint whole). A rerun of the same run finds the file, checks that it
belongs to the same run (``key``: :func:`dem.record.run_cache_key`, which hashes
the layout, level parameters, seed, protocol and the DEM sources), restores
the simulation's state in place and goes on from the saved record.

At a record boundary the simulation's arrays are its whole state (the contact
list is rebuilt at the start of each chunk from the positions and the saved
contact shear springs), so a resumed run writes the same record, bit for bit,
as one that was never stopped (tests/dem/test_checkpoint.py). The file is
deleted once the record is written. A checkpoint of another run (another key,
another format) is ignored with a warning and overwritten.
"""

from __future__ import annotations

import os
import pickle
import sys
import time
import warnings
from pathlib import Path

from cases import atomic_write_bytes

FORMAT = 1
DEFAULT_EVERY_S = 300.0


def default_every_s() -> float:
    """Seconds of wall time between checkpoints: ``DTRS_CHECKPOINT_S`` if set, else 300."""
    env = os.environ.get("DTRS_CHECKPOINT_S")
    if not env:
        return DEFAULT_EVERY_S
    try:
        v = float(env)
    except ValueError:
        raise ValueError(f"DTRS_CHECKPOINT_S = {env!r}: allowed a number of seconds >= 0") from None
    if not v >= 0:
        raise ValueError(f"DTRS_CHECKPOINT_S = {env!r}: allowed a number of seconds >= 0")
    return v


class Checkpoint:
    """Periodic atomic snapshot of one run (see the module docstring).

    path: the checkpoint file; key: what identifies the run (a mismatch means another run's file);
    every_s: wall seconds between snapshots (0: at every record, for tests)."""

    def __init__(self, path, key: str, every_s: float | None = None):
        self.path = Path(path)
        self.key = str(key)
        self.every_s = default_every_s() if every_s is None else float(every_s)
        if not self.every_s >= 0:
            raise ValueError(f"Checkpoint.every_s = {every_s!r}: allowed a number of seconds >= 0")
        self._last = time.perf_counter()
        self.saved = 0               # snapshots written by this process
        self.resumed_step = None     # the step a restored run went on from
        self.wall_before_s = 0.0     # wall time the run had taken before it was resumed (all earlier processes)
        self._t_start = time.perf_counter()

    def restore(self, sim):
        """If ``path`` holds this run's checkpoint, put its simulation state into ``sim`` (in place) and
        return the driver's saved state (a dict); else return None."""
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as fh:
                doc = pickle.load(fh)
        except Exception as exc:       # a truncated or foreign file: never fatal, the run starts afresh
            warnings.warn(f"checkpoint {self.path}: unreadable ({exc!r}); starting the run afresh", stacklevel=2)
            return None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("key") != self.key:
            warnings.warn(f"checkpoint {self.path}: belongs to another run (key {doc.get('key') if isinstance(doc, dict) else '?'}"
                          f", this run {self.key}); starting afresh and overwriting it", stacklevel=2)
            return None
        threads = sim.__dict__.get("threads")
        sim.__dict__.clear()
        sim.__dict__.update(doc["sim"])
        if threads is not None:
            # the thread count is this process's (DTRS_DEM_THREADS), not the saving one's: a run saved on
            # two threads and resumed where numba has one failed in numba.set_num_threads; the state does
            # not depend on it (bit-identical across thread counts, tests/dem/test_kernels_equivalence.py)
            sim.threads = threads
        self.resumed_step = int(sim.step)
        self.wall_before_s = float(doc["wall_s"])
        print(f"dem: resuming from {self.path} at step {self.resumed_step:,} "
              f"({self.wall_before_s / 60:.1f} min of wall time already spent)", file=sys.stderr)
        return doc["driver"]

    def wall_s(self) -> float:
        """Wall time of the run so far, earlier processes included."""
        return self.wall_before_s + (time.perf_counter() - self._t_start)

    def tick(self, sim, driver_state: dict) -> bool:
        """Save if ``every_s`` has passed since the last save (or the start); returns whether it saved."""
        now = time.perf_counter()
        if now - self._last < self.every_s:
            return False
        self.save(sim, driver_state)
        self._last = time.perf_counter()
        return True

    def save(self, sim, driver_state: dict) -> None:
        doc = {"format": FORMAT, "key": self.key, "sim": sim.__dict__, "driver": driver_state,
               "wall_s": self.wall_s(), "saved_at": time.time()}
        atomic_write_bytes(self.path, pickle.dumps(doc, protocol=pickle.HIGHEST_PROTOCOL))
        self.saved += 1

    def clear(self) -> None:
        """Delete the checkpoint (the run's record is written)."""
        self.path.unlink(missing_ok=True)

    def info(self) -> dict:
        """What the record's ``extra`` says about checkpointing."""
        return {"resumed_from_step": self.resumed_step, "wall_before_resume_s": self.wall_before_s,
                "checkpoints_written": self.saved}


def resume(checkpoint: Checkpoint | None, sim, frame, names: tuple[str, ...]):
    """What a driver calls before its loop: None (no checkpoint, or none of this run), or the saved values
    of its loop variables ``names`` in that order, with ``sim`` restored in place and the VTK series'
    frames so far put back into ``frame``."""
    if checkpoint is None:
        return None
    saved = checkpoint.restore(sim)
    if saved is None:
        return None
    if frame is not None:
        frame.frames = list(saved.get("vtk_frames", []))
    return tuple(saved[k] for k in names)


def tick(checkpoint: Checkpoint | None, sim, frame, **state) -> None:
    """What a driver calls at the end of each record: save ``state`` (its loop variables) and ``sim`` when
    the checkpoint is due."""
    if checkpoint is not None:
        checkpoint.tick(sim, {**state, "vtk_frames": list(frame.frames) if frame is not None else []})
