"""Heavy nodes estimate their output before allocating and refuse, by name, what exceeds --max-points.

Each run is a subprocess under a 2 GiB address-space limit (resource.setrlimit), so a node that allocated
first would fail with a MemoryError (or be killed), never pass: the refusal must come before the work.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import json, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
    from graph_engine import Evaluator, Graph, default_registry
    spec = json.loads(sys.argv[1])
    g = Graph(default_registry())
    for nid, type_id, params in spec["nodes"]:
        g.add_node(type_id, nid, params=params)
    for src, dst in spec["links"]:
        g.link(src, dst)
    ev = Evaluator(g, out_dir=sys.argv[2], max_points=spec["max_points"])
    ev.evaluate([spec["target"]], run_exports=True)
    st = ev.state(spec["target"])
    print(json.dumps({"status": st.status, "messages": st.messages}))
    """
)

NET = [("n", "net.thomsen", {"u_count": 200, "v_count": 200}), ("f", "transform.lelievre", {})]
NET_LINKS = [("n.net", "f.normals")]

CASES = {
    # 199^2 patches at samples = 32: 40.6M surface vertices for the picture
    "image_samples": (NET + [("x", "export.image", {"path": "a.png", "samples": 32, "width": 64, "height": 64})],
                      NET_LINKS + [("f.net", "x.net")], "x", 2_000_000, "param 'samples'"),
    "image_pixels": ([("n", "net.thomsen", {"u_count": 5, "v_count": 5}), ("f", "transform.lelievre", {}),
                      ("x", "export.image", {"path": "a.png", "width": 8192, "height": 8192})],
                     NET_LINKS + [("f.net", "x.net")], "x", 2_000_000, "params 'width', 'height'"),
    # 199^2 patches, 64 rulings each and the polylines: 2.6M objects
    "rhino_rulings": (NET + [("x", "export.rhino", {"path": "a.3dm", "rulings": 32, "rulings_as": "lines"})],
                      NET_LINKS + [("f.net", "x.net")], "x", 20_000_000, "param 'rulings'"),
    # 199^2 panels: their schedule and the families' temporaries, 20 points each
    "panels": (NET + [("p", "analyze.panels", {}), ("x", "export.table", {"path": "a.csv"})],
               NET_LINKS + [("f.net", "p.net"), ("p.table", "x.table")], "p", 100_000, "input 'net'"),
    "series": ([("s", "math.series", {"count": 1_000_000})], [], "s", 100_000, "param 'count'"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_heavy_node_over_budget_is_refused_by_name(tmp_path, name):
    nodes, links, target, budget, param = CASES[name]
    spec = {"nodes": nodes, "links": links, "target": target, "max_points": budget}
    proc = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(spec), str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["status"] == "error", report
    text = " ".join(report["messages"])
    assert param in text and f"{budget:,}" in text and "budget" in text, text
    assert not any(p.name.endswith((".png", ".3dm", ".csv")) for p in tmp_path.iterdir())


def test_within_budget_the_same_nodes_run(tmp_path):
    spec = {"nodes": [("n", "net.thomsen", {"u_count": 9, "v_count": 9}), ("f", "transform.lelievre", {}),
                      ("x", "export.rhino", {"path": "a.3dm", "rulings": 2, "panels": "mesh"})],
            "links": NET_LINKS + [("f.net", "x.net")], "target": "x", "max_points": 100_000}
    proc = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(spec), str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["status"] == "ok"
    import rhino3dm

    model = rhino3dm.File3dm.Read(str(tmp_path / "a.3dm"))
    meshes = [o.Geometry for o in model.Objects if isinstance(o.Geometry, rhino3dm.Mesh)]
    assert len(meshes) == 1 and len(meshes[0].Faces) == 64 and len(meshes[0].Vertices) == 81


def test_a_table_over_budget_is_refused_before_writing(tmp_path):
    import numpy as np

    from graph_engine.node import NodeContext, NodeError
    from nodes.export import ExportTable
    from nodes.types import Table

    table = Table({"i": np.arange(30_000), "xyz": np.zeros((30_000, 3)), "area": np.ones(30_000)}, "", {"area": "m^2"})
    ctx = NodeContext("x", "export.table", out_dir=tmp_path, max_points=100_000)
    ExportTable().compute(ctx, table=table, path="ok.csv", units="millimeters")  # 30k rows x 5 cells: 50k points
    ctx = NodeContext("x", "export.table", out_dir=tmp_path, max_points=40_000)
    with pytest.raises(NodeError, match=r"input 'table': 30,000 rows x 5 columns .* over the budget of 40,000"):
        ExportTable().compute(ctx, table=table, path="big.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv"]
