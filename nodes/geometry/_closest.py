"""Exact closest points on triangle meshes and on segments (for fitting nets to targets).

:class:`TriangleSet` holds a triangle mesh with a k-d tree of its triangle
centroids.  :meth:`TriangleSet.closest` returns, for every query point, the
exact closest point on the union of the triangles.  A triangle t can hold a
point at distance <= u from p only if its centroid c_t lies within u + r_t of
p (r_t: the largest centroid-to-corner distance of t, R the largest r_t).
With u the distance to the nearest centroid's triangle, the centroids within
u + R of p (a ball query) are the candidates; of those, the ones whose
circumscribed disk (in the triangle's plane, radius r_t) lies within u of p
are measured (for queries within 8 R of the mesh; farther away the closest
of the 128 nearest centroids' triangles is taken).

:class:`Footpoints` keeps the closest points of a set of query points that
moves (the samples of a net being fitted): a point whose candidates still
certify the answer where it moved to is measured against them only -- the
same exact answer without a tree search (the bound is in
:class:`Footpoints`).
"""
from __future__ import annotations

from itertools import chain

import numpy as np

__all__ = ["TriangleSet", "Footpoints", "closest_on_triangles", "closest_on_segments", "boundary_edges",
           "FACE", "EDGES", "VERTICES"]

FACE = 0
"""Region code: the closest point lies inside the triangle."""
EDGES = (1, 2, 3)
"""Region codes of the edges ab, bc, ca."""
VERTICES = (4, 5, 6)
"""Region codes of the corners a, b, c."""


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def closest_with_region(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """The closest point to p_k on the triangle (a_k, b_k, c_k) and where it lies on it (Ericson, sec. 5.1.5).

    Returns (points (K, 3), region (K,) int8): :data:`FACE`, an edge code of
    :data:`EDGES` (ab, bc, ca) or a corner code of :data:`VERTICES` (a, b, c).
    """
    return _closest_on_rows(p, _triangle_rows(a, b, c))


def _triangle_rows(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(K, 12) rows a, ab, ac, |ab|^2, |ac|^2, ab.ac: what a closest point on the triangle needs of it."""
    ab, ac = b - a, c - a
    return np.concatenate([a, ab, ac, _dot(ab, ab)[:, None], _dot(ac, ac)[:, None], _dot(ab, ac)[:, None]], axis=1)


def _closest_on_rows(p: np.ndarray, rows: np.ndarray):
    """:func:`closest_with_region` of p_k and the triangle of row ``rows[k]`` (see :func:`_triangle_rows`).

    Ericson's six dot products are two here: with ap = p - a, bp = ap - ab and
    cp = ap - ac, so ab.bp = ab.ap - |ab|^2 and so on.
    """
    ap = p - rows[:, 0:3]
    d1 = ap[:, 0] * rows[:, 3] + ap[:, 1] * rows[:, 4] + ap[:, 2] * rows[:, 5]  # ab.ap
    d2 = ap[:, 0] * rows[:, 6] + ap[:, 1] * rows[:, 7] + ap[:, 2] * rows[:, 8]  # ac.ap
    d3, d4 = d1 - rows[:, 9], d2 - rows[:, 11]  # ab.bp, ac.bp
    d5, d6 = d1 - rows[:, 11], d2 - rows[:, 10]  # ab.cp, ac.cp
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    region = np.zeros(len(p), dtype=np.int8)
    # barycentric (1 - s - t, s, t) of the closest point, region by region (later ones win, as in Ericson);
    # each region's parameter computed on its points alone
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        s = vb / denom
        t = vc / denom
    flat = denom == 0
    s[flat] = 0.0
    t[flat] = 0.0
    for code, on, num, den in ((1, (vc <= 0) & (d1 >= 0) & (d3 <= 0), d1, d1 - d3),
                               (3, (vb <= 0) & (d2 >= 0) & (d6 <= 0), d2, d2 - d6),
                               (2, (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), d4 - d3, (d4 - d3) + (d5 - d6))):
        k = np.flatnonzero(on)
        if not k.size:
            continue
        nk, dk = num[k], den[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            par = np.where(dk != 0, nk / dk, 0.0)
        if code == 1:  # ab: (par, 0)
            s[k], t[k] = par, 0.0
        elif code == 3:  # ca: (0, par)
            s[k], t[k] = 0.0, par
        else:  # bc: (1 - par, par)
            s[k], t[k] = 1.0 - par, par
        region[k] = code
    at_a = (d1 <= 0) & (d2 <= 0)
    at_b = (d3 >= 0) & (d4 <= d3) & ~at_a
    at_c = (d6 >= 0) & (d5 <= d6) & ~at_a & ~at_b
    for code, at, sv, tv in ((4, at_a, 0.0, 0.0), (5, at_b, 1.0, 0.0), (6, at_c, 0.0, 1.0)):
        k = np.flatnonzero(at)
        if k.size:
            s[k], t[k], region[k] = sv, tv, code
    return rows[:, 0:3] + s[:, None] * rows[:, 3:6] + t[:, None] * rows[:, 6:9], region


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
    return closest_with_region(p, a, b, c)[0]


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
    rows = max(1, chunk * 64 // max(len(a), 1))
    for k0 in range(0, len(p), rows):
        q = p[k0:k0 + rows]
        s = np.clip((q @ d.T - _dot(a, d)[None]) / dd[None], 0.0, 1.0)
        # |a + s d - q|^2 = |a - q|^2 + s (2 (a - q).d + s |d|^2)
        aq = _dot(a, a)[None] - 2.0 * (q @ a.T) + _dot(q, q)[:, None]
        dist = aq + s * (2.0 * (_dot(a, d)[None] - q @ d.T) + s * _dot(d, d)[None])
        m = np.argmin(dist, axis=1)
        idx[k0:k0 + rows] = m
        par[k0:k0 + rows] = s[np.arange(len(q)), m]
    return idx, par, a[idx] + par[:, None] * d[idx]


def _edge_keys(triangles: np.ndarray):
    """The edges ab, bc, ca of every triangle as (3T, 2) vertex pairs and an integer key per undirected edge."""
    t = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    lo, hi = e.min(axis=1), e.max(axis=1)
    return e, lo * (int(t.max(initial=0)) + 1) + hi


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """The edges (E, 2) used by exactly one triangle: the boundary of a triangle mesh.

    Examples
    --------
    >>> boundary_edges(np.array([[0, 1, 2], [0, 2, 3]])).tolist()
    [[0, 1], [1, 2], [2, 3], [3, 0]]
    """
    e, key = _edge_keys(triangles)
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    return e[counts[inv] == 1]


class TriangleSet:
    """A triangle mesh prepared for exact closest-point queries.

    Parameters
    ----------
    vertices : (V, 3) float array
    triangles : (T, 3) int array (degenerate triangles are dropped)

    Attributes
    ----------
    border_edge : (T, 3) bool
        Edge ab, bc, ca of the triangle is on the mesh's boundary.
    border_vertex : (T, 3) bool
        Corner a, b, c of the triangle is on the mesh's boundary.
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
        a, b, c = a[keep], b[keep], c[keep]
        cen = (a + b + c) / 3.0
        radii = np.sqrt(np.max([_dot(x - cen, x - cen) for x in (a, b, c)], axis=0))
        # a candidate's data in one gather per test: the disk bound's (centroid, unit normal, radius), then for
        # the few that pass, the closest point's (a, ab, ac and their dot products); the centroids' coordinates
        # and the radii apart, for the first bound |c - p| - r of many candidates
        self.disks = np.concatenate([cen, n[keep] / area2[keep, None], radii[:, None]], axis=1)
        self.tri_rows = _triangle_rows(a, b, c)
        self.a, self.centroids, self.normals = self.tri_rows[:, 0:3], self.disks[:, 0:3], self.disks[:, 3:6]
        self.radii = np.ascontiguousarray(self.disks[:, 6])
        self._cx, self._cy, self._cz = (np.ascontiguousarray(cen[:, k]) for k in range(3))
        self.areas = 0.5 * area2[keep]
        self.radius = float(self.radii.max()) if len(self.radii) else 0.0
        # rounding of the distances computed here, in absolute terms: bounds are widened by it
        self.eps = 1e-10 * max(scale, float(np.abs(v).max(initial=0.0)), np.finfo(float).tiny)
        from scipy.spatial import cKDTree  # here, not at the top: importing the kernel stays light

        self.tree = cKDTree(cen, leafsize=32)  # measured: a little faster than 16 for these queries
        # the boundary: edges used once, and their end points
        T = len(self.triangles)
        e, key = _edge_keys(self.triangles)
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
        once = counts[inv] == 1
        self.border_edge = once.reshape(3, T).T.copy()
        on_border = np.zeros(len(v), dtype=bool)
        on_border[e[once].ravel()] = True
        self.border_vertex = on_border[self.triangles]
        self.boundary = e[once]

    @property
    def b(self) -> np.ndarray:
        """(T, 3): the second corner of every triangle."""
        return self.vertices[self.triangles[:, 1]]

    @property
    def c(self) -> np.ndarray:
        """(T, 3): the third corner of every triangle."""
        return self.vertices[self.triangles[:, 2]]

    def __len__(self) -> int:
        return len(self.triangles)

    def on_border(self, t: np.ndarray, region: np.ndarray) -> np.ndarray:
        """Whether the closest point (triangle t, region code) lies on the mesh's boundary."""
        out = np.zeros(len(t), dtype=bool)
        for k, code in enumerate(EDGES):
            sel = region == code
            out[sel] = self.border_edge[t[sel], k]
        for k, code in enumerate(VERTICES):
            sel = region == code
            out[sel] = self.border_vertex[t[sel], k]
        return out

    def closest(self, p: np.ndarray):
        """Exact closest points: (points (K, 3), triangle index (K,), distance (K,), region (K,))."""
        q, t, d, reg, _ = self.search(p, slack=0.0)
        return q, t, d, reg

    def disk_bound(self, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """A lower bound of the distance from p_k to triangle t_k: the distance to its circumscribing disk.

        The disk lies in the triangle's plane, centred at its centroid with
        radius r_t; it is much tighter than |p - c_t| - r_t above the surface.
        """
        return _disk_bound(p, np.take(self.disks, t, axis=0))

    def search(self, p: np.ndarray, *, slack: float | None = None, k_far: int = 128, bound=None):
        """:meth:`closest`, and per point its candidate triangles with the slack they leave.

        The nearest centroid's triangle gives an upper bound u of the distance;
        every triangle that could be closer has its centroid within u + R, so
        the centroids within rho = u + R + 2 ``slack`` (a ball query) are the
        candidates, and the closest of them is exact.  Returns (q, t, d,
        region, (indptr, candidates, lower bounds |c_t - p| - r_t, rho per
        point)): the candidates hold the closest triangle of every point
        within ``slack`` of p (see :class:`Footpoints`).  Points farther than
        8 R from the mesh take the closest of their ``k_far`` nearest
        centroids' triangles (within about twice the triangle size of the
        distance, a small part of it) and rho = -inf (never reused).
        ``slack`` defaults to R / 4.  ``bound``: (u, t) per point, an upper
        bound of the distance (rounding included) and the triangle at that
        distance, known already (a point that moved: its last closest
        triangle); the nearest centroid is then looked up only where u > 8 R.
        """
        p = np.asarray(p, dtype=np.float64)
        K, m = len(p), len(self.triangles)
        want = 0.25 * self.radius if slack is None else float(slack)
        R = self.radius + self.eps
        if bound is None:
            ub, c1 = np.full(K, np.inf), np.zeros(K, dtype=np.int64)
        else:
            ub, c1 = np.array(bound[0], dtype=np.float64), np.array(bound[1], dtype=np.int64)
        look = np.flatnonzero(~(ub <= 8.0 * self.radius))
        if look.size:
            _, cl = self.tree.query(p[look], k=1)
            c1[look] = np.asarray(cl, dtype=np.int64).reshape(look.size)
            q1, _ = _closest_on_rows(p[look], np.take(self.tri_rows, c1[look], axis=0))
            ub[look] = np.sqrt(_dot(q1 - p[look], q1 - p[look])) + self.eps
        far = ub > 8.0 * self.radius
        near = np.flatnonzero(~far)
        rho = np.full(K, np.inf)
        rho[near] = ub[near] + R + 2.0 * want
        counts = np.zeros(K, dtype=np.int64)
        lists = self.tree.query_ball_point(p[near], rho[near], return_sorted=False) if near.size else []
        counts[near] = [len(x) for x in lists]
        rows_far = np.flatnonzero(far)
        kf = min(k_far, m)
        if rows_far.size:
            _, cf = self.tree.query(p[rows_far], k=kf)
            cf = np.asarray(cf, dtype=np.int64).reshape(len(rows_far), kf)
            counts[rows_far] = kf
        indptr = np.concatenate([[0], np.cumsum(counts)])
        if not rows_far.size:
            cand = np.fromiter(chain.from_iterable(lists), dtype=np.int64, count=int(indptr[-1]))
        else:
            cand = np.empty(indptr[-1], dtype=np.int64)
            if near.size:
                at = np.repeat(indptr[near], counts[near]) + np.arange(counts[near].sum()) - \
                    np.repeat(np.concatenate([[0], np.cumsum(counts[near])[:-1]]), counts[near])
                cand[at] = np.fromiter(chain.from_iterable(lists), dtype=np.int64, count=len(at))
            cand[(indptr[rows_far][:, None] + np.arange(kf)).ravel()] = cf.ravel()
        owner = np.repeat(np.arange(K), counts)
        lb0 = self._centroid_bound(p, owner, cand)
        q, t, d, reg = self._closest_among(p, owner, cand, lb0 <= ub[owner], ub, c1)
        reach = np.where(far, np.inf if kf == m else -np.inf, rho)
        return q, t, d, reg, (indptr, cand, lb0, reach)

    def _centroid_bound(self, p, owner, cand) -> np.ndarray:
        """|c_t - p_k| - r_t for triangle ``cand[k]`` and point ``p[owner[k]]``, coordinate by coordinate."""
        d2 = None
        for k, ck in enumerate((self._cx, self._cy, self._cz)):
            e = np.take(ck, cand)
            e -= np.take(np.ascontiguousarray(p[:, k]), owner)
            e *= e
            d2 = e if d2 is None else np.add(d2, e, out=d2)
        return np.sqrt(d2, out=d2) - np.take(self.radii, cand)

    def _closest_among(self, p, owner, cand, keep, ub, anchor):
        """The closest of each point's candidates that pass ``keep`` and the disk bound.

        Candidate k is triangle ``cand[k]`` of the point ``p[owner[k]]`` (``owner`` sorted); ``anchor``: per
        point the triangle whose distance is the bound ``ub`` (measured whatever the bounds say).
        """
        sel = np.flatnonzero(keep)
        owner, tri = owner[sel], cand[sel]
        pk = np.take(p, owner, axis=0)
        ok = np.flatnonzero((_disk_bound(pk, np.take(self.disks, tri, axis=0)) <= ub[owner]) | (tri == anchor[owner]))
        owner, tri, pk = owner[ok], tri[ok], pk[ok]
        qq, rr = _closest_on_rows(pk, np.take(self.tri_rows, tri, axis=0))
        diff = qq - pk
        d2 = _dot(diff, diff)
        pick = _first_of_least(d2, owner)
        return qq[pick], tri[pick], np.sqrt(d2[pick]), rr[pick]


def _disk_bound(p: np.ndarray, disks: np.ndarray) -> np.ndarray:
    """:meth:`TriangleSet.disk_bound` of p_k and the triangle whose disk (centroid, unit normal, radius) is
    ``disks[k]``."""
    w = p - disks[:, 0:3]
    h = w[:, 0] * disks[:, 3] + w[:, 1] * disks[:, 4] + w[:, 2] * disks[:, 5]
    rho = np.sqrt(np.maximum(_dot(w, w) - h * h, 0.0))
    return np.sqrt(h * h + np.maximum(rho - disks[:, 6], 0.0) ** 2)


def _first_of_least(values: np.ndarray, owners: np.ndarray) -> np.ndarray:
    """For sorted ``owners``, the index of the first smallest value of each owner, in owner order."""
    first = np.concatenate([[True], owners[1:] != owners[:-1]])
    seg = np.cumsum(first) - 1
    least = np.minimum.reduceat(values, np.flatnonzero(first))
    at = np.flatnonzero(values == least[seg])
    return at[np.concatenate([[True], seg[at][1:] != seg[at][:-1]])]


class Footpoints:
    """Closest points on a :class:`TriangleSet` of K query points that move a little between queries.

    Each point keeps the candidates of its last search: the triangles whose
    centroids lie within rho of where it was, p0.  At a new position p, let u
    be the distance to the point's last closest triangle: a triangle closer
    than u has its centroid within u + R of p, hence within
    |p - p0| + u + R of p0.  If that is at most rho, the closest triangle is
    among the candidates (and the bounds |c - p0| - r - |p - p0| and the disk
    bound leave few of them to measure); otherwise the point is searched
    afresh.  So a point keeps its candidates while it moves by up to about
    rho - d - R, twice the search's ``slack``, and longer while it moves
    towards the surface.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(6.0), np.arange(6.0), indexing="ij")
    >>> v = np.stack([i.ravel(), j.ravel(), np.zeros(36)], axis=1)
    >>> idx = np.arange(36).reshape(6, 6)
    >>> tri = np.concatenate([np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()], 1),
    ...                       np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)])
    >>> feet = Footpoints(TriangleSet(v, tri))
    >>> p = np.array([[2.3, 2.6, 0.5], [4.1, 0.2, -0.3]])
    >>> feet.closest(p)[2].tolist(), feet.closest(p + 0.01)[2].round(6).tolist(), feet.searched
    ([0.5, 0.3], [0.51, 0.29], 2)
    """

    def __init__(self, mesh: TriangleSet, slack: float | None = None):
        self.mesh = mesh
        self.want = slack
        self.p0 = None
        self.best = None
        self.csr = None
        self.searched = 0  # points searched in the tree so far (the rest reused their candidates)
        self.last = None  # (the last query's points, its answer): asked again for the same points, it is the answer

    def copy(self) -> Footpoints:
        """An independent copy (its candidates and its count of points searched so far)."""
        out = Footpoints(self.mesh, self.want)
        out.searched = self.searched
        if self.p0 is not None:
            out.p0, out.best = self.p0.copy(), self.best.copy()
            out.csr = tuple(a.copy() for a in self.csr)
            out.last = self.last  # never written to: shared
        return out

    def closest(self, p: np.ndarray):
        """Exact closest points of ``p`` (K, 3): (points, triangle index, distance, region), as TriangleSet.closest."""
        p = np.asarray(p, dtype=np.float64)
        if self.last is not None and np.array_equal(self.last[0], p):
            return tuple(a.copy() for a in self.last[1])
        out = self._closest(p)
        self.last = (p.copy(), tuple(a.copy() for a in out))
        return out

    def _closest(self, p: np.ndarray):
        mesh = self.mesh
        if self.p0 is None or len(self.p0) != len(p):
            q, t, d, reg, self.csr = mesh.search(p, slack=self.want)
            self.p0, self.best = p.copy(), t.copy()
            self.searched += len(p)
            return q, t, d, reg
        indptr, cand, lb0, reach = self.csr
        moved = np.sqrt(_dot(p - self.p0, p - self.p0))
        # an upper bound: the distance to the last closest triangle
        t0 = self.best
        q0, _ = _closest_on_rows(p, np.take(mesh.tri_rows, t0, axis=0))
        ub = np.sqrt(_dot(q0 - p, q0 - p)) + mesh.eps
        fresh = moved + ub + mesh.radius + 2.0 * mesh.eps <= reach
        q = np.empty_like(p)
        t = np.empty(len(p), dtype=np.int64)
        d = np.empty(len(p))
        reg = np.empty(len(p), dtype=np.int8)
        rows = np.flatnonzero(fresh)
        if rows.size:
            # |c - p| - r >= |c - p0| - r - |p - p0|: the stored bounds first, then the disk bound
            counts = indptr[1:] - indptr[:-1]
            owner = np.repeat(np.arange(len(p)), counts)
            bound = np.where(fresh, ub + moved + mesh.eps, -np.inf)
            qq, tt, dd, rr = mesh._closest_among(p, owner, cand, lb0 <= bound[owner], ub, t0)
            q[rows], t[rows], d[rows], reg[rows] = qq, tt, dd, rr
            self.best[rows] = tt
        stale = np.flatnonzero(~fresh)
        if stale.size:
            # a point that moved little has its last closest triangle about as near as the nearest centroid's
            # (no tree lookup for it); one that moved far looks the nearest centroid up
            near = np.where(moved[stale] <= _NEAR_MOVE * mesh.radius, ub[stale], np.inf)
            qs, ts, ds, rs, found = mesh.search(p[stale], slack=self.want, bound=(near, t0[stale]))
            q[stale], t[stale], d[stale], reg[stale] = qs, ts, ds, rs
            self.p0[stale], self.best[stale] = p[stale], ts
            self.searched += stale.size
            self.csr = _merge_csr(self.csr, fresh, found)
        return q, t, d, reg


_NEAR_MOVE = 1.0


def _merge_csr(old, keep: np.ndarray, new):
    """The candidate lists of the points kept from ``old`` and, in order, of the others from ``new``."""
    indptr, cand, cdist, reach = old
    ip2, c2, e2, reach2 = new
    counts = indptr[1:] - indptr[:-1]
    counts2 = ip2[1:] - ip2[:-1]
    out_counts = counts.copy()
    out_counts[~keep] = counts2
    keep_flat = np.repeat(keep, counts)
    src_new = np.repeat(~keep, out_counts)
    out_ptr = np.concatenate([[0], np.cumsum(out_counts)])
    out_c = np.empty(out_ptr[-1], dtype=np.int64)
    out_e = np.empty(out_ptr[-1])
    out_c[~src_new], out_e[~src_new] = cand[keep_flat], cdist[keep_flat]
    out_c[src_new], out_e[src_new] = c2, e2
    out_reach = reach.copy()
    out_reach[~keep] = reach2
    return out_ptr, out_c, out_e, out_reach
