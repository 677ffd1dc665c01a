"""Errors raised by the cases layer.

Every message names the field, the offending value and what is allowed, so a
user can fix the input without reading the code.
"""


class CasesError(ValueError):
    """Base class: bad input to the cases layer."""


class LayoutError(CasesError):
    """A layout that violates its geometric constraints."""


class SpecError(CasesError):
    """A spec string or case name that cannot be understood."""


class PackingError(LayoutError):
    """A generator could not place the requested grains."""


class MeasuredDataError(CasesError):
    """A measured-data file with a bad row or column."""


class ResultError(CasesError):
    """A result record that is incomplete or inconsistent."""
