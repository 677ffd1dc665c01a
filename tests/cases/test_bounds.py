"""Issue 21: every input is bounded or refused; geometry checks scale.

The property tests throw spec strings and grain CSVs, valid and not, at the CLI's ``cases show`` (in
process): each either prints a layout whose derived numbers match the request, or exits 2 with a
message, within a time bound; never a traceback, a hang or a silently different layout.
"""

import json
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cases import get_layout
from cases.errors import CasesError, LayoutError, MeasuredDataError
from cases.generators import read_grains_csv
from cases.geometry import HexagonIndex, hexagon_vertices
from cases.layout import MAX_ANGLE_DEG, MAX_GRAINS, MIN_GRAIN_SIZE_UM, grain_count_for_concentration
from cases.measured import _parse_rows
from cases.specimen import Specimen
from compare.cli import main

#: seconds one `cases show` may take here: the process is warm, the largest layout (MAX_GRAINS grains by
#: random sequential addition) took under 5 s on the shared 2-core machine
TIME_BOUND_S = 15.0


def _show(capsys, spec: str):
    t0 = time.perf_counter()
    code = main(["cases", "show", "--json", spec])
    secs = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert secs < TIME_BOUND_S, (spec, secs)
    return code, out, err


number_text = st.one_of(
    st.integers(-5, 1200).map(str),
    st.sampled_from(["0", "1e308", "-1e308", "1e-9", "nan", "inf", "-inf", "1e3", "0.5", "abc", "", "5e5",
                     "100000", "10000", "550", "270", "10", "9.99"]),
    st.floats(allow_nan=False, allow_infinity=False, min_value=-1e4, max_value=1e4).map(repr),
)
KEYS = ["count", "conc_pct", "size_um", "seed", "angle_deg", "n_rows", "v_pitch_mm", "h_pitch_mm", "edge_mm",
        "surface_gap_mm", "grain_gap_mm", "h_um", "bogus", "550", "380", "270"]


@st.composite
def garbage_specs(draw):
    kind = draw(st.sampled_from(["matrix", "uniform", "random", "rows", "mix", "grit", "nonsense", ""]))
    items = draw(st.lists(st.tuples(st.sampled_from(KEYS), number_text), max_size=5))
    parts = [f"{k}={v}" for k, v in items]
    if parts and draw(st.booleans()):
        parts.insert(draw(st.integers(0, len(parts))), draw(st.sampled_from(["", " ", "=", "x", "count=="])))
    return kind + (":" + ",".join(parts) if parts or draw(st.booleans()) else "")


sizes = st.one_of(st.sampled_from([1e-9, 5, 9.99, 10, 50, 270, 380, 550, 2000, 5999, 6000, 10000]),
                  st.floats(10, 3000))
counts = st.one_of(st.integers(0, 120), st.sampled_from([1000, 1001, 100000]))
angles = st.one_of(st.floats(-400, 400), st.sampled_from([1e308, -1e308]))


@st.composite
def near_valid_specs(draw):
    """Specs a user might type: the required keys there, values at and beyond every bound."""
    kind = draw(st.sampled_from(["uniform", "random", "rows", "mix", "grit"]))
    p = {}
    if kind in ("uniform", "random", "rows"):
        if draw(st.booleans()):
            p["count"] = draw(counts)
        else:
            p["conc_pct"] = draw(st.one_of(st.floats(0, 500), st.sampled_from([0.01, 0.3, 399.9])))
        if draw(st.booleans()):
            p["size_um"] = draw(sizes)
    if kind == "rows":
        p["n_rows"] = draw(st.integers(1, 12))
    if kind == "mix":
        for size in draw(st.lists(sizes, min_size=1, max_size=3, unique=True)):
            p[f"{size:g}"] = draw(st.integers(0, 60))
    if kind == "grit":
        p["h_um"] = draw(st.floats(0, 800))
        if draw(st.booleans()):
            p["size_um"] = draw(sizes)
    if kind in ("random", "mix") and draw(st.booleans()):
        p["seed"] = draw(st.integers(0, 5))
    if draw(st.booleans()):
        p["angle_deg"] = draw(angles)
    if kind != "grit" and draw(st.booleans()):
        p[draw(st.sampled_from(["surface_gap_mm", "grain_gap_mm"]))] = draw(st.floats(0, 4))
    return kind + ":" + ",".join(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}" for k, v in p.items())


spec_strings = lambda: st.one_of(garbage_specs(), near_valid_specs())  # noqa: E731


def _check_matches_request(spec: str, s: dict) -> None:
    """The layout the CLI printed is what the spec asked for."""
    kind, _, rest = spec.partition(":")
    params = dict(p.split("=", 1) for p in rest.split(",")) if rest else {}
    assert s["count"] <= MAX_GRAINS
    assert 0 <= s["area_fraction"] < 1
    if kind == "matrix":
        assert s["count"] == 0
    if kind in ("uniform", "random", "rows") and "count" in params:
        assert s["count"] == int(params["count"])
    if kind in ("uniform", "random", "rows") and "conc_pct" in params:
        size = float(params.get("size_um", 550))
        want = grain_count_for_concentration(float(params["conc_pct"]), size, Specimen())
        assert s["count"] == want
        assert (want == 0) == (float(params["conc_pct"]) == 0)     # never 0 grains for a recipe asking for some
    if kind in ("uniform", "random", "rows"):
        size = float(params.get("size_um", 550))
        assert set(s["sizes_um"]) <= {f"{size:g}"}
    if kind == "mix":
        want = {f"{float(k):g}": int(v) for k, v in params.items() if k not in ("seed", "angle_deg",
                                                                             "surface_gap_mm", "grain_gap_mm")}
        assert s["sizes_um"] == {k: v for k, v in want.items() if v > 0}
    if kind == "grit":
        assert s["count"] == 1


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(spec_strings())
def test_any_spec_gives_the_layout_asked_for_or_exit_2(capsys, spec):
    code, out, err = _show(capsys, spec)
    assert code in (0, 2), (spec, code, err)
    if code == 2:
        assert err.startswith("dtrs: error: ") and len(err) > 20 and "Traceback" not in err
        assert out == ""
        return
    _check_matches_request(spec, json.loads(out))


csv_cell = st.one_of(st.floats(-2, 32, allow_nan=False).map(repr),
                     st.sampled_from(["", "x", "nan", "inf", "1e308", "550", "400", "5", "0", "-1", "1e-9"]))


@st.composite
def grain_csvs(draw):
    header = draw(st.lists(st.sampled_from(["x_mm", "y_mm", "size_um", "angle_deg", "k", "x_mm"]), min_size=0,
                           max_size=6))
    if draw(st.booleans()):
        header = ["x_mm", "y_mm", "size_um", "angle_deg"] + header[:1]
    rows = draw(st.lists(st.lists(csv_cell, min_size=len(header), max_size=len(header) + (1 if draw(st.booleans())
                                                                                            else 0)), max_size=6))
    return "\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(grain_csvs())
def test_any_grain_csv_gives_its_grains_or_exit_2(capsys, tmp_path, text):
    path = tmp_path / "g.csv"
    path.write_text(text)
    code, out, err = _show(capsys, f"file:{path}")
    assert code in (0, 2), (text, code, err)
    if code == 2:
        assert err.startswith("dtrs: error: ") and "Traceback" not in err and out == ""
        return
    s = json.loads(out)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    header = lines[0].split(",")
    assert len(header) == len(set(header))                      # a duplicated column is refused
    assert s["count"] == len(lines) - 1
    sizes = sorted(float(ln.split(",")[header.index("size_um")]) for ln in lines[1:])
    assert sorted(float(k) for k, v in s["sizes_um"].items() for _ in range(v)) == sizes


# ------------------------------------------------------------------ each bound
def test_bounds_below_every_solver_level():
    """MIN_GRAIN_SIZE_UM is below what the finest level of each solver resolves, so the cases layer never
    refuses a grain a solver could run; the solvers refuse what their own level cannot."""
    from dem.packing import RESOLUTIONS as DEM_LEVELS
    from fem.mesh import RESOLUTIONS as FEM_LEVELS

    finest_disc_um = min(2 * v["mean_radius_mm"] for v in DEM_LEVELS.values()) * 1e3
    finest_element_um = min(v["h_grain"] for v in FEM_LEVELS.values()) * 1e3
    assert MIN_GRAIN_SIZE_UM < min(finest_disc_um, finest_element_um)


@pytest.mark.parametrize("solver, fragment", [("dem", "the DEM at coarse (discs of 0.2 mm"),
                                              ("fem", "the FEM at coarse (elements of 0.12 mm")])
def test_each_solver_refuses_grains_its_level_cannot_resolve(solver, fragment):
    import importlib

    api = importlib.import_module(f"{solver}.api")
    layout = get_layout("random:count=3,size_um=100,seed=1")
    with pytest.raises(ValueError, match=r"size_um = 100; " + fragment.replace("(", r"\(").replace(".", r"\.")):
        api.run(layout, test="bend", resolution="coarse", progress=False, vtk=False)


@pytest.mark.parametrize("text, fragment", [
    ("x_mm,y_mm,size_um,angle_deg,x_mm\n10,3,550,0,12\n", "column(s) ['x_mm'] given more than once"),
    ("x_mm,y_mm,size_um,angle_deg\n10,3,550,1e308\n", "Grain.angle_deg = 1e+308: allowed -360 .. 360"),
    ("x_mm,y_mm,size_um,angle_deg\n10,3,5,0\n", "Grain.size_um = 5.0: allowed >= MIN_GRAIN_SIZE_UM"),
])
def test_grain_csv_refusals(tmp_path, text, fragment):
    path = tmp_path / "g.csv"
    path.write_text(text)
    with pytest.raises(LayoutError) as info:
        read_grains_csv(path)
    assert fragment in str(info.value)


def test_binary_and_oversize_grain_files_are_named(tmp_path):
    blob = tmp_path / "picture.png"
    blob.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)))
    with pytest.raises(LayoutError, match=r"'.*picture\.png' is not a text CSV \(it holds NUL bytes"):
        read_grains_csv(blob)
    latin = tmp_path / "latin.csv"
    latin.write_bytes("x_mm,y_mm,size_um,angle_deg # \xe9\n".encode("latin-1"))
    with pytest.raises(LayoutError, match=r"'.*latin\.csv' is not UTF-8 text"):
        read_grains_csv(latin)
    many = tmp_path / "many.csv"
    many.write_text("x_mm,y_mm,size_um,angle_deg\n" + "15,3,550,0\n" * (MAX_GRAINS + 1))
    with pytest.raises(LayoutError, match=f"{MAX_GRAINS + 1} grain rows; allowed at most MAX_GRAINS"):
        read_grains_csv(many)


def test_a_10000_grain_csv_is_refused_at_once(tmp_path):
    """The issue's case: a valid 10,000-grain layout was accepted and the FEM then meshed for minutes."""
    xs, ys = np.meshgrid(np.linspace(0.2, 29.8, 250), np.linspace(0.2, 5.8, 40))
    path = tmp_path / "g.csv"
    rows = "".join(f"{x},{y},20,0\n" for x, y in zip(xs.ravel(), ys.ravel()))
    path.write_text("x_mm,y_mm,size_um,angle_deg\n" + rows)
    t0 = time.perf_counter()
    with pytest.raises(LayoutError, match="MAX_GRAINS = 1000"):
        read_grains_csv(path)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("row, fragment", [
    ("matrix,trs_mpa,-5,,,", "trs_mpa = -5: allowed (0, inf) MPa"),
    ("matrix,nu,7,,,", "nu = 7: allowed (-1, 0.5) -"),
    ("conc-50,d_trs_pct,250,,,", "d_trs_pct = 250: allowed [-100, 100] %"),
    ("conc-50,count,8.5,,,", "count = 8.5: allowed a whole number"),
])
def test_measured_values_outside_their_physical_range_are_refused(row, fragment):
    with pytest.raises(MeasuredDataError) as info:
        _parse_rows("case,quantity,value,std,n,note\n" + row + "\n", "m.csv")
    assert fragment in str(info.value) and "m.csv line 2, column 'value'" in str(info.value)


def test_two_means_of_one_case_warn_several_specimens_do_not():
    head = "case,quantity,value,std,n,note\n"
    with pytest.warns(UserWarning, match=r"m.csv line 3: a second mean of trs_mpa for case 'matrix'"):
        rows = _parse_rows(head + "matrix,trs_mpa,1100,30,5,\nmatrix,trs_mpa,1150,20,4,\n", "m.csv")
    assert len(rows) == 2
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _parse_rows(head + "matrix,trs_mpa,1100,,1,\nmatrix,trs_mpa,1150,,1,\nmatrix,trs_mpa,1120,,,\n", "m.csv")


# ---------------------------------------------------------------- spatial index
def test_hexagon_index_agrees_with_a_brute_force_test():
    rng = np.random.default_rng(3)
    n = 200
    verts = hexagon_vertices(rng.uniform(0, 30, n), rng.uniform(0, 6, n), rng.uniform(0.05, 0.6, n),
                             rng.uniform(0, 60, n))
    pts = np.column_stack((rng.uniform(0, 30, 2000), rng.uniform(0, 6, 2000)))
    got = HexagonIndex(verts).containing(pts) >= 0
    d = np.roll(verts, -1, axis=1) - verts                                   # (n, 6, 2)
    r = pts[:, None, None, :] - verts[None]                                  # (m, n, 6, 2)
    inside = np.all(d[None, ..., 0] * r[..., 1] - d[None, ..., 1] * r[..., 0] > 1e-12, axis=2).any(axis=1)
    assert got.sum() > 100
    np.testing.assert_array_equal(got, inside)


def test_fem_mesh_boundary_check_scales_with_the_grain_count():
    """fem/mesh.py's outer-face check (inside_any_grain) looped over every grain in Python for every face
    piece; it now asks the k-d tree index. The PSLG of the largest layout allowed is built in bounded time."""
    from fem.mesh import RESOLUTIONS, _pslg

    layout = get_layout(f"random:count={MAX_GRAINS},size_um=60,seed=4")
    t0 = time.perf_counter()
    pts, segs, regions, cut = _pslg(layout, RESOLUTIONS["coarse"])
    secs = time.perf_counter() - t0
    assert len(regions) == MAX_GRAINS + 1 and cut == []
    assert secs < 10.0, secs


def test_angle_and_count_bounds_are_the_ones_documented():
    assert MAX_ANGLE_DEG == 360.0 and MAX_GRAINS == 1000
    with pytest.raises(CasesError, match="allowed -360 .. 360"):
        get_layout("grit:h_um=230,angle_deg=400")
    assert math.isclose(get_layout("grit:h_um=230,angle_deg=-359").grains[0].angle_deg, -359)
