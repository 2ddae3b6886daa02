"""The README's Python examples run as written; the commands, options and make targets it names exist."""
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_the_two_commands_first():
    text = README.read_text(encoding="utf-8")
    first_block = re.search(r"```\n(.*?)```", text, flags=re.S).group(1)
    assert [line.split("#")[0].strip() for line in first_block.strip().splitlines()] == ["make demo", "make test"]


def test_kernel_example_runs():
    code = _blocks()[0]
    scope: dict = {}
    exec(compile(code, "README kernel example", "exec"), scope)  # our own documentation, not user data
    f, fine = scope["f"], scope["fine"]
    g = scope["g"]
    assert max(g.smoothness(f).values()) < 1e-9
    assert max(g.smoothness(fine).values()) < 1e-9
    assert fine.shape == (65, 65, 3)


def test_node_declaration_example_works():
    from graph_engine import Evaluator, Graph, Registry

    scope: dict = {}
    exec(compile(_blocks()[1], "README node example", "exec"), scope)
    reg = Registry()
    reg.register(scope["Lelievre"])
    import nodes.library

    nodes.library.register(reg)
    graph = Graph(reg)
    graph.add_node("net.thomsen", "n")
    graph.add_node("example.lelievre", "f")
    graph.link("n.net", "f.normals")
    states = Evaluator(graph).evaluate()
    assert states["f"].status == "ok", states["f"].messages


def _command_lines(program: str) -> list[list[str]]:
    """The lines of the README's plain code blocks that run ``program``, split into words (comments dropped)."""
    text = README.read_text(encoding="utf-8")
    lines = [ln.split("#")[0].split() for block in re.findall(r"```\n(.*?)```", text, flags=re.S)
             for ln in block.splitlines()]
    return [words for words in lines if words[:1] == [program]]


def test_every_make_target_the_readme_names_exists():
    makefile = (README.parent / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([a-z][a-z-]*):", makefile, flags=re.M))
    in_prose = re.findall(r"`make ([a-z-]+)", README.read_text(encoding="utf-8"))
    named = {words[1] for words in _command_lines("make")} | set(in_prose)
    assert {"demo", "test", "pictures"} <= named and named <= targets, named - targets


def test_every_command_and_option_the_readme_names_exists(capsys):
    from graph_engine import cli

    lines = _command_lines("hyparflow")
    commands = {words[1] for words in lines}
    assert {"run", "sweep", "serve", "nodes", "inspect", "studio"} <= commands
    for command in sorted(commands):
        assert cli.main([command, "--help"]) == 0, command
        usage = capsys.readouterr().out
        for words in lines:
            if words[1] == command:
                for option in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
                    assert f"{option} " in usage or f"{option}\n" in usage or f"{option}=" in usage, (command, option)


def test_the_readme_gives_the_dask_configuration_of_a_cluster_of_ones_own():
    """The YAML the README tells users to put on their cluster's machines is the one the sweep's own local
    cluster runs with (and the sweep benchmark's existing cluster is given), key for key."""
    import pytest

    yaml = pytest.importorskip("yaml")
    pytest.importorskip("distributed")
    from graph_engine.sweep_dask_cluster import _QUIET, PRELOAD, cluster_config

    blocks = re.findall(r"```yaml\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1
    assert yaml.safe_load(blocks[0]) == cluster_config()
    flat = cluster_config()["distributed"]
    for key, value in _QUIET.items():  # every quiet setting of the local cluster is there
        node = {"distributed": flat}
        for part in key.split("."):
            node = node[part]
        assert node == value, key
    assert flat["worker"]["preload"] == [PRELOAD]
