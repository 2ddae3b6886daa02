"""Property-based checks of the constructions of sec. 3-4 over random generators, by the theorems they rest on.

Every net must be an A-net (planar vertex stars), have conoidal strips and join C^1
(tangent-plane angle <= 1e-9 rad) where it is well conditioned, and keep what the
construction promised.  Hypothesis with modest max_examples.
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nodes import geometry as g
from nodes.geometry import RegularityError

SETTINGS = settings(max_examples=20, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
C1 = 1e-9
SMOOTH = 1e-10
small = st.floats(-0.3, 0.3, allow_nan=False)


def well_conditioned(f) -> bool:
    ang = g.ruling_angles(f)
    size = float(np.ptp(np.asarray(f).reshape(-1, 3), axis=0).max())
    return bool(np.minimum(ang, np.pi - ang).min() > 0.05) and 1e-3 < size < 1e3


def assert_c1(f):
    s = g.smoothness(f)
    assert s["star_planarity"] <= SMOOTH and s["conoidal"] <= SMOOTH and s["c1_angle"] <= C1, s


def diag(a):
    return np.array([a[i, i] for i in range(min(a.shape[:2]))])


def twist_vectors(f):
    return f[:-1, :-1] - f[1:, :-1] - f[:-1, 1:] + f[1:, 1:]


# ------------------------------------------------------------------ sec. 3.2 diagonal strips


@SETTINGS
@given(
    radius=st.floats(1.0, 3.0), pitch=st.floats(0.1, 0.6), wobble=small, N=st.integers(4, 8),
    normal_offset=st.floats(-0.2, 0.2), axis_offset=st.floats(-0.1, 0.1),
)
def test_diagonal_strips_of_random_space_curves(radius, pitch, wobble, N, normal_offset, axis_offset):
    t = np.linspace(0.0, 1.2, N)
    curve = np.stack([radius * np.cos(t), radius * np.sin(t) + wobble * t**2, pitch * t], axis=1)
    try:
        net = g.diagonal_strip(curve, normal_offset, axis_offset)
    except RegularityError:
        assume(False)  # singular edges for this design: refused by name, tested elsewhere
    f, P = net.points, net.conormals.points
    assert np.abs(diag(f) - curve).max() < 1e-12 * (1 + np.abs(curve).max())  # the diagonal is reproduced
    nd = diag(P)
    assert np.abs(np.einsum("ik,ik->i", nd[:-1] + nd[1:], np.diff(curve, axis=0))).max() < 1e-10  # eq. 8
    d = f - g.lelievre(net.conormals)
    assert np.abs(d - d[0, 0]).max() < 1e-10 * (1 + np.abs(f).max())  # f is the Lelievre net of n (eq. 5)
    assert g.star_planarity(f).max() <= SMOOTH
    assume(well_conditioned(f))
    assert_c1(f)


# ------------------------------------------------------------------ sec. 3.1 Björling and 3.3 zigzag, C^1


def random_conormals(p, q, r, t, shift, N):
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, p * s**2, s**2 - 0.25 + q * s**3], 1) + 0.1 * np.array(shift)
    v = np.stack([r * s, s, s**2 + t * s**3], 1)
    return g.TranslationalNet(u, v)


@SETTINGS
@given(small, small, small, small, st.tuples(small, small, small), st.integers(3, 7))
def test_bjorling_nets_are_c1_and_meet_their_axes(p, q, r, t, shift, N):
    n = random_conormals(p, q, r, t, shift, N)
    assume(len(g.singular_faces(n)) == 0)
    f, P = g.lelievre(n), n.points
    a = diag(g.affine_normals(f, n))
    try:
        net = g.bjorling(diag(f), a, first_normal=P[0, 0] + [0.002, 0.0, 0.0])
    except RegularityError:
        assume(False)
    h = net.points
    assert np.abs(diag(h) - diag(f)).max() < 1e-10 * (1 + np.abs(f).max())
    got = diag(g.affine_normals(net, net.conormals))
    assert np.abs(got - a).max() < 1e-7 * np.abs(a).max()  # the given axes, with the eq. 9 length
    assume(well_conditioned(h))
    assert_c1(h)


@SETTINGS
@given(small, small, small, small, st.tuples(small, small, small), st.integers(3, 7), st.floats(0.8, 1.25))
def test_zigzag_nets_are_c1_and_contain_the_polygon(p, q, r, t, shift, N, factor):
    n = random_conormals(p, q, r, t, shift, N)
    assume(len(g.singular_faces(n)) == 0)
    f, P = g.lelievre(n), n.points
    z = np.array([f[k // 2, k // 2 + k % 2] for k in range(2 * N - 1)])
    rho = np.linalg.norm(f[1, 0] - f[0, 1]) / np.linalg.norm(f[1, 1] - f[0, 0])
    try:
        net = g.zigzag_net(z, P[0, 0], P[-1, -1], factor * rho)
    except RegularityError:
        assume(False)
    h = net.points
    zigzag = np.array([h[k // 2, k // 2 + k % 2] for k in range(2 * N - 1)])  # f_00, f_01, f_11, ...
    assert np.abs(zigzag - z).max() < 1e-10 * (1 + np.abs(z).max())
    assume(well_conditioned(h))
    assert_c1(h)


# ------------------------------------------------------------------ sec. 3.4 refinement


@SETTINGS
@given(small, small, small, small, st.tuples(small, small, small), st.integers(3, 5), st.integers(1, 2))
def test_refinement_of_random_nets(p, q, r, t, shift, M, levels):
    n = random_conormals(p, q, r, t, shift, M)
    assume(len(g.singular_faces(n)) == 0)
    coarse = g.lelievre_net(n)
    fine = g.refine(coarse, levels)
    K = 2**levels
    assert fine.shape == ((M - 1) * K + 1, (M - 1) * K + 1)
    assert np.abs(fine.conormals.points[::K, ::K] - n.points).max() < 1e-14  # interpolatory on n
    assert g.star_planarity(fine).max() <= SMOOTH
    c = g.corner_points(coarse)
    fit = g.refine(coarse, levels, corners=c)
    assert np.abs(g.corner_points(fit) - c).max() < 1e-10
    assume(well_conditioned(fine.points) and well_conditioned(fit.points))
    assert_c1(fine)
    assert_c1(fit)


# ------------------------------------------------------------------ sec. 4 vertical axes, Clifford sweep


@SETTINGS
@given(
    bend=st.floats(-0.5, 0.5), K=st.integers(2, 6),
    steps=st.lists(st.tuples(st.floats(-0.2, 0.2), st.floats(0.3, 0.8)), min_size=1, max_size=5),
    tau=st.one_of(st.floats(0.2, 3.0), st.floats(-3.0, -0.2)),
)
def test_clifford_sweeps_of_random_generators(bend, K, steps, tau):
    s = np.linspace(0.0, 1.0, K)
    gen = np.stack([s, bend * s**2], 1)
    try:
        net = g.clifford_sweep(gen, steps, tau)
    except g.DegenerateError:
        assume(False)  # a step parallel to a generator edge: no patch
    f = net.points
    tw = twist_vectors(f)
    assert np.abs(tw[..., :2]).max() <= 1e-12 * np.abs(tw[..., 2]).min()  # every axis vertical
    t1, t2 = g.isotropic_torsion(net)
    assert np.abs(t1 - abs(tau)).max() < 1e-8 * abs(tau) and np.abs(t2 + abs(tau)).max() < 1e-8 * abs(tau)  # eq. 19
    assert np.abs(g.relative_curvature(net) + tau**2).max() < 1e-8 * tau**2  # K = -tau^2
    polys = [f[:, j] for j in range(f.shape[1])] if tau > 0 else [f[i] for i in range(f.shape[0])]
    eps = 1 if tau > 0 else -1
    assert np.allclose(polys[0][:, :2], gen)
    for k, (a, b) in enumerate(steps):  # Theorem 12: Clifford translates of each other
        x, y = polys[k], polys[k + 1]
        c = y[0, 2] - x[0, 2] - eps * abs(tau) * (b * x[0, 0] - a * x[0, 1])
        assert np.abs(g.clifford_translation(x, a, b, c, eps, tau=abs(tau)) - y).max() < 1e-10 * (1 + np.abs(y).max())
    assume(well_conditioned(f))
    assert_c1(f)


@SETTINGS
@given(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.integers(3, 6), st.integers(3, 6),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(0.2, 2.0))
def test_vertical_axis_nets_are_c1(a, b, M, N, h3, twist):
    s, t = np.linspace(0, 1, M), np.linspace(0, 1, N)
    tu, tv = np.stack([s, a * s**2], 1), np.stack([b * t**2, t], 1)
    du, dv = tu[-1] - tu[0], tv[-1] - tv[0]
    sign = np.sign(du[0] * dv[1] - du[1] * dv[0])
    h = np.array([h3[0], h3[1], h3[1] + h3[2] - h3[0] + sign * twist, h3[2]])  # f_00, f_M0, f_MN, f_0N
    net = g.vertical_axis_net(tu, tv, h)
    assert np.abs(g.corner_points(net)[:, 2] - h).max() < 1e-9 * (1 + np.abs(h).max())
    tw = twist_vectors(net.points)
    assert np.abs(tw[..., :2]).max() <= 1e-12 * np.abs(tw[..., 2]).min()
    assume(well_conditioned(net.points))
    assert_c1(net)


# ------------------------------------------------------------------ negative controls for the properties


@SETTINGS
@given(small, small, small, small, st.tuples(small, small, small), st.integers(4, 6),
       st.integers(1, 2), st.integers(1, 2), st.sampled_from([0, 1, 2]))
def test_a_moved_interior_vertex_always_fails(p, q, r, t, shift, N, i, j, axis):
    n = random_conormals(p, q, r, t, shift, N)
    f = g.lelievre(n).copy()
    size = float(np.ptp(f.reshape(-1, 3), axis=0).max())
    f[i, j, axis] += 1e-3 * size
    s = g.smoothness(f)
    assert s["star_planarity"] > 1e-6 or s["c1_angle"] > 1e-6, s
