"""The engine's own cost, on real library nodes, side by side with ryvencore and with bare calls.

A chain of 1000 ``math.add`` nodes from the node library, each one's output linked into the
next one's param ``a`` (a linked param: the engine validates every value it passes), measured
in one process, interleaved, best of several rounds:

* ``plain``: the same 1000 ``compute`` calls in a Python loop (the work itself, no engine);
* ``floor``: what the engine must do per node at the least, in a bare loop: validate the
  linked value (a finite float passes the unbounded float param without a call, as in the
  engine), call ``compute`` with its inputs by keyword (as the engine's callers do, not with
  ``**`` of a dict, which costs several times as much), time it (one clock read a node, as in
  the engine), check its outputs, key its signature (``Cache.key`` of the head's key and the
  input's key) and keep the result for the cache — the limit of this design; its cache is kept
  from run to run, as the engine's is;
* ``engine``: the first node's param changed, evaluate: every node gets a new key, misses the
  cache and runs (dirty propagation, BLAKE2b keys, input gathering and validation, output
  checks, early-cutoff comparison, states and cache inserts included);
* ``ryvencore`` (when installed: the optional ``bench`` extra): the same chain of the same
  library computes in ryvencore 0.5's data flow, the first node's input changed and pushed;
* ``single_change``: the last node's param changed, evaluate: one node's work plus finding it;
* ``cutoff``: a clamp in front of the chain, its input moved inside the clamped range: one
  node recomputed, its output key unchanged, so the 1000 below are not even visited;
* ``keys``: the cost of one key: a new signature interned by ``Cache.key`` (what the engine
  does), BLAKE2b-128 of the concatenated parts, and a 64-bit ``hash`` (which could collide);
* ``help``: the CPU time of ``hyparflow --help`` against ``python -c pass``.

Prints ``engine_us_per_node``, ``floor_us_per_node``, ``engine_vs_floor``, ``ryvencore_us_per_node``,
``ratio_vs_ryvencore`` (goal <= 0.3), ``ratio_floor_vs_ryvencore`` (the floor's, the ratio within reach),
``single_change_1000_us`` (goal <= 20), ``cutoff_1000_us``,
``key_intern_us``/``key_blake2b_us``/``key_hash_us``, ``help_cpu_ratio`` (goal <= 3) and the load
average.

Run: ``.venv/bin/python benchmarks/bench_engine.py [--nodes N] [--repeats R]``
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from graph_engine import Cache, Evaluator, Graph, Node, Out, Param, Registry
from nodes.library import register as register_library
from nodes.math import Add


class Clamp(Node):
    """value = x clamped to [0, 1] (the cut-off measurement's first node)."""

    type_id = "bench.clamp"
    params = (Param("x", "float", 5.0),)
    outputs = (Out("value", "float"),)

    def compute(self, ctx, x):
        return {"value": min(max(x, 0.0), 1.0)}


def build_chain(n: int, *, clamp: bool = False) -> tuple[Graph, list[str]]:
    reg = Registry()
    register_library(reg)
    reg.register(Clamp)
    g = Graph(reg)
    ids = [g.add_node("math.add", f"n{i}", params={"b": 1.0}) for i in range(n)]
    for a, b in zip(ids, ids[1:]):
        g.link(f"{a}.value", f"{b}.a")
    if clamp:
        g.add_node("bench.clamp", "clamp")
        g.link("clamp.value", f"{ids[0]}.a")
    return g, ids


def plain_calls(n: int) -> float:
    nodes = [Add() for _ in range(n)]
    t0 = time.perf_counter()
    x = 0.0
    for node in nodes:
        x = node.compute(None, a=x, b=1.0)["value"]
    dt = time.perf_counter() - t0
    assert x == float(n)
    return dt


def floor_loop(n: int, cache: Cache) -> float:
    """The engine's least work per node, without the engine: validate, compute by keyword, time, check, key, keep.

    ``cache`` is kept from run to run, as the engine's is (its key table grows and is trimmed alike).
    """
    nodes = [Add() for _ in range(n)]
    spec = Add.params[0]  # the linked param 'a'
    assert spec.kind == "float" and spec.min is None and spec.max is None
    outs = frozenset(o.name for o in Add.outputs)
    head = cache.head_key((hashlib.blake2b(b"math.add", digest_size=16).digest(), (1.0,), False))
    perf = time.perf_counter
    kept = {}
    t0 = ta = perf()
    x, key = 0.0, next(_FLOOR_RUN)  # a new first key each run: all misses, as in the engine's run
    for node in nodes:
        # a finite float passes an unbounded float param as it is (the engine checks it so, inline)
        a = x if type(x) is float and x - x == 0.0 else spec.validate(x)
        res = node.compute(None, a=a, b=1.0)
        dt, ta = (t1 := perf()) - ta, t1
        if type(res) is not dict or res.keys() != outs:
            raise AssertionError(res)
        key = cache.key((head, key))
        kept[key] = (res, (), key, 96 + dt * 0)
        x = res["value"]
    cache.put_many(kept)
    dt = perf() - t0
    assert x == float(n)
    return dt


_FLOOR_RUN = iter(range(-1, -10**12, -1))


def ryvencore_chain(n: int):
    """The same chain in ryvencore (None when it is not installed): each node calls math.add's compute."""
    try:
        import ryvencore as rc
    except ImportError:
        return None

    class RyvenAdd(rc.Node):
        title = "add"
        init_inputs = [rc.NodeInputType()]
        init_outputs = [rc.NodeOutputType()]

        def __init__(self, params):
            super().__init__(params)
            self.b = 1.0
            self.impl = Add()

        def update_event(self, inp=-1):
            d = self.input(0)
            a = d.payload if d is not None else 0.0
            self.set_output_val(0, rc.Data(self.impl.compute(None, a=a, b=self.b)["value"]))

    session = rc.Session()
    session.register_node_types([RyvenAdd])
    flow = session.create_flow("bench")
    nodes = [flow.create_node(RyvenAdd) for _ in range(n)]
    for a, b in zip(nodes, nodes[1:]):
        flow.connect_nodes(a.outputs[0], b.inputs[0])
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20 * n + 1000))  # it pushes recursively
    return nodes


def best(fn, repeats: int) -> float:
    """Smallest of ``repeats`` timings of ``fn()`` (which returns seconds), garbage collector paused."""
    gc.collect()
    gc.disable()
    try:
        return min(fn() for _ in range(repeats))
    finally:
        gc.enable()


def child_cpu(argv: list[str]) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    n, r = args.nodes, args.repeats

    g, ids = build_chain(n)
    ev = Evaluator(g)
    ev.evaluate()
    assert ev.value(ids[-1], "value") == float(n)
    first, last = ids[0], ids[-1]
    counter = iter(range(2, 10**9))

    def engine() -> float:
        g.set_param(first, "b", float(next(counter)))  # a new value each time: all cache misses
        t0 = time.perf_counter()
        states = ev.evaluate()
        dt = time.perf_counter() - t0
        assert states[last].status == "ok" and not states[last].cached
        return dt

    def single_change() -> float:
        g.set_param(last, "b", float(next(counter)))
        t0 = time.perf_counter()
        ev.evaluate()
        return time.perf_counter() - t0

    ry = ryvencore_chain(n)

    def ryven() -> float:
        ry[0].b = float(next(counter))
        t0 = time.perf_counter()
        ry[0].update()
        dt = time.perf_counter() - t0
        assert ry[-1].outputs[0].val.payload == ry[0].b + (n - 1)
        return dt

    gc_, cut_ids = build_chain(n, clamp=True)
    cut = Evaluator(gc_)
    cut.evaluate()
    xs = iter(float(v) for v in range(6, 10**9))  # 5.0 is the start: a cache hit

    def cutoff() -> float:
        gc_.set_param("clamp", "x", next(xs))  # always above 1: the clamp gives 1.0 every time
        before = cut.compute_count
        t0 = time.perf_counter()
        cut.evaluate()
        dt = time.perf_counter() - t0
        assert cut.compute_count - before == 1
        return dt

    parts = (os.urandom(16), os.urandom(16), b"\0", os.urandom(16))
    ints = (hash(parts[0]), hash(parts[1]), False, hash(parts[3]))
    keyed = Cache()
    fresh = iter(range(10**12))
    head = keyed.head_key((parts[0], parts[1], False))  # interned once per params entry, as in the engine

    def key_intern() -> float:
        t0 = time.perf_counter()
        for _ in range(10_000):
            keyed.key((head, next(fresh)))  # a new signature each time, as after a change
        return (time.perf_counter() - t0) / 10_000

    def key_blake() -> float:
        t0 = time.perf_counter()
        for _ in range(10_000):
            hashlib.blake2b(parts[0] + parts[1] + parts[2] + parts[3], digest_size=16).digest()
        return (time.perf_counter() - t0) / 10_000

    def key_hash() -> float:
        t0 = time.perf_counter()
        for _ in range(10_000):
            hash(ints)
        return (time.perf_counter() - t0) / 10_000

    floor_cache = Cache()  # kept across runs, like the engine's
    res: dict[str, list[float]] = {k: [] for k in ("plain", "floor", "engine", "ryven", "single", "cutoff", "intern",
                                                   "blake", "hash")}
    for _ in range(r):  # interleaved, so machine noise hits them alike
        res["plain"].append(best(lambda: plain_calls(n), 3))
        res["floor"].append(best(lambda: floor_loop(n, floor_cache), 3))
        res["engine"].append(best(engine, 3))
        if ry is not None:
            res["ryven"].append(best(ryven, 3))
        res["single"].append(best(single_change, 10))
        res["cutoff"].append(best(cutoff, 3))
        res["intern"].append(best(key_intern, 3))
        res["blake"].append(best(key_blake, 3))
        res["hash"].append(best(key_hash, 3))
    b = {k: min(v) for k, v in res.items() if v}

    exe = Path(sys.executable)
    pass_cpu = min(child_cpu([str(exe), "-c", "pass"]) for _ in range(5))
    help_cpu = min(child_cpu([str(exe.with_name("hyparflow")), "--help"]) for _ in range(5))

    print(f"nodes={n} repeats={r}")
    print(f"plain_calls_us_per_node={b['plain'] / n * 1e6:.2f}")
    print(f"engine_us_per_node={b['engine'] / n * 1e6:.2f}")
    print(f"engine_overhead_us_per_node={(b['engine'] - b['plain']) / n * 1e6:.2f}")
    print(f"floor_us_per_node={b['floor'] / n * 1e6:.2f}  (its cache kept across runs, as the engine's)")
    print(f"engine_vs_floor={b['engine'] / b['floor']:.2f}")
    if "ryven" in b:
        print(f"ryvencore_us_per_node={b['ryven'] / n * 1e6:.2f}")
        print(f"ratio_vs_ryvencore={b['engine'] / b['ryven']:.2f}  (goal <= 0.3)")
        print(f"ratio_floor_vs_ryvencore={b['floor'] / b['ryven']:.2f}  (the least this design can reach)")
    else:
        print("ryvencore_us_per_node=nan  (not installed: pip install 'hyparflow[bench]')")
    print(f"single_change_{n}_us={b['single'] * 1e6:.1f}  (goal <= 20)")
    print(f"cutoff_{n}_us={b['cutoff'] * 1e6:.1f}  (1 node recomputed, the {n} below it not visited)")
    print(f"key_intern_us={b['intern'] * 1e6:.3f}")
    print(f"key_blake2b_us={b['blake'] * 1e6:.3f}")
    print(f"key_hash_us={b['hash'] * 1e6:.3f}")
    print(f"help_cpu_s={help_cpu:.3f} python_pass_cpu_s={pass_cpu:.3f}")
    print(f"help_cpu_ratio={help_cpu / max(pass_cpu, 1e-3):.2f}  (goal <= 3)")
    print(f"loadavg={os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
