"""Tables (.csv, .json): a header row and one row per table row, written in chunks of rows.

Columns with a unit (a table's ``units``: column -> a unit of
:data:`graph_engine.node.UNITS`) are written in one unit system: scaled to
it and named with its label (``area_mm2``, ``c00_x_mm``; see
:mod:`nodes.writers.units`).
"""
from __future__ import annotations

import csv
import json
import math

import numpy as np

from .units import labelled, unit_factor

__all__ = ["write_csv", "write_json", "column_names", "in_units"]

CHUNK_ROWS = 20_000


_XYZ = ("x", "y", "z")
_CORNERS = ("00", "10", "11", "01")


def _column_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """CSV column names of a column whose rows have ``shape``.

    A last axis of length 3 is x, y, z; a ``corners`` column of (4, 3) rows
    (panel corners f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1) becomes corner00_x ..
    corner01_z; other axes append their index.

    >>> _column_names("axis", (3,))
    ['axis_x', 'axis_y', 'axis_z']
    >>> _column_names("corners", (4, 3))[:4]
    ['corner00_x', 'corner00_y', 'corner00_z', 'corner10_x']
    >>> _column_names("w", (2,))
    ['w_0', 'w_1']
    """
    if not shape:
        return [name]
    if name == "corners" and shape == (4, 3):
        return [f"corner{c}_{x}" for c in _CORNERS for x in _XYZ]
    names = [name]
    for axis, size in enumerate(shape):
        last = axis == len(shape) - 1
        labels = _XYZ if (last and size == 3) else [str(k) for k in range(size)]
        sep = "_" if (axis == 0 or last) else ""
        names = [f"{n}{sep}{lab}" for n in names for lab in labels]
    return names


def _cell(value):
    """A JSON-ready scalar: float (NaN/inf -> None), int, bool or str."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (str, np.str_)):
        return str(value)
    if value is None:
        return None
    raise TypeError(type(value).__name__)


def _csv_text(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # shortest round-trip repr; nan, inf, -inf as such
    if value is None:
        return ""
    return str(value)


def _nested(value):
    if isinstance(value, np.ndarray):
        return [_nested(v) for v in value]
    return _cell(value.item() if isinstance(value, np.generic) else value)


column_names = _column_names


def in_units(cols, units: dict | None, system: str):
    """The columns [(name, array)] with every column of ``units`` scaled to ``system``, as [(name, array, label)].

    The values keep their dtype where the factor is 1; a column with a length unit becomes float.

    >>> [(n, a.tolist(), u) for n, a, u in in_units([("i", np.array([1])), ("area", np.array([2.0]))],
    ...                                             {"area": "m^2"}, "millimeters")]
    [('i', [1], ''), ('area', [2000000.0], 'm^2')]
    """
    out = []
    for name, arr in cols:
        unit = (units or {}).get(name, "")
        factor = unit_factor(unit, system)
        if factor != 1.0:
            arr = np.asarray(arr, dtype=np.float64) * factor
        out.append((name, arr, unit))
    return out


def write_csv(file, cols, *, units: dict | None = None, system: str = "meters", check=None) -> None:
    """CSV of [(name, array)] columns to a text file: vector columns flattened into named columns, floats exact.

    Columns named in ``units`` are scaled to the unit ``system`` and their names end in its label.
    """
    header, flat = [], []
    for name, arr, unit in in_units(cols, units, system):
        header += [labelled(n, unit, system) for n in _column_names(name, arr.shape[1:])]
        flat.append(arr.reshape(len(arr), -1) if arr.ndim > 1 else arr.reshape(-1, 1))
    writer = csv.writer(file, lineterminator="\n")
    writer.writerow(header)
    n = len(cols[0][1]) if cols else 0
    for a in range(0, n, CHUNK_ROWS):
        if check is not None:
            check()
        b = min(a + CHUNK_ROWS, n)
        columns = [texts for x in flat for texts in _csv_columns(x[a:b])]
        if len(columns) > 1 and not any(map(_csv_special, columns)):  # no field is quoted: a row is its fields joined
            file.write("".join([",".join(row) + "\n" for row in zip(*columns)]))
        else:  # the csv module quotes the fields that need it (and writes a lone empty field as "")
            writer.writerows(zip(*columns))


def _csv_special(texts: list[str]) -> bool:
    """Whether any of the fields ``texts`` holds a character the csv module quotes a field for.

    >>> _csv_special(["P 1-2", "P 1-3"]), _csv_special(["a", 'b"'])
    (False, True)
    """
    joined = "".join(texts)
    return any(c in joined for c in ',"\r\n')


def _csv_columns(x: np.ndarray) -> list[list[str]]:
    """The CSV text of each column of the (rows, columns) block ``x``: :func:`_csv_text` of every value, made a
    column at a time (one conversion per value, no per-value type tests)."""
    kind = x.dtype.kind
    columns = x.T.tolist()
    if kind == "f":
        return [list(map(repr, c)) for c in columns]
    if kind in "iu":
        return [list(map(str, c)) for c in columns]
    if kind == "b":
        return [["true" if v else "false" for v in c] for c in columns]
    return [list(map(_csv_text, c)) for c in columns]


def write_json(file, cols, title: str, *, units: dict | None = None, system: str = "meters", check=None) -> None:
    """``{"title", "units", "columns", "rows"}`` with one row per line; NaN as null.

    ``units`` is the unit system; columns named in the table's ``units`` are scaled to it and named with its
    label, as in :func:`write_csv` (vector columns stay nested lists).
    """
    dump = lambda v: json.dumps(v, allow_nan=False, ensure_ascii=False)  # noqa: E731
    cols = in_units(cols, units, system)
    names = [labelled(name, unit, system) for name, _, unit in cols]
    cols = [(name, arr) for name, arr, _ in cols]
    n = len(cols[0][1]) if cols else 0
    file.write(f'{{\n  "title": {dump(title)},\n  "units": {dump(system)},\n  "columns": {dump(names)},\n')
    if not n:
        file.write('  "rows": []\n}\n')
        return
    file.write('  "rows": [\n')
    for a in range(0, n, CHUNK_ROWS):
        if check is not None:
            check()
        b = min(a + CHUNK_ROWS, n)
        rows = [[_nested(arr[r]) for _, arr in cols] for r in range(a, b)]
        file.write(",\n".join("    " + dump(r) for r in rows) + (",\n" if b < n else "\n"))
    file.write("  ]\n}\n")
