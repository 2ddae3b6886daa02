"""Affine minimal nets from data along the diagonal: the affine Björling problem (sec. 3.1) and
diagonal strips (sec. 3.2).

Indices are 0-based: the diagonal knots are f_ii = ``diagonal_points[i]``,
i = 0..N-1 (the paper's f_11..f_NN), the diagonal patches P_ii (corners f_ii,
f_{i+1,i}, f_{i+1,i+1}, f_{i,i+1}) have the axes a_ii, i = 0..N-2.  Every
construction builds the co-normal net n first (a :class:`TranslationalNet`)
and then f by the Lelievre equations (eq. 5), so the results are exact
affine minimal nets (planar stars and conoidal strips up to rounding).

The printed formulas (8), (9), (10), (11), (12) and the initial-axis formula
of sec. 3.2 were each checked numerically on Lelievre nets of random
translational nets; all hold as printed.  What the paper leaves open is made
explicit here:

* Remark 8 counts three free parameters but its remedy (an extra axis and an
  extra knot at the start) does not close the first step: the extra knot f_00
  only enters eq. 10 together with the unknown co-normal before it.  The start
  is therefore parametrised directly by the direction of n_11 (two
  parameters, its length fixed by <a_11, n_11> = 1, eq. 9) and the end by the
  extra axis a_NN of remark 8 (one effective parameter: it picks n_NN on the
  line left by the other two equations of (10)).
"""
from __future__ import annotations

import numpy as np

from ._vec import dot as _dot
from .errors import DegenerateError, GeometryError, RegularityError, ShapeError, as_polyline, as_real, as_vector
from .lelievre import _finish
from .types import AffineMinimalNet, TranslationalNet

__all__ = [
    "bjorling",
    "initial_diagonal_normals",
    "offset_normals",
    "initial_axes",
    "offset_axes",
    "diagonal_strip",
]

_RTOL = 1e-10


# --------------------------------------------------------------------------- shared private helpers


def _diagonal(name: str, points) -> np.ndarray:
    p = as_polyline(name, points, min_points=2)
    d = np.diff(p, axis=0)
    L = np.sqrt(_dot(d, d))
    scale = max(float(np.ptp(p, axis=0).max()), np.finfo(float).tiny)
    bad = L <= 1e-14 * scale
    if bad.any():
        i = int(np.argmax(bad))
        raise DegenerateError(f"{name}: knots {i} and {i + 1} coincide (|f_(i+1) - f_i| = {L[i]:.3g})")
    return p


def _net_from_diagonal_and_subdiagonal(diag: np.ndarray, sub: np.ndarray) -> TranslationalNet:
    """The translational net with n_ii = diag[i] and n_{i+1,i} = sub[i] (n_ij = u_i + v_j, v_0 = 0)."""
    N = diag.shape[0]
    u = np.empty((N, 3))
    v = np.zeros((N, 3))
    u[0] = diag[0]
    if N > 1:
        u[1:] = diag[0] + np.cumsum(sub - diag[:-1], axis=0)
        v[1:] = diag[1:] - u[1:]
    return TranslationalNet(u, v)


def _net_from_diagonal_normals(
    points: np.ndarray, normals: np.ndarray, axes: np.ndarray, who: str, allow_singular: bool
) -> AffineMinimalNet:
    """Eq. 12 for the off-diagonal co-normals, then the translational completion and Lelievre (thm 7)."""
    df = np.diff(points, axis=0)
    sub = 0.5 * (normals[:-1] + normals[1:] - np.cross(axes, df))  # eq. 12: n_{i+1,i}
    n = _net_from_diagonal_and_subdiagonal(normals, sub)
    return _finish(n, (0, 0), points[0], who, allow_singular)


# --------------------------------------------------------------------------- sec. 3.1: Björling


def _axes_input(axes, N: int):
    a = as_polyline("bjorling: diagonal_axes", axes, min_points=1)
    if a.shape[0] not in (N - 1, N):
        raise ShapeError(
            f"bjorling: diagonal_axes must have shape ({N - 1}, 3) or ({N}, 3) for {N} knots, got {a.shape}"
        )
    z = np.sqrt(_dot(a, a)) == 0.0
    if z.any():
        raise DegenerateError(f"bjorling: diagonal axis a_ii is the zero vector at i = {int(np.argmax(z))}")
    return a


def bjorling(
    diagonal_points,
    diagonal_axes,
    *,
    first_normal=None,
    last_axis=None,
    allow_singular: bool = False,
) -> AffineMinimalNet:
    """The discrete affine Björling problem (Theorem 7, eqs. 8-12, remark 8).

    Given the diagonal knots f_ii and the patch axes a_ii of the diagonal
    patches, the co-normals n_ii along the diagonal follow from the linear
    systems (10),

        (a_ii, a_{i+1,i+1} - a_ii, f_{i+1,i+1} - f_ii) . n_{i+1,i+1} = (1, 0, -<n_ii, f_{i+1,i+1} - f_ii>),

    the off-diagonal ones from eq. 12, n_{i+1,i} = (n_ii + n_{i+1,i+1} - a_ii x (f_{i+1,i+1} - f_ii)) / 2,
    the rest from n_ij + n_{i+1,j+1} = n_{i+1,j} + n_{i,j+1} (a translational
    net), and f from n by the Lelievre equations (5).  The diagonal is
    reproduced exactly and every diagonal patch P_ii has the discrete affine
    normal (eq. 9 normalisation, <a_ii, n> = 1 at its four corners) a_ii.

    The three free parameters of Theorem 7 / remark 8 are ``first_normal``
    (the direction of n_00: two parameters; its length is fixed by
    <a_00, n_00> = 1) and ``last_axis`` (the extra axis a_NN beyond the end:
    the last system (10) needs an axis of a patch that is not in the net; it
    selects n_{N-1,N-1} on the line of solutions of the other two equations:
    one parameter).

    Parameters
    ----------
    diagonal_points : (N, 3) array, N >= 2
        f_00, f_11, ..., f_{N-1,N-1}.
    diagonal_axes : (N-1, 3) or (N, 3) array
        a_00, ..., a_{N-2,N-2}; an N-th row is taken as ``last_axis``.
    first_normal : 3-vector, optional
        Direction of n_00 (any length, either sign with <a_00, n> != 0).
        Default: a_00 itself (n_00 = a_00 / |a_00|^2, the shortest vector with
        <a_00, n_00> = 1).
    last_axis : 3-vector, optional
        Remark 8's extra axis a_NN.  Default: none; n_{N-1,N-1} is then the
        point of its line of solutions nearest to n_{N-2,N-2}.
    allow_singular : bool
        If False (default) a co-normal net that is not star-shaped w.r.t. the
        origin (singular edges, fig. 3) raises RegularityError.

    Returns
    -------
    AffineMinimalNet
        N x N net with its co-normals.

    Raises
    ------
    RegularityError
        Where the regularity condition (11) det(a_ii, a_{i+1,i+1} - a_ii,
        f_{i+1,i+1} - f_ii) != 0 fails (naming i), where <a_00, first_normal> = 0,
        or (unless allowed) for singular faces.
    ShapeError, NonFiniteError, DegenerateError
        For malformed input.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.2, 5)
    >>> f = np.stack([2 * np.cos(t), 2 * np.sin(t), 0.2 * t], axis=1)
    >>> n = initial_diagonal_normals(f)
    >>> net = bjorling(f, initial_axes(n), first_normal=n[0])
    >>> net.shape, bool(np.allclose(np.diagonal(net.points).T, f))
    ((5, 5), True)
    """
    p = _diagonal("bjorling: diagonal_points", diagonal_points)
    N = p.shape[0]
    a = _axes_input(diagonal_axes, N)
    if a.shape[0] == N:
        if last_axis is not None:
            raise ShapeError(
                "bjorling: give the extra axis a_NN either as an N-th row of diagonal_axes or as last_axis, not both"
            )
        last = a[-1]
        a = a[:-1]
    else:
        last = None if last_axis is None else as_vector("bjorling: last_axis", last_axis)
    df = np.diff(p, axis=0)
    normals = _bjorling_normals(p, df, a, first_normal, last)
    return _net_from_diagonal_normals(p, normals, a, "bjorling", allow_singular)


def _bjorling_normals(p, df, a, first_normal, last) -> np.ndarray:
    N = p.shape[0]
    if first_normal is None:
        n0 = a[0]
    else:
        n0 = as_vector("bjorling: first_normal", first_normal)
    s = float(_dot(a[0], n0))
    if abs(s) <= 1e-12 * np.linalg.norm(a[0]) * np.linalg.norm(n0):
        raise RegularityError(
            f"bjorling: first_normal {n0.tolist()} is orthogonal to a_00 (eq. 9 needs <a_00, n_00> = 1)"
        )
    normals = np.empty((N, 3))
    normals[0] = n0 / s
    for i in range(N - 1):
        rhs2 = -float(_dot(normals[i], df[i]))
        if i < N - 2 or last is not None:
            a1 = a[i + 1] if i < N - 2 else last
            A = np.array([a[i], a1 - a[i], df[i]])
            det = float(np.linalg.det(A))
            size = np.linalg.norm(a[i]) * np.linalg.norm(a1 - a[i]) * np.linalg.norm(df[i])
            if not abs(det) > _RTOL * size:
                what = "a_NN (last_axis)" if i == N - 2 else f"a_{i + 1},{i + 1}"
                raise RegularityError(
                    f"bjorling: regularity condition (11) fails at i = {i}: "
                    f"det(a_ii, a_i+1,i+1 - a_ii, f_i+1,i+1 - f_ii) = {det:.3g} (with {what})"
                )
            normals[i + 1] = np.linalg.solve(A, np.array([1.0, 0.0, rhs2]))
        else:
            # last step without a_NN: the line {<a_ii, n> = 1, <df, n> = rhs2}, nearest point to n_ii
            B = np.array([a[i], df[i]])
            G = B @ B.T
            if abs(np.linalg.det(G)) <= _RTOL * np.trace(G) ** 2:
                raise RegularityError(f"bjorling: a_ii is parallel to f_i+1,i+1 - f_ii at i = {i}")
            x0 = normals[i]
            r = np.array([1.0, rhs2]) - B @ x0
            normals[i + 1] = x0 + B.T @ np.linalg.solve(G, r)
    if not np.isfinite(normals).all():
        raise GeometryError("bjorling: the diagonal co-normals overflowed")
    return normals


# --------------------------------------------------------------------------- sec. 3.2: diagonal strips


def initial_diagonal_normals(diagonal_points, *, first_normal=None, scale=None) -> np.ndarray:
    """Co-normals n_ii along the diagonal satisfying eq. 8 (sec. 3.2, first step).

    Eq. 8, <n_ii + n_{i+1,i+1}, f_{i+1,i+1} - f_ii> = 0, leaves each n_{i+1,i+1}
    two degrees of freedom given n_ii.  The choice made here is the discrete
    parallel transport by reflection: n_{i+1,i+1} is n_ii mirrored in the
    plane orthogonal to f_{i+1,i+1} - f_ii (so eq. 8 holds exactly and all
    |n_ii| are equal).  On a circle this carries the radial direction from
    knot to knot.

    Parameters
    ----------
    diagonal_points : (N, 3) array, N >= 2
    first_normal : 3-vector, optional
        Direction of n_00.  Default: b + r, b the unit binormal
        (f_11 - f_00) x (f_22 - f_11) and r the unit vector from f_00 to the
        centre of the circle through the first three knots (needs N >= 3 and
        those knots not collinear).  (A first normal orthogonal to
        f_11 - f_00 would be reflected onto itself.)
    scale : float > 0, optional
        |n_ii|.  Default: chosen so that the median of
        |n_ii x n_{i+1,i+1}| / |f_{i+1,i+1} - f_ii| is 1; the diagonal
        patches then have edges (f_{i+1,i+1} - f_ii)/2 +- (n_ii x n_{i+1,i+1})/2
        + O(a) of comparable length (square-ish patches).

    Returns
    -------
    (N, 3) array

    Examples
    --------
    >>> t = np.linspace(0, 1, 5)
    >>> f = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)
    >>> n = initial_diagonal_normals(f)
    >>> d = np.diff(f, axis=0)
    >>> bool(np.allclose(np.einsum("ik,ik->i", n[:-1] + n[1:], d), 0))
    True
    """
    p = _diagonal("initial_diagonal_normals: diagonal_points", diagonal_points)
    N = p.shape[0]
    df = np.diff(p, axis=0)
    if first_normal is None:
        if N < 3:
            raise ShapeError("initial_diagonal_normals: the default first normal needs N >= 3 knots; give first_normal")
        b = np.cross(df[0], df[1])
        if np.linalg.norm(b) <= 1e-12 * np.linalg.norm(df[0]) * np.linalg.norm(df[1]):
            raise DegenerateError(
                "initial_diagonal_normals: knots 0, 1, 2 are collinear (no binormal); give first_normal"
            )
        x, y = df[0], df[0] + df[1]
        r = np.cross(_dot(x, x) * y - _dot(y, y) * x, b) / (2.0 * _dot(b, b))  # f_00 -> circumcentre
        n0 = b / np.linalg.norm(b) + r / np.linalg.norm(r)
    else:
        n0 = as_vector("initial_diagonal_normals: first_normal", first_normal)
        if not np.linalg.norm(n0) > 0:
            raise DegenerateError("initial_diagonal_normals: first_normal is the zero vector")
    n = np.empty((N, 3))
    n[0] = n0 / np.linalg.norm(n0)
    t = df / np.sqrt(_dot(df, df))[:, None]
    for i in range(N - 1):
        n[i + 1] = n[i] - 2.0 * _dot(n[i], t[i]) * t[i]
    if scale is None:
        r = np.sqrt(_dot(np.cross(n[:-1], n[1:]), np.cross(n[:-1], n[1:]))) / np.sqrt(_dot(df, df))
        m = float(np.median(r))
        if not m > 1e-12:
            raise DegenerateError(
                "initial_diagonal_normals: consecutive normals are parallel (a straight diagonal or a first normal "
                "orthogonal to every step); give scale explicitly or another first_normal"
            )
        scale = 1.0 / np.sqrt(m)
    scale = as_real("initial_diagonal_normals: scale", scale)
    if not scale > 0:
        raise GeometryError(f"initial_diagonal_normals: scale must be a positive finite number, got {scale}")
    return n * scale


def _binormal_directions(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f_{i-1} - f_i) x (f_{i+1} - f_i) for the interior knots, unit, ends copied from the neighbour; and
    whether each is defined (the knots not collinear there)."""
    N = p.shape[0]
    if N < 3:
        raise ShapeError(f"offset_normals: needs at least 3 diagonal knots, got {N}")
    b = np.cross(p[:-2] - p[1:-1], p[2:] - p[1:-1])
    L = np.sqrt(_dot(b, b))
    out = np.empty((N, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        out[1:-1] = b / L[:, None]
    out[0], out[-1] = out[1], out[-2]
    ok = np.zeros(N, dtype=bool)
    ok[1:-1] = L > 1e-12 * np.sqrt(_dot(p[:-2] - p[1:-1], p[:-2] - p[1:-1]) * _dot(p[2:] - p[1:-1], p[2:] - p[1:-1]))
    ok[0], ok[-1] = ok[1], ok[-2]
    return out, ok


def _offsets(name: str, offsets, count: int) -> np.ndarray:
    try:
        o = np.asarray(offsets, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: offsets must be numbers, got {offsets!r}") from None
    if o.ndim == 0:
        o = np.full(count, float(o))
    if o.shape != (count,):
        raise ShapeError(f"{name}: expected {count} offsets (or one number), got shape {o.shape}")
    if not np.isfinite(o).all():
        i = int(np.argmax(~np.isfinite(o)))
        raise GeometryError(f"{name}: offset {i} is not finite ({o[i]})")
    return o


def offset_normals(normals, diagonal_points, offsets) -> np.ndarray:
    """Translate n_ii along (f_{i-1,i-1} - f_ii) x (f_{i+1,i+1} - f_ii) (sec. 3.2, fig. 10).

    That vector is orthogonal to both diagonal steps at f_ii, so eq. 8 is kept.
    ``offsets[i]`` is the signed length of the translation along the *unit*
    direction.  At the two end knots (one neighbour only) the direction of the
    adjacent interior knot is used; it is orthogonal to the end step, so eq. 8
    is kept there too.

    Parameters
    ----------
    normals : (N, 3) array
    diagonal_points : (N, 3) array, N >= 3
    offsets : (N,) array or float

    Returns
    -------
    (N, 3) array

    Raises
    ------
    DegenerateError
        A nonzero offset at a knot whose neighbours are collinear with it (no direction).

    Examples
    --------
    >>> t = np.linspace(0, 1, 5)
    >>> f = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)
    >>> n = offset_normals(initial_diagonal_normals(f), f, 0.3)
    >>> d = np.diff(f, axis=0)
    >>> bool(np.allclose(np.einsum("ik,ik->i", n[:-1] + n[1:], d), 0))
    True
    """
    p = _diagonal("offset_normals: diagonal_points", diagonal_points)
    n = as_polyline("offset_normals: normals", normals, min_points=p.shape[0])
    if n.shape != p.shape:
        raise ShapeError(f"offset_normals: normals {n.shape} and diagonal_points {p.shape} differ in shape")
    o = _offsets("offset_normals", offsets, p.shape[0])
    b, ok = _binormal_directions(p)
    bad = (o != 0) & ~ok
    if bad.any():
        i = int(np.argmax(bad))
        raise DegenerateError(f"offset_normals: knots around i = {i} are collinear; no direction to offset n_ii along")
    return n + np.where(ok[:, None], b, 0.0) * o[:, None]


def initial_axes(normals) -> np.ndarray:
    """Initial patch axes a_ii from the diagonal co-normals (sec. 3.2, printed formula).

    a_ii = (n_ii <n_{i+1,i+1} - n_ii, n_{i+1,i+1}> - n_{i+1,i+1} <n_{i+1,i+1} - n_ii, n_ii>)
           / (|n_ii|^2 |n_{i+1,i+1}|^2 - <n_ii, n_{i+1,i+1}>^2),

    the shortest vector with <a_ii, n_ii> = <a_ii, n_{i+1,i+1}> = 1 (eq. 9;
    checked: the formula is correct as printed).

    Parameters
    ----------
    normals : (N, 3) array

    Returns
    -------
    (N-1, 3) array

    Raises
    ------
    DegenerateError
        If n_ii and n_{i+1,i+1} are parallel (naming i).

    Examples
    --------
    >>> a = initial_axes([[0, 0, 1], [0, 1, 1]])
    >>> a.tolist()
    [[0.0, 0.0, 1.0]]
    """
    n = as_polyline("initial_axes: normals", normals, min_points=2)
    n0, n1 = n[:-1], n[1:]
    g00, g11, g01 = _dot(n0, n0), _dot(n1, n1), _dot(n0, n1)
    den = g00 * g11 - g01 * g01
    bad = ~(den > 1e-24 * g00 * g11)
    if bad.any():
        i = int(np.argmax(bad))
        raise DegenerateError(f"initial_axes: n_ii and n_i+1,i+1 are parallel at i = {i} (no patch axis)")
    num = n0 * _dot(n1 - n0, n1)[:, None] - n1 * _dot(n1 - n0, n0)[:, None]
    return num / den[:, None]


def offset_axes(axes, normals, offsets) -> np.ndarray:
    """Translate a_ii along the unit vector of n_ii x n_{i+1,i+1} (sec. 3.2); keeps eq. 9.

    Parameters
    ----------
    axes : (N-1, 3) array
    normals : (N, 3) array
    offsets : (N-1,) array or float

    Returns
    -------
    (N-1, 3) array

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0], [0, 1, 1]])
    >>> a = offset_axes(initial_axes(n), n, 0.5)
    >>> (a @ n.T).round(12).tolist()
    [[1.0, 1.0]]
    """
    n = as_polyline("offset_axes: normals", normals, min_points=2)
    a = as_polyline("offset_axes: axes", axes, min_points=1)
    if a.shape[0] != n.shape[0] - 1:
        raise ShapeError(f"offset_axes: expected {n.shape[0] - 1} axes for {n.shape[0]} normals, got {a.shape[0]}")
    o = _offsets("offset_axes", offsets, a.shape[0])
    c = np.cross(n[:-1], n[1:])
    L = np.sqrt(_dot(c, c))
    bad = (L <= 1e-12 * np.sqrt(_dot(n[:-1], n[:-1]) * _dot(n[1:], n[1:]))) & (o != 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise DegenerateError(f"offset_axes: n_ii and n_i+1,i+1 are parallel at i = {i}")
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where((L > 0)[:, None], c / np.where(L > 0, L, 1.0)[:, None], 0.0)
    return a + u * o[:, None]


def diagonal_strip(
    diagonal_points,
    normal_offsets=None,
    axis_offsets=None,
    *,
    first_normal=None,
    scale=None,
    allow_singular: bool = False,
) -> AffineMinimalNet:
    """An affine minimal net from its diagonal, designed by normals and axes (sec. 3.2, fig. 10).

    The steps of sec. 3.2: :func:`initial_diagonal_normals` (eq. 8), then
    :func:`offset_normals` by ``normal_offsets``, then :func:`initial_axes`
    (eq. 9) and :func:`offset_axes` by ``axis_offsets``, then the Björling
    procedure of sec. 3.1.  Because the designed n_ii satisfy eq. 8 and
    <a_ii, n_ii> = <a_ii, n_{i+1,i+1}> = 1, they are exactly the solutions of
    the systems (10), so they are used as they are: the result equals
    :func:`bjorling` with these axes, first_normal = n_00 and any extra axis
    a_NN with <a_NN, n_{N-1,N-1}> = 1.

    Parameters
    ----------
    diagonal_points : (N, 3) array, N >= 3
    normal_offsets : (N,) array or float, optional
    axis_offsets : (N-1,) array or float, optional
    first_normal, scale :
        Passed to :func:`initial_diagonal_normals`.
    allow_singular : bool
        See :func:`bjorling`.

    Returns
    -------
    AffineMinimalNet
        N x N, with f_ii = diagonal_points[i].

    Examples
    --------
    >>> t = np.linspace(0, 1.2, 6)
    >>> f = np.stack([2 * np.cos(t), 2 * np.sin(t), 0.2 * t], axis=1)
    >>> net = diagonal_strip(f)
    >>> net.shape, bool(np.allclose(np.diagonal(net.points).T, f))
    ((6, 6), True)
    """
    p = _diagonal("diagonal_strip: diagonal_points", diagonal_points)
    n = initial_diagonal_normals(p, first_normal=first_normal, scale=scale)
    if normal_offsets is not None:
        n = offset_normals(n, p, normal_offsets)
    a = initial_axes(n)
    if axis_offsets is not None:
        a = offset_axes(a, n, axis_offsets)
    return _net_from_diagonal_normals(p, n, a, "diagonal_strip", allow_singular)
