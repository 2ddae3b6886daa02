"""The kernel's chunked passes on threads: every thread count gives the same bits, the first failure in row order,
and a raising ``check()`` stops the work with no thread still running it."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from same_bits import same_bits

from nodes.geometry import (
    _threads,
    _vec,
    analysis,
    bilinear_mesh,
    c1_defect,
    conoidal_defect,
    lelievre,
    panel_table,
    patch_area,
    smoothness,
    smoothness_fields,
    star_planarity,
    surface,
    thomsen_type1,
)
from nodes.geometry.errors import DegenerateError

STEPS = {
    "smoothness": smoothness,
    "fields": smoothness_fields,
    "star": star_planarity,
    "conoidal": conoidal_defect,
    "c1": c1_defect,
    "panels": panel_table,
    "area": patch_area,
    "mesh": lambda f: bilinear_mesh(f, 3),
}


@pytest.fixture(autouse=True)
def _panels_on_the_pool(monkeypatch):
    """panel_table ships on one thread (measured fastest); its chunks on the pool must still give the same bits."""
    monkeypatch.setattr(analysis, "PANEL_THREADS", None)


def _with_threads(monkeypatch, n: int, step, f):
    monkeypatch.setenv(_threads.THREADS_ENV, str(n))
    return step(f)


def _random_nets():
    rng = np.random.default_rng(23)
    smooth = lelievre(thomsen_type1(0.6, u_count=61, v_count=47))
    yield "smooth", smooth
    yield "rough", smooth + 1e-4 * rng.standard_normal(smooth.shape)
    i, j = np.meshgrid(np.arange(53.0), np.arange(38.0), indexing="ij")
    yield "random", np.stack([i, j, np.zeros_like(i)], axis=-1) + 0.3 * rng.standard_normal((53, 38, 3))


@pytest.mark.parametrize("chunk", [64, 700, 1 << 16])
def test_every_thread_count_gives_the_same_bits(monkeypatch, chunk):
    """Small chunks: many bands and chunks in flight on 2 and 3 threads, against everything on the calling thread."""
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    for name, f in _random_nets():
        for key, step in STEPS.items():
            one = _with_threads(monkeypatch, 1, step, f)
            for n in (2, 3):
                assert same_bits(_with_threads(monkeypatch, n, step, f), one), (name, key, n)


def test_the_work_does_run_on_the_pool(monkeypatch):
    """With two threads the bands and chunks are computed on the pool's threads (the equality above is not vacuous)."""
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 256)
    seen: set[str] = set()
    real = analysis.certify

    def spy(*args, **kwargs):
        seen.add(threading.current_thread().name)
        return real(*args, **kwargs)

    monkeypatch.setattr(analysis, "certify", spy)
    _with_threads(monkeypatch, 2, smoothness, lelievre(thomsen_type1(0.6, u_count=40, v_count=30)))
    assert seen and all(s.startswith("hyparflow-chunks") for s in seen)


def test_bands_hold_every_row_once():
    """The bands of the certificates (one row of halo) cover the rows in order, each band whole chunks."""
    for n_rows, length in ((1, 8), (17, 1 << 15), (2000, 8000), (37, 5000)):
        bands = list(_vec.row_bands(n_rows, length, halo=1))
        assert bands[0][0] == 0 and bands[-1][1] == n_rows
        assert all(b[1] == c[0] and b[0] < b[1] for b, c in zip(bands, bands[1:]))
        step = _vec.BAND_CHUNKS * _vec.chunk_rows(length)
        assert all(b - a + 1 == step for a, b in bands[1:-1])  # with the row before: whole chunks


def _zero_edge_net():
    f = lelievre(thomsen_type1(0.6, u_count=60, v_count=40))
    f[47, 11] = f[47, 12]  # a zero-length edge in a late chunk
    f[51, 3] = f[51, 4]  # and a later one
    return f


@pytest.mark.parametrize("step", [smoothness, panel_table, lambda f: bilinear_mesh(f, 2)])
def test_the_first_failure_in_row_order_reaches_the_caller(monkeypatch, step):
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 128)
    messages = []
    for n in (1, 2):
        monkeypatch.setenv(_threads.THREADS_ENV, str(n))
        with pytest.raises(DegenerateError) as e:
            step(_zero_edge_net())
        messages.append(str(e.value))
    assert messages[0] == messages[1] and "(47, 11)" in messages[0]


def test_the_first_collinear_star_of_all_bands_is_named(monkeypatch):
    """Two stars with collinear edges in different bands: the first is named on any number of threads."""
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 128)
    i, j = np.meshgrid(np.arange(40.0), np.arange(12.0), indexing="ij")
    f = np.stack([i, j, 0.125 * i * j], axis=-1)  # exact in binary: the folded edges below are exactly collinear
    for a, b in ((33, 5), (21, 7)):  # the edges across fold onto the row's line
        f[a - 1, b] = f[a, b] + 0.5 * (f[a, b - 1] - f[a, b])
        f[a + 1, b] = f[a, b] + 0.5 * (f[a, b + 1] - f[a, b])
    messages = []
    for n in (1, 2):
        monkeypatch.setenv(_threads.THREADS_ENV, str(n))
        with pytest.raises(DegenerateError, match="collinear") as e:
            star_planarity(f)
        messages.append(str(e.value))
    assert messages[0] == messages[1] and "(21, 7)" in messages[0]


class Stop(Exception):
    pass


@pytest.mark.parametrize("which", ["smoothness", "panels", "mesh"])
def test_a_check_raising_midway_stops_every_thread(monkeypatch, which):
    """The check raises on its 4th call: the error reaches the caller, and by then no chunk is still being computed
    on any thread (none starts afterwards either)."""
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 256)
    monkeypatch.setenv(_threads.THREADS_ENV, "2")
    running = {"now": 0, "after": 0}
    done = threading.Event()
    lock = threading.Lock()

    def counted(real):
        def inner(*args, **kwargs):
            with lock:
                running["now"] += 1
                running["after"] += done.is_set()
            try:
                return real(*args, **kwargs)
            finally:
                with lock:
                    running["now"] -= 1
        return inner

    mod, attr = {"smoothness": (analysis, "certify"), "panels": (analysis, "_panel_chunk"),
                 "mesh": (surface, "_lerp_rows")}[which]
    monkeypatch.setattr(mod, attr, counted(getattr(mod, attr)))
    calls = {"n": 0}

    def check():
        calls["n"] += 1
        if calls["n"] == 4:
            raise Stop

    f = lelievre(thomsen_type1(0.6, u_count=80, v_count=50))
    step = {"smoothness": lambda: smoothness(f, check=check), "panels": lambda: panel_table(f, check=check),
            "mesh": lambda: bilinear_mesh(f, 4, check=check)}[which]
    with pytest.raises(Stop):
        step()
    done.set()
    with lock:
        assert running["now"] == 0
    assert calls["n"] == 4
    import time

    time.sleep(0.05)
    assert running["after"] == 0


def test_the_allocator_setting_is_made_once_and_yields_to_the_environment():
    """On glibc the kernel keeps freed chunk memory (see nodes.geometry._vec); a process that sets glibc's malloc
    variables itself keeps them (the kernel then reports it left them alone)."""
    import os
    import platform
    import subprocess
    import sys

    code = "from nodes.geometry import _vec; print(_vec.KEEPS_FREED_PAGES)"
    env = {k: v for k, v in os.environ.items()
           if k not in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES")}
    plain = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    own = subprocess.run([sys.executable, "-c", code], env={**env, "MALLOC_TRIM_THRESHOLD_": "1000000"},
                         capture_output=True, text=True, check=True)
    assert own.stdout.strip() == "False"
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert plain.stdout.strip() == "True"


def test_a_forked_child_makes_its_own_pool():
    """The pool's threads are not in a forked child: its chunked work runs on a pool of its own, not on the copied
    object of the parent's (which would never run it)."""
    import subprocess
    import sys

    code = """if True:
        import os
        os.environ["HYPARFLOW_THREADS"] = "2"
        from nodes.geometry import lelievre, smoothness, thomsen_type1
        f = lelievre(thomsen_type1(0.6, u_count=300, v_count=300))
        a = smoothness(f)  # the parent's pool now exists
        pid = os.fork()
        if pid == 0:
            os._exit(0 if smoothness(f) == a else 3)
        print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))
    """
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert got.stdout.strip() == "0"


def _corner_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.endswith("-corners")]


def test_the_corner_table_is_copied_beside_the_chunks_and_joined(monkeypatch):
    """With two threads the corner table is copied on a thread of its own while the chunks run (one per call, none
    left after it); with one, or from a chunk thread (no nesting), or switched off, chunk by chunk: the same table,
    every column the same bits, the corners the net's points."""
    started = []
    real = analysis._Background

    def spy(fn, name):
        started.append(name)
        return real(fn, name)

    monkeypatch.setattr(analysis, "_Background", spy)
    monkeypatch.setattr(analysis, "PANEL_THREADS", 1)
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 2000)
    f = lelievre(thomsen_type1(0.6, u_count=61, v_count=47))
    runs = {}
    for n, on in ((2, True), (1, True), (2, False)):
        monkeypatch.setattr(analysis, "PANEL_COPY_THREAD", on)
        before = len(started)
        runs[n, on] = _with_threads(monkeypatch, n, panel_table, f)
        assert len(started) - before == (n == 2 and on)
        assert not _corner_threads()
    nested = list(_threads.map_ordered(lambda g: panel_table(g), [f, f + 1.0], threads=2))
    assert len(started) == 1  # called from the chunk threads: no thread of its own
    for t in [*runs.values(), nested[0]]:
        assert same_bits(t, runs[1, True])
    c = runs[2, True]["corners"].reshape(60, 46, 4, 3)
    assert np.array_equal(c, np.stack([f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]], axis=2))
    assert not np.array_equal(c, nested[1]["corners"].reshape(60, 46, 4, 3))  # the negative control


def test_a_failing_table_leaves_no_corner_thread(monkeypatch):
    """A zero-length edge in a late chunk, or a raising check(), while the corners are copied beside the chunks:
    the same error as on one thread, and the copying thread has ended when it reaches the caller."""
    monkeypatch.setattr(analysis, "PANEL_THREADS", 1)
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 2000)
    monkeypatch.setenv(_threads.THREADS_ENV, "2")

    class Stop(Exception):
        pass

    def check():
        raise Stop

    with pytest.raises(DegenerateError) as two:
        panel_table(_zero_edge_net())
    assert not _corner_threads()
    with pytest.raises(Stop):
        panel_table(lelievre(thomsen_type1(0.6, u_count=400, v_count=400)), check=check)  # a long copy
    assert not _corner_threads()
    monkeypatch.setenv(_threads.THREADS_ENV, "1")
    with pytest.raises(DegenerateError) as one:
        panel_table(_zero_edge_net())
    assert str(one.value) == str(two.value)


def test_the_background_thread_hands_its_error_to_join():
    job = analysis._Background(lambda: 1 / 0, "hyparflow-test")
    with pytest.raises(ZeroDivisionError):
        job.join()
    analysis._Background(lambda: None, "hyparflow-test").join()


def test_bands_on_threads_are_one_chunk_and_on_the_calling_thread_several(monkeypatch):
    """On two threads each band of the certificates is one chunk of certify (fewer numpy calls, fewer turns of the
    GIL), but for the bands beyond 4 CHUNK_ELEMENTS vertices (a very wide net's); on one thread the bands keep
    certify's own chunks: the same bits either way (the test above)."""
    from nodes.geometry import _certify

    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 256)
    f = next(_random_nets())[1]
    calls: list[tuple[int, int | None]] = []
    certify = _certify.certify

    def spy(g, *args, **kw):
        calls.append((g.shape[0], kw.get("chunk_rows")))
        return certify(g, *args, **kw)

    monkeypatch.setattr(analysis, "certify", spy)
    one = _with_threads(monkeypatch, 1, smoothness, f)
    assert len(calls) > 3 and all(rows is None for _, rows in calls)
    calls.clear()
    assert same_bits(_with_threads(monkeypatch, 2, smoothness, f), one)
    assert len(calls) > 3 and all(rows == height - 1 for height, rows in calls)
    calls.clear()
    wide = np.concatenate([f, f[:, ::-1] + [0.0, 0.0, 1.0]] * 12, axis=1)[:30]  # 1128 columns: bands of 10 rows
    assert same_bits(_with_threads(monkeypatch, 2, smoothness, wide), _with_threads(monkeypatch, 1, smoothness, wide))
    assert len(calls) > 6 and all(rows is None for _, rows in calls)
