"""``hyparflow studio [GRAPH] [--screenshot FILE.png]``: start the desktop app.

With ``--screenshot`` the studio opens GRAPH, waits for its evaluation to
finish, writes a picture of the whole main window and exits (this is how the
README's pictures are made; it works headless with ``QT_QPA_PLATFORM=offscreen``).
If the file's layout makes node boxes overlap, the nodes are arranged first
(View ▸ Arrange Nodes) so the picture is readable; the file is not written.
Without a display and without ``QT_QPA_PLATFORM`` it says so in one line and
exits with status 2.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["main", "has_display", "NO_DISPLAY_MESSAGE"]

NO_DISPLAY_MESSAGE = (
    "hyparflow studio: no display: set DISPLAY or run with QT_QPA_PLATFORM=offscreen "
    "(e.g. QT_QPA_PLATFORM=offscreen hyparflow studio GRAPH --screenshot out/studio.png)"
)


def has_display(environ=None) -> bool:
    """Whether Qt can show windows here (or was told which platform to use)."""
    env = os.environ if environ is None else environ
    if env.get("QT_QPA_PLATFORM"):
        return True
    if sys.platform.startswith(("win", "darwin")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hyparflow studio", description="the hyparflow desktop app: node editor and 3D view")
    p.add_argument("graph", nargs="?", help="a graph file to open")
    p.add_argument("--screenshot", metavar="FILE.png", help="open GRAPH, wait for its evaluation, save a picture "
                   "of the window and exit")
    p.add_argument("--size", default="1600x1000", help="window size for --screenshot, WIDTHxHEIGHT (default 1600x1000)")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for the evaluation (--screenshot)")
    return p


def main(argv=None) -> int:
    """Run the studio; returns the exit status."""
    args = _parser().parse_args(argv)
    if not has_display():
        print(NO_DISPLAY_MESSAGE)
        return 2
    if args.screenshot and not args.graph:
        print("hyparflow studio: --screenshot needs a GRAPH to open", file=sys.stderr)
        return 2
    if args.screenshot and not args.screenshot.lower().endswith(".png"):
        print(f"hyparflow studio: --screenshot: expected a .png file name, got {args.screenshot!r}", file=sys.stderr)
        return 2
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"hyparflow studio: --size: expected WIDTHxHEIGHT, got {args.size!r}", file=sys.stderr)
        return 2

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from .qt_main_window import QtMainWindow
    from .theme import apply_dark_theme

    _quiet_offscreen_warnings()
    app = QApplication.instance() or QApplication(["hyparflow studio"])
    app.setApplicationName("hyparflow studio")
    app.setOrganizationName("hyparflow")
    apply_dark_theme(app)
    from .qt_viewport import GL_PLATFORMS, view_kind

    if app.platformName() in GL_PLATFORMS:
        try:
            view_kind()   # HYPARFLOW_VIEW, checked before any window exists
        except ValueError as exc:
            print(f"hyparflow studio: {exc}", file=sys.stderr)
            return 2
    settings = None
    if args.screenshot:  # a picture independent of this user's saved layout and recent files
        import tempfile

        from PySide6.QtCore import QSettings

        settings = QSettings(str(Path(tempfile.mkdtemp(prefix="hyparflow-shot-")) / "studio.ini"), QSettings.IniFormat)
    window = QtMainWindow(settings=settings)
    app.aboutToQuit.connect(window.on_quit)  # a quit that skips closeEvent keeps unsaved work
    window.resize(width, height)
    window.show()

    if args.graph:
        path = Path(args.graph)
        if not path.is_file():
            print(f"hyparflow studio: no such graph file: {path}", file=sys.stderr)
            window._on_shutdown()
            window.deleteLater()
            return 2
        if args.screenshot:
            from graph_engine import fileformat

            try:
                fileformat.load(path, registry=window.registry)
            except fileformat.GraphFileError as exc:
                print(f"hyparflow studio: {exc}", file=sys.stderr)
                window._on_shutdown()
                return 2
        window.open_file(path)
    if not args.screenshot and not os.environ.get("HYPARFLOW_NO_AUTOSAVE_PROMPT"):
        # at every start, with or without a file: work a crashed studio autosaved is offered back
        QTimer.singleShot(0, window.offer_recovery)

    if args.screenshot:
        return _screenshot(app, window, Path(args.screenshot), args.timeout)
    status = app.exec()
    return int(status)


#: what the offscreen platform says each time a window's size hints change: harmless, and many a run
_OFFSCREEN_NOISE = "This plugin does not support propagateSizeHints()"


def _quiet_offscreen_warnings() -> None:
    """On the offscreen platform drop its per-window size-hint notice; every other Qt message goes to stderr."""
    if os.environ.get("QT_QPA_PLATFORM", "").split(":")[0] != "offscreen":
        return
    from PySide6.QtCore import qFormatLogMessage, qInstallMessageHandler

    def handler(mode, context, message):
        if message == _OFFSCREEN_NOISE:
            return
        sys.stderr.write(qFormatLogMessage(mode, context, message) + "\n")

    qInstallMessageHandler(handler)


def _screenshot(app, window, out: Path, timeout: float) -> int:
    """Wait for the evaluation, settle the layout, write the picture, quit."""
    import time

    app.processEvents()
    deadline = time.monotonic() + timeout
    if not window.wait_for_evaluation(timeout):
        print(f"hyparflow studio: the evaluation did not finish within {timeout:g} s", file=sys.stderr)
        window._on_shutdown()
        return 1
    # let the docks take their sizes and the viewport render at its final size
    for _ in range(5):
        app.processEvents()
        time.sleep(0.02)
    if window.scene.overlapping():
        # a layout written for smaller boxes: arrange it so the picture is readable (the file is not changed)
        window.scene.arrange()
    window._size_docks()
    app.processEvents()
    window.editor.frame_all()
    sources = [n for n in window.graph.node_ids() if not window.graph.links_into(n) and window.graph.params_of(n)]
    if sources:  # show a node's parameters in the inspector
        window.scene.select_nodes(sources[:1])
    if window.viewport is not None:
        window.viewport.frame_design()  # what opening the document frames: the design surface
    window.wait_for_evaluation(max(1.0, deadline - time.monotonic()))
    path = window.save_screenshot(out)
    print(f"wrote {path}")
    window.undo_stack.setClean()
    window._on_shutdown()
    window.hide()
    window.deleteLater()
    app.processEvents()
    return 0
