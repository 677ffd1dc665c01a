"""The DEM's hook for the per-grain model extensions of :mod:`cases.mechanisms`.

Grains may carry ``itf_normal_factor`` / ``itf_shear_factor`` in ``Grain.props``: factors on the
strength of their diamond/matrix interface. The DEM's strengths live in the per-family table
(:func:`dem.params.family_table`), so each distinct pair of factors gets its own copy of the
boundary row (family 2) with the tensile strengths (parallel and contact bond) times the normal
factor and the shear strengths times the shear factor, appended as family 3, 4, ...; the boundary
bonds of those grains point to it. Stiffnesses are the boundary row's, so the elastic model is
unchanged. A bond between two grains takes the weaker grain's factors. Families >= 2 are all
boundary families (:func:`family_kind`).
"""

from __future__ import annotations

import numpy as np

from .params import TABLE_COLUMNS

BOUNDARY = 2
_TENSILE = [TABLE_COLUMNS.index("pb_tensile_pa"), TABLE_COLUMNS.index("cb_tensile_pa")]
_SHEAR = [TABLE_COLUMNS.index("pb_shear_pa"), TABLE_COLUMNS.index("cb_shear_pa")]


def family_kind(bfam: np.ndarray) -> np.ndarray:
    """0 matrix, 1 diamond, 2 boundary (the per-grain boundary families 3, 4, ... are boundary)."""
    return np.minimum(np.asarray(bfam), BOUNDARY)


def grain_factor_families(model, table: np.ndarray, layout) -> np.ndarray:
    """Apply the layout's per-grain interface factors: re-points ``model.bfam`` in place and returns the
    table with the added families (the table unchanged when no grain carries factors)."""
    if layout is None or not any(g.props for g in layout.grains):
        return table
    fn = np.array([g.props.get("itf_normal_factor", 1.0) for g in layout.grains], float)
    fs = np.array([g.props.get("itf_shear_factor", 1.0) for g in layout.grains], float)
    if np.all(fn == 1.0) and np.all(fs == 1.0):
        return table
    if np.any(fn <= 0) or np.any(fs <= 0):
        raise ValueError("Grain.props itf_normal_factor / itf_shear_factor must be > 0")
    bnd = np.flatnonzero(model.bfam == BOUNDARY)
    gi, gj = model.grain[model.bi[bnd]], model.grain[model.bj[bnd]]
    big = np.inf
    fn_b = np.minimum(np.where(gi >= 0, fn[np.maximum(gi, 0)], big), np.where(gj >= 0, fn[np.maximum(gj, 0)], big))
    fs_b = np.minimum(np.where(gi >= 0, fs[np.maximum(gi, 0)], big), np.where(gj >= 0, fs[np.maximum(gj, 0)], big))
    rows = [table]
    pairs = sorted({(a, b) for a, b in zip(fn_b, fs_b) if (a, b) != (1.0, 1.0)})
    if len(pairs) + table.shape[0] > 255:
        raise ValueError(f"{len(pairs)} distinct per-grain interface factors: at most {255 - table.shape[0]}")
    bfam = model.bfam.copy()
    for k, (a, b) in enumerate(pairs):
        row = table[BOUNDARY].copy()
        row[_TENSILE] *= a
        row[_SHEAR] *= b
        rows.append(row[None, :])
        bfam[bnd[(fn_b == a) & (fs_b == b)]] = table.shape[0] + k
    model.bfam = bfam
    return np.vstack(rows)
