"""The ``hyparflow`` command line: exit codes, --set, --json, path safety, size guard, catalogue, studio dispatch."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

from graph_engine import cli  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def demo_nodes_env(monkeypatch):
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "demo_nodes:register")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(FIXTURES), os.environ.get("PYTHONPATH", "")]))


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def graph_file(tmp_path, mutate=None, name="g.json"):
    d = json.loads(DEMO.read_text(encoding="utf-8"))
    if mutate:
        mutate(d)
    p = tmp_path / name
    p.write_text(json.dumps(d), encoding="utf-8")
    return p


def test_run_ok_writes_exports_and_prints_one_line_per_node(tmp_path, capsys):
    code, out, err = run(["run", DEMO, "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert [ln.split()[0] for ln in lines[:4]] == ["ok"] * 4
    assert [ln.split()[2] for ln in lines[:4]] == ["a", "s", "c", "save"]
    assert "output   result = 6.0" in lines
    assert json.loads((tmp_path / "o" / "value.json").read_text()) == 6.0
    assert lines[-1].startswith("4 nodes (4 ok)")
    assert err == ""


def test_set_graph_input_and_node_param(tmp_path, capsys):
    code, out, _ = run(["run", DEMO, "--out", tmp_path, "--set", "value=1.5", "--set", "s.factor=4", "--json"], capsys)
    report = json.loads(out)
    assert code == 0 and report["ok"] and report["outputs"] == {"result": 6.0}
    assert report["nodes"]["s"]["state"] == "ok" and report["nodes"]["s"]["type"] == "demo.scale"
    assert report["files"] == [str((tmp_path / "value.json").resolve())]
    assert set(report["nodes"]["a"]) == {"type", "state", "time", "cached", "messages"}


def test_set_plain_string_fallback_and_json_values(tmp_path, capsys):
    code, out, err = run(["run", DEMO, "--out", tmp_path, "--set", "save.path=sub dir/v.json", "--json"], capsys)
    assert code == 0, err
    assert (tmp_path / "sub dir" / "v.json").exists()


def test_set_text_param_takes_the_text_as_typed(tmp_path, capsys):
    # "2024" parses as a JSON number, but save.path is a path param: it gets the text
    code, _, err = run(["run", DEMO, "--out", tmp_path, "--set", "save.path=2024"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "2024").read_text()) == 6.0
    code, _, err = run(["run", DEMO, "--out", tmp_path, "--set", "value=2024"], capsys)  # a number stays one
    assert code == 1 and err == ""


@pytest.mark.parametrize(
    "setting, message",
    [
        ("nope=1", "'nope' is neither a graph input"),
        ("ghost.x=1", "there is no node 'ghost'"),
        ("s.nope=1", "node 's' has no param 'nope'"),
        ("value=[1, 2]", "param 'value': expected a number"),
        ("value=2e9", "must be <= 1000000.0"),
        ("value", "expected NAME=VALUE"),
    ],
)
def test_bad_set_is_exit_2_with_one_line(tmp_path, capsys, setting, message):
    code, out, err = run(["run", DEMO, "--out", tmp_path, "--set", setting], capsys)
    assert code == 2 and out == ""
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_set_of_a_linked_param_is_refused(tmp_path, capsys):
    g = graph_file(tmp_path, lambda d: d["links"].append({"from": "a.value", "to": "c.limit"}))
    code, out, err = run(["run", g, "--out", tmp_path, "--set", "c.limit=100"], capsys)
    assert code == 2 and out == ""
    assert err == ("hyparflow: error: --set c.limit: 'c.limit' is linked from a.value, and the link overrides "
                   "a value set here (set a param of 'a' instead, or unlink it)\n")


def test_failing_node_is_exit_1_and_names_the_node(tmp_path, capsys):
    code, out, _ = run(["run", DEMO, "--out", tmp_path, "--set", "value=5"], capsys)  # 15 > limit 10
    assert code == 1
    assert "c (demo.check): x = 15.0 is over the limit 10.0" in out
    assert any(ln.startswith("blocked") and " save " in ln for ln in out.splitlines())
    assert not (tmp_path / "value.json").exists()
    code, out, _ = run(["run", DEMO, "--out", tmp_path, "--set", "value=5", "--json"], capsys)
    report = json.loads(out)
    assert code == 1 and report["exit_code"] == 1 and not report["ok"]
    assert report["nodes"]["c"]["state"] == "error" and report["nodes"]["save"]["state"] == "blocked"
    assert report["outputs"] == {"result": None} and report["files"] == []


def test_warnings_keep_exit_0(tmp_path, capsys):
    code, out, _ = run(["run", DEMO, "--out", tmp_path, "--set", "c.warn_above=1"], capsys)
    assert code == 0
    assert any(ln.startswith("warning") and " c " in ln for ln in out.splitlines())
    assert "c (demo.check): x = 6.0 is above 1.0" in out


def test_invalid_file_is_exit_2_listing_each_problem(tmp_path, capsys):
    def break_it(d):
        d["nodes"][0]["type"] = "demo.Number"
        d["links"].append({"from": "s.value", "to": "ghost.x"})

    code, out, err = run(["run", graph_file(tmp_path, break_it)], capsys)
    assert code == 2 and out == ""
    assert "2 problems" in err and "closest: 'demo.number'" in err and "there is no node 'ghost'" in err
    assert "Traceback" not in err
    (tmp_path / "bad.json").write_bytes(b"\x89PNG\r\n")
    assert run(["inspect", tmp_path / "bad.json"], capsys)[0] == 2
    assert run(["run", tmp_path / "missing.json"], capsys)[0] == 2


@pytest.mark.parametrize("path", ["../escape.json", "/tmp/hyparflow-absolute-escape.json", "a/../../escape.json"])
def test_exports_outside_the_output_folder_are_refused(tmp_path, capsys, path):
    def set_path(d):
        d["nodes"][3]["params"]["path"] = path

    g = graph_file(tmp_path, set_path)
    out_dir = tmp_path / "out"
    code, out, _ = run(["run", g, "--out", out_dir], capsys)
    assert code == 1 and "outside the output directory" in out
    assert not (tmp_path / "escape.json").exists() and not Path("/tmp/hyparflow-absolute-escape.json").exists()


def test_out_that_is_a_file(tmp_path, capsys):
    (tmp_path / "taken").write_text("x")
    code, out, err = run(["run", DEMO, "--out", tmp_path / "taken"], capsys)
    assert code == 2 and out == "" and err.endswith("is a file, not a folder\n")
    code, out, err = run(["sweep", DEMO, "--vary", "value=1:2:2", "--out", tmp_path / "taken"], capsys)
    assert code == 2 and out == "" and "as the output folder: File exists" in err and "internal" not in err
    # an export whose folder cannot be made names the param and the folder
    code, out, _ = run(["run", DEMO, "--out", tmp_path, "--set", "save.path=taken/v.json"], capsys)
    assert code == 1 and "save (demo.write): param 'path': cannot create the folder" in out and "File exists" in out


def test_allow_outside_out(tmp_path, capsys):
    g = graph_file(tmp_path, lambda d: d["nodes"][3]["params"].update(path="../escape.json"))
    code, _, err = run(["run", g, "--out", tmp_path / "out", "--allow-outside-out"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "escape.json").read_text()) == 6.0


def test_max_points_guard(tmp_path, capsys):
    def grid(d):
        d["nodes"].append({"id": "g", "type": "demo.grid", "type_version": 1, "params": {"n": 100}})
        d["outputs"]["pts"] = "g.points"

    g = graph_file(tmp_path, grid)
    code, out, _ = run(["run", g, "--out", tmp_path, "--max-points", "1e3", "--json"], capsys)
    report = json.loads(out)
    assert code == 1 and report["nodes"]["g"]["state"] == "error"
    assert "10,000 points, over the budget of 1,000" in report["nodes"]["g"]["messages"][0]
    code, out, _ = run(["run", g, "--out", tmp_path, "--json"], capsys)
    report = json.loads(out)
    assert code == 0 and "pts" in report["non_scalar_outputs"]
    assert run(["run", g, "--max-points", "0"], capsys)[0] == 2
    assert run(["run", g, "--max-points", "lots"], capsys)[0] == 2


def test_nodes_catalogue(capsys):
    code, out, _ = run(["nodes", "--json"], capsys)
    assert code == 0
    cat = {n["type_id"]: n for n in json.loads(out)["nodes"]}
    num = cat["demo.number"]
    assert num["params"] == [{"name": "value", "kind": "float", "default": 1.0, "min": -1e6, "max": 1e6,
                              "min_exclusive": False, "max_exclusive": False, "step": None, "choices": [],
                              "unit": "m", "doc": "the number"}]
    assert num["outputs"] == [{"name": "value", "type": "float", "unit": "", "doc": ""}]
    area = next(o for o in cat["analyze.panels"]["outputs"] if o["name"] == "total_area")
    assert area == {"name": "total_area", "type": "float", "unit": "m^2", "doc": "sum of the patch areas"}
    assert cat["demo.write"]["is_export"] and "graph.subgraph" in cat
    code, out, _ = run(["nodes"], capsys)
    assert code == 0 and "demo.scale  v2" in out and "    param  factor: float = 2.0 [-100.0, 100.0]" in out
    assert "    out    total_area: float [m^2] — sum of the patch areas" in out
    assert "    out    value: float\n" in out  # no unit, no brackets


def test_inspect(capsys):
    code, out, _ = run(["inspect", DEMO], capsys)
    assert code == 0
    assert "  value = 2.0  (a.value, float)" in out and "  result <- c.value  (float)" in out
    assert "  a.value -> s.x" in out and "  save  demo.write  -> value.json" in out
    code, out, _ = run(["inspect", DEMO, "--json"], capsys)
    info = json.loads(out)
    assert [n["id"] for n in info["nodes"]] == ["a", "s", "c", "save"] and info["exports"][0]["id"] == "save"


def test_studio_without_the_gui_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "gui.app", None)  # import fails like a missing PySide6
    code, out, err = run(["studio", DEMO], capsys)
    assert code == 2
    assert err == "hyparflow: error: the 'studio' command needs the gui extra: pip install 'hyparflow[gui]'\n"


def test_studio_dispatches_to_the_gui(monkeypatch, capsys):
    seen = []
    fake = types.ModuleType("gui.app")
    fake.main = lambda argv: seen.append(argv) or 0
    monkeypatch.setitem(sys.modules, "gui.app", fake)
    assert run(["studio", DEMO, "--screenshot", "shot.png", "--size", "800x600"], capsys)[0] == 0
    assert run(["studio"], capsys)[0] == 0
    assert run(["studio", "--help"], capsys)[0] == 0  # the app's own help
    assert seen == [[str(DEMO), "--screenshot", "shot.png", "--size", "800x600"], [], ["--help"]]
    assert "studio" in run(["--help"], capsys)[1]


def test_installed_commands_say_what_they_do(monkeypatch, capsys):
    """``--help`` lists this package's studio by what it does, another package's command by where it comes from."""
    monkeypatch.setattr(cli, "_commands", lambda: {
        "studio": cli._Command("studio", "gui.app:main [gui]", "hyparflow"),
        "mesh2net": cli._Command("mesh2net", "other.cli:main", "otherpkg"),
        "borrowed": cli._Command("borrowed", "third.cli:main", "thirdpkg"),
    })
    monkeypatch.setattr(cli, "_OWN_COMMANDS", {**cli._OWN_COMMANDS, "borrowed": "not its own: not used"})
    help_text = " ".join(run(["--help"], capsys)[1].split())  # argparse wraps the lines
    assert "studio open the desktop app: node editor, 3D view and plots (studio --help: its options)" in help_text
    assert "mesh2net installed by otherpkg (mesh2net --help: its options)" in help_text
    assert "borrowed installed by thirdpkg" in help_text  # another package's command of a name we know


def test_no_static_gui_import():
    src = (ROOT / "graph_engine" / "cli.py").read_text(encoding="utf-8")
    assert "import gui" not in src and "from gui" not in src


def test_usage_errors_and_version(capsys):
    code, out, err = run(["frobnicate"], capsys)
    assert code == 2 and "invalid choice" in err and err.count("\n") == 1
    code, out, err = run([], capsys)
    assert code == 2 and "required" in err
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and out.startswith("hyparflow ")
    code, out, _ = run(["run", "--help"], capsys)
    assert code == 0 and "--allow-outside-out" in out


def test_unexpected_errors_are_one_line(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("something broke")

    monkeypatch.setattr(cli, "cmd_inspect", boom)
    code, _, err = run(["inspect", DEMO], capsys)
    assert code == 1 and err == "hyparflow: internal error: RuntimeError: something broke\n"


def test_bad_extra_nodes_variable(monkeypatch, capsys):
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "no_such_module_xyz:register")
    code, _, err = run(["nodes"], capsys)
    assert code == 2 and "cannot load 'no_such_module_xyz:register'" in err


# -- through a real process ----------------------------------------------------------------------
def test_python_dash_m_runs_a_graph(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "graph_engine", "run", str(DEMO), "--out", str(tmp_path), "--json"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["outputs"] == {"result": 6.0}


def test_console_script_invalid_file_exit_2(tmp_path):
    exe = Path(sys.executable).with_name("hyparflow")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "hyparflow-graph", "version": 7, "nodes": []}', encoding="utf-8")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "graph_engine"]
    proc = subprocess.run(cmd + ["run", str(bad)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "newer hyparflow" in proc.stderr and "Traceback" not in proc.stderr and proc.stdout == ""


def test_extra_nodes_leave_the_process_wide_registry_alone(capsys):
    from graph_engine.registry import default_registry

    assert run(["inspect", DEMO], capsys)[0] == 0
    assert "demo.number" not in default_registry()


def test_every_engine_module_has_doctests_and_they_are_collected():
    """pytest --doctest-modules (pyproject) runs the packages' docstring examples; each engine
    module with public functions shows at least one."""
    import tomllib

    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "--doctest-modules" in conf["addopts"] and {"graph_engine", "nodes"} <= set(conf["testpaths"])
    # the worker and Dask modules only drive other processes: their tests start real workers and clusters
    exempt = ("__init__.py", "__main__.py", "limits.py", "subgraph.py", "sweep_worker.py", "sweep_dask.py",
              "sweep_dask_cluster.py")
    bare = [p.name for p in (ROOT / "graph_engine").glob("*.py")
            if ">>>" not in p.read_text(encoding="utf-8") and p.name not in exempt]
    assert bare == []
