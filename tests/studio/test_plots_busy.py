"""While the studio is busy, new curves wait for its end and are then shown one node per turn, the plot
painted once for all of them; a busy spell that lasts shows what there is after BUSY_DEFER_MS."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyqtgraph")



def _circle(r):
    t = np.linspace(0, 2 * np.pi, 40)
    return [("top", "net", r * np.cos(t), r * np.sin(t), "#ffffff", None)]


def test_curves_wait_for_the_end_of_a_busy_spell(plots, qtbot):
    plots.show_curves("idle", _circle(1.0))
    assert len(plots.items_for("idle")) == 1           # not busy: at once
    plots.set_busy(True)
    plots.show_curves("a", _circle(2.0))
    plots.show_curves("b", _circle(3.0))
    plots.show_curves("a", _circle(4.0))               # the latest curves of a node replace its waiting ones
    qtbot.wait(50)
    assert plots.pending and not plots.items_for("a") and not plots.items_for("b")
    plots.set_busy(False)
    qtbot.waitUntil(lambda: not plots.pending, timeout=2000)
    assert np.nanmax(plots.items_for("a")[0].getData()[0]) == pytest.approx(4.0)
    assert len(plots.items_for("b")) == 1


def test_a_long_busy_spell_shows_what_there_is(plots, qtbot):
    plots._defer_timer.setInterval(30)
    plots.set_busy(True)
    plots.show_curves("a", _circle(2.0))
    qtbot.waitUntil(lambda: len(plots.items_for("a")) == 1, timeout=2000)
    assert plots.busy


def test_removed_node_drops_its_waiting_curves(plots, qtbot):
    plots.set_busy(True)
    plots.show_curves("a", _circle(2.0))
    plots.remove_node("a")
    assert not plots.pending
    plots.set_busy(False)
    qtbot.wait(20)
    assert not plots.items_for("a")
