"""Write the target of ``fit_roof.json``: ``examples/data/roof.3dm``, a NURBS saddle roof (rhino3dm).

    python examples/make_roof.py

The roof is a saddle over a cushion-shaped plan 24 m x 18 m: its corners are
at heights 2.4 m and 9.6 m, its four edges bow out by 2.8 m and 2.1 m in plan and arch
in height, and its middle sags by 25 cm.  Without the sag it would be a smooth
affine minimal surface -- the Lelievre image (eq. 5) of the co-normals
n(s, t) = (s, t, -1 + a s^2 + a t^2), a = 0.25, mapped affinely to the plan
and heights -- with the sag it is not: the sag,

    dz = -0.25 m (1 - s^2)(1 - t^2)   (s, t in [-1, 1]; zero on the edges),

is the part no net of smoothly joined hypar panels can follow once the net's
boundary lies on the roof's edges.  The roof is written as a bicubic NURBS
surface of 12 x 10 control points fitted by least squares to the design
(within a few millimetres), on layer ``roof`` (named ``roof``), its four
edges on layer ``edges``; the file is written atomically.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TARGET = HERE / "data" / "roof.3dm"
NU, NV = 12, 10  # control points along s (x) and t (y)
CAMBER = 0.25  # a in n = (s, t, -1 + a s^2 + a t^2)
SAG = 0.25  # metres


def roof_points(ns: int, nt: int) -> np.ndarray:
    """The designed roof on an ns x nt grid of (s, t) in [-1, 1]^2: an (ns, nt, 3) array (metres).

    The affine minimal saddle (the Lelievre net of the co-normals above,
    computed in closed form on the grid: its limit as the grid is refined)
    mapped so that its plan spans 24 m x 18 m and its corners lie at 2.4 m
    and 9.6 m, minus the sag.
    """
    s, t = np.meshgrid(np.linspace(-1.0, 1.0, ns), np.linspace(-1.0, 1.0, nt), indexing="ij")
    a = CAMBER
    # f_s = n x n_s, f_t = n_t x n for n = (s, t, -1 + a s^2 + a t^2) integrate to
    x = -t * (1.0 - a * s * s) - a * t**3 / 3.0
    y = -s * (1.0 + a * s * s / 3.0) + a * s * t * t
    z = -s * t
    # to 24 m x 18 m in plan (x along s), corner heights 6 -+ 3.6 m
    X, Y = -y, -x
    X = 24.0 * (X - X.min()) / np.ptp(X) - 12.0
    Y = 18.0 * (Y - Y.min()) / np.ptp(Y) - 9.0
    Z = 6.0 - 3.6 * z / np.abs(z).max() - SAG * (1 - s * s) * (1 - t * t)
    return np.stack([X, Y, Z], axis=-1)


def clamped_knots(count: int, order: int) -> list[float]:
    """openNURBS knots (count + order - 2 of them) of a clamped uniform B-spline."""
    inner = count - order
    return [0.0] * (order - 1) + [float(k) for k in range(1, inner + 1)] + [float(inner + 1)] * (order - 1)


def bspline_basis(t: np.ndarray, count: int, order: int = 4) -> np.ndarray:
    """(len(t), count) values of the clamped uniform B-spline basis (Cox-de Boor) at parameters t."""
    knots = np.array([0.0] + clamped_knots(count, order) + [float(count - order + 1)])
    t = np.asarray(t, dtype=float)
    end = knots[-1]
    B = ((knots[:-1] <= t[:, None]) & (t[:, None] < knots[1:])).astype(float)
    last = np.flatnonzero(knots[:-1] < end)[-1]  # the last non-empty span holds t = end
    B[t >= end, :] = 0.0
    B[t >= end, last] = 1.0
    for k in range(2, order + 1):
        nb = B.shape[1] - 1
        out = np.zeros((len(t), nb))
        for i in range(nb):
            d1 = knots[i + k - 1] - knots[i]
            d2 = knots[i + k] - knots[i + 1]
            if d1 > 0:
                out[:, i] += (t - knots[i]) / d1 * B[:, i]
            if d2 > 0:
                out[:, i] += (knots[i + k] - t) / d2 * B[:, i + 1]
        B = out
    return B


def control_points() -> np.ndarray:
    """(NU, NV, 3) control points: the least-squares bicubic fit to the design sampled on 97 x 73 points."""
    ns, nt = 97, 73
    P = roof_points(ns, nt)
    Bu = bspline_basis(np.linspace(0.0, NU - 3.0, ns), NU)
    Bv = bspline_basis(np.linspace(0.0, NV - 3.0, nt), NV)
    pu, pv = np.linalg.pinv(Bu), np.linalg.pinv(Bv)
    return np.einsum("ai,ijk,bj->abk", pu, P, pv)


def build(rhino3dm):
    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = rhino3dm.UnitSystem.Meters
    model.ApplicationName = "hyparflow examples/make_roof.py"
    roof_layer = model.Layers.AddLayer("roof", (200, 200, 210, 255))
    edge_layer = model.Layers.AddLayer("edges", (40, 40, 40, 255))
    srf = rhino3dm.NurbsSurface.Create(3, False, 4, 4, NU, NV)
    C = control_points()
    for a in range(NU):
        for b in range(NV):
            x, y, z = (float(c) for c in C[a, b])
            srf.Points[a, b] = rhino3dm.Point4d(x, y, z, 1.0)
    for knots, count in ((srf.KnotsU, NU), (srf.KnotsV, NV)):
        for k, t in enumerate(clamped_knots(count, 4)):
            knots[k] = t
    if not srf.IsValid:
        raise RuntimeError("the roof surface is not valid")
    attrs = rhino3dm.ObjectAttributes()
    attrs.LayerIndex = roof_layer
    attrs.Name = "roof"
    model.Objects.AddSurface(srf, attrs)
    du, dv = srf.Domain(0), srf.Domain(1)
    for name, iso in (("edge y=-9", srf.IsoCurve(0, dv.T0)), ("edge y=9", srf.IsoCurve(0, dv.T1)),
                      ("edge x=-12", srf.IsoCurve(1, du.T0)), ("edge x=12", srf.IsoCurve(1, du.T1))):
        e = rhino3dm.ObjectAttributes()
        e.LayerIndex = edge_layer
        e.Name = name
        model.Objects.AddCurve(iso, e)
    return model


def main() -> int:
    import rhino3dm

    model = build(rhino3dm)
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    tmp = TARGET.with_name(f".{TARGET.name}.tmp")
    try:
        if not model.Write(str(tmp), 7):
            raise OSError(f"rhino3dm could not write {tmp}")
        os.replace(tmp, TARGET)
    finally:
        if tmp.exists():
            tmp.unlink()
    print(TARGET.relative_to(HERE.parent))
    return 0


if __name__ == "__main__":
    sys.exit(main())
