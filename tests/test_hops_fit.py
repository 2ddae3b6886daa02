"""``construct.fit`` served through Hops: its target comes in as a Rhino mesh, surface, brep or points.

``fit_target.json`` exposes the fit node's input port ``target`` as a graph input;
``fit_target_mm.json`` is the request Hops sends for a millimetre model with a mesh
(rhino3dm ``Encode()``) connected to it (``make_fit_target.py`` writes it). The
answer is compared with ``hyparflow run`` of a graph that reads the same mesh from
a .3dm (import.rhino) into the same file included as a subgraph.
"""
from __future__ import annotations

import http.client
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

rhino3dm = pytest.importorskip("rhino3dm")

from test_hops import outputs, patches_of, scalar, surfaces  # noqa: E402

from graph_engine import cli  # noqa: E402
from graph_engine.hops import HopsApp, HopsServer, Item, Wire, find_graphs  # noqa: E402
from graph_engine.sweep import configured_registry  # noqa: E402
from nodes import hops as codecs  # noqa: E402
from nodes import rhino_geometry as rg  # noqa: E402
from nodes.types import Mesh  # noqa: E402

FIX = Path(__file__).resolve().parent / "fixtures" / "hops"
GRAPH = FIX / "fit_target.json"
_spec = importlib.util.spec_from_file_location("make_fit_target", FIX / "make_fit_target.py")
make = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make)  # type: ignore[union-attr]


@pytest.fixture(scope="module")
def app():
    reg = configured_registry()
    return HopsApp(find_graphs([GRAPH], registry=reg), registry=reg)


def solve(app, req) -> dict:
    body = req if isinstance(req, bytes) else json.dumps(req).encode()
    status, answer, _ = app.solve(body)
    assert status == 200
    return json.loads(answer)


def mesh_request(items, tolerance=0.01, units="Millimeters") -> dict:
    req = make.request()
    req["absolutetolerance"], req["modelunits"] = tolerance, units
    req["values"] = [{"ParamName": "target", "InnerTree": {"{0}": items}}]
    return req


def item(obj) -> dict:
    return {"type": f"Rhino.Geometry.{type(obj).__name__}", "data": json.dumps(obj.Encode())}


def run_with_the_same_target(tmp_path, capsys) -> tuple[dict, np.ndarray]:
    """``hyparflow run``: import.rhino reads the target (in metres) from a .3dm into fit_target.json as a subgraph."""
    V, Q = make.target_arrays()
    model = rhino3dm.File3dm()
    model.Objects.AddMesh(make.rhino_mesh(V, Q))
    model.Write(str(tmp_path / "target.3dm"), 7)
    shutil.copy(GRAPH, tmp_path / "fit_target.json")
    doc = {
        "format": "hyparflow-graph", "version": 2,
        "nodes": [
            {"id": "roof", "type": "import.rhino", "type_version": 1, "params": {"path": "target.3dm"}},
            {"id": "fit", "type": "graph.subgraph", "type_version": 1, "params": {"path": "fit_target.json"}},
            {"id": "save", "type": "export.array", "type_version": 1, "params": {"path": "net.npz"}},
        ],
        "links": [{"from": "roof.mesh", "to": "fit.target"}, {"from": "fit.net", "to": "save.net"}],
        "outputs": {"rms": "fit.rms", "max": "fit.max", "iterations": "fit.iterations"},
    }
    (tmp_path / "run.json").write_text(json.dumps(doc))
    code = cli.main(["run", str(tmp_path / "run.json"), "--out", str(tmp_path / "out"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    with np.load(tmp_path / "out" / "net.npz") as z:
        return report["outputs"], z["points"]


def test_the_fixture_carries_the_target_mesh():
    V, Q = make.target_arrays()
    req = json.loads((FIX / "fit_target_mm.json").read_text())
    (tree,) = req["values"]
    (item,) = tree["InnerTree"]["{0}"]
    m = rhino3dm.CommonObject.Decode(json.loads(item["data"]))  # what make_fit_target.py encoded
    assert (req["modelunits"], tree["ParamName"], item["type"]) == ("Millimeters", "target", "Rhino.Geometry.Mesh")
    np.testing.assert_array_equal([[p.X, p.Y, p.Z] for p in m.Vertices.ToPoint3dArray()], V * 1000.0)
    assert [tuple(m.Faces[k]) for k in range(len(m.Faces))] == [tuple(q) for q in Q.tolist()]
    np.testing.assert_array_equal((V * 1024) % 1, 0)  # dyadic: metres -> millimetres -> metres is exact
    np.testing.assert_array_equal(V * 1000 / 1000, V)


def test_metadata_offers_the_target_port_as_geometry(app):
    meta = json.loads(app.get("/fit_target")[1])
    assert meta["InputNames"] == ["fairness", "target"] and meta["Warnings"] == []
    target = meta["Inputs"][1]
    assert (target["ParamType"], target["AtLeast"], target["AtMost"], target["Default"]) == \
        ("Geometry", 1, 2**31 - 1, None)
    assert "model's absolute tolerance" in target["Description"]
    assert {o["Name"]: o["ParamType"] for o in meta["Outputs"]} == {
        "hypar_rms": "Number", "iterations": "Integer", "max": "Number", "net": "Surface", "rms": "Number"}


def test_a_mesh_from_a_millimetre_model_is_fitted_as_run_fits_it(tmp_path, capsys):
    reg = configured_registry()
    server = HopsServer(HopsApp(find_graphs([GRAPH], registry=reg), registry=reg), "127.0.0.1", 0).start()
    try:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
        conn.request("POST", "/solve", (FIX / "fit_target_mm.json").read_bytes(), {"Content-Type": "application/json"})
        resp = conn.getresponse()
        status, answer = resp.status, json.loads(resp.read())
        conn.close()
        ep = server.app.endpoints["fit_target"]
        computed = ep.evaluator.compute_count
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
        conn.request("POST", "/solve", (FIX / "fit_target_mm.json").read_bytes(), {"Content-Type": "application/json"})
        again = json.loads(conn.getresponse().read())
        conn.close()
        assert ep.evaluator.compute_count == computed and again == answer  # the same mesh again: from the cache
    finally:
        server.close()
    assert status == 200 and answer["errors"] == [] and answer["warnings"] == []
    ran, f = run_with_the_same_target(tmp_path, capsys)
    out = outputs(answer)
    assert f.shape == (5, 5, 3) and list(out["net"]) == [f"{{0;{i}}}" for i in range(4)]
    np.testing.assert_allclose(surfaces(out["net"]), patches_of(f) * 1000.0, rtol=1e-15, atol=1e-12)
    assert scalar(out["rms"]) == pytest.approx(ran["rms"] * 1000.0, rel=1e-15)  # a length: in millimetres
    assert scalar(out["max"]) == pytest.approx(ran["max"] * 1000.0, rel=1e-15)
    assert scalar(out["iterations"]) == ran["iterations"]
    assert 0 < ran["rms"] < scalar(out["hypar_rms"]) / 1000.0  # smooth panels beat the best single hypar


def test_surfaces_and_breps_are_sampled_within_the_tolerance():
    """A sphere patch as a NURBS surface: the grid's cells lie within the tolerance, a finer one takes more."""
    srf = rhino3dm.NurbsSurface.CreateFromSphere(rhino3dm.Sphere(rhino3dm.Point3d(0, 0, 0), 2000.0))
    V, T = rg.sample_surface_within(srf, 4.0, 10**6)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 2000.0, rtol=1e-9)  # every vertex on the sphere
    V2, _ = rg.sample_surface_within(srf, 40.0, 10**6)
    assert len(V2) < len(V) / 2  # a coarser tolerance, a coarser grid
    with pytest.raises(ValueError, match="tolerance 0.001 takes more than 1,000 points"):
        rg.sample_surface_within(srf, 0.001, 1000)
    brep = rhino3dm.Brep.CreateFromSurface(srf)
    wire = Wire("Millimeters", 1000.0, 4.0)
    mesh = codecs.decode_mesh([Item("Rhino.Geometry.Brep", brep.Encode())], wire, 1)
    assert isinstance(mesh, Mesh) and mesh.role == "target" and len(mesh.vertices) == len(V)
    np.testing.assert_allclose(mesh.vertices, V / 1000.0, rtol=1e-15)  # metres in the graph
    # the chords of a great circle of radius 2 m within 4 mm: 2 m (1 - cos(h / 2)) <= 4 mm
    ring = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-12]
    ang = np.sort(np.arctan2(ring[:, 1], ring[:, 0]))
    steps = np.diff(np.unique(np.round(ang, 12)))
    assert 2.0 * (1 - np.cos(steps.max() / 2)) <= 4e-3 * 1.0001


def test_a_fit_to_a_surface_to_points_and_the_refusals(app):
    # a bent NURBS surface: 4 x 4 control points in millimetres (not a fixed grid's worth: sampled to 1 mm)
    srf = rhino3dm.NurbsSurface.Create(3, False, 4, 4, 4, 4)  # bicubic, one span
    for a in range(4):
        for b in range(4):
            srf.Points[a, b] = rhino3dm.Point4d(2000.0 * a, 1500.0 * b, 600.0 * ((a - 1.5) * (b - 1.5)) / 2.25
                                                + 300.0 * (a in (1, 2)), 1.0)
    for knots in (srf.KnotsU, srf.KnotsV):
        for k, t in enumerate((0, 0, 0, 1, 1, 1)):
            knots[k] = float(t)
    assert srf.IsValid
    ans = solve(app, mesh_request([item(srf)], tolerance=1.0))
    assert ans["errors"] == [], ans["errors"]
    rms = scalar(outputs(ans)["rms"])
    assert 0 < rms < scalar(outputs(ans)["hypar_rms"]) < 1000.0  # millimetres, on a 6 m x 4.5 m surface
    # the same surface as a brep: the same target
    brep = rhino3dm.Brep.CreateFromSurface(srf)
    assert scalar(outputs(solve(app, mesh_request([item(brep)], tolerance=1.0)))["rms"]) == rms
    # points: a point cloud target
    V, _ = make.target_arrays()
    pts = [{"type": "Rhino.Geometry.Point3d", "data": json.dumps({"X": x, "Y": y, "Z": z})}
           for x, y, z in (V * 1000.0).tolist()]
    ans = solve(app, mesh_request(pts))
    assert ans["errors"] == [] and scalar(outputs(ans)["rms"]) > 0
    # a mix of kinds, a curve where a target is wanted, nothing connected
    ans = solve(app, mesh_request([item(srf), pts[0]]))
    assert ans["errors"] == ["input 'target': items of two kinds: item 0 is one of meshes, surfaces or breps, "
                             "item 1 one of points; send one kind"]
    line = {"type": "Rhino.Geometry.Line", "data": json.dumps({"From": {"X": 0, "Y": 0, "Z": 0},
                                                               "To": {"X": 1, "Y": 0, "Z": 0}})}
    ans = solve(app, mesh_request([line]))
    assert len(ans["errors"]) == 1 and ans["errors"][0].startswith("node 'fit' (construct.fit): input 'target'")
    ans = solve(app, mesh_request([]))
    assert ans["errors"] == ["node 'fit' (construct.fit): input 'target' is not connected and graph input "
                             "'target' gives it no value"]


def test_max_points_applies_to_meshes_and_surfaces_coming_in():
    reg = configured_registry()
    app = HopsApp(find_graphs([GRAPH], registry=reg), registry=reg, max_points=50)
    ans = solve(app, (FIX / "fit_target_mm.json").read_bytes())
    assert ans["errors"] == ["input 'target': the meshes would have 81 points, over the budget of 50 "
                             "(the server's --max-points)"]
    srf = rhino3dm.NurbsSurface.CreateFromSphere(rhino3dm.Sphere(rhino3dm.Point3d(0, 0, 0), 2000.0))
    (msg,) = solve(app, mesh_request([item(srf)], tolerance=0.01))["errors"]
    assert msg.startswith("input 'target': item 0 (NurbsSurface): sampling the surface to the tolerance 0.01 "
                          "takes more than 50 points")


def test_a_subgraph_output_keeps_its_unit_on_the_wire(tmp_path):
    """thomsen.json included as a subgraph: its total_area reaches a millimetre model in mm², as served alone."""
    root = FIX.parents[2]
    shutil.copy(root / "examples" / "thomsen.json", tmp_path / "thomsen.json")
    doc = {"format": "hyparflow-graph", "version": 2,
           "nodes": [{"id": "t", "type": "graph.subgraph", "type_version": 1, "params": {"path": "thomsen.json"}}],
           "inputs": {n: f"t.{n}" for n in ("alpha", "u_count", "v_count")},
           "outputs": {"total_area": "t.total_area", "c1_angle": "t.c1_angle"}}
    (tmp_path / "wrapped.json").write_text(json.dumps(doc))
    reg = configured_registry()
    app = HopsApp(find_graphs([tmp_path / "thomsen.json", tmp_path / "wrapped.json"], registry=reg), registry=reg)
    req = json.loads((FIX / "thomsen_mm.json").read_text())
    alone = outputs(solve(app, req))
    req["pointer"] = "wrapped"
    wrapped = outputs(solve(app, req))
    assert scalar(wrapped["total_area"]) == scalar(alone["total_area"]) > 1e5  # mm², not m²
    assert scalar(wrapped["c1_angle"]) == scalar(alone["c1_angle"])
