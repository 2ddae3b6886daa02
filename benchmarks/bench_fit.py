"""Fitting a net to a target: time of the construct.fit node, cold and warm, and the quality on the shipped roof.

* ``fit_21x21_ms``: a cold fit of a 21 x 21 net to a 20,000-point target (the
  roof of ``examples/make_roof.py`` sampled on a 160 x 125 grid), through the
  library node, report included (goal <= 500).  Beside it, in the same run,
  ``fit_iteration_ms``: one evaluation of the residuals and the Jacobian at
  that size (the unit of work), and their ratio.
* ``fit_warm_ms``: the same node evaluated again after moving one handle by 1 %
  of the size, warm from the cached solution (goal <= 50); best of
  ``--repeats``.
* ``fit_rms_vs_best_hypar`` (goal <= 0.5), ``fit_rms_vs_kinked`` and
  ``kinked_max_kink_deg``: ``examples/fit_roof.json`` evaluated as shipped.

Run:  .venv/bin/python benchmarks/bench_fit.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

from make_roof import roof_z  # noqa: E402

from graph_engine import Evaluator  # noqa: E402
from graph_engine.cache import Cache  # noqa: E402
from graph_engine.fileformat import load  # noqa: E402
from graph_engine.node import NodeContext  # noqa: E402
from nodes.fit import Fit, target_of  # noqa: E402
from nodes.geometry import fit as kernel  # noqa: E402
from nodes.types import Mesh  # noqa: E402


def roof_mesh(nx: int = 160, ny: int = 125) -> Mesh:
    x, y = np.meshgrid(np.linspace(-12, 12, nx), np.linspace(-9, 9, ny), indexing="ij")
    V = np.stack([x, y, roof_z(x, y)], axis=-1).reshape(-1, 3)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return Mesh(V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]), role="target")


def node_values(**kw):
    values = {p.name: p.default for p in Fit.params}
    values.update(rows=21, columns=21)
    values.update(kw)
    return values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    mesh = roof_mesh()
    print(f"target_points={len(mesh.vertices)}")
    print(f"loadavg={os.getloadavg()[0]:.2f}")

    # cold: a fresh cache, the node prepares the target and solves from the hypar
    cache = Cache()
    t0 = time.perf_counter()
    out = Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=mesh, **node_values())
    cold_ms = 1e3 * (time.perf_counter() - t0)
    iterations = out["iterations"]
    # the unit of work at this size: one residual + Jacobian evaluation
    tgt = target_of(NodeContext("fit", "construct.fit", cache=cache), mesh)
    res = cache.get(("fit-warm-start", "fit", 21, 21))
    (ba, bb), bs = kernel._border_data(tgt, "free", None, None, 21, 21)
    spec = kernel._Spec(tgt, 21, 21, kernel.FitWeights(), "free", (ba, bb), bs, np.zeros((0, 5)), 1.0)
    lvl = kernel._Level(spec, 21, 21)
    best = float("inf")
    for _ in range(max(3, args.repeats)):
        t0 = time.perf_counter()
        lvl.residuals(res.x)
        best = min(best, time.perf_counter() - t0)
    it_ms = 1e3 * best
    print(f"fit_21x21_ms={cold_ms:.1f}")
    print(f"fit_iteration_ms={it_ms:.2f}")
    print(f"fit_21x21_iterations={iterations}")
    print(f"ratio_fit_to_iteration={cold_ms / it_ms:.1f}")
    print(f"fit_21x21_goal_met={cold_ms <= 500}")

    # warm: move one handle by 1 % of the size, re-evaluate the same node from the cache
    size = float(np.linalg.norm(mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)))
    f = out["net"].points
    warm_best = float("inf")
    for k in range(args.repeats):
        p = f[10, 10] + np.array([0.0, 0.0, 0.01 * size * (1 if k % 2 == 0 else -1)])
        t0 = time.perf_counter()
        Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=mesh,
                      **node_values(handles=[[10, 10, *p]]))
        warm_best = min(warm_best, time.perf_counter() - t0)
    warm_ms = 1e3 * warm_best
    print(f"fit_warm_ms={warm_ms:.1f}")
    print(f"ratio_warm_to_cold={warm_ms / cold_ms:.3f}")
    print(f"fit_warm_goal_met={warm_ms <= 50}")

    # quality on the shipped example
    graph = load(ROOT / "examples" / "fit_roof.json")
    ev = Evaluator(graph)
    ev.evaluate(["fit"], run_exports=False)
    rms, hyp, kinked = (ev.value("fit", p) for p in ("rms", "hypar_rms", "kinked_rms"))
    print(f"fit_rms_vs_best_hypar={rms / hyp:.3f}")
    print(f"fit_rms_vs_best_hypar_goal_met={rms / hyp <= 0.5}")
    print(f"fit_rms_vs_kinked={rms / kinked:.3f}")
    print(f"kinked_max_kink_deg={ev.value('fit', 'kinked_kink_deg'):.2f}")
    print(f"loadavg_end={os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
