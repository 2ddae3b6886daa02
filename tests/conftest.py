"""Test-wide defaults: no display here, so Qt runs offscreen and VTK renders through EGL.

The helper modules beside the tests (``bounded``, ``node_helpers``, ``reference_certificates``, ...)
are imported by their own names from this folder, never as ``tests.x``: an installed package named
``tests`` (ryvencore, of the ``bench`` extra, ships one) would take that name first.
"""
import os
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
os.environ.setdefault("HYPARFLOW_NO_AUTOSAVE_PROMPT", "1")

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:  # pytest's default import mode puts it there; other modes do not
    sys.path.insert(0, _HERE)
