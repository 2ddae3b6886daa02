"""Evaluation off the GUI thread, coalescing requests: the latest wins.

:class:`QtEvaluation` holds one engine :class:`~graph_engine.evaluate.Evaluator`
for the document's graph and runs it with ``Evaluator.submit`` (the engine's
worker thread; the graph is read into a snapshot on the GUI thread when the
request starts, so the user may keep editing). At most one evaluation runs
and at most one waits: requests made while one runs fold into a single
follow-up that starts when the running one ends and reads the graph as it is
then. A slider drag of a hundred steps therefore evaluates a handful of times,
always ending on the last value, and every intermediate result is shown.

The engine's evaluation events (``node_state``, ``progress``) are emitted on the
worker thread; they reach the GUI thread in order, gathered: the worker appends
each to a list and posts one queued call only when the list was empty, so the
reports of nodes that end close together wake the GUI thread once (each wake-up
runs Python there, and takes the interpreter from the worker while its next node
computes). The end of the request follows them as a queued signal of its own.
:meth:`QtEvaluation.cancel` stops the running evaluation between nodes (and
inside nodes that check) and drops the waiting request.

A request may name nodes to evaluate **first** (``request(first=[...])``, what a
vertex drag does for the fit it shapes): they are evaluated alone (with what
they need), reported, and then the rest follows as a second evaluation. That
follow-up is superseded by the next such request: it is cancelled between
nodes (its unfinished nodes stay ``stale``, never failed) and the new request
runs its first nodes at once. The last request's follow-up runs to its end,
so the graph ends as one evaluation of everything would leave it.

No event loop runs inside this class: another document (:meth:`set_graph`)
gets a fresh evaluator at once while the old one's worker finishes its node
unobserved, and :meth:`shutdown` blocks (without processing events) until the
worker has stopped. Only :meth:`wait`, for scripts and tests, processes events.
Nothing the worker reports is emitted once :meth:`shutdown` has returned.

Python's cycle collector runs on whichever thread happens to allocate, and a
cycle of Qt or VTK objects collected on a worker thread is destroyed there
(PySide releases the GIL in the C++ destructor, so the GUI thread runs on
meanwhile): a crash. While a studio window is open, :func:`collect_on_gui_thread`
therefore turns automatic collection off and collects on the GUI thread instead.
"""
from __future__ import annotations

import gc
import threading
import time
import weakref
from concurrent.futures import wait as wait_futures

from PySide6.QtCore import QCoreApplication, QElapsedTimer, QEventLoop, QObject, Qt, QThread, Signal, Slot

__all__ = ["QtEvaluation", "process_events_while", "collect_on_gui_thread", "settle", "GC_INTERVAL_MS"]

#: how often the GUI thread collects reference cycles while the studio is open
GC_INTERVAL_MS = 100


class QtEvaluation(QObject):
    """Runs the engine's Evaluator for a graph without blocking the GUI thread.

    Parameters
    ----------
    graph : graph_engine.Graph
        The document's graph.

    Signals
    -------
    started()
        An evaluation began (also each coalesced follow-up).
    node_state(str, object)
        A node's NodeState, as soon as the worker knows it.
    progress(int, int, str)
        done, total, node id.
    finished(object)
        The states dict of the finished (or cancelled) evaluation; ``values``
        now answers from it.
    failed(str)
        The engine itself raised (node failures are states, not this).
    busy_changed(bool)
    """

    started = Signal()
    node_state = Signal(str, object)
    progress = Signal(int, int, str)
    finished = Signal(object)
    failed = Signal(str)
    busy_changed = Signal(bool)
    _reports_relay = Signal()
    _done_relay = Signal(int, object, float)

    def __init__(self, graph, parent=None, *, out_dir=None):
        super().__init__(parent)
        self._reports: list[tuple] = []       # the worker's node states and progress, not yet delivered
        self._reports_lock = threading.Lock()
        self._reports_relay.connect(self._on_reports, Qt.QueuedConnection)
        self._done_relay.connect(self._on_done, Qt.QueuedConnection)
        self._number = 0
        self._emit_lock = threading.Lock()  # the worker emits only under it, and never after shutdown()
        self._closed = False
        self._running: tuple[int, threading.Event, float] | None = None
        self._pending: dict | None = None
        self._follow: dict | None = None     # the rest of a request whose first nodes are running
        self._running_rest: dict | None = None  # the running evaluation is such a rest (the next first supersedes it)
        self._superseded = False
        self._future = None
        self.evaluator = None
        self.graph = None
        self._offs = []
        self.states: dict = {}
        self.last_time = 0.0
        self.last_cancelled = False
        self.evaluations = 0      # evaluations started (coalescing is visible here)
        self.requests = 0
        self.out_dir = out_dir
        _EVALUATIONS.add(self)
        self.set_graph(graph)

    # -- document ---------------------------------------------------------------------------------
    def set_graph(self, graph) -> None:
        """Evaluate another document's graph (a fresh evaluator and cache), without waiting.

        A running evaluation of the old graph is cancelled; its worker ends at its
        next check, and whatever it still reports is dropped.
        """
        from graph_engine.evaluate import Evaluator

        was_busy = self.busy
        self.cancel()
        for off in self._offs:
            off()
        self._release_evaluator()
        self._running = None    # its end, when it comes, names a request that is no longer running
        self._running_rest = self._follow = None
        self._future = None
        self.graph = graph
        self.evaluator = Evaluator(graph, out_dir=self.out_dir)
        self.states = {}
        self._offs = [
            self.evaluator.events.connect("node_state", self._relay_state),
            self.evaluator.events.connect("progress", self._relay_progress),
        ]
        if was_busy:
            self.busy_changed.emit(False)

    # worker thread -> queued signals (none once shut down: the QObject may be gone by then)
    def _relay_state(self, node_id, state) -> None:
        running = self._running
        self._report((self._on_state, running[0] if running else 0, str(node_id), state))

    def _relay_progress(self, done, total, node_id) -> None:
        running = self._running
        self._report((self._on_progress, running[0] if running else 0, int(done), int(total), str(node_id or "")))

    def _report(self, report: tuple) -> None:
        with self._emit_lock:
            if self._closed:
                return
            with self._reports_lock:
                self._reports.append(report)
                first = len(self._reports) == 1
            if first:  # the GUI thread takes every report appended until it runs
                self._reports_relay.emit()

    def _relay_done(self, number: int, future) -> None:
        t_end = time.perf_counter()
        with self._emit_lock:
            if not self._closed:
                self._done_relay.emit(number, future, t_end)

    # -- requests ---------------------------------------------------------------------------------
    def request(self, targets=None, *, run_exports: bool = False, first=None) -> None:
        """Evaluate ``targets`` (None: every node) of the graph as it is when the evaluation starts.

        ``first``: node ids evaluated before the rest, in an evaluation of their own (their
        states and values are in as soon as it ends); a running follow-up of an earlier
        request with ``first`` is cancelled to make way.
        """
        self.requests += 1
        req = {"targets": None if targets is None else list(targets), "run_exports": bool(run_exports),
               "first": None if first is None else list(first)}
        if self._running is None:
            self._start(req)
            return
        if self._pending is not None:
            req = _merge_requests(self._pending, req)
        self._pending = req
        if req["first"] is not None and self._running_rest is not None:
            self._pending = _merge_requests(self._running_rest, req)  # what the rest still had to do
            self._running_rest = None
            self._superseded = True
            self._running[1].set()  # the rest of the last step gives way; its nodes stay stale

    def _start(self, req: dict) -> None:
        if self._follow is not None:  # a request's rest still to do: the next request carries it
            req, self._follow = _merge_requests(self._follow, req), None
        self._running_rest = req if req.pop("rest", False) else None
        if req.get("first") is not None:
            first = req["first"]
            self._follow = {"targets": req["targets"], "run_exports": req["run_exports"], "first": None, "rest": True}
            req = {"targets": first, "run_exports": False, "first": None}
        was_busy = self._running is not None
        self._number += 1
        number = self._number
        cancel = threading.Event()
        self._running = (number, cancel, time.perf_counter())
        self.evaluations += 1
        self.started.emit()
        if not was_busy:
            self.busy_changed.emit(True)
        if req["run_exports"] and self.out_dir is not None:
            self.evaluator.out_dir = self.out_dir
        try:
            fut = self.evaluator.submit(req["targets"], run_exports=req["run_exports"], cancel_event=cancel)
        except Exception as exc:  # e.g. an unknown target id
            self._running = None
            self._follow = None
            self.failed.emit(f"{type(exc).__name__}: {exc}")
            self.busy_changed.emit(False)
            return
        self._future = fut
        fut.add_done_callback(lambda f, n=number: self._relay_done(n, f))

    def cancel(self) -> bool:
        """Cancel the running evaluation and drop the waiting request; returns whether one was running."""
        self._pending = None
        self._follow = None
        if self._running is not None:
            self._running[1].set()
            return True
        return False

    @property
    def busy(self) -> bool:
        return self._running is not None or self._pending is not None or self._follow is not None

    # -- results ------------------------------------------------------------------------------------
    def values(self, node_id: str) -> dict:
        """Outputs of ``node_id`` from its last successful evaluation (KeyError if none)."""
        return self.evaluator.values(node_id)

    def state(self, node_id: str):
        return self.states.get(node_id)

    def wait(self, timeout: float = 60.0) -> bool:
        """Process events until nothing runs or waits (for scripts and tests); False on timeout."""
        if not process_events_while(lambda: self.busy, timeout):
            return False
        QCoreApplication.processEvents()
        return True

    def shutdown(self, timeout: float = 10.0) -> bool:
        """Cancel, stop listening to the graph, and wait (no events processed) for the worker to stop.

        Returns False when the worker was still inside a node after ``timeout`` seconds
        (it then ends on its own; nothing it reports is shown). Either way nothing is
        emitted from the worker after this returns.
        """
        self.cancel()
        with self._emit_lock:  # an emit under way finishes first
            self._closed = True
        for off in self._offs:
            off()
        self._offs = []
        fut, self._future, self._running = self._future, None, None
        done = True
        if fut is not None:
            done = not wait_futures([fut], timeout=timeout).not_done
        self._release_evaluator()
        return done

    def _release_evaluator(self) -> None:
        # the engine's submit() keeps one worker thread per evaluator; let it end
        if self.evaluator is not None:
            self.evaluator.close(wait=False)

    # -- GUI thread ---------------------------------------------------------------------------------
    @Slot()
    def _on_reports(self) -> None:
        with self._reports_lock:
            reports, self._reports = self._reports, []
        if self._closed:
            return
        for slot, *args in reports:
            slot(*args)

    def _on_state(self, number: int, node_id: str, state) -> None:
        if self._running is not None and number in (0, self._running[0]):
            self.node_state.emit(node_id, state)

    def _on_progress(self, number: int, done: int, total: int, node_id: str) -> None:
        if self._running is not None and number in (0, self._running[0]):
            self.progress.emit(done, total, node_id)

    @Slot(int, object, float)
    def _on_done(self, number: int, future, t_end: float) -> None:
        if self._running is None or number != self._running[0]:
            return
        t0 = self._running[2]
        self._running = self._running_rest = None
        superseded, self._superseded = self._superseded, False
        self._future = None
        self.last_time = t_end - t0
        error = None
        states = None
        if future.cancelled():
            self.last_cancelled = True
        else:
            exc = future.exception()
            if exc is not None:
                error = f"{type(exc).__name__}: {exc}"
            else:
                states = future.result()
                # a rest superseded by the next step was not cancelled by the user
                self.last_cancelled = bool(getattr(self.evaluator, "last_cancelled", False)) and not superseded
        if states is not None:
            self.states = dict(states)
        if error is not None:
            self.failed.emit(error)
        else:
            self.finished.emit(self.states)
        nxt, self._pending = self._pending, None
        if nxt is None and self._follow is not None:
            nxt, self._follow = self._follow, None
        if nxt is not None:
            self._start(nxt)
        elif self._running is None:
            self.busy_changed.emit(False)


class _GuiThreadCollector:
    """Automatic cycle collection off, and the GUI thread collecting instead (while anyone holds it)."""

    def __init__(self):
        self.users = 0
        self.timer = None
        self.collections = 0     # collections made here (tests)
        self._was_enabled = True
        self._threshold = gc.get_threshold()

    def acquire(self):
        from PySide6.QtCore import QTimer

        app = QCoreApplication.instance()
        if app is None:
            raise RuntimeError("collect_on_gui_thread: no QApplication")
        if self.users == 0:
            self._was_enabled, self._threshold = gc.isenabled(), gc.get_threshold()
            self.timer = QTimer(app)  # the application's, on its thread
            self.timer.setInterval(GC_INTERVAL_MS)
            self.timer.timeout.connect(self.collect)
            self.timer.start()
            gc.disable()
        self.users += 1
        released = False

        def release() -> None:
            nonlocal released
            if not released:
                released = True
                self._release()

        return release

    def _release(self) -> None:
        self.users -= 1
        if self.users == 0:
            timer, self.timer = self.timer, None
            if timer is not None:
                timer.stop()
                timer.deleteLater()
            gc.unfreeze()  # what settle() set aside is collectable again
            self.collect()
            if self._was_enabled:
                gc.enable()

    def collect(self) -> None:
        """The youngest generation when due; the older ones when due and the process is quiet (or long overdue).

        A collection of generation 1 or 2 walks every object in it: while a document opens
        (its node items, the modules its previews import) that is 50-250 ms of a blocked
        GUI thread. So they wait for a tick with fewer allocations than the youngest
        generation's threshold since the last one (nothing is being built) and no evaluation
        running (the collection holds the interpreter: a slider's or a drag's evaluation would
        wait 5-15 ms for it), or until :data:`_OVERDUE` times their threshold has passed; the
        youngest is collected on every tick it is due, as the automatic collector would.
        """
        counts, threshold = gc.get_count(), self._threshold
        if threshold[0] <= 0:
            return
        quiet = counts[0] <= threshold[0]
        calm = quiet and not evaluating()
        generation = -1 if quiet else 0
        if counts[1] > threshold[1] and (calm or counts[1] > _OVERDUE * threshold[1]):
            generation = 1
            if counts[2] > threshold[2] and (calm or counts[2] > _OVERDUE * threshold[2]):
                generation = 2
        if generation < 0:
            return
        gc.collect(generation)
        self.collections += 1


#: a busy process still collects an older generation once this many times its threshold is due
_OVERDUE = 10

#: every QtEvaluation alive (what the collector asks whether an evaluation runs)
_EVALUATIONS: weakref.WeakSet[QtEvaluation] = weakref.WeakSet()


def evaluating() -> bool:
    """Whether a studio evaluation is running (on its worker thread) now."""
    return any(ev._running is not None for ev in list(_EVALUATIONS))


_collector = _GuiThreadCollector()


def settle() -> None:
    """The objects alive now are long-lived (a window just built): no collection walks them again (``gc.freeze``).

    The studio calls it once its main window is built; the last ``release()`` of
    :func:`collect_on_gui_thread` makes them collectable again (``gc.unfreeze``).
    """
    if _collector.users:
        gc.freeze()


def collect_on_gui_thread():
    """Collect reference cycles on the GUI thread only, until the returned ``release()`` is called.

    Python runs its cycle collector on whichever thread allocates when a threshold is
    crossed; a cycle holding Qt or VTK objects (widgets, timers, a plotter's interactor
    style) collected on an evaluation or preview worker is destroyed on that thread,
    concurrently with the GUI thread: a segmentation fault. While any holder keeps it,
    automatic collection is off and a timer on the GUI thread collects every
    :data:`GC_INTERVAL_MS` by the same thresholds; the last ``release()`` turns
    automatic collection back on (if it was on). Needs a running QApplication.
    """
    return _collector.acquire()


def process_events_while(busy, timeout: float) -> bool:
    """Process events while ``busy()`` (scripts and tests wait so; the studio itself never does); False on timeout."""
    timer = QElapsedTimer()
    timer.start()
    while busy():
        if timer.elapsed() > timeout * 1000:
            return False
        QCoreApplication.processEvents(QEventLoop.AllEvents, 20)
        if busy():
            QThread.msleep(2)
    return True


def _merge_requests(a: dict, b: dict) -> dict:
    """One request doing what both ask: the union of their targets (None: every node) and of their first nodes.

    >>> _merge_requests({"targets": ["a"], "run_exports": False, "first": None},
    ...                 {"targets": ["b", "a"], "run_exports": True, "first": ["f"]})
    {'targets': ['a', 'b'], 'run_exports': True, 'first': ['f']}
    """
    if a["targets"] is None or b["targets"] is None:
        targets = None
    else:
        targets = list(dict.fromkeys(a["targets"] + b["targets"]))
    fa, fb = a.get("first"), b.get("first")
    first = None if fa is None and fb is None else list(dict.fromkeys((fa or []) + (fb or [])))
    return {"targets": targets, "run_exports": a["run_exports"] or b["run_exports"], "first": first}
