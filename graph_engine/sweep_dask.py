"""Sweeps on Dask: a local cluster started for the sweep, or an existing scheduler at ``tcp://HOST:PORT``.

:class:`DaskBackend` runs batches of variants on the workers for
:func:`~graph_engine.sweep_schedulers.drive`. It imports ``distributed`` only
when the sweep is worth workers: it connects (``tcp://``) or starts its local
cluster (in a thread, while the first variants run in this process). The cluster itself, its allocator
environment and the worker plugin are in :mod:`graph_engine.sweep_dask_cluster`.
"""
from __future__ import annotations

import importlib
import importlib.util
import logging
import sys
import threading
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from .sweep_schedulers import Task, failed_result, worker_context
from .sweep_spec import SweepError
from .sweep_worker import Job, run_batch_of

__all__ = ["CONNECT_TIMEOUT", "DaskBackend", "dask_installed"]

log = logging.getLogger(__name__)

CONNECT_TIMEOUT = "20s"
"""How long to try reaching a ``tcp://`` Dask scheduler."""

_OUTSTANDING = 2  # batches per worker thread in flight

_START_SWITCH_INTERVAL = 0.0005
"""The interpreter's thread switch interval (seconds) while the cluster starts.

The variants that run in this process meanwhile hold the GIL; at Python's
default of 5 ms every step of the start-up handshake (scheduler, nannies,
workers, the plugin) waits up to that long for it, which made the start 1.5 to
several times longer under a busy main thread in measurements. A shorter
interval lets the cluster's threads in at once; the default is put back as
soon as the workers are ready."""


def dask_installed() -> bool:
    """Whether ``distributed`` can be imported (without importing it)."""
    return importlib.util.find_spec("distributed") is not None


def _cluster_module():
    return importlib.import_module("graph_engine.sweep_dask_cluster")  # imports distributed: only when used


class DaskBackend:
    """The workers of a Dask cluster, as a backend of :func:`~graph_engine.sweep_schedulers.drive`.

    ``address`` None starts a local cluster when the sweep needs it (at most a
    worker per remaining variant); a ``tcp://`` address is connected to when
    the sweep needs it (a SweepError when it cannot be reached), its worker
    threads counted then (``workers`` is the estimate until then).
    """

    def __init__(self, address: str | None, job: Job, task: Callable[[int], Task], workers: int, pending: deque,
                 preload: Sequence[str] = ()):
        self.address = address
        self.preload = list(preload)
        self.job = job
        self.metrics = job.metrics
        self.task = task
        self.pending = pending
        self.cluster: Any = None
        self.client: Any = None  # a distributed.Client once started
        self.plugin = f"hyparflow-sweep-{job.key[:16]}"
        self.futures: dict = {}  # future -> variant numbers of its batch
        self.attempts: dict[int, int] = {}
        self.deaths: list[str] = []  # Dask replaces its workers itself
        self.replaced = 0
        self.alone: set[int] = set()  # variants to run in a batch of their own (their batch failed)
        self.count = 0
        self._ready = threading.Event()
        self._finished = threading.Event()  # set when a batch finishes
        self._thread: threading.Thread | None = None
        self._error: str | None = None
        self.dd: Any = None  # the cluster module, imported when the cluster starts
        # Until it starts: ``workers`` as the estimate (a tcp:// cluster is contacted only when the sweep
        # is worth it, so that a sweep that runs here does not pay for importing distributed)
        self.workers = int(workers)
        self.start_seconds = 1.5 if address is None else 0.5
        self.label = self._label()

    def _connect(self) -> None:
        """Connect to the ``tcp://`` scheduler (SweepError when it cannot be reached); its threads are the workers."""
        self.dd = _cluster_module()
        try:
            self.client = self.dd.Client(self.address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except Exception as e:
            raise SweepError(f"cannot connect to the Dask scheduler {self.address}: {e}") from None
        self.workers = max(1, sum(self.client.nthreads().values()))

    def _label(self) -> str:
        if self.address is None:
            return f"a local Dask cluster of {self.workers} worker" + ("s" if self.workers != 1 else "")
        return f"the Dask cluster at {self.address}"

    # -- starting ----------------------------------------------------------------------------
    def start(self) -> None:
        if self.address is None:
            self.workers = max(1, min(self.workers, len(self.pending)))  # never more workers than variants
            self.label = self._label()
            worker_context([*self.preload, "distributed"])  # the cluster's workers fork from it (main thread)
        else:
            self._connect()
        self._thread = threading.Thread(target=self._start, name="hyparflow-dask-start", daemon=True)
        self._thread.start()

    def _start(self) -> None:
        interval = sys.getswitchinterval()
        sys.setswitchinterval(min(interval, _START_SWITCH_INTERVAL))
        try:
            if self.address is None:  # the workers start with the plugin: no round trip to register it after
                self.dd = _cluster_module()
                self.cluster = self.dd.local_cluster(self.workers, self.dd.WarmGraph(self.job, self.plugin))
                self.client = self.dd.Client(self.cluster, set_as_default=False)
            else:
                try:
                    self.client.register_plugin(self.dd.WarmGraph(self.job, self.plugin), name=self.plugin)
                except Exception as e:  # the tasks report what is wrong on the workers, per variant
                    log.debug("registering the sweep worker plugin failed: %s", e)
            self._ready.set()
        except Exception as e:
            log.debug("starting the Dask cluster failed", exc_info=True)
            self._error = f"{type(e).__name__}: {e}"
        finally:
            sys.setswitchinterval(interval)

    def starting(self) -> bool:
        return not self._ready.is_set() and self._error is None

    def alive(self) -> bool:
        return self._error is None

    def use(self) -> str:
        if self.address is None:
            return f"starting {self.label}"
        return f"using {self.label}" + (" (not contacted)" if self.client is None else "")

    def why(self) -> str:
        return self._error or "no reason given"

    def busy(self) -> bool:
        return bool(self.futures)

    # -- batches -----------------------------------------------------------------------------
    def dispatch(self, pending: deque, batch_size: Callable[[], int]) -> None:
        if not self._ready.is_set():
            return
        while pending and len(self.futures) < _OUTSTANDING * self.workers:
            n = 1 if pending[0] in self.alone else min(batch_size(), len(pending))
            ks = [pending.popleft()]
            while len(ks) < n and pending[0] not in self.alone:
                ks.append(pending.popleft())
            self.count += 1
            fut = self.client.submit(run_batch_of, self.job.key, [self.task(k) for k in ks], pure=False,
                                     key=f"hyparflow-sweep-{self.job.key[:12]}-{self.count}")
            fut.add_done_callback(lambda f: self._finished.set())
            self.futures[fut] = ks

    def poll(self, timeout: float) -> list[tuple[int, dict]]:
        if not self.futures:
            if self.starting():
                self._ready.wait(timeout)
            return []
        self._finished.clear()
        done = [f for f in self.futures if f.done()]
        if not done and timeout > 0:
            self._finished.wait(timeout)
            done = [f for f in self.futures if f.done()]
        out: list[tuple[int, dict]] = []
        for fut in done:
            ks = self.futures.pop(fut)
            try:
                out.extend(fut.result())
                continue
            except Exception as e:
                reason = f"worker failed: {type(e).__name__}: {e}"
            again = []
            for k in ks:
                self.attempts[k] = self.attempts.get(k, 0) + 1
                if self.attempts[k] >= 2:
                    out.append((k, failed_result(reason, self.metrics)))
                else:
                    again.append(k)
                    self.alone.add(k)
            self.pending.extendleft(reversed(again))
        return out

    def close(self, *, wait: bool) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        client, self.client = self.client, None
        cluster, self.cluster = self.cluster, None
        try:
            if client is not None:
                if self.futures:
                    client.cancel(list(self.futures))
                    self.futures.clear()
                if self.address is not None and self._ready.is_set():
                    try:
                        client.unregister_worker_plugin(self.plugin)
                    except Exception as e:  # pragma: no cover - the cluster went away
                        log.debug("unregistering the sweep worker plugin failed: %s", e)
                client.close()
        finally:
            if cluster is not None:
                self.dd.close_cluster(cluster)
