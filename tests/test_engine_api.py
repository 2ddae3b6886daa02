"""The embedding API: run a file, or load it, set inputs by name and evaluate the outputs."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

import graph_engine
from graph_engine import EvaluationError, ParamError

ROOT = Path(__file__).resolve().parents[1]
THOMSEN = ROOT / "examples" / "thomsen.json"


def test_run_returns_the_outputs_by_name():
    out = graph_engine.run(THOMSEN, alpha=0.8)
    assert set(out) >= {"c1_angle", "panel_count", "total_area", "net"}
    assert out["c1_angle"] < 1e-9 and out["panel_count"] == 256


def test_load_set_evaluate_recomputes_only_what_changed():
    g = graph_engine.load(THOMSEN)
    first = g.evaluate()["total_area"]
    ev = g._script_evaluator
    n = ev.compute_count
    g.set(alpha=0.8)
    second = g.evaluate()["total_area"]
    assert second != first and ev.compute_count > n
    n = ev.compute_count
    g.set({"normals.alpha": 0.6})  # node.param works too; back to the file's value: all cache hits
    assert g.evaluate()["total_area"] == first and ev.compute_count == n


def test_errors_name_what_is_wrong(tmp_path):
    g = graph_engine.load(THOMSEN)
    with pytest.raises(KeyError, match="no graph input 'alfa'; inputs: \\['alpha'"):
        g.set(alfa=0.3)
    with pytest.raises(ParamError, match="param 'u_count'"):
        g.set(u_count=-3)
    g.set(alpha=0.6)
    assert g.node("normals").params["u_count"] == 17  # untouched by the refused value
    text = THOMSEN.read_text(encoding="utf-8").replace('"v_min": -1.0', '"v_min": -800.0')  # cosh overflows
    (tmp_path / "bad.json").write_text(text, encoding="utf-8")
    with pytest.raises(EvaluationError, match="normals \\(net.thomsen\\): error: ") as info:
        graph_engine.load(tmp_path / "bad.json").evaluate()
    assert "normals" in info.value.states


def test_evaluate_with_out_dir_writes_the_exports(tmp_path):
    out = graph_engine.run(THOMSEN, out_dir=tmp_path, u_count=5, v_count=5)
    assert out["panel_count"] == 16
    assert {p.name for p in tmp_path.iterdir()} >= {"thomsen.obj", "thomsen.npz"}


def test_the_readme_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "graph_engine.run(" in b)
    monkeypatch.chdir(tmp_path)
    os.symlink(ROOT / "examples", tmp_path / "examples")
    exec(compile(block, "README embedding example", "exec"), {})  # our own documentation
    assert (tmp_path / "out" / "thomsen.obj").exists()
