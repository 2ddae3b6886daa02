"""The 3D view as a native child window (the default on X11), under Xvfb with the xcb platform: it
draws the scene in its own X window, the mouse orbits through it, a repaint elsewhere in the window
does not draw it, and it closes cleanly."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402
from test_qt_interactor import mesh_of, net  # noqa: E402 - a sibling module (rootdir on sys.path)
from test_vertex_drag_on_x import mouse  # noqa: E402

from gui.qt_main_window import examples_dir  # noqa: E402
from gui.qt_viewport import QtViewport, view_kind  # noqa: E402


def shown(qtbot, vp, size=(480, 360)):
    qtbot.addWidget(vp)
    vp.resize(*size)
    vp.show()
    qtbot.waitExposed(vp)
    return vp


@pytest.fixture
def native(qtbot, monkeypatch):
    monkeypatch.delenv("HYPARFLOW_VIEW", raising=False)
    vp = shown(qtbot, QtViewport())
    yield vp
    vp.close_plotter()


def test_xcb_picks_the_native_view_and_the_setting_chooses(monkeypatch):
    assert view_kind("xcb", {}) == "native"
    assert view_kind("xcb", {"HYPARFLOW_VIEW": "opengl-widget"}) == "opengl-widget"
    for platform in ("wayland", "cocoa", "windows"):
        assert view_kind(platform, {}) == "opengl-widget"
        with pytest.raises(ValueError, match="HYPARFLOW_VIEW=native.*X11"):
            view_kind(platform, {"HYPARFLOW_VIEW": "native"})
    with pytest.raises(ValueError, match=r"HYPARFLOW_VIEW: expected one of native, opengl-widget, got 'gl'"):
        view_kind("xcb", {"HYPARFLOW_VIEW": "gl"})


def test_the_native_view_is_a_native_x_window_of_its_own(native):
    from gui.qt_native_view import NativeView

    assert native.view_kind == "native" and isinstance(native.plotter, NativeView)
    assert type(native.plotter.render_window).__name__ == "vtkXOpenGLRenderWindow"
    assert native.view_widget.testAttribute(Qt.WidgetAttribute.WA_NativeWindow)
    # nothing around it is made native: the rest of the window stays on Qt's raster backing store
    assert not native.testAttribute(Qt.WidgetAttribute.WA_NativeWindow)
    assert not native.toolbar.testAttribute(Qt.WidgetAttribute.WA_NativeWindow)
    assert native.plotter.render_window.GetMultiSamples() == 0


def test_the_native_view_draws_the_surface_in_its_colour(native, qtbot):
    """The same scene drawn off-screen is the reference: the surface's pixels match it."""
    f = net()
    reference = shown(qtbot, QtViewport(interactive=False))
    try:
        for vp in (native, reference):
            vp.show_values("surface", {"mesh": mesh_of(f.points)})
            vp.set_camera("top")
        ref_img = reference.image()
        img = native.image()
        assert img.shape == ref_img.shape
        bg = np.array([0x1B, 0x1E, 0x23])
        surface = np.abs(ref_img.astype(int) - bg).max(-1) > 60      # where the reference shows the surface
        assert surface.mean() > 0.15                                 # not blank
        inner = surface & np.roll(surface, 3, 0) & np.roll(surface, -3, 0) & np.roll(surface, 3, 1) & np.roll(
            surface, -3, 1)                                          # away from its anti-aliased border
        diff = np.abs(img.astype(int) - ref_img.astype(int)).max(-1)
        assert np.median(diff[inner]) <= 12
        assert (np.abs(img.astype(int) - bg).max(-1)[inner] > 60).mean() > 0.95
    finally:
        reference.close_plotter()


def test_the_mouse_orbits_through_the_native_view(native, qtbot):
    native.show_values("surface", {"mesh": mesh_of(net().points)})
    native.render()
    before = native.camera_state()
    renders = native.vtk_renders
    view = native.view_widget
    mouse(view, "press", 240, 180)
    for k in range(1, 6):
        mouse(view, "move", 240 + 12 * k, 180 + 4 * k)
        qtbot.wait(10)
    mouse(view, "release", 300, 200)
    after = native.camera_state()
    assert not np.allclose(np.asarray(before[0], float), np.asarray(after[0], float))   # the camera moved
    assert native.vtk_renders > renders                   # and the view was drawn as it did


def test_a_repaint_elsewhere_in_the_window_does_not_draw_the_view(studio, qtbot):
    w = studio(plots=False)
    assert w.open_example(examples_dir() / "thomsen.json")
    assert w.wait_for_evaluation(120)
    vp = w.viewport
    assert vp.view_kind == "native"
    qtbot.wait(700)                                   # settled: the last frame and its refinement are done
    before = vp.vtk_renders
    w.progress_bar.setVisible(True)
    for value in range(0, 100, 10):
        w.progress_bar.setValue(value)
        w.progress_bar.repaint()
    for item in w.scene.node_items.values():
        item.update()
    qtbot.wait(200)
    w.progress_bar.setVisible(False)
    qtbot.wait(200)
    assert vp.vtk_renders == before
    vp.view_widget.repaint()                          # control: a repaint of the view itself draws it
    assert vp.vtk_renders == before + 1


def test_a_closed_native_view_draws_nothing_and_its_window_goes_cleanly(qtbot, monkeypatch):
    monkeypatch.delenv("HYPARFLOW_VIEW", raising=False)
    vp = shown(qtbot, QtViewport())
    vp.show_values("surface", {"mesh": mesh_of(net().points)})
    vp.render()
    vp.close_plotter()
    renders = vp.vtk_renders
    vp.view_widget.repaint()
    vp.resize(300, 200)
    qtbot.wait(50)
    assert vp.vtk_renders == renders and vp.plotter.render_window is None
    vp.close_plotter()                                # idempotent

    import shiboken6

    other = QtViewport()                              # deleted without close_plotter: VTK lets go first
    other.resize(300, 200)
    other.show()
    qtbot.waitExposed(other)
    plotter = other.plotter
    other.render()
    assert not plotter._closed
    shiboken6.delete(other)
    # finalised as its X window was about to go, and the viewport closed with it
    assert plotter.interactor.closed and plotter._closed and plotter.render_window is None
    qtbot.wait(50)                                    # its scheduled frames and warm-up find it closed


def _on_screen(vp) -> np.ndarray:
    """What the X server shows in the view's native window (not what VTK holds)."""
    from PySide6.QtGui import QGuiApplication, QImage

    image = QGuiApplication.primaryScreen().grabWindow(int(vp.view_widget.winId())).toImage()
    image = image.convertToFormat(QImage.Format.Format_RGB888)
    w, h, stride = image.width(), image.height(), image.bytesPerLine()
    return np.frombuffer(image.constBits(), np.uint8, count=stride * h).reshape(h, stride)[:, : 3 * w].copy()


def test_new_previews_are_drawn_unseen_before_their_frame(native, qtbot):
    """A frame bringing several new previews draws them alone, then the whole scene once, in turns of
    their own and into the back buffer (the window keeps showing its last frame), each unseen draw
    finished in its turn (a software renderer would otherwise rasterize them all in the next one); then
    the frame."""
    vp = native
    vp.show_values("surface", {"mesh": mesh_of(net().points)})
    vp.render()
    qtbot.waitUntil(lambda: not vp._timer.isActive(), timeout=5000)
    qtbot.wait(50)
    before = _on_screen(vp)
    rw = vp.plotter.render_window
    calls: list[str] = []
    render, finish = rw.Render, rw.WaitForCompletion
    rw.Render = lambda: (calls.append("render"), render())[1]
    rw.WaitForCompletion = lambda: (calls.append("finish"), finish())[1]
    vp.show_values("net", {"net": net(0.7)})       # faces, edges, vertices: new props
    vp._timer.stop()
    new = [p for p in vp._props() if p.GetVisibility() and p.GetAddressAsString("vtkObject") not in vp._drawn_props]
    assert len(new) >= 2
    frames, turns, unseen = vp.render_count, 0, 0
    while vp.render_count == frames and turns < 50:
        vp._on_render_timer()
        vp._timer.stop()                           # the next turn called here, not by the event loop
        turns += 1
        assert rw.GetSwapBuffers()                 # put back after each turn
        if vp.render_count == frames:
            assert calls[-1] == "finish"           # every unseen draw finished before the turn ends
            assert all(b == "finish" for a, b in zip(calls, calls[1:]) if a == "render")
            unseen += calls.count("render")
            calls.clear()
            qtbot.wait(20)
            assert np.array_equal(_on_screen(vp), before)   # nothing of the drawing shown
    assert vp.render_count == frames + 1
    assert turns >= 3                              # the props alone, the whole scene, the frame
    assert unseen == len(new) + 1                  # each new prop alone, then the whole scene
    qtbot.wait(50)
    assert not np.array_equal(_on_screen(vp), before)   # the frame itself is shown (the grab sees changes)
