"""The Hops wire without a server: units, data trees, requests, the codecs and curve sampling."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rhino3dm = pytest.importorskip("rhino3dm")

from graph_engine import Graph, Out, default_registry  # noqa: E402
from graph_engine.fileformat import save  # noqa: E402
from graph_engine.hops import (  # noqa: E402
    Codec,
    EncodeError,
    HopsApp,
    InputError,
    Item,
    RequestError,
    Wire,
    codec_for,
    parse_path,
    parse_request,
    path_text,
    register_codec,
)
from nodes import hops as codecs  # noqa: E402
from nodes.geometry import AffineMinimalNet, lelievre, thomsen_type1  # noqa: E402
from nodes.types import Field, Glyphs, Lines, Mesh, Table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MM = Wire("Millimeters", 1000.0)
FEET = Wire("Feet", 1 / 0.3048)


def items(branches):
    return [[(t, json.loads(d)) for t, d in b] for b in branches]


# -- units --------------------------------------------------------------------------------------------------
def test_output_units_are_a_closed_vocabulary():
    assert Out("area", "float", unit="m^2").unit == "m^2"
    with pytest.raises(ValueError, match=r"output 'area': unknown unit 'mm2'; units: \['', 'm', 'm\^2'"):
        Out("area", "float", unit="mm2")


def test_wire_converts_each_power_of_length_exactly_for_metric_models():
    assert [MM.to_model(1.5), MM.to_model(2.0, 2), MM.to_model(0.5, -1), MM.to_model(3.0, -2)] == [1500.0, 2e6, 5e-4,
                                                                                                  3e-6]
    assert (MM.from_model(1500.0), MM.from_model(2e6, 2), MM.from_model(5e-4, -1)) == (1.5, 2.0, 0.5)
    assert MM.to_model(0.7, 0) == 0.7 and Wire().to_model(1.25, 3) == 1.25
    assert FEET.to_model(0.3048) == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_array_equal(MM.to_model(np.array([1.0, 2.5])), [1000.0, 2500.0])


def test_requests_name_rhino_unit_systems():
    def units(doc):
        w = parse_request(json.dumps({"pointer": "x", **doc}).encode()).wire
        return w.units, w.per_metre, w.tolerance

    assert units({"modelunits": "Millimeters", "absolutetolerance": 0.01}) == ("Millimeters", 1000.0, 0.01)
    assert units({"modelunits": "feet"})[1] == pytest.approx(3.280839895, rel=1e-9)
    assert units({}) == ("Millimeters", 1000.0, 0.001)  # Resthopper's Schema default; Rhino's default tolerance
    assert units({"modelunits": "None"})[1] == 1.0  # a model without units is taken as metres
    with pytest.raises(RequestError, match="is not a Rhino unit system"):
        units({"modelunits": "CustomUnits"})


def test_request_pointers_name_endpoints_never_paths():
    name = lambda p: parse_request(json.dumps({"pointer": p}).encode()).pointer  # noqa: E731
    assert name("thomsen") == name("/thomsen/") == name("http://127.0.0.1:5000/thomsen?x=1") == "thomsen"
    assert name("C:\\defs\\a.gh") == "C:\\defs\\a.gh"  # just a name that no endpoint has


def test_data_tree_paths():
    assert parse_path("{0}") == (0,) and parse_path("{0;12}") == (0, 12) and parse_path("{ 1; 2; }") == (1, 2)
    assert parse_path("0") == (0,)  # as ghhops-server writes them
    for bad in ("{a}", "{-1}", "{0.5}"):
        with pytest.raises(RequestError, match="is not a data-tree path"):
            parse_path(bad)
    assert path_text((0, 3)) == "{0;3}"


# -- the codec registry -------------------------------------------------------------------------------------
def test_codecs_are_found_by_type_and_parents():
    assert codec_for("affine_minimal_net") is codecs.CODECS["net"] is codec_for("translational_net")
    assert codec_for("int").param_type == "Integer" and codec_for("any") is None
    with pytest.raises(ValueError, match="already has a different Hops codec"):
        register_codec("mesh", Codec("Brep"))
    codecs.register_codecs()  # again: the same codecs, no error


# -- going out ------------------------------------------------------------------------------------------------
def test_a_net_goes_out_as_exact_bilinear_surfaces():
    f = np.asarray(lelievre(thomsen_type1(0.6, u_count=5, v_count=4)))
    branches = codecs.encode_net(f, Wire(), 1)
    assert [len(b) for b in branches] == [3, 3, 3, 3]
    for i, branch in enumerate(branches):
        for j, (t, data) in enumerate(branch):
            s = rhino3dm.CommonObject.Decode(json.loads(data))
            assert t == "Rhino.Geometry.NurbsSurface" and s.IsValid
            for a, b in ((0, 0), (1, 0), (0, 1), (1, 1)):
                p = s.Points.GetControlPoint(a, b)
                assert [p.X, p.Y, p.Z, p.W] == [*f[i + a, j + b], 1.0]  # bit for bit in metres
            q = s.PointAt(0.3, 0.8)
            want = 0.7 * 0.2 * f[i, j] + 0.3 * 0.2 * f[i + 1, j] + 0.7 * 0.8 * f[i, j + 1] + 0.3 * 0.8 * f[i + 1, j + 1]
            np.testing.assert_allclose([q.X, q.Y, q.Z], want, rtol=1e-13, atol=1e-14)
    feet = codecs.encode_net(AffineMinimalNet(f, thomsen_type1(0.6, u_count=5, v_count=4)), FEET, 1)
    p = rhino3dm.CommonObject.Decode(json.loads(feet[2][1][1])).Points.GetControlPoint(1, 1)
    np.testing.assert_allclose([p.X, p.Y, p.Z], f[3, 2] / 0.3048, rtol=1e-15)


def test_a_net_too_large_for_an_answer_is_refused_before_it_is_encoded():
    with pytest.raises(EncodeError, match=r"1,000,000 patch surfaces would take about 496 MiB, over the answer "
                                          r"limit of 256 MiB"):
        codecs.encode_net(np.zeros((1001, 1001, 3)), Wire(), 1)


def test_a_mesh_goes_out_with_double_precision_vertices_and_its_normals():
    V = np.array([[0.0, 0, 0], [1, 0, 0.1], [1, 1, 0.3], [0, 1, 0.2]]) + 1234.56789012345
    N = np.tile([0.0, 0.0, 1.0], (4, 1))
    ((t, data),), = codecs.encode_mesh(Mesh(V, np.array([[0, 1, 2], [0, 2, 3]]), N), MM, 1)
    m = rhino3dm.CommonObject.Decode(json.loads(data))
    assert t == "Rhino.Geometry.Mesh" and m.Faces.Count == 2 and m.Faces[1][:3] == (0, 2, 3)
    got = np.array([[p.X, p.Y, p.Z] for p in m.Vertices.ToPoint3dArray()])
    np.testing.assert_array_equal(got, V * 1000.0)
    assert [m.Normals[0].X, m.Normals[0].Y, m.Normals[0].Z] == [0.0, 0.0, 1.0]  # directions do not scale
    quads = codecs.encode_mesh(Mesh(V, np.array([[0, 1, 2, 3]])), Wire(), 1)
    assert rhino3dm.CommonObject.Decode(json.loads(quads[0][0][1])).Faces.QuadCount == 1
    with pytest.raises(EncodeError, match="do not index its 4 vertices"):
        codecs.encode_mesh(Mesh(V, np.array([[0, 1, 4]])), Wire(), 1)
    with pytest.raises(EncodeError, match="the mesh has non-finite coordinates"):
        codecs.encode_mesh(Mesh(V * np.nan, np.array([[0, 1, 2]])), Wire(), 1)


def test_lines_arrows_polylines_tables_and_fields():
    seg = np.array([[[0.0, 0, 0], [1, 2, 3]], [[1, 1, 1], [2, 2, 2.5]]])
    (lines,) = items(codecs.encode_lines(Lines(seg), MM, 1))
    assert lines[1] == ("Rhino.Geometry.Line", {"From": {"X": 1000.0, "Y": 1000.0, "Z": 1000.0},
                                                "To": {"X": 2000.0, "Y": 2000.0, "Z": 2500.0}})
    (arrows,) = items(codecs.encode_glyphs(Glyphs(seg[:, 0], seg[:, 1]), Wire(), 1))
    assert arrows[1][1]["To"] == {"X": 3.0, "Y": 3.0, "Z": 3.5}
    ((t, data),), = codecs.encode_polyline(seg[0], MM, 1)
    c = rhino3dm.CommonObject.Decode(json.loads(data))
    assert t == "Rhino.Geometry.PolylineCurve" and c.PointCount == 2 and c.Point(1).Z == 3000.0
    (rows,) = items(codecs.encode_table(Table({"i": np.array([0, 1]), "name": ["a", 'b, "c"'],
                                               "c": np.array([[0.5, 1.0], [2.0, 1e-20]])}), Wire(), 0))
    assert [d for _, d in rows] == ["i,name,c_0,c_1", "0,a,0.5,1.0", '1,"b, ""c""",2.0,1e-20']
    k = Field(np.zeros((3, 3, 3)), np.array([[1.0, 2.0], [3.0, 4.0]]), "face", "relative_curvature", "1/m^2")
    assert items(codecs.encode_field(k, MM, 0)) == [[("System.Double", 1e-6), ("System.Double", 2e-6)],
                                                    [("System.Double", 3e-6), ("System.Double", 4e-6)]]


def test_scalars_vectors_and_lists():
    wire = Wire()
    enc = lambda t, v, p=0, w=wire: items(codec_for(t).encode(v, w, p))  # noqa: E731
    assert enc("float", 2.5, 2, MM) == [[("System.Double", 2.5e6)]]
    assert enc("int", np.int64(7)) == [[("System.Int32", 7)]] and enc("bool", True) == [[("System.Boolean", True)]]
    assert enc("str", "a \"b\"\nc") == [[("System.String", "a \"b\"\nc")]]
    assert enc("vector", [1.0, 2.0, 3.0], 1, MM) == [[("Rhino.Geometry.Vector3d",
                                                       {"X": 1000.0, "Y": 2000.0, "Z": 3000.0})]]
    assert enc("list", [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]], 1, MM)[1][2] == ("System.Double", 5000.0)
    assert enc("list", [1, 2.5]) == [[("System.Double", 1.0), ("System.Double", 2.5)]]
    with pytest.raises(EncodeError, match="does not fit a Grasshopper Integer"):
        enc("int", 2**31)
    with pytest.raises(EncodeError, match="nan, not a number Grasshopper can take"):
        enc("float", float("nan"))
    with pytest.raises(EncodeError, match=r"item\[1\] is str"):
        enc("list", [1.0, "x"])


# -- coming in ------------------------------------------------------------------------------------------------
def _dense_distance(curve, pts: np.ndarray, n: int = 4000) -> float:
    """The largest distance from the curve (densely sampled) to the polyline ``pts``."""
    dom = curve.Domain
    far = 0.0
    a, b = pts[:-1], pts[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    for t in np.linspace(dom.T0, dom.T1, n):
        p = curve.PointAt(float(t))
        q = np.array([p.X, p.Y, p.Z]) - a
        w = np.clip(np.einsum("ij,ij->i", q, d) / dd, 0, 1)
        far = max(far, float(np.min(np.linalg.norm(q - w[:, None] * d, axis=1))))
    return far


def test_a_curve_is_sampled_within_the_tolerance_through_its_kinks():
    P = rhino3dm.Point3d
    c = rhino3dm.NurbsCurve.Create(False, 3, [P(0, 0, 0), P(1, 2, 0), P(3, -1, 1), P(4, 0, 0), P(5, 3, 2), P(7, 0, 0)])
    pts = codecs.sample_curve(c, 1e-3, 10_000)
    assert _dense_distance(c, pts) <= 1e-3
    assert _dense_distance(c, pts[::2]) > 1e-3  # negative control: every other point is not good enough
    coarse = codecs.sample_curve(c, 1e-1, 10_000)
    assert len(coarse) < len(pts) / 5 and _dense_distance(c, coarse) <= 1e-1
    kinked = rhino3dm.PolyCurve()
    kinked.Append(rhino3dm.Arc(P(0, 0, 0), 1.0, math.pi))
    kinked.Append(rhino3dm.Line(P(-1, 0, 0), P(-1, -2, 0)))
    pts = codecs.sample_curve(kinked, 1e-4, 10_000)
    assert any(np.allclose(p, [-1, 0, 0], atol=1e-12) for p in pts)  # the kink is a vertex
    assert _dense_distance(kinked, pts) <= 1e-4
    line = codecs.sample_curve(rhino3dm.LineCurve(P(0, 0, 0), P(1, 2, 3)), 1e-6, 10)
    np.testing.assert_array_equal(line, [[0, 0, 0], [1, 2, 3]])
    with pytest.raises(InputError, match="takes more than 20 points"):
        codecs.sample_curve(c, 1e-6, 20)


def test_curves_coming_in():
    P = rhino3dm.Point3d
    poly = rhino3dm.PolylineCurve([P(0, 0, 0), P(1000, 0, 0), P(1000, 500, 250)])
    got = codecs.decode_curve([Item("Rhino.Geometry.PolylineCurve", poly.Encode())], MM, 1)
    assert got == [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.5, 0.25]]  # its vertices, in metres
    line = {"From": {"X": 0.0, "Y": 0.0, "Z": 0.0}, "To": {"X": 2000.0, "Y": 0.0, "Z": 0.0}}
    assert codecs.decode_curve([Item("Rhino.Geometry.Line", line)], MM, 1) == [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    bad = dict(poly.Encode(), data="AAAA")
    with pytest.raises(InputError, match="expected a curve, the Rhino.Geometry.PolylineCurve holds nothing readable"):
        codecs.decode_curve([Item("Rhino.Geometry.PolylineCurve", bad)], MM, 1)
    with pytest.raises(InputError, match="cannot be read"):
        codecs.decode_curve([Item("Rhino.Geometry.PolylineCurve", {"data": "x"})], MM, 1)
    mesh = rhino3dm.Mesh()
    with pytest.raises(InputError, match="expected a curve, the Rhino.Geometry.Mesh holds Mesh"):
        codecs.decode_curve([Item("Rhino.Geometry.Mesh", mesh.Encode())], MM, 1)
    with pytest.raises(InputError, match="expected a curve, got a System.Double"):
        codecs.decode_curve([Item("System.Double", 1.0)], MM, 1)


def test_every_param_kind_has_a_grasshopper_type(tmp_path):
    g = Graph(default_registry(), meta={"title": "kinds"})
    g.add_node("input.vector", "direction")
    g.add_node("input.toggle", "flag")
    g.add_node("net.thomsen", "normals")
    g.add_node("transform.lelievre", "surface")
    g.add_node("analyze.panels", "panels")
    g.add_node("export.image", "picture")
    g.link("normals.net", "surface.normals")
    g.link("surface.net", "panels.net")
    g.link("surface.net", "picture.net")
    for name, target in {"direction": "direction.value", "flag": "flag.value", "title": "panels.title",
                         "view": "picture.view", "origin": "surface.origin", "file": "picture.path"}.items():
        g.set_input(name, target)
    g.set_output("area", "panels.total_area")
    g.set_output("schedule", "panels.table")
    save(g, tmp_path / "kinds.json")
    meta = json.loads(HopsApp({"kinds": tmp_path / "kinds.json"}, registry=default_registry()).get("/kinds")[1])
    ins = {i["Name"]: i for i in meta["Inputs"]}
    assert set(ins) == {"direction", "flag", "title", "view", "origin"}  # not the file
    assert (ins["direction"]["ParamType"], ins["direction"]["Default"]) == ("Vector", {"X": 0.0, "Y": 0.0, "Z": 1.0})
    assert (ins["flag"]["ParamType"], ins["flag"]["Default"]) == ("Boolean", False)
    assert (ins["title"]["ParamType"], ins["title"]["Default"]) == ("Text", "panel schedule")
    assert ins["view"]["ParamType"] == "Text" and ins["view"]["Description"].endswith("one of iso, top, front")
    assert (ins["origin"]["ParamType"], ins["origin"]["AtLeast"], ins["origin"]["Default"]) == ("Vector", 0, None)
    assert {o["Name"]: o["ParamType"] for o in meta["Outputs"]} == {"area": "Number", "schedule": "Text"}


def test_the_engine_module_imports_neither_rhino3dm_nor_the_node_library_nor_http():
    code = "import sys, graph_engine.hops; print(' '.join(sorted(sys.modules)))"
    mods = set(subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.split())
    assert not {m.split(".")[0] for m in mods} & {"rhino3dm", "nodes", "gui"}
    assert "http.server" not in mods  # the node library registers codecs without loading a server
