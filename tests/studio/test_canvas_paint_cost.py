"""The canvas paints its ports without Python (Qt's own ellipse items, restyled when a port's state
changes), and what it paints still follows the port's state."""
from __future__ import annotations

import pytest
from PySide6.QtCore import QPointF
from PySide6.QtGui import QColor, QImage, QPainter
from PySide6.QtWidgets import QGraphicsEllipseItem

from gui.qt_node_item import QtPortItem

pytestmark = pytest.mark.gui


def _pixel(w, port) -> QColor:
    """The colour the canvas paints at the centre of ``port``."""
    view = w.editor
    img = QImage(view.viewport().size(), QImage.Format_ARGB32)
    painter = QPainter(img)
    view.render(painter)
    painter.end()
    p = view.mapFromScene(port.scenePos())
    return img.pixelColor(p.x(), p.y())


def test_ports_have_no_python_paint_and_show_their_state(make_window):
    w = make_window()
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (300, 0))
    w.editor.frame_all()
    port = s.node_items[b].ports["x"]
    # Qt draws it: no paint, boundingRect or shape of its own for the canvas to call back into
    for name in ("paint", "boundingRect", "shape"):
        assert name not in vars(QtPortItem), name
    assert isinstance(port, QGraphicsEllipseItem)
    assert s.port_at(port.scenePos()) is port
    assert s.node_items[b].port_at(port.scenePos() + QPointF(8, 0)) is port   # a few pixels off still hit it
    # an unlinked input shows a dark hole; linked, its dot is filled
    hole = _pixel(w, port)
    assert hole.lightness() < 40
    assert s.link(f"{a}.value", f"{b}.x")
    assert port.linked
    filled = _pixel(w, port)
    assert filled.name() != hole.name() and filled.lightness() > hole.lightness() + 20
    # a refused wire's hint draws the dot larger, in red
    port.set_hint("refused")
    assert port.pen().color().name() == "#ff4d4d" and port.rect().width() > 2 * 5.5
    port.set_hint(None)
    assert port.rect().width() == pytest.approx(11.0)
    assert s.unlink(f"{b}.x")
    assert not port.linked and _pixel(w, port).name() == hole.name()
