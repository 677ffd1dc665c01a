"""Screening: each mechanism's effect per case from a few model runs, as a surrogate in its parameter.

Per case and mechanism the extended model is run at the null value (the baseline) and at the
values of :data:`SCREEN_GRID`; a monotone piecewise-cubic interpolant (scipy's PCHIP, Fritsch &
Carlson 1980) through the relative effects y(theta) / y(null) - 1 is the surrogate the selection
fits. The fit is confined to the span of the grid (null to the far grid value); the chosen cause is
then rerun with the full model at its fitted value (see :mod:`compare.diagnose.pipeline`). The
surrogate's own uncertainty (:attr:`Surrogate.error`) enters that mechanism's sigma.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from cases.mechanisms import MECHANISMS

#: fitted-parameter values run per case for the surrogate (besides the null value)
SCREEN_GRID: dict[str, tuple[float, ...]] = {
    "thermal_residual": (0.00632, 0.01264),
    "porous_halo": (0.6, 0.3),
    "size_dependent_interface": (0.75, 1.5),
    "shear_weak_interface": (0.55, 0.1),
    "stiff_matrix": (3.0, 8.0),
    "tensile_face_grains": (0.5, 0.05),
    "clustered_grains": (0.5, 0.05),
}

#: points of the parameter grid the selection evaluates the surrogate on
FIT_POINTS = 61


def theta_nodes(mechanism: str) -> np.ndarray:
    """Null value and screening grid, sorted."""
    null = MECHANISMS[mechanism].fitted.null
    return np.array(sorted((null,) + tuple(SCREEN_GRID[mechanism])), float)


class Surrogate:
    """Relative effect d_i(theta) of one mechanism on each case, from runs at the nodes."""

    def __init__(self, mechanism: str, nodes: np.ndarray, rel_effect: np.ndarray):
        # rel_effect: (n_nodes, n_cases), zero at the null node
        self.mechanism = mechanism
        self.nodes = np.asarray(nodes, float)
        self.rel = np.asarray(rel_effect, float)
        self._f = PchipInterpolator(self.nodes, self.rel, axis=0, extrapolate=False)
        self.grid = np.linspace(self.nodes[0], self.nodes[-1], FIT_POINTS)
        self.on_grid = self._f(self.grid)  # (FIT_POINTS, n_cases)

    @property
    def error(self) -> np.ndarray:
        """Relative standard uncertainty of the surrogate per case: the largest leave-one-node-out error
        (each interior node against the straight line between its neighbours); zero with two nodes."""
        err = np.zeros(self.rel.shape[1])
        for k in range(1, self.nodes.size - 1):
            t = (self.nodes[k] - self.nodes[k - 1]) / (self.nodes[k + 1] - self.nodes[k - 1])
            line = (1 - t) * self.rel[k - 1] + t * self.rel[k + 1]
            err = np.maximum(err, np.abs(self.rel[k] - line))
        return err

    def __call__(self, theta) -> np.ndarray:
        t = np.clip(np.asarray(theta, float), self.nodes[0], self.nodes[-1])
        return self._f(t)

    def subset(self, idx) -> "Surrogate":
        return Surrogate(self.mechanism, self.nodes, self.rel[:, idx])
