"""import.rhino and import.mesh: what they read, and the confinement of reading to the graph's folder."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from test_geometry_fit import make_roof

from graph_engine import Evaluator, Graph, cli, default_registry
from graph_engine.fileformat import save
from graph_engine.node import NodeContext, ParamError
from nodes.imports import ImportMesh, ImportRhino
from nodes.types import Mesh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1\nf 1 2 3 4\n"


def ctx(base_dir, allow_outside_in=False) -> NodeContext:
    return NodeContext("n", "import.mesh", base_dir=Path(base_dir), allow_outside_in=allow_outside_in)


def rhino(folder, path, layer="", name="", tolerance=0.01, samples=8):
    return ImportRhino().compute(ctx(folder), path=path, layer=layer, name=name, tolerance=tolerance, samples=samples)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_reading_is_confined_to_the_graph_folder(tmp_path):
    (tmp_path / "a.obj").write_text(QUAD)
    (tmp_path / "empty.obj").write_text("")
    (tmp_path / "folder.obj").mkdir()
    outside = tmp_path.parent / f"{tmp_path.name}_outside.obj"
    outside.write_text(QUAD)
    (tmp_path / "link.obj").symlink_to(outside)
    assert ImportMesh().compute(ctx(tmp_path), path="a.obj")["mesh"].vertices.shape == (4, 3)
    for value, needle in [("../x.obj", "outside the graph's folder"), (str(outside), "outside the graph's folder"),
                          ("link.obj", "outside the graph's folder"), ("missing.obj", "no file 'missing.obj'"),
                          ("folder.obj", "is a folder"), ("empty.obj", "'empty.obj' is empty"),
                          ("a\x00.obj", "NUL character")]:
        with pytest.raises(ParamError, match=needle) as info:
            ImportMesh().compute(ctx(tmp_path), path=value)
        assert "param 'path'" in str(info.value)
    with pytest.raises(ParamError, match="over the limit"):
        ctx(tmp_path).input_path("a.obj", max_bytes=3)
    if os.path.exists("/dev/null"):
        with pytest.raises(ParamError, match="is a device, not a file"):
            ctx(tmp_path, allow_outside_in=True).input_path("/dev/null")
    # allowed outside: absolute paths and links out are read
    out = ImportMesh().compute(ctx(tmp_path, allow_outside_in=True), path=str(outside))["mesh"]
    assert out.vertices.shape == (4, 3)
    assert ImportMesh().compute(ctx(tmp_path, allow_outside_in=True), path="link.obj")["mesh"] is not None
    # no file chosen yet: a warning, no error (as the palette expects)
    c = ctx(tmp_path)
    assert ImportMesh().compute(c, path="")["mesh"] is None and "no file chosen" in c.warnings[0]


def test_import_rhino_reads_the_roof():
    out = rhino(EXAMPLES, "data/roof.3dm", tolerance=0.001, samples=21)
    mesh = out["mesh"]
    assert isinstance(mesh, Mesh) and mesh.role == "target"
    assert mesh.vertices.shape == (441, 3) and len(mesh.triangles) == 2 * 20 * 20
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert np.allclose(lo[:2], [-12, -9]) and np.allclose(hi[:2], [12, 9])
    # the surface sampled on its domain is the roof as designed (the NURBS holds it exactly)
    assert np.abs(mesh.vertices - make_roof.roof_points(21, 21).reshape(-1, 3)).max() < 1e-9
    assert len(out["curves"]) == 4 and out["count"] == 5  # the surface and its four edges
    for c in out["curves"]:  # chords within the tolerance of the (cubic) edge curves
        assert c.shape[1] == 3 and len(c) >= 9
    only = rhino(EXAMPLES, "data/roof.3dm", layer="edg*")
    assert only["mesh"] is None and len(only["curves"]) == 4
    assert len(rhino(EXAMPLES, "data/roof.3dm", name="edge x=*")["curves"]) == 2


def test_import_rhino_bad_files(tmp_path):
    (tmp_path / "bad.3dm").write_bytes(b"not a rhino file at all")
    with pytest.raises(Exception, match="param 'path': 'bad.3dm' is not a readable .3dm file"):
        rhino(tmp_path, "bad.3dm")
    with pytest.raises(ParamError, match="reads .3dm"):
        rhino(tmp_path, "roof.obj")
    with pytest.raises(Exception, match="no meshes, surfaces, curves or points on layer 'nothing'"):
        rhino(EXAMPLES, "data/roof.3dm", layer="nothing")


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_import_mesh_reads_obj_and_refuses_corrupt(tmp_path):
    (tmp_path / "quad.obj").write_text(QUAD)
    mesh = ImportMesh().compute(ctx(tmp_path), path="quad.obj")["mesh"]
    assert mesh.role == "target" and mesh.triangles.shape == (2, 3) and mesh.vertices.shape == (4, 3)
    (tmp_path / "junk.stl").write_bytes(b"\x00" * 10)
    with pytest.raises(Exception, match="param 'path'"):
        ImportMesh().compute(ctx(tmp_path), path="junk.stl")
    with pytest.raises(ParamError, match="import.mesh reads"):
        ImportMesh().compute(ctx(tmp_path), path="quad.dxf")


def test_import_nodes_in_a_graph_resolve_relative_to_the_graph_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "quad.obj").write_text(QUAD)
    g = Graph(default_registry(), base_dir=tmp_path)
    g.add_node("import.mesh", "m", params={"path": "sub/quad.obj"})
    ev = Evaluator(g)
    states = ev.evaluate()
    assert states["m"].status == "ok", states["m"]
    g.set_param("m", "path", "../x.obj")
    states = ev.evaluate()
    assert states["m"].status == "error" and "outside the graph's folder" in " ".join(states["m"].messages)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_cli_reads_outside_the_graph_folder_only_with_allow_outside(tmp_path, capsys):
    (tmp_path / "x.obj").write_text(QUAD)
    (tmp_path / "graphs").mkdir()
    g = Graph(default_registry(), base_dir=tmp_path / "graphs")
    g.add_node("import.mesh", "m", params={"path": "../x.obj"})
    g.set_output("mesh", "m.mesh")
    path = save(g, tmp_path / "graphs" / "g.json")
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and report["nodes"]["m"]["state"] == "error"
    assert "outside the graph's folder" in report["nodes"]["m"]["messages"][0]
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--json", "--allow-outside"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["nodes"]["m"]["state"] == "ok", report["nodes"]["m"]
