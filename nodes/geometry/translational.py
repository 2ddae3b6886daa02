"""Translational nets n_ij = n^1_i + n^2_j (eq. 4) and the two Thomsen families (eqs. 6, 7).

Thomsen's surfaces are affine minimal and Euclidean minimal at once; their
co-normal (Lelievre normal) fields are the translational surfaces of eq. 6
(type 1) and eq. 7 (type 2, the Enneper surface).  Sampling them on an
axis-aligned (u, v) grid gives translational nets whose Lelievre nets
(:func:`~nodes.geometry.lelievre.lelievre`) are the discrete surfaces of
figs. 4 and 5.  The smooth surfaces themselves are given in closed form by
:func:`thomsen_type1_surface` and :func:`enneper_surface` (for convergence
checks and reference geometry).
"""
from __future__ import annotations

import math

import numpy as np

from .curves import MAX_POINTS, _check_steps
from .errors import GeometryError, NonFiniteError, ShapeError, as_integer, as_polyline, as_real
from .types import TranslationalNet

__all__ = [
    "translational_net",
    "thomsen_type1",
    "enneper",
    "thomsen_type1_surface",
    "enneper_surface",
]


def translational_net(u, v) -> TranslationalNet:
    """The translational net n_ij = u_i + v_j (eq. 4) of two polylines.

    Parameters
    ----------
    u : (M, 3) array, M >= 2
        Generating polyline n^1.
    v : (N, 3) array, N >= 2
        Generating polyline n^2.

    Raises
    ------
    ShapeError, NonFiniteError, DegenerateError
        Wrong shape / too few points, NaN or inf, a zero-length segment (which
        would give zero-length edges in the net), naming the polyline and index.

    Examples
    --------
    >>> n = translational_net([[0, 0, 1], [1, 0, 1]], [[0, 0, 0], [0, 1, 0]])
    >>> n.points[1, 1].tolist()
    [1.0, 1.0, 1.0]
    """
    u = _check_steps("translational net: u", as_polyline("translational net: u", u))
    v = _check_steps("translational net: v", as_polyline("translational net: v", v))
    return TranslationalNet(u, v)


def _grid(name: str, rng, count) -> np.ndarray:
    try:
        a, b = rng
    except (TypeError, ValueError):
        raise GeometryError(f"{name}: expected a (min, max) pair, got {rng!r}") from None
    a, b = as_real(f"{name} min", a), as_real(f"{name} max", b)
    if not b > a:
        raise GeometryError(f"{name}: range needs max > min, got ({a}, {b})")
    k = as_integer(name.replace("_range", "_count"), count, 2, MAX_POINTS)
    return np.linspace(a, b, k)


def _alpha(alpha) -> float:
    a = as_real("thomsen: alpha", alpha)
    if not (0.0 < a < math.pi / 2):
        raise GeometryError(f"thomsen: alpha must lie in (0, pi/2), got {alpha!r}")
    return a


def thomsen_type1(
    alpha: float = 0.6,
    u_range: tuple[float, float] = (-math.pi / 2, math.pi / 2),
    v_range: tuple[float, float] = (-1.0, 1.0),
    u_count: int = 17,
    v_count: int = 17,
) -> TranslationalNet:
    """Co-normal net of a Thomsen surface of type 1 (eq. 6), sampled on a (u, v) grid.

    n(u, v) = (sin u, sinh v, -(cos u + sin(alpha) cosh v) / cos(alpha)) is the
    translational surface n^1(u) + n^2(v) of the ellipse
    n^1(u) = (sin u, 0, -cos u / cos(alpha)) and the hyperbola branch
    n^2(v) = (0, sinh v, -sin(alpha) cosh v / cos(alpha)).

    det(n, n_u, n_v) = -(cosh v + sin(alpha) cos u) / cos(alpha) < 0 for every
    (u, v), so the smooth field is star-shaped everywhere; the default window
    u in [-pi/2, pi/2], v in [-1, 1] (17 x 17) gives a net with no singular
    faces, ruling angles close to pi/2 and the saddle of fig. 4 (alpha = 0.6).

    Parameters
    ----------
    alpha : float in (0, pi/2)
    u_range, v_range : (min, max)
    u_count, v_count : int >= 2

    Examples
    --------
    >>> n = thomsen_type1(0.6, u_count=5, v_count=4)
    >>> n.shape
    (5, 4)
    >>> from nodes.geometry.lelievre import singular_faces
    >>> len(singular_faces(n))
    0
    """
    a = _alpha(alpha)
    u = _grid("thomsen_type1: u_range", u_range, u_count)
    v = _grid("thomsen_type1: v_range", v_range, v_count)
    c, s = math.cos(a), math.sin(a)
    n1 = np.stack([np.sin(u), np.zeros_like(u), -np.cos(u) / c], axis=1)
    n2 = np.stack([np.zeros_like(v), np.sinh(v), -s * np.cosh(v) / c], axis=1)
    return TranslationalNet(n1, n2)


def enneper(
    u_range: tuple[float, float] = (-0.5, 0.5),
    v_range: tuple[float, float] = (-0.5, 0.5),
    u_count: int = 17,
    v_count: int = 17,
) -> TranslationalNet:
    """Co-normal net of the Enneper surface (Thomsen type 2, eq. 7) on a (u, v) grid.

    n(u, v) = (u, v, u^2 + v^2 - 1/4), the paraboloid of revolution with focus
    at the origin, split as n^1(u) = (u, 0, u^2 - 1/4), n^2(v) = (0, v, v^2).
    det(n, n_u, n_v) = -(u^2 + v^2 + 1/4) < 0: star-shaped everywhere.  The
    default square [-0.5, 0.5]^2 (17 x 17) shows the three-lobed saddle of
    fig. 5 without self-intersection (on [-1, 1]^2 the lobes already pass
    through each other).

    (The caption of the paper's fig. 5 cites "equation (6)" for this
    paraboloid; the paraboloid is eq. 7.)

    Examples
    --------
    >>> n = enneper(u_count=3, v_count=3)
    >>> n.points[1, 1].tolist()
    [0.0, 0.0, -0.25]
    """
    u = _grid("enneper: u_range", u_range, u_count)
    v = _grid("enneper: v_range", v_range, v_count)
    z = np.zeros_like
    n1 = np.stack([u, z(u), u * u - 0.25], axis=1)
    n2 = np.stack([z(v), v, v * v], axis=1)
    return TranslationalNet(n1, n2)


def _uv(u, v) -> tuple[np.ndarray, np.ndarray]:
    try:
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        u, v = np.broadcast_arrays(u, v)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"surface parameters: u and v must be arrays of numbers that broadcast ({exc})") from None
    if not (np.isfinite(u).all() and np.isfinite(v).all()):
        raise NonFiniteError("surface parameters: non-finite u or v")
    if u.size and max(np.abs(u).max(), np.abs(v).max()) > 1e6:
        raise NonFiniteError("surface parameters: |u|, |v| must stay below 1e6 (the polynomials overflow beyond)")
    return u, v


def thomsen_type1_surface(alpha: float, u, v) -> np.ndarray:
    """The smooth affine minimal surface whose co-normal field is eq. 6.

    Integrating the smooth Lelievre equations f_u = n x n_u, f_v = n_v x n with
    n from eq. 6 (s = sin(alpha), c = cos(alpha)) gives, in closed form,

        f(u, v) = ( -(sinh v cos u + s v) / c,  -(u + s cosh v sin u) / c,  -sinh v sin u ),

    normalised by f(0, 0) = 0.  The discrete net ``lelievre(thomsen_type1(...))``
    converges to it with O(h^2) (up to the integration constant).

    Parameters
    ----------
    alpha : float in (0, pi/2)
    u, v : array_like, broadcast against each other

    Returns
    -------
    (..., 3) float array

    Examples
    --------
    >>> thomsen_type1_surface(0.6, 0.0, 0.0).tolist()
    [-0.0, -0.0, -0.0]
    """
    a = _alpha(alpha)
    u, v = _uv(u, v)
    if v.size and np.abs(v).max() > 700:
        raise NonFiniteError(f"thomsen_type1_surface: |v| = {np.abs(v).max():g} > 700 overflows cosh, sinh")
    c, s = math.cos(a), math.sin(a)
    return np.stack(
        [-(np.sinh(v) * np.cos(u) + s * v) / c, -(u + s * np.cosh(v) * np.sin(u)) / c, -np.sinh(v) * np.sin(u)],
        axis=-1,
    )


def enneper_surface(u, v) -> np.ndarray:
    """The smooth affine minimal (Enneper) surface whose co-normal field is eq. 7.

    From f_u = n x n_u = (2uv, v^2 - u^2 - 1/4, -v) and
    f_v = n_v x n = (u^2 - v^2 - 1/4, 2uv, -u):

        f(u, v) = ( u^2 v - v^3/3 - v/4,  u v^2 - u^3/3 - u/4,  -u v ),

    Enneper's surface in asymptotic parameters, f(0, 0) = 0.

    Examples
    --------
    >>> enneper_surface(1.0, 0.0).tolist()
    [0.0, -0.5833333333333333, -0.0]
    """
    u, v = _uv(u, v)
    return np.stack([u * u * v - v**3 / 3 - v / 4, u * v * v - u**3 / 3 - u / 4, -u * v], axis=-1)
