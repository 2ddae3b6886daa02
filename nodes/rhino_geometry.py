"""Rhino geometry (rhino3dm objects) as the library's arrays: meshes read, surfaces and breps sampled on grids.

rhino3dm cannot mesh a brep, so a surface (a NURBS surface, a brep's faces, an
extrusion's) is evaluated on a grid of its parameter domain: a fixed
``samples`` x ``samples`` grid (:func:`sample_surface`, ``import.rhino``), or a
grid refined until it lies within a tolerance of the surface
(:func:`sample_surface_within`, geometry coming in through ``hyparflow serve``).
Brep faces are taken untrimmed (their whole underlying surface). Used by
:mod:`nodes.imports` and :mod:`nodes.hops`; numpy only, the rhino3dm objects are
passed in.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SURFACE_KINDS", "BREP_KINDS", "mesh_arrays", "sample_surface", "sample_surface_within",
           "surfaces_of", "join_meshes"]

SURFACE_KINDS = frozenset(("NurbsSurface", "Surface", "PlaneSurface", "RevSurface", "SumSurface", "BrepFace"))
"""rhino3dm classes evaluated as one surface."""
BREP_KINDS = frozenset(("Brep", "Extrusion"))
"""rhino3dm classes evaluated face by face."""


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64, in double precision when the mesh has it, and triangles (T, 3) of a rhino3dm
    Mesh (each quad split along its diagonal a-c)."""
    verts = mesh.Vertices
    pts = verts.ToPoint3dArray() if hasattr(verts, "ToPoint3dArray") else [verts[k] for k in range(len(verts))]
    V = np.array([(p.X, p.Y, p.Z) for p in pts], dtype=np.float64).reshape(-1, 3)
    tris = []
    faces = mesh.Faces
    for k in range(len(faces)):
        a, b, c, d = faces[k]
        tris.append((a, b, c))
        if c != d:
            tris.append((a, c, d))
    return V, np.array(tris, dtype=np.int64).reshape(-1, 3)


def _grid(srf, us, vs) -> np.ndarray:
    """The surface's points at every (u, v) of ``us`` x ``vs``: (len(us), len(vs), 3)."""
    at = srf.PointAt
    vs = vs.tolist() if hasattr(vs, "tolist") else list(vs)
    flat = [c for u in (us.tolist() if hasattr(us, "tolist") else us) for v in vs for p in (at(u, v),)
            for c in (p.X, p.Y, p.Z)]
    return np.array(flat, dtype=np.float64).reshape(len(us), len(vs), 3)


def _triangles(rows: int, cols: int) -> np.ndarray:
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def sample_surface(srf, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a surface evaluated on a ``samples`` x ``samples`` grid of its domain."""
    du, dv = srf.Domain(0), srf.Domain(1)
    us = np.linspace(du.T0, du.T1, samples)
    vs = np.linspace(dv.T0, dv.T1, samples)
    return _grid(srf, us, vs).reshape(-1, 3), _triangles(samples, samples)


def _start(srf, direction: int) -> np.ndarray:
    """The first parameters of one direction: each knot span cut into 2 x degree pieces (so every kink is a
    grid line)."""
    dom = srf.Domain(direction)
    t0, t1 = float(dom.T0), float(dom.T1)
    try:
        knots = [float(k) for k in srf.GetSpanVector(direction)]
        degree = int(srf.Degree(direction))
    except Exception:  # a surface without a span vector: its domain, in four pieces
        knots, degree = [t0, t1], 2
    knots = sorted({k for k in knots if t0 <= k <= t1} | {t0, t1})
    pieces = max(2, 2 * degree)
    out = [np.linspace(a, b, pieces + 1)[:-1] for a, b in zip(knots[:-1], knots[1:])]
    return np.concatenate(out + [np.array([t1])])


def _midpoints(ts: np.ndarray) -> np.ndarray:
    return 0.5 * (ts[:-1] + ts[1:])


def _merge(ts: np.ndarray, mids: np.ndarray) -> np.ndarray:
    out = np.empty(len(ts) + len(mids))
    out[0::2], out[1::2] = ts, mids
    return out


def sample_surface_within(srf, tolerance: float, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a surface on a grid whose cells lie within ``tolerance`` of it.

    The grid starts with every knot span cut into 2 x degree pieces each way;
    the surface is evaluated at the midpoints of the grid's edges and cells,
    and a direction whose midpoints lie farther than ``tolerance`` from the
    grid's straight edges (or its cells' centres from the average of their
    corners) is halved, until none does (the midpoints evaluated become grid
    points: nothing is evaluated twice). More than ``max_points`` grid points
    is a ValueError naming the tolerance.
    """
    us, vs = _start(srf, 0), _start(srf, 1)
    P = _grid(srf, us, vs)
    while True:
        if len(us) * len(vs) > max_points:
            raise ValueError(f"sampling the surface to the tolerance {tolerance:g} takes more than "
                             f"{max_points:,} points")
        mu, mv = _midpoints(us), _midpoints(vs)
        Pu, Pv, Pc = _grid(srf, mu, vs), _grid(srf, us, mv), _grid(srf, mu, mv)
        dev_u = np.linalg.norm(Pu - 0.5 * (P[:-1] + P[1:]), axis=-1).max()
        dev_v = np.linalg.norm(Pv - 0.5 * (P[:, :-1] + P[:, 1:]), axis=-1).max()
        dev_c = np.linalg.norm(Pc - 0.25 * (P[:-1, :-1] + P[1:, :-1] + P[:-1, 1:] + P[1:, 1:]), axis=-1).max()
        if not np.isfinite([dev_u, dev_v, dev_c]).all():
            raise ValueError("the surface has non-finite points")
        split_u = dev_u > tolerance or (dev_c > tolerance and dev_u >= dev_v)
        split_v = dev_v > tolerance or (dev_c > tolerance and dev_v > dev_u)
        if not (split_u or split_v):
            return P.reshape(-1, 3), _triangles(len(us), len(vs))
        if split_u and split_v:
            Q = np.empty((2 * len(us) - 1, 2 * len(vs) - 1, 3))
            Q[0::2, 0::2], Q[1::2, 0::2], Q[0::2, 1::2], Q[1::2, 1::2] = P, Pu, Pv, Pc
            us, vs = _merge(us, mu), _merge(vs, mv)
        elif split_u:
            Q = np.empty((2 * len(us) - 1, len(vs), 3))
            Q[0::2], Q[1::2] = P, Pu
            us = _merge(us, mu)
        else:
            Q = np.empty((len(us), 2 * len(vs) - 1, 3))
            Q[:, 0::2], Q[:, 1::2] = P, Pv
            vs = _merge(vs, mv)
        P = Q


def surfaces_of(geo) -> list | None:
    """The surfaces of a rhino3dm object: itself for a surface, the faces of a brep or an extrusion; None for
    anything else."""
    kind = type(geo).__name__
    if kind in SURFACE_KINDS:
        return [geo]
    if kind in BREP_KINDS:
        brep = geo.ToBrep() if kind == "Extrusion" else geo
        if brep is None:
            return []
        return [brep.Faces[k] for k in range(len(brep.Faces))]
    return None


def join_meshes(parts) -> tuple[np.ndarray, np.ndarray]:
    """One (vertices, triangles) of several, the triangles renumbered."""
    parts = list(parts)
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    offsets = np.cumsum([0] + [len(V) for V, _ in parts[:-1]])
    return (np.concatenate([V for V, _ in parts]),
            np.concatenate([T + off for (_, T), off in zip(parts, offsets)]))
