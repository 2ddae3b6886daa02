"""Graph files: canonical round trips, atomic saves, migrations, and validation reporting every problem."""
from __future__ import annotations

import json
import os
import stat
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

import demo_nodes  # noqa: E402

from graph_engine import fileformat as ff  # noqa: E402
from graph_engine.evaluate import Evaluator  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"
V0 = FIXTURES / "graph_v0.json"


@pytest.fixture
def reg():
    r = Registry()
    demo_nodes.register(r)
    return r


def doc(**over):
    """A valid v1 document (dict) with top-level keys replaced by ``over``."""
    d = json.loads(DEMO.read_text(encoding="utf-8"))
    d.update(over)
    return d


def problems_of(text, reg) -> list[ff.Problem]:
    with pytest.raises(ff.GraphFileError) as info:
        ff.loads(text, registry=reg)
    assert info.value.problems, "a GraphFileError must list its problems"
    assert str(info.value).count("\n  - ") == len(info.value.problems)
    return info.value.problems


# -- writing -----------------------------------------------------------------------------
def test_round_trip_is_byte_identical(reg, tmp_path):
    g = ff.load(DEMO, registry=reg)
    first = tmp_path / "first.json"
    second = tmp_path / "second.json"
    ff.save(g, first)
    ff.save(ff.load(first, registry=reg), second)
    assert first.read_bytes() == second.read_bytes()
    assert ff.dumps(ff.loads(first.read_bytes(), registry=reg)) == first.read_text(encoding="utf-8")


def test_canonical_text(reg):
    text = ff.dumps(ff.load(DEMO, registry=reg))
    assert text.endswith("}\n") and not text.endswith("\n\n")
    lines = text.splitlines()
    assert lines[1] == '  "format": "hyparflow-graph",'
    top = [ln.split('"')[1] for ln in lines if ln.startswith('  "')]
    assert top == sorted(top) == ["format", "inputs", "layout", "links", "meta", "nodes", "outputs", "version"]
    assert '    {"from": "a.value", "to": "s.x"},' in lines  # one line per link
    assert '      "s": {"pos": [260, 0]},' in lines  # one line per layout entry
    assert all((len(ln) - len(ln.lstrip(" "))) % 2 == 0 for ln in lines)
    assert json.loads(text)["nodes"][0]["params"] == {"value": 2.0}


def test_every_param_is_written_and_partial_params_take_defaults(reg):
    text = json.dumps(doc(nodes=[{"id": "c", "type": "demo.check", "type_version": 1, "params": {}}],
                          links=[], inputs={}, outputs={}, layout={}))
    g = ff.loads(text, registry=reg)
    assert g.node("c").params == {"limit": 10.0, "warn_above": 1e9}
    saved = json.loads(ff.dumps(g))
    assert saved["nodes"][0]["params"] == {"limit": 10.0, "warn_above": 1e9}


def test_moving_a_node_changes_one_line(reg):
    g = ff.load(DEMO, registry=reg)
    before = ff.dumps(g).splitlines()
    g.move_node("s", (300, -20.5))
    after = ff.dumps(g).splitlines()
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert len(before) == len(after) and changed == [('      "s": {"pos": [260, 0]},',
                                                     '      "s": {"pos": [300, -20.5]},')]


def test_node_and_link_order_is_stable(reg):
    g = ff.load(DEMO, registry=reg)
    g.unlink("s.x")
    g.link("a.value", "s.x")  # re-made last: the file order stays by target node
    assert ff.dumps(g) == ff.dumps(ff.load(DEMO, registry=reg))
    g.add_node("demo.number", "z", pos=(5, 5))
    assert json.loads(ff.dumps(g))["nodes"][-1]["id"] == "z"


def test_flags_and_meta_round_trip(reg, tmp_path):
    g = ff.load(DEMO, registry=reg)
    g.set_preview("a", False)
    g.set_bypass("s", True)
    g.meta["title"] = "Käferböck — Pottmann"
    path = ff.save(g, tmp_path / "g.json")
    raw = path.read_bytes()
    assert "Käferböck".encode() in raw  # UTF-8, not \u escapes
    back = ff.load(path, registry=reg)
    assert back.node("a").preview is False and back.node("s").bypass is True
    assert back.meta["title"] == "Käferböck — Pottmann"
    saved = json.loads(raw)
    assert saved["layout"]["nodes"]["a"] == {"pos": [0, 0], "preview": False}
    assert saved["nodes"][1]["bypass"] is True and "bypass" not in saved["nodes"][0]  # bypass changes results
    assert back.base_dir == tmp_path.resolve()


def test_save_is_atomic(reg, tmp_path, monkeypatch):
    target = tmp_path / "graph.json"
    target.write_text("old content\n", encoding="utf-8")
    os.chmod(target, 0o640)
    g = ff.load(DEMO, registry=reg)

    def crash(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="simulated"):
        ff.save(g, target)
    assert target.read_text(encoding="utf-8") == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["graph.json"]  # no temp file left behind
    monkeypatch.undo()
    ff.save(g, target)
    assert target.read_text(encoding="utf-8") == ff.dumps(g)
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # permissions of the replaced file kept


def test_save_through_a_symlink_keeps_the_link(reg, tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "graph.json"
    target.write_text("old\n", encoding="utf-8")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    g = ff.load(DEMO, registry=reg)
    ff.save(g, link)
    assert link.is_symlink() and target.read_text(encoding="utf-8") == ff.dumps(g)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["graph.json", "link.json", "real"]


def test_unserialisable_meta_fails_before_touching_the_file(reg, tmp_path):
    target = tmp_path / "graph.json"
    target.write_text("old\n", encoding="utf-8")
    g = ff.load(DEMO, registry=reg)
    g.meta["title"] = "\ud800"  # a lone surrogate cannot be written as UTF-8
    with pytest.raises(UnicodeEncodeError):
        ff.save(g, target)
    assert target.read_text(encoding="utf-8") == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["graph.json"]


# -- migrations ---------------------------------------------------------------------------
def test_v0_fixture_is_migrated(reg, tmp_path):
    g = ff.load(V0, registry=reg)
    assert g.meta["title"].startswith("Scaled number")
    assert g.node("s").pos == (260.0, 40.0)
    assert [(lk.src, lk.dst) for lk in g.links()] == [("a.value", "s.x"), ("s.value", "save.value")]
    # demo.scale was at version 1 then (param "k"); the node type migration renamed it
    assert g.node("s").params == {"factor": 4.0}
    saved = json.loads(ff.dumps(g))
    assert saved["format"] == "hyparflow-graph" and saved["version"] == ff.VERSION
    assert {n["id"]: n["type_version"] for n in saved["nodes"]} == {"a": 1, "s": 2, "save": 1}
    states = Evaluator(g, out_dir=tmp_path).evaluate(["save"], run_exports=True)
    assert states["save"].status == "ok"
    assert json.loads((tmp_path / "v0.json").read_text()) == 8.0


def test_node_type_migration_of_a_v1_file(reg):
    d = doc()
    d["nodes"][1] = {"id": "s", "type": "demo.scale", "type_version": 1, "params": {"k": -1.5}}
    g = ff.loads(json.dumps(d), registry=reg)
    assert g.node("s").params == {"factor": -1.5}


def test_failing_node_migration_is_a_problem(reg):
    r = Registry()
    demo_nodes.register(r)

    class Boom(demo_nodes.Number):
        type_id = "demo.boom"
        version = 3

    r.register(Boom)
    r.register_migration("demo.boom", 1, lambda p: {"value": 1 / 0})
    d = doc(nodes=[{"id": "b", "type": "demo.boom", "type_version": 1, "params": {}},
                   {"id": "b2", "type": "demo.boom", "type_version": 2, "params": {}}],
            links=[], inputs={}, outputs={}, layout={})
    probs = problems_of(json.dumps(d), r)
    assert [(p.node_id, p.field) for p in probs] == [("b", "type_version"), ("b2", "type_version")]
    assert "ZeroDivisionError" in probs[0].found and "no migration from version 2" in probs[1].found


def test_format_migrations_are_registered_once():
    with pytest.raises(ValueError):
        ff.register_format_migration(0, lambda d: d)
    with pytest.raises(ValueError):
        ff.register_format_migration(-1, lambda d: d)


# -- validation: every problem, at once ---------------------------------------------------
def test_many_problems_reported_at_once(reg):
    d = {
        "format": "hyparflow-graph",
        "version": 1,
        "meta": {"title": 7},
        "nodes": [
            {"id": "a", "type": "demo.number", "type_version": 1, "params": {"value": 2e7}},  # out of range
            {"id": "a", "type": "demo.number", "type_version": 1, "params": {}},  # duplicate id
            {"id": "t", "type": "demo.Scale", "type_version": 1, "params": {}},  # not a type id
            {"id": "c", "type": "demo.check", "type_version": 1, "params": {"limit": "ten", "colour": 1}},
            {"id": "d", "type": "demo.check", "type_version": 1, "params": {}},
            {"id": "2bad", "type": "demo.number", "type_version": 1},
            {"id": "n", "type": "demo.count", "type_version": 1, "params": {"n": 2.5}},
            {"id": "l", "type": "demo.label", "type_version": 1, "params": {"mode": "z", "origin": [1, 2]}},
        ],
        "links": [
            {"from": "c.value", "to": "d.x"},
            {"from": "d.value", "to": "c.x"},  # closes a cycle
            {"from": "a.nope", "to": "c.limit"},  # unknown output port
            {"from": "a.value", "to": "d.nope"},  # unknown input port
            {"from": "ghost.value", "to": "d.limit"},  # missing node
            {"from": "a.value"},  # missing end
            {"from": "l.text", "to": "d.warn_above"},  # str into float
        ],
        "inputs": {"x": "ghost.value", "y": "c.nope", "z": "c.value"},
        "outputs": {"r": "c.limit", "ok": "d.value"},
        "layout": {"ghost": {"pos": [0, 0]}, "d": {"pos": [0, "1"], "colour": "red"}},
    }
    probs = problems_of(json.dumps(d), reg)
    got = {(p.node_id, p.field) for p in probs}
    expected = {
        (None, "meta.title"),
        ("a", "params.value"),
        ("a", "nodes[1].id"),
        ("t", "type"),
        ("c", "params.limit"),
        ("c", "params.colour"),
        (None, "nodes[5].id"),
        ("n", "params.n"),
        ("l", "params.mode"),
        ("l", "params.origin"),
        (None, "links[1]"),
        ("a", "links[2].from"),
        ("d", "links[3].to"),
        (None, "links[4].from"),
        (None, "links[5].to"),
        ("d", "links[6]"),
        (None, "inputs.x"),
        ("c", "inputs.y"),
        ("c", "inputs.z"),
        ("c", "outputs.r"),
        (None, "layout.nodes.ghost"),
        ("d", "layout.nodes.d.pos"),
        ("d", "layout.nodes.d.colour"),
    }
    assert got == expected, sorted(got ^ expected, key=str)
    by = {(p.node_id, p.field): p for p in probs}
    assert by[("t", "type")].expected.startswith("a node type id 'category.snake_name' (closest: 'demo.scale'")
    assert by[("a", "params.value")].expected == "a number in [-1000000.0, 1000000.0]"
    assert by[("a", "params.value")].found == "number 20000000.0"
    assert "cycle" in by[(None, "links[1]")].found and by[(None, "links[1]")].expected == "an acyclic graph"
    assert "one of ['a', 'b', 'c']" in by[("l", "params.mode")].expected
    text = str(ff.GraphFileError(probs, "g.json"))
    assert text.startswith(f"g.json: {len(probs)} problems")
    assert "node 't', field 'type': expected a node type id 'category.snake_name' (closest: 'demo.scale'" in text


@pytest.mark.parametrize(
    "data, field, found",
    [
        (b"\xff\xfe{}", "file", "not UTF-8"),
        ("{nodes: []}", "file", "a syntax error at line 1 column 2 (Expecting property name"),
        ('{"a": NaN}', "file", "NaN"),
        ('{"a": 1e999}', "file", "too large"),
        ('{"a": ' + "9" * 400 + "}", "file", "400 digits"),
        ("[1, 2]", "file", "a list of 2"),
        ('{"format": "some-other-tool", "version": 1}', "format", "not a hyparflow graph file"),
        ('{"version": 1, "nodes": []}', "format", "missing"),
        ('{"format": "hyparflow-graph", "version": 99, "nodes": []}', "version", "99"),
        ('{"format": "hyparflow-graph", "version": "1", "nodes": []}', "version", '"1"'),
        ('{"format": "hyparflow-graph", "nodes": []}', "version", "missing"),
        ("[" * 100_000 + "]" * 100_000, "file", "deeper nesting"),
        ('{"a": ' + "[" * 40 + "]" * 40 + "}", "a" + "[0]" * 31, "deeper nesting"),
        ('{"format": "hyparflow-graph", "version": 1, "nodes": [], "meta": {"t": "\\ud800"}}', "meta.t", "\\ud800"),
    ],
)
def test_file_level_problems(reg, data, field, found):
    probs = problems_of(data, reg)
    assert probs[0].field == field and found in probs[0].found, probs


def test_names_must_be_identifiers_to_the_end(reg):
    # a regex ending in "$" also matches before a final newline: "a\n" must not pass as an id or name
    d = doc()
    d["nodes"].append({"id": "z\n", "type": "demo.number", "type_version": 1, "params": {}})
    d["inputs"]["v\n"] = "a.value"
    d["outputs"]["r\n"] = "c.value"
    d["links"].append({"from": "a.value\n", "to": "c.limit"})
    probs = problems_of(json.dumps(d), reg)
    assert {p.field for p in probs} == {"nodes[4].id", "inputs.v\n", "outputs.r\n", "links[3].from"}
    from graph_engine import Graph, Node, Out

    with pytest.raises(ValueError, match="not an identifier"):
        Graph(reg).add_node("demo.number", "x\n")
    with pytest.raises(ValueError, match="not an identifier"):
        Graph(reg).set_input("v\n", "a.value")
    with pytest.raises(ValueError, match="not 'category.snake_name'"):
        type("Bad", (Node,), {"type_id": "demo.bad\n", "outputs": (Out("x"),)})


def test_newer_version_says_so(reg):
    (p,) = problems_of(f'{{"format": "hyparflow-graph", "version": {ff.VERSION + 1}, "nodes": []}}', reg)
    assert "newer hyparflow" in p.expected


def test_repeated_keys_are_reported(reg):
    text = '{"format": "hyparflow-graph", "version": 1, "nodes": [], "nodes": []}'
    (p,) = problems_of(text, reg)
    assert p.found == "the key 'nodes' repeated"


def test_size_limit(reg, monkeypatch):
    monkeypatch.setattr(ff, "MAX_FILE_BYTES", 1000)
    (p,) = problems_of(b" " * 1001, reg)
    assert p.expected == "at most 1,000 bytes"


def test_a_utf8_bom_is_accepted(reg):
    g = ff.loads(b"\xef\xbb\xbf" + DEMO.read_bytes(), registry=reg)
    assert g.node_ids() == ["a", "s", "c", "save"]


def test_newer_node_type_version(reg):
    d = doc()
    d["nodes"][0]["type_version"] = 5
    (p,) = problems_of(json.dumps(d), reg)
    assert (p.node_id, p.field, p.found) == ("a", "type_version", "5")
    assert "newer node library" in p.expected


def test_two_links_into_one_input(reg):
    d = doc()
    d["links"].append({"from": "a.value", "to": "c.x"})
    (p,) = problems_of(json.dumps(d), reg)
    assert (p.node_id, p.field) == ("c", "links[3].to") and "links[1]" in p.found


def test_nothing_in_a_file_is_imported_or_evaluated(reg):
    before = set(sys.modules)
    d = doc()
    d["nodes"][0]["type"] = "json.tool"  # an importable module name is still just a type id: not installed
    d["nodes"][1]["params"] = {"factor": "__import__('os').system('false')"}
    probs = problems_of(json.dumps(d), reg)
    assert [p.field for p in probs] == ["params.factor"]
    d["nodes"][1]["params"] = {}
    g = ff.loads(json.dumps(d), registry=reg)
    assert g.node("a").placeholder_for == "json.tool"
    assert Evaluator(g).evaluate()["a"].messages == ["node type 'json.tool' is not installed "
                                                     "(install the node library that provides it)"]
    assert "json.tool" not in sys.modules
    assert not {m for m in set(sys.modules) - before if m.startswith(("json", "os"))}


def test_load_of_a_missing_file_is_an_oserror(reg, tmp_path):
    with pytest.raises(OSError):
        ff.load(tmp_path / "nope.json", registry=reg)


# -- subgraphs: ports from the included file ----------------------------------------------------
def test_subgraph_params_and_ports_come_from_the_included_file(reg, tmp_path):
    inner = tmp_path / "inner.json"
    inner.write_text(DEMO.read_text(encoding="utf-8"), encoding="utf-8")
    outer = {
        "format": "hyparflow-graph",
        "version": 1,
        "nodes": [
            {"id": "sub", "type": "graph.subgraph", "type_version": 1,
             "params": {"path": "inner.json", "value": 1.5, "factor": 2.0}},
            {"id": "k", "type": "demo.scale", "type_version": 2, "params": {"factor": 10.0}},
        ],
        "links": [{"from": "sub.result", "to": "k.x"}],
        "inputs": {"v": "sub.value"},
        "outputs": {"out": "k.value"},
    }
    path = tmp_path / "outer.json"
    path.write_text(json.dumps(outer), encoding="utf-8")
    g = ff.load(path, registry=reg)
    assert g.node("sub").params == {"path": "inner.json", "value": 1.5, "factor": 2.0}
    assert ff.dumps(ff.loads(ff.dumps(g), registry=reg, base_dir=tmp_path)) == ff.dumps(g)
    states = Evaluator(g).evaluate(["k"])
    assert states["k"].status == "ok", states
    # a param the included file does not declare is reported like any unknown param
    outer["nodes"][0]["params"]["nope"] = 1
    outer["links"].append({"from": "sub.missing", "to": "k.factor"})
    path.write_text(json.dumps(outer), encoding="utf-8")
    with pytest.raises(ff.GraphFileError) as info:
        ff.load(path, registry=reg)
    assert {(p.node_id, p.field) for p in info.value.problems} == {("sub", "params.nope"), ("sub", "links[1].from")}


def test_subgraph_with_a_missing_file_keeps_its_params(reg, tmp_path):
    outer = {
        "format": "hyparflow-graph",
        "version": 1,
        "nodes": [
            {"id": "sub", "type": "graph.subgraph", "type_version": 1, "params": {"path": "gone.json", "value": 1.5}},
            {"id": "k", "type": "demo.scale", "type_version": 2, "params": {}},
        ],
        "links": [{"from": "sub.result", "to": "k.x"}],
    }
    (p,) = problems_of_at(json.dumps(outer), reg, tmp_path)
    assert (p.node_id, p.field) == ("sub", "links[0].from") and "'gone.json' not found" in p.found
    outer["links"] = []
    g = ff.loads(json.dumps(outer), registry=reg, base_dir=tmp_path)
    assert g.node("sub").params == {"path": "gone.json", "value": 1.5}  # kept for when the file is back
    assert json.loads(ff.dumps(g))["nodes"][0]["params"] == {"path": "gone.json", "value": 1.5}


def problems_of_at(text, reg, base_dir):
    with pytest.raises(ff.GraphFileError) as info:
        ff.loads(text, registry=reg, base_dir=base_dir)
    return info.value.problems
