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

A chunk's temporaries (a few MB) are freed at its end and asked for again
by the next one.  glibc's malloc, left to itself, hands such memory back to
the system as soon as about twice the largest block freed lies unused at
the top of the heap, and every page of the next chunk is then a fresh page
fault (about 4 us per 4 kB page: 0.1-0.4 s of system time in a 2000 x 2000
``smoothness`` of about 1 s, 20k-110k faults a call, with the number
depending on what ran before).  So on glibc the kernel, when first imported,
keeps up to :data:`KEEP_FREED` bytes of freed heap and serves blocks below
:data:`MMAP_ABOVE` from the heap, larger ones from their own mappings,
returned when freed (:func:`keep_freed_pages`); a process started
with ``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_MMAP_THRESHOLD_`` or
``GLIBC_TUNABLES`` keeps its own settings.

Chunks, or bands of chunks (:func:`row_bands`), are the items the
threads of :mod:`._threads` share: ``check()`` is then called on the calling
thread as each item is handed out.
"""
from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, Iterator

import numpy as np

__all__ = [
    "Check",
    "CHUNK_ELEMENTS",
    "dot",
    "dot_into",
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
    "BAND_CHUNKS",
    "row_bands",
]

Check = Callable[[], None] | None
"""The ``check`` keyword of the long kernel steps: called between chunks; raising stops the work."""

CHUNK_ELEMENTS = 1 << 16
"""Target number of grid elements (vertices, patches, samples) per chunk: 64k, a few MB of temporaries,
a millisecond or so of work (the smoothness bands on threads take up to four of them in one chunk: about 30 MB,
within :data:`KEEP_FREED`).  Tests shrink it to check that chunking does not change results."""


KEEP_FREED = 64 << 20
"""Bytes of freed heap glibc keeps mapped (``M_TRIM_THRESHOLD``): the chunk temporaries of both threads, many times."""
MMAP_ABOVE = 32 << 20
"""Blocks from this size on get their own mapping, returned when freed (``M_MMAP_THRESHOLD``): the largest value
glibc's own adaptive threshold reaches, fixed from the start (results below it reuse the heap's pages too)."""


def keep_freed_pages() -> bool:
    """Set glibc's trim and mmap thresholds (see the module's docstring); False where it does not apply."""
    if not sys.platform.startswith("linux") or any(
            k in os.environ for k in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES")):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(mallopt(m_mmap_threshold, MMAP_ABOVE)) and bool(mallopt(m_trim_threshold, KEEP_FREED))


KEEPS_FREED_PAGES = keep_freed_pages()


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


def _einsum_rounds_each_product() -> bool:
    """Whether numpy's einsum rounds each product before adding it, as sdot does (a build whose einsum loop fuses
    them, a multiply-add, would give other bits): probed once, in its vector loop and its tail."""
    k = 67
    x, y = np.zeros((3, k)), np.zeros((3, k))
    x[0], y[0] = 1.0, -1.0
    x[1], y[1] = 1.0 + 2.0**-30, 1.0 - 2.0**-30  # the product 1 - 2^-60 rounds to 1: the sum is 0 unless fused
    return not np.einsum("ij,ij->j", x, y).any()


EINSUM_DOTS = _einsum_rounds_each_product()
"""Whether :func:`dot_into` takes einsum's one pass (else sdot's five)."""


def dot_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """<a, b> of component-first arrays (3, k) into ``out`` (k,): :func:`sdot`'s sum (a0 b0 + a1 b1) + a2 b2 in one
    einsum pass (about a quarter faster than its five), bit for bit the same but for the sign of a zero: einsum adds
    the products to +0, so where all three are -0 the result is +0, not -0, and a NaN may have another sign (the
    kernel squares such dot products, takes their absolute value or adds them to a positive number).  Where einsum
    would fuse a multiply and an add (:data:`EINSUM_DOTS` False) it is sdot's passes, in ``out``."""
    if EINSUM_DOTS:
        return np.einsum("ij,ij->j", a, b, out=out)
    return sdot_into(a, b, out, np.empty_like(out))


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


BAND_CHUNKS = 8
"""Chunks per band (:func:`row_bands`): a band is the unit of work one thread takes, a few tens of ms."""


def row_bands(n_rows: int, row_length: int, check: Check = None, *, halo: int = 0) -> Iterator[tuple[int, int]]:
    """(i0, i1) ranges of :data:`BAND_CHUNKS` chunks of rows each (see :func:`row_chunks`), ``check()`` before each.

    With ``halo``, every band after the first is ``halo`` rows shorter: a
    band that also takes the ``halo`` rows before it then still spans whole
    chunks (blocks of one size, which the allocator hands back and forth
    without new pages).  The bands depend on the net's shape only, never on
    the thread count, so a result assembled from bands is the same bit for
    bit on any number of threads.

    >>> list(row_bands(20, 1 << 15))   # chunks of two rows of 32k, bands of eight chunks
    [(0, 16), (16, 20)]
    >>> list(row_bands(40, 1 << 15, halo=1))
    [(0, 16), (16, 31), (31, 40)]
    """
    step = BAND_CHUNKS * chunk_rows(row_length)
    i0 = 0
    while i0 < n_rows:
        if check is not None:
            check()
        i1 = min(i0 + (step if i0 == 0 else max(1, step - halo)), n_rows)
        yield i0, i1
        i0 = i1
