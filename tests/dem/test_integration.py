"""Integrator: energy conservation without damping, stable timestep, instability detection."""

import numpy as np
import pytest

from dem.params import TABLE_COLUMNS, unbreakable
from dem import params as P
from dem.engine import Simulation
from dem.errors import DemInstabilityError
from dem.model import build_model


def _sim(doc, alpha, box=(2.0, 2.0), dt=None, safety=0.8):
    lvl = doc["levels"]["coarse"]
    model = build_model(None, "coarse", seed=1, box_mm=box)
    return Simulation(model, P.family_table(lvl), (8900.0, 3500.0), alpha=alpha, dt=dt, safety=safety,
                      timestep="pfc")


def _energy_error(doc, safety, duration_steps_at_08=2000):
    sim = _sim(doc, alpha=0.0, safety=safety)
    rng = np.random.default_rng(0)
    sim.v[:] = rng.normal(0.0, 0.05, sim.v.shape)        # m/s
    sim.w[:] = rng.normal(0.0, 0.05 / sim.r)
    e0 = sim.kinetic_energy() + sim.strain_energy()
    n = int(duration_steps_at_08 * 0.8 / safety)
    es = []
    for _ in range(10):
        sim.run_steps(n // 10)
        es.append(sim.kinetic_energy() + sim.strain_energy())
    assert sim.energies()["strain"] > 0.1 * e0               # energy really went through the springs
    return float(np.max(np.abs(np.array(es) - e0)) / e0)


def test_energy_conserved_without_damping(start_params):
    """alpha = 0, unbreakable bonds, random initial velocities, same physical time at every dt.

    Velocity-Verlet is second order: the energy error must fall as dt^2 (ratio 4 for dt/2, accepted
    2.5-6) and be below 1e-3 at dt = 0.1 dt_crit (measured 4.4e-4; 3e-2 at the production 0.8 dt_crit,
    an offset set in the first steps, not a drift)."""
    doc = unbreakable(start_params)
    e_02 = _energy_error(doc, 0.2)
    e_01 = _energy_error(doc, 0.1)
    assert e_01 < 1e-3, f"energy error {e_01:.2e} at dt = 0.1 dt_crit"
    assert 2.5 < e_02 / e_01 < 6.0, f"error ratio {e_02 / e_01:.2f} for dt halved (second order: 4)"


def test_damping_removes_energy_and_is_booked(start_params):
    sim = _sim(unbreakable(start_params), alpha=0.7)
    rng = np.random.default_rng(0)
    sim.v[:] = rng.normal(0.0, 0.05, sim.v.shape)
    e0 = sim.kinetic_energy() + sim.strain_energy()
    sim.run_steps(2000)
    e = sim.energies()
    assert e["kinetic"] + e["strain"] < 0.5 * e0
    # balance: what is left + what damping took = what we started with (to the integrator's accuracy)
    assert e["kinetic"] + e["strain"] + e["damped"] == pytest.approx(e0, rel=0.05)


def test_critical_timestep_two_discs_closed_form():
    """Two bonded equal discs: dt_crit = min(sqrt(m / k_t), sqrt(I / k_r)) with the bond's stiffnesses."""
    from dem.integrate import critical_timestep
    r = np.array([1e-4, 1e-4])
    m = 8900 * np.pi * r**2
    mom = 0.5 * m * r**2
    row = [1e10, 1.0, 0.5, 2e10, 1.0, 1.0, 1, 1, 0, 0]
    row += [0.0] * (len(TABLE_COLUMNS) - len(row))
    table = np.array([row, row, row], float)
    dt = critical_timestep(r, np.zeros(2, np.int64), m, mom, -np.ones(2, np.int64), np.zeros(0), np.zeros(0), np.array([0]), np.array([1]),
                           np.array([0]), table)
    kn = 1e10 * 2 * 1e-4 / 2e-4
    area, inertia = 2e-4, 2 / 3 * 1e-12
    knb = 2e10 / 2e-4
    kt = kn + knb * area
    kr = knb * inertia + (kn + knb * area) * r[0] ** 2
    assert dt == pytest.approx(min(np.sqrt(m[0] / kt), np.sqrt(mom[0] / kr)))


def test_timestep_above_stable_is_refused(start_params):
    model = build_model(None, "coarse", seed=1, box_mm=(2.0, 2.0))
    sim = _sim(start_params, 0.7)
    with pytest.raises(DemInstabilityError, match="above the stable"):
        Simulation(model, P.family_table(start_params["levels"]["coarse"]), (8900.0, 3500.0),
                   dt=1.5 * sim.dt_crit, timestep="pfc")


def test_unstable_run_raises_not_returns(start_params, monkeypatch):
    """Force a timestep 3x the stable one past the guard: the run must stop with a clear error."""
    sim = _sim(unbreakable(start_params), alpha=0.0)
    sim.dt = 3.0 * sim.dt_crit
    rng = np.random.default_rng(0)
    sim.v[:] = rng.normal(0.0, 0.05, sim.v.shape)
    with pytest.raises(DemInstabilityError):
        for _ in range(50):
            sim.run_steps(200)


def _break_all_bonds_of(sim, discs):
    """Break every bond with exactly one end in ``discs``: cut that set of discs off the rest."""
    inside = np.zeros(sim.n, bool)
    inside[discs] = True
    cut = inside[sim.bi] != inside[sim.bj]
    sim.pb_ok[cut] = 0
    sim.cb_ok[cut] = 0


def test_a_spalled_bonded_fragment_is_frozen_not_an_instability(start_params):
    """A pair of discs still bonded to each other, cut off and outside the box (spall), is frozen and
    counted; the run goes on. (It used to raise: every bonded disc outside the box was a blow-up.)"""
    sim = _sim(start_params, alpha=0.7, box=(6.0, 6.0))     # ~900 discs: 2 frozen stay under the 1 % cap
    b = int(np.nonzero((sim.pb_ok == 1))[0][0])
    pair = [int(sim.bi[b]), int(sim.bj[b])]
    _break_all_bonds_of(sim, pair)
    assert sim.pb_ok[b] == 1
    sim.x[pair] += np.array([0.0, 20e-3])                       # 20 mm up: far outside the 6 mm box
    sim.check()
    assert sim.ejected == 2 and sim.active[pair].tolist() == [0, 0]


def test_a_large_bonded_part_outside_the_box_is_an_instability(start_params):
    sim = _sim(start_params, alpha=0.7)
    top = np.nonzero(sim.x[:, 1] > 0.5 * sim.x[:, 1].max())[0]     # the upper half, bonded together
    _break_all_bonds_of(sim, top)
    sim.x[top] += np.array([0.0, 10e-3])
    with pytest.raises(DemInstabilityError, match="bonded to more than 1% of the specimen"):
        sim.check()


@pytest.mark.parametrize("threads", [1, 2])
def test_bonded_discs_at_zero_distance_stop_the_run_clearly(start_params, threads):
    """The bond passes divide by the distance without a zero test (dem.bonds.bond_pass and the
    threads' entry loop, error_model="numpy"): two bonded discs put on top of each other must end the
    run with DemInstabilityError naming the non-finite state, not a ZeroDivisionError or a silent
    number. On two threads the bond is one whose ends two threads own (the entry loop's path)."""
    sim = _sim(start_params, alpha=0.7)
    sim.threads = threads
    if threads == 1:
        b = int(np.nonzero(sim.pb_ok == 1)[0][0])
    else:
        sim._rebuild(sim.skin)
        cross = sim._thread_lists()[4]
        b = int(cross[sim.pb_ok[cross] == 1][0])
    sim.x[sim.bj[b]] = sim.x[sim.bi[b]]
    with pytest.raises(DemInstabilityError, match="not finite"):
        sim.run_steps(50)
