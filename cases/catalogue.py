"""The paper's cases as named layouts, the series that group them, and the
one entry point that turns a case name or a spec string into a Layout.

The paper (Chen et al., Materials 2018, 11(6):1048) does not publish its
random realisations, so our random cases use fixed seeds of our own; their
counts follow the paper. Where the paper's counts and its concentrations
disagree (conc-50: 88 grains give 51.2 %, not 50 %), the case keeps the
paper's count and reports the concentration it implies.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import generators
from .errors import SpecError
from .layout import Layout
from .spec import ParsedSpec, format_spec, parse_spec
from .specimen import Specimen


@dataclass(frozen=True)
class CatalogueCase:
    name: str
    spec: str
    series: str
    description: str


def _cases() -> dict[str, CatalogueCase]:
    c: list[CatalogueCase] = [
        CatalogueCase("matrix", "matrix", "matrix", "matrix only (sigma0 of D_TRS); Table 1"),
        CatalogueCase("verify-30-40-c50", "random:conc_pct=50,size_um=550,seed=2018", "verify",
                      "30/40 mesh (550 um), 50 % random: verification segment of Table 5"),
    ]
    for pct, n in ((25, 43), (50, 88), (75, 129), (100, 172)):
        c.append(CatalogueCase(f"conc-{pct}", f"random:count={n},size_um=550,seed={pct}", "concentration",
                               f"{pct} % concentration of 550 um grains, the paper's {n} grains (Fig. 7)"))
    for size, n in ((550, 44), (380, 92), (270, 180)):
        c.append(CatalogueCase(f"size-{size}", f"random:count={n},size_um={size},seed={size}", "size",
                               f"25 % of {size} um grains, the paper's {n} grains (Fig. 8)"))
    for k, (a, b, d) in enumerate(((0, 92, 0), (29, 31, 32), (23, 32, 37), (43, 0, 49)), start=1):
        parts = ",".join(f"{s}={n}" for s, n in ((550, a), (380, b), (270, d)) if n)
        c.append(CatalogueCase(f"mix-S{k}", f"mix:{parts},seed={k}", "mix",
                               f"Table 6 S{k}: {a} x 550, {b} x 380, {d} x 270 um"))
    random_a = "random:count=90,size_um=550,seed=1"
    c += [
        CatalogueCase("dist-D1", "uniform:count=90,size_um=550", "distribution", "Table 7 D1: uniform, 90 x 550 um"),
        CatalogueCase("dist-D2", random_a, "distribution", "Table 7 D2: random, the same as random-a"),
        CatalogueCase("dist-D3", "rows:n_rows=3,count=90,size_um=550", "distribution", "Table 7 D3: three rows"),
        CatalogueCase("dist-D4", "rows:n_rows=6,count=90,size_um=550", "distribution", "Table 7 D4: six rows"),
    ]
    for n_rows in (3, 4, 5, 6):
        c.append(CatalogueCase(f"rows-{n_rows}", f"rows:n_rows={n_rows},count=90,size_um=550", "rows",
                               f"Fig. 11: {n_rows} rows of 90 x 550 um"))
    for k, letter in enumerate("abcdef", start=1):
        c.append(CatalogueCase(f"random-{letter}", f"random:count=90,size_um=550,seed={k}", "random",
                               f"Fig. A1 ({letter}): random 90 x 550 um, 50 %"))
    c += [
        CatalogueCase("grit-h230", "grit:h_um=230,size_um=550", "grit", "single-grit shear, H = 230 um (calibration, Table 3)"),
        CatalogueCase("grit-h280", "grit:h_um=280,size_um=550", "grit", "single-grit shear, H = 280 um (verification, Table 3)"),
    ]
    return {case.name: case for case in c}


CASES: dict[str, CatalogueCase] = _cases()
SERIES: dict[str, list[str]] = {}
for _case in CASES.values():
    SERIES.setdefault(_case.series, []).append(_case.name)


def build_from_spec(spec: ParsedSpec, specimen: Specimen | None = None, base_dir: str | Path | None = None,
                    name: str | None = None) -> Layout:
    """Make the layout a parsed spec describes."""
    p = dict(spec.params)
    text = format_spec(spec)
    kw = {"name": name, "spec": text}
    if spec.kind == "matrix":
        return generators.matrix(specimen, **p, **kw)
    if spec.kind == "uniform":
        return generators.uniform(specimen=specimen, **p, **kw)
    if spec.kind == "random":
        return generators.random(specimen=specimen, **p, **kw)
    if spec.kind == "rows":
        return generators.rows(specimen=specimen, **p, **kw)
    if spec.kind == "mix":
        counts = {k: v for k, v in p.items() if isinstance(k, float)}
        rest = {k: v for k, v in p.items() if not isinstance(k, float)}
        return generators.mixed(counts, specimen=specimen, **rest, **kw)
    if spec.kind == "grit":
        if specimen is not None:
            raise SpecError("grit layouts make their own matrix block; do not pass a specimen")
        return generators.grit(**p, **kw)
    if spec.kind == "file":
        path = Path(spec.path)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        return generators.from_csv(path, specimen=specimen, **kw)
    raise SpecError(f"spec kind {spec.kind!r} has no generator")  # unreachable: parse_spec checks kinds


def get_layout(case_or_spec: str, specimen: Specimen | None = None, base_dir: str | Path | None = None) -> Layout:
    """A catalogue case by name, or any layout by spec string.

    ``base_dir`` resolves relative ``file:`` paths (for example the folder of
    a measured-data file that names them).
    """
    if not isinstance(case_or_spec, str):
        raise SpecError(f"case {case_or_spec!r}: expected a case name or spec string")
    text = case_or_spec.strip()
    if text in CASES:
        return build_from_spec(parse_spec(CASES[text].spec), specimen, base_dir, name=text)
    if ":" not in text and text not in ("matrix",):
        close = [n for n in CASES if n.split("-")[0] == text.split("-")[0]]
        hint = f" close names: {', '.join(close)};" if close else ""
        raise SpecError(
            f"case {text!r}: not in the catalogue and not a spec string;{hint} "
            f"catalogue: {', '.join(CASES)}; or a spec like random:conc_pct=50,size_um=550,seed=3"
        )
    return build_from_spec(parse_spec(text), specimen, base_dir)


def check_case_or_spec(text: str) -> str:
    """Validate a case name or spec without building it (cheap); return the canonical text."""
    text = text.strip()
    if text in CASES:
        return text
    if ":" not in text and text != "matrix":
        raise SpecError(f"case {text!r}: not in the catalogue ({', '.join(CASES)}) and not a spec string")
    return format_spec(parse_spec(text))


def grit_orientation_set(case_or_spec: str, angles_deg: tuple[float, ...] | None = None) -> tuple[Layout, ...]:
    """A grit case (``grit-h230``, ``grit:h_um=...``) at each orientation of
    ``angles_deg`` (default :data:`cases.generators.GRIT_ANGLES_DEG`), same
    exposure and size. The solvers calibrate and verify the boundary on the
    mean critical force over this set (docs/user-guide.md, Spec strings, says why)."""
    text = case_or_spec.strip() if isinstance(case_or_spec, str) else case_or_spec
    spec_text = CASES[text].spec if isinstance(text, str) and text in CASES else text
    spec = parse_spec(spec_text) if isinstance(spec_text, str) else None
    if spec is None or spec.kind != "grit":
        raise SpecError(f"case {case_or_spec!r}: grit_orientation_set needs a grit case or grit: spec")
    angles = generators.GRIT_ANGLES_DEG if angles_deg is None else tuple(angles_deg)
    if not angles:
        raise SpecError("grit_orientation_set: angles_deg is empty: give at least one angle")
    base = {k: v for k, v in spec.params.items() if k != "angle_deg"}
    out = []
    for a in angles:
        text_a = format_spec(parse_spec("grit:" + ",".join(f"{k}={v:g}" for k, v in {**base, "angle_deg": float(a)}.items())))
        out.append(get_layout(text_a))
    return tuple(out)
