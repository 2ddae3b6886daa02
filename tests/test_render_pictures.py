"""Pictures: a scene gives the same picture whatever was rendered before; a fine grid is drawn as its sub-grid."""
from __future__ import annotations

import numpy as np

from nodes import render
from nodes.geometry import bilinear_mesh, lelievre, thomsen_type1
from nodes.types import Mesh


def test_the_same_scene_twice_is_the_same_picture():
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))
    a = render.render_image(net=f, width=160, height=120)
    render.render_image(net=lelievre(thomsen_type1(0.5, u_count=5, v_count=7)), width=90, height=70,
                        background="dark", view="top")
    b = render.render_image(net=f, width=160, height=120)
    assert np.array_equal(a, b)


def test_a_grid_finer_than_the_picture_is_drawn_as_its_sub_grid(monkeypatch):
    f = lelievre(thomsen_type1(0.6, u_count=17, v_count=17))
    v, t, n = bilinear_mesh(f, 8)
    mesh = Mesh(v, t, n, grid_shape=(129, 129), scalars={"z": v[:, 2]})
    sub = render.picture_mesh(mesh, 60, 40)
    rows = np.r_[np.arange(0, 129, 3), 128]  # every third row and column (128 / 60 -> 3) and the last: 44
    assert sub.grid_shape == (44, 44) and len(sub.triangles) == 2 * 43 * 43
    assert np.array_equal(sub.vertices.reshape(44, 44, 3), v.reshape(129, 129, 3)[np.ix_(rows, rows)])
    assert np.array_equal(sub.scalars["z"], sub.vertices[:, 2]) and sub.normals.shape == sub.vertices.shape
    assert render.picture_mesh(mesh, 200, 100) is mesh  # not finer than the picture: drawn as it is
    drawn = render.render_image(mesh=mesh, width=60, height=40)
    monkeypatch.setattr(render, "picture_mesh", lambda m, w, h: m)
    full = render.render_image(mesh=mesh, width=60, height=40)
    assert np.abs(drawn.astype(int) - full).max() <= 24 and np.abs(drawn.astype(int) - full).mean() < 1.0
