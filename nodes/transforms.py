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

import nodes.geometry.affine as affine
from graph_engine.node import In, Node, Out, Param, ParamError
from graph_engine.types import FLOAT
from nodes.base import check_magnitude, input_net, input_translational, kernel_errors, param_vector
from nodes.geometry.lelievre import lelievre_net, singular_faces
from nodes.geometry.types import AffineMinimalNet
from nodes.types import AFFINE_MINIMAL_NET, NET, TRANSLATIONAL_NET, net_conormals

__all__ = ["Lelievre", "Conormals", "Affine", "FitCorners"]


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
    params = (
        Param("origin", "vector", [0.0, 0.0, 0.0], unit="m",
              doc="translation added to every f_ij (integration constant)"),
    )
    outputs = (Out("net", AFFINE_MINIMAL_NET, doc="the affine minimal net f with co-normals n"),)

    def compute(self, ctx, *, normals, origin):
        n = input_translational("normals", normals)
        check_magnitude(origin=origin)
        M, N = n.shape
        ctx.check_size(M * N, "net")
        with kernel_errors():
            net = lelievre_net(n, param_vector("origin", origin), warn=False, check=ctx.check_cancelled)
            bad = singular_faces(n, check=ctx.check_cancelled)
        if len(bad):
            faces = ", ".join(f"({int(i)}, {int(j)})" for i, j in bad[:8])
            more = f" and {len(bad) - 8} more" if len(bad) > 8 else ""
            ctx.warn(
                f"normals: not star-shaped w.r.t. the origin at {len(bad)} face(s) (i, j) = {faces}{more}; "
                "the net has singular edges there (fig. 3)"
            )
        return {"net": net}


class Conormals(Node):
    """The co-normal (Lelievre normal) net n of an affine minimal net f (eqs. 1 and 3).

    Per patch, n_k = lambda (v_k - v_k-1) x (v_k+1 - v_k) with
    lambda = 1 / sqrt(det(v2 - v1, v3 - v1, v4 - v1)); the sign lost by the
    square root is restored by continuity. The result is translational and
    gives f back through ``transform.lelievre`` (up to a translation). A net
    that is not affine minimal (estimates of n disagree by more than
    ``tolerance``) is an error naming the offending place. A mirrored net
    (``orientation`` -1) is the Lelievre net of n only up to sign: -f.
    """

    type_id = "transform.conormals"
    inputs = (In("net", NET, doc="an affine minimal net f"),)
    params = (
        Param("tolerance", "float", 1e-7, min=0.0, max=1.0, doc="relative agreement required of the patch estimates"),
    )
    outputs = (
        Out("net", TRANSLATIONAL_NET, doc="the co-normal net n with lelievre(n) = orientation * f + c"),
        Out("orientation", "int", doc="+1, or -1 for a mirrored (orientation-reversed) net"),
    )

    def compute(self, ctx, *, net, tolerance):
        if isinstance(net, AffineMinimalNet) and net.conormals is not None:
            return {"net": net.conormals, "orientation": 1}
        f = input_net("net", net)
        with kernel_errors("input 'net': "):
            n, sign = affine.conormals(f, rtol=tolerance, return_orientation=True)
        if sign < 0:
            ctx.warn("net: the net is mirrored (negative patch volumes); lelievre(n) gives -f")
        return {"net": n, "orientation": int(sign)}


def _rotation_scale(scale, rotation_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R @ np.diag(np.asarray(scale, dtype=np.float64))


class Affine(Node):
    """Scale, rotate about a vertical axis, and move a net: x' = R_z S (x - centre) + centre + translation.

    ``scale`` are the factors along x, y, z (a uniform 2 doubles the size; a
    different z factor makes the surface flatter or steeper), ``rotation`` is
    in degrees about the vertical axis through ``centre``. Affine maps keep a
    net of smoothly joined bilinear patches smooth (planar stars and conoidal
    strips are affine properties, sec. 3.4); the co-normals go along as
    n' = sqrt(det A) A^-T n. A mirror (an odd number of negative factors)
    drops the co-normals, with a warning.
    """

    type_id = "transform.affine"
    inputs = (In("net", NET, doc="the net to transform"),)
    params = (
        Param("scale", "vector", [1.0, 1.0, 1.0], doc="factors along x, y, z (none zero)"),
        Param("rotation", "float", 0.0, min=-360.0, max=360.0, unit="deg", doc="rotation about the vertical axis"),
        Param("translation", "vector", [0.0, 0.0, 0.0], unit="m", doc="move after scaling and rotating"),
        Param("centre", "vector", [0.0, 0.0, 0.0], unit="m", doc="fixed point of scaling and rotation"),
    )
    outputs = (Out("net", NET, doc="the transformed net (with co-normals when the input had them)"),)

    def compute(self, ctx, *, net, scale, rotation, translation, centre):
        check_magnitude(scale=scale, translation=translation, centre=centre)
        for k, axis in enumerate("xyz"):
            if scale[k] == 0:
                raise ParamError(f"param 'scale': the {axis} factor must not be 0, got {list(scale)}")
        A = _rotation_scale(scale, rotation)
        c = np.asarray(centre, dtype=np.float64)
        t = c - A @ c + np.asarray(translation, dtype=np.float64)
        f = input_net("net", net)
        value = net if isinstance(net, AffineMinimalNet) else f
        with kernel_errors("input 'net': "):
            out = affine.apply_affine(value, A, t)
        if net_conormals(net) is not None and net_conormals(out) is None:
            ctx.warn(f"param 'scale': {list(scale)} mirrors the net; its co-normals are dropped")
        return {"net": out}


class FitCorners(Node):
    """Affinely map a net so that its four corners land on given points (sec. 3.4 fig. 12, sec. 4.1 fig. 13).

    ``corners`` are the targets of f_00, f_M0, f_MN, f_0N (the paper's f_11,
    f_M1, f_MN, f_1N), in that order. The map is the affine map fixed by the
    four point pairs (unique when the net's corners are not coplanar); it
    keeps the net smooth but changes its normal directions slightly (sec. 3.4).
    When the corners of the net are coplanar and the targets are not an
    affine image of them, the closest fit is used and the miss is reported.
    """

    type_id = "transform.fit_corners"
    inputs = (In("net", NET, doc="the net to fit"),)
    params = (
        Param(
            "corners", "points",
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.5], [0.0, 1.0, 0.0]],
            min_count=4, unit="m", doc="targets of f_00, f_M0, f_MN, f_0N",
        ),
    )
    outputs = (
        Out("net", NET, doc="the fitted net"),
        Out("miss", FLOAT, doc="largest distance between a fitted corner and its target", unit="m"),
    )

    def compute(self, ctx, *, net, corners):
        if len(corners) != 4:
            raise ParamError(f"param 'corners': expected 4 points (f_00, f_M0, f_MN, f_0N), got {len(corners)}")
        check_magnitude(corners=corners)
        f = input_net("net", net)
        value = net if isinstance(net, AffineMinimalNet) else f
        with kernel_errors("input 'net': "):
            out = affine.affine_map_to_corners(value, corners)
        g = out.points if isinstance(out, AffineMinimalNet) else out
        got = np.array([g[0, 0], g[-1, 0], g[-1, -1], g[0, -1]])
        target = np.asarray(corners, dtype=np.float64)
        miss = float(np.linalg.norm(got - target, axis=1).max())
        size = float(np.ptp(target, axis=0).max()) or 1.0
        if miss > 1e-9 * size:
            k = int(np.linalg.norm(got - target, axis=1).argmax())
            ctx.warn(
                f"param 'corners': the net's corners are coplanar, so corner {k} misses its target "
                f"{target[k].tolist()} by {miss:.3g}"
            )
        return {"net": out, "miss": miss}
