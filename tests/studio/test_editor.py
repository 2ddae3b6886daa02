"""The node editor, driven through its own actions: search, palette, wires, sliders, clipboard, undo."""
from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QWheelEvent
from PySide6.QtWidgets import QApplication, QLabel

from graph_engine import fileformat



pytestmark = pytest.mark.gui


def wait_eval(window, timeout=60.0):
    assert window.wait_for_evaluation(timeout), "evaluation did not finish"


def _search_add(window, qtbot, text, pos=(0.0, 0.0)):
    """Tab-search ``text`` and press Enter: the first match is placed at ``pos``."""
    before = set(window.graph.node_ids())
    popup = window.editor.open_search(QPointF(*pos))
    qtbot.keyClicks(popup.edit, text)
    qtbot.keyClick(popup.edit, Qt.Key_Return)
    new = [n for n in window.graph.node_ids() if n not in before]
    assert len(new) == 1, f"search {text!r} added {new}"
    return new[0]


def _palette_add(window, type_id):
    before = set(window.graph.node_ids())
    assert type_id in window.palette_widget.type_ids()
    window.palette_widget.activated.emit(type_id)  # what a double-click on the palette entry sends
    (new,) = [n for n in window.graph.node_ids() if n not in before]
    return new


def test_build_thomsen_surface_through_the_ui_and_drag_a_slider(make_window, qtbot):
    w = make_window(viewport=True)
    normals = _search_add(w, qtbot, "thomsen", (0, 0))
    surface = _palette_add(w, "transform.lelievre")
    mesh = _palette_add(w, "surface.bilinear")
    assert w.graph.node(normals).type_id == "net.thomsen"
    scene = w.scene
    assert scene.link(f"{normals}.net", f"{surface}.normals")
    assert scene.link(f"{surface}.net", f"{mesh}.net")
    assert [(lk.src, lk.dst) for lk in w.graph.links()] == [(f"{normals}.net", f"{surface}.normals"),
                                                           (f"{surface}.net", f"{mesh}.net")]
    wait_eval(w)
    assert w.evaluation.states[mesh].status == "ok"
    before = np.array(w.viewport.actors_for(mesh)["mesh"].points, copy=True)
    assert before.shape[0] > 100

    # drag the alpha slider on the node: one undo step however many values it passes
    editor = scene.node_items[normals].editors["alpha"]
    steps = w.undo_stack.count()
    editor.begin_drag()
    for pos in (300, 450, 600, 700):
        editor.slider.setValue(pos)
        QApplication.processEvents()
    editor.end_drag()
    wait_eval(w)
    alpha = w.graph.node(normals).params["alpha"]
    assert alpha == pytest.approx(editor.param.max * 0.7, abs=2e-3)
    assert w.undo_stack.count() == steps + 1
    after = np.asarray(w.viewport.actors_for(mesh)["mesh"].points)
    assert after.shape == before.shape and not np.allclose(after, before)

    w.undo_stack.undo()
    wait_eval(w)
    assert w.graph.node(normals).params["alpha"] == pytest.approx(0.6)
    # undo: the slower nodes are cache hits; a large mesh that is quick to make is made again (the cache keeps
    # only the latest of those: its memory is reused while a slider moves) and is the surface from before
    assert w.evaluation.states[surface].cached
    shown = np.asarray(w.viewport.actors_for(mesh)["mesh"].points)
    np.testing.assert_allclose(shown, w.evaluation.values(mesh)["mesh"].vertices)
    # the result itself is untouched by the viewport's in-place updates
    np.testing.assert_allclose(shown, before)


def test_undo_redo_round_trip_gives_the_exact_graph_json(make_window):
    w = make_window()
    s = w.scene
    snapshots = [fileformat.dumps(w.graph)]

    def step(ok):
        assert ok is not False and ok is not None
        snapshots.append(fileformat.dumps(w.graph))

    a = s.add_node("demo.number", (0, 0)); step(a)
    b = s.add_node("demo.scale", (250, 40)); step(b)
    c = s.add_node("demo.add", (500, 0)); step(c)
    step(s.link(f"{a}.value", f"{b}.x"))
    step(s.link(f"{b}.value", f"{c}.a"))
    step(s.link(f"{a}.value", f"{c}.b"))
    step(s.edit_param(b, "factor", 3.5))
    step(s.move_nodes({a: (-40, 80), c: (520, 60)}))
    step(s.set_flag(b, "bypass", True) is None)
    step(s.link(f"{a}.value", f"{b}.factor"))          # a param is a linkable input
    s.select_nodes([a]); step(s.delete_selection())     # removes its three links too
    assert w.undo_stack.count() == len(snapshots) - 1
    for expected in reversed(snapshots[:-1]):
        w.undo_stack.undo()
        assert fileformat.dumps(w.graph) == expected
    for expected in snapshots[1:]:
        w.undo_stack.redo()
        assert fileformat.dumps(w.graph) == expected


def test_incompatible_and_cycle_links_are_refused_with_the_engine_text(make_window):
    w = make_window()
    s = w.scene
    label = s.add_node("demo.label", (0, 0))
    scale = s.add_node("demo.scale", (300, 0))
    scale2 = s.add_node("demo.scale", (600, 0))
    steps = w.undo_stack.count()
    assert not s.link(f"{label}.text", f"{scale}.x")
    assert "cannot link" in s.last_refusal and "'str'" in s.last_refusal and "'float'" in s.last_refusal
    assert w.statusBar().currentMessage() == s.last_refusal
    assert w.graph.links() == [] and w.undo_stack.count() == steps

    assert s.link(f"{scale}.value", f"{scale2}.x")
    assert not s.link(f"{scale2}.value", f"{scale}.x")
    assert "cycle" in s.last_refusal

    # the same refusal while drawing the wire: it turns red and stays out of the graph
    src = s.node_items[label].outputs["text"]
    dst = s.node_items[scale].ports["x"]
    s.begin_wire(src)
    assert dst.dimmed                                    # a str output fits no float input
    assert s.node_items[label].ports["text"].dimmed      # nor an input of its own node
    assert not src.dimmed
    s.drag_wire_to(dst.scenePos())
    wire = s._drag["wire"]
    assert wire.refused and dst._hint == "refused"
    assert not s.end_wire(dst.scenePos())
    assert wire.refused and wire.scene() is s         # shown red for a moment
    assert "cannot link" in s.last_refusal
    assert len(w.graph.links()) == 1
    assert not any(p.dimmed for it in s.node_items.values() for p in [*it.ports.values(), *it.outputs.values()])


def test_drawing_wires_by_dragging_ports_with_the_mouse(make_window, qtbot):
    w = make_window(size=(1000, 700))
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (300, 0))
    w.editor.resetTransform()
    w.editor.centerOn(QPointF(250, 60))
    QApplication.processEvents()
    vp = w.editor.viewport()

    def at(port):
        return w.editor.mapFromScene(port.scenePos())

    out_port, in_port = s.node_items[a].outputs["value"], s.node_items[b].ports["x"]
    qtbot.mousePress(vp, Qt.LeftButton, pos=at(out_port))
    assert s.drawing_wire
    qtbot.mouseMove(vp, at(in_port) + QPoint(-30, 5))
    qtbot.mouseMove(vp, at(in_port))
    qtbot.mouseRelease(vp, Qt.LeftButton, pos=at(in_port))
    assert not s.drawing_wire
    assert [lk.dst for lk in w.graph.links()] == [f"{b}.x"]
    assert f"{b}.x" in s.wires

    # pick the wire up at the input and drop it on empty canvas: unlinked, one undo step
    qtbot.mousePress(vp, Qt.LeftButton, pos=at(in_port))
    empty = at(in_port) + QPoint(0, 200)
    qtbot.mouseMove(vp, empty)
    qtbot.mouseRelease(vp, Qt.LeftButton, pos=empty)
    assert w.graph.links() == []
    w.undo_stack.undo()
    assert [lk.dst for lk in w.graph.links()] == [f"{b}.x"]

    # drag a node by its title: one MoveNodes step, the wire follows
    item = s.node_items[a]
    title = w.editor.mapFromScene(item.scenePos() + QPointF(40, 12))
    qtbot.mousePress(vp, Qt.LeftButton, pos=title)
    qtbot.mouseMove(vp, title + QPoint(20, 30))
    qtbot.mouseMove(vp, title + QPoint(40, 60))
    qtbot.mouseRelease(vp, Qt.LeftButton, pos=title + QPoint(40, 60))
    x, y = w.graph.node(a).pos
    assert (x, y) != (0.0, 0.0)
    assert s.wires[f"{b}.x"].path().pointAtPercent(0) == item.outputs["value"].scenePos()
    count = w.undo_stack.count()
    w.undo_stack.undo()
    assert w.graph.node(a).pos == (0.0, 0.0) and w.undo_stack.index() == count - 1
    assert item.pos() == QPointF(0, 0)


def test_copy_paste_duplicate_delete_and_multi_move_are_single_steps(make_window, qapp):
    w = make_window()
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (300, 0))
    s.link(f"{a}.value", f"{b}.x")
    s.edit_param(b, "factor", 4.0)
    s.select_nodes([a, b])
    w.editor.copy()
    steps = w.undo_stack.count()
    new = w.editor.paste()
    assert len(new) == 2 and w.undo_stack.count() == steps + 1
    assert sorted(s.selected_node_ids()) == sorted(new)
    a2, b2 = new
    assert w.graph.node(b2).params["factor"] == 4.0
    assert w.graph.link_to(f"{b2}.x").src == f"{a2}.value"
    dup = w.editor.duplicate()
    assert len(dup) == 2 and len(w.graph) == 6
    # garbage on the clipboard is not code: nothing happens
    assert s.paste("__import__('os').system('echo no')") == []
    assert s.paste('{"format": "application/x-hyparflow-nodes", "nodes": [{"type": "no.such"}]}') == []

    s.select_nodes([a, b])
    moved = {n: s.node_items[n].pos() + QPointF(50, 70) for n in (a, b)}
    for n, p in moved.items():
        s.node_items[n].setPos(p)
    steps = w.undo_stack.count()
    assert s.commit_item_moves()
    assert w.undo_stack.count() == steps + 1
    assert w.graph.node(a).pos == (50.0, 70.0) and w.graph.node(b).pos == (350.0, 70.0)

    s.select_nodes(dup)
    w.editor.delete()
    assert len(w.graph) == 4 and w.undo_stack.count() == steps + 2
    w.undo_stack.undo()
    assert len(w.graph) == 6 and w.graph.link_to(f"{dup[1]}.x").src == f"{dup[0]}.value"
    w.undo_stack.undo()
    assert w.graph.node(a).pos == (0.0, 0.0) and w.graph.node(b).pos == (300.0, 0.0)


def test_keyboard_shortcuts_on_the_editor(make_window, qtbot):
    w = make_window()
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    w.activateWindow()
    w.windowHandle().requestActivate()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is w, timeout=3000)
    w.editor.setFocus()
    s.select_nodes([a])
    qtbot.keyClick(w.editor, Qt.Key_D, Qt.ControlModifier)
    assert len(w.graph) == 2
    qtbot.keyClick(w.editor, Qt.Key_Delete)
    assert len(w.graph) == 1
    qtbot.keyClick(w.editor, Qt.Key_Z, Qt.ControlModifier)
    assert len(w.graph) == 2
    qtbot.keyClick(w.editor, Qt.Key_Z, Qt.ControlModifier | Qt.ShiftModifier)
    assert len(w.graph) == 1
    qtbot.keyClick(w.editor, Qt.Key_Tab)
    assert w.editor.search is not None and w.editor.search.isVisible()
    qtbot.keyClicks(w.editor.search.edit, "lel")
    assert w.editor.search.matches()[0] == "transform.lelievre"
    qtbot.keyClick(w.editor.search.edit, Qt.Key_Escape)
    assert not w.editor.search.isVisible() and len(w.graph) == 1
    table = w.shortcut_text()
    for keys in ("Ctrl+D", "Ctrl+Z", "Ctrl+Shift+Z", "Ctrl+Shift+S", "Del", "Tab", "F", "Esc"):
        assert f"<b>{keys}" in table or f", {keys}" in table, keys
    assert w.history.stack() is w.undo_stack and w.undo_stack.count() >= 3


def test_zoom_pan_and_frame_all(make_window):
    w = make_window(size=(1000, 700))
    s = w.scene
    for i in range(4):
        s.add_node("demo.number", (i * 600, i * 300))
    ed = w.editor
    ed.frame_all()
    view_rect = ed.mapToScene(ed.viewport().rect()).boundingRect()
    for item in s.node_items.values():
        assert view_rect.contains(item.sceneBoundingRect())
    z = ed.zoom()
    centre = QPointF(ed.viewport().rect().center())
    ev = QWheelEvent(centre, ed.viewport().mapToGlobal(centre), QPoint(0, 0), QPoint(0, 240),
                     Qt.NoButton, Qt.NoModifier, Qt.NoScrollPhase, False)
    QApplication.sendEvent(ed.viewport(), ev)
    assert ed.zoom() == pytest.approx(z * 1.0015 ** 240, rel=1e-6)
    before = ed.mapToScene(ed.viewport().rect().center())
    ed.pan(100, 0)
    after = ed.mapToScene(ed.viewport().rect().center())
    assert after.x() < before.x()


def test_param_editors_inline_and_in_the_inspector(make_window):
    w = make_window()
    s = w.scene
    lab = s.add_node("demo.label", (0, 0))
    item = s.node_items[lab]
    assert set(item.editors) == {"text", "mode", "flag", "origin", "corners"}
    item.editors["flag"].box.setChecked(True)
    item.editors["mode"].combo.setCurrentIndex(2)
    item.editors["mode"].combo.activated.emit(2)
    item.editors["origin"].fields[1].setValue(2.5)
    item.editors["text"].edit.setText("roof")
    item.editors["text"].edit.editingFinished.emit()
    p = w.graph.node(lab).params
    assert p["flag"] is True and p["mode"] == "c" and p["origin"] == [0.0, 2.5, 0.0] and p["text"] == "roof"

    num = s.add_node("input.number", (0, 300))   # a slider whose range is its own min/max params
    s.select_nodes([num])
    insp = w.inspector
    assert insp.node_id == num and set(insp.editors) == {"value", "min", "max", "step"}
    s.edit_param(num, "max", 4.0)
    assert s.node_items[num].editors["value"].hi == 4.0 and insp.editors["value"].hi == 4.0
    insp.editors["value"].spin.setValue(3.25)
    assert w.graph.node(num).params["value"] == 3.25
    assert s.node_items[num].editors["value"].value() == 3.25
    assert insp.reset_buttons["value"].isEnabled()
    insp.reset_param("value")
    assert w.graph.node(num).params["value"] == 0.5 and not insp.reset_buttons["value"].isEnabled()
    # a linked param shows its source instead of an editor
    src = s.add_node("demo.number", (-300, 300))
    s.link(f"{src}.value", f"{num}.step")
    assert not s.node_items[num]._proxies["step"].isVisible()
    s.select_nodes([num])
    assert not insp.editors["step"].isEnabled()
    # an out-of-range value is refused by the engine and the editor shows the stored value again
    assert not s.edit_param(lab, "mode", "zzz")
    assert "mode" in w.statusBar().currentMessage()


def test_a_click_on_a_slider_groove_jumps_there_and_the_drag_after_it_is_one_undo_step(make_window, qtbot):
    w = make_window()
    s = w.scene
    num = s.add_node("input.number", (0, 0))
    s.edit_param(num, "max", 10.0)
    s.select_nodes([num])
    qtbot.wait(50)                                     # the inspector lays its new rows out
    slider = w.inspector.editors["value"].slider
    assert slider.width() >= 50                        # the side column leaves the slider room to move in
    lo, hi = w.graph.node(num).params["min"], w.graph.node(num).params["max"]
    start = w.graph.node(num).params["value"]
    steps = w.undo_stack.count()
    y = slider.height() // 2
    at = QPoint(int(slider.width() * 0.8), y)          # far from the handle (value 0.5 of 0..10)
    qtbot.mousePress(slider, Qt.LeftButton, Qt.NoModifier, at)
    jumped = w.graph.node(num).params["value"]
    assert abs(jumped - (lo + 0.8 * (hi - lo))) < 0.1 * (hi - lo)   # the handle is under the cursor at once
    qtbot.wait(120)                                    # Qt's groove click would page-step again here
    for dx in (-4, -8, -12):
        qtbot.mouseMove(slider, at + QPoint(dx, 0))
    qtbot.mouseRelease(slider, Qt.LeftButton, Qt.NoModifier, at + QPoint(-12, 0))
    end = w.graph.node(num).params["value"]
    assert end < jumped
    assert w.undo_stack.count() == steps + 1           # the jump and the drag: one step
    w.undo_stack.undo()
    assert w.graph.node(num).params["value"] == start


def test_an_int_with_a_huge_range_gets_an_entry_without_a_slider(qapp):
    from graph_engine.node import Param
    from gui.qt_param_widgets import make_param_widget

    counts = make_param_widget(Param("u_count", "int", 17, min=2, max=100_000), 17, compact=True)
    samples = make_param_widget(Param("samples", "int", 8, min=1, max=256), 8, compact=True)
    assert not counts.bounded and counts.slider.isHidden()
    counts.spin.stepBy(1_000_000)                      # the arrows stop at the bound
    assert counts.spin.value() == 100_000
    assert samples.bounded and not samples.slider.isHidden()


def test_preview_and_bypass_toggles_on_the_title_bar(make_window, qtbot):
    w = make_window()
    s = w.scene
    n = s.add_node("demo.number", (0, 0))
    item = s.node_items[n]
    w.editor.resetTransform()
    w.editor.centerOn(item)
    QApplication.processEvents()
    eye = w.editor.mapFromScene(item.mapToScene(item.eye_rect().center()))
    qtbot.mouseClick(w.editor.viewport(), Qt.LeftButton, pos=eye)
    assert w.graph.node(n).preview is False and item.preview is False
    byp = w.editor.mapFromScene(item.mapToScene(item.bypass_rect().center()))
    qtbot.mouseClick(w.editor.viewport(), Qt.LeftButton, pos=byp)
    assert w.graph.node(n).bypass is True and item.opacity() < 1
    w.undo_stack.undo()
    w.undo_stack.undo()
    assert w.graph.node(n).preview is True and w.graph.node(n).bypass is False


def test_fuzzy_search_ranks_type_ids_and_titles(registry):
    from gui.qt_search import fuzzy_score, rank_types

    assert rank_types("lelievre", registry.types())[0].type_id == "transform.lelievre"
    assert rank_types("thoms", registry.types())[0].type_id == "net.thomsen"
    assert rank_types("srfbil", registry.types())[0].type_id == "surface.bilinear"
    assert fuzzy_score("zzz", "net.thomsen") is None
    assert fuzzy_score("net", "net.thomsen") > fuzzy_score("net", "analyze.gauss_image_net_x")


def test_dragging_a_palette_entry_onto_the_canvas_adds_it_there(make_window):
    from PySide6.QtCore import QMimeData
    from PySide6.QtGui import QDragEnterEvent, QDropEvent

    from gui.qt_search import NODE_TYPE_MIME

    w = make_window()
    ed = w.editor
    mime = QMimeData()
    mime.setData(NODE_TYPE_MIME, b"net.enneper")
    where = QPointF(ed.viewport().rect().center()) + QPointF(30, 20)
    enter = QDragEnterEvent(where.toPoint(), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    QApplication.sendEvent(ed.viewport(), enter)
    assert enter.isAccepted()
    drop = QDropEvent(where, Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    QApplication.sendEvent(ed.viewport(), drop)
    (node,) = w.graph.node_ids()
    assert w.graph.node(node).type_id == "net.enneper"
    expected = ed.mapToScene(where.toPoint())
    assert w.graph.node(node).pos == (round(expected.x()), round(expected.y()))
    assert w.palette_widget.type_ids() and "net.enneper" in w.palette_widget.type_ids()
    w.palette_widget.filter.setText("enn")
    assert w.palette_widget.type_ids()[0] == "net.enneper"


def test_arrange_lays_overlapping_nodes_out_in_one_step(make_window):
    w = make_window()
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (10, 10))
    c = s.add_node("demo.add", (20, 20))
    s.link(f"{a}.value", f"{b}.x")
    s.link(f"{b}.value", f"{c}.a")
    s.link(f"{a}.value", f"{c}.b")
    assert s.overlapping()
    steps = w.undo_stack.count()
    assert s.arrange()
    assert not s.overlapping() and w.undo_stack.count() == steps + 1
    xs = [w.graph.node(n).pos[0] for n in (a, b, c)]
    assert xs[0] < xs[1] < xs[2]                  # columns follow the links
    w.undo_stack.undo()
    assert s.overlapping()


def test_double_click_on_the_canvas_opens_the_search_and_space_drag_pans(make_window, qtbot):
    w = make_window(size=(1000, 700))
    ed = w.editor
    vp = ed.viewport()
    spot = vp.rect().center()
    qtbot.mouseDClick(vp, Qt.LeftButton, pos=spot)
    assert ed.search is not None and ed.search.isVisible()
    qtbot.keyClicks(ed.search.edit, "bilinear")
    qtbot.keyClick(ed.search.edit, Qt.Key_Return)
    (node,) = w.graph.node_ids()
    placed = ed.mapToScene(spot)
    assert w.graph.node(node).type_id == "surface.bilinear"
    assert w.graph.node(node).pos == (round(placed.x()), round(placed.y()))

    ed.setFocus()
    before = ed.mapToScene(vp.rect().center())
    qtbot.keyPress(ed, Qt.Key_Space)
    empty = QPoint(20, vp.height() - 20)
    qtbot.mousePress(vp, Qt.LeftButton, pos=empty)
    qtbot.mouseMove(vp, empty + QPoint(120, -40))
    qtbot.mouseRelease(vp, Qt.LeftButton, pos=empty + QPoint(120, -40))
    qtbot.keyRelease(ed, Qt.Key_Space)
    after = ed.mapToScene(vp.rect().center())
    assert after.x() < before.x() - 50 and after.y() > before.y() + 10
    assert w.graph.node(node).pos == (round(placed.x()), round(placed.y()))   # panning moves no node


def test_a_subgraph_node_grows_the_ports_of_its_file(make_window, tmp_path):
    """Editing ``path`` of graph.subgraph changes its ports: the node is rebuilt, undo shrinks it back."""
    from graph_engine.graph import Graph

    w = make_window()
    inner = Graph(w.registry)
    a = inner.add_node("demo.number", "a")
    b = inner.add_node("demo.scale", "b")
    inner.link("a.value", "b.x")
    inner.set_input("amount", "a.value")
    inner.set_output("result", "b.value")
    fileformat.save(inner, tmp_path / "inner.json")
    assert w.save_as(tmp_path / "outer.json")          # base_dir for the relative path
    s = w.scene
    sub = s.add_node("graph.subgraph", (0, 0))
    assert set(s.node_items[sub].outputs) == set()
    assert s.edit_param(sub, "path", "inner.json")
    item = s.node_items[sub]
    assert set(item.outputs) == {"result"} and "amount" in item.ports and "amount" in item.editors
    src = s.add_node("demo.number", (-300, 0))
    assert s.link(f"{src}.value", f"{sub}.amount")
    s.edit_param(src, "value", 2.5)
    assert w.wait_for_evaluation()
    assert w.evaluation.values(sub)["result"] == 5.0
    for _ in range(4):                                   # value, link, node, path
        w.undo_stack.undo()
    assert set(s.node_items[sub].outputs) == set() and w.graph.node(sub).params["path"] == ""


def test_a_wire_dropped_on_a_node_body_takes_its_first_compatible_input(make_window):
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    scale = s.add_node("demo.scale", (300, 0))
    body = s.node_items[scale].sceneBoundingRect().center() + QPointF(10, 0)
    s.begin_wire(s.node_items[num].outputs["value"])
    s.drag_wire_to(body)
    assert s.end_wire(body)
    assert w.graph.link_to(f"{scale}.x").src == f"{num}.value"      # the declared input before the param
    s.begin_wire(s.node_items[num].outputs["value"])
    assert s.end_wire(body)
    assert w.graph.link_to(f"{scale}.factor").src == f"{num}.value"  # then the next unlinked one


def test_process_exits_cleanly_after_copying_nodes(tmp_path):
    """Qt frees the clipboard's data after Python is finalised; copying must not make exit crash."""
    import subprocess
    import sys

    script = """
import sys
from PySide6.QtWidgets import QApplication
from PySide6.QtCore import QSettings
app = QApplication(sys.argv)
import nodes.library
from graph_engine import Registry
from gui.qt_main_window import QtMainWindow
reg = Registry(); nodes.library.register(reg)
w = QtMainWindow(registry=reg, settings=QSettings(sys.argv[1], QSettings.IniFormat),
                 viewport=False, plots=False, recovery_directory=sys.argv[2])
w.show()
nid = w.graph.add_node("input.number")
w.scene.select_nodes([nid]) if hasattr(w.scene, "select_nodes") else None
for item in w.scene.items():
    item.setSelected(True)
w.editor.copy()
assert app.clipboard().text(), "nothing was copied"
print("copied")
"""
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "s.ini"), str(tmp_path / "rec")],
                          capture_output=True, text=True, timeout=120,
                          env={**__import__("os").environ, "QT_QPA_PLATFORM": "offscreen"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "copied" in proc.stdout


def test_open_bounds_refuse_a_typed_value_with_the_reason_and_keep_the_old_one(make_window):
    import math

    from graph_engine.node import Param, ParamError

    half_pi = math.pi / 2
    w = make_window()
    s = w.scene
    n = s.add_node("net.thomsen", (0, 0))
    spec = w.graph.param_spec(n, "alpha")
    assert spec.min_exclusive and spec.max_exclusive
    with pytest.raises(ParamError, match=r"param 'alpha': must be < 1.5707963267948966, got 1.5707963267948966"):
        w.graph.set_param(n, "alpha", half_pi)
    with pytest.raises(ParamError, match="must be > 0.0"):
        Param("a", "float", 0.5, min=0.0, min_exclusive=True).validate(0.0)
    assert Param("a", "float", 0.0, min=0.0).validate(0.0) == 0.0          # a closed bound still takes its end

    s.select_nodes([n])
    insp = w.inspector
    alpha = insp.editors["alpha"]
    info = " ".join(lab.text() for lab in insp.findChildren(QLabel))
    assert "0 &lt; alpha &lt; 1.5708" in info or "0 < alpha < 1.5708" in info
    steps = w.undo_stack.count()
    alpha.spin.setValue(half_pi)                       # typed: the open end
    assert w.graph.node(n).params["alpha"] == 0.6 and w.undo_stack.count() == steps
    assert alpha.spin.value() == 0.6                   # the field shows the old value again ...
    assert alpha.message.isVisible() and "must be < 1.5707963267948966" in alpha.message.text()   # ... and why
    assert "must be <" in w.statusBar().currentMessage()
    alpha.slider.setValue(alpha.slider.maximum())      # the slider's end is inside the open interval
    end = w.graph.node(n).params["alpha"]
    assert 1.55 < end < half_pi and not alpha.message.isVisible()
    alpha.slider.setValue(alpha.slider.minimum())
    assert 0.0 < w.graph.node(n).params["alpha"] < 0.01
    alpha.spin.stepBy(-1000)                           # the arrows stop one step inside, too
    assert w.graph.node(n).params["alpha"] > 0.0

    counts = insp.editors["u_count"]
    counts.spin.lineEdit().setText("-5")               # typed, as a user would, then Enter
    counts.spin.interpretText()
    assert w.graph.node(n).params["u_count"] == 17 and counts.spin.value() == 17   # never made positive
    assert "param 'u_count': must be >= 2, got -5" in counts.message.text()
    # on the canvas the same refusal reaches the status bar
    s.node_items[n].editors["u_count"].spin.setValue(1)
    assert w.graph.node(n).params["u_count"] == 17 and "must be >= 2, got 1" in w.statusBar().currentMessage()


def test_a_file_with_a_value_on_an_open_bound_is_refused_saying_the_bound_is_open(registry, tmp_path):
    from graph_engine import fileformat

    from gui.qt_main_window import examples_dir

    text = (examples_dir() / "thomsen.json").read_text(encoding="utf-8").replace('"alpha": 0.6', '"alpha": 0.0')
    with pytest.raises(fileformat.GraphFileError, match=r"'params.alpha': expected a number in \(0.0, 1.57"):
        fileformat.loads(text, registry=registry)


def test_a_deprecated_param_is_not_offered_but_kept_and_saved_back(make_window, tmp_path):
    import json
    from pathlib import Path

    src = json.loads((Path(__file__).resolve().parents[2] / "examples" / "enneper.json").read_text())
    smooth = next(n for n in src["nodes"] if n["type"] == "analyze.smoothness")
    smooth["params"]["samples"] = 9                 # an old file's value, not the default
    old = tmp_path / "old.json"
    old.write_text(json.dumps(src))
    w = make_window()
    assert w.open_file(old)
    assert w.graph.param_spec(smooth["id"], "samples").deprecated
    w.scene.select_nodes([smooth["id"]])
    insp = w.inspector
    assert insp.node_id == smooth["id"]
    assert "tolerance" in insp.editors                       # negative control: a live param is offered
    assert "samples" not in insp.editors and "samples" not in insp.reset_buttons
    text = " ".join(lab.text() for lab in insp.findChildren(QLabel))
    assert "samples" not in text and "ignored" not in text
    item = w.scene.node_items[smooth["id"]]                  # nor on the canvas's node
    assert "tolerance" in item.editors and "samples" not in item.editors and "samples" not in item.ports
    assert w.scene.edit_param(smooth["id"], "tolerance", 1e-7)   # an edit of another param ...
    saved = tmp_path / "saved.json"
    assert w.save_as(saved)
    back = next(n for n in json.loads(saved.read_text())["nodes"] if n["id"] == smooth["id"])
    assert back["params"] == {"samples": 9, "tolerance": 1e-7}   # ... and the deprecated one is saved unchanged
