"""The node library as a catalogue, and the input and math nodes, through the engine."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from node_helpers import assert_error, run

from graph_engine import Evaluator, Graph, Registry, default_registry
from graph_engine.node import Node, NodeError, Out, Param, ParamError
from nodes import library
from nodes.math import evaluate_formula, parse_formula

# -- the catalogue ---------------------------------------------------------------------------

SPEC = {
    # type id: (inputs, params, outputs) that the public API promises (a subset of what is there)
    "input.number": ((), ("value", "min", "max", "step"), ("value",)),
    "input.integer": ((), ("value",), ("value",)),
    "input.vector": ((), ("value",), ("value",)),
    "input.toggle": ((), ("value",), ("value",)),
    "input.points": ((), ("points",), ("curve",)),
    "math.add": ((), ("a", "b"), ("value",)),
    "math.multiply": ((), ("a", "b"), ("value",)),
    "math.expression": ((), ("formula", "x", "y", "z"), ("value",)),
    "math.series": ((), ("start", "step", "count"), ()),
    "curve.line": ((), (), ("curve",)),
    "curve.ellipse": ((), ("origin", "a", "b", "t_min", "t_max", "samples"), ("curve",)),
    "curve.hyperbola": ((), ("origin", "a", "b", "t_min", "t_max", "samples"), ("curve",)),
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
    "analyze.isotropic": (("net",), (), ("K", "torsion_u", "torsion_v")),
    "analyze.panels": (("net",), (), ("table",)),
    "surface.bilinear": (("net",), ("samples",), ("mesh",)),
    "surface.rulings": (("net",), ("count",), ("lines",)),
    "export.mesh": (("mesh", "net"), ("path",), ("path",)),
    "export.rhino": (("net",), ("path",), ("path",)),
    "export.array": (("net",), ("path",), ()),
    "export.table": (("table",), ("path",), ("path",)),
    "export.image": (("mesh", "net", "lines", "field"), ("path",), ("path",)),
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
    [("2 ** 10", 0, 1024.0), ("-x + pi", 1.0, math.pi - 1.0), ("max(x, 3, 1)", 5.0, 5.0), ("max(x)", 5.0, 5.0),
     ("min(x, -1)", 5.0, -1.0), ("sqrt(abs(x))", -4.0, 2.0), ("atan2(1, 1) * 4", 0, math.pi), ("7 % 3", 0, 1.0),
     ("e ** 0", 0, 1.0)],
)
def test_expression_values(formula, x, expected):
    assert type(evaluate_formula(formula, x)) is float
    assert evaluate_formula(formula, x) == pytest.approx(expected)


@pytest.mark.parametrize(
    "formula, needle",
    [("1 / x", "division by zero"), ("sqrt(x - 1)", "math domain error"), ("10 ** 400", "overflows"),
     ("(-8) ** (1 / 3)", "not real"), ("exp(1000)", "overflows"), ("9**9**9", "overflows"),
     ("2 ** 2 ** 2 ** 2 ** 2 ** 2", "overflows")],
)
def test_expression_runtime_errors_name_the_formula(formula, needle):
    _, st = run({"e": ("math.expression", {"formula": formula})})
    assert_error(st["e"], "param 'formula'", needle, "x=0.0")


@pytest.mark.parametrize("text", ["-" * 998 + "x", "(" * 499 + "x" + ")" * 499, "abs(" * 199 + "x" + ")" * 199])
def test_expression_deep_nesting_is_evaluated_or_refused_cleanly(text):
    try:  # how deep the parser and the evaluator reach depends on the stack left; either outcome is clean
        value = evaluate_formula(text, 2.0)
    except ParamError as exc:
        assert str(exc).startswith("param 'formula'") and "nested" in str(exc), exc
    else:
        assert value == 2.0


@pytest.mark.timeout(30)
@pytest.mark.parametrize("formula",
                         ["floor(9.0) ** floor(9e7)", "floor(1e300) * ceil(1e300)", "abs(floor(1e300)) * 1e300"])
def test_expression_integer_results_stay_floats(formula):
    """floor and ceil give floats: no exact big-integer arithmetic (minutes of it), an overflow named as such."""
    with pytest.raises(NodeError) as info:
        evaluate_formula(formula)
    assert "param 'formula'" in str(info.value) and formula in str(info.value)
    assert type(evaluate_formula("floor(x) + ceil(x)", 2.5)) is float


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


_HELIX = [[2.0 * math.cos(t), 2.0 * math.sin(t), 0.2 * t] for t in np.linspace(0.0, 1.2, 6)]


class _Value(Node):
    """A source of any value, for feeding nodes what an untyped ('any') link may carry."""

    type_id = "test.value"
    params = (Param("key", "str", ""),)
    outputs = (Out("value", "any"),)
    VALUES = {"complex": np.array([[1j, 0, 0], [0, 1, 0], [0, 0, 1]]), "bigint": [[10**400, 0, 0], [1, 0, 0]],
              "text": np.array([["a", "b", "c"]] * 3), "ragged": [[0, 0, 0], [1, 0]]}

    def compute(self, ctx, *, key):
        return {"value": self.VALUES[key]}


def _run_fed(type_id, feeds, extra=(), links=(), out_dir=None):
    """Evaluate ``type_id`` as node 'x' with each input of ``feeds`` fed the given value through an 'any' link."""
    reg = Registry()
    library.register(reg)
    reg.register(_Value)
    g = Graph(reg)
    g.add_node(type_id, "x")
    for k, (port, value) in enumerate(feeds.items()):
        _Value.VALUES[f"feed{k}"] = value
        g.add_node("test.value", f"s{k}", {"key": f"feed{k}"})
        g.link(f"s{k}.value", f"x.{port}")
    for nid, (tid, params) in dict(extra).items():
        g.add_node(tid, nid, params)
    for src, dst in links:
        g.link(src, dst)
    ev = Evaluator(g, out_dir=out_dir)
    return ev, ev.evaluate(run_exports=out_dir is not None)



_BAD_NETS = {
    "collapsed": [[0.0, 0.0, 0.0]] * 9,  # every edge of length zero
    "flat": [[i, j, 0.0] for i in range(3) for j in range(3)],  # planar patches: no axes, no co-normals
    "huge": [[1e300 * i, j, 1e300 * i * j] for i in range(3) for j in range(3)],
    "large": [[1e40 * i, 1e40 * j, 1e40 * (i * j + 0.3 * i * i)] for i in range(3) for j in range(3)],  # overflows x^8
}


@pytest.mark.filterwarnings("error")  # a numpy overflow warning becomes that node's error, which _no_crash refuses
@pytest.mark.parametrize("bad", sorted(_BAD_NETS))
@pytest.mark.parametrize("type_id", [t for t in _library_ids() if "net" in
                                     {i.name for i in default_registry().get(t).inputs}
                                     and str(default_registry().get(t).input_ports()["net"]) == "net"])
def test_degenerate_nets_are_clear_errors(type_id, bad):
    net = np.array(_BAD_NETS[bad], dtype=float).reshape(3, 3, 3)
    ev, st = _run_fed(type_id, {"net": net})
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
            if np.asarray(col).dtype.kind != "U":  # text columns (a panel's id) hold no numbers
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
    "large": [[1e40 * k, 1e40 * k * k, 1e40 * k ** 3] for k in range(5)],
}


def _polyline_consumers():
    out = []
    for cls in library.node_types():
        ports = [i.name for i in cls.inputs if str(i.type) == "polyline" and not i.optional]
        if ports and not cls.type_id.startswith("export."):
            out.append((cls.type_id, tuple(ports)))
    return out


@pytest.mark.filterwarnings("error")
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


# -- params beyond the coordinate range, values of the wrong kind through an untyped link -------

_NET = {"n": ("net.thomsen", {"u_count": 4, "v_count": 4}), "f": ("transform.lelievre", {})}
_NET_LINKS = [("n.net", "f.normals")]
_HUGE = [  # (type id, params, extra nodes, links into x)
    ("curve.parabola", {"t_max": 1e308}, {}, []),  # was a silent NaN curve
    ("curve.ellipse", {"a": [1e308, 1e308, 1e308]}, {}, []),
    ("curve.line", {"end": [1e31, 0.0, 0.0]}, {}, []),
    ("net.enneper", {"u_max": 1e308}, {}, []),
    ("net.thomsen", {"v_max": 600.0}, {}, []),
    ("transform.affine", {"scale": [1e308, 1e308, 1e308]}, _NET, [*_NET_LINKS, ("f.net", "x.net")]),
    ("transform.fit_corners", {"corners": [[1e308, 0.0, 0.0]] * 4}, _NET, [*_NET_LINKS, ("f.net", "x.net")]),
    ("construct.bjorling", {"axis_scale": 1e308}, {"d": ("curve.points", {"points": _HELIX})},
     [("d.curve", "x.diagonal")]),
    ("construct.zigzag", {"first_normal": [1e308, 1e308, 1e308]},
     {"c": ("curve.parabola", {"a": [0.3, 0.0, 0.0], "b": [0.0, 0.0, 0.09], "t_min": 0.0, "t_max": 6.0, "samples": 9}),
      "z": ("curve.zigzag", {"vector": [0.0, -0.15, 0.0]})},
     [("c.curve", "z.curve"), ("z.curve", "x.polygon")]),
]


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("type_id, params, extra, links", _HUGE, ids=[c[0] + "-" + next(iter(c[1])) for c in _HUGE])
def test_params_beyond_the_coordinate_range_are_named(type_id, params, extra, links):
    ev, st = run({**extra, "x": (type_id, params)}, links)
    assert all(st[k].status == "ok" for k in extra), st
    (name,) = params
    assert_error(st["x"], f"param {name!r}")
    _no_crash(st["x"], type_id)


@pytest.mark.filterwarnings("error")  # numpy's ComplexWarning on a cast that drops the imaginary part
@pytest.mark.parametrize("key", sorted(_Value.VALUES))
@pytest.mark.parametrize("type_id, port", [("net.translational", "u"), ("curve.subdivide", "curve"),
                                           ("analyze.smoothness", "net"), ("surface.bilinear", "net"),
                                           ("construct.diagonal_strip", "normal_offsets"), ("export.array", "net")])
def test_values_that_are_not_real_numbers_are_named(tmp_path, type_id, port, key):
    value = _Value.VALUES[key]
    feeds = {"u": value, "v": value} if type_id == "net.translational" else {port: value}
    extra, links = {}, []
    if type_id == "construct.diagonal_strip":
        extra, links = {"d": ("curve.points", {"points": _HELIX})}, [("d.curve", "x.diagonal")]
    _, st = _run_fed(type_id, feeds, extra, links, out_dir=tmp_path)
    assert_error(st["x"], f"input {port!r}")
    _no_crash(st["x"], (type_id, key))
    assert not list(tmp_path.iterdir())
