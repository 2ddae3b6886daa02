"""Slider to viewport: a 100 x 100 Thomsen net, 4 x 4 cells per patch, through the engine into the viewport.

The graph is the studio's: ``net.thomsen`` (100 x 100) -> ``transform.lelievre``
-> ``surface.bilinear`` (samples = 4: a 397 x 397 vertex grid, 313 632
triangles), evaluated by the engine's ``Evaluator`` with the real node
registry. One "frame" of a slider drag is

    graph.set_param("thomsen", "alpha", a)          # the slider moved
    evaluator.evaluate(["surface"])                  # thomsen, lelievre, bilinear recompute
    viewport.show_values("surface", values)          # the mesh's points copied in place

and it ends when the viewport's pipeline holds the new mesh (the dataset the
actor draws has the new points; its topology is unchanged, so no actor is
rebuilt — checked on every frame).  The render that follows is timed
separately: software OpenGL here, so it is reported, not judged.

Measured side by side in one run (medians over ``--frames`` slider values):

* ``slider_to_viewport_ms`` — the frame above (goal: <= 33 ms, 30 frames a second);
* ``engine_ms`` and ``viewport_update_ms`` — its two parts;
* ``render_ms`` — one render of the updated scene (off-screen, EGL, read back into the view);
* ``viewport_rebuild_ms`` and ``rebuild_render_ms`` — the same, with the
  actor rebuilt on every frame instead (what the in-place update avoids),
  and ``rebuild_over_inplace_update`` the ratio of the two update times.
  The render times of software OpenGL on a shared machine vary by 2x from
  run to run; they are not compared.

Run: ``.venv/bin/python benchmarks/bench_viewport.py [--frames 30] [--size 100] [--samples 4]``
(the off-screen viewport; with ``--interactive`` under ``QT_QPA_PLATFORM=xcb xvfb-run -a`` the QtInteractor one).
"""
from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402


def build_graph(size: int, samples: int):
    from graph_engine import Evaluator, Graph, Registry
    import nodes.library

    reg = Registry()
    nodes.library.register(reg)
    g = Graph(reg)
    g.add_node("net.thomsen", "thomsen", params={"alpha": 0.6, "u_count": size, "v_count": size})
    g.add_node("transform.lelievre", "lelievre")
    g.add_node("surface.bilinear", "surface", params={"samples": samples})
    g.link("thomsen.net", "lelievre.normals")
    g.link("lelievre.net", "surface.net")
    return g, Evaluator(g)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", type=int, default=100, help="net size M = N")
    ap.add_argument("--samples", type=int, default=4, help="cells per patch side (surface.bilinear samples)")
    ap.add_argument("--interactive", action="store_true",
                    help="use the QtInteractor viewport (needs an X server: QT_QPA_PLATFORM=xcb xvfb-run -a ...)")
    args = ap.parse_args(argv)

    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    from gui.qt_viewport import QtViewport

    graph, ev = build_graph(args.size, args.samples)
    vp = QtViewport(interactive=args.interactive)
    vp.resize(960, 720)
    vp.show()
    app.processEvents()

    def evaluate():
        states = ev.evaluate(["surface"])
        bad = {k: s for k, s in states.items() if s.status not in ("ok", "warning")}
        if bad:
            raise SystemExit(f"bench_viewport: evaluation failed: {bad}")
        return ev.values("surface")

    values = evaluate()
    vp.show_values("surface", values)
    vp.render()
    dataset = vp.actors_for("surface")["mesh"]
    mesh = values["mesh"]
    print(f"net {args.size} x {args.size}, samples {args.samples}: mesh {len(mesh.vertices)} vertices, "
          f"{len(mesh.triangles)} triangles")

    total, engine, update, render, rebuild, rebuild_render = [], [], [], [], [], []
    alphas = 0.45 + 0.5 * np.arange(args.frames + 1) / args.frames  # every frame a new value: no cache hits
    gc.collect()
    gc.disable()
    try:
        for k, alpha in enumerate(alphas):  # the slider drag: points updated in place
            t0 = time.perf_counter()
            graph.set_param("thomsen", "alpha", float(alpha))
            values = evaluate()
            t1 = time.perf_counter()
            vp.show_values("surface", values)
            t2 = time.perf_counter()
            shown = vp.actors_for("surface")["mesh"]
            if shown is not dataset or not np.array_equal(shown.points[-5:], values["mesh"].vertices[-5:]):
                raise SystemExit("bench_viewport: the mesh was not updated in place")
            vp.render()
            t3 = time.perf_counter()
            if k:  # the first frame warms up
                total.append(t2 - t0)
                engine.append(t1 - t0)
                update.append(t2 - t1)
                render.append(t3 - t2)
            gc.collect(0)
        # side by side: the actor rebuilt on every frame (a second node stays shown, so the camera is kept)
        vp.show_values("anchor", {"curve": np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]])})
        for k, alpha in enumerate(alphas[:: max(1, len(alphas) // 10)]):
            graph.set_param("thomsen", "alpha", float(alpha) + 1e-3)
            values = evaluate()
            vp.remove_node("surface")
            t1 = time.perf_counter()
            vp.show_values("surface", values)
            t2 = time.perf_counter()
            vp.render()
            t3 = time.perf_counter()
            if k:
                rebuild.append(t2 - t1)
                rebuild_render.append(t3 - t2)
            gc.collect(0)
    finally:
        gc.enable()
    ms = lambda xs: 1000.0 * statistics.median(xs)  # noqa: E731
    med = statistics.median
    print(f"engine_ms={ms(engine):.2f}")
    print(f"viewport_update_ms={ms(update):.2f}  (in place)")
    print(f"viewport_rebuild_ms={ms(rebuild):.2f}  (new actor, for comparison)")
    kind = "QtInteractor" if vp.interactive else "off-screen"
    print(f"render_ms={ms(render):.1f}  (after the in-place update; {kind}, software OpenGL, "
          f"{vp.plotter.window_size[0]} x {vp.plotter.window_size[1]}: reported, not judged)")
    print(f"rebuild_render_ms={ms(rebuild_render):.1f}")
    print(f"rebuild_over_inplace_update={med(rebuild) / med(update):.2f}")
    median = ms(total)
    verdict = "met" if median <= 33.0 else "NOT met"
    print(f"slider_to_viewport_ms={median:.2f}  (goal <= 33 {verdict}; max {1000 * max(total):.2f} over "
          f"{len(total)} frames; load average {os.getloadavg()[0]:.2f})")
    vp.close_plotter()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
