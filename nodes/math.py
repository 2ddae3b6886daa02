"""Math nodes for wiring sliders together: arithmetic, formulas, series and vectors.

``math.expression`` evaluates a formula in x, y, z by walking its Python syntax
tree through a whitelist (numbers, + - * / ** %, unary -, the names x y z pi e
tau and a fixed set of functions). Nothing is ever passed to ``eval``,
``exec`` or ``compile``: a graph file cannot run code.
"""
from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable

from graph_engine.node import Node, NodeError, Out, Param, ParamError
from graph_engine.types import FLOAT, LIST, VECTOR
from nodes.base import check_finite

__all__ = [
    "Add", "Subtract", "Multiply", "Divide", "Expression", "Series", "Range", "Vector",
    "FUNCTIONS", "CONSTANTS", "parse_formula", "evaluate_formula",
]


def _operands(doc_a: str, doc_b: str, a: float = 0.0, b: float = 0.0):
    return (Param("a", "float", a, doc=doc_a), Param("b", "float", b, doc=doc_b))


class Add(Node):
    """a + b.

    Examples
    --------
    >>> Add().compute(None, a=1.5, b=2.0)
    {'value': 3.5}
    """

    type_id = "math.add"
    params = _operands("first summand", "second summand")
    outputs = (Out("value", FLOAT, doc="a + b"),)

    def compute(self, ctx, *, a, b):
        return {"value": check_finite("math.add a + b", a + b)}


class Subtract(Node):
    """a - b.

    Examples
    --------
    >>> Subtract().compute(None, a=1.5, b=2.0)
    {'value': -0.5}
    """

    type_id = "math.subtract"
    params = _operands("minuend", "subtrahend")
    outputs = (Out("value", FLOAT, doc="a - b"),)

    def compute(self, ctx, *, a, b):
        return {"value": check_finite("math.subtract a - b", a - b)}


class Multiply(Node):
    """a * b.

    Examples
    --------
    >>> Multiply().compute(None, a=1.5, b=2.0)
    {'value': 3.0}
    """

    type_id = "math.multiply"
    params = _operands("first factor", "second factor", 1.0, 1.0)
    outputs = (Out("value", FLOAT, doc="a * b"),)

    def compute(self, ctx, *, a, b):
        return {"value": check_finite("math.multiply a * b", a * b)}


class Divide(Node):
    """a / b; b = 0 is an error naming ``b``.

    Examples
    --------
    >>> Divide().compute(None, a=3.0, b=2.0)
    {'value': 1.5}
    """

    type_id = "math.divide"
    params = _operands("dividend", "divisor", 1.0, 1.0)
    outputs = (Out("value", FLOAT, doc="a / b"),)

    def compute(self, ctx, *, a, b):
        if b == 0:
            raise ParamError(f"param 'b': cannot divide by zero (a = {a!r}, b = {b!r})")
        return {"value": check_finite("math.divide a / b", a / b)}


# -- formulas -----------------------------------------------------------------

FUNCTIONS: dict[str, Callable[..., float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan,
    "asin": math.asin, "acos": math.acos, "atan": math.atan, "atan2": math.atan2,
    "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh,
    "asinh": math.asinh, "acosh": math.acosh, "atanh": math.atanh,
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10, "log2": math.log2,
    "abs": abs, "min": lambda *a: min(a), "max": lambda *a: max(a),  # of numbers, never of an iterable
    # floats, not Python ints: an int result would turn later products and powers into exact
    # big-integer arithmetic (floor(9.0) ** floor(9e7) runs for minutes), never overflowing
    "floor": lambda v: float(math.floor(v)), "ceil": lambda v: float(math.ceil(v)),
    "hypot": math.hypot, "radians": math.radians, "degrees": math.degrees, "pow": math.pow,
}
"""Functions a formula may call (by name)."""

CONSTANTS = {"pi": math.pi, "e": math.e, "tau": math.tau}
"""Named constants a formula may use besides the variables x, y, z."""

_VARIABLES = ("x", "y", "z")
_BINOPS: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod,
}
_UNARY: dict[type[ast.unaryop], Callable[[float], float]] = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_MAX_FORMULA = 1000


def _token(node: ast.AST, text: str) -> str:
    seg = ast.get_source_segment(text, node)
    return seg if seg else type(node).__name__


def parse_formula(text: str) -> ast.Expression:
    """Parse ``text`` and check every syntax node against the whitelist.

    Raises ParamError naming ``formula`` and the offending token.

    Examples
    --------
    >>> _ = parse_formula("2 * sin(x) + y ** 2")
    >>> parse_formula("__import__('os')")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    graph_engine.node.ParamError: param 'formula': call '__import__' is not allowed (allowed: x, y, z, ...)
    """
    if not isinstance(text, str) or not text.strip():
        raise ParamError(f"param 'formula': expected a formula in x, y, z, got {text!r}")
    if len(text) > _MAX_FORMULA:
        raise ParamError(f"param 'formula': longer than {_MAX_FORMULA} characters ({len(text)})")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ParamError(f"param 'formula': syntax error in {text!r} at column {exc.offset}: {exc.msg}") from None
    except (RecursionError, MemoryError, ValueError):
        raise ParamError(f"param 'formula': {text[:40]!r}... is nested too deeply") from None
    src = text.strip()
    allowed = "allowed: x, y, z, pi, e, tau and the functions " + ", ".join(sorted(FUNCTIONS))
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    for node in ast.walk(tree):
        if isinstance(node, (ast.Expression, ast.Load)) or type(node) in _BINOPS or type(node) in _UNARY:
            continue
        if isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise ParamError(f"param 'formula': operator in {_token(node, src)!r} is not allowed")
            continue
        if isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                raise ParamError(f"param 'formula': operator in {_token(node, src)!r} is not allowed")
            continue
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise ParamError(f"param 'formula': {_token(node, src)!r} is not a number")
            continue
        if isinstance(node, ast.Name):
            if node.id not in _VARIABLES and node.id not in CONSTANTS and node.id not in FUNCTIONS:
                raise ParamError(f"param 'formula': {node.id!r} is not allowed ({allowed})")
            if node.id in FUNCTIONS and id(node) not in called:
                raise ParamError(f"param 'formula': function {node.id!r} is used without calling it")
            continue
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise ParamError(f"param 'formula': call {_token(node.func, src)!r} is not allowed ({allowed})")
            if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
                raise ParamError(f"param 'formula': {_token(node, src)!r}: only plain positional arguments are allowed")
            continue
        if isinstance(node, ast.operator) or isinstance(node, ast.unaryop):
            raise ParamError(f"param 'formula': operator {type(node).__name__} is not allowed")
        raise ParamError(f"param 'formula': {_token(node, src)!r} ({type(node).__name__}) is not allowed")
    return tree


def _eval(node: ast.AST, env: dict) -> float:
    if isinstance(node, ast.Expression):
        return _eval(node.body, env)
    if isinstance(node, ast.Constant):
        assert isinstance(node.value, (int, float))  # parse_formula let nothing else through
        return float(node.value)
    if isinstance(node, ast.Name):
        return env[node.id]
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](_eval(node.left, env), _eval(node.right, env))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, env))
    if isinstance(node, ast.Call):
        assert isinstance(node.func, ast.Name)  # a whitelisted function, by name
        return float(FUNCTIONS[node.func.id](*[_eval(a, env) for a in node.args]))  # floats only
    raise AssertionError(type(node))  # parse_formula let nothing else through


def evaluate_formula(text: str, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> float:
    """Evaluate a whitelisted formula in x, y, z (floats throughout).

    Examples
    --------
    >>> evaluate_formula("sqrt(x**2 + y**2)", 3, 4)
    5.0
    """
    tree = parse_formula(text)
    env = {"x": float(x), "y": float(y), "z": float(z), **CONSTANTS}
    try:
        value = _eval(tree, env)
    except ZeroDivisionError:
        raise NodeError(f"param 'formula': division by zero in {text!r} at x={x!r}, y={y!r}, z={z!r}") from None
    except OverflowError:
        raise NodeError(f"param 'formula': {text!r} overflows at x={x!r}, y={y!r}, z={z!r}") from None
    except (ValueError, TypeError) as exc:
        raise NodeError(f"param 'formula': {text!r} at x={x!r}, y={y!r}, z={z!r}: {exc}") from None
    except RecursionError:
        raise ParamError(f"param 'formula': {text[:40]!r}... is nested too deeply") from None
    if isinstance(value, complex):  # (-8) ** (1/3)
        raise NodeError(f"param 'formula': {text!r} is not real at x={x!r}, y={y!r}, z={z!r}")
    return check_finite(f"param 'formula': {text!r} at x={x!r}, y={y!r}, z={z!r}", float(value))


class Expression(Node):
    """A formula in x, y, z, e.g. ``0.5 * sin(x) + y``.

    Allowed: numbers, ``+ - * / ** %``, unary minus, parentheses, the names
    ``x y z pi e tau`` and the functions of :data:`FUNCTIONS` (sin, cos, tan,
    asin, acos, atan, atan2, sinh, cosh, tanh, sqrt, exp, log, abs, min, max, ...).
    Anything else (attributes, subscripts, other names, strings, lambdas) is an
    error naming ``formula`` and the offending token. Parsed by a whitelist
    walk of the syntax tree, never evaluated as code.

    Examples
    --------
    >>> Expression().compute(None, formula="x * y + 1", x=2.0, y=3.0, z=0.0)
    {'value': 7.0}
    """

    type_id = "math.expression"
    params = (
        Param("formula", "str", "x", doc="formula in x, y, z (e.g. 'radians(x) / 2')"),
        Param("x", "float", 0.0, doc="variable x"),
        Param("y", "float", 0.0, doc="variable y"),
        Param("z", "float", 0.0, doc="variable z"),
    )
    outputs = (Out("value", FLOAT, doc="the formula's value"),)

    def compute(self, ctx, *, formula, x, y, z):
        return {"value": evaluate_formula(formula, x, y, z)}


class Series(Node):
    """The arithmetic series start, start + step, ..., start + (count - 1) step.

    Examples
    --------
    >>> Series().compute(None, start=1.0, step=0.5, count=3)
    {'values': [1.0, 1.5, 2.0]}
    """

    type_id = "math.series"
    params = (
        Param("start", "float", 0.0, doc="first value"),
        Param("step", "float", 1.0, doc="difference of consecutive values"),
        Param("count", "int", 10, min=1, max=1_000_000, doc="number of values"),
    )
    outputs = (Out("values", LIST, doc="the series as a list of numbers"),)

    def compute(self, ctx, *, start, step, count):
        if ctx is not None:  # a list value costs about as much memory as a net point
            ctx.check_size(count, f"param 'count': a series of {count:,} values")
        values = [start + k * step for k in range(count)]
        check_finite("math.series last value", values[-1])
        return {"values": values}


class Range(Node):
    """``count`` evenly spaced values from ``start`` to ``stop`` (both included).

    Examples
    --------
    >>> Range().compute(None, start=0.0, stop=1.0, count=5)
    {'values': [0.0, 0.25, 0.5, 0.75, 1.0]}
    """

    type_id = "math.range"
    params = (
        Param("start", "float", 0.0, doc="first value"),
        Param("stop", "float", 1.0, doc="last value"),
        Param("count", "int", 11, min=2, max=1_000_000, doc="number of values (at least 2)"),
    )
    outputs = (Out("values", LIST, doc="the values as a list of numbers"),)

    def compute(self, ctx, *, start, stop, count):
        h = (stop - start) / (count - 1)
        return {"values": [start + k * h for k in range(count - 1)] + [float(stop)]}


class Vector(Node):
    """The vector (x, y, z) from three numbers (link sliders to its components).

    Examples
    --------
    >>> Vector().compute(None, x=1.0, y=2.0, z=3.0)
    {'value': [1.0, 2.0, 3.0]}
    """

    type_id = "math.vector"
    params = (
        Param("x", "float", 0.0, doc="x component"),
        Param("y", "float", 0.0, doc="y component"),
        Param("z", "float", 0.0, doc="z component"),
    )
    outputs = (Out("value", VECTOR, doc="the vector [x, y, z]"),)

    def compute(self, ctx, *, x, y, z):
        return {"value": [float(x), float(y), float(z)]}
