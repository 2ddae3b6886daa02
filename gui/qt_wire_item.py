"""Wires on the node canvas: cubic bezier curves coloured by the port type they carry."""
from __future__ import annotations

from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QPainterPath, QPainterPathStroker, QPen
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPathItem

__all__ = ["QtWireItem", "wire_path"]

REFUSED = "#ff4d4d"


def wire_path(p1: QPointF, p2: QPointF) -> QPainterPath:
    """A horizontal-tangent cubic from an output at ``p1`` to an input at ``p2``."""
    dx = max(40.0, abs(p2.x() - p1.x()) * 0.5, min(160.0, abs(p2.y() - p1.y()) * 0.35))
    path = QPainterPath(p1)
    path.cubicTo(QPointF(p1.x() + dx, p1.y()), QPointF(p2.x() - dx, p2.y()), p2)
    return path


class QtWireItem(QGraphicsPathItem):
    """A link between an output port and an input port (or a wire being drawn).

    Parameters
    ----------
    src_port, dst_port : QtPortItem or None
        None for the free end of a wire being dragged (see :meth:`set_free_end`).
    """

    def __init__(self, src_port=None, dst_port=None, *, color: str = "#9aa0a6", temporary: bool = False):
        super().__init__()
        self.src_port = src_port
        self.dst_port = dst_port
        self.temporary = temporary
        self._free = QPointF()
        self._color = QColor(color)
        self._refused = False
        self._hover = False
        self.setZValue(-1 if not temporary else 10)
        self.setAcceptHoverEvents(not temporary)
        if not temporary:
            self.setFlag(QGraphicsItem.ItemIsSelectable, True)
        self._apply_pen()
        self.update_path()

    # -- the link it stands for
    @property
    def src(self) -> str | None:
        return self.src_port.address if self.src_port is not None else None

    @property
    def dst(self) -> str | None:
        return self.dst_port.address if self.dst_port is not None else None

    def set_color(self, color: str) -> None:
        self._color = QColor(color)
        self._apply_pen()

    def set_refused(self, refused: bool) -> None:
        """Draw the wire red (a link the engine refuses)."""
        self._refused = refused
        self._apply_pen()

    @property
    def refused(self) -> bool:
        return self._refused

    def _apply_pen(self) -> None:
        color = QColor(REFUSED) if self._refused else QColor(self._color)
        width = 2.4
        if self.isSelected():
            color = color.lighter(150)
            width = 3.6
        elif self._hover:
            width = 3.2
        pen = QPen(color, width, Qt.DashLine if self.temporary and not self._refused else Qt.SolidLine)
        pen.setCapStyle(Qt.RoundCap)
        self.setPen(pen)

    def set_free_end(self, pos: QPointF) -> None:
        self._free = QPointF(pos)
        self.update_path()

    def endpoints(self) -> tuple[QPointF, QPointF]:
        p1 = self.src_port.anchor() if self.src_port is not None else self._free
        p2 = self.dst_port.anchor() if self.dst_port is not None else self._free
        return p1, p2

    def update_path(self) -> None:
        p1, p2 = self.endpoints()
        self.setPath(wire_path(p1, p2))

    def shape(self) -> QPainterPath:
        stroker = QPainterPathStroker()
        stroker.setWidth(10)
        return stroker.createStroke(self.path())

    def itemChange(self, change, value):  # noqa: N802
        if change == QGraphicsItem.ItemSelectedHasChanged:
            self._apply_pen()
        return super().itemChange(change, value)

    def hoverEnterEvent(self, event):  # noqa: N802
        self._hover = True
        self._apply_pen()
        super().hoverEnterEvent(event)

    def hoverLeaveEvent(self, event):  # noqa: N802
        self._hover = False
        self._apply_pen()
        super().hoverLeaveEvent(event)
