"""The studio's main window: node editor, 3D viewport, plots, inspector, messages, files.

One document at a time: a :class:`~graph_engine.graph.Graph`, the file it came
from, and a ``QUndoStack`` of engine commands. The views follow the graph's
events; every evaluation runs on a worker thread (:class:`~gui.qt_evaluation.QtEvaluation`)
and its results colour the nodes, fill the messages and update the previews of
the nodes whose eye is open.

The small module-level ``ask_*`` functions are the only places that block on a
dialog; tests replace them.
"""
from __future__ import annotations

import json
import logging
import math
import os
import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QSettings, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QKeySequence, QUndoStack
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QProgressBar,
    QPushButton,
    QWidget,
)

from graph_engine import fileformat
from graph_engine.graph import Graph
from graph_engine.registry import default_registry

from . import theme
from .qt_evaluation import QtEvaluation, collect_on_gui_thread, settle
from .qt_history import HistoryView
from .qt_inspector import QtInspector, set_steady_text
from .qt_messages import QtMessages
from .qt_node_editor import QtNodeEditor, QtNodeScene
from .qt_previews import QtPreviews
from .qt_search import QtPalette
from .qt_sweep import QtSweep, QtSweepDialog
from .recovery import AUTOSAVE_INTERVAL_MS, Autosaver, RecentFiles, Recovery, find_recoveries

__all__ = [
    "QtMainWindow",
    "examples_dir",
    "list_examples",
    "ask_save_changes",
    "ask_recover",
    "ask_open_path",
    "ask_save_path",
    "ask_preview_budget",
    "show_error",
]

log = logging.getLogger(__name__)

#: the least default width of the palette / inspector column (px)
SIDE_DOCK_WIDTH = 300
#: a node changed and not evaluated again for this long, while the studio evaluates, greys out as stale:
#: a short evaluation (a slider's or a drag's step) shows no transient state at all
STALE_DELAY_MS = 250

FILE_FILTER = "hyparflow graphs (*.json);;All files (*)"
_LAYOUT_VERSION = "1"
APP_NAME = "hyparflow studio"


# -- dialogs (replaced in tests) -----------------------------------------------------------------
def ask_save_changes(parent, name: str) -> str:
    """Ask whether to save the changes to ``name``: "save", "discard" or "cancel"."""
    box = QMessageBox(parent)
    box.setIcon(QMessageBox.Warning)
    box.setWindowTitle(APP_NAME)
    box.setText(f"Save the changes to {name}?")
    box.setInformativeText("Your changes will be lost if you don't save them.")
    box.setStandardButtons(QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel)
    box.setDefaultButton(QMessageBox.Save)
    answer = box.exec()
    return {QMessageBox.Save: "save", QMessageBox.Discard: "discard"}.get(answer, "cancel")


def ask_recover(parent, recovery: Recovery) -> str:
    """Offer a recovery file left by a studio that did not exit cleanly: "recover", "discard" or "later"."""
    import time

    what = recovery.source or "an untitled graph"
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(recovery.saved_at)) if recovery.saved_at else "earlier"
    box = QMessageBox(parent)
    box.setIcon(QMessageBox.Question)
    box.setWindowTitle(APP_NAME)
    box.setText(f"hyparflow studio did not close properly. Work on {what} was autosaved at {when}.")
    box.setInformativeText("Recover it now, discard it, or keep it to decide at the next start?")
    recover = box.addButton("Recover", QMessageBox.AcceptRole)
    discard = box.addButton("Discard", QMessageBox.DestructiveRole)
    later = box.addButton("Later", QMessageBox.RejectRole)
    box.setDefaultButton(recover)
    box.setEscapeButton(later)
    box.exec()
    clicked = box.clickedButton()
    return "recover" if clicked is recover else "discard" if clicked is discard else "later"


def ask_open_path(parent, start: str) -> str | None:
    path, _ = QFileDialog.getOpenFileName(parent, "Open graph", start, FILE_FILTER)
    return path or None


def ask_save_path(parent, start: str) -> str | None:
    path, _ = QFileDialog.getSaveFileName(parent, "Save graph as", start, FILE_FILTER)
    if path and not Path(path).suffix:
        path += ".json"
    return path or None


def ask_preview_budget(parent, current: int) -> int | None:
    """Ask for the preview budget (vertices the 3D view may draw, shared by the previews); None when cancelled."""
    from PySide6.QtWidgets import QInputDialog

    value, ok = QInputDialog.getInt(
        parent, "Preview budget",
        "Vertices the 3D view may draw, shared by the previewed nodes; a larger\n"
        "preview is drawn decimated (the values and the exports keep every vertex):", current, 10_000,
        50_000_000, 100_000)
    return int(value) if ok else None


def show_error(parent, title: str, text: str) -> None:
    QMessageBox.critical(parent, title, text)


# -- examples ---------------------------------------------------------------------------------------
def examples_dir() -> Path:
    """The shipped ``examples/`` folder (next to the packages)."""
    return Path(__file__).resolve().parent.parent / "examples"


def list_examples() -> list[tuple[Path, str]]:
    """(path, title) of every shipped example graph, by file name."""
    out = []
    folder = examples_dir()
    if not folder.is_dir():
        return out
    for p in sorted(folder.glob("*.json")):
        title = ""
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
            title = str((doc.get("meta") or {}).get("title") or "") if isinstance(doc, dict) else ""
        except (OSError, ValueError, AttributeError):
            pass
        out.append((p, title))
    return out


def _make_viewport(parent):
    """The 3D viewport (pyvista)."""
    from .qt_viewport import QtViewport

    return QtViewport(parent)


def _make_plots(parent):
    """The plots dock (pyqtgraph)."""
    from .qt_plots import QtPlots

    return QtPlots(parent)


class QtMainWindow(QMainWindow):
    """hyparflow studio.

    Parameters
    ----------
    registry : Registry, optional
        Node types (default: the process-wide registry with the node library).
    settings : QSettings, optional
        Where recent files and the window layout are kept.
    recovery_directory : path, optional
        Where autosaves go (default :func:`gui.recovery.recovery_dir`).
    viewport, plots : bool
        Build the 3D viewport and the plots dock.
    autosave_interval_ms : int
    """

    document_changed = Signal()
    evaluation_done = Signal()
    baked = Signal(object, str)        # the BakeReport (None) and the error ("")
    _bake_relay = Signal(object, object)
    _edit_done = Signal()              # posted: an edit's evaluation starts once the edit has unwound

    def __init__(self, *, registry=None, settings: QSettings | None = None, recovery_directory=None,
                 viewport: bool = True, plots: bool = True, autosave_interval_ms: int = AUTOSAVE_INTERVAL_MS):
        super().__init__()
        self.registry = registry if registry is not None else default_registry()
        self.settings = settings if settings is not None else QSettings("hyparflow", "studio")
        self.recent = RecentFiles(self.settings)
        self.path: Path | None = None
        self.example_name: str | None = None
        self._forced_dirty = False
        self._bake_path: Path | None = None
        self._bake_future = None
        self._bake_executor = None
        self._preview_tokens: dict[str, tuple] = {}      # node -> identity of the values it previews
        self._delivered: dict[str, dict[str, tuple]] = {}  # node -> {"visuals"/"curves": token shown}
        self._asked: dict[str, tuple] = {}                 # node -> (token, visuals, curves) last requested
        self._bypassed: dict[str, bool] = {}
        self._needs: dict[str, tuple] = {}                 # node -> (token, vertices its preview needs)
        self._offs = []
        self.setWindowTitle(APP_NAME)
        self.setDockOptions(QMainWindow.AnimatedDocks | QMainWindow.AllowTabbedDocks)
        self.setCorner(Qt.BottomLeftCorner, Qt.LeftDockWidgetArea)
        self.setCorner(Qt.BottomRightCorner, Qt.RightDockWidgetArea)

        self.undo_stack = QUndoStack(self)
        self.undo_stack.cleanChanged.connect(self._on_clean_changed)
        self.undo_stack.indexChanged.connect(self._on_undo_index)

        self.graph = Graph(self.registry)
        self.scene = QtNodeScene(self.graph, self.undo_stack, self)
        self.editor = QtNodeEditor(self.scene, self)
        self.setCentralWidget(self.editor)
        self.evaluation = QtEvaluation(self.graph, self)
        # reference cycles (of Qt and VTK objects too) are collected on this thread, never on a worker's
        self._release_collector = collect_on_gui_thread()

        self.viewport = _make_viewport(self) if viewport else None
        self.plots = _make_plots(self) if plots else None
        self.inspector = QtInspector(self)
        self.messages = QtMessages(self)
        self.palette_widget = QtPalette(self.registry, self)
        self._build_docks()
        self._build_status_bar()
        self._build_actions()
        self._build_menus()
        self._wire_evaluation()
        self.messages.node_activated.connect(self.select_node)
        self.messages.status_of = self._shown_status
        self.messages.label_of = lambda node_id: self.scene.label(node_id)
        if self.plots is not None:
            self.plots.set_node_label(lambda node_id: self.scene.label(node_id))
        if self.viewport is not None:
            self.viewport.set_node_label(lambda node_id: self.scene.label(node_id))
        self.sweeper = QtSweep(self)
        self.sweeper.progress.connect(self._on_sweep_progress)
        self.sweeper.finished.connect(self._on_sweep_finished)
        self.sweeper.failed.connect(lambda text: self._show_status(f"sweep failed: {text}", 10000))
        self.palette_widget.activated.connect(self.editor.add_node_at_center)

        self._bake_relay.connect(self._on_baked, Qt.QueuedConnection)
        self._edit_done.connect(self._start_edit_evaluation, Qt.QueuedConnection)
        self.editor.node_menu_actions = [self.bake_action]
        self.previews = QtPreviews(self, budget=self._saved_budget())
        self.previews.ready.connect(self._on_preview_ready)
        self.previews.idle.connect(self._on_previews_idle)
        for dock in (self.viewport_dock, self.plots_dock):
            if dock is not None:
                dock.visibilityChanged.connect(self._on_dock_visibility)
        if self.viewport is not None:
            self.viewport.notes_changed.connect(self._update_preview_notes)
        self.vertex_drag = None   # "Drag Vertices": shape a fit's net by hand in the 3D view
        if self.viewport is not None:
            from .qt_vertex_drag import QtVertexDrag

            self.vertex_drag = QtVertexDrag(
                self.viewport, graph_of=lambda: self.graph, values_of=self._values_or_none,
                push=lambda command: self.scene._push(command),
                budget_of=self.scene_budget, parent=self)
            self.evaluation.finished.connect(lambda _states: self.vertex_drag.refresh())
            self.vertex_drag.finished.connect(self._on_drag_finished)

        self.autosaver = Autosaver(self._autosave_snapshot, recovery_directory, autosave_interval_ms, self)
        self._eval_timer = QTimer(self)
        self._eval_timer.setSingleShot(True)
        self._eval_timer.setInterval(0)
        self._eval_timer.timeout.connect(self.evaluate)
        self._stale_timer = QTimer(self)
        self._stale_timer.setSingleShot(True)
        self._stale_timer.setInterval(STALE_DELAY_MS)
        self._stale_timer.timeout.connect(self._mark_pending_stale)
        self._stale_pending: dict[str, float] = {}   # node -> when it changed (not evaluated since)
        self._final_states: dict | None = None   # a finished evaluation's states, shown with its previews
        self._final_timer = QTimer(self)
        self._final_timer.setSingleShot(True)
        self._final_timer.setInterval(250)       # previews slower than this: the states show first
        self._final_timer.timeout.connect(self._show_final_states)
        self._state_buffer: dict = {}
        self._progress_pending: tuple | None = None   # the latest (done, total, node) not yet shown
        self._state_timer = QTimer(self)
        self._state_timer.setSingleShot(True)
        self._state_timer.setInterval(120)
        self._state_timer.timeout.connect(self._flush_states)
        self._progress_timer = QTimer(self)
        self._progress_timer.setSingleShot(True)
        self._progress_timer.setInterval(300)
        self._progress_timer.timeout.connect(self._show_progress)

        self._attach_graph(self.graph)
        self.resize(1600, 1000)
        self._docks_sized = False
        self._update_title()
        settle()   # the window's objects (and the modules it imported) live as long as it: no collection walks them

    # -- layout ---------------------------------------------------------------------------------------
    def _dock(self, title: str, widget: QWidget, area, name: str) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(name)
        dock.setWidget(widget)
        dock.setFeatures(QDockWidget.DockWidgetMovable | QDockWidget.DockWidgetFloatable | QDockWidget.DockWidgetClosable)
        self.addDockWidget(area, dock)
        return dock

    def _build_docks(self) -> None:
        self.palette_dock = self._dock("Nodes", self.palette_widget, Qt.LeftDockWidgetArea, "palette")
        self.inspector_dock = self._dock("Inspector", self.inspector, Qt.LeftDockWidgetArea, "inspector")
        self.splitDockWidget(self.palette_dock, self.inspector_dock, Qt.Vertical)
        self.viewport_dock = None
        if self.viewport is not None:
            self.viewport_dock = self._dock("3D View", self.viewport, Qt.RightDockWidgetArea, "viewport")
        self.plots_dock = None
        if self.plots is not None:
            self.plots_dock = self._dock("Plots", self.plots, Qt.RightDockWidgetArea, "plots")
            if self.viewport_dock is not None:
                self.splitDockWidget(self.viewport_dock, self.plots_dock, Qt.Vertical)
        self.messages_dock = self._dock("Messages", self.messages, Qt.BottomDockWidgetArea, "messages")
        self.history = HistoryView(self.undo_stack)
        self.history.setEmptyLabel("<opened>")
        self.history_dock = self._dock("History", self.history, Qt.BottomDockWidgetArea, "history")
        self.tabifyDockWidget(self.messages_dock, self.history_dock)
        self.messages_dock.raise_()
        self._size_docks()

    def _size_docks(self) -> None:
        """Sensible proportions: editor widest, viewport beside it, narrow side docks."""
        w, h = max(self.width(), 1000), max(self.height(), 700)
        # the side column: wide enough for the inspector's slider rows on a laptop screen
        side = min(max(int(w * 0.18), SIDE_DOCK_WIDTH), int(w * 0.3))
        self.resizeDocks([self.palette_dock], [side], Qt.Horizontal)
        self.resizeDocks([self.palette_dock, self.inspector_dock], [int(h * 0.36), int(h * 0.64)], Qt.Vertical)
        if self.viewport_dock is not None:
            self.resizeDocks([self.viewport_dock], [int(w * 0.36)], Qt.Horizontal)
            if self.plots_dock is not None:
                self.resizeDocks([self.viewport_dock, self.plots_dock], [int(h * 0.66), int(h * 0.34)], Qt.Vertical)
        self.resizeDocks([self.messages_dock], [int(h * 0.12)], Qt.Vertical)

    def _build_status_bar(self) -> None:
        bar = self.statusBar()
        bar.setSizeGripEnabled(False)
        self.eval_label = QLabel("")
        self.eval_label.setStyleSheet(f"color: {theme.TEXT_DIM}; padding: 0 8px;")
        self.progress_bar = QProgressBar()
        self.progress_bar.setFixedWidth(180)
        self.progress_bar.setTextVisible(True)
        self.progress_bar.setVisible(False)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setToolTip("Cancel the running evaluation (Esc)")
        self.cancel_button.setVisible(False)
        self.cancel_button.clicked.connect(self.cancel_evaluation)
        self.quality_label = QLabel("")   # the 3D view's note on its picture quality (no anti-aliasing)
        self.quality_label.setStyleSheet(f"color: {theme.TEXT_DIM}; padding: 0 8px;")
        self.quality_label.setVisible(False)
        bar.addPermanentWidget(self.quality_label)
        bar.addPermanentWidget(self.progress_bar)
        bar.addPermanentWidget(self.cancel_button)
        bar.addPermanentWidget(self.eval_label)

    def _build_actions(self) -> None:
        def act(text, slot, keys=None, tip=None):
            a = QAction(text, self)
            if keys is not None:
                a.setShortcuts(keys if isinstance(keys, list) else [keys])
            if tip:
                a.setStatusTip(tip)
            a.triggered.connect(slot)
            self.addAction(a)
            return a

        self.new_action = act("&New", self.new_document, QKeySequence(QKeySequence.New), "Start an empty graph")
        self.open_action = act("&Open…", lambda: self.open_file(), QKeySequence(QKeySequence.Open), "Open a graph file")
        self.save_action = act("&Save", self.save, QKeySequence(QKeySequence.Save), "Save the graph")
        self.save_as_action = act("Save &As…", lambda: self.save_as(), QKeySequence(QKeySequence.SaveAs),
                                  "Save the graph under a new name")
        if self.save_as_action.shortcuts() == []:  # platforms without a standard Save As key
            self.save_as_action.setShortcut(QKeySequence("Ctrl+Shift+S"))
        self.screenshot_action = act("Save Screenshot…", self._on_screenshot_action, None,
                                     "Save a picture of the whole window")
        self.quit_action = act("&Quit", self.close, QKeySequence(QKeySequence.Quit))
        self.undo_action = self.undo_stack.createUndoAction(self, "&Undo")
        self.undo_action.setShortcuts(QKeySequence.Undo)
        self.redo_action = self.undo_stack.createRedoAction(self, "&Redo")
        redo_keys = QKeySequence.keyBindings(QKeySequence.Redo)
        if QKeySequence("Ctrl+Shift+Z") not in redo_keys:
            redo_keys.append(QKeySequence("Ctrl+Shift+Z"))
        self.redo_action.setShortcuts(redo_keys)
        self.addAction(self.undo_action)
        self.addAction(self.redo_action)
        self.evaluate_action = act("&Evaluate Now", self.evaluate, QKeySequence("F5"), "Evaluate every node")
        self.run_exports_action = act("Run &Exports", self.run_exports, QKeySequence("Ctrl+E"),
                                      "Evaluate and write every export node's files")
        self.cancel_action = act("&Cancel Evaluation", self.cancel_evaluation, QKeySequence(Qt.Key_Escape),
                                 "Stop the running evaluation")
        self.bake_action = act("&Bake Selection to .3dm", lambda: self.bake_selection(), QKeySequence("Ctrl+B"),
                               "Write the selected nodes' geometry to a Rhino model next to the graph")
        self.bake_as_action = act("Bake Selection &As…", self.bake_selection_as, None,
                                  "Write the selected nodes' geometry to a Rhino model you name")
        self.sweep_action = act("&Sweep…", self.open_sweep_dialog, None,
                                "Vary a number param and plot a scalar output against it")
        self.zoom_extents_action = None
        if self.viewport is not None:
            from .qt_viewport import ZOOM_EXTENTS_KEYS

            self.zoom_extents_action = act("&Zoom Extents", self.viewport.reset_camera,
                                           QKeySequence(ZOOM_EXTENTS_KEYS[0]), "Frame everything the 3D view shows")
        self.preview_budget_action = act("Preview &Budget…", self.choose_preview_budget, None,
                                         "How many vertices a preview may have before it is drawn decimated")
        self.frame_limit_action = QAction("Keep &Frames Fast", self)
        self.frame_limit_action.setCheckable(True)
        self.frame_limit_action.setChecked(self._saved_frame_limit())
        self.frame_limit_action.setToolTip("Draw previews no larger than this machine renders in a frame's time "
                                           "(off: up to the Preview Budget, however long a frame takes)")
        self.frame_limit_action.toggled.connect(self.set_frame_limited)
        self.auto_action = QAction("&Auto Evaluate", self)
        self.auto_action.setCheckable(True)
        self.auto_action.setChecked(True)
        self.auto_action.toggled.connect(lambda on: on and self.schedule_evaluation())

    def _build_menus(self) -> None:
        mb = self.menuBar()
        m = mb.addMenu("&File")
        m.addAction(self.new_action)
        m.addAction(self.open_action)
        self.recent_menu = m.addMenu("Open &Recent")
        self.recent_menu.aboutToShow.connect(self._fill_recent_menu)
        self.examples_menu = m.addMenu("Open E&xample")
        self._fill_examples_menu()
        m.addSeparator()
        m.addAction(self.save_action)
        m.addAction(self.save_as_action)
        m.addSeparator()
        m.addAction(self.bake_action)
        m.addAction(self.bake_as_action)
        m.addSeparator()
        m.addAction(self.screenshot_action)
        m.addSeparator()
        m.addAction(self.quit_action)
        e = mb.addMenu("&Edit")
        e.addAction(self.undo_action)
        e.addAction(self.redo_action)
        e.addSeparator()
        for a in (self.editor.copy_action, self.editor.paste_action, self.editor.duplicate_action,
                  self.editor.delete_action, self.editor.select_all_action):
            e.addAction(a)
        e.addSeparator()
        for a in (self.editor.rename_action, self.editor.group_action, self.editor.ungroup_action,
                  self.editor.add_note_action):
            e.addAction(a)
        e.addSeparator()
        e.addAction(self.editor.search_action)
        v = mb.addMenu("&View")
        v.addAction(self.editor.frame_action)
        v.addAction(self.editor.arrange_action)
        if self.viewport is not None:
            cams = v.addMenu("&Camera")
            for preset in ("iso", "top", "front"):
                cams.addAction(preset.capitalize(), lambda p=preset: self.viewport.set_camera(p))
            cams.addSeparator()
            cams.addAction(self.zoom_extents_action)
            cons = v.addMenu("C&onstruction Geometry")
            for mode in ("auto", "show", "hide"):
                cons.addAction(self.viewport.actions_by_name[f"construction.{mode}"])
            v.addAction(self.viewport.actions_by_name["drag"])
        v.addAction(self.preview_budget_action)
        if self.viewport is not None:
            v.addAction(self.frame_limit_action)
        v.addSeparator()
        for dock in (self.palette_dock, self.inspector_dock, self.viewport_dock, self.plots_dock, self.messages_dock,
                     self.history_dock):
            if dock is not None:
                v.addAction(dock.toggleViewAction())
        ev = mb.addMenu("E&valuate")
        ev.addAction(self.evaluate_action)
        ev.addAction(self.run_exports_action)
        ev.addAction(self.cancel_action)
        ev.addSeparator()
        ev.addAction(self.sweep_action)
        ev.addSeparator()
        ev.addAction(self.auto_action)
        h = mb.addMenu("&Help")
        h.addAction("&Keyboard Shortcuts", self.show_shortcuts)
        h.addAction("&About hyparflow studio", lambda: QMessageBox.about(
            self, APP_NAME, "<b>hyparflow studio</b><br>Smooth freeform surfaces from bilinear patches: "
            "a node graph of discrete affine minimal nets (Käferböck &amp; Pottmann)."))

    def _fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        paths = self.recent.paths()
        if not paths:
            a = self.recent_menu.addAction("(none)")
            a.setEnabled(False)
            return
        for p in paths:
            self.recent_menu.addAction(p, lambda p=p: self.open_file(p))
        self.recent_menu.addSeparator()
        self.recent_menu.addAction("Clear", self.recent.clear)

    def _fill_examples_menu(self) -> None:
        self.examples_menu.clear()
        examples = list_examples()
        if not examples:
            a = self.examples_menu.addAction("(no examples found)")
            a.setEnabled(False)
            return
        for path, title in examples:
            label = f"{path.stem}  —  {title}" if title else path.stem
            self.examples_menu.addAction(label, lambda p=path: self.open_example(p))

    # -- document --------------------------------------------------------------------------------------
    def _attach_graph(self, graph: Graph) -> None:
        for off in self._offs:
            off()
        ev = graph.events
        self._offs = [
            ev.connect("param_changed", lambda node_id, name, value: self._graph_changed([node_id])),
            ev.connect("link_added", lambda src, dst: self._graph_changed([dst.split(".")[0]])),
            ev.connect("link_removed", lambda src, dst: self._graph_changed([dst.split(".")[0]])),
            ev.connect("node_added", lambda node_id: self._graph_changed([node_id])),
            ev.connect("node_removed", self._on_node_removed),
            ev.connect("flags_changed", self._on_flags_changed),
            ev.connect("signature_changed", lambda node_id: self._graph_changed([node_id])),
            ev.connect("io_changed", self._on_io_changed),
            ev.connect("nickname_changed", self._on_nickname_changed),
        ]
        self.scene.selected_nodes_changed.connect(self._on_selection)
        self.scene.status.connect(self._show_status)
        self.inspector.set_scene(self.scene)

    def _set_document(self, graph: Graph, path: Path | None, *, example: str | None = None, dirty: bool = False) -> None:
        """Make ``graph`` the open document (the views follow it).

        A running evaluation of the old document is cancelled and not waited for
        (no event loop runs in here): its results, when its worker gets to its
        next check, are dropped.
        """
        self.evaluation.cancel()
        self.previews.clear()
        old_scene = self.scene
        old_scene.close()
        try:
            old_scene.selected_nodes_changed.disconnect(self._on_selection)
            old_scene.status.disconnect(self._show_status)
        except (RuntimeError, TypeError):
            pass
        self.undo_stack.clear()
        self.graph = graph
        self.path = Path(path).resolve() if path is not None else None
        self.example_name = example
        self._bake_path = None
        self._forced_dirty = dirty
        self.scene = QtNodeScene(graph, self.undo_stack, self, over_turns=True)   # boxes over the next turns
        self.editor.setScene(self.scene)
        old_scene.deleteLater()
        if example is not None and self.scene.overlapping():
            # an untitled copy of a shipped example: lay it out for these node boxes as part of opening it
            from graph_engine.commands import MoveNodes

            MoveNodes(self.scene.arranged_positions()).do(graph)
        elif self.scene.overlapping():
            self._show_status("some nodes overlap: View ▸ Arrange Nodes (Ctrl+L) lays them out", 8000)
        self.evaluation.set_graph(graph)
        self._attach_graph(graph)
        self._preview_tokens.clear()
        self._needs.clear()
        self._delivered.clear()
        self._asked.clear()
        self._bypassed = {n: graph.node(n).bypass for n in graph.node_ids()}
        if self.viewport is not None:
            self.viewport.clear()
            self.viewport.set_design_nodes(self.design_nodes())
        if self.vertex_drag is not None:
            self.vertex_drag.set_selection([])
        if self.plots is not None:
            self.plots.clear()
        self.messages.clear_all()
        self.inspector.show_node(None)
        self._update_title()
        if dirty:
            self.autosaver.mark_dirty()
        else:
            self.autosaver.discard()
        QTimer.singleShot(0, lambda: self.editor.frame_all(readable=True))  # again once the docks have their size
        self.editor.frame_all(readable=True)
        self.scene.show_first(self.editor.mapToScene(self.editor.viewport().rect()).boundingRect())
        self.document_changed.emit()
        self.schedule_evaluation()

    @property
    def is_modified(self) -> bool:
        return self._forced_dirty or not self.undo_stack.isClean()

    def document_name(self) -> str:
        if self.path is not None:
            return self.path.name
        if self.example_name:
            return f"{self.example_name} (example)"
        return "untitled"

    def _update_title(self) -> None:
        self.setWindowTitle(f"{self.document_name()}[*] — {APP_NAME}")
        self.setWindowModified(self.is_modified)

    def _on_clean_changed(self, _clean: bool) -> None:
        self._update_title()

    def _on_undo_index(self, _i: int) -> None:
        self.autosaver.mark_dirty()
        self._update_title()
        if self._eval_timer.isActive():
            # the edit's command is complete: its evaluation starts as soon as the edit's handlers have
            # returned (what the widgets, the undo stack and the canvas still do for it would otherwise
            # share the interpreter with the worker's first nodes), and before the window repaints: a
            # posted call comes before the low-priority repaint request (a timer would fire after it,
            # and the worker would wait for the composition)
            self._edit_done.emit()

    def _start_edit_evaluation(self) -> None:
        if self._eval_timer.isActive():
            self.evaluate()

    def maybe_save(self) -> bool:
        """With unsaved changes, ask Save / Discard / Cancel; True when it is fine to go on."""
        if not self.is_modified:
            return True
        answer = ask_save_changes(self, self.document_name())
        if answer == "save":
            return self.save()
        return answer == "discard"

    def new_document(self) -> bool:
        if not self.maybe_save():
            return False
        self._set_document(Graph(self.registry), None)
        return True

    def open_file(self, path=None) -> bool:
        """Open a graph file (asks for one when ``path`` is None); False if cancelled or invalid."""
        if not self.maybe_save():
            return False
        if path is None:
            start = str(self.path.parent) if self.path is not None else os.getcwd()
            path = ask_open_path(self, start)
            if path is None:
                return False
        path = Path(path)
        try:
            graph = fileformat.load(path, registry=self.registry)
        except (fileformat.GraphFileError, OSError) as exc:
            show_error(self, "Cannot open graph", f"{path}:\n{exc}")
            self.recent.remove(path) if not path.exists() else None
            return False
        self._set_document(graph, path)
        self.recent.add(path)
        self._show_status(f"opened {path}", 4000)
        return True

    def open_example(self, path) -> bool:
        """Open a shipped example as a new, untitled document (saving asks for a name)."""
        if not self.maybe_save():
            return False
        path = Path(path)
        try:
            graph = fileformat.load(path, registry=self.registry)
        except (fileformat.GraphFileError, OSError) as exc:
            show_error(self, "Cannot open example", f"{path}:\n{exc}")
            return False
        self._set_document(graph, None, example=path.name)
        return True

    def save(self) -> bool:
        if self.path is None:
            return self.save_as()
        return self._write(self.path)

    def save_as(self, path=None) -> bool:
        if path is None:
            start = str(self.path) if self.path is not None else str(Path(os.getcwd()) / (
                self.example_name or "untitled.json"))
            path = ask_save_path(self, start)
            if path is None:
                return False
        return self._write(Path(path))

    def _write(self, path: Path) -> bool:
        try:
            fileformat.save(self.graph, path)
        except (OSError, ValueError) as exc:
            show_error(self, "Cannot save graph", f"{path}:\n{exc}")
            return False
        path = path.resolve()
        if self.path != path:
            self.path = path
            self.example_name = None
            if self.graph.base_dir != path.parent:
                self.graph.base_dir = path.parent
        self._forced_dirty = False
        self.undo_stack.setClean()
        self.recent.add(path)
        self.autosaver.discard()
        self._update_title()
        self._show_status(f"saved {path}", 4000)
        return True

    # -- recovery ---------------------------------------------------------------------------------------
    def _autosave_snapshot(self):
        return fileformat.dumps(self.graph), self.path

    def offer_recovery(self) -> bool:
        """Offer every unclaimed recovery file (a studio that crashed); True when one was opened.

        Each is recovered, discarded or kept for the next start, as the user
        chooses; a file is removed only after that choice, a recovered one once
        this session has written its own copy. After one is recovered the others
        stay for the next start (one document at a time).
        """
        found = find_recoveries(self.autosaver.directory, own_session=self.autosaver.session)
        for k, rec in enumerate(found):
            lock = rec.claim()
            if rec.lock_path is not None and lock is None:
                continue  # another studio starting now offers it
            try:
                answer = ask_recover(self, rec)
                if answer == "discard":
                    rec.discard()
                    continue
                if answer != "recover":
                    continue
                try:
                    base = Path(rec.source).parent if rec.source else None
                    graph = fileformat.loads(rec.text(), base_dir=base, registry=self.registry)
                except (fileformat.GraphFileError, OSError) as exc:
                    show_error(self, "Cannot recover", f"{rec.path}:\n{exc}\n\nThe file is kept in "
                               f"{rec.path.parent}.")
                    continue
                if not self.maybe_save():
                    return False
                self._set_document(graph, rec.source, dirty=True)
                if self.autosaver.autosave(force=True):  # our own copy first, then the crashed one goes
                    rec.discard()
                rest = len(found) - k - 1
                more = f" ({rest} more recovery file{'s' if rest > 1 else ''} kept for the next start)" if rest else ""
                self._show_status("recovered the autosaved graph — save it to keep it" + more, 8000)
                return True
            finally:
                if lock is not None:
                    lock.release()
        return False

    # -- evaluation ---------------------------------------------------------------------------------------
    def _wire_evaluation(self) -> None:
        ev = self.evaluation
        ev.node_state.connect(self._on_node_state)
        ev.progress.connect(self._on_progress)
        ev.finished.connect(self._on_evaluation_finished)
        ev.failed.connect(lambda text: self._show_status(f"evaluation failed: {text}", 10000))
        ev.busy_changed.connect(self._on_busy)

    def schedule_evaluation(self) -> None:
        """Evaluate soon (edits of one event-loop turn make one request); a vertex drag's step at once."""
        if not self.auto_action.isChecked():
            return
        if self.vertex_drag is not None and self.vertex_drag.dragged_node() is not None:
            self.evaluate()  # one edit per mouse event: nothing to gather, and the fit starts before the repaints
        elif not self._eval_timer.isActive():
            self._eval_timer.start()

    def evaluate(self) -> None:
        self._eval_timer.stop()
        # while a vertex is dragged, its fit is evaluated (and shown) first; the rest follows
        dragged = self.vertex_drag.dragged_node() if self.vertex_drag is not None else None
        self.evaluation.request(first=None if dragged is None else [dragged])

    def wait_for_evaluation(self, timeout: float = 60.0) -> bool:
        """Process events until the scheduled and running evaluations are done; False on timeout."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            QApplication.processEvents()
            if self._eval_timer.isActive():
                self.evaluate()
            if not self.evaluation.wait(max(0.0, deadline - time.monotonic())):
                return False
            if not self.previews.wait(max(0.0, deadline - time.monotonic())):
                return False
            QApplication.processEvents()
            if (not self._eval_timer.isActive() and not self.evaluation.busy and not self.previews.busy
                    and not (self.plots is not None and self.plots.pending)  # curves applied in the next turns
                    and not self.scene.pending):                              # ... and a document's boxes
                return True
            if time.monotonic() > deadline:
                return False

    def run_exports(self) -> None:
        out = (self.path.parent if self.path is not None else Path(os.getcwd())) / "out"
        self.evaluation.out_dir = out
        self.evaluation.request(run_exports=True)
        self._show_status(f"running exports into {out}", 5000)

    def cancel_evaluation(self) -> None:
        if self.evaluation.cancel():
            # the evaluation stops at the running node's next check (a node may finish its step first)
            self.cancel_button.setEnabled(False)
            self.cancel_button.setText("Cancelling…")
            set_steady_text(self.eval_label, "cancelling…")
            self._show_status("evaluation cancelled", 4000)

    def _shown_status(self, node_id: str, state) -> str:
        item = self.scene.node_items.get(node_id)
        if state is not None and state.status == "error" and item is not None and item.waiting_for_input():
            return "waiting"
        return state.status if state is not None else "stale"

    def _on_nickname_changed(self, node_id: str, nickname: str) -> None:
        """A node was renamed: every place that names it follows (legends, messages, the inspector)."""
        if self.plots is not None:
            self.plots.rename_node(node_id)
        if self.viewport is not None:
            self.viewport.rename_node(node_id)
        self.messages.refresh()
        if self.inspector.node_id == node_id:
            self.inspector.show_node(node_id)
            self.inspector.refresh_state(self._values_or_none(node_id))

    def _on_io_changed(self) -> None:
        if self.viewport is not None:
            self.viewport.set_design_nodes(self.design_nodes())

    def _graph_changed(self, node_ids) -> None:
        cone = set()
        for n in node_ids:
            if n in self.graph:
                cone.add(n)
                cone |= self.graph.downstream(n)
        now = time.monotonic()
        for n in cone:
            self._stale_pending.setdefault(n, now)   # (the first change since its last state counts)
        if cone and not self._stale_timer.isActive():
            self._stale_timer.start(STALE_DELAY_MS)
        self.schedule_evaluation()

    def _mark_pending_stale(self) -> None:
        """Grey out the nodes changed :data:`STALE_DELAY_MS` ago or more and not evaluated since, while the
        studio evaluates (Grasshopper shows a node's pending state only once it lasts); the others are
        looked at again when they are as old."""
        if not self.evaluation.busy:
            self._stale_pending.clear()
            return
        now = time.monotonic()
        due = [n for n, t in self._stale_pending.items() if now - t >= STALE_DELAY_MS / 1000 - 0.002]
        for n in due:
            del self._stale_pending[n]
        if due:
            self.scene.mark_stale(due)
        if self._stale_pending:
            oldest = min(self._stale_pending.values())
            left = STALE_DELAY_MS / 1000 - (now - oldest)
            self._stale_timer.start(max(1, int(math.ceil(1000 * left))))

    def _on_node_removed(self, node_id: str) -> None:
        self._drop_preview(node_id)
        self.messages.remove_node(node_id)
        self._graph_changed([])

    def _on_flags_changed(self, node_id: str, preview: bool, bypass: bool) -> None:
        self._update_preview(node_id)
        if self._bypassed.get(node_id, False) != bool(bypass):  # a preview toggle computes nothing
            self._bypassed[node_id] = bool(bypass)
            self._graph_changed([node_id])

    def _on_node_state(self, node_id: str, state) -> None:
        self._stale_pending.pop(node_id, None)
        if state is not None and state.status in ("ok", "warning") and node_id in self.graph:
            # its preview is built while the rest evaluates (the frame waits for the whole evaluation)
            self._update_previews([node_id])
        # shown with the others that arrive in the next moment: one repaint of the window, not one per node
        # (with software OpenGL every repaint of a window holding the 3D view costs a composition)
        self._state_buffer[node_id] = state
        if not self._state_timer.isActive():
            self._state_timer.start()

    def _flush_states(self) -> None:
        self._state_timer.stop()
        self._flush_progress()
        buffered, self._state_buffer = self._state_buffer, {}
        for node_id, state in buffered.items():
            if node_id not in self.graph:
                continue
            self.scene.set_node_state(node_id, state)
            self.messages.set_state(node_id, state)
            if node_id == self.inspector.node_id:
                self.inspector.refresh_state(self._values_or_none(node_id))

    def _on_progress(self, done: int, total: int, node_id: str) -> None:
        # shown with the buffered node states, in their repaint: a progress bar repaints itself at once
        # at every value, and with the 3D view in the window every repaint costs a composition
        self._progress_pending = (done, total, node_id)
        if not self._state_timer.isActive():
            self._state_timer.start()

    def _flush_progress(self) -> None:
        pending, self._progress_pending = self._progress_pending, None
        if pending is None:
            return
        done, total, node_id = pending
        bar = self.progress_bar
        bar.setUpdatesEnabled(False)   # one repaint, queued with the window's others (not three at once)
        try:
            bar.setMaximum(max(total, 1))
            bar.setValue(done)
            bar.setFormat(f"{done}/{total}  {node_id}")
        finally:
            bar.setUpdatesEnabled(True)

    def _on_busy(self, busy: bool) -> None:
        if self.viewport is not None:
            self.viewport.set_busy(busy or self.previews.busy)
        if self.plots is not None:
            self.plots.set_busy(busy or self.previews.busy or self._dragging())
        if busy:
            self._progress_timer.start()  # "evaluating…" and the bar show only for an evaluation that lasts
        else:
            self._progress_timer.stop()
            self.progress_bar.setVisible(False)
            self.cancel_button.setVisible(False)
            self.cancel_button.setEnabled(True)
            self.cancel_button.setText("Cancel")

    def _show_progress(self) -> None:
        if self.evaluation.busy:
            set_steady_text(self.eval_label, "evaluating…")
            self.progress_bar.setVisible(True)
            self.cancel_button.setVisible(True)

    def _on_evaluation_finished(self, states: dict) -> None:
        self._state_buffer.clear()  # the final states supersede what was buffered
        self._state_timer.stop()
        self._update_previews(self.graph.node_ids())
        if self.viewport is not None:
            self.viewport.set_highlight(set(self.scene.selected_node_ids()))
        self._final_states = states
        if self.previews.busy and self._viewport_live():
            # the nodes' colours change in the frame that shows their previews: one repaint of the window
            self._final_timer.start()
        else:
            if self._viewport_live() and not self.evaluation.busy and not self.viewport.brings_new_props():
                # the previews arrived while it ran: the frame now, before the states' repaint of the
                # window (the canvas, the inspector) -- otherwise the frame's render waits behind it. Not
                # a frame with new props (a document's first): their first draw is long, and with the
                # states in the same turn the event loop would wait for both
                self.viewport.set_busy(False)
                self.viewport.settle()
                self.viewport.render_now_if_due()
            self._show_final_states()

    def _show_final_states(self) -> None:
        """The finished evaluation's states on the canvas, in the messages, the inspector and the status bar."""
        self._final_timer.stop()
        states, self._final_states = self._final_states, None
        if states is None:
            return
        for node_id, state in states.items():
            if node_id in self.scene.node_items:
                self.scene.set_node_state(node_id, state)
        self.messages.set_states({n: s for n, s in states.items() if n in self.graph})
        if self.viewport is not None and not self.previews.busy:
            self.viewport.settle()
        if self.inspector.node_id is not None:
            self.inspector.refresh_state(self._values_or_none(self.inspector.node_id))
        counts = self.messages.counts()
        bits = [f"{len(self.graph)} nodes", f"{self.evaluation.last_time * 1000:.0f} ms"]
        if self.evaluation.last_cancelled:
            bits.append("cancelled")
        if counts["error"]:
            bits.append(f"{counts['error']} error{'s' if counts['error'] > 1 else ''}")
        if counts["waiting"]:
            bits.append(f"{counts['waiting']} waiting for input")
        if counts["warning"]:
            bits.append(f"{counts['warning']} warning{'s' if counts['warning'] > 1 else ''}")
        set_steady_text(self.eval_label, " · ".join(bits))
        self.evaluation_done.emit()

    def _values_or_none(self, node_id: str):
        try:
            return self.evaluation.values(node_id)
        except KeyError:
            return None

    def preview_values(self, node_id: str) -> dict | None:
        """The outputs the viewport and plots get for a node.

        Every output (the viewport draws what it can), unless the node type names
        the one a viewer should show (``Node.preview``, e.g. one colour field of
        an analysis that has several).
        """
        values = self._values_or_none(node_id)
        if values is None:
            return None
        name = self.graph.node(node_id).type.preview
        if name is not None and name in values:
            return {name: values[name]}
        return dict(values)

    # -- previews: built off the GUI thread, only for the docks that show --------------------------------
    def design_nodes(self) -> list[str]:
        """The nodes of the design surface: the graph's geometric outputs (a net or a mesh), the
        one named ``net``/``surface``/``mesh`` first. The viewport frames them and measures
        construction geometry against them."""
        geometric = ("net", "affine_minimal_net", "mesh")
        found = []
        for _name, source in sorted(self.graph.outputs.items(),
                                    key=lambda kv: (kv[0] not in ("net", "surface", "mesh"), kv[0])):
            node, port = source.split(".", 1)
            if node not in self.graph:
                continue
            ptype = self.graph.output_ports(node).get(port)
            if ptype is not None and (ptype.name in geometric or set(getattr(ptype, "parents", ())) & {"net"}):
                found.append(node)
        return list(dict.fromkeys(found))

    def _viewport_live(self) -> bool:
        return self.viewport is not None and self.viewport.isVisible()

    def _plots_live(self) -> bool:
        return self.plots is not None and self.plots.isVisible()

    def _drop_preview(self, node_id: str) -> None:
        self._preview_tokens.pop(node_id, None)
        self._asked.pop(node_id, None)
        self._delivered.pop(node_id, None)
        self.previews.discard(node_id)
        if self.viewport is not None:
            self.viewport.remove_node(node_id)
        if self.plots is not None:
            self.plots.remove_node(node_id)
        item = self.scene.node_items.get(node_id)
        if item is not None:
            item.set_preview_note(None)

    def _update_preview(self, node_id: str) -> None:
        self._update_previews([node_id])

    def _update_previews(self, node_ids) -> None:
        """Bring the previews of ``node_ids`` up to their values (the scene's budget shared by all previewed)."""
        wanted = {}
        for node_id in node_ids:
            if node_id not in self.graph:
                continue
            inst = self.graph.node(node_id)
            st = self.evaluation.state(node_id)
            values = None
            if inst.preview and not inst.type.is_export and st is not None and st.status in ("ok", "warning"):
                values = self.preview_values(node_id)
            if values is None:
                if st is not None and st.status == "stale" and inst.preview:
                    continue  # keep the last picture until a new one arrives
                if node_id in self._preview_tokens:
                    self._drop_preview(node_id)
                continue
            token = tuple((k, id(v)) for k, v in values.items())
            self._preview_tokens[node_id] = token
            wanted[node_id] = (values, token)
        for node_id, (values, token) in wanted.items():
            self._request_preview(node_id, values, token)

    def _request_preview(self, node_id: str, values: dict, token) -> None:
        """Ask for what the visible docks lack of this node's preview (a hidden dock gets nothing built)."""
        got = self._delivered.get(node_id, {})
        want_visuals = self._viewport_live() and got.get("visuals") != token
        want_curves = self._plots_live() and got.get("curves") != token
        asked = self._asked.get(node_id)
        if asked is not None and asked[0] == token and self.previews.pending(node_id):
            if not ((want_visuals and not asked[1]) or (want_curves and not asked[2])):
                return  # what is wanted is on its way
            want_visuals, want_curves = want_visuals or asked[1], want_curves or asked[2]  # one request for both
        if want_visuals or want_curves:
            self._asked[node_id] = (token, want_visuals, want_curves)
            shown = self.viewport.shown_counts(node_id) if want_visuals else None
            self.previews.request(node_id, values, token, visuals=want_visuals, curves=want_curves, shown=shown,
                                  budget=self.preview_budgets().get(node_id))
            if self.viewport is not None:
                self.viewport.set_busy(True)
            if self.plots is not None:
                self.plots.set_busy(True)

    def _preview_share(self) -> int:
        """How many nodes share the 3D view's budget: those whose eye is open (exports aside)."""
        g = self.graph
        return max(1, sum(1 for n in g.node_ids() if g.node(n).preview and not g.node(n).type.is_export))

    def preview_budgets(self) -> dict[str, int]:
        """The vertices each previewed node may draw: :meth:`scene_budget` shared by what each needs
        (a small preview is drawn whole and leaves the rest to the large ones; a node not evaluated
        yet counts for an equal share)."""
        from .visuals import preview_size, share_budget

        g = self.graph
        needs: dict[str, int | None] = {}
        for node_id in g.node_ids():
            inst = g.node(node_id)
            if not inst.preview or inst.type.is_export:
                continue
            st = self.evaluation.state(node_id)
            values = self.preview_values(node_id) if st is not None and st.status in ("ok", "warning") else None
            if values is None:
                needs[node_id] = None
                continue
            token = tuple((k, id(v)) for k, v in values.items())
            known = self._needs.get(node_id)
            if known is None or known[0] != token:
                known = self._needs[node_id] = (token, sum(preview_size(v) for v in values.values()))
            needs[node_id] = known[1]
        return share_budget(needs, self.scene_budget(), least=self.previews.MIN_NODE_BUDGET)

    def _on_preview_ready(self, node_id: str, preview) -> None:
        if self._preview_tokens.get(node_id) != preview.token or node_id not in self.graph:
            return  # superseded, or the node is gone
        got = self._delivered.setdefault(node_id, {})
        if preview.visuals is not None and self.viewport is not None:
            try:
                self.viewport.show_visuals(node_id, preview.visuals, preview.problems)
            except Exception as exc:  # a value the viewport cannot draw must not stop the others
                log.warning("viewport: %s: %s", node_id, exc)
            got["visuals"] = preview.token
            if self.vertex_drag is not None and node_id == self.vertex_drag.dragged_node():
                self.viewport.schedule_render(urgent=True)  # the step's frame: its net, pin and markers at once
        if preview.curves is not None and self.plots is not None:
            try:
                self.plots.show_curves(node_id, preview.curves)
            except Exception as exc:
                log.warning("plots: %s: %s", node_id, exc)
            got["curves"] = preview.token

    def _dragging(self) -> bool:
        """A vertex of a fit is being dragged in the 3D view: the plots wait for its end (at most
        BUSY_DEFER_MS at a time), their paint would share the CPUs and the interpreter with the next step's fit."""
        drag = getattr(self, "vertex_drag", None)
        return drag is not None and drag.drag is not None

    def _on_drag_finished(self, *_args) -> None:
        if self.plots is not None:
            self.plots.set_busy(self.evaluation.busy or self.previews.busy or self._dragging())

    def _on_previews_idle(self) -> None:
        if self.plots is not None and not self.evaluation.busy:
            self.plots.set_busy(self._dragging())
        if self.viewport is not None and not self.evaluation.busy:
            self.viewport.set_busy(False)
            self.viewport.settle()
            if self._final_states is not None:
                self.viewport.render_now_if_due()  # the frame and the nodes' new colours in one repaint
        if self._final_states is not None and not self.evaluation.busy:
            self._show_final_states()

    def _on_dock_visibility(self, _visible: bool = True) -> None:
        """A dock came into view: build what it missed while hidden (the latest values only)."""
        for node_id, token in list(self._preview_tokens.items()):
            values = self.preview_values(node_id)
            if values is not None and tuple((k, id(v)) for k, v in values.items()) == token:
                self._request_preview(node_id, values, token)

    def _update_preview_notes(self) -> None:
        """Tell each node how its picture differs from its values (decimated, hidden, not drawable)."""
        notes = self.viewport.notes() if self.viewport is not None else {}
        for node_id, item in self.scene.node_items.items():
            item.set_preview_note(notes.get(node_id))
        if self.inspector.node_id is not None:
            self.inspector.set_preview_note(notes.get(self.inspector.node_id))
        note = self.viewport.quality_note if self.viewport is not None else None
        self.quality_label.setText(f"3D view: {note}" if note else "")
        self.quality_label.setVisible(bool(note))

    def _saved_budget(self) -> int:
        from .visuals import SCENE_BUDGET

        try:
            value = int(self.settings.value("previewBudget", SCENE_BUDGET))
        except (TypeError, ValueError):
            value = SCENE_BUDGET
        return max(10_000, value)

    def scene_budget(self) -> int:
        """The vertices the 3D view may draw now, shared by the previews: the Preview Budget, and with
        Keep Frames Fast no more than this machine renders in a frame's time (measured by the viewport)."""
        budget = self.previews.budget
        if self.viewport is not None and self.frame_limit_action.isChecked():
            fits = self.viewport.frame_budget()
            if fits is not None:
                budget = min(budget, fits)
        return budget

    def _saved_frame_limit(self) -> bool:
        return str(self.settings.value("keepFramesFast", "true")).lower() not in ("false", "0")

    def set_frame_limited(self, flag: bool) -> None:
        """Keep Frames Fast on or off (kept in the settings); previews are rebuilt."""
        flag = bool(flag)
        self.settings.setValue("keepFramesFast", "true" if flag else "false")
        if self.frame_limit_action.isChecked() != flag:
            self.frame_limit_action.setChecked(flag)  # comes back here through toggled
            return
        self._rebuild_previews()

    def set_preview_budget(self, vertices: int) -> None:
        """Vertices the 3D view may draw, shared by the previews (kept in the settings); previews are rebuilt."""
        vertices = max(10_000, int(vertices))
        self.settings.setValue("previewBudget", vertices)
        if vertices == self.previews.budget:
            return
        self.previews.budget = vertices
        self._rebuild_previews()

    def _rebuild_previews(self) -> None:
        self._delivered.clear()
        self._asked.clear()
        for node_id in list(self._preview_tokens):
            values = self.preview_values(node_id)
            if values is not None:
                self._request_preview(node_id, values, self._preview_tokens[node_id])

    def choose_preview_budget(self) -> None:
        value = ask_preview_budget(self, self.previews.budget)
        if value is not None:
            self.set_preview_budget(value)
            from .visuals import BYTES_PER_VERTEX

            self._show_status(f"the 3D view draws at most {value:,} vertices (about "
                              f"{value * BYTES_PER_VERTEX / 2**20:,.0f} MB); larger previews are decimated", 6000)

    def shortcut_text(self) -> str:
        """Every shortcut of the studio as an HTML table (Help ▸ Keyboard Shortcuts)."""
        rows = []
        actions = [self.new_action, self.open_action, self.save_action, self.save_as_action, self.bake_action,
                   self.undo_action,
                   self.redo_action, self.editor.copy_action, self.editor.paste_action,
                   self.editor.duplicate_action, self.editor.delete_action, self.editor.select_all_action,
                   self.editor.search_action, self.editor.rename_action, self.editor.group_action,
                   self.editor.ungroup_action, self.editor.frame_action, self.editor.arrange_action,
                   self.evaluate_action, self.run_exports_action, self.cancel_action]
        if self.zoom_extents_action is not None:
            actions.append(self.zoom_extents_action)
        if self.viewport is not None:
            actions.append(self.viewport.actions_by_name["drag"])
        for a in actions:
            keys = ", ".join(k.toString(QKeySequence.NativeText) for k in a.shortcuts())
            rows.append(f"<tr><td>{a.text().replace('&', '')}</td><td><b>{keys}</b></td></tr>")
        rows += [f"<tr><td>{what}</td><td><b>{how}</b></td></tr>" for what, how in (
            ("Add a node", "Tab, double-click the canvas, or drag from the Nodes dock"),
            ("Link ports", "drag from a port to a port (from a linked input: move or remove its wire)"),
            ("Zoom", "mouse wheel (around the cursor)"),
            ("Pan", "middle-drag, or Space + drag"),
            ("Select", "click, Shift/Ctrl+click, or drag a rectangle"),
            ("Rename a node", "double-click its title, or F2"),
            ("Move a group", "drag its title bar"),
            ("3D view", "left-drag orbits, middle-drag pans, wheel zooms; Home: zoom extents"),
            ("Shape a fit by hand", "select a Fit To Target node, G, then drag a vertex of its net"),
        )]
        return "<table cellspacing=6>" + "".join(rows) + "</table>"

    def show_shortcuts(self) -> None:
        QMessageBox.information(self, "Keyboard shortcuts", self.shortcut_text())

    # -- bake -------------------------------------------------------------------------------------------------
    def bake_target(self) -> Path:
        """Where a one-click bake writes: the path chosen last for this document, else ``<graph>.bake.3dm``
        next to the graph file (``out/`` under the working folder for an untitled graph)."""
        if self._bake_path is not None:
            return self._bake_path
        if self.path is not None:
            return self.path.with_name(f"{self.path.stem}.bake.3dm")
        stem = Path(self.example_name).stem if self.example_name else "untitled"
        return Path(os.getcwd()) / "out" / f"{stem}.bake.3dm"

    def bake_selection(self, path=None) -> bool:
        """Bake the selected nodes' current geometry into one .3dm (off the GUI thread); False when
        there is nothing to bake. :attr:`baked` reports the result."""
        nodes = self.scene.selected_node_ids()
        if not nodes:
            self._show_status("bake: select the nodes whose geometry to bake", 5000)
            return False
        items, missing = [], []
        for n in nodes:
            values = self._values_or_none(n)
            if values is None or self.graph.node(n).type.is_export:
                missing.append(self.scene.label(n))
                continue
            items.append((self.scene.label(n), values))
        if not items:
            self._show_status(f"bake: no results to bake ({', '.join(missing)} not evaluated or failed)", 6000)
            return False
        target = Path(path) if path is not None else self.bake_target()
        if self._bake_future is not None and not self._bake_future.done():
            self._show_status("bake: the previous bake is still being written", 4000)
            return False
        from concurrent.futures import ThreadPoolExecutor

        from .bake import bake_3dm

        title = str(self.graph.meta.get("title") or self.document_name())
        if self._bake_executor is None:
            self._bake_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hyparflow-bake")
        self._show_status(f"baking {len(items)} node{'s' if len(items) > 1 else ''} to {target}…", 0)
        fut = self._bake_executor.submit(bake_3dm, items, target, title=title)
        self._bake_future = fut
        fut.add_done_callback(lambda f: self._bake_relay.emit(f, missing))
        return True

    def bake_selection_as(self) -> bool:
        start = str(self.bake_target())
        path, _ = QFileDialog.getSaveFileName(self, "Bake selection to", start, "Rhino models (*.3dm)")
        if not path:
            return False
        if not path.lower().endswith(".3dm"):
            path += ".3dm"
        self._bake_path = Path(path)
        return self.bake_selection(self._bake_path)

    def _on_baked(self, future, missing) -> None:
        exc = future.exception()
        if exc is not None:
            self._show_status(f"bake failed: {exc}", 10000)
            self.baked.emit(None, str(exc))
            return
        report = future.result()
        bits = [f"baked {report.objects:,} object{'s' if report.objects != 1 else ''} from "
                f"{len(report.layers)} node{'s' if len(report.layers) != 1 else ''} to {report.path}"]
        if report.skipped or missing:
            bits.append("left out: " + "; ".join(report.skipped + [f"{m} (no result)" for m in missing]))
        self._show_status(" — ".join(bits), 10000)
        self.baked.emit(report, "")

    # -- sweeps ---------------------------------------------------------------------------------------------
    def open_sweep_dialog(self) -> None:
        dialog = QtSweepDialog(self.graph, self)
        if dialog.exec() == QtSweepDialog.Accepted:
            self.start_sweep(*dialog.spec())

    def start_sweep(self, param: str, start: float, stop: float, count: int, metric: str) -> bool:
        """Sweep ``param`` (``node.param``) and plot ``metric`` (``node.output``) against it."""
        node, name = param.split(".")
        integer = self.graph.param_spec(node, name).kind == "int"
        ok = self.sweeper.start(fileformat.dumps(self.graph), param, start, stop, count, metric,
                                base_dir=self.graph.base_dir, integer=integer)
        if ok:
            self._show_status(f"sweeping {param} over {count} values…", 0)
        return ok

    def _on_sweep_progress(self, done: int, total: int) -> None:
        self._show_status(f"sweep: {done}/{total}", 0)

    def _on_sweep_finished(self, rows, x: str, y: str) -> None:
        failed = sum(1 for r in rows if r.get("error"))
        self._show_status(f"sweep done: {len(rows)} variants" + (f", {failed} failed" if failed else ""), 8000)
        if self.plots is not None:
            try:
                self.plots.show_sweep(rows, x, y)
            except ValueError as exc:
                self._show_status(f"sweep: {exc}", 10000)
            if self.plots_dock is not None:
                self.plots_dock.raise_()

    # -- selection and messages ---------------------------------------------------------------------------
    def _on_selection(self, node_ids: list) -> None:
        self.inspector.show_node(node_ids[0] if len(node_ids) == 1 else None)
        if len(node_ids) == 1:
            self.inspector.refresh_state(self._values_or_none(node_ids[0]))
        if self.viewport is not None:
            self.viewport.set_highlight(set(node_ids))
        if self.vertex_drag is not None:
            self.vertex_drag.set_selection(node_ids)

    def select_node(self, node_id: str) -> None:
        """Select ``node_id`` and bring it into view (what clicking a message does)."""
        if node_id not in self.scene.node_items:
            return
        self.scene.select_nodes([node_id])
        self.editor.centerOn(self.scene.node_items[node_id])

    def _show_status(self, text: str, timeout: int = 4000) -> None:
        self.statusBar().showMessage(text, timeout)

    # -- screenshot / close -----------------------------------------------------------------------------------
    def grab_window(self):
        """A picture of the whole window with the viewport freshly rendered."""
        QApplication.processEvents()
        if self.viewport is not None and self.viewport.isVisible():
            self.viewport.image(quality=True)  # the picture shown, multisampled
        QApplication.processEvents()
        pix = self.grab()
        vp = self.viewport
        if vp is not None and getattr(vp, "interactive", False) and vp.isVisible():
            # an OpenGL window does not show in QWidget.grab(): paint its own rendering over it
            from PySide6.QtGui import QImage, QPainter

            img = np.ascontiguousarray(vp.image())
            h, w = img.shape[:2]
            qimg = QImage(img.data, w, h, 3 * w, QImage.Format_RGB888)
            view = getattr(vp, "_view", vp)
            target = view.rect().translated(view.mapTo(self, view.rect().topLeft()))
            painter = QPainter(pix)
            painter.drawImage(target, qimg)
            painter.end()
        return pix

    def save_screenshot(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pix = self.grab_window()
        tmp = path.with_name(f".{path.name}.tmp.png")
        if not pix.save(str(tmp), "PNG"):
            raise OSError(f"screenshot: could not write {path}")
        os.replace(tmp, path)
        return path

    def _on_screenshot_action(self) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Save screenshot", "studio.png", "PNG pictures (*.png)")
        if name:
            self.save_screenshot(name if name.lower().endswith(".png") else name + ".png")

    def _on_shutdown(self) -> None:
        """Stop evaluating and autosaving; the work is saved or knowingly discarded."""
        self._shut_down = True
        self.previews.shutdown()
        self.evaluation.shutdown()
        if self._bake_executor is not None:
            self._bake_executor.shutdown(wait=True)  # a model being written is finished, not cut off
        self.autosaver.close()
        if self.viewport is not None:
            self.viewport.close_plotter()
        self._release_collector()

    def on_quit(self) -> None:
        """The application quits without closing this window: keep unsaved work for recovery."""
        if getattr(self, "_shut_down", False):
            return
        if self.is_modified:
            self.autosaver.autosave(force=True)
            self.autosaver.stop()
            self._shut_down = True
            self.previews.shutdown()
            self.evaluation.shutdown()
            if self.viewport is not None:
                self.viewport.close_plotter()
            self._release_collector()
        else:
            self._on_shutdown()

    def closeEvent(self, event):  # noqa: N802
        if not self.maybe_save():
            event.ignore()
            return
        self._save_layout()
        self._on_shutdown()
        self.scene.close()
        super().closeEvent(event)

    def showEvent(self, event):  # noqa: N802
        super().showEvent(event)
        if not self._docks_sized:
            self._docks_sized = True
            self._size_docks()
            state = self.settings.value("windowState")
            if state is not None and self.settings.value("layoutVersion") == _LAYOUT_VERSION:
                self.restoreState(state)

    def _save_layout(self) -> None:
        self.settings.setValue("windowState", self.saveState())
        self.settings.setValue("layoutVersion", _LAYOUT_VERSION)
        self.settings.sync()

    def sizeHint(self) -> QSize:  # noqa: N802
        return QSize(1600, 1000)
