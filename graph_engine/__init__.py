"""hyparflow's generic dataflow engine: typed node graphs, lazy cached evaluation, undo.

The public names are re-exported here; the file format (``load``, ``loads``,
``save``, ``dumps``, ``GraphFileError``) is imported on first use.
"""
from __future__ import annotations

from .types import ANY, BOOL, FLOAT, INT, LIST, STRING, VECTOR, PortType, compatible, port_type, register_port_type
from .node import Cancelled, In, Node, NodeContext, NodeError, Out, Param, ParamError
from .registry import MigrationError, Registry, default_registry
from .layout import Group, LayoutError, Note
from .events import GRAPH_EVENTS, Events
from .graph import (
    Graph,
    Link,
    LinkError,
    NodeInstance,
    Signature,
    downstream,
    evaluation_order,
    find_cycle,
    parse_endpoint,
    upstream,
)
from .cache import Cache, sizeof
from .evaluate import Evaluator, NodeState
from .commands import (
    AddLink,
    AddNode,
    Command,
    Compound,
    MoveNodes,
    RemoveLink,
    RemoveNode,
    SetBypass,
    SetParam,
    SetPreview,
    SetNickname,
    AddGroup,
    RemoveGroup,
    EditGroup,
    AddNote,
    RemoveNote,
    EditNote,
    UndoStack,
)
from .subgraph import Subgraph, SubgraphError
from .placeholder import Placeholder

_LAZY = {
    "load": "fileformat",
    "loads": "fileformat",
    "save": "fileformat",
    "dumps": "fileformat",
    "to_dict": "fileformat",
    "GraphFileError": "fileformat",
    "register_format_migration": "fileformat",
}

__all__ = [
    "ANY", "BOOL", "FLOAT", "INT", "LIST", "STRING", "VECTOR", "PortType", "compatible", "port_type",
    "register_port_type", "Cancelled", "In", "Node", "NodeContext", "NodeError", "Out", "Param", "ParamError",
    "MigrationError", "Registry", "default_registry", "GRAPH_EVENTS", "Events", "Graph", "Link", "LinkError",
    "NodeInstance", "Signature", "downstream", "evaluation_order", "find_cycle", "parse_endpoint", "upstream",
    "Cache", "sizeof", "Evaluator", "NodeState", "Command", "AddNode", "RemoveNode", "AddLink", "RemoveLink",
    "SetParam", "SetBypass", "SetPreview", "MoveNodes", "Compound", "UndoStack", "Subgraph", "SubgraphError",
    "Group", "Note", "LayoutError", "SetNickname", "AddGroup", "RemoveGroup", "EditGroup", "AddNote", "RemoveNote",
    "EditNote", "Placeholder",
    *_LAZY,
]


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'graph_engine' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
