"""The clipboard is a graph fragment in the file format, read back by the same loader."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

import demo_nodes  # noqa: E402

from graph_engine import fileformat as ff  # noqa: E402
from graph_engine.layout import Group, Note  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"


@pytest.fixture
def reg():
    r = Registry()
    demo_nodes.register(r)
    return r


def test_a_fragment_keeps_the_nodes_their_links_and_groups(reg):
    g = ff.load(DEMO, registry=reg)
    g.set_bypass("s", True)
    g.set_nickname("s", "scale")
    g.add_group(Group("inner", "Inner", "#102030", ("a", "s")))
    g.add_group(Group("outer", "Outer", "#102030", ("s", "c")))
    g.add_note(Note("n", "a note"))
    text = ff.dumps_fragment(g, ["s", "a"])
    d = json.loads(text)
    assert d["format"] == "hyparflow-graph" and d["version"] == ff.VERSION
    assert [n["id"] for n in d["nodes"]] == ["a", "s"]  # graph order
    assert d["links"] == [{"from": "a.value", "to": "s.x"}]
    assert d["inputs"] == {} and d["outputs"] == {} and d["layout"]["notes"] == []
    assert [grp["id"] for grp in d["layout"]["groups"]] == ["inner"]
    frag = ff.loads_fragment(text, registry=reg)
    assert frag.node("s").bypass and frag.node("s").nickname == "scale" and frag.node("s").params == {"factor": 3.0}
    assert ff.dumps_fragment(frag, frag.node_ids()) == text


def test_a_fragment_is_checked_like_a_file(reg):
    d = json.loads(ff.dumps_fragment(ff.load(DEMO, registry=reg), ["a"]))
    d["nodes"][0]["params"]["value"] = "__import__('os')"
    with pytest.raises(ff.GraphFileError, match="the clipboard: 1 problem"):
        ff.loads_fragment(json.dumps(d), registry=reg)
    for junk in ("not json", '{"format": "application/x-hyparflow-nodes", "nodes": []}', "[]"):
        with pytest.raises(ff.GraphFileError):
            ff.loads_fragment(junk, registry=reg)


def test_a_fragment_with_a_type_that_is_not_installed_keeps_it(reg):
    d = json.loads(ff.dumps_fragment(ff.load(DEMO, registry=reg), ["a", "s"]))
    d["nodes"][1]["type"] = "survey.scale"
    frag = ff.loads_fragment(json.dumps(d), registry=reg)
    assert frag.node("s").placeholder_for == "survey.scale" and [lk.dst for lk in frag.links()] == ["s.x"]
