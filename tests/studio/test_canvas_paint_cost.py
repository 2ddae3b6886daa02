"""The canvas paints its ports without Python (Qt's own ellipse items, restyled when a port's state
changes), and what it paints still follows the port's state."""
from __future__ import annotations

import dataclasses

import pytest
from PySide6.QtCore import QPointF, QRectF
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


def _painted(item, exposed, clip):
    """``item`` painted into an image with ``exposed`` as its exposed rect, clipped to ``clip`` (item coordinates)."""
    from PySide6.QtWidgets import QStyleOptionGraphicsItem

    img = QImage(int(item.width) + 20, int(item.height) + 20, QImage.Format_ARGB32_Premultiplied)
    img.fill(0)
    painter = QPainter(img)
    painter.translate(10, 10)
    painter.setClipRect(clip)
    option = QStyleOptionGraphicsItem()
    option.exposedRect = exposed
    item.paint(painter, option, None)
    painter.end()
    return img


def _thomsen(w):
    s = w.scene
    node = s.add_node("net.thomsen", (0, 0))
    assert w.wait_for_evaluation()
    item = s.node_items[node]
    item.build_editors()
    w.editor.frame_all()
    return node, item


def test_a_new_time_repaints_the_footer_alone_and_runs_none_of_the_rows(make_window, monkeypatch, qtbot):
    """What a short evaluation repaints on a node whose state reads the same but for its time: the footer,
    painted without the title bar's and the rows' Python (every row is an elided text, a pen, a draw)."""
    import gui.qt_node_item as qni

    painted = []
    paint = qni.QtNodeItem.paint       # (patched before the item is made: PySide looks its override up then)
    monkeypatch.setattr(qni.QtNodeItem, "paint", lambda self, p, o, wd=None: (
        painted.append(QRectF(o.exposedRect)), paint(self, p, o, wd))[1])
    w = make_window()
    node, item = _thomsen(w)
    assert len(item._rows) >= 5
    elided = []
    real = qni._elided
    monkeypatch.setattr(qni, "_elided", lambda *a: (elided.append(a[0]), real(*a))[1])
    full = item.boundingRect()
    _painted(item, full, full)
    assert len(elided) > len(item._rows)               # a whole paint: the title and every row
    elided.clear()
    footer = item.footer_rect()
    _painted(item, footer, footer)
    assert elided == []                                # the footer alone: no row, no title
    # on the canvas: the state of the next evaluation (another time, the same status) repaints the footer
    qtbot.wait(50)
    painted.clear()
    elided.clear()
    state = item.state
    before = item._footer_text(item.shown_status())
    item.set_state(dataclasses.replace(state, time=state.time + 0.0123, cached=False))
    assert item._footer_text(item.shown_status()) != before
    qtbot.waitUntil(lambda: bool(painted), timeout=2000)
    assert all(r.top() > item.height - qni.FOOTER_H - 8 for r in painted), painted
    assert len(elided) <= 2                            # (the last row's pixel next to the footer, at most)


@pytest.mark.parametrize("status", ["ok", "stale", "error"])
def test_what_a_partial_paint_draws_is_what_the_whole_paint_draws_there(make_window, status):
    w = make_window()
    node, item = _thomsen(w)
    if status == "stale":
        w.scene.mark_stale([node])
    elif status == "error":
        state = item.state
        item.set_state(dataclasses.replace(state, status="error", messages=["param 'alpha': boom"]))
    item.setSelected(True)
    full = item.boundingRect()
    bands = [item.footer_rect().adjusted(-2, -2, 2, 2),                    # a new time (with the view's margin)
             QRectF(full.left(), 0, full.width(), 20),                     # the title bar
             QRectF(full.left(), item._rows[2][2] - 4, full.width(), 9)]   # through a row
    for band in bands:
        whole = _painted(item, full, band)
        part = _painted(item, band, band)
        assert whole == part, (status, band)
