"""The stable timestep of velocity-Verlet from the stiffest mode of the bonded packing.

Velocity-Verlet (leapfrog) on a linear system M a = -K u is stable for
dt < 2 / omega_max, omega_max^2 the largest eigenvalue of M^-1 K (the
generalised problem K phi = omega^2 M phi; e.g. Hughes, The Finite Element
Method, Sec. 9.3; Belytschko, Liu & Moran, Nonlinear Finite Elements, Sec. 6.3).
PFC's per-particle estimate (:func:`dem.integrate.critical_timestep`,
min sqrt(m / k_t), sqrt(I / k_r)) is a bound on it that ignores how the
springs of neighbouring discs share the motion; on the coarse matrix bar
the spectral limit is 1.66 x the per-particle one (docs/model-dem.md, Timestep).

The linearised stiffness, per bond between discs A and B (DOFs u_x, u_y,
theta of each; n the unit normal A -> B, t = (-n_y, n_x); the same
kinematics as :func:`dem.bonds.pair_kinematics`):

    du_n   = (u_B - u_A) . n
    du_s   = (u_B - u_A) . t - (theta_A r_A + theta_B r_B)
    dtheta = theta_B - theta_A
    energy = 1/2 K_n du_n^2 + 1/2 K_s du_s^2 + 1/2 K_r dtheta^2

with K_n = k_n + k_n^pb A, K_s = k_s + k_s^pb A, K_r = k_n^pb I (N/m,
N/m, N m/rad per m of thickness). The contact spring is counted whether or
not it is in compression (an upper bound). Unbonded contacts of the Verlet
list add their normal and shear springs the same way. Rigid clumps are
reduced to their three DOFs (u_member = U + Theta e_z x (x_member - X),
theta_member = Theta) with the clump's own mass and polar moment.

Walls are not yet known when the timestep is set, and discs touch them only
as the test goes on: every disc is given a wall spring k_w on both
translations, which by Weyl's inequality raises the largest eigenvalue by at
most max_p k_w / m_p (a bound, not an estimate).

omega_max^2 is found by ARPACK (scipy.sparse.linalg.eigsh, Lanczos) on
M^-1/2 K M^-1/2; well separated at the top of the spectrum, it converges
in a fraction of a second at the coarse level (0.9 s at default, 4.4 s and 0.6 GB at fine). The start
vector is fixed and the limit rounded down to 4 significant digits, so the timestep is reproducible.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .bonds import C_EC, C_KNKS, C_LAM, C_PBKNKS, C_SER, K_KN, K_KNB, bond_constants, series_modulus


def _pair_rows(x, r, i, j, kn, ks, kr):
    """COO triplets of the 6 x 6 stiffness blocks of pairs (i, j) with springs kn, ks, kr (arrays)."""
    d = x[j] - x[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    nx, ny = d[:, 0] / dist, d[:, 1] / dist
    tx, ty = -ny, nx
    z = np.zeros_like(nx)
    one = np.ones_like(nx)
    # gradients of du_n, du_s, dtheta with respect to (u_Ax, u_Ay, th_A, u_Bx, u_By, th_B)
    gn = np.stack((-nx, -ny, z, nx, ny, z), axis=1)
    gs = np.stack((-tx, -ty, -r[i], tx, ty, -r[j]), axis=1)
    gr = np.stack((z, z, -one, z, z, one), axis=1)
    ke = (kn[:, None, None] * gn[:, :, None] * gn[:, None, :] + ks[:, None, None] * gs[:, :, None] * gs[:, None, :]
          + kr[:, None, None] * gr[:, :, None] * gr[:, None, :])
    dofs = np.stack((3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2), axis=1)
    rows = np.repeat(dofs[:, :, None], 6, axis=2)
    cols = np.repeat(dofs[:, None, :], 6, axis=1)
    return rows.ravel(), cols.ravel(), ke.ravel()


def bond_springs(r, bi, bj, bfam, table, pfam=None):
    """(K_n, K_s, K_r) of every bond: contact plus parallel bond. The two stiffnesses that need a division
    come from :func:`dem.bonds.bond_constants`, the kernel's own per-bond constants."""
    pfam = np.zeros(len(r), np.int64) if pfam is None else np.asarray(pfam, np.int64)
    bk = bond_constants(r, pfam, bi, bj, bfam, np.zeros(len(bi)), table)
    kn, knb = bk[:, K_KN], bk[:, K_KNB]
    fam = table[bfam]
    rad = fam[:, C_LAM] * np.minimum(r[bi], r[bj])
    area = 2.0 * rad
    inertia = 2.0 / 3.0 * rad**3
    return kn + knb * area, kn / fam[:, C_KNKS] + knb / fam[:, C_PBKNKS] * area, knb * inertia


def contact_springs(r, pfam, ci, cj, table):
    """(K_n, K_s, 0) of unbonded contacts: the linear contact of the pair's family, picked as
    :func:`dem.contacts.pair_family` does (the discs' family if they share it, else the boundary)."""
    ra, rb = r[ci], r[cj]
    fam = table[np.where(pfam[ci] == pfam[cj], pfam[ci], 2)]
    ec = fam[:, C_EC]
    if np.any(fam[:, C_SER] != 0.0):
        # the kernels' own rule, pair by pair (once per run: this builds the timestep's stiffness matrix)
        ec = np.array([series_modulus(e, table[1, C_EC], sr, a, b, fa, fb)
                       for e, sr, a, b, fa, fb in zip(ec, fam[:, C_SER], ra, rb, pfam[ci], pfam[cj])])
    kn = ec * 2.0 * np.minimum(ra, rb) / (ra + rb)
    return kn, kn / fam[:, C_KNKS], np.zeros_like(kn)


def spectral_timestep(x, r, m, mom_i, body, clump_x, c_m, c_i, bi, bj, bfam, table, ci=None, cj=None, pfam=None,
                      wall_kn: float = 0.0) -> dict:
    """Velocity-Verlet's stability limit 2 / omega_max of the bonded packing (s), and what went into it.

    body[p] = clump index or -1; clumps move rigidly with mass c_m and polar moment c_i about clump_x.
    Returns {"dt_limit_s", "omega_max_rad_s", "omega_springs_rad_s", "wall_shift_rad2_s2", "dofs"}."""
    n = len(r)
    kn, ks, kr = bond_springs(r, bi, bj, bfam, table, pfam)
    pi, pj = np.asarray(bi, np.int64), np.asarray(bj, np.int64)
    if ci is not None and len(ci):
        ckn, cks, ckr = contact_springs(r, pfam, ci, cj, table)
        pi, pj = np.concatenate((pi, ci)), np.concatenate((pj, cj))
        kn, ks, kr = np.concatenate((kn, ckn)), np.concatenate((ks, cks)), np.concatenate((kr, ckr))
    rows, cols, vals = _pair_rows(x, r, pi, pj, kn, ks, kr)
    K = sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))
    # reduction: free discs keep their 3 DOFs, clump members follow their clump's 3
    free = np.nonzero(body < 0)[0]
    nc = len(c_m)
    col_of = np.full(n, -1, np.int64)
    col_of[free] = np.arange(len(free))
    nd = 3 * (len(free) + nc)
    tr, tc, tv = [], [], []
    for k in range(3):                     # free discs: identity
        tr.append(3 * free + k)
        tc.append(3 * col_of[free] + k)
        tv.append(np.ones(len(free)))
    mem = np.nonzero(body >= 0)[0]
    if len(mem):
        c = body[mem]
        base = 3 * (len(free) + c)
        rel = x[mem] - clump_x[c]
        # u_x = U_x - Theta rel_y, u_y = U_y + Theta rel_x, theta = Theta
        tr += [3 * mem, 3 * mem, 3 * mem + 1, 3 * mem + 1, 3 * mem + 2]
        tc += [base, base + 2, base + 1, base + 2, base + 2]
        tv += [np.ones(len(mem)), -rel[:, 1], np.ones(len(mem)), rel[:, 0], np.ones(len(mem))]
    T = sp.csr_matrix((np.concatenate(tv), (np.concatenate(tr), np.concatenate(tc))), shape=(3 * n, nd))
    Kr = (T.T @ K @ T).tocsr()
    mass = np.empty(nd)
    mass[0:3 * len(free):3] = m[free]
    mass[1:3 * len(free):3] = m[free]
    mass[2:3 * len(free):3] = mom_i[free]
    if nc:
        off = 3 * len(free)
        mass[off::3] = c_m
        mass[off + 1::3] = c_m
        mass[off + 2::3] = c_i
    s = 1.0 / np.sqrt(mass)
    A = sp.diags(s) @ Kr @ sp.diags(s)
    # a fixed start vector: ARPACK's own is random, and the timestep must be the same on every run
    v0 = np.random.default_rng(0).standard_normal(nd)
    lam = float(sla.eigsh(A, k=1, which="LA", return_eigenvectors=False, tol=1e-8, v0=v0)[0])
    # every translational DOF may meet a wall spring k_w: Weyl, lambda_max(A + B) <= lambda_max(A) + max diag(B)
    trans = np.concatenate((m[free], c_m)) if nc else m[free]
    shift = float(wall_kn / trans.min()) if wall_kn > 0 and len(trans) else 0.0
    omega = math.sqrt(lam + shift)
    # rounded down to 4 significant digits: the limit stays a bound, and the last bits of the eigenvalue
    # (which may depend on the BLAS threads) cannot move the timestep
    limit = 2.0 / omega
    e = math.floor(math.log10(limit)) - 3
    limit = math.floor(limit / 10.0**e) * 10.0**e
    return {"dt_limit_s": limit, "omega_max_rad_s": omega, "omega_springs_rad_s": math.sqrt(lam),
            "wall_shift_rad2_s2": shift, "dofs": nd}
