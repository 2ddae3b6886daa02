"""Engine overhead on a 1000-node chain of trivial nodes (each adds ``step`` to its input).

Measured side by side in one run, best of several repeats:

* ``plain``: the same 1000 ``compute`` calls made directly in a Python loop
  (the work itself, no engine);
* ``full``: change the *first* node's param, evaluate — all 1000 nodes get
  new content keys, miss the cache and run (dirty propagation, key hashing,
  input gathering, output checks, states, cache inserts included);
* ``cold``: a fresh Evaluator on the same graph, planning included
  (topological order, wiring, contexts);
* ``reeval_last``: change the *last* node's param, evaluate — one node's work
  plus the dirty check;
* ``undo_last``: set that param back — a cache hit.

Prints ``engine_overhead_us_per_node`` = (full - plain) / 1000,
``reeval_last_node_us`` and ``ratio_vs_plain_calls`` = full / plain.

Run: ``.venv/bin/python benchmarks/bench_engine.py [--nodes N] [--repeats R]``
"""
from __future__ import annotations

import argparse
import gc
import time

from graph_engine import Evaluator, Graph, In, Node, Out, Param, Registry


class AddStep(Node):
    """value = x + step"""

    type_id = "bench.add_step"
    inputs = (In("x", "float", optional=True, default=0.0),)
    params = (Param("step", "float", 1.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x, step):
        return {"value": x + step}


def build_chain(n: int) -> tuple[Graph, list[str]]:
    reg = Registry()
    reg.register(AddStep)
    g = Graph(reg)
    ids = [g.add_node("bench.add_step", f"n{i}") for i in range(n)]
    for a, b in zip(ids, ids[1:]):
        g.link(f"{a}.value", f"{b}.x")
    return g, ids


def plain_calls(n: int) -> float:
    nodes = [AddStep() for _ in range(n)]
    ctx = None
    t0 = time.perf_counter()
    x = 0.0
    for node in nodes:
        x = node.compute(ctx, x=x, step=1.0)["value"]
    dt = time.perf_counter() - t0
    assert x == float(n)
    return dt


def best(fn, repeats: int) -> float:
    """Smallest of ``repeats`` timings of ``fn()`` (which returns seconds), garbage collector paused."""
    gc.collect()
    gc.disable()
    try:
        return min(fn() for _ in range(repeats))
    finally:
        gc.enable()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    n, r = args.nodes, args.repeats

    g, ids = build_chain(n)
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value(ids[-1], "value") == float(n)
    first, last = ids[0], ids[-1]
    counter = iter(range(2, 10**9))

    def full() -> float:
        g.set_param(first, "step", float(next(counter)))  # a new value each time: all cache misses
        t0 = time.perf_counter()
        states = ev.evaluate()
        dt = time.perf_counter() - t0
        assert states[last].status == "ok" and not states[last].cached
        return dt

    def cold() -> float:
        e2 = Evaluator(g)
        t0 = time.perf_counter()
        e2.evaluate()
        return time.perf_counter() - t0

    def reeval_last() -> float:
        g.set_param(last, "step", float(next(counter)))
        t0 = time.perf_counter()
        ev.evaluate()
        return time.perf_counter() - t0

    def undo_last() -> float:
        old = ev.value(last, "value") - ev.value(ids[-2], "value")
        g.set_param(last, "step", old + 1.0)
        ev.evaluate()
        before = ev.compute_count
        g.set_param(last, "step", old)
        t0 = time.perf_counter()
        ev.evaluate()
        dt = time.perf_counter() - t0
        assert ev.compute_count == before, "setting a param back must be a cache hit"
        return dt

    def noop() -> float:
        t0 = time.perf_counter()
        ev.evaluate()
        return time.perf_counter() - t0

    # interleave the measurements so machine noise hits them alike; best of r rounds
    res = {"plain": [], "full": [], "cold": [], "reeval": [], "undo": [], "noop": []}
    for _ in range(r):
        res["plain"].append(best(lambda: plain_calls(n), 3))
        res["full"].append(best(full, 3))
        res["reeval"].append(best(reeval_last, 10))
        res["undo"].append(best(undo_last, 10))
        res["noop"].append(best(noop, 10))
    for _ in range(max(3, r // 3)):
        res["cold"].append(best(cold, 2))
    b = {k: min(v) for k, v in res.items()}

    before = ev.compute_count
    g.set_param(last, "step", 123.0)
    ev.evaluate()
    recomputed = ev.compute_count - before

    print(f"nodes={n} repeats={r}")
    print(f"plain_calls_us={b['plain'] * 1e6:.1f}")
    print(f"full_eval_us={b['full'] * 1e6:.1f}")
    print(f"cold_eval_with_planning_us={b['cold'] * 1e6:.1f}")
    print(f"engine_overhead_us_per_node={(b['full'] - b['plain']) / n * 1e6:.2f}")
    print(f"cold_overhead_us_per_node={(b['cold'] - b['plain']) / n * 1e6:.2f}")
    print(f"reeval_last_node_us={b['reeval'] * 1e6:.1f}")
    print(f"undo_last_node_us={b['undo'] * 1e6:.1f}")
    print(f"noop_eval_us={b['noop'] * 1e6:.1f}")
    print(f"recomputed_after_last_change={recomputed}")
    print(f"ratio_vs_plain_calls={b['full'] / b['plain']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
