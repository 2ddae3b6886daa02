"""EvalOptions (one default each) and NodeContext.input_path (files read relative to the graph)."""
from __future__ import annotations

from pathlib import Path

import pytest

from graph_engine import Evaluator, Graph, Node, NodeContext, Out, Param, ParamError, Registry
from graph_engine.options import DEFAULT_MAX_POINTS, EvalOptions


def ctx(tmp_path, **kw) -> NodeContext:
    return NodeContext("read", "demo.read", base_dir=tmp_path / "graphs", **kw)


@pytest.fixture
def tree(tmp_path):
    (tmp_path / "graphs" / "data").mkdir(parents=True)
    (tmp_path / "graphs" / "data" / "pts.csv").write_text("1,2,3\n")
    (tmp_path / "secret.txt").write_text("no")
    return tmp_path


def test_input_path_resolves_relative_to_the_graph(tree):
    assert ctx(tree).input_path("data/pts.csv", param="file") == (tree / "graphs" / "data" / "pts.csv").resolve()


@pytest.mark.parametrize("value, why", [
    ("../secret.txt", "is outside the graph's folder"),
    ("/etc/hostname", "is outside the graph's folder"),
    ("data/../../secret.txt", "is outside the graph's folder"),
    ("", "a file name is needed"),
    ("a\x00b.csv", "contains a NUL character"),
    ("data", "is a folder, not a file"),
    ("nope.csv", "no file 'nope.csv'"),
])
def test_input_path_refuses_by_name(tree, value, why):
    with pytest.raises(ParamError) as info:
        ctx(tree).input_path(value, param="file")
    assert str(info.value).startswith("param 'file': ") and why in str(info.value)


def test_input_path_outside_the_folder_when_allowed_and_its_limits(tree):
    c = ctx(tree, allow_outside_in=True)
    assert c.input_path("../secret.txt", param="file") == (tree / "secret.txt").resolve()
    with pytest.raises(ParamError, match="is a device"):
        c.input_path("/dev/zero", param="file")
    with pytest.raises(ParamError, match="over the limit of 3"):
        c.input_path("data/pts.csv", param="file", max_bytes=3)


def test_options_have_one_default_and_reach_every_node():
    class Report(Node):
        type_id = "demo.report"
        params = (Param("x", "float", 0.0),)
        outputs = (Out("value"),)

        def compute(self, ctx, x):
            o = ctx.options
            return {"value": (o.max_points, o.max_nodes, o.allow_outside_in, ctx.max_points, ctx.allow_outside_in)}

    reg = Registry()
    reg.register(Report)
    g = Graph(reg)
    g.add_node("demo.report", "r")
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value("r", "value") == (DEFAULT_MAX_POINTS, 100_000, False, DEFAULT_MAX_POINTS, False)
    ev.options = EvalOptions(max_points=5, allow_outside_in=True)
    ev.evaluate()
    assert ev.value("r", "value") == (5, 100_000, True, 5, True)
    assert Evaluator(g, max_points=7).options.max_points == 7  # the old keywords still work
    with pytest.raises(ValueError, match="max_nodes"):
        EvalOptions(max_nodes=0)
    assert EvalOptions(out_dir="x").out_dir == Path("x")
