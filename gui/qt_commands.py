"""QUndoCommand wrappers of the engine's edit commands.

The engine's :mod:`graph_engine.commands` objects do the work (``do``/``undo``
on a :class:`~graph_engine.graph.Graph`, ``merge`` for slider drags and
multi-node moves); a :class:`QtEngineCommand` only lets a ``QUndoStack`` hold
one. :func:`push` runs the command first, so an edit the engine refuses (a
``LinkError``, a ``ParamError``) raises to the caller and never reaches the
stack.
"""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand, QUndoStack

__all__ = ["QtEngineCommand", "push"]

_ENGINE_ID = 0x4859  # every engine command shares one id; the engine decides what merges


class QtEngineCommand(QUndoCommand):
    """A ``QUndoCommand`` holding an engine command.

    Parameters
    ----------
    graph : Graph
        The graph the command edits.
    command : graph_engine.commands.Command
    done : bool
        True when ``command.do(graph)`` has already run (the first ``redo``
        that ``QUndoStack.push`` makes is then skipped).
    """

    def __init__(self, graph, command, *, done: bool = False):
        super().__init__(getattr(command, "text", type(command).__name__))
        self.graph = graph
        self.command = command
        self._skip_redo = done

    def redo(self) -> None:
        if self._skip_redo:
            self._skip_redo = False
            return
        self.command.do(self.graph)

    def undo(self) -> None:
        self.command.undo(self.graph)

    def id(self) -> int:
        return _ENGINE_ID if hasattr(self.command, "merge") else -1

    def mergeWith(self, other: QUndoCommand) -> bool:  # noqa: N802 (Qt API)
        if not isinstance(other, QtEngineCommand) or other.graph is not self.graph:
            return False
        try:
            merged = bool(self.command.merge(other.command))
        except Exception:  # a command that cannot merge says so by returning False
            return False
        if merged:
            self.setText(getattr(self.command, "text", self.text()))
        return merged


def push(stack: QUndoStack, graph, command) -> QtEngineCommand:
    """Do ``command`` on ``graph`` and put it on ``stack`` (merging with the top one if it can).

    Raises whatever the engine raises (LinkError, ParamError, KeyError, ValueError)
    before anything reaches the stack.
    """
    command.do(graph)
    wrapped = QtEngineCommand(graph, command, done=True)
    stack.push(wrapped)
    return wrapped
