"""The studio with its OpenGL viewport on a real X server (Xvfb): selection forces no render, a hidden
dock renders nothing, the camera frames the surface after an error, an open bound is refused with its
reason, and a node type that is not installed round-trips byte for byte."""
from __future__ import annotations

import math

import pytest

pytest.importorskip("pyvistaqt")
pytest.importorskip("pytestqt")

from gui.qt_main_window import examples_dir  # noqa: E402


def _thomsen(w):
    assert w.open_example(examples_dir() / "thomsen.json")
    assert w.wait_for_evaluation(120)
    assert w.viewport.interactive
    return w


def test_selecting_a_node_forces_no_render(studio, qtbot):
    w = _thomsen(studio())
    vp = w.viewport
    qtbot.wait(700)                                   # settled: the last frame and its refinement are done
    before = vp.vtk_renders
    w.scene.select_nodes(["panels"])                  # a table: nothing of it is drawn
    qtbot.wait(500)
    assert vp.vtk_renders == before
    w.scene.select_nodes(["surface"])
    assert vp.vtk_renders == before                   # nothing rendered inside the selection itself
    qtbot.wait(700)
    assert 1 <= vp.vtk_renders - before <= 2          # its outline: the next frame (and its refinement)
    assert vp.highlighted() == {"surface"}


def test_a_hidden_viewport_dock_renders_nothing(studio, qtbot):
    w = _thomsen(studio())
    vp = w.viewport
    w.viewport_dock.hide()
    qtbot.wait(300)
    before, built = vp.vtk_renders, w.previews.built
    w.scene.edit_param("normals", "alpha", 0.9)
    assert w.wait_for_evaluation(120)
    qtbot.wait(500)
    assert vp.vtk_renders == before
    w.viewport_dock.show()
    assert w.wait_for_evaluation(120)
    qtbot.waitUntil(lambda: vp.vtk_renders > before, timeout=5000)
    assert w.previews.built > built


def test_the_camera_frames_the_surface_after_an_error(studio):
    w = _thomsen(studio())
    vp = w.viewport
    b = vp.actors_for("surface")["net"].bounds
    assert vp.in_view(b, 0.01)
    w.scene.edit_param("normals", "v_min", -800.0)    # the co-normal net fails: the view empties
    assert w.wait_for_evaluation(120) and not vp.node_ids()
    # a larger surface comes back, in one edit: two edits may be two evaluations, the first of which
    # brings the old surface back (framed) and the second grows it under the camera the view then keeps
    w.scene.edit_param("normals", "v_min", -2.2)
    assert w.wait_for_evaluation(120)
    grown = vp.actors_for("surface")["net"].bounds
    assert (grown[5] - grown[4]) > 1.5 * (b[5] - b[4])
    assert vp.in_view(grown, 0.01)                     # framed, not overflowing the view


def test_an_open_bound_is_refused_with_its_reason(studio):
    w = _thomsen(studio(plots=False))
    w.scene.select_nodes(["normals"])
    alpha = w.inspector.editors["alpha"]
    alpha.spin.setValue(math.pi / 2)
    assert w.graph.node("normals").params["alpha"] == 0.6
    assert "must be < 1.5707963267948966" in alpha.message.text() and alpha.message.isVisible()
    alpha.slider.setValue(alpha.slider.maximum())
    assert 1.5 < w.graph.node("normals").params["alpha"] < math.pi / 2
    assert w.wait_for_evaluation(120)
    assert w.evaluation.states["surface"].status == "ok"


def test_a_placeholder_node_round_trips_byte_for_byte(studio, tmp_path):
    w = studio(plots=False)
    text = (examples_dir() / "thomsen.json").read_text(encoding="utf-8")
    from graph_engine import fileformat

    canonical = fileformat.dumps(fileformat.loads(text, registry=w.registry))
    foreign = canonical.replace('"type": "analyze.panels"', '"type": "survey.panels"')
    assert foreign != canonical
    path = tmp_path / "foreign.json"
    path.write_bytes(foreign.encode("utf-8"))
    assert w.open_file(path) and w.wait_for_evaluation(120)
    assert w.scene.node_items["panels"].shown_status() == "missing"
    assert w.evaluation.states["schedule"].status in ("stale", "blocked")
    out = tmp_path / "out.json"
    assert w.save_as(out)
    assert out.read_bytes() == path.read_bytes()
