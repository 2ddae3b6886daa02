"""Pull-based, cached, incremental evaluation of a :class:`~graph_engine.graph.Graph`.

Evaluating targets computes only what they depend on. Every node runs through
one function, :meth:`Evaluator._run_node`, whatever the mode (plain, bypassed,
uncacheable, export, blocked, failed); the evaluation loop only schedules. A
node's *step*, worked out once per params entry and plan, tells that function
what the node needs: a node with one link and no defaults that is not bypassed
(the common node) gathers that one value and calls its compute by keyword
through a caller made once per names (a call with ``**`` of a dict costs
several times as much). A context is read after compute only when some context
noted a warning or a file written (``NodeContext.warn``, ``output_path``). A
result is stored in a
:class:`~graph_engine.cache.Cache` under the key of its *signature*::

    signature = (head key, output keys of the linked sources), or the head key alone without links
    head key = the cache's key of (type key, params key, bypass)
    type key = blake2b-128(json [type id, type version, signature token, wiring, max_points])
    params key = a tuple of the validated params' values, each tagged with its type where equality
                 would confuse them (1 and 1.0, 0.0 and -0.0); with values given to input ports,
                 the blake2b-128 of the params' text and those values' content digests

The cache hands out a key per head (:meth:`Cache.head_key`, once per params
entry) and per signature (:meth:`Cache.key`), comparing them for equality: two
different computations never share a key, and nothing is hashed per node but
a small tuple of integers.
Changing a param recomputes what it reaches; setting it back (undo) finds every
old result in the cache.

Early cutoff
------------
A node's *output key* names its outputs' content: the key it was computed under,
unless its new outputs equal its previous ones (compared exactly: scalars by
value and sign, arrays by shape, dtype and bytes, containers and plain value
objects item by item), in which case it keeps the previous output key
("backdating"). Downstream signatures are built from output keys, so a change
that does not change a node's outputs (a clamp whose input moves inside the
clamped range) stops there: the nodes below are not even visited.

Incremental work
----------------
The evaluator reads the graph through *snapshots* taken on the calling
thread: an immutable plan per topology version (order, wiring, per-node
contexts) and per-node params entries, read again only for the nodes the
graph's change log names. Those nodes become *dirty*. An evaluation visits the
dirty nodes among the targets' ancestors in topological order, and the
successors of every node whose output key (or failure) changed — nothing else.
A visited node whose signature is the one its result was made from takes that
result back at once. A node is *stale* while it, or a node upstream of it, is
dirty; that is worked out when a state is asked for.

Values flow by reference: a compute must not modify its inputs in place (the
same object is the cached result of the node upstream). The evaluator keeps
the latest outputs of every node (``value``/``values``) besides the cache, so
the memory budget bounds the *history*, not the current results.

States
------
``ok``, ``warning`` (``ctx.warn``), ``error`` (an exception in compute, a
linked value a param refuses, an unconnected required input, a node type that
is not installed), ``blocked`` (an upstream node failed or passes no value),
``stale`` (not evaluated since a change). An exception never reaches the
caller; unexpected exceptions give ``"TypeName: message"`` and their traceback
goes to ``logging.debug``.

Uncacheable types (``cacheable = False``) run in every evaluation that needs
them; their downstream runs again only when their outputs changed. Export
nodes (``is_export``) run only with ``run_exports=True``; their results never
enter the shared cache; an export runs again when anything upstream changed,
when ``out_dir`` changed, or when a file it wrote last time is gone — otherwise
it is up to date.

Events and threads
------------------
Run events belong to the evaluator, not the graph (whose events are model
edits): ``Evaluator.events`` emits ``evaluation_started(targets)``,
``node_state(node_id, state)`` for each node visited, ``progress(done,
total, node_id)`` (``total``: the nodes visited so far and those queued, which
grows as changes propagate) and ``evaluation_finished(states)``
(:data:`RUN_EVENTS`), on the thread that evaluates. :meth:`Evaluator.submit` evaluates on one worker thread; a newer
request (submit or evaluate) cancels an older one, which stops between nodes
(and inside nodes that call ``ctx.check_cancelled``). Snapshots are taken on
the caller's thread at request time, so the graph may be edited while a
request runs. Param values are treated as immutable (``Graph.set_param``
always stores a new validated object); don't mutate them in place.
"""
from __future__ import annotations

import hashlib
import heapq
import itertools
import json
import keyword
import logging
import math
import numbers
import struct
import threading
import time
from collections.abc import Iterable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .cache import Cache, sizeof
from .events import Events
from .node import Cancelled, NodeContext, NodeError, PointLedger
from .options import EvalOptions
from .types import compatible

__all__ = ["NodeState", "Evaluator", "RUN_EVENTS"]

log = logging.getLogger(__name__)

#: Event names of :attr:`Evaluator.events` (one evaluation's progress) and their payload keys.
RUN_EVENTS: dict[str, tuple[str, ...]] = {
    "evaluation_started": ("targets",),
    "node_state": ("node_id", "state"),
    "progress": ("done", "total", "node_id"),
    "evaluation_finished": ("states",),
}

_OK, _WARN, _ERR, _BLOCKED, _STALE = 0, 1, 2, 3, 4
#: What :meth:`Evaluator._run_node` returns: cancelled (falsy), or whether what the node gives changed
_CANCELLED, _SAME, _CHANGED = 0, 1, 2
_NAMES = ("ok", "warning", "error", "blocked", "stale")
_MISSING = object()
_perf = time.perf_counter
_heappop, _heappush = heapq.heappop, heapq.heappush
_SCALARS = frozenset((int, float, bool, type(None)))
_blake2b = hashlib.blake2b
_pack_float = struct.Struct("<d").pack


_CALLERS: dict[tuple, Any] = {}


class _NoValue:
    """A type no value has: a step's type for a link whose values are all validated (or cast, or passed)."""


def _passes(fin: bool) -> type:
    """The type of the values a link passes without validating them when they are finite: float for an
    unbounded float param (``fin``), else none."""
    return float if fin else _NoValue


def _call_values(compute, ctx, values: dict, _unused):
    """The call of a node without a keyword caller: ``compute(ctx, **values)`` (called as a caller is)."""
    return compute(ctx, **values)


def _caller(names: tuple[str, ...], link: int):
    """A function ``call(compute, ctx, v, params)`` that is ``compute(ctx, **values)`` for ``values`` the
    ``params`` (a tuple of values, one per name of ``names``) with ``v`` for ``names[link]``: the names
    are written into the call, not unpacked from a dict at each call (a call with ``**`` costs several
    times one with keywords). Made once per names and link, shared by every node with them, for names
    that are identifiers (None otherwise: such a node calls with ``**``).

    >>> _caller(("a", "b"), 0)(lambda ctx, *, a, b: (ctx, a, b), "ctx", 1.0, (0.0, 2.0))
    ('ctx', 1.0, 2.0)
    """
    key = (names, link)
    call = _CALLERS.get(key, _MISSING)
    if call is _MISSING:
        if all(n.isidentifier() and not keyword.iskeyword(n) for n in names):
            # the keywords in the order ``values`` would hold them, the linked one as its own argument
            args = ", ".join(f"{n}=v" if j == link else f"{n}=params[{j}]" for j, n in enumerate(names))
            ns: dict = {}
            exec(f"def call(compute, ctx, v, params):\n    return compute(ctx, {args})\n", ns)  # noqa: S102
            call = ns["call"]  # (the text is made of identifiers checked above)
        else:
            call = None
        if len(_CALLERS) > 4096:
            _CALLERS.clear()
        _CALLERS[key] = call
    return call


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
        Whether the result came from the cache (or an earlier evaluation) instead of compute.
    """

    status: str
    messages: list = field(default_factory=list)
    time: float = 0.0
    cached: bool = False

    @property
    def ok(self) -> bool:
        """True for ``ok`` and ``warning``: the outputs are available."""
        return self.status == "ok" or self.status == "warning"


def _digest(data: bytes) -> bytes:
    """The 16-byte BLAKE2b digest of ``data``: every key is one."""
    return _blake2b(data, digest_size=16).digest()


_ZERO, _NEG_ZERO = (float, "0.0"), (float, "-0.0")  # _params_key's parts for the zeros (their repr)
_copysign = math.copysign


def _params_key(params: dict) -> tuple:
    """Content key of validated params, compared for equality only: a tuple with a part per value that
    tells ``1``, ``1.0``, ``True``, ``"1"`` and ``-0.0`` apart.

    Nonzero floats, text and None stand for themselves; other numbers go with their type (a zero float
    with its sign's text); anything else is its type and ``repr`` (a digest when that is long). A
    node's params are always in the order its signature declares them (the graph fills them so), and
    every signature holds the type key too, so the names need not be in the key.

    >>> _params_key({"a": -0.0, "b": 1.0, "c": 2, "d": "x"})
    ((<class 'float'>, '-0.0'), 1.0, (<class 'int'>, 2), 'x')
    """
    parts = []
    for v in params.values():
        t = type(v)
        if (t is float and v) or t is str or v is None:
            parts.append(v)
        elif t is float:  # a zero (any other float, NaN too, is true: it stands for itself above)
            parts.append(_NEG_ZERO if _copysign(1.0, v) < 0.0 else _ZERO)
        elif t is int or t is bool:
            parts.append((t, v))
        else:
            text = repr(v)
            parts.append((t, text if len(text) <= 200 else _digest(text.encode("utf-8", "surrogatepass"))))
    return tuple(parts)


def _param_entry(inst) -> tuple:
    """``(values, key, bypass)`` of a node: its params, with the values given to its unlinked input ports."""
    params = inst.params
    given = inst.port_values
    if not given:
        return (dict(params), _params_key(params), inst.bypass)
    values = dict(params)
    values.update(given)
    h = _blake2b(repr(tuple(params.items())).encode("utf-8", "surrogatepass"), digest_size=16)
    for name in sorted(given):
        h.update(b"\0" + name.encode() + b"\0" + value_key(given[name]))
    return (values, h.digest(), inst.bypass)


_NONCE = itertools.count()


def value_key(value: Any) -> bytes:
    """A 16-byte content key of a value: equal for equal content (scalars, text, numpy arrays, lists,
    dicts, dataclass-like objects, compared as :func:`_same` does), unique for anything else.

    >>> import numpy as np
    >>> value_key(np.arange(3.0)) == value_key(np.arange(3.0)), value_key([1.0]) == value_key([1])
    (True, False)
    """
    h = _blake2b(digest_size=16)
    _feed(h, value, 0)
    return h.digest()


def _feed(h, v: Any, depth: int) -> None:
    t = type(v)
    name = f"{t.__module__}.{t.__qualname__}".encode()
    if t is float:
        h.update(b"f" + _pack_float(v))
        return
    if t is int or t is bool or v is None:
        h.update(b"i" + name + b":" + repr(v).encode() + b";")
        return
    if t is str or t is bytes:
        data = v.encode("utf-8", "surrogatepass") if t is str else v
        h.update(b"s" + name + len(data).to_bytes(8, "little") + data)
        return
    if depth > 8:
        h.update(b"n" + next(_NONCE).to_bytes(8, "little") + id(v).to_bytes(8, "little"))
        return
    if t is list or t is tuple:
        h.update(b"l" + name + len(v).to_bytes(8, "little"))
        for x in v:
            _feed(h, x, depth + 1)
        return
    if t is dict:
        h.update(b"d" + len(v).to_bytes(8, "little"))
        for k in sorted(v, key=repr):
            _feed(h, k, depth + 1)
            _feed(h, v[k], depth + 1)
        return
    if hasattr(v, "dtype") and hasattr(v, "shape") and hasattr(v, "tobytes"):
        if not v.dtype.hasobject:
            head = f"{v.dtype.str}{tuple(v.shape)}".encode()
            h.update(b"a" + name + len(head).to_bytes(8, "little") + head)
            flat = v.reshape(-1) if v.flags.c_contiguous else v.ravel()  # ravel copies only when it must
            step = max(1, _CHUNK // max(1, v.itemsize))
            for i in range(0, flat.size, step):
                h.update(flat[i:i + step].tobytes())
            return
    else:
        d = getattr(v, "__dict__", None)
        slots = getattr(t, "__slots__", None)
        if isinstance(d, dict) or slots:
            h.update(b"o" + name + b";")
            if isinstance(d, dict):
                _feed(h, d, depth + 1)
            else:
                names: Iterable[str] = (slots,) if isinstance(slots, str) else (slots or ())
                for n in names:
                    _feed(h, getattr(v, n, None), depth + 1)
            return
    h.update(b"n" + next(_NONCE).to_bytes(8, "little") + id(v).to_bytes(8, "little"))  # unknown: never equal


def _to_float(v):
    if isinstance(v, numbers.Integral) and not isinstance(v, bool):
        return float(v)
    return v


# -- exact equality of outputs (early cutoff) ------------------------------------------------------
_EXACT = frozenset((int, bool, str, bytes, type(None)))
_CHUNK = 1 << 20


def _same(a: Any, b: Any, depth: int = 0) -> bool:
    """Whether ``a`` and ``b`` are the same value, exactly; False whenever unsure.

    >>> _same(0.5, 0.5), _same(0.0, -0.0), _same(float("nan"), float("nan")), _same(1, 1.0)
    (True, False, False, False)
    >>> import numpy as np
    >>> _same(np.arange(3.0), np.arange(3.0)), _same(np.arange(3.0), np.arange(3))
    (True, False)
    """
    if a is b:
        return True
    t = type(a)
    if t is not type(b):
        return False
    if t is float:
        return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))
    if t in _EXACT:
        return a == b
    if depth > 8:
        return False
    if t is tuple or t is list:
        return len(a) == len(b) and all(_same(x, y, depth + 1) for x, y in zip(a, b))
    if t is dict:
        return a.keys() == b.keys() and all(_same(a[k], b[k], depth + 1) for k in a)
    shape = getattr(a, "shape", None)
    if shape is not None and hasattr(a, "dtype") and hasattr(a, "tobytes"):
        return _same_array(a, b)
    d = getattr(a, "__dict__", None)
    if isinstance(d, dict):
        return _same(d, getattr(b, "__dict__", None), depth + 1)
    slots = getattr(t, "__slots__", None)
    if slots:
        names = (slots,) if isinstance(slots, str) else slots
        return all(_same(getattr(a, n, None), getattr(b, n, None), depth + 1) for n in names)
    return False


def _same_array(a, b) -> bool:
    """Arrays equal byte for byte (shape and dtype too); compared in 1 MiB pieces, never copied whole."""
    try:
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.dtype.hasobject or not (a.flags.c_contiguous and b.flags.c_contiguous):
            return False
        fa, fb = a.reshape(-1), b.reshape(-1)
        step = max(1, _CHUNK // max(1, a.itemsize))
        return all(fa[i:i + step].tobytes() == fb[i:i + step].tobytes() for i in range(0, fa.size, step))
    except Exception:
        return False


# -- plans ------------------------------------------------------------------------------------------
SUPERSEDED_BYTES = 1 << 20
SUPERSEDED_SECONDS = 0.25
"""A node's result of at least ``SUPERSEDED_BYTES`` computed in at most ``SUPERSEDED_SECONDS`` replaces the
result it supersedes in the cache: the one before is forgotten at once, not kept until the cache's budget
pushes it out. Large results that are quick to make again (a mesh while a slider moves, a sweep's variants)
then reuse the memory of the one before them instead of taking fresh pages from the system (a page fault
for every 4 KB: about as long as computing a large mesh), and going back to an earlier value recomputes
them; slow results (a fit, a refinement) are kept for undo and for going back."""


class _Entry:
    """Per-node evaluation plan: fixed for one topology version."""

    __slots__ = (
        "id", "idx", "type_id", "obj", "type_key", "links", "srcs", "defaults", "static_error", "succ",
        "out_names", "out_set", "out1", "compute", "size", "is_export", "uncacheable", "shared", "reusable", "ctx",
        "bypass_map", "stale", "sig", "caller",
    )
    id: str
    idx: int
    type_id: str
    obj: Any
    type_key: bytes
    links: tuple  # (name, source index, source port, validate or cast or None) per linked input
    srcs: tuple[int, ...]
    defaults: dict
    static_error: str | None
    succ: tuple[int, ...]
    out_names: tuple[str, ...]
    out_set: frozenset
    out1: str | None  # the output's name when there is one
    compute: Any  # the node's bound compute method (None: the class could not be made)
    size: int
    is_export: bool
    uncacheable: bool
    shared: bool
    reusable: bool
    ctx: NodeContext
    bypass_map: tuple | None
    stale: NodeState
    sig: Any
    caller: tuple | None  # (the params' names, their _caller) of the node's last step


@dataclass(slots=True)
class _Slot:
    """What the evaluator knows of one node (worker side): its result and what it was made from.

    The state is kept as its parts (``code``, ``msgs``, ``time``: None for a result from the cache or
    still good, ``cached`` then); the :class:`NodeState` is made when asked for. A slot never holds
    "stale": whether a node is stale is worked out from the evaluator's dirty nodes
    (:meth:`Evaluator._stale_set`).
    """

    stale: NodeState  # the node's state while it is stale
    code: int = _STALE  # _STALE here: never evaluated
    msgs: tuple = ()
    time: float | None = 0.0  # seconds spent in compute; None: from the cache (or still good), no time spent
    root: str | None = None  # the failed node behind an error or blocked state (read only then: a success
    #                          leaves it as it was)
    key: int | None = None  # the cache key of the result held (an interned signature)
    out_key: Any = None  # names the outputs' content: ``key``, or an older key when they did not change
    outs: dict | None = None
    sig: Any = None  # the signature the result was made from: the head's key, with the inputs' output keys
    # the node's step for one params entry and plan, built when either changes (:meth:`Evaluator._step`,
    # which lists its items), read by :meth:`Evaluator._run_node`; (None, False) before the first
    step: tuple = (None, False)
    computed: int = 0
    # the state made from the parts while they hold: every settle but a success clears it, and a success's
    # time is a new float, never the one of a state made before (which holds its own): see ``state``
    made: NodeState | None = None
    succ: tuple = ()  # the successors' indices (the plan's)
    ins: tuple = ()  # the input gathering plan: (name, source slot, source port, validate or cast, source index,
    #                  whether a finite float passes the validation as it is)

    @property
    def state(self) -> NodeState:
        st = self.made
        t = self.time
        if st is None or (st.time is not t and t is not None):  # (a time of None comes with ``made`` cleared)
            if self.code == _STALE:
                return self.stale
            st = self.made = NodeState(_NAMES[self.code], list(self.msgs), 0.0 if t is None else t, t is None)
        return st


class _Plan:
    """Order, wiring and contexts of every node of one topology version of a graph."""

    def __init__(self, graph, ev: Evaluator):
        self.topo_version = graph.topology_version
        self.base_dir = graph.base_dir
        self.ctx_version = ev._ctx_version
        opts = ev.options
        order = _topological_order(graph)
        self.ids = order
        index = self.index = {nid: i for i, nid in enumerate(order)}
        fed = {target: name for name, target in graph.inputs.items()}  # graph inputs by what they set
        into: dict[str, dict[str, Any]] = {}
        for lk in graph.links():
            into.setdefault(lk.dst_node, {})[lk.dst_port] = lk
        entries = []
        succ: list[list[int]] = [[] for _ in order]
        base_ctx = NodeContext(
            "", "", options=opts, base_dir=graph.base_dir, meta=graph.meta, registry=graph.registry,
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
            given = inst.port_values
            for inp in sig.inputs:
                lk = links_in.get(inp.name)
                if lk is not None:
                    src_t = graph.node(lk.src_node).signature.output_ports[lk.src_port]
                    cast = _to_float if (inp.type.name == "float" and src_t.name != "float") else None
                    links.append((inp.name, index[lk.src_node], lk.src_port, cast, False))
                elif inp.name in given:
                    pass  # a value given through a graph input: it comes with the params (_param_entry)
                elif inp.optional:
                    defaults.append((inp.name, inp.default))
                else:
                    missing.append(inp.name)
            for p in sig.params:
                lk = links_in.get(p.name)
                if lk is not None:
                    # an unbounded float param returns a finite float as it is: checked inline
                    fin = p.kind == "float" and p.min is None and p.max is None
                    links.append((p.name, index[lk.src_node], lk.src_port, p.validate, fin))
            e.links = tuple(links)
            e.srcs = tuple(lk[1] for lk in links)
            e.defaults = dict(defaults)
            for si in e.srcs:
                if i not in succ[si]:
                    succ[si].append(i)
            if sig.error or init_error:
                e.static_error = sig.error or init_error
            elif missing:
                e.static_error = "; ".join(
                    f"input {m!r} is not connected" + (f" and graph input {fed[f'{nid}.{m}']!r} gives it no value"
                                                       if f"{nid}.{m}" in fed else "")
                    for m in missing)
            else:
                e.static_error = None
            wiring = [[lk[0], lk[2]] for lk in links]
            e.type_key = _digest(json.dumps([cls.type_id, cls.version, sig.token, wiring, opts.max_points]).encode())
            e.out_names = tuple(o.name for o in sig.outputs)
            e.out_set = frozenset(e.out_names)
            e.out1 = e.out_names[0] if len(e.out_names) == 1 else None
            e.compute = e.obj.compute if e.obj is not None else None
            try:
                e.size = 1 if sig.error else max(1, int(cls.node_count(sig.token, graph.registry)))
            except Exception:  # a node type's count that fails counts as one node
                e.size = 1
            e.is_export = bool(cls.is_export)
            e.uncacheable = not cls.cacheable
            e.shared = cls.cacheable and not cls.is_export  # results go to the shared cache
            e.reusable = cls.cacheable  # a result may be taken back when nothing it was made from changed
            ctx = new_ctx(NodeContext)
            ctx.__dict__.update(base_ctx)
            ctx.node_id, ctx.type_id, ctx.warnings, ctx.written = nid, cls.type_id, [], []
            ctx.signature_token = sig.token
            ctx._cancel = ev._cancel_box
            ctx._noted = ev._noted  # warn and output_path note the context here: _run_node reads it then
            ctx.ledger = None if ev._own_ledger else ev._ledger  # charged by check_size inside subgraphs
            ctx.subgraph_ledger = ev._ledger  # what a subgraph instance hands to its file's evaluator
            e.ctx = ctx
            e.sig = sig
            e.bypass_map = None  # worked out when first bypassed
            e.caller = None  # worked out by its first step
            e.stale = _stale(e)
            entries.append(e)
        for e in entries:
            e.succ = tuple(succ[e.idx])
        self.entries = entries
        self.uncacheable = tuple(e.idx for e in entries if e.uncacheable)
        self.exports = tuple(e.idx for e in entries if e.is_export)
        self._needed: dict = {}

    def needed(self, targets, run_exports: bool):
        """(sorted indices, frozenset, nodes run counting subgraphs) of the nodes to evaluate for ``targets``."""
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
                stack.extend(entries[i].srcs)
            idx = [i for i in seen if i not in skip]
        idx.sort()
        hit = (tuple(idx), frozenset(idx), sum(entries[i].size for i in idx))
        if len(self._needed) > 64:
            self._needed.clear()
        self._needed[key] = hit
        return hit


class _Snapshot:
    """What the caller's thread read of the graph: a plan, and the params entries that changed since the
    snapshot before (``changes``), or all of them for a new plan (``full``)."""

    __slots__ = ("seq", "plan", "full", "changes", "prev", "topo_version", "change_version", "base_dir")
    seq: int
    plan: _Plan
    full: list | None
    changes: dict[int, tuple] | None
    prev: _Snapshot | None
    topo_version: int
    change_version: int
    base_dir: Path | None


_NONE: frozenset = frozenset()


class _States(Mapping):
    """The states an evaluation ends with, read-only: node id -> :class:`NodeState` (stale ones included).

    A view of the evaluator's per-node results, not a copy: a later evaluation
    shows through. ``dict(states)`` copies it.
    """

    __slots__ = ("_plan", "_slots", "_dirty", "_stale")

    def __init__(self, plan: _Plan | None, slots: list, dirty):
        self._plan, self._slots = plan, slots
        self._dirty = frozenset(dirty) if dirty else _NONE
        self._stale: set[int] | None = None

    def _stale_set(self) -> set[int]:
        st = self._stale
        if st is None:
            st = self._stale = _cone(self._plan.entries, self._dirty) if self._dirty else set()  # type: ignore[union-attr]
        return st

    def __getitem__(self, node_id: str) -> NodeState:
        plan = self._plan
        if plan is None:
            raise KeyError(node_id)
        i = plan.index[node_id]
        if self._dirty and i in self._stale_set():
            return plan.entries[i].stale
        return self._slots[i].state

    def __iter__(self):
        return iter(self._plan.ids if self._plan is not None else ())

    def __len__(self) -> int:
        return len(self._plan.ids) if self._plan is not None else 0

    def __contains__(self, node_id: object) -> bool:
        return self._plan is not None and node_id in self._plan.index

    def __repr__(self) -> str:
        return f"<states of {len(self)} nodes>"


def _cone(entries, start) -> set[int]:
    """``start`` and everything downstream of it."""
    seen = set(start)
    stack = list(seen)
    while stack:
        for j in entries[stack.pop()].succ:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return seen


class _Flag:
    """A request's own cancel flag: ``is_set`` and ``set`` like a ``threading.Event`` (nobody waits on it)."""

    __slots__ = ("_on",)

    def __init__(self):
        self._on = False

    def is_set(self) -> bool:
        return self._on

    def set(self) -> None:
        self._on = True


class _CancelBox:
    """The cancel event of every context of an evaluator: the running request's (set once per evaluation,
    not once per node); ``is_set`` and ``set`` like a ``threading.Event``."""

    __slots__ = ("current",)

    def __init__(self):
        self.current = None

    def is_set(self) -> bool:
        c = self.current
        return c is not None and c.is_set()

    def set(self) -> None:
        c = self.current
        if c is not None:
            c.set()


class _AnyEvent:
    """Set when any of its events is set (a request's own event and the caller's)."""

    __slots__ = ("events",)

    def __init__(self, *events):
        self.events = tuple(e for e in events if e is not None)

    @property
    def _on(self) -> bool:  # read between nodes, like a _Flag's
        return self.is_set()

    def is_set(self) -> bool:
        for e in self.events:
            if e.is_set():
                return True
        return False

    def set(self) -> None:
        self.events[0].set()


def _topological_order(graph) -> list[str]:
    """Node ids, dependencies first, ties broken by insertion order (the graph's own order)."""
    return graph.evaluation_order()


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
    options : EvalOptions, optional
        The evaluation's settings (default: ``EvalOptions()``); ``out_dir``,
        ``max_points`` and ``allow_outside_out`` given here override its fields.
    cache : Cache, optional
        Shared result cache (default: a private one with ``cache_budget`` bytes).
    out_dir : path, optional
        Where export nodes write (``NodeContext.output_path``).
    max_points : int, optional
        Size guard passed to every node (``NodeContext.check_size``).
    allow_outside_out : bool, optional
        Let exports write outside ``out_dir``.
    cache_budget : int, optional
        Budget in bytes of the private cache (default 2 GiB).
    ledger : PointLedger, optional
        Given by a subgraph instance to the evaluator of its file: the points
        its nodes hold count against one budget with every other instance's.

    Attributes
    ----------
    events : Events
        This evaluator's run events (:data:`RUN_EVENTS`).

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

    # slots: an evaluator's attributes are read at every node (a dict of more than 30 keys is not shared, and
    # its attributes are then looked up by hint)
    __slots__ = (
        "_absorbed", "_absorbed_snap", "_cancel_box", "_clock", "_computed_gone", "_cparams", "_ctx_version",
        "_dirty", "_executor", "_export_info", "_generation", "_key_counter", "_key_table", "_ledger", "_lock",
        "_nonce", "_noted", "_recheck", "_sig_table", "_options", "_own_ledger", "_params", "_pending", "_plan",
        "_queued", "_req_cancel", "_req_future", "_run_lock", "_runner", "_seq", "_slots", "_snap", "_stale_memo",
        "_states_view", "_view", "cache", "events", "graph", "last_cancelled", "__weakref__",
    )

    def __init__(
        self,
        graph,
        *,
        options: EvalOptions | None = None,
        cache: Cache | None = None,
        out_dir=None,
        max_points: int | None = None,
        allow_outside_out: bool | None = None,
        cache_budget: int | None = None,
        ledger: PointLedger | None = None,
    ):
        opts = options if options is not None else EvalOptions()
        given = {"out_dir": out_dir, "max_points": max_points, "allow_outside_out": allow_outside_out}
        given = {k: v for k, v in given.items() if v is not None}
        self._options = opts.replace(**given) if given else opts
        self.graph = graph
        self.events = Events(RUN_EVENTS)
        # inside a subgraph instance: the points of every instance of the outer evaluation add up
        self._own_ledger = ledger is None
        self._ledger = ledger if ledger is not None else PointLedger(self._options.max_points)
        self.cache = cache if cache is not None else (Cache(cache_budget) if cache_budget else Cache())
        self._computed_gone: dict[str, int] = {}  # compute() calls of nodes no longer in the plan
        self.last_cancelled = False
        self._lock = threading.Lock()  # the caller side: snapshots and requests
        self._ctx_version = 0
        self._run_lock = threading.Lock()
        self._runner: int | None = None  # thread id of the running evaluation
        self._snap: _Snapshot | None = None
        self._seq = 0
        # worker-side state (under _run_lock)
        self._cparams: list = []  # caller side: the params entries of the latest snapshot's plan
        self._plan: _Plan | None = None
        self._slots: list[_Slot] = []
        self._params: list = []  # worker side: the params entries of the adopted plan
        self._view: tuple = (None, [])
        self._absorbed = 0
        self._absorbed_snap: _Snapshot | None = None
        self._dirty: set[int] = set()  # nodes to visit: their own inputs changed, or never evaluated
        self._pending: dict = {}  # key -> (result, bytes) for the cache, stored when the evaluation ends
        self._queued: list[int] = []  # per node: the number of the evaluation that queued it last
        self._generation = 0  # the evaluations' numbers
        self._cancel_box = _CancelBox()  # every context's cancel event: the running request's
        self._noted: list = []  # every context's note that it warned or wrote a file (emptied per evaluation)
        self._key_table: dict = {}  # the cache's signature table and key counter, per evaluation
        self._key_counter: Any = itertools.count()
        # the signature table the slots' signatures were interned in (None: a new plan since); while it is the
        # cache's, a signature new to it is no slot's signature (the table is never emptied, only replaced)
        self._sig_table: dict | None = None
        self._recheck = True  # this evaluation compares new signatures with the slots' too
        self._states_view: _States | None = None  # the states view handed out last
        self._stale_memo: tuple = (frozenset(), set())
        self._export_info: dict[str, tuple] = {}
        self._nonce = itertools.count()
        self._clock = 0.0  # the last clock read of the running evaluation: where the next compute's time starts
        # requests
        self._executor: ThreadPoolExecutor | None = None
        self._req_cancel: _Flag | None = None
        self._req_future: Future | None = None

    # -- settings passed to every NodeContext --------------------------------------------------
    @property
    def options(self) -> EvalOptions:
        """The evaluation's settings (assign a new :class:`EvalOptions` to change them)."""
        return self._options

    @options.setter
    def options(self, value: EvalOptions) -> None:
        if not isinstance(value, EvalOptions):
            raise TypeError(f"options must be EvalOptions, got {type(value).__name__}")
        if value != self._options:
            self._options = value
            with self._lock:  # the next snapshot plans again with new contexts (and keys)
                self._ctx_version += 1

    @property
    def out_dir(self) -> Path | None:
        return self._options.out_dir

    @out_dir.setter
    def out_dir(self, value) -> None:
        self.options = self._options.replace(out_dir=Path(value) if value is not None else None)

    @property
    def max_points(self) -> int:
        return self._options.max_points

    @max_points.setter
    def max_points(self, value: int) -> None:
        self.options = self._options.replace(max_points=int(value))

    @property
    def allow_outside_out(self) -> bool:
        return self._options.allow_outside_out

    @allow_outside_out.setter
    def allow_outside_out(self, value: bool) -> None:
        self.options = self._options.replace(allow_outside_out=bool(value))

    # -- snapshots (caller's thread) ---------------------------------------------------------------
    def _snapshot(self) -> _Snapshot:
        with self._lock:
            return self._snapshot_locked()

    def _snapshot_locked(self) -> _Snapshot:
        """The graph as it is now: the snapshot before when nothing changed; with the same plan and only the
        changed nodes' params entries read again when only params changed (the topology version, base
        directory and contexts are the plan's); a new plan otherwise."""
        g = self.graph
        s = self._snap
        topo, base_dir = g.topology_version, g.base_dir
        same_plan = (s is not None and s.topo_version == topo and s.base_dir == base_dir
                     and s.plan.ctx_version == self._ctx_version)
        if same_plan and s.change_version == g.change_version:  # type: ignore[union-attr]
            return s  # type: ignore[return-value]
        if s is None:  # dirty: the ids of the nodes whose params or bypass changed (None: any node)
            now, dirty = g.change_version, None
        else:
            now, dirty = g.changes_since(s.change_version)
        nodes = g._nodes
        n = _Snapshot()
        if not same_plan:
            plan = _Plan(g, self)
            old = {} if s is None else dict(zip(s.plan.ids, self._cparams))
            params = []
            for nid in plan.ids:
                pe = old.get(nid) if (dirty is not None and nid not in dirty) else None
                params.append(pe if pe is not None else _param_entry(nodes[nid]))
            self._cparams = params
            n.full, n.changes = list(params), None
        else:
            plan = s.plan  # type: ignore[union-attr]
            changes = {}
            params = self._cparams
            index = plan.index
            for nid in (dirty if dirty is not None else plan.ids):
                i = index.get(nid)
                inst = nodes.get(nid)
                if i is not None and inst is not None:
                    params[i] = changes[i] = _param_entry(inst)
            n.full, n.changes = None, changes
        self._seq += 1
        n.seq, n.plan, n.prev = self._seq, plan, s
        n.topo_version, n.change_version, n.base_dir = topo, now, base_dir
        self._snap = n
        return n

    # -- worker side ---------------------------------------------------------------------------------
    def _absorb(self, snap: _Snapshot) -> bool:
        """Bring the per-node results up to ``snap``; False if ``snap`` is older than what we hold.

        The nodes whose params entries changed become dirty (nothing else: their
        downstream is visited only if their outputs change)."""
        if snap.seq <= self._absorbed:
            return snap.seq == self._absorbed
        prev = snap.prev
        if snap.full is None and prev is not None and prev.seq == self._absorbed and snap.plan is self._plan:
            params, dirty = self._params, self._dirty  # the common case: one edit since the last evaluation
            entries, slots = snap.plan.entries, self._slots
            for i, pe in snap.changes.items():  # type: ignore[union-attr]
                params[i] = pe
                dirty.add(i)
                self._step(entries[i], slots[i], pe)  # the node's step for its new entry
            self._absorbed, self._absorbed_snap = snap.seq, snap
            snap.prev = None
            return True
        chain = []
        s: _Snapshot | None = snap
        while s is not None and s.seq > self._absorbed:
            chain.append(s)
            if s.full is not None:
                break
            s = s.prev
        chain.reverse()
        start = next((k for k in range(len(chain) - 1, -1, -1) if chain[k].full is not None), None)
        if start is not None:
            self._adopt(chain[start].plan, chain[start].full)  # type: ignore[arg-type]
            chain = chain[start + 1:]
        elif snap.plan is not self._plan or s is None and self._absorbed:  # pragma: no cover - a broken chain
            raise RuntimeError("evaluator snapshots out of order")
        params, dirty = self._params, self._dirty
        entries, slots = self._entries, self._slots
        for c in chain:
            for i, pe in c.changes.items():  # type: ignore[union-attr]
                params[i] = pe
                dirty.add(i)
                self._step(entries[i], slots[i], pe)
        self._absorbed = snap.seq
        self._absorbed_snap = snap
        snap.prev = None
        return True

    def _adopt(self, plan: _Plan, params: list) -> None:
        old, old_slots = self._plan, self._slots
        by_id = dict(zip(old.ids, old_slots)) if old is not None else {}
        slots = []
        for e in plan.entries:
            s = by_id.pop(e.id, None)
            if s is None:
                s = _Slot(e.stale)
            else:
                s.stale, s.made, s.step = e.stale, None, (None, False)  # a new plan: type keys may differ
            slots.append(s)
        for e, s in zip(plan.entries, slots):
            s.succ = e.succ
            s.ins = tuple((name, slots[si], sp, conv, si, fin) for name, si, sp, conv, fin in e.links)
        for nid, s in by_id.items():  # nodes that are gone: keep their compute counts
            if s.computed:
                self._computed_gone[nid] = self._computed_gone.get(nid, 0) + s.computed
        self._plan = plan
        self._slots = slots
        self._params = list(params)
        for e, s, pe in zip(plan.entries, slots, self._params):  # every node's step for this plan
            self._step(e, s, pe)
        self._view = (plan, slots)  # read together by values() on other threads
        self._queued = [0] * len(slots)
        self._dirty = set(range(len(slots)))
        self._export_info = {k: v for k, v in self._export_info.items() if k in plan.index}
        self._sig_table = None  # the next evaluation compares every signature with its slot's

    @property
    def _entries(self) -> list[_Entry]:
        plan = self._plan
        assert plan is not None, "no plan adopted yet"
        return plan.entries

    def _export_fresh(self, e: _Entry) -> bool:
        info = self._export_info.get(e.id)
        if info is None or info[0] != self.out_dir:
            return False
        return all(p.exists() for p in info[1])

    def _view_states(self) -> _States:
        """The states view (the one handed out before when the plan is the same and no node is dirty)."""
        v = self._states_view
        dirty = self._dirty
        if v is not None and not dirty and not v._dirty and v._plan is self._plan and v._slots is self._slots:
            return v
        v = self._states_view = _States(self._plan, self._slots, dirty)
        return v

    def _run(self, snap: _Snapshot, targets, run_exports: bool, cancel) -> Mapping[str, NodeState]:
        # (evaluate() and submit()'s worker check that this is no re-entry); acquire and release rather than
        # ``with``, which costs three times as much on these per-evaluation locks
        lock = self._run_lock
        lock.acquire()
        try:
            self._runner = threading.get_ident()
            if not self._absorb(snap) and self._absorbed_snap is not None:
                # a later snapshot was absorbed meanwhile (state() after an edit): evaluate that one
                snap = self._absorbed_snap
            if cancel is not None and cancel._on:  # (a _Flag or an _AnyEvent)
                self.last_cancelled = True
                return self._view_states()
            return self._evaluate_locked(snap, targets, run_exports, cancel)
        finally:
            self._runner = None
            lock.release()

    def _evaluate_locked(self, snap: _Snapshot, targets, run_exports: bool, cancel) -> Mapping[str, NodeState]:
        """Visit the dirty nodes the targets need, in topological order (indices are that order), and the
        successors of every node whose outputs (or failure) changed: the rest keep their results."""
        plan = snap.plan
        entries, slots = plan.entries, self._slots
        need_t, need_s, work = plan.needed(targets, run_exports)
        ledger, opts = self._ledger, self._options
        if self._own_ledger and (ledger.total or ledger.limit != opts.max_points):
            ledger.reset(opts.max_points)
        over = None
        if work > opts.max_nodes:  # a subgraph fan-out: refused by name, before any work
            over = self._over_budgets(entries, need_t, work)
        dirty = self._dirty
        for i in plan.uncacheable:
            if i in need_s:
                dirty.add(i)
        if run_exports:
            for i in plan.exports:
                if i in need_s and i not in dirty and not self._export_fresh(entries[i]):
                    dirty.add(i)
        every = len(need_t) == len(entries)  # nothing outside the targets' needs: no membership tests
        nxt = -1  # the next node when it is smaller than every queued one (a chain needs no heap)
        heap: list[int]
        if not dirty:
            heap = []
        elif len(dirty) == 1:  # one edit: no sort, no heap
            heap = []
            for i in dirty:
                if every or i in need_s:
                    nxt = i
        elif every:
            heap = sorted(dirty)
        elif len(dirty) * 4 < len(need_t):
            heap = sorted(dirty.intersection(need_s))
        else:
            heap = list(filter(dirty.__contains__, need_t))  # (need_t is sorted; no closure over ``dirty``)
        queued = self._queued  # a mark per node: the evaluation's number when it is queued (never cleared)
        gen = self._generation = self._generation + 1
        initial = (nxt,) if nxt >= 0 else tuple(heap)  # the dirty nodes visited: no longer dirty after
        for i in initial:
            queued[i] = gen
        events = self.events
        listening = events.any_listeners()  # no payloads built when nobody listens
        emit_state = listening and events.has_listeners("node_state")
        emit_prog = listening and events.has_listeners("progress")
        emit = emit_state or emit_prog
        if listening and events.has_listeners("evaluation_started"):
            events.emit("evaluation_started", targets=list(targets) if targets is not None else None)
        self._cancel_box.current = cancel  # what every context's check_cancelled reads
        cache = self.cache
        # the cache's signature table and key counter, read by _run_node (Cache.key_table: one hash a key)
        table, counter = cache.key_table()
        self._key_table, self._key_counter = table, counter
        self._recheck = table is not self._sig_table
        self._sig_table = table
        pending = self._pending  # results for the cache by key, stored together at the end
        noted = self._noted  # the contexts that warned or wrote (NodeContext.warn, output_path)
        done = 0
        cancelled = False
        i, r = -1, _SAME
        self._clock = _perf()
        changed = _CHANGED
        run = self._run_node
        try:
            while True:
                if nxt >= 0:
                    i = nxt
                    nxt = -1
                elif heap:
                    i = _heappop(heap)
                else:
                    break
                if cancel._on:  # between nodes
                    cancelled = True
                    nxt = i  # still to do
                    break
                s = slots[i]
                if over is None or i not in over:  # every node runs through _run_node, with its step
                    r = run(s)
                else:
                    r = self._settle(s, _ERR, (over[i],), entries[i].id)
                if r == changed:
                    for j in s.succ:  # what this node gives changed: its successors look again
                        if queued[j] != gen:
                            if every or j in need_s:
                                queued[j] = gen
                                if nxt < 0 and (not heap or j < heap[0]):
                                    nxt = j
                                elif nxt >= 0 and j < nxt:
                                    _heappush(heap, nxt)
                                    nxt = j
                                else:
                                    _heappush(heap, j)
                            else:
                                dirty.add(j)
                elif r == 0:  # _CANCELLED: cancelled inside its compute
                    cancelled = True
                    break
                if emit:  # observers see each node's state as it is settled
                    dirty.discard(i)
                    done += 1
                    nid = entries[i].id
                    if emit_state:
                        events.emit("node_state", node_id=nid, state=s.state)
                    if emit_prog:
                        events.emit("progress", done=done, total=done + len(heap) + (nxt >= 0), node_id=nid)
                    self._clock = _perf()  # the observers' time is no node's
        finally:
            noted.clear()
            if pending:
                cache.put_many(pending)
                pending.clear()
            cache.trim_keys()
            dirty.difference_update(initial)
        if cancelled:
            dirty.update(heap)  # the nodes queued behind the cancel are still to do
            if nxt >= 0:
                dirty.add(nxt)
            if not r:
                dirty.add(i)  # cancelled inside its compute: still to do
        elif not dirty:
            dirty.clear()  # an emptied set keeps its table: iterating it would cost what it once held
        self.last_cancelled = cancelled
        result = self._view_states()
        if listening and events.has_listeners("evaluation_finished"):
            events.emit("evaluation_finished", states=result)
        return result

    def _run_node(self, s: _Slot) -> int:
        """Bring a node up to date: every node of every evaluation mode (plain, bypassed, uncacheable,
        export, blocked, failed) runs through here, the common one included, with its step (``s.step``, made
        by :meth:`_step`).

        Returns ``_CANCELLED`` (0: cancelled inside its compute), ``_SAME`` when
        what it gives its successors (output key, failure) is what it gave
        before, ``_CHANGED`` otherwise.

        In order: the node's own static error; an upstream node that failed
        (blocked); the result it holds, when its signature (type key, params
        key, bypass and the output keys of its sources) is the one that result
        was made from; the shared cache under the signature's key; otherwise
        gather the inputs (a linked value a param refuses is an error) and
        bypass or compute. A computed result equal to the previous one keeps
        its output key (early cutoff); a node without successors has nothing to
        cut off, so it is not compared.

        A slot holds an output key only while it succeeds (``code <= _WARN``): a
        source without one has failed, is blocked or was never evaluated. The
        step's items are read one by one as needed (an unpacking would touch
        every object in it).
        """
        step = s.step
        src = step[4]
        sig: Any
        if src is not None:  # one link and no static error (the common node)
            sk = src.out_key
            if sk is None:
                return self._blocked(s, step[14], src)
            sig = (step[3], sk)
        else:
            sig, hit = self._signature(s, step)
            if hit is not None:  # its own fault, or blocked: settled
                return hit
        shared = step[18]  # into the shared cache: 2 its signature interned, 1 its head the key; 0 not shared
        if shared == 2:
            k = self._key_table.setdefault(sig, new := next(self._key_counter))  # Cache.key_table: one hash of it
            if k != new or self._recheck:  # a signature known before (one new to the table is no slot's)
                if sig == s.sig:  # the result it holds is still good (a shared node is reusable, no export)
                    return self._reuse(s)
                if k != new and (hit := self.cache.entry(k, self._pending)) is not None:
                    return self._hit(s, k, sig, hit)  # from the cache, or computed earlier in this evaluation
        elif sig == s.sig and step[13].reusable and (not step[13].is_export or self._export_fresh(step[13])):
            return self._reuse(s)  # (a slot that never ran has no signature)
        elif shared:
            k = sig
            if (hit := self.cache.entry(k, self._pending)) is not None:
                return self._hit(s, k, sig, hit)
        elif step[13].uncacheable:
            k = -1 - next(self._nonce)  # never equal to another key: its result is never looked up
        else:
            k = self.cache.key(sig) if sig is not step[3] else sig
        if step[1]:
            # one link, no defaults, not bypassed: its value alone is gathered, and compute is called through
            # the step's :func:`_caller` by keyword (no dict of values)
            try:
                v = src.outs[step[5]]  # a source that passed has outputs
            except KeyError:
                return self._no_value(s, step[14], step[5])
            if (type(v) is not step[6] or v - v != 0.0) and step[7] is not None:
                # not a finite float an unbounded float param takes as it is: validated (or cast)
                try:
                    v = step[7](v)
                except Exception as exc:
                    return self._refused(s, step[14], step[5], exc, step[13].id, k, sig)
        else:
            v = self._gather(s, step, k, sig)  # its values, called with ** (:func:`_call_values`)
            if not isinstance(v, dict):  # a link without a value, a value refused, or bypassed: settled
                return v
        # compute (the context's warnings and files written are emptied after they are read); one clock read
        # a node: its time runs from the previous read (the end of the node before, or the evaluation's start:
        # the engine's few microseconds between them count to it), so its validation counts as well
        try:
            res = step[8](step[9], step[12], v, step[10])  # (the context: step[12])
        except Cancelled:
            step[12].warnings, step[12].written = [], []
            return _CANCELLED
        except NodeError as exc:
            return self._failed(step[13], s, str(exc) or type(exc).__name__, k, sig)
        except Exception as exc:
            log.debug("node %s raised", step[13].id, exc_info=True)
            return self._failed(step[13], s, f"{type(exc).__name__}: {exc}", k, sig)
        dt = (t1 := _perf()) - self._clock
        self._clock = t1
        # the node's success, its outputs checked; the previous output key for equal outputs (early cutoff),
        # compared only when some node reads it: a node without successors has nothing to cut off (a link
        # added later finds a fresh key: a miss, never wrong)
        s.computed += 1
        ok = s.out_key
        out1 = step[11]
        if out1 is not None:  # one output (the common case): its value read once
            if type(res) is not dict or len(res) != 1:
                return self._failed(step[13], s, _bad_result(res, step[13].out_names), k, sig, dt)
            try:
                v = res[out1]
            except KeyError:
                return self._failed(step[13], s, _bad_result(res, step[13].out_names), k, sig, dt)
            if type(v) is float:  # the common scalar (its size: never a superseding one)
                nb = 96
                if ok is None or not step[19]:
                    out_key = k
                else:
                    # equal dicts first (one comparison; outputs that cannot be compared so are not equal), then
                    # exactly (as _same): the same object, or a float of the same sign (NaN never equal)
                    old = s.outs  # a dict whenever the slot holds an output key
                    try:
                        out_key = ok if res == old and (
                            (o := old[out1]) is v
                            or type(o) is float and (v != 0.0 or math.copysign(1.0, v) == math.copysign(1.0, o))) else k
                    except Exception:  # outputs that cannot be compared so are not equal
                        out_key = k
            else:
                nb = (96 if type(v) in _SCALARS else 64 + sizeof(v)) if shared else 0
                if nb >= SUPERSEDED_BYTES:
                    self._superseding(s, k, dt)
                if ok is None or not step[19]:
                    out_key = k
                elif len(old := s.outs) == 1:  # type: ignore[arg-type]
                    out_key = ok if _same(v, old.get(out1, _MISSING)) else k  # type: ignore[union-attr]
                else:
                    out_key = _out_key(s, k, res)
        else:
            if type(res) is not dict or res.keys() != step[13].out_set:
                return self._failed(step[13], s, _bad_result(res, step[13].out_names), k, sig, dt)
            nb = _nbytes(res) if shared else 0
            if nb >= SUPERSEDED_BYTES:
                self._superseding(s, k, dt)
            out_key = k if ok is None or not step[19] else _out_key(s, k, res)
        if not shared and step[13].is_export:  # the files it wrote, before its context is emptied
            self._export_info[step[13].id] = (self.out_dir, tuple(step[12].written))
        if self._noted:  # some context warned or wrote a file (NodeContext.warn, output_path): maybe this one
            warns = self._notes(step[12])
            s.code = _WARN if warns else _OK
        else:
            warns = ()
            s.code = 0  # _OK
        if shared:  # into the cache when the evaluation ends
            self._pending[k] = (res, warns, out_key, nb)
        # one store a line: a multiple assignment of more than three builds and unpacks a tuple
        s.msgs = warns
        s.time = dt  # (not from the cache)
        s.key = k  # (the state made before, and the root of a failure before: see _Slot.made and root)
        s.out_key = out_key
        s.outs = res
        s.sig = sig
        # a success: changed when its output key did (a failure before had none)
        return _SAME if out_key == ok else _CHANGED

    def _hit(self, s: _Slot, k, sig: Any, hit: tuple) -> int:
        """The node's result from the cache entry ``hit`` (stored, or computed earlier in this evaluation)."""
        return self._settle(s, _WARN if hit[1] else _OK, hit[1], None, k, hit[2], hit[0], sig, 0.0, True)

    def _notes(self, ctx: NodeContext) -> tuple:
        """The warnings a computed node's context noted (then emptied, with its files written: read already)."""
        self._noted.clear()
        warns: tuple = ()
        if ctx.warnings:
            warns = tuple(ctx.warnings)
            ctx.warnings = []
        if ctx.written:
            ctx.written = []
        return warns

    def _signature(self, s: _Slot, step: tuple) -> tuple:
        """``(signature, None)`` of a node without exactly one link, or ``(None, result)`` when it stops at
        its own static error or is blocked by a source."""
        err = step[17]
        if err is not None:  # its own fault first: a missing type, an unlinked input
            return None, self._settle(s, _ERR, (err,), step[13].id)
        ins = s.ins
        if not ins:
            return step[3], None  # the head is the whole signature: its key is the result's key
        for _, src, _, _, si, _ in ins:
            if src.out_key is None:
                return None, self._blocked(s, si, src)
        return (step[3], *[i[1].out_key for i in ins]), None

    def _gather(self, s: _Slot, step: tuple, k, sig: Any) -> dict | int:
        """The values a node without a caller computes with (its params, linked values, defaults), or what it
        settled with: a link without a value, a linked value refused, or bypassed (its outputs passed on)."""
        # (name, source slot, source port, validate or cast, source index, fin) per link
        values = step[15].copy()
        for name, src, sp, conv, si, fin in s.ins:
            v = src.outs.get(sp, _MISSING)  # a source that passed has outputs
            if v is _MISSING:
                return self._no_value(s, si, sp)
            if conv is not None and not (fin and type(v) is float and v - v == 0.0):  # v - v == 0.0: finite
                try:
                    v = conv(v)
                except Exception as exc:
                    return self._refused(s, si, sp, exc, step[13].id, k, sig)
            values[name] = v
        e = step[13]
        if e.defaults:
            values.update(e.defaults)
        if not step[16]:
            return values
        if e.bypass_map is None:
            e.bypass_map = _bypass_map(e.sig)
        res = {o: values[n] for o, n in e.bypass_map if n is not None and n in values}
        msgs = ("bypassed",) + tuple(f"bypassed: no input passes a value to output {o!r}"
                                     for o in e.out_names if o not in res)
        return self._settle(s, _OK, msgs, None, k, _out_key(s, k, res), res, sig)

    def _superseding(self, s: _Slot, k, dt: float) -> None:
        """A large result under ``k``, computed in ``dt``: it replaces the slot's result before if quick."""
        if dt <= SUPERSEDED_SECONDS and s.key is not None and s.key != k:
            self._supersede(s.key)

    def _supersede(self, old: Any) -> None:
        """Forget the result a node's new large and quick one replaces (see :data:`SUPERSEDED_BYTES`)."""
        self._pending.pop(old, None)
        self.cache.discard(old)

    def _no_value(self, s: _Slot, si: int, sp: str) -> int:
        """A bypassed source that passes no value to the linked output: the node is blocked by it."""
        src_id = self._entries[si].id
        msg = f"upstream node {src_id!r} is bypassed and passes no value to output {sp!r}"
        return self._settle(s, _BLOCKED, (msg,), src_id)

    def _refused(self, s: _Slot, si: int, sp: str, exc: Exception, node_id: str, k, sig: Any) -> int:
        """A linked value its param refuses (or cannot cast): the node's error, naming the source port."""
        return self._settle(s, _ERR, (f"linked value from {self._entries[si].id}.{sp}: {exc}",), node_id, k, sig=sig)

    def _step(self, e: _Entry, s: _Slot, pe: tuple) -> tuple:
        """The node's step for params entry ``pe``: what :meth:`_run_node` reads of ``pe`` and the plan, worked
        out once per params entry and plan, in one flat tuple (fewer objects touched per node)::

            (params entry, whether compute is called by keyword with the one linked value, successors, head
             key, the one link's source slot (a node with one link and no static error; else None), source
             port, the type it passes as it is when finite (:func:`_passes`), validate or cast, caller
             (:func:`_caller`, or :func:`_call_values`: compute called with ** of the values), compute,
             params' values (for the keyword caller), output (when it is one), context, plan entry, source
             index, params, bypass, static error, shared (2: into the shared cache under its interned
             signature, 1: under its head key (no links), 0: not shared), whether it has successors)

        The head is the cache's key of the type key with the params key and bypass. Made when the params
        entry or the plan changes (:meth:`_absorb`, :meth:`_adopt`): the loop reads it as it is."""
        params, pkey, bypass = pe
        head = self.cache.head_key((e.type_key, pkey, bypass))
        step: tuple
        old = s.step
        kept = e.caller
        if old[1] and old[13] is e and not bypass and kept[0] == tuple(params):  # type: ignore[index]
            # a node of this plan called through its caller, whose params' values changed, not their names:
            # its step before with the new entry, head and values (that step set ``e.caller``, so it is known;
            # the items are copied one by one: slicing and joining tuples costs more)
            s.step = step = (pe, True, old[2], head, old[4], old[5], old[6], old[7], old[8], old[9],
                             tuple(params.values()), old[11], old[12], e, old[14], params, False, None, old[18],
                             old[19])
            return step
        err = e.static_error if not bypass else None
        ins = s.ins
        one = ins[0] if len(ins) == 1 and err is None else None
        call = None
        if one is not None and not bypass and not e.defaults:
            # one link, no defaults: compute is called through a caller, kept with the plan entry for the
            # names it was made for (the params' names rarely change)
            names = tuple(params)
            if kept is not None and kept[0] == names:
                call = kept[1]
            else:
                name = one[0]
                link, full = (names.index(name), names) if name in params else (len(names), (*names, name))
                call = _caller(full, link)
                e.caller = (names, call)
        shared = (2 if ins else 1) if e.shared else 0
        cut = bool(e.succ)  # outputs compared with the previous ones (early cutoff) only when some node reads them
        if one is None:
            s.step = step = (pe, False, e.succ, head, None, None, False, None, _call_values, e.compute, None, e.out1,
                             e.ctx, e, -1, params, bypass, err, shared, cut)
        elif call is None:
            s.step = step = (pe, False, e.succ, head, one[1], one[2], _passes(one[5]), one[3], _call_values,
                             e.compute, None, e.out1, e.ctx, e, one[4], params, bypass, None, shared, cut)
        else:
            s.step = step = (pe, True, e.succ, head, one[1], one[2], _passes(one[5]), one[3], call, e.compute,
                             tuple(params.values()), e.out1, e.ctx, e, one[4], params, False, None, shared, cut)
        return step

    def _failed(self, e: _Entry, s: _Slot, err: str, k, sig: Any, dt: float | None = None) -> int:
        """A computed node failed (``dt``: its time when it returned, else from the clock's last read on)."""
        if dt is None:
            t1 = _perf()
            dt, self._clock = t1 - self._clock, t1
        s.computed += 1
        e.ctx.warnings, e.ctx.written = [], []
        return self._settle(s, _ERR, (err,), e.id, k, sig=sig, time=dt)

    def _over_budgets(self, entries: list, need_t: tuple, work: int) -> dict:
        """The over-budget error of each node of ``need_t`` that runs a subgraph (several nodes)."""
        return {i: self._over_budget(entries[i], work) for i in need_t if entries[i].size > 1}

    def _over_budget(self, e: _Entry, work: int) -> str:
        return (f"this evaluation would run {work:,} nodes counting those inside subgraphs ({e.id!r} alone "
                f"{e.size:,}), over the budget of {self._options.max_nodes:,} (raise it with --max-nodes)")

    def _blocked(self, s: _Slot, si: int, src: _Slot) -> int:
        if src.code == _STALE:
            root = self._entries[si].id
            return self._settle(s, _BLOCKED, (f"upstream node {root!r} was not evaluated",), root)
        return self._settle(s, _BLOCKED, (f"upstream node {src.root!r} failed",), src.root)

    def _settle(self, s: _Slot, code: int, msgs: tuple, root: str | None, key: int | None = None, out_key=None,
                outs: dict | None = None, sig: Any = None, time: float = 0.0, cached: bool = False) -> int:
        """Set the slot's result; ``_CHANGED`` when its output key, failed root or failure changed.

        The clock is read again: the next computed node's time starts here, not before this node's work."""
        self._clock = _perf()
        failed = s.code > _WARN  # (a slot's root counts only while it has failed)
        r = (_CHANGED if out_key != s.out_key or root != (s.root if failed else None) or (code > _WARN) is not failed
             else _SAME)
        s.code = code
        s.msgs = msgs
        s.time = None if cached else time
        s.made = None
        s.root = root
        s.key = key
        s.out_key = out_key
        s.outs = outs
        s.sig = sig
        return r

    def _reuse(self, s: _Slot) -> int:
        """The result the node holds is still good: as a cache hit (no time spent)."""
        self._clock = _perf()
        if s.code <= _WARN and s.time is not None:
            s.time = s.made = None
        return _SAME

    @property
    def compute_count(self) -> int:
        """How many compute() calls finished (cache hits, reuse and cancelled calls excluded)."""
        return sum(self._computed_gone.values()) + sum(s.computed for s in self._slots)

    @property
    def compute_counts(self) -> dict[str, int]:
        """compute() calls per node id (nodes never computed are absent)."""
        out = dict(self._computed_gone)
        plan, slots = self._view
        if plan is not None:
            for nid, s in zip(plan.ids, slots):
                if s.computed:
                    out[nid] = out.get(nid, 0) + s.computed
        return out

    # -- public API ------------------------------------------------------------------------------------
    def evaluate(
        self,
        targets: Iterable[str] | None = None,
        *,
        run_exports: bool | None = None,
        cancel_event: threading.Event | None = None,
    ) -> Mapping[str, NodeState]:
        """Evaluate ``targets`` (node ids; None = every node) and return every node's state.

        Only the targets' ancestors are computed, and of those only the ones
        changed since the last evaluation, and below them only what their
        changed outputs reach. Exports run only when ``run_exports`` is True.
        Supersedes a running :meth:`submit`. The states are a read-only view
        (``dict(states)`` copies them).
        """
        if self._runner == threading.get_ident():
            raise RuntimeError("evaluate() was called from inside an evaluation (an event callback or a compute)")
        if targets is not None:
            targets = self._check_targets(targets)
        snap, own = self._new_request()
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
        snap, own = self._new_request()
        cancel = _AnyEvent(own, cancel_event) if cancel_event is not None else own
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hyparflow-eval")
        fut = self._executor.submit(self._run, snap, targets, bool(run_exports), cancel)
        with self._lock:
            self._req_future = fut
        return fut

    def _check_targets(self, targets):
        targets = _norm_targets(targets)
        if targets is not None:
            for t in targets:
                if t not in self.graph:
                    self.graph.node(t)  # KeyError naming close ids
        return targets

    def _new_request(self) -> tuple[_Snapshot, _Flag]:
        """A snapshot of the graph and a new request's cancel flag (one lock for both); cancels the older request."""
        ev = _Flag()
        lock = self._lock
        lock.acquire()
        try:
            snap = self._snapshot_locked()
            old, oldf = self._req_cancel, self._req_future
            self._req_cancel, self._req_future = ev, None
        finally:
            lock.release()
        if old is not None:
            old.set()
        if oldf is not None:
            oldf.cancel()
        return snap, ev

    def cancel(self) -> None:
        """Cancel the running or queued request, if any."""
        with self._lock:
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
        them again (a "recompute" after files they read changed), and their downstream when the
        results differ.

        Their entries leave the cache too; waits for a running evaluation to finish its node.
        """
        if self._runner == threading.get_ident():
            raise RuntimeError("invalidate() was called from inside an evaluation")
        snap = self._snapshot()
        with self._run_lock:
            self._absorb(snap)
            plan = self._plan
            assert plan is not None
            ids = plan.ids if node_ids is None else [node_ids] if isinstance(node_ids, str) else list(node_ids)
            for nid in ids:
                i = plan.index.get(nid)
                if i is None:
                    raise KeyError(f"no node {nid!r}")
                slot = self._slots[i]
                if slot.key is not None:
                    self.cache.discard(slot.key)
                slot.sig = None  # computed again; its outputs stay to compare with (early cutoff)
                self._dirty.add(i)

    def _refresh(self) -> None:
        snap = self._snapshot()
        if self._run_lock.acquire(blocking=False):
            try:
                self._absorb(snap)
            finally:
                self._run_lock.release()

    def _stale_set(self) -> set[int]:
        """The dirty nodes and their downstream (worked out when asked, then kept while they stay dirty)."""
        dirty = frozenset(self._dirty)
        memo = self._stale_memo
        if memo[0] != dirty:
            plan = self._plan
            memo = self._stale_memo = (dirty, _cone(plan.entries, dirty) if plan is not None and dirty else set())
        return memo[1]

    def state(self, node_id: str) -> NodeState:
        """The node's state: ``stale`` before its first evaluation and after an upstream change."""
        self._refresh()
        plan, slots = self._view
        i = plan.index.get(node_id) if plan is not None else None
        if i is None:
            raise KeyError(f"no node {node_id!r}")
        if self._dirty and i in self._stale_set():
            return plan.entries[i].stale
        return slots[i].state

    def states(self) -> dict[str, NodeState]:
        """Every node's current state (a copy)."""
        self._refresh()
        return dict(self._view_states())

    def values(self, node_id: str) -> dict[str, Any]:
        """The outputs of ``node_id`` from its last successful evaluation (may be stale: see :meth:`state`)."""
        plan, slots = self._view
        i = plan.index.get(node_id) if plan is not None else None
        res = slots[i].outs if i is not None else None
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


def _out_key(s: _Slot, k: int, res: dict):
    """``k``, or the previous output key when the outputs did not change (early cutoff)."""
    old = s.outs
    if old is None or s.out_key is None or len(old) != len(res):
        return k
    for name, v in res.items():
        o = old.get(name, _MISSING)
        if v is o:
            continue
        if type(v) is float and type(o) is float:  # the common scalar, inline
            if v != o or (v == 0.0 and math.copysign(1.0, v) != math.copysign(1.0, o)):
                return k
        elif not _same(v, o):
            return k
    return s.out_key


def _nbytes(res: dict) -> int:
    """The size for the cache of a result of several outputs."""
    nb = 64
    for x in res.values():
        nb += 32 if type(x) in _SCALARS else sizeof(x)
    return nb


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
