"""Discrete Lelievre nets converge to the smooth affine minimal surfaces with order h^2.

For a smooth co-normal field n(u, v) the smooth Lelievre equations are
f_u = n x n_u, f_v = n_v x n.  The discrete step n_ij x n_{i+1,j} equals
h n x n_u + h^2/2 n x n_uu + h^3/6 n x n_uuu + ..., while the smooth increment
is h n x n_u + h^2/2 n x n_uu + h^3/6 (n_u x n_uu + n x n_uuu) + ...: the local
error h^3/6 n_u x n_uu sums to a global O(h^2), with f_ij matched to f(u_i, v_j)
at the same parameters (no shift) once the integration constant is fixed at
f_00.  Halving h must divide the error by 4.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from nodes.geometry import (
    enneper,
    enneper_surface,
    lelievre,
    ruling_angles,
    thomsen_type1,
    thomsen_type1_surface,
)

CASES = {
    "thomsen_0.6": (lambda r, k: thomsen_type1(0.6, r, r, k, k), lambda U, V: thomsen_type1_surface(0.6, U, V)),
    "thomsen_1.2": (lambda r, k: thomsen_type1(1.2, r, r, k, k), lambda U, V: thomsen_type1_surface(1.2, U, V)),
    "enneper": (lambda r, k: enneper(r, r, k, k), enneper_surface),
}


def error(case, k, rng=(-1.0, 1.0)):
    make, smooth = CASES[case]
    f = lelievre(make(rng, k))
    t = np.linspace(*rng, k)
    F = smooth(*np.meshgrid(t, t, indexing="ij"))
    return np.abs((f - f[0, 0]) - (F - F[0, 0])).max()


@pytest.mark.parametrize("case", sorted(CASES))
def test_lelievre_net_converges_with_order_h_squared(case):
    e = [error(case, k) for k in (11, 21, 41)]  # h, h/2, h/4
    assert e[2] < 5e-3
    r1, r2 = e[0] / e[1], e[1] / e[2]
    assert 3.6 < r1 < 4.4 and 3.8 < r2 < 4.2, (e, r1, r2)


def _thomsen_normals(alpha, u, v):
    """The smooth co-normal field n(u, v) of eq. 6 (s = sin alpha, c = cos alpha)."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([np.sin(u), np.sinh(v), -(np.cos(u) + s * np.cosh(v)) / c])


def test_smooth_surfaces_satisfy_the_lelievre_equations():
    # finite-difference check of f_u = n x n_u, f_v = n_v x n for the closed forms
    h = 1e-5
    u, v = 0.3, -0.4
    for alpha in (0.6, 1.2):
        n = functools.partial(_thomsen_normals, alpha)
        f = functools.partial(thomsen_type1_surface, alpha)
        nu = (n(u + h, v) - n(u - h, v)) / (2 * h)
        nv = (n(u, v + h) - n(u, v - h)) / (2 * h)
        assert np.allclose((f(u + h, v) - f(u - h, v)) / (2 * h), np.cross(n(u, v), nu), atol=1e-8)
        assert np.allclose((f(u, v + h) - f(u, v - h)) / (2 * h), np.cross(nv, n(u, v)), atol=1e-8)

    def ne(u, v):
        return np.array([u, v, u * u + v * v - 0.25])

    nu, nv = np.array([1.0, 0.0, 2 * u]), np.array([0.0, 1.0, 2 * v])
    fe = enneper_surface
    assert np.allclose((fe(u + h, v) - fe(u - h, v)) / (2 * h), np.cross(ne(u, v), nu), atol=1e-8)
    assert np.allclose((fe(u, v + h) - fe(u, v - h)) / (2 * h), np.cross(nv, ne(u, v)), atol=1e-8)


def test_thomsen_rulings_become_orthogonal():
    # Thomsen surfaces are Euclidean minimal: the asymptotic lines are orthogonal.
    # The corner angles of the patches are one-sided differences: order h.
    dev = []
    for k in (9, 17, 33):
        a = ruling_angles(lelievre(thomsen_type1(0.6, (-1, 1), (-1, 1), k, k)))
        dev.append(np.abs(a - np.pi / 2).max())
    assert 1.8 < dev[0] / dev[1] < 2.2 and 1.8 < dev[1] / dev[2] < 2.2, dev
