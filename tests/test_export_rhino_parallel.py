"""The .3dm writer's worker processes: the same bytes as in one process, errors and cancellation, no strays."""
from __future__ import annotations

import os
import signal
import struct

import numpy as np
import pytest

from nodes.geometry import bilinear_mesh, lelievre, panel_table, thomsen_type1
from nodes.geometry.surface import rulings
from nodes.writers import rhino as rh

rhino3dm = pytest.importorskip("rhino3dm")
pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="counts processes in /proc")


def _content(M=9, N=7, mode="patches", rulings_as="polylines", **kw):
    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=N))
    seg = np.asarray(rulings(f, 2)).reshape(-1, 2, 3)
    V, T, _ = bilinear_mesh(f, 2)
    base = dict(units="millimeters", rulings=seg, ruling_count=2, rulings_as=rulings_as, lines=seg[:5] + 1.0,
                title="Roof", description="two\nlines", mode=mode, flip=True, target=(V + 0.5, T),
                schedule=panel_table(f))
    return rh.Model3dm(f, **(base | kw))


def _ids(path) -> list[bytes]:
    """The ids openNURBS made for the file's layers, groups and objects (as the file holds them)."""
    model = rhino3dm.File3dm.Read(str(path))
    ids = [layer.Id for layer in model.Layers] + [g.Id for g in model.Groups] + [o.Attributes.Id for o in model.Objects]
    return [u.bytes_le for u in ids]


def _crc_ends(data: bytes) -> set[int]:
    """Where the chunks with a CRC (typecode bit 0x8000, not a short chunk) that could start at any byte would end.

    openNURBS ends such a chunk with the CRC32 of its own bytes (not those of the chunks nested in it).
    """
    n = len(data) - 12 - 32
    tc = np.ndarray((n,), dtype="<u4", buffer=data, offset=32, strides=(1,))
    length = np.ndarray((n,), dtype="<i8", buffer=data, offset=36, strides=(1,))
    end = np.arange(32, 32 + n) + 12 + length
    ok = ((tc & 0x8000) != 0) & ((tc & 0x80000000) == 0) & (length >= 4) & (end <= len(data))
    return set(end[ok].tolist())


def _timeless(data: bytes) -> bytes:
    """``data`` with the body of its revision history record (who wrote it, and when) zeroed."""
    for tc, a, b in rh._3dm_chunks(data, 32, len(data)):
        if tc == 0x10000014:  # the properties table
            for rtc, ra, rb in rh._3dm_chunks(data, a + 12, b):
                if rtc == 0x20008021:  # TCODE_PROPERTIES_REVISIONHISTORY
                    return data[: ra + 12] + bytes(rb - ra - 12) + data[rb:]
    raise AssertionError("no revision history")


def _same_bytes(a, b) -> bool:
    """Whether the files ``a`` and ``b`` are the same bytes but for the time they were written and their random ids.

    The revision history (its times) is zeroed; every id of a layer, group or object is replaced by its rank in
    its own file; a byte that still differs must be in a word that, in each file, is the CRC that ends a chunk (a
    CRC over bytes that held an id).
    """
    data = []
    for path in (a, b):
        raw = path.read_bytes()
        ids = _ids(path)
        assert len(set(ids)) == len(ids) and all(raw.count(u) >= 1 for u in ids)  # the ids are where we look
        norm = _timeless(raw)
        for rank, u in enumerate(ids):
            norm = norm.replace(u, struct.pack("<4I", 0xFFFFFFFF, 0, 0, rank))
        data.append((raw, norm))
    (ra, na), (rb, nb) = data
    if len(na) != len(nb):
        return False
    differ = np.flatnonzero(np.frombuffer(na, np.uint8) != np.frombuffer(nb, np.uint8)).tolist()
    ends = _crc_ends(ra) & _crc_ends(rb)
    return all(any(q + 4 in ends for q in range(p - 3, p + 1)) for p in differ)


def _descendants() -> dict[int, int]:
    """pid -> parent pid of every process descended from this one."""
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    out, todo = {}, [os.getpid()]
    while todo:
        p = todo.pop()
        for c, pp in parent.items():
            if pp == p:
                out[c] = pp
                todo.append(c)
    return out


def _workers() -> list[int]:
    """The processes this one's children started (the write's workers, children of the fork server)."""
    return sorted(c for c, p in _descendants().items() if p != os.getpid())


@pytest.mark.parametrize("mode, rulings_as", [("patches", "polylines"), ("mesh", "lines")])
def test_workers_write_the_same_bytes_as_one_process(tmp_path, monkeypatch, mode, rulings_as):
    content = _content(mode=mode, rulings_as=rulings_as)
    inline = tmp_path / "inline.3dm"
    rh.write_3dm(inline, content, file_name="roof.3dm", processes=0)
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 7)  # many parts, and rows split where the default does not
    for name, processes in (("split.3dm", 0), ("one.3dm", 1), ("two.3dm", 2)):
        rh.write_3dm(tmp_path / name, content, file_name="roof.3dm", processes=processes)
        assert _same_bytes(inline, tmp_path / name), name
    assert len(rh._plan(content, rh._part_size(content, 2))) > 4
    # the negative control: one coordinate one ulp away is another file
    net = content.net.copy()
    net[3, 2, 1] = np.nextafter(net[3, 2, 1], np.inf)
    rh.write_3dm(tmp_path / "other.3dm", rh.Model3dm(**{**content.__dict__, "net": net}), file_name="roof.3dm",
                 processes=2)
    assert not _same_bytes(inline, tmp_path / "other.3dm")
    assert _workers() == []


def test_patch_workers_without_the_curves_write_the_same_bytes(tmp_path, monkeypatch):
    content = _content(17, 17)
    inline = tmp_path / "inline.3dm"
    rh.write_3dm(inline, content, file_name="roof.3dm", processes=0)
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 128)
    monkeypatch.setattr(rh, "_MIN_PART_OBJECTS", 128)
    kinds = [kind for kind, _, _ in rh._plan(content, rh._part_size(content, 2))]
    assert kinds == ["rows", "rows", "objects"]  # one part of curves: the second worker gets no rulings
    rh.write_3dm(tmp_path / "two.3dm", content, file_name="roof.3dm", processes=2)
    assert _same_bytes(inline, tmp_path / "two.3dm")
    assert _workers() == []


def test_a_workers_error_reaches_the_caller_with_its_message_and_leaves_no_file(tmp_path, monkeypatch):
    content = _content()
    bent = content.rulings.copy()
    bent[1, 1, 2] += 1e-3  # the first ruling of patch (0, 0) no longer meets the one of patch (0, 1)
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 7)
    path = tmp_path / "x.3dm"
    with pytest.raises(ValueError, match="rulings of neighbouring patches do not meet exactly") as err:
        rh.write_3dm(path, rh.Model3dm(**{**content.__dict__, "rulings": bent}), processes=2)
    assert any("in the worker process building part" in note for note in err.value.__notes__)
    assert list(tmp_path.iterdir()) == [] and _workers() == []


def test_a_workers_error_wins_over_the_broken_pipe_of_the_next_part_sent_to_it(tmp_path, monkeypatch):
    """A worker that raised has sent its error and ended: the next part sent to it meets a closed pipe, and the
    caller gets the worker's error, not "the worker process ... stopped (exit code 0)". Each send after the first
    waits here, so that the worker has ended by then (the order one full run met by chance)."""
    import multiprocessing.connection as mpc
    import os
    import time

    content = _content()
    bent = content.rulings.copy()
    bent[1, 1, 2] += 1e-3
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 7)
    parent, send, sent = os.getpid(), mpc.Connection.send, []

    def slow_send(self, obj):
        if os.getpid() == parent and obj is not None:
            if sent:
                time.sleep(0.3)
            sent.append(obj)
        return send(self, obj)

    monkeypatch.setattr(mpc.Connection, "send", slow_send)
    with pytest.raises(ValueError, match="rulings of neighbouring patches do not meet exactly") as err:
        rh.write_3dm(tmp_path / "x.3dm", rh.Model3dm(**{**content.__dict__, "rulings": bent}), processes=2)
    assert any("in the worker process building part" in note for note in err.value.__notes__)
    assert list(tmp_path.iterdir()) == [] and _workers() == []


class Cancelled(Exception):
    pass


def test_cancelling_stops_the_workers_and_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 7)
    seen = []

    def check():
        workers = _workers()
        seen.append(workers)
        if len(seen) == 1:
            for pid in workers:
                os.kill(pid, signal.SIGINT)  # Ctrl-C goes to the parent; the workers ignore it
        if len(seen) == 3:
            raise Cancelled

    path = tmp_path / "x.3dm"
    with pytest.raises(Cancelled):
        rh.write_3dm(path, _content(17, 17), check=check, processes=2)
    assert len(seen[0]) == 2 and seen[2] == seen[0]  # the two workers ran, and lived through Ctrl-C
    assert list(tmp_path.iterdir()) == [] and _workers() == []


def test_a_worker_that_dies_is_an_error_naming_it(tmp_path, monkeypatch):
    monkeypatch.setattr(rh, "BATCH_OBJECTS", 7)
    killed: list[int] = []
    path = tmp_path / "x.3dm"

    def check():
        if path.exists() and not killed:  # the workers are ready: the file is open
            killed.append(_workers()[0])
            os.kill(killed[0], signal.SIGKILL)

    with pytest.raises(RuntimeError, match=r"worker process building part \d+ of \d+ of the .3dm model stopped "
                                           r"\(killed by SIGKILL\)"):
        rh.write_3dm(path, _content(17, 17), check=check, processes=2)
    assert list(tmp_path.iterdir()) == [] and _workers() == []


def test_how_many_workers(monkeypatch):
    small, large = _content(), _content(65, 129, rulings=None, ruling_count=0, lines=None, target=None)
    monkeypatch.delenv("HYPARFLOW_THREADS", raising=False)
    cpus = len(os.sched_getaffinity(0))
    assert rh.write_processes(small) == 0  # too small to pay for the workers' start
    assert rh.write_processes(large) == (min(cpus, len(rh._plan(large, rh._part_size(large, cpus)))) if cpus > 1 else 0)
    assert rh.write_processes(large, processes=0) == 0 and rh.write_processes(small, processes=3) == 2  # its two parts
    assert rh.write_processes(rh.Model3dm(np.zeros((3, 3, 3))), processes=8) == 2  # 4 patches, 6 curves: 2 parts
    monkeypatch.setenv("HYPARFLOW_THREADS", "1")  # as in a sweep's workers
    assert rh.write_processes(large) == 0
    with pytest.raises(ValueError, match="processes=-1"):
        rh.write_processes(small, processes=-1)
