"""Port types of the geometry node library and the value classes that flow along them.

=====================  =======================================================
port type              value
=====================  =======================================================
``polyline``           (K, 3) float64 array
``net``                any quad net: an (M, N, 3) array, an AffineMinimalNet or
                       a TranslationalNet (use :func:`net_points`)
``translational_net``  :class:`nodes.geometry.TranslationalNet` (a ``net``)
``affine_minimal_net`` :class:`nodes.geometry.AffineMinimalNet` (a ``net``)
``mesh``               :class:`Mesh` (triangles of the bilinear surface)
``lines``              :class:`Lines` (segments: rulings, net polylines)
``field``              :class:`Field` (scalars on a net, for colour maps)
``glyphs``             :class:`Glyphs` (arrows: axes, normals)
``table``              :class:`Table` (named columns, e.g. the panel schedule)
``points``             (K, 3) float64 array: a point cloud (e.g. a target)
``polylines``          a list of (K, 3) float64 arrays (e.g. imported curves)
=====================  =======================================================
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graph_engine.types import PortType, register_port_type
from nodes.geometry.types import AffineMinimalNet, TranslationalNet

__all__ = [
    "POLYLINE", "NET", "TRANSLATIONAL_NET", "AFFINE_MINIMAL_NET", "MESH", "LINES", "FIELD", "GLYPHS", "TABLE",
    "Mesh", "Lines", "Field", "Glyphs", "Table", "net_points", "net_conormals", "real_array",
    "POINTS", "POLYLINES",
]

POLYLINE = register_port_type(PortType("polyline", doc="a polyline, (K, 3) points", color="#ff9800"))
NET = register_port_type(PortType("net", doc="a quad net, (M, N, 3) points", color="#2196f3"))
TRANSLATIONAL_NET = register_port_type(
    PortType("translational_net", parents=("net",), doc="a translational net n_ij = u_i + v_j (eq. 4)", color="#9c27b0")
)
AFFINE_MINIMAL_NET = register_port_type(
    PortType("affine_minimal_net", parents=("net",), doc="a discrete affine minimal net with its co-normals",
             color="#03a9f4")
)
MESH = register_port_type(PortType("mesh", doc="a triangle mesh of the bilinear surface", color="#cddc39"))
LINES = register_port_type(PortType("lines", doc="line segments (rulings, polylines)", color="#795548"))
FIELD = register_port_type(PortType("field", doc="scalar values on a net, for colour maps", color="#e91e63"))
GLYPHS = register_port_type(PortType("glyphs", doc="arrows (axes, normals)", color="#f44336"))
TABLE = register_port_type(PortType("table", doc="a table of named columns", color="#607d8b"))
POINTS = register_port_type(PortType("points", doc="a point cloud, (K, 3) points", color="#ffc107"))
POLYLINES = register_port_type(PortType("polylines", doc="a list of polylines, each (K, 3) points", color="#ff5722"))


def net_points(value) -> np.ndarray:
    """The (M, N, 3) points of any net value (array, AffineMinimalNet, TranslationalNet)."""
    if isinstance(value, AffineMinimalNet):
        return value.points
    if isinstance(value, TranslationalNet):
        return value.points
    arr = real_array(value)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise TypeError(f"expected a net of shape (M, N, 3), got shape {arr.shape}")
    return arr


def real_array(value) -> np.ndarray:
    """``value`` as a float64 array, or TypeError if it holds anything but real numbers.

    Complex numbers (whose imaginary part a cast would drop with a warning),
    integers too large for a float, text and other objects are refused.

    >>> real_array([[1, 2.5, True]]).tolist()
    [[1.0, 2.5, 1.0]]
    >>> real_array([1j])
    Traceback (most recent call last):
    ...
    TypeError: expected real numbers, got complex128 values
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:  # ragged nesting
        raise TypeError(f"expected an array of numbers ({exc})") from None
    if arr.dtype.kind not in "biuf":
        kind = "big integers or objects" if arr.dtype.kind == "O" else f"{arr.dtype} values"
        raise TypeError(f"expected real numbers, got {kind}")
    return arr.astype(np.float64, copy=False)


def net_conormals(value) -> TranslationalNet | None:
    """The co-normal net carried by a net value, if any."""
    if isinstance(value, AffineMinimalNet):
        return value.conormals
    return None


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3), ``triangles`` (T, 3) int, optional ``normals`` (V, 3).

    ``grid_shape`` is the (rows, cols) of the vertex grid when the mesh is a
    tessellated net (vertices in row-major grid order), else None.
    ``role`` says what the mesh is for: ``"surface"`` (a designed surface) or
    ``"target"`` (reference geometry brought in, drawn semi-transparent).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray | None = None
    grid_shape: tuple[int, int] | None = None
    scalars: dict = field(default_factory=dict)  # name -> (V,) per-vertex values
    role: str = "surface"


@dataclass(frozen=True, eq=False)
class Lines:
    """Line segments ``segments`` (L, 2, 3), with an optional name per family."""

    segments: np.ndarray
    name: str = "lines"


@dataclass(frozen=True, eq=False)
class Field:
    """Scalars on a net for colour maps.

    ``location`` is ``"vertex"`` ((M, N) values), ``"face"`` ((M-1, N-1)),
    ``"edge_u"`` ((M-1, N), edges f_ij f_i+1,j) or ``"edge_v"`` ((M, N-1)).
    ``points`` is the (M, N, 3) net the values live on.
    """

    points: np.ndarray
    values: np.ndarray
    location: str
    name: str
    unit: str = ""


@dataclass(frozen=True, eq=False)
class Glyphs:
    """Arrows: ``origins`` (K, 3) and ``directions`` (K, 3)."""

    origins: np.ndarray
    directions: np.ndarray
    name: str = "glyphs"


@dataclass(frozen=True, eq=False)
class Table:
    """Named columns of equal length (``columns``: name -> 1-D array or list), in order.

    ``units``: column name -> the unit of its values (one of ``graph_engine.node.UNITS``: ``m``, ``m^2``, ``deg``,
    ...); the exports scale such columns to their unit system and name them with it. Columns not named have none.
    """

    columns: dict
    title: str = ""
    units: dict = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0
