"""Parameter sweeps: evaluate one graph for many values of its inputs, in-process or in parallel.

A sweep varies graph inputs (or ``node.param``) over inclusive linspaces —
the full grid, or paired element by element with ``zip=True`` — and records,
per variant, the varied values, the metrics (scalar graph outputs or
``node.output``), the state and the time. A failing variant is a row with its
error; it never stops the sweep.

Workers get plain data — the graph file's JSON text, the overrides, the base
folder and the list of extra node packs — never pickled engine objects. Each
worker process keeps the graphs it loaded (with their evaluators and caches)
keyed by a hash of that data, so the variants it runs reuse them.

Schedulers: ``"inprocess"`` (default, no dependency), ``"processes"`` (a local
spawn-safe process pool), ``"dask"`` (a loopback ``distributed.LocalCluster``)
or ``"tcp://host:port"`` (an existing Dask scheduler). Dask is imported only
when asked for.

Examples
--------
>>> parse_vary("alpha=0:1:5")
('alpha', [0.0, 0.25, 0.5, 0.75, 1.0])
>>> parse_vary("n=2:8:4")
('n', [2, 4, 6, 8])
>>> variants([("a", [1, 2]), ("b", [10, 20])])
[{'a': 1, 'b': 10}, {'a': 1, 'b': 20}, {'a': 2, 'b': 10}, {'a': 2, 'b': 20}]
>>> variants([("a", [1, 2]), ("b", [10, 20])], zip=True)
[{'a': 1, 'b': 10}, {'a': 2, 'b': 20}]
"""
from __future__ import annotations

import builtins
import csv
import hashlib
import importlib
import io
import itertools
import logging
import math
import numbers
import os
import re
import tempfile
import threading
import time
import weakref
from decimal import Decimal, localcontext
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

__all__ = [
    "EXTRA_NODES_ENV",
    "SweepError",
    "parse_vary",
    "variants",
    "sweep",
    "run_variant",
    "write_csv",
    "extra_node_specs",
    "load_extra_nodes",
    "configured_registry",
    "resolve_input",
    "apply_overrides",
    "scalar_value",
    "scalar_outputs",
]

log = logging.getLogger(__name__)

EXTRA_NODES_ENV = "HYPARFLOW_EXTRA_NODES"
"""Environment variable: ``module:function[,module:function...]`` registering more node types."""

_SPEC = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*\Z")
_REF = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)\Z")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?\Z")


class SweepError(ValueError):
    """A sweep cannot start: a bad --vary, an unknown name or metric, or an unknown scheduler."""


# -- node packs ---------------------------------------------------------------------------
def extra_node_specs(value: str | None = None) -> list[str]:
    """The ``module:function`` entries of ``HYPARFLOW_EXTRA_NODES`` (or of ``value``).

    >>> extra_node_specs("a.b:register, c:reg")
    ['a.b:register', 'c:reg']
    """
    if value is None:
        value = os.environ.get(EXTRA_NODES_ENV, "")
    specs = [s.strip() for s in value.split(",") if s.strip()]
    for s in specs:
        if not _SPEC.match(s):
            raise SweepError(f"{EXTRA_NODES_ENV}: {s!r} is not 'module:function'")
    return specs


_loaded_specs: "weakref.WeakKeyDictionary[Any, set[str]]" = weakref.WeakKeyDictionary()
_spec_lock = threading.Lock()


def load_extra_nodes(registry, specs: Iterable[str]) -> None:
    """Call each ``module:function`` in ``specs`` with ``registry`` (once per registry and spec).

    These name code the user installed (the environment variable); a graph
    file never causes an import.
    """
    for spec in specs:
        with _spec_lock:
            done = _loaded_specs.setdefault(registry, set())
            if spec in done:
                continue
            mod_name, fn_name = spec.split(":", 1)
            try:
                fn = getattr(importlib.import_module(mod_name), fn_name)
                fn(registry)
            except Exception as e:
                raise SweepError(f"{EXTRA_NODES_ENV}: cannot load {spec!r}: {type(e).__name__}: {e}") from None
            done.add(spec)


_CONFIGURED: dict[tuple[str, ...], Any] = {}


def configured_registry(specs: Iterable[str] | None = None):
    """The node types of this installation plus the extra node packs ``specs``.

    Without extras this is :func:`default_registry` (the entry points). With
    extras (default: from ``HYPARFLOW_EXTRA_NODES``) it is a separate registry
    — entry points and the extras, made once per process and list — so the
    process-wide registry is never changed behind the back of other users.
    """
    from .registry import Registry, default_registry

    specs = tuple(extra_node_specs() if specs is None else specs)
    if not specs:
        return default_registry()
    with _spec_lock:
        reg = _CONFIGURED.get(specs)
    if reg is None:
        reg = Registry()
        reg.load_entry_points()
        load_extra_nodes(reg, specs)
        with _spec_lock:
            reg = _CONFIGURED.setdefault(specs, reg)
    return reg


# -- names and values ---------------------------------------------------------------------
def resolve_input(graph, name: str) -> tuple[str, str]:
    """``(node_id, param)`` for a graph input name or a ``node.param``; SweepError otherwise.

    A linked param is refused too: its link overrides any value set, so every
    variant would compute the same thing.
    """
    nid, param = _resolve_input(graph, name)
    lk = graph.link_to(f"{nid}.{param}")
    if lk is not None:
        what = f"{name!r} ({nid}.{param})" if name != f"{nid}.{param}" else repr(name)
        raise SweepError(
            f"{what} is linked from {lk.src}, and the link overrides a value set here "
            f"(set a param of {lk.src_node!r} instead, or unlink it)"
        )
    return nid, param


def _resolve_input(graph, name: str) -> tuple[str, str]:
    target = graph.inputs.get(name)
    if target is not None:
        nid, param = target.split(".", 1)
        return nid, param
    m = _REF.match(name)
    if m and m.group(1) in graph:
        nid, param = m.groups()
        if param in {p.name for p in graph.params_of(nid)}:
            return nid, param
        raise SweepError(
            f"{name!r}: node {nid!r} has no param {param!r} (params: {[p.name for p in graph.params_of(nid)]})"
        )
    if m:
        raise SweepError(f"{name!r}: there is no node {m.group(1)!r}")
    raise SweepError(f"{name!r} is neither a graph input (inputs: {sorted(graph.inputs)}) nor 'node.param'")


def apply_overrides(graph, overrides: Mapping[str, Any]) -> dict[tuple[str, str], Any]:
    """Set each ``name -> value`` (graph input or ``node.param``) through ``Graph.set_param``.

    Returns ``{(node_id, param): stored value}``; a bad name is a SweepError,
    a bad value the param's ParamError (naming the param and the value).
    """
    from .node import ParamError

    done = {}
    for name, value in overrides.items():
        nid, param = resolve_input(graph, name)
        try:
            done[(nid, param)] = graph.set_param(nid, param, value)
        except ParamError as e:
            raise ParamError(f"node {nid!r} ({graph.node(nid).type.type_id}): {e}") from None
    return done


def resolve_metric(graph, name: str) -> tuple[str, str]:
    """``(node_id, output)`` for a graph output name or ``node.output``."""
    source = graph.outputs.get(name)
    if source is not None:
        nid, port = source.split(".", 1)
        return nid, port
    m = _REF.match(name)
    if m and m.group(1) in graph:
        nid, port = m.groups()
        if port in graph.output_ports(nid):
            return nid, port
        outs = list(graph.output_ports(nid))
        raise SweepError(f"metric {name!r}: node {nid!r} has no output {port!r} (outputs: {outs})")
    if m:
        raise SweepError(f"metric {name!r}: there is no node {m.group(1)!r}")
    raise SweepError(f"metric {name!r} is neither a graph output (outputs: {sorted(graph.outputs)}) nor 'node.output'")


def scalar_outputs(graph) -> list[str]:
    """Names of the graph outputs whose port type is a scalar (number, bool or text): the default metrics."""
    from .types import BOOL, FLOAT, STRING, compatible

    names = []
    for name, source in graph.outputs.items():
        nid, port = source.split(".", 1)
        t = graph.output_ports(nid).get(port)
        if t is not None and t.name != "any" and any(compatible(t, s) for s in (FLOAT, BOOL, STRING)):
            names.append(name)
    return names


def scalar_value(value: Any) -> bool | int | float | str:
    """``value`` as a plain scalar (numpy scalars and 0-d arrays included); TypeError otherwise.

    >>> import numpy as np
    >>> scalar_value(np.float64(1.5)), scalar_value(np.array(3)), scalar_value("x")
    (1.5, 3, 'x')
    """
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    shape = getattr(value, "shape", None)
    if shape == () and hasattr(value, "item"):
        return scalar_value(value.item())
    desc = type(value).__name__ + (f" of shape {tuple(shape)}" if shape is not None else "")
    raise TypeError(f"not a scalar ({desc})")


# -- the variants -------------------------------------------------------------------------
def _number(text: str, what: str) -> Decimal:
    text = text.strip()
    if not _NUMBER.match(text):
        raise SweepError(f"--vary {what}: {text!r} is not a number")
    return Decimal(text)


def parse_vary(text: str) -> tuple[str, list]:
    """``"NAME=START:STOP:COUNT"`` -> ``(NAME, values)``: COUNT values from START to STOP inclusive.

    The values are the decimal linspace rounded once to floats (``0.3:0.9:4``
    gives 0.7, not 0.7000000000000001). Integer START and STOP with whole steps
    give integers (for ``int`` params).

    >>> parse_vary("t=0.3:0.9:4")
    ('t', [0.3, 0.5, 0.7, 0.9])
    """
    name, sep, rng = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise SweepError(f"--vary {text!r}: expected NAME=START:STOP:COUNT")
    parts = rng.split(":")
    if len(parts) != 3:
        raise SweepError(f"--vary {text!r}: expected NAME=START:STOP:COUNT")
    start, stop, count = (_number(p, name) for p in parts)
    if count != count.to_integral_value() or count < 1 or "." in parts[2] or "e" in parts[2].lower():
        raise SweepError(f"--vary {name}: COUNT must be a whole number >= 1, got {parts[2].strip()!r}")
    count = int(count)
    if count > 1_000_000:
        raise SweepError(f"--vary {name}: COUNT {count} is more than 1,000,000 variants")
    whole = all(re.match(r"^[+-]?\d+$", p.strip()) for p in parts[:2])
    if count == 1:
        return name, [int(start) if whole else float(start)]
    with localcontext() as ctx:
        ctx.prec = 40
        values = [start + (stop - start) * i / (count - 1) for i in range(count)]
    if whole and all(v == v.to_integral_value() for v in values):
        return name, [int(v) for v in values]
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise SweepError(f"--vary {name}: the range does not fit floats")
    return name, out


def _as_varies(varies) -> list[tuple[str, list]]:
    if isinstance(varies, Mapping):
        items = list(varies.items())
    else:
        items = []
        for v in varies:
            items.append(parse_vary(v) if isinstance(v, str) else (v[0], v[1]))
    out = []
    seen = set()
    for name, values in items:
        if name in seen:
            raise SweepError(f"--vary {name}: given twice")
        seen.add(name)
        values = list(values)
        if not values:
            raise SweepError(f"--vary {name}: no values")
        out.append((str(name), values))
    return out


def variants(varies, *, zip: bool = False) -> list[dict[str, Any]]:
    """The overrides of every variant: the grid (first name slowest), or pairs with ``zip``."""
    items = _as_varies(varies)
    if not items:
        return [{}]
    names = [n for n, _ in items]
    if zip:
        counts = {n: len(v) for n, v in items}
        if len(set(counts.values())) > 1:
            raise SweepError(f"--zip needs the same COUNT for every --vary, got {counts}")
        combos = list(builtins.zip(*[v for _, v in items]))
    else:
        combos = list(itertools.product(*[v for _, v in items]))
    return [dict(builtins.zip(names, c)) for c in combos]


# -- the worker side ------------------------------------------------------------------------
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


def _worker_key(graph_json: str, base_dir, extra_nodes: Sequence[str]) -> str:
    h = hashlib.sha256(graph_json.encode("utf-8", "surrogatepass"))
    h.update(b"\0" + str(base_dir or "").encode("utf-8", "surrogatepass"))
    h.update(b"\0" + ",".join(extra_nodes).encode("utf-8"))
    return h.hexdigest()


def _loaded(graph_json: str, base_dir, extra_nodes: Sequence[str]) -> _Loaded:
    from .cache import Cache
    from .evaluate import Evaluator
    from .fileformat import loads

    key = _worker_key(graph_json, base_dir, extra_nodes)
    entry = _WORKER_GRAPHS.get(key)
    if entry is None:
        registry = configured_registry(extra_nodes)
        graph = loads(graph_json, base_dir=base_dir, registry=registry)
        entry = _Loaded(graph, Evaluator(graph, cache=Cache(budget_bytes=_WORKER_CACHE_BYTES)))
        if len(_WORKER_GRAPHS) >= _WORKER_MAX:
            _WORKER_GRAPHS.pop(next(iter(_WORKER_GRAPHS)))
        _WORKER_GRAPHS[key] = entry
    return entry


def _message(graph, nid: str, state) -> str:
    text = "; ".join(state.messages) if state.messages else state.status
    try:
        type_id = graph.node(nid).type_id
    except KeyError:  # pragma: no cover
        type_id = "?"
    return f"{nid} ({type_id}): {text}"


def run_variant(
    graph_json: str,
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

    Returns ``{"state", "time", "metrics", "error", "warnings", "files"}`` —
    ``state`` is ``ok``, ``warning`` or ``error``; ``time`` the seconds the
    variant took in its worker (a worker's first variant includes loading the
    graph); ``metrics`` name -> scalar (None when unavailable).
    """
    t0 = time.perf_counter()
    result: dict[str, Any] = {"state": "error", "time": 0.0, "metrics": {m: None for m in metrics},
                              "error": "", "warnings": [], "files": []}
    try:
        with _WORKER_LOCK:
            _run_variant(result, graph_json, overrides, metrics, out_dir, exports, base_dir, tuple(extra_nodes),
                         max_points, allow_outside_out)
    except Exception as e:  # a variant failing is a row, never an abort
        log.debug("variant failed", exc_info=True)
        result["state"] = "error"
        result["error"] = str(e) if isinstance(e, (ValueError, KeyError)) else f"{type(e).__name__}: {e}"
    result["time"] = time.perf_counter() - t0
    return result


def _run_variant(result, graph_json, overrides, metrics, out_dir, exports, base_dir, extra_nodes, max_points,
                 allow_outside_out) -> None:
    entry = _loaded(graph_json, base_dir, extra_nodes)
    graph = entry.graph
    keys = {resolve_input(graph, name): value for name, value in overrides.items()}
    for nid, param in sorted(entry.touched - set(keys)):  # undo what earlier variants set
        graph.set_param(nid, param, entry.pristine[nid][param])
    entry.touched |= set(keys)
    for (nid, param), value in keys.items():
        graph.set_param(nid, param, value)
    wanted = {m: resolve_metric(graph, m) for m in metrics}
    targets = list(dict.fromkeys([nid for nid, _ in wanted.values()] + (graph.export_nodes() if exports else [])))
    ev = entry.evaluator
    if ev.max_points != int(max_points):
        ev.max_points = int(max_points)
    ev.allow_outside_out = bool(allow_outside_out)
    ev.out_dir = out_dir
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


# -- the driver -------------------------------------------------------------------------------
_RESERVED = ("variant", "state", "time", "error")
CONNECT_TIMEOUT = "20s"
"""How long to try reaching a ``tcp://`` Dask scheduler."""


def sweep(
    graph_json: str | bytes,
    varies,
    *,
    zip: bool = False,
    metrics: Sequence[str] = (),
    scheduler: str = "inprocess",
    workers: int | None = None,
    out_dir=None,
    exports: bool = False,
    base_dir=None,
    extra_nodes: Sequence[str] | None = None,
    max_points: int = 20_000_000,
    allow_outside_out: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate every variant of a graph; return one row per variant (and write ``out_dir/sweep.csv``).

    Parameters
    ----------
    graph_json : str or bytes
        The graph file's text (workers receive this text, not engine objects).
    varies : sequence of ``"NAME=START:STOP:COUNT"`` or ``(name, values)``, or a mapping name -> values
        NAME is a graph input or ``node.param``.
    zip : bool
        Pair the value lists element by element instead of the full grid.
    metrics : sequence of str
        Graph output names or ``node.output`` (default: the graph outputs of scalar type); each
        value must be a scalar, else the row records the error.
    scheduler : str
        ``"inprocess"``, ``"processes"``, ``"dask"`` or ``"tcp://host:port"``.
    workers : int, optional
        Processes (default: the number of CPUs).
    out_dir : path, optional
        Where ``sweep.csv`` (and with ``exports`` each ``variant-NNNN/``) is written.
    exports : bool
        Run the export nodes of each variant into ``out_dir/variant-NNNN/``.
    base_dir : path, optional
        The graph file's folder (for subgraphs; workers of a remote cluster must
        see the included files under the same path).
    extra_nodes : sequence of str, optional
        ``module:function`` node packs for every worker (default: ``HYPARFLOW_EXTRA_NODES``).
    progress : callable, optional
        ``progress(done, total)`` after each variant.

    Returns
    -------
    list of dict
        ``{"variant": i, <varied names>..., <metrics>..., "state", "time", "error"}`` in variant order.

    Raises
    ------
    GraphFileError
        The graph file is invalid.
    SweepError
        Bad ranges, names, metrics or scheduler — before anything runs.
    """
    from .fileformat import loads

    specs = extra_node_specs() if extra_nodes is None else list(extra_nodes)
    registry = configured_registry(specs)
    base = str(Path(base_dir).resolve()) if base_dir is not None else None
    graph = loads(graph_json, base_dir=base, registry=registry)  # GraphFileError before anything runs
    if isinstance(graph_json, (bytes, bytearray)):
        graph_json = bytes(graph_json).decode("utf-8-sig")
    items = _as_varies(varies)
    names = [n for n, _ in items]
    for name in names:
        resolve_input(graph, name)
    metrics = list(dict.fromkeys(metrics)) if metrics else scalar_outputs(graph)
    for m in metrics:
        resolve_metric(graph, m)
    clash = (set(names) & set(metrics)) | ((set(names) | set(metrics)) & set(_RESERVED))
    if clash:
        raise SweepError(f"column names used twice or reserved ({list(_RESERVED)}): {sorted(clash)}")
    if exports and out_dir is None:
        raise SweepError("exports need an output folder (out_dir)")
    if out_dir is not None:  # before any variant runs, not after all of them
        try:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SweepError(f"cannot use {str(out_dir)!r} as the output folder: {e.strerror or e}") from None
    combos = variants(items, zip=zip)
    out = Path(out_dir) if out_dir is not None else None
    tasks = [  # absolute: a worker of a remote cluster has its own working folder
        (i, combo, str((out / f"variant-{i:04d}").absolute()) if exports else None)
        for i, combo in enumerate(combos)
    ]
    kwargs = dict(metrics=tuple(metrics), exports=exports, base_dir=base, extra_nodes=tuple(specs),
                  max_points=int(max_points), allow_outside_out=allow_outside_out)
    results = _schedule(scheduler, workers, graph_json, tasks, kwargs, progress)
    rows = []
    for (i, combo, _), res in builtins.zip(tasks, results):
        row: dict[str, Any] = {"variant": i, **combo}
        row.update({m: res["metrics"].get(m) for m in metrics})
        row.update(state=res["state"], time=round(res["time"], 6), error=res["error"])
        rows.append(row)
    if out is not None:
        write_csv(rows, out / "sweep.csv", ["variant", *names, *metrics, "state", "time", "error"])
    return rows


def _schedule(scheduler: str, workers, graph_json, tasks, kwargs, progress) -> list[dict]:
    total = len(tasks)
    results: list[dict | None] = [None] * total
    done = 0

    def finished(k: int, res: dict) -> None:
        nonlocal done
        results[k] = res
        done += 1
        if progress is not None:
            progress(done, total)

    if scheduler == "inprocess":
        for k, (_, combo, vdir) in enumerate(tasks):
            finished(k, run_variant(graph_json, combo, out_dir=vdir, **kwargs))
    elif scheduler == "processes":
        _run_pool(workers, graph_json, tasks, kwargs, finished)
    elif scheduler == "dask" or scheduler.startswith("tcp://"):
        _run_dask(scheduler, workers, graph_json, tasks, kwargs, finished)
    else:
        raise SweepError(f"unknown scheduler {scheduler!r}: use inprocess, processes, dask or tcp://HOST:PORT")
    return results  # type: ignore[return-value]


def _failed(e: BaseException, metrics) -> dict:
    return {"state": "error", "time": 0.0, "metrics": {m: None for m in metrics},
            "error": f"worker failed: {type(e).__name__}: {e}", "warnings": [], "files": []}


def _run_pool(workers, graph_json, tasks, kwargs, finished) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = max(1, int(workers or os.cpu_count() or 1))
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(n, len(tasks)) or 1, mp_context=ctx) as pool:
        try:
            futs = {pool.submit(run_variant, graph_json, combo, out_dir=vdir, **kwargs): k
                    for k, (_, combo, vdir) in enumerate(tasks)}
            for fut in as_completed(futs):
                try:
                    res = fut.result()
                except Exception as e:  # the worker process died
                    res = _failed(e, kwargs["metrics"])
                finished(futs[fut], res)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(scheduler, workers, graph_json, tasks, kwargs, finished) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("the dask scheduler needs the dask extra: pip install 'hyparflow[dask]'") from None
    import contextlib

    with contextlib.ExitStack() as stack:
        if scheduler == "dask":
            n = max(1, int(workers or os.cpu_count() or 1))
            cluster = stack.enter_context(LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                host="127.0.0.1", silence_logs=logging.CRITICAL,  # variant errors are rows; no log noise
            ))
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT))
            except Exception as e:
                raise SweepError(f"cannot connect to the Dask scheduler {scheduler}: {e}") from None
        token = hashlib.sha1(graph_json.encode("utf-8", "surrogatepass")).hexdigest()[:12]
        futs = {}
        for k, (_, combo, vdir) in enumerate(tasks):
            fut = client.submit(run_variant, graph_json, combo, out_dir=vdir, key=f"hyparflow-variant-{token}-{k}",
                                pure=False, **kwargs)
            futs[fut.key] = (k, fut)
        for fut in as_completed([f for _, f in futs.values()]):
            k = futs[fut.key][0]
            try:
                res = fut.result()
            except Exception as e:
                res = _failed(e, kwargs["metrics"])
            finished(k, res)


def write_csv(rows: Sequence[Mapping[str, Any]], path, columns: Sequence[str]) -> Path:
    """Write ``rows`` as CSV (``columns`` in order; None as empty) atomically: temp file + ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow(["" if row.get(c) is None else _cell(row.get(c)) for c in columns])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(buf.getvalue())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with __import__("contextlib").suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)
