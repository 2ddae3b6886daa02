"""Previews at scale: built off the GUI thread within a budget, decimated and said so; hidden docks do
no work; selection renders nothing by itself; the camera frames the design surface; construction
geometry and exact fields; plots in place; no nested event loops; cancel leaves nodes stale."""
from __future__ import annotations

import time

import numpy as np
import pytest
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from gui.qt_main_window import examples_dir

pytestmark = pytest.mark.gui


def _surface(w, count=17):
    s = w.scene
    n = s.add_node("net.thomsen", (0, 0))
    s.edit_param(n, "u_count", count)
    s.edit_param(n, "v_count", count)
    f = s.add_node("transform.lelievre", (300, 0))
    s.link(f"{n}.net", f"{f}.normals")
    return n, f


def test_a_large_net_is_drawn_decimated_within_the_budget_and_the_node_says_so(make_window):
    w = make_window(viewport=True, plots=True)
    w.set_preview_budget(40_000)
    n, f = _surface(w, 301)
    assert w.wait_for_evaluation(120)
    budget = w.previews.node_budget(len(w._preview_tokens))
    for node in (n, f):
        shown = w.viewport.actors_for(node)
        assert shown and all(ds.n_points <= budget for ds in shown.values())
    assert w.evaluation.values(f)["net"].points.shape == (301, 301, 3)      # the value keeps every vertex
    note = w.scene.node_items[f].preview_note
    assert note and "of 301 × 301" in note
    w.scene.select_nodes([f])
    assert "of 301 × 301" in w.inspector._note_label.text()
    # within the budget: no note (the negative control); frames however long they take
    w.set_frame_limited(False)
    w.set_preview_budget(2_000_000)
    assert w.wait_for_evaluation(120)
    assert w.viewport.actors_for(f)["net"].n_points == 301 * 301
    assert "of 301 × 301 (every" not in (w.scene.node_items[f].preview_note or "")   # every vertex drawn


def test_previews_are_sized_to_what_a_frame_may_draw_here(make_window, qtbot):
    from gui.qt_viewport import FRAME_TIME_LIMIT_S, MIN_FRAME_BUDGET

    w = make_window(viewport=True, plots=True)
    cost = w.viewport.render_cost
    qtbot.waitUntil(lambda: cost.calibrated, timeout=5000)   # measured as the viewport opened
    assert cost.per_vertex > 0 and cost.fixed >= 0
    # a machine that draws 1e6 vertices a second over 10 ms a frame: 25 000 vertices fit a frame
    cost.fixed, cost.fxaa, cost.per_vertex, cost.scale = 0.010, 0.010, 1e-6, 1.0
    cost.observe = lambda *a, **k: None                   # the model stays as set
    fits = int(round((FRAME_TIME_LIMIT_S - 0.010) / 1e-6)) // 500 * 500
    assert w.viewport.frame_budget() == max(MIN_FRAME_BUDGET, fits)
    w.set_preview_budget(2_000_000)
    assert w.scene_budget() == max(MIN_FRAME_BUDGET, fits)
    n, f = _surface(w, 301)
    assert w.wait_for_evaluation(120)
    budgets = w.preview_budgets()
    assert sum(budgets.values()) <= w.scene_budget()
    assert w.viewport.actors_for(f)["net"].n_points <= budgets[f]
    assert "of 301 × 301" in w.scene.node_items[f].preview_note
    # a slower machine: fewer vertices, down to the least the view is given
    cost.scale = 100.0
    assert w.viewport.frame_budget() == MIN_FRAME_BUDGET
    assert not w.viewport.antialias_affordable()           # an anti-aliased frame would be too slow: plain
    # Keep Frames Fast off: the Preview Budget alone (the negative control)
    w.set_frame_limited(False)
    assert w.scene_budget() == 2_000_000
    assert w.wait_for_evaluation(120)
    assert w.viewport.actors_for(f)["net"].n_points == 301 * 301
    assert w.settings.value("keepFramesFast") == "false"


def test_a_frame_too_slow_for_anti_aliasing_stays_plain(make_window, qtbot):
    w = make_window(viewport=True)
    _surface(w)
    assert w.wait_for_evaluation()
    vp = w.viewport
    cost = vp.render_cost
    assert cost.calibrated
    cost.observe = lambda *a, **k: None
    cost.fixed, cost.fxaa, cost.per_vertex, cost.scale = 0.001, 1.0, 1e-9, 1.0   # FXAA: a second a frame
    vp._last_render = -1.0
    vp.render()
    assert not vp.plotter.renderer.GetUseFXAA()
    cost.fxaa = 0.0                                                             # free: the frame is smooth
    vp._last_render = -1.0
    vp.render()
    assert vp.plotter.renderer.GetUseFXAA()


def test_a_hidden_viewport_and_plot_dock_do_no_work_and_catch_up_when_shown(make_window, qtbot):
    w = make_window(viewport=True, plots=True)
    n, f = _surface(w)
    assert w.wait_for_evaluation()
    w.viewport_dock.hide()
    w.plots_dock.hide()
    QApplication.processEvents()
    built, renders, vtk = w.previews.built, w.viewport.render_count, w.viewport.vtk_renders
    plotted = w.plots.items_for(f)[0].xData.copy()
    w.scene.edit_param(n, "alpha", 0.9)
    assert w.wait_for_evaluation()
    qtbot.wait(100)
    assert w.previews.built == built                                        # nothing built ...
    assert (w.viewport.render_count, w.viewport.vtk_renders) == (renders, vtk)   # ... nothing rendered
    assert np.array_equal(w.plots.items_for(f)[0].xData, plotted, equal_nan=True)    # the plots untouched
    w.viewport_dock.show()
    w.plots_dock.show()
    assert w.wait_for_evaluation()
    qtbot.waitUntil(lambda: w.viewport.render_count > renders, timeout=5000)
    new = w.evaluation.values(f)["net"].points
    shown = w.viewport.actors_for(f)["net"]
    assert np.allclose(shown.points[: len(new.reshape(-1, 3))], new.reshape(-1, 3))   # the latest values
    assert not np.array_equal(w.plots.items_for(f)[0].xData, plotted, equal_nan=True)


def test_selection_renders_nothing_by_itself(make_window, qtbot):
    w = make_window(viewport=True)
    n, f = _surface(w)
    num = w.scene.add_node("demo.number", (0, 300))
    assert w.wait_for_evaluation()
    qtbot.wait(600)                                     # the last frames (and their refinement) are done
    vp = w.viewport
    vtk = vp.vtk_renders
    w.scene.select_nodes([num])                         # nothing of it is drawn: no frame at all
    qtbot.wait(400)
    assert vp.vtk_renders == vtk
    w.scene.select_nodes([f])                           # its outline: drawn in the next coalesced frame
    assert vp.vtk_renders == vtk                        # not during the selection itself
    qtbot.wait(600)
    assert vp.vtk_renders - vtk <= 2                    # one frame (and at most its anti-aliased refinement)
    assert vp.highlighted() == {f}


def _bounds(ds):
    b = ds.bounds
    return tuple(float(x) for x in b)


def test_the_camera_frames_the_design_surface_again_after_an_error_emptied_the_view(make_window, qtbot):
    w = make_window(viewport=True)
    assert w.open_example(examples_dir() / "thomsen.json")
    assert w.wait_for_evaluation(120)
    vp = w.viewport
    assert w.design_nodes()[0] == "surface"
    assert vp.in_view(_bounds(vp.actors_for("surface")["net"]), 0.01)
    # the user zooms in: a later edit keeps their camera
    vp._on_user_camera()
    vp.plotter.camera.Zoom(3.0)
    cam = vp.camera_state()
    w.scene.edit_param("normals", "alpha", 0.7)
    assert w.wait_for_evaluation(120)
    assert vp.camera_state() == cam
    # an error empties the view; the surface that comes back (larger now) is framed, not overflowing
    w.scene.edit_param("normals", "v_min", -800.0)
    assert w.wait_for_evaluation(120)
    assert w.evaluation.state("normals").status == "error" and not vp.node_ids()
    w.scene.edit_param("normals", "v_min", -2.0)  # one edit: one evaluation brings it back
    assert w.wait_for_evaluation(120)
    assert vp.in_view(_bounds(vp.actors_for("surface")["net"]), 0.01)
    assert vp.camera_state() != cam
    # Zoom Extents frames everything shown
    vp.plotter.camera.Zoom(4.0)
    w.zoom_extents_action.trigger()
    assert vp.in_view(_bounds(vp.actors_for("surface")["net"]), 0.0)


def test_construction_geometry_that_would_dwarf_the_design_is_hidden_and_the_node_says_so(make_window):
    w = make_window(viewport=True)
    assert w.open_example(examples_dir() / "enneper.json")
    assert w.wait_for_evaluation(120)
    vp = w.viewport
    assert "normals" in vp.hidden_nodes()                     # the co-normal paraboloid, 2x the Enneper net
    assert "would dwarf" in w.scene.node_items["normals"].preview_note
    item = vp._items["normals"]["net"]
    assert item.visual.construction and item.visual.style["opacity"] < 1 and item.visual.style["line_width"] <= 1
    vp.set_construction_mode("show")
    assert not vp.hidden_nodes() and item.actor.GetVisibility()
    assert w.scene.node_items["normals"].preview_note is None
    vp.set_construction_mode("hide")
    assert "normals" in vp.hidden_nodes() and "surface" not in vp.hidden_nodes()
    labels = [label for label, _ in vp.legend_entries]
    assert "surface" in labels and "normals" not in labels


def test_a_certificate_field_of_an_exact_construction_is_shown_as_exact(make_window):
    w = make_window(viewport=True)
    n, f = _surface(w)
    smooth = w.scene.add_node("analyze.smoothness", (600, 0))
    w.scene.link(f"{f}.net", f"{smooth}.net")
    assert w.wait_for_evaluation()
    item = next(iter(w.viewport._items[smooth].values()))
    assert item.visual.exact is not None and item.visual.exact < 1e-9
    bars = w.viewport.plotter.scalar_bars
    (bar,) = [b for t, b in bars.items() if t.startswith("star")]
    assert "exact" in bar.GetTitle() and bar.GetNumberOfLabels() == 0
    lut = item.actor.mapper.lookup_table
    table = np.asarray([lut.GetTableValue(k)[:3] for k in range(lut.GetNumberOfTableValues())])
    assert np.ptp(table, axis=0).max() < 1e-6


def test_plots_update_their_curves_in_place(make_window):
    w = make_window(plots=True)
    n, f = _surface(w)
    assert w.wait_for_evaluation()
    items = w.plots.items_for(f)
    before = items[0].xData.copy()
    w.scene.edit_param(n, "alpha", 0.8)
    assert w.wait_for_evaluation()
    assert w.plots.items_for(f) == items                      # the same curve objects ...
    assert not np.array_equal(items[0].xData, before, equal_nan=True)  # ... with new points


def test_long_generating_curves_are_plotted_without_vertex_symbols(make_window):
    from gui.qt_plots import MAX_SYMBOLS

    w = make_window(plots=True)
    small = w.scene.add_node("net.thomsen", (0, 0))
    large = w.scene.add_node("net.thomsen", (0, 300))
    w.scene.edit_param(large, "u_count", MAX_SYMBOLS + 50)
    assert w.wait_for_evaluation()
    symbols = {node: [item.opts["symbol"] for item in w.plots.items_for(node) if item.curve_label
                      and item.curve_label.endswith((" u", " v"))] for node in (small, large)}
    assert symbols[small] == ["o", "s"]           # a short polyline shows its vertices
    assert symbols[large][0] is None              # a long one is a line


def _no_nested_loop(call):
    """Run ``call`` and return (result, seconds, whether a timer posted before it fired inside it)."""
    fired = []
    QTimer.singleShot(0, lambda: fired.append(time.perf_counter()))
    t0 = time.perf_counter()
    result = call()
    t1 = time.perf_counter()
    inside = bool(fired) and fired[0] <= t1
    return result, t1 - t0, inside


def test_opening_and_closing_during_an_evaluation_wait_without_an_event_loop(make_window, qtbot):
    w = make_window()
    slow = w.scene.add_node("test.slow", (0, 0))
    w.scene.edit_param(slow, "seconds", 0.8)
    w.evaluate()
    qtbot.waitUntil(lambda: w.evaluation.busy, timeout=3000)
    ok, took, nested = _no_nested_loop(lambda: w.open_example(examples_dir() / "twist.json"))
    assert ok and not nested and took < 1.0                     # the old evaluation is not waited for
    assert w.wait_for_evaluation(60)
    assert set(w.evaluation.states) == set(w.graph.node_ids())  # the new document, not the old one
    slow2 = w.scene.add_node("test.slow", (0, 600))
    w.scene.edit_param(slow2, "seconds", 0.5)
    w.evaluate()
    qtbot.waitUntil(lambda: w.evaluation.busy, timeout=3000)
    _, took, nested = _no_nested_loop(w.evaluation.shutdown)
    assert not nested and took < 5.0


def test_cancel_returns_to_idle_and_leaves_the_cancelled_nodes_stale(make_window, qtbot):
    w = make_window()
    s = w.scene
    num = s.add_node("demo.number", (0, 0))
    slow = s.add_node("test.slow", (250, 0))
    after = s.add_node("demo.scale", (500, 0))
    s.edit_param(slow, "seconds", 0.2)
    s.link(f"{num}.value", f"{slow}.x")
    s.link(f"{slow}.value", f"{after}.x")
    assert w.wait_for_evaluation()
    s.edit_param(slow, "seconds", 30.0)
    qtbot.waitUntil(lambda: w.evaluation.busy, timeout=3000)
    qtbot.wait(200)
    t0 = time.perf_counter()
    w.cancel_action.trigger()                                   # Esc
    qtbot.waitUntil(lambda: not w.evaluation.busy, timeout=3000)
    assert time.perf_counter() - t0 < 1.0
    assert w.evaluation.last_cancelled
    states = w.evaluation.states
    assert states[slow].status == "stale" and states[after].status == "stale"   # not failed
    assert states[num].status == "ok"
    assert w.scene.node_items[slow].shown_status() == "stale"
    assert not any(r[0] in (slow, after) for r in w.messages.rows())
