"""The nonlinear solver: equilibrium iterations per load step and adaptive stepping.

State lives in :class:`Model` (displacement, committed damage histories); a
step asks every operator for its residual and tangent at the trial
displacement, solves the linearised system on the free DOFs, and repeats
until the residual is small. Damage enters through secant stiffnesses (the
tangent without the softening derivative): slower than Newton near the peak
but it never produces an indefinite matrix, so a sparse LU always applies.

The loop knows no formula: laws are in :mod:`fem.models`, assembly in
:mod:`fem.elastic`, :mod:`fem.cohesive`, :mod:`fem.contact`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .models import rankine_equivalent_strain


def sparse_solve(k: sp.csr_matrix, rhs: np.ndarray, solver: str = "superlu") -> np.ndarray:
    """Solve K x = rhs; ``superlu`` (scipy) or ``pardiso`` (pypardiso, if installed)."""
    if solver == "pardiso":
        import pypardiso  # optional; measured in bench/fem_bench.py

        return pypardiso.spsolve(k.tocsr(), rhs)
    # SymmetricMode (diagonal pivots) with MMD on A^T + A: 0.07 s at 17k DOFs where the default
    # options took 1 s (measured; bench/fem_bench.py)
    return spla.splu(k.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}).solve(rhs)


@dataclass
class StepStats:
    iterations: int = 0
    assemble_s: float = 0.0
    solve_s: float = 0.0
    residual: float = 0.0


@dataclass
class Model:
    """Bulk + cohesive + contact, with committed state.

    ``matrix_mask``: elements that can crack (the matrix); ``crack_band``:
    the law (a :class:`fem.models.CrackBand`) or None (elastic);
    ``dirichlet``: dict dof -> callable(control) giving its value.
    """

    bulk: object
    cohesive: object | None
    contact: object | None
    crack_band: object | None
    matrix_mask: np.ndarray
    element_size_mm: np.ndarray
    dirichlet_dofs: np.ndarray
    dirichlet_values: callable
    solver: str = "superlu"
    tol: float = 1e-6
    max_iter: int = 40
    u: np.ndarray = None
    kappa: np.ndarray = None
    coh_damage: np.ndarray = None
    stats: list = field(default_factory=list)

    def __post_init__(self):
        n = self.bulk.ndofs
        self.u = np.zeros(n)
        self.kappa = np.zeros(self.bulk.mesh.t.shape[1])
        self.coh_damage = self.cohesive.initial_damage() if self.cohesive is not None else None
        self.free = np.setdiff1d(np.arange(n), self.dirichlet_dofs)
        if self.crack_band is not None:
            self.eps_s = np.full(self.kappa.shape, np.inf)
            self.eps_s[self.matrix_mask] = self.crack_band.softening_strain(self.element_size_mm[self.matrix_mask])
        self.damage = np.zeros(self.kappa.shape)

    # ---------------------------------------------------------- one state
    def _bulk_damage(self, u):
        if self.crack_band is None:
            return self.kappa, np.zeros_like(self.kappa)
        eq = rankine_equivalent_strain(self.bulk.stress(u), self.crack_band.e_mpa)
        eq[~self.matrix_mask] = 0.0
        kappa = np.maximum(self.kappa, eq)
        d = np.zeros_like(kappa)
        d[self.matrix_mask] = self.crack_band.damage(kappa[self.matrix_mask], self.eps_s[self.matrix_mask])
        return kappa, d

    def evaluate(self, u, control, tangent=True):
        kappa, d = self._bulk_damage(u)
        kb = self.bulk.stiffness(d)
        r = kb @ u
        k = kb
        info = {"kappa": kappa, "damage": d}
        if self.cohesive is not None and self.cohesive.itf.count:
            rc, kc, cs = self.cohesive.evaluate(u, self.coh_damage)
            r = r + rc
            k = k + kc
            info["cohesive"] = cs
        if self.contact is not None:
            rp, kp, forces = self.contact.evaluate(u, control)
            r = r + rp
            k = k + kp
            info["pin_forces"] = forces
        return r, k, info

    # ---------------------------------------------------------- one step
    def solve_step(self, control, max_iter=None, u0=None):
        """Equilibrium at ``control`` (pin travels / prescribed values) from the committed state.

        Returns (converged, u, info, StepStats); the caller decides what a
        failure means. Does not commit: call :meth:`commit`.
        """
        max_iter = max_iter or self.max_iter
        u = self.u.copy() if u0 is None else u0.copy()
        u[self.dirichlet_dofs] = self.dirichlet_values(control)
        st = StepStats()
        for it in range(max_iter + 1):
            t0 = time.perf_counter()
            r, k, info = self.evaluate(u, control)
            st.assemble_s += time.perf_counter() - t0
            rf = r[self.free]
            # reference force: the internal forces carried by the constrained DOFs and the pins
            fint = np.linalg.norm(r[self.dirichlet_dofs]) if self.dirichlet_dofs.size else 0.0
            if "pin_forces" in info:
                fint += sum(np.hypot(*f) for f in info["pin_forces"].values())
            ref = max(fint, 1e-9)
            res = np.linalg.norm(rf) / ref
            st.residual = res
            st.iterations = it
            if res < self.tol:
                return True, u, info, st
            if it == max_iter or not np.isfinite(res):
                break
            t0 = time.perf_counter()
            kff = k[self.free][:, self.free]
            du = sparse_solve(kff, -rf, self.solver)
            st.solve_s += time.perf_counter() - t0
            # backtracking line search on the residual norm: keeps an overshooting iterate from
            # pulling the bar off its pins (contact lost everywhere = singular system)
            alpha = 1.0
            for _ in range(5):
                trial = u.copy()
                trial[self.free] += alpha * du
                rt, _, _ = self.evaluate(trial, control, tangent=False)
                if np.linalg.norm(rt[self.free]) < np.linalg.norm(rf) or alpha < 0.1:
                    break
                alpha *= 0.5
            u = trial
        return False, u, info, st

    def commit(self, u, info):
        self.u = u
        self.kappa = info["kappa"]
        self.damage = info["damage"]
        if "cohesive" in info:
            self.coh_damage = info["cohesive"].damage
        self.last_info = info
