"""The hyparflow node library: registers every node type (entry point ``hyparflow.nodes``).

``pyproject.toml`` declares ``core = "nodes.library:register"``, so
``graph_engine.default_registry()`` fills itself from :func:`register`.

Examples
--------
>>> from graph_engine.registry import Registry
>>> reg = Registry()
>>> register(reg)
>>> "transform.lelievre" in reg and "export.array" in reg
True
"""
from __future__ import annotations

from graph_engine.node import Node
from nodes import (
    analysis,
    constructions,
    curves,
    export,
    fit,
    hops,
    imports,
    inputs,
    lists,
    math,
    nets,
    surface,
    transforms,
)

__all__ = ["MODULES", "node_types", "register"]

MODULES = (inputs, imports, math, lists, curves, nets, transforms, constructions, fit, surface, analysis, export)
"""The modules whose Node classes make up the library, in palette order."""


def node_types() -> list[type[Node]]:
    """Every node class of the library (those defined in :data:`MODULES`), sorted by type id."""
    found = {}
    for module in MODULES:
        for obj in vars(module).values():
            if (
                isinstance(obj, type)
                and issubclass(obj, Node)
                and obj.type_id
                and obj.__module__ == module.__name__
            ):
                found[obj.type_id] = obj
    return [found[t] for t in sorted(found)]


def register(registry) -> None:
    """Register every node type of the library in ``registry`` (and how its values cross the Hops wire)."""
    for cls in node_types():
        registry.register(cls)
    hops.register_codecs()
