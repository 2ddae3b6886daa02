"""Graph model: ids, typed links, cycles, topology functions, registry, events."""
from __future__ import annotations

import networkx as nx
import pytest

from graph_engine import (
    Events,
    Graph,
    In,
    LinkError,
    Node,
    Out,
    Param,
    ParamError,
    PortType,
    Registry,
    find_cycle,
    register_port_type,
)

NET = register_port_type(PortType("test_net"))
SPECIAL_NET = register_port_type(PortType("test_special_net", parents=("test_net",)))


class Number(Node):
    type_id = "t.number"
    params = (Param("value", "float", 1.0, min=-100.0, max=100.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value):
        return {"value": value}


class Count(Node):
    type_id = "t.count"
    params = (Param("n", "int", 3, min=0),)
    outputs = (Out("n", "int"),)

    def compute(self, ctx, n):
        return {"n": n}


class Add(Node):
    type_id = "t.add"
    inputs = (In("a", "float"), In("b", "float", optional=True, default=0.0))
    params = (Param("k", "float", 0.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, a, b, k):
        return {"value": a + b + k}


class Text(Node):
    type_id = "t.text"
    params = (Param("text", "str", "hi"),)
    outputs = (Out("text", "str"),)

    def compute(self, ctx, text):
        return {"text": text}


class MakeSpecial(Node):
    type_id = "t.make_special"
    outputs = (Out("net", SPECIAL_NET),)

    def compute(self, ctx):
        return {"net": "special"}


class UseNet(Node):
    type_id = "t.use_net"
    inputs = (In("net", NET),)
    outputs = (Out("net", NET),)

    def compute(self, ctx, net):
        return {"net": net}


@pytest.fixture
def reg():
    r = Registry()
    for cls in (Number, Count, Add, Text, MakeSpecial, UseNet):
        r.register(cls)
    return r


@pytest.fixture
def g(reg):
    return Graph(reg)


def test_ids_order_and_params(g):
    a = g.add_node("t.add")
    b = g.add_node("t.add", params={"k": 2})
    n = g.add_node("t.number", "num", pos=(10, 20))
    assert (a, b, n) == ("add1", "add2", "num")
    assert g.node_ids() == ["add1", "add2", "num"]
    assert g.node("add2").params == {"k": 2.0} and isinstance(g.node("add2").params["k"], float)
    assert g.node("num").pos == (10.0, 20.0)
    with pytest.raises(ValueError, match="already taken"):
        g.add_node("t.add", "num")
    with pytest.raises(ValueError, match="not an identifier"):
        g.add_node("t.add", "a.b")
    with pytest.raises(ParamError, match=r"has no param 'kk'"):
        g.add_node("t.add", params={"kk": 1})
    with pytest.raises(KeyError, match="did you mean 't.add'"):
        g.add_node("t.ad")


def test_set_param_validates_and_names_value(g):
    n = g.add_node("t.number")
    with pytest.raises(ParamError, match=r"param 'value': must be <= 100.0, got 1000"):
        g.set_param(n, "value", 1000)
    assert g.node(n).params["value"] == 1.0
    assert g.set_param(n, "value", 5) == 5.0
    with pytest.raises(ParamError, match="has no param 'nope'"):
        g.set_param(n, "nope", 1)


def test_incompatible_link_names_both_ports_and_types(g):
    t = g.add_node("t.text")
    a = g.add_node("t.add")
    with pytest.raises(LinkError) as e:
        g.link(f"{t}.text", f"{a}.a")
    msg = str(e.value)
    assert "text1.text (str)" in msg and "add1.a (float)" in msg
    assert g.links() == []


def test_int_to_float_cast_and_subtype_accepted(g):
    c = g.add_node("t.count")
    a = g.add_node("t.add")
    g.link(f"{c}.n", f"{a}.a")  # int casts to float
    n = g.add_node("t.number")
    with pytest.raises(LinkError, match=r"'float' output cannot feed a 'int' input"):
        g.link(f"{n}.value", f"{c}.n")  # float does not narrow to int
    s = g.add_node("t.make_special")
    u = g.add_node("t.use_net")
    g.link(f"{s}.net", f"{u}.net")  # subtype feeds its parent
    u2 = g.add_node("t.use_net")
    s2 = g.add_node("t.make_special")
    assert [lk.dst for lk in g.links()] == ["add1.a", "use_net1.net"]
    with pytest.raises(LinkError, match="has no input"):
        g.link(f"{u2}.net", f"{s2}.net")  # make_special has no inputs at all


def test_one_link_per_input_many_per_output(g):
    n = g.add_node("t.number")
    m = g.add_node("t.number")
    a, b = g.add_node("t.add"), g.add_node("t.add")
    g.link(f"{n}.value", f"{a}.a")
    g.link(f"{n}.value", f"{b}.a")
    g.link(f"{n}.value", f"{a}.k")  # a param is a port too
    with pytest.raises(LinkError, match="already linked from number1.value"):
        g.link(f"{m}.value", f"{a}.a")
    g.link(f"{m}.value", f"{a}.a", replace=True)
    assert g.link_to(f"{a}.a").src == "number2.value"
    assert [lk.dst for lk in g.links()] == ["add1.a", "add2.a", "add1.k"]  # replaced in place
    assert g.unlink(f"{a}.a").src == "number2.value"
    assert g.unlink(f"{a}.a") is None


def test_cycle_refused_with_chain(g):
    a, b, c = g.add_node("t.add"), g.add_node("t.add"), g.add_node("t.add")
    g.link(f"{a}.value", f"{b}.a")
    g.link(f"{b}.value", f"{c}.a")
    with pytest.raises(LinkError, match="close the cycle add3 -> add1 -> add2 -> add3"):
        g.link(f"{c}.value", f"{a}.a")
    with pytest.raises(LinkError, match="cycle add1 -> add1"):
        g.link(f"{a}.value", f"{a}.b")
    assert find_cycle(g.nx) is None and len(g.links()) == 2


def test_endpoints_checked(g):
    a = g.add_node("t.add")
    for bad in ("add1", "add1.a.b", ".a", "nope.value"):
        with pytest.raises(LinkError):
            g.link(bad, f"{a}.a")
    with pytest.raises(LinkError, match="has no output 'val'"):
        g.link(f"{a}.val", f"{a}.a")


def test_topology_functions(g):
    n = g.add_node("t.number")
    a, b, c = g.add_node("t.add"), g.add_node("t.add"), g.add_node("t.add")
    g.link(f"{n}.value", f"{b}.a")
    g.link(f"{b}.value", f"{c}.a")
    g.link(f"{a}.value", f"{c}.b")
    assert g.upstream(c) == {n, a, b}
    assert g.downstream(n) == {b, c}
    assert g.evaluation_order([c]) == [n, a, b, c]
    assert g.evaluation_order([b]) == [n, b]
    assert g.evaluation_order() == [n, a, b, c]
    assert find_cycle(nx.DiGraph([("x", "y"), ("y", "x")])) == ["x", "y", "x"]


def test_remove_node_removes_links_first_and_io(g):
    n = g.add_node("t.number")
    a = g.add_node("t.add")
    g.link(f"{n}.value", f"{a}.a")
    g.set_input("v", f"{n}.value")
    g.set_output("out", f"{a}.value")
    seen = []
    g.events.connect("link_removed", lambda src, dst: seen.append(("link_removed", dst)))
    g.events.connect("node_removed", lambda node_id: seen.append(("node_removed", node_id)))
    g.remove_node(n)
    assert seen == [("link_removed", "add1.a"), ("node_removed", "number1")]
    assert g.inputs == {} and g.outputs == {"out": "add1.value"}
    assert n not in g.nx and g.links() == []


def test_graph_events(g):
    log = []
    g.events.connect_all(lambda name, payload: log.append((name, payload)))
    n = g.add_node("t.number")
    a = g.add_node("t.add")
    g.link(f"{n}.value", f"{a}.a")
    g.set_param(n, "value", 2.0)
    g.set_param(n, "value", 2.0)  # unchanged: no event
    g.move_node(a, (5, 6))
    g.set_bypass(a, True)
    g.unlink(f"{a}.a")
    names = [name for name, _ in log]
    assert names == [
        "node_added", "node_added", "link_added", "param_changed", "node_moved", "flags_changed", "link_removed",
    ]
    assert log[2][1] == {"src": "number1.value", "dst": "add1.a"}
    assert log[3][1] == {"node_id": "number1", "name": "value", "value": 2.0}
    with pytest.raises(KeyError, match="unknown event"):
        g.events.connect("node_add", print)


def test_event_callback_errors_are_logged_not_raised(caplog):
    ev = Events()
    hits = []

    def bad(node_id):
        raise RuntimeError("view broke")

    ev.connect("node_added", bad)
    off = ev.connect("node_added", lambda node_id: hits.append(node_id))
    ev.emit("node_added", node_id="a")
    off()
    ev.emit("node_added", node_id="b")
    assert hits == ["a"] and "view broke" in caplog.text


def test_copy_is_independent(g):
    n = g.add_node("t.number")
    a = g.add_node("t.add")
    g.link(f"{n}.value", f"{a}.a")
    h = g.copy()
    h.set_param(n, "value", 7.0)
    h.unlink(f"{a}.a")
    assert g.node(n).params["value"] == 1.0 and len(g.links()) == 1
    assert h.node_ids() == g.node_ids()


def test_registry_rules():
    r = Registry()
    r.register(Number)
    r.register(Number)  # same class again: fine

    class Other(Node):
        type_id = "t.number"

    with pytest.raises(ValueError, match="already registered"):
        r.register(Other)
    assert "graph.subgraph" in r and list(r) == sorted(r)
    assert r.closest("t.numbr") == ["t.number"]


def test_registry_migrations_chain():
    r = Registry(builtins=False)

    class V3(Node):
        type_id = "t.v3"
        version = 3
        params = (Param("size", "float", 1.0),)

    r.register(V3)
    r.register_migration("t.v3", 1, lambda p: {"edge": p["e"]})
    r.register_migration("t.v3", 2, lambda p: {"size": p["edge"] * 2})
    assert r.migrate("t.v3", 1, {"e": 1.5}) == {"size": 3.0}
    from graph_engine import MigrationError

    with pytest.raises(MigrationError, match="newer than the installed version 3"):
        r.migrate("t.v3", 4, {})
    r2 = Registry(builtins=False)
    r2.register(V3)
    with pytest.raises(MigrationError, match="no migration from version 2 to 3"):
        r2.migrate("t.v3", 2, {})


def test_entry_points_loaded_once_and_failures_recorded(monkeypatch):
    import importlib.metadata as md

    calls = []

    class EP:
        def __init__(self, name, fn):
            self.name, self.value, self._fn = name, f"pkg:{name}", fn

        def load(self):
            return self._fn

    def good(registry):
        calls.append("good")
        registry.register(Count)

    def bad(registry):
        raise ImportError("missing dependency")

    monkeypatch.setattr(md, "entry_points", lambda group: [EP("good", good), EP("bad", bad)])
    r = Registry()
    assert r.load_entry_points("test.group") == ["good"]
    assert r.load_entry_points("test.group") == []
    assert calls == ["good"] and "t.count" in r
    assert "missing dependency" in r.load_errors[0]
