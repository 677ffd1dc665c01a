"""Errors of the FEM half. Bad input is a ValueError (the CLI catches it before any expensive work)."""


class FEMInputError(ValueError):
    """A bad input: names the field, the value and what is allowed."""


class FEMConvergenceError(RuntimeError):
    """A load step that did not converge even at the smallest step size."""
