"""Geometry kernel speed as ratios to the write limit, measured side by side in one run.

The *write limit* of a step is ``np.full`` of the arrays it produces (same
shapes and dtypes, same run): no step can be faster than writing its output
once.  Every line is ``name=ratio`` followed by the seconds on both sides and
the machine's load average while it ran.

* ``lelievre_vs_write``: :func:`lelievre` of a 2000 x 2000 translational net
  (eq. 5, with the fig. 3 star-shape check) vs ``np.full`` of the (2000, 2000, 3)
  net.  Goal <= 2.
* ``smoothness_vs_write``: :func:`smoothness` (star planarity, conoidal
  strips, the closed-form C1 angle along every edge) of the 2000 x 2000
  affine minimal net vs ``np.full`` of the per-vertex, per-edge and
  per-strip arrays it certifies (:func:`smoothness_fields`' shapes).  Goal
  <= 20.  ``smoothness_steps_vs_write`` splits it: the input check, the
  edges alone, the C1 pass, C1 with the stars, and the conoidal strips of
  rows and of columns (each step includes the edges).
* ``bilinear_mesh_vs_write``: :func:`bilinear_mesh` of a 500 x 500 net at
  k = 8 (15.9M vertices, normals, 31.8M triangles) vs ``np.full`` of its
  vertices, normals and triangles.  Goal <= 3.  This is the first mesh of its
  grid size in the process: its triangle index is built too.
  ``bilinear_mesh_reeval_vs_write``: the next one while the one before is
  still held (a re-evaluation: the evaluator's cache and the preview hold
  it), which shares the cached index of its grid.
* ``panel_table_vs_write``: :func:`panel_table` of a 500 x 500 net (areas
  to 1e-9 relative) vs ``np.full`` of its columns.  Goal <= 10.  The write
  limit of these 42 MB swings between about 3 and 25 ms with the state of the
  allocator (reused pages or fresh ones): read it with its seconds.
* ``panel_table_root_floor_vs_write``: the same floor with the square
  roots among those passes (``PANEL_ROOTS`` per patch) as np.sqrt passes
  (each costs about four multiplies), and ``panel_table_vs_root_floor``.
* ``smoothness_floor_vs_write``, ``panel_table_floor_vs_write``: the
  arithmetic floor of a numpy kernel, measured: the elementwise passes per
  vertex (patch) that the closed forms cannot avoid, each as a multiply of
  two cache-resident chunks, against the same write limit.  A goal below
  its floor is out of reach without fusing the passes in compiled code.
* ``smoothness_kernel_floor_vs_write``: the same floor for the passes the
  kernel makes as written (300 per vertex, counted step by step at
  ``SMOOTHNESS_KERNEL_PASSES``), and ``smoothness_vs_floor``,
  ``panel_table_vs_floor``: each kernel against its own floor of
  unavoidable passes, same run: what is left to gain in numpy.

* ``lelievre_blas_1_vs_2``: the matrix products of the transform (the
  star-shape check's) with one OpenBLAS thread vs two (threadpoolctl).

Read ``smoothness_vs_write`` with its floors: the 210 unavoidable passes
alone cost about 19-26 x the write limit on a quiet machine (the ratio moves
with the machine's memory speed against its arithmetic), so its goal of 20
is at or below what numpy array passes can reach even with no pass beyond
those 210.  The kernel
already works in blocks of about 32k vertices with one row carried from
block to block (on two threads each band of about 130k vertices is one
block: fewer numpy calls, fewer turns of the GIL); what it pays beyond its
floor is its extra passes (300 vs 210: the unit-edge Gram sums of the stars
and strips, the padding of the flat rows, the stars' first guesses) and the
blocks' working set (about 30 planes of 32k doubles: level-3 cache, not
level 2; on one thread smaller blocks cost more in numpy calls per element
than they gain, larger ones about the same).  ``panel_table_vs_write`` reads
the same way against ``panel_table_floor_vs_write``.

Each is the best of ``--repeats`` runs (after a warm-up), interleaved with its
baseline so that both see the same machine load.  The kernel lines give the
shipped default (the chunked passes on the threads of
``nodes.geometry._threads``, ``threads=``) and, beside it in the same
interleaved runs, ``one_thread``: the same call with ``HYPARFLOW_THREADS=1``
set around it.  ``bilinear_mesh_studio_ms``: a re-evaluated mesh of the
studio's slider size (157k vertices), in milliseconds.  Peak memory: about 1.5 GB
(the 2000 x 2000 net and its temporaries; the 500 x 500 mesh at k = 8).

Run:  .venv/bin/python benchmarks/bench_kernel.py [--repeats 3] [--only NAME]
"""
from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

from nodes.geometry import (
    bilinear_mesh,
    lelievre,
    panel_table,
    smoothness,
    thomsen_type1,
)
from nodes.geometry._threads import THREADS_ENV, thread_count


def load() -> str:
    """The 1-minute load average and the number of CPUs, for the record."""
    return f"load={os.getloadavg()[0]:.2f}/{os.cpu_count()}cpu"


def best_of(fns, repeats: int) -> list[float]:
    """Best-of-``repeats`` seconds of each of ``fns``, run alternately so that all see the same machine load."""
    for fn in fns:  # warm-up: first touches of fresh memory, imports, caches
        out = fn()
        del out
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            gc.collect()
            t = time.perf_counter()
            out = fn()
            times[k].append(time.perf_counter() - t)
            del out
    return [min(t) for t in times]


def best_pair(work, baseline, repeats: int) -> tuple[float, float]:
    """Best-of-``repeats`` seconds of ``work`` and ``baseline``, run alternately."""
    tw, tb = best_of((work, baseline), repeats)
    return tw, tb


def report(name: str, tw: float, tb: float, goal: float, limit: str = "write", t1: float | None = None) -> None:
    r = tw / tb
    one = "" if t1 is None else f" one_thread={t1 / tb:.2f} one_thread_seconds={t1:.4f}"
    print(f"{name}={r:.2f} seconds={tw:.4f}{one} {limit}_seconds={tb:.4f} goal<={goal:g} "
          f"{'met' if r <= goal else 'MISSED'} threads={thread_count()} {load()}", flush=True)


def one_thread(work):
    """``work`` with ``HYPARFLOW_THREADS=1`` set around the call: everything on the calling thread."""
    def go():
        old = os.environ.get(THREADS_ENV)
        os.environ[THREADS_ENV] = "1"
        try:
            return work()
        finally:
            if old is None:
                del os.environ[THREADS_ENV]
            else:
                os.environ[THREADS_ENV] = old
    return go


def best_three(work, baseline, repeats: int) -> tuple[float, float, float]:
    """Best-of-``repeats`` seconds of ``work`` (the shipped thread count), ``baseline`` and ``work`` on one thread,
    run alternately so that all three see the same machine load."""
    tw, tb, t1 = best_of((work, baseline, one_thread(work)), repeats)
    return tw, tb, t1


def write_limit(*specs):
    """A baseline writing arrays of the given (shape, dtype) once."""
    def baseline():
        return [np.full(shape, 1, dtype=dtype) for shape, dtype in specs]
    return baseline


def arithmetic_floor(passes: int, elements: int, chunk: int = 1 << 14, *, roots: int = 0):
    """``passes`` elementwise numpy operations over ``elements`` values, in cache-sized chunks.

    The floor of a kernel written as numpy array operations: every float
    operation per element (a multiply, an add, a square root) is one pass of
    one ufunc over a chunk, and none can run faster than a multiply of two
    chunks already in cache.  ``roots`` of the passes are square roots
    (np.sqrt of a cached chunk, about four times a multiply here) instead.
    """
    a, b, c = np.ones(chunk), np.ones(chunk), np.empty(chunk)
    calls = max(1, (passes - roots) * elements // chunk)
    root_calls = roots * elements // chunk

    def go():
        for _ in range(calls):
            np.multiply(a, b, out=c)
        for _ in range(root_calls):
            np.sqrt(a, out=c)
        return c
    return go


# Elementwise passes per vertex that the closed forms cannot do without: 2 edges (6), their squared lengths (10),
# four corner normals (36), the 16 dot products of the C1 coefficients of both edge families (80), the squared sines
# of the star (20), the conoidal Gram sums and residuals of both strip families (58)
SMOOTHNESS_PASSES = 210
# the passes of the kernel as written (nodes/geometry/_certify.py), per vertex: the edges and their squared lengths
# (16), the conoidal strips of rows (27: unit edges, the Gram sums, the residuals) and of columns (38, with the
# transposed copy), four corner normals (36), C1 of both edge families (110: eight dot products each, the Bernstein
# ratios and their maxima; smoothness() takes the ratios' squares times |e|^2, no square root an edge), the stars
# (73: reciprocal lengths, four squared sines, four squared determinants, the opposite edges, the cubic's first
# guess e3 / e2 and its maximum; smoothness() keeps the maxima only, so the Newton step and its tests, 13 passes
# more for the per-vertex fields, run on the few stars that can give the largest root).  A dot product counts its
# five operations, also where it runs as one einsum call
SMOOTHNESS_KERNEL_PASSES = 300
# per patch: edges and lengths (18), twist and axis (10), three affine normals (27) and the centre (6), the six
# coefficients of |N|^2 (30), the order (4: |a|^2 + |b|^2, its ratio to |Nc|^2, their minimum and maximum) and a
# 3 x 3 Gauss rule on them (42), four ruling ratios from the edges' dot products and the same coefficients (41: the
# corners' quadratic form shares the order's |a|^2 + |b|^2, and a chunk within the quadratic rule screens none), the
# warp (10); a square root counts as one pass (it costs about five).  A dot product counts its five operations, also
# where it runs as one einsum call (about a quarter faster than five passes)
PANEL_PASSES = 188
# of them square roots, per patch: two edge lengths, |T|, |N(1/2, 1/2)|, eight points of the 3 x 3 rule (the centre
# is |N(1/2, 1/2)|) and the sharpest corner's cotangent
PANEL_ROOTS = 13


def bench_lelievre(repeats: int, M: int = 2000) -> None:
    n = thomsen_type1(0.6, u_count=M, v_count=M)
    tw, tb, t1 = best_three(lambda: lelievre(n), write_limit(((M, M, 3), np.float64)), repeats)
    report("lelievre_vs_write", tw, tb, 2.0, t1=t1)


def bench_smoothness(repeats: int, M: int = 2000) -> None:
    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=M))
    specs = [((M, M), np.float64), ((M - 1,), np.float64), ((M - 1,), np.float64),
             ((M - 2, M - 1), np.float64), ((M - 1, M - 2), np.float64)]
    write = write_limit(*specs)
    tw, tb, t1 = best_three(lambda: smoothness(f), write, repeats)
    report("smoothness_vs_write", tw, tb, 20.0, t1=t1)
    tf, tb = best_pair(arithmetic_floor(SMOOTHNESS_PASSES, M * M), write, repeats)
    floor = tf / tb
    print(f"smoothness_floor_vs_write={floor:.2f} ({SMOOTHNESS_PASSES} numpy passes per vertex) {load()}", flush=True)
    tk, tb = best_pair(arithmetic_floor(SMOOTHNESS_KERNEL_PASSES, M * M), write, repeats)
    print(f"smoothness_kernel_floor_vs_write={tk / tb:.2f} ({SMOOTHNESS_KERNEL_PASSES} numpy passes per vertex, "
          f"the kernel as written) {load()}", flush=True)
    where = ("below" if floor > 20.0 else "within 20 % of" if floor > 16.0 else "above")
    print(f"smoothness_vs_floor={tw / tf:.2f} (the kernel against its {SMOOTHNESS_PASSES} unavoidable passes; the goal "
          f"of 20 x the write limit is {where} their floor of {floor:.1f} x) {load()}", flush=True)
    print("smoothness_2000 " + " ".join(f"{k}={v:.2e}" for k, v in smoothness(f).items()), flush=True)
    # where the time goes: the steps of smoothness() one by one, each against the same write limit
    from nodes.geometry import _certify
    from nodes.geometry.analysis import _net_magnitude

    def step(**flags):
        def go():
            with np.errstate(all="ignore"):
                return _certify.certify(f, None, _certify.Deferred(), reduce=True, **flags)
        return go

    parts = {
        "validate": lambda: _net_magnitude(f),
        "edges": step(star=False, c1=False, conoidal=False),
        "c1": step(star=False, c1=True, conoidal=False),
        "c1_and_stars": step(star=True, c1=True, conoidal=False),
        "conoidal_rows": step(star=False, c1=False, conoidal=True),
        "conoidal_cols": lambda: _certify.column_strip_defects(f, None),
    }
    ratios = []
    for name, fn in parts.items():
        t1, t0 = best_pair(fn, write, repeats)
        ratios.append(f"{name}={t1 / t0:.1f}")
    print("smoothness_steps_vs_write " + " ".join(ratios) + f" {load()}", flush=True)


def bench_bilinear_mesh(repeats: int, M: int = 500, k: int = 8) -> None:
    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=M))
    R = (M - 1) * k + 1
    V, T = R * R, 2 * (R - 1) * (R - 1)
    tri_dtype = bilinear_mesh(f[:3, :3], k)[1].dtype
    specs = [((V, 3), np.float64), ((V, 3), np.float64), ((T, 3), tri_dtype)]
    tw, tb, t1 = best_three(lambda: bilinear_mesh(f, k), write_limit(*specs), repeats)
    report("bilinear_mesh_vs_write", tw, tb, 3.0, t1=t1)
    # a re-evaluation (a slider step in the studio, the next variant of a sweep): the mesh before it is
    # still held (by the evaluator's cache, the preview), so the triangle index of its grid is shared
    held = bilinear_mesh(f, k)[1]
    tw, tb, t1 = best_three(lambda: bilinear_mesh(f, k), write_limit(*specs), repeats)
    assert bilinear_mesh(f, k)[1] is held
    del held
    report("bilinear_mesh_reeval_vs_write", tw, tb, 3.0, t1=t1)
    # the studio's slider frame: a re-evaluated mesh of about 157k vertices (a 67 x 67 net at k = 6, 397 x 397)
    fs, ks = lelievre(thomsen_type1(0.6, u_count=67, v_count=67)), 6
    Vs = (66 * ks + 1) ** 2
    held = bilinear_mesh(fs, ks)[1]
    tw, tb, t1 = best_three(lambda: bilinear_mesh(fs, ks), write_limit(((Vs, 3), np.float64), ((Vs, 3), np.float64)),
                            max(repeats, 10))
    del held
    print(f"bilinear_mesh_studio_ms={1e3 * tw:.2f} one_thread_ms={1e3 * t1:.2f} write_ms={1e3 * tb:.2f} "
          f"({Vs} vertices, re-evaluated) threads={thread_count()} {load()}", flush=True)


def bench_panel_table(repeats: int, M: int = 500) -> None:
    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=M))
    specs = [(((M - 1) ** 2,) + a.shape[1:], a.dtype) for a in panel_table(f[:3, :3]).values()]  # 4 patches
    tw, tb, t1 = best_three(lambda: panel_table(f), write_limit(*specs), repeats)
    report("panel_table_vs_write", tw, tb, 10.0, t1=t1)
    tf, tb = best_pair(arithmetic_floor(PANEL_PASSES, (M - 1) ** 2), write_limit(*specs), repeats)
    print(f"panel_table_floor_vs_write={tf / tb:.2f} ({PANEL_PASSES} numpy passes per patch) {load()}", flush=True)
    print(f"panel_table_vs_floor={tw / tf:.2f} (the kernel against its {PANEL_PASSES} unavoidable passes) {load()}",
          flush=True)
    tr, tb = best_pair(arithmetic_floor(PANEL_PASSES, (M - 1) ** 2, roots=PANEL_ROOTS), write_limit(*specs), repeats)
    print(f"panel_table_root_floor_vs_write={tr / tb:.2f} (the same passes, {PANEL_ROOTS} of them square roots) "
          f"panel_table_vs_root_floor={tw / tr:.2f} {load()}", flush=True)


def bench_blas(repeats: int, M: int = 2000) -> None:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        print("lelievre_blas_1_vs_2=skipped (threadpoolctl is not installed)")
        return
    n = thomsen_type1(0.6, u_count=M, v_count=M)

    def run(threads):
        def go():
            with threadpool_limits(limits=threads, user_api="blas"):
                return lelievre(n)
        return go

    t1, t2 = best_pair(run(1), run(2), repeats)
    print(f"lelievre_blas_1_vs_2={t1 / t2:.2f} one_thread_seconds={t1:.4f} two_threads_seconds={t2:.4f} "
          f"(> 1: two threads are faster) {load()}", flush=True)


BENCHES = {
    "lelievre": bench_lelievre,
    "smoothness": bench_smoothness,
    "bilinear_mesh": bench_bilinear_mesh,
    "panel_table": bench_panel_table,
    "blas": bench_blas,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="Each line: name=ratio to the limit measured in the same run, the seconds, "
                                        "the goal and the load average. Takes about a minute; about 1.5 GB of RAM.")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs of each side (default 3)")
    ap.add_argument("--only", choices=tuple(BENCHES), action="append", help="run only this benchmark (repeatable)")
    args = ap.parse_args()
    for name in args.only or BENCHES:
        BENCHES[name](args.repeats)
        gc.collect()


if __name__ == "__main__":
    main()
