"""The inspector's state line: a new time (what every evaluation of a slider or a drag brings) lays
nothing out again; a new status or message does, and reads right."""
from __future__ import annotations

import dataclasses

import pytest
from PySide6.QtCore import QEvent, QObject

pytestmark = pytest.mark.gui


class _LayoutRequests(QObject):
    def __init__(self):
        super().__init__()
        self.count = 0

    def eventFilter(self, obj, event):  # noqa: N802
        if event.type() == QEvent.Type.LayoutRequest:
            self.count += 1
        return False


def _shown(w, qtbot):
    node = w.scene.add_node("net.thomsen", (0, 0))
    assert w.wait_for_evaluation()
    w.scene.select_nodes([node])
    assert w.inspector.node_id == node
    qtbot.wait(50)
    return node


def _set_state(w, node, state):
    w.scene.set_node_state(node, state)
    w.inspector.refresh_state(w.evaluation.values(node))


def test_a_new_time_lays_nothing_out(make_window, qtbot):
    w = make_window()
    node = _shown(w, qtbot)
    insp = w.inspector
    requests = _LayoutRequests()
    for widget in (insp.widget(), insp, w):
        widget.installEventFilter(requests)
    state = w.scene.states[node]
    for k in range(1, 4):
        _set_state(w, node, dataclasses.replace(state, time=0.0123 * k, cached=False))
        qtbot.wait(20)
        assert insp._time_label.text() == f" · {12.3 * k:.1f} ms"
    assert requests.count == 0
    assert "ok" in insp._state_label.text() and insp._messages_label.isHidden()
    _set_state(w, node, dataclasses.replace(state, cached=True))
    assert insp._time_label.text() == " · cached"


def test_a_new_status_and_its_messages_show(make_window, qtbot):
    w = make_window()
    node = _shown(w, qtbot)
    insp = w.inspector
    state = w.scene.states[node]
    _set_state(w, node, dataclasses.replace(state, status="warning", messages=["param 'alpha': a <near> limit"],
                                            time=0.5, cached=False))
    qtbot.wait(20)
    assert "warning" in insp._state_label.text() and insp._time_label.text() == " · 500.0 ms"
    assert not insp._messages_label.isHidden() and "a &lt;near&gt; limit" in insp._messages_label.text()
    _set_state(w, node, dataclasses.replace(state, cached=False))
    qtbot.wait(20)
    assert "ok" in insp._state_label.text() and insp._messages_label.isHidden()
