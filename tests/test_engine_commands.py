"""Undo commands: exact round trips, merging of drags, clean marker, atomic compounds."""
from __future__ import annotations

import copy

import pytest

from graph_engine import (
    AddLink,
    AddNode,
    Compound,
    Graph,
    In,
    LinkError,
    MoveNodes,
    Node,
    Out,
    Param,
    ParamError,
    Registry,
    RemoveLink,
    RemoveNode,
    SetBypass,
    SetParam,
    SetPreview,
    UndoStack,
)


class Number(Node):
    type_id = "t.number"
    params = (Param("value", "float", 1.0, max=100.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value):
        return {"value": value}


class Add(Node):
    type_id = "t.add"
    inputs = (In("a", "float"), In("b", "float", optional=True, default=0.0))
    params = (Param("k", "float", 0.0), Param("where", "vector", [0, 0, 0]))
    outputs = (Out("value", "float"),)

    def compute(self, ctx, a, b, k, where):
        return {"value": a + b + k}


@pytest.fixture
def g():
    r = Registry()
    r.register(Number)
    r.register(Add)
    return Graph(r)


def picture(g: Graph):
    """Everything undo must restore, order included."""
    return (
        [
            (n, g.node(n).type_id, copy.deepcopy(g.node(n).params), g.node(n).pos, g.node(n).preview, g.node(n).bypass)
            for n in g.node_ids()
        ],
        [(lk.src, lk.dst) for lk in g.links()],
        list(g.inputs.items()),
        list(g.outputs.items()),
    )


def test_round_trip_restores_the_exact_graph(g):
    stack = UndoStack(g)
    steps = [
        AddNode("t.number", "n1", params={"value": 2.0}, pos=(0, 0)),
        AddNode("t.number", "n2", pos=(0, 100)),
        AddNode("t.add", "a", pos=(200, 0)),
        AddNode("t.add", None, pos=(400, 0)),  # auto id, kept on redo
        AddLink("n1.value", "a.a"),
        AddLink("n2.value", "a.b"),
        AddLink("a.value", "add1.a"),
        AddLink("n2.value", "a.k"),
        SetParam("a", "where", [1, 2, 3]),
        MoveNodes({"a": (210, 5), "n1": (-10, 0)}),
        SetBypass("a", True),
        SetPreview("n2", False),
        AddLink("n1.value", "a.b", replace=True),
        RemoveLink("a.k"),
        AddLink("n0.value", "add1.b"),
        RemoveNode("a"),  # the middle node: takes three links with it
        RemoveNode("n0"),  # takes a graph input and a link with it
    ]
    g.add_node("t.number", "n0")
    g.set_input("v", "n0.value")
    pictures = [picture(g)]
    for cmd in steps:
        stack.push(cmd)
        pictures.append(picture(g))
    assert picture(g)[1] == [] and g.node_ids() == ["n1", "n2", "add1"] and g.inputs == {}
    for expected in reversed(pictures[:-1]):
        stack.undo()
        assert picture(g) == expected
    assert not stack.can_undo
    for expected in pictures[1:]:
        stack.redo()
        assert picture(g) == expected
    assert not stack.can_redo


def test_remove_node_restores_io_and_position(g):
    for nid in ("x", "y", "z"):
        g.add_node("t.number", nid)
    g.add_node("t.add", "a")
    g.link("y.value", "a.a")
    g.set_input("p", "x.value")
    g.set_input("q", "y.value")
    g.set_input("r", "z.value")
    g.set_output("out", "y.value")
    before = picture(g)
    stack = UndoStack(g)
    stack.push(RemoveNode("y"))
    assert g.inputs == {"p": "x.value", "r": "z.value"} and g.outputs == {}
    stack.undo()
    assert picture(g) == before


def test_slider_drag_merges_into_one_step(g):
    g.add_node("t.number", "n")
    stack = UndoStack(g)
    for v in (1.5, 2.5, 3.5):
        stack.push(SetParam("n", "value", v, merge_key="drag"))
    stack.push(SetParam("n", "value", 9.0, merge_key="drag-2"))  # a new drag
    assert len(stack) == 2
    stack.undo()
    assert g.node("n").params["value"] == 3.5
    stack.undo()
    assert g.node("n").params["value"] == 1.0
    stack.push(SetParam("n", "value", 4.0))
    stack.push(SetParam("n", "value", 5.0))  # no merge key: separate steps
    assert len(stack) == 2 and not stack.can_redo


def test_multi_node_move_merges(g):
    g.add_node("t.number", "a", pos=(0, 0))
    g.add_node("t.number", "b", pos=(10, 0))
    stack = UndoStack(g)
    for dx in (1, 2, 3):
        stack.push(MoveNodes({"a": (dx, 0), "b": (10 + dx, 0)}, merge_key="drag"))
    stack.push(MoveNodes({"a": (50, 50)}, merge_key="drag"))  # other selection: no merge
    assert len(stack) == 2 and stack.undo_text == "Move 1 node"
    stack.undo()
    stack.undo()
    assert (g.node("a").pos, g.node("b").pos) == ((0.0, 0.0), (10.0, 0.0))


def test_clean_marker_and_no_merge_across_it(g):
    g.add_node("t.number", "n")
    stack = UndoStack(g)
    changes = []
    stack.events.connect("changed", lambda: changes.append(stack.index))
    assert stack.is_clean
    stack.push(SetParam("n", "value", 2.0, merge_key="d"))
    stack.set_clean()
    stack.push(SetParam("n", "value", 3.0, merge_key="d"))  # must stay a separate step
    assert len(stack) == 2 and not stack.is_clean
    stack.undo()
    assert stack.is_clean and g.node("n").params["value"] == 2.0
    stack.undo()
    assert not stack.is_clean
    stack.push(SetParam("n", "value", 7.0))  # the clean state is no longer reachable
    assert not stack.is_clean and changes


def test_failed_command_is_not_recorded(g):
    g.add_node("t.number", "n")
    g.add_node("t.add", "a")
    stack = UndoStack(g)
    with pytest.raises(ParamError, match="must be <= 100.0"):
        stack.push(SetParam("n", "value", 1e6))
    with pytest.raises(LinkError):
        stack.push(AddLink("a.value", "a.a"))
    assert len(stack) == 0


def test_compound_is_all_or_nothing(g):
    g.add_node("t.number", "n")
    g.add_node("t.add", "a")
    before = picture(g)
    stack = UndoStack(g)
    bad = Compound("Wire up", [AddLink("n.value", "a.a"), SetParam("a", "k", 2.0), AddLink("a.value", "n.value")])
    with pytest.raises(LinkError):
        stack.push(bad)
    assert picture(g) == before and len(stack) == 0
    stack.push(Compound("Wire up", [AddLink("n.value", "a.a"), SetParam("a", "k", 2.0)]))
    after = picture(g)
    stack.undo()
    assert picture(g) == before
    stack.redo()
    assert picture(g) == after and stack.undo_text == "Wire up"


def test_limit_drops_oldest(g):
    g.add_node("t.number", "n")
    stack = UndoStack(g, limit=3)
    for v in range(5):
        stack.push(SetParam("n", "value", float(v)))
    assert len(stack) == 3
    for _ in range(5):
        stack.undo()
    assert g.node("n").params["value"] == 1.0


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_IDS = ["n1", "n2", "a1", "a2", "a3"]
_op = st.one_of(
    st.tuples(st.just("add"), st.sampled_from(_IDS), st.floats(-5, 5, allow_nan=False)),
    st.tuples(st.just("remove"), st.sampled_from(_IDS)),
    st.tuples(st.just("link"), st.sampled_from(_IDS), st.sampled_from(_IDS), st.sampled_from(["a", "b", "k"]),
              st.booleans()),
    st.tuples(st.just("unlink"), st.sampled_from(_IDS), st.sampled_from(["a", "b", "k"])),
    st.tuples(st.just("set"), st.sampled_from(_IDS), st.floats(-5, 5, allow_nan=False), st.booleans()),
    st.tuples(st.just("move"), st.lists(st.sampled_from(_IDS), min_size=1, max_size=3, unique=True),
              st.integers(-50, 50), st.booleans()),
    st.tuples(st.just("bypass"), st.sampled_from(_IDS), st.booleans()),
)


def _command(op, g):
    kind = op[0]
    if kind == "add":
        nid = op[1]
        name = "value" if nid.startswith("n") else "k"
        return AddNode("t.number" if nid.startswith("n") else "t.add", nid, params={name: op[2]})
    if kind == "remove":
        return RemoveNode(op[1])
    if kind == "link":
        return AddLink(f"{op[1]}.value", f"{op[2]}.{op[3]}", replace=op[4])
    if kind == "unlink":
        return RemoveLink(f"{op[1]}.{op[2]}")
    if kind == "set":
        name = "value" if op[1].startswith("n") else "k"
        return SetParam(op[1], name, op[2], merge_key="drag" if op[3] else None)
    if kind == "move":
        return MoveNodes({k: (op[2], -op[2]) for k in op[1]}, merge_key="m" if op[3] else None)
    return SetBypass(op[1], op[2])


@settings(max_examples=40, deadline=None)
@given(st.lists(_op, min_size=1, max_size=25))
def test_any_edit_sequence_undoes_and_redoes_exactly(ops):
    r = Registry()
    r.register(Number)
    r.register(Add)
    g = Graph(r)
    stack = UndoStack(g)
    start = picture(g)
    for op in ops:
        try:
            stack.push(_command(op, g))
        except (KeyError, ValueError):  # refused edits (unknown node, taken id, bad link) leave no trace
            pass
    end = picture(g)
    while stack.can_undo:
        stack.undo()
    assert picture(g) == start
    while stack.can_redo:
        stack.redo()
    assert picture(g) == end
