"""The 3D viewport: every previewed node's values drawn through the visual registry.

:class:`QtViewport` holds, per node, the :class:`gui.visuals.Visual` datasets
it shows.  :meth:`QtViewport.show_visuals` draws a node's visuals (built off the
GUI thread, within the preview budget: :mod:`gui.qt_previews`);
:meth:`QtViewport.show_values` builds them here first.  When a value comes back
with the same topology (a slider drag), the points of the existing datasets are
updated in place and no actor is rebuilt.

One render per frame: every change (new points, a selection outline, a scalar
bar, a camera move) schedules one coalesced render on the event loop; nothing
renders synchronously but :meth:`render` itself. A viewport that is not visible
(its dock hidden or tabbed away) renders nothing and catches up when shown.

The camera frames the *design surface* (:meth:`set_design_nodes`, the graph's
main output; else the largest preview) when a document opens and when geometry
appears in an empty view; otherwise it stays where the user put it ("Zoom
Extents" frames everything shown). Construction geometry (co-normal nets,
glyphs) is drawn thin and ghosted, and in the "auto" mode hidden where it
would dwarf the design surface.

Two back ends, one API:

* ``interactive=True`` — VTK's trackball interaction in a window of its own:
  on X11 a native child window (:mod:`gui.qt_native_view`: the rest of the
  window stays on Qt's raster backing store), elsewhere pyvistaqt's
  ``QtInteractor`` (an OpenGL widget: the whole window is composed through
  OpenGL). ``HYPARFLOW_VIEW=native|opengl-widget`` chooses (:func:`view_kind`).
  Needs a platform with OpenGL windows: xcb (also on Xvfb), wayland, windows, cocoa.
* ``interactive=False`` — an off-screen pyvista ``Plotter`` (EGL where
  there is no display) rendered into an image shown in a ``QLabel``; the
  mouse orbits (left), pans (middle/right) and zooms (wheel).  This is what
  ``QT_QPA_PLATFORM=offscreen`` gets, so screenshots work headless.

``interactive=None`` picks the first where the Qt platform can do OpenGL
windows, else the second.
"""
from __future__ import annotations

import logging
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PySide6.QtCore import QEvent, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QActionGroup, QGuiApplication, QImage, QKeySequence, QPainter, QPixmap
from PySide6.QtWidgets import QFileDialog, QLabel, QMenu, QSizePolicy, QToolBar, QToolButton, QVBoxLayout, QWidget

from gui.render_cost import RenderCost
from gui.visuals import HIGHLIGHT_COLOR, Visual, label_format, legend_box, preview_visuals, update_dataset

__all__ = ["QtViewport", "view_kind", "VIEW_ENV", "VIEW_KINDS", "CAMERA_PRESETS", "GL_PLATFORMS", "BACKGROUND_BOTTOM", "BACKGROUND_TOP", "DWARF_RATIO",
           "CONSTRUCTION_MODES", "ZOOM_EXTENTS_KEYS", "DRAG_VERTICES_KEY", "FRAME_TIME_LIMIT_S", "MIN_FRAME_BUDGET"]

log = logging.getLogger(__name__)

#: Qt platforms whose windows can hold an OpenGL context (QtInteractor works there)
GL_PLATFORMS = frozenset({"xcb", "wayland", "wayland-egl", "windows", "cocoa", "eglfs"})
#: chooses the interactive 3D view: "native" (a native child window, X11 only) or "opengl-widget"
#: (pyvistaqt's QtInteractor); unset: native on xcb, the OpenGL widget elsewhere
VIEW_ENV = "HYPARFLOW_VIEW"
VIEW_KINDS = ("native", "opengl-widget")
#: Qt platforms where the 3D view can be a native child window with its own X11 OpenGL context
NATIVE_VIEW_PLATFORMS = frozenset({"xcb"})
#: preset -> (direction from the object towards the camera, view up)
CAMERA_PRESETS = {
    "iso": ((-1.0, -1.35, 0.95), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}
BACKGROUND_BOTTOM = "#1b1e23"   # matches the app's dark window colour
BACKGROUND_TOP = "#3a4049"
#: the 3D view's background as a Qt style sheet gradient (the off-screen picture is composed over it)
BACKGROUND_CSS = (f"qlineargradient(x1: 0, y1: 0, x2: 0, y2: 1, stop: 0 {BACKGROUND_TOP}, "
                  f"stop: 1 {BACKGROUND_BOTTOM})")
EDGE_COLOR = "#2a2d33"
_RENDER_INTERVAL_MS = 15        # coalescing window of scheduled renders
_MULTI_SAMPLES = 8              # anti-aliasing of a picture saved on purpose (a screenshot)
#: a render this soon after the previous one is part of a stream (a drag, a scrub, previews arriving):
#: drawn without anti-aliasing, and one anti-aliased frame follows when the stream stops
_STREAM_GAP_S = 0.25
_REFINE_MS = 300
#: a fast frame slower than this is not followed by an anti-aliased one (the wait would outweigh the looks)
_REFINE_LIMIT_S = 0.08
#: while the studio is busy, a change waits at most this long for its frame
_BUSY_DEFER_S = 1.0
#: a frame bringing this many props never drawn before first draws them alone, a few per event-loop turn
_PRIME_FROM = 2
_PRIME_BUDGET_S = 0.012   # of drawing new props alone in one turn
#: the note "no anti-aliasing: N ms a frame with it" keeps its figure while the cost stays within this fraction of it
_NOTE_TOLERANCE = 0.25
#: the longest a frame of the 3D view should take: the event loop waits for it. The previews are
#: sized to what this machine draws in that time (:meth:`QtViewport.frame_budget`)
FRAME_TIME_LIMIT_S = 0.035
#: the least the 3D view may draw, however slow the machine (a 170 x 170 grid: the design still reads,
#: and a document of the examples' size is drawn whole)
MIN_FRAME_BUDGET = 30_000
#: the view-filling surfaces the cost of a frame is measured with as the viewport opens (grid sides)
_CALIBRATION_SIDES = (32, 200)


#: how much of the highlight colour a selected plain surface takes on
HIGHLIGHT_TINT = 0.45
#: coincident-topology offset of a selected surface's outline (fields are offset by their layer, 1 or 2)
OUTLINE_OFFSET = 8.0
#: above this many points a selected surface is outlined by its border only (a silhouette is
#: recomputed at every camera move)
SILHOUETTE_LIMIT = 200_000
#: construction geometry whose bounding box is this many times the design surface's is hidden ("auto")
DWARF_RATIO = 1.5
#: how construction geometry is shown: "auto" (ghosted, hidden where it would dwarf the design), "show", "hide"
CONSTRUCTION_MODES = ("auto", "show", "hide")
#: "Zoom Extents": Rhino's key, and Home (the view-all key of most 3D programs)
ZOOM_EXTENTS_KEYS = ("Ctrl+Shift+E", "Home")
#: "Drag Vertices": Blender's grab key
DRAG_VERTICES_KEY = "G"


#: coincident-topology offset of point markers (drawn over the surface through the vertices they mark)
_MARKER_OFFSET = 12.0


def view_kind(platform: str | None = None, environ=None) -> str:
    """The interactive 3D view for the Qt ``platform`` (default: the running one): ``"native"`` or
    ``"opengl-widget"``, as :data:`VIEW_ENV` asks, else native where the platform allows it.

    A native child window with its own OpenGL context is an X11 thing: on Wayland, macOS and
    Windows the view is pyvistaqt's OpenGL widget, and asking for ``native`` there is refused.

    >>> view_kind("xcb", {}), view_kind("wayland", {}), view_kind("xcb", {"HYPARFLOW_VIEW": "opengl-widget"})
    ('native', 'opengl-widget', 'opengl-widget')
    """
    if platform is None:
        platform = QGuiApplication.platformName()
    env = os.environ if environ is None else environ
    asked = env.get(VIEW_ENV, "").strip().lower()
    if asked and asked not in VIEW_KINDS:
        raise ValueError(f"{VIEW_ENV}: expected one of {', '.join(VIEW_KINDS)}, got {env.get(VIEW_ENV)!r}")
    if asked == "native" and platform not in NATIVE_VIEW_PLATFORMS:
        raise ValueError(f"{VIEW_ENV}=native: the native 3D view needs X11 (the xcb platform), "
                         f"not {platform!r}; use opengl-widget")
    if asked:
        return asked
    return "native" if platform in NATIVE_VIEW_PLATFORMS else "opengl-widget"


def _blend(a: str, b: str, t: float) -> str:
    """``a`` moved a fraction ``t`` towards ``b`` (hex colours).

    >>> _blend("#000000", "#ffffff", 0.5)
    '#808080'
    """
    ca = [int(a[k:k + 2], 16) for k in (1, 3, 5)]
    cb = [int(b[k:k + 2], 16) for k in (1, 3, 5)]
    return "#" + "".join(f"{round(x + (y - x) * t):02x}" for x, y in zip(ca, cb))


@dataclass(eq=False)
class _Item:
    visual: Visual
    actor: object
    highlight: list = field(default_factory=list)  # extra actors drawn while the node is selected
    bounds: tuple | None = None
    hidden: bool = False  # construction geometry hidden by the construction mode


def _rgb(color: str) -> tuple[float, float, float]:
    return tuple(int(color[i:i + 2], 16) / 255.0 for i in (1, 3, 5))


def _diagonal(bounds) -> float:
    if bounds is None:
        return 0.0
    return float(np.linalg.norm([bounds[1] - bounds[0], bounds[3] - bounds[2], bounds[5] - bounds[4]]))


def _union(boxes) -> tuple | None:
    boxes = [b for b in boxes if b is not None]
    if not boxes:
        return None
    a = np.asarray(boxes, dtype=float)
    return (a[:, 0].min(), a[:, 1].max(), a[:, 2].min(), a[:, 3].max(), a[:, 4].min(), a[:, 5].max())


def _style_key(style: dict) -> dict:
    return {k: v for k, v in style.items() if k != "clim"}


_MOUSE_KINDS = {QEvent.Type.MouseButtonPress: "press", QEvent.Type.MouseMove: "move",
                QEvent.Type.MouseButtonRelease: "release"}


class _ImageView(QLabel):
    """The picture of an off-screen plotter, with mouse orbit, pan and zoom."""

    def __init__(self, viewport: "QtViewport"):
        super().__init__(viewport)
        self._viewport = viewport
        self._last = None
        self.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(64, 48)
        # the sky behind the scene: the picture is rendered on a transparent background and composed over
        # it here (a gradient drawn by VTK is one more full-view pass in every frame: software OpenGL 3 ms)
        self.setStyleSheet(f"background: {BACKGROUND_CSS};")
        self._picture: QPixmap | None = None

    def sizeHint(self) -> QSize:  # noqa: N802 - Qt API
        return QSize(640, 480)

    def set_picture(self, pix: QPixmap) -> None:
        """Show a new frame: painted in place (``QLabel.setPixmap`` would ask the window to lay its docks out
        again, each frame, as a new text does)."""
        self._picture = pix
        self.update()

    def pixmap(self) -> QPixmap:  # noqa: D102 - the frame shown (QLabel's, as it would be)
        return self._picture if self._picture is not None else QPixmap()

    def paintEvent(self, event):  # noqa: N802 - Qt API
        super().paintEvent(event)   # the sky (the style sheet's background)
        if self._picture is not None and not self._picture.isNull():
            painter = QPainter(self)
            self.style().drawItemPixmap(painter, self.contentsRect(), int(self.alignment().value), self._picture)
            painter.end()

    def resizeEvent(self, event):  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._viewport._on_image_resized()

    def mousePressEvent(self, event):  # noqa: N802 - Qt API
        self._last = event.position()
        self._viewport._set_dragging(True)
        self._viewport._on_user_camera()
        event.accept()

    def mouseReleaseEvent(self, event):  # noqa: N802 - Qt API
        self._last = None
        self._viewport._set_dragging(False)
        event.accept()

    def mouseMoveEvent(self, event):  # noqa: N802 - Qt API
        if self._last is None:
            return
        pos = event.position()
        dx, dy = pos.x() - self._last.x(), pos.y() - self._last.y()
        self._last = pos
        cam = self._viewport.plotter.camera
        if event.buttons() & Qt.MouseButton.LeftButton:
            cam.Azimuth(-0.4 * dx)
            cam.Elevation(0.4 * dy)
            cam.OrthogonalizeViewUp()
        else:  # pan in the view plane
            fp, pos3 = np.array(cam.focal_point), np.array(cam.position)
            up = np.array(cam.up)
            back = pos3 - fp
            dist = np.linalg.norm(back)
            right = np.cross(up, back)
            right /= np.linalg.norm(right) or 1.0
            scale = 2.0 * dist * np.tan(np.radians(cam.view_angle) / 2.0) / max(self.height(), 1)
            shift = (-dx * right + dy * up) * scale
            cam.focal_point = (fp + shift).tolist()
            cam.position = (pos3 + shift).tolist()
        self._viewport.plotter.reset_camera_clipping_range()
        self._viewport.schedule_render(urgent=True)
        event.accept()

    def wheelEvent(self, event):  # noqa: N802 - Qt API
        self._viewport._on_user_camera()
        steps = event.angleDelta().y() / 120.0
        self._viewport.plotter.camera.Zoom(1.15 ** steps)
        self._viewport.plotter.reset_camera_clipping_range()
        self._viewport.schedule_render(urgent=True)
        event.accept()


class QtViewport(QWidget):
    """The 3D preview of the graph's nodes.

    Parameters
    ----------
    parent : QWidget, optional
    interactive : bool or None
        True: the interactive view (:func:`view_kind`: a native window on X11,
        pyvistaqt ``QtInteractor`` elsewhere); False: an off-screen plotter
        shown as an image; None: interactive when the Qt platform has OpenGL
        windows (see :data:`GL_PLATFORMS`), else the image.

    Signals
    -------
    rendered
        After every render.
    notes_changed
        What the viewport says about the nodes it draws changed (:meth:`notes`).
    """

    rendered = Signal()
    notes_changed = Signal()

    def __init__(self, parent=None, *, interactive: bool | None = None):
        super().__init__(parent)
        if interactive is None:
            interactive = QGuiApplication.platformName() in GL_PLATFORMS
        self.interactive = bool(interactive)
        self._items: dict[str, dict[str, _Item]] = {}
        self._highlight: set[str] = set()
        self._show_edges = False
        self._closed = False
        self._dragging = False
        self._frame_pending = True        # frame the design once it shows (a new document, an empty view)
        self._design: tuple[str, ...] = ()
        self._render_deferred = False
        self.construction_mode = "auto"
        self.render_count = 0             # renders made (tests and benchmarks count them)
        self.render_times: list[float] = []  # seconds of the latest renders
        self.node_label = lambda node_id: node_id
        self._show_legend = True
        self._legend = None
        self.legend_entries: list[tuple[str, str]] = []   # (label, colour) of the 3D legend
        self._warmed = False
        self.render_cost = RenderCost()   # what a frame costs here (calibrated as the viewport opens)
        self.problems: dict[str, str] = {}  # node id -> why a value could not be drawn
        self.tool = None                  # takes the view's mouse events first (a vertex drag): see set_tool
        self._markers: dict[str, object] = {}   # key -> point-marker actor drawn over the previews

        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(0)
        self.toolbar = self._make_toolbar()
        layout.addWidget(self.toolbar)

        self.view_kind = view_kind() if self.interactive else "image"
        if self.view_kind == "native":
            from gui.qt_native_view import NativeView

            self.plotter = NativeView(self, on_lost=self.close_plotter)
            self._view = self.plotter.interactor
            layout.addWidget(self.plotter.widget, 1)
        elif self.interactive:
            from pyvistaqt import QtInteractor

            # no multisampling: with software OpenGL it costs several times a frame; FXAA smooths idle frames
            self.plotter = QtInteractor(self, off_screen=False, auto_update=False, multi_samples=0)
            self._view = self.plotter.interactor
            layout.addWidget(self._view, 1)
        else:
            import pyvista as pv

            self.plotter = pv.Plotter(off_screen=True, window_size=(640, 480))
            self._view = _ImageView(self)
            layout.addWidget(self._view, 1)
        self._view.installEventFilter(self)

        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(_RENDER_INTERVAL_MS)
        self._timer.timeout.connect(self._on_render_timer)
        self._drawn_props: set[str] = set()   # the props drawn in the latest frame (their addresses)
        self._priming = False
        self._refine_timer = QTimer(self)  # the anti-aliased frame after a stream of fast ones
        self._refine_timer.setSingleShot(True)
        self._refine_timer.setInterval(_REFINE_MS)
        self._refine_timer.timeout.connect(self._refine)
        self._last_render = -1.0
        self._fast_shown = False
        self.busy = False                 # the studio is evaluating or building previews: frames wait for it
        self._busy_deferred = False
        self._defer_timer = QTimer(self)
        self._defer_timer.setSingleShot(True)
        self._defer_timer.timeout.connect(self._on_defer_timeout)
        #: the latest full frame measured, plain (False) and anti-aliased (True): (scene, seconds, frame number)
        self._measured: dict[bool, tuple | None] = {False: None, True: None}
        self._fxaa_extra: float | None = None   # what FXAA adds to a frame here, measured (seconds)
        self.quality_note: str | None = None    # why the still picture is not anti-aliased (shown in the toolbar)
        self._quality_cost: float | None = None  # the anti-aliased frame's cost the note gives

        self._setup_scene()
        self.vtk_renders = 0              # every Render() of the window, whoever asked for it
        self.plotter.render_window.AddObserver("StartEvent", self._count_vtk_render)
        if self.interactive:  # a user's orbit, pan or zoom: the camera is theirs from now on
            self.plotter.iren.interactor.AddObserver("StartInteractionEvent", lambda *_: self._on_user_camera())
            self.plotter.iren.interactor.AddObserver("MouseWheelForwardEvent", lambda *_: self._on_user_camera())
            self.plotter.iren.interactor.AddObserver("MouseWheelBackwardEvent", lambda *_: self._on_user_camera())

    def _count_vtk_render(self, *_):
        self.vtk_renders += 1

    # ------------------------------------------------------------------ setup
    def _make_toolbar(self) -> QToolBar:
        bar = QToolBar("Viewport", self)
        bar.setIconSize(QSize(14, 14))
        bar.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        bar.setStyleSheet(
            "QToolBar { background: #25282d; border: none; border-bottom: 1px solid #15171a; spacing: 2px; padding: 2px; }"
            "QToolButton { color: #d7dbe0; background: transparent; border: 1px solid transparent;"
            " border-radius: 3px; padding: 2px 8px; }"
            "QToolButton:hover { background: #343840; border-color: #454a53; }"
            "QToolButton:checked { background: #3a4350; border-color: #4f8fe6; }"
        )
        self.actions_by_name: dict[str, QAction] = {}
        for preset, tip in (("iso", "Isometric view"), ("top", "Top view (looking down z)"),
                            ("front", "Front view (looking along +y)")):
            act = bar.addAction(preset.capitalize(), lambda p=preset: self.set_camera(p))
            act.setToolTip(tip)
            self.actions_by_name[preset] = act
        act = bar.addAction("Zoom Extents", self.reset_camera)
        act.setToolTip(f"Frame everything shown ({' or '.join(ZOOM_EXTENTS_KEYS)})")
        act.setShortcut(QKeySequence(ZOOM_EXTENTS_KEYS[1]))  # the window's View menu has the other
        act.setShortcutContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
        self.actions_by_name["reset"] = self.actions_by_name["extents"] = act
        bar.addSeparator()
        button = QToolButton(bar)
        button.setText("Construction")
        button.setToolTip("Co-normal nets and arrows: Auto hides what would dwarf the design surface")
        button.setPopupMode(QToolButton.ToolButtonPopupMode.InstantPopup)
        menu = QMenu(button)
        group = QActionGroup(menu)
        for mode, text in (("auto", "Auto (hide what dwarfs the design)"), ("show", "Show all"), ("hide", "Hide all")):
            a = menu.addAction(text, lambda m=mode: self.set_construction_mode(m))
            a.setCheckable(True)
            a.setChecked(mode == "auto")
            group.addAction(a)
            self.actions_by_name[f"construction.{mode}"] = a
        button.setMenu(menu)
        bar.addWidget(button)
        bar.addSeparator()
        act = bar.addAction("Edges")
        act.setCheckable(True)
        act.setToolTip("Show the mesh edges of surfaces")
        act.toggled.connect(self.set_show_edges)
        self.actions_by_name["edges"] = act
        act = bar.addAction("Legend")
        act.setCheckable(True)
        act.setChecked(True)
        act.setToolTip("Name the nodes drawn (by their nicknames)")
        act.toggled.connect(self.set_show_legend)
        self.actions_by_name["legend"] = act
        bar.addSeparator()
        act = bar.addAction("Drag Vertices")
        act.setCheckable(True)
        act.setShortcut(QKeySequence(DRAG_VERTICES_KEY))
        act.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        act.setToolTip(f"Pick a vertex of the selected fit's net and drag it: it is pinned where you let go "
                       f"({DRAG_VERTICES_KEY}; one undo step per drag)")
        self.actions_by_name["drag"] = act
        bar.addSeparator()
        act = bar.addAction("Screenshot…", self._on_screenshot_action)
        act.setToolTip("Save the view as a PNG picture")
        self.actions_by_name["screenshot"] = act
        self._quality_label = QLabel(bar)
        self._quality_label.setStyleSheet("QLabel { color: #9aa1ab; padding: 0 6px; }")
        self._quality_label.setVisible(False)
        self._quality_action = bar.addWidget(self._quality_label)
        self._quality_action.setVisible(False)
        return bar

    def _setup_scene(self) -> None:
        from vtkmodules.vtkRenderingCore import vtkMapper

        vtkMapper.SetResolveCoincidentTopologyToPolygonOffset()  # net lines over the surface they bound
        p = self.plotter
        p.set_background(BACKGROUND_BOTTOM, top=BACKGROUND_TOP)
        if not self.interactive:
            p.render_window.SetAlphaBitPlanes(1)  # plain frames leave the sky to the widget: see _sky
        p.add_axes(line_width=2, color="#d7dbe0", labels_off=False)
        p.render_window.SetMultiSamples(0)
        # ghosted construction geometry blends plainly: order-independent translucency adds full-view
        # passes to every frame (software OpenGL: 20-40 ms at 600 x 600)
        p.renderer.SetUseOIT(False)
        self.set_camera("iso")

    # ------------------------------------------------------------------ values
    def show_values(self, node_id: str, values: dict, *, budget: int | None = None) -> None:
        """Build the visuals of a node's outputs here (within ``budget`` vertices each) and draw them.

        The studio builds them off the GUI thread instead (:mod:`gui.qt_previews`)
        and calls :meth:`show_visuals`.
        """
        if self._closed:
            return
        visuals, problems = preview_visuals(values or {}, budget)
        self.show_visuals(node_id, visuals, problems)

    def show_visuals(self, node_id: str, visuals: list, problems=()) -> None:
        """Draw a node's visuals (every visual it has: those it no longer has are removed).

        Visuals whose dataset keeps its topology are updated in place; the
        others are rebuilt.  ``problems`` (values that could not be drawn) are
        kept in :attr:`problems`.  After :meth:`close_plotter` it does nothing.
        """
        if self._closed:
            return
        for text in problems:
            log.warning("viewport: node %r: not drawn: %s", node_id, text)
        if problems:
            self.problems[node_id] = "; ".join(problems)
        else:
            self.problems.pop(node_id, None)
        was_empty = not self._items
        items = self._items.setdefault(node_id, {})
        seen = set()
        for vis in visuals:
            seen.add(vis.name)
            old = items.get(vis.name)
            if (old is not None and _style_key(old.visual.style) == _style_key(vis.style)
                    and update_dataset(old.visual.dataset, vis)):
                clim = vis.style.get("clim")
                if clim is not None:
                    old.actor.mapper.scalar_range = clim
                old.visual.style = vis.style
                old.visual.note, old.visual.exact = vis.note, vis.exact
                old.bounds = vis.bounds
                continue
            if old is not None:
                self._remove_item(node_id, old)
            items[vis.name] = self._add_item(node_id, vis)
        for name in [n for n in items if n not in seen]:
            self._remove_item(node_id, items.pop(name))
        if not items:
            del self._items[node_id]
        if self.plotter.scalar_bars:
            self._layout_scalar_bars()
        if was_empty and self._items:
            self._frame_pending = True  # geometry in an empty view: frame it once it has settled
        self._update_construction()
        if self._frame_pending and node_id in self._items:
            if node_id in self._design or not self._design:
                self.frame_design()
                if self._design:
                    self._frame_pending = False  # the design surface is framed: the camera stays from now on
        self._update_legend()
        self.schedule_render()
        self.notes_changed.emit()

    # ------------------------------------------------------------------ legend
    def set_node_label(self, fn) -> None:
        """How nodes are named in the 3D legend (``fn(node_id) -> str``: their nicknames)."""
        self.node_label = fn
        self._update_legend()

    def rename_node(self, node_id: str) -> None:
        if node_id in self._items:
            self._update_legend()

    def set_show_legend(self, flag: bool) -> None:
        self._show_legend = bool(flag)
        act = self.actions_by_name["legend"]
        if act.isChecked() != self._show_legend:
            act.setChecked(self._show_legend)
        self._update_legend()

    def _update_legend(self) -> None:
        """One entry per drawn node (visible), in its colour, named by its label; no render of its own."""
        if self._closed:
            return
        entries = []
        for node_id, items in self._items.items():
            shown = [it for it in items.values() if not it.hidden]
            if not shown:
                continue
            main = next((it for it in shown if not it.visual.construction), shown[0])
            color = main.visual.style.get("color") or "#c9ced6"
            entries.append((str(self.node_label(node_id)), color))
        if entries == self.legend_entries and (self._legend is not None) == (self._show_legend and bool(entries)):
            return
        self.legend_entries = entries
        renderer = self.plotter.renderer
        if self._legend is not None and not (self._show_legend and entries):
            renderer.RemoveViewProp(self._legend)
            self._legend = None
        if self._show_legend and entries:
            shown, self._legend = self._legend, legend_box(entries, self._legend, *self._legend_window())
            if shown is None:
                renderer.AddViewProp(self._legend)  # straight in: pyvista's add_legend would render at once
        self.schedule_render()

    def _legend_window(self) -> tuple[tuple[int, int], float]:
        """The render window's size and device pixel ratio, which the legend's box is laid out for."""
        return tuple(self.plotter.render_window.GetSize()), float(self._view.devicePixelRatioF())

    def _fit_legend(self) -> None:
        """Lay the legend out again for the window's size, if that changed since (before a frame)."""
        if self._legend is not None:
            legend_box(self.legend_entries, self._legend, *self._legend_window())

    def shown_counts(self, node_id: str) -> dict[str, int]:
        """Points of each visual shown for ``node_id`` (a builder may skip making datasets it can update)."""
        return {name: item.visual.dataset.n_points for name, item in self._items.get(node_id, {}).items()}

    def _actor_name(self, node_id: str, vis_name: str) -> str:
        return f"{node_id}/{vis_name}"

    def _add_item(self, node_id: str, vis: Visual) -> _Item:
        style = dict(vis.style)
        if self._show_edges and vis.role == "surface" and not vis.construction:
            style.update(show_edges=True, edge_color=EDGE_COLOR)
        bar = style.get("scalar_bar_args")
        if bar:
            style["scalar_bar_args"] = dict(bar, render=False)  # a new scalar bar must not render the scene
        actor = self.plotter.add_mesh(vis.dataset, name=self._actor_name(node_id, vis.name), reset_camera=False,
                                      render=False, **style)
        if vis.layer:
            mapper = actor.mapper
            mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(-1.0 * vis.layer, -1.0 * vis.layer)
            mapper.SetRelativeCoincidentTopologyLineOffsetParameters(-1.0 * vis.layer, -1.0 * vis.layer)
        item = _Item(vis, actor, bounds=vis.bounds)
        if node_id in self._highlight:
            self._apply_highlight(node_id, item, True)
        return item

    def _remove_item(self, node_id: str, item: _Item) -> None:
        self._apply_highlight(node_id, item, False)
        self.plotter.remove_actor(item.actor, render=False)
        title = (item.visual.style.get("scalar_bar_args") or {}).get("title")
        if title and title in self.plotter.scalar_bars and not any(
            (it.visual.style.get("scalar_bar_args") or {}).get("title") == title
            for nid, its in self._items.items() for it in its.values() if it is not item
        ):
            self.plotter.remove_scalar_bar(title, render=False)
            self._layout_scalar_bars()

    def _layout_scalar_bars(self) -> None:
        """Horizontal scalar bars stacked up from the bottom right, the oldest lowest, none overlapping.

        The bar of a field that is constant up to round-off is one colour, without
        labels, and its title says "exact".
        """
        exact = {(it.visual.style.get("scalar_bar_args") or {}).get("title")
                 for its in self._items.values() for it in its.values() if it.visual.exact is not None}
        for k, (title, bar) in enumerate(self.plotter.scalar_bars.items()):
            bar.SetOrientationToHorizontal()
            bar.SetTextPositionToPrecedeScalarBar()  # labels under the bar, the title above it
            bar.GetPositionCoordinate().SetValue(0.46, 0.03 + 0.13 * k)
            bar.GetPosition2Coordinate().SetValue(0.5, 0.11)
            bar.SetBarRatio(0.28)
            bar.SetVerticalTitleSeparation(2)
            if title in exact:
                bar.SetNumberOfLabels(0)
                bar.SetTitle(f"{title}: exact")
            else:
                bar.SetNumberOfLabels(4)
                lut = bar.GetLookupTable()
                if lut is not None:  # as many digits as the range shown needs ("89.91 ... 90.00", not "90 ... 90")
                    bar.SetLabelFormat(label_format(*lut.GetRange(), 4))
                bar.SetTitle(title)
            bar.GetTitleTextProperty().SetBold(False)
            bar.GetLabelTextProperty().SetBold(False)

    def remove_node(self, node_id: str) -> None:
        """Stop drawing a node (no error if it is not shown)."""
        items = self._items.pop(node_id, {})
        for item in items.values():
            self._remove_item(node_id, item)
        self.problems.pop(node_id, None)
        if not self._items:
            self._frame_pending = True  # the next geometry is framed afresh
        if items:
            self._update_construction()
            self._update_legend()
            self.schedule_render()
            self.notes_changed.emit()

    def clear(self) -> None:
        """Remove every node's visuals (a new document: its design is framed when it shows)."""
        for node_id in list(self._items):
            self.remove_node(node_id)
        self._frame_pending = True
        self.schedule_render()

    def actors_for(self, node_id: str) -> dict:
        """The datasets currently shown for ``node_id``, by visual name."""
        return {name: item.visual.dataset for name, item in self._items.get(node_id, {}).items()}

    def node_ids(self) -> list[str]:
        """The nodes currently drawn."""
        return list(self._items)

    def notes(self) -> dict[str, str]:
        """Per node, how its picture differs from its values: decimated to the budget, construction
        geometry hidden, values that could not be drawn."""
        out = {}
        for node_id, items in self._items.items():
            bits = list(dict.fromkeys(it.visual.note for it in items.values() if it.visual.note))
            if items and all(it.hidden for it in items.values()):
                why = ("3D View ▸ Construction: hidden" if self.construction_mode == "hide" else
                       "hidden in the 3D view: it would dwarf the design surface (3D View ▸ Construction ▸ Show all)")
                bits.append(why)
            if node_id in self.problems:
                bits.append(f"not drawn: {self.problems[node_id]}")
            if bits:
                out[node_id] = "; ".join(bits)
        for node_id, text in self.problems.items():
            out.setdefault(node_id, f"not drawn: {text}")
        return out

    # ------------------------------------------------------------------ construction geometry
    def set_construction_mode(self, mode: str) -> None:
        """"auto" (ghosted; hidden where it would dwarf the design surface), "show" or "hide"."""
        if mode not in CONSTRUCTION_MODES:
            raise ValueError(f"construction mode: expected one of {list(CONSTRUCTION_MODES)}, got {mode!r}")
        self.construction_mode = mode
        act = self.actions_by_name[f"construction.{mode}"]
        if not act.isChecked():
            act.setChecked(True)
        if self._update_construction():
            self._update_legend()
            self.schedule_render()
        self.notes_changed.emit()

    def _design_bounds(self):
        return _union(it.bounds for n in self._design for it in self._items.get(n, {}).values()
                      if not it.visual.construction)

    def _update_construction(self) -> bool:
        """Show or hide construction visuals by the mode; True when any changed."""
        design = _diagonal(self._design_bounds())
        changed = False
        for items in self._items.values():
            for item in items.values():
                if not item.visual.construction:
                    continue
                if self.construction_mode == "show":
                    hide = False
                elif self.construction_mode == "hide":
                    hide = True
                else:
                    hide = design > 0 and _diagonal(item.bounds) > DWARF_RATIO * design
                if hide != item.hidden:
                    item.hidden = hide
                    item.actor.SetVisibility(not hide)
                    for h in item.highlight:
                        h.SetVisibility(not hide)
                    changed = True
        return changed

    def hidden_nodes(self) -> set[str]:
        """Nodes whose every visual is hidden (construction geometry)."""
        return {n for n, items in self._items.items() if items and all(it.hidden for it in items.values())}

    # ------------------------------------------------------------------ look
    def set_highlight(self, node_ids) -> None:
        """Highlight the geometry of ``node_ids`` (the selection) in orange; others return to normal.

        Renders nothing itself: one coalesced render follows, and only if a drawn node changed.
        """
        new = set(node_ids or ())
        if self._closed:
            return
        changed = False
        for node_id, items in self._items.items():
            on = node_id in new
            if on != (node_id in self._highlight):
                for item in items.values():
                    self._apply_highlight(node_id, item, on)
                    changed = True
        self._highlight = new
        if changed:
            self.schedule_render()

    def highlighted(self) -> set[str]:
        """The node ids currently highlighted."""
        return set(self._highlight)

    def _apply_highlight(self, node_id: str, item: _Item, on: bool) -> None:
        prop = item.actor.prop
        style = item.visual.style
        if item.visual.role in ("lines", "points"):
            if on:
                prop.color = HIGHLIGHT_COLOR
                prop.line_width = float(style.get("line_width", 1.0)) + 1.5
                prop.point_size = float(style.get("point_size", 5.0)) + 2.0
                item.actor.mapper.scalar_visibility = False
            else:
                prop.color = style.get("color", "white") or "white"
                prop.line_width = float(style.get("line_width", 1.0))
                prop.point_size = float(style.get("point_size", 5.0))
                item.actor.mapper.scalar_visibility = style.get("scalars") is not None
            return
        renderer = self.plotter.renderer
        for actor in item.highlight:
            renderer.RemoveActor(actor)
        item.highlight = []
        solid = style.get("scalars") is None and style.get("color") is not None
        if solid:  # a plain surface takes on the highlight colour; a field keeps its colour map
            prop.color = _blend(style["color"], HIGHLIGHT_COLOR, HIGHLIGHT_TINT) if on else style["color"]
        if on:
            outline = self._outline(item.visual.dataset)
            outline.SetVisibility(not item.hidden)
            renderer.AddActor(outline)  # straight into the renderer: pyvista's add_* would render right away
            item.highlight.append(outline)

    def _outline(self, dataset):
        """An outline actor that follows the dataset as its points move: silhouette and border edges
        (border edges only for a large surface), drawn in front of what lies on the same surface."""
        from vtkmodules.vtkRenderingCore import vtkActor, vtkPolyDataMapper

        if dataset.n_points <= SILHOUETTE_LIMIT:
            from vtkmodules.vtkFiltersHybrid import vtkPolyDataSilhouette

            alg = vtkPolyDataSilhouette()
            alg.SetInputData(dataset)
            alg.SetCamera(self.plotter.renderer.GetActiveCamera())
            alg.SetEnableFeatureAngle(False)
            alg.BorderEdgesOn()
        else:
            from vtkmodules.vtkFiltersCore import vtkFeatureEdges

            alg = vtkFeatureEdges()
            alg.SetInputData(dataset)
            alg.BoundaryEdgesOn()
            alg.FeatureEdgesOff()
            alg.ManifoldEdgesOff()
            alg.NonManifoldEdgesOff()
        mapper = vtkPolyDataMapper()
        mapper.SetInputConnection(alg.GetOutputPort())
        mapper.ScalarVisibilityOff()
        mapper.SetRelativeCoincidentTopologyLineOffsetParameters(-OUTLINE_OFFSET, -OUTLINE_OFFSET)
        actor = vtkActor()
        actor.SetMapper(mapper)
        prop = actor.GetProperty()
        r, g, b = (int(HIGHLIGHT_COLOR[k:k + 2], 16) / 255.0 for k in (1, 3, 5))
        prop.SetColor(r, g, b)
        prop.SetLineWidth(3.5)
        prop.LightingOff()
        actor._hyparflow_filter = alg  # keep the pipeline alive with the actor
        return actor

    def set_show_edges(self, flag: bool) -> None:
        """Show or hide the mesh edges of every surface."""
        self._show_edges = bool(flag)
        act = self.actions_by_name["edges"]
        if act.isChecked() != self._show_edges:
            act.setChecked(self._show_edges)
        for items in self._items.values():
            for item in items.values():
                if item.visual.role == "surface" and not item.visual.construction:
                    item.actor.prop.show_edges = self._show_edges
                    item.actor.prop.edge_color = EDGE_COLOR
        self.schedule_render()

    # ------------------------------------------------------------------ camera
    def set_design_nodes(self, node_ids) -> None:
        """The nodes whose geometry is the design surface (the graph's main output): framed first,
        and the measure of what construction geometry would dwarf."""
        self._design = tuple(dict.fromkeys(node_ids or ()))
        if self._update_construction():
            self.schedule_render()

    def set_camera(self, preset: str) -> None:
        """Look from a preset direction ("iso", "top", "front") and frame everything shown."""
        if preset not in CAMERA_PRESETS:
            raise ValueError(f"camera preset: expected one of {sorted(CAMERA_PRESETS)}, got {preset!r}")
        if self._closed:
            return
        direction, up = CAMERA_PRESETS[preset]
        self.plotter.view_vector(direction, viewup=up, render=False)
        self.reset_camera()

    def reset_camera(self) -> None:
        """Zoom extents: frame everything shown (hidden construction geometry aside), keeping the view direction."""
        if self._closed:
            return
        self._frame(None)

    def frame_design(self) -> bool:
        """Frame the design surface (else the largest geometry shown); False when nothing is shown."""
        if self._closed:
            return False
        bounds = self._design_bounds()
        if bounds is None:
            shown = [it.bounds for its in self._items.values() for it in its.values()
                     if not it.hidden and it.bounds is not None]
            if not shown:
                return False
            bounds = max(shown, key=_diagonal)
        self._frame(bounds)
        return True

    def settle(self) -> None:
        """Everything due is drawn (the studio calls this when the previews of an evaluation are in):
        a framing still pending (a document without a design surface shown) happens now, once."""
        if self._frame_pending and self._items and self.frame_design():
            self._frame_pending = False

    def _on_user_camera(self) -> None:
        self._frame_pending = False  # the user moved the camera: it is theirs

    def _frame(self, bounds) -> None:
        renderer = self.plotter.renderer
        if bounds is None:
            renderer.reset_camera(render=False)  # Plotter.reset_camera renders regardless
        else:
            renderer.ResetCamera(*bounds)
        n_bars = len(self.plotter.scalar_bars)
        if n_bars:  # leave the bottom strip with the scalar bars free: shrink a little and lift the picture
            frac = min(0.5, 0.03 + 0.13 * n_bars)
            cam = self.plotter.camera
            cam.Zoom(1.0 - 0.6 * frac)
            fp, pos, up = (np.asarray(v, dtype=float) for v in (cam.focal_point, cam.position, cam.up))
            dist = np.linalg.norm(pos - fp)
            height = 2.0 * dist * np.tan(np.radians(cam.view_angle) / 2.0)
            shift = -up / (np.linalg.norm(up) or 1.0) * height * frac / 2.0
            cam.focal_point = (fp + shift).tolist()
            cam.position = (pos + shift).tolist()
        renderer.reset_camera_clipping_range()
        self.schedule_render()

    def camera_state(self) -> tuple:
        """(position, focal point, view up) of the camera, for tests and bookmarks."""
        cam = self.plotter.camera
        return tuple(cam.position), tuple(cam.focal_point), tuple(cam.up)

    def in_view(self, bounds, margin: float = 0.0) -> bool:
        """Whether the eight corners of ``bounds`` project inside the picture (``margin``: a fraction kept free)."""
        renderer = self.plotter.renderer
        w, h = self.plotter.window_size
        xs = bounds[0:2]
        ys = bounds[2:4]
        zs = bounds[4:6]
        for x in xs:
            for y in ys:
                for z in zs:
                    renderer.SetWorldPoint(x, y, z, 1.0)
                    renderer.WorldToDisplay()
                    dx, dy, _ = renderer.GetDisplayPoint()
                    if not (margin * w <= dx <= (1 - margin) * w and margin * h <= dy <= (1 - margin) * h):
                        return False
        return True

    # ------------------------------------------------------------------ tools, markers, screen projection
    def set_tool(self, tool) -> None:
        """Give the view's mouse events to ``tool`` first (None: the camera has them all).

        ``tool.mouse_event(kind, x, y, button)`` gets ``kind`` "press", "move" or
        "release" at widget coordinates; it returns True when it took the event,
        and the camera then never sees it: a drag the tool starts does not orbit.
        """
        self.tool = tool

    def eventFilter(self, obj, event):  # noqa: N802 - Qt API
        tool = self.tool
        if tool is not None and obj is self._view and not self._closed:
            kind = _MOUSE_KINDS.get(event.type())
            if kind is not None:
                pos = event.position()
                if tool.mouse_event(kind, pos.x(), pos.y(), event.button()):
                    event.accept()
                    return True
        return super().eventFilter(obj, event)

    @property
    def view_widget(self) -> QWidget:
        """The widget that shows the picture and gets the mouse (the interactor or the image)."""
        return self._view

    def set_markers(self, key: str, points, *, color: str, size: float, urgent: bool = True) -> None:
        """Draw ``points`` (K, 3) as round point markers of ``size`` pixels over the previews (no render
        of its own). Markers are not previews: no legend entry, no bounds, no selection outline.

        ``urgent``: drawn at once even while the studio is busy (:meth:`schedule_render`); False: with
        the next frame (a vertex drag's pin shows in the frame of the net it shapes)."""
        import pyvista as pv

        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        if self._closed:
            return
        if not len(pts):
            self.clear_markers(key)
            return
        actor = self._markers.get(key)
        if actor is not None and actor.mapper.dataset.n_points == len(pts):
            data = actor.mapper.dataset
            data.points = pts
            data.Modified()
            prop = actor.prop
            prop.color, prop.point_size = color, size
        else:
            if actor is not None:
                self.plotter.remove_actor(actor, render=False)
            cloud = pv.PolyData(pts)
            actor = self.plotter.add_mesh(cloud, name=f"markers/{key}", color=color, point_size=size,
                                          render_points_as_spheres=True, reset_camera=False, render=False,
                                          pickable=False, lighting=False)
            mapper = actor.mapper  # in front of the surface their vertices lie on
            mapper.SetRelativeCoincidentTopologyPointOffsetParameter(-_MARKER_OFFSET)
            self._markers[key] = actor
        self.schedule_render(urgent=urgent)

    def clear_markers(self, key: str | None = None, *, urgent: bool = True) -> None:
        """Remove the markers of ``key`` (None: all of them); ``urgent`` as in :meth:`set_markers`."""
        for k in [key] if key is not None else list(self._markers):
            actor = self._markers.pop(k, None)
            if actor is not None and not self._closed:
                self.plotter.remove_actor(actor, render=False)
                self.schedule_render(urgent=urgent)

    def markers(self) -> dict[str, np.ndarray]:
        """The marker points drawn, by key."""
        return {k: np.asarray(a.mapper.dataset.points) for k, a in self._markers.items()}

    def _projection(self) -> np.ndarray:
        renderer = self.plotter.renderer
        m = self.plotter.camera.GetCompositeProjectionTransformMatrix(renderer.GetTiledAspectRatio(), -1.0, 1.0)
        return np.array([[m.GetElement(r, c) for c in range(4)] for r in range(4)])

    def project(self, points) -> np.ndarray:
        """Widget coordinates (K, 2) of world ``points`` (K, 3) in the current view (x right, y down, pixels);
        points behind the camera get NaN."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        clip = np.c_[pts, np.ones(len(pts))] @ self._projection().T
        w = clip[:, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            ndc = clip[:, :2] / np.where(w > 0, w, np.nan)[:, None]
        size = self._view.width(), self._view.height()
        return np.c_[(ndc[:, 0] + 1.0) * 0.5 * size[0], (1.0 - ndc[:, 1]) * 0.5 * size[1]]

    def view_ray(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """The line of sight through widget point (x, y): (a point on it, its unit direction away from the eye)."""
        w, h = max(self._view.width(), 1), max(self._view.height(), 1)
        nx, ny = 2.0 * x / w - 1.0, 1.0 - 2.0 * y / h
        inv = np.linalg.inv(self._projection())
        near, far = (inv @ np.array([nx, ny, z, 1.0]) for z in (-1.0, 1.0))
        near, far = near[:3] / near[3], far[:3] / far[3]
        d = far - near
        return near, d / (np.linalg.norm(d) or 1.0)

    def on_view_plane(self, x: float, y: float, through) -> np.ndarray:
        """The point under widget point (x, y) on the plane through ``through`` parallel to the view plane."""
        p0 = np.asarray(through, dtype=np.float64)
        normal = np.asarray(self.plotter.camera.GetDirectionOfProjection(), dtype=np.float64)
        origin, d = self.view_ray(x, y)
        denom = float(d @ normal)
        if abs(denom) < 1e-12:
            return p0.copy()
        return origin + d * (float((p0 - origin) @ normal) / denom)

    # ------------------------------------------------------------------ rendering
    def schedule_render(self, *, urgent: bool = False) -> None:
        """Render soon, once for any number of changes in a short while.

        While the studio is busy (an evaluation or its previews under way) a change
        waits for the end of it — at most :data:`_BUSY_DEFER_S` — and everything
        arrives in one frame, as Grasshopper redraws once a solution is done;
        ``urgent`` (the user moving the camera) renders at once anyway.
        """
        if self._closed:
            return
        if self.busy and not urgent:
            self._busy_deferred = True
            if not self._defer_timer.isActive():
                self._defer_timer.start(int(1000 * _BUSY_DEFER_S))
            return
        if not self._timer.isActive():
            self._timer.start()

    def _on_render_timer(self) -> None:
        if self.isVisible() and not self._closed and self._prime_new_props():
            self._timer.start(0)   # more of them, or the frame itself, in the next turn
            return
        self.render()

    def _props(self) -> list:
        return [prop for renderer in self.plotter.render_window.GetRenderers() for prop in renderer.GetViewProps()]

    def _prime_new_props(self) -> bool:
        """Draw the props this frame brings (previews, scalar bars, the legend) each alone, not shown, for
        at most :data:`_PRIME_BUDGET_S` of this turn, and once they all are, the whole scene once, not
        shown, in a turn of its own (on-screen views); whether anything was drawn (the frame then follows in
        the next turn).

        With software OpenGL a prop's first draw costs several times its next ones (its buffers, its
        shader program, the text of a scalar bar: 25-30 ms more for the first frame of a document
        with every preview on), and the first draw of them all together still costs more than a frame
        (for the 2000 x 2000 document with every preview on, 15-22 ms of the GUI thread's CPU against
        10-14 ms for the frame after it); drawn apart, each turn costs about a frame and the frame costs
        what a frame costs.  Off screen the frame follows the props at once (the extra draw made the
        event loop's waits longer there, not shorter).
        An on-screen view draws into its back buffer with the swap of buffers off, so that the window
        keeps showing its last frame.  Each draw is finished (``WaitForCompletion``) in its turn: a
        software renderer (Mesa's llvmpipe) otherwise only queues it, until a swap or a read-back
        rasterizes everything queued since: the whole scene's turn paid for all the props' (70-90 ms of
        rasterizing CPU in it for that document, 20-70 with each draw finished), and the budget below
        counted none of it.
        Only for frames bringing :data:`_PRIME_FROM` props or more (a selection's outline is drawn with
        its frame).
        """
        visible = [prop for prop in self._props() if prop.GetVisibility()]
        new = [prop for prop in visible if prop.GetAddressAsString("vtkObject") not in self._drawn_props]
        if not new and not (self._priming and self.interactive):  # off-screen, the frame follows at once
            self._priming = False
            return False
        if new and len(new) < _PRIME_FROM and not self._priming:
            return False
        self._priming = bool(new)  # after the props alone, the whole scene once
        p = self.plotter
        if p._first_time:  # pyvista frames the camera once, before the first picture
            p._on_first_render_request()
        t0 = time.perf_counter()
        rw = p.render_window
        swaps = bool(rw.GetSwapBuffers())
        try:
            if self.interactive:
                rw.MakeCurrent()
                rw.SwapBuffersOff()  # drawn into the back buffer only: the window keeps showing its last frame
            if not new:
                rw.Render()
                rw.WaitForCompletion()
                return True
            for prop in visible:
                prop.VisibilityOff()
            try:
                for prop in new:
                    prop.VisibilityOn()
                    rw.Render()
                    rw.WaitForCompletion()
                    prop.VisibilityOff()
                    self._drawn_props.add(prop.GetAddressAsString("vtkObject"))
                    if time.perf_counter() - t0 > _PRIME_BUDGET_S:
                        break
            finally:
                for prop in visible:
                    prop.VisibilityOn()
        finally:
            if swaps != bool(rw.GetSwapBuffers()):
                rw.SetSwapBuffers(swaps)
        return True

    def render(self) -> None:
        """Render now (and emit :attr:`rendered`); a viewport that is not visible defers it until shown."""
        if self._closed:
            return
        self._timer.stop()
        self._timer.setInterval(_RENDER_INTERVAL_MS)
        self._busy_deferred = False
        if not self.isVisible():
            self._render_deferred = True
            return
        self._render_deferred = False
        now = time.perf_counter()
        fast = self._dragging or now - self._last_render < _STREAM_GAP_S
        affordable = self.antialias_affordable()
        self._draw(antialias=affordable and not fast)
        self._last_render = time.perf_counter()
        # a plain frame is followed by an anti-aliased one once the view is still and the studio idle --
        # unless that would take longer than a frame may here (software OpenGL, a busy machine): then the
        # plain frame stays (_refine says so)
        self._note_quality(affordable)
        self._fast_shown = (fast or not affordable) and self.render_times[-1] < _REFINE_LIMIT_S
        if self._fast_shown:
            self._refine_timer.start()
        else:
            self._refine_timer.stop()
        self.rendered.emit()

    def _draw(self, *, antialias: bool, samples: int = 0) -> None:
        """One render: FXAA when ``antialias`` (a cheap pass), ``samples`` multisamples (pictures on purpose)."""
        self.render_count += 1
        t0 = time.perf_counter()
        renderer = self.plotter.renderer
        self._fit_legend()
        if bool(renderer.GetUseFXAA()) != (antialias and not samples):
            renderer.SetUseFXAA(antialias and not samples)
        if self.interactive:
            self.plotter._render()  # synchronous, on the GUI thread
        else:
            self._sky(drawn=antialias or bool(samples))
            rw = self.plotter.render_window
            if rw.GetMultiSamples() != samples:
                rw.SetMultiSamples(samples)
            self._show_image(self._grab())
        self._priming = False
        self._drawn_props = {prop.GetAddressAsString("vtkObject") for prop in self._props() if prop.GetVisibility()}
        seconds = time.perf_counter() - t0
        self.render_times.append(seconds)
        del self.render_times[:-64]
        if not samples:  # a multisampled picture on purpose says nothing about interactive frames
            self.render_cost.observe(self.drawn_vertices(), seconds, antialias=antialias)
            self._measure(bool(antialias), seconds)

    def _scene_key(self) -> tuple:
        """What a frame's cost depends on besides the camera: the props drawn, their vertices, the view's size."""
        return (self.drawn_vertices(), sum(1 for prop in self._props() if prop.GetVisibility()),
                tuple(self.plotter.render_window.GetSize()))

    def _measure(self, antialias: bool, seconds: float) -> None:
        key = self._scene_key()
        self._measured[antialias] = (key, seconds, self.render_count)
        other = self._measured[not antialias]
        if other is not None and other[0] == key:   # both kinds of frame of this scene: what FXAA adds
            plain, aa = (other[1], seconds) if antialias else (seconds, other[1])
            extra = max(aa - plain, 0.0)
            self._fxaa_extra = extra if self._fxaa_extra is None else 0.5 * (self._fxaa_extra + extra)

    def antialias_cost(self) -> float | None:
        """Seconds an anti-aliased frame of what is shown takes here: measured (the latest anti-aliased
        frame of this scene, or its latest plain one and what FXAA was measured to add), else predicted
        by the cost model from the vertices; None before anything is known."""
        key = self._scene_key()
        aa, plain = self._measured[True], self._measured[False]
        if aa is not None and aa[0] == key and not (plain is not None and plain[0] == key and plain[2] > aa[2]):
            return aa[1]
        if plain is not None and plain[0] == key:   # (plain frames drawn since follow the machine's load)
            extra = self._fxaa_extra
            if extra is None:
                extra = self.render_cost.fxaa * self.render_cost.scale if self.render_cost.calibrated else 0.0
            return plain[1] + extra
        if not self.render_cost.calibrated:
            return None
        return self.render_cost.predict(self.drawn_vertices(), antialias=True)

    def _set_quality_note(self, note: str | None) -> None:
        if note == self.quality_note:
            return
        self.quality_note = note
        self._quality_label.setText(note or "")
        self._quality_label.setToolTip(
            "A frame with anti-aliasing (FXAA) takes longer here than a frame may "
            f"({1000 * FRAME_TIME_LIMIT_S:.0f} ms: the studio waits for it): the view is drawn without it. "
            "Saved screenshots are always anti-aliased." if note else "")
        self._quality_label.setVisible(bool(note))
        self._quality_action.setVisible(bool(note))
        self.notes_changed.emit()   # the main window repeats the note in its status bar (the toolbar may fold it)

    def _sky(self, *, drawn: bool) -> None:
        """The background gradient drawn by VTK (``drawn``), or left transparent for the picture's widget
        to compose the frame over the same gradient.

        The gradient is one more pass over the whole view in every frame (software OpenGL: 3 ms of
        a 25 ms frame); composed by Qt it costs next to nothing, and the pixels are the same (within
        1/255). An anti-aliased frame draws it itself: FXAA smooths silhouettes against the pixels
        around them, which must then be the sky's.
        """
        renderer = self.plotter.renderer
        if bool(renderer.GetGradientBackground()) == drawn:
            return
        renderer.SetGradientBackground(drawn)
        renderer.SetBackground(*(_rgb(BACKGROUND_BOTTOM) if drawn else (0.0, 0.0, 0.0)))
        renderer.SetBackgroundAlpha(1.0 if drawn else 0.0)

    def drawn_vertices(self) -> int:
        """The vertices of the visuals shown (hidden construction geometry aside)."""
        return sum(it.visual.dataset.n_points for its in self._items.values() for it in its.values() if not it.hidden)

    def frame_budget(self, seconds: float = FRAME_TIME_LIMIT_S) -> int | None:
        """The vertices a frame may draw here within ``seconds`` (at least :data:`MIN_FRAME_BUDGET`),
        from the measured cost of frames (:class:`gui.render_cost.RenderCost`); None before it is known."""
        budget = self.render_cost.budget(seconds)
        return None if budget is None else max(MIN_FRAME_BUDGET, budget)

    def antialias_affordable(self) -> bool:
        """Whether an anti-aliased frame of what is shown stays within :data:`FRAME_TIME_LIMIT_S`, by the
        measured cost of its frames (:meth:`antialias_cost`; software OpenGL: FXAA can add half a frame,
        fill-rate bound, whatever the vertices). If not, frames are drawn plain, and the still picture too."""
        cost = self.antialias_cost()
        return cost is None or cost <= FRAME_TIME_LIMIT_S

    def _refine(self) -> None:
        if self._closed or not self._fast_shown:
            return
        if self._dragging or self.busy or self._timer.isActive():
            self._refine_timer.start()  # still streaming: wait for it to end
            return
        if not self.isVisible():
            self._render_deferred = True
            return
        affordable = self.antialias_affordable()   # measured on the plain frames since
        self._note_quality(affordable)
        if not affordable:  # an anti-aliased frame would take longer than a frame may: the plain one stays
            self._fast_shown = False
            return
        self._draw(antialias=True)
        self._last_render = -1.0
        self._fast_shown = False
        self.rendered.emit()

    def _note_quality(self, affordable: bool) -> None:
        cost = self.antialias_cost()
        if affordable or cost is None:
            self._set_quality_note(None)
            return
        shown = self._quality_cost
        if self.quality_note is not None and shown is not None and abs(cost - shown) <= _NOTE_TOLERANCE * shown:
            # the figure moves with every frame's cost: a new text would resize the toolbar's label and
            # the status bar's, and lay out the main window again (its docks), after every frame
            return
        self._quality_cost = cost
        self._set_quality_note(f"no anti-aliasing: {1000 * cost:.0f} ms a frame with it")

    def brings_new_props(self) -> bool:
        """Whether the next frame draws props the latest one did not (a new preview, scalar bar, legend):
        their first draw costs several frames' time with software OpenGL."""
        return any(prop.GetVisibility() and prop.GetAddressAsString("vtkObject") not in self._drawn_props
                   for prop in self._props())

    def render_now_if_due(self) -> None:
        """Render now if a render is scheduled (to share one repaint of the window with other changes);
        a frame that brings new props first draws them over turns (:meth:`_prime_new_props`), as
        every scheduled frame does."""
        if self._timer.isActive():
            self._on_render_timer()

    def set_busy(self, busy: bool) -> None:
        """While the studio evaluates or builds previews, changes wait for one frame at the end
        (:meth:`schedule_render`), drawn fast if others follow."""
        self.busy = bool(busy)
        if not self.busy and self._busy_deferred:
            self._busy_deferred = False
            self._defer_timer.stop()
            self._timer.start(0)  # everything has arrived: the frame now, not after the coalescing window

    def _on_defer_timeout(self) -> None:
        if self._busy_deferred:  # busy for long: show what there is, then wait again
            self._busy_deferred = False
            if not self._timer.isActive():
                self._timer.start()

    def showEvent(self, event):  # noqa: N802 - Qt API
        super().showEvent(event)
        if not self._warmed:
            self._warmed = True
            QTimer.singleShot(0, self._warm_up)
        if self._render_deferred:
            self.schedule_render()

    def _warm_up(self) -> None:
        """Compile the shader programs of the previews' looks once, as the window opens.

        With software OpenGL each one takes tens of milliseconds the first time it
        draws; done here, the first document's first frame does not pay for them.
        A speck of each look is drawn once at the focal point and removed.
        """
        if self._closed or self._items:
            return
        import pyvista as pv

        from gui.visuals import warm_up_visuals

        cam = self.plotter.camera
        speck = 1e-6 * max(cam.distance, 1e-9)
        added = []
        for vis in warm_up_visuals(center=cam.focal_point, size=speck):
            style = dict(vis.style)
            bar = style.pop("scalar_bar_args", None)
            style["show_scalar_bar"] = False if bar is not None else style.get("show_scalar_bar", False)
            added.append(self.plotter.add_mesh(vis.dataset, reset_camera=False, render=False, **style))
        renderer = self.plotter.renderer
        for fxaa in (False, True):
            renderer.SetUseFXAA(fxaa)
            self.plotter.render_window.Render()
        for actor in added:
            self.plotter.remove_actor(actor, render=False)
        try:
            self._calibrate()
        except Exception as exc:  # a view that cannot measure itself keeps the vertex budget alone
            log.warning("viewport: the cost of a frame could not be measured: %s", exc)
        renderer.SetUseFXAA(False)
        renderer.ResetCameraClippingRange()
        del pv
        self.schedule_render()

    def _calibrate(self) -> None:
        """Measure what a frame costs here: a surface filling the view at two sizes (three renders)."""
        from gui.visuals import calibration_visual

        cam = self.plotter.camera
        fp, pos, up = (np.asarray(v, dtype=float) for v in (cam.focal_point, cam.position, cam.up))
        distance = float(np.linalg.norm(pos - fp)) or 1.0
        half = 0.95 * distance * np.tan(np.radians(cam.view_angle) / 2.0)
        renderer, rw = self.plotter.renderer, self.plotter.render_window
        times = []
        for n in _CALIBRATION_SIDES:
            vis = calibration_visual(fp, (pos - fp) / distance, up, half, n)
            actor = self.plotter.add_mesh(vis.dataset, reset_camera=False, render=False, **vis.style)
            renderer.ResetCameraClippingRange()
            for fxaa in ((False, True) if n == _CALIBRATION_SIDES[0] else (True,)):
                renderer.SetUseFXAA(fxaa)
                t0 = time.perf_counter()
                rw.Render()
                times.append((vis.dataset.n_points, time.perf_counter() - t0))
            self.plotter.remove_actor(actor, render=False)
        (v1, plain), (_, aa), (v2, aa2) = times
        self.render_cost.calibrate(coarse=(v1, plain, aa), fine=(v2, aa2))

    def set_dragging(self, flag: bool) -> None:
        """A drag in the view (the camera's or a tool's) is under way: frames are drawn fast until it ends."""
        self._set_dragging(flag)

    def _set_dragging(self, flag: bool) -> None:
        self._dragging = bool(flag)
        if not flag:
            self.schedule_render()  # the full-quality picture once the mouse lets go

    def _grab(self) -> QImage:
        """Render the off-screen window and read the frame it just drew: premultiplied RGBA, its
        background transparent."""
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

        p = self.plotter
        if p._first_time:  # pyvista frames the camera once, before the first picture
            p._on_first_render_request()
        rw = p.render_window
        rw.Render()
        grab = vtkWindowToImageFilter()
        grab.SetInput(rw)
        grab.SetInputBufferTypeToRGBA()
        # the frame just rendered: pyvista's screenshot reads the front buffer, which with EGL here
        # sometimes still held an earlier frame (removed actors visible, new ones half drawn)
        grab.ReadFrontBufferOff()
        grab.ShouldRerenderOff()
        grab.Update()
        out = grab.GetOutput()
        w, h, _ = out.GetDimensions()
        rgba = vtk_to_numpy(out.GetPointData().GetScalars())
        # VTK blends onto the transparent background as premultiplied colour; its rows go bottom up
        img = QImage(rgba.data, w, h, 4 * w, QImage.Format.Format_RGBA8888_Premultiplied)
        return img.flipped(Qt.Orientation.Vertical)  # a copy of its own, top row first

    def _show_image(self, img: QImage) -> None:
        self._last_image = img
        pix = QPixmap.fromImage(img)
        pix.setDevicePixelRatio(self._view.devicePixelRatioF())
        self._view.set_picture(pix)

    def _composed(self) -> np.ndarray:
        """The last picture over the background, as the view shows it (H, W, 3) uint8."""
        from PySide6.QtGui import QColor, QLinearGradient, QPainter

        img = self._last_image
        w, h = img.width(), img.height()
        out = QImage(w, h, QImage.Format.Format_RGB888)
        sky = QLinearGradient(0, 0, 0, h)
        sky.setColorAt(0.0, QColor(BACKGROUND_TOP))
        sky.setColorAt(1.0, QColor(BACKGROUND_BOTTOM))
        painter = QPainter(out)
        painter.fillRect(0, 0, w, h, sky)
        painter.drawImage(0, 0, img)
        painter.end()
        bits = out.bits()
        rows = np.array(bits, dtype=np.uint8, copy=True)[:out.bytesPerLine() * h].reshape(h, -1)
        return np.ascontiguousarray(rows[:, :3 * w].reshape(h, w, 3))

    def _on_image_resized(self) -> None:
        if self._closed:
            return
        ratio = self._view.devicePixelRatioF()
        size = (max(int(self._view.width() * ratio), 16), max(int(self._view.height() * ratio), 16))
        if tuple(self.plotter.window_size) != size:
            self.plotter.window_size = size
            self.schedule_render()

    def image(self, *, quality: bool = False) -> np.ndarray:
        """The current picture, (H, W, 3) uint8, rendered now (``quality``: multisampled, for a saved picture)."""
        if self._closed:
            raise RuntimeError("the viewport is closed")
        self._timer.stop()
        if self.interactive:
            self._draw(antialias=True)
            return np.ascontiguousarray(np.asarray(self.plotter.screenshot(return_img=True))[..., :3])
        self._draw(antialias=True, samples=_MULTI_SAMPLES if quality else 0)
        self._fast_shown = False
        return self._composed()

    def screenshot(self, path) -> Path:
        """Write the view as a PNG to ``path`` (atomically: a temp file, then rename); returns the path."""
        path = Path(path)
        if path.suffix.lower() != ".png":
            raise ValueError(f"screenshot: expected a .png path, got {str(path)!r}")
        img = self.image(quality=True)
        h, w = img.shape[:2]
        qimg = QImage(img.data, w, h, 3 * w, QImage.Format.Format_RGB888)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".screenshot-", suffix=".png", dir=path.parent)
        os.close(fd)
        try:
            if not qimg.save(tmp, "PNG"):
                raise OSError(f"screenshot: could not write {path}")
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def _on_screenshot_action(self) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Save screenshot", "viewport.png", "PNG pictures (*.png)")
        if name:
            if not name.lower().endswith(".png"):
                name += ".png"
            self.screenshot(name)

    # ------------------------------------------------------------------ teardown
    def close_plotter(self) -> None:
        """Release the render window (idempotent; the widget shows nothing afterwards)."""
        if self._closed:
            return
        self._closed = True
        self._timer.stop()
        self._items.clear()
        self.plotter.close()

    def closeEvent(self, event):  # noqa: N802 - Qt API
        self.close_plotter()
        super().closeEvent(event)
