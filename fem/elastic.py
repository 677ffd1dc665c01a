"""Bulk stiffness with cached element matrices and a fixed CSR pattern.

P1 triangles (skfem ``ElementVector(ElementTriP1())``), plane stress. The
element matrices of the undamaged material are computed once by skfem
(``BilinearForm.elemental``); a damage field d_e rescales them, and the
global CSR matrix is rebuilt by one ``np.bincount`` into the fixed pattern
(0.22 s for 200k DOFs, measured against 1.2-2.4 s for a fresh skfem assembly).

Units: mm, N, MPa.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from skfem import Basis, ElementTriP1, ElementVector

from .models import elasticity_form, plane_stress_lame


class BulkOperator:
    """K(d) = sum_e (1 - d_e) K_e and element strains/stresses of a P1 plane-stress mesh.

    ``e_mpa``, ``nu``: per-element arrays (matrix and diamond values).
    DOF numbering is skfem's: node i has DOFs (2 i, 2 i + 1).
    """

    def __init__(self, mesh, e_mpa: np.ndarray, nu: np.ndarray):
        self.mesh = mesh
        self.basis = Basis(mesh, ElementVector(ElementTriP1()), intorder=1)
        self.ndofs = self.basis.N
        nqp = self.basis.X.shape[-1]
        lam, mu = plane_stress_lame(np.asarray(e_mpa, float), np.asarray(nu, float))
        coo = elasticity_form.elemental(self.basis, lam=np.repeat(lam[:, None], nqp, 1),
                                        mu=np.repeat(mu[:, None], nqp, 1))
        nt = mesh.t.shape[1]
        self._data = coo.data
        self._elem = np.tile(np.arange(nt), coo.data.size // nt)
        rows, cols = coo.indices
        self.coo_rows, self.coo_cols = rows, cols  # entry k belongs to element k % nt
        key = rows.astype(np.int64) * self.ndofs + cols
        ukey, self._inv = np.unique(key, return_inverse=True)
        r = (ukey // self.ndofs).astype(np.int32)
        self._indices = (ukey % self.ndofs).astype(np.int32)
        self._indptr = np.searchsorted(r, np.arange(self.ndofs + 1)).astype(np.int32)
        self._nnz = ukey.size
        # strain-displacement per element: eps = B_e u_e, with u_e the 6 element DOFs
        sb = Basis(mesh, ElementTriP1(), intorder=1)
        g = np.stack([sb.basis[i][0].grad[:, :, 0] for i in range(3)], axis=-1)  # (2, nt, 3)
        self.element_dofs = self.basis.element_dofs.T  # (nt, 6) in skfem order
        dofs_x = self.basis.nodal_dofs[0][mesh.t].T  # (nt, 3)
        dofs_y = self.basis.nodal_dofs[1][mesh.t].T
        self._dx, self._dy = dofs_x, dofs_y
        self._gx, self._gy = g[0], g[1]  # (nt, 3)
        p, t = mesh.p, mesh.t
        self.area = 0.5 * np.abs((p[0, t[1]] - p[0, t[0]]) * (p[1, t[2]] - p[1, t[0]])
                                 - (p[0, t[2]] - p[0, t[0]]) * (p[1, t[1]] - p[1, t[0]]))
        self._e = np.asarray(e_mpa, float)
        self._nu = np.asarray(nu, float)

    def softening_tangent(self, u: np.ndarray, coef: np.ndarray, q: np.ndarray) -> sp.csr_matrix:
        """The non-symmetric softening part of the consistent tangent of sigma = (1 - d(kappa)) C eps.

        With kappa = eps_eq(eps) on loading: d sigma / d eps = (1 - d) C - d'(kappa) (C eps) (x) q,
        q = d eps_eq / d eps. Per element: -A_e d' (B^T C eps)(B^T q)^T; ``coef`` = A_e d'_e
        (zero where not loading), ``q`` (nt, 3). Returns the sparse correction to add to K(d).
        """
        idx = np.flatnonzero(coef)
        if idx.size == 0:
            return sp.csr_matrix((self.ndofs, self.ndofs))
        sig = self.stress(u)[idx]
        a = self._b_transpose_idx(sig, idx)
        b = self._b_transpose_idx(q[idx], idx)
        vals = -coef[idx, None, None] * a[:, :, None] * b[:, None, :]
        dofs = np.hstack((self._dx[idx], self._dy[idx]))
        rows = np.repeat(dofs[:, :, None], 6, axis=2)
        cols = np.repeat(dofs[:, None, :], 6, axis=1)
        return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(self.ndofs, self.ndofs))

    def _b_transpose_idx(self, v, idx):
        gx, gy = self._gx[idx], self._gy[idx]
        bx = gx * v[:, 0:1] + gy * v[:, 2:3]
        by = gy * v[:, 1:2] + gx * v[:, 2:3]
        return np.hstack((bx, by))

    def coo_entries(self):
        """(rows, cols) of every element-matrix entry (``_data`` order; entry k of element k % nt)."""
        return self.coo_rows, self.coo_cols

    def pattern_entries(self):
        """(rows, cols) of the stored entries of :meth:`stiffness`, in the order of its data array."""
        rows = np.repeat(np.arange(self.ndofs), np.diff(self._indptr))
        return rows, self._indices

    def stiffness(self, damage: np.ndarray | None = None) -> sp.csr_matrix:
        data = self._data if damage is None else self._data * (1.0 - damage[self._elem])
        vals = np.bincount(self._inv, weights=data, minlength=self._nnz)
        return sp.csr_matrix((vals, self._indices, self._indptr), shape=(self.ndofs, self.ndofs))

    def strain(self, u: np.ndarray) -> np.ndarray:
        """(nt, 3) element strains (exx, eyy, 2 exy)."""
        ux, uy = u[self._dx], u[self._dy]
        exx = np.sum(self._gx * ux, axis=1)
        eyy = np.sum(self._gy * uy, axis=1)
        gxy = np.sum(self._gy * ux + self._gx * uy, axis=1)
        return np.column_stack((exx, eyy, gxy))

    def stress(self, u: np.ndarray, damage: np.ndarray | None = None) -> np.ndarray:
        """(nt, 3) element stresses (sxx, syy, sxy) in MPa; effective if damage is None."""
        eps = self.strain(u)
        f = self._e / (1.0 - self._nu**2)
        sxx = f * (eps[:, 0] + self._nu * eps[:, 1])
        syy = f * (eps[:, 1] + self._nu * eps[:, 0])
        sxy = f * 0.5 * (1.0 - self._nu) * eps[:, 2]
        s = np.column_stack((sxx, syy, sxy))
        return s if damage is None else s * (1.0 - damage)[:, None]
