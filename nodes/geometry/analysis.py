"""Smoothness certificates and panel measures of nets of bilinear patches.

A net ``f`` is an (M, N, 3) array, ``f[i, j]`` = f_ij.  The bilinear patch
P_ij has the corners f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1} and the
parametrisation

    x(s, t) = (1-s)(1-t) f_ij + s(1-t) f_{i+1,j} + (1-s)t f_{i,j+1} + st f_{i+1,j+1},

s, t in [0, 1].  A *row polyline* is f_i. (i fixed), a *column polyline* is
f_.j (j fixed) (paper sec. 2).  Theorem 2 / Lemma 1: the patches join to a
C^1 surface iff (i) every vertex star is planar and (ii) the edges joining two
neighbouring net polylines are parallel to one plane (conoidal strips).

The certificates are

* :func:`star_planarity` -- (i), per vertex;
* :func:`conoidal_defect` -- (ii), per strip;
* :func:`c1_defect` -- the tangent-plane angle across every interior edge,
  computed from the exact partial derivatives of the two patches;
* :func:`smoothness` -- the maxima of the three, as floats.

Every function accepts an (M, N, 3) array or an
:class:`~nodes.geometry.types.AffineMinimalNet`.
"""
from __future__ import annotations

import numpy as np

from ._vec import Check, chunk_rows, cross, dot, norm, planes, row_chunks, scross, sdot, snorm, unit
from .errors import DegenerateError, ShapeError, as_integer, as_net
from .types import AffineMinimalNet

__all__ = [
    "star_planarity",
    "conoidal_defect",
    "c1_defect",
    "smoothness",
    "smoothness_fields",
    "ruling_angles",
    "twist",
    "warp",
    "patch_area",
    "panel_table",
]


# --------------------------------------------------------------------------- helpers


def _net(f, name: str = "net") -> np.ndarray:
    if isinstance(f, AffineMinimalNet):
        f = f.points
    return as_net(name, f)


def _scale(P: np.ndarray) -> float:
    """Diagonal of the bounding box of a component-first net (3, M, N)."""
    ext = np.array([float(P[k].max()) - float(P[k].min()) for k in range(3)])
    return float(np.sqrt((ext * ext).sum()))


def _first_zero_edge(P: np.ndarray, tol: float, name: str) -> None:
    """Raise DegenerateError for the first edge shorter than ``tol`` (edges along i first, then along j)."""
    for axis, label in ((1, "f[i+1,j] - f[i,j]"), (2, "f[i,j+1] - f[i,j]")):
        n_rows = P.shape[1] - (axis == 1)
        for i0, i1 in row_chunks(n_rows, P.shape[2]):
            g = P[:, i0 : i1 + (axis == 1)]
            e = np.diff(g, axis=axis)
            ee = sdot(e, e)
            bad = ee <= tol * tol
            if bad.any():
                a, b = (int(k) for k in np.argwhere(bad)[0])
                raise DegenerateError(
                    f"{name}: zero-length edge {label} at index (i, j) = ({a + i0}, {b}), "
                    f"length {float(np.sqrt(ee[a, b])):.3g}"
                )


def _edge_tolerance(P: np.ndarray, rtol: float = 1e-13) -> float:
    return rtol * max(_scale(P), np.finfo(float).tiny)


def _check_edges(f: np.ndarray, name: str = "net", *, rtol: float = 1e-13, check: Check = None) -> None:
    """Raise DegenerateError for the first zero-length edge (relative to the net's size)."""
    P = planes(f)
    tol = _edge_tolerance(P, rtol)
    shortest = np.inf
    for i0, i1 in row_chunks(P.shape[1], P.shape[2], check):
        g = P[:, max(i0 - 1, 0) : i1]
        for e in (g[:, 1:] - g[:, :-1], g[:, -(i1 - i0) :, 1:] - g[:, -(i1 - i0) :, :-1]):
            if e.size:
                shortest = min(shortest, float(sdot(e, e).min()))
    if shortest <= tol * tol:
        _first_zero_edge(P, tol, name)


def _magnitude(f: np.ndarray) -> float:
    return max(float(f.max()), -float(f.min())) if f.size else 0.0


def _dimensionless(f: np.ndarray) -> np.ndarray:
    """``f`` scaled by a power of two when its coordinates are huge or tiny.

    The certificates and panel ratios are invariant under uniform scaling, but
    they multiply up to about ten coordinates, which overflows float64 for
    coordinates near 1e30 (and underflows for tiny ones). A power-of-two scale
    is exact, and nets of ordinary size are returned untouched, bit for bit.
    """
    m = _magnitude(f)
    if m == 0.0 or 2.0**-32 <= m <= 2.0**32:
        return f
    return np.ldexp(f, -int(np.frexp(m)[1]))


# --------------------------------------------------------------------------- the passes


class _Deferred:
    """The first failure met in a pass, raised after it so that the cheapest diagnosis comes first."""

    def __init__(self):
        self.shortest = np.inf
        self.collinear: tuple[int, int] | None = None
        self.singular: tuple[int, int, float] | None = None


def _star_chunk(W1: np.ndarray, W2: np.ndarray, rows: np.ndarray, R: int, C: int) -> tuple[np.ndarray, np.ndarray]:
    """Star planarity of a block of vertex rows from its zero-padded unit edges.

    ``W1`` (3, r + 1, C): unit edges between consecutive rows (W1[:, k] ends
    at row k of the block), zero where the net has none; ``W2`` (3, r, C + 1):
    unit edges along the rows, zero-padded at both ends.  Returns the defects
    and the mask of stars whose edges are all collinear.

    The squared singular values s1 >= s2 >= s3 of the k x 3 matrix of the
    unit edges a, b, c, d are the roots of x^3 - e1 x^2 + e2 x - e3 with
    e1 = sum |e|^2, e2 = sum over pairs |e_k x e_l|^2 and e3 = sum over
    triples det(e_k, e_l, e_m)^2 (Cauchy-Binet).  Each is a sum of squares of
    quantities computed directly from the edges, so e3 keeps its relative
    precision however planar the star is; Newton's method from 0 converges
    monotonically to the smallest root s3 (the cubic is concave there).
    """
    a, c = W1[:, 1:], W1[:, :-1]  # to i+1 and (negated) to i-1: signs do not matter below
    b, d = W2[:, :, 1:], W2[:, :, :-1]  # to j+1 and (negated) to j-1
    ab, cd = scross(a, b), scross(c, d)
    e3 = sdot(ab, c) ** 2 + sdot(ab, d) ** 2 + sdot(a, cd) ** 2 + sdot(b, cd) ** 2
    na, nb, nc, nd = sdot(a, a), sdot(b, b), sdot(c, c), sdot(d, d)  # 1, or 0 where there is no edge
    e1 = na + nb + nc + nd
    e2 = sdot(ab, ab) + sdot(cd, cd)
    for x, y, nx, ny in ((a, c, na, nc), (a, d, na, nd), (b, c, nb, nc), (b, d, nb, nd)):
        xy = sdot(x, y)
        e2 += nx * ny - xy * xy
    cols = np.arange(C)[None, :]
    nedges = (rows < R - 1).astype(np.int8) + (rows > 0) + (cols < C - 1) + (cols > 0)
    collinear = (e2 < 1e-24) & (nedges > 2)
    e2 = np.where(collinear, 1.0, e2)
    x = e3 / e2

    def newton(x, e1, e2, e3):  # on p(x) = x^3 - e1 x^2 + e2 x - e3, from the left
        return x - (((x - e1) * x + e2) * x - e3) / ((3.0 * x - 2.0 * e1) * x + e2)

    x = newton(x, e1, e2, e3)  # a near-planar star (x << e2) is done after one step; far ones go on
    far = np.flatnonzero(x > 1e-6 * e2)
    if far.size:
        xf, a1, a2, a3 = (v.ravel()[far] for v in (x, e1, e2, e3))
        for _ in range(60):
            xn = newton(xf, a1, a2, a3)
            if np.array_equal(xn, xf):
                break
            xf = xn
        x.ravel()[far] = xf
    out = np.sqrt(np.maximum(x, 0.0))
    out[nedges <= 2] = 0.0
    return out, collinear


def _plane_defects(U: np.ndarray) -> np.ndarray:
    """Smallest singular value of each strip of unit vectors, U (3, S, K) -> (S,).

    The best plane normal is the eigenvector of the smallest eigenvalue of
    the 3 x 3 Gram matrix; the residuals <u_k, m> are then computed directly
    and refined by one least-squares step in the eigenbasis, so the defect is
    accurate to rounding even when it is 1e-16 (the Gram matrix alone squares
    it away).  Sums run along contiguous rows: the same for any chunking.
    """
    S, K = U.shape[1], U.shape[2]
    if K < 3 or S == 0:
        return np.zeros(S)

    def tot(x):
        return np.ascontiguousarray(x).sum(axis=-1)

    G = np.empty((S, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            G[:, a, b] = G[:, b, a] = tot(U[a] * U[b])
    G[~np.isfinite(G)] = 0.0  # a zero edge (reported after the pass): keep eigh quiet
    _, V = np.linalg.eigh(G)  # ascending: V[..., 0] is the normal m, V[..., 1:] span the plane
    m, t1, t2 = (V[:, :, k] for k in range(3))

    def comp(w):
        return w[:, 0, None] * U[0] + w[:, 1, None] * U[1] + w[:, 2, None] * U[2]

    r, p, q = comp(m), comp(t1), comp(t2)
    Spp, Spq, Sqq = tot(p * p), tot(p * q), tot(q * q)
    Spr, Sqr, Srr = tot(p * r), tot(q * r), tot(r * r)
    det = Spp * Sqq - Spq * Spq
    ok = np.abs(det) > 1e-12 * np.maximum(Spp * Sqq, 1e-300)
    det = np.where(ok, det, 1.0)
    x1 = np.where(ok, -(Sqq * Spr - Spq * Sqr) / det, 0.0)
    x2 = np.where(ok, -(Spp * Sqr - Spq * Spr) / det, 0.0)
    Q = np.maximum(Srr + x1 * Spr + x2 * Sqr, 0.0)
    return np.sqrt(Q / (1.0 + x1 * x1 + x2 * x2))


def _c1_chunk(E1: np.ndarray, e: np.ndarray, ts: np.ndarray, i_first: int, bad: _Deferred) -> np.ndarray:
    """Largest tangent-plane angle across the edges ``e`` (3, r, C-1) between the patches on either side.

    ``E1`` (3, r + 1, C): the edges across (from the row before to the edge's
    row, and from it to the next).  Every quantity is a polynomial in the edge
    parameter t; the angle atan2(num, den) is compared between samples as rays
    in the upper half plane, without evaluating atan2 per sample.
    """
    ee = sdot(e, e)
    lo0, lo1 = E1[:, :-1, :-1], E1[:, :-1, 1:]  # patch P_{i-1,j}: x_s at s = 1
    hi0, hi1 = E1[:, 1:, :-1], E1[:, 1:, 1:]  # patch P_{i,j}:   x_s at s = 0
    L = snorm(E1)
    nA0, nA1, nB0, nB1 = L[:-1, :-1], L[:-1, 1:], L[1:, :-1], L[1:, 1:]
    A0, B0 = lo0, hi0
    dA, dB = lo1 - lo0, hi1 - hi0
    w0, w1 = scross(e, B0), scross(e, dB)
    c0, c1, c2 = sdot(A0, w0), sdot(dA, w0) + sdot(A0, w1), sdot(dA, w1)  # det(A, e, B)
    p0, p1, p2 = sdot(A0, B0), sdot(dA, B0) + sdot(A0, dB), sdot(dA, dB)  # <A, B>
    a0, a1 = sdot(A0, e), sdot(dA, e)  # <A, e>
    b0, b1 = sdot(B0, e), sdot(dB, e)  # <B, e>
    le = np.sqrt(ee)
    bn = bd = worst = tworst = None
    for t in ts:
        # n_lo = A x e, n_hi = B x e; |n_lo x n_hi| = |det(A, e, B)| |e|
        num = np.abs(c0 + t * (c1 + t * c2)) * le
        den = (p0 + t * (p1 + t * p2)) * ee - (a0 + t * a1) * (b0 + t * b1)
        hyp2 = num * num + den * den  # = (|n_lo| |n_hi|)^2
        if bn is None:
            bn, bd, worst, tworst = num, den, hyp2, np.full(hyp2.shape, t)
            continue
        low = hyp2 < worst
        worst = np.where(low, hyp2, worst)
        tworst[low] = t
        cr = num * bd - den * bn  # > 0: the new ray has the larger angle
        up = (cr > 0) | ((cr == 0) & (den < bd))
        bn = np.where(up, num, bn)
        bd = np.where(up, den, bd)
    scale = np.maximum(nA0, nA1) * np.maximum(nB0, nB1) * ee
    sing = worst <= (1e-14 * scale) ** 2
    if bad.singular is None and sing.any():
        i, j = (int(k) for k in np.argwhere(sing)[0])
        bad.singular = (i + i_first, j, float(tworst[i, j]))
    return np.arctan2(bn, bd)


def _family_pass(G: np.ndarray, check: Check, bad: _Deferred, *, star: bool = False, samples: int = 0,
                 conoidal: bool = False, edges: bool = False):
    """One pass over the rows of a component-first net G (3, R, C), in chunks of rows.

    Computes what is asked for: the star defects (R, C), the C1 angles across
    the edges along the rows (R-2, C-1; ``samples`` points per edge), the
    conoidal defects of the strips between consecutive rows (R-1,), and (with
    ``edges``) the shortest edge.  Failures are recorded in ``bad``.
    """
    _, R, C = G.shape
    out_star = np.empty((R, C)) if star else None
    out_c1 = np.empty((max(R - 2, 0), C - 1)) if samples else None
    out_con = np.empty(R - 1) if conoidal else None
    ts = (np.linspace(0.0, 1.0, samples) if samples > 1 else np.array([0.5])) if samples else None
    for i0, i1 in row_chunks(R, C, check):
        lo, hi = max(i0 - 1, 0), min(i1 + 1, R)
        g = G[:, lo:hi]
        E1 = g[:, 1:] - g[:, :-1]  # E1[:, k]: the edges from row lo + k to lo + k + 1
        need_e2 = star or samples or edges
        if need_e2:
            gi = g[:, i0 - lo : i1 - lo]
            E2 = gi[:, :, 1:] - gi[:, :, :-1]  # the edges along the rows i0..i1-1
        if edges:
            shortest2 = float(sdot(E2, E2).min()) if E2.size else np.inf
            bad.shortest = min(bad.shortest, float(sdot(E1, E1).min()), shortest2)
        U1 = None
        if star or conoidal:
            U1 = E1 / snorm(E1)
        if star:
            rr = i1 - i0
            W1 = np.zeros((3, rr + 1, C))
            ka, kb = max(0, 1 - i0), min(rr + 1, R - i0)  # W1[:, k] ends at vertex row i0 + k
            W1[:, ka:kb] = U1[:, i0 - 1 + ka - lo : i0 - 1 + kb - lo]
            W2 = np.zeros((3, rr, C + 1))
            W2[:, :, 1:C] = E2 / snorm(E2)
            s, col = _star_chunk(W1, W2, np.arange(i0, i1)[:, None], R, C)
            out_star[i0:i1] = s
            if bad.collinear is None and col.any():
                a, b = (int(k) for k in np.argwhere(col)[0])
                bad.collinear = (a + i0, b)
        if conoidal:
            s0, s1 = i0, min(i1, R - 1)
            if s1 > s0:
                out_con[s0:s1] = _plane_defects(U1[:, s0 - lo : s1 - lo])
        if samples:
            ra, rb = max(i0, 1), min(i1, R - 1)  # interior rows of the chunk
            if rb > ra:
                out_c1[ra - 1 : rb - 1] = _c1_chunk(E1[:, ra - 1 - lo : rb - lo], E2[:, ra - i0 : rb - i0], ts, ra, bad)
    return out_star, out_c1, out_con


def _certificates(f: np.ndarray, check: Check, *, star: bool = False, samples: int = 0, conoidal: bool = False,
                  name: str = "net"):
    """star (M, N), (c1 along rows, c1 along cols), (conoidal rows, cols) of a validated net; errors in order."""
    P = planes(_dimensionless(f))
    bad = _Deferred()
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        st, c1r, conr = _family_pass(P, check, bad, star=star, samples=samples, conoidal=conoidal, edges=True)
        tol = _edge_tolerance(P)
        if bad.shortest <= tol * tol:
            _first_zero_edge(P, tol, name)
        if bad.collinear is not None:
            i, j = bad.collinear
            raise DegenerateError(f"{name}: vertex star at index (i, j) = ({i}, {j}) has collinear edges")
        c1c = conc = None
        if samples or conoidal:
            _, c1c, conc = _family_pass(P.transpose(0, 2, 1), check, bad, samples=samples, conoidal=conoidal)
    if bad.singular is not None:
        i, j, t = bad.singular
        # (i, j) index the family the edge belongs to: for the edges f_ij f_i+1,j it is (j, i) of f
        raise DegenerateError(
            f"{name}: a patch next to the edge f[i,j] f[i,j+1] at (i, j) = ({i}, {j}) "
            f"has no tangent plane at parameter t = {t:g} (singular point)"
        )
    return st, (c1r, None if c1c is None else c1c.T), (conr, conc)


# --------------------------------------------------------------------------- (i) planar stars


# --------------------------------------------------------------------------- (i) planar stars


def star_planarity(f, *, check: Check = None) -> np.ndarray:
    """Planarity defect of every vertex star (Theorem 2 (i), A-net condition).

    The defect at f_ij is the smallest singular value of the k x 3 matrix of
    the unit edge vectors leaving f_ij (k = 4 inside, 3 on the border), i.e.
    sqrt(sum_k <e_k, m>^2) for the best-fitting plane normal m: dimensionless,
    0 exactly for a planar star, sqrt(2) sin(angle / 2) ~ angle / sqrt(2) for
    one edge of four tilted out of the plane of the others.  The four corner vertices
    (two edges) always have defect 0.  It is computed from the cross-product
    vertex normal refined by one least-squares step, which is accurate to
    relative O(defect^2) and keeps planar stars at rounding level (~1e-16).

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet, M, N >= 2

    Returns
    -------
    (M, N) float array

    Raises
    ------
    DegenerateError
        For a zero-length edge or a star whose edges are all collinear,
        naming the index.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> flat = np.stack([i, j, 0 * i], axis=-1)
    >>> float(star_planarity(flat).max())
    0.0
    >>> bent = flat.copy(); bent[1, 1, 2] = 0.5
    >>> bool(star_planarity(bent)[1, 1] > 0.1)
    True
    """
    f = _net(f)
    return _certificates(f, check, star=True)[0]


# --------------------------------------------------------------------------- (ii) conoidal strips


def conoidal_defect(f, *, check: Check = None) -> tuple[np.ndarray, np.ndarray]:
    """How far each strip is from being conoidal (Theorem 2 (ii), Lemma 1 2.).

    ``rows[i]`` measures the strip between the row polylines f_i. and
    f_{i+1}.: the edges f_{i+1,j} - f_ij, j = 0..N-1, should all be parallel to
    one plane (the directing plane E^1_i).  ``cols[j]`` does the same for the
    edges f_{i,j+1} - f_ij, i = 0..M-1.  The defect is the smallest singular
    value of the stack of unit edge vectors (dimensionless; 0 iff they are
    parallel to a plane; 0 for strips of fewer than 3 edges).

    Returns
    -------
    rows : (M-1,) float array
    cols : (N-1,) float array

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> f = np.stack([i, j, i * j], axis=-1)          # a hyperbolic paraboloid
    >>> rows, cols = conoidal_defect(f)
    >>> rows.shape, cols.shape, bool(max(rows.max(), cols.max()) < 1e-12)
    ((2,), (3,), True)
    """
    f = _net(f)
    return _certificates(f, check, conoidal=True)[2]


# --------------------------------------------------------------------------- C1 across edges


def c1_defect(f, samples: int = 5, *, check: Check = None) -> tuple[np.ndarray, np.ndarray]:
    """Angle between the tangent planes of the two patches at every interior edge.

    At ``samples`` equally spaced points of each shared edge (end points
    included) the normals x_s x x_t of both bilinear patches are computed from
    their exact partial derivatives; the result is the largest angle (radians,
    in [0, pi]) between them.  Lemma 1: the angle is a quadratic form in the
    edge parameter, so it vanishes along the edge iff it vanishes at the two
    end points (planar stars) and in the middle (conoidal strip).

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    samples : int >= 1
        Points per edge (1 means the edge midpoint).

    Returns
    -------
    along_rows : (M-2, N-1) array
        ``along_rows[i-1, j]`` for the edge f_ij f_{i,j+1} (on row polyline i,
        i = 1..M-2) between the patches P_{i-1,j} and P_ij.
    along_cols : (M-1, N-2) array
        ``along_cols[i, j-1]`` for the edge f_ij f_{i+1,j} (on column polyline
        j, j = 1..N-2) between the patches P_{i,j-1} and P_ij.

    Raises
    ------
    DegenerateError
        For a zero-length edge or a patch without tangent plane at a sample.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    >>> f = np.stack([i, j, i * j], axis=-1)          # one paraboloid z = xy, cut up
    >>> rows, cols = c1_defect(f)
    >>> rows.shape, cols.shape, bool(max(rows.max(), cols.max()) < 1e-12)
    ((2, 3), (3, 2), True)
    """
    f = _net(f)
    samples = as_integer("c1_defect: samples", samples, 1, 1000)
    return _certificates(f, check, samples=samples)[1]


def smoothness(f, samples: int = 5, *, check: Check = None) -> dict[str, float]:
    """The three smoothness certificates reduced to their maxima.

    Returns
    -------
    dict
        ``star_planarity`` (max of :func:`star_planarity`), ``conoidal`` (max of
        both arrays of :func:`conoidal_defect`) and ``c1_angle`` (radians, max of
        :func:`c1_defect`), all Python floats (0.0 where there is nothing to test).

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> s = smoothness(np.stack([i, j, i * j], axis=-1))
    >>> sorted(s), all(v < 1e-12 for v in s.values())
    (['c1_angle', 'conoidal', 'star_planarity'], True)
    """
    f = _net(f)
    samples = as_integer("smoothness: samples", samples, 1, 1000)
    st, c1, con = _certificates(f, check, star=True, samples=samples, conoidal=True)

    def mx(*arrays):
        return float(max((a.max() for a in arrays if a.size), default=0.0))

    return {
        "star_planarity": mx(st),
        "conoidal": mx(*con),
        "c1_angle": mx(*c1),
    }


def smoothness_fields(f, samples: int = 5, *, check: Check = None) -> dict[str, np.ndarray]:
    """All three certificates at once, per vertex, strip and edge (one pass over the net for each family).

    Returns
    -------
    dict
        ``star`` (:func:`star_planarity`), ``conoidal_rows``,
        ``conoidal_cols`` (:func:`conoidal_defect`), ``c1_along_rows``,
        ``c1_along_cols`` (:func:`c1_defect`): the same arrays, computed
        together, with the same errors.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> d = smoothness_fields(np.stack([i, j, i * j], axis=-1))
    >>> d["star"].shape, d["c1_along_rows"].shape, d["conoidal_cols"].shape
    ((3, 4), (1, 3), (3,))
    """
    f = _net(f)
    samples = as_integer("smoothness: samples", samples, 1, 1000)
    st, (c1r, c1c), (conr, conc) = _certificates(f, check, star=True, samples=samples, conoidal=True)
    return {"star": st, "conoidal_rows": conr, "conoidal_cols": conc, "c1_along_rows": c1r, "c1_along_cols": c1c}


# --------------------------------------------------------------------------- panel measures


def _corners(f: np.ndarray):
    """f00, f10, f11, f01 of every patch: views (M-1, N-1, 3)."""
    return f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]


def _pcorners(g: np.ndarray):
    """f00, f10, f11, f01 of every patch of a component-first net: views (3, M-1, N-1)."""
    return g[:, :-1, :-1], g[:, 1:, :-1], g[:, 1:, 1:], g[:, :-1, 1:]


def _planes(f: np.ndarray) -> np.ndarray:
    """The net component-first, (3, M, N) contiguous: plane arithmetic is much faster."""
    return np.ascontiguousarray(np.moveaxis(f, -1, 0))


def _sangle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c = scross(a, b)
    return np.arctan2(np.sqrt(sdot(c, c)), sdot(a, b))


def _per_patch(f: np.ndarray, kernel, check: Check, *, ratios: bool = True) -> np.ndarray:
    """``kernel(g)`` (g: component-first rows of the net) over chunks of patch rows, concatenated.

    Every measure is local to its patch, so the chunking does not change a bit
    of the result.  ``ratios``: the measure is invariant under scaling, so the
    net is made dimensionless first (see :func:`_dimensionless`).
    """
    _check_edges(f, check=check)
    if ratios:
        f = _dimensionless(f)
    M, N = f.shape[:2]
    parts = [kernel(planes(f[i0 : i1 + 1])) for i0, i1 in row_chunks(M - 1, N, check)]
    return np.concatenate(parts) if parts else np.zeros((0, N - 1))


def _ruling_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    out = np.empty(f00.shape[1:] + (4,))
    out[..., 0] = _sangle(f10 - f00, f01 - f00)
    out[..., 1] = _sangle(f11 - f10, f00 - f10)
    out[..., 2] = _sangle(f01 - f11, f10 - f11)
    out[..., 3] = _sangle(f00 - f01, f11 - f01)
    return out


def ruling_angles(f, *, check: Check = None) -> np.ndarray:
    """Angle between the two rulings at each corner of each patch (radians, in (0, pi)).

    For P_ij the corners are ordered f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1};
    at each corner the angle is the one between the two patch edges leaving
    it (the e^1 and e^2 rulings through that corner).  Practical panels want
    it away from 0 and pi (paper sec. 2, "discrete affine and Euclidean minimal
    surfaces"); it is pi/2 everywhere for an orthogonal net.

    Returns
    -------
    (M-1, N-1, 4) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]], float)
    >>> bool(np.allclose(ruling_angles(f)[0, 0, 0], np.pi / 2))
    True
    """
    return _per_patch(_net(f), _ruling_kernel, check)


def _mean_edge(f00, f10, f11, f01) -> np.ndarray:
    return 0.25 * (norm(f10 - f00) + norm(f11 - f10) + norm(f01 - f11) + norm(f00 - f01))


def _smean_edge(g: np.ndarray) -> np.ndarray:
    """Mean edge length of every patch of a component-first net (3, M, N)."""
    e1 = g[:, 1:] - g[:, :-1]
    l1 = np.sqrt(sdot(e1, e1))
    e2 = g[:, :, 1:] - g[:, :, :-1]
    l2 = np.sqrt(sdot(e2, e2))
    return 0.25 * ((l1[:, :-1] + l1[:, 1:]) + (l2[:-1] + l2[1:]))


def _twist_vectors(f: np.ndarray) -> np.ndarray:
    """x_st = f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}, parallel to the patch axis."""
    f00, f10, f11, f01 = _corners(f)
    return (f00 - f10) + (f11 - f01)


def _twist_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    t = (f00 - f10) + (f11 - f01)
    return np.sqrt(sdot(t, t)) / _smean_edge(g)


def twist(f, *, check: Check = None) -> np.ndarray:
    """Dimensionless twist of every patch: |x_st| / mean edge length.

    x_st = f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1} is the (constant) mixed
    derivative of the bilinear patch, parallel to its axis (sec. 2).  0 for a
    parallelogram (planar, untwisted panel).

    Returns
    -------
    (M-1, N-1) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, -0.5], [0, 1, 0.5]], [[1, 0, 0.5], [1, 1, -0.5]]])
    >>> round(float(twist(f)[0, 0]), 6)   # |(0, 0, -2)| / sqrt(2)
    1.414214
    """
    return _per_patch(_net(f), _twist_kernel, check)


def _warp_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    d1, d2 = f11 - f00, f01 - f10
    c = scross(d1, d2)
    cn = np.sqrt(sdot(c, c))
    bad = cn <= 1e-14 * np.sqrt(sdot(d1, d1) * sdot(d2, d2))
    if bad.any():
        raise _ParallelDiagonals(np.argwhere(bad)[0])
    return np.abs(sdot(f10 - f00, c)) / cn / _smean_edge(g)


class _ParallelDiagonals(Exception):
    def __init__(self, where):
        self.where = where


def _warps(f: np.ndarray, check: Check) -> np.ndarray:
    M, N = f.shape[:2]
    _check_edges(f, check=check)
    g = _dimensionless(f)
    parts = []
    for i0, i1 in row_chunks(M - 1, N, check):
        try:
            parts.append(_warp_kernel(planes(g[i0 : i1 + 1])))
        except _ParallelDiagonals as exc:
            i, j = (int(k) for k in exc.where)
            raise DegenerateError(f"net: patch (i, j) = ({i + i0}, {j}) has parallel diagonals") from None
    return np.concatenate(parts)


def warp(f, *, check: Check = None) -> np.ndarray:
    """Distance between the two diagonals of every patch / mean edge length.

    The diagonal lines f_ij f_{i+1,j+1} and f_{i+1,j} f_{i,j+1} meet iff the
    quad is planar; their distance measures how skew the panel is.  It equals
    |det(f10 - f00, d1, d2)| / |d1 x d2| with the diagonal vectors d1, d2.

    Returns
    -------
    (M-1, N-1) float array

    Raises
    ------
    DegenerateError
        If the diagonals of a patch are parallel (naming the patch).

    Examples
    --------
    >>> f = np.array([[[0, 0, -0.5], [0, 1, 0.5]], [[1, 0, 0.5], [1, 1, -0.5]]])
    >>> round(float(warp(f)[0, 0]), 6)   # diagonals at z = -0.5 and z = 0.5, edges sqrt(2)
    0.707107
    """
    return _warps(_net(f), check)


def _area_weights(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(W (order^2, 4), w (order^2,)): x_s x x_t at the Gauss points from PR, PS, QR, QS, and the weights."""
    x, w = np.polynomial.legendre.leggauss(order)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    s, t = np.repeat(x, order), np.tile(x, order)
    W = np.stack([(1 - t) * (1 - s), (1 - t) * s, t * (1 - s), t * s], axis=1)
    return W, np.repeat(w, order) * np.tile(w, order)


def _area_kernel(g: np.ndarray, W: np.ndarray, wts: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    P, Q = f10 - f00, f11 - f01  # x_s = (1-t) P + t Q
    Rr, S = f01 - f00, f11 - f10  # x_t = (1-s) R + s S
    X = np.stack([scross(P, Rr), scross(P, S), scross(Q, Rr), scross(Q, S)], axis=1)  # (3, 4, r, C)
    shape = X.shape[2:]
    X = X.reshape(3, 4, -1)
    sq = 0.0
    for k in range(3):  # the normal x_s x x_t at every Gauss point: one small matrix product per component
        Ck = W @ X[k]
        sq = sq + Ck * Ck
    return (wts @ np.sqrt(sq)).reshape(shape)


def patch_area(f, order: int = 4, *, check: Check = None) -> np.ndarray:
    """Area of every bilinear patch by order x order Gauss-Legendre quadrature.

    The integrand |x_s x x_t| is the norm of a bilinear vector polynomial; the
    rule is exact for planar parallelograms and converges fast otherwise (the
    default order 4 gives ~1e-7 relative error for a patch twisted like z = xy
    on the unit square).

    Returns
    -------
    (M-1, N-1) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, 0], [0, 2, 0]], [[3, 0, 0], [3, 2, 0]]], float)
    >>> round(float(patch_area(f)[0, 0]), 12)
    6.0
    """
    f = _net(f)
    order = as_integer("patch_area: order", order, 1, 100)
    W, wts = _area_weights(order)
    return _per_patch(f, lambda g: _area_kernel(g, W, wts), check, ratios=False)


def panel_table(f, *, check: Check = None) -> dict[str, np.ndarray]:
    """A panel schedule: one row per patch, as a dict of equally long arrays.

    Keys: ``i``, ``j`` (int, patch index), ``corners`` (P, 4, 3) in the order
    f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1}, ``axis`` (P, 3) the unit axis
    direction (parallel to f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}; NaN for an
    untwisted, planar patch, which has no axis), ``twist``, ``area``,
    ``ruling_angle`` (the sharpest corner angle min(theta, pi - theta) over the
    four corners, radians) and ``warp``; patches in row-major order.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> t = panel_table(np.stack([i, j, i * j], axis=-1))
    >>> len(t["i"]), t["corners"].shape, t["axis"][0].tolist()
    (6, (6, 4, 3), [0.0, 0.0, 1.0])
    """
    f = _net(f)
    _check_edges(f, check=check)
    M, N = f.shape[:2]
    P = (M - 1) * (N - 1)
    out = {
        "i": np.repeat(np.arange(M - 1), N - 1),
        "j": np.tile(np.arange(N - 1), M - 1),
        "corners": np.empty((M - 1, N - 1, 4, 3)),
        "axis": np.empty((M - 1, N - 1, 3)),
        "twist": np.empty((M - 1, N - 1)),
        "area": np.empty((M - 1, N - 1)),
        "ruling_angle": np.empty((M - 1, N - 1)),
        "warp": np.empty((M - 1, N - 1)),
    }
    W, wts = _area_weights(4)
    g = _dimensionless(f)
    for i0, i1 in row_chunks(M - 1, 16 * N, check):
        rows = f[i0 : i1 + 1]
        f00, f10, f11, f01 = _corners(rows)
        c = out["corners"][i0:i1]
        c[:, :, 0], c[:, :, 1], c[:, :, 2], c[:, :, 3] = f00, f10, f11, f01
        tv = (f00 - f10) + (f11 - f01)
        tn = norm(tv)
        with np.errstate(invalid="ignore", divide="ignore"):
            out["axis"][i0:i1] = np.where((tn > 1e-14 * _mean_edge(f00, f10, f11, f01))[..., None],
                                          tv / tn[..., None], np.nan)
        pr = planes(rows)
        out["area"][i0:i1] = _area_kernel(pr, W, wts)
        pg = planes(g[i0 : i1 + 1])
        ang = _ruling_kernel(pg)
        out["ruling_angle"][i0:i1] = np.minimum(ang, np.pi - ang).min(axis=-1)
        out["twist"][i0:i1] = _twist_kernel(pg)
        try:
            out["warp"][i0:i1] = _warp_kernel(pg)
        except _ParallelDiagonals as exc:
            i, j = (int(k) for k in exc.where)
            raise DegenerateError(f"net: patch (i, j) = ({i + i0}, {j}) has parallel diagonals") from None
    out["corners"] = out["corners"].reshape(P, 4, 3)
    out["axis"] = out["axis"].reshape(P, 3)
    for key in ("twist", "area", "ruling_angle", "warp"):
        out[key] = out[key].reshape(P)
    return out
