"""What every geometry node shares: kernel errors become node errors, port values become arrays.

A node's ``compute`` is a thin call into :mod:`nodes.geometry`. The kernel raises
:class:`~nodes.geometry.errors.GeometryError` with a message naming the quantity
and the index; :func:`kernel_errors` turns it into the node's error, unchanged,
so the user sees "zigzag: the polygon has an inflection at i=3", never a traceback.

Examples
--------
>>> from graph_engine.node import NodeError
>>> from nodes.geometry.errors import GeometryError
>>> try:
...     with kernel_errors():
...         raise GeometryError("diagonal: zero-length edge at i=2")
... except NodeError as exc:
...     print(exc)
diagonal: zero-length edge at i=2
"""
from __future__ import annotations

import contextlib
import math

import numpy as np

from graph_engine.node import NodeError, ParamError
from nodes.geometry.errors import GeometryError
from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.types import net_points, real_array

MAX_COORDINATE = 1e30
"""Largest coordinate a node accepts (in a net, a polyline or a param).

The constructions and certificates take products of up to about ten
coordinates (cross products of cross products, determinants, squared
norms of those), which overflow float64 beyond about 1e30: measured, a net
of coordinates 1e40 already overflows ``analyze.smoothness``. Refusing
larger values up front gives an error naming the port or param instead of
an overflow warning and a misleading message later.
"""

MAX_CONORMAL = math.sqrt(MAX_COORDINATE)
"""Largest co-normal coordinate: the Lelievre net f (eq. 5) is made of products n x n'."""

__all__ = [
    "MAX_COORDINATE",
    "MAX_CONORMAL",
    "check_magnitude",
    "kernel_errors",
    "input_net",
    "input_translational",
    "input_polyline",
    "param_vector",
    "check_finite",
    "short",
]


@contextlib.contextmanager
def kernel_errors(prefix: str = ""):
    """Re-raise a kernel :class:`GeometryError` as a :class:`NodeError` with the same message."""
    try:
        yield
    except GeometryError as exc:
        raise NodeError(f"{prefix}{exc}") from None


def short(value, limit: int = 80) -> str:
    """A repr of ``value`` cut to ``limit`` characters (for error messages)."""
    if isinstance(value, np.ndarray):
        return f"array of shape {value.shape}"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def input_net(port: str, value, *, min_shape=(2, 2)) -> np.ndarray:
    """The (M, N, 3) finite points of a net value arriving at ``port``, or a NodeError naming the port."""
    try:
        pts = net_points(value)
    except (TypeError, ValueError) as exc:
        raise NodeError(f"input {port!r}: expected a quad net, got {type(value).__name__} ({exc})") from None
    if pts.shape[0] < min_shape[0] or pts.shape[1] < min_shape[1]:
        raise NodeError(
            f"input {port!r}: needs at least {min_shape[0]} x {min_shape[1]} vertices, "
            f"got {pts.shape[0]} x {pts.shape[1]}"
        )
    if not np.isfinite(pts).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(pts))[0][:2])
        raise NodeError(f"input {port!r}: non-finite point at index {idx}")
    _check_magnitude(port, pts, 2)
    return pts


def _check_magnitude(port: str, pts: np.ndarray, index_dims: int, limit: float = MAX_COORDINATE) -> None:
    big = np.abs(pts) > limit
    if big.any():
        idx = tuple(int(i) for i in np.argwhere(big)[0][:index_dims])
        where = idx if index_dims > 1 else idx[0]
        raise NodeError(
            f"input {port!r}: coordinate {float(pts[big][0]):.3g} at index {where} is beyond "
            f"{limit:g} (it would overflow)"
        )


def check_magnitude(**params) -> None:
    """Refuse a number, vector or point list param beyond :data:`MAX_COORDINATE`, naming it and its value.

    Examples
    --------
    >>> check_magnitude(a=[1.0, 0.0, 0.0], t_max=2.0)
    >>> check_magnitude(t_max=1e308)
    Traceback (most recent call last):
    ...
    graph_engine.node.ParamError: param 't_max': 1e+308 is beyond 1e+30 in magnitude (it would overflow), got 1e+308
    """
    for name, value in params.items():
        arr = np.abs(np.asarray(value, dtype=np.float64))
        if arr.size and float(arr.max()) > MAX_COORDINATE:
            raise ParamError(
                f"param {name!r}: {float(arr.max()):g} is beyond {MAX_COORDINATE:g} in magnitude "
                f"(it would overflow), got {short(value)}"
            )


def input_translational(port: str, value) -> TranslationalNet:
    """A :class:`TranslationalNet` arriving at ``port`` (the co-normals of an affine minimal net are accepted)."""
    if isinstance(value, AffineMinimalNet) and value.conormals is not None:
        value = value.conormals
    if isinstance(value, TranslationalNet):
        pts = np.asarray(value.points)
        if not np.isfinite(pts).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(pts))[0][:2])
            raise NodeError(f"input {port!r}: non-finite co-normal at index {idx}")
        _check_magnitude(port, pts, 2, MAX_CONORMAL)
        return value
    raise NodeError(
        f"input {port!r}: expected a translational net n_ij = u_i + v_j (eq. 4), got {type(value).__name__}"
    )


def input_polyline(port: str, value, *, min_points: int = 2) -> np.ndarray:
    """A finite (K, 3) polyline arriving at ``port`` with at least ``min_points`` points."""
    try:
        arr = real_array(value)
    except TypeError as exc:
        raise NodeError(f"input {port!r}: expected a polyline of (K, 3) points, got {short(value)} ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise NodeError(f"input {port!r}: expected a polyline of (K, 3) points, got shape {arr.shape}")
    if arr.shape[0] < min_points:
        raise NodeError(f"input {port!r}: needs at least {min_points} points, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        k = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise NodeError(f"input {port!r}: non-finite point at index {k}")
    _check_magnitude(port, arr, 1)
    return arr


def param_vector(name: str, value, *, nonzero: bool = False) -> np.ndarray:
    """A param vector as a float array; ``nonzero`` refuses the zero vector naming the param."""
    v = np.asarray(value, dtype=np.float64)
    if nonzero and not np.any(v):
        raise ParamError(f"param {name!r}: must not be the zero vector, got {list(map(float, v))}")
    return v


def check_finite(what: str, value: float) -> float:
    """Refuse NaN/inf results (e.g. an overflowing product) with a message naming ``what``."""
    if not math.isfinite(value):
        raise NodeError(f"{what}: the result is not a finite number ({value})")
    return value
