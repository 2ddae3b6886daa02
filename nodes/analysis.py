"""Analysis nodes: smoothness certificates, patch axes, Gauss image, ruling angles, isotropic torsion, panels.

They read any quad net and report; they never change it. The smoothness
certificates are those of Theorem 2 (planar vertex stars, conoidal strips)
and Lemma 1 (C1 joins across every interior edge).
"""
from __future__ import annotations

import numpy as np

from graph_engine.node import In, NodeError, Out, Param
from graph_engine.node import Node
from graph_engine.types import FLOAT, INT
from nodes.base import input_net, kernel_errors
import nodes.geometry.affine as affine
import nodes.geometry.analysis as kernel
from nodes.geometry.errors import GeometryError
from nodes.geometry.isotropic import isotropic_torsion, relative_curvature
from nodes.geometry.panels import panel_families
from nodes.geometry.types import TranslationalNet
from nodes.types import FIELD, GLYPHS, NET, TABLE, Field, Glyphs, Table, net_conormals
from nodes.writers.rhino import patch_id

__all__ = ["Smoothness", "Rulings", "Panels", "Axes", "GaussImage", "Isotropic", "Extent"]


def _worst(values: np.ndarray) -> tuple[int, ...]:
    return tuple(int(k) for k in np.unravel_index(int(np.argmax(values)), values.shape))


class Smoothness(Node):
    """The smoothness certificates of a net of bilinear patches (Theorem 2, Lemma 1).

    Scalar outputs are the maxima over the net: ``star_planarity`` (planar
    vertex stars, Thm 2 (i); dimensionless), ``conoidal`` (edges joining two
    neighbouring net polylines parallel to a plane, Thm 2 (ii); dimensionless)
    and ``c1_angle`` (the largest angle in radians between the tangent planes
    of neighbouring patches over the whole of every interior edge, in closed
    form: the normals of both patches are linear along the edge). All three
    vanish (to rounding) exactly when the patches join to a C1 surface.

    Field outputs, for colour maps: ``star_field`` per vertex; ``conoidal_u``
    per edge f_ij f_i+1,j (the value of its strip i) and ``conoidal_v`` per
    edge f_ij f_i,j+1 (strip j); ``c1_u`` per edge f_ij f_i+1,j and ``c1_v``
    per edge f_ij f_i,j+1 (border edges, shared by one patch only, are 0).
    A maximum above ``tolerance`` is reported as a warning naming where it is.

    ``samples`` is deprecated: it is accepted (graph files written before the
    closed form keep opening and give the same results) and ignored.
    """

    type_id = "analyze.smoothness"
    inputs = (In("net", NET, doc="any quad net"),)
    params = (
        Param("samples", "int", 5, min=1, max=65, deprecated=True, doc="ignored: the angle spans the whole edge"),
        Param("tolerance", "float", 1e-8, min=0.0, doc="warn when a certificate exceeds this"),
    )
    outputs = (
        Out("star_planarity", FLOAT, doc="max vertex-star planarity defect (Thm 2 i)"),
        Out("conoidal", FLOAT, doc="max conoidal-strip defect (Thm 2 ii)"),
        Out("c1_angle", FLOAT, doc="max tangent-plane angle across interior edges, radians (Lemma 1)", unit="rad"),
        Out("star_field", FIELD, doc="star planarity per vertex"),
        Out("conoidal_u", FIELD, doc="conoidal defect of strip i on the edges f_ij f_i+1,j"),
        Out("conoidal_v", FIELD, doc="conoidal defect of strip j on the edges f_ij f_i,j+1"),
        Out("c1_u", FIELD, doc="tangent-plane angle across the edges f_ij f_i+1,j"),
        Out("c1_v", FIELD, doc="tangent-plane angle across the edges f_ij f_i,j+1"),
    )
    preview = "star_field"

    def compute(self, ctx, *, net, samples, tolerance):
        f = input_net("net", net)
        M, N = f.shape[:2]
        with kernel_errors("input 'net': "):
            d = kernel.smoothness_fields(f, samples, check=ctx.check_cancelled)
        star, rows, cols = d["star"], d["conoidal_rows"], d["conoidal_cols"]
        along_rows, along_cols = d["c1_along_rows"], d["c1_along_cols"]
        c1_v = np.zeros((M, N - 1))
        c1_v[1:-1] = along_rows
        c1_u = np.zeros((M - 1, N))
        c1_u[:, 1:-1] = along_cols
        con_u = np.broadcast_to(rows[:, None], (M - 1, N)).copy()
        con_v = np.broadcast_to(cols[None, :], (M, N - 1)).copy()
        maxima = {
            "star_planarity": float(star.max()),
            "conoidal": float(max(rows.max(initial=0.0), cols.max(initial=0.0))),
            "c1_angle": float(max(along_rows.max(initial=0.0), along_cols.max(initial=0.0))),
        }
        if maxima["star_planarity"] > tolerance:
            ctx.warn(f"star_planarity {maxima['star_planarity']:.3g} > tolerance {tolerance:g} at vertex (i, j) = {_worst(star)}")
        if maxima["conoidal"] > tolerance:
            where = f"strip i = {int(rows.argmax())}" if rows.max(initial=0) >= cols.max(initial=0) else f"strip j = {int(cols.argmax())}"
            ctx.warn(f"conoidal {maxima['conoidal']:.3g} > tolerance {tolerance:g} at {where}")
        if maxima["c1_angle"] > tolerance:
            if c1_v.max() >= c1_u.max():
                where = f"edge f[i,j] f[i,j+1] at (i, j) = {_worst(c1_v)}"
            else:
                where = f"edge f[i,j] f[i+1,j] at (i, j) = {_worst(c1_u)}"
            ctx.warn(f"c1_angle {maxima['c1_angle']:.3g} rad > tolerance {tolerance:g} at {where}")
        return {
            **maxima,
            "star_field": Field(f, star, "vertex", "star_planarity"),
            "conoidal_u": Field(f, con_u, "edge_u", "conoidal"),
            "conoidal_v": Field(f, con_v, "edge_v", "conoidal"),
            "c1_u": Field(f, c1_u, "edge_u", "c1_angle", "rad"),
            "c1_v": Field(f, c1_v, "edge_v", "c1_angle", "rad"),
        }


class Rulings(Node):
    """The angle between the two rulings at the corners of each patch (sec. 2, discrete minimal surfaces).

    Practical panels want the two families of straight lines far from parallel.
    ``field`` gives per patch the sharpest corner angle min(theta, 180 - theta)
    in degrees (90 for an orthogonal net, as on a Thomsen surface, eq. 6);
    ``min_angle`` and ``mean_angle`` summarise it. A patch sharper than
    ``warn_below`` degrees is reported as a warning naming it.
    """

    type_id = "analyze.rulings"
    inputs = (In("net", NET, doc="any quad net"),)
    params = (Param("warn_below", "float", 10.0, min=0.0, max=90.0, unit="deg", doc="warn for patches sharper than this"),)
    outputs = (
        Out("field", FIELD, doc="sharpest ruling angle per patch, degrees"),
        Out("min_angle", FLOAT, doc="the smallest ruling angle, degrees", unit="deg"),
        Out("mean_angle", FLOAT, doc="the mean of the per-patch ruling angles, degrees", unit="deg"),
    )

    def compute(self, ctx, *, net, warn_below):
        f = input_net("net", net)
        with kernel_errors("input 'net': "):
            ang = np.degrees(kernel.ruling_angles(f, check=ctx.check_cancelled))
        sharp = np.minimum(ang, 180.0 - ang).min(axis=-1)
        lo = float(sharp.min())
        if lo < warn_below:
            ctx.warn(f"ruling angle {lo:.3g} deg < warn_below {warn_below:g} at patch (i, j) = {_worst(-sharp)}")
        return {
            "field": Field(f, sharp, "face", "ruling_angle", "deg"),
            "min_angle": lo,
            "mean_angle": float(sharp.mean()),
        }


_CORNERS = (("c00", "f_ij"), ("c10", "f_i+1,j"), ("c11", "f_i+1,j+1"), ("c01", "f_i,j+1"))

#: Memory of one panel of ``analyze.panels`` in net points (24 bytes): its schedule row (about 220 bytes kept)
#: and the families' temporaries (about 470 bytes at the peak, measured), counted against ``--max-points``.
PANEL_POINTS = 20


class Panels(Node):
    """The panel schedule: one row per bilinear patch, for fabrication (sec. 2), and the panel families.

    Columns: ``id`` (``P i-j``, the name of the patch in the Rhino model of
    ``export.rhino``), ``i``, ``j`` (patch index), the four corners ``c00_x``
    ... ``c01_z`` (c00 = f_ij, c10 = f_i+1,j, c11 = f_i+1,j+1, c01 = f_i,j+1;
    metres), the unit axis direction ``axis_x``, ``axis_y``, ``axis_z``
    (parallel to f_ij - f_i+1,j + f_i+1,j+1 - f_i,j+1, sec. 2; (0, 0, 0) for a
    planar patch, which has none — reported as a warning), ``twist`` (|axis
    vector| / mean edge length), ``area`` (m^2), ``ruling_angle_deg``
    (sharpest corner angle between the rulings), ``warp`` (distance of the
    diagonals / mean edge length) and ``family``: panels congruent up to a
    rigid motion share a family, numbered in the order of their first panel
    (every corner within ``tolerance`` of its family's first panel after the
    best alignment, the corners in their order around the quad up to its
    symmetries; ``mirror``: a mirror image is the same part; see
    :mod:`nodes.geometry.panels`). Rows in row-major patch order. The table
    carries the unit of each column, so ``export.table`` writes it in the
    unit system asked for (``area_mm2``, ...). ``panel_count``,
    ``unique_panels`` (the number of families) and ``total_area`` summarise
    it.
    """

    type_id = "analyze.panels"
    inputs = (In("net", NET, doc="any quad net"),)
    params = (
        Param("title", "str", "panel schedule", doc="title of the table"),
        Param("tolerance", "float", 0.001, min=0.0, unit="m",
              doc="panels whose corners agree within this after the best rigid alignment are one family"),
        Param("mirror", "bool", False, doc="a panel and its mirror image are one family"),
    )
    outputs = (
        Out("table", TABLE, doc="one row per patch"),
        Out("panel_count", INT, doc="number of patches"),
        Out("unique_panels", INT, doc="number of panel families (different parts to make)"),
        Out("total_area", FLOAT, doc="sum of the patch areas", unit="m^2"),
        Out("max_warp", FLOAT, doc="largest warp"),
    )

    def compute(self, ctx, *, net, title, tolerance=0.001, mirror=False):
        f = input_net("net", net)
        P = (f.shape[0] - 1) * (f.shape[1] - 1)
        ctx.check_size(P * PANEL_POINTS, f"input 'net': the panel schedule and families of {P:,} panels "
                                         f"({PANEL_POINTS} points each)")
        with kernel_errors("input 'net': "):
            t = kernel.panel_table(f, check=ctx.check_cancelled)
            family = panel_families(t["corners"], tolerance, mirror=mirror, check=ctx.check_cancelled)
        i, j = t["i"].astype(np.int64), t["j"].astype(np.int64)
        cols: dict = {"id": np.array([patch_id(a, b) for a, b in zip(i.tolist(), j.tolist())]), "i": i, "j": j}
        units: dict = {}
        for k, (name, _) in enumerate(_CORNERS):
            for c, axis in enumerate("xyz"):
                cols[f"{name}_{axis}"] = t["corners"][:, k, c].copy()
                units[f"{name}_{axis}"] = "m"
        axis = t["axis"]
        flat = ~np.isfinite(axis).all(axis=1)
        if flat.any():
            idx = [(int(t["i"][k]), int(t["j"][k])) for k in np.flatnonzero(flat)[:5]]
            ctx.warn(f"{int(flat.sum())} planar patch(es) without an axis, e.g. (i, j) = {idx}; axis written as (0, 0, 0)")
            axis = np.where(flat[:, None], 0.0, axis)
        for c, name in enumerate("xyz"):
            cols[f"axis_{name}"] = axis[:, c].copy()
        cols["twist"] = t["twist"]
        cols["area"] = t["area"]
        cols["ruling_angle_deg"] = np.degrees(t["ruling_angle"])
        cols["warp"] = t["warp"]
        cols["family"] = family
        units.update(area="m^2", ruling_angle_deg="deg")
        return {
            "table": Table(cols, title, units),
            "panel_count": int(len(i)),
            "unique_panels": int(family.max()) + 1 if len(family) else 0,
            "total_area": float(t["area"].sum()),
            "max_warp": float(t["warp"].max()),
        }


def _conormals_of(ctx, net, f: np.ndarray):
    """The co-normal net carried by ``net``, or recovered from f (eqs. 1, 3), or None with a warning."""
    n = net_conormals(net)
    if n is not None:
        return n
    try:
        return affine.conormals(f)
    except GeometryError as exc:
        ctx.warn(f"net: no co-normals ({exc})")
        return None


class Axes(Node):
    """The patch axes (sec. 2) and the discrete affine normals (sec. 3.1, eq. 9) as arrows.

    ``axes``: at the centre of every patch, its unit axis direction (parallel
    to f_ij - f_i+1,j + f_i+1,j+1 - f_i,j+1) drawn ``length`` mean edge lengths
    long. ``affine_normals``: the affine normals
    a_ij = det(n_ij, n_i,j+1, n_i+1,j)^-1 (f_ij - f_i+1,j - f_i,j+1 + f_i+1,j+1),
    which satisfy <n, a_ij> = 1 at the four corners (eq. 9), drawn at true
    length times ``length``; they need the co-normals (carried by the net or
    recovered from it; a net that is not affine minimal gives none, with a
    warning). ``max_tilt`` is the largest angle (degrees) between an axis and
    the vertical: 0 for the nets of sec. 4.
    """

    type_id = "analyze.axes"
    inputs = (In("net", NET, doc="a net of twisted bilinear patches"),)
    params = (Param("length", "float", 0.5, min=0.0, doc="arrow length in mean edge lengths (axes) / scale (affine normals)"),)
    outputs = (
        Out("axes", GLYPHS, doc="unit patch axes at the patch centres"),
        Out("affine_normals", GLYPHS, doc="affine normals (eq. 9) at the patch centres"),
        Out("max_tilt", FLOAT, doc="largest angle between an axis and the z axis, degrees", unit="deg"),
    )

    def compute(self, ctx, *, net, length):
        f = input_net("net", net)
        centres = 0.25 * (f[:-1, :-1] + f[1:, :-1] + f[1:, 1:] + f[:-1, 1:])
        with kernel_errors("input 'net': "):
            ax = affine.patch_axes(f)
        edge = float(np.mean(np.linalg.norm(np.diff(f, axis=0), axis=-1)))
        tilt = float(np.degrees(np.arccos(np.clip(np.abs(ax[..., 2]), 0.0, 1.0))).max())
        n = _conormals_of(ctx, net, f)
        if n is not None:
            with kernel_errors("input 'net': "):
                a = affine.affine_normals(f, n)
            normals = Glyphs(centres.reshape(-1, 3), length * a.reshape(-1, 3), "affine_normals")
        else:
            normals = Glyphs(np.zeros((0, 3)), np.zeros((0, 3)), "affine_normals")
        return {
            "axes": Glyphs(centres.reshape(-1, 3), length * edge * ax.reshape(-1, 3), "axes"),
            "affine_normals": normals,
            "max_tilt": tilt,
        }


class GaussImage(Node):
    """The discrete Gaussian image n / |n| of a net's co-normals on the unit sphere (sec. 3, fig. 7).

    Takes an affine minimal net (its co-normals, carried or recovered, eqs. 1
    and 3) or a translational net n directly. A polyline of n in a plane
    through the origin maps to a great circle, and the matching polyline of f
    is straight (sec. 3).
    """

    type_id = "analyze.gauss_image"
    inputs = (In("net", NET, doc="an affine minimal net, or a co-normal net n"),)
    outputs = (Out("net", NET, doc="the (M, N, 3) unit vectors n_ij / |n_ij|"),)

    def compute(self, ctx, *, net):
        if isinstance(net, TranslationalNet):
            n = net
        else:
            f = input_net("net", net)
            n = net_conormals(net)
            if n is None:
                with kernel_errors("input 'net': "):
                    n = affine.conormals(f)
        with kernel_errors("input 'net': "):
            return {"net": affine.gauss_image(n)}


class Isotropic(Node):
    """Isotropic torsion and relative curvature of a net, the z axis isotropic (sec. 4.2-4.3, eqs. 17, 19).

    ``torsion_u`` on the edges f_ij f_i+1,j and ``torsion_v`` on the edges
    f_ij f_i,j+1: sigma / s, the signed isotropic angle of the tangent planes
    at the ends over the edge's isotropic length (eq. 19). ``curvature`` per
    patch: the discrete relative curvature K (eq. 17). For a net with
    vertical axes (sec. 4) the torsion is +tau on one family and -tau on the
    other and K = -tau^2 everywhere (Theorem 12): ``tau`` and ``K`` are the
    means, ``torsion_spread`` and ``K_spread`` the largest deviations from
    constant (0 up to rounding for such a net).
    """

    type_id = "analyze.isotropic"
    inputs = (In("net", NET, doc="a net without vertical tangent planes"),)
    outputs = (
        Out("K", FLOAT, doc="mean relative curvature", unit="1/m^2"),
        Out("tau", FLOAT, doc="mean isotropic torsion of the first family (f_ij f_i+1,j)", unit="1/m"),
        Out("K_spread", FLOAT, doc="largest |K_ij - K|", unit="1/m^2"),
        Out("torsion_spread", FLOAT, doc="largest deviation of |torsion| from tau over both families", unit="1/m"),
        Out("torsion_u", FIELD, doc="isotropic torsion on the edges f_ij f_i+1,j"),
        Out("torsion_v", FIELD, doc="isotropic torsion on the edges f_ij f_i,j+1"),
        Out("curvature", FIELD, doc="relative curvature per patch"),
    )
    preview = "curvature"

    def compute(self, ctx, *, net):
        f = input_net("net", net)
        with kernel_errors("input 'net': "):
            t1, t2 = isotropic_torsion(f)
            k = relative_curvature(f)
        tau = float(t1.mean())
        K = float(k.mean())
        spread = float(max(np.abs(np.abs(t1) - abs(tau)).max(), np.abs(np.abs(t2) - abs(tau)).max()))
        return {
            "K": K,
            "tau": tau,
            "K_spread": float(np.abs(k - K).max()),
            "torsion_spread": spread,
            "torsion_u": Field(f, t1, "edge_u", "isotropic_torsion", "1/m"),
            "torsion_v": Field(f, t2, "edge_v", "isotropic_torsion", "1/m"),
            "curvature": Field(f, k, "face", "relative_curvature", "1/m^2"),
        }


class Extent(Node):
    """The size of a net: vertex counts, bounding box and mean edge lengths (the patch size, sec. 2).

    For checking a design against its site and its panel sizes: ``width``,
    ``depth``, ``height`` are the extents along x, y, z in the net's units;
    ``edge_u`` and ``edge_v`` the mean lengths of the edges f_ij f_i+1,j and
    f_ij f_i,j+1.
    """

    type_id = "analyze.extent"
    inputs = (In("net", NET, doc="any quad net"),)
    outputs = (
        Out("rows", INT, doc="vertex rows M"),
        Out("columns", INT, doc="vertex columns N"),
        Out("width", FLOAT, doc="extent along x", unit="m"),
        Out("depth", FLOAT, doc="extent along y", unit="m"),
        Out("height", FLOAT, doc="extent along z", unit="m"),
        Out("minimum", "vector", doc="lowest corner of the bounding box", unit="m"),
        Out("maximum", "vector", doc="highest corner of the bounding box", unit="m"),
        Out("edge_u", FLOAT, doc="mean length of the edges f_ij f_i+1,j", unit="m"),
        Out("edge_v", FLOAT, doc="mean length of the edges f_ij f_i,j+1", unit="m"),
    )

    def compute(self, ctx, *, net):
        f = input_net("net", net)
        lo, hi = f.reshape(-1, 3).min(axis=0), f.reshape(-1, 3).max(axis=0)
        size = hi - lo
        return {
            "rows": int(f.shape[0]),
            "columns": int(f.shape[1]),
            "width": float(size[0]),
            "depth": float(size[1]),
            "height": float(size[2]),
            "minimum": lo.tolist(),
            "maximum": hi.tolist(),
            "edge_u": float(np.linalg.norm(np.diff(f, axis=0), axis=-1).mean()),
            "edge_v": float(np.linalg.norm(np.diff(f, axis=1), axis=-1).mean()),
        }
