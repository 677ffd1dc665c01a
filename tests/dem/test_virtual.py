"""Virtual tests on the shipped parameters: loading rate, grit shear, compression, bend record + VTK."""

import numpy as np
import pytest

from cases import get_layout
from dem.api import run
from dem.virtual.bend import BendProtocol


def _bar_peak(seed, velocity):
    """Peak force (N) of the coarse matrix bar, packing ``seed``, the code's protocol at ``velocity``."""
    return run("matrix", seed=seed, progress=False, vtk=False,
               protocol=BendProtocol(velocity_m_s=velocity)).peak_force_n


@pytest.mark.slow
def test_bend_peak_moves_less_than_2_percent_when_velocity_halves(golden_matrix_bend):
    """Matrix bar, shipped coarse parameters, the code's bend protocol at v (0.25 m/s) and v / 2, on the
    packings the shipped coarse level was fitted on (its provenance's matrix_packings: its matrix TRS is
    their mean): the mean peak moves less than 2 %, the rule that makes density scaling legitimate.

    Why the mean: one packing's change is itself a draw; packing 0 alone moves 2.09 % (9434.6 N at v, the
    matrix golden's run, against 9241.5 N at v / 2), above the bound the mean meets. Packing 0 at v is the
    golden's run (tests/dem/conftest.py); the other five bends on two processes."""
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing as mp

    from dem import params as P

    v = BendProtocol().velocity_m_s
    assert golden_matrix_bend.extra["protocol"]["velocity_m_s"] == v and golden_matrix_bend.seed == 0
    doc, _ = P.load(None, level="coarse")
    # the packings the shipped coarse level was fitted on; the file's coarse level predates the
    # provenance field and was fitted on three (seeds 0-2)
    seeds = range(doc["provenance"].get("matrix_packings", {}).get("coarse", 3))
    jobs = [(sd, vel) for sd in seeds for vel in (v / 2, v) if (sd, vel) != (0, v)]     # the slow ones first
    with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as pool:
        peaks = dict(zip(jobs, pool.map(_bar_peak, *zip(*jobs))))
    peaks[(0, v)] = golden_matrix_bend.peak_force_n
    changes = {sd: peaks[(sd, v)] / peaks[(sd, v / 2)] - 1 for sd in seeds}
    mean_change = abs(np.mean([peaks[(sd, v)] for sd in seeds]) / np.mean([peaks[(sd, v / 2)] for sd in seeds]) - 1)
    detail = ", ".join(f"seed {sd}: {peaks[(sd, v)]:.0f} / {peaks[(sd, v / 2)]:.0f} N ({100 * c:+.2f} %)"
                       for sd, c in changes.items())
    print(f"rate check, {v} against {v / 2} m/s: mean {100 * mean_change:.2f} %; {detail}")
    assert mean_change < 0.02, detail


def test_grit_shear_critical_force_is_first_drop_not_maximum():
    rec = run("grit-h230", test="grit_shear", progress=False, vtk=False)
    assert rec.critical_force_n is not None
    assert rec.critical_force_n <= rec.peak_force_n
    f = np.array(rec.force_n)
    k = int(np.argmin(np.abs(f - rec.critical_force_n)))
    assert f[k + 1:].min() < 0.95 * rec.critical_force_n          # it did drop after the critical force
    assert rec.extra["n_boundary_bonds"] > 0


def test_compression_gives_ucs_e_nu():
    rec = run("matrix", test="compression", progress=False, vtk=False)
    assert rec.ucs_mpa is not None and rec.ucs_mpa > 0
    assert 0.0 < rec.nu < 0.5
    assert rec.e_gpa > 0


def test_compression_ucs_moves_less_than_2_percent_when_platen_speed_halves():
    """Matrix block, shipped coarse parameters, the code's platen speed (0.5 m/s) and half of it. The bound is
    the issue's 2 %; the measured differences are in docs/model-dem.md (Loading rate)."""
    from dem.virtual.compression import CompressionProtocol
    v = CompressionProtocol().velocity_m_s
    a = run("matrix", test="compression", progress=False, vtk=False)
    b = run("matrix", test="compression", progress=False, vtk=False, protocol=CompressionProtocol(velocity_m_s=v / 2))
    assert abs(a.ucs_mpa / b.ucs_mpa - 1) < 0.02, f"UCS {a.ucs_mpa:.1f} MPa at {v} m/s, {b.ucs_mpa:.1f} at {v / 2}"
    assert abs(a.e_gpa / b.e_gpa - 1) < 0.02


def test_first_drop_rule_ignores_one_record_dips_and_needs_damage():
    """The grit-shear critical-force rule (dem.virtual.grit_shear.FirstDrop) on made-up records."""
    from dem.virtual.grit_shear import FirstDrop

    def feed(rule, rows):
        for f, damaged, nb in rows:
            if rule.update(f, damaged, nb):
                return rule.critical, rule.by
        return None, None

    rise = [(f, False, 0) for f in (10.0, 20.0, 30.0, 40.0)]
    # a one-record dip of 10 % with a bond damaged: not a drop (confirm = 2)
    assert feed(FirstDrop(12), rise + [(35.0, True, 0), (41.0, True, 0), (42.0, True, 0)]) == (None, None)
    # the same dip held for two records: the critical force is the running maximum before it
    assert feed(FirstDrop(12), rise + [(35.0, True, 0), (36.0, True, 0), (50.0, True, 0)]) == (40.0, "drop")
    # a drop with no boundary bond damaged (an oscillation) does not count
    assert feed(FirstDrop(12), rise + [(30.0, False, 0), (30.0, False, 0), (30.0, False, 0)]) == (None, None)
    # progressive debonding while the force keeps rising: a quarter of 12 bonds = 3 broken
    assert feed(FirstDrop(12), rise + [(45.0, True, 1), (50.0, True, 2), (55.0, True, 3), (60.0, True, 4)]) \
        == (55.0, "cluster")


def test_grit_and_bend_protocols_reject_bad_values():
    from dem.virtual.grit_shear import GritShearProtocol
    with pytest.raises(ValueError, match=r"GritShearProtocol.cluster_fraction = 0: allowed 0 < f <= 1"):
        GritShearProtocol(cluster_fraction=0)
    with pytest.raises(ValueError, match=r"GritShearProtocol.confirm = 0"):
        GritShearProtocol(confirm=0)
    with pytest.raises(ValueError, match=r"BendProtocol.slow_factor = 1.5: allowed 0 < f <= 1"):
        BendProtocol(slow_factor=1.5)
    with pytest.raises(ValueError, match=r"BendProtocol.local_damping = 1.0: allowed 0 <= alpha < 1"):
        BendProtocol(local_damping=1.0)
    with pytest.raises(ValueError, match=r"BendProtocol.inertia_scale = 0.5: allowed >= 1"):
        BendProtocol(inertia_scale=0.5)


def test_bend_refuses_a_simulation_built_with_another_inertia_scale():
    """The timestep is set when the simulation is built, so the protocol's inertia_scale must be the
    simulation's; a mismatch is an error before any step."""
    from dem.record import _check_inputs
    from dem.virtual.bend import run_bend
    from dem.virtual.common import make_simulation
    layout, level, _ = _check_inputs("matrix", "bend", "coarse", 0, None, "clump")
    sim = make_simulation(layout, level, "coarse", 0)
    with pytest.raises(ValueError, match="inertia_scale 1.0 is not the protocol's 3.0"):
        run_bend(sim, layout, BendProtocol(inertia_scale=3.0), progress=False)
    assert sim.step == 0


def test_apparent_modulus_is_euler_bernoulli_on_the_record_stiffness():
    """E_app = k L^3 / (4 b h^3): the lab bar (L 25, b 12, h 6 mm) at 13.8 GPa has k = 9157.0 N/mm."""
    from dem.virtual.bend import apparent_modulus_gpa
    spec = get_layout("matrix").specimen
    k = 13.8e3 * 4 * spec.thickness_mm * spec.height_mm**3 / spec.span_mm**3
    assert k == pytest.approx(9157.0, abs=0.1)
    assert apparent_modulus_gpa(k, spec) == pytest.approx(13.8, rel=1e-12)
    assert apparent_modulus_gpa(None, spec) is None
