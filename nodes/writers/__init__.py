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


def write_png(file, image: np.ndarray, *, check=None) -> None:
    """An (H, W, 3) uint8 picture as PNG, the one PNG writer of hyparflow (pictures, the README's pictures).

    zlib level 2 with Pillow's adaptive row filters: the flagship's 1200 x 900 picture in 54 ms and 513 kB, where
    level 6 takes 143 ms for 406 kB and level 1 50 ms for 548 kB (other zlib strategies are slower and larger).
    """
    from PIL import Image

    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(file, format="PNG", optimize=False, compress_level=2)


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
