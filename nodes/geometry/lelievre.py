"""The discrete Lelievre transform (paper eq. 5): translational net n -> affine minimal net f."""
from __future__ import annotations

import warnings

import numpy as np

from ._vec import Check, chunk_rows, row_chunks
from .errors import GeometryError, InputTypeError, RegularityError, SingularFacesWarning, as_vector
from .types import AffineMinimalNet, TranslationalNet

__all__ = ["lelievre", "lelievre_net", "conormal_determinants", "singular_faces", "shift_origin"]


def _check(n) -> TranslationalNet:
    if not isinstance(n, TranslationalNet):
        raise InputTypeError(f"normals: expected a TranslationalNet, got {type(n).__name__}")
    return n


def _determinant_factors(u: np.ndarray, v: np.ndarray):
    du, dv = np.diff(u, axis=0), np.diff(v, axis=0)
    left = np.concatenate([np.cross(u[:-1], du), du], axis=1)  # (M-1, 6)
    right = np.concatenate([dv, np.cross(dv, v[:-1])], axis=1)  # (N-1, 6)
    return left, np.ascontiguousarray(right.T)


def _determinants(u: np.ndarray, v: np.ndarray, rows: slice = slice(None)) -> np.ndarray:
    """det(n_ij, n_{i+1,j}, n_{i,j+1}) for n_ij = u_i + v_j (face rows ``rows``) as one small matrix product.

    det(n, n + du_i, n + dv_j) = <n, du_i x dv_j> = <u_i x du_i, dv_j> + <du_i, dv_j x v_j>.
    """
    left, right = _determinant_factors(u, v)
    return left[rows] @ right


_BOUND_COLUMNS = 64  # face columns per block of the determinants' bound


def _bounded_summary(left: np.ndarray, right: np.ndarray) -> tuple[bool, float, float] | None:
    """(True, a lower bound of the smallest |det|, an upper bound of the largest) when the bound shows one sign.

    det_ij = <left_i, right_j>; for the columns j of a block with centre c and
    radius r (the largest |right_j - c|), <left_i, right_j> lies within
    <left_i, c> +- |left_i| r (Cauchy-Schwarz), widened by 1e-9 of the scale
    for rounding.  The determinants vary smoothly along a net, so blocks of
    64 columns bound them tightly: one product of 1/64 the size instead of
    all of them.  None when a block cannot tell (the exact pass decides).
    """
    cols = right.shape[1]
    if cols == 0 or left.shape[0] == 0:
        return None
    starts = np.arange(0, cols, _BOUND_COLUMNS)
    centres = np.add.reduceat(right, starts, axis=1) / np.diff(np.r_[starts, cols])
    block = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, cols]))
    radius = np.sqrt(((right - centres[:, block]) ** 2).sum(axis=0))
    rad = np.maximum.reduceat(radius, starts)
    rad += 1e-9 * (np.sqrt((centres**2).sum(axis=0)) + rad)
    mid = left @ centres  # (faces rows, blocks)
    spread = np.sqrt((left**2).sum(axis=1))[:, None] * rad[None, :]
    lower, upper = mid - spread, mid + spread
    if lower.min() > 0.0:
        return True, float(lower.min()), float(upper.max())
    if upper.max() < 0.0:
        return True, float(-upper.max()), float(-lower.min())
    return None


def _sign_summary(u: np.ndarray, v: np.ndarray, check: Check = None) -> tuple[bool, float, float]:
    """(every face has one sign, smallest |det|, largest |det|), or bounds of the two that show the sign.

    First the bound of :func:`_bounded_summary`; if it cannot tell, two
    reductions per chunk of face rows (its smallest and largest determinant):
    when all have one sign they give the smallest and largest |det| too; when
    the signs are mixed the caller looks at the faces one by one anyway.  The
    callers only ask whether the faces are clearly of one sign and far from
    zero, so bounds give the same answers.
    """
    left, right = _determinant_factors(u, v)
    if check is not None:
        check()
    bounded = _bounded_summary(left, right)
    if bounded is not None:
        return bounded
    dmin, dmax = np.inf, -np.inf
    d = np.empty((chunk_rows(4 * right.shape[1]), right.shape[1]))
    for i0, i1 in row_chunks(left.shape[0], 4 * right.shape[1], check):
        c = np.matmul(left[i0:i1], right, out=d[: i1 - i0])
        dmin, dmax = min(dmin, float(c.min())), max(dmax, float(c.max()))
    if dmin > 0.0:
        return True, dmin, dmax
    if dmax < 0.0:
        return True, -dmax, -dmin
    return dmin == dmax == 0.0, 0.0, max(-dmin, dmax, 0.0)


def _singular(d: np.ndarray, rtol: float) -> np.ndarray:
    scale = np.abs(d).max() if d.size else 0.0
    s = np.sign(np.where(np.abs(d) <= rtol * scale, 0.0, d))
    dominant = 1.0 if (s > 0).sum() >= (s < 0).sum() else -1.0
    return np.argwhere(s != dominant)


def _warn_singular(n: TranslationalNet, stacklevel: int = 3, check: Check = None) -> None:
    one_sign, lo, hi = _sign_summary(n.u, n.v, check)
    if one_sign and not lo <= 1e-12 * hi:
        return
    d = _determinants(n.u, n.v)
    bad = _singular(d, 1e-12)
    if len(bad):
        i, j = (int(k) for k in bad[0])
        warnings.warn(
            SingularFacesWarning(
                f"lelievre: the co-normal net is not star-shaped w.r.t. the origin at {len(bad)} face(s), first "
                f"(i, j) = ({i}, {j}) (det(n_ij, n_i+1,j, n_i,j+1) = {d[i, j]:.3g}): the net has singular edges "
                "there (fig. 3); singular_faces(n) lists them",
                bad,
            ),
            stacklevel=stacklevel,
        )


def lelievre(n: TranslationalNet, origin=(0.0, 0.0, 0.0), *, warn: bool = True, check: Check = None) -> np.ndarray:
    """Discrete Lelievre equations (eq. 5), integrated in closed form.

    f_{i+1,j} - f_ij = n_ij x n_{i+1,j},  f_{i,j+1} - f_ij = n_{i,j+1} x n_ij,
    with n_ij = u_i + v_j (eq. 4).  Substituting (4) gives the closed form

        f_ij = a_i + b_j + v_j x u_i,
        a_{i+1} - a_i = u_i x u_{i+1},   b_{j+1} - b_j = v_{j+1} x v_j,

    with a_0 = b_0 = 0, so that f_00 = v_0 x u_0 + ``origin``.  The (M, N, 3)
    result is one matrix product of the (M, 7) rows (u_i, 1, a_i) with a
    (7, 3N) matrix built from the v_j, a single pass over the output.  The
    products are thin (inner dimension 7, in blocks of rows), so they are
    bound by writing the output, not by arithmetic: one OpenBLAS thread does
    them as fast as two (``benchmarks/bench_kernel.py --only blas`` measured
    1-thread / 2-thread time 0.94 on a 2000 x 2000 net with the machine
    loaded), and the thread count is left to the BLAS.

    Parameters
    ----------
    n : TranslationalNet
        The co-normal net (should be star-shaped w.r.t. the origin; see
        :func:`singular_faces`).
    origin : 3-vector
        Added to every point (the integration constant).
    warn : bool
        If True (default), a co-normal net that is not star-shaped w.r.t. the
        origin (fig. 3) issues a :class:`~nodes.geometry.errors.SingularFacesWarning`
        naming the faces (its ``faces`` attribute; the same as
        :func:`singular_faces`).  The net is returned all the same: it is an
        A-net with singular edges, not an error.
    check : callable, optional
        Called between chunks of rows (about every millisecond of work); it
        may raise to stop the computation (cancellation).  The result is the
        same bit for bit whatever the chunking.

    Returns
    -------
    (M, N, 3) float64 C-contiguous array.

    Examples
    --------
    >>> n = TranslationalNet([[1, 0, 1], [0, 1, 1]], [[0, 0, 0], [1, 1, 0]])
    >>> f = lelievre(n)
    >>> bool(np.allclose(f[1, 0] - f[0, 0], np.cross(n.points[0, 0], n.points[1, 0])))
    True
    """
    n = _check(n)
    if warn:
        _warn_singular(n, check=check)
    u, v = n.u, n.v
    M, N = u.shape[0], v.shape[0]
    a = np.zeros((M, 3))
    np.cumsum(np.cross(u[:-1], u[1:]), axis=0, out=a[1:])
    b = np.zeros((N, 3))
    np.cumsum(np.cross(v[1:], v[:-1]), axis=0, out=b[1:])
    b += as_vector("origin", origin)
    # left (M, 7): u_i, 1, a_i
    left = np.empty((M, 7))
    left[:, :3] = u
    left[:, 3] = 1.0
    left[:, 4:] = a
    # right (7, N, 3): (v_j x u)_k = sum_m W[j, k, m] u_m with W[j] = skew(v_j)
    right: np.ndarray = np.zeros((7, N, 3))  # flattened to (7, 3 N) below
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    # (v x u)_0 = vy*uz - vz*uy ; _1 = vz*ux - vx*uz ; _2 = vx*uy - vy*ux
    right[2, :, 0] = vy
    right[1, :, 0] = -vz
    right[0, :, 1] = vz
    right[2, :, 1] = -vx
    right[1, :, 2] = vx
    right[0, :, 2] = -vy
    right[3] = b
    right[4, :, 0] = 1.0
    right[5, :, 1] = 1.0
    right[6, :, 2] = 1.0
    right = right.reshape(7, 3 * N)
    f = np.empty((M, 3 * N))
    # sixteen chunks' worth of rows a product (written straight into f, no temporaries): OpenBLAS runs these
    # thin products (inner dimension 7) 1.5 x faster over 160 rows than over 10 (2000 x 2000)
    for i0, i1 in row_chunks(M, max(1, 3 * N // 16), check):
        np.matmul(left[i0:i1], right, out=f[i0:i1])
    return f.reshape(M, N, 3)


def lelievre_net(n: TranslationalNet, origin=(0.0, 0.0, 0.0), *, warn: bool = True,
                 check: Check = None) -> AffineMinimalNet:
    """:func:`lelievre` wrapped with its co-normals as an :class:`AffineMinimalNet`."""
    n = _check(n)
    if warn:
        _warn_singular(n, check=check)
    return AffineMinimalNet(lelievre(n, origin, warn=False, check=check), n)


def conormal_determinants(n: TranslationalNet) -> np.ndarray:
    """det(n_ij, n_{i+1,j}, n_{i,j+1}) per face, shape (M-1, N-1) (fig. 3).

    Computed as det(n_ij, du_i, dv_j) = <u_i x du_i, dv_j> + <du_i, dv_j x v_j>
    (n_ij = u_i + v_j, du_i = u_{i+1} - u_i, dv_j = v_{j+1} - v_j): two matrix
    products, no (M, N, 3) temporary.

    Examples
    --------
    >>> n = TranslationalNet([[0, 0, 1], [1, 0, 1]], [[0, 0, 0], [0, 1, 0]])
    >>> conormal_determinants(n).tolist()
    [[1.0]]
    """
    n = _check(n)
    return _determinants(n.u, n.v)


def singular_faces(n: TranslationalNet, *, rtol: float = 1e-12, check: Check = None) -> np.ndarray:
    """Faces of n where the net is not star-shaped w.r.t. the origin (fig. 3).

    Returns a (k, 2) int array of face indices (i, j) whose determinant
    det(n_ij, n_{i+1,j}, n_{i,j+1}) is zero or has the sign opposite to the
    majority of faces: there f has singular edges.  The determinants are
    summarised in chunks of rows first (``check`` is called between them);
    only a net with such faces has them all computed at once.
    """
    n = _check(n)
    one_sign, lo, hi = _sign_summary(n.u, n.v, check)
    if one_sign and not lo <= rtol * hi:
        return np.zeros((0, 2), dtype=np.int64)
    return _singular(conormal_determinants(n), rtol)


def shift_origin(n: TranslationalNet, vector) -> TranslationalNet:
    """n' = n + v: moving the origin of the co-normals by -v (sec. 3, fig. 8).

    The paper states that the Lelievre net of n' is f' = f + v x n.  With the
    Lelievre equations (5) as printed that is a misprint: the factor order is
    reversed along j, and what holds is

        f'_ij = f_ij + v x (u_i - v_j) + const,

    a flat net in the plane normal to v added to f (checked in the tests).
    """
    return _check(n).shifted(as_vector("vector", vector))


# --------------------------------------------------------------------------- for the constructions


def _check_star_shaped(n: TranslationalNet, who: str) -> None:
    """Raise RegularityError at the first face where n is not star-shaped w.r.t. the origin (fig. 3)."""
    d = conormal_determinants(n)
    if d.size == 0:
        return
    ref = float(np.abs(d).max())
    if ref == 0.0:
        raise RegularityError(f"{who}: every face of the co-normal net is degenerate (det = 0)")
    s = np.sign(np.where(np.abs(d) <= 1e-12 * ref, 0.0, d))
    dominant = 1.0 if (s > 0).sum() >= (s < 0).sum() else -1.0
    bad = np.argwhere(s != dominant)
    if len(bad):
        i, j = (int(k) for k in bad[0])
        raise RegularityError(
            f"{who}: the co-normal net is not star-shaped at face (i, j) = ({i}, {j}) "
            f"(det(n_ij, n_i+1,j, n_i,j+1) = {d[i, j]:.3g} against sign {dominant:+.0f} elsewhere; "
            f"{len(bad)} such face(s)): the net has singular edges there (fig. 3); "
            "pass allow_singular=True to accept it"
        )


def _finish(n: TranslationalNet, index: tuple[int, int], point: np.ndarray, who: str, allow_singular: bool):
    """Lelievre net of n translated so that f[index] = point, with the star-shape check."""
    if not allow_singular:
        _check_star_shaped(n, who)
    f = lelievre(n, warn=False)  # star shape checked above unless allowed
    f += point - f[index]
    if not np.isfinite(f).all():
        raise GeometryError(f"{who}: the construction overflowed (non-finite vertices)")
    return AffineMinimalNet(f, n)
