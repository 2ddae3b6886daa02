"""The patchwork as a surface: triangle meshes of the hyperbolic paraboloids, and their rulings."""
from __future__ import annotations

import weakref

import numpy as np

from ._vec import Check, chunk_rows, planes, row_chunks, scross, sdot
from .analysis import _check_edges, _magnitude, _net, _zero_edges
from .errors import DegenerateError, ShapeError, as_integer

__all__ = ["bilinear_mesh", "rulings", "index_dtype"]


#: Most sample points (vertices, segment ends) one call may produce.
MAX_SAMPLES = 200_000_000


def _count(name: str, k, minimum: int, per: int = 1) -> int:
    """An integer >= minimum whose output of about per * k^2 (or per * k) samples stays below MAX_SAMPLES."""
    kk = as_integer(name, k, minimum)
    if per * kk > MAX_SAMPLES:
        raise ShapeError(f"{name} = {kk} gives more than {MAX_SAMPLES} samples")
    return kk


def _row_factors(k: int, Q: int) -> np.ndarray | None:
    """b / k for every column of a grid row of Q patches, where :func:`_lerp_rows` wants them (k >= 8), else None."""
    return np.tile(np.arange(k) / k, Q) if k >= 8 else None


def _lerp_rows(c0: np.ndarray, d: np.ndarray, c1: np.ndarray, k: int, out: np.ndarray,
               t: np.ndarray | None = None) -> np.ndarray:
    """out (3, r, Q k + 1): c0 + (b / k) d at b = 0..k-1 for every patch column, then c1.

    c0, d (3, r, Q): component planes of the values at the t = 0 side of a
    row of patches and their differences to the t = 1 side (made once per
    net, not per chunk); c1 (3, r): the t = 1 value of the last patch column.
    Without ``t``, one multiply and one add per b, each over every component
    and row at once, at a stride of k along the output row; from k = 8 on
    every such write is a cache line of its own, and c0 and d repeated k
    times along the row, then one multiply by ``t`` (:func:`_row_factors`)
    and one add along whole rows, is faster.  At b = 0 the value is c0
    itself, bit for bit.
    """
    Q = c0.shape[2]
    if t is not None:
        body = out[:, :, : Q * k]
        np.multiply(np.repeat(d, k, axis=-1), t, out=body)
        body += np.repeat(c0, k, axis=-1)
    else:
        body = out[:, :, : Q * k].reshape(out.shape[0], out.shape[1], Q, k)  # a view: grid column j k + b
        for b in range(k):
            dst = body[..., b]
            np.multiply(d, b / k, out=dst)
            dst += c0
    out[:, :, -1] = c1
    return out


def _interleaved(c: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out (..., 3): the component planes c (3, ...) point by point (three strided copies)."""
    for i in range(3):
        out[..., i] = c[i]
    return out


def _vertex_grid(f: np.ndarray, k: int, out: np.ndarray, check: Check = None,
                 fp: np.ndarray | None = None) -> np.ndarray:
    """The points x(a/k, b/k) of every patch on the global ((M-1)k+1, (N-1)k+1) grid, into ``out``.

    Along each net row first (the segments f_ij f_i,j+1 are shared by the
    patches on both sides), then between consecutive rows, E_i + (a / k)
    (E_i+1 - E_i): the net's vertices are grid points bit for bit.  Along
    the rows on component planes (long contiguous rows at a stride of k;
    numpy is slow along the 3 coordinates of a point), interleaved once per
    net row; between the rows on interleaved grid rows, so that every write
    of ``out`` runs along whole rows (fresh memory written at a stride of
    three is slow).  In chunks of a few net rows.  ``fp``: the net on component planes (3, M, N), if made already.
    """
    M = f.shape[0]
    C = out.shape[1]
    if fp is None:
        fp = planes(f)  # (3, M, N)
    dt = fp[:, :, 1:] - fp[:, :, :-1]  # along the rows, once
    t = _row_factors(k, f.shape[1] - 1)
    per = chunk_rows(3 * C)
    E = np.empty((3, per + 1, C))
    Ei = np.empty((per + 1, C, 3))
    d = np.empty((per, 1, C * 3))
    s = (np.arange(k) / k)[None, :, None]
    for i0, i1 in row_chunks(M - 1, 3 * C, check):
        n = i1 - i0
        e = _lerp_rows(fp[:, i0 : i1 + 1, :-1], dt[:, i0 : i1 + 1], fp[:, i0 : i1 + 1, -1], k, E[:, : n + 1], t)
        ei = _interleaved(e, Ei[: n + 1]).reshape(n + 1, 1, C * 3)
        np.subtract(ei[1:], ei[:n], out=d[:n])
        blk = out[i0 * k : i1 * k].reshape(n, k, C * 3)
        np.multiply(d[:n], s, out=blk)
        blk += ei[:n]
        if i1 == M - 1:  # the grid's last row is the net's last row, along it
            out[-1] = Ei[n]
    return out


def _normal_grid(N00, N10, N01, N11, k: int, out: np.ndarray, check: Check = None) -> int:
    """The unit normals of every patch (bilinear in its corner normals) on the global grid, into ``out``.

    N00 .. N11: (3, P, Q) component planes of the corner normals.  Grid row a
    of patch row i is E0 + (a / k) D: E0 the patch row's side s = 0 and D its
    derivative in s, both linear along the row between the patch corners (N00
    to N01, and N10 - N00 to N11 - N01; these differences are made once per
    net).  Returns the flat index of the first grid point whose normal is
    (near) zero, or -1.

    E0 and D on component planes, interleaved once per patch row; the grid
    rows built in place in ``out`` along whole rows (fresh memory written at
    a stride of three is slow) and normalised there while still in cache:
    the squares in one pass over a scratch block, the sums of their
    components, one square root and one reciprocal per point, and the three
    scaling passes.  In chunks of a few patch rows.
    """
    P = N00.shape[1]
    C = out.shape[1]
    ref2 = max(float(sdot(c, c).max()) for c in (N00, N10, N01, N11))
    tiny = 1e-26 * ref2
    first_bad = -1
    A0 = N10 - N00  # d/ds at t = 0 and t = 1 of every patch
    A1 = N11 - N01
    dE, dD = N01 - N00, A1 - A0  # their changes along t
    s = (np.arange(k) / k)[None, :, None]
    t = _row_factors(k, N00.shape[2])
    row = 3 * k * C  # a patch row of normals; patch rows per chunk
    per = chunk_rows(row)
    E0, D = np.empty((3, per, C)), np.empty((3, per, C))
    E0i, Di = np.empty((per, C, 3)), np.empty((per, C, 3))
    sq = np.empty((per * k + 1, C, 3))
    ln = np.empty((per * k + 1, C))
    for i0, i1 in row_chunks(P, row, check):
        n = i1 - i0
        e0 = _lerp_rows(N00[:, i0:i1], dE[:, i0:i1], N01[:, i0:i1, -1], k, E0[:, :n], t)  # the side s = 0
        dd = _lerp_rows(A0[:, i0:i1], dD[:, i0:i1], A1[:, i0:i1, -1], k, D[:, :n], t)  # d/ds
        e0, dd = _interleaved(e0, E0i[:n]), _interleaved(dd, Di[:n])
        rows = n * k + (i1 == P)  # the last patch row also gives the grid's last row (s = 1)
        g, q, l2 = out[i0 * k : i0 * k + rows], sq[:rows], ln[:rows]
        blk = g[: n * k].reshape(n, k, C * 3)
        np.multiply(dd.reshape(n, 1, -1), s, out=blk)
        blk += e0.reshape(n, 1, -1)
        if i1 == P:
            np.add(e0[-1], dd[-1], out=g[-1])
        np.multiply(g, g, out=q)
        np.add(q[..., 0], q[..., 1], out=l2)
        l2 += q[..., 2]
        if l2.min() <= tiny:
            bad = l2 <= tiny
            if first_bad < 0:
                a, b = np.argwhere(bad)[0]
                first_bad = (i0 * k + int(a)) * C + int(b)
            l2[bad] = 1.0
        np.sqrt(l2, out=l2)
        np.divide(1.0, l2, out=l2)
        for c in range(3):
            g[..., c] *= l2
    return first_bad


def index_dtype(count: int) -> type[np.signedinteger]:
    """The integer type of indices into ``count`` vertices: int32 below 2^31 vertices (half the memory), else int64.

    The writers form anything derived from an index (OBJ's 1-based numbers)
    in int64, so an index near 2^31 - 1 cannot overflow there.

    >>> index_dtype(4_000_000).__name__, index_dtype(2**31).__name__
    ('int32', 'int64')
    """
    return np.int32 if int(count) < 2**31 else np.int64


_TRIANGLES: weakref.WeakValueDictionary[tuple[int, int], np.ndarray] = weakref.WeakValueDictionary()
_LAST_TRIANGLES: list = []  # the most recent small index, kept alive (a slider moves, the grid stays)
_KEEP_BYTES = 64 << 20


def _grid_triangles(R: int, C: int, check: Check = None) -> np.ndarray:
    """Two triangles per cell of an R x C vertex grid (row-major ids), oriented like x_s x x_t.

    The index depends on the grid size only, so it is cached (read-only): as
    long as a mesh of that size is alive, and the last one below 64 MB always.
    One row of cells is built once; every other row is it plus a multiple of C
    (one pass over the output, along whole rows).  32-bit while the vertex
    ids fit (:func:`index_dtype`).
    """
    tri = _TRIANGLES.get((R, C))
    if tri is not None:
        return tri
    dt = index_dtype(R * C)
    tri = np.empty((R - 1, 6 * (C - 1)), dtype=dt)
    cols: np.ndarray = np.arange(C - 1, dtype=dt)[:, None]
    first = (cols + np.array([0, C, C + 1, 0, C + 1, 1], dtype=dt)).reshape(-1)  # (00, 10, 11), (00, 11, 01)
    for r0, r1 in row_chunks(R - 1, 6 * (C - 1), check):
        np.add(first, (np.arange(r0, r1, dtype=dt) * C)[:, None], out=tri[r0:r1])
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
    triangles : (T, 3) int32 array (int64 from 2^31 vertices on, see
        :func:`index_dtype`), T = 2 (M-1)(N-1) k^2, read-only (shared by
        every mesh of the same grid size)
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
    # x_s = (1-t) P + t Q, x_t = (1-s) Rr + s S; x_s x x_t is bilinear in (s, t) per patch
    fp = planes(f)
    f00, f10, f11, f01 = fp[:, :-1, :-1], fp[:, 1:, :-1], fp[:, 1:, 1:], fp[:, :-1, 1:]
    P, Q = f10 - f00, f11 - f01
    Rr, S = f01 - f00, f11 - f10
    # the net's edges are P and the last column of Q (along i), Rr and the last row of S (along j): the zero-length
    # check of _check_edges on them, before any sample is made
    if check is not None:
        check()
    _zero_edges(f, min(float(sdot(e, e).min()) for e in (P, Q[:, :, -1:], Rr, S[:, -1:])), _magnitude(f), "net")
    R, C = (M - 1) * k + 1, (N - 1) * k + 1
    V = _vertex_grid(f, k, np.empty((R, C, 3)), check, fp)
    Nn = np.empty((R, C, 3))
    g = _normal_grid(scross(P, Rr), scross(P, S), scross(Q, Rr), scross(Q, S), k, Nn, check)
    if g >= 0:
        a, b = divmod(g, C)
        raise DegenerateError(
            f"bilinear_mesh: no tangent plane at grid point ({a}, {b}) "
            f"of patch ({min(a // k, M - 2)}, {min(b // k, N - 2)})"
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
