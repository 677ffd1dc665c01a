"""One-bond entry points against their closed forms (Potyondy & Cundall 2004, 2D, t = 1 m)."""

import math

import numpy as np
import pytest

from dem.bonds import (MODE_CB_SHEAR, MODE_CB_TENSION, MODE_PB_SHEAR, MODE_PB_TENSION, bond_forces, contact_force,
                       contact_stiffness, pair_kinematics, parallel_bond_force, parallel_bond_geometry,
                       parallel_bond_stress)
from dem.params import TABLE_COLUMNS

R = 1e-4


def test_parallel_bond_geometry_closed_form():
    area, inertia, rad, kn, ks = parallel_bond_geometry(R, 2 * R, 0.8, 2e10, 2.5)
    assert rad == pytest.approx(0.8 * R)
    assert area == pytest.approx(2 * 0.8 * R)
    assert inertia == pytest.approx(2 / 3 * (0.8 * R) ** 3)
    assert kn == pytest.approx(2e10 / (3 * R))
    assert ks == pytest.approx(kn / 2.5)


def test_parallel_bond_force_and_stress():
    area, inertia, rad, kn, ks = parallel_bond_geometry(R, R, 1.0, 1e10, 1.0)
    fn, fs, m = parallel_bond_force(kn, ks, area, inertia, 1e-7, 2.0, 3.0, 1e-8, 1e-4)
    assert fn == pytest.approx(kn * area * 1e-7)
    assert fs == pytest.approx(2.0 - ks * area * 1e-8)
    assert m == pytest.approx(3.0 - kn * inertia * 1e-4)
    sig, tau = parallel_bond_stress(fn, fs, m, area, inertia, rad)
    assert sig == pytest.approx(fn / area + abs(m) * rad / inertia)
    assert tau == pytest.approx(abs(fs) / area)


def test_contact_law_coulomb_and_compression_only():
    kn, ks = contact_stiffness(R, R, 1e10, 2.0)
    assert kn == pytest.approx(1e10) and ks == pytest.approx(5e9)
    fn, fs, slipped = contact_force(kn, ks, 0.5, -1e-8, 0.0, 1e-7, False)
    assert fn == pytest.approx(-100.0)
    assert abs(fs) == pytest.approx(50.0) and slipped          # capped at mu |F_n|
    fn, fs, slipped = contact_force(kn, ks, 0.5, +1e-8, 7.0, 0.0, False)
    assert fn == 0.0 and fs == 0.0                              # open: no force
    fn, fs, _ = contact_force(kn, ks, 0.5, +1e-8, 0.0, 0.0, True)
    assert fn == pytest.approx(100.0)                           # bonded: tension


def test_pair_kinematics_rigid_rotation_has_no_shear():
    # two discs rotating together as a rigid body about their midpoint: no relative shear
    w = 10.0
    xa, xb = np.array([-R, 0.0]), np.array([R, 0.0])
    va, vb = np.array([0.0, -w * R]), np.array([0.0, w * R])
    d, nx, ny, dus, dth = pair_kinematics(xa[0], xa[1], xb[0], xb[1], va[0], va[1], vb[0], vb[1], w, w, R, R, 1e-6)
    assert d == pytest.approx(2 * R) and dth == 0.0
    assert abs(dus) < 1e-18


def _one_bond(row, gap=0.0):
    x = np.array([[0.0, 0.0], [2 * R + gap, 0.0]])
    table = np.zeros((3, len(TABLE_COLUMNS)))
    table[0, :len(row)] = row
    arrays = dict(v=np.zeros((2, 2)), w=np.zeros(2), r=np.array([R, R]), bi=np.array([0]), bj=np.array([1]),
                  bfam=np.array([0]), bd0=np.array([2 * R]), pb_ok=np.array([1], np.uint8),
                  cb_ok=np.array([1 if row[8] > 0 else 0], np.uint8), pb_fs=np.zeros(1), pb_m=np.zeros(1),
                  pb_kap=np.zeros(1),
                  c_fs=np.zeros(1), bforce=np.zeros((1, 2)), btorque=np.zeros((1, 2)),
                  brk_step=-np.ones(1, np.int64), brk_mode=np.zeros(1, np.int64), brk_xy=np.zeros((1, 2)),
                  released=np.zeros(1))
    return x, table, arrays


def _call(x, table, a, dt, step):
    bond_forces(x, a["v"], a["w"], a["r"], a.get("pfam", np.zeros(2, np.int64)), a["bi"], a["bj"], a["bfam"], a["bd0"], a["pb_ok"], a["cb_ok"], a["pb_fs"],
                a["pb_m"], a["pb_kap"], a["c_fs"], table, dt, step, a["bforce"], a["btorque"], a["brk_step"], a["brk_mode"],
                a["brk_xy"], a["released"])


# E_c, kn/ks, mu, E_pb, pb kn/ks, lambda, sigma_pb, tau_pb, sigma_cb, tau_cb, G_f (0: brittle)
ROW = np.array([1e10, 1.0, 0.5, 2e10, 1.0, 1.0, 3e8, 5e8, 0.0, 0.0, 0.0, 0.0])   # TABLE_COLUMNS; G_f, psi 0


def test_single_parallel_bond_breaks_at_closed_form_tensile_load():
    """Open the bond in small steps: the largest force carried is sigma_c * A (+ the contact's share 0)."""
    x, table, a = _one_bond(ROW)
    area = 2 * R
    kn_pb = ROW[3] / (2 * R)
    f_closed = ROW[6] * area                       # N per m
    dgap = f_closed / (kn_pb * area) / 400.0
    fmax = 0.0
    for k in range(1, 1000):
        x[1, 0] = 2 * R + k * dgap
        _call(x, table, a, 1e-9, k)
        fmax = max(fmax, a["bforce"][0, 0] * -1.0)
        if a["brk_step"][0] >= 0:
            break
    assert a["brk_mode"][0] == MODE_PB_TENSION
    assert fmax == pytest.approx(f_closed, rel=3e-3)         # one gap increment = 1/400 of the load
    assert a["bforce"][0, 0] == 0.0                          # broken and open: no force


def test_single_parallel_bond_breaks_at_closed_form_shear_load():
    x, table, a = _one_bond(ROW)
    area = 2 * R
    ks_pb = ROW[3] / (2 * R) / ROW[4]
    ks_c = ROW[0]                                           # contact shear (kn/ks = 1) also resists, unbonded:
    f_closed = ROW[7] * area                                # friction caps it at mu*0 = 0 (no normal force)
    dt = 1e-9
    # B slides in +y relative to A at speed u (no rotation): dus = u dt per step
    u = f_closed / (ks_pb * area) / 400.0 / dt
    fs_max = 0.0
    for k in range(1, 1000):
        a["v"][1, 1] = u
        x[1, 1] += u * dt
        _call(x, table, a, dt, k)
        fs_max = max(fs_max, abs(a["pb_fs"][0]))
        if a["brk_step"][0] >= 0:
            break
    assert a["brk_mode"][0] == MODE_PB_SHEAR
    assert fs_max == pytest.approx(f_closed, rel=5e-3)


def test_single_parallel_bond_breaks_at_closed_form_moment():
    """Pure relative rotation: sigma_max = |M| R / I reaches sigma_c at M = sigma_c I / R."""
    x, table, a = _one_bond(ROW)
    rad = R
    inertia = 2 / 3 * rad**3
    kn_pb = ROW[3] / (2 * R)
    m_closed = ROW[6] * inertia / rad
    dt = 1e-9
    w = m_closed / (kn_pb * inertia) / 400.0 / dt
    # rotate B and A in opposite senses about their own centres with equal arms: dus = -(wA + wB) R dt = 0
    m_max = 0.0
    for k in range(1, 1000):
        a["w"][:] = (-w / 2, w / 2)
        _call(x, table, a, dt, k)
        m_max = max(m_max, abs(a["pb_m"][0]))
        if a["brk_step"][0] >= 0:
            break
    assert a["brk_mode"][0] == MODE_PB_TENSION
    assert m_max == pytest.approx(m_closed, rel=5e-3)


def test_contact_bond_breaks_first_then_parallel_bond():
    row = ROW.copy()
    row[8] = row[9] = 1e8                  # contact bond sigma = 1e8 over 2 r_min
    x, table, a = _one_bond(row)
    kn_c = row[0]
    f_cb = row[8] * 2 * R
    dgap = f_cb / kn_c / 100.0
    for k in range(1, 10000):
        x[1, 0] = 2 * R + k * dgap
        _call(x, table, a, 1e-9, k)
        if a["cb_ok"][0] == 0:
            break
    assert a["pb_ok"][0] == 1 and a["brk_step"][0] == -1            # still held by the parallel bond
    assert kn_c * k * dgap == pytest.approx(f_cb, rel=2e-2)
    assert a["released"][0] > 0


def test_broken_bond_still_acts_as_frictional_contact():
    x, table, a = _one_bond(ROW)
    a["pb_ok"][0] = 0
    x[1, 0] = 2 * R - 1e-8                  # pushed together
    _call(x, table, a, 1e-9, 1)
    assert a["bforce"][0, 0] == pytest.approx(ROW[0] * 1e-8)         # compression pushes j in +x
    x[1, 0] = 2 * R + 1e-8
    _call(x, table, a, 1e-9, 2)
    assert a["bforce"][0, 0] == 0.0


def test_series_stiffness_gives_a_diamond_matrix_bond_its_two_halves_in_series():
    """A boundary bond between a matrix disc (radius R, boundary modulus E) and a diamond disc (radius 2R,
    diamond modulus E_d), pulled open by a small gap: with series_stiffness 1 its normal force is that of two
    rods in series, 1 / k = R / (E A) + 2R / (E_d A) (A the bond's area 2 R t), for the parallel bond and the
    contact alike; with 0 the whole length 3R at E. A matrix/matrix bond of the same family is unchanged."""
    from dem.bonds import C_EC, C_PBE, C_SER
    e, e_d, gap = 2e10, 1e12, 1e-9
    x = np.array([[0.0, 0.0], [3 * R + gap, 0.0]])
    forces = {}
    for ser in (0.0, 1.0):
        for fams in ((0, 1), (1, 0), (0, 0)):
            table = np.zeros((3, len(TABLE_COLUMNS)))
            table[2, :len(ROW)] = ROW
            table[2, C_EC] = e
            table[2, C_PBE] = e
            table[1, C_EC] = table[1, C_PBE] = e_d
            table[2, C_SER] = ser
            a = _one_bond(ROW)[2]
            a.update(r=np.array([R, 2 * R]) if fams[0] == 0 else np.array([2 * R, R]), bfam=np.array([2]),
                     bd0=np.array([3 * R]), cb_ok=np.array([0], np.uint8), pfam=np.array(fams, np.int64))
            if fams == (0, 0):
                a["r"] = np.array([R, 2 * R])
            _call(x, table, a, 1e-9, 0)
            forces[ser, fams] = -a["bforce"][0, 0]
    area = 2 * R
    # the parallel bond carries the tension (an open contact carries none)
    assert forces[0.0, (0, 1)] == pytest.approx(e / (3 * R) * area * gap, rel=1e-9)
    k_series = 1.0 / (R / e + 2 * R / e_d)
    assert forces[1.0, (0, 1)] == pytest.approx(k_series * area * gap, rel=1e-9)
    assert forces[1.0, (1, 0)] == pytest.approx(forces[1.0, (0, 1)], rel=1e-12)
    assert forces[1.0, (0, 0)] == forces[0.0, (0, 0)] == forces[0.0, (0, 1)]
    assert forces[1.0, (0, 1)] / forces[0.0, (0, 1)] == pytest.approx(3 / (1 + 2 * e / e_d), rel=1e-9)


@pytest.mark.parametrize("family, value", [("matrix", 1.0), ("boundary", 0.5)])
def test_series_stiffness_only_0_or_1_and_only_on_the_boundary(family, value):
    from dem import params as P
    doc = P.load()[0]
    doc["levels"]["coarse"][family]["series_stiffness"] = value
    with pytest.raises(ValueError, match=rf"{family}\.series_stiffness = {value}: allowed 0 or 1, and 1 only on the "
                                         r"boundary family"):
        P.validate(doc)
