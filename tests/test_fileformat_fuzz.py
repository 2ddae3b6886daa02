"""Fuzzing the loader: mutated graph files give a Graph or a GraphFileError — never another exception.

Mutations: deleted keys, swapped types, garbage values, huge numbers, deep
nesting, wrong encodings, damaged and random bytes. A mutant that still loads
must round-trip byte-identically through the canonical writer.
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

import demo_nodes  # noqa: E402

from graph_engine import fileformat as ff  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402

REG = Registry()
demo_nodes.register(REG)
BASE = json.loads((FIXTURES / "demo_graph.json").read_text(encoding="utf-8"))
BASE_V0 = json.loads((FIXTURES / "graph_v0.json").read_text(encoding="utf-8"))
# a richer base: every param kind, every demo type and a subgraph of a fixture file
BASE_ALL = {
    "format": "hyparflow-graph",
    "version": 1,
    "nodes": [
        {"id": "l", "type": "demo.label", "type_version": 1,
         "params": {"text": "x", "mode": "b", "flag": True, "origin": [1, 2, 3], "corners": [[0, 0, 0], [1, 0, 0]]}},
        {"id": "g", "type": "demo.grid", "type_version": 1, "params": {"n": 3}},
        {"id": "n", "type": "demo.count", "type_version": 1, "params": {"n": 4}},
        {"id": "w", "type": "demo.write", "type_version": 1, "params": {"path": "g.json"}},
        {"id": "sub", "type": "graph.subgraph", "type_version": 1,
         "params": {"path": "demo_graph.json", "value": 1.5, "factor": 2.0}},
    ],
    "links": [{"from": "g.points", "to": "w.value"}, {"from": "n.n", "to": "g.n"},
              {"from": "n.n", "to": "sub.value"}],
    "inputs": {"text": "l.text"},
    "outputs": {"points": "g.points", "label": "l.text"},
    "layout": {"l": {"pos": [0, 0], "preview": False}, "w": {"pos": [1, 2], "bypass": True}},
}

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))

garbage = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.sampled_from([0, -1, 1, 2**53, 2**63, 10**29, -(10**29)])
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from(["", "a.value", "s.x", "demo.number", "hyparflow-graph", "x" * 300, "\x00", "ä.ö", "a..b",
                       "graph.subgraph", "demo_graph.json", "graph_v0.json", "/dev/zero", "..", "a\n"])
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _parent(doc, path):
    for k in path[:-1]:
        doc = doc[k]
    return doc


def _swap(value):
    if isinstance(value, str):
        return [value]
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, list):
        return {str(i): v for i, v in enumerate(value)}
    if isinstance(value, dict):
        return list(value.values())
    return 0


@st.composite
def mutated_doc(draw):
    doc = json.loads(json.dumps(draw(st.sampled_from([BASE, BASE_V0, BASE_ALL]))))
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            break
        path = paths[draw(st.integers(0, len(paths) - 1))]
        parent = _parent(doc, path)
        key = path[-1]
        action = draw(st.sampled_from(["delete", "garbage", "swap", "duplicate", "rename"]))
        if action == "delete":
            del parent[key]
        elif action == "garbage":
            parent[key] = draw(garbage)
        elif action == "swap":
            parent[key] = _swap(parent[key])
        elif action == "duplicate" and isinstance(parent, list):
            parent.append(json.loads(json.dumps(parent[key])))
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["id", "type", "from", "to", "pos", "x", "value", "nodes", "zz"]))] = (
                parent.pop(key)
            )
    return doc


def _check(data):
    try:
        g = ff.loads(data, registry=REG, base_dir=FIXTURES)  # subgraph paths resolve among the fixtures
    except ff.GraphFileError as e:
        assert e.problems and str(e).strip()
        for p in e.problems:
            assert isinstance(p, ff.Problem)
            assert isinstance(p.field, str) and isinstance(p.expected, str) and isinstance(p.found, str)
            assert p.node_id is None or isinstance(p.node_id, str)
            assert p.expected and p.found
        return None
    names = [*g.node_ids(), *g.inputs, *g.outputs]
    assert all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", n) for n in names), names  # the format's id rule
    text = ff.dumps(g)  # anything accepted can be written and read back identically
    assert ff.dumps(ff.loads(text, registry=REG, base_dir=FIXTURES)) == text
    return g


@settings(max_examples=1300, **SETTINGS)
@given(mutated_doc())
def test_structural_mutations(doc):
    _check(json.dumps(doc, ensure_ascii=False))


@settings(max_examples=450, **SETTINGS)
@given(mutated_doc(), st.data())
def test_byte_damage(doc, data):
    raw = bytearray(json.dumps(doc, ensure_ascii=False).encode("utf-8"))
    how = data.draw(st.sampled_from(["truncate", "flip", "insert", "utf16", "latin1", "random"]))
    if how == "truncate" and raw:
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif how == "flip" and raw:
        for _ in range(data.draw(st.integers(1, 5))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] = data.draw(st.integers(0, 255))
    elif how == "insert":
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=8))
    elif how == "utf16":
        codec = data.draw(st.sampled_from(["utf-16", "utf-32", "utf-16-le"]))
        raw = bytearray(bytes(raw).decode("utf-8").encode(codec))
    elif how == "latin1":
        text = json.dumps({**doc, "meta": {"title": "Käfer"}}, ensure_ascii=False)
        raw = bytearray(text.encode("latin-1", "replace"))
    else:
        raw = bytearray(data.draw(st.binary(max_size=200)))
    _check(bytes(raw))


@settings(max_examples=300, **SETTINGS)
@given(st.integers(1, 5000), st.sampled_from(["[", '{"a":', '{"nodes":[']), st.booleans(), st.booleans())
def test_deep_nesting(depth, opener, closed, as_param):
    closer = {"[": "]", '{"a":': "}", '{"nodes":[': "]}"}[opener]
    inner = opener * depth + "0" + (closer * depth if closed else "")
    if as_param:
        doc = json.dumps(BASE).replace('"value": 2.0', '"value": ' + inner, 1)
    else:
        doc = inner
    _check(doc)


def test_huge_numbers_everywhere():
    base = json.dumps(BASE)
    numbers = ["1e308", "-1e308", "1e309", "1" * 31, "-" + "9" * 5000, "0.1e-400", "123456789012345678901234567890"]
    for number in numbers:
        _check(base.replace("2.0", number, 1))
        _check(base.replace("[260, 0]", f"[{number}, 0]", 1))
        _check(base.replace('"version": 1', f'"version": {number}', 1))
