"""Tests that hold a real interactive 3D view (a native X window, or pyvistaqt's ``QtInteractor``,
an OpenGL widget): they need an X server.

They run in their own pytest process, ``make test-viewport``: ``QT_QPA_PLATFORM=xcb xvfb-run -a
pytest -p no:xvfb tests/viewport``. The virtual X server (Xvfb) outlives the process, as a desktop
outlives the studio: VTK's X render window keeps an X connection to the process's exit, and an X
server stopped before that (the pytest-xvfb plugin stops its own at the end of the session) makes
the exit fail. Anywhere else (the main run uses the ``offscreen`` platform, where a QOpenGLWidget
cannot make a context and creating one crashes the process) every test here is skipped before any
widget exists.

Render windows: ``QtInteractor`` always makes its own ``vtkGenericOpenGLRenderWindow`` inside
the Qt widget and the native view its own ``vtkXOpenGLRenderWindow``, so
``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` (the test-wide default for off-screen plotters)
affects neither. It is kept, so an off-screen ``pyvista.Plotter`` in the same process still uses EGL.
``PYVISTA_OFF_SCREEN=true`` would make ``QtInteractor`` render off-screen by default; the
viewport passes ``off_screen=False`` explicitly.
"""
from __future__ import annotations

import os

import pytest

REASON = "needs QT_QPA_PLATFORM=xcb and an X server (run: make test-viewport)"


def x_server_available() -> bool:
    return os.environ.get("QT_QPA_PLATFORM") == "xcb" and bool(os.environ.get("DISPLAY"))


@pytest.fixture(autouse=True)
def _needs_x_server():
    if not x_server_available():
        pytest.skip(REASON)


def pytest_collection_modifyitems(config, items):
    here = os.path.dirname(__file__)
    for item in items:
        if str(item.fspath).startswith(here):
            item.add_marker(pytest.mark.viewport)


@pytest.fixture
def studio(qapp, qtbot, tmp_path, monkeypatch):
    """``studio(**kw)`` -> a shown main window with the interactive viewport (closed at teardown)."""
    import sys
    from pathlib import Path

    from PySide6.QtCore import QSettings

    import gui.qt_main_window as mw
    from gui.theme import apply_dark_theme

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fixtures"))
    import demo_nodes

    import nodes.library
    from graph_engine.registry import Registry

    registry = Registry()
    nodes.library.register(registry)
    demo_nodes.register(registry)
    apply_dark_theme(qapp)
    monkeypatch.setattr(mw, "ask_save_changes", lambda parent, name: "discard")
    errors = []
    monkeypatch.setattr(mw, "show_error", lambda parent, title, text: errors.append(text))
    made = []

    def make(*, plots=True, size=(1300, 850)):
        w = mw.QtMainWindow(registry=registry, settings=QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat),
                            recovery_directory=tmp_path / "rec", viewport=True, plots=plots)
        w.resize(*size)
        w.show()
        qtbot.waitExposed(w)
        w.errors = errors
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()
        w.deleteLater()
    qapp.processEvents()
