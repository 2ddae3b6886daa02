"""construct.fit as a node: in a graph with import.rhino, warm starts from the cache, cancel, bad input by port."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from node_helpers import assert_error
from test_geometry_fit import grid_mesh, make_roof

from graph_engine import Evaluator, Graph, default_registry
from graph_engine.cache import Cache
from graph_engine.node import Cancelled, NodeContext, NodeError
from nodes import geometry as g
from nodes.fit import Fit
from nodes.types import Field, Mesh, Table

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

PARAMS = {p.name: p.default for p in Fit.params}


def roof_mesh(nx=25, ny=19) -> Mesh:
    return Mesh(*grid_mesh(make_roof.roof_points(nx, ny)), role="target")


def compute(ctx, **kw):
    values = dict(PARAMS, rows=9, columns=7)
    values.update(kw)
    values.setdefault("target", roof_mesh())
    return Fit().compute(ctx, **values)


def test_fit_roof_graph_from_the_rhino_file():
    graph = Graph(default_registry(), base_dir=EXAMPLES)
    graph.add_node("import.rhino", "roof", params={"path": "data/roof.3dm", "layer": "roof", "samples": 40})
    graph.add_node("construct.fit", "fit", params={"rows": 11, "columns": 9})
    graph.link("roof.mesh", "fit.target")
    ev = Evaluator(graph)
    states = ev.evaluate()
    assert states["fit"].status in ("ok", "warning"), states["fit"]
    net = ev.value("fit", "net")
    assert max(g.smoothness(net).values()) <= 1e-9
    assert ev.value("fit", "rms") < 0.5 * ev.value("fit", "hypar_rms")
    assert ev.value("fit", "kinked_kink_deg") > 1.0
    report = ev.value("fit", "report")
    assert isinstance(report, Table) and report.n_rows == 3
    assert list(report.columns["surface"]) == ["fit", "best single hypar", "kinked patchwork"]
    dev = ev.value("fit", "deviation")
    assert isinstance(dev, Field) and dev.values.shape == (11, 9) and dev.location == "vertex"
    assert ("fit-warm-start", "fit", 11, 9) in ev.cache


def test_warm_start_from_the_cache_after_moving_a_handle():
    cache = Cache()
    ctx = NodeContext("fit", "construct.fit", cache=cache)
    first = compute(ctx)
    assert ("fit-warm-start", "fit", 9, 7) in cache
    f = first["net"].points
    moved = f[4, 3] + [0.0, 0.0, 0.3]
    second = compute(NodeContext("fit", "construct.fit", cache=cache), handles=[[4, 3, *moved]])
    assert np.linalg.norm(second["net"].points[4, 3] - moved) < np.linalg.norm(f[4, 3] - moved)
    assert cache.get(("fit-warm-start", "fit", 9, 7)).start == "warm"
    cold = compute(NodeContext("other", "construct.fit", cache=Cache()), handles=[[4, 3, *moved]])
    assert second["iterations"] <= cold["iterations"]
    assert max(g.smoothness(second["net"]).values()) <= 1e-9


def test_cancel_inside_the_solve():
    ev = threading.Event()
    ev.set()
    with pytest.raises(Cancelled):
        compute(NodeContext("fit", "construct.fit", cancel_event=ev))


def test_progress_is_reported_when_the_context_can():
    ctx = NodeContext("fit", "construct.fit")
    seen = []
    ctx.progress = lambda done, total, label: seen.append((done, total, label))
    compute(ctx)
    assert seen and all(0 < d <= t for d, t, _ in seen)


def test_bad_input_names_the_port():
    ctx = NodeContext("fit", "construct.fit")
    cases = [
        (dict(target=None), "input 'target': not connected"),
        (dict(target=Mesh(np.zeros((0, 3)), np.zeros((0, 3), int))), "input 'target': the mesh is empty"),
        (dict(target=np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0.0]])),
         "input 'target': non-finite point at index 1"),
        (dict(target=roof_mesh(3, 3)), "input 'target': fit: the target has 9 points, fewer than the 48 unknowns"),
        (dict(handles=[[9, 0, 0, 0, 0]]), "input 'handles': fit: handles row 0: vertex (i, j) = (9, 0) is outside"),
        (dict(boundary=[np.zeros((1, 3))], boundary_mode="curves"), "input 'boundary': polyline 0 has 1 point(s)"),
        (dict(boundary_mode="curves"), "input 'boundary': boundary_mode 'curves' needs polylines"),
        (dict(corners=np.zeros((3, 3))), "input 'corners': expected four finite points"),
        (dict(initial=np.zeros((9, 7, 3))), "input 'initial': expected an affine minimal net"),
        (dict(plan_x_min=5.0, plan_x_max=1.0, plan_y_max=1.0), "the rectangle needs max > min"),
    ]
    for kw, needle in cases:
        with pytest.raises(NodeError) as info:
            compute(ctx, **kw)
        assert needle in str(info.value), (needle, str(info.value))
    # rows < 3 is refused by the param itself, naming it
    graph = Graph(default_registry())
    graph.add_node("construct.fit", "fit")
    with pytest.raises(Exception, match="param 'rows'"):
        graph.set_param("fit", "rows", 2)


def test_the_fit_node_in_a_graph_without_target_is_an_error():
    graph = Graph(default_registry())
    graph.add_node("construct.fit", "fit")
    states = Evaluator(graph).evaluate()
    assert states["fit"].status in ("error", "blocked")
    if states["fit"].status == "error":
        assert_error(states["fit"], "target")
