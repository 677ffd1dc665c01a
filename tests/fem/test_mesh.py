"""Mesh from a Layout: tagged grains, split interfaces, refinement levels."""

import numpy as np
import pytest

from cases import get_layout
from fem.mesh import RESOLUTIONS, build_mesh, check_resolution, edge_segments


@pytest.fixture(scope="module")
def seg():
    layout = get_layout("random:count=12,size_um=550,seed=4")
    return layout, build_mesh(layout, "coarse")


def test_grain_areas_match_the_hexagons(seg):
    layout, fm = seg
    p, t = fm.mesh.p, fm.mesh.t
    a = 0.5 * np.abs((p[0, t[1]] - p[0, t[0]]) * (p[1, t[2]] - p[1, t[0]])
                     - (p[0, t[2]] - p[0, t[0]]) * (p[1, t[1]] - p[1, t[0]]))
    for i, g in enumerate(layout.grains):
        assert a[fm.grain_of_element == i].sum() == pytest.approx(g.area_mm2, rel=1e-9)
    assert a.sum() == pytest.approx(layout.specimen.area_mm2, rel=1e-12)


def test_interfaces_are_split_and_cover_every_perimeter(seg):
    layout, fm = seg
    itf = fm.interface
    p = fm.mesh.p
    # grain-side copies coincide with the matrix nodes but are different nodes
    np.testing.assert_allclose(p[:, itf.nodes[:, 0]], p[:, itf.nodes[:, 2]], atol=1e-12)
    assert np.all(itf.nodes[:, 0] != itf.nodes[:, 2])
    per_grain = np.bincount(itf.grain, weights=itf.length_mm)
    np.testing.assert_allclose(per_grain, [g.perimeter_mm for g in layout.grains], rtol=1e-9)
    # normals point out of the grain
    mid = 0.5 * (p[:, itf.nodes[:, 0]] + p[:, itf.nodes[:, 1]]).T
    c = layout.centres_mm()[itf.grain]
    assert np.all(np.sum((mid - c) * itf.normal, axis=1) > 0)
    # grain elements use only grain-side nodes: no node is shared across an interface
    gn = np.unique(fm.mesh.t[:, fm.grain_of_element >= 0])
    mn = np.unique(fm.mesh.t[:, fm.grain_of_element < 0])
    assert np.intersect1d(gn, mn).size == 0


def test_refinement_levels_order_and_band(seg):
    layout, _ = seg
    n = [build_mesh(layout, r).stats["triangles"] for r in ("coarse", "default")]
    assert n[0] < n[1]
    fm = build_mesh(get_layout("matrix"), "coarse")
    h = fm.element_size_mm()
    cen = fm.mesh.p[:, fm.mesh.t].mean(axis=1)
    band = np.abs(cen[0] - 15.0) < RESOLUTIONS["coarse"]["band_half_mm"] - 0.3
    assert h[band].max() < 1.6 * RESOLUTIONS["coarse"]["h_band"]
    assert h[~band].max() > 2 * RESOLUTIONS["coarse"]["h_band"]


def test_grit_block_has_the_exposed_grain():
    layout = get_layout("grit-h230")
    fm = build_mesh(layout, "coarse")
    assert fm.mesh.p[1].max() == pytest.approx(layout.specimen.height_mm + 0.23, abs=1e-9)
    assert fm.stats["cut_grains"] == [0]
    # interface only on the embedded part: shorter than the full perimeter
    assert 0 < fm.interface.length_mm.sum() < layout.grains[0].perimeter_mm


def test_bad_resolution_is_a_value_error():
    with pytest.raises(ValueError, match="allowed"):
        check_resolution("ultra")


def test_interface_elements_have_the_level_length_whatever_the_grain_size():
    # a hexagon of size s (across flats) has edges s / sqrt(3): 0.3175 mm at 550 um, 0.156 mm at 270 um
    edge_550, edge_270 = 0.55 / np.sqrt(3), 0.27 / np.sqrt(3)
    per_edge = {r: (edge_segments(edge_550, RESOLUTIONS[r]), edge_segments(edge_270, RESOLUTIONS[r]))
                for r in RESOLUTIONS}
    assert per_edge == {"coarse": (3, 3), "default": (12, 6), "fine": (20, 10)}
    for r, (n550, n270) in per_edge.items():
        assert edge_550 / n550 <= RESOLUTIONS[r]["h_interface_mm"] + 1e-12
        assert edge_270 / n270 <= RESOLUTIONS[r]["h_interface_mm"] + 1e-12
    # a size dict without the length splits by the count alone (the grit block, bench/fem_refine.py +eK)
    counted = {k: v for k, v in RESOLUTIONS["default"].items() if k != "h_interface_mm"} | {"grain_edge_segments": 7}
    assert edge_segments(edge_550, counted) == 7
    # the mesh carries it: the Table 5 segment's interface elements at default are at most 0.027 mm long
    fm = build_mesh(get_layout("verify-30-40-c50"), "default")
    assert fm.interface.length_mm.max() <= RESOLUTIONS["default"]["h_interface_mm"] + 1e-9
