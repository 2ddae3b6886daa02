"""Export nodes: the files an architect takes away (meshes, Rhino models, arrays, schedules, pictures).

Every export has a param ``path``, relative to the output directory (resolved
by :meth:`NodeContext.output_path`, which refuses absolute and escaping paths),
chooses its format by the extension, writes atomically (a temporary file in the
target's folder, flushed to the disk, then renamed: a reader never sees a
half-written file, a failed write or a crash leaves the old file as it was, and
a replaced file keeps its mode) and outputs ``path``, the file written.

=================  =====================  ===========================================
type id            formats                inputs
=================  =====================  ===========================================
``export.mesh``    .obj .ply .stl .vtp    ``mesh`` (the tessellated surface) or ``net``
``export.rhino``   .3dm                   ``net``, optional ``lines`` and ``target``
``export.array``   .npz                   ``net``
``export.table``   .csv .json             ``table``
``export.image``   .png                   ``mesh``, ``net``, ``lines``, ``field``
=================  =====================  ===========================================
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from graph_engine.atomic import atomic_write as _atomic_write
from graph_engine.node import UNITS, In, Node, NodeError, Out, Param, ParamError
from graph_engine.types import STRING
from nodes.types import FIELD, LINES, MESH, NET, TABLE, Field, Lines, Mesh, Table, net_conormals
from nodes.writers import WRITERS, suffixes
from nodes.writers.mesh import write_obj
from nodes.writers.rhino import (
    RHINO_MODES,
    RHINO_UNITS,
    RULINGS_AS,
    Model3dm,
    release_memory,
    rhino_objects,
    set_3dm_properties,
)
from nodes.writers.table import _nested
from nodes.writers.units import UNIT_SYSTEMS

__all__ = [
    "ExportMesh",
    "ExportRhino",
    "ExportArray",
    "ExportTable",
    "ExportImage",
    "atomic_write",
    "check_suffix",
    "export_target",
    "net_vertex_normals",
    "write_obj",
    "set_3dm_properties",
    "table_records",
    "RHINO_UNITS",
    "RULINGS_AS",
    "RHINO_OBJECT_POINTS",
    "NORMALS",
    "STL_TOLERANCE",
    "net_upness",
    "mesh_upness",
]

#: Cost of one object of a Rhino model in net points (a point is 24 bytes): the budget ``--max-points`` counts a
#: model's objects (panels, polylines, rulings, curves) at this rate. The model is written in parts of
#: ``nodes.writers.rhino.BATCH_OBJECTS`` objects at most (about 2.5 KB each in rhino3dm while their part is built,
#: about 350 bytes each in the file, a patch with its user text about 1.4 KB), so memory stays that of a few parts
#: (two per worker process); the budget bounds the time and the file.
RHINO_OBJECT_POINTS = 40


def write_file(target: Path, suffix: str, *args, what: str = "param 'path'", **kwargs) -> Path:
    """Write ``target`` atomically with the writer of ``suffix`` (text files as UTF-8 with newlines)."""
    writer = WRITERS[suffix]

    def write(tmp):
        if writer.text is None:  # the writer opens the file itself (rhino3dm writes to a path)
            writer.write(tmp, *args, **kwargs)
        elif writer.text:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                writer.write(fh, *args, **kwargs)
        else:
            with open(tmp, "wb") as fh:
                writer.write(fh, *args, **kwargs)

    return atomic_write(target, write, what=what)


# --------------------------------------------------------------------------- shared helpers


def check_suffix(path: str, suffixes: tuple[str, ...], type_id: str) -> str:
    """The lower-case extension of ``path``, or a ParamError naming ``path`` and listing ``suffixes``.

    >>> check_suffix("roof.OBJ", (".obj", ".ply"), "export.mesh")
    '.obj'
    >>> check_suffix("roof.dxf", (".obj", ".ply"), "export.mesh")
    Traceback (most recent call last):
    ...
    graph_engine.node.ParamError: param 'path': export.mesh writes .obj, .ply; 'roof.dxf' has extension '.dxf'
    """
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        shown = f"extension {suffix!r}" if suffix else "no extension"
        raise ParamError(f"param 'path': {type_id} writes {', '.join(suffixes)}; {path!r} has {shown}")
    return suffix


def export_target(ctx, path: str, suffixes: tuple[str, ...], type_id: str) -> Path:
    """The file ``path`` resolved under the output directory, after checking its extension.

    Raises ParamError naming ``path`` for an unsupported extension (listing the
    supported ones) and, through ``ctx.output_path``, for absolute or escaping paths.
    """
    check_suffix(path, suffixes, type_id)
    return ctx.output_path(path)


def atomic_write(target: Path, write, *, what: str = "param 'path'") -> Path:
    """Write ``target`` through ``write(tmp_path)`` atomically (:func:`graph_engine.atomic.atomic_write`).

    A temporary file beside the target (keeping its suffix, carrying this
    process's id), flushed to the disk and renamed over the target with the
    mode of the file it replaces; the old ``target`` stays intact unless the
    rename succeeds. An OSError becomes a NodeError naming ``what`` and the file.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = atomic_write(d / "a.txt", lambda p: p.write_text("hello"))
    >>> (d / "a.txt").read_text(), sorted(q.name for q in d.iterdir())
    ('hello', ['a.txt'])
    """
    return _atomic_write(target, write, what=what)


def _check_array(what: str, a, *, shape_tail: tuple, dtype=np.float64, finite: bool = True) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=dtype)
    except (TypeError, ValueError):
        raise NodeError(f"{what}: expected an array of numbers, got {type(a).__name__}") from None
    if arr.ndim != 1 + len(shape_tail) or tuple(arr.shape[1:]) != shape_tail:
        want = "(n, " + ", ".join(map(str, shape_tail)) + ")"
        raise NodeError(f"{what}: expected shape {want}, got {arr.shape}")
    if finite and arr.dtype.kind == "f" and not np.isfinite(arr).all():
        idx = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise NodeError(f"{what}: non-finite value at index {idx}")
    return arr


def _mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Validated (vertices, triangles, normals or None) of a Mesh arriving at input 'mesh'."""
    if not isinstance(mesh, Mesh):
        raise NodeError(f"input 'mesh': expected a Mesh, got {type(mesh).__name__}")
    v = _check_array("input 'mesh': vertices", mesh.vertices, shape_tail=(3,))
    t = np.asarray(mesh.triangles)
    if t.ndim != 2 or t.shape[1] != 3 or (t.size and t.dtype.kind not in "iu"):
        raise NodeError(f"input 'mesh': triangles must be an (n, 3) integer array, got shape {t.shape} {t.dtype}")
    if t.dtype not in (np.int32, np.int64):
        t = t.astype(np.int64)  # int32 and int64 as they are: no copy of the shared, read-only index
    if t.size and (t.min() < 0 or t.max() >= len(v)):
        k = int(np.argwhere((t < 0) | (t >= len(v)))[0][0])
        raise NodeError(f"input 'mesh': triangle {k} has vertex indices {t[k].tolist()} outside 0..{len(v) - 1}")
    n = None
    if mesh.normals is not None:
        n = _check_array("input 'mesh': normals", mesh.normals, shape_tail=(3,))
        if len(n) != len(v):
            raise NodeError(f"input 'mesh': {len(n)} normals for {len(v)} vertices")
    return v, t, n


def _net_arrays(value, port: str = "net") -> np.ndarray:
    """The (M, N, 3) points of a net at ``port``: at least 2 x 2, finite, within MAX_COORDINATE."""
    from nodes.base import input_net

    return input_net(port, value)


def _segments(lines) -> np.ndarray:
    """The validated (L, 2, 3) segments of a Lines value arriving at input 'lines'."""
    if not isinstance(lines, Lines):
        raise NodeError(f"input 'lines': expected Lines, got {type(lines).__name__}")
    seg = np.asarray(lines.segments, dtype=np.float64)
    if seg.size == 0:
        return seg.reshape(0, 2, 3)
    if seg.ndim != 3 or seg.shape[1:] != (2, 3):
        raise NodeError(f"input 'lines': segments must have shape (L, 2, 3), got {seg.shape}")
    if not np.isfinite(seg).all():
        raise NodeError(f"input 'lines': non-finite segment {int(np.argwhere(~np.isfinite(seg))[0][0])}")
    return seg


def net_vertex_normals(f: np.ndarray) -> np.ndarray | None:
    """Unit normals at the vertices of an (M, N, 3) net, or None if one is degenerate.

    n_ij ~ d_i f x d_j f with central differences (one-sided at the border).
    Both differences lie in the vertex star, so for an A-net (planar stars,
    paper thm 2) this is exactly the normal of the tangent plane the bilinear
    patches share at f_ij; it agrees in orientation with the quads
    (f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1).

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    >>> net_vertex_normals(np.stack([i, j, 0 * i], axis=-1))[1, 1].tolist()
    [0.0, 0.0, 1.0]
    """
    f = np.asarray(f, dtype=np.float64)
    di = np.gradient(f, axis=0)
    dj = np.gradient(f, axis=1)
    n = np.cross(di, dj)
    norm = np.linalg.norm(n, axis=-1)
    scale = np.linalg.norm(di, axis=-1) * np.linalg.norm(dj, axis=-1)
    if not np.all(norm > 1e-12 * scale) or not np.all(scale > 0):
        return None
    return n / norm[..., None]


def _quads(shape: tuple[int, int]) -> np.ndarray:
    M, N = shape
    idx = np.arange(M * N).reshape(M, N)
    return np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)


def _need_one(ctx, mesh, net, type_id: str) -> None:
    if mesh is None and net is None:
        raise NodeError(f"{type_id} needs input 'mesh' (the tessellated surface) or input 'net' (the quads); "
                        "neither is connected")
    if mesh is not None and net is not None:
        raise NodeError(f"{type_id} takes input 'mesh' or input 'net', not both; disconnect one")


NORMALS = ("up", "down", "as built")
"""The ``normals`` param of the surface exports: which way the patches and mesh faces face.

``up``: the surface is turned over if its normals point down on average (the z component of its vector area,
the integral of the unit normal over the surface, is negative), so a roof's faces look at the sky; ``down``: the
reverse; ``as built``: the orientation of the net's quads f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1 (or the mesh's
triangles) as they are.  A surface whose vector area is horizontal (a vertical wall) stays as built."""


def net_upness(f: np.ndarray) -> float:
    """Twice the z component of the vector area of a net's bilinear patches (> 0: they face up on average).

    The vector area of patch P_ij is (f_i+1,j+1 - f_ij) x (f_i,j+1 - f_i+1,j) / 2, exactly (its boundary's
    1/2 closed integral of x dx).

    >>> i, j = np.meshgrid(np.arange(3.0), np.arange(2.0), indexing="ij")
    >>> net_upness(np.stack([i, j, i * j], axis=-1)), net_upness(np.stack([j, i, i * j], axis=-1))
    (4.0, -4.0)
    """
    total = 0.0
    for i0 in range(0, f.shape[0] - 1, 1024):
        rows = f[i0 : i0 + 1025]
        d1 = rows[1:, 1:] - rows[:-1, :-1]
        d2 = rows[:-1, 1:] - rows[1:, :-1]
        total += float((d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]).sum())
    return total


def mesh_upness(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Twice the z component of the vector area of a triangle mesh (> 0: it faces up on average)."""
    total = 0.0
    x, y = vertices[:, 0], vertices[:, 1]
    for a in range(0, len(triangles), 1 << 16):  # 64k triangles: every temporary stays in the cache
        p, q, r = triangles[a : a + (1 << 16)].T.astype(np.intp)  # contiguous native indices: a strided int32
        px, py = x[p], y[p]  # column is gathered several times slower
        total += float(np.dot(x[q] - px, y[r] - py) - np.dot(y[q] - py, x[r] - px))
    return total


def _turn_over(normals: str, upness: float) -> bool:
    """Whether the ``normals`` param asks to turn a surface of this upness over."""
    return (normals == "up" and upness < 0.0) or (normals == "down" and upness > 0.0)


#: Largest rounding of an STL's float32 coordinates, relative to the model's size, passed without a warning.
STL_TOLERANCE = 1e-6


def _float32_loss(vertices: np.ndarray) -> tuple[float, float]:
    """(largest |float32(x) - x| over the coordinates, the diagonal of the bounding box)."""
    if not len(vertices):
        return 0.0, 0.0
    loss = 0.0
    for a in range(0, len(vertices), 1 << 20):
        v = vertices[a : a + (1 << 20)]
        loss = max(loss, float(np.abs(v.astype(np.float32).astype(np.float64) - v).max()))
    return loss, float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))


# --------------------------------------------------------------------------- export.mesh


class ExportMesh(Node):
    """Write a surface mesh: .obj, .ply, .stl or .vtp (by the extension of ``path``).

    Give input ``mesh`` (the tessellated bilinear surface of ``surface.bilinear``)
    or input ``net`` (the quad net itself, one quad per patch), not both.
    OBJ is written exactly (shortest round-trip floats) with vertex normals
    (``vn``) and faces ``v//vn``; VTP keeps float64 points, the normals and
    the per-vertex scalars of the mesh; binary PLY keeps points and normals in float64; STL
    holds triangles only (quads are split along the diagonal f_ij f_i+1,j+1),
    in float32, as the format prescribes: the node warns when that rounds a
    coordinate by more than :data:`STL_TOLERANCE` of the model's size (a
    model far from the origin; use .obj, .ply or .vtp, or move it).  A net's
    vertex normals are the normals of its vertex stars (exact for an A-net,
    see :func:`net_vertex_normals`).  ``normals`` (:data:`NORMALS`): ``up``
    turns the surface over (faces reversed, normals negated) if it faces
    down on average, ``down`` the reverse, ``as built`` leaves it.
    """

    type_id = "export.mesh"
    title = "Export Mesh"
    inputs = (
        In("mesh", MESH, optional=True, doc="the tessellated surface (surface.bilinear)"),
        In("net", NET, optional=True, doc="a quad net, written as its quads"),
    )
    params = (
        Param("path", "path", "surface.obj", doc="file under the output directory: .obj .ply .stl .vtp"),
        Param("normals", "choice", "up", choices=NORMALS,
              doc="face up (+z) on average, down, or as built (the order of the net's quads)"),
    )
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = suffixes("mesh")

    def compute(self, ctx, *, mesh=None, net=None, path, normals="up"):
        _need_one(ctx, mesh, net, self.type_id)
        suffix = check_suffix(path, self.SUFFIXES, self.type_id)
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        scalars = {}
        facing = normals
        if mesh is not None:
            vertices, faces, normals = _mesh_arrays(mesh)
            scalars = dict(mesh.scalars or {})
            what = f"{len(vertices)} vertices, {len(faces)} triangles"
            flip = _turn_over(facing, mesh_upness(vertices, faces))
        else:
            f = _net_arrays(net)
            vertices = f.reshape(-1, 3)
            faces = _quads(f.shape[:2])
            normals = net_vertex_normals(f)
            if normals is None:
                ctx.warn("input 'net': a vertex star is degenerate, so no vertex normals were written")
            else:
                normals = normals.reshape(-1, 3)
            what = f"{f.shape[0]} x {f.shape[1]} net, {len(faces)} quads"
            flip = _turn_over(facing, net_upness(f))
        ctx.check_size(len(vertices), "input 'mesh': the exported mesh")
        if suffix == ".stl":
            loss, size = _float32_loss(vertices)
            if loss > STL_TOLERANCE * size:
                ctx.warn(f"param 'path': STL keeps float32 coordinates, which move points by up to {loss:.3g} "
                         f"({loss / size:.2g} of the model's size {size:.6g}); write .obj, .ply or .vtp for exact "
                         "coordinates")
        title = str(ctx.meta.get("title", "") or "")
        comment = "hyparflow export.mesh" + (f": {title}" if title else "") + f"\n{what}"
        extra = {"scalars": scalars} if suffix == ".vtp" else {}
        # turned over by the writer a chunk at a time (the same faces the other way round, each still starting at its
        # first vertex; the normals negated), not by copying the faces and normals
        write_file(target, suffix, vertices, faces, normals, comment=comment, reverse=flip, check=ctx.check_cancelled,
                   **extra)
        return {"path": str(target)}


# --------------------------------------------------------------------------- export.rhino

def _rulings(f: np.ndarray, count: int, ctx) -> np.ndarray:
    from nodes.base import kernel_errors
    from nodes.geometry.surface import rulings

    with kernel_errors("input 'net': "):
        return np.asarray(rulings(f, count, check=ctx.check_cancelled), dtype=np.float64).reshape(-1, 2, 3)


class ExportRhino(Node):
    """Write a Rhino model (.3dm, readable by Rhino 7 and 8) of a net of bilinear patches, ready for fabrication.

    Everything is on sublayers of one parent layer named after the graph's
    title: ``patches``: each patch P_ij an exact degree-(1, 1) NURBS surface
    whose four control points are the quad's corners, named ``P i-j`` (the
    ``id`` of the panel schedule of ``analyze.panels``), in the group ``P i``
    of its patch row, and carrying the panel schedule as user text (``id``,
    ``i``, ``j``, ``area``, ``twist``, ``warp``, ``ruling_angle``, ``axis``,
    ``units``; see :data:`nodes.writers.rhino.PATCH_KEYS`); ``net``: the net
    polylines (``row i``: f_i0 .. f_i,N-1; ``column j``); ``rulings``:
    ``rulings`` straight lines of each family per patch (``surface.rulings``),
    by default joined across their strips: within a conoidal strip the
    ruling of one parameter ends on the edge a patch shares with the next
    exactly where the next one's begins, so each is one polyline
    (``ruling e2 row i k`` through the patches of row i, ``ruling e1 column
    j k``) whose segments are exactly the patches' rulings, (M-1) r + (N-1) r
    objects instead of 2 r (M-1)(N-1) (a 257 x 257 net at r = 2: 1,024
    polylines instead of 262,144 lines, a model written several times
    faster and lighter to work with in Rhino); ``rulings_as="lines"`` writes
    one line per patch and ruling instead (``ruling e2 i,j k``);
    ``curves``: the segments of the optional input ``lines``; ``target``: the
    optional input mesh ``target`` (the reference surface a design was fitted
    to), as given.  The model's unit system is ``units``: coordinates are
    taken as metres and scaled to it (1 m = 1000 mm), areas by its square.
    ``normals`` (:data:`NORMALS`): ``up`` (the default) turns the patches
    over if they face down on average, so a roof's faces look at the sky
    (a turned patch has its control points transposed, u along the net's j: the
    same surface, exactly, its corner f_ij still at the parameter origin).
    The graph's title and description are the model's notes, and are also
    kept as document user text (``title``, ``description``).
    ``panels="mesh"`` writes the panels as one joined mesh ``panels`` instead
    (one object instead of one per patch, for very large nets, without the
    per-patch user text; rhino3dm cannot join surfaces, so there is no
    polysurface option).  The model is written in parts, built in worker
    processes (one per CPU) from 8,192 objects on, so its memory stays that of
    a few parts whatever its size.  The model's objects count against
    ``--max-points`` (:data:`RHINO_OBJECT_POINTS` each, a polyline's or a
    target mesh's vertices one point each): a model that would not fit is
    refused before it is built, naming the param.
    """

    type_id = "export.rhino"
    title = "Export Rhino"
    inputs = (
        In("net", NET, doc="the net of bilinear patches"),
        In("lines", LINES, optional=True, doc="extra curves (layer 'curves')"),
        In("target", MESH, optional=True, doc="a reference mesh, e.g. the target a net was fitted to (layer 'target')"),
    )
    params = (
        Param("path", "path", "surface.3dm", doc="file under the output directory: .3dm"),
        Param("units", "choice", "meters", choices=tuple(RHINO_UNITS), doc="the model's unit system"),
        Param("rulings", "int", 2, min=0, max=32, doc="rulings of each family per patch"),
        Param("rulings_as", "choice", "polylines", choices=RULINGS_AS,
              doc="the rulings of one parameter joined across their strip into one polyline (their segments are "
                  "exactly the patches' rulings), or one line per patch"),
        Param("panels", "choice", "patches", choices=RHINO_MODES,
              doc="one NURBS surface per patch, or one joined mesh of the quads (for very large nets); "
                  "rhino3dm cannot join surfaces into a polysurface (no Brep join), so that is not offered"),
        Param("normals", "choice", "up", choices=NORMALS,
              doc="the patches face up (+z) on average, down, or as built (the order of the net's quads)"),
    )
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = suffixes("rhino")
    VERSION = 7  # 3dm archive version: Rhino 7 and 8 read it

    def compute(self, ctx, *, net, lines=None, target=None, path, units, rulings, panels="patches", normals="up",
                rulings_as="polylines"):
        from nodes.base import kernel_errors
        from nodes.geometry.analysis import panel_table

        out = export_target(ctx, path, self.SUFFIXES, self.type_id)
        f = _net_arrays(net)
        extra = None if lines is None else _segments(lines)
        mesh = None
        if target is not None:
            v, t, _ = _mesh_arrays(target)
            mesh = (v, t)
        M, N = f.shape[:2]
        objects = rhino_objects(M, N, rulings, 0 if extra is None else len(extra), panels, mesh is not None,
                                rulings_as)
        ruled = rhino_objects(M, N, rulings, rulings_as=rulings_as) - rhino_objects(M, N, 0)
        param = "rulings" if ruled > (M - 1) * (N - 1) else "panels"
        polyline_points = 2 * M * N + (rulings * (2 * M * N - M - N) if rulings_as == "polylines" else 0)
        ctx.check_size(objects * RHINO_OBJECT_POINTS + polyline_points + (0 if mesh is None else len(mesh[0])),
                       f"param {param!r}: the Rhino model of {objects:,} objects ({M} x {N} net, "
                       f"rulings={rulings}, rulings_as={rulings_as!r}, panels={panels!r}; {RHINO_OBJECT_POINTS} "
                       f"points each, and the polylines' {polyline_points:,} vertices"
                       + ("" if mesh is None else f", and the target's {len(mesh[0]):,} vertices") + ")")
        schedule = None
        if panels == "patches":
            with kernel_errors("input 'net': "):
                schedule = panel_table(f, check=ctx.check_cancelled)
        segs = _rulings(f, rulings, ctx) if rulings else None
        meta = ctx.meta
        content = Model3dm(f, units=units, title=str(meta.get("title", "") or ""),
                           description=str(meta.get("description", "") or ""), mode=panels,
                           flip=_turn_over(normals, net_upness(f)), rulings=segs, ruling_count=rulings,
                           rulings_as=rulings_as, lines=extra,
                           lines_name=lines.name if lines is not None else "lines", target=mesh, schedule=schedule)
        write_file(out, ".3dm", content, file_name=str(out), version=self.VERSION, check=ctx.check_cancelled)
        return {"path": str(out)}


# --------------------------------------------------------------------------- export.array


class ExportArray(Node):
    """Write a net as NumPy arrays (.npz).

    Keys: ``points`` (M, N, 3) float64, the net f; when the net carries its
    co-normals (an affine minimal net from ``transform.lelievre``) also
    ``conormals`` (M, N, 3), the co-normal net n_ij = u_i + v_j (eq. 4), and
    its generating polylines ``u`` (M, 3) and ``v`` (N, 3).  Load with
    ``np.load(path)`` (no pickles inside).
    """

    type_id = "export.array"
    title = "Export Array"
    inputs = (In("net", NET, doc="the net"),)
    params = (Param("path", "path", "net.npz", doc="file under the output directory: .npz"),)
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = suffixes("array")

    def compute(self, ctx, *, net, path):
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        f = _net_arrays(net)
        arrays = {"points": np.ascontiguousarray(f, dtype=np.float64)}
        n = net_conormals(net)
        if n is not None:
            arrays["conormals"] = np.ascontiguousarray(n.points, dtype=np.float64)
            arrays["u"] = np.ascontiguousarray(n.u, dtype=np.float64)
            arrays["v"] = np.ascontiguousarray(n.v, dtype=np.float64)
            if arrays["conormals"].shape != f.shape:
                raise NodeError(f"input 'net': co-normals of shape {arrays['conormals'].shape} "
                                f"for a net of shape {f.shape}")

        write_file(target, ".npz", arrays, check=ctx.check_cancelled)
        return {"path": str(target)}


# --------------------------------------------------------------------------- export.table

def _table_columns(table) -> list[tuple[str, np.ndarray | list]]:
    if not isinstance(table, Table):
        raise NodeError(f"input 'table': expected a Table, got {type(table).__name__}")
    cols = []
    n_rows = None
    for name, values in table.columns.items():
        arr = np.asarray(values)
        if arr.ndim == 0:
            raise NodeError(f"input 'table': column {name!r} is a scalar, not a column")
        if arr.dtype == object:
            raise NodeError(f"input 'table': column {name!r} holds mixed objects; expected numbers or text")
        if n_rows is None:
            n_rows = len(arr)
        elif len(arr) != n_rows:
            raise NodeError(f"input 'table': column {name!r} has {len(arr)} rows, the first column {n_rows}")
        cols.append((str(name), arr))
    return cols


def _column_units(table, cols) -> dict:
    """The table's column units, checked: each names a column and is one of ``UNITS``."""
    units = dict(getattr(table, "units", None) or {})
    names = {name for name, _ in cols}
    for name, unit in units.items():
        if name not in names:
            raise NodeError(f"input 'table': a unit {unit!r} for column {name!r}, which the table does not have")
        if unit not in UNITS:
            raise NodeError(f"input 'table': column {name!r} has unknown unit {unit!r}; units: {list(UNITS)[1:]}")
    return units


def table_records(table) -> list[dict]:
    """The rows of a Table as dicts (vector columns as nested lists, NaN as None).

    >>> table_records(Table({"i": np.array([0, 1]), "axis": np.array([[0.0, 0.0, 1.0], [np.nan] * 3])}))
    [{'i': 0, 'axis': [0.0, 0.0, 1.0]}, {'i': 1, 'axis': [None, None, None]}]
    """
    cols = _table_columns(table)
    n = len(cols[0][1]) if cols else 0
    return [{name: _nested(arr[r]) for name, arr in cols} for r in range(n)]


#: Cells of a table per net point of the ``--max-points`` budget (a cell is one float, a point three).
TABLE_CELLS_PER_POINT = 3


class ExportTable(Node):
    """Write a table (e.g. the panel schedule of ``analyze.panels``) as .csv or .json.

    CSV: a header row, then one row per table row; floats in Python's shortest
    round-trip repr (exact), ``nan`` where a value is undefined (e.g. the axis of
    a planar panel), booleans ``true``/``false``; vector columns are flattened
    into named columns (``axis_x``, ``axis_y``, ``axis_z``; the panel corners as
    ``corner00_x`` .. ``corner01_z``, corners f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1).

    JSON: ``{"title": ..., "units": ..., "columns": [names], "rows": [[values]]}``
    with the table's own columns (vector columns as nested lists) and
    ``null`` for undefined values.

    ``units``: the unit system of every column that has a unit (the panel
    schedule's corners in m, its areas in m^2): such a column is scaled to it
    and its name ends with the unit (``c00_x_mm``, ``area_mm2``;
    ``ruling_angle_deg`` stays in degrees), the same numbers an
    ``export.rhino`` with the same ``units`` writes as its patches' user text.
    """

    type_id = "export.table"
    title = "Export Table"
    inputs = (In("table", TABLE, doc="the table"),)
    params = (
        Param("path", "path", "table.csv", doc="file under the output directory: .csv .json"),
        Param("units", "choice", "meters", choices=tuple(UNIT_SYSTEMS),
              doc="the unit system of the columns with a length unit (named with it: area_mm2)"),
    )
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = suffixes("table")

    def compute(self, ctx, *, table, path, units="meters"):
        suffix = check_suffix(path, self.SUFFIXES, self.type_id)
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        cols = _table_columns(table)
        n_rows = len(cols[0][1]) if cols else 0
        n_cols = sum(int(np.prod(arr.shape[1:], dtype=np.int64)) for _, arr in cols)
        ctx.check_size(n_rows * n_cols // TABLE_CELLS_PER_POINT,
                       f"input 'table': {n_rows:,} rows x {n_cols} columns ({TABLE_CELLS_PER_POINT} cells a point)")
        column_units = _column_units(table, cols)
        if suffix == ".csv":
            write_file(target, suffix, cols, units=column_units, system=units, check=ctx.check_cancelled)
        else:
            write_file(target, suffix, cols, table.title or str(ctx.meta.get("title", "") or ""),
                       units=column_units, system=units, check=ctx.check_cancelled)
        return {"path": str(target)}


# --------------------------------------------------------------------------- export.image


#: Rendered pixels per net point of the ``--max-points`` budget (RGBA and depth: 8 bytes a pixel, 24 a point).
PIXELS_PER_POINT = 3


class ExportImage(Node):
    """Render its inputs off-screen to a .png picture.

    ``mesh`` is drawn as a smoothly shaded surface; a ``net`` adds its
    polylines as thin dark lines (and, without a mesh, its bilinear surface with
    ``samples`` cells per patch side); ``lines`` (rulings, ...) are drawn thin;
    a ``field`` is a colour map with a scalar bar (a vertex or face field colours
    the net's quads).  ``view``: iso (from the south-west, above), top or front;
    ``background``: light (a soft gradient), dark or white.  The camera frames
    the object.
    """

    type_id = "export.image"
    title = "Export Image"
    inputs = (
        In("mesh", MESH, optional=True, doc="a surface mesh"),
        In("net", NET, optional=True, doc="a net (its polylines)"),
        In("lines", LINES, optional=True, doc="line segments"),
        In("field", FIELD, optional=True, doc="scalars on a net, as a colour map"),
    )
    params = (
        Param("path", "path", "picture.png", doc="file under the output directory: .png"),
        Param("width", "int", 1200, min=16, max=8192, unit="px", doc="picture width"),
        Param("height", "int", 900, min=16, max=8192, unit="px", doc="picture height"),
        Param("view", "choice", "iso", choices=("iso", "top", "front"), doc="camera direction"),
        Param("background", "choice", "light", choices=("light", "dark", "white"), doc="background"),
        Param("samples", "int", 4, min=1, max=32, doc="surface cells per patch side when drawing a net"),
    )
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = suffixes("image")

    def compute(self, ctx, *, mesh=None, net=None, lines=None, field=None, path, width, height, view,
                background, samples):
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        if mesh is None and net is None and lines is None and field is None:
            raise NodeError("export.image has nothing to draw: connect 'mesh', 'net', 'lines' or 'field'")
        if mesh is not None:
            _mesh_arrays(mesh)
        if net is not None:
            _net_arrays(net)
        if lines is not None:
            _segments(lines)
        if field is not None:
            if not isinstance(field, Field):
                raise NodeError(f"input 'field': expected a Field, got {type(field).__name__}")
            fp = _net_arrays(field.points, "field")
            M, N = fp.shape[:2]
            shapes = {"vertex": (M, N), "face": (M - 1, N - 1), "edge_u": (M - 1, N), "edge_v": (M, N - 1)}
            if field.location not in shapes:
                raise NodeError(f"input 'field': unknown location {field.location!r}; expected one of {list(shapes)}")
            if np.shape(field.values) != shapes[field.location]:
                raise NodeError(f"input 'field': {field.location} values of {field.name!r} must have shape "
                                f"{shapes[field.location]} on a {M} x {N} net, got {np.shape(field.values)}")
        from nodes.base import kernel_errors
        from nodes.render import frame_size, render_image

        surface = mesh is None and (net is not None or (field is not None and field.location in ("vertex", "face")))
        if surface:
            M, N = _net_arrays(net if net is not None else field.points).shape[:2]
            ctx.check_size(((M - 1) * samples + 1) * ((N - 1) * samples + 1),
                           f"param 'samples': the picture's surface at samples={samples} ({M} x {N} net)")
        _, kw, kh = frame_size(width, height)
        ctx.check_size(kw * kh // PIXELS_PER_POINT,
                       f"params 'width', 'height': a {width} x {height} picture (drawn at {kw} x {kh}, "
                       f"{PIXELS_PER_POINT} pixels a point)")

        release_memory()  # the picture's buffers join a heap the exports before it may have left in pieces
        with kernel_errors("input 'net': "):
            image = render_image(mesh=mesh, net=net, lines=lines, field=field, width=width, height=height,
                                 view=view, background=background, surface_samples=samples)
        if not (image != image[:1, :1]).any():  # one colour: the renderer drew nothing (e.g. a failed framebuffer)
            raise NodeError(f"params 'width', 'height': the off-screen renderer gave a blank {width} x {height} "
                            "picture; try a smaller one")

        write_file(target, ".png", image)
        return {"path": str(target)}
