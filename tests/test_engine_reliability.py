"""Reliability of the engine's files and terminals: bounded loader memory, escaped control
characters in every command, one run per output folder, stale temporary files removed,
durable atomic writes that keep a replaced file's mode, and messages that name what is wrong."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bounded import FIXTURES, GIB, run_bounded, run_cli_bounded

from graph_engine import atomic
from graph_engine import fileformat as ff

DEMO = FIXTURES / "demo_graph.json"


def demo_with(tmp_path: Path, mutate) -> Path:
    d = json.loads(DEMO.read_text(encoding="utf-8"))
    mutate(d)
    p = tmp_path / "g.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    return p


# -- row 9: the loader's memory is bounded by the file, not 70 times it ---------------------
def test_a_file_of_ten_million_empty_lists_is_refused_before_parsing(tmp_path):
    big = tmp_path / "lists.json"
    big.write_text('{"format": "hyparflow-graph", "version": 2, "nodes": [], "x": [' + "[]," * 10_000_000 + "[]]}")
    assert big.stat().st_size > 30_000_000
    r = run_cli_bounded(["inspect", big], address_space=1 * GIB)
    assert r["result"] is not None, r["stderr"][-1000:]
    assert r["result"]["exit"] == 2 and r["result"]["cpu_seconds"] < 10
    assert "expected at most 2,000,000 JSON values" in r["stderr"] and "at least 10,000,00" in r["stderr"]


def test_many_values_inside_strings_are_not_counted(tmp_path):
    d = json.loads(DEMO.read_text(encoding="utf-8"))
    d["meta"]["description"] = "[]," * 1_000_000  # 3 MB of text, one value
    g = ff.loads(json.dumps(d), registry=_reg())
    assert g.meta["description"].startswith("[],[]")


def _reg():
    sys.path.insert(0, str(FIXTURES))
    import demo_nodes

    from graph_engine import Registry

    r = Registry()
    demo_nodes.register(r)
    return r


# -- row 3: control characters from files never reach the terminal raw ------------------------
EVIL = "Roof \x1b[2J\x1b]52;c;cm0gLXJmIH4=\x07 \u202eevil\x9b31m\nerror: fake"


@pytest.mark.parametrize("argv", [["inspect"], ["inspect", "--json"], ["run", "--out", "{out}"],
                                  ["run", "--json", "--out", "{out}"]])
def test_escape_sequences_from_a_file_never_reach_stdout(tmp_path, argv):
    def evil(d):
        d["meta"]["title"] = EVIL
        d["meta"]["description"] = EVIL
        d["nodes"][3]["params"]["path"] = "v\x1b[2J\u202e.json"
        d["nodes"][0]["type"] = "demo.number"

    path = demo_with(tmp_path, evil)
    argv = [a.replace("{out}", str(tmp_path / "out")) for a in argv]
    r = run_cli_bounded([argv[0], path, *argv[1:]], seconds=60)
    text = r["stdout"] + r["stderr"]
    for bad in ("\x1b", "\x07", "\x9b", "\u202e"):
        assert bad not in text, (argv, bad)
    assert "error: fake" not in text.replace("\\nerror: fake", "")  # the fake line stays on its line
    if "--json" in argv:
        doc = json.loads("\n".join(r["stdout"].strip().splitlines()[:-1]))  # the last line is the harness's
        if "inspect" in argv:
            assert doc["meta"]["title"] == EVIL  # the same text, every character escaped as JSON
        else:
            assert doc["files"][0].endswith("v\x1b[2J\u202e.json")
    elif "inspect" in argv:
        assert "Roof \\x1b[2J\\x1b]52;c;cm0gLXJmIH4=\\x07 \\u202eevil\\x9b31m\\nerror: fake" in r["stdout"]
    else:
        assert "wrote" in r["stdout"] and "v\\x1b[2J\\u202e.json" in r["stdout"]


# -- row 10: one run per output folder; stale temp files of dead runs removed -----------------
HOLD = """
from graph_engine.atomic import lock_folder
with lock_folder({folder!r}):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_second_run_on_a_locked_folder_exits_2_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import time\n" + HOLD.format(folder=str(out))],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = run_cli_bounded(["run", DEMO, "--out", out])
        assert r["result"]["exit"] == 2
        assert f"is in use by another hyparflow run (pid {holder.pid})" in r["stderr"]
        assert not (out / "value.json").exists()
    finally:
        holder.kill()
        holder.wait()
    # the lock dies with its holder (kill -9 included): the next run goes ahead
    r = run_cli_bounded(["run", DEMO, "--out", out])
    assert r["result"]["exit"] == 0, r["stderr"]
    assert json.loads((out / "value.json").read_text()) == 6.0


def test_stale_temp_files_of_dead_runs_are_removed_at_the_start_of_a_run(tmp_path):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = [out / f".value.{dead}-0123abcd.tmp.json", out / "sub" / f".mesh.{dead}-89abcdef.tmp.obj"]
    live = out / f".value.{os.getpid()}-0123abcd.tmp.json"  # a live writer's (this test process)
    legacy_old, legacy_new = out / ".picture.1a2b3c4d.tmp.png", out / ".picture.5e6f7a8b.tmp.png"
    for p in [*stale, live, legacy_old, legacy_new]:
        p.write_text("half")
    os.utime(legacy_old, (time.time() - 7200, time.time() - 7200))
    keep = out / ".notes.txt"
    keep.write_text("mine")
    r = run_cli_bounded(["run", DEMO, "--out", out])
    assert r["result"]["exit"] == 0, r["stderr"]
    assert not any(p.exists() for p in stale) and not legacy_old.exists()
    assert live.exists() and legacy_new.exists() and keep.exists()


# -- row 11: messages --------------------------------------------------------------------------
def test_out_empty_is_an_error(tmp_path):
    r = run_cli_bounded(["run", DEMO, "--out", ""], cwd=tmp_path)
    assert r["result"]["exit"] == 2 and "--out '': an output folder is needed" in r["stderr"]
    assert list(tmp_path.iterdir()) == []


def test_a_nul_in_a_path_param_says_so(tmp_path):
    path = demo_with(tmp_path, lambda d: d["nodes"][3]["params"].update(path="a\x00.npz"))
    r = run_cli_bounded(["run", path, "--out", tmp_path / "o"])
    assert r["result"]["exit"] == 2
    assert "expected text without NUL characters, found text" in r["stderr"]


# -- row 12 and the mode of a replaced file: atomic, durable writes ----------------------------
def test_atomic_write_keeps_the_mode_and_fsyncs_file_and_folder(tmp_path, monkeypatch):
    target = tmp_path / "export.json"
    target.write_text("old")
    os.chmod(target, 0o444)
    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(stat.S_IFMT(os.fstat(fd).st_mode))
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    atomic.atomic_write(target, lambda p: p.write_text("new"))
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o444
    assert synced == [stat.S_IFREG, stat.S_IFDIR]  # the file, then its folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export.json"]


def test_atomic_write_failures_name_what_and_leave_the_old_file(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")

    def boom(p):
        p.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(atomic.AtomicWriteError, match="param 'path': could not write .*No space left") as info:
        atomic.atomic_write(target, boom)
    assert isinstance(info.value, OSError)
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_save_goes_through_the_durable_write(tmp_path, monkeypatch):
    calls = []
    real = atomic.atomic_write

    def spy(target, write, *, what="param 'path'"):
        calls.append((Path(target).name, what))
        return real(target, write, what=what)

    monkeypatch.setattr(ff, "atomic_write", spy)
    g = ff.load(DEMO, registry=_reg())
    (tmp_path / "g.json").write_text("x")
    os.chmod(tmp_path / "g.json", 0o600)
    ff.save(g, tmp_path / "g.json")
    assert calls == [("g.json", "save")] and stat.S_IMODE((tmp_path / "g.json").stat().st_mode) == 0o600


def test_a_temp_file_names_its_writer(tmp_path):
    seen = []
    atomic.atomic_write(tmp_path / "x.obj", lambda p: seen.append(p.name) or p.write_text(""))
    assert seen[0].startswith(f".x.{os.getpid()}-") and seen[0].endswith(".tmp.obj")


def test_bounded_helper_really_limits_memory():
    # negative control for the harness itself: allocating past the limit fails in the child
    r = run_bounded("x = bytearray(3 * 1024**3)\nprint('allocated')", address_space=1 * GIB)
    assert r["code"] != 0 and "MemoryError" in r["stderr"] and "allocated" not in r["stdout"]
