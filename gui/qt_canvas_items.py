"""Groups and notes on the canvas: coloured frames around nodes, moved as one, and text boxes.

Both are views of the graph's editor objects (:class:`graph_engine.layout.Group`,
:class:`graph_engine.layout.Note`): the scene keeps one item per object and
updates it from the graph's ``group_*`` / ``note_*`` events; the mouse turns
into engine commands (one undo step per drag) through the scene, never into
direct changes.

* A group's frame is the bounding box of its nodes plus a margin, with a title
  bar above. Dragging the title bar moves every node of the group.
* A note is a box of wrapped text. Dragging moves it, the corner handle
  resizes it, a double-click edits its text.
"""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFontMetricsF, QPainter, QPen, QTextOption
from PySide6.QtWidgets import QGraphicsItem, QGraphicsObject

from . import theme

__all__ = ["QtGroupItem", "QtNoteItem", "GROUP_COLORS", "GROUP_MARGIN", "GROUP_TITLE_H"]

#: the colours offered for groups (muted, distinct on the dark canvas)
GROUP_COLORS = ("#4f8fe6", "#4caf50", "#ff9800", "#b07cff", "#ef5350", "#26a69a", "#d4b94a", "#8d99ae")
GROUP_MARGIN = 18.0
GROUP_TITLE_H = 26.0
NOTE_HANDLE = 12.0


_font = theme.font


class QtGroupItem(QGraphicsObject):
    """The frame of one group (``scene.graph.group(group_id)``), behind its nodes."""

    def __init__(self, scene_ctrl, group_id: str):
        super().__init__()
        self.ctrl = scene_ctrl
        self.group_id = group_id
        self._rect = QRectF()
        self._drag: tuple[QPointF, dict] | None = None
        self.setZValue(-2)
        self.setFlags(QGraphicsItem.ItemIsSelectable)
        self.setAcceptHoverEvents(True)
        self.refresh()

    @property
    def group(self):
        return self.ctrl.graph.group(self.group_id)

    def refresh(self) -> None:
        """Follow the group's nodes (their boxes may have moved) and its title and colour."""
        items = [self.ctrl.node_items[n] for n in self.group.nodes if n in self.ctrl.node_items]
        if items:
            rect = items[0].sceneBoundingRect()
            for it in items[1:]:
                rect = rect.united(it.sceneBoundingRect())
            rect = rect.adjusted(-GROUP_MARGIN, -GROUP_MARGIN - GROUP_TITLE_H, GROUP_MARGIN, GROUP_MARGIN)
        else:  # an empty group keeps a small frame where it was
            at = self._rect.topLeft() if not self._rect.isNull() else QPointF(0, 0)
            rect = QRectF(at, at + QPointF(160, GROUP_TITLE_H + 40))
        self.prepareGeometryChange()
        self._rect = rect
        self.setToolTip(f"<b>{self.group.title or self.group_id}</b> — group of {len(items)} node"
                        f"{'s' if len(items) != 1 else ''}<br><i>drag the title bar to move them; "
                        "double-click it to rename; right-click for its colour</i>")
        self.update()

    def boundingRect(self) -> QRectF:  # noqa: N802
        return self._rect.adjusted(-2, -2, 2, 2)

    def title_rect(self) -> QRectF:
        return QRectF(self._rect.left(), self._rect.top(), self._rect.width(), GROUP_TITLE_H)

    def paint(self, painter: QPainter, option, widget=None) -> None:
        color = QColor(self.group.color)
        painter.setRenderHint(QPainter.Antialiasing)
        fill = QColor(color)
        fill.setAlpha(34)
        painter.setBrush(fill)
        border = QColor(color)
        border.setAlpha(220 if self.isSelected() else 150)
        zoom = max(option.levelOfDetailFromTransform(painter.worldTransform()), 0.05)
        painter.setPen(QPen(border, (2.4 if self.isSelected() else 1.4) / min(zoom, 1.0)))
        painter.drawRoundedRect(self._rect, 8, 8)
        bar = QColor(color)
        bar.setAlpha(150)
        painter.setPen(Qt.NoPen)
        painter.setBrush(bar)
        painter.drawRoundedRect(self.title_rect(), 8, 8)
        size = 10.0 if zoom >= 0.5 else min(10.0 / zoom, GROUP_TITLE_H * 3)
        font = _font(size, True)
        painter.setFont(font)
        painter.setPen(QColor("#ffffff"))
        text = self.group.title or self.group_id
        rect = self.title_rect().adjusted(10, 0, -10, 0)
        if zoom < 0.5:  # zoomed out: the title may grow above the bar, where it can still be read
            rect = QRectF(rect.left(), rect.bottom() - size * 2.2, rect.width(), size * 2.2)
        painter.drawText(rect, Qt.AlignVCenter | Qt.AlignLeft,
                         QFontMetricsF(font).elidedText(text, Qt.ElideRight, rect.width()))

    def mousePressEvent(self, event):  # noqa: N802
        if event.button() == Qt.LeftButton and self.title_rect().contains(event.pos()):
            starts = {n: self.ctrl.node_items[n].pos() for n in self.group.nodes if n in self.ctrl.node_items}
            self._drag = (event.scenePos(), starts)
            if not (event.modifiers() & (Qt.ShiftModifier | Qt.ControlModifier)):
                self.ctrl.clearSelection()
            self.setSelected(True)
            event.accept()
            return
        event.ignore()  # the body lets clicks through to the canvas (rubber band) and the nodes

    def mouseMoveEvent(self, event):  # noqa: N802
        if self._drag is None:
            return super().mouseMoveEvent(event)
        origin, starts = self._drag
        d = event.scenePos() - origin
        for n, p in starts.items():
            self.ctrl.node_items[n].setPos(p + d)
        self.refresh()
        event.accept()

    def mouseReleaseEvent(self, event):  # noqa: N802
        if self._drag is None:
            return super().mouseReleaseEvent(event)
        self._drag = None
        self.ctrl.commit_item_moves()  # one undo step for the whole group
        event.accept()

    def mouseDoubleClickEvent(self, event):  # noqa: N802
        if self.title_rect().contains(event.pos()):
            self.ctrl.request_rename_group(self.group_id)
            event.accept()
            return
        event.ignore()

    def shape(self):
        from PySide6.QtGui import QPainterPath

        path = QPainterPath()
        path.addRect(self.title_rect())  # only the title bar is "the group" under the mouse
        return path


class QtNoteItem(QGraphicsObject):
    """A text box (``scene.graph.note(note_id)``) at its position and size."""

    def __init__(self, scene_ctrl, note_id: str):
        super().__init__()
        self.ctrl = scene_ctrl
        self.note_id = note_id
        self._drag: tuple[str, QPointF, QPointF, tuple] | None = None
        self.setZValue(-1)
        self.setFlags(QGraphicsItem.ItemIsSelectable)
        self.setAcceptHoverEvents(True)
        self.setToolTip("note — drag to move, the corner to resize, double-click to edit")
        self.refresh()

    @property
    def note(self):
        return self.ctrl.graph.note(self.note_id)

    def refresh(self) -> None:
        note = self.note
        self.prepareGeometryChange()
        self.setPos(QPointF(*note.pos))
        self._size = note.size
        self.update()

    def rect(self) -> QRectF:
        return QRectF(0, 0, *self._size)

    def handle_rect(self) -> QRectF:
        w, h = self._size
        return QRectF(w - NOTE_HANDLE, h - NOTE_HANDLE, NOTE_HANDLE, NOTE_HANDLE)

    def boundingRect(self) -> QRectF:  # noqa: N802
        return self.rect().adjusted(-2, -2, 2, 2)

    def paint(self, painter: QPainter, option, widget=None) -> None:
        painter.setRenderHint(QPainter.Antialiasing)
        painter.setPen(QPen(QColor(theme.ACCENT).lighter(120), 2.0) if self.isSelected()
                       else QPen(QColor("#6b6244"), 1.0))
        painter.setBrush(QColor(86, 78, 48, 215))
        painter.drawRoundedRect(self.rect(), 5, 5)
        painter.setPen(QColor("#f1e6c0"))
        painter.setFont(_font(9.0))
        opt = QTextOption()
        opt.setWrapMode(QTextOption.WrapAtWordBoundaryOrAnywhere)
        painter.drawText(self.rect().adjusted(8, 6, -8, -6), self.note.text or "(empty note)", opt)
        painter.setPen(QPen(QColor("#b8ab7a"), 1.0))
        r = self.handle_rect()
        for k in (3.0, 7.0):
            painter.drawLine(QPointF(r.right() - k, r.bottom() - 1), QPointF(r.right() - 1, r.bottom() - k))

    def mousePressEvent(self, event):  # noqa: N802
        if event.button() != Qt.LeftButton:
            return super().mousePressEvent(event)
        kind = "size" if self.handle_rect().adjusted(-3, -3, 3, 3).contains(event.pos()) else "pos"
        self._drag = (kind, event.scenePos(), self.pos(), self._size)
        if not (event.modifiers() & (Qt.ShiftModifier | Qt.ControlModifier)) and not self.isSelected():
            self.ctrl.clearSelection()
        self.setSelected(True)
        event.accept()

    def mouseMoveEvent(self, event):  # noqa: N802
        if self._drag is None:
            return super().mouseMoveEvent(event)
        kind, origin, pos0, size0 = self._drag
        d = event.scenePos() - origin
        if kind == "pos":
            self.setPos(pos0 + d)
        else:
            self.prepareGeometryChange()
            self._size = (max(60.0, size0[0] + d.x()), max(30.0, size0[1] + d.y()))
            self.update()
        event.accept()

    def mouseReleaseEvent(self, event):  # noqa: N802
        if self._drag is None:
            return super().mouseReleaseEvent(event)
        kind = self._drag[0]
        self._drag = None
        if kind == "pos":
            p = self.pos()
            self.ctrl.edit_note(self.note_id, pos=(round(p.x(), 1), round(p.y(), 1)))
        else:
            self.ctrl.edit_note(self.note_id, size=(round(self._size[0], 1), round(self._size[1], 1)))
        event.accept()

    def mouseDoubleClickEvent(self, event):  # noqa: N802
        self.ctrl.request_edit_note(self.note_id)
        event.accept()
