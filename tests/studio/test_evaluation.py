"""Evaluation off the GUI thread: failures turn nodes red, requests coalesce, long runs cancel."""
from __future__ import annotations

import threading
import time

import pytest
from PySide6.QtCore import QObject, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication

from gui import theme
from gui.qt_evaluation import GC_INTERVAL_MS

pytestmark = pytest.mark.gui


def test_a_node_that_raises_turns_red_and_the_app_keeps_running(make_window):
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    boom = s.add_node("test.boom", (250, 0))
    after = s.add_node("demo.scale", (500, 0))
    other = s.add_node("demo.count", (0, 200))
    s.link(f"{num}.value", f"{boom}.x")
    s.link(f"{boom}.value", f"{after}.x")
    assert w.wait_for_evaluation()
    assert s.node_items[boom].state.status == "ok"

    s.edit_param(num, "value", 5.0)           # over the limit: compute raises RuntimeError
    assert w.wait_for_evaluation()
    st = s.node_items[boom].state
    assert st.status == "error" and "RuntimeError" in st.messages[0] and "x = 5.0" in st.messages[0]
    assert s.node_items[after].state.status == "blocked"
    assert s.node_items[other].state.status == "ok"          # unaffected
    assert "error" in s.node_items[boom].toolTip() and "x = 5.0" in s.node_items[boom].toolTip()
    rows = w.messages.rows()
    assert (boom, "error", st.messages[0]) in rows and any(r[0] == after and r[1] == "blocked" for r in rows)
    assert theme.STATE_COLORS["error"] != theme.STATE_COLORS["ok"]
    # clicking the message selects the node
    w.messages.node_activated.emit(boom)
    assert s.selected_node_ids() == [boom] and w.inspector.node_id == boom

    # the app is alive: the event loop runs, edits keep working, and the error clears
    fired = []
    QTimer.singleShot(0, lambda: fired.append(True))
    QApplication.processEvents()
    assert fired
    s.edit_param(num, "value", 0.5)
    assert w.wait_for_evaluation()
    assert s.node_items[boom].state.status == "ok" and s.node_items[after].state.status == "ok"
    assert w.messages.rows() == []

    # a warning is orange, with its message
    chk = s.add_node("demo.check", (250, 200))
    s.edit_param(chk, "warn_above", 0.1)
    s.link(f"{num}.value", f"{chk}.x")
    assert w.wait_for_evaluation()
    st = s.node_items[chk].state
    assert st.status == "warning" and "above" in st.messages[0]
    assert w.messages.rows() == [(chk, "warning", st.messages[0])]
    assert "1 warning" in w.eval_label.text()


def test_requests_coalesce_during_a_slider_drag_latest_wins(make_window):
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    slow = s.add_node("test.slow", (250, 0))
    s.edit_param(slow, "seconds", 0.15)
    s.link(f"{num}.value", f"{slow}.x")
    assert w.wait_for_evaluation()
    ev = w.evaluation
    requests, evaluations = ev.requests, ev.evaluations
    editor = s.node_items[num].editors["value"]
    t0 = time.perf_counter()
    steps = w.undo_stack.count()
    for k in range(40):                        # 40 values in well under one evaluation each
        editor.spin.setValue(float(k))
        QApplication.processEvents()
    typing_time = time.perf_counter() - t0
    assert w.wait_for_evaluation()
    made = ev.evaluations - evaluations
    assert ev.requests - requests >= 40
    assert 1 <= made <= 40 * typing_time / 0.15 + 3, (made, typing_time)
    assert made < 20
    assert ev.values(slow)["value"] == 40.0    # the last value won
    assert w.undo_stack.count() == steps + 40  # typed values are separate steps (no drag key)


def test_a_long_evaluation_shows_progress_never_blocks_and_cancels(make_window, qtbot):
    w = make_window()
    s = w.scene
    slow = s.add_node("test.slow", (0, 0))
    s.edit_param(slow, "seconds", 20.0)
    t0 = time.perf_counter()
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start(20)
    qtbot.waitUntil(lambda: w.progress_bar.isVisible() and w.cancel_button.isVisible(), timeout=5000)
    assert w.evaluation.busy
    assert len(ticks) >= 5                     # the GUI thread kept running while the node computed
    w.cancel_action.trigger()                  # Esc
    # until the node reaches its next check the button says so and cannot be pressed twice
    assert w.evaluation.busy and not w.cancel_button.isEnabled() and "Cancelling" in w.cancel_button.text()
    assert w.wait_for_evaluation(10.0)
    timer.stop()
    assert time.perf_counter() - t0 < 10.0
    assert w.evaluation.last_cancelled
    assert not w.progress_bar.isVisible()
    assert s.node_items[slow].state is None or s.node_items[slow].state.status in ("stale", "error")
    assert "cancelled" in w.eval_label.text()
    assert w.cancel_button.isEnabled() and w.cancel_button.text() == "Cancel"   # ready for the next run


def test_at_most_one_evaluation_runs_and_one_waits(qapp, registry):
    from graph_engine.graph import Graph
    from gui.qt_evaluation import QtEvaluation

    g = Graph(registry)
    num = g.add_node("demo.number")
    slow = g.add_node("test.slow", params={"seconds": 0.3})
    g.link(f"{num}.value", f"{slow}.x")
    ev = QtEvaluation(g)
    started = []
    ev.started.connect(lambda: started.append(g.node(num).params["value"]))
    ev.request()
    for k in range(1, 11):                     # ten edits while the first evaluation runs
        g.set_param(num, "value", float(k))
        ev.request()
    assert ev.busy
    assert ev.wait(20)
    assert ev.evaluations == 2 and ev.requests == 11
    assert started == [1.0, 10.0]              # the first as requested, then one follow-up
    assert ev.values(slow)["value"] == 11.0    # the follow-up read the graph as it was last
    ev.shutdown()


def _slow_chain(s, seconds: float) -> tuple[str, str, str]:
    """number -> slow (``seconds`` an evaluation) -> scale on the canvas ``s``: their ids."""
    num = s.add_node("demo.number", (0, 0))
    slow = s.add_node("test.slow", (250, 0))
    after = s.add_node("demo.scale", (500, 0))
    s.edit_param(slow, "seconds", seconds)
    s.link(f"{num}.value", f"{slow}.x")
    s.link(f"{slow}.value", f"{after}.x")
    return num, slow, after


def test_downstream_nodes_grey_out_while_a_slow_evaluation_catches_up(make_window, qtbot):
    w = make_window()
    s = w.scene
    num, slow, after = _slow_chain(s, 0.05)
    assert w.wait_for_evaluation()
    assert s.node_items[after].state.status == "ok"
    s.edit_param(slow, "seconds", 1.5)
    qtbot.waitUntil(lambda: s.node_items[after].state.status == "stale", timeout=1400)
    assert s.node_items[num].state.status == "ok"          # upstream of the change: untouched
    assert w.wait_for_evaluation()
    assert s.node_items[after].state.status == "ok"


def test_a_node_greys_out_only_once_its_change_has_waited_the_stale_delay(make_window, qtbot):
    """Grasshopper's way: a node changed while the studio evaluates shows ``stale`` only when it has waited
    STALE_DELAY_MS since its own change, not when an older change's delay ends."""
    from gui.qt_main_window import STALE_DELAY_MS

    w = make_window()
    s = w.scene
    num, slow, after = _slow_chain(s, 0.02)
    num2 = s.add_node("demo.number", (0, 250))
    after2 = s.add_node("demo.scale", (250, 250))
    s.link(f"{num2}.value", f"{after2}.x")
    assert w.wait_for_evaluation()
    s.edit_param(slow, "seconds", 1.2)               # a long evaluation: ``after`` waits for it
    qtbot.wait(STALE_DELAY_MS // 3)
    s.edit_param(num2, "value", 3.0)                 # evaluated once it ends: ``after2`` waits too, from now
    qtbot.waitUntil(lambda: s.node_items[after].state.status == "stale", timeout=STALE_DELAY_MS + 1000)
    assert s.node_items[after2].state.status == "ok"         # its own delay has not passed yet
    qtbot.waitUntil(lambda: s.node_items[after2].state.status == "stale", timeout=STALE_DELAY_MS + 1000)
    assert w.wait_for_evaluation()
    assert {s.node_items[n].state.status for n in (num, slow, after, num2, after2)} == {"ok"}


def test_a_stream_of_short_evaluations_shows_no_stale_state(make_window, qtbot):
    """Edits a few tens of milliseconds apart, each evaluated at once (a slider, a drag): the downstream
    nodes never flash ``stale`` between two of their states."""
    w = make_window()
    s = w.scene
    num, slow, after = _slow_chain(s, 0.04)
    assert w.wait_for_evaluation()
    shown = []
    for n in (slow, after):
        item = s.node_items[n]
        set_state = item.set_state
        item.set_state = lambda state, set_state=set_state, n=n: (shown.append((n, state.status)), set_state(state))
    for k in range(12):                               # ~0.7 s of edits, each evaluated in ~45 ms
        s.edit_param(num, "value", float(k))
        qtbot.wait(60)
    assert w.wait_for_evaluation()
    assert shown and all(status == "ok" for _, status in shown), shown


def _body_colour(scene, item):
    """The colour drawn at an empty spot of a node's body (right end of its footer)."""
    from PySide6.QtCore import QPointF, QRectF
    from PySide6.QtGui import QImage, QPainter

    at = item.mapToScene(QPointF(item.width - 12, item.height - 5))
    img = QImage(8, 8, QImage.Format_ARGB32)
    img.fill(0)
    p = QPainter(img)
    scene.render(p, QRectF(0, 0, 8, 8), QRectF(at.x() - 4, at.y() - 4, 8, 8))
    p.end()
    return img.pixelColor(4, 4)


def test_error_and_warning_nodes_are_washed_in_their_colour_even_when_selected(make_window):
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    boom = s.add_node("test.boom", (300, 0))
    s.link(f"{num}.value", f"{boom}.x")
    assert w.wait_for_evaluation()
    item = s.node_items[boom]
    ok = _body_colour(s, item)
    assert abs(ok.red() - ok.blue()) < 12                   # ok: the neutral grey body

    s.edit_param(num, "value", 5.0)
    assert w.wait_for_evaluation() and item.state.status == "error"
    s.select_nodes([boom])
    err = _body_colour(s, item)
    assert err.red() - max(err.green(), err.blue()) > 25     # unmistakably red, selection outline or not

    s.edit_param(num, "value", 0.5)
    assert w.wait_for_evaluation() and item.state.status == "ok"
    back = _body_colour(s, item)
    assert abs(back.red() - back.blue()) < 12

    # a node just dropped in, its required input not yet wired: an error, shown by its border, not washed
    fresh = s.add_node("demo.scale", (0, 300))
    assert w.wait_for_evaluation() and s.node_items[fresh].state.status == "error"
    assert s.node_items[fresh].waiting_for_input()
    plain = _body_colour(s, s.node_items[fresh])
    assert abs(plain.red() - plain.blue()) < 12


def test_first_nodes_come_before_the_rest_which_the_next_request_supersedes(qapp, registry):
    """``request(first=...)``: the named nodes are evaluated alone and reported; the rest follows, is
    cancelled (stale, not failed) by the next such request, and the last one's rest finishes like a
    normal evaluation of everything."""
    from graph_engine.evaluate import Evaluator
    from graph_engine.graph import Graph
    from gui.qt_evaluation import QtEvaluation, process_events_while

    g = Graph(registry)
    num, slow, after = g.add_node("demo.number"), g.add_node("test.slow"), g.add_node("demo.scale")
    g.set_param(slow, "seconds", 0.6)
    g.link(f"{num}.value", f"{slow}.x")
    g.link(f"{slow}.value", f"{after}.x")
    ev = QtEvaluation(g)
    ends = []
    ev.finished.connect(lambda states: ends.append({n: s.status for n, s in states.items()}))
    try:
        g.set_param(num, "value", 1.0)
        ev.request(first=[num])
        assert process_events_while(lambda: not ends, 30)
        assert ends[0] == {num: "ok", slow: "stale", after: "stale"}   # the first node alone, reported at once
        assert ev.values(num)["value"] == 1.0 and ev.busy                # ... while the rest runs
        process_events_while(lambda: True, 0.15)                         # the rest is inside the slow node
        assert len(ends) == 1
        g.set_param(num, "value", 2.0)
        ev.request(first=[num])                                          # the next step supersedes that rest
        assert ev.wait(30)
        assert ends[1] == {num: "ok", slow: "stale", after: "stale"}    # cancelled: stale, never failed
        assert ends[2] == {num: "ok", slow: "stale", after: "stale"}    # the new first node
        assert ends[3] == {num: "ok", slow: "ok", after: "ok"}          # and its rest, to the end
        assert len(ends) == 4 and not ev.last_cancelled                  # superseded is not "cancelled"
        assert ev.evaluator.compute_counts[slow] == 1                    # the superseded compute did not finish

        fresh = Evaluator(g)                                             # the same as evaluating it all at once
        states = fresh.evaluate()
        for node in (num, slow, after):
            assert ev.state(node).status == states[node].status == "ok"
            assert ev.values(node) == fresh.values(node)
        assert ev.values(after)["value"] == fresh.values(after)["value"] != 0
    finally:
        ev.shutdown()


def test_a_plain_request_during_the_first_nodes_carries_their_rest(qapp, registry):
    from graph_engine.graph import Graph
    from gui.qt_evaluation import QtEvaluation

    g = Graph(registry)
    num, slow = g.add_node("demo.number"), g.add_node("test.slow")
    g.set_param(slow, "seconds", 0.05)
    g.link(f"{num}.value", f"{slow}.x")
    ev = QtEvaluation(g)
    try:
        ev.request(first=[num])
        ev.request()            # waits: when it starts it does the rest too, in one evaluation
        assert ev.wait(30)
        assert ev.evaluations == 2 and ev.state(slow).status == "ok"
        assert ev.cancel() is False and not ev.busy
    finally:
        ev.shutdown()


class _Cycle:
    def __init__(self):
        self.me = self


def _collections_by_thread(run):
    """Run ``run()`` and return the names of the threads Python's cycle collector ran on meanwhile."""
    import gc
    import threading

    threads = []

    def note(phase, info):
        if phase == "start":
            threads.append(threading.current_thread().name)

    gc.callbacks.append(note)
    try:
        run()
    finally:
        gc.callbacks.remove(note)
    return threads


def _cycles_on_a_worker(events: bool = True):
    """A worker thread makes reference cycles; the GUI thread meanwhile runs the event loop (``events``) or waits."""
    import threading

    def work():
        for _ in range(50_000):  # far over the collector's first threshold
            _Cycle()

    t = threading.Thread(target=work, name="cycle-maker")
    t.start()
    while t.is_alive():
        t.join(0.01)
        if events:
            QApplication.processEvents()


def test_reference_cycles_are_collected_on_the_gui_thread_only_while_the_studio_is_open(make_window):
    import gc

    assert gc.isenabled()
    # negative control: without the studio, a worker that makes cycles collects them itself.  The GUI thread
    # waits meanwhile, the garbage of earlier tests collected first: a collection of its own (Qt objects'
    # finalizers release the interpreter) would hold off the worker's, which Python skips while one runs
    gc.collect()
    assert "cycle-maker" in _collections_by_thread(lambda: _cycles_on_a_worker(events=False))
    w = make_window()
    assert not gc.isenabled()
    seen = _collections_by_thread(_cycles_on_a_worker)
    assert "cycle-maker" not in seen
    # ... the GUI thread collects them instead, as the event loop runs
    seen += _collections_by_thread(lambda: QTest.qWait(3 * GC_INTERVAL_MS))
    assert seen and set(seen) == {threading.main_thread().name}
    # and an evaluation's worker never collects either
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    slow = s.add_node("test.slow", (250, 0))
    s.link(f"{num}.value", f"{slow}.x")

    def evaluate():
        for k in range(5):
            s.edit_param(num, "value", float(k))
            assert w.wait_for_evaluation()

    assert set(_collections_by_thread(evaluate)) <= {threading.main_thread().name}
    w.close()
    assert gc.isenabled()   # the last window closed: automatic collection is back


def test_nothing_is_emitted_from_the_worker_after_shutdown(qapp, registry):
    from graph_engine.graph import Graph
    from gui.qt_evaluation import QtEvaluation

    g = Graph(registry)
    slow = g.add_node("test.slow", params={"seconds": 0.05})
    ev = QtEvaluation(g)
    got = []
    ev.node_state.connect(lambda node_id, state: got.append(node_id))
    ev.request([slow])

    def report_from_a_worker():  # what the engine's worker does as a node ends
        t = threading.Thread(target=lambda: ev._relay_state(slow, None))
        t.start()
        t.join()
        QApplication.processEvents()

    report_from_a_worker()
    assert got == [slow]            # negative control: delivered while the evaluation runs
    assert ev.shutdown()
    got.clear()
    report_from_a_worker()          # a report still on its way as shutdown() returns ...
    QApplication.processEvents()
    assert got == []                # ... is dropped: the window (and this QObject) may be gone


def test_progress_is_shown_with_the_node_states_in_one_repaint(make_window, qtbot):
    """A burst of progress events sets the bar once, with the buffered node states (a progress bar
    repaints itself at once at every value: each repaint of the window costs a composition)."""
    w = make_window()
    bar = w.progress_bar
    bar.setVisible(True)
    repaints = []

    class PaintCounter(QObject):
        def eventFilter(self, obj, event):
            if event.type() == event.Type.Paint:
                repaints.append(time.perf_counter())
            return False

    counter = PaintCounter()
    bar.installEventFilter(counter)
    qtbot.waitUntil(lambda: not w._state_timer.isActive(), timeout=3000)
    QApplication.processEvents()
    repaints.clear()
    for done in range(1, 6):
        w.evaluation.progress.emit(done, 5, f"n{done}")
    assert bar.value() != 5 and not repaints          # nothing painted by the events themselves
    qtbot.waitUntil(lambda: bar.value() == 5, timeout=3000)
    assert bar.maximum() == 5 and bar.format() == "5/5  n5"
    QApplication.processEvents()
    assert len(repaints) <= 1
    bar.removeEventFilter(counter)


def test_an_edits_evaluation_starts_once_the_edit_has_returned_and_before_the_window_repaints(make_window):
    """The worker does not share the interpreter with the edit's own handlers (the undo stack, the
    widgets, the canvas) and does not wait for the window's repaint either."""
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    slow = s.add_node("test.slow", (250, 0))
    s.edit_param(slow, "seconds", 0.05)
    s.link(f"{num}.value", f"{slow}.x")
    assert w.wait_for_evaluation()
    QApplication.processEvents()
    log = []

    class Repaints(QObject):
        def eventFilter(self, obj, event):
            if event.type() in (event.Type.UpdateRequest, event.Type.Paint):
                log.append("repaint")
            return False

    watcher = Repaints()
    QApplication.instance().installEventFilter(watcher)
    w.evaluation.started.connect(lambda: log.append("started"))
    try:
        s.node_items[num].editors["value"].spin.setValue(3.0)   # the edit and its handlers
        assert "started" not in log
        QApplication.processEvents()
    finally:
        QApplication.instance().removeEventFilter(watcher)
    assert "started" in log and "repaint" in log
    assert log.index("started") < log.index("repaint"), log
    assert w.wait_for_evaluation()
    assert w.evaluation.values(slow)["value"] == 4.0


def test_a_frame_whose_previews_came_during_the_evaluation_is_drawn_before_the_states_show(make_window, qtbot):
    """The previewed net is built while a slow node evaluates after it: when the evaluation ends the
    frame renders at once, and the nodes' states (a repaint of the canvas and the inspector) follow it."""
    w = make_window(viewport=True)
    s = w.scene
    net = s.add_node("net.thomsen", (0, 0))
    s.edit_param(net, "u_count", 30)
    s.edit_param(net, "v_count", 30)
    slow = s.add_node("test.slow", (0, 250))
    s.edit_param(slow, "seconds", 0.3)
    s.toggle_flag(slow, "preview")
    assert w.wait_for_evaluation()
    qtbot.wait(600)                                     # the first frames (and their refinement) are done
    vp = w.viewport
    log = []
    vp.rendered.connect(lambda: log.append("rendered"))
    w.evaluation_done.connect(lambda: log.append("states"))
    w.previews.ready.connect(lambda node_id, _p: log.append(f"preview {node_id}"))
    renders = vp.render_count
    s.edit_param(net, "alpha", 0.55)
    qtbot.waitUntil(lambda: "states" in log, timeout=10000)
    assert log[0] == f"preview {net}", log                  # in while the slow node still ran
    assert log.index("rendered") < log.index("states"), log
    assert vp.render_count - renders == 1                   # one frame for the edit


def test_the_workers_reports_of_a_burst_wake_the_gui_thread_once_in_order(qapp, registry):
    from PySide6.QtCore import Qt

    from graph_engine.graph import Graph
    from gui.qt_evaluation import QtEvaluation

    g = Graph(registry)
    slow = g.add_node("test.slow", params={"seconds": 0.3})
    ev = QtEvaluation(g)
    got = []
    ev.node_state.connect(lambda node_id, state: got.append(("state", node_id)))
    ev.progress.connect(lambda done, total, node_id: got.append(("progress", done)))
    posted = []
    ev._reports_relay.connect(lambda: posted.append(threading.get_ident()), Qt.DirectConnection)
    ev.request([slow])
    QApplication.processEvents()
    got.clear()
    posted.clear()

    def burst():  # three nodes ending close together, as the engine's worker reports them
        for k in range(3):
            ev._relay_state(f"n{k}", None)
            ev._relay_progress(k + 1, 3, f"n{k}")

    t = threading.Thread(target=burst)
    t.start()
    t.join()
    assert got == [] and len(posted) == 1           # one queued call for the six reports, none delivered yet
    QApplication.processEvents()
    assert got == [("state", "n0"), ("progress", 1), ("state", "n1"), ("progress", 2),
                   ("state", "n2"), ("progress", 3)]
    t = threading.Thread(target=lambda: ev._relay_state("n3", None))
    t.start()
    t.join()
    QApplication.processEvents()
    assert got[-1] == ("state", "n3") and len(posted) == 2   # the next report posts again
    assert ev.wait()
    assert ev.shutdown()
