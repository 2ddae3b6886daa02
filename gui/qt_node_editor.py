"""The node editor: a QGraphicsScene mirroring a Graph, and the QGraphicsView around it.

:class:`QtNodeScene` listens to ``graph.events`` (node added/removed, link
added/removed, param changed, node moved, flags and signature changed) and keeps
one :class:`~gui.qt_node_item.QtNodeItem` per node and one
:class:`~gui.qt_wire_item.QtWireItem` per link. It never changes the graph
directly: every edit — add, delete, link, unlink, move, param, paste — is an
engine command pushed on the undo stack (:func:`gui.qt_commands.push`). What
the mouse does and what the tests call are the same methods
(:meth:`QtNodeScene.add_node`, :meth:`QtNodeScene.link`, ...).

:class:`QtNodeEditor` is the view: zoom around the cursor (wheel), pan (middle
drag or space + drag), rubber-band selection, frame all (F), Tab or a
double-click for the quick search, and drops from the palette.
"""
from __future__ import annotations

import re
import time

from PySide6.QtCore import QEvent, QPointF, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QColor, QCursor, QKeySequence, QPainter, QPen, QTransform
from PySide6.QtWidgets import QApplication, QGraphicsScene, QGraphicsView, QToolTip

from graph_engine.graph import LinkError
from graph_engine.node import ParamError

from . import theme
from .qt_canvas_items import GROUP_COLORS, QtGroupItem, QtNoteItem
from .qt_commands import push
from .qt_node_item import QtNodeItem, QtPortItem
from .qt_search import NODE_TYPE_MIME, QtQuickSearch
from .qt_wire_item import QtWireItem

__all__ = ["QtNodeScene", "QtNodeEditor", "CLIPBOARD_MIME"]

CLIPBOARD_MIME = "application/x-hyparflow-nodes"
#: how long one event-loop turn may spend building inline editors (a large graph's come over a few frames)
EDITOR_SLICE_S = 0.008
#: a document opening on the canvas adds its node boxes and wires over event-loop turns, about this
#: long of each (the boxes in view first): painted in one turn, a graph's boxes held the event loop
#: for tens of milliseconds
OPEN_SLICE_S = 0.008
_TRAILING_DIGITS = re.compile(r"\d+$")


def _commands():
    import graph_engine.commands as commands

    return commands


class QtNodeScene(QGraphicsScene):
    """The canvas of one graph.

    Parameters
    ----------
    graph : graph_engine.Graph
    undo_stack : QUndoStack
        Where edits go (one per open document).

    Signals
    -------
    status(str, int)
        A message for the status bar and its timeout in ms (refused links, bad params).
    selected_nodes_changed(list)
        Ids of the selected nodes.
    """

    status = Signal(str, int)
    selected_nodes_changed = Signal(list)
    #: the view should open an inline editor: ("node", id) a nickname, ("group", id) a title, ("note", id) a text
    edit_requested = Signal(str, str)

    def __init__(self, graph, undo_stack, parent=None, *, over_turns: bool = False):
        super().__init__(parent)
        self.graph = graph
        self.undo_stack = undo_stack
        self.node_items: dict[str, QtNodeItem] = {}
        self.wires: dict[str, QtWireItem] = {}   # by destination "node.port"
        self.states: dict[str, object] = {}
        self.last_refusal: str | None = None
        self.last_error: str | None = None   # the engine's reason for the last refused edit
        self.detail = True                   # False when the view is zoomed out below DETAIL_ZOOM
        self._drag = None          # wire being drawn: dict(wire, fixed port, picked-up link)
        self._hover_port = None
        self._syncing = False
        self._paste_count = 0
        self._refused_wires: list[QtWireItem] = []   # shown red for a moment after a refused drop
        self._refused_timer = QTimer(self)
        self._refused_timer.setSingleShot(True)
        self._refused_timer.setInterval(1200)
        self._refused_timer.timeout.connect(self._clear_refused_wires)
        self.setSceneRect(QRectF(-50_000, -50_000, 100_000, 100_000))
        self.setItemIndexMethod(QGraphicsScene.NoIndex)
        self._unbuilt_editors: list[QtNodeItem] = []   # node boxes whose inline editors are still to build
        self._editor_timer = QTimer(self)
        self._editor_timer.setInterval(0)
        self._editor_timer.timeout.connect(self._build_some_editors)
        self.group_items: dict[str, QtGroupItem] = {}
        self.note_items: dict[str, QtNoteItem] = {}
        self._unshown: list = []   # items made but not yet on the canvas (a document opening over turns)
        self._show_timer = QTimer(self)
        self._show_timer.setInterval(0)
        self._show_timer.timeout.connect(self._show_some)
        self._offs = [
            graph.events.connect(name, getattr(self, f"_on_{name}"))
            for name in ("node_added", "node_removed", "link_added", "link_removed", "param_changed",
                         "node_moved", "flags_changed", "signature_changed", "nickname_changed",
                         "group_added", "group_removed", "group_changed", "note_added", "note_removed",
                         "note_changed")
        ]
        self._holding = bool(over_turns)
        for node_id in graph.node_ids():
            self._on_node_added(node_id)
        for lk in graph.links():
            self._on_link_added(lk.src, lk.dst)
        for group_id in graph.groups:
            self._on_group_added(group_id)
        for note_id in graph.notes:
            self._on_note_added(note_id)
        self._holding = False
        self.selectionChanged.connect(self._on_selection_changed)
        if self._unshown:
            self._show_timer.start()

    def close(self) -> None:
        """Stop listening to the graph (before dropping this scene)."""
        for off in self._offs:
            off()
        self._offs = []
        self._editor_timer.stop()
        self._unbuilt_editors.clear()
        self._show_timer.stop()
        self._unshown.clear()

    # -- opening over turns ----------------------------------------------------------------------
    @property
    def pending(self) -> bool:
        """Whether node boxes, wires, groups or notes of the opened document are still to be put on the
        canvas (over the next event-loop turns; :meth:`flush` puts them there now)."""
        return bool(self._unshown)

    def show_first(self, rect: QRectF) -> None:
        """Put the items of the opened document that lie in ``rect`` (the view's) on the canvas first,
        the nearest to its top-left corner first; the others follow."""
        corner = rect.topLeft()

        def order(item):
            r = item.sceneBoundingRect()
            d = r.topLeft() - corner
            return (not r.intersects(rect), abs(d.x()) + abs(d.y()))

        nodes = sorted((it for it in self._unshown if isinstance(it, QtNodeItem)), key=order)
        self._unshown = nodes + [it for it in self._unshown if not isinstance(it, QtNodeItem)]

    def flush(self) -> None:
        """Put every item still waiting on the canvas now."""
        while self._unshown:
            self._show(self._unshown.pop(0))
        self._show_timer.stop()

    def _show_some(self) -> None:
        """Put waiting items on the canvas for about :data:`OPEN_SLICE_S` of this turn (one at least):
        a node box with the wires whose both ends are then shown."""
        deadline = time.perf_counter() + OPEN_SLICE_S
        while self._unshown:
            self._show(self._unshown.pop(0))
            if self._unshown and time.perf_counter() > deadline:
                return
        self._show_timer.stop()

    def _show(self, item) -> None:
        if isinstance(item, QtNodeItem):
            if self.node_items.get(item.node_id) is not item:   # removed or rebuilt meanwhile
                return
            self.addItem(item)
            if item.editors_pending:
                self._unbuilt_editors.append(item)
                self._editor_timer.start()
            for wire in self.wires.values():
                if wire.scene() is None and wire.src_port.node_item.scene() is self \
                        and wire.dst_port.node_item.scene() is self:
                    self.addItem(wire)
        elif isinstance(item, QtGroupItem):
            if self.group_items.get(item.group_id) is item:
                item.refresh()
                self.addItem(item)
        elif self.note_items.get(item.note_id) is item:
            self.addItem(item)

    # -- model -> view -------------------------------------------------------------------------
    def _on_node_added(self, node_id: str) -> None:
        item = QtNodeItem(self, node_id)
        self.node_items[node_id] = item
        inst = self.graph.node(node_id)
        item.set_flags(inst.preview, inst.bypass)
        item.set_detail(self.detail)
        if node_id in self.states:
            item.set_state(self.states[node_id])
        if self._holding:
            self._unshown.append(item)
            return
        self.addItem(item)
        if item.editors_pending:
            self._unbuilt_editors.append(item)
            self._editor_timer.start()

    def _build_some_editors(self) -> None:
        """Build inline editors for about :data:`EDITOR_SLICE_S` of this event-loop turn (a graph opens
        with its boxes at once and their editors over the next few frames, never in one long stall)."""
        deadline = time.perf_counter() + EDITOR_SLICE_S
        built = False
        while self._unbuilt_editors:
            item = self._unbuilt_editors[0]
            if self.node_items.get(item.node_id) is not item:  # removed or rebuilt meanwhile
                self._unbuilt_editors.pop(0)
                continue
            left = deadline - time.perf_counter()
            if built and left <= 0:
                return
            built = True                                       # (one at least, every turn)
            if item.build_editors(max(left, 0.0)):
                self._unbuilt_editors.pop(0)
        self._editor_timer.stop()

    def build_all_editors(self) -> None:
        """Build every inline editor still pending now (the canvas completed first: :meth:`flush`)."""
        self.flush()
        for item in self._unbuilt_editors:
            item.build_editors()
        self._unbuilt_editors.clear()
        self._editor_timer.stop()

    def _on_node_removed(self, node_id: str) -> None:
        item = self.node_items.pop(node_id, None)
        self.states.pop(node_id, None)
        if item is not None:
            for dst in [d for d, w in self.wires.items() if w.src_port.node_item is item or w.dst_port.node_item is item]:
                self._remove(self.wires.pop(dst))
            self._remove(item)

    def _remove(self, item) -> None:
        if item.scene() is self:
            self.removeItem(item)

    def _on_link_added(self, src: str, dst: str) -> None:
        sn, sp = src.split(".")
        dn, dp = dst.split(".")
        s_item, d_item = self.node_items.get(sn), self.node_items.get(dn)
        if s_item is None or d_item is None or sp not in s_item.outputs or dp not in d_item.ports:
            return
        old = self.wires.pop(dst, None)
        if old is not None:
            self._remove(old)
        s_port = s_item.outputs[sp]
        d_port = d_item.ports[dp]
        wire = QtWireItem(s_port, d_port, color=s_port.ptype.color)
        wire.setToolTip(f"{src} → {dst}<br><span style='color:{s_port.ptype.color}'>{s_port.ptype.name}</span>"
                        f" → {d_port.ptype.name}<br><i>right-click or select + Del to unlink</i>")
        if s_item.scene() is self and d_item.scene() is self:
            self.addItem(wire)   # else with the later of its two boxes (see _show)
        self.wires[dst] = wire
        d_item.set_linked(dp, src)
        s_item.set_output_linked(sp, True)

    def _on_link_removed(self, src: str, dst: str) -> None:
        wire = self.wires.pop(dst, None)
        if wire is not None:
            self._remove(wire)
        dn, dp = dst.split(".")
        sn, sp = src.split(".")
        if dn in self.node_items:
            self.node_items[dn].set_linked(dp, None)
        if sn in self.node_items:
            still = any(w.src == src for w in self.wires.values())
            self.node_items[sn].set_output_linked(sp, still)

    def _on_param_changed(self, node_id: str, name: str, value) -> None:
        item = self.node_items.get(node_id)
        if item is not None:
            item.set_param(name, value)

    def _on_node_moved(self, node_id: str, pos) -> None:
        item = self.node_items.get(node_id)
        if item is not None:
            self._syncing = True
            try:
                item.setPos(QPointF(*pos))
            finally:
                self._syncing = False

    def _on_flags_changed(self, node_id: str, preview: bool, bypass: bool) -> None:
        item = self.node_items.get(node_id)
        if item is not None:
            item.set_flags(preview, bypass)

    def _on_signature_changed(self, node_id: str) -> None:
        item = self.node_items.get(node_id)
        if item is None:
            return
        selected = item.isSelected()
        self._on_node_removed(node_id)
        self._on_node_added(node_id)
        for lk in self.graph.links_into(node_id) + self.graph.links_from(node_id):
            self._on_link_added(lk.src, lk.dst)
        self.node_items[node_id].setSelected(selected)

    def _on_nickname_changed(self, node_id: str, nickname: str) -> None:
        item = self.node_items.get(node_id)
        if item is not None:
            item.set_nickname(nickname)
            self._refresh_groups_of(node_id)

    def _on_group_added(self, group_id: str) -> None:
        item = QtGroupItem(self, group_id)
        self.group_items[group_id] = item
        if self._holding:
            self._unshown.append(item)
        else:
            self.addItem(item)

    def _on_group_removed(self, group_id: str) -> None:
        item = self.group_items.pop(group_id, None)
        if item is not None:
            self._remove(item)

    def _on_group_changed(self, group_id: str) -> None:
        item = self.group_items.get(group_id)
        if item is not None and group_id in self.graph.groups:
            item.refresh()

    def _on_note_added(self, note_id: str) -> None:
        item = QtNoteItem(self, note_id)
        self.note_items[note_id] = item
        if self._holding:
            self._unshown.append(item)
        else:
            self.addItem(item)

    def _on_note_removed(self, note_id: str) -> None:
        item = self.note_items.pop(note_id, None)
        if item is not None:
            self._remove(item)

    def _on_note_changed(self, note_id: str) -> None:
        item = self.note_items.get(note_id)
        if item is not None and note_id in self.graph.notes:
            item.refresh()

    def _refresh_groups_of(self, node_id: str) -> None:
        for gid, item in self.group_items.items():
            if node_id in self.graph.group(gid).nodes:
                item.refresh()

    def _on_selection_changed(self) -> None:
        self.selected_nodes_changed.emit(self.selected_node_ids())

    # -- names, groups and notes ------------------------------------------------------------------
    def label(self, node_id: str) -> str:
        """How a node is named to the user: its nickname, else its id."""
        inst = self.graph.node(node_id) if node_id in self.graph else None
        return (inst.nickname or node_id) if inst is not None else node_id

    def set_nickname(self, node_id: str, text: str) -> bool:
        """Rename a node ("" removes the nickname): one undo step; refused text says why on the status bar."""
        text = str(text).strip()
        if node_id not in self.graph or self.graph.node(node_id).nickname == text:
            return False
        return self._push(_commands().SetNickname(node_id, text))

    def selected_group_ids(self) -> list[str]:
        return [it.group_id for it in self.selectedItems() if isinstance(it, QtGroupItem)]

    def selected_note_ids(self) -> list[str]:
        return [it.note_id for it in self.selectedItems() if isinstance(it, QtNoteItem)]

    def group_selection(self, title: str = "Group") -> str | None:
        """Frame the selected nodes in a new group (one undo step); returns its id."""
        from graph_engine.layout import Group

        nodes = self.selected_node_ids()
        if not nodes:
            self.status.emit("select the nodes to group first", 4000)
            return None
        gid = _fresh_id("group", set(self.graph.groups))
        color = GROUP_COLORS[len(self.graph.groups) % len(GROUP_COLORS)]
        if not self._push(_commands().AddGroup(Group(gid, title, color, tuple(nodes)))):
            return None
        return gid

    def ungroup_selection(self) -> bool:
        """Remove the selected groups, or the groups of the selected nodes (their nodes stay)."""
        gids = self.selected_group_ids()
        if not gids:
            chosen = set(self.selected_node_ids())
            gids = [g for g, grp in self.graph.groups.items() if chosen & set(grp.nodes)]
        if not gids:
            return False
        c = _commands()
        parts = [c.RemoveGroup(g) for g in gids]
        return self._push(parts[0] if len(parts) == 1 else c.Compound(f"Ungroup {len(parts)} groups", parts))

    def edit_group(self, group_id: str, **changes) -> bool:
        return self._push(_commands().EditGroup(group_id, **changes))

    def add_note(self, pos=(0.0, 0.0), text: str = "", size=(220.0, 90.0)) -> str | None:
        """Add a note at scene position ``pos`` (one undo step); returns its id."""
        from graph_engine.layout import Note

        if isinstance(pos, QPointF):
            pos = (pos.x(), pos.y())
        nid = _fresh_id("note", set(self.graph.notes))
        if not self._push(_commands().AddNote(Note(nid, text, (round(pos[0]), round(pos[1])), size))):
            return None
        return nid

    def edit_note(self, note_id: str, **changes) -> bool:
        if note_id not in self.graph.notes:
            return False
        note = self.graph.note(note_id)
        if all(tuple(getattr(note, k)) == tuple(v) if isinstance(v, (tuple, list)) else getattr(note, k) == v
               for k, v in changes.items()):
            return False
        ok = self._push(_commands().EditNote(note_id, **changes))
        if not ok:
            self.note_items[note_id].refresh()
        return ok

    def request_rename_group(self, group_id: str) -> None:
        self.edit_requested.emit("group", group_id)

    def request_edit_note(self, note_id: str) -> None:
        self.edit_requested.emit("note", note_id)

    def request_rename(self, node_id: str) -> None:
        self.edit_requested.emit("node", node_id)

    def set_detail(self, full: bool) -> None:
        """Full node detail, or (zoomed out) boxes with their titles only."""
        full = bool(full)
        if full != self.detail:
            self.detail = full
            for item in self.node_items.values():
                item.set_detail(full)

    # -- evaluation states ---------------------------------------------------------------------
    def set_node_state(self, node_id: str, state) -> None:
        self.states[node_id] = state
        item = self.node_items.get(node_id)
        if item is not None:
            item.set_state(state)

    def mark_stale(self, node_ids) -> None:
        for n in node_ids:
            item = self.node_items.get(n)
            if item is not None and item.state is not None and item.state.status != "stale":
                item.set_state(_Stale(item.state))

    # -- selection -----------------------------------------------------------------------------
    def selected_node_ids(self) -> list[str]:
        order = {n: i for i, n in enumerate(self.graph.node_ids())}
        ids = [it.node_id for it in self.selectedItems() if isinstance(it, QtNodeItem)]
        return sorted(ids, key=lambda n: order.get(n, 0))

    def select_nodes(self, node_ids) -> None:
        self.flush()   # a selection is made of boxes on the canvas
        self.blockSignals(True)
        try:
            self.clearSelection()
            for n in node_ids:
                if n in self.node_items:
                    self.node_items[n].setSelected(True)
        finally:
            self.blockSignals(False)
        self._on_selection_changed()

    # -- edits (all through engine commands on the undo stack) ---------------------------------
    def _push(self, command) -> bool:
        try:
            push(self.undo_stack, self.graph, command)
        except (LinkError, ParamError, KeyError, ValueError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            self.last_error = str(msg)
            self.status.emit(str(msg), 6000)
            return False
        self.last_error = None
        return True

    def add_node(self, type_id: str, pos=(0.0, 0.0), params: dict | None = None) -> str | None:
        """Add a node of ``type_id`` at scene position ``pos``; returns its id (None if refused)."""
        if isinstance(pos, QPointF):
            pos = (pos.x(), pos.y())
        cmd = _commands().AddNode(type_id, None, params, (round(pos[0]), round(pos[1])))
        before = set(self.graph.node_ids())
        if not self._push(cmd):
            return None
        new = [n for n in self.graph.node_ids() if n not in before]
        node_id = new[0] if new else getattr(cmd, "node_id", None)
        if node_id in self.node_items:
            self.select_nodes([node_id])
        return node_id

    def check_link(self, src: str, dst: str) -> str | None:
        """The engine's refusal text for linking ``src`` to ``dst`` (None: it would be accepted)."""
        trial = self.graph.copy()
        try:
            trial.link(src, dst, replace=True)
        except LinkError as exc:
            return str(exc)
        return None

    def link(self, src: str, dst: str) -> bool:
        """Link output ``src`` to input ``dst`` (replacing a link into ``dst``), as one undo step.

        A refused link returns False, keeps the message in :attr:`last_refusal`
        and emits it on :attr:`status`.
        """
        refusal = self.check_link(src, dst)
        if refusal is not None:
            self._refuse(refusal)
            return False
        c = _commands()
        old = self.graph.link_to(dst)
        if old is not None and old.src == src:
            return True
        self.last_refusal = None
        return self._push(c.AddLink(src, dst, replace=True))

    def _refuse(self, message: str) -> None:
        self.last_refusal = message
        self.status.emit(message, 8000)

    def unlink(self, dst: str) -> bool:
        if self.graph.link_to(dst) is None:
            return False
        return self._push(_commands().RemoveLink(dst))

    def remove_nodes(self, node_ids) -> bool:
        node_ids = [n for n in node_ids if n in self.graph]
        if not node_ids:
            return False
        c = _commands()
        if len(node_ids) == 1:
            return self._push(c.RemoveNode(node_ids[0]))
        return self._push(c.Compound(f"Delete {len(node_ids)} nodes", [c.RemoveNode(n) for n in node_ids]))

    def delete_selection(self) -> bool:
        """Delete the selected nodes, wires, groups (not their nodes) and notes (one undo step)."""
        nodes = self.selected_node_ids()
        gone = set(nodes)
        wires = [it.dst for it in self.selectedItems() if isinstance(it, QtWireItem)
                 and it.src_port.node_item.node_id not in gone and it.dst_port.node_item.node_id not in gone]
        groups, notes = self.selected_group_ids(), self.selected_note_ids()
        if not nodes and not wires and not groups and not notes:
            return False
        c = _commands()
        parts = ([c.RemoveLink(d) for d in wires] + [c.RemoveGroup(g) for g in groups]
                 + [c.RemoveNote(n) for n in notes] + [c.RemoveNode(n) for n in nodes])
        if len(parts) == 1:
            return self._push(parts[0])
        return self._push(c.Compound(f"Delete {len(parts)} items", parts))

    def edit_param(self, node_id: str, name: str, value, merge_key=None) -> bool:
        """Set a param through the undo stack; values of one slider drag share ``merge_key``."""
        ok = self._push(_commands().SetParam(node_id, name, value, merge_key=merge_key))
        if not ok:
            item = self.node_items.get(node_id)
            if item is not None and node_id in self.graph:
                item.set_param(name, self.graph.node(node_id).params.get(name))
        return ok

    def toggle_flag(self, node_id: str, flag: str) -> None:
        inst = self.graph.node(node_id)
        self.set_flag(node_id, flag, not getattr(inst, flag))

    def set_flag(self, node_id: str, flag: str, value: bool) -> None:
        """Preview or bypass on/off, undoable."""
        if bool(getattr(self.graph.node(node_id), flag)) == bool(value):
            return
        c = _commands()
        cls = {"preview": c.SetPreview, "bypass": c.SetBypass}[flag]
        self._push(cls(node_id, bool(value)))

    def move_nodes(self, positions: dict) -> bool:
        """Move nodes to ``{id: (x, y)}`` as one undo step."""
        moves = {n: (round(float(x), 1), round(float(y), 1)) for n, (x, y) in positions.items()
                 if n in self.graph and tuple(self.graph.node(n).pos) != (round(float(x), 1), round(float(y), 1))}
        if not moves:
            return False
        return self._push(_commands().MoveNodes(moves))

    def commit_item_moves(self) -> bool:
        """Turn node items dragged by the mouse into one MoveNodes command."""
        moves = {}
        for n, item in self.node_items.items():
            p = item.pos()
            if tuple(self.graph.node(n).pos) != (round(p.x(), 1), round(p.y(), 1)):
                moves[n] = (p.x(), p.y())
        return self.move_nodes(moves)

    def overlapping(self) -> bool:
        """Whether any two node boxes overlap (e.g. a file laid out by a script)."""
        rects = [it.sceneBoundingRect().adjusted(4, 4, -4, -4) for it in self.node_items.values()]
        return any(a.intersects(b) for i, a in enumerate(rects) for b in rects[i + 1:])

    def arranged_positions(self, *, gap_x: float = 70.0, gap_y: float = 26.0) -> dict:
        """Positions that lay the nodes out in columns by dependency depth, without overlaps.

        A node's column is the length of the longest chain of links feeding it;
        within a column nodes keep the order of their sources (then of their
        current height); columns are as wide as their widest node.
        """
        g = self.graph
        order = g.evaluation_order()
        preds: dict[str, list[str]] = {n: [] for n in order}
        for lk in g.links():
            preds[lk.dst_node].append(lk.src_node)
        depth: dict[str, int] = {}
        for n in order:
            depth[n] = 1 + max((depth[p] for p in preds[n]), default=-1)
        columns: dict[int, list[str]] = {}
        for n in order:
            columns.setdefault(depth[n], []).append(n)
        rank: dict[str, float] = {}
        positions = {}
        x = min((it.pos().x() for it in self.node_items.values()), default=0.0)
        top = min((it.pos().y() for it in self.node_items.values()), default=0.0)
        for d in sorted(columns):
            col = columns[d]

            def key(n):
                ps = [rank[p] for p in preds[n] if p in rank]
                return (sum(ps) / len(ps) if ps else float("inf"), self.node_items[n].pos().y(), n)

            col.sort(key=key)
            y = top
            for i, n in enumerate(col):
                rank[n] = i
                positions[n] = (x, y)
                y += self.node_items[n].height + gap_y
            x += max(self.node_items[n].width for n in col) + gap_x
        return positions

    def arrange(self) -> bool:
        """Lay every node out without overlaps (one undo step)."""
        return self.move_nodes(self.arranged_positions())

    def node_item_moved(self, item: QtNodeItem) -> None:
        for w in self.wires.values():
            if w.src_port.node_item is item or w.dst_port.node_item is item:
                w.update_path()
        if self.group_items:
            self._refresh_groups_of(item.node_id)

    # -- clipboard -------------------------------------------------------------------------------
    def copy_selection(self) -> str | None:
        """The selected nodes and the links between them as a graph fragment (None if nothing selected)."""
        ids = self.selected_node_ids()
        if not ids:
            return None
        from graph_engine.fileformat import dumps_fragment

        return dumps_fragment(self.graph, ids)

    def paste(self, text: str, at: QPointF | None = None) -> list[str]:
        """Add the nodes of a graph fragment ``text`` (as one undo step); returns the new ids.

        ``at``: scene position of the pasted group's top-left (default: offset from the originals).
        The fragment is checked by the graph file loader; nodes of types that are not installed
        come in as placeholders.
        """
        from graph_engine.fileformat import loads_fragment

        try:
            frag = loads_fragment(text, registry=self.graph.registry, base_dir=self.graph.base_dir)
        except (TypeError, ValueError):  # GraphFileError is a ValueError
            self.status.emit("paste: the clipboard holds no hyparflow nodes", 4000)
            return []
        ids = frag.node_ids()
        if not ids:
            self.status.emit("paste: the clipboard holds no hyparflow nodes", 4000)
            return []
        xs = [frag.node(n).pos[0] for n in ids]
        ys = [frag.node(n).pos[1] for n in ids]
        if at is None:
            self._paste_count += 1
            dx = dy = 40.0 * self._paste_count
        else:
            dx, dy = at.x() - min(xs), at.y() - min(ys)
        taken = set(self.graph.node_ids())
        id_map: dict[str, str] = {}
        c = _commands()
        parts = []
        for old, x, y in zip(ids, xs, ys):
            inst = frag.node(old)
            new = _fresh_id(old, taken)
            taken.add(new)
            id_map[old] = new
            parts.append(c.AddNode(inst.type, new, inst.params, (round(x + dx), round(y + dy)),
                                   preview=inst.preview, bypass=inst.bypass, nickname=inst.nickname))
        for lk in frag.links():
            parts.append(c.AddLink(f"{id_map[lk.src_node]}.{lk.src_port}", f"{id_map[lk.dst_node]}.{lk.dst_port}"))
        if not self._push(c.Compound(f"Paste {len(ids)} nodes", parts)):
            return []
        new_ids = list(id_map.values())
        self.select_nodes(new_ids)
        return new_ids

    def duplicate_selection(self) -> list[str]:
        text = self.copy_selection()
        if text is None:
            return []
        self._paste_count = 0
        return self.paste(text)

    # -- wire drawing ------------------------------------------------------------------------------
    def port_at(self, scene_pos: QPointF, *, radius: float = 12.0):
        """The port under ``scene_pos`` (or within ``radius`` of it)."""
        best, best_d = None, radius
        area = QRectF(scene_pos.x() - radius, scene_pos.y() - radius, 2 * radius, 2 * radius)
        for it in self.items(area):
            if isinstance(it, QtPortItem):
                d = (it.scenePos() - scene_pos).manhattanLength()
                if d <= best_d:
                    best, best_d = it, d
        return best

    def begin_wire(self, port: QtPortItem) -> None:
        """Start drawing a wire from ``port`` (from a linked input: pick its wire up)."""
        picked = None
        fixed = port
        if not port.is_output:
            lk = self.graph.link_to(port.address)
            if lk is not None:
                picked = lk.dst
                sn, sp = lk.src_node, lk.src_port
                fixed = self.node_items[sn].outputs[sp]
                self.wires[picked].setVisible(False)
        wire = QtWireItem(fixed if fixed.is_output else None, None if fixed.is_output else fixed,
                          color=fixed.ptype.color, temporary=True)
        wire.set_free_end(port.scenePos())
        self.addItem(wire)
        self._drag = {"wire": wire, "fixed": fixed, "picked": picked}
        self._dim_incompatible(fixed)

    def _dim_incompatible(self, fixed: QtPortItem | None) -> None:
        """While a wire is drawn, dim the ports that cannot take it (type or direction)."""
        from graph_engine.types import compatible

        for item in self.node_items.values():
            for port in list(item.ports.values()) + list(item.outputs.values()):
                if fixed is None:
                    port.set_dimmed(False)
                elif port.is_output == fixed.is_output or port.node_item is fixed.node_item:
                    port.set_dimmed(port is not fixed)
                else:
                    src, dst = (fixed, port) if fixed.is_output else (port, fixed)
                    port.set_dimmed(not compatible(src.ptype, dst.ptype))

    def drag_wire_to(self, scene_pos: QPointF) -> None:
        d = self._drag
        d["wire"].set_free_end(scene_pos)
        port = self.port_at(scene_pos)
        if port is not self._hover_port:
            if self._hover_port is not None:
                self._hover_port.set_hint(None)
            self._hover_port = port
            d["wire"].set_refused(False)
            if port is not None and port is not d["fixed"]:
                refusal = self._wire_refusal(d["fixed"], port, d["picked"])
                port.set_hint("refused" if refusal else "ok")
                d["wire"].set_refused(refusal is not None)
                if refusal:
                    self.status.emit(refusal, 4000)

    def _wire_refusal(self, a: QtPortItem, b: QtPortItem, picked: str | None) -> str | None:
        if a.is_output == b.is_output:
            side = "outputs" if a.is_output else "inputs"
            return f"cannot link {a.address} to {b.address}: both are {side} (drag from an output to an input)"
        src, dst = (a, b) if a.is_output else (b, a)
        if picked is not None and dst.address == picked:
            return None
        return self.check_link(src.address, dst.address)

    def _port_on_node_at(self, scene_pos: QPointF, fixed: QtPortItem):
        """A wire dropped on a node's body goes to its first compatible port (an unlinked one first)."""
        from graph_engine.types import compatible

        node = next((it for it in self.items(scene_pos) if isinstance(it, QtNodeItem)), None)
        if node is None or node is fixed.node_item:
            return None
        if fixed.is_output:
            ports = [p for p in node.ports.values() if compatible(fixed.ptype, p.ptype)]
            ports.sort(key=lambda p: (p.linked, p.kind != "input"))
        else:
            ports = [p for p in node.outputs.values() if compatible(p.ptype, fixed.ptype)]
        return ports[0] if ports else None

    def _clear_refused_wires(self) -> None:
        for wire in self._refused_wires:
            if wire.scene() is self:
                self.removeItem(wire)
        self._refused_wires = []

    def end_wire(self, scene_pos: QPointF) -> bool:
        """Finish the wire being drawn at ``scene_pos``; returns whether the graph changed."""
        d, self._drag = self._drag, None
        self._dim_incompatible(None)
        if self._hover_port is not None:
            self._hover_port.set_hint(None)
            self._hover_port = None
        wire, fixed, picked = d["wire"], d["fixed"], d["picked"]
        if picked is not None and picked in self.wires:
            self.wires[picked].setVisible(True)
        target = self.port_at(scene_pos)
        if target is None:
            target = self._port_on_node_at(scene_pos, fixed)
        changed = False
        if target is None or target is fixed:
            self.removeItem(wire)
            if picked is not None and target is None:
                changed = self.unlink(picked)
            return changed
        refusal = self._wire_refusal(fixed, target, picked)
        if refusal is not None:
            self._refuse(refusal)
            wire.set_refused(True)
            QToolTip.showText(QCursor.pos(), refusal)
            self._refused_wires.append(wire)
            self._refused_timer.start()
            return False
        self.removeItem(wire)
        src, dst = (fixed, target) if fixed.is_output else (target, fixed)
        if picked is not None and picked != dst.address:
            c = _commands()
            parts = [c.RemoveLink(picked), c.AddLink(src.address, dst.address, replace=True)]
            return self._push(c.Compound(f"Relink {src.address} → {dst.address}", parts))
        if picked == dst.address:
            return False
        return self.link(src.address, dst.address)

    @property
    def drawing_wire(self) -> bool:
        return self._drag is not None

    # -- mouse -------------------------------------------------------------------------------------
    def mousePressEvent(self, event):  # noqa: N802
        if event.button() == Qt.LeftButton:
            port = self.port_at(event.scenePos(), radius=9.0)
            if port is not None:
                self.begin_wire(port)
                event.accept()
                return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event):  # noqa: N802
        if self._drag is not None:
            self.drag_wire_to(event.scenePos())
            event.accept()
            return
        super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event):  # noqa: N802
        if self._drag is not None and event.button() == Qt.LeftButton:
            self.end_wire(event.scenePos())
            event.accept()
            return
        super().mouseReleaseEvent(event)
        if event.button() == Qt.LeftButton:
            self.commit_item_moves()

    # -- background --------------------------------------------------------------------------------
    def drawBackground(self, painter: QPainter, rect: QRectF) -> None:  # noqa: N802
        painter.fillRect(rect, QColor(theme.CANVAS))
        scale = painter.worldTransform().m11()
        for step, color in ((25, theme.CANVAS_GRID), (125, theme.CANVAS_GRID_MAJOR)):
            if step * scale < 7:
                continue
            pen = QPen(QColor(color), 0)
            painter.setPen(pen)
            left = int(rect.left()) - int(rect.left()) % step
            top = int(rect.top()) - int(rect.top()) % step
            x = left
            while x < rect.right():
                painter.drawLine(QPointF(x, rect.top()), QPointF(x, rect.bottom()))
                x += step
            y = top
            while y < rect.bottom():
                painter.drawLine(QPointF(rect.left(), y), QPointF(rect.right(), y))
                y += step


class _Stale:
    """A previous state shown greyed while a new evaluation is due."""

    def __init__(self, prev):
        self.status = "stale"
        self.messages = list(prev.messages)
        self.time = prev.time
        self.cached = prev.cached


def _fresh_id(old: str, taken: set[str]) -> str:
    stem = _TRAILING_DIGITS.sub("", old) or "node"
    n = 1
    while f"{stem}{n}" in taken:
        n += 1
    return f"{stem}{n}"


class QtNodeEditor(QGraphicsView):
    """The view of a :class:`QtNodeScene`: zoom, pan, frame, quick search, palette drops.

    Signals
    -------
    search_requested(QPointF)
    """

    MIN_ZOOM, MAX_ZOOM = 0.15, 2.5
    #: below this zoom nodes show their box and title only (rows and inline editors would not be readable)
    DETAIL_ZOOM = 0.5
    #: the smallest on-screen size (px) of the nodes' row text when a document opens
    READABLE_PX = 9.0

    def __init__(self, scene: QtNodeScene | None = None, parent=None):
        super().__init__(parent)
        self.setRenderHints(QPainter.Antialiasing | QPainter.TextAntialiasing | QPainter.SmoothPixmapTransform)
        # repaint what changed, not the whole canvas: a node's state or a slider repaints that node only
        self.setViewportUpdateMode(QGraphicsView.SmartViewportUpdate)
        self.setCacheMode(QGraphicsView.CacheBackground)
        self.setDragMode(QGraphicsView.RubberBandDrag)
        self.setRubberBandSelectionMode(Qt.IntersectsItemShape)
        self.setTransformationAnchor(QGraphicsView.AnchorUnderMouse)
        self.setResizeAnchor(QGraphicsView.AnchorViewCenter)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setAcceptDrops(True)
        self.setFocusPolicy(Qt.StrongFocus)
        self.setFrameShape(QGraphicsView.NoFrame)
        self._pan_from = None
        self._space = False
        self.search: QtQuickSearch | None = None
        self._search_pos = QPointF()
        self._inline = None   # (kind, id, editor) of the open inline editor
        self.node_menu_actions: list = []   # more actions for a node's context menu (the window's Bake)
        if scene is not None:
            self.setScene(scene)
        self._make_actions()

    # -- actions (shortcuts active while the editor has focus) ----------------------------------
    def _make_actions(self) -> None:
        def act(text, keys, slot):
            a = QAction(text, self)
            a.setShortcuts(keys if isinstance(keys, list) else [keys])
            a.setShortcutContext(Qt.WidgetWithChildrenShortcut)
            a.triggered.connect(slot)
            self.addAction(a)
            return a

        self.copy_action = act("&Copy", QKeySequence(QKeySequence.Copy), self.copy)
        self.paste_action = act("&Paste", QKeySequence(QKeySequence.Paste), self.paste)
        self.duplicate_action = act("&Duplicate", QKeySequence("Ctrl+D"), self.duplicate)
        self.delete_action = act("&Delete", [QKeySequence(QKeySequence.Delete), QKeySequence(Qt.Key_Backspace)],
                                 self.delete)
        self.frame_action = act("&Frame All", QKeySequence("F"), self.frame_all)
        self.select_all_action = act("Select &All", QKeySequence(QKeySequence.SelectAll), self.select_all)
        self.search_action = act("&Add Node…", QKeySequence(Qt.Key_Tab), lambda: self.open_search())
        self.arrange_action = act("A&rrange Nodes", QKeySequence("Ctrl+L"), self.arrange)
        self.rename_action = act("Re&name…", QKeySequence(Qt.Key_F2), self.rename_selection)
        self.group_action = act("&Group", QKeySequence("Ctrl+G"), lambda: self.node_scene.group_selection())
        self.ungroup_action = act("U&ngroup", QKeySequence("Ctrl+Shift+G"), lambda: self.node_scene.ungroup_selection())
        self.add_note_action = act("Add &Note", [], lambda: self.add_note_at_cursor())

    @property
    def node_scene(self) -> QtNodeScene:
        return self.scene()

    # -- names, groups, notes: edited in place -------------------------------------------------------
    def rename_selection(self) -> None:
        """F2: rename the selected node (or group) where its name shows."""
        scene = self.node_scene
        nodes, groups = scene.selected_node_ids(), scene.selected_group_ids()
        if len(nodes) == 1:
            self.edit_inline("node", nodes[0])
        elif not nodes and len(groups) == 1:
            self.edit_inline("group", groups[0])

    def add_note_at_cursor(self) -> str | None:
        cursor = self.mapFromGlobal(self.cursor().pos())
        if not self.viewport().rect().contains(cursor):
            cursor = self.viewport().rect().center()
        note = self.node_scene.add_note(self.mapToScene(cursor))
        if note is not None:
            self.edit_inline("note", note)
        return note

    def edit_inline(self, kind: str, item_id: str):
        """Open the inline editor of a node's nickname, a group's title or a note's text; returns it.

        Enter (Ctrl+Enter in a note) or leaving the field commits, as one undo step; Esc cancels.
        """
        from PySide6.QtWidgets import QLineEdit, QPlainTextEdit

        scene = self.node_scene
        self.close_inline(commit=True)
        if kind == "node" and item_id in scene.node_items:
            item = scene.node_items[item_id]
            rect, text = item.mapRectToScene(item.title_rect()), scene.graph.node(item_id).nickname
            editor = QLineEdit(self.viewport())
            editor.setPlaceholderText(item.cls.title)
        elif kind == "group" and item_id in scene.group_items:
            item = scene.group_items[item_id]
            rect, text = item.title_rect(), scene.graph.group(item_id).title
            editor = QLineEdit(self.viewport())
        elif kind == "note" and item_id in scene.note_items:
            item = scene.note_items[item_id]
            rect, text = item.mapRectToScene(item.rect()), scene.graph.note(item_id).text
            editor = QPlainTextEdit(self.viewport())
        else:
            return None
        editor.setObjectName("InlineEditor")
        view = self.mapFromScene(rect).boundingRect()
        editor.setGeometry(view.adjusted(0, 0, 0, 2) if kind != "note" else view)
        if isinstance(editor, QLineEdit):
            editor.setText(text)
            editor.selectAll()
            editor.returnPressed.connect(lambda: self.close_inline(commit=True))
        else:
            editor.setPlainText(text)
        editor.installEventFilter(self)
        self._inline = (kind, item_id, editor)
        editor.show()
        editor.setFocus()
        return editor

    def close_inline(self, *, commit: bool) -> None:
        inline, self._inline = getattr(self, "_inline", None), None
        if inline is None:
            return
        kind, item_id, editor = inline
        text = editor.text() if hasattr(editor, "text") else editor.toPlainText()
        editor.removeEventFilter(self)
        editor.hide()
        editor.deleteLater()
        if commit:
            scene = self.node_scene
            if kind == "node":
                scene.set_nickname(item_id, text)
            elif kind == "group" and item_id in scene.graph.groups and text != scene.graph.group(item_id).title:
                scene.edit_group(item_id, title=text)
            elif kind == "note":
                scene.edit_note(item_id, text=text)
        self.setFocus()

    def eventFilter(self, obj, event):  # noqa: N802
        inline = getattr(self, "_inline", None)
        if inline is not None and obj is inline[2]:
            t = event.type()
            if t == QEvent.ShortcutOverride and event.key() in (Qt.Key_Escape, Qt.Key_Tab, Qt.Key_Delete,
                                                                 Qt.Key_Backspace, Qt.Key_F2):
                event.accept()  # the field's keys, not the window's shortcuts (Esc cancels an evaluation there)
                return True
            if t == QEvent.KeyPress and event.key() == Qt.Key_Escape:
                self.close_inline(commit=False)
                return True
            if (t == QEvent.KeyPress and event.key() in (Qt.Key_Return, Qt.Key_Enter)
                    and event.modifiers() & Qt.ControlModifier):
                self.close_inline(commit=True)
                return True
            if t == QEvent.FocusOut:
                QTimer.singleShot(0, lambda: self.close_inline(commit=True))
        return super().eventFilter(obj, event)

    # -- editing shortcuts --------------------------------------------------------------------------
    def copy(self) -> None:
        text = self.node_scene.copy_selection()
        if text is None:
            return
        from PySide6.QtCore import QMimeData

        mime = QMimeData()
        mime.setData(CLIPBOARD_MIME, text.encode("utf-8"))
        mime.setText(text)
        QApplication.clipboard().setMimeData(mime)
        _release_clipboard_at_exit()

    def paste(self) -> list[str]:
        mime = QApplication.clipboard().mimeData()
        if mime is None:
            return []
        if mime.hasFormat(CLIPBOARD_MIME):
            text = bytes(mime.data(CLIPBOARD_MIME)).decode("utf-8")
        else:
            text = mime.text()
        at = self.mapToScene(self.mapFromGlobal(self.cursor().pos()))
        inside = self.viewport().rect().contains(self.mapFromGlobal(self.cursor().pos()))
        return self.node_scene.paste(text, at if inside else None)

    def duplicate(self) -> list[str]:
        return self.node_scene.duplicate_selection()

    def delete(self) -> None:
        self.node_scene.delete_selection()

    def select_all(self) -> None:
        for it in self.node_scene.node_items.values():
            it.setSelected(True)

    def arrange(self) -> None:
        if self.node_scene.arrange():
            self.frame_all()

    def frame_all(self, *, readable: bool = False) -> None:
        """Fit every node in the view (zoom capped at 1:1).

        ``readable``: never below the zoom at which the nodes' text is
        :data:`READABLE_PX` pixels tall; a graph too large for that shows its
        top-left part (where its inputs are) — what opening a document does.
        """
        items = list(self.node_scene.node_items.values())
        if not items:
            self.resetTransform()
            self.centerOn(0, 0)
            self._zoom_changed()
            return
        rect = items[0].sceneBoundingRect()
        for it in items[1:]:
            rect = rect.united(it.sceneBoundingRect())
        rect = rect.adjusted(-40, -40, 40, 40)
        self.fitInView(rect, Qt.KeepAspectRatio)
        least = max(self.MIN_ZOOM, self.readable_zoom()) if readable else self.MIN_ZOOM
        if self.transform().m11() > 1.0:
            self.setTransform(QTransform())
            self.centerOn(rect.center())
        elif self.transform().m11() < least:
            self.setTransform(QTransform.fromScale(least, least))
            if readable:  # the top-left corner of the graph at the top-left of the view
                view = self.viewport().rect()
                self.centerOn(rect.left() + view.width() / (2 * least), rect.top() + view.height() / (2 * least))
            else:
                self.centerOn(rect.center())
        self._zoom_changed()

    def readable_zoom(self) -> float:
        """The zoom at which the nodes' row text (8.5 pt) is :data:`READABLE_PX` pixels tall."""
        px = 8.5 * max(self.logicalDpiY(), 1) / 72.0
        return min(1.0, self.READABLE_PX / px)

    def text_px(self) -> float:
        """How tall the nodes' row text is on screen now (px)."""
        return 8.5 * max(self.logicalDpiY(), 1) / 72.0 * self.zoom()

    def zoom(self) -> float:
        return self.transform().m11()

    def _zoom_changed(self) -> None:
        scene = self.scene()
        if isinstance(scene, QtNodeScene):
            scene.set_detail(self.zoom() >= self.DETAIL_ZOOM)

    def setScene(self, scene) -> None:  # noqa: N802 - Qt API
        super().setScene(scene)
        self._zoom_changed()

    # -- quick search ---------------------------------------------------------------------------------
    def open_search(self, scene_pos: QPointF | None = None) -> QtQuickSearch:
        """Show the quick search; the chosen type is placed at ``scene_pos`` (default: the cursor)."""
        cursor = self.mapFromGlobal(self.cursor().pos())
        if scene_pos is None:
            if not self.viewport().rect().contains(cursor):
                cursor = self.viewport().rect().center()
            scene_pos = self.mapToScene(cursor)
        self._search_pos = QPointF(scene_pos)
        if self.search is None:
            self.search = QtQuickSearch(self.node_scene.graph.registry.types(), self)
            self.search.chosen.connect(self._on_search_chosen)
        else:
            self.search.types = self.node_scene.graph.registry.types()
            self.search.edit.clear()
        self.search.popup(self.viewport().mapToGlobal(self.mapFromScene(scene_pos)))
        return self.search

    def _on_search_chosen(self, type_id: str) -> None:
        self.node_scene.add_node(type_id, self._search_pos)
        self.setFocus()

    def add_node_at_center(self, type_id: str) -> str | None:
        pos = self.mapToScene(self.viewport().rect().center())
        return self.node_scene.add_node(type_id, pos - QPointF(100, 40))

    # -- events ----------------------------------------------------------------------------------------
    def event(self, event):
        # Tab opens the search instead of moving the focus (unless an inline editor has it)
        if event.type() == QEvent.KeyPress and event.key() == Qt.Key_Tab and not self._editing_inline():
            self.open_search()
            return True
        return super().event(event)

    def _editing_inline(self) -> bool:
        scene = self.scene()
        return scene is not None and scene.focusItem() is not None

    def wheelEvent(self, event):  # noqa: N802
        delta = event.angleDelta().y() or event.pixelDelta().y()
        if not delta:
            return
        factor = 1.0015 ** delta
        z = self.zoom()
        factor = max(self.MIN_ZOOM / z, min(self.MAX_ZOOM / z, factor))
        self.scale(factor, factor)
        self._zoom_changed()
        event.accept()

    def keyPressEvent(self, event):  # noqa: N802
        if event.key() == Qt.Key_Space and not event.isAutoRepeat() and not self._editing_inline():
            self._space = True
            self.viewport().setCursor(Qt.OpenHandCursor)
            event.accept()
            return
        super().keyPressEvent(event)

    def keyReleaseEvent(self, event):  # noqa: N802
        if event.key() == Qt.Key_Space and not event.isAutoRepeat():
            self._space = False
            self.viewport().unsetCursor()
        super().keyReleaseEvent(event)

    def mousePressEvent(self, event):  # noqa: N802
        if event.button() == Qt.MiddleButton or (event.button() == Qt.LeftButton and self._space):
            self._pan_from = event.position()
            self.viewport().setCursor(Qt.ClosedHandCursor)
            event.accept()
            return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event):  # noqa: N802
        if self._pan_from is not None:
            d = event.position() - self._pan_from
            self._pan_from = event.position()
            self.pan(d.x(), d.y())
            event.accept()
            return
        super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event):  # noqa: N802
        if self._pan_from is not None and event.button() in (Qt.MiddleButton, Qt.LeftButton):
            self._pan_from = None
            if self._space:
                self.viewport().setCursor(Qt.OpenHandCursor)
            else:
                self.viewport().unsetCursor()
            event.accept()
            return
        super().mouseReleaseEvent(event)

    def pan(self, dx: float, dy: float) -> None:
        """Move the canvas by (dx, dy) view pixels."""
        self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - int(dx))
        self.verticalScrollBar().setValue(self.verticalScrollBar().value() - int(dy))

    def contextMenuEvent(self, event):  # noqa: N802
        """Right click: node actions on a node, wire actions on a wire, else add / paste / arrange."""
        from PySide6.QtWidgets import QMenu

        scene = self.node_scene
        pos = self.mapToScene(event.pos())
        item = self.itemAt(event.pos())
        while item is not None and not isinstance(item, (QtNodeItem, QtWireItem, QtGroupItem, QtNoteItem)):
            item = item.parentItem()
        menu = QMenu(self)
        if isinstance(item, QtNodeItem):
            if not item.isSelected():
                scene.select_nodes([item.node_id])
            inst = scene.graph.node(item.node_id)
            menu.addAction(self.rename_action)
            a = menu.addAction("Preview", lambda: scene.set_flag(item.node_id, "preview", not inst.preview))
            a.setCheckable(True)
            a.setChecked(inst.preview)
            b = menu.addAction("Bypass", lambda: scene.set_flag(item.node_id, "bypass", not inst.bypass))
            b.setCheckable(True)
            b.setChecked(inst.bypass)
            menu.addSeparator()
            menu.addAction(self.group_action)
            if any(item.node_id in g.nodes for g in scene.graph.groups.values()):
                menu.addAction(self.ungroup_action)
            menu.addSeparator()
            menu.addAction(self.copy_action)
            menu.addAction(self.duplicate_action)
            menu.addAction(self.delete_action)
            if self.node_menu_actions:
                menu.addSeparator()
                for a in self.node_menu_actions:
                    menu.addAction(a)
        elif isinstance(item, QtWireItem):
            dst = item.dst
            menu.addAction(f"Unlink {dst}", lambda: scene.unlink(dst))
        elif isinstance(item, QtGroupItem):
            gid = item.group_id
            scene.clearSelection()
            item.setSelected(True)
            menu.addAction("Rename Group…", lambda: self.edit_inline("group", gid))
            colours = menu.addMenu("Colour")
            for color in GROUP_COLORS:
                a = colours.addAction(_swatch_icon(color), color, lambda c=color: scene.edit_group(gid, color=c))
                a.setCheckable(True)
                a.setChecked(scene.graph.group(gid).color == color)
            menu.addAction(self.ungroup_action)
        elif isinstance(item, QtNoteItem):
            nid = item.note_id
            menu.addAction("Edit Note", lambda: self.edit_inline("note", nid))
            menu.addAction("Delete Note", lambda: scene._push(_commands().RemoveNote(nid)))
        else:
            menu.addAction("Add Node…", lambda: self.open_search(pos))
            menu.addAction("Add Note", lambda: self.edit_inline("note", scene.add_note(pos)))
            menu.addAction(self.paste_action)
            menu.addSeparator()
            menu.addAction(self.select_all_action)
            menu.addAction(self.arrange_action)
            menu.addAction(self.frame_action)
        menu.exec(event.globalPos())

    def mouseDoubleClickEvent(self, event):  # noqa: N802
        under = self.itemAt(event.position().toPoint())
        if event.button() == Qt.LeftButton and (under is None or (isinstance(under, QtGroupItem) and not
                                                 under.title_rect().contains(self.mapToScene(event.position().toPoint())))):
            self.open_search(self.mapToScene(event.position().toPoint()))
            event.accept()
            return
        super().mouseDoubleClickEvent(event)

    def dragEnterEvent(self, event):  # noqa: N802
        if event.mimeData().hasFormat(NODE_TYPE_MIME):
            event.acceptProposedAction()
        else:
            super().dragEnterEvent(event)

    def dragMoveEvent(self, event):  # noqa: N802
        if event.mimeData().hasFormat(NODE_TYPE_MIME):
            event.acceptProposedAction()
        else:
            super().dragMoveEvent(event)

    def dropEvent(self, event):  # noqa: N802
        if event.mimeData().hasFormat(NODE_TYPE_MIME):
            type_id = bytes(event.mimeData().data(NODE_TYPE_MIME)).decode("utf-8")
            self.node_scene.add_node(type_id, self.mapToScene(event.position().toPoint()))
            event.acceptProposedAction()
            self.setFocus()
        else:
            super().dropEvent(event)


def _swatch_icon(color: str):
    from PySide6.QtGui import QIcon, QPixmap

    pm = QPixmap(12, 12)
    pm.fill(QColor(color))
    return QIcon(pm)


_clipboard_hook = False


def _release_clipboard_at_exit() -> None:
    """Clear our clipboard data while Python is still alive at exit.

    Qt destroys the clipboard's QMimeData in a C++ exit handler, after the
    interpreter is finalised; destroying a Python-made QMimeData then crashes
    inside shiboken. An atexit hook runs before finalisation.
    """
    global _clipboard_hook
    if _clipboard_hook:
        return
    import atexit

    def release() -> None:
        app = QApplication.instance()
        if app is not None:
            app.clipboard().clear()

    atexit.register(release)
    _clipboard_hook = True
