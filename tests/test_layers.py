"""The four layers hold: kernel < graph_engine < nodes < gui, and nothing imports gui."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_import_contracts_hold():
    exe = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(exe), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "broken" not in proc.stdout.lower() or "0 broken" in proc.stdout.lower()


def _imported_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_kernel_import_is_light():
    mods = _imported_after("import nodes.geometry")
    heavy = {"graph_engine", "pyvista", "vtk", "PySide6", "pyqtgraph", "networkx", "gui"}
    assert not {m.split(".")[0] for m in mods} & heavy


def test_engine_import_has_no_geometry_or_qt():
    mods = _imported_after("import graph_engine")
    roots = {m.split(".")[0] for m in mods}
    assert not roots & {"nodes", "gui", "PySide6", "pyqtgraph", "pyvistaqt", "pyvista", "vtk"}


def test_layer_contract_catches_a_violation(tmp_path):
    """Negative control: a kernel module that imports the engine breaks the contract."""
    import shutil

    work = tmp_path / "tree"
    for pkg in ("nodes", "graph_engine", "gui"):
        shutil.copytree(ROOT / pkg, work / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", work / "pyproject.toml")
    (work / "nodes" / "geometry" / "_bad.py").write_text("import graph_engine\n")
    exe = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(exe), "--config", str(work / "pyproject.toml"), "--no-cache"],
        cwd=work, capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(work), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode != 0, proc.stdout
    assert "nodes.geometry._bad -> graph_engine" in proc.stdout


def test_engine_layers_catch_an_upward_import(tmp_path):
    """Negative control: the identifier module importing the file format breaks the engine's layers."""
    import shutil

    work = tmp_path / "tree"
    for pkg in ("nodes", "graph_engine", "gui"):
        shutil.copytree(ROOT / pkg, work / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", work / "pyproject.toml")
    with open(work / "graph_engine" / "registry.py", "a", encoding="utf-8") as f:
        f.write("\nfrom . import fileformat  # noqa\n")
    exe = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(exe), "--config", str(work / "pyproject.toml"), "--no-cache"],
        cwd=work, capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(work), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode != 0, proc.stdout
    assert "graph_engine.registry -> graph_engine.fileformat" in proc.stdout


def test_the_cli_names_no_gui():
    src = (ROOT / "graph_engine" / "cli.py").read_text(encoding="utf-8")
    assert "gui" not in src.lower()


def test_help_and_a_graph_import_nothing_heavy():
    """hyparflow --help, and building and evaluating a graph, leave networkx, numpy and the
    metadata machinery alone (they cost more than the rest of the start-up)."""
    mods = _imported_after("import contextlib, io; from graph_engine import cli; "
                           "contextlib.redirect_stdout(io.StringIO()).__enter__(); cli.main(['--help'])")
    assert not {m.split(".")[0] for m in mods} & {"networkx", "numpy", "nodes", "gui"}
    assert "importlib.metadata" not in mods
    mods = _imported_after("from graph_engine import Graph, Registry, Evaluator; g = Graph(Registry()); "
                           "Evaluator(g).evaluate()")
    assert not {m.split(".")[0] for m in mods} & {"networkx", "nodes", "gui"}
