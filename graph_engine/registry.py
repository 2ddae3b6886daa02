"""The table of node types: type id -> class, plus parameter migrations.

A node library registers its types through the entry-point group
``hyparflow.nodes``: each entry point names a callable ``register(registry)``.
Code is loaded only from installed entry points, never because a graph file
names a type — an unknown type id in a file is an error with suggestions.

Examples
--------
>>> from graph_engine.node import Node, Out
>>> reg = Registry()
>>> @reg.register
... class Pi(Node):
...     type_id = "math.pi"
...     outputs = (Out("value", "float"),)
...     def compute(self, ctx):
...         return {"value": 3.14159}
>>> "math.pi" in reg, reg.get("math.pi") is Pi
(True, True)
>>> reg.closest("math.py")
['math.pi']
"""
from __future__ import annotations

import difflib
import functools
import logging
import threading
from collections.abc import Callable, Iterable, Iterator

from .node import Node

__all__ = ["Registry", "default_registry", "MigrationError", "NODE_PACKS", "BUILTIN_PACKS"]

log = logging.getLogger(__name__)

NODE_PACKS = "hyparflow.nodes"
"""The entry point group of node packs: each names a callable ``register(registry)``."""
BUILTIN_PACKS = ("graph",)
"""The packs of that group every :class:`Registry` loads (the engine's own ``graph.subgraph``)."""


@functools.lru_cache(maxsize=8)
def _entry_points(group: str) -> tuple:
    from importlib.metadata import entry_points

    return tuple(sorted(entry_points(group=group), key=lambda e: e.name))


class MigrationError(ValueError):
    """Stored params of an older node version cannot be upgraded."""


class Registry:
    """Node types by ``type_id``.

    Parameters
    ----------
    builtins : bool
        Load the engine's own pack (:data:`BUILTIN_PACKS`: ``graph.subgraph``),
        found through its entry point like any other pack; default True.
    """

    def __init__(self, *, builtins: bool = True):
        self._types: dict[str, type[Node]] = {}
        self._migrations: dict[tuple[str, int], Callable[[dict], dict]] = {}
        self._loaded_groups: set[str] = set()
        self.load_errors: list[str] = []
        if builtins:
            self.load_entry_points(NODE_PACKS, names=BUILTIN_PACKS)

    # -- types ---------------------------------------------------------------
    def register(self, node_cls: type[Node]) -> type[Node]:
        """Add ``node_cls`` (usable as a class decorator); returns it.

        Registering the same class twice is harmless; another class under a
        taken ``type_id`` is a ValueError.
        """
        if not (isinstance(node_cls, type) and issubclass(node_cls, Node)):
            raise TypeError(f"register expects a Node subclass, got {node_cls!r}")
        tid = node_cls.type_id
        if not tid:
            raise ValueError(f"{node_cls.__name__} has no type_id")
        old = self._types.get(tid)
        if old is not None and old is not node_cls:
            raise ValueError(
                f"node type {tid!r} is already registered by {old.__module__}.{old.__qualname__}; "
                f"cannot register {node_cls.__module__}.{node_cls.__qualname__}"
            )
        self._types[tid] = node_cls
        return node_cls

    def get(self, type_id: str) -> type[Node]:
        """The class registered as ``type_id``; KeyError naming the closest ids."""
        try:
            return self._types[type_id]
        except KeyError:
            near = self.closest(type_id)
            hint = f"; did you mean {', '.join(repr(n) for n in near)}?" if near else ""
            raise KeyError(f"unknown node type {type_id!r}{hint}") from None

    def closest(self, type_id: str, n: int = 3) -> list[str]:
        """Up to ``n`` registered ids that look like ``type_id`` (difflib)."""
        return difflib.get_close_matches(str(type_id), list(self._types), n=n, cutoff=0.5)

    def __contains__(self, type_id: object) -> bool:
        return type_id in self._types

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._types))

    def __len__(self) -> int:
        return len(self._types)

    def types(self) -> list[type[Node]]:
        """Registered classes, sorted by type id."""
        return [self._types[t] for t in sorted(self._types)]

    # -- migrations ----------------------------------------------------------
    def register_migration(self, type_id: str, from_version: int, fn: Callable[[dict], dict]) -> None:
        """Register ``fn(params) -> params`` upgrading ``type_id`` from ``from_version`` to the next."""
        key = (type_id, int(from_version))
        if key in self._migrations and self._migrations[key] is not fn:
            raise ValueError(f"a migration of {type_id!r} from version {from_version} is already registered")
        self._migrations[key] = fn

    def migrate(self, type_id: str, from_version: int, params: dict) -> dict:
        """Upgrade stored ``params`` of ``type_id`` from ``from_version`` to the class's version.

        Chains the registered one-step migrations. A file from a *newer*
        version, or a missing step, is a :class:`MigrationError`.

        >>> from graph_engine.node import Node, Param
        >>> reg = Registry(builtins=False)
        >>> @reg.register
        ... class Box(Node):
        ...     type_id = "demo.box"
        ...     version = 2
        ...     params = (Param("size", "float", 1.0),)
        >>> reg.register_migration("demo.box", 1, lambda p: {"size": p["edge"]})
        >>> reg.migrate("demo.box", 1, {"edge": 3.0})
        {'size': 3.0}
        """
        cls = self.get(type_id)
        v = int(from_version)
        if v > cls.version:
            raise MigrationError(
                f"node type {type_id!r}: stored version {v} is newer than the installed version {cls.version}"
            )
        out = dict(params)
        while v < cls.version:
            fn = self._migrations.get((type_id, v))
            if fn is None:
                raise MigrationError(
                    f"node type {type_id!r}: no migration from version {v} to {v + 1} "
                    f"(installed version {cls.version})"
                )
            try:
                out = fn(dict(out))
            except Exception as exc:
                raise MigrationError(
                    f"node type {type_id!r}: migration from version {v} failed: {type(exc).__name__}: {exc}"
                ) from exc
            if not isinstance(out, dict):
                raise MigrationError(f"node type {type_id!r}: migration from version {v} returned "
                                     f"{type(out).__name__}, not dict")
            v += 1
        return out

    # -- plugins -------------------------------------------------------------
    def load_entry_points(self, group: str = NODE_PACKS, *, names: Iterable[str] | None = None) -> list[str]:
        """Call every installed entry point ``register(registry)`` of ``group`` once.

        ``names`` limits it to those entry points. A failing plugin is logged
        and recorded in ``load_errors``; the others still load. Returns the
        names of the entry points loaded by this call.
        """
        done = self._loaded_groups
        wanted = None if names is None else set(names)
        if group in done:
            return []
        if wanted is None:
            done.add(group)
        loaded = []
        for ep in _entry_points(group):
            if (wanted is not None and ep.name not in wanted) or f"{group}:{ep.name}" in done:
                continue
            done.add(f"{group}:{ep.name}")
            try:
                fn = ep.load()
                fn(self)
            except Exception as exc:
                msg = f"node plugin {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                log.warning(msg)
                log.debug("plugin traceback", exc_info=True)
                self.load_errors.append(msg)
            else:
                loaded.append(ep.name)
        return loaded


_DEFAULT: Registry | None = None
_DEFAULT_LOCK = threading.Lock()


def default_registry() -> Registry:
    """The process-wide registry, filled from the ``hyparflow.nodes`` entry points on first call."""
    global _DEFAULT
    with _DEFAULT_LOCK:
        if _DEFAULT is None:
            reg = Registry()
            reg.load_entry_points()
            _DEFAULT = reg
        return _DEFAULT
