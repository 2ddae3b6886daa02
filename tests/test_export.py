"""Export nodes through the engine: every file is read back with an independent reader.

Meshes with pyvista (and the OBJ text by hand), the .3dm with rhino3dm (each
patch evaluated at its corners and its midpoint), the .npz with numpy, CSV and
JSON with the standard library, the PNG with Pillow.  Plus atomic writes, path
safety and the named errors.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from graph_engine import Graph, default_registry
from graph_engine.evaluate import Evaluator
from graph_engine.node import NodeContext, NodeError, ParamError
from nodes import export
from nodes.types import Table

M, N = 6, 5  # a small Thomsen net (eq. 6) through Lelievre (eq. 5)
TITLE = "Export test: Thomsen 6 x 5"


def _graph(*, title: str = TITLE) -> Graph:
    g = Graph(default_registry(), meta={"title": title, "description": "a small net for the export tests"})
    g.add_node("net.thomsen", "normals", {"u_count": M, "v_count": N, "alpha": 0.6})
    g.add_node("transform.lelievre", "surface")
    g.link("normals.net", "surface.normals")
    return g


def _run(g: Graph, out: Path, **kw):
    ev = Evaluator(g, out_dir=out, **kw)
    states = ev.evaluate(run_exports=True)
    return ev, states


def _net(ev) -> np.ndarray:
    return np.asarray(ev.value("surface", "net").points)


def _export(tmp_path, type_id, params, links, *, graph=None):
    g = graph or _graph()
    g.add_node(type_id, "save", params)
    for src, dst in links:
        g.link(src, dst)
    ev, states = _run(g, tmp_path)
    return ev, states["save"]


# --------------------------------------------------------------------------- export.mesh


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".vtp"])
def test_mesh_of_surface_reads_back(tmp_path, suffix):
    import pyvista as pv

    g = _graph()
    g.add_node("surface.bilinear", "mesh", {"samples": 3})
    g.link("surface.net", "mesh.net")
    ev, state = _export(tmp_path, "export.mesh", {"path": f"roof{suffix}", "normals": "as built"},
                        [("mesh.mesh", "save.mesh")], graph=g)
    assert state.status == "ok", state.messages
    path = Path(ev.value("save", "path"))
    assert path == (tmp_path / f"roof{suffix}").resolve() and path.is_file()
    mesh = ev.value("mesh", "mesh")
    back = pv.read(path)
    assert back.n_points == len(mesh.vertices) == (3 * (M - 1) + 1) * (3 * (N - 1) + 1)
    assert back.n_cells == len(mesh.triangles)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    tol = 1e-6 * float(np.abs(mesh.vertices).max())  # float32 in PLY and STL
    assert np.allclose(np.asarray(back.bounds)[0::2], lo, atol=tol)
    assert np.allclose(np.asarray(back.bounds)[1::2], hi, atol=tol)
    if suffix == ".vtp":  # float64 points and the exact normals
        assert np.array_equal(np.asarray(back.points), mesh.vertices)
        assert np.array_equal(np.asarray(back.point_data["Normals"]), mesh.normals)
    if suffix == ".ply":
        assert np.allclose(np.asarray(back.point_data["Normals"]), mesh.normals, atol=1e-6)


def test_obj_is_exact_with_normals(tmp_path):
    g = _graph()
    g.add_node("surface.bilinear", "mesh", {"samples": 2})
    g.link("surface.net", "mesh.net")
    ev, state = _export(tmp_path, "export.mesh", {"path": "exact.obj", "normals": "as built"},
                        [("mesh.mesh", "save.mesh")], graph=g)
    assert state.status == "ok", state.messages
    mesh = ev.value("mesh", "mesh")
    lines = (tmp_path / "exact.obj").read_text().splitlines()
    assert lines[0] == f"# hyparflow export.mesh: {TITLE}"
    v = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("v ")])
    vn = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("vn ")])
    faces = [ln.split()[1:] for ln in lines if ln.startswith("f ")]
    assert np.array_equal(v, mesh.vertices) and np.array_equal(vn, mesh.normals)  # bit-exact round trip
    assert all(len(fc) == 3 and all(c.split("//")[0] == c.split("//")[1] for c in fc) for fc in faces)
    tri = np.array([[int(c.split("//")[0]) - 1 for c in fc] for fc in faces])
    assert np.array_equal(tri, mesh.triangles)


@pytest.mark.parametrize("suffix", [".obj", ".vtp"])
def test_net_is_written_as_its_quads(tmp_path, suffix):
    import pyvista as pv

    ev, state = _export(tmp_path, "export.mesh", {"path": f"quads{suffix}", "normals": "as built"},
                        [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    f = _net(ev)
    back = pv.read(tmp_path / f"quads{suffix}")
    assert back.n_points == M * N and back.n_cells == (M - 1) * (N - 1)
    assert np.allclose(np.asarray(back.points), f.reshape(-1, 3), rtol=0, atol=1e-12 * np.abs(f).max())
    cells = back.faces.reshape(-1, 5)
    assert (cells[:, 0] == 4).all()
    # first quad: f_00, f_10, f_11, f_01 (row-major vertex numbering)
    assert cells[0, 1:].tolist() == [0, N, N + 1, 1]
    normals = np.asarray(back.point_data["Normals"])
    # vertex normals are orthogonal to the star's edges (an A-net: planar stars)
    e = f[2, 1] - f[1, 1]
    tol = 1e-6 if suffix == ".obj" else 1e-12  # vtkOBJReader reads normals as float32
    assert abs(float(normals.reshape(M, N, 3)[1, 1] @ e)) < tol * np.linalg.norm(e)


def test_net_quads_as_stl_are_triangulated(tmp_path):
    import pyvista as pv

    ev, state = _export(tmp_path, "export.mesh", {"path": "quads.stl"}, [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    back = pv.read(tmp_path / "quads.stl")
    assert back.n_cells == 2 * (M - 1) * (N - 1) and back.is_all_triangles


def test_mesh_needs_exactly_one_input(tmp_path):
    _, state = _export(tmp_path, "export.mesh", {"path": "none.obj"}, [])
    assert state.status == "error"
    assert "'mesh'" in state.messages[0] and "'net'" in state.messages[0] and "neither" in state.messages[0]
    g = _graph()
    g.add_node("surface.bilinear", "mesh", {"samples": 2})
    g.link("surface.net", "mesh.net")
    _, state = _export(tmp_path, "export.mesh", {"path": "both.obj"},
                       [("mesh.mesh", "save.mesh"), ("surface.net", "save.net")], graph=g)
    assert state.status == "error" and "not both" in state.messages[0]
    assert not list(tmp_path.glob("*.obj"))


# --------------------------------------------------------------------------- export.rhino


def _read_3dm(path):
    import rhino3dm

    model = rhino3dm.File3dm.Read(str(path))
    assert model is not None, f"rhino3dm cannot read {path}"
    layers = {model.Layers[k].Index: model.Layers[k].FullPath for k in range(len(model.Layers))}
    objects = [(o.Attributes.Name, layers[o.Attributes.LayerIndex], o.Geometry) for o in model.Objects]
    return model, objects


@pytest.mark.parametrize("normals", ["as built", "up", "down"])
def test_rhino_patches_are_exact_bilinear_surfaces(tmp_path, normals):
    import rhino3dm

    ev, state = _export(tmp_path, "export.rhino", {"path": "model.3dm", "rulings": 2, "normals": normals},
                        [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    f = _net(ev)
    model, objects = _read_3dm(tmp_path / "model.3dm")
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Meters
    assert TITLE in rhino3dm.File3dm.ReadNotes(str(tmp_path / "model.3dm"))
    assert model.Strings["title"] == TITLE
    assert sorted({layer for _, layer, _ in objects}) == [f"{TITLE}::{s}" for s in ("net", "patches", "rulings")]
    patches = {name: g for name, layer, g in objects if layer.endswith("::patches")}
    assert sorted(patches) == sorted(f"P {i}-{j}" for i in range(M - 1) for j in range(N - 1))
    assert export.net_upness(f) < 0  # this Thomsen net's quads face down: 'up' turns the patches over
    turned = normals == "up"
    scale = float(np.abs(f).max())
    z = []
    for i in range(M - 1):
        for j in range(N - 1):
            srf = patches[f"P {i}-{j}"]
            assert isinstance(srf, rhino3dm.NurbsSurface)
            assert (srf.OrderU, srf.OrderV, srf.Points.CountU, srf.Points.CountV) == (2, 2, 2, 2)
            assert not srf.IsRational
            (u0, u1), (v0, v1) = (srf.Domain(0).T0, srf.Domain(0).T1), (srf.Domain(1).T0, srf.Domain(1).T1)

            def at(s, t, srf=srf, u0=u0, u1=u1, v0=v0, v1=v1):  # x(s, t): a turned patch runs u along the net's j
                u, v = u0 + s * (u1 - u0), v0 + t * (v1 - v0)
                return srf.PointAt(v, u) if turned else srf.PointAt(u, v)
            for (s, t), want in (((0, 0), f[i, j]), ((1, 0), f[i + 1, j]), ((0, 1), f[i, j + 1]),
                                 ((1, 1), f[i + 1, j + 1]), ((0.5, 0.5), 0.25 * (f[i, j] + f[i + 1, j] + f[i, j + 1]
                                                                                   + f[i + 1, j + 1]))):
                p = at(s, t)
                assert np.allclose([p.X, p.Y, p.Z], want, rtol=0, atol=1e-12 * scale)
            s, t = 0.3, 0.8  # and a generic point x(s, t) of the patch
            p = at(s, t)
            x = ((1 - s) * (1 - t) * f[i, j] + s * (1 - t) * f[i + 1, j] + (1 - s) * t * f[i, j + 1]
                 + s * t * f[i + 1, j + 1])
            assert np.allclose([p.X, p.Y, p.Z], x, rtol=0, atol=1e-12 * scale)
            n = srf.NormalAt(0.5 * (u0 + u1), 0.5 * (v0 + v1))
            z.append(n.Z)
    assert (np.mean(z) > 0) == (normals == "up")  # this net faces down as built, up when turned
    net = {name: g for name, layer, g in objects if layer.endswith("::net")}
    assert sorted(net) == sorted([f"row {i}" for i in range(M)] + [f"column {j}" for j in range(N)])
    row = net["row 2"]
    assert isinstance(row, rhino3dm.PolylineCurve) and row.PointCount == N
    assert np.allclose([[row.Point(k).X, row.Point(k).Y, row.Point(k).Z] for k in range(N)], f[2], atol=1e-12 * scale)
    rulings = [g for _, layer, g in objects if layer.endswith("::rulings")]
    assert len(rulings) == 2 * (M - 1) + 2 * (N - 1)  # joined across their strips (rulings_as="polylines")
    assert all(isinstance(r, rhino3dm.PolylineCurve) for r in rulings)


def test_rhino_units_scale_and_extra_curves(tmp_path):
    import rhino3dm

    g = _graph()
    g.add_node("surface.rulings", "lines", {"count": 1})
    g.link("surface.net", "lines.net")
    ev, state = _export(tmp_path, "export.rhino", {"path": "mm.3dm", "units": "millimeters", "rulings": 0,
                                                   "normals": "as built"},
                        [("surface.net", "save.net"), ("lines.lines", "save.lines")], graph=g)
    assert state.status == "ok", state.messages
    f = _net(ev)
    model, objects = _read_3dm(tmp_path / "mm.3dm")
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Millimeters
    layers = {layer.split("::")[-1] for _, layer, _ in objects}
    assert "rulings" not in layers and "curves" in layers
    assert sum(layer.endswith("::curves") for _, layer, _ in objects) == len(ev.value("lines", "lines").segments)
    srf = next(g for name, _, g in objects if name == "P 0-0")
    p = srf.PointAt(srf.Domain(0).T1, srf.Domain(1).T0)
    assert np.allclose([p.X, p.Y, p.Z], 1000.0 * f[1, 0], rtol=1e-13)


def test_3dm_notes_record_is_checked_by_the_reader(tmp_path):
    """A corrupted notes record (bad CRC) makes rhino3dm refuse the file: the record we write is the real one."""
    import rhino3dm

    model = rhino3dm.File3dm()
    model.Objects.AddLine(rhino3dm.Point3d(0, 0, 0), rhino3dm.Point3d(1, 2, 3))
    path = tmp_path / "notes.3dm"
    assert model.Write(str(path), 7)
    export.set_3dm_properties(path, notes="Pavillon — Dach\nzweite Zeile", file_name=str(path))
    assert rhino3dm.File3dm.ReadNotes(str(path)) == "Pavillon — Dach\nzweite Zeile"
    assert len(rhino3dm.File3dm.Read(str(path)).Objects) == 1
    export.set_3dm_properties(path, notes="again")  # replaces, not appends
    assert rhino3dm.File3dm.ReadNotes(str(path)) == "again"
    data = bytearray(path.read_bytes())
    k = data.index(b"a\x00g\x00a\x00i\x00n\x00")
    data[k] ^= 0x01
    path.write_bytes(bytes(data))
    assert rhino3dm.File3dm.Read(str(path)) is None


# --------------------------------------------------------------------------- export.array


def test_array_holds_net_and_conormals(tmp_path):
    ev, state = _export(tmp_path, "export.array", {"path": "net.npz"}, [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    with np.load(tmp_path / "net.npz", allow_pickle=False) as data:
        assert sorted(data.files) == ["conormals", "points", "u", "v"]
        assert data["points"].shape == (M, N, 3) and data["points"].dtype == np.float64
        assert data["conormals"].shape == (M, N, 3) and data["conormals"].dtype == np.float64
        assert data["u"].shape == (M, 3) and data["v"].shape == (N, 3)
        n = ev.value("normals", "net")
        assert np.array_equal(data["points"], _net(ev))
        assert np.array_equal(data["conormals"], n.points)
        assert np.array_equal(data["u"][:, None] + data["v"][None], data["conormals"])
        # the co-normals are Lelievre's (eq. 5): f_i+1,j - f_ij = n_ij x n_i+1,j
        f, c = data["points"], data["conormals"]
        assert np.allclose(f[1:] - f[:-1], np.cross(c[:-1], c[1:]), atol=1e-12)


def test_array_of_a_plain_net_has_points_only(tmp_path):
    pts = [[0, 0, 0], [0, 1, 0], [0, 2, 0.5], [1, 0, 0], [1, 1, 1], [1, 2, 0]]
    g = Graph(default_registry())
    g.add_node("net.points", "grid", {"points": pts, "columns": 3})
    ev, state = _export(tmp_path, "export.array", {"path": "sub/plain.npz"}, [("grid.net", "save.net")], graph=g)
    assert state.status == "ok", state.messages
    with np.load(tmp_path / "sub" / "plain.npz") as data:
        assert data.files == ["points"]
        assert np.array_equal(data["points"], np.array(pts, float).reshape(2, 3, 3))


# --------------------------------------------------------------------------- export.table


def _panels_graph():
    g = _graph()
    g.add_node("analyze.panels", "panels", {"title": "schedule"})
    g.link("surface.net", "panels.net")
    return g


LABELS = {"m": "_m", "m^2": "_m2", "deg": ""}  # what the panel schedule's units add to its names, in metres


def test_table_csv_round_trip(tmp_path):
    ev, state = _export(tmp_path, "export.table", {"path": "panels.csv"}, [("panels.table", "save.table")],
                        graph=_panels_graph())
    assert state.status == "ok", state.messages
    table = ev.value("panels", "table")
    with open(tmp_path / "panels.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == table.n_rows == (M - 1) * (N - 1)
    header = [name + LABELS.get(table.units.get(name, ""), "") for name in table.columns]
    assert list(rows[0]) == header
    assert header[:4] == ["id", "i", "j", "c00_x_m"] and "area_m2" in header and "ruling_angle_deg" in header
    assert [r["id"] for r in rows] == [f"P {i}-{j}" for i in range(M - 1) for j in range(N - 1)]
    for name, head in zip(list(table.columns)[1:], header[1:]):
        got = [float(r[head]) for r in rows]
        assert got == [float(x) for x in table.columns[name]], name  # repr-exact floats


def test_table_json_round_trip(tmp_path):
    ev, state = _export(tmp_path, "export.table", {"path": "panels.json"}, [("panels.table", "save.table")],
                        graph=_panels_graph())
    assert state.status == "ok", state.messages
    table = ev.value("panels", "table")
    doc = json.loads((tmp_path / "panels.json").read_text(encoding="utf-8"))
    assert doc["title"] == "schedule" and doc["units"] == "meters"
    assert doc["columns"] == [name + LABELS.get(table.units.get(name, ""), "") for name in table.columns]
    doc["columns"] = list(table.columns)
    assert len(doc["rows"]) == table.n_rows
    for k, name in enumerate(doc["columns"]):
        assert [r[k] for r in doc["rows"]] == np.asarray(table.columns[name]).tolist()


def test_table_vector_columns_and_undefined_values(tmp_path):
    corners = np.arange(2 * 4 * 3, dtype=float).reshape(2, 4, 3) / 7.0
    t = Table({"i": np.array([0, 1]), "corners": corners, "axis": np.array([[0.0, 0.0, 1.0], [np.nan] * 3]),
               "ok": np.array([True, False]), "name": np.array(["a", "b,c"])}, "vectors")
    ctx = NodeContext("save", "export.table", out_dir=tmp_path)
    export.ExportTable().compute(ctx, table=t, path="v.csv")
    with open(tmp_path / "v.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[:4] == ["i", "corner00_x", "corner00_y", "corner00_z"]
    assert head[1:13] == [f"corner{c}_{x}" for c in ("00", "10", "11", "01") for x in "xyz"]
    assert head[13:] == ["axis_x", "axis_y", "axis_z", "ok", "name"]
    assert [float(x) for x in rows[1][1:13]] == corners[0].ravel().tolist()
    assert rows[2][13:16] == ["nan", "nan", "nan"] and rows[2][16:] == ["false", "b,c"]
    export.ExportTable().compute(ctx, table=t, path="v.json")
    doc = json.loads((tmp_path / "v.json").read_text())
    assert doc["rows"][0][1] == corners[0].tolist() and doc["rows"][1][2] == [None, None, None]
    assert doc["rows"][1][3:] == [False, "b,c"]
    with pytest.raises(NodeError, match="column 'b' has 1 rows"):
        export.ExportTable().compute(ctx, table=Table({"a": [1, 2], "b": [3]}), path="bad.csv")


# --------------------------------------------------------------------------- export.image


def test_image_has_the_size_and_shows_the_surface(tmp_path):
    from PIL import Image

    g = _graph()
    g.add_node("analyze.smoothness", "smooth")
    g.link("surface.net", "smooth.net")
    ev, state = _export(tmp_path, "export.image", {"path": "pic.png", "width": 320, "height": 200},
                        [("surface.net", "save.net")], graph=g)
    assert state.status == "ok", state.messages
    img = np.asarray(Image.open(tmp_path / "pic.png").convert("RGB"), dtype=float)
    assert img.shape == (200, 320, 3)
    assert img.std() > 10.0  # not blank
    # the surface colour fills a fair part of the picture, and the picture is framed on it
    surface = img[..., 0] - img[..., 2] > 20  # the warm surface colour; the background is cool grey-blue
    assert 0.1 < surface.mean() < 0.9
    ys, xs = np.nonzero(surface)
    assert xs.min() > 2 and xs.max() < 317 and ys.min() > 2 and ys.max() < 197
    # a field as a colour map, on the dark background, from the top
    g.add_node("export.image", "field_pic", {"path": "field.png", "width": 160, "height": 120, "view": "top",
                                             "background": "dark"})
    g.link("smooth.star_field", "field_pic.field")
    g.link("surface.net", "field_pic.net")
    ev, states = _run(g, tmp_path)
    assert states["field_pic"].status == "ok", states["field_pic"].messages
    img2 = np.asarray(Image.open(tmp_path / "field.png").convert("RGB"), dtype=float)
    assert img2.shape == (120, 160, 3) and img2.std() > 10.0
    assert img2[:5, :5].mean() < 80  # dark background


def test_image_needs_something_to_draw(tmp_path):
    _, state = _export(tmp_path, "export.image", {"path": "empty.png"}, [])
    assert state.status == "error" and "nothing to draw" in state.messages[0]
    assert not (tmp_path / "empty.png").exists()


# --------------------------------------------------------------------------- every export: atomic, safe, named errors

CASES = {
    "export.mesh": ("out.obj", [("surface.net", "save.net")]),
    "export.rhino": ("out.3dm", [("surface.net", "save.net")]),
    "export.array": ("out.npz", [("surface.net", "save.net")]),
    "export.table": ("out.csv", [("panels.table", "save.table")]),
    "export.image": ("out.png", [("surface.net", "save.net")]),
}


def _case_graph(type_id, path, links, **params):
    g = _panels_graph()
    extra = {"width": 48, "height": 32} if type_id == "export.image" else {}
    g.add_node(type_id, "save", {"path": path, **extra, **params})
    for a, b in links:
        g.link(a, b)
    return g


@pytest.mark.parametrize("type_id", sorted(CASES))
def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch, type_id):
    path, links = CASES[type_id]
    old = b"the previous export, to be kept"
    (tmp_path / path).write_bytes(old)

    def refuse(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    _, states = _run(_case_graph(type_id, path, links), tmp_path)
    assert states["save"].status == "error"
    assert "param 'path'" in states["save"].messages[0] and "No space left" in states["save"].messages[0]
    assert (tmp_path / path).read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == [path]
    monkeypatch.undo()
    ev, states = _run(_case_graph(type_id, path, links), tmp_path)  # and without the fault it is replaced
    assert states["save"].status == "ok", states["save"].messages
    assert (tmp_path / path).read_bytes() != old
    assert sorted(p.name for p in tmp_path.iterdir()) == [path]


@pytest.mark.parametrize("type_id", sorted(CASES))
@pytest.mark.parametrize("where", ["absolute", "escaping"])
def test_paths_outside_the_output_directory_are_refused(tmp_path, type_id, where):
    name, links = CASES[type_id]
    out = tmp_path / "out"
    out.mkdir()
    bad = str(tmp_path / name) if where == "absolute" else f"../{name}"
    _, states = _run(_case_graph(type_id, bad, links), out)
    assert states["save"].status == "error"
    msg = states["save"].messages[0]
    assert "param 'path'" in msg and repr(bad) in msg and "outside the output directory" in msg
    assert not (tmp_path / name).exists() and not list(out.iterdir())


@pytest.mark.parametrize("type_id", sorted(CASES))
def test_a_wrong_extension_lists_the_supported_ones(tmp_path, type_id):
    _, links = CASES[type_id]
    _, states = _run(_case_graph(type_id, "model.dxf", links), tmp_path)
    assert states["save"].status == "error"
    msg = states["save"].messages[0]
    cls = default_registry().get(type_id)
    assert "param 'path'" in msg and "'model.dxf'" in msg and "'.dxf'" in msg
    assert all(s in msg for s in cls.SUFFIXES)
    assert not list(tmp_path.iterdir())


def test_export_nodes_are_declared_for_the_cli():
    reg = default_registry()
    for type_id in CASES:
        cls = reg.get(type_id)
        assert cls.is_export and not cls.cacheable
        assert [o.name for o in cls.outputs] == ["path"]
        assert cls.param("path").kind == "path"
    assert set(export.__all__) >= {"ExportMesh", "ExportRhino", "ExportArray", "ExportTable", "ExportImage"}


def test_check_suffix_is_case_insensitive_and_names_the_value():
    assert export.check_suffix("ROOF.OBJ", (".obj",), "export.mesh") == ".obj"
    with pytest.raises(ParamError, match=r"param 'path': export.mesh writes \.obj; 'roof' has no extension"):
        export.check_suffix("roof", (".obj",), "export.mesh")


def test_rhino_rulings_are_named_by_patch_and_family(tmp_path):
    import rhino3dm

    ev, state = _export(tmp_path, "export.rhino", {"path": "r.3dm", "rulings": 1, "rulings_as": "lines"},
                        [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    f = _net(ev)
    _, objects = _read_3dm(tmp_path / "r.3dm")
    rulings = {name: g for name, layer, g in objects if layer.endswith("::rulings")}
    M, N = f.shape[:2]  # one line per patch, family and ruling
    assert len(rulings) == 2 * (M - 1) * (N - 1) and all(isinstance(g, rhino3dm.LineCurve) for g in rulings.values())
    assert set(rulings) == {f"ruling e{e} {i},{j} 0" for e in (1, 2) for i in range(M - 1) for j in range(N - 1)}
    # the single e2 ruling of P_ij runs from x(1/2, 0) to x(1/2, 1), the e1 ruling from x(0, 1/2) to x(1, 1/2)
    i, j = 3, 2
    e2, e1 = rulings[f"ruling e2 {i},{j} 0"], rulings[f"ruling e1 {i},{j} 0"]
    ends = lambda c: np.array([[c.PointAtStart.X, c.PointAtStart.Y, c.PointAtStart.Z],  # noqa: E731
                               [c.PointAtEnd.X, c.PointAtEnd.Y, c.PointAtEnd.Z]])
    assert np.allclose(ends(e2), [(f[i, j] + f[i + 1, j]) / 2, (f[i, j + 1] + f[i + 1, j + 1]) / 2], atol=1e-12)
    assert np.allclose(ends(e1), [(f[i, j] + f[i, j + 1]) / 2, (f[i + 1, j] + f[i + 1, j + 1]) / 2], atol=1e-12)


def test_image_refuses_a_field_of_the_wrong_shape(tmp_path):
    from nodes.types import Field

    f = np.zeros((3, 4, 3))
    f[..., 0], f[..., 1] = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    ctx = NodeContext("save", "export.image", out_dir=tmp_path)
    bad = Field(f, np.zeros((3, 4)), "face", "twist")
    with pytest.raises(NodeError, match=r"input 'field': face values of 'twist' must have shape \(2, 3\)"):
        export.ExportImage().compute(ctx, field=bad, path="f.png", width=32, height=32, view="top",
                                     background="white", samples=2)
    assert not list(tmp_path.iterdir())


def test_image_of_lines_alone(tmp_path):
    from PIL import Image

    g = _graph()
    g.add_node("surface.rulings", "lines", {"count": 2})
    g.link("surface.net", "lines.net")
    _, state = _export(tmp_path, "export.image", {"path": "lines.png", "width": 120, "height": 90,
                                                   "background": "white"}, [("lines.lines", "save.lines")], graph=g)
    assert state.status == "ok", state.messages
    img = np.asarray(Image.open(tmp_path / "lines.png").convert("RGB"), dtype=float)
    assert img.shape == (90, 120, 3)
    drawn = img.sum(axis=-1) < 600  # anything not white
    assert 0.01 < drawn.mean() < 0.6


def test_vtp_keeps_mesh_scalars(tmp_path):
    import pyvista as pv

    from nodes.types import Mesh

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], float)
    mesh = Mesh(v, np.array([[0, 1, 3], [0, 3, 2]]), None, scalars={"height": v[:, 2]})
    ctx = NodeContext("save", "export.mesh", out_dir=tmp_path)
    export.ExportMesh().compute(ctx, mesh=mesh, path="s.vtp")
    back = pv.read(tmp_path / "s.vtp")
    assert np.array_equal(np.asarray(back.point_data["height"]), v[:, 2])
    with pytest.raises(NodeError, match=r"input 'mesh': triangle 1 has vertex indices \[0, 3, 4\] outside 0..3"):
        export.ExportMesh().compute(ctx, mesh=Mesh(v, np.array([[0, 1, 3], [0, 3, 4]])), path="bad.vtp")


def test_image_at_the_largest_width_is_drawn(tmp_path):
    """8192 px wide: past the framebuffer size VTK's super-sampling can take, it used to come back blank."""
    from PIL import Image

    ev, state = _export(tmp_path, "export.image", {"path": "wide.png", "width": 8192, "height": 48,
                                                   "background": "white"}, [("surface.net", "save.net")])
    assert state.status == "ok", state.messages
    img = np.asarray(Image.open(tmp_path / "wide.png").convert("RGB"), dtype=float)
    assert img.shape == (48, 8192, 3)
    assert (img.sum(axis=-1) < 700).mean() > 0.001  # the surface is there, not just the white background


def test_a_blank_render_is_an_error_not_a_picture(tmp_path, monkeypatch):
    import nodes.render

    monkeypatch.setattr(nodes.render, "render_image", lambda **kw: np.full((kw["height"], kw["width"], 3), 255, np.uint8))
    _, state = _export(tmp_path, "export.image", {"path": "blank.png", "width": 64, "height": 48},
                       [("surface.net", "save.net")])
    assert state.status == "error" and "param" in state.messages[0] and "blank 64 x 48" in state.messages[0]
    assert not (tmp_path / "blank.png").exists()
