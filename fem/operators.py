"""The material operators of a split mesh, from a parameter set: the bulk
plane-stress operator (matrix or diamond per element) and the cohesive
operator on the diamond/matrix interfaces. Shared by every FEM test."""

from __future__ import annotations

import numpy as np

from .cohesive import CohesiveOperator
from .elastic import BulkOperator
from .mesh import FEMMesh
from .models import bilinear_mixed_mode


def material_operators(fmesh: FEMMesh, params: dict):
    """(bulk, cohesive or None, is_matrix element mask) for a split mesh."""
    is_matrix = fmesh.grain_of_element < 0
    mat, dia = params["matrix"], params["diamond"]
    e = np.where(is_matrix, mat["e_mpa"], dia["e_mpa"]).astype(float)
    nu = np.where(is_matrix, mat["nu"], dia["nu"]).astype(float)
    bulk = BulkOperator(fmesh.mesh, e, nu)
    itf = params["interface"]
    law = bilinear_mixed_mode(itf["k_n_per_mm3"], itf["normal_strength_mpa"], itf["shear_strength_mpa"],
                              itf["g1c_n_per_mm"], itf["g2c_n_per_mm"], itf["bk_eta"])
    coh = CohesiveOperator(fmesh.interface, law, bulk.ndofs) if fmesh.interface.count else None
    return bulk, coh, is_matrix
