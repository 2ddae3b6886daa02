"""Exact closest points on triangle meshes and on segments (for fitting nets to targets).

:class:`TriangleSet` holds a triangle mesh with a k-d tree of its triangle
centroids.  :meth:`TriangleSet.closest` returns, for every query point, the
exact closest point on the union of the triangles: candidates are the
triangles whose centroid lies within ``d + R`` of the query (``d`` an upper
bound of the distance found among the nearest centroids, ``R`` the largest
centroid-to-corner distance), so no triangle that could be closer is skipped
(for queries within a few triangle sizes of the mesh; farther away the closest
of the 48 nearest centroids' triangles is taken).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["TriangleSet", "closest_on_triangles", "closest_on_segments", "boundary_edges"]

_K = 12  # nearest centroids tried first


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The closest point to p_k on the triangle (a_k, b_k, c_k), for (K, 3) arrays (Ericson, sec. 5.1.5).

    Examples
    --------
    >>> a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    >>> closest_on_triangles(np.array([[0.25, 0.25, 3.0]]), a, b, c).tolist()
    [[0.25, 0.25, 0.0]]
    >>> closest_on_triangles(np.array([[2.0, -1.0, 0.0]]), a, b, c).tolist()
    [[1.0, 0.0, 0.0]]
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + v[:, None] * ab + w[:, None] * ac  # inside the face
        # edge regions
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out = np.where(e_ab[:, None], a + t_ab[:, None] * ab, out)
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out = np.where(e_ac[:, None], a + t_ac[:, None] * ac, out)
        t_bc = np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0)
        e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        out = np.where(e_bc[:, None], b + t_bc[:, None] * (c - b), out)
    # vertex regions
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    return out


def closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray, *, chunk: int = 4096):
    """For every point p_k the closest of the segments (a_m, b_m): (index m, parameter s in [0, 1], point).

    Brute force over the segments, in chunks of points (the segments are a
    boundary: few hundred).

    Examples
    --------
    >>> m, s, q = closest_on_segments(np.array([[0.5, 1.0, 0.0]]), np.array([[0.0, 0, 0], [5, 5, 5]]),
    ...                               np.array([[1.0, 0, 0], [6, 6, 6]]))
    >>> m.tolist(), s.tolist(), q.tolist()
    ([0], [0.5], [[0.5, 0.0, 0.0]])
    """
    d = b - a
    dd = _dot(d, d)
    dd = np.where(dd > 0, dd, 1.0)
    idx = np.empty(len(p), dtype=np.int64)
    par = np.empty(len(p))
    for k0 in range(0, len(p), chunk):
        q = p[k0:k0 + chunk]
        s = np.clip(((q[:, None, :] - a[None]) * d[None]).sum(-1) / dd[None], 0.0, 1.0)
        diff = a[None] + s[..., None] * d[None] - q[:, None, :]
        dist = _dot(diff, diff)
        m = np.argmin(dist, axis=1)
        idx[k0:k0 + chunk] = m
        par[k0:k0 + chunk] = s[np.arange(len(q)), m]
    return idx, par, a[idx] + par[:, None] * d[idx]


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """The edges (E, 2) used by exactly one triangle: the boundary of a triangle mesh.

    Examples
    --------
    >>> boundary_edges(np.array([[0, 1, 2], [0, 2, 3]])).tolist()
    [[0, 1], [1, 2], [2, 3], [3, 0]]
    """
    t = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = counts[inv.ravel()] == 1
    return e[once]


class TriangleSet:
    """A triangle mesh prepared for exact closest-point queries.

    Parameters
    ----------
    vertices : (V, 3) float array
    triangles : (T, 3) int array (degenerate triangles are dropped)
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray):
        v = np.asarray(vertices, dtype=np.float64)
        t = np.asarray(triangles, dtype=np.int64)
        a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        n = np.cross(b - a, c - a)
        area2 = np.linalg.norm(n, axis=1)
        scale = float(np.ptp(v, axis=0).max()) if len(v) else 0.0
        keep = area2 > 1e-14 * max(scale, np.finfo(float).tiny) ** 2
        self.vertices = v
        self.triangles = t[keep]
        self.a, self.b, self.c = a[keep], b[keep], c[keep]
        self.normals = n[keep] / area2[keep, None]
        self.areas = 0.5 * area2[keep]
        cen = (self.a + self.b + self.c) / 3.0
        self.centroids = cen
        r = np.sqrt(np.max([_dot(x - cen, x - cen) for x in (self.a, self.b, self.c)], axis=0))
        self.radius = float(r.max()) if len(r) else 0.0
        self.tree = cKDTree(cen)

    def __len__(self) -> int:
        return len(self.triangles)

    def closest(self, p: np.ndarray):
        """Exact closest points: (points (K, 3), triangle index (K,), distance (K,))."""
        p = np.asarray(p, dtype=np.float64)
        m = len(self.triangles)
        k = min(_K, m)
        dist, cand = self.tree.query(p, k=k)
        cand = cand.reshape(len(p), k)
        dist = dist.reshape(len(p), k)
        best_q, best_t, best_d = self._best(p, cand)
        # every triangle that could be closer has its centroid within best_d + radius
        bound = best_d + self.radius * (1.0 + 1e-9) + 1e-300
        open_ = np.flatnonzero(dist[:, -1] < bound) if k < m else np.empty(0, dtype=np.int64)
        if open_.size:  # a second, wider batch
            kk = min(4 * _K, m)
            dist2, cand2 = self.tree.query(p[open_], k=kk)
            cand2 = cand2.reshape(len(open_), kk)
            q2, t2, d2 = self._best(p[open_], cand2)
            better = d2 < best_d[open_]
            rows = open_[better]
            best_q[rows], best_t[rows], best_d[rows] = q2[better], t2[better], d2[better]
            open_ = open_[dist2.reshape(len(open_), kk)[:, -1] < bound[open_]] if kk < m else open_[:0]
        # exhaustive only near the surface; farther away the 48 nearest centroids decide (within
        # a relative error of about (radius / distance)^2 of the distance)
        open_ = open_[best_d[open_] <= 8.0 * self.radius]
        for r in open_:
            idx = np.asarray(self.tree.query_ball_point(p[r], bound[r]), dtype=np.int64)
            if idx.size:
                q3, t3, d3 = self._best(p[r:r + 1], idx[None])
                if d3[0] < best_d[r]:
                    best_q[r], best_t[r], best_d[r] = q3[0], t3[0], d3[0]
        return best_q, best_t, best_d

    def _best(self, p: np.ndarray, cand: np.ndarray):
        K, k = cand.shape
        flat = cand.ravel()
        pp = np.repeat(p, k, axis=0)
        q = closest_on_triangles(pp, self.a[flat], self.b[flat], self.c[flat])
        diff = q - pp
        d = _dot(diff, diff).reshape(K, k)
        j = np.argmin(d, axis=1)
        rows = np.arange(K)
        sel = rows * k + j
        return q[sel], flat[sel], np.sqrt(d[rows, j])
