"""What a Grasshopper user waits for when a Hops component solves ``examples/thomsen.json``.

A real ``hyparflow serve`` on 127.0.0.1 (a background thread of this process),
one keep-alive HTTP connection as Hops' HttpClient keeps, requests in a
millimetre model. Measured side by side in one run:

* ``hops_solve_ms`` — a request with an ``alpha`` the server has never seen:
  the engine computes the net, its panels, rulings and smoothness, and the
  256 patches are encoded as rhino3dm surfaces (median; goal <= 150 ms);
* ``hops_cached_ms`` — the same request again: engine cache and encoded
  outputs reused (median; goal <= 10 ms);
* ``encode_floor_ms`` — rhino3dm alone making and encoding those 256
  surfaces from a net already in hand: what any server needs;
* ``evaluate_ms`` — the engine alone evaluating the outputs for a new alpha.

``overhead_ratio`` = hops_solve_ms / (evaluate_ms + encode_floor_ms): what
HTTP, JSON and the data trees add to the work itself. The first solve of the
process (imports, rhino3dm loading) is printed apart as ``first_solve_ms``.

Run: ``.venv/bin/python benchmarks/bench_hops.py [--repeats R]``
"""
from __future__ import annotations

import argparse
import gc
import http.client
import json
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THOMSEN = ROOT / "examples" / "thomsen.json"


def body(alpha: float) -> bytes:
    def tree(name, t, data):
        return {"ParamName": name, "InnerTree": {"{0}": [{"type": t, "data": data}]}}

    return json.dumps({
        "absolutetolerance": 0.001, "angletolerance": 1.0, "modelunits": "Millimeters", "dataversion": 7,
        "algo": None, "pointer": "thomsen", "cachesolve": False,
        "values": [tree("alpha", "System.Double", repr(alpha)), tree("u_count", "System.Int32", "17"),
                   tree("v_count", "System.Int32", "17")],
        "warnings": [], "errors": [],
    }).encode()


def post(conn, data: bytes) -> tuple[float, dict]:
    t0 = time.perf_counter()
    conn.request("POST", "/solve", body=data, headers={"Content-Type": "application/json"})
    resp = conn.getresponse()
    raw = resp.read()
    dt = time.perf_counter() - t0  # the answer received; reading it is the client's work
    answer = json.loads(raw)
    if resp.status != 200 or answer["errors"]:
        raise SystemExit(f"bench_hops: the server answered {resp.status}: {answer['errors']}")
    return dt, answer


def encode_floor(f) -> float:
    """rhino3dm alone: the patches of net ``f`` (in model units) as encoded degree-(1, 1) surfaces."""
    import rhino3dm

    rows = f.tolist()
    t0 = time.perf_counter()
    out = []
    for i in range(len(rows) - 1):
        a, b = rows[i], rows[i + 1]
        for j in range(len(a) - 1):
            s = rhino3dm.NurbsSurface.Create(3, False, 2, 2, 2, 2)
            pts = s.Points
            for (u, v), p in (((0, 0), a[j]), ((1, 0), b[j]), ((0, 1), a[j + 1]), ((1, 1), b[j + 1])):
                pts[u, v] = rhino3dm.Point4d(p[0], p[1], p[2], 1.0)
            for knots in (s.KnotsU, s.KnotsV):
                knots[0], knots[1] = 0.0, 1.0
            out.append(json.dumps(s.Encode()))
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    r = args.repeats

    import numpy as np

    from graph_engine import Evaluator, load
    from graph_engine.hops import HopsApp, HopsServer
    from graph_engine.sweep import configured_registry

    reg = configured_registry()
    server = HopsServer(HopsApp({"thomsen": THOMSEN}, registry=reg), "127.0.0.1", 0).start()
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=120)
    try:
        first, answer = post(conn, body(0.5))
        n_patches = sum(len(b) for v in answer["values"] if v["ParamName"] == "net" for b in v["InnerTree"].values())
        alphas = iter(np.linspace(0.55, 0.95, 4 * r + 4).tolist())
        gc.collect()
        cold = [post(conn, body(next(alphas)))[0] for _ in range(r)]
        same = body(0.61)
        post(conn, same)
        cached = [post(conn, same)[0] for _ in range(r)]
    finally:
        conn.close()
        server.close()

    graph = load(THOMSEN, registry=reg)
    ev = Evaluator(graph)
    targets = sorted({s.split(".")[0] for s in graph.outputs.values()})
    ev.evaluate(targets)
    evals, floors = [], []
    for _ in range(r):
        graph.set_param("normals", "alpha", next(alphas))
        t0 = time.perf_counter()
        ev.evaluate(targets)
        evals.append(time.perf_counter() - t0)
        f = np.asarray(ev.value("surface", "net").points) * 1000.0
        floors.append(encode_floor(f))

    ms = lambda xs: 1000 * statistics.median(xs)  # noqa: E731
    solve_ms, cached_ms, eval_ms, floor_ms = ms(cold), ms(cached), ms(evals), ms(floors)
    load_avg = os.getloadavg()[0]
    print(f"# thomsen, {n_patches} patches, millimetre model; medians of {r}; load average {load_avg:.2f}")
    print(f"hops_solve_ms={solve_ms:.2f}  (goal <= 150 {'met' if solve_ms <= 150 else 'MISSED'}; "
          f"best {1000 * min(cold):.2f})")
    print(f"hops_cached_ms={cached_ms:.2f}  (goal <= 10 {'met' if cached_ms <= 10 else 'MISSED'}; "
          f"best {1000 * min(cached):.2f})")
    print(f"encode_floor_ms={floor_ms:.2f}")
    print(f"evaluate_ms={eval_ms:.2f}")
    print(f"overhead_ratio={solve_ms / (eval_ms + floor_ms):.2f}")
    print(f"cached_vs_solve_ratio={cached_ms / solve_ms:.3f}")
    print(f"first_solve_ms={1000 * first:.2f}")
    print(f"load_average={load_avg:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
