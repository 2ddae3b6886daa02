"""QtViewport on its off-screen image back end (QT_QPA_PLATFORM=offscreen, EGL) and QtPlots."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")
pytest.importorskip("pyqtgraph")

from PySide6.QtGui import QImage  # noqa: E402

from gui.qt_plots import QtPlots  # noqa: E402
from gui.qt_viewport import BACKGROUND_BOTTOM, BACKGROUND_TOP, QtViewport  # noqa: E402
from nodes.geometry.lelievre import lelievre_net  # noqa: E402
from nodes.geometry.surface import bilinear_mesh  # noqa: E402
from nodes.geometry.translational import thomsen_type1  # noqa: E402
from nodes.types import Field, Lines, Mesh  # noqa: E402

pytestmark = pytest.mark.gui


def thomsen(alpha=0.6, m=9):
    return thomsen_type1(alpha, (-1.2, 1.2), (-0.8, 0.8), m, m)


def mesh_of(f, k=3):
    v, t, n = bilinear_mesh(f, k)
    M, N = f.shape[:2]
    return Mesh(v, t, n, grid_shape=((M - 1) * k + 1, (N - 1) * k + 1))


@pytest.fixture
def viewport(qtbot):
    vp = QtViewport(interactive=False)
    qtbot.addWidget(vp)
    vp.resize(480, 360)
    vp.show()
    qtbot.waitExposed(vp)
    yield vp
    vp.close_plotter()


def differs_from_background(img):
    bg = np.array([int(BACKGROUND_BOTTOM[k:k + 2], 16) for k in (1, 3, 5)])
    top = np.array([int(BACKGROUND_TOP[k:k + 2], 16) for k in (1, 3, 5)])
    far = np.minimum(np.abs(img.astype(int) - bg).max(-1), np.abs(img.astype(int) - top).max(-1))
    return (far > 40).mean()


def test_offscreen_platform_picks_the_image_back_end(qtbot):
    vp = QtViewport()  # interactive=None: offscreen has no OpenGL windows
    qtbot.addWidget(vp)
    try:
        assert vp.interactive is False
    finally:
        vp.close_plotter()


def test_shows_a_mesh_and_updates_it_in_place(viewport, qtbot):
    f = lelievre_net(thomsen()).points
    mesh = mesh_of(f)
    viewport.show_values("surface", {"mesh": mesh, "area": 3.0})
    shown = viewport.actors_for("surface")
    assert list(shown) == ["mesh"]
    ds = shown["mesh"]
    assert ds.n_points == len(mesh.vertices) and ds.n_cells == len(mesh.triangles)
    with qtbot.waitSignal(viewport.rendered, timeout=5000):
        pass  # the change schedules one render
    moved = mesh_of(lelievre_net(thomsen(0.8)).points)
    viewport.show_values("surface", {"mesh": moved})
    again = viewport.actors_for("surface")["mesh"]
    assert again is ds  # same dataset (and actor): the points were updated in place
    assert np.allclose(ds.points, moved.vertices)
    finer = mesh_of(f, 4)
    viewport.show_values("surface", {"mesh": finer})  # new topology: rebuilt
    rebuilt = viewport.actors_for("surface")["mesh"]
    assert rebuilt is not ds and rebuilt.n_points == len(finer.vertices)
    assert viewport.node_ids() == ["surface"]


def test_outputs_that_disappear_are_removed_and_nodes_cleared(viewport):
    n = thomsen()
    f = lelievre_net(n)
    viewport.show_values("a", {"net": f, "normals": n})
    assert set(viewport.actors_for("a")) == {"net", "net.vertices", "normals", "normals.faces", "normals.vertices"}
    viewport.show_values("a", {"net": f, "count": 7})
    assert set(viewport.actors_for("a")) == {"net", "net.vertices"}
    field = Field(f.points, f.points[:-1, :-1, 2], "face", "z", "m")
    viewport.show_values("b", {"field": field})
    assert "z [m]" in viewport.plotter.scalar_bars
    viewport.remove_node("b")
    assert viewport.actors_for("b") == {} and "z [m]" not in viewport.plotter.scalar_bars
    viewport.remove_node("never-shown")
    viewport.clear()
    assert viewport.node_ids() == [] and viewport.actors_for("a") == {}
    assert len(viewport.plotter.renderer.actors) <= 1  # only the axes marker may remain


def test_a_value_that_cannot_be_drawn_is_reported_not_raised(viewport):
    f = lelievre_net(thomsen()).points
    viewport.show_values("n", {"good": f, "bad": Field(f, np.zeros((2, 2)), "face", "z")})
    assert "good" in viewport.actors_for("n")
    assert "bad: " in viewport.problems["n"] and "expected values of shape (8, 8)" in viewport.problems["n"]
    viewport.show_values("n", {"good": f})
    assert "n" not in viewport.problems


def test_screenshot_is_a_png_of_the_view_and_not_blank(viewport, tmp_path):
    f = lelievre_net(thomsen())
    viewport.show_values("surface", {"mesh": mesh_of(f.points)})
    viewport.show_values("net", {"net": f})
    path = viewport.screenshot(tmp_path / "shots" / "view.png")
    assert path.exists() and not list(path.parent.glob(".screenshot-*"))
    img = QImage(str(path))
    ratio = viewport._view.devicePixelRatioF()
    assert (img.width(), img.height()) == (round(viewport._view.width() * ratio), round(viewport._view.height() * ratio))
    arr = viewport.image()
    assert arr.shape[:2] == (img.height(), img.width())
    assert 0.05 < differs_from_background(arr) < 0.9
    with pytest.raises(ValueError, match="expected a .png path"):
        viewport.screenshot(tmp_path / "view.jpg")


def test_empty_view_is_background_only(viewport):
    assert differs_from_background(viewport.image()) < 0.01  # the axes marker is small


def test_camera_presets_look_along_their_axes(viewport):
    viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen()).points)})
    directions = {}
    for preset in ("top", "front", "iso"):
        viewport.set_camera(preset)
        cam = viewport.plotter.camera
        d = np.subtract(cam.position, cam.focal_point)
        directions[preset] = d / np.linalg.norm(d)
    assert np.allclose(directions["top"], [0, 0, 1], atol=1e-6)
    assert np.allclose(directions["front"], [0, -1, 0], atol=1e-6)
    iso = np.array([-1.0, -1.35, 0.95])
    assert np.allclose(directions["iso"], iso / np.linalg.norm(iso), atol=1e-6)
    top_img = (viewport.set_camera("top"), viewport.image())[1]
    front_img = (viewport.set_camera("front"), viewport.image())[1]
    assert np.abs(top_img.astype(int) - front_img.astype(int)).mean() > 1.0  # the picture changed
    with pytest.raises(ValueError, match="camera preset: expected one of"):
        viewport.set_camera("side")


def test_highlight_turns_selected_geometry_orange(viewport):
    f = lelievre_net(thomsen())
    viewport.show_values("net", {"net": f})
    viewport.show_values("surface", {"mesh": mesh_of(f.points)})
    net_actor = viewport._items["net"]["net"].actor
    base = net_actor.prop.color.hex_rgb
    n_actors = len(viewport.plotter.renderer.actors)
    viewport.set_highlight({"net", "surface"})
    assert net_actor.prop.color.hex_rgb.lower() == "#ff8c00"
    assert len(viewport.plotter.renderer.actors) == n_actors + 1  # the surface's outline
    assert viewport.highlighted() == {"net", "surface"}
    viewport.show_values("net", {"net": lelievre_net(thomsen(0.7))})  # updated in place: stays highlighted
    assert net_actor.prop.color.hex_rgb.lower() == "#ff8c00"
    viewport.set_highlight(set())
    assert net_actor.prop.color.hex_rgb == base
    assert len(viewport.plotter.renderer.actors) == n_actors


def _orange(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return ((r > 200) & (g > 90) & (g < 180) & (b < 80)).mean()


def test_a_selected_surface_stands_out_under_a_field_and_its_net(viewport):
    # the architect selects the surface node while an analysis field and the net cover the same surface:
    # its outline (border and silhouette) is drawn in front of them, and a plain surface takes on the colour
    f = lelievre_net(thomsen())
    viewport.show_values("net", {"net": f})
    viewport.show_values("surface", {"mesh": mesh_of(f.points)})
    viewport.show_values("field", {"field": Field(f.points, np.arange(81.0).reshape(9, 9), "vertex", "height")})
    before = _orange(viewport.image())
    surface = viewport._items["surface"]["mesh"].actor
    base = surface.prop.color.hex_rgb
    viewport.set_highlight({"surface"})
    after = _orange(viewport.image())
    assert before < 1e-3 and after > 5e-3, (before, after)
    assert surface.prop.color.hex_rgb != base
    viewport.set_highlight(set())
    assert surface.prop.color.hex_rgb == base and _orange(viewport.image()) < 1e-3


def test_edges_toggle_and_toolbar(viewport):
    viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen()).points)})
    actor = viewport._items["surface"]["mesh"].actor
    assert not actor.prop.show_edges
    viewport.actions_by_name["edges"].trigger()
    assert actor.prop.show_edges
    viewport.set_show_edges(False)
    assert not actor.prop.show_edges and not viewport.actions_by_name["edges"].isChecked()
    viewport.actions_by_name["top"].trigger()
    cam = viewport.plotter.camera
    d = np.subtract(cam.position, cam.focal_point)
    assert np.allclose(d / np.linalg.norm(d), [0, 0, 1], atol=1e-6)


def test_resize_rerenders_at_the_new_size(viewport, qtbot):
    viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen()).points)})
    viewport.resize(300, 260)
    qtbot.waitUntil(lambda: tuple(viewport.plotter.window_size) == (
        round(viewport._view.width() * viewport._view.devicePixelRatioF()),
        round(viewport._view.height() * viewport._view.devicePixelRatioF())), timeout=3000)
    with qtbot.waitSignal(viewport.rendered, timeout=5000):
        pass
    assert viewport._view.pixmap().width() == viewport.plotter.window_size[0]


def test_a_new_frame_is_painted_in_place_and_lays_nothing_out(viewport, qtbot):
    """Each frame's picture is painted by the view itself: ``QLabel.setPixmap`` asked the window to lay its docks
    out again, every frame. What the view shows is the picture over the sky, centred."""
    from PySide6.QtCore import QEvent, QObject

    class Requests(QObject):
        count = 0

        def eventFilter(self, obj, event):  # noqa: N802
            if event.type() == QEvent.Type.LayoutRequest:
                Requests.count += 1
            return False

    viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen()).points)})
    with qtbot.waitSignal(viewport.rendered, timeout=5000):
        pass
    qtbot.wait(30)
    requests = Requests()
    viewport.installEventFilter(requests)
    for alpha in (0.5, 0.55, 0.6):
        with qtbot.waitSignal(viewport.rendered, timeout=5000):
            viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen(alpha)).points)})
        qtbot.wait(20)
    assert Requests.count == 0
    view = viewport._view
    assert view.pixmap().width() == viewport.plotter.window_size[0]
    shown = view.grab().toImage().convertToFormat(QImage.Format_RGB888)
    composed = viewport._composed()
    h, w = composed.shape[:2]
    assert (shown.width(), shown.height()) == (w, h)
    bits = shown.constBits()
    grabbed = np.frombuffer(bits, np.uint8).reshape(h, shown.bytesPerLine())[:, : 3 * w].reshape(h, w, 3)
    assert differs_from_background(grabbed) > 0.05
    assert np.abs(grabbed.astype(int) - composed.astype(int)).max() <= 2


# ---------------------------------------------------------------------------------------------- plots

@pytest.fixture
def plots(qtbot):
    w = QtPlots()
    qtbot.addWidget(w)
    w.resize(420, 320)
    return w


def test_plots_draw_nets_and_generating_curves(plots):
    n = thomsen(m=7)
    f = lelievre_net(n)
    plots.show_values("normals", {"net": n, "alpha": 0.6})
    plots.show_values("lelievre", {"net": f})
    plots.show_values("curve", {"polyline": n.u, "lines": Lines(np.zeros((3, 2, 3)), "rulings")})
    assert len(plots.items_for("normals")) == 4  # two families in the top view + u and v
    assert len(plots.items_for("lelievre")) == 2
    assert len(plots.items_for("curve")) == 2
    top = plots.plots["top"].getPlotItem()
    # one legend entry per net (its two families share the colour), named by node and port
    assert [label.text for _, label in top.legend.items] == ["normals.net", "lelievre.net", "curve.polyline",
                                                              "curve.lines (rulings)"]
    assert len(top.listDataItems()) == 4 + 2 - 2 + 2  # the u/v curves are in the other tab
    assert len(plots.plots["curves"].getPlotItem().listDataItems()) == 2
    x, y = plots.items_for("lelievre")[0].getData()
    rows = f.points[..., :2]
    assert np.isnan(x).sum() == 6 and np.allclose(x[~np.isnan(x)], rows[..., 0].ravel())  # 7 polylines, 6 gaps
    u_item = plots.items_for("normals")[2]
    from gui.qt_plots import iso_projection
    assert np.allclose(u_item.getData()[0], iso_projection(n.u)[0])
    plots.show_values("lelievre", {"net": f})  # replaces, does not add
    assert len(plots.items_for("lelievre")) == 2
    plots.remove_node("normals")
    assert plots.items_for("normals") == [] and len(plots.plots["curves"].getPlotItem().listDataItems()) == 0
    plots.clear()
    assert plots.plots["top"].getPlotItem().listDataItems() == []


def test_plots_show_a_sweep_sorted_by_its_parameter(plots):
    rows = [{"alpha": a, "c1": a * a} for a in (0.9, 0.1, 0.5)] + [{"alpha": 0.7, "c1": None},
                                                                 {"alpha": 0.3, "c1": float("nan")}]
    item = plots.show_sweep(rows, "alpha", "c1")
    x, y = item.getData()
    assert x.tolist() == [0.1, 0.5, 0.9] and np.allclose(y, [0.01, 0.25, 0.81])
    assert plots.tabs.currentWidget() is plots.plots["sweep"]
    assert plots.show_sweep(rows, "alpha", "c1") is not item  # replaced
    assert len(plots.plots["sweep"].getPlotItem().listDataItems()) == 1
    with pytest.raises(ValueError, match="column 'k' is in no row"):
        plots.show_sweep(rows, "alpha", "k")
    with pytest.raises(ValueError, match=r"row 1, column 'c1': expected a number, got 'x'"):
        plots.show_sweep([{"alpha": 1, "c1": 2}, {"alpha": 2, "c1": "x"}], "alpha", "c1")
    with pytest.raises(ValueError, match="no rows"):
        plots.show_sweep([], "alpha", "c1")


def test_scalar_bars_of_several_fields_do_not_overlap(viewport):
    f = lelievre_net(thomsen()).points
    viewport.show_values("a", {"field": Field(f, f[..., 2], "vertex", "z", "m")})
    viewport.show_values("b", {"field": Field(f, f[:-1, :-1, 0], "face", "x", "m")})
    bars = [viewport.plotter.scalar_bars[t] for t in ("z [m]", "x [m]")]
    (x0, y0), (x1, y1) = (b.GetPositionCoordinate().GetValue()[:2] for b in bars)
    h = bars[0].GetPosition2Coordinate().GetValue()[1]
    assert abs(y1 - y0) >= h  # stacked, one above the other
    viewport.remove_node("a")
    assert list(viewport.plotter.scalar_bars.keys()) == ["x [m]"]
    assert viewport.plotter.scalar_bars["x [m]"].GetPositionCoordinate().GetValue()[1] == pytest.approx(y0)


def test_mouse_drag_orbits_and_wheel_zooms_the_image_view(viewport, qtbot, monkeypatch):
    from PySide6.QtCore import QPoint, Qt

    import gui.qt_viewport

    # frames affordable whatever the machine's load (a busy machine keeps the fast frame, by design)
    monkeypatch.setattr(viewport, "antialias_affordable", lambda: True)
    monkeypatch.setattr(gui.qt_viewport, "_REFINE_LIMIT_S", 60.0)

    viewport.show_values("surface", {"mesh": mesh_of(lelievre_net(thomsen()).points)})
    cam = viewport.plotter.camera
    before = np.subtract(cam.position, cam.focal_point)
    view = viewport._view
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=QPoint(100, 100))
    assert viewport._dragging
    qtbot.mouseMove(view, QPoint(160, 120))
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=QPoint(160, 120))
    assert not viewport._dragging
    after = np.subtract(cam.position, cam.focal_point)
    assert np.linalg.norm(after - before) > 1e-3 * np.linalg.norm(before)  # orbited
    assert np.isclose(np.linalg.norm(after), np.linalg.norm(before))  # around the focal point
    # frames during the drag are fast; once it stops, one anti-aliased frame follows
    qtbot.waitUntil(lambda: not viewport._fast_shown and viewport.plotter.renderer.GetUseFXAA(), timeout=10000)


def test_plots_docstring_examples():
    import doctest

    import gui.qt_plots

    result = doctest.testmod(gui.qt_plots)
    assert result.attempted >= 1 and result.failed == 0


def _beige(img):
    px = img.reshape(-1, 3).astype(int)
    r, g, b = px[:, 0], px[:, 1], px[:, 2]
    return int(((r > 170) & (g > 140) & (b > 110) & (r - b > 20) & (r - b < 90)).sum())


def test_a_removed_surface_leaves_the_very_next_picture(viewport):
    # the picture is read from the frame just rendered (a stale front buffer once showed removed actors)
    f = lelievre_net(thomsen()).points
    for k in range(3):
        viewport.show_values("surface", {"mesh": mesh_of(f)})
        viewport.show_values("net", {"net": f})
        assert _beige(viewport.image()) > 2000  # the warm surface is there
        viewport.show_values("field", {"field": Field(f, f[:-1, :-1, 0] + 10.0, "face", "x")})  # viridis: no beige
        viewport.remove_node("surface")
        assert _beige(viewport.image()) < 200, f"round {k}: the removed surface is still drawn"
        viewport.clear()


def test_a_field_updates_in_place_with_its_colour_range(viewport):
    f = lelievre_net(thomsen()).points
    viewport.show_values("k", {"field": Field(f, f[..., 2] + 5.0, "vertex", "z", "m")})
    ds = viewport.actors_for("k")["field"]
    actor = viewport._items["k"]["field"].actor
    values = f[..., 2] * 3.0 + 7.0
    viewport.show_values("k", {"field": Field(f, values, "vertex", "z", "m")})
    assert viewport.actors_for("k")["field"] is ds and viewport._items["k"]["field"].actor is actor
    assert np.isclose(ds.point_data["z [m]"].min(), values.min()) and np.isclose(ds.point_data["z [m]"].max(), values.max())
    assert np.allclose(actor.mapper.scalar_range, (values.min(), values.max()))


def test_after_close_the_viewport_ignores_new_values(qtbot):
    vp = QtViewport(interactive=False)
    qtbot.addWidget(vp)
    vp.close_plotter()
    vp.show_values("a", {"net": lelievre_net(thomsen())})
    vp.set_highlight({"a"})
    vp.set_camera("top")
    vp.remove_node("a")
    vp.clear()
    vp.render()
    assert vp.node_ids() == []
    vp.close_plotter()  # idempotent


def test_scalar_bar_labels_tell_a_narrow_range_apart(qapp):
    """A ruling angle of 89.96 ... 90.00 degrees is labelled with the digits that tell the values apart."""
    vp = QtViewport(interactive=False)
    try:
        i, j = np.meshgrid(np.linspace(0.0, 1.0, 5), np.linspace(0.0, 1.0, 5), indexing="ij")
        net = np.stack([i, j, 0.0 * i], axis=-1)
        vp.show_values("rulings", {"field": Field(net, 89.96 + 0.04 * i[:-1, :-1], "face", "ruling_angle", "deg")})
        bar = vp.plotter.scalar_bars["ruling_angle [deg]"]
        lo, hi = bar.GetLookupTable().GetRange()
        labels = [bar.GetLabelFormat() % v for v in np.linspace(lo, hi, bar.GetNumberOfLabels())]
        assert len(set(labels)) == len(labels) and labels[0] == "89.96"
        assert {f"{v:.3g}" for v in np.linspace(lo, hi, 4)} == {"90"}   # what every label read before
    finally:
        vp.close_plotter()
