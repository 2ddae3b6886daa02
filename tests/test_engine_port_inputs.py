"""Graph inputs that name input ports: a value for an unlinked port, from Graph.set, --set, sweeps and subgraphs."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from graph_engine import Evaluator, Graph, In, Node, Out, Param, Registry, cli
from graph_engine.fileformat import GraphFileError, dumps, loads
from graph_engine.graph import EvaluationError
from graph_engine.node import ParamError
from graph_engine.sweep import SweepError, SweepOptions, json_input, resolve_input, sweep
from graph_engine.types import PortType, register_port_type

FIXTURES = Path(__file__).parent / "fixtures"
BLOB = register_port_type(PortType("test_blob", doc="a value JSON cannot write"))


class Total(Node):
    """value = sum(x) * w, counting its computes."""

    type_id = "t.total"
    inputs = (In("x", "any"), In("w", "float", optional=True, default=1.0), In("blob", BLOB, optional=True))
    params = (Param("k", "float", 0.0),)
    outputs = (Out("value", "float", unit="m"),)
    calls = 0

    def compute(self, ctx, x, w, blob, k):
        Total.calls += 1
        return {"value": float(np.sum(x)) * w + k + (blob.size if blob is not None else 0)}


class Source(Node):
    type_id = "t.source"
    params = (Param("v", "float", 2.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, v):
        return {"value": v}


class Blob:
    def __init__(self, size):
        self.size = size


@pytest.fixture
def reg():
    r = Registry()
    r.register(Total)
    r.register(Source)
    return r


def graph(reg) -> Graph:
    g = Graph(reg)
    g.add_node("t.total", "tot")
    g.set_input("target", "tot.x")
    g.set_input("weight", "tot.w")
    g.set_input("blob", "tot.blob")
    g.set_output("value", "tot.value")
    return g


def test_a_port_input_gives_an_unlinked_port_its_value(reg):
    g = graph(reg)
    with pytest.raises(EvaluationError, match="input 'x' is not connected and graph input 'target' gives it no "
                                              "value"):
        g.evaluate()
    g.set(target=np.arange(4.0))
    assert g.evaluate() == {"value": 6.0}
    calls = Total.calls
    g.set(target=np.arange(4.0))  # equal content, another array: the cache answers
    assert g.evaluate() == {"value": 6.0} and Total.calls == calls
    g.set(weight=2)  # an int for a float port: validated and cast like a param
    assert g.evaluate() == {"value": 12.0} and Total.calls == calls + 1
    assert g.node("tot").port_values["w"] == 2.0 and type(g.node("tot").port_values["w"]) is float
    g.set(weight=1.0)
    g.evaluate()
    g.set(weight=2.0)  # back to a value seen before: from the cache
    assert g.evaluate() == {"value": 12.0} and Total.calls == calls + 2
    g.set({"tot.x": [1.0, 2.0]})  # a node.port key works like a node.param one
    assert g.evaluate() == {"value": 6.0}
    g.set(target=None)  # taken away: unconnected again
    with pytest.raises(EvaluationError, match="is not connected"):
        g.evaluate()
    g.set(target=[5.0], weight=None)  # the optional port's default again
    assert g.evaluate() == {"value": 5.0}


def test_values_are_checked_by_the_port_type_where_the_engine_can(reg):
    g = graph(reg)
    with pytest.raises(ParamError, match=r"node 'tot': input 'w': expected a number \(float\), got 'heavy'"):
        g.set(weight="heavy")
    with pytest.raises(ParamError, match="expected a finite number"):
        g.set(weight=float("nan"))
    g.set(blob=Blob(3), target=[1.0])  # a type of its own: the node checks it
    assert g.evaluate() == {"value": 4.0}
    with pytest.raises(KeyError, match="no graph input 'nope'"):
        g.set(nope=1)
    with pytest.raises(ParamError, match="has no param 'nope'"):
        g.set({"tot.nope": 1})
    assert g.json_refusal("tot", "blob").startswith("tot.blob is an input port of type 'test_blob', which takes "
                                                    "no value written as JSON")
    assert g.json_refusal("tot", "x") is None and g.json_refusal("tot", "w") is None
    assert g.json_refusal("tot", "k") is None  # a param


def test_the_file_format_reads_and_writes_port_inputs(reg):
    g = graph(reg)
    g.set(target=[1.0, 2.0])  # a value given is never saved
    text = dumps(g)
    doc = json.loads(text)
    assert doc["inputs"] == {"blob": "tot.blob", "target": "tot.x", "weight": "tot.w"}
    assert "port_values" not in text and "[1.0, 2.0]" not in text
    g2 = loads(text, registry=reg)
    assert g2.inputs == g.inputs and g2.node("tot").port_values == {}
    assert dumps(g2) == text
    doc["inputs"]["bad"] = "tot.nothing"
    with pytest.raises(GraphFileError) as err:
        loads(json.dumps(doc), registry=reg)
    assert ("field 'inputs.bad': expected a param or input port of 't.total' (one of ['k', 'x', 'w', 'blob']), "
            "found 'tot.nothing': no such param or input port") in str(err.value)


def test_sweeps_vary_a_port_and_refuse_what_json_cannot_write(reg, tmp_path):
    g = graph(reg)
    g.add_node("t.source", "src")
    g.set_input("offset", "tot.k")
    assert resolve_input(g, "weight") == ("tot", "w") and json_input(g, "tot.w") == ("tot", "w")
    with pytest.raises(SweepError, match="graph input 'blob': tot.blob is an input port of type 'test_blob'"):
        json_input(g, "blob")
    g.link("src.value", "tot.x")
    with pytest.raises(SweepError, match=r"'target' \(tot.x\) is linked from src.value"):
        resolve_input(g, "target")
    # a sweep over a float port: demo.add's port a
    sys.path.insert(0, str(FIXTURES))
    try:
        doc = {"format": "hyparflow-graph", "version": 2,
               "nodes": [{"id": "pts", "type": "demo.add", "type_version": 1, "params": {}}],
               "inputs": {"a": "pts.a"}, "outputs": {"sum": "pts.value"}}
        rows = sweep(json.dumps(doc), ["a=1:3:3", "pts.b=10:10:1"], SweepOptions(scheduler="inprocess",
                                                                               extra_nodes=["demo_nodes:register"]))
    finally:
        sys.path.remove(str(FIXTURES))
    assert [(r["a"], r["sum"], r["state"]) for r in rows] == [(1, 11.0, "ok"), (2, 12.0, "ok"), (3, 13.0, "ok")]


def test_the_command_line_sets_ports_and_refuses_json_for_a_mesh_port(tmp_path, capsys, monkeypatch):
    g = {"format": "hyparflow-graph", "version": 2,
         "nodes": [{"id": "surface", "type": "transform.lelievre", "type_version": 1, "params": {}},
                   {"id": "pts", "type": "demo.add", "type_version": 1, "params": {}}],
         "inputs": {"normals": "surface.normals", "a": "pts.a"}, "outputs": {"sum": "pts.value"}}
    path = tmp_path / "g.json"
    path.write_text(json.dumps(g))
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "demo_nodes:register")
    monkeypatch.syspath_prepend(str(FIXTURES))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--set", "normals=[[0, 0, 1]]"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err == ("hyparflow: error: --set normals: graph input 'normals': surface.normals is an input port of type "
                   "'translational_net', which takes no value written as JSON (text or a number); link it inside "
                   "the graph, include the graph as a subgraph, or serve it to Grasshopper (hyparflow serve)\n")
    code = cli.main(["inspect", str(path)])
    out, _ = capsys.readouterr()
    assert code == 0 and "  normals = None  (surface.normals, input port, translational_net)" in out
    g["nodes"] = g["nodes"][1:]
    g["inputs"] = {"a": "pts.a"}
    path.write_text(json.dumps(g))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--set", "a=2.5", "--set", "pts.b=1", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert json.loads(out)["outputs"] == {"sum": 3.5}
    code = cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--set", "a=[1]"])
    assert code == 2 and "--set a: node 'pts' (demo.add): node 'pts': input 'a': expected a number" in \
        capsys.readouterr().err


def test_a_subgraph_takes_a_port_input_as_a_port_of_its_own(reg, tmp_path):
    inner = graph(reg)
    inner.meta["title"] = "inner"
    (tmp_path / "inner.json").write_text(dumps(inner))
    outer = Graph(reg, base_dir=tmp_path)
    outer.add_node("t.source", "src", params={"v": 3.0})
    outer.add_node("graph.subgraph", "sub", params={"path": "inner.json"})
    ins = {i.name: i for i in outer.inputs_of("sub")}
    assert set(ins) == {"target", "weight", "blob"} and ins["target"].type.name == "any"
    assert not ins["target"].optional and ins["weight"].optional and ins["weight"].default == 1.0
    assert [o.unit for o in outer.outputs_of("sub")] == ["m"]  # the unit of the port it exposes
    ev = Evaluator(outer)
    assert "input 'target' is not connected" in ev.evaluate()["sub"].messages[0]
    outer.link("src.value", "sub.target")
    outer.set_input("w", "sub.weight")  # a port input on the subgraph's port: nested
    outer.set(w=4.0)
    ev.evaluate()
    assert ev.value("sub", "value") == 12.0
    # an input on a linked port is refused like one on a linked param
    inner.add_node("t.source", "s2")
    inner.link("s2.value", "tot.w")
    (tmp_path / "inner.json").write_text(dumps(inner))
    outer2 = load_outer(reg, tmp_path)
    err = outer2.signature("sub").error
    assert err == ("param 'path': 'inner.json' declares the input 'weight' on tot.w, which is linked from s2.value, "
                   "so a value set here would be ignored")


def load_outer(reg, tmp_path) -> Graph:
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "sub", params={"path": "inner.json"})
    return g
