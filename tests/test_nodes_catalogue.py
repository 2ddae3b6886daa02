"""``hyparflow nodes``: what the catalogue says about the library's params (open bounds, table sizes, deprecations)."""
from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest
from node_helpers import run

from graph_engine import cli


@pytest.fixture(scope="module")
def catalogue():
    return {n["type_id"]: {p["name"]: p for p in n["params"]} for n in _json(["nodes", "--json"])["nodes"]}


def _json(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(argv) == 0
    return json.loads(buf.getvalue())


def test_open_bounds_are_listed(catalogue):
    alpha = catalogue["net.thomsen"]["alpha"]
    assert alpha == {"name": "alpha", "kind": "float", "default": 0.6, "min": 0.0, "max": math.pi / 2,
                     "min_exclusive": True, "max_exclusive": True, "step": None, "choices": [], "unit": "rad",
                     "doc": "the constant alpha of eq. 6, 0 < alpha < pi/2"}
    closed = catalogue["analyze.smoothness"]["tolerance"]
    assert closed["min"] == 0.0 and closed["min_exclusive"] is False and closed["max_exclusive"] is False


def test_table_and_point_list_sizes_are_listed(catalogue):
    from nodes.fit import MAX_PINS

    pins = catalogue["construct.fit"]["pins"]
    assert pins["kind"] == "rows" and pins["width"] == 5 and pins["max_rows"] == MAX_PINS
    points = [p for params in catalogue.values() for p in params.values() if p["kind"] == "points"]
    assert points and all(isinstance(p["min_count"], int) for p in points)
    assert any(p["min_count"] == 4 for p in points)
    # only the kinds they belong to carry them
    assert "width" not in catalogue["net.thomsen"]["alpha"] and "min_count" not in pins


def test_text_catalogue_writes_open_bounds_with_parentheses(capsys):
    assert cli.main(["nodes"]) == 0
    out = capsys.readouterr().out
    assert f"    param  alpha: float = 0.6 (0.0, {math.pi / 2})" in out
    assert "    param  tolerance: float = 1e-08 [0.0, ]" in out


def test_smoothness_samples_is_deprecated_accepted_and_ignored(catalogue):
    samples = catalogue["analyze.smoothness"]["samples"]
    assert samples["doc"].startswith("deprecated")
    i, j = np.meshgrid(np.arange(4.0), np.arange(5.0), indexing="ij")
    pts = np.stack([i, j, i * j], -1)
    pts[1, 2, 2] += 0.2  # not smooth: every certificate is nonzero somewhere
    points = {"p": ("net.points", {"points": pts.reshape(-1, 3).tolist(), "columns": 5})}
    results = []
    for k in (1, 65):
        ev, st = run({**points, "s": ("analyze.smoothness", {"samples": k})}, [("p.net", "s.net")])
        assert st["s"].status == "warning"
        results.append({name: ev.value("s", name) for name in ("star_planarity", "conoidal", "c1_angle")}
                       | {name: ev.value("s", name).values for name in ("c1_u", "c1_v")})
    assert results[0]["c1_angle"] > 1e-3
    for name, value in results[0].items():
        np.testing.assert_array_equal(value, results[1][name], err_msg=name)
