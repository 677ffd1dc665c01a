"""The nonlinear solver: equilibrium iterations per load step and adaptive stepping.

State lives in :class:`Model` (displacement, committed damage histories); a
step asks every operator for its residual and tangent at the trial
displacement, solves the linearised system on the free DOFs, and repeats
until the residual is small.

Damage (matrix crack band and cohesive interfaces) is integrated with the
implicit-explicit (IMEX) scheme of Oliver, Huespe & Cante (2008, CMAME
197:1865): within a step the damage is the linear extrapolation of the last
two committed histories, kappa~ = kappa_n + (dt_{n+1} / dt_n)(kappa_n -
kappa_{n-1}), so the stiffness is fixed and positive definite and only the
contact nonlinearity is iterated (Newton, exact tangent). After equilibrium
the implicit history kappa_{n+1} = max(kappa_n, eps_eq(u_{n+1})) is stored.
The step controller bounds the gap between explicit and implicit damage.
Measured why: with full Newton (consistent softening tangent) and with secant
iterations the matrix-only beam stalled at a residual of 1e-4 two steps after
damage onset (two softening elements switching between loading and
unloading); IMEX passes the peak and follows the snap-back.

The loop knows no formula: laws are in :mod:`fem.models`, assembly in
:mod:`fem.elastic`, :mod:`fem.cohesive`, :mod:`fem.contact`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .models import rankine_equivalent_strain, rankine_strain_gradient


def factorize(k: sp.csr_matrix, solver: str = "superlu"):
    """A callable rhs -> K^-1 rhs; ``superlu`` (scipy) or ``pardiso`` (pypardiso, if installed)."""
    if solver == "pardiso":
        import pypardiso

        ps = pypardiso.PyPardisoSolver()
        kc = k.tocsr()
        ps.factorize(kc)
        return lambda rhs: ps.solve(kc, rhs)
    lu = spla.splu(k.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
    return lu.solve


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
    factorizations: int = 0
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
    tol: float = 1e-5
    max_iter: int = 15
    consistent_tangent: bool = True
    imex: bool = True
    reuse_factorization: bool = False
    u: np.ndarray = None
    kappa: np.ndarray = None
    coh_damage: np.ndarray = None
    stats: list = field(default_factory=list)
    _lu: object = None

    def __post_init__(self):
        n = self.bulk.ndofs
        self.u = np.zeros(n)
        self.kappa = np.zeros(self.bulk.mesh.t.shape[1])
        self.coh_damage = self.cohesive.initial_damage() if self.cohesive is not None else None
        self.free = np.setdiff1d(np.arange(n), self.dirichlet_dofs)
        if self.crack_band is not None:
            # elements wider than the crack-band limit 2 E Gc / ft^2 would snap back locally; they
            # stay elastic (the size field keeps the band between the pins and the grain
            # surroundings below the limit; the count is reported as ``elastic_only_elements``)
            cb = self.crack_band
            limit = cb.max_element_size_mm() if cb.nonlocal_length_mm is None else cb.nonlocal_length_mm
            too_big = self.element_size_mm >= 0.95 * min(limit, cb.max_element_size_mm())
            self.crack_mask = self.matrix_mask & ~too_big
            self.elastic_only_elements = int(np.sum(self.matrix_mask & too_big))
            self.eps_s = np.full(self.kappa.shape, np.inf)
            width = self.element_size_mm[self.crack_mask] if cb.nonlocal_length_mm is None else \
                np.full(int(self.crack_mask.sum()), cb.band_width_mm())
            self.eps_s[self.crack_mask] = cb.softening_strain(width)
            self.averaging = None
            if cb.nonlocal_length_mm is not None:
                from .models import nonlocal_averaging_matrix

                cen = self.bulk.mesh.p[:, self.bulk.mesh.t].mean(axis=1).T
                self.averaging = nonlocal_averaging_matrix(cen, self.bulk.area, self.crack_mask,
                                                           cb.nonlocal_length_mm)
        self.damage = np.zeros(self.kappa.shape)
        self.kappa_prev = self.kappa.copy()
        self.damage_explicit = self.damage.copy()
        if self.coh_damage is not None:
            self.coh_prev = self.coh_damage.copy()
            self.coh_explicit = self.coh_damage.copy()

    # ---------------------------------------------------------- one state
    # ------------------------------------------------------ IMEX histories
    def implicit_histories(self, u):
        """(kappa_{n+1}, d(kappa_{n+1}), cohesive D_{n+1}) from the equilibrium displacement u."""
        if self.crack_band is None:
            kappa, d = self.kappa, np.zeros_like(self.kappa)
        else:
            eq = rankine_equivalent_strain(self.bulk.stress(u), self.crack_band.e_mpa)
            eq[~self.crack_mask] = 0.0
            if self.averaging is not None:
                eq = self.averaging @ eq
            kappa = np.maximum(self.kappa, eq)
            d = np.zeros_like(kappa)
            m = self.crack_mask
            d[m] = self.crack_band.damage(kappa[m], self.eps_s[m])
        coh = None
        if self.cohesive is not None and self.cohesive.itf.count:
            coh = self.cohesive.implicit_damage(u, self.coh_damage)
        return kappa, d, coh

    def set_explicit(self, ratio: float):
        """Extrapolate the histories for the next step (ratio = dt_{n+1} / dt_n)."""
        if self.crack_band is not None:
            kt = self.kappa + ratio * (self.kappa - self.kappa_prev)
            d = np.zeros_like(kt)
            m = self.crack_mask
            d[m] = self.crack_band.damage(kt[m], self.eps_s[m])
            self.damage_explicit = np.maximum(d, self.damage)
        if self.coh_damage is not None:
            self.coh_explicit = np.clip(self.coh_damage + ratio * (self.coh_damage - self.coh_prev),
                                        self.coh_damage, 1.0)

    def _bulk_damage(self, u, tangent=False):
        if self.imex:
            return self.kappa, self.damage_explicit, None
        if self.crack_band is None:
            return self.kappa, np.zeros_like(self.kappa), None
        cb = self.crack_band
        sig = self.bulk.stress(u)
        eq = rankine_equivalent_strain(sig, cb.e_mpa)
        eq[~self.crack_mask] = 0.0
        kappa = np.maximum(self.kappa, eq)
        d = np.zeros_like(kappa)
        m = self.crack_mask
        d[m] = cb.damage(kappa[m], self.eps_s[m])
        corr = None
        if tangent and self.consistent_tangent:
            loading = m & (eq >= self.kappa) & (eq > cb.kappa0)
            coef = np.zeros_like(kappa)
            coef[loading] = self.bulk.area[loading] * cb.damage_derivative(kappa[loading], self.eps_s[loading])
            if np.any(coef):
                q = np.zeros_like(sig)
                q[loading] = rankine_strain_gradient(sig[loading], cb.e_mpa, self.bulk._nu[loading])
                corr = self.bulk.softening_tangent(u, coef, q)
        return kappa, d, corr

    def evaluate(self, u, control, tangent=True):
        kappa, d, corr = self._bulk_damage(u, tangent)
        kb = self.bulk.stiffness(d)
        r = kb @ u
        k = kb if corr is None else kb + corr
        info = {"kappa": kappa, "damage": d}
        if self.cohesive is not None and self.cohesive.itf.count:
            if self.imex:
                rc, kc, cs = self.cohesive.evaluate(u, self.coh_explicit, frozen=True)
            else:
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
        # the factorisation carries over from the last step (modified Newton); it is refreshed
        # whenever the residual falls by less than 4x per iteration
        lu, last_res = (self._lu if self.reuse_factorization else None), np.inf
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
                self._lu = lu  # only a converged step's factorisation is carried over
                return True, u, info, st
            if it == max_iter or not np.isfinite(res):
                break
            t0 = time.perf_counter()
            # modified Newton: keep the factorisation while the residual falls fast (IMEX fixes the
            # damage, so only the few contact DOFs change the matrix within a step)
            if lu is None or res > 0.25 * last_res:
                kff = k[self.free][:, self.free]
                lu = factorize(kff, self.solver)
                st.factorizations += 1
            last_res = res
            du = lu(-rf)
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

    def commit(self, u, info, implicit=None):
        """Accept a converged step. IMEX: ``implicit`` = :meth:`implicit_histories` (u)."""
        self.u = u
        if self.imex:
            kappa, d, coh = implicit if implicit is not None else self.implicit_histories(u)
            self.kappa_prev, self.kappa = self.kappa, kappa
            self.damage = d
            info["damage_implicit"] = d
            if coh is not None:
                self.coh_prev, self.coh_damage = self.coh_damage, coh
        else:
            self.kappa = info["kappa"]
            self.damage = info["damage"]
            if "cohesive" in info:
                self.coh_damage = info["cohesive"].damage
        self.last_info = info
