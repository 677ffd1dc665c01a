"""Micro-parameter sets: one set per resolution level, one block per bond family.

A parameter file (JSON, written by :mod:`dem.calibrate`, never by hand)::

    {"format": "dtrs-dem-params", "version": 1,
     "provenance": {...how it was made...},
     "levels": {"coarse": {"matrix": {...}, "diamond": {...}, "boundary": {...}}, ...}}

Families (Potyondy & Cundall 2004, "PC2004" below, Sec. 2):

- ``matrix``   matrix-matrix bonds and contacts (the Co skeleton, Cu/Sn as bond substance)
- ``diamond``  diamond-diamond bonds (used only when grains are bonded clusters, ``grain_model="cluster"``)
- ``boundary`` diamond/matrix bonds and contacts

Fields of every family (SI):

==========================  =============================================================
``contact_modulus_pa``      E_c, linear contact: k_n = E_c * 2 r_min t / (r_A + r_B)  [N/m]
``contact_kn_ks``           k_n / k_s of the linear contact
``friction``                Coulomb friction coefficient mu of unbonded contacts
``pb_modulus_pa``           parallel-bond modulus E_pb, normal stiffness per area k_n = E_pb / (r_A + r_B)
``pb_kn_ks``                normal / shear stiffness ratio of the parallel bond
``pb_radius_multiplier``    lambda, bond radius R_pb = lambda * min(r_A, r_B)
``pb_tensile_pa``           parallel-bond tensile strength sigma_c  [Pa]
``pb_shear_pa``             parallel-bond shear strength tau_c  [Pa]
``cb_tensile_pa``           contact-bond normal strength, as a stress over 2 r_min t  [Pa] (0: no contact bond)
``cb_shear_pa``             contact-bond shear strength, as a stress over 2 r_min t  [Pa]
``pb_fracture_energy_j_m2`` G_f, energy per crack area the parallel bond dissipates as it softens
                            [J/m^2] (optional, default 0: brittle, PC2004's law; dem.bonds, docs/model-dem.md)
``pb_plateau_fraction``     psi, the part of G_f (beyond the elastic energy) the softening bond spends at constant
                            stress before its linear softening, 0-1 (optional, default 0: linear softening from
                            the peak; 1: a plateau to a limit opening, then a break; docs/model-dem.md)
``series_stiffness``        boundary family only, 0 or 1 (optional, default 0): 1 gives a diamond/matrix pair the
                            stiffness of its two halves in series, each over its own radius with its own material's
                            modulus, k_n = 1 / (r_m / E + r_d / E_diamond) per area, E this family's modulus and
                            E_diamond the diamond family's (contact and parallel bond alike); 0: k_n = E / (r_A + r_B),
                            the pair's whole length at this family's modulus (docs/model-dem.md, "Boundary stiffness")
==========================  =============================================================

``density_kg_m3`` is required for ``matrix`` and ``diamond`` (particle families).

PC2004 give contact-bond strengths as forces; we give them as stresses over
the contact-bond area 2 r_min t so that one number serves every particle size.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from pathlib import Path

import numpy as np

from cases.paramfile import read_params

FORMAT = "dtrs-dem-params"
VERSION = 1
LEVELS = ("coarse", "default", "fine")
FAMILIES = ("matrix", "diamond", "boundary")
FAMILY_INDEX = {name: k for k, name in enumerate(FAMILIES)}
BOND_FIELDS = (
    "contact_modulus_pa", "contact_kn_ks", "friction",
    "pb_modulus_pa", "pb_kn_ks", "pb_radius_multiplier", "pb_tensile_pa", "pb_shear_pa",
    "cb_tensile_pa", "cb_shear_pa", "pb_fracture_energy_j_m2", "pb_plateau_fraction", "series_stiffness",
)
#: fields a family block may leave out, with the value it then takes (0 J/m^2: the brittle parallel bond, so
#: the files written before the softening law read as they did)
OPTIONAL_FIELDS = {"pb_fracture_energy_j_m2": 0.0, "pb_plateau_fraction": 0.0, "series_stiffness": 0.0}
PARTICLE_FAMILIES = ("matrix", "diamond")
DEFAULT_PATH = Path(__file__).with_name("params") / "default.json"

# Column order of the per-family table the kernels read (see dem.bonds).
TABLE_COLUMNS = BOND_FIELDS

# Starting values from the paper's Table 4 (Chen et al. 2018), which is garbled in
# the text; how it is read: docs/model-dem.md, Parameter file. Only the calibration's
# starting point; never used as calibrated numbers.
TABLE4_START = {
    "matrix": dict(density_kg_m3=8900.0, contact_modulus_pa=1.3e10, contact_kn_ks=1.0, friction=0.8,
                   pb_modulus_pa=1.3e9, pb_kn_ks=1.0, pb_radius_multiplier=1.0,
                   pb_tensile_pa=3e8, pb_shear_pa=3e8, cb_tensile_pa=6e7, cb_shear_pa=6e7),
    "diamond": dict(density_kg_m3=3500.0, contact_modulus_pa=3e11, contact_kn_ks=1.0, friction=0.1,
                    pb_modulus_pa=1.1e12, pb_kn_ks=1.0, pb_radius_multiplier=1.0,
                    pb_tensile_pa=1e10, pb_shear_pa=1e10, cb_tensile_pa=0.0, cb_shear_pa=0.0),
    # Table 4's boundary row (4e7 Pa modulus, 4e3 / 5e3 strengths) is not credible in SI;
    # as a start the boundary takes the matrix values, and calibration sets its strength.
    "boundary": dict(contact_modulus_pa=1.3e10, contact_kn_ks=1.0, friction=0.5,
                     pb_modulus_pa=1.3e9, pb_kn_ks=1.0, pb_radius_multiplier=1.0,
                     pb_tensile_pa=3e8, pb_shear_pa=3e8, cb_tensile_pa=6e7, cb_shear_pa=6e7),
}

_NONNEGATIVE = {"cb_tensile_pa", "cb_shear_pa", "friction", "pb_fracture_energy_j_m2", "pb_plateau_fraction"}
#: fields with an upper bound too (inclusive)
_AT_MOST = {"pb_plateau_fraction": 1.0}


def starting_params(levels=LEVELS) -> dict:
    """A complete parameter document holding Table 4 starting values for each level."""
    return {
        "format": FORMAT, "version": VERSION,
        "provenance": {"source": "Table 4 starting values (uncalibrated)", "written_by": "dem.params.starting_params"},
        "levels": {lvl: copy.deepcopy(TABLE4_START) for lvl in levels},
    }


def validate_family(level: str, family: str, block) -> dict:
    """Check one family block; a ValueError names the field, its value and what is allowed."""
    where = f"params.levels.{level}.{family}"
    if not isinstance(block, dict):
        raise ValueError(f"{where} = {block!r}: must be an object with fields {list(BOND_FIELDS)}")
    required = BOND_FIELDS + (("density_kg_m3",) if family in PARTICLE_FAMILIES else ())
    block = {**{k: v for k, v in OPTIONAL_FIELDS.items() if k not in block}, **block}
    for name in required:
        if name not in block:
            raise ValueError(f"{where}.{name}: missing; required fields: {list(required)}")
        value = block[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where}.{name} = {value!r}: must be a finite number")
        if name == "series_stiffness":
            if value not in (0, 1) or (value and family != "boundary"):
                raise ValueError(f"{where}.{name} = {value!r}: allowed 0 or 1, and 1 only on the boundary family")
        elif name in _NONNEGATIVE:
            if value < 0 or value > _AT_MOST.get(name, math.inf):
                raise ValueError(f"{where}.{name} = {value!r}: allowed >= 0"
                                 + (f" and <= {_AT_MOST[name]}" if name in _AT_MOST else ""))
        elif value <= 0:
            raise ValueError(f"{where}.{name} = {value!r}: allowed > 0")
    unknown = set(block) - set(required)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {sorted(unknown)}; allowed {list(required)}")
    return {k: float(block[k]) for k in required}


def validate(doc, level: str | None = None) -> dict:
    """Validate a whole parameter document (or only ``level`` of it); returns a clean copy."""
    if not isinstance(doc, dict):
        raise ValueError(f"params = {type(doc).__name__}: must be a dict, a path or None")
    if doc.get("format") != FORMAT:
        raise ValueError(f"params.format = {doc.get('format')!r}: allowed {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ValueError(f"params.version = {doc.get('version')!r}: allowed {VERSION}")
    levels = doc.get("levels")
    if not isinstance(levels, dict) or not levels:
        raise ValueError(f"params.levels = {levels!r}: must map levels {list(LEVELS)} to family blocks")
    for lvl in levels:
        if lvl not in LEVELS:
            raise ValueError(f"params.levels.{lvl}: unknown level; allowed {list(LEVELS)}")
    wanted = [level] if level is not None else list(levels)
    out = {"format": FORMAT, "version": VERSION, "provenance": doc.get("provenance", {}), "levels": {}}
    for lvl in wanted:
        if lvl not in levels:
            raise ValueError(f"params.levels.{lvl}: missing; this file has levels {sorted(levels)}")
        fam_blocks = levels[lvl]
        if not isinstance(fam_blocks, dict):
            raise ValueError(f"params.levels.{lvl} = {fam_blocks!r}: must map families {list(FAMILIES)}")
        for fam in FAMILIES:
            if fam not in fam_blocks:
                raise ValueError(f"params.levels.{lvl}.{fam}: missing; required families {list(FAMILIES)}")
        unknown = set(fam_blocks) - set(FAMILIES)
        if unknown:
            raise ValueError(f"params.levels.{lvl}: unknown famil(ies) {sorted(unknown)}; allowed {list(FAMILIES)}")
        out["levels"][lvl] = {fam: validate_family(lvl, fam, fam_blocks[fam]) for fam in FAMILIES}
    return out


def load(params=None, level: str | None = None) -> tuple[dict, str]:
    """Resolve ``params`` (None = shipped default file, a path, or a dict) -> (validated doc, source)."""
    doc, source = read_params(params, DEFAULT_PATH)
    return validate(doc, level), source


def params_hash(level_block: dict) -> str:
    """sha256 of one level's family blocks (sorted keys): identifies the numbers used. An optional field at
    its default (:data:`OPTIONAL_FIELDS`) is left out, so a block hashes the same with or without it (and as
    it did before the field existed)."""
    level_block = {fam: ({k: v for k, v in blk.items() if not (k in OPTIONAL_FIELDS and v == OPTIONAL_FIELDS[k])}
                         if isinstance(blk, dict) else blk) for fam, blk in level_block.items()}
    text = json.dumps(level_block, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def family_table(level_block: dict) -> np.ndarray:
    """(3, len(TABLE_COLUMNS)) float64 table the kernels index by family id."""
    return np.array([[level_block[f].get(c, OPTIONAL_FIELDS.get(c)) if c in OPTIONAL_FIELDS else level_block[f][c]
                      for c in TABLE_COLUMNS] for f in FAMILIES], dtype=np.float64)


UNBREAKABLE_PA = 1e30


def unbreakable_level(level_block: dict) -> dict:
    """A copy of one level with every non-zero strength set to 1e30 Pa (elastic runs)."""
    lv = copy.deepcopy(level_block)
    for fam in FAMILIES:
        for k in ("pb_tensile_pa", "pb_shear_pa", "cb_tensile_pa", "cb_shear_pa"):
            if lv[fam][k] > 0:
                lv[fam][k] = UNBREAKABLE_PA
    return lv


def unbreakable(doc: dict) -> dict:
    """A copy of a parameter document with all levels unbreakable."""
    out = copy.deepcopy(doc)
    out["levels"] = {k: unbreakable_level(v) for k, v in doc["levels"].items()}
    return out
