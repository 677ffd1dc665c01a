"""Unbonded contacts: cell-list detection, the linear contact kernel, rigid walls.

Contact law: the linear contact of PC2004 Sec. 2.2.1 (``dem.bonds.contact_force``
with ``bonded=False``): overlap u = r_A + r_B - d, F_n = -k_n u (compression),
incremental shear with Coulomb slip |F_s| <= mu |F_n|; k_n, k_s and mu of the
pair's family (matrix-matrix, diamond-diamond, diamond/matrix boundary).

Detection: a cell grid of size 2 r_max + skin; every pair closer than
r_A + r_B + skin that is neither bonded (bonded pairs, intact or broken, are
handled by their bond entry, which becomes a frictional contact once broken)
nor inside one rigid clump goes into a Verlet list. The list is rebuilt
before any particle has moved skin / 2 since the last build; shear forces of
pairs that persist are carried over.

Walls: rigid circles (the pins) and half-planes (platens), frictionless,
normal stiffness k_w [N/m] each; a wall's reaction is summed every step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .bonds import (C_EC, C_KNKS, C_MU, C_SER, contact_force, contact_stiffness, pair_kinematics, series_modulus,
                    twin)
from .bundles import G_NX, G_NY, G_R, G_X, G_Y, R_FX, R_FY, R_TA, R_TB

WALL_CIRCLE, WALL_PLANE = 0, 1


@njit(cache=True)
def _cells(x, cell, x0, y0, nx, ny):
    n = x.shape[0]
    head = -np.ones(nx * ny, np.int64)
    nxt = np.empty(n, np.int64)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):
        a = min(nx - 1, max(0, int((x[i, 0] - x0) / cell)))
        c = min(ny - 1, max(0, int((x[i, 1] - y0) / cell)))
        cx[i] = a
        cy[i] = c
        nxt[i] = head[c * nx + a]
        head[c * nx + a] = i
    return head, nxt, cx, cy


@njit(cache=True)
def _is_bonded(i, j, bptr, bpair, bi, bj):
    for k in range(bptr[i], bptr[i + 1]):
        b = bpair[k]
        if bi[b] == j or bj[b] == j:
            return True
    return False


def _pair_sweep(write, x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, head, nxt, cx, cy, nx, ny,
                count, fill, ci, cj, cfs):
    """One sweep of :func:`find_pairs` over the particles: count each particle's pairs (``write``
    False) or write them into its slice fill[i]: of ci, cj, cfs. A particle's pairs depend on it
    alone, so the parallel twin gives the same list."""
    for i in prange(x.shape[0]):
        for oy in range(-1, 2):
            yy = cy[i] + oy
            if yy < 0 or yy >= ny:
                continue
            for ox in range(-1, 2):
                xx = cx[i] + ox
                if xx < 0 or xx >= nx:
                    continue
                j = head[yy * nx + xx]
                while j >= 0:
                    if j > i and (body[i] < 0 or body[i] != body[j]):
                        dx = x[j, 0] - x[i, 0]
                        dy = x[j, 1] - x[i, 1]
                        lim = r[i] + r[j] + skin
                        if dx * dx + dy * dy < lim * lim and not _is_bonded(i, j, bptr, bpair, bi, bj):
                            if not write:
                                count[i] += 1
                            else:
                                k = fill[i]
                                ci[k] = i
                                cj[k] = j
                                for q in range(old_ptr[i], old_ptr[i + 1]):
                                    if old_j[q] == j:
                                        cfs[k] = old_fs[q]
                                        break
                                fill[i] += 1
                    j = nxt[j]


_pair_sweep_ser, _pair_sweep_par = twin(_pair_sweep)


@njit(cache=True)
def find_pairs(x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, par=False):
    """Verlet list of unbonded pairs (i < j) closer than r_i + r_j + skin, grouped by i.

    Returns (ci, cj, cfs, ptr_by_i) with shear forces carried over from the old list. ``par``: the
    two sweeps over the particles on the numba threads (the same list, bit for bit; the rebuild
    runs on the main thread between chunks while the other thread would wait: 1.6 ms at coarse,
    282 times in a coarse bend)."""
    n = x.shape[0]
    rmax = 0.0
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(n):
        rmax = max(rmax, r[i])
        x0 = min(x0, x[i, 0])
        y0 = min(y0, x[i, 1])
        x1 = max(x1, x[i, 0])
        y1 = max(y1, x[i, 1])
    cell = 2.0 * rmax + skin
    nx = max(1, int((x1 - x0) / cell) + 1)
    ny = max(1, int((y1 - y0) / cell) + 1)
    head, nxt, cx, cy = _cells(x, cell, x0, y0, nx, ny)
    count = np.zeros(n + 1, np.int64)
    fill = np.zeros(n, np.int64)
    ci = np.empty(0, np.int64)
    cj = np.empty(0, np.int64)
    cfs = np.zeros(0)
    if par:
        _pair_sweep_par(False, x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, head, nxt, cx, cy, nx,
                        ny, count, fill, ci, cj, cfs)
    else:
        _pair_sweep_ser(False, x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, head, nxt, cx, cy, nx,
                        ny, count, fill, ci, cj, cfs)
    ptr = np.zeros(n + 1, np.int64)
    for i in range(n):
        ptr[i + 1] = ptr[i] + count[i]
    m = ptr[n]
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    cfs = np.zeros(m)
    fill = ptr[:-1].copy()
    if par:
        _pair_sweep_par(True, x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, head, nxt, cx, cy, nx, ny,
                        count, fill, ci, cj, cfs)
    else:
        _pair_sweep_ser(True, x, r, skin, body, bptr, bpair, bi, bj, old_ptr, old_j, old_fs, head, nxt, cx, cy, nx, ny,
                        count, fill, ci, cj, cfs)
    return ci, cj, cfs, ptr


@njit(cache=True)
def pair_family(fa, fb):
    """0 matrix-matrix, 1 diamond-diamond, 2 diamond/matrix boundary (particle families 0 / 1)."""
    if fa == fb:
        return fa
    return 2


@njit(cache=True, inline="always")
def contact_update(k, x, v, w, r, pfam, ci, cj, cfs, table, dt):
    """Contact k of the Verlet list: (F_x, F_y on cj[k], torque on ci[k], torque on cj[k])."""
    i = ci[k]
    j = cj[k]
    ra = r[i]
    rb = r[j]
    dx = x[j, 0] - x[i, 0]
    dy = x[j, 1] - x[i, 1]
    if dx * dx + dy * dy >= (ra + rb) ** 2:
        cfs[k] = 0.0
        return 0.0, 0.0, 0.0, 0.0
    d, nx, ny, dus, dth = pair_kinematics(x[i, 0], x[i, 1], x[j, 0], x[j, 1], v[i, 0], v[i, 1],
                                          v[j, 0], v[j, 1], w[i], w[j], ra, rb, dt)
    gap = d - ra - rb
    f = pair_family(pfam[i], pfam[j])
    ec = series_modulus(table[f, C_EC], table[1, C_EC], table[f, C_SER], ra, rb, pfam[i], pfam[j])
    kn, ks = contact_stiffness(ra, rb, ec, table[f, C_KNKS])
    fn, fs, slipped = contact_force(kn, ks, table[f, C_MU], gap, cfs[k], dus, False)
    cfs[k] = fs
    return -fn * nx - fs * ny, -fn * ny + fs * nx, -fs * ra, -fs * rb


@njit(cache=True, parallel=True)
def contact_forces(x, v, w, r, pfam, ci, cj, cfs, table, dt, cforce, ctorque):
    """Linear frictional contacts of the Verlet list, in parallel; cforce[k] is the force on cj[k]."""
    for k in prange(ci.shape[0]):
        fx, fy, ti, tj = contact_update(k, x, v, w, r, pfam, ci, cj, cfs, table, dt)
        cforce[k, 0] = fx
        cforce[k, 1] = fy
        ctorque[k, 0] = ti
        ctorque[k, 1] = tj


@njit(cache=True)
def contact_strain_energy(x, r, pfam, ci, cj, cfs, table):
    e = 0.0
    for k in range(ci.shape[0]):
        i = ci[k]
        j = cj[k]
        d = math.sqrt((x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2)
        gap = d - r[i] - r[j]
        if gap < 0.0:
            f = pair_family(pfam[i], pfam[j])
            ec = series_modulus(table[f, C_EC], table[1, C_EC], table[f, C_SER], r[i], r[j], pfam[i], pfam[j])
            kn, ks = contact_stiffness(r[i], r[j], ec, table[f, C_KNKS])
            e += 0.5 * kn * gap * gap + 0.5 * cfs[k] ** 2 / ks
    return e


# ----------------------------------------------------------------- walls
@njit(cache=True)
def wall_overlap(wtype, geo, px, py, rad):
    """Overlap (m, > 0 in contact) and unit normal pointing from the wall into the particle."""
    if wtype == WALL_CIRCLE:
        dx = px - geo[G_X]
        dy = py - geo[G_Y]
        d = math.sqrt(dx * dx + dy * dy)
        return geo[G_R] + rad - d, dx / d, dy / d
    # half-plane: particles live where n . (x - p) > 0
    s = (px - geo[G_X]) * geo[G_NX] + (py - geo[G_Y]) * geo[G_NY]
    return rad - s, geo[G_NX], geo[G_NY]


@njit(cache=True)
def wall_forces(x, r, wtype, wgeo, wkn, wptr, widx, f, wforce):
    """Frictionless linear wall contacts F = k_w u n on the particle; wforce[w] = reaction on wall w."""
    for wl in range(wtype.shape[0]):
        fx = 0.0
        fy = 0.0
        for k in range(wptr[wl], wptr[wl + 1]):
            p = widx[k]
            ov, nx, ny = wall_overlap(wtype[wl], wgeo[wl], x[p, 0], x[p, 1], r[p])
            if ov > 0.0:
                fn = wkn[wl] * ov
                f[p, 0] += fn * nx
                f[p, 1] += fn * ny
                fx -= fn * nx
                fy -= fn * ny
        wforce[wl, 0] = fx
        wforce[wl, 1] = fy


@njit(cache=True)
def wall_strain_energy(x, r, wtype, wgeo, wkn, wptr, widx):
    e = 0.0
    for wl in range(wtype.shape[0]):
        for k in range(wptr[wl], wptr[wl + 1]):
            p = widx[k]
            ov, nx, ny = wall_overlap(wtype[wl], wgeo[wl], x[p, 0], x[p, 1], r[p])
            if ov > 0.0:
                e += 0.5 * wkn[wl] * ov * ov
    return e


def wall_candidates(x, r, wtype, wgeo, margin):
    """Particles within ``margin`` of touching each wall: (ptr, idx)."""
    idx = []
    ptr = [0]
    for wl in range(len(wtype)):
        g = wgeo[wl]
        if wtype[wl] == WALL_CIRCLE:
            s = np.hypot(x[:, 0] - g[G_X], x[:, 1] - g[G_Y]) - g[G_R] - r
        else:
            s = (x[:, 0] - g[G_X]) * g[G_NX] + (x[:, 1] - g[G_Y]) * g[G_NY] - r
        sel = np.nonzero(s < margin)[0]
        idx.append(sel)
        ptr.append(ptr[-1] + len(sel))
    return np.array(ptr, np.int64), (np.concatenate(idx) if idx else np.zeros(0)).astype(np.int64)


# ----------------------------------------------------------------- the fast path (dem.integrate.advance)
@njit(cache=True, inline="always", error_model="numpy")     # as dem.bonds.pair_kinematics
def contact_law(xa, ya, xb, yb, vxa, vya, vxb, vyb, wa, wb, ra, rb, dt, ec, knks, mu, cfs0):
    """One unbonded contact's step on scalars only (:func:`contact_update`, operation for operation,
    with the family's table values E_c, k_n/k_s, mu): (F_x on B, F_y on B, torque on A, torque on B,
    new shear force). A pair no longer touching gives zero forces and resets its shear force."""
    dx = xb - xa
    dy = yb - ya
    if dx * dx + dy * dy >= (ra + rb) ** 2:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    d, nx, ny, dus, dth = pair_kinematics(xa, ya, xb, yb, vxa, vya, vxb, vyb, wa, wb, ra, rb, dt)
    gap = d - ra - rb
    kn, ks = contact_stiffness(ra, rb, ec, knks)
    fn, fs, slipped = contact_force(kn, ks, mu, gap, cfs0, dus, False)
    return -fn * nx - fs * ny, -fn * ny + fs * nx, -fs * ra, -fs * rb, fs


def _contact_pass(p, con, table, dt, cft):
    """:func:`contact_forces` for the contacts ``con`` (dem.bundles.Contacts) of the particles ``p``
    (dem.bundles.Particles) into one (nc, 4) row per contact, cft[k] = (F_x, F_y on cj[k], torque on ci[k], on
    cj[k]) (columns dem.bundles.R_*)."""
    x = p.x
    v = p.v
    w = p.w
    r = p.r
    pfam = p.pfam
    ci = con.ci
    cj = con.cj
    cfs = con.cfs
    # the loops of the step read a bundle's arrays through local names and call only functions on scalars:
    # a bundle's field read in the loop, or a call (even inlined) with array arguments, costs reference
    # counting at every pair (dem.bonds._bond_pass)
    for k in prange(ci.shape[0]):
        i = ci[k]
        j = cj[k]
        f = pair_family(pfam[i], pfam[j])
        ec = series_modulus(table[f, C_EC], table[1, C_EC], table[f, C_SER], r[i], r[j], pfam[i], pfam[j])
        fx, fy, ta, tb, fs = contact_law(x[i, 0], x[i, 1], x[j, 0], x[j, 1], v[i, 0], v[i, 1], v[j, 0], v[j, 1],
                                         w[i], w[j], r[i], r[j], dt, ec, table[f, C_KNKS],
                                         table[f, C_MU], cfs[k])
        cfs[k] = fs
        cft[k, R_FX] = fx
        cft[k, R_FY] = fy
        cft[k, R_TA] = ta
        cft[k, R_TB] = tb


#: serial only (the one-thread step; the threads' step computes its contacts in dem.owned)
contact_pass = njit(cache=True)(_contact_pass)


@njit(cache=True)
def wall_candidates_nb(x, r, wtype, wgeo, margin):
    """:func:`wall_candidates` in numba (the same lists, particle index ascending per wall)."""
    nw = wtype.shape[0]
    n = x.shape[0]
    ptr = np.zeros(nw + 1, np.int64)
    idx = np.empty(nw * n, np.int64)
    m = 0
    for wl in range(nw):
        g = wgeo[wl]
        for p in range(n):
            if wtype[wl] == WALL_CIRCLE:
                s = math.hypot(x[p, 0] - g[G_X], x[p, 1] - g[G_Y]) - g[G_R] - r[p]
            else:
                s = (x[p, 0] - g[G_X]) * g[G_NX] + (x[p, 1] - g[G_Y]) * g[G_NY] - r[p]
            if s < margin:
                idx[m] = p
                m += 1
        ptr[wl + 1] = m
    return ptr, idx[:m].copy()
