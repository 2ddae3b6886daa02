"""The threads the kernel's chunked passes and the writers run on (private).

numpy releases the GIL inside its loops, so chunks of rows (see
:func:`nodes.geometry._vec.row_chunks`) can run on two threads at once; how
much that gains depends on how long each numpy call is against the Python
between them (measured on two CPUs: the smoothness certificates, in bands
of one chunk each, and :func:`panel_table`, in chunks of 32k patches, faster
with a free CPU, the .obj text 1.2-1.7 times; the bilinear mesh slower, so
it stays on one).  Every chunk's result
is computed by the same arithmetic on whichever thread, so the results are
bit for bit those of one thread.

``HYPARFLOW_THREADS`` sets how many threads (``1``: everything on the
calling thread); by default, as many as the CPUs this process may run on.
Sweep workers run with ``HYPARFLOW_THREADS=1``: their parallelism is the
workers themselves.
"""
from __future__ import annotations

import contextvars
import itertools
import os
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

__all__ = ["THREADS_ENV", "CHUNK_THREADS", "thread_count", "map_ordered", "on_chunk_thread"]

THREADS_ENV = "HYPARFLOW_THREADS"

CHUNK_THREADS = "hyparflow-chunks"
"""The name prefix of the threads :func:`map_ordered` runs items on (threads of the kernel's own take it too)."""

T = TypeVar("T")
R = TypeVar("R")


def thread_count() -> int:
    """The number of threads chunked work runs on: ``HYPARFLOW_THREADS``, else the CPUs this process may use.

    >>> import os
    >>> os.environ["HYPARFLOW_THREADS"] = "1"; thread_count()
    1
    >>> os.environ["HYPARFLOW_THREADS"] = "two"; thread_count()
    Traceback (most recent call last):
    ValueError: HYPARFLOW_THREADS='two': not a whole number of threads (1 or more)
    >>> del os.environ["HYPARFLOW_THREADS"]
    """
    text = os.environ.get(THREADS_ENV, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{THREADS_ENV}={text!r}: not a whole number of threads (1 or more)")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def on_chunk_thread() -> bool:
    """Whether the calling thread is one of the kernel's chunk threads (work started there runs on it: no nesting).

    >>> on_chunk_thread()
    False
    """
    return threading.current_thread().name.startswith(CHUNK_THREADS)


def map_ordered(fn: Callable[[T], R], items: Iterable[T], *, threads: int | None = None) -> Iterator[R]:
    """``fn(item)`` for each of ``items``, yielded in order, computed on up to ``threads`` threads at once.

    ``items`` is drawn lazily on the calling thread (so a ``check()`` in it,
    as in :func:`row_chunks`, raises there) and at most twice as many items as
    threads are in flight: the memory of the results waiting is bounded.
    With one thread, one item, or when called from one of these threads (no
    nesting), everything runs on the calling thread.  The threads live for
    the call only: between calls the process has no threads of its own (a
    sweep then forks its workers from it directly, see
    :func:`graph_engine.sweep_schedulers.fork_safe`).  Each item runs in a copy of the
    caller's context (its ``contextvars``: numpy's ``errstate`` among them).  If anything raises (``fn`` or the
    items), the items not yet started are dropped, those running are waited
    for, and the error goes to the caller.

    >>> list(map_ordered(lambda x: x * x, range(6), threads=2))
    [0, 1, 4, 9, 16, 25]
    """
    n = thread_count() if threads is None else threads
    if n <= 1 or on_chunk_thread():
        for item in items:
            yield fn(item)
        return
    it = iter(items)
    head = list(itertools.islice(it, 2))
    if len(head) < 2:  # one item (or none): no thread to start
        for item in head:
            yield fn(item)
        return
    pending: deque[Future[R]] = deque()
    context = contextvars.copy_context()
    pool = ThreadPoolExecutor(n, thread_name_prefix=CHUNK_THREADS)
    try:
        for item in itertools.chain(head, it):
            pending.append(pool.submit(context.copy().run, fn, item))
            if len(pending) >= 2 * n:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        for future in pending:
            future.cancel()
        pool.shutdown(wait=True)  # the running items finish; no thread is left behind
