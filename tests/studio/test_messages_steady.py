"""The messages dock follows the states without building its list again for the same rows (every
evaluation of a slider or a drag reports its nodes again): a message's new text changes its row."""
from __future__ import annotations

import pytest

from graph_engine.evaluate import NodeState
from gui.qt_messages import QtMessages

pytestmark = pytest.mark.gui


def test_the_same_rows_are_kept_and_a_new_message_text_changes_its_row(qtbot):
    m = QtMessages()
    qtbot.addWidget(m)
    m.set_states({"fit": NodeState("warning", ["following the drag: 3 iterations"]), "a": NodeState("ok")})
    row = m.topLevelItem(0)
    assert m.rows() == [("fit", "warning", "following the drag: 3 iterations")]
    m.set_state("fit", NodeState("warning", ["following the drag: 3 iterations"]))
    assert m.topLevelItem(0) is row                                   # the same row: nothing built again
    m.set_state("fit", NodeState("warning", ["following the drag: 5 iterations"]))
    assert m.topLevelItem(0) is row and m.rows() == [("fit", "warning", "following the drag: 5 iterations")]
    assert row.toolTip(2) == "following the drag: 5 iterations"
    m.set_state("b", NodeState("error", ["param 'x': -1 is below 0"]))   # another row: in its order
    assert m.rows() == [("b", "error", "param 'x': -1 is below 0"),
                        ("fit", "warning", "following the drag: 5 iterations")]
    m.set_state("fit", NodeState("error", ["param 'pins': a pin off the net"]))   # another state: rebuilt
    assert [r[:2] for r in m.rows()] == [("b", "error"), ("fit", "error")]
    m.set_state("b", NodeState("ok"))
    assert m.rows() == [("fit", "error", "param 'pins': a pin off the net")]
    assert m.counts()["error"] == 1
