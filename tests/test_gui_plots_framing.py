"""The plots frame their curves once: new curves re-frame, new points of the same curves keep the view while
they stay in it and fill it (no layout of the axes per step), a zoom by the user stops the following and the
"A" button resumes it."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")
pytest.importorskip("pyqtgraph")

from gui.qt_plots import REFRAME_FILL, QtPlots  # noqa: E402

pytestmark = pytest.mark.gui


def _square(scale=1.0, dx=0.0):
    t = np.linspace(0, 2 * np.pi, 50)
    return [("top", "net", dx + scale * np.cos(t), scale * np.sin(t), "#ffffff", None)]


@pytest.fixture
def plots(qtbot):
    w = QtPlots()
    qtbot.addWidget(w)
    w.resize(420, 320)
    w.show()
    qtbot.waitExposed(w)
    return w


def _view(plots):
    return np.array(plots.plots["top"].getPlotItem().getViewBox().viewRange())


def _contains(view, x0, x1, y0, y1):
    (vx0, vx1), (vy0, vy1) = view
    return vx0 <= x0 and x1 <= vx1 and vy0 <= y0 and y1 <= vy1


def test_new_curves_are_framed_and_small_changes_keep_the_view(plots):
    plots.show_curves("a", _square())
    framed = _view(plots)
    assert _contains(framed, -1, 1, -1, 1) and min(np.diff(framed).ravel()) < 3   # framed, tightly (aspect locked)
    ranges = []
    vb = plots.plots["top"].getPlotItem().getViewBox()
    vb.sigRangeChanged.connect(lambda *a: ranges.append(1))
    plots.show_curves("a", _square(1.02))         # in place: the same view, no range change
    assert np.array_equal(_view(plots), framed) and not ranges
    assert not any(vb.autoRangeEnabled())          # pyqtgraph's per-point auto range stays off
    plots.show_curves("a", _square(1.0, dx=5.0))   # out of the view: framed again
    assert _contains(_view(plots), 4, 6, -1, 1) and ranges
    plots.show_curves("a", _square(0.1, dx=5.0))   # fills too little of the view: framed again
    view = _view(plots)
    assert max(0.2 / np.diff(view).ravel()) > REFRAME_FILL and _contains(view, 4.9, 5.1, -0.1, 0.1)


def test_a_zoom_by_the_user_is_kept_until_auto_range_is_asked_for(plots):
    plots.show_curves("a", _square())
    vb = plots.plots["top"].getPlotItem().getViewBox()
    vb.scaleBy((0.5, 0.5))                          # what the wheel does ...
    vb.sigRangeChangedManually.emit([True, True])   # ... and says
    zoomed = _view(plots)
    plots.show_curves("a", _square(1.0, dx=5.0))    # out of the user's view: the user's view is kept
    assert np.allclose(_view(plots), zoomed)
    vb.enableAutoRange()                            # the "A" button
    plots.show_curves("a", _square(1.0, dx=9.0))
    assert _contains(_view(plots), 8, 10, -1, 1) and not any(vb.autoRangeEnabled())
    plots.show_curves("b", _square(1.0, dx=-9.0))   # new curves are framed with the others
    assert _contains(_view(plots), -10, 10, -1, 1)
    plots.remove_node("a")                          # what is left is framed, the view following it
    assert _contains(_view(plots), -10, -8, -1, 1) and not _contains(_view(plots), 8, 10, -1, 1)
