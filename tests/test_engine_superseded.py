"""A large result that is quick to make replaces the one it supersedes in the cache; slow or small ones are kept."""
from __future__ import annotations

import time

import numpy as np

from graph_engine import Evaluator, Graph, Node, Out, Param, Registry
from graph_engine import evaluate as ev_module


class Big(Node):
    type_id = "t.big"
    params = (Param("x", "float", 1.0), Param("n", "int", 1 << 18), Param("sleep", "float", 0.0))
    outputs = (Out("value", "any"),)

    def compute(self, ctx, x, n, sleep):
        time.sleep(sleep)
        return {"value": np.full(n, x)}


def _graph(**params):
    reg = Registry()
    reg.register(Big)
    g = Graph(reg)
    g.add_node("t.big", "b", params=params)
    return g


def _values_cached(ev):
    return sorted(float(v[0]["value"][0]) for k, v in ev.cache._d.items())


def test_a_large_quick_result_forgets_the_one_it_replaces():
    g = _graph(n=1 << 18)  # 2 MB
    ev = Evaluator(g)
    for x in (1.0, 2.0, 3.0):
        g.set_param("b", "x", x)
        ev.evaluate()
    assert _values_cached(ev) == [3.0]
    g.set_param("b", "x", 2.0)  # back to an earlier value: made again
    n = ev.compute_count
    assert float(ev.evaluate() and ev.values("b")["value"][0]) == 2.0 and ev.compute_count == n + 1


def test_small_or_slow_results_stay_for_going_back(monkeypatch):
    g = _graph(n=1000)  # 8 kB: kept
    ev = Evaluator(g)
    for x in (1.0, 2.0, 3.0):
        g.set_param("b", "x", x)
        ev.evaluate()
    assert _values_cached(ev) == [1.0, 2.0, 3.0]
    monkeypatch.setattr(ev_module, "SUPERSEDED_SECONDS", 0.01)
    g = _graph(n=1 << 18, sleep=0.02)  # large but slow to make: kept
    ev = Evaluator(g)
    for x in (1.0, 2.0):
        g.set_param("b", "x", x)
        ev.evaluate()
    assert _values_cached(ev) == [1.0, 2.0]
    g.set_param("b", "x", 1.0)
    n = ev.compute_count
    ev.evaluate()
    assert ev.compute_count == n  # a cache hit
