"""Undoable edits as plain objects, and a plain undo stack.

Each command does its edit through the :class:`~graph_engine.graph.Graph` API
(so events fire as for any edit) and remembers what it needs to take it back
exactly: undo restores the same ids, params, positions, flags, links and their
order. A GUI wraps these in its own undo framework or uses :class:`UndoStack`.

Consecutive commands merge into one step when they say so: a slider drag is
many ``SetParam`` with one ``merge_key``, a multi-node drag many ``MoveNodes``.

Examples
--------
>>> from graph_engine.node import Node, Out, Param
>>> from graph_engine.registry import Registry
>>> from graph_engine.graph import Graph
>>> reg = Registry()
>>> @reg.register
... class Num(Node):
...     type_id = "demo.num"
...     params = (Param("x", "float", 0.0),)
...     outputs = (Out("value", "float"),)
...     def compute(self, ctx, x):
...         return {"value": x}
>>> g = Graph(reg)
>>> stack = UndoStack(g)
>>> stack.push(AddNode("demo.num", "a"))
>>> for v in (0.1, 0.2, 0.3):                      # one slider drag
...     stack.push(SetParam("a", "x", v, merge_key="drag-1"))
>>> len(stack), g.node("a").params["x"]
(2, 0.3)
>>> stack.undo(); g.node("a").params["x"]
0.0
>>> stack.undo(); g.node_ids()
[]
>>> stack.redo(); stack.redo(); g.node("a").params["x"]
0.3
"""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable
from typing import Any

from .events import Events
from .graph import Graph, Link, _insert_at, _pos
from .layout import Group, Note
from .names import endpoint_node

__all__ = [
    "Command",
    "AddNode",
    "RemoveNode",
    "AddLink",
    "RemoveLink",
    "SetParam",
    "SetBypass",
    "SetPreview",
    "SetNickname",
    "MoveNodes",
    "AddGroup",
    "RemoveGroup",
    "EditGroup",
    "AddNote",
    "RemoveNote",
    "EditNote",
    "Compound",
    "UndoStack",
]


class Command:
    """An undoable edit. Subclasses implement ``do`` and ``undo``; ``text`` names it for menus."""

    text: str = ""

    def do(self, graph: Graph) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def undo(self, graph: Graph) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def merge(self, other: Command) -> bool:
        """Absorb ``other`` (already done) into this command; True if merged."""
        return False

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.text!r}>"


class AddNode(Command):
    """Add a node of ``type_id`` (an id, or a node class: a placeholder's); undo removes it.
    The id chosen on the first ``do`` is kept for redo."""

    def __init__(self, type_id, node_id: str | None = None, params: dict | None = None, pos=(0, 0), *,
                 preview: bool = True, bypass: bool = False, nickname: str = ""):
        self.type_id = type_id
        self.node_id = node_id
        self.params = copy.deepcopy(params) if params else None
        self.pos = pos
        self.preview = preview
        self.bypass = bypass
        self.nickname = nickname
        self.text = f"Add {getattr(type_id, 'type_id', type_id)}"

    def do(self, graph: Graph) -> None:
        self.node_id = graph.add_node(
            self.type_id, self.node_id, copy.deepcopy(self.params), self.pos, preview=self.preview,
            bypass=self.bypass, nickname=self.nickname,
        )

    def undo(self, graph: Graph) -> None:
        assert self.node_id is not None, "undo before do"
        graph.remove_node(self.node_id)


def _capture_io(graph: Graph, node_id: str) -> list[tuple[str, int, str, str]]:
    out = []
    for table_name in ("inputs", "outputs"):
        table = getattr(graph, table_name)
        for i, (k, v) in enumerate(table.items()):
            if endpoint_node(v) == node_id:
                out.append((table_name, i, k, v))
    return out


def _restore_io(graph: Graph, io: list) -> None:
    if not io:
        return
    for table_name, i, k, v in io:
        _insert_at(getattr(graph, table_name), k, v, i)
    graph.events.emit("io_changed")


def _capture_links(graph: Graph, node_id: str) -> list[tuple[int, Link]]:
    return [(i, lk) for i, lk in enumerate(graph.links()) if node_id in (lk.src_node, lk.dst_node)]


def _restore_links(graph: Graph, links: list[tuple[int, Link]]) -> None:
    for i, lk in sorted(links, key=lambda t: t[0]):
        if graph.link_to(lk.dst) != lk:
            graph.link(lk.src, lk.dst, replace=True, index=i)


class RemoveNode(Command):
    """Remove a node with its links; undo restores node, params, position, flags, nickname, links,
    its place in groups, and order."""

    def __init__(self, node_id: str):
        self.node_id = node_id
        self.text = f"Remove {node_id}"

    def do(self, graph: Graph) -> None:
        inst = graph.node(self.node_id)
        self._saved = (
            inst.type,  # the class itself: a placeholder's type is in no registry
            copy.deepcopy(inst.params),
            inst.pos,
            inst.preview,
            inst.bypass,
            inst.nickname,
            graph.index_of(self.node_id),
        )
        self._links = _capture_links(graph, self.node_id)
        self._io = _capture_io(graph, self.node_id)
        self._groups = [(gid, grp.nodes.index(self.node_id)) for gid, grp in graph.groups.items()
                        if self.node_id in grp.nodes]
        graph.remove_node(self.node_id)

    def undo(self, graph: Graph) -> None:
        cls, params, pos, preview, bypass, nickname, index = self._saved
        graph.add_node(cls, self.node_id, copy.deepcopy(params), pos, preview=preview, bypass=bypass,
                       nickname=nickname, index=index)
        _restore_links(graph, self._links)
        _restore_io(graph, self._io)
        for gid, i in self._groups:
            nodes = list(graph.group(gid).nodes)
            nodes.insert(i, self.node_id)
            graph.update_group(gid, nodes=tuple(nodes))


class AddLink(Command):
    """Link ``src`` to ``dst`` (``replace=True`` replaces a link into ``dst``); undo restores the old one."""

    def __init__(self, src: str, dst: str, *, replace: bool = False):
        self.src, self.dst, self.replace = src, dst, replace
        self.text = f"Link {src} -> {dst}"

    def do(self, graph: Graph) -> None:
        old = graph.link_to(self.dst)
        self._old = (graph.link_index(self.dst), old) if old is not None else None
        lk = graph.link(self.src, self.dst, replace=self.replace)
        self._noop = old is not None and old == lk

    def undo(self, graph: Graph) -> None:
        if self._noop:
            return
        graph.unlink(self.dst)
        if self._old is not None:
            i, lk = self._old
            graph.link(lk.src, lk.dst, index=i)


class RemoveLink(Command):
    """Remove the link into ``dst``; undo puts it back in its place."""

    def __init__(self, dst: str):
        self.dst = dst
        self.text = f"Unlink {dst}"

    def do(self, graph: Graph) -> None:
        lk = graph.link_to(self.dst)
        self._old = (graph.link_index(self.dst), lk) if lk is not None else None
        graph.unlink(self.dst)

    def undo(self, graph: Graph) -> None:
        if self._old is not None:
            i, lk = self._old
            graph.link(lk.src, lk.dst, index=i)


_UNSET = object()


class SetParam(Command):
    """Set one param. Consecutive SetParams of the same node/param with the same (not None)
    ``merge_key`` merge into one step (a slider drag)."""

    def __init__(self, node_id: str, name: str, value: Any, *, merge_key: Any = None):
        self.node_id, self.name, self.value, self.merge_key = node_id, name, value, merge_key
        self.text = f"Set {node_id}.{name}"
        self._old = _UNSET

    def do(self, graph: Graph) -> None:
        inst = graph.node(self.node_id)
        if self._old is _UNSET:
            self._old = copy.deepcopy(inst.params.get(self.name))
        self._dynamic = self.name in inst.type.signature_params
        if self._dynamic:  # the ports may change: remember everything they affect
            self._params = copy.deepcopy(inst.params)
            self._links = _capture_links(graph, self.node_id)
            self._io = _capture_io(graph, self.node_id)
        graph.set_param(self.node_id, self.name, self.value)

    def undo(self, graph: Graph) -> None:
        graph.set_param(self.node_id, self.name, self._old)
        if self._dynamic:
            inst = graph.node(self.node_id)
            for k, v in self._params.items():
                if k != self.name and inst.params.get(k, _UNSET) != v and k in inst.signature.param_map:
                    graph.set_param(self.node_id, k, v)
            _restore_links(graph, self._links)
            for table_name, i, k, v in self._io:
                table = getattr(graph, table_name)
                if k not in table:
                    _insert_at(table, k, v, i)
            if self._io:
                graph.events.emit("io_changed")

    def merge(self, other: Command) -> bool:
        if (
            isinstance(other, SetParam)
            and self.merge_key is not None
            and other.merge_key == self.merge_key
            and (other.node_id, other.name) == (self.node_id, self.name)
            and not self._dynamic
        ):
            self.value = other.value
            return True
        return False


class _SetFlag(Command):
    _flag = ""

    def __init__(self, node_id: str, flag: bool):
        self.node_id, self.flag = node_id, bool(flag)
        self.text = f"{'Set' if flag else 'Clear'} {self._flag} of {node_id}"

    def do(self, graph: Graph) -> None:
        self._old = getattr(graph.node(self.node_id), self._flag)
        getattr(graph, f"set_{self._flag}")(self.node_id, self.flag)

    def undo(self, graph: Graph) -> None:
        getattr(graph, f"set_{self._flag}")(self.node_id, self._old)


class SetBypass(_SetFlag):
    """Bypass a node (or stop bypassing it)."""

    _flag = "bypass"


class SetPreview(_SetFlag):
    """Show or hide a node's preview."""

    _flag = "preview"


class SetNickname(Command):
    """Name a node ("" removes the nickname)."""

    def __init__(self, node_id: str, text: str):
        self.node_id, self.nickname = node_id, text
        self.text = f"Rename {node_id}"

    def do(self, graph: Graph) -> None:
        self._old = graph.node(self.node_id).nickname
        graph.set_nickname(self.node_id, self.nickname)

    def undo(self, graph: Graph) -> None:
        graph.set_nickname(self.node_id, self._old)


class _AddItem(Command):
    _kind = ""

    def __init__(self, item):
        self.item = item
        self.text = f"Add {self._kind} {item.id}"

    def do(self, graph: Graph) -> None:
        getattr(graph, f"add_{self._kind}")(self.item)

    def undo(self, graph: Graph) -> None:
        getattr(graph, f"remove_{self._kind}")(self.item.id)


class _RemoveItem(Command):
    _kind = ""

    def __init__(self, item_id: str):
        self.item_id = item_id
        self.text = f"Remove {self._kind} {item_id}"

    def do(self, graph: Graph) -> None:
        items = getattr(graph, f"{self._kind}s")
        self._index = list(items).index(self.item_id) if self.item_id in items else None
        self._item = getattr(graph, f"remove_{self._kind}")(self.item_id)

    def undo(self, graph: Graph) -> None:
        getattr(graph, f"add_{self._kind}")(self._item, index=self._index)


class _EditItem(Command):
    _kind = ""

    def __init__(self, item_id: str, *, merge_key: Any = None, **changes):
        self.item_id, self.changes, self.merge_key = item_id, changes, merge_key
        self.text = f"Edit {self._kind} {item_id}"
        self._old: Any = None

    def do(self, graph: Graph) -> None:
        if self._old is None:
            self._old = getattr(graph, self._kind)(self.item_id)
        getattr(graph, f"update_{self._kind}")(self.item_id, **self.changes)

    def undo(self, graph: Graph) -> None:
        assert self._old is not None, "undo before do"
        old = {f.name: getattr(self._old, f.name) for f in dataclasses.fields(self._old) if f.name != "id"}
        getattr(graph, f"update_{self._kind}")(self.item_id, **old)

    def merge(self, other: Command) -> bool:
        if (
            type(other) is type(self)
            and self.merge_key is not None
            and other.merge_key == self.merge_key
            and other.item_id == self.item_id
        ):
            self.changes = {**self.changes, **other.changes}
            return True
        return False


class AddGroup(_AddItem):
    """Add a :class:`~graph_engine.layout.Group`; undo removes it."""

    _kind = "group"

    def __init__(self, group: Group):
        super().__init__(group)


class RemoveGroup(_RemoveItem):
    """Remove a group (its nodes stay); undo puts it back in its place."""

    _kind = "group"


class EditGroup(_EditItem):
    """Change a group's ``title``, ``color`` or ``nodes``; edits with one (not None) ``merge_key`` merge."""

    _kind = "group"


class AddNote(_AddItem):
    """Add a :class:`~graph_engine.layout.Note`; undo removes it."""

    _kind = "note"

    def __init__(self, note: Note):
        super().__init__(note)


class RemoveNote(_RemoveItem):
    """Remove a note; undo puts it back in its place."""

    _kind = "note"


class EditNote(_EditItem):
    """Change a note's ``text``, ``pos`` or ``size``; edits with one (not None) ``merge_key`` merge (a drag)."""

    _kind = "note"


class MoveNodes(Command):
    """Move nodes to new positions ``{id: (x, y)}``; consecutive moves of the same nodes with the
    same (not None) ``merge_key`` merge into one step (a drag)."""

    def __init__(self, positions: dict, *, merge_key: Any = None):
        self.positions = {k: _pos(v) for k, v in positions.items()}
        self.merge_key = merge_key
        self.text = f"Move {len(self.positions)} node{'s' if len(self.positions) != 1 else ''}"
        self._old: dict | None = None

    def do(self, graph: Graph) -> None:
        if self._old is None:
            self._old = {k: graph.node(k).pos for k in self.positions}
        for k, p in self.positions.items():
            graph.move_node(k, p)

    def undo(self, graph: Graph) -> None:
        for k, p in (self._old or {}).items():
            graph.move_node(k, p)

    def merge(self, other: Command) -> bool:
        if (
            isinstance(other, MoveNodes)
            and self.merge_key is not None
            and other.merge_key == self.merge_key
            and set(other.positions) == set(self.positions)
        ):
            self.positions = dict(other.positions)
            return True
        return False


class Compound(Command):
    """Several commands as one step (done in order, undone in reverse); all or nothing."""

    def __init__(self, text: str, commands: Iterable[Command]):
        self.text = text
        self.commands = list(commands)

    def do(self, graph: Graph) -> None:
        done = []
        try:
            for c in self.commands:
                c.do(graph)
                done.append(c)
        except Exception:
            for c in reversed(done):
                c.undo(graph)
            raise

    def undo(self, graph: Graph) -> None:
        for c in reversed(self.commands):
            c.undo(graph)


class UndoStack:
    """A linear history of commands on one graph, with a clean marker (the saved state).

    ``events`` emits ``changed()`` after every push, undo, redo, clear or
    clean-marker change (menus update their texts).
    """

    def __init__(self, graph: Graph, *, limit: int | None = None):
        self.graph = graph
        self.limit = limit
        self.events = Events(names=("changed",))
        self._cmds: list[Command] = []
        self._index = 0  # commands [0, index) are done
        self._clean: int = 0

    def push(self, cmd: Command) -> None:
        """Do ``cmd`` and record it (merging with the previous step if it agrees).

        If ``do`` raises, nothing is recorded and the exception propagates.
        """
        cmd.do(self.graph)
        del self._cmds[self._index:]
        if self._clean > self._index:
            self._clean = -1
        top = self._cmds[-1] if self._cmds else None
        if top is not None and self._clean != self._index and top.merge(cmd):
            self.events.emit("changed")
            return
        self._cmds.append(cmd)
        self._index += 1
        if self.limit is not None and len(self._cmds) > self.limit:
            drop = len(self._cmds) - self.limit
            del self._cmds[:drop]
            self._index -= drop
            self._clean = self._clean - drop if self._clean >= drop else -1
        self.events.emit("changed")

    def undo(self) -> None:
        """Undo the last done command (nothing if there is none)."""
        if not self.can_undo:
            return
        self._cmds[self._index - 1].undo(self.graph)
        self._index -= 1
        self.events.emit("changed")

    def redo(self) -> None:
        """Redo the next undone command (nothing if there is none)."""
        if not self.can_redo:
            return
        self._cmds[self._index].do(self.graph)
        self._index += 1
        self.events.emit("changed")

    @property
    def can_undo(self) -> bool:
        return self._index > 0

    @property
    def can_redo(self) -> bool:
        return self._index < len(self._cmds)

    @property
    def undo_text(self) -> str:
        return self._cmds[self._index - 1].text if self.can_undo else ""

    @property
    def redo_text(self) -> str:
        return self._cmds[self._index].text if self.can_redo else ""

    @property
    def is_clean(self) -> bool:
        """Whether the graph is as it was at the last :meth:`set_clean` (e.g. saved)."""
        return self._clean == self._index

    def set_clean(self) -> None:
        self._clean = self._index
        self.events.emit("changed")

    def clear(self) -> None:
        self._cmds.clear()
        self._index = 0
        self._clean = 0
        self.events.emit("changed")

    def __len__(self) -> int:
        return len(self._cmds)

    @property
    def index(self) -> int:
        """How many commands are done."""
        return self._index
