"""The softening parallel bond (dem.bonds.bond_law; docs/model-dem.md) against its closed form.

A bond with fracture energy G_f, strength sigma_c and normal stiffness per area k_n = E_pb / (r_A + r_B) is
linear up to the opening delta_0 = sigma_c / k_n, then softens linearly to zero stress at delta_f = 2 G_f /
sigma_c, where it breaks. So the work per bond area to break it is G_f, whatever the disc size."""

import numpy as np
import pytest

from dem.bonds import MODE_PB_SHEAR, MODE_PB_TENSION, bond_forces, bond_law, bond_strain_energy
from dem.params import TABLE_COLUMNS

E_PB = 2e10        # Pa
SIG = 3e8          # Pa
GF = 5e4           # J/m^2: mu_f = 2 G_f k_n / sigma_c^2 = 22 / 11 at R = 0.1 / 0.2 mm


def _law(gap, r, dus=0.0, dth=0.0, kap0=0.0, fs0=0.0, m0=0.0, gf=GF, tau=SIG, psi=0.0):
    """bond_law on a bond of two discs of radius r along +x, opened by ``gap`` (m); returns its result tuple."""
    d0 = 2.0 * r
    knb = E_PB / (2.0 * r)
    return bond_law(d0 + gap, 1.0, 0.0, dus, dth, r, r, d0, 1e10 * 0.5, knb, 1.0, 0.5, 0.0, 0.0, 1.0, 1.0, SIG, tau,
                    gf, psi, True, False, 0.0, fs0, m0, kap0)


def _pull(r, gf=GF, steps=4000, shear=False, psi=0.0):
    """Open (or shear) the bond monotonically in ``steps`` equal increments up to 1.2 delta_f; returns
    (openings, forces per m of the parallel bond, released energy, the step it broke, its mode)."""
    delta_f = 2.0 * gf / SIG
    dx = 1.2 * delta_f / steps
    kap, fs, m, rel = 0.0, 0.0, 0.0, 0.0
    xs, fs_out = [0.0], [0.0]
    for k in range(1, steps + 1):
        if shear:
            out = _law(0.0, r, dus=dx, kap0=kap, fs0=fs, m0=m, gf=gf, psi=psi)
            force = -out[1]                           # F_y on B = F_s (t = (0, 1)); the open contact carries none
        else:
            out = _law(k * dx, r, kap0=kap, gf=gf, psi=psi)
            force = -out[0]                           # F_x on B = -F_n; the unbonded contact carries no tension
        rel += out[12]
        xs.append(k * dx)
        fs_out.append(force)
        if not out[5]:
            return np.array(xs), np.array(fs_out), rel, k, out[10]
        fs, m, kap = out[7], out[8], out[9]
    raise AssertionError("the bond did not break within 1.2 delta_f")


@pytest.mark.parametrize("r", [1e-4, 2e-4])
def test_tension_follows_the_linear_softening_closed_form(r):
    area = 2.0 * r
    kn = E_PB / (2.0 * r)
    d0_, df_ = SIG / kn, 2.0 * GF / SIG
    xs, f, _, k_break, mode = _pull(r)
    closed = np.where(xs <= d0_, kn * area * xs, SIG * area * (df_ - xs) / (df_ - d0_))
    live = xs < df_ * (1 - 1e-3)
    assert np.allclose(f[live], closed[live], rtol=1e-9, atol=1e-9 * SIG * area)
    assert mode == MODE_PB_TENSION
    assert xs[k_break] == pytest.approx(df_, rel=1e-3)         # breaks at delta_f = 2 G_f / sigma_c
    assert f[k_break] == 0.0


@pytest.mark.parametrize("r", [1e-4, 1.6e-4, 2e-4])
def test_energy_per_bond_area_is_the_fracture_energy_at_any_disc_size(r):
    """Work of the force over the opening until the bond breaks, per bond area 2 R t: G_f (the
    trapezoid over 4000 steps; the released-energy bookkeeping says the same)."""
    area = 2.0 * r
    xs, f, rel, k_break, _ = _pull(r)
    work = np.trapezoid(f[:k_break + 1], xs[:k_break + 1])
    assert work / area == pytest.approx(GF, rel=2e-3)
    assert rel / area == pytest.approx(GF, rel=2e-3)


def test_shear_energy_per_area_scales_with_the_strength_and_stiffness_ratios():
    """In pure shear the failure index is tau / tau_c, so the shear branch ends at mu_f tau_c / k_s and
    dissipates G_f (tau_c / sigma_c)^2 (k_n / k_s) per area: G_f here (tau_c = sigma_c, k_n = k_s)."""
    r = 1e-4
    xs, f, rel, k_break, mode = _pull(r, shear=True)
    work = np.trapezoid(f[:k_break + 1], xs[:k_break + 1])
    assert mode == MODE_PB_SHEAR
    assert work / (2.0 * r) == pytest.approx(GF, rel=2e-3)


def test_unloading_is_secant_and_reloading_resumes_the_softening():
    r = 1e-4
    kn = E_PB / (2.0 * r)
    area = 2.0 * r
    d0_, df_ = SIG / kn, 2.0 * GF / SIG
    x1 = 0.5 * (d0_ + df_)
    out = _law(x1, r)
    kap = out[9]
    f1 = -out[0]
    assert f1 == pytest.approx(SIG * area * (df_ - x1) / (df_ - d0_), rel=1e-12)
    # unload to half the opening: the secant through the origin, no new damage, no energy released
    half = _law(0.5 * x1, r, kap0=kap)
    assert -half[0] == pytest.approx(0.5 * f1, rel=1e-12)
    assert half[9] == kap and half[12] == 0.0
    # closed past zero: the normal spring carries compression whole (k_n A), the crack closed
    comp = _law(-0.1 * d0_, r, kap0=kap)
    assert -comp[0] == pytest.approx(-0.1 * d0_ * (kn * area + 0.5e10), rel=1e-12)     # bond + contact spring
    assert comp[5] and comp[9] == kap
    # reloading past x1 softens on from where it stopped
    more = _law(1.1 * x1, r, kap0=kap)
    assert -more[0] == pytest.approx(SIG * area * (df_ - 1.1 * x1) / (df_ - d0_), rel=1e-12)


def test_a_bond_longer_than_the_snapback_limit_breaks_at_its_peak():
    """L = r_A + r_B >= 2 E G_f / sigma_c^2 (mu_f <= 1): no softening branch, brittle at sigma_c."""
    gf = 0.9 * SIG**2 * (2e-4) / (2.0 * E_PB)        # mu_f = 0.9 for two discs of 0.1 mm
    xs, f, rel, k_break, mode = _pull(1e-4, gf=gf, steps=20000)
    area = 2e-4
    assert f.max() == pytest.approx(SIG * area, rel=1e-3)
    assert xs[k_break] == pytest.approx(SIG / (E_PB / 2e-4), rel=1e-3)
    assert rel / area == pytest.approx(0.5 * SIG**2 * 2e-4 / E_PB, rel=2e-3)      # its elastic energy, > G_f
    assert rel / area > gf


def _plateau_closed(xs, r, psi):
    """Normal force per m of the bond with plateau fraction psi against its opening (docs/model-dem.md):
    k_n A x up to delta_0, sigma_c A up to delta_y = delta_0 mu_y, then linear to zero at delta_e = delta_0 mu_e,
    mu_y = 1 + psi (mu_f - 1) / 2, mu_e = mu_y + (1 - psi) (mu_f - 1), mu_f = 2 G_f k_n / sigma_c^2."""
    kn = E_PB / (2.0 * r)
    area = 2.0 * r
    d0_ = SIG / kn
    muf = 2.0 * GF * kn / SIG**2
    muy = 1.0 + 0.5 * psi * (muf - 1.0)
    mue = muy + (1.0 - psi) * (muf - 1.0)
    soft = SIG * area * (mue * d0_ - xs) / max((mue - muy) * d0_, 1e-300)
    return np.where(xs <= d0_, kn * area * xs, np.where(xs <= muy * d0_, SIG * area, soft)), muy * d0_, mue * d0_


@pytest.mark.parametrize("psi", [0.5, 1.0])
@pytest.mark.parametrize("r", [1e-4, 2e-4])
def test_plateau_holds_the_strength_then_softens_or_breaks(r, psi):
    """The plateau: the force stays at sigma_c A from delta_0 to delta_y, then falls linearly to zero at
    delta_e (psi < 1) or the bond breaks at delta_y (psi = 1: elastic-perfectly-plastic up to a limit opening)."""
    xs, f, _, k_break, mode = _pull(r, psi=psi, steps=8000)
    closed, dy, de = _plateau_closed(xs, r, psi)
    live = xs < de * (1 - 1e-3)
    assert np.allclose(f[live], closed[live], rtol=1e-9, atol=1e-9 * SIG * 2.0 * r)
    plateau = (xs > SIG / (E_PB / (2.0 * r))) & (xs < dy * (1 - 1e-3))
    assert plateau.sum() > 100 and np.allclose(f[plateau], SIG * 2.0 * r, rtol=1e-12)
    assert mode == MODE_PB_TENSION
    assert xs[k_break] == pytest.approx(de, rel=1e-3)
    if psi == 1.0:
        assert de == dy and f[k_break - 1] == pytest.approx(SIG * 2.0 * r, rel=1e-12)    # breaks from its peak


@pytest.mark.parametrize("psi", [0.5, 1.0])
@pytest.mark.parametrize("r", [1e-4, 1.6e-4, 2e-4])
def test_plateau_energy_per_bond_area_is_the_fracture_energy(r, psi):
    """Work per bond area to rupture and the released-energy bookkeeping: G_f at any disc size and plateau
    fraction (the plateau takes from the softening what it adds)."""
    area = 2.0 * r
    xs, f, rel, k_break, _ = _pull(r, psi=psi, steps=8000)
    work = np.trapezoid(f[:k_break + 1], xs[:k_break + 1])
    assert work / area == pytest.approx(GF, rel=2e-3)
    assert rel / area == pytest.approx(GF, rel=2e-3)


def test_plateau_unloads_along_the_secant_and_reloads_onto_the_plateau():
    """Unloading from the plateau is secant (a damage law: no plastic opening is kept, dem.bonds carries no
    state for it), releases nothing, and reloading meets the plateau force again where it left it."""
    r = 1e-4
    kn = E_PB / (2.0 * r)
    area = 2.0 * r
    d0_ = SIG / kn
    x1 = 2.0 * d0_                                  # on the plateau (mu_y = 1 + (mu_f - 1) / 2 = 6 here)
    out = _law(x1, r, psi=1.0)
    kap = out[9]
    assert -out[0] == pytest.approx(SIG * area, rel=1e-12) and kap == pytest.approx(2.0, rel=1e-12)
    half = _law(0.5 * x1, r, kap0=kap, psi=1.0)
    assert -half[0] == pytest.approx(0.5 * SIG * area, rel=1e-12)
    assert half[9] == kap and half[12] == 0.0
    back = _law(x1, r, kap0=kap, psi=1.0)
    assert -back[0] == pytest.approx(SIG * area, rel=1e-12) and back[12] == 0.0
    more = _law(1.5 * x1, r, kap0=kap, psi=1.0)
    assert -more[0] == pytest.approx(SIG * area, rel=1e-12) and more[12] > 0.0


def test_plateau_fraction_zero_is_the_linear_softening_bit_for_bit():
    """psi = 0 (the field's default) gives the law before the field existed: the limits are (1, mu_f) exactly and
    the plateau secant is pb_secant to the last bit (tests/dem/test_kernels_equivalence.py runs it in a bend)."""
    from dem.bonds import pb_plateau_limits, pb_secant, pb_secant_plateau
    rng = np.random.default_rng(0)
    for muf in np.concatenate(([1.0 + 1e-12, 2.0, 5.06], rng.uniform(1.0, 30.0, 200))):
        muy, mue = pb_plateau_limits(muf, 0.0)
        assert muy == 1.0 and mue == muf
        for kap in np.concatenate(([0.0, 1.0, np.nextafter(1.0, 2.0)], rng.uniform(0.5, muf, 50))):
            assert pb_secant_plateau(kap, muy, mue) == pb_secant(kap, muf)


def test_plateau_fraction_outside_0_1_is_refused():
    from dem import params as P
    doc = P.load()[0]
    doc["levels"]["coarse"]["matrix"]["pb_plateau_fraction"] = 1.5
    with pytest.raises(ValueError, match=r"matrix\.pb_plateau_fraction = 1\.5: allowed >= 0 and <= 1"):
        P.validate(doc)


def test_strain_energy_of_a_softened_bond_is_its_secant_energy():
    """Simulation.strain_energy (dem.bonds.bond_strain_energy) of a softened bond: 1/2 F delta."""
    r = 1e-4
    kn = E_PB / (2.0 * r)
    d0_, df_ = SIG / kn, 2.0 * GF / SIG
    row = np.zeros(len(TABLE_COLUMNS))
    for name, v in (("contact_modulus_pa", 1e10), ("contact_kn_ks", 1.0), ("friction", 0.5), ("pb_modulus_pa", E_PB),
                    ("pb_kn_ks", 1.0), ("pb_radius_multiplier", 1.0), ("pb_tensile_pa", SIG), ("pb_shear_pa", SIG),
                    ("pb_fracture_energy_j_m2", GF)):
        row[TABLE_COLUMNS.index(name)] = v
    table = np.zeros((3, len(TABLE_COLUMNS)))
    table[0] = row
    a = dict(v=np.zeros((2, 2)), w=np.zeros(2), r=np.array([r, r]), bi=np.array([0]), bj=np.array([1]),
             bfam=np.array([0]), bd0=np.array([2 * r]), pb_ok=np.array([1], np.uint8), cb_ok=np.zeros(1, np.uint8),
             pb_fs=np.zeros(1), pb_m=np.zeros(1), pb_kap=np.zeros(1), c_fs=np.zeros(1), bforce=np.zeros((1, 2)),
             btorque=np.zeros((1, 2)), brk_step=-np.ones(1, np.int64), brk_mode=np.zeros(1, np.int64),
             brk_xy=np.zeros((1, 2)), released=np.zeros(1))
    xs = np.linspace(0.0, 0.6 * df_, 2000)[1:]
    forces = [0.0]
    for step, dx in enumerate(xs):
        x = np.array([[0.0, 0.0], [2 * r + dx, 0.0]])
        bond_forces(x, a["v"], a["w"], a["r"], np.zeros(2, np.int64), a["bi"], a["bj"], a["bfam"], a["bd0"], a["pb_ok"], a["cb_ok"],
                    a["pb_fs"], a["pb_m"], a["pb_kap"], a["c_fs"], table, 1e-9, step, a["bforce"], a["btorque"],
                    a["brk_step"], a["brk_mode"], a["brk_xy"], a["released"])
        forces.append(-a["bforce"][0, 0])
    assert a["pb_ok"][0] == 1 and a["pb_kap"][0] > 1.0
    fn = -a["bforce"][0, 0]
    e = bond_strain_energy(x, a["r"], np.zeros(2, np.int64), a["bi"], a["bj"], a["bfam"], a["bd0"], a["pb_ok"], a["cb_ok"], a["pb_fs"],
                           a["pb_m"], a["pb_kap"], a["c_fs"], table)
    assert e == pytest.approx(0.5 * fn * xs[-1], rel=1e-9)
    # work put in = stored + released (the trapezoid of the steps against the bookkeeping)
    work = np.trapezoid(forces, np.concatenate(([0.0], xs)))
    assert work == pytest.approx(e + a["released"][0], rel=2e-3)
