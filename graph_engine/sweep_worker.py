"""The worker side of a sweep: run variants of a graph that stays loaded, warm, in this process.

A worker gets plain data — a :class:`Job` (the graph file's JSON text, the base
folder, the node packs, the metrics and the evaluation limits) and the
overrides of each variant — never pickled engine objects. Each process keeps
the graphs it loaded, with their evaluators and caches, keyed by the content of
the job, so its variants pay for imports and loading once.

:func:`pool_worker` is the main function of a process-pool worker: it loads the
graph before its first variant, then runs the batches its parent sends and
answers each variant as soon as it is done (so a worker that dies loses only the
variant it was running).
"""
from __future__ import annotations

import hashlib
import logging
import os
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import threadpoolctl

from .cache import Cache
from .evaluate import Evaluator
from .fileformat import loads
from .options import EvalOptions
from .sweep_spec import configured_registry, resolve_input, resolve_metric, scalar_value

__all__ = ["Job", "run_variant", "run_batch", "run_batch_of", "remember", "warm", "pool_worker", "THREAD_VARIABLES",
           "KERNEL_THREADS"]

log = logging.getLogger(__name__)

KERNEL_THREADS = "HYPARFLOW_THREADS"
"""The threads of the node packs' chunked passes (``nodes.geometry._threads``): one per worker, as BLAS's."""

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", KERNEL_THREADS)
"""The BLAS thread counts a pool worker sets to 1 (unless the user set them), as Dask does for its workers."""


@dataclass(frozen=True)
class Job:
    """What every variant of one sweep shares; sent once to each worker."""

    graph_json: str
    base_dir: str | None = None
    extra_nodes: tuple[str, ...] = ()
    metrics: tuple[str, ...] = ()
    exports: bool = False
    max_points: int = 20_000_000
    allow_outside_out: bool = False

    def options(self, out_dir: str | None = None) -> EvalOptions:
        """The evaluation settings of a variant writing its exports to ``out_dir``."""
        return EvalOptions(out_dir=None if out_dir is None else Path(out_dir), max_points=self.max_points,
                           allow_outside_out=self.allow_outside_out)

    @property
    def key(self) -> str:
        """The content address of the loaded graph this job needs (the text, its folder, the node packs)."""
        h = hashlib.sha256(self.graph_json.encode("utf-8", "surrogatepass"))
        h.update(b"\0" + str(self.base_dir or "").encode("utf-8", "surrogatepass"))
        h.update(b"\0" + ",".join(self.extra_nodes).encode("utf-8"))
        return h.hexdigest()


class _Loaded:
    """A graph loaded in this process, with what its variants share."""

    def __init__(self, graph, evaluator):
        self.graph = graph
        self.evaluator = evaluator
        self.pristine = {nid: dict(graph.node(nid).params) for nid in graph.node_ids()}
        self.touched: set[tuple[str, str]] = set()


_WORKER_GRAPHS: dict[str, _Loaded] = {}
_WORKER_MAX = 8
_WORKER_CACHE_BYTES = 512 * 1024**2  # per worker process
_WORKER_LOCK = threading.Lock()
LOADS = 0
"""How many graphs this process has loaded for sweeps (each worker loads a sweep's graph once)."""


def _loaded(job: Job) -> _Loaded:
    global LOADS
    key = job.key
    entry = _WORKER_GRAPHS.get(key)
    if entry is None:
        graph = loads(job.graph_json, base_dir=job.base_dir, registry=configured_registry(job.extra_nodes))
        entry = _Loaded(graph, Evaluator(graph, options=job.options(), cache=Cache(budget_bytes=_WORKER_CACHE_BYTES)))
        if len(_WORKER_GRAPHS) >= _WORKER_MAX:
            _WORKER_GRAPHS.pop(next(iter(_WORKER_GRAPHS)))
        _WORKER_GRAPHS[key] = entry
        LOADS += 1
    return entry


def warm(job: Job) -> None:
    """Import the node packs and load the job's graph now, so the first variant does not pay for it.

    A graph that cannot be loaded here is left for :func:`run_variant` to
    report, per variant, as its error.
    """
    try:
        with _WORKER_LOCK:
            _loaded(job)
    except Exception:
        log.debug("warming the sweep graph failed", exc_info=True)


def _message(graph, nid: str, state) -> str:
    text = "; ".join(state.messages) if state.messages else state.status
    try:
        type_id = graph.node(nid).type_id
    except KeyError:  # pragma: no cover
        type_id = "?"
    return f"{nid} ({type_id}): {text}"


def run_variant(
    graph_json: str | Job,
    overrides: Mapping[str, Any],
    *,
    metrics: Sequence[str] = (),
    out_dir: str | None = None,
    exports: bool = False,
    base_dir: str | None = None,
    extra_nodes: Sequence[str] = (),
    max_points: int = 20_000_000,
    allow_outside_out: bool = False,
) -> dict[str, Any]:
    """Evaluate one variant; never raises. Top-level so process pools and Dask can call it by name.

    ``graph_json`` is the graph file's text (with the keyword arguments) or a
    :class:`Job` (which then holds them). Returns ``{"state", "time",
    "metrics", "error", "warnings", "files", "worker"}`` — ``state`` is ``ok``,
    ``warning`` or ``error``; ``time`` the seconds the variant took in its
    worker (loading the graph included if it was not loaded yet); ``metrics``
    name -> scalar (None when unavailable); ``cpu`` the CPU seconds of its
    thread (a worker runs one BLAS thread); ``worker`` the process id. Only
    these plain values travel back, never the graph's values.
    """
    job = graph_json if isinstance(graph_json, Job) else Job(
        graph_json, None if base_dir is None else str(base_dir), tuple(extra_nodes), tuple(metrics), bool(exports),
        int(max_points), bool(allow_outside_out))
    t0, c0 = time.perf_counter(), time.thread_time()
    result: dict[str, Any] = {"state": "error", "time": 0.0, "cpu": 0.0, "metrics": {m: None for m in job.metrics},
                              "error": "", "warnings": [], "files": [], "worker": os.getpid()}
    try:
        with _WORKER_LOCK:
            _run_variant(result, job, overrides, out_dir)
    except Exception as e:  # a variant failing is a row, never an abort
        log.debug("variant failed", exc_info=True)
        result["state"] = "error"
        result["error"] = str(e) if isinstance(e, (ValueError, KeyError)) else f"{type(e).__name__}: {e}"
    result["time"] = time.perf_counter() - t0
    result["cpu"] = time.thread_time() - c0
    return result


_JOBS: dict[str, Job] = {}


def remember(job: Job) -> None:
    """Keep ``job`` in this process (for :func:`run_batch_of`) and load its graph now."""
    with _WORKER_LOCK:
        if job.key not in _JOBS and len(_JOBS) >= _WORKER_MAX:
            _JOBS.pop(next(iter(_JOBS)))
        _JOBS[job.key] = job
    warm(job)


def run_batch_of(key: str, batch: Sequence[tuple[int, Mapping[str, Any], str | None]]) -> list[tuple[int, dict]]:
    """:func:`run_batch` for the job :func:`remember` kept under ``key``."""
    job = _JOBS.get(key)
    if job is None:
        raise LookupError("this worker has not got the sweep's graph (its worker plugin did not run)")
    return run_batch(job, batch)


def run_batch(job: Job, batch: Sequence[tuple[int, Mapping[str, Any], str | None]]) -> list[tuple[int, dict]]:
    """Run the variants ``(number, overrides, variant folder)`` of ``batch`` one after another."""
    return [(k, run_variant(job, combo, out_dir=vdir)) for k, combo, vdir in batch]


def _run_variant(result: dict, job: Job, overrides: Mapping[str, Any], out_dir: str | None) -> None:
    entry = _loaded(job)
    graph = entry.graph
    keys = {resolve_input(graph, name): value for name, value in overrides.items()}
    for nid, param in sorted(entry.touched - set(keys)):  # undo what earlier variants set
        graph.set_value(nid, param, entry.pristine[nid].get(param))  # a port had no value (None)
    entry.touched |= set(keys)
    for (nid, param), value in keys.items():
        graph.set_value(nid, param, value)
    wanted = {m: resolve_metric(graph, m) for m in job.metrics}
    exports = job.exports
    targets = list(dict.fromkeys([nid for nid, _ in wanted.values()] + (graph.export_nodes() if exports else [])))
    ev = entry.evaluator
    ev.options = job.options(out_dir)  # the same settings as before: nothing is planned again
    needed = graph.evaluation_order(targets or None)
    states = ev.evaluate(targets or None, run_exports=exports)
    states = {nid: states[nid] for nid in needed if nid in states and (exports or not graph.node(nid).type.is_export)}
    errors = [_message(graph, nid, st) for nid, st in states.items() if st.status in ("error", "blocked")]
    errors += [f"{nid}: not evaluated (cancelled)" for nid, st in states.items() if st.status == "stale"]
    warnings = [_message(graph, nid, st) for nid, st in states.items() if st.status == "warning"]
    for name, (nid, port) in wanted.items():
        st = states.get(nid)
        if st is None or st.status not in ("ok", "warning"):
            continue
        try:
            result["metrics"][name] = scalar_value(ev.value(nid, port))
        except Exception as e:
            errors.append(f"metric {name!r} ({nid}.{port}): {e}")
    if exports and out_dir is not None and Path(out_dir).is_dir():
        result["files"] = sorted(str(p) for p in Path(out_dir).rglob("*") if p.is_file())
    result["warnings"] = warnings
    result["error"] = "; ".join(errors)
    result["state"] = "error" if errors else ("warning" if warnings else "ok")


# -- a process-pool worker ------------------------------------------------------------------------
def pool_worker(conn, job: Job) -> None:
    """Main function of a pool worker process: warm up, say ``("ready", pid)``, then run the batches received.

    Each variant is answered ``("done", number, result)`` as soon as it is
    done; at ``None`` the worker answers ``("stats", {...})`` — its seconds
    warming up, waiting for batches and sending results, its evaluation and
    total CPU — and ends. The worker ignores Ctrl-C (its parent stops it), runs one BLAS thread
    unless the user set the ``THREAD_VARIABLES`` (its siblings use the other
    CPUs), and ends at ``None`` or when its parent goes away.
    """
    t0 = time.perf_counter()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not any(os.environ.get(var) for var in THREAD_VARIABLES):  # forked: the BLAS libraries are loaded
        threadpoolctl.threadpool_limits(1)
    for var in THREAD_VARIABLES:  # in a spawned worker, before numpy is imported
        os.environ.setdefault(var, "1")
    stats = {"warm": 0.0, "wait": 0.0, "send": 0.0, "eval_cpu": 0.0, "cpu": 0.0}
    try:
        warm(job)
        stats["warm"] = time.perf_counter() - t0
        conn.send(("ready", os.getpid()))
        while True:
            t = time.perf_counter()
            batch = conn.recv()
            stats["wait"] += time.perf_counter() - t
            if batch is None:
                stats["cpu"] = time.process_time()
                conn.send(("stats", stats))
                return
            for k, combo, vdir in batch:
                res = run_variant(job, combo, out_dir=vdir)
                t = time.perf_counter()
                conn.send(("done", k, res))
                stats["send"] += time.perf_counter() - t
                stats["eval_cpu"] += res["cpu"]
    except (EOFError, BrokenPipeError, ConnectionResetError):  # the parent is gone
        return
