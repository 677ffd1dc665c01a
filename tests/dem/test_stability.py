"""The spectral stable timestep (dem.stability): its closed form on two discs, and that it is the real limit."""

import numpy as np
import pytest

from dem import params as P
from dem.engine import Simulation
from dem.errors import DemInstabilityError
from dem.model import build_model
from dem.params import TABLE_COLUMNS, unbreakable
from dem.stability import bond_springs, spectral_timestep


def test_two_bonded_discs_closed_form():
    """Two equal bonded discs, r = 0.1 mm, along x. The free modes and their omega^2: axial 2 K_n / m;
    counter-rotation 2 K_r / I; shear with co-rotation (u_By = -u_Ay = a, theta_A = theta_B):
    M = diag(2m, 2I), K = K_s [[4, -4r], [-4r, 4r^2]], nonzero omega^2 = 2 K_s (1/m + r^2/I) = 6 K_s / m
    for I = m r^2 / 2. The largest is the limit: dt = 2 / omega_max (no walls, no contacts)."""
    r = np.array([1e-4, 1e-4])
    x = np.array([[0.0, 0.0], [2e-4, 0.0]])
    m = 8900 * np.pi * r**2
    mom = 0.5 * m * r**2
    for kn_ks in (1.0, 2.5):                       # shear mode largest at 1, axial at 2.5
        row = [1e10, kn_ks, 0.5, 2e10, kn_ks, 1.0, 1, 1, 0, 0]
        row += [0.0] * (len(TABLE_COLUMNS) - len(row))
        table = np.array([row, row, row], float)
        bi, bj, bf = np.array([0]), np.array([1]), np.array([0])
        Kn, Ks, Kr = (float(k[0]) for k in bond_springs(r, bi, bj, bf, table))
        expect = max(2 * Kn / m[0], 6 * Ks / m[0], 2 * Kr / mom[0])
        out = spectral_timestep(x, r, m, mom, -np.ones(2, np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                                bi, bj, bf, table)
        assert out["omega_max_rad_s"] ** 2 == pytest.approx(expect, rel=1e-6)
        assert 0.999 * 2 / np.sqrt(expect) <= out["dt_limit_s"] <= 2 / np.sqrt(expect)   # rounded down, 4 digits


def _undamped_block(doc, dt_factor):
    """A 2 x 2 mm unbreakable block, damping off, random velocities, at dt_factor x the limit of its springs
    (the wall term left out: no walls)."""
    lvl = unbreakable(doc)["levels"]["coarse"]
    sim = Simulation(build_model(None, "coarse", seed=1, box_mm=(2.0, 2.0)), P.family_table(lvl),
                     (8900.0, 3500.0), alpha=0.0, timestep="spectral")
    sim.dt = dt_factor * 2.0 / sim.spectral["omega_springs_rad_s"]
    rng = np.random.default_rng(0)
    sim.v[:] = rng.normal(0.0, 0.05, sim.v.shape)
    sim.w[:] = rng.normal(0.0, 0.05 / sim.r)
    return sim


def test_spectral_limit_is_the_real_one(start_params):
    """3 % below the computed limit the undamped block runs 6000 steps with its energy held (velocity-Verlet's
    bounded error); 3 % above it the stiffest mode grows and the run stops with an instability error."""
    sim = _undamped_block(start_params, 0.97)
    e0 = sim.kinetic_energy() + sim.strain_energy()
    sim.run_steps(6000)
    assert abs(sim.kinetic_energy() + sim.strain_energy() - e0) < 0.5 * e0
    sim = _undamped_block(start_params, 1.03)
    with pytest.raises(DemInstabilityError):
        sim.run_steps(6000)


def test_spectral_rule_is_above_pfc_and_checked(start_params):
    """The spectral limit (walls and contacts in) is above PFC's per-particle estimate on a packing, an
    explicit dt above it is refused, and a wall stiffer than the one it assumed is refused by name."""
    lvl = start_params["levels"]["coarse"]
    model = build_model(None, "coarse", seed=1, box_mm=(2.0, 2.0))
    sim = Simulation(model, P.family_table(lvl), (8900.0, 3500.0), timestep="spectral")
    assert sim.dt_crit > 1.2 * sim.dt_pfc
    assert sim.dt == pytest.approx(0.7 * sim.dt_crit)
    with pytest.raises(DemInstabilityError, match="omega_max"):
        Simulation(model, P.family_table(lvl), (8900.0, 3500.0), timestep="spectral", dt=1.01 * sim.dt_crit)
    with pytest.raises(ValueError, match="kn = .* stiffer"):
        sim.add_plane_wall("platen", (0.0, 0.0), (0.0, 1.0), kn=4.0 * lvl["matrix"]["contact_modulus_pa"])
    with pytest.raises(ValueError, match="timestep = 'cfl'"):
        Simulation(model, P.family_table(lvl), (8900.0, 3500.0), timestep="cfl")


def test_inertia_scale_raises_the_timestep_and_is_checked(start_params):
    """Rotational density scaling: the discs' polar moments x f. The stiffest modes of a bonded packing
    are the discs' rotations (docs/model-dem.md, Timestep), so the spectral limit grows with f, by less than
    sqrt(f) (the translations take over); the mass is untouched. f < 1 is refused."""
    lvl = start_params["levels"]["coarse"]
    model = build_model(None, "coarse", seed=1, box_mm=(2.0, 2.0))
    base = Simulation(model, P.family_table(lvl), (8900.0, 3500.0))
    scaled = Simulation(model, P.family_table(lvl), (8900.0, 3500.0), inertia_scale=3.0)
    assert np.array_equal(scaled.m, base.m)
    assert np.allclose(scaled.mom_i, 3.0 * base.mom_i, rtol=1e-15)
    assert 1.05 < scaled.dt / base.dt < np.sqrt(3.0)
    with pytest.raises(ValueError, match="inertia_scale"):
        Simulation(model, P.family_table(lvl), (8900.0, 3500.0), inertia_scale=0.5)
