"""Bounded work for any input: subgraph nesting, subgraph fan-out and the points of subgraph
instances are refused by name, quickly, under an address-space limit."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from bounded import run_bounded, run_cli_bounded

_TIMED = """
from graph_engine import cli
from graph_engine.sweep import configured_registry
configured_registry()  # the node library is imported before the clock starts: the refusal is what is timed
t0, c0 = time.perf_counter(), time.process_time()
code = cli.main({argv!r})
print(json.dumps({{"exit": code, "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0}}))
"""


def run_timed(argv, **kw) -> dict:
    """:func:`run_cli_bounded`, with the node packs imported before the clock starts."""
    return run_bounded(_TIMED.format(argv=[str(a) for a in argv]), **kw)


def _file(path: Path, nodes, links=(), inputs=None, outputs=None) -> None:
    path.write_text(json.dumps({"format": "hyparflow-graph", "version": 2, "nodes": list(nodes),
                                "links": list(links), "inputs": inputs or {}, "outputs": outputs or {}}))


def number(nid="a", value=1.0):
    return {"id": nid, "type": "demo.number", "type_version": 1, "params": {"value": value}}


def sub(nid, path, **params):
    return {"id": nid, "type": "graph.subgraph", "type_version": 1, "params": {"path": path, **params}}


def chain(tmp_path: Path, depth: int) -> Path:
    _file(tmp_path / "c0.json", [number()], inputs={"value": "a.value"}, outputs={"out": "a.value"})
    for k in range(1, depth + 1):
        _file(tmp_path / f"c{k}.json", [sub("s", f"c{k - 1}.json")], inputs={"value": "s.value"},
              outputs={"out": "s.out"})
    return tmp_path / f"c{depth}.json"


def fan_out(tmp_path: Path, depth: int) -> Path:
    """Level k includes level k-1 twice, passing down x / 2 and x / 2 + 1/2 of its own input x: every one
    of the 2**k instances below gets a value of its own, so no cache hit can save any of the work."""
    _file(tmp_path / "f0.json", [number()], inputs={"value": "a.value"}, outputs={"out": "a.value"})
    for k in range(1, depth + 1):
        nodes = [number("v"), number("half", 0.5),
                 {"id": "h", "type": "demo.scale", "type_version": 2, "params": {"factor": 0.5}},
                 {"id": "p", "type": "demo.add", "type_version": 1, "params": {}},
                 sub("s0", f"f{k - 1}.json"), sub("s1", f"f{k - 1}.json"),
                 {"id": "sum", "type": "demo.add", "type_version": 1, "params": {}}]
        links = [{"from": "v.value", "to": "h.x"}, {"from": "h.value", "to": "p.a"},
                 {"from": "half.value", "to": "p.b"}, {"from": "h.value", "to": "s0.value"},
                 {"from": "p.value", "to": "s1.value"},
                 {"from": "s0.out", "to": "sum.a"}, {"from": "s1.out", "to": "sum.b"}]
        _file(tmp_path / f"f{k}.json", nodes, links, inputs={"value": "v.value"}, outputs={"out": "sum.value"})
    return tmp_path / f"f{depth}.json"


def fan_out_value(x: float, depth: int) -> float:
    """What fan_out's top level computes for its input x (in the engine's order of additions)."""
    if depth == 0:
        return x
    h = x * 0.5
    return fan_out_value(h, depth - 1) + fan_out_value(h + 0.5, depth - 1)


def fan_out_nodes(depth: int) -> int:
    """The nodes an evaluation of fan_out's top level runs, counting those inside every instance."""
    instance = 2  # an instance of level 0: the subgraph node and its one node
    for _ in range(1, depth):
        instance = 1 + 5 + 2 * instance
    return 5 + 2 * instance if depth else 1


def test_a_chain_of_150_subgraphs_is_refused_by_its_nesting_limit(tmp_path):
    r = run_timed(["run", chain(tmp_path, 150), "--out", tmp_path / "out"])
    assert r["result"] is not None, r["stderr"][-2000:]
    assert r["result"]["exit"] == 2 and r["result"]["cpu_seconds"] < 2.0
    assert "nests subgraphs more than 32 levels deep (c149.json -> c148.json -> ... -> c117.json)" in r["stderr"]
    assert r["stderr"].count("nests subgraphs") == 2 and ")))" not in r["stderr"]  # once per problem, not per level


def test_a_chain_within_the_limit_runs(tmp_path):
    r = run_cli_bounded(["run", chain(tmp_path, 30), "--out", tmp_path / "out", "--set", "value=4"])
    assert r["result"]["exit"] == 0, r["stdout"] + r["stderr"]
    assert "output   out = 4.0" in r["stdout"]


def test_a_subgraph_fan_out_bomb_is_refused_by_the_node_budget(tmp_path):
    """2**20 instances, each with inputs of its own (a release without the budget ran them all: hours)."""
    r = run_timed(["run", fan_out(tmp_path, 20), "--out", tmp_path / "out"], seconds=30)
    assert r["result"] is not None, r["stderr"][-2000:]
    assert r["result"]["exit"] == 1 and r["result"]["cpu_seconds"] < 2.0
    assert f"this evaluation would run {fan_out_nodes(20):,} nodes counting those inside subgraphs" in r["stdout"]
    assert "over the budget of 100,000 (raise it with --max-nodes)" in r["stdout"]


def test_the_node_budget_is_a_cli_option(tmp_path):
    graph = fan_out(tmp_path, 6)
    need = fan_out_nodes(6)
    assert need == 505  # 5 nodes per level and two instances of the level below
    r = run_cli_bounded(["run", graph, "--out", tmp_path / "o", "--max-nodes", str(need - 1)])
    assert r["result"]["exit"] == 1 and f"would run {need:,} nodes" in r["stdout"]
    r = run_cli_bounded(["run", graph, "--out", tmp_path / "o", "--max-nodes", str(need), "--json"])
    assert r["result"]["exit"] == 0, r["stdout"]
    report = json.loads(r["stdout"][:r["stdout"].rindex("\n{")])
    assert report["outputs"]["out"] == fan_out_value(1.0, 6)  # the 64 leaves, each a value of its own
    leaves = {1.0}
    for _ in range(6):
        leaves = {y for x in leaves for y in (x * 0.5, x * 0.5 + 0.5)}
    assert len(leaves) == 64


def test_points_of_subgraph_instances_add_up_to_one_budget(tmp_path):
    _file(tmp_path / "grid.json", [{"id": "g", "type": "demo.grid", "type_version": 1, "params": {"n": 300}}],
          inputs={"n": "g.n"}, outputs={"points": "g.points"})
    many = [sub(f"s{i}", "grid.json", n=300 + i) for i in range(60)]  # 60 x 90,000 points
    _file(tmp_path / "many.json", many, outputs={f"p{i}": f"s{i}.points" for i in range(60)})
    r = run_cli_bounded(["run", tmp_path / "many.json", "--out", tmp_path / "o", "--max-points", "1000000"])
    assert r["result"]["exit"] == 1, r["stdout"] + r["stderr"]
    assert "subgraph instances of this evaluation to 1,0" in r["stdout"]
    assert "over the budget of 1,000,000" in r["stdout"]
    # each instance alone is within the budget: ten of them pass
    _file(tmp_path / "few.json", many[:10], outputs={f"p{i}": f"s{i}.points" for i in range(10)})
    r = run_cli_bounded(["run", tmp_path / "few.json", "--out", tmp_path / "o", "--max-points", "1000000"])
    assert r["result"]["exit"] == 0, r["stdout"] + r["stderr"]


@pytest.mark.parametrize("missing", ["nothere.json"])
def test_outputs_of_a_subgraph_whose_file_is_missing_say_why(tmp_path, missing):
    _file(tmp_path / "g.json", [sub("s", missing), number("n")], [{"from": "s.out", "to": "n.value"}])
    r = run_cli_bounded(["run", tmp_path / "g.json"])
    assert r["result"]["exit"] == 2
    assert "one of []" not in r["stderr"]
    assert "found 's.out', but the node's ports are unknown: param 'path': graph file 'nothere.json' not found" \
        in r["stderr"]
