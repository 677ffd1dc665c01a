"""Grain geometry, layout validation and the derived numbers."""

import math

import numpy as np
import pytest

from cases import Grain, Layout, LayoutError, Specimen
from cases.geometry import hexagon_vertices, polygon_gaps, surface_gaps


def test_hexagon_closed_forms():
    g = Grain(10.0, 3.0, 550.0, 0.0)
    d = 0.55
    assert g.perimeter_mm == pytest.approx(2 * math.sqrt(3) * d)
    assert g.area_mm2 == pytest.approx(math.sqrt(3) / 2 * d**2)
    v = g.vertices_mm()
    # angle 0: a vertex on +x, flats horizontal, so the height is d and the width 2R
    assert v[0] == pytest.approx([10.0 + d / math.sqrt(3), 3.0])
    assert v[:, 1].max() - v[:, 1].min() == pytest.approx(d)
    assert v[:, 0].max() - v[:, 0].min() == pytest.approx(2 * d / math.sqrt(3))
    # shoelace area and perimeter of the vertices agree with the formulas
    x, y = v.T
    assert 0.5 * (x @ np.roll(y, -1) - y @ np.roll(x, -1)) == pytest.approx(g.area_mm2)
    assert np.linalg.norm(np.roll(v, -1, 0) - v, axis=1).sum() == pytest.approx(g.perimeter_mm)


def _sampled_gap(P, Q, n=1200):
    """Independent estimate: distance between densely sampled boundaries (upper bound)."""
    def boundary(V):
        t = np.linspace(0, 1, n // 6, endpoint=False)
        return np.vstack([V[k] + t[:, None] * (V[(k + 1) % 6] - V[k]) for k in range(6)])
    a, b = boundary(P), boundary(Q)
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min()


def test_polygon_gap_against_sampling():
    rng = np.random.default_rng(7)
    for _ in range(20):
        c = rng.uniform(0, 1.5, (2, 2))
        V = hexagon_vertices(c[:, 0], c[:, 1], rng.uniform(0.2, 0.6, 2), rng.uniform(0, 60, 2))
        gap = polygon_gaps(V[:1], V[1:])[0]
        sampled = _sampled_gap(V[0], V[1])
        if gap < 0:
            from matplotlib.path import Path

            inside = Path(V[0]).contains_points(V[1]).any() or Path(V[1]).contains_points(V[0]).any()
            crossing = sampled < 5e-3
            assert inside or crossing
        else:
            assert gap == pytest.approx(sampled, abs=5e-3)


def test_surface_gap_of_a_hexagon():
    V = hexagon_vertices([1.0], [0.5], [0.55], [0.0])
    assert surface_gaps(V, 30.0, 6.0)[0] == pytest.approx(0.5 - 0.275)


def test_derived_numbers():
    sp = Specimen()
    grains = (Grain(5, 1, 550), Grain(8, 1, 550), Grain(8, 5, 380, 30))
    layout = Layout(sp, grains)
    assert layout.count == 3
    area = sum(math.sqrt(3) / 2 * d**2 for d in (0.55, 0.55, 0.38))
    assert layout.area_fraction == pytest.approx(area / 180.0)
    assert layout.concentration_pct == pytest.approx(area / 180.0 / 0.25 * 100)
    assert layout.l_total_mm == pytest.approx(2 * math.sqrt(3) * (0.55 + 0.55 + 0.38))
    assert layout.l_total_circle_mm == pytest.approx(math.pi * (0.55 + 0.55 + 0.38))
    np.testing.assert_allclose(layout.nearest_neighbour_mm(), [3.0, 3.0, 4.0])
    assert layout.tensile_face_distance_mm == 1.0
    assert Layout(sp, ()).tensile_face_distance_mm is None


@pytest.mark.parametrize("grains, fragment", [
    ((Grain(0.2, 3, 550),), "from the specimen surface"),
    ((Grain(15, 5.9, 550),), "from the specimen surface"),
    ((Grain(15, 3, 550), Grain(15.3, 3, 550)), "overlaps grain"),
    ((Grain(15, 3, 550), Grain(15.66, 3, 550)), "mm from grain"),
])
def test_layout_rejects_bad_grains(grains, fragment):
    with pytest.raises(LayoutError) as info:
        Layout(Specimen(), grains)
    assert fragment in str(info.value)
    assert "allowed" in str(info.value)


def test_gaps_are_configurable_and_surface_cut_allowed():
    close = (Grain(15, 3, 550), Grain(15.66, 3, 550))  # facing vertices 0.025 mm apart
    Layout(Specimen(), close, grain_gap_mm=0.0)
    Layout(Specimen(), (Grain(15, 5.9, 550),), allow_surface_cut=True)
    with pytest.raises(LayoutError, match="wholly outside"):
        Layout(Specimen(), (Grain(15, 7.0, 550),), allow_surface_cut=True)


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(length_mm=-1), "Specimen.length_mm = -1"),
    (dict(span_mm=40), "Specimen.span_mm = 40"),
    (dict(pin_radius_mm=3), "Specimen.pin_radius_mm = 3"),
    (dict(thickness_mm=float("nan")), "Specimen.thickness_mm"),
])
def test_specimen_validation(kwargs, fragment):
    with pytest.raises(LayoutError) as info:
        Specimen(**kwargs)
    assert fragment in str(info.value)


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(x_mm=float("inf"), y_mm=1, size_um=5), "Grain.x_mm"),
    (dict(x_mm=1, y_mm=1, size_um=-5), "Grain.size_um = -5"),
    (dict(x_mm=1, y_mm=1, size_um=50, props={"k": "strong"}), "Grain.props['k']"),
])
def test_grain_validation(kwargs, fragment):
    with pytest.raises(LayoutError) as info:
        Grain(**kwargs)
    assert fragment in str(info.value)


def test_trs_formula_and_inverse():
    sp = Specimen()
    # TRS = 3 F L / (2 b h^2): 1 kN on 12 x 6 mm over 25 mm
    assert sp.trs_mpa(1000.0) == pytest.approx(3 * 1000 * 25 / (2 * 12 * 36))
    assert sp.force_from_trs_n(sp.trs_mpa(1234.0)) == pytest.approx(1234.0)
    assert sp.trs_from_line_force_mpa(1000.0 / 12) == pytest.approx(sp.trs_mpa(1000.0))
    # Euler-Bernoulli: k = 48 E I / L^3 with I = b h^3 / 12; 13.8 GPa gives 9157.0 N/mm on this bar
    k = 48 * 13.8e3 * (12 * 6**3 / 12) / 25**3
    assert k == pytest.approx(9157.0, abs=0.1)
    assert sp.flexural_modulus_gpa(k) == pytest.approx(13.8)
    pins = sp.pin_centres_mm()
    assert pins["support_left"] == (2.5, -1.6) and pins["load"] == (15.0, 7.6)


def test_layout_dict_round_trip_and_hash():
    layout = Layout(Specimen(thickness_mm=10), (Grain(5, 1, 550, 12.5, {"interface_factor": 0.8}),), name="x")
    back = Layout.from_dict(layout.to_dict())
    assert back == layout
    assert back.content_hash() == layout.content_hash()
    moved = Layout(Specimen(thickness_mm=10), (Grain(5, 1.01, 550, 12.5, {"interface_factor": 0.8}),))
    assert moved.content_hash() != layout.content_hash()
    with pytest.raises(LayoutError, match="unknown field"):
        Layout.from_dict({**layout.to_dict(), "colour": "red"})
