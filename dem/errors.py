"""Errors raised by the DEM solver."""


class DemError(Exception):
    """Base class of DEM errors."""


class DemInstabilityError(DemError, RuntimeError):
    """A run went unstable (energy created, particles leaving, timestep above the stable one).

    Never caught inside dem: an unstable run must not return a number.
    """
