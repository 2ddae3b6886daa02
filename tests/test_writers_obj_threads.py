"""The .obj text made on threads: byte for byte that of one thread, in order, bounded, cancellable, atomic."""
from __future__ import annotations

import io
import threading

import numpy as np
import pytest

from nodes.writers import _text
from nodes.writers import mesh as mesh_writers
from nodes.writers.mesh import write_obj

# values that take every path of the formatter: signed zeros, the edges of the fast range (1e-27, 1e17), a 3-digit
# exponent (Python's formatting, and a row of its own when it is not the last field), 17 significant digits, powers
# of two and their neighbours, integers, trailing zeros, subnormals and the largest double
AWKWARD = np.array([-0.0, 0.0, 1e-300, -1e-300, 1e16, -1e16, 1e17, 99999999999999984.0, 1e-27, 9.99e-28, 0.1 + 0.2,
                    1.0000000000000002, 2.0**0.5, -123.45678901234568, 5e-324, 2.2250738585072014e-308,
                    1.7976931348623157e308, 2.0**-17, 2.0**53 + 2, 0.5, 1.25, 100.0, 0.00012, 1e-5,
                    np.nextafter(1.0, 0.0), np.nextafter(0.1, 1.0), 7.0, -3.0e200])


def _awkward_mesh(rows: int = 3000, seed: int = 11):
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((rows, 3)) * 10.0 ** rng.integers(-30, 30, (rows, 3))
    v.ravel()[rng.choice(v.size, 4 * AWKWARD.size, replace=False)] = np.tile(AWKWARD, 4)
    n = rng.standard_normal((rows, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[::7, 1] = -0.0
    n[5] = [1e-300, -1e-300, 1.0]  # a 3-digit exponent in the middle of a row
    t = rng.integers(0, rows, (2 * rows, 3))
    t[:3] = [[0, 9, 99], [999, 0, rows - 1], [rows - 1, rows - 2, rows - 3]]  # numbers of 1 to 4 digits in one block
    return v, t, n


def _obj(v, t, n, **kw) -> bytes:
    buf = io.BytesIO()
    write_obj(buf, v, t, n, comment="threads", **kw)
    return buf.getvalue()


@pytest.mark.parametrize("reverse", [False, True])
def test_threads_write_the_bytes_of_one_thread(monkeypatch, reverse):
    v, t, n = _awkward_mesh()
    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 257)  # many chunks, the last one short
    monkeypatch.setattr(_text, "_BLOCK", 40)  # several blocks a chunk
    one = _obj(v, t, n, threads=1, reverse=reverse)
    for threads in (2, 3, None):
        assert _obj(v, t, n, threads=threads, reverse=reverse) == one
    monkeypatch.setenv("HYPARFLOW_THREADS", "1")
    assert _obj(v, t, n, reverse=reverse) == one
    monkeypatch.undo()
    assert _obj(v, t, n, threads=2, reverse=reverse) == one  # the shipped chunk and block sizes, the same text
    # every value reads back bit for bit, the sign of zero included, and in order
    lines = one.decode("ascii").splitlines()
    back_v = np.array([ln.split()[1:] for ln in lines if ln.startswith("v ")], dtype=float)
    back_n = np.array([ln.split()[1:] for ln in lines if ln.startswith("vn ")], dtype=float)
    assert np.array_equal(back_v.view(np.int64), v.view(np.int64))
    assert np.array_equal(back_n.view(np.int64), (-n if reverse else n).view(np.int64))
    faces = np.array([[c.split("//")[0] for c in ln.split()[1:]] for ln in lines if ln.startswith("f ")], dtype=int)
    assert np.array_equal(faces - 1, t[:, [0, 2, 1]] if reverse else t)
    assert lines[1 + len(v)].split()[2] == ("0.0" if reverse else "-0.0")  # the first normal's y, a signed zero
    # negative control: another order of the chunks is another file
    assert _obj(v[::-1], t, n, threads=2, reverse=reverse) != one


def test_the_chunks_made_ahead_are_bounded_and_check_runs_between_them(monkeypatch):
    """At most twice as many chunks as threads wait to be written; check() is called on the writing thread."""
    v, t, n = _awkward_mesh(rows=2000)
    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 100)
    monkeypatch.setattr(_text, "_BLOCK", 10_000)  # one block a chunk: one write a chunk
    writes, ahead, callers = [], [], set()

    class Counting(io.BytesIO):
        def write(self, b):
            writes.append(len(b))
            return super().write(b)

    def check():
        callers.add(threading.current_thread().name)
        ahead.append(len(ahead) - (len(writes) - 1))  # chunks drawn before this one, less those written (not the #)

    buf = Counting()
    write_obj(buf, v, t, n, comment="c", check=check, threads=2)
    chunks = 2 * 20 + 40
    assert len(ahead) == chunks and len(writes) == chunks + 1
    assert max(ahead) <= 2 * 2 and callers == {threading.current_thread().name}
    assert buf.getvalue() == _obj(v, t, n, threads=1).replace(b"# threads", b"# c")


def test_a_cancelled_write_stops_between_chunks_and_leaves_no_file(tmp_path, monkeypatch):
    from nodes.export import write_file

    v, t, n = _awkward_mesh(rows=2000)
    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 100)
    calls, started = [], []
    real_blocks = mesh_writers.float_row_blocks

    def blocks(prefix, values):
        started.append(len(values))
        return real_blocks(prefix, values)

    monkeypatch.setattr(mesh_writers, "float_row_blocks", blocks)

    class Cancelled(Exception):
        pass

    def check():
        calls.append(1)
        if len(calls) == 6:
            raise Cancelled("stop")

    with pytest.raises(Cancelled):
        write_file(tmp_path / "m.obj", ".obj", v, t, n, check=check, threads=2)
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary
    assert len(calls) == 6 and 1 <= len(started) <= 5  # no chunk after the cancel is made (nor those still queued)
    # the pool is free again: the next write is whole and the same as one thread's
    assert _obj(v, t, n, threads=2) == _obj(v, t, n, threads=1)


def test_a_failing_chunk_is_the_callers_error_and_leaves_no_file(tmp_path, monkeypatch):
    from nodes.export import write_file

    v, t, n = _awkward_mesh(rows=2000)
    monkeypatch.setattr(mesh_writers, "CHUNK_ROWS", 100)
    real_blocks = mesh_writers.int_row_blocks

    def failing(prefix, values, **kw):
        if values.max() > 1500:
            raise MemoryError("no room for this chunk")
        return real_blocks(prefix, values, **kw)

    monkeypatch.setattr(mesh_writers, "int_row_blocks", failing)
    with pytest.raises(MemoryError, match="no room"):
        write_file(tmp_path / "m.obj", ".obj", v, t, n, threads=2)
    assert list(tmp_path.iterdir()) == []


def test_nan_is_refused_before_any_text_as_before():
    from graph_engine.node import NodeError
    from nodes.export import _mesh_arrays
    from nodes.types import Mesh

    v, t, n = _awkward_mesh(rows=50)
    v[17, 2] = np.nan
    with pytest.raises(NodeError, match="vertices: non-finite value at index 17"):
        _mesh_arrays(Mesh(v, t, n))
