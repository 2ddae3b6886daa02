"""The exact text of the OBJ writer: every float64 reads back as itself, by Python, numpy and VTK."""
from __future__ import annotations

import io

import numpy as np
import pytest

from nodes.writers._text import float_rows, format_floats, int_rows
from nodes.writers.mesh import write_obj

EDGES = [0.0, -0.0, 1.0, -1.0, 0.5, 0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1e-5, 9.999999999999999e-06, 1.0000000000000002e-05,
         1e17, 99999999999999984.0, 1e16, 9999999999999998.0, 2.0**-17, 2.0**50, 2.0**53, 2.0**53 + 2, 5e-324,
         2.2250738585072014e-308, 1.7976931348623157e308, 123456.789, 0.00012, 100.0, 1e15, 0.999999999999999,
         np.nextafter(1.0, 0.0), np.nextafter(0.1, 1.0), np.inf, -np.inf]


def _values(rng, n=20000):
    decades = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 22, n)
    powers = np.ldexp(1.0, rng.integers(-40, 60, n // 4))
    below = np.nextafter(powers, 0.0)
    return np.concatenate([EDGES, decades, rng.uniform(-3, 3, n), -powers, below, np.round(rng.uniform(0, 100, n), 3)])


def test_every_value_reads_back_bit_for_bit():
    x = _values(np.random.default_rng(7))
    text = [bytes(r[r != 0]).decode() for r in format_floats(x)]
    back = np.array([float(t) for t in text])
    assert np.array_equal(back.view(np.int64), x.view(np.int64))  # bit for bit, the sign of zero too
    assert np.array_equal(np.array(text, dtype=float).view(np.int64), x.view(np.int64))  # numpy's C parser
    assert all(len(t) <= 24 for t in text)
    assert text[:5] == ["0.0", "-0.0", "1.0", "-1.0", "5.0e-01"] and "4.9406564584124654e-324" in text and "inf" in text


def test_negative_control_a_wrong_digit_does_not_read_back():
    x = np.array([0.1 + 0.2, 1.0000000000000002, 2.0**0.5, -123.45678901234568])  # their shortest repr: 17 digits
    assert all(len(repr(v).lstrip("-").replace(".", "").lstrip("0")) == 17 for v in x.tolist())
    text = [bytes(r[r != 0]).decode() for r in format_floats(x)]
    assert [float(t) for t in text] == x.tolist()
    cut = [t.split("e")[0][:-1] + ("e" + t.split("e")[1] if "e" in t else "") for t in text]  # the last digit dropped
    assert all(float(c) != v for c, v in zip(cut, x.tolist()))  # 16 digits cannot read back as these


def test_rows_and_integers():
    rows = float_rows("vn", np.array([[0.0, -0.5, 1e300], [2.0, 3.0, 4.0]]))
    assert rows == b"vn 0.0 -5.0e-01 1.0000000000000001e+300\nvn 2.0 3.0 4.0\n"
    # a 3-digit exponent in a middle field does not fit its 24 bytes: that row is written by Python
    row = float_rows("v", np.array([[-1e-300, -1e-200, 1.0]]))
    assert row.startswith(b"v -") and b"e-300 -" in row and row.endswith(b" 1.0\n")
    assert [float(t) for t in row.split()[1:]] == [-1e-300, -1e-200, 1.0]
    assert int_rows("f", np.array([[1, 10, 9], [100000000000, 7, 0]])) == b"f 1 10 9\nf 100000000000 7 0\n"
    assert int_rows("f", np.array([[3, 40, 5]]), repeat=2) == b"f 3//3 40//40 5//5\n"
    assert float_rows("v", np.zeros((0, 3))) == b""
    with pytest.raises(ValueError):
        int_rows("f", np.array([[-1, 0, 1]]))


def test_obj_reads_back_exactly_in_pyvista(tmp_path):
    import pyvista as pv

    from nodes.geometry import bilinear_mesh, lelievre, thomsen_type1

    v, t, n = bilinear_mesh(lelievre(thomsen_type1(0.6, u_count=9, v_count=7)), 3)
    v = v * 1234.5678 + 0.1  # far from round numbers
    with open(tmp_path / "s.obj", "wb") as fh:
        write_obj(fh, v, t, n, comment="caf\u00e9 \u00b2")
    back = pv.read(tmp_path / "s.obj")
    assert back.points.dtype == np.float64 and np.array_equal(np.asarray(back.points), v)
    assert np.array_equal(back.faces.reshape(-1, 4)[:, 1:], t)
    buf = io.BytesIO()
    write_obj(buf, v, t, n)
    lines = buf.getvalue().decode("ascii").splitlines()
    assert np.array_equal(np.array([ln.split()[1:] for ln in lines if ln.startswith("vn ")], dtype=float), n)


@pytest.mark.parametrize("cols", [
    [("id", np.array(["P 0-0", "P 0-1", "P 1-0"])), ("x", np.array([0.1, np.nan, -1e300])),
     ("ok", np.array([True, False, True])), ("n", np.array([1, -2, 3], dtype=np.int16)),
     ("v", np.array([[1.5, 2.0], [np.inf, 5e-324], [-0.0, 1 / 3]], dtype=np.float32))],  # joined, no quoting
    [("id", np.array(['a,"b', "c\nd", ""])), ("x", np.array([1.0, 2.0, 3.0]))],  # fields the csv module quotes
    [("only", np.array(["", "x", ""]))],  # a lone empty field is written as ""
])
def test_csv_is_what_the_csv_module_writes(cols):
    """write_csv's rows are exactly csv.writer's of the same texts: repr of every float, quoting where needed."""
    import csv

    from nodes.writers.table import _column_names, _csv_text, write_csv

    buf = io.StringIO()
    write_csv(buf, cols)
    ref = io.StringIO()
    writer = csv.writer(ref, lineterminator="\n")
    writer.writerow([n for name, a in cols for n in _column_names(name, a.shape[1:])])
    flat = [a.reshape(len(a), -1).tolist() for _, a in cols]
    writer.writerows([_csv_text(v) for col in flat for v in col[r]] for r in range(len(cols[0][1])))
    assert buf.getvalue() == ref.getvalue()
    back = list(csv.reader(io.StringIO(buf.getvalue())))
    assert len(back) == 1 + len(cols[0][1])
    if len(cols) > 1:  # the floats read back exactly
        assert np.array_equal([float(r[1]) for r in back[1:]], cols[1][1], equal_nan=True)


@pytest.mark.parametrize("block", [2048, 4])
def test_int_rows_at_fixed_widths_and_squeezed_are_the_same_text(monkeypatch, block):
    """Blocks of one number of digits are laid out at fixed widths, mixed ones squeezed of NULs: the same text as
    Python's, at every number of digits, across the powers of ten, for one, two and three repeats."""
    from nodes.writers import _text

    monkeypatch.setattr(_text, "_BLOCK", block)  # 4: blocks of 5 rows, most of one number of digits
    rng = np.random.default_rng(5)
    cases = [rng.integers(10 ** (d - 1) if d > 1 else 0, 10**d, (700, 3)) for d in range(1, 9)]
    cases += [np.arange(0, 30000).reshape(-1, 3), np.arange(99_960, 100_050).reshape(-1, 3),
              np.array([[99_999_999, 0]])]
    for values in cases:
        for repeat, sep in ((1, "//"), (2, "//"), (3, "/")):
            expected = "".join("f" + "".join(" " + sep.join([str(int(a))] * repeat) for a in row) + "\n"
                               for row in values)
            assert int_rows("f", values, repeat=repeat, sep=sep) == expected.encode("ascii")
            blocks = list(_text.int_row_blocks("f", values, repeat=repeat, sep=sep))
            assert b"".join(blocks) == expected.encode("ascii") and all(b"\0" not in b for b in blocks)


def _python_field(x: float) -> str:
    """The reference text of a field: 17 significant digits, trailing zeros dropped, no exponent for e = 0."""
    mant, exp = f"{x:.16e}".split("e")
    mant = mant.rstrip("0")
    mant += "0" if mant.endswith(".") else ""
    return mant + ("" if int(exp) == 0 else f"e{'-' if int(exp) < 0 else '+'}{abs(int(exp)):02d}")


def test_rows_of_python_fields_keep_every_field_and_line_end():
    """Rows with a 3-digit exponent in a middle field are written by Python whole: a slow field after it in the same
    row, and three 25-byte fields in one row, come out as Python's text (once a field overwrote the row's line, and
    a full row did not fit the block's buffer)."""
    x = -1.2345678901234567e-300
    rows = np.array([[1.2020883448514721, -3e200, -1.5392848012903346e28],  # slow middle, slow last
                     [x, x, x], [1.0, x, 2.0], [x, 3.0, -1e300], [-1e-300, 0.25, 1e-300], [0.1, 0.2, 0.3]])
    for prefix in ("v", "vn"):
        expected = "".join(prefix + "".join(" " + _python_field(float(y)) for y in r) + "\n" for r in rows)
        assert float_rows(prefix, rows) == expected.encode("ascii")
        assert float_rows(prefix, rows[::-1]) == "".join(reversed(expected.splitlines(True))).encode("ascii")
    # negative control: the reference is not the shortest repr, which the fields are not
    assert _python_field(0.1) != repr(0.1) and float(_python_field(0.1)) == 0.1
