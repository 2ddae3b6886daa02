"""Curve nodes: sampled polylines, the generators of translational nets (eq. 4) and zigzag polygons.

Every curve node gives out ``curve``, a (K, 3) polyline. The conics are the
generators of the Thomsen families: the ellipse and the hyperbola branch of
eq. 6, the parabolas of eq. 7.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

import nodes.geometry.curves as kernel
from graph_engine.node import In, Node, Out, Param, ParamError
from nodes.base import MAX_COORDINATE, check_magnitude, input_polyline, kernel_errors, param_vector
from nodes.geometry.zigzag import zigzag_polygon
from nodes.types import POLYLINE

__all__ = ["Line", "Ellipse", "Hyperbola", "Parabola", "Points", "Subdivide", "Zigzag", "Translate"]

_COSH_LIMIT = math.floor(math.acosh(MAX_COORDINATE))  # 69
_SAMPLES: dict[str, Any] = dict(min=2, max=1_000_000, doc="number of points on the curve")


def _conic_params(a, b, t_min, t_max, samples, origin_doc):
    return (
        Param("origin", "vector", [0.0, 0.0, 0.0], unit="m", doc=origin_doc),
        Param("a", "vector", a, unit="m", doc="first axis vector a"),
        Param("b", "vector", b, unit="m", doc="second axis vector b"),
        Param("t_min", "float", t_min, doc="first parameter value"),
        Param("t_max", "float", t_max, doc="last parameter value"),
        Param("samples", "int", samples, **_SAMPLES),
    )


def _t_range(t_min: float, t_max: float) -> None:
    if not t_min < t_max:
        raise ParamError(f"param 't_max': must be greater than t_min = {t_min!r}, got {t_max!r}")


def _sampled(curve: np.ndarray, names: str) -> dict:
    """The ``curve`` output, refused (naming the params) if it overflows or leaves the coordinate range."""
    if not np.isfinite(curve).all() or np.abs(curve).max() > MAX_COORDINATE:
        big = np.abs(np.nan_to_num(curve, nan=np.inf)).max()
        raise ParamError(
            f"params {names}: the curve reaches a coordinate of {big:.3g}, "
            f"beyond {MAX_COORDINATE:g} (it would overflow)"
        )
    return {"curve": curve}


class Line(Node):
    """``samples`` equally spaced points on the segment from ``start`` to ``end``.

    A straight generator: a polyline of n in a plane through the origin gives
    a straight polyline of f (sec. 3).
    """

    type_id = "curve.line"
    params = (
        Param("start", "vector", [0.0, 0.0, 0.0], unit="m", doc="first point"),
        Param("end", "vector", [1.0, 0.0, 0.0], unit="m", doc="last point"),
        Param("samples", "int", 9, **_SAMPLES),
    )
    outputs = (Out("curve", POLYLINE, doc="the sampled segment"),)

    def compute(self, ctx, *, start, end, samples):
        check_magnitude(start=start, end=end)
        if list(start) == list(end):
            raise ParamError(f"param 'end': must differ from start, got {list(end)}")
        ctx.check_size(samples, "curve")
        with kernel_errors():
            return {"curve": kernel.line(start, end, samples)}


class Ellipse(Node):
    """An ellipse arc origin + a cos t + b sin t, t in [t_min, t_max] (radians).

    A circle arc when a, b are orthogonal of equal length. The ellipse of the
    Thomsen surface of type 1 (eq. 6) is a = (0, 0, -1/cos alpha), b = (1, 0, 0).
    """

    type_id = "curve.ellipse"
    params = _conic_params([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.0, math.pi, 17, "centre of the ellipse")
    outputs = (Out("curve", POLYLINE, doc="the sampled arc"),)

    def compute(self, ctx, *, origin, a, b, t_min, t_max, samples):
        check_magnitude(origin=origin, a=a, b=b, t_min=t_min, t_max=t_max)
        _t_range(t_min, t_max)
        ctx.check_size(samples, "curve")
        with kernel_errors():
            curve = kernel.ellipse_arc(origin, a, b, t_min, t_max, samples)
        return _sampled(curve, "'origin', 'a', 'b', 't_min', 't_max'")


class Hyperbola(Node):
    """A hyperbola branch origin + a cosh t + b sinh t, t in [t_min, t_max].

    The hyperbola of the Thomsen surface of type 1 (eq. 6) is
    a = (0, 0, -tan alpha), b = (0, 1, 0).
    """

    type_id = "curve.hyperbola"
    params = _conic_params([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], -1.0, 1.0, 17, "centre of the hyperbola")
    outputs = (Out("curve", POLYLINE, doc="the sampled branch"),)

    def compute(self, ctx, *, origin, a, b, t_min, t_max, samples):
        check_magnitude(origin=origin, a=a, b=b, t_min=t_min, t_max=t_max)
        for name, t in (("t_min", t_min), ("t_max", t_max)):
            if abs(t) > _COSH_LIMIT:
                raise ParamError(
                    f"param {name!r}: cosh t overflows the coordinate range ({MAX_COORDINATE:g}) "
                    f"for |t| > {_COSH_LIMIT:g}, got {t!r}"
                )
        _t_range(t_min, t_max)
        ctx.check_size(samples, "curve")
        with kernel_errors():
            curve = kernel.hyperbola(origin, a, b, t_min, t_max, samples)
        return _sampled(curve, "'origin', 'a', 'b', 't_min', 't_max'")


class Parabola(Node):
    """A parabola origin + a t + b t^2, t in [t_min, t_max].

    The generators of the Enneper case (eq. 7): origin (0, 0, -1/4),
    a = (1, 0, 0), b = (0, 0, 1) and origin 0, a = (0, 1, 0), b = (0, 0, 1).
    """

    type_id = "curve.parabola"
    params = _conic_params([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], -1.0, 1.0, 17, "the point at t = 0")
    outputs = (Out("curve", POLYLINE, doc="the sampled parabola"),)

    def compute(self, ctx, *, origin, a, b, t_min, t_max, samples):
        check_magnitude(origin=origin, a=a, b=b, t_min=t_min, t_max=t_max)
        _t_range(t_min, t_max)
        ctx.check_size(samples, "curve")
        with kernel_errors():
            curve = kernel.parabola(origin, a, b, t_min, t_max, samples)
        return _sampled(curve, "'origin', 'a', 'b', 't_min', 't_max'")


class Points(Node):
    """A polyline through an explicit list of points (at least 2, no two consecutive equal)."""

    type_id = "curve.points"
    params = (
        Param(
            "points", "points", [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.5, 0.0]],
            min_count=2, unit="m", doc="the points [[x, y, z], ...] in order",
        ),
    )
    outputs = (Out("curve", POLYLINE, doc="the polyline"),)

    def compute(self, ctx, *, points):
        check_magnitude(points=points)
        with kernel_errors("param 'points': "):
            return {"curve": kernel.polyline(points)}


class Subdivide(Node):
    """4-point interpolatory subdivision (Dyn-Levin-Gregory, tension w) of an open polyline (sec. 3.4).

    Each level inserts a point between each pair: K points become 2K - 1.
    The end rule keeps cubic precision for w = 1/16. Subdividing the
    generators of a translational net refines the affine minimal net (fig. 12).
    """

    type_id = "curve.subdivide"
    inputs = (In("curve", POLYLINE, doc="the polyline to refine"),)
    params = (
        Param("levels", "int", 1, min=0, max=12, doc="number of subdivision steps"),
        Param("w", "float", 1.0 / 16.0, min=-0.5, max=0.5,
              doc="tension (1/16: cubic precision; C1 limit for 0 < w < 0.154)"),
    )
    outputs = (Out("curve", POLYLINE, doc="the refined polyline"),)

    def compute(self, ctx, *, curve, levels, w):
        p = input_polyline("curve", curve)
        ctx.check_size((len(p) - 1) * 2**levels + 1, "curve")
        with kernel_errors():
            return {"curve": kernel.subdivide_4pt(p, levels, w)}


class Zigzag(Node):
    """A zigzag polygon from a curve and a vector (remark 10, sec. 3.3).

    f_ii = c(i) + v and f_i,i+1 = c(i + 1/2) - v: the input curve is read as
    c sampled at half steps (c(0), c(1/2), c(1), ...), so its points are moved
    by +v and -v alternately. A curve of 2N - 1 points gives the zigzag
    f_11, f_12, f_22, ..., f_NN of N diagonal knots, ready for
    ``construct.zigzag`` (Theorem 9).
    """

    type_id = "curve.zigzag"
    inputs = (In("curve", POLYLINE, doc="the curve c sampled at half steps (odd number of points)"),)
    params = (Param("vector", "vector", [0.0, 0.0, 0.1], unit="m", doc="the offset v (remark 10)"),)
    outputs = (Out("curve", POLYLINE, doc="the zigzag polygon f_11, f_12, f_22, ..."),)

    def compute(self, ctx, *, curve, vector):
        c = input_polyline("curve", curve, min_points=3)
        if len(c) % 2 == 0:
            raise ParamError(
                f"input 'curve': a zigzag needs an odd number of points (c(i) and c(i + 1/2)), got {len(c)}"
            )
        check_magnitude(vector=vector)
        v = param_vector("vector", vector, nonzero=True)
        with kernel_errors("input 'curve': "):
            return {"curve": zigzag_polygon(c, v)}


class Translate(Node):
    """A polyline moved by a vector (e.g. to place a generator of n relative to the origin, sec. 3)."""

    type_id = "curve.translate"
    inputs = (In("curve", POLYLINE, doc="the polyline"),)
    params = (Param("vector", "vector", [0.0, 0.0, 0.0], unit="m", doc="the translation"),)
    outputs = (Out("curve", POLYLINE, doc="the moved polyline"),)

    def compute(self, ctx, *, curve, vector):
        check_magnitude(vector=vector)
        return _sampled(input_polyline("curve", curve) + param_vector("vector", vector), "'vector'")
