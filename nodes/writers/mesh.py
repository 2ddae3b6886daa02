"""Mesh files: Wavefront OBJ (exact text), binary PLY (float64), binary STL (float32), VTK XML PolyData (.vtp).

Pure numpy: no VTK. Every writer takes an open binary file and writes in
chunks of rows, so its temporaries stay a few megabytes whatever the mesh's
size, and calls ``check()`` between chunks (cancellation).  With
``reverse=True`` a writer turns the surface over as it goes (each face the
other way round, still starting at its first vertex; the normals negated), a
chunk at a time, instead of the caller copying the faces and normals.
"""
from __future__ import annotations

import ctypes
import io
import os
import struct
import sys

import numpy as np

from nodes.geometry._threads import map_ordered

from ._text import float_row_blocks, int_row_blocks

__all__ = ["write_obj", "write_ply", "ply_index_type", "write_stl", "write_vtp", "written_back", "CHUNK_ROWS"]

CHUNK_ROWS = 32_768
"""Vertices or faces per chunk (a few MB of text: the .obj's chunks on the threads and waiting to be written add
about 20 MB to the 257 x 257 flagship's peak)."""


def _chunks(n: int, check=None, rows: int | None = None, after=None):
    """(a, b) row ranges of ``rows`` (:data:`CHUNK_ROWS`); ``check()`` before each, ``after()`` after each but the
    last."""
    step = rows or CHUNK_ROWS
    for a in range(0, n, step):
        if a and after is not None:
            after()
        if check is not None:
            check()
        yield a, min(a + step, n)


_SYNC_FILE_RANGE_WRITE = 2


def _sync_file_range():
    """Linux's ``sync_file_range`` (through ctypes), or None elsewhere."""
    global _SYNC_RANGE
    if _SYNC_RANGE is None:
        _SYNC_RANGE = False
        if sys.platform.startswith("linux"):
            try:
                fn = ctypes.CDLL(None, use_errno=True).sync_file_range
            except (OSError, AttributeError):
                pass
            else:
                fn.argtypes = (ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint)
                fn.restype = ctypes.c_int
                _SYNC_RANGE = fn
    return _SYNC_RANGE or None


_SYNC_RANGE = None


def written_back(file):
    """A function that starts the disk's writing of what ``file`` holds so far and returns at once, or None.

    A large text file is formatted for seconds; its export is finished only
    when it is on the disk (the export nodes ``fsync`` it before the rename).
    Calling this function after each chunk hands the chunks written so far
    to the kernel's writeback (Linux's ``sync_file_range`` with
    ``SYNC_FILE_RANGE_WRITE``, which does not wait), so the disk writes
    while the next chunks are formatted and the final ``fsync`` finds little
    left.  None for a file without a descriptor (``io.BytesIO``), a pipe, or
    another system.
    """
    fn = _sync_file_range()
    if fn is None:
        return None
    try:
        fd = file.fileno()
        start = os.lseek(fd, 0, os.SEEK_CUR)
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return None
    done = [start]

    def push() -> None:
        file.flush()
        end = os.lseek(fd, 0, os.SEEK_CUR)
        if end > done[0]:
            fn(fd, done[0], end - done[0], _SYNC_FILE_RANGE_WRITE)  # a failure (e.g. not a regular file) is harmless
            done[0] = end

    return push


def _indices(faces) -> np.ndarray:
    """The face index array as it is when int32 or int64 (no copy of a mesh's shared index), else as int64."""
    f = np.asarray(faces)
    return f if f.dtype in (np.int32, np.int64) else f.astype(np.int64)


def _turned(faces: np.ndarray, reverse: bool) -> np.ndarray:
    """Faces (a chunk of rows) as they are, or the other way round, each still starting at its first vertex."""
    return faces[:, [0, *range(faces.shape[1] - 1, 0, -1)]] if reverse else faces


def _signed(normals: np.ndarray, reverse: bool) -> np.ndarray:
    return np.negative(normals, dtype=np.float64) if reverse else normals


def write_obj(file, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None,
              *, comment: str = "", reverse: bool = False, check=None, threads: int | None = None) -> None:
    """Write a Wavefront OBJ to a binary file: ``v`` lines, ``vn`` lines (if ``normals``) and 1-based ``f`` lines.

    Every coordinate is written exactly: reading the file back gives the same
    float64 values (17 significant digits, ``1.2345678901234567e-02``, trailing
    zeros dropped; see :mod:`nodes.writers._text`, which formats them with
    numpy, not one Python call per value).  Faces may
    be triangles or quads ((F, 3) or (F, 4) vertex indices); with normals every
    corner is ``v//vn`` (normal k belongs to vertex k).  The text is ASCII but
    for the comment (UTF-8), with Unix line ends.

    The text of each chunk of :data:`CHUNK_ROWS` rows is made on up to
    ``threads`` threads (:func:`nodes.geometry._threads.map_ordered`; by
    default ``HYPARFLOW_THREADS`` or the CPUs; numpy's loops run without the
    GIL) and written in order on the calling thread, which also calls
    ``check()`` before each chunk; at most twice as many chunks as threads are
    made ahead.  Every chunk's text is made by the same arithmetic whatever
    the thread, so the file is byte for byte that of ``threads=1``.

    Examples
    --------
    >>> import io
    >>> buf = io.BytesIO()
    >>> write_obj(buf, np.array([[0, 0, 0], [1, 0, 0], [0, 0.1, 0]]), np.array([[0, 1, 2]]))
    >>> print(buf.getvalue().decode().strip())
    v 0.0 0.0 0.0
    v 1.0 0.0 0.0
    v 0.0 1.0000000000000001e-01 0.0
    f 1 2 3
    """
    v = np.asarray(vertices, dtype=np.float64)
    faces = _indices(faces)
    n = None if normals is None else np.asarray(normals, dtype=np.float64)
    repeat = 2 if n is not None else 1
    sections = [("v", len(v))] + ([("vn", len(n))] if n is not None else []) + [("f", len(faces))]

    def parts():  # drawn on the calling thread, a few chunks ahead of the writing
        for kind, count in sections:
            for a, b in _chunks(count, check):
                yield kind, a, b

    def text(part: tuple[str, int, int]) -> tuple[bool, list[bytes]]:
        kind, a, b = part
        if kind == "v":
            blocks = float_row_blocks("v", v[a:b])
        elif kind == "vn":
            blocks = float_row_blocks("vn", _signed(n[a:b], reverse))
        else:
            one_based = np.add(_turned(faces[a:b], reverse), 1, dtype=np.int64)  # 64-bit: no overflow at 2^31 - 1
            blocks = int_row_blocks("f", one_based, repeat=repeat)
        return a > 0, list(blocks)

    push = written_back(file)
    if comment:
        file.write("".join(f"# {line}\n" for line in comment.splitlines()).encode("utf-8"))
    for later, blocks in map_ordered(text, parts(), threads=threads):
        if later and push is not None:  # the chunks before it, on to the disk
            push()
        for block in blocks:
            file.write(block)
    if push is not None:
        push()


def ply_index_type(count: int) -> tuple[str, str]:
    """The PLY type of the face indices of a mesh of ``count`` vertices: its name in the header and numpy code.

    >>> ply_index_type(3), ply_index_type(2**31), ply_index_type(2**31 + 1), ply_index_type(2**32)
    (('int', '<i4'), ('int', '<i4'), ('uint', '<u4'), ('uint', '<u4'))
    >>> ply_index_type(2**32 + 1)
    Traceback (most recent call last):
    ...
    ValueError: a PLY face index is at most 32 bits: a mesh of 4,294,967,297 vertices cannot be written as .ply
    """
    if count <= 2**31:
        return "int", "<i4"
    if count <= 2**32:
        return "uint", "<u4"
    raise ValueError(f"a PLY face index is at most 32 bits: a mesh of {count:,} vertices cannot be written as .ply")


def write_ply(file, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None, *, comment: str = "",
              reverse: bool = False, check=None) -> None:
    """Binary little-endian PLY: vertex x y z (and nx ny nz) as float64 ("double"), faces as uchar + int32 lists
    (uint32 from 2^31 vertices on; a mesh of more than 2^32 vertices cannot be a PLY and is refused).

    Examples
    --------
    >>> import io
    >>> buf = io.BytesIO()
    >>> write_ply(buf, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.1]]), np.array([[0, 1, 2]]))
    >>> buf.getvalue().split(b"end_header\\n")[0].decode().splitlines()[:4]
    ['ply', 'format binary_little_endian 1.0', 'element vertex 3', 'property double x']
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = _indices(faces)
    head = ["ply", "format binary_little_endian 1.0"]
    head += [f"comment {line}" for line in comment.splitlines()]
    head += [f"element vertex {len(v)}", "property double x", "property double y", "property double z"]
    if normals is not None:
        head += ["property double nx", "property double ny", "property double nz"]
    name, code = ply_index_type(len(v))
    head += [f"element face {len(f)}", f"property list uchar {name} vertex_indices", "end_header"]
    file.write(("\n".join(head) + "\n").encode("ascii", "replace"))
    cols = 6 if normals is not None else 3
    for a, b in _chunks(len(v), check):
        block = np.empty((b - a, cols), dtype="<f8")
        block[:, :3] = v[a:b]
        if normals is not None:
            block[:, 3:] = _signed(np.asarray(normals[a:b], dtype=np.float64), reverse)
        file.write(block.tobytes())
    k = f.shape[1]
    rec = np.dtype([("n", "u1"), ("idx", code, (k,))])
    for a, b in _chunks(len(f), check):
        block = np.empty(b - a, dtype=rec)
        block["n"] = k
        block["idx"] = _turned(f[a:b], reverse)
        file.write(block.tobytes())


def write_stl(file, vertices: np.ndarray, faces: np.ndarray, normals=None, *, comment: str = "", reverse: bool = False,
              check=None) -> None:
    """Binary STL (float32, as the format prescribes): triangles only; quads split along their first diagonal.

    Facet normals are those of the triangles (right-handed with the vertex order).

    Examples
    --------
    >>> import io
    >>> buf = io.BytesIO()
    >>> write_stl(buf, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    >>> len(buf.getvalue()), struct.unpack("<I", buf.getvalue()[80:84])[0]
    (134, 1)
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = _indices(faces)
    if f.shape[1] == 4:  # a net's quads (a copy of M N rows, small)
        f = _turned(f, reverse)
        f = np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
        reverse = False
    header = (comment.splitlines()[0] if comment else "hyparflow").encode("ascii", "replace")[:80].ljust(80, b" ")
    file.write(header + struct.pack("<I", len(f)))
    rec = np.dtype([("n", "<f4", (3,)), ("p", "<f4", (3, 3)), ("attr", "<u2")])
    for a, b in _chunks(len(f), check):
        tri = v[_turned(f[a:b], reverse)]  # (t, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        ln = np.linalg.norm(n, axis=1)
        n /= np.where(ln > 0, ln, 1.0)[:, None]
        block = np.zeros(b - a, dtype=rec)
        block["n"] = n
        block["p"] = tri
        file.write(block.tobytes())


def _vtp_array(name: str, a: np.ndarray, components: int, offset: int) -> tuple[str, int]:
    kind = {"f": "Float64", "i": "Int64", "u": "UInt64"}.get(a.dtype.kind, "Float64")
    comp = f' NumberOfComponents="{components}"' if components > 1 else ""
    tag = f'<DataArray type="{kind}" Name="{name}"{comp} format="appended" offset="{offset}"/>'
    return tag, offset + 8 + a.size * 8


def write_vtp(file, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None, *,
              scalars: dict | None = None, comment: str = "", reverse: bool = False, check=None) -> None:
    """VTK XML PolyData (.vtp, version 1.0, raw appended little-endian data, UInt64 headers): float64 points,
    the faces as polygons, the normals and per-vertex scalars as point data; ParaView and pyvista read it.

    Examples
    --------
    >>> import io
    >>> buf = io.BytesIO()
    >>> write_vtp(buf, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.1]]), np.array([[0, 1, 2]]))
    >>> b'NumberOfPolys="1"' in buf.getvalue()
    True
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = _indices(faces)  # written as Int64, a chunk at a time
    k = f.shape[1]
    same = (lambda rows: rows)
    point_data = []  # (name, values, components, what to do with a chunk of rows before it is written)
    if normals is not None:
        point_data.append(("Normals", np.ascontiguousarray(normals, dtype="<f8"), 3, lambda n: _signed(n, reverse)))
    for name, values in (scalars or {}).items():
        values = np.asarray(values)
        if values.shape[:1] == (len(v),) and values.dtype.kind in "fiub":
            values = np.ascontiguousarray(values, dtype="<f8" if values.dtype.kind == "f" else "<i8")
            point_data.append((str(name), values, int(np.prod(values.shape[1:], dtype=np.int64)) or 1, same))
    offsets = (np.arange(1, len(f) + 1, dtype="<i8") * k)
    arrays, tags, offset = [], {}, 0
    for group, name, a, comps, how in ([("point", *d) for d in point_data] + [("points", "Points", v, 3, same)]
                                       + [("polys", "connectivity", f, 1, lambda t: _turned(t, reverse)),
                                          ("polys", "offsets", offsets, 1, same)]):
        tag, nxt = _vtp_array(name, a, comps, offset)
        tags.setdefault(group, []).append(tag)
        arrays.append((a, how))
        offset = nxt
    normals_attr = ' Normals="Normals"' if normals is not None else ""
    xml = (
        '<?xml version="1.0"?>\n'
        + (f"<!-- {comment.replace('--', '- -')} -->\n" if comment else "")
        + '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        + "<PolyData>\n"
        + f'<Piece NumberOfPoints="{len(v)}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" '
        + f'NumberOfPolys="{len(f)}">\n'
        + f"<PointData{normals_attr}>\n" + "".join(t + "\n" for t in tags.get("point", [])) + "</PointData>\n"
        + "<Points>\n" + tags["points"][0] + "\n</Points>\n"
        + "<Polys>\n" + "".join(t + "\n" for t in tags["polys"]) + "</Polys>\n"
        + "</Piece>\n</PolyData>\n"
        + '<AppendedData encoding="raw">\n_'
    )
    file.write(xml.encode("utf-8"))
    for a, how in arrays:
        file.write(struct.pack("<Q", a.size * 8))
        rows = a.reshape(len(a), -1)
        for r0, r1 in _chunks(len(rows), check):
            file.write(np.ascontiguousarray(how(rows[r0:r1]), dtype="<i8" if a.dtype.kind in "iu" else "<f8").tobytes())
    file.write(b"\n</AppendedData>\n</VTKFile>\n")
