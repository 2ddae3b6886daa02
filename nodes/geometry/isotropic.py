"""Smoothly joined bilinear patches with parallel (vertical) axes, seen in isotropic space (sec. 4).

The z-axis is the isotropic direction.  Planes are written z = a x + b y + c
and stored as (..., 3) arrays (a, b, c); (a, b) is the plane's slope.

Facts used and checked numerically (tests):

* 4.1: a co-normal net in the plane z = 1, n_ij = (p_ij, 1) with p
  translational, gives by eq. 5 a net f whose patches all have vertical axes.
  Its first-family edges have top views R(p_{i+1,j} - p_ij) and its
  second-family edges -R(p_{i,j+1} - p_ij), R the rotation by +90 degrees, so
  the top view is the translational net R(P_i - Q_j) for p_ij = P_i + Q_j.
  With the top view fixed, the remaining freedom is exactly the isotropic
  affine maps z -> lambda z + c0 + c1 x + c2 y with lambda > 0 (moving p in its
  plane adds c1 x + c2 y, moving the plane to z = h scales z by 1/h^2): four
  parameters for the four corner heights.  lambda < 0 would mirror the net;
  its patches would then twist against the orientation that eq. 5 forces on
  every patch (det(f10 - f00, f01 - f00, f11 - f10 - f01 + f00) > 0), so it has
  no real co-normals in this labelling.
* 4.3, eq. 19: with the tangent plane of a vertex = its vertex-star plane and
  the signed isotropic angle of an edge's end planes (see
  :func:`isotropic_torsion`), the torsion is +lambda on every first-family edge
  and -lambda on every second-family edge, and the relative curvature
  (area ratio of the slope image to the top view, :func:`relative_curvature`)
  is -lambda^2 on every patch: tau = lambda.
* Theorem 12: the polylines f_.j (j fixed, made of first-family edges,
  torsion +tau) are carried into each other, f_.j -> f_.j+1, by *right*
  Clifford translations with parameter tau (eq. 14 with epsilon = +1,
  z' = c + tau (b x - a y) + z); the polylines f_i. (second-family edges,
  torsion -tau) by left ones (epsilon = -1).  Eq. 14 as printed is the case
  tau = 1; for torsion tau the Clifford translations are those of eq. 14
  conjugated by z -> tau z.
"""
from __future__ import annotations

import numpy as np

from ._vec import cross2 as _cross2
from .affine import apply_affine
from .errors import (
    DegenerateError,
    GeometryError,
    NonFiniteError,
    RegularityError,
    ShapeError,
    _check_magnitude,
    as_net,
)
from .lelievre import lelievre
from .types import AffineMinimalNet, TranslationalNet

__all__ = [
    "i_distance",
    "i_angle",
    "duality_plane",
    "tangent_planes",
    "isotropic_torsion",
    "relative_curvature",
    "clifford_translation",
    "vertical_axis_net",
    "clifford_sweep",
]


def _arr(name: str, a, last: int | tuple[int, ...] = 3) -> np.ndarray:
    try:
        x = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: expected an array of numbers, got {type(a).__name__}") from None
    lasts = (last,) if isinstance(last, int) else last
    if x.ndim < 1 or x.shape[-1] not in lasts:
        raise ShapeError(f"{name}: expected shape (..., {' or '.join(map(str, lasts))}), got {x.shape}")
    if not np.isfinite(x).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(x))[0])
        raise NonFiniteError(f"{name}: non-finite value at index {idx}")
    _check_magnitude(name, x)
    return x


def _points_of(f) -> np.ndarray:
    return as_net("net", f.points if isinstance(f, AffineMinimalNet) else f)


# --------------------------------------------------------------------------- isotropic metric (sec. 4.2)


def i_distance(p, q) -> np.ndarray:
    """Isotropic distance (eq. 15): the Euclidean distance of the top views.

    Parameters
    ----------
    p, q : (..., 3) arrays (broadcast)

    Returns
    -------
    (...) array

    Examples
    --------
    >>> float(i_distance([0, 0, 5], [3, 4, -2]))
    5.0
    """
    p, q = _arr("i_distance: p", p), _arr("i_distance: q", q)
    d = p[..., :2] - q[..., :2]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def i_angle(P, Q) -> np.ndarray:
    """Isotropic angle of the planes z = P0 x + P1 y + P2 and z = Q0 x + Q1 y + Q2 (sec. 4.2).

    sigma^2 = (P0 - Q0)^2 + (P1 - Q1)^2: the Euclidean distance of the slopes.

    Parameters
    ----------
    P, Q : (..., 3) arrays (broadcast)
        Plane coefficients (a, b, c) of z = a x + b y + c.

    Returns
    -------
    (...) array

    Examples
    --------
    >>> float(i_angle([1, 0, 7], [1, 2, 0]))
    2.0
    """
    P, Q = _arr("i_angle: P", P), _arr("i_angle: Q", Q)
    d = P[..., :2] - Q[..., :2]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def duality_plane(p) -> np.ndarray:
    """The polar plane of a point w.r.t. the isotropic unit sphere 2z = x^2 + y^2 (eq. 16).

    p = (p1, p2, p3) -> z = p1 x + p2 y - p3, returned as (p1, p2, -p3).
    (Checked: the polarity of x^2 + y^2 - 2zw maps (p1, p2, p3, 1) to the
    plane p1 x + p2 y - z - p3 = 0, and a point of the sphere to its tangent
    plane.)  i_angle(duality_plane(p), duality_plane(q)) = i_distance(p, q).

    Parameters
    ----------
    p : (..., 3) array

    Returns
    -------
    (..., 3) array of plane coefficients

    Examples
    --------
    >>> duality_plane([1.0, 2.0, 3.0]).tolist()
    [1.0, 2.0, -3.0]
    """
    p = _arr("duality_plane: p", p)
    out = p.copy()
    out[..., 2] = -p[..., 2]
    return out


# --------------------------------------------------------------------------- torsion and curvature (sec. 4.3)


def tangent_planes(f) -> np.ndarray:
    """The vertex-star planes of a net as z = a x + b y + c, shape (M, N, 3).

    At f_ij the plane through f_ij spanned by f_{i+1,j} - f_{i-1,j} and
    f_{i,j+1} - f_{i,j-1} (one-sided at the border), which is the star plane
    exactly when the star is planar (an A-net).

    Raises
    ------
    DegenerateError
        A vertex with parallel spanning vectors or a vertical (isotropic) tangent plane.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> tangent_planes(np.stack([i, j, i * j], axis=-1))[1, 1].tolist()
    [1.0, 1.0, -1.0]
    """
    f = _points_of(f)
    di = np.empty_like(f)
    dj = np.empty_like(f)
    di[1:-1] = f[2:] - f[:-2]
    di[0] = f[1] - f[0]
    di[-1] = f[-1] - f[-2]
    dj[:, 1:-1] = f[:, 2:] - f[:, :-2]
    dj[:, 0] = f[:, 1] - f[:, 0]
    dj[:, -1] = f[:, -1] - f[:, -2]
    m = np.cross(di, dj)
    mn = np.linalg.norm(m, axis=-1)
    ref = np.linalg.norm(di, axis=-1) * np.linalg.norm(dj, axis=-1)
    bad = ~(mn > 1e-13 * ref)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(
            f"tangent_planes: the edges at vertex (i, j) = ({i}, {j}) are parallel (no tangent plane)"
        )
    bad = np.abs(m[..., 2]) <= 1e-12 * mn
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(
            f"tangent_planes: the tangent plane at vertex (i, j) = ({i}, {j}) is vertical (isotropic)"
        )
    a = -m[..., 0] / m[..., 2]
    b = -m[..., 1] / m[..., 2]
    return np.stack([a, b, f[..., 2] - a * f[..., 0] - b * f[..., 1]], axis=-1)


def _edge_torsion(E: np.ndarray, dg: np.ndarray, label: str) -> np.ndarray:
    ee = E[..., 0] ** 2 + E[..., 1] ** 2
    bad = ee == 0.0
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(
            f"isotropic_torsion: the {label} edge at (i, j) = ({i}, {j}) is vertical (isotropic; zero i-length)"
        )
    return _cross2(E, dg) / ee


def isotropic_torsion(f) -> tuple[np.ndarray, np.ndarray]:
    """Discrete isotropic torsion sigma / s of every edge (eq. 19).

    s is the i-length of the edge (eq. 15) and sigma the *signed* i-angle of
    the tangent planes (vertex-star planes, :func:`tangent_planes`) at its two
    ends: both planes contain the edge, so their slope difference dg is
    orthogonal to the edge's top view e', and sigma = <dg, R e'> / |e'| with R
    the rotation by +90 degrees; hence tau = (e' x dg) / |e'|^2 (2D cross
    product).  For an affine minimal net with vertical axes it is +lambda on
    the first family and -lambda on the second (module docstring), the
    signs of eq. 19.

    Returns
    -------
    first : (M-1, N) array
        For the edges f_ij f_{i+1,j}.
    second : (M, N-1) array
        For the edges f_ij f_{i,j+1}.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> t1, t2 = isotropic_torsion(np.stack([i, j, i * j], axis=-1))   # z = xy
    >>> float(t1.min()), float(t1.max()), float(t2.min()), float(t2.max())
    (1.0, 1.0, -1.0, -1.0)
    """
    f = _points_of(f)
    g = tangent_planes(f)[..., :2]
    t1 = _edge_torsion(f[1:, :, :2] - f[:-1, :, :2], g[1:] - g[:-1], "first-family")
    t2 = _edge_torsion(f[:, 1:, :2] - f[:, :-1, :2], g[:, 1:] - g[:, :-1], "second-family")
    return t1, t2


def relative_curvature(f) -> np.ndarray:
    """Discrete relative (isotropic Gaussian) curvature per patch (eq. 17, sec. 4.3).

    K = (signed area of the quad of tangent-plane slopes (a, b) at the patch's
    corners) / (signed area of the patch's top view): the discrete Jacobian of
    the isotropic Gauss map, whose smooth counterpart is det(Hessian) =
    f_xx f_yy - f_xy^2.  For vertical-axis affine minimal nets it is -tau^2 on
    every patch (the discrete form of K = -tau^2).

    Returns
    -------
    (M-1, N-1) array

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> relative_curvature(np.stack([i, j, 2 * i * j], axis=-1)).round(12).tolist()   # z = 2xy
    [[-4.0, -4.0], [-4.0, -4.0]]
    """
    f = _points_of(f)
    g = tangent_planes(f)[..., :2]
    t = f[..., :2]

    def area(q):
        return 0.5 * _cross2(q[1:, 1:] - q[:-1, :-1], q[:-1, 1:] - q[1:, :-1])

    at = area(t)
    bad = np.abs(at) <= 1e-14 * np.abs(at).max()
    if bad.any() or not np.abs(at).max() > 0:
        i, j = (int(k) for k in np.argwhere(bad | (at == 0))[0])
        raise DegenerateError(f"relative_curvature: the top view of patch (i, j) = ({i}, {j}) has zero area")
    return area(g) / at


# --------------------------------------------------------------------------- Clifford translations (eq. 14)


def clifford_translation(points, a: float, b: float, c: float, epsilon: int = 1, *, tau: float = 1.0) -> np.ndarray:
    """Clifford translation (eq. 14): x' = a + x, y' = b + y, z' = c + epsilon tau (b x - a y) + z.

    epsilon = +1 gives right, -1 left translations.  Eq. 14 is the case
    tau = 1 (the Clifford translations of the isotropic unit sphere); tau is the
    parameter of the linear complex / the isotropic torsion of sec. 4.3.  Every
    Clifford translation is an i-motion (eq. 13 with phi = 0): it keeps
    i-distances and i-angles and maps planes to planes.

    Parameters
    ----------
    points : (..., 3) array
    a, b : float
        The translation of the top view.
    c : float
        The vertical shift of the points above the origin.
    epsilon : +1 or -1
    tau : float

    Returns
    -------
    (..., 3) array

    Examples
    --------
    >>> clifford_translation([[1.0, 0.0, 0.0]], 0.0, 1.0, 0.5).tolist()
    [[1.0, 1.0, 1.5]]
    """
    p = _arr("clifford_translation: points", points)
    if epsilon not in (1, -1):
        raise GeometryError(f"clifford_translation: epsilon must be +1 or -1, got {epsilon!r}")
    vals = []
    for name, x in (("a", a), ("b", b), ("c", c), ("tau", tau)):
        try:
            x = float(x)
        except (TypeError, ValueError):
            raise GeometryError(f"clifford_translation: {name} must be a number, got {x!r}") from None
        if not np.isfinite(x):
            raise NonFiniteError(f"clifford_translation: {name} is not finite ({x})")
        vals.append(x)
    a, b, c, tau = vals
    out = p.copy()
    out[..., 0] += a
    out[..., 1] += b
    out[..., 2] += c + epsilon * tau * (b * p[..., 0] - a * p[..., 1])
    return out


# --------------------------------------------------------------------------- constructions (sec. 4.1, thm 12)


def _top(name: str, a, min_points: int = 2) -> np.ndarray:
    x = _arr(name, a, last=(2, 3))
    if x.ndim != 2 or x.shape[0] < min_points:
        raise ShapeError(f"{name}: expected a (K, 2) or (K, 3) polyline with K >= {min_points}, got shape {x.shape}")
    return x[:, :2].copy()


def _rot_m90(x: np.ndarray) -> np.ndarray:
    """Rotation by -90 degrees, the inverse of R: (x, y) -> (y, -x)."""
    return np.stack([x[..., 1], -x[..., 0]], axis=-1)


def _vertical_base(tu: np.ndarray, tv: np.ndarray) -> AffineMinimalNet:
    """The net with co-normals (P_i + Q_j, 1) whose top view is tu (+) tv, f_00 at height 0."""
    P = _rot_m90(tu - tu[0])
    Q = -_rot_m90(tv - tv[0])
    u = np.column_stack([P, np.ones(len(P))])
    v = np.column_stack([Q, np.zeros(len(Q))])
    n = TranslationalNet(u, v)
    f = lelievre(n, warn=False)
    f += np.array([tu[0, 0], tu[0, 1], 0.0]) - f[0, 0]
    return AffineMinimalNet(f, n)


def _isotropic_fit(base: AffineMinimalNet, lam: float, c0: float, c1: float, c2: float) -> AffineMinimalNet:
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [c1, c2, lam]])
    return apply_affine(base, A, [0.0, 0.0, c0])


def _check_top_view(tu: np.ndarray, tv: np.ndarray, who: str) -> None:
    scale = max(float(np.ptp(np.vstack([tu, tv]), axis=0).max()), np.finfo(float).tiny)
    if np.abs(tu[0] - tv[0]).max() > 1e-12 * scale:
        raise GeometryError(
            f"{who}: top_u[0] = {tu[0].tolist()} and top_v[0] = {tv[0].tolist()} must be the same point f'_00"
        )
    for name, t in (("top_u", tu), ("top_v", tv)):
        L = np.linalg.norm(np.diff(t, axis=0), axis=1)
        bad = L <= 1e-14 * scale
        if bad.any():
            i = int(np.argmax(bad))
            raise DegenerateError(f"{who}: {name} points {i} and {i + 1} coincide in the top view")
    # patches with zero top-view area: R(dP) and R(dQ) parallel
    du, dv = np.diff(tu, axis=0), np.diff(tv, axis=0)
    cr = _cross2(du[:, None], dv[None, :])
    ref = np.linalg.norm(du, axis=1)[:, None] * np.linalg.norm(dv, axis=1)[None, :]
    bad = np.abs(cr) <= 1e-12 * ref
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(
            f"{who}: the top view of patch (i, j) = ({i}, {j}) is degenerate (top_u and top_v steps parallel)"
        )
    s = np.sign(cr)
    if (s != s.flat[0]).any():
        i, j = (int(k) for k in np.argwhere(s != s.flat[0])[0])
        raise RegularityError(f"{who}: the top view folds over at patch (i, j) = ({i}, {j}) (orientation changes)")


def vertical_axis_net(top_u, top_v, corner_heights) -> AffineMinimalNet:
    """The affine minimal net with vertical patch axes over a translational top view (sec. 4.1, fig. 13).

    The top view is the translational net f'_ij = top_u[i] + top_v[j] - top_u[0];
    the co-normals lie in a horizontal plane (C-orthogonal to the top view),
    and the heights are fitted by the isotropic affine map
    z -> lambda z + c0 + c1 x + c2 y, whose four parameters meet the four corner
    heights exactly (this family is all the freedom left, see the module
    docstring).

    Parameters
    ----------
    top_u : (M, 2) or (M, 3) array
        Top view of f_00, f_10, ..., f_{M-1,0} (a z column is ignored).
    top_v : (N, 2) or (N, 3) array
        Top view of f_00, f_01, ..., f_{0,N-1}; top_v[0] must equal top_u[0].
    corner_heights : (4,) array
        z of f_00, f_{M-1,0}, f_{M-1,N-1}, f_{0,N-1}: the order around the
        boundary used by every corner argument of the kernel
        (:func:`~nodes.geometry.affine.corner_points`).  Note that sec. 4.1
        lists them as f_11, f_1N, f_M1, f_MN; that order is *not* the one
        taken here.

    Returns
    -------
    AffineMinimalNet
        M x N with its co-normals (in the plane z = 1/sqrt(lambda)).

    Raises
    ------
    RegularityError
        If the heights' twist h_00 - h_0N - h_M0 + h_MN has the sign opposite
        to the top view's orientation (the mirror image; no real co-normals
        in this labelling -- swap top_u and top_v), or the top view folds.
    DegenerateError
        Zero twist (a flat net), or a degenerate top view.

    Examples
    --------
    >>> net = vertical_axis_net([[0, 0], [1, 0], [2, 0.2]], [[0, 0], [0, 1], [0.1, 2]], [0, 0, 1, 0])
    >>> net.points[-1, -1].round(12).tolist()
    [2.1, 2.2, 1.0]
    """
    who = "vertical_axis_net"
    tu = _top(f"{who}: top_u", top_u)
    tv = _top(f"{who}: top_v", top_v)
    h = _arr(f"{who}: corner_heights", corner_heights, last=4)
    if h.shape != (4,):
        raise ShapeError(f"{who}: corner_heights must be 4 numbers (f_00, f_M0, f_MN, f_0N), got shape {h.shape}")
    h = h[[0, 3, 1, 2]]  # from the boundary order to (f_00, f_0N, f_M0, f_MN), the order of the lines below
    _check_top_view(tu, tv, who)
    base = _vertical_base(tu, tv)
    z = base.points[[0, 0, -1, -1], [0, -1, 0, -1], 2]
    xy = base.points[[0, 0, -1, -1], [0, -1, 0, -1], :2]
    tb = z[0] - z[1] - z[2] + z[3]
    tt = h[0] - h[1] - h[2] + h[3]
    if not abs(tb) > 0:
        raise DegenerateError(f"{who}: the top view gives a flat net (zero twist)")
    lam = tt / tb
    scale = max(float(np.abs(h).max()), float(np.ptp(xy, axis=0).max()), np.finfo(float).tiny)
    if abs(tt) <= 1e-14 * scale:
        raise DegenerateError(
            f"{who}: corner_heights have zero twist h_00 - h_0N - h_M0 + h_MN = {tt:.3g}: the net would be flat"
        )
    if lam < 0:
        raise RegularityError(
            f"{who}: corner_heights twist h_00 - h_0N - h_M0 + h_MN = {tt:.3g} has the sign opposite to the top view's "
            f"orientation (needs the sign of {tb:.3g}); that surface is the mirror image of an affine minimal net of "
            "this labelling (no real co-normals): swap top_u and top_v"
        )
    rhs = h - lam * z
    Amat = np.column_stack([np.ones(4), xy])
    c, *_ = np.linalg.lstsq(Amat, rhs, rcond=None)
    miss = float(np.abs(Amat @ c - rhs).max())
    if miss > 1e-9 * scale:
        raise DegenerateError(
            f"{who}: the top views of the four corners are collinear; their heights cannot be met (off by {miss:.3g})"
        )
    return _isotropic_fit(base, lam, *c)


def _plane_fit_residual(gen_z, base_z, xy, lam):
    Amat = np.column_stack([np.ones(len(xy)), xy])
    c, *_ = np.linalg.lstsq(Amat, gen_z - lam * base_z, rcond=None)
    return c, gen_z - lam * base_z - Amat @ c


def _polygon_torsion(g: np.ndarray) -> np.ndarray:
    """Isotropic torsion of the inner edges 1..K-3 of a polygon, tangent planes = osculating planes."""
    e = np.diff(g, axis=0)
    m = np.cross(e[:-1], e[1:])  # osculating planes at vertices 1..K-2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -m[:, :2] / m[:, 2:3]
    E = e[1:-1, :2]
    return _cross2(E, s[1:] - s[:-1]) / (E[:, 0] ** 2 + E[:, 1] ** 2)


def clifford_sweep(generator, translations, tau: float) -> AffineMinimalNet:
    """A vertical-axis affine minimal net as a Clifford translational net (Theorem 12).

    The generating polygon is swept by Clifford translations whose top views
    are the given steps.  What is exactly true (module docstring): in such a
    net the polylines f_.j (first-family edges) have isotropic torsion
    +tau > 0 and are carried into each other by right translations
    (epsilon = +1), the polylines f_i. (second-family edges) have -tau and are
    carried by left ones.  So:

    * tau > 0: ``generator`` becomes f[:, 0] (K x (L+1) net) and column j+1 is
      the right Clifford translation (parameter tau) of column j with top-view
      step ``translations[j]``;
    * tau < 0: ``generator`` becomes f[0, :] ((L+1) x K net) and row i+1 is the
      left Clifford translation (parameter |tau|) of row i.

    The vertical shifts c of the translations are not free: they are those of
    the unique such net (computed from the co-normal construction of sec.
    4.1 with lambda = |tau|).

    Parameters
    ----------
    generator : (K, 2) or (K, 3) array, K >= 2
        The generating polygon.  With only a top view (K, 2) its heights are
        constructed so that its isotropic torsion is tau (the co-normal
        construction, height 0 at the first point).  With heights (K, 3) the
        polygon must already have constant isotropic torsion tau on its inner
        edges (i.e. lie in a linear line complex with parameter tau); this is
        checked.
    translations : (L, 2) array, L >= 1
        Top-view steps (a, b) of the successive translations.
    tau : float, nonzero
        The isotropic torsion of the generator; the net has K = -tau^2.

    Returns
    -------
    AffineMinimalNet

    Raises
    ------
    RegularityError
        If a 3D generator does not have constant torsion tau (naming the
        worst edge and its torsion), or the top view folds.
    DegenerateError
        Degenerate top views (steps parallel to generator edges, ...).

    Examples
    --------
    >>> net = clifford_sweep([[0, 0], [1, 0.1], [2, 0.4]], [[0.1, 1], [0, 1]], 0.5)
    >>> net.shape
    (3, 3)
    >>> t1, t2 = isotropic_torsion(net)
    >>> bool(np.allclose(t1, 0.5) and np.allclose(t2, -0.5))
    True
    """
    who = "clifford_sweep"
    g = _arr(f"{who}: generator", generator, last=(2, 3))
    if g.ndim != 2 or g.shape[0] < 2:
        raise ShapeError(f"{who}: generator must be a (K, 2) or (K, 3) polygon with K >= 2, got shape {g.shape}")
    T = _arr(f"{who}: translations", translations, last=2)
    if T.ndim != 2 or T.shape[0] < 1:
        raise ShapeError(f"{who}: translations must be an (L, 2) array with L >= 1, got shape {T.shape}")
    try:
        tau = float(tau)
    except (TypeError, ValueError):
        raise GeometryError(f"{who}: tau must be a nonzero number, got {tau!r}") from None
    if not np.isfinite(tau) or tau == 0.0:
        raise GeometryError(f"{who}: tau must be a nonzero finite number, got {tau}")
    top = g[:, :2]
    path = np.vstack([top[0], top[0] + np.cumsum(T, axis=0)])
    if tau > 0:
        tu, tv = top, path
    else:
        tu, tv = path, top
    _check_top_view(tu, tv, who)
    base = _vertical_base(tu, tv)
    lam = abs(tau)
    bz = base.points[:, 0, 2] if tau > 0 else base.points[0, :, 2]
    if g.shape[1] == 2:
        return _isotropic_fit(base, lam, 0.0, 0.0, 0.0)
    c, res = _plane_fit_residual(g[:, 2], bz, top, lam)
    scale = max(float(np.ptp(g, axis=0).max()), np.finfo(float).tiny)
    if np.abs(res).max() > 1e-9 * scale:
        k = int(np.argmax(np.abs(res)))
        detail = ""
        if g.shape[0] >= 4:
            with np.errstate(divide="ignore", invalid="ignore"):
                tt = _polygon_torsion(g)
            bad = np.abs(tt - tau)
            if np.isfinite(bad).any():
                e = int(np.nanargmax(bad))
                detail = f"; its torsion at edge {e + 1} is {tt[e]:.6g}"
        raise RegularityError(
            f"{who}: the generator does not have constant isotropic torsion tau = {tau:g} "
            f"(height of point {k} off by {res[k]:.3g}{detail})"
        )
    return _isotropic_fit(base, lam, *c)
