"""The inspector dock: the selected node's doc, state, ports and every param with its doc,
unit and range, and a reset-to-default button per param.

Edits go through the same path as the canvas editors (``QtNodeScene.edit_param``:
an engine command on the undo stack); the inspector follows the graph's
``param_changed`` and link events.
"""
from __future__ import annotations

import html

import numpy as np
from PySide6.QtCore import QEvent, Qt
from PySide6.QtWidgets import (
    QFormLayout,
    QFrame,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QScrollArea,
    QStyle,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from . import theme
from .qt_param_widgets import format_value, make_param_widget, offered_params, plain_doc, range_text, slider_range

__all__ = ["QtInspector", "describe_value"]


def describe_value(value) -> str:
    """A one-line summary of an output value (for the inspector).

    >>> describe_value(2.5)
    '2.5'
    >>> describe_value(np.zeros((3, 4, 3)))
    'array (3, 4, 3)'
    """
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, float, np.floating, np.integer)):
        return f"{float(value):.6g}"
    if isinstance(value, np.ndarray):
        return f"array {tuple(value.shape)}"
    if isinstance(value, str):
        return value if len(value) < 60 else value[:57] + "..."
    shape = getattr(value, "shape", None)  # a net knows its shape without making its points (u_i + v_j)
    if isinstance(shape, tuple) and len(shape) == 2 and all(isinstance(k, (int, np.integer)) for k in shape):
        return f"{type(value).__name__} {shape[0]}×{shape[1]}"
    pts = getattr(value, "points", None)
    if isinstance(pts, np.ndarray):
        return f"{type(value).__name__} {pts.shape[0]}×{pts.shape[1]}" if pts.ndim == 3 else f"{type(value).__name__}"
    verts = getattr(value, "vertices", None)
    if isinstance(verts, np.ndarray):
        tris = getattr(value, "triangles", None)
        nt = len(tris) if tris is not None else 0
        return f"{type(value).__name__} {len(verts)} vertices, {nt} triangles"
    segs = getattr(value, "segments", None)
    if isinstance(segs, np.ndarray):
        return f"{type(value).__name__} {len(segs)} segments"
    if isinstance(value, (list, tuple)):
        return f"{type(value).__name__} of {len(value)}"
    return type(value).__name__


#: the inspector's least width (px): room for a name, a slider, its entry and the reset button
MIN_WIDTH = 280


class QtInspector(QScrollArea):
    """Shows one node (``show_node``) of a :class:`~gui.qt_node_editor.QtNodeScene`'s graph."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setWidgetResizable(True)
        self.setFrameShape(QFrame.NoFrame)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setMinimumWidth(MIN_WIDTH)  # narrower and a number row's slider is squeezed to nothing
        self.scene = None
        self.node_id: str | None = None
        self.editors: dict[str, object] = {}
        self.reset_buttons: dict[str, QToolButton] = {}
        self._value_labels: dict[str, QLabel] = {}
        self._state_label: QLabel | None = None
        self._time_label: QLabel | None = None
        self._messages_label: QLabel | None = None
        self._offs = []
        self._empty()

    # -- wiring ------------------------------------------------------------------------------------
    def set_scene(self, scene) -> None:
        for off in self._offs:
            off()
        self.scene = scene
        g = scene.graph
        self._offs = [
            g.events.connect("param_changed", self._on_param_changed),
            g.events.connect("link_added", self._on_link_changed),
            g.events.connect("link_removed", self._on_link_changed),
            g.events.connect("node_removed", self._on_node_removed),
            g.events.connect("signature_changed", self._on_node_changed),
        ]
        self.show_node(None)

    def _on_param_changed(self, node_id, name, value) -> None:
        if node_id == self.node_id and name in self.editors:
            self.editors[name].set_value(value)
            self._update_reset(name)
            if name in ("min", "max", "step"):
                self._update_slider_range()

    def _on_link_changed(self, src, dst) -> None:
        if self.node_id is not None and dst.split(".")[0] == self.node_id:
            self.show_node(self.node_id)

    def _on_node_removed(self, node_id) -> None:
        if node_id == self.node_id:
            self.show_node(None)

    def _on_node_changed(self, node_id) -> None:
        if node_id == self.node_id:
            self.show_node(node_id)

    # -- content -------------------------------------------------------------------------------------
    def _empty(self) -> None:
        w = QLabel("Select a node to see its parameters.")
        w.setAlignment(Qt.AlignCenter)
        w.setObjectName("ParamDoc")
        self.setWidget(w)
        self.editors = {}
        self.reset_buttons = {}
        self._value_labels = {}
        self._state_label = None
        self._time_label = None
        self._messages_label = None
        self._note_label = None

    def show_node(self, node_id: str | None) -> None:
        """Show ``node_id`` (None: nothing)."""
        self.node_id = node_id
        if node_id is None or self.scene is None or node_id not in self.scene.graph:
            self.node_id = None
            self._empty()
            return
        g = self.scene.graph
        inst = g.node(node_id)
        cls = inst.type
        sig = g.signature(node_id)
        root = QWidget()
        col = QVBoxLayout(root)
        col.setContentsMargins(10, 8, 10, 8)
        col.setSpacing(6)
        heading = html.escape(inst.nickname or cls.title)
        title = QLabel(f"{heading}  <span style='color:{theme.TEXT_DIM}; font-size:9pt'>"
                       f"{node_id} · {cls.type_id} v{cls.version}</span>")
        title.setObjectName("InspectorTitle")
        title.setTextFormat(Qt.RichText)
        title.setWordWrap(True)
        col.addWidget(title)
        row = QHBoxLayout()
        row.addWidget(QLabel("name"))
        self.name_edit = QLineEdit(inst.nickname)
        self.name_edit.setPlaceholderText(f"{cls.title} (a nickname shown on the node, in legends and messages)")
        self.name_edit.setToolTip("The node's nickname (F2 or a double-click on its title renames it too)")
        self.name_edit.editingFinished.connect(self._on_name_edited)
        row.addWidget(self.name_edit, 1)
        col.addLayout(row)
        if inst.placeholder_for is not None:
            missing = QLabel(f"<span style='color:{theme.STATE_COLORS['missing']}'><b>not installed</b>: the node "
                             f"type {html.escape(inst.placeholder_for)} v{cls.version} is not in this installation. "
                             "The node keeps its params and links and is saved back unchanged.</span>")
            missing.setTextFormat(Qt.RichText)
            missing.setWordWrap(True)
            col.addWidget(missing)
            if inst.params:
                col.addWidget(_section("Stored parameters"))
                stored = QLabel("<br>".join(f"<b>{html.escape(str(k))}</b> = {html.escape(_short(v))}"
                                            for k, v in inst.params.items()))
                stored.setTextFormat(Qt.RichText)
                stored.setWordWrap(True)
                stored.setTextInteractionFlags(Qt.TextSelectableByMouse)
                col.addWidget(stored)
        doc = cls.doc()
        if doc:
            d = QLabel(html.escape(plain_doc(doc)))
            d.setTextFormat(Qt.RichText)
            d.setWordWrap(True)
            d.setObjectName("ParamDoc")
            d.setMinimumWidth(10)
            col.addWidget(d)
        # the state: its status, then its time in a label of a fixed size (a new time, every evaluation,
        # lays nothing out again: a word-wrapped label's new text re-lays the whole dock and the window's
        # docks out), then its messages
        state_row = QHBoxLayout()
        state_row.setSpacing(0)
        self._state_label = QLabel()
        self._state_label.setTextFormat(Qt.RichText)
        state_row.addWidget(self._state_label)
        self._time_label = QLabel()
        self._time_label.setTextFormat(Qt.PlainText)
        self._time_label.ensurePolished()
        fm = self._time_label.fontMetrics()
        self._time_label.setFixedSize(fm.horizontalAdvance(" · 0000000.0 ms") + 4, fm.height() + 2)
        state_row.addWidget(self._time_label)
        state_row.addStretch(1)
        col.addLayout(state_row)
        self._messages_label = QLabel()
        self._messages_label.setWordWrap(True)
        self._messages_label.setTextFormat(Qt.RichText)
        self._messages_label.setVisible(False)
        col.addWidget(self._messages_label)
        self._note_label = QLabel()
        self._note_label.setWordWrap(True)
        self._note_label.setStyleSheet(f"color: {theme.PREVIEW_NOTE};")
        self._note_label.setVisible(False)
        col.addWidget(self._note_label)
        item = self.scene.node_items.get(node_id) if hasattr(self.scene, "node_items") else None
        self.set_preview_note(getattr(item, "preview_note", None))
        self.editors = {}
        self.reset_buttons = {}
        shown = offered_params(g, node_id, sig.params)
        if shown:
            col.addWidget(_section("Parameters"))
            grid = QGridLayout()
            grid.setHorizontalSpacing(6)
            grid.setVerticalSpacing(2)
            row = 0
            for p in shown:
                name = QLabel(f"<b>{html.escape(p.name)}</b>" + (f" <span style='color:{theme.TEXT_DIM}'>[{html.escape(p.unit)}]</span>" if p.unit else ""))
                name.setTextFormat(Qt.RichText)
                name.setWordWrap(True)
                name.setMaximumWidth(110)
                grid.addWidget(name, row, 0, Qt.AlignLeft | Qt.AlignVCenter)
                lk = g.link_to(f"{node_id}.{p.name}")
                editor = make_param_widget(p, inst.params.get(p.name, p.default), compact=False)
                editor.edited.connect(lambda value, key, n=p.name: self._edit(n, value, key))
                editor.refused.connect(self._on_refused)
                editor.setEnabled(lk is None)
                editor.setMinimumWidth(60)
                self.editors[p.name] = editor
                grid.addWidget(editor, row, 1)
                reset = QToolButton()
                reset.setIcon(self.style().standardIcon(QStyle.SP_BrowserReload))
                reset.setToolTip(f"reset {p.name} to its default ({format_value(p, p.default)})")
                reset.setAutoRaise(True)
                reset.clicked.connect(lambda _=False, n=p.name: self.reset_param(n))
                self.reset_buttons[p.name] = reset
                grid.addWidget(reset, row, 2)
                row += 1
                bits = [html.escape(plain_doc(p.doc))] if p.doc else []
                rng = range_text(p)
                if rng:
                    bits.append(html.escape(rng))
                bits.append(f"default {html.escape(format_value(p, p.default))}")
                if lk is not None:
                    bits.append(f"<span style='color:{theme.ACCENT}'>linked from {html.escape(lk.src)}</span>")
                info = QLabel(" · ".join(bits))
                info.setTextFormat(Qt.RichText)
                info.setWordWrap(True)
                info.setObjectName("ParamDoc")
                grid.addWidget(info, row, 0, 1, 3)
                row += 1
                self._update_reset(p.name)
            grid.setColumnStretch(1, 1)
            col.addLayout(grid)
            self._update_slider_range()
        if sig.inputs:
            col.addWidget(_section("Inputs"))
            form = QFormLayout()
            form.setRowWrapPolicy(QFormLayout.WrapLongRows)
            for i in sig.inputs:
                lk = g.link_to(f"{node_id}.{i.name}")
                where = f"← {lk.src}" if lk else ("optional" if i.optional else "<span style='color:#ff9800'>not connected</span>")
                lab = QLabel(f"<span style='color:{i.type.color}'>●</span> {html.escape(i.type.name)} · {where}"
                             + (f"<br><span style='color:{theme.TEXT_DIM}'>{html.escape(i.doc)}</span>" if i.doc else ""))
                lab.setTextFormat(Qt.RichText)
                lab.setWordWrap(True)
                form.addRow(f"{i.name}", lab)
            col.addLayout(form)
        self._value_labels = {}
        if sig.outputs:
            col.addWidget(_section("Outputs"))
            form = QFormLayout()
            form.setRowWrapPolicy(QFormLayout.WrapLongRows)
            for o in sig.outputs:
                lab = QLabel()
                lab.setTextFormat(Qt.RichText)
                lab.setWordWrap(True)
                self._value_labels[o.name] = (lab, o)
                form.addRow(o.name, lab)
            col.addLayout(form)
        col.addStretch(1)
        self.setWidget(root)
        self.refresh_state()

    def _on_name_edited(self) -> None:
        if self.scene is not None and self.node_id is not None and self.node_id in self.scene.graph:
            text = self.name_edit.text()
            if text.strip() != self.scene.graph.node(self.node_id).nickname:
                if not self.scene.set_nickname(self.node_id, text):
                    self.name_edit.setText(self.scene.graph.node(self.node_id).nickname)

    def set_preview_note(self, note: str | None) -> None:
        """How the node's preview differs from its values (decimated to the budget, hidden)."""
        label = getattr(self, "_note_label", None)
        if label is None or self.node_id is None:
            return
        label.setText(f"preview: {note}" if note else "")
        label.setVisible(bool(note))

    def refresh_state(self, values: dict | None = None) -> None:
        """Update the state line and output summaries (``values``: the node's outputs, if known)."""
        if self.node_id is None or self._state_label is None:
            return
        st = self.scene.states.get(self.node_id) if self.scene is not None else None
        if st is None:
            self._state_label.setText(f"<span style='color:{theme.TEXT_DIM}'>not evaluated yet</span>")
            self._time_label.setText("")
            msgs = ""
        else:
            item = self.scene.node_items.get(self.node_id)
            status = item.shown_status() if item is not None and item.state is st else st.status
            color = theme.STATE_COLORS.get(status, theme.TEXT)
            self._state_label.setText(f"<span style='color:{color}'><b>{status}</b></span>")
            self._time_label.setText(" · " + ("cached" if st.cached else f"{st.time * 1000:.1f} ms"))
            msgs = "<br>".join(html.escape(m) for m in st.messages)
        set_steady_text(self._messages_label, msgs)
        if self._messages_label.isHidden() == bool(msgs):
            self._messages_label.setVisible(bool(msgs))
        for name, (lab, o) in self._value_labels.items():
            v = None if values is None else values.get(name)
            text = describe_value(v) if v is not None else "—"
            set_steady_text(lab, f"<span style='color:{o.type.color}'>●</span> {html.escape(o.type.name)} · "
                                 f"{html.escape(text)}")

    def resizeEvent(self, event):  # noqa: N802 - Qt API
        """Another width: the labels held at their size (:func:`set_steady_text`) follow the layout again."""
        if event.size().width() != event.oldSize().width():
            self._release_held()
        super().resizeEvent(event)

    def viewportEvent(self, event):  # noqa: N802 - Qt API
        # (the view narrows without the dock when its vertical scroll bar comes)
        if event.type() == QEvent.Type.Resize and event.size().width() != event.oldSize().width():
            self._release_held()
        return super().viewportEvent(event)

    def _release_held(self) -> None:
        for lab in self.findChildren(QLabel):
            if lab.property(_HELD):
                release_steady(lab)

    # -- edits ---------------------------------------------------------------------------------------------
    def _edit(self, name: str, value, key) -> None:
        if self.scene is not None and self.node_id is not None:
            ok = self.scene.edit_param(self.node_id, name, value, key)
            if not ok:  # the engine refused it: the stored value stays, and the field says why
                editor = self.editors[name]
                editor.set_value(self.scene.graph.node(self.node_id).params[name])
                editor.show_refusal(self.scene.last_error or f"param {name!r}: refused")

    def _on_refused(self, reason: str) -> None:
        if self.scene is not None:
            self.scene.status.emit(reason, 6000)

    def reset_param(self, name: str) -> None:
        """Set ``name`` back to its default (one undo step)."""
        if self.scene is None or self.node_id is None:
            return
        p = self.scene.graph.param_spec(self.node_id, name)
        self.scene.edit_param(self.node_id, name, p.default, None)

    def _update_slider_range(self) -> None:
        if self.scene is None or self.node_id is None:
            return
        g = self.scene.graph
        rng = slider_range(g.params_of(self.node_id), g.node(self.node_id).params)
        editor = self.editors.get("value")
        if rng is not None and hasattr(editor, "set_range"):
            editor.set_range(*rng)

    def _update_reset(self, name: str) -> None:
        btn = self.reset_buttons.get(name)
        if btn is None or self.scene is None or self.node_id is None:
            return
        g = self.scene.graph
        p = g.param_spec(self.node_id, name)
        btn.setEnabled(g.node(self.node_id).params.get(name) != p.default)


#: a label's property: held at its size by set_steady_text
_HELD = "hyparflow_steady"
_scratch: list[QLabel] = []


def _fits(label: QLabel, text: str) -> bool:
    """Whether ``text`` needs ``label``'s size as it is (a word-wrapped label: its height at its width; another:
    no more than its size), measured on a hidden label of the same kind."""
    if not _scratch:
        _scratch.append(QLabel())
    probe = _scratch[0]
    if probe.styleSheet() != label.styleSheet():
        probe.setStyleSheet(label.styleSheet())
    probe.setFont(label.font())
    probe.setTextFormat(label.textFormat())
    probe.setWordWrap(label.wordWrap())
    probe.setContentsMargins(label.contentsMargins())
    probe.setText(text)
    if label.wordWrap():
        return probe.heightForWidth(label.width()) == label.height()
    hint = probe.sizeHint()
    return hint.width() <= label.width() and hint.height() <= label.height()


def set_steady_text(label: QLabel, text: str) -> None:
    """Set a label's text; a new text that fits the label's size as it is lays nothing out again.

    A label's new text asks its layout, and the layouts above it up to the main window's docks,
    to lay out again (a word-wrapped label: every label of the dock measured again, 2-5 ms), even
    when it needs the same size: what every evaluation of a slider or a drag does to an output's
    value. A label whose text keeps its size is held at that size (min = max: Qt then lays nothing
    out for it); one that needs another size is released first, and the inspector releases them
    all when its width changes.
    """
    if label.text() == text:
        return
    if label.isVisible() and label.width() > 0 and label.height() > 0:
        same = _fits(label, text)
        if same and not label.property(_HELD):
            label.setFixedSize(label.size())   # (once: this lays out, the next texts do not)
            label.setProperty(_HELD, True)
        elif not same and label.property(_HELD):
            release_steady(label)
    label.setText(text)


def release_steady(label: QLabel) -> None:
    """Let a label held by :func:`set_steady_text` follow its layout again."""
    label.setProperty(_HELD, False)
    label.setMinimumSize(0, 0)
    label.setMaximumSize(16777215, 16777215)


def _short(value, limit: int = 120) -> str:
    import json

    try:
        text = json.dumps(value, ensure_ascii=False)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _section(text: str) -> QLabel:
    lab = QLabel(text.upper())
    lab.setStyleSheet(f"color: {theme.TEXT_DIM}; font-size: 8pt; font-weight: 600; letter-spacing: 1px;"
                      " padding-top: 6px; border-bottom: 1px solid #33373d;")
    return lab
