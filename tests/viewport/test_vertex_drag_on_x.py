"""Drag Vertices with the interactive viewport (a native window, as on X11) on a real X server: the mouse
events reach the tool before VTK's trackball, the projection matches VTK's own, and a press away
from the net still orbits."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvistaqt")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402
from PySide6.QtGui import QMouseEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from gui.qt_main_window import examples_dir  # noqa: E402
from nodes.geometry.analysis import smoothness  # noqa: E402

_TYPES = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
          "release": QEvent.Type.MouseButtonRelease}


def mouse(widget, kind, x, y):
    pos = QPointF(x, y)
    left = Qt.MouseButton.LeftButton
    which = Qt.MouseButton.NoButton if kind == "move" else left
    held = Qt.MouseButton.NoButton if kind == "release" else left
    QApplication.sendEvent(widget, QMouseEvent(_TYPES[kind], pos, widget.mapToGlobal(pos), which, held,
                                               Qt.KeyboardModifier.NoModifier))


def test_a_vertex_drag_on_the_interactor_pins_the_vertex_and_leaves_the_camera(studio, qtbot):
    w = studio(plots=False)
    assert w.open_example(examples_dir() / "fit_roof.json")
    assert w.wait_for_evaluation(120)
    vp = w.viewport
    assert vp.interactive and vp.view_kind == "native"   # the view X11 gets
    w.scene.select_nodes(["fit"])
    w.viewport.actions_by_name["drag"].trigger()    # (its key, G, is typed in the offscreen test)
    assert w.vertex_drag.enabled
    qtbot.wait(300)
    net = np.array(w.evaluation.values("fit")["net"].points)
    p = net[8, 6]
    x, y = vp.project(p)[0]
    # the numpy projection is VTK's: display coordinates (pixels, y up) over the device pixel ratio
    ren = vp.plotter.renderer
    ren.SetWorldPoint(*p, 1.0)
    ren.WorldToDisplay()
    dx, dy, _ = ren.GetDisplayPoint()
    ratio = vp.view_widget.devicePixelRatioF()
    assert np.allclose((x, y), (dx / ratio, vp.view_widget.height() - dy / ratio), atol=1.0)

    view = vp.view_widget
    camera = vp.camera_state()
    steps = w.undo_stack.count()
    mouse(view, "press", x, y)
    for k in range(1, 4):
        mouse(view, "move", x + 6 * k, y)
        qtbot.wait(20)
    mouse(view, "release", x + 18, y)
    assert vp.camera_state() == camera              # VTK's trackball never saw the drag
    assert w.undo_stack.count() == steps + 1
    pin = w.graph.node("fit").params["pins"][0]
    assert pin[:2] == [8, 6]
    assert np.allclose(vp.project(pin[2:])[0], (x + 18, y), atol=1e-6)
    assert w.wait_for_evaluation(120)
    f = np.array(w.evaluation.values("fit")["net"].points)
    assert np.linalg.norm(f[8, 6] - pin[2:]) < 0.1 * np.linalg.norm(np.subtract(pin[2:], p))
    assert max(smoothness(f).values()) <= 1e-9

    # away from the markers, the left button orbits as before
    mouse(view, "press", 4, 4)
    mouse(view, "move", 60, 30)
    mouse(view, "release", 60, 30)
    assert vp.camera_state() != camera
