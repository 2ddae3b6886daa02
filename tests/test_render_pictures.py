"""Pictures: a scene gives the same picture whatever was rendered before; a fine grid is drawn as its sub-grid."""
from __future__ import annotations

import numpy as np

from nodes import render
from nodes.geometry import bilinear_mesh, lelievre, thomsen_type1
from nodes.types import Mesh


def test_the_same_scene_twice_is_the_same_picture():
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))
    a = render.render_image(net=f, width=160, height=120)
    render.render_image(net=lelievre(thomsen_type1(0.5, u_count=5, v_count=7)), width=90, height=70,
                        background="dark", view="top")
    b = render.render_image(net=f, width=160, height=120)
    assert np.array_equal(a, b)


def test_a_grid_finer_than_the_picture_is_drawn_as_its_sub_grid(monkeypatch):
    f = lelievre(thomsen_type1(0.6, u_count=17, v_count=17))
    v, t, n = bilinear_mesh(f, 8)
    mesh = Mesh(v, t, n, grid_shape=(129, 129), scalars={"z": v[:, 2]})
    assert render.PIXELS_PER_CELL == 2
    sub = render.picture_mesh(mesh, 60, 40)
    rows = np.r_[np.arange(0, 129, 5), 128]  # cells 2 pixels wide: every fifth row and column (128 / 30) and the last
    assert sub.grid_shape == (27, 27) and len(sub.triangles) == 2 * 26 * 26
    assert np.array_equal(sub.vertices.reshape(27, 27, 3), v.reshape(129, 129, 3)[np.ix_(rows, rows)])
    assert np.array_equal(sub.scalars["z"], sub.vertices[:, 2]) and sub.normals.shape == sub.vertices.shape
    assert render.picture_mesh(mesh, 400, 100) is mesh  # cells of 2 pixels or more already: drawn as it is
    assert render.picture_mesh(mesh, 200, 100).grid_shape == (65, 65)
    drawn = render.render_image(mesh=mesh, width=60, height=40)
    monkeypatch.setattr(render, "picture_mesh", lambda m, w, h: m)
    full = render.render_image(mesh=mesh, width=60, height=40)
    # alike but for a few silhouette pixels (2.25 samples a pixel: a sample more or less there is ~30 grey levels)
    assert np.abs(drawn.astype(int) - full).max() <= 32 and np.abs(drawn.astype(int) - full).mean() < 1.0


def test_the_sub_grid_normals_are_float32_and_draw_the_same_picture(monkeypatch):
    """VTK draws normals as float32: the sub-grid hands them over so (half the memory), the picture to the bit."""
    f = lelievre(thomsen_type1(0.6, u_count=17, v_count=17))
    v, t, n = bilinear_mesh(f, 8)
    mesh = Mesh(v, t, n, grid_shape=(129, 129))
    sub = render.picture_mesh(mesh, 60, 40)
    assert sub.normals.dtype == np.float32 and sub.vertices.dtype == np.float64
    drawn = render.render_image(mesh=mesh, width=60, height=40)
    wide = render.picture_mesh

    def float64_normals(m, w, h):
        s = wide(m, w, h)
        return Mesh(s.vertices, s.triangles, s.normals.astype(np.float64), grid_shape=s.grid_shape)

    monkeypatch.setattr(render, "picture_mesh", float64_normals)
    assert np.array_equal(drawn, render.render_image(mesh=mesh, width=60, height=40))


# ------------------------------------------------------------------ drawn by VTK itself, looking as before


def _scenes():
    from nodes.geometry import rulings, twist
    from nodes.types import Field, Lines

    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=11))
    v, t, n = bilinear_mesh(f, 4)
    return {
        "mesh and net": dict(mesh=Mesh(v, t, n, grid_shape=(33, 41)), net=f),
        "net, dark, rulings": dict(net=f, lines=Lines(rulings(f, 2)), background="dark"),
        "net from the top": dict(net=f, view="top", background="white"),
        "vertex field": dict(field=Field(f, f[..., 2], "vertex", "z", "m"), net=f),
        "face field": dict(field=Field(f, twist(f), "face", "twist", "")),
        "edge field": dict(field=Field(f, np.linalg.norm(f[1:] - f[:-1], axis=-1), "edge_u", "length", "m")),
    }


def _seen(a: np.ndarray) -> np.ndarray:
    """A picture as seen from a little further off (a Gaussian blur of one pixel): where the anti-aliasing put its
    samples no longer shows, shapes, shading and line weights do."""
    from PIL import Image, ImageFilter

    return np.asarray(Image.fromarray(np.ascontiguousarray(a)).filter(ImageFilter.GaussianBlur(1.0))).astype(int)


def _looks_the_same(a: np.ndarray, b: np.ndarray) -> bool:
    d = np.abs(_seen(a) - _seen(b)).max(axis=2)
    return a.shape == b.shape and d.mean() < 2.0 and (d > 16).mean() < 0.015


def _ink(a: np.ndarray) -> np.ndarray:
    """The pixels far from the (vertical gradient) background, read off the picture's left column."""
    return (np.abs(a.astype(int) - a[:, :1].astype(int)).max(axis=2) > 60)


def test_pictures_look_as_the_pyvista_renderer_drew_them():
    """The same scenes through the pyvista renderer the pictures were first drawn with (tests/reference_render.py),
    whose anti-aliasing was VTK's SSAA pass (drawn at 2.24 times the size, a Lanczos filter down): the drawing looks
    the same (within two grey levels on average, seen a pixel's blur off; a net turned by 1 degree is 3 off), and a
    scalar bar's text is the same size (drawn at twice the resolution now, a touch crisper)."""
    import reference_render as before

    for name, scene in _scenes().items():
        a = render.render_image(**scene, width=240, height=180)
        b = before.render_image(**scene, width=240, height=180)
        assert a.shape == (180, 240, 3), name
        drawing = slice(None, 168) if "field" in scene else slice(None)  # the scalar bar and its title: right 30 %
        assert _looks_the_same(a[:, drawing], b[:, drawing]), name
        assert len(np.unique(a.reshape(-1, 3), axis=0)) > 100, name  # a picture, not a blank
        if "field" in scene:  # the bar's title as tall (its top row within 2 px: 7 px lower at half the size)
            top_a, top_b = (int(np.nonzero(_ink(p[:, 168:]).any(axis=1))[0][0]) for p in (a, b))
            assert abs(top_a - top_b) <= 2, (name, top_a, top_b)
    # the negative controls: the same net a little turned, or not anti-aliased, does not look the same
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=11))
    b = before.render_image(net=f, width=240, height=180)
    assert _looks_the_same(render.render_image(net=f, width=240, height=180), b)
    assert not _looks_the_same(render.render_image(net=f @ np.array([[1, 0.02, 0], [-0.02, 1, 0], [0, 0, 1.0]]),
                                                   width=240, height=180), b)
    assert not _looks_the_same(render.render_image(net=f, width=240, height=180, anti_aliasing=False), b)


def test_a_picture_loads_neither_pyvista_nor_matplotlib_and_a_run_without_one_loads_no_vtk(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    picture = ("import sys; import numpy as np; from nodes.render import render_image; "
               "i, j = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5), indexing='ij'); "
               "img = render_image(net=np.stack([i, j, i * j], axis=-1), width=64, height=48); "
               "loaded = {m.split('.')[0] for m in sys.modules}; "
               "print(img.shape, sorted(loaded & {'pyvista', 'matplotlib', 'vtkmodules'}), "
               "'vtkmodules.vtkRenderingAnnotation' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", picture], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "(48, 64, 3) ['vtkmodules'] False", out  # VTK's scalar bar only for a field
    # the flagship without its picture: every other export, and no VTK at all
    root = Path(__file__).resolve().parents[1]
    g = json.loads((root / "examples" / "thomsen.json").read_text())
    g["nodes"] = [n for n in g["nodes"] if n["type"] != "export.image"]
    ids = {n["id"] for n in g["nodes"]}
    g["links"] = [lk for lk in g["links"] if lk["to"].split(".")[0] in ids]
    g["layout"] = {k: v for k, v in g["layout"].items() if k in ids}
    path = tmp_path / "no_picture.json"
    path.write_text(json.dumps(g))
    run = ("import sys; from graph_engine.cli import main\n"
           "try:\n    main(['run', sys.argv[1], '--out', sys.argv[2]])\n"
           "except SystemExit as exc:\n    assert not exc.code\n"
           "print(sorted(m for m in sys.modules if m.split('.')[0] in ('vtkmodules', 'vtk', 'pyvista', 'matplotlib')))")
    res = subprocess.run([sys.executable, "-c", run, str(path), str(tmp_path / "out")], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip().splitlines()[-1] == "[]", res.stdout
    assert (tmp_path / "out" / "thomsen.obj").exists() and not (tmp_path / "out" / "thomsen.png").exists()


# ------------------------------------------------------------------ one render window a thread, reused


def test_a_reused_window_draws_what_a_fresh_one_draws():
    """Pictures on one thread share its render window: after other scenes (larger, with a field and its scalar bar,
    dark, from the top, anti-aliasing off) a scene is drawn to the bit as a fresh window (another thread's) draws it."""
    import threading

    from nodes.types import Field

    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=11))
    g = lelievre(thomsen_type1(0.5, u_count=5, v_count=7))
    render.render_image(net=g, width=40, height=30)  # this thread's window exists
    made = render.WINDOWS_MADE
    render.render_image(field=Field(g, g[..., 2], "vertex", "z", "m"), net=g, width=320, height=200, view="front")
    render.render_image(net=g, width=90, height=70, background="dark", view="top", anti_aliasing=False)
    render.render_image(field=Field(g, np.linalg.norm(g[1:] - g[:-1], axis=-1), "edge_u", "length", "m"))
    reused = render.render_image(net=f, width=160, height=120)
    assert render.WINDOWS_MADE == made  # one window for all of them
    fresh = []
    worker = threading.Thread(target=lambda: fresh.append(render.render_image(net=f, width=160, height=120)))
    worker.start()
    worker.join()
    assert render.WINDOWS_MADE == made + 1  # the thread's own, released as it ended
    assert np.array_equal(reused, fresh[0])


def test_a_large_or_failed_picture_releases_its_window(monkeypatch):
    f = lelievre(thomsen_type1(0.6, u_count=5, v_count=5))
    a = render.render_image(net=f, width=64, height=48)
    made = render.WINDOWS_MADE
    window = round(render.SUPERSAMPLING * 64) * round(render.SUPERSAMPLING * 48)
    monkeypatch.setattr(render, "KEEP_WINDOW_PIXELS", window - 1)  # this picture's window too large to keep
    assert np.array_equal(render.render_image(net=f, width=64, height=48), a)
    assert render._LOCAL.window is None  # released after it
    assert np.array_equal(render.render_image(net=f, width=64, height=48), a)
    assert render._LOCAL.window is None and render.WINDOWS_MADE == made + 1  # made afresh, released again
    monkeypatch.undo()
    render.render_image(net=f, width=64, height=48)
    assert render._LOCAL.window is not None and render.WINDOWS_MADE == made + 2  # kept
    monkeypatch.setattr(render, "frame_camera", lambda *a, **k: 1 / 0)
    try:
        render.render_image(net=f, width=64, height=48)
    except ZeroDivisionError:
        pass
    assert render._LOCAL.window is None  # a render that failed half-way: its window is not kept
    monkeypatch.undo()
    assert np.array_equal(render.render_image(net=f, width=64, height=48), a)


def test_windows_on_threads_and_forks_are_released_cleanly_at_exit():
    """The main thread's window before a fork (the child draws with its own) and at exit; a pool thread's as the pool
    ends at exit; a daemon thread still holding one at exit: the process ends with 0 and says nothing."""
    import subprocess
    import sys

    script = """if True:
        import os, sys, threading
        from concurrent.futures import ThreadPoolExecutor
        import numpy as np
        from nodes import render
        from nodes.geometry import lelievre, thomsen_type1
        f = lelievre(thomsen_type1(0.6, u_count=5, v_count=5))
        draw = lambda: render.render_image(net=f, width=64, height=48)
        a = draw()
        pid = os.fork()
        if pid == 0:  # the child: a window of its own, released at its exit
            sys.exit(0 if np.array_equal(draw(), a) and render._LOCAL.window.pid == os.getpid() else 3)
        child = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
        same = [np.array_equal(draw(), a)]
        pool = ThreadPoolExecutor(1)  # as the studio's evaluation thread: alive until the exit
        same += [np.array_equal(pool.submit(draw).result(), a) for _ in range(2)]
        held, hold = [], threading.Event()
        def daemon():
            held.append(draw())
            hold.wait()
        threading.Thread(target=daemon, daemon=True).start()
        while not held:
            threading.Event().wait(0.01)
        same.append(np.array_equal(held[0], a))
        print(child, same, render.WINDOWS_MADE)
    """
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stderr == "", (res.returncode, res.stderr)
    # windows: the main thread's, again after the fork released it, the pool thread's, the daemon thread's
    assert res.stdout.split() == ["0", "[True,", "True,", "True,", "True]", "4"], res.stdout


def test_the_egl_window_is_made_directly_and_draws_what_the_factory_s_draws(monkeypatch):
    """With EGL asked for, the window is VTK's EGL window made with its context at once (not the factory's, which makes
    and tears down an EGL display of its own first); one that cannot make its context gives way to the factory's.
    The picture is the same to the bit either way."""
    import threading

    vtk = render.import_vtk()
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))

    def on_a_thread():  # a thread of its own: a window of its own
        out = []
        worker = threading.Thread(target=lambda: out.append((render._thread_window().new,
                                                             render._thread_window().window.GetClassName(),
                                                             render.render_image(net=f, width=160, height=120))))
        worker.start()
        worker.join()
        return out[0]

    new, name, direct = on_a_thread()
    assert not new and name == "vtkEGLRenderWindow"
    monkeypatch.setattr(vtk, "vtkEGLRenderWindow", lambda: _Uninitialized(), raising=False)
    new, name, factory = on_a_thread()  # the EGL context could not be made: the factory's window
    assert new and name == "vtkEGLRenderWindow"
    assert np.array_equal(direct, factory)
    monkeypatch.undo()
    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkSomeOtherWindow")  # another window chosen: the factory's
    made = []
    monkeypatch.setattr(render, "_set_up", lambda window: made.append(window) or window)
    monkeypatch.setattr(vtk, "vtkRenderWindow", lambda: "from the factory", raising=False)
    assert render._new_window(vtk) == ("from the factory", True) and made == ["from the factory"]


class _Uninitialized:
    """An EGL window whose context cannot be made."""

    def __getattr__(self, name):
        return lambda *args: None

    def GetInitialized(self):
        return False


# ------------------------------------------------------------------ the first picture's fixed costs


def test_vtk_is_imported_with_one_listing_of_its_folder_and_no_cyclic_collection():
    """A fresh process's import of VTK's modules: no cyclic collection runs during it (VTK's thousands of new type
    objects set it off about a hundred times), the modules are found by the listing lookup, which answers as VTK's
    glob does for every module VTK lists (and for names it does not have), and afterwards VTK's own lookup and the
    collector are back as they were (left off if it was off)."""
    import subprocess
    import sys

    script = """if True:
        import gc, sys
        from nodes import render
        import vtkmodules
        vtks = vtkmodules.find_lib_path
        runs, found = [], []
        gc.callbacks.append(lambda phase, info: phase == "start" and runs.append(info["generation"]))
        listed = render._listed_lib_path(tuple(vtkmodules.LIB_EXTS))
        render._listed_lib_path = lambda exts: lambda p, n: found.append(n) or listed(p, n)
        if sys.argv[1] == "off":
            gc.disable()
        render.import_vtk()
        after = (vtkmodules.find_lib_path is vtks, gc.isenabled())
        gc.callbacks.clear()
        names = list(vtkmodules.__all__) + ["vtkNoSuchModule", "vtkIO", "vtkCommon"]
        path = list(vtkmodules.__path__)
        same = all(listed(path, n) == vtks(path, n) for n in names)
        print(len(runs), len(found) >= 4, "vtkRenderingOpenGL2" in found, after, same,
              sum(listed(path, n) is not None for n in names) > 20)
    """
    for gc_state, enabled in (("on", True), ("off", False)):
        res = subprocess.run([sys.executable, "-c", script, gc_state], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert res.stdout.split() == ["0", "True", "True", "(True,", f"{enabled})", "True", "True"], res.stdout
    # pyvista (import.mesh's readers) is imported so too, and leaves VTK's lookup and the collector as they were
    script = script.replace("render.import_vtk()", "render.import_pyvista()").replace(
        '"vtkRenderingOpenGL2" in found', '"pyvista" in sys.modules')
    res = subprocess.run([sys.executable, "-c", script, "on"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["0", "True", "True", "(True,", "True)", "True", "True"], res.stdout


def test_an_egl_window_keeps_its_small_surface_and_draws_the_same_picture(monkeypatch):
    """The EGL window's own surface (a pbuffer, never drawn in off-screen) stays the size it was made at while the
    frame is sized for each picture; the pictures (one with a field and its scalar bar) are the same to the bit as
    with the surface made at the frame's size (EGL's own ``SetSize``, the negative control, makes it so)."""
    import ctypes
    import threading

    from nodes.types import Field

    vtk = render.import_vtk()
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))

    def on_a_thread():  # a window of its own, its surface measured on its thread
        out = []

        def draw():
            bar = render.render_image(field=Field(f, f[..., 2], "vertex", "z", "m"), net=f, width=160, height=120)
            img = np.concatenate([render.render_image(net=f, width=64, height=48).ravel(), bar.ravel()])
            window = render._LOCAL.window.window
            window.MakeCurrent()
            try:
                egl = ctypes.CDLL("libEGL.so.1")
                egl.eglGetCurrentDisplay.restype = egl.eglGetCurrentSurface.restype = ctypes.c_void_p
                egl.eglGetCurrentSurface.argtypes = [ctypes.c_int]
                egl.eglQuerySurface.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                                ctypes.POINTER(ctypes.c_int)]
                dpy, surface = egl.eglGetCurrentDisplay(), egl.eglGetCurrentSurface(0x3059)  # EGL_DRAW
                size = [ctypes.c_int(), ctypes.c_int()]
                for key, value in zip((0x3057, 0x3056), size):  # EGL_WIDTH, EGL_HEIGHT
                    egl.eglQuerySurface(dpy, surface, key, ctypes.byref(value))
            finally:
                window.ReleaseCurrent()
            out.append((img, (size[0].value, size[1].value), tuple(window.GetSize()), window.GetClassName()))

        worker = threading.Thread(target=draw)
        worker.start()
        worker.join()
        return out[0]

    kept, surface, frame, name = on_a_thread()
    assert name == "vtkEGLRenderWindow" and frame == (96, 72) and surface == render._EGL_SURFACE
    monkeypatch.setattr(render, "_size_frame", lambda vtk, window, w, h: window.SetSize(w, h))
    resized, surface, frame, _ = on_a_thread()
    assert frame == (96, 72) and surface == (96, 72)
    assert np.array_equal(kept, resized)
    assert vtk.vtkEGLRenderWindow  # the window VTK was asked for


def test_the_listing_lookup_hands_any_other_call_to_vtks_own(monkeypatch):
    """A call the listing does not expect (another signature, or one it cannot answer) goes to VTK's own lookup,
    and VTK's lookup is back afterwards."""
    import sys
    import types

    calls = []

    def vtks(*args, **kwargs):
        calls.append((args, kwargs))
        return "vtk's answer"

    fake = types.SimpleNamespace(find_lib_path=vtks, LIB_EXTS=[".pyd", ".so"])
    monkeypatch.setitem(sys.modules, "vtkmodules", fake)
    with render._quick_vtk_imports():
        lookup = fake.find_lib_path
        assert lookup is not vtks
        assert lookup(["/no/such/folder"], "vtkCommonCore") is None and not calls   # the listing answered
        assert lookup(["/x"], "vtkCommonCore", "extra") == "vtk's answer"
        assert lookup(None, "vtkCommonCore") == "vtk's answer"                        # the listing failed
    assert fake.find_lib_path is vtks
    assert [c[0][-1] for c in calls] == ["extra", "vtkCommonCore"]


def test_the_collector_is_paused_for_the_vtk_import_on_the_main_thread_only(monkeypatch):
    """Off the main thread (a studio's worker) the import leaves the process's collector alone: the studio
    switches automatic collection off and on from the main thread meanwhile."""
    import gc
    import sys
    import threading
    import types

    monkeypatch.setitem(sys.modules, "vtkmodules", types.SimpleNamespace())
    seen = []

    def import_on_a_worker():
        with render._quick_vtk_imports():
            seen.append(gc.isenabled())

    assert gc.isenabled()
    t = threading.Thread(target=import_on_a_worker)
    t.start()
    t.join()
    assert seen == [True] and gc.isenabled()
    with render._quick_vtk_imports():
        seen.append(gc.isenabled())
    assert seen == [True, False] and gc.isenabled()


def test_a_picture_with_a_scalar_bar_frames_its_scene_left_of_the_bar():
    """With a field the scene fills the picture's left 86 % (render.FIELD_REGION), so the surface does not run under
    the scalar bar at 0.88 .. 0.94; without one it is centred in the whole width, as before (the same bits: the
    region's arithmetic is exact at (0, 1))."""
    import vtkmodules.vtkRenderingCore as rc

    pts = np.array([[x, y, z] for x in (0.0, 3.0) for y in (0.0, 1.0) for z in (0.0, 0.5)])

    def projected_x(region):
        ren = rc.vtkRenderer()
        render.frame_camera(ren, (400, 300), "iso", points=pts, region=region)
        m = ren.GetActiveCamera().GetCompositeProjectionTransformMatrix(400 / 300, -1, 1)
        h = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)]) @ np.c_[pts, np.ones(len(pts))].T
        return h[0] / h[3]

    whole = projected_x((0.0, 1.0))
    assert abs(whole.max() + whole.min()) < 1e-4 and 0.8 < whole.max() < 0.95  # centred (6 steps), a 12 % border
    left = projected_x(render.FIELD_REGION)
    assert left.max() <= 2 * render.FIELD_REGION[1] - 1 + 1e-9 < 0.88 * 2 - 1  # left of the bar
    assert left.min() >= -1.0 and left.max() - left.min() > 0.75 * (whole.max() - whole.min())
