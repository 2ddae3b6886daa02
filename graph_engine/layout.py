"""Editor objects of a graph: node nicknames, groups and notes.

They order the canvas and change no result. Each is plain, validated data:
a graph file stores them in its ``layout`` section (see ``FORMAT.md``), and a
value that breaks a rule is a :class:`LayoutError` naming the field, what it
expects and what it found — the loader reports it as
``layout.groups[2].color: expected "#rrggbb", found "red"``.

Examples
--------
>>> Group("frame", "Surface", "#3A7BD5", ["normals", "surface"])
Group(id='frame', title='Surface', color='#3a7bd5', nodes=('normals', 'surface'))
>>> Note("n1", "alpha < pi/2", (0, -80), (200, 60)).size
(200.0, 60.0)
>>> Group("frame", "Surface", "blue", [])
Traceback (most recent call last):
...
graph_engine.layout.LayoutError: color: expected "#rrggbb", found "blue"
>>> check_nickname("main surface")
'main surface'
"""
from __future__ import annotations

import json
import math
import numbers
import re
from dataclasses import dataclass
from typing import Any

from .names import IDENTIFIER, is_identifier

__all__ = [
    "LayoutError",
    "Group",
    "Note",
    "check_nickname",
    "MAX_NICKNAME",
    "MAX_TITLE",
    "MAX_NOTE_TEXT",
    "MAX_COORD",
]

MAX_NICKNAME = 80
"""Longest nickname of a node, in characters."""
MAX_TITLE = 200
"""Longest group title."""
MAX_NOTE_TEXT = 20_000
"""Longest note text."""
MAX_COORD = 1e9
"""Largest magnitude of a canvas coordinate or size."""

_COLOR = re.compile(r"#[0-9a-fA-F]{6}\Z")


class LayoutError(ValueError):
    """A nickname, group or note breaks a rule: ``field``, ``expected`` and ``found`` say how."""

    def __init__(self, field: str, expected: str, found: str):
        self.field, self.expected, self.found = field, expected, found
        super().__init__(f"{field}: expected {expected}, found {found}")


def _found(value: Any) -> str:
    if isinstance(value, str):
        text = json.dumps(value, ensure_ascii=False)
        return text if len(text) <= 60 else text[:57] + "..."
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _text(value: Any, field: str, limit: int, *, lines: bool = False) -> str:
    what = f"text of at most {limit} characters" + (
        " (no control characters but newlines and tabs)" if lines else " without control characters"
    )
    if not isinstance(value, str):
        raise LayoutError(field, what, _found(value))
    if len(value) > limit:
        raise LayoutError(field, what, f"{len(value):,} characters")
    for ch in value:
        if not ch.isprintable() and not (lines and ch in "\n\t"):
            raise LayoutError(field, what, f"the character U+{ord(ch):04X}")
    return value


def check_nickname(text: Any) -> str:
    """``text`` if it is a valid nickname (printable, at most 80 characters; "" for none), else LayoutError."""
    return _text(text, "nickname", MAX_NICKNAME)


def _pair(value: Any, field: str, *, positive: bool = False) -> tuple[float, float]:
    what = "[w, h] with finite numbers > 0 (< 1e9)" if positive else "[x, y] with finite numbers (|x|, |y| < 1e9)"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise LayoutError(field, what, _found(value))
    out = []
    for c in value:
        if isinstance(c, bool) or not isinstance(c, numbers.Real):
            raise LayoutError(field, what, _found(list(value)))
        c = float(c)
        if not math.isfinite(c) or abs(c) >= MAX_COORD or (positive and c <= 0):
            raise LayoutError(field, what, _found(list(value)))
        out.append(c)
    return (out[0], out[1])


def _id(value: Any, field: str = "id") -> str:
    if not is_identifier(value):
        raise LayoutError(field, f"an identifier ({IDENTIFIER})", _found(value))
    return value


@dataclass(frozen=True)
class Group:
    """A coloured frame around nodes, with a title.

    Attributes
    ----------
    id : str
        An identifier, unique among the graph's groups.
    title : str
        At most 200 printable characters.
    color : str
        ``"#rrggbb"`` (stored in lower case).
    nodes : tuple of str
        The ids of its nodes, each once (a node may be in several groups).
    """

    id: str
    title: str
    color: str
    nodes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _id(self.id)
        _text(self.title, "title", MAX_TITLE)
        if not isinstance(self.color, str) or not _COLOR.match(self.color):
            raise LayoutError("color", '"#rrggbb"', _found(self.color))
        object.__setattr__(self, "color", self.color.lower())
        nodes = self.nodes
        if isinstance(nodes, (str, bytes)) or not isinstance(nodes, (list, tuple)):
            raise LayoutError("nodes", "a list of node ids", _found(nodes))
        seen: set[str] = set()
        for i, nid in enumerate(nodes):
            _id(nid, f"nodes[{i}]")
            if nid in seen:
                raise LayoutError(f"nodes[{i}]", "each node once", f"{nid!r} a second time")
            seen.add(nid)
        object.__setattr__(self, "nodes", tuple(nodes))


@dataclass(frozen=True)
class Note:
    """A text box on the canvas.

    Attributes
    ----------
    id : str
        An identifier, unique among the graph's notes.
    text : str
        At most 20,000 characters; newlines and tabs allowed, no other control characters.
    pos : (float, float)
        Top-left corner on the canvas.
    size : (float, float)
        Width and height, both > 0.
    """

    id: str
    text: str
    pos: tuple[float, float] = (0.0, 0.0)
    size: tuple[float, float] = (200.0, 100.0)

    def __post_init__(self) -> None:
        _id(self.id)
        _text(self.text, "text", MAX_NOTE_TEXT, lines=True)
        object.__setattr__(self, "pos", _pair(self.pos, "pos"))
        object.__setattr__(self, "size", _pair(self.size, "size", positive=True))
