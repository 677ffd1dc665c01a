"""Spec strings: any layout by a short text, on the command line or in data files.

Grammar::

    SPEC   := KIND [":" PARAMS]
    PARAMS := KEY "=" VALUE ("," KEY "=" VALUE)*
    file:PATH                      (the rest of the string is the path)

Kinds and their keys (defaults in brackets; ``count`` or ``conc_pct``,
exactly one, where a kind takes them):

    matrix                          no grains
    uniform  count|conc_pct, size_um [550], angle_deg [0]
    random   count|conc_pct, size_um [550], seed [0], angle_deg [random]
    rows     n_rows, count|conc_pct, size_um [550], v_pitch_mm, h_pitch_mm,
             edge_mm, angle_deg [0]
    mix      SIZE_UM=COUNT ..., seed [0], angle_deg [random]
    grit     h_um, size_um [550], angle_deg [0]
    file     PATH to a CSV (x_mm, y_mm, size_um, angle_deg)

Every kind but ``file`` and ``grit`` also takes ``surface_gap_mm`` and
``grain_gap_mm``. Examples: ``random:conc_pct=50,size_um=550,seed=3``,
``rows:n_rows=4,size_um=550,count=90``, ``mix:550=29,380=31,270=32,seed=1``.

:func:`format_spec` writes the canonical form (keys in the order above);
``parse_spec(format_spec(p)) == p`` for every valid ``p``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import SpecError
from .grain import MAX_ANGLE_DEG, MIN_GRAIN_SIZE_UM
from .layout import MAX_GRAINS

INT, FLOAT = "integer", "number"

_GAP_KEYS = {"surface_gap_mm": FLOAT, "grain_gap_mm": FLOAT}

#: kind -> ordered {key: type}
KINDS: dict[str, dict[str, str]] = {
    "matrix": {**_GAP_KEYS},
    "uniform": {"count": INT, "conc_pct": FLOAT, "size_um": FLOAT, "angle_deg": FLOAT, **_GAP_KEYS},
    "random": {"count": INT, "conc_pct": FLOAT, "size_um": FLOAT, "seed": INT, "angle_deg": FLOAT, **_GAP_KEYS},
    "rows": {"n_rows": INT, "count": INT, "conc_pct": FLOAT, "size_um": FLOAT, "v_pitch_mm": FLOAT,
             "h_pitch_mm": FLOAT, "edge_mm": FLOAT, "angle_deg": FLOAT, **_GAP_KEYS},
    "mix": {"seed": INT, "angle_deg": FLOAT, **_GAP_KEYS},  # plus SIZE_UM=COUNT keys
    "grit": {"h_um": FLOAT, "size_um": FLOAT, "angle_deg": FLOAT},
    "file": {},
}
REQUIRED = {"rows": ("n_rows",), "grit": ("h_um",)}
COUNT_KINDS = ("uniform", "random", "rows")


@dataclass(frozen=True)
class ParsedSpec:
    """A validated spec: its kind and typed parameters (``path`` for file)."""

    kind: str
    params: dict = field(default_factory=dict)
    path: str | None = None

    def __str__(self) -> str:
        return format_spec(self)


def _fmt_number(value) -> str:
    if isinstance(value, int):
        return str(value)
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


def format_spec(spec: ParsedSpec) -> str:
    """Canonical spec string."""
    if spec.kind == "file":
        return f"file:{spec.path}"
    order = list(KINDS[spec.kind])
    items = []
    if spec.kind == "mix":
        sizes = sorted((k for k in spec.params if isinstance(k, float)), reverse=True)
        items += [f"{_fmt_number(s)}={spec.params[s]}" for s in sizes]
    items += [f"{k}={_fmt_number(spec.params[k])}" for k in order if k in spec.params]
    return spec.kind + (":" + ",".join(items) if items else "")


def _allowed_text(kind: str) -> str:
    keys = list(KINDS[kind])
    if kind == "mix":
        keys = ["SIZE_UM=COUNT"] + keys
    return ", ".join(keys) if keys else "none"


def _convert(text: str, typ: str, key: str, spec: str):
    try:
        if typ == INT:
            value = int(text)
        else:
            value = float(text)
    except ValueError:
        raise SpecError(f"spec {spec!r}: {key} = {text!r} is not an {typ}" if typ == INT else
                        f"spec {spec!r}: {key} = {text!r} is not a {typ}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"spec {spec!r}: {key} = {text!r}: must be finite")
    return value


def parse_spec(text: str) -> ParsedSpec:
    """Parse and check a spec string; raise SpecError naming what is wrong."""
    if not isinstance(text, str) or not text.strip():
        raise SpecError(f"spec {text!r}: empty; expected KIND[:KEY=VALUE,...] with KIND one of {list(KINDS)}")
    text = text.strip()
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    if kind not in KINDS:
        raise SpecError(
            f"spec {text!r}: unknown layout kind {kind!r}; allowed kinds: {', '.join(KINDS)} "
            f"(or a catalogue case name: see `dtrs cases`)"
        )
    if kind == "file":
        if not rest.strip():
            raise SpecError(f"spec {text!r}: file needs a path, e.g. file:grains.csv")
        return ParsedSpec("file", {}, rest.strip())
    params: dict = {}
    types = KINDS[kind]
    items = [p.strip() for p in rest.split(",")] if rest.strip() else []
    for pos, item in enumerate(items):
        if not item:
            raise SpecError(f"spec {text!r}: item {pos + 1} is empty (two commas, or a comma at an end); "
                            f"expected KEY=VALUE items separated by single commas")
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise SpecError(f"spec {text!r}: {item!r} is not KEY=VALUE")
        if kind == "mix" and key not in types:
            size = _convert(key, FLOAT, "size (um)", text)
            if size <= 0:
                raise SpecError(f"spec {text!r}: grain size {key!r} must be > 0 um")
            if size in params:
                raise SpecError(f"spec {text!r}: size {key} um given twice")
            count = _convert(value, INT, f"count of {key} um grains", text)
            if count < 0 or count > MAX_GRAINS:
                raise SpecError(f"spec {text!r}: count of {key} um grains = {count}: allowed 0 .. {MAX_GRAINS}")
            params[size] = count
            continue
        if key not in types:
            raise SpecError(f"spec {text!r}: unknown key {key!r} for {kind}; allowed keys: {_allowed_text(kind)}")
        if key in params:
            raise SpecError(f"spec {text!r}: key {key!r} given twice")
        params[key] = _convert(value, types[key], key, text)
    _check_values(kind, params, text)
    return ParsedSpec(kind, params)


def _check_values(kind: str, params: dict, text: str) -> None:
    for key in REQUIRED.get(kind, ()):
        if key not in params:
            raise SpecError(f"spec {text!r}: {kind} needs {key}; allowed keys: {_allowed_text(kind)}")
    if kind in COUNT_KINDS and ("count" in params) == ("conc_pct" in params):
        raise SpecError(f"spec {text!r}: {kind} needs exactly one of count and conc_pct")
    if kind == "mix" and not any(isinstance(k, float) for k in params):
        raise SpecError(f"spec {text!r}: mix needs at least one SIZE_UM=COUNT pair, e.g. mix:550=29,380=31")
    positive = ("size_um", "n_rows", "h_pitch_mm", "h_um")
    nonneg = ("count", "conc_pct", "seed", "v_pitch_mm", "edge_mm", "surface_gap_mm", "grain_gap_mm")
    for key, value in params.items():
        if key in positive and value <= 0:
            raise SpecError(f"spec {text!r}: {key} = {_fmt_number(value)}: must be > 0")
        if key in nonneg and value < 0:
            raise SpecError(f"spec {text!r}: {key} = {_fmt_number(value)}: must be >= 0")
    # bounds the layout itself enforces, checked here too so that a sweep refuses them before any work
    sizes = [k for k in params if isinstance(k, float)] + ([params["size_um"]] if "size_um" in params else [])
    for size in sizes:
        if size < MIN_GRAIN_SIZE_UM:
            raise SpecError(f"spec {text!r}: size_um = {_fmt_number(size)}: allowed >= MIN_GRAIN_SIZE_UM = "
                            f"{MIN_GRAIN_SIZE_UM:g} um (smaller than any solver level resolves)")
    if params.get("count", 0) > MAX_GRAINS:
        raise SpecError(f"spec {text!r}: count = {params['count']}: allowed at most MAX_GRAINS = {MAX_GRAINS}")
    if kind == "mix" and sum(v for k, v in params.items() if isinstance(k, float)) > MAX_GRAINS:
        raise SpecError(f"spec {text!r}: {sum(v for k, v in params.items() if isinstance(k, float))} grains in "
                        f"all; allowed at most MAX_GRAINS = {MAX_GRAINS}")
    if "angle_deg" in params and abs(params["angle_deg"]) > MAX_ANGLE_DEG:
        raise SpecError(f"spec {text!r}: angle_deg = {_fmt_number(params['angle_deg'])}: allowed -{MAX_ANGLE_DEG:g}"
                        f" .. {MAX_ANGLE_DEG:g} (a hexagon repeats every 60 deg)")
    if kind == "rows" and params["n_rows"] > MAX_GRAINS:
        raise SpecError(f"spec {text!r}: n_rows = {params['n_rows']}: allowed 1 .. {MAX_GRAINS}")
