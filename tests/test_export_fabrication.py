"""What a fabricator gets: one unit system per export, ids shared by the schedule and the model, orientation, exactness.

Files are read back with independent readers (rhino3dm, csv, json, the OBJ text by hand).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from graph_engine import Graph, default_registry
from graph_engine.evaluate import Evaluator
from graph_engine.node import NodeContext, NodeError
from nodes import export
from nodes.types import Mesh, Table

rhino3dm = pytest.importorskip("rhino3dm")

M, N = 7, 6
TITLE = "Fabrication test"


def _graph() -> Graph:
    g = Graph(default_registry(), meta={"title": TITLE})
    g.add_node("net.thomsen", "normals", {"u_count": M, "v_count": N, "alpha": 0.6})
    g.add_node("transform.lelievre", "surface")
    g.link("normals.net", "surface.normals")
    g.add_node("analyze.panels", "panels")
    g.link("surface.net", "panels.net")
    return g


def _run(g: Graph, out: Path):
    ev = Evaluator(g, out_dir=out)
    states = ev.evaluate(run_exports=True)
    bad = {k: s.messages for k, s in states.items() if s.status == "error"}
    assert not bad, bad
    return ev, states


def _obj(path: Path):
    """(vertices, faces, normals) of an OBJ written by export.mesh, parsed by hand."""
    v, vn, faces = [], [], []
    for line in path.read_text().splitlines():
        head, *rest = line.split()
        if head == "v":
            v.append([float(x) for x in rest])
        elif head == "vn":
            vn.append([float(x) for x in rest])
        elif head == "f":
            faces.append([int(c.split("//")[0]) - 1 for c in rest])
    return np.array(v), np.array(faces), np.array(vn)


def test_schedule_and_model_share_ids_and_units(tmp_path):
    """export.table and export.rhino with units=millimeters: the same ids, the same numbers, in mm."""
    g = _graph()
    g.add_node("export.table", "csv", {"path": "panels.csv", "units": "millimeters"})
    g.add_node("export.table", "json", {"path": "panels.json", "units": "millimeters"})
    g.add_node("export.rhino", "rhino", {"path": "panels.3dm", "units": "millimeters", "rulings": 0})
    for node in ("csv", "json"):
        g.link("panels.table", f"{node}.table")
    g.link("surface.net", "rhino.net")
    ev, _ = _run(g, tmp_path)
    table = ev.value("panels", "table")
    with open(tmp_path / "panels.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    head = list(rows[0])
    assert head[:5] == ["id", "i", "j", "c00_x_mm", "c00_y_mm"] and head[-6:] == [
        "axis_z", "twist", "area_mm2", "ruling_angle_deg", "warp", "family"]
    model = rhino3dm.File3dm.Read(str(tmp_path / "panels.3dm"))
    patches = [o for o in model.Objects if isinstance(o.Geometry, rhino3dm.NurbsSurface)]
    assert [o.Attributes.Name for o in patches] == [r["id"] for r in rows]  # ids are the object names, in order
    for row, o in zip(rows, patches):
        text = dict(o.Attributes.GetUserStrings())
        assert text["id"] == row["id"] and (text["i"], text["j"]) == (row["i"], row["j"])
        for key, column in (("area", "area_mm2"), ("twist", "twist"), ("warp", "warp"),
                            ("ruling_angle", "ruling_angle_deg")):
            assert float(text[key]) == float(row[column]), key  # the same number, to the last bit
        assert text["units"] == "mm, area mm2, ruling_angle deg"
        p = o.Geometry.PointAt(0.0, 0.0)  # corner f_ij of the patch, whichever way it faces
        assert [p.X, p.Y, p.Z] == pytest.approx([float(row[f"c00_{c}_mm"]) for c in "xyz"], rel=1e-15, abs=1e-9)
    k = 7
    assert float(rows[k]["area_mm2"]) == table.columns["area"][k] * 1e6
    assert float(rows[k]["c11_z_mm"]) == table.columns["c11_z"][k] * 1000.0
    assert float(rows[k]["ruling_angle_deg"]) == table.columns["ruling_angle_deg"][k]  # angles are not scaled
    doc = json.loads((tmp_path / "panels.json").read_text())
    assert doc["units"] == "millimeters" and doc["columns"][:4] == ["id", "i", "j", "c00_x_mm"]
    assert [r[0] for r in doc["rows"]] == [r["id"] for r in rows]
    assert [r[doc["columns"].index("area_mm2")] for r in doc["rows"]] == [float(r["area_mm2"]) for r in rows]


def test_table_units_are_checked(tmp_path):
    ctx = NodeContext("save", "export.table", out_dir=tmp_path)
    with pytest.raises(NodeError, match=r"input 'table': column 'a' has unknown unit 'furlong'"):
        export.ExportTable().compute(ctx, table=Table({"a": [1.0]}, "", {"a": "furlong"}), path="a.csv")
    with pytest.raises(NodeError, match=r"a unit 'm' for column 'b', which the table does not have"):
        export.ExportTable().compute(ctx, table=Table({"a": [1.0]}, "", {"b": "m"}), path="a.csv")
    export.ExportTable().compute(ctx, table=Table({"n": np.array([2]), "k": [0.5]}, "", {"n": "m", "k": "1/m"}),
                                 path="f.csv", units="feet")
    assert (tmp_path / "f.csv").read_text().splitlines() == ["n_ft,k_per_ft", f"{2 / 0.3048!r},{0.5 * 0.3048!r}"]
    assert not (tmp_path / "a.csv").exists()


@pytest.mark.parametrize("normals", ["up", "down", "as built"])
@pytest.mark.parametrize("source", ["mesh", "net"])
def test_mesh_exports_face_the_way_asked(tmp_path, normals, source):
    g = _graph()
    g.add_node("surface.bilinear", "mesh", {"samples": 2})
    g.link("surface.net", "mesh.net")
    g.add_node("export.mesh", "save", {"path": "roof.obj", "normals": normals})
    g.link(f"{'mesh.mesh' if source == 'mesh' else 'surface.net'}", f"save.{source}")
    ev, _ = _run(g, tmp_path)
    v, faces, vn = _obj(tmp_path / "roof.obj")
    if source == "mesh":
        mesh = ev.value("mesh", "mesh")
        built_faces, built_normals = mesh.triangles, mesh.normals
    else:
        f = ev.value("surface", "net").points
        built_faces = export._quads(f.shape[:2])
        built_normals = export.net_vertex_normals(f).reshape(-1, 3)
    tris = faces if faces.shape[1] == 3 else np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
    upness = export.mesh_upness(v, tris)  # of the faces as written (a quad's two triangles: its vector area)
    turned = normals == "up"  # this net faces down as built
    assert np.array_equal(faces, built_faces[:, [0, *range(faces.shape[1] - 1, 0, -1)]] if turned else built_faces)
    assert np.array_equal(vn, -built_normals if turned else built_normals)
    assert (upness > 0) == turned
    # the normals agree with the faces' winding, either way
    tri = v[faces[:, :3]]
    winding = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", winding, vn[faces[:, 0]]) > 0).all()


def test_stl_warns_when_float32_moves_the_points(tmp_path):
    i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    f = np.stack([i, j, 0.1 * i * j], axis=-1)
    ctx = NodeContext("save", "export.mesh", out_dir=tmp_path)
    export.ExportMesh().compute(ctx, net=f, path="near.stl")
    assert ctx.warnings == []
    far = f + [512000.3, 5400000.1, 0.0]  # survey coordinates: float32 rounds them by centimetres
    export.ExportMesh().compute(ctx, net=far, path="far.stl")
    (msg,) = ctx.warnings
    assert "float32" in msg and "param 'path'" in msg and ".obj" in msg
    loss = float(np.abs(far.astype(np.float32).astype(np.float64) - far).max())
    assert f"{loss:.3g}" in msg and loss > 1e-6 * np.linalg.norm(np.ptp(far.reshape(-1, 3), axis=0))
    for name in ("near.ply", "far.ply", "far.obj"):  # exact formats never warn
        ctx.warnings.clear()
        export.ExportMesh().compute(ctx, net=far if name.startswith("far") else f, path=name)
        assert ctx.warnings == []


def test_a_target_mesh_goes_to_its_own_layer(tmp_path):
    g = _graph()
    g.add_node("surface.bilinear", "mesh", {"samples": 3})
    g.link("surface.net", "mesh.net")
    g.add_node("export.rhino", "rhino", {"path": "fit.3dm", "units": "centimeters", "rulings": 1})
    g.link("surface.net", "rhino.net")
    g.link("mesh.mesh", "rhino.target")
    ev, _ = _run(g, tmp_path)
    model = rhino3dm.File3dm.Read(str(tmp_path / "fit.3dm"))
    layers = [layer.FullPath for layer in model.Layers]
    assert layers == [TITLE] + [f"{TITLE}::{s}" for s in ("patches", "net", "rulings", "target")]
    (target,) = [o for o in model.Objects if layers[o.Attributes.LayerIndex].endswith("::target")]
    mesh = ev.value("mesh", "mesh")
    assert target.Attributes.Name == "target" and isinstance(target.Geometry, rhino3dm.Mesh)
    got = np.array([[p.X, p.Y, p.Z] for p in target.Geometry.Vertices.ToPoint3dArray()])
    assert np.array_equal(got, mesh.vertices * 100.0)  # double precision, in the model's units
    assert len(target.Geometry.Faces) == len(mesh.triangles)
    ctx = NodeContext("rhino", "export.rhino", out_dir=tmp_path)
    with pytest.raises(NodeError, match="input 'mesh'"):
        export.ExportRhino().compute(ctx, net=ev.value("surface", "net"), target=Mesh(np.zeros((3, 3)),
                                     np.array([[0, 1, 5]])), path="bad.3dm", units="meters", rulings=0)
    assert not (tmp_path / "bad.3dm").exists()


def test_joined_mesh_model_faces_up_and_says_its_units(tmp_path):
    g = _graph()
    g.add_node("export.rhino", "rhino", {"path": "mesh.3dm", "panels": "mesh", "units": "feet", "rulings": 0})
    g.link("surface.net", "rhino.net")
    ev, _ = _run(g, tmp_path)
    model = rhino3dm.File3dm.Read(str(tmp_path / "mesh.3dm"))
    (panels,) = [o for o in model.Objects if isinstance(o.Geometry, rhino3dm.Mesh)]
    assert panels.Attributes.GetUserString("units") == "ft, area ft2, ruling_angle deg"
    mesh = panels.Geometry
    v = np.array([[p.X, p.Y, p.Z] for p in mesh.Vertices.ToPoint3dArray()])
    quads = np.array([list(mesh.Faces[k]) for k in range(len(mesh.Faces))])
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    assert export.mesh_upness(v, tris) > 0
    assert np.allclose(v, ev.value("surface", "net").points.reshape(-1, 3) / 0.3048, rtol=1e-15)
