"""Files, unsaved changes, autosave and crash recovery, the shipped examples, screenshots."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QImage

import gui.qt_main_window as mw
from graph_engine import fileformat
from gui.recovery import find_recoveries

pytestmark = pytest.mark.gui

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((REPO / "examples").glob("*.json"))


def _small_graph(w):
    s = w.scene
    a = s.add_node("demo.number", (0, 0))
    b = s.add_node("demo.scale", (260, 20))
    s.link(f"{a}.value", f"{b}.x")
    s.edit_param(b, "factor", 3.0)
    return a, b


def test_save_open_round_trip_title_and_recent_files(make_window, tmp_path):
    w = make_window()
    assert w.windowTitle().startswith("untitled") and not w.isWindowModified()
    _small_graph(w)
    assert w.isWindowModified() and w.is_modified
    path = tmp_path / "roof.json"
    text = fileformat.dumps(w.graph)
    assert w.save_as(path)
    assert path.read_text(encoding="utf-8") == text
    assert w.windowTitle() == "roof.json[*] — hyparflow studio" and not w.isWindowModified()
    assert w.recent.paths()[0] == str(path.resolve())

    assert w.new_document() and len(w.graph) == 0
    assert w.open_file(path)
    assert fileformat.dumps(w.graph) == text
    assert not w.is_modified and w.path == path.resolve()
    assert set(w.scene.node_items) == set(w.graph.node_ids()) and len(w.scene.wires) == 1
    # an edit, undone, is clean again
    w.scene.edit_param("scale1", "factor", 5.0)
    assert w.is_modified
    w.undo_stack.undo()
    assert not w.is_modified
    # a broken file is refused with the engine's message and the document stays
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "hyparflow-graph", "version": 1, "nodes": [{"id": "x", "type": "No.such"}]}')
    assert not w.open_file(bad)
    assert "No.such" in w.answers["errors"][-1]
    assert w.path == path.resolve()


def test_unsaved_changes_ask_save_discard_or_cancel(make_window, tmp_path, monkeypatch):
    w = make_window()
    _small_graph(w)
    asked = []
    monkeypatch.setattr(mw, "ask_save_changes", lambda parent, name: asked.append(name) or "cancel")
    assert not w.new_document()
    assert asked == ["untitled"] and len(w.graph) == 2
    assert not w.close()                                     # cancel keeps the window open
    assert w.isVisible()

    target = tmp_path / "kept.json"
    monkeypatch.setattr(mw, "ask_save_path", lambda parent, start: str(target))
    monkeypatch.setattr(mw, "ask_save_changes", lambda parent, name: "save")
    assert w.new_document()                                   # saved first, then a new graph
    assert fileformat.load(target, registry=w.registry).node_ids() == ["number1", "scale1"]
    assert len(w.graph) == 0

    _small_graph(w)
    monkeypatch.setattr(mw, "ask_save_changes", lambda parent, name: "discard")
    assert w.open_file(target) and len(w.graph) == 2


def _crash_files(rec_dir, session, text, info):
    """The files a studio session leaves when it is killed: its autosave, side file and (unheld) lock."""
    (rec_dir / f"autosave-{session}.json").write_text(text, encoding="utf-8")
    (rec_dir / f"autosave-{session}.info.json").write_text(json.dumps(dict(info, session=session)),
                                                            encoding="utf-8")
    (rec_dir / f"autosave-{session}.lock").write_text("", encoding="utf-8")


def test_autosave_writes_a_recovery_file_and_a_crash_is_offered_back(make_window, tmp_path, monkeypatch, qtbot):
    rec_dir = tmp_path / "recovery"
    w = make_window(autosave_interval_ms=50, recovery_directory=rec_dir)
    _small_graph(w)
    qtbot.waitUntil(lambda: w.autosaver.path.exists(), timeout=3000)   # the timer wrote it
    text = fileformat.dumps(w.graph)
    assert w.autosaver.path.read_text(encoding="utf-8") == text
    assert w.autosaver.path.name == f"autosave-{w.autosaver.session}.json"
    # a clean save removes it; an edit writes it again
    assert w.save_as(tmp_path / "doc.json") and not w.autosaver.path.exists()
    w.scene.edit_param("scale1", "factor", 7.0)
    qtbot.waitUntil(lambda: w.autosaver.path.exists(), timeout=3000)
    crashed = w.autosaver.path.read_text(encoding="utf-8")

    # simulate the crash: a session that is gone (nobody holds its lock)
    info = json.loads(w.autosaver.info_path.read_text())
    assert info["source"] == str((tmp_path / "doc.json").resolve())
    _crash_files(rec_dir, "4242-1-dead", crashed, info)
    assert [r.session for r in find_recoveries(rec_dir)] == ["4242-1-dead"]   # our own live file is not offered

    offered = []
    monkeypatch.setattr(mw, "ask_recover", lambda parent, rec: offered.append(rec) or "recover")
    w2 = make_window(recovery_directory=rec_dir)
    assert w2.offer_recovery()
    assert [r.session for r in offered] == ["4242-1-dead"]
    assert fileformat.dumps(w2.graph) == crashed
    assert w2.graph.node("scale1").params["factor"] == 7.0
    assert w2.is_modified and w2.path == (tmp_path / "doc.json").resolve()
    assert not (rec_dir / "autosave-4242-1-dead.json").exists()       # taken over by w2's own autosave
    assert w2.autosaver.path.read_text(encoding="utf-8") == crashed

    # "later" keeps it for the next start; "discard" removes it
    _crash_files(rec_dir, "4242-2-dead", crashed, info)
    monkeypatch.setattr(mw, "ask_recover", lambda parent, rec: "later")
    assert not w2.offer_recovery()
    assert (rec_dir / "autosave-4242-2-dead.json").exists()
    monkeypatch.setattr(mw, "ask_recover", lambda parent, rec: "discard")
    assert not w2.offer_recovery()
    assert not list(rec_dir.glob("autosave-4242-2-dead*"))


def test_autosave_is_written_atomically_and_half_written_leftovers_of_dead_studios_go(make_window, tmp_path,
                                                                                       monkeypatch, qtbot):
    rec_dir = tmp_path / "recovery"
    w = make_window(recovery_directory=rec_dir)
    _small_graph(w)
    assert w.autosaver.autosave(force=True)
    before = w.autosaver.path.read_text(encoding="utf-8")
    assert not [p.name for p in rec_dir.iterdir() if ".tmp" in p.name]   # no temporary file stays
    # a rename that fails leaves the last recovery file whole and says why
    w.scene.edit_param("scale1", "factor", 9.0)

    def no_rename(*a, **k):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", no_rename)
        assert not w.autosaver.autosave(force=True)
    assert "No space left on device" in w.autosaver.last_error
    assert w.autosaver.path.read_text(encoding="utf-8") == before
    assert not [p.name for p in rec_dir.iterdir() if ".tmp" in p.name]
    # a studio killed while writing leaves its temporary file: the next look for recoveries removes it,
    # not one that a live studio is writing
    dead = rec_dir / f".autosave-4242-1-dead.{2**22 + 7}-0123abcd.tmp.json"
    live = rec_dir / f".autosave-{w.autosaver.session}.{os.getpid()}-0123abcd.tmp.json"
    for p in (dead, live):
        p.write_text("{", encoding="utf-8")
    assert find_recoveries(rec_dir, own_session=w.autosaver.session) == []
    assert not dead.exists() and live.exists()


def test_a_restarted_studio_with_the_same_pid_is_offered_the_crashed_work(make_window, tmp_path, monkeypatch,
                                                                          qtbot):
    """In a container the studio restarts as the same pid: the crashed session's file is not taken for its
    own, its autosaves go elsewhere, and the crashed work is offered (also when a file is opened)."""
    rec_dir = tmp_path / "recovery"
    rec_dir.mkdir()
    w0 = make_window(recovery_directory=tmp_path / "scratch")
    _small_graph(w0)
    eleven = fileformat.dumps(w0.graph)
    crashed = f"{os.getpid()}-1700000000000-0badcafe"                      # the same pid, an earlier start
    _crash_files(rec_dir, crashed, eleven, {"pid": os.getpid(), "source": None, "saved_at": 1.0})
    doc = tmp_path / "other.json"
    doc.write_text(fileformat.dumps(w0.graph), encoding="utf-8")

    w = make_window(autosave_interval_ms=50, recovery_directory=rec_dir)
    assert w.autosaver.session != crashed and w.autosaver.session.startswith(f"{os.getpid()}-")
    assert w.open_file(doc)                                                # a start with a file
    w.scene.edit_param("scale1", "factor", 9.0)
    qtbot.waitUntil(lambda: w.autosaver.path.exists(), timeout=3000)
    assert (rec_dir / f"autosave-{crashed}.json").read_text(encoding="utf-8") == eleven   # not overwritten
    offered = []
    monkeypatch.setattr(mw, "ask_recover", lambda parent, rec: offered.append(rec.session) or "later")
    assert not w.offer_recovery()
    assert offered == [crashed]

    # a session that still runs (it holds its lock) is never offered, whatever its pid
    from gui.recovery import SessionLock

    alive = SessionLock(rec_dir / f"autosave-{crashed}.lock")
    assert alive.acquire()
    try:
        assert find_recoveries(rec_dir) == []          # neither it nor this studio's own live session
    finally:
        alive.release()
    assert [r.session for r in find_recoveries(rec_dir, own_session=w.autosaver.session)] == [crashed]


RESTART = r"""
import os, sys
from PySide6.QtWidgets import QApplication
app = QApplication([])
from gui.qt_main_window import QtMainWindow
w = QtMainWindow(viewport=False, plots=False, recovery_directory=sys.argv[1])
if sys.argv[2] == "crash":
    g = w.scene
    a = g.add_node("input.number", (0, 0))
    w.autosaver.autosave(force=True)
    print(w.autosaver.session, flush=True)
    os._exit(9)                                   # killed: no clean exit
from gui.recovery import find_recoveries
print(",".join(r.session for r in find_recoveries(sys.argv[1], own_session=w.autosaver.session)))
w.autosaver.close()
"""


def test_a_killed_studio_leaves_work_that_the_next_one_finds(tmp_path):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    run = lambda mode: subprocess.run([sys.executable, "-c", RESTART, str(tmp_path / "rec"), mode], env=env,  # noqa: E731
                                      capture_output=True, text=True, timeout=120, cwd=REPO)
    first = run("crash")
    assert first.returncode == 9, first.stderr[-2000:]
    session = first.stdout.split()[-1]
    second = run("look")
    assert second.returncode == 0, second.stderr[-2000:]
    assert second.stdout.strip() == session


@pytest.mark.skipif(not EXAMPLES, reason="no shipped examples")
def test_open_every_shipped_example_and_evaluate(make_window):
    w = make_window()
    listed = [p.name for p, _title in mw.list_examples()]
    assert listed == [p.name for p in EXAMPLES]
    for path in EXAMPLES:
        assert w.open_example(path), path
        assert w.wait_for_evaluation(120), path
        states = w.evaluation.states
        assert set(states) == set(w.graph.node_ids()), path
        bad = {n: (s.status, s.messages) for n, s in states.items() if s.status in ("error", "blocked")}
        assert not bad, f"{path.name}: {bad}"
        assert w.windowTitle().startswith(f"{path.name} (example)")
        for node_id, item in w.scene.node_items.items():
            assert item.state is not None and item.state.status == states[node_id].status


def _image_stats(path):
    img = QImage(str(path))
    assert not img.isNull()
    ptr = img.convertToFormat(QImage.Format_RGB888)
    arr = np.frombuffer(ptr.constBits(), np.uint8, ptr.sizeInBytes()).reshape(ptr.height(), ptr.bytesPerLine())
    rgb = arr[:, : 3 * ptr.width()].reshape(ptr.height(), ptr.width(), 3).copy()  # own the pixels: ptr dies here
    return img.width(), img.height(), rgb


@pytest.mark.skipif(not (REPO / "examples" / "thomsen.json").exists(), reason="no thomsen example yet")
def test_screenshot_of_the_main_window_with_the_thomsen_example(make_window, tmp_path):
    w = make_window(viewport=True, plots=True, size=(1600, 1000))
    assert w.open_example(REPO / "examples" / "thomsen.json")
    assert w.wait_for_evaluation(120)
    shown = [n for n in w.graph.node_ids() if w.viewport.actors_for(n)]
    assert shown, "the viewport shows nothing"
    out = w.save_screenshot(tmp_path / "studio.png")
    width, height, rgb = _image_stats(out)
    assert (width, height) == (1600, 1000)
    # the viewport area holds a rendered picture, not a flat background
    vp = w.viewport.mapTo(w, w.viewport.rect().topLeft())
    area = rgb[vp.y(): vp.y() + w.viewport.height(), vp.x(): vp.x() + w.viewport.width()]
    assert area.std() > 10
    colours = np.unique(area.reshape(-1, 3)[::7], axis=0)
    assert len(colours) > 200


def _env_without_display():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    return env


@pytest.mark.skipif(__import__("shutil").which("xvfb-run") is None, reason="needs xvfb-run")
def test_a_bad_view_setting_is_refused_in_one_line(tmp_path):
    env = dict(os.environ, QT_QPA_PLATFORM="xcb", HYPARFLOW_VIEW="vulkan", HYPARFLOW_RECOVERY_DIR=str(tmp_path))
    env.pop("DISPLAY", None)
    r = subprocess.run(["xvfb-run", "-a", sys.executable, "-m", "gui"], env=env, capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == ("hyparflow studio: HYPARFLOW_VIEW: expected one of native, opengl-widget, "
                                "got 'vulkan'")


def test_no_display_says_so_in_one_line_and_exits_2():
    r = subprocess.run([sys.executable, "-m", "gui"], env=_env_without_display(), capture_output=True, text=True,
                       timeout=60, cwd=REPO)
    assert r.returncode == 2
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "QT_QPA_PLATFORM=offscreen" in lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.skipif(not (REPO / "examples" / "thomsen.json").exists(), reason="no thomsen example yet")
def test_cli_studio_screenshot(tmp_path):
    out = tmp_path / "studio.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", HYPARFLOW_RECOVERY_DIR=str(tmp_path / "rec"))
    r = subprocess.run([sys.executable, "-m", "graph_engine", "studio", str(REPO / "examples" / "thomsen.json"),
                        "--screenshot", str(out)], env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "propagateSizeHints" not in r.stderr     # the offscreen platform's per-window notice is not repeated
    width, height, rgb = _image_stats(out)
    assert (width, height) == (1600, 1000) and rgb.std() > 10
    assert not list((tmp_path / "rec").glob("autosave-*"))   # a clean exit leaves no recovery file


STRESS = r"""
from PySide6.QtCore import QCoreApplication, QObject, Signal
app = QCoreApplication([])
class Source(QObject):
    changed = Signal(object, object)
    flag = Signal(bool)
src = Source()
seen = []
src.changed.connect(lambda v, k: seen.append(v))
src.flag.connect(lambda b: seen.append(b))
for i in range(6000):
    src.changed.emit(float(i), None)
    src.flag.emit(i % 2 == 0)
assert len(seen) == 12000, len(seen)
print("ok", len(seen))
"""


def test_pyside_signal_stress_in_a_subprocess():
    """Thousands of Python-side emits must not abort the interpreter (PySide6 6.12.0 on 3.11 does)."""
    r = subprocess.run([sys.executable, "-c", STRESS], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, QT_QPA_PLATFORM="offscreen"))
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert r.stdout.split() == ["ok", "12000"]


def test_a_sweep_plots_a_metric_against_a_param(make_window):
    from gui.qt_sweep import QtSweepDialog, scalar_outputs, sweepable_params

    w = make_window(plots=True)
    s = w.scene
    normals = s.add_node("net.thomsen", (0, 0))
    s.edit_param(normals, "u_count", 5)
    s.edit_param(normals, "v_count", 5)
    surface = s.add_node("transform.lelievre", (260, 0))
    smooth = s.add_node("analyze.smoothness", (520, 0))
    s.link(f"{normals}.net", f"{surface}.normals")
    s.link(f"{surface}.net", f"{smooth}.net")
    assert f"{normals}.alpha" in [n for n, _ in sweepable_params(w.graph)]
    assert f"{smooth}.c1_angle" in scalar_outputs(w.graph)
    dialog = QtSweepDialog(w.graph, w)
    dialog.param.setCurrentIndex(dialog.param.findData(f"{normals}.alpha"))
    assert (dialog.start.value(), dialog.stop.value()) == pytest.approx((0.0, 1.5707963), abs=1e-6)
    dialog.close()
    assert w.start_sweep(f"{normals}.alpha", 0.2, 1.2, 4, f"{smooth}.star_planarity")
    assert w.sweeper.wait(60)
    rows = w.sweeper.rows
    assert [round(r[f"{normals}.alpha"], 6) for r in rows] == [0.2, 0.533333, 0.866667, 1.2]
    assert all(r["state"] in ("ok", "warning") and r[f"{smooth}.star_planarity"] < 1e-9 for r in rows)
    item = w.plots.sweep_item
    xs, ys = item.getData()
    np.testing.assert_allclose(xs, [r[f"{normals}.alpha"] for r in rows])


@pytest.mark.skipif(not (REPO / "examples" / "thomsen.json").exists(), reason="no thomsen example yet")
@pytest.mark.skipif(__import__("shutil").which("xvfb-run") is None, reason="needs xvfb-run")
@pytest.mark.parametrize("view", ["native", "opengl-widget"])
def test_cli_screenshot_with_the_interactive_viewport_on_a_virtual_x_server(tmp_path, view):
    """Under xcb the viewport is a native window or pyvistaqt's OpenGL widget, which QWidget.grab()
    misses: its own rendering is painted in, so the picture's viewport area is not a flat background;
    and the studio exits cleanly (status 0: no crash as its windows and VTK's go)."""
    out = tmp_path / "studio_xcb.png"
    env = dict(os.environ, QT_QPA_PLATFORM="xcb", HYPARFLOW_RECOVERY_DIR=str(tmp_path / "rec"), HYPARFLOW_VIEW=view)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env.pop("DISPLAY", None)
    r = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1920x1200x24", sys.executable, "-m", "gui",
                        str(REPO / "examples" / "thomsen.json"), "--screenshot", str(out)],
                       env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Segmentation" not in r.stderr and "X Error" not in r.stderr, r.stderr[-2000:]
    width, height, rgb = _image_stats(out)
    assert (width, height) == (1600, 1000)
    right = rgb[80:600, 1050:1580]            # the 3D view's area in the default layout
    assert right.std() > 10 and len(np.unique(right.reshape(-1, 3)[::5], axis=0)) > 200


def test_quitting_without_closing_keeps_unsaved_work_for_recovery(make_window, tmp_path):
    w = make_window(recovery_directory=tmp_path / "rec")
    _small_graph(w)
    w.on_quit()
    assert w.autosaver.path.read_text(encoding="utf-8") == fileformat.dumps(w.graph)
    w2 = make_window(recovery_directory=tmp_path / "rec2")
    w2.on_quit()                                   # nothing unsaved: nothing left behind
    assert not w2.autosaver.path.exists()


@pytest.mark.skipif(not (REPO / "examples" / "thomsen.json").exists(), reason="no thomsen example yet")
def test_an_example_opens_laid_out_and_clean(make_window):
    w = make_window()
    assert w.open_example(REPO / "examples" / "thomsen.json")
    assert not w.scene.overlapping()
    assert not w.is_modified and w.undo_stack.count() == 0
    assert w.path is None                                  # saving asks for a name: the example stays as shipped


SWEEP_DIALOG = r"""
import sys
from PySide6.QtWidgets import QApplication
app = QApplication([])
from graph_engine import fileformat
from graph_engine.registry import default_registry
from gui.qt_sweep import QtSweepDialog
graph = fileformat.load(sys.argv[1], registry=default_registry())
dialog = QtSweepDialog(graph)
dialog.show()
app.processEvents()
picture = dialog.grab()                 # paints through QPaintDevice.metric
assert not picture.isNull() and picture.width() > 100
print("ok", dialog.spec()[4])
"""


def test_the_sweep_dialog_paints_into_a_picture(tmp_path):
    """Its widgets must not shadow Qt's virtuals (a ``metric`` attribute crashed any grab or print)."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    r = subprocess.run([sys.executable, "-c", SWEEP_DIALOG, str(REPO / "examples" / "thomsen.json")], env=env,
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("ok ")


def test_bake_selection_writes_the_selected_geometry_to_one_3dm_in_one_click(make_window, qtbot, tmp_path):
    rhino3dm = pytest.importorskip("rhino3dm")
    w = make_window()
    s = w.scene
    n = s.add_node("net.thomsen", (0, 0))
    s.edit_param(n, "u_count", 5)
    s.edit_param(n, "v_count", 4)
    f = s.add_node("transform.lelievre", (300, 0))
    rul = s.add_node("surface.rulings", (600, 0))
    num = s.add_node("demo.number", (0, 300))
    s.link(f"{n}.net", f"{f}.normals")
    s.link(f"{f}.net", f"{rul}.net")
    s.set_nickname(f, "roof")
    assert w.save_as(tmp_path / "roof.json") and w.wait_for_evaluation()
    s.select_nodes([f, rul, num])
    with qtbot.waitSignal(w.baked, timeout=30000) as got:
        w.bake_action.trigger()                                   # Ctrl+B: no dialog
    report, error = got.args
    assert error == "" and report.path == tmp_path / "roof.bake.3dm"
    model = rhino3dm.File3dm.Read(str(report.path))
    layers = {model.Layers[k].Index: model.Layers[k].Name for k in range(len(model.Layers))}
    objects = [(layers[o.Attributes.LayerIndex], o.Attributes.Name, o.Geometry) for o in model.Objects]
    patches = [g for layer, name, g in objects if layer == "roof" and "patch" in name]
    assert len(patches) == 4 * 3 and len([1 for layer, name, _ in objects if layer == "roof" and "row" in name]) == 5
    # each patch is the bilinear patch of its quad: corners exactly the net's
    pts = w.evaluation.values(f)["net"].points
    srf = next(g for layer, name, g in objects if name == "net patch 1,2")
    corner = srf.PointAt(srf.Domain(0).T1, srf.Domain(1).T1)
    assert np.allclose([corner.X, corner.Y, corner.Z], pts[2, 3], atol=1e-12)
    rulings = [1 for layer, name, g in objects if layer == rul]
    assert len(rulings) == len(w.evaluation.values(rul)["lines"].segments)
    assert "no result" not in w.statusBar().currentMessage() and "left out" in w.statusBar().currentMessage()
    # nothing to bake is said, and no file is written
    s.select_nodes([num])
    assert w.bake_selection(tmp_path / "none.3dm")
    qtbot.waitUntil(lambda: "bake failed" in w.statusBar().currentMessage(), timeout=10000)
    assert not (tmp_path / "none.3dm").exists()
