"""What a sweep is: its ranges and variants, the names it varies and records, and the node packs it needs.

Everything here is checked in the process that starts a sweep, before any
variant runs; the workers use the same functions to set and read values.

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
>>> Variants([("a", range(1000)), ("b", range(1000)), ("c", range(1000))])  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
graph_engine.sweep_spec.SweepError: --vary: 1000 x 1000 x 1000 = 1,000,000,000 variants, more than the limit ...
"""
from __future__ import annotations

import argparse
import builtins
import importlib
import math
import numbers
import os
import re
import threading
import weakref
from collections.abc import Iterable, Mapping
from decimal import Decimal, localcontext
from typing import Any

from .node import ParamError
from .registry import Registry, default_registry
from .types import BOOL, FLOAT, STRING, compatible

__all__ = [
    "EXTRA_NODES_ENV",
    "MAX_VARIANTS",
    "SweepError",
    "SweepWriteError",
    "SweepInterrupted",
    "Variants",
    "parse_vary",
    "variants",
    "max_workers",
    "check_workers",
    "workers_arg",
    "extra_node_specs",
    "load_extra_nodes",
    "configured_registry",
    "resolve_input",
    "resolve_metric",
    "apply_overrides",
    "scalar_value",
    "scalar_outputs",
]

EXTRA_NODES_ENV = "HYPARFLOW_EXTRA_NODES"
"""Environment variable: ``module:function[,module:function...]`` registering more node types."""

MAX_VARIANTS = 1_000_000
"""The most variants one sweep runs (the product of the ranges, or their common COUNT with ``zip``)."""

WORKERS_PER_CPU = 4
"""``workers`` may be at most this many times the CPUs of the machine."""

_SPEC = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*\Z")
_REF = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)\Z")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?\Z")


class SweepError(ValueError):
    """A sweep cannot start: a bad --vary, an unknown name or metric, or an unknown scheduler."""


class SweepWriteError(OSError):
    """A running sweep could not write its rows (a full disk): ``kept`` rows are in the file ``path``."""

    def __init__(self, message: str, *, kept: int, path):
        super().__init__(message)
        self.kept = kept
        self.path = path


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM (``signal``): ``kept`` finished rows are in the file ``path``."""

    def __init__(self, *, signal: int, kept: int = 0, total: int = 0, path=None):
        super().__init__(f"interrupted by signal {signal}")
        self.signal = signal
        self.kept = kept
        self.total = total
        self.path = path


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


_loaded_specs: weakref.WeakKeyDictionary[Any, set[str]] = weakref.WeakKeyDictionary()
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


class Variants:
    """The variants of a sweep by number, without building them all: the grid (first name slowest) or, with
    ``zip``, the values paired element by element.

    More than :data:`MAX_VARIANTS` is a SweepError naming the limit, before
    anything is built.

    >>> v = Variants(["a=0:1:2", "b=10:30:3"])
    >>> len(v), v[0], v[5], v.names
    (6, {'a': 0, 'b': 10}, {'a': 1, 'b': 30}, ['a', 'b'])
    """

    def __init__(self, varies, *, zip: bool = False):
        self.items = _as_varies(varies)
        self.names = [n for n, _ in self.items]
        self.zip = bool(zip)
        counts = [len(v) for _, v in self.items]
        if zip and len(set(counts)) > 1:
            given = dict(builtins.zip(self.names, counts))
            raise SweepError(f"--zip needs the same COUNT for every --vary, got {given}")
        total = (counts[0] if counts else 1) if zip else math.prod(counts)
        if total > MAX_VARIANTS:
            what = " x ".join(str(c) for c in counts) + f" = {total:,}" if not zip else f"{total:,}"
            raise SweepError(f"--vary: {what} variants, more than the limit of {MAX_VARIANTS:,} variants in one sweep")
        self._counts = counts
        self._total = total

    def __len__(self) -> int:
        return self._total

    def __getitem__(self, k: int) -> dict[str, Any]:
        if not 0 <= k < self._total:
            raise IndexError(k)
        if self.zip:
            return {name: values[k] for name, values in self.items}
        combo = {}
        for (name, values), count in builtins.zip(reversed(self.items), reversed(self._counts)):
            k, r = divmod(k, count)
            combo[name] = values[r]
        return {name: combo[name] for name in self.names}

    def __iter__(self):
        return (self[k] for k in range(self._total))


def variants(varies, *, zip: bool = False) -> list[dict[str, Any]]:
    """The overrides of every variant: the grid (first name slowest), or pairs with ``zip``."""
    return list(Variants(varies, zip=zip))


# -- workers ---------------------------------------------------------------------------------
def max_workers() -> int:
    """The most worker processes a sweep starts here: :data:`WORKERS_PER_CPU` per CPU."""
    return WORKERS_PER_CPU * (os.cpu_count() or 1)


def check_workers(workers) -> int | None:
    """``workers`` (None: as many as CPUs) as an int from 1 to :func:`max_workers`; SweepError otherwise."""
    if workers is None:
        return None
    cap = max_workers()
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or not 1 <= workers <= cap:
        raise SweepError(f"workers: expected a whole number from 1 to {cap} ({WORKERS_PER_CPU} per CPU), "
                         f"got {workers!r}")
    return int(workers)


def workers_arg(text: str) -> int:
    """The ``--workers`` option: a whole number from 1 to :func:`max_workers` (argparse ``type=``)."""
    cap = max_workers()
    value = int(text) if re.fullmatch(r"\s*\+?\d{1,6}\s*", text) else None
    if value is None or not 1 <= value <= cap:
        raise argparse.ArgumentTypeError(
            f"expected a whole number from 1 to {cap} ({WORKERS_PER_CPU} per CPU of this machine), got {text!r}")
    return value
