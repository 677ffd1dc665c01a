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

from .linsolve import FreePattern, Solver, solver_threads, superlu
from .models import rankine_equivalent_strain, rankine_strain_gradient


def factorize(k: sp.spmatrix, solver: str = "auto"):
    """A callable rhs -> K^-1 rhs for a symmetric positive definite K (see :mod:`fem.linsolve`)."""
    return Solver(solver).factorize(sp.csc_matrix(k))


def sparse_solve(k: sp.spmatrix, rhs: np.ndarray, solver: str = "auto") -> np.ndarray:
    """Solve K x = rhs for a symmetric positive definite K with the chosen backend."""
    return factorize(k, solver)(rhs)


def pcg(k: sp.spmatrix, b: np.ndarray, precond, rtol: float = 1e-9, maxiter: int = 10):
    """Preconditioned conjugate gradients on K x = b; ``precond`` = an earlier factorisation of a
    nearby K. Returns (x, iterations), x None if ||b - K x|| > rtol ||b|| after ``maxiter``."""
    nb = np.linalg.norm(b)
    if nb == 0.0:
        return np.zeros_like(b), 0
    x = precond(b)
    r = b - k @ x
    if not np.linalg.norm(r) < 1e3 * nb:
        # a factorisation of a matrix with another contact set can be a useless preconditioner (the
        # contact holds the bar's rigid-body modes; measured: PCG diverged): give up at once
        return None, 0
    z = precond(r)
    p = z.copy()
    rz = r @ z
    for it in range(1, maxiter + 1):
        if np.linalg.norm(r) <= rtol * nb:
            return x, it - 1
        if not np.linalg.norm(r) < 1e6 * nb:
            return None, it
        kp = k @ p
        pkp = p @ kp
        if not np.isfinite(pkp) or pkp <= 0.0:
            return None, it
        a = rz / pkp
        x = x + a * p
        r = r - a * kp
        z = precond(r)
        rz_new = r @ z
        p = z + (rz_new / rz) * p
        rz = rz_new
    return (x, maxiter) if np.linalg.norm(r) <= rtol * nb else (None, maxiter)


@dataclass
class StepStats:
    iterations: int = 0
    factorizations: int = 0
    pcg_iterations: int = 0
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
    solver: str = "auto"
    tol: float = 1e-5
    max_iter: int = 15
    consistent_tangent: bool = True
    imex: bool = True
    # PCG on the last factorisation instead of a fresh one: off, measured slower on conc-50 coarse
    # (77.7 s with, 61.9 s without; 254 + 750 PCG iterations against 395 factorisations; the same
    # peak to 1e-11): a CHOLMOD refactorisation costs only ~10 back-solves (bench/fem_bench.json)
    reuse_factorization: bool = False
    pcg_maxiter: int = 4
    # the background grid at every level (O(n); the explicit matrix took 0.24 s a step and 18 s to
    # build at the default level and does not fit at the fine one): fem.models.nonlocal_averaging
    nonlocal_method: str = "grid"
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
        # one fixed pattern of K_ff for the whole run (bulk, cohesive, every candidate contact block):
        # assembly is a bincount, and CHOLMOD reuses its symbolic analysis (fem/linsolve.py)
        entries = [self.bulk.pattern_entries()]
        if self.cohesive is not None and self.cohesive.itf.count:
            entries.append(self.cohesive.entries())
        if self.contact is not None:
            entries.append(self.contact.entries())
        self.pattern = FreePattern(n, self.free, entries)
        self._pos_bulk = self.pattern.position(*self.bulk.pattern_entries())
        self._pos_coh = (self.pattern.position(*self.cohesive.entries())
                         if self.cohesive is not None and self.cohesive.itf.count else None)
        self.linear = Solver(self.solver)
        self._kb_cache = None
        self._k0 = None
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
                from .models import nonlocal_averaging

                cen = self.bulk.mesh.p[:, self.bulk.mesh.t].mean(axis=1).T
                self.averaging = nonlocal_averaging(cen, self.bulk.area, self.crack_mask, cb.nonlocal_length_mm,
                                                    self.nonlocal_method)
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

    def _bulk_parts(self, d):
        """(an operator u -> K_bulk(d) u over all DOFs, K_bulk(d)'s values in the free pattern).

        K(d) = K(0) - sum_e d_e K_e: only the damaged elements are assembled (a few hundred of
        ~10^5), onto the undamaged matrix built once. Cached while d is the same array (IMEX: the
        damage is fixed within a step)."""
        c = self._kb_cache
        if c is not None and c[0] is d:
            return c[1], c[2]
        if self._k0 is None:
            self._k0 = self.bulk.stiffness(None)
            self._kf0 = self.pattern.data(self._pos_bulk, self._k0.data)
            nt = self.bulk.mesh.t.shape[1]
            self._entries_per_element = self.bulk._data.size // nt
            rows, cols = self.bulk.coo_entries()
            self._pos_coo = self.pattern.position(rows, cols)
        el = np.flatnonzero(d)
        if el.size == 0:
            kb, kf = self._k0, self._kf0
        else:
            nt = self.bulk.mesh.t.shape[1]
            sel = (el[None, :] + nt * np.arange(self._entries_per_element)[:, None]).ravel()
            vals = self.bulk._data[sel] * d[self.bulk._elem[sel]]
            rows, cols = self.bulk.coo_rows[sel], self.bulk.coo_cols[sel]
            corr = sp.csr_matrix((vals, (rows, cols)), shape=self._k0.shape)
            kb = self._k0 - corr
            kf = self._kf0 - self.pattern.data(self._pos_coo[sel], vals)
        self._kb_cache = (d, kb, kf)
        return kb, kf

    def evaluate(self, u, control, tangent=True):
        """(residual over all DOFs, K_ff on the free DOFs as CSC or None without ``tangent``, info)."""
        kappa, d, corr = self._bulk_damage(u, tangent)
        kb, kf = self._bulk_parts(d)
        r = kb @ u
        data = kf.copy() if tangent else None
        info = {"kappa": kappa, "damage": d}
        if self.cohesive is not None and self.cohesive.itf.count:
            if self.imex:
                rc, kc, cs = self.cohesive.evaluate(u, self.coh_explicit, frozen=True, coo=True)
            else:
                rc, kc, cs = self.cohesive.evaluate(u, self.coh_damage, coo=True)
            r = r + rc
            if tangent:
                data += self.pattern.data(self._pos_coh, kc)
            info["cohesive"] = cs
        if self.contact is not None:
            rp, (rows, cols, vals), forces = self.contact.evaluate(u, control, coo=True)
            r = r + rp
            if tangent and vals.size:
                # each active node's 2 x 2 block once: added in place, as the bincount would sum it
                pos = self.pattern.position(rows, cols)
                ok = pos >= 0
                np.add.at(data, pos[ok], vals[ok])
            info["pin_forces"] = forces
        k = None
        if tangent:
            k = self.pattern.csc(data)
            if corr is not None:  # full Newton's non-symmetric softening tangent (imex=False)
                k = (k + corr.tocsr()[self.free][:, self.free]).tocsc()
                info["nonsymmetric"] = True
        return r, k, info

    # ---------------------------------------------------------- one step
    def solve_step(self, control, max_iter=None, u0=None):
        """Equilibrium at ``control`` (pin travels / prescribed values) from the committed state.

        Newton with the exact (IMEX: symmetric positive definite) tangent, factorised afresh at
        every iteration (CHOLMOD numeric factorisation on the fixed pattern). With
        ``reuse_factorization`` each Newton system is first tried by conjugate gradients
        preconditioned with the last factorisation (at most ``pcg_maxiter`` iterations); the
        Newton direction is the same either way (to 1e-9). Why the old modified Newton broke the
        contact iterations: a factorisation from another contact set is a useless preconditioner
        (the pins alone hold the bar's rigid-body modes; measured: the iteration diverged by 1e5
        per sweep), so the stale matrix must only ever precondition, never replace, the tangent.

        Returns (converged, u, info, StepStats); the caller decides what a failure means. Does not
        commit: call :meth:`commit`. Runs with the solver's thread cap (:func:`fem.linsolve.solver_threads`).
        """
        with solver_threads():
            return self._solve_step(control, max_iter, u0)

    def _solve_step(self, control, max_iter=None, u0=None):
        max_iter = max_iter or self.max_iter
        u = self.u.copy() if u0 is None else u0.copy()
        u[self.dirichlet_dofs] = self.dirichlet_values(control)
        st = StepStats()
        t0 = time.perf_counter()
        r, k, info = self.evaluate(u, control)
        st.assemble_s += time.perf_counter() - t0
        for it in range(max_iter + 1):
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
            du = None
            if info.get("nonsymmetric"):
                du = spla.splu(k).solve(-rf)
                st.factorizations += 1
            else:
                if self.reuse_factorization and self._lu is not None:
                    du, n_cg = pcg(k, -rf, self._lu, maxiter=self.pcg_maxiter)
                    st.pcg_iterations += n_cg
                if du is None:
                    self._lu = self.linear.factorize(k)
                    st.factorizations += 1
                    du = self._lu(-rf)
            st.solve_s += time.perf_counter() - t0
            # backtracking line search on the residual norm: keeps an overshooting iterate from
            # pulling the bar off its pins (contact lost everywhere = singular system); the accepted
            # trial's residual and tangent are the next iteration's
            alpha = 1.0
            norm0 = np.linalg.norm(rf)
            t0 = time.perf_counter()
            for _ in range(5):
                trial = u.copy()
                trial[self.free] += alpha * du
                rt, kt, it_info = self.evaluate(trial, control)
                if np.linalg.norm(rt[self.free]) < norm0 or alpha < 0.1:
                    break
                alpha *= 0.5
            st.assemble_s += time.perf_counter() - t0
            u, r, k, info = trial, rt, kt, it_info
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
