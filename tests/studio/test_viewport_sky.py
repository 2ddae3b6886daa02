"""The off-screen 3D view's plain frames leave the background to their widget: same pixels, one pass less."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from gui.qt_viewport import BACKGROUND_BOTTOM, BACKGROUND_TOP  # noqa: E402
from nodes.geometry.lelievre import lelievre_net  # noqa: E402
from nodes.geometry.surface import bilinear_mesh  # noqa: E402
from nodes.geometry.translational import thomsen_type1  # noqa: E402
from nodes.types import Mesh  # noqa: E402

pytestmark = pytest.mark.gui


def _rgb(color):
    return np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)])


@pytest.fixture
def viewport(offscreen_viewport):
    vp = offscreen_viewport
    f = lelievre_net(thomsen_type1(0.6, (-1.2, 1.2), (-0.8, 0.8), 9, 9))
    v, t, n = bilinear_mesh(f, 3)
    vp.show_values("mesh", {"mesh": Mesh(v, t, n, grid_shape=(25, 25))})
    vp.frame_design()
    return vp


def _vtk_sky_frame(vp, *, antialias):
    """The same frame with VTK drawing the gradient itself (what every frame did before)."""
    vp._sky(drawn=True)
    vp.plotter.renderer.SetUseFXAA(antialias)
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    rw = vp.plotter.render_window
    rw.Render()
    grab = vtkWindowToImageFilter()
    grab.SetInput(rw)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.ShouldRerenderOff()
    grab.Update()
    out = grab.GetOutput()
    w, h, _ = out.GetDimensions()
    return vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, 3)[::-1].astype(int)


def test_a_plain_frame_is_transparent_and_composed_over_the_same_gradient(viewport):
    viewport._draw(antialias=False)
    raw = viewport._last_image
    corner = raw.pixelColor(2, 2)
    assert corner.alpha() == 0  # the sky is not in the rendered picture ...
    assert not viewport.plotter.renderer.GetGradientBackground()
    shown = viewport._composed().astype(int)
    # ... but in what the view shows: the gradient from top to bottom, the surface in the middle
    assert np.abs(shown[0, 2] - _rgb(BACKGROUND_TOP)).max() <= 3
    assert np.abs(shown[-1, 2] - _rgb(BACKGROUND_BOTTOM)).max() <= 3
    h, w = shown.shape[:2]
    assert np.abs(shown[h // 2, w // 2] - shown[h // 2, 2]).max() > 30
    reference = _vtk_sky_frame(viewport, antialias=False)
    assert shown.shape == reference.shape
    assert np.abs(shown - reference).max() <= 2


def test_an_antialiased_frame_draws_the_sky_itself(viewport):
    viewport._draw(antialias=True)
    assert viewport.plotter.renderer.GetGradientBackground()
    assert viewport._last_image.pixelColor(2, 2).alpha() == 255
    shown = viewport._composed().astype(int)
    assert np.abs(shown - _vtk_sky_frame(viewport, antialias=True)).max() == 0
    viewport._draw(antialias=False)  # and the next plain frame leaves it again
    assert viewport._last_image.pixelColor(2, 2).alpha() == 0


def test_the_composed_picture_differs_from_a_frame_without_its_sky(viewport):
    """Negative control: the comparison above sees a missing background."""
    viewport._draw(antialias=False)
    raw = viewport._last_image
    from PySide6.QtGui import QImage

    flat = raw.convertToFormat(QImage.Format.Format_RGB888)  # transparent -> black, no sky
    bits = np.array(flat.bits(), dtype=np.uint8, copy=True)[:flat.bytesPerLine() * flat.height()]
    flat_rgb = bits.reshape(flat.height(), -1)[:, :3 * flat.width()].reshape(flat.height(), flat.width(), 3)
    assert np.abs(flat_rgb.astype(int) - viewport._composed().astype(int)).max() > 20
