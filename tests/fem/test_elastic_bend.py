"""Elastic three-point bending of the matrix-only bar against Timoshenko beam theory, and the
mesh-convergence rate of the force at a fixed pin travel.

Timoshenko (point load, point supports, plane stress, kappa = 5/6):
    1 / k = L^3 / (48 E I) + L / (4 kappa G h),  I = h^3 / 12 per mm of thickness
    -> 646.8 N/mm per mm for E = 13.8 GPa, nu = 0.3, L = 25, h = 6 mm.
Our bar is loaded through rigid pins in contact: the midspan gauge stiffness
(bottom face at midspan relative to the support contact points) is higher
than Timoshenko because the 2D elasticity solution of a short beam (L/h =
4.2) is stiffer than Timoshenko's point-load beam (about +2.4 %, Timoshenko
& Goodier, Theory of Elasticity, sec. 37) and because the bar rolls on the
supports, shortening the span as it deflects (+2 % at 0.3 mm). Measured:
+4.0 % at 0.3 mm travel on the h = 0.1 mm mesh. Stated tolerance: the gauge
stiffness lies between Timoshenko and Timoshenko + 6 %.
"""

import numpy as np
import pytest

from cases import get_layout
from fem.bend import run_bend

E, NU, L, H = 13800.0, 0.3, 25.0, 6.0


def timoshenko_stiffness():
    i = H**3 / 12.0
    g = E / (2 * (1 + NU))
    return 1.0 / (L**3 / (48 * E * i) + L / (4 * 5.0 / 6.0 * g * H))


def uniform(h):
    return dict(h_far=h, h_band=h, h_grain=h, h_contact=h, band_half_mm=3.0, grain_edge_segments=3)


def test_timoshenko_closed_form():
    assert timoshenko_stiffness() == pytest.approx(646.84, abs=0.01)


def test_gauge_stiffness_against_timoshenko(trial_params):
    res = run_bend(get_layout("matrix"), trial_params, "coarse", fracture=False, elastic_travel_mm=0.3)
    k = res.line_force_n_per_mm[-1] / res.gauge_mm[-1]
    kt = timoshenko_stiffness()
    assert kt < k < 1.06 * kt, f"gauge stiffness {k:.1f} N/mm vs Timoshenko {kt:.1f}"
    # the pin travel includes the contact indentation: softer than the gauge
    assert res.line_force_n_per_mm[-1] / res.travel_mm[-1] < k


@pytest.mark.slow
def test_force_converges_at_second_order(trial_params):
    """Uniform meshes h = 0.4, 0.2, 0.1 mm: the force at 0.3 mm travel converges with an
    observed order p = log2(|F1 - F2| / |F2 - F3|); P1 displacements converge at order 2
    (measured 2.4; the h = 0.05 mesh continues the sequence: 171.46, 178.26, 179.57, 179.78 N/mm)."""
    forces = []
    for h in (0.4, 0.2, 0.1):
        res = run_bend(get_layout("matrix"), trial_params, uniform(h), fracture=False, elastic_travel_mm=0.3)
        forces.append(res.line_force_n_per_mm[-1])
    f1, f2, f3 = forces
    p = np.log2(abs(f1 - f2) / abs(f2 - f3))
    assert 1.5 < p < 3.5, f"observed order {p:.2f} from forces {forces}"
    assert abs(f2 - f3) < abs(f1 - f2)
