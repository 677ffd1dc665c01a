"""One writer per output folder, and a run's outputs replaced as one.

A run's outputs in its folder ``OUT`` are ``result.json`` and its VTK files
(``fem*.vtu``, ``dem_*.vtp`` and their ``.pvd``, :data:`OUTPUT_NAME`); other
files in the folder are never touched. :func:`writer` makes every run that writes
there go through three rules:

* **One writer.** ``OUT/.dtrs.lock`` is held with ``fcntl.flock`` for the
  whole run; a second run into the same folder is refused at once with
  :class:`OutputBusyError` naming the holder (pid, host, start). The kernel
  drops the lock when its process dies, so a lock file left by a killed run
  is stale by construction: the next run takes it (and says so).
* **Staged.** The solver writes into ``OUT/.dtrs-staging/``, never into
  ``OUT`` itself. A kill while it computes leaves ``OUT``'s previous set
  untouched (and, for the DEM, its checkpoint in the staging folder, from
  which the same command goes on).
* **Committed as one.** When the run is complete, :meth:`Staged.commit`
  writes the journal ``OUT/.dtrs-commit.json`` (the names it will move),
  deletes the old set (``result.json`` first), moves the new files in
  (``result.json`` last), removes the staging folder and then the journal.
  While the journal exists the folder is *incomplete*: nothing reuses it,
  and the next run under the lock finishes the moves before anything else
  (:func:`recover`). So after any interrupt ``OUT`` holds the old complete
  set, the new complete set, or a set the journal marks incomplete, never
  an unmarked mix.

The lock is advisory and local: ``flock`` on a network file system may not
exclude a run on another host.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from .errors import CasesError
from .result import atomic_write_text

LOCK_FILE = ".dtrs.lock"
STAGING_DIR = ".dtrs-staging"
JOURNAL_FILE = ".dtrs-commit.json"
RESULT_FILE = "result.json"
#: what a run writes besides result.json: the solvers' VTK frames and their .pvd index (fem/vtk.py writes
#: fem_NNNN.vtu and fem.pvd, dem/vtk.py dem_TEST_{particles,bonds}[_NNNN].vtp and .pvd); only files so named
#: are a run's old set, so other files a user keeps in the folder are never touched
OUTPUT_NAME = re.compile(r"(fem|dem_[a-z_]+)(_\d+)?\.(vtu|vtp|pvd)")


class OutputDirError(CasesError):
    """An output path that cannot be a folder (an existing file, a file on its way)."""


class OutputBusyError(CasesError):
    """Another live run holds the output folder."""


def check_out_dir(path, what: str = "--out") -> Path:
    """The folder ``path`` (made if missing); OutputDirError where it is, or lies under, a file."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"{what} = {str(path)!r}: exists and is not a folder; allowed a new or existing folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise OutputDirError(f"{what} = {str(path)!r}: cannot be made a folder ({exc.strerror}: a file lies on "
                             f"its path); allowed a new or existing folder") from None
    except PermissionError as exc:
        raise OutputDirError(f"{what} = {str(path)!r}: not writable ({exc.strerror})") from None
    return out


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: the staging folders this process's :func:`writer` calls hold (resolved paths): a solver's ``run`` given one
#: of them as ``out_dir`` is already inside a held, staged run and writes there directly (no second lock)
_HELD_STAGING: set[str] = set()


def is_held_staging(path) -> bool:
    """Whether ``path`` is the staging folder of a :func:`writer` this process holds."""
    return str(Path(path).resolve()) in _HELD_STAGING


class _Lock:
    def __init__(self, out: Path, name: str = LOCK_FILE):
        self.path = out / name
        self.fd = None

    def acquire(self, wait: bool = False, what: str = "--out") -> None:
        """Take the lock; held by another process: OutputBusyError, or with ``wait`` a message on stderr
        naming the holder and then a wait until it is released."""
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            if not wait:
                os.close(fd)
                raise OutputBusyError(
                    f"output folder {str(self.path.parent)!r}: another dtrs run is writing there "
                    f"({holder}); wait for it to finish or choose another {what}") from None
            print(f"dtrs: {self.path}: held by another run ({holder}); waiting for it", file=sys.stderr, flush=True)
            fcntl.flock(fd, fcntl.LOCK_EX)
        old = _read_holder_dict(fd)
        if old and old.get("host") == socket.gethostname() and isinstance(old.get("pid"), int) \
                and old["pid"] != os.getpid() and not _pid_alive(old["pid"]):
            print(f"dtrs: {self.path}: the lock of pid {old['pid']} (no longer running) was stale; taken over",
                  file=sys.stderr)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "since_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}).encode())
        self.fd = fd

    def release(self) -> None:
        # the file stays: unlinking a flock-ed file lets a third process lock a new inode beside a second one
        if self.fd is not None:
            os.ftruncate(self.fd, 0)     # a finished run leaves no holder: only a killed run's pid stays behind
            os.close(self.fd)
            self.fd = None


def _read_holder_dict(fd) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        data = json.loads(os.read(fd, 4096).decode() or "{}")
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _read_holder(fd) -> str:
    d = _read_holder_dict(fd)
    if not d:
        return "holder unknown"
    return f"pid {d.get('pid')} on {d.get('host')}, since {d.get('since_utc')}"


def is_incomplete(out_dir) -> bool:
    """Whether ``out_dir``'s outputs are being replaced (a commit's journal is there)."""
    return (Path(out_dir) / JOURNAL_FILE).exists()


def _is_output(p: Path) -> bool:
    return p.is_file() and (p.name == RESULT_FILE or OUTPUT_NAME.fullmatch(p.name) is not None)


def _pvd_files(pvd: Path) -> set[str]:
    return set(re.findall(r'file="([^"]+)"', pvd.read_text(errors="replace")))


def _finish(out: Path, names: list[str]) -> None:
    """The commit's moves, idempotent (a rerun after a kill in the middle picks up where it stopped)."""
    staging = out / STAGING_DIR
    keep = set(names)
    if (staging / RESULT_FILE).exists():
        (out / RESULT_FILE).unlink(missing_ok=True)       # the old record goes first: no old record beside new frames
    for p in list(out.iterdir()):
        if _is_output(p) and p.name not in keep:
            p.unlink()
    for name in sorted(names, key=lambda n: n == RESULT_FILE):      # result.json last
        src = staging / name
        if src.exists():
            os.replace(src, out / name)
    shutil.rmtree(staging, ignore_errors=True)
    (out / JOURNAL_FILE).unlink(missing_ok=True)


def recover(out_dir) -> bool:
    """Finish a commit a kill interrupted; returns whether the folder is complete (no journal left)."""
    out = Path(out_dir)
    journal = out / JOURNAL_FILE
    if not journal.exists():
        return True
    try:
        names = json.loads(journal.read_text())["moving"]
        assert isinstance(names, list) and all(isinstance(n, str) and "/" not in n for n in names)
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        return False                      # left marked incomplete: the next run recomputes
    staging = out / STAGING_DIR
    if not staging.is_dir() and not (out / RESULT_FILE).exists():
        return False
    _finish(out, names)
    print(f"dtrs: {out}: finished replacing the outputs an interrupted run had begun to replace", file=sys.stderr)
    return True


class Staged:
    """The staging folder of one run into ``out`` (see the module docstring)."""

    def __init__(self, out: Path):
        self.out = out
        self.dir = out / STAGING_DIR

    def begin(self) -> Path:
        """The folder the solver writes to. A staging folder left by a killed run is kept if it holds a
        DEM checkpoint (the run goes on from it), else emptied."""
        if self.dir.is_dir() and not any(self.dir.glob("checkpoint_*")):
            shutil.rmtree(self.dir)
        self.dir.mkdir(exist_ok=True)
        _HELD_STAGING.add(str(self.dir.resolve()))
        return self.dir

    def commit(self) -> None:
        """Replace ``out``'s outputs by the staged ones as one (journal, delete old, move new)."""
        if not (self.dir / RESULT_FILE).is_file():
            raise RuntimeError(f"{self.dir}: no {RESULT_FILE}; nothing complete to commit")
        listed: set[str] = set()
        for pvd in self.dir.glob("*.pvd"):
            listed |= _pvd_files(pvd)
        names = []
        for p in sorted(self.dir.iterdir()):
            if not p.is_file() or p.name.startswith(".") or p.name.startswith("checkpoint_"):
                continue
            if p.suffix in (".vtu", ".vtp") and p.name not in listed:
                continue                  # a frame of an earlier attempt that this run's series does not list
            names.append(p.name)
        atomic_write_text(self.out / JOURNAL_FILE, json.dumps({"moving": names}))
        _finish(self.out, names)


@contextmanager
def writer(out_dir, what: str = "--out"):
    """Hold ``out_dir`` for one run: the folder made, locked, any interrupted commit finished; yields a
    :class:`Staged`. The lock is released on the way out, whatever happens."""
    out = check_out_dir(out_dir, what)
    lock = _Lock(out)
    lock.acquire(what=what)
    staged = Staged(out)
    try:
        recover(out)
        yield staged
    finally:
        _HELD_STAGING.discard(str(staged.dir.resolve()))
        lock.release()


@contextmanager
def entry_lock(folder, name: str):
    """Hold ``folder/name`` (a lock file, ``fcntl.flock``) for one cache entry's computation: another
    process holding it is named on stderr and waited for (so two runs never compute one entry at once).
    The file stays (see :meth:`_Lock.release`)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = _Lock(folder, name)
    lock.acquire(wait=True)
    try:
        yield
    finally:
        lock.release()
