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

from .bonds import (C_CBSIG, C_CBTAU, C_EC, C_KNKS, C_LAM, C_MU, C_PBGF, C_PBKNKS, C_PBPSI, C_PBSIG, C_PBTAU, K_D0,
                    K_KN, K_KNB, bond_law, bond_pass, pair_kinematics, twin)
from .contacts import contact_law, pair_family, wall_overlap
from .kick import (add_clear_flat, drift_clumps_in, kick2_clumps_in, kick_clumps_in, kick_drift_flat, kick_range,
                   place_clump_members_in, sum4, zero_flat)

#: entry flags of a thread's pair list: add the row into the first end, into the second end;
#: read the pair from the copies (a crossing pair); write the pair's state, row and break record
ADD_I, ADD_J, CROSSING, WRITE = 1, 2, 4, 8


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


@njit(cache=True, error_model="numpy")     # as dem.bonds.bond_pass: a zero distance ends in the engine's check
def _bond_entries(e0, e1, rb, rows, step, dt, x, v, w, r, bi, bj, bfam, bk, pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs,
                  table, bft, brk_step, brk_mode, brk_xy, released, bl_idx, bl_flag, f, tq,
                  gx, gv, gw, g_pb_ok, g_cb_ok, g_pb_fs, g_pb_m, g_pb_kap, g_c_fs):
    """The thread's bond entries e0:e1 (:func:`pair_lists`' flags), on flat views of x, v, f (2n) and
    bk (3 nb) as dem.bonds._bond_pass: each bond's law (dem.bonds.bond_law), from the copies (buffer
    rb) for a crossing bond, its state, row and break record written when the entry writes (and,
    for a crossing bond, its next copy; the row only if ``rows``, on a chunk's last step, as
    dem.bonds._bond_pass), its force added into the own ends."""
    for e in range(e0, e1):
        b = bl_idx[e]
        fl = bl_flag[e]
        i = bi[b]
        j = bj[b]
        fm = bfam[b]
        if fl & CROSSING:
            pb = g_pb_ok[rb, b] == 1
            bonded = g_cb_ok[rb, b] == 1
            d, nx, ny, dus, dth = pair_kinematics(gx[rb, i, 0], gx[rb, i, 1], gx[rb, j, 0], gx[rb, j, 1], gv[rb, i, 0],
                                                  gv[rb, i, 1], gv[rb, j, 0], gv[rb, j, 1], gw[rb, i], gw[rb, j],
                                                  r[i], r[j], dt)
            (fx, fy, ta, tb, cfs_n, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, nx, ny) = bond_law(
                d, nx, ny, dus, dth, r[i], r[j], bk[3 * b + K_D0], bk[3 * b + K_KN], bk[3 * b + K_KNB],
                table[fm, C_KNKS],
                table[fm, C_MU], table[fm, C_CBSIG], table[fm, C_CBTAU], table[fm, C_LAM], table[fm, C_PBKNKS],
                table[fm, C_PBSIG], table[fm, C_PBTAU], table[fm, C_PBGF], table[fm, C_PBPSI], pb, bonded,
                g_c_fs[rb, b], g_pb_fs[rb, b], g_pb_m[rb, b], g_pb_kap[rb, b])
            xa = gx[rb, i, 0]
            ya = gx[rb, i, 1]
        else:
            pb = pb_ok[b] == 1
            bonded = cb_ok[b] == 1
            d, nx, ny, dus, dth = pair_kinematics(x[2 * i], x[2 * i + 1], x[2 * j], x[2 * j + 1], v[2 * i],
                                                  v[2 * i + 1], v[2 * j], v[2 * j + 1], w[i], w[j], r[i], r[j], dt)
            (fx, fy, ta, tb, cfs_n, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, nx, ny) = bond_law(
                d, nx, ny, dus, dth, r[i], r[j], bk[3 * b + K_D0], bk[3 * b + K_KN], bk[3 * b + K_KNB],
                table[fm, C_KNKS],
                table[fm, C_MU], table[fm, C_CBSIG], table[fm, C_CBTAU], table[fm, C_LAM], table[fm, C_PBKNKS],
                table[fm, C_PBSIG], table[fm, C_PBTAU], table[fm, C_PBGF], table[fm, C_PBPSI], pb, bonded, c_fs[b],
                pb_fs[b], pb_m[b], pb_kap[b])
            xa = x[2 * i]
            ya = x[2 * i + 1]
        if fl & WRITE:
            # dem.bonds.store_bond's writes, in its order (written out: see dem.bonds._bond_pass)
            c_fs[b] = cfs_n
            if pb:
                pb_fs[b] = pbfs
                pb_m[b] = pbm
                pb_kap[b] = kap
            if bonded and not cb_n:
                cb_ok[b] = 0
                released[b] += rel_cb
            if rel_pb != 0.0:
                released[b] += rel_pb
            if pb and not pb_n:
                pb_ok[b] = 0
            if broke:
                brk_step[b] = step
                brk_mode[b] = mode
                brk_xy[b, 0] = xa + nx * r[i]
                brk_xy[b, 1] = ya + ny * r[i]
            if rows:
                bft[b, 0] = fx
                bft[b, 1] = fy
                bft[b, 2] = ta
                bft[b, 3] = tb
            if fl & CROSSING:
                # the next step's copy of the crossing bond's state
                wb = 1 - rb
                g_pb_ok[wb, b] = pb_ok[b]
                g_cb_ok[wb, b] = cb_ok[b]
                g_pb_fs[wb, b] = pb_fs[b]
                g_pb_m[wb, b] = pb_m[b]
                g_pb_kap[wb, b] = pb_kap[b]
                g_c_fs[wb, b] = c_fs[b]
        if fl & ADD_I:
            f[2 * i] -= fx
            f[2 * i + 1] -= fy
            tq[i] += ta
        if fl & ADD_J:
            f[2 * j] += fx
            f[2 * j + 1] += fy
            tq[j] += tb


def _owned_step(nthr, last, tp, dt, alpha, half_dt, step,
                x, v, w, r, inv_m, inv_i, active, pfam,
                bi, bj, bfam, bk, pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, table,
                bft, brk_step, brk_mode, brk_xy, released,
                bl_ptr, bl_idx, bl_flag, ci, cj, cfs, cl_ptr, cl_idx, cl_flag,
                wtype, wgeo, wkn, wptr, widx, wrow,
                f, tq, fc, tc, th, v1, x1, f1, inv_m2, active2, eb2, eb1,
                gx, gv, gw, g_pb_ok, g_cb_ok, g_pb_fs, g_pb_m, g_pb_kap, g_c_fs, g_cfs, rb, pends, pe_ptr, damp,
                cx, cv, cth, cw, c_inv_m, c_inv_i, cptr_c, cmem, crel, kc_ptr, kc_idx, sg_ptr, sg_lo, sg_hi, sg_run):
    """One step's forces and kick, thread t on its particles [tp[t], tp[t+1]) (module docstring).

    ``last``: the second half kick only (the state is left on-step); otherwise the second half kick
    of this step, the first of the next and the drift. damp[t] = thread t's damping work. wrow[k] =
    (F_x, F_y, touching) of wall candidate k on its particle (the walls' reactions are summed from
    it after the region, in candidate order). The g_* arrays are the copies of the crossing pairs'
    ends and states (:func:`take_copies`): this step reads buffer rb and writes buffer 1 - rb (the
    writer of a crossing pair its new state, each thread its particles pends[pe_ptr[t]:pe_ptr[t+1]]).
    The clumps kc_idx[kc_ptr[t]:kc_ptr[t+1]], whose members thread t owns, are kicked (and drifted)
    by it after its particles. Thread t's bonds are its segments sg_ptr[t]:sg_ptr[t+1]
    (:func:`bond_runs`)."""
    for t in prange(nthr):
        plo = tp[t]
        phi = tp[t + 1]
        # on flat views (f1 is f's): vectorised
        zero_flat(f1[2 * plo:2 * phi])
        zero_flat(tq[plo:phi])
        # bonds, in increasing order, added into the own ends as they go: runs of inner bonds by the
        # one-thread pass on slices, the entries between them (crossing bonds among them) here
        for sg in range(sg_ptr[t], sg_ptr[t + 1]):
            if sg_run[sg]:
                b0 = np.int64(bl_idx[sg_lo[sg]])
                b1 = np.int64(bl_idx[sg_hi[sg] - 1]) + 1
                bond_pass(x1, v1, w, r, bi[b0:b1], bj[b0:b1], bfam[b0:b1], bk.reshape(bk.size)[3 * b0:3 * b1],
                          pb_ok[b0:b1], cb_ok[b0:b1], pb_fs[b0:b1], pb_m[b0:b1], pb_kap[b0:b1], c_fs[b0:b1], table,
                          dt, step,
                          bft[b0:b1], brk_step[b0:b1], brk_mode[b0:b1], brk_xy[b0:b1], released[b0:b1], True, f1, tq,
                          last)
                continue
            _bond_entries(sg_lo[sg], sg_hi[sg], rb, last, step, dt, x1, v1, w, r, bi, bj, bfam, bk.reshape(bk.size),
                          pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, table, bft, brk_step, brk_mode, brk_xy, released,
                          bl_idx, bl_flag, f1, tq,
                          gx, gv, gw, g_pb_ok, g_cb_ok, g_pb_fs, g_pb_m, g_pb_kap, g_c_fs)
        # contacts: each particle's contact rows summed apart (fc, tc), then added (dem.integrate.add_contact_rows)
        for e in range(cl_ptr[t], cl_ptr[t + 1]):
            k = cl_idx[e]
            fl = cl_flag[e]
            i = ci[k]
            j = cj[k]
            fm = pair_family(pfam[i], pfam[j])
            if fl & CROSSING:
                fx, fy, ta, tb, fs = contact_law(gx[rb, i, 0], gx[rb, i, 1], gx[rb, j, 0], gx[rb, j, 1], gv[rb, i, 0],
                                                 gv[rb, i, 1], gv[rb, j, 0], gv[rb, j, 1], gw[rb, i], gw[rb, j],
                                                 r[i], r[j], dt, table[fm, C_EC], table[fm, C_KNKS], table[fm, C_MU],
                                                 g_cfs[rb, k])
            else:
                fx, fy, ta, tb, fs = contact_law(x[i, 0], x[i, 1], x[j, 0], x[j, 1], v[i, 0], v[i, 1],
                                                 v[j, 0], v[j, 1], w[i], w[j], r[i], r[j], dt,
                                                 table[fm, C_EC], table[fm, C_KNKS], table[fm, C_MU], cfs[k])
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
        if cl_ptr[nthr] > 0:
            # f, tq += the contacts' sums, which are zeroed for the next step (dem.kick.add_and_clear)
            add_clear_flat(f1[2 * plo:2 * phi], fc.reshape(fc.size)[2 * plo:2 * phi])
            add_clear_flat(tq[plo:phi], tc[plo:phi])
        # walls (dem.contacts.wall_forces on the own particles, in the same order)
        for wl in range(wtype.shape[0]):
            for k in range(wptr[wl], wptr[wl + 1]):
                p = widx[k]
                if p < plo or p >= phi:
                    continue
                ov, nx, ny = wall_overlap(wtype[wl], wgeo[wl], x[p, 0], x[p, 1], r[p])
                if ov > 0.0:
                    fn = wkn[wl] * ov
                    f[p, 0] += fn * nx
                    f[p, 1] += fn * ny
                    wrow[k, 0] = fn * nx
                    wrow[k, 1] = fn * ny
                    wrow[k, 2] = 1.0
                else:
                    wrow[k, 2] = 0.0
        # the kick of the own particles
        if last:
            damp[t] = kick_range(v, w, f, tq, inv_m, inv_i, active, alpha, half_dt, plo, phi)
        else:
            kick_drift_flat(v1[2 * plo:2 * phi], x1[2 * plo:2 * phi], f1[2 * plo:2 * phi], inv_m2[2 * plo:2 * phi],
                            active2[2 * plo:2 * phi], alpha, half_dt, dt, eb2[2 * plo:2 * phi])
            kick_drift_flat(w[plo:phi], th[plo:phi], tq[plo:phi], inv_i[plo:phi], active[plo:phi], alpha, half_dt,
                            dt, eb1[plo:phi])
            damp[t] = (sum4(eb2[2 * plo:2 * phi]) + sum4(eb1[plo:phi])) * half_dt
        # the clumps of the own particles (their members are not kicked above: not free)
        if kc_ptr[t + 1] > kc_ptr[t]:
            own = kc_idx[kc_ptr[t]:kc_ptr[t + 1]]
            if last:
                damp[t] += kick_clumps_in(own, cx, cv, cw, c_inv_m, c_inv_i, cptr_c, cmem, x, f, tq, alpha, half_dt)
                place_clump_members_in(own, cx, cv, cth, cw, cptr_c, cmem, crel, x, v, w)
            else:
                d1, d2 = kick2_clumps_in(own, cx, cv, cw, c_inv_m, c_inv_i, cptr_c, cmem, x, f, tq, alpha, half_dt)
                damp[t] += d1
                damp[t] += d2
                drift_clumps_in(own, cx, cv, cth, cw, cptr_c, cmem, crel, x, v, w, dt)
        # the next step's copies of the own particles at crossing pairs
        copy_particles(pends[pe_ptr[t]:pe_ptr[t + 1]], 1 - rb, x, v, w, gx, gv, gw)


@njit(cache=True)
def copy_particles(parts, buf, x, v, w, gx, gv, gw):
    """gx[buf, p], gv[buf, p], gw[buf, p] = the positions, velocities and spins of the particles ``parts``."""
    for q in range(parts.shape[0]):
        p = parts[q]
        gx[buf, p, 0] = x[p, 0]
        gx[buf, p, 1] = x[p, 1]
        gv[buf, p, 0] = v[p, 0]
        gv[buf, p, 1] = v[p, 1]
        gw[buf, p] = w[p]


@njit(cache=True)
def take_copies(buf, pends, bcross, ccross, x, v, w, pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, cfs,
                gx, gv, gw, g_pb_ok, g_cb_ok, g_pb_fs, g_pb_m, g_pb_kap, g_c_fs, g_cfs):
    """Buffer ``buf`` of the copies the crossing pairs are read from (:func:`_owned_step`): their ends'
    positions, velocities and spins, the bonds' and the contacts' states (full-size arrays, these
    entries only). Taken once at the start of a chunk; within it each step's region writes the next
    step's buffer (the threads their own particles and the crossing pairs they write), so no thread
    reads what another writes in the same region and no serial pass moves the copies between cores."""
    copy_particles(pends, buf, x, v, w, gx, gv, gw)
    for q in range(bcross.shape[0]):
        b = bcross[q]
        g_pb_ok[buf, b] = pb_ok[b]
        g_cb_ok[buf, b] = cb_ok[b]
        g_pb_fs[buf, b] = pb_fs[b]
        g_pb_m[buf, b] = pb_m[b]
        g_pb_kap[buf, b] = pb_kap[b]
        g_c_fs[buf, b] = c_fs[b]
    for q in range(ccross.shape[0]):
        k = ccross[q]
        g_cfs[buf, k] = cfs[k]


@njit(cache=True)
def wall_reactions(wtype, wptr, wrow, wforce):
    """wforce[w] = the reaction on wall w: minus its candidates' forces, summed in candidate order
    (what dem.contacts.wall_forces sums, bit for bit)."""
    for wl in range(wtype.shape[0]):
        fx = 0.0
        fy = 0.0
        for k in range(wptr[wl], wptr[wl + 1]):
            if wrow[k, 2] != 0.0:
                fx -= wrow[k, 0]
                fy -= wrow[k, 1]
        wforce[wl, 0] = fx
        wforce[wl, 1] = fy


owned_step_ser, owned_step_par = twin(_owned_step)
