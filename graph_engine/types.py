"""Port types and their compatibility relation.

A port type is a name with optional parents (subtypes: an ``affine_minimal_net``
is a ``net``) and optional casts (an ``int`` output may feed a ``float`` input).
The engine knows only the generic types defined here; a node library registers
its own (``register_port_type``).

Examples
--------
>>> num = PortType("float")
>>> count = PortType("int", casts=("float",))
>>> compatible(count, num), compatible(num, count)
(True, False)
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "PortType",
    "register_port_type",
    "port_type",
    "compatible",
    "ANY",
    "FLOAT",
    "INT",
    "BOOL",
    "STRING",
    "VECTOR",
    "LIST",
]


@dataclass(frozen=True)
class PortType:
    """A named type of port values.

    Parameters
    ----------
    name : str
        Stable name, used in graph files and error messages.
    parents : tuple of str
        Names of the types this one is a subtype of (a value of this type may
        feed a port of any parent type, transitively).
    casts : tuple of str
        Names of types this one converts to implicitly (``int`` -> ``float``).
    doc : str
        One line for catalogues and tooltips.
    color : str
        A hex colour hint for wires in an editor (view data, never in files).
    """

    name: str
    parents: tuple[str, ...] = ()
    casts: tuple[str, ...] = ()
    doc: str = ""
    color: str = "#9aa0a6"

    def __str__(self) -> str:  # pragma: no cover - trivial
        return self.name


_TYPES: dict[str, PortType] = {}


def register_port_type(ptype: PortType) -> PortType:
    """Register ``ptype`` under its name (re-registering the same value is allowed)."""
    old = _TYPES.get(ptype.name)
    if old is not None and old != ptype:
        raise ValueError(f"port type {ptype.name!r} is already registered differently")
    _TYPES[ptype.name] = ptype
    return ptype


def port_type(name: str | PortType) -> PortType:
    """Look a port type up by name (a ``PortType`` is returned as is)."""
    if isinstance(name, PortType):
        return name
    try:
        return _TYPES[name]
    except KeyError:
        raise KeyError(f"unknown port type {name!r}; known: {sorted(_TYPES)}") from None


def _ancestors(ptype: PortType) -> set[str]:
    seen: set[str] = set()
    stack = [ptype.name]
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        t = _TYPES.get(name)
        if t is not None:
            stack.extend(t.parents)
    return seen


def compatible(src: PortType | str, dst: PortType | str) -> bool:
    """Whether a value of type ``src`` may feed a port of type ``dst``.

    ``any`` accepts everything and feeds everything; a subtype feeds its
    parents; a type feeds the types it casts to (and their parents).

    >>> compatible(INT, FLOAT), compatible(FLOAT, ANY), compatible(STRING, FLOAT)
    (True, True, False)
    """
    src, dst = port_type(src), port_type(dst)
    if dst.name == "any" or src.name == "any":
        return True
    reach = _ancestors(src)
    for c in list(reach):
        t = _TYPES.get(c)
        if t is not None:
            for cast in t.casts:
                reach |= _ancestors(port_type(cast))
    return dst.name in reach


ANY = register_port_type(PortType("any", doc="any value", color="#bdbdbd"))
FLOAT = register_port_type(PortType("float", doc="a real number", color="#8bc34a"))
INT = register_port_type(PortType("int", casts=("float",), doc="an integer", color="#4caf50"))
BOOL = register_port_type(PortType("bool", doc="true or false", color="#ffeb3b"))
STRING = register_port_type(PortType("str", doc="text", color="#e0e0e0"))
VECTOR = register_port_type(PortType("vector", doc="a 3-vector (x, y, z)", color="#00bcd4"))
LIST = register_port_type(PortType("list", doc="a list of values", color="#9e9e9e"))
