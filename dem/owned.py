"""The step on T threads in one parallel region: each thread owns a range of particles.

A step made of separate passes takes four parallel regions: a bond pass writing one row per
bond, a contact pass, a gather pass in which every particle reads its rows back, and the kick,
with the walls and clumps serial between them. Here each thread owns a
contiguous range of particles (:func:`thread_ranges`) and, in one parallel region per step
(``owned_step_par``, :func:`_owned_step`):

1. computes every bond and contact with an end it owns, in increasing pair order, adding each
   pair's force into its own ends as it goes (the one-thread scatter of dem.bonds._bond_pass; the
   long runs of consecutive inner bonds, most of them, by that pass itself on slices,
   :func:`bond_runs`);
2. adds the wall contacts of its particles;
3. kicks and drifts its particles (the vectorised flat kick, dem.kick.kick_drift_flat) and the
   clumps all of whose members it owns (:func:`clump_lists`; the others are kicked after the region).

A pair with ends on two threads ("crossing") is computed by both. Both read the pair's state and
its ends' positions, velocities and spins from copies (the other thread may already be drifting
its particles, or writing the pair's new state). The copies are double-buffered: step s reads
buffer s & 1 and writes the other; the thread owning the pair's first end ("writer") writes the
pair's new state, its row, its break record and its next copy, the other thread only adds the
force into its own end; each thread copies its own particles at crossing pairs after its kick
(:func:`take_copies` fills buffer 0 at the start of a chunk). So no two threads write the same
memory, and no thread reads what another writes in the same region.

Every particle's force is the sum of its bonds' rows in increasing bond order, then its contacts'
rows (summed apart, in increasing contact order) added, then its walls in wall order: the order of
the one-thread step, so the state is bit-identical to it (and to dem.integrate.advance_reference)
on any number of threads; only the damping work, a diagnostic, is summed in another order.
Its speed against the four-region step and against the previous kernels: bench/dem_ab.py
(docs/speed.md).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .bonds import C_EC, C_KNKS, C_MU, C_SER, bond_pass, copy_bond, series_modulus
from .bundles import ADD_I, ADD_J, CROSSING, W_FX, W_FY, W_TOUCH, WRITE, bond_slice
from .contacts import contact_law, pair_family, wall_overlap
from .kick import (add_clear_flat, drift_clumps_in, kick2_clumps_in, kick_clumps_in, kick_drift_flat, kick_range,
                   place_clump_members_in, sum4, zero_flat)

#: the entry flags of a thread's pair list, ADD_I, ADD_J, CROSSING, WRITE: dem.bundles (imported above)


def thread_ranges(n: int, bi: np.ndarray, bj: np.ndarray, nthreads: int) -> np.ndarray:
    """Particle ranges [tp[t], tp[t+1]) of the threads: contiguous, each with about the same work
    (a particle's bonds, counted at both ends, plus one for its kick)."""
    if nthreads < 1:
        raise ValueError(f"nthreads = {nthreads!r}: allowed a positive integer")
    work = np.bincount(np.concatenate([bi, bj]).astype(np.int64), minlength=n).astype(float) + 1.0
    cum = np.cumsum(work)
    cuts = [int(np.searchsorted(cum, cum[-1] * t / nthreads)) for t in range(1, nthreads)] if n else []
    return np.array([0, *cuts, n], np.int64)


def pair_lists(n: int, pi: np.ndarray, pj: np.ndarray, tp: np.ndarray):
    """Each thread's pairs (bonds or contacts with ends pi, pj) for the owned ranges tp.

    Returns (ptr (T+1, uint64), idx (uint32), flag (uint8), crossing pair indices, particles at crossing pairs):
    thread t's entries are idx[ptr[t]:ptr[t+1]], in increasing pair order, with ADD_I / ADD_J /
    CROSSING / WRITE flags (module docstring)."""
    nthr = len(tp) - 1
    pi = np.asarray(pi, np.int64)
    pj = np.asarray(pj, np.int64)
    owner = np.repeat(np.arange(nthr, dtype=np.int64), np.diff(tp))
    oi = owner[pi] if len(pi) else np.zeros(0, np.int64)
    oj = owner[pj] if len(pj) else np.zeros(0, np.int64)
    k = np.arange(len(pi), dtype=np.int64)
    inner = oi == oj
    cross = ~inner
    thr = np.concatenate([oi[inner], oi[cross], oj[cross]])
    idx = np.concatenate([k[inner], k[cross], k[cross]])
    flag = np.concatenate([np.full(int(inner.sum()), ADD_I | ADD_J | WRITE),
                           np.full(int(cross.sum()), ADD_I | CROSSING | WRITE),
                           np.full(int(cross.sum()), ADD_J | CROSSING)]).astype(np.uint8)
    order = np.lexsort((idx, thr))
    # unsigned pointers and indices: numba wraps a signed index round at every access (docs/speed.md)
    ptr = np.searchsorted(thr[order], np.arange(nthr + 1)).astype(np.uint64)
    ends = np.unique(np.concatenate([pi[cross], pj[cross]]))
    return ptr, idx[order].astype(np.uint32), flag[order], k[cross], ends


#: the shortest run of consecutive inner bonds handed to the one-thread pass (dem.bonds.bond_pass)
RUN_MIN = 64


def bond_runs(ptr: np.ndarray, idx: np.ndarray, flag: np.ndarray, min_run: int = RUN_MIN):
    """Each thread's bond entries cut into segments, in order: runs of at least ``min_run`` entries
    that are inner bonds with consecutive indices (computed by the one-thread pass on slices,
    dem.bonds.bond_pass, with its written-out law) and the entries between them (the owned loop).

    Returns (seg_ptr (T+1), seg_lo, seg_hi, seg_run): thread t's segments are seg_ptr[t]:seg_ptr[t+1],
    each the entries seg_lo:seg_hi of idx; seg_run marks the runs."""
    lo_l, hi_l, run_l, sptr = [], [], [], [0]
    inner = ADD_I | ADD_J | WRITE
    for t in range(len(ptr) - 1):
        a, b = int(ptr[t]), int(ptr[t + 1])
        k = idx[a:b].astype(np.int64)
        ok = flag[a:b] == inner
        # cont[q]: entry q continues a run from entry q - 1 (both inner, consecutive bonds)
        cont = np.zeros(b - a, bool)
        cont[1:] = ok[1:] & ok[:-1] & (np.diff(k) == 1)
        pos = 0
        for s0 in np.nonzero(ok & ~cont)[0]:
            e0 = s0 + 1
            while e0 < b - a and cont[e0]:
                e0 += 1
            if e0 - s0 >= min_run:
                if s0 > pos:
                    lo_l.append(a + pos), hi_l.append(a + s0), run_l.append(False)
                lo_l.append(a + s0), hi_l.append(a + e0), run_l.append(True)
                pos = e0
        if b - a > pos:
            lo_l.append(a + pos), hi_l.append(b), run_l.append(False)
        sptr.append(len(lo_l))
    return (np.array(sptr, np.int64), np.array(lo_l, np.int64), np.array(hi_l, np.int64),
            np.array(run_l, np.bool_))


def clump_lists(tp: np.ndarray, cptr_c: np.ndarray, cmem: np.ndarray):
    """(kc_ptr (T+1), kc_idx): kc_idx[kc_ptr[t]:kc_ptr[t+1]] the clumps all of whose members thread t
    owns (kicked in the region, :func:`_owned_step`), kc_idx[kc_ptr[T]:] the clumps with members on two
    threads (kicked after it)."""
    nthr = len(tp) - 1
    nc = len(cptr_c) - 1
    owner = np.repeat(np.arange(nthr, dtype=np.int64), np.diff(tp))
    thr = np.empty(nc, np.int64)
    for c in range(nc):
        o = owner[cmem[cptr_c[c]:cptr_c[c + 1]]]
        thr[c] = o[0] if len(o) and np.all(o == o[0]) else nthr
    idx = np.argsort(thr, kind="stable").astype(np.int64)
    return np.searchsorted(thr[idx], np.arange(nthr + 1)).astype(np.int64), idx


def _owned_step(nthr, last, dt, alpha, half_dt, step, rb, p, bonds, st, con, walls, cl, thr, table, g, wk):
    """One step's forces and kick, thread t on its particles [thr.tp[t], thr.tp[t+1]) (module docstring).

    p, bonds, st, con, walls, cl, thr, g, wk: the dem.bundles Particles, Bonds, BondState, Contacts, Walls,
    Clumps, ThreadLists, Copies and Work. ``last``: the second half kick only (the state is left on-step);
    otherwise the second half kick of this step, the first of the next and the drift. wk.damp[t] = thread t's
    damping work. wk.wrow[k] = (F_x, F_y, touching) of wall candidate k on its particle (the walls' reactions
    are summed from it after the region, in candidate order). This step reads the copies ``g`` of the crossing
    pairs' ends and states (:func:`take_copies`) from buffer rb and writes buffer 1 - rb (the writer of a
    crossing pair its new state, each thread its particles thr.pends[thr.pe_ptr[t]:thr.pe_ptr[t+1]]). The
    clumps thr.kc_idx[thr.kc_ptr[t]:thr.kc_ptr[t+1]], whose members thread t owns, are kicked (and drifted)
    by it after its particles. Thread t's bonds are its segments thr.sg_ptr[t]:thr.sg_ptr[t+1]
    (:func:`bond_runs`)."""
    for t in prange(nthr):
        _thread_step(t, nthr, last, dt, alpha, half_dt, step, rb, p, bonds, st, con, walls, cl, thr, table, g, wk)


#: the threads' step: one parallel region (the only loop of :func:`_owned_step`)
owned_step_par = njit(cache=True, parallel=True)(_owned_step)


@njit(cache=True)
def _thread_step(t, nthr, last, dt, alpha, half_dt, step, rb, p, bonds, st, con, walls, cl, thr, table, g, wk):
    """Thread t's part of :func:`_owned_step`. A function of its own, not the body of the prange loop: numba
    (0.68) drops a store made in a parfor body into an array that it reached through a bundle's field
    (tests/dem/test_kernels_equivalence.py fails on two threads)."""
    x = p.x
    v = p.v
    w = p.w
    r = p.r
    f = p.f
    tq = p.tq
    x1 = wk.x1
    v1 = wk.v1
    f1 = wk.f1
    fc = wk.fc
    tc = wk.tc
    wrow = wk.wrow
    damp = wk.damp
    cfs = con.cfs
    g_cfs = g.cfs
    gx = g.x
    gv = g.v
    gw = g.w
    ci = con.ci
    cj = con.cj
    pfam = p.pfam
    cl_idx = thr.cl_idx
    cl_flag = thr.cl_flag
    wtype = walls.wtype
    wgeo = walls.wgeo
    wkn = walls.wkn
    wptr = walls.wptr
    widx = walls.widx
    plo = thr.tp[t]
    phi = thr.tp[t + 1]
    # on flat views (f1 is f's): vectorised
    zero_flat(f1[2 * plo:2 * phi])
    zero_flat(tq[plo:phi])
    # bonds, in increasing order, added into the own ends as they go: runs of inner bonds by the
    # one-thread pass on slices, the entries between them (crossing bonds among them) here
    for sg in range(thr.sg_ptr[t], thr.sg_ptr[t + 1]):
        if thr.sg_run[sg]:
            b0 = np.int64(thr.bl_idx[thr.sg_lo[sg]])
            b1 = np.int64(thr.bl_idx[thr.sg_hi[sg] - 1]) + 1
            run, run_st = bond_slice(bonds, st, b0, b1)
            bond_pass(x1, v1, w, r, f1, tq, run, run_st, table, dt, step, last, None, g, rb)
            continue
        bond_pass(x1, v1, w, r, f1, tq, bonds, st, table, dt, step, last,
                  (thr.sg_lo[sg], thr.sg_hi[sg], thr.bl_idx, thr.bl_flag), g, rb)
    # contacts: each particle's contact rows summed apart (fc, tc), then added (dem.integrate.add_contact_rows)
    for e in range(thr.cl_ptr[t], thr.cl_ptr[t + 1]):
        k = cl_idx[e]
        fl = cl_flag[e]
        i = ci[k]
        j = cj[k]
        fm = pair_family(pfam[i], pfam[j])
        ec = series_modulus(table[fm, C_EC], table[1, C_EC], table[fm, C_SER], r[i], r[j], pfam[i], pfam[j])
        if fl & CROSSING:
            fx, fy, ta, tb, fs = contact_law(gx[rb, i, 0], gx[rb, i, 1], gx[rb, j, 0], gx[rb, j, 1],
                                             gv[rb, i, 0], gv[rb, i, 1], gv[rb, j, 0], gv[rb, j, 1],
                                             gw[rb, i], gw[rb, j], r[i], r[j], dt, ec,
                                             table[fm, C_KNKS], table[fm, C_MU], g_cfs[rb, k])
        else:
            fx, fy, ta, tb, fs = contact_law(x[i, 0], x[i, 1], x[j, 0], x[j, 1], v[i, 0], v[i, 1],
                                             v[j, 0], v[j, 1], w[i], w[j], r[i], r[j], dt,
                                             ec, table[fm, C_KNKS], table[fm, C_MU], cfs[k])
        if fl & WRITE:
            cfs[k] = fs
            if fl & CROSSING:
                g_cfs[1 - rb, k] = fs
        if fl & ADD_I:
            fc[i, 0] -= fx
            fc[i, 1] -= fy
            tc[i] += ta
        if fl & ADD_J:
            fc[j, 0] += fx
            fc[j, 1] += fy
            tc[j] += tb
    if thr.cl_ptr[nthr] > 0:
        # f, tq += the contacts' sums, which are zeroed for the next step (dem.kick.add_and_clear)
        add_clear_flat(f1[2 * plo:2 * phi], fc.reshape(fc.size)[2 * plo:2 * phi])
        add_clear_flat(tq[plo:phi], tc[plo:phi])
    # walls (dem.contacts.wall_forces on the own particles, in the same order)
    for wl in range(wtype.shape[0]):
        for k in range(wptr[wl], wptr[wl + 1]):
            q = widx[k]
            if q < plo or q >= phi:
                continue
            ov, nx, ny = wall_overlap(wtype[wl], wgeo[wl], x[q, 0], x[q, 1], r[q])
            if ov > 0.0:
                fn = wkn[wl] * ov
                f[q, 0] += fn * nx
                f[q, 1] += fn * ny
                wrow[k, W_FX] = fn * nx
                wrow[k, W_FY] = fn * ny
                wrow[k, W_TOUCH] = 1.0
            else:
                wrow[k, W_TOUCH] = 0.0
    # the kick of the own particles
    if last:
        damp[t] = kick_range(v, w, f, tq, p.inv_m, p.inv_i, p.active, alpha, half_dt, plo, phi)
    else:
        kick_drift_flat(v1[2 * plo:2 * phi], x1[2 * plo:2 * phi], f1[2 * plo:2 * phi],
                        wk.inv_m2[2 * plo:2 * phi], wk.active2[2 * plo:2 * phi], alpha, half_dt, dt,
                        wk.eb2[2 * plo:2 * phi])
        kick_drift_flat(w[plo:phi], p.th[plo:phi], tq[plo:phi], p.inv_i[plo:phi], p.active[plo:phi], alpha,
                        half_dt, dt, wk.eb1[plo:phi])
        damp[t] = (sum4(wk.eb2[2 * plo:2 * phi]) + sum4(wk.eb1[plo:phi])) * half_dt
    # the clumps of the own particles (their members are not kicked above: not free)
    if thr.kc_ptr[t + 1] > thr.kc_ptr[t]:
        own = thr.kc_idx[thr.kc_ptr[t]:thr.kc_ptr[t + 1]]
        if last:
            damp[t] += kick_clumps_in(own, cl, x, f, tq, alpha, half_dt)
            place_clump_members_in(own, cl, x, v, w)
        else:
            d1, d2 = kick2_clumps_in(own, cl, x, f, tq, alpha, half_dt)
            damp[t] += d1
            damp[t] += d2
            drift_clumps_in(own, cl, x, v, w, dt)
    # the next step's copies of the own particles at crossing pairs
    copy_particles(thr.pends[thr.pe_ptr[t]:thr.pe_ptr[t + 1]], 1 - rb, p, g)


@njit(cache=True)
def copy_particles(parts, buf, p, g):
    """g.x[buf, q], g.v[buf, q], g.w[buf, q] = the positions, velocities and spins of the particles q in
    ``parts`` (p: dem.bundles.Particles, g: dem.bundles.Copies)."""
    x = p.x
    v = p.v
    w = p.w
    gx = g.x
    gv = g.v
    gw = g.w
    for k in range(parts.shape[0]):
        q = parts[k]
        gx[buf, q, 0] = x[q, 0]
        gx[buf, q, 1] = x[q, 1]
        gv[buf, q, 0] = v[q, 0]
        gv[buf, q, 1] = v[q, 1]
        gw[buf, q] = w[q]


@njit(cache=True)
def take_copies(buf, thr, p, st, con, g):
    """Buffer ``buf`` of the copies ``g`` the crossing pairs are read from (:func:`_owned_step`): their ends'
    positions, velocities and spins (the particles thr.pends), the bonds' (thr.bcross) and the contacts'
    (thr.ccross) states (full-size arrays, these entries only). Taken once at the start of a chunk; within it
    each step's region writes the next step's buffer (the threads their own particles and the crossing pairs
    they write), so no thread reads what another writes in the same region and no serial pass moves the copies
    between cores."""
    copy_particles(thr.pends, buf, p, g)
    for q in range(thr.bcross.shape[0]):
        copy_bond(thr.bcross[q], buf, st, g)
    for q in range(thr.ccross.shape[0]):
        k = thr.ccross[q]
        g.cfs[buf, k] = con.cfs[k]


@njit(cache=True)
def wall_reactions(wtype, wptr, wrow, wforce):
    """wforce[w] = the reaction on wall w: minus its candidates' forces, summed in candidate order
    (what dem.contacts.wall_forces sums, bit for bit)."""
    for wl in range(wtype.shape[0]):
        fx = 0.0
        fy = 0.0
        for k in range(wptr[wl], wptr[wl + 1]):
            if wrow[k, W_TOUCH] != 0.0:
                fx -= wrow[k, W_FX]
                fy -= wrow[k, W_FY]
        wforce[wl, 0] = fx
        wforce[wl, 1] = fy

