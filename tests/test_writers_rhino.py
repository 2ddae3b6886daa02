"""The .3dm writer: layers under the title, groups, user text, orientation, exact meshes, streamed parts."""
from __future__ import annotations

import numpy as np
import pytest

from nodes.geometry import bilinear_mesh, lelievre, panel_table, thomsen_type1
from nodes.geometry.surface import rulings
from nodes.writers import rhino as rh

rhino3dm = pytest.importorskip("rhino3dm")


def _net(M=9, N=7):
    return lelievre(thomsen_type1(0.6, u_count=M, v_count=N))


def _content(f, **kw):
    return rh.Model3dm(f, schedule=panel_table(f), **kw)


def _xyz(p):
    return [p.X, p.Y, p.Z]


def _read(path):
    model = rhino3dm.File3dm.Read(str(path))
    assert model is not None, path
    layers = [layer.FullPath for layer in model.Layers]
    out = []
    for o in model.Objects:
        g = o.Geometry
        if isinstance(g, rhino3dm.NurbsSurface):
            key = [tuple(round(c, 12) for c in _xyz(g.Points[a, b])) for a in (0, 1) for b in (0, 1)]
        elif isinstance(g, rhino3dm.Curve):
            key = [tuple(round(c, 12) for c in _xyz(p)) for p in (g.PointAtStart, g.PointAtEnd)]
        else:
            key = [len(g.Vertices), len(g.Faces)]
        a = o.Attributes
        out.append((a.Name, layers[a.LayerIndex], type(g).__name__, key, a.GetUserStrings(), a.GetGroupList()))
    return model, out


@pytest.mark.parametrize("mode", ["patches", "mesh"])
def test_parts_join_into_the_same_model(tmp_path, monkeypatch, mode):
    f = _net()
    seg = np.asarray(rulings(f, 2)).reshape(-1, 2, 3)
    V, T, _ = bilinear_mesh(f, 2)
    content = _content(f, units="millimeters", rulings=seg, ruling_count=2, lines=seg[:5] + 1.0,
                       title="Roof", description="two\nlines", mode=mode, flip=True, target=(V + 0.5, T))
    whole = tmp_path / "whole.3dm"
    rh.write_3dm(whole, content, file_name=str(whole))
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 17)  # many parts, one of them short
    parts = tmp_path / "parts.3dm"
    rh.write_3dm(parts, content, file_name=str(parts))
    a, objs_a = _read(whole)
    b, objs_b = _read(parts)
    n = rh.rhino_objects(9, 7, 2, 5, mode, target=True)
    assert len(objs_a) == n and objs_b == objs_a  # every object, in order, on its layer, named, its text and group
    assert len({o.Attributes.Id for o in b.Objects}) == n
    assert [g.Name for g in b.Groups] == ([f"P {i}" for i in range(8)] if mode == "patches" else [])
    if mode == "patches":  # the groups hold their patch rows, whichever part the patches were written in
        assert [o.Attributes.Name for o in b.Groups.GroupMembers(3)] == [f"P 3-{j}" for j in range(6)]
    assert rhino3dm.File3dm.ReadNotes(str(parts)) == "Roof\n\ntwo\nlines"
    assert b.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Millimeters and b.Strings["title"] == "Roof"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.3dm", "whole.3dm"]  # no part left behind


def test_layers_hang_under_the_title_with_their_colours(tmp_path):
    f = _net()
    path = tmp_path / "m.3dm"
    title = "(draft)  Pavilion:: roof\nsouth"
    rh.write_3dm(path, _content(f, title=title, target=bilinear_mesh(f, 1)[:2]))
    model = rhino3dm.File3dm.Read(str(path))
    parent = rh.layer_name(title)
    assert parent == "draft) Pavilion: roof south"
    layers = {layer.FullPath: layer for layer in model.Layers}
    assert list(layers) == [parent] + [f"{parent}::{s}" for s in ("patches", "net", "rulings", "target")]
    top = layers[parent]
    assert all(layers[f"{parent}::{s}"].ParentLayerId == top.Id for s in ("patches", "net", "rulings", "target"))
    assert layers[f"{parent}::patches"].Color == (226, 207, 174, 255)
    assert layers[f"{parent}::net"].Color == (42, 45, 51, 255)
    assert layers[f"{parent}::rulings"].Color == (138, 59, 18, 255)
    rh.write_3dm(path, rh.Model3dm(f))  # no title, no target, no lines: the parent is "hyparflow"
    names = [layer.FullPath for layer in rhino3dm.File3dm.Read(str(path)).Layers]
    assert names == ["hyparflow", "hyparflow::patches", "hyparflow::net", "hyparflow::rulings"]


def test_every_patch_carries_its_schedule(tmp_path):
    f = _net()
    t = panel_table(f)
    path = tmp_path / "m.3dm"
    rh.write_3dm(path, _content(f, units="centimeters"))
    model = rhino3dm.File3dm.Read(str(path))
    patches = [o for o in model.Objects if isinstance(o.Geometry, rhino3dm.NurbsSurface)]
    assert len(patches) == len(t["i"]) == 8 * 6
    for k, o in enumerate(patches):
        text = dict(o.Attributes.GetUserStrings())
        assert tuple(text) == rh.PATCH_KEYS
        i, j = int(t["i"][k]), int(t["j"][k])
        assert o.Attributes.Name == text["id"] == rh.patch_id(i, j) == f"P {i}-{j}"
        assert (int(text["i"]), int(text["j"])) == (i, j)
        assert o.Attributes.GetGroupList() == (i,)
        assert float(text["area"]) == t["area"][k] * 100.0 ** 2  # cm^2, exact
        assert float(text["twist"]) == t["twist"][k] and float(text["warp"]) == t["warp"][k]
        assert float(text["ruling_angle"]) == np.degrees(t["ruling_angle"][k])
        assert [float(x) for x in text["axis"].split(",")] == t["axis"][k].tolist()
        assert text["units"] == "cm, area cm2, ruling_angle deg"
        # the area is the patch's: the user text of the surface it is attached to
        srf = o.Geometry
        assert np.allclose(_xyz(srf.PointAt(0, 0)), 100.0 * f[i, j], rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("flip", [False, True])
def test_patches_are_exact_either_way_round(tmp_path, flip):
    f = _net(5, 4)
    path = tmp_path / "m.3dm"
    rh.write_3dm(path, rh.Model3dm(f, flip=flip))
    model = rhino3dm.File3dm.Read(str(path))
    patches = {o.Attributes.Name: o.Geometry for o in model.Objects if isinstance(o.Geometry, rhino3dm.NurbsSurface)}
    rng = np.random.default_rng(3)
    for i in range(4):
        for j in range(3):
            srf = patches[f"P {i}-{j}"]
            assert (srf.Domain(0).T0, srf.Domain(0).T1, srf.Domain(1).T0, srf.Domain(1).T1) == (0, 1, 0, 1)
            for s, t in rng.random((5, 2)):
                u, v = (t, s) if flip else (s, t)  # a turned patch runs u along the net's j
                x = (1 - s) * (1 - t) * f[i, j] + s * (1 - t) * f[i + 1, j] + (1 - s) * t * f[i, j + 1] \
                    + s * t * f[i + 1, j + 1]
                assert np.allclose(_xyz(srf.PointAt(u, v)), x, rtol=0, atol=1e-14)
                xs, xt = (1 - t) * (f[i + 1, j] - f[i, j]) + t * (f[i + 1, j + 1] - f[i, j + 1]), \
                    (1 - s) * (f[i, j + 1] - f[i, j]) + s * (f[i + 1, j + 1] - f[i + 1, j])
                n = np.cross(xs, xt)
                n /= np.linalg.norm(n)
                assert np.allclose(_xyz(srf.NormalAt(u, v)), -n if flip else n, atol=1e-12)


@pytest.mark.parametrize("flip", [False, True])
def test_the_joined_mesh_is_double_precision_and_turns(tmp_path, flip):
    f = _net(5, 4) + [512000.25, 5400000.125, 300.0]  # survey coordinates: float32 would move them by 0.25 m
    path = tmp_path / "m.3dm"
    rh.write_3dm(path, rh.Model3dm(f, mode="mesh", flip=flip))
    model = rhino3dm.File3dm.Read(str(path))
    (mesh,) = [o.Geometry for o in model.Objects if isinstance(o.Geometry, rhino3dm.Mesh)]
    got = np.array([_xyz(p) for p in mesh.Vertices.ToPoint3dArray()])
    assert np.array_equal(got, f.reshape(-1, 3))
    first = list(mesh.Faces[0])
    assert first == ([0, 1, 5, 4] if flip else [0, 4, 5, 1])  # quad f00 f10 f11 f01, or the other way round
    normal = np.cross(f[1, 0] - f[0, 0], f[0, 1] - f[0, 0])
    n0 = mesh.Normals[0]
    assert np.sign(np.dot(_xyz(n0), normal)) == (-1 if flip else 1)


def test_a_failed_part_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 10)
    calls = []

    def check():
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rh.write_3dm(tmp_path / "x.3dm", rh.Model3dm(_net()), check=check)
    assert list(tmp_path.iterdir()) == []
