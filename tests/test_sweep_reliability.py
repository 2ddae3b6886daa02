"""Sweeps keep what they computed: bounded variants, checked workers and output folder, rows kept on an
interrupt or a full disk, --resume, dead pool workers replaced; and sweeps too small for workers run here.

The risky cases run the command line in a subprocess with an address-space limit (and a file-size limit
for the full disk), so that a regression fails the test instead of exhausting the machine.
"""
from __future__ import annotations

import csv
import json
import multiprocessing
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))

from graph_engine import cli, sweep_schedulers  # noqa: E402
from graph_engine import sweep as sw  # noqa: E402

DEMO = FIXTURES / "demo_graph.json"
TEXT = DEMO.read_text(encoding="utf-8")
EXTRA = ["demo_nodes:register"]
GIB = 1024**3


@pytest.fixture(autouse=True)
def demo_nodes_env(monkeypatch):
    monkeypatch.setenv("HYPARFLOW_EXTRA_NODES", "demo_nodes:register,crash_nodes:register")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(FIXTURES), os.environ.get("PYTHONPATH", "")]))


def work_graph(iterations: int = 3, *, kill: bool = False) -> str:
    """x -> demo.work (iterations x ~2 ms of numpy) -> demo.exit -> demo.check (fails above 2.5)."""
    return json.dumps({
        "format": "hyparflow-graph",
        "version": 1,
        "nodes": [
            {"id": "a", "type": "demo.number", "type_version": 1, "params": {"value": 0.0}},
            {"id": "w", "type": "demo.work", "type_version": 1, "params": {"iterations": iterations}},
            {"id": "e", "type": "demo.exit", "type_version": 1, "params": {"kill": kill}},
            {"id": "c", "type": "demo.check", "type_version": 1, "params": {"limit": 2.5}},
        ],
        "links": [{"from": "a.value", "to": "w.x"}, {"from": "w.value", "to": "e.x"},
                  {"from": "e.value", "to": "c.x"}],
        "inputs": {"x": "a.value", "iterations": "w.iterations"},
        "outputs": {"y": "c.value"},
    })


WORK = work_graph()
EXTRAS = ["demo_nodes:register", "crash_nodes:register"]


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def without_time(table):
    return [{k: v for k, v in row.items() if k != "time"} for row in table]


def data_lines(path) -> int:
    """Whole rows in a partial sweep file (after its mark line and header; a row cut short does not count)."""
    return max(0, Path(path).read_text(encoding="utf-8").count("\n") - 2)


def limited(address_space: int = 2 * GIB, file_size: int | None = None):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))
        if file_size is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))
    return apply


def hyparflow(*args, limit=None, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graph_engine", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit or limited())


# -- refused before any variant runs -------------------------------------------------------------------
def test_a_grid_over_the_variant_limit_exits_2_at_once(tmp_path):
    t0 = time.perf_counter()
    proc = hyparflow("sweep", DEMO, "--vary", "value=0:1:1000", "--vary", "factor=0:1:1000",
                     "--vary", "c.limit=0:1:1000", "--out", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    assert "1000 x 1000 x 1000 = 1,000,000,000 variants, more than the limit of 1,000,000" in proc.stderr
    assert "MemoryError" not in proc.stderr and "internal" not in proc.stderr and proc.stdout == ""
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "out").exists()
    with pytest.raises(sw.SweepError, match="limit of 1,000,000 variants"):
        sw.variants([("a", range(1001)), ("b", range(1000))])
    assert len(sw.variants([("a", range(1000)), ("b", range(1000))])) == 1_000_000  # the limit itself is fine


@pytest.mark.parametrize("bad", ["1e9", "0", "-1", "2.5", "two", str(sw.max_workers() + 1)])
def test_workers_is_a_whole_number_within_the_cap(bad, tmp_path, capsys, monkeypatch):
    ran = []
    monkeypatch.setattr(sw, "run_variant", lambda *a, **kw: ran.append(a))
    code = cli.main(["sweep", str(DEMO), "--vary", "value=1:2:2", "--workers", bad, "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and ran == []
    assert f"argument --workers: expected a whole number from 1 to {sw.max_workers()}" in err and repr(bad) in err
    with pytest.raises(sw.SweepError, match="workers: expected a whole number"):
        sw.sweep(TEXT, {"value": [1]}, workers=10**9, extra_nodes=EXTRA)
    with pytest.raises(sw.SweepError, match="workers"):
        sw.sweep(TEXT, {"value": [1]}, workers=True, extra_nodes=EXTRA)


def _refuse_writes(folder: Path):
    """Make ``folder`` refuse new files (immutable as root, read-only otherwise); None when nothing does."""
    if shutil.which("chattr") and subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0:
        undo = lambda: subprocess.run(["chattr", "-i", str(folder)], capture_output=True)  # noqa: E731
    else:
        folder.chmod(0o555)
        undo = lambda: folder.chmod(0o755)  # noqa: E731
    try:
        (folder / "probe").touch()
    except OSError:
        return undo
    (folder / "probe").unlink()
    undo()
    return None


def test_an_output_folder_that_takes_no_files_is_refused_before_any_variant(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    undo = _refuse_writes(out)
    if undo is None:
        pytest.skip("nothing here makes a folder refuse files")
    ran = []
    monkeypatch.setattr(sw, "run_variant", lambda *a, **kw: ran.append(a))
    try:
        code = cli.main(["sweep", str(DEMO), "--vary", "value=1:3:3", "--out", str(out)])
        _, err = capsys.readouterr()
        listing = list(out.iterdir())
    finally:
        undo()
    assert code == 2 and ran == [] and listing == []
    assert f"cannot write to the output folder {str(out)!r}" in err and "internal" not in err


# -- interrupted, resumed ------------------------------------------------------------------------------
def test_an_interrupted_sweep_keeps_its_rows_and_resume_finishes_it(tmp_path, monkeypatch):
    varies = ["value=0:3:4", "factor=1:2:2"]
    sw.sweep(TEXT, varies, out_dir=tmp_path / "ref", extra_nodes=EXTRA)
    reference = read_csv(tmp_path / "ref" / "sweep.csv")

    def stop_at_3(done, total):
        if done == 3:
            raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(sw.SweepInterrupted) as info:
        sw.sweep(TEXT, varies, out_dir=out, extra_nodes=EXTRA, progress=stop_at_3)
    assert (info.value.kept, info.value.total, info.value.signal) == (3, 8, signal.SIGINT)
    partial = out / "sweep.csv.partial"
    assert info.value.path == partial and data_lines(partial) == 3 and not (out / "sweep.csv").exists()
    with open(partial, "a", encoding="utf-8") as f:
        f.write('3,1,2,,error,0.1,"c (demo.check): x\n')  # a row cut short in a quoted cell is dropped
    ran = []
    real = sw.run_variant
    monkeypatch.setattr(sw, "run_variant", lambda *a, **kw: ran.append(a[1]) or real(*a, **kw))
    notes = []
    rows = sw.sweep(TEXT, varies, out_dir=out, extra_nodes=EXTRA, resume=True, note=notes.append)
    assert len(ran) == 5 and notes == ["resumed: 3 of 8 variants were done"]
    assert [r["variant"] for r in rows] == list(range(8)) and [r["result"] for r in rows] == \
        [float(v * f) for v in range(4) for f in (1, 2)]
    assert without_time(read_csv(out / "sweep.csv")) == without_time(reference)
    assert sorted(p.name for p in out.iterdir()) == [".sweep.csv.key", "sweep.csv"]  # the partial file is gone


def test_resume_refuses_the_rows_of_another_sweep(tmp_path):
    out = tmp_path / "out"

    def stop_at_2(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(sw.SweepInterrupted):
        sw.sweep(TEXT, ["value=0:3:4"], out_dir=out, extra_nodes=EXTRA, progress=stop_at_2)
    for other in (dict(varies=["value=0:3:5"]), dict(varies=["value=0:3:4"], metrics=["s.value"]),
                  dict(varies=["value=0:3:4"], text=TEXT.replace('"factor": 3.0', '"factor": 4.0'))):
        with pytest.raises(sw.SweepError, match="holds another sweep"):
            sw.sweep(other.pop("text", TEXT), other.pop("varies"), out_dir=out, extra_nodes=EXTRA, resume=True,
                     **other)
    assert data_lines(out / "sweep.csv.partial") == 2  # still there, untouched
    (out / "sweep.csv.partial").write_text("variant,value\n0,1\n")
    with pytest.raises(sw.SweepError, match="not the file of an unfinished sweep"):
        sw.sweep(TEXT, ["value=0:3:4"], out_dir=out, extra_nodes=EXTRA, resume=True)
    notes = []  # without --resume a new sweep starts afresh, and says what it dropped
    sw.sweep(TEXT, ["value=0:3:4"], out_dir=out, extra_nodes=EXTRA, note=notes.append)
    assert notes and notes[0].startswith("started afresh") and len(read_csv(out / "sweep.csv")) == 4


def _wait_for_rows(path: Path, rows: int, proc, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.is_file() and data_lines(path) >= rows:
            return
        time.sleep(0.02)
    raise AssertionError(f"no {rows} rows in {path} (exit {proc.poll()})")


@pytest.mark.timeout(120)
def test_sigterm_keeps_the_finished_rows_and_resume_gives_the_same_table(tmp_path):
    graph = tmp_path / "work.json"
    graph.write_text(work_graph(iterations=25), encoding="utf-8")  # ~50 ms a variant
    args = ["sweep", graph, "--vary", "x=0:2:12", "--out", tmp_path / "out"]
    sw.sweep(graph.read_text(), ["x=0:2:12"], out_dir=tmp_path / "ref", extra_nodes=EXTRAS)
    reference = read_csv(tmp_path / "ref" / "sweep.csv")
    partial = tmp_path / "out" / "sweep.csv.partial"
    proc = subprocess.Popen([sys.executable, "-m", "graph_engine", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=limited())
    try:
        _wait_for_rows(partial, 2, proc)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    kept = data_lines(partial)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert f"interrupted: {kept} of 12 variants are done and kept in {partial}" in err and "Traceback" not in err
    assert 2 <= kept < 12 and not (tmp_path / "out" / "sweep.csv").exists()
    done = hyparflow(*args, "--resume")
    assert done.returncode == 0, done.stderr
    assert f"resumed: {kept} of 12 variants were done" in done.stdout
    assert without_time(read_csv(tmp_path / "out" / "sweep.csv")) == without_time(reference)


@pytest.mark.timeout(120)
def test_a_full_disk_keeps_the_rows_written_and_resume_finishes(tmp_path):
    args = ["sweep", DEMO, "--vary", "value=0:3:4", "--vary", "factor=1:2:2", "--out", tmp_path / "out"]
    partial = tmp_path / "out" / "sweep.csv.partial"
    # the file-size limit stands for a full disk: the mark line, the header and about three rows fit
    proc = hyparflow(*args, limit=limited(file_size=300))
    assert proc.returncode == 1, proc.stderr
    kept = data_lines(partial)
    assert f"cannot write {partial}: File too large; the {kept} rows written before are kept in {partial}" \
        in proc.stderr and "--resume" in proc.stderr and "internal" not in proc.stderr
    assert 1 <= kept < 8 and not (tmp_path / "out" / "sweep.csv").exists()
    done = hyparflow(*args, "--resume")
    assert done.returncode == 0 and f"resumed: {kept} of 8 variants were done" in done.stdout, done.stderr
    sw.sweep(TEXT, ["value=0:3:4", "factor=1:2:2"], out_dir=tmp_path / "ref", extra_nodes=EXTRA)
    assert without_time(read_csv(tmp_path / "out" / "sweep.csv")) == \
        without_time(read_csv(tmp_path / "ref" / "sweep.csv"))


# -- dead workers -------------------------------------------------------------------------------------
def _sweep_workers():
    return [p for p in multiprocessing.active_children() if p.name == "hyparflow-sweep-worker"]


@pytest.mark.timeout(120)
def test_a_killed_pool_worker_loses_no_variant():
    text = work_graph(iterations=10)
    varies = ["x=0:2:16"]
    local = sw.sweep(text, varies, extra_nodes=EXTRAS)
    killed = []

    def kill_one(done, total):
        if done == 3 and not killed:
            victim = _sweep_workers()[0]
            killed.append(victim.pid)
            os.kill(victim.pid, signal.SIGKILL)

    notes = []
    rows = sw.sweep(text, varies, scheduler="processes", workers=2, workers_only=True, extra_nodes=EXTRAS,
                    progress=kill_one, note=notes.append)
    assert killed and [r["state"] for r in rows] == ["ok"] * 16
    assert [{k: v for k, v in r.items() if k != "time"} for r in rows] == \
        [{k: v for k, v in r.items() if k != "time"} for r in local]
    assert notes == ["2 worker processes: 1 died (killed by SIGKILL) and was replaced; "
                     "its unfinished variants ran again"]
    assert _sweep_workers() == []


@pytest.mark.timeout(120)
def test_a_variant_that_kills_its_worker_runs_again_once_then_is_a_failed_row():
    kills = [False, False, True, False, False, False]
    rows = sw.sweep(work_graph(), {"x": [0.0, 0.5, 1.0, 1.5, 2.0, 0.1], "e.kill": kills}, zip=True,
                    scheduler="processes", workers=2, workers_only=True, extra_nodes=EXTRAS)
    assert [r["state"] for r in rows] == ["ok", "ok", "error", "ok", "ok", "ok"]
    assert rows[2]["error"] == "the worker process running this variant died twice (killed by SIGKILL)"
    assert rows[2]["y"] is None and rows[5]["y"] == pytest.approx(0.1, abs=1e-3)
    assert _sweep_workers() == []


# -- too small for workers -------------------------------------------------------------------------------
def test_a_sweep_too_small_for_workers_runs_here_and_says_so(monkeypatch):
    def no_workers(self):
        raise AssertionError("workers were started for a sweep too small for them")

    monkeypatch.setattr(sweep_schedulers.ProcessPool, "start", no_workers)
    notes = []
    rows = sw.sweep(TEXT, ["value=0:3:8"], scheduler="processes", workers=2, extra_nodes=EXTRA, note=notes.append)
    assert [r["result"] for r in rows] == [sw.sweep(TEXT, {"value": [r["value"]]}, extra_nodes=EXTRA)[0]["result"]
                                          for r in rows]
    assert len(notes) == 1 and notes[0].startswith("ran in-process: 8 variants of about ")
    assert "cost less than starting 2 worker processes would save (--workers-only runs them there)" in notes[0]
    notes.clear()
    sw.sweep(TEXT, ["value=0:3:8"], scheduler="processes", workers=1, extra_nodes=EXTRA, note=notes.append)
    assert notes[0].endswith("one worker process is not faster than this one")


@pytest.mark.timeout(120)
def test_variants_run_here_while_the_workers_start(monkeypatch):
    monkeypatch.setattr(sweep_schedulers.ProcessPool, "start_seconds", 1e-6)  # workers always pay
    text = work_graph(iterations=10)
    local = sw.sweep(text, ["x=0:2:24"], extra_nodes=EXTRAS)
    notes = []
    rows = sw.sweep(text, ["x=0:2:24"], scheduler="processes", workers=2, extra_nodes=EXTRAS, note=notes.append)
    assert [r["y"] for r in rows] == [r["y"] for r in local]
    here = int(notes[0].split(": ")[1].split(" of ")[0])
    assert notes[0].startswith("2 worker processes: ") and "while the workers started" in notes[0]
    assert 1 <= here < 24  # some here, the rest on the workers


# -- one run per output folder, and nothing raw from a file on the terminal ------------------------
def test_a_sweep_locks_its_output_folder_and_removes_dead_runs_temp_files(tmp_path, capsys):
    from graph_engine.atomic import lock_folder

    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = out / f".sweep.csv.{dead}-0123abcd.tmp.csv"
    live = out / f".sweep.csv.{os.getpid()}-89abcdef.tmp.csv"  # this live process's
    for p in (stale, live):
        p.write_text("half")
    with lock_folder(out):  # another run holds the folder
        code = cli.main(["sweep", str(DEMO), "--vary", "value=1:2:2", "--out", str(out)])
        _, err = capsys.readouterr()
        assert code == 2 and not (out / "sweep.csv").exists()
        assert f"the output folder {str(out)!r} is in use by another hyparflow run (pid {os.getpid()})" in err
    assert stale.exists()  # untouched while the folder was held
    code = cli.main(["sweep", str(DEMO), "--vary", "value=1:2:2", "--out", str(out)])
    capsys.readouterr()
    assert code == 0 and (out / "sweep.csv").exists()
    assert not stale.exists() and live.exists()
    # the table is written through the engine's atomic writer: its temp files carry the writer's pid
    from graph_engine.sweep_table import atomic_write_text

    atomic_write_text(out / "t.csv", "a,b\n")
    assert (out / "t.csv").read_text() == "a,b\n" and not list(out.glob(".t.csv*"))
    with pytest.raises(OSError, match="^\\[Errno 2\\] No such file or directory$"):
        atomic_write_text(out / "missing" / "t.csv", "x")


def test_a_sweep_prints_nothing_from_a_file_raw(tmp_path, capsys):
    """A failing variant's message and the notes, with a newline and ESC from a file name, stay one line."""
    evil = "evil\n\x1b[2Jname.json"
    inner = {"format": "hyparflow-graph", "version": 2,
             "nodes": [{"id": "c", "type": "demo.check", "type_version": 1, "params": {"limit": 1.5}},
                       {"id": "a", "type": "demo.number", "type_version": 1, "params": {}}],
             "links": [{"from": "a.value", "to": "c.x"}],
             "inputs": {"value": "a.value"}, "outputs": {"out": "c.value"}}
    (tmp_path / evil).write_text(json.dumps(inner))
    outer = {"format": "hyparflow-graph", "version": 2,
             "nodes": [{"id": "s", "type": "graph.subgraph", "type_version": 1, "params": {"path": evil}}],
             "inputs": {"value": "s.value"}, "outputs": {"out": "s.out"}}
    (tmp_path / "outer.json").write_text(json.dumps(outer))
    code = cli.main(["sweep", str(tmp_path / "outer.json"), "--vary", "value=1:2:2", "--out", str(tmp_path / "o")])
    out, _ = capsys.readouterr()
    assert code == 1 and "\x1b" not in out
    (line,) = [ln for ln in out.splitlines() if ln.startswith("variant 0001")]
    assert line.startswith("variant 0001: error: s (graph.subgraph): evil\\n\\x1b[2Jname.json: inner node 'c'")


def test_resume_of_a_finished_sweep_runs_nothing(tmp_path, monkeypatch):
    out = tmp_path / "out"
    args = ["sweep", DEMO, "--vary", "value=0:3:4", "--out", out]
    assert hyparflow(*args).returncode == 0
    table = (out / "sweep.csv").read_bytes()
    for scheduler in ("inprocess", "processes"):
        proc = hyparflow(*args, "--resume", "--scheduler", scheduler)
        assert proc.returncode == 0, proc.stderr
        assert "is complete: all 4 variants were done, none ran again" in proc.stdout
        assert "nothing to resume" not in proc.stdout
        assert (out / "sweep.csv").read_bytes() == table  # not written again (its time column would differ)
    ran = []
    real = sw.run_variant
    same = dict(out_dir=out, base_dir=DEMO.resolve().parent, resume=True)
    fresh = sw.sweep(TEXT, ["value=0:3:4"], out_dir=tmp_path / "fresh", base_dir=DEMO.resolve().parent)
    monkeypatch.setattr(sw, "run_variant", lambda *a, **kw: ran.append(a[1]) or real(*a, **kw))
    rows = sw.sweep(TEXT, ["value=0:3:4"], **same)
    assert ran == [] and without_time(rows) == without_time(fresh)
    notes = []  # another sweep into that folder (another range) runs every variant
    sw.sweep(TEXT, ["value=0:3:5"], **same, note=notes.append)
    assert len(ran) == 5 and notes[0].startswith("nothing to resume")
    sw.sweep(TEXT, ["value=0:3:5"], **same)
    assert len(ran) == 5  # complete now
    (out / "sweep.csv").write_text((out / "sweep.csv").read_text().replace("\n4,", "\n9,"))  # edited: a row gone
    sw.sweep(TEXT, ["value=0:3:5"], **same)
    assert len(ran) == 10
