"""The half kick of velocity-Verlet with local non-viscous damping, one degree of freedom at a time
(PC2004 Eq. 2; Cundall 1987): F_d = F - alpha |F| sign(v), component by component; and the rigid
clumps' kick and drift. Shared by dem.integrate and dem.owned."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def _damped(fc, vc, alpha):
    if vc > 0.0:
        return fc - alpha * abs(fc)
    if vc < 0.0:
        return fc + alpha * abs(fc)
    return fc


@njit(cache=True, inline="always")
def _damped_kick(fc, vc, alpha, half_dt, inv_mass):
    """One damped half kick of one degree of freedom: (new velocity, damping power).

    The damping power |F_d - F| |v| is taken at the mid-kick velocity v + dv/2.
    F_d = F - sign(v) alpha |F| without branches (the sign of a velocity is a coin toss for the
    branch predictor): for sign +1, -1, 0 this is exactly :func:`_damped`'s F - alpha|F|,
    F + alpha|F| (negation is exact) and F - 0 = F."""
    sgn = (1.0 if vc > 0.0 else 0.0) - (1.0 if vc < 0.0 else 0.0)
    fd = fc - sgn * (alpha * abs(fc))
    dv = half_dt * fd * inv_mass
    return vc + dv, abs(fd - fc) * abs(vc + 0.5 * dv)


@njit(cache=True)
def kick_drift_flat(v, x, f, inv_m, active, alpha, half_dt, dt, eb):
    """The degrees of freedom of flat (contiguous 1D) arrays: the second half kick of step n,
    the first half kick of step n+1 and the drift of each free one, as :func:`_kick_drift` does
    them (the same operations, so the same bits); eb[q] = its damping work / half_dt (0 if not
    free). Selects instead of the ``active`` branch and no running sum, so LLVM vectorises the
    loop (4 doubles a ymm instruction here; the interleaved (n, 2) loop stays scalar). The loop runs
    over range(len) of slices, not range(lo, hi): with an index that may be negative numba wraps it
    round at every access, and the loop stays scalar."""
    for q in range(v.shape[0]):
        a = active[q] != 0
        v0 = v[q]
        va, d1 = _damped_kick(f[q], v0, alpha, half_dt, inv_m[q])
        vb, d2 = _damped_kick(f[q], va, alpha, half_dt, inv_m[q])
        x0 = x[q]
        v[q] = vb if a else v0
        x[q] = (x0 + dt * vb) if a else x0
        eb[q] = (d1 + d2) if a else 0.0


@njit(cache=True)
def zero_flat(a):
    """a[:] = 0 on a flat (contiguous 1D) array; vectorised, as :func:`kick_drift_flat` (the (n, 2)
    loop over range(lo, hi) stays scalar, its index wrapped round at every access)."""
    for q in range(a.shape[0]):
        a[q] = 0.0


@njit(cache=True)
def add_clear_flat(f, fc):
    """f += fc, then fc = 0, element by element on flat arrays of one length (:func:`add_and_clear`'s
    operations, vectorised)."""
    for q in range(f.shape[0]):
        f[q] += fc[q]
        fc[q] = 0.0


@njit(cache=True)
def sum4(a):
    """a.sum() with four running sums (independent chains: four times the throughput of one)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    m = a.shape[0] // 4
    for k in range(m):
        s0 += a[4 * k]
        s1 += a[4 * k + 1]
        s2 += a[4 * k + 2]
        s3 += a[4 * k + 3]
    for k in range(4 * m, a.shape[0]):
        s0 += a[k]
    return (s0 + s1) + (s2 + s3)


@njit(cache=True)
def kick_range(v, w, f, tq, inv_m, inv_i, active, alpha, half_dt, lo, hi):
    """Half kick of the free particles lo <= p < hi; returns the work done by damping (J per m)
    (dem.integrate.kick_particles on a range)."""
    damp = 0.0
    for p in range(lo, hi):
        if active[p] == 0:
            continue
        e = 0.0
        for k in range(2):
            v[p, k], de = _damped_kick(f[p, k], v[p, k], alpha, half_dt, inv_m[p])
            e += de
        w[p], de = _damped_kick(tq[p], w[p], alpha, half_dt, inv_i[p])
        e += de
        damp += e * half_dt
    return damp


@njit(cache=True)
def kick_clumps_n(clumps, cl, x, f, tq, alpha, half_dt, nkicks):
    """``nkicks`` (1 or 2) half kicks in a row of the clumps ``clumps`` (indices into ``cl``, a
    dem.bundles.Clumps): the members' forces and torques summed about the clump centre once, each kick damped
    as one body. Two kicks in a row are the second half kick of a step and the first of the next, on the same
    forces: a kick moves no particle, so the second's sums are the first's, and the clumps' velocities get the
    same operations in the same order as two calls (the same bits). Returns the damping work of the first and
    of the second kick (J per m; 0 for the second when nkicks is 1)."""
    cx = cl.cx
    cv = cl.cv
    cw = cl.cw
    ptr = cl.ptr
    mem = cl.mem
    inv_m = cl.inv_m
    inv_i = cl.inv_i
    damp1 = 0.0
    damp2 = 0.0
    for q in range(clumps.shape[0]):
        c = clumps[q]
        fx = 0.0
        fy = 0.0
        t = 0.0
        for k in range(ptr[c], ptr[c + 1]):
            p = mem[k]
            fx += f[p, 0]
            fy += f[p, 1]
            t += tq[p] + (x[p, 0] - cx[c, 0]) * f[p, 1] - (x[p, 1] - cx[c, 1]) * f[p, 0]
        for kk in range(nkicks):
            fdx = _damped(fx, cv[c, 0], alpha)
            fdy = _damped(fy, cv[c, 1], alpha)
            md = _damped(t, cw[c], alpha)
            e = (abs(fdx - fx) * abs(cv[c, 0]) + abs(fdy - fy) * abs(cv[c, 1]) + abs(md - t) * abs(cw[c])) * half_dt
            if kk == 0:
                damp1 += e
            else:
                damp2 += e
            cv[c, 0] += half_dt * fdx * inv_m[c]
            cv[c, 1] += half_dt * fdy * inv_m[c]
            cw[c] += half_dt * md * inv_i[c]
    return damp1, damp2


@njit(cache=True)
def kick_clumps_in(clumps, cl, x, f, tq, alpha, half_dt):
    """Half kick of the clumps ``clumps`` (:func:`kick_clumps_n`, one kick); returns the work done by damping."""
    return kick_clumps_n(clumps, cl, x, f, tq, alpha, half_dt, 1)[0]


@njit(cache=True)
def kick2_clumps_in(clumps, cl, x, f, tq, alpha, half_dt):
    """Two half kicks in a row (:func:`kick_clumps_n`); returns the two damping works."""
    return kick_clumps_n(clumps, cl, x, f, tq, alpha, half_dt, 2)


@njit(cache=True)
def place_clump_members_in(clumps, cl, x, v, w):
    """Members of the clumps ``clumps`` (indices into ``cl``, a dem.bundles.Clumps) follow their clump:
    x = X + R(theta) r0, v = V + w x (x - X)."""
    cx = cl.cx
    cv = cl.cv
    cw = cl.cw
    cth = cl.cth
    ptr = cl.ptr
    mem = cl.mem
    crel = cl.rel
    for q in range(clumps.shape[0]):
        c = clumps[q]
        cs = math.cos(cth[c])
        sn = math.sin(cth[c])
        for k in range(ptr[c], ptr[c + 1]):
            p = mem[k]
            rx = cs * crel[k, 0] - sn * crel[k, 1]
            ry = sn * crel[k, 0] + cs * crel[k, 1]
            x[p, 0] = cx[c, 0] + rx
            x[p, 1] = cx[c, 1] + ry
            v[p, 0] = cv[c, 0] - cw[c] * ry
            v[p, 1] = cv[c, 1] + cw[c] * rx
            w[p] = cw[c]


@njit(cache=True)
def drift_clumps_in(clumps, cl, x, v, w, dt):
    """Drift of the clumps ``clumps`` and their members."""
    cx = cl.cx
    cv = cl.cv
    cth = cl.cth
    cw = cl.cw
    for q in range(clumps.shape[0]):
        c = clumps[q]
        cx[c, 0] += dt * cv[c, 0]
        cx[c, 1] += dt * cv[c, 1]
        cth[c] += dt * cw[c]
    place_clump_members_in(clumps, cl, x, v, w)


@njit(cache=True)
def add_and_clear(lo, hi, fc, tc, f, tq):
    """f, tq += fc, tc over the particles lo <= p < hi, and fc, tc zeroed there (a particle's contacts'
    sum added to its bonds' sum, the reference's order)."""
    for p in range(lo, hi):
        f[p, 0] += fc[p, 0]
        f[p, 1] += fc[p, 1]
        tq[p] += tc[p]
        fc[p, 0] = 0.0
        fc[p, 1] = 0.0
        tc[p] = 0.0
