"""The smoothness certificates in one pass over the net (private: the public functions are in ``analysis``).

Theorem 2 / Lemma 1: the patches join C^1 iff every vertex star is planar and
every strip is conoidal.  All three certificates are computed from the same
few quantities per patch: its edges and its four corner normals (the normal
x_s x x_t of a bilinear patch is bilinear in (s, t), so along an edge it is
the linear interpolant of the two corner normals there).

The C^1 angle in closed form (Lemma 1).  Along an edge e shared by the patch
below (across edges A(t) = (1-t) A0 + t A1) and the patch above
(B(t) = (1-t) B0 + t B1), the normals are n_lo(t) = A(t) x e and
n_hi(t) = B(t) x e, both linear in t, both orthogonal to e, and

    n_lo x n_hi = -D(t) e,   D(t) = det(A(t), e, B(t)),   <n_lo, n_hi> = P(t),

so the angle between the tangent planes is theta(t) = atan2(|D(t)| |e|, P(t)).
D and P are quadratics; in the Bernstein basis (1-t)^2, 2t(1-t), t^2 their
coefficients are

    D: <L0, B0>, (<L0, B1> + <L1, B0>) / 2, <L1, B1>
    P: <L0, H0>, (<L0, H1> + <L1, H0>) / 2, <L1, H1>

with the corner normals L_k = A_k x e, H_k = B_k x e.  The end coefficients
of D are the determinants of three edges of the vertex stars at the two ends
(zero iff the star is planar, Lemma 1 (1.)); with them D is the quadratic
form lambda^2 D(1,0) + lambda mu C + mu^2 D(0,1) of the paper's proof, and
D(-1, 1) = -det(e_prev, e, e_next) is the conoidal determinant of the three
parallel edges (Lemma 1 (2.)).  When every coefficient of P is positive, the
Bernstein convex-hull property bounds the ratio, tan theta(t) <= |e| max_k
|D_k| / P_k, exactly at the ends; where the middle coefficient gives the
maximum and the bound exceeds ``EXACT_ABOVE``, and wherever a coefficient
of P is not positive (angles near or above pi/2, singular points), the
largest angle is computed exactly instead: theta is extremal at the ends, at
the roots of D'P - DP' (a quadratic: the cubic terms cancel) and at the
roots of D.  So the certificate is never below the largest angle along the
edge (to rounding), equals it wherever that is attained at an end or exceeds
``EXACT_ABOVE``, and costs the three Bernstein coefficients of D and of P
per edge (eight dot products of corner normals with edges and normals, the
two end determinants shared with the stars), with no samples.

Stars: the squared singular values of the k x 3 matrix of the unit edges
are the roots of x^3 - e1 x^2 + e2 x - e3 (e1 = k, e2 = the sum of the
squared sines of the angles between pairs of edges, e3 = the sum of the
squared determinants of triples, Cauchy-Binet).  The four determinants at a
vertex are the end coefficients of D of the four edges leaving it, and the
sines of the four corner angles are those of the corner normals, so the star
costs little beyond the C^1 pass.  Newton's method from 0 converges
monotonically to the smallest root (the cubic is concave there).

Conoidal strips: the smallest singular value of each strip's unit edges, from
the eigenvectors of the 3 x 3 Gram matrix and the residuals computed directly
(see :func:`plane_defects`).  The strips of rows are gathered from chunk to
chunk and certified many at a time; those of columns in blocks of columns
(:func:`column_strip_defects`).  A strip's defect does not depend on the
strips it is computed with.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._vec import Check, dot_into, row_chunks, sdot
from ._vec import scross_into as _cross

__all__ = ["Deferred", "certify", "column_strip_defects", "plane_defects", "EXACT_ABOVE"]

EXACT_ABOVE = 1e-12
"""A C^1 angle bound above this (radians) that the middle of the edge decides is replaced by the exact largest angle."""

_SINGULAR = 1e-14  # a normal shorter than this times |A| |e| is no tangent plane

_STRIP_BATCH = 1 << 16  # unit edges of the strips of rows certified together (1.5 MB)


class Deferred:
    """The first failure met in a pass, raised after it so that the cheapest diagnosis comes first."""

    def __init__(self):
        self.shortest = np.inf
        self.collinear: tuple[int, int] | None = None
        # the first point without tangent plane per family: (i, j, t) of the edge
        self.singular_rows: tuple[int, int, float] | None = None
        self.singular_cols: tuple[int, int, float] | None = None


# --------------------------------------------------------------------------- C1 along the edges


def _roots01(a, b, c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidates for the real roots of a t^2 + b t + c in [0, 1]: any value in [0, 1], roots where they exist."""
    disc = b * b - 4.0 * a * c
    q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
    out = []
    for r in (q / a, c / q, -c / b):  # both roots (stable form) and the root of the linear case
        out.append(np.clip(np.nan_to_num(r, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0))
    return tuple(out)


def _largest_angle(d0, dx, d2, p0, px, p2, le):
    """max over t in [0, 1] of atan2(|D(t)| sqrt(le), P(t)), D and P given by Bernstein coefficients (d1 = dx / 2)."""
    a0, a1, a2 = d0, dx - 2.0 * d0, d0 - dx + d2  # power basis
    b0, b1, b2 = p0, px - 2.0 * p0, p0 - px + p2
    s = np.sqrt(le)
    best = np.maximum(np.arctan2(np.abs(d0) * s, p0), np.arctan2(np.abs(d2) * s, p2))
    # theta is extremal where (D'P - DP') = 0 and (theta = 0 or pi) where D = 0
    for t in _roots01(a2 * b1 - a1 * b2, 2.0 * (a2 * b0 - a0 * b2), a1 * b0 - a0 * b1) + _roots01(a2, a1, a0):
        D = a0 + t * (a1 + t * a2)
        P = b0 + t * (b1 + t * b2)
        best = np.maximum(best, np.arctan2(np.abs(D) * s, P))
    return best


def _vanishing(X0, X1, scale2):
    """(mask, t) where the normal (1-t) X0 + t X1 comes within sqrt(scale2) * _SINGULAR of zero for t in [0, 1]."""
    dX = X1 - X0
    dd = sdot(dX, dX)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.nan_to_num(-sdot(X0, dX) / dd, nan=0.0), 0.0, 1.0)
    m = X0 + t * dX
    return sdot(m, m) <= _SINGULAR * _SINGULAR * scale2, t


@dataclass(slots=True)
class _Edges:
    """A block of edges of one family, as flat (3, m) views: e (the edges), A0, A1 / B0, B1 (the across edges
    below / above at the edge's two ends), L0, L1 / H0, H1 (the corner normals below / above there)."""

    e: np.ndarray
    A0: np.ndarray
    A1: np.ndarray
    B0: np.ndarray
    B1: np.ndarray
    L0: np.ndarray
    L1: np.ndarray
    H0: np.ndarray
    H1: np.ndarray


def _c1_edges(E: _Edges, le, screen: float, C: int, pad: slice, out, first: int, slot: str, bad: Deferred,
              origin: tuple[int, int]):
    """The C^1 angles of a block of edges; returns (their maximum, D0, D2).

    The block is ``le.size // C`` rows of ``C`` edges, flat; the columns
    ``pad`` (a slice) are padding (not edges) and are neutralised (D = 0, P = 1).
    ``out`` (rows, the other columns) receives the angles of columns ``first`` ..
    (None: only the maximum is computed).  ``screen``: a scale no smaller than
    |A| |B| |e|^2 of any edge of the block; a coefficient of P below 1e-14
    times it sends the edge to the exact computation, where a point without
    tangent plane is recorded in ``bad.<slot>`` with its (i, j) (``origin``
    added to the block's row and column).
    """
    m = le.size
    rows = m // C
    tmp = np.empty(m)
    d0, d2, dx, p0, p2, px = (np.empty(m) for _ in range(6))
    # one einsum pass each (dot_into): sdot's bits but for the sign of a zero, which the ratios below do not see
    # (|d| / p, and a zero p sends its edge to the exact computation, which takes sdot's own coefficients)
    dot_into(E.L0, E.B0, d0)
    dot_into(E.L1, E.B1, d2)
    dot_into(E.L0, E.B1, dx)
    dx += dot_into(E.L1, E.B0, p0)
    dot_into(E.L0, E.H1, px)
    px += dot_into(E.L1, E.H0, p0)
    dot_into(E.L0, E.H0, p0)
    dot_into(E.L1, E.H1, p2)
    for a, v in ((d0, 0.0), (d2, 0.0), (dx, 0.0), (p0, 1.0), (p2, 1.0), (px, 2.0)):
        a.reshape(rows, C)[:, pad] = v
    # every coefficient of P well above zero: no singular point, theta < pi/2, and the bound holds.  Three reductions
    # tell (the usual answer): the smallest coefficient of P is min(min p0, min p2, min px / 2) (halving is exact and
    # monotone), no array of minima; NaN (a zero edge, reported after the pass) fails the test
    screened = bool(m) and float(np.min((p0.min(), p2.min(), 0.5 * px.min()))) > _SINGULAR * screen
    if out is None and screened:  # reduced: the largest bound alone, if no edge needs more
        top = _largest_bound(d0, dx, d2, p0, px, p2, le)
        if top is not None:
            return float(np.arctan(top)), d0, d2
    # tan theta <= |e| max_k |D_k| / P_k (Bernstein), exact at the ends
    r0 = np.abs(d0)
    r0 /= p0
    r1 = np.abs(dx)
    r1 /= px
    tb = np.abs(d2)
    tb /= p2
    ends = np.maximum(r0, tb, out=r0)
    np.maximum(ends, r1, out=tb)
    tb *= np.sqrt(le, out=tmp)
    idx = None
    if m and not (screened and float(tb.max()) <= EXACT_ABOVE):
        pmin = np.minimum(p0, p2, out=tmp)
        np.minimum(pmin, np.multiply(px, 0.5, out=r1), out=pmin)
        unsafe = ~(pmin > _SINGULAR * screen)
        exact = unsafe | ((tb > EXACT_ABOVE) & (np.abs(dx) / px > ends))
        if unsafe.any():
            _record_singular(E, le, unsafe, C, slot, bad, origin)
        idx = np.flatnonzero(exact)
        c0, cx, c2, q0, qx, q2 = _coefficients(E, idx, (d0, dx, d2, p0, px, p2))
        exact_angles = _largest_angle(c0, cx, c2, q0, qx, q2, le[idx])
    if out is not None:
        np.arctan(tb.reshape(rows, C)[:, first : first + out.shape[1]], out=out)
        if idx is not None and idx.size:
            r, c = np.divmod(idx, C)
            out[r, c - first] = exact_angles
        return 0.0, d0, d2
    best = 0.0
    if idx is not None and idx.size:
        best = float(exact_angles.max())
        tb[idx] = 0.0
    return max(best, float(np.arctan(tb.max())) if m else 0.0), d0, d2


_TIE = 1e-13
"""The relative margin of :func:`_largest_bound`'s candidates (the few roundings of either form: about 1e-15)."""


def _largest_bound(d0, dx, d2, p0, px, p2, le) -> float | None:
    """The largest tan theta bound max_k |D_k| / P_k sqrt(le) of a block whose coefficients of P are all positive,
    bit for bit as :func:`_c1_edges` computes each edge's, if it is at most ``EXACT_ABOVE`` (else None: an edge may
    need the exact angle).

    Without a square root an edge: the square of the bound, max_k (D_k / P_k)^2 le (no absolute values: squares),
    is within a few roundings (relative 1e-15) of the true square, so only edges within ``_TIE`` of its largest
    value can have the largest bound; their bounds are computed as each edge's is.  Where that largest square is
    zero or near the ends of the floating-point range (underflow, overflow: the margin would not hold) it is None.
    """
    v = np.divide(d0, p0)
    v *= v
    w = np.divide(d2, p2)
    w *= w
    np.maximum(v, w, out=v)
    np.divide(dx, px, out=w)
    w *= w
    np.maximum(v, w, out=v)
    v *= le
    top = float(v.max())
    if not 1e-280 < top < 1e280:  # NaN fails too
        return None
    k = np.flatnonzero(v >= top * (1.0 - _TIE))
    bound = np.maximum(np.maximum(np.abs(d0[k]) / p0[k], np.abs(d2[k]) / p2[k]), np.abs(dx[k]) / px[k])
    bound *= np.sqrt(le[k])
    best = float(bound.max())
    return best if best <= EXACT_ABOVE else None


def _coefficients(E: _Edges, idx: np.ndarray, block):
    """d0, dx, d2, p0, px, p2 of the edges ``idx`` of a block (``block``: the six arrays, by dot_into) as sdot gives
    them: the nonzero ones are the same bits; a zero is recomputed by sdot for the sign it has there (-0 where all
    its products are -0), which the exact angle's roots see (a zero coefficient of the power basis, the sign of a
    zero denominator)."""
    got = [a[idx] for a in block]
    zero = np.flatnonzero(np.logical_or.reduce([a == 0.0 for a in got])) if idx.size else idx
    if zero.size:
        k = idx[zero]
        L0, L1, B0, B1, H0, H1 = (X[:, k] for X in (E.L0, E.L1, E.B0, E.B1, E.H0, E.H1))
        for a, v in zip(got, (sdot(L0, B0), sdot(L0, B1) + sdot(L1, B0), sdot(L1, B1),
                              sdot(L0, H0), sdot(L0, H1) + sdot(L1, H0), sdot(L1, H1))):
            a[zero] = v
    return got


def _record_singular(E: _Edges, le, mask, C: int, slot, bad, origin):
    """Record the first edge of ``mask`` along which a patch normal vanishes (relative to |A| |e| or |B| |e|)."""
    where = np.flatnonzero(mask)
    first = None
    for X0, X1, Y0, Y1 in ((E.L0, E.L1, E.A0, E.A1), (E.H0, E.H1, E.B0, E.B1)):
        Y0, Y1 = Y0[:, where], Y1[:, where]
        la = np.maximum(sdot(Y0, Y0), sdot(Y1, Y1))
        sing, t = _vanishing(X0[:, where], X1[:, where], la * le[where])
        if sing.any():
            k = int(np.argmax(sing))
            r, c = divmod(int(where[k]), C)
            cand = (r + origin[0], c + origin[1], float(t[k]) + 0.0)
            if first is None or cand[:2] < first[:2]:
                first = cand
    cur = getattr(bad, slot)
    if first is not None and (cur is None or first[:2] < cur[:2]):
        setattr(bad, slot, first)


# --------------------------------------------------------------------------- the pass


def _newton(x, e1, e2, e3, *, out=None, num=None, den=None, e1x2=None):
    """One Newton step on p(x) = x^3 - e1 x^2 + e2 x - e3: x - p(x) / p'(x) in Horner's form, one numpy pass an
    operation, into ``out`` (which may be ``x``); ``num``, ``den``: scratch of x's size, ``e1x2``: 2 e1 if kept."""
    num = np.subtract(x, e1, out=num)
    num *= x
    num += e2
    num *= x
    num -= e3
    den = np.multiply(x, 3.0, out=den)
    den -= 2.0 * e1 if e1x2 is None else e1x2
    den *= x
    den += e2
    num /= den
    return np.subtract(x, num, out=out)


def _star_defects(e1, e2, e3, C: int, first_row: int, bad: Deferred, *, e1x2=None, corners: bool = True,
                  reduce: bool = False):
    """sqrt of the smallest root of x^3 - e1 x^2 + e2 x - e3 (flat rows of C; e1: the number of edges).

    ``e1x2``: 2 e1 if the caller keeps it (the same rows of edges come chunk
    after chunk); ``corners``: whether any vertex has two edges (e1 <= 2, no
    star: its defect is 0).  With ``reduce`` the largest defect is returned, a
    float: the square root of the largest root (the same number, the square
    root being monotone and correctly rounded); when no star is far from
    planar, only the few stars that can have the largest root take the
    Newton step (:func:`_largest_star_root`), with the same arithmetic.  The
    arithmetic of every vertex is :func:`_newton`'s, computed in place: about
    19 passes, not 30.
    """
    m = e2.size
    x, num, den = np.empty(m), np.empty(m), np.empty(m)
    e2_min = float(e2.min()) if m else np.inf
    if not e2_min >= 1e-24:  # some e2 below it (or a NaN): the mask (none is collinear when its minimum is above)
        collinear = np.less(e2, 1e-24, out=np.empty(m, bool))
        if collinear.any():
            collinear &= e1 > 2
            if collinear.any():
                if bad.collinear is None:
                    a, b = divmod(int(np.argmax(collinear)), C)
                    bad.collinear = (a + first_row, b)
                e2 = np.where(collinear, 1.0, e2)
    elif reduce and m:  # the largest root alone, from the few stars that can have it
        top = _largest_star_root(e1, e2, e3, x, corners=corners, e1x2=e1x2, e2_min=e2_min)
        if top is not None:
            return float(np.sqrt(np.maximum(top, 0.0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        # a near-planar star (x << e2) is done after one step from e3 / e2; far ones go on
        _newton(np.divide(e3, e2, out=x), e1, e2, e3, out=x, num=num, den=den, e1x2=e1x2)
    far = np.greater(x, np.multiply(e2, 1e-6, out=num), out=np.empty(m, bool))
    if far.any():
        far = np.flatnonzero(far)
        xf, a1, a2, a3 = (v[far] for v in (x, np.broadcast_to(e1, (m,)), e2, e3))
        for _ in range(60):
            xn = _newton(xf, a1, a2, a3)
            if np.array_equal(xn, xf):
                break
            xf = xn
        x[far] = xf
    if corners:
        x[e1 <= 2] = 0.0
    if reduce:
        return float(np.sqrt(np.maximum(x.max(), 0.0))) if m else 0.0
    np.maximum(x, 0.0, out=x)
    return np.sqrt(x, out=x)


_NEWTON_RISE = 4.01  # e1 + a margin: one Newton step from x0 = e3 / e2 raises x0 by at most e1 x0^2 / e2 (see below)


def _largest_star_root(e1, e2, e3, x, *, corners: bool, e1x2, e2_min: float) -> float | None:
    """The largest root :func:`_star_defects` computes (before its square root), from the few stars that can
    have it; None when the screen cannot tell (then every star takes the full path).

    Its first Newton step from x0 = e3 / e2 gives x_N = x0 + (e1 x0^2 - x0^3 - (e2 x0 - e3)) / p'(x0), where
    e2 x0 - e3 is x0's rounding (|.| <= eps e3) and p'(x0) = e2 (1 - 2 e1 x0 / e2 + ...).  With r = x0 / e2
    <= 1e-6 (no star is far: the screen below) x_N lies in x0 [1 - 1e-14, 1 + 4.01 r + 1e-14] (the dozen
    roundings of the step included), so the largest x_N is that of a star whose x0 is within the factor
    (1 + 4.01 r_max + 2e-14) of the largest x0; those few take the step (the same arithmetic), the others
    none.  The screen: every x0 (NaN fails it) at most 0.99e-6 e2_min / (1 + 4.01e-6), so that no star can
    reach the far test's x_N > 1e-6 e2.
    """
    m = e2.size
    with np.errstate(invalid="ignore", divide="ignore"):
        x0 = np.divide(e3, e2, out=x)
    if corners:
        x0[e1 <= 2] = 0.0
    top0 = float(x0.max())
    if not top0 <= 0.99e-6 * e2_min / (1.0 + _NEWTON_RISE * 1e-6):
        return None
    if top0 == 0.0:  # every star planar to the last bit: each step gives 0 - 0 / p'(0) = 0
        return 0.0
    rise = 1.0 + _NEWTON_RISE * (top0 / e2_min) + 2e-14
    cand = np.flatnonzero(x0 >= top0 * (1.0 - 1e-14) / rise)
    e1c = np.broadcast_to(e1, (m,))[cand]
    with np.errstate(invalid="ignore", divide="ignore"):
        xn = _newton(x0[cand], e1c, e2[cand], e3[cand], e1x2=None if e1x2 is None else e1x2[cand])
    if corners:
        xn[e1c <= 2] = 0.0
    return float(xn.max())


def _sin2(N, ia, ib, into, w, t, assign: bool) -> None:
    """``into`` (+)= the squared sine of a corner angle, |x_s x x_t|^2 / (|x_s| |x_t|)^2 (``w``, ``t``: scratch)."""
    dot_into(N, N, w)  # a sum of squares: sdot's bits
    np.multiply(w, ia, out=w)
    if assign:
        np.multiply(w, ib, out=into)
    else:
        into += np.multiply(w, ib, out=w)


def _det2(d, wa, wb, into, w, assign: bool) -> None:
    """``into`` (+)= d^2 wa wb: a squared determinant of three unit edges (``w``: scratch)."""
    w = w[: d.size]
    np.multiply(d, d, out=w)
    w *= wa
    if assign:
        np.multiply(w, wb, out=into)
    else:
        into += np.multiply(w, wb, out=w)


def certify(f: np.ndarray, check: Check, bad: Deferred, *, star: bool, c1: bool, conoidal: bool,
            reduce: bool = False, star_rows: tuple[int, int] | None = None, chunk_rows: int | None = None):
    """Stars (R, C), C^1 angles along rows (R-2, C-1) and columns (R-1, C-2), conoidal rows (R-1,) of a net (R, C, 3).

    One pass over chunks of patch rows.  A chunk hands on to the next what its
    last patch row gives the vertex row below it (the corner normals there and
    the partial sums of the stars), so nothing is computed twice, and the sums
    of a star are made in the same order whatever the chunks.  Inside a chunk
    every quantity is a flat array of rows of C (the per-edge and per-patch
    ones padded to C), so that the neighbours (i, j+1) and (i+1, j) are flat
    slices one and C further on; the padding is neutralised where it would
    reach a result.  Only what is asked for is computed (the stars need the
    C^1 determinants, so ``star`` computes them too).  With ``reduce`` the
    maxima are returned as floats instead of the arrays.  Failures are
    recorded in ``bad``; the results are then meaningless and the caller raises.
    ``star_rows`` (r0, r1): the vertex rows whose stars are computed (the
    others' rows of the star array are left unset): ``f`` is then a band of
    a larger net, whose first and last rows lack the rows beyond them.
    ``chunk_rows``: patch rows per chunk (None: about 32k vertices, see below).
    """
    R, C = f.shape[:2]
    need_c1 = c1 or star
    out_star = None if (reduce or not star) else np.empty((R, C))
    out_rows = None if (reduce or not c1) else np.empty((max(R - 2, 0), C - 1))
    out_cols = None if (reduce or not c1) else np.empty((R - 1, max(C - 2, 0)))
    out_con = np.empty(R - 1) if conoidal else None
    top = {"star": 0.0, "c1": 0.0}
    jj = np.arange(C)
    col_edges = (jj > 0).astype(float) + (jj < C - 1)
    carry = None
    inner = (np.empty(0), np.empty(0))  # e1 and 2 e1 of the stars of inner rows, for the chunk's number of rows
    s0, s1 = (0, R) if star_rows is None else star_rows
    # the strips' unit edges are gathered chunk after chunk and certified _STRIP_BATCH edges at a time: the eigh and
    # the dozen numpy calls per call of plane_defects then serve many strips (a strip's result does not depend on
    # the strips it is computed with)
    stage = np.empty((3, max(1, _STRIP_BATCH // C) if conoidal else 0, C))
    staged = [0, 0]  # the first strip in the stage, the number of strips in it

    def flush(out: np.ndarray) -> None:
        if staged[1]:
            out[staged[0] : staged[0] + staged[1]] = plane_defects(stage[:, : staged[1]])
        staged[1] = 0

    # chunks of about 32k vertices (twice the other steps'): a chunk's few hundred numpy calls weigh less (the
    # 2000 x 2000 smoothness 6 % faster on one thread than at 16k); the bands of analysis._certify_bands on threads
    # are one chunk each (``chunk_rows``: about 130k vertices), which two threads run faster still (see there)
    if chunk_rows is None:
        chunks = row_chunks(R - 1, 2 * C, check)
    else:
        chunks = ((p, min(p + chunk_rows, R - 1)) for p in range(0, R - 1, max(1, chunk_rows)))
    for p0, p1 in chunks:
        n = p1 - p0
        Lp, Lv = n * C, (n + 1) * C  # patches (edge rows) and vertices of the chunk, flat
        g = f[p0 : p1 + 1].reshape(Lv, 3)
        # E1x[:, 1 + C + k]: the edge across from vertex k (row p0 + k // C) down; E1x[:, 1 : 1 + C]: the row above;
        # E2s[:, 1 + k]: the edge along from vertex k to k + 1 (padding at the last column); component-first
        E1x, E2s = np.empty((3, Lv + 2)), np.empty((3, Lv + 2))
        E1x[:, : 1 + C] = E1x[:, -1] = E2s[:, 0] = E2s[:, Lv:] = 0.0  # slack and the row above (if any: below)
        G = np.empty((3, Lv))
        np.copyto(G, g.T)  # the chunk's points component-first: the differences below then run on contiguous rows
        for k in range(3):
            np.subtract(G[k, C:], G[k, :-C], out=E1x[k, 1 + C : 1 + Lv])
            np.subtract(G[k, 1:], G[k, :-1], out=E2s[k, 1:Lv])
        del G
        l1x = np.empty(Lv + 2)
        l1x[: 1 + C] = l1x[-1] = 1.0
        tmp = np.empty(Lv + 2)
        dot_into(E1x[:, 1 + C : 1 + Lv], E1x[:, 1 + C : 1 + Lv], l1x[1 + C : 1 + Lv])  # squares: sdot's bits
        l2s = dot_into(E2s, E2s, np.empty(Lv + 2))
        l2s[1 : 1 + Lv].reshape(n + 1, C)[:, C - 1] = 1.0  # padding: finite and harmless
        l2s[0] = l2s[-1] = 1.0
        l1 = l1x[1 + C : 1 + C + Lp]
        l2v = l2s[1 : 1 + Lv].reshape(n + 1, C)[:, : C - 1]
        bad.shortest = min(bad.shortest, float(l1.min()), float(l2v.min()) if l2v.size else np.inf)
        if out_con is not None:  # conoidal
            E1 = E1x[:, 1 + C : 1 + C + Lp].reshape(3, n, C)
            if staged[1] + n > stage.shape[1]:
                flush(out_con)
            if n > stage.shape[1]:
                out_con[p0:p1] = plane_defects(E1 / np.sqrt(l1.reshape(n, C)))
            else:
                if not staged[1]:
                    staged[0] = p0
                np.divide(E1, np.sqrt(l1.reshape(n, C)), out=stage[:, staged[1] : staged[1] + n])
                staged[1] += n
        if not need_c1:
            continue
        if carry is not None:
            E1x[:, 1 : 1 + C], l1x[1 : 1 + C] = carry["E1"], carry["l1"]
        k0 = 0 if p0 > 0 else 1  # the first edge row of the chunk with a patch row above it
        # the corner normals x_s x x_t of the chunk's patches, patch k at 1 + k (N10x, N11x: at 1 + C + k, the
        # chunk above's last row before); the padding column is zero
        Ea, Eb = E1x[:, 1 + C : 1 + C + Lp], E1x[:, 2 + C : 2 + C + Lp]
        Et, Eu = E2s[:, 1 : 1 + Lp], E2s[:, 1 + C : 1 + C + Lp]
        N00s, N01s = np.empty((3, Lp + 2)), np.empty((3, Lp + 2))
        N10x, N11x = np.empty((3, C + Lp + 2)), np.empty((3, C + Lp + 2))
        for N in (N00s, N01s):
            N[:, 0] = N[:, -1] = 0.0
        for N in (N10x, N11x):
            N[:, : 1 + C] = N[:, -1] = 0.0
        t = tmp[:Lp]
        N00 = _cross(Ea, Et, N00s[:, 1 : 1 + Lp], t)
        N01 = _cross(Eb, Et, N01s[:, 1 : 1 + Lp], t)
        N10 = _cross(Ea, Eu, N10x[:, 1 + C : 1 + C + Lp], t)
        N11 = _cross(Eb, Eu, N11x[:, 1 + C : 1 + C + Lp], t)
        for N in (N00, N01, N10, N11):
            N.reshape(3, n, C)[:, :, C - 1] = 0.0
        if carry is not None:
            N10x[:, 1 : 1 + C], N11x[:, 1 : 1 + C] = carry["N10"], carry["N11"]
        l2max = float(l2v.max()) if l2v.size else 0.0
        screen = max(float(l1.max()), float(l1x[1 : 1 + C].max()) if carry is not None else 0.0) * l2max
        # C1 across the edges along the rows, edge rows p0 + k0 .. p1 - 1 (between patch rows i - 1 and i)
        rows = None
        if n > k0:
            a, b = 1 + k0 * C, 1 + Lp
            fam = _Edges(e=E2s[:, a:b], A0=E1x[:, a:b], A1=E1x[:, a + 1 : b + 1], B0=E1x[:, a + C : b + C],
                         B1=E1x[:, a + C + 1 : b + C + 1], L0=N10x[:, a:b], L1=N11x[:, a:b], H0=N00s[:, a:b],
                         H1=N01s[:, a:b])
            target = out_rows[p0 + k0 - 1 : p1 - 1] if out_rows is not None else None
            rows = (fam,) + _c1_edges(fam, l2s[a:b], screen, C, slice(C - 1, C), target, 0, "singular_rows", bad,
                                      (p0 + k0, 0))
            top["c1"] = max(top["c1"], rows[1])
        # C1 across the edges along the columns, edge rows p0 .. p1 - 1, columns 1 .. C-2
        cols = None
        if C > 2:
            fam = _Edges(e=E1x[:, 1 + C : 1 + C + Lp], A0=E2s[:, 0:Lp], A1=E2s[:, C : C + Lp], B0=E2s[:, 1 : 1 + Lp],
                         B1=E2s[:, 1 + C : 1 + C + Lp], L0=N01s[:, 0:Lp], L1=N11x[:, C : C + Lp],
                         H0=N00s[:, 1 : 1 + Lp], H1=N10x[:, 1 + C : 1 + C + Lp])
            target = out_cols[p0:p1] if out_cols is not None else None
            cols = (fam,) + _c1_edges(fam, l1, screen, C, slice(0, C, C - 1), target, 1, "singular_cols", bad, (p0, 0))
            top["c1"] = max(top["c1"], cols[1])
        if not star:
            carry = {"E1": E1x[:, 1 + Lp : 1 + Lp + C].copy(), "l1": l1x[1 + Lp : 1 + Lp + C].copy(),
                     "N10": N10x[:, 1 + Lp : 1 + Lp + C].copy(), "N11": N11x[:, 1 + Lp : 1 + Lp + C].copy()}
            continue
        # ---- the stars of vertex rows p0 .. p1 - 1 (flat 0 .. Lp); row p1 goes on to the next chunk
        with np.errstate(divide="ignore"):
            il1x = np.divide(1.0, l1x)
            il2s = np.divide(1.0, l2s)
        # e2, e3 of the vertex rows p0 .. p1 (flat 0 .. Lv; Lv: slack); row p0 from the chunk above.  Each patch
        # row adds to the vertex row below it first, then to its own: the same order of sums whatever the chunks
        e3, e2 = np.empty(Lv + 1), np.empty(Lv + 1)
        if carry is not None:
            e3[:C], e2[:C] = carry["e3"], carry["e2"]
        else:
            e3[:C] = e2[:C] = 0.0
        e3[Lv] = e2[Lv] = 0.0
        w = np.empty(Lp)
        i1a, i1b = il1x[1 + C : 1 + C + Lp], il1x[2 + C : 2 + C + Lp]  # 1 / |Ea|^2, 1 / |Eb|^2
        i2t, i2u = il2s[1 : 1 + Lp], il2s[1 + C : 1 + C + Lp]  # 1 / |Et|^2, 1 / |Eu|^2
        Q2 = il2s[: Lv] * il2s[1 : 1 + Lv]  # at each vertex: 1 / the squared lengths of the two edges along

        _sin2(N10, i1a, i2u, e2[C : C + Lp], w, t, True)
        _sin2(N11, i1b, i2u, e2[C + 1 : C + 1 + Lp], w, t, False)
        if cols is not None:
            _, _, d0, d2 = cols
            il_e = il1x[1 + C : 1 + C + Lp]
            _det2(d2, il_e, Q2[C : C + Lp], e3[C : C + Lp], w, True)  # D2 of a column edge: its lower vertex
            _det2(d0, il_e, Q2[:Lp], e3[:Lp], w, False)  # D0: its upper vertex
        else:
            e3[C : C + Lp] = 0.0
        _sin2(N00, i1a, i2t, e2[:Lp], w, t, False)
        _sin2(N01, i1b, i2t, e2[1 : 1 + Lp], w, t, False)
        if rows is not None:
            _, _, d0, d2 = rows
            a, b = 1 + k0 * C, 1 + Lp
            Q1 = il1x[a : b + 1] * il1x[a + C : b + C + 1]  # at vertices a-1 .. b-1: the two edges across
            il_e = il2s[a:b]
            _det2(d0, il_e, Q1[:-1], e3[a - 1 : b - 1], w, False)  # D0 of a row edge: its left vertex
            _det2(d2, il_e, Q1[1:], e3[a:b], w, False)  # D2: its right vertex
            c = dot_into(E1x[:, a + C : b + C], E1x[:, a:b], w[: b - a])  # opposite edges across (squared next)
            c *= c
            c *= Q1[:-1]
            e2[a - 1 : b - 1] -= c
            e2[a - 1 : b - 1] += 1.0
        if C > 2:
            c = dot_into(E2s[:, 1 : 1 + Lp], E2s[:, 0:Lp], w)  # opposite edges along (squared next)
            c *= c
            c *= Q2[:Lp]
            np.subtract(1.0, c, out=c)
            c.reshape(n, C)[:, [0, C - 1]] = 0.0
            e2[:Lp] += c
        q0, q1 = max(p0, s0), min(p1, s1)  # the rows of the chunk whose stars are asked for
        if q1 > q0:
            own = slice((q0 - p0) * C, (q1 - p0) * C)
            if q0 > 0:  # no vertex of row 0: every row has the edges of inner rows, kept from chunk to chunk
                if len(inner[0]) != (q1 - q0) * C:
                    inner = (np.tile(col_edges + 2.0, q1 - q0), np.tile(2.0 * (col_edges + 2.0), q1 - q0))
                e1, e1x2, corners = inner[0], inner[1], False
            else:
                rw = np.arange(q0, q1)
                e1 = (col_edges[None, :] + ((rw > 0).astype(float) + 1.0)[:, None]).reshape(-1)
                e1x2, corners = None, True
            d = _star_defects(e1, e2[own], e3[own], C, q0, bad, e1x2=e1x2, corners=corners, reduce=out_star is None)
            if out_star is None:  # reduce
                top["star"] = max(top["star"], d)
            else:
                out_star[q0:q1] = d.reshape(q1 - q0, C)
        carry = {"E1": E1x[:, 1 + Lp : 1 + Lp + C].copy(), "l1": l1x[1 + Lp : 1 + Lp + C].copy(),
                 "N10": N10x[:, 1 + Lp : 1 + Lp + C].copy(), "N11": N11x[:, 1 + Lp : 1 + Lp + C].copy(),
                 "e3": e3[Lp : Lp + C].copy(), "e2": e2[Lp : Lp + C].copy(),
                 "E2": E2s[:, 1 + Lp : 1 + Lp + C].copy(), "il2": il2s[1 + Lp : 1 + Lp + C].copy()}
    if out_con is not None:
        flush(out_con)
    if star and carry is not None and s0 <= R - 1 < s1:  # the last vertex row
        e2, e3 = carry["e2"], carry["e3"]
        if C > 2:
            E2, il2 = carry["E2"], carry["il2"]
            c = sdot(E2[:, 1:-1], E2[:, :-2])
            e2[1:-1] += 1.0 - c * c * (il2[1:-1] * il2[:-2])
        d = _star_defects(col_edges + 1.0, e2, e3, C, R - 1, bad, reduce=out_star is None)
        if out_star is None:  # reduce
            top["star"] = max(top["star"], d)
        else:
            out_star[R - 1] = d
    if reduce:
        return (top["star"] if star else None), (top["c1"] if c1 else None), out_con
    return out_star, out_rows, out_cols, out_con


# --------------------------------------------------------------------------- conoidal strips


def plane_defects(U: np.ndarray) -> np.ndarray:
    """Smallest singular value of each strip of unit vectors, U (3, S, K) -> (S,).

    The best plane normal m is the eigenvector of the smallest eigenvalue of
    the 3 x 3 Gram matrix G (its trace is K: the third diagonal entry is the
    rest).  The residuals r_k = <u_k, m> are then computed directly (the
    eigenvalue alone would square a defect of 1e-16 away), and m is refined
    by one least-squares step in the eigenbasis (t1, t2), where G is
    diagonal: the step needs <t, sum_k u_k r_k>, one more direct sum per
    component.  So an error of eigh's m (about eps lambda_3 / lambda_2) does
    not reach the defect, which is as accurate as the singular value's own
    rounding.  Sums run along contiguous rows: the same for any chunking.
    """
    S, K = U.shape[1], U.shape[2]
    if K < 3 or S == 0:
        return np.zeros(S)

    def tot(x, y):
        return np.einsum("ij,ij->i", x, y)

    G = np.empty((S, 3, 3))
    for a, b in ((0, 0), (1, 1), (0, 1), (0, 2), (1, 2)):
        G[:, a, b] = G[:, b, a] = tot(U[a], U[b])
    G[:, 2, 2] = K - G[:, 0, 0] - G[:, 1, 1]
    G[~np.isfinite(G)] = 0.0  # a zero edge (reported after the pass): keep eigh quiet
    lam, V = np.linalg.eigh(G)  # ascending: V[..., 0] is the normal m, V[..., 1:] span the plane
    m = V[:, :, 0]
    r = m[:, 0, None] * U[0] + m[:, 1, None] * U[1] + m[:, 2, None] * U[2]
    Srr = tot(r, r)
    v = np.stack([tot(U[a], r) for a in range(3)], axis=1)  # sum_k u_k r_k, (S, 3)
    Spr, Sqr = (np.einsum("si,si->s", V[:, :, k], v) for k in (1, 2))
    Spp, Sqq = lam[:, 1], lam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = np.where(Spp > 1e-12 * Sqq, -Spr / Spp, 0.0)
        x2 = np.where(Sqq > 0.0, -Sqr / Sqq, 0.0)
    Q = np.maximum(Srr + x1 * Spr + x2 * Sqr, 0.0)
    return np.sqrt(Q / (1.0 + x1 * x1 + x2 * x2))


def column_strip_defects(f: np.ndarray, check: Check) -> np.ndarray:
    """The conoidal defects of the strips between consecutive columns of a net (R, C, 3) -> (C-1,).

    Works on blocks of columns: the points of a block are transposed
    component-first (3, columns, R), a band of ``_TRANSPOSE_ROWS`` rows at a
    time (a band's rows stay in cache while they are read across), and the
    edges f_{i,j+1} - f_ij are the differences of neighbouring rows of it, so
    that every strip (i = 0..R-1) is a contiguous row summed in the same
    order whatever the block.
    """
    R, C = f.shape[:2]
    out = np.empty(C - 1)
    for j0, j1 in row_chunks(C - 1, R, check):
        n = j1 - j0
        G = np.empty((3, n + 1, R))
        for i0 in range(0, R, _TRANSPOSE_ROWS):
            i1 = min(i0 + _TRANSPOSE_ROWS, R)
            np.copyto(G[:, :, i0:i1], f[i0:i1, j0 : j1 + 1].transpose(2, 1, 0))
        E = np.subtract(G[:, 1:], G[:, :-1], out=np.empty((3, n, R)))  # as np.diff along the rows: the same bits
        del G
        length = dot_into(E.reshape(3, n * R), E.reshape(3, n * R), np.empty(n * R)).reshape(n, R)
        E /= np.sqrt(length, out=length)
        out[j0:j1] = plane_defects(E)
    return out


_TRANSPOSE_ROWS = 256  # rows of a column block transposed at a time: 256 x 33 points, 200 kB
