"""Construction nodes: affine minimal nets from data along a diagonal, by refinement, with vertical axes.

Each node exposes the inputs and free parameters of its section of the paper:
the affine Björling problem (sec. 3.1, Theorem 7), diagonal strips (sec. 3.2),
zigzag polygons (sec. 3.3, Theorem 9), refinement (sec. 3.4), vertical axes
(sec. 4.1) and the Clifford sweep (sec. 4.3, Theorem 12). Every result is an
exact affine minimal net carrying its co-normals.

A zero vector in a ``first_normal``/``last_axis``-style param means
"automatic" (the kernel's documented default); a zero ``scale`` or
``parameter`` likewise.
"""
from __future__ import annotations

import numpy as np

from graph_engine.node import In, Node, NodeError, Out, Param, ParamError
from graph_engine.types import FLOAT, LIST
from nodes.base import check_magnitude, input_polyline, kernel_errors
from nodes.geometry.affine import affine_normals
from nodes.geometry.bjorling import bjorling, diagonal_strip, initial_axes, initial_diagonal_normals
from nodes.geometry.errors import GeometryError
from nodes.geometry.isotropic import clifford_sweep, vertical_axis_net
from nodes.geometry.lelievre import singular_faces
from nodes.geometry.refine import net_from_corners_and_normals, refine
from nodes.geometry.types import AffineMinimalNet
from nodes.geometry.zigzag import zigzag_net
from nodes.types import AFFINE_MINIMAL_NET, GLYPHS, NET, POLYLINE, Glyphs, real_array

__all__ = ["Bjorling", "DiagonalStrip", "Zigzag", "Refine", "VerticalAxes", "CliffordSweep"]


def _auto(vector):
    """None for the zero vector ("automatic"), else the vector as an array."""
    v = np.asarray(vector, dtype=np.float64)
    return None if not np.any(v) else v


def _diagonal_glyphs(net):
    """Co-normals n_ii at the knots and affine normals a_ii (eq. 9) at the diagonal patch centres."""
    f = net.points
    n = net.conormals
    N = min(f.shape[0], f.shape[1])
    k = np.arange(N)
    normals = Glyphs(f[k, k].copy(), n.points[k, k].copy(), "conormals")
    a = affine_normals(f, n)
    k1 = np.arange(N - 1)
    centres = 0.25 * (f[k1, k1] + f[k1 + 1, k1] + f[k1 + 1, k1 + 1] + f[k1, k1 + 1])
    axes = Glyphs(centres, a[k1, k1].copy(), "axes")
    return normals, axes


def _warn_singular(ctx, net) -> None:
    """With allow_singular, name the faces where the co-normals are not star-shaped (fig. 3)."""
    bad = singular_faces(net.conormals)
    if len(bad):
        faces = ", ".join(f"({int(i)}, {int(j)})" for i, j in bad[:8])
        ctx.warn(f"allow_singular: the co-normals are not star-shaped at {len(bad)} face(s) (i, j) = {faces}; "
                 "the net has singular edges there (fig. 3)")


def _offsets(port: str, values, count: int, uniform: float) -> np.ndarray:
    out = np.full(count, float(uniform))
    if values is None:
        return out
    try:
        arr = real_array(values).reshape(-1)
    except TypeError as exc:
        raise NodeError(f"input {port!r}: expected a list of numbers, got {type(values).__name__} ({exc})") from None
    if arr.size != count:
        per = "knot" if "normal" in port else "diagonal patch"
        raise NodeError(f"input {port!r}: expected {count} values (one per {per}), got {arr.size}")
    if not np.isfinite(arr).all():
        raise NodeError(f"input {port!r}: non-finite value at index {int(np.argwhere(~np.isfinite(arr))[0][0])}")
    check_magnitude(**{port: arr})
    return out + arr


_SINGULAR = Param("allow_singular", "bool", False,
                  doc="accept co-normals that are not star-shaped (singular edges, fig. 3)")


class Bjorling(Node):
    """The discrete affine Björling problem (sec. 3.1, Theorem 7, eqs. 10-12, remark 8, fig. 9).

    From the diagonal knots f_ii (input ``diagonal``, N points) and the patch
    axes a_ii of the diagonal patches (input ``axes``, N - 1 vectors as the
    rows of a polyline; unconnected: the initial axes of sec. 3.2 with their
    initial first normal), solve
    the linear systems (10) for the co-normals along the diagonal, fill in
    the rest by eq. 12 and translationality, and integrate f by Lelievre
    (eq. 5). The diagonal is reproduced exactly and each diagonal patch has
    the affine normal a_ii.

    Free parameters (remark 8): ``first_normal`` (the direction of n_00; zero:
    along a_00) and ``last_axis`` (the extra axis a_NN beyond the end; zero:
    none). ``axis_scale`` multiplies all axes: fig. 9 shows the same diagonal
    with different axis lengths. A violated regularity condition (11) is an
    error naming i.
    """

    type_id = "construct.bjorling"
    inputs = (
        In("diagonal", POLYLINE, doc="the diagonal knots f_00, f_11, ..., f_N-1,N-1"),
        In("axes", POLYLINE, optional=True, doc="the axes a_ii as N - 1 (or N) rows; default: sec. 3.2's initial axes"),
    )
    params = (
        Param("axis_scale", "float", 1.0, min=1e-9, doc="factor applied to every axis (fig. 9)"),
        Param("first_normal", "vector", [0.0, 0.0, 0.0], doc="direction of n_00 (zero: along a_00)"),
        Param("last_axis", "vector", [0.0, 0.0, 0.0], doc="remark 8's extra axis a_NN (zero: none)"),
        _SINGULAR,
    )
    outputs = (
        Out("net", AFFINE_MINIMAL_NET, doc="the N x N affine minimal net"),
        Out("normals", GLYPHS, doc="the co-normals n_ii at the diagonal knots"),
        Out("axes", GLYPHS, doc="the affine normals a_ii of the diagonal patches"),
    )

    def compute(self, ctx, *, diagonal, axes, axis_scale, first_normal, last_axis, allow_singular):
        check_magnitude(axis_scale=axis_scale, first_normal=first_normal, last_axis=last_axis)
        f = input_polyline("diagonal", diagonal, min_points=2)
        N = len(f)
        ctx.check_size(N * N, "net")
        if axes is None:
            if N < 3:
                raise NodeError(f"input 'axes': not connected, and the automatic axes need at least 3 knots, got {N}")
            with kernel_errors("input 'diagonal': "):
                n0 = initial_diagonal_normals(f)
                a = initial_axes(n0)
            if _auto(first_normal) is None:
                first_normal = n0[0]
        else:
            a = input_polyline("axes", axes, min_points=1)
            if len(a) not in (N - 1, N):
                raise NodeError(f"input 'axes': expected {N - 1} axes (one per diagonal patch) or {N}, got {len(a)}")
            zero = ~np.any(a, axis=1)
            if zero.any():
                k = int(np.argmax(zero))
                raise NodeError(f"input 'axes': axis a_ii {k} is the zero vector, got {a[k].tolist()}")
        last = _auto(last_axis)
        check_magnitude(axis_scale=axis_scale * np.asarray(a), last_axis=axis_scale * np.asarray(last_axis))
        with kernel_errors():
            net = bjorling(
                f, axis_scale * a, first_normal=_auto(first_normal),
                last_axis=None if last is None else axis_scale * last, allow_singular=allow_singular,
            )
            normals, glyph_axes = _diagonal_glyphs(net)
        _warn_singular(ctx, net)
        return {"net": net, "normals": normals, "axes": glyph_axes}


class DiagonalStrip(Node):
    """An affine minimal net designed along its diagonal by normals and axes (sec. 3.2, fig. 10).

    The steps of sec. 3.2: initial co-normals n_ii satisfying eq. 8; the
    normal design, translating n_ii along (f_i-1,i-1 - f_ii) x (f_i+1,i+1 - f_ii)
    by ``normal_offset`` (plus ``normal_offsets[i]``, one per knot, e.g. from
    ``math.series``); the initial axes a_ii (sec. 3.2's formula, eq. 9); the
    axis design, translating a_ii along n_ii x n_i+1,i+1 by ``axis_offset``
    (plus ``axis_offsets[i]``, one per diagonal patch); then the Björling
    procedure (sec. 3.1). ``first_normal`` (zero: automatic) and ``scale``
    (|n_ii|; zero: automatic, square-ish patches) set the initial normals.
    """

    type_id = "construct.diagonal_strip"
    inputs = (
        In("diagonal", POLYLINE, doc="the diagonal knots f_00, ..., f_N-1,N-1 (N >= 3)"),
        In("normal_offsets", LIST, optional=True, doc="per-knot offsets of the normals (N numbers)"),
        In("axis_offsets", LIST, optional=True, doc="per-patch offsets of the axes (N - 1 numbers)"),
    )
    params = (
        Param("normal_offset", "float", 0.0, doc="offset of every n_ii along (f_i-1 - f_i) x (f_i+1 - f_i)"),
        Param("axis_offset", "float", 0.0, doc="offset of every a_ii along n_ii x n_i+1,i+1"),
        Param("first_normal", "vector", [0.0, 0.0, 0.0], doc="direction of the initial n_00 (zero: automatic)"),
        Param("scale", "float", 0.0, min=0.0, doc="length |n_ii| of the initial normals (zero: automatic)"),
        _SINGULAR,
    )
    outputs = (
        Out("net", AFFINE_MINIMAL_NET, doc="the N x N affine minimal net"),
        Out("normals", GLYPHS, doc="the co-normals n_ii at the diagonal knots"),
        Out("axes", GLYPHS, doc="the affine normals a_ii of the diagonal patches"),
    )

    def compute(self, ctx, *, diagonal, normal_offsets, axis_offsets, normal_offset, axis_offset,
                first_normal, scale, allow_singular):
        check_magnitude(normal_offset=normal_offset, axis_offset=axis_offset, first_normal=first_normal, scale=scale)
        f = input_polyline("diagonal", diagonal, min_points=3)
        N = len(f)
        ctx.check_size(N * N, "net")
        dn = _offsets("normal_offsets", normal_offsets, N, normal_offset)
        da = _offsets("axis_offsets", axis_offsets, N - 1, axis_offset)
        with kernel_errors():
            net = diagonal_strip(
                f, dn, da, first_normal=_auto(first_normal), scale=scale or None, allow_singular=allow_singular
            )
            normals, axes = _diagonal_glyphs(net)
        _warn_singular(ctx, net)
        return {"net": net, "normals": normals, "axes": axes}


class Zigzag(Node):
    """The affine minimal net extending a zigzag polygon (sec. 3.3, Theorem 9, fig. 11).

    Input ``polygon``: f_00, f_01, f_11, f_12, ..., f_N-1,N-1 (2N - 1 points,
    e.g. from ``curve.zigzag``, remark 10). ``first_normal`` and
    ``last_normal`` are the normal directions at the two end knots (zero:
    extrapolated along the polygon). ``parameter`` is Theorem 9's free
    parameter: |f_10 - f_01| / |f_11 - f_00| (zero: the balanced choice).
    A polygon whose torsion does not alternate in sign (e.g. a planar curve
    with an inflection) cannot be extended: an error naming the edge.
    """

    type_id = "construct.zigzag"
    inputs = (In("polygon", POLYLINE, doc="the zigzag polygon f_00, f_01, f_11, ... (odd number of points)"),)
    params = (
        Param("parameter", "float", 0.0, min=0.0,
              doc="Theorem 9's free parameter |f_10 - f_01| / |f_11 - f_00| (zero: balanced)"),
        Param("first_normal", "vector", [0.0, 0.0, 0.0], doc="normal direction at f_00 (zero: automatic)"),
        Param("last_normal", "vector", [0.0, 0.0, 0.0], doc="normal direction at f_N-1,N-1 (zero: automatic)"),
        _SINGULAR,
    )
    outputs = (Out("net", AFFINE_MINIMAL_NET, doc="the N x N affine minimal net containing the polygon"),)

    def compute(self, ctx, *, polygon, parameter, first_normal, last_normal, allow_singular):
        check_magnitude(parameter=parameter, first_normal=first_normal, last_normal=last_normal)
        z = input_polyline("polygon", polygon, min_points=3)
        if len(z) % 2 == 0:
            raise NodeError(f"input 'polygon': a zigzag has an odd number of points (2N - 1), got {len(z)}")
        N = (len(z) + 1) // 2
        ctx.check_size(N * N, "net")
        with kernel_errors():
            net = zigzag_net(
                z, first_normal=_auto(first_normal), last_normal=_auto(last_normal),
                parameter=parameter or None, allow_singular=allow_singular,
            )
        _warn_singular(ctx, net)
        return {"net": net}


class Refine(Node):
    """Design coarse, refine exactly: refinement of an affine minimal net (sec. 3.4, fig. 12).

    The coarse net is the input ``net`` (any affine minimal net with its
    co-normals) or, unconnected, the 3 x 3 net fixed by its four ``corners``
    and the directions of its three diagonal co-normals ``normals`` (n_00,
    n_11, n_22; 18 degrees of freedom, a nonlinear system whose solution
    nearest to the bilinear patch through the corners is taken). It is
    refined ``levels`` times by subdividing the generating polylines of its
    co-normal net with the 4-point scheme (tension ``w``) and applying the
    Lelievre transform again: an exact affine minimal net of
    ((M-1) 2^L + 1) x ((N-1) 2^L + 1) vertices keeping the coarse normal
    directions. The refined corners drift slightly; ``fit`` maps them back
    onto the coarse corners by an affine map (which tilts the normals a
    little, as the paper notes).

    ``corners`` are f_00, f_M0, f_MN, f_0N (the paper's f_11, f_31, f_33,
    f_13), the order of ``transform.fit_corners``.
    """

    type_id = "construct.refine"
    inputs = (
        In("net", NET, optional=True,
           doc="a coarse affine minimal net (default: the 3 x 3 net of corners and normals)"),
    )
    params = (
        Param("corners", "points", [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 1.0], [0.0, 2.0, 0.0]],
              min_count=4, unit="m", doc="the coarse 3 x 3 net's corners f_00, f_M0, f_MN, f_0N"),
        Param("normals", "points", [[0.0, 0.0, 1.0], [-0.2, -0.2, 1.0], [-0.5, -0.5, 1.0]],
              min_count=3, doc="directions of the co-normals n_00, n_11, n_22 of the coarse 3 x 3 net"),
        Param("levels", "int", 2, min=0, max=10, doc="refinement steps (each doubles the patches per side)"),
        Param("w", "float", 1.0 / 16.0, min=-0.5, max=0.5, doc="4-point tension (1/16: cubic precision)"),
        Param("fit", "bool", True, doc="map the refined corners back onto the coarse corners"),
        _SINGULAR,
    )
    outputs = (
        Out("net", AFFINE_MINIMAL_NET, doc="the refined net"),
        Out("coarse", AFFINE_MINIMAL_NET, doc="the coarse net that was refined"),
    )

    def compute(self, ctx, *, net, corners, normals, levels, w, fit, allow_singular):
        check_magnitude(corners=corners, normals=normals)
        if net is None:
            if len(corners) != 4:
                raise ParamError(f"param 'corners': expected 4 points f_00, f_M0, f_MN, f_0N, got {len(corners)}")
            if len(normals) != 3:
                raise ParamError(f"param 'normals': expected 3 directions n_00, n_11, n_22, got {len(normals)}")
            for k, d in enumerate(normals):
                if not any(d):
                    raise ParamError(f"param 'normals': direction {k} is the zero vector")
            with kernel_errors("params 'corners'/'normals': "):
                coarse = net_from_corners_and_normals(corners, normals, allow_singular=allow_singular)
        else:
            if not isinstance(net, AffineMinimalNet) or net.conormals is None:
                raise NodeError(
                    f"input 'net': refinement needs an affine minimal net with its co-normals, got {type(net).__name__}"
                    " (recover them with transform.conormals and transform.lelievre)"
                )
            coarse = net
        M, N = coarse.shape
        ctx.check_size(((M - 1) * 2**levels + 1) * ((N - 1) * 2**levels + 1), "net")
        f = coarse.points
        target = [f[0, 0], f[-1, 0], f[-1, -1], f[0, -1]] if fit else None
        with kernel_errors("input 'net': " if net is not None else ""):
            fine = refine(coarse, levels, w, corners=target)
        _warn_singular(ctx, fine)
        return {"net": fine, "coarse": coarse}


class VerticalAxes(Node):
    """An affine minimal net with vertical patch axes, from its top view and four corner heights (sec. 4.1, fig. 13).

    The top view is the translational net f'_ij = top_u[i] + top_v[j] - top_u[0]
    of two plan polygons (``top_u``: f_00, f_10, ..., f_M-1,0; ``top_v``:
    f_00, f_01, ..., f_0,N-1, starting at the same point; their z is ignored).
    The co-normals lie in a horizontal plane, C-orthogonal to the top view,
    and the heights follow, fitted to the four corner heights by the
    isotropic affine map z -> lambda z + c0 + c1 x + c2 y (all the freedom
    there is). Hypars with vertical axes are the structurally preferred
    ones. Heights whose twist h_00 - h_M0 + h_MN - h_0N has the wrong sign
    for the plan's orientation describe the mirror image: an error (swap
    top_u and top_v).
    """

    type_id = "construct.vertical_axes"
    inputs = (
        In("top_u", POLYLINE, doc="plan of the first column f_00, f_10, ..., f_M-1,0"),
        In("top_v", POLYLINE, doc="plan of the first row f_00, f_01, ..., f_0,N-1"),
    )
    params = (
        Param("height_00", "float", 0.0, unit="m", doc="height of corner f_00"),
        Param("height_m0", "float", 0.0, unit="m", doc="height of corner f_M-1,0"),
        Param("height_mn", "float", 1.0, unit="m", doc="height of corner f_M-1,N-1"),
        Param("height_0n", "float", 0.0, unit="m", doc="height of corner f_0,N-1"),
    )
    outputs = (Out("net", AFFINE_MINIMAL_NET, doc="the net with vertical patch axes"),)

    def compute(self, ctx, *, top_u, top_v, height_00, height_m0, height_mn, height_0n):
        check_magnitude(height_00=height_00, height_m0=height_m0, height_mn=height_mn, height_0n=height_0n)
        u = input_polyline("top_u", top_u)
        v = input_polyline("top_v", top_v)
        if not np.allclose(u[0, :2], v[0, :2]):
            raise NodeError(
                f"input 'top_v': must start at the first point of top_u {u[0, :2].tolist()}, got {v[0, :2].tolist()}"
            )
        ctx.check_size(len(u) * len(v), "net")
        with kernel_errors():
            net = vertical_axis_net(u[:, :2], v[:, :2], [height_00, height_m0, height_mn, height_0n])
        return {"net": net}


class CliffordSweep(Node):
    """A vertical-axis affine minimal net swept by Clifford translations (sec. 4.2-4.3, eq. 14, Theorem 12).

    The ``generator`` polygon (isotropic torsion ``tau``) is carried step by
    step by Clifford translations whose top views are the ``translations``
    (rows of a polyline, z ignored; unconnected: ``count`` equal steps
    ``step``): right translations for tau > 0 (the generator is the first
    column), left ones for tau < 0 (the first row). The net is a discrete
    surface of constant relative curvature K = -tau^2 whose polylines have
    isotropic torsion +-tau (eq. 19). With ``use_heights`` off only the
    generator's plan counts and its heights are made to fit tau; with it on,
    the generator must already lie in the linear complex of parameter tau.
    """

    type_id = "isotropic.clifford_sweep"
    inputs = (
        In("generator", POLYLINE, doc="the generating polygon"),
        In("translations", POLYLINE, optional=True, doc="top-view steps (a, b) as rows (z ignored)"),
    )
    params = (
        Param("tau", "float", 0.5, unit="1/m", doc="isotropic torsion of the generator (nonzero); K = -tau^2"),
        Param("step", "vector", [0.0, 1.0, 0.0], unit="m",
              doc="top-view step of each translation (when translations is unconnected)"),
        Param("count", "int", 8, min=1, max=100_000, doc="number of translations (when translations is unconnected)"),
        Param("use_heights", "bool", False, doc="keep the generator's heights (it must have torsion tau)"),
    )
    outputs = (
        Out("net", AFFINE_MINIMAL_NET, doc="the Clifford translational net"),
        Out("K", FLOAT, doc="its relative curvature K = -tau^2 (sec. 4.3)", unit="1/m^2"),
    )

    def compute(self, ctx, *, generator, translations, tau, step, count, use_heights):
        check_magnitude(tau=tau, step=step)
        if tau == 0:
            raise ParamError("param 'tau': must be nonzero (tau = 0 gives a flat net), got 0.0")
        g = input_polyline("generator", generator)
        if translations is None:
            if not any(step[:2]):
                raise ParamError(f"param 'step': the top-view step must not be zero, got {list(step)}")
            steps = np.tile(np.asarray(step[:2], dtype=np.float64), (count, 1))
        else:
            steps = input_polyline("translations", translations, min_points=1)[:, :2]
        ctx.check_size(len(g) * (len(steps) + 1), "net")
        scale = max(float(np.ptp(np.vstack([g[:, :2], steps]), axis=0).max()), 1e-300)
        short_edge = np.linalg.norm(np.diff(g[:, :2], axis=0), axis=1) <= 1e-14 * scale
        if short_edge.any():
            k = int(np.argmax(short_edge))
            raise NodeError(f"input 'generator': points {k} and {k + 1} coincide in the top view, "
                            f"got {g[k, :2].tolist()} and {g[k + 1, :2].tolist()}")
        zero_step = np.linalg.norm(steps, axis=1) <= 1e-14 * scale
        if zero_step.any():
            k = int(np.argmax(zero_step))
            where = "param 'step'" if translations is None else "input 'translations'"
            raise NodeError(f"{where}: translation {k} has no top-view step, got {steps[k].tolist()}")
        try:
            net = clifford_sweep(g if use_heights else g[:, :2], steps, tau)
        except GeometryError as exc:  # the kernel's top_u / top_v are the generator and the translation path
            gen, path = ("top_u", "top_v") if tau > 0 else ("top_v", "top_u")
            text = str(exc).replace(f"{gen} and {path} steps parallel", "a generator edge parallel to a translation")
            text = text.replace(f"{path} and {gen} steps parallel", "a generator edge parallel to a translation")
            raise NodeError(f"inputs 'generator'/'translations': {text}") from None
        return {"net": net, "K": -tau * tau}
