"""Bounded work for any input: subgraph nesting, subgraph fan-out and the points of subgraph
instances are refused by name, quickly, under an address-space limit."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from bounded import run_cli_bounded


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
    """Level k includes level k-1 twice (with different inputs, so no cache hit saves it)."""
    _file(tmp_path / "f0.json", [number()], inputs={"value": "a.value"}, outputs={"out": "a.value"})
    for k in range(1, depth + 1):
        nodes = [sub("s0", f"f{k - 1}.json", value=1.0), sub("s1", f"f{k - 1}.json", value=2.0),
                 {"id": "sum", "type": "demo.add", "type_version": 1, "params": {}}, number("v")]
        links = [{"from": "s0.out", "to": "sum.a"}, {"from": "s1.out", "to": "sum.b"}]
        _file(tmp_path / f"f{k}.json", nodes, links, inputs={"value": "v.value"}, outputs={"out": "sum.value"})
    return tmp_path / f"f{depth}.json"


def test_a_chain_of_150_subgraphs_is_refused_by_its_nesting_limit(tmp_path):
    r = run_cli_bounded(["run", chain(tmp_path, 150), "--out", tmp_path / "out"])
    assert r["result"] is not None, r["stderr"][-2000:]
    assert r["result"]["exit"] == 2 and r["result"]["cpu_seconds"] < 2.0
    assert "nests subgraphs more than 32 levels deep (c149.json -> c148.json -> ... -> c117.json)" in r["stderr"]
    assert r["stderr"].count("nests subgraphs") == 2 and ")))" not in r["stderr"]  # once per problem, not per level


def test_a_chain_within_the_limit_runs(tmp_path):
    r = run_cli_bounded(["run", chain(tmp_path, 30), "--out", tmp_path / "out", "--set", "value=4"])
    assert r["result"]["exit"] == 0, r["stdout"] + r["stderr"]
    assert "output   out = 4.0" in r["stdout"]


def test_a_subgraph_fan_out_bomb_is_refused_by_the_node_budget(tmp_path):
    r = run_cli_bounded(["run", fan_out(tmp_path, 20), "--out", tmp_path / "out"])
    assert r["result"] is not None, r["stderr"][-2000:]
    assert r["result"]["exit"] == 1 and r["result"]["cpu_seconds"] < 2.0
    expanded = 2 * (5 * 2**19 - 3) + 1  # an instance of level k runs 5 * 2**k - 3 nodes
    assert f"this evaluation would run {expanded:,} nodes counting those inside subgraphs" in r["stdout"]
    assert "over the budget of 100,000 (raise it with --max-nodes)" in r["stdout"]


def test_the_node_budget_is_a_cli_option(tmp_path):
    graph = fan_out(tmp_path, 6)  # 315 nodes expanded
    assert run_cli_bounded(["run", graph, "--out", tmp_path / "o", "--max-nodes", "314"])["result"]["exit"] == 1
    r = run_cli_bounded(["run", graph, "--out", tmp_path / "o", "--max-nodes", "315"])
    assert r["result"]["exit"] == 0, r["stdout"]
    assert "output   out = 96.0" in r["stdout"]  # 2**5 pairs of leaves (1.0 + 2.0)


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
