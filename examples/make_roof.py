"""Write the target of ``fit_roof.json``: ``examples/data/roof.3dm``, a NURBS saddle roof (rhino3dm).

    python examples/make_roof.py

The roof spans 24 m x 18 m in plan: a hypar z = 6 - x y / 30 (its edges are
straight rulings) with a sag that vanishes on the border and a gentle wave,
written as a bicubic NURBS surface whose 9 x 7 control points sample

    z(x, y) = 6 - x y / 30 + 0.8 (1 - x^2/144)(1 - y^2/81) + 0.15 sin(x / 4)(1 - y^2/81).

It is negatively curved everywhere but deliberately not affine minimal, so
no net of smoothly joined hypar panels meets it exactly. The surface is on
layer ``roof`` (named ``roof``), its four edges on layer ``edges``; the
file is written atomically.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TARGET = HERE / "data" / "roof.3dm"
NU, NV = 9, 7  # control points along x and y


def roof_z(x, y):
    """The sampled height function (metres)."""
    return 6.0 - x * y / 30.0 + 0.8 * (1 - x * x / 144) * (1 - y * y / 81) + 0.15 * np.sin(x / 4) * (1 - y * y / 81)


def clamped_knots(count: int, order: int) -> list[float]:
    """openNURBS knots (count + order - 2 of them) of a clamped uniform B-spline."""
    inner = count - order
    return [0.0] * (order - 1) + [float(k) for k in range(1, inner + 1)] + [float(inner + 1)] * (order - 1)


def build(rhino3dm):
    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = rhino3dm.UnitSystem.Meters
    model.ApplicationName = "hyparflow examples/make_roof.py"
    roof_layer = model.Layers.AddLayer("roof", (200, 200, 210, 255))
    edge_layer = model.Layers.AddLayer("edges", (40, 40, 40, 255))
    srf = rhino3dm.NurbsSurface.Create(3, False, 4, 4, NU, NV)
    xs, ys = np.linspace(-12.0, 12.0, NU), np.linspace(-9.0, 9.0, NV)
    for a, x in enumerate(xs):
        for b, y in enumerate(ys):
            srf.Points[a, b] = rhino3dm.Point4d(float(x), float(y), float(roof_z(x, y)), 1.0)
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
