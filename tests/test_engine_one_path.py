"""Every node runs through Evaluator._run_node (issue 11, "one path"): the evaluation loop only schedules.

The nodes with one link that are exported, uncacheable or give several outputs are called through the
keyword caller too; their states, files, counts and cut-offs are checked here, with negative controls.
"""
from __future__ import annotations

import pytest

from graph_engine import Evaluator, Graph, In, Node, Out, Param, Registry
from graph_engine.evaluate import Evaluator as _Ev
from graph_engine.evaluate import _call_values


class Number(Node):
    type_id = "p.number"
    params = (Param("value", "float", 1.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value):
        return {"value": value}


class Inc(Node):
    type_id = "p.inc"
    params = (Param("a", "float", 0.0), Param("d", "float", 1.0))
    outputs = (Out("value", "float"),)

    def compute(self, ctx, *, a, d):
        return {"value": a + d}


class Split(Node):
    """Two outputs from one linked input: the caller, then the several outputs' checks."""

    type_id = "p.split"
    inputs = (In("x", "float"),)
    params = (Param("bad", "bool", False),)
    outputs = (Out("half", "float"), Out("sign", "float"))

    def compute(self, ctx, x, bad):
        if bad:  # a result without one of its outputs
            return {"half": x / 2}
        return {"half": x / 2, "sign": 1.0 if x >= 0 else -1.0}


class Tick(Node):
    """Uncacheable: runs in every evaluation that needs it."""

    type_id = "p.tick"
    cacheable = False
    inputs = (In("x", "float"),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x):
        return {"value": x}


class Write(Node):
    """An export with one link: writes its input's text."""

    type_id = "p.write"
    is_export = True
    inputs = (In("x", "float"),)
    params = (Param("path", "str", "x.txt"),)
    outputs = (Out("path", "str"),)

    def compute(self, ctx, x, path):
        p = ctx.output_path(path)
        p.write_text(repr(x))
        return {"path": str(p)}


@pytest.fixture
def reg():
    r = Registry()
    for cls in (Number, Inc, Split, Tick, Write):
        r.register(cls)
    return r


def graph(reg) -> Graph:
    g = Graph(reg)
    g.add_node("p.number", "src", params={"value": 4.0})
    g.add_node("p.inc", "inc")
    g.link("src.value", "inc.a")
    g.add_node("p.split", "split")
    g.link("inc.value", "split.x")
    g.add_node("p.tick", "tick")
    g.link("split.half", "tick.x")
    g.add_node("p.write", "write")
    g.link("tick.value", "write.x")
    return g


def _counting(monkeypatch) -> list:
    calls: list = []
    real = _Ev._run_node

    def run_node(self, s):
        calls.append(s.step[13].id)
        return real(self, s)

    monkeypatch.setattr(_Ev, "_run_node", run_node)
    return calls


def test_every_visited_node_runs_through_run_node(reg, monkeypatch, tmp_path):
    calls = _counting(monkeypatch)
    g = graph(reg)
    ev = Evaluator(g, out_dir=tmp_path)
    seen: list = []
    ev.events.connect("node_state", lambda node_id, state: seen.append(node_id))
    states = ev.evaluate(run_exports=True)
    assert all(st.status == "ok" for st in states.values()), dict(states)
    assert calls == seen == ["src", "inc", "split", "tick", "write"]
    assert (tmp_path / "x.txt").read_text() == "2.5"
    calls.clear()
    seen.clear()
    g.set_param("src", "value", 6.0)  # every node below changes
    ev.evaluate(run_exports=True)
    assert calls == seen == ["src", "inc", "split", "tick", "write"]
    assert (tmp_path / "x.txt").read_text() == "3.5" and ev.written_files() == [tmp_path / "x.txt"]


def test_one_link_nodes_of_every_kind_take_the_caller(reg, tmp_path):
    g = graph(reg)
    ev = Evaluator(g, out_dir=tmp_path)
    ev.evaluate(run_exports=True)
    step = {nid: ev._slots[ev._plan.index[nid]].step for nid in g.node_ids()}
    for nid in ("inc", "split", "tick", "write"):
        assert step[nid][1] and step[nid][8] not in (None, _call_values), nid
    assert not step["src"][1] and step["src"][8] is _call_values  # no link: its params with ** (negative control)
    g.set_bypass("inc", True)
    ev.evaluate(run_exports=True)
    assert not ev._slots[ev._plan.index["inc"]].step[1]  # bypassed: no caller
    assert ev.value("inc", "value") == 4.0 and ev.value("split", "half") == 2.0


def test_the_uncacheable_node_runs_each_time_and_its_downstream_only_on_change(reg, tmp_path):
    g = graph(reg)
    ev = Evaluator(g, out_dir=tmp_path)
    ev.evaluate(run_exports=True)
    counts = ev.compute_counts
    ev.evaluate(run_exports=True)
    after = ev.compute_counts
    assert after["tick"] == counts["tick"] + 1  # uncacheable: ran again
    assert after["write"] == counts["write"]  # its outputs did not change: the export is up to date
    assert after["split"] == counts["split"]  # cached upstream: not run again (negative control)
    (tmp_path / "x.txt").unlink()  # a file it wrote is gone: it runs again
    ev.evaluate(run_exports=True)
    assert ev.compute_counts["write"] == counts["write"] + 1 and (tmp_path / "x.txt").exists()


def test_several_outputs_through_the_caller_are_checked_and_cut_off(reg, tmp_path):
    g = graph(reg)
    ev = Evaluator(g, out_dir=tmp_path)
    ev.evaluate()
    assert ev.values("split") == {"half": 2.5, "sign": 1.0}
    n = ev.compute_counts
    g.set_param("inc", "d", 1.0)  # the same value again: nothing changes below
    g.set_param("src", "value", 4.0)
    ev.evaluate()
    after = ev.compute_counts
    assert after["tick"] == n["tick"] + 1  # uncacheable: runs each time (negative control)
    assert {k: v for k, v in after.items() if k != "tick"} == {k: v for k, v in n.items() if k != "tick"}
    g.set_param("src", "value", 6.0)  # a new value: split's outputs change, tick runs, write waits for exports
    ev.evaluate()
    assert ev.values("split") == {"half": 3.5, "sign": 1.0} and ev.compute_counts["split"] == n["split"] + 1
    # a bad result from a several-output node: the node's error, naming the missing output; below it blocked
    g.set_param("split", "bad", True)
    states = ev.evaluate()
    assert states["split"].status == "error" and "'sign'" in states["split"].messages[0]
    assert states["tick"].status == "blocked" and states["tick"].messages == ["upstream node 'split' failed"]


class Pick(Node):
    """Its output by ``how``: a float (the input, its sign, a signed zero), an int, NaN, or an array."""

    type_id = "p.pick"
    inputs = (In("x", "float"),)
    params = (Param("how", "str", "value"),)
    outputs = (Out("value"),)

    def compute(self, ctx, x, how):
        import numpy as np

        out = {"value": x, "pos": 1.0 if x > 0 else -1.0, "zero": 0.0 * x, "int": int(x), "nan": float("nan"),
               "array": np.full(5, x), "same": _NAN}[how]
        return {"value": out}


_NAN = float("nan")


class Count(Node):
    """Below the pick: computed again only when the pick's output key changes."""

    type_id = "p.count"
    inputs = (In("x"),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x):
        return {"value": 1.0}


@pytest.mark.parametrize(("how", "first", "second", "cut"), [
    ("pos", 2.0, 3.0, True),  # an equal float: cut off
    ("value", 2.0, 3.0, False),
    ("zero", 2.0, -2.0, False),  # 0.0 then -0.0: equal by ==, not the same value
    ("zero", 2.0, 3.0, True),  # 0.0 twice
    ("nan", 2.0, 3.0, False),  # NaN is never equal to a new NaN
    ("same", 2.0, 3.0, True),  # the same NaN object: the same value
])
def test_the_float_cut_off_is_exact(how, first, second, cut):
    r = Registry()
    for cls in (Number, Pick, Count):
        r.register(cls)
    g = Graph(r)
    g.add_node("p.number", "src", params={"value": first})
    g.add_node("p.pick", "pick", params={"how": how})
    g.add_node("p.count", "count")
    g.link("src.value", "pick.x")
    g.link("pick.value", "count.x")
    ev = Evaluator(g)
    ev.evaluate()
    n = ev.compute_counts["count"]
    g.set_param("src", "value", second)
    assert all(st.status == "ok" for st in ev.evaluate().values())
    assert ev.compute_counts["pick"] == 2
    assert (ev.compute_counts["count"] == n) is cut, how


def test_an_output_that_turns_from_an_int_to_a_float_to_an_array_and_back_is_a_change():
    r = Registry()
    for cls in (Number, Pick, Count):
        r.register(cls)
    g = Graph(r)
    g.add_node("p.number", "src", params={"value": 4.0})
    g.add_node("p.pick", "pick", params={"how": "int"})
    g.add_node("p.count", "count")
    g.link("src.value", "pick.x")
    g.link("pick.value", "count.x")
    ev = Evaluator(g)
    ev.evaluate()
    # 4.0 after 4 (equal by ==, not the same value), an array after a float, a float after an array (the
    # dicts' comparison raises: not equal): each a change, computed below (every entry new: no cache hits)
    for how, n in (("value", 2), ("array", 3), ("zero", 4)):
        g.set_param("pick", "how", how)
        states = ev.evaluate()
        assert all(st.status == "ok" for st in states.values()), (how, dict(states))
        assert ev.compute_counts["count"] == n, how
    g.set_param("pick", "how", "array")  # back: a cache hit, and so below it (negative control: no compute)
    assert ev.evaluate()["count"].cached and ev.compute_counts["count"] == 4


@pytest.mark.parametrize("forget", [False, True])
def test_a_node_visited_with_its_signature_unchanged_is_reused_after_the_table_is_replaced(reg, forget):
    """A signature new to the cache's table is no slot's while the table is the one the slots' were interned
    in; once it is replaced (the cache forgot signatures), the next evaluation compares them with the slots'."""
    g = graph(reg)
    ev = Evaluator(g)
    ev.evaluate()
    counts = ev.compute_counts
    if forget:
        ev.cache._keys = {}  # as Cache._forget_keys does: a new table, without the slots' signatures
    g.set_param("inc", "d", 5.0)
    g.set_param("inc", "d", 1.0)  # back before evaluating: visited, with the signature it was made from
    states = ev.evaluate()
    assert ev.compute_counts == {**counts, "tick": counts["tick"] + 1}  # only the uncacheable node ran
    assert states["inc"].cached and states["inc"].status == "ok" and ev.value("inc", "value") == 5.0
    g.set_param("inc", "d", 2.0)  # a new value: computed (negative control)
    ev.evaluate()
    assert ev.compute_counts["inc"] == counts["inc"] + 1 and ev.value("inc", "value") == 6.0
