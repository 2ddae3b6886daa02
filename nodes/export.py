"""Export nodes: the files an architect takes away (meshes, Rhino models, arrays, schedules, pictures).

Every export has a param ``path``, relative to the output directory (resolved
by :meth:`NodeContext.output_path`, which refuses absolute and escaping paths),
chooses its format by the extension, writes atomically (a temporary file in the
target's folder, then ``os.replace``: a reader never sees a half-written file,
a failed write leaves the old file as it was) and outputs ``path``, the file
written.

=================  =====================  ===========================================
type id            formats                inputs
=================  =====================  ===========================================
``export.mesh``    .obj .ply .stl .vtp    ``mesh`` (the tessellated surface) or ``net``
``export.rhino``   .3dm                   ``net``, optional ``lines``
``export.array``   .npz                   ``net``
``export.table``   .csv .json             ``table``
``export.image``   .png                   ``mesh``, ``net``, ``lines``, ``field``
=================  =====================  ===========================================
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import secrets
import struct
import zlib
from pathlib import Path

import numpy as np

from graph_engine.node import In, Node, NodeError, Out, Param, ParamError
from graph_engine.types import STRING
from nodes.types import FIELD, LINES, MESH, NET, TABLE, Field, Lines, Mesh, Table, net_conormals, net_points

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
]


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
    """Write ``target`` through ``write(tmp_path)`` into a temporary file beside it, then ``os.replace``.

    The temporary file is named ``.<name>.<random>.tmp<suffix>`` (it keeps the
    suffix, which some writers dispatch on) and is removed whatever happens;
    the old ``target`` stays intact unless the rename succeeds.  An OSError
    becomes a NodeError naming ``what`` and the file.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = atomic_write(d / "a.txt", lambda p: p.write_text("hello"))
    >>> (d / "a.txt").read_text(), sorted(q.name for q in d.iterdir())
    ('hello', ['a.txt'])
    """
    target = Path(target)
    tmp = target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")
    try:
        # O_EXCL: never reuse or follow an existing file; the umask applies as for any new file
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        write(tmp)
        os.replace(tmp, target)
    except OSError as exc:
        raise NodeError(f"{what}: could not write {str(target)!r}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return target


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
    t = t.astype(np.int64)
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


def write_obj(file, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None,
              *, comment: str = "") -> None:
    """Write a Wavefront OBJ: ``v`` lines, ``vn`` lines (if ``normals``) and 1-based ``f`` lines.

    Coordinates are written with Python's shortest round-trip repr, so reading
    the file back gives the exact float64 values.  Faces may be triangles or
    quads ((F, 3) or (F, 4) vertex indices); with normals every corner is
    ``v//vn`` (normal k belongs to vertex k).

    Examples
    --------
    >>> buf = io.StringIO()
    >>> write_obj(buf, np.array([[0, 0, 0], [1, 0, 0], [0, 0.1, 0]]), np.array([[0, 1, 2]]))
    >>> print(buf.getvalue().strip())
    v 0.0 0.0 0.0
    v 1.0 0.0 0.0
    v 0.0 0.1 0.0
    f 1 2 3
    """
    v = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64) + 1
    if comment:
        file.write("".join(f"# {line}\n" for line in comment.splitlines()))
    chunk = 100_000
    for a in range(0, len(v), chunk):
        part = v[a:a + chunk]
        file.write(("v {} {} {}\n" * len(part)).format(*part.ravel().tolist()))
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        for a in range(0, len(n), chunk):
            part = n[a:a + chunk]
            file.write(("vn {} {} {}\n" * len(part)).format(*part.ravel().tolist()))
    k = faces.shape[1]
    if normals is not None:
        faces = np.repeat(faces, 2, axis=1)  # v//vn with vn = v
        line = "f " + " ".join(["{}//{}"] * k) + "\n"
    else:
        line = "f " + " ".join(["{}"] * k) + "\n"
    for a in range(0, len(faces), chunk):
        part = faces[a:a + chunk]
        file.write((line * len(part)).format(*part.ravel().tolist()))


def _need_one(ctx, mesh, net, type_id: str) -> None:
    if mesh is None and net is None:
        raise NodeError(f"{type_id} needs input 'mesh' (the tessellated surface) or input 'net' (the quads); "
                        "neither is connected")
    if mesh is not None and net is not None:
        raise NodeError(f"{type_id} takes input 'mesh' or input 'net', not both; disconnect one")


# --------------------------------------------------------------------------- export.mesh


class ExportMesh(Node):
    """Write a surface mesh: .obj, .ply, .stl or .vtp (by the extension of ``path``).

    Give input ``mesh`` (the tessellated bilinear surface of ``surface.bilinear``)
    or input ``net`` (the quad net itself, one quad per patch), not both.
    OBJ is written exactly (shortest round-trip floats) with vertex normals
    (``vn``) and faces ``v//vn``; VTP keeps float64 points, the normals and
    the per-vertex scalars of the mesh; binary PLY keeps them in float32; STL
    holds triangles only (quads are split along the diagonal f_ij f_i+1,j+1),
    in float32, as the format prescribes.  A net's vertex normals are the
    normals of its vertex stars (exact for an A-net, see
    :func:`net_vertex_normals`).
    """

    type_id = "export.mesh"
    title = "Export Mesh"
    inputs = (
        In("mesh", MESH, optional=True, doc="the tessellated surface (surface.bilinear)"),
        In("net", NET, optional=True, doc="a quad net, written as its quads"),
    )
    params = (Param("path", "path", "surface.obj", doc="file under the output directory: .obj .ply .stl .vtp"),)
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = (".obj", ".ply", ".stl", ".vtp")

    def compute(self, ctx, *, mesh=None, net=None, path):
        _need_one(ctx, mesh, net, self.type_id)
        suffix = check_suffix(path, self.SUFFIXES, self.type_id)
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        scalars = {}
        if mesh is not None:
            vertices, faces, normals = _mesh_arrays(mesh)
            scalars = dict(mesh.scalars or {})
            what = f"{len(vertices)} vertices, {len(faces)} triangles"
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
        ctx.check_size(len(vertices), "mesh export")
        if suffix == ".obj":
            title = str(ctx.meta.get("title", "") or "")
            comment = "hyparflow export.mesh" + (f": {title}" if title else "") + f"\n{what}"

            def write(tmp):
                with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                    write_obj(fh, vertices, faces, normals, comment=comment)
        else:
            if suffix == ".stl" and faces.shape[1] == 4:
                faces = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
            poly = _polydata(vertices, faces, normals, scalars, ply=suffix == ".ply")

            def write(tmp):
                poly.save(str(tmp), binary=True, recompute_normals=False)
        atomic_write(target, write)
        return {"path": str(target)}


def _polydata(vertices, faces, normals, scalars, *, ply: bool = False):
    from nodes.render import import_pyvista

    pv = import_pyvista()
    cells = np.empty((faces.shape[0], faces.shape[1] + 1), dtype=np.int64)
    cells[:, 0] = faces.shape[1]
    cells[:, 1:] = faces
    poly = pv.PolyData(np.ascontiguousarray(vertices, dtype=np.float64), cells.ravel())
    if normals is not None:  # float32: the only normals vtkPLYWriter writes
        poly.point_data["Normals"] = np.ascontiguousarray(normals, dtype=np.float32 if ply else np.float64)
        poly.point_data.active_normals_name = "Normals"
    for name, values in scalars.items():
        values = np.asarray(values)
        if values.shape[:1] == (len(vertices),):
            poly.point_data[str(name)] = values
    return poly


# --------------------------------------------------------------------------- export.rhino

#: Rhino unit system name -> (rhino3dm.UnitSystem member, model units per metre).
RHINO_UNITS = {
    "meters": ("Meters", 1.0),
    "millimeters": ("Millimeters", 1000.0),
    "centimeters": ("Centimeters", 100.0),
    "feet": ("Feet", 1.0 / 0.3048),
    "inches": ("Inches", 1.0 / 0.0254),
}


def bilinear_nurbs(rhino3dm, f00, f10, f01, f11):
    """The bilinear patch with corners f00, f10, f01, f11 as an exact degree-(1, 1) NURBS surface.

    Order 2 x 2, two control points per direction (the corners: point [a, b]
    is f_ab), knots (0, 1) in both directions, non-rational: it evaluates to
    (1-s)(1-t) f00 + s(1-t) f10 + (1-s)t f01 + st f11 on the domain [0, 1]^2.
    """
    srf = rhino3dm.NurbsSurface.Create(3, False, 2, 2, 2, 2)
    pts = srf.Points
    for (a, b), p in (((0, 0), f00), ((1, 0), f10), ((0, 1), f01), ((1, 1), f11)):
        pts[a, b] = rhino3dm.Point4d(float(p[0]), float(p[1]), float(p[2]), 1.0)
    for knots in (srf.KnotsU, srf.KnotsV):
        knots[0] = 0.0
        knots[1] = 1.0
    return srf


def _rulings(f: np.ndarray, count: int) -> np.ndarray:
    from nodes.base import kernel_errors
    from nodes.geometry.surface import rulings

    with kernel_errors("input 'net': "):
        return np.asarray(rulings(f, count), dtype=np.float64).reshape(-1, 2, 3)


def _ruling_names(M: int, N: int, count: int) -> list[str]:
    """Names of the segments of :func:`nodes.geometry.surface.rulings`, in its order.

    ``ruling e2 i,j k`` is the k-th ruling of the e^2-regulus of patch P_ij
    (the lines x(c, 0) -> x(c, 1), like the edges f_ij f_i,j+1), ``ruling e1
    i,j k`` the k-th of its e^1-regulus (x(0, c) -> x(1, c), like f_ij f_i+1,j).

    >>> _ruling_names(2, 3, 1)
    ['ruling e2 0,0 0', 'ruling e2 0,1 0', 'ruling e1 0,0 0', 'ruling e1 0,1 0']
    """
    return [f"ruling {fam} {i},{j} {k}" for fam in ("e2", "e1") for i in range(M - 1) for j in range(N - 1)
            for k in range(count)]


# The 3dm archive (openNURBS): a 32-byte header "3D Geometry File Format " + the
# archive version, then chunks (uint32 typecode, int64 length or value for
# archives >= 50).  rhino3dm cannot set a model's notes, so they are written
# here as a TCODE_PROPERTIES_NOTES record of the properties table, exactly as
# ON_3dmNotes::Write lays it out; the record of the file's own name is set to
# the final name (the model is written to a temporary file first).
_TCODE_SHORT = 0x80000000
_TCODE_PROPERTIES_TABLE = 0x10000014
_TCODE_PROPERTIES_NOTES = 0x20008022  # TABLEREC | CRC | 0x22
_TCODE_PROPERTIES_AS_FILE_NAME = 0x20008027  # TABLEREC | CRC | 0x27
_TCODE_ENDOFTABLE = 0xFFFFFFFF
_TCODE_ENDOFFILE = 0x00007FFF


def _3dm_chunks(data: bytes, start: int, end: int) -> list[tuple[int, int, int]]:
    """(typecode, start, stop) of the chunks in data[start:end] (8-byte lengths)."""
    out, pos = [], start
    while pos < end:
        if pos + 12 > end:
            raise OSError(f"truncated 3dm chunk at byte {pos}")
        tc, value = struct.unpack_from("<Iq", data, pos)
        stop = pos + 12 + (0 if tc & _TCODE_SHORT else value)
        if stop > end or stop < pos + 12:
            raise OSError(f"3dm chunk {tc:#x} at byte {pos} overruns its container")
        out.append((tc, pos, stop))
        pos = stop
    return out


def _3dm_string(text: str) -> bytes:
    """ON_BinaryArchive::WriteString(ON_wString): uint32 UTF-16 count (with the NUL), UTF-16LE."""
    if not text:
        return struct.pack("<I", 0)
    units = (text + "\0").encode("utf-16-le")
    return struct.pack("<I", len(units) // 2) + units


def _3dm_crc_record(typecode: int, body: bytes) -> bytes:
    return struct.pack("<Iq", typecode, len(body) + 4) + body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)


def set_3dm_properties(path, *, notes: str | None = None, file_name: str | None = None) -> None:
    """Set the notes and the saved file name of a version >= 5 .3dm file in place.

    The notes record is ON_3dmNotes::Write: chunk version 1.0, m_bHTML = 0,
    the text, m_bVisible = 0, the window rectangle (0, 0, 0, 0), then the
    record's CRC32; the properties table's length and the end-of-file size
    are updated.  Rhino (``File3dm.ReadNotes``) reads the notes back.
    """
    path = Path(path)
    data = path.read_bytes()
    if data[:24] != b"3D Geometry File Format " or not data[24:32].strip().isdigit():
        raise OSError(f"{str(path)!r} is not a .3dm file")
    if int(data[24:32]) < 50:
        raise OSError(f"{str(path)!r}: 3dm archive version {int(data[24:32])} is older than 5")
    top = _3dm_chunks(data, 32, len(data))
    out = [data[:32]]
    for tc, a, b in top:
        if tc == _TCODE_PROPERTIES_TABLE:
            records = []
            for rtc, ra, rb in _3dm_chunks(data, a + 12, b):
                if rtc == _TCODE_PROPERTIES_NOTES and notes is not None:
                    continue
                if rtc == _TCODE_PROPERTIES_AS_FILE_NAME and file_name is not None:
                    records.append(_3dm_crc_record(rtc, _3dm_string(file_name)))
                    continue
                if rtc == _TCODE_ENDOFTABLE and notes:
                    body = bytes([0x10]) + struct.pack("<i", 0) + _3dm_string(notes) + struct.pack("<5i", 0, 0, 0, 0, 0)
                    records.append(_3dm_crc_record(_TCODE_PROPERTIES_NOTES, body))
                records.append(data[ra:rb])
            content = b"".join(records)
            out.append(struct.pack("<Iq", tc, len(content)) + content)
        elif tc == _TCODE_ENDOFFILE:
            size = sum(map(len, out)) + (b - a)
            out.append(struct.pack("<IqQ", tc, 8, size) + data[a + 20:b])
        else:
            out.append(data[a:b])
    path.write_bytes(b"".join(out))


class ExportRhino(Node):
    """Write a Rhino model (.3dm, readable by Rhino 7 and 8) of a net of bilinear patches.

    Each patch P_ij is an exact degree-(1, 1) NURBS surface whose four control
    points are the quad's corners, named ``patch i,j`` on layer ``patches``;
    the net polylines (``row i``: f_i0 .. f_i,N-1; ``column j``) are polyline
    curves on layer ``net``; ``rulings`` straight lines of each family per
    patch (``surface.rulings``) are line curves on layer ``rulings``; the
    segments of the optional input ``lines`` go to layer ``curves``.  The
    model's unit system is ``units``: coordinates are taken as metres and
    scaled to it (1 m = 1000 mm).  The graph's title and description are the
    model's notes, and are also kept as document user text (``title``,
    ``description``).
    """

    type_id = "export.rhino"
    title = "Export Rhino"
    inputs = (
        In("net", NET, doc="the net of bilinear patches"),
        In("lines", LINES, optional=True, doc="extra curves (layer 'curves')"),
    )
    params = (
        Param("path", "path", "surface.3dm", doc="file under the output directory: .3dm"),
        Param("units", "choice", "meters", choices=tuple(RHINO_UNITS), doc="the model's unit system"),
        Param("rulings", "int", 2, min=0, max=32, doc="rulings of each family per patch"),
    )
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = (".3dm",)
    VERSION = 7  # 3dm archive version: Rhino 7 and 8 read it

    def compute(self, ctx, *, net, lines=None, path, units, rulings):
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        f = _net_arrays(net)
        extra = None if lines is None else _segments(lines)
        import rhino3dm

        unit_name, scale = RHINO_UNITS[units]
        M, N = f.shape[:2]
        ctx.check_size(M * N, "Rhino model")
        fs = f * scale
        meta = ctx.meta
        title = str(meta.get("title", "") or "")
        description = str(meta.get("description", "") or "")
        model = rhino3dm.File3dm()
        model.Settings.ModelUnitSystem = getattr(rhino3dm.UnitSystem, unit_name)
        model.Settings.ModelAbsoluteTolerance = 1e-4 * scale  # 0.1 mm
        model.ApplicationName = "hyparflow"
        model.ApplicationDetails = title or "net of bilinear patches"
        if title:
            model.Strings["title"] = title
        if description:
            model.Strings["description"] = description
        layers = {
            "patches": model.Layers.AddLayer("patches", (226, 207, 174, 255)),
            "net": model.Layers.AddLayer("net", (42, 45, 51, 255)),
            "rulings": model.Layers.AddLayer("rulings", (138, 59, 18, 255)),
        }
        if extra is not None:
            layers["curves"] = model.Layers.AddLayer("curves", (33, 150, 243, 255))

        per_layer = {}
        for layer, index in layers.items():
            per_layer[layer] = rhino3dm.ObjectAttributes()
            per_layer[layer].LayerIndex = index

        def attrs(layer: str, name: str):  # the object table copies the attributes on each add
            a = per_layer[layer]
            a.Name = name
            return a

        P = rhino3dm.Point3d
        for i in range(M - 1):
            ctx.check_cancelled()
            for j in range(N - 1):
                srf = bilinear_nurbs(rhino3dm, fs[i, j], fs[i + 1, j], fs[i, j + 1], fs[i + 1, j + 1])
                model.Objects.AddSurface(srf, attrs("patches", f"patch {i},{j}"))
        for i in range(M):
            model.Objects.AddCurve(rhino3dm.PolylineCurve([P(*p) for p in fs[i].tolist()]), attrs("net", f"row {i}"))
        for j in range(N):
            model.Objects.AddCurve(rhino3dm.PolylineCurve([P(*p) for p in fs[:, j].tolist()]),
                                   attrs("net", f"column {j}"))
        if rulings:
            for name, (a, b) in zip(_ruling_names(M, N, rulings), (_rulings(f, rulings) * scale).tolist()):
                model.Objects.AddCurve(rhino3dm.LineCurve(P(*a), P(*b)), attrs("rulings", name))
        if extra is not None:
            for k, (a, b) in enumerate((extra * scale).tolist()):
                model.Objects.AddCurve(rhino3dm.LineCurve(P(*a), P(*b)), attrs("curves", f"{lines.name} {k}"))
        notes = title + (("\n\n" + description) if description else "")

        def write(tmp):
            if not model.Write(str(tmp), self.VERSION):
                raise OSError(f"rhino3dm could not write a version {self.VERSION} .3dm")
            set_3dm_properties(tmp, notes=notes or None, file_name=str(target))
        atomic_write(target, write)
        return {"path": str(target)}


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
    SUFFIXES = (".npz",)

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

        def write(tmp):
            with open(tmp, "wb") as fh:  # a file object: np.savez appends no suffix
                np.savez(fh, **arrays)
        atomic_write(target, write)
        return {"path": str(target)}


# --------------------------------------------------------------------------- export.table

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


def table_records(table) -> list[dict]:
    """The rows of a Table as dicts (vector columns as nested lists, NaN as None).

    >>> table_records(Table({"i": np.array([0, 1]), "axis": np.array([[0.0, 0.0, 1.0], [np.nan] * 3])}))
    [{'i': 0, 'axis': [0.0, 0.0, 1.0]}, {'i': 1, 'axis': [None, None, None]}]
    """
    cols = _table_columns(table)
    n = len(cols[0][1]) if cols else 0
    return [{name: _nested(arr[r]) for name, arr in cols} for r in range(n)]


def _nested(value):
    if isinstance(value, np.ndarray):
        return [_nested(v) for v in value]
    return _cell(value.item() if isinstance(value, np.generic) else value)


def _json_table(doc: dict) -> str:
    """The table document with one row per line (diff-friendly); NaN is refused (use None)."""
    dump = lambda v: json.dumps(v, allow_nan=False, ensure_ascii=False)  # noqa: E731
    rows = ",\n".join("    " + dump(r) for r in doc["rows"])
    return (f'{{\n  "title": {dump(doc["title"])},\n  "columns": {dump(doc["columns"])},\n'
            f'  "rows": [\n{rows}\n  ]\n}}\n' if doc["rows"] else
            f'{{\n  "title": {dump(doc["title"])},\n  "columns": {dump(doc["columns"])},\n  "rows": []\n}}\n')


class ExportTable(Node):
    """Write a table (e.g. the panel schedule of ``analyze.panels``) as .csv or .json.

    CSV: a header row, then one row per table row; floats in Python's shortest
    round-trip repr (exact), ``nan`` where a value is undefined (e.g. the axis of
    a planar panel), booleans ``true``/``false``; vector columns are flattened
    into named columns (``axis_x``, ``axis_y``, ``axis_z``; the panel corners as
    ``corner00_x`` .. ``corner01_z``, corners f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1).

    JSON: ``{"title": ..., "columns": [names], "rows": [[values]]}`` with the
    table's own columns (vector columns as nested lists) and ``null`` for
    undefined values.
    """

    type_id = "export.table"
    title = "Export Table"
    inputs = (In("table", TABLE, doc="the table"),)
    params = (Param("path", "path", "table.csv", doc="file under the output directory: .csv .json"),)
    outputs = (Out("path", STRING, doc="the file written"),)
    cacheable = False
    is_export = True
    SUFFIXES = (".csv", ".json")

    def compute(self, ctx, *, table, path):
        suffix = check_suffix(path, self.SUFFIXES, self.type_id)
        target = export_target(ctx, path, self.SUFFIXES, self.type_id)
        cols = _table_columns(table)
        if suffix == ".csv":
            text = self._csv(cols)
        else:
            names = [name for name, _ in cols]
            n = len(cols[0][1]) if cols else 0
            rows = [[_nested(arr[r]) for _, arr in cols] for r in range(n)]
            doc = {"title": table.title or str(ctx.meta.get("title", "") or ""),
                   "columns": names, "rows": rows}
            text = _json_table(doc)

        def write(tmp):
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
        atomic_write(target, write)
        return {"path": str(target)}

    @staticmethod
    def _csv(cols) -> str:
        header, flat = [], []
        for name, arr in cols:
            header += _column_names(name, arr.shape[1:])
            flat.append(arr.reshape(len(arr), -1) if arr.ndim > 1 else arr.reshape(-1, 1))
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(header)
        n = len(cols[0][1]) if cols else 0
        lists = [a.tolist() for a in flat]
        for r in range(n):
            writer.writerow([_csv_text(v) for cells in lists for v in cells[r]])
        return buf.getvalue()


# --------------------------------------------------------------------------- export.image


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
    SUFFIXES = (".png",)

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
        from nodes.render import render_image, write_png

        with kernel_errors("input 'net': "):
            image = render_image(mesh=mesh, net=net, lines=lines, field=field, width=width, height=height,
                                 view=view, background=background, surface_samples=samples)
        if not (image != image[:1, :1]).any():  # one colour: the renderer drew nothing (e.g. a failed framebuffer)
            raise NodeError(f"params 'width', 'height': the off-screen renderer gave a blank {width} x {height} "
                            "picture; try a smaller one")

        def write(tmp):
            with open(tmp, "wb") as fh:
                write_png(fh, image)
        atomic_write(target, write)
        return {"path": str(target)}
