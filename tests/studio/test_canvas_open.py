"""Opening a graph: the node boxes and wires come onto the canvas over the next event-loop turns (those in
view first), their inline editors after them (a few milliseconds of each), showing the graph's values;
asked for, they are built on the spot."""
from __future__ import annotations

from pathlib import Path

import pytest

import gui.qt_node_editor as qt_node_editor
from graph_engine import fileformat

pytestmark = pytest.mark.gui

THOMSEN = Path(__file__).resolve().parents[2] / "examples" / "thomsen.json"


def _open(w, edit=None):
    g = fileformat.load(THOMSEN, registry=w.registry)
    if edit:
        edit(g)
    w.schedule_evaluation = lambda *a, **k: None   # the canvas alone
    w._set_document(g, None, example="thomsen.json")
    return g


def test_the_boxes_come_at_once_and_their_editors_over_the_next_turns(make_window, qtbot):
    w = make_window()
    g = _open(w)
    s = w.scene
    assert set(s.node_items) == set(g.node_ids())
    normals = s.node_items["normals"]
    assert normals.editors_pending and not normals._editors   # nothing built while opening
    assert normals.height > 100 and "alpha" in normals.ports  # ... but the box has its full size and ports
    assert normals._unbuilt_values()["alpha"] == "0.6"        # its row paints the value meanwhile
    qtbot.waitUntil(lambda: not any(it.editors_pending for it in s.node_items.values()), timeout=5000)
    assert not s._editor_timer.isActive()
    for node_id, item in s.node_items.items():
        params = g.node(node_id).params
        for name, editor in item._editors.items():
            assert editor.value() == params.get(name, editor.value()), (node_id, name)
            proxy = item._proxy_widgets[name]
            assert proxy.parentItem() is item and proxy.isVisible() == (name not in item._linked_from)
    assert normals._unbuilt_values() == {}
    assert s.node_items["normals"]._editors["alpha"].value() == 0.6


def test_a_slice_builds_some_editors_and_yields(make_window, monkeypatch):
    w = make_window()
    _open(w)
    s = w.scene
    s.flush()                                     # every box on the canvas: its editors wait their turn
    total = sum(len(it._unbuilt) for it in s.node_items.values())
    monkeypatch.setattr(qt_node_editor, "EDITOR_SLICE_S", 0.0)
    s._build_some_editors()                       # a spent budget still builds one: progress every turn
    left = sum(len(it._unbuilt) for it in s.node_items.values())
    assert total > 10 and left == total - 1 and s._editor_timer.isActive()


def test_editors_asked_for_are_built_with_the_graphs_current_values(make_window):
    w = make_window()
    g = _open(w)
    s = w.scene
    g.set_param("normals", "alpha", 0.45)         # changed before its editor exists
    assert s.node_items["normals"].editors["alpha"].value() == 0.45   # built on demand, with the new value
    assert not s.node_items["normals"].editors_pending
    assert s.node_items["surface"].editors_pending                    # the others still wait their turn
    s.build_all_editors()
    assert not any(it.editors_pending for it in s.node_items.values()) and not s._editor_timer.isActive()


def test_a_node_removed_before_its_editors_are_built_is_skipped(make_window, qtbot):
    w = make_window()
    g = _open(w)
    s = w.scene
    gone = s.node_items["smooth"]
    g.remove_node("smooth")
    qtbot.waitUntil(lambda: not s.pending and not s._editor_timer.isActive(), timeout=5000)
    assert "smooth" not in s.node_items and gone._editors == {}   # nothing built for a box that is gone
    assert not any(it.editors_pending for it in s.node_items.values())


def test_the_boxes_and_wires_come_onto_the_canvas_over_turns_those_in_view_first(make_window, qtbot, monkeypatch):
    monkeypatch.setattr(qt_node_editor, "OPEN_SLICE_S", 0.0)   # one box a turn
    w = make_window()
    g = _open(w)
    s = w.scene
    assert s.pending and set(s.node_items) == set(g.node_ids())   # every box made, with its size ...
    assert not [it for it in s.items() if isinstance(it, qt_node_editor.QtNodeItem)]   # ... none painted yet
    view = w.editor.mapToScene(w.editor.viewport().rect()).boundingRect()
    in_view = {n for n, it in s.node_items.items() if it.sceneBoundingRect().intersects(view)}
    assert in_view and in_view != set(g.node_ids())           # (the example is larger than the view)
    order = []
    while s.pending:
        shown = {n for n, it in s.node_items.items() if it.scene() is s}
        order.extend(sorted(shown - set(order)))
        s._show_some()
        assert len({n for n, it in s.node_items.items() if it.scene() is s}) == len(shown) + 1
        for wire in s.wires.values():   # a wire is on the canvas once both its boxes are, never before
            both = wire.src_port.node_item.scene() is s and wire.dst_port.node_item.scene() is s
            assert (wire.scene() is s) == both
    order.extend(sorted({n for n, it in s.node_items.items() if it.scene() is s} - set(order)))
    assert set(order[:len(in_view)]) == in_view                 # the boxes in view came first
    assert not s._show_timer.isActive()
    assert all(wire.scene() is s for wire in s.wires.values()) and len(s.wires) == len(list(g.links()))
    assert all(it.scene() is s for it in list(s.group_items.values()) + list(s.note_items.values()))


def test_waiting_for_the_evaluation_includes_the_canvas_and_flush_completes_it(make_window):
    w = make_window()
    _open(w)
    assert w.scene.pending
    w.scene.flush()
    assert not w.scene.pending and not w.scene._show_timer.isActive()
    assert all(it.scene() is w.scene for it in w.scene.node_items.values())
    g2 = fileformat.load(THOMSEN, registry=w.registry)
    w._set_document(g2, None, example="thomsen.json")       # with its evaluation this time
    assert w.scene.pending
    assert w.wait_for_evaluation(60) and not w.scene.pending
    assert all(wire.scene() is w.scene for wire in w.scene.wires.values())


def test_a_node_removed_or_linked_while_the_canvas_fills_is_followed(make_window):
    w = make_window()
    g = _open(w)
    s = w.scene
    assert s.pending
    gone = s.node_items["smooth"]
    g.remove_node("smooth")                                   # before its box was shown
    s.flush()
    assert gone.scene() is None and "smooth" not in s.node_items
    assert not any("smooth" in dst or wire.src.startswith("smooth.") for dst, wire in s.wires.items())
    assert all(wire.scene() is s for wire in s.wires.values())
