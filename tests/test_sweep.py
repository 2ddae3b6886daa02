"""Sweeps: ranges, grid and zip, failing variants as rows, CSV, exports, worker caches, process pool, Dask."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import socket
import sys
import warnings
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

from graph_engine import cli, sweep_worker  # noqa: E402
from graph_engine import sweep as sw  # noqa: E402
from graph_engine.fileformat import GraphFileError  # noqa: E402
from graph_engine.progress import ProgressBar  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"
TEXT = DEMO.read_text(encoding="utf-8")
EXTRA = ["demo_nodes:register"]


@pytest.fixture(autouse=True)
def demo_nodes_env(monkeypatch):
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "demo_nodes:register")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(FIXTURES), os.environ.get("PYTHONPATH", "")]))


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# -- ranges and variants ----------------------------------------------------------------------
def test_parse_vary():
    assert sw.parse_vary("alpha=0:1:3") == ("alpha", [0.0, 0.5, 1.0])
    assert sw.parse_vary("n=1:10:10") == ("n", list(range(1, 11)))
    assert sw.parse_vary("n=1:2:3") == ("n", [1.0, 1.5, 2.0])  # not whole steps: floats
    assert sw.parse_vary("x.y=-1e-3:1e-3:1") == ("x.y", [-0.001])
    assert sw.parse_vary("t=0.3:0.9:4") == ("t", [0.3, 0.5, 0.7, 0.9])  # decimal linspace, rounded once
    assert sw.parse_vary("t=1:0:3") == ("t", [1, 0.5, 0])
    name, values = sw.parse_vary("t=0.1:0.7:7")
    assert values[0] == 0.1 and values[-1] == 0.7 and len(values) == 7
    for bad in ["alpha", "alpha=0:1", "alpha=0:1:0", "alpha=0:1:2.5", "alpha=a:1:2", "=0:1:2", "a=0:inf:2",
                "a=0:1:99999999", "a=0:1e400:2", "a=0:1:1e1"]:
        with pytest.raises(sw.SweepError):
            sw.parse_vary(bad)


def test_variants_grid_and_zip():
    grid = sw.variants(["a=0:1:2", "b=10:30:3"])
    assert grid == [{"a": a, "b": b} for a in (0, 1) for b in (10, 20, 30)]
    assert sw.variants({"a": [1, 2], "b": [3, 4]}, zip=True) == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]
    with pytest.raises(sw.SweepError, match="same COUNT"):
        sw.variants(["a=0:1:2", "b=0:1:3"], zip=True)
    with pytest.raises(sw.SweepError, match="given twice"):
        sw.variants(["a=0:1:2", "a=0:1:3"])


# -- in-process sweeps ------------------------------------------------------------------------
def test_grid_sweep_rows_and_csv(tmp_path):
    seen = []
    rows = sw.sweep(TEXT, ["value=0:3:4", "factor=1:2:2"], metrics=["result", "s.value"], out_dir=tmp_path,
                    extra_nodes=EXTRA, progress=lambda d, t: seen.append((d, t)))
    assert [(r["value"], r["factor"]) for r in rows] == [(v, f) for v in range(4) for f in (1, 2)]
    assert all(r["state"] == "ok" and r["error"] == "" for r in rows)
    assert [r["result"] for r in rows] == [float(v * f) for v in range(4) for f in (1, 2)]
    assert [r["s.value"] for r in rows] == [r["result"] for r in rows]
    assert seen == [(i, 8) for i in range(1, 9)]
    table = read_csv(tmp_path / "sweep.csv")
    assert list(table[0]) == ["variant", "value", "factor", "result", "s.value", "state", "time", "error"]
    assert [float(r["result"]) for r in table] == [r["result"] for r in rows]
    assert [int(r["variant"]) for r in table] == list(range(8))
    assert sorted(p.name for p in tmp_path.iterdir()) == [".sweep.csv.key", "sweep.csv"]  # no temp files, exports


def test_zip_sweep_and_default_metrics(tmp_path):
    rows = sw.sweep(TEXT, ["value=1:3:3", "factor=3:1:3"], zip=True, extra_nodes=EXTRA)
    assert [(r["value"], r["factor"], r["result"]) for r in rows] == [(1, 3, 3.0), (2, 2, 4.0), (3, 1, 3.0)]
    assert set(rows[0]) == {"variant", "value", "factor", "result", "state", "time", "error"}


def test_failing_variants_are_rows_not_aborts(tmp_path):
    # value * 3 over the limit of 10 fails in demo.check; value 2e6 is refused by the param itself
    rows = sw.sweep(TEXT, {"value": [1, 4, 2e6, 3]}, out_dir=tmp_path, extra_nodes=EXTRA)
    assert [r["state"] for r in rows] == ["ok", "error", "error", "ok"]
    assert rows[1]["error"] == "c (demo.check): x = 12.0 is over the limit 10.0" and rows[1]["result"] is None
    assert "param 'value'" in rows[2]["error"] and "must be <= 1000000.0" in rows[2]["error"]
    assert rows[3]["result"] == 9.0  # the sweep went on, and the failed variants left nothing behind
    table = read_csv(tmp_path / "sweep.csv")
    assert [r["state"] for r in table] == ["ok", "error", "error", "ok"] and table[1]["result"] == ""


def test_warning_state(tmp_path):
    rows = sw.sweep(TEXT, {"value": [1, 3], "c.warn_above": [5, 5]}, zip=True, extra_nodes=EXTRA)
    assert [r["state"] for r in rows] == ["ok", "warning"] and rows[1]["result"] == 9.0


def test_non_scalar_metric_is_a_row_error():
    d = json.loads(TEXT)
    d["nodes"].append({"id": "g", "type": "demo.grid", "type_version": 1, "params": {"n": 2}})
    rows = sw.sweep(json.dumps(d), {"value": [1]}, metrics=["g.points", "result"], extra_nodes=EXTRA)
    assert rows[0]["state"] == "error" and "metric 'g.points'" in rows[0]["error"]
    assert "not a scalar (ndarray of shape (4, 2))" in rows[0]["error"] and rows[0]["result"] == 3.0
    d["outputs"]["pts"] = "g.points"  # by default only the scalar graph outputs are metrics
    rows = sw.sweep(json.dumps(d), {"value": [1]}, extra_nodes=EXTRA)
    assert rows[0]["state"] == "ok" and "pts" not in rows[0] and rows[0]["result"] == 3.0


def test_exports_per_variant(tmp_path):
    rows = sw.sweep(TEXT, {"value": [1, 2, 3]}, out_dir=tmp_path, exports=True, extra_nodes=EXTRA)
    assert [r["state"] for r in rows] == ["ok"] * 3
    assert [json.loads((tmp_path / f"variant-{i:04d}" / "value.json").read_text()) for i in range(3)] == [3.0, 6.0, 9.0]
    with pytest.raises(sw.SweepError, match="output folder"):
        sw.sweep(TEXT, {"value": [1]}, exports=True, extra_nodes=EXTRA)


def test_workers_get_absolute_variant_folders(tmp_path, monkeypatch):
    seen = []
    real = sw.run_variant
    monkeypatch.setattr(sw, "run_variant", lambda *a, **kw: seen.append(kw["out_dir"]) or real(*a, **kw))
    monkeypatch.chdir(tmp_path)
    rows = sw.sweep(TEXT, {"value": [1, 2]}, out_dir="rel", exports=True, extra_nodes=EXTRA)
    assert [r["state"] for r in rows] == ["ok", "ok"]
    assert seen == [str(tmp_path / "rel" / f"variant-{i:04d}") for i in range(2)]
    assert (tmp_path / "rel" / "sweep.csv").exists()


def test_export_path_safety_in_a_sweep(tmp_path):
    d = json.loads(TEXT)
    d["nodes"][3]["params"]["path"] = "../../escape.json"
    rows = sw.sweep(json.dumps(d), {"value": [1]}, out_dir=tmp_path / "o", exports=True, extra_nodes=EXTRA)
    assert rows[0]["state"] == "error" and "outside the output directory" in rows[0]["error"]
    assert not (tmp_path / "escape.json").exists()


def test_setup_errors_raise_before_running():
    with pytest.raises(sw.SweepError, match="neither a graph input"):
        sw.sweep(TEXT, {"nope": [1]}, extra_nodes=EXTRA)
    with pytest.raises(sw.SweepError, match="no output 'nope'"):
        sw.sweep(TEXT, {"value": [1]}, metrics=["s.nope"], extra_nodes=EXTRA)
    with pytest.raises(sw.SweepError, match="unknown scheduler"):
        sw.sweep(TEXT, {"value": [1]}, scheduler="cloud", extra_nodes=EXTRA)
    with pytest.raises(sw.SweepError, match="reserved"):  # a graph output named like a column
        sw.sweep(TEXT.replace('"result": "c.value"', '"state": "c.value"'), {"value": [1]}, extra_nodes=EXTRA)
    with pytest.raises(GraphFileError):
        sw.sweep(TEXT.replace("demo.scale", "demo.Scail"), {"value": [1]}, extra_nodes=EXTRA)


def test_a_linked_param_cannot_be_varied():
    # the link overrides the stored value: every variant would compute the same thing
    d = json.loads(TEXT)
    d["links"].append({"from": "a.value", "to": "c.warn_above"})
    d["inputs"]["warn"] = "c.warn_above"
    for name in ("warn", "c.warn_above"):
        with pytest.raises(sw.SweepError, match="is linked from a.value, and the link overrides"):
            sw.sweep(json.dumps(d), {name: [1, 2]}, extra_nodes=EXTRA)
    rows = sw.sweep(json.dumps(d), {"value": [1, 2]}, extra_nodes=EXTRA)  # its source can be varied
    assert [r["result"] for r in rows] == [3.0, 6.0]


def test_worker_cache_reuses_graphs_and_resets_params():
    sweep_worker._WORKER_GRAPHS.clear()
    loads = sweep_worker.LOADS
    first = sw.run_variant(TEXT, {"value": 3}, metrics=["result"], extra_nodes=EXTRA)
    entry = next(iter(sweep_worker._WORKER_GRAPHS.values()))
    computed = entry.evaluator.compute_count
    again = sw.run_variant(TEXT, {"value": 3}, metrics=["result"], extra_nodes=EXTRA)
    assert first["metrics"] == again["metrics"] == {"result": 9.0}
    assert len(sweep_worker._WORKER_GRAPHS) == 1 and entry.evaluator.compute_count == computed  # all from cache
    assert sweep_worker.LOADS == loads + 1  # the graph was loaded once
    # a later variant not setting "value" sees the file's value again (2.0), not the last variant's
    other = sw.run_variant(TEXT, {"factor": 1}, metrics=["result"], extra_nodes=EXTRA)
    assert other["metrics"] == {"result": 2.0}


def test_csv_write_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "sweep.csv"
    target.write_text("old\n")

    def crash(src, dst):
        raise OSError("simulated")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError):
        sw.write_csv([{"a": 1}], target, ["a"])
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["sweep.csv"]


# -- the command line ---------------------------------------------------------------------------
def test_cli_sweep(tmp_path, capsys):
    code = cli.main(["sweep", str(DEMO), "--vary", "value=1:4:4", "--metric", "result", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 1  # value 4 -> 12 fails the check
    assert "variant 0003: error: c (demo.check): x = 12.0 is over the limit 10.0" in out
    assert "4 variants (1 error, 3 ok)" in out and err == ""  # no bar: stderr is not a terminal
    assert [r["state"] for r in read_csv(tmp_path / "sweep.csv")] == ["ok", "ok", "ok", "error"]
    code = cli.main(["sweep", str(DEMO), "--vary", "value=1:3:3", "--vary", "factor=1:2:2", "--zip",
                     "--out", str(tmp_path)])
    assert code == 2 and "same COUNT" in capsys.readouterr().err
    code = cli.main(["sweep", str(DEMO), "--vary", "value=0:1:2", "--out", str(tmp_path), "--exports"])
    assert code == 0 and (tmp_path / "variant-0001" / "value.json").exists()
    assert cli.main(["sweep", str(DEMO), "--out", str(tmp_path)]) == 2  # --vary is required


def test_progress_bar_draws_only_on_a_terminal():
    quiet = io.StringIO()
    bar = ProgressBar(stream=quiet)
    bar.update(1, 2)
    bar.close()
    assert quiet.getvalue() == ""

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    with ProgressBar(stream=tty, width=4, min_interval=0) as bar:
        bar.update(1, 4, "a")
        bar.update(4, 4, "b")
    text = tty.getvalue()
    assert text.startswith("\r[#...] 1/4  25%  a") and "\r[####] 4/4 100%  b" in text and text.endswith(" \n")


def test_progress_bar_follows_an_evaluation():
    from graph_engine.evaluate import Evaluator
    from graph_engine.fileformat import loads

    class Tty(io.StringIO):
        def isatty(self):
            return True

    g = loads(TEXT, registry=sw.configured_registry(EXTRA))
    tty = Tty()
    bar = ProgressBar(stream=tty, min_interval=0)
    ev = Evaluator(g)
    detach = bar.attach(ev.events)
    ev.evaluate(["c"])
    detach()
    text = tty.getvalue()
    assert "1/3" in text and "3/3 100%" in text and text.endswith("\n")


# -- parallel schedulers --------------------------------------------------------------------------
WORK = json.dumps({
    "format": "hyparflow-graph",
    "version": 1,
    "nodes": [
        {"id": "a", "type": "demo.number", "type_version": 1, "params": {"value": 0.0}},
        {"id": "w", "type": "demo.work", "type_version": 1, "params": {"iterations": 3}},
        {"id": "c", "type": "demo.check", "type_version": 1, "params": {"limit": 2.5}},
    ],
    "links": [{"from": "a.value", "to": "w.x"}, {"from": "w.value", "to": "c.x"}],
    "inputs": {"x": "a.value", "iterations": "w.iterations"},
    "outputs": {"y": "c.value", "w": "w.value"},
})


def _values(rows):
    return [{k: v for k, v in r.items() if k != "time"} for r in rows]


def test_process_pool_equals_in_process():
    varies = ["x=0:3:4", "iterations=1:2:2"]
    local = sw.sweep(WORK, varies, extra_nodes=EXTRA)
    notes = []
    pool = sw.sweep(WORK, varies, scheduler="processes", workers=2, workers_only=True, extra_nodes=EXTRA,
                    note=notes.append)
    assert _values(pool) == _values(local)
    assert [r["w"] for r in pool] == [r["w"] for r in local]  # bit for bit
    assert [r["state"] for r in local].count("error") == 2  # x = 3 fails the check in both
    assert notes == []  # every variant ran on the workers


def test_stats_account_for_where_the_time_went(capsys, tmp_path):
    varies = ["x=0:3:4", "iterations=20:40:2"]
    seen = []
    sw.sweep(WORK, varies, extra_nodes=EXTRA, stats=seen.append)
    sw.sweep(WORK, varies, scheduler="processes", workers=2, workers_only=True, extra_nodes=EXTRA, stats=seen.append)
    here, pool = seen
    assert (here.here, here.there, here.workers, here.eval_cpu_workers, here.worker) == (8, 0, 0, 0.0, {})
    assert (pool.here, pool.there, pool.workers, pool.eval_cpu_here) == (0, 8, 2, 0.0)
    for st in seen:
        assert 0 < st.eval_cpu <= st.wall * max(1, st.workers) and 0 <= st.overhead_fraction < 1
        assert 0 < st.plan < st.wall and 0 < st.collect < st.wall
    # the workers' own account: their evaluations are the rows' CPU, within their whole CPU
    assert pool.worker["eval_cpu"] == pytest.approx(pool.eval_cpu_workers)
    assert pool.worker["cpu"] >= pool.worker["eval_cpu"] and pool.start > 0
    assert {"warm", "wait", "send"} <= set(pool.worker)
    assert cli.main(["sweep", str(DEMO), "--vary", "value=0:1:3", "--stats", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "stats: wall_s=" in out and " here=3 " in out and "overhead_fraction=" in out


def test_a_variant_sends_back_plain_values_only():
    import pickle

    res = sw.run_variant(WORK, {"x": 1.0}, metrics=("y", "w"), extra_nodes=EXTRA)
    assert set(res) == {"state", "time", "cpu", "metrics", "error", "warnings", "files", "worker"}
    assert res["state"] == "ok" and 0 < res["cpu"] and len(pickle.dumps(res)) < 1000


def test_pool_workers_load_the_graph_once_and_take_batches():
    from collections import deque

    from graph_engine.sweep_schedulers import ProcessPool

    job = sweep_worker.Job(WORK, extra_nodes=tuple(EXTRA), metrics=("y",))
    pending = deque(range(12))
    pool = ProcessPool(job, lambda k: (k, {"x": k / 10}, None), 2, pending)
    pool.start()
    try:
        while pool.starting():  # each worker loads the graph before it is ready
            pool.poll(0.1)
        sizes = []
        results = []
        while pending or pool.busy():
            before = len(pending)
            pool.dispatch(pending, lambda: 3)
            sizes.append(before - len(pending))
            results += pool.poll(1.0)
    finally:
        pool.close(wait=True)
    assert sorted(k for k, _ in results) == list(range(12))
    assert max(sizes) == 12 and all(r["state"] == "ok" for _, r in results)  # 2 workers x 2 batches of 3 ahead
    assert len({r["worker"] for _, r in results}) == 2 and not any(s.process.is_alive() for s in pool.slots)
    ref = {k: sw.run_variant(job, {"x": k / 10})["metrics"] for k in range(12)}
    assert {k: r["metrics"] for k, r in results} == ref


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_small_sweep_on_a_tcp_cluster_does_not_import_distributed(tmp_path):
    """The command a user waits for: a sweep that runs in-process pays nothing for the cluster it does not use."""
    import subprocess

    code = ("import sys\nfrom graph_engine import cli\n"
            f"code = cli.main(['sweep', {str(DEMO)!r}, '--vary', 'value=0:1:3', '--scheduler', 'tcp://127.0.0.1:9', "
            f"'--out', {str(tmp_path)!r}])\n"
            "print(code, 'distributed' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stdout.splitlines()[-1] == "0 False", proc.stdout + proc.stderr
    assert "(not contacted)" in proc.stdout
    assert len(read_csv(tmp_path / "sweep.csv")) == 3


def test_the_worker_preload_imports_the_engine_and_every_node_pack():
    """``graph_engine.sweep_preload``, given to the workers of a cluster of one's own, leaves nothing for the first
    sweep to import: the sweep worker and the module of every node type (a fresh interpreter)."""
    import subprocess

    from graph_engine.sweep import configured_registry
    from graph_engine.sweep_schedulers import preload_modules

    env = {k: v for k, v in os.environ.items() if k != "HYPARFLOW_EXTRA_NODES"}
    wanted = preload_modules(configured_registry([]))  # worked out here: the child imports the preload alone
    assert "nodes.analysis" in wanted
    code = ("import sys, graph_engine.sweep_preload\n"
            f"missing = [m for m in {wanted!r} if m not in sys.modules]\n"
            "print(missing, 'graph_engine.sweep_worker' in sys.modules, 'distributed' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.stdout.split() == ["[]", "True", "False"], proc.stdout + proc.stderr


def test_dask_sweep_plugin_runs_the_kernel_on_one_thread_per_worker(monkeypatch):
    """On a cluster of one's own the sweep's plugin sets HYPARFLOW_THREADS=1 where workers have none, then unsets it.

    Left to the CPUs, each single-threaded worker ran every chunked pass on a
    thread per CPU (two workers on two CPUs: four threads). A value the worker's
    environment has is kept.
    """
    pytest.importorskip("distributed")
    import dask
    from distributed import LocalCluster

    from graph_engine import sweep_dask_cluster

    monkeypatch.delenv("HYPARFLOW_THREADS", raising=False)  # the workers inherit this environment
    for var in dask.config.get("distributed.nanny.pre-spawn-environ"):  # Dask's Nanny sets them here: put back
        had = os.environ.get(var)
        monkeypatch.setenv(var, "")  # recorded: put back (or unset) after the test
        if had is None:
            monkeypatch.delenv(var)
        else:
            monkeypatch.setenv(var, had)
    job = sweep_worker.Job(WORK, extra_nodes=tuple(EXTRA))
    varies = ["x=0:3:4"]
    local = sw.sweep(WORK, varies, extra_nodes=EXTRA)

    def threads():
        return __import__("os").environ.get("HYPARFLOW_THREADS")

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster, \
            sweep_dask_cluster.Client(cluster, set_as_default=False) as client:
        assert set(client.run(threads).values()) == {None}
        client.register_plugin(sweep_dask_cluster.WarmGraph(job), name="hyparflow-sweep-test")
        assert set(client.run(threads).values()) == {"1"}  # one thread in each worker process
        client.register_plugin(sweep_dask_cluster.WarmGraph(sweep_worker.Job(WORK + " ", extra_nodes=tuple(EXTRA))),
                               name="hyparflow-sweep-other")  # a second sweep on the same workers
        client.unregister_worker_plugin("hyparflow-sweep-test")
        assert set(client.run(threads).values()) == {"1"}  # still held by the other sweep
        client.unregister_worker_plugin("hyparflow-sweep-other")
        assert set(client.run(threads).values()) == {None}  # unset with the last one
        rows = sw.sweep(WORK, varies, scheduler=cluster.scheduler_address, workers_only=True, extra_nodes=EXTRA)
        assert _values(rows) == _values(local)
        assert set(client.run(threads).values()) == {None}  # put back when the sweep ends
        client.run(lambda: __import__("os").environ.__setitem__("HYPARFLOW_THREADS", "3"))
        client.register_plugin(sweep_dask_cluster.WarmGraph(job), name="hyparflow-sweep-test")
        assert set(client.run(threads).values()) == {"3"}  # the worker's own value is kept
        client.unregister_worker_plugin("hyparflow-sweep-test")
        assert set(client.run(threads).values()) == {"3"}


def test_dask_local_cluster_equals_in_process(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from graph_engine import sweep_dask, sweep_dask_cluster

    started = []

    class Spy(sweep_dask_cluster.LocalCluster):  # what the sweep's own cluster looks like from inside
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            with sweep_dask_cluster.Client(self, set_as_default=False) as client:
                env = client.run(lambda: __import__("os").environ.get("MALLOC_TRIM_THRESHOLD_"))
                ticks = client.run(lambda: __import__("dask").config.get("distributed.admin.tick.interval"))
                plugins = client.run(lambda dask_worker: sorted(dask_worker.plugins))
            started.append((len(self.scheduler_info["workers"]), sorted(set(env.values()), key=str),
                            sys.getswitchinterval()))  # short while it starts: the variants here hold the GIL
            started.append(sorted(set(ticks.values())))  # the workers' event loops wake up seldom
            # the workers joined with the sweep's graph loaded: nothing to register after the start
            started.append([len(names) - len([p for p in names if not p.startswith("hyparflow-sweep-")])
                            for names in plugins.values()])

    monkeypatch.setattr(sweep_dask_cluster, "LocalCluster", Spy)
    before = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    interval = sys.getswitchinterval()
    two = ["x=0:3:2"]  # x = 0 passes the check, x = 3 fails it
    local = sw.sweep(WORK, two, extra_nodes=EXTRA)
    holder = socket.socket()  # another cluster's port: the sweep's own cluster does not warn about it
    with contextlib.suppress(OSError):
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    with holder, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        remote = sw.sweep(WORK, two, scheduler="dask", workers=min(8, sw.max_workers()), workers_only=True,
                          extra_nodes=EXTRA, out_dir=tmp_path)
    assert not [w for w in caught if "already in use" in str(w.message)]
    assert started == [(2, [None], sweep_dask._START_SWITCH_INTERVAL),  # a worker per variant, not 8; glibc's malloc
                       [sweep_dask_cluster._QUIET["distributed.admin.tick.interval"]],
                       [1, 1]]  # the sweep's plugin on each worker as it joined
    assert sys.getswitchinterval() == interval  # put back once the workers are ready
    assert os.environ.get("MALLOC_TRIM_THRESHOLD_") == before  # nothing leaked into this process
    assert _values(remote) == _values(local) and [r["state"] for r in local] == ["ok", "error"]
    assert [r["w"] for r in remote] == [r["w"] for r in local]  # bit for bit
    assert [r["state"] for r in read_csv(tmp_path / "sweep.csv")] == ["ok", "error"]
    # an existing scheduler, reached by its tcp:// address
    from distributed import LocalCluster

    varies = ["x=0:3:4", "iterations=1:2:2"]
    local = sw.sweep(WORK, varies, extra_nodes=EXTRA)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        rows = sw.sweep(WORK, varies, scheduler=address, workers_only=True, extra_nodes=EXTRA)
        with sweep_dask_cluster.Client(address, set_as_default=False) as client:
            plugins = client.run(lambda dask_worker: sorted(dask_worker.plugins))
    assert _values(rows) == _values(local)
    assert not [p for names in plugins.values() for p in names if p.startswith("hyparflow")]  # removed again
    monkeypatch.setattr(sweep_dask, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(sw.SweepError, match="cannot connect"):
        sw.sweep(WORK, ["x=0:1:2"], scheduler="tcp://127.0.0.1:9", workers_only=True, extra_nodes=EXTRA)
    # a sweep too small for workers runs here without contacting the cluster
    notes: list[str] = []
    rows = sw.sweep(WORK, ["x=0:1:2"], scheduler="tcp://127.0.0.1:9", extra_nodes=EXTRA, note=notes.append)
    assert [r["state"] for r in rows] == ["ok", "ok"]
    assert notes == ["ran in-process: 2 variants of about " + notes[0].split("about ")[1].split(";")[0]
                     + "; they cost less than using the Dask cluster at tcp://127.0.0.1:9 (not contacted) would "
                     "save (--workers-only runs them there)"]
