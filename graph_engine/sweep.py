"""Parameter sweeps: evaluate one graph for many values of its inputs, in-process or in parallel.

A sweep varies graph inputs (or ``node.param``) over inclusive linspaces —
the full grid, or paired element by element with ``zip`` — and records, per
variant, the varied values, the metrics (scalar graph outputs or
``node.output``), the state and the time. A failing variant is a row with its
error; it never stops the sweep.

Everything that can be wrong with a sweep is found before its first variant
runs: the graph file, the names, the metrics, the number of variants (at most
:data:`MAX_VARIANTS`), the scheduler, the workers and whether the output folder
takes files. Rows are written to ``sweep.csv.partial`` as the variants finish,
and sorted into ``sweep.csv`` at the end; a sweep stopped by Ctrl-C, SIGTERM or
a full disk keeps its finished rows, and ``resume`` runs only the missing ones.

Schedulers: ``"inprocess"`` (default, no dependency), ``"processes"`` (a local
spawn-safe process pool), ``"dask"`` (a loopback ``distributed.LocalCluster``)
or ``"tcp://host:port"`` (an existing Dask scheduler). Dask is imported only
when asked for. Workers load the graph once each and get the variants in
batches; a sweep too small to pay for starting workers runs in this process
(and says so through ``note``), and the variants that run while the workers
start run here too (see :mod:`graph_engine.sweep_schedulers`).

Examples
--------
>>> parse_vary("alpha=0:1:5")
('alpha', [0.0, 0.25, 0.5, 0.75, 1.0])
>>> variants([("a", [1, 2]), ("b", [10, 20])], zip=True)
[{'a': 1, 'b': 10}, {'a': 2, 'b': 20}]
>>> SweepOptions(scheduler="processes", workers=2).workers
2
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .atomic import FolderLocked, lock_folder, remove_stale_temps
from .fileformat import loads
from .sweep_dask import DaskBackend, dask_installed
from .sweep_schedulers import ProcessPool, SweepStats, drive, preload_modules
from .sweep_spec import (
    EXTRA_NODES_ENV,
    MAX_VARIANTS,
    SweepError,
    SweepInterrupted,
    SweepWriteError,
    Variants,
    apply_overrides,
    check_workers,
    configured_registry,
    extra_node_specs,
    json_input,
    load_extra_nodes,
    max_workers,
    parse_vary,
    resolve_input,
    resolve_metric,
    scalar_outputs,
    scalar_value,
    variants,
    workers_arg,
)
from .sweep_table import SweepTable, write_csv
from .sweep_worker import Job, run_variant

log = logging.getLogger(__name__)

__all__ = [
    "EXTRA_NODES_ENV",
    "MAX_VARIANTS",
    "SweepError",
    "SweepInterrupted",
    "SweepOptions",
    "SweepStats",
    "SweepWriteError",
    "parse_vary",
    "variants",
    "sweep",
    "run_variant",
    "write_csv",
    "extra_node_specs",
    "load_extra_nodes",
    "configured_registry",
    "resolve_input",
    "resolve_metric",
    "apply_overrides",
    "json_input",
    "scalar_value",
    "scalar_outputs",
    "max_workers",
    "check_workers",
    "workers_arg",
]

_RESERVED = ("variant", "state", "time", "error")


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs; :func:`sweep` takes these (or any of them as keywords).

    Attributes
    ----------
    zip : bool
        Pair the value lists element by element instead of the full grid.
    metrics : sequence of str
        Graph output names or ``node.output`` (default: the graph outputs of scalar type); each
        value must be a scalar, else the row records the error.
    scheduler : str
        ``"inprocess"``, ``"processes"``, ``"dask"`` or ``"tcp://host:port"``.
    workers : int, optional
        Worker processes (default: the number of CPUs; at most one per variant, and
        :func:`max_workers`).
    out_dir : path, optional
        Where ``sweep.csv`` (and with ``exports`` each ``variant-NNNN/``) is written.
    exports : bool
        Run the export nodes of each variant into ``out_dir/variant-NNNN/``.
    base_dir : path, optional
        The graph file's folder (for subgraphs; workers of a remote cluster must
        see the included files under the same path).
    extra_nodes : sequence of str, optional
        ``module:function`` node packs for every worker (default: ``HYPARFLOW_EXTRA_NODES``).
    max_points, allow_outside_out
        The evaluation limits of every variant (as for ``hyparflow run``).
    resume : bool
        Keep the rows of an unfinished run of this same sweep in ``out_dir`` and run only the others.
    workers_only : bool
        Run every variant on the workers, none in this process (not even a sweep too small to pay
        for starting them).
    progress : callable, optional
        ``progress(done, total)`` after each variant.
    note : callable, optional
        ``note(text)`` with what the sweep decided (where its variants ran, rows resumed).
    stats : callable, optional
        ``stats(SweepStats)`` once the sweep has finished: where its time went (the CPU seconds of the
        evaluations themselves, and the rest).
    """

    zip: bool = False
    metrics: Sequence[str] = ()
    scheduler: str = "inprocess"
    workers: int | None = None
    out_dir: str | os.PathLike | None = None
    exports: bool = False
    base_dir: str | os.PathLike | None = None
    extra_nodes: Sequence[str] | None = None
    max_points: int = 20_000_000
    allow_outside_out: bool = False
    resume: bool = False
    workers_only: bool = False
    progress: Callable[[int, int], None] | None = None
    note: Callable[[str], None] | None = None
    stats: Callable[[SweepStats], None] | None = None


def sweep(graph_json: str | bytes, varies, options: SweepOptions | None = None, /, **changes) -> list[dict[str, Any]]:
    """Evaluate every variant of a graph; return one row per variant (and write ``out_dir/sweep.csv``).

    Parameters
    ----------
    graph_json : str or bytes
        The graph file's text (workers receive this text, not engine objects).
    varies : sequence of ``"NAME=START:STOP:COUNT"`` or ``(name, values)``, or a mapping name -> values
        NAME is a graph input or ``node.param``.
    options : SweepOptions, optional
        How to run; keyword arguments replace single fields (``sweep(text, varies, workers=2)``).

    Returns
    -------
    list of dict
        ``{"variant": i, <varied names>..., <metrics>..., "state", "time", "error"}`` in variant order.

    Raises
    ------
    GraphFileError
        The graph file is invalid.
    SweepError
        Bad ranges, names, metrics, scheduler or workers, too many variants, an output folder
        that takes no files — before any variant runs.
    SweepInterrupted
        Ctrl-C or SIGTERM: the finished rows are in ``out_dir/sweep.csv.partial``.
    SweepWriteError
        The rows could no longer be written (a full disk); the ones written are kept.
    """
    t0 = time.perf_counter()
    opts = replace(options or SweepOptions(), **changes)
    note = opts.note or (lambda text: None)
    plan = _plan(graph_json, varies, opts)
    stats = SweepStats(plan=time.perf_counter() - t0)
    combos, total = plan.combos, len(plan.combos)
    rows: list[dict[str, Any] | None] = [None] * total
    pending: deque[int] = deque(range(total))
    backend = _backend(opts.scheduler, plan, pending)
    table = None
    done = 0

    def finished(k: int, res: dict) -> None:
        nonlocal done
        row: dict[str, Any] = {"variant": k, **combos[k]}
        row.update({m: res["metrics"].get(m) for m in plan.job.metrics})
        row.update(state=res["state"], time=round(res["time"], 6), error=res["error"])
        if table is not None:
            table.append(row)
        rows[k] = row
        done += 1
        if opts.progress is not None:
            opts.progress(done, total)

    def run_here(k: int) -> dict:
        return run_variant(plan.job, combos[k], out_dir=plan.folder(k))

    held = contextlib.ExitStack()
    try:
        if plan.out is not None:
            _hold(plan.out, held)
            table = _open_table(plan, opts.resume, note)
            if table.complete:  # resume of a finished sweep: nothing runs
                if backend is not None:
                    backend.close(wait=True)
                held.close()
                return [table.kept[k] for k in range(total)]
            for k, row in table.kept.items():
                rows[k] = row
            pending.clear()
            pending.extend(k for k in range(total) if rows[k] is None)
        done = total - len(pending)
        with _sigterm_interrupts():
            try:
                drive(pending, run_here, finished, backend=backend, workers_only=opts.workers_only, note=note,
                      stats=stats)
            except KeyboardInterrupt as e:
                raise SweepInterrupted(signal=getattr(e, "signal", signal.SIGINT), kept=done, total=total,
                                       path=None if table is None else table.partial) from None
    except BaseException:
        if backend is not None:
            backend.close(wait=False)
        if table is not None:
            table.close()
        held.close()
        raise
    try:
        if table is not None:
            table.finish(rows)  # type: ignore[arg-type]
    finally:
        if backend is not None:
            backend.close(wait=True)
        held.close()
    if opts.stats is not None:
        stats.wall = time.perf_counter() - t0
        stats.worker = dict(getattr(backend, "worker_stats", None) or {})
        opts.stats(stats)
    return rows  # type: ignore[return-value]


def _hold(out: Path, held: contextlib.ExitStack) -> None:
    """Lock the output folder for this sweep, as ``hyparflow run`` does (another run or sweep holding it is
    a SweepError naming its pid), and remove the temporary files dead runs left in it."""
    try:
        held.enter_context(lock_folder(out))
    except FolderLocked as e:
        who = f"pid {e.pid}" if e.pid else "another process"
        raise SweepError(f"the output folder {str(out)!r} is in use by another hyparflow run ({who}); "
                         "wait for it or choose another folder") from None
    except OSError as e:
        raise SweepError(f"cannot use {str(out)!r} as the output folder: {e.strerror or e}") from None
    for p in remove_stale_temps(out):
        log.info("removed %s, left by a run that died", p)


@dataclass(frozen=True)
class _Plan:
    """A checked sweep: what its workers get, its variants, its columns and where it writes."""

    job: Job
    combos: Variants
    columns: list[str]
    out: Path | None
    workers: int | None
    registry: Any

    def folder(self, k: int) -> str | None:
        """Variant ``k``'s export folder, absolute (a worker of a remote cluster has its own working folder)."""
        if not self.job.exports or self.out is None:
            return None
        return str((self.out / f"variant-{k:04d}").absolute())

    def task(self, k: int):
        return k, self.combos[k], self.folder(k)

    @property
    def key(self) -> str:
        """A digest of everything the rows depend on (what ``resume`` checks)."""
        job = self.job
        h = hashlib.sha256(job.key.encode())
        h.update(repr((job.metrics, job.exports, job.max_points, job.allow_outside_out, self.combos.zip)).encode())
        for name, values in self.combos.items:
            h.update(b"\0" + name.encode("utf-8", "surrogatepass") + b"=")
            for v in values:
                h.update(repr(v).encode("utf-8", "surrogatepass") + b",")
        return h.hexdigest()[:32]


def _plan(graph_json: str | bytes, varies, opts: SweepOptions) -> _Plan:
    """Check everything about a sweep that can be checked before it runs (SweepError, GraphFileError)."""
    specs = extra_node_specs() if opts.extra_nodes is None else list(opts.extra_nodes)
    registry = configured_registry(specs)
    base = str(Path(opts.base_dir).resolve()) if opts.base_dir is not None else None
    graph = loads(graph_json, base_dir=base, registry=registry)
    if isinstance(graph_json, (bytes, bytearray)):
        graph_json = bytes(graph_json).decode("utf-8-sig")
    combos = Variants(varies, zip=opts.zip)
    names = combos.names
    for name in names:
        json_input(graph, name)
    metrics = list(dict.fromkeys(opts.metrics)) if opts.metrics else scalar_outputs(graph)
    for m in metrics:
        resolve_metric(graph, m)
    clash = (set(names) & set(metrics)) | ((set(names) | set(metrics)) & set(_RESERVED))
    if clash:
        raise SweepError(f"column names used twice or reserved ({list(_RESERVED)}): {sorted(clash)}")
    workers = check_workers(opts.workers)
    out = Path(opts.out_dir) if opts.out_dir is not None else None
    if opts.exports and out is None:
        raise SweepError("exports need an output folder (out_dir)")
    if opts.resume and out is None:
        raise SweepError("resume needs the output folder of the sweep to finish (out_dir)")
    job = Job(graph_json, base, tuple(specs), tuple(metrics), bool(opts.exports), int(opts.max_points),
              bool(opts.allow_outside_out))
    return _Plan(job, combos, ["variant", *names, *metrics, "state", "time", "error"], out, workers, registry)


def _backend(scheduler: str, plan: _Plan, pending: deque):
    """The workers ``scheduler`` names (None for in-process); SweepError for an unknown one or a missing extra."""
    n = max(1, min(plan.workers or os.cpu_count() or 1, len(pending)))
    if scheduler == "inprocess":
        return None
    if scheduler == "processes":
        return ProcessPool(plan.job, plan.task, n, pending, preload_modules(plan.registry))
    if scheduler == "dask" or scheduler.startswith("tcp://"):
        if not dask_installed():
            raise SweepError("the dask scheduler needs the dask extra: pip install 'hyparflow[dask]'")
        return DaskBackend(None if scheduler == "dask" else scheduler, plan.job, plan.task, n, pending,
                           preload_modules(plan.registry))
    raise SweepError(f"unknown scheduler {scheduler!r}: use inprocess, processes, dask or tcp://HOST:PORT")


def _open_table(plan: _Plan, resume: bool, note) -> SweepTable:
    out = plan.out
    assert out is not None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SweepError(f"cannot use {str(out)!r} as the output folder: {e.strerror or e}") from None
    table = SweepTable(out, plan.columns, plan.key)
    if resume:
        finished = table.finished(plan.combos.__getitem__, len(plan.combos), plan.combos.names)
        if finished is not None:
            note(f"the sweep in {str(out)!r} is complete: all {len(finished)} variants were done, none ran again")
            table.kept, table.complete = finished, True
            return table
    unfinished = table.partial.is_file()
    table.start(plan.combos.__getitem__, len(plan.combos), plan.combos.names, resume=resume)
    if resume:
        note(f"resumed: {len(table.kept)} of {len(plan.combos)} variants were done" if unfinished else
             f"nothing to resume in {str(out)!r}: running every variant")
    elif unfinished:
        note(f"started afresh: the unfinished sweep in {str(table.partial)!r} was dropped (--resume continues one)")
    return table


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises :class:`SweepInterrupted` (once), so the finished rows are kept and the workers stopped.

    Only in the main thread, and only when SIGTERM has its default action.
    """
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def stop(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the clean-up runs to its end
        raise SweepInterrupted(signal=signum)

    signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
