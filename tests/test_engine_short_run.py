"""The common node's short run (through `_run_node`, like every node): the same states, events, warnings and
faults with and without observers, and after the edits that reuse its step."""
from __future__ import annotations

import pytest

from graph_engine import Evaluator, Graph, In, Node, Out, Param, Registry
from graph_engine.evaluate import _Slot


class Number(Node):
    type_id = "t.number"
    params = (Param("value", "float", 1.0), Param("scale", "float", 1.0))
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value, scale):
        return {"value": value * scale}  # inf when it overflows


class Inc(Node):
    """a + d, its param ``a`` linked: a common node (one link, one output, no defaults)."""

    type_id = "t.inc"
    params = (Param("a", "float", 0.0), Param("d", "float", 1.0))
    outputs = (Out("value", "float"),)

    def compute(self, ctx, *, a, d):
        return {"value": a + d}


class Sign(Node):
    """Warns on a negative input; writes a file through its context when asked (a cacheable node may)."""

    type_id = "t.sign"
    inputs = (In("x", "float"),)
    params = (Param("write", "bool", False),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x, write):
        if x < 0:
            ctx.warn(f"input 'x': negative value {x}")
        if write:
            ctx.output_path("sign.txt").write_text(str(x))
        return {"value": abs(x)}


@pytest.fixture
def reg():
    r = Registry()
    for cls in (Number, Inc, Sign):
        r.register(cls)
    return r


def chain(reg, n: int = 5) -> Graph:
    """src -> i0 -> ... -> i{n-1} -> sign -> after: every node but src is a common node."""
    g = Graph(reg)
    g.add_node("t.number", "src", params={"value": 1.0})
    prev = "src"
    for k in range(n):
        g.add_node("t.inc", f"i{k}")
        g.link(f"{prev}.value", f"i{k}.a")
        prev = f"i{k}"
    g.add_node("t.sign", "sign")
    g.link(f"{prev}.value", "sign.x")
    g.add_node("t.inc", "after")
    g.link("sign.value", "after.a")
    return g


def _short(ev: Evaluator, node_id: str) -> bool:
    slot: _Slot = ev._slots[ev._plan.index[node_id]]
    return bool(slot.step[1])


def _states(states) -> dict:
    return {k: (v.status, v.messages, v.cached) for k, v in states.items()}


def _edits(g: Graph, ev: Evaluator) -> list[dict]:
    """The same edits on any graph from ``chain``: values, a warning that comes and goes, a change twice
    before one evaluation, an undo (cache hits), a linked value refused."""
    seen = [_states(ev.evaluate())]
    for value in (-10.0, 2.0, -10.0):
        g.set_param("src", "value", value)
        seen.append(_states(ev.evaluate()))
    g.set_param("i2", "d", 5.0)
    g.set_param("i2", "d", 7.0)  # two edits of one node, one evaluation
    seen.append(_states(ev.evaluate()))
    g.set_param("src", "value", 1e300)
    g.set_param("src", "scale", 1e300)  # inf: i0's param 'a' refuses it
    seen.append(_states(ev.evaluate()))
    return seen


def test_the_short_run_gives_the_same_states_with_and_without_observers(reg):
    g1, g2 = chain(reg), chain(reg)
    quiet, watched = Evaluator(g1), Evaluator(g2)
    log: list = []
    watched.events.connect("node_state", lambda node_id, state: log.append(("state", node_id, state.status)))
    watched.events.connect("progress", lambda done, total, node_id: log.append(("progress", done, node_id)))
    a = _edits(g1, quiet)
    b = _edits(g2, watched)
    assert a == b
    assert _short(quiet, "i3") and _short(quiet, "sign") and _short(watched, "after")
    assert quiet.compute_count == watched.compute_count
    # the first evaluation: every node settled once, in order, each with its progress
    first = log[:2 * 8]
    order = ["src", "i0", "i1", "i2", "i3", "i4", "sign", "after"]
    assert [e[1] for e in first if e[0] == "state"] == order
    assert [(e[1], e[2]) for e in first if e[0] == "progress"] == list(zip(range(1, 9), order))
    # the refused inf: i0's error, everything below blocked by it
    last = a[-1]
    assert last["i0"][0] == "error" and "param 'a'" in last["i0"][1][0] and "inf" in last["i0"][1][0]
    assert last["after"] == ("blocked", ["upstream node 'i0' failed"], False)
    assert a[-2]["after"] == ("ok", [], False) and a[2]["sign"][:2] == ("ok", [])
    g1.set_param("src", "scale", 1.0)
    g2.set_param("src", "scale", 1.0)
    assert _states(quiet.evaluate()) == _states(watched.evaluate())
    assert quiet.value("after", "value") == watched.value("after", "value") == 1e300  # (+ 5 + 7 + ... lost)


def test_a_warning_in_the_short_run_stays_with_its_node(reg):
    g = chain(reg, 2)
    ev = Evaluator(g)
    g.set_param("src", "value", -5.0)
    states = ev.evaluate()
    assert _short(ev, "sign")
    assert states["sign"].status == "warning" and states["sign"].messages == ["input 'x': negative value -3.0"]
    assert states["after"].status == "ok" and states["after"].messages == []  # the node after it: no warning
    assert ev._noted == []  # emptied at the end of every evaluation
    g.set_param("src", "value", 5.0)
    states = ev.evaluate()
    assert states["sign"].status == "ok" and states["sign"].messages == []
    g.set_param("src", "value", -5.0)  # back: a cache hit keeps its warning
    st = ev.evaluate()["sign"]
    assert st.status == "warning" and st.cached and st.messages == ["input 'x': negative value -3.0"]


def test_a_file_written_in_the_short_run_is_not_carried_to_the_next_run(reg, tmp_path):
    g = chain(reg, 1)
    g.set_param("sign", "write", True)
    ev = Evaluator(g, out_dir=tmp_path)
    assert ev.evaluate()["sign"].status == "ok" and (tmp_path / "sign.txt").read_text() == "2.0"
    ctx = ev._plan.entries[ev._plan.index["sign"]].ctx
    assert ctx.written == [] and ctx.warnings == [] and ev._noted == []


def test_a_context_outside_an_evaluator_notes_nothing():
    from graph_engine.node import NodeContext

    ctx = NodeContext("n", "t.sign")
    ctx.warn("careful")
    assert ctx.warnings == ["careful"] and ctx._noted is None


def test_a_params_edit_reuses_the_step_and_a_new_plan_makes_it_again(reg):
    g = chain(reg, 3)
    ev = Evaluator(g)
    ev.evaluate()
    slot = ev._slots[ev._plan.index["i1"]]
    before = slot.step
    g.set_param("i1", "d", 10.0)
    assert ev.evaluate()["after"].status == "ok" and ev.value("i1", "value") == 12.0
    after = slot.step
    assert after is not before and after[1] and after[8] is before[8] and after[10] == (0.0, 10.0)
    g.set_bypass("i1", True)  # bypassed: the long run, passing 'a' on
    assert ev.evaluate()["i1"].messages == ["bypassed"] and not slot.step[1] and ev.value("i1", "value") == 2.0
    g.set_bypass("i1", False)
    assert ev.evaluate()["i1"].status == "ok" and slot.step[1] and ev.value("i1", "value") == 12.0
    g.add_node("t.number", "other")  # a new plan: the step is made again for it
    assert ev.evaluate()["after"].status == "ok" and ev.value("after", "value") == 14.0
    assert _short(ev, "i1") and ev._slots[ev._plan.index["i1"]].step[13] is ev._plan.entries[ev._plan.index["i1"]]
