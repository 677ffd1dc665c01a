"""Conforming triangular mesh of a Layout, with cohesive interfaces split open.

Built with Shewchuk's Triangle (the ``triangle`` package): the specimen
rectangle and every hexagon are PSLG segments, every grain a region with its
own attribute (grain index + 1; matrix 0). A first quality mesh (min angle
30 deg) is refined once more (``r``) with a per-triangle area bound from a
size field h(x, y): fine between the pins (where the bend crack runs),
around every grain (interface and re-entrant corners) and under the pins
(contact), coarse elsewhere. Triangle, not gmsh: 5-20 times faster per mesh on the same input, and
it keeps its 30 deg bound where gmsh leaves 1-3 % of its triangles below it (bench/mesh_bench.py).

After meshing, every node on a diamond/matrix boundary is duplicated: the
grain's triangles get the copy, so each interface facet becomes a pair of
coincident facets (matrix side, grain side) joined only by a zero-thickness
cohesive element (see :mod:`fem.cohesive`).

Units: mm throughout this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import triangle
from scipy.spatial import cKDTree
from skfem import MeshTri

from cases import Layout
from cases.geometry import HexagonIndex

from .errors import FEMInputError

#: size field per resolution (mm): far field, band between the pins, near grains, under pins;
#: ``band_half_mm``: half width of the refined band around midspan. Interface elements: every hexagon
#: edge is split into ``max(grain_edge_segments, ceil(edge / h_interface_mm))`` segments, so
#: ``h_interface_mm`` is the longest interface element (a length, the same for every grain size) and
#: ``grain_edge_segments`` a floor. Default and fine resolve the interface: the Table 5 segment's TRS
#: moved -10.3 % from 3 to 6 segments per edge and -2.2 % from 6 to 12 (0.026 mm), and at 12 it is
#: the same on the coarse and the default bulk mesh (728.33 / 727.89 MPa, the same eleven grains
#: debonding; bench/fem_refine.json, docs/validation-fem.md). Coarse keeps 3 per edge (0.106 mm on a
#: 550 um grain): 4.5 times cheaper and 14 % high on that case, for quick looks and the tests.
RESOLUTIONS: dict[str, dict[str, float]] = {
    "coarse": dict(h_far=0.6, h_band=0.12, h_grain=0.12, h_contact=0.1, band_half_mm=3.0, grain_edge_segments=3,
                   h_interface_mm=0.106),
    "default": dict(h_far=0.4, h_band=0.06, h_grain=0.06, h_contact=0.06, band_half_mm=3.0, grain_edge_segments=3,
                    h_interface_mm=0.027),
    "fine": dict(h_far=0.25, h_band=0.03, h_grain=0.03, h_contact=0.03, band_half_mm=3.0, grain_edge_segments=3,
                 h_interface_mm=0.016),
}

#: fields a size dict may leave out, with the value that then applies
OPTIONAL_SIZES = {"h_interface_mm": float("inf")}


def edge_segments(edge_mm: float, sizes: dict) -> int:
    """Segments one hexagon edge of length ``edge_mm`` is split into (the interface elements)."""
    n_min = int(sizes["grain_edge_segments"])
    h_if = float(sizes.get("h_interface_mm", OPTIONAL_SIZES["h_interface_mm"]))
    # 1e-9: an edge that is a whole number of h_if long is not split once more by rounding
    return max(n_min, int(np.ceil(edge_mm / h_if - 1e-9)) if np.isfinite(h_if) else 0)


def check_resolution(resolution) -> dict[str, float]:
    """Size parameters of a resolution level; ValueError naming the allowed ones."""
    if isinstance(resolution, dict):
        missing = set(RESOLUTIONS["coarse"]) - set(OPTIONAL_SIZES) - set(resolution)
        if missing:
            raise FEMInputError(f"resolution dict: missing field(s) {sorted(missing)}")
        return dict(resolution)
    if resolution not in RESOLUTIONS:
        raise FEMInputError(f"resolution = {resolution!r}: allowed {list(RESOLUTIONS)} (or a dict of sizes)")
    return dict(RESOLUTIONS[resolution])


@dataclass
class Interface:
    """Zero-thickness 4-node interface elements on the diamond/matrix boundaries.

    ``nodes[k] = (m0, m1, g0, g1)``: matrix-side facet nodes and their
    grain-side copies (g0 coincides with m0, g1 with m1). ``normal[k]``: unit
    normal pointing out of the grain into the matrix; ``length_mm[k]`` the
    facet length; ``grain[k]`` the grain index.
    """

    nodes: np.ndarray
    normal: np.ndarray
    length_mm: np.ndarray
    grain: np.ndarray

    @property
    def count(self) -> int:
        return int(self.nodes.shape[0])


@dataclass
class FEMMesh:
    """A split mesh with its tags.

    ``mesh``: skfem MeshTri (mm); ``grain_of_element``: -1 for matrix, else
    the grain index; ``interface``: the cohesive elements; ``size_mm``: the
    size field used; ``stats``: counts and the meshing time.
    """

    mesh: MeshTri
    grain_of_element: np.ndarray
    interface: Interface
    sizes: dict
    stats: dict = field(default_factory=dict)

    @property
    def matrix_elements(self) -> np.ndarray:
        return np.flatnonzero(self.grain_of_element < 0)

    @property
    def grain_elements(self) -> np.ndarray:
        return np.flatnonzero(self.grain_of_element >= 0)

    def element_size_mm(self) -> np.ndarray:
        """Crack-band width per element, sqrt(2 A) (the leg of a right isosceles triangle of area A)."""
        p, t = self.mesh.p, self.mesh.t
        a = 0.5 * np.abs((p[0, t[1]] - p[0, t[0]]) * (p[1, t[2]] - p[1, t[0]])
                         - (p[0, t[2]] - p[0, t[0]]) * (p[1, t[1]] - p[1, t[0]]))
        return np.sqrt(2.0 * a)

    def boundary_nodes(self, y_mm: float, x_range_mm: tuple[float, float] | None = None, tol: float = 1e-9):
        """Nodes on the line y = y_mm (outer boundary) with their tributary length (mm)."""
        m = self.mesh
        bf = m.boundary_facets()
        f = m.facets[:, bf]
        on = (np.abs(m.p[1, f[0]] - y_mm) < tol) & (np.abs(m.p[1, f[1]] - y_mm) < tol)
        f = f[:, on]
        length = np.abs(m.p[0, f[0]] - m.p[0, f[1]])
        w = np.zeros(m.p.shape[1])
        np.add.at(w, f[0], 0.5 * length)
        np.add.at(w, f[1], 0.5 * length)
        nodes = np.flatnonzero(w > 0)
        if x_range_mm is not None:
            x = m.p[0, nodes]
            nodes = nodes[(x >= x_range_mm[0]) & (x <= x_range_mm[1])]
        return nodes, w[nodes]


# ---------------------------------------------------------------- geometry
def _pslg(layout: Layout, sizes: dict):
    """Vertices, segments and region seeds of the specimen with its grains."""
    sp = layout.specimen
    L, H = sp.length_mm, sp.height_mm
    verts = layout.vertices_mm()
    # points that must be mesh vertices on the outer faces: corners, pin contact points
    face_pts = {
        "bottom": [0.0, L, *sp.support_x_mm],
        "top": [0.0, L, sp.midspan_x_mm],
        "left": [0.0, H],
        "right": [0.0, H],
    }
    pts: list[tuple[float, float]] = []
    segs: list[tuple[int, int]] = []

    def add(p) -> int:
        pts.append((float(p[0]), float(p[1])))
        return len(pts) - 1

    # hexagon polylines, split where they cross the outer faces (cut grains)
    cut_grains = []
    for gi, hexv in enumerate(verts):
        ring: list[np.ndarray] = []
        for k in range(6):
            a, b = hexv[k], hexv[(k + 1) % 6]
            n_edge = edge_segments(float(np.hypot(*(b - a))), sizes)
            ts = [j / n_edge for j in range(n_edge)]
            for face, coord, val in (("bottom", 1, 0.0), ("top", 1, H), ("left", 0, 0.0), ("right", 0, L)):
                da, db = a[coord] - val, b[coord] - val
                if da * db < 0:
                    tc = da / (da - db)
                    ts.append(tc)
                    x = a + tc * (b - a)
                    face_pts[face].append(float(x[1 - coord]))
                    cut_grains.append(gi)
            for tt in sorted(set(ts)):
                ring.append(a + tt * (b - a))
        ids = [add(p) for p in ring]
        segs += [(ids[j], ids[(j + 1) % len(ids)]) for j in range(len(ids))]

    # outer faces, skipping pieces that lie inside a grain
    centres = layout.centres_mm()
    inr = layout.sizes_mm() / 2.0

    grain_index = HexagonIndex(verts)     # a k-d tree: the check scales with the grain count (issue 21)

    def inside_any_grain(p) -> bool:
        return bool(grain_index.containing(p)[0] >= 0)

    corner_id: dict[tuple[float, float], int] = {}

    def face_vertex(p) -> int:
        key = (round(p[0], 12), round(p[1], 12))
        if key not in corner_id:
            # reuse a hexagon vertex at a crossing point
            d = np.hypot(*(np.asarray(pts) - np.asarray(p)).T) if pts else np.array([1.0])
            j = int(np.argmin(d))
            corner_id[key] = j if d[j] < 1e-9 else add(p)
        return corner_id[key]

    for face, s_list in face_pts.items():
        s = np.unique(np.round(s_list, 12))
        if face in ("bottom", "top"):
            y = 0.0 if face == "bottom" else H
            chain = [np.array([x, y]) for x in s]
        else:
            x = 0.0 if face == "left" else L
            chain = [np.array([x, y]) for y in s]
        for a, b in zip(chain[:-1], chain[1:]):
            if inside_any_grain(0.5 * (a + b)):
                continue
            segs.append((face_vertex(a), face_vertex(b)))
    regions = []
    for gi, (c, r_in) in enumerate(zip(centres, inr)):
        # region seed: the centre, or (grain cut by a face) a point of the embedded part
        seeds = [c] + [c + f * r_in * np.array(v) for f in (0.5, 0.9) for v in ((0, -1), (0, 1), (-1, 0), (1, 0))]
        seed = next((q for q in seeds if 0 < q[0] < L and 0 < q[1] < H), None)
        if seed is None:
            raise FEMInputError(f"grain {gi}: no point of it inside the specimen to seed its region")
        regions.append([seed[0], seed[1], gi + 1, 0.0])
    regions.append([1e-6 * L, 1e-6 * H, 0, 0.0])  # matrix seed near the (0, 0) corner
    return np.asarray(pts), np.asarray(segs, dtype=np.int32), np.asarray(regions), sorted(set(cut_grains))


def _point_in_convex(p, poly) -> bool:
    d = np.roll(poly, -1, axis=0) - poly
    r = p - poly
    return bool(np.all(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0] > 1e-12))


def size_field(layout: Layout, sizes: dict):
    """h(x, y) in mm: the target element size at points (2, n)."""
    sp = layout.specimen
    centres = layout.centres_mm()
    tree = cKDTree(centres) if len(centres) else None
    rmax = float(layout.sizes_mm().max() / math.sqrt(3.0)) if len(centres) else 0.0
    pins = np.array(list(sp.pin_centres_mm().values()))

    def h(xy: np.ndarray) -> np.ndarray:
        x, y = xy
        out = np.full(x.shape, sizes["h_far"])
        band = np.abs(x - sp.midspan_x_mm) <= sizes["band_half_mm"]
        out[band] = np.minimum(out[band], sizes["h_band"])
        for c in pins:  # contact zone: one pin radius around the contact point
            near = np.hypot(x - c[0], y - c[1]) < 2.0 * sp.pin_radius_mm
            out[near] = np.minimum(out[near], sizes["h_contact"])
        if tree is not None:
            d, _ = tree.query(np.column_stack((x, y)))
            near = d < rmax + 2.0 * sizes["h_grain"]
            out[near] = np.minimum(out[near], sizes["h_grain"])
        return out

    return h


# ------------------------------------------------------------------ meshing
def triangulate(pts, segs, regions, h, sizes: dict) -> dict:
    """Triangle on the PSLG: a q30 mesh at the far-field size, then up to two
    ``r`` passes with a per-triangle area bound sqrt(3)/4 h^2 from the size
    field h at the centroids (stops once every area is within 5 % of it)."""
    out = triangle.triangulate({"vertices": pts, "segments": segs, "regions": regions},
                               f"pq30Aa{math.sqrt(3.0) / 4.0 * sizes['h_far'] ** 2:.8f}")
    for _ in range(2):
        p, t = out["vertices"], out["triangles"]
        cen = p[t].mean(axis=1).T
        target = math.sqrt(3.0) / 4.0 * h(cen) ** 2
        a, b = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
        area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        if np.all(area <= 1.05 * target):
            break
        out = triangle.triangulate(
            {"vertices": p, "triangles": t, "segments": out["segments"],
             "triangle_attributes": out["triangle_attributes"], "triangle_max_area": target},
            "rpq30Aa",
        )
    return out


def build_mesh(layout: Layout, resolution="coarse") -> FEMMesh:
    """Mesh a layout at a resolution level and split its interfaces open."""
    import time

    sizes = check_resolution(resolution)
    t0 = time.perf_counter()
    pts, segs, regions, cut = _pslg(layout, sizes)
    h = size_field(layout, sizes)
    out = triangulate(pts, segs, regions, h, sizes)
    t_mesh = time.perf_counter() - t0
    p = out["vertices"].T.copy()
    t = out["triangles"].T.astype(np.int64).copy()
    attr = np.rint(out["triangle_attributes"][:, 0]).astype(int)
    grain = attr - 1
    mesh = MeshTri(p, t, sort_t=False)
    # interface facets: interior facets whose two triangles carry different tags
    f2t = mesh.f2t
    interior = f2t[1] >= 0
    ga = np.where(interior, grain[f2t[0]], -2)
    gb = np.where(interior, grain[np.maximum(f2t[1], 0)], -2)
    iface = np.flatnonzero(interior & (ga != gb))
    if np.any((ga[iface] >= 0) & (gb[iface] >= 0)):
        raise FEMInputError("two grains touch in the mesh; layouts must keep a matrix gap between grains")
    split = _split(mesh, grain, iface, f2t)
    split.stats.update(mesh_s=t_mesh, triangles=int(t.shape[1]), nodes=int(split.mesh.p.shape[1]),
                       interface_elements=split.interface.count, cut_grains=cut)
    split.sizes = sizes
    return split


def _split(mesh: MeshTri, grain: np.ndarray, iface: np.ndarray, f2t: np.ndarray) -> FEMMesh:
    """Duplicate interface nodes for the grain side; build the 4-node interface elements."""
    p, t = mesh.p, mesh.t.copy()
    fnodes = mesh.facets[:, iface]
    shared = np.unique(fnodes)
    n0 = p.shape[1]
    new_id = np.full(n0, -1)
    new_id[shared] = n0 + np.arange(shared.size)
    gel = grain >= 0
    tg = t[:, gel]
    dup = new_id[tg] >= 0
    tg[dup] = new_id[tg[dup]]
    t[:, gel] = tg
    p_new = np.hstack((p, p[:, shared]))
    # orientation: order (m0, m1) so that the grain lies to the left of m0 -> m1;
    # the outward normal of the grain (into the matrix) is then the right-hand normal.
    a, b = fnodes
    el_a, el_b = f2t[0, iface], f2t[1, iface]
    g_el = np.where(grain[el_a] >= 0, el_a, el_b)
    gc = p[:, mesh.t[:, g_el]].mean(axis=1)
    d = p[:, b] - p[:, a]
    left = d[0] * (gc[1] - p[1, a]) - d[1] * (gc[0] - p[0, a]) > 0
    m0 = np.where(left, a, b)
    m1 = np.where(left, b, a)
    d = p[:, m1] - p[:, m0]
    length = np.hypot(*d)
    normal = np.vstack((d[1], -d[0])) / length  # right-hand normal: out of the grain
    nodes = np.column_stack((m0, m1, new_id[m0], new_id[m1]))
    split = MeshTri(p_new, t, sort_t=False)
    itf = Interface(nodes=nodes, normal=normal.T.copy(), length_mm=length, grain=grain[g_el])
    return FEMMesh(mesh=split, grain_of_element=grain, interface=itf, sizes={})
