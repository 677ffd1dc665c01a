"""Elastic verification of the FEM's segments: with every interface intact and the bar loaded in its
elastic range, the segment/matrix stiffness ratio of the FEM (split mesh, penalty cohesive interfaces
K = 1e7 N/mm^3, pin contact, P1) matches a perfectly bonded elastic reference of the same layout
(:func:`fem.bonded.bonded_gauge_stiffness`: one conforming P2 mesh, flat load and support patches)
within 1 %.

Measured (coarse, shipped parameters, FEM to 0.15 mm pin travel, secant from the first step to the
last; reference P2 at coarse, which is within 0.04 % (matrix bar) and 0.18 % (dist-D1) of P2 at
default and moves the ratio by 0.14 %): dist-D1 ratio 1.2126 reference, 1.2112 FEM midspan gauge
(-0.12 %), 1.2061 FEM pin travel (-0.54 %); verify-30-40-c50 1.1814, 1.1824 (+0.08 %), 1.1755 (-0.50 %);
rows-4 1.2156, 1.2154 (-0.02 %), 1.2126 (-0.25 %). docs/validation-fem.md, Elastic verification.
"""

import numpy as np
import pytest

from cases import get_layout
from fem.bend import run_bend
from fem.bonded import bonded_gauge_stiffness
from fem.params import load

LAYOUTS = ("dist-D1", "verify-30-40-c50")


def _fem_elastic(layout, params):
    """(gauge, pin-travel) secant line stiffness of an elastic FEM bend to 0.15 mm, and the largest
    interface damage reached."""
    r = run_bend(layout, params, "coarse", elastic_travel_mm=0.15)
    f, g, d = (np.array(x) for x in (r.line_force_n_per_mm, r.gauge_mm, r.travel_mm))
    coh = r.model.coh_damage
    dmax = float(coh.max()) if coh is not None else 0.0
    return (f[-1] - f[1]) / (g[-1] - g[1]), (f[-1] - f[1]) / (d[-1] - d[1]), dmax


@pytest.mark.slow
def test_segment_matrix_stiffness_ratio_matches_bonded_reference():
    p = load(None)[0]
    ref_m = bonded_gauge_stiffness(get_layout("matrix"), p, "coarse")["k_line_n_per_mm2"]
    gauge_m, pin_m, _ = _fem_elastic(get_layout("matrix"), p)
    for name in LAYOUTS:
        lay = get_layout(name)
        ratio_ref = bonded_gauge_stiffness(lay, p, "coarse")["k_line_n_per_mm2"] / ref_m
        gauge, pin, dmax = _fem_elastic(lay, p)
        assert dmax == 0.0, f"{name}: an interface point was damaged in the elastic range (D = {dmax})"
        assert ratio_ref > 1.1  # the grains do stiffen the bar: the comparison has something to compare
        assert gauge / gauge_m == pytest.approx(ratio_ref, rel=0.01), name
        assert pin / pin_m == pytest.approx(ratio_ref, rel=0.01), name


def test_bonded_reference_matrix_bar_is_near_timoshenko():
    """The P2 reference of the matrix bar against beam theory: Timoshenko (point load, kappa 5/6) gives
    E h^3 / (L^3/4 + ...) per mm; the short bar (L/h = 4.2) with flat patches reads within +6 % of it
    (the FEM's own elastic regression band, docs/model-fem.md)."""
    p = load(None)[0]
    lay = get_layout("matrix")
    sp = lay.specimen
    e, nu = p["matrix"]["e_mpa"], p["matrix"]["nu"]
    g = e / (2 * (1 + nu))
    timo = 1.0 / (sp.span_mm**3 / (4.0 * e * sp.height_mm**3) + sp.span_mm / (4.0 * 5.0 / 6.0 * g * sp.height_mm))
    k = bonded_gauge_stiffness(lay, p, "coarse", order=1)["k_line_n_per_mm2"]
    assert timo < k < 1.06 * timo


def test_stiffness_window_ends_before_the_damage():
    """A planted curve: slope 1000 N/mm up to the damage onset at 1500 N, softer (400 N/mm) after it,
    peak 10 kN. The legacy 10-40 % secant reads the softening; the record's window does not."""
    from cases.result import ResultRecord, secant_stiffness, stiffness_window_forces

    d = np.concatenate((np.linspace(0, 1.5, 7), 1.5 + np.linspace(0, 21.25, 18)[1:]))
    f = np.where(d <= 1.5, 1000.0 * d, 1500.0 + 400.0 * (d - 1.5))
    assert f.max() == pytest.approx(10000.0)
    lo, hi = stiffness_window_forces(10000.0, onset_force_n=1500.0)
    assert (lo, hi) == (pytest.approx(375.0), pytest.approx(1500.0))  # onset below 20 % of the peak
    assert secant_stiffness(d, f, lo, hi) == pytest.approx(1000.0)
    assert secant_stiffness(d, f, 1000.0, 4000.0) < 0.8 * 1000.0  # the legacy band reads the damaged bar
    assert stiffness_window_forces(10000.0, None) == (pytest.approx(1000.0), pytest.approx(4000.0))
    assert stiffness_window_forces(10000.0, 3000.0) == (pytest.approx(1000.0), pytest.approx(3000.0))
    rec = dict(test="bend", solver="fem", case="matrix", resolution="coarse", layout_hash="x", thickness_mm=12.0)
    ResultRecord(**rec, stiffness_window={"lo_force_n": lo, "hi_force_n": hi, "rule": "r"})
    ResultRecord(**rec)  # a record without the window (the legacy 10-40 %) still reads
    with pytest.raises(ValueError, match="stiffness_window"):
        ResultRecord(**rec, stiffness_window={"lo_force_n": hi, "hi_force_n": lo})
