"""Exports and the shipped flagship at scale, each figure a ratio to its limit measured in the same run.

Lines (``name=value``, then the figures behind it and the load average):

* ``obj_mb_per_s``: :func:`~nodes.writers.mesh.write_obj` of the 65 x 65
  flagship's surface mesh (k = 8: 263k vertices with normals, 524k triangles),
  beside ``raw_write_mb_per_s``, the speed of writing the same bytes to the same
  folder in one call.  Goal >= 200 MB/s.  It is the shipped default: the
  text made on ``threads`` threads (``HYPARFLOW_THREADS``, else the CPUs);
  beside it, alternated with it in the same run, ``obj_1thread_mb_per_s``
  (``threads=1``) and ``threads_vs_1``, the one-thread seconds over the
  default's.  ``obj_cpu_s`` is the process's CPU seconds of the default's
  best write and ``obj_cpu_vs_wall`` its CPU over wall seconds: up to the
  number of threads when they ran at once, near 1 when they took turns (the
  GIL, or a busy machine's other processes on the other CPUs).
  ``obj_1thread_wall_vs_cpu``: near 1 the one-thread figure is the
  formatting's own speed; well above 1 the process waited (other processes,
  or the disk).  ``obj_mb_per_s_runs``: every run of both.
  ``obj_gil_share_estimate``: the share of each section's CPU seconds
  (``v``, ``vn``, ``f`` lines) that holds the GIL, estimated as the fixed
  cost of a block of rows (measured on blocks of one row) times the blocks:
  at most 1 / (share + (1 - share) / 2) times faster on two threads, less
  where a thread waits to be woken for the GIL.  ``obj_export_mb_per_s``:
  the same file as ``export.mesh`` writes it (temporary file, ``fsync``,
  rename: what the user waits for, the disk included), beside
  ``raw_synced_mb_per_s``, the same bytes written and fsynced in one call
  (the disk's limit), and ``dirty_mb_before``, the machine's page cache not
  yet on the disk as the line began (other writers' backlog).
* ``rhino_vs_floor``: writing the .3dm model of a 129 x 129 net's patches as
  ``export.rhino`` does (the panel schedule by ``panel_table``, then
  :func:`~nodes.writers.rhino.write_3dm` as shipped: its parts built in
  worker processes, ``processes=`` how many, the fork server's start paid
  in the first repeat, ``first_seconds``, and ``first_vs_floor``: what a
  one-shot run waits for), rulings=0, normals up: 16 384
  patches named ``P i-j`` on the ``patches`` sublayer of the title's layer,
  each with its nine user strings and in the group of its row, and the 258
  net polylines) vs the floor of rhino3dm itself: a loop that only creates
  the same NurbsSurfaces and polylines and adds them with the same
  attributes, setting the same names, the same nine user strings (their
  text made before the clock starts) and the same groups, in one model in
  this process, encoded in memory by rhino3dm and its bytes written to a
  file.  The user asked
  for the user text and the groups, so the floor pays for them too (each
  ``SetUserString`` is a binding call of its own, about as dear as the
  surface); what the ratio measures is what hyparflow adds to rhino3dm's
  per-object work.  Goal <= 1.5.  Beside it ``bare_floor_seconds``: the
  floor with the patches added without names, user text or groups (not
  written), to show what those cost in rhino3dm itself.  The line after,
  ``rhino_inline_vs_floor``, is the same write with every part built in this
  process (``processes=0``), and ``shipped_vs_inline`` what the workers gain
  (on a busy machine, little: they share the CPUs the others use).
  ``rhino_rulings_vs_floor`` (and ``rhino_inline_rulings_vs_floor``): the same with
  the shipped rulings=2 (512 more named polylines of 129 vertices: the
  rulings joined across their strips, ``rulings_as="polylines"``) vs a floor
  that also creates and adds those polylines with their names.
* ``picture_17_s``: the seconds of the shipped ``examples/thomsen.json``'s
  ``export.image`` node in a fresh ``hyparflow run`` (17 x 17 at 1200 x 900,
  the run's first picture: VTK's import, the off-screen EGL context, the
  render at 1.5 times the size, the filter down and the PNG all included): the
  median of three fresh runs (each printed; not sampled for memory), beside
  ``python_start_s``, the same interpreter starting and importing numpy after
  each (its median; on this kind of machine the same command's seconds drift
  by a third from one run to the next), and ``bytecode_cached`` (whether the
  project's modules run from cached bytecode, see :func:`bytecode_note`).
  Goal <= 0.6 s.  ``picture_17_second_s``: the same node in the second of two
  runs of the graph in one process (``graph_engine.cli.main`` called twice, as
  a sweep's variants run in one process): the picture once VTK is imported and
  the thread's render window (its EGL context, Mesa's driver, the compiled
  shaders) is made, beside the first run's in that process and their ratio.
  ``picture_17_parts``: where a fresh process's first picture of the same
  net and mesh goes (``render_image`` and the PNG writer called directly):
  ``import_s`` (VTK's modules), ``window_s`` (the thread's render window and
  its EGL context: Mesa's driver loaded), ``render_s`` (the scene, the first
  render at 1.5 times the size, its framebuffers made, and the read-back),
  ``filter_s`` (the filter down, Pillow's import included), ``png_s``;
  ``render_cpu_s``: the CPU seconds of the process's threads (Mesa's
  rasterizer threads included) during ``render_s``, which a busy machine
  stretches less than the wall seconds; ``page_faults``: the minor page
  faults of each part, memory touched for the first time (about 2.5 us each
  on this kind of machine: the five framebuffers of the frame's size that VTK
  makes and Mesa clears as it makes them are three quarters of ``render``'s).
* ``flagship_257_s``, ``flagship_257_rss_gib`` (``--flagship``, takes about a
  minute or more): the shipped ``examples/thomsen.json`` through the
  ``hyparflow`` console script in a subprocess with ``--set u_count=257
  --set v_count=257`` (every export: .obj, .3dm, .csv, .npz, .png), wall
  seconds and the peak of the RSS summed over the child and the processes it
  starts (the .3dm's workers and their fork server, sampled every 50 ms;
  beside it ``tree_pss_gib``, the same with shared pages counted once, and
  ``largest_process_gib``, one process's peak by
  ``getrusage(RUSAGE_CHILDREN)``), with the per-node seconds.  Goals <= 30 s,
  <= 1 GiB.
* ``flagship_1025_rss_ratio`` (``--heavy``, several minutes, a few GB): the
  flagship at 1025 x 1025 with ``--max-points`` raised, its mesh (.obj, at
  ``mesh.samples`` = ``--samples``, default 2) and array (.npz) exports only,
  peak RSS (summed as above) / the bytes of the arrays those exports write.
  Goal <= 3.

Each subprocess is measured from a fresh intermediate process, so that one
child's peak RSS is not mistaken for another's.

Run:  .venv/bin/python benchmarks/bench_scale.py [--flagship] [--heavy]
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FLAGSHIP = ROOT / "examples" / "thomsen.json"
GIB = float(1 << 30)


def load() -> str:
    return f"load={os.getloadavg()[0]:.2f}/{os.cpu_count()}cpu"


def hyparflow() -> str:
    """The ``hyparflow`` console script beside this interpreter."""
    exe = Path(sys.executable).with_name("hyparflow")
    if not exe.exists():
        sys.exit(f"bench_scale: no hyparflow console script at {exe}; run 'make venv'")
    return str(exe)


_MEASURE = r"""
import json, os, resource, subprocess, sys, threading, time

def tree(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{tid}/children") as f:
                    todo += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out

def field(path, name):
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(name):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0

peak = {"rss": 0, "pss": 0, "processes": 0}
def sample(p):
    while p.poll() is None:
        pids = tree(p.pid)
        rss = sum(field(f"/proc/{q}/status", "VmRSS:") for q in pids)
        pss = sum(field(f"/proc/{q}/smaps_rollup", "Pss:") for q in pids)
        peak["rss"], peak["pss"] = max(peak["rss"], rss), max(peak["pss"], pss)
        peak["processes"] = max(peak["processes"], len(pids))
        time.sleep(0.05)

t = time.perf_counter()
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
sampler = threading.Thread(target=sample, args=(p,), daemon=True)
sampler.start()
stdout, stderr = p.communicate()
wall = time.perf_counter() - t
sampler.join()
single = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
print(json.dumps({"code": p.returncode, "wall": wall, "rss": max(single, peak["rss"]), "single_rss": single,
                  "tree_pss": peak["pss"], "processes": peak["processes"], "stdout": stdout,
                  "stderr": stderr[-4000:]}))
"""


def measured_run(argv: list[str]) -> dict:
    """Run ``argv`` as the only child of a fresh Python process: its wall seconds, peak RSS (bytes), output.

    ``rss``: the peak of the RSS summed over the child and every process it starts (its worker processes, a fork
    server), sampled every 50 ms, or the child's own peak RSS if larger; ``tree_pss``: the peak of their summed
    proportional set sizes (pages shared between them counted once); ``single_rss``: the largest one process's
    peak (``getrusage(RUSAGE_CHILDREN)``).
    """
    p = subprocess.run([sys.executable, "-c", _MEASURE, *argv], capture_output=True, text=True, check=True)
    out = json.loads(p.stdout)
    if out["code"] != 0:
        sys.exit(f"bench_scale: {' '.join(argv)} exited {out['code']}:\n{out['stderr']}{out['stdout'][-2000:]}")
    return out


def run_graph(graph: Path, out: Path, *sets: str, max_points: float | None = None) -> tuple[dict, dict]:
    argv = [hyparflow(), "run", str(graph), "--out", str(out), "--json"]
    for s in sets:
        argv += ["--set", s]
    if max_points is not None:
        argv += ["--max-points", str(int(max_points))]
    res = measured_run(argv)
    return res, json.loads(res["stdout"])


def node_seconds(report: dict) -> str:
    nodes = sorted(report["nodes"].items(), key=lambda kv: -kv[1]["time"])
    return " ".join(f"{nid}={n['time']:.2f}" for nid, n in nodes if n["time"] >= 0.05)


# --------------------------------------------------------------------------- obj


def _dirty_mb() -> str:
    """The machine's page cache not yet on the disk (``Dirty`` and ``Writeback`` of /proc/meminfo), in MB."""
    try:
        info = {ln.split(":")[0]: int(ln.split()[1]) for ln in open("/proc/meminfo") if ":" in ln}
        return f"{(info.get('Dirty', 0) + info.get('Writeback', 0)) / 1024:.0f}"
    except OSError:
        return "?"


def bench_obj(tmp: Path, repeats: int) -> None:
    from nodes.export import write_file
    from nodes.geometry import bilinear_mesh, lelievre, thomsen_type1
    from nodes.geometry._threads import thread_count
    from nodes.writers.mesh import write_obj

    f = lelievre(thomsen_type1(0.6, u_count=65, v_count=65))  # the flagship's ranges
    vertices, triangles, normals = bilinear_mesh(f, 8)
    path = tmp / "bench.obj"
    raw = tmp / "raw.bin"
    dirty = _dirty_mb()
    t_obj, c_obj, t_one, c_one, t_raw, t_export, t_synced = [], [], [], [], [], [], []
    for _ in range(repeats):
        for threads, walls, cpus in ((None, t_obj, c_obj), (1, t_one, c_one)):  # the shipped default, then one thread
            t, c = time.perf_counter(), time.process_time()
            with open(path, "wb") as fh:
                write_obj(fh, vertices, triangles, normals, threads=threads)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        data = path.read_bytes()
        t = time.perf_counter()
        with open(raw, "wb") as fh:
            fh.write(data)
        t_raw.append(time.perf_counter() - t)
        t = time.perf_counter()
        write_file(tmp / "export.obj", ".obj", vertices, triangles, normals)  # as export.mesh: fsync, rename
        t_export.append(time.perf_counter() - t)
        t = time.perf_counter()
        with open(raw, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        t_synced.append(time.perf_counter() - t)
        del data
    mb = path.stat().st_size / 1e6
    best, one = int(np.argmin(t_obj)), int(np.argmin(t_one))
    obj, rw = mb / t_obj[best], mb / min(t_raw)
    print(f"obj_mb_per_s={obj:.1f} threads={thread_count()} obj_1thread_mb_per_s={mb / t_one[one]:.1f} "
          f"threads_vs_1={t_one[one] / t_obj[best]:.2f} raw_write_mb_per_s={rw:.0f} "
          f"obj_vs_raw={t_obj[best] / min(t_raw):.1f} obj_cpu_s={c_obj[best]:.3f} "
          f"obj_cpu_vs_wall={c_obj[best] / t_obj[best]:.2f} obj_1thread_cpu_s={c_one[one]:.3f} "
          f"obj_1thread_wall_vs_cpu={t_one[one] / c_one[one]:.2f} megabytes={mb:.1f} vertices={len(vertices)} "
          f"goal>=200 {'met' if obj >= 200 else 'MISSED'} {load()}", flush=True)
    print(f"obj_mb_per_s_runs default={','.join(f'{mb / t:.0f}' for t in t_obj)} "
          f"one_thread={','.join(f'{mb / t:.0f}' for t in t_one)} {load()}", flush=True)
    print(f"obj_export_mb_per_s={mb / min(t_export):.1f} raw_synced_mb_per_s={mb / min(t_synced):.0f} "
          f"dirty_mb_before={dirty} {load()}", flush=True)
    for p in (path, raw, tmp / "export.obj"):
        p.unlink()
    _obj_gil_share(vertices, normals, triangles, repeats)


def _obj_gil_share(vertices, normals, triangles, repeats: int) -> None:
    """The share of the .obj text's CPU seconds spent holding the GIL, estimated: each block of rows costs the same
    Python and numpy-call overhead (under the GIL) whatever its size, so a block of one row (numpy's loops of fewer
    than 500 values keep the GIL too) measures it; times the number of blocks, over the whole text's seconds."""
    from nodes.writers import _text

    sections = [("v", vertices, "float"), ("vn", normals, "float"), ("f", triangles + 1, "int")]
    shares = []
    for prefix, values, kind in sections:
        make = (_text.float_row_blocks if kind == "float"
                else lambda p, a: _text.int_row_blocks(p, a, repeat=2))
        rows = _text._BLOCK if kind == "float" else 4 * _text._BLOCK // 3  # the blocks' rows, k = 3
        one = values[:64:2]  # 32 rows: blocks of one row each
        block_cpu, whole_cpu = [], []
        for _ in range(max(repeats, 3)):
            saved = _text._BLOCK
            _text._BLOCK = 1
            try:
                c = time.process_time()
                n_blocks = sum(1 for _ in make(prefix, one))
                block_cpu.append((time.process_time() - c) / n_blocks)
            finally:
                _text._BLOCK = saved
            c = time.process_time()
            for _ in make(prefix, values):
                pass
            whole_cpu.append(time.process_time() - c)
        blocks = -(-len(values) // rows)
        shares.append(f"{prefix}={min(block_cpu) * blocks / min(whole_cpu):.0%}")
    print(f"obj_gil_share_estimate {' '.join(shares)} block_rows={_text._BLOCK} (per-block overhead x blocks / CPU "
          f"seconds of the section) {load()}", flush=True)


# --------------------------------------------------------------------------- rhino


def bench_rhino(tmp: Path, repeats: int, M: int = 129) -> None:
    import base64

    import rhino3dm

    from nodes.export import net_upness
    from nodes.geometry import lelievre, panel_table, thomsen_type1
    from nodes.geometry.surface import rulings
    from nodes.writers import rhino as rh

    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=M))
    seg = np.asarray(rulings(f, 2), dtype=np.float64).reshape(-1, 2, 3)
    title = "Thomsen surface, type 1"
    flip = net_upness(f) < 0  # normals=up, as the node does
    # the floor's user text, made before the clock starts: the strings rhino_model writes
    content = rh.Model3dm(f, title=title, flip=flip, schedule=panel_table(f))
    texts = []
    for i in range(M - 1):
        for name, j, *values in rh._row_texts(content, i):
            texts.append(tuple(zip(rh.PATCH_KEYS, (name, str(i), j, *values, rh._units_text("meters")))))
    e2, e1 = rh.ruling_polylines(seg, M, M, 2)
    polylines = list(zip(rh.ruling_polyline_names(M, M, 2), [*e2.reshape(-1, M, 3).tolist(),
                                                              *e1.reshape(-1, M, 3).tolist()]))

    def floor(lines: bool, bare: bool = False, write: bool = False):
        model, per_layer = rh._new_model(rhino3dm, content)
        add, addc = model.Objects.AddSurface, model.Objects.AddCurve
        rows = f.tolist()
        k = 0
        for i in range(M - 1):
            r0, r1 = rows[i], rows[i + 1]
            attributes = rhino3dm.ObjectAttributes()
            attributes.LayerIndex = per_layer["patches"].LayerIndex
            attributes.AddToGroup(i)
            for j in range(M - 1):
                srf = rh.bilinear_nurbs(rhino3dm, r0[j], r0[j + 1], r1[j], r1[j + 1]) if flip else \
                    rh.bilinear_nurbs(rhino3dm, r0[j], r1[j], r0[j + 1], r1[j + 1])
                if bare:
                    add(srf)
                    continue
                text = texts[k]
                k += 1
                attributes.Name = text[0][1]
                for key, value in text:
                    attributes.SetUserString(key, value)
                add(srf, attributes)
        P, net = rhino3dm.Point3d, per_layer["net"]
        for i in range(M):
            net.Name = f"row {i}"
            addc(rhino3dm.PolylineCurve([P(*p) for p in rows[i]]), net)
        for j in range(M):
            net.Name = f"column {j}"
            addc(rhino3dm.PolylineCurve([P(*p) for p in f[:, j].tolist()]), net)
        if lines:
            ruled = per_layer["rulings"]
            for name, points in polylines:
                ruled.Name = name
                addc(rhino3dm.PolylineCurve([P(*p) for p in points]), ruled)
        if write:  # rhino3dm's own way to the file: the model encoded in memory, its bytes written
            options = rhino3dm.File3dmWriteOptions()
            options.Version = 7
            (tmp / "floor.3dm").write_bytes(base64.b64decode(model.Encode(options)))
        return model

    def ours(count: int, processes: int | None = None):
        schedule = panel_table(f)
        rh.write_3dm(tmp / "ours.3dm", rh.Model3dm(f, title=title, flip=net_upness(f) < 0, schedule=schedule,
                                                   rulings=seg if count else None, ruling_count=count),
                     file_name="ours.3dm", processes=processes)

    shipped = rh.write_processes(rh.Model3dm(f, schedule={}))
    for name, count in (("rhino_vs_floor", 0), ("rhino_rulings_vs_floor", 2)):
        tw: list[float] = []
        ti: list[float] = []
        tb: list[float] = []
        for _ in range(repeats):  # alternating: shipped, inline, floor
            for times, work, args in ((tw, ours, (count,)), (ti, ours, (count, 0)),
                                      (tb, floor, (count > 0, False, True))):
                gc.collect()
                t = time.perf_counter()
                m = work(*args)
                times.append(time.perf_counter() - t)
                del m
        r, ri = min(tw) / min(tb), min(ti) / min(tb)
        bare = ""
        if name == "rhino_vs_floor":
            tbare = []
            for _ in range(repeats):
                gc.collect()
                t = time.perf_counter()
                m = floor(False, bare=True)
                tbare.append(time.perf_counter() - t)
                del m
            bare = f"bare_floor_seconds={min(tbare):.3f} "
        # the first repeat is what a one-shot run waits for: it starts the workers' fork server
        print(f"{name}={r:.2f} seconds={min(tw):.3f} first_seconds={tw[0]:.3f} first_vs_floor={tw[0] / min(tb):.2f} "
              f"processes={shipped} "
              f"floor_seconds={min(tb):.3f} {bare}us_per_patch={1e6 * min(tw) / (M - 1) ** 2:.0f} goal<=1.5 "
              f"{'met' if r <= 1.5 else 'MISSED'} {load()}", flush=True)
        print(f"{name.replace('rhino_', 'rhino_inline_')}={ri:.2f} seconds={min(ti):.3f} (in this process) "
              f"shipped_vs_inline={min(tw) / min(ti):.2f} {load()}", flush=True)


# --------------------------------------------------------------------------- picture and flagship


_RUNS = r"""
import contextlib, io, json, sys
from graph_engine.cli import main
seconds = []
for out in sys.argv[2:]:
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        try:
            main(["run", sys.argv[1], "--out", out, "--json"])
        except SystemExit as exc:
            if exc.code:
                raise
    seconds.append(json.loads(text.getvalue())["nodes"]["picture"]["time"])
print(json.dumps(seconds))
"""


_PARTS = r"""
import io, json, resource, time
from nodes import render
from nodes.geometry import bilinear_mesh, lelievre, thomsen_type1
from nodes.types import Mesh
from nodes.writers import write_png
f = lelievre(thomsen_type1(0.6, u_count=17, v_count=17))  # the flagship's net and its mesh (k = 8)
mesh = Mesh(*bilinear_mesh(f, 8), grid_shape=(129, 129))
marks, faults = {}, {}
minflt = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_minflt
t, m = time.perf_counter(), minflt()
render.import_vtk()
marks["import_s"], faults["import"] = time.perf_counter() - t, minflt() - m
def timed(name, fn):
    def call(*args):
        t, m = time.perf_counter(), minflt()
        try:
            return fn(*args)
        finally:
            marks[name + "_s"], faults[name] = time.perf_counter() - t, minflt() - m
    return call
render._downsample = timed("filter", render._downsample)
render._thread_window = timed("window", render._thread_window)
t, c, m = time.perf_counter(), time.process_time(), minflt()
image = render.render_image(mesh=mesh, net=f, width=1200, height=900)
taken = marks["filter_s"] + marks["window_s"]
marks["render_s"] = time.perf_counter() - t - taken
marks["render_cpu_s"] = time.process_time() - c - taken
faults["render"] = minflt() - m - faults["filter"] - faults["window"]
t, m = time.perf_counter(), minflt()
write_png(io.BytesIO(), image)
marks["png_s"], faults["png"] = time.perf_counter() - t, minflt() - m
print(json.dumps([marks, faults]))
"""


def bytecode_note() -> str:
    """Whether the project's modules run from cached bytecode: with ``PYTHONDONTWRITEBYTECODE`` set and no
    ``__pycache__``, every fresh run compiles them again (about 0.2 s of the graph's loading, and ``nodes.render``'s
    10-15 ms inside the picture node), which a comparison of two trees must give both or neither."""
    import importlib.util

    spec = importlib.util.find_spec("nodes.render")
    if spec is None or spec.origin is None:
        return "bytecode_cached=unknown"
    cached = os.path.exists(importlib.util.cache_from_source(spec.origin))
    return "bytecode_cached=yes" if cached else "bytecode_cached=NO (python -m compileall nodes graph_engine)"


def plain_run(argv: list[str]) -> dict:
    """Run ``argv`` as the user runs it: its wall seconds and output, no memory sampled.

    The pictures' figures are taken so: :func:`measured_run`'s sampler (``smaps_rollup`` every 50 ms) made the
    17 x 17 picture 0.1-0.2 s slower (four pairs: 0.684/0.549, 0.629/0.536, 0.715/0.465, 0.612/0.562 s).
    """
    t = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, check=True)
    return {"wall": time.perf_counter() - t, "stdout": p.stdout}


def bench_picture(tmp: Path, runs: int = 3) -> None:
    seconds, starts, walls = [], [], []
    for i in range(runs):  # fresh runs, each beside a fresh interpreter's start: the machine's speed drifts
        res = plain_run([hyparflow(), "run", str(FLAGSHIP), "--out", str(tmp / f"p17-{i}"), "--json"])
        walls.append(res["wall"])
        seconds.append(json.loads(res["stdout"])["nodes"]["picture"]["time"])
        starts.append(plain_run([sys.executable, "-c", "import numpy"])["wall"])
    s = statistics.median(seconds)
    print(f"picture_17_s={s:.3f} (median of {runs} runs: {', '.join(f'{x:.3f}' for x in seconds)}) "
          f"python_start_s={statistics.median(starts):.3f} ({', '.join(f'{x:.3f}' for x in starts)}) "
          f"run_wall_s={statistics.median(walls):.2f} goal<=0.6 {'met' if s <= 0.6 else 'MISSED'} {load()} "
          f"{bytecode_note()}", flush=True)
    first, second = json.loads(plain_run([sys.executable, "-c", _RUNS, str(FLAGSHIP), str(tmp / "p17a"),
                                          str(tmp / "p17b")])["stdout"])
    print(f"picture_17_second_s={second:.3f} first_in_that_process_s={first:.3f} second_vs_first={second / first:.2f} "
          f"{load()}", flush=True)
    parts, faults = json.loads(plain_run([sys.executable, "-c", _PARTS])["stdout"])
    print("picture_17_parts " + " ".join(f"{k}={v:.3f}" for k, v in parts.items()) + " page_faults "
          + " ".join(f"{k}={v}" for k, v in faults.items()) + f" {load()}", flush=True)


def bench_flagship_257(tmp: Path) -> None:
    res, report = run_graph(FLAGSHIP, tmp / "f257", "u_count=257", "v_count=257")
    gib = res["rss"] / GIB
    print(f"flagship_257_s={res['wall']:.1f} goal<=30 {'met' if res['wall'] <= 30 else 'MISSED'} {load()}")
    print(f"flagship_257_rss_gib={gib:.2f} (the processes' RSS summed) tree_pss_gib={res['tree_pss'] / GIB:.2f} "
          f"largest_process_gib={res['single_rss'] / GIB:.2f} processes={res['processes']} goal<=1 "
          f"{'met' if gib <= 1 else 'MISSED'} nodes: {node_seconds(report)}", flush=True)
    shutil.rmtree(tmp / "f257", ignore_errors=True)


def bench_flagship_1025(tmp: Path, samples: int) -> None:
    """The flagship's mesh and array exports at 1025 x 1025 (the other exports dropped from a copy of the graph)."""
    graph = json.loads(FLAGSHIP.read_text())
    keep = {"normals", "surface", "mesh", "obj", "array"}
    graph["nodes"] = [n for n in graph["nodes"] if n["id"] in keep]
    graph["links"] = [lk for lk in graph["links"]
                      if lk["from"].split(".")[0] in keep and lk["to"].split(".")[0] in keep]
    graph["layout"] = {k: v for k, v in graph["layout"].items() if k in keep}
    graph["outputs"] = {"net": "surface.net"}
    path = tmp / "flagship_1025.json"
    path.write_text(json.dumps(graph))
    M = 1025
    R = (M - 1) * samples + 1
    V, T = R * R, 2 * (R - 1) ** 2
    arrays = V * 3 * 8 * 2 + T * 3 * 8 + 2 * M * M * 3 * 8 + 2 * M * 3 * 8  # mesh: vertices, normals, triangles; npz
    res, report = run_graph(path, tmp / "f1025", "u_count=1025", "v_count=1025", f"mesh.samples={samples}",
                            max_points=4 * V)
    ratio = res["rss"] / arrays
    print(f"flagship_1025_rss_ratio={ratio:.2f} peak_rss_gib={res['rss'] / GIB:.2f} arrays_gib={arrays / GIB:.2f} "
          f"seconds={res['wall']:.1f} mesh_vertices={V} goal<=3 {'met' if ratio <= 3 else 'MISSED'} {load()} "
          f"nodes: {node_seconds(report)}", flush=True)
    shutil.rmtree(tmp / "f1025", ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="Without flags: obj, rhino and picture lines (about a minute). --flagship adds the 257 x 257 flagship "
               "(a minute or more, about 1 GB of RAM); --heavy adds the 1025 x 1025 mesh and array exports (several "
               "minutes, a few GB of RAM and disk: run it deliberately).")
    ap.add_argument("--flagship", action="store_true", help="also run the 257 x 257 flagship (a minute or more)")
    ap.add_argument("--heavy", action="store_true", help="also run the 1025 x 1025 exports (minutes, GBs)")
    ap.add_argument("--samples", type=int, default=2, help="mesh samples per patch side at 1025 x 1025 (default 2)")
    ap.add_argument("--repeats", type=int, default=2, help="best of this many runs (default 2)")
    ap.add_argument("--only", choices=("obj", "rhino", "picture", "flagship", "heavy"), action="append",
                    help="run only this line (repeatable)")
    args = ap.parse_args()
    only = set(args.only or ["obj", "rhino", "picture"] + ["flagship"] * args.flagship + ["heavy"] * args.heavy)
    tmp = Path(tempfile.mkdtemp(prefix="hyparflow-bench-"))
    try:
        if "obj" in only:
            bench_obj(tmp, args.repeats)
        if "rhino" in only:
            bench_rhino(tmp, args.repeats)
        if "picture" in only:
            bench_picture(tmp)
        if "flagship" in only:
            bench_flagship_257(tmp)
        if "heavy" in only:
            bench_flagship_1025(tmp, args.samples)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
