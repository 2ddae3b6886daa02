"""Input nodes: numbers, integers, vectors, toggles and point lists a designer edits directly.

Every parameter of every node is also a linkable input, so an ``input.number``
slider can drive any number of params at once (Grasshopper's number slider).
"""
from __future__ import annotations

import numpy as np

from graph_engine.node import Node, Out, Param, ParamError
from graph_engine.types import BOOL, FLOAT, INT, VECTOR
from nodes.types import POLYLINE

__all__ = ["NumberInput", "IntegerInput", "VectorInput", "ToggleInput", "PointsInput"]


def _check_slider(value, lo, hi, step, *, kind: str) -> None:
    """The slider's own range: ``min`` < ``max``, ``step`` > 0 and ``min`` <= ``value`` <= ``max``."""
    if not lo < hi:
        raise ParamError(f"param 'max': must be greater than min = {lo!r}, got {hi!r}")
    if not step > 0:
        raise ParamError(f"param 'step': must be positive, got {step!r}")
    if value < lo:
        raise ParamError(f"param 'value': {kind} {value!r} is below the slider's min = {lo!r}")
    if value > hi:
        raise ParamError(f"param 'value': {kind} {value!r} is above the slider's max = {hi!r}")


class NumberInput(Node):
    """A number slider: ``value`` within [``min``, ``max``] in increments of ``step``.

    ``min``, ``max`` and ``step`` are the slider's range (an editor builds the
    slider from them); a value outside the range is an error naming ``value``.

    Examples
    --------
    >>> NumberInput().compute(None, value=0.6, min=0.0, max=1.5, step=0.01)
    {'value': 0.6}
    """

    type_id = "input.number"
    title = "Number"
    params = (
        Param("value", "float", 0.5, doc="the number (within min..max)"),
        Param("min", "float", 0.0, doc="lower end of the slider"),
        Param("max", "float", 1.0, doc="upper end of the slider"),
        Param("step", "float", 0.01, min=0.0, doc="slider increment"),
    )
    outputs = (Out("value", FLOAT, doc="the number"),)

    def compute(self, ctx, *, value, min, max, step):
        _check_slider(value, min, max, step, kind="number")
        return {"value": float(value)}


class IntegerInput(Node):
    """An integer slider: ``value`` within [``min``, ``max``] (e.g. a count of net rows).

    Examples
    --------
    >>> IntegerInput().compute(None, value=12, min=2, max=200, step=1)
    {'value': 12}
    """

    type_id = "input.integer"
    title = "Integer"
    params = (
        Param("value", "int", 10, doc="the integer (within min..max)"),
        Param("min", "int", 0, doc="lower end of the slider"),
        Param("max", "int", 100, doc="upper end of the slider"),
        Param("step", "int", 1, min=1, doc="slider increment"),
    )
    outputs = (Out("value", INT, doc="the integer"),)

    def compute(self, ctx, *, value, min, max, step):
        _check_slider(value, min, max, step, kind="integer")
        return {"value": int(value)}


class VectorInput(Node):
    """A 3-vector (x, y, z): a point, a direction or a translation.

    Examples
    --------
    >>> VectorInput().compute(None, value=[0.0, 0.0, 1.0])
    {'value': [0.0, 0.0, 1.0]}
    """

    type_id = "input.vector"
    title = "Vector"
    params = (Param("value", "vector", [0.0, 0.0, 1.0], doc="the vector [x, y, z]"),)
    outputs = (Out("value", VECTOR, doc="the vector"),)

    def compute(self, ctx, *, value):
        return {"value": [float(c) for c in value]}


class ToggleInput(Node):
    """A boolean toggle (on/off).

    Examples
    --------
    >>> ToggleInput().compute(None, value=True)
    {'value': True}
    """

    type_id = "input.toggle"
    title = "Toggle"
    params = (Param("value", "bool", False, doc="on or off"),)
    outputs = (Out("value", BOOL, doc="the toggle state"),)

    def compute(self, ctx, *, value):
        return {"value": bool(value)}


class PointsInput(Node):
    """An editable list of points, given out as a polyline (``curve``).

    Use it for hand-placed polygons: the generating polylines u, v of a
    translational net (eq. 4), a zigzag polygon (sec. 3.3) or a diagonal
    polyline f_ii (sec. 3.1).

    Examples
    --------
    >>> PointsInput().compute(None, points=[[0, 0, 0], [1, 0, 0]])["curve"].shape
    (2, 3)
    """

    type_id = "input.points"
    title = "Points"
    params = (
        Param(
            "points",
            "points",
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            min_count=2,
            unit="m",
            doc="the points [[x, y, z], ...] in order (at least 2)",
        ),
    )
    outputs = (Out("curve", POLYLINE, doc="the points as a (K, 3) polyline"),)

    def compute(self, ctx, *, points):
        return {"curve": np.asarray(points, dtype=np.float64).reshape(-1, 3)}
