"""Vectorised convex-polygon geometry for hexagonal grains (lengths in mm).

Two convex polygons either intersect (separating-axis test finds no gap on
any edge normal) or their distance is the smallest vertex-to-edge distance
taken both ways. The distance of a convex polygon inside a rectangle to the
rectangle's sides is reached at a vertex.
"""

from __future__ import annotations

import numpy as np


def kdtree(points):
    """``scipy.spatial.cKDTree(points)``, scipy imported on first use: a command that refuses its input before
    building a layout starts without it (about a third of the CPU time of ``dtrs cases show``)."""
    from scipy.spatial import cKDTree

    return cKDTree(points)


def hexagon_vertices(x_mm, y_mm, size_mm, angle_deg) -> np.ndarray:
    """(N, 6, 2) vertices of hexagons given centres, sizes across flats, rotations."""
    x = np.atleast_1d(np.asarray(x_mm, dtype=float))
    y = np.atleast_1d(np.asarray(y_mm, dtype=float))
    r = np.atleast_1d(np.asarray(size_mm, dtype=float)) / np.sqrt(3.0)
    a = np.deg2rad(np.atleast_1d(np.asarray(angle_deg, dtype=float))[:, None] + 60.0 * np.arange(6)[None, :])
    return np.stack((x[:, None] + r[:, None] * np.cos(a), y[:, None] + r[:, None] * np.sin(a)), axis=-1)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments ab, all broadcast over leading axes."""
    ab = b - a
    t = np.einsum("...i,...i->...", p - a, ab) / np.maximum(np.einsum("...i,...i->...", ab, ab), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def _separated(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Separating-axis test for pairs of convex polygons P, Q of shape (M, n, 2)."""
    separated = np.zeros(P.shape[0], dtype=bool)
    for poly in (P, Q):
        edges = np.roll(poly, -1, axis=1) - poly
        normals = np.stack((edges[..., 1], -edges[..., 0]), axis=-1)  # (M, n, 2)
        proj_p = np.einsum("mkd,mjd->mkj", normals, P)
        proj_q = np.einsum("mkd,mjd->mkj", normals, Q)
        gap = (proj_p.min(axis=2) > proj_q.max(axis=2)) | (proj_q.min(axis=2) > proj_p.max(axis=2))
        separated |= gap.any(axis=1)
    return separated


def polygon_gaps(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Gap (mm) between pairs of convex polygons; -1.0 where they intersect.

    P, Q: (M, n, 2) arrays of counter-clockwise vertices.
    """
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.shape[0] == 0:
        return np.zeros(0)
    Pa, Pb = P, np.roll(P, -1, axis=1)
    Qa, Qb = Q, np.roll(Q, -1, axis=1)
    # vertices of P against edges of Q and vice versa: (M, n, n)
    d1 = _point_segment_distance(P[:, :, None, :], Qa[:, None, :, :], Qb[:, None, :, :])
    d2 = _point_segment_distance(Q[:, :, None, :], Pa[:, None, :, :], Pb[:, None, :, :])
    dist = np.minimum(d1.min(axis=(1, 2)), d2.min(axis=(1, 2)))
    return np.where(_separated(P, Q), dist, -1.0)


def surface_gaps(vertices: np.ndarray, length_mm: float, height_mm: float) -> np.ndarray:
    """Smallest distance (mm) of each polygon to the rectangle sides; < 0 where it pokes out."""
    v = np.asarray(vertices, dtype=float)
    if v.shape[0] == 0:
        return np.zeros(0)
    x, y = v[..., 0], v[..., 1]
    return np.minimum.reduce([x.min(axis=1), (length_mm - x).min(axis=1),
                              y.min(axis=1), (height_mm - y).min(axis=1)])


class HexagonIndex:
    """Which hexagon holds a point, through a k-d tree of the centres (scipy.spatial.cKDTree): each query
    tests only the hexagons whose circumcircle can reach the point, so n points against N grains cost
    about (n + N) log N, not n N."""

    def __init__(self, vertices: np.ndarray):
        self.vertices = np.asarray(vertices, dtype=float).reshape(-1, 6, 2)
        self.centres = self.vertices.mean(axis=1)
        self.reach = float(np.linalg.norm(self.vertices - self.centres[:, None, :], axis=2).max()) \
            if len(self.vertices) else 0.0
        self.tree = kdtree(self.centres) if len(self.vertices) else None

    def containing(self, points, tol: float = 1e-12) -> np.ndarray:
        """For each point (n, 2), the index of a hexagon holding it strictly inside (every edge's cross
        product > ``tol``, counter-clockwise vertices), or -1."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.full(len(pts), -1, dtype=np.int64)
        if self.tree is None or len(pts) == 0:
            return out
        for k, near in enumerate(self.tree.query_ball_point(pts, self.reach * (1 + 1e-9) + tol)):
            if not near:
                continue
            poly = self.vertices[near]                      # (m, 6, 2)
            d = np.roll(poly, -1, axis=1) - poly
            r = pts[k] - poly
            inside = np.all(d[..., 0] * r[..., 1] - d[..., 1] * r[..., 0] > tol, axis=1)
            hit = np.flatnonzero(inside)
            if hit.size:
                out[k] = near[int(hit[0])]
        return out
