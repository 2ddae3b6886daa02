"""The studio's cycle collection on the GUI thread: older generations wait for a quiet tick, or until long overdue."""
import gc

import pytest

pytest.importorskip("PySide6")

from gui import qt_evaluation as qe  # noqa: E402


def test_older_generations_wait_for_a_quiet_tick_or_until_long_overdue(monkeypatch):
    c = qe._GuiThreadCollector()
    c._threshold = (700, 10, 10)
    calls = []
    counts = [(0, 0, 0)]
    monkeypatch.setattr(gc, "collect", lambda generation=2: calls.append(generation))
    monkeypatch.setattr(gc, "get_count", lambda: counts[0])
    monkeypatch.setattr(qe, "evaluating", lambda: False)
    counts[0] = (100, 11, 11)            # quiet, nothing young due: the due older ones are collected
    c.collect()
    assert calls == [2]
    counts[0] = (800, 11, 0)             # busy: only the youngest, generation 1 waits
    c.collect()
    assert calls == [2, 0]
    counts[0] = (800, 101, 11)           # busy but generation 1 long overdue; generation 2 waits
    c.collect()
    assert calls == [2, 0, 1]
    counts[0] = (800, 101, 101)          # both long overdue
    c.collect()
    assert calls == [2, 0, 1, 2]
    counts[0] = (100, 5, 0)              # quiet and nothing due: no collection at all
    c.collect()
    assert calls == [2, 0, 1, 2]
    assert c.collections == 4


def test_settle_freezes_only_while_the_studio_collects(monkeypatch):
    frozen = []
    monkeypatch.setattr(gc, "freeze", lambda: frozen.append(True))
    monkeypatch.setattr(qe._collector, "users", 0)
    qe.settle()
    assert frozen == []                  # no studio window: the process's collection is left alone
    monkeypatch.setattr(qe._collector, "users", 1)
    qe.settle()
    assert frozen == [True]


def test_older_generations_wait_while_an_evaluation_runs(monkeypatch):
    """A collection of an older generation holds the interpreter for milliseconds: not while the evaluation
    worker computes what the user waits for (a slider's frame, a drag's fit), unless long overdue."""
    c = qe._GuiThreadCollector()
    c._threshold = (700, 10, 10)
    calls = []
    counts = [(100, 11, 11)]                 # quiet, the older generations due
    running = [True]
    monkeypatch.setattr(gc, "collect", lambda generation=2: calls.append(generation))
    monkeypatch.setattr(gc, "get_count", lambda: counts[0])
    monkeypatch.setattr(qe, "evaluating", lambda: running[0])
    c.collect()
    assert calls == []                       # an evaluation runs: they wait
    counts[0] = (800, 101, 11)               # the youngest due, generation 1 long overdue
    c.collect()
    assert calls == [1]
    counts[0] = (100, 11, 11)
    running[0] = False                       # it ended: the next quiet tick collects them
    c.collect()
    assert calls == [1, 2]


def test_evaluating_follows_the_studio_evaluations(qtbot):
    from graph_engine import Graph
    from graph_engine.registry import default_registry

    g = Graph(default_registry())
    g.add_node("net.thomsen", "t", params={"u_count": 60, "v_count": 60})
    g.add_node("surface.bilinear", "m", params={"samples": 4})
    g.link("t.net", "m.net")
    ev = qe.QtEvaluation(g)
    try:
        assert not qe.evaluating()
        ev.request()
        assert qe.evaluating()
        assert ev.wait(60)
        assert not qe.evaluating()
    finally:
        ev.shutdown()
