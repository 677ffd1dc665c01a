"""cases: the shared language of dtrs.

Specimen, grains, layouts and their generators, the paper's case catalogue,
measured data, and the result record that both solvers return. Everything
else imports this package; it imports no solver and no plotting.
"""

from .catalogue import CASES, SERIES, CatalogueCase, check_case_or_spec, get_layout
from .errors import CasesError, LayoutError, MeasuredDataError, PackingError, ResultError, SpecError
from .grain import Grain
from .layout import Layout, area_fraction_to_concentration, concentration_to_area_fraction
from .result import ResultRecord, atomic_write_bytes, atomic_write_text
from .spec import ParsedSpec, format_spec, parse_spec
from .specimen import Specimen

__all__ = [
    "CASES", "SERIES", "CatalogueCase", "get_layout", "check_case_or_spec",
    "CasesError", "LayoutError", "MeasuredDataError", "PackingError", "ResultError", "SpecError",
    "Grain", "Layout", "Specimen", "ResultRecord", "atomic_write_bytes", "atomic_write_text",
    "ParsedSpec", "format_spec", "parse_spec",
    "area_fraction_to_concentration", "concentration_to_area_fraction",
]
