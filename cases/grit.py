"""Grit-shear statistics that both solvers and the cross-check share.

A 2D hexagon's critical force depends on its orientation, so a grit case is run at every orientation of
:func:`cases.catalogue.grit_orientation_set` and summarised by the mean; a DEM packing is one random
draw, so a mean over packings carries the standard error over packings.
"""

from __future__ import annotations

import math


def packing_standard_error(seed_means) -> float | None:
    """Standard error of a grit mean over packings: the sample std of the packings' means / sqrt(n)
    (None below two packings; None entries are left out).

    The packing, not the run, is the independent draw: within a packing the six orientations are close
    while the packings' means differ by up to 2 x, so std(all runs) / sqrt(runs) would understate the
    error by about 2 x (docs/validation-dem.md)."""
    m = [float(v) for v in seed_means if v is not None]
    if len(m) < 2:
        return None
    mean = sum(m) / len(m)
    return math.sqrt(sum((v - mean) ** 2 for v in m) / (len(m) - 1)) / math.sqrt(len(m))
