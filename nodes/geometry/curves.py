"""Polylines (K, 3): sampled lines and conics, explicit point lists, 4-point subdivision.

These are the generating polylines n^1_i, n^2_j of translational nets (eq. 4)
and the curves refined in sec. 3.4 ("one simply refines its generating net
polylines ... by any curve refinement method (e.g. interpolatory subdivision)").
"""
from __future__ import annotations

import math

import numpy as np

from .errors import DegenerateError, GeometryError, ShapeError, as_integer, as_polyline, as_real, as_vector

__all__ = ["line", "ellipse_arc", "hyperbola", "parabola", "polyline", "subdivide_4pt"]


#: Most points a sampled curve or a subdivision may have.
MAX_POINTS = 50_000_000


def _samples(name: str, samples) -> int:
    return as_integer(f"{name}: samples", samples, 2, MAX_POINTS)


def _range(name: str, t_min, t_max) -> tuple[float, float]:
    a, b = as_real(f"{name}: t_min", t_min), as_real(f"{name}: t_max", t_max)
    if not b > a:
        raise GeometryError(f"{name}: parameter range needs t_max > t_min, got t_min={a}, t_max={b}")
    return a, b


def _axes(name: str, a, b) -> tuple[np.ndarray, np.ndarray]:
    a = as_vector(f"{name}: a", a)
    b = as_vector(f"{name}: b", b)
    scale = max(np.linalg.norm(a), np.linalg.norm(b))
    if scale == 0.0 or np.linalg.norm(np.cross(a, b)) <= 1e-14 * scale * scale:
        raise DegenerateError(f"{name}: the vectors a={a.tolist()} and b={b.tolist()} must be linearly independent")
    return a, b


def _check_steps(name: str, p: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    scale = float(np.ptp(p, axis=0).max()) if p.size else 0.0
    bad = np.flatnonzero(d <= 1e-14 * max(scale, np.finfo(float).tiny))
    if bad.size:
        k = int(bad[0])
        raise DegenerateError(f"{name}: zero-length segment between points {k} and {k + 1} ({p[k].tolist()})")
    return p


def line(p0, p1, samples: int = 2) -> np.ndarray:
    """``samples`` equally spaced points from p0 to p1 (end points included).

    Examples
    --------
    >>> line([0, 0, 0], [2, 0, 0], 3).tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    """
    p0 = as_vector("line: p0", p0)
    p1 = as_vector("line: p1", p1)
    k = _samples("line", samples)
    if np.array_equal(p0, p1):
        raise DegenerateError(f"line: p0 and p1 coincide at {p0.tolist()}")
    t = np.linspace(0.0, 1.0, k)[:, None]
    return (1.0 - t) * p0 + t * p1


def ellipse_arc(center, a, b, t_min: float = 0.0, t_max: float = 2 * math.pi, samples: int = 33) -> np.ndarray:
    """center + a cos t + b sin t for ``samples`` values t in [t_min, t_max].

    A circle when a and b are orthogonal of equal length.  The generating
    ellipse of the Thomsen surface (eq. 6) is
    ``ellipse_arc(0, (0, 0, -1/cos(alpha)), (1, 0, 0), ...)``.

    Examples
    --------
    >>> p = ellipse_arc([0, 0, 0], [1, 0, 0], [0, 1, 0], 0, np.pi / 2, 3)
    >>> bool(np.allclose(np.linalg.norm(p, axis=1), 1)), p[-1].round(12).tolist()
    (True, [0.0, 1.0, 0.0])
    """
    c = as_vector("ellipse_arc: center", center)
    a, b = _axes("ellipse_arc", a, b)
    t0, t1 = _range("ellipse_arc", t_min, t_max)
    t = np.linspace(t0, t1, _samples("ellipse_arc", samples))[:, None]
    return c + np.cos(t) * a + np.sin(t) * b


def hyperbola(center, a, b, t_min: float = -1.0, t_max: float = 1.0, samples: int = 33) -> np.ndarray:
    """One branch center + a cosh t + b sinh t, t in [t_min, t_max].

    The generating hyperbola of the Thomsen surface (eq. 6) is
    ``hyperbola(0, (0, 0, -sin(alpha)/cos(alpha)), (0, 1, 0), ...)``.

    Examples
    --------
    >>> p = hyperbola([0, 0, 0], [1, 0, 0], [0, 1, 0], -1, 1, 5)
    >>> bool(np.allclose(p[:, 0] ** 2 - p[:, 1] ** 2, 1))
    True
    """
    c = as_vector("hyperbola: center", center)
    a, b = _axes("hyperbola", a, b)
    t0, t1 = _range("hyperbola", t_min, t_max)
    if max(abs(t0), abs(t1)) > 700:
        raise GeometryError(f"hyperbola: |t| up to {max(abs(t0), abs(t1))} overflows cosh (limit 700)")
    t = np.linspace(t0, t1, _samples("hyperbola", samples))[:, None]
    return c + np.cosh(t) * a + np.sinh(t) * b


def parabola(origin, a, b, t_min: float = -1.0, t_max: float = 1.0, samples: int = 33) -> np.ndarray:
    """origin + a t + b t^2, t in [t_min, t_max].

    The generating parabolas of the Enneper case (eq. 7) are
    ``parabola((0, 0, -1/4), (1, 0, 0), (0, 0, 1))`` and
    ``parabola(0, (0, 1, 0), (0, 0, 1))``.

    Examples
    --------
    >>> parabola([0, 0, 0], [1, 0, 0], [0, 0, 1], -1, 1, 3).tolist()
    [[-1.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1.0]]
    """
    o = as_vector("parabola: origin", origin)
    a, b = _axes("parabola", a, b)
    t0, t1 = _range("parabola", t_min, t_max)
    t = np.linspace(t0, t1, _samples("parabola", samples))[:, None]
    return o + t * a + (t * t) * b


def polyline(points) -> np.ndarray:
    """An explicit list of at least two points as a validated (K, 3) polyline.

    Raises ShapeError (wrong shape, fewer than 2 points), NonFiniteError (NaN,
    inf) or DegenerateError (two consecutive equal points), naming the index.

    Examples
    --------
    >>> polyline([[0, 0, 0], [1, 0, 0], [1, 1, 0]]).shape
    (3, 3)
    """
    p = as_polyline("polyline", points, min_points=2).copy()
    return _check_steps("polyline", p)


def _ghost(p: np.ndarray) -> np.ndarray:
    """The point before p[0] on the polynomial of the highest degree (<= 3) through the first points."""
    k = p.shape[0]
    if k >= 4:
        return 4.0 * p[0] - 6.0 * p[1] + 4.0 * p[2] - p[3]
    if k == 3:
        return 3.0 * p[0] - 3.0 * p[1] + p[2]
    return 2.0 * p[0] - p[1]


def subdivide_4pt(poly, levels: int = 1, w: float = 1.0 / 16.0) -> np.ndarray:
    """Dyn-Levin-Gregory 4-point interpolatory subdivision of an open polyline.

    Each level keeps the K points and inserts K-1 new ones,

        p'_{2i+1} = -w p_{i-1} + (1/2 + w)(p_i + p_{i+1}) - w p_{i+2},

    so K points become 2K-1 (``levels`` times).  At the two ends the missing
    neighbour is the point extrapolated on the cubic through the four end
    points (p_{-1} = 4 p_0 - 6 p_1 + 4 p_2 - p_3; quadratic or linear for 3 or 2
    points).  For w = 1/16 the rule is exact on cubics, so the first new point
    is (5 p_0 + 15 p_1 - 5 p_2 + p_3) / 16, the cubic through p_0..p_3 at the
    half-step, and samples of any cubic polynomial at equal parameter steps are
    reproduced exactly (cubic precision) at every level.  The limit curve is C^1
    for 0 < w < (sqrt(5) - 1)/8.

    Parameters
    ----------
    poly : (K, 3) array, K >= 2
    levels : int >= 0
        ``levels=0`` returns a copy.
    w : float
        Tension parameter, 1/16 by default.

    Returns
    -------
    ((K-1) 2^levels + 1, 3) float array

    Examples
    --------
    >>> t = np.arange(4.0)
    >>> p = np.stack([t, t ** 3, 0 * t], axis=1)
    >>> q = subdivide_4pt(p)
    >>> q[1].tolist(), bool(np.allclose(q[:, 1], q[:, 0] ** 3))
    ([0.5, 0.125, 0.0], True)
    """
    p = as_polyline("subdivide_4pt: poly", poly, min_points=2)
    _check_steps("subdivide_4pt: poly", p)
    lv = as_integer("subdivide_4pt: levels", levels, 0, 64)
    w = as_real("subdivide_4pt: tension w", w)
    if (p.shape[0] - 1) * 2**lv + 1 > MAX_POINTS:
        raise ShapeError(f"subdivide_4pt: {levels} levels of {p.shape[0]} points give too many points")
    p = p.copy()
    for _ in range(lv):
        k = p.shape[0]
        ext = np.empty((k + 2, 3))
        ext[1:-1] = p
        ext[0] = _ghost(p)
        ext[-1] = _ghost(p[::-1])
        new = (0.5 + w) * (ext[1:-2] + ext[2:-1]) - w * (ext[:-3] + ext[3:])
        out = np.empty((2 * k - 1, 3))
        out[0::2] = p
        out[1::2] = new
        p = out
    return p
