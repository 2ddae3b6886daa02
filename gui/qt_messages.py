"""The messages dock: every node's warnings and errors; clicking one selects the node."""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QHeaderView, QTreeWidget, QTreeWidgetItem

from . import theme

__all__ = ["QtMessages"]

_SHOWN = ("error", "warning", "blocked")
_ORDER = {"error": 0, "blocked": 1, "warning": 2}


class QtMessages(QTreeWidget):
    """One row per message of a node in state error, blocked or warning.

    Signals
    -------
    node_activated(str)
        A row was clicked: the id of its node.
    """

    node_activated = Signal(str)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setColumnCount(3)
        self.setHeaderLabels(["node", "state", "message"])
        self.setRootIsDecorated(False)
        self.setUniformRowHeights(True)
        self.setAlternatingRowColors(True)
        self.header().setStretchLastSection(True)
        self.header().setSectionResizeMode(0, QHeaderView.ResizeToContents)
        self.header().setSectionResizeMode(1, QHeaderView.ResizeToContents)
        self.setWordWrap(False)
        self._states: dict[str, object] = {}
        self.itemClicked.connect(self._on_click)
        self.itemActivated.connect(self._on_click)

    def set_state(self, node_id: str, state) -> None:
        """Show (or clear) the messages of ``node_id`` for its new state."""
        if state is None or state.status not in _SHOWN:
            if self._states.pop(node_id, None) is None:
                return
        else:
            self._states[node_id] = state
        self._rebuild()

    def set_states(self, states: dict) -> None:
        self._states = {n: s for n, s in states.items() if s is not None and s.status in _SHOWN}
        self._rebuild()

    def remove_node(self, node_id: str) -> None:
        if self._states.pop(node_id, None) is not None:
            self._rebuild()

    def clear_all(self) -> None:
        self._states = {}
        self._rebuild()

    def rows(self) -> list[tuple[str, str, str]]:
        """(node id, state, message) of every row, in display order."""
        return [(self.topLevelItem(i).text(0), self.topLevelItem(i).text(1), self.topLevelItem(i).text(2))
                for i in range(self.topLevelItemCount())]

    def counts(self) -> dict[str, int]:
        out = {"error": 0, "warning": 0, "blocked": 0}
        for s in self._states.values():
            out[s.status] = out.get(s.status, 0) + 1
        return out

    def _rebuild(self) -> None:
        self.clear()
        for node_id, st in sorted(self._states.items(), key=lambda kv: (_ORDER.get(kv[1].status, 9), kv[0])):
            messages = st.messages or [st.status]
            for m in messages:
                item = QTreeWidgetItem([node_id, st.status, m])
                item.setData(0, Qt.UserRole, node_id)
                item.setForeground(1, QColor(theme.STATE_COLORS.get(st.status, theme.TEXT)))
                item.setToolTip(2, m)
                self.addTopLevelItem(item)

    def _on_click(self, item, _col=0) -> None:
        node_id = item.data(0, Qt.UserRole)
        if node_id:
            self.node_activated.emit(node_id)
