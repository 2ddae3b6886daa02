"""Shaping a fit by hand: a vertex dragged in the studio's 3D view, step by step, to the evaluated net and to pixels.

``examples/fit_roof.json`` with a 17 x 17 net is opened in the studio (its main
window, evaluation worker, preview worker and viewport), the fit selected and
Drag Vertices on. The middle vertex is pressed at its projected screen position
and dragged ``--steps`` times (2 px up each) through the view widget's own
mouse events; each step waits for its result before the next. Printed:

* ``drag_step_ms`` (median) and ``drag_step_max_ms``: from the mouse event to
  the evaluated result (the graph's evaluation done: the fit re-solved warm from
  its last solution, and the nodes downstream of it), render excluded;
  goal <= 100;
* ``drag_to_pixels_ms`` (median) and ``drag_to_pixels_max_ms``: to the frame
  that shows the new net (previews built and rendered);
* ``fit_warm_step_ms``: in the same run, the same pins set on the library node
  alone (``Fit.compute`` with its cache: the warm re-solve the studio waits
  for at least), and the ratio ``drag_step_over_fit``.

Absolute times on a shared machine vary by 2x: the goal is reported with the
load average, never asserted.

Run: ``.venv/bin/python benchmarks/bench_drag.py [--steps 10] [--size 17]``
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _spin(app, until, timeout: float = 120.0) -> None:
    deadline = time.perf_counter() + timeout
    while not until():
        if time.perf_counter() > deadline:
            raise SystemExit("bench_drag: timed out")
        app.processEvents()
        time.sleep(0.0005)


def _mouse(widget, kind: str, x: float, y: float) -> None:
    from PySide6.QtCore import QEvent, QPointF, Qt
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    types = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
             "release": QEvent.Type.MouseButtonRelease}
    left, none = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton
    pos = QPointF(x, y)
    QApplication.sendEvent(widget, QMouseEvent(types[kind], pos, widget.mapToGlobal(pos),
                                               none if kind == "move" else left, none if kind == "release" else left,
                                               Qt.KeyboardModifier.NoModifier))


def studio_drag(app, args) -> dict:
    from PySide6.QtCore import QSettings

    from gui.qt_main_window import QtMainWindow, examples_dir

    folder = Path(tempfile.mkdtemp(prefix="hyparflow-bench-"))
    w = QtMainWindow(settings=QSettings(str(folder / "studio.ini"), QSettings.IniFormat),
                     recovery_directory=folder / "recovery", plots=True)
    w.resize(1600, 1000)
    w.show()
    idle = lambda: not (w._eval_timer.isActive() or w.evaluation.busy or w.previews.busy)  # noqa: E731
    assert w.open_example(examples_dir() / "fit_roof.json")
    for name in ("rows", "columns"):
        w.scene.edit_param("fit", name, args.size)
    _spin(app, lambda: idle() and w.evaluation.state("fit") is not None
          and w.evaluation.state("fit").status in ("ok", "warning"))
    w.scene.select_nodes(["fit"])
    w.vertex_drag.set_enabled(True)
    vp, view = w.viewport, w.viewport.view_widget
    _spin(app, lambda: idle() and not vp._timer.isActive())
    renders: list[float] = []
    vp.rendered.connect(lambda: renders.append(time.perf_counter()))

    net = np.array(w.evaluation.values("fit")["net"].points)
    mid = (args.size // 2, args.size // 2)
    x, y = vp.project(net[mid])[0]
    undo = w.undo_stack.count()
    _mouse(view, "press", x, y)
    assert w.vertex_drag.drag is not None, "the press did not take the vertex"
    to_result, to_pixels, pins_seq = [], [], []
    for k in range(1, args.steps + 1):
        t0 = time.perf_counter()
        _mouse(view, "move", x, y - 2.0 * k)
        _spin(app, lambda: not (w._eval_timer.isActive() or w.evaluation.busy))
        to_result.append(time.perf_counter() - t0)
        _spin(app, lambda: idle() and not vp._timer.isActive())
        to_pixels.append((renders[-1] if renders and renders[-1] > t0 else time.perf_counter()) - t0)
        pins_seq.append(list(w.graph.node("fit").params["pins"]))
    _mouse(view, "release", x, y - 2.0 * args.steps)
    assert w.undo_stack.count() == undo + 1, "the drag was not one undo step"
    f = np.array(w.evaluation.values("fit")["net"].points)
    from nodes.geometry.analysis import smoothness

    certificate = max(smoothness(f).values())
    target = np.array(pins_seq[-1][0][2:])
    moved = float(np.linalg.norm(f[mid] - net[mid]))
    w.hide()  # (closing would ask about the unsaved drag)
    return {"to_result": to_result, "to_pixels": to_pixels, "pins": pins_seq, "certificate": certificate,
            "reached": float(np.linalg.norm(f[mid] - target)), "moved": moved}


def fit_alone(pins_seq, size: int) -> list[float]:
    """The same pins on the library node alone, warm from its cache (its first solve cold, not timed)."""
    from graph_engine.cache import Cache
    from graph_engine.fileformat import load
    from graph_engine.node import NodeContext
    from nodes.fit import Fit

    g = load(ROOT / "examples" / "fit_roof.json")
    from graph_engine import Evaluator

    ev = Evaluator(g)
    ev.evaluate(["roof"])
    target = ev.values("roof")["mesh"]
    params = dict(g.node("fit").params)
    params.update(rows=size, columns=size)
    values = {p.name: params.get(p.name, p.default) for p in Fit.params}
    cache = Cache()
    Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=target, **values)
    times = []
    for pins in pins_seq:
        t0 = time.perf_counter()
        Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=target, **dict(values, pins=pins))
        times.append(time.perf_counter() - t0)
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--size", type=int, default=17)
    args = ap.parse_args(argv)
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    got = studio_drag(app, args)
    alone = fit_alone(got["pins"], args.size)
    ms = lambda s: 1e3 * s  # noqa: E731
    step, pix, fit = (ms(statistics.median(v)) for v in (got["to_result"], got["to_pixels"], alone))
    print(f"drag_step_ms={step:.1f}")
    print(f"drag_step_max_ms={ms(max(got['to_result'])):.1f}")
    print(f"drag_to_pixels_ms={pix:.1f}")
    print(f"drag_to_pixels_max_ms={ms(max(got['to_pixels'])):.1f}")
    print(f"fit_warm_step_ms={fit:.1f}")
    print(f"fit_warm_step_max_ms={ms(max(alone)):.1f}")
    print(f"drag_step_over_fit={step / fit:.2f}")
    print(f"drag_goal_met={ms(max(got['to_result'])) <= 100}")
    print(f"drag_vertex_moved_m={got['moved']:.3f}")
    print(f"drag_vertex_off_pin_m={got['reached']:.2e}")
    print(f"drag_smoothness_certificate={got['certificate']:.1e}")
    print(f"load_average={os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
