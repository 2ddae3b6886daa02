"""Defaults for every test, doctests of the packages included: no display here, so Qt runs
offscreen and VTK renders through EGL."""
import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
os.environ.setdefault("HYPARFLOW_NO_AUTOSAVE_PROMPT", "1")

collect_ignore_glob = ["*/__main__.py"]
