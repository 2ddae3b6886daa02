"""Errors of the geometry kernel and the input checks that raise them."""
from __future__ import annotations

import numpy as np

__all__ = [
    "GeometryError",
    "ShapeError",
    "NonFiniteError",
    "DegenerateError",
    "RegularityError",
    "InputTypeError",
    "SingularFacesWarning",
    "MAX_COORDINATE",
    "as_points",
    "as_polyline",
    "as_net",
    "as_vector",
    "as_integer",
    "as_real",
]

#: Largest accepted |coordinate|.  Products of three coordinates (volumes,
#: determinants, cross products of cross products) stay far from overflow
#: (1e300 < 1.8e308), so every computation of the kernel on accepted input is
#: finite; larger input is refused with a NonFiniteError instead of turning
#: into inf/NaN halfway through.
MAX_COORDINATE = 1e100


class GeometryError(ValueError):
    """Bad geometric input or a configuration the construction cannot handle.

    The message names the quantity and, where there is one, the index.
    """


class ShapeError(GeometryError):
    """An array of the wrong shape, or too few points."""


class NonFiniteError(GeometryError):
    """NaN or inf in an input (or produced from one)."""


class DegenerateError(GeometryError):
    """Zero-length edges, vanishing determinants and other singular configurations."""


class RegularityError(DegenerateError):
    """A regularity condition of a construction (e.g. eq. 11 of Björling) is violated."""


class SingularFacesWarning(UserWarning):
    """A co-normal net that is not star-shaped w.r.t. the origin: the net f has singular edges (fig. 3).

    ``faces`` holds the (k, 2) indices (i, j) of the faces of n whose
    determinant det(n_ij, n_{i+1,j}, n_{i,j+1}) is zero or has the minority
    sign.  A warning, not an error: such nets are still A-nets.
    """

    def __init__(self, message: str, faces=None):
        super().__init__(message)
        self.faces = faces


class InputTypeError(ShapeError, TypeError):
    """An argument of the wrong kind (e.g. an array where a TranslationalNet is needed).

    Also a TypeError, so code that caught the plain TypeError keeps working.
    """


def _first_bad(a: np.ndarray) -> tuple:
    idx = np.argwhere(~np.isfinite(a))[0]
    return tuple(int(i) for i in idx)


def as_points(name: str, a, *, ndim: int, min_shape: tuple[int, ...] = ()) -> np.ndarray:
    """Return ``a`` as a float64 array of shape (..., 3) with ``ndim`` dimensions.

    Raises ShapeError for a wrong shape or too few points and NonFiniteError for
    NaN or inf, naming ``name`` and the offending index.
    """
    return points_and_magnitude(name, a, ndim=ndim, min_shape=min_shape)[0]


def points_and_magnitude(name: str, a, *, ndim: int, min_shape: tuple[int, ...] = ()) -> tuple[np.ndarray, float]:
    """:func:`as_points` and the largest |coordinate| (found by the same check, 0.0 for no points)."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: expected an array of numbers, got {type(a).__name__} ({exc})") from None
    if arr.ndim != ndim or arr.shape[-1] != 3:
        want = "(" + ", ".join(["n"] * (ndim - 1) + ["3"]) + ")"
        raise ShapeError(f"{name}: expected shape {want}, got {arr.shape}")
    for axis, m in enumerate(min_shape):
        if arr.shape[axis] < m:
            raise ShapeError(f"{name}: needs at least {m} points along axis {axis}, got {arr.shape[axis]}")
    return arr, _check_magnitude(name, arr)


def _check_magnitude(name: str, arr: np.ndarray) -> float:
    """The largest |value|; NonFiniteError for NaN, inf or a value beyond MAX_COORDINATE (two reductions)."""
    if not arr.size:
        return 0.0
    hi, lo = float(arr.max()), float(arr.min())
    if not (np.isfinite(hi) and np.isfinite(lo)):
        raise NonFiniteError(f"{name}: non-finite value at index {_first_bad(arr)}")
    if max(hi, -lo) > MAX_COORDINATE:
        idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape))
        raise NonFiniteError(
            f"{name}: value {arr[idx]:.3g} at index {idx} exceeds {MAX_COORDINATE:g} in magnitude "
            "(the computation would overflow)"
        )
    return max(hi, -lo)


def as_polyline(name: str, a, *, min_points: int = 2) -> np.ndarray:
    """A (K, 3) float64 polyline with K >= ``min_points``, finite."""
    return as_points(name, a, ndim=2, min_shape=(min_points,))


def as_net(name: str, a, *, min_shape: tuple[int, int] = (2, 2)) -> np.ndarray:
    """An (M, N, 3) float64 net, finite, at least ``min_shape`` vertices."""
    return as_points(name, a, ndim=3, min_shape=min_shape)


def as_vector(name: str, a) -> np.ndarray:
    """A finite 3-vector."""
    try:
        v = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: expected a 3-vector, got {a!r}") from None
    if v.shape != (3,):
        raise ShapeError(f"{name}: expected a 3-vector, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise NonFiniteError(f"{name}: non-finite component in {v.tolist()}")
    _check_magnitude(name, v)
    return v


def as_integer(name: str, value, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int in [minimum, maximum]; ShapeError naming ``name`` otherwise.

    Accepts integral floats (2.0) but not 2.5, NaN, inf, strings or None.

    Examples
    --------
    >>> as_integer("k", 3.0, 1)
    3
    """
    if isinstance(value, (bool, np.bool_)):
        raise ShapeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    try:
        k = int(value)
        integral = k == value
    except (TypeError, ValueError, OverflowError):
        raise ShapeError(f"{name} must be an integer >= {minimum}, got {value!r}") from None
    if not integral or k < minimum:
        raise ShapeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if maximum is not None and k > maximum:
        raise ShapeError(f"{name} must be an integer <= {maximum}, got {value!r}")
    return k


def as_real(name: str, value) -> float:
    """``value`` as a finite float; GeometryError (NonFiniteError for NaN/inf) naming ``name``.

    Examples
    --------
    >>> as_real("w", "0.5")
    0.5
    """
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise GeometryError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    if abs(x) > MAX_COORDINATE:
        raise NonFiniteError(f"{name} = {x:.3g} exceeds {MAX_COORDINATE:g} in magnitude")
    return x
