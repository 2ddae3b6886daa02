"""Vector helpers of the kernel (private): products over the last axis, component-first planes, row chunks.

Two layouts are in use.  Point arrays are ``(..., 3)`` (a net is (M, N, 3));
the heavy certificates work on *component-first* planes ``(3, ...)``, where
every component is one contiguous array and elementwise arithmetic runs
several times faster.  ``dot``/``cross``/``norm``/``unit`` are for the first,
``sdot``/``scross``/``snorm`` for the second.

Long steps work in chunks of rows (:func:`row_chunks`): that bounds their
temporaries to a few megabytes whatever the net's size, and between two
chunks they call ``check()``, the caller's hook for cancellation (it raises to
stop the work).  Every result element is computed by the same arithmetic
whatever the chunk size, so chunked and unchunked results are bit for bit
the same.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

__all__ = [
    "Check",
    "CHUNK_ELEMENTS",
    "dot",
    "cross",
    "cross2",
    "norm",
    "unit",
    "sdot",
    "scross",
    "snorm",
    "sdot_into",
    "scross_into",
    "planes",
    "row_chunks",
    "chunk_rows",
]

Check = Callable[[], None] | None
"""The ``check`` keyword of the long kernel steps: called between chunks; raising stops the work."""

CHUNK_ELEMENTS = 1 << 16
"""Target number of grid elements (vertices, patches, samples) per chunk: 64k, a few MB of temporaries,
a millisecond or so of work.  Tests shrink it to check that chunking does not change results."""


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """<a, b> over the last axis.

    >>> dot(np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]))
    np.float64(32.0)
    """
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (faster than np.cross for large arrays).

    >>> cross(np.array([1.0, 0, 0]), np.array([0, 1.0, 0])).tolist()
    [0.0, 0.0, 1.0]
    """
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The z component of a x b for the first two coordinates (the top view's cross product).

    >>> float(cross2(np.array([1.0, 0.0]), np.array([0.0, 2.0])))
    2.0
    """
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def norm(a: np.ndarray) -> np.ndarray:
    """|a| over the last axis."""
    return np.sqrt(dot(a, a))


def unit(a: np.ndarray) -> np.ndarray:
    """a / |a| over the last axis (no check for zero vectors)."""
    return a / norm(a)[..., None]


def sdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """<a, b> of component-first (3, ...) arrays."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def scross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of component-first (3, ...) arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def snorm(a: np.ndarray) -> np.ndarray:
    """|a| of a component-first (3, ...) array."""
    return np.sqrt(sdot(a, a))


def sdot_into(a: np.ndarray, b: np.ndarray, out: np.ndarray, tmp: np.ndarray) -> np.ndarray:
    """<a, b> of component-first arrays into ``out``, no temporaries (``tmp``: scratch of ``out``'s shape).

    The same arithmetic as :func:`sdot`, bit for bit.
    """
    np.multiply(a[0], b[0], out=out)
    out += np.multiply(a[1], b[1], out=tmp)
    out += np.multiply(a[2], b[2], out=tmp)
    return out


def scross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray, tmp: np.ndarray) -> np.ndarray:
    """a x b of component-first arrays into ``out`` (3, ...), as :func:`scross` (``tmp``: scratch of one plane)."""
    for k, (x, y) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(a[x], b[y], out=out[k])
        out[k] -= np.multiply(a[y], b[x], out=tmp)
    return out


def planes(f: np.ndarray) -> np.ndarray:
    """An (..., 3) array component-first, (3, ...) contiguous."""
    return np.ascontiguousarray(np.moveaxis(f, -1, 0))


def chunk_rows(row_length: int, elements: int | None = None) -> int:
    """Rows per chunk for rows of ``row_length`` elements (at least 1).

    >>> chunk_rows(1000, 4096)
    4
    """
    per = CHUNK_ELEMENTS if elements is None else elements
    return max(1, int(per) // max(1, int(row_length)))


def row_chunks(n_rows: int, row_length: int, check: Check = None, *, start: int = 0) -> Iterator[tuple[int, int]]:
    """(i0, i1) row ranges covering ``start``..``n_rows``, ``check()`` called before each.

    >>> list(row_chunks(3, 1 << 15))   # 64k elements per chunk: two rows of 32k
    [(0, 2), (2, 3)]
    """
    step = chunk_rows(row_length)
    for i0 in range(start, n_rows, step):
        if check is not None:
            check()
        yield i0, min(i0 + step, n_rows)
