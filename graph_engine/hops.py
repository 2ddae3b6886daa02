"""``hyparflow serve``: graph files as Grasshopper components, through McNeel's Hops.

Hops (a Grasshopper component) asks a server what a function takes and gives,
then sends it data trees to solve. This module speaks that protocol as the
Hops sources write and read it (``RemoteDefinition.cs``, ``HopsComponent.cs``
and the Resthopper ``IO/Schema.cs`` of compute.rhino3d; the ``ghhops-server``
package parses the same messages):

``GET /``
    every endpoint's metadata, as a JSON list;
``GET /<name>``
    one endpoint's metadata: ``Description``, ``Inputs`` (``Name``,
    ``Nickname``, ``Description``, ``ParamType``, ``AtLeast``, ``AtMost``,
    ``Default``, ``Minimum``, ``Maximum``), ``Outputs`` (``Name``,
    ``Nickname``, ``ParamType``), ``InputNames``, ``OutputNames``, and
    ``Warnings`` / ``Errors`` that Hops shows on the component;
``POST /solve``
    a request naming the endpoint in ``pointer``, with ``modelunits``,
    ``absolutetolerance`` and ``values``: one data tree per input,
    ``{"ParamName": name, "InnerTree": {"{0}": [{"type": ..., "data": ...}]}}``
    where ``data`` is always a JSON text (geometry: rhino3dm's ``Encode()``
    dictionary). The answer has the same shape: ``values`` (one tree per
    output, in the metadata's order), ``errors`` and ``warnings``.

One endpoint per graph file (its name is the file's stem). The graph's
``inputs`` are the component's inputs, its ``outputs`` the outputs. How a
value crosses the wire is looked up by type: a param's kind for the inputs,
a :class:`Codec` registered for the port type (or one of its parents) for the
outputs. The engine knows only the generic ones (numbers, integers, booleans,
text, vectors, lists); a node pack registers its own (:func:`register_codec`),
and so brings the geometry (surfaces, meshes, lines, curves) without the
engine knowing any.

Units: graphs are in metres. Inputs whose param has a length unit are
converted from the model's units, and geometry and outputs with a unit
(``Out.unit``) are converted to them: ``total_area`` reaches a millimetre
model in mm².

Safety: only the graph files given are served (a request names an endpoint,
never a path; ``path`` params are not offered); export nodes run only when the
server has an output folder, and then write only under ``<out>/<name>/``; a
request body over :data:`MAX_BODY_BYTES` is refused before it is read.
A malformed request is HTTP 400 with a one-line reason, a failing node a
component error with its message; nothing ever answers a traceback.
"""
from __future__ import annotations

import json
import logging
import math
import numbers
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from .cache import Cache
from .node import UNITS
from .types import PortType, port_type

__all__ = [
    "MAX_BODY_BYTES", "MAX_RESPONSE_BYTES", "UNIT_SYSTEMS", "Item", "Wire", "Codec", "register_codec", "codec_for",
    "EncodeError", "InputError", "RequestError", "ServeError", "Endpoint", "HopsApp", "HopsServer", "find_graphs",
    "serve",
]

log = logging.getLogger(__name__)

MAX_BODY_BYTES = 64 * 1024**2
"""Largest request body read (bytes); a larger one is refused from its Content-Length."""
MAX_RESPONSE_BYTES = 256 * 1024**2
"""Largest answer (bytes); an output that would not fit is refused by name, before it is encoded."""
MAX_SOLVES = 8
"""Solves running at the same time (more requests wait their turn)."""
INT32 = (-(2**31), 2**31 - 1)
_LIST_MAX = 2**31 - 1  # AtMost of a list input (ghhops writes the same)

#: Rhino's unit systems (``Rhino.UnitSystem`` names, as Hops sends them in ``modelunits``)
#: and how many of each make a metre.
UNIT_SYSTEMS = {
    "Angstroms": 1e10, "Nanometers": 1e9, "Microns": 1e6, "Millimeters": 1000.0, "Centimeters": 100.0,
    "Decimeters": 10.0, "Meters": 1.0, "Dekameters": 0.1, "Hectometers": 0.01, "Kilometers": 0.001,
    "Megameters": 1e-6, "Gigameters": 1e-9, "Microinches": 1 / 2.54e-8, "Mils": 1 / 2.54e-5,
    "Inches": 1 / 0.0254, "Feet": 1 / 0.3048, "Yards": 1 / 0.9144, "Miles": 1 / 1609.344,
    "PrinterPoints": 72 / 0.0254, "PrinterPicas": 6 / 0.0254, "NauticalMiles": 1 / 1852.0,
    "AstronomicalUnits": 1 / 1.495978707e11, "LightYears": 1 / 9.4607304725808e15,
    "Parsecs": 1 / 3.08567758149137e16,
}
_UNIT_NAMES = {k.lower(): k for k in UNIT_SYSTEMS}
_UNITLESS = ("", "none")  # a model without units: taken as metres
_SCHEMA_UNITS = "Millimeters"  # Resthopper's Schema default when a request names none
_DEFAULT_TOLERANCE = 0.001  # model units, Rhino's default, when a request gives none
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*\Z")


class ServeError(Exception):
    """The server cannot start (a bad graph file, name, folder or address): one line."""


class RequestError(Exception):
    """A request that cannot be served: HTTP ``status`` with a one-line reason."""

    def __init__(self, message: str, status: int = 400, *, first: str | None = None):
        super().__init__(message)
        self.status = status
        self.first = first  # an error Hops acts on, put before the reason ("Bad inputs")


class InputError(ValueError):
    """A value sent for an input is not one the graph can take (a component error)."""


class EncodeError(ValueError):
    """An output value cannot be sent (too large, not representable): a component error."""


# -- what crosses the wire ---------------------------------------------------------------------------
class Item(NamedTuple):
    """One item of a data tree: its .NET ``type`` name and its ``data``, parsed from JSON.

    ``data`` is the parsed JSON value (a number, a dict with ``X``, ``Y``, ``Z``,
    rhino3dm's ``Encode()`` dictionary); text that is not JSON stays the text.
    """

    type: str
    data: Any


@dataclass(frozen=True)
class Wire:
    """One request's conversion between the Rhino model and the graph (which is in metres).

    ``per_metre`` model units make a metre; ``tolerance`` is the model's
    absolute tolerance in model units (curves coming in are sampled to it).
    ``power`` is a unit's power of length (:data:`graph_engine.node.UNITS`).

    >>> w = Wire("Millimeters", 1000.0)
    >>> w.to_model(2.5), w.to_model(3.0, 2), w.from_model(1500.0), w.from_model(0.5, -1)
    (2500.0, 3000000.0, 1.5, 500.0)
    """

    units: str = "Meters"
    per_metre: float = 1.0
    tolerance: float = _DEFAULT_TOLERANCE
    max_points: int = 20_000_000

    def to_model(self, x, power: int = 1):
        """A graph quantity of length power ``power`` in model units (numbers and numpy arrays)."""
        if power == 0 or self.per_metre == 1.0:
            return x
        return x * self.per_metre**power if power > 0 else x / self.per_metre ** (-power)

    def from_model(self, x, power: int = 1):
        """A model quantity of length power ``power`` in the graph's units (metres)."""
        if power == 0 or self.per_metre == 1.0:
            return x
        return x / self.per_metre**power if power > 0 else x * self.per_metre ** (-power)

    def check_points(self, n: int, what: str) -> None:
        """Refuse more than ``max_points`` points (``--max-points``), naming ``what``."""
        if n > self.max_points:
            raise InputError(f"{what} would have {int(n):,} points, over the budget of {self.max_points:,} "
                             "(the server's --max-points)")

    def check_bytes(self, n: int, what: str) -> None:
        """Refuse an output whose encoding would take more than :data:`MAX_RESPONSE_BYTES`."""
        if n > MAX_RESPONSE_BYTES:
            raise EncodeError(f"{what} would take about {n / 2**20:,.0f} MiB, over the answer limit of "
                              f"{MAX_RESPONSE_BYTES // 2**20} MiB; send fewer patches (or a coarser mesh)")


Branch = list  # a list of (type, data text) pairs: one branch of a tree
Encoder = Callable[[Any, Wire, int], "list[Branch]"]
Decoder = Callable[["list[Item]", Wire, int], Any]


@dataclass(frozen=True)
class Codec:
    """How the values of one port type cross the Hops wire.

    Parameters
    ----------
    param_type : str
        The Grasshopper parameter type Hops makes for it (``ParamType``:
        ``"Number"``, ``"Surface"``, ``"Mesh"``, ...).
    encode : callable, optional
        ``encode(value, wire, power) -> branches``: the value (in metres) as a
        list of branches, each a list of ``(type, data)`` pairs where ``data`` is
        the item's JSON text. One branch goes out at the request's path, several
        at one sub-path each. ``power`` is the output's unit's power of length.
    decode : callable, optional
        ``decode(items, wire, power) -> value``: the :class:`Item` list of one
        input (all its branches, in path order) as the value the graph takes.
        Raise :class:`InputError` naming what is wrong.
    cache : bool
        Keep encoded values (by the identity of the value the engine holds for
        a content key): for geometry, whose encoding costs more than its computing.
    """

    param_type: str
    encode: Encoder | None = None
    decode: Decoder | None = None
    cache: bool = False


_CODECS: dict[str, Codec] = {}
_codec_lock = threading.Lock()


def register_codec(type_name: str, codec: Codec) -> Codec:
    """Use ``codec`` for the port type ``type_name`` and its subtypes (re-registering the same one is allowed).

    >>> register_codec("str", codec_for("str")) is codec_for("str")
    True
    """
    with _codec_lock:
        old = _CODECS.get(type_name)
        if old is not None and old != codec:
            raise ValueError(f"port type {type_name!r} already has a different Hops codec")
        _CODECS[type_name] = codec
    return codec


def codec_for(ptype: PortType | str) -> Codec | None:
    """The codec of a port type: its own, else the nearest parent's; None when there is none.

    >>> codec_for("int").param_type, codec_for("any")
    ('Integer', None)
    """
    seen: set[str] = set()
    level = [ptype.name if isinstance(ptype, PortType) else str(ptype)]
    while level:
        nxt: list[str] = []
        for name in level:
            if name in seen:
                continue
            seen.add(name)
            c = _CODECS.get(name)
            if c is not None:
                return c
            try:
                nxt.extend(port_type(name).parents)
            except KeyError:
                pass
        level = nxt
    return None


# -- the generic values: numbers, integers, booleans, text, vectors, lists ---------------------------
def _real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(float(x))


def _number_text(x: float, what: str) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise EncodeError(f"{what} is {x!r}, not a number Grasshopper can take")
    return repr(x)


def _xyz(v) -> str:
    x, y, z = (float(c) for c in v)
    return f'{{"X":{x!r},"Y":{y!r},"Z":{z!r}}}'


def _scalar(value):
    if hasattr(value, "shape") and getattr(value, "shape", None) == () and hasattr(value, "item"):
        return value.item()
    return value


def _encode_float(value, wire, power):
    value = _scalar(value)
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise EncodeError(f"expected a number, got {type(value).__name__}")
    return [[("System.Double", _number_text(wire.to_model(float(value), power), "the value"))]]


def _encode_int(value, wire, power):
    value = _scalar(value)
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise EncodeError(f"expected an integer, got {type(value).__name__}")
    if not INT32[0] <= int(value) <= INT32[1]:
        raise EncodeError(f"{int(value)} does not fit a Grasshopper Integer (32 bits)")
    return [[("System.Int32", str(int(value)))]]


def _encode_bool(value, wire, power):
    value = _scalar(value)
    if not isinstance(value, (bool, numbers.Integral)):
        raise EncodeError(f"expected true or false, got {type(value).__name__}")
    return [[("System.Boolean", "true" if value else "false")]]


def _encode_str(value, wire, power):
    return [[("System.String", json.dumps(str(value), ensure_ascii=False))]]


def _vector3(value, what: str):
    if hasattr(value, "tolist"):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(_real(c) for c in value):
        raise EncodeError(f"{what}: expected three finite numbers [x, y, z]")
    return value


def _encode_vector(value, wire, power):
    v = _vector3(value, "vector")
    return [[("Rhino.Geometry.Vector3d", _xyz(wire.to_model(float(c), power) for c in v))]]


def _encode_list(value, wire, power):
    """A list of numbers as one branch of numbers; a list of lists as one branch per element."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise EncodeError(f"expected a list, got {type(value).__name__}")

    def numbers_of(seq, where):
        out = []
        for k, x in enumerate(seq):
            x = _scalar(x)
            if not _real(x):
                raise EncodeError(f"{where}[{k}] is {type(x).__name__} {x!r:.40}, not a finite number")
            out.append(("System.Double", repr(float(wire.to_model(float(x), power)))))
        return out

    if value and all(isinstance(v, (list, tuple)) or hasattr(v, "tolist") for v in value):
        return [numbers_of(v.tolist() if hasattr(v, "tolist") else v, f"item {k}") for k, v in enumerate(value)]
    return [numbers_of(value, "item")]


register_codec("float", Codec("Number", _encode_float))
register_codec("int", Codec("Integer", _encode_int))
register_codec("bool", Codec("Boolean", _encode_bool))
register_codec("str", Codec("Text", _encode_str))
register_codec("vector", Codec("Vector", _encode_vector))
register_codec("list", Codec("Number", _encode_list))


_NUMBER_TYPES = frozenset(("System.Double", "System.Int32", "System.Int64", "System.Single", "System.Decimal"))
_XYZ_TYPES = frozenset(("Rhino.Geometry.Point3d", "Rhino.Geometry.Vector3d", "Rhino.Geometry.Point3f",
                        "Rhino.Geometry.Vector3f"))


def _expect(item: Item, types, what: str, k: int):
    if item.type not in types:
        want = " or ".join(sorted(types)[:2]) if len(types) <= 2 else sorted(types)[0]
        raise InputError(f"item {k} is a {item.type or 'value without a type'}, expected {want}")
    return item.data


def _decode_number(items, wire, power):
    x = _expect(items[0], _NUMBER_TYPES, "a number", 0)
    if not _real(x):
        raise InputError(f"expected a finite number, got {x!r:.40}")
    return wire.from_model(float(x), power)


def _decode_integer(items, wire, power):
    x = _expect(items[0], _NUMBER_TYPES, "an integer", 0)
    if not _real(x):
        raise InputError(f"expected an integer, got {x!r:.40}")
    return x


def _decode_bool(items, wire, power):
    x = _expect(items[0], {"System.Boolean"}, "true or false", 0)
    if isinstance(x, str) and x.lower() in ("true", "false"):
        x = x.lower() == "true"
    if not isinstance(x, bool):
        raise InputError(f"expected true or false, got {x!r:.40}")
    return x


def _decode_text(items, wire, power):
    x = _expect(items[0], {"System.String"}, "text", 0)
    return x if isinstance(x, str) else json.dumps(x)


def _point(item: Item, wire, power, k: int) -> list[float]:
    d = _expect(item, _XYZ_TYPES, "a point", k)
    if not isinstance(d, dict) or not all(_real(d.get(c)) for c in "XYZ"):
        raise InputError(f"item {k}: expected a point {{\"X\": x, \"Y\": y, \"Z\": z}} of finite numbers")
    return [float(wire.from_model(float(d[c]), power)) for c in "XYZ"]


def _decode_vector(items, wire, power):
    return _point(items[0], wire, power, 0)


def _decode_points(items, wire, power):
    wire.check_points(len(items), "the points")
    return [_point(it, wire, power, k) for k, it in enumerate(items)]


class _Kind(NamedTuple):
    param_type: str
    decode: Decoder
    many: bool  # a list of items (else one)


#: How a param of each kind comes in.
_PARAM_KINDS = {
    "float": _Kind("Number", _decode_number, False),
    "int": _Kind("Integer", _decode_integer, False),
    "bool": _Kind("Boolean", _decode_bool, False),
    "str": _Kind("Text", _decode_text, False),
    "choice": _Kind("Text", _decode_text, False),
    "vector": _Kind("Vector", _decode_vector, False),
    "points": _Kind("Point", _decode_points, True),
}


# -- data trees ------------------------------------------------------------------------------------------
def parse_path(key: str) -> tuple[int, ...]:
    """A data-tree path as Hops and compute write it (``{0;1}``, ``{ 0; 1; }``, ``0``).

    >>> parse_path("{0;2}"), parse_path("{ 3; }"), parse_path("0")
    ((0, 2), (3,), (0,))
    """
    text = key.replace(" ", "").strip("{}")
    try:
        path = tuple(int(t) for t in text.split(";") if t != "")
    except ValueError:
        raise RequestError(f"{key!r} is not a data-tree path like {{0}} or {{0;1}}") from None
    if any(p < 0 for p in path):
        raise RequestError(f"{key!r} is not a data-tree path like {{0}} or {{0;1}}")
    return path


def path_text(path: Sequence[int]) -> str:
    """``(0, 1) -> "{0;1}"`` (how Grasshopper writes a path).

    >>> path_text((0, 1)), path_text(())
    ('{0;1}', '{0}')
    """
    return "{" + ";".join(str(p) for p in (path or (0,))) + "}"


def _no_constants(name):
    raise ValueError(f"{name} is not a number JSON allows")


def _loads(text):
    return json.loads(text, parse_constant=_no_constants)


def _item(raw, where: str) -> Item:
    if not isinstance(raw, dict):
        raise RequestError(f"{where}: expected an item {{\"type\": ..., \"data\": ...}}, got {_kind(raw)}")
    t, d = raw.get("type"), raw.get("data")
    if not isinstance(t, str):
        raise RequestError(f"{where}: the item has no \"type\" text")
    if not isinstance(d, str):
        raise RequestError(f"{where}: \"data\" must be a JSON text (a string), got {_kind(d)}")
    try:
        data = _loads(d)
    except (ValueError, RecursionError):
        if t != "System.String":
            raise RequestError(f"{where}: \"data\" of a {t} is not JSON") from None
        data = d
    return Item(t, data)


def _kind(v) -> str:
    return {dict: "an object", list: "a list", str: "text", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, numbers.Number) else type(v).__name__)


def parse_tree(entry, where: str) -> tuple[str, dict[tuple[int, ...], list[Item]]]:
    """One ``values`` entry: ``(ParamName, {path: items})``; RequestError when malformed."""
    if not isinstance(entry, dict):
        raise RequestError(f"{where}: expected a data tree {{\"ParamName\": ..., \"InnerTree\": ...}}, "
                           f"got {_kind(entry)}")
    name = entry.get("ParamName")
    if not isinstance(name, str):
        raise RequestError(f"{where}: the data tree has no \"ParamName\" text")
    inner = entry.get("InnerTree", {})
    if inner is None:
        inner = {}
    if not isinstance(inner, dict):
        raise RequestError(f"{where} ({name}): \"InnerTree\" must be an object of paths, got {_kind(inner)}")
    tree = {}
    for key, items in inner.items():
        path = parse_path(key)
        if not isinstance(items, list):
            raise RequestError(f"{where} ({name}) {key}: expected a list of items, got {_kind(items)}")
        tree[path] = [_item(raw, f"{where} ({name}) {key}[{k}]") for k, raw in enumerate(items)]
    return name, tree


def _tree_text(name: str, branches: list[str], base: tuple[int, ...]) -> str:
    """An output's data tree as JSON text, from the JSON texts of its branches."""
    if len(branches) == 1:
        keys = [path_text(base)]
    else:
        keys = [path_text(base + (k,)) for k in range(len(branches))]
    inner = ",".join(f"{json.dumps(k)}:{b}" for k, b in zip(keys, branches))
    return f'{{"ParamName":{json.dumps(name)},"InnerTree":{{{inner}}}}}'


def _branch_text(branch: Branch) -> str:
    return "[" + ",".join(f'{{"type":{json.dumps(t)},"data":{json.dumps(d, ensure_ascii=False)}}}'
                          for t, d in branch) + "]"


# -- the request -------------------------------------------------------------------------------------------
@dataclass
class SolveRequest:
    """A parsed ``POST /solve`` body."""

    pointer: str
    wire: Wire
    values: dict[str, dict[tuple[int, ...], list[Item]]]
    raw: dict = field(default_factory=dict)


def parse_request(body: bytes, *, max_points: int = 20_000_000) -> SolveRequest:
    """The request's endpoint, units, tolerance and input trees; RequestError (400) when malformed."""
    try:
        text = body.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise RequestError(f"the request body is not UTF-8 (byte {e.start})") from None
    try:
        doc = _loads(text)
    except RecursionError:
        raise RequestError("the request body nests too deeply") from None
    except ValueError as e:
        raise RequestError(f"the request body is not JSON: {str(e).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise RequestError(f"the request body must be a JSON object, got {_kind(doc)}")
    algo = doc.get("algo")
    if algo not in (None, ""):
        raise RequestError("this server solves hyparflow graphs, not Grasshopper definitions sent as \"algo\"")
    pointer = doc.get("pointer")
    if not isinstance(pointer, str) or not pointer.strip("/ "):
        raise RequestError("the request names no endpoint (\"pointer\", e.g. \"thomsen\")")
    pointer = _endpoint_name(pointer)
    units = doc.get("modelunits", _SCHEMA_UNITS)
    if units is None:
        units = _SCHEMA_UNITS
    if not isinstance(units, str):
        raise RequestError(f"\"modelunits\" must be a Rhino unit system name, got {_kind(units)}")
    if units.strip().lower() in _UNITLESS:
        name, per_metre = units, 1.0
    else:
        found = _UNIT_NAMES.get(units.strip().lower())
        if found is None:
            raise RequestError(f"\"modelunits\" {units!r:.40} is not a Rhino unit system "
                               "(Millimeters, Centimeters, Meters, Inches, Feet, ...)")
        name = found
        per_metre = UNIT_SYSTEMS[name]
    tol = doc.get("absolutetolerance", 0)
    if tol is None:
        tol = 0
    if not _real(tol) or tol < 0:
        raise RequestError(f"\"absolutetolerance\" must be a number >= 0, got {tol!r:.40}")
    values = doc.get("values", [])
    if values is None:
        values = []
    if not isinstance(values, list):
        raise RequestError(f"\"values\" must be a list of data trees, got {_kind(values)}")
    trees: dict[str, dict] = {}
    for k, entry in enumerate(values):
        name_k, tree = parse_tree(entry, f"values[{k}]")
        if name_k in trees:
            raise RequestError(f"values[{k}]: a second data tree for {name_k!r}")
        trees[name_k] = tree
    wire = Wire(units, per_metre, float(tol) or _DEFAULT_TOLERANCE, max_points)
    return SolveRequest(pointer, wire, trees, doc)


def _endpoint_name(pointer: str) -> str:
    """``"thomsen"``, ``"/thomsen/"`` and ``"http://host:5000/thomsen"`` all name ``thomsen``."""
    p = pointer.strip()
    if "://" in p:
        p = p.split("://", 1)[1].partition("/")[2]
    p = p.split("?", 1)[0].strip("/")
    from urllib.parse import unquote

    return unquote(p)


# -- one graph behind one endpoint ---------------------------------------------------------------------
@dataclass
class _Input:
    name: str
    node: str
    param: str
    param_type: str
    decode: Decoder
    many: bool
    power: int
    meta: dict


@dataclass
class _Output:
    name: str
    node: str
    port: str
    codec: Codec
    power: int


def _json_value(v):
    if hasattr(v, "tolist"):
        v = v.tolist()
    return v


class Endpoint:
    """A graph file behind ``/<name>``: its metadata and its solves, one at a time.

    The graph is read again when its file changes. ``out_dir`` (None: export
    nodes do not run) is where the exports write.
    """

    def __init__(self, name: str, path, *, registry=None, cache: Cache | None = None, out_dir=None,
                 max_points: int = 20_000_000):
        self.name = name
        self.path = Path(path)
        self.registry = registry
        self.cache = cache if cache is not None else Cache()
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.max_points = int(max_points)
        self.lock = threading.Lock()
        self.error: str | None = None
        self._stamp = None
        self._load()

    # -- the graph -------------------------------------------------------------------------------------
    def _file_stamp(self):
        try:
            st = os.stat(self.path)
        except OSError:
            return None
        return (st.st_mtime_ns, st.st_size, st.st_ino)

    def _load(self) -> None:
        """Read the graph file (raises GraphFileError / OSError) and plan the component."""
        from . import load
        from .evaluate import Evaluator

        stamp = self._file_stamp()
        graph = load(self.path, registry=self.registry)
        self.graph = graph
        self.base = {}
        self.inputs: list[_Input] = []
        self.outputs: list[_Output] = []
        self.notes: list[str] = []
        for name, target in graph.inputs.items():
            nid, param = target.split(".", 1)
            inp = self._input(name, nid, param)
            if inp is not None:
                self.inputs.append(inp)
                self.base[name] = graph.node(nid).params.get(param)
        for name, source in graph.outputs.items():
            nid, port = source.split(".", 1)
            out = next((o for o in graph.outputs_of(nid) if o.name == port), None)
            ptype = graph.output_ports(nid)[port]
            codec = codec_for(ptype)
            if codec is None or codec.encode is None:
                self.notes.append(f"output {name!r} ({ptype.name}) is left out: Grasshopper has no type for it")
                continue
            self.outputs.append(_Output(name, nid, port, codec, UNITS.get(getattr(out, "unit", ""), 0)))
        all_exports = set(graph.export_nodes())
        self.exports = sorted(all_exports) if self.out_dir is not None else []
        self.idle = set() if self.out_dir is not None else {o.node for o in self.outputs if o.node in all_exports}
        self.targets = list(dict.fromkeys([o.node for o in self.outputs if o.node not in self.idle] + self.exports))
        self.order = graph.evaluation_order(self.targets) if self.targets else []
        out = self.out_dir / self.name if self.out_dir is not None else None
        self.evaluator = Evaluator(graph, out_dir=out, max_points=self.max_points, allow_outside_out=False,
                                   cache=self.cache)
        self._metadata: dict | None = None
        self._stamp = stamp
        self.error = None

    def _input(self, name: str, nid: str, param: str) -> _Input | None:
        graph = self.graph
        spec = graph.param_spec(nid, param)
        link = graph.link_to(f"{nid}.{param}")
        if link is not None:
            self.notes.append(f"input {name!r} is left out: {nid}.{param} is linked from {link.src}")
            return None
        if spec.kind == "path":
            self.notes.append(f"input {name!r} is left out: requests cannot name files")
            return None
        kind = _PARAM_KINDS.get(spec.kind)
        if kind is None:  # pragma: no cover - a kind added to Param without a way in
            self.notes.append(f"input {name!r} ({spec.kind}) is left out: Grasshopper has no type for it")
            return None
        param_type, decode, many = kind
        if spec.kind == "points":  # the points a node turns into its one output: that output's type comes in
            outs = graph.outputs_of(nid)
            codec = codec_for(outs[0].type) if len(outs) == 1 else None
            if codec is not None and codec.decode is not None:
                param_type, decode, many = codec.param_type, codec.decode, False
        power = UNITS.get(spec.unit, 0)
        value = _json_value(graph.node(nid).params.get(param))
        optional = power != 0 or spec.kind == "points"
        unit = f" [{spec.unit}]" if spec.unit else ""
        doc = spec.doc or f"{nid}.{param}"
        if param_type == "Curve":
            doc += "; a polyline gives its vertices, any other curve points within the model's tolerance"
        if power:
            shown = f"{len(value)} points" if spec.kind == "points" else f"{value!r} {spec.unit}"
            desc = f"{doc} (in the model's units; unconnected: the graph's {shown})"
        else:
            desc = doc + unit
        if spec.kind == "choice":
            desc += f"; one of {', '.join(map(str, spec.choices))}"
        default = None
        if not optional:
            default = {"X": value[0], "Y": value[1], "Z": value[2]} if spec.kind == "vector" else value
        meta = {
            "Name": name,
            "Nickname": name,
            "Description": desc,
            "ParamType": param_type,
            "AtLeast": 0 if optional else 1,
            "AtMost": _LIST_MAX if many else 1,
            "Default": default,
            "Minimum": spec.min if not power and spec.kind in ("float", "int") else None,
            "Maximum": spec.max if not power and spec.kind in ("float", "int") else None,
        }
        return _Input(name, nid, param, param_type, decode, many, power, meta)

    def refresh(self) -> None:
        """Read the graph file again if it changed since it was read (call under ``lock``)."""
        stamp = self._file_stamp()
        if stamp == self._stamp:
            return
        from .fileformat import GraphFileError

        try:
            self._load()
        except (GraphFileError, OSError) as e:
            self._stamp = stamp
            self.error = f"the graph file {str(self.path)!r} changed and cannot be used: {_one_line(e)}"

    # -- metadata ------------------------------------------------------------------------------------------
    def metadata(self) -> dict:
        """The component's description (what ``GET /<name>`` answers)."""
        if self.error is not None:
            return {"Uri": f"/{self.name}", "Name": self.name, "Nickname": self.name, "Description": self.error,
                    "Category": "hyparflow", "Subcategory": "graphs", "InputNames": [], "OutputNames": [],
                    "Inputs": [], "Outputs": [], "Warnings": [], "Errors": [self.error]}
        if self._metadata is None:
            meta = self.graph.meta
            title, text = str(meta.get("title") or self.name), str(meta.get("description") or "")
            self._metadata = {
                "Uri": f"/{self.name}",
                "Name": self.name,
                "Nickname": self.name,
                "Description": f"{title}\n{text}" if text else title,
                "Category": "hyparflow",
                "Subcategory": "graphs",
                "InputNames": [i.name for i in self.inputs],
                "OutputNames": [o.name for o in self.outputs],
                "Inputs": [i.meta for i in self.inputs],
                "Outputs": [{"Name": o.name, "Nickname": o.name, "ParamType": o.codec.param_type}
                            for o in self.outputs],
                "Warnings": list(self.notes),
                "Errors": [],
            }
        return self._metadata

    # -- solving ----------------------------------------------------------------------------------------------
    def solve(self, req: SolveRequest, encoded: Cache | None = None) -> tuple[list[str], list[str], list[str]]:
        """``(output tree texts, errors, warnings)`` of one request (RequestError for unknown inputs)."""
        wire = req.wire
        with self.lock:
            self.refresh()
            if self.error is not None:
                return [], [self.error], []
            known = {i.name for i in self.inputs}
            unknown = [n for n in req.values if n not in known]
            if unknown:
                raise RequestError(
                    f"{self.name!r} has no input {unknown[0]!r} (inputs: {sorted(known)}); refresh the component",
                    500, first="Bad inputs")
            errors: list[str] = []
            paths: set[str] = set()
            for inp in self.inputs:
                tree = req.values.get(inp.name, {})
                items = [it for p in sorted(tree) for it in tree[p]]
                paths.update(p for p in tree if tree[p])
                try:
                    value = self._decode(inp, items, wire)
                    self.graph.set_param(inp.node, inp.param, value)
                except (InputError, ValueError) as e:
                    errors.append(f"input {inp.name!r}: {_one_line(e)}")
                except Exception as e:  # a decoder's bug: the input's error, never a traceback
                    log.debug("decoding input %s failed", inp.name, exc_info=True)
                    errors.append(f"input {inp.name!r}: internal error: {type(e).__name__}: {_one_line(e)}")
            base = next(iter(paths)) if len(paths) == 1 else (0,)
            outputs = self.outputs
            if errors:
                return [_tree_text(o.name, [], base) for o in outputs], errors, []
            states = self.evaluator.evaluate(self.targets, run_exports=bool(self.exports)) if self.targets else {}
            warnings: list[str] = []
            for nid in self.order:
                st = states.get(nid)
                if st is None:
                    continue
                label = f"node {nid!r} ({self.graph.node(nid).type_id})"
                if st.status == "error":
                    errors.extend(f"{label}: {m}" for m in st.messages)
                elif st.status == "warning":
                    warnings.extend(f"{label}: {m}" for m in st.messages)
            values: list[dict] = []
            for o in outputs:
                st = states.get(o.node)
                if o.node in self.idle:
                    warnings.append(f"output {o.name!r}: the export node {o.node!r} writes only when the server "
                                    "has an output folder (--out)")
                if st is None or not st.ok:
                    values.append(None)
                    if st is not None and st.status == "stale" and o.node not in self.idle:
                        errors.append(f"output {o.name!r}: node {o.node!r} was not evaluated")
                    continue
                values.append(self.evaluator.value(o.node, o.port))
        texts = []
        total = 0
        for o, value in zip(outputs, values):
            branches: list[str] = []
            if value is not None:
                try:
                    branches = self._encode(o, value, wire, encoded)
                    size = sum(len(b) for b in branches)
                    if total + size > MAX_RESPONSE_BYTES:
                        wire.check_bytes(total + size, f"output {o.name!r} with the outputs before it")
                    total += size
                except (EncodeError, InputError) as e:
                    errors.append(f"output {o.name!r}: {_one_line(e)}")
                    branches = []
                except Exception as e:  # a codec's bug: the output's error, never a traceback
                    log.debug("encoding output %s failed", o.name, exc_info=True)
                    errors.append(f"output {o.name!r}: internal error: {type(e).__name__}: {_one_line(e)}")
                    branches = []
            texts.append(_tree_text(o.name, branches, base))
        return texts, errors, warnings

    def _decode(self, inp: _Input, items: list[Item], wire: Wire):
        if not items:  # nothing connected: the graph's own value
            return self.base[inp.name]
        if not inp.many and len(items) > 1:
            raise InputError(f"takes one value, got {len(items)}")
        value = inp.decode(items, wire, inp.power)
        spec = self.graph.param_spec(inp.node, inp.param)
        try:
            return spec.validate(value)
        except ValueError as e:
            if inp.power and wire.per_metre != 1.0:
                raise InputError(f"{_one_line(e)} (in metres; the model's units are {wire.units})") from None
            raise

    def _encode(self, o: _Output, value, wire: Wire, encoded: Cache | None) -> list[str]:
        codec = o.codec
        key = None
        if codec.cache and encoded is not None:
            key = (id(codec), id(value), wire.per_metre, o.power)
            hit = encoded.get(key)
            if hit is not None and hit[0] is value:
                return hit[1]
        branches = [_branch_text(b) for b in codec.encode(value, wire, o.power)]
        if key is not None:
            encoded.put(key, (value, branches), 256 + sum(len(b) for b in branches))  # type: ignore[union-attr]
        return branches


def _one_line(e) -> str:
    text = str(e).strip() or type(e).__name__
    return " ".join(text.split("\n")[0].split()) if "\n" in text else text


# -- the set of endpoints, without HTTP ----------------------------------------------------------------
def find_graphs(paths: Iterable, *, registry=None, warn: Callable[[str], None] | None = None) -> dict[str, Path]:
    """``{name: file}`` for graph files and folders of graph files (``*.json``, not recursive).

    A file given by name must be a graph file (ServeError otherwise); in a folder,
    files that are not are skipped with a warning. Names are the file stems and
    must be unique and URL-safe.
    """
    from .fileformat import GraphFileError

    found: dict[str, Path] = {}

    def add(p: Path, explicit: bool):
        name = p.stem
        why = None
        if not _NAME.match(name) or name == "solve":
            why = f"its name {name!r} cannot be an endpoint (letters, digits, '_', '.', '-'; not 'solve')"
        elif name in found:
            why = f"a second graph named {name!r} (the first is {str(found[name])!r})"
        if why is None:
            try:
                from . import load

                load(p, registry=registry)
            except (GraphFileError, OSError) as e:
                why = _one_line(e)
        if why is not None:
            if explicit:
                raise ServeError(f"{str(p)!r}: {why}")
            if warn is not None:
                warn(f"skipping {str(p)!r}: {why}")
            return
        found[name] = p

    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            files = sorted(q for q in p.glob("*.json") if q.is_file())
            if not files:
                raise ServeError(f"the folder {str(p)!r} holds no graph files (*.json)")
            for q in files:
                add(q, False)
        elif p.is_file():
            add(p, True)
        else:
            raise ServeError(f"{str(p)!r} is neither a graph file nor a folder")
    if not found:
        raise ServeError("no graph files to serve")
    return found


class HopsApp:
    """Every endpoint, and what each request gets: ``(status, JSON bytes)``; no HTTP here."""

    def __init__(self, files: dict[str, Path], *, registry=None, out_dir=None, max_points: int = 20_000_000,
                 cache: Cache | None = None, encoded_budget: int = 512 * 1024**2):
        self.cache = cache if cache is not None else Cache()
        self.encoded = Cache(encoded_budget)
        self.max_points = int(max_points)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.endpoints = {
            name: Endpoint(name, path, registry=registry, cache=self.cache, out_dir=self.out_dir,
                           max_points=max_points)
            for name, path in files.items()
        }
        self.slots = threading.BoundedSemaphore(MAX_SOLVES)  # taken by the HTTP server around each solve

    def get(self, path: str) -> tuple[int, bytes]:
        """``GET``: the list of endpoints (``/``) or one endpoint's metadata."""
        name = _endpoint_name(path)
        if name == "":
            metas = []
            for each in self.endpoints.values():
                with each.lock:
                    each.refresh()
                    metas.append(each.metadata())
            return 200, _dumps(metas)
        if name == "solve":
            return 405, _dumps(_io_error("send solve requests with POST"))
        ep = self.endpoints.get(name)
        if ep is None:
            return 404, _dumps(_io_error(self._unknown(name)))
        with ep.lock:
            ep.refresh()
            return 200, _dumps(ep.metadata())

    def _unknown(self, name: str) -> str:
        return f"no graph {name!r:.80} here; endpoints: {', '.join(sorted(self.endpoints))}"

    def solve(self, body: bytes) -> tuple[int, bytes, str]:
        """``POST /solve``: ``(status, answer, one-line summary for the log)``."""
        t0 = time.perf_counter()
        try:
            req = parse_request(body, max_points=self.max_points)
            ep = self.endpoints.get(req.pointer)
            if ep is None:
                raise RequestError(self._unknown(req.pointer), 404)
            texts, errors, warnings = ep.solve(req, self.encoded)
        except RequestError as e:
            errs = ([e.first] if e.first else []) + [str(e)]
            return e.status, _dumps({"values": [], "errors": errs, "warnings": []}), f"{e.status}: {e}"
        doc = req.raw
        head = {
            "absolutetolerance": doc.get("absolutetolerance", 0) if _real(doc.get("absolutetolerance", 0)) else 0,
            "angletolerance": doc.get("angletolerance", 0) if _real(doc.get("angletolerance", 0)) else 0,
            "modelunits": req.wire.units,
            "dataversion": doc.get("dataversion", 7) if isinstance(doc.get("dataversion", 7), int) else 7,
            "algo": None,
            "pointer": req.pointer,
            "cachesolve": bool(doc.get("cachesolve", False)),
        }
        text = (json.dumps(head, ensure_ascii=False)[:-1] + ',"values":[' + ",".join(texts) + "],"
                + '"warnings":' + json.dumps(warnings, ensure_ascii=False)
                + ',"errors":' + json.dumps(errors, ensure_ascii=False) + "}")
        ms = (time.perf_counter() - t0) * 1e3
        summary = f"{req.pointer} {ms:.1f} ms" + (f", {len(errors)} error(s)" if errors else "")
        return 200, text.encode("utf-8"), summary


def _io_error(message: str) -> dict:
    return {"Description": message, "InputNames": [], "OutputNames": [], "Inputs": [], "Outputs": [],
            "Warnings": [], "Errors": [message], "values": [], "errors": [message]}


def _dumps(doc) -> bytes:
    return json.dumps(doc, ensure_ascii=False, allow_nan=False).encode("utf-8")


# -- HTTP --------------------------------------------------------------------------------------------------
def _handler_class(app: HopsApp, say: Callable[[str], None]):
    from http.server import BaseHTTPRequestHandler

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"  # keep-alive and 100-continue, as .NET's HttpClient expects
        server_version = "hyparflow-serve"
        # seconds a connection may sit idle (or trickle a body): longer than HTTP clients keep idle
        # connections (.NET Framework: 100 s), so that a client never sends on one closed under it
        timeout = 300

        def log_message(self, format, *args):  # the server prints its own one-liners
            pass

        def _send(self, status: int, body: bytes, *, close: bool = False, head: bool = False) -> None:
            self.send_response(status)
            self.send_header("Content-Type", "application/json; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            if close:
                self.send_header("Connection", "close")
                self.close_connection = True
            self.end_headers()
            if not head:
                self.wfile.write(body)

        def _refuse(self, status: int, message: str) -> None:
            say(f"POST {self.path[:80]} {status}: {message}")
            self._send(status, _dumps({"values": [], "errors": [message], "warnings": []}), close=True)

        def _length(self) -> int | None:
            """The body's length from its headers, or None after answering why it is refused."""
            if self.headers.get("Transfer-Encoding"):
                self._refuse(411, "send the request with a Content-Length (chunked bodies are not read)")
                return None
            raw = self.headers.get("Content-Length")
            if raw is None:
                self._refuse(411, "send the request with a Content-Length")
                return None
            try:
                n = int(raw.strip())
            except ValueError:
                n = -1
            if n < 0:
                self._refuse(400, f"Content-Length {raw[:20]!r} is not a byte count")
                return None
            if n > MAX_BODY_BYTES:
                self._refuse(413, f"the request body of {n:,} bytes is over the limit of "
                                  f"{MAX_BODY_BYTES // 2**20} MiB")
                return None
            return n

        def handle_expect_100(self):  # refuse a large body before the client sends it
            if self.command == "POST" and self._route() == "/solve" and self._length() is None:
                return False
            return super().handle_expect_100()

        def _route(self) -> str:
            return "/" + self.path.split("?", 1)[0].strip("/")

        def _get(self, head: bool) -> None:
            try:
                status, body = app.get(self.path)
            except Exception as e:  # never a traceback
                log.debug("GET %s failed", self.path, exc_info=True)
                status, body = 500, _dumps(_io_error(f"internal error: {type(e).__name__}: {_one_line(e)}"))
            self._send(status, body, head=head)

        def do_GET(self):
            self._get(False)

        def do_HEAD(self):
            self._get(True)

        def do_POST(self):
            if self._route() != "/solve":
                self._refuse(405, "Hops solves with POST /solve; GET /<name> describes an endpoint")
                return
            n = self._length()
            if n is None:
                return
            try:
                with app.slots:  # bodies are read, and solved, MAX_SOLVES at a time
                    body = self.rfile.read(n)
                    if len(body) < n:
                        self.close_connection = True
                        return
                    status, answer, summary = app.solve(body)
            except (ConnectionError, TimeoutError):  # the client went away, or stopped sending
                self.close_connection = True
                return
            except Exception as e:  # never a traceback
                log.debug("solve failed", exc_info=True)
                status, summary = 500, f"internal error: {type(e).__name__}: {_one_line(e)}"
                answer = _dumps({"values": [], "errors": [summary], "warnings": []})
            say(f"solve {summary}")
            self._send(status, answer)

    return Handler


class HopsServer:
    """The HTTP server of a :class:`HopsApp`: one thread per connection, one lock per graph.

    ``port=0`` takes a free port (see :attr:`port`). Use :meth:`start` for a
    background thread (tests), :meth:`serve_forever` to block; :meth:`close` stops it.
    """

    def __init__(self, app: HopsApp, host: str = "127.0.0.1", port: int = 5000,
                 say: Callable[[str], None] | None = None):
        import socket
        from http.server import ThreadingHTTPServer

        self.app = app
        say_line: Callable[[str], None] = say or (lambda line: None)

        class Server(ThreadingHTTPServer):
            daemon_threads = True
            address_family = socket.AF_INET6 if ":" in host else socket.AF_INET

            def handle_error(self, request, client_address):  # one line, never a traceback
                exc = sys.exc_info()[1]
                if not isinstance(exc, (ConnectionError, TimeoutError)):
                    say_line(f"connection from {client_address[0]}: {type(exc).__name__}: {_one_line(exc)}")

        try:
            self.httpd = Server((host, port), _handler_class(app, say_line))
        except OSError as e:
            raise ServeError(f"cannot listen on {host}:{port}: {e.strerror or e}") from None
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return int(self.httpd.server_address[1])

    @property
    def host(self) -> str:
        return str(self.httpd.server_address[0])

    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host else f"[{self.host}]"
        return f"http://{host}:{self.port}/"

    def start(self) -> HopsServer:
        """Serve on a background thread."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="hyparflow-serve", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def close(self) -> None:
        """Stop serving and close the socket."""
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(timeout=10)
            self._thread = None
        self.httpd.server_close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _is_loopback(host: str) -> bool:
    return host in ("localhost", "::1") or host.startswith("127.")


def serve(paths: Sequence, *, host: str = "127.0.0.1", port: int = 5000, out_dir=None,
          max_points: int = 20_000_000, registry=None, out=None, err=None) -> int:
    """``hyparflow serve``: serve the graph files (and folders of them) until interrupted; returns 0."""
    out = out or (lambda line: print(line, flush=True))
    err = err or (lambda line: print(line, file=sys.stderr, flush=True))
    if not 0 <= int(port) <= 65535:
        raise ServeError(f"--port {port} is not a port number (0 to 65535)")
    if out_dir is not None and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise ServeError(f"--out {str(out_dir)!r} is a file, not a folder")
    files = find_graphs(paths, registry=registry, warn=lambda m: err(f"hyparflow: warning: {m}"))
    app = HopsApp(files, registry=registry, out_dir=out_dir, max_points=max_points)
    server = HopsServer(app, host, port, say=err)
    if not _is_loopback(host):
        err(f"hyparflow: warning: serving on {host}, not on this machine only: anyone who can reach "
            f"port {server.port} can run these graphs" + (" and write exports" if out_dir is not None else ""))
    out(f"hyparflow serve: {len(app.endpoints)} graph(s) at {server.url} (Ctrl+C stops)")
    for name, ep in app.endpoints.items():
        out(f"  {server.url}{name}  {ep.graph.meta.get('title') or ''}".rstrip())
        for note in ep.notes:
            out(f"    {note}")
    out("exports write under " + str(Path(out_dir).resolve()) if out_dir is not None
        else "exports do not run (give --out DIR to let them write there)")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        out("stopped")
    finally:
        server.close()
    return 0
