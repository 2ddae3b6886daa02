"""The graph model: node instances, typed links, and functions over its topology.

A :class:`Graph` holds node instances (a type, validated params, a position, a
nickname and two flags), links ``"node.port" -> "node.port"``, and the editor's
groups and notes (:mod:`graph_engine.layout`). Its topology is kept as plain
successor and predecessor tables; ``Graph.nx`` gives it as a
``networkx.MultiDiGraph`` (one edge per link, keyed by the destination port) for
analysis, and the small functions below work on any ``networkx`` digraph
(networkx is imported only when one of them is used).

Rules enforced when linking: both ends exist, the port types are compatible
(:func:`graph_engine.types.compatible`), an input takes one link (an output
feeds any number), and no link closes a cycle. Every refusal is a
:class:`LinkError` naming the ports and types, or the cycle.

Examples
--------
>>> from graph_engine.node import Node, Out, Param
>>> from graph_engine.registry import Registry
>>> reg = Registry()
>>> @reg.register
... class Num(Node):
...     type_id = "demo.num"
...     params = (Param("x", "float", 0.0),)
...     outputs = (Out("value", "float"),)
...     def compute(self, ctx, x):
...         return {"value": x}
>>> g = Graph(reg)
>>> g.add_node("demo.num", params={"x": 2.0})
'num1'
>>> g.add_node("demo.num")
'num2'
>>> g.link("num1.value", "num2.x").dst
'num2.x'
>>> g.link("num2.value", "num1.x")
Traceback (most recent call last):
...
graph_engine.graph.LinkError: cannot link num2.value to num1.x: it would close the cycle num2 -> num1 -> num2
"""
from __future__ import annotations

import copy as _copy
import dataclasses
import heapq
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import networkx as nx

from .evaluate import Evaluator
from .events import Events
from .layout import Group, LayoutError, Note, check_nickname
from .names import endpoint, endpoint_node, is_identifier, split_endpoint, type_name
from .node import In, Node, Out, Param, ParamError
from .registry import Registry, default_registry
from .types import PortType, compatible, port_type

__all__ = [
    "NodeInstance",
    "Link",
    "LinkError",
    "Signature",
    "Graph",
    "upstream",
    "downstream",
    "evaluation_order",
    "find_cycle",
    "parse_endpoint",
    "EvaluationError",
    "JSON_PORT_TYPES",
]

_LOG_LIMIT = 4096  # change-log entries kept for incremental snapshots


class LinkError(ValueError):
    """A link was refused: unknown node/port, incompatible types, taken input, or a cycle."""


class EvaluationError(RuntimeError):
    """:meth:`Graph.evaluate` could not give every output: ``states`` holds the failed nodes' states."""

    def __init__(self, message: str, states: dict):
        super().__init__(message)
        self.states = states


# -- functions over a networkx digraph ------------------------------------------------------


def upstream(g: nx.DiGraph, node: str) -> set[str]:
    """Every node ``node`` depends on (its ancestors).

    >>> import networkx as nx
    >>> g = nx.DiGraph([("a", "b"), ("b", "c")])
    >>> sorted(upstream(g, "c")), sorted(upstream(g, "a"))
    (['a', 'b'], [])
    """
    import networkx as nx

    return set(nx.ancestors(g, node))


def downstream(g: nx.DiGraph, node: str) -> set[str]:
    """Every node that depends on ``node`` (its descendants).

    >>> import networkx as nx
    >>> g = nx.DiGraph([("a", "b"), ("b", "c")])
    >>> sorted(downstream(g, "a")), sorted(downstream(g, "c"))
    (['b', 'c'], [])
    """
    import networkx as nx

    return set(nx.descendants(g, node))


def evaluation_order(g: nx.DiGraph, targets: Iterable[str] | None = None, order=None) -> list[str]:
    """The nodes needed for ``targets`` (all nodes if None), dependencies first.

    Ties are broken by ``order`` (a mapping node -> rank; default: the
    digraph's node order), so the result is deterministic.

    >>> import networkx as nx
    >>> g = nx.DiGraph([("c", "b"), ("b", "a")])
    >>> g.add_node("d")
    >>> evaluation_order(g)
    ['c', 'b', 'a', 'd']
    >>> evaluation_order(g, ["b"])
    ['c', 'b']
    """
    import networkx as nx

    if order is None:
        order = {n: i for i, n in enumerate(g.nodes)}
    if targets is None:
        sub = g
    else:
        need: set[str] = set()
        for t in targets:
            if t not in g:
                raise KeyError(f"no node {t!r}")
            if t not in need:
                need.add(t)
                need |= nx.ancestors(g, t)
        sub = g.subgraph(need)
    return list(nx.lexicographical_topological_sort(sub, key=order.__getitem__))


def find_cycle(g: nx.DiGraph) -> list[str] | None:
    """A cycle as a closed node list ``[a, b, ..., a]``, or None for a DAG.

    >>> import networkx as nx
    >>> find_cycle(nx.DiGraph([("a", "b"), ("b", "c")])) is None
    True
    >>> find_cycle(nx.DiGraph([("a", "b"), ("b", "c"), ("c", "a")]))
    ['a', 'b', 'c', 'a']
    """
    import networkx as nx

    try:
        edges = nx.find_cycle(g)
    except nx.NetworkXNoCycle:
        return None
    nodes = [e[0] for e in edges]
    return nodes + [nodes[0]]


def parse_endpoint(text: str) -> tuple[str, str]:
    """Split ``"node.port"`` into ``("node", "port")``.

    >>> parse_endpoint("grid1.net")
    ('grid1', 'net')
    """
    ends = split_endpoint(text)
    if ends is None:
        raise LinkError(f"link endpoint {text!r} is not 'node.port'")
    return ends


# -- model objects ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Signature:
    """Ports and params of one node instance (usually its class's; dynamic for subgraphs)."""

    inputs: tuple[In, ...]
    outputs: tuple[Out, ...]
    params: tuple[Param, ...]
    token: str = ""
    error: str | None = None
    in_map: dict = field(init=False, repr=False)
    param_map: dict = field(init=False, repr=False)
    input_ports: dict = field(init=False, repr=False)
    output_ports: dict = field(init=False, repr=False)

    def __post_init__(self):
        s = object.__setattr__
        s(self, "inputs", tuple(self.inputs))
        s(self, "outputs", tuple(self.outputs))
        s(self, "params", tuple(self.params))
        s(self, "in_map", {i.name: i for i in self.inputs})
        s(self, "param_map", {p.name: p for p in self.params})
        ports = {i.name: i.type for i in self.inputs}
        ports.update({p.name: p.port_type for p in self.params})
        s(self, "input_ports", ports)
        s(self, "output_ports", {o.name: o.type for o in self.outputs})

    def same_as(self, other: Signature) -> bool:
        return (
            self.inputs == other.inputs
            and self.outputs == other.outputs
            and self.params == other.params
            and self.token == other.token
            and self.error == other.error
        )


@dataclass
class NodeInstance:
    """One node of a graph. ``params`` is complete and validated.

    ``nickname`` is the name the user gave it ("" for none: editors show the
    type's title); it is editor state and changes no result.
    """

    id: str
    type: type[Node]
    params: dict
    pos: tuple[float, float] = (0.0, 0.0)
    preview: bool = True
    bypass: bool = False
    signature: Signature = field(default_factory=lambda: Signature((), (), ()), repr=False, compare=False)
    nickname: str = ""
    port_values: dict = field(default_factory=dict)
    """Values given to unlinked input ports through graph inputs (:meth:`Graph.set`); never saved."""

    @property
    def type_id(self) -> str:
        return self.type.type_id

    @property
    def placeholder_for(self) -> str | None:
        """The type id of a node type that is not installed, for a placeholder node; else None
        (see :mod:`graph_engine.placeholder`)."""
        return getattr(self.type, "placeholder_for", None)


@dataclass(frozen=True)
class Link:
    """A link from an output port to an input port."""

    src_node: str
    src_port: str
    dst_node: str
    dst_port: str

    @property
    def src(self) -> str:
        return f"{self.src_node}.{self.src_port}"

    @property
    def dst(self) -> str:
        return f"{self.dst_node}.{self.dst_port}"

    def __str__(self) -> str:
        return f"{self.src} -> {self.dst}"


_CLASS_SIGNATURES: dict[type, Signature] = {}
_NODE_SIGNATURE = Node.__dict__["signature"].__func__


def _class_signature(cls: type[Node]) -> Signature:
    sig = _CLASS_SIGNATURES.get(cls)
    if sig is None:
        sig = _CLASS_SIGNATURES[cls] = Signature(cls.inputs, cls.outputs, cls.params)
    return sig


def _pos(pos) -> tuple[float, float]:
    try:
        x, y = pos
        x, y = float(x), float(y)
    except Exception:
        raise ValueError(f"position must be two numbers (x, y), got {pos!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"position must be finite, got {pos!r}")
    return (x, y)


def _insert_at(d: dict, key, value, index: int | None) -> None:
    if index is None or index >= len(d):
        d[key] = value
        return
    items = list(d.items())
    items.insert(max(0, index), (key, value))
    d.clear()
    d.update(items)


class Graph:
    """A node graph: instances, links, graph inputs/outputs, metadata and events.

    Parameters
    ----------
    registry : Registry, optional
        Where type ids are looked up (default: :func:`default_registry`).
    meta : dict, optional
        ``title``, ``description``, ``created_with`` (free text).
    base_dir : path, optional
        Folder of the graph file; relative paths (subgraphs) resolve against it.
    """

    def __init__(self, registry: Registry | None = None, *, meta: dict | None = None, base_dir=None):
        self.registry = registry if registry is not None else default_registry()
        self.events = Events()
        self.meta: dict = {"title": "", "description": "", "created_with": _created_with()}
        if meta:
            self.meta.update(meta)
        self._base_dir = Path(base_dir) if base_dir is not None else None
        self.inputs: dict[str, str] = {}
        self.outputs: dict[str, str] = {}
        self._succ: dict[str, dict[str, int]] = {}  # node -> {successor: number of links}
        self._pred: dict[str, dict[str, int]] = {}
        self._nx_cache: tuple | None = None
        self._nodes: dict[str, NodeInstance] = {}
        self._links: dict[tuple[str, str], Link] = {}
        self._groups: dict[str, Group] = {}
        self._notes: dict[str, Note] = {}
        self._next_n: dict[str, int] = {}
        self._topo_version = 0
        self._log: list[str] = []
        self._log_base = 0

    # -- versions for incremental evaluation ----------------------------------------------
    @property
    def topology_version(self) -> int:
        """Bumped by every change of nodes, links or signatures."""
        return self._topo_version

    @property
    def change_version(self) -> int:
        """Bumped by every change that affects evaluation (params, bypass, topology)."""
        return self._log_base + len(self._log)

    def changes_since(self, version: int) -> tuple[int, set[str] | None]:
        """``(now, ids)``: the nodes whose params/bypass changed since ``version``.

        ``ids`` is None when the log no longer reaches back that far (treat
        every node as changed).
        """
        now = self._log_base + len(self._log)
        start = version - self._log_base
        if start < 0 or version > now:
            return now, None
        return now, set(self._log[start:])

    def _touch(self, node_id: str) -> None:
        if len(self._log) >= _LOG_LIMIT:
            self._log_base += len(self._log)
            self._log = []
        self._log.append(node_id)

    def _topology_changed(self, node_id: str | None = None) -> None:
        self._topo_version += 1
        if node_id is not None:
            self._touch(node_id)

    @property
    def base_dir(self) -> Path | None:
        return self._base_dir

    @base_dir.setter
    def base_dir(self, value) -> None:
        self._base_dir = Path(value) if value is not None else None
        self.refresh_signatures()

    # -- nodes -----------------------------------------------------------------------------
    def _new_id(self, cls: type[Node]) -> str:
        stem = type_name(cls.type_id)
        n = self._next_n.get(stem, 1)
        while f"{stem}{n}" in self._nodes:
            n += 1
        self._next_n[stem] = n + 1
        return f"{stem}{n}"

    def _signature(self, cls: type[Node], params: dict) -> Signature:
        if getattr(cls.signature, "__func__", None) is _NODE_SIGNATURE:
            return _class_signature(cls)
        try:
            res = cls.signature(dict(params), self._base_dir, self.registry)
            if len(res) == 3:
                ins, outs, prms = res
                token = ""
            else:
                ins, outs, prms, token = res
            return Signature(ins, outs, prms, str(token))
        except Exception as exc:
            base = _class_signature(cls)
            return Signature(base.inputs, base.outputs, base.params, error=_exc_text(exc))

    def add_node(
        self,
        type_id: str | type[Node],
        node_id: str | None = None,
        params: dict | None = None,
        pos=(0, 0),
        *,
        preview: bool = True,
        bypass: bool = False,
        nickname: str = "",
        index: int | None = None,
    ) -> str:
        """Add a node of ``type_id``; returns its id (auto: type name + number, ``add1``).

        ``type_id`` is a registered id, or a node class itself (undo passes the
        class of the node it removed). ``params`` may be partial (the rest are
        defaults); each value is validated (:class:`ParamError` names the param
        and value). ``index`` inserts at that position of :meth:`node_ids` (used by undo).
        """
        cls = type_id if isinstance(type_id, type) else self.registry.get(type_id)
        if node_id is None:
            node_id = self._new_id(cls)
        elif not is_identifier(node_id):
            raise ValueError(f"node id {node_id!r} is not an identifier (letters, digits, _)")
        elif node_id in self._nodes:
            raise ValueError(f"node id {node_id!r} is already taken")
        nickname = check_nickname(nickname)
        given = dict(params or {})
        raw = {**cls.default_params(), **given}
        sig = self._signature(cls, raw)
        full = _fill_params(node_id, cls, sig, given)
        inst = NodeInstance(node_id, cls, full, _pos(pos), bool(preview), bool(bypass), sig, nickname)
        _insert_at(self._nodes, node_id, inst, index)
        self._succ[node_id], self._pred[node_id] = {}, {}
        self._topology_changed(node_id)
        self.events.emit("node_added", node_id=node_id)
        return node_id

    def remove_node(self, node_id: str) -> None:
        """Remove a node, its links (``link_removed`` first), graph inputs/outputs naming it,
        and its place in groups (``group_changed``)."""
        self.node(node_id)
        for lk in [lk for lk in self._links.values() if node_id in (lk.src_node, lk.dst_node)]:
            self.unlink(lk.dst)
        for gid, grp in list(self._groups.items()):
            if node_id in grp.nodes:
                self._groups[gid] = dataclasses.replace(grp, nodes=tuple(n for n in grp.nodes if n != node_id))
                self.events.emit("group_changed", group_id=gid)
        io = False
        for table in (self.inputs, self.outputs):
            for name in [k for k, v in table.items() if endpoint_node(v) == node_id]:
                del table[name]
                io = True
        del self._nodes[node_id]
        del self._succ[node_id], self._pred[node_id]
        self._topology_changed(node_id)
        if io:
            self.events.emit("io_changed")
        self.events.emit("node_removed", node_id=node_id)

    def node(self, node_id: str) -> NodeInstance:
        """The instance ``node_id``; KeyError naming close ids."""
        try:
            return self._nodes[node_id]
        except (KeyError, TypeError):
            import difflib

            near = difflib.get_close_matches(str(node_id), list(self._nodes), n=3)
            hint = f"; did you mean {', '.join(map(repr, near))}?" if near else ""
            raise KeyError(f"no node {node_id!r}{hint}") from None

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._nodes

    def __len__(self) -> int:
        return len(self._nodes)

    def node_ids(self) -> list[str]:
        """Node ids in insertion order."""
        return list(self._nodes)

    def index_of(self, node_id: str) -> int:
        """Position of ``node_id`` in :meth:`node_ids`."""
        self.node(node_id)
        return list(self._nodes).index(node_id)

    def export_nodes(self) -> list[str]:
        """Ids of nodes whose type writes files (``is_export``)."""
        return [n for n, inst in self._nodes.items() if inst.type.is_export]

    # -- per-instance ports ----------------------------------------------------------------
    def signature(self, node_id: str) -> Signature:
        return self.node(node_id).signature

    def input_ports(self, node_id: str) -> dict[str, PortType]:
        """Linkable inputs of this instance (declared inputs, then params): name -> type."""
        return dict(self.node(node_id).signature.input_ports)

    def output_ports(self, node_id: str) -> dict[str, PortType]:
        """Outputs of this instance: name -> type."""
        return dict(self.node(node_id).signature.output_ports)

    def params_of(self, node_id: str) -> tuple[Param, ...]:
        """The Param declarations of this instance."""
        return self.node(node_id).signature.params

    def inputs_of(self, node_id: str) -> tuple[In, ...]:
        """The In declarations of this instance (params excluded)."""
        return self.node(node_id).signature.inputs

    def outputs_of(self, node_id: str) -> tuple[Out, ...]:
        return self.node(node_id).signature.outputs

    def refresh_signatures(self) -> list[str]:
        """Ask dynamic node types for their ports again (after files changed); returns changed ids."""
        return [n for n, inst in list(self._nodes.items()) if inst.type.signature_params and self._resignature(n)]

    def _resignature(self, node_id: str) -> bool:
        inst = self._nodes[node_id]
        sig = self._signature(inst.type, inst.params)
        if sig.same_as(inst.signature):
            return False
        old_params = inst.params
        inst.signature = sig
        new = {}
        for p in sig.params:
            if p.name in old_params:
                try:
                    new[p.name] = p.validate(old_params[p.name])
                    continue
                except ParamError:
                    pass
            new[p.name] = p.default
        if sig.error is not None:  # keep what we cannot check, so a save round-trips
            for k, v in old_params.items():
                new.setdefault(k, v)
        inst.params = new
        for lk in list(self._links.values()):
            if lk.dst_node == node_id:
                t = sig.input_ports.get(lk.dst_port)
                src_t = self._nodes[lk.src_node].signature.output_ports.get(lk.src_port)
                if t is None or src_t is None or not compatible(src_t, t):
                    self.unlink(lk.dst)
            elif lk.src_node == node_id:
                t = sig.output_ports.get(lk.src_port)
                dst_t = self._nodes[lk.dst_node].signature.input_ports.get(lk.dst_port)
                if t is None or dst_t is None or not compatible(t, dst_t):
                    self.unlink(lk.dst)
        self._topology_changed(node_id)
        self.events.emit("signature_changed", node_id=node_id)
        return True

    # -- params and flags ------------------------------------------------------------------
    def param_spec(self, node_id: str, name: str) -> Param:
        inst = self.node(node_id)
        try:
            return inst.signature.param_map[name]
        except KeyError:
            if inst.placeholder_for is not None:
                raise ParamError(f"node {node_id!r}: {inst.signature.error}; its params cannot be set") from None
            known = list(inst.signature.param_map)
            raise ParamError(f"node {node_id!r} ({inst.type_id}) has no param {name!r}; params: {known}") from None

    def set_param(self, node_id: str, name: str, value: Any) -> Any:
        """Validate and store a param value; emits ``param_changed``; returns the stored value.

        Setting the value already stored changes nothing and emits nothing.
        """
        inst = self.node(node_id)
        spec = inst.signature.param_map.get(name)  # (the node looked up once: param_spec would again)
        if spec is None:
            spec = self.param_spec(node_id, name)  # raises, naming the node and its params
        v = spec.validate(value)
        old = inst.params.get(name, _MISSING)
        if old is not _MISSING and type(old) is type(v) and old == v:
            return v
        inst.params[name] = v
        self._touch(node_id)
        self.events.emit("param_changed", node_id=node_id, name=name, value=v)
        if name in inst.type.signature_params:
            self._resignature(node_id)
        return v

    def set_preview(self, node_id: str, flag: bool) -> None:
        inst = self.node(node_id)
        if inst.preview != bool(flag):
            inst.preview = bool(flag)
            self.events.emit("flags_changed", node_id=node_id, preview=inst.preview, bypass=inst.bypass)

    def set_bypass(self, node_id: str, flag: bool) -> None:
        inst = self.node(node_id)
        if inst.bypass != bool(flag):
            inst.bypass = bool(flag)
            self._touch(node_id)
            self.events.emit("flags_changed", node_id=node_id, preview=inst.preview, bypass=inst.bypass)

    def move_node(self, node_id: str, pos) -> None:
        inst = self.node(node_id)
        p = _pos(pos)
        if p != inst.pos:
            inst.pos = p
            self.events.emit("node_moved", node_id=node_id, pos=p)

    def set_meta(self, key: str, value: Any) -> None:
        self.meta[key] = value
        self.events.emit("meta_changed")

    def set_nickname(self, node_id: str, text: str) -> None:
        """Name a node (printable, at most 80 characters; "" removes the nickname).

        A :class:`~graph_engine.layout.LayoutError` (a ValueError) refuses other text.
        Emits ``nickname_changed(node_id, nickname)`` when it changes.
        """
        inst = self.node(node_id)
        text = check_nickname(text)
        if text != inst.nickname:
            inst.nickname = text
            self.events.emit("nickname_changed", node_id=node_id, nickname=text)

    # -- groups and notes (editor objects; they change no result) ----------------------------
    @property
    def groups(self) -> dict[str, Group]:
        """The groups by id, in the order they were added (a copy: edit through the methods)."""
        return dict(self._groups)

    @property
    def notes(self) -> dict[str, Note]:
        """The notes by id, in the order they were added (a copy: edit through the methods)."""
        return dict(self._notes)

    def _check_group_nodes(self, group: Group) -> None:
        for i, nid in enumerate(group.nodes):
            if nid not in self._nodes:
                raise LayoutError(f"nodes[{i}]", "the id of a node of the graph", repr(nid))

    def add_group(self, group: Group, *, index: int | None = None) -> None:
        """Add ``group`` (its id not taken, its nodes in the graph); emits ``group_added(group_id)``."""
        if not isinstance(group, Group):
            raise TypeError(f"add_group expects a Group, got {type(group).__name__}")
        if group.id in self._groups:
            raise ValueError(f"group id {group.id!r} is already taken")
        self._check_group_nodes(group)
        _insert_at(self._groups, group.id, group, index)
        self.events.emit("group_added", group_id=group.id)

    def remove_group(self, group_id: str) -> Group:
        """Remove a group (its nodes stay); emits ``group_removed(group_id)``; returns it."""
        grp = self.group(group_id)
        del self._groups[group_id]
        self.events.emit("group_removed", group_id=group_id)
        return grp

    def update_group(self, group_id: str, **changes) -> Group:
        """Change ``title``, ``color`` or ``nodes`` of a group (validated); emits ``group_changed``."""
        grp = self.group(group_id)
        if "id" in changes:
            raise ValueError("a group's id cannot change (remove it and add another)")
        new = dataclasses.replace(grp, **changes)
        self._check_group_nodes(new)
        if new != grp:
            self._groups[group_id] = new
            self.events.emit("group_changed", group_id=group_id)
        return new

    def group(self, group_id: str) -> Group:
        try:
            return self._groups[group_id]
        except (KeyError, TypeError):
            raise KeyError(f"no group {group_id!r}") from None

    def add_note(self, note: Note, *, index: int | None = None) -> None:
        """Add ``note`` (its id not taken); emits ``note_added(note_id)``."""
        if not isinstance(note, Note):
            raise TypeError(f"add_note expects a Note, got {type(note).__name__}")
        if note.id in self._notes:
            raise ValueError(f"note id {note.id!r} is already taken")
        _insert_at(self._notes, note.id, note, index)
        self.events.emit("note_added", note_id=note.id)

    def remove_note(self, note_id: str) -> Note:
        """Remove a note; emits ``note_removed(note_id)``; returns it."""
        note = self.note(note_id)
        del self._notes[note_id]
        self.events.emit("note_removed", note_id=note_id)
        return note

    def update_note(self, note_id: str, **changes) -> Note:
        """Change ``text``, ``pos`` or ``size`` of a note (validated); emits ``note_changed``."""
        note = self.note(note_id)
        if "id" in changes:
            raise ValueError("a note's id cannot change (remove it and add another)")
        new = dataclasses.replace(note, **changes)
        if new != note:
            self._notes[note_id] = new
            self.events.emit("note_changed", note_id=note_id)
        return new

    def note(self, note_id: str) -> Note:
        try:
            return self._notes[note_id]
        except (KeyError, TypeError):
            raise KeyError(f"no note {note_id!r}") from None

    # -- links -----------------------------------------------------------------------------
    def link(self, src: str, dst: str, *, replace: bool = False, index: int | None = None) -> Link:
        """Link output ``src`` ("node.port") to input ``dst``; returns the Link.

        Refused with :class:`LinkError`: unknown node or port, incompatible
        types (the message names both ports and both types), ``dst`` already
        linked (unless ``replace``), or a link closing a cycle. Linking the
        same pair again returns the existing link.
        """
        sn, sp = parse_endpoint(src)
        dn, dp = parse_endpoint(dst)
        for n in (sn, dn):
            if n not in self._nodes:
                raise LinkError(f"cannot link {src} to {dst}: no node {n!r}")
        s_inst, d_inst = self._nodes[sn], self._nodes[dn]
        s_t = s_inst.signature.output_ports.get(sp)
        if s_t is None:
            raise LinkError(
                f"cannot link {src} to {dst}: node {sn!r} ({s_inst.type_id}) has no output {sp!r}; "
                f"outputs: {list(s_inst.signature.output_ports)}"
            )
        d_t = d_inst.signature.input_ports.get(dp)
        if d_t is None:
            raise LinkError(
                f"cannot link {src} to {dst}: node {dn!r} ({d_inst.type_id}) has no input {dp!r}; "
                f"inputs: {list(d_inst.signature.input_ports)}"
            )
        if not compatible(s_t, d_t):
            raise LinkError(
                f"cannot link {src} ({s_t.name}) to {dst} ({d_t.name}): "
                f"a {s_t.name!r} output cannot feed a {d_t.name!r} input"
            )
        old = self._links.get((dn, dp))
        if old is not None:
            if (old.src_node, old.src_port) == (sn, sp):
                return old
            if not replace:
                raise LinkError(f"cannot link {src} to {dst}: {dst} is already linked from {old.src} (unlink it first)")
        if sn == dn:
            raise LinkError(f"cannot link {src} to {dst}: it would close the cycle {sn} -> {sn}")
        path = self._path(dn, sn)
        if path is not None:
            chain = " -> ".join([sn] + path)
            raise LinkError(f"cannot link {src} to {dst}: it would close the cycle {chain}")
        if old is not None:
            if index is None:
                index = list(self._links).index((dn, dp))
            self.unlink(dst)
        lk = Link(sn, sp, dn, dp)
        _insert_at(self._links, (dn, dp), lk, index)
        self._succ[sn][dn] = self._succ[sn].get(dn, 0) + 1
        self._pred[dn][sn] = self._pred[dn].get(sn, 0) + 1
        self._topology_changed(dn)
        self.events.emit("link_added", src=lk.src, dst=lk.dst)
        return lk

    def unlink(self, dst: str) -> Link | None:
        """Remove the link into input ``dst``; returns it (None if there was none)."""
        dn, dp = parse_endpoint(dst)
        lk = self._links.pop((dn, dp), None)
        if lk is None:
            return None
        for table, a, b in ((self._succ, lk.src_node, dn), (self._pred, dn, lk.src_node)):
            n = table[a][b] - 1
            if n:
                table[a][b] = n
            else:
                del table[a][b]
        self._topology_changed(dn)
        self.events.emit("link_removed", src=lk.src, dst=lk.dst)
        return lk

    def links(self) -> list[Link]:
        """Every link, in the order they were made."""
        return list(self._links.values())

    def link_to(self, dst: str) -> Link | None:
        """The link into input ``dst`` ("node.port"), or None."""
        return self._links.get(parse_endpoint(dst))

    def links_from(self, node_id: str) -> list[Link]:
        return [lk for lk in self._links.values() if lk.src_node == node_id]

    def links_into(self, node_id: str) -> list[Link]:
        return [lk for lk in self._links.values() if lk.dst_node == node_id]

    def link_index(self, dst: str) -> int:
        """Position of the link into ``dst`` in :meth:`links`."""
        return list(self._links).index(parse_endpoint(dst))

    # -- graph inputs / outputs --------------------------------------------------------------
    def set_input(self, name: str, target: str) -> None:
        """Declare graph input ``name`` bound to ``target`` ("node.param" or "node.port", an input port).

        A graph input on an input port gives that port a value while it is not
        linked (:meth:`set`); the graph file stores no value for it.
        """
        if not is_identifier(name):
            raise ValueError(f"graph input name {name!r} is not an identifier")
        n, p = parse_endpoint(target)
        inst = self.node(n)
        if inst.placeholder_for is None and p not in inst.signature.in_map:  # a placeholder's: kept as is
            self.param_spec(n, p)
        self.inputs[name] = target
        self.events.emit("io_changed")

    def input_target(self, name: str) -> tuple[str, str]:
        """``(node, param or port)`` a graph input ``name`` (or a ``"node.param"`` / ``"node.port"``) sets.

        KeyError listing the graph's inputs when ``name`` is neither; a
        ParamError when the node has no such param or input port.
        """
        target = self.inputs.get(name)
        if target is not None:
            return parse_endpoint(target)
        ends = split_endpoint(name)
        if ends is None or ends[0] not in self._nodes:
            raise KeyError(f"no graph input {name!r}; inputs: {sorted(self.inputs)}")
        nid, port = ends
        sig = self._nodes[nid].signature
        if port not in sig.param_map and port not in sig.in_map:
            self.param_spec(nid, port)  # the error naming the node's params
        return ends

    def is_port_input(self, node_id: str, name: str) -> bool:
        """Whether ``name`` is an input port of ``node_id`` (declared with ``In``), not a param."""
        return name in self.node(node_id).signature.in_map

    def json_refusal(self, node_id: str, name: str) -> str | None:
        """Why a value for ``node_id.name`` cannot be written as JSON (a mesh, a net), or None when it can.

        Params and input ports of the generic types (numbers, text, vectors,
        lists, ``any``) take JSON values; a port of a node library's own type
        takes only the library's objects (through a link, a subgraph, Hops or
        :meth:`set` from Python).
        """
        inp = self.node(node_id).signature.in_map.get(name)
        if inp is None or inp.type.name in JSON_PORT_TYPES:
            return None
        return (f"{node_id}.{name} is an input port of type {inp.type.name!r}, which takes no value written as "
                "JSON (text or a number); link it inside the graph, include the graph as a subgraph, or serve "
                "it to Grasshopper (hyparflow serve)")

    def set_output(self, name: str, source: str) -> None:
        """Declare graph output ``name`` as output port ``source`` ("node.port")."""
        if not is_identifier(name):
            raise ValueError(f"graph output name {name!r} is not an identifier")
        n, p = parse_endpoint(source)
        if p not in self.node(n).signature.output_ports:
            raise LinkError(f"graph output {name!r}: node {n!r} has no output {p!r}")
        self.outputs[name] = source
        self.events.emit("io_changed")

    def remove_input(self, name: str) -> None:
        if self.inputs.pop(name, None) is not None:
            self.events.emit("io_changed")

    def remove_output(self, name: str) -> None:
        if self.outputs.pop(name, None) is not None:
            self.events.emit("io_changed")

    # -- topology queries ----------------------------------------------------------------------
    @property
    def nx(self) -> nx.MultiDiGraph:
        """The topology as a ``networkx.MultiDiGraph`` (one edge per link, keyed by the destination
        port; a snapshot, rebuilt after a change): for analysis, not for editing."""
        cached = self._nx_cache
        if cached is not None and cached[0] == self._topo_version:
            return cached[1]
        import networkx as nx

        g = nx.MultiDiGraph()
        g.add_nodes_from(self._nodes)
        for lk in self._links.values():
            g.add_edge(lk.src_node, lk.dst_node, key=lk.dst_port, src_port=lk.src_port)
        self._nx_cache = (self._topo_version, g)
        return g

    def _reach(self, start: Iterable[str], table: dict) -> set[str]:
        seen: set[str] = set()
        stack = list(start)
        while stack:
            n = stack.pop()
            for m in table[n]:
                if m not in seen:
                    seen.add(m)
                    stack.append(m)
        return seen

    def _path(self, a: str, b: str) -> list[str] | None:
        """A shortest path of links from ``a`` to ``b`` (both ends included), or None."""
        if a == b:
            return [a]
        back: dict[str, str | None] = {a: None}
        frontier = [a]
        while frontier:
            nxt = []
            for n in frontier:
                for m in self._succ[n]:
                    if m not in back:
                        back[m] = n
                        if m == b:
                            path = [m]
                            prev = back[m]
                            while prev is not None:
                                path.append(prev)
                                prev = back[prev]
                            return path[::-1]
                        nxt.append(m)
            frontier = nxt
        return None

    def upstream(self, node_id: str) -> set[str]:
        """Every node ``node_id`` depends on."""
        self.node(node_id)
        return self._reach([node_id], self._pred)

    def downstream(self, node_id: str) -> set[str]:
        """Every node that depends on ``node_id``."""
        self.node(node_id)
        return self._reach([node_id], self._succ)

    def evaluation_order(self, targets: Iterable[str] | None = None) -> list[str]:
        """Nodes needed for ``targets`` (default all), dependencies first, ties by insertion order
        (Kahn's algorithm with the insertion rank as priority)."""
        ids = list(self._nodes)
        if targets is not None:
            targets = list(targets)
            for t in targets:
                if t not in self._nodes:
                    raise KeyError(f"no node {t!r}")
            need = self._reach(targets, self._pred) | set(targets)
            ids = [n for n in ids if n in need]
        rank = {n: i for i, n in enumerate(ids)}
        indeg = {n: sum(1 for m in self._pred[n] if m in rank) for n in ids}
        heap = [rank[n] for n in ids if indeg[n] == 0]
        heapq.heapify(heap)
        out = []
        while heap:
            n = ids[heapq.heappop(heap)]
            out.append(n)
            for m in self._succ[n]:
                if m in rank:
                    indeg[m] -= 1
                    if indeg[m] == 0:
                        heapq.heappush(heap, rank[m])
        return out

    # -- scripting: set inputs by name, evaluate the outputs ---------------------------------
    def set(self, values: dict | None = None, /, **inputs: Any) -> None:
        """Set graph inputs by name (``alpha=0.8``), or ``"node.param"`` keys in ``values``.

        Each value is validated like a typed-in one (:class:`ParamError` names it);
        an unknown name is a KeyError listing the graph's inputs.
        """
        for name, value in {**(values or {}), **inputs}.items():
            nid, port = self.input_target(name)
            self.set_value(nid, port, value)

    def set_value(self, node_id: str, name: str, value: Any) -> Any:
        """Set param ``name`` (:meth:`set_param`) or give input port ``name`` a value (:meth:`set_port_value`)."""
        if name in self.node(node_id).signature.in_map:
            return self.set_port_value(node_id, name, value)
        return self.set_param(node_id, name, value)

    def set_port_value(self, node_id: str, port: str, value: Any) -> Any:
        """Give the input port ``port`` of ``node_id`` a value, used while no link feeds it; returns it.

        ``None`` takes the value away (the port's default applies again, or
        it is unconnected). A value for a port of a generic type is validated
        like a param of that kind (a ``float`` port takes a finite number, a
        ``vector`` three); other values reach the node as given, and the node
        checks them. Emits ``input_value_changed(node_id, name)``.
        """
        inst = self.node(node_id)
        inp = inst.signature.in_map.get(port)
        if inp is None:
            raise ParamError(f"node {node_id!r} ({inst.type_id}) has no input port {port!r}; "
                             f"input ports: {list(inst.signature.in_map)}")
        old = inst.port_values.get(port, _MISSING)
        if value is None:
            if old is _MISSING:
                return None
            del inst.port_values[port]
            self._topology_changed(node_id)  # the port is unconnected (or takes its default) again
        else:
            value = _port_value(node_id, inp, value)
            if old is value:
                return value
            inst.port_values[port] = value
            if old is _MISSING:
                self._topology_changed(node_id)
            else:
                self._touch(node_id)
        self.events.emit("input_value_changed", node_id=node_id, name=port)
        return value

    def evaluate(self, **options: Any) -> dict[str, Any]:
        """Compute the graph outputs and return their values by name.

        ``options`` are :class:`~graph_engine.options.EvalOptions` fields
        (``out_dir="out"`` also runs the exports into that folder). The graph
        keeps one evaluator and its cache, so evaluating again after
        :meth:`set` recomputes only what changed. A node that fails is an
        :class:`EvaluationError` naming it and its message.
        """
        ev = getattr(self, "_script_evaluator", None)
        if ev is None:
            ev = self._script_evaluator = Evaluator(self)
        if options:
            ev.options = ev.options.replace(**options)
        targets = list(dict.fromkeys(endpoint_node(s) for s in self.outputs.values()))
        run_exports = ev.options.out_dir is not None
        if run_exports:
            targets += [n for n in self.export_nodes() if n not in targets]
        states = ev.evaluate(targets, run_exports=run_exports)
        failed = {n: st for n in self.evaluation_order(targets) if not (st := states[n]).ok}
        if failed:
            lines = [f"{n} ({self._nodes[n].type_id}): {st.status}: {'; '.join(st.messages)}"
                     for n, st in failed.items()]
            raise EvaluationError("the graph could not be evaluated:\n  " + "\n  ".join(lines), failed)
        out = {}
        for name, source in self.outputs.items():
            nid, port = endpoint(source)
            out[name] = ev.value(nid, port)
        return out

    # -- copies ------------------------------------------------------------------------------
    def copy(self) -> Graph:
        """An independent copy (same registry and base_dir; no event listeners)."""
        g = Graph(self.registry, meta=_copy.deepcopy(self.meta), base_dir=self._base_dir)
        for nid, inst in self._nodes.items():
            g._nodes[nid] = NodeInstance(
                nid, inst.type, _copy.deepcopy(inst.params), inst.pos, inst.preview, inst.bypass, inst.signature,
                inst.nickname, dict(inst.port_values),
            )
            g._succ[nid], g._pred[nid] = dict(self._succ[nid]), dict(self._pred[nid])
        for key, lk in self._links.items():
            g._links[key] = lk
        g.inputs = dict(self.inputs)
        g.outputs = dict(self.outputs)
        g._groups = dict(self._groups)
        g._notes = dict(self._notes)
        g._next_n = dict(self._next_n)
        return g

    def __repr__(self) -> str:
        return f"<Graph {self.meta.get('title') or ''!r}: {len(self._nodes)} nodes, {len(self._links)} links>"


_MISSING = object()

#: Port types whose values JSON can carry (``--set``, sweeps): the generic ones and ``any``.
JSON_PORT_TYPES = frozenset(("float", "int", "bool", "str", "vector", "list", "any"))
_PORT_KINDS = {"float": "float", "int": "int", "bool": "bool", "str": "str", "vector": "vector"}


def _port_value(node_id: str, inp: In, value: Any) -> Any:
    """``value`` checked for the input port ``inp`` (generic types only; the node checks the others)."""
    name = port_type(inp.type).name
    kind = _PORT_KINDS.get(name)
    if kind is not None:
        try:
            return _port_param(kind).validate(value)
        except ParamError as e:
            why = str(e).partition(": ")[2]
            raise ParamError(f"node {node_id!r}: input {inp.name!r}: {why}") from None
    if name == "list" and not isinstance(value, (list, tuple)) and not hasattr(value, "tolist"):
        raise ParamError(f"node {node_id!r}: input {inp.name!r}: expected a list, got {type(value).__name__}")
    return value


_PORT_PARAMS: dict[str, Param] = {}


def _port_param(kind: str) -> Param:
    p = _PORT_PARAMS.get(kind)
    if p is None:
        default = {"float": 0.0, "int": 0, "bool": False, "str": "", "vector": [0.0, 0.0, 0.0]}[kind]
        p = _PORT_PARAMS[kind] = Param("value", kind, default)
    return p


def _fill_params(node_id: str, cls: type[Node], sig: Signature, given: dict) -> dict:
    full = {p.name: p.default for p in sig.params}
    for name, value in given.items():
        spec = sig.param_map.get(name)
        if spec is None:
            if sig.error is not None:
                full[name] = value  # ports unknown right now; keep the stored value as is
                continue
            raise ParamError(f"node {node_id!r} ({cls.type_id}) has no param {name!r}; params: {list(sig.param_map)}")
        full[name] = spec.validate(value)
    return full


def _exc_text(exc: BaseException) -> str:
    from .node import NodeError

    if isinstance(exc, (NodeError, LinkError, KeyError, ValueError, OSError)):
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        return str(msg)
    return f"{type(exc).__name__}: {exc}"


def _created_with() -> str:
    try:
        from importlib.metadata import version

        return f"hyparflow {version('hyparflow')}"
    except Exception:  # pragma: no cover - not installed
        return "hyparflow"
