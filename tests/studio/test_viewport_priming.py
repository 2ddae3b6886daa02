"""A frame bringing several new previews draws them alone first, in turns of their own, then the frame."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from nodes.geometry.lelievre import lelievre_net  # noqa: E402
from nodes.geometry.translational import thomsen_type1  # noqa: E402

pytestmark = pytest.mark.gui


@pytest.fixture
def viewport(offscreen_viewport, qtbot):
    qtbot.waitUntil(lambda: not offscreen_viewport._timer.isActive(), timeout=5000)
    return offscreen_viewport


def _net():
    return lelievre_net(thomsen_type1(0.6, (-1.2, 1.2), (-0.8, 0.8), 9, 9))


def test_new_previews_are_drawn_alone_before_their_frame(viewport, qtbot):
    vp = viewport
    vp.show_values("net", {"net": _net()})          # faces, edges, vertices: several new props
    vtk, frames = vp.vtk_renders, vp.render_count
    vp._timer.stop()
    vp._on_render_timer()                           # the first turn: new props drawn alone, no frame yet
    assert vp.vtk_renders > vtk and vp.render_count == frames
    assert vp._timer.isActive()                     # the rest (and the frame) follow in the next turns
    qtbot.waitUntil(lambda: vp.render_count > frames, timeout=5000)
    shown = {p.GetAddressAsString("vtkObject") for p in vp._props() if p.GetVisibility()}
    assert vp._drawn_props == shown
    picture = vp.image()
    assert (picture.std(axis=(0, 1)) > 1).any()     # the frame shows them all, not the last one alone
    assert all(p.GetVisibility() for p in vp._props() if p.GetAddressAsString("vtkObject") in shown)

    vp.show_values("net", {"net": _net()})          # the same props with new points: drawn with the frame
    vtk, frames = vp.vtk_renders, vp.render_count
    vp._timer.stop()
    vp._on_render_timer()
    assert vp.render_count == frames + 1


def test_one_new_prop_is_drawn_with_its_frame(viewport):
    vp = viewport
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [2.0, 0.0, 0.4]])
    vp.set_show_legend(False)                       # (a legend's new entry would be a second new prop)
    vp.show_values("line", {"points": points})
    vp.render()
    vp.show_values("other line", {"points": points + 1.0})
    new = [p for p in vp._props() if p.GetVisibility() and p.GetAddressAsString("vtkObject") not in vp._drawn_props]
    assert len(new) == 1
    frames = vp.render_count
    vp._timer.stop()
    vp._on_render_timer()
    assert vp.render_count == frames + 1


def test_a_frame_rendered_now_if_due_primes_its_new_props_first(viewport, qtbot):
    vp = viewport
    vp.show_values("net", {"net": _net()})          # several new props: a frame is due
    vp.schedule_render()
    assert vp._timer.isActive()
    vtk, frames = vp.vtk_renders, vp.render_count
    vp.render_now_if_due()                          # (when the evaluation's end repaints the window)
    assert vp.vtk_renders > vtk and vp.render_count == frames   # new props drawn alone, the frame next turn
    qtbot.waitUntil(lambda: vp.render_count > frames, timeout=5000)


def test_brings_new_props_says_whether_the_next_frame_draws_props_for_the_first_time(viewport, qtbot):
    """What the main window asks before drawing an evaluation's frame in the same turn as its states:
    a frame updating what is drawn is short; a frame with new props is not (their first draw)."""
    vp = viewport
    vp.show_values("net", {"net": _net()})
    assert vp.brings_new_props()
    qtbot.waitUntil(lambda: not vp._timer.isActive(), timeout=5000)   # primed, then the frame
    assert not vp.brings_new_props()
    vp.show_values("net", {"net": _net()})          # new points, the same props: updated in place
    assert not vp.brings_new_props()
    vp.render()
    vp.show_values("line", {"points": np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.2]])})
    assert vp.brings_new_props()                     # the negative control: a new preview
