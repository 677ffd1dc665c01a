"""The step as it was before the fast path, for the equivalence test and the A/B bench.

:func:`run_steps_reference` is ``Simulation.run_steps`` of that time: it drives
:func:`dem.integrate.advance_reference` with the old array layout (per-pair force buffers, int64
indices, the bond CSR rebuilt from ``bi``/``bj``) on the same :class:`dem.engine.Simulation`.
It decides no run's numbers (the run cache does not hash it); tests/dem/test_kernels_equivalence.py
holds the fast step bit-identical to it.
"""

from __future__ import annotations

import numpy as np

from .bonds import particle_csr
from .bundles import BondState, Contacts, Particles, RefPairs, Walls
from .contacts import find_pairs, wall_candidates
from .integrate import advance_reference


def run_steps_reference(sim, nsteps: int, chunk: int = 200) -> None:
    """Advance ``sim`` by ``nsteps`` with the reference step, in chunks with a contact-list rebuild
    and the instability check after each, as the engine did."""
    if sim.step == 0 and not sim._started:
        sim._started = True
        sim.initial_energy = sim.strain_energy() + sim.kinetic_energy()
    bptr, bpair, bside = particle_csr(sim.n, sim.bi, sim.bj)
    bforce = np.zeros((len(sim.bi), 2))
    btorque = np.zeros((len(sim.bi), 2))
    done = 0
    sim.wsum = np.zeros_like(sim.wforce)
    sim._last_steps = nsteps
    while done < nsteps:
        k = min(chunk, nsteps - done)
        wall_travel = float(np.max(np.abs(sim.wvel)) * k * sim.dt) if len(sim.wvel) else 0.0
        sim.ci, sim.cj, sim.cfs, sim.cptr_i = find_pairs(sim.x, sim.r, sim.skin, sim.body, bptr, bpair, sim.bi, sim.bj,
                                                         sim.cptr_i, sim.cj, sim.cfs)
        cptr, cpair, cside = particle_csr(sim.n, sim.ci, sim.cj)
        cforce = np.zeros((len(sim.ci), 2))
        ctorque = np.zeros((len(sim.ci), 2))
        sim.wptr, sim.widx = wall_candidates(sim.x, sim.r, sim.wtype, sim.wgeo, sim.skin + wall_travel)
        sim.x_ref = sim.x.copy()
        p = Particles(sim.x, sim.v, sim.th, sim.w, sim.r, sim.inv_m, sim.inv_i, sim.active, sim.pfam, sim.f, sim.tq,
                      sim.x_ref)
        st = BondState(sim.pb_ok, sim.cb_ok, sim.pb_fs, sim.pb_m, sim.pb_kap, sim.c_fs, sim.brk_step, sim.brk_mode,
                       sim.brk_xy, sim.released)
        walls = Walls(sim.wtype, sim.wgeo, sim.wvel, sim.wkn, sim.wptr, sim.widx, sim.wforce, sim.wsum)
        ref = RefPairs(sim.bi, sim.bj, sim.bfam, sim.bd0, bforce, btorque, bptr, bpair, bside, cforce, ctorque, cptr,
                       cpair, cside)
        con = Contacts(sim.ci, sim.cj, sim.cfs)
        got = advance_reference(k, sim.dt, sim.alpha, sim.step, 0.5 * sim.skin, p, st, con, walls, sim._clumps(), ref,
                                sim.table, sim.acc)
        sim.step += got
        done += got
        sim.check()
    # the bonds' rows of the last step, where the engine keeps them (Simulation.bft)
    sim.bft[:, 0:2] = bforce
    sim.bft[:, 2:4] = btorque
