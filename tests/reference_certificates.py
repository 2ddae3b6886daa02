"""The certificates and panel measures as first written (per sample, per patch).

They are the reference the faster kernel is checked against.

Kept verbatim (imports made absolute) from the kernel before it was vectorised
and chunked; the tests compare the kernel's results with these.
"""
from __future__ import annotations

import numpy as np

from nodes.geometry.errors import DegenerateError, as_integer, as_net
from nodes.geometry.types import AffineMinimalNet

__all__ = [
    "star_planarity",
    "conoidal_defect",
    "c1_defect",
    "smoothness",
    "ruling_angles",
    "twist",
    "warp",
    "patch_area",
    "panel_table",
]

# rows of vertices handled at once by the chunked per-vertex / per-patch loops
_CHUNK = 128


# --------------------------------------------------------------------------- helpers


def _net(f, name: str = "net") -> np.ndarray:
    if isinstance(f, AffineMinimalNet):
        f = f.points
    return as_net(name, f)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than np.cross for large arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _sdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product of component-first (3, ...) arrays."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _scross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of component-first (3, ...) arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(a, a))


def _scale(f: np.ndarray) -> float:
    ext = f.reshape(-1, 3).max(axis=0) - f.reshape(-1, 3).min(axis=0)
    return float(np.sqrt((ext * ext).sum()))


def _check_edges(f: np.ndarray, name: str = "net", *, rtol: float = 1e-13) -> None:
    """Raise DegenerateError for the first zero-length edge (relative to the net's size)."""
    tol = rtol * max(_scale(f), np.finfo(float).tiny)
    for g, label in ((f, "f[i+1,j] - f[i,j]"), (f.transpose(1, 0, 2), "f[i,j+1] - f[i,j]")):
        for i0 in range(0, g.shape[0] - 1, _CHUNK):
            i1 = min(i0 + _CHUNK, g.shape[0] - 1)
            e = g[i0 + 1 : i1 + 1] - g[i0:i1]
            ee = _dot(e, e)
            bad = ee <= tol * tol
            if bad.any():
                a, b = (int(k) for k in np.argwhere(bad)[0])
                i, j = (a + i0, b) if g is f else (b, a + i0)
                raise DegenerateError(
                    f"{name}: zero-length edge {label} at index (i, j) = ({i}, {j}), "
                    f"length {float(np.sqrt(ee[bad][0])):.3g}"
                )


def _dimensionless(f: np.ndarray) -> np.ndarray:
    """``f`` scaled by a power of two when its coordinates are huge or tiny.

    The certificates and panel ratios are invariant under uniform scaling, but
    they multiply up to about ten coordinates, which overflows float64 for
    coordinates near 1e30 (and underflows for tiny ones). A power-of-two scale
    is exact, and nets of ordinary size are returned untouched, bit for bit.
    """
    m = float(np.abs(f).max()) if f.size else 0.0
    if m == 0.0 or 2.0**-32 <= m <= 2.0**32:
        return f
    return np.ldexp(f, -int(np.frexp(m)[1]))


def _unit(e: np.ndarray) -> np.ndarray:
    return e / _norm(e)[..., None]


# --------------------------------------------------------------------------- (i) planar stars


def _star_rows(f: np.ndarray, i0: int, i1: int) -> np.ndarray:
    """Star planarity defect of vertex rows i0..i1-1 (edges already checked)."""
    M, N = f.shape[:2]
    lo, hi = max(i0 - 1, 0), min(i1 + 1, M)
    g = np.ascontiguousarray(np.moveaxis(f[lo:hi], -1, 0))  # (3, rows, N), components first
    r0 = i0 - lo  # row of g that is vertex row i0
    R = i1 - i0
    e1 = g[:, 1:] - g[:, :-1]
    u1 = e1 / np.sqrt(_sdot(e1, e1))
    e2 = g[:, r0 : r0 + R, 1:] - g[:, r0 : r0 + R, :-1]
    u2 = e2 / np.sqrt(_sdot(e2, e2))
    # outgoing unit edges a (to i+1), b (to j+1), c (to i-1), d (to j-1); zero where absent
    A = np.zeros((3, R, N))
    C = np.zeros((3, R, N))
    ka = min(R, u1.shape[1] - r0)  # vertex rows that have an edge to i+1
    A[:, :ka] = u1[:, r0 : r0 + ka]
    kc = 1 if r0 == 0 else 0  # the first row of the net has no edge to i-1
    C[:, kc:] = -u1[:, r0 - 1 + kc : r0 - 1 + R]
    B = np.zeros((3, R, N))
    D = np.zeros((3, R, N))
    B[:, :, :-1] = u2
    D[:, :, 1:] = -u2
    m = _scross(A, B) + _scross(B, C) + _scross(C, D) + _scross(D, A)
    mn = np.sqrt(_sdot(m, m))
    rows = np.arange(i0, i1)[:, None]
    cols = np.arange(N)[None, :]
    nedges = (rows < M - 1).astype(int) + (rows > 0) + (cols < N - 1) + (cols > 0)
    bad = (mn < 1e-12) & (nedges > 2)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(f"net: vertex star at index (i, j) = ({i + i0}, {j}) has collinear edges")
    mn[mn == 0] = 1.0
    m /= mn
    # an in-plane unit vector t1 from the edge to i+1 (to i-1 on the last row), t2 = m x t1
    E0 = np.where((rows < M - 1)[None], A, -C)
    t1 = E0 - _sdot(E0, m) * m
    t1 /= np.maximum(np.sqrt(_sdot(t1, t1)), 1e-300)
    t2 = _scross(m, t1)
    # least squares: min over w = m + x1 t1 + x2 t2 of sum <e_k, w>^2 / |w|^2
    Spp = Spq = Sqq = Spr = Sqr = 0.0
    pqr = []
    for E in (A, B, C, D):
        p, q, r = _sdot(E, t1), _sdot(E, t2), _sdot(E, m)
        pqr.append((p, q, r))
        Spp = Spp + p * p
        Spq = Spq + p * q
        Sqq = Sqq + q * q
        Spr = Spr + p * r
        Sqr = Sqr + q * r
    det = Spp * Sqq - Spq * Spq
    det = np.where(np.abs(det) < 1e-300, 1.0, det)
    x1 = -(Sqq * Spr - Spq * Sqr) / det
    x2 = -(Spp * Sqr - Spq * Spr) / det
    Q = 0.0
    for p, q, r in pqr:
        res = r + x1 * p + x2 * q
        Q = Q + res * res
    out = np.sqrt(Q / (1.0 + x1 * x1 + x2 * x2))
    out[nedges <= 2] = 0.0
    return out


def _star_planarity(f: np.ndarray) -> np.ndarray:
    M = f.shape[0]
    return np.concatenate([_star_rows(f, i0, min(i0 + _CHUNK, M)) for i0 in range(0, M, _CHUNK)])


def star_planarity(f) -> np.ndarray:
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
    _check_edges(f)
    f = _dimensionless(f)
    return _star_planarity(f)


# --------------------------------------------------------------------------- (ii) conoidal strips


def _plane_defect_rows(U: np.ndarray) -> np.ndarray:
    """Smallest singular value of each (K, 3) stack of unit vectors in U (S, K, 3)."""
    if U.shape[1] < 3:
        return np.zeros(U.shape[0])
    return np.linalg.svd(U, compute_uv=False)[:, -1]


def _conoidal_family(g: np.ndarray) -> np.ndarray:
    M = g.shape[0]
    parts = []
    for i0 in range(0, M - 1, _CHUNK):
        i1 = min(i0 + _CHUNK, M - 1)
        parts.append(_plane_defect_rows(_unit(g[i0 + 1 : i1 + 1] - g[i0:i1])))
    return np.concatenate(parts)


def _conoidal(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _conoidal_family(f), _conoidal_family(f.transpose(1, 0, 2))


def conoidal_defect(f) -> tuple[np.ndarray, np.ndarray]:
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
    _check_edges(f)
    f = _dimensionless(f)
    return _conoidal(f)


# --------------------------------------------------------------------------- C1 across edges


def _c1_family(f: np.ndarray, samples: int) -> np.ndarray:
    """Max tangent-plane angle across the interior edges f_ij f_{i,j+1}, i = 1..M-2."""
    M, N = f.shape[:2]
    out = np.zeros((max(M - 2, 0), N - 1))
    if M < 3:
        return out
    ts = np.linspace(0.0, 1.0, samples) if samples > 1 else np.array([0.5])
    for i0 in range(1, M - 1, _CHUNK):
        i1 = min(i0 + _CHUNK, M - 1)
        # components first (3, rows, N): contiguous planes make the arithmetic fast
        g = np.ascontiguousarray(np.moveaxis(f[i0 - 1 : i1 + 1], -1, 0))
        E1 = g[:, 1:] - g[:, :-1]  # (3, R+1, N) edges along i
        e = g[:, 1:-1, 1:] - g[:, 1:-1, :-1]  # (3, R, N-1) the shared edges
        ee = _sdot(e, e)
        lo0, lo1 = E1[:, :-1, :-1], E1[:, :-1, 1:]  # patch P_{i-1,j}: x_s at s = 1
        hi0, hi1 = E1[:, 1:, :-1], E1[:, 1:, 1:]  # patch P_{i,j}:   x_s at s = 0
        L = np.sqrt(_sdot(E1, E1))
        nA0, nA1, nB0, nB1 = L[:-1, :-1], L[:-1, 1:], L[1:, :-1], L[1:, 1:]
        # A(t) = A0 + t dA, B(t) = B0 + t dB: every quantity below is a polynomial in t
        A0, B0 = lo0, hi0
        dA, dB = lo1 - lo0, hi1 - hi0
        w0, w1 = _scross(e, B0), _scross(e, dB)
        c0, c1, c2 = _sdot(A0, w0), _sdot(dA, w0) + _sdot(A0, w1), _sdot(dA, w1)  # det(A, e, B)
        p0, p1, p2 = _sdot(A0, B0), _sdot(dA, B0) + _sdot(A0, dB), _sdot(dA, dB)  # <A, B>
        a0, a1 = _sdot(A0, e), _sdot(dA, e)  # <A, e>
        b0, b1 = _sdot(B0, e), _sdot(dB, e)  # <B, e>
        le = np.sqrt(ee)
        # the largest angle atan2(num, den) over the samples, compared as rays in the upper
        # half plane (num >= 0) without evaluating atan2 per sample
        bn = bd = None
        worst = None  # smallest (|n_lo| |n_hi|)^2 over the samples, for the singularity check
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
        bad = worst <= (1e-14 * scale) ** 2
        if bad.any():
            i, j = (int(k) for k in np.argwhere(bad)[0])
            raise DegenerateError(
                f"net: a patch next to the edge f[i,j] f[i,j+1] at (i, j) = ({i + i0}, {j}) "
                f"has no tangent plane at parameter t = {tworst[i, j]:g} (singular point)"
            )
        best = np.arctan2(bn, bd)
        out[i0 - 1 : i1 - 1] = best
    return out


def _c1(f: np.ndarray, samples: int) -> tuple[np.ndarray, np.ndarray]:
    along_rows = _c1_family(f, samples)
    along_cols = _c1_family(f.transpose(1, 0, 2), samples).T
    return along_rows, along_cols


def c1_defect(f, samples: int = 5) -> tuple[np.ndarray, np.ndarray]:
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
    _check_edges(f)
    f = _dimensionless(f)
    return _c1(f, samples)


def smoothness(f, samples: int = 5) -> dict[str, float]:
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
    _check_edges(f)
    f = _dimensionless(f)

    def mx(*arrays):
        return float(max((a.max() for a in arrays if a.size), default=0.0))

    return {
        "star_planarity": mx(_star_planarity(f)),
        "conoidal": mx(*_conoidal(f)),
        "c1_angle": mx(*_c1(f, samples)),
    }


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
    c = _scross(a, b)
    return np.arctan2(np.sqrt(_sdot(c, c)), _sdot(a, b))


def ruling_angles(f) -> np.ndarray:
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
    f = _net(f)
    _check_edges(f)
    f = _dimensionless(f)
    g = _planes(f)
    f00, f10, f11, f01 = _pcorners(g)
    out = np.empty(f00.shape[1:] + (4,))
    out[..., 0] = _sangle(f10 - f00, f01 - f00)
    out[..., 1] = _sangle(f11 - f10, f00 - f10)
    out[..., 2] = _sangle(f01 - f11, f10 - f11)
    out[..., 3] = _sangle(f00 - f01, f11 - f01)
    return out


def _mean_edge(f00, f10, f11, f01) -> np.ndarray:
    return 0.25 * (_norm(f10 - f00) + _norm(f11 - f10) + _norm(f01 - f11) + _norm(f00 - f01))


def _smean_edge(g: np.ndarray) -> np.ndarray:
    """Mean edge length of every patch of a component-first net (3, M, N)."""
    e1 = g[:, 1:] - g[:, :-1]
    l1 = np.sqrt(_sdot(e1, e1))
    e2 = g[:, :, 1:] - g[:, :, :-1]
    l2 = np.sqrt(_sdot(e2, e2))
    return 0.25 * ((l1[:, :-1] + l1[:, 1:]) + (l2[:-1] + l2[1:]))


def _twist_vectors(f: np.ndarray) -> np.ndarray:
    """x_st = f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}, parallel to the patch axis."""
    f00, f10, f11, f01 = _corners(f)
    return (f00 - f10) + (f11 - f01)


def twist(f) -> np.ndarray:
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
    f = _net(f)
    _check_edges(f)
    f = _dimensionless(f)
    g = _planes(f)
    f00, f10, f11, f01 = _pcorners(g)
    t = (f00 - f10) + (f11 - f01)
    return np.sqrt(_sdot(t, t)) / _smean_edge(g)


def warp(f) -> np.ndarray:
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
    f = _net(f)
    _check_edges(f)
    f = _dimensionless(f)
    g = _planes(f)
    f00, f10, f11, f01 = _pcorners(g)
    d1, d2 = f11 - f00, f01 - f10
    c = _scross(d1, d2)
    cn = np.sqrt(_sdot(c, c))
    bad = cn <= 1e-14 * np.sqrt(_sdot(d1, d1) * _sdot(d2, d2))
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(f"net: patch (i, j) = ({i}, {j}) has parallel diagonals")
    return np.abs(_sdot(f10 - f00, c)) / cn / _smean_edge(g)


def patch_area(f, order: int = 4) -> np.ndarray:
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
    _check_edges(f)
    x, w = np.polynomial.legendre.leggauss(order)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    f00, f10, f11, f01 = _corners(f)
    P, Q = f10 - f00, f11 - f01  # x_s = (1-t) P + t Q
    R, S = f01 - f00, f11 - f10  # x_t = (1-s) R + s S
    PR, PS, QR, QS = _cross(P, R), _cross(P, S), _cross(Q, R), _cross(Q, S)
    area = np.zeros(f00.shape[:2])
    for s, ws in zip(x, w):
        for t, wt in zip(x, w):
            C = (1 - t) * (1 - s) * PR + (1 - t) * s * PS + t * (1 - s) * QR + t * s * QS
            area += (ws * wt) * _norm(C)
    return area


def panel_table(f) -> dict[str, np.ndarray]:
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
    _check_edges(f)
    M, N = f.shape[:2]
    ii, jj = np.meshgrid(np.arange(M - 1), np.arange(N - 1), indexing="ij")
    f00, f10, f11, f01 = _corners(f)
    corners = np.stack([f00, f10, f11, f01], axis=2).reshape(-1, 4, 3)
    tv = _twist_vectors(f)
    tn = _norm(tv)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where((tn > 1e-14 * _mean_edge(f00, f10, f11, f01))[..., None], tv / tn[..., None], np.nan)
    ang = ruling_angles(f)
    sharp = np.minimum(ang, np.pi - ang).min(axis=-1)
    return {
        "i": ii.ravel(),
        "j": jj.ravel(),
        "corners": corners,
        "axis": axis.reshape(-1, 3),
        "twist": twist(f).ravel(),
        "area": patch_area(f).ravel(),
        "ruling_angle": sharp.ravel(),
        "warp": warp(f).ravel(),
    }
