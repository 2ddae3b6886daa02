"""Transform nodes: the Lelievre transform (eq. 5), co-normal recovery (eqs. 1, 3) and affine maps.

Affine maps keep a net affine minimal (the construction is affine invariant:
planar stars and conoidal strips are affine notions). When the net carries
its co-normals they are carried along: for f' = A f + t the net
n' = sqrt(det A) A^-T n is again translational and satisfies the Lelievre
equations (5) with f', by the cofactor identity (B a) x (B b) = det(B) B^-T (a x b).
"""
from __future__ import annotations

import math

import numpy as np

from graph_engine.node import In, Node, NodeError, Out, Param, ParamError
from nodes.base import input_net, input_translational, kernel_errors, param_vector
from nodes.geometry import lelievre as lel
from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.types import AFFINE_MINIMAL_NET, NET, TRANSLATIONAL_NET, net_conormals

__all__ = ["Lelievre"]


class Lelievre(Node):
    """Discrete Lelievre transform (eq. 5, Theorem 3): translational net n -> affine minimal net f.

    f_i+1,j - f_ij = n_ij x n_i+1,j and f_i,j+1 - f_ij = n_i,j+1 x n_ij,
    integrated from f_00 = v_0 x u_0 + ``origin``. The result carries n as
    its co-normals. Where n is not star-shaped with respect to the origin
    (fig. 3: det(n_ij, n_i+1,j, n_i,j+1) vanishes or changes sign) f has
    singular edges; those faces are named in a warning.
    """

    type_id = "transform.lelievre"
    inputs = (In("normals", TRANSLATIONAL_NET, doc="the co-normal net n (eq. 4)"),)
    params = (Param("origin", "vector", [0.0, 0.0, 0.0], unit="m", doc="translation added to every f_ij (integration constant)"),)
    outputs = (Out("net", AFFINE_MINIMAL_NET, doc="the affine minimal net f with co-normals n"),)

    def compute(self, ctx, *, normals, origin):
        n = input_translational("normals", normals)
        M, N = n.shape
        ctx.check_size(M * N, "net")
        with kernel_errors():
            net = lel.lelievre_net(n, param_vector("origin", origin))
            bad = lel.singular_faces(n)
        if len(bad):
            faces = ", ".join(f"({int(i)}, {int(j)})" for i, j in bad[:8])
            more = f" and {len(bad) - 8} more" if len(bad) > 8 else ""
            ctx.warn(
                f"normals: not star-shaped w.r.t. the origin at {len(bad)} face(s) (i, j) = {faces}{more}; "
                "the net has singular edges there (fig. 3)"
            )
        return {"net": net}
