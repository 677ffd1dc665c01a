"""The thin Python driver: owns the state arrays, steps them in chunks, checks stability.

A :class:`Simulation` holds a :class:`dem.model.Model`'s arrays plus the
dynamic state (velocities, bond states, the contact list, walls, clumps).
:meth:`Simulation.run_steps` advances in chunks through the numba kernel
:func:`dem.integrate.advance`, rebuilding the contact list and the wall
candidate lists between chunks, and raises :class:`DemInstabilityError`
when

* a position or velocity is not finite,
* the kinetic energy exceeds the work put in by the walls (energy created
  from nothing: with damping and breakage energy can only be lost),
* a particle leaves the box around the specimen (more than ``escape`` times
  the specimen size away),
* the timestep asked for is above the computed stable one.
"""

from __future__ import annotations

import gc
import math
import os

import numba
import numpy as np

from .bonds import C_CBSIG, C_EC, C_PBGF, C_PBSIG, K_KNB, bond_constants, bond_strain_energy, particle_csr, pb_ductility
from .bundles import BondState, Bonds, Clumps, Contacts, Particles, ThreadLists, Walls
from .contacts import (WALL_CIRCLE, WALL_PLANE, contact_strain_energy, find_pairs, wall_candidates_nb,
                       wall_strain_energy)
from .errors import DemInstabilityError
from .integrate import advance, critical_timestep, kinetic_energy, max_shift2, place_clump_members, state_scan
from .owned import bond_runs, clump_lists, pair_lists, thread_ranges
from .stability import spectral_timestep

DEFAULT_ALPHA = 0.7       # local damping (PC2004 use 0.7)
DEFAULT_SAFETY = 0.8      # dt = safety * dt_crit (PFC's per-particle estimate)
SPECTRAL_SAFETY = 0.7     # dt = safety * 2 / omega_max (velocity-Verlet's limit, dem.stability)
TIMESTEP_RULES = ("pfc", "spectral")
DEFAULT_TIMESTEP = "spectral"   # docs/model-dem.md, Timestep: 1.3-1.4 x fewer steps than "pfc", peaks within 0.3 %
SKIN_FACTOR = 0.2         # Verlet skin, fraction of the mean radius


def threads_for(n_particles: int) -> int:
    """Threads for a run: ``DTRS_DEM_THREADS`` if set, else 1.

    Measured on the shared 2-core machine (bench/dem_kernels.py): one thread 28.8 M bond-steps/s at
    18k discs, two threads 1.5 M while another process held a core (each parallel region waits for
    the descheduled thread). Ask for 2 only on an otherwise idle machine, and in the environment
    before dem is imported: the OpenMP wait policy follows it (dem/__init__.py; the coarse segment
    bend 44.1 s on one thread, 31.1 s on two spinning, 97.5 s on two sleeping)."""
    env = os.environ.get("DTRS_DEM_THREADS")
    if env:
        try:
            k = int(env)
        except ValueError:
            raise ValueError(f"DTRS_DEM_THREADS = {env!r}: allowed a positive integer") from None
        if k < 1:
            raise ValueError(f"DTRS_DEM_THREADS = {env!r}: allowed a positive integer")
        return min(k, numba.config.NUMBA_NUM_THREADS)
    return 1


class Simulation:
    def __init__(self, model, table: np.ndarray, densities: tuple[float, float], alpha: float = DEFAULT_ALPHA,
                 safety: float | None = None, dt: float | None = None, escape: float = 0.5,
                 timestep: str | None = None, inertia_scale: float = 1.0):
        if timestep is None:
            timestep = DEFAULT_TIMESTEP
        if timestep not in TIMESTEP_RULES:
            raise ValueError(f"timestep = {timestep!r}: allowed {list(TIMESTEP_RULES)}")
        if safety is None:
            safety = DEFAULT_SAFETY if timestep == "pfc" else SPECTRAL_SAFETY
        if not (0.0 < safety <= 1.0):
            raise ValueError(f"timestep safety = {safety!r}: allowed 0 < safety <= 1")
        if not (0.0 <= alpha < 1.0):
            raise ValueError(f"local damping alpha = {alpha!r}: allowed 0 <= alpha < 1")
        if not (isinstance(inertia_scale, (int, float)) and math.isfinite(inertia_scale) and inertia_scale >= 1.0):
            raise ValueError(f"inertia_scale = {inertia_scale!r}: allowed a number >= 1 (1: the discs' own 0.5 m r^2)")
        self.model = model
        self.table = np.ascontiguousarray(table, dtype=np.float64)
        self.alpha = float(alpha)
        n = len(model.r)
        self.n = n
        self.x = model.x.copy()
        self.x0 = model.x.copy()
        self.r = model.r.copy()
        self.pfam = model.pfam.astype(np.int64)
        self.body = model.body.astype(np.int64)
        rho = np.where(self.pfam == 1, densities[1], densities[0])
        self.m = rho * math.pi * self.r**2
        # rotational density scaling: the discs' polar moments times inertia_scale (mass untouched). The
        # stiffest modes of the packing are the discs' rotations, so it raises the stable timestep (x1.44 /
        # x1.25 at 3 on the coarse bar / segment), but it moved the bend's brittle peak +4.1 % / -1.5 %
        # (docs/model-dem.md, Loading rate): for elastic tests, off (1) by default
        self.inertia_scale = float(inertia_scale)
        self.mom_i = self.inertia_scale * 0.5 * self.m * self.r**2
        self.v = np.zeros((n, 2))
        self.th = np.zeros(n)
        self.w = np.zeros(n)
        self.f = np.zeros((n, 2))
        self.tq = np.zeros(n)
        self.active = (self.body < 0).astype(np.uint8)
        # bonds
        nb = len(model.bi)
        self.bi, self.bj, self.bfam, self.bd0 = model.bi, model.bj, model.bfam, model.bd0
        self.pb_ok = np.ones(nb, np.uint8)
        cb_strength = self.table[self.bfam, C_CBSIG]
        self.cb_ok = (cb_strength > 0).astype(np.uint8)
        self.pb_fs = np.zeros(nb)
        self.pb_m = np.zeros(nb)
        # damage history of a softening parallel bond: the largest failure index it has reached (dem.bonds.bond_law)
        self.pb_kap = np.zeros(nb)
        self.c_fs = np.zeros(nb)
        # one output row per bond (F_x, F_y on bj, torque on bi, torque on bj): the step writes and
        # the gather reads one 32-byte row, not two arrays; bforce / btorque are views of it
        self.bft = np.zeros((nb, 4))
        self.bforce = self.bft[:, 0:2]
        self.btorque = self.bft[:, 2:4]
        # what the step reads per bond, fixed for the run: d0 and the stiffnesses (dem.bonds.bond_constants),
        # narrow index copies (32-bit indices, 8-bit families: less memory traffic per bond), unsigned:
        # numba wraps a signed index round (i < 0 -> i + n) at every access, an unsigned one it does not
        # (the one-thread bond pass 141-148 -> 127 us on the coarse segment)
        self.bk = bond_constants(self.r, self.pfam, self.bi, self.bj, self.bfam, self.bd0, self.table)
        self._bi32 = self.bi.astype(np.uint32)
        self._bj32 = self.bj.astype(np.uint32)
        self._bfam8 = self.bfam.astype(np.uint8)
        # the softening bonds whose law would snap back (mu_f <= 1: longer than 2 E_pb G_f / sigma_c^2), which
        # therefore break at their peak (dem.bonds.bond_law); reported by the virtual tests
        gf = self.table[self.bfam, C_PBGF]
        soft = gf > 0.0
        self.n_softening_bonds = int(soft.sum())
        muf = pb_ductility.py_func(gf, self.bk[:, K_KNB], self.table[self.bfam, C_PBSIG])
        self.n_snapback_bonds = int((soft & (muf <= 1.0)).sum())
        self.brk_step = -np.ones(nb, np.int64)
        self.brk_mode = np.zeros(nb, np.int64)
        self.brk_xy = np.zeros((nb, 2))
        self.released = np.zeros(nb)
        # each particle's bonds in increasing bond order (the reference step's gather, find_pairs)
        self.bptr, self.bpair, self.bside = particle_csr(n, self.bi, self.bj)
        # clumps
        nc = len(model.clump_grain)
        self.cx = model.clump_x.copy()
        self.cv = np.zeros((nc, 2))
        self.cth = np.zeros(nc)
        self.cw = np.zeros(nc)
        self.c_m = model.clump_area * densities[1]
        self.c_i = self.c_m * model.clump_polar
        self.c_inv_m = np.where(self.c_m > 0, 1.0 / np.maximum(self.c_m, 1e-300), 0.0)
        self.c_inv_i = np.where(self.c_i > 0, 1.0 / np.maximum(self.c_i, 1e-300), 0.0)
        members = np.nonzero(self.body >= 0)[0]
        order = np.argsort(self.body[members], kind="stable")
        self.cmem = members[order].astype(np.int64)
        counts = np.bincount(self.body[self.cmem], minlength=nc) if nc else np.zeros(0, np.int64)
        self.cptr_c = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        self.crel = self.x[self.cmem] - self.cx[self.body[self.cmem]] if nc else np.zeros((0, 2))
        self.inv_m = np.where(self.active == 1, 1.0 / self.m, 0.0)
        self.inv_i = np.where(self.active == 1, 1.0 / self.mom_i, 0.0)
        # walls
        self.wtype = np.zeros(0, np.int64)
        self.wgeo = np.zeros((0, 4))
        self.wvel = np.zeros((0, 2))
        self.wkn = np.zeros(0)
        self.wforce = np.zeros((0, 2))
        self.wall_names: list[str] = []
        # contacts
        self.skin = SKIN_FACTOR * model.mean_radius
        self.ci = np.zeros(0, np.int64)
        self.cj = np.zeros(0, np.int64)
        self.cfs = np.zeros(0)
        self.cptr_i = np.zeros(n + 1, np.int64)
        self.x_ref = self.x.copy()
        # the contact and wall lists (the spectral timestep counts the contacts' springs; _rebuild does not read dt)
        self._rebuild(margin=self.skin)
        # time
        self.timestep_rule = timestep
        self.dt_pfc = float(critical_timestep(self.r, self.pfam, self.m, self.mom_i, self.body, self.c_m, self.c_i,
                                              self.bi, self.bj, self.bfam, self.table))
        self.spectral = None
        if timestep == "pfc":
            self.dt_crit = self.dt_pfc
            rule = "PFC's min sqrt(m/k_t), sqrt(I/k_r) over particles"
        else:
            self.spectral = spectral_timestep(self.x, self.r, self.m, self.mom_i, self.body, self.cx, self.c_m,
                                              self.c_i, self.bi, self.bj, self.bfam, self.table, self.ci, self.cj,
                                              self.pfam, wall_kn=2.0 * self.table[0, C_EC])
            self.dt_crit = float(self.spectral["dt_limit_s"])
            rule = "velocity-Verlet's 2 / omega_max of the bonded packing, walls and contacts"
        if dt is None:
            dt = safety * self.dt_crit
        elif dt > self.dt_crit:
            raise DemInstabilityError(
                f"timestep dt = {dt:.3e} s is above the stable one {self.dt_crit:.3e} s "
                f"({rule}); allowed dt <= dt_crit")
        self.dt = float(dt)
        self.step = 0
        self.acc = np.zeros(2)      # [damping work, wall work]  J per m
        self.escape = escape
        lo = self.x.min(axis=0)
        hi = self.x.max(axis=0)
        size = float(max(hi - lo))
        self.box_lo = lo - escape * size
        self.box_hi = hi + escape * size
        self.fixed_mask = np.zeros(n, bool)
        self.threads = threads_for(n)

    # --------------------------------------------------------------- setup
    def add_circle_wall(self, name, centre, radius, velocity=(0.0, 0.0), kn=None):
        return self._add_wall(name, WALL_CIRCLE, (centre[0], centre[1], radius, 0.0), velocity, kn)

    def add_plane_wall(self, name, point, normal, velocity=(0.0, 0.0), kn=None):
        nrm = np.asarray(normal, float) / np.linalg.norm(normal)
        return self._add_wall(name, WALL_PLANE, (point[0], point[1], nrm[0], nrm[1]), velocity, kn)

    def _add_wall(self, name, wtype, geo, velocity, kn):
        if kn is None:
            kn = 2.0 * self.table[0, C_EC]        # rigid wall on a disc: twice a disc-disc contact, N/m
        elif self.timestep_rule == "spectral" and kn > 2.0 * self.table[0, C_EC]:
            raise ValueError(f"wall {name!r}: kn = {kn:.4g} N/m is stiffer than the 2 E_c = "
                             f"{2.0 * self.table[0, C_EC]:.4g} "
                             f"N/m the spectral timestep assumed; allowed kn <= that (or timestep='pfc')")
        self.wall_names.append(name)
        self.wtype = np.append(self.wtype, wtype).astype(np.int64)
        self.wgeo = np.vstack((self.wgeo, np.asarray(geo, float)))
        self.wvel = np.vstack((self.wvel, np.asarray(velocity, float)))
        self.wkn = np.append(self.wkn, float(kn))
        self.wforce = np.zeros((len(self.wtype), 2))
        self._rebuild(margin=self.skin)
        return len(self.wtype) - 1

    def set_wall_velocity(self, k, velocity):
        self.wvel[k] = velocity

    def fix_particles(self, mask):
        """Hold these particles still (zero velocity, no integration)."""
        self.fixed_mask |= np.asarray(mask, bool)
        self.active[self.fixed_mask] = 0
        self.v[self.fixed_mask] = 0.0
        self.w[self.fixed_mask] = 0.0

    # --------------------------------------------------------------- stepping
    #: keep the contact list across chunks while it is valid (see :meth:`_list_valid`); False rebuilds
    #: it at every chunk, as the reference step does (tests/dem/test_kernels_equivalence.py)
    list_reuse = True

    def _list_valid(self) -> bool:
        """Whether the contact list still holds every pair that can touch: it was built with every
        pair closer than the skin, so it does while no particle has moved half the skin since
        (the Verlet-list criterion ``advance`` stops a chunk on). A list kept holds pairs that a
        new one would drop: they have moved apart, so their rows are zero and their shear force is
        reset, and the particles' force sums are the same (up to the sign of a zero)."""
        if not (self.list_reuse and getattr(self, "_list_built", False)):
            return False
        return bool(max_shift2(self.x, self.x_ref) < (0.5 * self.skin) ** 2)

    def _rebuild_walls(self, margin):
        self.wptr, self.widx = wall_candidates_nb(self.x, self.r, self.wtype, self.wgeo, float(margin))
        if self._wall_only:
            self._apply_wall_masks()

    def _rebuild(self, margin):
        self._list_built = True
        old_ptr, old_j, old_fs = self.cptr_i, self.cj, self.cfs
        self.ci, self.cj, self.cfs, self.cptr_i = find_pairs(self.x, self.r, self.skin, self.body, self.bptr,
                                                             self.bpair, self.bi, self.bj, old_ptr, old_j, old_fs,
                                                             getattr(self, "threads", 1) > 1)
        self._rebuild_walls(margin)
        self.x_ref = self.x.copy()

    def restrict_wall(self, k: int, particles) -> None:
        """Let wall ``k`` touch only ``particles`` (indices), from now on: its candidate list is cut to them
        at every rebuild. (The grit-shear tool is a half-plane that must press on the blade's discs only.)"""
        if not 0 <= k < len(self.wtype):
            raise ValueError(f"wall index k = {k!r}: allowed 0 .. {len(self.wtype) - 1}")
        mask = np.zeros(self.n, bool)
        mask[np.asarray(particles, np.int64)] = True
        self._wall_only = {**self._wall_only, k: mask}
        self._rebuild(margin=self.skin)

    def _apply_wall_masks(self):
        keep = np.ones(len(self.widx), bool)
        for k, mask in self._wall_only.items():
            seg = slice(self.wptr[k], self.wptr[k + 1])
            keep[seg] = mask[self.widx[seg]]
        counts = [int(keep[self.wptr[k]:self.wptr[k + 1]].sum()) for k in range(len(self.wtype))]
        self.widx = self.widx[keep].astype(np.int64)
        self.wptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)

    def _thread_lists(self) -> ThreadLists:
        """The owned ranges and the threads' bond and contact lists of the multi-thread step (dem.owned),
        for ``self.threads`` (dem.bundles.ThreadLists).
        The bond lists are kept (bonds are never removed, broken ones stay in place); the contact
        lists follow the contact list (rebuilt with it)."""
        nthr = self.threads
        if nthr <= 1:
            # one thread takes the one-thread step (dem.integrate.advance), not these lists
            z = np.zeros(0, np.int64)
            zu, zi, z8 = np.zeros(1, np.uint64), np.zeros(0, np.uint32), np.zeros(0, np.uint8)
            two = np.zeros(2, np.int64)
            return ThreadLists(np.array([0, self.n], np.int64), zu, zi, z8, z, zu, zi, z8, z, z, two, two, z, two, z,
                               z, np.zeros(0, np.bool_))
        if getattr(self, "_tl_threads", None) != nthr:
            self._tl_threads = nthr
            self._tp = thread_ranges(self.n, self.bi, self.bj, nthr)
            self._bl = pair_lists(self.n, self.bi, self.bj, self._tp)
            self._kc = clump_lists(self._tp, self.cptr_c, self.cmem)
            self._sg = bond_runs(*self._bl[:3])
            self._cl_of = None
        if self._cl_of is not self.ci:
            self._cl_of = self.ci
            self._cl = pair_lists(self.n, self.ci, self.cj, self._tp)
            self._pends = np.union1d(self._bl[4], self._cl[4]).astype(np.int64)
            self._pe_ptr = np.searchsorted(self._pends, self._tp).astype(np.int64)
        bl, cl = self._bl, self._cl
        return ThreadLists(self._tp, *bl[:4], *cl[:4], self._pends, self._pe_ptr, *self._kc, *self._sg)

    def bundles(self) -> tuple:
        """The step's bundles of this state (dem.bundles): (Particles, Bonds, BondState, Contacts, Walls, Clumps),
        views of the arrays, not copies. Built anew before each chunk: the contact list and the wall candidates
        are new arrays after a rebuild."""
        return (Particles(self.x, self.v, self.th, self.w, self.r, self.inv_m, self.inv_i, self.active, self.pfam,
                          self.f, self.tq, self.x_ref),
                Bonds(self._bi32, self._bj32, self._bfam8, self.bk.reshape(-1), self.bft),
                BondState(self.pb_ok, self.cb_ok, self.pb_fs, self.pb_m, self.pb_kap, self.c_fs, self.brk_step,
                          self.brk_mode, self.brk_xy, self.released),
                Contacts(self.ci, self.cj, self.cfs),
                Walls(self.wtype, self.wgeo, self.wvel, self.wkn, self.wptr, self.widx, self.wforce, self.wsum),
                self._clumps())

    def _clumps(self) -> Clumps:
        return Clumps(self.cx, self.cv, self.cth, self.cw, self.c_inv_m, self.c_inv_i, self.cptr_c, self.cmem,
                      self.crel)

    def run_steps(self, nsteps: int, chunk: int = 200):
        """Advance nsteps steps (contact lists rebuilt at least every ``chunk`` steps)."""
        before = numba.get_num_threads()
        # more owned ranges than numba threads (a test of dem.owned) run on the threads there are
        numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        # no cyclic garbage collection between chunks: the loop makes next to no garbage, and a
        # full collection over the heap of numba, scipy and the model (every few hundred chunks)
        # ran on the main thread while the other one spun at the next step's region
        # (a measurable share of the coarse two-thread step under perf, bench/dem_perf.py)
        gc_was = gc.isenabled()
        gc.disable()
        try:
            self._run_steps(nsteps, chunk)
        finally:
            numba.set_num_threads(before)
            if gc_was:
                gc.enable()

    def _run_steps(self, nsteps, chunk):
        self._last_steps = nsteps
        if self.step == 0 and not self._started:
            self._started = True
            self.initial_energy = self.strain_energy() + self.kinetic_energy()
        done = 0
        self.wsum = np.zeros_like(self.wforce)
        while done < nsteps:
            k = min(chunk, nsteps - done)
            wall_travel = float(np.max(np.abs(self.wvel)) * k * self.dt) if len(self.wvel) else 0.0
            # the walls' candidates every chunk (they move); the contact list when it is no longer valid
            if self._list_valid():
                self._rebuild_walls(margin=self.skin + wall_travel)
            else:
                self._rebuild(margin=self.skin + wall_travel)
            got = advance(k, self.dt, self.alpha, self.step, 0.5 * self.skin, self.threads, *self.bundles(),
                          self._thread_lists(), self.table, self.acc)
            self.step += got
            done += got
            self.check()

    def check(self):
        """Raise DemInstabilityError on non-finite state, energy created, or escaping particles."""
        finite, outside = state_scan(self.x, self.v, self.active, self.box_lo, self.box_hi)
        if not finite:
            raise DemInstabilityError(f"step {self.step}: a position or velocity is not finite (dt = {self.dt:.3e} s)")
        if outside:
            out = np.any((self.x < self.box_lo) | (self.x > self.box_hi), axis=1) & (self.active == 1)
            # Spall is physical: a disc, or a small fragment of discs still bonded to each other, flung
            # off the specimen after breakage is frozen (the whole fragment) and counted. A disc outside
            # the box that is bonded to a large part of the specimen (more than FRAGMENT_MAX of the
            # discs, at least 5) or to a grain clump means the run is unstable. The fragments are the connected
            # components of the intact-bond graph.
            comp, size = self._bonded_components()
            frag = out & (size[comp] <= max(5, int(self.FRAGMENT_MAX * self.n)))
            if self.cmem is not None and len(self.cmem):
                in_clump = np.zeros(self.n, bool)
                in_clump[self.cmem[self.cmem >= 0]] = True
                frag &= ~np.isin(comp, np.unique(comp[in_clump]))
            bad = out & ~frag
            ejected = np.isin(comp, np.unique(comp[frag])) & (self.active == 1)
            self.active[ejected] = 0
            self.v[ejected] = 0.0
            self.w[ejected] = 0.0
            self.inv_m[ejected] = 0.0
            self.inv_i[ejected] = 0.0
            self.ejected += int(ejected.sum())
            if bad.any() or self.ejected > 0.01 * self.n:
                p = int(np.nonzero(bad if bad.any() else out)[0][0])
                raise DemInstabilityError(
                    f"step {self.step}: {int(out.sum())} particle(s) left the specimen's box "
                    f"({int(bad.sum())} bonded to more than {self.FRAGMENT_MAX:.0%} of the specimen or to a grain; "
                    f"{self.ejected} discs of spalled fragments frozen so far, at most 1 % allowed), e.g. #{p} at "
                    f"{self.x[p] * 1e3} mm (box {self.box_lo * 1e3} .. {self.box_hi * 1e3} mm)")
        ke = self.kinetic_energy()
        e_in = self.acc[1] + self.initial_energy
        if ke > 1.05 * max(e_in, 0.0) + 1e-12:
            raise DemInstabilityError(
                f"step {self.step}: kinetic energy {ke:.3e} J/m exceeds the work put in {e_in:.3e} J/m: "
                f"energy is being created, the run is unstable (dt = {self.dt:.3e} s, dt_crit = {self.dt_crit:.3e} s)")

    #: largest fragment (fraction of the discs) that may spall off without the run counting as unstable
    FRAGMENT_MAX = 0.01

    def _bonded_components(self):
        """Connected components of the discs over intact bonds: (component of each disc, component sizes)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        intact = (self.pb_ok == 1) | (self.cb_ok == 1)
        g = coo_matrix((np.ones(int(intact.sum())), (self.bi[intact], self.bj[intact])), shape=(self.n, self.n))
        _, comp = connected_components(g, directed=False)
        return comp, np.bincount(comp)

    initial_energy = 0.0
    _wall_only: dict = {}       # wall index -> particle mask (restrict_wall)
    _last_steps = 0
    wsum = np.zeros((0, 2))
    ejected = 0
    _started = False

    # --------------------------------------------------------------- energies
    def kinetic_energy(self) -> float:
        return float(kinetic_energy(self.v, self.w, self.m, self.mom_i, self.active, self.cv, self.cw, self.c_m,
                                    self.c_i))

    def strain_energy(self) -> float:
        e = bond_strain_energy(self.x, self.r, self.pfam, self.bi, self.bj, self.bfam, self.bd0, self.pb_ok, self.cb_ok,
                               self.pb_fs, self.pb_m, self.pb_kap, self.c_fs, self.table)
        e += contact_strain_energy(self.x, self.r, self.pfam, self.ci, self.cj, self.cfs, self.table)
        e += wall_strain_energy(self.x, self.r, self.wtype, self.wgeo, self.wkn, self.wptr, self.widx)
        return float(e)

    def energies(self) -> dict:
        """Energy bookkeeping (J per m of thickness): strain, kinetic, damped, released by breakage, wall work."""
        return {"strain": self.strain_energy(), "kinetic": self.kinetic_energy(), "damped": float(self.acc[0]),
                "released_by_breakage": float(self.released.sum()), "wall_work": float(self.acc[1])}

    # --------------------------------------------------------------- queries
    def broken(self) -> np.ndarray:
        return np.nonzero(self.brk_step >= 0)[0]

    def wall_force(self, k) -> np.ndarray:
        """Reaction on wall k (N per m), averaged over the steps of the last run_steps call."""
        return self.wsum[k] / max(self._last_steps, 1)

    def place_clumps(self):
        place_clump_members(self._clumps(), self.x, self.v, self.w)
