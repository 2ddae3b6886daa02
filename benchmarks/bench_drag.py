"""Shaping a fit by hand: a vertex dragged in the studio's 3D view, step by step, to the evaluated net and to pixels.

``examples/fit_roof.json`` with a 17 x 17 net is opened in the studio (its main
window, evaluation worker, preview worker and viewport), the fit selected and
Drag Vertices on. The middle vertex is pressed at its projected screen position
and dragged ``--steps`` times (2 px up each) through the view widget's own
mouse events; each step waits for its result before the next. Printed:

* ``drag_step_ms`` (median) and ``drag_step_max_ms``: from the mouse event to
  the fit's new net in the viewport's data (the fit re-solved warm from its
  last solution, alone, and its preview built and handed to the viewport),
  render excluded; goal <= 100;
* ``drag_first_step_ms``, ``drag_first_step_breakdown`` (the first step's
  timeline, as the medians below) and ``drag_first_over_later_steps``: the
  first step of a drag adds the pin and starts the live solves;
* every step is a live one, as the studio's drag makes it (the fit's param
  ``live_iterations`` set by the drag: at most that many iterations from the
  last solution); ``drag_release_ms``: from the release (the param back at 0)
  to the fit's converged net in the GUI thread, what the user waits for once
  at the end; ``drag_release_full_ms`` to the whole evaluation done and the
  net in the viewport; ``drag_release_solve_ms``, ``drag_release_iterations``
  the fit's compute in it; ``fit_release_ms`` the same solve on the node alone;
* ``drag_full_ms``: to the end of the whole evaluation (the nodes downstream
  of the fit too, which follow the fit's net on screen);
* ``drag_to_pixels_ms``: to the frame that shows the new net (rendered);
* ``breakdown_*_ms`` (medians), the step's timeline: ``edit`` (the mouse event
  handled: the pin set through the undo stack, up to the evaluation request),
  ``queue`` (request to the worker starting), ``fit_solve`` (the fit's compute),
  ``fit_engine`` (the rest of the worker's time to the fit's result),
  ``deliver`` (worker to GUI thread), ``preview`` (the net's preview built and in
  the viewport), ``downstream`` and ``node_<id>`` (computes after the fit);
* ``renders_per_step`` and ``renders_before_net_per_step`` (medians): the frames a
  step draws, and those drawn before its net was in (while the fit solved);
* ``fit_warm_step_ms``: in the same run, the same pins set on the library node
  alone (``Fit.compute`` with its cache, live steps too: the re-solve the studio
  waits for at least), the ratio ``drag_step_over_fit`` and the difference
  ``drag_studio_adds_ms``.

Each step waits for its results before the next mouse move, so the
follow-up of the downstream nodes is never superseded here (a faster drag
cancels it: see the studio's tests). The repaints a step posts are not waited
for: as behind a mouse that keeps moving, they run while the next step's fit
solves. ``breakdown_gui_during_fit_ms`` is the GUI thread's event processing
while the fit solved (it shares the CPUs and the interpreter with the solve).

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


#: (start, end) of the GUI thread's event processing that took over 1 ms (what it did while the fit solved)
_busy: list[tuple[float, float]] = []


def _spin(app, until, timeout: float = 120.0) -> None:
    deadline = time.perf_counter() + timeout
    while not until():
        if time.perf_counter() > deadline:
            raise SystemExit("bench_drag: timed out")
        t = time.perf_counter()
        app.processEvents()
        e = time.perf_counter()
        if e - t > 0.001:
            _busy.append((t, e))
        time.sleep(0.0005)


def _overlap(a: float, b: float) -> float:
    """Seconds of GUI-thread event processing inside [a, b]."""
    return sum(max(0.0, min(e, b) - max(t, a)) for t, e in _busy)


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
    ev = w.evaluation.evaluator
    mid = (args.size // 2, args.size // 2)

    # the timeline of each step: GUI-thread signals and the evaluation worker's own events
    marks: dict[str, float] = {}
    computes: dict[str, float] = {}

    def on_worker_start(targets):  # worker thread
        marks.setdefault("worker_start", time.perf_counter())

    def on_worker_state(node_id, state):  # worker thread
        if node_id == "fit":
            marks.setdefault("fit_done", time.perf_counter())
        if not state.cached and state.status in ("ok", "warning"):
            computes[node_id] = computes.get(node_id, 0.0) + state.time

    def net_in_view() -> bool:
        """The fit's evaluated net (for the pins as they are now) is in the viewport's data."""
        st = ev.state("fit")
        if not st.ok:
            return False
        p = np.asarray(ev.values("fit")["net"].points)[mid]
        for data in vp.actors_for("fit").values():
            pts = np.asarray(getattr(data, "points", np.zeros((0, 3))))
            if len(pts) and float(np.min(np.linalg.norm(pts - p, axis=1))) < 1e-9:
                return True
        return False

    def on_shown():
        if "shown" not in marks and "t0" in marks and net_in_view():
            marks["shown"] = time.perf_counter()

    offs = [ev.events.connect("evaluation_started", on_worker_start),
            ev.events.connect("node_state", on_worker_state)]
    w.evaluation.started.connect(lambda: marks.setdefault("request", time.perf_counter()))
    w.evaluation.node_state.connect(
        lambda node_id, _s: marks.setdefault("fit_gui", time.perf_counter()) if node_id == "fit" else None)
    vp.notes_changed.connect(on_shown)
    renders: list[float] = []
    vp.rendered.connect(lambda: renders.append(time.perf_counter()))

    net = np.array(w.evaluation.values("fit")["net"].points)
    x, y = vp.project(net[mid])[0]
    undo = w.undo_stack.count()
    _mouse(view, "press", x, y)
    assert w.vertex_drag.drag is not None, "the press did not take the vertex"
    steps, pins_seq = [], []
    for k in range(1, args.steps + 1):
        marks.clear()
        computes.clear()
        _busy.clear()
        t0 = marks["t0"] = time.perf_counter()
        _mouse(view, "move", x, y - 2.0 * k)
        _spin(app, lambda: "shown" in marks)
        _spin(app, lambda: not (w._eval_timer.isActive() or w.evaluation.busy))
        full = time.perf_counter()
        _spin(app, lambda: idle() and not vp._timer.isActive())
        pixels = renders[-1] if renders and renders[-1] > t0 else time.perf_counter()
        before_shown = sum(1 for r in renders if t0 < r < marks["shown"])
        steps.append({"renders": sum(1 for r in renders if r > t0), "renders_before_net": before_shown,
                      "step": marks["shown"] - t0, "full": full - t0, "pixels": pixels - t0,
                      "edit": marks["request"] - t0, "queue": marks["worker_start"] - marks["request"],
                      "fit_solve": computes.get("fit", 0.0),
                      "gui_during_fit": _overlap(marks["worker_start"], marks["fit_done"]),
                      "fit_engine": marks["fit_done"] - marks["worker_start"] - computes.get("fit", 0.0),
                      "deliver": marks["fit_gui"] - marks["fit_done"], "preview": marks["shown"] - marks["fit_gui"],
                      "downstream": sum(v for n, v in computes.items() if n != "fit"),
                      "nodes": {n: v for n, v in computes.items() if n != "fit"}})
        pins_seq.append(list(w.graph.node("fit").params["pins"]))
    # the release: live_iterations back at 0, one converged solve from the last live step (what the user waits
    # for once, at the end)
    _spin(app, lambda: idle() and not vp._timer.isActive())
    marks.clear()
    computes.clear()
    t0 = time.perf_counter()
    _mouse(view, "release", x, y - 2.0 * args.steps)
    _spin(app, lambda: "fit_gui" in marks)
    release_fit = marks["fit_gui"] - t0
    _spin(app, lambda: idle() and not vp._timer.isActive() and net_in_view())
    release_full = time.perf_counter() - t0
    release_iterations = ev.values("fit")["iterations"]
    for off in offs:
        off()
    assert w.graph.node("fit").params["live_iterations"] == 0, "the release did not end the live steps"
    assert w.undo_stack.count() == undo + 1, "the drag was not one undo step"
    f = np.array(w.evaluation.values("fit")["net"].points)
    from nodes.geometry.analysis import smoothness

    certificate = max(smoothness(f).values())
    target = np.array(pins_seq[-1][0][2:])
    moved = float(np.linalg.norm(f[mid] - net[mid]))
    w.hide()  # (closing would ask about the unsaved drag)
    return {"steps": steps, "pins": pins_seq, "certificate": certificate,
            "reached": float(np.linalg.norm(f[mid] - target)), "moved": moved, "release_fit": release_fit,
            "release_full": release_full, "release_iterations": release_iterations,
            "release_solve": computes.get("fit", 0.0)}


def fit_alone(pins_seq, size: int) -> list[float]:
    """The same pins on the library node alone, warm from its cache (its first solve cold, not timed), each a live
    step as the studio's (``live_iterations``), and last the release (the param back at 0)."""
    from graph_engine.cache import Cache
    from graph_engine.fileformat import load
    from graph_engine.node import NodeContext
    from gui.qt_vertex_drag import LIVE_ITERATIONS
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
        Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=target,
                      **dict(values, pins=pins, live_iterations=LIVE_ITERATIONS))
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    Fit().compute(NodeContext("fit", "construct.fit", cache=cache), target=target, **dict(values, pins=pins_seq[-1]))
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
    alone, alone_release = alone[:-1], alone[-1]
    steps = got["steps"]

    def med(key):
        return 1e3 * statistics.median(st[key] for st in steps)

    step, fit = med("step"), 1e3 * statistics.median(alone)
    step_max = 1e3 * max(st["step"] for st in steps)
    print(f"drag_step_ms={step:.1f}")
    # the first step of a drag (its first live solve, the pin added, the drag's marker made) against the rest
    first = steps[0]
    print(f"drag_first_step_ms={1e3 * first['step']:.1f}")
    print("drag_first_step_breakdown=" + ",".join(
        f"{key}:{1e3 * first[key]:.1f}" for key in ("edit", "queue", "fit_solve", "gui_during_fit", "fit_engine",
                                                   "deliver", "preview", "downstream"))
          + f",renders:{first['renders']}")
    if len(steps) > 1:
        print(f"drag_first_over_later_steps={first['step'] / statistics.median(st['step'] for st in steps[1:]):.2f}")
    print(f"drag_step_max_ms={step_max:.1f}")
    print("drag_steps_ms=" + ",".join(f"{1e3 * st['step']:.0f}" for st in steps))
    print(f"drag_full_ms={med('full'):.1f}")
    print(f"drag_to_pixels_ms={med('pixels'):.1f}")
    print(f"fit_warm_step_ms={fit:.1f}")
    print(f"fit_warm_step_max_ms={1e3 * max(alone):.1f}")
    print(f"drag_step_over_fit={step / fit:.2f}")
    print(f"drag_studio_adds_ms={step - fit:.1f}")
    print(f"drag_goal_met={step_max <= 100}")
    print(f"drag_release_ms={1e3 * got['release_fit']:.1f}")
    print(f"drag_release_full_ms={1e3 * got['release_full']:.1f}")
    print(f"drag_release_solve_ms={1e3 * got['release_solve']:.1f}")
    print(f"drag_release_iterations={got['release_iterations']}")
    print(f"fit_release_ms={1e3 * alone_release:.1f}")
    # frames a step draws (goal 1: the new net with its pin), and those drawn while the fit was still solving
    print(f"renders_per_step={statistics.median(st['renders'] for st in steps):.0f}")
    print(f"renders_before_net_per_step={statistics.median(st['renders_before_net'] for st in steps):.0f}")
    for key in ("edit", "queue", "fit_solve", "gui_during_fit", "fit_engine", "deliver", "preview", "downstream"):
        print(f"breakdown_{key}_ms={med(key):.1f}")
    for node in sorted({n for st in steps for n in st["nodes"]}):
        print(f"breakdown_node_{node}_ms={1e3 * statistics.median(st['nodes'].get(node, 0.0) for st in steps):.1f}")
    print(f"drag_vertex_moved_m={got['moved']:.3f}")
    print(f"drag_vertex_off_pin_m={got['reached']:.2e}")
    print(f"drag_smoothness_certificate={got['certificate']:.1e}")
    print(f"load_average={os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
