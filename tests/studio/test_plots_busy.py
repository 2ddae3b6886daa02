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


def test_curves_still_waiting_when_the_studio_is_busy_again_wait_for_that_spell(plots, qtbot):
    """A vertex drag's next step: the curves of the last one are not painted while its fit solves."""
    plots.set_busy(True)
    plots.show_curves("a", _circle(2.0))
    plots.show_curves("b", _circle(3.0))
    plots.set_busy(False)                              # one node per turn from now ...
    plots.set_busy(True)                               # ... but the next step begins at once
    qtbot.wait(60)
    assert plots.pending and not plots.items_for("a") and not plots.items_for("b")
    plots.set_busy(False)
    qtbot.waitUntil(lambda: not plots.pending, timeout=2000)
    assert len(plots.items_for("a")) == 1 and len(plots.items_for("b")) == 1


def test_curves_shown_one_per_turn_stop_when_the_studio_is_busy_again(plots, qtbot):
    plots.set_busy(True)
    for k in range(3):
        plots.show_curves(f"n{k}", _circle(1.0 + k))
    plots.set_busy(False)
    qtbot.waitUntil(lambda: len(plots.items_for("n0")) == 1, timeout=2000)
    plots.set_busy(True)                               # (the turn that showed n0 may show n1 too)
    shown = sum(bool(plots.items_for(f"n{k}")) for k in range(3))
    qtbot.wait(60)
    assert sum(bool(plots.items_for(f"n{k}")) for k in range(3)) == shown < 3
    plots.flush()                                      # what waits for a whole document: everything, now
    assert not plots.pending and all(plots.items_for(f"n{k}") for k in range(3))


def test_a_busy_spell_again_and_again_still_shows_the_curves_after_the_defer_time(plots, qtbot):
    plots._defer_timer.setInterval(80)
    plots.set_busy(True)
    plots.show_curves("a", _circle(2.0))
    for _ in range(3):                                 # short pauses between busy spells
        plots.set_busy(False)
        plots.set_busy(True)
        qtbot.wait(10)
    qtbot.waitUntil(lambda: len(plots.items_for("a")) == 1, timeout=2000)
    assert plots.busy and not plots.pending
