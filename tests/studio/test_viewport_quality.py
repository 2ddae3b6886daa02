"""Anti-aliasing by the measured cost of a frame: when a frame with FXAA takes longer than a frame may
(FRAME_TIME_LIMIT_S), the view is drawn without it, the still picture too, and its toolbar says so; when it
fits, frames while the view changes are plain and the still picture is anti-aliased. The cost is faked by
a frame that sleeps while FXAA is on (a view too small for software OpenGL to be slow by itself)."""
from __future__ import annotations

import time

import pytest

import gui.qt_viewport as qt_viewport
from nodes.geometry.lelievre import lelievre_net
from nodes.geometry.surface import bilinear_mesh
from nodes.geometry.translational import thomsen_type1
from nodes.types import Mesh

pytestmark = pytest.mark.gui


def _slow_fxaa(vp, monkeypatch, seconds):
    """FXAA frames take ``seconds`` more (the returned list's item: change it to change the cost)."""
    grab, cost = vp._grab, [seconds]

    def grab_slowly():
        if vp.plotter.renderer.GetUseFXAA():
            time.sleep(cost[0])
        return grab()

    monkeypatch.setattr(vp, "_grab", grab_slowly)
    return cost


def _mesh():
    f = lelievre_net(thomsen_type1(0.6, (-1.2, 1.2), (-0.8, 0.8), 9, 9)).points
    v, t, n = bilinear_mesh(f, 3)
    return Mesh(v, t, n, grid_shape=(25, 25))


def _shown(vp, qtbot, monkeypatch):
    monkeypatch.setattr(qt_viewport, "FRAME_TIME_LIMIT_S", 0.2)   # plain frames fit, whatever the load
    monkeypatch.setattr(qt_viewport, "_REFINE_LIMIT_S", 60.0)
    qtbot.waitUntil(lambda: vp.render_cost.calibrated, timeout=10000)
    vp.show_values("surface", {"mesh": _mesh()})
    qtbot.waitUntil(lambda: not vp._timer.isActive(), timeout=5000)


def _still(vp):
    vp._last_render = -1.0
    vp.render()
    return bool(vp.plotter.renderer.GetUseFXAA())


def _stream_then_still(vp):
    vp._last_render = -1.0
    vp.render()
    vp.render()                  # within the stream gap: a frame of a changing view
    during = bool(vp.plotter.renderer.GetUseFXAA())
    assert vp._fast_shown
    vp._refine()                 # the view still, the studio idle
    return during, bool(vp.plotter.renderer.GetUseFXAA())


def test_a_frame_too_slow_with_fxaa_is_drawn_plain_still_or_not_and_the_toolbar_says_so(
        offscreen_viewport, qtbot, monkeypatch):
    vp = offscreen_viewport
    _slow_fxaa(vp, monkeypatch, 0.4)
    _shown(vp, qtbot, monkeypatch)
    assert vp.render_cost.predict(vp.drawn_vertices(), antialias=True) < qt_viewport.FRAME_TIME_LIMIT_S
    _still(vp)                                     # (the vertices alone say FXAA fits)
    assert vp.antialias_cost() >= 0.4 and not vp.antialias_affordable()   # measured: it does not
    assert _still(vp) is False                     # a still frame: plain
    assert _stream_then_still(vp) == (False, False)  # and no anti-aliased frame once the view is still
    assert vp.quality_note and "no anti-aliasing" in vp.quality_note and vp._quality_label.isVisible()
    assert vp._quality_label.text() == vp.quality_note


def test_a_frame_that_fits_with_fxaa_is_anti_aliased_when_the_view_is_still(offscreen_viewport, qtbot, monkeypatch):
    vp = offscreen_viewport
    _slow_fxaa(vp, monkeypatch, 0.02)              # the negative control: FXAA costs less than a frame may
    _shown(vp, qtbot, monkeypatch)
    assert _still(vp) is True
    assert vp.antialias_cost() < qt_viewport.FRAME_TIME_LIMIT_S
    assert _stream_then_still(vp) == (False, True)  # plain while the view changes, smooth once still
    assert vp.quality_note is None and not vp._quality_label.isVisible()


def test_the_cost_follows_the_plain_frames_drawn_since(offscreen_viewport, qtbot, monkeypatch):
    vp = offscreen_viewport
    cost = _slow_fxaa(vp, monkeypatch, 0.4)
    _shown(vp, qtbot, monkeypatch)
    assert vp._measured[True][1] >= 0.4            # its first frame: anti-aliased (predicted to fit), too slow
    assert _still(vp) is False                     # plain: what FXAA adds is now measured, ~0.4 s
    assert vp._fxaa_extra >= 0.35 and not vp.antialias_affordable()
    cost[0] = 0.0
    vp._fxaa_extra = 0.01                          # the machine got faster: FXAA costs next to nothing now
    assert vp.antialias_affordable()               # the latest plain frame + what FXAA adds
    assert _still(vp) is True and vp.quality_note is None


def test_the_main_window_repeats_the_note_in_its_status_bar(make_window):
    """The viewport's toolbar may fold its last actions into its overflow menu: the note is also in the status bar."""
    w = make_window(viewport=True)
    assert not w.quality_label.isVisible()
    w.viewport._set_quality_note("no anti-aliasing: 99 ms a frame with it")
    assert w.quality_label.isVisible() and w.quality_label.text() == "3D view: no anti-aliasing: 99 ms a frame with it"
    w.viewport._set_quality_note(None)
    assert not w.quality_label.isVisible()


def test_the_note_keeps_its_figure_while_the_cost_stays_near_it(offscreen_viewport, monkeypatch):
    """Every frame's cost differs a little: a new figure each frame would resize the toolbar's label and
    lay the main window out again after every frame; a quarter off, the note follows."""
    vp = offscreen_viewport
    cost = [0.050]
    monkeypatch.setattr(vp, "antialias_cost", lambda: cost[0])
    changes = []
    vp.notes_changed.connect(lambda: changes.append(vp.quality_note))
    vp._note_quality(False)
    assert vp.quality_note == "no anti-aliasing: 50 ms a frame with it" and len(changes) == 1
    for c in (0.046, 0.055, 0.060, 0.041):         # within 25 % of 50 ms
        cost[0] = c
        vp._note_quality(False)
    assert vp.quality_note == "no anti-aliasing: 50 ms a frame with it" and len(changes) == 1
    cost[0] = 0.070                                # the negative control: 40 % more
    vp._note_quality(False)
    assert vp.quality_note == "no anti-aliasing: 70 ms a frame with it" and len(changes) == 2
    vp._note_quality(True)                         # affordable again: no note
    assert vp.quality_note is None and len(changes) == 3
    cost[0] = 0.071
    vp._note_quality(False)                        # shown again: with the figure of now
    assert vp.quality_note == "no anti-aliasing: 71 ms a frame with it"
