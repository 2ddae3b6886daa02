"""Affine minimal nets from zigzag polygons (sec. 3.3, Theorem 9, remark 10).

The zigzag polygon f_00, f_01, f_11, f_12, ..., f_{N-2,N-1}, f_{N-1,N-1}
(0-based; the paper's f_11, f_12, f_22, ..., f_NN) is a staircase of net
edges: f_ii -> f_{i,i+1} is an edge of the second family (j -> j+1) and
f_{i,i+1} -> f_{i+1,i+1} one of the first family (i -> i+1).  Numbering the
polygon vertices k = 0..2N-2 and its edges e_k = p_{k+1} - p_k, even k are
second-family edges, odd k first-family edges.

Construction (exact).  At every inner vertex the knot plane (tangent plane of
the net) is spanned by its two polygon edges, so the co-normal there is
n_k = lambda_k d_k with d_k = e_{k-1} x e_k; at the two ends d_0 and d_{2N-2}
are the given normal directions.  The Lelievre equations (5) along the
polygon read e_k = n_{k+1} x n_k (k even) and e_k = n_k x n_{k+1} (k odd); as
e_k lies in both knot planes, d_k x d_{k+1} is parallel to e_k and each edge
fixes the product lambda_k lambda_{k+1}.  This leaves exactly one free scale
(Theorem 9's one-parameter family): lambda_0 -> t lambda_0 multiplies the
even lambda's by t and the odd ones by 1/t.  The polygon's co-normals
determine the translational net n completely (n_ii and n_{i,i+1} give u and
v), and f follows from n by Lelievre.  f_10 = f_01 + n_00 x n_11 then lies on
the line of intersection of the knot planes at f_00 and f_11, as Theorem 9
says, but only on one half of it (n_00 x n_11 = lambda_0^2 (c_1/c_0) d_0 x d_2
has a fixed sign): the family is parametrised here by the distance of f_10
from f_01 relative to |f_11 - f_00| (a positive number).  A knot f_10 on the
other half of the line gives only folded nets: neighbouring patches then meet
with opposite orientation, an oriented C1 angle of pi, never a smooth surface.

Torsion.  For the result, det(e_{k-1}, e_k, e_{k+1}) = -D D' (k odd) and
+D D' (k even), D, D' the determinants det(n_ij, n_{i+1,j}, n_{i,j+1}) of the
two faces of the co-normal net at e_k, which have one sign where n is
star-shaped (no singular edges, fig. 3).  So the polygon must have torsion
signs alternating as (-1)^k, independently of the free parameter and the
end normals: this is the precise form of remark 10's "the torsions of row and
column polygons have different signs" (a planar curve c with an inflection
breaks the alternation there; the opposite phase describes a mirror image).
"""
from __future__ import annotations

import numpy as np

from ._vec import dot as _dot
from .errors import DegenerateError, GeometryError, RegularityError, ShapeError, as_integer, as_polyline, as_vector
from .lelievre import _finish
from .types import AffineMinimalNet, TranslationalNet

__all__ = ["zigzag_polygon", "zigzag_net", "zigzag_parameter_window"]


def _vertex_name(k: int) -> str:
    i = k // 2
    return f"f[{i},{i}]" if k % 2 == 0 else f"f[{i},{i + 1}]"


def zigzag_polygon(curve, vector, count: int | None = None) -> np.ndarray:
    """A zigzag polygon from a curve and a vector (remark 10).

    f_ii = c(i) + v and f_{i,i+1} = c(i + 1/2) - v, i = 0..N-1 (0-based), in the
    order f_00, f_01, f_11, f_12, ..., f_{N-1,N-1} expected by :func:`zigzag_net`.

    Parameters
    ----------
    curve : callable or (2N-1, 3) array
        A function t -> c(t) in R^3, evaluated at t = 0, 1/2, 1, ..., N-1;
        or the samples c(0), c(1/2), ..., c(N-1) themselves.
    vector : 3-vector
        v.
    count : int, optional
        N (required for a callable; checked against the samples otherwise).

    Returns
    -------
    (2N-1, 3) array

    Examples
    --------
    >>> z = zigzag_polygon(lambda t: [t, 0.0, 0.0], [0, 0, 1], 2)
    >>> z.tolist()
    [[0.0, 0.0, 1.0], [0.5, 0.0, -1.0], [1.0, 0.0, 1.0]]
    """
    v = as_vector("zigzag_polygon: vector", vector)
    if callable(curve):
        if count is None:
            raise ShapeError("zigzag_polygon: count (the number N of diagonal knots) is required with a callable curve")
        N = as_integer("zigzag_polygon: count", count, 2, 1_000_000)
        samples = []
        for k in range(2 * N - 1):
            try:
                c = np.asarray(curve(0.5 * k), dtype=float)
            except Exception as exc:  # noqa: BLE001 - report the user's curve failing, with the parameter
                raise GeometryError(f"zigzag_polygon: curve(t) failed at t = {0.5 * k}: {exc}") from exc
            if c.shape != (3,):
                raise ShapeError(
                    f"zigzag_polygon: curve(t) must return a 3-vector, got shape {c.shape} at t = {0.5 * k}"
                )
            samples.append(c)
        c = as_polyline("zigzag_polygon: curve samples", np.array(samples), min_points=3)
    else:
        c = as_polyline("zigzag_polygon: curve", curve, min_points=3)
        if c.shape[0] % 2 == 0:
            raise ShapeError(
                f"zigzag_polygon: curve needs an odd number 2N-1 of samples at t = 0, 1/2, ..., N-1, got {c.shape[0]}"
            )
        if count is not None and c.shape[0] != 2 * as_integer("zigzag_polygon: count", count, 2) - 1:
            raise ShapeError(f"zigzag_polygon: count = {count} needs {2 * int(count) - 1} samples, got {c.shape[0]}")
    sign = np.where(np.arange(c.shape[0]) % 2 == 0, 1.0, -1.0)
    return c + sign[:, None] * v


def _end_direction(who: str, name: str, value, edge: np.ndarray, default_other: np.ndarray | None) -> np.ndarray:
    """A unit normal direction orthogonal to ``edge`` (the only known edge at an end knot)."""
    ee = _dot(edge, edge)
    if value is None:
        if default_other is None:
            raise ShapeError(f"{who}: {name} is required for a polygon of 3 vertices (no default)")
        d = np.cross(default_other, edge)
        ref = np.linalg.norm(default_other) * np.sqrt(ee)
    else:
        d = as_vector(f"{who}: {name}", value)
        ref = np.linalg.norm(d)
        d = d - _dot(d, edge) / ee * edge
    L = np.linalg.norm(d)
    if not L > 1e-12 * ref:
        raise DegenerateError(f"{who}: {name} is parallel to the polygon edge at that end (no normal direction)")
    return d / L


def zigzag_net(
    polygon,
    first_normal=None,
    last_normal=None,
    parameter: float | None = None,
    *,
    allow_singular: bool = False,
) -> AffineMinimalNet:
    """The affine minimal net extending a zigzag polygon (Theorem 9).

    Parameters
    ----------
    polygon : (2N-1, 3) array, N >= 2
        f_00, f_01, f_11, f_12, ..., f_{N-1,N-1} (see :func:`zigzag_polygon`).
    first_normal, last_normal : 3-vector, optional
        Normal directions at f_00 and f_{N-1,N-1}; only their components
        orthogonal to the adjacent polygon edge count (Theorem 9 asks
        n_11 _|_ f_12 - f_11) and their sign and length are irrelevant.
        Default (N >= 3): the normal of the plane spanned by the end edge and
        the missing edge extrapolated linearly along the polygon (at f_00 the
        first-family edge 2 e_1 - e_3, at the end the second-family edge
        2 e_{2N-4} - e_{2N-6}).
    parameter : float > 0, optional
        The free parameter of Theorem 9: |f_10 - f_01| / |f_11 - f_00|, the
        ratio of the two diagonals of the first patch; f_10 moves along the line
        of intersection of the knot planes at f_00 and f_11.  Only a window of
        values gives a regular (star-shaped) net, the wider the shorter the
        polygon (:func:`zigzag_parameter_window` computes it exactly; the
        error for a singular net quotes it).  Default: the balanced choice, where the co-normals at the
        knots f_ii and at the knots f_{i,i+1} have the same mean log-length
        (the free scaling multiplies the former by t and the latter by 1/t);
        it lies inside that window for smooth zigzags.
    allow_singular : bool
        If False (default), a co-normal net that is not star-shaped w.r.t. the
        origin (singular edges, fig. 3; this depends on the parameter and the
        end normals) raises RegularityError naming the face.

    Returns
    -------
    AffineMinimalNet
        N x N, containing the polygon: f[i, i] = polygon[2i], f[i, i+1] = polygon[2i+1].

    Raises
    ------
    RegularityError
        If the polygon's torsion signs do not alternate as required (see the
        module docstring), naming the edge; for singular faces (unless allowed).
    DegenerateError
        Zero or collinear edges at a vertex, consecutive knot planes parallel,
        end normals parallel to their edge.
    ShapeError, NonFiniteError
        Malformed input.

    Examples
    --------
    >>> z = zigzag_polygon(lambda t: [0.3 * t, 0.0, (0.3 * t) ** 2], [0, -0.05, 0], 5)
    >>> net = zigzag_net(z)
    >>> net.shape, bool(np.allclose(net.points[1, 2], z[3]))
    ((5, 5), True)
    """
    if parameter is not None:
        try:
            rho = float(parameter)
        except (TypeError, ValueError):
            raise GeometryError(f"zigzag_net: parameter must be a positive number, got {parameter!r}") from None
        if not (np.isfinite(rho) and rho > 0):
            raise GeometryError(
                f"zigzag_net: parameter must be a positive finite number, got {parameter!r} (f_10 on the other "
                "half of the knot planes' intersection line gives only folded nets, oriented C1 angle pi)"
            )
    p, d, lam, rho1 = _setup("zigzag_net", polygon, first_normal, last_normal)
    if parameter is None:
        la = np.log(np.abs(lam))
        t = np.exp(0.5 * (la[1::2].mean() - la[0::2].mean()))
    else:
        t = np.sqrt(rho / rho1)
    even, odd = _parts(lam, d)
    n = TranslationalNet(t * even.u + odd.u / t, t * even.v + odd.v / t)
    if not (np.isfinite(n.u).all() and np.isfinite(n.v).all()):
        raise GeometryError("zigzag_net: the co-normals overflowed")
    try:
        return _finish(n, (0, 0), p[0], "zigzag_net", allow_singular)
    except RegularityError as exc:
        win = _windows(even, odd, rho1)
        hint = ("; no value of the parameter gives a regular net with these end normals" if not win else
                f"; this parameter is {t * t * rho1:.6g}, regular nets for parameter in " + _format_windows(win))
        raise RegularityError(str(exc) + hint) from None


def _setup(who: str, polygon, first_normal, last_normal):
    """Checks, knot-plane directions d_k and the scales lambda_k at t = 1; rho1 = parameter at t = 1."""
    p = as_polyline(f"{who}: polygon", polygon, min_points=3)
    K = p.shape[0]
    if K % 2 == 0:
        raise ShapeError(f"{who}: polygon needs an odd number 2N-1 of vertices (f_00, f_01, ..., f_NN), got {K}")
    e = np.diff(p, axis=0)
    L = np.sqrt(_dot(e, e))
    scale = float(L.max())
    bad = L <= 1e-13 * scale
    if bad.any():
        k = int(np.argmax(bad))
        raise DegenerateError(
            f"{who}: polygon vertices {k} and {k + 1} ({_vertex_name(k)}, {_vertex_name(k + 1)}) coincide"
        )
    # knot planes
    d = np.empty((K, 3))
    inner = np.cross(e[:-1], e[1:])
    ni = np.sqrt(_dot(inner, inner))
    bad = ni <= 1e-12 * L[:-1] * L[1:]
    if bad.any():
        k = int(np.argmax(bad)) + 1
        raise DegenerateError(
            f"{who}: the two polygon edges at vertex {k} ({_vertex_name(k)}) are collinear (no knot plane)"
        )
    d[1:-1] = inner / ni[:, None]
    d[0] = _end_direction(who, "first_normal", first_normal, e[0], None if K < 5 else 2.0 * e[1] - e[3])
    d[-1] = _end_direction(who, "last_normal", last_normal, e[-1], None if K < 5 else -(2.0 * e[-2] - e[-4]))
    # torsion signs (parameter independent)
    if K >= 4:
        tau = _dot(np.cross(e[:-2], e[1:-1]), e[2:])  # k = 1..K-3
        ks = np.arange(1, K - 2)
        want = np.where(ks % 2 == 0, 1.0, -1.0)
        small = np.abs(tau) <= 1e-12 * L[:-2] * L[1:-1] * L[2:]
        if small.any():
            k = int(ks[np.argmax(small)])
            raise DegenerateError(
                f"{who}: polygon edges {k - 1}, {k}, {k + 1} are coplanar (zero torsion at edge {k}, "
                f"{_vertex_name(k)} -> {_vertex_name(k + 1)}): the knot planes there are parallel"
            )
        q = np.sign(tau) * want
        brk = np.flatnonzero(q[1:] != q[:-1])
        if len(brk):
            k = int(ks[brk[0] + 1])
            raise RegularityError(
                f"{who}: the torsion signs of the polygon stop alternating at edge {k} "
                f"({_vertex_name(k)} -> {_vertex_name(k + 1)}): det(e_k-1, e_k, e_k+1) = {tau[k - 1]:.3g} has the sign "
                f"of det at edge {k - 1}; row and column polylines need torsions of opposite signs "
                "(remark 10: e.g. a planar curve c must not have an inflection)"
            )
        if q[0] < 0:
            raise RegularityError(
                f"{who}: the torsion signs det(e_k-1, e_k, e_k+1) of the polygon alternate in the opposite phase "
                f"(det = {tau[0]:.3g} at edge 1, must be negative): "
                "it is the mirror image of a zigzag of this labelling; "
                "reverse the order of the polygon"
            )
    # products lambda_k lambda_{k+1} = c_k
    w = np.cross(d[:-1], d[1:])
    wn = np.sqrt(_dot(w, w))
    bad = wn <= 1e-12
    if bad.any():
        k = int(np.argmax(bad))
        raise DegenerateError(
            f"{who}: the knot planes at {_vertex_name(k)} and {_vertex_name(k + 1)} are parallel (polygon edge {k})"
        )
    sgn = np.where(np.arange(K - 1) % 2 == 0, -1.0, 1.0)  # e_k = n_{k+1} x n_k (k even), n_k x n_{k+1} (k odd)
    c = sgn * _dot(e, w) / (wn * wn)
    # the free parameter: f_10 - f_01 = lambda_0 lambda_2 d_0 x d_2, lambda_0 lambda_2 = lambda_0^2 c_1 / c_0
    w02 = np.linalg.norm(np.cross(d[0], d[2]))
    if w02 <= 1e-12:
        raise DegenerateError(f"{who}: the knot planes at f[0,0] and f[1,1] are parallel (no line for f[1,0])")
    diag0 = np.linalg.norm(p[2] - p[0])
    lam = np.empty(K)
    lam[0] = 1.0
    for k in range(K - 1):
        lam[k + 1] = c[k] / lam[k]
    if not np.isfinite(lam).all():
        raise GeometryError(f"{who}: the co-normal scales overflowed")
    return p, d, lam, abs(c[1]) * w02 / (diag0 * abs(c[0]))


def _parts(lam: np.ndarray, d: np.ndarray) -> tuple[_Pair, _Pair]:
    """The co-normal net as t * even + odd / t: the parts from the knots f_ii and from the knots f_i,i+1."""
    nk = lam[:, None] * d
    K = nk.shape[0]
    N = (K + 1) // 2

    def complete(diag, up):
        u = np.empty((N, 3))
        v = np.zeros((N, 3))
        u[0] = diag[0]
        v[1:] = np.cumsum(up - diag[:-1], axis=0)
        u[1:] = diag[1:] - v[1:]
        return u, v

    z = np.zeros_like(nk)
    ue, ve = complete(nk[0::2], z[1::2])
    uo, vo = complete(z[0::2], nk[1::2])
    return _Pair(ue, ve), _Pair(uo, vo)


class _Pair:
    """Generating polylines without the checks of TranslationalNet (a part may vanish identically)."""

    def __init__(self, u, v):
        self.u, self.v = u, v

    @property
    def points(self):
        return self.u[:, None, :] + self.v[None, :, :]


def _face_polynomials(even: _Pair, odd: _Pair) -> np.ndarray:
    """Coefficients (c3, c2, c1, c0) per face of t^3 det(n_ij, n_i+1,j, n_i,j+1) as a cubic in s = t^2."""

    def det(a, b, c):
        return np.einsum("...k,...k->...", a, np.cross(b, c))

    def corners(p):  # n_ij, n_i+1,j, n_i,j+1 of every face
        return p[:-1, :-1], p[1:, :-1], p[:-1, 1:]

    Ea, Eb, Ec = corners(even.points)
    Oa, Ob, Oc = corners(odd.points)
    return np.stack(
        [
            det(Ea, Eb, Ec),
            det(Oa, Eb, Ec) + det(Ea, Ob, Ec) + det(Ea, Eb, Oc),
            det(Ea, Ob, Oc) + det(Oa, Eb, Oc) + det(Oa, Ob, Ec),
            det(Oa, Ob, Oc),
        ],
        axis=-1,
    ).reshape(-1, 4)


def _windows(even: _Pair, odd: _Pair, rho1: float) -> list[tuple[float, float]]:
    """Open intervals of the parameter where every face determinant has one sign (no singular edges)."""
    C = _face_polynomials(even, odd)
    scale = np.abs(C).max(axis=1, keepdims=True)
    scale[scale == 0] = 1.0
    C = C / scale
    roots = []
    for row in C:
        nz = np.flatnonzero(np.abs(row) > 1e-14)
        if len(nz) == 0:
            continue
        r = np.roots(row[nz[0]:])
        r = r[np.abs(r.imag) <= 1e-9 * np.maximum(1.0, np.abs(r.real))].real
        roots.extend(r[r > 0].tolist())
    b = np.unique(np.array(roots)) if roots else np.array([])
    edges = np.concatenate([[0.0], b, [np.inf]])
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo == 0.0:
            s = 1.0 if not np.isfinite(hi) else 0.5 * hi
        else:
            s = 2.0 * lo if not np.isfinite(hi) else np.sqrt(lo * hi)
        vals = ((C[:, 0] * s + C[:, 1]) * s + C[:, 2]) * s + C[:, 3]
        sg = np.sign(vals)
        if (sg != 0).all() and (sg == sg[0]).all():
            out.append((float(lo * rho1), float(hi * rho1)))
    return out


def _format_windows(win) -> str:
    return ", ".join(f"({lo:.6g}, {hi:.6g})" for lo, hi in win)


def zigzag_parameter_window(polygon, first_normal=None, last_normal=None) -> list[tuple[float, float]]:
    """The values of Theorem 9's parameter that give a net without singular edges.

    With the polygon and the end normals fixed, the co-normal net is
    n(t) = t E + O / t (E from the knots f_ii, O from the knots f_{i,i+1}) and the
    parameter is rho = t^2 rho_1.  Each face determinant
    det(n_ij, n_{i+1,j}, n_{i,j+1}) times t^3 is a cubic polynomial in t^2, so
    the set of parameters where all faces have one sign (the co-normal net is
    star-shaped w.r.t. the origin, fig. 3) is a union of open intervals
    between roots of these cubics; it is computed exactly here.

    Parameters
    ----------
    polygon, first_normal, last_normal :
        As for :func:`zigzag_net`.

    Returns
    -------
    list of (lo, hi)
        Open intervals (hi may be inf); empty if no parameter gives a regular net.

    Examples
    --------
    >>> z = zigzag_polygon(lambda t: [0.3 * t, 0.0, (0.3 * t) ** 2], [0, -0.05, 0], 5)
    >>> [(round(lo, 3), round(hi, 3)) for lo, hi in zigzag_parameter_window(z)]
    [(0.491, 0.982)]
    """
    p, d, lam, rho1 = _setup("zigzag_parameter_window", polygon, first_normal, last_normal)
    even, odd = _parts(lam, d)
    return _windows(even, odd, rho1)
