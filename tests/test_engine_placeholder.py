"""A node type that is not installed: the file opens with a placeholder that keeps the node's
type, version, params and links, fails by name when evaluated, and saves back byte for byte."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

import demo_nodes  # noqa: E402

from graph_engine import cli  # noqa: E402
from graph_engine import commands as c  # noqa: E402
from graph_engine import fileformat as ff  # noqa: E402
from graph_engine.evaluate import Evaluator  # noqa: E402
from graph_engine.layout import Group  # noqa: E402
from graph_engine.node import ParamError  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"


@pytest.fixture
def reg():
    r = Registry()
    demo_nodes.register(r)
    return r


def canonical_with_missing_type(reg) -> str:
    """The demo graph in canonical text, with node 's' of a type this installation lacks."""
    g = ff.load(DEMO, registry=reg)
    g.set_nickname("s", "survey scale")
    g.add_group(Group("grp", "Scaled", "#aa5500", ("a", "s")))
    g.set_output("scaled", "s.value")
    d = json.loads(ff.dumps(g))
    s = d["nodes"][1]
    assert s["id"] == "s"
    s["type"], s["type_version"] = "survey.rescale", 7
    s["params"] = {"factor": 3.0, "curve": {"knots": [0, 0.5, 1], "closed": None}, "label": "λ"}
    return ff.dumps(ff.loads(json.dumps(d), registry=reg))


def test_the_file_opens_with_a_placeholder(reg):
    g = ff.loads(canonical_with_missing_type(reg), registry=reg)
    inst = g.node("s")
    assert inst.placeholder_for == "survey.rescale" and inst.type_id == "survey.rescale"
    assert inst.type.version == 7
    assert inst.params == {"factor": 3.0, "curve": {"knots": [0, 0.5, 1], "closed": None}, "label": "λ"}
    assert list(g.input_ports("s")) == ["x"] and list(g.output_ports("s")) == ["value"]  # from the links
    assert [lk.dst for lk in g.links_into("s")] == ["s.x"] and [lk.dst for lk in g.links_from("s")] == ["c.x"]
    assert g.inputs["factor"] == "s.factor" and g.outputs["scaled"] == "s.value"
    assert g.node("a").placeholder_for is None
    assert inst.nickname == "survey scale" and g.groups["grp"].nodes == ("a", "s")


def test_it_saves_back_byte_for_byte(reg, tmp_path):
    text = canonical_with_missing_type(reg)
    path = tmp_path / "g.json"
    path.write_text(text, encoding="utf-8")
    g = ff.load(path, registry=reg)
    assert ff.dumps(g) == text
    ff.save(g, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text(encoding="utf-8") == text


def test_it_fails_by_name_and_blocks_its_downstream(reg, tmp_path):
    g = ff.loads(canonical_with_missing_type(reg), registry=reg)
    states = Evaluator(g, out_dir=tmp_path).evaluate(run_exports=True)
    assert states["a"].status == "ok"
    assert states["s"].status == "error"
    assert states["s"].messages == ["node type 'survey.rescale' is not installed "
                                    "(install the node library that provides it)"]
    assert states["c"].status == "blocked" and states["save"].status == "blocked"
    assert not (tmp_path / "value.json").exists()


def test_the_message_suggests_close_installed_types(reg):
    d = json.loads(ff.dumps(ff.load(DEMO, registry=reg)))
    d["nodes"][1]["type"] = "demo.scal"
    g = ff.loads(json.dumps(d), registry=reg)
    assert Evaluator(g).evaluate(["s"])["s"].messages == [
        "node type 'demo.scal' is not installed (did you mean 'demo.scale'?)"]


def test_its_params_cannot_be_set_but_it_can_be_removed_and_restored(reg):
    text = canonical_with_missing_type(reg)
    g = ff.loads(text, registry=reg)
    with pytest.raises(ParamError, match="not installed"):
        g.set_param("s", "factor", 2.0)
    stack = c.UndoStack(g)
    stack.push(c.RemoveNode("s"))
    assert "s" not in g and g.groups["grp"].nodes == ("a",)
    stack.undo()
    assert ff.dumps(g) == text
    assert ff.dumps(g.copy()) == text


def test_once_installed_it_is_a_real_node_again(reg):
    text = canonical_with_missing_type(reg).replace('"survey.rescale"', '"demo.scale"').replace(
        '"type_version": 7', '"type_version": 2')
    d = json.loads(text)
    d["nodes"][1]["params"] = {"factor": 3.0}
    g = ff.loads(json.dumps(d), registry=reg)
    assert g.node("s").placeholder_for is None
    assert Evaluator(g).evaluate(["c"])["c"].status == "ok"


def test_a_placeholder_inside_a_subgraph_names_the_missing_type(reg, tmp_path):
    (tmp_path / "inner.json").write_text(canonical_with_missing_type(reg), encoding="utf-8")
    outer = ff.loads(json.dumps({
        "format": "hyparflow-graph", "version": 2,
        "nodes": [{"id": "sub", "type": "graph.subgraph", "type_version": 1, "params": {"path": "inner.json"}}],
    }), registry=reg, base_dir=tmp_path)
    st = Evaluator(outer).evaluate()["sub"]
    assert st.status == "error" and "node type 'survey.rescale' is not installed" in st.messages[0]


# -- the command line -----------------------------------------------------------------------
@pytest.fixture
def graph_path(reg, tmp_path, monkeypatch):
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "demo_nodes:register")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(FIXTURES), os.environ.get("PYTHONPATH", "")]))
    path = tmp_path / "g.json"
    path.write_text(canonical_with_missing_type(reg), encoding="utf-8")
    return path


def test_run_reports_it_like_any_failed_node(graph_path, tmp_path, capsys):
    code = cli.main(["run", str(graph_path), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 1, err
    assert "s (survey.rescale): node type 'survey.rescale' is not installed" in out
    assert any(ln.startswith("error") and " s " in ln for ln in out.splitlines())
    assert "Traceback" not in out + err


def test_inspect_shows_it(graph_path, capsys):
    assert cli.main(["inspect", str(graph_path)]) == 0
    out = capsys.readouterr().out
    assert "  s  survey.rescale  [not installed]" in out
    assert "error: node type 'survey.rescale' is not installed" in out
    assert "factor = 3.0  (s.factor, unknown)" in out
    assert cli.main(["inspect", str(graph_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    node = next(n for n in info["nodes"] if n["id"] == "s")
    assert node["installed"] is False and node["type"] == "survey.rescale"
