"""Identifiers, type ids and endpoints: the one place their rules are written.

Node ids, port and param names, graph input and output names, group and note
ids are *identifiers* (``[A-Za-z_][A-Za-z0-9_]*``, to the end of the text: a
final newline does not pass). A node type id is ``category.snake_name``. An
*endpoint* names a port of a node: ``"node.port"``.

Examples
--------
>>> is_identifier("grid1"), is_identifier("2d"), is_identifier("a\\n")
(True, False, False)
>>> split_endpoint("grid1.net"), split_endpoint("grid1.net.x")
(('grid1', 'net'), None)
>>> endpoint_node("surface.net")
'surface'
>>> type_category("net.thomsen"), type_name("net.thomsen")
('net', 'thomsen')
"""
from __future__ import annotations

import re
from typing import TypeGuard

__all__ = [
    "IDENTIFIER",
    "is_identifier",
    "is_type_id",
    "split_endpoint",
    "endpoint",
    "endpoint_node",
    "type_category",
    "type_name",
]

IDENTIFIER = "[A-Za-z_][A-Za-z0-9_]*"
"""The pattern of ids and names (for messages: ``expected an identifier ([A-Za-z_][A-Za-z0-9_]*)``)."""

_ID = re.compile(rf"{IDENTIFIER}\Z")
_TYPE_ID = re.compile(r"[a-z][a-z0-9_]*\.[a-z][a-z0-9_]*\Z")
_ENDPOINT = re.compile(rf"({IDENTIFIER})\.({IDENTIFIER})\Z")


def is_identifier(text: object) -> TypeGuard[str]:
    """Whether ``text`` is a str matching ``[A-Za-z_][A-Za-z0-9_]*`` entirely."""
    return isinstance(text, str) and _ID.match(text) is not None


def is_type_id(text: object) -> TypeGuard[str]:
    """Whether ``text`` is a node type id ``category.snake_name`` (lower case).

    >>> is_type_id("net.thomsen"), is_type_id("Net.Thomsen"), is_type_id("thomsen")
    (True, False, False)
    """
    return isinstance(text, str) and _TYPE_ID.match(text) is not None


def split_endpoint(text: object) -> tuple[str, str] | None:
    """``"node.port"`` as ``(node, port)``; None when ``text`` is not an endpoint."""
    if not isinstance(text, str):
        return None
    m = _ENDPOINT.match(text)
    return (m.group(1), m.group(2)) if m else None


def endpoint(text: str) -> tuple[str, str]:
    """``(node, port)`` of an endpoint known to be valid (one the graph holds); ValueError otherwise."""
    ends = split_endpoint(text)
    if ends is None:
        raise ValueError(f"{text!r} is not 'node.port'")
    return ends


def endpoint_node(text: str) -> str:
    """The node id of a valid endpoint ``"node.port"``."""
    return text.partition(".")[0]


def type_category(type_id: str) -> str:
    """The category of a type id (the part before the dot)."""
    return type_id.partition(".")[0]


def type_name(type_id: str) -> str:
    """The name of a type id within its category (the part after the dot)."""
    return type_id.partition(".")[2]
