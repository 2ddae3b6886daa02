"""A node's curves are updated in place, one by one: a curve it had before keeps its plot item (new points by
``setData``), only new ones are made; a change of the view's range does not feed the curves their data again."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyqtgraph")

from PySide6.QtCore import QRectF  # noqa: E402


def _curve(label, r, color="#ffffff", plot="top"):
    t = np.linspace(0, 2 * np.pi, 40)
    return (plot, label, r * np.cos(t), r * np.sin(t), color, None)


def test_each_curve_keeps_its_item(plots):
    plots.show_curves("n", [_curve("net", 1.0), _curve(None, 2.0)])
    net, second = plots.items_for("n")
    plots.show_curves("n", [_curve("net", 3.0), _curve(None, 4.0), _curve("u", 1.0, plot="curves")])
    now = plots.items_for("n")
    assert now[0] is net and now[1] is second               # reused, with their new points
    assert np.max(now[0].getData()[0]) == pytest.approx(3.0)
    assert now[2].opts["name"] == "n.u"                      # the new curve is a new item
    plots.show_curves("n", [_curve("net", 1.0, color="#ff0000")])
    (red,) = plots.items_for("n")
    assert red is not net                                   # another colour: another pen, another item
    assert red.opts["pen"].color().name() == "#ff0000"
    top = plots.plots["top"].getPlotItem()
    assert net not in top.items and second not in top.items  # the curves the node no longer has are gone
    assert [item for item in top.items if hasattr(item, "curve_label")] == [red]


def test_a_range_change_does_not_feed_the_curves_again(plots, monkeypatch):
    plots.show_curves("n", [_curve("net", 1.0)])
    (item,) = plots.items_for("n")
    fed = []
    monkeypatch.setattr(item.curve, "setData", lambda *a, **k: fed.append(a))
    plots.plots["top"].getPlotItem().getViewBox().setRange(QRectF(-5, -7, 10, 14), padding=0)
    assert fed == []
