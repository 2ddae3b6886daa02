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
"""
from __future__ import annotations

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


def _fields(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Write the 24-byte field of each value of x (n,) into ``out`` (..., 6) of 4-byte items (n fields, a view into
    the text); returns the indices of the values left for Python's formatting.

    The field is " -d.dddd...de-XX" with NUL for every dropped character.
    """
    n = x.size
    bits = x.view(np.int64)
    a = np.abs(x)
    fast = (a >= _LO) & (a < _HI)
    a[~fast] = 1.0
    abits = a.view(np.int64)
    E2 = (abits >> 52) - 1023  # a in [2^E2, 2^(E2+1))
    e = (E2 * 78913) >> 18  # floor(E2 log10 2): e or e - 1
    e += a >= _POW10_ALL[e + 31]  # 10^(e+1)
    q = 16 - e  # 0 .. 43: a 10^q in [1e16, 1e17)
    q1 = np.minimum(q, 22)
    P = _POW10[q1]
    p, err = _two_product(a, P, _POW10_HI[q1], _POW10_LO[q1])
    big = q > 22
    if big.any():  # the second exact power of ten: (p + err) 10^(q-22) as a double-double
        P2 = _POW10[np.maximum(q - 22, 0)]
        p2, e2 = _two_product(p, P2)
        p = np.where(big, p2, p)
        err = np.where(big, e2 + err * P2, err)
        P = P * P2
    m0 = np.rint(p)
    t = (p - m0) + err  # p - m0 is exact
    k = np.rint(t)
    # accept m if |a 10^q - m| is below half the spacing of the doubles just under a (the narrower side):
    # 2^(E2-52), halved when a is a power of two
    below = E2 + (1023 - 52)
    below -= (abits & ((1 << 52) - 1)) == 0
    P *= (below << 52).view(np.float64)
    P *= 0.4995
    t -= k
    fast &= np.abs(t, out=t) < P
    m = m0.astype(np.int64)
    m += k.astype(np.int64)
    up = m >= 10**17  # rounded up to a power of ten: one digit more
    if up.any():
        m[up] //= 10
        e[up] += 1
    fast &= (m >= 10**16) & (m < 10**17)
    zero = x == 0.0
    slow = ~fast
    m[slow] = 0
    e[slow] = 0
    hi = m // 100_000_000  # the leading digit and eight more
    lo = m - hi * 100_000_000
    d0 = hi // 100_000_000
    hi -= d0 * 100_000_000
    g = np.empty((4, n), dtype=np.int64)
    g[0] = hi // 10000
    g[1] = hi - g[0] * 10000
    g[2] = lo // 10000
    g[3] = lo - g[2] * 10000
    # trailing zeros dropped: the last group loses its own; where it is 0000 (rare), the groups after the last
    # nonzero one are nothing and that one loses its own (an all-zero fraction keeps one "0")
    short = np.flatnonzero(g[3] == 0)
    g[3] += 10000
    if short.size:
        gs = g[:, short]
        if not gs[:3].any():  # nearly always: exact zeros (and values left for Python), "0.0"
            g[:, short] = _ZERO_FRACTION
        else:
            gs[3] -= 10000
            nz = gs != 0
            last = np.where(nz[2], 2, np.where(nz[1], 1, np.where(nz[0], 0, -1)))
            for c in range(3):
                gs[c] += np.where(last == c, 10000, 0)
                gs[c] = np.where(last < c, _NOTHING, gs[c])
            gs[3] = _NOTHING
            gs[0] = np.where(last < 0, _ZERO, gs[0])
            g[:, short] = gs
    shape = out.shape[:-1]
    items = out.view(np.uint32)  # as 32-bit integers: numpy's gathers and strided copies of them are the fast ones
    d0 += (bits >> 63) & 10  # the sign: the heads of negative values come after those of positive ones
    items[..., 0] = _HEADS_U32[d0].reshape(shape)
    for c in range(4):
        items[..., 1 + c] = _GROUPS_U32[g[c]].reshape(shape)
    e += 30
    items[..., 5] = _EXPONENTS_U32[e].reshape(shape)
    fast |= zero
    return np.flatnonzero(~fast)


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
    for i in _fields(x.copy(), fields):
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
        yield _squeezed(b, by_python)


def _squeezed(b: np.ndarray, lines: dict[int, bytes]):
    """The rows of ``b`` without their NULs, with ``lines[r]`` in place of row r (a fresh uint8 array, or bytes)."""
    if not lines:
        return b[b != 0]  # not copied once more into bytes: a file writes it as it is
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
