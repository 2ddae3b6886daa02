"""File format version 2: bypass in the node entry, nicknames, groups and notes in ``layout``;
version-1 files open, save as version 2 and round-trip byte for byte."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

import demo_nodes  # noqa: E402

from graph_engine import commands as c  # noqa: E402
from graph_engine import fileformat as ff  # noqa: E402
from graph_engine.evaluate import Evaluator  # noqa: E402
from graph_engine.graph import Graph  # noqa: E402
from graph_engine.layout import Group, LayoutError, Note  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"


@pytest.fixture
def reg():
    r = Registry()
    demo_nodes.register(r)
    return r


def v1_doc() -> dict:
    d = json.loads(DEMO.read_text(encoding="utf-8"))
    assert d["version"] == 1
    return d


def problems(text: str, reg) -> dict[str, ff.Problem]:
    with pytest.raises(ff.GraphFileError) as info:
        ff.loads(text, registry=reg)
    return {p.field: p for p in info.value.problems}


def v2(**layout) -> str:
    d = json.loads(ff.dumps(ff.load(DEMO, registry=_reg())))
    d["layout"].update(layout)
    return json.dumps(d)


def _reg():
    r = Registry()
    demo_nodes.register(r)
    return r


# -- migration from version 1 ---------------------------------------------------------------
def test_v1_bypass_moves_into_the_node_entry(reg, tmp_path):
    d = v1_doc()
    d["layout"]["s"] = {"pos": [260, 0], "bypass": True, "preview": False}
    d["layout"]["c"] = {"pos": [520, 0], "bypass": False}
    g = ff.loads(json.dumps(d), registry=reg)
    assert g.node("s").bypass is True and g.node("s").preview is False and g.node("c").bypass is False
    saved = json.loads(ff.dumps(g))
    assert saved["version"] == 2
    assert [n.get("bypass") for n in saved["nodes"]] == [None, True, None, None]
    assert saved["layout"]["nodes"]["s"] == {"pos": [260, 0], "preview": False}
    assert saved["layout"]["groups"] == [] and saved["layout"]["notes"] == []
    # the bypass still changes the result: s passes its input through
    ev = Evaluator(g, out_dir=tmp_path)
    ev.evaluate(["c"])
    assert ev.value("c", "value") == 2.0


def test_v1_load_save_load_save_is_byte_stable(reg, tmp_path):
    d = v1_doc()
    d["layout"]["a"]["bypass"] = True
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d), encoding="utf-8")
    first = ff.save(ff.load(old, registry=reg), tmp_path / "first.json")
    second = ff.save(ff.load(first, registry=reg), tmp_path / "second.json")
    assert first.read_bytes() == second.read_bytes()
    assert json.loads(first.read_text())["version"] == 2


def test_a_bad_v1_bypass_is_reported_on_the_node(reg):
    d = v1_doc()
    d["layout"]["s"] = {"pos": [0, 0], "bypass": "yes"}
    got = problems(json.dumps(d), reg)
    assert got["bypass"].node_id == "s" and got["bypass"].expected == "true or false"


def test_v1_layout_of_a_missing_node_is_still_reported(reg):
    d = v1_doc()
    d["layout"]["ghost"] = {"pos": [0, 0], "bypass": True}
    assert "layout.nodes.ghost" in problems(json.dumps(d), reg)


# -- nicknames, groups and notes round trip -------------------------------------------------
def test_nicknames_groups_and_notes_round_trip_byte_for_byte(reg, tmp_path):
    g = ff.load(DEMO, registry=reg)
    g.set_nickname("s", "Scale × 3 — “main”")
    g.add_group(Group("inputs", "Inputs", "#3A7BD5", ["a", "s"]))
    g.add_group(Group("out", "", "#000000", ["save"]))
    g.add_note(Note("why", "factor 3:\n\tthe paper's λ", (-40, -120.5), (240, 80)))
    path = ff.save(g, tmp_path / "g.json")
    text = path.read_text(encoding="utf-8")
    back = ff.load(path, registry=reg)
    assert back.node("s").nickname == "Scale × 3 — “main”" and back.node("a").nickname == ""
    assert back.groups == {"inputs": Group("inputs", "Inputs", "#3a7bd5", ("a", "s")),
                           "out": Group("out", "", "#000000", ("save",))}
    assert list(back.notes.values()) == [Note("why", "factor 3:\n\tthe paper's λ", (-40.0, -120.5), (240.0, 80.0))]
    assert ff.dumps(back) == text
    lines = text.splitlines()
    assert '      "s": {"nickname": "Scale × 3 — “main”", "pos": [260, 0]},' in lines
    assert '      {"color": "#3a7bd5", "id": "inputs", "nodes": ["a", "s"], "title": "Inputs"},' in lines


def test_editor_objects_change_no_result(reg, tmp_path):
    g = ff.load(DEMO, registry=reg)
    ev = Evaluator(g, out_dir=tmp_path)
    ev.evaluate()
    n = ev.compute_count
    g.set_nickname("a", "x")
    g.add_group(Group("g", "G", "#112233", ["a"]))
    g.add_note(Note("n", "t"))
    ev.evaluate()
    assert ev.compute_count == n


@pytest.mark.parametrize(
    "layout, field, expected, found",
    [
        ({"groups": [{"id": "g", "title": "t", "color": "red", "nodes": []}]},
         "layout.groups[0].color", '"#rrggbb"', '"red"'),
        ({"groups": [{"id": "g", "title": "t", "color": "#ffffff", "nodes": ["a", "ghost"]}]},
         "layout.groups[0].nodes[1]", "the id of a node of the graph", "'ghost': no node has this id"),
        ({"groups": [{"id": "g", "title": "t", "color": "#ffffff", "nodes": ["a", "a"]}]},
         "layout.groups[0].nodes[1]", "each node once", "'a' a second time"),
        ({"groups": [{"id": "g", "title": "t", "color": "#ffffff", "nodes": []},
                     {"id": "g", "title": "u", "color": "#ffffff", "nodes": []}]},
         "layout.groups[1].id", "an id unique among the groups", "a second 'g'"),
        ({"groups": [{"id": "g", "title": "t", "color": "#ffffff"}]},
         "layout.groups[0].nodes", "a value", "nothing (the key is missing)"),
        ({"groups": [{"id": "g", "title": "t", "color": "#ffffff", "nodes": [], "fill": 1}]},
         "layout.groups[0].fill", "only the keys ['id', 'title', 'color', 'nodes']", "an unknown key"),
        ({"groups": [{"id": "g h", "title": "t", "color": "#ffffff", "nodes": []}]},
         "layout.groups[0].id", "an identifier ([A-Za-z_][A-Za-z0-9_]*)", '"g h"'),
        ({"groups": [{"id": "g", "title": "a\x1b[2J", "color": "#ffffff", "nodes": []}]},
         "layout.groups[0].title", "text of at most 200 characters without control characters",
         "the character U+001B"),
        ({"groups": {"id": "g"}}, "layout.groups", "a list of groups", "an object with keys ['id']"),
        ({"notes": [{"id": "n", "text": "t", "pos": [0, 0], "size": [0, 10]}]},
         "layout.notes[0].size", "[w, h] with finite numbers > 0 (< 1e9)", "[0, 10]"),
        ({"notes": [{"id": "n", "text": "t", "pos": [0, 1e300], "size": [1, 10]}]},
         "layout.notes[0].pos", "[x, y] with finite numbers (|x|, |y| < 1e9)", "[0, 1e+300]"),
        ({"notes": [{"id": "n", "text": 5, "pos": [0, 0], "size": [1, 10]}]},
         "layout.notes[0].text",
         "text of at most 20000 characters (no control characters but newlines and tabs)", "5"),
        ({"notes": [{"id": "n", "text": "x" * 20_001, "pos": [0, 0], "size": [1, 10]}]},
         "layout.notes[0].text",
         "text of at most 20000 characters (no control characters but newlines and tabs)", "20,001 characters"),
        ({"colour": 1}, "layout.colour", "only the keys ['nodes', 'groups', 'notes']", "an unknown key"),
    ],
)
def test_layout_objects_are_validated_with_named_errors(reg, layout, field, expected, found):
    got = problems(v2(**layout), reg)
    assert field in got, sorted(got)
    assert (got[field].expected, got[field].found) == (expected, found)
    assert f"field '{field}': expected {expected}, found {found}" in str(got[field])


@pytest.mark.parametrize("nickname, found", [("x" * 81, "81 characters"), ("a\nb", "the character U+000A"),
                                             (3, "3"), ("\u202e", "the character U+202E")])
def test_nicknames_are_validated_on_load(reg, nickname, found):
    d = json.loads(v2())
    d["layout"]["nodes"]["a"]["nickname"] = nickname
    p = problems(json.dumps(d), reg)["layout.nodes.a.nickname"]
    assert p.node_id == "a" and p.found == found and "at most 80 characters" in p.expected


def test_a_bad_bypass_in_a_node_entry(reg):
    d = json.loads(v2())
    d["nodes"][0]["bypass"] = 1
    assert problems(json.dumps(d), reg)["bypass"].found == "number 1"


# -- the model API and undo -----------------------------------------------------------------
def _events(g: Graph) -> list:
    seen: list = []
    g.events.connect_all(lambda name, payload: seen.append((name, payload)))
    return seen


def test_nickname_api_and_undo(reg):
    g = ff.load(DEMO, registry=reg)
    seen = _events(g)
    stack = c.UndoStack(g)
    stack.push(c.SetNickname("s", "scale"))
    assert g.node("s").nickname == "scale"
    assert seen == [("nickname_changed", {"node_id": "s", "nickname": "scale"})]
    stack.undo()
    assert g.node("s").nickname == ""
    with pytest.raises(LayoutError, match="nickname"):
        g.set_nickname("s", "tab\there")
    with pytest.raises(ValueError):
        g.set_nickname("s", "x" * 81)
    assert g.node("s").nickname == ""


def test_group_api_events_and_undo(reg):
    g = ff.load(DEMO, registry=reg)
    seen = _events(g)
    stack = c.UndoStack(g)
    stack.push(c.AddGroup(Group("g1", "One", "#ff0000", ("a", "s"))))
    stack.push(c.AddGroup(Group("g2", "Two", "#00ff00", ("s",))))
    stack.push(c.EditGroup("g1", title="First", color="#0000ff"))
    assert g.groups["g1"] == Group("g1", "First", "#0000ff", ("a", "s"))
    stack.push(c.RemoveGroup("g1"))
    assert list(g.groups) == ["g2"]
    stack.undo()
    assert list(g.groups) == ["g1", "g2"]  # back in its place
    stack.undo()
    assert g.groups["g1"].title == "One"
    assert [name for name, _ in seen] == ["group_added", "group_added", "group_changed", "group_removed",
                                          "group_added", "group_changed"]
    with pytest.raises(ValueError, match="already taken"):
        g.add_group(Group("g1", "", "#000000"))
    with pytest.raises(LayoutError, match="nodes\\[0\\]"):
        g.add_group(Group("g3", "", "#000000", ("ghost",)))
    with pytest.raises(LayoutError, match="color"):
        g.update_group("g1", color="#12")
    with pytest.raises(KeyError, match="no group 'nope'"):
        g.remove_group("nope")


def test_removing_a_node_leaves_its_groups_and_undo_puts_it_back(reg):
    g = ff.load(DEMO, registry=reg)
    g.add_group(Group("g1", "One", "#ff0000", ("a", "s", "c")))
    g.add_group(Group("g2", "Two", "#00ff00", ("s",)))
    g.add_group(Group("g3", "Three", "#0000ff", ("c",)))
    before = ff.dumps(g)
    seen = _events(g)
    stack = c.UndoStack(g)
    stack.push(c.RemoveNode("s"))
    assert g.groups["g1"].nodes == ("a", "c") and g.groups["g2"].nodes == () and g.groups["g3"].nodes == ("c",)
    assert ("group_changed", {"group_id": "g1"}) in seen and ("group_changed", {"group_id": "g3"}) not in seen
    stack.undo()
    assert g.groups["g1"].nodes == ("a", "s", "c") and g.groups["g2"].nodes == ("s",)
    assert ff.dumps(g) == before
    stack.redo()
    assert "s" not in g.groups["g1"].nodes


def test_note_api_merges_a_drag_and_undoes(reg):
    g = ff.load(DEMO, registry=reg)
    stack = c.UndoStack(g)
    stack.push(c.AddNote(Note("n", "hello", (0, 0), (100, 50))))
    for x in range(1, 20):
        stack.push(c.EditNote("n", pos=(x, 2 * x), merge_key="drag"))
    assert len(stack) == 2 and g.notes["n"].pos == (19.0, 38.0)
    stack.push(c.EditNote("n", text="hello\nworld", size=(120, 60)))
    stack.undo()
    assert g.notes["n"] == Note("n", "hello", (19, 38), (100, 50))
    stack.undo()
    assert g.notes["n"].pos == (0.0, 0.0)
    stack.push(c.RemoveNote("n"))
    assert g.notes == {}
    stack.undo()
    assert g.notes["n"].text == "hello"
    with pytest.raises(LayoutError, match="size"):
        g.update_note("n", size=(10, -1))
    with pytest.raises(ValueError, match="cannot change"):
        g.update_note("n", id="m")


def test_copy_keeps_editor_objects(reg):
    g = ff.load(DEMO, registry=reg)
    g.set_nickname("a", "in")
    g.add_group(Group("g", "G", "#123456", ("a",)))
    g.add_note(Note("n", "t"))
    assert ff.dumps(g.copy()) == ff.dumps(g)
