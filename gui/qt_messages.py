"""The messages dock: every node's warnings and errors; clicking one selects the node."""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QHeaderView, QTreeWidget, QTreeWidgetItem

from . import theme

__all__ = ["QtMessages"]

_SHOWN = ("error", "warning", "blocked")
_ORDER = {"error": 0, "blocked": 1, "waiting": 2, "warning": 3}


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
        #: the state a node shows, ``fn(node_id, state) -> str`` ("waiting" for an unconnected required input)
        self.status_of = lambda node_id, state: state.status
        #: how a node is named in the list (its nickname where it has one)
        self.label_of = lambda node_id: node_id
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

    def refresh(self) -> None:
        """Show the rows again (a node was renamed)."""
        self._rebuild()

    def rows(self) -> list[tuple[str, str, str]]:
        """(node id, state, message) of every row, in display order."""
        return [(self.topLevelItem(i).text(0), self.topLevelItem(i).text(1), self.topLevelItem(i).text(2))
                for i in range(self.topLevelItemCount())]

    def counts(self) -> dict[str, int]:
        out = {"error": 0, "warning": 0, "blocked": 0, "waiting": 0}
        for node_id, s in self._states.items():
            status = self.status_of(node_id, s)
            out[status] = out.get(status, 0) + 1
        return out

    def _rebuild(self) -> None:
        """Show the rows of the states as they are now: nothing changes for the same rows (every evaluation
        of a slider or a drag reports its nodes again), a message's new text is changed in its row, and
        only other rows (another node, another state, another count) build the list again."""
        shown = {n: self.status_of(n, st) for n, st in self._states.items()}
        rows = []
        for node_id, st in sorted(self._states.items(), key=lambda kv: (_ORDER.get(shown[kv[0]], 9), kv[0])):
            status = shown[node_id]
            for m in st.messages or [status]:
                rows.append((node_id, self.label_of(node_id), status, m))
        items = [self.topLevelItem(i) for i in range(self.topLevelItemCount())]
        if len(items) == len(rows) and all(item.data(0, Qt.UserRole) == node_id and item.text(0) == label
                                           and item.text(1) == status
                                           for item, (node_id, label, status, _m) in zip(items, rows)):
            for item, (_n, _l, _s, m) in zip(items, rows):
                if item.text(2) != m:
                    item.setText(2, m)
                    item.setToolTip(2, m)
            return
        self.clear()
        for node_id, label, status, m in rows:
            item = QTreeWidgetItem([label, status, m])
            item.setData(0, Qt.UserRole, node_id)
            item.setForeground(1, QColor(theme.STATE_COLORS.get(status, theme.TEXT)))
            item.setToolTip(2, m)
            self.addTopLevelItem(item)

    def _on_click(self, item, _col=0) -> None:
        node_id = item.data(0, Qt.UserRole)
        if node_id:
            self.node_activated.emit(node_id)
