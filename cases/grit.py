"""Grit-shear statistics that both solvers and the cross-check share.

A 2D hexagon's critical force depends on its orientation, so a grit case is run at every orientation of
:func:`cases.catalogue.grit_orientation_set` and summarised by the mean; a DEM packing is one random
draw, so a mean over packings carries the standard error over packings.
"""

from __future__ import annotations

import math

import numpy as np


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


def force_summary(forces) -> dict:
    """Mean, sample standard deviation (0 for one force), minimum and maximum of critical forces (N);
    every value None where there is no force or one of them is None (a run that found no debonding
    is never averaged away)."""
    f = list(forces)
    if not f or any(v is None for v in f):
        return {"mean_n": None, "std_n": None, "min_n": None, "max_n": None}
    a = np.asarray(f, dtype=float)
    return {"mean_n": float(a.mean()), "std_n": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min_n": float(a.min()), "max_n": float(a.max())}


def orientation_mean(case: str, critical_force, angles_deg=None) -> dict:
    """The critical force of grit case ``case`` over its orientations, summarised (:func:`force_summary`).

    ``critical_force(layout) -> (force_n or None, details)`` runs one orientation of
    :func:`cases.catalogue.grit_orientation_set` (``angles_deg``; default one 60-degree period).
    Returns the summary and ``per_angle``: ``[{"angle_deg", "critical_force_n", **details}]``. A run
    without a critical force ends the loop: the mean is None anyway, the other orientations are spared."""
    from .catalogue import grit_orientation_set

    rows = []
    for layout in grit_orientation_set(case, angles_deg):
        force, details = critical_force(layout)
        rows.append({"angle_deg": float(layout.grains[0].angle_deg), "critical_force_n": force, **details})
        if force is None:
            break
    return {**force_summary(r["critical_force_n"] for r in rows), "per_angle": rows}
