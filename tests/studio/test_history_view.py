"""The History dock: it shows the undo stack's commands once the edits pause (not in the edit's own
handlers), the current one selected, and a click undoes or redoes to a row."""
from __future__ import annotations

from gui.qt_history import REFRESH_DELAY_MS, HistoryView


def _rows(view):
    model = view.model()
    return [model.data(model.index(i)) for i in range(model.rowCount())]


def _graph(w):
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (260, 20))
    s.link(f"{a}.value", f"{b}.x")
    return a, b


def test_history_follows_the_stack_after_the_edits_pause(make_window, qtbot):
    w = make_window()
    view = w.history
    assert isinstance(view, HistoryView) and view.stack() is w.undo_stack
    a, b = _graph(w)
    qtbot.waitUntil(lambda: not view.pending, timeout=3000)
    shown = _rows(view)
    assert shown[0] == "<opened>" and len(shown) == w.undo_stack.count() + 1
    assert view.currentIndex().row() == w.undo_stack.index()
    # an edit: the stack changes at once, the view not yet (negative control: nothing shown in the
    # edit's handlers), then it follows
    w.scene.edit_param(b, "factor", 3.0)
    assert w.undo_stack.count() + 1 == len(shown) + 1 and view.pending
    assert _rows(view) == shown
    qtbot.wait(REFRESH_DELAY_MS // 3)
    w.scene.edit_param(a, "value", 2.0)                     # a burst is shown once, after its last edit
    assert view.pending and _rows(view) == shown
    qtbot.waitUntil(lambda: not view.pending, timeout=3000)
    now = _rows(view)
    assert now == ["<opened>"] + [w.undo_stack.text(i) for i in range(w.undo_stack.count())]
    assert len(now) == len(shown) + 2 and view.currentIndex().row() == w.undo_stack.index()


def test_history_click_undoes_to_the_row_and_merged_steps_rename_the_row(make_window, qtbot):
    w = make_window()
    a, b = _graph(w)
    view = w.history
    w.scene.edit_param(b, "factor", 3.0)
    view.refresh()
    count = w.undo_stack.count()
    w.scene.edit_param(b, "factor", 4.0)                    # merges with the last step, or adds one
    view.refresh()
    assert _rows(view)[1:] == [w.undo_stack.text(i) for i in range(w.undo_stack.count())]
    assert w.undo_stack.count() in (count, count + 1)
    # click the row of the document as opened: everything undone
    rect = view.visualRect(view.model().index(0))
    from PySide6.QtCore import Qt

    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=rect.center())
    assert w.undo_stack.index() == 0 and len(w.graph) == 0
    assert view.currentIndex().row() == 0
    # and the last row redoes all of it
    last = view.model().rowCount() - 1
    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=view.visualRect(view.model().index(last)).center())
    assert w.undo_stack.index() == w.undo_stack.count() and len(w.graph) == 2
    assert w.graph.node(b).params["factor"] == 4.0
