"""Packing reproducibility and quality; cell-list detection against brute force."""

import numpy as np
import pytest

from cases import get_layout
from dem.bonds import particle_csr
from dem.contacts import find_pairs
from dem.model import build_model
from dem.packing import pack_box


def test_packing_reproducible_by_seed_and_seed_matters():
    a = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=4)
    b = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=4)
    c = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=5)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.r, b.r)
    assert not np.array_equal(a.x, c.x)


def test_packing_steps_down_only_when_the_sweeps_run_out():
    """A box that needs more Gauss-Seidel sweeps than allowed is packed looser (the solid fraction steps
    down by 0.01), which is why the fine level allows more sweeps (dem.packing.RESOLUTIONS): measured, the
    6 x 6 mm coarse box converges at 0.82 in 7,503 sweeps (910 discs) and steps down with 2,000; the
    coarse bar's seed 1 needs 22,518 (the most measured, dem/packing.py), which every level allows."""
    from dem.packing import RESOLUTIONS
    full = pack_box(6e-3, 6e-3, 1e-4, 1.66, seed=0)
    short = pack_box(6e-3, 6e-3, 1e-4, 1.66, seed=0, max_iter=2000)
    assert len(full.r) == 910 and full.iterations == 7503
    assert len(short.r) < len(full.r)
    assert all(level["max_sweeps"] > 22518 for level in RESOLUTIONS.values())


def test_packing_quality_coarse_bar():
    """Overlaps below 1 % of r_min, discs inside the box, porosity 0.17-0.20, coordination 3.5-4.5
    (measured for the coarse 30 x 6 mm bar, seed 0: porosity 0.181, coordination 3.97)."""
    m = build_model(get_layout("matrix"), "coarse", seed=0)
    st = m.stats
    assert 0.17 < st["porosity"] < 0.20
    assert 3.5 < st["coordination"] < 4.5
    assert np.all(m.x - m.r[:, None] >= -1e-2 * m.r.min()[None])
    d = np.hypot(*(m.x[m.bj] - m.x[m.bi]).T)
    assert np.all(m.r[m.bi] + m.r[m.bj] - d < 1.01e-2 * m.r.min())


def test_grains_become_clumps_and_boundary_bonds():
    lay = get_layout("conc-50")
    m = build_model(lay, "coarse", seed=0)
    assert m.stats["grains_without_discs"] == 0
    assert len(m.clump_grain) == len(lay.grains)
    # no bond inside one clump; grain/matrix bonds are boundary (family 2)
    assert not np.any((m.body[m.bi] >= 0) & (m.body[m.bi] == m.body[m.bj]))
    gm = (m.grain[m.bi] >= 0) != (m.grain[m.bj] >= 0)
    assert np.all(m.bfam[gm] == 2)
    assert np.all(m.bfam[(m.grain[m.bi] < 0) & (m.grain[m.bj] < 0)] == 0)


def test_cell_list_finds_every_unbonded_pair():
    rng = np.random.default_rng(2)
    n = 400
    x = rng.uniform(0, 2e-3, (n, 2))
    r = rng.uniform(4e-5, 7e-5, n)
    skin = 1e-5
    bi = np.array([0, 5], np.int64)
    bj = np.array([1, 9], np.int64)
    bptr, bpair, _ = particle_csr(n, bi, bj)
    ci, cj, cfs, ptr = find_pairs(x, r, skin, -np.ones(n, np.int64), bptr, bpair, bi, bj,
                                  np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0))
    found = set(zip(ci.tolist(), cj.tolist()))
    brute = set()
    for i in range(n):
        for j in range(i + 1, n):
            if np.hypot(*(x[j] - x[i])) < r[i] + r[j] + skin and (i, j) not in {(0, 1), (5, 9)}:
                brute.add((i, j))
    assert found == brute
    # shear forces carried over on rebuild
    cfs[:] = np.arange(len(cfs))
    ci2, cj2, cfs2, _ = find_pairs(x, r, skin, -np.ones(n, np.int64), bptr, bpair, bi, bj, ptr, cj, cfs)
    assert np.array_equal(cfs2, cfs)
    # the parallel sweeps (par=True, the engine's on two threads) give the same list, in the same order
    ci3, cj3, cfs3, ptr3 = find_pairs(x, r, skin, -np.ones(n, np.int64), bptr, bpair, bi, bj, ptr, cj, cfs, True)
    assert np.array_equal(ci3, ci2) and np.array_equal(cj3, cj2) and np.array_equal(cfs3, cfs2)
    assert np.array_equal(ptr3, ptr)


def test_restrict_wall_keeps_a_wall_on_the_chosen_discs_only(start_params):
    """A platen pressed into a block, restricted to the discs of the block's left half: after the
    press, every disc with a wall force is in that half, and the unrestricted platen touches both halves."""
    import numpy as np
    from dem import params as P
    from dem.engine import Simulation
    from dem.model import build_model
    lvl = start_params["levels"]["coarse"]
    res = {}
    for restrict in (False, True):
        sim = Simulation(build_model(None, "coarse", seed=1, box_mm=(2.0, 1.0)), P.family_table(lvl),
                         (8900.0, 3500.0))
        top = float((sim.x[:, 1] + sim.r).max())
        k = sim.add_plane_wall("platen", (0.0, top), (0.0, -1.0), velocity=(0.0, -0.5))
        left = np.nonzero(sim.x[:, 0] < 1e-3)[0]
        if restrict:
            sim.restrict_wall(k, left)
        sim.run_steps(600)
        seg = sim.widx[sim.wptr[k]:sim.wptr[k + 1]]
        g = sim.wgeo[k]
        gap = (sim.x[seg, 0] - g[0]) * g[2] + (sim.x[seg, 1] - g[1]) * g[3] - sim.r[seg]
        res[restrict] = seg[gap < 0]
    assert len(res[False]) and np.any(sim.x[res[False], 0] >= 1e-3)
    assert len(res[True]) and np.all(sim.x[res[True], 0] < 1e-3)
    with pytest.raises(ValueError, match="wall index k = 5"):
        sim.restrict_wall(5, left)
