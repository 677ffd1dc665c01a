"""The fast step (dem.integrate.advance) against the reference step (advance_reference).

The fast path only precomputes what does not change during a run, narrows index types,
packs outputs and fuses the two gathers; it keeps every floating-point operation and every
summation order. So the state after a run with breaking bonds, contacts, moving walls and
rigid clumps must be *bit-identical* to the reference, on one thread and on the parallel
twins (which only change the order of the damping-work sum, a diagnostic)."""

import numba
import numpy as np
import pytest

from cases import get_layout
from dem import params as P
from dem.reference import run_steps_reference
from dem.virtual.common import make_simulation

STATE = ("x", "v", "th", "w", "f", "tq", "pb_fs", "pb_m", "pb_kap", "c_fs", "pb_ok", "cb_ok", "brk_step", "brk_mode", "brk_xy",
         "released", "cfs", "ci", "cj", "wforce", "wgeo", "cx", "cv", "cth", "cw", "bft")


def _violent(seed=3, params="starting"):
    """A coarse 50 % segment (clumps), pins driven fast and random velocities: bonds break,
    contacts form, the Verlet list is rebuilt early. ``params``: "starting" (strong contact
    bonds: each bond's contact is a bonded spring) or "shipped" (no contact bonds, as every
    calibrated file: each bond's contact is compression-only with Coulomb slip) or "softening" (the
    shipped file with a fracture energy on the matrix bonds: they soften before they break) or "plateau" (the same
    energy spent at constant stress, then a break)."""
    doc = P.starting_params() if params == "starting" else P.load()[0]
    if params in ("softening", "plateau"):
        # mu_f = 2 G_f k_n / sigma_c^2 about 4 for a coarse bond: a long softening branch (dem.bonds.bond_law)
        doc["levels"]["coarse"]["matrix"]["pb_fracture_energy_j_m2"] = 1e5
    if params == "plateau":
        # ... spent on a plateau at the strength, then a break (docs/model-dem.md)
        doc["levels"]["coarse"]["matrix"]["pb_plateau_fraction"] = 1.0
    sim = make_simulation(get_layout("verify-30-40-c50"), doc["levels"]["coarse"], "coarse", 0)
    spec = get_layout("verify-30-40-c50").specimen
    pins = spec.pin_centres_mm()
    rp = spec.pin_radius_mm * 1e-3
    sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3 + [0.0, -0.02e-3], rp, (0.0, -20.0))
    sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, rp)
    sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, rp)
    rng = np.random.default_rng(seed)
    free = sim.active == 1
    sim.v[free] = rng.normal(0.0, 3.0, (int(free.sum()), 2))
    sim.w[free] = rng.normal(0.0, 3.0 / sim.r[free])
    sim.cv[:] = rng.normal(0.0, 1.0, sim.cv.shape)
    sim.place_clumps()
    return sim


def _run_reference(sim, nsteps, chunk=100):
    """Simulation._run_steps as it was, driving advance_reference with the old array layout."""
    run_steps_reference(sim, nsteps, chunk)


@pytest.mark.parametrize("params", ["starting", "shipped", "softening", "plateau"])
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_fast_step_bit_identical_to_reference(threads, params):
    """threads = 3: three owned particle ranges (dem.owned), run on the numba threads there are."""
    if threads == 2 and numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    ref = _violent(params=params)
    fast = _violent(params=params)
    fast.threads = threads
    fast.list_reuse = False                       # the reference rebuilds the contact list every chunk
    nsteps = 1500
    before = numba.get_num_threads()
    numba.set_num_threads(1)                      # the reference on one thread: its damping sum in order
    try:
        _run_reference(ref, nsteps)
    finally:
        numba.set_num_threads(before)
    fast.run_steps(nsteps, chunk=100)
    assert ref.step == fast.step
    assert len(ref.broken()) > 0 and len(ref.ci) > 0 and len(ref.cx) > 0     # the test saw all the physics
    if params in ("softening", "plateau"):
        # ... and bonds on their softening branch (damaged, not broken)
        assert np.any((ref.pb_kap > 1.0) & (ref.pb_ok == 1))
    if threads > 1:
        # ... and the owned step's crossing bonds and contacts (read from the copies on two threads)
        part = fast._thread_lists()
        assert len(part[4]) > 0 and len(part[8]) > 0
    for name in STATE:
        a, b = getattr(ref, name), getattr(fast, name)
        assert a.shape == b.shape, name
        assert np.array_equal(a, b), f"{name} differs: max |diff| {np.max(np.abs(a - b))}"
    assert np.array_equal(ref.wsum, fast.wsum)
    assert ref.acc[1] == fast.acc[1]                                     # wall work
    # damping work: a sum over particles and steps that the fast step takes in another order (on two
    # threads per thread; the vectorised kick per part with four running sums), so equal to rounding
    assert fast.acc[0] == pytest.approx(ref.acc[0], rel=1e-12)


def test_thread_lists_cover_every_pair_once():
    """dem.owned.pair_lists: every pair is written by exactly one thread and added into each of its
    ends by the thread owning that end, in increasing pair order per thread; crossing pairs are the
    ones whose ends two threads own."""
    from dem.owned import ADD_I, ADD_J, CROSSING, WRITE, pair_lists, thread_ranges
    sim = _violent()
    for nthr in (1, 2, 3, 5):
        tp = thread_ranges(sim.n, sim.bi, sim.bj, nthr)
        assert tp[0] == 0 and tp[-1] == sim.n and np.all(np.diff(tp) > 0)
        owner = np.repeat(np.arange(nthr), np.diff(tp))
        for pi, pj in ((sim.bi, sim.bj), (sim.ci, sim.cj)):
            ptr, idx, flag, cross, ends = pair_lists(sim.n, pi, pj, tp)
            writes = np.zeros(len(pi), int)
            add_i = np.zeros(len(pi), int)
            add_j = np.zeros(len(pi), int)
            for t in range(nthr):
                e = slice(ptr[t], ptr[t + 1])
                assert np.all(np.diff(idx[e]) > 0)
                k, fl = idx[e], flag[e]
                np.add.at(writes, k[(fl & WRITE) > 0], 1)
                np.add.at(add_i, k[(fl & ADD_I) > 0], 1)
                np.add.at(add_j, k[(fl & ADD_J) > 0], 1)
                assert np.all(owner[pi[k[(fl & ADD_I) > 0]]] == t) and np.all(owner[pj[k[(fl & ADD_J) > 0]]] == t)
                assert np.array_equal((fl & CROSSING) > 0, owner[pi[k]] != owner[pj[k]])
            assert np.all(writes == 1) and np.all(add_i == 1) and np.all(add_j == 1)
            assert np.array_equal(cross, np.nonzero(owner[pi] != owner[pj])[0])
            assert set(ends) == set(pi[cross]) | set(pj[cross])
    with pytest.raises(ValueError, match="nthreads"):
        thread_ranges(sim.n, sim.bi, sim.bj, 0)


@pytest.mark.parametrize("min_run", [1, 64, 10**9])
def test_bond_runs_cut_each_thread_list_in_order(min_run):
    """dem.owned.bond_runs: each thread's segments tile its entries in order; a run is at least
    min_run inner bonds with consecutive indices (what the one-thread pass may take on a slice)."""
    from dem.owned import ADD_I, ADD_J, WRITE, bond_runs, pair_lists, thread_ranges
    sim = _violent()
    for nthr in (1, 2, 3):
        ptr, idx, flag, _, _ = pair_lists(sim.n, sim.bi, sim.bj, thread_ranges(sim.n, sim.bi, sim.bj, nthr))
        sptr, lo, hi, run = bond_runs(ptr, idx, flag, min_run)
        assert len(sptr) == nthr + 1
        for t in range(nthr):
            segs = range(sptr[t], sptr[t + 1])
            edges = [ptr[t]] + [hi[k] for k in segs]
            assert [lo[k] for k in segs] == edges[:-1] and edges[-1] == ptr[t + 1]
            for k in segs:
                if run[k]:
                    e = slice(lo[k], hi[k])
                    assert hi[k] - lo[k] >= min_run and np.all(flag[e] == ADD_I | ADD_J | WRITE)
                    assert np.all(np.diff(idx[e].astype(np.int64)) == 1)
        if min_run > len(sim.bi):
            assert not run.any()


def test_fast_step_repeats_bit_identically():
    a = _violent()
    b = _violent()
    a.run_steps(600)
    b.run_steps(600)
    for name in STATE:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name



@pytest.mark.parametrize("params", ["starting", "shipped"])
def test_keeping_a_valid_contact_list_changes_no_particle(params):
    """The engine keeps the contact list across chunks while no particle has moved half the skin
    (Simulation.list_reuse): every particle, bond and wall state is the same as with a rebuild at
    every chunk, bit for bit; only the list itself (pairs that moved apart, kept) differs. On a
    quieter run than the violent one, so that lists are kept at all."""
    runs = []
    for reuse in (True, False):
        sim = _violent(params=params)
        sim.v[:] *= 1e-3
        sim.w[:] *= 1e-3
        sim.cv[:] *= 1e-3
        sim.wvel[:] *= 0.05
        sim.list_reuse = reuse
        builds = []
        rebuild = sim._rebuild
        sim._rebuild = lambda margin, _r=rebuild: (builds.append(sim.step), _r(margin))
        sim.run_steps(3000, chunk=100)
        runs.append((sim, len(builds)))
    (kept, n_kept), (fresh, n_fresh) = runs
    assert n_fresh >= 30 and n_kept < n_fresh / 2, (n_kept, n_fresh)      # 30 chunks (and early stops)
    for name in STATE:
        if name in ("ci", "cj", "cfs"):
            continue
        assert np.array_equal(getattr(kept, name), getattr(fresh, name)), name
    assert kept.acc[1] == fresh.acc[1]                                   # wall work
    # damping work: the chunks end at other steps (early stops), so its sum runs in another order
    assert kept.acc[0] == pytest.approx(fresh.acc[0], rel=1e-12)
    # the touching pairs and their shear forces are the same
    def touching(sim):
        d = np.hypot(*(sim.x[sim.cj] - sim.x[sim.ci]).T)
        on = d < sim.r[sim.ci] + sim.r[sim.cj]
        return {(int(i), int(j)): fs for i, j, fs in zip(sim.ci[on], sim.cj[on], sim.cfs[on])}
    assert touching(kept) == touching(fresh) and len(touching(fresh)) > 0
