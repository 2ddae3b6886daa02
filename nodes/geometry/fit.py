"""Design to a target: fit a discrete affine minimal net to reference geometry.

The unknowns are the generating polylines of the co-normal net
n_ij = u_i + v_j (eq. 4) and the position f_00; the net is always
f = lelievre(n) (eq. 5), so every iterate -- and the result -- is a net of
smoothly joined bilinear patches: planar vertex stars, conoidal strips, C^1
to round-off, whatever the target.  In closed form (see
:func:`~nodes.geometry.lelievre.lelievre`)

    f_ij = f_00 + a_i + b_j + v_j x u_i,   a_i = sum_{k<i} u_k x u_{k+1},   b_j = sum_{k<j} v_{k+1} x v_k,

with the gauge v_0 = 0 (u_i + w, v_j - w is the same co-normal net), so f is
quadratic in the x = 3 (M + N) unknowns and its Jacobian is exact.

What is measured (each group with a weight):

* ``surface``: the area-weighted mean square distance of the net's bilinear
  surface to the target, (1 / area of the target) times the integral of d^2
  over the net (trapezoidal rule on samples at the vertices, edge midpoints
  and patch centres; quarters too on small nets).  d is the exact distance to
  the closest point on the target's triangles, signed by the triangle's side;
  beyond the target's border the distance to the border triangle's plane, so
  the net may overhang without being pulled.  Weighting by area makes the
  measure a property of the surface, not of how the vertices sample it: a fit
  cannot improve it by crowding its vertices where the target is easy;
* ``boundary`` (coverage, so the net can neither shrink nor slide off):
  samples of the target's border -- its open mesh edges, given boundary
  polylines, or a plan rectangle -- to the net's boundary polygon, and the
  net's boundary vertices to the target's border (in plan only, for a plan
  rectangle);
* ``handles``: vertex (i, j) at a point; corners are handles at the four corners;
* ``pins``: vertices placed by hand, held firmly (a large weight each): a
  pinned vertex lands on its point to well within the tolerance wherever the
  net can reach it, and as near as it can get where it cannot (pins that ask
  for a non-planar vertex star);
* regularisers: ``fairness`` (second differences of the generators),
  ``spacing`` (even steps along the generators), ``ruling`` (a soft lower
  bound on the angle between the rulings) and ``star`` (co-normals kept
  star-shaped, no singular faces, fig. 3: a barrier that grows without bound
  as a face nears singular).

No fold.  Two neighbouring patches whose co-normal stars turn opposite ways
have opposite normals along their shared edge: the surface folds back on
itself (a C^1 angle of pi) while its stars stay planar and its strips
conoidal.  Every solve holds the orientation of its start: a step that turns
a face over is refused (a shorter one is tried), so a fit from an unfolded
start never folds; a pin only a folded net meets is held short, and
:func:`fit_messages` says which and by how much (``FitResult.pins_short``).

The normal equations.  Every residual above depends on the vertices of one
patch (data terms) or on u_i, u_i+1, v_j, v_j+1 (regularisers), so its
gradient is local in z = (f_00, a, b, u, v): f_ij = f_00 + a_i + b_j + v_j x u_i
touches five of those blocks.  The Gram matrix is gathered patch by patch in
z (12 x 12 per patch on the vertices, lifted to the patch's 27 z-coordinates),
and the prefix sums a(u), b(v) are applied after as suffix sums (x -> z is
the linear map T, J^T J = T^T (J_z^T J_z) T): the cost is linear in the
samples, and no row of the dense Jacobian is ever formed.

The solve is a Levenberg-Marquardt iteration on those 3 (M + N) normal
equations (Marquardt's scaling, Nielsen's damping update).  It stops when
the Gauss-Newton model says the next iteration could improve the root mean
square of the residuals by less than ``tolerance`` (a length: the fraction of
the target's bounding-box diagonal), or when two iterations in a row
improved it by less: the rms deviation changes by less than the tolerance.

The start.  Cold: the best-fitting single hypar -- a hyperbolic paraboloid
z = q(x, y) fitted in the target's principal frame, written over its
asymptotic directions (a bilinear patch), sampled on a coarse grid and, since
eq. 5 fixes the orientation, in the index orientation whose affine map from
the standard Lelievre hypar n = (s, t, -1) has det > 0 -- aligned by an
affine map (f -> A f + b, co-normals n -> sqrt(det A) A^-T n), then fitted
coarse to fine: a net of about 6 x 6, its generators refined by the 4-point
scheme (sec. 3.4) and fitted again at every doubling up to M x N.  From the
aligned hypar the fit lands in the basin of a net near a hypar: it recovers
such a net from its surface to round-off.  With pins, the cold start fits
the net without them first and then holds the pins from there, as dragging
them there would.  A file reopened with its pins is so fitted the way a
drag from the pin-free fit would go; after a long drag along another path
the two may end in different local minima (each exactly smooth, each meeting
the pins).  Warm: from a given net (a re-fit after a small change); it is
kept when it converges, and the cold start runs only when it does not (an
unfolded solve that ran out of iterations is kept over a cold fit that folds).  Closest points are
reused between iterations and between warm re-fits while the samples move
less than a certified bound (:class:`~nodes.geometry._closest.Footpoints`),
and so is the Gram matrix: an iteration after a step its model predicted
well takes the last one with the pins' rows formed afresh (the part that
moves most and costs least), and a warm re-fit of the same problem (a drag
step after the last) starts from the last solve's and from its damping; the
stopping rule is the same (``_levenberg_marquardt``).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import threading
from dataclasses import dataclass, field

import numpy as np

from ._closest import Footpoints, TriangleSet, closest_on_segments
from .analysis import c1_defect
from .curves import subdivide_4pt
from .errors import GeometryError, NonFiniteError, ShapeError, as_integer, as_points, as_real
from .lelievre import _determinants, lelievre, singular_faces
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
    "folded_faces",
    "fit_messages",
    "BOUNDARY_MODES",
    "MAX_FIT_VERTICES",
]

BOUNDARY_MODES = ("free", "plan", "curves")
"""Coverage: the target's own border (``free``), a plan rectangle (``plan``) or given polylines (``curves``)."""

MAX_FIT_VERTICES = 40_000
"""Largest net (rows x columns) fitted directly.

Larger nets: fit a coarser one and refine it (sec. 3.4, :func:`~nodes.geometry.refine.refine`)."""

_MAX_BOUNDARY_SAMPLES = 600
_COARSE_GAIN = 1e-2  # a coarse stage stops when an iteration could gain less than 1 % of its rms
_STEP_FRACTION = 0.25  # a step keeps every face's star measure above this fraction of min(its value, tau)
_STEP_HALVINGS = 12  # at most, a step is halved this often to keep to it
_STAR_TAU = 0.05  # the barrier on the co-normal stars acts below this normalised determinant
_SLOT_I = np.array([0, 1, 0, 1])  # the vertices of a patch: (0, 0), (1, 0), (0, 1), (1, 1)
_SLOT_J = np.array([0, 0, 1, 1])


@dataclass(frozen=True)
class FitWeights:
    """Weights of the residual groups.

    Distances are measured in units of the target's bounding-box diagonal, the
    regularisers are dimensionless.
    """

    surface: float = 1.0
    boundary: float = 3.0
    handles: float = 1.0
    pins: float = 300.0
    fairness: float = 1e-2
    spacing: float = 1e-1
    ruling: float = 1.0
    star: float = 1.0

    def checked(self) -> FitWeights:
        for name in ("surface", "boundary", "handles", "pins", "fairness", "spacing", "ruling", "star"):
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
    from scipy.spatial import Delaunay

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
        be = self.mesh.boundary
        self.border = (vn[be[:, 0]], vn[be[:, 1]])
        self.area = float(self.mesh.areas.sum())
        # per-vertex area weights (a third of the adjacent triangle areas)
        w = np.bincount(self.mesh.triangles.ravel(), np.repeat(self.mesh.areas / 3.0, 3), minlength=len(vn))
        self.point_weights = w[used]

    @property
    def n_points(self) -> int:
        return len(self.points)

    def to_world(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p) * self.scale + self.center

    def to_local(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, dtype=np.float64) - self.center) / self.scale

    def closest(self, p: np.ndarray, feet: Footpoints | None = None):
        """(closest points, unit normals of their triangles, distance, on the target's border), normalised.

        ``feet``: a :class:`~nodes.geometry._closest.Footpoints` of these
        query points (their candidates are reused while they move little).
        """
        q, t, d, region = (feet or self.mesh).closest(p)
        return q, self.mesh.normals[t], d, self.mesh.on_border(t, region)

    def footpoints(self) -> Footpoints:
        """A closest-point cache for a set of query points that will move (see :class:`Footpoints`)."""
        return Footpoints(self.mesh)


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


# --------------------------------------------------------------------------- unknowns and the Lelievre map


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


def _cross_rows(w: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """w_k x Y_k for w (k, 3) and Y (k, 3, K): the cross product along axis 1, column by column."""
    w0, w1, w2 = w[:, 0, None], w[:, 1, None], w[:, 2, None]
    return np.stack([w1 * Y[:, 2] - w2 * Y[:, 1], w2 * Y[:, 0] - w0 * Y[:, 2], w0 * Y[:, 1] - w1 * Y[:, 0]], axis=1)


def _z_size(m: int, n: int) -> int:
    return 3 + 6 * (m + n)


def _transpose_lift(u: np.ndarray, v: np.ndarray, gz: np.ndarray) -> np.ndarray:
    """T^T gz: gradients in z = (f_00, a, b, u, v) -> in x = (f_00, u, v_1..), for gz of shape (Z, K).

    With a_i = sum_{k<i} u_k x u_k+1 and y . (w x d) = d . (y x w):
    u_k gathers  u_k+1 x A_k+1 + A_k x u_k-1  (A_k = sum over i >= k of the a_i rows),
    v_k gathers  B_k+1 x v_k+1 + v_k-1 x B_k  (B_k = sum over j >= k of the b_j rows);
    a_0 = b_0 = 0 and v_0 = 0 are constants and drop out.
    """
    m, n = len(u), len(v)
    K = gz.shape[1]
    ga = gz[3:3 + 3 * m].reshape(m, 3, K)
    gb = gz[3 + 3 * m:3 + 3 * (m + n)].reshape(n, 3, K)
    gu = gz[3 + 3 * (m + n):3 + 6 * m + 3 * n].reshape(m, 3, K)
    gv = gz[3 + 6 * m + 3 * n:].reshape(n, 3, K)
    A = np.cumsum(ga[::-1], axis=0)[::-1]
    B = np.cumsum(gb[::-1], axis=0)[::-1]
    out_u = gu.copy()
    out_u[:-1] += _cross_rows(u[1:], A[1:])
    out_u[1:] -= _cross_rows(u[:-1], A[1:])
    out_v = gv.copy()
    out_v[:-1] -= _cross_rows(v[1:], B[1:])
    out_v[1:] += _cross_rows(v[:-1], B[1:])
    return np.concatenate([gz[:3], out_u.reshape(3 * m, K), out_v[1:].reshape(3 * (n - 1), K)])


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]_x for w (..., 3): (..., 3, 3) with [w]_x d = w x d."""
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


# --------------------------------------------------------------------------- samples of a net's surface


class _Samples:
    """Sample points of an m x n net's bilinear surface: k per patch side, with their patch and quadrature.

    Sample s lies in patch ``pid[s]`` at local (alpha, beta); ``w`` are its
    bilinear weights on the patch's vertices (slots (0,0), (1,0), (0,1),
    (1,1)), ``ds``/``dt`` those of the partial derivatives, ``quad`` the
    trapezoidal weights (per unit of parameter area, so sum(quad * |x_s x x_t|)
    is the surface's area), ``vertex`` the samples at the vertices (m, n order).
    """

    def __init__(self, m: int, n: int, k: int):
        self.m, self.n, self.k = m, n, k
        s = np.arange((m - 1) * k + 1) / k
        t = np.arange((n - 1) * k + 1) / k
        S, T = np.meshgrid(s, t, indexing="ij")
        S, T = S.ravel(), T.ravel()
        pi = np.minimum(np.floor(S).astype(np.int64), m - 2)
        pj = np.minimum(np.floor(T).astype(np.int64), n - 2)
        a, b = S - pi, T - pj
        self.pid = pi * (n - 1) + pj
        self.w = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], axis=1)
        self.ds = np.stack([-(1 - b), 1 - b, -b, b], axis=1)
        self.dt = np.stack([-(1 - a), -a, 1 - a, a], axis=1)
        ts = np.where((s == 0) | (s == m - 1), 0.5, 1.0) / k
        tt = np.where((t == 0) | (t == n - 1), 0.5, 1.0) / k
        self.quad = np.outer(ts, tt).ravel()
        nt = len(t)
        self.vertex = (np.arange(m)[:, None] * k * nt + np.arange(n)[None, :] * k).ravel()
        # the patches' vertices
        qi, qj = np.meshgrid(np.arange(m - 1), np.arange(n - 1), indexing="ij")
        self.patch_i, self.patch_j = qi.ravel(), qj.ravel()

    def __len__(self) -> int:
        return len(self.pid)

    def corners(self, f: np.ndarray) -> np.ndarray:
        """(Q, 4, 3): the vertices of every patch, in slot order."""
        return f[self.patch_i[:, None] + _SLOT_I, self.patch_j[:, None] + _SLOT_J]

    def points(self, f: np.ndarray, F: np.ndarray | None = None):
        """Sample points, tangents x_s, x_t and area elements |x_s x x_t| of the net f."""
        Fs = (self.corners(f) if F is None else F)[self.pid]
        X = np.einsum("sc,sck->sk", self.w, Fs)
        Xs = np.einsum("sc,sck->sk", self.ds, Fs)
        Xt = np.einsum("sc,sck->sk", self.dt, Fs)
        return X, Xs, Xt


def _surface_stats(target: FitTarget, smp: _Samples, f: np.ndarray, feet=None, seen=None) -> dict:
    """Deviation of the net f (normalised) from the target on the samples ``smp``: the parts of a report.

    ``seen``: (X, area elements, closest points, normals, distances) of these samples, if measured already.
    """
    if seen is None:
        X, Xs, Xt = smp.points(f)
        q, nrm, d, _ = target.closest(X, feet)
        A = np.linalg.norm(np.cross(Xs, Xt), axis=1)
    else:
        X, A, q, nrm, d = seen
    area = smp.quad * A
    total = float(area.sum())
    rms = math.sqrt(float(area @ (d * d)) / total) if total > 0 else float(np.sqrt(np.mean(d * d)))
    return {"rms": rms, "max": float(d.max()), "vertex": d[smp.vertex].reshape(smp.m, smp.n),
            "coverage": _coverage(target, f), "feet": (X[smp.vertex], q[smp.vertex], nrm[smp.vertex])}


def _loop(m: int, n: int):
    """The boundary polygon of an m x n net, as vertex indices around it."""
    ii = np.concatenate([np.arange(m), np.full(n - 1, m - 1), np.arange(m - 2, -1, -1), np.zeros(n - 2, int)])
    jj = np.concatenate([np.zeros(m, int), np.arange(1, n), np.full(m - 1, n - 1), np.arange(n - 2, 0, -1)])
    return ii.astype(np.int64), jj.astype(np.int64)


def _coverage(target: FitTarget, f: np.ndarray) -> float:
    """The largest distance of a target border point (edge midpoint) to the net's boundary polygon."""
    ta, tb = target.border
    if not len(ta):
        return 0.0
    ii, jj = _loop(*f.shape[:2])
    poly = f[ii, jj]
    mid = 0.5 * (ta + tb)
    _, _, q = closest_on_segments(mid, poly, np.roll(poly, -1, axis=0))
    return float(np.linalg.norm(q - mid, axis=1).max())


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
    pins: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))  # (P, 5) like handles, held firmly


@dataclass
class _Terms:
    """The residuals of one evaluation and what their gradients need.

    Data rows depend on the vertices of one patch: ``pid`` (R,), per-vertex
    gradients ``Y`` (R, 4, 3) in slot order.  Star rows: one per patch,
    gradients ``star_y`` (Q, 4, 3) on u_i, u_i+1, v_j, v_j+1.  Chain rows
    (fairness, spacing): z-columns ``chain_cols`` (C, 9) and values.  Pin
    rows come last (``n_pin`` of them: three per pin); their Jacobian is
    formed densely in the normal equations (they are few).
    """

    x: np.ndarray
    f: np.ndarray
    r: np.ndarray
    cost: float
    n_data: int
    pid: np.ndarray
    Y: np.ndarray
    star_y: np.ndarray | None
    n_star: int
    chain_cols: np.ndarray
    chain_vals: np.ndarray
    seen: tuple | None = None  # the surface samples: (X, area elements, closest points, normals, distances)
    n_pin: int = 0


class _FoldError(GeometryError):
    """A step of the solve would turn a face of the co-normal net over: the net would fold (see _Level._star)."""


_SCATTER_CHUNK = 2_000_000 // 729  # patches whose 27 x 27 blocks are gathered at once

_WORK = threading.local()
_WORK_BYTES = 64 << 20  # scratch kept per thread between solves, at most


def _work(name: str, shape: tuple) -> np.ndarray:
    """An uninitialised float array of ``shape``, kept per thread for the next call that asks for ``name``.

    The normal equations pass megabytes of temporaries (the patches' 27 x 27
    blocks) each time they are formed; memory freshly taken from the system is
    zeroed page by page on first touch, which cost more than the products
    themselves (a warm re-fit of a 21 x 21 net: about 2,400 page faults, 6 ms).
    Kept scratch is touched once per process.  Larger requests than the limit
    are plain allocations.
    """
    size = math.prod(shape)
    store = getattr(_WORK, "arrays", None)
    if store is None:
        store = _WORK.arrays = {}
    buf = store.get(name)
    if buf is None or buf.size < size:
        if 8 * (size + sum(b.size for k, b in store.items() if k != name)) > _WORK_BYTES:
            return np.empty(shape)
        buf = store[name] = np.empty(size)
    return buf[:size].reshape(shape)


@functools.lru_cache(maxsize=8)
def _level_structure(m: int, n: int):
    """The surface samples of an m x n net and the z-indices (Q, 27) of every patch's coordinates.

    They depend on the size alone (a warm re-fit, a drag step, reuses them); read-only.
    """
    smp = _Samples(m, n, 2 if max(m, n) > 8 else 4)
    # z-indices of every patch's 27 coordinates: f_00, a_i, a_i+1, b_j, b_j+1, u_i, u_i+1, v_j, v_j+1
    i, j = smp.patch_i, smp.patch_j
    blocks = np.stack([np.zeros_like(i), 3 + 3 * i, 6 + 3 * i, 3 + 3 * m + 3 * j, 6 + 3 * m + 3 * j,
                       3 + 3 * (m + n) + 3 * i, 6 + 3 * (m + n) + 3 * i,
                       3 + 6 * m + 3 * n + 3 * j, 6 + 6 * m + 3 * n + 3 * j], axis=1)
    zidx = (blocks[:, :, None] + np.arange(3)).reshape(len(i), 27)
    for a in (*vars(smp).values(), zidx):
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return smp, zidx


def _scatter_chunks(zidx: np.ndarray, Z: int) -> list:
    out = []
    for q0 in range(0, len(zidx), _SCATTER_CHUNK):
        idx = zidx[q0:q0 + _SCATTER_CHUNK]
        out.append((q0, (idx[:, :, None] * Z + idx[:, None, :]).ravel()))
    return out


@functools.lru_cache(maxsize=4)
def _one_scatter_index(m: int, n: int) -> list:
    """:func:`_scatter_chunks` of a net small enough for one chunk, kept (read-only)."""
    out = _scatter_chunks(_level_structure(m, n)[1], _z_size(m, n))
    out[0][1].setflags(write=False)
    return out


class _Level:
    """Residuals and normal equations of one net size (m x n) for a :class:`_Spec`."""

    def __init__(self, spec: _Spec, m: int, n: int):
        self.spec, self.m, self.n = spec, m, n
        smp, self.zidx = _level_structure(m, n)
        self.samples = smp
        self.quad = smp.quad / spec.target.area
        self.Q = (m - 1) * (n - 1)
        self.feet = spec.target.footpoints()
        # the boundary polygon: its vertices and segments, each with a patch and slots
        li, lj = _loop(m, n)
        self.loop = (li, lj)
        pi, pj = np.minimum(li, m - 2), np.minimum(lj, n - 2)
        self.loop_pid = pi * (n - 1) + pj
        self.loop_slot = (li - pi) + 2 * (lj - pj)
        ni, nj = np.roll(li, -1), np.roll(lj, -1)
        si, sj = np.minimum(np.minimum(li, ni), m - 2), np.minimum(np.minimum(lj, nj), n - 2)
        self.seg_pid = si * (n - 1) + sj
        self.seg_slots = np.stack([(li - si) + 2 * (lj - sj), (ni - si) + 2 * (nj - sj)], axis=1)
        # handles and pins at fractional positions of this level
        self.h_pid, self.h_w = self._fractional(spec.handles)
        self.p_pid, self.p_w = self._fractional(spec.pins)

    def _fractional(self, rows: np.ndarray):
        """(patch, bilinear weights (K, 4)) of the vertices (i, j) of the final net, at this level."""
        m, n, spec = self.m, self.n, self.spec
        fi = rows[:, 0] * (m - 1) / (spec.M - 1)
        fj = rows[:, 1] * (n - 1) / (spec.N - 1)
        hi = np.minimum(np.floor(fi).astype(np.int64), m - 2)
        hj = np.minimum(np.floor(fj).astype(np.int64), n - 2)
        ha, hb = fi - hi, fj - hj
        return hi * (n - 1) + hj, np.stack([(1 - ha) * (1 - hb), ha * (1 - hb), (1 - ha) * hb, ha * hb], axis=1)

    def _at(self, f: np.ndarray, pid: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The points of the net f at fractional vertices (patch ``pid``, bilinear weights ``w``)."""
        F = f[(pid // (self.n - 1))[:, None] + _SLOT_I, (pid % (self.n - 1))[:, None] + _SLOT_J]
        return np.einsum("hc,hck->hk", w, F)

    # -- evaluation ---------------------------------------------------------------------

    def evaluate(self, x: np.ndarray, feet: Footpoints | None = None, orient=None) -> _Terms:
        """All residuals at x (``feet``: the closest-point cache of the surface samples, default the level's;
        ``orient``: the orientation held, see :meth:`orientation`, default the net's own)."""
        m, n = self.m, self.n
        f = _net(x, m, n)
        rs, pids, Ys = [], [], []
        _, u, v = _unpack(x, m, n)
        star_r, star_y = self._star(u, v, orient)  # first: a step that folds the net is refused before closest points
        seen = self._data_terms(f, rs, pids, Ys, self.feet if feet is None else feet)
        n_data = sum(len(r) for r in rs)
        if star_r is not None:
            rs.append(star_r)
        chain_r, cols, vals = self._chains(u, v)
        rs.append(chain_r)
        n_pin = 3 * len(self.p_pid)
        if n_pin:
            rs.append(self.spec.weights.pins * (self._at(f, self.p_pid, self.p_w) - self.spec.pins[:, 2:5]).ravel())
        r = np.concatenate(rs) if rs else np.zeros(0)
        if not np.isfinite(r).all():
            raise NonFiniteError("fit: non-finite residuals (the net degenerated)")
        pid = np.concatenate(pids) if pids else np.zeros(0, np.int64)
        Y = np.concatenate(Ys) if Ys else np.zeros((0, 4, 3))
        return _Terms(x, f, r, 0.5 * float(r @ r), n_data, pid, Y, star_y, 0 if star_r is None else len(star_r),
                      cols, vals, seen, n_pin)

    def _data_terms(self, f, rs, pids, Ys, feet):
        """Append the data rows (residuals, patches, per-vertex gradients); returns what the surface samples saw."""
        spec, w = self.spec, self.spec.weights
        seen = None
        # the surface: sqrt(quad A / area) times the signed distance, A = |x_s x x_t|
        if w.surface > 0:
            smp = self.samples
            F = smp.corners(f)
            X, Xs, Xt = smp.points(f, F)
            q, nrm, dist, border = spec.target.closest(X, feet)
            d = X - q
            g = nrm.copy()
            inner = (~border) & (dist > 1e-14)
            sign = np.sign(np.einsum("ij,ij->i", d, nrm))
            sign[sign == 0] = 1.0
            g[inner] = (d[inner] / dist[inner, None]) * sign[inner, None]
            rho = np.einsum("ij,ij->i", d, g)
            Nv = np.cross(Xs, Xt)
            A = np.maximum(np.linalg.norm(Nv, axis=1), 1e-300)
            nh = Nv / A[:, None]
            sq = np.sqrt(self.quad * A)
            coef = w.surface
            dA_s, dA_t = np.cross(Xt, nh), np.cross(nh, Xs)
            half = rho * self.quad / (2.0 * sq)
            Y = coef * (sq[:, None, None] * smp.w[:, :, None] * g[:, None, :]
                        + half[:, None, None] * (smp.ds[:, :, None] * dA_s[:, None, :]
                                                 + smp.dt[:, :, None] * dA_t[:, None, :]))
            rs.append(coef * sq * rho)
            pids.append(smp.pid)
            Ys.append(Y)
            seen = (X, A, q, nrm, dist)
        if w.boundary > 0 and len(spec.border_samples):
            self._coverage_terms(f, rs, pids, Ys)
        # handles (and corners)
        if len(spec.handles) and w.handles > 0:
            Hn = len(spec.handles)
            d = self._at(f, self.h_pid, self.h_w) - spec.handles[:, 2:5]
            coef = w.handles / math.sqrt(Hn)
            Y = np.zeros((Hn, 3, 4, 3))
            for a in range(3):
                Y[:, a, :, a] = coef * self.h_w
            rs.append(coef * d.ravel())
            pids.append(np.repeat(self.h_pid, 3))
            Ys.append(Y.reshape(3 * Hn, 4, 3))
        if spec.min_ruling_cos < 1.0 and w.ruling > 0:
            self._ruling_terms(f, rs, pids, Ys)
        return seen

    def _coverage_terms(self, f, rs, pids, Ys):
        """Target border samples -> the net's boundary polygon, and the net's boundary vertices -> the border."""
        spec, w = self.spec, self.spec.weights
        li, lj = self.loop
        poly = f[li, lj]
        nxt = np.roll(np.arange(len(li)), -1)
        plan = spec.mode == "plan"
        P = poly[:, :2] if plan else poly
        dim = P.shape[1]
        eye = np.eye(dim)[None]
        ps = spec.border_samples
        seg, s, x = closest_on_segments(ps, P, P[nxt])
        d = x - ps
        e = P[nxt[seg]] - P[seg]
        L = np.linalg.norm(e, axis=1)
        L = np.where(L > 0, L, 1.0)
        t = e / L[:, None]
        inner = ((s > 0) & (s < 1))[:, None, None]
        Pp = eye - t[:, :, None] * t[:, None, :]
        td = t[:, :, None] * d[:, None, :] / L[:, None, None]
        Ja = np.where(inner, (1 - s)[:, None, None] * Pp + td, np.where((s <= 0)[:, None, None], eye, 0.0))
        Jb = np.where(inner, s[:, None, None] * Pp - td, np.where((s >= 1)[:, None, None], eye, 0.0))
        K = len(ps)
        coef = w.boundary / math.sqrt(K + len(li))
        Y = np.zeros((K, dim, 4, 3))
        rows = np.arange(K)
        slots = self.seg_slots[seg]
        Y[rows, :, slots[:, 0], :dim] = coef * Ja
        Y[rows, :, slots[:, 1], :dim] += coef * Jb  # += : a one-segment loop would put both ends in one slot
        rs.append(coef * d.ravel())
        pids.append(np.repeat(self.seg_pid[seg], dim))
        Ys.append(Y.reshape(K * dim, 4, 3))
        # the net's boundary vertices -> the target's border
        ta, tb = spec.border_segments
        seg2, s2, x2 = closest_on_segments(P, ta, tb)
        d2 = P - x2
        e2 = tb[seg2] - ta[seg2]
        L2 = np.linalg.norm(e2, axis=1)
        t2 = e2 / np.where(L2 > 0, L2, 1.0)[:, None]
        inner2 = ((s2 > 0) & (s2 < 1))[:, None, None]
        J2 = np.where(inner2, eye - t2[:, :, None] * t2[:, None, :], eye)
        Kv = len(li)
        Y2 = np.zeros((Kv, dim, 4, 3))
        Y2[np.arange(Kv), :, self.loop_slot, :dim] = coef * J2
        rs.append(coef * np.einsum("kab,kb->ka", J2, d2).ravel())
        pids.append(np.repeat(self.loop_pid, dim))
        Ys.append(Y2.reshape(Kv * dim, 4, 3))

    def _ruling_terms(self, f, rs, pids, Ys):
        """The angle between the edges at every patch corner, softly bounded from below."""
        spec, w = self.spec, self.spec.weights
        F = self.samples.corners(f)
        Q = self.Q
        coef = w.ruling / math.sqrt(4 * Q)
        for o, p, q in ((0, 1, 2), (1, 3, 0), (3, 2, 1), (2, 0, 3)):  # corner, and its two neighbours
            e1, e2 = F[:, p] - F[:, o], F[:, q] - F[:, o]
            l1 = np.maximum(np.linalg.norm(e1, axis=1), 1e-300)
            l2 = np.maximum(np.linalg.norm(e2, axis=1), 1e-300)
            cos = np.einsum("ij,ij->i", e1, e2) / (l1 * l2)
            act = (np.abs(cos) > spec.min_ruling_cos).astype(float)
            sg = (act * np.sign(cos))[:, None]
            g1 = sg * (e2 / (l1 * l2)[:, None] - cos[:, None] * e1 / (l1 * l1)[:, None])
            g2 = sg * (e1 / (l1 * l2)[:, None] - cos[:, None] * e2 / (l2 * l2)[:, None])
            Y = np.zeros((Q, 4, 3))
            Y[:, p], Y[:, q], Y[:, o] = coef * g1, coef * g2, -coef * (g1 + g2)
            rs.append(coef * act * (np.abs(cos) - spec.min_ruling_cos))
            pids.append(np.arange(Q))
            Ys.append(Y)

    def orientation(self, x: np.ndarray):
        """(sigma, folded) of the net x: the sign of most co-normal stars, and the faces turned the other way.

        A solve from x holds this orientation: a step that turns another face over (a fold) is refused.
        """
        _, u, v = _unpack(x, self.m, self.n)
        D = _determinants(u, v)
        sigma = 1.0 if (D > 0).sum() >= (D < 0).sum() else -1.0
        return sigma, sigma * D <= 0

    def star_measure(self, x: np.ndarray, orient) -> np.ndarray:
        """s = sigma det(n_ij, du_i, dv_j) / (|n| |du| |dv|) of every face not turned over at the start (see
        :meth:`_star`): what the barrier keeps positive."""
        _, u, v = _unpack(x, self.m, self.n)
        nn = u[:-1, None, :] + v[None, :-1, :]
        du, dv = (u[1:] - u[:-1])[:, None, :], (v[1:] - v[:-1])[None, :, :]
        D = _determinants(u, v)
        P = np.linalg.norm(nn, axis=-1) * np.linalg.norm(du, axis=-1) * np.linalg.norm(dv, axis=-1)
        sigma, hinge = orient
        return (sigma * D / np.maximum(P, 1e-300))[~hinge]

    def step_limit(self, x: np.ndarray, step: np.ndarray, orient) -> np.ndarray:
        """``step`` halved (its direction kept) until no face's star measure falls below ``_STEP_FRACTION`` of
        its value at x or of the barrier's threshold, whichever is less: the fraction-to-the-boundary rule of
        interior-point methods.  A step never runs far past the barrier it is modelled on: one that folds the
        net would be refused, and each refusal doubled the damping's growth (Nielsen), so a drag that brings a
        face near singular crept on for iterations at a damping many orders too high."""
        s0 = self.star_measure(x, orient)
        if not len(s0):
            return step
        floor = _STEP_FRACTION * np.minimum(s0, _STAR_TAU)
        t = 1.0
        for _ in range(_STEP_HALVINGS):
            if (self.star_measure(x + t * step, orient) >= floor).all():
                break
            t *= 0.5
        return step if t == 1.0 else t * step

    def _star(self, u, v, orient=None):
        """Co-normals kept star-shaped, no singular faces (fig. 3): a barrier on s = det(n_ij, du_i, dv_j) /
        (|n| |du| |dv|) in the orientation ``orient`` (of the start; default of u, v).

        Per face, r = tau (tau - s) / s for 0 < s < tau: like the hinge tau - s near tau, and growing without
        bound as the face nears singular, so no finite pull folds the net.  A face already turned over at the
        start (``orient[1]``) gets the hinge, which turns it back; any other face reaching s <= 0 raises
        :class:`_FoldError` (the step that would fold the net is refused).
        """
        w = self.spec.weights.star
        nn = u[:-1, None, :] + v[None, :-1, :]
        du = np.broadcast_to((u[1:] - u[:-1])[:, None, :], nn.shape)
        dv = np.broadcast_to((v[1:] - v[:-1])[None, :, :], nn.shape)
        cr = np.cross(du, dv)
        D = np.einsum("ijk,ijk->ij", nn, cr)
        if orient is None:
            sigma = 1.0 if (D > 0).sum() >= (D < 0).sum() else -1.0
            hinge = sigma * D <= 0
        else:
            sigma, hinge = orient
        s = sigma * D
        if (~hinge & (s <= 0)).any():
            raise _FoldError("fit: the step folds the net")
        if not w > 0:
            return None, None
        ln, lu, lv = (np.maximum(np.linalg.norm(a, axis=-1), 1e-300) for a in (nn, du, dv))
        P = ln * lu * lv
        Dt = D / P
        s = s / P
        tau = _STAR_TAU
        coef = w / math.sqrt(D.size)
        act = s < tau
        bar = act & ~hinge
        sb = np.where(bar, s, tau)
        r = coef * np.where(bar, tau * (tau - sb) / sb, np.where(act, tau - s, 0.0))
        drds = coef * np.where(bar, -(tau / sb) ** 2, np.where(act, -1.0, 0.0))
        gn = cr / P[..., None] - Dt[..., None] * nn / (ln * ln)[..., None]
        gdu = np.cross(dv, nn) / P[..., None] - Dt[..., None] * du / (lu * lu)[..., None]
        gdv = np.cross(nn, du) / P[..., None] - Dt[..., None] * dv / (lv * lv)[..., None]
        fac = (sigma * drds)[..., None]
        gn, gdu, gdv = gn * fac, gdu * fac, gdv * fac
        # n = u_i + v_j, du = u_i+1 - u_i, dv = v_j+1 - v_j
        Y = np.stack([gn - gdu, gdu, gn - gdv, gdv], axis=2).reshape(-1, 4, 3)
        return r.ravel(), Y

    def _chains(self, u, v):
        """Fairness (second differences) and spacing (even steps) of the generators: rows on 3 generator points."""
        w = self.spec.weights
        m, n = self.m, self.n
        rs, cols, vals = [], [], []
        gens = ((u, m, 3 + 3 * (m + n)), (v, n, 3 + 6 * m + 3 * n))  # a generator, its length, its z-offset
        if w.fairness > 0 and (m > 2 or n > 2):
            coef = w.fairness / math.sqrt(3 * max(m - 2, 0) + 3 * max(n - 2, 0))
            for gen, count, z0 in gens:
                if count < 3:
                    continue
                scale = coef * (count - 1) ** 2
                rs.append((scale * (gen[:-2] - 2 * gen[1:-1] + gen[2:])).ravel())
                k = np.arange(count - 2)[:, None, None]
                a = np.arange(3)[None, :, None]
                c = z0 + 3 * (k + np.arange(3)[None, None, :]) + a  # (k, component, three points)
                cv = np.zeros((count - 2, 3, 9), dtype=np.int64)
                vv = np.zeros((count - 2, 3, 9))
                cv[..., :3] = c
                cv[..., 3:] = c[..., :1]
                vv[..., :3] = scale * np.array([1.0, -2.0, 1.0])
                cols.append(cv.reshape(-1, 9))
                vals.append(vv.reshape(-1, 9))
        if w.spacing > 0 and (m > 2 or n > 2):
            # (L_k+1 - L_k) / (L_k+1 + L_k), L_k = |g_k+1 - g_k|
            coef = w.spacing / math.sqrt(max(m - 2, 0) + max(n - 2, 0))
            for gen, count, z0 in gens:
                if count < 3:
                    continue
                dg = gen[1:] - gen[:-1]
                L = np.maximum(np.linalg.norm(dg, axis=1), 1e-300)
                e = dg / L[:, None]
                L0, L1 = L[:-1], L[1:]
                S = L0 + L1
                rs.append(coef * (L1 - L0) / S)
                gL1 = (coef * 2 * L0 / (S * S))[:, None]
                gL0 = (-coef * 2 * L1 / (S * S))[:, None]
                vv = np.concatenate([-gL0 * e[:-1], gL0 * e[:-1] - gL1 * e[1:], gL1 * e[1:]], axis=1)
                k = np.arange(count - 2)[:, None]
                cols.append(z0 + 3 * k + np.arange(9)[None, :])
                vals.append(vv)
        if not rs:
            return np.zeros(0), np.zeros((0, 9), np.int64), np.zeros((0, 9))
        return np.concatenate(rs), np.concatenate(cols), np.concatenate(vals)

    # -- the normal equations ---------------------------------------------------------------

    def _lift(self, u: np.ndarray, v: np.ndarray, patches=slice(None), scratch: str | None = None) -> np.ndarray:
        """(Q, 12, 27): d f(patch vertices) / d z(patch coordinates), for the patches selected.

        df_ij = df_00 + da_i + db_j + [v_j]x du_i - [u_i]x dv_j.  ``scratch``: written into the thread's
        scratch array of that name (see :func:`_work`; valid until the next call asking for it).
        """
        pi, pj = self.samples.patch_i[patches], self.samples.patch_j[patches]
        if scratch is None:
            L = np.zeros((len(pi), 4, 3, 9, 3))
        else:
            L = _work(scratch, (len(pi), 4, 3, 9, 3))
            L.fill(0.0)
        eye = np.eye(3)
        for s, (di, dj) in enumerate(zip(_SLOT_I, _SLOT_J)):
            L[:, s, :, 0] = eye
            L[:, s, :, 1 + di] = eye
            L[:, s, :, 3 + dj] = eye
            L[:, s, :, 5 + di] = _skew(v[pj + dj])
            L[:, s, :, 7 + dj] = -_skew(u[pi + di])
        return L.reshape(len(pi), 12, 27)

    def _scatter_index(self, Z: int):
        """(first patch, flat indices into the Z x Z matrix of its patches' 27 x 27 blocks), chunk by chunk."""
        if self.Q <= _SCATTER_CHUNK:  # one chunk: kept for the next fits of this size
            return _one_scatter_index(self.m, self.n)
        return _scatter_chunks(self.zidx, Z)

    def normal(self, terms: _Terms):
        """J^T J and J^T r in the unknowns x, gathered patch by patch in z (see the module docstring), and
        Marquardt's scaling."""
        return self.normal_kept(terms)[:3]

    def normal_kept(self, terms: _Terms):
        """:meth:`normal`, and the part of J^T J a later model may keep: all of it but the pins' rows.

        The pins' rows carry a weight hundreds of times the others' and a
        Jacobian that moves with the net: their part of J^T J changes most
        from point to point, and costs least to form again (three rows a pin).
        See :meth:`refresh`.
        """
        m, n, Q = self.m, self.n, self.Q
        _, u, v = _unpack(terms.x, m, n)
        Z = _z_size(m, n)
        rd = terms.r[:terms.n_data]
        Yf = terms.Y.reshape(-1, 12)
        H = _work("normal.H", (Q, 12, 12))
        H.fill(0.0)
        h = np.zeros((Q, 12))
        if len(rd):  # the rows of every patch, padded to the longest: one batched product
            order = np.argsort(terms.pid, kind="stable")
            ps = terms.pid[order]
            first = np.concatenate([[True], ps[1:] != ps[:-1]])
            starts = np.flatnonzero(first)
            seg = np.cumsum(first) - 1
            pos = np.arange(len(ps)) - starts[seg]
            Yp = _work("normal.Yp", (len(starts), int(pos.max()) + 1, 12))
            Yp.fill(0.0)
            Yp[seg, pos] = Yf[order]
            rp = np.zeros(Yp.shape[:2])
            rp[seg, pos] = rd[order]
            H[ps[starts]] = np.matmul(Yp.transpose(0, 2, 1), Yp, out=_work("normal.YY", (len(starts), 12, 12)))
            h[ps[starts]] = np.einsum("sci,sc->si", Yp, rp)
        S = None if terms.star_y is None else terms.star_y.reshape(Q, 12)
        rsr = terms.r[terms.n_data:terms.n_data + terms.n_star]
        Gz = np.zeros(Z * Z)
        gz = np.zeros(Z)
        for q0, flat in self._scatter_index(Z):  # in chunks of patches: the 27 x 27 blocks stay small
            c = slice(q0, q0 + len(flat) // 729)
            L = self._lift(u, v, c, scratch="normal.L")
            Lt = L.transpose(0, 2, 1)
            k = L.shape[0]
            HL = np.matmul(H[c], L, out=_work("normal.HL", (k, 12, 27)))
            Gp = np.matmul(Lt, HL, out=_work("normal.Gp", (k, 27, 27)))
            gp = np.einsum("qab,qb->qa", Lt, h[c])
            if S is not None:
                Gp[:, 15:, 15:] += S[c, :, None] * S[c, None, :]
                gp[:, 15:] += S[c] * rsr[c, None]
            Gz += np.bincount(flat, Gp.ravel(), minlength=Z * Z)
            gz += np.bincount(self.zidx[c].ravel(), gp.ravel(), minlength=Z)
        if len(terms.chain_cols):
            cc, cv = terms.chain_cols, terms.chain_vals
            rc = terms.r[terms.n_data + terms.n_star:len(terms.r) - terms.n_pin]
            Gz += np.bincount((cc[:, :, None] * Z + cc[:, None, :]).ravel(),
                              (cv[:, :, None] * cv[:, None, :]).ravel(), minlength=Z * Z)
            gz += np.bincount(cc.ravel(), (cv * rc[:, None]).ravel(), minlength=Z)
        Gz = Gz.reshape(Z, Z)
        G = _transpose_lift(u, v, _transpose_lift(u, v, Gz).T.copy())
        g = _transpose_lift(u, v, gz[:, None])[:, 0]
        G = 0.5 * (G + G.T)
        scale = np.diag(G).copy()  # Marquardt's scaling leaves the pins out: their rows would freeze the unknowns
        kept = G
        if terms.n_pin:
            Jp = self.spec.weights.pins * self._pin_jacobian(u, v)
            G = kept + Jp @ Jp.T
            g = g + Jp @ terms.r[len(terms.r) - terms.n_pin:]
        return G, g, scale, kept

    def refresh(self, terms: _Terms, kept: np.ndarray):
        """(J^T J, J^T r) at ``terms`` from ``kept``, the data part of J^T J at a nearby point (:meth:`normal_kept`):
        the gradient and the pins' rows exact at this point, the rest as kept (it changes to first order in the
        step).  Costs a gradient: a model for the next step without forming the normal equations again."""
        g, Jp = self._gradient(terms)
        return (kept if Jp is None else kept + Jp @ Jp.T), g

    def gradient(self, terms: _Terms) -> np.ndarray:
        """J^T r in the unknowns x alone (what :meth:`normal` gives as g, without the Gram matrix)."""
        return self._gradient(terms)[0]

    def _gradient(self, terms: _Terms):
        """(J^T r, the pins' rows of J transposed and weighted, or None)."""
        m, n, Q = self.m, self.n, self.Q
        _, u, v = _unpack(terms.x, m, n)
        Z = _z_size(m, n)
        rd = terms.r[:terms.n_data]
        h = np.zeros((Q, 12))
        if len(rd):
            cols = (terms.pid[:, None] * 12 + np.arange(12)).ravel()
            h = np.bincount(cols, (terms.Y.reshape(-1, 12) * rd[:, None]).ravel(), minlength=Q * 12).reshape(Q, 12)
        gp = np.einsum("qba,qb->qa", self._lift(u, v), h)
        if terms.star_y is not None:
            gp[:, 15:] += terms.star_y.reshape(Q, 12) * terms.r[terms.n_data:terms.n_data + terms.n_star, None]
        gz = np.bincount(self.zidx.ravel(), gp.ravel(), minlength=Z)
        if len(terms.chain_cols):
            rc = terms.r[terms.n_data + terms.n_star:len(terms.r) - terms.n_pin]
            gz += np.bincount(terms.chain_cols.ravel(), (terms.chain_vals * rc[:, None]).ravel(), minlength=Z)
        g = _transpose_lift(u, v, gz[:, None])[:, 0]
        Jp = None
        if terms.n_pin:
            Jp = self.spec.weights.pins * self._pin_jacobian(u, v)
            g += Jp @ terms.r[len(terms.r) - terms.n_pin:]
        return g, Jp

    def _pin_jacobian(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(unknowns, 3 P): d (the pinned points) / d x, transposed (the bilinear weights of the lift)."""
        P = len(self.p_pid)
        L = self._lift(u, v, self.p_pid).reshape(P, 4, 3, 27)
        dX = np.einsum("ks,ksaz->kaz", self.p_w, L)  # (P, 3, 27): the pinned point in the patch's z
        gz = np.zeros((_z_size(self.m, self.n), 3 * P))
        cols = np.arange(3 * P).reshape(P, 3)
        gz[self.zidx[self.p_pid][:, None, :], cols[:, :, None]] = dX
        return _transpose_lift(u, v, gz)

    def jacobian(self, x: np.ndarray):
        """(r, J): the residuals and their dense Jacobian in x (for checks on small nets)."""
        m, n = self.m, self.n
        terms = self.evaluate(x, self.spec.target.footpoints())
        _, u, v = _unpack(x, m, n)
        Z = _z_size(m, n)
        Jz = np.zeros((len(terms.r), Z))
        nd = terms.n_data
        if nd:
            L = self._lift(u, v)
            rows = np.arange(nd)
            Jz[rows[:, None], self.zidx[terms.pid]] = np.einsum("rb,rbz->rz", terms.Y.reshape(nd, 12),
                                                                 L[terms.pid])
        if terms.star_y is not None:
            rows = nd + np.arange(terms.n_star)
            Jz[rows[:, None], self.zidx[:, 15:]] = terms.star_y.reshape(-1, 12)
        rows = nd + terms.n_star + np.arange(len(terms.chain_cols))
        np.add.at(Jz, (np.repeat(rows, 9), terms.chain_cols.ravel()), terms.chain_vals.ravel())
        T = _transpose_lift(u, v, np.eye(Z)).T
        J = Jz @ T
        if terms.n_pin:
            J[len(terms.r) - terms.n_pin:] = self.spec.weights.pins * self._pin_jacobian(u, v).T
        return terms.r, J

    # -- the affine alignment ---------------------------------------------------------------

    def affine(self, f0: np.ndarray):
        """(evaluate, normal) of the data terms of the net A f0 + b, p = (A row-major, b)."""
        corners = self.samples.corners(f0)

        def evaluate(p):
            A, b = p[:9].reshape(3, 3), p[9:]
            rs, pids, Ys = [], [], []
            self._data_terms(f0 @ A.T + b, rs, pids, Ys, self.feet)
            r = np.concatenate(rs)
            if not np.isfinite(r).all():
                raise NonFiniteError("fit: non-finite residuals in the alignment")
            return _Terms(p, f0, r, 0.5 * float(r @ r), len(r), np.concatenate(pids), np.concatenate(Ys), None, 0,
                          np.zeros((0, 9), np.int64), np.zeros((0, 9)))

        def normal(terms):
            F = corners[terms.pid]  # (R, 4, 3)
            J = np.concatenate([np.einsum("rca,rcb->rab", terms.Y, F).reshape(-1, 9), terms.Y.sum(axis=1)], axis=1)
            return J.T @ J, J.T @ terms.r

        return evaluate, normal


# --------------------------------------------------------------------------- Levenberg-Marquardt


def _factor_damped(G: np.ndarray, D: np.ndarray, lam: float):
    """The Cholesky factor of G + lam D (D: Marquardt's diagonal), or None if the system is not definite."""
    from scipy.linalg import LinAlgError, cho_factor

    try:
        return cho_factor(G + lam * np.diag(D), check_finite=False)
    except LinAlgError:
        return None


def _solve_factored(factor, g: np.ndarray) -> np.ndarray:
    """The step s of (G + lam D) s = -g for the factor of :func:`_factor_damped`."""
    from scipy.linalg import cho_solve

    return cho_solve(factor, -g, check_finite=False)


def _solve_damped(G: np.ndarray, g: np.ndarray, D: np.ndarray, lam: float):
    """The step of (G + lam D) s = -g (D: Marquardt's diagonal), or None if the system is not definite."""
    factor = _factor_damped(G, D, lam)
    return None if factor is None else _solve_factored(factor, g)


_KEPT_MODELS = 4  # models one Gram matrix's data part serves (_levenberg_marquardt's refresh) before it is formed anew


@dataclass
class _Model:
    """The normal equations of one Levenberg-Marquardt iteration: J^T J (``G``) and J^T r (``g``) at the
    current point, Marquardt's diagonal ``D``, the data part ``kept`` of G (see :meth:`_Level.normal_kept`),
    the models ``kept`` has served (``age``: 0 when it was formed at this point) and the Cholesky factor of G
    (almost undamped) when known."""

    G: np.ndarray
    g: np.ndarray
    D: np.ndarray
    kept: np.ndarray | None = None
    age: int = 0
    factor: object = None


@dataclass
class _SolveState:
    """What a solve hands the next solve of the same problem (a warm re-fit): the data part of its last Gram
    matrix, Marquardt's diagonal, the models that Gram has served, and the damping it ended with."""

    kept: np.ndarray
    D: np.ndarray
    age: int
    lam: float


def _levenberg_marquardt(evaluate, normal, x0, *, max_iterations: int, tolerance: float, stage: str, callback=None,
                         gradient=None, refresh=None, warm: _SolveState | None = None, limit=None,
                         max_steps: int | None = None):
    """Minimise 0.5 |r(x)|^2: (x, terms, iterations, converged, state).

    An iteration forms the normal equations at x, then tries damped steps
    until one lowers the cost.  Converged: the Gauss-Newton step could lower
    |r| = sqrt(2 cost) by less than ``tolerance``; or the last two
    iterations each lowered it by less than that (on a target the net cannot
    meet exactly the iteration would otherwise creep along a shallow valley);
    or no step lowers the cost any more (a minimum to round-off).

    ``gradient`` (terms -> J^T r): after a step the model predicted well,
    the Gauss-Newton gain at the new point is first estimated with the new
    gradient and the Gram matrix of the last point (it changes to first order
    in the step, and forming it is most of an iteration's work); when that
    gain is below the tolerance the iteration stops there without forming
    the normal equations again.  A warm re-fit after a small change so
    costs one Gram matrix instead of two.

    ``refresh`` (terms, kept -> G, g), with ``normal`` returning a fourth
    element ``kept`` (the part of J^T J that changes slowly from point to
    point, :meth:`_Level.normal_kept`): the same estimate with the fast part
    formed afresh, and when it is not yet below the tolerance the next
    iteration takes that model instead of forming the normal equations
    (while every step it made was predicted well, for at most
    ``_KEPT_MODELS`` models a kept part).  A step such a model predicted
    badly, or that it cannot make, sends the iteration back to normal
    equations formed at its point.  ``warm``: the ``state`` of a solve of
    the same problem just before (a drag step after the last): its first
    iteration takes its kept part (refreshed at x0) and continues from its
    damping.  ``state``: what this solve hands the next.  ``max_steps``: stop
    (not converged) as soon as the iteration of that number has taken its
    step, without forming anything more (a live solve behind a moving mouse:
    at most that many iterations).
    """
    terms = evaluate(x0)
    x, cost = np.array(x0, dtype=float), terms.cost
    lam, nu = 1e-3, 2.0
    model = None
    if warm is not None and refresh is not None:
        lam = min(max(warm.lam, 1e-9), 1e-3)
        if warm.age < _KEPT_MODELS:
            G, g = refresh(terms, warm.kept)
            model = _Model(G, g, warm.D, warm.kept, warm.age + 1)
    iterations = 0
    small = 0  # consecutive iterations that lowered |r| by less than the tolerance

    def done(ok: bool):
        state = None if m.kept is None else _SolveState(m.kept, m.D, m.age, lam)
        return x, terms, iterations, ok, state

    while True:
        if max_steps is not None and iterations >= max_steps:  # the bound, also after an iteration without a step
            return done(False)
        if model is None:
            G, g, *rest = normal(terms)
            diag = rest[0] if rest else np.diag(G)
            D = np.maximum(diag, 1e-12 * max(float(diag.max(initial=0.0)), 1e-300))
            model = _Model(G, g, D, rest[1] if len(rest) > 1 else None)
        m, model = model, None
        G, g, D = m.G, m.g, m.D
        iterations += 1
        if callback is not None:
            callback(stage, iterations, cost)
        if not (np.isfinite(G).all() and np.isfinite(g).all()):
            raise NonFiniteError(f"fit: non-finite Jacobian in stage {stage} (the net degenerated)")
        gn_factor = m.factor if m.factor is not None else _factor_damped(G, D, 1e-10)
        if gn_factor is not None:
            gn = _solve_factored(gn_factor, g)
            gain = math.sqrt(2.0 * cost) - math.sqrt(2.0 * max(cost + float(g @ gn) + 0.5 * float(gn @ G @ gn), 0.0))
            if gain <= tolerance:
                return done(True)
        if small >= 2:
            return done(True)
        if iterations >= max_iterations:
            return done(False)
        while True:
            step = _solve_damped(G, g, D, lam)
            if step is None and m.age:  # a kept model that is not definite: the normal equations at this point
                break
            if step is not None:
                if limit is not None:
                    step = limit(x, step)
                pred = -float(g @ step) - 0.5 * float(step @ G @ step)
                try:
                    trial = evaluate(x + step)
                except (NonFiniteError, _FoldError):  # the net degenerated or folded: a shorter step
                    trial = None
                rho = (cost - trial.cost) / pred if trial is not None and pred > 0 else -1.0
                if trial is not None and trial.cost < cost and rho > 1e-4:
                    gain = math.sqrt(2.0 * cost) - math.sqrt(2.0 * trial.cost)
                    small = small + 1 if gain < tolerance else 0
                    x, terms, cost = trial.x, trial, trial.cost
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    if max_steps is not None and iterations >= max_steps:
                        return done(False)
                    if rho >= 0.75 and refresh is not None and m.kept is not None and m.age + 1 < _KEPT_MODELS:
                        G1, g1 = refresh(terms, m.kept)
                        f1 = _factor_damped(G1, D, 1e-10)
                        if f1 is not None:
                            model = _Model(G1, g1, D, m.kept, m.age + 1, f1)
                    elif gradient is not None and gn_factor is not None and rho >= 0.75:
                        g1 = gradient(terms)
                        s1 = _solve_factored(gn_factor, g1)
                        est = max(cost + float(g1 @ s1) + 0.5 * float(s1 @ G @ s1), 0.0)
                        if math.sqrt(2.0 * cost) - math.sqrt(2.0 * est) <= tolerance:
                            return done(True)
                    break
                if m.age:  # a kept model that predicted badly: the normal equations at this point
                    break
                if float(np.linalg.norm(step)) <= 1e-15 * (float(np.linalg.norm(x)) + 1e-15):
                    return done(True)  # no step lowers the cost: a minimum to round-off
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                return done(True)


class _Solver:
    """The levels of one fit, their closest-point caches, and the iterations spent."""

    def __init__(self, spec: _Spec, *, max_iterations: int, tolerance: float, callback=None):
        self.spec = spec
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self.callback = callback
        self.iterations = 0
        self.levels: dict[tuple[int, int], _Level] = {}
        self.states: dict[tuple[int, int], _SolveState] = {}  # the last solve's at each size (see solve)

    def level(self, m: int, n: int) -> _Level:
        key = (m, n)
        if key not in self.levels:
            self.levels[key] = _Level(self.spec, m, n)
        return self.levels[key]

    def align(self, x0: np.ndarray, m: int, n: int):
        """The best affine image of the net x0 (its co-normals mapped by sqrt(det A) A^-T), or x0."""
        lvl = self.level(m, n)
        f0 = _net(x0, m, n)
        evaluate, normal = lvl.affine(f0)
        p0 = np.concatenate([np.eye(3).ravel(), np.zeros(3)])
        p, _, its, _, _ = _levenberg_marquardt(evaluate, normal, p0, max_iterations=60, tolerance=self.tolerance,
                                               stage="align", callback=self.callback)
        self.iterations += its
        A, b = p[:9].reshape(3, 3), p[9:]
        det = float(np.linalg.det(A))
        if not det > 0:
            return x0
        _, u, v = _unpack(x0, m, n)
        Bn = math.sqrt(det) * np.linalg.inv(A).T
        return _gauge(TranslationalNet(u @ Bn.T, v @ Bn.T), A @ f0[0, 0] + b)

    def solve(self, x0: np.ndarray, m: int, n: int, stage: str, tolerance: float | None = None,
              warm: _SolveState | None = None, max_steps: int | None = None):
        """(x, terms, converged) of Levenberg-Marquardt at size m x n (``warm``, ``max_steps``: see
        :func:`_levenberg_marquardt`; the solve's own state is kept in ``states``)."""
        lvl = self.level(m, n)
        orient = lvl.orientation(x0)  # held: no step may fold the net

        def evaluate(x):
            return lvl.evaluate(x, orient=orient)

        x, terms, its, ok, state = _levenberg_marquardt(
            evaluate, lvl.normal_kept, x0, max_iterations=self.max_iterations,
            tolerance=self.tolerance if tolerance is None else tolerance, stage=stage, callback=self.callback,
            gradient=lvl.gradient, refresh=lvl.refresh, warm=warm, max_steps=max_steps,
            limit=lambda x, step: lvl.step_limit(x, step, orient))
        self.iterations += its
        if state is not None:
            self.states[(m, n)] = state
        return x, terms, ok

    def cost(self, x: np.ndarray, m: int, n: int) -> float:
        return self.level(m, n).evaluate(x).cost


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
        SI, TJ = np.meshgrid(np.linspace(a_lo, a_hi, m), np.linspace(b_lo, b_hi, n), indexing="ij")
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


# --------------------------------------------------------------------------- the result


@dataclass
class FitResult:
    """What :func:`fit` returns (world coordinates).

    ``net`` is an exact affine minimal net (f = lelievre(n) + f_00); ``deviation``
    the (M, N) distance of each vertex to the target; ``rms`` and ``max`` the
    deviation of the net's bilinear surface from the target (rms weighted by
    area, on ``report["samples"]`` samples per patch side); ``iterations``
    the Levenberg-Marquardt iterations of all stages; ``start`` "cold" or
    "warm"; ``report`` the comparison with the best single hypar and the
    kinked patchwork (see :func:`fit`); ``x`` and ``cost`` the solution in the
    solver's unknowns (for a warm start).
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
    pins_short: list = field(default_factory=list)  # ((i, j), distance, "fold" or "net") per pin not reached
    folded: bool = False  # the net folds (a folded start the fit could not turn back); never so otherwise
    live: bool = False  # a live solve stopped at its bound of iterations (live_iterations): following, not converged
    memo: dict = field(default_factory=dict, repr=False)  # what a warm re-fit of the same target reuses


# --------------------------------------------------------------------------- levels and resampling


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
    count = max(len(a), len(b))
    a = [a[0]] * (count - len(a)) + a
    b = [b[0]] * (count - len(b)) + b
    return list(zip(a, b))


# --------------------------------------------------------------------------- measures


def net_deviation(target: FitTarget, f: np.ndarray, *, samples: int = 4) -> dict:
    """How far a net's bilinear surface is from the target (world units).

    Returns ``rms`` (weighted by area) and ``max`` of the distance of the
    surface sampled with ``samples`` points per patch side, ``vertex`` the
    (M, N) distance of each vertex, and ``coverage``: the largest distance of
    a target border point to the net's boundary polygon (how far the net
    falls short of the target's extent).
    """
    f = np.asarray(f, dtype=np.float64)
    M, N = f.shape[:2]
    st = _surface_stats(target, _Samples(M, N, int(samples)), target.to_local(f))
    sc = target.scale
    return {"rms": st["rms"] * sc, "max": st["max"] * sc, "vertex": st["vertex"] * sc, "coverage": st["coverage"] * sc}


def kinked_patchwork(target: FitTarget, f: np.ndarray) -> np.ndarray:
    """The target sampled on the grid of the net f: each vertex moved to its closest point on the target.

    Filled with bilinear patches this is the patchwork a user gets by putting
    hypar panels through points of the target: it lies on the target at the
    vertices, but its patches do not join smoothly (kinks across the edges).
    """
    f = np.asarray(f, dtype=np.float64)
    x = target.to_local(f).reshape(-1, 3)
    q, n, _, _ = target.closest(x)
    return target.to_world(_onto_planes(x, q, n)).reshape(f.shape)


def _onto_planes(x, q, n):
    """x onto the plane of its closest triangle: the closest point itself inside the target, and beyond its
    border the border triangle's plane (vertices overhanging a corner do not collapse onto it)."""
    return x - n * np.einsum("ij,ij->i", x - q, n)[:, None]


def _kink_deg(f: np.ndarray) -> float:
    try:
        a, b = c1_defect(f, samples=3)
    except GeometryError:
        return float("nan")
    return math.degrees(float(max(a.max(initial=0.0), b.max(initial=0.0))))


def _report_row(stats: dict, f_world: np.ndarray, scale: float) -> dict:
    return {"rms": stats["rms"] * scale, "max": stats["max"] * scale, "coverage": stats["coverage"] * scale,
            "kink_deg": _kink_deg(f_world)}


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
        if i != int(i) or j != int(j):
            raise ShapeError(f"fit: {name} row {k}: (i, j) = ({i:g}, {j:g}) names no vertex (i and j are whole "
                             "numbers)")
        if not (0 <= i < M) or not (0 <= j < N):
            raise ShapeError(f"fit: {name} row {k}: vertex (i, j) = ({i:g}, {j:g}) is outside the {M} x {N} net "
                             f"(0 <= i < {M}, 0 <= j < {N})")
    return h


def _border_data(target: FitTarget, mode: str, boundary, plan, M: int, N: int):
    """The target's border as segments and as samples (normalised; 2D for a plan rectangle)."""
    if mode == "plan":
        lo = target.to_local(np.array([plan[0], plan[1], 0.0]))
        hi = target.to_local(np.array([plan[2], plan[3], 0.0]))
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        a, b = corners, np.roll(corners, -1, axis=0)
    elif mode == "curves":
        segs_a, segs_b = [], []
        for poly in boundary:
            p = target.to_local(poly)
            segs_a.append(p[:-1])
            segs_b.append(p[1:])
        a, b = np.concatenate(segs_a), np.concatenate(segs_b)
    else:
        a, b = target.border
    if len(a) == 0:
        return (a, b), np.zeros((0, a.shape[1] if a.ndim == 2 else 3))
    lengths = np.linalg.norm(b - a, axis=1)
    count = int(min(_MAX_BOUNDARY_SAMPLES, max(4 * (M + N), 64)))
    step = lengths.sum() / count
    per = np.maximum(1, np.round(lengths / max(step, 1e-300)).astype(int))
    idx = np.repeat(np.arange(len(a)), per)
    frac = (np.arange(len(idx)) - np.repeat(np.cumsum(per) - per, per) + 0.5) / np.repeat(per, per)
    samples = a[idx] + frac[:, None] * (b - a)[idx]
    keep = lengths[idx] > 0
    return (a, b), samples[keep]


def fit(target, rows, columns, **options) -> FitResult:
    """Fit a rows x columns affine minimal net to a target surface; see :func:`_fit` for the options.

    BLAS runs single-threaded inside: the matrices are small, and on a busy
    machine threaded BLAS makes them tens of times slower.
    """
    with _blas_controller().limit(limits=1, user_api="blas"):
        return _fit(target, rows, columns, **options)


_BLAS = []


def _blas_controller():
    """The BLAS libraries of this process, found once (looking them up costs a millisecond per fit)."""
    if not _BLAS:
        import scipy.linalg  # noqa: F401  (loaded first, so its BLAS is among those found)
        from threadpoolctl import ThreadpoolController

        _BLAS.append(ThreadpoolController())
    return _BLAS[0]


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
    pins=None,
    initial=None,
    weights: FitWeights = FitWeights(),
    min_ruling_angle: float = 0.0,
    max_iterations: int = 100,
    tolerance: float = 1e-5,
    live_iterations: int = 0,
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
    pins : rows (i, j, x, y, z), optional
        Vertices placed by hand: handles held firmly (weight ``weights.pins``
        each; the vertex lands on its point to well within the tolerance
        where the net can reach it).  A pin replaces the handles and corners
        on its vertex; of two pins on one vertex the last counts.
    initial : AffineMinimalNet or FitResult, optional
        A warm start (same size, or resampled to it).  Kept when its solve
        converges; otherwise the cold start runs.  A
        FitResult of the same target also lends its closest points and its
        best single hypar.
    weights : FitWeights
    min_ruling_angle : float
        Degrees; a soft lower bound on the angle between the rulings (0: off).
    max_iterations : int
        Levenberg-Marquardt iterations per stage.
    tolerance : float
        Stop when an iteration could change the rms of the residuals by less
        than this fraction of the target's bounding-box diagonal.
    live_iterations : int
        0: solve to the tolerance (as above).  K > 0, with a warm start
        ``initial``: at most K Levenberg-Marquardt iterations (a step each)
        from it, and that iterate is the result, converged or not (no cold
        start): a bounded solve behind a moving mouse, every iterate an exact
        affine minimal net.  ``FitResult.live`` is True when it stopped at
        the bound.  Without a warm start the solve is a full one.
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
    live_iterations = as_integer("fit: live_iterations", live_iterations, 0, 100_000)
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
    pn = _last_per_vertex(_check_handles(pins, M, N, "pins"))
    if len(pn) and len(h):
        pinned = {(int(i), int(j)) for i, j in pn[:, :2]}
        h = h[[(int(i), int(j)) not in pinned for i, j in h[:, :2]]]
    hl, pl = h.copy(), pn.copy()
    if len(hl):
        hl[:, 2:] = target.to_local(h[:, 2:])
    if len(pl):
        pl[:, 2:] = target.to_local(pn[:, 2:])
    (ba, bb), bs = _border_data(target, boundary_mode, boundary, plan, M, N)
    spec = _Spec(target, M, N, weights, boundary_mode, (ba, bb), bs, hl,
                 math.cos(math.radians(angle)) if angle > 0 else 1.0, pl)
    solver = _Solver(spec, max_iterations=max_iterations, tolerance=tolerance, callback=callback)
    plan_local = None
    if boundary_mode == "plan":
        lo = target.to_local(np.array([plan[0], plan[1], 0.0]))
        hi = target.to_local(np.array([plan[2], plan[3], 0.0]))
        plan_local = (lo[0], lo[1], hi[0], hi[1])
    key = (target.token, M, N, boundary_mode, None if plan is None else tuple(plan))
    memo = initial.memo if isinstance(initial, FitResult) and initial.memo.get("key") == key else {}
    final = solver.level(M, N)
    if "feet" in memo:
        final.feet = memo["feet"].copy()

    # warm: kept when it converges by itself
    result = None
    unfolded = []  # solves that did not converge but do not fold: kept over a cold fit that folds

    # what the normal equations depend on besides the unknowns and the pins: a solve of the same problem hands
    # its last Gram matrix (but the pins' rows) and damping to the next (a drag step to the next)
    skey = (key, weights, spec.min_ruling_cos, hl[:, :2].tobytes(), _content_token(bs))

    def attempt(x0, stage: str, start: str, warm=None, max_steps=None) -> None:
        """One solve from x0: the result when it converges unfolded, kept among the unfolded ones if it does not."""
        nonlocal result
        solver.states.pop((M, N), None)
        try:
            x, terms, ok = solver.solve(x0, M, N, stage, warm=warm, max_steps=max_steps)
        except NonFiniteError:
            return
        if terms is not None and not _has_singular(x, M, N):
            if ok:
                result = (x, terms, start, True, solver.states.get((M, N)))
            else:
                unfolded.append((x, terms, start, False, solver.states.get((M, N))))

    if initial is not None:
        # a result of this fit (same target and size): its own unknowns, bit for bit, so the closest points of its
        # samples are the ones its feet hold already, and the state its solve ended in
        same = bool(memo) and initial.x.shape == (3 * (M + N),)
        warm = memo.get("state") if same and memo.get("state_key") == skey else None
        attempt(initial.x.copy() if same else _initial_x(initial, target, M, N), "warm", "warm", warm,
                live_iterations or None)
        if live_iterations and result is None and unfolded:  # live: the bounded iterate is the answer
            result = unfolded.pop()
    levels = _levels(M, N)
    m0, n0 = levels[0]
    xh = memo.get("hypar_x")
    if result is None:  # the cold start: the best single hypar aligned to the target (and to the handles and pins)
        xh = solver.align(hypar_start(target, m0, n0, mode=boundary_mode, plan=plan_local)[0], m0, n0)
        if len(h) or len(pn):  # handles name vertices: the labelling (i and/or j reversed, eq. 5 keeps) that suits them
            labellings = [_relabel(xh, m0, n0, ri, rj) for ri in (False, True) for rj in (False, True)]
            xh = min(labellings, key=lambda z: solver.cost(z, m0, n0))
    # the report's best single hypar: of the target alone (no handles, no pins), the same for every drag step
    hkey = (key, weights, spec.min_ruling_cos)
    if memo.get("hypar_key") == hkey:
        xr = None
    elif xh is not None and result is None and not len(h) and not len(pn):
        xr = xh
    else:
        bare = _Solver(dataclasses.replace(spec, handles=np.zeros((0, 5)), pins=np.zeros((0, 5))),
                       max_iterations=max_iterations, tolerance=tolerance, callback=callback)
        xr = bare.align(hypar_start(target, m0, n0, mode=boundary_mode, plan=plan_local)[0], m0, n0)
    if result is None and len(pn):
        # cold with pins: the net fitted without them, then the pins from there (what dragging them does);
        # from scratch with the pins held if that fails
        free = _Solver(dataclasses.replace(spec, pins=np.zeros((0, 5))), max_iterations=max_iterations,
                       tolerance=tolerance, callback=callback)
        x, _, _ = _coarse_to_fine(free, xh, levels, tolerance)
        solver.iterations += free.iterations
        final.feet = free.level(M, N).feet
        attempt(x, "fit pins", "cold")
    if result is None:  # cold: coarse to fine from the aligned hypar
        solver.states.pop((M, N), None)
        x, terms, ok = _coarse_to_fine(solver, xh, levels, tolerance)
        result = (x, terms, "cold", ok, solver.states.get((M, N)))
        if unfolded and (_has_singular(x, M, N) or not ok):
            # a refinement step can hand a level a folded start; an unfolded solve that ran out of iterations
            # is the better answer then (and of unconverged ones, the lower cost)
            best = min(unfolded, key=lambda c: c[1].cost)
            if _has_singular(x, M, N) or best[1].cost < terms.cost:
                result = best
    x, terms, start, ok, state = result
    folded = _has_singular(x, M, N)
    out = _result(target, solver, terms, start, ok and not folded, xr, levels[0], memo)
    out.folded = folded
    out.live = bool(live_iterations) and start == "warm" and not ok
    out.pins_short = _pins_short(solver.level(M, N), x, out.net.points, pn, tolerance * target.scale)
    out.hypar_x = xh
    out.memo.update(key=key, feet=final.feet.copy(), hypar_x=xh, hypar_key=hkey, state=state, state_key=skey)
    return out


def _pins_short(level: _Level, x: np.ndarray, f: np.ndarray, pins: np.ndarray, reach: float) -> list:
    """((i, j), distance, cause) of the pins whose vertex stays farther than ``reach`` from its point.

    The cause: ``"fold"`` when the net is held at the star barrier (a face of the co-normal net nearer singular
    than the barrier lets it be unpulled: meeting the pin would turn the surface over), ``"net"`` otherwise (the
    pins ask for what no affine minimal net does, a non-planar vertex star).
    """
    out = []
    if not len(pins):
        return out
    short = np.linalg.norm(f[pins[:, 0].astype(int), pins[:, 1].astype(int)] - pins[:, 2:5], axis=1)
    if not (short > reach).any():
        return out
    _, u, v = _unpack(x, level.m, level.n)
    nn = u[:-1, None, :] + v[None, :-1, :]
    du, dv = (u[1:] - u[:-1])[:, None, :], (v[1:] - v[:-1])[None, :, :]
    D = _determinants(u, v)
    P = np.linalg.norm(nn, axis=-1) * np.linalg.norm(du, axis=-1) * np.linalg.norm(dv, axis=-1)
    s = np.abs(D) / np.maximum(P, 1e-300)
    cause = "fold" if float(s.min()) < _STAR_TAU else "net"
    for (i, j), d in zip(pins[:, :2].astype(int), short):
        if d > reach:
            out.append(((int(i), int(j)), float(d), cause))
    return out


def fit_messages(result: FitResult, unit: str = "") -> list[str]:
    """What a user should know about a fit, in words: pins not reached (and why), a folded net.

    ``unit``: appended to lengths (world units), e.g. ``" m"``.
    """
    out = []
    for (i, j), d, cause in result.pins_short:
        why = "without folding the surface" if cause == "fold" else "by an affine minimal net (with the other pins)"
        out.append(f"the pin of vertex ({i}, {j}) cannot be reached {why}; held {d:.2g}{unit} short")
    if result.folded:
        out.append(f"the net folds over at {len(folded_faces(result.net))} face(s) (a folded start not turned back)")
    return out


def _coarse_to_fine(solver: _Solver, x: np.ndarray, levels, tolerance: float):
    """(x, terms, converged) of the fit from x at the coarsest level, refined (4-point scheme) level by level."""
    m, n = levels[0]
    for k, (m2, n2) in enumerate(levels):
        x = _refine_x(x, m, n, m2, n2)
        m, n = m2, n2
        last = k == len(levels) - 1
        tol = tolerance
        if not last:
            r0 = math.sqrt(2.0 * solver.cost(x, m, n))
            tol = max(tolerance, _COARSE_GAIN * r0)
        x, terms, ok = solver.solve(x, m, n, "fit" if last else f"fit {m} x {n}", tol)
    return x, terms, ok


def _last_per_vertex(rows: np.ndarray) -> np.ndarray:
    """The rows (i, j, ...) with one per vertex, the last given, in the order of the vertices' first rows."""
    last: dict[tuple[int, int], int] = {}
    first: list[tuple[int, int]] = []
    for k, (i, j) in enumerate(rows[:, :2]):
        key = (int(i), int(j))
        if key not in last:
            first.append(key)
        last[key] = k
    return rows[[last[key] for key in first]] if len(rows) else rows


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
    """Whether the net x folds: its co-normal stars not all turned one way (fig. 3; see :func:`folded_faces`)."""
    c, u, v = _unpack(x, M, N)
    d = _determinants(u, v)
    return not ((d > 0).all() or (d < 0).all())


def folded_faces(net: AffineMinimalNet) -> np.ndarray:
    """The (k, 2) faces (i, j) where an affine minimal net folds over: the surface turned back on itself.

    At a vertex the four patches' normals are -det(n_ij, du_i, dv_j) n_ij (eq. 5: the edges are
    n_i+1,j x n_ij and n_ij x n_i,j+1), so two neighbouring patches whose co-normal stars turn opposite ways
    (fig. 3) have opposite normals along their shared edge: a C1 join at an angle of pi, which the smoothness
    certificates of a net with planar stars and conoidal strips do not see as a kink.  These are the faces
    turned against the majority, or singular (determinant 0).  An empty array: the net does not fold.

    Examples
    --------
    >>> from nodes.geometry.lelievre import lelievre_net
    >>> n = TranslationalNet([[0, 0, 1], [1, 0, 1], [2, 0, 1]], [[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    >>> folded_faces(lelievre_net(n)).shape
    (0, 2)
    >>> n2 = TranslationalNet([[0, 0, 1], [1, 0, 1], [0, 0, 1]], [[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    >>> folded_faces(lelievre_net(n2, warn=False)).tolist()  # u turns back: row 1 of faces is turned over
    [[1, 0], [1, 1]]
    """
    if not isinstance(net, AffineMinimalNet) or net.conormals is None:
        raise GeometryError(f"folded_faces: expected an affine minimal net with its co-normals, got "
                            f"{type(net).__name__}")
    return singular_faces(net.conormals, rtol=0.0)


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
    g = lelievre(n, warn=False)
    gap = float(np.abs(g - g[0, 0] + f[0, 0] - f).max())
    if not gap <= 1e-6 * max(float(np.ptp(f, axis=(0, 1)).max()), 1e-300):
        raise GeometryError(f"fit: initial: its co-normals do not give its points by eq. 5 (they differ by up to "
                            f"{gap:.3g})")
    sc = 1.0 / math.sqrt(target.scale)  # co-normals scale with the square root of lengths
    x = _gauge(TranslationalNet(n.u * sc, n.v * sc), target.to_local(f[0, 0]))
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


def _result(target: FitTarget, solver: _Solver, terms: _Terms, start: str, converged: bool, xh: np.ndarray | None,
            coarsest, memo) -> FitResult:
    """The fitted net with its report (the best single hypar ``xh`` at the coarsest level; None: from ``memo``)."""
    spec = solver.spec
    M, N = spec.M, spec.N
    level = solver.level(M, N)
    sc = target.scale
    net = _world_net(target, terms.x, M, N)
    stats = _surface_stats(target, level.samples, terms.f, level.feet, terms.seen)
    x_v, q_v, n_v = stats.pop("feet")
    kinked_local = _onto_planes(x_v, q_v, n_v).reshape(M, N, 3)
    kinked = target.to_world(kinked_local)
    # the kinked samples lie near the fit's (a vertex moves by its deviation): the fit's candidates mostly hold them
    kstats = _surface_stats(target, level.samples, kinked_local, level.feet.copy())
    kstats.pop("feet")
    if xh is None:
        hyp, hrow = memo["hypar"]
    else:
        hx = _refine_x(xh, *coarsest, M, N)  # a hypar's generators are straight: exact
        hyp = _world_net(target, hx, M, N)
        hstats = _surface_stats(target, level.samples, target.to_local(hyp.points))
        hstats.pop("feet")
        hrow = _report_row(hstats, hyp.points, sc)
    report = {
        "fit": _report_row(stats, net.points, sc),
        "best_hypar": hrow,
        "kinked": _report_row(kstats, kinked, sc),
        "iterations": solver.iterations,
        "samples": level.samples.k,
    }
    out = FitResult(net, stats["vertex"] * sc, stats["rms"] * sc, stats["max"] * sc, solver.iterations,
                    converged, start, terms.cost, terms.x, report, hyp, kinked,
                    hypar_x=xh, target_token=target.token)
    out.memo.update(hypar=(hyp, hrow))
    return out
