"""Subgraph nodes: a graph file's inputs/outputs become ports; relative paths; self-inclusion refused."""
from __future__ import annotations

import json

import pytest

from graph_engine import (
    AddLink,
    Evaluator,
    Graph,
    In,
    Node,
    Out,
    Param,
    Registry,
    SetParam,
    UndoStack,
    load,
)


class Number(Node):
    type_id = "t.number"
    params = (Param("value", "float", 1.0, min=-1000.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value):
        return {"value": value}


class Add(Node):
    type_id = "t.add"
    inputs = (In("a", "float"), In("b", "float", optional=True, default=0.0))
    params = (Param("k", "float", 0.0),)
    outputs = (Out("value", "float"),)
    calls = 0

    def compute(self, ctx, a, b, k):
        Add.calls += 1
        if a < 0:
            ctx.warn(f"input 'a': negative {a}")
        return {"value": a + b + k}


@pytest.fixture
def reg():
    r = Registry()
    r.register(Number)
    r.register(Add)
    return r


def write_graph(path, nodes, links=(), inputs=None, outputs=None):
    doc = {
        "format": "hyparflow-graph",
        "version": 1,
        "nodes": [{"id": i, "type": t, "type_version": 1, "params": p} for i, t, p in nodes],
        "links": [{"from": a, "to": b} for a, b in links],
        "inputs": inputs or {},
        "outputs": outputs or {},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def inner(tmp_path):
    """parts/inner.json: sum = x + 1 (+ offset), with x and offset as graph inputs."""
    return write_graph(
        tmp_path / "parts" / "inner.json",
        [("x", "t.number", {"value": 2.0}), ("plus", "t.add", {"k": 1.0})],
        [("x.value", "plus.a")],
        inputs={"x": "x.value", "offset": "plus.k"},
        outputs={"sum": "plus.value"},
    )


def test_ports_come_from_the_file(reg, tmp_path, inner):
    g = Graph(reg, base_dir=tmp_path)
    s = g.add_node("graph.subgraph", "sub", params={"path": "parts/inner.json"})
    assert list(g.input_ports(s)) == ["path", "x", "offset"]
    assert {k: t.name for k, t in g.output_ports(s).items()} == {"sum": "float"}
    assert g.node(s).params == {"path": "parts/inner.json", "x": 2.0, "offset": 1.0}
    assert g.param_spec(s, "x").min == -1000.0  # the inner param's range comes along
    ev = Evaluator(g)
    assert ev.evaluate()["sub"].status == "ok" and ev.value("sub", "sum") == 3.0
    g.set_param(s, "x", 10.0)
    ev.evaluate()
    assert ev.value("sub", "sum") == 11.0
    g.add_node("t.number", "n", params={"value": -5.0})
    g.link("n.value", "sub.x")  # a param of the subgraph is a port too
    st = ev.evaluate()["sub"]
    assert ev.value("sub", "sum") == -4.0
    assert st.status == "warning" and st.messages == ["inner node 'plus': input 'a': negative -5.0"]
    g.add_node("t.add", "after")
    g.link("sub.sum", "after.a")
    ev.evaluate()
    assert ev.value("after", "value") == -4.0


def test_paths_are_relative_to_the_including_file(reg, tmp_path, inner):
    # a file in parts/ including a file next to it, included from the top folder
    write_graph(
        tmp_path / "parts" / "wrap.json",
        [("s", "graph.subgraph", {"path": "inner.json", "x": 5.0})],
        inputs={"y": "s.x"},
        outputs={"out": "s.sum"},
    )
    top = write_graph(tmp_path / "top.json", [("w", "graph.subgraph", {"path": "parts/wrap.json", "y": 7.0})])
    g = load(top, registry=reg)
    ev = Evaluator(g)
    assert ev.evaluate()["w"].status == "ok"
    assert ev.value("w", "out") == 8.0


def test_same_subgraph_twice_computes_once(reg, tmp_path, inner):
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "s1", params={"path": "parts/inner.json"})
    g.add_node("graph.subgraph", "s2", params={"path": "parts/inner.json"})
    Add.calls = 0
    ev = Evaluator(g)
    states = ev.evaluate()
    assert Add.calls == 1 and states["s2"].cached
    assert ev.value("s1", "sum") == ev.value("s2", "sum") == 3.0


@pytest.mark.parametrize("indirect", [False, True])
def test_self_inclusion_is_refused_naming_the_chain(reg, tmp_path, indirect):
    if indirect:
        write_graph(tmp_path / "a.json", [("inc", "graph.subgraph", {"path": "b.json"})], outputs={})
        write_graph(tmp_path / "b.json", [("inc", "graph.subgraph", {"path": "a.json"})], outputs={})
        chain = "b.json -> a.json -> b.json"
    else:
        write_graph(tmp_path / "a.json", [("inc", "graph.subgraph", {"path": "a.json"})])
        chain = "a.json -> a.json"
    g = load(tmp_path / "a.json", registry=reg)
    err = g.signature("inc").error
    assert err is not None and "includes itself" in err and chain in err
    st = Evaluator(g).evaluate()["inc"]
    assert st.status == "error" and chain in st.messages[0]


def test_an_input_on_a_linked_inner_param_is_refused(reg, tmp_path):
    # the inner link overrides the param: the subgraph's param of that name would do nothing
    write_graph(tmp_path / "inner.json", [("n", "t.number", {}), ("plus", "t.add", {})], [("n.value", "plus.k")],
                inputs={"k": "plus.k"}, outputs={"sum": "plus.value"})
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "s", params={"path": "inner.json"})
    assert g.signature("s").error == ("param 'path': 'inner.json' declares the input 'k' on plus.k, "
                                      "which is linked from n.value, so a value set here would be ignored")


def test_missing_file_is_a_node_error_not_an_exception(reg, tmp_path):
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "s", params={"path": "nope.json"})
    st = Evaluator(g).evaluate()["s"]
    assert st.status == "error" and "graph file 'nope.json' not found" in st.messages[0]


def test_a_folder_or_device_is_refused_without_reading_it(reg, tmp_path, monkeypatch):
    import os

    (tmp_path / "parts").mkdir()
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "s", params={"path": "parts"})
    st = Evaluator(g).evaluate()["s"]
    assert st.status == "error" and st.messages[0].startswith("param 'path': 'parts' is not a graph file but a folder")
    if os.path.exists("/dev/zero"):  # endless: reading it would exhaust memory
        import pathlib

        from graph_engine import subgraph

        def no_read(*args, **kw):
            raise AssertionError(f"read {args[0]!r}")

        monkeypatch.setattr(subgraph, "open", no_read, raising=False)
        monkeypatch.setattr(pathlib.Path, "read_bytes", no_read)
        g.set_param("s", "path", "/dev/zero")
        assert g.signature("s").error.startswith("param 'path': '/dev/zero' is not a graph file but a device")


def test_changing_path_changes_ports_and_undo_restores(reg, tmp_path, inner):
    write_graph(
        tmp_path / "other.json",
        [("n", "t.number", {})],
        inputs={"v": "n.value"},
        outputs={"value": "n.value"},
    )
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("t.number", "src", params={"value": 4.0})
    g.add_node("graph.subgraph", "sub", params={"path": "parts/inner.json", "offset": 3.0})
    g.add_node("t.add", "after")
    stack = UndoStack(g)
    stack.push(AddLink("src.value", "sub.x"))
    stack.push(AddLink("sub.sum", "after.a"))
    changed = []
    g.events.connect("signature_changed", lambda node_id: changed.append(node_id))
    before = ([(lk.src, lk.dst) for lk in g.links()], dict(g.node("sub").params))
    stack.push(SetParam("sub", "path", "other.json"))
    assert changed == ["sub"] and g.links() == []  # neither port exists any more
    assert list(g.input_ports("sub")) == ["path", "v"] and list(g.output_ports("sub")) == ["value"]
    stack.undo()
    assert ([(lk.src, lk.dst) for lk in g.links()], dict(g.node("sub").params)) == before
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value("after", "value") == 7.0  # x = 4 (linked) + offset 3


def test_file_edited_after_loading_keeps_ports_and_results_consistent(reg, tmp_path, inner):
    import os

    g = Graph(reg, base_dir=tmp_path)
    g.add_node("graph.subgraph", "sub", params={"path": "parts/inner.json"})
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value("sub", "sum") == 3.0
    write_graph(
        inner,
        [("x", "t.number", {"value": 2.0}), ("plus", "t.add", {"k": 100.0})],
        [("x.value", "plus.a")],
        inputs={"x": "x.value", "offset": "plus.k"},
        outputs={"sum": "plus.value", "extra": "x.value"},
    )
    st = os.stat(inner)
    os.utime(inner, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    g.set_param("sub", "x", 4.0)
    ev.evaluate()
    assert ev.value("sub", "sum") == 5.0  # still the version the ports were read from
    assert g.refresh_signatures() == ["sub"]
    assert "extra" in g.output_ports("sub")
    ev.evaluate()
    assert ev.value("sub", "extra") == 4.0 and ev.value("sub", "sum") == 5.0  # offset param kept at 1.0


def test_an_edit_further_down_the_chain_is_picked_up(reg, tmp_path, inner):
    import os

    def bump(path):  # a second edit within the file system's time resolution still counts
        st = os.stat(path)
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))

    write_graph(tmp_path / "parts" / "wrap.json", [("s", "graph.subgraph", {"path": "inner.json"})],
                inputs={"y": "s.x"}, outputs={"out": "s.sum"})
    write_graph(tmp_path / "parts" / "other.json", [("s", "graph.subgraph", {"path": "later.json"})],
                outputs={})
    top = write_graph(tmp_path / "top.json", [("w", "graph.subgraph", {"path": "parts/wrap.json"}),
                                              ("o", "graph.subgraph", {"path": "parts/other.json"})])
    g = load(top, registry=reg)
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value("w", "out") == 3.0  # 2 + 1
    write_graph(inner, [("x", "t.number", {"value": 2.0}), ("plus", "t.add", {"k": 40.0})],
                [("x.value", "plus.a")], inputs={"x": "x.value", "offset": "plus.k"}, outputs={"sum": "plus.value"})
    bump(inner)
    assert g.refresh_signatures() == ["w"]  # wrap.json itself did not change; the file it includes did
    ev.evaluate()
    assert ev.value("w", "out") == 42.0
    again = Evaluator(load(top, registry=reg))
    again.evaluate()
    assert again.value("w", "out") == 42.0
    # a missing file further down that appears later counts as a change too
    write_graph(tmp_path / "parts" / "later.json", [("n", "t.number", {"value": 5.0})], outputs={"v": "n.value"})
    assert g.refresh_signatures() == ["o"]
