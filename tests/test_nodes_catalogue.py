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


def test_deprecated_params_are_marked_in_the_catalogue(catalogue, capsys):
    assert catalogue["analyze.smoothness"]["samples"]["deprecated"] is True
    marked = {(t, name) for t, params in catalogue.items() for name, p in params.items() if "deprecated" in p}
    assert marked == {("analyze.smoothness", "samples")}  # the others carry no mark
    assert cli.main(["nodes"]) == 0
    out = capsys.readouterr().out
    assert "    param  samples: int = 5 [1, 65] (deprecated) — ignored" in out
    assert out.count("(deprecated)") == 1  # the other params are not marked


def test_a_deprecated_param_is_still_read_set_and_saved(tmp_path, capsys):
    from graph_engine import Graph, default_registry, load, save

    g = Graph(default_registry())
    g.add_node("net.thomsen", "t")
    g.add_node("transform.lelievre", "f")
    g.add_node("analyze.smoothness", "s", params={"samples": 9})
    g.link("t.net", "f.normals")
    g.link("f.net", "s.net")
    g.set_input("samples", "s.samples")
    path = save(g, tmp_path / "g.json")
    assert json.loads(path.read_text())["nodes"][2]["params"]["samples"] == 9
    assert load(path).node("s").params["samples"] == 9
    assert cli.main(["run", str(path), "--set", "samples=3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nodes"]["s"]["state"] == "ok"
    assert cli.main(["run", str(path), "--set", "samples=0"]) != 0  # still validated: below its min
    assert "samples" in capsys.readouterr().err


def test_smoothness_samples_is_deprecated_accepted_and_ignored(catalogue):
    samples = catalogue["analyze.smoothness"]["samples"]
    assert samples["deprecated"] is True and samples["doc"].startswith("ignored")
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
