"""Rhino models (.3dm): the model of a net of bilinear patches, and the openNURBS chunks rhino3dm cannot set.

rhino3dm is imported by the functions that need it.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

__all__ = ["RHINO_UNITS", "RHINO_MODES", "bilinear_nurbs", "ruling_names", "set_3dm_properties", "rhino_objects",
           "write_3dm"]

#: Rhino unit system name -> (rhino3dm.UnitSystem member, model units per metre).
RHINO_UNITS = {
    "meters": ("Meters", 1.0),
    "millimeters": ("Millimeters", 1000.0),
    "centimeters": ("Centimeters", 100.0),
    "feet": ("Feet", 1.0 / 0.3048),
    "inches": ("Inches", 1.0 / 0.0254),
}

RHINO_MODES = ("patches", "mesh")
"""How the panels go into the model: one NURBS surface per patch, or one joined mesh of all the quads."""


def bilinear_nurbs(rhino3dm, f00, f10, f01, f11):
    """The bilinear patch with corners f00, f10, f01, f11 as an exact degree-(1, 1) NURBS surface.

    Order 2 x 2, two control points per direction (the corners: point [a, b]
    is f_ab), knots (0, 1) in both directions, non-rational: it evaluates to
    (1-s)(1-t) f00 + s(1-t) f10 + (1-s)t f01 + st f11 on the domain [0, 1]^2.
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


def rhino_objects(M: int, N: int, rulings: int, extra_lines: int = 0, mode: str = "patches") -> int:
    """The number of objects a model of an M x N net holds: panels, net polylines, rulings and extra curves.

    >>> rhino_objects(17, 17, 2)
    2338
    """
    panels = (M - 1) * (N - 1) if mode == "patches" else 1
    return panels + M + N + 2 * rulings * (M - 1) * (N - 1) + extra_lines


def write_3dm(path, f: np.ndarray, *, scale: float, unit_name: str, rulings_segments=None, ruling_count: int = 0,
              extra=None, extra_name: str = "", title: str = "", description: str = "", file_name: str | None = None,
              mode: str = "patches", version: int = 7, check=None) -> None:
    """Write the model of the net ``f`` (coordinates in metres, scaled by ``scale``) to ``path``.

    Layers ``patches`` (one degree-(1, 1) NURBS surface per patch, ``patch i,j``,
    or with ``mode="mesh"`` one joined mesh ``panels`` of all the quads),
    ``net`` (``row i``, ``column j`` polylines), ``rulings`` and ``curves``.
    ``check()`` is called between rows of patches.
    """
    import rhino3dm

    M, N = f.shape[:2]
    fs = f * scale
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
    if mode == "mesh":
        mesh = rhino3dm.Mesh()
        vertices = mesh.Vertices
        for i in range(M):
            if check is not None:
                check()
            for x, y, z in fs[i].tolist():
                vertices.Add(x, y, z)
        faces = mesh.Faces
        for i in range(M - 1):
            if check is not None:
                check()
            for j in range(N - 1):
                a = i * N + j
                faces.AddFace(a, a + N, a + N + 1, a + 1)
        mesh.Normals.ComputeNormals()
        model.Objects.AddMesh(mesh, attrs("patches", "panels"))
    else:
        rows = fs.tolist()
        for i in range(M - 1):
            if check is not None:
                check()
            r0, r1 = rows[i], rows[i + 1]
            for j in range(N - 1):
                srf = bilinear_nurbs(rhino3dm, r0[j], r1[j], r0[j + 1], r1[j + 1])
                model.Objects.AddSurface(srf, attrs("patches", f"patch {i},{j}"))
    for i in range(M):
        model.Objects.AddCurve(rhino3dm.PolylineCurve([P(*p) for p in fs[i].tolist()]), attrs("net", f"row {i}"))
    for j in range(N):
        model.Objects.AddCurve(rhino3dm.PolylineCurve([P(*p) for p in fs[:, j].tolist()]), attrs("net", f"column {j}"))
    if rulings_segments is not None and ruling_count:
        seg = (rulings_segments * scale).tolist()
        for k, name in enumerate(ruling_names(M, N, ruling_count)):
            if check is not None and k % 65536 == 0:
                check()
            a, b = seg[k]
            model.Objects.AddCurve(rhino3dm.LineCurve(P(*a), P(*b)), attrs("rulings", name))
    if extra is not None:
        for k, (a, b) in enumerate((extra * scale).tolist()):
            model.Objects.AddCurve(rhino3dm.LineCurve(P(*a), P(*b)), attrs("curves", f"{extra_name} {k}"))
    notes = title + (("\n\n" + description) if description else "")
    if not model.Write(str(path), version):
        raise OSError(f"rhino3dm could not write a version {version} .3dm")
    set_3dm_properties(path, notes=notes or None, file_name=file_name)
