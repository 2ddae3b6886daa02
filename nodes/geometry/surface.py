"""The patchwork as a surface: triangle meshes of the hyperbolic paraboloids, and their rulings."""
from __future__ import annotations

import weakref

import numpy as np

from ._vec import Check, chunk_rows, cross, dot, row_chunks
from .analysis import _check_edges, _net
from .errors import DegenerateError, ShapeError, as_integer

__all__ = ["bilinear_mesh", "rulings"]


#: Most sample points (vertices, segment ends) one call may produce.
MAX_SAMPLES = 200_000_000


def _count(name: str, k, minimum: int, per: int = 1) -> int:
    """An integer >= minimum whose output of about per * k^2 (or per * k) samples stays below MAX_SAMPLES."""
    kk = as_integer(name, k, minimum)
    if per * kk > MAX_SAMPLES:
        raise ShapeError(f"{name} = {kk} gives more than {MAX_SAMPLES} samples")
    return kk


def _patchwise_grid(c00, c10, c01, c11, k: int, out: np.ndarray, *, normalize: bool = False, check: Check = None):
    """Write the bilinear interpolants of per-patch corner values onto the global grid.

    c.. are (M-1, N-1, 3); out is (R, C, 3) with R = (M-1)k+1, C = (N-1)k+1.
    Grid point (ik + a, jk + b) gets patch (i, j) at (s, t) = (a/k, b/k); the
    last grid row/column takes s = 1 / t = 1 of the last patch.  Works in
    blocks of grid rows so that the strided writes stay in cache, calling
    ``check`` between them.
    With ``normalize`` the rows are scaled to unit length in the same pass and
    the flat index of the first (near-)zero vector is returned (or -1).
    """
    first_bad = -1
    ref = float(np.sqrt(max(dot(c, c).max() for c in (c00, c10, c01, c11)))) if normalize else 0.0
    P, Q = c00.shape[:2]
    R = P * k + 1
    d0, d1 = c10 - c00, c11 - c01
    rows = chunk_rows(3 * out.shape[1])
    for r0 in range(0, R, rows):
        if check is not None:
            check()
        r1 = min(r0 + rows, R)
        I = np.arange(r0, r1)
        i = np.minimum(I // k, P - 1)
        s = (I - i * k)[:, None, None] / k
        L0 = c00[i] + s * d0[i]  # (r, Q, 3) on the edge t = 0
        D = c01[i] + s * d1[i]  # on the edge t = 1
        D -= L0
        body = out[r0:r1, :-1].reshape(r1 - r0, Q, k, 3)
        tmp = np.empty_like(L0)
        for b in range(k):
            np.multiply(D, b / k, out=tmp)
            np.add(tmp, L0, out=body[:, :, b])
        np.add(L0[:, -1], D[:, -1], out=out[r0:r1, -1])
        if normalize:
            blk = out[r0:r1]
            ln = np.sqrt(dot(blk, blk))
            bad = ln <= 1e-13 * ref
            if bad.any() and first_bad < 0:
                a, b = np.argwhere(bad)[0]
                first_bad = (r0 + int(a)) * out.shape[1] + int(b)
                ln[bad] = 1.0
            blk /= ln[..., None]
    return first_bad if normalize else out


_TRIANGLES: weakref.WeakValueDictionary[tuple[int, int], np.ndarray] = weakref.WeakValueDictionary()
_LAST_TRIANGLES: list = []  # the most recent small index, kept alive (a slider moves, the grid stays)
_KEEP_BYTES = 64 << 20


def _grid_triangles(R: int, C: int, check: Check = None) -> np.ndarray:
    """Two triangles per cell of an R x C vertex grid (row-major ids), oriented like x_s x x_t.

    The index depends on the grid size only, so it is cached (read-only): as
    long as a mesh of that size is alive, and the last one below 64 MB always.
    """
    tri = _TRIANGLES.get((R, C))
    if tri is not None:
        return tri
    tri = np.empty((R - 1, C - 1, 2, 3), dtype=np.int64)
    off = np.array([[0, C, C + 1], [0, C + 1, 1]], dtype=np.int64)
    cols = np.arange(C - 1, dtype=np.int64)[None, :, None, None]
    for r0, r1 in row_chunks(R - 1, 6 * (C - 1), check):
        base = np.arange(r0, r1, dtype=np.int64)[:, None, None, None] * C + cols
        np.add(base, off, out=tri[r0:r1])
    tri = tri.reshape(-1, 3)
    tri.flags.writeable = False
    _TRIANGLES[(R, C)] = tri
    if tri.nbytes <= _KEEP_BYTES:
        _LAST_TRIANGLES[:] = [tri]
    return tri


def bilinear_mesh(f, k: int = 4, *, check: Check = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate every patch as its hyperbolic paraboloid with k x k cells.

    All patches are sampled on one global grid of ((M-1)k + 1) x ((N-1)k + 1)
    points: the grid point (i k + a, j k + b) is x(a/k, b/k) of the patch P_ij.
    Neighbouring bilinear patches agree on their common edge (both restrict to
    the straight segment), so the shared border points are exact and the mesh
    is watertight without merging.  Every grid cell is split into the triangles
    (00, 10, 11) and (00, 11, 01), oriented so that their normals point along
    x_s x x_t.

    Normals are the exact unit normals x_s x x_t of the patch containing the
    point (at patch borders, of the patch with the larger index; for C^1 nets
    both patches give the same normal there, see :func:`~nodes.geometry.analysis.c1_defect`).

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    k : int >= 1
        Cells per patch side.
    check : callable, optional
        Called between chunks of grid rows; it may raise to stop (cancellation).

    Returns
    -------
    vertices : (V, 3) float array, V = ((M-1)k+1)((N-1)k+1), row-major
    triangles : (T, 3) int64 array, T = 2 (M-1)(N-1) k^2, read-only (shared
        by every mesh of the same grid size)
    normals : (V, 3) float array of unit vectors

    Raises
    ------
    DegenerateError
        A zero-length edge, or a sample point where the patch has no tangent
        plane (x_s x x_t = 0), naming the grid point.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(2.0), indexing="ij")
    >>> V, T, Nv = bilinear_mesh(np.stack([i, j, i * j], axis=-1), k=2)
    >>> V.shape, T.shape, Nv.shape
    ((15, 3), (16, 3), (15, 3))
    >>> V[1].tolist()     # x(1/2, 0) of the first patch
    [0.0, 0.5, 0.0]
    """
    f = _net(f)
    M, N = f.shape[:2]
    k = _count("bilinear_mesh: k", k, 1)
    if ((M - 1) * k + 1) * ((N - 1) * k + 1) > MAX_SAMPLES:
        raise ShapeError(f"bilinear_mesh: k = {k} gives more than {MAX_SAMPLES} vertices for a {M} x {N} net")
    _check_edges(f, check=check)
    R, C = (M - 1) * k + 1, (N - 1) * k + 1
    f00, f10, f11, f01 = f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]
    V = _patchwise_grid(f00, f10, f01, f11, k, np.empty((R, C, 3)), check=check)
    # x_s = (1-t) P + t Q, x_t = (1-s) Rr + s S; x_s x x_t is bilinear in (s, t) per patch
    P, Q = f10 - f00, f11 - f01
    Rr, S = f01 - f00, f11 - f10
    Nn = np.empty((R, C, 3))
    g = _patchwise_grid(cross(P, Rr), cross(P, S), cross(Q, Rr), cross(Q, S), k, Nn, normalize=True, check=check)
    if g >= 0:
        a, b = divmod(g, C)
        raise DegenerateError(
            f"bilinear_mesh: no tangent plane at grid point ({a}, {b}) of patch ({min(a // k, M - 2)}, {min(b // k, N - 2)})"
        )
    Nn = Nn.reshape(-1, 3)
    return V.reshape(-1, 3), _grid_triangles(R, C, check), Nn


def rulings(f, count: int = 3, *, check: Check = None) -> np.ndarray:
    """The straight lines of both reguli of every patch, as segments.

    For each patch P_ij and each of ``count`` parameters c_k = (k + 1/2)/count,
    the e^2-regulus segment x(c_k, 0) -> x(c_k, 1) and the e^1-regulus segment
    x(0, c_k) -> x(1, c_k) (the patch edges themselves are the net's edges and
    are not repeated).

    Returns
    -------
    (2 count (M-1)(N-1), 2, 3) float array: first all e^2-regulus segments,
    then all e^1-regulus segments, each block ordered by (i, j, k).

    Examples
    --------
    >>> f = np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]], float)
    >>> L = rulings(f, 1)
    >>> L.shape, L[0].tolist()
    ((2, 2, 3), [[0.5, 0.0, 0.0], [0.5, 1.0, 0.5]])
    """
    f = _net(f)
    M, N = f.shape[:2]
    count = _count("rulings: count", count, 1, 4 * (M - 1) * (N - 1))
    _check_edges(f, check=check)
    c = ((np.arange(count) + 0.5) / count)[None, None, :, None]
    out = np.empty((2, M - 1, N - 1, count, 2, 3))
    for i0, i1 in row_chunks(M - 1, 4 * (N - 1) * count, check):
        f00, f10, f11, f01 = (x[i0:i1, :, None, :] for x in (f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]))
        fam2, fam1 = out[0, i0:i1], out[1, i0:i1]
        np.add(f00, c * (f10 - f00), out=fam2[..., 0, :])  # s = c, t from 0 to 1
        np.add(f01, c * (f11 - f01), out=fam2[..., 1, :])
        np.add(f00, c * (f01 - f00), out=fam1[..., 0, :])  # t = c, s from 0 to 1
        np.add(f10, c * (f11 - f10), out=fam1[..., 1, :])
    return out.reshape(-1, 2, 3)
