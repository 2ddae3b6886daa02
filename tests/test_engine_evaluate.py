"""Evaluation: lazy pulls, content-keyed caching, states, bypass, exports, threads and cancellation."""
from __future__ import annotations

import math
import threading
import time
from concurrent.futures import CancelledError

import numpy as np
import pytest

from graph_engine import Cache, Evaluator, Graph, In, Node, NodeError, Out, Param, Registry


class Number(Node):
    type_id = "t.number"
    params = (Param("value", "float", 1.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, value):
        return {"value": value}


class Count(Node):
    type_id = "t.count"
    params = (Param("n", "int", 3),)
    outputs = (Out("n", "int"),)

    def compute(self, ctx, n):
        return {"n": n}


class Add(Node):
    type_id = "t.add"
    inputs = (In("a", "float"), In("b", "float", optional=True, default=0.0))
    params = (Param("k", "float", 0.0, min=-50.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, a, b, k):
        assert isinstance(a, float), f"a arrived as {type(a).__name__}"
        return {"value": a + b + k}


class Fail(Node):
    type_id = "t.fail"
    inputs = (In("a", "float", optional=True, default=0.0),)
    params = (Param("how", "choice", "value", choices=("value", "node", "none")),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, a, how):
        if how == "value":
            raise ValueError(f"cannot use a = {a}")
        if how == "node":
            raise NodeError(f"input 'a': {a} is not allowed")
        return {"value": a}


class Warn(Node):
    type_id = "t.warn"
    inputs = (In("a", "float"),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, a):
        if a < 0:
            ctx.warn(f"input 'a': negative value {a}")
        return {"value": abs(a)}


class Array(Node):
    type_id = "t.array"
    params = (Param("n", "int", 1000, min=1),)
    outputs = (Out("data", "any"),)

    def compute(self, ctx, n):
        return {"data": np.zeros(n)}


class Label(Node):
    type_id = "t.label"
    inputs = (In("a", "float"),)
    outputs = (Out("text", "str"),)

    def compute(self, ctx, a):
        return {"text": f"{a:g}"}


class Clock(Node):
    type_id = "t.clock"
    cacheable = False
    outputs = (Out("t", "float"),)
    ticks = 0

    def compute(self, ctx):
        Clock.ticks += 1
        return {"t": float(Clock.ticks)}


class Slow(Node):
    type_id = "t.slow"
    inputs = (In("a", "float", optional=True, default=0.0),)
    params = (Param("steps", "int", 400),)
    outputs = (Out("value", "float"),)
    started = threading.Event()

    steps_done = 0

    def compute(self, ctx, a, steps):
        Slow.steps_done = 0
        Slow.started.set()
        for _ in range(steps):
            ctx.check_cancelled()
            time.sleep(0.002)
            Slow.steps_done += 1
        return {"value": a + steps}


class Trigger(Node):
    """Sets the cancel event of the running evaluation (stands in for a user pressing Stop)."""

    type_id = "t.trigger"
    inputs = (In("a", "float"),)
    outputs = (Out("value", "float"),)
    event: threading.Event | None = None

    def compute(self, ctx, a):
        Trigger.event.set()
        return {"value": a}


class Export(Node):
    type_id = "t.export"
    is_export = True
    inputs = (In("a", "float"),)
    params = (Param("path", "path", "value.txt"),)

    def compute(self, ctx, a, path):
        ctx.output_path(path).write_text(f"{a}\n")
        return {}


@pytest.fixture
def reg():
    r = Registry()
    for cls in (Number, Count, Add, Fail, Warn, Array, Label, Clock, Slow, Trigger, Export):
        r.register(cls)
    return r


@pytest.fixture
def g(reg):
    return Graph(reg)


def diamond(g):
    """s1 -> a -> b ; s2 -> a.b ; s2 -> c (a sibling branch)."""
    g.add_node("t.number", "s1", params={"value": 1.0})
    g.add_node("t.number", "s2", params={"value": 2.0})
    for nid in ("a", "b", "c"):
        g.add_node("t.add", nid)
    g.link("s1.value", "a.a")
    g.link("s2.value", "a.b")
    g.link("a.value", "b.a")
    g.link("s2.value", "c.a")


def test_pull_computes_only_ancestors(g):
    diamond(g)
    ev = Evaluator(g)
    states = ev.evaluate(["a"])
    assert ev.compute_counts == {"s1": 1, "s2": 1, "a": 1}
    assert states["a"].status == "ok" and ev.value("a", "value") == 3.0
    assert states["b"].status == "stale" and states["c"].status == "stale"
    ev.evaluate()
    assert ev.compute_counts == {"s1": 1, "s2": 1, "a": 1, "b": 1, "c": 1}
    assert ev.value("b", "value") == 3.0


def test_param_change_recomputes_exactly_the_cone_and_undo_is_a_hit(g):
    diamond(g)
    ev = Evaluator(g)
    ev.evaluate()
    before = dict(ev.compute_counts)
    g.set_param("s1", "value", 5.0)
    assert ev.state("b").status == "stale" and ev.state("c").status == "ok"
    states = ev.evaluate()
    delta = {k: ev.compute_counts[k] - before.get(k, 0) for k in ev.compute_counts}
    assert delta == {"s1": 1, "s2": 0, "a": 1, "b": 1, "c": 0}
    assert ev.value("b", "value") == 7.0 and not states["b"].cached
    n = ev.compute_count
    g.set_param("s1", "value", 1.0)  # back again (undo)
    states = ev.evaluate()
    assert ev.compute_count == n
    assert ev.value("b", "value") == 3.0 and states["b"].cached and states["b"].time == 0.0
    # a second evaluator sharing the cache computes nothing either
    ev2 = Evaluator(g, cache=ev.cache)
    ev2.evaluate()
    assert ev2.compute_count == 0 and ev2.value("b", "value") == 3.0


def test_identical_nodes_share_one_result(g):
    g.add_node("t.number", "x", params={"value": 4.0})
    g.add_node("t.number", "y", params={"value": 4.0})
    ev = Evaluator(g)
    states = ev.evaluate()
    assert ev.compute_count == 1 and states["y"].cached and ev.value("y", "value") == 4.0


def test_nothing_changed_nothing_visited(g):
    diamond(g)
    ev = Evaluator(g)
    ev.evaluate()
    hits = ev.cache.hits
    ev.evaluate()
    assert ev.compute_count == 5 and ev.cache.hits == hits


def test_topology_change_reuses_results(g):
    diamond(g)
    ev = Evaluator(g)
    ev.evaluate()
    g.add_node("t.number", "s3", params={"value": 10.0})
    g.link("s3.value", "c.b", replace=True)
    ev.evaluate()
    assert ev.compute_counts == {"s1": 1, "s2": 1, "a": 1, "b": 1, "c": 2, "s3": 1}
    assert ev.value("c", "value") == 12.0


def test_param_changes_keep_the_plan_and_a_later_link_is_honoured(g):
    diamond(g)
    ev = Evaluator(g)
    ev.evaluate()
    plan = ev._plan
    for v in (2.0, 3.0, 4.0):  # params only: the plan holds, only the changed node's entry is read again
        g.set_param("s1", "value", v)
        states = ev.evaluate()
        assert ev._plan is plan and ev.value("b", "value") == v + 2.0 and not states["b"].cached
    # negative control: a link added after those evaluations is a new topology, and it is honoured
    g.add_node("t.number", "s3", params={"value": 10.0})
    g.link("s3.value", "b.b", replace=True)
    states = ev.evaluate()
    assert ev._plan is not plan and states["b"].status == "ok"
    assert ev.value("b", "value") == 4.0 + 2.0 + 10.0
    g.set_param("s3", "value", 20.0)  # and the new plan serves param changes again
    ev.evaluate()
    assert ev.value("b", "value") == 26.0


def test_states_view_shows_each_evaluation_and_stale_nodes(g):
    diamond(g)
    ev = Evaluator(g)
    first = ev.evaluate()
    assert first["b"].status == "ok" and dict(first) == ev.states()
    g.set_param("s1", "value", 0.5)
    second = ev.evaluate()
    assert not second["b"].cached and dict(second) == ev.states() and ev.value("b", "value") == 2.5
    assert first["b"] == second["b"]  # a view of the evaluator's results: the later evaluation shows through
    g.set_param("s1", "value", 8.0)
    partial = ev.evaluate(["c"])  # a and b are left dirty: their states say stale
    assert partial["a"].status == "stale" and partial["b"].status == "stale" and partial["c"].status == "ok"
    full = ev.evaluate()
    assert full["b"].status == "ok" and ev.value("b", "value") == 10.0
    assert dict(full) == ev.states()


def test_lru_eviction_by_memory_budget(g):
    g.add_node("t.array", "arr", params={"n": 1000})  # 8000 bytes each
    cache = Cache(budget_bytes=20_000)
    ev = Evaluator(g, cache=cache)
    for n in (1000, 1001, 1002):
        g.set_param("arr", "n", n)
        ev.evaluate()
    assert len(cache) == 2 and cache.nbytes <= 20_000 and cache.evictions == 1
    count = ev.compute_count
    g.set_param("arr", "n", 1001)  # still cached
    ev.evaluate()
    assert ev.compute_count == count
    g.set_param("arr", "n", 1000)  # evicted: computed again
    ev.evaluate()
    assert ev.compute_count == count + 1
    assert ev.value("arr", "data").shape == (1000,)


def test_cache_lru_order_and_oversize():
    c = Cache(budget_bytes=300)
    for k in "abc":
        c.put(k, None, nbytes=100)
    c.get("a")  # a becomes the most recent
    c.put("d", None, nbytes=100)
    assert "b" not in c and {"a", "c", "d"} <= set(k for k in "abcd" if k in c)
    c.put("huge", None, nbytes=1000)
    assert "huge" not in c and c.nbytes == 300
    c.budget_bytes = 150
    assert len(c) == 1 and "d" in c


def test_error_isolation(g):
    diamond(g)
    g.add_node("t.fail", "f")
    g.link("s1.value", "f.a")
    g.link("f.value", "b.b")
    g.add_node("t.add", "after")
    g.link("b.value", "after.a")
    ev = Evaluator(g)
    states = ev.evaluate()
    assert states["f"].status == "error"
    assert states["f"].messages == ["ValueError: cannot use a = 1.0"]
    assert states["b"].status == "blocked" and states["b"].messages == ["upstream node 'f' failed"]
    assert states["after"].messages == ["upstream node 'f' failed"]
    assert states["a"].status == "ok" and states["c"].status == "ok"
    with pytest.raises(KeyError):
        ev.value("b", "value")
    # a NodeError message is shown as is; fixing the node unblocks its cone
    g.set_param("f", "how", "node")
    assert ev.evaluate()["f"].messages == ["input 'a': 1.0 is not allowed"]
    g.set_param("f", "how", "none")
    states = ev.evaluate()
    assert all(s.status == "ok" for s in states.values())
    assert ev.value("after", "value") == 4.0


def test_unconnected_required_input(g):
    g.add_node("t.add", "a")
    g.add_node("t.add", "b")
    g.link("a.value", "b.a")
    states = Evaluator(g).evaluate()
    assert states["a"].status == "error" and states["a"].messages == ["input 'a' is not connected"]
    assert states["b"].status == "blocked"


def test_linked_param_value_is_validated(g):
    g.add_node("t.number", "n", params={"value": -80.0})
    g.add_node("t.number", "s")
    g.add_node("t.add", "a")
    g.link("s.value", "a.a")
    g.link("n.value", "a.k")
    ev = Evaluator(g)
    st = ev.evaluate()["a"]
    assert st.status == "error"
    assert st.messages == ["linked value from n.value: param 'k': must be >= -50.0, got -80.0"]
    g.set_param("n", "value", 2.0)
    assert ev.evaluate()["a"].status == "ok" and ev.value("a", "value") == 3.0


def test_int_output_reaches_float_input_as_float(g):
    g.add_node("t.count", "c")
    g.add_node("t.add", "a")
    g.link("c.n", "a.a")
    ev = Evaluator(g)
    assert ev.evaluate()["a"].status == "ok"
    assert ev.value("a", "value") == 3.0


def test_warnings_survive_cache_hits(g):
    g.add_node("t.number", "n", params={"value": -2.0})
    g.add_node("t.warn", "w")
    g.link("n.value", "w.a")
    ev = Evaluator(g)
    st = ev.evaluate()["w"]
    assert st.status == "warning" and st.messages == ["input 'a': negative value -2.0"]
    g.set_param("n", "value", 3.0)
    assert ev.evaluate()["w"].status == "ok"
    g.set_param("n", "value", -2.0)
    st = ev.evaluate()["w"]
    assert st.status == "warning" and st.cached and st.messages == ["input 'a': negative value -2.0"]


def test_bypass_passes_first_compatible_input(g):
    g.add_node("t.number", "n", params={"value": 4.0})
    g.add_node("t.add", "a", params={"k": 10.0})
    g.add_node("t.add", "b")
    g.link("n.value", "a.a")
    g.link("a.value", "b.a")
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value("b", "value") == 14.0
    g.set_bypass("a", True)
    states = ev.evaluate()
    assert states["a"].messages == ["bypassed"] and ev.value("b", "value") == 4.0
    g.set_bypass("a", False)
    ev.evaluate()
    assert ev.value("b", "value") == 14.0


def test_bypass_without_compatible_input_says_so(g):
    g.add_node("t.number", "n")
    g.add_node("t.label", "l", bypass=True)  # str output, only a float input: nothing to pass through
    g.link("n.value", "l.a")
    st = Evaluator(g).evaluate()["l"]
    assert st.status == "ok"
    assert st.messages == ["bypassed", "bypassed: no input passes a value to output 'text'"]


def test_bypassed_source_missing_output_blocks(reg):
    class Show(Node):
        type_id = "t.show"
        inputs = (In("text", "str"),)
        outputs = (Out("text", "str"),)

        def compute(self, ctx, text):
            return {"text": text}

    reg.register(Show)
    g = Graph(reg)
    g.add_node("t.number", "n")
    g.add_node("t.label", "l", bypass=True)
    g.add_node("t.show", "s")
    g.link("n.value", "l.a")
    g.link("l.text", "s.text")
    st = Evaluator(g).evaluate()["s"]
    assert st.status == "blocked"
    assert st.messages == ["upstream node 'l' is bypassed and passes no value to output 'text'"]


def test_uncacheable_runs_every_time_with_its_cone(g):
    g.add_node("t.clock", "clk")
    g.add_node("t.add", "a")
    g.add_node("t.number", "n")
    g.link("clk.t", "a.a")
    ev = Evaluator(g)
    ev.evaluate()
    ev.evaluate()
    assert ev.compute_counts == {"clk": 2, "a": 2, "n": 1}


def test_exports_run_only_when_asked_and_when_out_of_date(g, tmp_path):
    g.add_node("t.number", "n", params={"value": 2.0})
    g.add_node("t.export", "e")
    g.link("n.value", "e.a")
    ev = Evaluator(g, out_dir=tmp_path)
    st = ev.evaluate()["e"]
    assert st.status == "stale" and "run_exports=True" in st.messages[0]
    assert not (tmp_path / "value.txt").exists()
    assert ev.evaluate(run_exports=True)["e"].status == "ok"
    assert (tmp_path / "value.txt").read_text() == "2.0\n"
    ev.evaluate(run_exports=True)
    assert ev.compute_counts["e"] == 1  # nothing upstream changed, file still there
    (tmp_path / "value.txt").unlink()
    ev.evaluate(run_exports=True)
    assert ev.compute_counts["e"] == 2 and (tmp_path / "value.txt").exists()
    g.set_param("n", "value", 3.0)
    ev.evaluate(run_exports=True)
    assert ev.compute_counts["e"] == 3 and (tmp_path / "value.txt").read_text() == "3.0\n"
    ev.out_dir = tmp_path / "other"
    ev.evaluate(run_exports=True)
    assert ev.compute_counts["e"] == 4 and (tmp_path / "other" / "value.txt").exists()


def test_export_refuses_path_outside_out_dir(g, tmp_path):
    g.add_node("t.number", "n")
    g.add_node("t.export", "e", params={"path": "../escape.txt"})
    g.link("n.value", "e.a")
    st = Evaluator(g, out_dir=tmp_path / "out").evaluate(run_exports=True)["e"]
    assert st.status == "error" and "outside the output directory" in st.messages[0]
    assert not (tmp_path / "escape.txt").exists()


def test_warnings_of_a_failed_or_cancelled_compute_do_not_carry_over(reg):
    class WarnThenFail(Node):
        type_id = "t.warn_then_fail"
        params = (Param("mode", "choice", "warn", choices=("warn", "fail", "cancel", "quiet")),)
        outputs = (Out("value", "float"),)

        def compute(self, ctx, mode):
            if mode != "quiet":
                ctx.warn(f"mode {mode}")
            if mode == "fail":
                raise NodeError("asked to fail")
            if mode == "cancel":
                ev.cancel()
                ctx.check_cancelled()
            return {"value": 1.0}

    reg.register(WarnThenFail)
    g = Graph(reg)
    g.add_node("t.warn_then_fail", "w")
    ev = Evaluator(g)
    assert ev.evaluate()["w"].messages == ["mode warn"]
    for mode in ("fail", "cancel"):
        g.set_param("w", "mode", mode)
        st = ev.evaluate()["w"]
        assert (st.messages == ["asked to fail"] if mode == "fail" else st.status == "stale" and ev.last_cancelled)
        g.set_param("w", "mode", "quiet")
        st = ev.evaluate()["w"]
        assert st.status == "ok" and st.messages == [], (mode, st)


def test_a_node_state_observer_reads_the_node_settled(g):
    diamond(g)
    ev = Evaluator(g)
    seen = []
    ev.events.connect("node_state", lambda node_id, state: seen.append((node_id, ev.state(node_id).status)))
    ev.evaluate()
    assert seen and all(status == "ok" for _, status in seen), seen


def test_evaluation_events(g):
    diamond(g)
    ev = Evaluator(g)
    log = []
    ev.events.connect("evaluation_started", lambda targets: log.append(("started", targets)))
    ev.events.connect("node_state", lambda node_id, state: log.append(("state", node_id, state.status)))
    ev.events.connect("progress", lambda done, total, node_id: log.append(("progress", done, total)))
    ev.events.connect("evaluation_finished", lambda states: log.append(("finished", len(states))))
    ev.evaluate(["b"])
    assert log[0] == ("started", ["b"]) and log[-1] == ("finished", 5)
    assert [e[1] for e in log if e[0] == "state"] == ["s1", "s2", "a", "b"]
    assert [e[1:] for e in log if e[0] == "progress"] == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_cancel_between_nodes(g):
    g.add_node("t.number", "n")
    for i in range(5):
        g.add_node("t.add", f"a{i}")
        g.link(f"{'n' if i == 0 else f'a{i - 1}'}.value", f"a{i}.a")
    g.add_node("t.trigger", "stop")
    g.link("a1.value", "stop.a")
    g.link("stop.value", "a2.b")
    cancel = threading.Event()
    Trigger.event = cancel
    ev = Evaluator(g)
    states = ev.evaluate(cancel_event=cancel)
    assert ev.last_cancelled
    assert [states[k].status for k in ("n", "a0", "a1", "stop")] == ["ok"] * 4
    assert [states[k].status for k in ("a2", "a3", "a4")] == ["stale"] * 3
    Trigger.event = threading.Event()
    states = ev.evaluate()
    assert all(s.status == "ok" for s in states.values()) and not ev.last_cancelled
    assert ev.compute_counts["a0"] == 1


def test_cancel_inside_a_slow_node(g):
    g.add_node("t.slow", "slow")
    ev = Evaluator(g)
    Slow.started.clear()
    fut = ev.submit()
    assert Slow.started.wait(5)
    ev.cancel()
    states = fut.result(timeout=5)
    assert Slow.steps_done < 400  # stopped inside the node
    assert states["slow"].status == "stale" and ev.compute_count == 0 and ev.last_cancelled
    ev.close()


class WaitOnBig(Node):
    """value = a; waits (checking for cancellation) while a is above 2."""

    type_id = "t.wait_on_big"
    inputs = (In("a", "float"),)
    outputs = (Out("value", "float"),)
    started = threading.Event()

    def compute(self, ctx, a):
        WaitOnBig.started.set()
        for _ in range(2000 if a > 2 else 0):
            ctx.check_cancelled()
            time.sleep(0.002)
        return {"value": a}


def test_a_node_cancelled_inside_after_an_upstream_change_runs_next_time(g):
    g.registry.register(WaitOnBig)
    g.add_node("t.number", "n", params={"value": 1.0})
    g.add_node("t.wait_on_big", "w")
    g.link("n.value", "w.a")
    ev = Evaluator(g)
    ev.evaluate()
    g.set_param("n", "value", 5.0)  # w itself is not edited: the change reaching it brings it up
    WaitOnBig.started.clear()
    fut = ev.submit()
    assert WaitOnBig.started.wait(5)
    ev.cancel()
    states = fut.result(timeout=5)
    assert ev.last_cancelled and states["w"].status == "stale"
    g.set_param("n", "value", 2.0)
    states = ev.evaluate()
    assert states["w"].status == "ok" and ev.value("w", "value") == 2.0
    ev.close()


def test_submit_supersedes_and_reads_a_snapshot(g):
    g.add_node("t.slow", "slow")
    g.add_node("t.add", "a")
    g.link("slow.value", "a.a")
    ev = Evaluator(g)
    Slow.started.clear()
    first = ev.submit()
    assert Slow.started.wait(5)
    g.set_param("slow", "steps", 3)  # an edit while the first request runs
    second = ev.submit()
    try:
        first.result(timeout=5)
    except CancelledError:
        pass
    states = second.result(timeout=5)
    assert states["a"].status == "ok" and ev.value("a", "value") == 3.0
    # the snapshot of a request is taken at submit time
    g.set_param("a", "k", 1.0)
    Slow.started.clear()
    g.set_param("slow", "steps", 30)
    third = ev.submit()
    assert Slow.started.wait(5)
    g.set_param("a", "k", 100.0)  # after submit: not seen by the third request
    third.result(timeout=5)
    assert ev.value("a", "value") == 31.0
    assert ev.state("a").status == "stale"
    ev.evaluate()
    assert ev.value("a", "value") == 130.0
    ev.close()


def test_bad_compute_result_is_an_error(reg):
    class Bad(Node):
        type_id = "t.bad"
        outputs = (Out("x", "float"),)

        def compute(self, ctx):
            return {"y": 1.0}

    class Extra(Bad):
        type_id = "t.extra"

        def compute(self, ctx):
            return {"x": 1.0, "y": 2.0}

    class NotDict(Bad):
        type_id = "t.not_dict"

        def compute(self, ctx):
            return [("x", 1.0)]

    reg.register(Bad)
    reg.register(Extra)
    reg.register(NotDict)
    g = Graph(reg)
    g.add_node("t.bad", "b")
    g.add_node("t.extra", "e")
    g.add_node("t.not_dict", "n")
    states = Evaluator(g).evaluate()
    st = states["b"]
    assert st.status == "error" and st.messages == ["compute returned no value for output 'x' (outputs: ['x'])"]
    assert states["e"].status == "error" and states["e"].messages == [
        "compute returned unknown output 'y' (outputs: ['x'])"]
    assert states["n"].status == "error" and states["n"].messages == [
        "compute returned list, expected a dict of outputs ['x']"]


def test_size_guard_reaches_nodes(reg):
    class Big(Node):
        type_id = "t.big"
        params = (Param("n", "int", 1000),)
        outputs = (Out("n", "int"),)

        def compute(self, ctx, n):
            ctx.check_size(n, "grid")
            return {"n": n}

    reg.register(Big)
    g = Graph(reg)
    g.add_node("t.big", "b")
    ev = Evaluator(g, max_points=100)
    st = ev.evaluate()["b"]
    assert st.status == "error" and "grid would have 1,000 points, over the budget of 100" in st.messages[0]
    ev.max_points = 10_000
    assert ev.evaluate()["b"].status == "ok"


def test_callbacks_may_read_states_but_not_reenter(g, caplog):
    diamond(g)
    ev = Evaluator(g)
    seen = []

    def on_state(node_id, state):
        seen.append((node_id, ev.state(node_id).status))
        if node_id == "a":
            ev.evaluate()  # refused: logged by the event hub, the evaluation goes on

    ev.events.connect("node_state", on_state)
    states = ev.evaluate()
    assert all(s.status == "ok" for s in states.values())
    assert ("a", "ok") in seen and len(seen) == 5
    assert "called from inside an evaluation" in caplog.text


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_NODES = ["n0", "n1", "a0", "a1", "a2", "a3"]
_edit = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(_NODES), st.integers(-3, 3)),
    st.tuples(st.just("link"), st.sampled_from(_NODES), st.sampled_from(_NODES[2:]), st.sampled_from(["a", "b", "k"])),
    st.tuples(st.just("unlink"), st.sampled_from(_NODES[2:]), st.sampled_from(["a", "b", "k"])),
    st.tuples(st.just("bypass"), st.sampled_from(_NODES[2:]), st.booleans()),
    st.tuples(st.just("targets"), st.lists(st.sampled_from(_NODES), max_size=2)),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(_edit, min_size=1, max_size=20))
def test_incremental_results_equal_a_fresh_evaluation(edits):
    r = Registry()
    r.register(Number)
    r.register(Add)
    g = Graph(r)
    g.add_node("t.number", "n0", params={"value": 1.0})
    g.add_node("t.number", "n1", params={"value": 2.0})
    for i in range(4):
        g.add_node("t.add", f"a{i}", params={"k": float(i)})
    g.link("n0.value", "a0.a")
    ev = Evaluator(g)
    for e in edits:
        try:
            if e[0] == "set":
                g.set_param(e[1], "value" if e[1].startswith("n") else "k", float(e[2]))
            elif e[0] == "link":
                g.link(f"{e[1]}.value", f"{e[2]}.{e[3]}", replace=True)
            elif e[0] == "unlink":
                g.unlink(f"{e[1]}.{e[2]}")
            elif e[0] == "bypass":
                g.set_bypass(e[1], e[2])
        except ValueError:  # a cycle: refused
            pass
        targets = e[1] if e[0] == "targets" and e[1] else None
        got = ev.evaluate(targets)
        fresh = Evaluator(g)
        want = fresh.evaluate(targets)
        needed = set(g.evaluation_order(targets))
        for nid in needed:
            assert (got[nid].status, got[nid].messages) == (want[nid].status, want[nid].messages), nid
            if want[nid].ok:
                assert ev.values(nid) == fresh.values(nid), nid


def test_editing_while_requests_run_stays_consistent(g):
    """Edits on this thread, evaluations on the worker: the last request sees the final graph."""
    g.add_node("t.number", "n")
    prev = "n"
    for i in range(30):
        g.add_node("t.add", f"a{i}")
        g.link(f"{prev}.value", f"a{i}.a")
        prev = f"a{i}"
    ev = Evaluator(g)
    futures = []
    for step in range(60):
        g.set_param("n", "value", float(step % 7))
        g.set_param(f"a{step % 30}", "k", float(step % 5))
        if step % 9 == 0:
            g.set_bypass(f"a{step % 30}", step % 2 == 0)
        futures.append(ev.submit())
    last = futures[-1].result(timeout=10)
    for f in futures[:-1]:
        assert f.done()
    fresh = Evaluator(g)
    want = fresh.evaluate()
    assert {k: s.status for k, s in last.items()} == {k: s.status for k, s in want.items()}
    assert ev.value(prev, "value") == fresh.value(prev, "value")
    ev.close()


def test_invalidate_forces_a_recompute_of_the_cone(g):
    diamond(g)
    ev = Evaluator(g)
    ev.evaluate()
    ev.invalidate("a")
    assert ev.state("a").status == "stale" and ev.state("b").status == "stale"
    ev.evaluate()
    assert ev.compute_counts == {"s1": 1, "s2": 1, "a": 2, "b": 1, "c": 1}  # b: a's result is the same
    ev.invalidate()
    ev.evaluate()
    assert ev.compute_counts == {"s1": 2, "s2": 2, "a": 3, "b": 2, "c": 2}
    with pytest.raises(KeyError, match="no node 'zz'"):
        ev.invalidate("zz")


def test_linked_unbounded_float_param_refuses_non_finite_values():
    """A finite float passes an unbounded float param as it is; inf and NaN are refused by name,
    an int is made a float."""
    from graph_engine.node import Node, Out, Param
    from graph_engine.registry import Registry

    reg = Registry()

    @reg.register
    class Give(Node):
        type_id = "t.give"
        params = (Param("which", "choice", "finite", choices=("finite", "inf", "nan", "int")),)
        outputs = (Out("value", "any"),)

        def compute(self, ctx, which):
            return {"value": {"finite": 1.5, "inf": math.inf, "nan": math.nan, "int": 2}[which]}

    @reg.register
    class Take(Node):
        type_id = "t.take"
        params = (Param("x", "float", 0.0),)
        outputs = (Out("value", "any"),)

        def compute(self, ctx, x):
            return {"value": x}

    g = Graph(reg)
    g.add_node("t.give", "src")
    g.add_node("t.take", "dst")
    g.link("src.value", "dst.x")
    ev = Evaluator(g)
    assert ev.evaluate()["dst"].status == "ok" and ev.value("dst", "value") == 1.5
    for which in ("inf", "nan"):
        g.set_param("src", "which", which)
        st = ev.evaluate()["dst"]
        assert st.status == "error", which
        expected = "linked value from src.value: param 'x': expected a finite number"
        assert st.messages[0].startswith(expected), st.messages
    g.set_param("src", "which", "int")
    assert ev.evaluate()["dst"].status == "ok"
    v = ev.value("dst", "value")
    assert v == 2.0 and type(v) is float


def test_each_node_is_timed_alone(g):
    """A node's time is its own compute's: not its predecessor's, nor an observer's, nor a failed node's."""
    g.add_node("t.slow", "slow", params={"steps": 50})  # about 0.1 s (50 steps of 2 ms)
    g.add_node("t.add", "after")
    g.link("slow.value", "after.a")
    g.add_node("t.fail", "bad", params={"how": "value"})
    g.add_node("t.add", "late")
    g.link("after.value", "late.a")
    ev = Evaluator(g)
    slept = []

    def observer(node_id, state):
        if node_id == "after":
            time.sleep(0.1)
            slept.append(node_id)

    stop = ev.events.connect("node_state", observer)
    states = ev.evaluate()
    assert slept == ["after"]
    assert states["slow"].time >= 0.09
    assert states["after"].time < 0.05 and states["late"].time < 0.05 and states["bad"].time < 0.05
    stop()
    g.set_param("slow", "steps", 51)
    states = ev.evaluate()  # no observer: one clock read a node
    assert states["slow"].time >= 0.1 and 0.0 < states["after"].time < 0.05


def test_a_node_with_one_link_gets_its_values_by_name_and_its_faults_named(reg):
    """The common node (one link, one output, no defaults) takes the engine's short run: the same values
    in the same order, the same checks and the same messages as any other node."""
    seen = []

    class Kw(Node):
        type_id = "t.kw"
        inputs = (In("x", "float"),)
        params = (Param("b", "float", 2.0), Param("c", "int", 3), Param("k", "float", 0.0, max=10.0))
        outputs = (Out("value", "float"),)

        def compute(self, ctx, **kw):
            seen.append(list(kw.items()))
            return {"value": kw.get("x", 0.0) + kw["k"]}

    class KwParams(Kw):
        type_id = "t.kw_params"
        inputs = ()

    class Shape(Node):
        type_id = "t.shape"
        inputs = (In("a", "float"),)
        params = (Param("how", "choice", "ok", choices=("ok", "missing", "extra", "list", "raise")),)
        outputs = (Out("x", "float"),)

        def compute(self, ctx, a, how):
            if how == "raise":
                raise ValueError(f"cannot use a = {a}")
            return {"ok": {"x": a}, "missing": {"y": a}, "extra": {"x": a, "y": a}, "list": [("x", a)]}[how]

    reg.register(Kw)
    reg.register(KwParams)
    reg.register(Shape)
    g = Graph(reg)
    g.add_node("t.number", "n", params={"value": 4.0})
    g.add_node("t.kw", "input")  # linked input: after the params
    g.add_node("t.kw_params", "param")  # linked param: in its place among the params
    g.add_node("t.shape", "s")
    g.link("n.value", "input.x")
    g.link("input.value", "param.k")
    g.link("n.value", "s.a")
    ev = Evaluator(g)
    states = ev.evaluate()
    assert states["param"].status == "ok" and ev.value("param", "value") == 4.0
    assert seen == [[("b", 2.0), ("c", 3), ("k", 0.0), ("x", 4.0)], [("b", 2.0), ("c", 3), ("k", 4.0)]]
    assert ev.value("s", "x") == 4.0
    g.set_param("n", "value", 12.0)  # over param's k <= 10
    assert ev.evaluate()["param"].messages == ["linked value from input.value: param 'k': must be <= 10.0, got 12.0"]
    expected = {
        "missing": "compute returned no value for output 'x' (outputs: ['x'])",
        "extra": "compute returned unknown output 'y' (outputs: ['x'])",
        "list": "compute returned list, expected a dict of outputs ['x']",
        "raise": "ValueError: cannot use a = 12.0",
    }
    for how, msg in expected.items():
        g.set_param("s", "how", how)
        st = ev.evaluate()["s"]
        assert st.status == "error" and st.messages == [msg], how
    g.set_param("s", "how", "ok")
    assert ev.evaluate()["s"].status == "ok" and ev.value("s", "x") == 12.0


def test_the_keyword_caller_is_made_of_identifiers_only():
    """The short run's caller writes param names into a call: only names that are identifiers (and not
    keywords) are written, and the names of its own arguments used as param names mean the params."""
    from graph_engine.evaluate import _caller

    def compute(ctx, **kw):
        return ctx, kw

    call = _caller(("v", "params", "ctx2", "compute"), 1)
    assert call(compute, "C", 7.0, (1.0, 0.0, 2.0, 3.0)) == ("C", {"v": 1.0, "params": 7.0, "ctx2": 2.0,
                                                                    "compute": 3.0})
    for names in (("a", "__import__('os').system('x')"), ("a", "b c"), ("a", "lambda"), ("a", "x=1, y")):
        assert _caller(names, 0) is None  # such a node calls compute with ** of its values
