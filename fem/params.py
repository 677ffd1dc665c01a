"""The FEM parameter set: read, validate, hash.

The shipped file ``fem/params/default.json`` is written by
:func:`fem.calibrate.calibrate` and never edited by hand. Its fields (units
in the names):

- ``matrix``: ``e_mpa``, ``nu``, ``ft_mpa`` (tensile strength of the
  damage law), ``gc_n_per_mm`` (fracture energy), ``nonlocal_length_mm``
  (averaging length of the equivalent strain; elements must be smaller);
- ``diamond``: ``e_mpa``, ``nu`` (linear elastic, never cracks: its UCS of
  4.5-5.8 GPa is far above any stress in these tests);
- ``interface``: ``k_n_per_mm3``, ``normal_strength_mpa``,
  ``shear_strength_mpa``, ``g1c_n_per_mm``, ``g2c_n_per_mm``, ``bk_eta``;
- ``contact``: ``penalty_factor`` (kp = factor * E_matrix / h_contact, N/mm^3);
- ``provenance``: free-form (what wrote the file, from what, when).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from pathlib import Path

from cases.paramfile import read_params

from .errors import FEMInputError

DEFAULT_PATH = Path(__file__).parent / "params" / "default.json"

REQUIRED = {
    "matrix": ("e_mpa", "nu", "ft_mpa", "gc_n_per_mm", "nonlocal_length_mm"),
    "diamond": ("e_mpa", "nu"),
    "interface": ("k_n_per_mm3", "normal_strength_mpa", "shear_strength_mpa", "g1c_n_per_mm",
                  "g2c_n_per_mm", "bk_eta"),
    "contact": ("penalty_factor",),
}

#: groups and fields a file may hold beside REQUIRED (free-form ``provenance``); anything else is refused,
#: as the DEM's parameter files refuse it (a misspelt ``ft_mpaa`` must not leave ``ft_mpa`` at a default)
OPTIONAL_GROUPS = ("provenance",)


def validate(params: dict, where: str = "params") -> dict:
    """Check every required field is a finite positive number (nu in [0, 0.5)) and no group or field is
    unknown; return a copy."""
    if not isinstance(params, dict):
        raise FEMInputError(f"{where}: expected a dict or a JSON file path, got {type(params).__name__}")
    unknown = sorted(set(params) - set(REQUIRED) - set(OPTIONAL_GROUPS))
    if unknown:
        raise FEMInputError(f"{where}: unknown group(s) {unknown}; allowed {list(REQUIRED) + list(OPTIONAL_GROUPS)}")
    for group, names in REQUIRED.items():
        extra = sorted(set(params.get(group) or {}) - set(names)) if isinstance(params.get(group), dict) else []
        if extra:
            raise FEMInputError(f"{where}: unknown field(s) {[f'{group}.{e}' for e in extra]}; allowed in "
                                f"{group}: {list(names)}")
    for group, names in REQUIRED.items():
        if group not in params or not isinstance(params[group], dict):
            raise FEMInputError(f"{where}: missing group {group!r}; required groups {list(REQUIRED)}")
        for name in names:
            if name not in params[group]:
                raise FEMInputError(f"{where}: missing field {group}.{name}; required {list(names)}")
            v = params[group][name]
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if name == "nu":
                ok = ok and 0.0 <= v < 0.5
            else:
                ok = ok and v > 0
            if not ok:
                allowed = "a number in [0, 0.5)" if name == "nu" else "a finite number > 0"
                raise FEMInputError(f"{where}: {group}.{name} = {v!r}; allowed {allowed}")
    return copy.deepcopy(params)


def load(params=None) -> tuple[dict, str]:
    """(params, source): None -> the shipped default file, a path, or a dict."""
    data, source = read_params(params, DEFAULT_PATH, error=FEMInputError)
    return validate(data, where=source if source != "dict" else "params"), source


def params_hash(params: dict) -> str:
    """sha256 of the physical fields (provenance excluded)."""
    payload = {g: params[g] for g in REQUIRED}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()
