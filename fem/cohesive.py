"""Zero-thickness cohesive elements on the diamond/matrix boundaries.

Each 4-node interface element (matrix facet m0-m1 and its grain-side copy
g0-g1, see :mod:`fem.mesh`) is integrated with nodal (Lobatto, 2-point
trapezoidal) quadrature: one integration point at each coincident node pair,
weight L/2. Nodal integration decouples the node pairs and avoids the
spurious traction oscillations of Gauss integration under a stiff penalty
(Schellekens & de Borst 1993, IJNME 36:43).

Separation at an integration point: Delta = u_matrix - u_grain; with n the
outward normal of the grain (into the matrix) and t = (-n_y, n_x),
delta_n = Delta . n (> 0 opens), delta_s = Delta . t. The law (a
:class:`fem.models.BilinearMixedMode`) gives the tractions; this module only
assembles

    f_m = w T,  f_g = -w T,  K = w [[k, -k], [-k, k]],  k = kn n n^T + ks t t^T

with scipy.sparse. Units: mm, N, MPa; forces per mm of thickness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .mesh import Interface


#: fraction of the penalty K a broken point keeps in the tangent (not in the tractions)
TANGENT_FLOOR = 1e-6


@dataclass
class CohesiveState:
    """Per integration point (2 per element, ordered [element k node 0, element k node 1] as rows)."""

    damage: np.ndarray  # (n_el, 2)
    delta_n: np.ndarray
    delta_s: np.ndarray
    t_n: np.ndarray
    t_s: np.ndarray


class CohesiveOperator:
    def __init__(self, interface: Interface, law, ndofs: int):
        self.itf = interface
        self.law = law
        self.ndofs = ndofs
        n = interface.normal  # (n_el, 2)
        self.n = np.repeat(n[:, None, :], 2, axis=1)  # (n_el, 2, 2) per ip
        self.t = np.stack((-self.n[..., 1], self.n[..., 0]), axis=-1)
        self.w = np.repeat(0.5 * interface.length_mm[:, None], 2, axis=1)
        m = interface.nodes[:, :2]
        g = interface.nodes[:, 2:]
        self.m, self.g = m, g
        # DOFs per ip: (mx, my, gx, gy)
        self.dofs = np.stack((2 * m, 2 * m + 1, 2 * g, 2 * g + 1), axis=-1)  # (n_el, 2, 4)

    def initial_damage(self) -> np.ndarray:
        return np.zeros((self.itf.count, 2))

    def separations(self, u: np.ndarray):
        """(delta_n, delta_s) at the integration points (n_el, 2), mm."""
        ux, uy = u[0::2], u[1::2]
        jx = ux[self.m] - ux[self.g]
        jy = uy[self.m] - uy[self.g]
        return jx * self.n[..., 0] + jy * self.n[..., 1], jx * self.t[..., 0] + jy * self.t[..., 1]

    def implicit_damage(self, u: np.ndarray, damage_old: np.ndarray) -> np.ndarray:
        dn, ds = self.separations(u)
        return np.maximum(damage_old, self.law.trial_damage(dn, ds))

    def evaluate(self, u: np.ndarray, damage_old: np.ndarray, frozen: bool = False, coo: bool = False):
        """Residual contribution, tangent (secant) and the state at displacement u.

        ``frozen``: use ``damage_old`` as the damage (IMEX); else D = max(old, trial).
        ``coo``: the tangent as its values in the order of :meth:`entries` (a fixed pattern)."""
        dn, ds = self.separations(u)
        tn, ts, d, kn, ks = (self.law.traction_at_damage(dn, ds, damage_old) if frozen
                             else self.law.traction(dn, ds, damage_old))
        tx = tn * self.n[..., 0] + ts * self.t[..., 0]
        ty = tn * self.n[..., 1] + ts * self.t[..., 1]
        w = self.w
        fvec = np.stack((w * tx, w * ty, -w * tx, -w * ty), axis=-1)
        r = np.bincount(self.dofs.ravel(), weights=fvec.ravel(), minlength=self.ndofs)
        # tangent floor: a fully debonded point keeps TANGENT_FLOOR * K in the Newton matrix (never in
        # the residual), so a grain that has lost its whole interface does not make the system
        # singular (CHOLMOD refused 37 such matrices in one conc-50 run; docs/model-fem.md)
        floor = TANGENT_FLOOR * self.law.k_n_per_mm3
        kn, ks = np.maximum(kn, floor), np.maximum(ks, floor)
        nx, ny, tx_, ty_ = self.n[..., 0], self.n[..., 1], self.t[..., 0], self.t[..., 1]
        kxx = w * (kn * nx * nx + ks * tx_ * tx_)
        kxy = w * (kn * nx * ny + ks * tx_ * ty_)
        kyy = w * (kn * ny * ny + ks * ty_ * ty_)
        k2 = np.stack((np.stack((kxx, kxy), -1), np.stack((kxy, kyy), -1)), -2)  # (n_el, 2, 2, 2)
        k4 = np.concatenate((np.concatenate((k2, -k2), -1), np.concatenate((-k2, k2), -1)), -2)
        state = CohesiveState(d, dn, ds, tn, ts)
        if coo:
            return r, k4.ravel(), state
        rows, cols = self.entries()
        k = sp.csr_matrix((k4.ravel(), (rows, cols)), shape=(self.ndofs, self.ndofs))
        return r, k, state

    def entries(self):
        """(rows, cols) of the tangent's values in the order ``evaluate(..., coo=True)`` returns them."""
        rows = np.repeat(self.dofs[..., :, None], 4, axis=-1)
        cols = np.repeat(self.dofs[..., None, :], 4, axis=-2)
        return rows.ravel(), cols.ravel()

    def debonded_grains(self, damage: np.ndarray, threshold: float = 0.999, fraction: float = 0.5) -> list[int]:
        """Grains whose interface is broken (D >= threshold) over more than ``fraction`` of its length."""
        broken_len = (damage >= threshold).mean(axis=1) * self.itf.length_mm
        grains = self.itf.grain
        tot = np.bincount(grains, weights=self.itf.length_mm)
        brk = np.bincount(grains, weights=broken_len, minlength=tot.size)
        return [int(i) for i in np.flatnonzero((tot > 0) & (brk > fraction * tot))]
