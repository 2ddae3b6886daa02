"""A node on the canvas: a rounded box with a title bar coloured by category, typed ports,
inline parameter editors, a preview (eye) and a bypass toggle, and its evaluation state.

Layout, top to bottom (Blender's order, which leaves room for inline editors):
title bar · output rows (port on the right) · input rows (port on the left) ·
param rows (port on the left, editor on the right) · a footer with the state.
Every param is also an input port; when it is linked the editor hides and the row
names the source.
"""
from __future__ import annotations

import functools
import html
import time

from PySide6.QtCore import QPointF, QRectF, Qt, QTimer
from PySide6.QtGui import QBrush, QColor, QFont, QFontMetricsF, QPainter, QPainterPath, QPen
from PySide6.QtWidgets import QGraphicsEllipseItem, QGraphicsItem, QGraphicsObject, QGraphicsProxyWidget, QGraphicsScene

from . import theme
from .qt_param_widgets import fit_height, make_param_widget, offered_params, plain_doc, slider_range

__all__ = ["QtNodeItem", "QtPortItem", "state_tooltip"]

TITLE_H = 24.0
ROW_H = 20.0
FOOTER_H = 15.0
PORT_R = 5.5
RADIUS = 7.0
LABEL_W = 70.0
MAX_LABEL_W = 120.0  # the widest column of param names; a longer name is elided
MIN_VALUE_W = 130.0  # the value column beside a wider names' column: three fields of a vector (the node widens)
#: the longest an inline editor's new value (set elsewhere) waits for the node's state to be painted
HOLD_REPAINT_MS = 300


@functools.lru_cache(maxsize=64)
def _font(size: float, bold: bool = False) -> QFont:
    """The canvas's font at ``size`` points, made once per size (a copy is what painters and widgets keep)."""
    return theme.font(size, bold)


@functools.lru_cache(maxsize=64)
def _metrics(size: float, bold: bool = False) -> QFontMetricsF:
    """The metrics of :func:`_font` (measured once per font, not per node and paint)."""
    return QFontMetricsF(_font(size, bold))


@functools.lru_cache(maxsize=4096)
def _elided(text: str, size: float, bold: bool, mode: Qt.TextElideMode, width: float) -> str:
    """``text`` elided to ``width`` in :func:`_font` (the same few labels are painted again and again)."""
    return _metrics(size, bold).elidedText(text, mode, width)


def _value_text(value) -> str:
    """A param's value as a row shows it before its inline editor is there."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (int, str)):
        return str(value)
    return "…"


_ITEM_FACTORY: list[QGraphicsScene] = []


def _native_ellipse(parent: QGraphicsItem) -> QGraphicsEllipseItem:
    """An ellipse item made by Qt itself (``QGraphicsScene.addEllipse``), a child of ``parent``: unlike
    one constructed from Python it has no Python subclass behind it, so painting it never calls into
    (nor waits for) the interpreter."""
    if not _ITEM_FACTORY:
        _ITEM_FACTORY.append(QGraphicsScene())
    item = _ITEM_FACTORY[0].addEllipse(QRectF())
    item.setParentItem(parent)       # (out of the factory's scene, into the parent's)
    return item


class QtPortItem(QGraphicsEllipseItem):
    """A port: a coloured dot on the node's edge. ``address`` is ``"node.port"``.

    Drawn by Qt's own ellipse items (the dot, and the hole of an unlinked input), restyled
    when the port's state changes: the canvas paints a graph's dozens of ports without a Python
    paint for each, which would cost its calls and, while the evaluation's threads hold the
    interpreter, a wait for it.
    """

    def __init__(self, node_item, name: str, ptype, *, kind: str, doc: str = ""):
        super().__init__(node_item)
        self.node_item = node_item
        self.name = name
        self.ptype = ptype
        self.kind = kind  # "output" | "input" | "param"
        self.doc = doc
        self._hover = False
        self._hint: str | None = None  # "ok" | "refused" while a wire is dragged over it
        self.dimmed = False            # cannot take the wire being drawn
        self._linked = False
        self._hole: QGraphicsEllipseItem | None = None   # the dark centre of an unlinked input (made when shown)
        self.setAcceptHoverEvents(True)
        self.setZValue(2)
        tip = f"<b>{html.escape(name)}</b> : {html.escape(ptype.name)}"
        if doc:
            tip += f"<br>{html.escape(doc)}"
        elif ptype.doc:
            tip += f"<br>{html.escape(ptype.doc)}"
        self.setToolTip(tip)
        self._restyle()

    @property
    def is_output(self) -> bool:
        return self.kind == "output"

    @property
    def address(self) -> str:
        return f"{self.node_item.node_id}.{self.name}"

    @property
    def linked(self) -> bool:
        return self._linked

    @linked.setter
    def linked(self, linked: bool) -> None:
        if self._linked != bool(linked):
            self._linked = bool(linked)
            self._restyle()

    def anchor(self) -> QPointF:
        return self.scenePos()

    def _restyle(self) -> None:
        """The dot's size, outline and fill, and the hole of an unlinked input, from the port's state."""
        r = PORT_R + (1.5 if self._hover or self._hint else 0)
        color = QColor(self.ptype.color)
        if self._hint == "refused":
            pen = QPen(QColor("#ff4d4d"), 2.5)
        elif self._hint == "ok":
            pen = QPen(QColor("#ffffff"), 2.0)
        else:
            pen = QPen(QColor("#15171a"), 1.6)
        filled = self._linked or self.is_output
        self.setPen(pen)
        self.setBrush(color if filled else color.darker(135))
        self.setRect(-r, -r, 2 * r, 2 * r)
        if not filled and self._hole is None:
            self._hole = _native_ellipse(self)
            self._hole.setAcceptedMouseButtons(Qt.NoButton)
            self._hole.setPen(Qt.NoPen)
            self._hole.setBrush(QColor("#15171a"))
        if self._hole is not None:
            h = r * 0.38
            self._hole.setRect(-h, -h, 2 * h, 2 * h)
            self._hole.setVisible(not filled)

    def set_hint(self, hint: str | None) -> None:
        if hint != self._hint:
            self._hint = hint
            self._restyle()

    def set_dimmed(self, dimmed: bool) -> None:
        if self.dimmed != dimmed:
            self.dimmed = dimmed
            self.setOpacity(0.25 if dimmed else 1.0)

    def hoverEnterEvent(self, event):  # noqa: N802
        self._hover = True
        self._restyle()

    def hoverLeaveEvent(self, event):  # noqa: N802
        self._hover = False
        self._restyle()


#: alpha of the state colour washed over a node's body
STATE_WASH = {"error": 60, "warning": 38}


def state_tooltip(node_id: str, type_id: str, state, status: str | None = None) -> str:
    """The hover text of a node: its state (``status``: as shown, e.g. "waiting"), compute time and messages."""
    lines = [f"<b>{html.escape(node_id)}</b> <span style='color:#9aa1ab'>{html.escape(type_id)}</span>"]
    if state is None:
        lines.append("not evaluated yet")
    else:
        status = status or state.status
        color = theme.STATE_COLORS.get(status, theme.TEXT)
        when = "cached" if getattr(state, "cached", False) else f"{state.time * 1000:.1f} ms"
        lines.append(f"<span style='color:{color}'><b>{html.escape(status)}</b></span> · {when}")
        for m in state.messages:
            lines.append(html.escape(m))
    return "<br>".join(lines)


class QtNodeItem(QGraphicsObject):
    """The canvas view of one node instance (``scene.graph.node(node_id)``).

    The item keeps no graph state of its own: the scene updates it from the
    graph's events (params, links, flags, position) and the evaluator's states.
    """

    def __init__(self, scene_ctrl, node_id: str):
        super().__init__()
        self.ctrl = scene_ctrl
        self.node_id = node_id
        inst = scene_ctrl.graph.node(node_id)
        self.cls = inst.type
        self.preview = bool(inst.preview)
        self.bypass = bool(inst.bypass)
        self.state = None
        self.ports: dict[str, QtPortItem] = {}      # inputs and params by name
        self.outputs: dict[str, QtPortItem] = {}
        self._editors: dict[str, object] = {}       # param name -> QtParamWidget (built so far)
        self._proxy_widgets: dict[str, QGraphicsProxyWidget] = {}
        self._unbuilt: list[tuple[object, float]] = []   # (param spec, row top) of editors still to build
        self._linked_from: dict[str, str] = {}
        self.preview_note: str | None = None   # how the 3D view's picture differs from the values
        self.nickname = inst.nickname
        self.placeholder_for = inst.placeholder_for   # the missing type of a node whose type is not installed
        self._detail = True                     # False when zoomed out: box and title only
        self._path_cache = None                 # (width, title bar, eye, bypass sign): see _paths
        self._held: list = []                   # inline editors whose new values paint with the next state
        self._release_timer = QTimer(self)      # ... or after this, when no state comes
        self._release_timer.setSingleShot(True)
        self._release_timer.setInterval(HOLD_REPAINT_MS)
        self._release_timer.timeout.connect(self.release_repaints)
        self.setFlags(
            QGraphicsItem.ItemIsMovable
            | QGraphicsItem.ItemIsSelectable
            | QGraphicsItem.ItemSendsGeometryChanges
            | QGraphicsItem.ItemUsesExtendedStyleOption   # paint() is told what is exposed (a footer: only it)
        )
        self.setAcceptHoverEvents(True)
        self.setZValue(1)
        self.sig = scene_ctrl.graph.signature(node_id)
        self._build(inst)
        self.setPos(QPointF(*inst.pos))
        self._update_tooltip()

    # -- construction ---------------------------------------------------------
    def _build(self, inst) -> None:
        """Rows: inputs on the left beside outputs on the right (Grasshopper), then one row per param."""
        cls = self.cls
        sig = self.sig
        title_w = _metrics(9.5, True).horizontalAdvance(cls.title) + 64
        label_fm = _metrics(8.5)
        ins = [i.name for i in sig.inputs]
        outs = [o.name for o in sig.outputs]
        pair_w = max([label_fm.horizontalAdvance(a) + label_fm.horizontalAdvance(b)
                      for a, b in zip(ins + [""] * len(outs), outs + [""] * len(ins))] or [0]) + 44
        # the param names' column: as wide as the longest name (Grasshopper shows them whole), the values beside it
        names_w = max([label_fm.horizontalAdvance(p.name) for p in sig.params] or [0.0]) + 17
        self.label_w = float(min(max(LABEL_W, names_w), MAX_LABEL_W))
        base = 176.0 if not sig.params else max(230.0, self.label_w + 10 + MIN_VALUE_W)
        self.width = float(min(max(base, title_w, pair_w), 320.0))
        y = TITLE_H + 3
        self._rows: list[tuple[str, str, float, bool]] = []  # (kind, name, y centre, shares its row)
        for k in range(max(len(ins), len(outs))):
            yc = y + ROW_H / 2
            both = k < len(ins) and k < len(outs)
            if k < len(outs):
                out = sig.outputs[k]
                port = QtPortItem(self, out.name, out.type, kind="output", doc=out.doc)
                port.setPos(self.width, yc)
                self.outputs[out.name] = port
                self._rows.append(("output", out.name, yc, both))
            if k < len(ins):
                inp = sig.inputs[k]
                port = QtPortItem(self, inp.name, inp.type, kind="input", doc=inp.doc)
                port.setPos(0, yc)
                self.ports[inp.name] = port
                self._rows.append(("input", inp.name, yc, both))
            y += ROW_H
        for p in offered_params(self.ctrl.graph, self.node_id, sig.params):
            yc = y + ROW_H / 2
            port = QtPortItem(self, p.name, p.port_type, kind="param", doc=p.doc)
            port.setPos(0, yc)
            self.ports[p.name] = port
            self._unbuilt.append((p, y))
            self._rows.append(("param", p.name, yc, False))
            y += ROW_H
        self.height = y + 2 + FOOTER_H
        self.prepareGeometryChange()

    # -- inline editors: built after the box, a few per event-loop turn (QtNodeScene), or on demand
    @property
    def editors(self) -> dict:
        """Param name -> its inline editor (QtParamWidget), every one of them (built now if still pending)."""
        self.build_editors()
        return self._editors

    @property
    def _proxies(self) -> dict:
        self.build_editors()
        return self._proxy_widgets

    @property
    def editors_pending(self) -> bool:
        return bool(self._unbuilt)

    def build_editors(self, budget_s: float | None = None) -> bool:
        """Build the inline editors still pending: all of them, or until ``budget_s`` seconds have passed
        (at least one). A widget in a proxy costs a millisecond or two: a large graph opened at once
        would hold the event loop for all of its editors. Returns whether none is left."""
        if not self._unbuilt:
            return True
        graph = self.ctrl.graph
        if self.node_id not in graph:  # the node is gone: its box is being dropped
            self._unbuilt.clear()
            return True
        params = graph.node(self.node_id).params
        t0 = time.perf_counter()
        while self._unbuilt:
            p, y = self._unbuilt.pop(0)
            self._make_editor(p, y, params.get(p.name, p.default))
            if budget_s is not None and time.perf_counter() - t0 >= budget_s:
                break
        self._update_slider_range(params)
        return not self._unbuilt

    def _make_editor(self, p, y: float, value) -> None:
        editor = make_param_widget(p, value, compact=True)
        editor.setAttribute(Qt.WA_TranslucentBackground)
        editor.setFont(_font(8.0))
        fit_height(editor, int(ROW_H - 3))
        editor.edited.connect(lambda value, key, name=p.name: self.ctrl.edit_param(self.node_id, name, value, key))
        editor.refused.connect(lambda reason: self.ctrl.status.emit(reason, 6000))
        proxy = QGraphicsProxyWidget(self)
        proxy.setWidget(editor)
        proxy.setZValue(3)
        proxy.setMinimumSize(0, 0)
        proxy.resize(self.width - self.label_w - 10, ROW_H - 3)
        proxy.setPos(self.label_w, y + 1.5)
        proxy.setMaximumSize(self.width - self.label_w - 10, ROW_H - 3)
        proxy.setVisible(self._detail and p.name not in self._linked_from)
        self._editors[p.name] = editor
        self._proxy_widgets[p.name] = proxy
        self.update(QRectF(self.label_w, y, self.width - self.label_w, ROW_H))  # the value painted in its place

    def _update_slider_range(self, params: dict) -> None:
        rng = slider_range(self.sig.params, params)
        editor = self._editors.get("value")
        if rng is not None and hasattr(editor, "set_range"):
            editor.set_range(*rng)

    # -- updates from the scene ------------------------------------------------
    def set_param(self, name: str, value) -> None:
        """Show a param's new value in its inline editor.

        A value set elsewhere (the inspector, undo) is shown at once but painted with the node's
        next state, in the frame that shows what it computed: with software OpenGL every repaint
        of a window holding the 3D view costs a composition of the whole window, and a slider
        stream would otherwise pay one for the canvas on every step, while the evaluation runs.
        The editor being dragged here is not held: it already shows its value.
        """
        editor = self._editors.get(name)  # (one still to build shows the graph's value when it is)
        if editor is not None:
            if self._shows_other(editor, value) and editor.isVisible():
                self._hold_repaint(editor)
            editor.set_value(value)
        if name in ("min", "max", "step"):
            self._update_slider_range(self.ctrl.graph.node(self.node_id).params)

    @staticmethod
    def _shows_other(editor, value) -> bool:
        try:
            return bool(editor.value() != value)
        except (TypeError, ValueError):  # arrays and the like: assume it changed
            return True

    def _hold_repaint(self, editor) -> None:
        if editor.updatesEnabled():
            editor.setUpdatesEnabled(False)
            self._held.append(editor)
        if not self._release_timer.isActive():
            self._release_timer.start()

    def release_repaints(self) -> None:
        """Paint the inline editors whose new values were held for the node's next state."""
        self._release_timer.stop()
        held, self._held = self._held, []
        for editor in held:
            editor.setUpdatesEnabled(True)  # (and repaints it)

    def set_linked(self, name: str, src: str | None) -> None:
        """Mark an input or param port as linked from ``src`` (None: unlinked)."""
        port = self.ports.get(name)
        if port is None:
            return
        port.linked = src is not None
        if src is None:
            self._linked_from.pop(name, None)
        else:
            self._linked_from[name] = src
        proxy = self._proxy_widgets.get(name)
        if proxy is not None:
            proxy.setVisible(src is None and self._detail)
        self._update_tooltip()  # "waiting" comes and goes with the required links
        self.update()

    def set_output_linked(self, name: str, linked: bool) -> None:
        port = self.outputs.get(name)
        if port is not None:
            port.linked = linked

    def set_flags(self, preview: bool, bypass: bool) -> None:
        self.preview = bool(preview)
        self.bypass = bool(bypass)
        self.setOpacity(0.55 if self.bypass else 1.0)
        self.update()

    def set_state(self, state) -> None:
        """Show ``state``: the whole node repaints when its status changes, else only its footer (the
        time), and nothing when that reads the same (a repaint of the inline editors is the dear part)."""
        before = (self.shown_status(), self._footer_text(self.shown_status())) if self.state is not None else None
        self.state = state
        self.release_repaints()
        self._update_tooltip()
        status = self.shown_status()
        if before is None or before[0] != status:
            self.update()
        elif before[1] != self._footer_text(status):
            self.update(self.footer_rect())

    def footer_rect(self) -> QRectF:
        """What a new time or message repaints: the footer's text, below the last row and its inline editor."""
        return QRectF(0, self.height - FOOTER_H - 1, self.width, FOOTER_H + 1)

    def set_preview_note(self, note: str | None) -> None:
        """Say on the node how its preview differs from its values (decimated, hidden), or nothing."""
        if note == self.preview_note:
            return
        self.preview_note = note
        self._update_tooltip()
        self.update()

    def _update_tooltip(self) -> None:
        doc = plain_doc(self.cls.doc())
        label = f"{self.nickname} ({self.node_id})" if self.nickname else self.node_id
        tip = state_tooltip(label, self.cls.type_id, self.state, self.shown_status())
        if self.placeholder_for is not None:
            tip += (f"<br><span style='color:{theme.STATE_COLORS['missing']}'>the node type "
                    f"{html.escape(self.placeholder_for)} v{self.cls.version} is not installed: the node keeps "
                    "its params and links and is saved back unchanged</span>")
        if self.preview_note:
            tip += f"<br><span style='color:{theme.PREVIEW_NOTE}'>preview: {html.escape(self.preview_note)}</span>"
        if doc:
            tip += f"<hr><span style='color:#9aa1ab'>{html.escape(doc)}</span>"
        self.setToolTip(tip)

    # -- geometry ---------------------------------------------------------------
    def boundingRect(self) -> QRectF:  # noqa: N802
        return QRectF(-3, -3, self.width + 6, self.height + 6)

    def eye_rect(self) -> QRectF:
        return QRectF(self.width - 44, 4, 17, 16)

    def bypass_rect(self) -> QRectF:
        return QRectF(self.width - 22, 4, 15, 16)

    def port_at(self, scene_pos: QPointF):
        """The port within a few pixels of ``scene_pos`` (None: none)."""
        for port in list(self.ports.values()) + list(self.outputs.values()):
            d = port.mapFromScene(scene_pos)
            if d.x() ** 2 + d.y() ** 2 <= (PORT_R + 4) ** 2:
                return port
        return None

    # -- painting ----------------------------------------------------------------
    def shown_status(self) -> str:
        """The state the node shows: the engine's, except ``waiting`` for a node whose required
        input is not connected yet (incomplete, not failed: orange, as in Grasshopper) and
        ``missing`` for a node whose type is not installed."""
        if self.placeholder_for is not None:
            return "missing"
        status = self.state.status if self.state is not None else "stale"
        if status == "error" and self.waiting_for_input():
            return "waiting"
        return status

    def set_detail(self, full: bool) -> None:
        """Full detail (rows, inline editors) or, zoomed out, the box and its title only."""
        full = bool(full)
        if full == self._detail:
            return
        self._detail = full
        for name, proxy in self._proxy_widgets.items():
            proxy.setVisible(full and name not in self._linked_from)
        for port in list(self.ports.values()) + list(self.outputs.values()):
            port.setVisible(full)
        self.update()

    def title_text(self) -> str:
        """What the title bar says: the node's nickname, else its type's title."""
        return self.nickname or self.cls.title

    def set_nickname(self, nickname: str) -> None:
        self.nickname = nickname or ""
        self._update_tooltip()
        self.update()

    def title_rect(self) -> QRectF:
        return QRectF(0, 0, self.width - 48, TITLE_H)

    def paint(self, painter: QPainter, option, widget=None) -> None:
        """The node, drawn layer by layer; the title bar, the rows and the footer only where they are
        exposed (``option.exposedRect``): a new time repaints the footer alone, and its paint runs none of
        the rows' Python (what lies outside the exposed rect is clipped away anyway)."""
        painter.setRenderHint(QPainter.Antialiasing)
        painter.setRenderHint(QPainter.TextAntialiasing)
        body = QRectF(0, 0, self.width, self.height)
        status = self.shown_status()
        if not self._detail:
            self._paint_overview(painter, option, body, status)
            return
        exposed = option.exposedRect
        top, bottom = exposed.top() - 1.0, exposed.bottom() + 1.0   # (a pixel for antialiasing)
        # shadow
        painter.setPen(Qt.NoPen)
        painter.setBrush(QColor(0, 0, 0, 70))
        painter.drawRoundedRect(body.translated(2.5, 3.5), RADIUS, RADIUS)
        # body
        painter.setBrush(QColor(theme.NODE_BODY_BYPASS if self.bypass else theme.NODE_BODY))
        painter.drawRoundedRect(body, RADIUS, RADIUS)
        # error / warning: the whole body washed in the state colour (readable at any zoom, selected or not)
        wash = STATE_WASH.get(status)
        if wash is not None:  # a node just dropped in ("waiting") is incomplete, not failed: no wash
            tint = QColor(theme.STATE_COLORS[status])
            tint.setAlpha(wash)
            painter.setBrush(tint)
            painter.drawRoundedRect(body, RADIUS, RADIUS)
        # title bar
        title = top <= TITLE_H + 2
        if title:
            color = theme.category_color(self.cls.category) if status != "missing" else QColor(theme.MISSING_TITLE)
            if status == "stale":
                color = color.darker(135)
            painter.setBrush(color)
            painter.drawPath(self._paths()[0])
        if status == "missing":  # a type that is not installed: cross-hatched, like a missing plug-in
            painter.setBrush(QBrush(QColor(theme.STATE_COLORS["missing"]).darker(160), Qt.DiagCrossPattern))
            painter.drawRoundedRect(body, RADIUS, RADIUS)
        # blocked: hatched body
        if status == "blocked":
            painter.setBrush(QBrush(QColor(160, 50, 50, 90), Qt.BDiagPattern))
            painter.drawRoundedRect(body, RADIUS, RADIUS)
        # title text
        if title:
            painter.setPen(QColor("#ffffff"))
            painter.setFont(_font(9.5, True))
            painter.drawText(QRectF(9, 0, self.width - 62, TITLE_H), Qt.AlignVCenter | Qt.AlignLeft,
                             _elided(self.title_text(), 9.5, True, Qt.ElideRight, self.width - 62))
            self._paint_eye(painter)
            self._paint_bypass(painter)
        # rows (those exposed)
        painter.setFont(_font(8.5))
        half = self.width / 2 - 14
        unbuilt = None
        for kind, name, yc, shared in self._rows:
            if yc + ROW_H / 2 <= top or yc - ROW_H / 2 >= bottom:
                continue
            if unbuilt is None:
                unbuilt = self._unbuilt_values()
            rect = QRectF(11, yc - ROW_H / 2, self.width - 22, ROW_H)
            room = half if shared else rect.width()
            if kind == "output":
                painter.setPen(QColor(theme.TEXT))
                painter.drawText(rect, Qt.AlignVCenter | Qt.AlignRight, _elided(name, 8.5, False, Qt.ElideRight, room))
            elif kind == "input":
                src = self._linked_from.get(name)
                painter.setPen(QColor(theme.TEXT))
                painter.drawText(rect, Qt.AlignVCenter | Qt.AlignLeft, _elided(name, 8.5, False, Qt.ElideRight, room))
                if src is None and not self._input_optional(name) and not shared:
                    painter.setPen(QColor(theme.STATE_COLORS["warning"]).darker(115))
                    painter.drawText(rect, Qt.AlignVCenter | Qt.AlignRight, "required")
            else:
                src = self._linked_from.get(name)
                painter.setPen(QColor(theme.TEXT))
                painter.drawText(QRectF(11, rect.y(), self.label_w - 13, ROW_H), Qt.AlignVCenter | Qt.AlignLeft,
                                 _elided(name, 8.5, False, Qt.ElideRight, self.label_w - 13))
                if src is not None:
                    painter.setPen(QColor(theme.TEXT_DIM))
                    w = self.width - self.label_w - 10
                    painter.drawText(QRectF(self.label_w, rect.y(), w, ROW_H), Qt.AlignVCenter | Qt.AlignLeft,
                                     _elided(f"← {src}", 8.5, False, Qt.ElideLeft, w))
                elif name in unbuilt:  # its editor comes in a moment: its value meanwhile
                    painter.setPen(QColor(theme.TEXT_DIM))
                    w = self.width - self.label_w - 10
                    painter.drawText(QRectF(self.label_w + 4, rect.y(), w - 4, ROW_H), Qt.AlignVCenter | Qt.AlignLeft,
                                     _elided(unbuilt[name], 8.5, False, Qt.ElideRight, w - 4))
        # footer: state and time
        painter.setFont(_font(7.5))
        state_color = QColor(theme.STATE_COLORS.get(status, theme.TEXT_DIM))
        footer = bottom >= self.height - FOOTER_H - 1
        if footer:
            painter.setPen(state_color if status != "ok" else QColor(theme.TEXT_DIM))
            painter.drawText(QRectF(9, self.height - FOOTER_H - 1, self.width - 18, FOOTER_H),
                             Qt.AlignVCenter | Qt.AlignLeft, self._footer_text(status))
        if footer and self.preview_note:  # the picture is not the whole value: say so where the eye is looked at
            painter.setPen(QColor(theme.PREVIEW_NOTE))
            note = self.preview_note
            tag = "hidden" if "hidden" in note else "decimated" if "drawn" in note else "preview"
            painter.drawText(QRectF(9, self.height - FOOTER_H - 1, self.width - 18, FOOTER_H),
                             Qt.AlignVCenter | Qt.AlignRight, f"◐ {tag}")
        # border: state colour; selection outside it
        width = 2.0 if status in ("error", "warning", "blocked", "waiting", "missing") else 1.3
        painter.setBrush(Qt.NoBrush)
        painter.setPen(QPen(state_color, width))
        painter.drawRoundedRect(body.adjusted(0.5, 0.5, -0.5, -0.5), RADIUS, RADIUS)
        if self.isSelected():
            painter.setPen(QPen(QColor(theme.ACCENT).lighter(120), 2.2))
            painter.drawRoundedRect(body.adjusted(-2.5, -2.5, 2.5, 2.5), RADIUS + 2, RADIUS + 2)

    def _unbuilt_values(self) -> dict[str, str]:
        """The params whose inline editor is still to be built, and their values as text."""
        if not self._unbuilt or self.node_id not in self.ctrl.graph:
            return {}
        params = self.ctrl.graph.node(self.node_id).params
        return {p.name: _value_text(params.get(p.name, p.default)) for p, _ in self._unbuilt}

    def _paint_overview(self, painter: QPainter, option, body: QRectF, status: str) -> None:
        """Zoomed out: the box in its category colour, its state border and its title, large enough to read."""
        color = theme.category_color(self.cls.category)
        if status == "stale":
            color = color.darker(135)
        painter.setPen(Qt.NoPen)
        painter.setBrush(QColor(theme.NODE_BODY_BYPASS if self.bypass else theme.NODE_BODY))
        painter.drawRoundedRect(body, RADIUS, RADIUS)
        band = QRectF(0, 0, self.width, min(self.height, max(TITLE_H, self.height * 0.45)))
        painter.setBrush(color)
        painter.drawRoundedRect(band, RADIUS, RADIUS)
        zoom = max(option.levelOfDetailFromTransform(painter.worldTransform()), 0.05)
        font = _font(min(9.5 / zoom, band.height() * 0.45), True)  # about 9.5 pt on screen
        painter.setFont(font)
        painter.setPen(QColor("#ffffff"))
        painter.drawText(band.adjusted(8, 0, -8, 0), Qt.AlignCenter,
                         QFontMetricsF(font).elidedText(self.title_text(), Qt.ElideRight, self.width - 16))
        state_color = QColor(theme.STATE_COLORS.get(status, theme.TEXT_DIM))
        painter.setBrush(Qt.NoBrush)
        painter.setPen(QPen(state_color, 2.0 / zoom if status != "ok" else 1.0 / zoom))
        painter.drawRoundedRect(body.adjusted(0.5, 0.5, -0.5, -0.5), RADIUS, RADIUS)
        if self.isSelected():
            painter.setPen(QPen(QColor(theme.ACCENT).lighter(120), 2.5 / zoom))
            painter.drawRoundedRect(body.adjusted(-3, -3, 3, 3), RADIUS + 2, RADIUS + 2)

    def _footer_text(self, status: str) -> str:
        if self.placeholder_for is not None:
            return f"missing type {self.placeholder_for} v{self.cls.version}"
        if self.bypass:
            return "bypassed"
        st = self.state
        if st is None:
            return "not evaluated"
        if status == "ok":
            return "cached" if st.cached else f"{st.time * 1000:.1f} ms"
        first = st.messages[0] if st.messages else status
        n = len(st.messages)
        more = f"  (+{n - 1})" if n > 1 else ""
        return _metrics(7.5).elidedText(f"{status}: {first}", Qt.ElideRight, self.width - 40 - 8 * len(more)) + more

    def waiting_for_input(self) -> bool:
        """Whether a required input is unconnected (the node cannot run yet: its border, not its body, says so)."""
        return any(not i.optional and i.name not in self._linked_from for i in self.sig.inputs)

    def _input_optional(self, name: str) -> bool:
        spec = self.sig.in_map.get(name)
        return True if spec is None else spec.optional

    def _paths(self) -> tuple[QPainterPath, QPainterPath, QPainterPath]:
        """The title bar's outline, the eye and the bypass sign, made once per node width."""
        if self._path_cache is None or self._path_cache[0] != self.width:
            title = QPainterPath()
            title.setFillRule(Qt.WindingFill)
            title.addRoundedRect(QRectF(0, 0, self.width, TITLE_H), RADIUS, RADIUS)
            title.addRect(QRectF(0, TITLE_H - RADIUS, self.width, RADIUS))
            r = self.eye_rect()
            c = r.center()
            eye = QPainterPath()
            eye.moveTo(r.left() + 1, c.y())
            eye.quadTo(c.x(), r.top() - 1, r.right() - 1, c.y())
            eye.quadTo(c.x(), r.bottom() + 1, r.left() + 1, c.y())
            r = self.bypass_rect()
            y = r.center().y()
            jump = QPainterPath(QPointF(r.left(), y + 2))
            jump.cubicTo(QPointF(r.left() + 3, r.top() - 2), QPointF(r.right() - 3, r.top() - 2),
                         QPointF(r.right(), y + 2))
            self._path_cache = (self.width, title.simplified(), eye, jump)
        return self._path_cache[1:]

    def _paint_eye(self, painter: QPainter) -> None:
        r = self.eye_rect()
        on = self.preview
        painter.setPen(QPen(QColor(255, 255, 255, 235 if on else 110), 1.5))
        painter.setBrush(Qt.NoBrush)
        c = r.center()
        painter.drawPath(self._paths()[1])
        if on:
            painter.setBrush(QColor(255, 255, 255, 235))
            painter.drawEllipse(c, 2.6, 2.6)
        else:
            painter.drawLine(QPointF(r.left() + 2, r.bottom() - 1), QPointF(r.right() - 2, r.top() + 1))

    def _paint_bypass(self, painter: QPainter) -> None:
        r = self.bypass_rect()
        on = self.bypass
        painter.setPen(QPen(QColor("#ffcc66") if on else QColor(255, 255, 255, 110), 1.5))
        painter.setBrush(Qt.NoBrush)
        y = r.center().y()
        # a wire jumping over a box: the bypass sign
        painter.drawRect(QRectF(r.left() + 4, y - 1, r.width() - 8, 7))
        painter.drawPath(self._paths()[2])

    # -- interaction -------------------------------------------------------------
    def mousePressEvent(self, event):  # noqa: N802
        if event.button() == Qt.LeftButton:
            if self.eye_rect().adjusted(-2, -2, 2, 2).contains(event.pos()):
                self.ctrl.toggle_flag(self.node_id, "preview")
                event.accept()
                return
            if self.bypass_rect().adjusted(-2, -2, 2, 2).contains(event.pos()):
                self.ctrl.toggle_flag(self.node_id, "bypass")
                event.accept()
                return
        super().mousePressEvent(event)

    def mouseDoubleClickEvent(self, event):  # noqa: N802
        if event.button() == Qt.LeftButton and self.title_rect().contains(event.pos()):
            self.ctrl.request_rename(self.node_id)  # Grasshopper: the name is edited where it shows
            event.accept()
            return
        super().mouseDoubleClickEvent(event)

    def itemChange(self, change, value):  # noqa: N802
        if change == QGraphicsItem.ItemPositionHasChanged:
            self.ctrl.node_item_moved(self)
        elif change == QGraphicsItem.ItemSelectedHasChanged:
            self.setZValue(2 if self.isSelected() else 1)
        return super().itemChange(change, value)
