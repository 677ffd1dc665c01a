"""One result store for both solvers: a finished run is found by what decides its numbers.

A run's key is the content of its inputs and of the code that turns them into numbers:

    layout (content hash), solver, test, resolution, seed, parameters (content hash), code (hash of the
    solver's sources that decide the numbers)

For the DEM the key is :func:`dem.api.run_cache_key` itself (the key of the DEM's calibration cache), so the
two share one resume rule; for the FEM the same fields with the FEM's parameter hash and the hash of the
``fem`` package's sources. Each run lives in its own folder ``ROOT/SOLVER/TEST-KEY/``: ``key.json`` (the
key's fields), the solver's VTK files and ``result.json``, written through :func:`cases.outdir.writer`: one
process per entry (a lock), the run staged in the entry's staging folder and committed as one set, so a folder
with ``result.json`` and no commit journal is a finished run, and a run killed midway leaves only its staging
folder (with the DEM's checkpoint, which the same run picks up).

Where the store lives: ``$DTRS_STORE`` when set (a folder the user names, e.g. a cache shared between
output trees), else ``OUT/store`` under the command's ``--out`` tree. Nothing is written anywhere else.

``dtrs store ls`` lists the entries and says which are stale (made by code or parameters other than the
current ones); ``dtrs store gc`` deletes stale entries and unfinished folders.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from cases import CasesError, Layout, ResultRecord, atomic_write_text, get_layout, outdir
from cases.result import RESOLUTIONS, SOLVERS, TESTS

ENV_VAR = "DTRS_STORE"
RESULT_FILE = "result.json"
KEY_FILE = "key.json"


class StoreError(CasesError):
    """A store that cannot be located or an entry that cannot be read."""


def _solver_api(solver):
    if solver not in SOLVERS:
        raise StoreError(f"solver = {solver!r}: allowed {list(SOLVERS)}")
    from .solvers import solver_api

    return solver_api(solver)


def store_root(out: str | Path | None = None) -> Path:
    """``$DTRS_STORE`` if set, else ``out/store``; neither: a StoreError naming both."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    if out is None:
        raise StoreError(f"result store: no location; set {ENV_VAR}=FOLDER or pass --out DIR (store in DIR/store)")
    return Path(out) / "store"


def code_hash(solver: str, test: str) -> str:
    """Hash of the solver's sources that decide a ``test`` run's numbers (its api's ``code_hash``)."""
    return _solver_api(solver).code_hash(test)


@dataclass(frozen=True)
class RunKey:
    solver: str
    test: str
    resolution: str
    seed: int
    layout_hash: str
    params_hash: str
    code_hash: str
    case: str          # the layout's label (not part of the digest: the content is)
    digest: str

    @property
    def folder(self) -> str:
        return f"{self.solver}/{self.test}-{self.digest}"


def run_key(layout: Layout, solver: str, test: str = "bend", resolution: str = "coarse", seed: int = 0,
            params=None) -> RunKey:
    """The key of one run (cheap: hashes, no meshing or packing)."""
    if solver not in SOLVERS:
        raise StoreError(f"solver = {solver!r}: allowed {list(SOLVERS)}")
    if test not in TESTS:
        raise StoreError(f"test = {test!r}: allowed {list(TESTS)}")
    if resolution not in RESOLUTIONS:
        raise StoreError(f"resolution = {resolution!r}: allowed {list(RESOLUTIONS)}")
    api = _solver_api(solver)
    p_hash = api.params_hash(params, resolution)
    c_hash = code_hash(solver, test)
    if hasattr(api, "run_key"):   # the DEM: its own run-cache key, so its calibration cache and the store agree
        digest = api.run_key(layout, test, resolution, seed, params)
    else:
        text = json.dumps({"layout": layout.content_hash(), "solver": solver, "test": test,
                           "resolution": resolution, "seed": seed, "params": p_hash, "code": c_hash}, sort_keys=True)
        digest = hashlib.sha256(text.encode()).hexdigest()[:24]
    return RunKey(solver, test, resolution, int(seed), layout.content_hash(), p_hash, c_hash, layout.label, digest)


@dataclass
class Entry:
    """One folder of the store as ``dtrs store ls`` shows it."""

    folder: str
    solver: str
    test: str
    resolution: str
    case: str
    seed: int | None
    finished: bool
    current: bool | None       # made by the current code (None: the key file is unreadable)
    trs_mpa: float | None
    wall_s: float | None
    bytes: int


class Store:
    """The result store at ``root`` (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    @classmethod
    def at(cls, out: str | Path | None = None) -> "Store":
        return cls(store_root(out))

    def entry_dir(self, key: RunKey) -> Path:
        return self.root / key.folder

    def get(self, key: RunKey) -> ResultRecord | None:
        """The finished record of ``key``, or None."""
        path = self.entry_dir(key) / RESULT_FILE
        if not path.is_file() or outdir.is_incomplete(path.parent):
            return None
        try:
            rec = ResultRecord.load(path)
        except (CasesError, ValueError):
            return None
        same = (rec.layout_hash == key.layout_hash and rec.solver == key.solver and rec.test == key.test
                and rec.resolution == key.resolution and rec.seed == key.seed)
        return rec if same else None

    def run(self, case: str | Layout, solver: str, test: str = "bend", resolution: str = "coarse", seed: int = 0,
            params=None, force: bool = False, progress: bool = False,
            vtk: bool = True) -> tuple[ResultRecord, bool, Path]:
        """The stored record of this run, or run it now into its entry folder; returns (record, reused, folder)."""
        from .runner import check_run_args

        check_run_args(test, resolution, seed)
        layout = case if isinstance(case, Layout) else get_layout(case)
        key = run_key(layout, solver, test, resolution, seed, params)
        folder = self.entry_dir(key)
        if not force:
            rec = self.get(key)
            if rec is not None:
                return rec, True, folder
        # one writer per entry, the run staged and committed as one set (cases.outdir): a second process
        # asking for the same run is refused while this one computes, and a kill leaves no half entry
        with outdir.writer(folder, what="store entry") as out:
            if not force:
                rec = self.get(key)     # finished by another process while this one waited for the lock
                if rec is not None:
                    return rec, True, folder
            atomic_write_text(folder / KEY_FILE, json.dumps(asdict(key), indent=1))
            staging = out.begin()
            rec = _solver_api(solver).run(layout, test=test, resolution=resolution, seed=seed, params=params,
                                          out_dir=staging, progress=progress, vtk=vtk)
            rec.versions = {**rec.versions, "code_hash": key.code_hash}
            rec.save(staging / RESULT_FILE)
            out.commit()
        return rec, False, folder

    # ------------------------------------------------------------ listing and clean-up
    def entries(self) -> list[Entry]:
        out = []
        if not self.root.is_dir():
            return out
        for solver_dir in sorted(p for p in self.root.iterdir() if p.is_dir() and not p.name.startswith(".")):
            for d in sorted(p for p in solver_dir.iterdir() if p.is_dir() and not p.name.startswith(".")):
                size = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
                key = rec = None
                try:
                    key = json.loads((d / KEY_FILE).read_text())
                except (OSError, ValueError):
                    pass
                if (d / RESULT_FILE).is_file():
                    try:
                        rec = ResultRecord.load(d / RESULT_FILE)
                    except (CasesError, ValueError):
                        rec = None
                current = None
                if key is not None:
                    try:
                        current = key["code_hash"] == code_hash(key["solver"], key["test"])
                    except (KeyError, StoreError):
                        current = None
                out.append(Entry(f"{solver_dir.name}/{d.name}", (key or {}).get("solver", solver_dir.name),
                                 (key or {}).get("test", d.name.split("-")[0]), (key or {}).get("resolution", "?"),
                                 (key or {}).get("case", "?"), (key or {}).get("seed"), rec is not None, current,
                                 rec.trs_mpa if rec else None, rec.wall_s if rec else None, size))
        return out

    def gc(self, dry_run: bool = False, unfinished: bool = False) -> list[Entry]:
        """Delete entries made by other code than the current (stale) and, with ``unfinished``, folders without
        a finished record (a killed run's checkpoint goes with them, and so would a run in progress: off by
        default); returns what was (or would be) deleted."""
        gone = [e for e in self.entries() if (e.finished and e.current is not True) or (unfinished and not e.finished)]
        if not dry_run:
            for e in gone:
                shutil.rmtree(self.root / e.folder, ignore_errors=True)
        return gone
