"""Design to a target: fit a discrete affine minimal net to reference geometry.

The unknowns are the generating polylines of the co-normal net
n_ij = u_i + v_j (eq. 4) and the position f_00; the net is always
f = lelievre(n) (eq. 5), so every iterate -- and the result -- is a net of
smoothly joined bilinear patches: planar vertex stars, conoidal strips, C^1
to round-off, whatever the target.  In closed form (see
:func:`~nodes.geometry.lelievre.lelievre`)

    f_ij = f_00 + a_i + b_j + v_j x u_i,   a_i = sum_{k<i} u_k x u_{k+1},   b_j = sum_{k<j} v_{k+1} x v_k,

with the gauge v_0 = 0 (u_i + w, v_j - w is the same co-normal net), so f is
quadratic in the 3 (M + N) unknowns and its Jacobian is exact and cheap: a
residual that depends on f through per-vertex weights y_ij contracts with
it through prefix sums over i and j (:func:`_contract`).

What is measured (each group with a weight, as a root mean square):

* ``surface``: the bilinear surface of the net, sampled on a grid, to the
  target: the exact distance to the closest point on the target's triangles,
  signed by the triangle's side (beyond the target's border: the distance to
  the border triangle's plane, so the net may overhang without being pulled);
* ``boundary`` (coverage, so the net can neither shrink nor slide off):
  samples of the target's border -- its open mesh edges, given boundary
  polylines, or a plan rectangle -- to the net's boundary polygon, and the
  net's boundary vertices to the target's border (in plan only, for a plan
  rectangle);
* ``handles``: vertex (i, j) at a point; corners are handles at the four corners;
* regularisers: ``fairness`` (second differences of the generators),
  ``ruling`` (a soft lower bound on the angle between the rulings) and
  ``star`` (co-normals kept star-shaped, no singular faces, fig. 3) and
  ``spacing`` (even steps along the generators: the smooth surface depends on
  the generator curves, not on how they are sampled, so without it the fit
  may crowd its vertices).

The solve (:func:`fit`) is Levenberg-Marquardt (scipy's ``least_squares``,
trust region, exact Jacobian).  It starts cold from the best-fitting single hypar --
a hyperbolic paraboloid z = q(x, y) fitted in the target's principal frame,
written over its asymptotic directions (a bilinear patch), sampled on the
M x N grid and, since eq. 5 fixes the orientation, in the index orientation
whose affine map from the standard Lelievre hypar n = (s, t, -1) has
det > 0 -- aligns it by an affine map (f -> A f + b, co-normals
n -> sqrt(det A) A^-T n; the alignment runs on a coarse sampling of the same
hypar, whose straight generators are then resampled exactly) and fits all
generators from there.  From the aligned hypar the fit lands in the basin of
a net near a hypar: it recovers such a net from its surface to round-off.
Or it starts warm from a given net (a re-fit after a small change converges
in a few iterations); a warm start that does not converge, or ends worse
than the single hypar, falls back to the cold start.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import Delaunay
from threadpoolctl import threadpool_limits

from ._closest import TriangleSet, boundary_edges, closest_on_segments
from .analysis import c1_defect
from .curves import subdivide_4pt
from .errors import GeometryError, NonFiniteError, ShapeError, as_integer, as_points, as_real
from .lelievre import conormal_determinants, lelievre
from .types import AffineMinimalNet, TranslationalNet

__all__ = [
    "FitWeights",
    "FitTarget",
    "FitResult",
    "prepare_target",
    "fit",
    "hypar_start",
    "net_deviation",
    "kinked_patchwork",
    "BOUNDARY_MODES",
    "MAX_FIT_VERTICES",
]

BOUNDARY_MODES = ("free", "plan", "curves")
"""Coverage: the target's own border (``free``), a plan rectangle (``plan``) or given polylines (``curves``)."""

MAX_FIT_VERTICES = 40_000
"""Largest net (rows x columns) fitted directly; the Jacobian is dense in the 3 (M + N) unknowns.

Larger nets: fit a coarser one and refine it (sec. 3.4, :func:`~nodes.geometry.refine.refine`)."""

_MAX_BOUNDARY_SAMPLES = 600
_METHOD = "trf"


@dataclass(frozen=True)
class FitWeights:
    """Weights of the residual groups (each group enters as its root mean square).

    Distances are measured in units of the target's bounding-box diagonal, the
    regularisers are dimensionless.
    """

    surface: float = 1.0
    boundary: float = 3.0
    handles: float = 1.0
    fairness: float = 1e-4
    spacing: float = 1e-2
    ruling: float = 1.0
    star: float = 1.0

    def checked(self) -> FitWeights:
        for name in ("surface", "boundary", "handles", "fairness", "spacing", "ruling", "star"):
            w = as_real(f"fit: weight {name}", getattr(self, name))
            if w < 0:
                raise GeometryError(f"fit: weight {name} must be >= 0, got {w}")
        return self


# --------------------------------------------------------------------------- the target


def _content_token(*arrays) -> str:
    h = hashlib.blake2b(digest_size=12)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _triangulate_cloud(p: np.ndarray) -> np.ndarray:
    """Triangles of a point cloud: Delaunay in its principal plane, long border triangles dropped."""
    c = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    uv = c @ vt[:2].T
    try:
        tri = Delaunay(uv).simplices
    except Exception as exc:  # QhullError: all points on a line, ...
        raise GeometryError(f"target: the points span no surface ({str(exc).splitlines()[0]})") from None
    e = np.concatenate([uv[tri[:, 1]] - uv[tri[:, 0]], uv[tri[:, 2]] - uv[tri[:, 1]], uv[tri[:, 0]] - uv[tri[:, 2]]])
    lengths = np.linalg.norm(e, axis=1).reshape(3, -1).max(axis=0)
    keep = lengths <= 3.0 * np.median(lengths)
    return tri[keep]


class FitTarget:
    """A target surface prepared for fitting: a triangle mesh (or a triangulated point cloud).

    Coordinates are kept normalised, x^ = (x - center) / scale with ``scale``
    the bounding-box diagonal; :meth:`to_world` maps back.  Prepare once and
    fit many times (a warm re-fit reuses the closest-point structure).

    Parameters
    ----------
    vertices : (V, 3) array
        Mesh vertices, or the points of a cloud when ``triangles`` is None.
    triangles : (T, 3) int array, optional
        Without them the points are triangulated (Delaunay in their
        principal plane, long border triangles dropped).
    """

    def __init__(self, vertices, triangles=None):
        v = as_points("target: points", vertices, ndim=2)
        if len(v) < 3:
            raise ShapeError(f"target: needs at least 3 points, got {len(v)}")
        if triangles is None:
            t = _triangulate_cloud(v)
        else:
            t = np.asarray(triangles)
            if t.ndim != 2 or t.shape[1] != 3 or (t.size and t.dtype.kind not in "iu"):
                raise ShapeError(f"target: triangles must be an (T, 3) integer array, got shape {t.shape} {t.dtype}")
            t = t.astype(np.int64)
            if t.size and (t.min() < 0 or t.max() >= len(v)):
                k = int(np.argwhere((t < 0) | (t >= len(v)))[0][0])
                raise ShapeError(f"target: triangle {k} has vertex indices {t[k].tolist()} outside 0..{len(v) - 1}")
        lo, hi = v.min(axis=0), v.max(axis=0)
        scale = float(np.linalg.norm(hi - lo))
        if not scale > 0:
            raise GeometryError("target: all points coincide")
        self.center = 0.5 * (lo + hi)
        self.scale = scale
        self.token = _content_token(v, t)
        self.world_vertices = v
        self.world_triangles = t
        vn = (v - self.center) / scale
        self.mesh = TriangleSet(vn, t)
        if len(self.mesh) == 0:
            raise GeometryError("target: every triangle is degenerate (zero area)")
        used = np.unique(self.mesh.triangles)
        if len(used) < 3:
            raise GeometryError("target: the triangles use fewer than 3 points")
        self.points = vn[used]
        be = boundary_edges(self.mesh.triangles)
        self.border = (vn[be[:, 0]], vn[be[:, 1]])
        # per-vertex area weights (a third of the adjacent triangle areas)
        w = np.zeros(len(vn))
        np.add.at(w, self.mesh.triangles.ravel(), np.repeat(self.mesh.areas / 3.0, 3))
        self.point_weights = w[used]
        flags = np.zeros((len(self.mesh.triangles), 3), dtype=bool)  # edge ab, bc, ca on the border
        if len(be):
            key = set(map(tuple, np.sort(be, axis=1).tolist()))
            tt = self.mesh.triangles
            for c, (p, q) in enumerate(((0, 1), (1, 2), (2, 0))):
                pairs = np.sort(tt[:, [p, q]], axis=1)
                flags[:, c] = [tuple(x) in key for x in pairs.tolist()]
        on_border = np.zeros(len(vn), dtype=bool)
        on_border[be.ravel()] = True
        self._border_edge = flags
        self._border_vertex = on_border[self.mesh.triangles]

    @property
    def n_points(self) -> int:
        return len(self.points)

    def to_world(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p) * self.scale + self.center

    def to_local(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, dtype=np.float64) - self.center) / self.scale

    def closest(self, p: np.ndarray):
        """(closest points, unit normals of their triangles, distance, on the target's border), normalised."""
        q, t, d = self.mesh.closest(p)
        n = self.mesh.normals[t]
        a, b, c = self.mesh.a[t], self.mesh.b[t], self.mesh.c[t]
        border = np.zeros(len(p), dtype=bool)
        tol = 1e-12
        for k, (x, y) in enumerate(((a, b), (b, c), (c, a))):
            e = y - x
            ee = np.einsum("ij,ij->i", e, e)
            s = np.einsum("ij,ij->i", q - x, e) / np.where(ee > 0, ee, 1.0)
            on = np.linalg.norm(x + s[:, None] * e - q, axis=1) <= tol * np.sqrt(ee)
            border |= on & self._border_edge[t, k]
        for k, x in enumerate((a, b, c)):
            border |= (np.linalg.norm(q - x, axis=1) <= tol) & self._border_vertex[t, k]
        return q, n, d, border


def prepare_target(points, triangles=None) -> FitTarget:
    """A :class:`FitTarget` from a triangle mesh (``points``, ``triangles``) or a point cloud (``points``).

    Examples
    --------
    >>> i, j = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5), indexing="ij")
    >>> t = prepare_target(np.stack([i, j, i * j], axis=-1).reshape(-1, 3))
    >>> t.n_points, round(t.scale, 6)
    (25, 3.464102)
    """
    return FitTarget(points, triangles)


# --------------------------------------------------------------------------- the Lelievre Jacobian


def _pack(c: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """x = (f_00, u_0 .. u_M-1, v_1 .. v_N-1) in the gauge v_0 = 0."""
    return np.concatenate([c, u.ravel(), v[1:].ravel()])


def _unpack(x: np.ndarray, M: int, N: int):
    c = x[:3]
    u = x[3:3 + 3 * M].reshape(M, 3)
    v = np.zeros((N, 3))
    v[1:] = x[3 + 3 * M:].reshape(N - 1, 3)
    return c, u, v


def _gauge(n: TranslationalNet, f00: np.ndarray) -> np.ndarray:
    """The unknowns of a co-normal net whose Lelievre net has f_00 at ``f00`` (v moved to v_0 = 0)."""
    return _pack(np.asarray(f00, dtype=float), n.u + n.v[0], n.v - n.v[0])


def _net(x: np.ndarray, M: int, N: int) -> np.ndarray:
    c, u, v = _unpack(x, M, N)
    f = lelievre(TranslationalNet(u, v), warn=False)
    return f + (c - f[0, 0])


def _contract(x: np.ndarray, M: int, N: int, rows: np.ndarray, vi: np.ndarray, vj: np.ndarray,
              y: np.ndarray, R: int) -> np.ndarray:
    """J[r] = sum over entries e of row r of y_e . d f[vi_e, vj_e] / dx: an (R, 3 (M + N)) dense matrix.

    With f_ij = c + a_i + b_j + v_j x u_i and y . ([w]_x d) = (y x w) . d:
    d a_i / d u_k contributes  (T_k x u_k-1) - (T_k+1 x u_k+1)  (T_k = sum over i >= k of Y_i),
    d b_j / d v_k contributes  (U_k+1 x v_k+1) - (U_k x v_k-1)  (U_k = sum over j >= k of Z_j),
    and v_j x u_i gives y x v_j on u_i and -(y x u_i) on v_j.
    """
    _, u, v = _unpack(x, M, N)
    P = 3 * (M + N)
    J = np.zeros((R, P))
    if len(rows) == 0:
        return J
    np.add.at(J[:, :3], rows, y)
    Y = np.zeros((R, M, 3))
    np.add.at(Y, (rows, vi), y)
    Z = np.zeros((R, N, 3))
    np.add.at(Z, (rows, vj), y)
    T = np.cumsum(Y[:, ::-1], axis=1)[:, ::-1]  # T[:, k] = sum_{i >= k} Y_i
    U = np.cumsum(Z[:, ::-1], axis=1)[:, ::-1]
    Ju = np.zeros((R, M, 3))
    if M > 1:
        Ju[:, 1:] += np.cross(T[:, 1:], u[None, :-1])
        Ju[:, :-1] -= np.cross(T[:, 1:], u[None, 1:])
    Jv = np.zeros((R, N, 3))
    if N > 1:
        Jv[:, :-1] += np.cross(U[:, 1:], v[None, 1:])
        Jv[:, 1:] -= np.cross(U[:, 1:], v[None, :-1])
    np.add.at(Ju, (rows, vi), np.cross(y, v[vj]))
    np.add.at(Jv, (rows, vj), -np.cross(y, u[vi]))
    J[:, 3:3 + 3 * M] = Ju.reshape(R, -1)
    J[:, 3 + 3 * M:] = Jv[:, 1:].reshape(R, -1)
    return J


# --------------------------------------------------------------------------- residuals


@dataclass
class _Spec:
    """Everything the residuals need besides the unknowns (normalised coordinates)."""

    target: FitTarget
    M: int  # the final net
    N: int
    weights: FitWeights
    mode: str
    border_segments: tuple  # (a, b) of the target's border (plan: 2D)
    border_samples: np.ndarray  # (K, 3) or (K, 2)
    handles: np.ndarray  # (H, 5): i, j, x, y, z in the final net's indices, normalised points
    min_ruling_cos: float  # cos of the smallest ruling angle allowed (1: off)


class _Level:
    """Residuals and Jacobians of one net size (m x n) for a :class:`_Spec`."""

    def __init__(self, spec: _Spec, m: int, n: int):
        self.spec, self.m, self.n = spec, m, n
        k = 2 if max(m, n) > 8 else 4  # vertices, edge midpoints, centres (and quarters on small nets)
        self.k = k
        s = np.arange((m - 1) * k + 1) / k
        t = np.arange((n - 1) * k + 1) / k
        S, T = np.meshgrid(s, t, indexing="ij")
        S, T = S.ravel(), T.ravel()
        pi = np.minimum(S.astype(np.int64), m - 2)
        pj = np.minimum(T.astype(np.int64), n - 2)
        a, b = S - pi, T - pj
        self.sample_i = np.stack([pi, pi + 1, pi, pi + 1], axis=1)
        self.sample_j = np.stack([pj, pj, pj + 1, pj + 1], axis=1)
        self.sample_w = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], axis=1)
        # the boundary polygon of the net, as vertex indices around it
        ii = np.concatenate([np.arange(m), np.full(n - 1, m - 1), np.arange(m - 2, -1, -1), np.zeros(n - 2, int)])
        jj = np.concatenate([np.zeros(m, int), np.arange(1, n), np.full(m - 1, n - 1), np.arange(n - 2, 0, -1)])
        self.loop = (ii.astype(np.int64), jj.astype(np.int64))
        # handles at fractional positions of this level
        h = spec.handles
        if len(h):
            fi = h[:, 0] * (m - 1) / (spec.M - 1)
            fj = h[:, 1] * (n - 1) / (spec.N - 1)
            hi = np.minimum(np.floor(fi).astype(np.int64), m - 2)
            hj = np.minimum(np.floor(fj).astype(np.int64), n - 2)
            ha, hb = fi - hi, fj - hj
            self.h_i = np.stack([hi, hi + 1, hi, hi + 1], axis=1)
            self.h_j = np.stack([hj, hj, hj + 1, hj + 1], axis=1)
            self.h_w = np.stack([(1 - ha) * (1 - hb), ha * (1 - hb), (1 - ha) * hb, ha * hb], axis=1)
        self.fair_scale = None

    # -- the residual groups, each as values plus per-vertex weights y ------------------

    def data_terms(self, f: np.ndarray):
        """Residuals that depend on the net f: (r, rows, vi, vj, y)."""
        spec, w = self.spec, self.spec.weights
        out_r, out_rows, out_i, out_j, out_y = [], [], [], [], []
        base = 0

        def add(r, rows, vi, vj, y):
            nonlocal base
            out_r.append(r)
            out_rows.append(rows + base)
            out_i.append(vi)
            out_j.append(vj)
            out_y.append(y)
            base += len(r)

        # surface samples -> target
        if w.surface > 0:
            W = self.sample_w
            x = np.einsum("sc,sck->sk", W, f[self.sample_i, self.sample_j])
            q, nrm, dist, border = spec.target.closest(x)
            d = x - q
            g = nrm.copy()
            inner = (~border) & (dist > 1e-14)
            sign = np.sign(np.einsum("ij,ij->i", d, nrm))
            sign[sign == 0] = 1.0
            g[inner] = (d[inner] / dist[inner, None]) * sign[inner, None]
            r = np.einsum("ij,ij->i", d, g)
            coef = w.surface / math.sqrt(len(x))
            S = len(x)
            rows = np.repeat(np.arange(S), 4)
            y = (coef * W.reshape(-1, 1)) * np.repeat(g, 4, axis=0)
            add(coef * r, rows, self.sample_i.ravel(), self.sample_j.ravel(), y)
        # coverage: target border samples -> the net's boundary polygon, and back
        if w.boundary > 0 and len(spec.border_samples):
            li, lj = self.loop
            poly = f[li, lj]
            nxt = np.roll(np.arange(len(li)), -1)
            plan = spec.mode == "plan"
            P = poly[:, :2] if plan else poly
            pa, pb = P, P[nxt]
            ps = spec.border_samples
            m_, s_, x_ = closest_on_segments(ps, pa, pb)
            d = x_ - ps
            e = pb[m_] - pa[m_]
            L = np.linalg.norm(e, axis=1)
            L = np.where(L > 0, L, 1.0)
            t = e / L[:, None]
            dim = ps.shape[1]
            inner = (s_ > 0) & (s_ < 1)
            Pp = np.eye(dim)[None] - t[:, :, None] * t[:, None, :]
            Ja = np.where(inner[:, None, None], (1 - s_)[:, None, None] * Pp + t[:, :, None] * d[:, None, :] / L[:, None, None],
                          np.where((s_ <= 0)[:, None, None], np.eye(dim)[None], 0.0))
            Jb = np.where(inner[:, None, None], s_[:, None, None] * Pp - t[:, :, None] * d[:, None, :] / L[:, None, None],
                          np.where((s_ >= 1)[:, None, None], np.eye(dim)[None], 0.0))
            K = len(ps)
            coef = w.boundary / math.sqrt(K + len(li))
            rows = np.repeat(np.arange(K * dim), 2)
            ia = np.stack([li[m_], li[nxt[m_]]], axis=1)
            ja = np.stack([lj[m_], lj[nxt[m_]]], axis=1)
            yy = np.stack([Ja, Jb], axis=2)  # (K, dim rows, 2 ends, dim)
            yy = np.transpose(yy, (0, 1, 2, 3)).reshape(K * dim, 2, dim)
            if plan:
                yy = np.concatenate([yy, np.zeros((K * dim, 2, 1))], axis=2)
            add(coef * d.ravel(), rows, np.repeat(ia, dim, axis=0).ravel(), np.repeat(ja, dim, axis=0).ravel(),
                coef * yy.reshape(-1, 3))
            # the net's boundary vertices -> the target's border
            ta, tb = spec.border_segments
            m2, s2, x2 = closest_on_segments(P, ta, tb)
            d2 = P - x2
            e2 = tb[m2] - ta[m2]
            L2 = np.linalg.norm(e2, axis=1)
            t2 = e2 / np.where(L2 > 0, L2, 1.0)[:, None]
            inner2 = (s2 > 0) & (s2 < 1)
            J2 = np.where(inner2[:, None, None], np.eye(dim)[None] - t2[:, :, None] * t2[:, None, :], np.eye(dim)[None])
            r2 = np.einsum("kab,kb->ka", J2, d2)
            Kv = len(li)
            rows2 = np.arange(Kv * dim)
            y2 = J2.reshape(Kv * dim, dim)
            if plan:
                y2 = np.concatenate([y2, np.zeros((Kv * dim, 1))], axis=1)
            add(coef * r2.ravel(), rows2, np.repeat(li, dim), np.repeat(lj, dim), coef * y2)
        # handles (and corners)
        if len(spec.handles) and w.handles > 0:
            H = len(spec.handles)
            x = np.einsum("hc,hck->hk", self.h_w, f[self.h_i, self.h_j])
            d = x - spec.handles[:, 2:5]
            coef = w.handles / math.sqrt(H)
            rows = np.repeat(np.arange(3 * H), 4)
            e = np.tile(np.eye(3), (H, 1))  # row (h, k) -> e_k
            wts = np.repeat(self.h_w, 3, axis=0)  # (3H, 4)
            y = (coef * wts.reshape(-1, 1)) * np.repeat(e, 4, axis=0)
            add(coef * d.ravel(), rows, np.repeat(self.h_i, 3, axis=0).ravel(), np.repeat(self.h_j, 3, axis=0).ravel(), y)
        # the ruling angle, softly bounded from below
        if spec.min_ruling_cos < 1.0 and w.ruling > 0:
            m, n = self.m, self.n
            I, Jg = np.meshgrid(np.arange(m - 1), np.arange(n - 1), indexing="ij")
            I, Jg = I.ravel(), Jg.ravel()
            corners = [((0, 0), (1, 0), (0, 1)), ((1, 0), (1, 1), (0, 0)), ((1, 1), (0, 1), (1, 0)), ((0, 1), (0, 0), (1, 1))]
            Q = len(I) * 4
            coef = w.ruling / math.sqrt(Q)
            r_all, vi_all, vj_all, y_all, rows_all = [], [], [], [], []
            for c, (o, p, q) in enumerate(corners):
                io, jo = I + o[0], Jg + o[1]
                ip, jp = I + p[0], Jg + p[1]
                iq, jq = I + q[0], Jg + q[1]
                e1 = f[ip, jp] - f[io, jo]
                e2 = f[iq, jq] - f[io, jo]
                l1 = np.maximum(np.linalg.norm(e1, axis=1), 1e-300)
                l2 = np.maximum(np.linalg.norm(e2, axis=1), 1e-300)
                cos = np.einsum("ij,ij->i", e1, e2) / (l1 * l2)
                sg = np.sign(cos)
                act = (np.abs(cos) > spec.min_ruling_cos).astype(float)
                r = act * (np.abs(cos) - spec.min_ruling_cos)
                g1 = (act * sg)[:, None] * (e2 / (l1 * l2)[:, None] - cos[:, None] * e1 / (l1 * l1)[:, None])
                g2 = (act * sg)[:, None] * (e1 / (l1 * l2)[:, None] - cos[:, None] * e2 / (l2 * l2)[:, None])
                rows = c * len(I) + np.arange(len(I))
                r_all.append(r)
                rows_all += [rows, rows, rows]
                vi_all += [ip, iq, io]
                vj_all += [jp, jq, jo]
                y_all += [g1, g2, -(g1 + g2)]
            add(coef * np.concatenate(r_all), np.concatenate(rows_all), np.concatenate(vi_all), np.concatenate(vj_all),
                coef * np.concatenate(y_all))
        if not out_r:
            return np.zeros(0), np.zeros(0, int), np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3))
        return (np.concatenate(out_r), np.concatenate(out_rows), np.concatenate(out_i), np.concatenate(out_j),
                np.concatenate(out_y))

    def generator_terms(self, x: np.ndarray):
        """Residuals on the generators themselves: fairness and star shape; (r, J)."""
        spec, w = self.spec, self.spec.weights
        m, n = self.m, self.n
        P = 3 * (m + n)
        rs, Js = [], []
        c, u, v = _unpack(x, m, n)
        if w.fairness > 0 and (m > 2 or n > 2):
            cnt = 3 * max(m - 2, 0) + 3 * max(n - 2, 0)
            coef = w.fairness / math.sqrt(cnt)
            # column of component a of u_k: 3 + 3k + a; of v_k: 3m + 3k + a (v_0 = 0 is no unknown)
            for gen, count, col0, first in ((u, m, 3, 0), (v, n, 3 * m, 1)):
                if count < 3:
                    continue
                scale = coef * (count - 1) ** 2
                r = scale * (gen[:-2] - 2 * gen[1:-1] + gen[2:])
                Jb = np.zeros((count - 2, 3, P))
                rr = np.arange(count - 2)
                for off, cf in ((0, 1.0), (1, -2.0), (2, 1.0)):
                    k = rr + off
                    ok = k >= first
                    for a in range(3):
                        Jb[rr[ok], a, col0 + 3 * k[ok] + a] += scale * cf
                rs.append(r.ravel())
                Js.append(Jb.reshape(-1, P))
        if w.spacing > 0 and (m > 2 or n > 2):
            # even spacing along the generators: (L_k+1 - L_k) / (L_k+1 + L_k), L_k = |g_k+1 - g_k|
            cnt = max(m - 2, 0) + max(n - 2, 0)
            coef = w.spacing / math.sqrt(cnt)
            for gen, count, col0, first in ((u, m, 3, 0), (v, n, 3 * m, 1)):
                if count < 3:
                    continue
                dg = gen[1:] - gen[:-1]
                L = np.maximum(np.linalg.norm(dg, axis=1), 1e-300)
                e = dg / L[:, None]
                L0, L1 = L[:-1], L[1:]
                S = L0 + L1
                r = coef * (L1 - L0) / S
                gL1 = coef * 2 * L0 / (S * S)  # d r / d L_k+1
                gL0 = -coef * 2 * L1 / (S * S)  # d r / d L_k
                J = np.zeros((count - 2, P))
                rr = np.arange(count - 2)
                # L_k depends on g_k (-e_k) and g_k+1 (+e_k); L_k+1 on g_k+1 (-e_k+1) and g_k+2 (+e_k+1)
                for k_off, vec in ((0, -gL0[:, None] * e[:-1]), (1, gL0[:, None] * e[:-1] - gL1[:, None] * e[1:]),
                                   (2, gL1[:, None] * e[1:])):
                    k = rr + k_off
                    ok = k >= first
                    for a in range(3):
                        J[rr[ok], col0 + 3 * k[ok] + a] += vec[ok, a]
                rs.append(r)
                Js.append(J)
        if w.star > 0 and m > 1 and n > 1:
            nn = u[:-1, None, :] + v[None, :-1, :]
            du = (u[1:] - u[:-1])[:, None, :]
            dv = (v[1:] - v[:-1])[None, :, :]
            du, dv = np.broadcast_to(du, nn.shape), np.broadcast_to(dv, nn.shape)
            D = np.einsum("ijk,ijk->ij", nn, np.cross(du, dv))
            ln, lu, lv = (np.maximum(np.linalg.norm(a, axis=-1), 1e-300) for a in (nn, du, dv))
            Dt = D / (ln * lu * lv)
            sigma = 1.0 if (Dt > 0).sum() >= (Dt < 0).sum() else -1.0
            tau = 0.05
            act = (tau - sigma * Dt) > 0
            coef = w.star / math.sqrt(D.size)
            r = coef * np.where(act, tau - sigma * Dt, 0.0)
            # d Dt = dD / P - Dt (dln/ln + dlu/lu + dlv/lv)
            gn = np.cross(du, dv) / (ln * lu * lv)[..., None] - Dt[..., None] * nn / (ln * ln)[..., None]
            gdu = np.cross(dv, nn) / (ln * lu * lv)[..., None] - Dt[..., None] * du / (lu * lu)[..., None]
            gdv = np.cross(nn, du) / (ln * lu * lv)[..., None] - Dt[..., None] * dv / (lv * lv)[..., None]
            fac = (-sigma * coef * act)[..., None]
            gn, gdu, gdv = gn * fac, gdu * fac, gdv * fac
            Q = D.size
            J = np.zeros((Q, P))
            I, Jx = np.meshgrid(np.arange(m - 1), np.arange(n - 1), indexing="ij")
            rows = np.arange(Q)
            I, Jx = I.ravel(), Jx.ravel()
            gn, gdu, gdv = gn.reshape(Q, 3), gdu.reshape(Q, 3), gdv.reshape(Q, 3)
            for a in range(3):  # n = u_i + v_j, du = u_i+1 - u_i, dv = v_j+1 - v_j
                np.add.at(J, (rows, 3 + 3 * I + a), gn[:, a] - gdu[:, a])
                np.add.at(J, (rows, 3 + 3 * (I + 1) + a), gdu[:, a])
                vj0 = Jx >= 1
                np.add.at(J, (rows[vj0], 3 + 3 * m + 3 * (Jx[vj0] - 1) + a), gn[vj0, a] - gdv[vj0, a])
                np.add.at(J, (rows, 3 + 3 * m + 3 * Jx + a), gdv[:, a])
            rs.append(r.ravel())
            Js.append(J)
        if not rs:
            return np.zeros(0), np.zeros((0, P))
        return np.concatenate(rs), np.vstack(Js)

    # -- the two parametrisations ------------------------------------------------------

    def residuals(self, x: np.ndarray, *, jacobian: bool = True, lazy: bool = False):
        """Residuals and Jacobian in the generator unknowns x (``lazy``: the Jacobian as a thunk)."""
        m, n = self.m, self.n
        f = _net(x, m, n)
        r1, rows, vi, vj, y = self.data_terms(f)
        r2, J2 = self.generator_terms(x)
        r = np.concatenate([r1, r2])
        if not jacobian:
            return r, None

        def jac():
            return np.vstack([_contract(x, m, n, rows, vi, vj, y, len(r1)), J2])

        return (r, jac) if lazy else (r, jac())

    def affine_residuals(self, p: np.ndarray, f0: np.ndarray, *, jacobian: bool = True, lazy: bool = False):
        """Residuals and Jacobian of the net A f0 + b, p = (A row-major, b): data terms only."""
        A, b = p[:9].reshape(3, 3), p[9:]
        f = f0 @ A.T + b
        r, rows, vi, vj, y = self.data_terms(f)
        if not jacobian:
            return r, None

        def jac():
            J = np.zeros((len(r), 12))
            contrib = (y[:, :, None] * f0[vi, vj][:, None, :]).reshape(-1, 9)
            np.add.at(J[:, :9], rows, contrib)
            np.add.at(J[:, 9:], rows, y)
            return J

        return (r, jac) if lazy else (r, jac())


# --------------------------------------------------------------------------- the start


def _principal_frame(target: FitTarget, mode: str) -> np.ndarray:
    """Rows: the plan axes and the normal of the target (world axes for a plan rectangle)."""
    if mode == "plan":
        return np.eye(3)
    p, w = target.points, target.point_weights
    c = p - np.average(p, axis=0, weights=w)
    cov = (c * w[:, None]).T @ c
    _, vecs = np.linalg.eigh(cov)
    R = vecs[:, ::-1].T.copy()  # largest variance first, the normal last
    if R[2, 2] < 0:
        R[2] = -R[2]
    if np.linalg.det(R) < 0:
        R[1] = -R[1]
    return R


def _std_conormals(m: int, n: int):
    """The standard Lelievre hypar n_ij = (s_i, t_j, -1) on [-1, 1]^2: f = (-t, -s, s t) (eq. 5)."""
    s = np.linspace(-1.0, 1.0, m)
    t = np.linspace(-1.0, 1.0, n)
    u = np.stack([s, np.zeros(m), -np.ones(m)], axis=1)
    v = np.stack([np.zeros(n), t, np.zeros(n)], axis=1)
    return TranslationalNet(u, v), s, t


def hypar_start(target: FitTarget, m: int, n: int, *, mode: str = "free", plan=None) -> tuple[np.ndarray, dict]:
    """The best-fitting single hypar as an m x n Lelievre net: its unknowns (normalised) and a description.

    In the target's principal frame (world axes for ``mode="plan"``) the
    quadric z = c + l . p + p^T H p / 2 is fitted to the target's points
    (area weighted), made indefinite if it is not, and written over its
    asymptotic directions d1, d2 as the bilinear patch
    (s d1 + t d2, h(s, t)) on the parallelogram that covers the target's
    plan (or the plan rectangle).  The index orientation (which direction
    runs along i) is the one whose affine map from the standard Lelievre
    hypar has det > 0 (eq. 5 fixes the orientation).
    """
    R = _principal_frame(target, mode)
    p = target.points @ R.T
    w = target.point_weights
    X, Y, Zc = p[:, 0], p[:, 1], p[:, 2]
    Amat = np.stack([np.ones_like(X), X, Y, X * X, X * Y, Y * Y], axis=1)
    sw = np.sqrt(w / w.sum())
    coef, *_ = np.linalg.lstsq(Amat * sw[:, None], Zc * sw, rcond=None)
    H = np.array([[2 * coef[3], coef[4]], [coef[4], 2 * coef[5]]])
    lam, vec = np.linalg.eigh(H)  # ascending
    big = max(abs(lam[0]), abs(lam[1]), 1e-2)
    if not (lam[0] < -1e-3 * big and lam[1] > 1e-3 * big):  # not a saddle: the nearest one that is
        if abs(lam[1]) >= abs(lam[0]):
            lam = np.array([-0.1 * max(abs(lam[1]), 1e-2), max(lam[1], 1e-2)])
        else:
            lam = np.array([min(lam[0], -1e-2), 0.1 * max(abs(lam[0]), 1e-2)])
        H = vec @ np.diag(lam) @ vec.T
        lin = np.stack([np.ones_like(X), X, Y], axis=1)
        rhs = Zc - 0.5 * np.einsum("ki,ij,kj->k", p[:, :2], H, p[:, :2])
        c3, *_ = np.linalg.lstsq(lin * sw[:, None], rhs * sw, rcond=None)
        coef = np.array([c3[0], c3[1], c3[2], 0.5 * H[0, 0], H[0, 1], 0.5 * H[1, 1]])
    e_neg, e_pos = vec[:, 0], vec[:, 1]
    d1 = math.sqrt(-lam[0]) * e_pos + math.sqrt(lam[1]) * e_neg
    d2 = math.sqrt(-lam[0]) * e_pos - math.sqrt(lam[1]) * e_neg
    d1, d2 = d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2)
    Bm = np.stack([d1, d2], axis=1)  # plan (x, y) = Bm (s, t)
    if plan is not None:
        xr = np.array([[plan[0], plan[1]], [plan[2], plan[1]], [plan[2], plan[3]], [plan[0], plan[3]]])
        st = np.linalg.solve(Bm, xr.T).T
    else:
        st = np.linalg.solve(Bm, p[:, :2].T).T
    lo, hi = st.min(axis=0), st.max(axis=0)
    lin = np.array([coef[1], coef[2]])
    Hm = np.array([[2 * coef[3], coef[4]], [coef[4], 2 * coef[5]]])
    h1, h2, h3 = lin @ d1, lin @ d2, d1 @ Hm @ d2

    def hypar(sv, tv):
        xy = sv[..., None] * d1 + tv[..., None] * d2
        z = coef[0] + sv * h1 + tv * h2 + sv * tv * h3
        return np.concatenate([xy, z[..., None]], axis=-1) @ R  # back to the normalised world frame

    n_std, _, _ = _std_conormals(m, n)
    L = lelievre(n_std, warn=False)
    best = None
    for swap in (False, True):
        a_lo, a_hi = (lo[1], hi[1]) if swap else (lo[0], hi[0])
        b_lo, b_hi = (lo[0], hi[0]) if swap else (lo[1], hi[1])
        si = np.linspace(a_lo, a_hi, m)
        tj = np.linspace(b_lo, b_hi, n)
        SI, TJ = np.meshgrid(si, tj, indexing="ij")
        D = hypar(TJ, SI) if swap else hypar(SI, TJ)
        # the affine map B L + b = D (exact: both are bilinear images of the grid)
        Lh = np.concatenate([L.reshape(-1, 3), np.ones((m * n, 1))], axis=1)
        sol, *_ = np.linalg.lstsq(Lh, D.reshape(-1, 3), rcond=None)
        B, b = sol[:3].T, sol[3]
        det = float(np.linalg.det(B))
        if det > 0 and (best is None or det > best[0]):
            best = (det, B, b, swap, D)
    if best is None:
        raise GeometryError("fit: the target's best single hypar is degenerate (no twist): cannot start")
    det, B, b, swap, D = best
    Bn = math.sqrt(det) * np.linalg.inv(B).T
    nn = TranslationalNet(n_std.u @ Bn.T, n_std.v @ Bn.T)
    x = _gauge(nn, D[0, 0])
    info = {"frame": R, "asymptotic_directions": (d1 @ R[:2], d2 @ R[:2]) if mode != "plan" else (d1, d2),
            "i_along": "d2" if swap else "d1", "quadric": coef}
    return x, info


# --------------------------------------------------------------------------- solving


@dataclass
class FitResult:
    """What :func:`fit` returns (world coordinates).

    ``net`` is an exact affine minimal net (f = lelievre(n) + f_00); ``deviation``
    the (M, N) distance of each vertex to the target; ``rms`` and ``max`` the
    deviation of the net's bilinear surface (sampled, ``report["samples"]`` per
    patch side) from the target; ``iterations`` the Levenberg-Marquardt
    iterations of all stages; ``start`` "cold" or "warm"; ``report`` the
    comparison with the best single hypar and the kinked patchwork (see
    :func:`fit`); ``x`` and ``cost`` the solution in the solver's unknowns
    (for a warm start).
    """

    net: AffineMinimalNet
    deviation: np.ndarray
    rms: float
    max: float
    iterations: int
    converged: bool
    start: str
    cost: float
    x: np.ndarray = field(repr=False)
    report: dict = field(default_factory=dict)
    hypar: AffineMinimalNet | None = None
    kinked: np.ndarray | None = None
    hypar_x: np.ndarray | None = field(default=None, repr=False)
    target_token: str = ""


class _Solver:
    def __init__(self, spec: _Spec, *, max_iterations: int, tolerance: float, callback=None):
        self.spec = spec
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self.callback = callback
        self.iterations = 0
        self.levels: dict[tuple[int, int], _Level] = {}

    def level(self, m: int, n: int) -> _Level:
        key = (m, n)
        if key not in self.levels:
            self.levels[key] = _Level(self.spec, m, n)
        return self.levels[key]

    def _run(self, fun, x0, stage: str, max_iter: int):
        """Levenberg-Marquardt (MINPACK through scipy's least_squares) on fun(x, lazy=True) -> (r, J thunk)."""
        cache: dict = {}

        def residual(x):
            key = x.tobytes()
            if cache.get("key") != key:
                r, thunk = fun(x)
                if not np.isfinite(r).all():
                    raise NonFiniteError(f"fit: non-finite residuals in stage {stage} (the net degenerated)")
                cache.update(key=key, r=r, thunk=thunk)
            return cache["r"]

        count = [0]

        def jac(x):
            r = residual(x)
            count[0] += 1  # one Jacobian per iteration
            if self.callback is not None:
                self.callback(stage, count[0], 0.5 * float(r @ r))
            J = cache["thunk"]()
            if not np.isfinite(J).all():
                raise NonFiniteError(f"fit: non-finite Jacobian in stage {stage} (the net degenerated)")
            return J

        tol = self.tolerance
        res = least_squares(residual, x0, jac=jac, method=_METHOD, x_scale="jac", ftol=tol, xtol=tol, gtol=tol,
                            max_nfev=max(2, max_iter))
        self.iterations += count[0]
        return res.x, float(res.cost), res.status > 0

    def align(self, x0: np.ndarray, m: int, n: int, max_iter: int = 60):
        """The best affine image of the net x0 (its co-normals mapped by sqrt(det A) A^-T)."""
        lvl = self.level(m, n)
        f0 = _net(x0, m, n)
        p0 = np.concatenate([np.eye(3).ravel(), np.zeros(3)])
        p, cost, ok = self._run(lambda p: lvl.affine_residuals(p, f0, lazy=True), p0, "align", max_iter)
        A, b = p[:9].reshape(3, 3), p[9:]
        det = float(np.linalg.det(A))
        if not det > 0:
            return x0, None
        c, u, v = _unpack(x0, m, n)
        Bn = math.sqrt(det) * np.linalg.inv(A).T
        x = _gauge(TranslationalNet(u @ Bn.T, v @ Bn.T), A @ f0[0, 0] + b)
        return x, cost

    def solve(self, x0: np.ndarray, m: int, n: int, max_iter: int, stage: str = "fit"):
        lvl = self.level(m, n)
        return self._run(lambda x: lvl.residuals(x, lazy=True), x0, stage, max_iter)

    def cost(self, x: np.ndarray, m: int, n: int) -> float:
        r, _ = self.level(m, n).residuals(x, jacobian=False)
        return 0.5 * float(r @ r)


def _resample(g: np.ndarray, count: int) -> np.ndarray:
    """A generating polyline at ``count`` points: 4-point refinement (sec. 3.4), resampled if the counts differ."""
    k = len(g)
    if count == k:
        return g.copy()
    if count - 1 == 2 * (k - 1):
        return subdivide_4pt(g, 1)
    levels = 0
    while (k - 1) * 2**levels < 4 * (count - 1) and levels < 8:
        levels += 1
    fine = subdivide_4pt(g, levels) if levels else g
    t = np.linspace(0.0, len(fine) - 1, count)
    i0 = np.minimum(np.floor(t).astype(int), len(fine) - 2)
    a = (t - i0)[:, None]
    return (1 - a) * fine[i0] + a * fine[i0 + 1]


def _refine_x(x: np.ndarray, m: int, n: int, m2: int, n2: int) -> np.ndarray:
    c, u, v = _unpack(x, m, n)
    return _pack(c, _resample(u, m2), _resample(v, n2))


def _levels(M: int, N: int, coarsest: int = 6) -> list[tuple[int, int]]:
    """Net sizes halving down to ``coarsest`` (4-point refinement steps, sec. 3.4), coarsest first."""
    def seq(K):
        out = [K]
        while out[-1] > coarsest:
            out.append(math.ceil((out[-1] - 1) / 2) + 1)
        return out[::-1]

    a, b = seq(M), seq(N)
    L = max(len(a), len(b))
    a = [a[0]] * (L - len(a)) + a
    b = [b[0]] * (L - len(b)) + b
    return list(zip(a, b))


# --------------------------------------------------------------------------- measures


def net_deviation(target: FitTarget, f: np.ndarray, *, samples: int = 4) -> dict:
    """How far a net's bilinear surface is from the target (world units).

    Returns ``rms`` and ``max`` of the distance of the surface sampled with
    ``samples`` points per patch side, ``vertex`` the (M, N) distance of each
    vertex, and ``coverage``: the largest distance of a target border point to
    the net's boundary polygon (how far the net falls short of the target's
    extent).
    """
    f = np.asarray(f, dtype=np.float64)
    M, N = f.shape[:2]
    fl = target.to_local(f)
    k = int(samples)
    s = np.arange((M - 1) * k + 1) / k
    t = np.arange((N - 1) * k + 1) / k
    S, T = np.meshgrid(s, t, indexing="ij")
    pi = np.minimum(S.astype(int), M - 2)
    pj = np.minimum(T.astype(int), N - 2)
    a, b = (S - pi)[..., None], (T - pj)[..., None]
    x = ((1 - a) * (1 - b) * fl[pi, pj] + a * (1 - b) * fl[pi + 1, pj] + (1 - a) * b * fl[pi, pj + 1]
         + a * b * fl[pi + 1, pj + 1]).reshape(-1, 3)
    _, _, d = target.mesh.closest(x)
    _, _, dv = target.mesh.closest(fl.reshape(-1, 3))
    ta, tb = target.border
    cov = 0.0
    if len(ta):
        ii = np.concatenate([np.arange(M), np.full(N - 1, M - 1), np.arange(M - 2, -1, -1), np.zeros(N - 2, int)])
        jj = np.concatenate([np.zeros(M, int), np.arange(1, N), np.full(M - 1, N - 1), np.arange(N - 2, 0, -1)])
        poly = fl[ii, jj]
        _, _, q = closest_on_segments(0.5 * (ta + tb), poly, np.roll(poly, -1, axis=0))
        cov = float(np.linalg.norm(q - 0.5 * (ta + tb), axis=1).max())
    sc = target.scale
    return {"rms": float(np.sqrt(np.mean(d * d))) * sc, "max": float(d.max()) * sc,
            "vertex": dv.reshape(M, N) * sc, "coverage": cov * sc}


def kinked_patchwork(target: FitTarget, f: np.ndarray) -> np.ndarray:
    """The target sampled on the grid of the net f: each vertex moved to its closest point on the target.

    Filled with bilinear patches this is the patchwork a user gets by putting
    hypar panels through points of the target: it lies on the target at the
    vertices, but its patches do not join smoothly (kinks across the edges).
    """
    f = np.asarray(f, dtype=np.float64)
    x = target.to_local(f).reshape(-1, 3)
    q, n, _, _ = target.closest(x)
    # onto the plane of the closest triangle: the closest point itself inside the target, and beyond its
    # border the border triangle's plane (vertices overhanging a corner do not collapse onto it)
    q = x - n * np.einsum("ij,ij->i", x - q, n)[:, None]
    return target.to_world(q).reshape(f.shape)


def _kink_deg(f: np.ndarray) -> float:
    try:
        a, b = c1_defect(f, samples=3)
    except GeometryError:
        return float("nan")
    return math.degrees(float(max(a.max(initial=0.0), b.max(initial=0.0))))


# --------------------------------------------------------------------------- the public solve


def _check_handles(handles, M: int, N: int, name: str = "handles") -> np.ndarray:
    if handles is None:
        return np.zeros((0, 5))
    try:
        h = np.asarray(handles, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"fit: {name} must be rows (i, j, x, y, z), got {type(handles).__name__}") from None
    if h.size == 0:
        return np.zeros((0, 5))
    if h.ndim == 1 and h.size == 5:
        h = h[None]
    if h.ndim != 2 or h.shape[1] != 5:
        raise ShapeError(f"fit: {name} must be rows (i, j, x, y, z), got shape {h.shape}")
    if not np.isfinite(h).all():
        k = int(np.argwhere(~np.isfinite(h))[0][0])
        raise NonFiniteError(f"fit: {name} row {k} is not finite: {h[k].tolist()}")
    for k, (i, j) in enumerate(h[:, :2]):
        if i != int(i) or j != int(j) or not (0 <= i < M) or not (0 <= j < N):
            raise ShapeError(f"fit: {name} row {k}: vertex (i, j) = ({i:g}, {j:g}) is outside the {M} x {N} net "
                             f"(0 <= i < {M}, 0 <= j < {N})")
    return h


def _border_data(target: FitTarget, mode: str, boundary, plan, M: int, N: int):
    """The target's border as segments and as samples (normalised; 2D for a plan rectangle)."""
    if mode == "plan":
        lo, hi = target.to_local(np.array([plan[0], plan[1], 0.0])), target.to_local(np.array([plan[2], plan[3], 0.0]))
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        a, b = corners, np.roll(corners, -1, axis=0)
    elif mode == "curves":
        segs_a, segs_b = [], []
        for k, poly in enumerate(boundary):
            p = target.to_local(poly)
            segs_a.append(p[:-1])
            segs_b.append(p[1:])
        a, b = np.concatenate(segs_a), np.concatenate(segs_b)
    else:
        a, b = target.border
    if len(a) == 0:
        return (a, b), np.zeros((0, a.shape[1] if a.ndim == 2 else 3))
    L = np.linalg.norm(b - a, axis=1)
    count = int(min(_MAX_BOUNDARY_SAMPLES, max(8 * (M + N), 64)))
    step = L.sum() / count
    per = np.maximum(1, np.round(L / max(step, 1e-300)).astype(int))
    idx = np.repeat(np.arange(len(a)), per)
    frac = (np.concatenate([np.arange(k) for k in per]) + 0.5) / np.repeat(per, per)
    samples = a[idx] + frac[:, None] * (b - a)[idx]
    keep = L[idx] > 0
    return (a, b), samples[keep]


def fit(target, rows, columns, **options) -> FitResult:
    """Fit a rows x columns affine minimal net to a target surface; see :func:`_fit` for the options.

    BLAS runs single-threaded inside: the matrices are small, and on a busy
    machine threaded BLAS makes them tens of times slower.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit(target, rows, columns, **options)


def _fit(
    target: FitTarget,
    rows: int,
    columns: int,
    *,
    boundary=None,
    boundary_mode: str = "free",
    plan=None,
    handles=None,
    corners=None,
    initial=None,
    weights: FitWeights = FitWeights(),
    min_ruling_angle: float = 0.0,
    max_iterations: int = 100,
    tolerance: float = 1e-8,
    callback=None,
) -> FitResult:
    """Fit a rows x columns affine minimal net to a target surface (see the module docstring).

    Parameters
    ----------
    target : FitTarget
        From :func:`prepare_target`.
    rows, columns : int >= 3
        M and N of the net (i runs over rows, j over columns).
    boundary : list of (K, 3) polylines, optional
        For ``boundary_mode="curves"``: the border the net's boundary reaches.
    boundary_mode : "free", "plan" or "curves"
        Coverage by the target's own border, by a plan rectangle, or by ``boundary``.
    plan : (x_min, y_min, x_max, y_max), optional
        The plan rectangle (default: the target's plan extent).
    handles : rows (i, j, x, y, z), optional
        Vertex f_ij pulled to the point (x, y, z) (weight ``weights.handles``).
        This is what direct manipulation sets: move one row and re-fit warm.
    corners : (4, 3) array, optional
        f_00, f_M0, f_MN, f_0N (the kernel's corner order): handles at the corners.
    initial : AffineMinimalNet or FitResult, optional
        A warm start (same size, or resampled to it).  Kept only if its solve
        converges and ends below the single hypar's cost; otherwise the cold
        start runs as well and the better result is returned.
    weights : FitWeights
    min_ruling_angle : float
        Degrees; a soft lower bound on the angle between the rulings (0: off).
    max_iterations : int
        Levenberg-Marquardt iterations per stage.
    tolerance : float
        Relative tolerance of the solve (cost, step and gradient).
    callback : callable(stage, iteration, cost), optional
        Called every iteration (may raise to cancel).

    Returns
    -------
    FitResult
        ``report`` holds, side by side, the fit, the best single hypar and the
        kinked patchwork (the target sampled on the same grid: the fit's
        vertices moved onto the target, filled with bilinear patches): their
        rms and max deviation, coverage gap and largest kink angle across
        edges (degrees), and the fit's iterations.

    Raises
    ------
    GeometryError
        Bad input (naming it), or a target the hypar start cannot handle.
    """
    if not isinstance(target, FitTarget):
        raise GeometryError(f"fit: target must be a FitTarget (prepare_target), got {type(target).__name__}")
    M = as_integer("fit: rows", rows, 3)
    N = as_integer("fit: columns", columns, 3)
    if M * N > MAX_FIT_VERTICES:
        raise ShapeError(f"fit: a {M} x {N} net has more than {MAX_FIT_VERTICES} vertices; fit a coarser net and "
                         "refine it (sec. 3.4)")
    unknowns = 3 * (M + N)
    if target.n_points < unknowns:
        raise ShapeError(f"fit: the target has {target.n_points} points, fewer than the {unknowns} unknowns of a "
                         f"{M} x {N} net")
    if boundary_mode not in BOUNDARY_MODES:
        raise GeometryError(f"fit: boundary_mode must be one of {list(BOUNDARY_MODES)}, got {boundary_mode!r}")
    weights = weights.checked()
    angle = as_real("fit: min_ruling_angle", min_ruling_angle)
    if not 0.0 <= angle < 90.0:
        raise GeometryError(f"fit: min_ruling_angle must lie in [0, 90) degrees, got {angle}")
    max_iterations = as_integer("fit: max_iterations", max_iterations, 1, 100_000)
    tolerance = as_real("fit: tolerance", tolerance)
    if not 0.0 < tolerance < 1.0:
        raise GeometryError(f"fit: tolerance must lie in (0, 1), got {tolerance}")
    if boundary_mode == "curves":
        if boundary is None or len(boundary) == 0:
            raise GeometryError("fit: boundary_mode 'curves' needs boundary polylines")
        boundary = [as_points(f"fit: boundary polyline {k}", p, ndim=2, min_shape=(2,)) for k, p in enumerate(boundary)]
    if boundary_mode == "plan":
        if plan is None:
            lo = target.world_vertices.min(axis=0)
            hi = target.world_vertices.max(axis=0)
            plan = (lo[0], lo[1], hi[0], hi[1])
        plan = [as_real(f"fit: plan[{k}]", c) for k, c in enumerate(plan)]
        if len(plan) != 4 or not (plan[2] > plan[0] and plan[3] > plan[1]):
            raise GeometryError(f"fit: plan must be (x_min, y_min, x_max, y_max) with max > min, got {plan}")
    h = _check_handles(handles, M, N)
    if corners is not None:
        c4 = as_points("fit: corners", corners, ndim=2)
        if c4.shape != (4, 3):
            raise ShapeError(f"fit: corners must be (4, 3) (f_00, f_M0, f_MN, f_0N), got {c4.shape}")
        idx = np.array([[0, 0], [M - 1, 0], [M - 1, N - 1], [0, N - 1]], float)
        h = np.concatenate([h, np.concatenate([idx, c4], axis=1)])
    hl = h.copy()
    if len(hl):
        hl[:, 2:] = target.to_local(h[:, 2:])
    (ba, bb), bs = _border_data(target, boundary_mode, boundary, plan, M, N)
    spec = _Spec(target, M, N, weights, boundary_mode, (ba, bb), bs, hl,
                 math.cos(math.radians(angle)) if angle > 0 else 1.0)
    solver = _Solver(spec, max_iterations=max_iterations, tolerance=tolerance, callback=callback)
    plan_local = None
    if boundary_mode == "plan":
        lo = target.to_local(np.array([plan[0], plan[1], 0.0]))
        hi = target.to_local(np.array([plan[2], plan[3], 0.0]))
        plan_local = (lo[0], lo[1], hi[0], hi[1])

    # the best single hypar, aligned (the reference of the report and of a warm start)
    levels = _levels(M, N)
    m0, n0 = levels[0]
    xh0, info = hypar_start(target, m0, n0, mode=boundary_mode, plan=plan_local)
    if isinstance(initial, FitResult) and initial.hypar_x is not None and initial.hypar_x.shape == xh0.shape \
            and initial.target_token == target.token:
        xh0 = initial.hypar_x  # the previous alignment: converges at once if nothing moved much
    xh, hcost = solver.align(xh0, m0, n0)
    if hcost is None:
        xh = xh0
    xh_full = _refine_x(xh, m0, n0, M, N)  # a hypar's generators are straight: exact
    if len(h):  # handles name vertices: take the labelling (i and/or j reversed, eq. 5 keeps) that suits them
        options = [_relabel(xh_full, M, N, ri, rj) for ri in (False, True) for rj in (False, True)]
        xh_full = min(options, key=lambda z: solver.cost(z, M, N))
    hypar_cost = solver.cost(xh_full, M, N)

    x_init = None
    if initial is not None:
        x_init = _initial_x(initial, target, M, N)
    best = warm = None
    start = "cold"
    if x_init is not None:
        warm = solver.solve(x_init, M, N, max_iterations, "warm")
        x, cost, ok = warm
        if ok and cost <= hypar_cost * (1 + 1e-9) and not _has_singular(x, M, N):
            best = warm
            start = "warm"
    if best is None:
        best = solver.solve(xh_full, M, N, max_iterations, "fit")
        if warm is not None and warm[1] < best[1] and not _has_singular(warm[0], M, N):
            best = warm
            start = "warm"
    x, cost, ok = best
    out = _result(target, solver, x, cost, ok, start, M, N, xh_full, info)
    out.hypar_x = xh
    out.target_token = target.token
    return out


def _relabel(x: np.ndarray, M: int, N: int, reverse_i: bool, reverse_j: bool) -> np.ndarray:
    """The same net with i and/or j reversed: its co-normals reversed the same way (eq. 5 holds as is)."""
    c, u, v = _unpack(x, M, N)
    f = _net(x, M, N)
    fi = f[::-1] if reverse_i else f
    fi = fi[:, ::-1] if reverse_j else fi
    u2 = u[::-1] if reverse_i else u
    v2 = v[::-1] if reverse_j else v
    return _gauge(TranslationalNet(u2, v2), fi[0, 0])


def _has_singular(x: np.ndarray, M: int, N: int) -> bool:
    c, u, v = _unpack(x, M, N)
    d = conormal_determinants(TranslationalNet(u, v))
    return not ((d > 0).all() or (d < 0).all())


def _initial_x(initial, target: FitTarget, M: int, N: int) -> np.ndarray:
    """The unknowns of a warm start (normalised), resampled to M x N."""
    if isinstance(initial, FitResult):
        initial = initial.net
    if not isinstance(initial, AffineMinimalNet) or initial.conormals is None:
        raise GeometryError(f"fit: initial must be an affine minimal net with its co-normals, got "
                            f"{type(initial).__name__}")
    n = initial.conormals
    f = as_points("fit: initial", initial.points, ndim=3)
    if f.shape[:2] != n.shape:
        raise ShapeError(f"fit: initial net {f.shape[:2]} and its co-normals {n.shape} differ in shape")
    sc = 1.0 / math.sqrt(target.scale)  # co-normals scale with the square root of lengths
    nl = TranslationalNet(n.u * sc, n.v * sc)
    x = _gauge(nl, target.to_local(f[0, 0]))
    m, k = n.shape
    if (m, k) != (M, N):
        x = _refine_x(x, m, k, M, N)
    return x


def _world_net(target: FitTarget, x: np.ndarray, M: int, N: int) -> AffineMinimalNet:
    c, u, v = _unpack(x, M, N)
    s = math.sqrt(target.scale)
    n = TranslationalNet(u * s, v * s)
    f = lelievre(n, warn=False)
    f += target.to_world(c) - f[0, 0]
    return AffineMinimalNet(f, n)


def _result(target, solver, x, cost, ok, start, M, N, xh, info) -> FitResult:
    net = _world_net(target, x, M, N)
    hyp = _world_net(target, xh, M, N)
    dev = net_deviation(target, net.points)
    hdev = net_deviation(target, hyp.points)
    kinked = kinked_patchwork(target, net.points)
    kdev = net_deviation(target, kinked)
    report = {
        "fit": {"rms": dev["rms"], "max": dev["max"], "coverage": dev["coverage"], "kink_deg": _kink_deg(net.points)},
        "best_hypar": {"rms": hdev["rms"], "max": hdev["max"], "coverage": hdev["coverage"],
                       "kink_deg": _kink_deg(hyp.points)},
        "kinked": {"rms": kdev["rms"], "max": kdev["max"], "coverage": kdev["coverage"],
                   "kink_deg": _kink_deg(kinked)},
        "iterations": solver.iterations,
        "samples": 4,
        "i_along": info.get("i_along"),
    }
    return FitResult(net, dev["vertex"], dev["rms"], dev["max"], solver.iterations, ok, start, cost, x, report,
                     hyp, kinked)
