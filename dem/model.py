"""From a Layout to particles, rigid grain clumps and bonds.

1. Pack the box [0, length] x [0, top] (top = the specimen height, or the top
   of an exposed grain) with discs (:mod:`dem.packing`); keep the discs whose
   centre lies in the specimen or in a grain.
2. A disc whose centre lies inside a grain's hexagon belongs to that grain
   (particle family ``diamond``); all others are ``matrix``.
3. Bond every pair with gap d - r_A - r_B < ``BOND_GAP`` * r_mean (d0 = d
   then): matrix-matrix -> family ``matrix``; two discs of one grain ->
   ``diamond``; diamond/matrix and two touching grains -> ``boundary``. In ``grain_model="clump"`` (default, the fast
   option) the discs of one grain form a rigid body, with the mass and polar
   moment of the hexagon (density of diamond), and get no bonds among
   themselves; in ``"cluster"`` they are free discs bonded by ``diamond`` bonds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .packing import DEFAULT_METHOD, check_method, check_resolution, pack_box_cached

BOND_GAP = 0.1            # bonding tolerance, fraction of the mean radius
GRAIN_MODELS = ("clump", "cluster")
MM = 1e-3


@dataclass
class Model:
    """Arrays of one discretised specimen (SI, t = 1 m)."""

    x: np.ndarray          # (n, 2) m
    r: np.ndarray          # (n,) m
    pfam: np.ndarray       # (n,) 0 matrix, 1 diamond
    grain: np.ndarray      # (n,) grain index or -1
    body: np.ndarray       # (n,) clump index or -1
    bi: np.ndarray
    bj: np.ndarray
    bfam: np.ndarray       # 0 matrix, 1 diamond, 2 boundary
    bd0: np.ndarray
    clump_grain: np.ndarray  # (c,) grain index of each clump
    clump_x: np.ndarray      # (c, 2) centre m
    clump_area: np.ndarray   # (c,) m^2 (per m of thickness)
    clump_polar: np.ndarray  # (c,) polar moment / area, m^2 (J / A of the hexagon)
    width: float
    height: float
    mean_radius: float
    grain_model: str
    stats: dict = field(default_factory=dict)


def _inside_convex(points: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Points (n, 2) inside the convex polygon verts (k, 2), either orientation."""
    sign = None
    inside = np.ones(len(points), bool)
    k = len(verts)
    cross_all = []
    for a in range(k):
        p0 = verts[a]
        p1 = verts[(a + 1) % k]
        cross_all.append((p1[0] - p0[0]) * (points[:, 1] - p0[1]) - (p1[1] - p0[1]) * (points[:, 0] - p0[0]))
    c = np.array(cross_all)
    inside = np.all(c >= 0, axis=0) | np.all(c <= 0, axis=0)
    return inside


def build_model(layout, resolution: str = "coarse", seed: int = 0, grain_model: str = "clump",
                box_mm: tuple[float, float] | None = None, radius_scale: float = 1.0,
                packing: str = DEFAULT_METHOD) -> Model:
    """Discretise ``layout`` (or a bare box of ``box_mm`` = (width, height) when layout is None), packed by the
    generator ``packing`` (:data:`dem.packing.METHODS`)."""
    res = check_resolution(resolution)
    check_method(packing)
    if grain_model not in GRAIN_MODELS:
        raise ValueError(f"grain_model = {grain_model!r}: allowed {list(GRAIN_MODELS)}")
    if layout is not None:
        width = layout.specimen.length_mm * MM
        height = layout.specimen.height_mm * MM
        verts = layout.vertices_mm() * MM if layout.grains else np.zeros((0, 6, 2))
    else:
        width, height = box_mm[0] * MM, box_mm[1] * MM
        verts = np.zeros((0, 6, 2))
    top = max(height, float(verts[:, :, 1].max()) if len(verts) else height)
    rmean = res["mean_radius_mm"] * MM * radius_scale
    pk = pack_box_cached(width, top, rmean, res["radius_ratio"], seed, max_iter=res["max_sweeps"], method=packing)
    x, r = pk.x.copy(), pk.r.copy()
    grain = -np.ones(len(r), np.int64)
    for g in range(len(verts)):
        grain[_inside_convex(x, verts[g]) & (grain < 0)] = g
    keep = (x[:, 1] <= height) | (grain >= 0)
    x, r, grain = x[keep], r[keep], grain[keep]
    # spatial order (rows of cells) for memory locality
    cell = 4.0 * rmean
    order = np.lexsort((x[:, 0], np.floor(x[:, 1] / cell)))
    x, r, grain = x[order], r[order], grain[order]
    pfam = (grain >= 0).astype(np.int64)
    body = -np.ones(len(r), np.int64)
    grains_with_discs = np.unique(grain[grain >= 0])
    clump_grain = np.zeros(0, np.int64)
    if grain_model == "clump" and len(grains_with_discs):
        clump_grain = grains_with_discs.astype(np.int64)
        lookup = {int(g): c for c, g in enumerate(clump_grain)}
        body = np.array([lookup.get(int(g), -1) for g in grain], np.int64)
    # bonds
    tree = cKDTree(x)
    pairs = tree.query_pairs(2.0 * r.max() + BOND_GAP * rmean, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.hypot(*(x[j] - x[i]).T)
    ok = d - r[i] - r[j] < BOND_GAP * rmean
    ok &= ~((body[i] >= 0) & (body[i] == body[j]))
    i, j, d = i[ok], j[ok], d[ok]
    # diamond-diamond only inside one grain; two touching grains are held by boundary bonds
    same_grain = (grain[i] >= 0) & (grain[i] == grain[j])
    bfam = np.where(same_grain, 1, np.where((pfam[i] == 0) & (pfam[j] == 0), 0, 2)).astype(np.int64)
    order = np.lexsort((j, i))
    i, j, d, bfam = i[order], j[order], d[order], bfam[order]
    # clumps: hexagon centre, area, J/A
    if layout is not None and len(clump_grain):
        gs = [layout.grains[int(g)] for g in clump_grain]
        cxy = np.array([[g.x_mm * MM, g.y_mm * MM] for g in gs])
        size = np.array([g.size_mm * MM for g in gs])
        area = math.sqrt(3.0) / 2.0 * size**2
        polar = 5.0 * size**2 / 36.0     # regular hexagon: J / A = 5 s^2 / 12, s = d / sqrt(3)
    else:
        cxy, area, polar = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    model = Model(x=x, r=r, pfam=pfam, grain=grain, body=body, bi=i.astype(np.int64), bj=j.astype(np.int64),
                  bfam=bfam, bd0=d, clump_grain=clump_grain, clump_x=cxy, clump_area=area, clump_polar=polar,
                  width=width, height=height, mean_radius=rmean, grain_model=grain_model)
    solid = float(np.sum(np.pi * r[x[:, 1] <= height] ** 2))
    model.stats = {
        "n_particles": int(len(r)), "n_bonds": int(len(i)),
        "n_bonds_by_family": {name: int(np.sum(bfam == k)) for k, name in enumerate(("matrix", "diamond", "boundary"))},
        "porosity": 1.0 - solid / (width * height),
        "coordination": 2.0 * len(i) / max(len(r), 1),
        "mean_radius_mm": rmean / MM, "radius_ratio": res["radius_ratio"], "packing": packing,
        "packing_iterations": pk.iterations, "grains_discretised": int(len(grains_with_discs)),
        "grains_without_discs": int(len(verts) - len(grains_with_discs)),
    }
    return model
