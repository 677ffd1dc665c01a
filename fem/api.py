"""The front door of the FEM: ``run`` a virtual test (:mod:`fem.record`), ``calibrate`` the parameter file
(:mod:`fem.calibrate`), ``params_hash``, and what the command line asks of a solver
(:class:`compare.solvers.SolverApi`). Nothing in ``fem`` imports this module.

Bad input raises ValueError (:class:`fem.errors.FEMInputError`) naming the
field, the value and what is allowed, before any mesh is built.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from . import params as params_mod
from .record import TESTS, run

__all__ = ["SEEDED", "TESTS", "add_cli_options", "calibrate", "cli_options", "code_hash", "default_seeds",
           "params_hash", "run", "shipped_params"]

#: the mesh and the solve are fixed by the layout and the resolution: a run does not depend on its seed
#: (the seed is recorded only)
SEEDED = False

#: fem modules that cannot change a run's numbers (errors, the VTK writer, the calibration driver, this
#: front door); every other source of the package is hashed by :func:`code_hash`
_NUMBERLESS_SOURCES = ("api.py", "calibrate.py", "errors.py", "vtk.py")


def calibrate(out_path, resolutions=("coarse",), progress=True) -> dict:
    """Run the calibration (see :mod:`fem.calibrate`) and write the parameter file; return its content."""
    from .calibrate import calibrate as _calibrate

    return _calibrate(out_path, resolutions=resolutions, progress=progress)


def params_hash(params=None, resolution="coarse") -> str:
    """The params_hash a run with these parameters records (for resuming work)."""
    p, _ = params_mod.load(params)
    return params_mod.params_hash(p)


def shipped_params() -> dict:
    """The shipped parameter file (fem/params/default.json), validated."""
    return params_mod.load(None)[0]


def default_seeds(check: str, resolution: str) -> tuple[int, ...]:
    """One run per check: the FEM does not depend on its seed."""
    return (0,)


def add_cli_options(command: str, parser) -> list:
    """The FEM has no options of its own on the command line."""
    return []


def cli_options(command: str, args) -> dict:
    return {}


@functools.lru_cache(maxsize=None)
def code_hash(test: str = "bend") -> str:
    """Hash of the FEM sources that can decide a run's numbers (every module of the package but
    :data:`_NUMBERLESS_SOURCES`; the same for every test), read once per process; compare.store keys
    its FEM entries on it, so an edit of the solver never serves a stale record."""
    if test not in TESTS:
        raise ValueError(f"test = {test!r}: allowed {list(TESTS)}")
    root = Path(__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in _NUMBERLESS_SOURCES:
            continue
        h.update(rel.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]
