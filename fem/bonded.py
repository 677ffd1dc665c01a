"""A perfectly bonded elastic reference of a bend layout: the stiffness the FEM's segment must show
while its interfaces are intact.

Plane stress, grains tied to the matrix (one conforming mesh, no interface elements, no damage), P2
triangles (skfem ``ElementVector(ElementTriP2())``) on the Triangle mesh of :mod:`fem.mesh` at a
resolution level. The pins are replaced by flat patches of half-width ``patch_mm``: a uniform
downward traction q on the top face at midspan (line force P = 2 a q), u_y = 0 on the bottom face
over the two support patches, u_x = 0 at the left support point. The stiffness reads the midspan
gauge: k = P / (-u_y at the bottom-face midspan) (the supports do not move), per mm of thickness.

Only ratios (segment over matrix bar, same patches, same level) are compared with the FEM: the
patches are not the FEM's contact, which changes both bars' stiffness alike. Units: mm, N, MPa.
"""

from __future__ import annotations

import numpy as np
from skfem import Basis, ElementTriP2, ElementVector, FacetBasis, LinearForm, MeshTri, condense

from cases import Layout

from .linsolve import Solver
from .mesh import _pslg, check_resolution, size_field, triangulate
from .models import elasticity_form, plane_stress_lame


def bonded_mesh(layout: Layout, resolution="coarse"):
    """(MeshTri, grain index per element (-1 matrix)): the FEM's mesh of the layout, not split."""
    sizes = check_resolution(resolution)
    pts, segs, regions, _ = _pslg(layout, sizes)
    out = triangulate(pts, segs, regions, size_field(layout, sizes), sizes)
    mesh = MeshTri(out["vertices"].T.copy(), out["triangles"].T.astype(np.int64).copy())
    return mesh, np.rint(out["triangle_attributes"][:, 0]).astype(int) - 1


def bonded_gauge_stiffness(layout: Layout, params: dict, resolution="coarse", order: int = 2,
                           patch_mm: float = 0.2) -> dict:
    """Midspan-gauge line stiffness (N/mm per mm of thickness) of the bonded elastic layout.

    ``params``: the FEM parameter set (``matrix`` and ``diamond`` E, nu). Returns
    ``{"k_line_n_per_mm2", "dofs", "triangles"}``."""
    from skfem import ElementTriP1

    sp = layout.specimen
    mesh, grain = bonded_mesh(layout, resolution)
    el = ElementVector(ElementTriP2() if order == 2 else ElementTriP1())
    basis = Basis(mesh, el, intorder=2 * (order - 1) or 1)
    is_matrix = grain < 0
    e = np.where(is_matrix, params["matrix"]["e_mpa"], params["diamond"]["e_mpa"]).astype(float)
    nu = np.where(is_matrix, params["matrix"]["nu"], params["diamond"]["nu"]).astype(float)
    lam, mu = plane_stress_lame(e, nu)
    nqp = basis.X.shape[-1]
    k = elasticity_form.assemble(basis, lam=np.repeat(lam[:, None], nqp, 1), mu=np.repeat(mu[:, None], nqp, 1))
    xm, (xl, xr), h = sp.midspan_x_mm, sp.support_x_mm, sp.height_mm
    a = float(patch_mm)
    top = mesh.facets_satisfying(lambda x: (np.abs(x[1] - h) < 1e-9) & (np.abs(x[0] - xm) <= a + 1e-9))
    fb = FacetBasis(mesh, el, facets=top, intorder=2 * (order - 1) or 1)

    @LinearForm
    def load(v, w):
        return -v[1]  # unit traction downward (MPa); the total is read off the vector

    f = load.assemble(fb)
    p_line = -float(f[basis.nodal_dofs[1]].sum() + (f[basis.facet_dofs[1]].sum() if order == 2 else 0.0))
    dofs = basis.get_dofs(lambda x: (np.abs(x[1]) < 1e-9) & ((np.abs(x[0] - xl) <= a) | (np.abs(x[0] - xr) <= a)))
    fixed = [dofs.nodal["u^2"]]
    if order == 2:
        fixed.append(dofs.facet["u^2"])
    left = basis.get_dofs(lambda x: (np.abs(x[1]) < 1e-9) & (np.abs(x[0] - xl) < 1e-9))
    fixed.append(left.nodal["u^1"])
    d = np.unique(np.concatenate(fixed))
    kc, fc, _, free = condense(k, f, D=d)
    u = np.zeros(basis.N)
    u[free] = Solver("auto").factorize(kc.tocsc())(fc)
    # the bottom-face midspan is no mesh vertex: interpolate u_y there
    uy = basis.probes(np.array([[xm], [1e-9]])) @ u
    return {"k_line_n_per_mm2": p_line / -float(uy[1]), "dofs": int(basis.N), "triangles": int(mesh.t.shape[1])}
