"""The 3D view as a native child window: a pyvista plotter drawing into its own X window.

pyvistaqt's ``QtInteractor`` is a ``QOpenGLWidget``. Once a window holds one, Qt
composes the whole window through OpenGL on every repaint of any of its widgets
(a node box, the progress bar): with software OpenGL that is ~25 ms each time,
and the 3D view's frame is drawn again into Qt's framebuffer as part of it.

:class:`NativeView` is the older arrangement (pyvistaqt before 0.12): VTK's own
``QVTKRenderWindowInteractor`` on its ``QWidget`` base, a native child window
with a ``vtkXOpenGLRenderWindow`` of its own. VTK draws into that window
directly; the rest of the window stays on Qt's raster backing store, and a
repaint elsewhere neither composes through OpenGL nor redraws the 3D view. The
view is drawn when the viewport asks (:meth:`NativeView.render`, nothing on a
timer), when it is resized and when the window system exposes it.

It offers what :class:`gui.qt_viewport.QtViewport` uses of ``QtInteractor``:
pyvista's plotter API (``add_mesh``, ``remove_actor``, ``camera``,
``screenshot``, ``close`` ...), ``interactor`` (the widget that gets the mouse),
``iren`` (VTK's trackball interaction), ``_render`` (a synchronous render).
:attr:`NativeView.widget` is what goes into a layout: a plain container holding
the native window alone, so that no sibling widget is made native with it and
no ancestor either.

Native child windows with OpenGL work on X11 (``xcb``, also under Xvfb); on
Wayland, macOS and Windows the viewport keeps ``QtInteractor``
(:func:`gui.qt_viewport.view_kind`).
"""
from __future__ import annotations

import contextlib

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QPlatformSurfaceEvent
from PySide6.QtWidgets import QSizePolicy, QVBoxLayout, QWidget
from pyvista.plotting.plotter import BasePlotter
from pyvista.plotting.render_window_interactor import RenderWindowInteractor

__all__ = ["NativeView"]


def _native_widget_class():
    """VTK's ``QVTKRenderWindowInteractor`` on its ``QWidget`` base, native without native ancestors."""
    import vtkmodules.qt

    if getattr(vtkmodules.qt, "QVTKRWIBase", "QWidget") != "QWidget":
        raise RuntimeError(f"the native 3D view needs vtkmodules.qt.QVTKRWIBase = 'QWidget', "
                           f"not {vtkmodules.qt.QVTKRWIBase!r}")
    from vtkmodules.qt.QVTKRenderWindowInteractor import QVTKRenderWindowInteractor

    class _NativeInteractor(QVTKRenderWindowInteractor):
        closed = False   # set once the render window is finalised: no expose or resize reaches VTK then

        def winId(self):  # noqa: N802 - Qt API; VTK's constructor asks for the window here
            # a native window of its own, its ancestors (the dock, the main window) left alien
            self.setAttribute(Qt.WidgetAttribute.WA_DontCreateNativeAncestors)
            return super().winId()

        def paintEvent(self, ev):  # noqa: N802 - Qt API: an expose, a resize
            if not self.closed:
                super().paintEvent(ev)

        def resizeEvent(self, ev):  # noqa: N802 - Qt API
            if not self.closed:
                super().resizeEvent(ev)

        def Render(self):  # noqa: N802 - VTK API: the interactor's own requests draw now, not at a repaint
            if not self.closed:
                self._Iren.Render()

        def closeEvent(self, ev):  # noqa: N802 - Qt API
            self.finalize()
            ev.accept()

        def finalize(self):
            """Let go of the X window before Qt destroys it (a drawable gone under a GL context is an
            X error, fatal to the process)."""
            if not self.closed:
                self.closed = True
                self._Timer.stop()
                self._RenderWindow.Finalize()

    return _NativeInteractor


class _SurfaceWatch(QObject):
    """Finalises the render window when the native window's surface is about to be destroyed (the
    widget deleted without :meth:`NativeView.close`). A child of that window: alive until it is gone."""

    def __init__(self, window, finalize):
        super().__init__(window)
        self._finalize = finalize
        window.installEventFilter(self)

    def eventFilter(self, obj, event):  # noqa: N802 - Qt API
        if (event.type() == QEvent.Type.PlatformSurface and event.surfaceEventType()
                == QPlatformSurfaceEvent.SurfaceEventType.SurfaceAboutToBeDestroyed):
            self._finalize()
        return False


class NativeView(BasePlotter):
    """A pyvista plotter in a native child window of ``parent`` (X11 only).

    Parameters
    ----------
    parent : QWidget
        The widget the view is laid out in (:attr:`widget` is made its child).
    on_lost : callable, optional
        Called when the native window goes without :meth:`close` (its widget deleted): the render
        window is finalised by then, and nothing may render through it any more.
    """

    def __init__(self, parent=None, *, on_lost=None):
        from vtkmodules.vtkRenderingOpenGL2 import vtkXOpenGLRenderWindow
        from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

        self.widget = QWidget(parent)        # the container laid out by the viewport
        self.widget.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        layout = QVBoxLayout(self.widget)
        layout.setContentsMargins(0, 0, 0, 0)
        # an X window of its own, whatever VTK_DEFAULT_OPENGL_WINDOW says (EGL for off-screen plotters)
        render_window = vtkXOpenGLRenderWindow()
        iren = vtkGenericRenderWindowInteractor()
        iren.SetRenderWindow(render_window)
        self.interactor = _native_widget_class()(self.widget, rw=render_window, iren=iren)
        layout.addWidget(self.interactor)
        self._on_lost = on_lost
        self._watch = _SurfaceWatch(self.interactor.windowHandle(), self._lost)

        super().__init__()
        self.ren_win = render_window
        render_window.SetMultiSamples(0)
        for renderer in self.renderers:
            renderer.view_isometric()
            render_window.AddRenderer(renderer)
        self.iren = RenderWindowInteractor(self, interactor=iren)
        self.iren.interactor.RemoveObservers("MouseMoveEvent")  # pyvista's hover picking: not used here
        self.iren.initialize()
        self.enable_trackball_style()
        self._first_time = False   # the viewport frames its camera itself
        self._rendered = True

    def _lost(self) -> None:
        self.interactor.finalize()
        if self._on_lost is not None:
            self._on_lost()

    def _render(self) -> None:
        """Render now, on the GUI thread (the viewport's frames); nothing once closed or while hidden."""
        if not self._closed and not self.interactor.closed and self.interactor.isVisible():
            BasePlotter.render(self)

    def render(self) -> None:
        self._render()

    def _check_has_ren_win(self) -> None:
        """Make the window's context current before pyvista's check (another window's may be)."""
        if self.render_window is not None and not self.interactor.closed:
            self.render_window.MakeCurrent()
        super()._check_has_ren_win()

    def close(self) -> None:
        """Release the render window (idempotent; the widget stays, drawing nothing)."""
        if getattr(self, "_closed", True):
            return
        with contextlib.suppress(RuntimeError):  # the widget may be deleted already (its window closed)
            self.interactor.closed = True
        super().close()                  # finalises the render window (once: VTK's Finalize is idempotent)
