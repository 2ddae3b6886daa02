"""The streamed .3dm writer: a model written in parts reads back as the model built whole."""
from __future__ import annotations

import numpy as np
import pytest

from nodes.geometry import lelievre, thomsen_type1
from nodes.geometry.surface import rulings
from nodes.writers import rhino as rh

rhino3dm = pytest.importorskip("rhino3dm")


def _net(M=9, N=7):
    return lelievre(thomsen_type1(0.6, u_count=M, v_count=N))


def _read(path):
    model = rhino3dm.File3dm.Read(str(path))
    assert model is not None, path
    layers = [layer.Name for layer in model.Layers]
    out = []
    for o in model.Objects:
        g = o.Geometry
        if isinstance(g, rhino3dm.NurbsSurface):
            key = [tuple(round(c, 12) for c in (g.Points[a, b].X, g.Points[a, b].Y, g.Points[a, b].Z))
                   for a in (0, 1) for b in (0, 1)]
        elif isinstance(g, rhino3dm.Curve):
            key = [tuple(round(c, 12) for c in (p.X, p.Y, p.Z)) for p in (g.PointAtStart, g.PointAtEnd)]
        else:
            key = [len(g.Vertices), len(g.Faces)]
        out.append((o.Attributes.Name, layers[o.Attributes.LayerIndex], type(g).__name__, key))
    return model, out


@pytest.mark.parametrize("mode", ["patches", "mesh"])
def test_parts_join_into_the_same_model(tmp_path, monkeypatch, mode):
    f = _net()
    seg = np.asarray(rulings(f, 2)).reshape(-1, 2, 3)
    extra = seg[:5] + 1.0
    kw = dict(scale=1000.0, unit_name="Millimeters", rulings_segments=seg, ruling_count=2, extra=extra,
              extra_name="lines", title="Roof", description="two\nlines", mode=mode)
    whole = tmp_path / "whole.3dm"
    rh.write_3dm(whole, f, file_name=str(whole), **kw)
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 17)  # many parts, one of them short
    parts = tmp_path / "parts.3dm"
    rh.write_3dm(parts, f, file_name=str(parts), **kw)
    a, objs_a = _read(whole)
    b, objs_b = _read(parts)
    n = rh.rhino_objects(9, 7, 2, len(extra), mode)
    assert len(objs_a) == n and objs_b == objs_a  # every object, in order, on its layer, with its name
    assert len({o.Attributes.Id for o in b.Objects}) == n
    assert rhino3dm.File3dm.ReadNotes(str(parts)) == "Roof\n\ntwo\nlines"
    assert b.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Millimeters and b.Strings["title"] == "Roof"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.3dm", "whole.3dm"]  # no part left behind


def test_a_failed_part_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 10)
    calls = []

    def check():
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rh.write_3dm(tmp_path / "x.3dm", _net(), scale=1.0, unit_name="Meters", check=check)
    assert list(tmp_path.iterdir()) == []
