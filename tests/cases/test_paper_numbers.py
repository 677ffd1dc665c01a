"""Derived numbers of the catalogue against the paper's (Chen et al. 2018,
Materials 11(6):1048). The paper's figures are shipped in
cases/data/paper_pfc2d.csv; tolerances state how far the paper is from its
own definitions (see docs/user-guide.md), never how far we tuned.
"""

import math

import numpy as np
import pytest

from cases import Specimen, get_layout
from cases.layout import grain_count_for_concentration
from cases.measured import lookup, paper_pfc2d

PFC = paper_pfc2d()


def paper(case, quantity):
    row = lookup(PFC, case, quantity)
    assert row is not None, (case, quantity)
    return row.value


@pytest.mark.parametrize("case", ["conc-25", "conc-50", "conc-75", "conc-100", "size-550", "size-380", "size-270"])
def test_catalogue_cases_carry_the_papers_counts(case):
    assert get_layout(case).count == paper(case, "count")


@pytest.mark.parametrize("pct", [25, 75, 100])
def test_concentration_gives_the_papers_count(pct):
    # 2D area fraction of hexagons (sqrt(3)/2 d^2) in 30 x 6 mm, 100 % = 25 vol %
    assert grain_count_for_concentration(pct, 550, Specimen()) == paper(f"conc-{pct}", "count")


def test_conc_50_count_is_the_papers_inconsistency():
    # 50 % gives 86 grains by the same rule that gives 43/129/172; the paper says 88
    assert grain_count_for_concentration(50, 550, Specimen()) == 86
    assert get_layout("conc-50").concentration_pct == pytest.approx(51.2, abs=0.05)


@pytest.mark.parametrize("size", [550, 380, 270])
def test_size_series_counts_within_the_papers_overshoot(size):
    # the paper's size-series counts lie 1-2.5 % above what 25 % gives
    ours = grain_count_for_concentration(25, size, Specimen())
    theirs = paper(f"size-{size}", "count")
    assert 0 <= theirs - ours <= math.ceil(0.025 * theirs)


@pytest.mark.parametrize("case", ["conc-25", "conc-50", "conc-75", "conc-100", "size-550", "size-380", "size-270"])
def test_paper_l_total_is_close_to_n_pi_d(case):
    layout = get_layout(case)
    theirs = paper(case, "l_total_mm")
    assert layout.l_total_circle_mm == pytest.approx(theirs, rel=0.04)
    # the true hexagon perimeter is 6-12 % longer than the paper's figure
    assert 1.0 < layout.l_total_mm / theirs < 1.13


def test_l_total_scales_linearly_with_concentration():
    l = np.array([get_layout(f"conc-{p}").l_total_mm for p in (25, 50, 75, 100)])
    n = np.array([43, 88, 129, 172])
    np.testing.assert_allclose(l / n, 2 * math.sqrt(3) * 0.55, rtol=1e-12)


@pytest.mark.parametrize("k, tol", [(1, 0.7), (2, 0.5), (4, 0.5)])
def test_table6_concentrations(k, tol):
    assert get_layout(f"mix-S{k}").concentration_pct == pytest.approx(paper(f"mix-S{k}", "concentration_pct"), abs=tol)


def test_table6_s3_is_inconsistent_in_the_paper():
    # 23 x 550 + 32 x 380 + 37 x 270 um hexagons give 27.5 %, the paper prints 29.7 %
    ours = get_layout("mix-S3").concentration_pct
    assert ours == pytest.approx(27.47, abs=0.01)
    assert paper("mix-S3", "concentration_pct") - ours > 2.0


def test_table6_counts_and_equal_l_total():
    for k, counts in enumerate(({380: 92}, {550: 29, 380: 31, 270: 32}, {550: 23, 380: 32, 270: 37},
                                {550: 43, 270: 49}), start=1):
        layout = get_layout(f"mix-S{k}")
        assert layout.sizes_um == dict(sorted({float(s): n for s, n in counts.items()}.items(), reverse=True))
        assert layout.count == 92
        # the paper's "110 mm for all four" holds to 6 % under its circle convention
        assert layout.l_total_circle_mm == pytest.approx(paper(f"mix-S{k}", "l_total_mm"), rel=0.06)


# Fig. 11: vertical pitch V, horizontal pitch H, edge distance L for 3..6 rows
FIG11 = {3: (2.0, 1.04, 1.0), 4: (1.5, 1.36, 0.75), 5: (1.2, 1.67, 0.6), 6: (1.0, 2.0, 0.5)}


@pytest.mark.parametrize("n_rows", sorted(FIG11))
def test_fig11_pitches_and_edge_distance(n_rows):
    v_pitch, h_pitch, edge = FIG11[n_rows]
    layout = get_layout(f"rows-{n_rows}")
    c = layout.centres_mm()
    ys = np.unique(np.round(c[:, 1], 9))
    assert len(ys) == n_rows
    np.testing.assert_allclose(np.diff(ys), v_pitch, atol=1e-9)
    assert layout.tensile_face_distance_mm == pytest.approx(edge, abs=1e-9)
    assert layout.specimen.height_mm - ys.max() == pytest.approx(edge, abs=1e-9)
    pitches = [np.diff(np.sort(c[np.isclose(c[:, 1], y), 0])).mean() for y in ys]
    # the paper rounds to 0.01 mm, and 90 grains in 3 rows cannot sit at 1.04 mm (29 x 1.04 > 30 mm)
    assert np.mean(pitches) == pytest.approx(h_pitch, abs=0.05)
    assert layout.count == 90


def test_distribution_d3_d4_are_rows_3_and_6():
    assert get_layout("dist-D3").to_dict()["grains"] == get_layout("rows-3").to_dict()["grains"]
    assert get_layout("dist-D4").tensile_face_distance_mm == pytest.approx(0.5)
    assert get_layout("dist-D2").to_dict()["grains"] == get_layout("random-a").to_dict()["grains"]
