"""The canvas repaints with the frame: a param set elsewhere shows in its inline editor at once and is
painted with the node's next state (or soon after, when none comes)."""
from __future__ import annotations

import pytest
from PySide6.QtWidgets import QApplication

from gui.qt_node_item import HOLD_REPAINT_MS

pytestmark = pytest.mark.gui


def _number(w):
    num = w.scene.add_node("demo.number", (0, 0))
    assert w.wait_for_evaluation()
    return num, w.scene.node_items[num].editors["value"]


def test_a_value_set_elsewhere_is_painted_with_the_nodes_next_state(make_window):
    w = make_window()
    num, editor = _number(w)
    w.scene.edit_param(num, "value", 2.5)       # what the inspector or undo does
    assert editor.value() == 2.5 and editor.spin.value() == 2.5  # shown at once ...
    assert not editor.updatesEnabled()           # ... painted with the frame of the new state
    assert w.wait_for_evaluation()
    QApplication.processEvents()
    assert editor.updatesEnabled()
    assert w.evaluation.values(num)["value"] == 2.5


def test_without_a_state_the_held_value_is_painted_soon_after(make_window, qtbot):
    w = make_window()
    num, editor = _number(w)
    item = w.scene.node_items[num]
    item.set_param("value", 4.0)                 # no evaluation follows
    assert not editor.updatesEnabled()
    qtbot.waitUntil(editor.updatesEnabled, timeout=HOLD_REPAINT_MS + 2000)
    assert editor.spin.value() == 4.0


def test_the_editor_being_dragged_on_the_node_is_never_held(make_window):
    w = make_window()
    num, editor = _number(w)
    editor.begin_drag()
    editor.slider.setValue(editor.slider.value() + 50)  # the graph's echo carries the editor's own value
    editor.end_drag()
    assert editor.updatesEnabled()
    assert w.graph.node(num).params["value"] == editor.value()
