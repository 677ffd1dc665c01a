"""The typed bundles the step kernels take, and the named columns of their row arrays.

Each bundle is a :func:`collections.namedtuple` of arrays: numba passes one into an ``@njit`` function as a
single argument (its arrays flattened into the call, as separate array arguments are) and reads its fields by
name. A bundle holds references to the engine's arrays, not copies: a kernel writing ``p.v[k]`` writes
``Simulation.v``. The engine (dem.engine.Simulation.bundles) builds them before each chunk, because the
contact list, the wall candidates and the thread lists are replaced between chunks.

Columns of the family table: dem.bonds.C_* (dem.params.TABLE_COLUMNS); of the per-bond constants: dem.bonds.K_*.
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit

#: the particles: positions x (n, 2) m, velocities v (n, 2) m/s, rotations th (n) rad and spins w (n) rad/s,
#: radii r m, inverse mass inv_m 1/kg and polar moment inv_i (0 for a particle not integrated), active
#: (uint8, 1 = integrated), family pfam (0 matrix, 1 diamond), forces f (n, 2) N and torques tq (n) N m per
#: m of thickness, and x_ref, the positions when the contact list was built (the Verlet-list check)
Particles = namedtuple("Particles", ["x", "v", "th", "w", "r", "inv_m", "inv_i", "active", "pfam", "f", "tq",
                                     "x_ref"])

#: the bonds, fixed for a run: ends bi, bj (uint32), family bfam (uint8), the per-bond constants bk flat,
#: bk[3 b + K_*] (dem.bonds.bond_constants), and their force rows bft (nb, 4), columns R_* (written on the
#: last step of a chunk)
Bonds = namedtuple("Bonds", ["bi", "bj", "bfam", "bk", "bft"])

#: the bonds' state, what dem.bonds.store_bond writes: parallel bond and contact bond intact (uint8), the
#: parallel bond's effective shear force pb_fs (N/m) and moment pb_m (N m/m), its damage history pb_kap, the
#: contact's shear force c_fs (N/m), the break record (step, mode, point (nb, 2) m) and the energy released
#: (J/m)
BondState = namedtuple("BondState", ["pb_ok", "cb_ok", "pb_fs", "pb_m", "pb_kap", "c_fs", "brk_step", "brk_mode",
                                     "brk_xy", "released"])

#: the Verlet list of unbonded contacts: ends ci < cj and shear force cfs (N/m)
Contacts = namedtuple("Contacts", ["ci", "cj", "cfs"])

#: the rigid walls: type (dem.contacts.WALL_*), geometry wgeo (nw, 4), columns G_*, velocity wvel (nw, 2)
#: m/s, stiffness wkn N/m, candidates widx[wptr[w]:wptr[w + 1]], reaction wforce (nw, 2) N/m and its sum
#: over the steps wsum (nw, 2)
Walls = namedtuple("Walls", ["wtype", "wgeo", "wvel", "wkn", "wptr", "widx", "wforce", "wsum"])

#: the rigid clumps: centre cx (nc, 2), velocity cv, rotation cth, spin cw, inverse mass and polar moment,
#: members mem[ptr[c]:ptr[c + 1]] at rel (their offsets from the centre at rotation 0, one row per member)
Clumps = namedtuple("Clumps", ["cx", "cv", "cth", "cw", "inv_m", "inv_i", "ptr", "mem", "rel"])

#: the multi-thread step's lists (dem.owned): owned ranges tp; each thread's bond and contact entries
#: (ptr, idx, flag, dem.owned.pair_lists) and the crossing ones; the particles at crossing pairs pends,
#: thread t's pends[pe_ptr[t]:pe_ptr[t + 1]]; the clumps kc_idx[kc_ptr[t]:kc_ptr[t + 1]] thread t kicks,
#: kc_idx[kc_ptr[T]:] the others; the bond entries cut into segments sg_* (dem.owned.bond_runs)
ThreadLists = namedtuple("ThreadLists", ["tp", "bl_ptr", "bl_idx", "bl_flag", "bcross", "cl_ptr", "cl_idx",
                                         "cl_flag", "ccross", "pends", "pe_ptr", "kc_ptr", "kc_idx", "sg_ptr",
                                         "sg_lo", "sg_hi", "sg_run"])

#: the reference step's pairs (dem.integrate.advance_reference): the bonds' ends bi, bj (int64), family bfam and
#: distance at bonding bd0 (m); the per-pair force buffers of the bonds (bforce, btorque) and of the contacts
#: (cforce, ctorque), and each particle's bonds and contacts (ptr, pair, side: dem.bonds.particle_csr)
RefPairs = namedtuple("RefPairs", ["bi", "bj", "bfam", "bd0", "bforce", "btorque", "bptr", "bpair", "bside",
                                   "cforce", "ctorque", "cptr", "cpair", "cside"])

#: the copies a crossing pair is read from (dem.owned), double-buffered (leading axis 2): its ends'
#: positions x (2, n, 2), velocities v, spins w; the bonds' state and the contacts' shear force cfs
Copies = namedtuple("Copies", ["x", "v", "w", "pb_ok", "cb_ok", "pb_fs", "pb_m", "pb_kap", "c_fs", "cfs"])

#: the step's scratch: flat (2n) views x1, v1, f1 of the positions, velocities and forces and the per-degree
#: inverse masses inv_m2 and active flags active2 (the vectorised kick, dem.kick.kick_drift_flat), its damping
#: terms eb2 (2n), eb1 (n); each particle's contacts' sum fc (n, 2), tc (n); the contact rows cft (nc, 4),
#: columns R_*; the wall candidates' rows wrow (columns W_*) and the threads' damping work damp (T)
Work = namedtuple("Work", ["x1", "v1", "f1", "inv_m2", "active2", "eb2", "eb1", "fc", "tc", "cft", "wrow", "damp"])

#: flags of a thread's pair entry (dem.owned.pair_lists): add the row into the first end, into the second end;
#: read the pair from the copies (a crossing pair); write the pair's state, row and break record
ADD_I, ADD_J, CROSSING, WRITE = 1, 2, 4, 8

#: columns of a pair's force row (Bonds.bft, Work.cft): F_x, F_y on the second end (minus it on the first),
#: torque on the first end, torque on the second
R_FX, R_FY, R_TA, R_TB = range(4)
#: columns of a wall candidate's row (Work.wrow): the force F_x, F_y on the particle, 1.0 if touching
W_FX, W_FY, W_TOUCH = range(3)
#: columns of a wall's geometry (Walls.wgeo): a point (the centre of a circle); the radius of a circle; the
#: unit normal of a half-plane (its particles lie where n . (x - point) > 0)
G_X, G_Y, G_R = range(3)
G_NX, G_NY = 2, 3


@njit(cache=True)
def bond_slice(bonds, st, b0, b1):
    """The bonds b0:b1 and their state, as bundles of views (dem.owned hands a run of bonds to the one-thread
    pass)."""
    return (Bonds(bonds.bi[b0:b1], bonds.bj[b0:b1], bonds.bfam[b0:b1], bonds.bk[3 * b0:3 * b1], bonds.bft[b0:b1]),
            BondState(st.pb_ok[b0:b1], st.cb_ok[b0:b1], st.pb_fs[b0:b1], st.pb_m[b0:b1], st.pb_kap[b0:b1],
                      st.c_fs[b0:b1], st.brk_step[b0:b1], st.brk_mode[b0:b1], st.brk_xy[b0:b1], st.released[b0:b1]))
