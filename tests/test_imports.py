"""import.rhino and import.mesh: what they read, and the confinement of reading to the graph's folder."""
from __future__ import annotations

import os
import types
from pathlib import Path

import numpy as np
import pytest

from graph_engine import Evaluator, Graph, default_registry
from graph_engine.node import ParamError
from nodes.imports import ImportMesh, ImportRhino, input_path
from nodes.types import Mesh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class Ctx(types.SimpleNamespace):
    """The parts of a NodeContext the import nodes use."""

    def __init__(self, base_dir, allow_outside_in=False):
        super().__init__(base_dir=Path(base_dir), allow_outside_in=allow_outside_in, max_points=10**8,
                         warnings=[], cache=None, node_id="n")

    def warn(self, m):
        self.warnings.append(m)

    def check_cancelled(self):
        pass

    def check_size(self, n, what=""):
        pass


def test_input_path_confines_reading(tmp_path):
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    (tmp_path / "empty.obj").write_text("")
    (tmp_path / "folder.obj").mkdir()
    outside = tmp_path.parent / f"{tmp_path.name}_outside.obj"
    outside.write_text("v 0 0 0\n")
    (tmp_path / "link.obj").symlink_to(outside)
    ctx = Ctx(tmp_path)
    assert input_path(ctx, "a.obj") == (tmp_path / "a.obj").resolve()
    for value, needle in [("../x.obj", "outside the graph's folder"), (str(outside), "outside the graph's folder"),
                          ("link.obj", "outside the graph's folder"), ("missing.obj", "no file 'missing.obj'"),
                          ("folder.obj", "is a folder"), ("empty.obj", "is empty"), ("", "needs a file name")]:
        with pytest.raises(ParamError, match=needle) as info:
            input_path(ctx, value)
        assert "param 'path'" in str(info.value)
    with pytest.raises(ParamError, match="over the import limit"):
        input_path(ctx, "a.obj", max_bytes=3)
    if os.path.exists("/dev/null"):
        with pytest.raises(ParamError, match="not a regular file"):
            input_path(Ctx(tmp_path, allow_outside_in=True), "/dev/null")
    # allowed outside: absolute paths and links out are read
    assert input_path(Ctx(tmp_path, allow_outside_in=True), str(outside)) == outside.resolve()


def test_import_rhino_reads_the_roof():
    out = ImportRhino().compute(Ctx(EXAMPLES), path="data/roof.3dm", layer="", name="", tolerance=0.001, samples=20)
    mesh = out["mesh"]
    assert isinstance(mesh, Mesh) and mesh.role == "target"
    assert mesh.vertices.shape == (400, 3) and len(mesh.triangles) == 2 * 19 * 19
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert np.allclose(lo[:2], [-12, -9]) and np.allclose(hi[:2], [12, 9])
    assert len(out["curves"]) == 4 and out["count"] == 5  # the surface and its four edges
    for c in out["curves"]:  # chords within the tolerance of the (cubic) edge curves
        assert c.shape[1] == 3 and len(c) >= 9
    only = ImportRhino().compute(Ctx(EXAMPLES), path="data/roof.3dm", layer="edg*", name="", tolerance=0.01,
                                 samples=8)
    assert only["mesh"] is None and len(only["curves"]) == 4
    named = ImportRhino().compute(Ctx(EXAMPLES), path="data/roof.3dm", layer="", name="edge x=*", tolerance=0.01,
                                  samples=8)
    assert len(named["curves"]) == 2


def test_import_rhino_bad_files(tmp_path):
    (tmp_path / "bad.3dm").write_bytes(b"not a rhino file at all")
    with pytest.raises(Exception, match="param 'path': 'bad.3dm' is not a readable .3dm file"):
        ImportRhino().compute(Ctx(tmp_path), path="bad.3dm", layer="", name="", tolerance=0.01, samples=8)
    with pytest.raises(ParamError, match="reads .3dm"):
        ImportRhino().compute(Ctx(tmp_path), path="roof.obj", layer="", name="", tolerance=0.01, samples=8)
    with pytest.raises(Exception, match="no meshes, surfaces, curves or points on layer 'nothing'"):
        ImportRhino().compute(Ctx(EXAMPLES), path="data/roof.3dm", layer="nothing", name="", tolerance=0.01,
                              samples=8)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_import_mesh_reads_obj_and_refuses_corrupt(tmp_path):
    (tmp_path / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1\nf 1 2 3 4\n")
    mesh = ImportMesh().compute(Ctx(tmp_path), path="quad.obj")["mesh"]
    assert mesh.role == "target" and mesh.triangles.shape == (2, 3) and mesh.vertices.shape == (4, 3)
    (tmp_path / "junk.stl").write_bytes(b"\x00" * 10)
    with pytest.raises(Exception, match="param 'path'"):
        ImportMesh().compute(Ctx(tmp_path), path="junk.stl")
    with pytest.raises(ParamError, match="import.mesh reads"):
        ImportMesh().compute(Ctx(tmp_path), path="quad.dxf")


def test_import_nodes_in_a_graph_resolve_relative_to_the_graph_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1\nf 1 2 3 4\n")
    g = Graph(default_registry(), base_dir=tmp_path)
    g.add_node("import.mesh", "m", params={"path": "sub/quad.obj"})
    ev = Evaluator(g)
    states = ev.evaluate()
    assert states["m"].status == "ok", states["m"]
    g.set_param("m", "path", "../x.obj")
    states = ev.evaluate()
    assert states["m"].status == "error" and "outside the graph's folder" in " ".join(states["m"].messages)
