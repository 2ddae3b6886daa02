"""Curve, net, transform, surface and analysis nodes through the engine, with the paper's theorems as checks."""
from __future__ import annotations

import math

import numpy as np
import pytest
from node_helpers import TOL, assert_error, assert_smooth, run

from graph_engine import Graph, default_registry
from nodes.geometry.analysis import smoothness
from nodes.geometry.lelievre import lelievre
from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.types import Field, Glyphs, Lines, Mesh, Table, net_points

THOMSEN = {"n": ("net.thomsen", {"alpha": 0.6, "u_count": 7, "v_count": 6}), "f": ("transform.lelievre", {})}
THOMSEN_LINKS = [("n.net", "f.normals")]


# -- curves ------------------------------------------------------------------------------------


def test_curves_shapes_and_formulas():
    ev, st = run({
        "l": ("curve.line", {"start": [0, 0, 0], "end": [2, 0, 0], "samples": 5}),
        "e": ("curve.ellipse", {"a": [2, 0, 0], "b": [0, 1, 0], "t_min": 0, "t_max": math.pi, "samples": 9}),
        "h": ("curve.hyperbola", {"origin": [0, 0, 1], "samples": 7}),
        "p": ("curve.parabola", {"origin": [0, 0, -0.25], "a": [1, 0, 0], "b": [0, 0, 1], "samples": 5}),
        "pts": ("curve.points", {"points": [[0, 0, 0], [1, 0, 0], [1, 1, 0]]}),
        "sub": ("curve.subdivide", {"levels": 2}),
        "mv": ("curve.translate", {"vector": [0, 0, 1]}),
    }, [("p.curve", "sub.curve"), ("pts.curve", "mv.curve")])
    assert all(s.status == "ok" for s in st.values()), st
    assert ev.value("l", "curve")[1].tolist() == [0.5, 0, 0]
    e = ev.value("e", "curve")
    assert np.allclose((e[:, 0] / 2) ** 2 + e[:, 1] ** 2, 1)
    h = ev.value("h", "curve")
    assert np.allclose(h[:, 0] ** 2 - h[:, 1] ** 2, 1) and np.allclose(h[:, 2], 1)
    p = ev.value("p", "curve")
    assert np.allclose(p[:, 2], p[:, 0] ** 2 - 0.25)
    sub = ev.value("sub", "curve")
    assert sub.shape == (17, 3)
    assert np.allclose(sub[:, 2], sub[:, 0] ** 2 - 0.25)  # cubic precision: the parabola is reproduced
    assert ev.value("mv", "curve")[:, 2].tolist() == [1, 1, 1]


@pytest.mark.parametrize(
    "nodes, node, needles",
    [
        ({"l": ("curve.line", {"start": [1, 1, 1], "end": [1, 1, 1]})}, "l", ("param 'end'", "[1.0, 1.0, 1.0]")),
        ({"e": ("curve.ellipse", {"a": [1, 0, 0], "b": [2, 0, 0]})}, "e",
         ("a=[1.0, 0.0, 0.0]", "linearly independent")),
        ({"e": ("curve.parabola", {"t_min": 1.0, "t_max": 1.0})}, "e", ("param 't_max'", "t_min = 1.0")),
        ({"h": ("curve.hyperbola", {"t_min": -800.0, "t_max": 1.0})}, "h", ("param 't_min'", "overflows", "-800.0")),
        ({"h": ("curve.hyperbola", {"t_max": 100.0})}, "h", ("param 't_max'", "overflows", "100.0")),
        ({"p": ("curve.points", {"points": [[0, 0, 0], [0, 0, 0], [1, 0, 0]]})}, "p",
         ("param 'points'", "between points 0 and 1")),
    ],
)
def test_curve_errors(nodes, node, needles):
    _, st = run(nodes)
    assert_error(st[node], *needles)


def test_zigzag_curve_remark_10():
    ev, st = run(
        {"c": ("curve.line", {"start": [0, 0, 0], "end": [2, 0, 0], "samples": 5}),
         "z": ("curve.zigzag", {"vector": [0, 0, 0.1]}),
         "c2": ("curve.line", {"samples": 4}), "z2": ("curve.zigzag", {})},
        [("c.curve", "z.curve"), ("c2.curve", "z2.curve")],
    )
    z = ev.value("z", "curve")
    assert z[:, 2].tolist() == [0.1, -0.1, 0.1, -0.1, 0.1]  # f_ii = c(i) + v, f_i,i+1 = c(i + 1/2) - v
    assert_error(st["z2"], "input 'curve'", "odd number", "got 4")


def test_size_guard_refuses_big_outputs():
    _, st = run({"c": ("curve.line", {"samples": 50})}, max_points=10)
    assert_error(st["c"], "50", "budget")
    _, st = run({"n": ("net.thomsen", {"u_count": 400, "v_count": 400})}, max_points=1000)
    assert_error(st["n"], "160,000", "budget")


# -- nets and the Lelievre transform ------------------------------------------------------------


def test_thomsen_lelievre_is_smooth_and_orthogonal():
    ev, st = run({**THOMSEN, "r": ("analyze.rulings", {})}, THOMSEN_LINKS + [("f.net", "r.net")])
    assert all(s.status == "ok" for s in st.values()), st
    n = ev.value("n", "net")
    assert isinstance(n, TranslationalNet) and n.shape == (7, 6)
    f = ev.value("f", "net")
    assert isinstance(f, AffineMinimalNet) and f.conormals is n
    assert_smooth(f)
    # eq. 5 holds edge by edge
    p = n.points
    assert np.allclose(np.diff(f.points, axis=0), np.cross(p[:-1], p[1:]))
    assert ev.value("r", "min_angle") > 75.0  # a discrete Euclidean minimal surface: rulings nearly orthogonal


def test_enneper_translational_and_negative_control():
    ev, st = run({
        "u": ("curve.parabola", {"origin": [0, 0, -0.25], "a": [1, 0, 0], "b": [0, 0, 1], "samples": 6}),
        "v": ("curve.parabola", {"origin": [0, 0, 0], "a": [0, 1, 0], "b": [0, 0, 1], "samples": 5}),
        "nt": ("net.translational", {}),
        "ne": ("net.enneper", {"u_count": 6, "v_count": 5}),
        "f": ("transform.lelievre", {}),
        "fe": ("transform.lelievre", {}),
    }, [("u.curve", "nt.u"), ("v.curve", "nt.v"), ("nt.net", "f.normals"), ("ne.net", "fe.normals")])
    assert all(s.status == "ok" for s in st.values()), st
    # the Enneper node is eq. 7 on the same grid as the two parabolas
    assert np.allclose(ev.value("nt", "net").points, ev.value("ne", "net").points)
    f = ev.value("f", "net")
    assert_smooth(f)
    bent = f.points.copy()
    bent[2, 2, 2] += 1e-3
    assert smoothness(bent)["star_planarity"] > 1e-5  # a perturbed net fails the certificate


def test_net_parameter_errors():
    _, st = run({
        "a0": ("input.number", {"value": 0.0, "min": 0.0, "max": 2.0}),
        "t": ("net.thomsen", {"u_count": 3, "v_count": 3}),
        "r": ("net.enneper", {"u_min": 1.0, "u_max": -1.0}),
        "big": ("net.thomsen", {"v_min": -800.0, "v_max": 1.0, "u_count": 3, "v_count": 3}),
    }, [("a0.value", "t.alpha")])
    assert_error(st["t"], "param 'alpha'", "0.0", "must be > 0.0")   # an open bound: 0 < alpha < pi/2
    assert_error(st["r"], "param 'u_max'", "u_min = 1.0", "-1.0")
    assert_error(st["big"], "param 'v_min'", "-800.0")


def test_translational_needs_both_inputs_and_valid_polylines():
    _, st = run({
        "u": ("curve.points", {"points": [[0, 0, 1], [1, 0, 1]]}),
        "nt": ("net.translational", {}),
    }, [("u.curve", "nt.u")])
    assert_error(st["nt"], "'v'", "not connected")


def test_lelievre_warns_naming_singular_faces():
    # Enneper's paraboloid lifted by 0.3: det(n, n_u, n_v) = 0.05 - u^2 - v^2 changes sign (fig. 3)
    ev, st = run({"n": ("net.enneper", {"u_count": 7, "v_count": 7}), "s": ("net.shift", {"vector": [0, 0, 0.3]}),
                  "f": ("transform.lelievre", {})}, [("n.net", "s.net"), ("s.net", "f.normals")])
    assert st["f"].status == "warning"
    text = " ".join(st["f"].messages)
    assert "normals" in text and "star-shaped" in text and "(i, j) = (" in text


def test_shift_moves_f_by_v_cross_n():
    v = np.array([0.3, -0.2, 0.1])
    ev, st = run({**THOMSEN, "s": ("net.shift", {"vector": v.tolist()}), "g": ("transform.lelievre", {})},
                 THOMSEN_LINKS + [("n.net", "s.net"), ("s.net", "g.normals")])
    f, g, n = ev.value("f", "net").points, ev.value("g", "net").points, ev.value("n", "net")
    d = g - (f + np.cross(v, n.u[:, None] - n.v[None, :]))  # f' = f + v x (u_i - v_j) + c (sec. 3, fig. 8)
    assert np.allclose(d, d[0, 0])
    wrong = g - (f + np.cross(v, n.points))  # the paper's f + v x n is off along the v polylines
    assert not np.allclose(wrong, wrong[0, 0])
    assert_smooth(g)


def test_lelievre_refuses_a_plain_net():
    _, st = run({"p": ("net.points", {}), "f": ("transform.lelievre", {})})
    g = Graph(default_registry())
    g.add_node("net.points", "p")
    g.add_node("transform.lelievre", "f")
    from graph_engine import LinkError

    with pytest.raises(LinkError):  # a plain net is not a translational net: refused at link time
        g.link("p.net", "f.normals")


def test_net_points_grid_and_errors():
    pts = [[i, j, i * j] for i in range(3) for j in range(4)]
    ev, st = run({"p": ("net.points", {"points": pts, "columns": 4}),
                  "bad": ("net.points", {"points": pts, "columns": 5})})
    assert ev.value("p", "net").shape == (3, 4, 3)
    assert_error(st["bad"], "param 'columns'", "12 points", "5")


# -- transforms -----------------------------------------------------------------------------------


def test_conormals_round_trip_and_mirror():
    ev, st = run({
        **THOMSEN,
        "plain": ("net.points", {}),
        "m": ("transform.affine", {"scale": [-1, 1, 1]}),
        "c": ("transform.conormals", {}),
        "g": ("transform.lelievre", {}),
    }, THOMSEN_LINKS + [("f.net", "m.net"), ("m.net", "c.net"), ("c.net", "g.normals")])
    assert st["m"].status == "warning" and "mirrors" in st["m"].messages[0]
    assert not isinstance(ev.value("m", "net"), AffineMinimalNet) or ev.value("m", "net").conormals is None
    assert st["c"].status == "warning" and ev.value("c", "orientation") == -1
    mirrored = net_points(ev.value("m", "net"))
    g = ev.value("g", "net").points
    d = g + mirrored  # lelievre(n) = -f + c for a mirrored net
    assert np.allclose(d, d[0, 0])


def test_conormals_of_a_net_that_is_not_affine_minimal():
    rng = np.random.default_rng(1)
    i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    pts = np.stack([i, j, 0 * i], -1) + 0.2 * rng.standard_normal((3, 3, 3))
    _, st = run({"p": ("net.points", {"points": pts.reshape(-1, 3).tolist(), "columns": 3}),
                 "c": ("transform.conormals", {})}, [("p.net", "c.net")])
    assert_error(st["c"], "input 'net'", "conormals")


def test_affine_keeps_smoothness_and_conormals():
    ev, st = run({**THOMSEN, "a": ("transform.affine", {"scale": [2, 2, 0.5], "rotation": 30.0,
                                                          "translation": [1, 2, 3], "centre": [0.5, 0, 0]}),
                  "g": ("transform.lelievre", {})}, THOMSEN_LINKS + [("f.net", "a.net")])
    out = ev.value("a", "net")
    assert isinstance(out, AffineMinimalNet) and out.conormals is not None
    assert_smooth(out)
    g = lelievre(out.conormals)
    d = g - out.points
    assert np.allclose(d, d[0, 0])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    f = ev.value("f", "net").points
    x = f[3, 2] - [0.5, 0, 0]
    want = np.array([c * 2 * x[0] - s * 2 * x[1], s * 2 * x[0] + c * 2 * x[1], 0.5 * x[2]]) + [0.5, 0, 0] + [1, 2, 3]
    assert np.allclose(out.points[3, 2], want)
    _, st = run({**THOMSEN, "a": ("transform.affine", {"scale": [1, 0, 1]})}, THOMSEN_LINKS + [("f.net", "a.net")])
    assert_error(st["a"], "param 'scale'", "y factor")


def test_fit_corners():
    corners = [[0, 0, 0], [6, 0, 1], [6, 4, 0], [0, 4, 2]]
    ev, st = run({**THOMSEN, "fit": ("transform.fit_corners", {"corners": corners}),
                  "few": ("transform.fit_corners", {"corners": corners + [[1, 1, 1]]})},
                 THOMSEN_LINKS + [("f.net", "fit.net"), ("f.net", "few.net")])
    assert st["fit"].status == "ok", st["fit"]
    g = net_points(ev.value("fit", "net"))
    assert np.allclose([g[0, 0], g[-1, 0], g[-1, -1], g[0, -1]], corners)
    assert ev.value("fit", "miss") < 1e-9
    assert_smooth(g)
    assert_error(st["few"], "param 'corners'", "expected 4 points", "got 5")


# -- surface ------------------------------------------------------------------------------------


def test_bilinear_mesh_rulings_polylines():
    ev, st = run({**THOMSEN, "m": ("surface.bilinear", {"samples": 3}), "r": ("surface.rulings", {"count": 2}),
                  "p": ("surface.polylines", {})},
                 THOMSEN_LINKS + [("f.net", "m.net"), ("f.net", "r.net"), ("f.net", "p.net")])
    mesh = ev.value("m", "mesh")
    assert isinstance(mesh, Mesh) and mesh.grid_shape == (19, 16)
    assert mesh.vertices.shape == (19 * 16, 3) and mesh.triangles.shape == (2 * 6 * 5 * 9, 3)
    f = ev.value("f", "net").points
    assert np.allclose(mesh.vertices.reshape(19, 16, 3)[::3, ::3], f)  # the grid passes through the net's vertices
    lines = ev.value("r", "lines")
    assert isinstance(lines, Lines) and lines.segments.shape == (2 * 2 * 30, 2, 3)
    edges = ev.value("p", "lines").segments
    assert edges.shape == (7 * 5 + 6 * 6, 2, 3)
    assert np.allclose(edges[0], [f[0, 0], f[0, 1]])


def test_mesh_size_guard():
    _, st = run({**THOMSEN, "m": ("surface.bilinear", {"samples": 100})}, THOMSEN_LINKS + [("f.net", "m.net")],
                max_points=100_000)
    assert_error(st["m"], "mesh", "budget")


# -- analysis -----------------------------------------------------------------------------------


def test_smoothness_outputs_and_fields():
    ev, st = run({**THOMSEN, "s": ("analyze.smoothness", {})}, THOMSEN_LINKS + [("f.net", "s.net")])
    assert st["s"].status == "ok"
    for k in ("star_planarity", "conoidal", "c1_angle"):
        assert 0.0 <= ev.value("s", k) < TOL
    shapes = {"star_field": ((7, 6), "vertex"), "conoidal_u": ((6, 6), "edge_u"), "conoidal_v": ((7, 5), "edge_v"),
              "c1_u": ((6, 6), "edge_u"), "c1_v": ((7, 5), "edge_v")}
    for name, (shape, loc) in shapes.items():
        fld = ev.value("s", name)
        assert isinstance(fld, Field) and fld.values.shape == shape and fld.location == loc, name


def test_smoothness_warns_where_a_net_is_not_smooth():
    i, j = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    pts = np.stack([i, j, i * j], -1)
    pts[1, 2, 2] += 0.2
    ev, st = run({"p": ("net.points", {"points": pts.reshape(-1, 3).tolist(), "columns": 4}),
                  "s": ("analyze.smoothness", {})}, [("p.net", "s.net")])
    assert st["s"].status == "warning"
    text = " ".join(st["s"].messages)
    assert "star_planarity" in text and "(1, 2)" in text
    assert ev.value("s", "star_field").values[1, 2] == ev.value("s", "star_planarity")
    assert ev.value("s", "c1_angle") > 1e-3


def test_panels_table():
    ev, st = run({**THOMSEN, "p": ("analyze.panels", {}), "m": ("surface.bilinear", {"samples": 12})},
                 THOMSEN_LINKS + [("f.net", "p.net"), ("f.net", "m.net")])
    t = ev.value("p", "table")
    assert isinstance(t, Table) and t.n_rows == 30 == ev.value("p", "panel_count")
    cols = t.columns
    for name in ("i", "j", "c00_x", "c11_z", "c01_y", "axis_x", "axis_z", "twist", "area", "ruling_angle_deg", "warp"):
        assert name in cols and len(cols[name]) == 30, name
    f = ev.value("f", "net").points
    k = 3 * 5 + 2  # row-major: patch (3, 2)
    assert (cols["i"][k], cols["j"][k]) == (3, 2)
    assert np.allclose([cols["c11_x"][k], cols["c11_y"][k], cols["c11_z"][k]], f[4, 3])
    ax = np.array([cols["axis_x"], cols["axis_y"], cols["axis_z"]]).T
    assert np.allclose(np.linalg.norm(ax, axis=1), 1)
    # the schedule's total area matches the finely tessellated surface
    mesh = ev.value("m", "mesh")
    tri = mesh.vertices[mesh.triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert ev.value("p", "total_area") == pytest.approx(area, rel=1e-3)
    assert all(np.asarray(cols["warp"]) > 0)


@pytest.mark.parametrize("h", [0.5, 1.0, 3.0])
def test_panel_of_the_hypar_z_xy_by_hand(h):
    """The unit hypar f00 = 0, f10 = e1, f01 = e2, f11 = (1, 1, h): every schedule column worked out by hand."""
    pts = [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, h]]
    ev, st = run({"p": ("net.points", {"points": pts, "columns": 2}), "t": ("analyze.panels", {})},
                 [("p.net", "t.net")])
    assert st["t"].status == "ok", st["t"]
    row = {k: float(np.asarray(v)[0]) for k, v in ev.value("t", "table").columns.items() if k != "id"}
    mean_edge = (2.0 + 2.0 * math.hypot(1.0, h)) / 4.0
    assert [row["axis_x"], row["axis_y"], abs(row["axis_z"])] == pytest.approx([0.0, 0.0, 1.0])
    assert row["twist"] == pytest.approx(h / mean_edge)  # |f00 - f10 + f11 - f01| / mean edge length
    # warp: distance of the diagonal lines f00 f11 and f10 f01 (d1 x d2 = (-h, -h, 2)) over the mean edge length
    assert row["warp"] == pytest.approx(h / math.sqrt(2.0 * h * h + 4.0) / mean_edge)
    # the sharpest ruling angle is at f11, between (0, -1, -h) and (-1, 0, -h)
    assert row["ruling_angle_deg"] == pytest.approx(math.degrees(math.acos(h * h / (1.0 + h * h))))
    # area of z = h x y over the unit square, by a fine midpoint rule (the schedule's 4 x 4 Gauss rule is
    # within 1e-7 of it for h = 1 and 1.5e-5 for the steep h = 3)
    x = (np.arange(1000) + 0.5) / 1000
    X, Y = np.meshgrid(x, x)
    assert row["area"] == pytest.approx(np.sqrt(1.0 + h * h * (X * X + Y * Y)).mean(), rel=1e-6 if h <= 1 else 1e-4)


def test_axes_affine_normals_and_gauss_image():
    ev, st = run({**THOMSEN, "a": ("analyze.axes", {"length": 1.0}), "gi": ("analyze.gauss_image", {}),
                  "gn": ("analyze.gauss_image", {})},
                 THOMSEN_LINKS + [("f.net", "a.net"), ("f.net", "gi.net"), ("n.net", "gn.net")])
    assert all(s.status == "ok" for s in st.values()), st
    n = ev.value("n", "net").points
    an = ev.value("a", "affine_normals")
    assert isinstance(an, Glyphs) and an.directions.shape == (30, 3)
    a = an.directions.reshape(6, 5, 3)
    for di, dj in ((0, 0), (1, 0), (0, 1), (1, 1)):  # eq. 9: <n, a_ij> = 1 at the four corners
        assert np.allclose(np.einsum("ijk,ijk->ij", n[di:di + 6, dj:dj + 5], a), 1)
    axes = ev.value("a", "axes").directions
    assert np.allclose(np.abs(np.einsum("ik,ik->i", axes / np.linalg.norm(axes, axis=1)[:, None],
                                        an.directions / np.linalg.norm(an.directions, axis=1)[:, None])), 1)
    g = ev.value("gi", "net")
    assert np.allclose(np.linalg.norm(g, axis=-1), 1) and np.allclose(g, ev.value("gn", "net"))
    assert 0 < ev.value("a", "max_tilt") < 90


def test_analysis_of_a_net_with_a_flat_patch():
    pts = [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]]
    _, st = run({"p": ("net.points", {"points": pts, "columns": 2}), "a": ("analyze.axes", {}),
                 "t": ("analyze.panels", {})}, [("p.net", "a.net"), ("p.net", "t.net")])
    assert_error(st["a"], "input 'net'", "patch (i, j) = (0, 0)", "no axis")
    assert st["t"].status == "warning" and "planar" in st["t"].messages[0]


def test_generators_corners_extent_and_lists():
    ev, st = run({**THOMSEN, "gen": ("net.generators", {}), "sub": ("curve.subdivide", {"levels": 1}),
                  "nt": ("net.translational", {}), "c": ("net.corners", {}), "fit": ("transform.fit_corners", {}),
                  "x": ("analyze.extent", {}), "last": ("list.item", {"index": -1}), "len": ("list.length", {}),
                  "oob": ("list.item", {"index": 4})},
                 THOMSEN_LINKS + [("n.net", "gen.net"), ("gen.u", "sub.curve"), ("sub.curve", "nt.u"),
                                  ("gen.v", "nt.v"), ("f.net", "c.net"), ("f.net", "fit.net"),
                                  ("c.corners", "fit.corners"), ("f.net", "x.net"), ("c.corners", "last.values"),
                                  ("c.corners", "len.values"), ("c.corners", "oob.values")])
    n = ev.value("n", "net")
    assert np.allclose(ev.value("gen", "u"), n.u) and np.allclose(ev.value("gen", "v"), n.v)
    assert ev.value("nt", "net").shape == (13, 6)  # the u generator subdivided once (sec. 3.4)
    f = ev.value("f", "net").points
    assert np.allclose(net_points(ev.value("fit", "net")), f)  # a net fitted to its own corners is unchanged
    assert ev.value("last", "value") == f[0, -1].tolist() and ev.value("len", "value") == 4
    assert_error(st["oob"], "param 'index'", "4", "4 element(s)")
    assert (ev.value("x", "rows"), ev.value("x", "columns")) == (7, 6)
    assert ev.value("x", "height") == pytest.approx(np.ptp(f[..., 2]))
    assert ev.value("x", "edge_u") == pytest.approx(np.linalg.norm(np.diff(f, axis=0), axis=-1).mean())
