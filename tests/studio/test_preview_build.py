"""A decimated grid mesh's preview checks what it draws, and updates the shown dataset in place."""
from __future__ import annotations

import numpy as np

from gui.visuals import preview_visuals, update_dataset
from nodes.geometry.lelievre import lelievre_net
from nodes.geometry.surface import bilinear_mesh
from nodes.geometry.translational import thomsen_type1
from nodes.types import Mesh


def _mesh(alpha=0.6, m=20, k=4):
    f = lelievre_net(thomsen_type1(alpha, (-1.2, 1.2), (-0.8, 0.8), m, m))
    v, t, n = bilinear_mesh(f, k)
    side = (m - 1) * k + 1
    return Mesh(v, t, n, grid_shape=(side, side))


def test_a_decimated_grid_draws_its_grid_and_checks_its_points():
    mesh = _mesh()
    (vis,), problems = preview_visuals({"mesh": mesh}, 2_000)
    assert not problems and len(vis.points) <= 2_000 and "vertex grid" in vis.note
    # the grid's own triangulation is drawn, not the mesh's triangles
    broken = Mesh(mesh.vertices, np.full_like(mesh.triangles, 10**6), mesh.normals, grid_shape=mesh.grid_shape)
    (same,), problems = preview_visuals({"mesh": broken}, 2_000)
    assert not problems and np.array_equal(same.points, vis.points)
    # ... but drawn whole, its triangles must index its vertices
    _, problems = preview_visuals({"mesh": broken}, 10**7)
    assert problems and "indexes outside" in problems[0]
    # a point that is not finite is refused, wherever it is (here off the drawn grid)
    bad = mesh.vertices.copy()
    bad[1, 2] = np.inf
    _, problems = preview_visuals({"mesh": Mesh(bad, mesh.triangles, mesh.normals, grid_shape=mesh.grid_shape)},
                                  2_000)
    assert problems and "is not finite" in problems[0]
    # huge but finite points (their sum overflows) are drawn
    huge = Mesh(mesh.vertices * 1e306, mesh.triangles, mesh.normals, grid_shape=mesh.grid_shape)
    _, problems = preview_visuals({"mesh": huge}, 2_000)
    assert not problems


def test_the_next_frame_updates_the_shown_dataset_in_place():
    (vis,), _ = preview_visuals({"mesh": _mesh(0.6)}, 2_000)
    shown = vis.dataset
    buffer = shown.GetPoints().GetData()
    (nxt,), _ = preview_visuals({"mesh": _mesh(0.7)}, 2_000)
    assert update_dataset(shown, nxt)
    assert shown.GetPoints().GetData() is buffer
    assert np.array_equal(np.asarray(shown.points), nxt.points)
    assert np.array_equal(np.asarray(shown.point_data["Normals"]), nxt.point_arrays["Normals"])
    # another grid size is not the same topology: refused, the dataset untouched
    (other,), _ = preview_visuals({"mesh": _mesh(0.8)}, 500)
    before = np.array(shown.points)
    assert not update_dataset(shown, other)
    assert np.array_equal(np.asarray(shown.points), before)
