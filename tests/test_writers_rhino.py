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


@pytest.mark.parametrize("mode, rulings_as", [("patches", "polylines"), ("mesh", "lines")])
def test_parts_join_into_the_same_model(tmp_path, monkeypatch, mode, rulings_as):
    f = _net()
    seg = np.asarray(rulings(f, 2)).reshape(-1, 2, 3)
    V, T, _ = bilinear_mesh(f, 2)
    content = _content(f, units="millimeters", rulings=seg, ruling_count=2, rulings_as=rulings_as, lines=seg[:5] + 1.0,
                       title="Roof", description="two\nlines", mode=mode, flip=True, target=(V + 0.5, T))
    whole = tmp_path / "whole.3dm"
    rh.write_3dm(whole, content, file_name=str(whole))
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 17)  # many parts, one of them short
    parts = tmp_path / "parts.3dm"
    rh.write_3dm(parts, content, file_name=str(parts))
    a, objs_a = _read(whole)
    b, objs_b = _read(parts)
    n = rh.rhino_objects(9, 7, 2, 5, mode, target=True, rulings_as=rulings_as)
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


def _points(curve):
    return np.array([_xyz(curve.Point(k)) for k in range(curve.PointCount)])


def test_ruling_polylines_are_exactly_the_patches_rulings(tmp_path):
    """Each polyline's segments are the rulings of the patches of its strip, bit for bit; every vertex lies on both
    patches beside it, every segment on its patch; a parameter off by 1e-9 is not on them (the negative control)."""
    M, N, r = 6, 5, 3
    f = _net(M, N)
    seg = np.asarray(rulings(f, r)).reshape(-1, 2, 3)
    models = {}
    for mode in ("polylines", "lines"):
        path = tmp_path / f"{mode}.3dm"
        rh.write_3dm(path, rh.Model3dm(f, rulings=seg, ruling_count=r, rulings_as=mode), file_name=str(path))
        models[mode] = {o.Attributes.Name: o.Geometry for o in rhino3dm.File3dm.Read(str(path)).Objects}
    poly, lines = models["polylines"], models["lines"]
    assert sum(name.startswith("ruling") for name in poly) == r * (M - 1) + r * (N - 1)
    assert sum(name.startswith("ruling") for name in lines) == 2 * r * (M - 1) * (N - 1)
    ends = lambda c: np.array([_xyz(c.PointAtStart), _xyz(c.PointAtEnd)])  # noqa: E731
    on = lambda srf, s, t, p, tol=1e-13: np.allclose(_xyz(srf.PointAt(s, t)), p, rtol=0, atol=tol)  # noqa: E731
    bent = 0
    for k in range(r):
        c = (k + 0.5) / r
        for i in range(M - 1):  # e2: s = c through the patches j = 0 .. N-2 of row i
            pts = _points(poly[f"ruling e2 row {i} {k}"])
            assert pts.shape == (N, 3)
            for j in range(N - 1):
                assert np.array_equal(pts[j : j + 2], ends(lines[f"ruling e2 {i},{j} {k}"]))  # the same bits
                srf = poly[f"P {i}-{j}"]
                assert on(srf, c, 0.0, pts[j]) and on(srf, c, 1.0, pts[j + 1])  # both ends on this patch
                for lam in (0.25, 0.5, 0.9):  # and the segment between them
                    assert on(srf, c, lam, (1 - lam) * pts[j] + lam * pts[j + 1])
                assert not on(srf, c + 1e-9, 0.5, 0.5 * (pts[j] + pts[j + 1]), 1e-12)
            u = pts[1:] - pts[:-1]
            bent += int(np.abs(np.cross(u[1:], u[:-1])).max() > 1e-9)  # a polyline, not one straight line
        for j in range(N - 1):  # e1: t = c through the patches i = 0 .. M-2 of column j
            pts = _points(poly[f"ruling e1 column {j} {k}"])
            assert pts.shape == (M, 3)
            for i in range(M - 1):
                assert np.array_equal(pts[i : i + 2], ends(lines[f"ruling e1 {i},{j} {k}"]))
                srf = poly[f"P {i}-{j}"]
                assert on(srf, 0.0, c, pts[i]) and on(srf, 1.0, c, pts[i + 1])
                assert on(srf, 0.5, c, 0.5 * (pts[i] + pts[i + 1]))
                assert not on(srf, 0.5, c + 1e-9, 0.5 * (pts[i] + pts[i + 1]), 1e-12)
    assert bent > 0
    s = seg.reshape(2, M - 1, N - 1, r, 2, 3)  # the kernel's neighbouring rulings meet, bit for bit
    assert np.array_equal(s[0, :, 1:, :, 0], s[0, :, :-1, :, 1])
    assert np.array_equal(s[1, 1:, :, :, 0], s[1, :-1, :, :, 1])


@pytest.mark.parametrize("family, end", [(0, 1), (1, 0)])
def test_ruling_polylines_refuse_rulings_that_do_not_meet(family, end):
    """Negative control: one ruling end moved by one ulp (of an inner edge) is not joined into a polyline."""
    M, N, r = 5, 4, 2
    seg = np.asarray(rulings(_net(M, N), r)).reshape(2, M - 1, N - 1, r, 2, 3).copy()
    e2, e1 = rh.ruling_polylines(seg.reshape(-1, 2, 3), M, N, r)  # as given: joined
    assert np.array_equal(e2[1, 1, 1:3], seg[0, 1, 0:2, 1, 1]) and np.array_equal(e1[2, 0, 2:4], seg[1, 1:3, 2, 0, 1])
    seg[family, 1, 1, 1, end, 2] = np.nextafter(seg[family, 1, 1, 1, end, 2], np.inf)
    with pytest.raises(ValueError, match="do not meet exactly"):
        rh.ruling_polylines(seg.reshape(-1, 2, 3), M, N, r)
