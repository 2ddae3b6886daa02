"""A result cache addressed by content keys, bounded by a memory budget (LRU).

Keys are computed by the evaluator from a node's type id, type version,
validated params and the keys of its inputs, so equal work has equal keys:
undoing a change, or revisiting a sweep point, finds the old result. The
evaluator's keys are small integers that :meth:`Cache.key` hands out for
*signatures* and :meth:`Cache.head_key` for a node's *head* (tuples of content
digests and other keys), compared for equality: two different signatures never
share a key.

Sizes are estimated without copying: anything with an integer ``nbytes``
(numpy arrays, and value classes that define it) counts that; containers and
plain objects count their items and attributes; scalars a few dozen bytes.

Examples
--------
>>> c = Cache(budget_bytes=150)   # each value below counts 59 bytes
>>> c.put("a", "x" * 10)
>>> c.put("b", "y" * 10)
>>> c.get("a")
'xxxxxxxxxx'
>>> c.put("c", "z" * 10)   # over budget: the least recently used ("b") goes
>>> "b" in c, "a" in c, "c" in c
(False, True, True)
"""
from __future__ import annotations

import itertools
import sys
import threading
from collections import OrderedDict
from collections.abc import Hashable, Iterator
from typing import Any

__all__ = ["Cache", "sizeof", "DEFAULT_BUDGET"]

DEFAULT_BUDGET = 2 * 1024**3  # bytes

_SCALARS = (int, float, bool, complex, type(None))


def sizeof(value: Any, _depth: int = 0) -> int:
    """Rough number of bytes held by ``value`` (``nbytes`` when it has one).

    Never raises: an object that cannot be measured counts 1 KiB.

    >>> import numpy as np
    >>> sizeof(np.zeros(1000)) >= 8000
    True
    >>> sizeof(1.0) < 100
    True
    """
    try:
        return _sizeof(value, _depth)
    except Exception:
        return 1024


def _sizeof(value: Any, _depth: int) -> int:
    sizeof = _sizeof
    t = type(value)
    if t in _SCALARS:
        return 32
    if t is str or t is bytes:
        return 49 + len(value)
    nb = getattr(value, "nbytes", None)
    if isinstance(nb, int) and not isinstance(nb, bool):
        return 96 + nb
    if _depth > 6:
        return sys.getsizeof(value, 64)
    if t is dict or isinstance(value, dict):
        return 64 + sum(sizeof(k, _depth + 1) + sizeof(v, _depth + 1) for k, v in value.items())
    if isinstance(value, (list, tuple, set, frozenset)):
        n = len(value)
        if n > 64:  # sample: big lists are uniform in practice
            items = list(value)[:64] if not isinstance(value, (list, tuple)) else value[:64]
            return 56 + 8 * n + sum(sizeof(v, _depth + 1) for v in items) * n // 64
        return 56 + 8 * n + sum(sizeof(v, _depth + 1) for v in value)
    d = getattr(value, "__dict__", None)
    if isinstance(d, dict):
        return 64 + sum(sizeof(v, _depth + 1) for v in d.values())
    slots = getattr(t, "__slots__", None)
    if slots:
        names = (slots,) if isinstance(slots, str) else slots
        return 64 + sum(sizeof(getattr(value, s, None), _depth + 1) for s in names)
    return sys.getsizeof(value, 64)


class Cache:
    """Least-recently-used results within ``budget_bytes``; safe to share between threads.

    Parameters
    ----------
    budget_bytes : int
        Upper bound of the summed estimated sizes (default 2 GiB). A single
        result larger than the budget is not stored.
    """

    def __init__(self, budget_bytes: int = DEFAULT_BUDGET):
        self._d: OrderedDict[Hashable, tuple] = OrderedDict()  # key -> (value, ..., nbytes)
        self._bytes = 0
        self._budget = int(budget_bytes)
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0
        self.evictions = 0
        self._keys: dict[tuple, int] = {}  # signature -> key
        self._heads: dict[tuple, int] = {}  # head -> key (the same counter: never a signature's key)
        self._next_key = itertools.count(1)

    #: Signatures whose keys are kept: past that, only the keys of stored results stay.
    KEY_LIMIT = 1 << 19

    def key(self, signature: tuple) -> int:
        """The key of ``signature`` (a tuple of hashable parts): equal signatures get the same key,
        different ones never share one.

        Keys stay the same while the signature is used: when :data:`KEY_LIMIT`
        signatures are known, those whose results are no longer stored are
        forgotten, so such a signature gets a new key (its old results were gone
        anyway; never a wrong one).

        >>> c = Cache()
        >>> k = c.key((b"type", b"params", False))
        >>> c.key((b"type", b"params", False)) == k, c.key((b"type", b"params", True)) == k
        (True, False)
        """
        new = next(self._next_key)  # spent whether or not it is needed: keys only have to differ
        k = self._keys.setdefault(signature, new)  # one hash of the signature, not two
        if k == new and len(self._keys) > self.KEY_LIMIT:
            self._forget_keys()[signature] = k
        return k

    def key_table(self) -> tuple[dict, Iterator[int]]:
        """The signature table and the key counter behind :meth:`key`, for a loop that interns many
        signatures: ``table.setdefault(signature, next(counter))`` is :meth:`key` without a call, and a
        key other than the one just drawn was there before. Call :meth:`trim_keys` when done.

        >>> c = Cache()
        >>> table, counter = c.key_table()
        >>> k = table.setdefault((b"t", 1), next(counter))
        >>> c.key((b"t", 1)) == k
        True
        """
        return self._keys, self._next_key

    def trim_keys(self) -> None:
        """Forget the signatures of results no longer stored once :data:`KEY_LIMIT` are known."""
        if len(self._keys) > self.KEY_LIMIT:
            self._forget_keys()

    def head_key(self, head: tuple) -> int:
        """The key of a node's *head* (its type, params and mode), to build signatures from: equal heads
        get the same key, different ones never share one, and no signature's key is ever a head's.

        Heads are kept apart from signatures, so forgetting signatures keeps
        them; past :data:`KEY_LIMIT` heads, the older half is forgotten (such a
        head gets a new key: its results are missed, never mistaken).

        >>> c = Cache()
        >>> h = c.head_key((b"type", b"params", False))
        >>> c.head_key((b"type", b"params", False)) == h, c.key((b"type", b"params", False)) == h
        (True, False)
        """
        new = next(self._next_key)
        k = self._heads.setdefault(head, new)
        if k == new and len(self._heads) > self.KEY_LIMIT:
            with self._lock:
                kept = list(self._heads.items())[-(self.KEY_LIMIT // 2):]
                self._heads = dict(kept)
                self._heads[head] = k
        return k

    def _forget_keys(self) -> dict:
        """Keep the keys of stored results (the newest half of the limit at most)."""
        with self._lock:
            d = self._d
            kept = [(sig, k) for sig, k in self._keys.items() if k in d]
            keys = self._keys = dict(kept[-(self.KEY_LIMIT // 2):])
        return keys

    @property
    def budget_bytes(self) -> int:
        return self._budget

    @budget_bytes.setter
    def budget_bytes(self, value: int) -> None:
        with self._lock:
            self._budget = int(value)
            self._evict()

    @property
    def nbytes(self) -> int:
        """Summed estimated size of the stored results."""
        return self._bytes

    def lookup(self, signature: tuple, pending: dict | None = None) -> tuple[int, Any]:
        """``(key(signature), the entry stored under it or None)``; a signature never seen before is
        not looked up (nothing can be stored under a new key).

        An entry is the tuple stored: ``(value, nbytes)`` for :meth:`put`, the
        tuple given to :meth:`put_many` (its last item the size) otherwise.
        ``pending`` (``key: entry``, results not yet stored, as :meth:`put_many` takes them) is looked
        in too, after the cache, for a signature seen before.

        >>> c = Cache()
        >>> k, hit = c.lookup((b"t", 1))
        >>> hit, c.lookup((b"t", 1), {k: ("r", "warnings", 60)})
        (None, (1, ('r', 'warnings', 60)))
        """
        new = next(self._next_key)
        k = self._keys.setdefault(signature, new)  # one hash of the signature, not two
        if k == new:
            if len(self._keys) > self.KEY_LIMIT:
                self._forget_keys()[signature] = k
            self.misses += 1
            return k, None
        return k, self.entry(k, pending)

    def entry(self, key: Hashable, pending: dict | None = None) -> tuple | None:
        """The entry stored under ``key`` (marked recently used), else the one in ``pending``, else None."""
        item = self._d.get(key)
        if item is None:
            if pending:
                item = pending.get(key)
                if item is not None:
                    return item
            self.misses += 1
            return None
        try:
            self._d.move_to_end(key)
        except KeyError:  # evicted by another thread meanwhile; the value is still good
            pass
        self.hits += 1
        return item

    def get(self, key: Hashable, default: Any = None) -> Any:
        """The value stored under ``key`` (and mark it recently used), else ``default``."""
        # single C-level operations on the OrderedDict are atomic under the GIL: no lock needed
        item = self._d.get(key)
        if item is None:
            self.misses += 1
            return default
        try:
            self._d.move_to_end(key)
        except KeyError:  # evicted by another thread meanwhile; the value is still good
            pass
        self.hits += 1
        return item[0]

    def put(self, key: Hashable, value: Any, nbytes: int | None = None) -> None:
        """Store ``value`` under ``key`` (size estimated by :func:`sizeof` unless given)."""
        n = sizeof(value) if nbytes is None else nbytes
        with self._lock:
            d = self._d
            if key in d:
                self._bytes -= d.pop(key)[-1]
            if n > self._budget:
                return
            d[key] = (value, n)
            self._bytes += n
            if self._bytes > self._budget:
                self._evict()

    def put_many(self, items: dict) -> None:
        """Store each ``key: entry`` of ``items``, an entry a tuple whose last item is its size in bytes
        (``(value, nbytes)``, or more items before the size; :meth:`get` gives the first). One lock for
        all: an evaluation's results."""
        lock = self._lock
        lock.acquire()  # rather than ``with``: a third of the cost, once per evaluation
        try:
            d = self._d
            budget = self._budget
            added = 0
            for key, item in items.items():
                if key in d:
                    added -= d.pop(key)[-1]
                n = item[-1]
                if n <= budget:
                    d[key] = item
                    added += n
            self._bytes += added
            if self._bytes > budget:
                self._evict()
        finally:
            lock.release()

    def _evict(self) -> None:
        d = self._d
        while self._bytes > self._budget and d:
            n = d.popitem(last=False)[1][-1]
            self._bytes -= n
            self.evictions += 1

    def discard(self, key: Hashable) -> None:
        with self._lock:
            old = self._d.pop(key, None)
            if old is not None:
                self._bytes -= old[-1]

    def clear(self) -> None:
        with self._lock:
            self._d.clear()
            self._bytes = 0

    def __contains__(self, key: object) -> bool:
        return key in self._d

    def __len__(self) -> int:
        return len(self._d)

    def __repr__(self) -> str:
        return f"<Cache {len(self._d)} results, {self._bytes:,} of {self._budget:,} bytes>"
