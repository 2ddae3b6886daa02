"""Run a piece of Python in a child process bounded in time and address space.

A regression of a resource guard then fails its test (MemoryError, a timeout)
instead of taking the machine down.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

FIXTURES = Path(__file__).parent / "fixtures"
GIB = 1024**3

_PRELUDE = """
import json, resource, sys, time
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
"""


def run_bounded(code: str, *, seconds: float = 60, address_space: int = 2 * GIB, cwd=None, env=None) -> dict:
    """Run ``code`` (which may print one JSON object last) in a child limited to ``address_space``
    bytes; returns ``{"code", "stdout", "stderr", "result"}`` (result: that JSON object, or None)."""
    full = _PRELUDE.format(limit=int(address_space)) + textwrap.dedent(code)
    environ = dict(os.environ)
    environ.update({"HYPARFLOW_EXTRA_NODES": "demo_nodes:register",
                    "PYTHONPATH": os.pathsep.join([str(FIXTURES), environ.get("PYTHONPATH", "")])})
    environ.update(env or {})
    proc = subprocess.run([sys.executable, "-c", full], capture_output=True, text=True, timeout=seconds,
                          cwd=cwd, env=environ)
    result = None
    lines = proc.stdout.strip().splitlines()
    if lines:
        try:
            result = json.loads(lines[-1])
        except ValueError:
            pass
    return {"code": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr, "result": result}


CLI = """
from graph_engine import cli
t0, c0 = time.perf_counter(), time.process_time()
code = cli.main({argv!r})
print(json.dumps({{"exit": code, "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0}}))
"""


def run_cli_bounded(argv, **kw) -> dict:
    """``hyparflow ARGV`` in a bounded child; ``result`` holds its exit code and the seconds it took
    (``seconds`` by the wall clock, ``cpu_seconds`` of the child's CPU: the measure of its work on a busy machine)."""
    return run_bounded(CLI.format(argv=[str(a) for a in argv]), **kw)
