"""Names and order on the canvas: nicknames, groups, notes, placeholders for missing types, the waiting
state, zoom-dependent detail, a readable zoom on opening, and search by description and synonym."""
from __future__ import annotations

import pytest
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QLabel

from graph_engine import fileformat

pytestmark = pytest.mark.gui


def _chain(w):
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (300, 0))
    s.link(f"{a}.value", f"{b}.x")
    return a, b


def test_a_nickname_names_the_node_everywhere_and_is_one_undo_step(make_window, qtbot, tmp_path):
    w = make_window(plots=True)
    s = w.scene
    normals = s.add_node("net.thomsen", (0, 0))
    assert w.wait_for_evaluation()
    item = s.node_items[normals]
    assert item.title_text() == "Thomsen"
    steps = w.undo_stack.count()
    # F2 opens the name in place; Enter commits
    s.select_nodes([normals])
    w.editor.setFocus()
    w.editor.rename_action.trigger()
    editor = w.editor._inline[2]
    assert editor.isVisible() and editor.placeholderText() == "Thomsen"
    editor.setText("roof normals")
    qtbot.keyClick(editor, Qt.Key_Return)
    assert w.graph.node(normals).nickname == "roof normals" and w.undo_stack.count() == steps + 1
    assert item.title_text() == "roof normals" and "roof normals" in item.toolTip()
    assert w.inspector.name_edit.text() == "roof normals"
    legend = [it.opts["name"] for it in w.plots.items_for(normals) if it.opts.get("name")]
    assert legend == ["roof normals.net", "roof normals.net u", "roof normals.net v"]
    assert s.label(normals) == "roof normals"
    # Esc cancels an edit (and does not reach the window: it would cancel an evaluation)
    w.editor.edit_inline("node", normals).setText("something else")
    qtbot.keyClick(w.editor._inline[2], Qt.Key_Escape)
    assert w.graph.node(normals).nickname == "roof normals" and w.editor._inline is None
    # a name the engine refuses is refused with its reason
    assert not s.set_nickname(normals, "tab\there")
    assert "nickname" in w.statusBar().currentMessage()
    # saved in the file's layout, and back
    path = tmp_path / "named.json"
    assert w.save_as(path)
    assert fileformat.load(path, registry=w.registry).node(normals).nickname == "roof normals"
    w.undo_stack.undo()
    assert w.graph.node(normals).nickname == "" and item.title_text() == "Thomsen"


def test_messages_name_nodes_by_nickname(make_window):
    w = make_window()
    s = w.scene
    boom = s.add_node("test.fail", (0, 0))
    s.set_nickname(boom, "the failing one")
    assert w.wait_for_evaluation()
    assert [r[0] for r in w.messages.rows()] == ["the failing one"]
    w.messages.node_activated.emit(boom)                       # the row still selects the node by its id
    assert s.selected_node_ids() == [boom]


def test_a_group_frames_its_nodes_and_its_title_bar_moves_them_as_one(make_window, qtbot):
    w = make_window()
    s = w.scene
    a, b = _chain(w)
    other = s.add_node("demo.number", (0, 400))
    s.select_nodes([a, b])
    steps = w.undo_stack.count()
    w.editor.setFocus()
    w.editor.group_action.trigger()                           # Ctrl+G
    assert len(w.graph.groups) == 1 and w.undo_stack.count() == steps + 1
    (gid,) = w.graph.groups
    group = s.group_items[gid]
    frame = group.sceneBoundingRect()
    for n in (a, b):
        assert frame.contains(s.node_items[n].sceneBoundingRect())
    assert not frame.contains(s.node_items[other].sceneBoundingRect())
    # drag the title bar: both nodes move, one undo step
    before = {n: tuple(w.graph.node(n).pos) for n in (a, b, other)}
    title = group.mapRectToScene(group.title_rect()).center()
    view = w.editor
    start = view.mapFromScene(title)
    qtbot.mousePress(view.viewport(), Qt.LeftButton, Qt.NoModifier, start)
    for k in range(1, 6):
        qtbot.mouseMove(view.viewport(), start + QPointF(20 * k, 10 * k).toPoint())
    qtbot.mouseRelease(view.viewport(), Qt.LeftButton, Qt.NoModifier, start + QPointF(100, 50).toPoint())
    after = {n: tuple(w.graph.node(n).pos) for n in (a, b, other)}
    zoom = view.zoom()
    for n in (a, b):
        assert after[n][0] - before[n][0] == pytest.approx(100 / zoom, abs=2 / zoom)
    assert after[other] == before[other]
    assert w.undo_stack.count() == steps + 2
    assert s.group_items[gid].sceneBoundingRect().contains(s.node_items[a].sceneBoundingRect())
    # rename and recolour, saved in the file
    s.edit_group(gid, title="Surface", color="#4caf50")
    text = fileformat.dumps(w.graph)
    assert '"title": "Surface"' in text and "#4caf50" in text
    # deleting a node takes it out of the group; undo puts it back
    s.remove_nodes([b])
    assert w.graph.group(gid).nodes == (a,)
    w.undo_stack.undo()
    assert w.graph.group(gid).nodes == (a, b)
    # ungroup keeps the nodes
    s.select_nodes([a])
    w.editor.ungroup_action.trigger()
    assert not w.graph.groups and not s.group_items and a in w.graph and b in w.graph


def test_a_note_is_added_edited_moved_resized_and_deleted_as_single_steps(make_window, qtbot):
    w = make_window()
    s = w.scene
    steps = w.undo_stack.count()
    nid = s.add_note((40, -200), "alpha < pi/2")
    item = s.note_items[nid]
    assert w.graph.note(nid).text == "alpha < pi/2" and w.undo_stack.count() == steps + 1
    editor = w.editor.edit_inline("note", nid)
    editor.setPlainText("the open end would be a cylinder at infinity")
    qtbot.keyClick(editor, Qt.Key_Return, Qt.ControlModifier)
    assert w.graph.note(nid).text.startswith("the open end")
    view = w.editor
    centre = view.mapFromScene(item.mapToScene(item.rect().center()))
    qtbot.mousePress(view.viewport(), Qt.LeftButton, Qt.NoModifier, centre)
    qtbot.mouseMove(view.viewport(), centre + QPointF(30, 0).toPoint())
    qtbot.mouseRelease(view.viewport(), Qt.LeftButton, Qt.NoModifier, centre + QPointF(60, 0).toPoint())
    assert w.graph.note(nid).pos[0] > 40
    corner = view.mapFromScene(item.mapToScene(item.handle_rect().center()))
    qtbot.mousePress(view.viewport(), Qt.LeftButton, Qt.NoModifier, corner)
    qtbot.mouseMove(view.viewport(), corner + QPointF(20, 20).toPoint())
    qtbot.mouseRelease(view.viewport(), Qt.LeftButton, Qt.NoModifier, corner + QPointF(40, 30).toPoint())
    width, height = w.graph.note(nid).size
    assert width > 220 and height > 90
    assert w.undo_stack.count() == steps + 4
    s.clearSelection()
    item.setSelected(True)
    assert s.delete_selection() and nid not in w.graph.notes and nid not in s.note_items
    w.undo_stack.undo()
    assert nid in w.graph.notes and nid in s.note_items


def test_a_node_type_that_is_not_installed_opens_as_a_placeholder_and_saves_back_byte_equal(make_window, tmp_path):
    w = make_window()
    a, b = _chain(w)
    w.scene.edit_param(b, "factor", 3.0)
    text = fileformat.dumps(w.graph)
    # the same file as another installation wrote it: its scale node is of a type this one lacks
    foreign = text.replace('"type": "demo.scale"', '"type": "survey.scale"')
    assert foreign != text
    path = tmp_path / "foreign.json"
    path.write_bytes(foreign.encode("utf-8"))
    assert w.open_file(path)
    assert w.wait_for_evaluation()
    item = w.scene.node_items[b]
    assert w.graph.node(b).placeholder_for == "survey.scale"
    assert item.shown_status() == "missing" and "survey.scale" in item.toolTip()
    assert "missing type survey.scale" in item._footer_text("missing")
    assert len(w.scene.wires) == 1                              # its link is kept
    w.scene.select_nodes([b])
    labels = [lab.text() for lab in w.inspector.findChildren(QLabel)]
    assert any("not installed" in t for t in labels) and any("factor" in t for t in labels)
    # editing elsewhere and undoing it, then saving: the placeholder is written back exactly as read
    w.scene.edit_param(a, "value", 7.0)
    w.undo_stack.undo()
    out = tmp_path / "saved.json"
    assert w.save_as(out)
    assert out.read_bytes() == path.read_bytes()


def test_a_node_waiting_for_a_required_input_is_orange_and_says_waiting(make_window):
    from gui import theme

    w = make_window()
    s = w.scene
    fresh = s.add_node("demo.scale", (0, 0))
    assert w.wait_for_evaluation()
    item = s.node_items[fresh]
    assert item.state.status == "error"                          # the engine's state ...
    assert item.shown_status() == "waiting"                      # ... shown as incomplete, not failed
    assert item._footer_text("waiting").startswith("waiting: input 'x' is not connected")
    assert w.messages.rows()[0][1] == "waiting"
    assert "waiting for input" in w.eval_label.text() and "error" not in w.eval_label.text()
    assert theme.STATE_COLORS["waiting"] != theme.STATE_COLORS["error"]
    num = s.add_node("demo.number", (-300, 0))
    s.link(f"{num}.value", f"{fresh}.x")
    assert w.wait_for_evaluation()
    assert item.shown_status() == "ok" and w.messages.rows() == []


def test_zoomed_out_nodes_show_their_titles_only(make_window):
    w = make_window()
    a, b = _chain(w)
    item = w.scene.node_items[b]
    ed = w.editor
    proxy = item._proxies["factor"]
    assert proxy.isVisible() and item._detail
    ed.setTransform(ed.transform().fromScale(0.3, 0.3))
    ed._zoom_changed()
    assert not item._detail and not proxy.isVisible()             # no inline editors to paint
    assert not item.ports["factor"].isVisible()
    img = QImage(400, 300, QImage.Format_ARGB32)
    p = QPainter(img)
    ed.render(p)                                                  # the overview paints
    p.end()
    ed.setTransform(ed.transform().fromScale(1.0, 1.0))
    ed._zoom_changed()
    assert item._detail and proxy.isVisible()


def test_an_example_opens_at_a_readable_zoom(make_window):
    from gui.qt_main_window import examples_dir

    w = make_window(size=(1000, 700))
    assert w.open_example(examples_dir() / "pavilion.json")
    w.editor.frame_all(readable=True)
    assert w.editor.text_px() >= w.editor.READABLE_PX - 1e-6
    assert w.scene.detail


def test_search_finds_types_by_description_and_synonyms(registry):
    from gui.qt_search import rank_types

    first = lambda q: rank_types(q, registry.types())[0].type_id  # noqa: E731
    assert first("bake") == "export.rhino"
    assert first("3dm") == "export.rhino"
    assert first("slider") == "input.number"
    assert first("hypar") == "surface.bilinear"
    assert first("curvature") == "analyze.isotropic"
    assert first("minimal") == "transform.lelievre"
    assert "transform.fit_corners" in [c.type_id for c in rank_types("fit", registry.types())]
    assert first("panel schedule") == "analyze.panels"             # words of its description
    assert rank_types("zzzq", registry.types()) == []
    assert first("lelievre") == "transform.lelievre"               # a name still wins
