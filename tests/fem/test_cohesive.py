"""Patch tests of the bilinear mixed-mode cohesive law and the 4-node interface element.

Each drives the law (or one element) along a separation path and checks the
closed form: peak traction = strength, dissipated energy = fracture energy
(mode I: G_Ic; mode II: G_IIc; mixed: the BK energy), irreversible
unloading to the origin, undamaged closure. Tolerances are those of the
trapezoidal path integration (1e-3 relative with 4,000 increments).
"""

import numpy as np
import pytest

from fem.cohesive import CohesiveOperator
from fem.mesh import Interface
from fem.models import bilinear_mixed_mode

LAW = bilinear_mixed_mode(k_n_per_mm3=1e6, normal_strength_mpa=50.0, shear_strength_mpa=80.0,
                          g1c_n_per_mm=0.05, g2c_n_per_mm=0.2, bk_eta=1.45)


def drive(path_n, path_s):
    """Follow a separation path; return tractions and the work done (N/mm)."""
    d = np.zeros(1)
    tn_all, ts_all = [], []
    for dn, ds in zip(path_n, path_s):
        tn, ts, d, _, _ = LAW.traction(np.array([dn]), np.array([ds]), d)
        tn_all.append(tn[0]), ts_all.append(ts[0])
    tn_all, ts_all = np.array(tn_all), np.array(ts_all)
    work = np.trapezoid(tn_all, path_n) + np.trapezoid(ts_all, path_s)
    return tn_all, ts_all, work, d[0]


def test_mode_one_strength_and_energy():
    lamf = 2 * LAW.g1c_n_per_mm / LAW.normal_strength_mpa
    path = np.linspace(0, 1.2 * lamf, 4001)
    tn, ts, work, d = drive(path, np.zeros_like(path))
    assert tn.max() == pytest.approx(LAW.normal_strength_mpa, rel=2e-3)
    assert work == pytest.approx(LAW.g1c_n_per_mm, rel=1e-3)
    assert d == 1.0 and abs(tn[-1]) < 1e-9 and np.all(ts == 0)


def test_mode_two_strength_and_energy_either_sign():
    lamf = 2 * LAW.g2c_n_per_mm / LAW.shear_strength_mpa
    for sign in (1.0, -1.0):
        path = sign * np.linspace(0, 1.2 * lamf, 4001)
        tn, ts, work, d = drive(np.zeros_like(path), path)
        assert np.abs(ts).max() == pytest.approx(LAW.shear_strength_mpa, rel=2e-3)
        assert work == pytest.approx(LAW.g2c_n_per_mm, rel=1e-3)
        assert d == 1.0


@pytest.mark.parametrize("angle_deg", [30.0, 45.0, 60.0])
def test_mixed_mode_energy_is_bk(angle_deg):
    """Proportional path at fixed mode ratio: work = G_Ic + (G_IIc - G_Ic) B^eta (BK)."""
    a = np.deg2rad(angle_deg)
    b = np.sin(a) ** 2  # B = ds^2 / (dn^2 + ds^2)
    g_bk = LAW.g1c_n_per_mm + (LAW.g2c_n_per_mm - LAW.g1c_n_per_mm) * b**LAW.bk_eta
    lam = np.linspace(0, 0.02, 8001)
    tn, ts, work, d = drive(lam * np.cos(a), lam * np.sin(a))
    assert d == 1.0
    assert work == pytest.approx(g_bk, rel=1e-3)
    # the BK onset sits between the pure-mode onsets
    lam0, _ = LAW.onset_and_final(np.array([b]))
    dn0, ds0 = LAW.normal_strength_mpa / 1e6, LAW.shear_strength_mpa / 1e6
    assert min(dn0, ds0) <= lam0[0] <= max(dn0, ds0)


def test_unload_reload_is_irreversible_and_recovers_energy():
    """Open half way into softening, close to zero, reopen: unloading is secant (to the origin),
    reloading follows the same secant to the envelope, and the total work is still G_Ic."""
    lamf = 2 * LAW.g1c_n_per_mm / LAW.normal_strength_mpa
    up1 = np.linspace(0, 0.5 * lamf, 2001)
    down = np.linspace(0.5 * lamf, 0.0, 2001)
    up2 = np.linspace(0.0, 1.2 * lamf, 4001)
    path = np.concatenate((up1, down, up2))
    tn, ts, work, d = drive(path, np.zeros_like(path))
    i_top = 2000
    k_secant = tn[i_top] / path[i_top]
    assert k_secant < LAW.k_n_per_mm3  # damaged
    mid = 2000 + 1000  # half way down
    assert tn[mid] == pytest.approx(k_secant * path[mid], rel=1e-9)  # secant unloading
    assert work == pytest.approx(LAW.g1c_n_per_mm, rel=2e-3)


def test_closure_no_interpenetration_even_when_broken():
    """Compression is carried by the undamaged penalty, whatever the damage."""
    for d_old in (0.0, 0.5, 1.0):
        tn, ts, d, kn, ks = LAW.traction(np.array([-1e-4]), np.array([0.0]), np.array([d_old]))
        assert tn[0] == pytest.approx(-1e6 * 1e-4)
        assert d[0] == d_old


def test_element_residual_is_traction_times_length():
    """One 4-node element (length 2 mm, normal +y): nodal forces are t L / 2 at each node pair,
    equal and opposite across the interface."""
    itf = Interface(nodes=np.array([[0, 1, 2, 3]]), normal=np.array([[0.0, 1.0]]), length_mm=np.array([2.0]),
                    grain=np.array([0]))
    op = CohesiveOperator(itf, LAW, ndofs=8)
    u = np.zeros(8)
    dn = 2e-5  # elastic: 20 MPa
    u[1] = u[3] = dn  # matrix nodes move +y (opening along n)
    r, k, state = op.evaluate(u, op.initial_damage())
    assert state.t_n == pytest.approx(np.full((1, 2), 20.0))
    np.testing.assert_allclose(r[[1, 3]], 20.0)  # t * L/2
    np.testing.assert_allclose(r[[5, 7]], -20.0)
    np.testing.assert_allclose(k @ u, r, atol=1e-9)  # secant tangent reproduces the residual
