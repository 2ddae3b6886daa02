"""Geometry kernel speed, each figure measured side by side with a numpy baseline in one run.

* ``lelievre_2000``: the discrete Lelievre transform (eq. 5) of a 2000 x 2000
  translational net vs building the same net ``n1[:, None, :] + n2[None, :, :]``
  (one pass over an output of the same size).  Goal: ratio <= 1.5.
* ``tessellate_500_k4``: :func:`bilinear_mesh` of a 500 x 500 net at k = 4
  (3 988 009 vertices, 7 968 032 triangles, normals) vs ``np.full`` of arrays
  of the same shapes and dtypes.
* ``analysis_1000``: ``smoothness`` + ``twist`` + ``warp`` + ``ruling_angles``
  of a 1000 x 1000 net vs ``np.full`` of the per-vertex / per-edge / per-patch
  arrays those certificates compute (star planarity (M, N), two C1 edge arrays,
  two conoidal arrays, twist and warp (M-1, N-1), ruling angles (M-1, N-1, 4)).

Each is the best of ``--repeats`` runs (after a warm-up), interleaved with its
baseline so that both see the same machine load.

Run:  .venv/bin/python benchmarks/bench_kernel.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import gc
import time

import numpy as np

from nodes.geometry import (
    bilinear_mesh,
    lelievre,
    ruling_angles,
    smoothness,
    thomsen_type1,
    twist,
    warp,
)


def best_pair(work, baseline, repeats: int) -> tuple[float, float]:
    """Best-of-``repeats`` seconds of ``work`` and ``baseline``, run alternately."""
    work()
    baseline()  # warm-up: first touches of fresh memory, imports, caches
    tw, tb = [], []
    for _ in range(repeats):
        gc.collect()
        t = time.perf_counter()
        out = work()
        tw.append(time.perf_counter() - t)
        del out
        gc.collect()
        t = time.perf_counter()
        out = baseline()
        tb.append(time.perf_counter() - t)
        del out
    return min(tw), min(tb)


def bench_lelievre(repeats: int) -> None:
    n = thomsen_type1(0.6, u_count=2000, v_count=2000)
    n1, n2 = n.u, n.v
    tw, tb = best_pair(lambda: lelievre(n), lambda: n1[:, None, :] + n2[None, :, :], repeats)
    print(f"lelievre_2000 ratio_vs_broadcast_add={tw / tb:.2f} seconds={tw:.4f} broadcast_add_seconds={tb:.4f} "
          f"goal<=1.5 {'met' if tw / tb <= 1.5 else 'MISSED'} (includes the fig. 3 star-shape check)")


def bench_tessellation(repeats: int) -> None:
    f = lelievre(thomsen_type1(0.6, u_count=500, v_count=500))
    k = 4
    R = C = 499 * k + 1
    V, T = R * C, 2 * (R - 1) * (C - 1)

    def baseline():
        return np.full((V, 3), 1.0), np.full((T, 3), 1, dtype=np.int64), np.full((V, 3), 1.0)

    tw, tb = best_pair(lambda: bilinear_mesh(f, k), baseline, repeats)
    print(f"tessellate_500_k4 seconds={tw:.4f} np_full_seconds={tb:.4f} ratio_vs_np_full={tw / tb:.2f}")


def bench_analysis(repeats: int) -> None:
    M = N = 1000
    f = lelievre(thomsen_type1(0.6, u_count=M, v_count=N))

    def work():
        return smoothness(f), twist(f), warp(f), ruling_angles(f)

    def baseline():
        shapes = [(M, N), (M - 2, N - 1), (M - 1, N - 2), (M - 1,), (N - 1,), (M - 1, N - 1), (M - 1, N - 1)]
        return [np.full(s, 1.0) for s in shapes] + [np.full((M - 1, N - 1, 4), 1.0)]

    tw, tb = best_pair(work, baseline, repeats)
    s = work()[0]
    print(f"analysis_1000 seconds={tw:.4f} np_full_seconds={tb:.4f} ratio_vs_np_full={tw / tb:.1f}")
    print(
        "analysis_1000 certificates "
        + " ".join(f"{key}={value:.2e}" for key, value in s.items())
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    bench_lelievre(args.repeats)
    bench_tessellation(args.repeats)
    bench_analysis(max(2, args.repeats // 2))


if __name__ == "__main__":
    main()
