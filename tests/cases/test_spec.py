"""The spec grammar: round trips and every error path."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cases import ParsedSpec, SpecError, format_spec, get_layout, parse_spec
from cases.layout import MAX_ANGLE_DEG, MAX_GRAINS, MIN_GRAIN_SIZE_UM
from cases.spec import KINDS

finite = st.floats(min_value=0.001, max_value=1e4, allow_nan=False, allow_infinity=False)
small_int = st.integers(min_value=0, max_value=10_000)
# the bounds a spec must keep (cases/layout.py): sizes, counts (a mix of up to four sizes), angles
size = st.floats(min_value=MIN_GRAIN_SIZE_UM, max_value=1e4, allow_nan=False, allow_infinity=False)
count = st.integers(min_value=0, max_value=MAX_GRAINS // 4)
angle = st.floats(min_value=-MAX_ANGLE_DEG, max_value=MAX_ANGLE_DEG, allow_nan=False)


@st.composite
def parsed_specs(draw):
    kind = draw(st.sampled_from([k for k in KINDS if k != "file"]))
    params = {}
    if kind in ("uniform", "random", "rows"):
        if draw(st.booleans()):
            params["count"] = draw(count)
        else:
            params["conc_pct"] = draw(finite)
    if kind == "rows":
        params["n_rows"] = draw(st.integers(1, 50))
    if kind == "grit":
        params["h_um"] = draw(finite)
    if kind == "mix":
        sizes = draw(st.lists(size, min_size=1, max_size=4, unique=True))
        params.update({float(s): draw(count) for s in sizes})
    for key, typ in KINDS[kind].items():
        if key in params or key in ("count", "conc_pct", "n_rows", "h_um"):
            continue
        if draw(st.booleans()):
            params[key] = (draw(small_int) if typ == "integer" else draw(size) if key == "size_um"
                           else draw(angle) if key == "angle_deg" else draw(finite))
    return ParsedSpec(kind, params)


@settings(max_examples=300, deadline=None)
@given(parsed_specs())
def test_format_then_parse_round_trips(spec):
    text = format_spec(spec)
    back = parse_spec(text)
    assert back.kind == spec.kind
    assert back.params == spec.params
    assert format_spec(back) == text


def test_file_spec_round_trips():
    assert format_spec(parse_spec("file:some dir/grains.csv")) == "file:some dir/grains.csv"


@pytest.mark.parametrize("text, canonical", [
    ("random:size_um=550, seed=3 ,conc_pct=50", "random:conc_pct=50,size_um=550,seed=3"),
    ("rows:count=90,n_rows=4,size_um=550", "rows:n_rows=4,count=90,size_um=550"),
    ("mix:270=32,550=29,380=31,seed=1", "mix:550=29,380=31,270=32,seed=1"),
    ("uniform:conc_pct=50.0,size_um=550", "uniform:conc_pct=50,size_um=550"),
    ("matrix", "matrix"),
])
def test_canonical_form(text, canonical):
    assert format_spec(parse_spec(text)) == canonical


@pytest.mark.parametrize("text, fragment", [
    ("", "empty"),
    ("hexes:count=3", "unknown layout kind 'hexes'"),
    ("random:count=3,sise_um=550", "unknown key 'sise_um' for random; allowed keys: count, conc_pct"),
    ("random:count=3,count=4", "given twice"),
    ("random:count=three", "count = 'three' is not an integer"),
    ("random:conc_pct=abc", "conc_pct = 'abc' is not a number"),
    ("random:conc_pct=inf", "must be finite"),
    ("random:count=3,conc_pct=5", "exactly one of count and conc_pct"),
    ("random:size_um=550", "exactly one of count and conc_pct"),
    ("random:count=-1", "count = -1: must be >= 0"),
    ("random:count=3,size_um=0", "size_um = 0: must be > 0"),
    ("rows:count=90", "rows needs n_rows"),
    ("rows:n_rows=0,count=90", "n_rows = 0: must be > 0"),
    ("mix:seed=1", "at least one SIZE_UM=COUNT"),
    ("mix:550=2,550=3", "given twice"),
    ("mix:550=x", "is not an integer"),
    ("mix:-5=3", "must be > 0 um"),
    ("random:count", "is not KEY=VALUE"),
    ("file:", "file needs a path"),
    ("grit:size_um=550", "grit needs h_um"),
])
def test_spec_errors_name_the_problem(text, fragment):
    with pytest.raises(SpecError, match=None) as info:
        parse_spec(text)
    assert fragment in str(info.value)


def test_unknown_case_name_lists_the_catalogue():
    with pytest.raises(SpecError) as info:
        get_layout("conc-33")
    msg = str(info.value)
    assert "conc-33" in msg and "conc-25" in msg and "random:conc_pct=50" in msg


def test_spec_builds_the_layout_it_names():
    layout = get_layout("random:conc_pct=50,size_um=550,seed=3")
    assert layout.spec == "random:conc_pct=50,size_um=550,seed=3"
    assert layout.count == 86
    assert get_layout(layout.spec).to_dict() == layout.to_dict()
