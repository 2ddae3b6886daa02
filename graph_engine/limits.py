"""The default budgets of an evaluation (see :class:`graph_engine.options.EvalOptions`).

Plain constants, so the command line's ``--help`` can show them without importing more.
"""

__all__ = ["DEFAULT_MAX_POINTS", "DEFAULT_MAX_NODES"]

DEFAULT_MAX_POINTS = 20_000_000
"""Largest node output, in points, unless raised (``--max-points``); the nodes inside subgraph
instances share it."""
DEFAULT_MAX_NODES = 100_000
"""Most nodes one evaluation may run, counting the nodes inside every subgraph instance (``--max-nodes``)."""
