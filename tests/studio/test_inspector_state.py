"""The inspector's state line: a new time (what every evaluation of a slider or a drag brings) lays
nothing out again; a new status or message does, and reads right."""
from __future__ import annotations

import dataclasses

import pytest
from PySide6.QtCore import QEvent, QObject, Qt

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


def test_new_output_values_of_the_same_size_lay_nothing_out(make_window, qtbot):
    """An output's new value every step (a fit's residual): laid out once, then painted in place; a value that
    needs another height, or another width of the dock, lays the dock out again and reads right."""
    w = make_window()
    _shown(w, qtbot)
    insp = w.inspector
    lab = insp._value_labels["net"][0]
    insp.refresh_state({"net": 0.5})
    qtbot.wait(20)
    insp.refresh_state({"net": 0.25})                 # (the first new text of the same size: held from now)
    qtbot.wait(20)
    requests = _LayoutRequests()
    for widget in (insp.widget(), insp, w):
        widget.installEventFilter(requests)
    for k in range(1, 4):
        insp.refresh_state({"net": 0.1 * k + 0.001})
        qtbot.wait(20)
        assert lab.text().endswith(f"· {0.1 * k + 0.001:.6g}")
    assert requests.count == 0
    height = lab.height()
    long = "a long value that surely needs more than one line in the inspector " * 2
    insp.refresh_state({"net": long[:59]})
    qtbot.waitUntil(lambda: lab.height() > height, timeout=2000)   # released: laid out at its new height
    assert requests.count > 0 and long[:20] in lab.text()
    insp.refresh_state({"net": 0.75})
    qtbot.waitUntil(lambda: lab.height() == height, timeout=2000)
    insp.refresh_state({"net": 0.5})                  # held again ...
    qtbot.wait(20)
    dock = insp.parentWidget()
    while dock is not None and not dock.inherits("QDockWidget"):
        dock = dock.parentWidget()
    width = lab.width()
    w.resizeDocks([dock], [dock.width() + 80], Qt.Horizontal)   # ... and follows another width of the dock
    qtbot.waitUntil(lambda: lab.width() > width, timeout=2000)
    insp.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)   # the view widens under the dock ...
    qtbot.wait(20)
    for value in (0.25, 0.5):                                  # ... a label is held at that width ...
        insp.refresh_state({"net": value})
        qtbot.wait(20)
    assert lab.property("hyparflow_steady")
    insp.setVerticalScrollBarPolicy(Qt.ScrollBarAsNeeded)    # ... and its vertical scroll bar comes back
    qtbot.waitUntil(lambda: insp.widget().width() <= insp.viewport().width(), timeout=2000)   # nothing cut off
    assert lab.mapTo(insp.widget(), lab.rect().topRight()).x() < insp.viewport().width()


def test_a_new_time_in_the_status_bar_lays_the_window_out_only_when_it_needs_more_room(make_window, qtbot):
    w = make_window()
    _shown(w, qtbot)
    bar = w.statusBar()
    num = w.scene.add_node("demo.number", (0, 300))
    for k in range(2):                                 # (the first of the same size holds the label's size)
        w.scene.edit_param(num, "value", float(k))
        assert w.wait_for_evaluation()
        qtbot.wait(20)
    requests = _LayoutRequests()
    for widget in (bar, w):
        widget.installEventFilter(requests)
    texts = []
    for k in range(2, 5):
        w.scene.edit_param(num, "value", float(k))
        assert w.wait_for_evaluation()
        qtbot.wait(20)
        texts.append(w.eval_label.text())
    assert all(t.startswith("2 nodes · ") for t in texts), texts
    assert requests.count == 0
    before = w.eval_label.width()
    from gui.qt_inspector import set_steady_text

    set_steady_text(w.eval_label, texts[-1] + " · and a much longer note that needs more room")
    qtbot.waitUntil(lambda: w.eval_label.width() > before, timeout=2000)
