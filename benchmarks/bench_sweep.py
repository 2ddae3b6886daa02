"""Sweep speed-up: 64 variants of a graph taking about 0.2 s each, 2 worker processes vs in-process.

The graph's middle node (``demo.work``) does real single-threaded numpy work
(not a sleep) and is not cacheable, so every variant computes and a parallel
speed-up is a real one. All schedulers run in this one process, side by side,
and their results are compared value for value.

Run:  .venv/bin/python benchmarks/bench_sweep.py [--variants 64] [--seconds 0.2] [--no-dask]
Prints ``sweep_speedup_2_workers=X`` (process pool) and, with distributed
installed, ``sweep_speedup_2_workers_dask=Y``. Goal: X >= 1.7 on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
sys.path.insert(0, str(FIXTURES))  # demo node types, for this process
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(FIXTURES), os.environ.get("PYTHONPATH", "")) if p)
os.environ["HYPARFLOW_EXTRA_NODES"] = "demo_nodes:register"  # ... and for the worker processes
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

from graph_engine import sweep as sw  # noqa: E402


def graph_json(iterations: int) -> str:
    return json.dumps({
        "format": "hyparflow-graph",
        "version": 1,
        "meta": {"title": "sweep benchmark"},
        "nodes": [
            {"id": "a", "type": "demo.number", "type_version": 1, "params": {"value": 0.0}},
            {"id": "w", "type": "demo.work", "type_version": 1, "params": {"iterations": iterations}},
            {"id": "s", "type": "demo.scale", "type_version": 2, "params": {"factor": 2.0}},
        ],
        "links": [{"from": "a.value", "to": "w.x"}, {"from": "w.value", "to": "s.x"}],
        "inputs": {"x": "a.value"},
        "outputs": {"y": "s.value"},
    })


def calibrate(seconds: float) -> int:
    """Iterations of ``demo.work`` for one variant of about ``seconds``."""
    probe = 20
    text = graph_json(probe)
    sw.run_variant(text, {"x": 0.5}, metrics=["y"], extra_nodes=["demo_nodes:register"])  # warm up
    t = min(sw.run_variant(text, {"x": 0.5}, metrics=["y"], extra_nodes=["demo_nodes:register"])["time"]
            for _ in range(3))
    return max(1, round(probe * seconds / t))


def timed(label: str, text: str, varies, note: str = "", **kw):
    t0 = time.perf_counter()
    rows = sw.sweep(text, varies, metrics=["y"], extra_nodes=["demo_nodes:register"], **kw)
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["state"] != "ok"]
    if bad:
        raise SystemExit(f"{label}: {len(bad)} variants failed, first: {bad[0]['error']}")
    per = sorted(r["time"] for r in rows)[len(rows) // 2]
    print(f"{label:<32} {wall:7.2f} s   {len(rows) / wall:6.2f} variants/s   median variant {per:.3f} s   {note}")
    return wall, [r["y"] for r in rows]


def _idle_fraction(seconds: float = 1.0) -> float | None:
    """Share of all CPUs idle during the next ``seconds`` (Linux /proc/stat; None elsewhere)."""
    def sample():
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return v[3] + v[4], sum(v)

    try:
        i0, t0 = sample()
        time.sleep(seconds)
        i1, t1 = sample()
    except OSError:
        return None
    return (i1 - i0) / max(t1 - t0, 1)


def wait_for_idle(max_wait: float, threshold: float = 0.9) -> str:
    """Wait (up to ``max_wait`` s) until the machine is idle, so other work does not skew the ratio."""
    start = time.perf_counter()
    idle = _idle_fraction()
    while idle is not None and idle < threshold and time.perf_counter() - start < max_wait:
        idle = _idle_fraction()
    return "n/a" if idle is None else f"{idle:.0%} idle"


def _load() -> str:
    try:
        return "%.2f" % os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on this platform
        return "n/a"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=0.2, help="target time of one variant")
    ap.add_argument("--repeat", type=int, default=3, help="rounds; the best time of each scheduler counts")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--wait-idle", type=float, default=20.0, metavar="S",
                    help="before each timed sweep wait up to S seconds for idle CPUs (0: don't)")
    args = ap.parse_args(argv)

    iterations = calibrate(args.seconds)
    text = graph_json(iterations)
    varies = [f"x=0:1:{args.variants}"]
    print(f"{args.variants} variants, demo.work iterations={iterations} (~{args.seconds} s each), "
          f"{os.cpu_count()} CPUs, best of {args.repeat} interleaved rounds, load average {_load()}")
    schedulers = {"inprocess": {}, "processes": dict(scheduler="processes", workers=2)}
    if not args.no_dask:
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("dask: distributed not installed, skipped")
        else:
            schedulers["dask"] = dict(scheduler="dask", workers=2)
    best: dict[str, float] = {}
    ref = None
    for r in range(args.repeat):
        for name, kw in schedulers.items():
            label = name if name == "inprocess" else f"{name}, 2 workers"
            idle = wait_for_idle(args.wait_idle) if args.wait_idle > 0 else "not checked"
            wall, values = timed(f"round {r + 1}: {label}", text, varies, note=f"(before: {idle})", **kw)
            if ref is None:
                ref = values
            elif values != ref:
                diff = [(i, a, b) for i, (a, b) in enumerate(zip(ref, values)) if a != b]
                i, a, b = diff[0]
                raise SystemExit(f"{name}: {len(diff)} results differ from the in-process ones, "
                                 f"first: variant {i}: {a!r} != {b!r}")
            best[name] = min(best.get(name, float("inf")), wall)
    print(f"load average after: {_load()} (other work on the machine lowers the parallel speed-up)")
    t_in = best["inprocess"]
    print(f"per-variant time in-process: {t_in / args.variants:.3f} s")
    print(f"sweep_speedup_2_workers={t_in / best['processes']:.2f}")
    if "dask" in best:
        print(f"sweep_speedup_2_workers_dask={t_in / best['dask']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
