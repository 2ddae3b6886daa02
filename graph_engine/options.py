"""The settings of an evaluation, each with one default, passed down as one object.

The command line, the studio, sweeps and nested subgraphs all hand the same
:class:`EvalOptions` to the :class:`~graph_engine.evaluate.Evaluator`, which
gives every node its fields through the node's context.

Examples
--------
>>> opts = EvalOptions(max_points=1000)
>>> opts.max_points, opts.allow_outside_out
(1000, False)
>>> opts.replace(out_dir="out").out_dir
PosixPath('out')
>>> EvalOptions(max_points=0)
Traceback (most recent call last):
...
ValueError: max_points must be a whole number >= 1, got 0
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

__all__ = ["EvalOptions", "DEFAULT_MAX_POINTS", "DEFAULT_MAX_NODES"]

from .limits import DEFAULT_MAX_NODES, DEFAULT_MAX_POINTS


@dataclass(frozen=True)
class EvalOptions:
    """What an evaluation may do.

    Attributes
    ----------
    out_dir : Path or None
        Where export nodes write (``NodeContext.output_path``); None: ``./out``.
    max_points : int
        Size budget: ``NodeContext.check_size`` refuses outputs with more points;
        subgraph instances share it (their outputs add up).
    max_nodes : int
        Work budget: the nodes one evaluation runs, counting the nodes inside
        every subgraph instance (a file that includes another twice per level
        is refused by name instead of doubling the work per level).
    allow_outside_out : bool
        Let exports write outside ``out_dir`` (absolute or ``../`` paths).
    allow_outside_in : bool
        Let nodes read files outside the graph file's folder (``NodeContext.input_path``).
    """

    out_dir: Path | None = None
    max_points: int = DEFAULT_MAX_POINTS
    max_nodes: int = DEFAULT_MAX_NODES
    allow_outside_out: bool = False
    allow_outside_in: bool = False

    def __post_init__(self) -> None:
        if self.out_dir is not None and not isinstance(self.out_dir, Path):
            object.__setattr__(self, "out_dir", Path(self.out_dir))
        for name in ("max_points", "max_nodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")
        for name in ("allow_outside_out", "allow_outside_in"):
            object.__setattr__(self, name, bool(getattr(self, name)))

    def replace(self, **changes) -> EvalOptions:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)
