"""Import nodes: reference geometry brought in from files (a Rhino model, a mesh) to design against.

Paths are relative to the graph file's folder. Reading is confined like
writing: an absolute path, or one that leaves the graph's folder (also through
a symbolic link), is refused unless the run allows it (``--allow-outside``);
a folder, a device or a file over the size limit is refused by name, and an
empty or corrupt file is an error naming the param. Imported meshes carry
``role="target"`` (viewers draw them semi-transparent).

==================  ===========================  ======================================================
type id             reads                        outputs
==================  ===========================  ======================================================
``import.rhino``    .3dm (rhino3dm)              ``mesh`` (meshes, and surfaces and breps sampled on a
                                                 grid), ``curves`` (polylines to a tolerance),
                                                 ``points``, ``count``
``import.mesh``     .obj .stl .ply .vtp .vtk     ``mesh``
==================  ===========================  ======================================================
"""
from __future__ import annotations

import fnmatch
from pathlib import Path

import numpy as np

from graph_engine.node import Node, NodeError, Out, Param, ParamError
from graph_engine.types import INT
from nodes.types import MESH, POINTS, POLYLINES, Mesh

__all__ = ["ImportRhino", "ImportMesh", "MAX_IMPORT_BYTES"]

MAX_IMPORT_BYTES = 512 * 1024**2
"""Largest file an import node reads (512 MiB)."""


def _input_file(ctx, value: str, param: str = "path") -> Path:
    """The file to read at param ``param``: the engine's confined path (:meth:`NodeContext.input_path`), not empty.

    Relative to the graph file's folder; an absolute path or one leaving that
    folder is refused unless the run allows it (``--allow-outside``), and so
    are folders, devices, missing files, files over :data:`MAX_IMPORT_BYTES`
    and -- an import of nothing -- empty ones.
    """
    target = ctx.input_path(value, param=param, max_bytes=MAX_IMPORT_BYTES)
    if target.stat().st_size == 0:
        raise ParamError(f"param {param!r}: {value!r} is empty")
    return target


def _check_mesh(param: str, value: str, vertices: np.ndarray, triangles: np.ndarray, ctx) -> Mesh:
    if len(vertices) == 0 or len(triangles) == 0:
        raise NodeError(f"param {param!r}: {value!r} holds no triangles (empty or corrupt)")
    if not np.isfinite(vertices).all():
        k = int(np.argwhere(~np.isfinite(vertices))[0][0])
        raise NodeError(f"param {param!r}: {value!r} has a non-finite vertex at index {k}")
    ctx.check_size(len(vertices), "imported mesh")
    return Mesh(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(triangles, dtype=np.int64),
                role="target")


# --------------------------------------------------------------------------- import.mesh


class ImportMesh(Node):
    """Read a triangle mesh (.obj .stl .ply .vtp .vtk, through pyvista) as a target.

    Polygons are split into triangles; a volume grid contributes its outer
    surface. The mesh has ``role="target"``.
    """

    type_id = "import.mesh"
    title = "Import Mesh"
    params = (Param("path", "path", "", doc="file, relative to the graph's folder: .obj .stl .ply .vtp .vtk"),)
    outputs = (Out("mesh", MESH, doc="the mesh (role: target)"),)
    SUFFIXES = (".obj", ".stl", ".ply", ".vtp", ".vtk")

    def compute(self, ctx, *, path):
        if not path:
            ctx.warn("param 'path': no file chosen yet")
            return {"mesh": None}
        suffix = Path(path).suffix.lower()
        if suffix not in self.SUFFIXES:
            shown = f"extension {suffix!r}" if suffix else "no extension"
            raise ParamError(f"param 'path': import.mesh reads {', '.join(self.SUFFIXES)}; {path!r} has {shown}")
        target = _input_file(ctx, path)
        from nodes.render import import_pyvista

        pv = import_pyvista()
        try:
            data = pv.read(str(target))
        except Exception as exc:  # the readers raise many kinds
            raise NodeError(f"param 'path': cannot read {path!r}: {type(exc).__name__}: {str(exc)[:200]}") from None
        if isinstance(data, pv.MultiBlock):
            data = data.combine()
        try:
            surf = data.extract_surface() if not isinstance(data, pv.PolyData) else data
            surf = surf.triangulate()
        except Exception as exc:
            raise NodeError(f"param 'path': {path!r} holds no surface "
                            f"({type(exc).__name__}: {str(exc)[:200]})") from None
        faces = np.asarray(surf.faces)
        tri = faces.reshape(-1, 4)[:, 1:] if faces.size and faces.size % 4 == 0 else np.zeros((0, 3), np.int64)
        return {"mesh": _check_mesh("path", path, np.asarray(surf.points, dtype=np.float64), tri, ctx)}


# --------------------------------------------------------------------------- import.rhino


def _match(pattern: str, text: str) -> bool:
    """Empty pattern: everything; otherwise a case-insensitive glob (``roof*``) or the exact name."""
    return not pattern or fnmatch.fnmatchcase(text.lower(), pattern.lower())


def _sample_curve(curve, tolerance: float, max_points: int = 4097) -> np.ndarray:
    """Points along a curve whose chords stay within ``tolerance`` of it (checked at the chord midpoints)."""
    count = getattr(curve, "PointCount", None)
    if type(curve).__name__ == "PolylineCurve" and count:
        return np.array([[p.X, p.Y, p.Z] for p in (curve.Point(k) for k in range(count))], dtype=np.float64)
    dom = curve.Domain
    t0, t1 = dom.T0, dom.T1
    n = 8
    while True:
        t = np.linspace(t0, t1, n + 1)
        pts = np.array([[p.X, p.Y, p.Z] for p in (curve.PointAt(float(s)) for s in t)], dtype=np.float64)
        mid = np.array([[p.X, p.Y, p.Z] for p in (curve.PointAt(float(s)) for s in 0.5 * (t[1:] + t[:-1]))])
        dev = np.linalg.norm(mid - 0.5 * (pts[1:] + pts[:-1]), axis=1)
        if dev.max(initial=0.0) <= tolerance or n + 1 >= max_points:
            return pts
        n *= 2


def _sample_surface(srf, samples: int):
    """Vertices and triangles of a surface evaluated on a samples x samples grid of its domain."""
    du, dv = srf.Domain(0), srf.Domain(1)
    us = np.linspace(du.T0, du.T1, samples)
    vs = np.linspace(dv.T0, dv.T1, samples)
    V = np.array([[p.X, p.Y, p.Z] for u in us for p in (srf.PointAt(float(u), float(v)) for v in vs)],
                 dtype=np.float64)
    idx = np.arange(samples * samples).reshape(samples, samples)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _rhino_mesh(mesh):
    n = len(mesh.Vertices)
    V = np.array([[p.X, p.Y, p.Z] for p in (mesh.Vertices[k] for k in range(n))], dtype=np.float64)
    tris = []
    for k in range(len(mesh.Faces)):
        a, b, c, d = mesh.Faces[k]
        tris.append((a, b, c))
        if c != d:
            tris.append((a, c, d))
    return V, np.array(tris, dtype=np.int64).reshape(-1, 3)


def import_rhino3dm():
    try:
        import rhino3dm
    except ImportError:
        raise NodeError("import.rhino needs the rhino3dm package: install hyparflow's 'rhino' extra "
                        "(pip install 'hyparflow[rhino]')") from None
    return rhino3dm


class ImportRhino(Node):
    """Read a Rhino model (.3dm) as reference geometry: meshes, surfaces, curves and points.

    Meshes are read as they are; NURBS surfaces, breps (each face, untrimmed)
    and extrusions are evaluated on a ``samples`` x ``samples`` grid of their
    parameter domain (rhino3dm cannot mesh a brep itself) -- all of them joined
    into output ``mesh`` (role: target). Curves become polylines whose chords
    stay within ``tolerance`` of the curve; points and point clouds become
    output ``points``. ``layer`` and ``name`` filter the objects (case-insensitive
    globs such as ``roof*``; empty: all); a layer matches by its name or full path.
    """

    type_id = "import.rhino"
    title = "Import Rhino"
    params = (
        Param("path", "path", "", doc="file, relative to the graph's folder: .3dm"),
        Param("layer", "str", "", doc="only objects on this layer (glob, empty: all)"),
        Param("name", "str", "", doc="only objects of this name (glob, empty: all)"),
        Param("tolerance", "float", 0.01, min=1e-9, unit="model units", doc="largest chord deviation of a curve"),
        Param("samples", "int", 48, min=2, max=1000, doc="grid points per direction on a surface"),
    )
    outputs = (
        Out("mesh", MESH, doc="meshes and sampled surfaces, joined (role: target)"),
        Out("curves", POLYLINES, doc="the curves as polylines"),
        Out("points", POINTS, doc="points and point clouds"),
        Out("count", INT, doc="objects read"),
    )

    def compute(self, ctx, *, path, layer, name, tolerance, samples):
        if not path:
            ctx.warn("param 'path': no file chosen yet")
            return {"mesh": None, "curves": [], "points": np.zeros((0, 3)), "count": 0}
        if Path(path).suffix.lower() != ".3dm":
            raise ParamError(f"param 'path': import.rhino reads .3dm; {path!r} is not one")
        target = _input_file(ctx, path)
        rhino3dm = import_rhino3dm()
        model = rhino3dm.File3dm.Read(str(target))
        if model is None:
            raise NodeError(f"param 'path': {path!r} is not a readable .3dm file (corrupt, or not a Rhino model)")
        layers = {}
        for k in range(len(model.Layers)):
            lay = model.Layers[k]
            layers[k] = (lay.Name or "", getattr(lay, "FullPath", "") or lay.Name or "")
        verts, tris, curves, points = [], [], [], []
        offset = 0
        count = 0
        ctx.check_size(samples * samples, "surface sampling")
        for obj in model.Objects:
            ctx.check_cancelled()
            attrs = obj.Attributes
            lname, lpath = layers.get(attrs.LayerIndex, ("", ""))
            if layer and not (_match(layer, lname) or _match(layer, lpath)):
                continue
            if name and not _match(name, attrs.Name or ""):
                continue
            geo = obj.Geometry
            kind = type(geo).__name__
            if kind == "Mesh":
                V, T = _rhino_mesh(geo)
            elif kind in ("NurbsSurface", "Surface", "PlaneSurface", "RevSurface", "SumSurface"):
                V, T = _sample_surface(geo, samples)
            elif kind in ("Brep", "Extrusion"):
                brep = geo.ToBrep() if kind == "Extrusion" else geo
                parts = [_sample_surface(brep.Faces[k], samples) for k in range(len(brep.Faces))]
                if not parts:
                    continue
                V = np.concatenate([p[0] for p in parts])
                T = np.concatenate([p[1] + sum(len(q[0]) for q in parts[:k]) for k, p in enumerate(parts)])
            elif isinstance(geo, rhino3dm.Curve):
                curves.append(_sample_curve(geo, tolerance))
                count += 1
                continue
            elif kind == "Point":
                p = geo.Location
                points.append([[p.X, p.Y, p.Z]])
                count += 1
                continue
            elif kind == "PointCloud":
                points.append([[p.X, p.Y, p.Z] for p in geo.GetPoints()])
                count += 1
                continue
            else:
                ctx.warn(f"import.rhino: skipped a {kind} (object {attrs.Name or attrs.Id})")
                continue
            verts.append(V)
            tris.append(T + offset)
            offset += len(V)
            count += 1
        if count == 0:
            what = f" on layer {layer!r}" if layer else ""
            what += f" named {name!r}" if name else ""
            raise NodeError(f"param 'path': {path!r} has no meshes, surfaces, curves or points{what}")
        if verts:
            mesh = _check_mesh("path", path, np.concatenate(verts), np.concatenate(tris), ctx)
        else:
            mesh = None
        pts = np.array([q for p in points for q in p], dtype=np.float64).reshape(-1, 3)
        for k, c in enumerate(curves):
            if not np.isfinite(c).all():
                raise NodeError(f"param 'path': {path!r}: curve {k} has non-finite points")
        if mesh is None:
            ctx.warn(f"import.rhino: {path!r} has no meshes or surfaces" + (f" on layer {layer!r}" if layer else ""))
        return {"mesh": mesh, "curves": curves, "points": pts, "count": count}

