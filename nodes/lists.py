"""List nodes: pick from and measure the lists that ``math.series``, ``math.range`` and ``net.corners`` give out."""
from __future__ import annotations

from graph_engine.node import In, Node, NodeError, Out, Param
from graph_engine.types import ANY, INT, LIST
from nodes.base import short

__all__ = ["Item", "Length"]


def _as_list(port: str, values) -> list:
    if hasattr(values, "tolist"):
        values = values.tolist()
    if not isinstance(values, (list, tuple)):
        raise NodeError(f"input {port!r}: expected a list, got {short(values)}")
    return list(values)


class Item(Node):
    """The element at ``index`` of a list (negative indices count from the end, as in Python).

    Examples
    --------
    >>> Item().compute(None, values=[0.5, 1.0, 1.5], index=-1)
    {'value': 1.5}
    """

    type_id = "list.item"
    inputs = (In("values", LIST, doc="the list"),)
    params = (Param("index", "int", 0, doc="position in the list (0 = first, -1 = last)"),)
    outputs = (Out("value", ANY, doc="the element"),)

    def compute(self, ctx, *, values, index):
        items = _as_list("values", values)
        if not -len(items) <= index < len(items):
            raise NodeError(f"param 'index': {index} is outside the list of {len(items)} element(s)")
        return {"value": items[index]}


class Length(Node):
    """The number of elements of a list.

    Examples
    --------
    >>> Length().compute(None, values=[1, 2, 3])
    {'value': 3}
    """

    type_id = "list.length"
    inputs = (In("values", LIST, doc="the list"),)
    outputs = (Out("value", INT, doc="its length"),)

    def compute(self, ctx, *, values):
        return {"value": len(_as_list("values", values))}
