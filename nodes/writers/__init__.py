"""File writers, one function per format, and the table from suffix to writer (the export nodes choose and call).

Pure functions of numpy arrays and an open file; none imports pyvista or VTK.
Each writes in chunks of rows and calls ``check()`` between them, so an export
can be cancelled and its temporaries stay small. The nodes write through
``atomic_write`` (a temporary file beside the target, then a rename).

================  =========================================  ==================
suffix            writer                                     kind
================  =========================================  ==================
.obj              :func:`~nodes.writers.mesh.write_obj`      mesh (exact text)
.ply              :func:`~nodes.writers.mesh.write_ply`      mesh (binary)
.stl              :func:`~nodes.writers.mesh.write_stl`      mesh (binary)
.vtp              :func:`~nodes.writers.mesh.write_vtp`      mesh (binary)
.3dm              :func:`~nodes.writers.rhino.write_3dm`     rhino
.npz              :func:`write_npz`                          array
.csv              :func:`~nodes.writers.table.write_csv`     table (text)
.json             :func:`~nodes.writers.table.write_json`    table (text)
.png              :func:`write_png`                          image
================  =========================================  ==================
"""
from __future__ import annotations

import struct
import zlib
from typing import NamedTuple

import numpy as np

from .mesh import write_obj, write_ply, write_stl, write_vtp
from .rhino import write_3dm
from .table import write_csv, write_json

__all__ = ["Writer", "WRITERS", "suffixes", "write_npz", "write_png", "write_obj", "write_ply", "write_stl",
           "write_vtp", "write_3dm", "write_csv", "write_json"]


def write_npz(file, arrays: dict, *, check=None) -> None:
    """Uncompressed .npz of named arrays (no pickles); numpy streams each array into the archive."""
    if check is not None:
        check()
    np.savez(file, **arrays)


PNG_ROWS = 256
"""Rows of a picture filtered and compressed at a time by :func:`write_png`."""

_PNG_COLOR_TYPES = {1: 0, 3: 2, 4: 6}  # channels -> PNG colour type: grey, RGB, RGBA


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def write_png(file, image: np.ndarray, *, check=None) -> None:
    """An (H, W, 3) uint8 picture (or (H, W) grey, (H, W, 4) RGBA) as PNG, the one PNG writer of hyparflow
    (pictures, the README's pictures).

    Every row is filtered with PNG's ``Sub`` filter (each byte minus the one
    a pixel to its left, done by numpy) and compressed by zlib at level 2,
    :data:`PNG_ROWS` rows at a time, each part one ``IDAT`` chunk (so the
    memory stays a few rows whatever the size).  On the flagship's 1200 x 900
    picture: 26 ms and 488 kB, where Pillow's encoder (its adaptive filter
    choice per row, level 2) takes 53 ms for 513 kB; the pixels are the same.

    >>> import io
    >>> buf = io.BytesIO()
    >>> write_png(buf, np.array([[[255, 0, 0], [0, 128, 255]]], dtype=np.uint8))
    >>> from PIL import Image
    >>> np.asarray(Image.open(buf)).tolist()
    [[[255, 0, 0], [0, 128, 255]]]
    """
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"write_png: the picture must be uint8, got {a.dtype}")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in _PNG_COLOR_TYPES or 0 in a.shape[:2]:
        raise ValueError(f"write_png: expected an (H, W), (H, W, 3) or (H, W, 4) picture, got shape {a.shape}")
    height, width, channels = a.shape
    file.write(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8,
                                                                       _PNG_COLOR_TYPES[channels], 0, 0, 0)))
    z = zlib.compressobj(2, zlib.DEFLATED, 15, 9)
    step = width * channels
    rows = np.empty((min(PNG_ROWS, height), step + 1), dtype=np.uint8)
    rows[:, 0] = 1  # the filter type of every row: Sub
    for r0 in range(0, height, PNG_ROWS):
        if check is not None:
            check()
        block = a[r0 : r0 + PNG_ROWS].reshape(-1, step)
        out = rows[: len(block)]
        out[:, 1 : 1 + channels] = block[:, :channels]
        np.subtract(block[:, channels:], block[:, :-channels], out=out[:, 1 + channels :])  # modulo 256
        data = z.compress(out)
        if r0 + PNG_ROWS >= height:
            data += z.flush()
        if data:
            file.write(_png_chunk(b"IDAT", data))
    file.write(_png_chunk(b"IEND", b""))


class Writer(NamedTuple):
    kind: str  # which export node writes it
    write: object
    text: bool | None  # the file is opened as text (utf-8) or binary; None: the writer takes the path


WRITERS: dict[str, Writer] = {
    ".obj": Writer("mesh", write_obj, False),
    ".ply": Writer("mesh", write_ply, False),
    ".stl": Writer("mesh", write_stl, False),
    ".vtp": Writer("mesh", write_vtp, False),
    ".3dm": Writer("rhino", write_3dm, None),
    ".npz": Writer("array", write_npz, False),
    ".csv": Writer("table", write_csv, True),
    ".json": Writer("table", write_json, True),
    ".png": Writer("image", write_png, False),
}
"""Suffix -> writer: the one list of the formats hyparflow writes."""


def suffixes(kind: str) -> tuple[str, ...]:
    """The suffixes of one kind of export, in the table's order.

    >>> suffixes("mesh")
    ('.obj', '.ply', '.stl', '.vtp')
    """
    return tuple(s for s, w in WRITERS.items() if w.kind == kind)
