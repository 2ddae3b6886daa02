"""The README's Python examples run as written."""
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
