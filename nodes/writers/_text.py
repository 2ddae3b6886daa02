"""Numbers as text at the speed of numpy: exact float64 and integer rows for the text formats.

:func:`float_rows` writes every float64 with 17 significant digits, which
reads back as the same float64 (any correctly rounding parser: C's strtod,
Python's float, VTK's OBJ reader), without a Python call per value.  The
digits are found with integer arithmetic: for x > 0 and q = 16 - floor(log10 x),
the product x 10^q is formed exactly as a double-double (Dekker's two-product)
and rounded to the integer m; the decimal m 10^-q is accepted only if it lies
within half a unit in the last place of x (a strict, conservative test), which
is the condition for it to read back as x.  Zeros, values outside
[1e-5, 1e17) and the rare value that fails the test are written with Python's
``repr`` (shortest round-trip) instead, so every value is exact.

The output is positional (``-0.0012345678901234567``), trailing zeros dropped
but one digit kept after the point (``1.0``).
"""
from __future__ import annotations

import numpy as np

__all__ = ["float_rows", "int_rows", "format_floats"]

_DIGITS = 18  # m < 10^18: 17 significant digits (18 when floor(log10 x) came out one too small)
_W = 24  # sign, "0." and 3 zeros, 18 digits; also the longest repr, "-1.2345678901234568e-300"
_LO, _HI = 1e-5, 1e17
_SPLIT = 134217729.0  # 2^27 + 1
_POW10 = 10.0 ** np.arange(23)  # exact doubles
_LUT4 = np.frombuffer("".join(f"{k:04d}" for k in range(10000)).encode("ascii"), dtype="<u4")  # k -> 4 digits


def _two_product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p, e with a b = p + e exactly (Dekker; no overflow in the fast path's range)."""
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def format_floats(x: np.ndarray) -> np.ndarray:
    """(n,) float64 -> (n, 24) uint8 text, NUL-padded: each value's exact decimal, NULs to be squeezed out.

    >>> t = format_floats(np.array([0.1, -2.5, 1.0, 0.0, 1e-300, 123.0, 0.00012]))
    >>> [bytes(r[r != 0]).decode() for r in t]
    ['0.10000000000000001', '-2.5', '1.0', '0.0', '1e-300', '123.0', '0.00012']
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    out = np.zeros((n, _W), dtype=np.uint8)
    if n == 0:
        return out
    a = np.abs(x)
    fast = (a >= _LO) & (a < _HI)
    a = np.where(fast, a, 1.0)
    q = 16 - np.floor(np.log10(a)).astype(np.int64)  # in [0, 21], but for log10 rounding up to 17 at 1e17 - 16
    np.clip(q, 0, 22, out=q)
    P = _POW10[q]
    p, err = _two_product(a, P)
    m0 = np.rint(p)
    t = (p - m0) + err  # p - m0 is exact
    k = np.rint(t)
    # accept m if |x 10^q - m| is below half the spacing of the doubles just under |x| (the narrower side)
    fast &= np.abs(t - k) < (0.4995 * P) * np.spacing(np.nextafter(a, 0.0))
    fast &= (m0 + k) < 1e18
    m = np.where(fast, m0, 0.0).astype(np.int64)
    m += np.where(fast, k, 0.0).astype(np.int64)
    g = np.empty((n, 5), dtype=np.int64)  # m in 4-digit groups, most significant first
    for c in range(4, 0, -1):
        m, g[:, c] = np.divmod(m, 10000)
    g[:, 0] = m
    # column-major (digit position, value): every step below is one pass over contiguous rows of n bytes
    dd = np.full((23, n), 48, dtype=np.uint8)  # the digits, after 0-4 zeros for x < 0.1: "0.0ddd"
    dd[:_DIGITS] = _LUT4[g].view(np.uint8).reshape(n, 20)[:, 2:].T  # the 18 digits of m as text
    E = _DIGITS - q  # digits before the point: x = 0.d0 d1 ... d17 x 10^E, E in [-3, 18]
    for z in range(1, 5):
        rows = np.flatnonzero(E == 1 - z)
        if rows.size:
            dd[z : z + _DIGITS, rows] = dd[:_DIGITS, rows]
            dd[:z, rows] = 48
    E = np.maximum(E, 1).astype(np.int8)  # digits of dd before the point
    E2 = E[None, :]
    J = np.arange(23, dtype=np.int8)[:, None]
    zero = dd == 48
    lead = np.zeros_like(zero)  # leading zeros, but the units digit: m >= 10^15, so at most two of them
    np.logical_and(zero[0], E > 1, out=lead[0])
    np.logical_and(lead[0], zero[1], out=lead[1])
    lead[1] &= E > 2
    trail = zero  # trailing zeros, but one digit after the point (rows of n: fast, unlike accumulate on axis 0)
    for j in range(21, -1, -1):
        trail[j] &= trail[j + 1]
    body = np.zeros((23, n), dtype=np.uint8)  # the digits before the point, the point, the rest
    np.copyto(body, dd, where=(J < E2) & ~lead)
    np.copyto(body[1:], dd[:-1], where=(J[:-1] >= E2) & (~trail[:-1] | (J[:-1] == E2)))
    body[E, np.arange(n)] = 46  # "."
    out[:, 1:] = body.T
    out[:, 0] = np.where(x < 0, 45, 0)  # "-"
    out[~fast] = 0
    slow = np.flatnonzero(~fast)
    for i, v in zip(slow.tolist(), x[slow].tolist()):
        s = repr(v).encode("ascii")
        out[i, : len(s)] = np.frombuffer(s, dtype=np.uint8)
    return out


def float_rows(prefix: str, values: np.ndarray) -> bytes:
    """``prefix v0 v1 ...\\n`` for every row of the (n, k) float64 ``values``, each value exact.

    >>> float_rows("v", np.array([[0.0, 1.5, -2.0]]))
    b'v 0.0 1.5 -2.0\\n'
    """
    v = np.asarray(values, dtype=np.float64)
    n, k = v.shape
    head = (prefix + " ").encode("ascii")
    buf = np.zeros((n, len(head) + k * (_W + 1)), dtype=np.uint8)
    buf[:, : len(head)] = np.frombuffer(head, dtype=np.uint8)
    cells = buf[:, len(head):].reshape(n, k, _W + 1)
    cells[:, :, :_W] = format_floats(v.reshape(-1)).reshape(n, k, _W)
    cells[:, :, _W] = 32
    cells[:, -1, _W] = 10
    return buf[buf != 0].tobytes()


def int_rows(prefix: str, values: np.ndarray, *, repeat: int = 1, sep: str = "//") -> bytes:
    """``prefix a b c\\n`` for the (n, k) non-negative integers; with ``repeat=2`` each as ``a//a``.

    >>> int_rows("f", np.array([[1, 20, 300]]))
    b'f 1 20 300\\n'
    >>> int_rows("f", np.array([[1, 20, 300]]), repeat=2)
    b'f 1//1 20//20 300//300\\n'
    """
    v = np.asarray(values, dtype=np.int64)
    n, k = v.shape
    if n and v.min() < 0:
        raise ValueError("int_rows: negative integer")
    width = max(1, len(str(int(v.max())))) if n else 1
    d = np.zeros((n, k, width), dtype=np.uint8)
    mm = v.copy()
    for c in range(width - 1, -1, -1):
        mm, r = np.divmod(mm, 10)
        d[:, :, c] = r + 48
    # blank the leading zeros (but keep the last digit)
    lead = np.cumsum(d[:, :, :-1] != 48, axis=2) == 0
    d[:, :, :-1][lead] = 0
    head = (prefix + " ").encode("ascii")
    sepb = np.frombuffer(sep.encode("ascii"), dtype=np.uint8)
    cell = width * repeat + len(sepb) * (repeat - 1) + 1
    buf = np.zeros((n, len(head) + k * cell), dtype=np.uint8)
    buf[:, : len(head)] = np.frombuffer(head, dtype=np.uint8)
    cells = buf[:, len(head):].reshape(n, k, cell)
    pos = 0
    for rep in range(repeat):
        cells[:, :, pos:pos + width] = d
        pos += width
        if rep < repeat - 1:
            cells[:, :, pos:pos + len(sepb)] = sepb
            pos += len(sepb)
    cells[:, :, pos] = 32
    cells[:, -1, pos] = 10
    return buf[buf != 0].tobytes()
