"""Rhino models (.3dm): the model of a net of bilinear patches, and the openNURBS chunks rhino3dm cannot set.

The model's layers: one parent layer named after the graph's title (see
:func:`layer_name`) with the sublayers ``patches``, ``net``, ``rulings``,
``curves`` (with extra lines) and ``target`` (with a target mesh).  Each
patch P_ij is an exact degree-(1, 1) NURBS surface named ``P i-j``, in the
group ``P i`` of its patch row, carrying the panel schedule as user text
(:data:`PATCH_KEYS`).  rhino3dm is imported by the functions that need it.
"""
from __future__ import annotations

import contextlib
import functools
import itertools
import os
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .units import UNIT_SYSTEMS, unit_factor, unit_label

__all__ = ["RHINO_UNITS", "RHINO_MODES", "PATCH_KEYS", "Model3dm", "bilinear_nurbs", "ruling_names", "layer_name",
           "patch_id", "set_3dm_properties", "rhino_objects", "rhino_model", "write_3dm", "release_memory",
           "BATCH_OBJECTS"]

#: Rhino unit system name -> (rhino3dm.UnitSystem member, model units per metre).
RHINO_UNITS = {name: (member, per_metre) for name, (member, _, per_metre) in UNIT_SYSTEMS.items()}

RHINO_MODES = ("patches", "mesh")
"""How the panels go into the model: one NURBS surface per patch, or one joined mesh of all the quads."""

PATCH_KEYS = ("id", "i", "j", "area", "twist", "warp", "ruling_angle", "axis", "units")
"""The user text of every patch object: ``id`` (its name, ``P i-j``), the patch index ``i``, ``j``, its ``area``
(in the model's units squared), ``twist`` and ``warp`` (ratios to the mean edge length), ``ruling_angle`` (the
sharpest corner angle between the rulings, degrees), ``axis`` (the unit axis direction ``x,y,z``; ``0,0,0`` for a
planar patch) and ``units`` (what the numbers are in: ``mm, area mm2, ruling_angle deg``).  Numbers are exact
(shortest round-trip decimal), the same as in the panel schedule written in the same units.  The user text makes
a patch's record in the file about 1 KB larger (openNURBS keeps it as user data of the object's attributes)."""

_LAYERS = {  # sublayer -> colour
    "patches": (226, 207, 174, 255),
    "net": (42, 45, 51, 255),
    "rulings": (138, 59, 18, 255),
    "curves": (33, 150, 243, 255),
    "target": (96, 160, 96, 255),
}


@dataclass(frozen=True)
class Model3dm:
    """What goes into a Rhino model: the net (metres) and everything else written beside it.

    ``schedule``: per-patch arrays of the panel schedule (``area`` in m^2,
    ``twist``, ``warp``, ``ruling_angle`` in radians, ``axis`` (P, 3)), in
    row-major patch order, for the patches' user text; ``flip``: the patches
    (and the joined mesh) face the other way (-(x_s x x_t)); ``target``:
    (vertices (V, 3) in metres, faces (F, 3) or (F, 4)), a reference mesh.
    """

    net: np.ndarray
    units: str = "meters"
    title: str = ""
    description: str = ""
    mode: str = "patches"
    flip: bool = False
    rulings: np.ndarray | None = None
    ruling_count: int = 0
    lines: np.ndarray | None = None
    lines_name: str = "lines"
    target: tuple[np.ndarray, np.ndarray] | None = None
    schedule: dict | None = None

    @property
    def scale(self) -> float:
        return unit_factor("m", self.units)


def bilinear_nurbs(rhino3dm, f00, f10, f01, f11):
    """The bilinear patch with corners f00, f10, f01, f11 as an exact degree-(1, 1) NURBS surface.

    Order 2 x 2, two control points per direction (the corners: point [a, b]
    is f_ab), knots (0, 1) in both directions, non-rational: it evaluates to
    (1-s)(1-t) f00 + s(1-t) f10 + (1-s)t f01 + st f11 on the domain [0, 1]^2.
    Its normal x_s x x_t is that of the quad f00 f10 f11 f01; swapping the
    roles of f10 and f01 (``bilinear_nurbs(r, f00, f01, f10, f11)``, u and v
    exchanged) gives the same surface, exactly, facing the other way.
    """
    srf = rhino3dm.NurbsSurface.Create(3, False, 2, 2, 2, 2)
    pts = srf.Points
    P4 = rhino3dm.Point4d
    pts[0, 0] = P4(f00[0], f00[1], f00[2], 1.0)
    pts[1, 0] = P4(f10[0], f10[1], f10[2], 1.0)
    pts[0, 1] = P4(f01[0], f01[1], f01[2], 1.0)
    pts[1, 1] = P4(f11[0], f11[1], f11[2], 1.0)
    for knots in (srf.KnotsU, srf.KnotsV):
        knots[0] = 0.0
        knots[1] = 1.0
    return srf


def patch_id(i: int, j: int) -> str:
    """The name of patch P_ij in the model and the ``id`` of its row in the panel schedule.

    >>> patch_id(3, 12)
    'P 3-12'
    """
    return f"P {i}-{j}"


def ruling_names(M: int, N: int, count: int) -> list[str]:
    """Names of the segments of :func:`nodes.geometry.surface.rulings`, in its order.

    ``ruling e2 i,j k`` is the k-th ruling of the e^2-regulus of patch P_ij
    (the lines x(c, 0) -> x(c, 1), like the edges f_ij f_i,j+1), ``ruling e1
    i,j k`` the k-th of its e^1-regulus (x(0, c) -> x(1, c), like f_ij f_i+1,j).

    >>> ruling_names(2, 3, 1)
    ['ruling e2 0,0 0', 'ruling e2 0,1 0', 'ruling e1 0,0 0', 'ruling e1 0,1 0']
    """
    return [f"ruling {fam} {i},{j} {k}" for fam in ("e2", "e1") for i in range(M - 1) for j in range(N - 1)
            for k in range(count)]


def layer_name(title: str) -> str:
    """The parent layer's name for a graph ``title``: a valid Rhino layer name, ``hyparflow`` for none.

    openNURBS refuses names that begin with a space or a bracket, end with a
    space or hold control characters (it would call the layer ``Layer 01``),
    and ``::`` separates a layer from its parent; such characters become
    spaces or a single colon.

    >>> layer_name("Pavilion: a roof\\nof 20 x 12 panels"), layer_name(" (draft) a::b "), layer_name("")
    ('Pavilion: a roof of 20 x 12 panels', 'draft) a:b', 'hyparflow')
    """
    name = re.sub(r"\s+", " ", "".join(c if c.isprintable() else " " for c in title))
    name = re.sub(":{2,}", ":", name).strip()
    name = name.lstrip("()[]{} ").strip()
    return name or "hyparflow"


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


def rhino_objects(M: int, N: int, rulings: int, extra_lines: int = 0, mode: str = "patches",
                  target: bool = False) -> int:
    """The number of objects a model of an M x N net holds: panels, net polylines, rulings, extra curves, target.

    >>> rhino_objects(17, 17, 2)
    1314
    """
    panels = (M - 1) * (N - 1) if mode == "patches" else 1
    return panels + M + N + 2 * rulings * (M - 1) * (N - 1) + extra_lines + int(target)


BATCH_OBJECTS = 32768
"""Objects per part of a streamed .3dm (:func:`write_3dm`): a part's model is built, written and freed before the
next, so a model of millions of objects needs the memory of one part (about 2.5 KB an object in rhino3dm)."""


def _new_model(rhino3dm, content: Model3dm):
    """An empty File3dm with the settings, document strings, layers and groups of ``content``'s model.

    Every part of a streamed model gets the same layers and groups in the same order, so the layer and group
    indices its objects carry mean the same in the joined file.  Returns the model and the attributes of each
    sublayer (one each, reused: the object table copies them on each add).
    """
    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = getattr(rhino3dm.UnitSystem, RHINO_UNITS[content.units][0])
    model.Settings.ModelAbsoluteTolerance = 1e-4 * content.scale  # 0.1 mm
    model.ApplicationName = "hyparflow"
    model.ApplicationDetails = content.title or "net of bilinear patches"
    if content.title:
        model.Strings["title"] = content.title
    if content.description:
        model.Strings["description"] = content.description
    parent = rhino3dm.Layer()
    parent.Name = layer_name(content.title)
    parent_index = model.Layers.Add(parent)
    parent_id = model.Layers[parent_index].Id
    names = ["patches", "net", "rulings"] + ["curves"] * (content.lines is not None) + \
        ["target"] * (content.target is not None)
    per_layer = {}
    for name in names:
        layer = rhino3dm.Layer()
        layer.Name = name
        layer.Color = _LAYERS[name]
        layer.ParentLayerId = parent_id
        per_layer[name] = rhino3dm.ObjectAttributes()
        per_layer[name].LayerIndex = model.Layers.Add(layer)
    if content.mode == "patches":
        for i in range(content.net.shape[0] - 1):
            group = rhino3dm.Group()
            group.Name = f"P {i}"
            model.Groups.Add(group)
    return model, per_layer


def _schedule_rows(content: Model3dm):
    """Per patch row i, the user text values of its patches: lists of strings (area, twist, warp, angle, axis)."""
    M, N = content.net.shape[:2]
    t = content.schedule
    n = N - 1
    area = np.asarray(t["area"], dtype=np.float64) * unit_factor("m^2", content.units)
    angle = np.degrees(np.asarray(t["ruling_angle"], dtype=np.float64))
    axis = np.asarray(t["axis"], dtype=np.float64)
    axis = np.where(np.isfinite(axis), axis, 0.0)
    for i in range(M - 1):
        rows = slice(i * n, i * n + n)
        ax = axis[rows].tolist()
        yield list(zip(map(repr, area[rows].tolist()), map(repr, np.asarray(t["twist"][rows]).tolist()),
                       map(repr, np.asarray(t["warp"][rows]).tolist()), map(repr, angle[rows].tolist()),
                       (f"{x!r},{y!r},{z!r}" for x, y, z in ax)))


def _units_text(system: str) -> str:
    """The ``units`` user text: what the numbers of a patch are in (twist and warp are ratios, in none).

    >>> _units_text("millimeters")
    'mm, area mm2, ruling_angle deg'
    """
    return f"{unit_label('m', system)}, area {unit_label('m^2', system)}, ruling_angle deg"


def _mesh(rhino3dm, vertices: np.ndarray, faces, check):
    """A rhino3dm Mesh with double-precision vertices (``Vertices.Add`` would round them to float32)."""
    mesh = rhino3dm.Mesh()
    verts = mesh.Vertices
    verts.UseDoublePrecisionVertices = True
    add_vertex = verts.AddPoint3d
    for a in range(0, len(vertices), 65536):
        if check is not None:
            check()
        for x, y, z in vertices[a : a + 65536].tolist():
            add_vertex(x, y, z)
    add_face = mesh.Faces.AddFace
    for block in faces:
        if check is not None:
            check()
        for face in block:
            add_face(*face)
    mesh.Normals.ComputeNormals()
    return mesh


def _objects(rhino3dm, content: Model3dm, check):
    """(add method, layer, name, geometry, group, user text) of every object of the model, in order."""
    fs = content.net * content.scale
    M, N = fs.shape[:2]
    P = rhino3dm.Point3d
    if content.mode == "mesh":
        def quads():
            for i in range(M - 1):
                a = np.arange(i * N, i * N + N - 1)
                q = np.stack([a, a + N, a + N + 1, a + 1], axis=1)
                yield (q[:, [0, 3, 2, 1]] if content.flip else q).tolist()

        yield ("AddMesh", "patches", "panels", _mesh(rhino3dm, fs.reshape(-1, 3), quads(), check), -1,
               (("units", _units_text(content.units)),))
    else:
        rows = fs.tolist()
        units = ("units", _units_text(content.units))
        schedule = _schedule_rows(content) if content.schedule is not None else None
        for i in range(M - 1):
            if check is not None:
                check()
            r0, r1 = rows[i], rows[i + 1]
            values = next(schedule) if schedule is not None else None
            si = str(i)
            for j in range(N - 1):
                name = f"P {i}-{j}"
                if content.flip:
                    srf = bilinear_nurbs(rhino3dm, r0[j], r0[j + 1], r1[j], r1[j + 1])
                else:
                    srf = bilinear_nurbs(rhino3dm, r0[j], r1[j], r0[j + 1], r1[j + 1])
                if values is None:
                    text = (("id", name), ("i", si), ("j", str(j)), units)
                else:
                    area, twist, warp, angle, axis = values[j]
                    text = (("id", name), ("i", si), ("j", str(j)), ("area", area), ("twist", twist),
                            ("warp", warp), ("ruling_angle", angle), ("axis", axis), units)
                yield "AddSurface", "patches", name, srf, i, text
    for i in range(M):
        yield "AddCurve", "net", f"row {i}", rhino3dm.PolylineCurve([P(*p) for p in fs[i].tolist()]), -1, ()
    for j in range(N):
        yield "AddCurve", "net", f"column {j}", rhino3dm.PolylineCurve([P(*p) for p in fs[:, j].tolist()]), -1, ()
    lines = []
    if content.rulings is not None and content.ruling_count:
        lines.append(("rulings", content.rulings * content.scale, ruling_names(M, N, content.ruling_count)))
    if content.lines is not None:
        lines.append(("curves", content.lines * content.scale,
                      (f"{content.lines_name} {k}" for k in range(len(content.lines)))))
    line = rhino3dm.LineCurve
    for layer, segments, names in lines:
        for k, ((a, b), name) in enumerate(zip(segments.tolist(), names)):
            if check is not None and k % 65536 == 0:
                check()
            yield "AddCurve", layer, name, line(P(*a), P(*b)), -1, ()
    if content.target is not None:
        vertices, faces = content.target
        faces = np.asarray(faces)
        blocks = (faces[a : a + 65536].tolist() for a in range(0, len(faces), 65536))
        yield "AddMesh", "target", "target", _mesh(rhino3dm, vertices * content.scale, blocks, check), -1, ()


def _fill(rhino3dm, model, per_layer: dict, objects, limit: int | None = None) -> int:
    """Add up to ``limit`` objects of the stream ``objects`` to ``model``; the number added.

    Objects of a group take that group's attributes (made on first use, on the layer of the object); the
    user text is set on the attributes before each add (every patch sets the same keys, so none is stale).
    """
    table = model.Objects
    adders = {"AddSurface": table.AddSurface, "AddCurve": table.AddCurve, "AddMesh": table.AddMesh}
    grouped: dict[int, object] = {}
    n = 0
    for method, layer, name, geometry, group, text in objects if limit is None else itertools.islice(objects, limit):
        if group < 0:
            attributes = per_layer[layer]
        else:
            attributes = grouped.get(group)
            if attributes is None:
                attributes = grouped[group] = rhino3dm.ObjectAttributes()
                attributes.LayerIndex = per_layer[layer].LayerIndex
                attributes.AddToGroup(group)
        attributes.Name = name
        set_text = attributes.SetUserString
        for key, value in text:
            set_text(key, value)
        adders[method](geometry, attributes)
        n += 1
    return n


def rhino_model(content: Model3dm, *, check=None):
    """The whole rhino3dm ``File3dm`` of ``content``, in memory (:func:`write_3dm` streams it to a file instead).

    Layers (under the parent named after the title): ``patches`` (one
    degree-(1, 1) NURBS surface per patch, ``P i-j``, in the group ``P i``,
    with the user text :data:`PATCH_KEYS`; or with ``mode="mesh"`` one joined
    mesh ``panels`` of all the quads), ``net`` (``row i``, ``column j``
    polylines), ``rulings``, ``curves`` and ``target``.  ``check()`` is called
    between rows of patches.

    rhino3dm builds every object through its Python binding (a NurbsSurface
    takes its four control points and knots one call each, every user string
    one call); this adds only the formatting of the numbers to that work.
    rhino3dm (8.x) has no way to join surfaces into a polysurface (no
    ``Brep.Join``/``JoinBreps``, nor the edge and trim tables to build one),
    so the joined alternative is the mesh.
    """
    import rhino3dm

    model, per_layer = _new_model(rhino3dm, content)
    _fill(rhino3dm, model, per_layer, _objects(rhino3dm, content, check))
    return model


_TCODE_OBJECT_TABLE = 0x10000013


def _object_records(data: bytes) -> tuple[int, int, int, int]:
    """(table start, table stop, records start, records stop) of the object table of a .3dm archive's bytes."""
    for tc, a, b in _3dm_chunks(data, 32, len(data)):
        if tc == _TCODE_OBJECT_TABLE:
            records = _3dm_chunks(data, a + 12, b)
            if not records or records[-1][0] != _TCODE_ENDOFTABLE:
                raise OSError("3dm object table without its end record")
            return a, b, a + 12, records[-1][1]
    raise OSError("3dm archive without an object table")


def _merge_objects(head: Path, parts: list[Path], target: Path) -> None:
    """Write ``target``: the archive ``head`` with the object records of every archive of ``parts`` appended to its
    object table (the parts have the same layers, in the same order), the end-of-file size updated."""
    data = head.read_bytes()
    t0, t1, r0, r1 = _object_records(data)
    spans = []
    for part in parts:
        pdata = part.read_bytes()
        _, _, a, b = _object_records(pdata)
        spans.append((a, b))
        del pdata
    end = data[r1:t1]  # the end-of-table record
    length = (r1 - r0) + sum(b - a for a, b in spans) + len(end)
    with open(target, "wb") as out:
        out.write(data[:t0])
        out.write(struct.pack("<Iq", _TCODE_OBJECT_TABLE, length))
        out.write(data[r0:r1])
        for part, (a, b) in zip(parts, spans):
            with open(part, "rb") as fh:
                fh.seek(a)
                remaining = b - a
                while remaining:
                    block = fh.read(min(remaining, 1 << 24))
                    out.write(block)
                    remaining -= len(block)
        out.write(end)
        for tc, a, b in _3dm_chunks(data, t1, len(data)):
            if tc == _TCODE_ENDOFFILE:
                size = out.tell() + (b - a)
                out.write(struct.pack("<IqQ", tc, 8, size) + data[a + 20 : b])
            else:
                out.write(data[a:b])


def write_3dm(path, content: Model3dm, *, file_name: str | None = None, version: int = 7, check=None) -> None:
    """Write the model of ``content`` (that of :func:`rhino_model`) to ``path``, with the notes and file name set.

    The model is streamed: its objects are built and written :data:`BATCH_OBJECTS`
    at a time (each part a model of its own, in temporary files beside
    ``path``), and the parts' object records are joined into one object
    table, so the memory needed is that of one part, whatever the net's size.
    """
    import rhino3dm

    path = Path(path)
    objects = _objects(rhino3dm, content, check)
    new = functools.partial(_new_model, rhino3dm, content)
    notes = content.title + (("\n\n" + content.description) if content.description else "")
    head = path.with_name(path.name + ".head")
    parts: list[Path] = []
    try:
        model, per_layer = new()
        _fill(rhino3dm, model, per_layer, objects, BATCH_OBJECTS)
        ok = model.Write(str(head), version)
        del model
        while ok:
            model, per_layer = new()
            if not _fill(rhino3dm, model, per_layer, objects, BATCH_OBJECTS):
                break
            parts.append(path.with_name(f"{path.name}.part{len(parts)}"))
            ok = model.Write(str(parts[-1]), version)
            del model
            release_memory()
        if not ok:
            raise OSError(f"rhino3dm could not write a version {version} .3dm")
        set_3dm_properties(head, notes=notes or None, file_name=file_name)
        if parts:
            _merge_objects(head, parts, path)
        else:
            os.replace(head, path)
    finally:
        release_memory()
        for p in [head, *parts]:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()


def release_memory() -> None:
    """Give the memory freed by a large model back to the operating system (glibc's ``malloc_trim``).

    A model of a million objects leaves hundreds of megabytes in the C
    allocator's free lists after it is deleted; without this the process keeps
    them as resident memory for the rest of the run.  A no-op elsewhere.
    """
    import ctypes

    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
