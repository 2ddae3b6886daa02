"""The 3D legend is one box updated in place: the same content leaves it untouched, a new node is one
more line of the same box, hiding the legend takes it out of the scene."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvista")


def _net(lift):
    u = np.linspace(0.0, 1.0, 5)
    x, y = np.meshgrid(u, u, indexing="ij")
    return np.stack([x, y, lift * x * y], axis=-1)


def test_the_legend_box_is_updated_in_place(offscreen_viewport):
    vp = offscreen_viewport
    vp.set_show_legend(True)
    vp.show_values("a", {"net": _net(0.2)})
    box = vp._legend
    assert box is not None and box.GetNumberOfEntries() == 1
    stamp = box.GetMTime()
    vp.show_values("a", {"net": _net(0.4)})                     # same content of the legend
    assert vp._legend is box and box.GetMTime() == stamp
    vp.show_values("b", {"net": _net(0.6) + 2.0})               # a new node: one more line, same box
    assert vp._legend is box and box.GetNumberOfEntries() == 2
    assert vp.plotter.renderer.GetViewProps().IsItemPresent(box)
    vp.set_show_legend(False)
    assert vp._legend is None and not vp.plotter.renderer.GetViewProps().IsItemPresent(box)


def test_the_legend_keeps_its_size_in_pixels_as_the_view_is_resized(offscreen_viewport):
    """The box (and the text VTK fits into it) is as many pixels high per line in any view; a frame after a
    resize lays it out again. A box sized as a share of the view, as before, fails the second size."""
    from gui.visuals import LEGEND_LINE_PX

    vp = offscreen_viewport
    vp.set_show_legend(True)
    vp.show_values("a", {"net": _net(0.2)})
    vp.show_values("b", {"net": _net(0.6) + 2.0})
    box = vp._legend
    wide = []
    for size in ((640, 480), (1600, 1000)):
        vp.plotter.window_size = size
        vp.image()  # a frame: the legend follows the window
        w, h = vp.plotter.render_window.GetSize()
        ratio = vp._view.devicePixelRatioF()
        px_high = box.GetPosition2Coordinate().GetValue()[1] * h
        assert px_high == pytest.approx(2 * LEGEND_LINE_PX * ratio)
        wide.append(box.GetPosition2Coordinate().GetValue()[0] * w)
    assert wide[0] == pytest.approx(wide[1]) and 20 < wide[0] < 80  # the swatch and a one-letter name
    assert vp._legend is box
