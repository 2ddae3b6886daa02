"""Shaping a fit by hand: drag a vertex of a construct.fit net in the 3D view (offscreen image back end).

The drag is driven through the view widget's own mouse events, at the projected
screen position of a vertex, as a user's mouse would."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication

from gui.qt_vertex_drag import PICK_RADIUS_PX, marker_grid, with_pin
from nodes.geometry.analysis import smoothness

pytestmark = pytest.mark.gui

REPO = Path(__file__).resolve().parents[2]
VERTEX = (8, 6)


def wait_eval(window, timeout=60.0):
    assert window.wait_for_evaluation(timeout), "evaluation did not finish"


def send(widget, kind, x, y, button=Qt.MouseButton.LeftButton):
    types = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
             "release": QEvent.Type.MouseButtonRelease}
    held = Qt.MouseButton.NoButton if kind == "release" else button
    pos = QPointF(x, y)
    which = Qt.MouseButton.NoButton if kind == "move" else button
    event = QMouseEvent(types[kind], pos, widget.mapToGlobal(pos), which, held, Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(widget, event)


@pytest.fixture
def fit_window(make_window):
    w = make_window(viewport=True, size=(1300, 850))
    assert w.open_file(REPO / "examples" / "fit_roof.json")
    wait_eval(w, 60)
    w.scene.select_nodes(["fit"])
    w.vertex_drag.set_enabled(True)
    QApplication.processEvents()
    return w


def certificates_ok(f) -> bool:
    return max(smoothness(f).values()) <= 1e-9


def test_pure_helpers():
    assert with_pin([[1, 1, 0.0, 0.0, 0.0]], 1, 1, (1, 2, 3)) == [[1, 1, 1.0, 2.0, 3.0]]
    grid = marker_grid(1000, 1000, 5000)
    assert len(grid) <= 5000 and {0, 999} <= set(grid[:, 0]) and {0, 999} <= set(grid[:, 1])
    assert len(marker_grid(17, 13, 5000)) == 17 * 13


def test_drag_a_vertex_pins_it_refits_smoothly_and_undoes_in_one_step(fit_window):
    w = fit_window
    vp, drag, view = w.viewport, w.vertex_drag, w.viewport.view_widget
    net0 = np.array(w.evaluation.values("fit")["net"].points)
    assert certificates_ok(net0)
    assert len(vp.markers()["vertices"]) == net0.shape[0] * net0.shape[1]  # every vertex offered
    assert "pins" not in vp.markers()
    old_pins = list(w.graph.node("fit").params["pins"])
    p = net0[VERTEX]
    x, y = vp.project(p)[0]
    assert 0 < x < view.width() and 0 < y < view.height()
    camera = vp.camera_state()
    undo_count = w.undo_stack.count()

    send(view, "press", x + 2, y - 1)   # a couple of pixels off: the vertex is still the nearest
    assert drag.drag is not None and (drag.drag.i, drag.drag.j) == VERTEX
    for k in range(1, 6):
        send(view, "move", x + 2, y - 1 - 4 * k)   # up the screen, 20 px in 5 steps
    send(view, "release", x + 2, y - 21)
    assert drag.drag is None
    assert vp.camera_state() == camera                 # the camera never saw the drag
    assert w.undo_stack.count() == undo_count + 1      # one undo step for the whole drag

    pins = w.graph.node("fit").params["pins"]
    assert len(pins) == 1 and pins[0][:2] == list(VERTEX)
    target = np.array(pins[0][2:])
    assert np.allclose(target, vp.on_view_plane(x, y - 20, p), atol=1e-9)
    # the pin lies where the mouse let go, in the plane through the vertex parallel to the view
    normal = np.asarray(vp.plotter.camera.GetDirectionOfProjection())
    assert abs((target - p) @ normal) < 1e-9 * np.linalg.norm(p)
    assert np.allclose(vp.project(target)[0], (x, y - 20), atol=1e-6)
    assert np.allclose(vp.markers()["pins"], [target])

    wait_eval(w, 60)
    net1 = np.array(w.evaluation.values("fit")["net"].points)
    moved = np.linalg.norm(target - p)
    assert moved > 1e-3 * np.ptp(net0.reshape(-1, 3), axis=0).max()
    assert np.linalg.norm(net1[VERTEX] - target) < 0.1 * moved    # the vertex followed the drag
    assert certificates_ok(net1)                                  # and the net stays smooth
    bent = net1.copy()
    bent[VERTEX] += 0.02 * moved * normal                          # negative control: a kink fails
    assert not certificates_ok(bent)
    assert np.allclose(vp.markers()["vertices"][VERTEX[0] * net1.shape[1] + VERTEX[1]], net1[VERTEX])

    w.undo_stack.undo()
    assert w.graph.node("fit").params["pins"] == old_pins
    wait_eval(w, 60)
    net2 = np.array(w.evaluation.values("fit")["net"].points)
    assert np.linalg.norm(net2[VERTEX] - p) < 0.1 * moved
    assert "pins" not in vp.markers()

    # a second drag of the same vertex replaces its pin, and is its own undo step
    x1, y1 = vp.project(net2[VERTEX])[0]
    send(view, "press", x1, y1)
    send(view, "move", x1 + 25, y1)
    send(view, "release", x1 + 25, y1)
    assert w.undo_stack.count() == undo_count + 1 and len(w.graph.node("fit").params["pins"]) == 1
    wait_eval(w, 60)


def test_presses_away_from_the_net_or_with_the_mode_off_go_to_the_camera(fit_window):
    w = fit_window
    vp, drag, view = w.viewport, w.vertex_drag, w.viewport.view_widget
    net = np.array(w.evaluation.values("fit")["net"].points)
    screen = vp.project(net.reshape(-1, 3))
    far = np.array([view.width() - 3.0, 3.0])
    assert np.linalg.norm(screen - far, axis=1).min() > PICK_RADIUS_PX
    assert drag.mouse_event("press", *far, Qt.MouseButton.LeftButton) is False   # orbit as usual
    x, y = vp.project(net[VERTEX])[0]
    assert drag.mouse_event("press", x, y, Qt.MouseButton.RightButton) is False
    drag.set_enabled(False)
    assert "vertices" not in vp.markers()
    assert drag.mouse_event("press", x, y, Qt.MouseButton.LeftButton) is False
    drag.set_enabled(True)
    w.scene.select_nodes(["mesh"])          # not a fit: nothing offered
    QApplication.processEvents()
    assert drag.node_id is None and "vertices" not in vp.markers()
    assert drag.mouse_event("press", x, y, Qt.MouseButton.LeftButton) is False
    # the camera still orbits with the mode on
    camera = vp.camera_state()
    send(view, "press", *far)
    send(view, "move", far[0] - 30, far[1] + 10)
    send(view, "release", far[0] - 30, far[1] + 10)
    assert vp.camera_state() != camera


def test_the_key_toggles_the_mode(fit_window, qtbot):
    w = fit_window
    act = w.viewport.actions_by_name["drag"]
    assert act.shortcut().toString() == "G" and "Drag Vertices" in w.shortcut_text()
    w.activateWindow()
    w.editor.setFocus()
    qtbot.keyClick(w.editor, Qt.Key.Key_G)          # typed on the canvas
    assert not w.vertex_drag.enabled and "vertices" not in w.viewport.markers()
    qtbot.keyClick(w.editor, Qt.Key.Key_G)
    assert w.vertex_drag.enabled and "vertices" in w.viewport.markers()


def test_a_drag_step_shows_the_fit_first_and_the_release_ends_as_a_normal_evaluation(fit_window):
    """Each step evaluates the fit alone first (its net goes to the viewport before the nodes
    downstream of it finish); a faster next step cancels the downstream follow-up, which stays
    stale, never failed; after the release everything is as a normal evaluation leaves it."""
    from graph_engine.evaluate import Evaluator, value_key
    from gui.qt_evaluation import process_events_while

    w = fit_window
    vp, view = w.viewport, w.viewport.view_widget
    downstream = ("mesh", "panels", "smooth")
    # a downstream that lasts (a fine tessellation), so the fit's preview surely comes before its end
    assert w.scene.edit_param("mesh", "samples", 48)
    wait_eval(w, 60)
    # the frames of that evaluation drawn (its last one, and the anti-aliased one after it): the drag starts idle
    assert process_events_while(lambda: vp._timer.isActive() or vp._refine_timer.isActive(), 10)
    ends = []
    w.evaluation.finished.connect(lambda states: ends.append({n: s.status for n, s in states.items()}))
    net0 = np.array(w.evaluation.values("fit")["net"].points)
    x, y = vp.project(net0[VERTEX])[0]
    send(view, "press", x, y)
    renders = vp.render_count
    send(view, "move", x, y - 6)
    assert w.evaluation.busy and not w._eval_timer.isActive()    # the step's evaluation began at once
    assert process_events_while(lambda: not ends, 60)
    assert vp.render_count == renders          # no frame took a CPU from the fit's solve: the pin waits for its net
    first = ends[0]
    assert first["fit"] in ("ok", "warning") and all(first[n] == "stale" for n in downstream)  # (a live step)
    net1 = np.array(w.evaluation.values("fit")["net"].points)
    assert not np.allclose(net1[VERTEX], net0[VERTEX])
    assert process_events_while(lambda: not any(                    # the new net in the viewport's data ...
        np.min(np.linalg.norm(np.asarray(d.points) - net1[VERTEX], axis=1)) < 1e-9
        for d in vp.actors_for("fit").values() if getattr(d, "n_points", 0)), 30)
    assert len(ends) == 1 and w.evaluation.busy                     # ... before the downstream is done
    assert process_events_while(lambda: vp.render_count == renders, 5)   # and drawn at once, with the pin
    assert np.allclose(vp.markers()["pins"], [w.graph.node("fit").params["pins"][0][2:]])
    send(view, "move", x, y - 12)                                   # the next step supersedes that follow-up
    send(view, "release", x, y - 12)
    wait_eval(w, 60)
    assert len(ends) >= 3
    for states in ends:                                             # nothing failed on the way
        assert set(states.values()) <= {"ok", "warning", "stale"}, states
    assert all(w.scene.node_items[n].state.status in ("ok", "warning") for n in ("fit", *downstream))
    assert w.messages.rows() == [] or all(r[1] == "warning" for r in w.messages.rows())

    # the final state is that of one evaluation of everything (the fit's result taken from the cache)
    fresh = Evaluator(w.graph, cache=w.evaluation.evaluator.cache)
    states = fresh.evaluate()
    assert "fit" not in fresh.compute_counts                        # the same fit result ...
    for node in w.graph.node_ids():
        assert w.evaluation.evaluator.state(node).status == states[node].status, node
        if states[node].ok:
            mine, theirs = w.evaluation.values(node), fresh.values(node)
            assert {k: value_key(v) for k, v in mine.items()} == {k: value_key(v) for k, v in theirs.items()}, node


def test_the_moves_are_live_steps_and_the_release_converges_in_the_same_undo_step(fit_window, tmp_path):
    """During the drag the fit's live_iterations is on (each step bounded, the node says it follows the drag);
    the release sets it back in the same undo step: the fit converges, the saved file has it off, and undo
    restores the pins and the live setting together."""
    import json

    from gui.qt_vertex_drag import LIVE_ITERATIONS

    w = fit_window
    vp, view = w.viewport, w.viewport.view_widget
    params = w.graph.node("fit").params
    old_pins, undo_count = list(params["pins"]), w.undo_stack.count()
    assert params["live_iterations"] == 0
    x, y = vp.project(np.array(w.evaluation.values("fit")["net"].points)[VERTEX])[0]
    send(view, "press", x, y)
    send(view, "move", x + 40, y - 40)    # a fast mouse: more than a live step's iterations would converge
    assert w.graph.node("fit").params["live_iterations"] == LIVE_ITERATIONS
    wait_eval(w, 60)
    state = w.evaluation.evaluator.state("fit")
    assert w.evaluation.values("fit")["iterations"] <= LIVE_ITERATIONS
    assert certificates_ok(np.array(w.evaluation.values("fit")["net"].points))
    assert state.status == "warning" and any("following the drag" in m for m in state.messages), state
    send(view, "move", x + 40, y - 44)
    send(view, "release", x + 40, y - 44)
    assert w.graph.node("fit").params["live_iterations"] == 0
    assert w.undo_stack.count() == undo_count + 1
    wait_eval(w, 60)
    state = w.evaluation.evaluator.state("fit")
    assert not any("following the drag" in m for m in state.messages)
    assert certificates_ok(np.array(w.evaluation.values("fit")["net"].points))
    path = tmp_path / "dragged.json"
    assert w.save_as(path)
    saved = next(n for n in json.loads(path.read_text())["nodes"] if n["id"] == "fit")
    assert saved["params"].get("live_iterations", 0) == 0 and len(saved["params"]["pins"]) == 1
    w.undo_stack.undo()
    assert w.graph.node("fit").params["pins"] == old_pins and w.graph.node("fit").params["live_iterations"] == 0
    w.undo_stack.redo()
    assert len(w.graph.node("fit").params["pins"]) == 1 and w.graph.node("fit").params["live_iterations"] == 0
    wait_eval(w, 60)


def test_the_first_step_of_a_drag_is_one_live_solve(fit_window, monkeypatch):
    """The first move sets the pin and live_iterations together: the fit computes once, live, with the pin (not a
    full solve for the pin, then the live one waiting behind it), and its net is delivered to the view once."""
    import nodes.geometry.fit as kernel
    from gui.qt_vertex_drag import LIVE_ITERATIONS

    w = fit_window
    vp, view = w.viewport, w.viewport.view_widget
    computes, delivered = [], []
    fit = kernel.fit

    def counted(*a, **kw):
        computes.append((kw.get("live_iterations"), len(kw.get("pins"))))
        return fit(*a, **kw)

    monkeypatch.setattr(kernel, "fit", counted)
    show = vp.show_visuals

    def shown(node_id, *a, **k):
        delivered.append(node_id)
        return show(node_id, *a, **k)

    monkeypatch.setattr(vp, "show_visuals", shown)
    x, y = vp.project(np.array(w.evaluation.values("fit")["net"].points)[VERTEX])[0]
    send(view, "press", x, y)
    send(view, "move", x + 10, y - 10)
    wait_eval(w, 60)
    assert computes == [(LIVE_ITERATIONS, 1)], computes
    assert delivered.count("fit") == 1, delivered
    send(view, "move", x + 10, y - 14)
    wait_eval(w, 60)
    assert computes == [(LIVE_ITERATIONS, 1)] * 2, computes
    send(view, "release", x + 10, y - 14)
    wait_eval(w, 60)
    assert computes[-1] == (0, 1) and len(computes) == 3, computes
    assert w.graph.node("fit").params["live_iterations"] == 0


def test_the_plots_follow_a_drag_when_it_ends(make_window):
    """While a vertex is dragged the plots wait (their paint would share the CPUs and the interpreter with the
    next step's fit), at most BUSY_DEFER_MS at a time; the release shows the last net in them."""
    from gui.qt_evaluation import process_events_while

    w = make_window(viewport=True, plots=True, size=(1300, 850))
    assert w.open_file(REPO / "examples" / "fit_roof.json")
    wait_eval(w, 60)
    w.scene.select_nodes(["fit"])
    w.vertex_drag.set_enabled(True)
    QApplication.processEvents()
    w.plots._defer_timer.setInterval(60_000)       # (no overdue showing within this test)
    plotted = lambda: np.array(w.plots.items_for("fit")[0].getData()[0])   # noqa: E731
    assert w.plots.items_for("fit")
    before = plotted()
    vp, view = w.viewport, w.viewport.view_widget
    x, y = vp.project(np.array(w.evaluation.values("fit")["net"].points)[VERTEX])[0]
    send(view, "press", x, y)
    for k in (1, 2):
        send(view, "move", x, y - 6 * k)
        assert process_events_while(lambda: w.evaluation.busy or w.previews.busy, 60)
        QApplication.processEvents()
        assert w.plots.busy and w.plots.pending     # the step's curves wait for the drag's end
        assert np.array_equal(plotted(), before, equal_nan=True)
    send(view, "release", x, y - 12)
    wait_eval(w, 60)
    assert not w.plots.busy and not w.plots.pending
    after = plotted()
    assert after.shape != before.shape or not np.allclose(after, before, equal_nan=True)
