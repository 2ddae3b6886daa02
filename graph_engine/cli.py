"""The ``hyparflow`` command line: run, inspect and sweep graph files, list node types, and the
commands installed packages add (the studio).

A thin shell over the engine (``fileformat``, ``Evaluator``, ``sweep``). It
never shows a traceback: every failure is one clear line on stderr (an invalid
graph file lists each problem) and an exit code —

====  ==========================================================
0     every node ok (or warning); every sweep variant ok
1     a node failed (``run``), a variant failed (``sweep``)
2     the graph file is invalid, or the command line is wrong
====  ==========================================================

Extra node packs: ``HYPARFLOW_EXTRA_NODES=module:function[,...]`` (see FORMAT.md).
More commands come from the entry point group ``hyparflow.commands``: each
names a function ``main(argv) -> int`` that parses its own arguments (the
``studio`` command is the desktop app's).

Examples
--------
>>> main(["--version"])  # doctest: +ELLIPSIS
hyparflow ...
0
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["main", "build_parser", "CliError", "EXIT_OK", "EXIT_FAILED", "EXIT_INVALID", "COMMANDS"]



def _log():
    import logging  # imported when something is logged, not for --help

    return logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2
COMMANDS = "hyparflow.commands"
"""Entry point group of the commands installed packages add (``name = "module:main [extra]"``)."""


class CliError(Exception):
    """A failure to report as one line (``code``: the exit code)."""

    def __init__(self, message: str, code: int = EXIT_INVALID):
        super().__init__(message)
        self.code = code


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of usage + error
        raise CliError(f"{message} (see {self.prog} --help)", EXIT_INVALID)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("hyparflow")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


def _count(text: str) -> int:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not math.isfinite(v) or not v.is_integer() or v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(v)


class _Command:
    """An installed command, read from a distribution's ``entry_points.txt``; loaded when run."""

    def __init__(self, name: str, value: str, dist: str):
        self.name, self.dist = name, dist
        target, _, extras = value.partition("[")
        self.value = target.strip()
        self.extras = [e.strip() for e in extras.rstrip("] ").split(",") if e.strip()]

    def load(self):
        import importlib

        module, _, attr = self.value.partition(":")
        obj = importlib.import_module(module.strip())
        for part in filter(None, attr.strip().split(".")):
            obj = getattr(obj, part)
        return obj


def _commands() -> dict:
    """The installed commands by name (entry points of :data:`COMMANDS`), not loaded yet.

    The entry point tables are read directly (``*.dist-info/entry_points.txt`` on
    ``sys.path``) rather than through ``importlib.metadata``, whose import costs more
    than the rest of ``hyparflow --help``.
    """
    found: dict = {}
    for folder in sys.path:
        try:
            names = os.listdir(folder or ".")
        except OSError:
            continue
        for info in names:
            if not info.endswith((".dist-info", ".egg-info")):
                continue
            try:
                with open(os.path.join(folder or ".", info, "entry_points.txt"), encoding="utf-8") as f:
                    text = f.read()
            except OSError:
                continue
            if COMMANDS not in text:
                continue
            section = None
            dist = info.rsplit(".", 1)[0].split("-")[0]
            for line in text.splitlines():
                line = line.strip()
                if line.startswith("[") and line.endswith("]"):
                    section = line[1:-1].strip()
                elif section == COMMANDS and "=" in line and not line.startswith(("#", ";")):
                    name, _, value = line.partition("=")
                    found.setdefault(name.strip(), _Command(name.strip(), value.strip(), dist))
    return dict(sorted(found.items()))


_OWN_COMMANDS = {"studio": "open the desktop app: node editor, 3D view and plots"}
"""What this package's own installed commands do, for ``hyparflow --help`` (which does not import them)."""


class _VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(f"hyparflow {_version()}\n")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hyparflow`` (run, nodes, inspect, sweep and the installed commands)."""
    p = _Parser(prog="hyparflow", description="Parametric node graphs for smooth surfaces from hypar patches.")
    p.add_argument("--version", action=_VersionAction, help="show the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def limits(sp):
        from .limits import DEFAULT_MAX_NODES, DEFAULT_MAX_POINTS

        sp.add_argument("--allow-outside-out", action="store_true",
                        help="let export paths in the graph leave the output folder (absolute or ../ paths)")
        sp.add_argument("--max-points", type=_count, default=DEFAULT_MAX_POINTS, metavar="N",
                        help=f"refuse node outputs with more points than N (default {DEFAULT_MAX_POINTS:.0e})")
        if sp.prog.endswith(" run"):
            sp.add_argument("--max-nodes", type=_count, default=DEFAULT_MAX_NODES, metavar="N",
                            help="refuse to run more than N nodes, counting those inside every subgraph "
                                 f"(default {DEFAULT_MAX_NODES:,})")
            sp.add_argument("--allow-outside", action="store_true",
                            help="let nodes read files outside the graph file's folder (absolute or ../ paths)")

    r = sub.add_parser("run", help="evaluate a graph and write its exports")
    r.add_argument("graph", metavar="GRAPH", help="graph file (.json)")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="set a graph input or node.param (VALUE as JSON, else text; a text param takes "
                        "the text as typed); repeatable")
    r.add_argument("--out", default="out", metavar="DIR", help="output folder for exports (default ./out)")
    r.add_argument("--json", action="store_true", help="print a JSON report instead of one line per node")
    limits(r)
    r.set_defaults(func=cmd_run)

    n = sub.add_parser("nodes", help="list the node types with their ports and params")
    n.add_argument("--json", action="store_true", help="print the catalogue as JSON")
    n.set_defaults(func=cmd_nodes)

    i = sub.add_parser("inspect", help="show a graph's inputs, outputs, nodes, links and exports")
    i.add_argument("graph", metavar="GRAPH")
    i.add_argument("--json", action="store_true", help="print as JSON")
    i.set_defaults(func=cmd_inspect)

    s = sub.add_parser("sweep", help="evaluate a graph over ranges of its inputs; write sweep.csv")
    s.add_argument("graph", metavar="GRAPH")
    s.add_argument("--vary", action="append", default=[], required=True, metavar="NAME=START:STOP:COUNT",
                   help="an input or node.param over COUNT values from START to STOP inclusive; repeatable")
    s.add_argument("--zip", action="store_true", help="pair the --vary ranges instead of the full grid")
    s.add_argument("--metric", action="append", default=[], metavar="NAME",
                   help="a scalar graph output or node.output to record (default: the scalar graph outputs)")
    s.add_argument("--scheduler", default="inprocess", metavar="WHERE",
                   help="inprocess (default), processes, dask (local cluster) or tcp://HOST:PORT")
    s.add_argument("--workers", type=_sweep_workers, default=None, metavar="N",
                   help="worker processes (default: CPUs; never more than variants)")
    s.add_argument("--workers-only", action="store_true",
                   help="run every variant on the workers, even a sweep too small to pay for starting them")
    s.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out)")
    s.add_argument("--resume", action="store_true",
                   help="finish an interrupted sweep in DIR: keep its rows, run only the missing variants")
    s.add_argument("--exports", action="store_true",
                   help="write each variant's exports to DIR/variant-NNNN/ (NNNN: the row's variant number)")
    s.add_argument("--stats", action="store_true",
                   help="print where the time went: the CPU seconds of the evaluations, start-up, sending, the table")
    limits(s)
    s.set_defaults(func=cmd_sweep)

    from .limits import DEFAULT_MAX_POINTS

    sv = sub.add_parser("serve", help="serve graphs to Grasshopper's Hops component (http://HOST:PORT/<name>)")
    sv.add_argument("graphs", nargs="+", metavar="GRAPH|FOLDER", help="graph files, or folders of them (*.json)")
    sv.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    sv.add_argument("--port", type=int, default=5000, help="port (default 5000; 0 takes a free one)")
    sv.add_argument("--out", default=None, metavar="DIR",
                    help="let export nodes write, under DIR/<name>/ (default: exports do not run)")
    sv.add_argument("--max-points", type=_count, default=DEFAULT_MAX_POINTS, metavar="N",
                    help="refuse node outputs and curves coming in with more points than N "
                         f"(default {DEFAULT_MAX_POINTS:.0e})")
    sv.set_defaults(func=cmd_serve)

    for name, ep in _commands().items():
        if name in sub.choices:
            continue  # a plugin cannot replace a built-in command
        own = _OWN_COMMANDS.get(name) if ep.dist == "hyparflow" else None
        summary = own or f"installed by {ep.dist or 'a plugin'}"
        c = sub.add_parser(name, help=f"{summary} ({name} --help: its options)", add_help=False)
        c.add_argument("args", nargs=argparse.REMAINDER, help="passed to the command as they are")
        c.set_defaults(func=lambda args, ep=ep: cmd_installed(ep, args.args))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (never raises, never prints a traceback)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and not argv[0].startswith("-") and argv[0] not in _BUILTIN:
            ep = _commands().get(argv[0])
            if ep is not None:  # an installed command parses its own options (and --help)
                return cmd_installed(ep, argv[1:])
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help, --version
            return int(e.code or 0) if not isinstance(e.code, str) else EXIT_INVALID
        return int(args.func(args) or 0)
    except CliError as e:
        _err(f"hyparflow: error: {e}")
        return e.code
    except KeyboardInterrupt:
        _err("hyparflow: interrupted")
        return 130
    except BrokenPipeError:  # e.g. `hyparflow nodes | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:  # pragma: no cover
            pass
        return EXIT_OK
    except Exception as e:
        from .fileformat import GraphFileError

        if isinstance(e, GraphFileError):
            _err(f"hyparflow: error: {e}")
            return EXIT_INVALID
        _log().debug("unexpected error", exc_info=True)
        _err(f"hyparflow: internal error: {type(e).__name__}: {e}")
        return EXIT_FAILED


# -- helpers -------------------------------------------------------------------------------
def _write(stream, text: str) -> None:
    enc = getattr(stream, "encoding", None) or "utf-8"
    stream.write(text.encode(enc, "backslashreplace").decode(enc, "replace") + "\n")


def _err(text: str) -> None:
    """One message on stderr; control characters from files escaped (``terminal.clean``)."""
    from .terminal import clean

    _write(sys.stderr, clean(text, newlines=True))
    sys.stderr.flush()


def _out(text: str = "") -> None:
    """One line (or lines the program laid out) on stdout; control characters from files escaped."""
    from .terminal import clean

    _write(sys.stdout, clean(text, newlines=True))


def _out_json(doc: Any) -> None:
    """A JSON document on stdout; the characters JSON leaves raw that a terminal acts on escaped too."""
    from .terminal import clean_json

    _write(sys.stdout, clean_json(json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False)))


def _one_line(text: Any) -> str:
    """Text from a file for one line of output: line breaks escaped too."""
    from .terminal import clean

    return clean(text)


def _registry():
    from .sweep import SweepError, configured_registry

    try:
        return configured_registry()
    except SweepError as e:
        raise CliError(str(e)) from None


def _read(path: str) -> bytes:
    from .fileformat import MAX_FILE_BYTES

    try:
        with open(path, "rb") as f:
            return f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise CliError(f"cannot read the graph file {path!r}: {e.strerror or e}") from None


def _load(path: str):
    from .fileformat import loads

    data = _read(path)
    from pathlib import Path

    return loads(data, base_dir=Path(path).resolve().parent, registry=_registry(), source=path), data


def _parse_sets(items: Sequence[str]) -> dict[str, tuple[Any, str]]:
    """``NAME=VALUE`` items -> ``{name: (value parsed as JSON, else the text; the text as given)}``."""
    out: dict[str, tuple[Any, str]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise CliError(f"--set {item!r}: expected NAME=VALUE")
        try:
            value = json.loads(text)
        except (ValueError, RecursionError):
            value = text
        out[name] = (value, text)
    return out


def _apply_sets(graph, sets: dict[str, tuple[Any, str]]) -> None:
    """Set each value; a text param takes the text as typed (``--set title=2024`` is the text "2024")."""
    from .node import ParamError
    from .sweep import SweepError, apply_overrides, json_input

    for name, (value, text) in sets.items():
        try:
            nid, param = json_input(graph, name)
            sig = graph.node(nid).signature
            spec = sig.param_map.get(param)
            if not isinstance(value, str):
                if spec is not None and (spec.kind in ("str", "path") or (
                        spec.kind == "choice" and text in spec.choices and value not in spec.choices)):
                    value = text
                elif param in sig.in_map and sig.in_map[param].type.name == "str":
                    value = text
            apply_overrides(graph, {name: value})
        except (SweepError, ParamError) as e:
            raise CliError(f"--set {name}: {e}") from None


def _jsonable(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value if not (isinstance(value, float) and not math.isfinite(value)) else str(value)
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    return repr(value)


# -- run ---------------------------------------------------------------------------------------
def _out_folder(text: str) -> Path:
    """The ``--out`` folder, refused by name when it cannot be one."""
    if not text:
        raise CliError("--out '': an output folder is needed (the default is ./out)")
    if "\x00" in text:
        raise CliError(f"--out {text!r}: the path contains a NUL character")
    from pathlib import Path

    out_dir = Path(text)
    if out_dir.exists() and not out_dir.is_dir():
        raise CliError(f"--out {text!r} is a file, not a folder")
    return out_dir


class _holding:
    """While exports write: the ``--out`` folder locked (a second run exits 2 naming the holder's pid),
    and the temporary files of dead runs in it removed first."""

    def __init__(self, folder: Path, writes: bool):
        self.folder, self.writes = folder, writes
        self._lock: Any = None

    def __enter__(self):
        if not self.writes:
            return self
        from .atomic import FolderLocked, lock_folder, remove_stale_temps

        self._lock = lock_folder(self.folder)
        try:
            self._lock.__enter__()
        except FolderLocked as e:
            self._lock = None
            who = f"pid {e.pid}" if e.pid else "another process"
            raise CliError(f"--out {str(self.folder)!r} is in use by another hyparflow run ({who}); "
                           "wait for it or choose another folder", EXIT_INVALID) from None
        except OSError as e:
            self._lock = None
            raise CliError(f"--out {str(self.folder)!r}: cannot use the folder: {e.strerror or e}") from None
        for p in remove_stale_temps(self.folder):
            _log().info("removed %s, left by a run that died", p)
        return self

    def __exit__(self, *exc):
        if self._lock is not None:
            self._lock.__exit__(*exc)
        return False


def cmd_run(args) -> int:
    from .evaluate import Evaluator
    from .names import endpoint, endpoint_node
    from .options import EvalOptions
    from .progress import ProgressBar
    from .sweep import scalar_value

    out_dir = _out_folder(args.out)
    graph, _ = _load(args.graph)
    _apply_sets(graph, _parse_sets(args.set))
    targets = list(dict.fromkeys(graph.export_nodes() + [endpoint_node(s) for s in graph.outputs.values()]))
    options = EvalOptions(out_dir=out_dir, max_points=args.max_points, max_nodes=args.max_nodes,
                          allow_outside_out=args.allow_outside_out, allow_outside_in=args.allow_outside)
    ev = Evaluator(graph, options=options)
    t0 = time.perf_counter()
    bar = ProgressBar()
    detach = bar.attach(ev.events)
    try:
        with _holding(out_dir, bool(graph.export_nodes())):
            states = ev.evaluate(targets or None, run_exports=True)
    finally:
        detach()
        bar.close()
    wall = time.perf_counter() - t0
    files = [str(p) for p in ev.written_files()]
    order = [n for n in graph.evaluation_order(targets or None) if n in states]
    states = {n: states[n] for n in order}  # the nodes this run needed
    failed = [nid for nid, st in states.items() if st.status in ("error", "blocked", "stale")]
    code = EXIT_FAILED if failed else EXIT_OK
    outputs: dict[str, Any] = {}
    non_scalar: dict[str, str] = {}
    for name, source in graph.outputs.items():
        nid, port = endpoint(source)
        st = states.get(nid)
        if st is None or st.status not in ("ok", "warning"):
            outputs[name] = None
            continue
        try:
            outputs[name] = scalar_value(ev.value(nid, port))
        except (TypeError, KeyError) as e:
            non_scalar[name] = str(e)
    if args.json:
        report = {
            "graph": args.graph,
            "ok": not failed,
            "exit_code": code,
            "time": wall,
            "out_dir": str(out_dir.resolve()),
            "nodes": {
                nid: {
                    "type": graph.node(nid).type_id,
                    "state": states[nid].status,
                    "time": states[nid].time,
                    "cached": bool(getattr(states[nid], "cached", False)),
                    "messages": list(states[nid].messages),
                }
                for nid in order
            },
            "outputs": _jsonable(outputs),
            "non_scalar_outputs": non_scalar,
            "files": files,
        }
        _out_json(report)
        return code
    width = max((len(n) for n in order), default=4)
    for nid in order:
        st = states[nid]
        type_id = graph.node(nid).type_id
        cached = "  (cached)" if getattr(st, "cached", False) else ""
        _out(f"{st.status:<8} {st.time:8.3f}s  {nid:<{width}}  {type_id}{cached}")
        for m in st.messages:
            _out(f"{'':8} {'':9}  {nid} ({type_id}): {_one_line(m)}")
    for name, value in outputs.items():
        if value is not None:
            _out(f"output   {name} = {value!r}")
    for f in files:
        _out(f"wrote    {_one_line(f)}")
    counts: dict[str, int] = {}
    for st in states.values():
        counts[st.status] = counts.get(st.status, 0) + 1
    summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    _out(f"{len(states)} nodes ({summary}) in {wall:.3f}s")
    return code


# -- nodes -----------------------------------------------------------------------------------
def _catalogue(registry) -> list[dict]:
    out = []
    for cls in registry.types():
        out.append({
            "type_id": cls.type_id,
            "version": cls.version,
            "title": cls.title,
            "category": cls.category,
            "doc": cls.doc(),
            "is_export": bool(cls.is_export),
            "inputs": [{"name": i.name, "type": i.type.name, "optional": i.optional,
                        "default": _jsonable(i.default), "doc": i.doc} for i in cls.inputs],
            "params": [_param_entry(p) for p in cls.params],
            "outputs": [{"name": o.name, "type": o.type.name, "unit": o.unit, "doc": o.doc} for o in cls.outputs],
        })
    return out


def _param_entry(p) -> dict:
    """One param of the catalogue; open bounds, and the size limits of ``points`` and ``rows``."""
    entry = {"name": p.name, "kind": p.kind, "default": _jsonable(p.default), "min": p.min,
             "max": p.max, "min_exclusive": p.min_exclusive, "max_exclusive": p.max_exclusive,
             "step": p.step, "choices": _jsonable(list(p.choices)), "unit": p.unit, "doc": p.doc}
    if p.kind == "points":
        entry["min_count"] = p.min_count
    if p.kind == "rows":
        entry.update(width=p.width, max_rows=p.max_rows)
    if p.deprecated:
        entry["deprecated"] = True
    return entry


def cmd_nodes(args) -> int:
    registry = _registry()
    cat = _catalogue(registry)
    if args.json:
        _out_json({"nodes": cat, "load_errors": list(getattr(registry, "load_errors", []))})
        return EXIT_OK
    for err in getattr(registry, "load_errors", []):
        _err(f"hyparflow: warning: {err}")
    for entry in cat:
        first = entry["doc"].splitlines()[0] if entry["doc"] else ""
        export = "  [export]" if entry["is_export"] else ""
        _out(f"{entry['type_id']}  v{entry['version']}  {entry['title']}{export}")
        if first:
            _out(f"    {first}")
        for i in entry["inputs"]:
            opt = f", optional, default {i['default']!r}" if i["optional"] else ""
            _out(f"    in     {i['name']}: {i['type']}{opt}" + (f" — {i['doc']}" if i["doc"] else ""))
        for p in entry["params"]:
            rng = ""
            if p["min"] is not None or p["max"] is not None:
                lo = "" if p["min"] is None else p["min"]
                hi = "" if p["max"] is None else p["max"]
                rng = f" {'(' if p['min_exclusive'] else '['}{lo}, {hi}{')' if p['max_exclusive'] else ']'}"
            choices = f" {p['choices']}" if p["choices"] else ""
            unit = f" {p['unit']}" if p["unit"] else ""
            old = " (deprecated)" if p.get("deprecated") else ""
            _out(f"    param  {p['name']}: {p['kind']} = {p['default']!r}{rng}{choices}{unit}{old}"
                 + (f" — {p['doc']}" if p["doc"] else ""))
        for o in entry["outputs"]:
            unit = f" [{o['unit']}]" if o["unit"] else ""
            _out(f"    out    {o['name']}: {o['type']}{unit}" + (f" — {o['doc']}" if o["doc"] else ""))
    _out(f"{len(cat)} node types")
    return EXIT_OK


# -- inspect ---------------------------------------------------------------------------------
def _describe(graph, path: str) -> dict:
    from .names import endpoint

    def param_value(target):
        nid, p = endpoint(target)
        return graph.node(nid).params.get(p)

    def param_kind(target):
        nid, p = endpoint(target)
        sig = graph.node(nid).signature
        spec = sig.param_map.get(p)
        if spec is None and p in sig.in_map:  # an input port: no value in the file
            return f"input port, {sig.in_map[p].type.name}"
        return spec.kind if spec is not None else "unknown"  # a placeholder's params are not known

    return {
        "graph": path,
        "meta": dict(graph.meta),
        "inputs": {name: {"target": t, "value": _jsonable(param_value(t)),
                          "kind": param_kind(t)} for name, t in graph.inputs.items()},
        "outputs": {name: {"source": s, "type": graph.output_ports(endpoint(s)[0])[endpoint(s)[1]].name}
                    for name, s in graph.outputs.items()},
        "nodes": [{"id": nid, "type": graph.node(nid).type_id, "params": _jsonable(graph.node(nid).params),
                   "bypass": graph.node(nid).bypass, "error": graph.signature(nid).error,
                   "installed": graph.node(nid).placeholder_for is None}
                  for nid in graph.node_ids()],
        "links": [{"from": lk.src, "to": lk.dst} for lk in graph.links()],
        "exports": [{"id": nid, "type": graph.node(nid).type_id,
                     "path": graph.node(nid).params.get("path")} for nid in graph.export_nodes()],
    }


def cmd_inspect(args) -> int:
    graph, _ = _load(args.graph)
    info = _describe(graph, args.graph)
    if args.json:
        _out_json(info)
        return EXIT_OK
    title = info["meta"].get("title") or "(untitled)"
    _out(f"{_one_line(args.graph)}: {_one_line(title)}")
    if info["meta"].get("description"):
        _out(textwrap.fill(_one_line(info["meta"]["description"]), width=100, initial_indent="  ",
                           subsequent_indent="  "))
    _out(f"inputs ({len(info['inputs'])}):")
    for name, d in info["inputs"].items():
        _out(f"  {name} = {d['value']!r}  ({d['target']}, {d['kind']})")
    _out(f"outputs ({len(info['outputs'])}):")
    for name, d in info["outputs"].items():
        _out(f"  {name} <- {d['source']}  ({d['type']})")
    _out(f"nodes ({len(info['nodes'])}):")
    for d in info["nodes"]:
        params = ", ".join(f"{k}={v!r}" for k, v in d["params"].items())
        flags = ("  [bypass]" if d["bypass"] else "") + ("" if d["installed"] else "  [not installed]")
        _out(f"  {d['id']}  {d['type']}{flags}" + (f"  {params}" if params else ""))
        if d["error"]:
            _out(f"    error: {_one_line(d['error'])}")
    _out(f"links ({len(info['links'])}):")
    for d in info["links"]:
        _out(f"  {d['from']} -> {d['to']}")
    _out(f"exports ({len(info['exports'])}):")
    for d in info["exports"]:
        _out(f"  {d['id']}  {d['type']}" + (f"  -> {_one_line(d['path'])}" if d["path"] else ""))
    return EXIT_OK


# -- sweep ---------------------------------------------------------------------------------------
def _sweep_workers(text: str) -> int:
    from .sweep import workers_arg

    return workers_arg(text)


def cmd_sweep(args) -> int:
    from pathlib import Path

    from .progress import ProgressBar
    from .sweep import SweepError, SweepInterrupted, SweepOptions, SweepWriteError, sweep

    graph, data = _load(args.graph)  # invalid files stop here with exit 2
    out_dir = Path(args.out)
    notes: list[str] = []
    bar = ProgressBar()
    t0 = time.perf_counter()
    options = SweepOptions(
        zip=args.zip, metrics=args.metric, scheduler=args.scheduler, workers=args.workers, out_dir=out_dir,
        exports=args.exports, base_dir=Path(args.graph).resolve().parent, max_points=args.max_points,
        allow_outside_out=args.allow_outside_out, resume=args.resume, workers_only=args.workers_only,
        progress=lambda done, total: bar.update(done, total, "variants"), note=notes.append,
        stats=(lambda st: notes.append("stats: " + st.line())) if args.stats else None,
    )
    try:
        rows = sweep(data, args.vary, options)
    except SweepError as e:
        raise CliError(str(e)) from None
    except SweepInterrupted as e:
        bar.close()
        _err(f"hyparflow: interrupted: {e.kept} of {e.total} variants are done"
             + (f" and kept in {e.path}; run the same command with --resume to finish" if e.path else ""))
        return 128 + int(e.signal)
    except SweepWriteError as e:
        raise CliError(f"{e}; the {e.kept} rows written before are kept in {e.path}: free some space, then run "
                       "the same command with --resume", EXIT_FAILED) from None
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    for text in notes:
        _out(_one_line(text))
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["state"]] = counts.get(row["state"], 0) + 1
    failed = [row for row in rows if row["state"] == "error"]
    for row in failed[:10]:
        _out(f"variant {row['variant']:04d}: error: {_one_line(row['error'])}")
    if len(failed) > 10:
        _out(f"... and {len(failed) - 10} more failed variants (see sweep.csv)")
    summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    _out(f"{len(rows)} variants ({summary}) in {wall:.2f}s -> {out_dir / 'sweep.csv'}")
    return EXIT_FAILED if failed else EXIT_OK


# -- serve -------------------------------------------------------------------------------------
def cmd_serve(args) -> int:
    from .hops import ServeError, serve

    try:
        return serve(args.graphs, host=args.host, port=args.port, out_dir=args.out, max_points=args.max_points,
                     registry=_registry())
    except ServeError as e:
        raise CliError(str(e)) from None


# -- installed commands (the studio) -------------------------------------------------------------
_BUILTIN = frozenset({"run", "nodes", "inspect", "sweep", "serve"})


def cmd_installed(ep, argv: Sequence[str]) -> int:
    """Hand ``argv`` to the command of entry point ``ep``, loaded only now."""
    try:
        fn = ep.load()
    except ImportError as e:
        _log().debug("command %s failed to load: %s", ep.name, e)
        extras = list(getattr(ep, "extras", None) or [])
        hint = f"pip install 'hyparflow[{','.join(extras)}]'" if extras else f"({type(e).__name__}: {e})"
        need = f"the {'/'.join(extras)} extra" if extras else "a package that is not installed"
        raise CliError(f"the {ep.name!r} command needs {need}: {hint}", EXIT_INVALID) from None
    try:
        rc = fn(list(argv))
    except SystemExit as e:  # a command that exits through sys.exit
        rc = e.code if isinstance(e.code, int) or e.code is None else EXIT_INVALID
    return int(rc or 0)
