"""The ``graph.subgraph`` node: another graph file used as one node.

The included file's declared ``inputs`` (graph input name -> ``node.param``)
become this node's params — and so its linkable inputs, since every param is
a port — with the inner param's kind, range and current value as default; its
``outputs`` (name -> ``node.port``) become this node's outputs with the inner
port types. The ports are therefore per instance: :meth:`Subgraph.signature`
computes them from the ``path`` param, and the graph asks again when ``path``
changes.

``path`` is relative to the including graph's folder (``Graph.base_dir``).
A file that includes itself, directly or through other files, is refused: the
node's error names the chain (``a.json -> b.json -> a.json``). The inner graph
is evaluated by its own :class:`~graph_engine.evaluate.Evaluator` sharing the
outer cache, so a subgraph used twice with the same inputs computes once.

Each instance's cache keys include a hash of the file's text and of the files
it includes in turn (the signature token); after editing an included file, at
any depth, ``Graph.refresh_signatures()`` picks the change up (loading the
outer file again does too).

The node type is a pack like any other: :func:`register` adds it to a
registry (the entry point ``graph`` of ``hyparflow.nodes``, which every
:class:`~graph_engine.registry.Registry` loads), and the file loader it reads
included files with is passed in as ``Subgraph.loads``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import stat
import threading
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from .evaluate import Evaluator, NodeState
from .fileformat import MAX_FILE_BYTES, loads
from .names import endpoint, endpoint_node
from .node import Node, NodeContext, NodeError, Out, Param, PointLedger
from .registry import default_registry

__all__ = ["Subgraph", "SubgraphError", "register", "MAX_NESTING"]

MAX_NESTING = 32
"""Deepest chain of subgraphs including subgraphs (a graph file needs a few)."""

_CYCLE = " includes itself: "  # how a cycle error reads; nested files pass it up as is
_TOO_DEEP = " nests subgraphs more than "  # likewise for the nesting limit
_PASS_UP = (_CYCLE, _TOO_DEEP)
_local = threading.local()
_cache_lock = threading.Lock()
_loaded: dict = {}  # (resolved path, id(registry)) -> (graph, token, ((file, stat), ...) it was read from)
_by_token: dict = {}  # (token, id(registry)) -> graph: the version an instance's ports were read from
_counts: dict = {}  # (token, id(registry)) -> how many nodes an instance runs, nested ones included
_LOADED_MAX = 64


class SubgraphError(NodeError):
    """The included graph file is missing, invalid, or includes itself."""


def _resolve(path: str, base_dir: Path | None) -> Path:
    p = Path(path)
    if not p.is_absolute():
        p = (Path(base_dir) if base_dir is not None else Path.cwd()) / p
    return p.resolve()


def _stat_sig(path: Path):
    """What tells a changed file apart: (mtime, size, kind), or None when it is missing."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size, stat.S_IFMT(st.st_mode)


def _note_dep(path: Path, sig) -> None:
    acc = getattr(_local, "deps", None)
    if acc is not None:
        acc[path] = sig


def _load(path: str, base_dir: Path | None, registry, loader: Callable):
    """The included graph (shared: copy before editing) and its content token.

    The token hashes the file's bytes and the tokens of the files it includes
    in turn, and a loaded graph is reused only while none of those files
    (nor one that was missing) changed, so an edit anywhere down the chain is
    seen by ``Graph.refresh_signatures()`` and by loading the outer file again.
    """
    if registry is None:
        registry = default_registry()
    resolved = _resolve(path, base_dir)
    sig = _stat_sig(resolved)
    _note_dep(resolved, sig)  # the including file depends on this one, even when it is missing or bad
    stack: list[Path] = getattr(_local, "stack", None) or []
    if resolved in stack:
        chain = stack[stack.index(resolved):] + [resolved]
        raise _passed_up(f"param 'path': {path!r}{_CYCLE}" + " -> ".join(p.name for p in chain))
    if len(stack) >= MAX_NESTING:
        raise _passed_up(f"param 'path': {stack[0].name!r}{_TOO_DEEP}{MAX_NESTING} levels deep "
                         f"({stack[0].name} -> {stack[1].name} -> ... -> {Path(path).name})")
    failed = getattr(_local, "failed", None)
    if failed is not None and (resolved, sig) in failed:
        raise SubgraphError(failed[(resolved, sig)])  # tried once already in this load: no second try
    if sig is None:
        raise SubgraphError(f"param 'path': graph file {path!r} not found (looked at {str(resolved)!r})")
    if not stat.S_ISREG(sig[2]):  # a folder, a device such as /dev/zero, a pipe: never read
        raise SubgraphError(f"param 'path': {path!r} is not a graph file but a {_file_kind(sig[2])} "
                            f"(looked at {str(resolved)!r})")
    key = (resolved, id(registry))
    with _cache_lock:
        hit = _loaded.get(key)
    if hit is not None and any(_stat_sig(p) != old for p, old in hit[2]):
        hit = None  # this file or one it includes changed
    if hit is None:
        try:
            with open(resolved, "rb") as f:  # bounded: loads() refuses what is over the limit
                data = f.read(MAX_FILE_BYTES + 1)
        except OSError as exc:
            raise SubgraphError(f"param 'path': cannot read {path!r}: {exc.strerror or exc}") from None
        outer_deps = getattr(_local, "deps", None)
        nested: dict = {}
        _local.stack = stack + [resolved]
        _local.deps = nested
        if not stack:
            _local.failed = {}  # failures of this outermost load, by file: each file is tried once
        try:
            graph = loader(data, base_dir=resolved.parent, registry=registry)
        except Exception as exc:
            text = str(exc)
            passed = getattr(_local, "passed_up", None)
            if passed is not None:
                message = passed  # a cycle or too deep a chain: said once, as it was found
            elif isinstance(exc, SubgraphError):
                message = text
            else:
                message = f"param 'path': cannot load {path!r}: {text}"
            if getattr(_local, "failed", None) is not None:
                _local.failed[(resolved, sig)] = message
            raise SubgraphError(message) from None
        finally:
            _local.stack = stack
            _local.deps = outer_deps
            if not stack:
                _local.failed = _local.passed_up = None
        h = hashlib.sha1(data)
        for nid in graph.node_ids():  # the content behind nested subgraphs is part of this file's content
            inst = graph.node(nid)
            if inst.type.signature_params:
                h.update(b"\0" + nid.encode() + b"=" + inst.signature.token.encode())
        token = h.hexdigest()
        nested.pop(resolved, None)
        hit = (graph, token, ((resolved, sig), *nested.items()))
        with _cache_lock:
            for table in (_loaded, _by_token):
                if len(table) >= _LOADED_MAX:
                    table.pop(next(iter(table)))
            _loaded[key] = hit
            _by_token[(token, id(registry))] = graph
    for dep, dep_sig in hit[2][1:]:
        _note_dep(dep, dep_sig)
    graph = hit[0]
    for nid in graph.node_ids():  # a cycle or too deep a chain further down makes this file unusable too
        err = graph.node(nid).signature.error
        if err and any(m in err for m in _PASS_UP):
            raise SubgraphError(err)
    return graph, hit[1]


def _passed_up(message: str) -> SubgraphError:
    """An error every including level reports as it is (not wrapped once per level)."""
    if getattr(_local, "passed_up", None) is None:
        _local.passed_up = message
    return SubgraphError(message)


def _file_kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    if stat.S_ISFIFO(mode):
        return "pipe"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


class Subgraph(Node):
    """Evaluate another graph file as one node (its inputs become params, its outputs outputs)."""

    type_id = "graph.subgraph"
    version = 1
    title = "Subgraph"
    params = (Param("path", "path", "", doc="graph file, relative to this graph's folder"),)
    signature_params = ("path",)
    loads: ClassVar[Callable] = staticmethod(loads)
    """The graph file loader included files are read with (``fileformat.loads``)."""

    @classmethod
    def signature(cls, params, base_dir=None, registry=None):
        path = params.get("path") or ""
        if not path:
            return cls.inputs, cls.outputs, cls.params
        graph, token = _load(path, base_dir, registry, cls.loads)
        prms = [cls.params[0]]
        for name, target in graph.inputs.items():
            if name == "path":
                raise SubgraphError(f"param 'path': {path!r} declares an input named 'path', "
                                    "which this node uses itself")
            n, p = endpoint(target)
            lk = graph.link_to(target)
            if lk is not None:  # the link would override every value given through this node
                raise SubgraphError(f"param 'path': {path!r} declares the input {name!r} on {target}, which is "
                                    f"linked from {lk.src}, so a value set here would be ignored")
            spec = graph.param_spec(n, p)
            prms.append(dataclasses.replace(spec, name=name, default=graph.node(n).params[p]))
        outs = []
        for name, source in graph.outputs.items():
            n, p = endpoint(source)
            outs.append(Out(name, graph.output_ports(n)[p], doc=f"{source} of {Path(path).name}"))
        return (), tuple(outs), tuple(prms), token

    @classmethod
    def node_count(cls, token: str, registry=None) -> int:
        if not token:
            return 1
        registry = registry if registry is not None else default_registry()
        key = (token, id(registry))
        with _cache_lock:
            n = _counts.get(key)
            template = _by_token.get(key)
        if n is None:
            if template is None:
                return 1
            n = 1 + sum(inst.type.node_count(inst.signature.token, registry)
                        for inst in (template.node(nid) for nid in template.node_ids()))
            with _cache_lock:
                _counts[key] = n
        return n

    def compute(self, ctx: NodeContext, path: str, **values):
        if not path:
            raise NodeError("param 'path': no graph file given, got ''")
        template, token = _load(path, ctx.base_dir, ctx.registry, self.loads)
        want = getattr(ctx, "signature_token", "")
        if want and want != token:
            # the file changed after this node's ports were read: evaluate the version they describe
            registry = ctx.registry if ctx.registry is not None else default_registry()
            with _cache_lock:
                template = _by_token.get((want, id(registry)))
            if template is None:
                raise SubgraphError(
                    f"param 'path': {path!r} changed on disk since its ports were read; "
                    "reload the graph (or call Graph.refresh_signatures())"
                )
        g = template.copy()
        for name, target in g.inputs.items():
            n, p = endpoint(target)
            if name in values:
                g.set_param(n, p, values[name])
        targets = list(dict.fromkeys(endpoint_node(src) for src in g.outputs.values()))
        ev = Evaluator(g, cache=ctx.cache, options=ctx.options,
                       ledger=ctx.subgraph_ledger or PointLedger(ctx.max_points))
        states = ev.evaluate(targets, cancel_event=ctx.cancel_event)
        ctx.check_cancelled()
        for nid, st in states.items():
            if st.status == "warning":
                for m in st.messages:
                    ctx.warn(f"inner node {nid!r}: {m}")
        for nid, st in states.items():
            if st.status == "error":
                inst = g.node(nid)
                raise NodeError(f"{Path(path).name}: inner node {nid!r} ({inst.type_id}): {'; '.join(st.messages)}")
        out = {}
        for name, source in g.outputs.items():
            n, p = endpoint(source)
            state: NodeState | None = states.get(n)
            if state is None or state.status not in ("ok", "warning"):
                why = "; ".join(state.messages) if state else "not evaluated"
                raise NodeError(f"{Path(path).name}: output {name!r} ({source}) has no value: {why}")
            out[name] = ev.value(n, p)
        return out


def register(registry) -> None:
    """The engine's own pack: the ``graph.subgraph`` node type."""
    registry.register(Subgraph)
