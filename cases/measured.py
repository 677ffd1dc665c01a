"""Measured data: one row per specimen or per case mean.

CSV columns (header required, in any order; lines starting with # are comments)::

    case      a catalogue name (``dtrs cases``) or a spec string; quote it
              when it contains commas, e.g. "random:conc_pct=50,seed=3"
    quantity  one of QUANTITIES below
    value     the measured number, in the quantity's unit
    std       standard deviation of the specimens; empty when not reported
    n         number of specimens behind the value; empty when not reported
    note      free text (source, table, caveats)

A row with n = 1 and no std is one specimen; a row with n > 1 is a case
mean. Missing scatter stays missing: the loader never invents it.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .catalogue import check_case_or_spec
from .errors import CasesError, MeasuredDataError

COLUMNS = ("case", "quantity", "value", "std", "n", "note")

#: quantity -> (unit, meaning)
QUANTITIES: dict[str, tuple[str, str]] = {
    "trs_mpa": ("MPa", "transverse rupture strength, three-point bending, 25 mm span"),
    "d_trs_pct": ("%", "percent reduction of TRS against the matrix alone"),
    "e_gpa": ("GPa", "Young's modulus (the paper's Ec, from bending for the matrix)"),
    "ucs_mpa": ("MPa", "uniaxial compressive strength"),
    "nu": ("-", "Poisson's ratio"),
    "critical_force_n": ("N", "single-grit shear: force at the first drop (interface debonding)"),
    "peak_force_n": ("N", "peak force of a 3D specimen"),
    "stiffness_n_per_mm": ("N/mm", "initial slope of force against loading-pin travel"),
    "stiffness_as_printed": ("unit garbled", "Table 5 'Ec' of the segment, unit printed as N; not comparable as is"),
    "count": ("-", "number of grains in the 2D model section"),
    "concentration_pct": ("%", "diamond concentration, 100 % = 25 vol %"),
    "l_total_mm": ("mm", "total diamond contact length as the paper reports it"),
}


#: quantity -> (lowest, highest, whether the ends are allowed): what a measured value can physically be.
#: TRS, moduli, strengths, forces and stiffnesses are positive; D_TRS = (sigma0 - sigma) / sigma0 * 100 is
#: at most 100 % (sigma >= 0), and below -100 % only if a segment were twice as strong as its matrix;
#: Poisson's ratio of an isotropic solid lies in (-1, 0.5) (its bulk and shear moduli positive); a
#: concentration of 400 % fills the section (100 % = 25 vol %)
RANGES: dict[str, tuple[float, float, bool]] = {
    "trs_mpa": (0.0, math.inf, False),
    "d_trs_pct": (-100.0, 100.0, True),
    "e_gpa": (0.0, math.inf, False),
    "ucs_mpa": (0.0, math.inf, False),
    "nu": (-1.0, 0.5, False),
    "critical_force_n": (0.0, math.inf, False),
    "peak_force_n": (0.0, math.inf, False),
    "stiffness_n_per_mm": (0.0, math.inf, False),
    "stiffness_as_printed": (0.0, math.inf, False),
    "count": (0.0, math.inf, True),
    "concentration_pct": (0.0, 400.0, True),
    "l_total_mm": (0.0, math.inf, True),
}


def _in_range(quantity: str, value: float) -> bool:
    lo, hi, closed = RANGES[quantity]
    return lo <= value <= hi if closed else lo < value < hi


def _range_text(quantity: str) -> str:
    lo, hi, closed = RANGES[quantity]
    left, right = ("[", "]") if closed else ("(", ")")
    return f"{left}{lo:g}, {hi:g}{right} {QUANTITIES[quantity][0]}"


@dataclass(frozen=True)
class Measurement:
    case: str
    quantity: str
    value: float
    std: float | None
    n: int | None
    note: str
    source: str  # file and line, for messages and reports

    @property
    def unit(self) -> str:
        return QUANTITIES[self.quantity][0]

    @property
    def sem(self) -> float | None:
        """Standard error of the mean, std / sqrt(n), when both are known."""
        if self.std is None or self.n is None:
            return None
        return self.std / math.sqrt(self.n)


def _parse_rows(text: str, origin: str) -> list[Measurement]:
    lines = [(no, line) for no, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise MeasuredDataError(f"{origin}: no header line; expected columns {', '.join(COLUMNS)}")
    rows = list(csv.reader(io.StringIO("\n".join(line for _, line in lines))))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    extra = [c for c in header if c not in COLUMNS]
    if missing or extra:
        raise MeasuredDataError(
            f"{origin} line {lines[0][0]}: header {header}: "
            + (f"missing column(s) {missing}; " if missing else "")
            + (f"unknown column(s) {extra}; " if extra else "")
            + f"expected exactly {list(COLUMNS)}"
        )
    out = []
    for (no, _), row in zip(lines[1:], rows[1:]):
        where = f"{origin} line {no}"
        if len(row) != len(header):
            raise MeasuredDataError(f"{where}: {len(row)} fields, the header has {len(header)} "
                                    f"(quote a spec string that contains commas)")
        rec = {k: v.strip() for k, v in zip(header, row)}
        try:
            case = check_case_or_spec(rec["case"])
        except CasesError as exc:
            raise MeasuredDataError(f"{where}, column 'case': {exc}") from None
        quantity = rec["quantity"]
        if quantity not in QUANTITIES:
            raise MeasuredDataError(f"{where}, column 'quantity': {quantity!r} is not known; "
                                    f"allowed: {', '.join(QUANTITIES)}")
        try:
            value = float(rec["value"])
        except ValueError:
            raise MeasuredDataError(f"{where}, column 'value': {rec['value']!r} is not a number") from None
        if not math.isfinite(value):
            raise MeasuredDataError(f"{where}, column 'value': {rec['value']!r} must be finite")
        if not _in_range(quantity, value):
            raise MeasuredDataError(f"{where}, column 'value': {quantity} = {rec['value']}: allowed "
                                    f"{_range_text(quantity)} ({QUANTITIES[quantity][1]})")
        if quantity == "count" and not value.is_integer():
            raise MeasuredDataError(f"{where}, column 'value': count = {rec['value']}: allowed a whole number")
        std = None
        if rec["std"]:
            try:
                std = float(rec["std"])
            except ValueError:
                raise MeasuredDataError(f"{where}, column 'std': {rec['std']!r} is not a number; "
                                        f"leave it empty when not reported") from None
            if not math.isfinite(std) or std < 0:
                raise MeasuredDataError(f"{where}, column 'std': {rec['std']!r}: must be >= 0, "
                                        f"or empty when not reported")
        n = None
        if rec["n"]:
            try:
                n = int(rec["n"])
            except ValueError:
                raise MeasuredDataError(f"{where}, column 'n': {rec['n']!r} is not a whole number; "
                                        f"leave it empty when not reported") from None
            if n < 1:
                raise MeasuredDataError(f"{where}, column 'n': {n}: must be >= 1, or empty when not reported")
        out.append(Measurement(case, quantity, value, std, n, rec["note"], where))
    for text in duplicate_means(out):
        warnings.warn(text, stacklevel=3)
    return out


def duplicate_means(rows: list[Measurement]) -> list[str]:
    """Messages for a case and quantity with more than one mean (rows with n > 1): several specimens of a
    case are data, two means of one case are one result reported twice or two batches to tell apart."""
    seen: dict[tuple[str, str], Measurement] = {}
    out = []
    for r in rows:
        if r.n is None or r.n < 2:
            continue
        first = seen.setdefault((r.case, r.quantity), r)
        if first is not r:
            out.append(f"{r.source}: a second mean of {r.quantity} for case {r.case!r} (n = {r.n}; the first at "
                       f"{first.source}, n = {first.n}); both are kept as separate rows: merge them or name the "
                       f"batches as different cases")
    return out


def load_measured(path: str | Path) -> list[Measurement]:
    """Read and validate a measured-data CSV; errors name the line, the column and the problem."""
    path = Path(path)
    if not path.is_file():
        raise MeasuredDataError(f"measured data {str(path)!r}: no such file")
    raw = path.read_bytes()
    if b"\0" in raw:
        raise MeasuredDataError(f"measured data {str(path)!r}: not a text CSV (it holds NUL bytes: a binary file?); "
                                f"expected columns {', '.join(COLUMNS)}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MeasuredDataError(f"measured data {str(path)!r}: not UTF-8 text (byte {exc.start}); expected a CSV "
                                f"with columns {', '.join(COLUMNS)}") from None
    return _parse_rows(text, str(path))


def _packaged(name: str) -> list[Measurement]:
    text = resources.files("cases").joinpath("data", name).read_text()
    return _parse_rows(text, f"cases/data/{name}")


def paper_lab() -> list[Measurement]:
    """The paper's laboratory data (Tables 1, 3, 5) as shipped."""
    return _packaged("paper_lab.csv")


def paper_pfc2d() -> list[Measurement]:
    """The paper's PFC2D numbers (Tables 1, 3, 5, 6, 7; counts and L_total of Sec. 4)."""
    return _packaged("paper_pfc2d.csv")


def lookup(rows: list[Measurement], case: str, quantity: str) -> Measurement | None:
    for row in rows:
        if row.case == case and row.quantity == quantity:
            return row
    return None


def paper_materials() -> dict:
    """The paper's diamond properties (Table 2) and micro-parameter starting values (Table 4)."""
    import json

    return json.loads(resources.files("cases").joinpath("data", "paper_materials.json").read_text())
