"""Fitting a net to a target: time of the construct.fit node, cold, warm and dragging, and the quality on the roof.

* ``fit_21x21_ms``: a cold fit of a 21 x 21 net to a 20,000-point target (the
  roof of ``examples/make_roof.py`` sampled on a 160 x 125 grid), through the
  library node, target preparation and report included (goal <= 500).
  The solver's libraries are loaded once per process, at the first fit
  (importing hyparflow stays light): that cost is measured on its own
  first, ``solver_import_ms``, and is not part of the cold fit;
  ``fit_21x21_first_in_process_ms`` is the two together, what the first fit
  of a ``hyparflow run`` or a studio session waits for.
  Beside it, in the same run, the unit of work at that size: one evaluation
  of the residuals with its normal equations, the closest points searched
  afresh (``fit_iteration_ms``) and reused (``fit_iteration_cached_ms``).
* ``fit_warm_ms``: the same node evaluated again after moving the middle
  vertex's handle up by 1 % of the size, warm from the cached solution (goal
  <= 50), median of ``--repeats``, each from the cold solution; and
  ``fit_warm_down_ms`` for the move down, which pulls the net into the roof's
  sag (a larger change of the fit: more iterations).
  ``fit_warm_evaluations``, ``fit_warm_gram_matrices`` and
  ``fit_warm_points_searched``: what one warm re-fit does (residual
  evaluations, normal equations formed, closest points searched in the k-d
  tree rather than reused), counted in a separate run; ``fit_warm_kept_models``
  the models made from a kept Gram matrix instead (its pins' rows and gradient
  afresh).
* ``fit_drag_17x17_ms``: the studio's case, a 17 x 17 net re-fitted at every
  step of a drag (8 steps of 0.25 % of the size), the slowest step (goal <= 100);
  ``fit_drag_step_ms_median`` and ``fit_drag_step_ms_max`` (the same as
  ``fit_drag_17x17_ms``), ``fit_drag_cold_restarts`` (steps whose warm start
  was given up: they cost a cold fit).
* ``fit_drag_pinned_17x17_ms`` (median) and ``fit_drag_pinned_17x17_max_ms``:
  what the studio's Drag Vertices does (``benchmarks/bench_drag.py``):
  ``examples/fit_roof.json`` as shipped (its roof read from the .3dm) with a
  17 x 17 net, the middle vertex's *pin* (param ``pins``, held firmly, not a
  handle) moved at every step by what 2 px up in the studio's view of the
  roof moves it (0.11 m, 0.37 % of the diagonal), ``--drag-steps`` steps,
  each warm from the last; ``_cpu_ms`` the same in CPU time,
  ``fit_drag_pinned_iterations_max``, and at every step the vertex's distance
  to its pin, the smoothness certificates (stars, conoidal, C1) and folds;
  ``ratio_drag_pinned_to_iteration``: the median step over one cached
  iteration (residuals and normal equations) of that net, same run.
* ``fit_rms_vs_best_hypar`` (goal <= 0.5), ``fit_rms_vs_kinked`` and
  ``kinked_max_kink_deg``: ``examples/fit_roof.json`` evaluated as shipped;
  ``fit_rms_vs_best_hypar_straight_roof``: the same on a saddle with straight
  edges and a sag, which no smooth net can fit better than a hypar (an
  affine minimal net whose boundary rows are straight is, in general, a hypar).

Times are wall clock; the ``_cpu_ms`` lines are the process's CPU time over
the same work (less sensitive to a busy machine).

Run:  .venv/bin/python benchmarks/bench_fit.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

from make_roof import roof_points  # noqa: E402

from graph_engine import Evaluator  # noqa: E402
from graph_engine.cache import Cache  # noqa: E402
from graph_engine.fileformat import load  # noqa: E402
from graph_engine.node import NodeContext  # noqa: E402
from nodes.fit import Fit, target_of  # noqa: E402
from nodes.geometry import fit as kernel  # noqa: E402
from nodes.types import Mesh  # noqa: E402


def grid_mesh(P: np.ndarray) -> Mesh:
    nx, ny = P.shape[:2]
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return Mesh(P.reshape(-1, 3), np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]), role="target")


def roof_mesh(nx: int = 160, ny: int = 125) -> Mesh:
    return grid_mesh(roof_points(nx, ny))


def straight_roof_mesh(nx: int = 49, ny: int = 37) -> Mesh:
    x, y = np.meshgrid(np.linspace(-12, 12, nx), np.linspace(-9, 9, ny), indexing="ij")
    z = 6.0 - x * y / 30.0 + 0.8 * (1 - x * x / 144) * (1 - y * y / 81)
    return grid_mesh(np.stack([x, y, z], axis=-1))


def node_values(**kw):
    values = {p.name: p.default for p in Fit.params}
    values.update(rows=21, columns=21)
    values.update(kw)
    return values


def timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, 1e3 * (time.perf_counter() - t0), 1e3 * (time.process_time() - c0)


def _count_warm(cache, cold, mesh, p) -> dict:
    """Residual evaluations, normal equations and points searched in the k-d tree of one warm re-fit."""
    from nodes.geometry import _closest

    counts = {"evaluations": 0, "gram_matrices": 0, "kept_models": 0, "points_searched": 0}
    originals = kernel._Level.evaluate, kernel._Level.normal_kept, _closest.TriangleSet.search, kernel._Level.refresh

    def evaluate(self, *a, **kw):
        counts["evaluations"] += 1
        return originals[0](self, *a, **kw)

    def normal(self, *a, **kw):
        counts["gram_matrices"] += 1
        return originals[1](self, *a, **kw)

    def search(self, points, **kw):
        counts["points_searched"] += len(points)
        return originals[2](self, points, **kw)

    def refresh(self, *a, **kw):
        counts["kept_models"] += 1
        return originals[3](self, *a, **kw)

    kernel._Level.evaluate, kernel._Level.normal_kept, _closest.TriangleSet.search = evaluate, normal, search
    kernel._Level.refresh = refresh
    try:
        cache.put(("fit-warm-start", "fit", 21, 21), cold)
        Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=mesh,
                      **node_values(handles=[[10, 10, *p]]))
    finally:
        kernel._Level.evaluate, kernel._Level.normal_kept, _closest.TriangleSet.search = originals[:3]
        kernel._Level.refresh = originals[3]
    return counts


#: one step of the studio's vertex drag (benchmarks/bench_drag.py: 2 px up in its view of the roof), metres
STUDIO_DRAG_STEP = np.array([0.03243685, 0.04378974, 0.09637158])


def _roof_fitted(size: int):
    """The shipped roof's target fitted once on a size x size net: (target mesh, the fit's param values,
    its cache with the warm start, the middle index, the middle vertex)."""
    graph = load(ROOT / "examples" / "fit_roof.json")
    ev = Evaluator(graph)
    ev.evaluate(["roof"], run_exports=False)
    mesh = ev.value("roof", "mesh")
    params = dict(graph.node("fit").params, rows=size, columns=size)
    values = {p.name: params.get(p.name, p.default) for p in Fit.params}
    cache = Cache()
    first = Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=mesh, **values)
    mid = size // 2
    p0 = first["net"].points[mid, mid]
    return mesh, values, cache, mid, p0


def pinned_drag(steps: int, size: int = 17) -> None:
    """The studio's drag: the shipped roof, a size x size net, the middle vertex's pin moved step by step."""
    from nodes.geometry.analysis import smoothness

    mesh, values, cache, mid, p0 = _roof_fitted(size)
    walls, cpus, its, off, cert, folds = [], [], [], [], [], 0
    for k in range(1, steps + 1):
        pin = p0 + k * STUDIO_DRAG_STEP
        out, ms, cpu = timed(lambda pin=pin: Fit().compute(NodeContext("fit", "construct.fit", cache=cache),
                                                           target=mesh, **dict(values, pins=[[mid, mid, *pin]])))
        res = cache.get(("fit-warm-start", "fit", size, size))
        walls.append(ms)
        cpus.append(cpu)
        its.append(out["iterations"])
        off.append(float(np.linalg.norm(out["net"].points[mid, mid] - pin)))
        cert.append(max(smoothness(out["net"].points).values()))
        folds += bool(res.folded) + (res.start != "warm")
    tgt = target_of(NodeContext("fit", "construct.fit", cache=cache), mesh)
    lvl = kernel._Level(kernel._Spec(tgt, size, size, kernel.FitWeights(), "free",
                                     *kernel._border_data(tgt, "free", None, None, size, size),
                                     np.zeros((0, 5)), 1.0, np.array([[mid, mid, *tgt.to_local(pin)]])), size, size)
    x = res.x
    lvl.evaluate(x)
    unit = min(timed(lambda: lvl.normal(lvl.evaluate(x)))[1] for _ in range(5))
    print(f"fit_drag_pinned_17x17_ms={statistics.median(walls):.1f}")
    print(f"fit_drag_pinned_17x17_max_ms={max(walls):.1f}")
    print(f"fit_drag_pinned_17x17_cpu_ms={statistics.median(cpus):.1f}")
    print(f"fit_drag_pinned_17x17_max_cpu_ms={max(cpus):.1f}")
    print("fit_drag_pinned_steps_ms=" + ",".join(f"{w:.0f}" for w in walls))
    print("fit_drag_pinned_iterations=" + ",".join(str(i) for i in its))
    print(f"fit_drag_pinned_iterations_max={max(its)}")
    print(f"fit_drag_pinned_iteration_ms={unit:.1f}")
    print(f"ratio_drag_pinned_to_iteration={statistics.median(walls) / unit:.2f}")
    print(f"fit_drag_pinned_off_pin_max_m={max(off):.1e}")
    print(f"fit_drag_pinned_certificate_max={max(cert):.1e}")
    print(f"fit_drag_pinned_folded_or_cold_steps={folds}")
    print(f"fit_drag_pinned_goal_met={statistics.median(walls) <= 35 and max(cert) <= 1e-9 and not folds}")


def live_drag(steps: int, live: int, size: int = 17) -> None:
    """The same drag as :func:`pinned_drag` as the studio makes it: every step a live one (param
    ``live_iterations``), then the release (the param back at 0: one converged solve from the last live step),
    compared with a cold fit with the same pin."""
    from nodes.geometry.analysis import smoothness

    mesh, values, cache, mid, p0 = _roof_fitted(size)
    walls, its, cert = [], [], []
    pins = []
    for k in range(1, steps + 1):
        pins = [[mid, mid, *(p0 + k * STUDIO_DRAG_STEP)]]
        step = dict(values, pins=pins, live_iterations=live)
        out, ms, _ = timed(lambda step=step: Fit().compute(NodeContext("fit", "construct.fit", cache=cache),
                                                           target=mesh, **step))
        walls.append(ms)
        its.append(out["iterations"])
        cert.append(max(smoothness(out["net"].points).values()))
    out, release_ms, _ = timed(lambda: Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=mesh,
                                                     **dict(values, pins=pins)))
    cold, cold_ms, _ = timed(lambda: Fit().compute(NodeContext("fit", "construct.fit", cache=Cache()), target=mesh,
                                                   **dict(values, pins=pins)))
    print(f"fit_drag_live_K={live}")
    print(f"fit_drag_live_17x17_ms={statistics.median(walls):.1f}")
    print(f"fit_drag_live_17x17_max_ms={max(walls):.1f}")
    print("fit_drag_live_steps_ms=" + ",".join(f"{w:.0f}" for w in walls))
    print("fit_drag_live_iterations=" + ",".join(str(i) for i in its))
    print(f"fit_drag_live_certificate_max={max(cert):.1e}")
    print(f"fit_drag_live_release_ms={release_ms:.1f}")
    print(f"fit_drag_live_release_iterations={out['iterations']}")
    print(f"fit_drag_live_release_cold_ms={cold_ms:.1f}")
    print(f"ratio_drag_live_release_to_cold={release_ms / cold_ms:.2f}")
    print(f"fit_drag_live_release_rms_minus_cold_m={out['rms'] - cold['rms']:.1e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--drag-steps", type=int, default=10)
    ap.add_argument("--pinned-drag-only", action="store_true", help="only the fit_drag_pinned_* and _live_ lines")
    ap.add_argument("--live", type=int, default=2, help="live_iterations of the live drag's steps (the studio's: 2)")
    args = ap.parse_args(argv)
    if args.pinned_drag_only:
        print(f"loadavg={os.getloadavg()[0]:.2f}")
        pinned_drag(args.drag_steps)
        live_drag(args.drag_steps, args.live)
        return 0
    mesh = roof_mesh()
    print(f"target_points={len(mesh.vertices)}")
    print(f"loadavg={os.getloadavg()[0]:.2f}")

    # once per process, not per fit: the solver's libraries (scipy, the BLAS controller), measured on their own
    _, import_ms, import_cpu = timed(lambda: (__import__("scipy.spatial"), kernel._blas_controller()))
    print(f"solver_import_ms={import_ms:.1f}")
    print(f"solver_import_cpu_ms={import_cpu:.1f}")

    # cold: a fresh cache, the node prepares the target and solves from the hypar
    cache = Cache()
    out, cold_ms, cold_cpu = timed(lambda: Fit().compute(NodeContext("fit", "construct.fit", cache=cache),
                                                         target=mesh, **node_values()))
    cold = cache.get(("fit-warm-start", "fit", 21, 21))
    # the unit of work at this size: residuals and normal equations, closest points searched and reused
    tgt = target_of(NodeContext("fit", "construct.fit", cache=cache), mesh)
    (ba, bb), bs = kernel._border_data(tgt, "free", None, None, 21, 21)
    spec = kernel._Spec(tgt, 21, 21, kernel.FitWeights(), "free", (ba, bb), bs, np.zeros((0, 5)), 1.0)
    lvl = kernel._Level(spec, 21, 21)
    lvl.evaluate(cold.x)
    fresh = cached = float("inf")
    for _ in range(max(3, args.repeats)):
        fresh = min(fresh, timed(lambda: lvl.normal(lvl.evaluate(cold.x, tgt.footpoints())))[1])
        cached = min(cached, timed(lambda: lvl.normal(lvl.evaluate(cold.x)))[1])
    print(f"fit_21x21_ms={cold_ms:.1f}")
    print(f"fit_21x21_cpu_ms={cold_cpu:.1f}")
    print(f"fit_21x21_iterations={out['iterations']}")
    print(f"fit_iteration_ms={fresh:.2f}")
    print(f"fit_iteration_cached_ms={cached:.2f}")
    print(f"ratio_fit_to_iteration={cold_ms / fresh:.1f}")
    print(f"fit_21x21_goal_met={cold_ms <= 500}")
    print(f"fit_21x21_first_in_process_ms={import_ms + cold_ms:.1f}")  # what the first fit of a run waits for

    # warm: move the middle handle by 1 % of the size, from the cold solution each time
    size = float(np.linalg.norm(mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)))
    f = out["net"].points
    for name, sign in (("fit_warm", 1.0), ("fit_warm_down", -1.0)):
        walls, cpus, its = [], [], []
        for _ in range(args.repeats):
            cache.put(("fit-warm-start", "fit", 21, 21), cold)
            p = f[10, 10] + np.array([0.0, 0.0, 0.01 * size * sign])
            res, ms, cpu = timed(lambda p=p: Fit().compute(NodeContext("fit", "construct.fit", cache=cache),
                                                           target=mesh, **node_values(handles=[[10, 10, *p]])))
            walls.append(ms)
            cpus.append(cpu)
            its.append(res["iterations"])
        print(f"{name}_ms={statistics.median(walls):.1f}")
        print(f"{name}_cpu_ms={statistics.median(cpus):.1f}")
        print(f"{name}_iterations={max(its)}")
        if sign > 0:
            print(f"ratio_warm_to_cold={statistics.median(walls) / cold_ms:.3f}")
            print(f"fit_warm_goal_met={statistics.median(walls) <= 50}")

    # what one warm re-fit does, counted apart from the timing
    counts = _count_warm(cache, cold, mesh, f[10, 10] + np.array([0.0, 0.0, 0.01 * size]))
    for k, v in counts.items():
        print(f"fit_warm_{k}={v}")

    # the studio: a 17 x 17 net re-fitted at every step of a drag
    drag = Cache()
    first = Fit().compute(NodeContext("fit", "construct.fit", cache=drag), target=mesh,
                          **node_values(rows=17, columns=17))
    p0 = first["net"].points[8, 8]
    steps, restarts = [], 0
    for k in range(1, 9):
        p = p0 + np.array([0.0, 0.0, 0.0025 * size * k])
        steps.append(timed(lambda p=p: Fit().compute(NodeContext("fit", "construct.fit", cache=drag), target=mesh,
                                                     **node_values(rows=17, columns=17, handles=[[8, 8, *p]])))[1])
        restarts += drag.get(("fit-warm-start", "fit", 17, 17)).start != "warm"
    print(f"fit_drag_17x17_ms={max(steps):.1f}")
    print(f"fit_drag_17x17_median_ms={statistics.median(steps):.1f}")
    print(f"fit_drag_step_ms_median={statistics.median(steps):.1f}")
    print(f"fit_drag_step_ms_max={max(steps):.1f}")
    print(f"fit_drag_cold_restarts={restarts}")
    print(f"ratio_drag_step_max_to_median={max(steps) / statistics.median(steps):.2f}")
    print(f"fit_drag_goal_met={max(steps) <= 100}")

    pinned_drag(args.drag_steps)

    # quality on the shipped example, and on a roof no smooth net can follow
    graph = load(ROOT / "examples" / "fit_roof.json")
    ev = Evaluator(graph)
    ev.evaluate(["fit"], run_exports=False)
    rms, hyp, kinked = (ev.value("fit", p) for p in ("rms", "hypar_rms", "kinked_rms"))
    print(f"fit_rms_vs_best_hypar={rms / hyp:.3f}")
    print(f"fit_rms_vs_best_hypar_goal_met={rms / hyp <= 0.5}")
    print(f"fit_rms_vs_kinked={rms / kinked:.3f}")
    print(f"kinked_max_kink_deg={ev.value('fit', 'kinked_kink_deg'):.2f}")
    straight = Fit().compute(NodeContext("s", "construct.fit"), target=straight_roof_mesh(),
                             **node_values(rows=17, columns=13))
    print(f"fit_rms_vs_best_hypar_straight_roof={straight['rms'] / straight['hypar_rms']:.3f}")
    print(f"loadavg_end={os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
