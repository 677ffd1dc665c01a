"""Generators: deterministic by seed, never overlapping, clear errors."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cases import LayoutError, PackingError, Specimen, get_layout
from cases import generators as gen
from cases.geometry import polygon_gaps, surface_gaps


def assert_valid_brute_force(layout):
    """Check every pair (no KD-tree pre-filter) and every grain against the faces."""
    V = layout.vertices_mm()
    n = len(V)
    if n >= 2:
        i, j = np.array(list(itertools.combinations(range(n), 2))).T
        assert polygon_gaps(V[i], V[j]).min() >= layout.grain_gap_mm - 1e-9
    if n:
        sp = layout.specimen
        assert surface_gaps(V, sp.length_mm, sp.height_mm).min() >= layout.surface_gap_mm - 1e-9


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(0, 120), size=st.sampled_from([270.0, 380.0, 550.0]))
def test_random_never_overlaps_and_is_deterministic(seed, count, size):
    a = gen.random(count=count, size_um=size, seed=seed)
    b = gen.random(count=count, size_um=size, seed=seed)
    assert a.to_dict() == b.to_dict()
    assert a.count == count
    assert_valid_brute_force(a)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), counts=st.tuples(st.integers(0, 40), st.integers(0, 40), st.integers(0, 40)))
def test_mixed_never_overlaps(seed, counts):
    layout = gen.mixed(dict(zip((550.0, 380.0, 270.0), counts)), seed=seed)
    assert layout.count == sum(counts)
    assert_valid_brute_force(layout)


def test_different_seeds_differ():
    assert gen.random(count=20, seed=1).to_dict() != gen.random(count=20, seed=2).to_dict()


@pytest.mark.parametrize("count", [1, 10, 43, 90, 172])
def test_uniform_is_even_and_valid(count):
    layout = gen.uniform(count=count, size_um=550)
    assert layout.count == count
    assert_valid_brute_force(layout)
    nn = layout.nearest_neighbour_mm() if count > 1 else np.array([1.0])
    # an even spread: nearest-neighbour distances vary little, unlike a random packing
    assert nn.std() / nn.mean() < 0.15
    if count > 10:
        rnd = gen.random(count=count, size_um=550, seed=0).nearest_neighbour_mm()
        assert nn.min() > rnd.min()


def test_uniform_beats_rows_on_spacing_for_90():
    uni = get_layout("dist-D1").nearest_neighbour_mm().min()
    for n_rows in (3, 4, 5, 6):
        assert uni >= get_layout(f"rows-{n_rows}").nearest_neighbour_mm().min() - 1e-9


def test_random_packing_error_is_clear():
    with pytest.raises(PackingError) as info:
        gen.random(conc_pct=175, size_um=550, seed=0, max_attempts=256)
    msg = str(info.value)
    assert "placed" in msg and "of" in msg and "lower the count or conc_pct" in msg
    # above random sequential addition's jamming fraction the request is refused before any try
    with pytest.raises(PackingError, match="jams at 0.547"):
        gen.random(conc_pct=300, size_um=550, seed=0, max_attempts=256)


def test_count_or_concentration_exactly_one():
    with pytest.raises(LayoutError, match="exactly one of count and conc_pct"):
        gen.random(count=3, conc_pct=5)
    with pytest.raises(LayoutError, match="exactly one of count and conc_pct"):
        gen.uniform()


def test_rows_explicit_pitches():
    layout = gen.rows(n_rows=2, count=10, v_pitch_mm=2.0, h_pitch_mm=1.5, size_um=380)
    ys = np.unique(layout.centres_mm()[:, 1])
    np.testing.assert_allclose(ys, [2.0, 4.0])
    xs = np.sort(layout.centres_mm()[layout.centres_mm()[:, 1] == 2.0, 0])
    np.testing.assert_allclose(np.diff(xs), 1.5)
    assert xs.mean() == pytest.approx(15.0)
    layout = gen.rows(n_rows=3, count=9, edge_mm=1.5)
    np.testing.assert_allclose(np.unique(layout.centres_mm()[:, 1]), [1.5, 3.0, 4.5])


def test_rows_that_do_not_fit_are_rejected():
    with pytest.raises(LayoutError, match="from the specimen surface"):
        gen.rows(n_rows=3, count=9, edge_mm=0.1)
    with pytest.raises(LayoutError, match="overlaps grain|mm from grain"):
        gen.rows(n_rows=1, count=20, size_um=550, h_pitch_mm=0.6)


def test_csv_round_trip(tmp_path):
    layout = get_layout("mix-S2")
    layout = type(layout)(layout.specimen, tuple(g.with_props(interface_factor=0.5 + 0.01 * k)
                                                  for k, g in enumerate(layout.grains)))
    path = gen.write_grains_csv(layout, tmp_path / "grains.csv")
    back = get_layout(f"file:{path}")
    assert [g.to_dict() for g in back.grains] == [g.to_dict() for g in layout.grains]
    rel = get_layout("file:grains.csv", base_dir=tmp_path)
    assert rel.count == layout.count


@pytest.mark.parametrize("text, fragment", [
    ("# only a comment\n", "no header line"),
    ("x_mm,y_mm,size_um\n1,1,550\n", "missing column(s) ['angle_deg']"),
    ("x_mm,y_mm,size_um,angle_deg\n1,1,550\n", "line 2: 3 fields, the header has 4"),
    ("x_mm,y_mm,size_um,angle_deg\n# c\n1,1,abc,0\n", "line 3, column 'size_um': 'abc' is not a number"),
    ("x_mm,y_mm,size_um,angle_deg\n1,1,-550,0\n", "line 2: Grain.size_um"),
])
def test_csv_errors_name_line_and_column(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LayoutError) as info:
        get_layout(f"file:{path}")
    assert fragment in str(info.value)


def test_csv_missing_file():
    with pytest.raises(LayoutError, match="does not exist"):
        get_layout("file:/no/such/grains.csv")


def test_csv_vertex_convention(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text("# one grain\nx_mm,y_mm,size_um,angle_deg\n15,3,550,90\n")
    v = get_layout(f"file:{path}").vertices_mm()[0]
    # angle 90: vertex 0 straight above the centre, vertex 1 at 150 deg
    assert v[0] == pytest.approx([15.0, 3.0 + 0.55 / np.sqrt(3)])
    assert np.degrees(np.arctan2(v[1, 1] - 3.0, v[1, 0] - 15.0)) == pytest.approx(150.0)


def test_grit_exposure():
    for h in (230.0, 280.0):
        layout = get_layout(f"grit:h_um={h:g}")
        lo, hi = layout.grains[0].extent_y_mm()
        assert hi - layout.specimen.height_mm == pytest.approx(h * 1e-3)
        assert layout.specimen.thickness_mm == pytest.approx(0.55)
    with pytest.raises(LayoutError, match="h_um"):
        gen.grit(h_um=600)


def test_grit_exposure_is_the_top_of_the_rotated_grain():
    # at 30 deg a vertex points up: the top is the circumradius d/sqrt(3) above the centre
    layout = gen.grit(h_um=230.0, angle_deg=30.0)
    g = layout.grains[0]
    assert g.extent_y_mm()[1] - layout.specimen.height_mm == pytest.approx(0.230)
    assert layout.specimen.height_mm - g.y_mm == pytest.approx(0.55 / np.sqrt(3) - 0.230)
    with pytest.raises(LayoutError, match="angle_deg"):
        gen.grit(h_um=230.0, angle_deg=float("nan"))


def test_grit_orientation_set_keeps_exposure_over_one_period():
    from cases.catalogue import grit_orientation_set
    from cases.errors import SpecError
    layouts = grit_orientation_set("grit-h280")
    assert [lay.grains[0].angle_deg for lay in layouts] == list(gen.GRIT_ANGLES_DEG)
    assert len(set(lay.content_hash for lay in layouts)) == len(layouts)
    for lay in layouts:
        assert lay.grains[0].extent_y_mm()[1] - lay.specimen.height_mm == pytest.approx(0.280)
    assert [lay.grains[0].angle_deg for lay in grit_orientation_set("grit:h_um=230", (0, 30))] == [0.0, 30.0]
    with pytest.raises(SpecError, match="grit"):
        grit_orientation_set("conc-50")


def test_every_catalogue_case_builds():
    from cases import CASES

    for name in CASES:
        layout = get_layout(name)
        assert layout.name == name
        if not layout.allow_surface_cut:
            assert_valid_brute_force(layout)
