"""Smoothness certificates and panel measures of nets of bilinear patches.

A net ``f`` is an (M, N, 3) array, ``f[i, j]`` = f_ij.  The bilinear patch
P_ij has the corners f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1} and the
parametrisation

    x(s, t) = (1-s)(1-t) f_ij + s(1-t) f_{i+1,j} + (1-s)t f_{i,j+1} + st f_{i+1,j+1},

s, t in [0, 1].  A *row polyline* is f_i. (i fixed), a *column polyline* is
f_.j (j fixed) (paper sec. 2).  Theorem 2 / Lemma 1: the patches join to a
C^1 surface iff (i) every vertex star is planar and (ii) the edges joining two
neighbouring net polylines are parallel to one plane (conoidal strips).

The certificates are

* :func:`star_planarity` -- (i), per vertex;
* :func:`conoidal_defect` -- (ii), per strip;
* :func:`c1_defect` -- the largest angle between the tangent planes of the
  two patches along every interior edge, in closed form (Lemma 1);
* :func:`smoothness` -- the maxima of the three, as floats.

Every function accepts an (M, N, 3) array or an
:class:`~nodes.geometry.types.AffineMinimalNet`.

The certificates run over bands of rows on the threads of
:mod:`nodes.geometry._threads` (``HYPARFLOW_THREADS``), and
:func:`panel_table` over chunks of rows (:data:`PANEL_THREADS`); the bands
depend on the net's shape only, and no patch's, edge's or vertex's
arithmetic depends on the band or chunk it is computed in, so every thread
count gives the same bits, and the first failure in row order is the one
raised.
``check()`` is called on the calling thread as each band or chunk is handed
out; when it raises, the work in flight is waited for and nothing more
starts.
"""
from __future__ import annotations

import itertools
import threading
from collections.abc import Callable

import numpy as np

from . import _vec
from ._area import AREA_WORK as _AREA_WORK
from ._area import QUADRATIC_MAX, corner_squares, dot_into, order_span
from ._area import areas as exact_areas
from ._area import coefficients as area_coefficients
from ._certify import Deferred, certify, column_strip_defects
from ._threads import CHUNK_THREADS, map_ordered, on_chunk_thread, thread_count
from ._vec import Check, dot, norm, planes, row_bands, row_chunks, scross, scross_into, sdot
from .errors import DegenerateError, as_integer, points_and_magnitude
from .types import AffineMinimalNet

__all__ = [
    "star_planarity",
    "conoidal_defect",
    "c1_defect",
    "smoothness",
    "smoothness_fields",
    "ruling_angles",
    "twist",
    "warp",
    "patch_area",
    "panel_table",
]


# --------------------------------------------------------------------------- helpers


def _net(f, name: str = "net") -> np.ndarray:
    return _net_magnitude(f, name)[0]


def _net_magnitude(f, name: str = "net") -> tuple[np.ndarray, float]:
    """The validated net and its largest |coordinate| (from the same check)."""
    if isinstance(f, AffineMinimalNet):
        f = f.points
    return points_and_magnitude(name, f, ndim=3, min_shape=(2, 2))


def _scale(f: np.ndarray) -> float:
    """Diagonal of the bounding box of a net (M, N, 3)."""
    ext = np.array([float(f[..., k].max()) - float(f[..., k].min()) for k in range(3)])
    return float(np.sqrt((ext * ext).sum()))


def _first_zero_edge(f: np.ndarray, tol: float, name: str) -> None:
    """Raise DegenerateError for the first edge shorter than ``tol`` (edges along i first, then along j)."""
    for axis, label in ((0, "f[i+1,j] - f[i,j]"), (1, "f[i,j+1] - f[i,j]")):
        n_rows = f.shape[0] - (axis == 0)
        for i0, i1 in row_chunks(n_rows, f.shape[1]):
            e = np.diff(f[i0 : i1 + (axis == 0)], axis=axis)
            ee = dot(e, e)
            bad = ee <= tol * tol
            if bad.any():
                a, b = (int(k) for k in np.argwhere(bad)[0])
                raise DegenerateError(
                    f"{name}: zero-length edge {label} at index (i, j) = ({a + i0}, {b}), "
                    f"length {float(np.sqrt(ee[a, b])):.3g}"
                )


_EDGE_RTOL = 1e-13  # an edge shorter than this times the net's bounding-box diagonal has zero length


def _zero_edges(f: np.ndarray, shortest2: float, magnitude: float, name: str) -> None:
    """Raise DegenerateError if the shortest squared edge length ``shortest2`` is zero relative to the net.

    The diagonal is at most 2 sqrt(3) times the largest |coordinate|, so the
    bounding box is only computed when the shortest edge is near that bound.
    """
    tiny = np.finfo(float).tiny
    if shortest2 > (_EDGE_RTOL * max(2.0 * np.sqrt(3.0) * magnitude, tiny)) ** 2:
        return
    tol = _EDGE_RTOL * max(_scale(f), tiny)
    if shortest2 <= tol * tol:
        _first_zero_edge(f, tol, name)


def _check_edges(f: np.ndarray, name: str = "net", *, check: Check = None, magnitude: float | None = None) -> None:
    """Raise DegenerateError for the first zero-length edge (relative to the net's size)."""
    M, N = f.shape[:2]
    shortest = np.inf
    for i0, i1 in row_chunks(M, 2 * N, check):
        g = f[max(i0 - 1, 0) : i1]
        for e in (g[1:] - g[:-1], g[-(i1 - i0) :, 1:] - g[-(i1 - i0) :, :-1]):
            if e.size:
                shortest = min(shortest, float(np.einsum("...k,...k->...", e, e).min()))
    _zero_edges(f, shortest, _magnitude(f) if magnitude is None else magnitude, name)


def _magnitude(f: np.ndarray) -> float:
    return max(float(f.max()), -float(f.min())) if f.size else 0.0


def _dimensionless(f: np.ndarray, magnitude: float | None = None) -> np.ndarray:
    """``f`` scaled by a power of two when its coordinates are huge or tiny.

    The certificates and panel ratios are invariant under uniform scaling, but
    they multiply up to about ten coordinates, which overflows float64 for
    coordinates near 1e30 (and underflows for tiny ones). A power-of-two scale
    is exact, and nets of ordinary size are returned untouched, bit for bit.
    ``magnitude``: the largest |coordinate| if known.
    """
    m = _magnitude(f) if magnitude is None else magnitude
    if m == 0.0 or 2.0**-32 <= m <= 2.0**32:
        return f
    return np.ldexp(f, -int(np.frexp(m)[1]))


# --------------------------------------------------------------------------- the pass


def _merge_deferred(bad: Deferred, band: Deferred, lo: int) -> None:
    """Add the failures of a band whose first row is ``lo`` to ``bad``: the shortest edge, the first (i, j) of each."""
    bad.shortest = min(bad.shortest, band.shortest)
    for slot in ("collinear", "singular_rows", "singular_cols"):
        got = getattr(band, slot)
        if got is not None:
            got = (got[0] + lo,) + tuple(got[1:])
            cur = getattr(bad, slot)
            if cur is None or got[:2] < cur[:2]:
                setattr(bad, slot, got)


def _certify_bands(g: np.ndarray, check: Check, bad: Deferred, *, star: bool, c1: bool, conoidal: bool,
                   reduce: bool):
    """:func:`certify` of a net as bands of vertex rows (:func:`row_bands`), on the threads of :mod:`._threads`,
    and with ``conoidal`` the strips between columns (:func:`column_strip_defects`) in its blocks of columns, items
    of the same threads after the bands (so the first blocks run beside the last bands).

    The band of rows a .. b-1 is certified as the net of rows a-1 .. b (the
    rows beyond it give its first and last rows their stars), its stars
    computed for its own rows only; every edge, patch and strip it holds is
    certified whole.  So the stars, the C^1 angles and the strips of the
    net's rows are those of one pass (each from the same arithmetic), the
    maxima are the maxima of the bands' and the first failures the first of
    the bands'.  The bands and blocks depend on the net's shape only: any
    thread count gives the same bits.  ``check()`` runs on the calling thread
    between items.  On threads a band is one chunk of :func:`certify` (about
    130k vertices, 30 MB of temporaries; the bands of nets wider than 8k
    columns, beyond 4 CHUNK_ELEMENTS vertices, keep certify's chunks): its
    fewer numpy calls (each one a turn of the GIL) made the 2000 x 2000
    smoothness 7-20 % faster on two threads than chunks of 32k (nets of 700
    to 5700 columns 6-26 %, the net with 1e-3 noise 23 %), where on one
    thread they were 1-3 % slower: on the calling thread alone
    (``HYPARFLOW_THREADS=1``, the sweep workers) the bands keep certify's
    chunks of 32k.  Returns :func:`certify`'s results and the column strips'
    defects (None without ``conoidal``).
    """
    R, C = g.shape[:2]
    whole = thread_count() > 1 and not on_chunk_thread()  # the bands on threads (map_ordered): one chunk each
    most = 4 * _vec.CHUNK_ELEMENTS  # vertices of a band taken as one chunk (a band of a very wide net has more)

    def band(ab):
        a, b = ab
        lo, hi = max(a - 1, 0), min(b + 1, R)
        got = Deferred()  # numpy's errstate is the caller's: map_ordered runs each band in a copy of its context
        rows = hi - lo - 1 if whole and (hi - lo) * C <= most else None
        res = certify(g[lo:hi], None, got, star=star, c1=c1, conoidal=conoidal, reduce=reduce,
                      star_rows=(a - lo, b - lo), chunk_rows=rows)
        return a, b, lo, got, res

    def item(job):
        kind, span = job
        if kind == "block":
            return kind, span, column_strip_defects(g[:, span[0] : span[1] + 1], None)
        return kind, span, band(span)

    out_star = None if (reduce or not star) else np.empty((R, C))
    out_rows = None if (reduce or not c1) else np.empty((max(R - 2, 0), C - 1))
    out_cols = None if (reduce or not c1) else np.empty((R - 1, max(C - 2, 0)))
    out_con = np.empty(R - 1) if conoidal else None
    out_conc = np.empty(C - 1) if conoidal else None
    top_star = top_c1 = 0.0
    jobs = itertools.chain((("band", ab) for ab in row_bands(R, 4 * C, check, halo=1)),
                           (("block", j) for j in (row_chunks(C - 1, R, check) if conoidal else ())))
    for kind, span, got_item in map_ordered(item, jobs):
        if kind == "block":
            assert out_conc is not None
            out_conc[span[0] : span[1]] = got_item
            continue
        a, b, lo, got, res = got_item
        _merge_deferred(bad, got, lo)
        p1 = min(b, R - 1)  # the band's own patch rows: a .. p1 - 1
        if reduce:
            st, c1m, con = res
            top_star = max(top_star, st) if star else top_star
            top_c1 = max(top_c1, c1m) if c1 else top_c1
        else:
            st, c1r, c1c, con = res
            if out_star is not None:
                out_star[a:b] = st[a - lo : b - lo]
            if out_rows is not None and out_cols is not None:
                e0, e1 = max(a, 1), min(b, R - 1)  # edge rows between patch rows e - 1 and e
                if e1 > e0:
                    out_rows[e0 - 1 : e1 - 1] = c1r[e0 - lo - 1 : e1 - lo - 1]
                out_cols[a:p1] = c1c[a - lo : p1 - lo]
        if out_con is not None and con is not None:
            out_con[a:p1] = con[a - lo : p1 - lo]
    if reduce:
        return ((top_star if star else None), (top_c1 if c1 else None), out_con), out_conc
    return (out_star, out_rows, out_cols, out_con), out_conc


def _certificates(f: np.ndarray, check: Check, *, magnitude: float, star: bool = False, c1: bool = False,
                  conoidal: bool = False, reduce: bool = False, name: str = "net"):
    """star (M, N), (c1 along rows, c1 along cols), (conoidal rows, cols) of a validated net; errors in order.

    One pass over bands of rows computes what is asked for (see :mod:`._certify`
    and :func:`_certify_bands`); the conoidal strips between columns take a
    second pass over blocks of columns, items of the same threads after the
    bands (:mod:`._threads`).  The first failure is raised after the pass: a
    zero-length edge, then a star with collinear edges, then a point without
    tangent plane.  ``magnitude``: the net's largest |coordinate|.  With
    ``reduce`` the star and C1 results are their maxima.
    """
    m = magnitude
    g = _dimensionless(f, m)
    if g is not f:
        m = _magnitude(g)
    bad = Deferred()
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        res, conc = _certify_bands(g, check, bad, star=star, c1=c1, conoidal=conoidal, reduce=reduce)
        _zero_edges(g, bad.shortest, m, name)
        if bad.collinear is not None:
            i, j = bad.collinear
            raise DegenerateError(f"{name}: vertex star at index (i, j) = ({i}, {j}) has collinear edges")
    if bad.singular_rows is not None:
        i, j, t = bad.singular_rows
        raise DegenerateError(
            f"{name}: a patch next to the edge f[i,j] f[i,j+1] at (i, j) = ({i}, {j}) "
            f"has no tangent plane at parameter t = {t:g} (singular point)"
        )
    if bad.singular_cols is not None:
        i, j, t = bad.singular_cols
        raise DegenerateError(
            f"{name}: a patch next to the edge f[i,j] f[i+1,j] at (i, j) = ({i}, {j}) "
            f"has no tangent plane at parameter s = {t:g} (singular point)"
        )
    if reduce:
        st, c1m, conr = res
        return st, c1m, (conr, conc)
    st, c1r, c1c, conr = res
    return st, (c1r, c1c), (conr, conc)


# --------------------------------------------------------------------------- (i) planar stars


def star_planarity(f, *, check: Check = None) -> np.ndarray:
    """Planarity defect of every vertex star (Theorem 2 (i), A-net condition).

    The defect at f_ij is the smallest singular value of the k x 3 matrix of
    the unit edge vectors leaving f_ij (k = 4 inside, 3 on the border), i.e.
    sqrt(sum_k <e_k, m>^2) for the best-fitting plane normal m: dimensionless,
    0 exactly for a planar star, sqrt(2) sin(angle / 2) ~ angle / sqrt(2) for
    one edge of four tilted out of the plane of the others.  The four corner vertices
    (two edges) always have defect 0.  It is computed from the cross-product
    vertex normal refined by one least-squares step, which is accurate to
    relative O(defect^2) and keeps planar stars at rounding level (~1e-16).

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet, M, N >= 2

    Returns
    -------
    (M, N) float array

    Raises
    ------
    DegenerateError
        For a zero-length edge or a star whose edges are all collinear,
        naming the index.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> flat = np.stack([i, j, 0 * i], axis=-1)
    >>> float(star_planarity(flat).max())
    0.0
    >>> bent = flat.copy(); bent[1, 1, 2] = 0.5
    >>> bool(star_planarity(bent)[1, 1] > 0.1)
    True
    """
    f, m = _net_magnitude(f)
    return _certificates(f, check, magnitude=m, star=True)[0]


# --------------------------------------------------------------------------- (ii) conoidal strips


def conoidal_defect(f, *, check: Check = None) -> tuple[np.ndarray, np.ndarray]:
    """How far each strip is from being conoidal (Theorem 2 (ii), Lemma 1 2.).

    ``rows[i]`` measures the strip between the row polylines f_i. and
    f_{i+1}.: the edges f_{i+1,j} - f_ij, j = 0..N-1, should all be parallel to
    one plane (the directing plane E^1_i).  ``cols[j]`` does the same for the
    edges f_{i,j+1} - f_ij, i = 0..M-1.  The defect is the smallest singular
    value of the stack of unit edge vectors (dimensionless; 0 iff they are
    parallel to a plane; 0 for strips of fewer than 3 edges).

    Returns
    -------
    rows : (M-1,) float array
    cols : (N-1,) float array

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> f = np.stack([i, j, i * j], axis=-1)          # a hyperbolic paraboloid
    >>> rows, cols = conoidal_defect(f)
    >>> rows.shape, cols.shape, bool(max(rows.max(), cols.max()) < 1e-12)
    ((2,), (3,), True)
    """
    f, m = _net_magnitude(f)
    return _certificates(f, check, magnitude=m, conoidal=True)[2]


# --------------------------------------------------------------------------- C1 across edges


def c1_defect(f, samples: int = 5, *, check: Check = None) -> tuple[np.ndarray, np.ndarray]:
    """Largest angle between the tangent planes of the two patches along every interior edge.

    Lemma 1 in closed form: along an edge the normals x_s x x_t of both
    bilinear patches are linear in the edge parameter t, so the sine and the
    cosine of the angle between them are quadratics in t (times |e|): the
    sine's has the determinants of the vertex stars at the two ends and the
    conoidal determinant of the strip as its coefficients.  The result
    (radians, in [0, pi]) is the largest angle over the whole edge, never
    below it: exact (to rounding) where it exceeds 1e-12 or is attained at an
    end of the edge, and otherwise a bound from the Bernstein coefficients
    (see :mod:`nodes.geometry._certify`).  No sampling: three determinants and
    three dot products per edge.

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    samples : int >= 1
        Accepted for compatibility and checked, no longer used: the angle
        is the largest over the whole edge, not over samples.

    Returns
    -------
    along_rows : (M-2, N-1) array
        ``along_rows[i-1, j]`` for the edge f_ij f_{i,j+1} (on row polyline i,
        i = 1..M-2) between the patches P_{i-1,j} and P_ij.
    along_cols : (M-1, N-2) array
        ``along_cols[i, j-1]`` for the edge f_ij f_{i+1,j} (on column polyline
        j, j = 1..N-2) between the patches P_{i,j-1} and P_ij.

    Raises
    ------
    DegenerateError
        For a zero-length edge or a patch without tangent plane at a point of
        an edge (naming the edge and the parameter).

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    >>> f = np.stack([i, j, i * j], axis=-1)          # one paraboloid z = xy, cut up
    >>> rows, cols = c1_defect(f)
    >>> rows.shape, cols.shape, bool(max(rows.max(), cols.max()) < 1e-12)
    ((2, 3), (3, 2), True)
    >>> f[1, 1, 2] += 0.1                             # a kink at f_11
    >>> bool(c1_defect(f)[0][0, 0] > 0.01)
    True
    """
    f, m = _net_magnitude(f)
    samples = as_integer("c1_defect: samples", samples, 1, 1000)
    return _certificates(f, check, magnitude=m, c1=True)[1]


def smoothness(f, samples: int = 5, *, check: Check = None) -> dict[str, float]:
    """The three smoothness certificates reduced to their maxima.

    Returns
    -------
    dict
        ``star_planarity`` (max of :func:`star_planarity`), ``conoidal`` (max of
        both arrays of :func:`conoidal_defect`) and ``c1_angle`` (radians, max of
        :func:`c1_defect`), all Python floats (0.0 where there is nothing to test).
        Computed in one pass without the per-edge arrays; ``samples`` as in
        :func:`c1_defect` (unused).

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> s = smoothness(np.stack([i, j, i * j], axis=-1))
    >>> sorted(s), all(v < 1e-12 for v in s.values())
    (['c1_angle', 'conoidal', 'star_planarity'], True)
    """
    f, m = _net_magnitude(f)
    samples = as_integer("smoothness: samples", samples, 1, 1000)
    st, c1, con = _certificates(f, check, magnitude=m, star=True, c1=True, conoidal=True, reduce=True)
    return {
        "star_planarity": st,
        "conoidal": float(max((a.max() for a in con if a.size), default=0.0)),
        "c1_angle": c1,
    }


def smoothness_fields(f, samples: int = 5, *, check: Check = None) -> dict[str, np.ndarray]:
    """All three certificates at once, per vertex, strip and edge (one pass over the rows, one over the column strips).

    Returns
    -------
    dict
        ``star`` (:func:`star_planarity`), ``conoidal_rows``,
        ``conoidal_cols`` (:func:`conoidal_defect`), ``c1_along_rows``,
        ``c1_along_cols`` (:func:`c1_defect`): the same arrays, computed
        together, with the same errors.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> d = smoothness_fields(np.stack([i, j, i * j], axis=-1))
    >>> d["star"].shape, d["c1_along_rows"].shape, d["conoidal_cols"].shape
    ((3, 4), (1, 3), (3,))
    """
    f, m = _net_magnitude(f)
    samples = as_integer("smoothness: samples", samples, 1, 1000)
    st, (c1r, c1c), (conr, conc) = _certificates(f, check, magnitude=m, star=True, c1=True, conoidal=True)
    return {"star": st, "conoidal_rows": conr, "conoidal_cols": conc, "c1_along_rows": c1r, "c1_along_cols": c1c}


# --------------------------------------------------------------------------- panel measures


def _corners(f: np.ndarray):
    """f00, f10, f11, f01 of every patch: views (M-1, N-1, 3)."""
    return f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]


def _pcorners(g: np.ndarray):
    """f00, f10, f11, f01 of every patch of a component-first net: views (3, M-1, N-1)."""
    return g[:, :-1, :-1], g[:, 1:, :-1], g[:, 1:, 1:], g[:, :-1, 1:]


def _planes(f: np.ndarray) -> np.ndarray:
    """The net component-first, (3, M, N) contiguous: plane arithmetic is much faster."""
    return np.ascontiguousarray(np.moveaxis(f, -1, 0))


def _sangle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c = scross(a, b)
    return np.arctan2(np.sqrt(sdot(c, c)), sdot(a, b))


def _per_patch(f: np.ndarray, kernel, check: Check, *, ratios: bool = True) -> np.ndarray:
    """``kernel(g)`` (g: component-first rows of the net) over chunks of patch rows, concatenated.

    Every measure is local to its patch, so the chunking does not change a bit
    of the result.  ``ratios``: the measure is invariant under scaling, so the
    net is made dimensionless first (see :func:`_dimensionless`).
    """
    _check_edges(f, check=check)
    if ratios:
        f = _dimensionless(f)
    M, N = f.shape[:2]
    parts = [kernel(planes(f[i0 : i1 + 1])) for i0, i1 in row_chunks(M - 1, N, check)]
    return np.concatenate(parts) if parts else np.zeros((0, N - 1))


def _ruling_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    out = np.empty(f00.shape[1:] + (4,))
    out[..., 0] = _sangle(f10 - f00, f01 - f00)
    out[..., 1] = _sangle(f11 - f10, f00 - f10)
    out[..., 2] = _sangle(f01 - f11, f10 - f11)
    out[..., 3] = _sangle(f00 - f01, f11 - f01)
    return out


def ruling_angles(f, *, check: Check = None) -> np.ndarray:
    """Angle between the two rulings at each corner of each patch (radians, in (0, pi)).

    For P_ij the corners are ordered f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1};
    at each corner the angle is the one between the two patch edges leaving
    it (the e^1 and e^2 rulings through that corner).  Practical panels want
    it away from 0 and pi (paper sec. 2, "discrete affine and Euclidean minimal
    surfaces"); it is pi/2 everywhere for an orthogonal net.

    Returns
    -------
    (M-1, N-1, 4) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]], float)
    >>> bool(np.allclose(ruling_angles(f)[0, 0, 0], np.pi / 2))
    True
    """
    return _per_patch(_net(f), _ruling_kernel, check)


def _mean_edge(f00, f10, f11, f01) -> np.ndarray:
    return 0.25 * (norm(f10 - f00) + norm(f11 - f10) + norm(f01 - f11) + norm(f00 - f01))


def _smean_edge(g: np.ndarray) -> np.ndarray:
    """Mean edge length of every patch of a component-first net (3, M, N)."""
    e1 = g[:, 1:] - g[:, :-1]
    l1 = np.sqrt(sdot(e1, e1))
    e2 = g[:, :, 1:] - g[:, :, :-1]
    l2 = np.sqrt(sdot(e2, e2))
    return 0.25 * ((l1[:, :-1] + l1[:, 1:]) + (l2[:-1] + l2[1:]))


def _twist_vectors(f: np.ndarray) -> np.ndarray:
    """x_st = f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}, parallel to the patch axis."""
    f00, f10, f11, f01 = _corners(f)
    return (f00 - f10) + (f11 - f01)


def _twist_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    t = (f00 - f10) + (f11 - f01)
    return np.sqrt(sdot(t, t)) / _smean_edge(g)


def twist(f, *, check: Check = None) -> np.ndarray:
    """Dimensionless twist of every patch: |x_st| / mean edge length.

    x_st = f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1} is the (constant) mixed
    derivative of the bilinear patch, parallel to its axis (sec. 2).  0 for a
    parallelogram (planar, untwisted panel).

    Returns
    -------
    (M-1, N-1) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, -0.5], [0, 1, 0.5]], [[1, 0, 0.5], [1, 1, -0.5]]])
    >>> round(float(twist(f)[0, 0]), 6)   # |(0, 0, -2)| / sqrt(2)
    1.414214
    """
    return _per_patch(_net(f), _twist_kernel, check)


def _warp_kernel(g: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    d1, d2 = f11 - f00, f01 - f10
    c = scross(d1, d2)
    cn = np.sqrt(sdot(c, c))
    bad = cn <= 1e-14 * np.sqrt(sdot(d1, d1) * sdot(d2, d2))
    if bad.any():
        raise _ParallelDiagonals(np.argwhere(bad)[0])
    return np.abs(sdot(f10 - f00, c)) / cn / _smean_edge(g)


class _ParallelDiagonals(Exception):
    def __init__(self, where):
        self.where = where


def _warps(f: np.ndarray, check: Check) -> np.ndarray:
    M, N = f.shape[:2]
    _check_edges(f, check=check)
    g = _dimensionless(f)
    parts = []
    for i0, i1 in row_chunks(M - 1, N, check):
        try:
            parts.append(_warp_kernel(planes(g[i0 : i1 + 1])))
        except _ParallelDiagonals as exc:
            i, j = (int(k) for k in exc.where)
            raise DegenerateError(f"net: patch (i, j) = ({i + i0}, {j}) has parallel diagonals") from None
    return np.concatenate(parts)


def warp(f, *, check: Check = None) -> np.ndarray:
    """Distance between the two diagonals of every patch / mean edge length.

    The diagonal lines f_ij f_{i+1,j+1} and f_{i+1,j} f_{i,j+1} meet iff the
    quad is planar; their distance measures how skew the panel is.  It equals
    |det(f10 - f00, d1, d2)| / |d1 x d2| with the diagonal vectors d1, d2.

    Returns
    -------
    (M-1, N-1) float array

    Raises
    ------
    DegenerateError
        If the diagonals of a patch are parallel (naming the patch).

    Examples
    --------
    >>> f = np.array([[[0, 0, -0.5], [0, 1, 0.5]], [[1, 0, 0.5], [1, 1, -0.5]]])
    >>> round(float(warp(f)[0, 0]), 6)   # diagonals at z = -0.5 and z = 0.5, edges sqrt(2)
    0.707107
    """
    return _warps(_net(f), check)


def _area_weights(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(W (order^2, 4), w (order^2,)): x_s x x_t at the Gauss points from PR, PS, QR, QS, and the weights."""
    x, w = np.polynomial.legendre.leggauss(order)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    s, t = np.repeat(x, order), np.tile(x, order)
    W = np.stack([(1 - t) * (1 - s), (1 - t) * s, t * (1 - s), t * s], axis=1)
    return W, np.repeat(w, order) * np.tile(w, order)


def _area_kernel(g: np.ndarray, W: np.ndarray, wts: np.ndarray) -> np.ndarray:
    f00, f10, f11, f01 = _pcorners(g)
    P, Q = f10 - f00, f11 - f01  # x_s = (1-t) P + t Q
    Rr, S = f01 - f00, f11 - f10  # x_t = (1-s) R + s S
    X = np.stack([scross(P, Rr), scross(P, S), scross(Q, Rr), scross(Q, S)], axis=1)  # (3, 4, r, C)
    shape = X.shape[2:]
    X = X.reshape(3, 4, -1)
    sq = 0.0
    for k in range(3):  # the normal x_s x x_t at every Gauss point: one small matrix product per component
        Ck = W @ X[k]
        sq = sq + Ck * Ck
    return (wts @ np.sqrt(sq)).reshape(shape)


def _power_of_two(f: np.ndarray, g: np.ndarray) -> float:
    """The exact factor f / g of a net and its :func:`_dimensionless` copy (1.0 when they are the same)."""
    if g is f:
        return 1.0
    m = _magnitude(f)
    return float(np.ldexp(1.0, int(np.frexp(m)[1]))) if m else 1.0


def patch_area(f, order: int | None = None, *, check: Check = None) -> np.ndarray:
    """Area of every bilinear patch, to 1e-9 relative (or by a fixed Gauss rule).

    The normal x_s x x_t of a bilinear patch is affine in (s, t), so its
    length is analytic on the unit square; its distance from zero bounds the
    Gauss-Legendre error, which chooses the number of points per patch: 3 x 3
    for the patches of a fine net, more for twisted ones, and a patch twisted
    beyond what 24 x 24 points reach is split into four (see
    :mod:`nodes.geometry._area`).  Exact for parallelograms; good to 1e-9
    relative (a bound, not an estimate) for any patch with a tangent plane
    everywhere, flat or twisted by pi/2 and more (checked against nested
    adaptive quadrature).

    Parameters
    ----------
    f : (M, N, 3) array or AffineMinimalNet
    order : int, optional
        Use the order x order Gauss-Legendre rule on every patch instead (the
        former behaviour: order 4 is off by up to 5 % on patches twisted by
        pi/2 whose normal nearly vanishes inside).

    Returns
    -------
    (M-1, N-1) float array

    Examples
    --------
    >>> f = np.array([[[0, 0, 0], [0, 2, 0]], [[3, 0, 0], [3, 2, 0]]], float)
    >>> round(float(patch_area(f)[0, 0]), 12)
    6.0
    >>> h = np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]], float)   # z = xy on the unit square
    >>> round(float(patch_area(h)[0, 0]), 12)   # the integral of sqrt(1 + x^2 + y^2)
    1.280789275273
    """
    if order is not None:
        f = _net(f)
        order = as_integer("patch_area: order", order, 1, 100)
        W, wts = _area_weights(order)
        return _per_patch(f, lambda g: _area_kernel(g, W, wts), check, ratios=False)
    f, m = _net_magnitude(f)
    M, N = f.shape[:2]
    g = _dimensionless(f, m)
    scale = _power_of_two(f, g)
    gm = m if g is f else _magnitude(g)
    out = np.empty((M - 1, N - 1))
    for i0, i1 in row_chunks(M - 1, 4 * N, check):
        E1, E2, _, _ = _flat_edges(planes(g[i0 : i1 + 1]), lambda sh: _zero_edges(g, sh, gm, "net"))
        r, L = i1 - i0, (i1 - i0) * N
        P, S, R = E1[:, :L], E1[:, 1 : L + 1], E2[:, :L]
        N0, a, b = _flat_normals(P, R, S - P, r, N)
        out[i0:i1] = exact_areas(N0, a, b).reshape(r, N)[:, : N - 1]
    return out * (scale * scale) if scale != 1.0 else out


def _flat_edges(g: np.ndarray, edges_ok, scratch: _PanelScratch | None = None):
    """The edges of component-first rows g (3, r + 1, C) as flat rows of C, and their squared lengths.

    E1[:, k] runs from vertex k down (f_i+1,j - f_ij), E2[:, k] from vertex k
    to k + 1 (the last of each row is padding, its squared length inf); both
    have a zero slack after the last row, so that the edges of patch k are
    E1[:, k], E1[:, k + 1], E2[:, k], E2[:, k + C].  ``edges_ok(shortest2)`` gets the shortest squared
    edge (it raises for a zero-length one).  ``scratch``: the buffers to fill
    (see :class:`_PanelScratch`), for rows of its shape.
    """
    _, r1, C = g.shape
    L = (r1 - 1) * C
    G = g.reshape(3, r1 * C)
    if scratch is None:
        E1, E2 = np.zeros((3, L + 1)), np.zeros((3, L + C))
        l1, l2 = np.empty(L + 1), np.empty(L + C)
    else:
        E1, E2, l1, l2 = scratch.E1, scratch.E2, scratch.l1, scratch.l2
    np.subtract(G[:, C:], G[:, :-C], out=E1[:, :L])  # the slack columns stay zero
    np.subtract(G[:, 1:], G[:, :-1], out=E2[:, : L + C - 1])
    dot_into(E1, E1, l1)  # squares: the same bits as sdot
    dot_into(E2, E2, l2)
    l2[C - 1 :: C] = np.inf  # the padding (from the end of one row to the start of the next) is no edge
    edges_ok(min(float(l1[:L].min()), float(l2.min())))
    return E1, E2, l1, l2


def _flat_normals(P, R, T, r: int, C: int, out: np.ndarray | None = None, tmp: np.ndarray | None = None):
    """N0, a, b (N(s, t) = N0 + s a + t b, see :mod:`._area`) of flat patch rows; the padding copies its neighbour.

    ``out`` (3, 3, r C) and ``tmp`` (r C,): where to compute them (the same numbers, without temporaries).
    """
    if out is None or tmp is None:
        N0, a, b = scross(P, R), scross(P, T), scross(T, R)
    else:
        N0, a, b = (scross_into(x, y, o, tmp) for (x, y), o in zip(((P, R), (P, T), (T, R)), out))
    for v in (N0, a, b):  # the padding patch gets its left neighbour's rule: nothing to split, no extra group
        v2 = v.reshape(3, r, C)
        v2[:, :, C - 1] = v2[:, :, C - 2]
    return N0, a, b


RIGHT_COT2 = 1e-4
"""Up to this squared cotangent (corners within 0.01 rad of a right angle) :func:`angle_from_cot2` sums four terms
of the arctangent's series at pi/2 instead of calling np.arctan."""

_HALF_PI = np.pi / 2
_HALF_PI_LO = 6.123233995736766e-17  # pi / 2 - _HALF_PI, the rest of pi / 2 beyond the double


def angle_from_cot2(w: np.ndarray, out: np.ndarray, root: np.ndarray, alt: np.ndarray, far: np.ndarray) -> np.ndarray:
    """arctan(1 / sqrt(w)) of every w = cot^2 >= 0 (inf gives 0, NaN stays NaN), into ``out``.

    For w <= RIGHT_COT2 (the corners of a fine, nearly orthogonal net) it is
    pi/2 - arctan(c), c = sqrt(w) <= 0.01, from c (1 - w/3 + w^2/5 - w^3/7):
    the next term, c w^4 / 9 < 1.2e-19, is a thousandth of an ulp of pi/2,
    so the result is within an ulp of np.arctan's (pi/2 is taken in two
    parts).  Every other w (the screen is one maximum; NaN fails it) goes to
    np.arctan(1 / c), gathered when it is few, else on the whole block:
    either way a value depends on its w alone.  ``root``, ``alt`` (same
    shape as w) and the boolean ``far`` are scratch.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        c = np.sqrt(w, out=root)
        q = np.multiply(w, -1.0 / 7.0, out=out)
        q += 0.2
        q *= w
        q -= 1.0 / 3.0
        q *= w
        q += 1.0
        q *= c  # arctan(c) to 1e-19
        q -= _HALF_PI_LO
        np.subtract(_HALF_PI, q, out=q)
        if not float(w.max()) <= RIGHT_COT2:  # some corner is far from a right angle (or a NaN)
            np.less_equal(w, RIGHT_COT2, out=far)
            np.logical_not(far, out=far)
            k = np.flatnonzero(far)
            if 4 * len(k) < len(w):
                out[k] = np.arctan(np.divide(1.0, c[k]))
            else:
                np.arctan(np.divide(1.0, c, out=alt), out=alt)
                np.copyto(out, alt, where=far)
    return out


class _PanelScratch:
    """The buffers of :func:`_panel_chunk` for chunks of r patch rows of C (padding included), reused chunk after
    chunk: a chunk then asks the allocator for no fresh memory (pages already mapped and in cache)."""

    def __init__(self, r: int, C: int):
        L = r * C
        self.shape = (r, C)
        self.g = np.empty((3, r + 1, C))
        self.E1, self.E2 = np.zeros((3, L + 1)), np.zeros((3, L + C))
        self.l1, self.l2 = np.empty(L + 1), np.empty(L + C)
        self.vec = np.empty((5, 3, L))  # T, N0, a, b, N(1/2, 1/2)
        self.q6 = np.empty((6, L))
        self.work = np.empty((_AREA_WORK, L))
        self.s = np.empty((7, L))  # mean edge, |T|, 1 / |T|, and four planes of scratch
        self.mask = np.empty((2, L), bool)
        real = np.ones((r, C), bool)
        real[:, C - 1] = False
        self.real = real.reshape(-1)


def _panel_chunk(g: np.ndarray, out: dict, sl: slice, first_row: int, edges_ok,
                 scratch: _PanelScratch | None = None) -> tuple[int, int] | None:
    """The measures of the patches of component-first rows g (3, r + 1, C) into ``out[key][sl]`` (flat).

    Everything comes from the edges and the affine normal N0 + s a + t b of
    each patch (see :mod:`._area`): its corner normals are N0, N0 + a, N0 + b,
    N0 + a + b (the sines of the ruling angles), the cross product of its
    diagonals is 2 N(1/2, 1/2) (the warp), and the twist vector T gives the
    axis.  The patches are flat rows of C (the last of each row padding, made
    a unit square), so that every edge of a patch is a contiguous slice.
    ``edges_ok(shortest2)`` is called with the shortest squared edge before
    anything else (it raises for a zero-length edge).  ``scratch``: buffers of
    this shape to compute in.  Returns the first patch with parallel diagonals
    (or None).
    """
    r, C = g.shape[1] - 1, g.shape[2]
    L = r * C
    if scratch is None or scratch.shape != (r, C):
        scratch = _PanelScratch(r, C)
    E1, E2, l1, l2 = _flat_edges(g, edges_ok, scratch)
    np.sqrt(l1, out=l1)
    np.sqrt(l2, out=l2)
    l2[C - 1 :: C] = 0.0  # the padding patches' mean edge finite (they never reach the table): the screens below
    P, S, R, Q = E1[:, :L], E1[:, 1 : L + 1], E2[:, :L], E2[:, C : C + L]  # f10-f00, f11-f01, f01-f00, f11-f10
    mean_edge, tn, ax, x1, x2, x3, x4 = scratch.s
    np.add(l1[:L], l1[1 : L + 1], out=mean_edge)
    mean_edge += l2[:L]
    mean_edge += l2[C : C + L]
    mean_edge *= 0.25
    T, N0v, av, bv, Nmid = scratch.vec
    np.subtract(S, P, out=T)  # f00 - f10 + f11 - f01
    np.sqrt(dot_into(T, T, tn), out=tn)

    def dest(key):  # the valid patches of ``key`` in this chunk, as (r, C - 1) (axis: (3, r, C - 1)), a view
        o = out[key][sl]
        return o.reshape(r, C - 1) if o.ndim == 1 else o.reshape(r, C - 1, 3).transpose(2, 0, 1)  # (moveaxis: 4 us)

    def valid(v):  # the valid patches of a flat row-padded result (a view)
        return v.reshape(v.shape[:-1] + (r, C))[..., : C - 1]

    # every column is computed on the flat rows (padding included) and then copied to its valid patches: numpy runs
    # an arithmetic ufunc on the (r, C - 1) views through its buffered iterator, three to four times slower than
    # on the flat rows, while a copy takes the views at about the speed of one pass

    flat, low = scratch.mask
    with np.errstate(invalid="ignore", divide="ignore"):
        np.copyto(dest("twist"), valid(np.divide(tn, mean_edge, out=x1)))
        np.divide(1.0, tn, out=ax)
    # an untwisted patch has no axis.  Two reductions screen the chunk first: rounding is monotone, so no patch has
    # tn <= 1e-14 mean_edge when min tn > 1e-14 max mean_edge (the usual answer: three passes and a mask saved)
    me_max = float(mean_edge.max())
    if not float(tn.min()) > 1e-14 * me_max:
        np.less_equal(tn, np.multiply(mean_edge, 1e-14, out=x1), out=flat)
        if flat.any():
            ax[flat] = np.nan
    axis = dest("axis")
    for k in range(3):  # one component at a time: the (r, C - 1, 3) table takes it at a stride of three
        np.copyto(axis[k], valid(np.multiply(T[k], ax, out=x2)))
    N0, a, b = _flat_normals(P, R, T, r, C, scratch.vec[1:4], x1)
    np.add(a, b, out=Nmid)
    Nmid *= 0.5
    Nmid += N0  # N(1/2, 1/2)
    Nmid, q6 = area_coefficients(N0, a, b, Nmid, scratch.q6, x1)  # q6[0] = |Nmid|^2, shared with the warp below
    root = np.sqrt(q6[0], out=ax)  # |Nmid|: the centre point of the odd Gauss rules and the warp's |d1 x d2| / 2
    span = order_span(q6, scratch.s[4:6])  # in x2, x3: |a|^2 + |b|^2 (the corners' too) and the orders
    dest("area")[...] = valid(exact_areas(N0, a, b, Nmid, scratch.q6, work=scratch.work, root_cc=root, span=span))
    # ruling angles: at each corner atan2(|corner normal|, |<edge, edge>|) = min(theta, pi - theta); the squared
    # cotangents are compared (one square root at the end).  The corner normals' squares come from the coefficients
    # of |N|^2; the few patches beyond the quadratic rule take their corner normals themselves (none when the
    # chunk's most points per direction are within it: no screen then)
    wide = flat if span[3] > QUADRATIC_MAX else None
    corners = corner_squares(q6, scratch.work[:6], wide, span[0])
    if wide is not None and wide.any():
        kw = np.flatnonzero(wide)
        n0, ak, bk = N0[:, kw], a[:, kw], b[:, kw]
        n1 = n0 + ak
        for nn, v in zip(corners, (n0, n1, n1 + bk, n0 + bk)):
            nn[kw] = sdot(v, v)
    cot2, rr, cc, tmp = x1, x2, x3, x4
    with np.errstate(invalid="ignore", divide="ignore"):  # for the divisions (one context, not one a corner)
        for corner, ((x, y), nn) in enumerate(zip(((P, R), (P, Q), (S, Q), (R, S)), corners)):
            dot_into(x, y, cc)
            cc *= cc  # (a zero's sign, the one difference from sdot, goes here)
            np.divide(cc, nn, out=cot2 if corner == 0 else rr)
            if corner:
                np.maximum(cot2, rr, out=cot2)
    # the padding patch (its edges are no patch's: a cot^2 far from the right angle) would send every chunk through
    # the screen's gather (seven numpy calls): a right angle instead, for the one maximum; its angle is never used
    cot2.reshape(r, C)[:, C - 1] = 0.0
    np.copyto(dest("ruling_angle"), valid(angle_from_cot2(cot2, rr, cc, tmp, flat)))
    # warp: |det(f10 - f00, d1, d2)| / |d1 x d2| / mean edge, d1 x d2 = 2 N(1/2, 1/2), det = <P x T, R>
    cn = np.multiply(root, 2.0, out=x2)
    parallel = None
    # |d1||d2| <= 16 mean_edge^2: only these can have parallel diagonals (screened as the untwisted ones above)
    if not float(cn.min()) > me_max * (1e-14 * 16.0) * me_max:
        np.multiply(mean_edge, 1e-14 * 16.0, out=x3)
        x3 *= mean_edge
        np.less_equal(cn, x3, out=low)
        low &= scratch.real
        near = bool(low.any())
    else:
        near = False
    if near:
        d1 = (P + Q)[:, low]  # f11 - f00
        d2 = (R - P)[:, low]  # f01 - f10
        bad = cn[low] <= 1e-14 * np.sqrt(sdot(d1, d1) * sdot(d2, d2))
        if bad.any():
            k = int(np.flatnonzero(low)[np.argmax(bad)])
            parallel = (first_row + k // C, k % C)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.abs(dot_into(a, R, x3), out=x3)
        w /= cn
        np.copyto(dest("warp"), valid(np.divide(w, mean_edge, out=w)))
    return parallel


PANEL_THREADS: int | None = None
"""Threads of :func:`panel_table`'s chunks (None: those of :mod:`._threads`; 1: the calling thread)."""

PANEL_COPY_THREAD = True
"""Whether :func:`panel_table` copies its corner table on a thread of its own while the chunks run on the calling
thread (where :data:`PANEL_THREADS` is 1 but :func:`._threads.thread_count` allows two threads, and not from a chunk
thread: no nesting)."""


class _Background:
    """``fn()`` on a thread of its own, started at once; :meth:`join` waits for it and raises its error, if any."""

    def __init__(self, fn: Callable[[], object], name: str):
        self._error: BaseException | None = None

        def run() -> None:
            try:
                fn()
            except BaseException as e:  # handed to join()
                self._error = e

        self._thread = threading.Thread(target=run, name=name, daemon=True)
        self._thread.start()

    def join(self) -> None:
        self._thread.join()
        if self._error is not None:
            raise self._error


def panel_table(f, *, check: Check = None) -> dict[str, np.ndarray]:
    """A panel schedule: one row per patch, as a dict of equally long arrays.

    Keys: ``i``, ``j`` (int, patch index), ``corners`` (P, 4, 3) in the order
    f_ij, f_{i+1,j}, f_{i+1,j+1}, f_{i,j+1}, ``axis`` (P, 3) the unit axis
    direction (parallel to f_ij - f_{i+1,j} + f_{i+1,j+1} - f_{i,j+1}; NaN for an
    untwisted, planar patch, which has no axis), ``twist``, ``area`` (to 1e-9
    relative, see :func:`patch_area`), ``ruling_angle`` (the sharpest corner
    angle min(theta, pi - theta) over the four corners, radians) and
    ``warp``; patches in row-major order.  One pass over the rows computes
    every column from the patches' edges and normals.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    >>> t = panel_table(np.stack([i, j, i * j], axis=-1))
    >>> len(t["i"]), t["corners"].shape, t["axis"][0].tolist()
    (6, (6, 4, 3), [0.0, 0.0, 1.0])
    """
    f, m = _net_magnitude(f)
    M, N = f.shape[:2]
    P = (M - 1) * (N - 1)
    out = {
        "i": np.empty(P, dtype=np.int64),
        "j": np.empty(P, dtype=np.int64),
        "corners": np.empty((M - 1, N - 1, 4, 3)),
        "axis": np.empty((P, 3)),
        "twist": np.empty(P),
        "area": np.empty(P),
        "ruling_angle": np.empty(P),
        "warp": np.empty(P),
    }
    out["i"].reshape(M - 1, N - 1)[:] = np.arange(M - 1)[:, None]
    out["j"].reshape(M - 1, N - 1)[:] = np.arange(N - 1)[None, :]
    g = _dimensionless(f, m)
    scale = _power_of_two(f, g)
    gm = m if g is f else _magnitude(g)
    parallel = None
    c = out["corners"]
    # a point as one item: the copies below run along whole rows.  f10, f11 (corners 1, 2) are f[i+1, j], f[i+1, j+1],
    # 48 contiguous bytes of the net: one item of two points (numpy's copy costs about the same per item of any size)
    f = np.ascontiguousarray(f)
    point, pair = np.dtype((np.void, 24)), np.dtype((np.void, 48))
    cv, fv = c.view(point)[..., 0], f.view(point)[..., 0]
    c12 = np.ndarray((M - 1, N - 1), pair, buffer=c, offset=24, strides=c.strides[:2])
    f12 = np.ndarray((M, N - 1), pair, buffer=f, strides=(f.strides[0], 24))
    scratches: dict[tuple[int, int], _PanelScratch] = {}  # per thread and chunk size (the last chunk may be shorter)

    def corners(i0: int, i1: int) -> None:
        cv[i0:i1, :, 0] = fv[i0:i1, : N - 1]
        c12[i0:i1] = f12[i0 + 1 : i1 + 1]
        cv[i0:i1, :, 3] = fv[i0:i1, 1:]

    # the corner table (24 MB of the 500 x 500 table's 42, three copies of 3-4 ms, about a tenth of the call) on a
    # second thread: its copies are memory-bound and leave the GIL for their whole length, the chunks' arithmetic runs
    # in the cache meanwhile (the 500 x 500 table 7-9 % faster, in-process A/B at load 1.2); else chunk by chunk
    threads = thread_count() if PANEL_THREADS is None else PANEL_THREADS
    pooled = threads > 1 and not on_chunk_thread()  # the chunks on map_ordered's threads
    copier = None
    if not pooled and PANEL_COPY_THREAD and thread_count() >= 2 and not on_chunk_thread():
        copier = _Background(lambda: corners(0, M - 1), f"{CHUNK_THREADS}-corners")

    def chunk(rows_range):
        i0, i1 = rows_range
        if copier is None:
            corners(i0, i1)
        # a zero-length edge is the first error, raised before any measure of its chunk is computed
        key = (threading.get_ident(), i1 - i0)
        scratch = scratches.get(key)
        if scratch is None:
            scratch = scratches[key] = _PanelScratch(i1 - i0, N)
        rows = scratch.g
        np.copyto(rows, g[i0 : i1 + 1].transpose(2, 0, 1))  # component-first
        return _panel_chunk(rows, out, slice(i0 * (N - 1), i1 * (N - 1)), i0,
                            lambda sh: _zero_edges(g, sh, gm, "net"), scratch)

    # a quarter of the rows of the other steps: a patch keeps about 70 planes of scratch alive here (about 9 MB per
    # chunk of 16k patches, reused chunk after chunk on each thread).  With the scratch reused, 16k patches ran 9-14 %
    # faster than 8k (a chunk's few hundred numpy calls cost about 0.35 ms whatever its size: 32 chunks of the
    # 500 x 500 table paid 11 ms of its 38) and 13k-24k about the same; from 28k on the working set falls out of
    # the cache (62 ms against 33), on one thread.  On two threads of ._threads (each writing its own rows of the
    # table, its corners too) chunks of 16k were slower than one thread (52-68 ms against 45-52, on a quiet machine:
    # their numpy calls too short to leave the GIL long), chunks of 32k faster: the 500 x 500 table in-process against
    # one thread with the corners beside it, 80 alternations at load 1.4-1.6, median 0.95 and 1.02 of it, its tenth
    # percentile 0.83, its best 0.78.  ``PANEL_THREADS`` sets the threads.  The first failure in row order is raised
    try:
        for par in map_ordered(chunk, row_chunks(M - 1, (2 if pooled else 4) * N, check), threads=PANEL_THREADS):
            if parallel is None:
                parallel = par
    finally:  # no thread outlives the call, whatever raised
        if copier is not None:
            copier.join()
    if parallel is not None:
        raise DegenerateError(f"net: patch (i, j) = ({parallel[0]}, {parallel[1]}) has parallel diagonals")
    if scale != 1.0:
        out["area"] *= scale * scale
    out["corners"] = c.reshape(P, 4, 3)
    return out
