"""The node library as a catalogue, and the input and math nodes, through the engine."""
from __future__ import annotations

import math

import pytest

from graph_engine import Graph, Registry, default_registry
from graph_engine.node import ParamError
from nodes import library
from nodes.math import evaluate_formula, parse_formula

from node_helpers import assert_error, run


# -- the catalogue ---------------------------------------------------------------------------

SPEC = {
    # type id: (inputs, params, outputs) that the public API promises (a subset of what is there)
    "input.number": ((), ("value", "min", "max", "step"), ("value",)),
    "input.integer": ((), ("value",), ("value",)),
    "input.vector": ((), ("value",), ("value",)),
    "input.toggle": ((), ("value",), ("value",)),
    "input.points": ((), (), ("curve",)),
    "math.add": ((), ("a", "b"), ("value",)),
    "math.multiply": ((), ("a", "b"), ("value",)),
    "math.expression": ((), ("formula", "x", "y", "z"), ("value",)),
    "math.series": ((), ("start", "step", "count"), ()),
    "curve.line": ((), (), ("curve",)),
    "curve.ellipse": ((), (), ("curve",)),
    "curve.hyperbola": ((), (), ("curve",)),
    "curve.parabola": ((), ("origin", "a", "b", "t_min", "t_max", "samples"), ("curve",)),
    "curve.points": ((), ("points",), ("curve",)),
    "curve.subdivide": (("curve",), ("levels", "w"), ("curve",)),
    "curve.zigzag": (("curve",), ("vector",), ("curve",)),
    "net.translational": (("u", "v"), (), ("net",)),
    "net.thomsen": ((), ("alpha", "u_min", "u_max", "v_min", "v_max", "u_count", "v_count"), ("net",)),
    "net.enneper": ((), ("u_min", "u_max", "v_min", "v_max", "u_count", "v_count"), ("net",)),
    "net.shift": (("net",), ("vector",), ("net",)),
    "transform.lelievre": (("normals",), (), ("net",)),
    "transform.conormals": (("net",), (), ("net",)),
    "transform.affine": (("net",), (), ("net",)),
    "transform.fit_corners": (("net",), (), ("net",)),
    "construct.bjorling": ((), (), ("net",)),
    "construct.diagonal_strip": ((), (), ("net",)),
    "construct.zigzag": ((), (), ("net",)),
    "construct.refine": ((), (), ("net",)),
    "construct.vertical_axes": ((), (), ("net",)),
    "isotropic.clifford_sweep": ((), (), ("net",)),
    "analyze.smoothness": (("net",), (), ("star_planarity", "conoidal", "c1_angle")),
    "analyze.axes": (("net",), (), ()),
    "analyze.gauss_image": (("net",), (), ()),
    "analyze.rulings": (("net",), (), ()),
    "analyze.isotropic": (("net",), (), ()),
    "analyze.panels": (("net",), (), ("table",)),
    "surface.bilinear": (("net",), ("samples",), ("mesh",)),
    "surface.rulings": (("net",), ("count",), ("lines",)),
    "export.mesh": ((), ("path",), ()),
    "export.rhino": ((), ("path",), ()),
    "export.array": (("net",), ("path",), ()),
    "export.table": ((), ("path",), ()),
    "export.image": ((), ("path",), ()),
}


def test_register_fills_a_registry_with_every_type():
    reg = Registry()
    library.register(reg)
    ids = set(reg)
    missing = sorted(set(SPEC) - ids)
    assert not missing, missing
    assert {cls.type_id for cls in library.node_types()} <= ids
    # the entry point fills the default registry the same way
    assert set(SPEC) <= set(default_registry())


@pytest.mark.parametrize("type_id", sorted(SPEC))
def test_public_names(type_id):
    cls = default_registry().get(type_id)
    ins, params, outs = SPEC[type_id]
    assert set(ins) <= {i.name for i in cls.inputs}, type_id
    assert set(params) <= {p.name for p in cls.params}, type_id
    assert set(outs) <= {o.name for o in cls.outputs}, type_id


def test_every_node_is_documented():
    for cls in library.node_types():
        assert len(cls.doc()) > 20, cls.type_id
        for p in cls.params:
            assert p.doc, (cls.type_id, p.name)
        for port in cls.inputs + cls.outputs:
            assert port.doc, (cls.type_id, port.name)
        assert cls.outputs, cls.type_id


def test_geometry_nodes_cite_the_paper():
    for cls in library.node_types():
        if cls.category in {"net", "transform", "construct", "isotropic", "analyze", "surface"}:
            doc = cls.doc()
            assert any(k in doc for k in ("eq.", "eqs.", "sec.", "fig.", "Theorem", "Lemma", "remark")), cls.type_id


# -- inputs ----------------------------------------------------------------------------------


def test_number_slider_feeds_a_param():
    ev, st = run(
        {"alpha": ("input.number", {"value": 0.6, "min": 0.1, "max": 1.5, "step": 0.01}),
         "n": ("net.thomsen", {"u_count": 3, "v_count": 3})},
        [("alpha.value", "n.alpha")],
    )
    assert st["alpha"].status == "ok" and st["n"].status == "ok"
    assert ev.value("alpha", "value") == 0.6


@pytest.mark.parametrize(
    "params, needle",
    [
        ({"value": 2.0, "min": 0.0, "max": 1.0}, "param 'value': number 2.0 is above the slider's max = 1.0"),
        ({"value": -1.0, "min": 0.0, "max": 1.0}, "param 'value': number -1.0 is below the slider's min = 0.0"),
        ({"value": 0.5, "min": 1.0, "max": 0.0}, "param 'max': must be greater than min = 1.0, got 0.0"),
        ({"value": 0.5, "step": 0.0}, "param 'step': must be positive, got 0.0"),
    ],
)
def test_number_slider_range_errors(params, needle):
    _, st = run({"x": ("input.number", params)})
    assert_error(st["x"], needle)


def test_integer_vector_toggle_points():
    ev, st = run({
        "k": ("input.integer", {"value": 7, "min": 2, "max": 50}),
        "v": ("input.vector", {"value": [1, 2, 3]}),
        "t": ("input.toggle", {"value": True}),
        "p": ("input.points", {"points": [[0, 0, 0], [1, 0, 0], [1, 1, 0]]}),
        "bad": ("input.integer", {"value": 70, "min": 2, "max": 50}),
    })
    assert ev.value("k", "value") == 7
    assert ev.value("v", "value") == [1.0, 2.0, 3.0]
    assert ev.value("t", "value") is True
    assert ev.value("p", "curve").shape == (3, 3)
    assert_error(st["bad"], "param 'value'", "70", "max = 50")


def test_points_param_validation_names_the_param():
    g = Graph(default_registry())
    g.add_node("input.points", "p")
    with pytest.raises(ParamError, match="param 'points'"):
        g.set_param("p", "points", [[0, 0, 0]])
    with pytest.raises(ParamError, match="param 'points'"):
        g.set_param("p", "points", [[0, 0, "x"], [1, 0, 0]])


# -- math ------------------------------------------------------------------------------------


def test_arithmetic_chain():
    ev, st = run(
        {"a": ("math.add", {"a": 1.5, "b": 2.0}),
         "m": ("math.multiply", {"b": 4.0}),
         "s": ("math.subtract", {"b": 1.0}),
         "d": ("math.divide", {"b": 2.0})},
        [("a.value", "m.a"), ("m.value", "s.a"), ("s.value", "d.a")],
    )
    assert all(s.status == "ok" for s in st.values())
    assert ev.value("m", "value") == 14.0
    assert ev.value("d", "value") == 6.5


def test_divide_by_zero_names_b():
    _, st = run({"d": ("math.divide", {"a": 3.0, "b": 0.0})})
    assert_error(st["d"], "param 'b'", "divide by zero", "b = 0.0")


def test_overflow_is_an_error_not_inf():
    _, st = run({"m": ("math.multiply", {"a": 1e300, "b": 1e300})})
    assert_error(st["m"], "not a finite number")


def test_expression_node_and_blocked_downstream():
    ev, st = run(
        {"e": ("math.expression", {"formula": "radians(x) / 2 + y * z", "x": 90.0, "y": 2.0, "z": 3.0}),
         "bad": ("math.expression", {"formula": "x.__class__"}),
         "after": ("math.add", {})},
        [("bad.value", "after.a")],
    )
    assert ev.value("e", "value") == pytest.approx(math.pi / 4 + 6.0)
    assert_error(st["bad"], "param 'formula'", "'x.__class__'")
    assert st["after"].status == "blocked"


@pytest.mark.parametrize(
    "formula, token",
    [
        ("__import__('os').system('true')", "__import__"),
        ("open('f')", "'open'"),
        ("x.real", "'x.real'"),
        ("[x for x in y]", "ListComp"),
        ("lambda: 1", "Lambda"),
        ("'text'", "not a number"),
        ("x if y else z", "IfExp"),
        ("x < y", "Compare"),
        ("x & 1", "operator"),
        ("q + 1", "'q'"),
        ("sin", "'sin' is used without calling it"),
        ("max(*[1, 2])", "positional"),
        ("sin(x=1)", "positional"),
        ("1 +", "syntax error"),
        ("", "expected a formula"),
        ("(" * 300 + "1" + ")" * 300, "formula"),
        ("x" * 2000, "longer than"),
    ],
)
def test_expression_whitelist_refuses(formula, token):
    with pytest.raises(ParamError) as info:
        parse_formula(formula)
    assert "param 'formula'" in str(info.value) and token in str(info.value)


@pytest.mark.parametrize(
    "formula, x, expected",
    [("2 ** 10", 0, 1024.0), ("-x + pi", 1.0, math.pi - 1.0), ("max(x, 3, 1)", 5.0, 5.0),
     ("sqrt(abs(x))", -4.0, 2.0), ("atan2(1, 1) * 4", 0, math.pi), ("7 % 3", 0, 1.0), ("e ** 0", 0, 1.0)],
)
def test_expression_values(formula, x, expected):
    assert evaluate_formula(formula, x) == pytest.approx(expected)


@pytest.mark.parametrize(
    "formula, needle",
    [("1 / x", "division by zero"), ("sqrt(x - 1)", "math domain error"), ("10 ** 400", "overflows"),
     ("(-8) ** (1 / 3)", "not real"), ("exp(1000)", "overflows")],
)
def test_expression_runtime_errors_name_the_formula(formula, needle):
    _, st = run({"e": ("math.expression", {"formula": formula})})
    assert_error(st["e"], "param 'formula'", needle, "x=0.0")


def test_series_range_vector():
    ev, st = run({
        "s": ("math.series", {"start": 1.0, "step": 0.5, "count": 4}),
        "r": ("math.range", {"start": -1.0, "stop": 1.0, "count": 5}),
        "v": ("math.vector", {"x": 1.0, "z": 2.0}),
        "e": ("math.expression", {"formula": "x * 2"}),
    }, [("e.value", "v.y")])
    assert ev.value("s", "values") == [1.0, 1.5, 2.0, 2.5]
    assert ev.value("r", "values") == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert ev.value("v", "value") == [1.0, 0.0, 2.0]
    g = Graph(default_registry())
    g.add_node("math.series", "s")
    with pytest.raises(ParamError, match="param 'count'"):
        g.set_param("s", "count", 0)


# -- robustness: defaults and degenerate inputs never crash a node -------------------------------

import re

import numpy as np

_CRASH = re.compile(r"^[A-Za-z_.]*(Error|Exception|Warning)\b.*:")


def _no_crash(state, where):
    for m in state.messages:
        assert not _CRASH.match(m), (where, m)
        assert "Traceback" not in m, (where, m)


def _library_ids(exclude=("export.",)):
    return [c.type_id for c in library.node_types() if not c.type_id.startswith(exclude)]


@pytest.mark.parametrize("type_id", _library_ids())
def test_defaults_give_a_result_or_a_clear_error(type_id):
    _, st = run({"x": (type_id, {})})
    s = st["x"]
    _no_crash(s, type_id)
    cls = default_registry().get(type_id)
    required = [i.name for i in cls.inputs if not i.optional]
    if required:
        assert s.status == "error" and "not connected" in s.messages[0], (type_id, s)
    else:
        assert s.status in ("ok", "warning"), (type_id, s)


_BAD_NETS = {
    "collapsed": [[0.0, 0.0, 0.0]] * 9,  # every edge of length zero
    "flat": [[i, j, 0.0] for i in range(3) for j in range(3)],  # planar patches: no axes, no co-normals
    "huge": [[1e300 * i, j, 1e300 * i * j] for i in range(3) for j in range(3)],
}


@pytest.mark.parametrize("bad", sorted(_BAD_NETS))
@pytest.mark.parametrize("type_id", [t for t in _library_ids() if "net" in
                                     {i.name for i in default_registry().get(t).inputs}
                                     and str(default_registry().get(t).input_ports()["net"]) == "net"])
def test_degenerate_nets_are_clear_errors(type_id, bad):
    ev, st = run({"p": ("net.points", {"points": _BAD_NETS[bad], "columns": 3}), "x": (type_id, {})},
                 [("p.net", "x.net")])
    _no_crash(st["x"], (type_id, bad))
    if st["x"].status == "error":
        assert st["x"].messages and "net" in st["x"].messages[0], (type_id, bad, st["x"])
    else:  # a result is never a silent NaN
        for name, value in ev.values("x").items():
            for arr in _arrays(value):
                assert np.isfinite(arr).all(), (type_id, bad, name)


def _arrays(value):
    if isinstance(value, (int, float)):
        yield np.asarray(value, dtype=float)
    elif isinstance(value, np.ndarray):
        yield value
    elif hasattr(value, "columns"):
        for col in value.columns.values():
            yield np.asarray(col, dtype=float)
    elif hasattr(value, "__dataclass_fields__"):
        for f in value.__dataclass_fields__:
            v = getattr(value, f)
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                yield v


_BAD_POLYLINES = {
    "collapsed": [[1.0, 2.0, 3.0]] * 5,
    "two": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    "straight": [[float(k), 0.0, 0.0] for k in range(5)],
    "huge": [[1e200 * k, 0.0, 0.0] for k in range(5)],
}


def _polyline_consumers():
    out = []
    for cls in library.node_types():
        ports = [i.name for i in cls.inputs if str(i.type) == "polyline" and not i.optional]
        if ports and not cls.type_id.startswith("export."):
            out.append((cls.type_id, tuple(ports)))
    return out


@pytest.mark.parametrize("bad", sorted(_BAD_POLYLINES))
@pytest.mark.parametrize("type_id, ports", _polyline_consumers())
def test_degenerate_polylines_are_clear_errors(type_id, ports, bad):
    ev, st = run({"p": ("input.points", {"points": _BAD_POLYLINES[bad]}), "x": (type_id, {})},
                 [("p.curve", f"x.{port}") for port in ports])
    _no_crash(st["x"], (type_id, bad))
    if st["x"].status != "error":
        for name, value in ev.values("x").items():
            for arr in _arrays(value):
                assert np.isfinite(arr).all(), (type_id, bad, name)
