"""Crack-band law: strength, the regularised energy, and the AT1 length scale of the issue."""

import numpy as np
import pytest

from fem.models import at1_length_scale_mm, crack_band_exponential, rankine_equivalent_strain


def test_crack_band_dissipates_gc_over_the_band_width():
    """Uniaxial strain history on one element of width h: the energy dissipated per crack area,
    h * (integral(sigma d eps) - stored), equals Gc for every admissible h (the regularisation)."""
    law = crack_band_exponential(e_mpa=13800.0, ft_mpa=1000.0, gc_n_per_mm=10.0)
    for h in (0.03, 0.1, 0.25):
        eps_s = law.softening_strain(h)
        eps = np.linspace(0.0, law.kappa0 + 12 * eps_s, 400001)
        d = law.damage(eps, eps_s)
        sig = (1 - d) * law.e_mpa * eps
        assert sig.max() == pytest.approx(1000.0, rel=1e-3)
        # dissipated = work - the energy still stored elastically (d is capped at d_max < 1)
        stored = 0.5 * (1 - d[-1]) * law.e_mpa * eps[-1] ** 2
        energy = h * (np.trapezoid(sig, eps) - stored)
        assert energy == pytest.approx(10.0, rel=2e-3)


def test_crack_band_rejects_elements_that_would_snap_back():
    law = crack_band_exponential(13800.0, 1000.0, 10.0)
    assert law.max_element_size_mm() == pytest.approx(2 * 13800 * 10 / 1000**2)
    with pytest.raises(ValueError, match="exceeds the limit"):
        law.softening_strain(0.3)


def test_damage_derivative_matches_finite_difference():
    law = crack_band_exponential(13800.0, 1000.0, 10.0)
    eps_s = law.softening_strain(0.1)
    k = np.linspace(1.01 * law.kappa0, 3 * law.kappa0, 7)
    fd = (law.damage(k + 1e-9, eps_s) - law.damage(k - 1e-9, eps_s)) / 2e-9
    np.testing.assert_allclose(law.damage_derivative(k, eps_s), fd, rtol=1e-5)


def test_rankine_is_the_major_principal_stress():
    s = np.array([[100.0, 0.0, 0.0], [0.0, -50.0, 0.0], [0.0, 0.0, 30.0], [-10.0, -10.0, 0.0]])
    np.testing.assert_allclose(rankine_equivalent_strain(s, 1000.0), [0.1, 0.0, 0.03, 0.0])


def test_at1_length_scale_with_table1_numbers():
    """Issue 4: l = 3 Gc E / (8 sigma_c^2) with E = 13.8 GPa, sigma_c = 1120 MPa is tiny unless Gc is
    metal-like: 1 kJ/m^2 gives 4.1 um, 10 kJ/m^2 41 um (elements of ~l/5 would be needed in the
    whole crack region), which is why fem uses a crack band (docs/model-fem.md)."""
    assert at1_length_scale_mm(1.0, 13800.0, 1120.0) == pytest.approx(4.126e-3, rel=1e-3)
    assert at1_length_scale_mm(10.0, 13800.0, 1120.0) == pytest.approx(4.126e-2, rel=1e-3)
