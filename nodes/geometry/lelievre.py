"""The discrete Lelievre transform (paper eq. 5): translational net n -> affine minimal net f."""
from __future__ import annotations

import numpy as np

import warnings

from .errors import DegenerateError, InputTypeError, SingularFacesWarning, as_vector
from .types import AffineMinimalNet, TranslationalNet

__all__ = ["lelievre", "lelievre_net", "conormal_determinants", "singular_faces", "shift_origin"]


def _check(n) -> TranslationalNet:
    if not isinstance(n, TranslationalNet):
        raise InputTypeError(f"normals: expected a TranslationalNet, got {type(n).__name__}")
    return n


def _determinants(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """det(n_ij, n_{i+1,j}, n_{i,j+1}) for n_ij = u_i + v_j as two small matrix products.

    det(n, n + du_i, n + dv_j) = <n, du_i x dv_j> = <u_i x du_i, dv_j> + <du_i, dv_j x v_j>.
    """
    du, dv = np.diff(u, axis=0), np.diff(v, axis=0)
    return np.cross(u[:-1], du) @ dv.T + du @ np.cross(dv, v[:-1]).T


def _singular(d: np.ndarray, rtol: float) -> np.ndarray:
    scale = np.abs(d).max() if d.size else 0.0
    s = np.sign(np.where(np.abs(d) <= rtol * scale, 0.0, d))
    dominant = 1.0 if (s > 0).sum() >= (s < 0).sum() else -1.0
    return np.argwhere(s != dominant)


def _warn_singular(n: TranslationalNet, stacklevel: int = 3) -> None:
    d = _determinants(n.u, n.v)
    if d.size == 0 or (d > 0).all() or (d < 0).all():
        tiny = d.size and np.abs(d).min() <= 1e-12 * np.abs(d).max()
        if not tiny:
            return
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


def lelievre(n: TranslationalNet, origin=(0.0, 0.0, 0.0), *, warn: bool = True) -> np.ndarray:
    """Discrete Lelievre equations (eq. 5), integrated in closed form.

    f_{i+1,j} - f_ij = n_ij x n_{i+1,j},  f_{i,j+1} - f_ij = n_{i,j+1} x n_ij,
    with n_ij = u_i + v_j (eq. 4).  Substituting (4) gives the closed form

        f_ij = a_i + b_j + v_j x u_i,
        a_{i+1} - a_i = u_i x u_{i+1},   b_{j+1} - b_j = v_{j+1} x v_j,

    with a_0 = b_0 = 0, so that f_00 = v_0 x u_0 + ``origin``.  The (M, N, 3)
    result is one matrix product of the (M, 7) rows (u_i, 1, a_i) with a
    (7, 3N) matrix built from the v_j, a single pass over the output.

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
        _warn_singular(n)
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
    right = np.zeros((7, N, 3))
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
    f = left @ right.reshape(7, 3 * N)
    return f.reshape(M, N, 3)


def lelievre_net(n: TranslationalNet, origin=(0.0, 0.0, 0.0), *, warn: bool = True) -> AffineMinimalNet:
    """:func:`lelievre` wrapped with its co-normals as an :class:`AffineMinimalNet`."""
    n = _check(n)
    if warn:
        _warn_singular(n)
    return AffineMinimalNet(lelievre(n, origin, warn=False), n)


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


def singular_faces(n: TranslationalNet, *, rtol: float = 1e-12) -> np.ndarray:
    """Faces of n where the net is not star-shaped w.r.t. the origin (fig. 3).

    Returns a (k, 2) int array of face indices (i, j) whose determinant
    det(n_ij, n_{i+1,j}, n_{i,j+1}) is zero or has the sign opposite to the
    majority of faces: there f has singular edges.
    """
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
