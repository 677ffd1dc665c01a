import pytest


@pytest.fixture
def trial_params():
    """A complete parameter set for tests that must not depend on the calibrated file.

    Matrix E and nu: Table 1 (13.8 GPa) and a metal's 0.3; diamond: Table 2 (940 GPa, 0.095);
    strengths and energies: round numbers of the right order, not calibrated values."""
    return {
        "matrix": {"e_mpa": 13800.0, "nu": 0.3, "ft_mpa": 1000.0, "gc_n_per_mm": 30.0,
                   "nonlocal_length_mm": 0.25},
        "diamond": {"e_mpa": 940000.0, "nu": 0.095},
        "interface": {"k_n_per_mm3": 1e7, "normal_strength_mpa": 300.0, "shear_strength_mpa": 300.0,
                      "g1c_n_per_mm": 0.1, "g2c_n_per_mm": 0.1, "bk_eta": 1.45},
        "contact": {"penalty_factor": 10.0},
    }
