"""A node shows its param names whole (Grasshopper does): the names' column is as wide as the longest name,
up to a bound, and the values keep room for a vector's three fields beside it."""
from __future__ import annotations

import pytest

from gui.qt_node_item import LABEL_W, MIN_VALUE_W, _metrics

pytestmark = pytest.mark.gui


@pytest.mark.parametrize("type_id, longest", [("construct.fit", "min_ruling_angle"),
                                              ("isotropic.clifford_sweep", "use_heights")])
def test_long_param_names_are_not_elided(make_window, type_id, longest):
    w = make_window()
    nid = w.scene.add_node(type_id, (0, 0))
    item = w.scene.node_items[nid]
    text_w = _metrics(8.5).horizontalAdvance(longest)
    assert item.label_w - 13 >= text_w > LABEL_W - 13  # the fixed column elided it
    assert item.width - item.label_w - 10 >= MIN_VALUE_W
    editor = next(iter(item.editors.values()))
    assert editor.graphicsProxyWidget().pos().x() == item.label_w  # the inline editors start beside the names


def test_short_names_keep_the_usual_node(make_window):
    w = make_window()
    item = w.scene.node_items[w.scene.add_node("demo.number", (0, 0))]
    assert item.label_w == LABEL_W
