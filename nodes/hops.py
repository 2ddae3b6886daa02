"""The node library's values on the Hops wire (``hyparflow serve``), as rhino3dm geometry.

:func:`register_codecs` (called by the library's ``register``) gives each port
type of :mod:`nodes.types` a :class:`graph_engine.hops.Codec`:

=====================  ===========  ==========================================================
port type              Hops type    what goes out
=====================  ===========  ==========================================================
``net`` and subtypes   Surface      each patch an exact degree-(1, 1) NURBS surface (its four
                                    corners the control points), one branch per patch row i
``mesh``               Mesh         one mesh: double-precision vertices, triangles, the exact
                                    normals; coming in, meshes, surfaces and breps joined into
                                    one mesh (role "target"): a mesh as it is, a surface or a
                                    brep's faces (untrimmed) sampled on a grid within the
                                    model's absolute tolerance (rhino3dm cannot mesh a brep)
``lines``              Line         one line per segment (rulings, net edges)
``glyphs``             Line         one line per arrow, from its origin to origin + direction
``polyline``           Curve        a polyline curve; coming in, any curve: a polyline's
                                    vertices, else points sampled to the model's absolute
                                    tolerance
``polylines``          Curve        one polyline curve each; coming in, curves as above
``points``             Point        the points; coming in, points and point clouds joined
``any`` (coming in)    Geometry     meshes, surfaces and breps as one target mesh (below),
                                    points as a point cloud, curves as polylines
``table``              Text         the header ``i,j,...`` then one comma-separated row each
``field``              Number       the values, one branch per row, in the field's unit
=====================  ===========  ==========================================================

Geometry leaves in the model's units (the graph is in metres). rhino3dm is
imported when a value is first encoded or decoded, so the node library loads
without it; a server without it reports the outputs that need it.

Adding a way in for another port type is one function: a ``decode(items, wire,
power)`` passed as ``decode=`` where the type's codec is made below.
"""
from __future__ import annotations

import json

import numpy as np

from graph_engine.hops import Codec, EncodeError, InputError, Item, Wire, register_codec
from nodes import rhino_geometry as rg
from nodes.types import Field, Glyphs, Lines, Mesh, Table, net_points
from nodes.writers.units import labelled

__all__ = ["CODECS", "register_codecs", "sample_curve", "bilinear_surface", "decode_mesh", "decode_points",
           "decode_curves", "decode_geometry"]

_SURFACE_BYTES = 520  # JSON of one encoded degree-(1, 1) surface, with its item wrapper
_RHINO3DM = "rhino3dm is not installed (pip install 'hyparflow[rhino]')"


def _rhino(error=EncodeError):
    try:
        import rhino3dm
    except ImportError:
        raise error(_RHINO3DM) from None
    return rhino3dm


def _finite(a: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(a).all():
        raise EncodeError(f"{what} has non-finite coordinates")
    return a


def _encoded(obj) -> str:
    return json.dumps(obj.Encode(), separators=(",", ":"))


def _xyz(p) -> str:
    return f'{{"X":{p[0]!r},"Y":{p[1]!r},"Z":{p[2]!r}}}'


# -- out -------------------------------------------------------------------------------------------------
def bilinear_surface(rhino3dm, f00, f10, f01, f11):
    """The bilinear patch (1-s)(1-t) f00 + s(1-t) f10 + (1-s)t f01 + st f11 as a rhino3dm NurbsSurface.

    Degree 1 x 1, two control points each way (the corners: point [a, b] is
    f_ab, u along the net's rows i), knots (0, 1), not rational: exact.
    """
    srf = rhino3dm.NurbsSurface.Create(3, False, 2, 2, 2, 2)
    pts, p4 = srf.Points, rhino3dm.Point4d
    pts[0, 0] = p4(f00[0], f00[1], f00[2], 1.0)
    pts[1, 0] = p4(f10[0], f10[1], f10[2], 1.0)
    pts[0, 1] = p4(f01[0], f01[1], f01[2], 1.0)
    pts[1, 1] = p4(f11[0], f11[1], f11[2], 1.0)
    for knots in (srf.KnotsU, srf.KnotsV):
        knots[0] = 0.0
        knots[1] = 1.0
    return srf


def encode_net(value, wire: Wire, power: int):
    """A net's patches as exact surfaces, one branch per patch row (Hops reads them as Brep-backed surfaces)."""
    try:
        f = np.asarray(net_points(value), dtype=np.float64)
    except TypeError as e:
        raise EncodeError(str(e)) from None
    M, N = f.shape[:2]
    if M < 2 or N < 2:
        raise EncodeError(f"a net of {M} x {N} points has no patches")
    count = (M - 1) * (N - 1)
    wire.check_bytes(count * _SURFACE_BYTES, f"{count:,} patch surfaces")
    rows = _finite(wire.to_model(f), "the net").tolist()
    r = _rhino()
    branches = []
    for i in range(M - 1):
        a, b = rows[i], rows[i + 1]
        branches.append([("Rhino.Geometry.NurbsSurface", _encoded(bilinear_surface(r, a[j], b[j], a[j + 1], b[j + 1])))
                         for j in range(N - 1)])
    return branches


def encode_mesh(value, wire: Wire, power: int):
    """A :class:`~nodes.types.Mesh` as one rhino3dm Mesh with double-precision vertices."""
    if not isinstance(value, Mesh):
        raise EncodeError(f"expected a mesh, got {type(value).__name__}")
    V = np.asarray(value.vertices, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(value.triangles)
    if F.ndim != 2 or F.shape[1] not in (3, 4) or (F.size and (F.min() < 0 or F.max() >= len(V))):
        raise EncodeError(f"the mesh's faces of shape {F.shape} do not index its {len(V)} vertices")
    normals = value.normals
    n_bytes = len(V) * (24 + (12 if normals is not None else 0)) * 4 // 3 + len(F) * 16 * 4 // 3 + 4096
    wire.check_bytes(n_bytes, f"the mesh of {len(V):,} vertices")
    V = _finite(wire.to_model(V), "the mesh")
    r = _rhino()
    m = r.Mesh()
    verts = m.Vertices
    verts.UseDoublePrecisionVertices = True
    add = verts.AddPoint3d  # keeps each point as given (Add rounds to float32, and encodes 30x slower)
    for x, y, z in V.tolist():
        add(x, y, z)
    face = m.Faces.AddFace
    for f in F.tolist():
        face(*f)
    if normals is not None:
        N = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        if len(N) == len(V) and np.isfinite(N).all():
            na = m.Normals.Add
            for x, y, z in N.tolist():
                na(x, y, z)
    return [[("Rhino.Geometry.Mesh", _encoded(m))]]


def _lines(a: np.ndarray, b: np.ndarray, wire: Wire, what: str):
    wire.check_bytes(len(a) * 110, f"{len(a):,} lines")
    a = _finite(wire.to_model(a), what).tolist()
    b = _finite(wire.to_model(b), what).tolist()
    return [[("Rhino.Geometry.Line", f'{{"From":{_xyz(p)},"To":{_xyz(q)}}}') for p, q in zip(a, b)]]


def encode_lines(value, wire: Wire, power: int):
    """:class:`~nodes.types.Lines` as Grasshopper lines (``{"From": point, "To": point}``)."""
    if not isinstance(value, Lines):
        raise EncodeError(f"expected lines, got {type(value).__name__}")
    s = np.asarray(value.segments, dtype=np.float64).reshape(-1, 2, 3)
    return _lines(s[:, 0], s[:, 1], wire, "the lines")


def encode_glyphs(value, wire: Wire, power: int):
    """:class:`~nodes.types.Glyphs` (arrows) as lines from each origin to origin + direction."""
    if not isinstance(value, Glyphs):
        raise EncodeError(f"expected arrows, got {type(value).__name__}")
    o = np.asarray(value.origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(value.directions, dtype=np.float64).reshape(-1, 3)
    return _lines(o, o + d, wire, "the arrows")


def encode_polyline(value, wire: Wire, power: int):
    """A (K, 3) polyline as one PolylineCurve."""
    p = np.asarray(value, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise EncodeError(f"expected a (K, 3) polyline, got shape {p.shape}")
    wire.check_bytes(len(p) * 40 + 1024, f"a polyline of {len(p):,} points")
    r = _rhino()
    P = r.Point3d
    curve = r.PolylineCurve([P(x, y, z) for x, y, z in _finite(wire.to_model(p), "the polyline").tolist()])
    return [[("Rhino.Geometry.PolylineCurve", _encoded(curve))]]


def encode_polylines(value, wire: Wire, power: int):
    """A list of (K, 3) polylines as PolylineCurves, one item each."""
    items = []
    for k, p in enumerate(value or []):
        try:
            items.extend(encode_polyline(p, wire, power)[0])
        except EncodeError as e:
            raise EncodeError(f"polyline {k}: {e}") from None
    return [items]


def encode_points(value, wire: Wire, power: int):
    """A (K, 3) point cloud as points."""
    p = np.asarray(value, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise EncodeError(f"expected (K, 3) points, got shape {p.shape}")
    wire.check_bytes(len(p) * 90, f"{len(p):,} points")
    return [[("Rhino.Geometry.Point3d", _xyz(q)) for q in _finite(wire.to_model(p), "the points").tolist()]]


def _cell(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    text = str(v)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text


def encode_table(value, wire: Wire, power: int):
    """A :class:`~nodes.types.Table` as text: its comma-separated header, then one text per row."""
    if not isinstance(value, Table):
        raise EncodeError(f"expected a table, got {type(value).__name__}")
    names, cols = [], []
    for name, col in value.columns.items():
        a = np.asarray(col)
        unit = value.units.get(name, "")  # the columns stay in metres, and say so (area_m2)
        if a.ndim <= 1:
            names.append(labelled(str(name), unit, "meters"))
            cols.append(a.reshape(-1).tolist())
        else:
            flat = a.reshape(len(a), -1)
            names.extend(labelled(f"{name}_{k}", unit, "meters") for k in range(flat.shape[1]))
            cols.extend(flat[:, k].tolist() for k in range(flat.shape[1]))
    n = value.n_rows
    wire.check_bytes(n * len(names) * 22, f"a table of {n:,} rows")
    lines = [",".join(names)] + [",".join(_cell(c[k]) for c in cols) for k in range(n)]
    return [[("System.String", json.dumps(t, ensure_ascii=False)) for t in lines]]


def encode_field(value, wire: Wire, power: int):
    """A :class:`~nodes.types.Field`'s values as numbers, one branch per row (in the field's unit)."""
    from graph_engine.node import UNITS

    if not isinstance(value, Field):
        raise EncodeError(f"expected a field, got {type(value).__name__}")
    v = np.asarray(value.values, dtype=np.float64)
    v = v.reshape(len(v), -1) if v.ndim >= 2 else v.reshape(1, -1)
    wire.check_bytes(v.size * 45, f"a field of {v.size:,} values")
    v = _finite(wire.to_model(v, UNITS.get(value.unit, 0)), "the field").tolist()
    return [[("System.Double", repr(x)) for x in row] for row in v]


# -- in ------------------------------------------------------------------------------------------------------
def _polyline_points(curve):
    pl = curve.TryGetPolyline()
    if pl is None:
        return None
    return [(p.X, p.Y, p.Z) for p in (pl[k] for k in range(pl.Count))]


def sample_curve(curve, tolerance: float, max_points: int) -> np.ndarray:
    """Points along a rhino3dm curve, no chord farther than ``tolerance`` from it: (K, 3).

    A polyline gives its vertices. Any other curve is taken as NURBS: each
    knot span (so every kink) is split into 2 x degree pieces, and a piece
    is halved while the curve at 1/4, 1/2 or 3/4 of it lies farther than
    ``tolerance`` from its chord. More than ``max_points`` points is an
    InputError.
    """
    exact = _polyline_points(curve)
    if exact is not None:
        return np.asarray(exact, dtype=np.float64)
    nc = curve.ToNurbsCurve()
    if nc is None:
        raise InputError("the curve has no NURBS form to sample")
    dom = nc.Domain
    t0, t1 = float(dom.T0), float(dom.T1)
    knots = sorted({float(k) for k in nc.Knots if t0 < float(k) < t1})
    breaks = [t0, *knots, t1]
    pieces = max(2, 2 * int(nc.Degree))
    point = nc.PointAt

    def at(t):
        p = point(t)
        return np.array((p.X, p.Y, p.Z))

    def far(pa, pb, ta, tb) -> bool:
        d = pb - pa
        dd = float(d @ d)
        for s in (0.25, 0.5, 0.75):
            q = at(ta + s * (tb - ta)) - pa
            w = min(max(float(q @ d) / dd, 0.0), 1.0) if dd > 0 else 0.0
            if np.linalg.norm(q - w * d) > tolerance:
                return True
        return False

    out = [at(t0)]
    for a, b in zip(breaks[:-1], breaks[1:]):
        ts = np.linspace(a, b, pieces + 1).tolist()
        stack = [(ts[k], ts[k + 1]) for k in reversed(range(pieces))]  # the first piece on top
        while stack:
            ta, tb = stack.pop()
            pa, pb = out[-1], at(tb)
            if tb - ta > 1e-12 * max(1.0, abs(t1 - t0)) and far(pa, pb, ta, tb):
                mid = 0.5 * (ta + tb)
                stack.append((mid, tb))
                stack.append((ta, mid))
                continue
            out.append(pb)
            if len(out) > max_points:
                raise InputError(f"sampling the curve to the tolerance {tolerance:g} takes more than "
                                 f"{max_points:,} points (the server's --max-points)")
    return np.asarray(out)


def _decoded(it: Item, k: int, want: str):
    """The rhino3dm object an item carries (``Encode()`` data); InputError naming item ``k`` otherwise."""
    if not (it.type.startswith("Rhino.Geometry.") and isinstance(it.data, dict)):
        raise InputError(f"item {k}: expected {want}, got a {it.type or 'value without a type'}")
    rhino3dm = _rhino(InputError)
    try:
        obj = rhino3dm.CommonObject.Decode(it.data)
    except Exception as e:  # rhino3dm raises KeyError, RuntimeError, IndexError ... on bad archives
        raise InputError(f"item {k}: the {it.type} cannot be read ({type(e).__name__})") from None
    if obj is None:
        raise InputError(f"item {k}: expected {want}, the {it.type} holds nothing readable")
    return obj


def _line_points(it: Item) -> np.ndarray:
    try:
        return np.array([[float(it.data[e][c]) for c in "XYZ"] for e in ("From", "To")])
    except (KeyError, TypeError, ValueError):
        raise InputError("a line needs \"From\" and \"To\" points {\"X\", \"Y\", \"Z\"}") from None


def _curve_points(it: Item, k: int, wire: Wire) -> np.ndarray:
    """One curve item's points in model units (a line's ends, a polyline's vertices, else sampled)."""
    if it.type == "Rhino.Geometry.Line" and isinstance(it.data, dict):
        pts = _line_points(it)
    else:
        obj = _decoded(it, k, "a curve")
        if not isinstance(obj, _rhino(InputError).Curve):
            raise InputError(f"item {k}: expected a curve, the {it.type} holds {type(obj).__name__}")
        pts = sample_curve(obj, wire.tolerance, wire.max_points)
    if not np.isfinite(pts).all():
        raise InputError(f"item {k}: the curve has non-finite points")
    wire.check_points(len(pts), "the curve")
    return pts


def decode_curve(items: list[Item], wire: Wire, power: int):
    """One curve coming in: its points (metres) for a polyline param, sampled to the model's tolerance."""
    pts = _curve_points(items[0], 0, wire)
    return wire.from_model(pts).tolist()


def decode_curves(items: list[Item], wire: Wire, power: int) -> list[np.ndarray]:
    """Curves coming in: one (K, 3) polyline (metres) each, sampled to the model's tolerance."""
    out, total = [], 0
    for k, it in enumerate(items):
        pts = _curve_points(it, k, wire)
        total += len(pts)
        wire.check_points(total, "the curves")
        out.append(wire.from_model(pts))
    return out


_POINT_TYPES = frozenset(("Rhino.Geometry.Point3d", "Rhino.Geometry.Point3f"))


def _item_points(it: Item, k: int) -> np.ndarray | None:
    """A point item's points (model units): (1, 3) for a point, (K, 3) for a point cloud; None for other
    items."""
    if it.type in _POINT_TYPES:
        d = it.data
        if not isinstance(d, dict) or not all(isinstance(d.get(c), (int, float)) for c in "XYZ"):
            raise InputError(f"item {k}: expected a point {{\"X\": x, \"Y\": y, \"Z\": z}} of numbers")
        return np.array([[float(d["X"]), float(d["Y"]), float(d["Z"])]])
    if it.type == "Rhino.Geometry.Point":
        p = _decoded(it, k, "a point").Location
        return np.array([[p.X, p.Y, p.Z]])
    if it.type == "Rhino.Geometry.PointCloud":
        return np.array([(p.X, p.Y, p.Z) for p in _decoded(it, k, "a point cloud").GetPoints()],
                        dtype=np.float64).reshape(-1, 3)
    return None


def decode_points(items: list[Item], wire: Wire, power: int) -> np.ndarray:
    """Points and point clouds coming in as one (K, 3) point cloud (metres)."""
    wire.check_points(len(items), "the points")
    parts = []
    for k, it in enumerate(items):
        pts = _item_points(it, k)
        if pts is None:
            raise InputError(f"item {k}: expected a point or a point cloud, got a {it.type or 'value without a type'}")
        parts.append(pts)
    pts = np.concatenate(parts) if parts else np.zeros((0, 3))
    wire.check_points(len(pts), "the points")
    if not np.isfinite(pts).all():
        raise InputError("the points have non-finite coordinates")
    return wire.from_model(pts)


def _item_mesh(it: Item, k: int, wire: Wire, budget: int):
    """A mesh, surface, brep or extrusion item as (vertices, triangles) in model units; None for other items.

    Surfaces (a brep's faces untrimmed) are sampled on a grid within the model's absolute tolerance
    (:func:`nodes.rhino_geometry.sample_surface_within`)."""
    kind = it.type.rpartition(".")[2]
    if kind != "Mesh" and kind not in rg.SURFACE_KINDS and kind not in rg.BREP_KINDS:
        return None
    obj = _decoded(it, k, "a mesh, a surface or a brep")
    name = type(obj).__name__
    if name == "Mesh":
        V, T = rg.mesh_arrays(obj)
        wire.check_points(len(V), "the meshes")
        return V, T
    surfaces = rg.surfaces_of(obj)
    if surfaces is None:
        raise InputError(f"item {k}: expected a mesh, a surface or a brep, the {it.type} holds {name}")
    parts: list[tuple[np.ndarray, np.ndarray]] = []  # vertices, triangles
    for srf in surfaces:
        try:
            parts.append(rg.sample_surface_within(srf, wire.tolerance, budget - sum(len(V) for V, _ in parts)))
        except ValueError as e:
            raise InputError(f"item {k} ({name}): {e} (the server's --max-points; a coarser model tolerance "
                             "samples fewer)") from None
    return rg.join_meshes(parts)


def decode_mesh(items: list[Item], wire: Wire, power: int) -> Mesh:
    """Meshes, surfaces and breps coming in, joined into one target mesh (metres, ``role="target"``).

    A mesh keeps its vertices (in double precision when it has them; quads are
    split); a surface or a brep, which rhino3dm cannot mesh, is evaluated on a
    grid of each face's surface (untrimmed) that lies within the model's
    absolute tolerance of it.
    """
    parts = []
    total = 0
    for k, it in enumerate(items):
        part = _item_mesh(it, k, wire, wire.max_points - total)
        if part is None:
            raise InputError(f"item {k}: expected a mesh, a surface or a brep, got a "
                             f"{it.type or 'value without a type'}")
        total += len(part[0])
        wire.check_points(total, "the meshes")
        parts.append(part)
    return _target_mesh(parts, wire)


def _target_mesh(parts, wire: Wire) -> Mesh:
    V, T = rg.join_meshes(parts)
    if len(T) == 0:
        raise InputError("the meshes have no faces")
    if not np.isfinite(V).all():
        raise InputError("the mesh has non-finite vertices")
    return Mesh(np.ascontiguousarray(wire.from_model(V), dtype=np.float64), np.ascontiguousarray(T, dtype=np.int64),
                role="target")


def decode_geometry(items: list[Item], wire: Wire, power: int):
    """Any geometry coming in, as the library's value of its kind: meshes, surfaces and breps joined into one
    target :class:`~nodes.types.Mesh`; points and point clouds as one (K, 3) point cloud; curves as a list of
    (K, 3) polylines. Items of two kinds at once are refused."""
    if not items:
        raise InputError("no geometry")
    kinds = []
    for k, it in enumerate(items):
        if it.type in _POINT_TYPES or it.type in ("Rhino.Geometry.Point", "Rhino.Geometry.PointCloud"):
            kinds.append("points")
        elif it.type.rpartition(".")[2] in ("Mesh", *rg.SURFACE_KINDS, *rg.BREP_KINDS):
            kinds.append("meshes, surfaces or breps")
        elif it.type == "Rhino.Geometry.Line" or it.type.endswith("Curve"):
            kinds.append("curves")
        else:
            raise InputError(f"item {k}: expected a mesh, a surface, a brep, points or curves, got a "
                             f"{it.type or 'value without a type'}")
    if len(set(kinds)) > 1:
        first = kinds[0]
        k = next(i for i, kind in enumerate(kinds) if kind != first)
        raise InputError(f"items of two kinds: item 0 is one of {first}, item {k} one of {kinds[k]}; "
                         "send one kind")
    if kinds[0] == "points":
        return decode_points(items, wire, power)
    if kinds[0] == "curves":
        return decode_curves(items, wire, power)
    return decode_mesh(items, wire, power)


CODECS = {
    "net": Codec("Surface", encode_net, cache=True),
    "mesh": Codec("Mesh", encode_mesh, decode_mesh, cache=True, many=True),
    "lines": Codec("Line", encode_lines, cache=True),
    "glyphs": Codec("Line", encode_glyphs, cache=True),
    "polyline": Codec("Curve", encode_polyline, decode_curve, cache=True),
    "polylines": Codec("Curve", encode_polylines, decode_curves, cache=True, many=True),
    "points": Codec("Point", encode_points, decode_points, cache=True, many=True),
    "table": Codec("Text", encode_table, cache=True),
    "field": Codec("Number", encode_field, cache=True),
    "any": Codec("Geometry", decode=decode_geometry, many=True),
}
"""The codec of each port type of the library (subtypes of ``net`` use the net's)."""


def register_codecs() -> None:
    """Register :data:`CODECS` with the Hops server (idempotent)."""
    for name, codec in CODECS.items():
        register_codec(name, codec)


register_codecs()  # like the port types of nodes.types: known as soon as the library is imported
