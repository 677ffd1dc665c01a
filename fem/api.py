"""The front door of the FEM: ``run`` a virtual test (:mod:`fem.record`), ``calibrate`` the parameter file
(:mod:`fem.calibrate`), ``params_hash``. Nothing in ``fem`` imports this module.

Bad input raises ValueError (:class:`fem.errors.FEMInputError`) naming the
field, the value and what is allowed, before any mesh is built.
"""

from __future__ import annotations

from . import params as params_mod
from .record import TESTS, run

__all__ = ["TESTS", "calibrate", "params_hash", "run"]


def calibrate(out_path, resolutions=("coarse",), progress=True) -> dict:
    """Run the calibration (see :mod:`fem.calibrate`) and write the parameter file; return its content."""
    from .calibrate import calibrate as _calibrate

    return _calibrate(out_path, resolutions=resolutions, progress=progress)


def params_hash(params=None, resolution="coarse") -> str:
    """The params_hash a run with these parameters records (for resuming work)."""
    p, _ = params_mod.load(params)
    return params_mod.params_hash(p)
