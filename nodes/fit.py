"""Design to a target: ``construct.fit`` fits a smooth net of hypar panels to reference geometry.

The result is an exact discrete affine minimal net (eq. 5: f = lelievre(n)),
so it is C1 to round-off however it deviates; the report sets it beside the
two things an architect compares it with: the best single hypar, and the
kinked patchwork (the target sampled on the same grid, filled with bilinear
patches that do not join smoothly).

Direct manipulation: param ``pins`` holds the vertices the user placed by
hand, rows ``[i, j, x, y, z]`` saved with the graph (vertex f_ij held at the
point: it lands there to well within the tolerance wherever the net can reach
it); input ``handles`` takes rows of the same form that pull more gently (a
pin overrides a handle on its vertex). Moving a pin and evaluating again
re-fits from the last solution of this node (kept in the engine's cache, with
its closest points and its best single hypar), which converges in a few
iterations; a warm start that does not converge falls back to the cold start.
No solve folds the net (a barrier keeps every co-normal star turned one way,
fig. 3); pins that only a folded surface meets are held short, and the node
warns, naming the vertex and how far short it stays.

While a drag is in progress (param ``live_iterations`` = K > 0, which the
studio's Drag Vertices sets for the moves of a drag and clears on release):
at most K Levenberg-Marquardt iterations from the last solution, so a step
costs a bounded time however far the pin moved; every iterate is an exactly
smooth net (eq. 5), though not yet converged, and the node warns that it is
following the drag. With the param back at 0 it converges as usual, from
where the drag left it.
"""
from __future__ import annotations

import numpy as np

from graph_engine.node import In, Node, NodeError, Out, Param
from graph_engine.types import ANY, FLOAT, INT, LIST
from nodes.base import kernel_errors, short
from nodes.geometry import fit as kernel
from nodes.geometry.errors import GeometryError
from nodes.geometry.types import AffineMinimalNet
from nodes.types import AFFINE_MINIMAL_NET, FIELD, NET, POLYLINE, TABLE, Field, Mesh, Table, real_array

__all__ = ["Fit", "target_of", "MAX_PINS"]

MAX_PINS = 1000
"""Most pins a fit takes (more than rows + columns of them over-determine the net anyway)."""


def target_of(ctx, value) -> kernel.FitTarget:
    """The prepared target of a Mesh or a (K, 3) point cloud at input 'target' (cached by content)."""
    if value is None:
        raise NodeError("input 'target': not connected (a mesh or a point cloud is needed)")
    if isinstance(value, Mesh):
        pts, tri = value.vertices, value.triangles
    else:
        try:
            pts = real_array(value)
        except TypeError as exc:
            raise NodeError(f"input 'target': expected a mesh or (K, 3) points, got {short(value)} ({exc})") from None
        tri = None
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[-1] != 3:
        raise NodeError(f"input 'target': expected (K, 3) points, got shape {pts.shape}")
    if len(pts) == 0:
        raise NodeError("input 'target': the mesh is empty (no points)")
    if not np.isfinite(pts).all():
        raise NodeError(f"input 'target': non-finite point at index {int(np.argwhere(~np.isfinite(pts))[0][0])}")
    if tri is not None and len(tri) == 0:
        raise NodeError("input 'target': the mesh has no triangles")
    cache = getattr(ctx, "cache", None)
    # the same value again (the engine hands a node the cached output upstream): its token without hashing it again
    seen = cache.get(("fit-target-of", id(value))) if cache is not None else None
    if seen is not None and seen[0] is value:
        token = seen[1]
    else:
        token = kernel._content_token(pts, np.zeros(0) if tri is None else np.asarray(tri))
        if cache is not None:
            cache.put(("fit-target-of", id(value)), (value, token), nbytes=int(pts.nbytes))
    key = ("fit-target", token)
    if cache is not None:
        hit = cache.get(key)
        if hit is not None:
            return hit
    with kernel_errors("input 'target': "):
        target = kernel.prepare_target(pts, tri)
    if cache is not None:
        cache.put(key, target, nbytes=int(pts.nbytes * 12 + 64 * len(target.mesh)))
    return target


def _polylines(value) -> list:
    if value is None:
        return []
    items = value if isinstance(value, (list, tuple)) else [value]
    if isinstance(value, np.ndarray) and value.ndim == 2:
        items = [value]
    out = []
    for k, p in enumerate(items):
        try:
            arr = real_array(p)
        except TypeError as exc:
            raise NodeError(f"input 'boundary': polyline {k} is not an array of points ({exc})") from None
        if arr.ndim != 2 or arr.shape[-1] != 3:
            raise NodeError(f"input 'boundary': polyline {k} must be (K, 3) points, got shape {arr.shape}")
        if len(arr) < 2:
            raise NodeError(f"input 'boundary': polyline {k} has {len(arr)} point(s); a polyline needs at least 2")
        if not np.isfinite(arr).all():
            raise NodeError(f"input 'boundary': polyline {k} has a non-finite point")
        out.append(arr)
    return out


class Fit(Node):
    """Fit an affine minimal net (rows x columns) to a target mesh or point cloud.

    The unknowns are the generating polylines of the co-normal net and f_00
    (eq. 4, 5); the fit minimises the distance of the net's surface to the
    target (``weight_surface``), makes the net cover the target
    (``weight_boundary``: its border, a plan rectangle, or the polylines at
    input ``boundary``, by ``boundary_mode``), pulls vertices to ``handles``
    (rows ``[i, j, x, y, z]``; ``corners``: f_00, f_M0, f_MN, f_0N), holds the
    vertices of ``pins`` on their points (rows of the same form, placed by
    hand and saved with the graph; a pin overrides a handle) and keeps
    the generators fair (``fairness``) and evenly stepped (``spacing``), the rulings apart (``min_ruling_angle``,
    soft, degrees) and the co-normals star-shaped (no singular edges, fig. 3).
    It starts from the best single hypar, aligned, or warm from ``initial`` or
    from this node's last solution.

    Outputs: ``net``; ``deviation`` (distance of each vertex to the target, a
    colour map); ``rms`` (weighted by area) and ``max`` of the distance of the
    net's bilinear surface to the target, on the fit's samples (vertices, edge
    midpoints, patch centres); ``iterations``; ``report``, a table of the fit,
    the best single hypar and the kinked patchwork (the target sampled on the
    same grid: rms, max, coverage gap and largest kink angle across edges);
    ``hypar_rms``, ``kinked_rms``, ``kinked_kink_deg`` from it; ``hypar`` and
    ``kinked``, those two nets.
    """

    type_id = "construct.fit"
    title = "Fit To Target"
    inputs = (
        In("target", ANY, doc="a mesh (import.mesh, import.rhino) or (K, 3) points"),
        In("boundary", ANY, optional=True, doc="polylines the net's border reaches (boundary_mode 'curves')"),
        In("handles", LIST, optional=True, doc="rows [i, j, x, y, z]: vertex f_ij pulled to (x, y, z)"),
        In("corners", POLYLINE, optional=True, doc="four points f_00, f_M0, f_MN, f_0N"),
        In("initial", AFFINE_MINIMAL_NET, optional=True, doc="a net to start from (warm start)"),
    )
    params = (
        Param("rows", "int", 17, min=3, max=200, doc="M: vertices along i"),
        Param("columns", "int", 13, min=3, max=200, doc="N: vertices along j"),
        Param("boundary_mode", "choice", "free", choices=kernel.BOUNDARY_MODES,
              doc="coverage: the target's border, a plan rectangle, or input 'boundary'"),
        Param("plan_x_min", "float", 0.0, doc="plan rectangle (all four zero: the target's plan extent)"),
        Param("plan_y_min", "float", 0.0, doc="plan rectangle"),
        Param("plan_x_max", "float", 0.0, doc="plan rectangle"),
        Param("plan_y_max", "float", 0.0, doc="plan rectangle"),
        Param("weight_surface", "float", kernel.FitWeights.surface, min=0.0, doc="distance to the target"),
        Param("weight_boundary", "float", kernel.FitWeights.boundary, min=0.0, doc="coverage of the target's extent"),
        Param("weight_handles", "float", kernel.FitWeights.handles, min=0.0, doc="handles and corners"),
        Param("fairness", "float", kernel.FitWeights.fairness, min=0.0, doc="second differences of the generators"),
        Param("spacing", "float", kernel.FitWeights.spacing, min=0.0, doc="even steps along the generators"),
        Param("min_ruling_angle", "float", 0.0, min=0.0, max=89.0, unit="deg", doc="soft lower bound (0: off)"),
        Param("max_iterations", "int", 100, min=1, max=10_000, doc="Levenberg-Marquardt iterations"),
        Param("tolerance", "float", 1e-5, min=1e-15, max=0.1,
              doc="stop when an iteration changes the rms by less than this fraction of the target's diagonal"),
        Param("warm_start", "bool", True, doc="start from this node's last solution when there is one"),
        Param("live_iterations", "int", 0, min=0, max=100,
              doc="while a drag is in progress: at most this many Levenberg-Marquardt iterations from the last "
                  "solution (every iterate is an exactly smooth net, not yet converged); 0: converge as usual"),
        Param("pins", "rows", [], width=5, max_rows=MAX_PINS,
              doc="vertices placed by hand: rows [i, j, x, y, z], vertex f_ij held at (x, y, z); "
                  "a pin overrides a handle on its vertex"),
    )
    outputs = (
        Out("net", AFFINE_MINIMAL_NET, doc="the fitted affine minimal net"),
        Out("deviation", FIELD, doc="distance of each vertex to the target"),
        Out("rms", FLOAT, unit="m", doc="rms distance of the net's surface to the target"),
        Out("max", FLOAT, unit="m", doc="largest distance of the net's surface to the target"),
        Out("iterations", INT, doc="Levenberg-Marquardt iterations"),
        Out("report", TABLE, doc="fit vs best single hypar vs kinked patchwork"),
        Out("hypar_rms", FLOAT, unit="m", doc="rms distance of the best single hypar to the target"),
        Out("kinked_rms", FLOAT, unit="m", doc="rms distance of the kinked patchwork to the target"),
        Out("kinked_kink_deg", FLOAT, unit="deg", doc="largest kink angle of the kinked patchwork across an edge"),
        Out("hypar", AFFINE_MINIMAL_NET, doc="the best single hypar, on the same grid"),
        Out("kinked", NET, doc="the kinked patchwork: the target sampled on the same grid"),
    )
    preview = "net"

    def compute(self, ctx, *, target, boundary=None, handles=None, corners=None, initial=None, rows, columns,
                boundary_mode, plan_x_min, plan_y_min, plan_x_max, plan_y_max, weight_surface, weight_boundary,
                weight_handles, fairness, spacing, min_ruling_angle, max_iterations, tolerance, warm_start, pins=(),
                live_iterations=0):
        tgt = target_of(ctx, target)
        curves = _polylines(boundary)
        if boundary_mode == "curves" and not curves:
            raise NodeError("input 'boundary': boundary_mode 'curves' needs polylines here; none connected")
        plan = (plan_x_min, plan_y_min, plan_x_max, plan_y_max)
        if not any(plan):
            plan = None
        elif not (plan_x_max > plan_x_min and plan_y_max > plan_y_min):
            raise NodeError(f"params 'plan_x_min' .. 'plan_y_max': the rectangle needs max > min, got {plan}")
        with kernel_errors("input 'handles': "):
            h = kernel._check_handles(handles, rows, columns)
        with kernel_errors("param 'pins': "):
            pn = kernel._check_handles(pins, rows, columns, "pins")
        c4 = None
        if corners is not None:
            c4 = real_array(corners)
            if c4.shape != (4, 3) or not np.isfinite(c4).all():
                raise NodeError("input 'corners': expected four finite points f_00, f_M0, f_MN, f_0N, "
                                f"got shape {c4.shape}")
        if initial is not None and (not isinstance(initial, AffineMinimalNet) or initial.conormals is None):
            raise NodeError(f"input 'initial': expected an affine minimal net with its co-normals, got "
                            f"{type(initial).__name__}")
        key = ("fit-warm-start", ctx.node_id, rows, columns)
        cache = getattr(ctx, "cache", None)
        start = initial
        if start is None and warm_start and cache is not None:
            start = cache.get(key)
        progress = getattr(ctx, "progress", None)

        def callback(stage, iteration, cost):
            ctx.check_cancelled()
            if callable(progress):
                progress(min(iteration, max_iterations), max_iterations, f"{stage}: cost {cost:.3g}")

        weights = kernel.FitWeights(surface=weight_surface, boundary=weight_boundary, handles=weight_handles,
                                    fairness=fairness, spacing=spacing)
        try:
            res = kernel.fit(tgt, rows, columns, boundary=curves or None, boundary_mode=boundary_mode, plan=plan,
                             handles=h, corners=c4, pins=pn, initial=start, weights=weights,
                             min_ruling_angle=min_ruling_angle, max_iterations=max_iterations, tolerance=tolerance,
                             live_iterations=live_iterations, callback=callback)
        except GeometryError as exc:
            msg = str(exc)
            for port in ("initial", "target", "boundary", "corners"):
                if port in msg:
                    raise NodeError(f"input {port!r}: {msg}") from None
            raise NodeError(msg) from None
        if cache is not None:
            cache.put(key, res)
        if res.live:  # a pin not yet reached is the drag not yet followed, not a pin out of reach
            ctx.warn(f"construct.fit: following the drag (param 'live_iterations' = {live_iterations}): "
                     f"{res.iterations} iteration(s) from the last solution, not converged (rms {res.rms:.3g} m)")
        for msg in ([] if res.live else kernel.fit_messages(res, " m")):
            ctx.warn(f"param 'pins': {msg}" if msg.startswith("the pin") else f"construct.fit: {msg}")
        if not res.converged and not res.folded and not res.live:
            ctx.warn(f"construct.fit: stopped after max_iterations = {max_iterations} before the tolerance was met "
                     f"(rms {res.rms:.3g})")
        rep = res.report
        names = ("fit", "best single hypar", "kinked patchwork")
        parts = (rep["fit"], rep["best_hypar"], rep["kinked"])
        table = Table({
            "surface": np.array(names),
            "rms": np.array([p["rms"] for p in parts]),
            "max": np.array([p["max"] for p in parts]),
            "coverage_gap": np.array([p["coverage"] for p in parts]),
            "max_kink_deg": np.array([p["kink_deg"] for p in parts]),
        }, title=f"fit of a {rows} x {columns} net: fit vs best single hypar vs kinked patchwork")
        return {
            "net": res.net,
            "deviation": Field(res.net.points, res.deviation, "vertex", "deviation", unit="m"),
            "rms": res.rms,
            "max": res.max,
            "iterations": res.iterations,
            "report": table,
            "hypar_rms": rep["best_hypar"]["rms"],
            "kinked_rms": rep["kinked"]["rms"],
            "kinked_kink_deg": rep["kinked"]["kink_deg"],
            "hypar": res.hypar,
            "kinked": res.kinked,
        }
