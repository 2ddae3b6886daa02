"""GUI test fixtures: a registry with the node library, the demo nodes and two test nodes,
and a studio main window that never blocks on a dialog."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fixtures"))

import demo_nodes  # noqa: E402

from graph_engine.node import In, Node, NodeError, Out, Param  # noqa: E402
from graph_engine.registry import Registry  # noqa: E402
from graph_engine.types import FLOAT  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


class Boom(Node):
    """Passes x through; raises an unexpected exception when x > limit."""

    type_id = "test.boom"
    inputs = (In("x", FLOAT, optional=True, default=0.0),)
    params = (Param("limit", "float", 1.0, min=-1e6, max=1e6),)
    outputs = (Out("value", FLOAT),)

    def compute(self, ctx, x, limit):
        if x > limit:
            raise RuntimeError(f"x = {x} is over {limit}")
        return {"value": x}


class Slow(Node):
    """Sleeps ``seconds`` in small steps (checking for cancellation), outputs x + 1."""

    type_id = "test.slow"
    inputs = (In("x", FLOAT, optional=True, default=0.0),)
    params = (Param("seconds", "float", 0.2, min=0.0, max=60.0),)
    outputs = (Out("value", FLOAT),)
    cacheable = False

    def compute(self, ctx, x, seconds):
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            ctx.check_cancelled()
            time.sleep(0.005)
        return {"value": float(x) + 1.0}


class Fail(Node):
    """Always fails with a NodeError naming its param."""

    type_id = "test.fail"
    params = (Param("why", "str", "no reason"),)
    outputs = (Out("value", FLOAT),)

    def compute(self, ctx, why):
        raise NodeError(f"param 'why': failing on purpose ({why})")


@pytest.fixture(scope="session")
def registry():
    import nodes.library

    reg = Registry()
    nodes.library.register(reg)
    demo_nodes.register(reg)
    for cls in (Boom, Slow, Fail):
        reg.register(cls)
    return reg


@pytest.fixture
def make_window(qapp, qtbot, tmp_path, registry, monkeypatch):
    """``make_window(viewport=False, plots=False, **kw)`` -> a shown QtMainWindow (closed at teardown)."""
    from PySide6.QtCore import QSettings

    import gui.qt_main_window as mw
    from gui.theme import apply_dark_theme

    apply_dark_theme(qapp)
    answers = {"save": "discard"}
    monkeypatch.setattr(mw, "ask_save_changes", lambda parent, name: answers["save"])
    monkeypatch.setattr(mw, "show_error", lambda parent, title, text: answers.setdefault("errors", []).append(text))
    made = []

    def make(*, viewport=False, plots=False, size=(1200, 800), **kw):
        settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
        kw.setdefault("recovery_directory", tmp_path / "recovery")
        w = mw.QtMainWindow(registry=registry, settings=settings, viewport=viewport, plots=plots, **kw)
        w.resize(*size)
        w.show()
        qtbot.waitExposed(w)
        w.answers = answers
        made.append(w)
        return w

    yield make
    answers["save"] = "discard"
    for w in made:
        w.close()
        w.deleteLater()
    qapp.processEvents()


@pytest.fixture
def plots(qtbot):
    """The plots dock alone, shown."""
    from gui.qt_plots import QtPlots

    w = QtPlots()
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    return w


@pytest.fixture
def offscreen_viewport(qtbot):
    """A shown off-screen 3D view, 320 x 260 (its plotter closed at teardown)."""
    from gui.qt_viewport import QtViewport

    vp = QtViewport(interactive=False)
    qtbot.addWidget(vp)
    vp.resize(320, 260)
    vp.show()
    qtbot.waitExposed(vp)
    yield vp
    vp.close_plotter()


def wait_eval(window, timeout=30.0):
    assert window.wait_for_evaluation(timeout), "evaluation did not finish"
