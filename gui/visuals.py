"""How the viewport draws a value: a registry from value types to pyvista visuals (no Qt).

Every drawable value type has one builder in :data:`VISUALS`; :func:`visuals_for`
looks the value's type up along its MRO (so subclasses draw like their base)
and returns a list of :class:`Visual` — a named pyvista dataset plus the
``add_mesh`` keywords that style it.  Values without a builder (numbers,
strings, tables) draw nothing.

=====================  ========================================================
value                  visuals
=====================  ========================================================
``Mesh``               smooth surface (its normals as point normals);
                       ``role == "target"``: semi-transparent reference geometry
``AffineMinimalNet``   the two families of net polylines (+ vertices if small)
``(M, N, 3)`` array    as an affine minimal net
``TranslationalNet``   co-normal net (construction geometry): thin ghosted
                       purple polylines over a faint purple skin
``(K, 3)`` array       one polyline
``Lines``              line segments
``Field``              the net coloured by the values, with a scalar bar:
                       vertex values as point data, face values as cell data
                       of the quads, edge values on coloured edges; a field
                       constant up to round-off is one colour, marked "exact"
``Glyphs``             arrows (construction geometry)
``list`` / ``tuple``   the visuals of each item
=====================  ========================================================

Previews are display data with a size **budget** (vertices per visual,
:data:`DEFAULT_BUDGET`): every builder counts what it would make *before*
allocating, and beyond the budget draws a decimated version — every s-th
polyline and vertex of a net, a coarser sampling of a field, whose values are
then the extremes of each block (so a defect never disappears from the
picture), every s-th segment or arrow, a clustered mesh — and says so in
:attr:`Visual.note`.  The values themselves, and what exports write, are
never touched.

A viewport keeps the dataset of a visual across evaluations:
:func:`update_dataset` copies new points (and arrays) into the old dataset
when the connectivity is unchanged — a slider drag then moves points, it
never rebuilds a pipeline.  Builders are plain functions of numpy arrays: the
studio runs them on a worker thread.

Examples
--------
>>> import numpy as np
>>> i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
>>> net = np.stack([i, j, i * j], axis=-1)
>>> [(v.name, v.dataset.n_points, v.dataset.n_lines) for v in visuals_for(net, name="f")]
[('f', 12, 7), ('f.vertices', 12, 0)]
>>> old = visuals_for(net, name="f")[0].dataset
>>> update_dataset(old, visuals_for(net + 1.0, name="f")[0]), float(old.points[0, 0])
(True, 1.0)
>>> big = np.zeros((2000, 2000, 3)); big[..., 0], big[..., 1] = np.mgrid[0:2000, 0:2000]
>>> vis = visuals_for(big, "f", budget=260_000)[0]
>>> vis.dataset.n_points <= 260_000, vis.note
(True, 'drawn 501 × 501 of 2000 × 2000 (every 4th row and column)')
"""
from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")  # before the first vtk import
import pyvista as pv  # noqa: E402
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402

from nodes.geometry.types import AffineMinimalNet, TranslationalNet  # noqa: E402
from nodes.types import Field, Glyphs, Lines, Mesh  # noqa: E402

__all__ = [
    "Visual",
    "VISUALS",
    "register_visual",
    "visuals_for",
    "preview_visuals",
    "update_dataset",
    "scalar_title",
    "grid_take",
    "block_extremes",
    "net_stride",
    "translational_grid",
    "SURFACE_COLOR",
    "TARGET_COLOR",
    "NET_COLOR",
    "CONORMAL_COLOR",
    "LINES_COLOR",
    "LINE_COLORS",
    "POLYLINE_COLOR",
    "GLYPH_COLOR",
    "HIGHLIGHT_COLOR",
    "EXACT_COLOR",
    "MAX_NET_VERTICES",
    "MAX_NET_POLYLINES",
    "FIELD_SAMPLES",
    "DEFAULT_BUDGET",
    "SCENE_BUDGET",
    "calibration_visual",
    "preview_size",
    "label_format",
    "share_budget",
    "BYTES_PER_VERTEX",
    "ColourTable",
    "colour_table",
    "legend_box",
]

SURFACE_COLOR = "#e2cfae"      # the bilinear surface: warm light stone
TARGET_COLOR = "#8fb8de"       # imported reference geometry (a fit's target), drawn see-through
NET_COLOR = "#3d8fe0"          # net polylines: reads on the warm surface and on the dark background
CONORMAL_COLOR = "#b07cff"     # the co-normal (translational) net
LINES_COLOR = "#ffd54f"        # rulings and other segments
POLYLINE_COLOR = "#ff9f43"     # curves
GLYPH_COLOR = "#ef5350"        # arrows
HIGHLIGHT_COLOR = "#ff8c00"    # the selected nodes' geometry
EXACT_COLOR = "#4caf50"        # a field that is constant up to round-off ("exact")
#: colours of line families by ``Lines.name`` (others: LINES_COLOR)
LINE_COLORS = {"net": NET_COLOR, "rulings": LINES_COLOR, "polylines": NET_COLOR}
#: cells per patch side of the bilinear surface a vertex or face field is drawn on (as surface.bilinear's samples)
FIELD_SAMPLES = 4
#: nets with at most this many vertices also show their vertices as dots
MAX_NET_VERTICES = 1600
#: at most this many polylines per family of a net are drawn (beyond, the net reads as a hatch)
MAX_NET_POLYLINES = 200
#: vertices one visual may have before it is decimated (a 500 x 500 grid)
DEFAULT_BUDGET = 250_000
#: vertices the whole 3D view may have, shared by the previewed nodes (the studio's "Preview budget"
#: setting): what software OpenGL still draws in a fraction of a second
SCENE_BUDGET = 300_000
#: what a drawn vertex costs, about: points, normals and a scalar in the dataset and in VTK's render buffers,
#: plus two triangles of indices (the memory estimate made before anything is built)
BYTES_PER_VERTEX = 2 * (3 + 3 + 1) * 8 + 2 * 3 * 8

_SURFACE_LOOK = dict(ambient=0.2, diffuse=0.8, specular=0.3, specular_power=30.0, interpolation="phong")
#: the look of construction geometry (co-normal nets, glyphs): thin and ghosted behind the design
CONSTRUCTION_OPACITY = 0.4


class Visual:
    """One drawable piece of a value.

    Attributes
    ----------
    name : str
        Unique within a node's values ("net", "net.vertices", ...).
    dataset : pyvista.DataSet
        What is drawn.  The viewport keeps it and updates it in place.
        A builder may pass ``build`` (a callable returning the dataset)
        instead: the dataset is then made on first access only.
    style : dict
        Keyword arguments for ``Plotter.add_mesh`` (colour, line width, scalars, ...).
    role : str
        "surface", "lines", "points" or "glyphs": how a highlight is shown.
    layer : int
        Drawn in front of coincident geometry of lower layers (a field over
        the plain surface it colours).
    points, triangles, point_arrays
        Optional, for triangle surfaces: the (V, 3) points, (T, 3) triangles
        and named (V, ...) point arrays the dataset is made of.  With them
        :func:`update_dataset` updates an old dataset without building the
        new one.
    construction : bool
        Construction geometry (a co-normal net, arrows): drawn ghosted, and a
        viewer may hide it where it would dwarf the design surface.
    note : str or None
        How the preview differs from the value (decimated to the budget).
    exact : float or None
        For a field constant up to round-off: its largest magnitude.
    """

    def __init__(self, name: str, dataset: pv.DataSet | None = None, style: dict | None = None,
                 role: str = "surface", layer: int = 0, *, build: Callable[[], pv.DataSet] | None = None,
                 points: np.ndarray | None = None, triangles: np.ndarray | None = None,
                 point_arrays: dict | None = None, construction: bool = False, note: str | None = None,
                 exact: float | None = None):
        if dataset is None and build is None:
            raise ValueError(f"visual {name!r}: give a dataset or a build function")
        self.name = name
        self.style = dict(style or {})
        self.role = role
        self.layer = layer
        self.points = points
        self.triangles = triangles
        self.point_arrays = point_arrays
        self.construction = construction
        self.note = note
        self.exact = exact
        self._dataset = dataset
        self._build = build
        self._bounds = None

    @property
    def dataset(self) -> pv.DataSet:
        if self._dataset is None:
            self._dataset = self._build()
        return self._dataset

    @property
    def bounds(self) -> tuple[float, float, float, float, float, float] | None:
        """(xmin, xmax, ymin, ymax, zmin, zmax) of what is drawn (None: nothing)."""
        if self._bounds is None:
            pts = self.points if self.points is not None else (self.dataset.points if self.dataset.n_points else None)
            if pts is None or not len(pts):
                return None
            pts = np.asarray(pts).reshape(-1, 3)
            # column by column: a reduction along axis 0 of an (n, 3) array is some 15 times slower
            self._bounds = tuple(float(f(pts[:, k])) for k in range(3) for f in (np.min, np.max))
        return self._bounds

    def __repr__(self) -> str:
        return f"Visual({self.name!r}, role={self.role!r})"


Builder = Callable[[object, str, int], list[Visual]]
#: value type -> builder(value, name, budget) -> list of visuals
VISUALS: dict[type, Builder] = {}


def register_visual(value_type: type):
    """Register a builder ``fn(value, name, budget) -> list[Visual]`` for ``value_type`` (a decorator).

    ``budget`` is the most vertices one visual may have; a builder decimates beyond it.
    """

    def deco(fn: Builder) -> Builder:
        VISUALS[value_type] = fn
        return fn

    return deco


def visuals_for(value, name: str = "value", budget: int | None = None) -> list[Visual]:
    """The visuals of ``value``, named after ``name`` (the output port), each within ``budget`` vertices.

    The builder is found in :data:`VISUALS` along ``type(value).__mro__``;
    a value no builder knows (a number, a string, a table) gives ``[]``.

    >>> visuals_for(3.5), visuals_for("text")
    ([], [])
    """
    budget = DEFAULT_BUDGET if budget is None else max(int(budget), 64)
    for cls in type(value).__mro__:
        builder = VISUALS.get(cls)
        if builder is not None:
            return builder(value, name, budget)
    return []


def warm_up_visuals(center=(0.0, 0.0, 0.0), size: float = 1.0) -> list[Visual]:
    """One tiny visual of every look the builders make (a surface, a field, net lines, an edge field,
    vertices, a ghosted co-normal net and its skin, arrows): what a viewer draws once to have its
    shader programs ready."""
    i, j = np.meshgrid(np.linspace(-1.0, 1.0, 3), np.linspace(-1.0, 1.0, 3), indexing="ij")
    net = np.asarray(center, dtype=float) + size * np.stack([i, j, i * j], axis=-1)
    values = {
        "mesh": Mesh(*_bilinear_surface(net, 1), grid_shape=(3, 3)),
        "net": net,
        "field": Field(net, i * j, "vertex", "warm-up"),
        "face": Field(net, np.arange(4.0).reshape(2, 2), "face", "warm-up face"),
        "edge": Field(net, np.arange(6.0).reshape(2, 3), "edge_u", "warm-up edge"),
        "n": TranslationalNet(net[:, 0], net[0, :] - net[0, 0]),
        "g": Glyphs(net.reshape(-1, 3)[:2], np.full((2, 3), size)),
    }
    return preview_visuals(values)[0]


def calibration_visual(center, toward_camera, up, half: float, n: int) -> Visual:
    """A gently curved n x n design surface facing the camera, 2 ``half`` wide, in the look of a design
    surface: what a viewer draws to measure what a frame costs it."""
    back = np.asarray(toward_camera, dtype=float)
    back /= np.linalg.norm(back) or 1.0
    right = np.cross(np.asarray(up, dtype=float), back)
    right /= np.linalg.norm(right) or 1.0
    true_up = np.cross(back, right)
    s, t = np.meshgrid(np.linspace(-1.0, 1.0, n), np.linspace(-1.0, 1.0, n), indexing="ij")
    net = np.asarray(center, dtype=float) + half * (s[..., None] * right + t[..., None] * true_up
                                                    + 0.1 * (s * s - t * t)[..., None] * back)
    return visuals_for(Mesh(*_bilinear_surface(net, 1), grid_shape=(n, n)), "calibration", n * n)[0]


def preview_visuals(values: dict, budget: int | None = None) -> tuple[list[Visual], list[str]]:
    """The visuals of a node's outputs ``{port: value}`` and the problems of those that cannot be drawn.

    Bounds are worked out here too, so whoever calls this off the GUI thread
    leaves the viewport nothing to compute.
    """
    visuals: list[Visual] = []
    problems: list[str] = []
    for port, value in (values or {}).items():
        try:
            found = visuals_for(value, str(port), budget)
        except (TypeError, ValueError) as exc:
            problems.append(f"{port}: {exc}")
            continue
        for vis in found:
            _ = vis.bounds
        visuals.extend(found)
    return visuals, problems


# ----------------------------------------------------------------------------- sizes and shares

def preview_size(value) -> int:
    """About how many vertices the visuals of ``value`` have when nothing is decimated, from its
    shape alone (nothing is built): what a preview would need of the scene's budget.

    >>> field = Field(np.zeros((17, 17, 3)), np.zeros((17, 17)), "vertex", "f")
    >>> preview_size(np.zeros((30, 20, 3))), preview_size(field)
    (600, 4225)
    >>> preview_size([np.zeros((5, 3)), 2.0, "text"])
    5
    """
    if isinstance(value, (list, tuple)):
        return sum(preview_size(v) for v in value)
    if isinstance(value, Mesh):
        return len(value.vertices)
    if isinstance(value, AffineMinimalNet):
        M, N = np.shape(value.points)[:2]
        return M * N
    if isinstance(value, TranslationalNet):
        return 2 * len(value.u) * len(value.v)          # the net and its faint skin
    if isinstance(value, Field):
        M, N = np.shape(value.points)[:2]
        k = FIELD_SAMPLES
        return {"vertex": ((M - 1) * k + 1) * ((N - 1) * k + 1), "face": (M - 1) * (N - 1) * (k + 1) ** 2
                }.get(value.location, 2 * int(np.size(value.values)))
    if isinstance(value, Lines):
        return 2 * len(value.segments)
    if isinstance(value, Glyphs):
        return len(value.origins) * _ARROW.n_points
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.shape[-1:] == (3,):
        return int(np.prod(value.shape[:-1])) if value.ndim in (2, 3) else 0
    return 0


def share_budget(needs: dict, total: int, least: int = 0) -> dict:
    """Split ``total`` vertices among previews by what each needs (``None``: not known yet).

    Water-filling: a preview that needs less than an equal share gets what it needs,
    and what it leaves goes to the others; the rest share equally, none below ``least``.

    >>> share_budget({"net": 300, "mesh": 16_641, "field": 4_225}, 30_000)
    {'net': 300, 'mesh': 16641, 'field': 4225}
    >>> share_budget({"net": 300, "mesh": 4_000_000, "field": 4_000_000}, 30_000)
    {'net': 300, 'mesh': 14850, 'field': 14850}
    >>> share_budget({"a": None, "b": 10}, 1_000, least=800)
    {'a': 990, 'b': 10}
    """
    out: dict = {}
    left, rest = int(total), dict(needs)
    for key, need in sorted(((k, n) for k, n in needs.items() if n is not None), key=lambda kv: kv[1]):
        fair = left // max(1, len(rest))
        if need > fair:
            break
        out[key] = need
        left -= need
        del rest[key]
    for key in rest:
        out[key] = max(int(least), left // len(rest))
    return {k: out[k] for k in needs}


# ----------------------------------------------------------------------------- decimation

def net_stride(M: int, N: int, budget: int) -> int:
    """The stride s so that every s-th row and column of an M x N grid (and the last) fit ``budget`` points.

    >>> net_stride(17, 17, 1_000_000), net_stride(2000, 2000, 1_000_000), net_stride(2001, 2001, 1_002_001)
    (1, 3, 2)
    """
    s = max(1, math.ceil(math.sqrt(M * N / max(budget, 1))))
    while (-(-(M - 1) // s) + 1) * (-(-(N - 1) // s) + 1) > budget and s < max(M, N):
        s += 1
    return s


def grid_take(n: int, s: int) -> np.ndarray:
    """Indices 0, s, 2s, ... of an n-long axis, always ending with n - 1.

    >>> grid_take(10, 4).tolist(), grid_take(9, 4).tolist(), grid_take(5, 1).tolist()
    ([0, 4, 8, 9], [0, 4, 8], [0, 1, 2, 3, 4])
    """
    idx = np.arange(0, n, max(1, s))
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def grid_subset(a: np.ndarray, s: int) -> np.ndarray:
    """``a[grid_take(R, s)][:, grid_take(C, s)]`` of an (R, C, ...) array, as a new contiguous array.

    Copied from strided views (every s-th row and column, then the last row
    and column where the stride misses them): some three times faster than
    indexing with the index arrays.

    >>> a = np.arange(20.0).reshape(4, 5)
    >>> bool(np.array_equal(grid_subset(a, 3), a[grid_take(4, 3)][:, grid_take(5, 3)]))
    True
    """
    R, C = a.shape[:2]
    nr, nc = len(range(0, R, s)), len(range(0, C, s))
    last_r, last_c = (R - 1) % s != 0, (C - 1) % s != 0
    out = np.empty((nr + last_r, nc + last_c) + a.shape[2:], dtype=a.dtype)
    out[:nr, :nc] = a[::s, ::s]
    if last_r:
        out[nr, :nc] = a[-1, ::s]
    if last_c:
        out[:nr, nc] = a[::s, -1]
    if last_r and last_c:
        out[nr, nc] = a[-1, -1]
    return out


def block_extremes(values: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The value of largest magnitude in each block ``[rows[k], rows[k+1]) x [cols[l], cols[l+1])``
    (the last block runs to the end), its sign kept: a decimated field still shows its worst values.

    >>> v = np.array([[0.0, 1.0, 0.0], [0.0, -5.0, 2.0], [0.0, 0.0, 0.0]])
    >>> block_extremes(v, np.array([0, 2]), np.array([0, 2])).tolist()
    [[-5.0, 2.0], [0.0, 0.0]]
    """
    v = np.asarray(values, dtype=np.float64)
    hi = np.maximum.reduceat(np.maximum.reduceat(v, rows, axis=0), cols, axis=1)
    lo = np.minimum.reduceat(np.minimum.reduceat(v, rows, axis=0), cols, axis=1)
    out = np.where(np.abs(lo) > np.abs(hi), lo, hi)
    nan = np.isnan(v)
    if nan.any():  # a NaN anywhere in a block shows as NaN (the magenta of a broken value)
        has = np.maximum.reduceat(np.maximum.reduceat(nan.astype(np.int8), rows, axis=0), cols, axis=1) > 0
        out[has] = np.nan
    return out


def _ordinal(s: int) -> str:
    """English ordinal: 2nd, 3rd, 4th, 11th, 12th, 13th, 21st, 22nd, 23rd, 101st.

    >>> [_ordinal(s) for s in (2, 3, 4, 11, 12, 13, 21, 22, 23, 101, 111)]
    ['2nd', '3rd', '4th', '11th', '12th', '13th', '21st', '22nd', '23rd', '101st', '111th']
    """
    if s % 100 in (11, 12, 13):
        return f"{s}th"
    return f"{s}" + {1: "st", 2: "nd", 3: "rd"}.get(s % 10, "th")


def _decimated_net(points: np.ndarray, budget: int) -> tuple[np.ndarray, np.ndarray, str | None]:
    """(rows, cols, note) of the net vertices kept within ``budget``."""
    M, N = points.shape[:2]
    s = net_stride(M, N, budget)
    rows, cols = grid_take(M, s), grid_take(N, s)
    note = None if s == 1 else f"drawn {len(rows)} × {len(cols)} of {M} × {N} (every {_ordinal(s)} row and column)"
    return rows, cols, note


def _points(what: str, a, shape_text: str, ndim: int) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != ndim or arr.shape[-1] != 3:
        raise ValueError(f"{what}: expected shape {shape_text}, got {arr.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        total = arr.sum()
    if np.isfinite(total):  # every value finite (a sum of finite values that overflows is checked below)
        return arr
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(k) for k in np.argwhere(bad)[0][:-1])
        raise ValueError(f"{what}: point {idx} is not finite ({arr[idx].tolist()})")
    return arr


def _flat_points(arr: np.ndarray) -> np.ndarray:
    """A new (n, 3) float64 array of the points.

    Always a copy: pyvista wraps a contiguous numpy array without copying, and
    the viewport later writes new points into the dataset in place — into
    the value itself (an evaluator's cached result) if it were shared.
    """
    return np.array(arr.reshape(-1, 3), dtype=np.float64, order="C", copy=True)


def _differences(grid: np.ndarray, axis: int) -> np.ndarray:
    """Central differences along ``axis`` (one-sided at the ends; zero for a single row)."""
    g = np.moveaxis(grid, axis, 0)
    d = np.zeros_like(g)
    if g.shape[0] > 1:
        np.subtract(g[2:], g[:-2], out=d[1:-1])
        np.subtract(g[1], g[0], out=d[0])
        np.subtract(g[-1], g[-2], out=d[-1])
    return np.moveaxis(d, 0, axis)


def _unit(n: np.ndarray) -> np.ndarray:
    """Rows of an (n, 3) array scaled to unit length (zero rows stay zero), in place."""
    length = np.sqrt(np.einsum("ij,ij->i", n, n))
    length[length == 0] = 1.0
    n /= length[:, None]
    return n


def _grid_normals(grid: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3) of an (M, N, 3) grid surface from central differences."""
    du, dv = _differences(grid, 0), _differences(grid, 1)
    n = np.empty(grid.shape[:2] + (3,))
    n[..., 0] = du[..., 1] * dv[..., 2] - du[..., 2] * dv[..., 1]
    n[..., 1] = du[..., 2] * dv[..., 0] - du[..., 0] * dv[..., 2]
    n[..., 2] = du[..., 0] * dv[..., 1] - du[..., 1] * dv[..., 0]
    return _unit(n.reshape(-1, 3))


def _triangle_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    fn = np.cross(b - a, c - a)
    n = np.column_stack([np.bincount(triangles.ravel(), weights=np.repeat(fn[:, k], 3),
                                     minlength=len(vertices)) for k in range(3)])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _cells(faces: np.ndarray) -> np.ndarray:
    """VTK's legacy cell array [n, i0, ..., n, ...] of an (F, n) int array."""
    out = np.empty((faces.shape[0], faces.shape[1] + 1), dtype=np.int64)
    out[:, 0] = faces.shape[1]
    out[:, 1:] = faces
    return out.ravel()


def _quad_faces(M: int, N: int) -> np.ndarray:
    idx = np.arange(M * N).reshape(M, N)
    return np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)


def _bilinear_grid(f: np.ndarray, k: int) -> np.ndarray:
    """The (R, C, d) grid of the bilinear patches of an (M, N, d) net, k x k cells per patch.

    R = (M - 1) k + 1 and C likewise; patch (i, j) is
    x(s, t) = (1-s)(1-t) f_ij + s(1-t) f_i+1,j + (1-s)t f_i,j+1 + st f_i+1,j+1
    sampled at s, t = 0, 1/k, ..., 1, shared samples on patch borders (the
    grid of ``surface.bilinear`` with ``samples=k``).
    """
    M, N, d = f.shape
    s = np.arange(k) / k
    # rows: for every patch row i and sample s (plus the last row), interpolate between rows i and i+1
    rows = (f[:-1, None] * (1.0 - s)[None, :, None, None] + f[1:, None] * s[None, :, None, None]).reshape(-1, N, d)
    rows = np.concatenate([rows, f[-1:]], axis=0)
    cols = (rows[:, :-1, None] * (1.0 - s)[None, None, :, None] + rows[:, 1:, None] * s[None, None, :, None])
    cols = cols.reshape(rows.shape[0], -1, d)
    return np.concatenate([cols, rows[:, -1:]], axis=1)


@functools.lru_cache(maxsize=16)
def _grid_triangles(R: int, C: int) -> np.ndarray:
    """Two triangles (00, 10, 11), (00, 11, 01) per cell of an R x C vertex grid, cell by cell
    (the triangulation of ``surface.bilinear``, so a field coincides with the surface it colours).

    Cached and read-only: a slider drag asks for the same grid again and again.
    """
    q = _quad_faces(R, C)
    # C order (fancy indexing gives Fortran order): the datasets share this buffer as their cells
    tris = np.ascontiguousarray(_indices(np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3), R * C))
    tris.flags.writeable = False
    return tris


def _indices(ids: np.ndarray, n_vertices: int) -> np.ndarray:
    """Vertex ids as int32 where the vertices allow (VTK then keeps its cells in 32 bits: half the memory)."""
    return ids.astype(np.int32, copy=False) if n_vertices < 2**31 else ids


@functools.lru_cache(maxsize=16)
def _patch_triangles(P: int, k: int) -> np.ndarray:
    """The triangles of P patches of (k+1)^2 vertices each (patch-major), each a k x k grid."""
    local = _grid_triangles(k + 1, k + 1)
    offsets = (np.arange(P) * ((k + 1) ** 2))[:, None, None]
    tris = np.ascontiguousarray(_indices((local[None] + offsets).reshape(-1, 3), P * (k + 1) ** 2))
    tris.flags.writeable = False
    return tris


def _surface_visual(name: str, points: np.ndarray, triangles: np.ndarray, arrays: dict, style: dict,
                    role: str = "surface", layer: int = 0, *, note: str | None = None,
                    exact: float | None = None) -> Visual:
    """A triangle-surface visual from arrays, its dataset built only when first needed.

    ``arrays`` are point arrays ("Normals" becomes the active normals).  The
    points and arrays are copied into the dataset, so it owns the buffers the
    viewport writes into; the triangles, which nothing writes, are shared
    (:func:`_triangle_polydata`).
    """

    def build() -> pv.PolyData:
        poly = _triangle_polydata(_flat_points(points), triangles)
        for key, arr in arrays.items():
            poly.point_data[key] = np.array(arr, copy=True)
        if "Normals" in arrays:
            poly.point_data.active_normals_name = "Normals"
        return poly

    return Visual(name, style=style, role=role, layer=layer, build=build, points=points, triangles=triangles,
                  point_arrays=arrays, note=note, exact=exact)


def _triangle_polydata(points: np.ndarray, triangles: np.ndarray) -> pv.PolyData:
    """A triangle surface whose cells are ``triangles`` as they are: an int32 (T, 3) array (the kernel's, and
    :func:`_grid_triangles`) becomes 32-bit VTK cells sharing its buffer, with implicit offsets; no 64-bit copy.

    ``points`` are wrapped as given (pass a copy the dataset may own: :func:`_flat_points`).

    >>> tris = np.array([[0, 1, 2]], dtype=np.int32)
    >>> poly = _triangle_polydata(np.eye(3), tris)
    >>> poly.GetPolys().GetConnectivityArray().GetDataTypeSize(), poly.regular_faces.tolist()
    (4, [[0, 1, 2]])
    """
    tris = np.asarray(triangles)
    if tris.dtype != np.int32 and tris.size and int(tris.max()) < 2**31:
        tris = tris.astype(np.int32)  # an int64 array from elsewhere: 32-bit cells still, from a half-size copy
    return pv.PolyData.from_regular_faces(points, np.ascontiguousarray(tris))


def _shading_normals(points: np.ndarray, k: int) -> np.ndarray:
    """Unit normals on the k-cell grid of a net's patches, for shading: the net's vertex normals
    (central differences) interpolated over each patch — smooth, and cheap for large nets."""
    at_vertices = _grid_normals(points).reshape(points.shape)
    return _unit(_bilinear_grid(at_vertices, k).reshape(-1, 3))


def _bilinear_surface(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bilinear patches of a net, k x k cells each: (V, 3) points, (T, 3) triangles, (V, 3) normals."""
    grid = _bilinear_grid(points, k)
    R, C = grid.shape[:2]
    return grid.reshape(-1, 3), _grid_triangles(R, C), _shading_normals(points, k)


def _patch_surface(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bilinear patches of a net, k x k cells each with its own (k+1)^2 vertices (patch-major)."""
    grid = _bilinear_grid(points, k)
    normals = _shading_normals(points, k).reshape(grid.shape)
    M, N = points.shape[:2]
    a = np.arange(k + 1)
    r = (np.arange(M - 1) * k)[:, None] + a[None, :]                # (M-1, k+1) grid rows of patch row i
    c = (np.arange(N - 1) * k)[:, None] + a[None, :]                # (N-1, k+1)
    rr, cc = r[:, None, :, None], c[None, :, None, :]               # -> (M-1, N-1, k+1, k+1)
    return grid[rr, cc].reshape(-1, 3), _patch_triangles((M - 1) * (N - 1), k), normals[rr, cc].reshape(-1, 3)


def _net_lines(M: int, N: int, rows=None, cols=None) -> np.ndarray:
    """Line cells of the polylines f_i. (i in ``rows``, default all) and f_.j (j in ``cols``) of an M x N grid."""
    idx = np.arange(M * N).reshape(M, N)
    rows = np.arange(M) if rows is None else np.asarray(rows)
    cols = np.arange(N) if cols is None else np.asarray(cols)
    r = np.concatenate([np.full((len(rows), 1), N), idx[rows]], axis=1).ravel()
    c = np.concatenate([np.full((len(cols), 1), M), idx[:, cols].T], axis=1).ravel()
    return np.concatenate([r, c])


def _segment_lines(L: int) -> np.ndarray:
    return np.column_stack([np.full(L, 2), 2 * np.arange(L), 2 * np.arange(L) + 1]).ravel()


def scalar_title(f: Field) -> str:
    """The scalar bar title of a field: its name and unit.

    >>> scalar_title(Field(np.zeros((2, 2, 3)), np.zeros((2, 2)), "vertex", "c1_angle", "rad"))
    'c1_angle [rad]'
    """
    return f.name + (f" [{f.unit}]" if f.unit else "")


#: a field whose values differ by less than this (relative to max(1, |value|)) is constant up to round-off
ROUND_OFF = 1e-12


def _exact(values: np.ndarray) -> float | None:
    """The largest magnitude of a field that is constant up to floating-point round-off, else None.

    A smoothness certificate of an exact construction has every value about
    1e-15: that is "exact", not a variation to spread over a colour map.

    >>> _exact(np.array([0.0, 6.5e-16, 1.95e-15]))
    1.95e-15
    >>> _exact(np.array([84.6, 89.6])) is None, _exact(np.array([np.nan])) is None
    (True, True)
    """
    finite = values[np.isfinite(values)]
    if finite.size == 0 or finite.size != values.size:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    scale = max(1.0, abs(lo), abs(hi))
    if hi - lo <= ROUND_OFF * scale:
        return max(abs(lo), abs(hi))
    return None


def label_format(lo: float, hi: float, labels: int = 4) -> str:
    """A printf format that tells ``labels`` evenly spaced values from ``lo`` to ``hi`` apart.

    ``%.3g`` prints 89.91, 89.94, 89.97 and 90.0 all as "90"; the digits follow from the step.

    >>> label_format(89.91, 90.0), label_format(0.0, 1.0), label_format(-3e-7, 3e-7), label_format(0, 2.5e6)
    ('%.2f', '%.1f', '%.1e', '%.2e')
    >>> [label_format(89.91, 90.0) % v for v in np.linspace(89.91, 90.0, 4)]
    ['89.91', '89.94', '89.97', '90.00']
    """
    lo, hi = float(lo), float(hi)
    step = abs(hi - lo) / max(int(labels) - 1, 1)
    big = max(abs(lo), abs(hi))
    if not (np.isfinite(step) and np.isfinite(big)) or step == 0.0:
        return "%.4g"
    if 1e-3 <= big < 1e5:
        return f"%.{max(0, min(8, -math.floor(math.log10(step))))}f"
    digits = max(0, math.floor(math.log10(big)) - math.floor(math.log10(step)) + 1)
    return f"%.{min(8, digits)}e"


class ColourTable(pv.LookupTable):
    """A field's colour map, made with its visual (off the GUI thread): the viewport's mapper takes it as it is.

    Equal to another table of the same colour map and NaN colour whatever their ranges (the range is the
    field's ``clim``, set on the mapper when a visual is updated in place); ``spec`` is the colour map
    (a matplotlib name, or a list of colours).
    """

    spec: object = None
    key: tuple = ()

    def __eq__(self, other):
        return isinstance(other, ColourTable) and self.key == other.key

    def __hash__(self):
        return hash(self.key)


#: (colour map, number of colours) -> its RGBA values; matplotlib makes each once per process
_TABLE_VALUES: dict[tuple, np.ndarray] = {}


def colour_table(cmap: str | list, clim, nan_color: str, n_colors: int = 256) -> ColourTable:
    """A :class:`ColourTable` of ``cmap`` over ``clim`` (None: 0 to 1), NaN values in ``nan_color``.

    >>> t = colour_table("viridis", [2.0, 3.0], "#ff00ff")
    >>> t.scalar_range, t.n_values, t == colour_table("viridis", [0.0, 9.0], "#ff00ff")
    ((2.0, 3.0), 256, True)
    """
    spec = cmap if isinstance(cmap, str) else tuple(cmap)
    values = _TABLE_VALUES.get((spec, n_colors))
    if values is None:
        lut = pv.LookupTable()
        lut.apply_cmap(cmap if isinstance(cmap, str) else list(cmap), n_colors)
        values = _TABLE_VALUES[(spec, n_colors)] = np.array(lut.values)
    table = ColourTable()
    table.values = values
    table.scalar_range = tuple(clim) if clim is not None else (0.0, 1.0)
    table.nan_color = nan_color
    table.spec, table.key = cmap, (spec, n_colors, nan_color)
    return table


@functools.cache
def _swatch() -> pv.PolyData:
    """The legend's colour swatch: a unit square of two triangles, made once."""
    return pv.Rectangle([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]).triangulate()


LEGEND_LINE_PX = 15.0
"""The height of a line of the 3D legend, in pixels at a device pixel ratio of 1 (VTK fits the text to it)."""
LEGEND_CHAR_PX = 6.2
"""The width a character of a legend label takes at that height."""
_LEGEND_MARGIN_PX = 30.0  # the swatch and the box's padding


def legend_box(entries: list[tuple[str, str]], legend=None, window: tuple[int, int] = (1024, 768),
               scale: float = 1.0):
    """The 3D view's legend (a ``vtkLegendBoxActor`` at the top left): a colour swatch and a name per
    ``(label, "#rrggbb")`` entry.

    Given the ``legend`` shown, it is updated in place and returned: nothing changes for the same entries
    and window (no new text to lay out at the next render), and a new entry is one more line of the same
    box. The box is sized in pixels of ``window`` (the render window's size; ``scale``: its device pixel
    ratio), so that its text is the same size in any view: VTK fits the text to the box. In a view too
    small for every line the lines get smaller, the box at most half the view's height.
    """
    from vtkmodules.vtkRenderingAnnotation import vtkLegendBoxActor

    entries = [(str(label), str(color)) for label, color in entries]
    if legend is None:
        legend = vtkLegendBoxActor()
        legend.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        legend.GetPosition2Coordinate().SetCoordinateSystemToNormalizedViewport()
        legend.BorderOff()
        legend.UseBackgroundOn()
        legend.SetBackgroundColor(0.11, 0.12, 0.14)
        legend.SetBackgroundOpacity(0.55)
        prop = legend.GetEntryTextProperty()
        prop.SetColor(0.89, 0.90, 0.92)
        prop.SetFontSize(13)
        prop.BoldOff()
        prop.ShadowOff()
        legend.SetPickable(False)
        legend.legend_entries = None
    layout = (tuple(int(v) for v in window), float(scale))
    if getattr(legend, "legend_entries", None) == entries and getattr(legend, "legend_layout", None) == layout:
        return legend
    if getattr(legend, "legend_entries", None) != entries:
        legend.SetNumberOfEntries(len(entries))
        for k, (label, color) in enumerate(entries):
            rgb = [int(color[i:i + 2], 16) / 255.0 for i in (1, 3, 5)] if color.startswith("#") else [0.8, 0.8, 0.8]
            legend.SetEntry(k, _swatch(), label, rgb)
    w, h = (max(int(v), 1) for v in window)
    longest = max((len(label) for label, _ in entries), default=1)
    height = min(0.5, LEGEND_LINE_PX * scale * len(entries) / h)
    width = min(0.45, (_LEGEND_MARGIN_PX + LEGEND_CHAR_PX * longest) * scale / w)
    legend.GetPositionCoordinate().SetValue(0.015, 0.975 - height)
    legend.GetPosition2Coordinate().SetValue(width, height)
    legend.legend_entries = entries
    legend.legend_layout = layout
    return legend


def _clim(values: np.ndarray, diverging: bool) -> list[float] | None:
    """The colour range of a field's values.

    A field that is constant up to floating-point round-off gets the range of
    a constant, so the noise is not spread over the whole colour map.

    >>> _clim(np.array([0.0, 6.5e-16, 1.95e-15]), False)
    [-0.5, 0.5]
    >>> _clim(np.array([84.6, 89.6]), False)
    [84.6, 89.6]
    """
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    scale = max(1.0, abs(lo), abs(hi))
    if hi - lo <= ROUND_OFF * scale:
        mid = 0.5 * (lo + hi)
        lo = hi = 0.0 if abs(mid) <= ROUND_OFF else mid
        diverging = False
    if diverging:
        m = max(abs(lo), abs(hi)) or 1.0
        return [-m, m]
    if lo == hi:
        pad = 0.5 * abs(lo) if lo else 0.5
        return [lo - pad, hi + pad]
    return [lo, hi]


def _stride_note(kept: int, total: int, what: str) -> str | None:
    if kept >= total:
        return None
    return f"drawn {kept:,} of {total:,} {what} (budget)"


# ----------------------------------------------------------------------------- builders

@register_visual(Mesh)
def _mesh_visuals(mesh: Mesh, name: str, budget: int) -> list[Visual]:
    vertices = _points(f"{name}: mesh vertices", mesh.vertices, "(V, 3)", 2)
    triangles = np.asarray(mesh.triangles)
    if triangles.ndim != 2 or triangles.shape[1] != 3 or (triangles.size and triangles.dtype.kind not in "iu"):
        raise ValueError(f"{name}: mesh triangles: expected an int array of shape (T, 3), got "
                         f"{triangles.dtype} {triangles.shape}")
    normals = None
    if mesh.normals is not None:
        normals = _points(f"{name}: mesh normals", mesh.normals, "(V, 3)", 2)
        if normals.shape != vertices.shape:
            raise ValueError(f"{name}: mesh normals: expected shape {vertices.shape}, got {normals.shape}")
    scalars = {}
    for key, values in (mesh.scalars or {}).items():
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
        if arr.shape[0] != len(vertices):
            raise ValueError(f"{name}: mesh scalars {key!r}: expected {len(vertices)} values, got {arr.shape[0]}")
        scalars[str(key)] = arr
    grid = mesh.grid_shape is not None and int(np.prod(mesh.grid_shape)) == len(vertices)
    note = None
    if len(vertices) > budget and grid:  # a tessellated net: every s-th grid row and column
        R, C = (int(x) for x in mesh.grid_shape)
        s = net_stride(R, C, budget)
        rows, cols = grid_take(R, s), grid_take(C, s)
        vertices = grid_subset(vertices.reshape(R, C, 3), s).reshape(-1, 3)
        normals = None if normals is None else grid_subset(normals.reshape(R, C, 3), s).reshape(-1, 3)
        scalars = {k: grid_subset(v.reshape(R, C), s).reshape(-1) for k, v in scalars.items()}
        triangles = _grid_triangles(len(rows), len(cols))
        note = f"drawn {len(rows)} × {len(cols)} of a {R} × {C} vertex grid (budget)"
        R, C = len(rows), len(cols)
    else:  # its own triangles are drawn (the grid's above are not): they must index its vertices
        _check_triangles(name, triangles, len(vertices))
        if len(vertices) > budget:  # any other mesh: clustered to about the budget
            return [_clustered_mesh(mesh, name, vertices, triangles, budget)]
        R, C = mesh.grid_shape if grid else (None, None)
    if normals is None:
        normals = (_grid_normals(vertices.reshape(R, C, 3)) if R is not None
                   else _triangle_normals(vertices, triangles))
    arrays = {"Normals": normals, **scalars}
    role = getattr(mesh, "role", "surface")
    if role == "target":  # imported reference geometry: see-through, under the design
        style = dict(color=TARGET_COLOR, opacity=0.35, **_SURFACE_LOOK, scalars=None, show_scalar_bar=False)
    else:
        style = dict(color=SURFACE_COLOR, **_SURFACE_LOOK, scalars=None, show_scalar_bar=False)
    return [_surface_visual(name, vertices, triangles, arrays, style, note=note)]


def _check_triangles(name: str, triangles: np.ndarray, n_vertices: int) -> None:
    if triangles.size:
        lo, hi = int(triangles.min()), int(triangles.max())
        if lo < 0 or hi >= n_vertices:
            k = int(np.argmax((triangles < 0).any(axis=1) | (triangles >= n_vertices).any(axis=1)))
            raise ValueError(f"{name}: mesh triangle {k} = {triangles[k].tolist()} indexes outside the "
                             f"{n_vertices} vertices")


def _clustered_mesh(mesh: Mesh, name: str, vertices: np.ndarray, triangles: np.ndarray, budget: int) -> Visual:
    """A mesh that is not a grid, over budget: vertex clustering (``vtkQuadricClustering``) to about ``budget``."""
    from vtkmodules.vtkFiltersCore import vtkQuadricClustering

    poly = _triangle_polydata(vertices, triangles)
    n = max(2, int(round(math.sqrt(budget / 2.0))))
    alg = vtkQuadricClustering()
    alg.SetInputData(poly)
    alg.SetNumberOfDivisions(n, n, n)
    alg.AutoAdjustNumberOfDivisionsOn()
    alg.Update()
    out = pv.wrap(alg.GetOutput()).compute_normals(cell_normals=False, auto_orient_normals=False)
    role = getattr(mesh, "role", "surface")
    style = dict(color=TARGET_COLOR if role == "target" else SURFACE_COLOR, **_SURFACE_LOOK, scalars=None,
                 show_scalar_bar=False)
    if role == "target":
        style["opacity"] = 0.35
    note = f"drawn as {out.n_points:,} clustered vertices of {len(vertices):,} (budget)"
    return Visual(name, out, style, "surface", note=note)


def _net_visuals(points: np.ndarray, name: str, budget: int, *, color: str, vertices: bool = True,
                 construction: bool = False) -> list[Visual]:
    M, N = points.shape[:2]
    rows, cols, note = _decimated_net(points, budget)
    grid = points if note is None else points[rows][:, cols]
    m, n = grid.shape[:2]
    # at most MAX_NET_POLYLINES of each family (the others would not show as lines any more)
    t_r = max(1, -(-m // MAX_NET_POLYLINES))
    t_c = max(1, -(-n // MAX_NET_POLYLINES))
    lines = _net_lines(m, n, grid_take(m, t_r), grid_take(n, t_c))
    if (t_r > 1 or t_c > 1) and note is None:
        note = f"every {_ordinal(max(t_r, t_c))} polyline of a {M} × {N} net drawn"
    width, opacity = (1.0, CONSTRUCTION_OPACITY) if construction else (2.0, 1.0)
    out = [Visual(name, pv.PolyData(_flat_points(grid), lines=lines),
                  dict(color=color, line_width=width, opacity=opacity, lighting=False), "lines",
                  construction=construction, note=note)]
    if vertices and M * N <= MAX_NET_VERTICES:
        dots = pv.PolyData(_flat_points(points))
        out.append(Visual(f"{name}.vertices", dots, dict(color=color, point_size=4.0 if construction else 6.0,
                                                        opacity=opacity, render_points_as_spheres=True), "points",
                          construction=construction))
    return out


@register_visual(AffineMinimalNet)
def _affine_net_visuals(net: AffineMinimalNet, name: str, budget: int) -> list[Visual]:
    points = _points(f"{name}: net", net.points, "(M, N, 3)", 3)
    return _net_visuals(points, name, budget, color=NET_COLOR)


def translational_grid(net: TranslationalNet, budget: int) -> tuple[np.ndarray, str | None, tuple[int, int]]:
    """The points u_i + v_j of a co-normal net at the rows and columns kept within ``budget``
    (the full net's points are never made), a decimation note, and the full (M, N)."""
    u, v = np.asarray(net.u, dtype=np.float64), np.asarray(net.v, dtype=np.float64)
    M, N = len(u), len(v)
    s = net_stride(M, N, budget)
    rows, cols = grid_take(M, s), grid_take(N, s)
    note = None if s == 1 else f"drawn {len(rows)} × {len(cols)} of {M} × {N} (every {_ordinal(s)} row and column)"
    return u[rows][:, None, :] + v[cols][None, :, :], note, (M, N)


@register_visual(TranslationalNet)
def _translational_net_visuals(net: TranslationalNet, name: str, budget: int) -> list[Visual]:
    grid, note, (M, N) = translational_grid(net, budget)
    grid = _points(f"{name}: co-normal net", grid, "(M, N, 3)", 3)
    out = _net_visuals(grid, name, budget, color=CONORMAL_COLOR, construction=True, vertices=M * N <= MAX_NET_VERTICES)
    if note is not None:
        out[0].note = note  # of the whole net, not of the grid kept
    if M > 1 and N > 1:
        m, n = grid.shape[:2]
        skin = pv.PolyData.from_regular_faces(_flat_points(grid), _quad_faces(m, n))
        skin.point_data["Normals"] = _grid_normals(grid)
        skin.point_data.active_normals_name = "Normals"
        out.insert(0, Visual(f"{name}.faces", skin, dict(color=CONORMAL_COLOR, opacity=0.12, **_SURFACE_LOOK),
                             "surface", construction=True, note=note))
    return out


@register_visual(np.ndarray)
def _array_visuals(arr: np.ndarray, name: str, budget: int) -> list[Visual]:
    if arr.ndim == 3 and arr.shape[-1] == 3 and arr.dtype.kind in "fiu":
        return _net_visuals(_points(f"{name}: net", arr, "(M, N, 3)", 3), name, budget, color=NET_COLOR)
    if arr.ndim == 2 and arr.shape[-1] == 3 and arr.dtype.kind in "fiu" and arr.shape[0] >= 2:
        pts = _points(f"{name}: polyline", arr, "(K, 3)", 2)
        note = None
        if len(pts) > budget:
            keep = grid_take(len(pts), -(-(len(pts) - 1) // (budget - 1)))
            note = _stride_note(len(keep), len(pts), "polyline vertices")
            pts = pts[keep]
        poly = pv.PolyData(_flat_points(pts), lines=np.concatenate([[len(pts)], np.arange(len(pts))]))
        return [Visual(name, poly, dict(color=POLYLINE_COLOR, line_width=3.0, lighting=False), "lines", note=note)]
    return []  # vectors, scalars, other arrays: nothing to draw


@register_visual(Lines)
def _lines_visuals(lines: Lines, name: str, budget: int) -> list[Visual]:
    seg = np.asarray(lines.segments)
    if seg.size == 0:
        return []
    if seg.ndim != 3 or seg.shape[1:] != (2, 3):
        raise ValueError(f"{name}: lines {lines.name!r}: expected segments of shape (L, 2, 3), got {seg.shape}")
    L = seg.shape[0]
    note = None
    if 2 * L > budget:  # every s-th segment, counted before anything is copied
        s = -(-2 * L // budget)
        seg = seg[::s]
        note = _stride_note(len(seg), L, "segments")
    seg = _points(f"{name}: lines {lines.name!r}", seg, "(L, 2, 3)", 3)
    poly = pv.PolyData(_flat_points(seg), lines=_segment_lines(seg.shape[0]))
    color = LINE_COLORS.get(lines.name, LINES_COLOR)
    return [Visual(name, poly, dict(color=color, line_width=1.5, lighting=False), "lines", note=note)]


def _field_samples(M: int, N: int, budget: int, per_patch: bool) -> int:
    """Cells per patch side of a field's surface within ``budget`` vertices (0: even 1 is too many)."""
    for k in range(FIELD_SAMPLES, 0, -1):
        n = (M - 1) * (N - 1) * (k + 1) ** 2 if per_patch else ((M - 1) * k + 1) * ((N - 1) * k + 1)
        if n <= budget:
            return k
    return 0


@register_visual(Field)
def _field_visuals(f: Field, name: str, budget: int) -> list[Visual]:
    points = np.asarray(f.points)
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"{name}: field {f.name!r} net: expected shape (M, N, 3), got {points.shape}")
    M, N = points.shape[:2]
    values = np.asarray(f.values, dtype=np.float64)
    expected = {"vertex": (M, N), "face": (M - 1, N - 1), "edge_u": (M - 1, N), "edge_v": (M, N - 1)}
    if f.location not in expected:
        raise ValueError(f"{name}: field {f.name!r}: location must be one of {sorted(expected)}, got {f.location!r}")
    if values.shape != expected[f.location]:
        raise ValueError(f"{name}: field {f.name!r} ({f.location}): expected values of shape "
                         f"{expected[f.location]} for a {M} x {N} net, got {values.shape}")
    title = scalar_title(f)
    exact = _exact(values)
    diverging = bool(np.nanmin(values, initial=0.0) < 0.0 < np.nanmax(values, initial=0.0))
    bar = dict(title=title, vertical=True, position_x=0.86, position_y=0.1, width=0.07, height=0.6, fmt="%.3g",
               n_labels=5, color="#e3e6ea", title_font_size=14, label_font_size=12)
    if exact is not None:  # constant up to round-off: one colour, and the bar says "exact"
        mid = float(np.mean(values))
        cmap, clim, bar = [EXACT_COLOR, EXACT_COLOR], [mid - 1.0, mid + 1.0], dict(bar, n_labels=0)
    else:
        cmap, clim = "coolwarm" if diverging else "viridis", _clim(values, diverging)
    # the colour map is made here, off the GUI thread (matplotlib), once per content; the mapper takes it as is
    style = dict(scalars=title, cmap=colour_table(cmap, clim, "#ff00ff"), clim=clim, show_scalar_bar=True,
                 scalar_bar_args=bar)
    # decimation, decided from the counts before anything is allocated
    per_patch = f.location == "face"
    k = _field_samples(M, N, budget, per_patch) if f.location in ("vertex", "face") else 1
    note = None
    if k == 0 or (f.location in ("edge_u", "edge_v") and 2 * values.size > budget):
        per = 4 if per_patch else 1
        rows, cols, _ = _decimated_net(points, max(budget // per, 4) if f.location in ("vertex", "face")
                                       else max(budget // 4, 4))
        points = points[rows][:, cols]
        if f.location == "vertex":
            values = block_extremes(values, rows, cols)
        elif f.location == "face":
            values = block_extremes(values, rows[:-1], cols[:-1])
        elif f.location == "edge_u":
            values = block_extremes(values, rows[:-1], cols)
        else:
            values = block_extremes(values, rows, cols[:-1])
        note = (f"drawn on {len(rows)} × {len(cols)} of {M} × {N} vertices; each shows the extreme value "
                "of its block (budget)")
        k = 1
    points = _points(f"{name}: field {f.name!r} net", points, "(M, N, 3)", 3)
    if f.location in ("edge_u", "edge_v"):
        return [_edge_field(f, name, points, values, title, style, note, exact)]
    if f.location == "vertex":
        pts, tris, normals = _bilinear_surface(points, k)
        # bilinear interpolation of the vertex values over each patch, like the surface itself
        colours = _bilinear_grid(values[..., None], k).reshape(-1)
    else:
        # every patch has its own vertices, all carrying the patch's value: flat colours per patch
        pts, tris, normals = _patch_surface(points, k)
        colours = np.repeat(values.reshape(-1), (k + 1) ** 2)
    style.update(_SURFACE_LOOK, preference="point")
    return [_surface_visual(name, pts, tris, {"Normals": normals, title: colours}, style, layer=1, note=note,
                            exact=exact)]


def _edge_field(f: Field, name: str, points: np.ndarray, values: np.ndarray, title: str, style: dict, note, exact):
    if f.location == "edge_u":
        seg = np.stack([points[:-1, :], points[1:, :]], axis=2)
    else:
        seg = np.stack([points[:, :-1], points[:, 1:]], axis=2)
    seg = seg.reshape(-1, 2, 3)
    poly = pv.PolyData(_flat_points(seg), lines=_segment_lines(seg.shape[0]))
    poly.point_data[title] = np.repeat(values.reshape(-1), 2)  # both ends of each edge: one colour per edge
    style.update(line_width=4.0, lighting=False, preference="point")
    return Visual(name, poly, style, "lines", layer=1, note=note, exact=exact)


_ARROW = pv.Arrow(tip_length=0.25, tip_radius=0.08, shaft_radius=0.025, tip_resolution=12, shaft_resolution=12)


@register_visual(Glyphs)
def _glyph_visuals(g: Glyphs, name: str, budget: int) -> list[Visual]:
    origins = np.asarray(g.origins)
    directions = np.asarray(g.directions)
    if origins.shape != directions.shape:
        raise ValueError(f"{name}: glyphs {g.name!r}: {origins.shape[0]} origins but {directions.shape[0]} directions")
    if len(origins) == 0:
        return []
    note = None
    per = _ARROW.n_points
    if len(origins) * per > budget:  # every s-th arrow
        s = -(-len(origins) * per // budget)
        origins, directions = origins[::s], directions[::s]
        note = _stride_note(len(origins), len(g.origins), "arrows")
    origins = _points(f"{name}: glyphs {g.name!r} origins", origins, "(K, 3)", 2)
    directions = _points(f"{name}: glyphs {g.name!r} directions", directions, "(K, 3)", 2)
    seeds = pv.PolyData(np.ascontiguousarray(origins))
    seeds.point_data["vectors"] = directions
    arrows = seeds.glyph(orient="vectors", scale="vectors", factor=1.0, geom=_ARROW)
    for key in list(arrows.point_data.keys()):  # colour is uniform; keep only the geometry
        if key != "Normals":
            del arrows.point_data[key]
    return [Visual(name, arrows, dict(color=GLYPH_COLOR, **_SURFACE_LOOK, scalars=None, opacity=0.8), "glyphs",
                   construction=True, note=note)]


def _sequence_visuals(items, name: str, budget: int) -> list[Visual]:
    out: list[Visual] = []
    for k, item in enumerate(items):
        out.extend(visuals_for(item, f"{name}[{k}]", budget))
    return out


VISUALS[list] = _sequence_visuals
VISUALS[tuple] = _sequence_visuals


# ----------------------------------------------------------------------------- in-place updates

def _cell_arrays(ds: pv.PolyData):
    for cells in (ds.GetVerts(), ds.GetLines(), ds.GetPolys(), ds.GetStrips()):
        yield cells.GetNumberOfCells(), cells.GetOffsetsArray(), cells.GetConnectivityArray()


def _same_topology(old: pv.DataSet, new: pv.DataSet) -> bool:
    if type(old) is not type(new) or old.n_points != new.n_points or old.n_cells != new.n_cells:
        return False
    if isinstance(old, pv.PolyData):
        for (n_a, off_a, con_a), (n_b, off_b, con_b) in zip(_cell_arrays(old), _cell_arrays(new)):
            if n_a != n_b:
                return False
            if n_a and not (np.array_equal(vtk_to_numpy(con_a), vtk_to_numpy(con_b))
                            and np.array_equal(vtk_to_numpy(off_a), vtk_to_numpy(off_b))):
                return False
        return True
    if isinstance(old, pv.StructuredGrid):
        return tuple(old.dimensions) == tuple(new.dimensions)
    if isinstance(old, pv.UnstructuredGrid):
        return np.array_equal(old.celltypes, new.celltypes) and np.array_equal(old.cell_connectivity,
                                                                              new.cell_connectivity)
    return False


def _same_arrays(a, b) -> bool:
    if list(a.keys()) != list(b.keys()):
        return False
    return all(a[k].shape == b[k].shape and a[k].dtype == b[k].dtype for k in a.keys())


def _update_triangles(old: pv.DataSet, new: Visual) -> bool:
    """update_dataset for a triangle surface given as arrays: compared and copied without a new dataset."""
    tris, pts, arrays = new.triangles, new.points, new.point_arrays
    if type(old) is not pv.PolyData or old.n_points != len(pts):
        return False
    polys = old.GetPolys()
    if (polys.GetNumberOfCells() != len(tris) or old.GetVerts().GetNumberOfCells() or old.GetLines().GetNumberOfCells()
            or old.GetStrips().GetNumberOfCells() or old.GetCellData().GetNumberOfArrays()):
        return False
    if len(tris):
        if polys.IsHomogeneous() != 3:  # every cell a triangle (cheap: VTK keeps the offsets implicit)
            return False
        con = vtk_to_numpy(polys.GetConnectivityArray())
        # the cells share the buffer of a read-only index (the kernel's and the grids' here are cached): the same
        # cells then, without comparing them
        shared = (not tris.flags.writeable and con.dtype == tris.dtype and con.size == tris.size
                  and con.ctypes.data == tris.ctypes.data)
        if not (shared or np.array_equal(con, tris.reshape(-1))):
            return False
    pd = old.GetPointData()  # VTK's own calls: pyvista's wrappers cost more than the checks here
    if pd.GetNumberOfArrays() != len(arrays):
        return False
    targets = []
    for key, arr in arrays.items():
        vtk_arr = pd.GetAbstractArray(key)
        if vtk_arr is None:
            return False
        target = vtk_to_numpy(vtk_arr)
        if target.size != np.size(arr) or target.shape[0] != np.shape(arr)[0]:
            return False
        targets.append((vtk_arr, target, arr))
    if len(pts):
        np.copyto(vtk_to_numpy(old.GetPoints().GetData()), pts)  # into the VTK buffer itself
        old.GetPoints().Modified()
    for vtk_arr, target, arr in targets:
        np.copyto(target.reshape(np.shape(arr)), arr)
        vtk_arr.Modified()
    old.Modified()
    return True


def update_dataset(old: pv.DataSet, new: Visual) -> bool:
    """Copy ``new``'s points and data arrays into ``old`` when the topology is unchanged.

    The topology is unchanged when both are the same dataset type with the
    same number of points and cells, the same cell connectivity and the same
    point/cell array names and shapes.  Then the points (and the arrays, e.g.
    normals or field values) are copied into ``old``'s own buffers, ``old`` is
    marked modified, and True is returned: any actor drawing ``old`` shows
    the new geometry at its next render.  Otherwise nothing changes and the
    result is False (the caller rebuilds the actor).

    >>> a = visuals_for(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]])[0].dataset
    >>> update_dataset(a, visuals_for(np.array([[0., 0, 0], [0, 2, 0], [0, 3, 0]]))[0])
    False
    """
    if new.triangles is not None and new.points is not None and new.point_arrays is not None:
        return _update_triangles(old, new)
    ds = new.dataset
    if not (_same_topology(old, ds) and _same_arrays(old.point_data, ds.point_data)
            and _same_arrays(old.cell_data, ds.cell_data)):
        return False
    if old.n_points:
        np.copyto(vtk_to_numpy(old.GetPoints().GetData()), vtk_to_numpy(ds.GetPoints().GetData()))
        old.GetPoints().Modified()
    for src, dst in ((ds.point_data, old.point_data), (ds.cell_data, old.cell_data)):
        for key in src.keys():
            target = dst.GetAbstractArray(key)
            np.copyto(vtk_to_numpy(target), vtk_to_numpy(src.GetAbstractArray(key)))
            target.Modified()
    old.Modified()
    return True
