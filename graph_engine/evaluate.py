"""Pull-based, cached, incremental evaluation of a :class:`~graph_engine.graph.Graph`.

Evaluating targets computes only what they depend on. Every result is stored
in a :class:`~graph_engine.cache.Cache` under a *content key*::

    key = hash((type_id, type version, signature token, wiring),
               hash(json of the validated params, sorted), bypass,
               keys of the linked inputs)

so changing a param recomputes exactly its downstream cone, and setting it
back (undo) finds every old result in the cache. Keys are 64-bit ``hash``
values of tuples of ints and strings — cheap, and with the odds of a clash
among ``n`` stored results about ``n**2 / 2**65``; they are meaningful within
one process only.

Incremental work
----------------
The evaluator reads the graph through *snapshots* taken on the calling
thread: an immutable plan per topology version (order, wiring, per-node
contexts) and per-node param entries, copied only for the nodes the graph's
change log names. A node is *valid* when its result reflects the current
snapshot; a change invalidates the node and its downstream cone (stopping at
nodes already invalid), and an evaluation visits only invalid nodes among the
targets' ancestors — re-evaluating after changing the last node of a chain is
O(1) Python work (plus two C-level copies, of the param-entry list and of the
returned states dict, about 10 ns per node). Nodes whose key did not change (a
param set back) reuse their last result without a cache look-up.

Values flow by reference: a compute must not modify its inputs in place (the
same object is the cached result of the node upstream). The evaluator keeps
the latest outputs of every node (``value``/``values``) besides the cache, so
the memory budget bounds the *history*, not the current results.

States
------
``ok``, ``warning`` (``ctx.warn``), ``error`` (an exception in compute, a
linked value a param refuses, an unconnected required input), ``blocked`` (an
upstream node failed or passes no value), ``stale`` (not evaluated since a
change). An exception never reaches the caller; unexpected exceptions give
``"TypeName: message"`` and their traceback goes to ``logging.debug``.

Uncacheable types (``cacheable = False``) run in every evaluation that needs
them, and so does their downstream cone. Export nodes (``is_export``) run only
with ``run_exports=True``; their results never enter the shared cache; an
export runs again when anything upstream changed, when ``out_dir`` changed,
or when a file it wrote last time is gone — otherwise it is up to date.

Threads
-------
:meth:`Evaluator.submit` evaluates on one worker thread; a newer request
(submit or evaluate) cancels an older one, which stops between nodes (and
inside nodes that call ``ctx.check_cancelled``). Snapshots are taken on the
caller's thread at request time, so the graph may be edited while a request
runs. Param values are treated as immutable (``Graph.set_param`` always stores
a new validated object); don't mutate them in place.
"""
from __future__ import annotations

import itertools
import json
import logging
import numbers
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .cache import Cache, sizeof
from .node import Cancelled, NodeContext, NodeError
from .types import compatible

__all__ = ["NodeState", "Evaluator"]

log = logging.getLogger(__name__)

_OK, _WARN, _ERR, _BLOCKED, _STALE = 0, 1, 2, 3, 4
_CODES = {"ok": _OK, "warning": _WARN, "error": _ERR, "blocked": _BLOCKED, "stale": _STALE}
_MISSING = object()
_perf = time.perf_counter
_SCALARS = frozenset((int, float, bool, type(None)))


@dataclass(slots=True)
class NodeState:
    """How a node fared in the last evaluation.

    Attributes
    ----------
    status : str
        ``"ok"``, ``"warning"``, ``"error"``, ``"blocked"`` or ``"stale"``.
    messages : list of str
        Warnings or the error; each names the param/port and the value.
    time : float
        Seconds spent in compute (0 for cache hits).
    cached : bool
        Whether the result came from the cache instead of compute.
    """

    status: str
    messages: list = field(default_factory=list)
    time: float = 0.0
    cached: bool = False

    @property
    def ok(self) -> bool:
        """True for ``ok`` and ``warning``: the outputs are available."""
        return self.status == "ok" or self.status == "warning"


def _json_default(v):
    if hasattr(v, "tolist"):
        return v.tolist()
    return repr(v)


_encode = json.JSONEncoder(sort_keys=True, separators=(",", ":"), default=_json_default).encode


def _params_key(params: dict) -> int:
    """Content key of validated params: the hash of their canonical JSON text."""
    return hash(_encode(params))


def _to_float(v):
    if isinstance(v, numbers.Integral) and not isinstance(v, bool):
        return float(v)
    return v


class _Entry:
    """Per-node evaluation plan: fixed for one topology version."""

    __slots__ = (
        "id", "idx", "type_id", "obj", "type_key", "links", "defaults", "static_error", "n_links",
        "src0", "succ", "out_names", "n_out", "reuse", "uncacheable", "is_export", "ctx", "bypass_map",
        "stale", "sig",
    )


class _Plan:
    """Order, wiring and contexts of every node of one topology version of a graph."""

    def __init__(self, graph, ev: "Evaluator"):
        self.topo_version = graph.topology_version
        self.base_dir = graph.base_dir
        self.ctx_version = ev._ctx_version
        order = _topological_order(graph)
        self.ids = order
        index = self.index = {nid: i for i, nid in enumerate(order)}
        into: dict[str, dict[str, Any]] = {}
        for lk in graph.links():
            into.setdefault(lk.dst_node, {})[lk.dst_port] = lk
        entries = []
        succ: list[list[int]] = [[] for _ in order]
        base_ctx = NodeContext(
            "",
            "",
            out_dir=ev.out_dir,
            base_dir=graph.base_dir,
            max_points=ev.max_points,
            allow_outside_out=ev.allow_outside_out,
            meta=graph.meta,
            registry=graph.registry,
            cache=ev.cache,
        ).__dict__
        new_ctx = NodeContext.__new__
        for i, nid in enumerate(order):
            inst = graph.node(nid)
            cls = inst.type
            sig = inst.signature
            e = _Entry()
            e.id, e.idx, e.type_id = nid, i, cls.type_id
            try:
                e.obj = cls()
                init_error = None
            except Exception as exc:  # a node class that cannot even be made: that node's error
                e.obj, init_error = None, f"{type(exc).__name__}: {exc}"
            links_in = into.get(nid, {})
            links, defaults, missing = [], [], []
            for inp in sig.inputs:
                lk = links_in.get(inp.name)
                if lk is not None:
                    src_t = graph.node(lk.src_node).signature.output_ports[lk.src_port]
                    cast = _to_float if (inp.type.name == "float" and src_t.name != "float") else None
                    links.append((inp.name, index[lk.src_node], lk.src_port, None, cast))
                elif inp.optional:
                    defaults.append((inp.name, inp.default))
                else:
                    missing.append(inp.name)
            for p in sig.params:
                lk = links_in.get(p.name)
                if lk is not None:
                    links.append((p.name, index[lk.src_node], lk.src_port, p, None))
            e.links = tuple(links)
            e.defaults = tuple(defaults)
            e.n_links = len(links)
            e.src0 = links[0][1] if links else -1
            for _, si, _, _, _ in links:
                if i not in succ[si]:
                    succ[si].append(i)
            if sig.error or init_error:
                e.static_error = sig.error or init_error
            elif missing:
                e.static_error = "; ".join(f"input {m!r} is not connected" for m in missing)
            else:
                e.static_error = None
            wiring = tuple((name, sp) for name, _, sp, _, _ in links)
            e.type_key = hash((cls.type_id, cls.version, sig.token, wiring, ev.max_points))
            e.out_names = tuple(o.name for o in sig.outputs)
            e.n_out = len(e.out_names)
            e.is_export = bool(cls.is_export)
            e.uncacheable = not cls.cacheable
            e.reuse = cls.cacheable and not cls.is_export
            ctx = new_ctx(NodeContext)
            ctx.__dict__.update(base_ctx)
            ctx.node_id, ctx.type_id, ctx.warnings, ctx.written = nid, cls.type_id, [], []
            ctx.signature_token = sig.token
            e.ctx = ctx
            e.sig = sig
            e.bypass_map = None  # worked out when first bypassed
            e.stale = _stale(e)
            entries.append(e)
        for e in entries:
            e.succ = tuple(succ[e.idx])
        self.hot = [
            (e.id, e.links, e.n_links, e.src0, e.type_key, e.reuse and e.static_error is None, e.obj, e.ctx,
             e.out_names, e.n_out, e.defaults)
            for e in entries
        ]
        self.entries = entries
        self.uncacheable = tuple(e.idx for e in entries if e.uncacheable)
        self.exports = tuple(e.idx for e in entries if e.is_export)
        self._needed: dict = {}

    def needed(self, targets, run_exports: bool):
        """(sorted indices, frozenset) of the nodes to evaluate for ``targets``."""
        key = (targets, run_exports)
        hit = self._needed.get(key)
        if hit is not None:
            return hit
        entries = self.entries
        skip: set[int] = set()
        if not run_exports:  # exports, and whatever depends on them, wait for run_exports
            stack = list(self.exports)
            while stack:
                i = stack.pop()
                if i not in skip:
                    skip.add(i)
                    stack.extend(entries[i].succ)
        if targets is None:
            idx = [e.idx for e in entries if e.idx not in skip]
        else:
            seen: set[int] = set()
            stack = []
            for t in targets:
                try:
                    stack.append(self.index[t])
                except KeyError:
                    raise KeyError(f"no node {t!r} to evaluate") from None
            while stack:
                i = stack.pop()
                if i in seen:
                    continue
                seen.add(i)
                stack.extend(lk[1] for lk in entries[i].links)
            idx = [i for i in seen if i not in skip]
        idx.sort()
        hit = (tuple(idx), frozenset(idx))
        if len(self._needed) > 64:
            self._needed.clear()
        self._needed[key] = hit
        return hit


class _Snapshot:
    __slots__ = ("seq", "plan", "params", "changed", "prev", "topo_version", "change_version", "base_dir")


class _AnyEvent:
    """Set when any of its events is set (a request's own event and the caller's)."""

    __slots__ = ("events",)

    def __init__(self, *events):
        self.events = tuple(e for e in events if e is not None)

    def is_set(self) -> bool:
        for e in self.events:
            if e.is_set():
                return True
        return False

    def set(self) -> None:
        self.events[0].set()


def _topological_order(graph) -> list[str]:
    """Node ids, dependencies first, ties broken by insertion order (Kahn's algorithm).

    Same result as ``graph.evaluation_order()`` without networkx overhead.
    """
    import heapq

    ids = graph.node_ids()
    rank = {nid: i for i, nid in enumerate(ids)}
    indeg = [0] * len(ids)
    succ: list[list[int]] = [[] for _ in ids]
    seen = set()
    for lk in graph.links():
        pair = (rank[lk.src_node], rank[lk.dst_node])
        if pair not in seen:
            seen.add(pair)
            succ[pair[0]].append(pair[1])
            indeg[pair[1]] += 1
    heap = [i for i, d in enumerate(indeg) if d == 0]
    heapq.heapify(heap)
    out = []
    while heap:
        i = heapq.heappop(heap)
        out.append(ids[i])
        for j in succ[i]:
            indeg[j] -= 1
            if indeg[j] == 0:
                heapq.heappush(heap, j)
    if len(out) != len(ids):  # pragma: no cover - Graph.link refuses cycles
        raise ValueError("the graph has a cycle")
    return out


def _bypass_map(sig) -> tuple:
    """For each output, the first input or param whose type may feed it (None: no value)."""
    candidates = [(i.name, i.type) for i in sig.inputs] + [(p.name, p.port_type) for p in sig.params]
    out = []
    for o in sig.outputs:
        src = next((name for name, t in candidates if compatible(t, o.type)), None)
        out.append((o.name, src))
    return tuple(out)


def _stale(e: _Entry) -> NodeState:
    if e.is_export:
        return NodeState("stale", ["export not run (exports run with run_exports=True)"])
    return NodeState("stale")


class Evaluator:
    """Evaluates a graph lazily, with cached results and per-node states.

    Parameters
    ----------
    graph : Graph
    cache : Cache, optional
        Shared result cache (default: a private one with ``cache_budget`` bytes).
    out_dir : path, optional
        Where export nodes write (``NodeContext.output_path``).
    max_points : int
        Size guard passed to every node (``NodeContext.check_size``).
    allow_outside_out : bool
        Let exports write outside ``out_dir``.
    cache_budget : int, optional
        Budget in bytes of the private cache (default 2 GiB).

    Examples
    --------
    >>> from graph_engine.node import Node, In, Out, Param
    >>> from graph_engine.registry import Registry
    >>> from graph_engine.graph import Graph
    >>> reg = Registry()
    >>> @reg.register
    ... class AddOne(Node):
    ...     type_id = "demo.add_one"
    ...     inputs = (In("x", "float", optional=True, default=0.0),)
    ...     outputs = (Out("value", "float"),)
    ...     def compute(self, ctx, x):
    ...         return {"value": x + 1}
    >>> g = Graph(reg)
    >>> a, b = g.add_node("demo.add_one"), g.add_node("demo.add_one")
    >>> _ = g.link(f"{a}.value", f"{b}.x")
    >>> ev = Evaluator(g)
    >>> ev.evaluate()[b].status, ev.value(b, "value"), ev.compute_count
    ('ok', 2.0, 2)
    >>> _ = ev.evaluate(); ev.compute_count   # nothing changed: nothing computed
    2
    """

    def __init__(
        self,
        graph,
        *,
        cache: Cache | None = None,
        out_dir=None,
        max_points: int = 20_000_000,
        allow_outside_out: bool = False,
        cache_budget: int | None = None,
    ):
        self.graph = graph
        self.cache = cache if cache is not None else (Cache(cache_budget) if cache_budget else Cache())
        self._out_dir = Path(out_dir) if out_dir is not None else None
        self._max_points = int(max_points)
        self._allow_outside_out = bool(allow_outside_out)
        self._ccount: list[int] = []  # compute() calls per plan index
        self._ccount_base = 0  # calls counted under earlier plans
        self._ccount_old: dict[str, int] = {}
        self.last_cancelled = False
        self._snap_lock = threading.Lock()
        self._ctx_version = 0
        self._run_lock = threading.Lock()
        self._runner: int | None = None  # thread id of the running evaluation
        self._snap: _Snapshot | None = None
        self._seq = 0
        # worker-side state (under _run_lock)
        self._plan: _Plan | None = None
        self._view: tuple = (None, [])
        self._absorbed = 0
        self._absorbed_snap: _Snapshot | None = None
        self._keys: list = []
        self._outs: list = []
        self._codes: list[int] = []
        self._last: list = []  # last real (non-stale) state per node
        self._roots: list = []  # id of the failed node behind an error/blocked state
        self._invalid: set[int] = set()
        self._states: dict[str, NodeState] = {}
        self._export_info: dict[str, tuple] = {}
        self._nonce = itertools.count()
        # requests
        self._executor: ThreadPoolExecutor | None = None
        self._req_lock = threading.Lock()
        self._req_cancel: threading.Event | None = None
        self._req_future: Future | None = None

    # -- settings passed to every NodeContext --------------------------------------------------
    @property
    def out_dir(self) -> Path | None:
        return self._out_dir

    @out_dir.setter
    def out_dir(self, value) -> None:
        value = Path(value) if value is not None else None
        if value != self._out_dir:
            self._out_dir = value
            self._update_contexts()

    @property
    def max_points(self) -> int:
        return self._max_points

    @max_points.setter
    def max_points(self, value: int) -> None:
        if int(value) != self._max_points:
            self._max_points = int(value)
            self._update_contexts()

    @property
    def allow_outside_out(self) -> bool:
        return self._allow_outside_out

    @allow_outside_out.setter
    def allow_outside_out(self, value: bool) -> None:
        if bool(value) != self._allow_outside_out:
            self._allow_outside_out = bool(value)
            self._update_contexts()

    def _update_contexts(self) -> None:
        # the next snapshot plans again with new contexts (and, for the size guard, new keys)
        with self._snap_lock:
            self._ctx_version += 1

    # -- snapshots (caller's thread) ---------------------------------------------------------------
    def _snapshot(self) -> _Snapshot:
        g = self.graph
        with self._snap_lock:
            s = self._snap
            if (
                s is not None
                and s.topo_version == g.topology_version
                and s.change_version == g.change_version
                and s.base_dir == g.base_dir
                and s.plan.ctx_version == self._ctx_version
            ):
                return s
            if s is None:
                now, dirty = g.change_version, None
            else:
                now, dirty = g.changes_since(s.change_version)
            nodes = g._nodes
            if (
                s is None
                or s.topo_version != g.topology_version
                or s.base_dir != g.base_dir
                or s.plan.ctx_version != self._ctx_version
            ):
                plan = _Plan(g, self)
                old = {} if s is None else dict(zip(s.plan.ids, s.params))
                params = []
                for nid in plan.ids:
                    pe = old.get(nid) if (dirty is not None and nid not in dirty) else None
                    if pe is None:
                        inst = nodes[nid]
                        pe = (dict(inst.params), _params_key(inst.params), inst.bypass)
                    params.append(pe)
                changed = None
            else:
                plan = s.plan
                params = list(s.params)
                changed = []
                for nid in (dirty if dirty is not None else plan.ids):
                    i = plan.index.get(nid)
                    inst = nodes.get(nid)
                    if i is None or inst is None:
                        continue
                    params[i] = (dict(inst.params), _params_key(inst.params), inst.bypass)
                    changed.append(i)
            self._seq += 1
            n = _Snapshot()
            n.seq, n.plan, n.params, n.changed, n.prev = self._seq, plan, params, changed, s
            n.topo_version, n.change_version, n.base_dir = g.topology_version, now, g.base_dir
            self._snap = n
            return n

    # -- worker side ---------------------------------------------------------------------------------
    def _absorb(self, snap: _Snapshot) -> bool:
        """Bring the per-node results up to ``snap``; False if ``snap`` is older than what we hold."""
        if snap.seq <= self._absorbed:
            return snap.seq == self._absorbed
        if snap.plan is not self._plan:
            self._adopt(snap.plan)
        else:
            changed: set[int] = set()
            s = snap
            full = False
            while s is not None and s.seq > self._absorbed:
                if s.changed is None or s.plan is not snap.plan:
                    full = True
                    break
                changed.update(s.changed)
                s = s.prev
            if s is None and self._absorbed:
                full = True
            if full:
                for i in range(len(snap.plan.entries)):
                    self._invalidate(i)
            else:
                for i in changed:
                    self._invalidate(i)
        self._absorbed = snap.seq
        self._absorbed_snap = snap
        snap.prev = None
        return True

    def _adopt(self, plan: _Plan) -> None:
        old = self._plan
        n = len(plan.entries)
        keys, outs, codes, last, roots = [None] * n, [None] * n, [_STALE] * n, [None] * n, [None] * n
        if old is not None:
            for i, nid in enumerate(plan.ids):
                j = old.index.get(nid)
                if j is not None:
                    keys[i], outs[i], last[i] = self._keys[j], self._outs[j], self._last[j]
        if old is not None:
            for nid, c in zip(old.ids, self._ccount):
                if c:
                    self._ccount_old[nid] = self._ccount_old.get(nid, 0) + c
            self._ccount_base += sum(self._ccount)
        self._ccount = [0] * n
        self._plan = plan
        self._keys, self._outs, self._codes, self._last, self._roots = keys, outs, codes, last, roots
        self._view = (plan, outs)  # read together by values() on other threads
        self._invalid = set(range(n))
        self._states = {e.id: e.stale for e in plan.entries}
        self._export_info = {k: v for k, v in self._export_info.items() if k in plan.index}

    def _invalidate(self, i: int) -> None:
        # invariant: an invalid node's downstream is invalid too, so the walk stops there
        invalid = self._invalid
        if i in invalid:
            return
        entries = self._plan.entries
        codes, states = self._codes, self._states
        stack = [i]
        while stack:
            j = stack.pop()
            if j in invalid:
                continue
            invalid.add(j)
            codes[j] = _STALE
            e = entries[j]
            states[e.id] = e.stale
            stack.extend(e.succ)

    def _export_fresh(self, e: _Entry) -> bool:
        info = self._export_info.get(e.id)
        if info is None or info[0] != self._out_dir:
            return False
        return all(p.exists() for p in info[1])

    def _run(self, snap: _Snapshot, targets, run_exports: bool, cancel) -> dict[str, NodeState]:
        if self._runner == threading.get_ident():
            raise RuntimeError("evaluate() was called from inside an evaluation (an event callback or a compute)")
        with self._run_lock:
            self._runner = threading.get_ident()
            try:
                if not self._absorb(snap):
                    # a later snapshot was absorbed meanwhile (state() after an edit): evaluate that one
                    snap = self._absorbed_snap
                if cancel is not None and cancel.is_set():
                    self.last_cancelled = True
                    return dict(self._states)
                return self._evaluate_locked(snap, targets, run_exports, cancel)
            finally:
                self._runner = None

    def _evaluate_locked(self, snap: _Snapshot, targets, run_exports: bool, cancel) -> dict[str, NodeState]:
        plan = snap.plan
        entries = plan.entries
        P = snap.params
        need_t, need_s = plan.needed(targets, run_exports)
        invalid = self._invalid
        for i in plan.uncacheable:
            if i in need_s:
                self._invalidate(i)
        if run_exports:
            for i in plan.exports:
                if i in need_s and i not in invalid and not self._export_fresh(entries[i]):
                    self._invalidate(i)
        if len(invalid) * 4 < len(need_t):
            todo = sorted(invalid.intersection(need_s))
        else:
            todo = [i for i in need_t if i in invalid]
        events = self.graph.events
        emit_state = events.has_listeners("node_state")
        emit_prog = events.has_listeners("progress")
        if events.has_listeners("evaluation_started"):
            events.emit("evaluation_started", targets=list(targets) if targets is not None else None)
        keys, outs, codes, last, roots = self._keys, self._outs, self._codes, self._last, self._roots
        states = self._states
        cache = self.cache
        cget, cput = cache.get, cache.put
        ccount = self._ccount
        hot = plan.hot
        is_set = cancel.is_set if cancel is not None else None
        total = len(todo)
        done = 0
        cancelled = False
        ok_state = NodeState
        for i in todo:
            if is_set is not None and is_set():
                cancelled = True
                break
            nid, links, n_links, src0, type_key, fast, obj, ctx, out_names, n_out, defaults = hot[i]
            params, pkey, bypass = P[i]
            k = None
            if fast and not bypass:
                # the common case: a cacheable node whose inputs are all available
                if n_links == 1:
                    if codes[src0] < 2:
                        k = hash((type_key, pkey, keys[src0]))
                elif n_links == 0:
                    k = hash((type_key, pkey))
                else:
                    for lk in links:
                        if codes[lk[1]] > 1:
                            break
                    else:
                        k = hash((type_key, pkey, tuple([keys[lk[1]] for lk in links])))
            if k is None:
                r = self._slow(entries[i], P[i], cancel)
                if r is None:
                    cancelled = True
                    break
                st, code, root, k, res = r
            elif k == keys[i] and last[i] is not None:
                # same content as the result we hold (a param set back): reuse it
                prev = last[i]
                code = _CODES[prev.status]
                if code < 2:
                    st = ok_state(prev.status, list(prev.messages), 0.0, True)
                    root = None
                else:
                    st = prev
                    root = roots[i]
                res = outs[i]
            else:
                hit = cget(k)
                root = None
                if hit is not None:
                    res, warns = hit
                    if warns:
                        st = ok_state("warning", list(warns), 0.0, True)
                        code = _WARN
                    else:
                        st = ok_state("ok", [], 0.0, True)
                        code = _OK
                else:
                    values = params.copy()
                    err = None
                    for name, si, sp, spec, cast in links:
                        v = outs[si].get(sp, _MISSING)
                        if v is _MISSING:  # a bypassed source without this output
                            err = _MISSING
                            break
                        if spec is not None:
                            try:
                                v = spec.validate(v)
                            except Exception as exc:
                                err = f"linked value from {entries[si].id}.{sp}: {exc}"
                                break
                        elif cast is not None:
                            v = cast(v)
                        values[name] = v
                    if err is _MISSING:
                        st, code, root, k, res = self._slow(entries[i], P[i], cancel)
                    elif err is None:
                        for name, default in defaults:
                            values[name] = default
                        ctx._cancel = cancel
                        if ctx.warnings:
                            ctx.warnings = []
                        if ctx.written:
                            ctx.written = []
                        t0 = _perf()
                        try:
                            res = obj.compute(ctx, **values)
                        except Cancelled:
                            cancelled = True
                            break
                        except NodeError as exc:
                            err = str(exc) or type(exc).__name__
                        except Exception as exc:
                            err = f"{type(exc).__name__}: {exc}"
                            log.debug("node %s raised", nid, exc_info=True)
                        dt = _perf() - t0
                        ccount[i] += 1
                        if err is None:
                            if type(res) is not dict or len(res) != n_out:
                                err = _bad_result(res, out_names)
                            else:
                                for o in out_names:
                                    if o not in res:
                                        err = _bad_result(res, out_names)
                                        break
                    else:
                        dt = 0.0
                    if err is _MISSING:
                        pass
                    elif err is not None:
                        st = ok_state("error", [err], dt)
                        code = _ERR
                        root = nid
                        res = None
                    else:
                        nb = 64
                        for v in res.values():
                            nb += 32 if type(v) in _SCALARS else sizeof(v)
                        if ctx.warnings:
                            st = ok_state("warning", list(ctx.warnings), dt)
                            code = _WARN
                            cput(k, (res, tuple(ctx.warnings)), nb)
                        else:
                            st = ok_state("ok", [], dt)
                            code = _OK
                            cput(k, (res, ()), nb)
            keys[i] = k
            outs[i] = res
            codes[i] = code
            last[i] = st
            roots[i] = root
            states[nid] = st
            done += 1
            if emit_state:
                events.emit("node_state", node_id=nid, state=st)
            if emit_prog:
                events.emit("progress", done=done, total=total, node_id=nid)
        invalid.difference_update(todo if done == total else todo[:done])
        self.last_cancelled = cancelled
        result = dict(states)
        if events.has_listeners("evaluation_finished"):
            events.emit("evaluation_finished", states=result)
        return result

    def _slow(self, e: _Entry, pe: tuple, cancel):
        """One node off the fast path: blocked, static error, bypassed, uncacheable or export.

        Returns ``(state, code, root, key, outputs)``, or None when cancelled.
        """
        i = e.idx
        entries = self._plan.entries
        codes, keys, outs, roots = self._codes, self._keys, self._outs, self._roots
        params, pkey, bypass = pe
        if e.static_error is not None and not bypass:  # its own fault first (a missing type, an unlinked input)
            return NodeState("error", [e.static_error]), _ERR, e.id, None, None
        for lk in e.links:
            c = codes[lk[1]]
            if c > _WARN:
                src = entries[lk[1]]
                if c == _STALE:
                    return NodeState("blocked", [f"upstream node {src.id!r} was not evaluated"]), _BLOCKED, src.id, None, None
                root = roots[lk[1]]
                return NodeState("blocked", [f"upstream node {root!r} failed"]), _BLOCKED, root, None, None
        ik = tuple([keys[lk[1]] for lk in e.links])
        k = hash((e.type_key, pkey, "bypass" if bypass else "", ik))
        if e.uncacheable:
            k = hash((k, next(self._nonce)))
        if bypass and k == keys[i] and self._last[i] is not None and outs[i] is not None:
            return self._last[i], _OK, None, k, outs[i]
        values = params.copy()
        for name, si, sp, spec, cast in e.links:
            v = outs[si].get(sp, _MISSING)
            if v is _MISSING:
                src = entries[si]
                msg = f"upstream node {src.id!r} is bypassed and passes no value to output {sp!r}"
                return NodeState("blocked", [msg]), _BLOCKED, src.id, None, None
            if spec is not None:
                try:
                    v = spec.validate(v)
                except Exception as exc:
                    return NodeState("error", [f"linked value from {entries[si].id}.{sp}: {exc}"]), _ERR, e.id, k, None
            elif cast is not None:
                v = cast(v)
            values[name] = v
        for name, default in e.defaults:
            values[name] = default
        if bypass:
            if e.bypass_map is None:
                e.bypass_map = _bypass_map(e.sig)
            res = {o: values[n] for o, n in e.bypass_map if n is not None and n in values}
            missing = [o for o in e.out_names if o not in res]
            msgs = ["bypassed"] + [f"bypassed: no input passes a value to output {o!r}" for o in missing]
            return NodeState("ok", msgs), _OK, None, k, res
        ctx = e.ctx
        ctx._cancel = cancel
        ctx.warnings = []
        ctx.written = []
        err = None
        t0 = _perf()
        try:
            res = e.obj.compute(ctx, **values)
        except Cancelled:
            return None
        except NodeError as exc:
            err = str(exc) or type(exc).__name__
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc}"
            log.debug("node %s raised", e.id, exc_info=True)
        dt = _perf() - t0
        self._ccount[i] += 1
        if err is None and (not isinstance(res, dict) or set(res) != set(e.out_names)):
            err = _bad_result(res, e.out_names)
        if err is not None:
            return NodeState("error", [err], dt), _ERR, e.id, k, None
        if e.is_export:
            self._export_info[e.id] = (self._out_dir, tuple(ctx.written))
        elif e.reuse:
            self.cache.put(k, (res, tuple(ctx.warnings)))
        if ctx.warnings:
            return NodeState("warning", list(ctx.warnings), dt), _WARN, None, k, res
        return NodeState("ok", [], dt), _OK, None, k, res

    @property
    def compute_count(self) -> int:
        """How many compute() calls finished (cache hits, reuse and cancelled calls excluded)."""
        return self._ccount_base + sum(self._ccount)

    @property
    def compute_counts(self) -> dict[str, int]:
        """compute() calls per node id (nodes never computed are absent)."""
        out = dict(self._ccount_old)
        if self._plan is not None:
            for nid, c in zip(self._plan.ids, self._ccount):
                if c:
                    out[nid] = out.get(nid, 0) + c
        return out

    # -- public API ------------------------------------------------------------------------------------
    def evaluate(
        self,
        targets: Iterable[str] | None = None,
        *,
        run_exports: bool | None = None,
        cancel_event: threading.Event | None = None,
    ) -> dict[str, NodeState]:
        """Evaluate ``targets`` (node ids; None = every node) and return every node's state.

        Only the targets' ancestors are computed, and of those only the ones
        changed since the last evaluation. Exports run only when
        ``run_exports`` is True. Supersedes a running :meth:`submit`.
        """
        if self._runner == threading.get_ident():
            raise RuntimeError("evaluate() was called from inside an evaluation (an event callback or a compute)")
        targets = self._check_targets(targets)
        snap = self._snapshot()
        own = self._new_request()
        cancel = _AnyEvent(own, cancel_event) if cancel_event is not None else own
        return self._run(snap, targets, bool(run_exports), cancel)

    def submit(
        self,
        targets: Iterable[str] | None = None,
        *,
        run_exports: bool | None = None,
        cancel_event: threading.Event | None = None,
    ) -> Future:
        """Evaluate on the worker thread; returns a Future of the states dict.

        The graph is read now (a snapshot); a later submit or evaluate cancels
        this request (a queued one never starts; a running one stops between
        nodes and gives the states so far, the rest ``stale``).
        """
        targets = self._check_targets(targets)
        snap = self._snapshot()
        own = self._new_request()
        cancel = _AnyEvent(own, cancel_event) if cancel_event is not None else own
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hyparflow-eval")
        fut = self._executor.submit(self._run, snap, targets, bool(run_exports), cancel)
        with self._req_lock:
            self._req_future = fut
        return fut

    def _check_targets(self, targets):
        targets = _norm_targets(targets)
        if targets is not None:
            for t in targets:
                if t not in self.graph:
                    self.graph.node(t)  # KeyError naming close ids
        return targets

    def _new_request(self) -> threading.Event:
        ev = threading.Event()
        with self._req_lock:
            old, oldf = self._req_cancel, self._req_future
            self._req_cancel, self._req_future = ev, None
        if old is not None:
            old.set()
        if oldf is not None:
            oldf.cancel()
        return ev

    def cancel(self) -> None:
        """Cancel the running or queued request, if any."""
        with self._req_lock:
            ev, fut = self._req_cancel, self._req_future
        if ev is not None:
            ev.set()
        if fut is not None:
            fut.cancel()

    def prepare(self) -> None:
        """Take a snapshot of the graph and plan it now (otherwise done by the next evaluation)."""
        snap = self._snapshot()
        if self._runner == threading.get_ident():
            raise RuntimeError("prepare() was called from inside an evaluation")
        with self._run_lock:
            self._absorb(snap)

    def invalidate(self, node_ids: Iterable[str] | None = None) -> None:
        """Forget the results of ``node_ids`` (None: every node) so the next evaluation computes
        them and their downstream again (a "recompute" after files they read changed).

        Their entries leave the cache too; waits for a running evaluation to finish its node.
        """
        if self._runner == threading.get_ident():
            raise RuntimeError("invalidate() was called from inside an evaluation")
        snap = self._snapshot()
        with self._run_lock:
            self._absorb(snap)
            plan = self._plan
            ids = plan.ids if node_ids is None else [node_ids] if isinstance(node_ids, str) else list(node_ids)
            for nid in ids:
                i = plan.index.get(nid)
                if i is None:
                    raise KeyError(f"no node {nid!r}")
                if self._keys[i] is not None:
                    self.cache.discard(self._keys[i])
                self._keys[i] = None
                self._last[i] = None
                self._invalidate(i)

    def _refresh(self) -> None:
        snap = self._snapshot()
        if self._run_lock.acquire(blocking=False):
            try:
                self._absorb(snap)
            finally:
                self._run_lock.release()

    def state(self, node_id: str) -> NodeState:
        """The node's state: ``stale`` before its first evaluation and after an upstream change."""
        self._refresh()
        try:
            return self._states[node_id]
        except KeyError:
            raise KeyError(f"no node {node_id!r}") from None

    def states(self) -> dict[str, NodeState]:
        """Every node's current state."""
        self._refresh()
        return dict(self._states)

    def values(self, node_id: str) -> dict[str, Any]:
        """The outputs of ``node_id`` from its last successful evaluation (may be stale: see :meth:`state`)."""
        plan, outs = self._view
        i = plan.index.get(node_id) if plan is not None else None
        res = outs[i] if i is not None else None
        if res is None:
            raise KeyError(f"node {node_id!r} has no values (not evaluated, or it failed)")
        return dict(res)

    def value(self, node_id: str, port: str) -> Any:
        """One output value of ``node_id`` from its last successful evaluation."""
        vals = self.values(node_id)
        try:
            return vals[port]
        except KeyError:
            raise KeyError(f"node {node_id!r} has no output {port!r}; outputs: {list(vals)}") from None

    def written_files(self) -> list[Path]:
        """The files the export nodes wrote in their latest successful run, sorted."""
        files = {Path(p) for _, written in self._export_info.values() for p in written}
        return sorted(files)

    def close(self, *, wait: bool = True) -> None:
        """Cancel requests and stop the worker thread (``wait=False``: let a running node finish alone)."""
        self.cancel()
        if self._executor is not None:
            self._executor.shutdown(wait=wait, cancel_futures=True)
            self._executor = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _norm_targets(targets):
    if targets is None:
        return None
    if isinstance(targets, str):
        return (targets,)
    return tuple(dict.fromkeys(targets))


def _bad_result(res, out_names) -> str:
    if not isinstance(res, dict):
        return f"compute returned {type(res).__name__}, expected a dict of outputs {list(out_names)}"
    missing = [o for o in out_names if o not in res]
    if missing:
        return f"compute returned no value for output {missing[0]!r} (outputs: {list(out_names)})"
    extra = [o for o in res if o not in out_names]
    return f"compute returned unknown output {extra[0]!r} (outputs: {list(out_names)})"
