"""Surface nodes: the bilinear patches themselves, their rulings and the net polylines (sec. 2).

The surface the architect builds: every quad f_ij f_i+1,j f_i+1,j+1 f_i,j+1 is
filled by its hyperbolic paraboloid
x(s, t) = (1-s)(1-t) f_ij + s(1-t) f_i+1,j + (1-s)t f_i,j+1 + st f_i+1,j+1.
"""
from __future__ import annotations

import numpy as np

import nodes.geometry.surface as kernel
from graph_engine.node import In, Node, Out, Param
from nodes.base import input_net, kernel_errors
from nodes.types import LINES, MESH, NET, Lines, Mesh

__all__ = ["Bilinear", "Rulings", "Polylines"]


class Bilinear(Node):
    """Tessellate every patch as its hyperbolic paraboloid, ``samples`` cells per patch side (sec. 2).

    The mesh is watertight (neighbouring patches share their straight common
    edges exactly), its vertices form one grid of ((M-1) k + 1) x ((N-1) k + 1)
    points (``grid_shape``), and its normals are the exact patch normals
    x_s x x_t, continuous across edges for a smooth net (Lemma 1).
    """

    type_id = "surface.bilinear"
    inputs = (In("net", NET, doc="the net of bilinear patches"),)
    params = (Param("samples", "int", 8, min=1, max=256, doc="cells per patch side (k)"),)
    outputs = (Out("mesh", MESH, doc="triangles of the bilinear surface"),)

    def compute(self, ctx, *, net, samples):
        f = input_net("net", net)
        M, N = f.shape[:2]
        rows, cols = (M - 1) * samples + 1, (N - 1) * samples + 1
        ctx.check_size(rows * cols, "mesh")
        with kernel_errors("input 'net': "):
            vertices, triangles, normals = kernel.bilinear_mesh(f, samples, check=ctx.check_cancelled)
        return {"mesh": Mesh(vertices, triangles, normals, grid_shape=(rows, cols))}


class Rulings(Node):
    """The straight lines of both reguli of every patch, ``count`` per family and patch (sec. 2).

    The e^2-regulus lines x(c, 0) -> x(c, 1) and the e^1-regulus lines
    x(0, c) -> x(1, c) at c = (k + 1/2) / count; the patch edges are the net's
    own edges and are not repeated (``surface.polylines`` gives them).
    """

    type_id = "surface.rulings"
    inputs = (In("net", NET, doc="the net of bilinear patches"),)
    params = (Param("count", "int", 3, min=1, max=256, doc="rulings of each family per patch"),)
    outputs = (Out("lines", LINES, doc="the ruling segments"),)

    def compute(self, ctx, *, net, count):
        f = input_net("net", net)
        M, N = f.shape[:2]
        ctx.check_size(4 * count * (M - 1) * (N - 1), "lines")
        with kernel_errors("input 'net': "):
            return {"lines": Lines(kernel.rulings(f, count, check=ctx.check_cancelled), "rulings")}


class Polylines(Node):
    """The net polylines (sec. 2): every edge f_ij f_i+1,j and f_ij f_i,j+1 as a segment.

    Row polylines first (i fixed, edges along j), then the column polylines.
    """

    type_id = "surface.polylines"
    inputs = (In("net", NET, doc="any quad net"),)
    outputs = (Out("lines", LINES, doc="the net's edges"),)

    def compute(self, ctx, *, net):
        f = input_net("net", net)
        along_j = np.stack([f[:, :-1], f[:, 1:]], axis=2).reshape(-1, 2, 3)
        along_i = np.stack([f[:-1], f[1:]], axis=2).transpose(1, 0, 2, 3).reshape(-1, 2, 3)
        return {"lines": Lines(np.concatenate([along_j, along_i]), "net")}
