"""Previews built off the GUI thread, within a size budget, the latest request per node winning.

A preview is display data: the viewport's :class:`~gui.visuals.Visual` datasets
and the plots' curves of one node's outputs, decimated to the budget where
the values are larger: the 3D view's budget (vertices, :data:`gui.visuals.SCENE_BUDGET`)
is shared by the nodes that show a preview. Building them — tessellating a field over a 2000 x 2000 net, gathering
polylines, making VTK datasets — takes long enough to stall the event loop, so
:class:`QtPreviews` does it on one worker thread (numpy and VTK release the
GIL while they work); the GUI thread only copies the result into the
viewport's buffers (or adds an actor) and renders once.

At most one build runs; requests wait in a queue with one slot per node, so a
slider drag's previews fold into the latest. A result that is no longer the
node's latest request is dropped.
"""
from __future__ import annotations

import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from PySide6.QtCore import QObject, Qt, Signal, Slot

from .visuals import SCENE_BUDGET, preview_visuals

__all__ = ["QtPreviews", "Preview"]

log = logging.getLogger(__name__)


@dataclass
class Preview:
    """What one node shows: ``visuals`` (None: not built, the viewport is hidden), ``curves``
    (None: not built), ``problems`` (outputs that cannot be drawn)."""

    visuals: list | None = None
    curves: list | None = None
    problems: list = field(default_factory=list)
    token: object = None


@dataclass
class _Job:
    serial: int
    node_id: str
    values: dict
    token: object
    visuals: bool
    curves: bool
    shown: dict
    budget: int


class QtPreviews(QObject):
    """Builds node previews on a worker thread.

    Signals
    -------
    ready(str, object)
        A node's :class:`Preview` (on the GUI thread).
    idle()
        Nothing is being built or waits to be.
    """

    ready = Signal(str, object)
    idle = Signal()
    _done = Signal(int, str, object)

    #: the least budget of one node, however many share the scene's (a 45 x 45 grid)
    MIN_NODE_BUDGET = 2_000

    def __init__(self, parent=None, *, budget: int = SCENE_BUDGET):
        super().__init__(parent)
        self.budget = int(budget)
        self._pending: dict[str, _Job] = {}
        self._running: _Job | None = None
        self._latest: dict[str, int] = {}
        self._serial = 0
        self._executor: ThreadPoolExecutor | None = None
        self._closed = False
        self._emit_lock = threading.Lock()  # the worker emits only under it, and never after shutdown()
        self.built = 0        # previews built (tests: work done, or not done while docks are hidden)
        self._done.connect(self._on_done, Qt.QueuedConnection)

    def node_budget(self, share: int = 1) -> int:
        """The vertices one of ``share`` previewed nodes may draw (each of its visuals), shared equally."""
        return max(self.MIN_NODE_BUDGET, self.budget // max(1, int(share)))

    def request(self, node_id: str, values: dict, token=None, *, visuals: bool = True, curves: bool = True,
                shown: dict | None = None, share: int = 1, budget: int | None = None) -> None:
        """Build the preview of ``node_id``'s ``values`` (replacing a request for it that has not started).

        ``shown``: the points of each visual the viewport already shows for the node
        (a visual it can update in place gets no dataset built); ``share``: how many
        previewed nodes share the scene's budget equally, unless ``budget`` says what this one may draw.
        """
        if self._closed or not (visuals or curves):
            return
        self._serial += 1
        self._latest[node_id] = self._serial
        self._pending.pop(node_id, None)  # re-queued at the end: the newest request for a node goes last
        self._pending[node_id] = _Job(self._serial, node_id, dict(values), token, bool(visuals), bool(curves),
                                      dict(shown or {}),
                                      self.node_budget(share) if budget is None else max(64, int(budget)))
        self._kick()

    def discard(self, node_id: str) -> None:
        """Forget ``node_id``: a waiting request is dropped, a running one's result ignored."""
        self._pending.pop(node_id, None)
        self._latest.pop(node_id, None)

    def clear(self) -> None:
        """Forget every node (a new document)."""
        self._pending.clear()
        self._latest.clear()

    def pending(self, node_id: str) -> bool:
        """Whether a request for ``node_id`` waits or is being built (its result still to come)."""
        return node_id in self._latest and (node_id in self._pending or (
            self._running is not None and self._running.node_id == node_id))

    @property
    def busy(self) -> bool:
        return self._running is not None or bool(self._pending)

    def _kick(self) -> None:
        if self._running is not None or not self._pending or self._closed:
            return
        node_id = next(iter(self._pending))
        job = self._pending.pop(node_id)
        self._running = job
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hyparflow-preview")
        self._executor.submit(self._build, job)

    def _build(self, job: _Job) -> None:  # worker thread
        preview = Preview(token=job.token)
        try:
            if job.visuals:
                preview.visuals, preview.problems = preview_visuals(job.values, job.budget)
                for vis in preview.visuals:  # a visual the viewport cannot update in place gets its dataset here
                    if vis.points is not None and job.shown.get(vis.name) != len(vis.points):
                        _ = vis.dataset
            if job.curves:
                from .qt_plots import node_curves

                preview.curves = node_curves(job.values)
        except Exception as exc:  # a value no builder expected: reported on the node, never raised
            log.warning("preview of %r failed", job.node_id, exc_info=True)
            preview = Preview(token=job.token, problems=[f"preview failed: {type(exc).__name__}: {exc}"],
                              visuals=[] if job.visuals else None, curves=[] if job.curves else None)
        with self._emit_lock:  # once shut down this QObject may be gone: the result is dropped here
            if not self._closed:
                self._done.emit(job.serial, job.node_id, preview)

    @Slot(int, str, object)
    def _on_done(self, serial: int, node_id: str, preview) -> None:
        self._running = None
        self.built += 1
        if not self._closed and self._latest.get(node_id) == serial:
            del self._latest[node_id]
            self.ready.emit(node_id, preview)
        self._kick()
        if not self.busy:
            self.idle.emit()

    def wait(self, timeout: float = 30.0) -> bool:
        """Process events until nothing is built or waits (scripts and tests); False on timeout."""
        from .qt_evaluation import process_events_while

        return process_events_while(lambda: self.busy, timeout)

    def shutdown(self) -> None:
        """Stop: drop what waits and let the worker end after its current build (not waited for;
        nothing is emitted from it after this returns)."""
        with self._emit_lock:
            self._closed = True
        self.clear()
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None

