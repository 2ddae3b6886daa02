"""Render a picture of every example graph, from the graphs themselves, for the README.

    python examples/render_pictures.py [--out docs/pictures] [--width 1200] [--height 800] [NAME ...]

Each ``examples/NAME.json`` is loaded and evaluated (without its exports);
its picture is drawn by the same off-screen renderer as ``export.image``
(:mod:`nodes.render`) and written to ``OUT/NAME.png``.  What is drawn: the
inputs of the graph's own ``export.image`` node, if it has one (its view,
background and samples too), else the graph's main net (its ``net`` output,
or the net its ``export.array`` saves) as its bilinear surface with the net
polylines.  Pictures are written atomically; a failing example is reported
and the others are still drawn (exit status 1 then).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from graph_engine.evaluate import Evaluator  # noqa: E402
from graph_engine.fileformat import load  # noqa: E402
from nodes.export import atomic_write  # noqa: E402
from nodes.render import render_image  # noqa: E402
from nodes.writers import write_png  # noqa: E402

HERE = Path(__file__).resolve().parent


def _source(graph, ev, dst: str):
    """The value arriving at input ``dst`` ("node.port"), or None if it is not linked."""
    link = graph.link_to(dst)
    return None if link is None else ev.value(link.src_node, link.src_port)


def scene_of(graph, ev) -> dict:
    """The render_image keywords that picture ``graph`` (evaluated by ``ev``)."""
    images = [nid for nid in graph.node_ids() if graph.node(nid).type.type_id == "export.image"]
    if images:
        nid = images[0]
        params = graph.node(nid).params
        scene = {port: _source(graph, ev, f"{nid}.{port}") for port in ("mesh", "net", "lines", "field")}
        scene.update(view=params["view"], background=params["background"], surface_samples=params["samples"])
        return scene
    if "net" in graph.outputs:
        node, port = graph.outputs["net"].split(".", 1)
        return {"net": ev.value(node, port)}
    for nid in graph.node_ids():
        if graph.node(nid).type.type_id == "export.array":
            net = _source(graph, ev, f"{nid}.net")
            if net is not None:
                return {"net": net}
    raise LookupError("the graph has no export.image, no 'net' output and no export.array to picture")


def render_example(path: Path, out: Path, *, width: int, height: int) -> Path:
    """Evaluate the graph at ``path`` and write its picture ``out/<stem>.png``; returns the file."""
    graph = load(path)
    ev = Evaluator(graph)
    states = ev.evaluate(run_exports=False)
    failed = {nid: s for nid, s in states.items() if s.status in ("error", "blocked")}
    if failed:
        raise RuntimeError("; ".join(f"{nid}: {s.messages[0] if s.messages else s.status}"
                                     for nid, s in failed.items()))
    image = render_image(width=width, height=height, **{k: v for k, v in scene_of(graph, ev).items() if v is not None})
    target = out / f"{path.stem}.png"

    def write(tmp):
        with open(tmp, "wb") as fh:
            write_png(fh, image)

    return atomic_write(target, write, what=str(target))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="example names (default: every examples/*.json)")
    parser.add_argument("--out", default=str(HERE.parent / "docs" / "pictures"), help="folder of the pictures")
    parser.add_argument("--width", type=int, default=1200)
    parser.add_argument("--height", type=int, default=800)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [HERE / f"{n}.json" for n in args.names] if args.names else sorted(HERE.glob("*.json"))
    status = 0
    for path in paths:
        t0 = time.perf_counter()
        try:
            written = render_example(path, out, width=args.width, height=args.height)
        except Exception as exc:  # report and go on with the next example
            print(f"failed  {path.name}: {type(exc).__name__}: {exc}", file=sys.stderr)
            status = 1
            continue
        print(f"wrote   {written}  ({time.perf_counter() - t0:.2f} s)")
    return status


if __name__ == "__main__":
    sys.exit(main())
