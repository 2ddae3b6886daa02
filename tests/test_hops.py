"""``hyparflow serve``: a real server on 127.0.0.1 answering the requests Hops sends (tests/fixtures/hops).

Responses are decoded with rhino3dm and compared with ``hyparflow run`` of the same
graph: control points, mesh vertices and scalars equal after unit scaling.
"""
from __future__ import annotations

import http.client
import json
import math
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rhino3dm = pytest.importorskip("rhino3dm")

from graph_engine import cli  # noqa: E402
from graph_engine.hops import HopsApp, HopsServer, find_graphs  # noqa: E402
from graph_engine.sweep import configured_registry  # noqa: E402
from nodes.geometry import bilinear_mesh, rulings  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures" / "hops"
THOMSEN = ROOT / "examples" / "thomsen.json"
ROOF = FIX / "roof.json"
GRAPHS = [THOMSEN, ROOT / "examples" / "zigzag.json", ROOF, FIX / "profile.json"]


# -- a server for the module, and how to talk to it ------------------------------------------------------
@pytest.fixture(scope="module")
def server():
    reg = configured_registry()
    app = HopsApp(find_graphs(GRAPHS, registry=reg), registry=reg)
    srv = HopsServer(app, "127.0.0.1", 0).start()
    yield srv
    srv.close()


def request(srv, method, path, body=None, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=60)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        resp = conn.getresponse()
        data = resp.read()
        return resp.status, resp.getheader("Content-Type"), data
    finally:
        conn.close()


def solve(srv, body: bytes | dict | str):
    if isinstance(body, dict):
        body = json.dumps(body).encode()
    elif isinstance(body, str):
        body = (FIX / body).read_bytes()
    status, ctype, data = request(srv, "POST", "/solve", body, {"Content-Type": "application/json"})
    assert "json" in ctype
    return status, json.loads(data)


def fixture(name: str) -> dict:
    return json.loads((FIX / name).read_text())


def outputs(answer) -> dict:
    return {v["ParamName"]: v["InnerTree"] for v in answer["values"]}


def scalar(tree):
    (items,) = tree.values()
    (item,) = items
    return json.loads(item["data"])


def decode(item):
    return rhino3dm.CommonObject.Decode(json.loads(item["data"]))


def surfaces(tree):
    """Control points of a surface tree, (patch rows, patches per row, 2, 2, 3); each patch checked degree (1, 1)."""
    rows = []
    for key in sorted(tree, key=lambda k: [int(t) for t in k.strip("{}").split(";")]):
        row = []
        for item in tree[key]:
            assert item["type"] == "Rhino.Geometry.NurbsSurface"
            s = decode(item)
            assert isinstance(s, rhino3dm.NurbsSurface) and s.IsValid
            assert (s.Degree(0), s.Degree(1), s.Points.CountU, s.Points.CountV) == (1, 1, 2, 2)
            assert not s.IsRational and list(s.KnotsU) == [0.0, 1.0] == list(s.KnotsV)
            row.append([[[s.Points.GetControlPoint(a, b).X, s.Points.GetControlPoint(a, b).Y,
                          s.Points.GetControlPoint(a, b).Z] for b in (0, 1)] for a in (0, 1)])
        rows.append(row)
    return np.array(rows)


def patches_of(f):
    """The corners of every patch of a net in the order of :func:`surfaces`: [i, j, a, b] = f[i + a, j + b]."""
    M, N = f.shape[:2]
    return np.array([[[[f[i + a, j + b] for b in (0, 1)] for a in (0, 1)] for j in range(N - 1)] for i in range(M - 1)])


_RUNS: dict = {}


def run_graph(graph, tmp_path, capsys, *sets):
    """``hyparflow run GRAPH --json`` (once per graph and settings) and the net it saved with export.array.

    The graph runs as it is but for its other exports (the picture alone takes seconds).
    """
    key = (str(graph), sets)
    if key not in _RUNS:
        doc = json.loads(Path(graph).read_text())
        drop = {n["id"] for n in doc["nodes"] if n["type"].startswith("export.") and n["type"] != "export.array"}
        doc["nodes"] = [n for n in doc["nodes"] if n["id"] not in drop]
        doc["links"] = [lk for lk in doc["links"] if lk["to"].split(".")[0] not in drop]
        layout = doc["layout"]["nodes"] if doc["version"] >= 2 else doc["layout"]  # version 1: keyed by node id
        for k in drop:
            layout.pop(k, None)
        copy = tmp_path / Path(graph).name
        copy.write_text(json.dumps(doc))
        argv = ["run", str(copy), "--out", str(tmp_path), "--json"]
        for s in sets:
            argv += ["--set", s]
        code = cli.main(argv)
        out, _ = capsys.readouterr()
        report = json.loads(out)
        assert code == 0, report
        npz = next(Path(p) for p in report["files"] if p.endswith(".npz"))
        with np.load(npz) as z:
            _RUNS[key] = report["outputs"], z["points"]
    return _RUNS[key]


def one_line(answer):
    (msg,) = answer["errors"]
    assert "\n" not in msg and "Traceback" not in msg
    return msg


# -- metadata ---------------------------------------------------------------------------------------------------
def test_root_lists_one_endpoint_per_graph_file(server):
    status, ctype, data = request(server, "GET", "/")
    assert status == 200 and ctype.startswith("application/json")
    listing = json.loads(data)
    assert [m["Name"] for m in listing] == ["thomsen", "zigzag", "roof", "profile"]
    assert [m["Uri"] for m in listing] == ["/thomsen", "/zigzag", "/roof", "/profile"]


def test_metadata_of_thomsen(server):
    status, ctype, data = request(server, "GET", "/thomsen")
    assert status == 200 and "json" in ctype  # Hops takes a URL for a server when the answer is JSON
    meta = json.loads(data)
    assert meta["InputNames"] == ["alpha", "u_count", "v_count"]
    assert meta["OutputNames"] == ["c1_angle", "conoidal", "min_ruling_angle", "net", "panel_count",
                                   "star_planarity", "total_area"]
    assert meta["Description"].startswith("Thomsen surface, type 1 (fig. 4)\nThe flagship")
    alpha, u_count, _ = meta["Inputs"]
    assert alpha == {"Name": "alpha", "Nickname": "alpha", "Description": alpha["Description"], "ParamType": "Number",
                     "AtLeast": 1, "AtMost": 1, "Default": 0.6, "Minimum": 0.0, "Maximum": math.pi / 2}
    assert "[rad]" in alpha["Description"]
    assert [u_count[k] for k in ("ParamType", "Default", "Minimum", "Maximum")] == ["Integer", 17, 2, 100000]
    types = {o["Name"]: o["ParamType"] for o in meta["Outputs"]}
    assert types == {"c1_angle": "Number", "conoidal": "Number", "min_ruling_angle": "Number", "net": "Surface",
                     "panel_count": "Integer", "star_planarity": "Number", "total_area": "Number"}
    assert all(set(o) == {"Name", "Nickname", "ParamType"} for o in meta["Outputs"])
    assert meta["Errors"] == [] and meta["Warnings"] == []


def test_metadata_of_geometry_inputs_and_outputs(server):
    roof = json.loads(request(server, "GET", "/roof")[2])
    ins = {i["Name"]: i for i in roof["Inputs"]}
    # a polyline param comes in as a curve; lengths are optional (unconnected: the graph's value) without a
    # default in metres that a millimetre model would misread
    assert (ins["polygon"]["ParamType"], ins["polygon"]["AtLeast"], ins["polygon"]["AtMost"]) == ("Curve", 0, 1)
    assert (ins["corners"]["ParamType"], ins["corners"]["AtLeast"], ins["corners"]["AtMost"]) == ("Point", 0, 2**31 - 1)
    assert ins["corners"]["Default"] is None and "model's units" in ins["corners"]["Description"]
    assert (ins["samples"]["ParamType"], ins["samples"]["Default"]) == ("Integer", 2)
    types = {o["Name"]: o["ParamType"] for o in roof["Outputs"]}
    assert types == {"c1_angle": "Number", "lowest": "Vector", "mesh": "Mesh", "miss": "Number",
                     "panel_count": "Integer", "patches": "Surface", "rulings": "Line", "schedule": "Text",
                     "total_area": "Number", "width": "Number"}
    zig = json.loads(request(server, "GET", "/zigzag")[2])
    offset = next(i for i in zig["Inputs"] if i["Name"] == "offset")
    assert (offset["ParamType"], offset["AtLeast"], offset["Default"]) == ("Vector", 0, None)


def test_unknown_endpoint_and_wrong_methods(server):
    status, _, data = request(server, "GET", "/nothere")
    meta = json.loads(data)
    assert status == 404 and meta["Errors"] and "thomsen" in meta["Errors"][0] and meta["Inputs"] == []
    assert request(server, "GET", "/solve")[0] == 405
    status, _, data = request(server, "POST", "/thomsen", b"{}", {"Content-Type": "application/json"})
    assert status == 405 and "POST /solve" in json.loads(data)["errors"][0]


# -- solving: the answers against `hyparflow run` ------------------------------------------------------------
def test_thomsen_in_metres_matches_run(server, tmp_path, capsys):
    status, ans = solve(server, "thomsen_m.json")
    assert status == 200 and ans["errors"] == [] and ans["warnings"] == []
    assert (ans["pointer"], ans["modelunits"], ans["dataversion"]) == ("thomsen", "Meters", 7)
    out = outputs(ans)
    assert list(out) == ["c1_angle", "conoidal", "min_ruling_angle", "net", "panel_count", "star_planarity",
                         "total_area"]
    ran, f = run_graph(THOMSEN, tmp_path, capsys, "alpha=0.8", "u_count=9", "v_count=7")
    assert f.shape == (9, 7, 3)
    # one branch per patch row, {0;i}, each with a surface per patch j: exactly the net's corners
    assert list(out["net"]) == [f"{{0;{i}}}" for i in range(8)]
    np.testing.assert_array_equal(surfaces(out["net"]), patches_of(f))
    for name in ("total_area", "c1_angle", "panel_count", "min_ruling_angle"):
        assert scalar(out[name]) == ran[name], name
    assert out["panel_count"]["{0}"][0]["type"] == "System.Int32"


def test_a_millimetre_model_gets_millimetres_and_square_millimetres(server, tmp_path, capsys):
    status, ans = solve(server, "thomsen_mm.json")
    assert status == 200 and ans["errors"] == []
    out = outputs(ans)
    ran, f = run_graph(THOMSEN, tmp_path, capsys, "alpha=0.8", "u_count=9", "v_count=7")
    np.testing.assert_allclose(surfaces(out["net"]), patches_of(f) * 1000.0, rtol=1e-15, atol=0)
    assert scalar(out["total_area"]) == pytest.approx(ran["total_area"] * 1e6, rel=1e-15)
    assert scalar(out["c1_angle"]) == ran["c1_angle"]  # radians do not scale
    assert scalar(out["min_ruling_angle"]) == ran["min_ruling_angle"]  # nor degrees
    assert scalar(out["panel_count"]) == ran["panel_count"] == 48
    # a patch decoded and evaluated by rhino3dm is the bilinear patch itself
    s = decode(out["net"]["{0;3}"][2])
    for u, v in ((0.25, 0.5), (0.9, 0.1)):
        p = s.PointAt(u, v)
        want = 1000.0 * ((1 - u) * (1 - v) * f[3, 2] + u * (1 - v) * f[4, 2] + (1 - u) * v * f[3, 3] + u * v * f[4, 3])
        np.testing.assert_allclose([p.X, p.Y, p.Z], want, rtol=1e-12)


def test_geometry_of_every_kind_in_a_millimetre_model(server, tmp_path, capsys):
    """Curve and points coming in, surfaces, mesh, lines, text, numbers and a vector going out (roof_mm.json)."""
    status, ans = solve(server, "roof_mm.json")
    assert status == 200 and ans["errors"] == [] and ans["warnings"] == []
    out = outputs(ans)
    ran, f = run_graph(ROOF, tmp_path, capsys, "samples=3")  # the fixture sends the graph's own points, in mm
    assert f.shape == (7, 7, 3)
    np.testing.assert_allclose(surfaces(out["patches"]), patches_of(f) * 1000.0, rtol=1e-12, atol=1e-9)
    (mesh_item,) = out["mesh"]["{0}"]
    assert mesh_item["type"] == "Rhino.Geometry.Mesh"
    m = decode(mesh_item)
    V, T, N = bilinear_mesh(f, 3)
    got = np.array([[p.X, p.Y, p.Z] for p in m.Vertices.ToPoint3dArray()])
    np.testing.assert_allclose(got, V * 1000.0, rtol=1e-12, atol=1e-9)  # double precision: no float32 rounding
    assert np.abs(got - V * 1000.0).max() < 1e-7
    assert m.Faces.Count == len(T)
    assert [m.Faces[k][:3] for k in (0, len(T) - 1)] == [tuple(T[0]), tuple(T[-1])]
    assert len(m.Normals) == len(V)
    nrm = np.array([[m.Normals[k].X, m.Normals[k].Y, m.Normals[k].Z] for k in (0, len(V) // 2)])
    np.testing.assert_allclose(nrm, N[[0, len(V) // 2]], atol=1e-6)  # the exact normals (stored as float32)
    (lines,) = out["rulings"].values()
    want = rulings(f, 2) * 1000.0
    assert len(lines) == len(want) == 36 * 4 and {it["type"] for it in lines} == {"Rhino.Geometry.Line"}
    got = np.array([[[json.loads(it["data"])[e][c] for c in "XYZ"] for e in ("From", "To")] for it in lines])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    (rows,) = out["schedule"].values()
    text = [json.loads(it["data"]) for it in rows]
    assert text[0].startswith("id,i,j,c00_x_m,") and "area_m2" in text[0] and len(text) == 1 + 36
    assert text[1].split(",")[:3] == ["P 0-0", "0", "0"] and text[-1].split(",")[:3] == ["P 5-5", "5", "5"]
    assert scalar(out["total_area"]) == pytest.approx(ran["total_area"] * 1e6, rel=1e-12)
    assert scalar(out["width"]) == pytest.approx(ran["width"] * 1000.0, rel=1e-12)
    (lowest,) = out["lowest"]["{0}"]
    assert lowest["type"] == "Rhino.Geometry.Vector3d"
    np.testing.assert_allclose([json.loads(lowest["data"])[c] for c in "XYZ"], f.reshape(-1, 3).min(axis=0) * 1000.0,
                               rtol=1e-12, atol=1e-9)
    assert scalar(out["panel_count"]) == 36


def test_an_arc_is_sampled_to_the_model_tolerance(server):
    """arc_mm.json: a quarter circle of radius 2000 mm, tolerance 0.01 mm, through a points param and back out."""
    status, ans = solve(server, "arc_mm.json")
    assert status == 200 and ans["errors"] == []
    (item,) = outputs(ans)["curve"]["{0}"]
    assert item["type"] == "Rhino.Geometry.PolylineCurve"
    c = decode(item)
    p = np.array([[c.Point(k).X, c.Point(k).Y, c.Point(k).Z] for k in range(c.PointCount)])
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 2000.0, rtol=1e-12)  # every point on the arc
    np.testing.assert_allclose(p[[0, -1]], [[2000.0, 0, 0], [0, 2000.0, 0]], atol=1e-9)
    half = np.arccos(np.clip(np.einsum("ij,ij->i", p[:-1], p[1:]) / 2000.0**2, -1, 1)) / 2
    sagitta = 2000.0 * (1 - np.cos(half))  # how far each chord is from the arc
    assert sagitta.max() <= 0.01 and sagitta.max() > 0.0025  # within the tolerance, and not needlessly fine
    assert 50 < len(p) < 400


def test_answers_keep_the_branch_of_a_grafted_input(server):
    req = fixture("thomsen_m.json")
    for v in req["values"]:
        v["InnerTree"] = {"{2}": v["InnerTree"]["{0}"]}  # the third solve of a grafted list
    out = outputs(solve(server, req)[1])
    assert list(out["net"]) == [f"{{2;{i}}}" for i in range(8)] and list(out["total_area"]) == ["{2}"]


def test_points_with_every_property_newtonsoft_may_write(server):
    req = fixture("roof_mm.json")
    plain = solve(server, req)[1]
    for item in req["values"][2]["InnerTree"]["{0}"]:
        p = json.loads(item["data"])
        item["data"] = json.dumps({**p, "IsValid": True, "MinimumCoordinate": min(p.values()),
                                   "MaximumCoordinate": max(p.values())})
    assert solve(server, req)[1] == plain


# -- failures ---------------------------------------------------------------------------------------------------
def test_a_failing_node_is_a_component_error(server):
    status, ans = solve(server, "roof_even_polygon.json")
    assert status == 200
    msg = one_line(ans)
    assert msg.startswith("node 'zigzag' (construct.zigzag): ") and "odd number of points" in msg and "got 12" in msg
    out = outputs(ans)
    assert len(out) == 10 and all(tree == {} for tree in out.values())  # every output, empty: Hops keeps its params


def test_a_value_out_of_range_names_the_input(server):
    req = fixture("thomsen_m.json")
    req["values"][0]["InnerTree"]["{0}"][0]["data"] = "2.0"
    status, ans = solve(server, req)
    assert status == 200
    assert one_line(ans).startswith("input 'alpha': param 'alpha': must be < 1.57")
    req["values"][1]["InnerTree"]["{0}"][0] = {"type": "Rhino.Geometry.Point3d", "data": '{"X":1.0,"Y":2.0,"Z":3.0}'}
    status, ans = solve(server, req)
    assert any(e.startswith("input 'u_count': item 0 is a Rhino.Geometry.Point3d") for e in ans["errors"])
    req = fixture("thomsen_m.json")
    req["values"][0]["InnerTree"]["{0}"].append({"type": "System.Double", "data": "0.5"})
    assert one_line(solve(server, req)[1]) == "input 'alpha': takes one value, got 2"


def test_an_input_left_out_takes_the_graph_value(server):
    req = fixture("thomsen_m.json")
    req["values"] = [v for v in req["values"] if v["ParamName"] != "alpha"]
    req["values"][0]["InnerTree"] = {}  # an empty tree too (what Hops sends for an unconnected optional input)
    ans = solve(server, req)[1]
    assert ans["errors"] == []
    full = fixture("thomsen_m.json")  # the same with the file's own alpha 0.6 and u_count 17 sent
    full["values"][0]["InnerTree"]["{0}"][0]["data"] = "0.6"
    full["values"][1]["InnerTree"]["{0}"][0]["data"] = "17"
    assert solve(server, full)[1]["values"] == ans["values"]
    assert len(outputs(ans)["net"]) == 16


@pytest.mark.parametrize("body, reason", [
    (b"{not json", "the request body is not JSON: Expecting property name"),
    (b"\xff\xfe", "the request body is not UTF-8"),
    (b"[1, 2]", "the request body must be a JSON object, got a list"),
    (b'{"values": []}', "the request names no endpoint"),
    (b'{"pointer": "thomsen", "values": {}}', "\"values\" must be a list of data trees, got an object"),
    (b'{"pointer": "thomsen", "modelunits": "Furlongs"}', "\"modelunits\" 'Furlongs' is not a Rhino unit system"),
    (b'{"pointer": "thomsen", "absolutetolerance": -1}', "\"absolutetolerance\" must be a number >= 0"),
    (b'{"pointer": "thomsen", "values": [{"InnerTree": {}}]}', "values[0]: the data tree has no \"ParamName\""),
    (b'{"pointer": "thomsen", "values": [{"ParamName": "alpha", "InnerTree": {"{x}": []}}]}',
     "'{x}' is not a data-tree path"),
    (b'{"pointer": "thomsen", "values": [{"ParamName": "alpha", "InnerTree": {"{0}": [{"type": "System.Double", '
     b'"data": 0.7}]}}]}', "values[0] (alpha) {0}[0]: \"data\" must be a JSON text (a string), got a number"),
    (b'{"pointer": "thomsen", "values": [{"ParamName": "alpha", "InnerTree": {"{0}": [{"type": "System.Double", '
     b'"data": "NaN"}]}}]}', "\"data\" of a System.Double is not JSON"),
    (b'{"pointer": "thomsen", "algo": "UEsDBBQ="}', "not Grasshopper definitions"),
    (b"[" * 100000 + b"]" * 100000, "the request body nests too deeply"),
])
def test_a_malformed_request_is_400_with_one_line(server, body, reason):
    status, ans = solve(server, body)
    assert status == 400
    assert reason in one_line(ans)
    assert ans["values"] == []


def test_unknown_endpoints_and_inputs(server):
    status, ans = solve(server, {"pointer": "../../etc/passwd", "values": []})
    assert status == 404 and "no graph '../../etc/passwd' here" in one_line(ans)
    req = fixture("thomsen_m.json")
    req["values"].append({"ParamName": "path", "InnerTree": {}})
    status, ans = solve(server, req)
    # what Hops needs to fetch the component again (RemoteDefinition.Solve: 500 with "Bad inputs" first)
    assert status == 500 and ans["errors"][0] == "Bad inputs" and "has no input 'path'" in ans["errors"][1]


def _raw(srv, head: bytes, body: bytes = b"", wait: float = 10.0) -> bytes:
    with socket.create_connection(("127.0.0.1", srv.port), timeout=wait) as s:
        s.sendall(head + body)
        data = b""
        while b"\r\n\r\n" not in data or len(data) < data.index(b"\r\n\r\n") + 4 + int(
                data.split(b"Content-Length: ")[1].split(b"\r\n")[0] if b"Content-Length: " in data else 0):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        return data


def test_bodies_too_large_or_without_a_length_are_refused_unread(server):
    head = b"POST /solve HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
    t0 = time.perf_counter()
    answer = _raw(server, head + b"Content-Length: 100000000\r\n\r\n", b"{")  # 100 MB announced, 1 byte sent
    assert time.perf_counter() - t0 < 5  # answered at once, without waiting for the body
    assert answer.startswith(b"HTTP/1.1 413") and b"over the limit of 64 MiB" in answer
    answer = _raw(server, head + b"Expect: 100-continue\r\nContent-Length: 70000000\r\n\r\n")
    assert answer.startswith(b"HTTP/1.1 413") and b"100 Continue" not in answer
    answer = _raw(server, head + b"Transfer-Encoding: chunked\r\n\r\n", b"2\r\n{}\r\n0\r\n\r\n")
    assert answer.startswith(b"HTTP/1.1 411") and b"Content-Length" in answer
    answer = _raw(server, head + b"\r\n")
    assert answer.startswith(b"HTTP/1.1 411")
    answer = _raw(server, head + b"Content-Length: -3\r\n\r\n")
    assert answer.startswith(b"HTTP/1.1 400")


def test_expect_100_continue_is_answered(server):
    """.NET's HttpClient may wait for "100 Continue" before it sends a body."""
    body = (FIX / "thomsen_m.json").read_bytes()
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
        s.sendall(b"POST /solve HTTP/1.1\r\nHost: x\r\nExpect: 100-continue\r\n"
                  + f"Content-Length: {len(body)}\r\n\r\n".encode())
        assert s.recv(1024).startswith(b"HTTP/1.1 100 Continue")
        s.sendall(body)
        data = b""
        while b'"errors":' not in data:
            data += s.recv(1 << 20)
    assert data.startswith(b"HTTP/1.1 200")


# -- concurrency and the caches --------------------------------------------------------------------------------
def test_eight_concurrent_solves_answer_as_one_at_a_time(server):
    def thomsen(alpha):
        req = fixture("thomsen_m.json")
        req["values"][0]["InnerTree"]["{0}"][0]["data"] = repr(alpha)
        return req

    def roof(samples):
        req = fixture("roof_mm.json")
        req["values"][3]["InnerTree"]["{0}"][0]["data"] = str(samples)
        return req

    reqs = [thomsen(a) for a in (0.51, 0.61, 0.71, 0.81)] + [roof(k) for k in (1, 2, 4, 5)]
    answers: list = [None] * len(reqs)
    start = threading.Barrier(len(reqs))

    def go(k):
        start.wait()
        answers[k] = solve(server, reqs[k])

    threads = [threading.Thread(target=go, args=(k,)) for k in range(len(reqs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    for k, req in enumerate(reqs):
        status, alone = solve(server, req)
        assert answers[k] is not None and answers[k][0] == 200 == status
        assert answers[k][1] == alone, k
        assert alone["errors"] == []
    sizes = {len(outputs(a)["mesh"]["{0}"][0]["data"]) for _, a in answers[4:]}
    assert len(sizes) == 4  # four different meshes: no answer took another request's params


def test_a_repeated_or_revisited_request_is_served_from_the_caches(server):
    ep = server.app.endpoints["thomsen"]
    first = solve(server, "thomsen_mm.json")[1]
    computed = ep.evaluator.compute_count
    n_encoded = len(server.app.encoded)
    assert solve(server, "thomsen_mm.json")[1] == first
    assert ep.evaluator.compute_count == computed and len(server.app.encoded) == n_encoded  # nothing new
    other = fixture("thomsen_mm.json")
    other["values"][0]["InnerTree"]["{0}"][0]["data"] = "0.75"
    assert solve(server, other)[1] != first
    assert ep.evaluator.compute_count > computed
    computed = ep.evaluator.compute_count
    n_encoded = len(server.app.encoded)
    assert solve(server, "thomsen_mm.json")[1] == first  # back to alpha 0.8: the engine's cache and the encoded net
    assert ep.evaluator.compute_count == computed and ep.evaluator.state("surface").cached
    assert len(server.app.encoded) == n_encoded


# -- safety ----------------------------------------------------------------------------------------------------
def test_exports_write_only_with_an_output_folder(tmp_path, monkeypatch):
    doc = json.loads(ROOF.read_text())
    doc["outputs"]["saved"] = "array.path"  # an output of the export node itself
    graph = tmp_path / "graphs" / "roof.json"
    graph.parent.mkdir()
    graph.write_text(json.dumps(doc))
    run_dir = tmp_path / "cwd"
    run_dir.mkdir()
    monkeypatch.chdir(run_dir)
    reg = configured_registry()
    body = (FIX / "roof_mm.json").read_bytes()
    status, answer, _ = HopsApp({"roof": graph}, registry=reg).solve(body)
    answer = json.loads(answer)
    assert status == 200 and answer["errors"] == []
    assert answer["warnings"] == ["output 'saved': the export node 'array' writes only when the server has an "
                                  "output folder (--out)"]
    assert outputs(answer)["saved"] == {} and outputs(answer)["patches"] != {}
    assert list(run_dir.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["cwd", "graphs"]
    app = HopsApp({"roof": graph}, registry=reg, out_dir=tmp_path / "served")
    status, answer, _ = app.solve(body)
    answer = json.loads(answer)
    assert status == 200 and answer["errors"] == answer["warnings"] == []
    target = tmp_path / "served" / "roof" / "roof.npz"
    assert scalar(outputs(answer)["saved"]) == str(target)
    with np.load(target) as z:
        assert z["points"].shape == (7, 7, 3)


def test_path_params_and_linked_params_are_not_offered(tmp_path):
    doc = json.loads(ROOF.read_text())
    doc["inputs"]["file"] = "array.path"  # a request must never name a file
    g = tmp_path / "roof.json"
    g.write_text(json.dumps(doc))
    app = HopsApp({"roof": g}, registry=configured_registry())
    meta = json.loads(app.get("/roof")[1])
    assert "file" not in meta["InputNames"]
    assert meta["Warnings"] == ["input 'file' is left out: requests cannot name files"]
    req = fixture("roof_mm.json")
    req["values"].append({"ParamName": "file", "InnerTree": {"{0}": [{"type": "System.String", "data": '"/etc/x"'}]}})
    status, answer, _ = app.solve(json.dumps(req).encode())
    assert status == 500 and json.loads(answer)["errors"][0] == "Bad inputs"


def test_max_points_applies_to_curves_coming_in():
    app = HopsApp({"profile": FIX / "profile.json"}, registry=configured_registry(), max_points=40)
    status, answer, _ = app.solve((FIX / "arc_mm.json").read_bytes())
    msg = one_line(json.loads(answer))
    assert status == 200 and msg.startswith("input 'points': sampling the curve") and "--max-points" in msg


def test_a_changed_graph_file_is_read_again(tmp_path):
    g = tmp_path / "thomsen.json"
    shutil.copy(THOMSEN, g)
    app = HopsApp(find_graphs([tmp_path], registry=configured_registry()), registry=configured_registry())
    assert json.loads(app.get("/thomsen")[1])["Inputs"][0]["Default"] == 0.6
    doc = json.loads(g.read_text())
    doc["nodes"][0]["params"]["alpha"] = 0.9
    g.write_text(json.dumps(doc))
    assert json.loads(app.get("/thomsen")[1])["Inputs"][0]["Default"] == 0.9
    g.write_text("{broken")
    meta = json.loads(app.get("/thomsen")[1])
    assert meta["Inputs"] == [] and "changed and cannot be used" in meta["Errors"][0]
    status, answer, _ = app.solve((FIX / "thomsen_m.json").read_bytes())
    assert status == 200 and "changed and cannot be used" in one_line(json.loads(answer))


def test_find_graphs_refuses_what_it_cannot_serve(tmp_path):
    from graph_engine.hops import ServeError

    with pytest.raises(ServeError, match="neither a graph file nor a folder"):
        find_graphs([tmp_path / "missing.json"])
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ServeError, match="bad.json"):
        find_graphs([tmp_path / "bad.json"])
    shutil.copy(THOMSEN, tmp_path / "thomsen.json")
    warned = []
    assert list(find_graphs([tmp_path], warn=warned.append)) == ["thomsen"]  # a folder skips what is not a graph
    assert len(warned) == 1 and "bad.json" in warned[0]
    with pytest.raises(ServeError, match="a second graph named 'thomsen'"):
        find_graphs([tmp_path / "thomsen.json", THOMSEN])
    shutil.copy(THOMSEN, tmp_path / "solve.json")
    with pytest.raises(ServeError, match="cannot be an endpoint"):
        find_graphs([tmp_path / "solve.json"])


def test_the_command_line_serves_and_warns_off_this_machine():
    proc = subprocess.Popen([sys.executable, "-m", "graph_engine", "serve", str(FIX / "profile.json"), "--port", "0",
                             "--host", "0.0.0.0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        first = proc.stdout.readline()
        assert first.startswith("hyparflow serve: 1 graph(s) at http://0.0.0.0:"), first + proc.stderr.read()
        port = int(first.split("http://0.0.0.0:")[1].split("/")[0])
        assert f"http://0.0.0.0:{port}/profile  Profile" in proc.stdout.readline()
        assert "not on this machine only" in proc.stderr.readline()
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("GET", "/profile")
        assert json.loads(conn.getresponse().read())["Name"] == "profile"
        conn.close()
    finally:
        proc.terminate()
        proc.wait(10)


def test_the_command_line_refuses_a_missing_graph(capsys):
    assert cli.main(["serve", "nothere.json"]) == cli.EXIT_INVALID
    err = capsys.readouterr().err
    assert err.strip() == "hyparflow: error: 'nothere.json' is neither a graph file nor a folder"
