"""The studio at work: slider to pixels on the 3D view, and a 2000 x 2000 net opened, shown and cancelled.

Two measurements, each through the studio itself (its main window, its evaluation
worker, its preview worker, its viewport), measured side by side in one run:

1. **Slider to pixels.** A Thomsen net (``--size``, default 100 x 100) ->
   ``transform.lelievre`` -> ``surface.bilinear`` (``--samples`` 4: a 397 x 397
   vertex grid, 313 632 triangles), only the mesh previewed. One frame is a
   value set on alpha's slider in the inspector until the 3D view has rendered
   the new mesh: evaluation, preview, copy into the viewport's buffers and the
   render, all of it, with the event loop running as in the studio (not polled).
   Side by side, frame by frame: ``bare_render_ms``, pyvista
   rendering the same mesh alone (its points changed, rendered and read back,
   in a plotter of the same size and kind). Printed:

   * ``slider_to_pixels_ms`` and ``bare_render_ms`` (medians) and their ratio;
     goal: slider_to_pixels <= 1.3 x bare_render + 15 ms;
   * the parts, one after the other: ``edit_ms`` (the slider's value until the
     evaluation starts: the inspector, the undo stack, the repaint of the
     window's widgets), ``evaluation_ms`` (the engine: the kernel and its
     caching), ``preview_ms`` (from the evaluation's end until the viewport's
     VTK buffers hold the evaluated mesh: the preview worker and the copy in
     place; 0 where the preview, built as soon as its node finished, was
     ready before the evaluation ended) and
     ``studio_render_ms`` (the render and read-back).

2. **A 2000 x 2000 net** (``--scale``), in a child process of its own so its
   memory is its own: ``examples/thomsen.json`` with u_count = v_count = 2000
   and every node's preview on is opened, evaluated and shown, then alpha is
   changed and the evaluation cancelled 0.7 s after it began. Printed:

   * ``event_loop_p99_ms_2000``: the 99th percentile, over the time from
     opening until everything is shown, of how long the event loop would take
     to answer (a 10 ms timer's intervals; a random moment inside an interval of
     length d waits up to d); goal <= 50;
   * ``cancel_ms_2000``: Cancel (what Esc does) until the studio is idle again
     (goal <= 300), and ``cancel_worker_ms_2000`` until the evaluation's worker
     has stopped;
   * ``peak_rss_gib_2000``: the child's peak resident memory (goal <= 3).

Software OpenGL on a shared machine varies by 2x from run to run: the goals are
reported with the load average, never asserted.

Run: ``.venv/bin/python benchmarks/bench_viewport.py [--frames 20] [--size 100] [--samples 4] [--scale 2000]``
(``--scale 0`` skips part 2; the off-screen viewport; with ``--interactive`` under
``QT_QPA_PLATFORM=xcb xvfb-run -a`` the interactive one: the studio's native window, or pyvistaqt's
QtInteractor with ``HYPARFLOW_VIEW=opengl-widget``; the bare render uses the same kind of window).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("HYPARFLOW_NO_AUTOSAVE_PROMPT", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _window(app, interactive: bool):
    from PySide6.QtCore import QSettings

    from gui.qt_main_window import QtMainWindow

    folder = Path(tempfile.mkdtemp(prefix="hyparflow-bench-"))
    w = QtMainWindow(settings=QSettings(str(folder / "studio.ini"), QSettings.IniFormat),
                     recovery_directory=folder / "recovery", plots=True)
    w.resize(1600, 1000)
    w.show()
    for _ in range(5):
        app.processEvents()
        time.sleep(0.01)
    if w.viewport.interactive != interactive:
        raise SystemExit(f"bench_viewport: the viewport is {'' if w.viewport.interactive else 'not '}interactive; "
                         "--interactive needs QT_QPA_PLATFORM=xcb and an X server (xvfb-run -a)")
    return w


def _idle(w) -> bool:
    return not (w._eval_timer.isActive() or w.evaluation.busy or w.previews.busy
                or (w.plots is not None and w.plots.pending) or w.scene.pending)


def _spin(app, until, timeout: float = 120.0) -> None:
    deadline = time.perf_counter() + timeout
    while not until():
        if time.perf_counter() > deadline:
            raise SystemExit("bench_viewport: timed out")
        app.processEvents()
        time.sleep(0.0005)


def _run_until(until, wake, timeout: float = 120.0) -> None:
    """Run the event loop, as the studio's does (blocked in the system's wait while nothing is due,
    its worker threads holding the interpreter undisturbed), until ``until()``: it is checked
    whenever one of the signals ``wake`` fires, and every 20 ms."""
    from PySide6.QtCore import QEventLoop, QTimer

    if until():
        return
    loop = QEventLoop()
    timed_out = []

    def check(*_):
        if until():
            loop.quit()

    def give_up():
        timed_out.append(True)
        loop.quit()

    poll = QTimer()
    poll.setInterval(20)
    poll.timeout.connect(check)
    deadline = QTimer()
    deadline.setSingleShot(True)
    deadline.timeout.connect(give_up)
    for signal in wake:
        signal.connect(check)
    poll.start()
    deadline.start(int(1000 * timeout))
    try:
        loop.exec()
    finally:
        poll.stop()
        deadline.stop()
        for signal in wake:
            signal.disconnect(check)
    if timed_out:
        raise SystemExit("bench_viewport: timed out")


# ----------------------------------------------------------------------------- 1. slider to pixels

def slider_to_pixels(app, args) -> dict:
    import pyvista as pv

    from graph_engine import Graph

    w = _window(app, args.interactive)
    g = Graph(w.registry)
    g.add_node("net.thomsen", "thomsen", params={"alpha": 0.6, "u_count": args.size, "v_count": args.size})
    g.add_node("transform.lelievre", "lelievre")
    g.add_node("surface.bilinear", "mesh", params={"samples": args.samples})
    g.link("thomsen.net", "lelievre.normals")
    g.link("lelievre.net", "mesh.net")
    g.set_preview("thomsen", False)
    g.set_preview("lelievre", False)
    w._set_document(g, None)
    if not w.wait_for_evaluation(300):
        raise SystemExit("bench_viewport: the first evaluation did not finish")
    vp = w.viewport
    shown = vp.actors_for("mesh")["mesh"]
    mesh = w.evaluation.values("mesh")["mesh"]
    print(f"net {args.size} x {args.size}, samples {args.samples}: mesh {len(mesh.vertices):,} vertices, "
          f"{len(mesh.triangles):,} triangles; shown {shown.n_points:,} points; viewport "
          f"{vp.plotter.window_size[0]} x {vp.plotter.window_size[1]} "
          f"({ {'native': 'native window', 'opengl-widget': 'QtInteractor'}.get(vp.view_kind, 'off-screen')})")
    w.scene.select_nodes(["thomsen"])  # its own preview is off: the selection outlines nothing
    slider = w.inspector.editors["alpha"].slider

    # the same mesh alone, in a plotter of the same kind and size
    bare_ds = shown.copy(deep=True)
    if vp.view_kind == "native":   # a native X window of its own, as the studio's view on X11
        from gui.qt_native_view import NativeView

        bare = NativeView(None)
        bare.widget.resize(*vp.plotter.window_size)
        bare.widget.show()
        app.processEvents()
    elif vp.interactive:
        from pyvistaqt import QtInteractor

        bare = QtInteractor(None, off_screen=False, auto_update=False, multi_samples=0)
        bare.resize(*vp.plotter.window_size)
        bare.show()
        app.processEvents()
    else:
        bare = pv.Plotter(off_screen=True, window_size=tuple(vp.plotter.window_size))
        bare.render_window.SetMultiSamples(0)  # as the studio's frames
    bare.set_background("#1b1e23")
    bare.add_mesh(bare_ds, **{k: v for k, v in vp._items["mesh"]["mesh"].visual.style.items()
                              if k not in ("scalars", "show_scalar_bar")})
    bare.camera_position = vp.plotter.camera_position
    bare.render()

    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    def bare_frame(shown_now, fxaa: bool) -> float:
        bare.renderer.SetUseFXAA(fxaa)  # the same anti-aliasing as the studio's frame
        points = np.asarray(shown_now.points)
        if shown_now.n_points != bare_ds.n_points:
            # the studio's level of detail follows the measured frame cost, so the shown mesh may
            # change size between frames: the bare mesh follows it (outside the timing)
            bare_ds.copy_from(shown_now, deep=True)
        t0 = time.perf_counter()
        np.copyto(bare_ds.points, points)
        bare_ds.GetPoints().Modified()
        bare_ds.Modified()
        if vp.interactive:
            bare._render()
        else:  # render and read the frame back, as the studio's off-screen picture is
            bare.render_window.Render()
            grab = vtkWindowToImageFilter()
            grab.SetInput(bare.render_window)
            grab.SetInputBufferTypeToRGB()
            grab.ReadFrontBufferOff()
            grab.ShouldRerenderOff()
            grab.Update()
        return time.perf_counter() - t0

    rendered = []
    vp.rendered.connect(lambda: rendered.append(time.perf_counter()))
    delivered = []
    w.previews.ready.connect(lambda node_id, preview: delivered.append(time.perf_counter()))
    started = []
    w.evaluation.started.connect(lambda: started.append(time.perf_counter()))
    total, edit, evaluation, preview, render, bare_ms = [], [], [], [], [], []
    vtk_before, ours_before = vp.vtk_renders, vp.render_count
    positions = np.linspace(0.3, 0.6, args.frames + 1) * slider.maximum()
    for k, pos in enumerate(positions):
        rendered.clear()
        delivered.clear()
        started.clear()
        t0 = time.perf_counter()
        slider.setValue(int(pos))  # what a groove click does: one new value
        _run_until(lambda: _idle(w) and delivered and rendered and rendered[-1] > delivered[-1],
                   (vp.rendered, w.previews.idle))
        t1 = rendered[-1]
        if k:  # the first frame warms up
            total.append(t1 - t0)
            edit.append(started[-1] - t0)
            evaluation.append(w.evaluation.last_time)
            # the preview is built as its node finishes, so it may be ready before the evaluation's end
            preview.append(max(0.0, delivered[-1] - started[-1] - w.evaluation.last_time))
            render.append(vp.render_times[-1])
            bare_ms.append(bare_frame(vp.actors_for("mesh")["mesh"], bool(vp.plotter.renderer.GetUseFXAA())))
        time.sleep(0.02)
        app.processEvents()
    ms = lambda xs: 1000.0 * statistics.median(xs)  # noqa: E731
    frames = len(positions)
    print(f"renders per frame: {(vp.vtk_renders - vtk_before) / frames:.2f} of the render window, "
          f"{(vp.render_count - ours_before) / frames:.2f} asked for by the viewport")
    out = {"slider_to_pixels_ms": ms(total), "bare_render_ms": ms(bare_ms), "edit_ms": ms(edit),
           "evaluation_ms": ms(evaluation),
           "preview_ms": ms(preview), "studio_render_ms": ms(render), "frames": len(total)}
    bare.close()
    w._on_shutdown()
    w.hide()
    return out


# ----------------------------------------------------------------------------- 2. a 2000 x 2000 net

def _time_weighted_p99(intervals) -> float:
    """The 99th percentile of the wait of a random moment: in an interval of length d it waits U(0, d)."""
    d = np.sort(np.asarray(intervals, dtype=float))
    if not len(d):
        return 0.0
    # P(wait > x) = sum over intervals of max(d - x, 0) / sum(d); find x with P = 1 %
    total = d.sum()
    lo, hi = 0.0, float(d[-1])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.maximum(d - mid, 0.0).sum() / total > 0.01:
            lo = mid
        else:
            hi = mid
    return hi


class _StackSampler:
    """Samples the main thread's stack every ``period`` seconds from a helper thread, to tell what ran in
    the event loop's long waits (``--stalls``): each sample is (time, the innermost frames in the project)."""

    def __init__(self, period: float = 0.002):
        import threading

        self.period, self.samples, self._stop = period, [], threading.Event()
        self._main = threading.main_thread().ident
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        root = str(ROOT)
        while not self._stop.wait(self.period):
            frame = sys._current_frames().get(self._main)
            stack = []
            while frame is not None:
                code = frame.f_code
                if code.co_filename.startswith(root) and "benchmarks" not in code.co_filename:
                    stack.append(f"{Path(code.co_filename).stem}.{code.co_name}:{frame.f_lineno}")
                frame = frame.f_back
            self.samples.append((time.perf_counter(), tuple(stack[:4])))

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def report(self, gaps, threshold: float = 0.04) -> list[str]:
        """One line per wait longer than ``threshold``: when, how long, and the stacks sampled in it."""
        from collections import Counter

        lines = []
        for start, end in gaps:
            if end - start < threshold:
                continue
            seen = Counter(stack for t, stack in self.samples if start <= t <= end)
            top = "; ".join(f"{n}x {' < '.join(stack) or '(outside the project)'}" for stack, n in seen.most_common(3))
            lines.append(f"  {1000 * (end - start):5.0f} ms at +{start - gaps[0][0]:6.2f} s: {top}")
        return lines


def at_scale(app, args) -> dict:
    from contextlib import nullcontext

    from PySide6.QtCore import QTimer

    from graph_engine import fileformat

    w = _window(app, args.interactive)
    g = fileformat.load(ROOT / "examples" / "thomsen.json", registry=w.registry)
    for node_id in g.node_ids():
        g.set_preview(node_id, True)
    g.set_param("normals", "u_count", args.scale)
    g.set_param("normals", "v_count", args.scale)
    ticks, gaps = [], []
    last = [time.perf_counter()]

    def tick():
        now = time.perf_counter()
        ticks.append(now - last[0])
        gaps.append((last[0], now))
        last[0] = now

    timer = QTimer()
    timer.timeout.connect(tick)
    timer.start(10)
    app.processEvents()
    t0 = time.perf_counter()
    last[0] = t0
    sampler = _StackSampler() if args.stalls else None
    with sampler or nullcontext():
        w._set_document(g, None, example="thomsen.json")
        _spin(app, lambda: _idle(w), timeout=1800)
        _spin(app, lambda: time.perf_counter() - t0 > 0 and w.viewport._timer.isActive() is False, timeout=60)
        shown_at = time.perf_counter()
        end = shown_at + 1.0                               # and a second after, for the last frames
        while time.perf_counter() < end:
            app.processEvents()
            time.sleep(0.001)
        timer.stop()
    if sampler is not None:
        print("waits over 40 ms, with the stacks sampled in them:", *sampler.report(gaps), sep="\n", file=sys.stderr)
    states = {n: s.status for n, s in w.evaluation.states.items()}
    notes = w.viewport.notes()

    # cancel 0.7 s into a new evaluation
    w.scene.edit_param("normals", "alpha", 0.7)
    _spin(app, lambda: w.evaluation.busy, timeout=30)
    started = time.perf_counter()
    while time.perf_counter() - started < 0.7:
        app.processEvents()
        time.sleep(0.002)
    future = w.evaluation._future
    c0 = time.perf_counter()
    w.cancel_action.trigger()
    _spin(app, lambda: not w.evaluation.busy, timeout=600)
    idle_ms = 1000 * (time.perf_counter() - c0)
    if future is not None:
        while not future.done():
            time.sleep(0.001)
    worker_ms = 1000 * (time.perf_counter() - c0)
    cancelled = {n: s.status for n, s in w.evaluation.states.items() if s.status != states.get(n)}
    w._on_shutdown()
    return {"event_loop_p99_ms": 1000 * _time_weighted_p99(ticks), "event_loop_max_ms": 1000 * max(ticks),
            "open_to_shown_s": shown_at - t0, "cancel_ms": idle_ms, "cancel_worker_ms": worker_ms,
            "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
            "states": states, "changed_by_cancel": cancelled, "notes": notes,
            "renders": w.viewport.render_count}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--size", type=int, default=100, help="net size M = N of the slider graph")
    ap.add_argument("--samples", type=int, default=4, help="cells per patch side (surface.bilinear samples)")
    ap.add_argument("--scale", type=int, default=2000, help="net size of part 2 (0: skip it)")
    ap.add_argument("--interactive", action="store_true",
                    help="use the interactive viewport (HYPARFLOW_VIEW chooses its kind; needs an X server: "
                         "QT_QPA_PLATFORM=xcb xvfb-run -a ...)")
    ap.add_argument("--stalls", action="store_true",
                    help="part 2: list the event loop's waits over 40 ms with the main thread's stacks sampled in them")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))

    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    from gui.theme import apply_dark_theme

    apply_dark_theme(app)
    if args.child:
        print(json.dumps(at_scale(app, args)))
        return 0

    r = slider_to_pixels(app, args)
    goal = 1.3 * r["bare_render_ms"] + 15.0
    print(f"edit_ms={r['edit_ms']:.1f}  evaluation_ms={r['evaluation_ms']:.1f}  preview_ms={r['preview_ms']:.1f}  "
          f"studio_render_ms={r['studio_render_ms']:.1f}  (medians over {r['frames']} frames)")
    print(f"bare_render_ms={r['bare_render_ms']:.1f}")
    print(f"slider_to_pixels_ms={r['slider_to_pixels_ms']:.1f}  (goal <= 1.3 x bare_render + 15 = {goal:.1f}: "
          f"{'met' if r['slider_to_pixels_ms'] <= goal else 'NOT met'}; load average {os.getloadavg()[0]:.2f})")
    print(f"slider_to_pixels_over_bare_render={r['slider_to_pixels_ms'] / r['bare_render_ms']:.2f}")

    if args.scale:
        cmd = [sys.executable, __file__, "--child", "--scale", str(args.scale)]
        cmd += ["--interactive"] * args.interactive + ["--stalls"] * args.stalls
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
        if args.stalls:
            print(proc.stderr.split("waits over 40 ms", 1)[-1][-6000:], file=sys.stderr)
        if proc.returncode != 0:
            print(proc.stderr[-3000:], file=sys.stderr)
            raise SystemExit(f"bench_viewport: the {args.scale} x {args.scale} run failed")
        s = json.loads(proc.stdout.strip().splitlines()[-1])
        n = args.scale
        load = os.getloadavg()[0]
        print(f"{n} x {n} thomsen, every preview on: shown {s['open_to_shown_s']:.1f} s after opening, "
              f"{s['renders']} renders; states {sorted(set(s['states'].values()))}")
        for node_id, note in sorted(s["notes"].items()):
            print(f"  {node_id}: {note}")
        print(f"event_loop_p99_ms_{n}={s['event_loop_p99_ms']:.1f}  (goal <= 50: "
              f"{'met' if s['event_loop_p99_ms'] <= 50 else 'NOT met'}; longest wait {s['event_loop_max_ms']:.0f} ms; "
              f"load average {load:.2f})")
        print(f"cancel_ms_{n}={s['cancel_ms']:.0f}  (goal <= 300: {'met' if s['cancel_ms'] <= 300 else 'NOT met'}); "
              f"cancel_worker_ms_{n}={s['cancel_worker_ms']:.0f}; nodes left stale: "
              f"{sorted(k for k, v in s['changed_by_cancel'].items() if v == 'stale')}")
        met = "met" if s["peak_rss_gib"] <= 3 else "NOT met"
        print(f"peak_rss_gib_{n}={s['peak_rss_gib']:.2f}  (goal <= 3: {met})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
