"""The one place where compare names a solver: each name and the ``api`` module that fronts it.

A solver is a package whose ``api`` module has what :class:`SolverApi` lists. The solvers never import
each other; compare reaches them only through :func:`solver_api`, so a reader (or a tool) can follow
every call from the command line into a solver from here. What only one solver knows (the DEM's
calibration flags, its thread count, how many packings a check runs) lives in that solver's ``api``
and is declared to the command line by it (:meth:`SolverApi.add_cli_options`).

A solver is imported when it is first asked for: ``dtrs cases`` needs none.
"""

from __future__ import annotations

import argparse
from typing import Protocol

from cases import CasesError, ResultRecord


class SolverApi(Protocol):
    """What compare uses of a solver's ``api`` module."""

    #: the virtual tests this solver runs (a subset of cases.result.TESTS)
    TESTS: tuple[str, ...]
    #: True where a run's numbers depend on its seed (the DEM's packing); a check then runs several seeds
    SEEDED: bool

    def run(self, layout, test: str, resolution: str, seed: int, params, out_dir, progress: bool,
            vtk: bool) -> ResultRecord: ...

    def calibrate(self, out_path, resolutions: tuple[str, ...], progress: bool, **options) -> dict: ...

    def params_hash(self, params, resolution: str) -> str:
        """The hash a record made with these parameters carries (for resuming finished runs)."""

    def code_hash(self, test: str) -> str:
        """The hash of the solver's sources that decide a ``test`` run's numbers (the result store's key,
        compare/store.py). A solver may also offer ``run_key(layout, test, resolution, seed, params)``, its own
        key of a run; the store then files the run under it (the DEM: its calibration cache's key)."""

    def shipped_params(self) -> dict:
        """The solver's shipped (calibrated) parameter document."""

    def default_seeds(self, check: str, resolution: str) -> tuple[int, ...]:
        """The seeds the check ``"compare"`` (the bend cross-check) or ``"grit"`` runs at ``resolution``."""

    def add_cli_options(self, command: str, parser) -> list[argparse.Action]:
        """Add this solver's own options of ``dtrs COMMAND`` to ``parser``; returns the actions added."""

    def cli_options(self, command: str, args: argparse.Namespace) -> dict:
        """Check this solver's options in ``args`` and return them as keyword arguments of the library
        call behind ``dtrs COMMAND`` (settings of the whole process, such as threads, are made here)."""


def _dem() -> SolverApi:
    import dem.api
    return dem.api


def _fem() -> SolverApi:
    import fem.api
    return fem.api


#: solver name -> the function that imports and returns its api
SOLVERS = {"dem": _dem, "fem": _fem}


class RunError(CasesError):
    """Bad arguments to a run (solver, test, resolution, seed), found before any expensive work."""


def solver_api(solver: str) -> SolverApi:
    """The api of ``solver``, imported; an unknown name raises :class:`RunError`."""
    if solver not in SOLVERS:
        raise RunError(f"solver = {solver!r}: allowed {list(SOLVERS)}")
    return SOLVERS[solver]()
