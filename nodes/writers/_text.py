"""Numbers as text at the speed of numpy: exact float64 and integer rows for the text formats.

:func:`float_rows` writes every float64 with 17 significant digits, which
reads back as the same float64 (any correctly rounding parser: C's strtod,
Python's float, VTK's OBJ reader), without a Python call per value.

The digits are found with integer arithmetic: for x != 0 with decimal
exponent e (from the binary exponent of x and one comparison with 10^(e+1)),
x 10^(16-e) is formed as a double-double (Dekker's two-product, in two steps
when 16 - e > 22 so that every power of ten is exact) and rounded to the
17-digit integer m; the decimal m 10^(e-16) is accepted only if it lies within
half a unit in the last place of x (a strict, conservative test), which is the
condition for it to read back as x.  Values outside [1e-27, 1e17) and the
rare value that fails the test are written by Python's ``%.16e`` instead
(correctly rounded to 17 digits), so every value is exact.

The text is ``d.dddddddddddddddde-XX`` with trailing zeros dropped (``5.0e-01``,
``0.0``) and no exponent for e = 0 (``1.2345678901234567``).  A field is six
4-byte items (separator and sign, the leading digit and the point, four groups
of four digits, the exponent) taken from small tables, NUL where a character
is dropped; a row is squeezed of its NULs in one pass.

Rows are made in blocks of :data:`_BLOCK` rows: few numpy calls (the
Python between them holds the GIL, a few per cent of a block), each long
enough for another thread's block to run beside it
(:func:`nodes.writers.mesh.write_obj` makes chunks of rows on several
threads).  The working arrays of a block are made once per thread and used
again block after block.  The text depends on the values only, never on
the blocks, the chunks or the thread.
"""
from __future__ import annotations

import threading

import numpy as np

__all__ = ["float_rows", "float_row_blocks", "int_rows", "int_row_blocks", "format_floats"]

_W = 24  # bytes of a float field: " -d." + 16 digits + "e-dd"; the text itself is at most 23 (and the separator)
_LO, _HI = 1e-27, 1e17
_SPLIT = 134217729.0  # 2^27 + 1
_POW10 = 10.0 ** np.arange(23)  # exact doubles
_POW10_ALL = 10.0 ** np.arange(-30, 31).astype(np.float64)  # for the exponent's comparison: 10^(e+1), e in -30..29
_V4 = np.dtype((np.void, 4))


def _table(strings) -> np.ndarray:
    """4-byte items, each string NUL-padded on the right."""
    return np.frombuffer(b"".join(s.encode("ascii").ljust(4, b"\0") for s in strings), dtype=_V4)


_GROUPS = _table([f"{k:04d}" for k in range(10000)]  # four digits
                 + [f"{k:04d}".rstrip("0") for k in range(10000)]  # four digits, trailing zeros dropped
                 + ["", "0"])  # nothing; the "0" of an all-zero fraction
_NOTHING, _ZERO = 20000, 20001
_ZERO_FRACTION = np.array([[_ZERO], [_NOTHING], [_NOTHING], [_NOTHING]])  # the groups of "0.0"
_HEADS = _table([f" {'-' if neg else ''}{d}." for neg in (0, 1) for d in range(10)])  # " d." / " -d."
_EXPONENTS = _table(["" if e == 0 else f"e{'-' if e < 0 else '+'}{abs(e):02d}" for e in range(-30, 31)])  # e + 30
_LEADING = _table([str(k) if k else "" for k in range(10000)])  # the first digits of an integer: no leading zeros
_GROUP4 = _GROUPS[:10000]
_HEADS_U32, _GROUPS_U32, _EXPONENTS_U32 = (t.view(np.uint32) for t in (_HEADS, _GROUPS, _EXPONENTS))


def _split(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dekker's split: b = hi + lo, each with at most 26 significant bits."""
    c = _SPLIT * b
    hi = c - (c - b)
    return hi, b - hi


_POW10_HI, _POW10_LO = _split(_POW10)


def _two_product(a: np.ndarray, b: np.ndarray, bh=None, bl=None) -> tuple[np.ndarray, np.ndarray]:
    """p, e with a b = p + e exactly (Dekker; ``bh``, ``bl``: b's split if known; no overflow in our range)."""
    p = a * b
    ah, al = _split(a)
    if bh is None:
        bh, bl = _split(b)
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


class _Scratch:
    """The working arrays of :func:`_fields` for up to ``size`` values, used again block after block.

    Fresh temporaries of a few hundred kB each went back to the system at the end of every block and were
    faulted in again in the next one (a third of the time of a block went to page faults); these are made once
    per thread (:func:`_scratch`).
    """

    def __init__(self, size: int):
        self.size = size
        self.f = np.empty((11, size))
        self.i = np.empty((9, size), dtype=np.int64)
        self.g = np.empty((4, size), dtype=np.int64)
        self.b = np.empty((4, size), dtype=bool)
        self.u = np.empty(size, dtype=np.uint32)


_local = threading.local()


def _scratch(size: int) -> _Scratch:
    """This thread's :class:`_Scratch` for at least ``size`` values (kept for the thread's next blocks)."""
    ws = getattr(_local, "scratch", None)
    if ws is None or ws.size < size:
        ws = _local.scratch = _Scratch(size)
    return ws


def _fields(x: np.ndarray, out: np.ndarray, ws: _Scratch | None = None) -> np.ndarray:
    """Write the 24-byte field of each value of x (n,) into ``out`` (..., 6) of 4-byte items (n fields, a view into
    the text); returns the indices of the values left for Python's formatting.

    The field is " -d.dddd...de-XX" with NUL for every dropped character.  ``ws``: the working arrays (by default
    this thread's); every step writes into them (``out=``), the arithmetic that of fresh arrays.
    """
    n = x.size
    ws = _scratch(n) if ws is None else ws
    a, P, p, err, c, ah, al, bh, bl, t, k = (w[:n] for w in ws.f)
    E2, e, q, q1, m, hi, lo, d0, tmp = (w[:n] for w in ws.i)
    fast, mask, zero, flag = (w[:n] for w in ws.b)
    g = ws.g[:, :n]
    u = ws.u[:n]
    bits = x.view(np.int64)
    np.abs(x, out=a)
    np.greater_equal(a, _LO, out=fast)
    fast &= np.less(a, _HI, out=mask)
    np.copyto(a, 1.0, where=~fast)
    abits = a.view(np.int64)
    np.right_shift(abits, 52, out=E2)
    E2 -= 1023  # a in [2^E2, 2^(E2+1))
    np.multiply(E2, 78913, out=e)
    e >>= 18  # floor(E2 log10 2): e or e - 1
    np.add(e, 31, out=q)
    e += np.greater_equal(a, np.take(_POW10_ALL, q, out=c), out=mask)  # 10^(e+1)
    np.subtract(16, e, out=q)  # 0 .. 43: a 10^q in [1e16, 1e17)
    np.minimum(q, 22, out=q1)
    np.take(_POW10, q1, out=P)
    # p + err = a P exactly (Dekker's two-product with P's split from the tables)
    np.multiply(a, P, out=p)
    np.multiply(_SPLIT, a, out=c)
    np.subtract(c, np.subtract(c, a, out=ah), out=ah)
    np.subtract(a, ah, out=al)
    np.take(_POW10_HI, q1, out=bh)
    np.take(_POW10_LO, q1, out=bl)
    np.multiply(ah, bh, out=err)
    err -= p
    err += np.multiply(ah, bl, out=c)
    err += np.multiply(al, bh, out=c)
    err += np.multiply(al, bl, out=c)
    big = np.greater(q, 22, out=flag)
    if big.any():  # the second exact power of ten: (p + err) 10^(q-22) as a double-double
        P2 = _POW10[np.maximum(q - 22, 0)]
        p2, e2 = _two_product(p, P2)
        np.copyto(err, e2 + err * P2, where=big)
        np.copyto(p, p2, where=big)
        P *= P2
    m0 = np.rint(p, out=bh)
    np.subtract(p, m0, out=t)
    t += err  # p - m0 is exact
    np.rint(t, out=k)
    # accept m if |a 10^q - m| is below half the spacing of the doubles just under a (the narrower side):
    # 2^(E2-52), halved when a is a power of two
    below = np.add(E2, 1023 - 52, out=tmp)
    below -= np.equal(np.bitwise_and(abits, (1 << 52) - 1, out=lo), 0, out=mask)
    below <<= 52
    P *= below.view(np.float64)
    P *= 0.4995
    t -= k
    fast &= np.less(np.abs(t, out=t), P, out=mask)
    np.copyto(m, m0, casting="unsafe")
    np.copyto(lo, k, casting="unsafe")
    m += lo
    up = np.greater_equal(m, 10**17, out=flag)  # rounded up to a power of ten: one digit more
    if up.any():
        m[up] //= 10
        e[up] += 1
    fast &= np.greater_equal(m, 10**16, out=mask)
    fast &= np.less(m, 10**17, out=mask)
    np.equal(x, 0.0, out=zero)
    slow = np.logical_not(fast, out=mask)
    np.copyto(m, 0, where=slow)
    np.copyto(e, 0, where=slow)
    np.floor_divide(m, 100_000_000, out=hi)  # the leading digit and eight more
    np.subtract(m, np.multiply(hi, 100_000_000, out=tmp), out=lo)
    np.floor_divide(hi, 100_000_000, out=d0)
    hi -= np.multiply(d0, 100_000_000, out=tmp)
    np.floor_divide(hi, 10000, out=g[0])
    np.subtract(hi, np.multiply(g[0], 10000, out=tmp), out=g[1])
    np.floor_divide(lo, 10000, out=g[2])
    np.subtract(lo, np.multiply(g[2], 10000, out=tmp), out=g[3])
    # trailing zeros dropped: the last group loses its own; where it is 0000 (rare), the groups after the last
    # nonzero one are nothing and that one loses its own (an all-zero fraction keeps one "0")
    short = np.flatnonzero(np.equal(g[3], 0, out=flag))
    g[3] += 10000
    if short.size:
        gs = g[:, short]
        if not gs[:3].any():  # nearly always: exact zeros (and values left for Python), "0.0"
            g[:, short] = _ZERO_FRACTION
        else:
            gs[3] -= 10000
            nz = gs != 0
            last = np.where(nz[2], 2, np.where(nz[1], 1, np.where(nz[0], 0, -1)))
            for col in range(3):
                gs[col] += np.where(last == col, 10000, 0)
                gs[col] = np.where(last < col, _NOTHING, gs[col])
            gs[3] = _NOTHING
            gs[0] = np.where(last < 0, _ZERO, gs[0])
            g[:, short] = gs
    shape = out.shape[:-1]
    items = out.view(np.uint32)  # as 32-bit integers: numpy's gathers and strided copies of them are the fast ones
    np.right_shift(bits, 63, out=tmp)
    tmp &= 10
    d0 += tmp  # the sign: the heads of negative values come after those of positive ones
    items[..., 0] = np.take(_HEADS_U32, d0, out=u, mode="clip").reshape(shape)
    for col in range(4):
        items[..., 1 + col] = np.take(_GROUPS_U32, g[col], out=u, mode="clip").reshape(shape)
    e += 30
    items[..., 5] = np.take(_EXPONENTS_U32, e, out=u, mode="clip").reshape(shape)
    fast |= zero
    return np.flatnonzero(np.logical_not(fast, out=mask))


def _slow(x: float) -> bytes:
    """A value's field by Python: 17 significant digits, correctly rounded, same layout where it fits."""
    s = f"{x:.16e}"
    if "e" not in s:  # inf, nan
        return (" " + s).encode("ascii")
    mant, exp = s.split("e")
    mant = mant.rstrip("0")
    if mant.endswith("."):
        mant += "0"
    ex = int(exp)
    return (" " + mant + ("" if ex == 0 else f"e{'-' if ex < 0 else '+'}{abs(ex):02d}")).encode("ascii")


def format_floats(x: np.ndarray) -> np.ndarray:
    """(n,) float64 -> (n, 24) uint8 text, NUL-padded: each value's exact decimal, NULs to be squeezed out.

    >>> t = format_floats(np.array([0.1, -2.5, 1.0, 0.0, 1e-300, 123.0, 0.00012]))
    >>> [bytes(r[r != 0]).decode() for r in t]
    ['1.0000000000000001e-01', '-2.5', '1.0', '0.0', '1.0e-300', '1.23e+02', '1.2e-04']
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    out = np.zeros((x.size, _W + 1), dtype=np.uint8)
    fields = out[:, :_W].view(_V4)
    for i in _fields(x.copy(), fields, _Scratch(x.size)):  # its own working arrays: x may be of any size
        s = _slow(float(x[i]))
        out[i, : len(s)] = np.frombuffer(s, dtype=np.uint8)
        out[i, len(s):] = 0
    return out[:, 1:]  # without the separator


_BLOCK = 8192  # rows formatted at a time: the temporaries stay in the cache, numpy calls few


def float_rows(prefix: str, values: np.ndarray) -> bytes:
    """``prefix v0 v1 ...\\n`` for every row of the (n, k) float64 ``values``, each value exact.

    >>> float_rows("v", np.array([[0.0, 1.5, -2.0], [12.5, 0.1, 1e-20]]))
    b'v 0.0 1.5 -2.0\\nv 1.25e+01 1.0000000000000001e-01 9.9999999999999995e-21\\n'
    """
    return b"".join(float_row_blocks(prefix, values))


def float_row_blocks(prefix: str, values: np.ndarray):
    """:func:`float_rows` as consecutive blocks of rows (to be written one after the other), each a bytes-like
    object: a fresh uint8 array (no copy into ``bytes``), or ``bytes`` where a row was written by Python."""
    v = np.asarray(values, dtype=np.float64)
    n, k = v.shape
    head = prefix.encode("ascii")
    h = len(head)
    rows = max(1, _BLOCK * 3 // max(k, 1))
    buf = np.zeros((min(rows, n), h + k * _W + 2), dtype=np.uint8)  # a NUL before the line end: room for a slow field
    kept = np.empty(buf.shape, dtype=bool)
    buf[:, :h] = np.frombuffer(head, dtype=np.uint8)
    for r0 in range(0, n, rows):
        r1 = min(r0 + rows, n)
        b = buf[: r1 - r0]
        b[:, -1] = 10
        b[:, -2] = 0
        fields = b[:, h : h + k * _W].view(_V4).reshape(r1 - r0, k, 6)  # a view: every row's k fields
        flat = np.ascontiguousarray(v[r0:r1]).reshape(-1)
        by_python: dict[int, bytes] = {}  # rows written whole by Python: their lines
        for i in _fields(flat, fields).tolist():
            r, c = divmod(i, k)
            if r in by_python:
                continue
            s = _slow(float(flat[i]))
            start = h + c * _W
            room = _W if c < k - 1 else _W + 1
            if len(s) > room:  # a 3-digit exponent in a middle field: the row by Python (its other fields too)
                by_python[r] = head + b"".join(_slow(float(y)) for y in flat[r * k : (r + 1) * k]) + b"\n"
                continue
            b[r, start : start + room] = 0
            b[r, start : start + len(s)] = np.frombuffer(s, dtype=np.uint8)
        yield _squeezed(b, by_python, kept)


def _squeezed(b: np.ndarray, lines: dict[int, bytes], kept: np.ndarray | None = None):
    """The rows of ``b`` without their NULs, with ``lines[r]`` in place of row r (a fresh uint8 array, or bytes);
    ``kept``: room for the mask of b's bytes (made again for each block, it was faulted in again each time)."""
    if not lines:
        return b[np.not_equal(b, 0, out=kept[: len(b)] if kept is not None else None)]  # a file writes it as it is
    parts, at = [], 0
    for r in sorted(lines):
        rows = b[at:r]
        parts += [rows[rows != 0].tobytes(), lines[r]]
        at = r + 1
    rows = b[at:]
    return b"".join([*parts, rows[rows != 0].tobytes()])


def int_rows(prefix: str, values: np.ndarray, *, repeat: int = 1, sep: str = "//") -> bytes:
    """``prefix a b c\\n`` for the (n, k) non-negative integers; with ``repeat=2`` each as ``a//a``.

    Integers below 10^8 as two 4-digit items from tables (leading zeros
    NUL), larger ones by Python.

    >>> int_rows("f", np.array([[1, 20, 300]]))
    b'f 1 20 300\\n'
    >>> int_rows("f", np.array([[1, 20, 300]]), repeat=2)
    b'f 1//1 20//20 300//300\\n'
    """
    return b"".join(int_row_blocks(prefix, values, repeat=repeat, sep=sep))


def int_row_blocks(prefix: str, values: np.ndarray, *, repeat: int = 1, sep: str = "//"):
    """:func:`int_rows` as the bytes of consecutive blocks of rows.

    A block whose integers all have the same number of digits (nearly every
    block of a mesh's faces: neighbouring faces share vertices) is laid out at
    fixed widths, its digits copied in from the zero-padded 8-digit text of
    each integer, with no NULs to squeeze out; a block that mixes numbers of
    digits is written with NUL-padded items, squeezed.
    """
    v = np.asarray(values, dtype=np.int64)
    n, k = v.shape
    if n and v.min() < 0:
        raise ValueError("int_rows: negative integer")
    if n and v.max() >= 10**8:
        lines = [prefix + "".join(" " + sep.join([str(int(a))] * repeat) for a in row) + "\n" for row in v.tolist()]
        yield "".join(lines).encode("ascii")
        return
    head = prefix.encode("ascii")
    if len(sep.encode("ascii")) > 4:
        raise ValueError("int_rows: separator longer than 4 characters")
    space, zero, sepi = _table([" "])[0], _table(["0"])[0], _table([sep])[0]
    items = 1 + 2 * repeat + (repeat - 1)  # " ", the number (twice), the separator(s)
    rows = max(1, 4 * _BLOCK // max(k, 1))
    buf = np.zeros((min(rows, n), len(head) + k * items * 4 + 1), dtype=np.uint8)
    buf[:, : len(head)] = np.frombuffer(head, dtype=np.uint8)
    buf[:, -1] = 10
    cells_all = buf[:, len(head) : -1].view(_V4).reshape(len(buf), k, items)
    cells_all[:, :, 0] = space
    for pos in range(3, 3 * repeat, 3):
        cells_all[:, :, pos] = sepi
    fixed = _FixedWidthRows(head, k, repeat, sep.encode("ascii"), rows)
    for r0 in range(0, n, rows):
        r1 = min(r0 + rows, n)
        blk = v[r0:r1]
        hi = blk // 10000
        lo = blk - hi * 10000
        digits = len(str(int(blk.min())))
        if digits == len(str(int(blk.max()))):
            yield fixed.block(hi, lo, digits)
            continue
        first = _LEADING[hi]  # no leading zeros
        second = _GROUP4[lo]
        alone = hi == 0  # below 10000: the second group without its leading zeros, "0" for zero
        if alone.any():
            second[alone] = _LEADING[lo[alone]]
            second[alone & (lo == 0)] = zero
        cells = cells_all[: r1 - r0]
        for pos in range(1, 3 * repeat, 3):
            cells[:, :, pos] = first
            cells[:, :, pos + 1] = second
        b = buf[: r1 - r0]
        yield b[b != 0].tobytes()


_GROUP4_U32 = _GROUPS_U32[:10000]


class _FixedWidthRows:
    """The rows ``prefix a//a b//b ...`` of integers that all have ``digits`` digits (1 to 8), at fixed widths.

    The row buffer of one number of digits is made once (prefix, spaces, separators and line ends in place); a
    block writes only the digits: the last ``digits`` of each integer's zero-padded 8-digit text.
    """

    def __init__(self, head: bytes, k: int, repeat: int, sep: bytes, rows: int):
        self.head, self.k, self.repeat, self.sep, self.rows = head, k, repeat, sep, rows
        self.buffers: dict[int, np.ndarray] = {}

    def _buffer(self, digits: int) -> np.ndarray:
        buf = self.buffers.get(digits)
        if buf is None:
            h, k, sep = len(self.head), self.k, self.sep
            width = 1 + self.repeat * digits + (self.repeat - 1) * len(sep)
            buf = np.empty((self.rows, h + k * width + 1), dtype=np.uint8)
            buf[:, :h] = np.frombuffer(self.head, dtype=np.uint8)
            buf[:, -1] = 10
            cells = buf[:, h:-1].reshape(self.rows, k, width)
            cells[:, :, 0] = 32
            for r in range(self.repeat - 1):
                at = 1 + (r + 1) * digits + r * len(sep)
                cells[:, :, at : at + len(sep)] = np.frombuffer(sep, dtype=np.uint8)
            self.buffers[digits] = buf
        return buf

    def block(self, hi: np.ndarray, lo: np.ndarray, digits: int) -> bytes:
        n = len(hi)
        padded = np.empty((n, self.k, 2), dtype=np.uint32)  # the 8 digits of each integer, zero-padded
        np.take(_GROUP4_U32, hi, out=padded[:, :, 0])
        np.take(_GROUP4_U32, lo, out=padded[:, :, 1])
        text = padded.view(np.uint8).reshape(n, self.k, 8)[:, :, 8 - digits :]
        buf = self._buffer(digits)[:n]
        cells = buf[:, len(self.head) : -1].reshape(n, self.k, -1)
        for r in range(self.repeat):
            at = 1 + r * (digits + len(self.sep))
            cells[:, :, at : at + digits] = text
        return buf.tobytes()
