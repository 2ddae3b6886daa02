"""How the viewport draws a value: a registry from value types to pyvista visuals (no Qt).

Every drawable value type has one builder in :data:`VISUALS`; :func:`visuals_for`
looks the value's type up along its MRO (so subclasses draw like their base)
and returns a list of :class:`Visual` — a named pyvista dataset plus the
``add_mesh`` keywords that style it.  Values without a builder (numbers,
strings, tables) draw nothing.

=====================  ========================================================
value                  visuals
=====================  ========================================================
``Mesh``               smooth surface (its normals as point normals)
``AffineMinimalNet``   the two families of net polylines (+ vertices if small)
``(M, N, 3)`` array    as an affine minimal net
``TranslationalNet``   co-normal net: purple polylines over a faint purple skin
``(K, 3)`` array       one polyline
``Lines``              line segments
``Field``              the net coloured by the values, with a scalar bar:
                       vertex values as point data, face values as cell data
                       of the quads, edge values on coloured edges
``Glyphs``             arrows
``list`` / ``tuple``   the visuals of each item
=====================  ========================================================

A viewport keeps the dataset of a visual across evaluations:
:func:`update_dataset` copies new points (and arrays) into the old dataset
when the connectivity is unchanged — a slider drag then moves points, it
never rebuilds a pipeline.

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
"""
from __future__ import annotations

import functools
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
    "update_dataset",
    "scalar_title",
    "SURFACE_COLOR",
    "NET_COLOR",
    "CONORMAL_COLOR",
    "LINES_COLOR",
    "LINE_COLORS",
    "POLYLINE_COLOR",
    "GLYPH_COLOR",
    "HIGHLIGHT_COLOR",
    "MAX_NET_VERTICES",
    "FIELD_SAMPLES",
]

SURFACE_COLOR = "#e2cfae"      # the bilinear surface: warm light stone
NET_COLOR = "#3d8fe0"          # net polylines: reads on the warm surface and on the dark background
CONORMAL_COLOR = "#b07cff"     # the co-normal (translational) net
LINES_COLOR = "#ffd54f"        # rulings and other segments
POLYLINE_COLOR = "#ff9f43"     # curves
GLYPH_COLOR = "#ef5350"        # arrows
HIGHLIGHT_COLOR = "#ff8c00"    # the selected nodes' geometry
#: colours of line families by ``Lines.name`` (others: LINES_COLOR)
LINE_COLORS = {"net": NET_COLOR, "rulings": LINES_COLOR, "polylines": NET_COLOR}
#: cells per patch side of the bilinear surface a vertex or face field is drawn on (as surface.bilinear's samples)
FIELD_SAMPLES = 4
#: nets with at most this many vertices also show their vertices as dots
MAX_NET_VERTICES = 1600

_SURFACE_LOOK = dict(ambient=0.2, diffuse=0.8, specular=0.3, specular_power=30.0, interpolation="phong")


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
    """

    def __init__(self, name: str, dataset: pv.DataSet | None = None, style: dict | None = None,
                 role: str = "surface", layer: int = 0, *, build: Callable[[], pv.DataSet] | None = None,
                 points: np.ndarray | None = None, triangles: np.ndarray | None = None,
                 point_arrays: dict | None = None):
        if dataset is None and build is None:
            raise ValueError(f"visual {name!r}: give a dataset or a build function")
        self.name = name
        self.style = dict(style or {})
        self.role = role
        self.layer = layer
        self.points = points
        self.triangles = triangles
        self.point_arrays = point_arrays
        self._dataset = dataset
        self._build = build

    @property
    def dataset(self) -> pv.DataSet:
        if self._dataset is None:
            self._dataset = self._build()
        return self._dataset

    def __repr__(self) -> str:
        return f"Visual({self.name!r}, role={self.role!r})"


Builder = Callable[[object, str], list[Visual]]
#: value type -> builder(value, name) -> list of visuals
VISUALS: dict[type, Builder] = {}


def register_visual(value_type: type):
    """Register a builder ``fn(value, name) -> list[Visual]`` for ``value_type`` (a decorator)."""

    def deco(fn: Builder) -> Builder:
        VISUALS[value_type] = fn
        return fn

    return deco


def visuals_for(value, name: str = "value") -> list[Visual]:
    """The visuals of ``value``, named after ``name`` (the output port).

    The builder is found in :data:`VISUALS` along ``type(value).__mro__``;
    a value no builder knows (a number, a string, a table) gives ``[]``.

    >>> visuals_for(3.5), visuals_for("text")
    ([], [])
    """
    for cls in type(value).__mro__:
        builder = VISUALS.get(cls)
        if builder is not None:
            return builder(value, name)
    return []


# ----------------------------------------------------------------------------- checks and small helpers

def _points(what: str, a, shape_text: str, ndim: int) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != ndim or arr.shape[-1] != 3:
        raise ValueError(f"{what}: expected shape {shape_text}, got {arr.shape}")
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
    tris = np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    tris.flags.writeable = False
    return tris


@functools.lru_cache(maxsize=16)
def _patch_triangles(P: int, k: int) -> np.ndarray:
    """The triangles of P patches of (k+1)^2 vertices each (patch-major), each a k x k grid."""
    local = _grid_triangles(k + 1, k + 1)
    offsets = (np.arange(P) * ((k + 1) ** 2))[:, None, None]
    tris = (local[None] + offsets).reshape(-1, 3)
    tris.flags.writeable = False
    return tris


def _surface_visual(name: str, points: np.ndarray, triangles: np.ndarray, arrays: dict, style: dict,
                    role: str = "surface", layer: int = 0) -> Visual:
    """A triangle-surface visual from arrays, its dataset built only when first needed.

    ``arrays`` are point arrays ("Normals" becomes the active normals).  All
    are copied into the dataset, so it owns its buffers.
    """

    def build() -> pv.PolyData:
        poly = pv.PolyData.from_regular_faces(_flat_points(points), np.array(triangles, dtype=np.int64))
        for key, arr in arrays.items():
            poly.point_data[key] = np.array(arr, copy=True)
        if "Normals" in arrays:
            poly.point_data.active_normals_name = "Normals"
        return poly

    return Visual(name, style=style, role=role, layer=layer, build=build, points=points, triangles=triangles,
                  point_arrays=arrays)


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


def _net_lines(M: int, N: int) -> np.ndarray:
    """Line cells of the M polylines f_i. and the N polylines f_.j of an M x N grid."""
    idx = np.arange(M * N).reshape(M, N)
    rows = np.concatenate([np.full((M, 1), N), idx], axis=1).ravel()
    cols = np.concatenate([np.full((N, 1), M), idx.T], axis=1).ravel()
    return np.concatenate([rows, cols])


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


def _clim(values: np.ndarray, diverging: bool) -> list[float] | None:
    """The colour range of a field's values.

    A field that is constant up to floating-point round-off (a smoothness
    certificate of an exact construction: every value about 1e-15) gets the
    range of a constant, so the noise is not spread over the whole colour map.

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


# ----------------------------------------------------------------------------- builders

@register_visual(Mesh)
def _mesh_visuals(mesh: Mesh, name: str) -> list[Visual]:
    vertices = _points(f"{name}: mesh vertices", mesh.vertices, "(V, 3)", 2)
    triangles = np.asarray(mesh.triangles)
    if triangles.ndim != 2 or triangles.shape[1] != 3 or (triangles.size and triangles.dtype.kind not in "iu"):
        raise ValueError(f"{name}: mesh triangles: expected an int array of shape (T, 3), got "
                         f"{triangles.dtype} {triangles.shape}")
    if triangles.size:
        lo, hi = int(triangles.min()), int(triangles.max())
        if lo < 0 or hi >= len(vertices):
            k = int(np.argmax((triangles < 0).any(axis=1) | (triangles >= len(vertices)).any(axis=1)))
            raise ValueError(f"{name}: mesh triangle {k} = {triangles[k].tolist()} indexes outside the "
                             f"{len(vertices)} vertices")
    if mesh.normals is not None:
        normals = _points(f"{name}: mesh normals", mesh.normals, "(V, 3)", 2)
        if normals.shape != vertices.shape:
            raise ValueError(f"{name}: mesh normals: expected shape {vertices.shape}, got {normals.shape}")
    elif mesh.grid_shape is not None and int(np.prod(mesh.grid_shape)) == len(vertices):
        normals = _grid_normals(vertices.reshape(*mesh.grid_shape, 3))
    else:
        normals = _triangle_normals(vertices, triangles)
    arrays = {"Normals": normals}
    for key, values in (mesh.scalars or {}).items():
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
        if arr.shape[0] != len(vertices):
            raise ValueError(f"{name}: mesh scalars {key!r}: expected {len(vertices)} values, got {arr.shape[0]}")
        arrays[str(key)] = arr

    style = dict(color=SURFACE_COLOR, **_SURFACE_LOOK, scalars=None, show_scalar_bar=False)
    return [_surface_visual(name, vertices, triangles, arrays, style)]


def _net_visuals(points: np.ndarray, name: str, *, color: str, vertices: bool = True,
                 opacity: float = 1.0) -> list[Visual]:
    M, N = points.shape[:2]
    lines = pv.PolyData(_flat_points(points), lines=_net_lines(M, N))
    out = [Visual(name, lines, dict(color=color, line_width=2.0, opacity=opacity, lighting=False), "lines")]
    if vertices and M * N <= MAX_NET_VERTICES:
        dots = pv.PolyData(_flat_points(points))
        out.append(Visual(f"{name}.vertices", dots, dict(color=color, point_size=6.0, opacity=opacity,
                                                        render_points_as_spheres=True), "points"))
    return out


@register_visual(AffineMinimalNet)
def _affine_net_visuals(net: AffineMinimalNet, name: str) -> list[Visual]:
    points = _points(f"{name}: net", net.points, "(M, N, 3)", 3)
    return _net_visuals(points, name, color=NET_COLOR)


@register_visual(TranslationalNet)
def _translational_net_visuals(net: TranslationalNet, name: str) -> list[Visual]:
    points = _points(f"{name}: co-normal net", net.points, "(M, N, 3)", 3)
    M, N = points.shape[:2]
    out = _net_visuals(points, name, color=CONORMAL_COLOR, opacity=0.85)
    if M > 1 and N > 1:
        skin = pv.PolyData.from_regular_faces(_flat_points(points), _quad_faces(M, N))
        skin.point_data["Normals"] = _grid_normals(points)
        skin.point_data.active_normals_name = "Normals"
        out.insert(0, Visual(f"{name}.faces", skin, dict(color=CONORMAL_COLOR, opacity=0.22, **_SURFACE_LOOK),
                             "surface"))
    return out


@register_visual(np.ndarray)
def _array_visuals(arr: np.ndarray, name: str) -> list[Visual]:
    if arr.ndim == 3 and arr.shape[-1] == 3 and arr.dtype.kind in "fiu":
        return _net_visuals(_points(f"{name}: net", arr, "(M, N, 3)", 3), name, color=NET_COLOR)
    if arr.ndim == 2 and arr.shape[-1] == 3 and arr.dtype.kind in "fiu" and arr.shape[0] >= 2:
        pts = _points(f"{name}: polyline", arr, "(K, 3)", 2)
        poly = pv.PolyData(_flat_points(pts), lines=np.concatenate([[len(pts)], np.arange(len(pts))]))
        return [Visual(name, poly, dict(color=POLYLINE_COLOR, line_width=3.0, lighting=False), "lines")]
    return []  # vectors, scalars, other arrays: nothing to draw


@register_visual(Lines)
def _lines_visuals(lines: Lines, name: str) -> list[Visual]:
    seg = np.asarray(lines.segments, dtype=np.float64)
    if seg.size == 0:
        return []
    if seg.ndim != 3 or seg.shape[1:] != (2, 3):
        raise ValueError(f"{name}: lines {lines.name!r}: expected segments of shape (L, 2, 3), got {seg.shape}")
    seg = _points(f"{name}: lines {lines.name!r}", seg, "(L, 2, 3)", 3)
    poly = pv.PolyData(_flat_points(seg), lines=_segment_lines(seg.shape[0]))
    color = LINE_COLORS.get(lines.name, LINES_COLOR)
    return [Visual(name, poly, dict(color=color, line_width=1.5, lighting=False), "lines")]


@register_visual(Field)
def _field_visuals(f: Field, name: str) -> list[Visual]:
    points = _points(f"{name}: field {f.name!r} net", f.points, "(M, N, 3)", 3)
    M, N = points.shape[:2]
    values = np.asarray(f.values, dtype=np.float64)
    expected = {"vertex": (M, N), "face": (M - 1, N - 1), "edge_u": (M - 1, N), "edge_v": (M, N - 1)}
    if f.location not in expected:
        raise ValueError(f"{name}: field {f.name!r}: location must be one of {sorted(expected)}, got {f.location!r}")
    if values.shape != expected[f.location]:
        raise ValueError(f"{name}: field {f.name!r} ({f.location}): expected values of shape "
                         f"{expected[f.location]} for a {M} x {N} net, got {values.shape}")
    title = scalar_title(f)
    diverging = bool(np.nanmin(values, initial=0.0) < 0.0 < np.nanmax(values, initial=0.0))
    style = dict(scalars=title, cmap="coolwarm" if diverging else "viridis", clim=_clim(values, diverging),
                 nan_color="#ff00ff", show_scalar_bar=True,
                 scalar_bar_args=dict(title=title, vertical=True, position_x=0.86, position_y=0.1, width=0.07,
                                      height=0.6, fmt="%.3g", n_labels=5, color="#e3e6ea",
                                      title_font_size=14, label_font_size=12))
    if f.location in ("edge_u", "edge_v"):
        return _edge_field(f, name, points, values, title, style)
    # values as point data (a face value repeated on its patch's own vertices): one kind of surface,
    # updated in place like the mesh
    if f.location == "vertex":
        pts, tris, normals = _bilinear_surface(points, FIELD_SAMPLES)
        # bilinear interpolation of the vertex values over each patch, like the surface itself
        colours = _bilinear_grid(values[..., None], FIELD_SAMPLES).reshape(-1)
    else:
        # every patch has its own vertices, all carrying the patch's value: flat colours per patch
        pts, tris, normals = _patch_surface(points, FIELD_SAMPLES)
        colours = np.repeat(values.reshape(-1), (FIELD_SAMPLES + 1) ** 2)
    style.update(_SURFACE_LOOK, preference="point")
    return [_surface_visual(name, pts, tris, {"Normals": normals, title: colours}, style, layer=1)]


def _edge_field(f: Field, name: str, points: np.ndarray, values: np.ndarray, title: str, style: dict):
    if f.location == "edge_u":
        seg = np.stack([points[:-1, :], points[1:, :]], axis=2)
    else:
        seg = np.stack([points[:, :-1], points[:, 1:]], axis=2)
    seg = seg.reshape(-1, 2, 3)
    poly = pv.PolyData(_flat_points(seg), lines=_segment_lines(seg.shape[0]))
    poly.point_data[title] = np.repeat(values.reshape(-1), 2)  # both ends of each edge: one colour per edge
    style.update(line_width=4.0, lighting=False, preference="point")
    return [Visual(name, poly, style, "lines", layer=1)]


_ARROW = pv.Arrow(tip_length=0.25, tip_radius=0.08, shaft_radius=0.025, tip_resolution=12, shaft_resolution=12)


@register_visual(Glyphs)
def _glyph_visuals(g: Glyphs, name: str) -> list[Visual]:
    origins = _points(f"{name}: glyphs {g.name!r} origins", g.origins, "(K, 3)", 2)
    directions = _points(f"{name}: glyphs {g.name!r} directions", g.directions, "(K, 3)", 2)
    if origins.shape != directions.shape:
        raise ValueError(f"{name}: glyphs {g.name!r}: {origins.shape[0]} origins but {directions.shape[0]} directions")
    if len(origins) == 0:
        return []
    seeds = pv.PolyData(np.ascontiguousarray(origins))
    seeds.point_data["vectors"] = directions
    arrows = seeds.glyph(orient="vectors", scale="vectors", factor=1.0, geom=_ARROW)
    for key in list(arrows.point_data.keys()):  # colour is uniform; keep only the geometry
        if key != "Normals":
            del arrows.point_data[key]
    return [Visual(name, arrows, dict(color=GLYPH_COLOR, **_SURFACE_LOOK, scalars=None), "glyphs")]


def _sequence_visuals(items, name: str) -> list[Visual]:
    out: list[Visual] = []
    for k, item in enumerate(items):
        out.extend(visuals_for(item, f"{name}[{k}]"))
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
            or old.GetStrips().GetNumberOfCells() or old.cell_data.keys()):
        return False
    if len(tris):
        if polys.IsHomogeneous() != 3:  # every cell a triangle (cheap: VTK keeps the offsets implicit)
            return False
        if not np.array_equal(vtk_to_numpy(polys.GetConnectivityArray()), tris.reshape(-1)):
            return False
    pd = old.point_data
    if set(pd.keys()) != set(arrays) or any(pd[k].shape != np.shape(a) for k, a in arrays.items()):
        return False
    if len(pts):
        np.copyto(vtk_to_numpy(old.GetPoints().GetData()), pts)  # into the VTK buffer itself
        old.GetPoints().Modified()
    for key, arr in arrays.items():
        vtk_arr = pd.GetAbstractArray(key)
        np.copyto(vtk_to_numpy(vtk_arr).reshape(np.shape(arr)), arr)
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
