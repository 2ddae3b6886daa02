"""Using hyparflow from Python: run a graph file, or load it, set its inputs and evaluate it.

Examples
--------
>>> from pathlib import Path
>>> import graph_engine
>>> thomsen = Path(graph_engine.__file__).parents[1] / "examples" / "thomsen.json"
>>> out = graph_engine.run(thomsen, alpha=0.8)
>>> out["c1_angle"] < 1e-9, out["panel_count"]
(True, 256)
>>> g = graph_engine.load(thomsen)
>>> g.set(alpha=0.8, u_count=9, v_count=9)
>>> g.evaluate()["panel_count"]
64
>>> g.set(alpha=2.0)
Traceback (most recent call last):
...
graph_engine.node.ParamError: param 'alpha': must be < 1.57..., got 2.0
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from .fileformat import load
from .registry import Registry

__all__ = ["run", "load"]


def run(path, *, out_dir=None, registry: Registry | None = None, **inputs: Any) -> dict[str, Any]:
    """Load the graph file at ``path``, set its inputs by name, evaluate it and return its
    outputs by name (the ``outputs`` the file declares).

    ``out_dir`` also runs the graph's exports into that folder. A file that
    cannot be loaded is a ``GraphFileError``; a bad input value a ``ParamError``;
    a node that fails an :class:`~graph_engine.graph.EvaluationError` naming it.
    """
    graph = load(Path(path), registry=registry)
    graph.set(**inputs)
    return graph.evaluate(**({"out_dir": Path(out_dir)} if out_dir is not None else {}))
