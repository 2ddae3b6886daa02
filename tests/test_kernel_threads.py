"""The threads of the kernel's chunked passes: order, errors, nesting, the thread count's setting."""
import threading

import pytest

from nodes.geometry import _threads
from nodes.geometry._threads import map_ordered, thread_count


def test_results_come_in_order_whatever_finishes_first():
    import time

    def slow_first(i):
        time.sleep(0.02 if i == 0 else 0.0)
        return i

    assert list(map_ordered(slow_first, range(20), threads=2)) == list(range(20))


def test_the_work_runs_on_other_threads_and_inline_with_one():
    names = set(map_ordered(lambda _: threading.current_thread().name, range(8), threads=2))
    assert names and all(n.startswith("hyparflow-chunks") for n in names)
    assert set(map_ordered(lambda _: threading.current_thread().name, range(3), threads=1)) == {
        threading.current_thread().name}


def test_nested_use_runs_inline_instead_of_waiting_for_itself():
    def outer(i):
        return sum(map_ordered(lambda j: i * j, range(4), threads=2))

    assert list(map_ordered(outer, range(5), threads=2)) == [6 * i for i in range(5)]


def test_an_error_stops_the_items_and_reaches_the_caller():
    drawn = []

    def items():
        for i in range(100):
            drawn.append(i)
            yield i

    def fn(i):
        if i == 3:
            raise ValueError("chunk 3")
        return i

    with pytest.raises(ValueError, match="chunk 3"):
        list(map_ordered(fn, items(), threads=2))
    assert len(drawn) <= 3 + 2 * 2 + 1  # at most twice the threads in flight past the failing one


def test_a_check_in_the_items_raises_on_the_calling_thread():
    class Cancelled(Exception):
        pass

    def items():
        yield 0
        yield 1
        raise Cancelled

    with pytest.raises(Cancelled):
        list(map_ordered(lambda i: i, items(), threads=2))


def test_the_thread_count_setting(monkeypatch):
    monkeypatch.setenv(_threads.THREADS_ENV, "3")
    assert thread_count() == 3
    for bad in ("0", "-1", "two", "1.5"):
        monkeypatch.setenv(_threads.THREADS_ENV, bad)
        with pytest.raises(ValueError, match=f"HYPARFLOW_THREADS='{bad}'"):
            thread_count()
    monkeypatch.delenv(_threads.THREADS_ENV)
    assert thread_count() >= 1


def test_no_thread_outlives_its_call_so_a_sweep_can_fork_from_the_process():
    from graph_engine.sweep_schedulers import fork_safe

    assert list(map_ordered(lambda i: i, range(10), threads=2)) == list(range(10))
    gen = map_ordered(lambda i: i, range(10), threads=2)
    next(gen)
    gen.close()  # abandoned half-way: its threads are joined too
    assert not [t for t in threading.enumerate() if t.name.startswith("hyparflow-chunks")]
    if threading.active_count() == 1:
        assert fork_safe()
