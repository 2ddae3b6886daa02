"""Construction nodes (sec. 3.1-3.4, sec. 4) through the engine: what each construction promises, and its errors."""
from __future__ import annotations

import numpy as np
import pytest
from node_helpers import assert_error, assert_smooth, run

from nodes.geometry.types import AffineMinimalNet


def helix(count=6):
    t = np.linspace(0.0, 1.2, count)
    return np.stack([2 * np.cos(t), 2 * np.sin(t), 0.2 * t], axis=1)


DIAG = {"d": ("curve.points", {"points": helix().tolist()})}


def test_diagonal_strip_reproduces_the_diagonal_and_is_smooth():
    ev, st = run({**DIAG, "s": ("construct.diagonal_strip", {"normal_offset": 0.05, "axis_offset": 0.02}),
                  "plain": ("construct.diagonal_strip", {})},
                 [("d.curve", "s.diagonal"), ("d.curve", "plain.diagonal")])
    assert st["s"].status == "ok", st["s"]
    net = ev.value("s", "net")
    assert isinstance(net, AffineMinimalNet) and net.shape == (6, 6)
    assert np.allclose(np.diagonal(net.points).T, helix())
    assert_smooth(net)
    # the design offsets changed the net, the diagonal stayed
    assert not np.allclose(net.points, ev.value("plain", "net").points)
    n, a = ev.value("s", "normals"), ev.value("s", "axes")
    assert n.directions.shape == (6, 3) and a.directions.shape == (5, 3)
    # eq. 9: <a_ii, n_ii> = <a_ii, n_i+1,i+1> = 1
    assert np.allclose(np.einsum("ik,ik->i", a.directions, n.directions[:-1]), 1)
    assert np.allclose(np.einsum("ik,ik->i", a.directions, n.directions[1:]), 1)


def test_diagonal_strip_per_knot_offsets_from_a_series():
    ev, st = run({**DIAG, "ser": ("math.series", {"start": 0.0, "step": 0.02, "count": 6}),
                  "bad": ("math.series", {"count": 4}),
                  "s": ("construct.diagonal_strip", {}), "s2": ("construct.diagonal_strip", {})},
                 [("d.curve", "s.diagonal"), ("ser.values", "s.normal_offsets"),
                  ("d.curve", "s2.diagonal"), ("bad.values", "s2.axis_offsets")])
    assert st["s"].status == "ok", st["s"]
    assert_smooth(ev.value("s", "net"))
    assert_error(st["s2"], "input 'axis_offsets'", "expected 5 values", "got 4")


def test_bjorling_meets_the_given_axes():
    from nodes.geometry.bjorling import initial_axes, initial_diagonal_normals

    n0 = initial_diagonal_normals(helix())
    axes = (1.2 * initial_axes(n0)).tolist()
    first = n0[0].tolist()
    ev, st = run({**DIAG, "a": ("input.points", {"points": axes}),
                  "b": ("construct.bjorling", {"first_normal": first}),
                  "b2": ("construct.bjorling", {"first_normal": first, "axis_scale": 0.8 / 1.2})},
                 [("d.curve", "b.diagonal"), ("a.curve", "b.axes"), ("d.curve", "b2.diagonal"), ("a.curve", "b2.axes")])
    assert st["b"].status == "ok", st["b"]
    net = ev.value("b", "net")
    assert np.allclose(np.diagonal(net.points).T, helix())
    assert_smooth(net)
    assert np.allclose(ev.value("b", "axes").directions, axes)  # the diagonal patches have the given affine normals
    assert st["b2"].status == "ok", st["b2"]  # fig. 9: other axis lengths, same diagonal
    assert np.allclose(ev.value("b2", "axes").directions, 0.8 / 1.2 * np.array(axes))
    assert np.allclose(np.diagonal(ev.value("b2", "net").points).T, helix())
    assert not np.allclose(ev.value("b2", "net").points, net.points)


def test_bjorling_default_axes_equal_the_diagonal_strip():
    ev, st = run({**DIAG, "b": ("construct.bjorling", {}), "s": ("construct.diagonal_strip", {})},
                 [("d.curve", "b.diagonal"), ("d.curve", "s.diagonal")])
    assert st["b"].status == "ok", st["b"]
    assert np.allclose(ev.value("b", "net").points, ev.value("s", "net").points)


def test_bjorling_errors_name_the_place():
    t = np.linspace(0.0, 1.0, 4)
    diag = np.stack([t, 0.3 * t**2, 0.1 * t**3], axis=1)
    same = [[0.0, 0.2, 1.0]] * 3  # a_i+1 - a_i = 0: the regularity condition (11) fails
    _, st = run({"d": ("curve.points", {"points": diag.tolist()}), "a": ("input.points", {"points": same}),
                 "b": ("construct.bjorling", {}),
                 "few": ("input.points", {"points": same[:2]}), "b2": ("construct.bjorling", {})},
                [("d.curve", "b.diagonal"), ("a.curve", "b.axes"),
                 ("d.curve", "b2.diagonal"), ("few.curve", "b2.axes")])
    assert_error(st["b"], "(11)", "i = 0")
    assert_error(st["b2"], "input 'axes'", "expected 3 axes", "got 2")


ZIG = {
    "c": ("curve.parabola", {"origin": [0, 0, 0], "a": [0.3, 0, 0], "b": [0, 0, 0.09], "t_min": 0.0, "t_max": 4.0,
                             "samples": 9}),
    "z": ("curve.zigzag", {"vector": [0.0, -0.05, 0.0]}),
}
ZIG_LINKS = [("c.curve", "z.curve")]


def test_zigzag_net_contains_the_polygon_and_has_a_free_parameter():
    ev, st = run({**ZIG, "n": ("construct.zigzag", {}), "n2": ("construct.zigzag", {"parameter": 0.0})},
                 ZIG_LINKS + [("z.curve", "n.polygon"), ("z.curve", "n2.polygon")])
    assert st["n"].status == "ok", st["n"]
    net = ev.value("n", "net").points
    z = ev.value("z", "curve")
    assert net.shape == (5, 5, 3)
    k = np.arange(5)
    assert np.allclose(net[k, k], z[0::2]) and np.allclose(net[k[:-1], k[:-1] + 1], z[1::2])
    assert_smooth(net)
    p0 = np.linalg.norm(net[1, 0] - net[0, 1]) / np.linalg.norm(net[1, 1] - net[0, 0])
    ev2, st2 = run({**ZIG, "n": ("construct.zigzag", {"parameter": 0.8 * p0})}, ZIG_LINKS + [("z.curve", "n.polygon")])
    other = ev2.value("n", "net").points
    assert np.allclose(other[k, k], z[0::2]) and not np.allclose(other, net)  # same polygon, another member
    ratio = np.linalg.norm(other[1, 0] - other[0, 1]) / np.linalg.norm(other[1, 1] - other[0, 0])
    assert ratio == pytest.approx(0.8 * p0)
    assert_smooth(other)


def test_zigzag_with_an_inflection_cannot_close():
    t = np.linspace(-1.0, 1.0, 9)
    s_curve = np.stack([t, t**3, 0 * t], axis=1)  # planar with an inflection at t = 0
    _, st = run({"c": ("curve.points", {"points": s_curve.tolist()}), "z": ("curve.zigzag", {"vector": [0, 0, 0.05]}),
                 "n": ("construct.zigzag", {}), "even": ("curve.points", {"points": s_curve[:4].tolist()}),
                 "n2": ("construct.zigzag", {})},
                [("c.curve", "z.curve"), ("z.curve", "n.polygon"), ("even.curve", "n2.polygon")])
    assert_error(st["n"], "zigzag")
    assert_error(st["n2"], "input 'polygon'", "odd number", "got 4")


# -- refinement (sec. 3.4) -------------------------------------------------------------------------

CORNERS = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 1.0], [0.0, 2.0, 0.0]]
NORMALS = [[0.0, 0.0, 1.0], [-0.2, -0.2, 1.0], [-0.5, -0.5, 1.0]]


def test_refine_from_corners_and_normals():
    ev, st = run({"r": ("construct.refine", {"corners": CORNERS, "normals": NORMALS, "levels": 2, "fit": True}),
                  "r0": ("construct.refine", {"corners": CORNERS, "normals": NORMALS, "levels": 1, "fit": False})})
    assert st["r"].status == "ok", st["r"]
    coarse, fine = ev.value("r", "coarse"), ev.value("r", "net")
    assert coarse.shape == (3, 3) and fine.shape == (9, 9)
    f = coarse.points
    assert np.allclose([f[0, 0], f[-1, 0], f[-1, -1], f[0, -1]], CORNERS)  # order f_00, f_M0, f_MN, f_0N
    g = fine.points
    assert np.allclose([g[0, 0], g[-1, 0], g[-1, -1], g[0, -1]], CORNERS)  # fitted back onto the corners
    n = coarse.conormals.points
    for k, d in enumerate(NORMALS):  # the diagonal co-normals point along the given directions
        assert np.allclose(np.cross(n[k, k], d), 0, atol=1e-9)
    assert_smooth(coarse)
    assert_smooth(fine)
    # without the fit the refined net keeps the coarse normal directions at the coarse vertices (interpolatory)
    unfit = ev.value("r0", "net")
    assert np.allclose(unfit.conormals.points[::2, ::2], n)


def test_refine_an_input_net_and_errors():
    ev, st = run({"t": ("net.thomsen", {"u_count": 4, "v_count": 4}), "f": ("transform.lelievre", {}),
                  "r": ("construct.refine", {"levels": 1}), "plain": ("net.points", {}),
                  "r2": ("construct.refine", {}),
                  "r3": ("construct.refine", {"normals": [[0, 0, 1], [0, 0, 0], [1, 0, 1]]})},
                 [("t.net", "f.normals"), ("f.net", "r.net"), ("plain.net", "r2.net")])
    assert ev.value("r", "net").shape == (7, 7)
    assert_smooth(ev.value("r", "net"))
    assert_error(st["r2"], "input 'net'", "co-normals")
    assert_error(st["r3"], "param 'normals'", "direction 1")


# -- vertical axes, Clifford sweep, isotropic analysis (sec. 4) -----------------------------------


def test_vertical_axes_net():
    ev, st = run({
        "pu": ("curve.points", {"points": [[0, 0, 0], [1, 0, 0], [2, 0.2, 0]]}),
        "pv": ("curve.points", {"points": [[0, 0, 0], [0, 1, 0], [0.1, 2, 0]]}),
        "va": ("construct.vertical_axes", {"height_00": 0.0, "height_m0": 0.0, "height_mn": 1.0, "height_0n": 0.0}),
        "iso": ("analyze.isotropic", {}), "ax": ("analyze.axes", {}),
        "mirror": ("construct.vertical_axes", {"height_00": 0.0, "height_m0": 1.0, "height_mn": 0.0, "height_0n": 0.0}),
        "off": ("curve.points", {"points": [[1, 0, 0], [1, 1, 0]]}), "va2": ("construct.vertical_axes", {}),
    }, [("pu.curve", "va.top_u"), ("pv.curve", "va.top_v"), ("va.net", "iso.net"), ("va.net", "ax.net"),
        ("pu.curve", "mirror.top_u"), ("pv.curve", "mirror.top_v"),
        ("pu.curve", "va2.top_u"), ("off.curve", "va2.top_v")])
    assert st["va"].status == "ok", st["va"]
    f = ev.value("va", "net").points
    assert np.allclose(f[..., :2][:, 0], [[0, 0], [1, 0], [2, 0.2]])  # the plan of the first column
    assert np.allclose([f[0, 0, 2], f[-1, 0, 2], f[-1, -1, 2], f[0, -1, 2]], [0, 0, 1, 0])
    assert_smooth(f)
    assert ev.value("ax", "max_tilt") < 1e-6  # all axes vertical
    assert ev.value("iso", "K") == pytest.approx(-ev.value("iso", "tau") ** 2)
    assert ev.value("iso", "K_spread") < 1e-12 and ev.value("iso", "torsion_spread") < 1e-12
    assert_error(st["mirror"], "twist", "swap top_u and top_v")
    assert_error(st["va2"], "input 'top_v'", "must start at the first point of top_u")


def test_clifford_sweep_constant_torsion_and_curvature():
    gen = [[0, 0, 0], [1, 0.1, 0], [2, 0.4, 0], [3, 0.9, 0]]
    ev, st = run({
        "g": ("curve.points", {"points": gen}),
        "s": ("isotropic.clifford_sweep", {"tau": 0.5, "step": [0.1, 1.0, 0.0], "count": 5}),
        "neg": ("isotropic.clifford_sweep", {"tau": -0.5, "count": 3}),
        "steps": ("input.points", {"points": [[0.1, 1, 0], [0, 1, 0], [-0.1, 1, 0]]}),
        "s2": ("isotropic.clifford_sweep", {"tau": 0.5}),
        "iso": ("analyze.isotropic", {}), "iso_neg": ("analyze.isotropic", {}),
        "zero": ("isotropic.clifford_sweep", {"tau": 0.0}),
        "heights": ("isotropic.clifford_sweep", {"tau": 0.5, "use_heights": True}),
        "bent": ("curve.points", {"points": [[0, 0, 0], [1, 0.1, 0.5], [2, 0.4, -0.3], [3, 0.9, 0.8]]}),
    }, [("g.curve", "s.generator"), ("g.curve", "neg.generator"), ("g.curve", "s2.generator"),
        ("steps.curve", "s2.translations"), ("s.net", "iso.net"), ("neg.net", "iso_neg.net"),
        ("g.curve", "zero.generator"), ("bent.curve", "heights.generator")])
    assert st["s"].status == "ok", st["s"]
    net = ev.value("s", "net")
    assert net.shape == (4, 6) and ev.value("s", "K") == -0.25
    assert_smooth(net)
    assert ev.value("iso", "K") == pytest.approx(-0.25) and ev.value("iso", "tau") == pytest.approx(0.5)
    t1, t2 = ev.value("iso", "torsion_u").values, ev.value("iso", "torsion_v").values
    assert np.allclose(t1, 0.5) and np.allclose(t2, -0.5)  # eq. 19: +tau and -tau on the two families
    assert ev.value("neg", "net").shape == (4, 4)  # tau < 0: the generator becomes the first row
    assert ev.value("iso_neg", "K") == pytest.approx(-0.25)
    assert ev.value("s2", "net").shape == (4, 4)
    assert_error(st["zero"], "param 'tau'", "nonzero")
    assert_error(st["heights"], "torsion")


def test_clifford_sweep_degenerate_top_views_name_the_port():
    gen = [[0, 0, 0], [1, 0.1, 0], [2, 0.4, 0], [3, 0.9, 0]]
    _, st = run({
        "g": ("curve.points", {"points": gen}),
        "twice": ("input.points", {"points": [[0, 0, 0], [1, 0.1, 0], [1, 0.1, 0.5], [3, 0.9, 0]]}),
        "zero_step": ("input.points", {"points": [[0.1, 1, 0], [0, 0, 0.3]]}),
        "along": ("input.points", {"points": [[1, 0.1, 0], [0.1, 1, 0]]}),  # parallel to the first generator edge
        "a": ("isotropic.clifford_sweep", {"tau": 0.5}), "b": ("isotropic.clifford_sweep", {"tau": 0.5}),
        "c": ("isotropic.clifford_sweep", {"tau": -0.5}),
    }, [("twice.curve", "a.generator"), ("g.curve", "b.generator"), ("zero_step.curve", "b.translations"),
        ("g.curve", "c.generator"), ("along.curve", "c.translations")])
    assert_error(st["a"], "input 'generator'", "points 1 and 2 coincide in the top view", "[1.0, 0.1]")
    assert_error(st["b"], "input 'translations'", "translation 1", "[0.0, 0.0]")
    assert_error(st["c"], "'generator'", "'translations'", "patch (i, j)", "parallel to a translation")
    assert "top_u" not in st["c"].messages[0] and "top_v" not in st["c"].messages[0]


def test_bjorling_zero_axis_names_the_axes_input():
    diag = [[2.0 * np.cos(t), 2.0 * np.sin(t), 0.2 * t] for t in np.linspace(0.0, 1.2, 4)]
    _, st = run({"d": ("curve.points", {"points": diag}),
                 "a": ("input.points", {"points": [[0, 0, 1], [0, 0, 0], [0, 0, 1]]}),
                 "b": ("construct.bjorling", {})}, [("d.curve", "b.diagonal"), ("a.curve", "b.axes")])
    assert_error(st["b"], "input 'axes'", "axis a_ii 1", "[0.0, 0.0, 0.0]")
