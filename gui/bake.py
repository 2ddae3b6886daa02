"""Bake: the geometry of some nodes, as it is now, into one Rhino model (.3dm). No Qt.

What each value becomes (one layer per node, named by its nickname or id):

=====================  ===========================================================
value                  Rhino objects
=====================  ===========================================================
a net (any kind)       one exact degree-(1, 1) NURBS surface per patch (``patch i,j``)
                       and the net polylines (``row i``, ``column j``); a net of
                       more than :data:`MAX_PATCH_SURFACES` patches: one joined
                       mesh of its quads instead
``Mesh``               a mesh (with its normals)
``Lines``              line curves
``(K, 3)`` polyline    a polyline curve
``Glyphs``             line curves from each origin along its direction
=====================  ===========================================================

Values that are not geometry (numbers, tables, fields) are skipped and listed.
The file is written next to its target and renamed over it, so a failed bake
never leaves half a model.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.types import Glyphs, Lines, Mesh

__all__ = ["bake_3dm", "BakeReport", "MAX_PATCH_SURFACES", "MAX_OBJECTS"]

#: a net with more patches than this is baked as one joined mesh (Rhino slows down with millions of surfaces)
MAX_PATCH_SURFACES = 40_000
#: at most this many objects in one bake (refused up front, by name, beyond)
MAX_OBJECTS = 2_000_000


@dataclass
class BakeReport:
    """What a bake wrote: objects per layer, and what it left out and why."""

    path: Path
    layers: dict = field(default_factory=dict)     # layer -> number of objects
    skipped: list = field(default_factory=list)    # "node.port: why"

    @property
    def objects(self) -> int:
        return sum(self.layers.values())


def _net_points(value) -> np.ndarray | None:
    if isinstance(value, (AffineMinimalNet, TranslationalNet)):
        return np.asarray(value.points, dtype=np.float64)
    if isinstance(value, np.ndarray) and value.ndim == 3 and value.shape[-1] == 3 and value.dtype.kind in "fiu":
        return np.asarray(value, dtype=np.float64)
    return None


def _count(value) -> int:
    """Objects a value would become (the estimate made before anything is built)."""
    f = _net_points(value)
    if f is not None:
        M, N = f.shape[:2]
        return (1 if (M - 1) * (N - 1) > MAX_PATCH_SURFACES else (M - 1) * (N - 1)) + M + N
    if isinstance(value, Mesh):
        return 1
    if isinstance(value, Lines):
        return int(np.asarray(value.segments).reshape(-1, 2, 3).shape[0])
    if isinstance(value, Glyphs):
        return len(value.origins)
    if isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[-1] == 3:
        return 1
    return 0


def bake_3dm(items, path, *, title: str = "", check=None) -> BakeReport:
    """Write ``items`` — ``(layer name, {port: value})`` per node — as one .3dm model at ``path``.

    ``check()`` is called now and then (a caller may raise from it to stop).
    Raises ValueError naming the node and the count when the model would hold
    more than :data:`MAX_OBJECTS` objects, and OSError when the file cannot be written.
    """
    import rhino3dm

    from nodes.writers.rhino import bilinear_nurbs, set_3dm_properties

    path = Path(path)
    if path.suffix.lower() != ".3dm":
        raise ValueError(f"bake: expected a .3dm file name, got {str(path)!r}")
    total = 0
    for layer, values in items:
        for port, value in values.items():
            total += _count(value)
            if total > MAX_OBJECTS:
                raise ValueError(f"bake: {layer}.{port} would bring the model to more than {MAX_OBJECTS:,} objects; "
                                 "bake fewer nodes, or export the net with export.rhino (panels='mesh')")
    report = BakeReport(path)
    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = rhino3dm.UnitSystem.Meters
    model.Settings.ModelAbsoluteTolerance = 1e-4
    model.ApplicationName = "hyparflow"
    model.ApplicationDetails = title or "baked from hyparflow studio"
    P = rhino3dm.Point3d

    def add(layer_index: int, layer: str, name: str, geometry, kind: str) -> None:
        attrs = rhino3dm.ObjectAttributes()
        attrs.LayerIndex = layer_index
        attrs.Name = name
        {"surface": model.Objects.AddSurface, "curve": model.Objects.AddCurve,
         "mesh": model.Objects.AddMesh}[kind](geometry, attrs)
        report.layers[layer] = report.layers.get(layer, 0) + 1

    def mesh_of(vertices, faces, normals=None):
        mesh = rhino3dm.Mesh()
        for x, y, z in np.asarray(vertices, dtype=np.float64).tolist():
            mesh.Vertices.Add(x, y, z)
        for face in np.asarray(faces).tolist():
            mesh.Faces.AddFace(*face)
        if normals is not None:
            for x, y, z in np.asarray(normals, dtype=np.float64).tolist():
                mesh.Normals.Add(x, y, z)
        else:
            mesh.Normals.ComputeNormals()
        return mesh

    for k, (layer, values) in enumerate(items):
        palette = ((226, 207, 174, 255), (61, 143, 224, 255), (176, 124, 255, 255), (255, 159, 67, 255))
        layer_index = model.Layers.AddLayer(layer, palette[k % len(palette)])
        for port, value in values.items():
            if check is not None:
                check()
            f = _net_points(value)
            if f is not None:
                M, N = f.shape[:2]
                if not np.isfinite(f).all():
                    report.skipped.append(f"{layer}.{port}: the net has points that are not finite")
                    continue
                if (M - 1) * (N - 1) > MAX_PATCH_SURFACES:
                    idx = np.arange(M * N).reshape(M, N)
                    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
                    add(layer_index, layer, f"{port} panels", mesh_of(f.reshape(-1, 3), quads), "mesh")
                else:
                    rows = f.tolist()
                    for i in range(M - 1):
                        if check is not None:
                            check()
                        r0, r1 = rows[i], rows[i + 1]
                        for j in range(N - 1):
                            srf = bilinear_nurbs(rhino3dm, r0[j], r1[j], r0[j + 1], r1[j + 1])
                            add(layer_index, layer, f"{port} patch {i},{j}", srf, "surface")
                for i in range(M):
                    add(layer_index, layer, f"{port} row {i}", rhino3dm.PolylineCurve([P(*p) for p in f[i].tolist()]),
                        "curve")
                for j in range(N):
                    add(layer_index, layer, f"{port} column {j}",
                        rhino3dm.PolylineCurve([P(*p) for p in f[:, j].tolist()]), "curve")
            elif isinstance(value, Mesh):
                v = np.asarray(value.vertices, dtype=np.float64)
                if not np.isfinite(v).all():
                    report.skipped.append(f"{layer}.{port}: the mesh has vertices that are not finite")
                    continue
                add(layer_index, layer, port, mesh_of(v, value.triangles, value.normals), "mesh")
            elif isinstance(value, Lines):
                seg = np.asarray(value.segments, dtype=np.float64).reshape(-1, 2, 3)
                for s, (a, b) in enumerate(seg.tolist()):
                    add(layer_index, layer, f"{port} {value.name} {s}", rhino3dm.LineCurve(P(*a), P(*b)), "curve")
            elif isinstance(value, Glyphs):
                o = np.asarray(value.origins, dtype=np.float64)
                d = o + np.asarray(value.directions, dtype=np.float64)
                for s, (a, b) in enumerate(zip(o.tolist(), d.tolist())):
                    add(layer_index, layer, f"{port} {value.name} {s}", rhino3dm.LineCurve(P(*a), P(*b)), "curve")
            elif isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[-1] == 3 and len(value) >= 2:
                add(layer_index, layer, port,
                    rhino3dm.PolylineCurve([P(*p) for p in np.asarray(value, dtype=np.float64).tolist()]), "curve")
            else:
                report.skipped.append(f"{layer}.{port}: {type(value).__name__} is not geometry")
    if not report.objects:
        raise ValueError("bake: the selection has no geometry to bake"
                         + (f" ({'; '.join(report.skipped)})" if report.skipped else ""))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if not model.Write(str(tmp), 7):
            raise OSError(f"rhino3dm could not write {path}")
        set_3dm_properties(tmp, notes=title or None, file_name=str(path))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return report
