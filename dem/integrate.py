"""Time integration: velocity-Verlet with local non-viscous damping, rigid clumps, stable timestep.

Velocity-Verlet (one step of size dt)::

    v  <- v + (dt / 2) (F_n + F_d) / m          first half kick
    x  <- x + dt v                              drift (walls and clumps move too)
    F_{n+1} <- forces(x, v)                     bonds, contacts, walls (v is the half-step velocity,
                                                so shear increments are exactly v dt)
    v  <- v + (dt / 2) (F_{n+1} + F_d) / m      second half kick

and the same for rotations with the moment of inertia. Local non-viscous
damping (PC2004 Eq. 2; Cundall 1987): F_d = -alpha |F| sign(v), component by
component, alpha = 0 switches it off (then the scheme is symplectic and
conserves energy to O(dt^2), tests/dem/test_integration.py::test_energy_conserved_without_damping).

Rigid clumps (the fast diamond option): a grain's member discs move as one
rigid body whose mass and polar moment are those of the hexagon; forces and
torques on members are summed to the clump about its centre.

Stable timestep, PFC's estimate (:func:`critical_timestep`; the ``"pfc"`` rule of
dem.engine.Simulation): dt_crit = min over particles of sqrt(m / k_t) and
sqrt(I / k_r), with k_t and k_r the sums of the translational and rotational
stiffnesses of the particle's bonds (Itasca; Potyondy & Cundall 2004 Sec. 2.3);
dt = safety * dt_crit, 0 < safety <= 1. The default rule is velocity-Verlet's own
limit 2 / omega_max of the whole packing (dem.stability), 1.5-1.7 x this estimate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .bonds import (C_KNKS, C_LAM, C_PBKNKS, bond_forces, bond_pass, contact_stiffness, gather, pair_moduli,
                    parallel_bond_geometry, twin)
from .bundles import G_X, G_Y, R_FX, R_FY, R_TA, R_TB, Copies, Work
from .contacts import contact_forces, contact_pass, wall_forces
from .kick import (_damped, _damped_kick, add_and_clear, drift_clumps_in,  # noqa: F401 (re-exported)
                   kick2_clumps_in, kick_clumps_in, kick_drift_flat, kick_range, place_clump_members_in, sum4)
from .owned import copy_particles, owned_step_par, take_copies, wall_reactions


@njit(cache=True)
def compute_forces(p, st, con, walls, ref, table, dt, step):
    """All forces and torques on all particles at the current state (the reference step's bundles, as
    :func:`advance_reference`): one parallel loop over pairs writes per-pair forces, then each particle
    gathers its own (no write races)."""
    x = p.x
    n = x.shape[0]
    bond_forces(x, p.v, p.w, p.r, p.pfam, ref.bi, ref.bj, ref.bfam, ref.bd0, st.pb_ok, st.cb_ok, st.pb_fs, st.pb_m,
                st.pb_kap, st.c_fs, table, dt, step, ref.bforce, ref.btorque, st.brk_step, st.brk_mode, st.brk_xy,
                st.released)
    gather(n, ref.bptr, ref.bpair, ref.bside, ref.bforce, ref.btorque, p.f, p.tq, False)   # assigns: no zeroing
    if con.ci.shape[0] > 0:
        contact_forces(x, p.v, p.w, p.r, p.pfam, con.ci, con.cj, con.cfs, table, dt, ref.cforce, ref.ctorque)
        gather(n, ref.cptr, ref.cpair, ref.cside, ref.cforce, ref.ctorque, p.f, p.tq, True)
    wall_forces(x, p.r, walls.wtype, walls.wgeo, walls.wkn, walls.wptr, walls.widx, p.f, walls.wforce)


@njit(cache=True)
def kick_particles(v, w, f, tq, inv_m, inv_i, active, alpha, half_dt):
    """Half kick of free particles; returns the work done by damping (J per m)."""
    return kick_range(v, w, f, tq, inv_m, inv_i, active, alpha, half_dt, 0, v.shape[0])


@njit(cache=True)
def kick_clumps(cl, x, f, tq, alpha, half_dt):
    """Half kick of every clump of ``cl`` (dem.bundles.Clumps; :func:`dem.kick.kick_clumps_in`); returns the
    damping work."""
    return kick_clumps_in(np.arange(cl.cx.shape[0]), cl, x, f, tq, alpha, half_dt)


@njit(cache=True)
def place_clump_members(cl, x, v, w):
    """Members follow their clump (:func:`dem.kick.place_clump_members_in`)."""
    place_clump_members_in(np.arange(cl.cx.shape[0]), cl, x, v, w)


@njit(cache=True)
def drift(x, th, v, w, active, dt):
    for p in range(x.shape[0]):
        if active[p] == 1:
            x[p, 0] += dt * v[p, 0]
            x[p, 1] += dt * v[p, 1]
            th[p] += dt * w[p]


@njit(cache=True)
def advance_reference(nsteps, dt, alpha, step0, half_skin, p, st, con, walls, cl, ref, table, acc):
    """The step loop as it was before the fast path (kept as the reference of
    tests/dem/test_kernels_equivalence.py): run up to nsteps velocity-Verlet steps; stop early (return the
    count) when a particle has moved half_skin since the contact list was built, or a position is not finite.

    p, st, con, walls, cl: the dem.bundles Particles, BondState, Contacts, Walls and Clumps, as
    :func:`advance`; ref: the reference's pairs and per-pair rows (dem.bundles.RefPairs).

    acc[0] += damping work, acc[1] += work done by the walls on the particles (J per m);
    walls.wsum += the walls' reactions summed over the steps (for chunk-averaged forces)."""
    x, v, th, w, f, tq = p.x, p.v, p.th, p.w, p.f, p.tq
    half_dt = 0.5 * dt
    wold = np.empty((walls.wtype.shape[0], 2))
    lim2 = half_skin * half_skin
    has_clumps = cl.cx.shape[0] > 0
    # first half kick and drift of step 0 (forces f, tq are those of the current state)
    acc[0] += kick_drift(v, w, x, th, f, tq, p.inv_m, p.inv_i, p.active, alpha, half_dt, dt, False)
    if has_clumps:
        acc[0] += kick_clumps(cl, x, f, tq, alpha, half_dt)
        drift_clumps(cl, x, v, w, dt)
    for s in range(nsteps):
        move_walls(walls, wold, dt)
        compute_forces(p, st, con, walls, ref, table, dt, step0 + s)
        add_wall_sums(walls, wold, dt, acc)
        last = s == nsteps - 1 or ((s & 15) == 15 and moved_past(x, p.x_ref, lim2))
        if last:
            # second half kick only: the state is left on-step (x_n, v_n)
            acc[0] += kick_particles(v, w, f, tq, p.inv_m, p.inv_i, p.active, alpha, half_dt)
            if has_clumps:
                acc[0] += kick_clumps(cl, x, f, tq, alpha, half_dt)
                place_clump_members(cl, x, v, w)
            return s + 1
        # second half kick of this step, first half kick and drift of the next, in one pass
        acc[0] += kick_drift(v, w, x, th, f, tq, p.inv_m, p.inv_i, p.active, alpha, half_dt, dt, True)
        if has_clumps:
            acc[0] += kick_clumps(cl, x, f, tq, alpha, half_dt)
            acc[0] += kick_clumps(cl, x, f, tq, alpha, half_dt)
            drift_clumps(cl, x, v, w, dt)
    return nsteps


@njit(cache=True)
def move_walls(walls, wold, dt):
    """Drift the walls by dt at their velocities (m/s) and keep their reactions in wold (for the work)."""
    for wl in range(walls.wtype.shape[0]):
        walls.wgeo[wl, G_X] += dt * walls.wvel[wl, 0]
        walls.wgeo[wl, G_Y] += dt * walls.wvel[wl, 1]
        wold[wl, 0] = walls.wforce[wl, 0]
        wold[wl, 1] = walls.wforce[wl, 1]


@njit(cache=True)
def add_wall_sums(walls, wold, dt, acc):
    """walls.wsum += this step's reactions; acc[1] -= the walls' trapezoidal work on the particles over the step,
    -(reaction) . v_wall dt with the reaction averaged over the step's ends (J per m), wall by wall."""
    wforce = walls.wforce
    wvel = walls.wvel
    for wl in range(walls.wtype.shape[0]):
        walls.wsum[wl, 0] += wforce[wl, 0]
        walls.wsum[wl, 1] += wforce[wl, 1]
        acc[1] -= 0.5 * ((wold[wl, 0] + wforce[wl, 0]) * wvel[wl, 0]
                         + (wold[wl, 1] + wforce[wl, 1]) * wvel[wl, 1]) * dt


@njit(cache=True)
def moved_past(x, x_ref, lim2):
    """Whether some particle has moved more than sqrt(lim2) (m) from x_ref (the Verlet-list check)."""
    for q in range(x.shape[0]):
        d2 = (x[q, 0] - x_ref[q, 0]) ** 2 + (x[q, 1] - x_ref[q, 1]) ** 2
        if not (d2 <= lim2):
            return True
    return False


def _kick_drift(v, w, x, th, f, tq, inv_m, inv_i, active, alpha, half_dt, dt, two_kicks):
    """[Second half kick of step n, if two_kicks], first half kick of step n+1, drift; one pass.

    Each half kick damps with the sign of the velocity it starts from. Returns the damping work."""
    damp = 0.0
    for p in prange(v.shape[0]):
        if active[p] == 0:
            continue
        e = 0.0
        for k in range(2):
            fk = f[p, k]
            vk = v[p, k]
            if two_kicks:
                vk, de = _damped_kick(fk, vk, alpha, half_dt, inv_m[p])
                e += de
            vk, de = _damped_kick(fk, vk, alpha, half_dt, inv_m[p])
            e += de
            v[p, k] = vk
            x[p, k] += dt * vk
        mk = tq[p]
        wk = w[p]
        if two_kicks:
            wk, de = _damped_kick(mk, wk, alpha, half_dt, inv_i[p])
            e += de
        wk, de = _damped_kick(mk, wk, alpha, half_dt, inv_i[p])
        e += de
        w[p] = wk
        th[p] += dt * wk
        damp += e * half_dt
    return damp


kick_drift_ser, kick_drift = twin(_kick_drift)


@njit(cache=True)
def add_contact_rows(ci, cj, cft, fc, tc, f, tq):
    """f, tq += each particle's contacts' sum, the sum taken in increasing contact order (that of
    the contact CSR, dem.bonds.particle_csr) into fc, tc, which are left zeroed: what
    dem.bonds.gather adds for the contacts, bit for bit, without its indirect pass. cft: the contacts'
    rows (columns dem.bundles.R_*)."""
    for k in range(ci.shape[0]):
        i = ci[k]
        j = cj[k]
        fc[i, 0] -= cft[k, R_FX]
        fc[i, 1] -= cft[k, R_FY]
        tc[i] += cft[k, R_TA]
        fc[j, 0] += cft[k, R_FX]
        fc[j, 1] += cft[k, R_FY]
        tc[j] += cft[k, R_TB]
    add_and_clear(0, f.shape[0], fc, tc, f, tq)


@njit(cache=True)
def advance(nsteps, dt, alpha, step0, half_skin, nthr, p, bonds, st, con, walls, cl, thr, table, acc):
    """Run up to nsteps velocity-Verlet steps; stop early (return the count) when a particle
    has moved half_skin since the contact list was built (p.x_ref), or a position is not finite.

    p, bonds, st, con, walls, cl, thr: the dem.bundles Particles, Bonds, BondState, Contacts, Walls, Clumps and
    ThreadLists; table the family table (columns dem.bonds.C_*); dt s, alpha the local damping, step0 the
    step count at the start, nthr the threads.

    The same steps, operation for operation, as :func:`advance_reference` (bit-identical
    state; only the damping work, a diagnostic sum, is added up in another order: the
    vectorised kick, :func:`dem.kick.kick_drift_flat`, per thread). On one thread (nthr = 1) the
    bond pass adds each bond into its particles as it goes (dem.bonds._bond_pass); on nthr > 1
    threads each step is one parallel region in which each thread computes the pairs of the
    particles it owns and kicks them (dem.owned, on the lists ``thr``).

    acc[0] += damping work, acc[1] += work done by the walls on the particles (J per m);
    walls.wsum += the walls' reactions summed over the steps (for chunk-averaged forces)."""
    x, v, th, w, f, tq = p.x, p.v, p.th, p.w, p.f, p.tq
    inv_m, inv_i, active = p.inv_m, p.inv_i, p.active
    wforce = walls.wforce
    half_dt = 0.5 * dt
    n = x.shape[0]
    nw = walls.wtype.shape[0]
    nb = bonds.bi.shape[0]
    nc = con.ci.shape[0]
    wold = np.empty((nw, 2))
    lim2 = half_skin * half_skin
    has_clumps = cl.cx.shape[0] > 0
    has_contacts = nc > 0
    par = nthr > 1
    # the kick-drift of the steps in the middle of the chunk runs on flat views (kick_drift_flat)
    inv_m2 = np.empty(2 * n)
    active2 = np.empty(2 * n, active.dtype)
    for q in range(n):
        inv_m2[2 * q] = inv_m[q]
        inv_m2[2 * q + 1] = inv_m[q]
        active2[2 * q] = active[q]
        active2[2 * q + 1] = active[q]
    wk = Work(x.reshape(2 * n), v.reshape(2 * n), f.reshape(2 * n), inv_m2, active2, np.empty(2 * n), np.empty(n),
              np.zeros((n, 2)), np.zeros(n), np.empty((nc, 4)), np.zeros((walls.widx.shape[0], 3)), np.zeros(nthr))
    # the threads' step: the copies of the crossing pairs (two buffers: step s reads buffer s & 1 and writes
    # the other)
    nb_g = nb if par else 0
    nc_g = nc if par else 0
    ng = n if par else 0
    g = Copies(np.empty((2, ng, 2)), np.empty((2, ng, 2)), np.empty((2, ng)), np.empty((2, nb_g), st.pb_ok.dtype),
               np.empty((2, nb_g), st.cb_ok.dtype), np.empty((2, nb_g)), np.empty((2, nb_g)), np.empty((2, nb_g)),
               np.empty((2, nb_g)), np.empty((2, nc_g)))
    all_clumps = np.arange(cl.cx.shape[0])      # the one-thread step's clump kernels run on every clump
    # first half kick and drift of step 0 (forces f, tq are those of the current state)
    if par:
        acc[0] += kick_drift(v, w, x, th, f, tq, inv_m, inv_i, active, alpha, half_dt, dt, False)
    else:
        acc[0] += kick_drift_ser(v, w, x, th, f, tq, inv_m, inv_i, active, alpha, half_dt, dt, False)
    if has_clumps:
        acc[0] += kick_clumps(cl, x, f, tq, alpha, half_dt)
        drift_clumps(cl, x, v, w, dt)
    if par:
        take_copies(0, thr, p, st, con, g)
    for s in range(nsteps):
        move_walls(walls, wold, dt)
        # the Verlet-list check on this step's positions (the forces do not move them)
        last = s == nsteps - 1 or ((s & 15) == 15 and moved_past(x, p.x_ref, lim2))
        if par:
            # forces, walls and the particles' kick in one parallel region (dem.owned)
            rb = s & 1
            owned_step_par(nthr, last, dt, alpha, half_dt, step0 + s, rb, p, bonds, st, con, walls, cl, thr, table,
                           g, wk)
            wall_reactions(walls.wtype, walls.wptr, wk.wrow, wforce)
            if has_clumps:
                # the clumps with members on two threads (the others were kicked in the region)
                rest = thr.kc_idx[thr.kc_ptr[nthr]:]
                if last:
                    acc[0] += kick_clumps_in(rest, cl, x, f, tq, alpha, half_dt)
                    place_clump_members_in(rest, cl, x, v, w)
                else:
                    d1, d2 = kick2_clumps_in(rest, cl, x, f, tq, alpha, half_dt)
                    acc[0] += d1
                    acc[0] += d2
                    drift_clumps_in(rest, cl, x, v, w, dt)
                # their members moved after the threads took their copies: copy them again
                for q in range(rest.shape[0]):
                    c = rest[q]
                    copy_particles(cl.mem[cl.ptr[c]:cl.ptr[c + 1]], 1 - rb, p, g)
            d = 0.0
            for t in range(nthr):
                d += wk.damp[t]
            acc[0] += d
        else:
            # one thread: the bond pass adds into f, tq as it goes (no gather pass); the same sums
            # in the same order as gather (dem.bonds._bond_pass), so the same bits
            for q in range(n):
                f[q, 0] = 0.0
                f[q, 1] = 0.0
                tq[q] = 0.0
            bond_pass(wk.x1, wk.v1, w, p.r, wk.f1, tq, bonds, st, table, dt, step0 + s, last, None, g, 0)
            if has_contacts:
                contact_pass(p, con, table, dt, wk.cft)
                add_contact_rows(con.ci, con.cj, wk.cft, wk.fc, wk.tc, f, tq)
            wall_forces(x, p.r, walls.wtype, walls.wgeo, walls.wkn, walls.wptr, walls.widx, f, wforce)
            if last:
                # second half kick only: the state is left on-step (x_n, v_n)
                acc[0] += kick_particles(v, w, f, tq, inv_m, inv_i, active, alpha, half_dt)
            else:
                # second half kick of this step, first half kick and drift of the next, in one pass
                kick_drift_flat(wk.v1, wk.x1, wk.f1, wk.inv_m2, wk.active2, alpha, half_dt, dt, wk.eb2)
                kick_drift_flat(w, th, tq, inv_i, active, alpha, half_dt, dt, wk.eb1)
                acc[0] += (sum4(wk.eb2) + sum4(wk.eb1)) * half_dt
        add_wall_sums(walls, wold, dt, acc)
        if has_clumps and not par:
            if last:
                acc[0] += kick_clumps_in(all_clumps, cl, x, f, tq, alpha, half_dt)
                place_clump_members_in(all_clumps, cl, x, v, w)
            else:
                d1, d2 = kick2_clumps_in(all_clumps, cl, x, f, tq, alpha, half_dt)
                acc[0] += d1
                acc[0] += d2
                drift_clumps_in(all_clumps, cl, x, v, w, dt)
        if last:
            return s + 1
    return nsteps


@njit(cache=True)
def drift_clumps(cl, x, v, w, dt):
    drift_clumps_in(np.arange(cl.cx.shape[0]), cl, x, v, w, dt)


@njit(cache=True)
def state_scan(x, v, active, box_lo, box_hi):
    """One pass over the particles for the engine's check between chunks: (every position and
    velocity finite, some free particle outside the box [box_lo, box_hi]). What the numpy test
    found, in one loop instead of six array passes (0.25 ms a chunk on the coarse segment)."""
    finite = True
    out = False
    for p in range(x.shape[0]):
        a0 = x[p, 0]
        a1 = x[p, 1]
        if not (math.isfinite(a0) and math.isfinite(a1) and math.isfinite(v[p, 0]) and math.isfinite(v[p, 1])):
            finite = False
        elif active[p] == 1 and (a0 < box_lo[0] or a0 > box_hi[0] or a1 < box_lo[1] or a1 > box_hi[1]):
            out = True
    return finite, out


@njit(cache=True)
def max_shift2(x, x_ref):
    """The largest squared displacement of a particle from x_ref (m^2)."""
    d = 0.0
    for p in range(x.shape[0]):
        d2 = (x[p, 0] - x_ref[p, 0]) ** 2 + (x[p, 1] - x_ref[p, 1]) ** 2
        if d2 > d:
            d = d2
    return d


@njit(cache=True)
def kinetic_energy(v, w, m, mom_i, active, cv, cw, c_m, c_i):
    e = 0.0
    for p in range(v.shape[0]):
        if active[p] == 1:
            e += 0.5 * m[p] * (v[p, 0] ** 2 + v[p, 1] ** 2) + 0.5 * mom_i[p] * w[p] ** 2
    for c in range(cv.shape[0]):
        e += 0.5 * c_m[c] * (cv[c, 0] ** 2 + cv[c, 1] ** 2) + 0.5 * c_i[c] * cw[c] ** 2
    return e


@njit(cache=True)
def critical_timestep(r, pfam, m, mom_i, body, c_m, c_i, bi, bj, bfam, table):
    """PFC estimate min(sqrt(m / k_t), sqrt(I / k_r)) over free particles and clumps (s).

    k_t = sum over bonds of max(k_n + k_n_pb A, k_s + k_s_pb A);
    k_r = sum over bonds of k_n_pb I + (k_s + k_s_pb A) r^2 (r the particle's arm);
    a clump sums its members' bonds, with arms measured to its centre bounded by
    its circumradius (passed in via the members' sums here as r^2 of the member)."""
    n = r.shape[0]
    kt = np.zeros(n)
    kr = np.zeros(n)
    for b in range(bi.shape[0]):
        i = bi[b]
        j = bj[b]
        fm = bfam[b]
        ec, epb = pair_moduli(table, fm, r[i], r[j], pfam[i], pfam[j])
        kn, ks = contact_stiffness(r[i], r[j], ec, table[fm, C_KNKS])
        area, inertia, rad, knb, ksb = parallel_bond_geometry(r[i], r[j], table[fm, C_LAM], epb, table[fm, C_PBKNKS])
        k_t = max(kn + knb * area, ks + ksb * area)
        kt[i] += k_t
        kt[j] += k_t
        kr[i] += knb * inertia + (ks + ksb * area) * r[i] ** 2
        kr[j] += knb * inertia + (ks + ksb * area) * r[j] ** 2
    dt = np.inf
    ct = np.zeros(c_m.shape[0])
    for p in range(n):
        if body[p] >= 0:
            ct[body[p]] += kt[p]
            continue
        if kt[p] > 0.0:
            dt = min(dt, math.sqrt(m[p] / kt[p]))
        if kr[p] > 0.0:
            dt = min(dt, math.sqrt(mom_i[p] / kr[p]))
    for c in range(c_m.shape[0]):
        if ct[c] > 0.0:
            dt = min(dt, math.sqrt(c_m[c] / ct[c]))
    return dt
