"""Write the example graphs of the paper's figures (``examples/*.json``) with the engine's own saver.

Run ``python examples/build_examples.py`` after changing a node's params or
this file; the output is byte-stable (``graph_engine.fileformat.save``), so
``git diff`` shows exactly what changed. ``pavilion.json`` is designed by hand: only its layout is rewritten here.

Each graph is declared as a list of ``(id, type, params)`` and links; the
layout is computed: a node's column is its depth in the graph (sources at the
left, 300 px per column), nodes of one column are stacked by their drawn height
(a title bar, a row per port pair and per param) with a 30 px gap. Analysis
nodes start with their preview off, so the viewport shows the surface itself.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from graph_engine import Graph, default_registry
from graph_engine.fileformat import load, save

HERE = Path(__file__).resolve().parent
COLUMN, GAP = 300, 30
TITLE_H, ROW_H, FOOTER_H = 24, 20, 15

SMOOTHNESS_OUTPUTS = {"star_planarity": "smooth.star_planarity", "conoidal": "smooth.conoidal",
                      "c1_angle": "smooth.c1_angle"}


def build(title: str, description: str, nodes, links, *, inputs=None, outputs=None) -> Graph:
    """A graph from ``nodes`` [(id, type_id, params)], ``links`` [(src, dst)], graph inputs and outputs."""
    g = Graph(default_registry(), meta={"title": title, "description": description})
    for nid, type_id, params in nodes:
        g.add_node(type_id, nid, params=params)
    for src, dst in links:
        g.link(src, dst)
    arrange(g)
    for name, target in (inputs or {}).items():
        g.set_input(name, target)
    for name, source in (outputs or {}).items():
        g.set_output(name, source)
    return g


def node_height(g: Graph, nid: str) -> int:
    """The height of a node box as the editor draws it."""
    rows = max(len(g.inputs_of(nid)), len(g.outputs_of(nid))) + len(g.params_of(nid))
    return TITLE_H + 3 + ROW_H * rows + FOOTER_H


def arrange(g: Graph) -> None:
    """Columns by depth, boxes stacked by height; analysis previews off."""
    depth: dict[str, int] = {}
    for nid in g.evaluation_order():
        depth[nid] = max((depth[link.src_node] + 1 for link in g.links_into(nid)), default=0)
    tops: dict[int, int] = {}
    for nid in g.node_ids():
        col = depth[nid]
        g.move_node(nid, (col * COLUMN, tops.get(col, 0)))
        tops[col] = tops.get(col, 0) + node_height(g, nid) + GAP
        if g.node(nid).type.category == "analyze":
            g.set_preview(nid, False)


def _finish(main: str, stem: str, nodes: list, links: list, *, smooth: bool = True) -> None:
    """Append the smoothness certificates of ``main`` and its ``export.array`` (every example ends so)."""
    if smooth:
        nodes.append(("smooth", "analyze.smoothness", {}))
        links.append((f"{main}.net", "smooth.net"))
    nodes.append(("array", "export.array", {"path": f"{stem}.npz"}))
    links.append((f"{main}.net", "array.net"))


# -- the examples ----------------------------------------------------------------------------


def thomsen() -> Graph:
    nodes = [
        ("normals", "net.thomsen", {"alpha": 0.6, "u_min": -math.pi / 2, "u_max": math.pi / 2,
                                     "v_min": -1.0, "v_max": 1.0, "u_count": 17, "v_count": 17}),
        ("surface", "transform.lelievre", {}),
        ("mesh", "surface.bilinear", {"samples": 8}),
        ("panels", "analyze.panels", {"title": "Thomsen surface, type 1: panel schedule"}),
        ("rulings", "analyze.rulings", {}),
        ("obj", "export.mesh", {"path": "thomsen.obj"}),
        ("rhino", "export.rhino", {"path": "thomsen.3dm"}),
        ("schedule", "export.table", {"path": "thomsen.csv"}),
        ("picture", "export.image", {"path": "thomsen.png", "width": 1200, "height": 900}),
    ]
    links = [
        ("normals.net", "surface.normals"), ("surface.net", "mesh.net"), ("surface.net", "panels.net"),
        ("surface.net", "rulings.net"), ("mesh.mesh", "obj.mesh"), ("surface.net", "rhino.net"),
        ("panels.table", "schedule.table"), ("mesh.mesh", "picture.mesh"), ("surface.net", "picture.net"),
    ]
    _finish("surface", "thomsen", nodes, links)
    return build(
        "Thomsen surface, type 1 (fig. 4)",
        "The flagship: a translational co-normal net n sampled from eq. 6 (an ellipse translated along a hyperbola "
        "branch, alpha = 0.6) is turned by the discrete Lelievre equations (eq. 5) into 256 bilinear patches that "
        "join smoothly: a discrete surface that is affine minimal and, nearly, Euclidean minimal (its rulings are "
        "almost orthogonal). Writes the surface (.obj), a Rhino model (.3dm), the net (.npz), the panel schedule "
        "(.csv) and a picture (.png).",
        nodes, links,
        inputs={"alpha": "normals.alpha", "u_count": "normals.u_count", "v_count": "normals.v_count"},
        outputs={"net": "surface.net", **SMOOTHNESS_OUTPUTS, "panel_count": "panels.panel_count",
                 "total_area": "panels.total_area", "min_ruling_angle": "rulings.min_angle"},
    )


def enneper() -> Graph:
    nodes = [
        ("size", "input.number", {"value": 0.5, "min": 0.1, "max": 1.0, "step": 0.05}),
        ("count", "input.integer", {"value": 13, "min": 3, "max": 201, "step": 2}),
        ("low", "math.expression", {"formula": "-x"}),
        ("normals", "net.enneper", {"u_min": -0.5, "u_max": 0.5, "v_min": -0.5, "v_max": 0.5,
                                     "u_count": 13, "v_count": 13}),
        ("surface", "transform.lelievre", {}),
        ("mesh", "surface.bilinear", {"samples": 6}),
        ("rulings", "analyze.rulings", {}),
    ]
    links = [("size.value", "low.x"), ("size.value", "normals.u_max"), ("size.value", "normals.v_max"),
             ("low.value", "normals.u_min"), ("low.value", "normals.v_min"), ("count.value", "normals.u_count"),
             ("count.value", "normals.v_count"),
             ("normals.net", "surface.normals"), ("surface.net", "mesh.net"), ("surface.net", "rulings.net")]
    _finish("surface", "enneper", nodes, links)
    return build(
        "Discrete Enneper surface (fig. 5)",
        "The rotational paraboloid n(u, v) = (u, v, u^2 + v^2 - 1/4) of eq. 7, focus at the origin, sampled on a "
        "count x count grid of [-size, size]^2 (13 x 13 of [-1/2, 1/2]^2), through the Lelievre transform (eq. 5): "
        "a smooth union of bilinear patches, a discrete "
        "Enneper minimal surface (Thomsen's type 2).",
        nodes, links,
        inputs={"size": "size.value", "count": "count.value"},
        outputs={"net": "surface.net", **SMOOTHNESS_OUTPUTS, "min_ruling_angle": "rulings.min_angle"},
    )


def twist() -> Graph:
    nodes = [
        ("bend", "input.number", {"value": 60.0, "min": 10.0, "max": 120.0, "step": 1.0}),
        ("start", "math.expression", {"formula": "-radians(x) / 2"}),
        ("end", "math.expression", {"formula": "radians(x) / 2"}),
        ("arc", "curve.ellipse", {"origin": [0.0, 0.0, 0.0], "a": [1.0, 0.0, 0.0], "b": [0.0, 1.0, 0.0],
                                  "samples": 9}),
        ("profile", "curve.parabola", {"origin": [0.0, 0.0, 0.0], "a": [0.0, 0.0, 1.0], "b": [0.3, 0.0, 0.0],
                                       "t_min": -1.0, "t_max": 1.0, "samples": 9}),
        ("normals", "net.translational", {}),
        ("surface", "transform.lelievre", {}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [
        ("bend.value", "start.x"), ("bend.value", "end.x"), ("start.value", "arc.t_min"), ("end.value", "arc.t_max"),
        ("arc.curve", "normals.u"), ("profile.curve", "normals.v"), ("normals.net", "surface.normals"),
        ("surface.net", "mesh.net"),
    ]
    _finish("surface", "twist", nodes, links)
    return build(
        "Twisting by bending the normals (fig. 6)",
        "A translational co-normal net whose u polyline is a horizontal arc bent around the vertical axis by the "
        "angle 'bend' (10 to 120 degrees; at 0 the arc would be a single point) and whose v polyline is a "
        "near-vertical parabola: its column polylines are near-vertical "
        "curves turned against each other by that angle, and the affine minimal net (eq. 5) is twisted by roughly "
        "the same angle between its top and bottom boundary polylines (sec. 3).",
        nodes, links,
        inputs={"bend": "bend.value"},
        outputs={"net": "surface.net", **SMOOTHNESS_OUTPUTS},
    )


def shifted_origin() -> Graph:
    nodes = [
        ("normals", "net.enneper", {"u_min": -0.5, "u_max": 0.5, "v_min": -0.5, "v_max": 0.5,
                                     "u_count": 11, "v_count": 11}),
        ("shift", "net.shift", {"vector": [0.3, 0.0, 0.0]}),
        ("original", "transform.lelievre", {}),
        ("shifted", "transform.lelievre", {}),
        ("original_array", "export.array", {"path": "shifted_origin_original.npz"}),
    ]
    links = [("normals.net", "original.normals"), ("normals.net", "shift.net"), ("shift.net", "shifted.normals"),
             ("original.net", "original_array.net")]
    _finish("shifted", "shifted_origin", nodes, links)
    return build(
        "Moving the origin of the normals (fig. 8)",
        "The Enneper co-normal net (eq. 7) and the same net translated by v: the affine minimal net of n + v is the "
        "original one plus the flat net v x (u_i - v_j) in the plane normal to v (sec. 3; the paper prints "
        "v x n, which holds along one family only). Both nets are written; the shifted one is the main result.",
        nodes, links,
        inputs={"shift": "shift.vector"},
        outputs={"net": "shifted.net", "original": "original.net", **SMOOTHNESS_OUTPUTS},
    )


def _helix(count: int) -> np.ndarray:
    t = np.linspace(0.0, 1.2, count)
    return np.stack([2.0 * np.cos(t), 2.0 * np.sin(t), 0.2 * t], axis=1)


def _rounded(a) -> list:
    return np.round(np.asarray(a, dtype=float), 6).tolist()


def bjorling() -> Graph:
    from nodes.geometry.bjorling import initial_axes, initial_diagonal_normals

    diag = np.round(_helix(8), 6)
    n0 = initial_diagonal_normals(diag)
    nodes = [
        ("diagonal", "curve.points", {"points": _rounded(diag)}),
        ("axes", "input.points", {"points": _rounded(initial_axes(n0))}),
        ("axis_scale", "input.number", {"value": 1.2, "min": 0.8, "max": 1.5, "step": 0.05}),
        ("net", "construct.bjorling", {"first_normal": _rounded(n0[0])}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [("diagonal.curve", "net.diagonal"), ("axes.curve", "net.axes"), ("axis_scale.value", "net.axis_scale"),
             ("net.net", "mesh.net")]
    _finish("net", "bjorling", nodes, links)
    return build(
        "Affine Björling problem (fig. 9)",
        "An affine minimal net from a diagonal polyline f_ii (a helix arc) and the patch axes a_ii along it "
        "(Theorem 7): the co-normals along the diagonal solve the linear systems (10), eq. 12 and translationality "
        "give the rest, the Lelievre equations (5) give f. The slider 'axis_scale' changes the axis lengths with "
        "the same diagonal, as in fig. 9; 'first_normal' is the free direction of n_00 (remark 8).",
        nodes, links,
        inputs={"axis_scale": "axis_scale.value"},
        outputs={"net": "net.net", **SMOOTHNESS_OUTPUTS},
    )


def diagonal_strips() -> Graph:
    diag = np.round(_helix(8), 6)
    nodes = [
        ("diagonal", "curve.points", {"points": _rounded(diag)}),
        ("initial", "construct.diagonal_strip", {}),
        ("normals_moved", "construct.diagonal_strip", {"normal_offset": 0.1}),
        ("axes_moved", "construct.diagonal_strip", {"normal_offset": 0.1, "axis_offset": 0.05}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [("diagonal.curve", "initial.diagonal"), ("diagonal.curve", "normals_moved.diagonal"),
             ("diagonal.curve", "axes_moved.diagonal"), ("axes_moved.net", "mesh.net")]
    _finish("axes_moved", "diagonal_strips", nodes, links)
    return build(
        "Affine minimal nets from diagonal strips (fig. 10)",
        "Three nets on the same diagonal (sec. 3.2): the initial normals satisfying eq. 8 and the initial axes; "
        "the normals n_ii translated along (f_i-1 - f_i) x (f_i+1 - f_i); then the axes translated along "
        "n_ii x n_i+1,i+1 as well. Each is completed by the Björling procedure (sec. 3.1).",
        nodes, links,
        inputs={"normal_offset": "axes_moved.normal_offset", "axis_offset": "axes_moved.axis_offset"},
        outputs={"net": "axes_moved.net", "initial": "initial.net", "normals_moved": "normals_moved.net",
                 **SMOOTHNESS_OUTPUTS},
    )


def zigzag() -> Graph:
    nodes = [
        ("curve", "curve.parabola", {"origin": [0.0, 0.0, 0.0], "a": [0.3, 0.0, 0.0], "b": [0.0, 0.0, 0.09],
                                     "t_min": 0.0, "t_max": 6.0, "samples": 13}),
        ("polygon", "curve.zigzag", {"vector": [0.0, -0.15, 0.0]}),
        ("balanced", "construct.zigzag", {}),
        ("other", "construct.zigzag", {"parameter": ZIGZAG_OTHER}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [("curve.curve", "polygon.curve"), ("polygon.curve", "balanced.polygon"),
             ("polygon.curve", "other.polygon"), ("balanced.net", "mesh.net")]
    _finish("balanced", "zigzag", nodes, links)
    return build(
        "Affine minimal nets from a zigzag polygon (fig. 11)",
        "A zigzag polygon f_00, f_01, f_11, ... from a planar curve c without inflections and a vector v "
        "(remark 10: f_ii = c(i) + v, f_i,i+1 = c(i + 1/2) - v), extended to affine minimal nets (Theorem 9) for "
        "two values of the free parameter: the balanced one and another.",
        nodes, links,
        inputs={"parameter": "other.parameter", "offset": "polygon.vector"},
        outputs={"net": "balanced.net", "other": "other.net", **SMOOTHNESS_OUTPUTS},
    )


ZIGZAG_OTHER = 0.0  # set in main() from the balanced member


def refinement() -> Graph:
    nodes = [
        ("refined", "construct.refine", {
            "corners": [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 2.0], [0.0, 2.0, 0.0]],
            "normals": [[0.1, 0.0, 1.0], [-0.5, -0.4, 1.0], [-1.2, -0.9, 1.0]],
            "levels": 2, "fit": True}),
        ("coarse_array", "export.array", {"path": "refinement_coarse.npz"}),
        ("mesh", "surface.bilinear", {"samples": 4}),
    ]
    links = [("refined.coarse", "coarse_array.net"), ("refined.net", "mesh.net")]
    _finish("refined", "refinement", nodes, links)
    return build(
        "Refinement of a 3 x 3 affine minimal net (fig. 12)",
        "A 3 x 3 affine minimal net fixed by its four corners and the normal directions along its diagonal "
        "(18 degrees of freedom), refined twice by 4-point subdivision of the generating polylines of its "
        "co-normal net and the Lelievre transform (sec. 3.4), then mapped affinely back onto the corners.",
        nodes, links,
        inputs={"levels": "refined.levels"},
        outputs={"net": "refined.net", "coarse": "refined.coarse", **SMOOTHNESS_OUTPUTS},
    )


def vertical_axes() -> Graph:
    nodes = [
        ("plan_u", "curve.parabola", {"origin": [0.0, 0.0, 0.0], "a": [1.0, 0.0, 0.0], "b": [0.0, 0.02, 0.0],
                                      "t_min": 0.0, "t_max": 10.0, "samples": 11}),
        ("plan_v", "curve.parabola", {"origin": [0.0, 0.0, 0.0], "a": [0.0, 1.0, 0.0], "b": [-0.03, 0.0, 0.0],
                                      "t_min": 0.0, "t_max": 8.0, "samples": 9}),
        ("roof", "construct.vertical_axes", {"height_00": 6.0, "height_m0": 4.0, "height_mn": 6.0, "height_0n": 4.0}),
        ("axes", "analyze.axes", {}),
        ("isotropic", "analyze.isotropic", {}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [("plan_u.curve", "roof.top_u"), ("plan_v.curve", "roof.top_v"), ("roof.net", "axes.net"),
             ("roof.net", "isotropic.net"), ("roof.net", "mesh.net")]
    _finish("roof", "vertical_axes", nodes, links)
    return build(
        "Hypar patches with vertical axes from a plan and corner heights (fig. 13)",
        "A roof of 80 hypar panels whose axes are all vertical (sec. 4.1) over a curved quadrilateral plan with "
        "corners (0, 0), (10, 2), (8.08, 10) and (-1.92, 8) m: the plan is the translational net of two parabolic "
        "polygons (10 m along x rising 2 m, 8 m along y bending back 1.92 m), the co-normals lie in a horizontal "
        "plane, and the four corner heights "
        "(6 m, 4 m, 6 m, 4 m) fix the rest. In isotropic geometry it has constant relative curvature K = -tau^2 "
        "(sec. 4.3).",
        nodes, links,
        inputs={"height_00": "roof.height_00", "height_m0": "roof.height_m0", "height_mn": "roof.height_mn",
                "height_0n": "roof.height_0n"},
        outputs={"net": "roof.net", "max_axis_tilt": "axes.max_tilt", "K": "isotropic.K", "tau": "isotropic.tau",
                 **SMOOTHNESS_OUTPUTS},
    )


def clifford_sweep() -> Graph:
    nodes = [
        ("generator", "curve.parabola", {"origin": [0.0, 0.0, 0.0], "a": [1.0, 0.0, 0.0], "b": [0.0, 0.1, 0.0],
                                         "t_min": 0.0, "t_max": 3.0, "samples": 7}),
        ("sweep", "isotropic.clifford_sweep", {"tau": 0.25, "step": [0.1, 0.5, 0.0], "count": 8}),
        ("isotropic", "analyze.isotropic", {}),
        ("mesh", "surface.bilinear", {"samples": 6}),
    ]
    links = [("generator.curve", "sweep.generator"), ("sweep.net", "isotropic.net"), ("sweep.net", "mesh.net")]
    _finish("sweep", "clifford_sweep", nodes, links)
    return build(
        "Clifford translational net of constant relative curvature (sec. 4.3, Theorem 12)",
        "A generating polygon of isotropic torsion tau = 0.25 swept by eight right Clifford translations (eq. 14): "
        "an affine minimal net with vertical axes whose polylines have isotropic torsion +tau and -tau (eq. 19) "
        "and whose relative curvature is K = -tau^2 = -0.0625 on every patch.",
        nodes, links,
        inputs={"tau": "sweep.tau"},
        outputs={"net": "sweep.net", "K": "sweep.K", "K_measured": "isotropic.K", "tau": "isotropic.tau",
                 "K_spread": "isotropic.K_spread", **SMOOTHNESS_OUTPUTS},
    )


def fit_roof() -> Graph:
    nodes = [
        ("roof", "import.rhino", {"path": "data/roof.3dm", "layer": "roof", "samples": 64}),
        ("fit", "construct.fit", {"rows": 17, "columns": 13}),
        ("mesh", "surface.bilinear", {"samples": 6}),
        ("panels", "analyze.panels", {"title": "Roof fitted by 192 hypar panels: panel schedule"}),
        ("rhino", "export.rhino", {"path": "fit_roof.3dm"}),
        ("schedule", "export.table", {"path": "fit_roof_panels.csv"}),
        ("report", "export.table", {"path": "fit_roof_report.csv"}),
        ("picture", "export.image", {"path": "fit_roof.png", "width": 1200, "height": 900}),
    ]
    links = [
        ("roof.mesh", "fit.target"), ("fit.net", "mesh.net"), ("fit.net", "panels.net"), ("fit.net", "rhino.net"),
        ("roof.mesh", "rhino.target"),
        ("panels.table", "schedule.table"), ("fit.report", "report.table"), ("fit.net", "picture.net"),
        ("fit.deviation", "picture.field"),
    ]
    _finish("fit", "fit_roof", nodes, links)
    return build(
        "Design to a target: a NURBS roof fitted by smooth hypar panels",
        "A saddle roof drawn in Rhino (examples/data/roof.3dm: 24 m x 18 m over a cushion-shaped plan, a NURBS "
        "surface with a 25 cm sag that is not affine minimal) is read by import.rhino and fitted by a 17 x 13 "
        "affine minimal net (construct.fit): 192 bilinear panels that join smoothly (C1 to round-off). The "
        "picture colours the net by its distance to the roof; the report compares the fit with the best single "
        "hypar and with the kinked patchwork (the roof sampled on the same grid, panels not smooth). Writes the "
        "Rhino model (the net, its panels and the roof on its own layer), the panel schedule, the report and "
        "the net.",
        nodes, links,
        inputs={"rows": "fit.rows", "columns": "fit.columns", "fairness": "fit.fairness"},
        outputs={"net": "fit.net", "rms": "fit.rms", "max": "fit.max", "iterations": "fit.iterations",
                 "hypar_rms": "fit.hypar_rms", "kinked_rms": "fit.kinked_rms",
                 "kinked_kink_deg": "fit.kinked_kink_deg", **SMOOTHNESS_OUTPUTS},
    )


EXAMPLES = {
    "thomsen": thomsen,
    "enneper": enneper,
    "twist": twist,
    "shifted_origin": shifted_origin,
    "bjorling": bjorling,
    "diagonal_strips": diagonal_strips,
    "zigzag": zigzag,
    "refinement": refinement,
    "vertical_axes": vertical_axes,
    "clifford_sweep": clifford_sweep,
    "fit_roof": fit_roof,
}


def _zigzag_other() -> float:
    """A second member of the zigzag family: 1.15 times the balanced parameter, rounded (the regular window is
    narrow)."""
    from graph_engine import Evaluator

    g = zigzag()
    ev = Evaluator(g)
    ev.evaluate(["balanced"])
    f = ev.value("balanced", "net").points
    p = np.linalg.norm(f[1, 0] - f[0, 1]) / np.linalg.norm(f[1, 1] - f[0, 0])
    return round(1.15 * float(p), 4)


def main(argv=None) -> int:
    global ZIGZAG_OTHER
    names = list(argv if argv is not None else sys.argv[1:]) or [*EXAMPLES, "pavilion"]
    ZIGZAG_OTHER = _zigzag_other()
    for name in names:
        if name == "pavilion":
            graph = load(HERE / "pavilion.json")
            arrange(graph)
        else:
            graph = EXAMPLES[name]()
        path = save(graph, HERE / f"{name}.json")
        print(path.relative_to(HERE.parent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
