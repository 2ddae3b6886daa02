"""Graph files: load, validate, upgrade and save ``*.json`` graphs (see ``FORMAT.md``).

A graph file is plain JSON data — nothing in it is ever evaluated as code (no
``eval``, ``exec``, ``pickle`` or ``import``). Loading checks everything and
reports *every* problem at once in one :class:`GraphFileError`; saving writes
canonical text (sorted keys, 2-space indent, stable node and link order, a
trailing newline) through a temporary file renamed over the target, so
load -> save -> load -> save gives identical bytes and a crash never leaves a
half-written file.

Examples
--------
>>> from graph_engine.registry import Registry
>>> from graph_engine.node import Node, Out, Param
>>> class Number(Node):
...     type_id = "doc.number"
...     params = (Param("value", "float", 1.0, min=0.0),)
...     outputs = (Out("value", "float"),)
...     def compute(self, ctx, value):
...         return {"value": value}
>>> reg = Registry()
>>> _ = reg.register(Number)
>>> g = loads('{"format": "hyparflow-graph", "version": 2, '
...           '"nodes": [{"id": "n", "type": "doc.number", "type_version": 1, "params": {}}]}',
...           registry=reg)
>>> g.node("n").params
{'value': 1.0}
>>> loads(dumps(g), registry=reg).node("n").params == g.node("n").params
True
>>> try:
...     loads('{"format": "hyparflow-graph", "version": 2, "nodes": '
...           '[{"id": "n", "type": "doc.number", "type_version": 1, "params": {"value": -1}}]}',
...           registry=reg)
... except GraphFileError as e:
...     print(e.problems[0])
node 'n', field 'params.value': expected a number >= 0.0, found number -1
"""
from __future__ import annotations

import copy
import json
import math
import numbers
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple, NoReturn, TypeGuard

from .atomic import atomic_write
from .graph import Graph
from .layout import Group, LayoutError, Note, check_nickname
from .names import IDENTIFIER, endpoint_node, is_identifier, is_type_id, split_endpoint
from .node import Param
from .placeholder import missing_hint, placeholder_type
from .registry import Registry, default_registry
from .types import compatible

__all__ = [
    "FORMAT",
    "VERSION",
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "MAX_VALUES",
    "Problem",
    "GraphFileError",
    "load",
    "loads",
    "dumps",
    "to_dict",
    "save",
    "dumps_fragment",
    "loads_fragment",
    "register_format_migration",
]

FORMAT = "hyparflow-graph"
VERSION = 2
MAX_FILE_BYTES = 32 * 1024 * 1024
"""Files larger than this are refused before parsing."""
MAX_DEPTH = 32
"""Deepest nesting of JSON arrays/objects accepted (a graph file needs about 6)."""
MAX_VALUES = 2_000_000
"""Most JSON values (numbers, texts, lists, objects...) a file may hold: counted before parsing,
so the memory loading takes is bounded (about 100 bytes per value) whatever the file holds."""
_MAX_INT_DIGITS = 30

_TOP_KEYS = ("format", "version", "meta", "nodes", "links", "inputs", "outputs", "layout")
_NODE_KEYS = ("id", "type", "type_version", "params", "bypass")
_LAYOUT_KEYS = ("nodes", "groups", "notes")
_LAYOUT_NODE_KEYS = ("pos", "preview", "nickname")
_GROUP_KEYS = ("id", "title", "color", "nodes")
_NOTE_KEYS = ("id", "text", "pos", "size")


# -- problems -----------------------------------------------------------------
class Problem(NamedTuple):
    """One thing wrong with a graph file.

    ``node_id`` is the node concerned (None for file-level problems), ``field``
    where in the file (``params.alpha``, ``links[2].to``), ``expected`` what the
    format wants and ``found`` what the file holds.
    """

    node_id: str | None
    field: str
    expected: str
    found: str

    def __str__(self) -> str:
        where = f"node {self.node_id!r}, field {self.field!r}" if self.node_id else f"field {self.field!r}"
        return f"{where}: expected {self.expected}, found {self.found}"


class GraphFileError(ValueError):
    """A graph file cannot be loaded; ``problems`` lists every reason, ``str()`` shows them all."""

    def __init__(self, problems: list[Problem], source: str | None = None):
        self.problems = list(problems)
        self.source = source
        n = len(self.problems)
        head = f"{source or 'graph file'}: {n} problem{'s' if n != 1 else ''}"
        super().__init__(head + "".join(f"\n  - {p}" for p in self.problems))


class _Problems:
    def __init__(self, source: str | None):
        self.source = source
        self.items: list[Problem] = []

    def add(self, node_id: str | None, field: str, expected: str, found: str) -> None:
        self.items.append(Problem(node_id, field, expected, found))

    def fail(self, node_id, field, expected, found) -> NoReturn:
        self.add(node_id, field, expected, found)
        raise GraphFileError(self.items, self.source)

    def raise_if_any(self) -> None:
        if self.items:
            raise GraphFileError(self.items, self.source)


def _short(value: Any, limit: int = 60) -> str:
    """A bounded, recursion-safe description of a parsed JSON value."""
    if isinstance(value, dict):
        text = "an object with keys " + repr(sorted(map(str, value))[:6]) if value else "an empty object"
    elif isinstance(value, list):
        kinds = sorted({_kind(v) for v in value[:50]})
        text = f"a list of {len(value)} ({', '.join(kinds)})" if value else "an empty list"
    else:
        plain = isinstance(value, (str, bool, int, float)) or value is None
        text = json.dumps(value, ensure_ascii=False) if plain else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, numbers.Number):
        return "number"
    if isinstance(v, str):
        return "text"
    if isinstance(v, list):
        return "list"
    return "object"


def _described(value: Any) -> str:
    return f"{_kind(value)} {_short(value)}" if not isinstance(value, (dict, list)) else _short(value)


# -- parsing --------------------------------------------------------------------
class _Rejected(ValueError):
    pass


def _reject_constant(name: str):
    raise _Rejected(f"{name} (not a JSON number)")


def _parse_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _Rejected(f"the number {text[:30]} (too large for a float)")
    return v


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise _Rejected(f"an integer of {len(text.lstrip('-'))} digits")
    return int(text)


def _parse(data: str | bytes, problems: _Problems) -> Any:
    if isinstance(data, (bytes, bytearray, memoryview)):
        data = bytes(data)
        if len(data) > MAX_FILE_BYTES:
            problems.fail(None, "file", f"at most {MAX_FILE_BYTES:,} bytes", f"{len(data):,} bytes")
        if data.startswith(b"\xef\xbb\xbf"):
            data = data[3:]
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as e:
            problems.fail(None, "file", "UTF-8 text",
                          f"the byte 0x{data[e.start]:02x} at offset {e.start}, which is not UTF-8")
    elif isinstance(data, str):
        text = data[1:] if data.startswith("\ufeff") else data
        if len(text) > MAX_FILE_BYTES:
            problems.fail(None, "file", f"at most {MAX_FILE_BYTES:,} characters", f"{len(text):,} characters")
    else:
        problems.fail(None, "file", "text or bytes", type(data).__name__)
    _check_value_count(text, problems)
    duplicates: list[str] = []

    def pairs(items):
        obj = {}
        for k, v in items:
            if k in obj:
                duplicates.append(k)
            obj[k] = v
        return obj

    try:
        doc = json.loads(
            text,
            object_pairs_hook=pairs,
            parse_constant=_reject_constant,
            parse_float=_parse_float,
            parse_int=_parse_int,
        )
    except json.JSONDecodeError as e:
        problems.fail(None, "file", "JSON", f"a syntax error at line {e.lineno} column {e.colno} ({e.msg})")
    except _Rejected as e:
        problems.fail(None, "file", "JSON with finite numbers of sensible size", str(e))
    except RecursionError:
        problems.fail(None, "file", f"JSON nested at most {MAX_DEPTH} levels deep", "deeper nesting")
    except (ValueError, OverflowError, MemoryError) as e:  # e.g. int digit limits
        problems.fail(None, "file", "JSON", f"{type(e).__name__}: {str(e)[:100]}")
    _check_tree(doc, problems)
    for k in sorted(set(duplicates)):
        problems.add(None, "file", "each key once per object", f"the key {k!r} repeated")
    return doc


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)


def _check_value_count(text: str, problems: _Problems) -> None:
    """Refuse, before building any Python object, a file with more than MAX_VALUES values.

    Each ``,`` outside strings separates two values and each ``[``/``{`` opens one, so
    counting them bounds, from below, the objects ``json.loads`` would make.
    """
    if max(text.count(",") + 1, text.count("[") + text.count("{")) <= MAX_VALUES:
        return  # the common case: no closer look needed
    bare = _STRING.sub('""', text)
    n = max(bare.count(",") + 1, bare.count("[") + bare.count("{"))  # at least this many values
    if n > MAX_VALUES:
        problems.fail(None, "file", f"at most {MAX_VALUES:,} JSON values (a graph file holds a few thousand)",
                      f"at least {n:,} values")


def _check_tree(doc: Any, problems: _Problems) -> None:
    """Refuse deep nesting and text that cannot be written back as UTF-8 (lone surrogates)."""
    stack: list[tuple[Any, int, str]] = [(doc, 1, "")]
    while stack:
        value, depth, where = stack.pop()
        if isinstance(value, (dict, list)):
            if depth > MAX_DEPTH:
                problems.fail(None, where or "file", f"nesting at most {MAX_DEPTH} levels deep", "deeper nesting")
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for k, v in items:
                if isinstance(k, str):
                    _check_text(k, where or "file", problems)
                child = f"{where}[{k}]" if isinstance(value, list) else (f"{where}.{k}" if where else str(k))
                stack.append((v, depth + 1, child))
        elif isinstance(value, str):
            _check_text(value, where or "file", problems)
    problems.raise_if_any()


def _check_text(text: str, where: str, problems: _Problems) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as e:
        safe = str(where).encode("utf-8", "backslashreplace").decode("utf-8")[:80]
        problems.add(None, safe, "text without unpaired surrogate escapes", f"\\u{ord(text[e.start]):04x}")


# -- format migrations ----------------------------------------------------------
_FORMAT_MIGRATIONS: dict[int, Callable[[dict], dict]] = {}


def register_format_migration(from_version: int, fn: Callable[[dict], dict]) -> Callable[[dict], dict]:
    """Register ``fn(doc) -> doc`` upgrading a parsed file of ``from_version`` to ``from_version + 1``.

    Migrations chain: a version-0 file goes through 0 -> 1 -> ... -> ``VERSION``.
    ``fn`` receives a deep copy and must tolerate malformed input (validation
    runs after the last migration and reports what is still wrong).
    """
    if not isinstance(from_version, int) or from_version < 0:
        raise ValueError(f"from_version must be an integer >= 0, got {from_version!r}")
    if from_version in _FORMAT_MIGRATIONS and _FORMAT_MIGRATIONS[from_version] is not fn:
        raise ValueError(f"a format migration from version {from_version} is already registered")
    _FORMAT_MIGRATIONS[from_version] = fn
    return fn


def _v0_to_v1(doc: dict) -> dict:
    """Version 0 (before the format had a name): see FORMAT.md, "Version 0".

    v0 had no ``format``/``type_version``; ``title``/``description`` at the top;
    each node carried its ``pos``; links were ``[src, dst]`` pairs; no
    ``inputs``/``outputs``/``layout``.
    """
    out: dict[str, Any] = {"format": FORMAT, "version": 1}
    meta = {k: doc.pop(k) for k in ("title", "description") if k in doc}
    if meta:
        out["meta"] = meta
    doc.pop("version", None)
    nodes, layout = doc.pop("nodes", []), {}
    if isinstance(nodes, list):
        for node in nodes:
            if isinstance(node, dict):
                node.setdefault("type_version", 1)
                if "pos" in node:
                    pos = node.pop("pos")
                    if isinstance(node.get("id"), str):
                        layout[node["id"]] = {"pos": pos}
    out["nodes"] = nodes
    links = doc.pop("links", [])
    if isinstance(links, list):
        links = [
            {"from": item[0], "to": item[1]} if isinstance(item, list) and len(item) == 2 else item
            for item in links
        ]
    out["links"] = links
    if layout:
        out["layout"] = layout
    out.update(doc)  # anything else is left for validation to report
    return out


register_format_migration(0, _v0_to_v1)


def _v1_to_v2(doc: dict) -> dict:
    """Version 1 kept ``bypass`` in ``layout`` (which holds editor state, while bypass changes
    results) and had no groups, notes or nicknames: see FORMAT.md, "Version 1".

    Each node's ``bypass`` moves into its node entry; the per-node layout
    entries move under ``layout.nodes``.
    """
    layout = doc.get("layout", {})
    if not isinstance(layout, dict):
        return doc  # left for validation to report
    nodes = doc.get("nodes")
    by_id = {n["id"]: n for n in nodes if isinstance(n, dict) and isinstance(n.get("id"), str)} \
        if isinstance(nodes, list) else {}
    entries = {}
    for nid, entry in layout.items():
        if isinstance(entry, dict) and "bypass" in entry and nid in by_id:
            entry = dict(entry)
            bypass = entry.pop("bypass")
            if bypass is not False:  # true, or something validation reports on the node
                by_id[nid]["bypass"] = bypass
        entries[nid] = entry
    doc["layout"] = {"nodes": entries, "groups": [], "notes": []}
    return doc


register_format_migration(1, _v1_to_v2)


def _upgrade(doc: Any, problems: _Problems) -> dict:
    if not isinstance(doc, dict):
        problems.fail(None, "file", f"a JSON object with \"format\": \"{FORMAT}\"", _short(doc))
    if "format" not in doc:
        if doc.get("version", 0) == 0 and isinstance(doc.get("nodes"), list):
            version = 0  # written before the format had a name
        else:
            problems.fail(None, "format", f'"{FORMAT}"',
                          "nothing (the key is missing): this is not a hyparflow graph file")
    else:
        fmt = doc["format"]
        if fmt != FORMAT:
            problems.fail(None, "format", f'"{FORMAT}"', f"{_short(fmt)}: this is not a hyparflow graph file")
        if "version" not in doc:
            problems.fail(None, "version", f"an integer (at most {VERSION})", "nothing (the key is missing)")
        version = doc["version"]
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            problems.fail(None, "version", f"an integer (at most {VERSION})", _described(version))
        if version > VERSION:
            problems.fail(
                None, "version",
                f"version {VERSION} or older (written by a newer hyparflow: update it to open this file)",
                str(version),
            )
    while version < VERSION:
        fn = _FORMAT_MIGRATIONS.get(version)
        if fn is None:
            problems.fail(None, "version", f"a version with a migration to {VERSION}", str(version))
        try:
            doc = fn(copy.deepcopy(doc))
        except Exception as e:  # a migration must not crash loading
            problems.fail(None, "version", f"a file the migration from version {version} can upgrade",
                          f"{type(e).__name__}: {e}")
        if not isinstance(doc, dict):
            problems.fail(None, "version", "a migration returning a JSON object", type(doc).__name__)
        version += 1
        doc["version"] = version
        doc["format"] = FORMAT
    return doc


# -- validation and building ---------------------------------------------------
def _param_expectation(p: Param) -> str:
    k = p.kind
    if k in ("float", "int"):
        word = "a number" if k == "float" else "an integer"
        lo, hi = ("(", ">") if p.min_exclusive else ("[", ">="), (")", "<") if p.max_exclusive else ("]", "<=")
        if p.min is not None and p.max is not None:
            return f"{word} in {lo[0]}{p.min}, {p.max}{hi[0]}"
        if p.min is not None:
            return f"{word} {lo[1]} {p.min}"
        if p.max is not None:
            return f"{word} {hi[1]} {p.max}"
        return f"{word} (finite)"
    if k == "bool":
        return "true or false"
    if k in ("str", "path"):
        return "text without NUL characters"
    if k == "choice":
        return f"one of {list(p.choices)}"
    if k == "vector":
        return "a vector [x, y, z] of finite numbers"
    if k == "points":
        return f"a list of at least {p.min_count} points [x, y, z]"
    if k == "rows":
        return f"a list of at most {p.max_rows} rows of {p.width} finite numbers"
    return k  # pragma: no cover


_ref = split_endpoint


def _is_int(v: Any) -> TypeGuard[int]:
    return isinstance(v, int) and not isinstance(v, bool)


def _node_signature(registry: Registry, cls, params: dict, base_dir):
    """The instance signature of a node of ``cls`` with ``params`` (dynamic types: a subgraph's ports)."""
    if not cls.signature_params:
        return None  # the class's own ports and params
    probe = Graph(registry, base_dir=base_dir)
    probe.add_node(cls.type_id, node_id="probe", params=params)
    return probe.signature("probe")


def _check_meta(doc: dict, problems: _Problems) -> dict:
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        problems.add(None, "meta", "an object of text fields (title, description, created_with)", _short(meta))
        return {}
    for k, v in meta.items():
        if not isinstance(v, str):
            problems.add(None, f"meta.{k}", "text", _described(v))
    return {k: v for k, v in meta.items() if isinstance(v, str)}


def _check_layout(doc: dict, problems: _Problems) -> tuple[dict[str, dict], list, list]:
    """The per-node layout entries (checked), and the raw groups and notes (checked once nodes exist)."""
    layout: dict[str, dict] = {}
    raw = doc.get("layout", {})
    if not isinstance(raw, dict):
        problems.add(None, "layout", 'an object {"nodes": {...}, "groups": [...], "notes": [...]}', _short(raw))
        return layout, [], []
    for key in raw:
        if key not in _LAYOUT_KEYS:
            problems.add(None, f"layout.{key}", f"only the keys {list(_LAYOUT_KEYS)}", "an unknown key")
    entries = raw.get("nodes", {})
    if not isinstance(entries, dict):
        problems.add(None, "layout.nodes", 'an object {"node_id": {"pos": [x, y]}}', _short(entries))
        entries = {}
    for nid, entry in entries.items():
        where = f"layout.nodes.{nid}"
        if not isinstance(entry, dict):
            problems.add(nid, where, '{"pos": [x, y], "preview"?: false, "nickname"?: text}', _short(entry))
            layout[nid] = {}
            continue
        item: dict[str, Any] = {}
        for key, value in entry.items():
            if key == "pos":
                if (
                    isinstance(value, list) and len(value) == 2
                    and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                            and abs(c) < 1e9 for c in value)
                ):
                    item["pos"] = (value[0], value[1])
                else:
                    problems.add(nid, f"{where}.pos", "[x, y] with finite numbers (|x|, |y| < 1e9)", _short(value))
            elif key == "preview":
                if isinstance(value, bool):
                    item[key] = value
                else:
                    problems.add(nid, f"{where}.{key}", "true or false", _described(value))
            elif key == "nickname":
                try:
                    item[key] = check_nickname(value)
                except LayoutError as e:
                    problems.add(nid, f"{where}.{key}", e.expected, e.found)
            else:
                problems.add(nid, f"{where}.{key}", f"only the keys {list(_LAYOUT_NODE_KEYS)}", "an unknown key")
        layout[nid] = item
    lists = []
    for key in ("groups", "notes"):
        items = raw.get(key, [])
        if not isinstance(items, list):
            problems.add(None, f"layout.{key}", f"a list of {key}", _short(items))
            items = []
        lists.append(items)
    return layout, lists[0], lists[1]


def _check_layout_items(graph: Graph, groups: list, notes: list, declared: set[str], problems: _Problems) -> None:
    """Validate the groups and notes and add them to ``graph``."""
    for key, items, cls, keys in (("groups", groups, Group, _GROUP_KEYS), ("notes", notes, Note, _NOTE_KEYS)):
        seen: set[str] = set()
        for i, item in enumerate(items):
            where = f"layout.{key}[{i}]"
            if not isinstance(item, dict):
                problems.add(None, where, "an object {" + ", ".join(keys) + "}", _short(item))
                continue
            bad = False
            for k in item:
                if k not in keys:
                    problems.add(None, f"{where}.{k}", f"only the keys {list(keys)}", "an unknown key")
                    bad = True
            missing = [k for k in keys if k not in item]
            for k in missing:
                problems.add(None, f"{where}.{k}", "a value", "nothing (the key is missing)")
            if bad or missing:
                continue
            try:
                obj = cls(**item)
            except LayoutError as e:
                problems.add(None, f"{where}.{e.field}", e.expected, e.found)
                continue
            if obj.id in seen:
                problems.add(None, f"{where}.id", f"an id unique among the {key}", f"a second {obj.id!r}")
                continue
            seen.add(obj.id)
            if isinstance(obj, Group):
                ghosts = [j for j, n in enumerate(obj.nodes) if n not in declared]
                for j in ghosts:
                    problems.add(None, f"{where}.nodes[{j}]", "the id of a node of the graph",
                                 f"{obj.nodes[j]!r}: no node has this id")
                if ghosts or any(n not in graph for n in obj.nodes):
                    continue  # a broken node is reported already
                graph.add_group(obj)
            else:
                graph.add_note(obj)


def _check_params(nid, cls, params: dict, specs: dict, keep_unknown: bool, problems: _Problems) -> dict:
    valid: dict[str, Any] = {}
    for name, value in params.items():
        p = specs.get(name)
        if p is None:
            if keep_unknown:
                valid[name] = value  # the ports cannot be known now; keep it so a save round-trips
            else:
                problems.add(nid, f"params.{name}",
                             f"a param of {cls.type_id!r} (one of {sorted(specs)})", "an unknown param")
            continue
        try:
            valid[name] = p.validate(value)
        except Exception:
            problems.add(nid, f"params.{name}", _param_expectation(p), _described(value))
    return valid


def _used_ports(doc: dict) -> dict[str, tuple[list[str], list[str]]]:
    """node id -> (input ports, output ports) the links and graph outputs name, in file order:
    the ports of a placeholder (its type is not installed, so only the file knows them)."""
    ports: dict[str, tuple[list[str], list[str]]] = {}

    def note(endpoint, side: int) -> None:
        ref = _ref(endpoint)
        if ref is not None:
            names = ports.setdefault(ref[0], ([], []))[side]
            if ref[1] not in names:
                names.append(ref[1])

    links = doc.get("links")
    for link in links if isinstance(links, list) else ():
        if isinstance(link, dict):
            note(link.get("to"), 0)
            note(link.get("from"), 1)
    outputs = doc.get("outputs")
    for source in outputs.values() if isinstance(outputs, dict) else ():
        note(source, 1)
    return ports


def _check_nodes(doc, graph: Graph, layout: dict, problems: _Problems) -> set[str]:
    """Validate ``doc["nodes"]`` and add the valid ones to ``graph``; returns every declared id."""
    registry = graph.registry
    declared: set[str] = set()
    raw_nodes = doc.get("nodes")
    if "nodes" not in doc:
        problems.add(None, "nodes", "a list of nodes", "nothing (the key is missing)")
        return declared
    if not isinstance(raw_nodes, list):
        problems.add(None, "nodes", "a list of nodes", _short(raw_nodes))
        return declared
    ports = _used_ports(doc)
    for i, node in enumerate(raw_nodes):
        where = f"nodes[{i}]"
        if not isinstance(node, dict):
            problems.add(None, where, "a node object {id, type, type_version, params}", _short(node))
            continue
        nid = node.get("id")
        if not is_identifier(nid):
            problems.add(None, f"{where}.id", f"an identifier ({IDENTIFIER})",
                         "nothing (the key is missing)" if "id" not in node else _described(nid))
            continue
        if nid in declared:
            problems.add(nid, f"{where}.id", "a unique node id", f"a second node with the id {nid!r}")
            continue
        declared.add(nid)
        for key in node:
            if key not in _NODE_KEYS:
                problems.add(nid, str(key), f"only the keys {list(_NODE_KEYS)}", "an unknown key")
        type_id = node.get("type")
        cls = None
        missing = False
        if not isinstance(type_id, str):
            problems.add(nid, "type", "a node type id (text)",
                         "nothing (the key is missing)" if "type" not in node else _described(type_id))
        elif type_id in registry:
            cls = registry.get(type_id)
        elif is_type_id(type_id):
            missing = True  # not installed here: a placeholder keeps it
        else:
            near = registry.closest(type_id)
            hint = f" (closest: {', '.join(map(repr, near))})" if near else ""
            problems.add(nid, "type", f"a node type id 'category.snake_name'{hint}", repr(type_id)[:80])
        tv = node.get("type_version")
        if not _is_int(tv) or tv < 1:
            problems.add(nid, "type_version", "an integer >= 1",
                         "nothing (the key is missing)" if "type_version" not in node else _described(tv))
            tv = None
        elif cls is not None and tv > cls.version:
            problems.add(nid, "type_version",
                         f"version {cls.version} or older of {cls.type_id!r} (the file needs a newer node library)",
                         str(tv))
            tv = None
        params = node.get("params", {})
        if not isinstance(params, dict):
            problems.add(nid, "params", "an object of parameter values", _short(params))
            params = None
        bypass = node.get("bypass", False)
        if not isinstance(bypass, bool):
            problems.add(nid, "bypass", "true or false", _described(bypass))
            bypass = None
        if missing and isinstance(type_id, str) and tv is not None and params is not None and bypass is not None:
            ins, outs = ports.get(nid, ([], []))
            cls = placeholder_type(type_id, tv, inputs=ins, outputs=outs, hint=missing_hint(type_id, registry))
            lay = layout.get(nid, {})
            graph.add_node(cls, node_id=nid, params=params, pos=lay.get("pos", (0, 0)),
                           preview=lay.get("preview", True), bypass=bypass, nickname=lay.get("nickname", ""))
            continue
        if cls is None or tv is None or params is None or bypass is None:
            continue
        if tv < cls.version:
            try:
                params = registry.migrate(cls.type_id, tv, dict(params))
            except Exception as e:
                problems.add(nid, "type_version",
                             f"a version of {cls.type_id!r} the registered migrations can upgrade",
                             f"{tv} ({str(e)[:160]})")
                continue
        class_specs = {p.name: p for p in cls.params}
        sig = None
        if cls.signature_params:
            first = {k: params[k] for k in cls.signature_params if k in params}
            first = _check_params(nid, cls, first, class_specs, False, problems)
            try:
                sig = _node_signature(registry, cls, first, graph.base_dir)
            except Exception as e:
                problems.add(nid, "params", f"params {list(cls.signature_params)} the node type accepts",
                             f"{type(e).__name__}: {str(e)[:160]}")
                continue
        specs = sig.param_map if sig is not None else class_specs
        keep = sig is not None and sig.error is not None
        valid = _check_params(nid, cls, params, specs, keep, problems)
        lay = layout.get(nid, {})
        try:
            graph.add_node(cls, node_id=nid, params=valid, pos=lay.get("pos", (0, 0)),
                           preview=lay.get("preview", True), bypass=bypass, nickname=lay.get("nickname", ""))
        except Exception as e:  # the engine refused something the checks let through
            problems.add(nid, "params", "values the node type accepts", f"{type(e).__name__}: {str(e)[:160]}")
    for nid in layout:
        if nid not in declared:
            problems.add(None, f"layout.nodes.{nid}", "the layout of an existing node", "no node has this id")
    return declared


def _check_links(doc, graph: Graph, declared: set[str], problems: _Problems) -> None:
    raw_links = doc.get("links", [])
    if not isinstance(raw_links, list):
        problems.add(None, "links", "a list of links {from, to}", _short(raw_links))
        return
    first_into: dict[str, int] = {}
    for i, link in enumerate(raw_links):
        where = f"links[{i}]"
        if not isinstance(link, dict):
            problems.add(None, where, 'a link {"from": "node.port", "to": "node.port"}', _short(link))
            continue
        for key in link:
            if key not in ("from", "to"):
                problems.add(None, f"{where}.{key}", 'only the keys ["from", "to"]', "an unknown key")
        ends: list[tuple[str, str, Any] | None] = []
        for end, outward in (("from", True), ("to", False)):
            value = link.get(end)
            ref = _ref(value)
            if ref is None:
                problems.add(None, f"{where}.{end}", '"node.port"',
                             "nothing (the key is missing)" if end not in link else _described(value))
                ends.append(None)
                continue
            nid, port = ref
            if nid not in declared:
                problems.add(None, f"{where}.{end}", "a link to an existing node",
                             f"{value!r}: there is no node {nid!r}")
                ends.append(None)
                continue
            if nid not in graph:
                ends.append(None)  # the node itself is broken; already reported
                continue
            ports = graph.output_ports(nid) if outward else graph.input_ports(nid)
            if port not in ports:
                side = "an output" if outward else "an input"
                type_id = graph.node(nid).type_id
                sig_error = graph.signature(nid).error
                if sig_error:  # its ports cannot be known (a subgraph whose file is missing)
                    problems.add(nid, f"{where}.{end}", f"{side} port of {type_id!r}",
                                 f"{value!r}, but the node's ports are unknown: {sig_error}")
                else:
                    problems.add(nid, f"{where}.{end}", f"{side} port of {type_id!r} (one of {list(ports)})",
                                 f"{value!r}: no such port")
                ends.append(None)
                continue
            ends.append((nid, port, ports[port]))
        if None in ends:
            continue
        (sn, sp, st), (dn, dp, dt) = ends  # type: ignore[misc]  # no None left: checked above
        dst = f"{dn}.{dp}"
        if not compatible(st, dt):
            problems.add(dn, where, f"a source of type {dt.name!r} for {dst}", f"{sn}.{sp} of type {st.name!r}")
            continue
        if dst in first_into:
            problems.add(dn, f"{where}.to", f"one link into {dst}",
                         f"a second link (the first is links[{first_into[dst]}])")
            continue
        first_into[dst] = i
        try:
            graph.link(f"{sn}.{sp}", dst)
        except Exception as e:  # a cycle, named by the engine
            problems.add(None, where, "an acyclic graph" if "cycle" in str(e) else "a link the engine accepts",
                         str(e)[:200])


def _check_io(doc, graph: Graph, declared: set[str], problems: _Problems) -> None:
    for section, outward in (("inputs", False), ("outputs", True)):
        raw = doc.get(section, {})
        if not isinstance(raw, dict):
            problems.add(None, section, '{"name": "node.output"}' if outward else '{"name": "node.param_or_port"}',
                         _short(raw))
            continue
        for name, value in raw.items():
            where = f"{section}.{name}"
            if not is_identifier(name):
                problems.add(None, where, f"a name matching {IDENTIFIER}", repr(name)[:60])
                continue
            ref = _ref(value)
            if ref is None:
                problems.add(None, where, '"node.output"' if outward else '"node.param" or "node.port"',
                             _described(value))
                continue
            nid, port = ref
            if nid not in declared:
                problems.add(None, where, "a reference to an existing node", f"{value!r}: there is no node {nid!r}")
                continue
            if nid not in graph:
                continue
            if outward:
                names = list(graph.output_ports(nid))
            else:
                names = [p.name for p in graph.params_of(nid)] + [i.name for i in graph.inputs_of(nid)]
            kind = "output" if outward else "param or input port"
            sig_error = graph.signature(nid).error
            if port not in names and sig_error and graph.node(nid).placeholder_for is None:
                problems.add(nid, where, f"a{'n' if outward else ''} {kind} of {graph.node(nid).type_id!r}",
                             f"{value!r}, but the node's ports are unknown: {sig_error}")
                continue
            if port not in names and graph.node(nid).placeholder_for is None:
                problems.add(nid, where, f"a{'n' if outward else ''} {kind} of {graph.node(nid).type_id!r} "
                             f"(one of {names})", f"{value!r}: no such {kind}")
                continue
            try:
                (graph.set_output if outward else graph.set_input)(name, value)
            except Exception as e:
                problems.add(nid, where, f"a {kind} the engine accepts", str(e)[:200])


def _load_doc(doc: dict, registry: Registry, base_dir, problems: _Problems) -> Graph:
    """Check the upgraded document and build the graph, collecting every problem."""
    for key in doc:
        if key not in _TOP_KEYS:
            problems.add(None, str(key), f"only the keys {list(_TOP_KEYS)}", "an unknown key")
    graph = Graph(registry, meta=_check_meta(doc, problems), base_dir=base_dir)
    layout, groups, notes = _check_layout(doc, problems)
    declared = _check_nodes(doc, graph, layout, problems)
    _check_links(doc, graph, declared, problems)
    _check_io(doc, graph, declared, problems)
    _check_layout_items(graph, groups, notes, declared, problems)
    problems.raise_if_any()
    return graph


def loads(text: str | bytes, *, base_dir=None, registry: Registry | None = None, source: str | None = None) -> Graph:
    """Parse, upgrade and validate a graph file's text; return the :class:`Graph`.

    Parameters
    ----------
    text : str or bytes
        The file's content (bytes must be UTF-8).
    base_dir : path-like, optional
        Folder relative paths in the graph (subgraphs) refer to.
    registry : Registry, optional
        Node types to resolve (default: :func:`default_registry`).
    source : str, optional
        Name used in error messages (the file name).

    Raises
    ------
    GraphFileError
        Listing every problem found.
    """
    problems = _Problems(source)
    registry = registry if registry is not None else default_registry()
    doc = _parse(text, problems)
    problems.raise_if_any()
    doc = _upgrade(doc, problems)
    return _load_doc(doc, registry, Path(base_dir) if base_dir is not None else None, problems)


def load(path, *, registry: Registry | None = None) -> Graph:
    """Load the graph file at ``path`` (its folder becomes ``graph.base_dir``).

    Raises ``GraphFileError`` for invalid content and ``OSError`` when the file cannot be read.
    """
    path = Path(path)
    with open(path, "rb") as f:
        data = f.read(MAX_FILE_BYTES + 1)
    return loads(data, base_dir=path.resolve().parent, registry=registry, source=str(path))


# -- writing ------------------------------------------------------------------------
def _created_with() -> str:
    try:
        from importlib.metadata import version

        return f"hyparflow {version('hyparflow')}"
    except Exception:  # pragma: no cover - not installed
        return "hyparflow"


def _coord(x: float) -> int | float:
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def to_dict(graph: Graph) -> dict:
    """The graph as the JSON-ready dict a file holds (every param written, see FORMAT.md)."""
    meta = {str(k): str(v) for k, v in (graph.meta or {}).items()}
    meta.setdefault("created_with", _created_with())
    ids = list(graph.node_ids())
    index = {nid: i for i, nid in enumerate(ids)}
    nodes, layout = [], {}
    for nid in ids:
        inst = graph.node(nid)
        params = {str(k): _jsonable(v) for k, v in inst.params.items()}
        node: dict[str, Any] = {"id": nid, "type": inst.type.type_id, "type_version": inst.type.version,
                                "params": params}
        if inst.bypass:
            node["bypass"] = True
        nodes.append(node)
        entry: dict[str, Any] = {"pos": _pair(inst.pos)}
        if not inst.preview:
            entry["preview"] = False
        if inst.nickname:
            entry["nickname"] = inst.nickname
        layout[nid] = entry
    groups = [{"id": g.id, "title": g.title, "color": g.color, "nodes": list(g.nodes)} for g in graph.groups.values()]
    notes = [{"id": n.id, "text": n.text, "pos": _pair(n.pos), "size": _pair(n.size)} for n in graph.notes.values()]

    def link_key(link):
        ports = list(graph.input_ports(link.dst_node))
        pi = ports.index(link.dst_port) if link.dst_port in ports else len(ports)
        return (index.get(link.dst_node, len(ids)), pi, link.dst_port, link.src)

    links = [{"from": lk.src, "to": lk.dst} for lk in sorted(graph.links(), key=link_key)]
    return {
        "format": FORMAT,
        "version": VERSION,
        "meta": meta,
        "nodes": nodes,
        "links": links,
        "inputs": dict(graph.inputs),
        "outputs": dict(graph.outputs),
        "layout": {"nodes": layout, "groups": groups, "notes": notes},
    }


def _pair(xy) -> list:
    return [_coord(xy[0]), _coord(xy[1])]


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return value.tolist()
    return value


_INLINE = (("links", "*"), ("layout", "nodes", "*"), ("layout", "groups", "*"))
"""Paths whose value is written on one line: each link, each node's layout entry, each group."""


def _inline(path: tuple) -> bool:
    return any(len(p) == len(path) and all(a == "*" or a == b for a, b in zip(p, path)) for p in _INLINE)


def _write(value: Any, path: tuple, out: list[str]) -> None:
    """Canonical JSON: sorted keys, 2-space indent; scalar arrays, links, layout entries and groups on one line."""
    pad = "  " * len(path)
    inline = _inline(path)
    if isinstance(value, dict) and value and not inline:
        out.append("{")
        keys = sorted(value)
        for j, k in enumerate(keys):
            out.append(f"\n{pad}  {_scalar(str(k))}: ")
            _write(value[k], path + (str(k),), out)
            if j < len(keys) - 1:
                out.append(",")
        out.append(f"\n{pad}}}")
    elif isinstance(value, (list, tuple)) and value and not inline and any(
        isinstance(v, (dict, list, tuple)) for v in value
    ):
        out.append("[")
        for j, v in enumerate(value):
            out.append(f"\n{pad}  ")
            _write(v, path + ("*",), out)
            if j < len(value) - 1:
                out.append(",")
        out.append(f"\n{pad}]")
    else:
        out.append(json.dumps(value, ensure_ascii=False, allow_nan=False, sort_keys=True, separators=(", ", ": ")))


def _scalar(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def dumps(graph: Graph) -> str:
    """The canonical file text of ``graph`` (sorted keys, 2-space indent, trailing newline)."""
    out: list[str] = []
    _write(to_dict(graph), (), out)
    return "".join(out) + "\n"


def dumps_fragment(graph: Graph, node_ids) -> str:
    """Some nodes of ``graph`` as a graph file of their own (the clipboard's format).

    The fragment holds those nodes (in graph order), the links between them,
    their layout entries and the groups made only of them; graph inputs,
    outputs and notes stay behind. :func:`loads_fragment` reads it back
    through the same checks as any file.
    """
    keep = set(node_ids)
    for nid in keep:
        graph.node(nid)  # KeyError naming close ids
    d = to_dict(graph)
    d["nodes"] = [n for n in d["nodes"] if n["id"] in keep]
    d["links"] = [lk for lk in d["links"] if endpoint_node(lk["from"]) in keep and endpoint_node(lk["to"]) in keep]
    d["inputs"], d["outputs"] = {}, {}
    d["meta"] = {"created_with": d["meta"]["created_with"]}
    lay = d["layout"]
    lay["nodes"] = {k: v for k, v in lay["nodes"].items() if k in keep}
    lay["groups"] = [g for g in lay["groups"] if g["nodes"] and set(g["nodes"]) <= keep]
    lay["notes"] = []
    out: list[str] = []
    _write(d, (), out)
    return "".join(out) + "\n"


def loads_fragment(text: str | bytes, *, registry: Registry | None = None, base_dir=None) -> Graph:
    """A fragment (or any graph file's text) as a :class:`Graph`, checked like a file
    (:class:`GraphFileError` lists every problem)."""
    return loads(text, base_dir=base_dir, registry=registry, source="the clipboard")


def save(graph: Graph, path) -> Path:
    """Write ``graph`` to ``path`` atomically (:func:`graph_engine.atomic.atomic_write`): a
    temporary file in the same folder, flushed to the disk, renamed over the target, the folder
    flushed; the mode of the file it replaces is kept.

    When ``path`` is a symlink, the file it points to is replaced and the link kept.
    If anything fails before the rename, the old file is left untouched and the
    temporary file removed. Returns the path written.
    """
    path = Path(path)
    data = dumps(graph).encode("utf-8")
    real = path.resolve()  # through a symlink: the file it points to is replaced, the link stays
    def write(tmp: Path) -> None:
        tmp.write_bytes(data)

    atomic_write(real, write, what="save")
    return path
