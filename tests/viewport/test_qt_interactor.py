"""The interactive viewport, both kinds (a native window; pyvistaqt's QtInteractor, an OpenGL widget), under
Xvfb with the xcb platform."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvistaqt")
pytest.importorskip("pytestqt")

from nodes.geometry.lelievre import lelievre_net  # noqa: E402
from nodes.geometry.surface import bilinear_mesh  # noqa: E402
from nodes.geometry.translational import thomsen_type1  # noqa: E402
from nodes.types import Field, Mesh  # noqa: E402


def net(alpha=0.6):
    return lelievre_net(thomsen_type1(alpha, (-1.2, 1.2), (-0.8, 0.8), 9, 9))


def mesh_of(f, k=3):
    v, t, n = bilinear_mesh(f, k)
    M, N = f.shape[:2]
    return Mesh(v, t, n, grid_shape=((M - 1) * k + 1, (N - 1) * k + 1))


@pytest.fixture(params=["native", "opengl-widget"])
def viewport(qtbot, monkeypatch, request):
    from gui.qt_viewport import QtViewport

    monkeypatch.setenv("HYPARFLOW_VIEW", request.param)
    vp = QtViewport()  # interactive=None picks the interactive view on xcb
    qtbot.addWidget(vp)
    vp.resize(480, 360)
    vp.show()
    qtbot.waitExposed(vp)
    yield vp
    vp.close_plotter()


def test_the_setting_picks_the_view(viewport):
    from pyvistaqt import QtInteractor

    from gui.qt_native_view import NativeView

    kind = NativeView if viewport.view_kind == "native" else QtInteractor
    assert viewport.interactive and isinstance(viewport.plotter, kind)


def test_interactor_shows_a_mesh_and_updates_it_in_place(viewport, qtbot, tmp_path):
    f = net()
    viewport.show_values("surface", {"mesh": mesh_of(f.points)})
    viewport.show_values("net", {"net": f})
    with qtbot.waitSignal(viewport.rendered, timeout=5000):
        pass
    ds = viewport.actors_for("surface")["mesh"]
    before = viewport.image()
    moved = mesh_of(net(0.9).points)
    viewport.show_values("surface", {"mesh": moved})
    assert viewport.actors_for("surface")["mesh"] is ds and np.allclose(ds.points, moved.vertices)
    after = viewport.image()
    assert np.abs(before.astype(int) - after.astype(int)).mean() > 0.5  # the picture follows the points

    path = viewport.screenshot(tmp_path / "interactor.png")
    img = viewport.image()
    assert path.stat().st_size > 1000
    bg = np.array([0x1B, 0x1E, 0x23])
    assert (np.abs(img.astype(int) - bg).max(-1) > 40).mean() > 0.05  # not blank


def test_interactor_fields_highlight_and_presets(viewport):
    f = net()
    viewport.show_values("rul", {"field": Field(f.points, f.points[:-1, :-1, 2], "face", "z", "m")})
    viewport.set_highlight({"rul"})
    for preset in ("top", "front", "iso"):
        viewport.set_camera(preset)
        assert viewport.image().std() > 5.0
    assert "z [m]" in viewport.plotter.scalar_bars
    viewport.clear()
    assert viewport.node_ids() == []
