"""hyparflow's generic dataflow engine: typed node graphs, lazy cached evaluation, undo.

The public names are re-exported here, each imported on first use (so the
command line starts fast); ``run`` and ``load`` are the embedding API
(:mod:`graph_engine.api`).
"""
from __future__ import annotations

# every name is imported on first use, so `import graph_engine` (and the command line's
# --help) stays light: networkx, numpy and the file format load only when needed
_LAZY = {
    **dict.fromkeys(["ANY", "BOOL", "FLOAT", "INT", "LIST", "STRING", "VECTOR", "PortType", "compatible",
                     "port_type", "register_port_type"], "types"),
    **dict.fromkeys(["Cancelled", "In", "Node", "NodeContext", "NodeError", "Out", "Param", "ParamError"], "node"),
    **dict.fromkeys(["MigrationError", "Registry", "default_registry"], "registry"),
    **dict.fromkeys(["Group", "LayoutError", "Note"], "layout"),
    **dict.fromkeys(["GRAPH_EVENTS", "Events"], "events"),
    **dict.fromkeys(["Graph", "Link", "LinkError", "NodeInstance", "Signature", "downstream", "evaluation_order",
                     "find_cycle", "parse_endpoint", "upstream"], "graph"),
    **dict.fromkeys(["Cache", "sizeof"], "cache"),
    **dict.fromkeys(["Evaluator", "NodeState", "RUN_EVENTS"], "evaluate"),
    "EvalOptions": "options",
    **dict.fromkeys(["AddLink", "AddNode", "Command", "Compound", "MoveNodes", "RemoveLink", "RemoveNode",
                     "SetBypass", "SetParam", "SetPreview", "SetNickname", "AddGroup", "RemoveGroup", "EditGroup",
                     "AddNote", "RemoveNote", "EditNote", "UndoStack"], "commands"),
    **dict.fromkeys(["Subgraph", "SubgraphError"], "subgraph"),
    "Placeholder": "placeholder",
    "run": "api",
    "EvaluationError": "graph",
    "load": "fileformat",
    "loads": "fileformat",
    "save": "fileformat",
    "dumps": "fileformat",
    "to_dict": "fileformat",
    "GraphFileError": "fileformat",
    "register_format_migration": "fileformat",
}

__all__ = sorted(_LAZY)
_MODULES = frozenset({"api", "atomic", "cache", "cli", "commands", "evaluate", "events", "fileformat", "graph",
                      "layout", "names", "node", "options", "placeholder", "progress", "registry", "subgraph",
                      "sweep", "terminal", "types"})


def __getattr__(name: str):
    import importlib

    mod = _LAZY.get(name)
    if mod is None:
        if name in _MODULES:  # graph_engine.fileformat without importing it first
            return importlib.import_module(f".{name}", __name__)
        raise AttributeError(f"module 'graph_engine' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
