"""The PNG writer: the same pixels back (grey, RGB, RGBA, any number of parts), every chunk's CRC right, clear errors,
and cancellation between parts."""
from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

import nodes.writers as writers
from nodes.writers import write_png


def _chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """(type, data) of every chunk, each CRC checked."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, at = [], 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at : at + 4])
        kind, body = data[at + 4 : at + 8], data[at + 8 : at + 8 + length]
        (crc,) = struct.unpack(">I", data[at + 8 + length : at + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        out.append((kind, body))
        at += 12 + length
    return out


def _pictures():
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:90, 0:120]
    smooth = np.stack([xx * 2, yy * 2, (xx + yy) % 256], axis=-1).astype(np.uint8)
    return {
        "rgb smooth": smooth,
        "rgb noise": rng.integers(0, 256, (37, 53, 3), dtype=np.uint8),
        "grey": rng.integers(0, 256, (20, 9), dtype=np.uint8),
        "rgba": rng.integers(0, 256, (11, 300, 4), dtype=np.uint8),
        "one pixel": np.array([[[1, 2, 3]]], dtype=np.uint8),
        "a strided view": smooth[::-2, ::3],
    }


@pytest.mark.parametrize("name", list(_pictures()))
@pytest.mark.parametrize("rows", [256, 1, 7])
def test_the_pixels_read_back_the_same_whatever_the_parts(monkeypatch, name, rows):
    image = _pictures()[name]
    monkeypatch.setattr(writers, "PNG_ROWS", rows)
    buf = io.BytesIO()
    write_png(buf, image)
    kinds = [k for k, _ in _chunks(buf.getvalue())]
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and set(kinds[1:-1]) == {b"IDAT"}
    back = np.asarray(Image.open(io.BytesIO(buf.getvalue())))
    assert back.shape == image.shape and np.array_equal(back, image)


def test_every_row_is_sub_filtered_and_the_header_says_8_bit_rgb():
    image = _pictures()["rgb smooth"]
    buf = io.BytesIO()
    write_png(buf, image)
    chunks = _chunks(buf.getvalue())
    assert struct.unpack(">IIBBBBB", chunks[0][1]) == (120, 90, 8, 2, 0, 0, 0)
    raw = zlib.decompress(b"".join(body for kind, body in chunks if kind == b"IDAT"))
    rows = np.frombuffer(raw, np.uint8).reshape(90, 1 + 120 * 3)
    assert (rows[:, 0] == 1).all()
    # negative control: undoing Sub gives the picture; the unfiltered bytes do not
    undone = np.cumsum(rows[:, 1:].reshape(90, 120, 3), axis=1, dtype=np.uint8)
    assert np.array_equal(undone, image) and not np.array_equal(rows[:, 1:].reshape(90, 120, 3), image)


@pytest.mark.parametrize("image, message", [
    (np.zeros((4, 4, 3)), "must be uint8, got float64"),
    (np.zeros((4, 4, 2), np.uint8), r"expected an \(H, W\), \(H, W, 3\) or \(H, W, 4\) picture, got shape \(4, 4, 2\)"),
    (np.zeros((0, 4, 3), np.uint8), r"got shape \(0, 4, 3\)"),
    (np.zeros(5, np.uint8), r"got shape \(5,\)"),
])
def test_a_bad_picture_is_refused_naming_what_is_wrong(image, message):
    with pytest.raises(ValueError, match=message):
        write_png(io.BytesIO(), image)


def test_check_is_called_between_parts_and_a_raising_one_stops_the_write(monkeypatch):
    monkeypatch.setattr(writers, "PNG_ROWS", 10)
    calls = []
    write_png(io.BytesIO(), np.zeros((35, 4, 3), np.uint8), check=lambda: calls.append(1))
    assert len(calls) == 4

    class Cancelled(Exception):
        pass

    def check():
        calls.append(2)
        if calls.count(2) == 2:
            raise Cancelled

    buf = io.BytesIO()
    with pytest.raises(Cancelled):
        write_png(buf, np.zeros((35, 4, 3), np.uint8), check=check)
    assert b"IEND" not in buf.getvalue()
