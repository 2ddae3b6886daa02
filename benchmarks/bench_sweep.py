"""Sweep speed-ups on 2 workers, as the user runs them: one ``hyparflow sweep`` command per scheduler.

Two sweeps of the shipped flagship graph, real library nodes, every scalar
output recorded, no exports:

- ``thomsen64``: ``examples/thomsen.json`` (17 x 17 net) x 64 values of alpha —
  a few ms a variant, too little work to pay for starting workers: the parallel
  schedulers must not be slower than in-process (they run it in-process and say
  so). The same with ``--workers-only`` shows what starting the workers costs.
- ``heavy``: the same graph at u_count = v_count = 49 (41-47 ms a variant
  measured on the 2-CPU machine the goals are for; ``--heavy-size 65`` gives
  about 50) x 128 values of alpha: the parallel schedulers must pay off.

Each sweep runs on 2 worker processes, on a local Dask cluster of 2 workers and on
an existing one, each a fresh command (its start, imports and the cluster's start
and stop included) right after an in-process command, its pair: a speed-up is the
median over the rounds of in-process time / its time within each pair, so that one
command is compared with a reference run in the same seconds (every run and every
pair's ratio is printed). Each is timed until it exits, as a
prompt comes back (its output goes to files: a pipe would also wait for the
processes that inherited it, such as the fork server finishing its interpreter). For the heavy sweep two
references are measured too: two in-process commands at once, on half of the
variants each (``sweep_heavy_halves_speedup``: two independent commands, each paying its own start
and warm-up; a pool of workers forked from one warm process pays them once and can do better),
and a reference for a local Dask cluster: the halves plus the CPU time of importing ``distributed``
once, which the sweep's process and the process its workers fork from each pay while they could
evaluate (``sweep_heavy_dask_floor_speedup``). The tables must be equal
value for value (the time column aside). Nothing is pinned: no thread counts set
here (the workers run one BLAS thread each, as Dask's do; in-process keeps the
default), no waiting for idle CPUs; the median time of a variant (in its
worker) and the load average are printed with each figure — other work on the
machine lowers the speed-ups.

Run:  .venv/bin/python benchmarks/bench_sweep.py [--heavy-variants 256] [--heavy-size 129] [--repeat 5]
      [--heavy-repeat 3] [--no-dask] [--no-forced]
Prints ``sweep_<name>_<scheduler>_s=X`` (the best time), ``sweep_<name>_<scheduler>_pairs=...`` (in-process time /
its time, each pair) and ``sweep_<name>_<scheduler>_speedup=Y`` (their median; the halves and dask_floor against the
median in-process time), and
from each command's own account (``--stats``) ``sweep_<name>_overhead_fraction_<scheduler>=F`` — 1 - the CPU
seconds of the evaluations / (workers x wall): the share of the workers' time that went to anything but
evaluating (start-up, loading, sending, the table, other programs) — and
``sweep_<name>_eval_cpu_ratio_<scheduler>=R``, the evaluations' CPU there / in-process (1: a worker does the
same work at the same cost).
Goals on 2 cores: thomsen64 speed-ups >= 1 (not slower: >= 0.95 allows for the noise of runs that do the same
in-process work), heavy: processes >= 1.7, dask >= 1.6.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THOMSEN = ROOT / "examples" / "thomsen.json"
CLUSTER = "dask_cluster"  # an existing cluster (tcp://), started before the command, stopped after it
GOALS = {("thomsen64", "processes"): 0.95, ("thomsen64", "dask"): 0.95,  # not slower, within 5 % of noise
         ("thomsen64", CLUSTER): 0.95, ("heavy", "processes"): 1.7, ("heavy", "dask"): 1.6, ("heavy", CLUSTER): 1.6}


def _load() -> str:
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:  # pragma: no cover - not on this platform
        return "n/a"


def _command() -> list[str]:
    exe = Path(sys.executable).with_name("hyparflow")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "graph_engine"]


def run(graph: Path, count: int, scheduler: str, out: Path, *extra: str) -> tuple[float, list[str], list, dict]:
    """One ``hyparflow sweep``: (wall seconds, its notes, its table, its ``--stats``)."""
    cmd = _command() + ["sweep", str(graph), "--vary", f"alpha=0.2:1.2:{count}", "--out", str(out),
                        "--scheduler", scheduler, "--workers", "2", "--stats", *extra]
    # the command's output goes to files, and its time runs until it exits, as a prompt returns: with pipes,
    # the wait would also last until every process that inherited them (the fork server of Dask's workers,
    # finishing its own interpreter) has closed them
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=so, stderr=se, text=True)
        returncode = proc.wait()
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        so.seek(0)
        se.seek(0)
        stdout, stderr = so.read(), se.read()
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {returncode}\n{stdout}{stderr}")
    notes = [line for line in stdout.splitlines() if not line.startswith(f"{count} variants (")]
    stats = {}
    for line in notes:
        if line.startswith("stats: "):
            stats = {k: float(v) for k, v in (pair.split("=") for pair in line[len("stats: "):].split())}
    stats["command_cpu_s"] = cpu
    with open(out / "sweep.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    bad = [r for r in table if r["state"] != "ok"]
    if bad:
        raise SystemExit(f"{scheduler}: {len(bad)} variants failed, first: {bad[0]['error']}")
    return wall, notes, table, stats


def _overhead(st: dict, wall: float) -> float:
    """1 - evaluation CPU / (workers x the command's wall time); 2 workers even where all ran in-process."""
    cpu = st["eval_cpu_here_s"] + st["eval_cpu_workers_s"]
    return 1 - cpu / (max(1, st["workers"] or (2 if st["there"] else 1)) * wall)


def _account(st: dict, wall: float) -> str:
    """Where one command's time went, from its ``--stats``."""
    worker = {k[len("worker_"):-2]: v for k, v in st.items() if k.startswith("worker_")}
    text = (f"evaluations {st['eval_cpu_here_s']:.2f} s CPU here ({int(st['here'])}) + "
            f"{st['eval_cpu_workers_s']:.2f} s on {int(st['workers'])} workers ({int(st['there'])}); "
            f"command {wall:.2f} s ({st['command_cpu_s']:.2f} s CPU), sweep {st['wall_s']:.2f} s "
            f"(graph load {st['plan_s']:.3f}, "
            f"table {st['collect_s']:.3f}, workers ready after {st['start_s']:.2f})")
    if "cluster_cpu_s" in st:
        text += (f"; the cluster's processes meanwhile {st['cluster_cpu_s']:.2f} s CPU "
                 f"(workers {st['cluster_workers_cpu_s']:.2f})")
    if worker:
        text += ("; workers: " + ", ".join(f"{k} {v:.2f} s" for k, v in sorted(worker.items())))
    return text


def halves(graph: Path, count: int, out: Path) -> float:
    """Two in-process commands at once, each on one half of the values (each pays its own start).

    Each runs one BLAS thread, as a worker does (``OMP_NUM_THREADS`` and its kin, where not set).
    """
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    cmds = []
    for i, (a, b, n) in enumerate(_halves(count)):
        cmds.append(_command() + ["sweep", str(graph), "--vary", f"alpha={a!r}:{b!r}:{n}", "--out", str(out / str(i))])
    t0 = time.perf_counter()
    procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env) for c in cmds]
    ends = [0.0] * len(procs)

    def wait(i: int) -> None:  # until it exits (as run() times a command), blocked in waitpid: no CPU taken
        procs[i].wait()
        ends[i] = time.perf_counter()

    waiters = [threading.Thread(target=wait, args=(i,)) for i in range(len(procs))]
    for t in waiters:
        t.start()
    for t in waiters:
        t.join()
    errors = [p.communicate()[1] for p in procs]
    wall = max(ends) - t0
    if any(p.returncode for p in procs):
        raise SystemExit(f"the two halves: {errors}")
    return wall


def _cluster_config() -> str:
    import yaml  # distributed needs it

    from graph_engine.sweep_dask_cluster import cluster_config

    return yaml.safe_dump(cluster_config(), sort_keys=False)


class ExistingCluster:
    """A Dask cluster of ``workers`` single-threaded workers in processes of its own, as a user starts one.

    ``dask scheduler`` and ``dask worker --nworkers N --nthreads 1`` from this
    environment, with the README's worker configuration (in a configuration
    folder of their own, ``DASK_CONFIG``) and ``MALLOC_TRIM_THRESHOLD_`` left out
    of their environment; Dask's defaults otherwise (one BLAS thread per worker).
    Started before the timed command, with its workers registered; shut down after it.
    """

    def __init__(self, folder: Path, workers: int = 2):
        self.folder = folder
        self.workers = workers
        self.procs: list[subprocess.Popen] = []
        self.address = ""
        self.environ: dict = {}

    def __enter__(self) -> ExistingCluster:
        from distributed import Client

        config = self.folder / "dask-config"
        config.mkdir(parents=True, exist_ok=True)
        # what the README tells users to put in the Dask configuration of the machines of their cluster
        (config / "hyparflow.yaml").write_text(_cluster_config(), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
        env["DASK_CONFIG"] = str(config)
        info = self.folder / "scheduler.json"
        info.unlink(missing_ok=True)
        bindir = Path(sys.executable).parent
        common = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env, "cwd": self.folder}
        try:
            self.procs.append(subprocess.Popen(
                [str(bindir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                 "--scheduler-file", str(info)], **common))
            self.procs.append(subprocess.Popen(
                [str(bindir / "dask"), "worker", "--scheduler-file", str(info), "--nworkers", str(self.workers),
                 "--nthreads", "1", "--no-dashboard", "--local-directory", str(self.folder / "workers")], **common))
            deadline = time.monotonic() + 60
            while not info.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            with Client(scheduler_file=str(info), timeout="30s", set_as_default=False) as client:
                client.wait_for_workers(self.workers, timeout=60)
                self.address = client.scheduler.address
                self.environ = next(iter(client.run(_worker_environ).values()))
        except BaseException:
            self.__exit__()
            raise
        return self

    def cpu(self) -> tuple[float, float]:
        """CPU seconds so far of the cluster's processes: (all of them, the worker processes alone)."""
        import psutil  # distributed needs it

        total = workers = 0.0
        for i, p in enumerate(self.procs):  # the scheduler, the nannies (the worker processes are theirs)
            try:
                top = psutil.Process(p.pid)
                procs = [top, *top.children(recursive=True)]
            except psutil.NoSuchProcess:
                continue
            for q in procs:
                try:
                    t = q.cpu_times()
                except psutil.NoSuchProcess:
                    continue
                total += t.user + t.system
                if i == 1 and q is not top:
                    workers += t.user + t.system
        return total, workers

    def __exit__(self, *exc) -> None:
        for p in reversed(self.procs):  # the workers first, then the scheduler
            p.terminate()
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.procs.clear()


def _worker_environ() -> dict:
    """The allocator and BLAS thread variables of a worker (run on it)."""
    return {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                           "MKL_NUM_THREADS")}


def import_cpu(module: str) -> float:
    """CPU seconds a fresh interpreter spends importing ``module`` (its own start-up subtracted)."""
    def cpu(code: str) -> float:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", code], check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    return max(0.0, min(cpu(f"import {module}") for _ in range(3)) - min(cpu("pass") for _ in range(3)))


def _halves(count: int) -> list[tuple[float, float, int]]:
    step = (1.2 - 0.2) / (count - 1)
    first = count // 2
    return [(0.2, 0.2 + step * (first - 1), first), (0.2 + step * first, 1.2, count - first)]


class Tally:
    """One sweep's commands: the best time and its ``--stats`` per label; every table equal to the first."""

    def __init__(self, name: str):
        self.name = name
        self.best: dict[str, float] = {}
        self.account: dict[str, dict] = {}  # the --stats of each label's best run
        self.reference: list | None = None

    def record(self, label: str, wall: float, stats: dict, values: list) -> None:
        if self.reference is None:
            self.reference = values
        elif values != self.reference:
            diff = next(i for i, (a, b) in enumerate(zip(self.reference, values)) if a != b)
            raise SystemExit(f"{self.name} {label}: variant {diff} differs from in-process: "
                             f"{values[diff]} != {self.reference[diff]}")
        if wall < self.best.get(label, float("inf")):
            self.best[label] = wall
            self.account[label] = stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heavy-variants", type=int, default=128)
    ap.add_argument("--heavy-size", type=int, default=49, help="u_count = v_count of the heavy sweep")
    ap.add_argument("--repeat", type=int, default=5, help="rounds of thomsen64: each command runs once a "
                    "round, right after an in-process command (its pair); the median of the pairs' ratios is its "
                    "speed-up")
    ap.add_argument("--heavy-repeat", type=int, default=3, help="rounds of the heavy sweep (its pairs as "
                    "thomsen64's)")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--schedulers", default="", help="a comma-separated subset of processes,dask,dask_cluster "
                    "(in-process always runs: it is the reference)")
    ap.add_argument("--no-forced", action="store_true", help="skip the thomsen64 runs with --workers-only")
    args = ap.parse_args(argv)

    schedulers = ["inprocess", "processes"]
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("dask: distributed not installed, skipped")
    else:
        if not args.no_dask:
            schedulers += ["dask", CLUSTER]
    if args.schedulers:
        wanted = set(args.schedulers.split(","))
        schedulers = [s for s in schedulers if s == "inprocess" or s in wanted]
    print(f"{os.cpu_count()} CPUs, load average {_load()}; {args.repeat} round(s) of thomsen64, "
          f"{args.heavy_repeat} of heavy, each command paired with an in-process command run just before it; "
          f"the physical limit on 2 workers is a speed-up of {min(2, os.cpu_count() or 1)}")
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        heavy = Path(tmp) / "thomsen-heavy.json"
        d = json.loads(THOMSEN.read_text(encoding="utf-8"))
        for node in d["nodes"]:
            if node["id"] == "normals":
                node["params"].update(u_count=args.heavy_size, v_count=args.heavy_size)
        heavy.write_text(json.dumps(d), encoding="utf-8")
        sweeps = [("thomsen64", THOMSEN, 64, args.repeat, [(s, ()) for s in schedulers]
                   + ([] if args.no_forced else [(s, ("--workers-only",)) for s in schedulers[1:]])),
                  ("heavy", heavy, args.heavy_variants, args.heavy_repeat, [(s, ()) for s in schedulers])]
        met = True
        cluster_env: dict = {}

        def one(name: str, graph: Path, count: int, scheduler: str, extra: tuple, label: str, r: int) -> tuple:
            """One command: (wall, its --stats, its table without the time column, the load before it)."""
            out = Path(tmp) / f"{name}-{label}-{r}"
            if scheduler == CLUSTER:
                with ExistingCluster(Path(tmp) / "cluster") as cluster:
                    if not cluster_env:
                        cluster_env.update(cluster.environ)
                        print("  (the existing cluster: 2 workers of 1 thread, their environment "
                              f"{cluster_env})")
                    load = _load()
                    cpu0 = cluster.cpu()
                    wall, notes, table, stats = run(graph, count, cluster.address, out, *extra)
                    cpu1 = cluster.cpu()
                    stats["cluster_cpu_s"] = cpu1[0] - cpu0[0]
                    stats["cluster_workers_cpu_s"] = cpu1[1] - cpu0[1]
            else:
                load = _load()
                wall, notes, table, stats = run(graph, count, scheduler, out, *extra)
            per = statistics.median(float(row["time"]) for row in table)
            print(f"  {label:<20} {wall:6.2f} s   median variant {per * 1000:4.0f} ms   load {load}"
                  + "".join(f"\n    {n}" for n in notes if not n.startswith("stats: "))
                  + f"\n    {_account(stats, wall)}")
            return wall, stats, [{k: v for k, v in row.items() if k != "time"} for row in table]

        for name, graph, count, rounds, runs in sweeps:
            tally = Tally(name)
            best, account = tally.best, tally.account
            ratios: dict[str, list[float]] = {}  # label -> in-process / it, a pair of commands run one after the other
            inprocess: list[float] = []
            print(f"{name}: {count} variants of the {graph.name} graph; each command follows an in-process "
                  "command of its own, its pair")

            for r in range(rounds):
                for scheduler, extra in runs:
                    if scheduler == "inprocess":
                        continue
                    label = scheduler + ("_forced" if extra else "")
                    ref = one(name, graph, count, "inprocess", (), "inprocess", r)
                    tally.record("inprocess", *ref)
                    inprocess.append(ref[0])
                    got = one(name, graph, count, scheduler, extra, label, r)
                    tally.record(label, *got)
                    ratios.setdefault(label, []).append(ref[0] / got[0])
                    print(f"    pair {r + 1}: in-process {ref[0]:.2f} s / {label} {got[0]:.2f} s = "
                          f"{ref[0] / got[0]:.2f}")
            if not ratios:  # in-process alone
                for r in range(rounds):
                    ref = one(name, graph, count, "inprocess", (), "inprocess", r)
                    tally.record("inprocess", *ref)
                    inprocess.append(ref[0])
            middle = statistics.median(inprocess)
            if name == "heavy":
                load = _load()
                wall = halves(graph, count, Path(tmp) / "halves")
                best["halves"] = wall
                ratios["halves"] = [middle / wall]
                print(f"  {'halves':<20} {wall:6.2f} s   load {load}\n    two in-process commands at once, on half "
                      "of the variants each, one BLAS thread each (each pays its own start)")
                if "dask" in best:
                    # A local Dask cluster imports distributed twice (here, for the client and the scheduler,
                    # and in the process its workers fork from) while each CPU could be evaluating instead:
                    # on 2 CPUs that costs about one import's CPU time of wall time over the halves.
                    cost = import_cpu("distributed")
                    best["dask_floor"] = wall + cost
                    ratios["dask_floor"] = [middle / (wall + cost)]
                    print(f"  {'dask_floor':<20} {wall + cost:6.2f} s   the halves + importing distributed "
                          f"({cost:.2f} s CPU), paid on each of the 2 CPUs")
            print(f"sweep_{name}_inprocess_s={best['inprocess']:.3f}")
            print(f"sweep_{name}_inprocess_median_s={middle:.3f}")
            cpu_here = account["inprocess"]["eval_cpu_here_s"]
            print(f"sweep_{name}_eval_cpu_per_variant_ms={cpu_here / count * 1000:.1f}")
            for label, st in account.items():
                cpu = st["eval_cpu_here_s"] + st["eval_cpu_workers_s"]
                print(f"sweep_{name}_overhead_fraction_{label}={_overhead(st, best[label]):.3f}")
                if label != "inprocess":
                    print(f"sweep_{name}_eval_cpu_ratio_{label}={cpu / cpu_here:.3f}")
            for label, wall in best.items():
                if label == "inprocess":
                    continue
                # the median of the pairs' ratios: each pair ran one after the other, in the same load
                speedup = statistics.median(ratios[label])
                print(f"sweep_{name}_{label}_s={wall:.3f}")
                print(f"sweep_{name}_{label}_pairs=" + ",".join(f"{x:.2f}" for x in ratios[label]))
                print(f"sweep_{name}_{label}_speedup={speedup:.2f}")
                goal = GOALS.get((name, label))
                if goal is not None and speedup < goal:
                    met = False
                    print(f"  goal {name} {label} >= {goal}: not met")
        print(f"load average after: {_load()}; goals {'met' if met else 'not all met'} "
              "(a busy machine lowers the speed-ups: measure on a quiet one)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
