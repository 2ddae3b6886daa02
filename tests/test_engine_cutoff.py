"""Early cutoff (a recomputed node with equal outputs keeps its output key, so its cone is not
recomputed), 128-bit content keys, and one path for every kind of node."""
from __future__ import annotations

import numpy as np
import pytest

from graph_engine import Cache, Evaluator, Graph, In, Node, Out, Param, Registry
from graph_engine.cache import sizeof
from graph_engine.evaluate import _same


class Clamp(Node):
    """value = x clamped to [lo, hi]"""

    type_id = "cut.clamp"
    params = (Param("x", "float", 0.0), Param("lo", "float", 0.0), Param("hi", "float", 1.0))
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x, lo, hi):
        return {"value": min(max(x, lo), hi)}


class AddOne(Node):
    """value = x + 1"""

    type_id = "cut.add_one"
    inputs = (In("x", "float", optional=True, default=0.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x):
        return {"value": x + 1.0}


class Grid(Node):
    """an array depending on n only through its sign"""

    type_id = "cut.grid"
    params = (Param("n", "int", 1),)
    outputs = (Out("array"),)

    def compute(self, ctx, n):
        return {"array": np.full((300, 300), 1.0 if n > 0 else -1.0)}


class Total(Node):
    type_id = "cut.total"
    inputs = (In("array"),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, array):
        return {"value": float(array.sum())}


class Clock(Node):
    """uncacheable: runs every time, with an output that rarely changes"""

    type_id = "cut.clock"
    cacheable = False
    params = (Param("every", "int", 1000),)
    outputs = (Out("value", "float"),)
    ticks = 0

    def compute(self, ctx, every):
        Clock.ticks += 1
        return {"value": float(Clock.ticks // every)}


@pytest.fixture
def reg():
    r = Registry()
    for cls in (Clamp, AddOne, Grid, Total, Clock):
        r.register(cls)
    return r


def clamp_chain(reg, n: int = 900) -> tuple[Graph, list[str]]:
    g = Graph(reg)
    g.add_node("cut.clamp", "clamp", params={"x": 5.0})
    ids = [g.add_node("cut.add_one", f"n{i}") for i in range(n)]
    g.link("clamp.value", "n0.x")
    for a, b in zip(ids, ids[1:]):
        g.link(f"{a}.value", f"{b}.x")
    return g, ids


def test_a_change_inside_the_clamped_range_recomputes_one_node_not_its_cone(reg):
    g, ids = clamp_chain(reg)
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value(ids[-1], "value") == 901.0
    before = ev.compute_counts
    g.set_param("clamp", "x", 7.0)  # still clamped to 1.0
    states = ev.evaluate()
    after = ev.compute_counts
    recomputed = {n for n in after if after[n] != before.get(n, 0)}
    assert recomputed == {"clamp"}
    assert all(states[n].status == "ok" for n in ids) and ev.value(ids[-1], "value") == 901.0
    # negative control: a change the clamp lets through recomputes the whole cone
    g.set_param("clamp", "x", 0.5)
    ev.evaluate()
    assert ev.compute_count - sum(after.values()) == 901
    assert ev.value(ids[-1], "value") == 900.5


def test_cutoff_compares_arrays_by_content(reg):
    g = Graph(reg)
    g.add_node("cut.grid", "grid", params={"n": 1})
    g.add_node("cut.total", "total")
    g.link("grid.array", "total.array")
    ev = Evaluator(g)
    ev.evaluate()
    g.set_param("grid", "n", 5)  # same array
    ev.evaluate()
    assert ev.compute_counts == {"grid": 2, "total": 1}
    g.set_param("grid", "n", -5)  # another array
    ev.evaluate()
    assert ev.compute_counts == {"grid": 3, "total": 2} and ev.value("total", "value") == -90_000.0


def test_an_uncacheable_node_runs_every_time_but_its_cone_only_when_its_output_changes(reg):
    g = Graph(reg)
    g.add_node("cut.clock", "clock", params={"every": 3})
    g.add_node("cut.add_one", "a")
    g.link("clock.value", "a.x")
    ev = Evaluator(g)
    Clock.ticks = 0
    ev.evaluate()  # tick 1 -> 0.0
    ev.evaluate()  # tick 2 -> 0.0: a is not recomputed
    assert ev.compute_counts == {"clock": 2, "a": 1}
    ev.evaluate()  # tick 3 -> 1.0
    assert ev.compute_counts == {"clock": 3, "a": 2} and ev.value("a", "value") == 2.0


def test_keys_are_interned_signatures_and_undo_still_hits_the_cache(reg):
    g, ids = clamp_chain(reg, 5)
    cache = Cache()
    cache.put(("warm start", 3), "a node library's own entry")  # any hashable key still works
    ev = Evaluator(g, cache=cache)
    ev.evaluate()
    keys = [k for k in list(cache._d) if not isinstance(k, tuple)]
    assert len(keys) == 6 and all(type(k) is int for k in keys) and len(set(keys)) == 6
    # a key stands for its signature, compared for equality: never shared by two signatures; the clamp (no
    # inputs) is keyed by its head (type, params, bypass), the nodes below by (head key, input's output key)
    sigs = {cache_sig for cache_sig, k in cache._keys.items() if k in keys}
    heads = {head for head, k in cache._heads.items() if k in keys}
    assert len(sigs) == 5 and len(heads) == 1
    assert {cache.key(sig) for sig in sigs} | {cache.head_key(h) for h in heads} == set(keys)
    assert all(type(part) is int for sig in sigs for part in sig)  # signatures of small integers
    assert cache.get(("warm start", 3)) == "a node library's own entry"
    n = ev.compute_count
    g.set_param("clamp", "x", 0.25)
    ev.evaluate()
    g.set_param("clamp", "x", 5.0)  # back: every node is a cache hit
    states = ev.evaluate()
    assert ev.compute_count == n + 6 and all(states[i].cached for i in ids)


def test_distinct_params_give_distinct_keys(reg):
    # params keys are compared for equality: values that compare equal in Python are still apart
    from graph_engine.evaluate import _params_key

    pairs = [({"x": 1.0}, {"x": 1}), ({"x": "1"}, {"x": 1}), ({"a": [1, 2]}, {"a": [12]}),
             ({"a": 0.1 + 0.2}, {"a": 0.3}), ({"x": -0.0}, {"x": 0.0})]
    for a, b in pairs + [({"x": True}, {"x": 1}), ({"x": [1.0]}, {"x": (1.0,)}), ({"x": 0.0}, {"x": "0.0"})]:
        assert _params_key(a) != _params_key(b)
        assert _params_key(a) == _params_key(dict(a))
    assert len({_params_key(p) for p, _ in pairs}) == len(pairs)


def test_exact_equality_of_values():
    a = np.arange(12.0).reshape(3, 4)
    assert _same({"a": a, "n": [1, 2.5, "x"]}, {"a": a.copy(), "n": [1, 2.5, "x"]})
    assert not _same(a, a.T.copy()) and not _same(a, a.astype(np.float32)) and not _same(a, a[:, ::-1])
    assert not _same(np.array([0.0]), np.array([-0.0]))
    assert not _same(float("nan"), float("nan")) and not _same(True, 1) and not _same(1, 1.0)
    big = np.random.default_rng(0).random(400_000)
    other = big.copy()
    other[-1] += 1e-16 if other[-1] < 0.5 else -1e-16
    assert _same(big, big.copy()) and not _same(big, other)

    class Net:
        def __init__(self, pts):
            self.points = pts

    assert _same(Net(a), Net(a.copy())) and not _same(Net(a), Net(a + 1))


def test_a_key_is_never_shared_by_two_signatures():
    cache = Cache()
    cache.KEY_LIMIT = 64  # signatures forgotten often: asked for again, they get new keys
    sigs = [(b"t", f"p{k % 300}", k % 2 == 0, k % 7) for k in range(2000)]
    seen: dict = {}
    for sig in sigs:
        k = cache.key(sig)
        assert seen.setdefault(k, sig) == sig  # a key handed out again is for the same signature
    assert cache.key(sigs[-1]) == cache.key(sigs[-1]) and cache.key((0.0,)) != cache.key((-0.0, 1))


def test_a_stored_result_keeps_its_key_when_signatures_are_forgotten():
    cache = Cache()
    cache.KEY_LIMIT = 64
    k, hit = cache.lookup((b"kept",))
    assert hit is None
    cache.put(k, "result")
    gone = cache.key((b"gone",))
    for n in range(1000):  # many new signatures: the table is trimmed several times
        cache.key((b"other", n))
    assert len(cache._keys) <= 64
    assert cache.lookup((b"kept",)) == (k, ("result", sizeof("result")))
    assert cache.key((b"gone",)) != gone  # its result was never stored: a new key, never the old one reused


def test_head_keys_survive_forgotten_signatures_and_are_never_shared():
    cache = Cache()
    cache.KEY_LIMIT = 64
    head = (b"type", ("p",), False)
    h = cache.head_key(head)
    assert cache.key(head) != h  # the same tuple as a signature: another key
    for n in range(1000):  # signatures trimmed many times: the head keeps its key
        cache.key((h, n))
    assert cache.head_key(head) == h
    seen: dict = {}
    for n in range(2000):  # heads trimmed too: a head asked for again may get a new key, never another's
        hd = (b"type", (n % 300,), n % 2 == 0)
        k = cache.head_key(hd)
        assert seen.setdefault(k, hd) == hd
    assert len(cache._heads) <= 64 and h not in set(cache._keys.values())


def test_undo_hits_the_cache_after_signatures_are_forgotten(reg):
    g, ids = clamp_chain(reg, 5)
    cache = Cache()
    cache.KEY_LIMIT = 32
    ev = Evaluator(g, cache=cache)
    g.set_param("clamp", "x", 0.2)
    ev.evaluate()
    g.set_bypass("n2", True)  # n2's head changes: its old head is in no stored signature's key
    g.set_param("clamp", "x", 0.3)
    ev.evaluate()
    for n in range(1000):  # other signatures, never stored: the table is trimmed to the stored results' keys
        cache.key((b"other", n))
    n = ev.compute_count
    g.set_bypass("n2", False)
    g.set_param("clamp", "x", 0.2)  # back to stored results: every node a hit
    states = ev.evaluate()
    assert ev.compute_count == n and all(states[i].cached for i in ids)
    assert ev.value(ids[-1], "value") == pytest.approx(5.2)


def test_a_node_without_successors_then_linked_gives_its_new_successor_the_right_value(reg):
    g = Graph(reg)
    g.add_node("cut.clamp", "clamp", params={"x": 5.0})
    ev = Evaluator(g)
    ev.evaluate()
    g.set_param("clamp", "x", 7.0)  # recomputed, output equal: nothing downstream to cut off yet
    ev.evaluate()
    g.add_node("cut.add_one", "after")
    g.link("clamp.value", "after.x")
    ev.evaluate()
    assert ev.value("after", "value") == 2.0
    g.set_param("clamp", "x", 9.0)  # equal output again, now with a successor: it is cut off
    before = ev.compute_counts
    ev.evaluate()
    assert ev.compute_counts["after"] == before["after"] and ev.compute_counts["clamp"] == before["clamp"] + 1
    g.set_param("clamp", "x", 0.25)  # negative control: a new output reaches it
    ev.evaluate()
    assert ev.value("after", "value") == 1.25
