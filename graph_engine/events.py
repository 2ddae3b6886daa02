"""Synchronous, named events: the model emits, views and progress bars listen.

The engine never imports Qt. Callbacks run synchronously on the thread that
emits. A graph's events are model edits (:data:`GRAPH_EVENTS`); an evaluation's
progress is emitted by its own evaluator (``Evaluator.events``), from the
evaluation thread when :meth:`Evaluator.submit` is used, so a GUI forwards them
to its own thread (a queued signal). An exception in a callback is logged and
never reaches the emitter.

Examples
--------
>>> ev = Events()
>>> seen = []
>>> off = ev.connect("node_added", lambda node_id: seen.append(node_id))
>>> ev.emit("node_added", node_id="a")
>>> off()
>>> ev.emit("node_added", node_id="b")
>>> seen
['a']
"""
from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable

__all__ = ["Events", "GRAPH_EVENTS"]

log = logging.getLogger(__name__)

#: Event names of a :class:`~graph_engine.graph.Graph` and their payload keys.
GRAPH_EVENTS: dict[str, tuple[str, ...]] = {
    "node_added": ("node_id",),
    "node_removed": ("node_id",),
    "link_added": ("src", "dst"),
    "link_removed": ("src", "dst"),
    "param_changed": ("node_id", "name", "value"),
    "input_value_changed": ("node_id", "name"),
    "node_moved": ("node_id", "pos"),
    "flags_changed": ("node_id", "preview", "bypass"),
    "nickname_changed": ("node_id", "nickname"),
    "group_added": ("group_id",),
    "group_removed": ("group_id",),
    "group_changed": ("group_id",),
    "note_added": ("note_id",),
    "note_removed": ("note_id",),
    "note_changed": ("note_id",),
    "signature_changed": ("node_id",),
    "io_changed": (),
    "meta_changed": (),
}


class Events:
    """A small synchronous event hub.

    Parameters
    ----------
    names : iterable of str, optional
        The event names accepted by :meth:`connect` (a typo is a KeyError
        instead of a callback that never fires). Default: :data:`GRAPH_EVENTS`.
    """

    def __init__(self, names: Iterable[str] | None = None):
        self.names = frozenset(GRAPH_EVENTS if names is None else names)
        self._callbacks: dict[str, list[Callable]] = {}
        self._any: list[Callable] = []
        self._lock = threading.Lock()

    def connect(self, name: str, callback: Callable, /) -> Callable[[], None]:
        """Call ``callback(**payload)`` on every ``emit(name, ...)``; returns a disconnect function."""
        if name not in self.names:
            raise KeyError(f"unknown event {name!r}; known: {sorted(self.names)}")
        with self._lock:
            # copy-on-write: emit iterates a list that is never mutated
            self._callbacks[name] = self._callbacks.get(name, []) + [callback]

        def disconnect() -> None:
            with self._lock:
                cbs = list(self._callbacks.get(name, ()))
                if callback in cbs:
                    cbs.remove(callback)
                if cbs:
                    self._callbacks[name] = cbs
                else:
                    self._callbacks.pop(name, None)

        return disconnect

    def connect_all(self, callback: Callable) -> Callable[[], None]:
        """Call ``callback(name, payload)`` (payload: a dict) on every event (logging, recording)."""
        with self._lock:
            self._any = self._any + [callback]

        def disconnect() -> None:
            with self._lock:
                self._any = [c for c in self._any if c is not callback]

        return disconnect

    def any_listeners(self) -> bool:
        """Whether any callback is connected at all (one check before a hot loop)."""
        return bool(self._any or self._callbacks)  # a name's list is removed with its last callback

    def has_listeners(self, name: str) -> bool:
        """Whether emitting ``name`` would call anything (lets hot loops skip building payloads)."""
        return bool(self._any) or name in self._callbacks

    def emit(self, name: str, /, **payload) -> None:
        """Call the callbacks of ``name`` in connection order; their exceptions are logged."""
        cbs = self._callbacks.get(name)
        if cbs:
            for cb in cbs:
                try:
                    cb(**payload)
                except Exception:
                    log.exception("callback %r for event %r failed", cb, name)
        if self._any:
            for cb in self._any:
                try:
                    cb(name, payload)
                except Exception:
                    log.exception("callback %r for event %r failed", cb, name)
