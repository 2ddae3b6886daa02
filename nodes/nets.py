"""Net nodes: translational co-normal nets n_ij = u_i + v_j (eq. 4) and explicit point grids.

A translational net is the design handle of the whole method (Theorem 3):
``transform.lelievre`` turns it into a smooth surface of bilinear patches.
"""
from __future__ import annotations

import math

import numpy as np

import nodes.geometry.translational as trans
from graph_engine.node import In, Node, Out, Param, ParamError
from graph_engine.types import LIST
from nodes.base import (
    MAX_CONORMAL,
    check_magnitude,
    input_net,
    input_polyline,
    input_translational,
    kernel_errors,
    param_vector,
)
from nodes.geometry.lelievre import shift_origin
from nodes.types import NET, POLYLINE, TRANSLATIONAL_NET

__all__ = ["Translational", "Thomsen", "Enneper", "Shift", "PointGrid", "Generators", "Corners"]


_COSH_LIMIT = math.floor(math.acosh(MAX_CONORMAL))  # 34: cosh v stays a co-normal coordinate f can be built from


def _counts(ctx, u_count: int, v_count: int) -> None:
    ctx.check_size(u_count * v_count, "net")


def _range(lo_name: str, lo: float, hi_name: str, hi: float) -> None:
    if not lo < hi:
        raise ParamError(f"param {hi_name!r}: must be greater than {lo_name} = {lo!r}, got {hi!r}")


class Translational(Node):
    """The translational net n_ij = u_i + v_j of two polylines (eq. 4).

    ``u`` (M points) and ``v`` (N points) generate an M x N net; feed it to
    ``transform.lelievre`` as the co-normals of an affine minimal net.
    """

    type_id = "net.translational"
    inputs = (
        In("u", POLYLINE, doc="first generating polyline n^1_i (M points)"),
        In("v", POLYLINE, doc="second generating polyline n^2_j (N points)"),
    )
    outputs = (Out("net", TRANSLATIONAL_NET, doc="n_ij = u_i + v_j"),)

    def compute(self, ctx, *, u, v):
        u = input_polyline("u", u)
        v = input_polyline("v", v)
        ctx.check_size(len(u) * len(v), "net")
        with kernel_errors():
            return {"net": trans.translational_net(u, v)}


def _grid_params(u_min, u_max, v_min, v_max, count, unit=""):
    return (
        Param("u_min", "float", u_min, unit=unit, doc="first u of the parameter grid"),
        Param("u_max", "float", u_max, unit=unit, doc="last u of the parameter grid"),
        Param("v_min", "float", v_min, unit=unit, doc="first v of the parameter grid"),
        Param("v_max", "float", v_max, unit=unit, doc="last v of the parameter grid"),
        Param("u_count", "int", count, min=2, max=100_000, doc="number of grid values in u (net rows M)"),
        Param("v_count", "int", count, min=2, max=100_000, doc="number of grid values in v (net columns N)"),
    )


class Thomsen(Node):
    """Thomsen surface of type 1 (eq. 6, fig. 4): n(u, v) = (sin u, sinh v, -(cos u + sin a cosh v) / cos a).

    The translational surface of an ellipse moved along a hyperbola branch,
    sampled on an axis-aligned (u, v) grid; its Lelievre transform is a
    discrete surface that is both affine minimal and (approximately)
    Euclidean minimal: its rulings are nearly orthogonal. ``alpha`` is in
    (0, pi/2) radians; the paper's figure uses alpha = 0.6.
    """

    type_id = "net.thomsen"
    params = (
        Param("alpha", "float", 0.6, min=0.0, max=math.pi / 2, min_exclusive=True, max_exclusive=True, unit="rad",
              doc="the constant alpha of eq. 6, 0 < alpha < pi/2"),
        *_grid_params(-math.pi / 2, math.pi / 2, -1.0, 1.0, 17),
    )
    outputs = (Out("net", TRANSLATIONAL_NET, doc="the co-normal net n of eq. 6"),)

    def compute(self, ctx, *, alpha, u_min, u_max, v_min, v_max, u_count, v_count):
        if not 0.0 < alpha < math.pi / 2:
            raise ParamError(f"param 'alpha': must be strictly between 0 and pi/2 (eq. 6), got {alpha!r}")
        for name, value in (("v_min", v_min), ("v_max", v_max)):
            if abs(value) > _COSH_LIMIT:
                raise ParamError(
                    f"param {name!r}: cosh v is beyond {MAX_CONORMAL:g} for |v| > {_COSH_LIMIT:g} "
                    f"(the net f = n x n' would overflow), got {value!r}"
                )
        check_magnitude(u_min=u_min, u_max=u_max)
        _range("u_min", u_min, "u_max", u_max)
        _range("v_min", v_min, "v_max", v_max)
        _counts(ctx, u_count, v_count)
        with kernel_errors():
            return {"net": trans.thomsen_type1(alpha, (u_min, u_max), (v_min, v_max), u_count, v_count)}


class Enneper(Node):
    """The rotational paraboloid n(u, v) = (u, v, u^2 + v^2 - 1/4) of eq. 7 (fig. 5).

    Sampled on an axis-aligned grid; its Lelievre transform is a discrete
    Enneper surface (the Thomsen surface of type 2).
    """

    type_id = "net.enneper"
    params = _grid_params(-1.0, 1.0, -1.0, 1.0, 17)
    outputs = (Out("net", TRANSLATIONAL_NET, doc="the co-normal net n of eq. 7"),)

    def compute(self, ctx, *, u_min, u_max, v_min, v_max, u_count, v_count):
        check_magnitude(u_min=u_min, u_max=u_max, v_min=v_min, v_max=v_max)
        _range("u_min", u_min, "u_max", u_max)
        _range("v_min", v_min, "v_max", v_max)
        _counts(ctx, u_count, v_count)
        with kernel_errors():
            return {"net": trans.enneper((u_min, u_max), (v_min, v_max), u_count, v_count)}


class Shift(Node):
    """Move the origin of the co-normals: n' = n + v (sec. 3, fig. 8).

    The paper states that the affine minimal net of n' is f' = f + v x n. Checked
    numerically, that holds along the u polylines only: from eq. 5,
    f'_i+1,j - f'_ij = (f_i+1,j - f_ij) + v x (u_i+1 - u_i) but
    f'_i,j+1 - f'_ij = (f_i,j+1 - f_ij) - v x (v_j+1 - v_j), so with n_ij = u_i + v_j
    the true relation is f' = f + v x (u_i - v_j) up to a translation. The
    added net v x (u_i - v_j) is still flat, in the plane normal to v, as the
    paper's fig. 8 shows.
    """

    type_id = "net.shift"
    inputs = (In("net", TRANSLATIONAL_NET, doc="a translational net n"),)
    params = (Param("vector", "vector", [0.0, 0.0, 0.25], doc="the translation v added to every n_ij"),)
    outputs = (Out("net", TRANSLATIONAL_NET, doc="n + v"),)

    def compute(self, ctx, *, net, vector):
        n = input_translational("net", net)
        check_magnitude(vector=vector)
        with kernel_errors():
            return {"net": shift_origin(n, param_vector("vector", vector))}


class Generators(Node):
    """The two generating polylines n^1_i (``u``) and n^2_j (``v``) of a translational net (eq. 4).

    Gives out ``u`` (n^1) and ``v`` (n^2) as stored, so they can be edited,
    subdivided (``curve.subdivide``, sec. 3.4) and recombined.
    """

    type_id = "net.generators"
    inputs = (In("net", TRANSLATIONAL_NET, doc="a translational net n"),)
    outputs = (
        Out("u", POLYLINE, doc="the first generating polyline n^1_i"),
        Out("v", POLYLINE, doc="the second generating polyline n^2_j"),
    )

    def compute(self, ctx, *, net):
        n = input_translational("net", net)
        return {"u": np.array(n.u), "v": np.array(n.v)}


class PointGrid(Node):
    """A quad net from an explicit list of points in row-major order (M rows of N points).

    For nets designed elsewhere (e.g. read from a spreadsheet) that should be
    checked against Theorem 2 (``analyze.smoothness``) or turned into
    co-normals (``transform.conormals``, eqs. 1 and 3).
    """

    type_id = "net.points"
    params = (
        Param(
            "points", "points",
            [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0]],
            min_count=4, unit="m", doc="the vertices f_ij, row by row (f_00, f_01, ..., f_10, ...)",
        ),
        Param("columns", "int", 2, min=2, max=100_000, doc="points per row (N); the row count M follows"),
    )
    outputs = (Out("net", NET, doc="the (M, N, 3) net"),)

    def compute(self, ctx, *, points, columns):
        check_magnitude(points=points)
        pts = np.asarray(points, dtype=np.float64)
        if len(pts) % columns:
            raise ParamError(
                f"param 'columns': {len(pts)} points do not fill rows of {columns} (remainder {len(pts) % columns})"
            )
        rows = len(pts) // columns
        if rows < 2:
            raise ParamError(f"param 'points': {len(pts)} points make fewer than 2 rows of {columns}")
        return {"net": pts.reshape(rows, columns, 3)}


class Corners(Node):
    """The four corners f_00, f_M0, f_MN, f_0N of a net (the paper's f_11, f_M1, f_MN, f_1N; sec. 3.4, 4.1).

    In the order ``transform.fit_corners`` and ``construct.refine`` expect,
    so a net's corners can be linked to (or edited into) another's.
    """

    type_id = "net.corners"
    inputs = (In("net", NET, doc="any quad net"),)
    outputs = (Out("corners", LIST, doc="[f_00, f_M0, f_MN, f_0N] as [x, y, z] lists", unit="m"),)

    def compute(self, ctx, *, net):
        f = input_net("net", net)
        return {"corners": [f[0, 0].tolist(), f[-1, 0].tolist(), f[-1, -1].tolist(), f[0, -1].tolist()]}
