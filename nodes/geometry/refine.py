"""Affine minimal nets by refinement (sec. 3.4, fig. 12).

A coarse 3 x 3 net is fixed by its four corners and the normal directions
along its diagonal (:func:`net_from_corners_and_normals`); it is refined by
refining the generating polylines of its co-normal net with the 4-point scheme
and applying the Lelievre transform again (:func:`refine`), optionally followed
by the affine map that puts the corners back.
"""
from __future__ import annotations

import numpy as np

from .affine import affine_map_to_corners
from .curves import subdivide_4pt
from .errors import GeometryError, RegularityError, ShapeError, as_integer, as_points, as_real
from .lelievre import _check_star_shaped, lelievre
from .types import AffineMinimalNet, TranslationalNet

__all__ = ["net_from_corners_and_normals", "refine"]

_STARTS = 48
_SEED = 20240611


# --------------------------------------------------------------------------- the 3 x 3 system


def _conormals_3x3(x: np.ndarray, d: np.ndarray):
    """Co-normal vertices of the 3 x 3 net from the unknowns x = (alpha, beta, gamma, n_10, n_21), batched (S, 9)."""
    n00 = x[:, 0:1] * d[0]
    n11 = x[:, 1:2] * d[1]
    n22 = x[:, 2:3] * d[2]
    n10 = x[:, 3:6]
    n21 = x[:, 6:9]
    n01 = n00 + n11 - n10
    n12 = n11 + n22 - n21
    n20 = n10 + n21 - n11
    n02 = n01 + n12 - n11
    return n00, n10, n20, n01, n11, n21, n02, n12, n22


def _residual(x: np.ndarray, d: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Corner differences (f20 - f00, f02 - f00, f22 - f00) of the Lelievre net minus the target, (S, 9)."""
    n00, n10, n20, n01, n11, n21, n02, n12, n22 = _conormals_3x3(x, d)
    c = np.cross
    r20 = c(n00, n10) + c(n10, n20)
    r02 = c(n01, n00) + c(n02, n01)
    r22 = c(n01, n00 + n11) + c(n12, n11 + n22)
    return np.concatenate([r20, r02, r22], axis=1) - target


def _jacobian(x: np.ndarray, d: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(S, 9, 9); the residual is quadratic, so central differences are exact up to rounding."""
    S = x.shape[0]
    h = 1e-3 * (1.0 + np.abs(x))  # (S, 9)
    step = h[:, None, :] * np.eye(9)[None]  # (S, 9 directions, 9)
    xp = (x[:, None, :] + step).reshape(S * 9, 9)
    xm = (x[:, None, :] - step).reshape(S * 9, 9)
    diff = (_residual(xp, d, target) - _residual(xm, d, target)).reshape(S, 9, 9)  # (S, direction, component)
    return np.transpose(diff, (0, 2, 1)) / (2.0 * h[:, None, :])


def _levenberg_marquardt(x: np.ndarray, d: np.ndarray, target: np.ndarray, iters: int = 80):
    """Batched damped Gauss-Newton; returns the final iterates and their squared residuals."""
    mu = np.full(x.shape[0], 1e-3)
    r = _residual(x, d, target)
    cost = np.einsum("sk,sk->s", r, r)
    eye = np.eye(9)
    for _ in range(iters):
        J = _jacobian(x, d, target)
        JT = np.transpose(J, (0, 2, 1))
        H = JT @ J
        g = np.einsum("sij,sj->si", JT, r)
        diag = np.einsum("sii->si", H)
        A = H + mu[:, None, None] * (eye[None] * (diag[:, :, None] + 1e-12))
        try:
            step = -np.linalg.solve(A, g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = -np.einsum("sij,sj->si", np.linalg.pinv(A), g)
        xn = x + step
        rn = _residual(xn, d, target)
        cn = np.einsum("sk,sk->s", rn, rn)
        ok = np.isfinite(cn) & (cn < cost)
        x = np.where(ok[:, None], xn, x)
        r = np.where(ok[:, None], rn, r)
        cost = np.where(ok, cn, cost)
        mu = np.where(ok, np.maximum(mu / 3.0, 1e-12), np.minimum(mu * 4.0, 1e12))
        if (cost < 1e-28).all():
            break
    return x, cost


def _hypar_guess(target: np.ndarray, d: np.ndarray):
    """Unknowns of the 3 x 3 sampling of the bilinear patch through the corners, if it is oriented for eq. 5.

    For x(s, t) = f00 + s A + t B + s t C the co-normals of its 3 x 3 sampling are
    n(s, t) = (A x B + s A x C + t C x B) / sqrt(det(A, B, C)) (a translational
    net; checked against eq. 5), real only for det(A, B, C) > 0.
    """
    A, B = target[0:3], target[3:6]
    C = target[6:9] - A - B
    det = float(np.dot(A, np.cross(B, C)))
    if not det > 0:
        return None
    mu = 1.0 / np.sqrt(det)

    def n(s, t):
        return mu * (np.cross(A, B) + s * np.cross(A, C) + t * np.cross(C, B))

    x = np.empty(9)
    for k, (s, t) in enumerate(((0.0, 0.0), (0.5, 0.5), (1.0, 1.0))):
        x[k] = np.dot(n(s, t), d[k])
    x[3:6] = n(0.5, 0.0)
    x[6:9] = n(1.0, 0.5)
    return x


def net_from_corners_and_normals(corners, normal_directions, *, allow_singular: bool = False) -> AffineMinimalNet:
    """The 3 x 3 affine minimal net with given corners and diagonal normal directions (sec. 3.4, fig. 12).

    A 3 x 3 affine minimal net has 18 degrees of freedom (the co-normal net:
    2 x 3 generating points less the 3 of the splitting n_ij = u_i + v_j, plus
    the 3 of the translation; eqs. 4, 5).  The four corners (12 conditions)
    and the directions of n_00, n_11, n_22 (6 conditions) fix it up to finitely
    many solutions.  With f_00 placed by translation, the unknowns are the
    lengths alpha, beta, gamma of n_00, n_11, n_22 along the given directions
    and the co-normals n_10, n_21 (n_01, n_12, n_20, n_02 follow from the
    translational rule) -- 9 unknowns for the 9 remaining corner equations,
    which are quadratic.  They are solved by a damped Gauss-Newton iteration
    from the co-normals of the bilinear patch through the corners (when it is
    oriented for eq. 5) and 48 further deterministic pseudo-random starts.

    Which solution is returned: the directions are taken as lines (a length
    may come out negative); (n, f) and (-n, f) are the same net, so the sign
    is fixed by alpha > 0 (n_00 along the first given direction).  Among the
    solutions with a star-shaped co-normal net (no singular edges) the one
    nearest to the bilinear-patch start (or, without it, the one with the
    smallest co-normals) is returned.

    Parameters
    ----------
    corners : (4, 3) array
        f_00, f_20, f_22, f_02: the order around the boundary used by every
        corner argument of the kernel (:func:`~nodes.geometry.affine.corner_points`).
        Note that sec. 3.4 lists them as f_11, f_31, f_13, f_33; that order
        is *not* the one taken here.
    normal_directions : (3, 3) array
        Directions of n_00, n_11, n_22 (any nonzero length, either sign).
    allow_singular : bool
        Also accept solutions whose co-normal net is not star-shaped.

    Returns
    -------
    AffineMinimalNet
        3 x 3 with its co-normals.

    Raises
    ------
    GeometryError
        If no solution is found (or, see above, none with the normals along the
        given directions and without singular edges), saying what was found.
    ShapeError, NonFiniteError, DegenerateError
        Malformed input.

    Examples
    --------
    >>> corners = [[0, 0, 0], [2, 0, 0], [2, 2, 1], [0, 2, 0]]   # f_00, f_20, f_22, f_02
    >>> dirs = [[0, 0, 1], [-0.2, -0.2, 1], [-0.5, -0.5, 1]]
    >>> net = net_from_corners_and_normals(corners, dirs)
    >>> bool(np.allclose(net.points[2, 2], [2, 2, 1]))
    True
    """
    c = as_points("net_from_corners_and_normals: corners", corners, ndim=2)
    if c.shape != (4, 3):
        raise ShapeError(
            f"net_from_corners_and_normals: corners must be (4, 3) (f_00, f_20, f_22, f_02), got {c.shape}"
        )
    d = as_points("net_from_corners_and_normals: normal_directions", normal_directions, ndim=2)
    if d.shape != (3, 3):
        raise ShapeError(
            f"net_from_corners_and_normals: normal_directions must be (3, 3) (n_00, n_11, n_22), got {d.shape}"
        )
    dn = np.linalg.norm(d, axis=1)
    if (dn == 0).any():
        k = int(np.argmax(dn == 0))
        raise GeometryError(f"net_from_corners_and_normals: normal direction {k} (n_{k}{k}) is the zero vector")
    d = d / dn[:, None]
    target = np.concatenate([c[1] - c[0], c[3] - c[0], c[2] - c[0]])  # f20 - f00, f02 - f00, f22 - f00
    L = float(np.abs(target).max())
    if not L > 0:
        raise GeometryError("net_from_corners_and_normals: the four corners coincide")
    tn = target / L  # work at unit size; co-normals scale with sqrt(L)
    guess = _hypar_guess(tn, d)
    rng = np.random.default_rng(_SEED)
    m = 1.0 if guess is None else float(np.sqrt(np.mean(guess**2)) * np.sqrt(3.0))
    starts = np.empty((_STARTS, 9))
    starts[:, :3] = m * np.exp(rng.normal(0.0, 0.7, (_STARTS, 3)))
    mid = 0.5 * (starts[:, 0:1] * d[0] + starts[:, 1:2] * d[1])
    mid2 = 0.5 * (starts[:, 1:2] * d[1] + starts[:, 2:3] * d[2])
    starts[:, 3:6] = mid + 0.5 * m * rng.normal(size=(_STARTS, 3))
    starts[:, 6:9] = mid2 + 0.5 * m * rng.normal(size=(_STARTS, 3))
    if guess is not None:
        starts = np.vstack([guess[None], starts])
    x, cost = _levenberg_marquardt(starts, d, tn)
    good = np.isfinite(cost) & (cost < 1e-24)
    if not good.any():
        best = float(np.sqrt(np.nanmin(np.where(np.isfinite(cost), cost, np.inf)))) * L
        raise GeometryError(
            "net_from_corners_and_normals: no 3 x 3 affine minimal net has these corners and diagonal normal "
            f"directions (smallest corner residual {best:.3g} after {len(starts)} starts)"
        )
    sols = x[good]
    sols = np.where((sols[:, 0] < 0)[:, None], -sols, sols)  # (n, f) ~ (-n, f)
    # deduplicate
    uniq: list[np.ndarray] = []
    for s in sols:
        if not any(np.abs(s - u).max() <= 1e-7 * (1.0 + np.abs(u).max()) for u in uniq):
            uniq.append(s)
    nets = []
    for s in uniq:
        n00, n10, n20, n01, n11, n21, n02, n12, n22 = (q[0] for q in _conormals_3x3(s[None], d))
        u = np.array([n00, n10, n20])
        v = np.array([np.zeros(3), n01 - n00, n02 - n00])
        n = TranslationalNet(u * np.sqrt(L), v * np.sqrt(L))
        try:
            _check_star_shaped(n, "net_from_corners_and_normals")
            regular = True
        except RegularityError:
            regular = False
        dist = float(np.abs(s - guess).sum()) if guess is not None else float(np.abs(s).sum())
        nets.append((not (regular or allow_singular), dist, tuple(np.round(s, 9)), n))
    nets.sort(key=lambda t: t[:3])
    bad_shape, _, _, n = nets[0]
    if bad_shape:
        raise RegularityError(
            f"net_from_corners_and_normals: found {len(uniq)} solution(s), all with singular edges (co-normal net "
            "not star-shaped, fig. 3); pass allow_singular=True to accept one"
        )
    f = lelievre(n, warn=False)  # star shape checked above unless allowed
    f += c[0] - f[0, 0]
    return AffineMinimalNet(f, n)


# --------------------------------------------------------------------------- refinement


def refine(net: AffineMinimalNet, levels: int = 1, w: float = 1.0 / 16.0, *, corners=None) -> AffineMinimalNet:
    """Refine an affine minimal net through its co-normal net (sec. 3.4).

    The generating polylines u and v of the co-normal net n_ij = u_i + v_j are
    refined by the 4-point scheme (:func:`~nodes.geometry.curves.subdivide_4pt`,
    ``levels`` times, tension ``w``) and f is rebuilt by the Lelievre equations,
    anchored at the coarse f_00.  The result is an exact affine minimal net of
    size ((M-1) 2^L + 1) x ((N-1) 2^L + 1).

    What is interpolated: the 4-point scheme is interpolatory, so the coarse
    co-normals reappear, n^r at (2^L i, 2^L j) = n_ij, and with them the
    normal directions.  The vertices do not: f_ij = a_i + b_j + v_j x u_i with
    a_i, b_j the sums of u_k x u_{k+1} and v_{k+1} x v_k along the polylines
    (eq. 5 in closed form); refining u replaces each coarse term u_i x u_{i+1}
    by a sum over the refined sub-polyline, so f^r at (2^L i, 2^L j) =
    f_ij + delta_i + epsilon_j, a translational correction (twice the vector
    areas between the refined and the coarse generating polylines).

    Parameters
    ----------
    net : AffineMinimalNet
        With co-normals.
    levels : int >= 0
    w : float
        4-point tension (1/16: cubic precision).
    corners : (4, 3) array, optional
        If given, the refined net is mapped by the affine map that takes its
        corners f_00, f_{M-1,0}, f_{M-1,N-1}, f_{0,N-1} (this order, around the
        boundary, as in :func:`net_from_corners_and_normals` and
        :func:`~nodes.geometry.affine.corner_points`) to these points (fig. 12).  An
        affine image of an affine minimal net is one; the co-normals transform
        as n -> sqrt(det A) A^-T n (from (Bx) x (By) = det(B) B^-T (x x y)), which
        needs det A > 0.

    Returns
    -------
    AffineMinimalNet

    Raises
    ------
    GeometryError
        A net without co-normals, or points that are not the Lelievre net of
        its co-normals.
    RegularityError
        If the corner fit would reverse the orientation (det A <= 0).

    Examples
    --------
    >>> corners = [[0, 0, 0], [2, 0, 0], [2, 2, 1], [0, 2, 0]]
    >>> coarse = net_from_corners_and_normals(corners, [[0, 0, 1], [-0.2, -0.2, 1], [-0.5, -0.5, 1]])
    >>> fine = refine(coarse, 2, corners=corners)
    >>> fine.shape, bool(np.allclose(fine.points[-1, -1], [2, 2, 1]))
    ((9, 9), True)
    """
    if not isinstance(net, AffineMinimalNet):
        raise GeometryError(f"refine: expected an AffineMinimalNet, got {type(net).__name__}")
    if net.conormals is None:
        raise GeometryError("refine: the net carries no co-normals (refinement works on the co-normal net)")
    levels = as_integer("refine: levels", levels, 0, 64)
    w = as_real("refine: w", w)
    n = net.conormals
    f = as_points("refine: net", net.points, ndim=3)
    if f.shape[:2] != n.shape:
        raise ShapeError(f"refine: net points {f.shape[:2]} and co-normals {n.shape} differ in shape")
    g = lelievre(n, warn=False)
    g += f[0, 0] - g[0, 0]
    size = max(float(np.ptp(f.reshape(-1, 3), axis=0).max()), np.finfo(float).tiny)
    err = float(np.abs(g - f).max())
    if err > 1e-8 * size:
        raise GeometryError(
            f"refine: the net's points are not the Lelievre net of its co-normals (deviation {err:.3g})"
        )
    u = subdivide_4pt(n.u, levels, w)
    v = subdivide_4pt(n.v, levels, w)
    nr = TranslationalNet(u, v)
    fr = lelievre(nr)
    fr += f[0, 0] - fr[0, 0]
    out = AffineMinimalNet(fr, nr)
    if corners is None:
        return out
    c = as_points("refine: corners", corners, ndim=2)
    if c.shape != (4, 3):
        raise ShapeError(f"refine: corners must be (4, 3) (f_00, f_M-1,0, f_M-1,N-1, f_0,N-1), got {c.shape}")
    fitted = affine_map_to_corners(out, c)
    if fitted.conormals is None:
        raise RegularityError(
            "refine: the affine map onto the corners reverses orientation (det A <= 0); "
            "its image has no real co-normal net in this labelling"
        )
    return fitted
