"""Affine notions of a net: co-normals (eqs. 1, 3), affine normals (eq. 9), patch axes, affine maps.

Conventions follow :mod:`nodes.geometry.analysis`: f is (M, N, 3), the patch
P_ij has corners f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1}.
"""
from __future__ import annotations

import numpy as np

from ._vec import cross as _cross
from ._vec import dot as _dot
from ._vec import norm as _norm
from .analysis import _check_edges, _net, _twist_vectors
from .errors import DegenerateError, RegularityError, ShapeError, as_net, as_points, as_vector
from .types import AffineMinimalNet, TranslationalNet

__all__ = [
    "conormals",
    "affine_normals",
    "patch_axes",
    "gauss_image",
    "fit_corners",
    "affine_map_to_corners",
    "apply_affine",
    "corner_points",
]


def _patch_volumes(f: np.ndarray) -> np.ndarray:
    """det(f2 - f1, f3 - f1, f4 - f1) of eq. 3 with v1..v4 = f_ij, f_{i,j+1}, f_{i+1,j+1}, f_{i+1,j}."""
    f00, f10, f11, f01 = f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]
    return _dot(f01 - f00, _cross(f11 - f00, f10 - f00))


def conormals(f, *, rtol: float | None = 1e-7, return_orientation: bool = False):
    """Recover the co-normal (Lelievre normal) net n of an affine minimal net f (eqs. 1, 3).

    For each patch with vertices v1..v4 = f_ij, f_{i,j+1}, f_{i+1,j+1}, f_{i+1,j}
    the vertex normals are n_k = lambda (v_k - v_{k-1}) x (v_{k+1} - v_k) (eq. 1)
    with lambda = 1/sqrt(det(v2 - v1, v3 - v1, v4 - v1)) (eq. 3).  Checked
    numerically: for f = lelievre(n) one has exactly
    (v1 - v4) x (v2 - v1) = D n_ij and det(v2 - v1, v3 - v1, v4 - v1) = D^2 with
    D = det(n_ij, n_{i+1,j}, n_{i,j+1}), so eq. 3 is right as printed but only
    up to the sign of D: the square root loses it.  The sign is restored by
    continuity (neighbouring patches must give the same normal at shared
    vertices), which also handles nets that are not star-shaped (fig. 3, D
    changing sign); the remaining global sign is fixed so that D > 0 on the
    first patch.  Since lelievre(-n) = lelievre(n), this ambiguity is harmless.

    The patch volumes of a Lelievre net are D^2 > 0.  A net whose volumes are
    all negative (e.g. a mirror image) is not a Lelievre net of any real n in
    the orientation of eq. 5; it is handled as -f, i.e. then
    ``lelievre(conormals(f)) == -f`` up to translation; ``return_orientation``
    reports this sign.

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    rtol : float or None
        The up-to-four patch estimates of every n_ij must agree, and n must be
        translational, to this relative tolerance (else RegularityError: the net
        is not affine minimal).  None skips the check (least-squares fit).
    return_orientation : bool
        Also return +1 (lelievre(n) = f + c) or -1 (lelievre(n) = -f + c).

    Returns
    -------
    TranslationalNet (and the orientation, if asked)

    Raises
    ------
    DegenerateError
        A patch with zero volume (no co-normals), naming it.
    RegularityError
        Volumes of both signs, or inconsistent estimates (not affine minimal).

    Examples
    --------
    >>> from nodes.geometry.lelievre import lelievre
    >>> from nodes.geometry.translational import thomsen_type1
    >>> n = thomsen_type1(0.6, u_count=4, v_count=5)
    >>> f = lelievre(n)
    >>> g = lelievre(conormals(f))
    >>> bool(np.allclose(g - g[0, 0], f - f[0, 0]))
    True
    """
    f = _net(f)
    if f.shape[0] < 2 or f.shape[1] < 2:
        raise ShapeError(f"conormals: net needs at least 2 x 2 vertices, got {f.shape[:2]}")
    _check_edges(f)
    vol = _patch_volumes(f)
    scale = float(np.abs(vol).max())
    tiny = 1e-13 * scale
    zero = np.abs(vol) <= tiny
    if scale == 0.0 or zero.any():
        i, j = (int(k) for k in np.argwhere(zero)[0])
        raise DegenerateError(f"conormals: patch (i, j) = ({i}, {j}) is flat (volume {vol[i, j]:.3g}): no co-normals")
    pos, neg = vol > 0, vol < 0
    if pos.any() and neg.any():
        minority = neg if pos.sum() >= neg.sum() else pos
        i, j = (int(k) for k in np.argwhere(minority)[0])
        raise RegularityError(
            f"conormals: patch volumes of both signs (patch (i, j) = ({i}, {j}) has {vol[i, j]:.3g}); "
            "not a net of smoothly joined bilinear patches"
        )
    orientation = 1 if pos.all() else -1
    if orientation < 0:
        f = -f
        vol = -vol
    lam = 1.0 / np.sqrt(vol)
    f00, f10, f11, f01 = f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]
    # eq. 1 at the four corners, cyclic order v1 = f00, v2 = f01, v3 = f11, v4 = f10
    est = {
        (0, 0): _cross(f00 - f10, f01 - f00),
        (0, 1): _cross(f01 - f00, f11 - f01),
        (1, 1): _cross(f11 - f01, f10 - f11),
        (1, 0): _cross(f10 - f11, f00 - f10),
    }
    for corner in est:
        est[corner] *= lam[..., None]
    # relative signs of neighbouring patches from their estimates at a shared vertex
    P, Q = vol.shape
    sgn = np.ones((P, Q))
    if Q > 1:  # P_ij and P_{i,j+1} share f_{i,j+1}, f_{i+1,j+1}
        rel = np.sign(_dot(est[(0, 1)][:, :-1], est[(0, 0)][:, 1:]) + _dot(est[(1, 1)][:, :-1], est[(1, 0)][:, 1:]))
        sgn[:, 1:] = np.cumprod(np.where(rel == 0, 1.0, rel), axis=1)
    if P > 1:  # P_i0 and P_{i+1,0} share f_{i+1,0}, f_{i+1,1}
        rel = np.sign(_dot(est[(1, 0)][:-1, 0], est[(0, 0)][1:, 0]) + _dot(est[(1, 1)][:-1, 0], est[(0, 1)][1:, 0]))
        sgn *= np.concatenate([[1.0], np.cumprod(np.where(rel == 0, 1.0, rel))])[:, None]
    # global sign: D > 0 on the first patch, D = det(n00, n10, n01)
    n00, n10, n01 = est[(0, 0)][0, 0], est[(1, 0)][0, 0], est[(0, 1)][0, 0]
    if np.dot(n00, np.cross(n10, n01)) * sgn[0, 0] < 0:
        sgn = -sgn
    M, N = f.shape[:2]
    acc = np.zeros((M, N, 3))
    cnt = np.zeros((M, N, 1))
    for (di, dj), e in est.items():
        e *= sgn[..., None]
        acc[di : di + P, dj : dj + Q] += e
        cnt[di : di + P, dj : dj + Q] += 1.0
    n = acc / cnt
    # translational least-squares fit n_ij = u_i + v_j
    mean = n.mean(axis=(0, 1))
    u = n.mean(axis=1)
    v = n.mean(axis=0) - mean
    if rtol is not None:
        nscale = float(_norm(n).max())
        spread = 0.0
        where = (0, 0)
        for (di, dj), e in est.items():
            d = _norm(e - n[di : di + P, dj : dj + Q])
            k = np.unravel_index(int(np.argmax(d)), d.shape)
            if d[k] > spread:
                spread, where = float(d[k]), (int(k[0]) + di, int(k[1]) + dj)
        if spread > rtol * nscale:
            raise RegularityError(
                f"conormals: the patch co-normals at vertex (i, j) = {where} differ by {spread / nscale:.3g} "
                f"(relative, > rtol={rtol:g}): the net is not affine minimal (Theorem 2 fails there)"
            )
        res = _norm(n - (u[:, None] + v[None, :]))
        if res.max() > rtol * nscale:
            i, j = (int(k) for k in np.unravel_index(int(np.argmax(res)), res.shape))
            raise RegularityError(
                f"conormals: co-normal net is not translational at vertex (i, j) = ({i}, {j}) "
                f"(relative residual {res[i, j] / nscale:.3g} > rtol={rtol:g})"
            )
    out = TranslationalNet(u, v)
    return (out, orientation) if return_orientation else out


def _conormal_points(n) -> np.ndarray:
    if isinstance(n, TranslationalNet):
        return n.points
    return as_net("co-normals", n)


def affine_normals(f, n) -> np.ndarray:
    """Discrete affine normals (patch axes of length fixed by eq. 9), one per patch.

    a_ij = det(n_ij, n_{i,j+1}, n_{i+1,j})^{-1} (f_ij - f_{i+1,j} - f_{i,j+1} + f_{i+1,j+1}).

    Checked numerically: with this printed order of the determinant,
    <n, a_ij> = 1 at all four corners of P_ij (eq. 9) for f = lelievre(n); no
    misprint.

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    n : TranslationalNet or (M, N, 3) array of co-normals (same M, N)

    Returns
    -------
    (M-1, N-1, 3) float array

    Raises
    ------
    ShapeError
        If the shapes differ.
    DegenerateError
        If det(n_ij, n_{i,j+1}, n_{i+1,j}) vanishes (a singular face, fig. 3).

    Examples
    --------
    >>> from nodes.geometry.lelievre import lelievre
    >>> from nodes.geometry.translational import enneper
    >>> n = enneper(u_count=3, v_count=4)
    >>> a = affine_normals(lelievre(n), n)
    >>> bool(np.allclose(np.einsum("ijk,ijk->ij", n.points[1:, 1:], a), 1))
    True
    """
    f = _net(f)
    N_ = _conormal_points(n)
    if N_.shape != f.shape:
        raise ShapeError(f"affine_normals: co-normals have shape {N_.shape}, net has {f.shape}")
    det = _dot(N_[:-1, :-1], _cross(N_[:-1, 1:], N_[1:, :-1]))
    scale = float(_norm(N_).max()) ** 3
    bad = np.abs(det) <= 1e-14 * scale
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(f"affine_normals: det(n_ij, n_i,j+1, n_i+1,j) vanishes at face (i, j) = ({i}, {j})")
    return _twist_vectors(f) / det[..., None]


def patch_axes(f) -> np.ndarray:
    """Unit axis direction of every bilinear patch, parallel to f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}.

    Returns
    -------
    (M-1, N-1, 3) float array

    Raises
    ------
    DegenerateError
        For a parallelogram (untwisted, planar) patch, which has no axis.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(2.0), np.arange(3.0), indexing="ij")
    >>> patch_axes(np.stack([i, j, i * j], axis=-1))[0, 1].tolist()
    [0.0, 0.0, 1.0]
    """
    f = _net(f)
    _check_edges(f)
    t = _twist_vectors(f)
    tn = _norm(t)
    edge = _norm(f[1:, :-1] - f[:-1, :-1]) + _norm(f[:-1, 1:] - f[:-1, :-1])
    bad = tn <= 1e-12 * edge
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(f"patch_axes: patch (i, j) = ({i}, {j}) is a parallelogram and has no axis")
    return t / tn[..., None]


def gauss_image(n) -> np.ndarray:
    """n / |n|: the discrete Gaussian image of f (sec. 2, fig. 7).

    Parameters
    ----------
    n : TranslationalNet or (M, N, 3) array

    Examples
    --------
    >>> gauss_image(np.array([[[0, 0, 2.0], [3, 0, 0]]])).tolist()
    [[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]]
    """
    p = n.points if isinstance(n, TranslationalNet) else as_points("co-normals", n, ndim=3)
    r = _norm(p)
    bad = r == 0.0
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise DegenerateError(f"gauss_image: co-normal n at (i, j) = ({i}, {j}) is the zero vector")
    return p / r[..., None]


def _corner_points(f: np.ndarray) -> np.ndarray:
    return np.stack([f[0, 0], f[-1, 0], f[-1, -1], f[0, -1]])


def corner_points(f) -> np.ndarray:
    """The four corners of a net in the kernel's one corner order, around the boundary.

    f_{0,0}, f_{M-1,0}, f_{M-1,N-1}, f_{0,N-1} (the paper's f_11, f_M1, f_MN,
    f_1N): along the first column, then the last row, back along the last
    column.  Every function that takes four corners (or corner heights) uses
    this order: :func:`affine_map_to_corners`,
    :func:`~nodes.geometry.refine.net_from_corners_and_normals`,
    :func:`~nodes.geometry.refine.refine` (``corners=``) and
    :func:`~nodes.geometry.isotropic.vertical_axis_net` (``corner_heights``,
    the z of these points).  (The paper lists corners in other orders in
    sec. 3.4 and 4.1; only the order here is accepted.)

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet

    Returns
    -------
    (4, 3) array

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(2.0), indexing="ij")
    >>> corner_points(np.stack([i, j, 0 * i], axis=-1))[:, :2].tolist()
    [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]
    """
    return _corner_points(_net(f)).copy()


def fit_corners(source, target) -> tuple[np.ndarray, np.ndarray]:
    """The affine map x -> A x + t taking four points ``source`` to ``target``.

    A 3D affine map has 12 degrees of freedom; four points in general position
    (not coplanar) determine it uniquely.  If the source points are coplanar
    (or worse) the map is not unique: the least-squares solution closest to the
    identity is returned (A - I of minimal Frobenius norm), which keeps the
    direction normal to the source plane unchanged; targets that are not an
    affine image of the sources are then matched in the least-squares sense.

    Parameters
    ----------
    source, target : (4, 3) arrays

    Returns
    -------
    A : (3, 3) array
    t : (3,) array

    Examples
    --------
    >>> s = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 0]], float)
    >>> A, t = fit_corners(s, 2 * s + 1)
    >>> bool(np.allclose(A, 2 * np.eye(3)) and np.allclose(t, 1))
    True
    """
    p = as_points("fit_corners: source", source, ndim=2)
    q = as_points("fit_corners: target", target, ndim=2)
    if p.shape != (4, 3) or q.shape != (4, 3):
        raise ShapeError(f"fit_corners: expected two (4, 3) arrays, got {p.shape} and {q.shape}")
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    dp, dq = p - pc, q - qc
    # (dp) D^T = dq - dp, minimal-norm D; A = I + D
    D, *_ = np.linalg.lstsq(dp, dq - dp, rcond=1e-12)
    A = np.eye(3) + D.T
    return A, qc - A @ pc


def apply_affine(f, A, t=(0.0, 0.0, 0.0)):
    """x -> A x + t applied to a net (or any (..., 3) point array).

    An :class:`AffineMinimalNet` stays one: affine maps keep bilinear patches
    and smooth joins, and for det A > 0 the co-normals transform as
    n -> sqrt(det A) A^{-T} n (since (Bn) x (Bn') = det(B) B^{-T} (n x n')), so
    the pairing with eq. 5 is kept (up to translation).  For det A <= 0 the
    result carries no co-normals (None): an orientation-reversing map has no
    real co-normal net in the orientation of eq. 5.

    Examples
    --------
    >>> apply_affine(np.zeros((2, 2, 3)), 2 * np.eye(3), [1, 0, 0])[1, 1].tolist()
    [1.0, 0.0, 0.0]
    """
    A = as_points("apply_affine: A", A, ndim=2)
    if A.shape != (3, 3):
        raise ShapeError(f"apply_affine: A must be a finite (3, 3) matrix, got shape {A.shape}")
    t = as_vector("apply_affine: t", t)
    if isinstance(f, AffineMinimalNet):
        pts = as_net("net", f.points) @ A.T + t
        cn = None
        d = float(np.linalg.det(A))
        if f.conormals is not None and d > 0:
            B = np.sqrt(d) * np.linalg.inv(A).T
            cn = TranslationalNet(f.conormals.u @ B.T, f.conormals.v @ B.T)
        return AffineMinimalNet(pts, cn)
    try:
        nd = np.ndim(f)
    except (TypeError, ValueError):
        nd = 0
    p = as_points("apply_affine: points", f, ndim=max(int(nd), 1))
    return p @ A.T + t


def affine_map_to_corners(f, corners):
    """Affinely transform a net so that its four corners land on ``corners`` (sec. 3.4, 4.1).

    The corners are taken in the order f_{0,0}, f_{M-1,0}, f_{M-1,N-1}, f_{0,N-1}
    (the paper's f_11, f_M1, f_MN, f_1N), around the boundary: the order of
    :func:`corner_points` and of every corner argument of the kernel.  Affine maps keep affine minimal nets
    affine minimal (patch normals change, fig. 12).  See :func:`fit_corners` for
    coplanar corners.  Returns the same kind as ``f`` (array or AffineMinimalNet).

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> f = np.stack([i, j, i * j / 4], axis=-1)
    >>> target = [[0, 0, 0], [4, 0, 0], [4, 4, 3], [0, 4, 0]]
    >>> g = affine_map_to_corners(f, target)
    >>> g[2, 2].tolist(), g[1, 1].tolist()
    ([4.0, 4.0, 3.0], [2.0, 2.0, 0.75])
    """
    pts = f.points if isinstance(f, AffineMinimalNet) else as_net("net", f)
    A, t = fit_corners(_corner_points(pts), corners)
    return apply_affine(f, A, t)
