"""The material operators of a split mesh, from a parameter set: the bulk
plane-stress operator (matrix or diamond per element) and the cohesive
operator on the diamond/matrix interfaces. Shared by every FEM test."""

from __future__ import annotations

import numpy as np

from .cohesive import CohesiveOperator
from .elastic import BulkOperator
from .mesh import FEMMesh
from .models import BilinearMixedMode, bilinear_mixed_mode


def material_operators(fmesh: FEMMesh, params: dict, layout=None):
    """(bulk, cohesive or None, is_matrix element mask) for a split mesh; ``layout``: per-grain interface
    factors (:func:`interface_law`)."""
    is_matrix = fmesh.grain_of_element < 0
    mat, dia = params["matrix"], params["diamond"]
    e = np.where(is_matrix, mat["e_mpa"], dia["e_mpa"]).astype(float)
    nu = np.where(is_matrix, mat["nu"], dia["nu"]).astype(float)
    bulk = BulkOperator(fmesh.mesh, e, nu)
    itf = params["interface"]
    law = bilinear_mixed_mode(itf["k_n_per_mm3"], itf["normal_strength_mpa"], itf["shear_strength_mpa"],
                              itf["g1c_n_per_mm"], itf["g2c_n_per_mm"], itf["bk_eta"])
    law = interface_law(law, fmesh, layout)
    coh = CohesiveOperator(fmesh.interface, law, bulk.ndofs) if fmesh.interface.count else None
    return bulk, coh, is_matrix


def interface_law(law: BilinearMixedMode, fmesh: FEMMesh, layout) -> BilinearMixedMode:
    """The cohesive law with per-grain strengths where grains carry ``itf_normal_factor`` /
    ``itf_shear_factor`` in ``Grain.props`` (the model extensions of :mod:`cases.mechanisms`).

    The strengths become (n_el, 1) arrays, one row per interface element (both integration points
    share their grain's factor); the law is elementwise, so they broadcast against the (n_el, 2)
    separations. Without such props the law is returned unchanged (scalar strengths)."""
    if layout is None or not any(g.props for g in layout.grains) or not fmesh.interface.count:
        return law
    fn = np.array([g.props.get("itf_normal_factor", 1.0) for g in layout.grains], float)
    fs = np.array([g.props.get("itf_shear_factor", 1.0) for g in layout.grains], float)
    if np.all(fn == 1.0) and np.all(fs == 1.0):
        return law
    if np.any(fn <= 0) or np.any(fs <= 0):
        raise ValueError("Grain.props itf_normal_factor / itf_shear_factor must be > 0")
    g = fmesh.interface.grain
    return BilinearMixedMode(law.k_n_per_mm3, law.normal_strength_mpa * fn[g][:, None],
                             law.shear_strength_mpa * fs[g][:, None], law.g1c_n_per_mm, law.g2c_n_per_mm,
                             law.bk_eta)
