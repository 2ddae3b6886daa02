"""Areas of bilinear patches to a relative accuracy of 1e-9 (private: used by ``analysis``).

The patch x(s, t) = f00 + s P + t R + s t T (P = f10 - f00, R = f01 - f00,
T = f00 - f10 + f11 - f01) has x_s = P + t T and x_t = R + s T, so its normal

    N(s, t) = x_s x x_t = N0 + s a + t b,   N0 = P x R, a = P x T, b = T x R,

is *affine* in (s, t) (the s t term is T x T = 0), and the area is the
integral of |N| over the unit square.  sqrt(N . N) is analytic as long as the
imaginary part Y of N stays shorter than its real part X (then Re(N . N) > 0).
On the square |N| >= m0 = |Nc| (1 - kappa), Nc = N(1/2, 1/2),
kappa = (|a| + |b|) / (2 |Nc|), and |N| <= |Nc| (1 + kappa); in both variables
the Bernstein ellipse of parameter rho around [0, 1] reaches (rho - 1) / 2
beyond the square (real and imaginary parts together), so sqrt(N . N) is
analytic in the polyellipse of rho = 1 + 0.95 (1 - kappa) / kappa, bounded by
sqrt(5) max|N| there.  Trefethen's bound for n-point Gauss-Legendre
(64/15 M rho^-2n / (rho^2 - 1) on [-1, 1]), applied in s and in t, then gives
the order n(kappa) that reaches ``TOL`` relative to the area (>= m0): 3 x 3
points for the panels of a fine net (kappa ~ 0.003 .. 0.02), 6 x 6 at
kappa ~ 0.1.
A panel whose kappa needs more than ``N_MAX`` points (a twist near pi/2, or a
normal nearly vanishing inside) is split into four: each quarter is a
bilinear patch again, N0 + s0 a + t0 b + u (a / 2) + v (b / 2), with half the
kappa or less (after six rounds, where the normal vanishes inside the patch,
the quarters take N_MAX points).  The bound is rigorous up to rounding for
patches with a tangent plane everywhere; the tests check the result against
nested adaptive quadrature to 1e-9, from flat patches to twists beyond pi/2.
"""
from __future__ import annotations

from bisect import bisect_left

import numpy as np

from ._vec import dot_into, sdot

__all__ = ["TOL", "N_MAX", "AREA_WORK", "affine_normals", "areas", "coefficients", "corner_squares",
           "order_for", "order_span"]

TOL = 1e-9
"""Relative accuracy of every area: a bound on the quadrature error, not an estimate."""

N_MAX = 24
"""Most Gauss points per direction before a panel is split into four."""

_MAX_SPLITS = 6  # a normal that vanishes inside (no tangent plane there) stops being split here


def _bound(n: int, kappa: float) -> float:
    """The error bound of the n x n rule at ``kappa``, relative to the area (s and t together).

    For f analytic in the Bernstein ellipse E_rho with |f| <= M, the
    Chebyshev coefficients are |a_k| <= 2 M rho^-k; the n-point Gauss rule
    integrates T_k exactly for k < 2n, odd k vanish by symmetry, and for even
    k >= 2n |I(T_k) - I_n(T_k)| <= 32/15 (Trefethen), so on [-1, 1] the error
    is at most (64/15) M rho^(2 - 2n) / (rho^2 - 1); half that on [0, 1].
    """
    if kappa <= 0.0:
        return 0.0 if n >= 1 else np.inf
    if kappa >= 1.0:
        return np.inf
    rho = 1.0 + 0.95 * (1.0 - kappa) / kappa
    M_over_area = np.sqrt(5.0) * (1.0 + kappa) / (1.0 - kappa)  # max |f| on the polyellipse / m0
    return 2.0 * (32.0 / 15.0) * M_over_area / (rho * rho - 1.0) * rho ** (2.0 - 2.0 * n)


def _thresholds() -> np.ndarray:
    """The largest kappa for which n points per direction reach TOL, n = 1..N_MAX (bisection)."""
    out = np.empty(N_MAX)
    for n in range(1, N_MAX + 1):
        lo, hi = 0.0, 1.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if _bound(n, mid) <= TOL:
                lo = mid
            else:
                hi = mid
        out[n - 1] = lo
    return out


_KAPPA = _thresholds()
_RULES = {n: tuple(0.5 * v for v in np.polynomial.legendre.leggauss(n)) for n in range(1, N_MAX + 1)}
"""Gauss-Legendre points and weights for [-1/2, 1/2]."""


_KAPPA2 = _KAPPA * _KAPPA
_SPREAD2 = 2.0 * _KAPPA2  # the thresholds of (|a|^2 + |b|^2) / |Nc|^2 = 2 kappa^2 (doubling is exact: the same orders)
_SPREAD2_LIST = _SPREAD2.tolist()  # for one value at a time (bisect, not a numpy call)


def order_for(kappa: np.ndarray) -> np.ndarray:
    """Gauss points per direction for each ``kappa`` (N_MAX + 1: split the panel).

    >>> order_for(np.array([0.0, 0.003, 0.1, 0.99])).tolist()
    [1, 2, 6, 25]
    """
    return np.searchsorted(_KAPPA, kappa, side="left") + 1


def _order_for_squared(kappa2: np.ndarray) -> np.ndarray:
    return np.searchsorted(_KAPPA2, kappa2, side="left") + 1


def affine_normals(f00, f10, f01, f11) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N0, a, b) of patches given by component-first corners (3, ...): N(s, t) = N0 + s a + t b."""
    P, R = f10 - f00, f01 - f00
    T = (f00 - f10) + (f11 - f01)
    return _cross(P, R), _cross(P, T), _cross(T, R)


def _cross(a, b):
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _gauss(N0, a, b, n: int, Nc=None) -> np.ndarray:
    """The n x n Gauss-Legendre rule for the integral of |N0 + s a + t b| over the unit square, (3, k) -> (k,).

    Around the centre: N = Nc + u a + v b, u, v = x - 1/2 in +-pairs (the
    products u a, v b are computed once per pair: a negation is exact).  The
    sum runs over the points in one fixed order, so a patch's area does not
    depend on the patches it is computed with.
    """
    x, w = _RULES[n]
    if Nc is None:
        Nc = N0 + 0.5 * (a + b)
    k = N0.shape[1]
    if k * n * n <= 8192:  # few patches: all points at once, the same arithmetic and the same order of the sum
        Ni = Nc[:, :, None] + a[:, :, None] * x  # (3, k, n); a x for x < 0 is -(a |x|) exactly
        N = Ni[:, :, :, None] + (b[:, :, None] * x)[:, :, None, :]
        q = N[0] * N[0]
        q += N[1] * N[1]
        q += N[2] * N[2]
        np.sqrt(q, out=q)
        q *= w[:, None] * w[None, :]
        out = np.zeros(k)
        for i in range(n):
            for j in range(n):
                out += q[:, i, j]
        return out
    half = (n + 1) // 2  # x[i] = -x[n - 1 - i]; x[n // 2] = 0 for odd n
    A = [a * x[n - 1 - i] for i in range(half)]  # u a for u >= 0
    B = [b * x[n - 1 - j] for j in range(half)]

    out = np.zeros(k)
    Ni = np.empty_like(Nc)
    N = np.empty_like(Nc)
    q = np.empty(k)
    tmp = np.empty(k)
    for i in range(n):  # point i takes +A[n-1-i] on the positive side, -A[i] on the negative one
        vi, neg = (A[n - 1 - i], False) if n - 1 - i < half else (A[i], True)
        if x[i] == 0.0:
            Ni[...] = Nc
        elif neg:
            np.subtract(Nc, vi, out=Ni)
        else:
            np.add(Nc, vi, out=Ni)
        for j in range(n):
            vj, negj = (B[n - 1 - j], False) if n - 1 - j < half else (B[j], True)
            if x[j] == 0.0:
                N[...] = Ni
            elif negj:
                np.subtract(Ni, vj, out=N)
            else:
                np.add(Ni, vj, out=N)
            np.multiply(N[0], N[0], out=q)
            q += np.multiply(N[1], N[1], out=tmp)
            q += np.multiply(N[2], N[2], out=tmp)
            np.sqrt(q, out=q)
            q *= w[i] * w[j]
            out += q
    return out


def _orders(a, b, Nc) -> np.ndarray:
    """The Gauss points per direction of each patch (N_MAX + 1: split it), from kappa."""
    return _orders_from(sdot(a, a), sdot(b, b), sdot(Nc, Nc))


def _orders_from(aa: np.ndarray, bb: np.ndarray, cc: np.ndarray) -> np.ndarray:
    """:func:`_orders` from |a|^2, |b|^2 and |Nc|^2."""
    return _order_for_ratio(_spread_ratio(aa, bb, cc)[1])


def _kappa2(aa: np.ndarray, bb: np.ndarray, cc: np.ndarray) -> np.ndarray:
    """The squared kappa bound of every patch that picks its order (inf where it is undefined): half the ratio of
    :func:`_spread_ratio` (halving is exact)."""
    return 0.5 * _spread_ratio(aa, bb, cc)[1]


def _spread_ratio(aa: np.ndarray, bb: np.ndarray, cc: np.ndarray, out: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """(spread, ratio, top): spread = |a|^2 + |b|^2 and ratio = spread / |Nc|^2 = 2 kappa^2 of every patch (0 for a
    parallelogram, inf where it is otherwise undefined), into ``out`` (2, k) if given, and the largest ratio.

    kappa <= sqrt((|a|^2 + |b|^2) / 2) / |Nc|: no square roots, the squares are compared, against doubled
    thresholds (:func:`_order_for_ratio`).  A NaN ratio comes from 0 / 0 (a parallelogram without area) or from a
    NaN: the only patches to mend, and any of them makes the maximum NaN (one reduction instead of a mask of each
    kind).
    """
    k = len(cc)
    if out is None:
        out = np.empty((2, k))
    spread, ratio = out[0, :k], out[1, :k]
    np.add(aa, bb, out=spread)
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(spread, cc, out=ratio)
    top = float(ratio.max()) if k else 0.0
    if np.isnan(top):
        ratio[spread == 0.0] = 0.0  # a parallelogram: one point is exact (also when it has no area)
        ratio[np.isnan(ratio)] = np.inf
        top = float(ratio.max())
    return spread, ratio, top


def _order_for_ratio(ratio: np.ndarray) -> np.ndarray:
    """The Gauss points per direction of each :func:`_spread_ratio` ratio (N_MAX + 1: split)."""
    return np.searchsorted(_SPREAD2, ratio, side="left") + 1


def order_span(q6, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(spread, ratio, lo, hi) of patches with the coefficients q6 of :func:`coefficients`: :func:`_spread_ratio`
    (into ``out`` (2, k) if given) and the fewest and most Gauss points per direction among them (N_MAX + 1: split),
    the orders :func:`areas` gives, from the ratio's two extremes.
    """
    cc, _, _, aa, _, bb = q6
    spread, ratio, top = _spread_ratio(aa, bb, cc, out)
    lo, hi = (bisect_left(_SPREAD2_LIST, v) + 1 for v in (float(ratio.min()), top))  # as searchsorted
    return spread, ratio, lo, hi


QUADRATIC_MAX = 6
"""Up to this many points per direction (kappa <= 0.14) the rule runs on |N|^2 as a quadratic in (s, t)."""


QUADRATIC_WORK = 4 * (QUADRATIC_MAX // 2) + 8
"""Rows of scratch :func:`_gauss_quadratic` uses (for up to QUADRATIC_MAX points)."""


AREA_WORK = QUADRATIC_WORK + 8
"""Rows of the ``work`` of :func:`areas`: the result, and for each order in turn its patches' six coefficients
gathered, their areas and the rule's QUADRATIC_WORK rows."""


def _gauss_quadratic(q6, n: int, out: np.ndarray | None = None, work: np.ndarray | None = None,
                     root_cc: np.ndarray | None = None) -> np.ndarray:
    """The n x n rule of :func:`_gauss` from the six coefficients q6 = (cc, ca, cb, aa, ab, bb) of |N|^2, each (k,).

    Around the centre, |Nc + u a + v b|^2 = cc + 2u ca + 2v cb + u^2 aa + 2uv ab + v^2 bb
    (cc = |Nc|^2, ca = <Nc, a>, ...).  The Gauss points come in pairs +-x
    with one weight, so the four points (+-x_i, +-x_j) share cc + x_i^2 aa +
    x_j^2 bb, their cross term and their weight: under five passes per point.
    For n <= QUADRATIC_MAX, |N| >= (1 - kappa) |Nc| > 0.86 |Nc| on the
    square, so the expansion loses nothing but a few ulps (no cancellation).
    The sum runs in one fixed order.  ``out`` (k,) receives the areas;
    ``work``: scratch of at least (QUADRATIC_WORK, k); ``root_cc``: sqrt(cc)
    if the caller has it (the centre point of an odd rule: the same bits).
    """
    cc, ca, cb, aa, ab, bb = q6
    x, w = _RULES[n]
    k = len(cc)
    half = n // 2  # x[n - 1 - j] = -x[j] for j < half; x[half] = 0 for odd n
    pos = [(float(x[n - 1 - j]), float(w[n - 1 - j])) for j in range(half)]  # the positive points
    rows = 4 * half + 8
    if work is None or len(work) < rows or work.shape[1] < k:
        work = np.empty((rows, k))
    planes = iter(work[m, :k] for m in range(rows))
    Au = [np.multiply(aa, c * c, out=next(planes)) for c, _ in pos]
    for plane in Au:
        plane += cc  # cc + u^2 aa
    U = [np.multiply(ca, 2.0 * c, out=next(planes)) for c, _ in pos]  # 2u ca
    Bv = [np.multiply(bb, c * c, out=next(planes)) for c, _ in pos]  # v^2 bb
    V = [np.multiply(cb, 2.0 * c, out=next(planes)) for c, _ in pos]  # 2v cb
    A, h, p, m, s1, s2, acc, t = (next(planes) for _ in range(8))
    if out is None:
        out = np.empty(k)
    # the first group of points is written (its sum is >= +0 or NaN, so 0.0 + it would give the same bits), the
    # others added
    first = [True]

    def add(acc, weight: float) -> None:
        if first[0]:
            np.multiply(acc, weight, out=out)
            first[0] = False
        else:
            acc *= weight
            np.add(out, acc, out=out)

    for i, (ci, wi) in enumerate(pos):
        for j, (cj, wj) in enumerate(pos):  # the four points (+-x_i, +-x_j)
            np.add(Au[i], Bv[j], out=A)
            np.multiply(ab, 2.0 * ci * cj, out=h)
            np.add(A, h, out=p)  # uv > 0
            np.subtract(A, h, out=m)  # uv < 0
            np.add(U[i], V[j], out=s1)
            np.subtract(U[i], V[j], out=s2)
            np.sqrt(np.add(p, s1, out=acc), out=acc)
            acc += np.sqrt(np.subtract(p, s1, out=t), out=t)
            acc += np.sqrt(np.add(m, s2, out=t), out=t)
            acc += np.sqrt(np.subtract(m, s2, out=t), out=t)
            add(acc, wi * wj)
    if n % 2:  # the points on the axes u = 0 or v = 0, then the centre
        w0 = float(w[half])
        for i, (_, wi) in enumerate(pos):
            np.sqrt(np.add(Au[i], U[i], out=acc), out=acc)
            acc += np.sqrt(np.subtract(Au[i], U[i], out=t), out=t)
            add(acc, wi * w0)
            np.add(cc, Bv[i], out=A)
            np.sqrt(np.add(A, V[i], out=acc), out=acc)
            acc += np.sqrt(np.subtract(A, V[i], out=t), out=t)
            add(acc, wi * w0)
        centre = np.sqrt(cc, out=acc) if root_cc is None else root_cc
        if first[0]:  # n = 1
            np.multiply(centre, w0 * w0, out=out)
        else:
            out += np.multiply(centre, w0 * w0, out=acc)
    return out


def corner_squares(q6, out: np.ndarray, wide: np.ndarray | None, spread: np.ndarray | None = None
                   ) -> tuple[np.ndarray, ...]:
    """|N|^2 at the corners (s, t) = (0, 0), (1, 0), (1, 1), (0, 1) (N0, N0 + a, N0 + a + b, N0 + b) from the
    coefficients q6 of :func:`coefficients`, into ``out`` (6, k): 12 passes instead of 29 for the normals.

    At u, v = -+1/2 the quadratic form is cc + (aa + bb) / 4 + (-+ca -+cb) + uv 2 ab.  Where the quadratic rule
    applies (at most QUADRATIC_MAX points: kappa <= 0.14, |N| >= 0.86 |Nc| at the corners, see
    :func:`_gauss_quadratic`) this loses a few ulps at most; the other patches are marked True in the boolean
    ``wide`` (k,): their caller takes the corner normals themselves.  ``wide`` None: the caller knows that every
    patch takes at most QUADRATIC_MAX points (:func:`order_span`), and nothing is marked.  ``spread``: |a|^2 + |b|^2
    if the caller has it (:func:`order_span`'s, the same bits).
    """
    cc, ca, cb, aa, ab, bb = q6
    base, h, p, m, s1, s2 = out
    if spread is None:
        spread = np.add(aa, bb, out=base)
    if wide is not None:
        np.greater(spread, np.multiply(cc, _SPREAD2[QUADRATIC_MAX - 1], out=h), out=wide)  # kappa^2 bound of _orders
    np.multiply(spread, 0.25, out=base)
    base += cc
    np.multiply(ab, 0.5, out=h)
    np.add(base, h, out=p)  # u v = +1/4
    np.subtract(base, h, out=m)  # u v = -1/4
    np.add(ca, cb, out=s1)
    np.subtract(ca, cb, out=s2)
    n0 = np.subtract(p, s1, out=base)
    n1 = np.add(m, s2, out=h)
    n2 = np.add(p, s1, out=p)
    n3 = np.subtract(m, s2, out=m)
    return n0, n1, n2, n3


def coefficients(N0, a, b, Nc, out: np.ndarray | None = None, tmp: np.ndarray | None = None):
    """Nc and the six coefficients (cc, ca, cb, aa, ab, bb) of |N|^2 around the centre (see _gauss_quadratic).

    ``out`` (6, k) and ``tmp`` (k,): where to compute them, by :func:`dot_into` (the same numbers but for the sign
    of a zero ca, cb or ab, without temporaries; ``tmp`` is not needed).
    """
    if Nc is None:
        Nc = N0 + 0.5 * (a + b)
    pairs = ((Nc, Nc), (Nc, a), (Nc, b), (a, a), (a, b), (b, b))
    if out is None or tmp is None:
        return Nc, tuple(sdot(x, y) for x, y in pairs)
    return Nc, tuple(dot_into(x, y, o) for (x, y), o in zip(pairs, out))


def areas(N0: np.ndarray, a: np.ndarray, b: np.ndarray, Nc: np.ndarray | None = None, q6=None, *,
          work: np.ndarray | None = None, root_cc: np.ndarray | None = None, span=None) -> np.ndarray:
    """The integral of |N0 + s a + t b| over the unit square for each column of (3, k) arrays, to TOL relative.

    ``Nc``: N(1/2, 1/2) if already known; ``q6``: its :func:`coefficients` (six
    arrays (k,) or one (6, k)) too (a caller that also needs |Nc|^2 computes
    them once).  Patches are grouped by their order (the most common one
    over the whole block, each other on its own patches gathered); those beyond N_MAX are split into
    quarters, all the quarters of a round together (each quarter's area is a
    quarter of its own unit-square integral).  A patch's arithmetic does not
    depend on the patches it is computed with: its order alone picks the rule
    (up to QUADRATIC_MAX points the quadratic form of |N|^2, above it the
    normals themselves).  ``work``: scratch of (AREA_WORK, k), C-contiguous,
    reused by the quadratic rule (its last row holds the result, returned as a
    view of it when no patch takes more than QUADRATIC_MAX points).  ``root_cc``: sqrt(|Nc|^2) of every patch
    if the caller has it (the centre point of the odd rules on the whole block takes it: the same bits).  ``span``:
    :func:`order_span` of q6 if the caller has it (it is computed here otherwise).
    """
    k = N0.shape[1]
    if k == 0:
        return np.zeros(0)
    if q6 is None or Nc is None:  # the coefficients are those of Nc: both given, or both computed here
        Nc, q6 = coefficients(N0, a, b, Nc)
    # the orders of the extremes bound all the others (the order grows with kappa): a block of one order, the
    # usual case, needs no order per patch
    _, ratio, lo, hi = order_span(q6) if span is None else span
    if hi <= QUADRATIC_MAX:  # the usual case: every patch on the quadratic form, one group per order
        if work is None or work.shape[0] < AREA_WORK or work.shape[1] < k or not work.flags.c_contiguous:
            work = np.empty((AREA_WORK, k))
        out = work[-1, :k]
        if lo == hi:
            return _gauss_quadratic(q6, lo, out=out, work=work[:-1], root_cc=root_cc)
        # the most common order on the whole block (no gather), each other order on its own patches gathered
        # contiguous (a patch's arithmetic is the same in any block); two neighbouring orders (one wave of twist
        # crossing the block, the case of fine nets) need one comparison per patch, not an order each
        if hi == lo + 1:
            up = ratio > _SPREAD2[lo - 1]  # order hi
            main = hi if 2 * int(np.count_nonzero(up)) >= k else lo
            others = [(lo if main == hi else hi, ~up if main == hi else up)]
        else:
            order = _order_for_ratio(ratio)
            counts = np.bincount(order, minlength=hi + 1)
            main = int(counts.argmax())
            others = [(n, order == n) for n in range(lo, hi + 1) if counts[n] and n != main]
        _gauss_quadratic(q6, main, out=out, work=work[:-1], root_cc=root_cc)
        flat = work[:-1].reshape(-1)  # free again: (AREA_WORK - 1) k >= (7 + QUADRATIC_WORK) kn for any kn <= k
        for n, where in others:
            sel = np.flatnonzero(where)
            kn = len(sel)
            sub = flat[: 6 * kn].reshape(6, kn)
            if isinstance(q6, np.ndarray):  # (6, k): one gather (mode clip: numpy buffers out= under "raise")
                np.take(q6, sel, axis=1, out=sub, mode="clip")
            else:
                for c, o in zip(q6, sub):
                    np.take(c, sel, out=o, mode="clip")
            rows = flat[7 * kn : (7 + QUADRATIC_WORK) * kn].reshape(QUADRATIC_WORK, kn)
            out[sel] = _gauss_quadratic(tuple(sub), n, out=flat[6 * kn : 7 * kn], work=rows)
        return out
    order = _order_for_ratio(ratio)
    out = np.zeros(k)
    owner = np.arange(k)
    weight = np.ones(k)
    for depth in range(_MAX_SPLITS + 1):
        if depth == _MAX_SPLITS:  # no tangent plane somewhere inside: the finest quarters take N_MAX points
            order = np.minimum(order, N_MAX)
        split = order > N_MAX
        for n in np.unique(order[~split]):
            sel = np.flatnonzero(order == n)
            if n <= QUADRATIC_MAX:
                part = _gauss_quadratic(coefficients(None, a[:, sel], b[:, sel], Nc[:, sel])[1], int(n))
            else:
                part = _gauss(N0[:, sel], a[:, sel], b[:, sel], int(n), Nc[:, sel])
            np.add.at(out, owner[sel], weight[sel] * part)
        if not split.any():
            break
        sel = np.flatnonzero(split)
        ha, hb = 0.5 * a[:, sel], 0.5 * b[:, sel]
        base = N0[:, sel]
        corners = ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5))
        quarters = [base + s0 * a[:, sel] + t0 * b[:, sel] for s0, t0 in corners]
        N0 = np.concatenate(quarters, axis=1)
        a, b = np.concatenate([ha] * 4, axis=1), np.concatenate([hb] * 4, axis=1)
        owner = np.tile(owner[sel], 4)
        weight = np.tile(0.25 * weight[sel], 4)
        Nc = N0 + 0.5 * (a + b)
        order = _orders(a, b, Nc)
    return out
