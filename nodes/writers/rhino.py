"""Rhino models (.3dm): the model of a net of bilinear patches, and the openNURBS chunks rhino3dm cannot set.

The model's layers: one parent layer named after the graph's title (see
:func:`layer_name`) with the sublayers ``patches``, ``net``, ``rulings``,
``curves`` (with extra lines) and ``target`` (with a target mesh).  Each
patch P_ij is an exact degree-(1, 1) NURBS surface named ``P i-j``, in the
group ``P i`` of its patch row, carrying the panel schedule as user text
(:data:`PATCH_KEYS`).  rhino3dm is imported by the functions that need it.
"""
from __future__ import annotations

import base64
import dataclasses
import functools
import logging
import pickle
import re
import signal
import struct
import traceback
import zlib
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .units import UNIT_SYSTEMS, unit_factor, unit_label

__all__ = ["RHINO_UNITS", "RHINO_MODES", "RULINGS_AS", "PATCH_KEYS", "Model3dm", "bilinear_nurbs", "ruling_names",
           "layer_name", "patch_id", "set_3dm_properties", "rhino_objects", "ruling_polylines", "ruling_polyline_names",
           "rhino_model", "write_3dm", "write_processes", "release_memory", "BATCH_OBJECTS",
           "PARALLEL_OBJECTS"]

#: Rhino unit system name -> (rhino3dm.UnitSystem member, model units per metre).
RHINO_UNITS = {name: (member, per_metre) for name, (member, _, per_metre) in UNIT_SYSTEMS.items()}

RHINO_MODES = ("patches", "mesh")
"""How the panels go into the model: one NURBS surface per patch, or one joined mesh of all the quads."""

RULINGS_AS = ("polylines", "lines")
"""How the rulings go into the model: joined across their strips into one polyline each (the default), or one
line per patch.  Within a conoidal strip the ruling s = c of patch P_ij ends on the edge it shares with P_i,j+1
exactly where the ruling s = c of P_i,j+1 begins (both are f_i,j+1 + c (f_i+1,j+1 - f_i,j+1): neighbouring
patches share their edge's parametrisation), so the lines of one parameter c form one polyline across the strip
whose segments are exactly the patches' rulings: (M-1) r + (N-1) r objects instead of 2 r (M-1)(N-1), a model
much smaller and quicker to write and to select in.  ``lines`` keeps a line per patch and ruling (to pick them
one by one)."""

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

    ``rulings``: the segments of :func:`nodes.geometry.surface.rulings`
    (``ruling_count`` of each family per patch), written as they are
    (``rulings_as="lines"``) or joined across their strips
    (``"polylines"``, :func:`ruling_polylines`).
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
    rulings_as: str = "polylines"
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


def ruling_polylines(segments: np.ndarray, M: int, N: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The rulings of :func:`nodes.geometry.surface.rulings` joined across their strips (see :data:`RULINGS_AS`).

    Returns ``(e2, e1)``: ``e2`` (M-1, count, N, 3), the polyline of the k-th
    e^2-ruling of patch row i through its patches j = 0 .. N-2 (the start of
    the first segment, then every segment's end); ``e1`` (N-1, count, M, 3),
    the k-th e^1-ruling of patch column j through i = 0 .. M-2.  Every
    vertex is a segment's end point, exactly; consecutive segments meet on
    the edge their patches share, which is checked bit for bit (segments that
    do not meet raise ValueError rather than be joined into other lines).

    >>> f = np.array([[[0, 0, 0], [0, 1, 0], [0, 2, 0]], [[1, 0, 0], [1, 1, 1], [1, 2, 0]]], float)
    >>> from nodes.geometry.surface import rulings
    >>> e2, e1 = ruling_polylines(rulings(f, 1), 2, 3, 1)
    >>> e2.shape, e1.shape, e2[0, 0].tolist()
    ((1, 1, 3, 3), (2, 1, 2, 3), [[0.5, 0.0, 0.0], [0.5, 1.0, 0.5], [0.5, 2.0, 0.0]])
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(2, M - 1, N - 1, count, 2, 3)
    if not (np.array_equal(seg[0, :, 1:, :, 0], seg[0, :, :-1, :, 1])
            and np.array_equal(seg[1, 1:, :, :, 0], seg[1, :-1, :, :, 1])):
        raise ValueError("rulings: the rulings of neighbouring patches do not meet exactly on their shared edge, "
                         "so they cannot be joined into polylines; write them as lines (rulings_as='lines')")
    e2 = np.concatenate([seg[0, :, :1, :, 0], seg[0, :, :, :, 1]], axis=1).transpose(0, 2, 1, 3)
    e1 = np.concatenate([seg[1, :1, :, :, 0], seg[1, :, :, :, 1]], axis=0).transpose(1, 2, 0, 3)
    return e2, e1


def ruling_polyline_names(M: int, N: int, count: int) -> list[str]:
    """Names of the polylines of :func:`ruling_polylines`, in its order (``e2`` by patch row, then ``e1``).

    >>> ruling_polyline_names(3, 2, 1)
    ['ruling e2 row 0 0', 'ruling e2 row 1 0', 'ruling e1 column 0 0']
    """
    return [f"ruling e2 row {i} {k}" for i in range(M - 1) for k in range(count)] + \
        [f"ruling e1 column {j} {k}" for j in range(N - 1) for k in range(count)]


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
    path.write_bytes(_with_properties(data, notes=notes, file_name=file_name, what=repr(str(path))))


def _with_properties(data: bytes, *, notes: str | None = None, file_name: str | None = None,
                     what: str = "the archive") -> bytes:
    """The .3dm archive ``data`` with its notes and saved file name set (:func:`set_3dm_properties`)."""
    if int(data[24:32]) < 50:
        raise OSError(f"{what}: 3dm archive version {int(data[24:32])} is older than 5")
    top = _3dm_chunks(data, 32, len(data))
    out = [data[:32]]
    for tc, a, b in top:
        if tc == _TCODE_PROPERTIES_TABLE:
            records = []
            chunks = _3dm_chunks(data, a + 12, b)
            named = any(rtc == _TCODE_PROPERTIES_AS_FILE_NAME for rtc, _, _ in chunks)
            for k, (rtc, ra, rb) in enumerate(chunks):
                if rtc == _TCODE_PROPERTIES_NOTES and notes is not None:
                    continue
                if rtc == _TCODE_PROPERTIES_AS_FILE_NAME and file_name is not None:
                    records.append(_3dm_crc_record(rtc, _3dm_string(file_name)))
                    continue
                if k == 1 and not named and file_name is not None:  # after the openNURBS version, as Rhino has it
                    records.append(_3dm_crc_record(_TCODE_PROPERTIES_AS_FILE_NAME, _3dm_string(file_name)))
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
    return b"".join(out)


def rhino_objects(M: int, N: int, rulings: int, extra_lines: int = 0, mode: str = "patches",
                  target: bool = False, rulings_as: str = "polylines") -> int:
    """The number of objects a model of an M x N net holds: panels, net polylines, rulings, extra curves, target.

    >>> rhino_objects(17, 17, 2), rhino_objects(17, 17, 2, rulings_as="lines")
    (354, 1314)
    """
    panels = (M - 1) * (N - 1) if mode == "patches" else 1
    ruled = rulings * (M - 1 + N - 1) if rulings_as == "polylines" else 2 * rulings * (M - 1) * (N - 1)
    return panels + M + N + ruled + extra_lines + int(target)


BATCH_OBJECTS = 16384
"""Objects per part of a streamed .3dm (:func:`write_3dm`), at most: a part's model is built, encoded, its records
appended to the file and freed, so a model of millions of objects needs the memory of a few parts (about 2.5 KB an
object in rhino3dm, and its encoded records: about 1.5 KB a patch with its user text), in this process or in each
worker process with two parts asked of it at a time."""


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


def _row_texts(content: Model3dm, i: int) -> list[tuple[str, ...]]:
    """The user text values that change from patch to patch of row i, in :data:`PATCH_KEYS` order but ``i`` and
    ``units`` (the same for the whole row): (id, j, area, twist, warp, ruling_angle, axis) per patch."""
    N = content.net.shape[1]
    names = [f"P {i}-{j}" for j in range(N - 1)]
    js = [str(j) for j in range(N - 1)]
    if content.schedule is None:
        return list(zip(names, js))
    n = N - 1
    t = content.schedule
    rows = slice(i * n, i * n + n)
    area = (np.asarray(t["area"][rows], dtype=np.float64) * unit_factor("m^2", content.units)).tolist()
    angle = np.degrees(np.asarray(t["ruling_angle"][rows], dtype=np.float64)).tolist()
    axis = np.asarray(t["axis"][rows], dtype=np.float64)
    axis = np.where(np.isfinite(axis), axis, 0.0).tolist()
    return list(zip(names, js, map(repr, area), map(repr, np.asarray(t["twist"][rows], dtype=np.float64).tolist()),
                    map(repr, np.asarray(t["warp"][rows], dtype=np.float64).tolist()), map(repr, angle),
                    [f"{x!r},{y!r},{z!r}" for x, y, z in axis]))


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


def _unit_patch(rhino3dm):
    """A degree-(1, 1) NURBS surface on [0, 1]^2 with two control points each way: what every patch copies."""
    srf = rhino3dm.NurbsSurface.Create(3, False, 2, 2, 2, 2)
    for knots in (srf.KnotsU, srf.KnotsV):
        knots[0] = 0.0
        knots[1] = 1.0
    return srf


def _add_patch_rows(rhino3dm, model, per_layer: dict, content: Model3dm, i0: int, i1: int, check) -> int:
    """Add the patches of rows i0 .. i1-1 to ``model`` (each in the group of its row, with its user text).

    Only what rhino3dm needs is done per patch: a copy of the unit patch, its
    four control points, the name and the seven user strings that change
    (``i`` and ``units`` are set once per row, on the row's attributes, in the
    order of :data:`PATCH_KEYS`); the strings are made a row at a time, the
    control points (x, y, z, 1) of the part's net rows at once.
    """
    net = content.net[i0 : i1 + 1] * content.scale
    rows = np.concatenate([net, np.ones(net.shape[:2] + (1,))], axis=2).tolist()
    P4 = rhino3dm.Point4d
    unit = _unit_patch(rhino3dm)
    copy = unit.Duplicate
    add = model.Objects.AddSurface
    layer = per_layer["patches"].LayerIndex
    units = _units_text(content.units)
    flip = content.flip
    n = 0
    for i in range(i0, i1):
        if check is not None:
            check()
        attributes = rhino3dm.ObjectAttributes()
        attributes.LayerIndex = layer
        attributes.AddToGroup(i)
        texts = _row_texts(content, i)
        set_text = attributes.SetUserString
        keys = PATCH_KEYS if content.schedule is not None else ("id", "i", "j", "units")
        first = dict(zip((k for k in keys if k not in ("i", "units")), texts[0]), i=str(i), units=units)
        for key in keys:  # the order of the keys in the file
            set_text(key, first[key])
        varying = [k for k in keys if k not in ("i", "units")]
        r0, r1 = rows[i - i0], rows[i - i0 + 1]
        for j, values in enumerate(texts):
            if flip:  # u along the net's j: the same surface, facing the other way
                a, b, c, d = r0[j], r0[j + 1], r1[j], r1[j + 1]
            else:
                a, b, c, d = r0[j], r1[j], r0[j + 1], r1[j + 1]
            srf = copy()
            pts = srf.Points
            pts[0, 0] = P4(*a)
            pts[1, 0] = P4(*b)
            pts[0, 1] = P4(*c)
            pts[1, 1] = P4(*d)
            attributes.Name = values[0]
            for key, value in zip(varying, values):
                set_text(key, value)
            add(srf, attributes)
        n += len(texts)
    return n


def _object_runs(rhino3dm, content: Model3dm, check) -> list[tuple[int, Callable[[int, int], Iterator]]]:
    """The model's objects after its patches as runs ``(count, objects(lo, hi))``, in order (see :func:`_objects`).

    ``objects(lo, hi)`` yields the run's objects lo .. hi-1 and makes only those.
    """
    scale = content.scale
    fs = content.net * scale
    M, N = fs.shape[:2]
    P = rhino3dm.Point3d
    runs: list[tuple[int, Callable[[int, int], Iterator]]] = []
    if content.mode == "mesh":
        def joined(lo, hi):
            def quads():
                for i in range(M - 1):
                    a = np.arange(i * N, i * N + N - 1)
                    q = np.stack([a, a + N, a + N + 1, a + 1], axis=1)
                    yield (q[:, [0, 3, 2, 1]] if content.flip else q).tolist()

            yield ("AddMesh", "patches", "panels", _mesh(rhino3dm, fs.reshape(-1, 3), quads(), check), -1,
                   (("units", _units_text(content.units)),))

        runs.append((1, joined))

    def net_rows(lo, hi):
        for i in range(lo, hi):
            yield "AddCurve", "net", f"row {i}", rhino3dm.PolylineCurve([P(*p) for p in fs[i].tolist()]), -1, ()

    def net_columns(lo, hi):
        for j in range(lo, hi):
            yield "AddCurve", "net", f"column {j}", rhino3dm.PolylineCurve([P(*p) for p in fs[:, j].tolist()]), -1, ()

    runs += [(M, net_rows), (N, net_columns)]
    count = content.ruling_count
    segments, extra_lines, mesh = content.rulings, content.lines, content.target
    if segments is not None and count:
        if content.rulings_as == "polylines":
            def polylines(lo, hi):
                e2, e1 = ruling_polylines(segments, M, N, count)
                lines = [*e2.reshape(-1, N, 3), *e1.reshape(-1, M, 3)]
                names = ruling_polyline_names(M, N, count)
                for k in range(lo, hi):
                    points = (lines[k] * scale).tolist()
                    yield "AddCurve", "rulings", names[k], rhino3dm.PolylineCurve([P(*p) for p in points]), -1, ()

            runs.append((count * (M - 1 + N - 1), polylines))
        else:
            def ruling_lines(lo, hi):
                per_family = (M - 1) * (N - 1) * count
                names = (f"ruling {('e2', 'e1')[k // per_family]} {k % per_family // ((N - 1) * count)},"
                         f"{k % ((N - 1) * count) // count} {k % count}" for k in range(lo, hi))
                yield from _line_objects(rhino3dm, "rulings", np.asarray(segments[lo:hi]) * scale, names,
                                         check)

            runs.append((2 * count * (M - 1) * (N - 1), ruling_lines))
    if extra_lines is not None:
        def extra(lo, hi):
            names = (f"{content.lines_name} {k}" for k in range(lo, hi))
            yield from _line_objects(rhino3dm, "curves", np.asarray(extra_lines[lo:hi]) * scale, names, check)

        runs.append((len(extra_lines), extra))
    if mesh is not None:
        def target(lo, hi):
            vertices, faces = mesh
            faces = np.asarray(faces)
            blocks = (faces[a : a + 65536].tolist() for a in range(0, len(faces), 65536))
            yield "AddMesh", "target", "target", _mesh(rhino3dm, vertices * scale, blocks, check), -1, ()

        runs.append((1, target))
    return runs


def _objects(rhino3dm, content: Model3dm, check, lo: int = 0, hi: int | None = None):
    """(add method, layer, name, geometry, group, user text) of the model's objects lo .. hi-1 after its patches.

    In order: the joined mesh (``mode="mesh"``; the patches themselves, ``mode="patches"``, are added by
    :func:`_add_patch_rows`), the net's rows and columns, the rulings, the extra lines, the target mesh.  Only
    the objects asked for are made.
    """
    start = 0
    for count, objects in _object_runs(rhino3dm, content, check):
        a, b = max(lo, start), min(start + count, count + start if hi is None else hi)
        if a < b:
            yield from objects(a - start, b - start)
        start += count


def _line_objects(rhino3dm, layer: str, segments: np.ndarray, names, check):
    P, line = rhino3dm.Point3d, rhino3dm.LineCurve
    for k, ((a, b), name) in enumerate(zip(segments.tolist(), names)):
        if check is not None and k % 65536 == 0:
            check()
        yield "AddCurve", layer, name, line(P(*a), P(*b)), -1, ()


def _fill(rhino3dm, model, per_layer: dict, objects) -> int:
    """Add the objects of the stream ``objects`` (of :func:`_objects`) to ``model``; the number added."""
    table = model.Objects
    adders = {"AddSurface": table.AddSurface, "AddCurve": table.AddCurve, "AddMesh": table.AddMesh}
    n = 0
    for method, layer, name, geometry, _group, text in objects:
        attributes = per_layer[layer]
        attributes.Name = name
        for key, value in text:
            attributes.SetUserString(key, value)
        adders[method](geometry, attributes)
        n += 1
    return n


def _total_objects(content: Model3dm) -> int:
    """The number of objects of ``content``'s model (:func:`rhino_objects`)."""
    M, N = content.net.shape[:2]
    ruled = content.rulings is not None and content.ruling_count > 0
    return rhino_objects(M, N, content.ruling_count if ruled else 0, 0 if content.lines is None else len(content.lines),
                         content.mode, content.target is not None, content.rulings_as)


def _rest_objects(content: Model3dm) -> int:
    """The number of objects of :func:`_objects` (every object but the patches of ``mode="patches"``)."""
    M, N = content.net.shape[:2]
    return _total_objects(content) - ((M - 1) * (N - 1) if content.mode == "patches" else 0)


def _plan(content: Model3dm, batch: int) -> list[tuple[str, int, int]]:
    """The parts of the model, in order: ``("rows", i0, i1)``, the patches of rows i0 .. i1-1 (whole rows of at
    most ``batch`` patches, at least one row), then ``("objects", a, b)``, the objects a .. b-1 of :func:`_objects`
    (at most ``batch``)."""
    M, N = content.net.shape[:2]
    parts = []
    if content.mode == "patches":
        per = max(1, batch // (N - 1))
        parts += [("rows", i0, min(i0 + per, M - 1)) for i0 in range(0, M - 1, per)]
    rest = _rest_objects(content)
    parts += [("objects", a, min(a + batch, rest)) for a in range(0, rest, batch)]
    return parts


def _fill_part(rhino3dm, content: Model3dm, part: tuple[str, int, int], check, model, per_layer: dict) -> int:
    kind, a, b = part
    if kind == "rows":
        return _add_patch_rows(rhino3dm, model, per_layer, content, a, b, check)
    return _fill(rhino3dm, model, per_layer, _objects(rhino3dm, content, check, a, b))


def _parts(rhino3dm, content: Model3dm, check, batch: int | None = None):
    """The model's objects as parts of at most ``batch`` (:data:`BATCH_OBJECTS`): ``fill(model, per_layer) -> n``.

    Patches go by whole rows (a row's attributes are made once); the other objects follow in the order of
    :func:`_objects`.  The parts are independent: each makes only its own objects.
    """
    for part in _plan(content, BATCH_OBJECTS if batch is None else batch):
        yield functools.partial(_fill_part, rhino3dm, content, part, check)


def rhino_model(content: Model3dm, *, check=None):
    """The whole rhino3dm ``File3dm`` of ``content``, in memory (:func:`write_3dm` streams it to a file instead).

    Layers (under the parent named after the title): ``patches`` (one
    degree-(1, 1) NURBS surface per patch, ``P i-j``, in the group ``P i``,
    with the user text :data:`PATCH_KEYS`; or with ``mode="mesh"`` one joined
    mesh ``panels`` of all the quads), ``net`` (``row i``, ``column j``
    polylines), ``rulings`` (polylines ``ruling e2 row i k``, ``ruling e1
    column j k``, or lines ``ruling e2 i,j k``: :data:`RULINGS_AS`),
    ``curves`` and ``target``.  ``check()`` is called between rows of patches.

    rhino3dm builds every object through its Python binding (a patch takes a
    copy of the unit patch, its four control points, its name and seven user
    strings, one call each); the strings are formatted a row at a time.
    rhino3dm (8.x) has no way to join surfaces into a polysurface (no
    ``Brep.Join``/``JoinBreps``, nor the edge and trim tables to build one),
    so the joined alternative is the mesh.
    """
    import rhino3dm

    model, per_layer = _new_model(rhino3dm, content)
    for fill in _parts(rhino3dm, content, check):
        fill(model, per_layer)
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


def _encoded(rhino3dm, model, version: int) -> bytes:
    """The bytes of ``model`` as a .3dm archive of ``version``, made in memory.

    ``File3dm.Write`` writes through a C file that openNURBS seeks back in
    to fill in every chunk's length (a flush and a system call each, several
    per object: a third of the export's time); ``Encode`` writes the same
    archive into a memory buffer (openNURBS's ``ON_Write3dmBufferArchive``),
    returned base64-encoded.
    """
    options = rhino3dm.File3dmWriteOptions()
    options.Version = version
    return base64.b64decode(model.Encode(options))


def _part_records(rhino3dm, content: Model3dm, part: tuple[str, int, int], version: int, check):
    """``(archive, a, b)``: the part's model encoded, its object records ``archive[a:b]``."""
    model, per_layer = _new_model(rhino3dm, content)
    _fill_part(rhino3dm, content, part, check, model, per_layer)
    data = _encoded(rhino3dm, model, version)
    del model, per_layer
    _, _, a, b = _object_records(data)
    return data, a, b


PARALLEL_OBJECTS = 8192
"""Objects from which :func:`write_3dm` builds the parts of a model in worker processes (with two CPUs or more).
Starting them costs about 0.7 s (the fork server's start, then a few hundredths of a second a worker, the model's
arrays sent to each); a part costs about 0.2 ms of CPU a patch, so on an idle two-CPU machine the second CPU saves
as much from about 6,000 objects on.  On a busy machine the workers gain less (they share the CPUs the other
processes use), hence the margin."""

_PARTS_PER_WORKER = 8  # parts of a parallel write per worker: the last ends the write sooner, each needs less memory
_MIN_PART_OBJECTS = 2048  # a part smaller than this costs more in its own model's layers and groups than it gains
_IN_FLIGHT = 2  # parts asked of a worker at once: the next is ready when the parent has taken the last
_SCHEDULE_KEYS = ("area", "twist", "warp", "ruling_angle", "axis")


def write_processes(content: Model3dm, processes: int | None = None) -> int:
    """How many worker processes :func:`write_3dm` builds the parts of ``content`` in (0: in this process).

    ``processes=None``: as many as the CPUs this process may run on
    (:func:`nodes.geometry._threads.thread_count`, so ``HYPARFLOW_THREADS=1``,
    as in a sweep's workers, keeps the write in the process), none for a model
    of fewer than :data:`PARALLEL_OBJECTS` objects; never more than the parts,
    and none in a daemonic process (which may not start processes).

    >>> f = np.zeros((9, 9, 3))
    >>> write_processes(Model3dm(f)), write_processes(Model3dm(f), processes=2)
    (0, 2)
    """
    import multiprocessing

    if processes is not None and (isinstance(processes, bool) or not isinstance(processes, int) or processes < 0):
        raise ValueError(f"write_3dm: processes={processes!r}: not a whole number of processes (0 or more)")
    if multiprocessing.current_process().daemon:
        return 0
    if processes is None:
        from nodes.geometry._threads import thread_count

        processes = thread_count() if _total_objects(content) >= PARALLEL_OBJECTS else 0
        if processes < 2:
            return 0
    if processes == 0:
        return 0
    return min(processes, len(_plan(content, _part_size(content, processes))))


def _part_size(content: Model3dm, workers: int) -> int:
    """Objects per part of a write in ``workers`` processes: about :data:`_PARTS_PER_WORKER` parts each, at most
    :data:`BATCH_OBJECTS` (the memory of a part), at least :data:`_MIN_PART_OBJECTS`."""
    if workers <= 0:
        return BATCH_OBJECTS
    objects = _total_objects(content)
    return min(BATCH_OBJECTS, max(_MIN_PART_OBJECTS, -(-objects // (_PARTS_PER_WORKER * workers))))


def _worker_content(content: Model3dm, curves: bool) -> Model3dm:
    """``content`` as a worker needs it: the schedule's columns of the user text only, as arrays; without
    ``curves``, for a worker that builds only patches, no rulings and empty extra lines and target (whose layers
    every part has)."""
    schedule = None if content.schedule is None else {k: np.asarray(content.schedule[k]) for k in _SCHEDULE_KEYS}
    if curves:
        return dataclasses.replace(content, schedule=schedule)
    return dataclasses.replace(content, schedule=schedule, rulings=None,
                               lines=None if content.lines is None else np.zeros((0, 2, 3)),
                               target=None if content.target is None else (np.zeros((0, 3)), np.zeros((0, 3), int)))


def _part_worker(conn, content: Model3dm, version: int) -> None:
    """A worker process of :func:`write_3dm`: builds and encodes the parts it is sent, sends their object records.

    Messages out: ``("ready",)`` once started; then for each ``(k, part)`` in, ``("part", k)`` and the records'
    bytes, or ``("error", k, exception, traceback)``.  ``None`` in stops it; Ctrl-C is ignored (the parent stops
    the workers).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import rhino3dm

    conn.send(("ready",))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if task is None:
            return
        k, part = task
        try:
            data, a, b = _part_records(rhino3dm, content, part, version, None)
        except BaseException as exc:  # noqa: BLE001 -- every failure goes to the parent, with its message
            conn.send(("error", k, _portable(exc), traceback.format_exc()))
            return
        conn.send(("part", k))
        conn.send_bytes(data, a, b - a)
        del data
        release_memory()


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RuntimeError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 -- any exception that does not pickle is described instead
        return RuntimeError(f"{type(exc).__name__}: {exc}")


class _Workers:
    """The worker processes of one :func:`write_3dm`, each sent the content once; parts asked for by index.

    When the objects after the patches (the net's polylines, the rulings, extra lines and target mesh) make one
    part, only the first worker is sent the rulings, extra lines and target, and builds that part: the others hold
    the net and the schedule, and build patches.
    """

    def __init__(self, content: Model3dm, version: int, count: int, parts: list):
        from graph_engine.sweep_schedulers import worker_context

        ctx = worker_context(["nodes.writers.rhino", "rhino3dm"])
        self.procs: list = []
        self.conns: list = []
        try:
            self.shared = sum(kind == "objects" for kind, _, _ in parts) > 1  # every worker builds every part
            for w in range(count):
                here, there = ctx.Pipe()
                curves = self.shared or w == 0
                proc = ctx.Process(target=_part_worker, args=(there, _worker_content(content, curves), version),
                                   name="hyparflow-3dm-part", daemon=True)
                proc.start()
                there.close()
                self.procs.append(proc)
                self.conns.append(here)
        except BaseException:
            self.stop()
            raise

    def ready(self, check) -> bool:
        """Wait until every worker has started (``check()`` called every tenth of a second); False if one could not.

        A worker that stops before it is ready never got to build anything (a script without the ``if __name__ ==
        "__main__"`` guard that workers started from a fork server need, no memory, ...): the write then goes on in
        this process, with a warning.
        """
        from multiprocessing.connection import wait

        from graph_engine.sweep_schedulers import exit_reason

        waiting = set(range(len(self.procs)))
        while waiting:
            if check is not None:
                check()
            for r in wait(self.conns + [p.sentinel for p in self.procs], timeout=0.1):
                w = next(w for w in range(len(self.procs)) if r in (self.conns[w], self.procs[w].sentinel))
                if w not in waiting:
                    continue
                try:
                    if self.conns[w].poll() and self.conns[w].recv() == ("ready",):
                        waiting.discard(w)
                        continue
                except (EOFError, OSError):
                    pass
                self.procs[w].join(1.0)
                logging.getLogger(__name__).warning(
                    "write_3dm: a worker process could not start (%s); the model is built in this process",
                    exit_reason(self.procs[w].exitcode))
                return False
        return True

    def stop(self) -> None:
        """Stop every worker (SIGTERM, then SIGKILL for one that does not go within a second) and wait for it."""
        for proc in self.procs:
            if proc.is_alive():
                proc.terminate()
        for proc in self.procs:
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self.conns:
            conn.close()
        self.procs, self.conns = [], []

    def records(self, parts: list, check):
        """The object records of ``parts``, in order: at most :data:`_IN_FLIGHT` parts asked of each worker at
        once, and no part asked for more than that many parts ahead of the one the caller takes next (but the one
        part of curves, asked for first).  ``check()`` is called at least every tenth of a second while the
        workers build."""
        from multiprocessing.connection import wait

        from graph_engine.sweep_schedulers import exit_reason

        total = len(parts)
        asked: list[deque] = [deque() for _ in self.procs]
        done: dict[int, bytes] = {}
        state = {"next": 0, "taken": 0}
        ahead = _IN_FLIGHT * len(self.procs)

        # the one part of curves (written last, and slower per object than patches) is asked for first
        early = {total - 1} if not self.shared and total > 1 else set()
        order = sorted(early) + [k for k in range(total) if k not in early]

        def feed() -> None:
            for _ in range(_IN_FLIGHT):
                for w, conn in enumerate(self.conns):
                    if state["next"] >= total:
                        return
                    k = order[state["next"]]
                    if (k in early or k < state["taken"] + ahead) and len(asked[w]) < _IN_FLIGHT \
                            and (w == 0 or self.shared or parts[k][0] == "rows"):
                        try:
                            conn.send((k, parts[k]))
                        except OSError as e:  # it ended (with an error it sent first, if it raised one)
                            raise lost(w) from e
                        asked[w].append(k)
                        state["next"] += 1

        def raised(message) -> BaseException:
            _, j, exc, trace = message
            exc.add_note(f"(in the worker process building part {j + 1} of {total} of the .3dm model)\n{trace}")
            return exc

        def lost(w: int) -> BaseException:
            """Why worker ``w`` is gone: the error it sent before it ended, if it raised one (the parts it built
            before are dropped), else that it stopped and how."""
            conn = self.conns[w]
            try:
                while conn.poll():
                    message = conn.recv()
                    if message[0] == "error":
                        return raised(message)
                    conn.recv_bytes()
            except (EOFError, OSError, ConnectionError):
                pass
            proc = self.procs[w]
            proc.join(1.0)
            k = asked[w][0] if asked[w] else state["taken"]
            return RuntimeError(f"the worker process building part {k + 1} of {total} of the .3dm model stopped "
                                f"({exit_reason(proc.exitcode)})")

        feed()
        by_object = {id(c): w for w, c in enumerate(self.conns)} | {id(p.sentinel): w for w, p in enumerate(self.procs)}
        while state["taken"] < total:
            k = state["taken"]
            if k in done:
                state["taken"] = k + 1
                yield done.pop(k)
                feed()
                continue
            if check is not None:
                check()
            ready = wait(self.conns + [p.sentinel for p in self.procs], timeout=0.1)
            for w in sorted({by_object[id(r)] for r in ready}):
                conn = self.conns[w]
                try:
                    if not conn.poll():
                        raise lost(w)
                    message = conn.recv()
                    if message[0] == "error":
                        raise raised(message)
                    done[message[1]] = conn.recv_bytes()
                except (EOFError, OSError, ConnectionError) as e:
                    raise lost(w) from e
                asked[w].popleft()
            feed()
        for conn in self.conns:
            conn.send(None)


def write_3dm(path, content: Model3dm, *, file_name: str | None = None, version: int = 7, check=None,
              processes: int | None = None) -> None:
    """Write the model of ``content`` (that of :func:`rhino_model`) to ``path``, with the notes and file name set.

    The model is streamed: the archive of an empty model with the layers and
    groups (its notes and file name set) is written up to its object table,
    then the objects are built in parts (each part a model of its own, with
    the same layers and groups, encoded in memory) and their records appended
    in order to the one object table, whose length is written last; then the
    rest of the first archive.  The parts are independent, so a model of
    :data:`PARALLEL_OBJECTS` objects or more is built in worker processes
    (``processes``, see :func:`write_processes`; rhino3dm holds Python's lock
    while it builds, so threads would not help): started from the fork server
    (never forked from a process that may run threads), each sent the
    content once, then parts by index, about eight parts per worker
    (``_PARTS_PER_WORKER``) of at most :data:`BATCH_OBJECTS`, at most two asked
    of a worker at once.  The
    file is the same, byte for byte but for the random ids openNURBS gives
    every layer, group and object, however it is split and wherever its
    parts are built.  The memory needed is that of a few parts, whatever the
    net's size.

    ``check()`` (cancellation) is called between parts and, while workers
    build, every tenth of a second; on any error, or an exception from
    ``check``, the workers are stopped, the file is removed and the error
    raised (a worker's with its message and traceback).
    """
    import rhino3dm

    path = Path(path)
    notes = content.title + (("\n\n" + content.description) if content.description else "")
    done = False
    workers = None
    try:
        count = write_processes(content, processes)
        parts = _plan(content, _part_size(content, count))
        if count:
            release_memory()  # what earlier work left in the allocator is not held while the workers run too
            try:
                workers = _Workers(content, version, count, parts)
            except OSError:  # no more processes here: the parts are built in this process
                workers = None
            if workers is not None and not workers.ready(check):
                workers.stop()
                workers = None
            if workers is None:
                parts = _plan(content, _part_size(content, 0))
        head = _with_properties(_encoded(rhino3dm, _new_model(rhino3dm, content)[0], version), notes=notes or None,
                                file_name=file_name)
        t0, t1, r0, r1 = _object_records(head)
        with open(path, "wb") as out:
            out.write(head[:t0])
            out.write(struct.pack("<Iq", _TCODE_OBJECT_TABLE, 0))  # the length, written when known
            out.write(head[r0:r1])
            if workers is not None:
                for records in workers.records(parts, check):
                    out.write(records)
                    del records
            else:
                for part in parts:
                    data, a, b = _part_records(rhino3dm, content, part, version, check)
                    out.write(memoryview(data)[a:b])
                    del data
                    release_memory()
            out.write(head[r1:t1])  # the end-of-table record
            length = out.tell() - (t0 + 12)
            for tc, a, b in _3dm_chunks(head, t1, len(head)):
                if tc == _TCODE_ENDOFFILE:
                    size = out.tell() + (b - a)
                    out.write(struct.pack("<IqQ", tc, 8, size) + head[a + 20 : b])
                else:
                    out.write(head[a:b])
            out.seek(t0 + 4)
            out.write(struct.pack("<q", length))
        done = True
    finally:
        if workers is not None:
            workers.stop()
        release_memory()
        if not done:  # a failed or cancelled write leaves no file behind
            path.unlink(missing_ok=True)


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
