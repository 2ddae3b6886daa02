"""Stand-ins for node types that are not installed.

A graph file may name a node type this installation lacks (written with a node
library that is not installed here, or a newer one). The file still opens: such
a node becomes a *placeholder* that keeps its type id, type version, params
(as stored, unchecked) and links. Its ports are the ones the file's links and
graph outputs use (typed ``any``); evaluating it is the error
``node type 'x.y' is not installed (...)``, which blocks its downstream like
any failed node; and saving writes it back exactly as it was read.

Examples
--------
>>> cls = placeholder_type("survey.scan", 3, inputs=["points"], outputs=["mesh"], hint="did you mean 'survey.scans'?")
>>> cls.type_id, cls.version, cls.placeholder_for
('survey.scan', 3, 'survey.scan')
>>> [i.name for i in cls.inputs], [o.name for o in cls.outputs]
(['points'], ['mesh'])
>>> cls.missing_message()
"node type 'survey.scan' is not installed (did you mean 'survey.scans'?)"
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import ClassVar

from .names import is_type_id
from .node import In, Node, NodeError, Out
from .types import ANY

__all__ = ["Placeholder", "placeholder_type", "missing_hint"]


class Placeholder(Node):
    """A node whose type is not installed: it keeps what the file said and evaluates to an error."""

    placeholder_for: ClassVar[str | None] = None
    hint: ClassVar[str] = ""

    @classmethod
    def missing_message(cls) -> str:
        hint = f" ({cls.hint})" if cls.hint else ""
        return f"node type {cls.placeholder_for!r} is not installed{hint}"

    @classmethod
    def signature(cls, params, base_dir=None, registry=None):
        # the instance keeps the class's ports and its stored params; the error is its state
        raise NodeError(cls.missing_message())

    def compute(self, ctx, **values):  # never called: the signature error stops evaluation first
        raise NodeError(self.missing_message())


def missing_hint(type_id: str, registry) -> str:
    """What to say about a missing ``type_id``: the closest installed ids, or how to get it."""
    near = difflib.get_close_matches(type_id, list(registry), n=2, cutoff=0.8) if registry is not None else []
    if near:
        return "did you mean " + " or ".join(repr(n) for n in near) + "?"
    return "install the node library that provides it"


def placeholder_type(
    type_id: str,
    version: int,
    *,
    inputs: Iterable[str] = (),
    outputs: Iterable[str] = (),
    hint: str = "",
) -> type[Placeholder]:
    """A placeholder class for ``type_id`` at ``version`` with these port names (all typed ``any``)."""
    if not is_type_id(type_id):
        raise ValueError(f"{type_id!r} is not a node type id 'category.snake_name'")
    name = type_id.partition(".")[2]
    attrs = {
        "__doc__": f"Placeholder for the node type {type_id!r}, which is not installed.",
        "__module__": __name__,
        "type_id": type_id,
        "version": int(version),
        "title": f"{name.replace('_', ' ').title()} (not installed)",
        "inputs": tuple(In(n, ANY, optional=True) for n in dict.fromkeys(inputs)),
        "outputs": tuple(Out(n, ANY) for n in dict.fromkeys(outputs)),
        "placeholder_for": type_id,
        "hint": hint,
    }
    return type(f"Placeholder_{type_id.replace('.', '_')}", (Placeholder,), attrs)
