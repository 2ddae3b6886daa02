"""Declaring node types: ports and parameters as data, compute as a plain function.

A node type is a subclass of :class:`Node` with class attributes only::

    class Add(Node):
        '''Add two numbers.'''
        type_id = "math.add"
        version = 1
        inputs = (In("a", FLOAT, default=0.0, optional=True), In("b", FLOAT, default=0.0, optional=True))
        outputs = (Out("value", FLOAT),)

        def compute(self, ctx, a, b):
            return {"value": a + b}

Every :class:`Param` is also an input port of the same name (Grasshopper's habit:
a slider may drive any parameter); a link to it overrides the stored value, and
the linked value is validated like a typed-in one. ``compute`` receives every
input and every parameter by name and returns a dict of outputs by name.

>>> alpha = Param("alpha", "float", 0.6, min=0.0, max=1.5, unit="rad")
>>> alpha.validate(1), alpha.port_type.name
(1.0, 'float')
>>> alpha.validate(2)
Traceback (most recent call last):
...
graph_engine.node.ParamError: param 'alpha': must be <= 1.5, got 2
"""
from __future__ import annotations

import math
import numbers
import os
import stat
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from .names import is_identifier, is_type_id, type_category, type_name
from .options import EvalOptions
from .types import ANY, BOOL, FLOAT, INT, LIST, STRING, VECTOR, PortType, port_type

__all__ = ["In", "Out", "Param", "Node", "NodeContext", "NodeError", "ParamError", "Cancelled", "PointLedger", "UNITS"]


class NodeError(Exception):
    """A node's compute failed for a reason worth showing the user as is."""


class ParamError(NodeError, ValueError):
    """A parameter value is of the wrong kind or out of range."""


class Cancelled(Exception):
    """Raised inside compute (by ``ctx.check_cancelled``) when evaluation is cancelled."""


@dataclass(frozen=True)
class In:
    """An input port."""

    name: str
    type: PortType | str = ANY
    doc: str = ""
    optional: bool = False
    default: Any = None

    def __post_init__(self):
        object.__setattr__(self, "type", port_type(self.type))


#: The units an output port may declare (``Out.unit``), each with its power of length:
#: lengths are in metres, so a value in ``"m^2"`` scales by the square of a change of
#: length unit (``hyparflow serve`` gives ``total_area`` to a millimetre model in mm²).
#: Angles and ``""`` (a count, a ratio, anything without a unit) never scale.
UNITS = {"": 0, "m": 1, "m^2": 2, "m^3": 3, "1/m": -1, "1/m^2": -2, "rad": 0, "deg": 0}


@dataclass(frozen=True)
class Out:
    """An output port; ``unit`` is one of :data:`UNITS` (``""``: none)."""

    name: str
    type: PortType | str = ANY
    doc: str = ""
    unit: str = ""

    def __post_init__(self):
        object.__setattr__(self, "type", port_type(self.type))
        if self.unit not in UNITS:
            raise ValueError(f"output {self.name!r}: unknown unit {self.unit!r}; units: {list(UNITS)}")


_KIND_TYPES = {
    "float": FLOAT,
    "int": INT,
    "bool": BOOL,
    "str": STRING,
    "choice": STRING,
    "path": STRING,
    "vector": VECTOR,
    "points": LIST,
    "rows": LIST,
}


@dataclass(frozen=True)
class Param:
    """A typed parameter: what a slider, spin box, check box or text field edits.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``choice``, ``path``,
    ``vector`` (three floats), ``points`` (a list of three-float points) or
    ``rows`` (a table: a list of at most ``max_rows`` rows of ``width`` finite
    numbers each, integers kept as integers).
    Values are stored in graph files as JSON (vectors, points and rows as lists).
    ``min_exclusive`` / ``max_exclusive`` make a bound open: the value must be
    strictly above ``min`` / below ``max`` (alpha in (0, pi/2)).
    ``deprecated=True`` marks a param kept for old files: it is still read from files
    and ``--set``, validated, passed to ``compute`` and saved like any other;
    ``hyparflow nodes`` lists it as ``(deprecated)`` and an editor may hide it.
    """

    name: str
    kind: str
    default: Any
    min: float | None = None
    max: float | None = None
    step: float | None = None
    choices: tuple = ()
    unit: str = ""
    doc: str = ""
    min_count: int = 0  # for kind "points": fewest points accepted
    min_exclusive: bool = False  # the value must be > min (an open bound), not >= min
    max_exclusive: bool = False  # the value must be < max, not <= max
    width: int = 0  # for kind "rows": the numbers in every row (>= 1)
    max_rows: int = 10_000  # for kind "rows": most rows accepted
    deprecated: bool = False  # kept for old files: accepted and saved, listed as deprecated

    def __post_init__(self):
        if self.kind not in _KIND_TYPES:
            raise ValueError(f"param {self.name!r}: unknown kind {self.kind!r}")
        if self.kind == "rows" and not (type(self.width) is int and self.width >= 1
                                        and type(self.max_rows) is int and self.max_rows >= 0):
            raise ValueError(f"param {self.name!r}: kind 'rows' needs an integer width >= 1 and max_rows >= 0, "
                             f"got width={self.width!r}, max_rows={self.max_rows!r}")
        object.__setattr__(self, "choices", tuple(self.choices))
        # the default must itself be valid
        object.__setattr__(self, "default", self.validate(self.default))

    @property
    def port_type(self) -> PortType:
        return _KIND_TYPES[self.kind]

    def validate(self, value: Any) -> Any:
        """Return ``value`` coerced to this kind (JSON-friendly), or raise ParamError.

        The message names the parameter and the value.
        """
        k = self.kind
        t = type(value)
        if (t is float and k == "float" and math.isfinite(value)) or (t is int and k == "int"):
            # the common case of a linked number, without the numbers ABCs (slow isinstance)
            if ((self.min is None or value > self.min or (value == self.min and not self.min_exclusive))
                    and (self.max is None or value < self.max or (value == self.max and not self.max_exclusive))):
                return value
        bad = lambda why: ParamError(f"param {self.name!r}: {why}, got {_short(value)}")  # noqa: E731
        if k == "bool":
            if isinstance(value, bool):
                return value
            if isinstance(value, numbers.Integral) and value in (0, 1):
                return bool(value)
            raise bad("expected true or false")
        if k in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                try:  # numpy scalars and 0-d arrays
                    import numpy as np

                    if isinstance(value, np.ndarray) and value.shape == ():
                        value = value.item()
                    else:
                        raise TypeError
                except Exception:
                    raise bad(f"expected a number ({k})") from None
                if isinstance(value, bool) or not isinstance(value, numbers.Real):
                    raise bad(f"expected a number ({k})")
            if k == "int":
                if isinstance(value, numbers.Integral):
                    v: Any = int(value)
                elif float(value).is_integer():
                    v = int(float(value))
                else:
                    raise bad("expected an integer")
            else:
                v = float(value)
                if not math.isfinite(v):
                    raise bad("expected a finite number")
            if self.min is not None and (v <= self.min if self.min_exclusive else v < self.min):
                raise bad(f"must be {'>' if self.min_exclusive else '>='} {self.min}")
            if self.max is not None and (v >= self.max if self.max_exclusive else v > self.max):
                raise bad(f"must be {'<' if self.max_exclusive else '<='} {self.max}")
            return v
        if k in ("str", "path"):
            if not isinstance(value, str):
                raise bad("expected text")
            if "\x00" in value:
                raise bad("text contains a NUL character")
            return value
        if k == "choice":
            if value not in self.choices:
                raise bad(f"expected one of {list(self.choices)}")
            return value
        if k == "vector":
            return _vector(value, bad)
        if k == "points":
            if not isinstance(value, (list, tuple)) and not hasattr(value, "tolist"):
                raise bad("expected a list of [x, y, z] points")
            if hasattr(value, "tolist"):
                value = value.tolist()
            pts = [_vector(p, bad) for p in value]
            if len(pts) < self.min_count:
                raise bad(f"expected at least {self.min_count} points")
            return pts
        if k == "rows":
            return _rows(value, self.name, self.width, self.max_rows)
        raise AssertionError(k)  # pragma: no cover


def _rows(value, name: str, width: int, max_rows: int) -> list:
    """A list of rows of ``width`` finite numbers (ints stay ints, other reals become floats).

    >>> pins = Param("pins", "rows", [], width=3, max_rows=2)
    >>> pins.validate([[1, 2, 0.5], (3, 4.0, -1)])
    [[1, 2, 0.5], [3, 4.0, -1]]
    >>> pins.validate([[1, 2, 0.5], [1, 2]])
    Traceback (most recent call last):
    ...
    graph_engine.node.ParamError: param 'pins': row 1: expected 3 finite numbers, got [1, 2]
    >>> pins.validate([[0, 0, 0]] * 3)
    Traceback (most recent call last):
    ...
    graph_engine.node.ParamError: param 'pins': expected at most 2 rows, got 3 rows
    """
    if hasattr(value, "tolist"):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ParamError(f"param {name!r}: expected a list of rows of {width} numbers, got {_short(value)}")
    if len(value) > max_rows:
        raise ParamError(f"param {name!r}: expected at most {max_rows} rows, got {len(value)} rows")
    out = []
    for k, row in enumerate(value):
        if hasattr(row, "tolist"):
            row = row.tolist()
        if not isinstance(row, (list, tuple)) or len(row) != width:
            raise ParamError(f"param {name!r}: row {k}: expected {width} finite numbers, got {_short(row)}")
        cells = []
        for c in row:
            if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(float(c)):
                raise ParamError(f"param {name!r}: row {k}: expected {width} finite numbers, got {_short(row)}")
            cells.append(int(c) if isinstance(c, numbers.Integral) else float(c))
        out.append(cells)
    return out


def _vector(value, bad):
    if hasattr(value, "tolist"):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise bad("expected a vector [x, y, z]")
    out = []
    for c in value:
        if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(float(c)):
            raise bad("expected a vector of three finite numbers")
        out.append(float(c))
    return out


def _short(value: Any, limit: int = 80) -> str:
    try:
        text = repr(value)
    except Exception:  # pragma: no cover
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class PointLedger:
    """The points the nodes inside subgraph instances hold, added up over one evaluation.

    Each instance's nodes pass ``check_size`` on their own; together, across
    every instance of one evaluation, they stay within ``max_points`` too.
    """

    def __init__(self, limit: int):
        self.limit = int(limit)
        self.total = 0
        self._lock = threading.Lock()

    def reset(self, limit: int) -> None:
        with self._lock:
            self.limit, self.total = int(limit), 0

    def charge(self, n_points: int, what: str) -> None:
        with self._lock:
            total = self.total + int(n_points)
            if total > self.limit:
                raise NodeError(
                    f"{what} would bring the subgraph instances of this evaluation to {total:,} points "
                    f"together, over the budget of {self.limit:,} (raise it with --max-points)"
                )
            self.total = total


class NodeContext:
    """What a running compute may ask of the engine.

    Attributes
    ----------
    node_id, type_id : str
    options : EvalOptions
        The evaluation's settings; ``out_dir``, ``max_points``,
        ``allow_outside_out`` and ``allow_outside_in`` are its fields.
    out_dir : Path or None
        Where export nodes write (``output_path`` resolves under it).
    max_points : int
        Size guard: ``check_size`` refuses outputs larger than this.
    base_dir : Path or None
        Folder of the graph file (subgraph paths and ``input_path`` are relative to it).
    registry : Registry or None
        The graph's registry (nested graphs resolve their types in it).
    cache : Cache or None
        The evaluator's result cache (nested evaluations share it).
    signature_token : str
        The token of the instance's signature (see :meth:`Node.signature`):
        which version of the content behind its ports the evaluation planned for.
    """

    def __init__(
        self,
        node_id: str,
        type_id: str,
        *,
        options: EvalOptions | None = None,
        out_dir: Path | None = None,
        base_dir: Path | None = None,
        max_points: int | None = None,
        allow_outside_out: bool | None = None,
        allow_outside_in: bool | None = None,
        cancel_event=None,
        meta: dict | None = None,
        registry=None,
        cache=None,
    ):
        opts = options if options is not None else EvalOptions()
        given = {"out_dir": out_dir, "max_points": max_points, "allow_outside_out": allow_outside_out,
                 "allow_outside_in": allow_outside_in}
        given = {k: v for k, v in given.items() if v is not None}
        if given:
            opts = opts.replace(**given)
        self.node_id = node_id
        self.type_id = type_id
        self.options = opts
        self.out_dir = opts.out_dir
        self.base_dir = Path(base_dir) if base_dir is not None else None
        self.max_points = opts.max_points
        self.allow_outside_out = opts.allow_outside_out
        self.allow_outside_in = opts.allow_outside_in
        self.meta = dict(meta or {})
        self._cancel = cancel_event
        self.registry = registry  # the graph's Registry (subgraphs resolve types in it)
        self.cache = cache  # the evaluator's Cache (nested evaluations may share it)
        self.signature_token = ""
        self.warnings: list[str] = []
        self.written: list[Path] = []
        self._noted: list | None = None  # an evaluator's list its contexts append to when they warn or write
        self.ledger: PointLedger | None = None  # set inside subgraph instances: their points add up
        self.subgraph_ledger: PointLedger | None = None  # the evaluation's, for the subgraphs it runs

    @property
    def cancel_event(self):
        """The ``threading.Event`` that cancels this evaluation (or None)."""
        return self._cancel

    def warn(self, message: str) -> None:
        """Record a warning; the node's state becomes ``warning``."""
        self.warnings.append(str(message))
        if self._noted is not None:
            self._noted.append(self)

    def check_cancelled(self) -> None:
        """Raise :class:`Cancelled` if evaluation was cancelled (call in long loops)."""
        if self._cancel is not None and self._cancel.is_set():
            raise Cancelled()

    def check_size(self, n_points: int, what: str = "output") -> None:
        """Refuse an output of more than ``max_points`` points with a clear error."""
        if n_points > self.max_points:
            raise NodeError(
                f"{what} would have {int(n_points):,} points, over the budget of "
                f"{self.max_points:,} (raise it with --max-points)"
            )
        if self.ledger is not None:
            self.ledger.charge(n_points, what)

    def input_path(self, value: str, *, param: str = "path", max_bytes: int = 512 * 1024**2) -> Path:
        """Resolve a file to read, relative to the graph file's folder (``base_dir``).

        Refused with a :class:`ParamError` naming ``param`` and ``value``: an
        empty path or one with a NUL; an absolute path or one leaving that
        folder (unless ``allow_outside_in``, the CLI's ``--allow-outside``); a
        missing file; a folder, a device or anything but a regular file; a file
        larger than ``max_bytes``.
        """
        what = f"param {param!r}"
        if not isinstance(value, str) or not value:
            raise ParamError(f"{what}: a file name is needed, got {value!r}")
        if "\x00" in value:
            raise ParamError(f"{what}: the path {value!r} contains a NUL character")
        base = (self.base_dir or Path.cwd()).resolve()
        p = Path(value)
        target = (p if p.is_absolute() else base / p).resolve()
        if not self.allow_outside_in and (p.is_absolute() or (target != base and base not in target.parents)):
            raise ParamError(
                f"{what}: {value!r} is outside the graph's folder {str(base)!r} "
                "(use a path relative to the graph file, or --allow-outside)"
            )
        try:
            st = os.stat(target)
        except FileNotFoundError:
            raise ParamError(f"{what}: no file {value!r} (looked at {str(target)!r})") from None
        except OSError as e:
            raise ParamError(f"{what}: cannot read {value!r}: {e.strerror or e}") from None
        if not stat.S_ISREG(st.st_mode):
            kind = "folder" if stat.S_ISDIR(st.st_mode) else (
                "device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "special file")
            raise ParamError(f"{what}: {value!r} is a {kind}, not a file")
        if st.st_size > max_bytes:
            raise ParamError(f"{what}: {value!r} has {st.st_size:,} bytes, over the limit of {max_bytes:,}")
        return target

    def output_path(self, relpath: str) -> Path:
        """Resolve an export path under ``out_dir``; refuse absolute or escaping paths."""
        if not relpath:
            raise ParamError("param 'path': an export needs a file name, got ''")
        out = (self.out_dir or Path("out")).resolve()
        p = Path(relpath)
        target = (p if p.is_absolute() else out / p).resolve()
        if not self.allow_outside_out:
            if p.is_absolute() or (target != out and out not in target.parents):
                raise ParamError(
                    f"param 'path': {relpath!r} is outside the output directory {str(out)!r} "
                    "(use a relative path, or --allow-outside-out)"
                )
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise NodeError(
                f"param 'path': cannot create the folder {str(target.parent)!r} for {relpath!r}: {e.strerror or e}"
            ) from None
        self.written.append(target)
        if self._noted is not None:
            self._noted.append(self)
        return target


def _compute(self, ctx: NodeContext, **values: Any) -> dict[str, Any]:  # pragma: no cover
    raise NotImplementedError(f"{type(self).__name__} defines no compute")


class Node:
    """Base class of node types. Subclasses declare class attributes only.

    Class attributes
    ----------------
    type_id : str
        Stable id ``category.snake_name`` (graph files name it).
    version : int
        Bumped when ports or params change incompatibly; files written with an
        older version are upgraded by registered migrations.
    title : str
        Shown on the node (default: from the type id).
    category : str
        Palette group (default: the part of ``type_id`` before the dot).
    inputs, outputs, params : tuples of In, Out, Param
    cacheable : bool
        False for nodes whose result must not be reused (clocks, file readers).
    is_export : bool
        True for nodes that write files; ``hyparflow run`` evaluates every one.
    preview : str or None
        Name of the output a viewer shows by default (None: the first output).
    signature_params : tuple of str
        Params whose value changes the ports (see :meth:`signature`); the graph
        asks for the signature again when one of them is set.
    """

    type_id: ClassVar[str] = ""
    version: ClassVar[int] = 1
    title: ClassVar[str] = ""
    category: ClassVar[str] = ""
    inputs: ClassVar[tuple[In, ...]] = ()
    outputs: ClassVar[tuple[Out, ...]] = ()
    params: ClassVar[tuple[Param, ...]] = ()
    cacheable: ClassVar[bool] = True
    is_export: ClassVar[bool] = False
    preview: ClassVar[str | None] = None
    signature_params: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not cls.type_id:
            return  # abstract intermediate class
        if not is_type_id(cls.type_id):
            raise ValueError(f"{cls.__name__}: type_id {cls.type_id!r} is not 'category.snake_name'")
        if not cls.category:
            cls.category = type_category(cls.type_id)
        if not cls.title:
            cls.title = type_name(cls.type_id).replace("_", " ").title()
        names = [p.name for p in cls.inputs] + [p.name for p in cls.params]
        for n in names + [o.name for o in cls.outputs]:
            if not is_identifier(n):
                raise ValueError(f"{cls.type_id}: port or param name {n!r} is not an identifier")
        if len(set(names)) != len(names):
            raise ValueError(f"{cls.type_id}: input and param names must be distinct: {names}")
        if len({o.name for o in cls.outputs}) != len(cls.outputs):
            raise ValueError(f"{cls.type_id}: duplicate output names")

    # -- introspection used by the engine, the CLI and the GUI ---------------
    @classmethod
    def doc(cls) -> str:
        return (cls.__doc__ or "").strip()

    @classmethod
    def input_ports(cls) -> dict[str, PortType]:
        """Every linkable input: declared inputs, then params (by name -> type)."""
        ports = {i.name: port_type(i.type) for i in cls.inputs}
        ports.update({p.name: p.port_type for p in cls.params})
        return ports

    @classmethod
    def output_ports(cls) -> dict[str, PortType]:
        return {o.name: port_type(o.type) for o in cls.outputs}

    @classmethod
    def param(cls, name: str) -> Param:
        for p in cls.params:
            if p.name == name:
                return p
        raise KeyError(name)

    @classmethod
    def default_params(cls) -> dict[str, Any]:
        return {p.name: p.default for p in cls.params}

    @classmethod
    def signature(cls, params: dict, base_dir: Path | None = None, registry=None) -> tuple:
        """Ports and params of one *instance*: ``(inputs, outputs, params[, token])``.

        The default is the class attributes. A type whose ports depend on a
        param value (a subgraph: the included file declares them) overrides this
        and lists that param in ``signature_params``. ``params`` holds the
        instance's current values (possibly partial), ``base_dir`` the folder
        of the graph file, ``registry`` the graph's registry. The optional
        ``token`` (str) identifies the content behind the signature (a file's
        hash); it is part of every cache key of the instance. Raising here
        leaves the instance with the class ports and an error state showing
        the message.
        """
        return cls.inputs, cls.outputs, cls.params

    @classmethod
    def node_count(cls, token: str, registry=None) -> int:
        """How many nodes one instance runs: 1 (a subgraph: the nodes of its file, nested ones
        included); ``token`` is the instance's signature token. Counted against ``--max-nodes``."""
        return 1

    compute: Callable[..., dict[str, Any]] = _compute
    """``compute(ctx, **inputs_and_params) -> {output: value}``: each node type defines its own,
    with the names of its ports as parameters."""
