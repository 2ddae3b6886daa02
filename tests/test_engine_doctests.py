"""The examples in the engine's docstrings run as written."""
from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "graph_engine.types",
    "graph_engine.registry",
    "graph_engine.events",
    "graph_engine.graph",
    "graph_engine.cache",
    "graph_engine.evaluate",
    "graph_engine.commands",
    "graph_engine.layout",
    "graph_engine.names",
    "graph_engine.fileformat",
    "graph_engine.placeholder",
    "graph_engine.options",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
