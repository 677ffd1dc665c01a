"""Checkpoints of a running virtual test, so that an interrupted long run resumes where it stopped.

A fine-level bend takes one to two hours on one core, longer than a session
may last. Every ``every_s`` seconds of wall time (default 300 s,
``DTRS_CHECKPOINT_S``), at a record boundary, the driver hands its loop
state and the :class:`dem.engine.Simulation` to :meth:`Checkpoint.tick`,
which writes both to ``path`` atomically (a temporary file in the same
folder, then ``os.replace``: a kill during the write leaves the previous
checkpoint whole). A rerun of the same run finds the file, checks that it
belongs to the same run (``key``: :func:`dem.record.run_cache_key`, which hashes
the layout, level parameters, seed, protocol and the DEM sources), restores
the simulation's state in place and goes on from the saved record.

A checkpoint is data, never code: one ``.npz`` file holding the state's
arrays and a JSON header (``header.json``, stored as bytes) that says what
they are. It is opened with ``numpy.load(allow_pickle=False)``, the header's
format and key are checked before any array is read, and the tree is rebuilt
only from JSON values, arrays, views of those arrays and the classes named in
:data:`RESTORABLE` (no import by name). A file dropped in an output folder by
someone else can therefore hold wrong numbers but cannot run code. Pickled
checkpoints of earlier versions (``*.pkl``) are never opened: the run warns
and starts afresh.

The simulation's model (:class:`dem.model.Model`) is not saved: the resumed
run's own is built from the same inputs (the key). At a record boundary the
simulation's arrays are its whole state (the contact list is rebuilt at the
start of each chunk from the positions and the saved contact shear springs),
so a resumed run writes the same record, bit for bit, as one that was never
stopped (tests/dem/test_checkpoint.py). The file is deleted once the record
is written. A checkpoint of another run (another key, another format) is
ignored with a warning and overwritten.
"""

from __future__ import annotations

import io
import json
import os
import sys
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np

from cases import atomic_write_bytes

FORMAT = 2                # 1: a pickle (never read again: a pickle can run code when loaded)
DEFAULT_EVERY_S = 300.0
HEADER = "header.json"
#: simulation attributes not saved: rebuilt by the resumed run from the inputs its key hashes
SIM_REBUILT = ("model",)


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


#: the only classes a checkpoint may rebuild, by their registered name: the drivers' loop-state objects,
#: each registered where it is defined (:func:`restorable`), so that this module imports no driver
RESTORABLE: dict[str, type] = {}


def restorable(name: str):
    """Class decorator: let checkpoints save and rebuild instances of the class under ``name``."""
    def register(cls):
        RESTORABLE[name] = cls
        return cls
    return register


class _Encoder:
    """A state tree -> (JSON-able tree, arrays). Arrays are stored once per object (identity kept); a view
    of a stored array is stored as (base, offset, shape, strides), so views stay views after a restore."""

    def __init__(self):
        self.arrays: dict[str, np.ndarray] = {}
        self._ids: dict[int, dict] = {}
        self._keep = []              # the encoded objects, alive until saved (ids stay unique)
        self._names = {cls: name for name, cls in RESTORABLE.items()}

    def _array(self, a: np.ndarray) -> dict:
        if a.dtype.hasobject:
            raise TypeError(f"checkpoint: an object array ({a.dtype}) is not data")
        ref = self._ids.get(id(a))
        if ref is not None:
            return ref
        base = a.base
        if isinstance(base, np.ndarray) and base.base is None and base.flags.c_contiguous and not base.dtype.hasobject:
            # a view (numpy points every view at the array owning the memory): store the owner once, the view
            # as where it sits in it
            owner = self._array(base)["$a"]
            off = a.__array_interface__["data"][0] - base.__array_interface__["data"][0]
            ref = {"$view": owner, "offset": int(off), "shape": list(a.shape), "strides": list(a.strides),
                   "dtype": a.dtype.str}
            self._ids[id(a)] = ref
            self._keep.append(a)
            return ref
        name = f"a{len(self.arrays)}"
        self.arrays[name] = a if a.flags.c_contiguous else a.copy(order="C")   # (ascontiguousarray makes 0-d 1-d)
        self._ids[id(a)] = {"$a": name}
        self._keep.append(a)
        return {"$a": name}

    def __call__(self, v):
        if v is None or isinstance(v, (bool, int, float, str)) and not isinstance(v, np.generic):
            return v
        if isinstance(v, np.ndarray):
            return self._array(v)
        if isinstance(v, np.generic):
            # inline, exactly: JSON writes a float by its shortest repr, which reads back to the same double
            if v.dtype.hasobject or v.dtype.kind not in "biuf":
                raise TypeError(f"checkpoint: a numpy {v.dtype} scalar is not data")
            return {"$np": v.dtype.str, "v": v.item()}
        if isinstance(v, list):
            return [self(x) for x in v]
        if isinstance(v, tuple):
            return {"$tuple": [self(x) for x in v]}
        if isinstance(v, dict):
            return {"$dict": [[self(k), self(x)] for k, x in v.items()]}
        name = self._names.get(type(v))
        if name is not None:
            return {"$object": name, "state": self(dict(vars(v)))}
        raise TypeError(f"checkpoint: {type(v).__module__}.{type(v).__name__} is not data (add it to RESTORABLE)")


def encode_state(sim_dict: dict, driver: dict) -> tuple[dict, dict]:
    """The simulation's attributes (less :data:`SIM_REBUILT`) and the driver's state as a JSON tree + arrays."""
    enc = _Encoder()
    tree = {"sim": {k: enc(v) for k, v in sim_dict.items() if k not in SIM_REBUILT}, "driver": enc(driver)}
    return tree, enc.arrays


class _Decoder:
    def __init__(self, arrays):
        self.arrays = arrays
        self._loaded: dict[str, np.ndarray] = {}
        self._classes = dict(RESTORABLE)

    def _array(self, name) -> np.ndarray:
        if not isinstance(name, str) or name not in self.arrays.files or name == HEADER:
            raise ValueError(f"checkpoint: no array {name!r}")
        if name not in self._loaded:
            self._loaded[name] = self.arrays[name]
        return self._loaded[name]

    def __call__(self, v):
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        if isinstance(v, list):
            return [self(x) for x in v]
        if not isinstance(v, dict) or len(v) == 0:
            raise ValueError(f"checkpoint: unexpected value {v!r:.80}")
        if "$a" in v:
            return self._array(v["$a"])
        if "$np" in v:
            dtype = np.dtype(v["$np"])
            if dtype.kind not in "biuf":
                raise ValueError(f"checkpoint: a numpy {dtype} scalar is not data")
            return dtype.type(v["v"])
        if "$view" in v:
            base = self._array(v["$view"])
            dtype = np.dtype(v["dtype"])
            if dtype.hasobject:
                raise ValueError("checkpoint: an object view")
            # np.ndarray checks that offset, shape and strides stay inside the base's buffer
            return np.ndarray(tuple(v["shape"]), dtype, buffer=base, offset=int(v["offset"]),
                              strides=tuple(v["strides"]))
        if "$tuple" in v:
            return tuple(self(x) for x in v["$tuple"])
        if "$dict" in v:
            return {self(k): self(x) for k, x in v["$dict"]}
        if "$object" in v:
            cls = self._classes.get(v["$object"])
            if cls is None:
                raise ValueError(f"checkpoint: class {v['$object']!r} is not one a checkpoint may hold "
                                 f"(allowed {sorted(self._classes)})")
            obj = cls.__new__(cls)
            obj.__dict__.update(self(v["state"]))
            return obj
        raise ValueError(f"checkpoint: unexpected value {v!r:.80}")


class Checkpoint:
    """Periodic atomic snapshot of one run (see the module docstring).

    path: the checkpoint file (``.npz``); key: what identifies the run (a mismatch means another run's file);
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

    def _warn_old_pickles(self) -> None:
        old = self.path.with_suffix(".pkl")          # this run's checkpoint under its old name
        if old.exists():
            warnings.warn(f"checkpoint {old}: a pickle from an older dtrs; not opened (loading a pickle can run "
                          f"code) and not used: the run starts afresh. Delete the file.", stacklevel=3)

    def restore(self, sim):
        """If ``path`` holds this run's checkpoint, put its simulation state into ``sim`` (in place) and
        return the driver's saved state (a dict); else return None."""
        self._warn_old_pickles()
        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as npz:
                head = json.loads(bytes(npz[HEADER]).decode())
                if not isinstance(head, dict) or head.get("format") != FORMAT or head.get("key") != self.key:
                    other = head.get("key") if isinstance(head, dict) else "?"
                    warnings.warn(f"checkpoint {self.path}: belongs to another run (key {other}, this run "
                                  f"{self.key}); starting afresh and overwriting it", stacklevel=2)
                    return None
                dec = _Decoder(npz)
                state = {str(k): dec(x) for k, x in head["sim"].items()}
                driver = dec(head["driver"])
                wall_before = float(head["wall_s"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile,
                UnicodeDecodeError) as exc:
            # a truncated or foreign file: never fatal, the run starts afresh
            warnings.warn(f"checkpoint {self.path}: unreadable ({exc!r}); starting the run afresh", stacklevel=2)
            return None
        if not isinstance(driver, dict) or not isinstance(state.get("step"), int):
            warnings.warn(f"checkpoint {self.path}: unreadable (no step or driver state); starting the run afresh",
                          stacklevel=2)
            return None
        threads = sim.__dict__.get("threads")
        kept = {k: sim.__dict__[k] for k in SIM_REBUILT if k in sim.__dict__}
        sim.__dict__.clear()
        sim.__dict__.update(state)
        sim.__dict__.update(kept)
        if threads is not None:
            # the thread count is this process's (DTRS_DEM_THREADS), not the saving one's: a run saved on
            # two threads and resumed where numba has one failed in numba.set_num_threads; the state does
            # not depend on it (bit-identical across thread counts, tests/dem/test_kernels_equivalence.py)
            sim.threads = threads
        self.resumed_step = int(sim.step)
        self.wall_before_s = wall_before
        print(f"dem: resuming from {self.path} at step {self.resumed_step:,} "
              f"({self.wall_before_s / 60:.1f} min of wall time already spent)", file=sys.stderr)
        return driver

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
        save_state(self.path, self.key, sim.__dict__, driver_state, self.wall_s())
        self.saved += 1

    def clear(self) -> None:
        """Delete the checkpoint (the run's record is written)."""
        self.path.unlink(missing_ok=True)

    def info(self) -> dict:
        """What the record's ``extra`` says about checkpointing."""
        return {"resumed_from_step": self.resumed_step, "wall_before_resume_s": self.wall_before_s,
                "checkpoints_written": self.saved}


def load_header(path) -> dict:
    """The JSON header of a checkpoint file (format, key, wall time, the state tree), without its arrays."""
    with np.load(path, allow_pickle=False) as npz:
        return json.loads(bytes(npz[HEADER]).decode())


def load_state(path) -> tuple[dict, dict]:
    """(simulation attributes, driver state) of a checkpoint file, for inspection and tests."""
    with np.load(path, allow_pickle=False) as npz:
        head = json.loads(bytes(npz[HEADER]).decode())
        dec = _Decoder(npz)
        return {str(k): dec(x) for k, x in head["sim"].items()}, dec(head["driver"])


def save_state(path, key: str, sim_dict: dict, driver: dict, wall_s: float = 0.0) -> None:
    """Write a checkpoint file from a simulation's attributes and a driver state (tests edit saved state)."""
    tree, arrays = encode_state(sim_dict, driver)
    head = {"format": FORMAT, "key": key, "wall_s": wall_s, "saved_at": time.time(), **tree}
    buf = io.BytesIO()
    np.savez(buf, **{HEADER: np.frombuffer(json.dumps(head).encode(), np.uint8)}, **arrays)
    atomic_write_bytes(path, buf.getvalue())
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
