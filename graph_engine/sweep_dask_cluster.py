"""The Dask side of a sweep: the local cluster it starts, the worker plugin that warms each worker.

Imported only when a sweep starts Dask workers (it imports ``distributed``).
Every worker gets the sweep's graph once, through :class:`WarmGraph`, which
loads it when the worker joins — workers that join later, or replace a dead
one, too — so the tasks carry only the overrides of their batch of variants.

The local cluster has a worker per variant at most, one thread each, no
statistical profiler (there is no dashboard to show it), and the allocator
left as glibc tunes it: Dask's default worker environment sets
``MALLOC_TRIM_THRESHOLD_=65536`` (``distributed.nanny.pre-spawn-environ``),
which makes every large numpy allocation a fresh ``mmap`` and the
allocation-heavy geometry kernels about 2.7 times slower. A value the user set
(in the environment, or another value in the Dask configuration) is kept. On a
cluster of your own, start the workers with ``MALLOC_TRIM_THRESHOLD_`` unset
(``distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: null`` in the
Dask configuration); :func:`cluster_config` is the whole configuration the
README gives for such a cluster (the allocator, the worker preload
:mod:`graph_engine.sweep_preload`, the quiet event loops of :data:`_QUIET`).
The plugin runs the kernel's chunked passes on one thread in every worker
process whose environment does not say otherwise
(``HYPARFLOW_THREADS=1`` while the plugin is registered): the workers are the
sweep's parallelism, as on the local cluster and the process pool. Left to the
CPUs, each worker would start a thread per CPU for each chunked pass: two
workers of one thread each on two CPUs would run four.
"""
from __future__ import annotations

import logging
import multiprocessing
import os

import dask
from distributed import Client, LocalCluster, WorkerPlugin

from .sweep_worker import KERNEL_THREADS as _THREADS
from .sweep_worker import Job, remember

__all__ = ["Client", "WarmGraph", "cluster_config", "local_cluster", "close_cluster"]

_PRE_SPAWN = "distributed.nanny.pre-spawn-environ"
_DASK_TRIM = "65536"  # distributed's shipped default for MALLOC_TRIM_THRESHOLD_

_QUIET = {
    "distributed.worker.profile.enabled": False,  # no dashboard: no 10 ms stack sampling
    # Fewer wake-ups of the event loops: each takes the GIL from a thread evaluating a variant (on a
    # worker, and in this process while the workers start), and the private cluster has nobody to show
    # the figures they gather to.
    "distributed.admin.tick.interval": "1s",  # event loop health checks, 20 ms by default
    "distributed.admin.system-monitor.interval": "5s",  # CPU/memory sampling, 500 ms by default
    "distributed.worker.memory.monitor-interval": "1s",  # the nannies' memory check, 100 ms by default
    # The batches are alike and as many as the workers take: moving a queued one costs a round trip
    "distributed.scheduler.work-stealing": False,
}


PRELOAD = "graph_engine.sweep_preload"
"""The module the workers of a cluster of one's own import as they start (``distributed.worker.preload``)."""


def cluster_config() -> dict:
    """The Dask configuration the README gives for the machines of a cluster of one's own, as nested mappings.

    The workers keep glibc's malloc tuning (Dask's ``MALLOC_TRIM_THRESHOLD_``
    left out), import the engine and the node packs as they start
    (:data:`PRELOAD`: not in the first sweep they take part in) and run with
    the local cluster's quiet settings (:data:`_QUIET`: no statistical
    profiler, event loops that wake up seldom, no work stealing). Measured on
    2 CPUs, each run on a fresh cluster of 2 workers, a sweep of 128 variants
    of 45 ms took 4.19 s with the preload and the allocator setting, 3.90 s
    with the quiet settings too; with the quiet settings, 4.08 s without the
    preload and 3.91 s with it (the best of four or five runs each).

    >>> cfg = cluster_config()["distributed"]
    >>> cfg["nanny"]["pre-spawn-environ"], cfg["worker"]["preload"]
    ({'MALLOC_TRIM_THRESHOLD_': None}, ['graph_engine.sweep_preload'])
    """
    out: dict = {}
    flat = {f"{_PRE_SPAWN}.MALLOC_TRIM_THRESHOLD_": None, "distributed.worker.preload": [PRELOAD], **_QUIET}
    for key, value in flat.items():
        *path, last = key.split(".")
        node = out
        for part in path:
            node = node.setdefault(part, {})
        node[last] = value
    return out


_HOLDERS: set[str] = set()
"""The plugins (by key) in this worker process that set ``HYPARFLOW_THREADS`` there, while they are registered."""


class WarmGraph(WorkerPlugin):
    """Load a sweep's graph on each worker as it joins: imports and loading once per worker, not per task.

    While it is registered the kernel's chunked passes run on one thread in
    the worker process, unless ``HYPARFLOW_THREADS`` was set there otherwise
    (then it is left as it is).
    """

    idempotent = True

    def __init__(self, job: Job, name: str = ""):
        self.job = job
        self.key = job.key
        self.name = name or f"hyparflow-sweep-{job.key[:16]}"  # the worker's name for it

    def setup(self, worker) -> None:
        if _THREADS not in os.environ or _HOLDERS:
            if _THREADS not in os.environ:
                os.environ[_THREADS] = "1"
            _HOLDERS.add(self.key)
        remember(self.job)

    def teardown(self, worker) -> None:
        if self.key in _HOLDERS:
            _HOLDERS.discard(self.key)
            if not _HOLDERS:
                os.environ.pop(_THREADS, None)


def local_cluster(workers: int, plugin: WarmGraph | None = None) -> LocalCluster:
    """A loopback ``LocalCluster`` of ``workers`` single-threaded processes with glibc's own malloc tuning.

    Each worker process starts with ``plugin`` set up (the sweep's graph
    loaded) before it joins the scheduler, replacements of dead workers too.
    Dask's Nanny also copies its pre-spawn variables into this process's
    environment; they are put back as they were.
    """
    env = dask.config.get(_PRE_SPAWN, default={}) or {}
    changes: dict = dict(_QUIET)
    if "forkserver" in multiprocessing.get_all_start_methods():  # see sweep_schedulers.worker_context
        changes["distributed.worker.multiprocessing-method"] = "forkserver"
    if str(env.get("MALLOC_TRIM_THRESHOLD_")) == _DASK_TRIM and "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        changes[f"{_PRE_SPAWN}.MALLOC_TRIM_THRESHOLD_"] = None  # None: not set in the workers at all
    if _THREADS not in os.environ and _THREADS not in env:  # one thread per worker, its chunked passes too
        changes[f"{_PRE_SPAWN}.{_THREADS}"] = "1"
    saved = {k: os.environ.get(k) for k in (*env, _THREADS)}
    try:
        with dask.config.set(changes):
            return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                host="127.0.0.1", silence_logs=logging.CRITICAL,  # variant errors are rows
                                # its HTTP server (health, metrics) on a free loopback port, not 8787,
                                # which another cluster may hold (a warning on the terminal)
                                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                **({} if plugin is None else {"plugins": {plugin}}))
    finally:
        _restore(saved)


def _restore(saved: dict[str, str | None]) -> None:
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def close_cluster(cluster: LocalCluster) -> None:
    """Close ``cluster``; the environment variables its Nanny set here are put back."""
    saved = {k: os.environ.get(k) for k in (dask.config.get(_PRE_SPAWN, default={}) or {})}
    try:
        cluster.close()
    finally:
        _restore(saved)
