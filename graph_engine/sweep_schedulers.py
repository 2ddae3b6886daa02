"""Where the variants of a sweep run: in this process, on a pool of worker processes, or on Dask.

:func:`drive` is the one loop every scheduler goes through. It runs variants in
this process while the rest of the sweep is too little work to pay for starting
workers (the estimate is the measured time of the variants so far), and keeps
doing so while the workers start; then it hands the rest to the workers in
batches, sized so that a batch takes about :data:`BATCH_SECONDS`. A sweep too
small for workers runs in this process from start to end, and says so.

The process pool (:class:`ProcessPool`) keeps its workers warm: they fork from
this process when it runs no other thread (:func:`fork_safe`: they start with
the graph loaded), else from a fork server that has the engine and the node
packs imported (:func:`worker_context`) and load the graph once, before their
first variant. Each runs one BLAS thread. It answers per variant, so a worker
that dies (killed, out of memory) loses only the variant it was running: the
worker is replaced, that variant runs again once, and a variant whose worker
dies twice is a failed row that says so.
"""
from __future__ import annotations

import logging
import math
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing import forkserver
from multiprocessing.connection import wait
from typing import Any, Protocol

from .sweep_worker import THREAD_VARIABLES, Job, pool_worker

__all__ = ["BATCH_SECONDS", "PAYOFF", "Backend", "ProcessPool", "SweepStats", "drive", "failed_result",
           "worker_context", "preload_modules", "exit_reason"]

log = logging.getLogger(__name__)

BATCH_SECONDS = 0.25
"""About how long one batch of variants sent to a worker runs."""

PAYOFF = 1.0
"""Workers start only when the time they would save is more than this many times their start-up (which
variants in this process overlap)."""

_OUTSTANDING = 2  # batches sent to a worker ahead, so it never waits for its parent
_SURE = 4  # warm variants timed before a decision that is close to the line
_MAX_BATCH = 64

Task = tuple[int, dict, "str | None"]  # variant number, overrides, variant folder


class Backend(Protocol):
    """Workers that run batches of variants (a process pool, a Dask cluster)."""

    label: str
    start_seconds: float  # about how long one worker takes to start and load the graph
    workers: int
    metrics: tuple[str, ...]
    deaths: list[str]  # why each worker that died did (exit code, signal)
    replaced: int  # how many of them were replaced

    def why(self) -> str: ...  # why workers are gone (the last exit reason)
    def use(self) -> str: ...  # what getting the workers takes: "starting 2 worker processes"

    def start(self) -> None: ...
    def starting(self) -> bool: ...  # some workers are still starting: this process keeps computing
    def alive(self) -> bool: ...  # some workers can take batches (now or soon)
    def busy(self) -> bool: ...  # batches are out
    def dispatch(self, pending: deque, batch_size: Callable[[], int]) -> None: ...
    def poll(self, timeout: float) -> list[tuple[int, dict]]: ...
    def close(self, *, wait: bool) -> None: ...


def failed_result(reason: str, metrics) -> dict[str, Any]:
    """The result of a variant that no worker could run."""
    return {"state": "error", "time": 0.0, "cpu": 0.0, "metrics": {m: None for m in metrics}, "error": reason,
            "warnings": [], "files": [], "worker": None}


@dataclass
class SweepStats:
    """Where the time of a sweep went: what evaluating its variants cost, and what everything else did.

    Seconds of wall-clock time unless named CPU. ``eval_cpu_here`` and
    ``eval_cpu_workers`` are the CPU seconds of the evaluations themselves (in
    this process and on the workers), so ``1 - eval_cpu / (workers x wall)``
    is the share of the workers' time that went to anything else — starting,
    loading, sending, waiting, the parent's bookkeeping, other programs.

    >>> s = SweepStats(wall=2.0, workers=2, eval_cpu_workers=3.0)
    >>> round(s.overhead_fraction, 2)
    0.25
    """

    wall: float = 0.0  # the whole sweep, checks and the graph load in this process included
    plan: float = 0.0  # checking the sweep, loading its graph in this process
    workers: int = 0  # worker processes that ran variants (0: all ran here)
    here: int = 0  # variants run in this process
    there: int = 0  # variants run on the workers
    eval_cpu_here: float = 0.0
    eval_cpu_workers: float = 0.0
    collect: float = 0.0  # this process's handling of the finished rows (the table, the progress)
    start: float = 0.0  # from starting the workers to the first one ready (variants run here meanwhile)
    worker: dict[str, float] = field(default_factory=dict)  # sums over the pool's workers: warm, wait, send, cpu

    @property
    def eval_cpu(self) -> float:
        return self.eval_cpu_here + self.eval_cpu_workers

    @property
    def overhead_fraction(self) -> float:
        """``1 - eval_cpu / (max(workers, 1) x wall)``: the share of the CPUs paid for not spent evaluating."""
        return 1.0 - self.eval_cpu / (max(self.workers, 1) * self.wall) if self.wall > 0 else 0.0

    def line(self) -> str:
        """``name=value`` pairs, one line."""
        pairs = {"wall_s": self.wall, "plan_s": self.plan, "workers": self.workers, "here": self.here,
                 "there": self.there, "eval_cpu_here_s": self.eval_cpu_here,
                 "eval_cpu_workers_s": self.eval_cpu_workers, "collect_s": self.collect, "start_s": self.start,
                 **{f"worker_{k}_s": v for k, v in sorted(self.worker.items())},
                 "overhead_fraction": self.overhead_fraction}
        return " ".join(f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}" for k, v in pairs.items())


class _Timing:
    """Seconds per variant, as measured so far (the first variant of a process is not typical: it warms up)."""

    def __init__(self):
        self.first: float | None = None
        self.recent: deque[float] = deque(maxlen=16)

    def add(self, seconds: float) -> None:
        if self.first is None:
            self.first = seconds
        else:
            self.recent.append(seconds)

    def per_variant(self) -> float | None:
        if self.recent:
            return sorted(self.recent)[len(self.recent) // 2]
        return self.first


def _pays(timing: _Timing, remaining: int, backend: Backend) -> bool | None:
    """Whether starting ``backend`` pays for the ``remaining`` variants (None: not known yet)."""
    workers = min(backend.workers, remaining)
    if workers < 2:
        return False  # one worker process is never faster than this one
    if timing.first is None:
        return None
    if not timing.recent and timing.first < backend.start_seconds:
        return None  # one more variant tells the warm time
    per = timing.per_variant() or 0.0
    saved = per * remaining * (1 - 1 / workers)
    if len(timing.recent) < _SURE and PAYOFF * backend.start_seconds / 2 < saved < 2 * PAYOFF * backend.start_seconds:
        return None  # close to the line: a few more variants tell (one timing of a few ms is noise)
    return saved > PAYOFF * backend.start_seconds


def drive(
    pending: deque,
    run_here: Callable[[int], dict],
    finished: Callable[[int, dict], None],
    *,
    backend: Backend | None = None,
    workers_only: bool = False,
    note: Callable[[str], None] = lambda text: None,
    stats: SweepStats | None = None,
) -> None:
    """Run the variant numbers in ``pending``: here with ``run_here(k)``, or on ``backend``.

    ``finished(k, result)`` is called once per variant as it finishes. With
    ``workers_only`` every variant runs on the backend; otherwise variants run
    here until the estimate says the backend pays, and while it starts. The
    caller closes the backend; ``stats`` (when given) is filled in as the sweep runs.
    """
    timing = _Timing()
    stats = stats if stats is not None else SweepStats()

    def done(k: int, res: dict, *, here: bool) -> None:
        timing.add(res["time"])
        t = time.perf_counter()
        finished(k, res)
        stats.collect += time.perf_counter() - t
        if here:
            stats.here += 1
            stats.eval_cpu_here += res.get("cpu", 0.0)
        else:
            stats.there += 1
            stats.eval_cpu_workers += res.get("cpu", 0.0)

    def here() -> None:
        k = pending.popleft()
        done(k, run_here(k), here=True)

    if backend is None:
        while pending:
            here()
        return
    total = len(pending)
    if not workers_only:
        while pending and not _pays(timing, len(pending), backend):
            here()
        if not pending:
            per = timing.per_variant() or 0.0
            stats.workers = 0
            why = ("one worker process is not faster than this one" if backend.workers < 2 else
                   f"they cost less than {backend.use()} would save (--workers-only runs them there)")
            note(f"ran in-process: {total} variants of about {_ms(per)}; {why}")
            return
    measured = total - len(pending)
    meanwhile = 0
    started = time.perf_counter()
    backend.start()
    sizes = _batches(pending, backend, timing)
    while pending or backend.busy():
        if not stats.start and not backend.starting():
            stats.start = time.perf_counter() - started
        backend.dispatch(pending, sizes)
        if pending and not backend.alive():
            if workers_only:
                reason = f"no worker could run it: {backend.label} did not start ({backend.why()})"
                while pending:
                    finished(pending.popleft(), failed_result(reason, backend.metrics))
                break
            here()
            meanwhile += 1
            continue
        if pending and not workers_only and backend.starting():
            here()
            meanwhile += 1
            results = backend.poll(0)
        else:
            results = backend.poll(0.25)
        for k, res in results:
            done(k, res, here=False)
    stats.workers = backend.workers if stats.there else 0
    deaths, replaced = backend.deaths, backend.replaced
    if deaths:
        one = len(deaths) == 1
        how = (f"and {'was' if one else 'were'} replaced" if replaced == len(deaths) else
               f"and {replaced} of them {'was' if replaced == 1 else 'were'} replaced")
        note(f"{backend.label}: {len(deaths)} died ({', '.join(sorted(set(deaths)))}) {how}; "
             f"{'its' if one else 'their'} unfinished variants ran again")
    if not backend.alive() and meanwhile:
        note(f"{backend.label} did not start ({backend.why()}): {measured + meanwhile} of {total} variants "
             "ran in this process")
    elif measured or meanwhile:
        note(f"{backend.label}: {measured + meanwhile} of {total} variants ran in this process "
             f"({measured} to measure them, {meanwhile} while the workers started)")


def _batches(pending: deque, backend: Backend, timing: _Timing) -> Callable[[], int]:
    """How many variants the next batch gets: about BATCH_SECONDS of work, fewer towards the end of the sweep."""

    def size() -> int:
        per = timing.per_variant()
        by_time = _MAX_BATCH if not per else max(1, int(BATCH_SECONDS / per))
        by_share = max(1, math.ceil(len(pending) / (2 * _OUTSTANDING * max(1, backend.workers))))
        return max(1, min(by_time, by_share, _MAX_BATCH))

    return size


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:.0f} ms" if seconds < 1 else f"{seconds:.1f} s"


# -- worker processes --------------------------------------------------------------------------------
def worker_context(preload: Sequence[str] = ()):
    """The multiprocessing context sweep workers start from: a fork server where there is one, else spawn.

    The fork server is started (once per process) with ``preload`` — the
    engine, the node packs — imported, so a worker starts by a cheap fork of a
    warm process instead of a fresh interpreter importing everything again. It is
    started from the main thread with Ctrl-C ignored, which its workers inherit
    (this process stops them), and with one BLAS thread per worker (the
    ``THREAD_VARIABLES`` the user did not set), like Dask's workers. A fork
    server that is already running is used as it is.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["__main__", "graph_engine.sweep_worker", *preload])  # only for a new server
    saved = {var: os.environ.get(var) for var in THREAD_VARIABLES}
    main = threading.current_thread() is threading.main_thread()
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        for var in THREAD_VARIABLES:
            os.environ.setdefault(var, "1")
        forkserver.ensure_running()
    finally:
        if main:
            signal.signal(signal.SIGINT, handler)
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
    return ctx


def fork_safe() -> bool:
    """Whether workers can fork from this process itself: it has ``fork`` and no thread but the main one.

    A forked worker starts in milliseconds with everything this process has
    loaded — the engine, the node packs, the sweep's graph with its cache — where
    a fork server first has to import them all in a fresh interpreter (about a
    second). With other threads running (a GUI, a Dask client) a fork could copy
    a lock some thread holds, so the fork server is used then.
    """
    return ("fork" in multiprocessing.get_all_start_methods() and threading.current_thread() is threading.main_thread()
            and threading.active_count() == 1)


def preload_modules(registry) -> list[str]:
    """The modules of the node types in ``registry`` (what a worker imports to run them)."""
    return sorted({cls.__module__ for cls in registry.types()})


# -- a pool of worker processes ---------------------------------------------------------------------
def exit_reason(exitcode: int | None) -> str:
    """``exit code 1``, ``killed by SIGKILL``, ... for a process's ``exitcode``.

    >>> exit_reason(-9), exit_reason(3)
    ('killed by SIGKILL', 'exit code 3')
    """
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class _Slot:
    """One worker process of the pool and the variants sent to it, in the order it runs them."""

    def __init__(self, ctx, job: Job):
        parent, child = ctx.Pipe()
        self.process = ctx.Process(target=pool_worker, args=(child, job), daemon=True,
                                   name="hyparflow-sweep-worker")
        self.process.start()
        child.close()
        self.conn = parent
        self.ready = False
        self.sent: deque[int] = deque()
        self.batches: deque[int] = deque()  # the size of each batch out, oldest first
        self.dead = False


class ProcessPool:
    """``workers`` spawned processes running the batches of one sweep (see the module docstring).

    ``task(k)`` gives ``(k, overrides, variant folder)``; ``pending`` is the
    driver's queue, into which the variants of a dead worker go back.
    """

    start_seconds = 0.7  # forked from a fork server that imports everything first (ready after 0.6-0.7 s measured)
    fork_start_seconds = 0.05  # forked from this process (fork_safe)

    def __init__(self, job: Job, task: Callable[[int], Task], workers: int, pending: deque,
                 preload: Sequence[str] = ()):
        if fork_safe():
            self.start_seconds = min(self.start_seconds, self.fork_start_seconds)
        self.job = job
        self.task = task
        self.workers = int(workers)
        self.pending = pending
        self.preload = list(preload)
        self.label = f"{self.workers} worker process" + ("es" if self.workers != 1 else "")
        self.ctx: Any = None
        self.slots: list[_Slot] = []
        self.attempts: dict[int, int] = {}
        self.start_failures = 0
        self.deaths: list[str] = []
        self.replaced = 0
        self._why = "no reason given"
        self.metrics = job.metrics
        self.worker_stats: dict[str, float] = {}  # summed over the workers that closed cleanly

    def why(self) -> str:
        return self._why

    def use(self) -> str:
        return f"starting {self.label}"

    def start(self) -> None:
        self.workers = max(1, min(self.workers, len(self.pending)))  # never more workers than variants
        self.label = f"{self.workers} worker process" + ("es" if self.workers != 1 else "")
        self.ctx = multiprocessing.get_context("fork") if fork_safe() else worker_context(self.preload)
        self.slots = [slot for slot in (self._spawn() for _ in range(self.workers)) if slot is not None]

    def _spawn(self) -> _Slot | None:
        try:
            return _Slot(self.ctx, self.job)
        except OSError as e:  # no more processes here: the variants run in this process
            self._why = f"cannot start a process: {e.strerror or e}"
            return None

    def _live(self) -> list[_Slot]:
        return [s for s in self.slots if not s.dead]

    def starting(self) -> bool:
        return any(not s.ready for s in self._live())

    def alive(self) -> bool:
        return bool(self._live())

    def busy(self) -> bool:
        return any(s.sent for s in self._live())

    def dispatch(self, pending: deque, batch_size: Callable[[], int]) -> None:
        for slot in self._live():
            while slot.ready and pending and len(slot.batches) < _OUTSTANDING:
                n = min(batch_size(), len(pending))
                ks = [pending.popleft() for _ in range(n)]
                try:
                    slot.conn.send([self.task(k) for k in ks])
                except OSError:  # it died: poll() finds out; the batch waits for another worker
                    pending.extendleft(reversed(ks))
                    break
                slot.sent.extend(ks)
                slot.batches.append(n)

    def poll(self, timeout: float) -> list[tuple[int, dict]]:
        live = self._live()
        if not live:
            return []
        ready = set(wait([s.conn for s in live] + [s.process.sentinel for s in live], timeout))
        out: list[tuple[int, dict]] = []
        for slot in live:
            gone = slot.process.sentinel in ready
            if slot.conn in ready or gone:
                try:
                    while slot.conn.poll():
                        self._message(slot, slot.conn.recv(), out)
                except (EOFError, OSError):
                    gone = True
            if gone:
                self._died(slot, out)
        return out

    def _message(self, slot: _Slot, msg, out: list) -> None:
        if msg[0] == "ready":
            slot.ready = True
            self.start_failures = 0
        elif msg[0] == "done":
            _, k, res = msg
            if slot.sent and slot.sent[0] == k:
                slot.sent.popleft()
            else:  # pragma: no cover - a worker answers in order
                slot.sent.remove(k)
            slot.batches[0] -= 1
            if slot.batches[0] == 0:
                slot.batches.popleft()
            out.append((k, res))

    def _died(self, slot: _Slot, out: list) -> None:
        slot.dead = True
        slot.process.join(1.0)
        reason = exit_reason(slot.process.exitcode)
        slot.conn.close()
        self.deaths.append(reason)
        self._why = reason
        unfinished = list(slot.sent)
        if not slot.ready:
            self.start_failures += 1
        elif unfinished:  # the first one was running
            k = unfinished[0]
            self.attempts[k] = self.attempts.get(k, 0) + 1
            if self.attempts[k] >= 2:
                out.append((k, failed_result(f"the worker process running this variant died twice ({reason})",
                                             self.job.metrics)))
                unfinished = unfinished[1:]
        self.pending.extendleft(reversed(unfinished))
        log.debug("sweep worker %s died (%s); %d variants go back", slot.process.pid, reason, len(unfinished))
        if self.start_failures < 3 and (self.pending or self.busy()):
            new = self._spawn()
            if new is not None:
                self.slots[self.slots.index(slot)] = new
                self.replaced += 1

    def close(self, *, wait: bool) -> None:
        for slot in self._live():
            if wait:
                try:
                    slot.conn.send(None)
                except OSError:
                    pass
            else:
                slot.process.terminate()
        deadline = time.monotonic() + (5.0 if wait else 2.0)
        if wait:
            for slot in self._live():
                self._collect_stats(slot, deadline)
        for slot in self.slots:
            slot.process.join(max(0.0, deadline - time.monotonic()))
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join(1.0)
            if not slot.dead:
                slot.conn.close()
                slot.dead = True

    def _collect_stats(self, slot: _Slot, deadline: float) -> None:
        """Read the ``("stats", ...)`` a worker answers to its last ``None``."""
        try:
            while slot.conn.poll(max(0.0, deadline - time.monotonic())):
                msg = slot.conn.recv()
                if msg[0] == "stats":
                    for k, v in msg[1].items():
                        self.worker_stats[k] = self.worker_stats.get(k, 0) + v
                    return
        except (EOFError, OSError):
            return
