"""Mesh indices in 32 bits: the kernel's triangles, and the mesh files written from them byte for byte as before."""
from __future__ import annotations

import hashlib
import io
import sys

import numpy as np
import pytest

from nodes.geometry import surface
from nodes.geometry.surface import bilinear_mesh, index_dtype
from nodes.writers.mesh import write_obj, write_ply, write_stl, write_vtp

WRITERS = (write_obj, write_ply, write_stl, write_vtp)

# sha256 (first 16 hex digits) of the files of _example(), written when the triangles were int64
HASHES = {
    ("write_obj", False): "7b456b589155664f", ("write_obj", True): "c8f84d292ed5dd09",
    ("write_ply", False): "349189a688978daf", ("write_ply", True): "b2bdc42d1f8b8125",
    ("write_stl", False): "6cc5313afc2dc40c", ("write_stl", True): "ef9a6f3d14dd9a4b",
    ("write_vtp", False): "c272bf915aa7817e", ("write_vtp", True): "eb78ea96ad182620",
}


def _example():
    i, j = np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 2, 7), indexing="ij")
    return bilinear_mesh(np.stack([i, j, i * j + 0.1 * np.sin(3 * i)], -1), 5)


def _written(write, V, T, N, **kw) -> bytes:
    buf = io.BytesIO()
    write(buf, V, T, None if write is write_stl else N, comment="c", **kw)
    return buf.getvalue()


def test_index_dtype_is_32_bit_below_2_to_the_31_vertices():
    assert index_dtype(16) is np.int32 and index_dtype(4_198_401) is np.int32  # the 257 x 257 flagship at k = 8
    assert index_dtype(2**31 - 1) is np.int32  # largest id 2^31 - 2
    assert index_dtype(2**31) is np.int64 and index_dtype(67_125_249 * 40) is np.int64


def test_triangles_are_int32_and_the_same_indices_as_int64(monkeypatch):
    V, T, N = _example()
    assert T.dtype == np.int32 and not T.flags.writeable
    monkeypatch.setattr(surface, "index_dtype", lambda count: np.int64)  # as for a mesh of 2^31 vertices or more
    monkeypatch.setattr(surface, "_TRIANGLES", type(surface._TRIANGLES)())
    T64 = surface._grid_triangles(*((9 - 1) * 5 + 1, (7 - 1) * 5 + 1))
    assert T64.dtype == np.int64 and np.array_equal(T64, T)


@pytest.mark.parametrize("write", WRITERS, ids=lambda w: w.__name__)
def test_mesh_files_are_byte_identical_to_the_int64_ones(write):
    V, T, N = _example()
    for flip in (False, True):
        t = T[:, [0, 2, 1]] if flip else T
        data = _written(write, V, t, N)
        assert data == _written(write, V, t.astype(np.int64), N)
        assert hashlib.sha256(data).hexdigest()[:16] == HASHES[(write.__name__, flip)]
    # negative control: another vertex order is another file
    assert hashlib.sha256(_written(write, V, T[:, [1, 2, 0]], N)).hexdigest()[:16] != HASHES[(write.__name__, False)]


@pytest.mark.parametrize("write", WRITERS, ids=lambda w: w.__name__)
def test_reverse_turns_the_surface_over_as_a_copy_of_faces_and_normals_would(write, monkeypatch):
    import nodes.writers.mesh as mesh_writers

    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 37)  # many chunks, one of them short
    V, T, N = _example()
    turned = _written(write, V, T, N, reverse=True)
    assert turned == _written(write, V, T[:, [0, 2, 1]], -N)
    assert turned != _written(write, V, T, N)
    Q = np.arange(12).reshape(3, 4)[:, [0, 1, 3, 2]]  # quads: (0, 1, 3, 2) turned is (0, 2, 3, 1)
    assert _written(write, V[:12], Q, N[:12], reverse=True) == _written(write, V[:12], Q[:, [0, 3, 2, 1]], -N[:12])


def test_obj_numbers_an_int32_index_at_its_limit_without_overflow():
    buf = io.BytesIO()
    write_obj(buf, np.zeros((3, 3)), np.array([[0, 1, 2**31 - 1]], dtype=np.int32))
    assert buf.getvalue().splitlines()[-1] == b"f 1 2 2147483648"


def test_export_mesh_keeps_the_shared_index():
    from nodes.export import _mesh_arrays
    from nodes.types import Mesh

    V, T, N = _example()
    v, t, n = _mesh_arrays(Mesh(V, T, N))
    assert t is T  # no 64-bit copy of the shared read-only index
    _, t16, _ = _mesh_arrays(Mesh(V, T.astype(np.int16), N))
    assert t16.dtype == np.int64 and np.array_equal(t16, T)


def test_an_obj_file_is_handed_to_the_disk_chunk_by_chunk_and_is_the_same(tmp_path, monkeypatch):
    """On a real file the writer starts the disk's writing after each chunk (``written_back``): the same bytes as into
    memory, where there is nothing to hand over."""
    from nodes.writers import mesh as mesh_writers

    assert mesh_writers.written_back(io.BytesIO()) is None
    V, T, N = _example()
    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 37)  # many chunks
    pushed = []
    real = mesh_writers.written_back

    def counting(file):
        push = real(file)
        if push is None:
            return None
        return lambda: (pushed.append(file.tell()), push())

    monkeypatch.setattr(mesh_writers, "written_back", counting)
    with open(tmp_path / "a.obj", "wb") as fh:
        write_obj(fh, V, T, N, comment="c")
    memory = _written(write_obj, V, T, N)
    assert (tmp_path / "a.obj").read_bytes() == memory
    chunks = -(-len(V) // 37) * 2 + -(-len(T) // 37)
    if sys.platform.startswith("linux"):
        assert len(pushed) == chunks - 3 + 1 and pushed == sorted(pushed) and pushed[-1] == len(memory)
