"""construct.fit as a node: in a graph with import.rhino, warm starts from the cache, cancel, bad input by port."""
from __future__ import annotations

import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from node_helpers import assert_error
from test_geometry_fit import grid_mesh, make_roof

from graph_engine import Evaluator, Graph, default_registry
from graph_engine.cache import Cache
from graph_engine.fileformat import GraphFileError, dumps, load, loads, save
from graph_engine.node import Cancelled, NodeContext, NodeError, ParamError
from nodes import geometry as g
from nodes.fit import Fit
from nodes.geometry import fit as fit_kernel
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


# --------------------------------------------------------------------------- pins: vertices placed by hand


def test_pins_param_is_checked_by_name():
    spec = Fit.param("pins")
    assert spec.kind == "rows" and spec.default == []
    assert spec.validate([(4, 3, 1.0, 2, 3.5)]) == [[4, 3, 1.0, 2, 3.5]]
    assert spec.validate(np.array([[4, 3, 1.0, 2, 3.5]])) == [[4.0, 3.0, 1.0, 2.0, 3.5]]
    cases = [
        ([[4, 3, 1, 2, 3], [0, 0, 1, 2, 3], [1, 2, 3]],
         "param 'pins': row 2: expected 5 finite numbers, got [1, 2, 3]"),
        ([[0, 0, 1, float("nan"), 3]], "param 'pins': row 0: expected 5 finite numbers, got [0, 0, 1, nan, 3]"),
        ([[0, 0, 1, True, 3]], "param 'pins': row 0: expected 5 finite numbers"),
        ([[0, 0, 1, "2", 3]], "param 'pins': row 0: expected 5 finite numbers"),
        ([5, 5], "param 'pins': row 0: expected 5 finite numbers, got 5"),
        ("pins", "param 'pins': expected a list of rows of 5 numbers, got 'pins'"),
        ([[0, 0, 0, 0, 0]] * 1001, "param 'pins': expected at most 1000 rows, got 1001 rows"),
    ]
    for value, needle in cases:
        with pytest.raises(ParamError) as info:
            spec.validate(value)
        assert needle in str(info.value), (needle, str(info.value))
    graph = Graph(default_registry())
    graph.add_node("construct.fit", "fit", params={"pins": [[1, 1, 0.0, 0.0, 0.0]]})
    with pytest.raises(ParamError, match=r"param 'pins': row 0: expected 5 finite numbers"):
        graph.set_param("fit", "pins", [[1, 1, 0.0]])
    assert graph.node("fit").params["pins"] == [[1, 1, 0.0, 0.0, 0.0]]  # the old value stays
    # a file with a bad row is refused by its place
    text = dumps(graph).replace("[1, 1, 0.0, 0.0, 0.0]", "[1, 1, 0.0]")
    with pytest.raises(GraphFileError, match=r"params.pins.*a list of at most 1000 rows of 5 finite numbers"):
        loads(text, registry=default_registry())


def test_a_pin_outside_the_net_is_refused_by_name():
    ctx = NodeContext("fit", "construct.fit")
    cases = (([[9, 0, 0.0, 0.0, 0.0]], "param 'pins': fit: pins row 0: vertex (i, j) = (9, 0) is outside "
                                       "the 9 x 7 net (0 <= i < 9, 0 <= j < 7)"),
             ([[0, 0, 0, 0, 0], [2, -1, 0, 0, 0]], "param 'pins': fit: pins row 1: vertex (i, j) = (2, -1)"),
             ([[2.5, 1, 0, 0, 0]], "param 'pins': fit: pins row 0: (i, j) = (2.5, 1) names no vertex"))
    for pins, needle in cases:
        with pytest.raises(NodeError) as info:
            compute(ctx, pins=pins)
        assert needle in str(info.value), (needle, str(info.value))


def test_pins_round_trip_through_a_saved_file_and_hold_their_vertices(tmp_path):
    """A pin saved in the graph file moves its vertex to its point (to the fit's tolerance), the net stays
    exactly smooth, a pin edit re-fits warm, and the reopened file gives the same net from a cold start."""
    shutil.copy(EXAMPLES / "data" / "roof.3dm", tmp_path / "roof.3dm")
    reg = default_registry()
    graph = Graph(reg, base_dir=tmp_path)
    graph.add_node("import.rhino", "roof", params={"path": "roof.3dm", "layer": "roof", "samples": 30})
    graph.add_node("construct.fit", "fit", params={"rows": 9, "columns": 7})
    graph.link("roof.mesh", "fit.target")
    ev = Evaluator(graph)
    ev.evaluate(["fit"])
    free = ev.value("fit", "net").points
    mesh = ev.value("roof", "mesh")
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    tol = graph.node("fit").params["tolerance"] * diag
    # a drag: the pin moved up in four steps of 0.5 % of the size, each re-fitted from the last solution
    path = [[3, 2, *(free[3, 2] + [0.0, 0.0, 0.005 * k * diag]).tolist()] for k in range(1, 5)]
    for pin in path:
        graph.set_param("fit", "pins", [pin])
        ev.evaluate(["fit"])
        net = ev.value("fit", "net")
        assert ev.cache.get(("fit-warm-start", "fit", 9, 7)).start == "warm"  # re-fitted from the last solution
        assert np.linalg.norm(net.points[3, 2] - pin[2:]) <= tol  # the vertex is where it was put
        assert max(g.smoothness(net).values()) <= 1e-9
    assert np.linalg.norm(free[3, 2] - pin[2:]) > 500 * tol  # it did move
    pin2 = pin
    net2 = net
    # saved and reopened: the pins come back as written (integers as integers), byte for byte
    path = tmp_path / "pinned.json"
    save(graph, path)
    text = path.read_text()
    assert '"pins": [\n' in text and f"[3, 2, {pin2[2]!r}, {pin2[3]!r}, {pin2[4]!r}]" in text
    again = load(path, registry=reg)
    assert again.node("fit").params["pins"] == [pin2]
    assert dumps(again) == text
    ev2 = Evaluator(again)
    ev2.evaluate(["fit"])
    cold = ev2.value("fit", "net")
    assert ev2.cache.get(("fit-warm-start", "fit", 9, 7)).start == "cold"
    assert np.linalg.norm(cold.points[3, 2] - pin2[2:]) <= tol
    # the same surface from scratch: the same rms to the tolerance (the vertices may slide along the target)
    assert abs(ev2.value("fit", "rms") - ev.value("fit", "rms")) <= tol
    assert np.abs(cold.points - net2.points).max() <= 0.01 * diag


def _modules_after(code: str) -> set:
    """The top-level modules a fresh interpreter has imported after running ``code``."""
    import json
    import subprocess
    import sys

    probe = code + "\nimport json, sys\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_scipy_is_imported_only_by_a_solve():
    light = _modules_after("import nodes.library\nfrom graph_engine import default_registry\ndefault_registry()")
    assert "scipy" not in light and "threadpoolctl" not in light
    cli = _modules_after("from graph_engine.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass")
    assert "scipy" not in cli
    # negative control: preparing a target (its k-d tree) does import scipy, so the probe sees it
    solved = _modules_after("import numpy as np\nfrom nodes.geometry import fit\n"
                            "i, j = np.meshgrid(np.arange(5.0), np.arange(5.0))\n"
                            "fit.prepare_target(np.stack([i, j, i * j], -1).reshape(-1, 3))")
    assert "scipy" in solved


def _patch_sides(f):
    nrm = np.cross(f[1:, 1:] - f[:-1, :-1], f[:-1, 1:] - f[1:, :-1]).reshape(-1, 3)
    return np.sign(nrm @ nrm.sum(axis=0))


def test_a_far_pin_on_the_shipped_roof_does_not_fold_it():
    """The shipped roof: vertex (8, 6) pinned 3 m up (an eighth of the 24 m span) is met by an unfolded,
    exactly smooth net; pins that only a folded net meets are held short, with a warning naming them."""
    graph = load(EXAMPLES / "fit_roof.json")
    ev = Evaluator(graph)
    ev.evaluate(["fit"], run_exports=False)
    free = ev.value("fit", "net").points
    pin = [8, 6, *(free[8, 6] + [0.0, 0.0, 3.0]).tolist()]
    graph.set_param("fit", "pins", [pin])
    ev.evaluate(["fit"], run_exports=False)
    net = ev.value("fit", "net")
    assert max(g.smoothness(net).values()) <= 1e-9  # c1_angle included: no edge folded back
    assert (_patch_sides(net.points) > 0).all()  # every patch's normal on one side
    assert np.linalg.norm(net.points[8, 6] - pin[2:]) <= 1e-3
    assert ev.state("fit").status == "ok"
    # the row through (8, 6) asked to turn back on itself: held short, said so
    f = free
    graph.set_param("fit", "pins", [[9, 6, *f[9, 6]], [10, 6, *f[10, 6]], [8, 6, *(2 * f[10, 6] - f[9, 6])]])
    ev.evaluate(["fit"], run_exports=False)
    net = ev.value("fit", "net")
    assert max(g.smoothness(net).values()) <= 1e-9 and len(fit_kernel.folded_faces(net)) == 0
    short = float(np.linalg.norm(net.points[8, 6] - (2 * f[10, 6] - f[9, 6])))
    state = ev.state("fit")
    assert state.status == "warning"
    assert ("param 'pins': the pin of vertex (8, 6) cannot be reached without folding the surface; "
            f"held {short:.2g} m short") in state.messages, state.messages
