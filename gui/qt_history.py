"""The History dock: the undo stack's commands, the current one selected; a click undoes or redoes to it.

Qt's ``QUndoView`` resets its model and relayouts its list synchronously on every
change of the stack: for a slider step that is 0.5-1 ms of the edit's handlers,
before the evaluation starts (and so before the frame). :class:`HistoryView`
shows the same list, but follows the stack once its changes pause
(:data:`REFRESH_DELAY_MS` after the last one): a burst of edits (a slider
dragged, a value typed) is shown once, after its frames.
"""
from __future__ import annotations

from PySide6.QtCore import QAbstractListModel, Qt, QTimer
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import QAbstractItemView, QListView

__all__ = ["HistoryView", "REFRESH_DELAY_MS"]

REFRESH_DELAY_MS = 150


class _HistoryModel(QAbstractListModel):
    """Row 0 is the document as opened (the empty label), row i the stack's command i - 1."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.stack: QUndoStack | None = None
        self.empty_label = "<empty>"
        self._texts: list[str] = []

    def sync(self) -> None:
        texts = [] if self.stack is None else [self.stack.text(i) for i in range(self.stack.count())]
        if texts == self._texts:
            return
        if len(texts) == len(self._texts):  # a merged step renames the top command, at most
            changed = [i for i, (a, b) in enumerate(zip(texts, self._texts)) if a != b]
            self._texts = texts
            self.dataChanged.emit(self.index(changed[0] + 1), self.index(changed[-1] + 1))
            return
        self.beginResetModel()
        self._texts = texts
        self.endResetModel()

    def rowCount(self, parent=None) -> int:  # noqa: N802 - Qt API
        return 0 if parent is not None and parent.isValid() else len(self._texts) + 1

    def data(self, index, role=Qt.DisplayRole):
        if role == Qt.DisplayRole and index.isValid():
            return self.empty_label if index.row() == 0 else self._texts[index.row() - 1]
        return None


class HistoryView(QListView):
    """The commands of ``stack`` (see the module's docstring); ``stack()`` and ``setEmptyLabel`` as
    ``QUndoView``'s."""

    def __init__(self, stack: QUndoStack, parent=None):
        super().__init__(parent)
        self._stack = stack
        self._model = _HistoryModel(self)
        self._model.stack = stack
        self.setModel(self._model)
        self.setSelectionMode(QAbstractItemView.SingleSelection)
        self.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(REFRESH_DELAY_MS)
        self._timer.timeout.connect(self.refresh)
        stack.indexChanged.connect(self._changed)
        stack.cleanChanged.connect(self._changed)
        self.clicked.connect(self._on_clicked)
        self.refresh()

    def stack(self) -> QUndoStack:
        return self._stack

    def setEmptyLabel(self, label: str) -> None:  # noqa: N802 - QUndoView's API
        self._model.empty_label = label
        self._model.dataChanged.emit(self._model.index(0), self._model.index(0))

    @property
    def pending(self) -> bool:
        """A change of the stack not shown yet."""
        return self._timer.isActive()

    def _changed(self, *_) -> None:
        self._timer.start()   # restarted: shown once the edits pause

    def refresh(self) -> None:
        """Show the stack now."""
        self._timer.stop()
        self._model.sync()
        current = self._model.index(self._stack.index())
        if self.currentIndex() != current:
            self.setCurrentIndex(current)

    def _on_clicked(self, index) -> None:
        if index.isValid() and index.row() != self._stack.index():
            self._stack.setIndex(index.row())
        self.refresh()
