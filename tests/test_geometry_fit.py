"""Fitting affine minimal nets to targets (nodes.geometry.fit): Jacobian, recovery, certificates, warm starts, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes import geometry as g
from nodes.geometry import fit as F
from nodes.geometry._closest import TriangleSet, closest_on_triangles
from nodes.geometry.errors import GeometryError

LABELLINGS = [(slice(None), slice(None)), (slice(None, None, -1), slice(None)), (slice(None), slice(None, None, -1)),
              (slice(None, None, -1), slice(None, None, -1))]


def truth_net(seed: int, M: int, N: int, amp: float = 0.06) -> np.ndarray:
    """A random M x N affine minimal net near a hypar: the standard Lelievre hypar, a random rotation and
    stretch (co-normals mapped by sqrt(det A) A^-T), generators bent by random smooth (sine) curves."""
    rng = np.random.default_rng(seed)
    n_std, s, t = F._std_conormals(M, N)
    A = Rotation.from_rotvec(rng.normal(size=3) * 0.4).as_matrix() @ np.diag(rng.uniform(0.7, 1.4, 3))
    B = math.sqrt(np.linalg.det(A)) * np.linalg.inv(A).T

    def bend(x, ph):
        return np.stack([np.sin(1.3 * x + ph[0]) - np.sin(ph[0]), np.sin(2.1 * x + ph[1]) - np.sin(ph[1])], 1)

    u = n_std.u @ B.T + amp * bend(s, rng.uniform(0, 6, 2)) @ rng.normal(size=(2, 3))
    v = n_std.v @ B.T + amp * bend(t, rng.uniform(0, 6, 2)) @ rng.normal(size=(2, 3))
    return g.lelievre(g.TranslationalNet(u, v)) * 3.0 + np.array([5.0, 1.0, 2.0])


def error_modulo_labelling(f: np.ndarray, truth: np.ndarray) -> float:
    """Largest vertex distance, up to reversing i and/or j (the same net, labelled otherwise; eq. 5 keeps its orientation)."""
    return min(float(np.abs(f[lab] - truth).max()) for lab in LABELLINGS)


def target_of(net: np.ndarray, k: int = 8) -> F.FitTarget:
    V, T, _ = g.bilinear_mesh(net, k=k)
    return F.prepare_target(V, T)


def roof_z(x, y):
    """A saddle roof over 24 m x 18 m: a hypar z = -x y / 30 with a sag that vanishes on the border, and a wave.

    Negatively curved everywhere, straight edges, not affine minimal (the sag and the wave are not)."""
    return 6.0 - x * y / 30.0 + 0.8 * (1 - x * x / 144) * (1 - y * y / 81) + 0.15 * np.sin(x / 4) * (1 - y * y / 81)


def saddle_roof(nx: int = 49, ny: int = 37) -> F.FitTarget:
    x, y = np.meshgrid(np.linspace(-12, 12, nx), np.linspace(-9, 9, ny), indexing="ij")
    V = np.stack([x, y, roof_z(x, y)], axis=-1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return F.prepare_target(V.reshape(-1, 3), T)


# --------------------------------------------------------------------------- closest points


def test_closest_points_are_exact_against_brute_force():
    rng = np.random.default_rng(3)
    mesh = TriangleSet(*g.bilinear_mesh(truth_net(1, 6, 5), k=6)[:2])
    p = np.concatenate([rng.uniform(-4, 12, (150, 3)), mesh.vertices[rng.integers(0, len(mesh.vertices), 150)]
                        + rng.normal(0, 0.05, (150, 3))])
    q, t, d = mesh.closest(p)
    for r in range(len(p)):
        brute = closest_on_triangles(np.repeat(p[r:r + 1], len(mesh), 0), mesh.a, mesh.b, mesh.c)
        assert abs(np.linalg.norm(brute - p[r], axis=1).min() - d[r]) <= 1e-12
    assert np.allclose(np.linalg.norm(q - p, axis=1), d)


# --------------------------------------------------------------------------- the Jacobian


def _level(target, M, N, weights, handles, angle):
    (ba, bb), bs = F._border_data(target, "free", None, None, M, N)
    spec = F._Spec(target, M, N, weights, "free", (ba, bb), bs, handles,
                   math.cos(math.radians(angle)))
    return F._Level(spec, M, N)


def _fd(fun, x, eps=1e-6):
    J = np.zeros((len(fun(x)), len(x)))
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = eps
        J[:, k] = (fun(x + e) - fun(x - e)) / (2 * eps)
    return J


def test_analytic_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    M, N = 7, 6
    truth = truth_net(2, M, N)
    target = target_of(truth, 6)
    handles = np.array([[2, 3, *target.to_local(truth[2, 3] + 0.3)], [6, 0, *target.to_local(truth[6, 0])]])
    lvl = _level(target, M, N, F.FitWeights(fairness=1e-2, spacing=1e-1, ruling=1.0, star=1.0), handles, 75.0)
    n = g.conormals(truth)
    sc = 1 / math.sqrt(target.scale)
    for trial in range(1):  # random generators near the target
        nn = g.TranslationalNet(n.u * sc + 0.02 * rng.normal(size=(M, 3)), n.v * sc + 0.02 * rng.normal(size=(N, 3)))
        x = F._gauge(nn, target.to_local(truth[0, 0]) + 0.01 * rng.normal(size=3))
        r, J = lvl.residuals(x)
        Jfd = _fd(lambda y: lvl.residuals(y, jacobian=False)[0], x)
        assert np.abs(J - Jfd).max() <= 1e-6 * np.abs(J).max()
    # every group took part: surface, boundary, handles, fairness, ruling and star rows are nonzero
    r1, rows, vi, vj, y = lvl.data_terms(F._net(x, M, N))
    assert np.count_nonzero(r1) > 0.5 * len(r1)
    lvl2 = _level(target, M, N, F.FitWeights(surface=0, boundary=0, handles=0, fairness=0, ruling=1.0, star=0),
                  np.zeros((0, 5)), 75.0)
    assert np.count_nonzero(lvl2.residuals(x)[0]) > 0  # some ruling angles below 75 degrees: the hinge is active
    # star: a co-normal net close to singular activates the hinge, and its Jacobian is right too
    lvl3 = _level(target, M, N, F.FitWeights(surface=0, boundary=0, handles=0, fairness=0, ruling=0, star=1.0),
                  np.zeros((0, 5)), 0.0)
    u = rng.normal(size=(M, 3))
    v = rng.normal(size=(N, 3))
    x3 = F._pack(np.zeros(3), u, v - v[0])
    r3, J3 = lvl3.residuals(x3)
    assert np.count_nonzero(r3) > 0
    assert np.abs(J3 - _fd(lambda y: lvl3.residuals(y, jacobian=False)[0], x3)).max() <= 1e-6 * np.abs(J3).max()


def test_lelievre_jacobian_of_the_net_is_exact():
    """f = lelievre(n) is quadratic in the unknowns: central differences are exact up to rounding."""
    rng = np.random.default_rng(5)
    M, N = 5, 4
    x = rng.normal(size=3 * (M + N))
    E = 30
    rows = rng.integers(0, 10, E)
    vi, vj = rng.integers(0, M, E), rng.integers(0, N, E)
    y = rng.normal(size=(E, 3))

    def contracted(z):
        f = F._net(z, M, N)
        out = np.zeros(10)
        np.add.at(out, rows, np.einsum("ek,ek->e", y, f[vi, vj]))
        return out

    J = F._contract(x, M, N, rows, vi, vj, y, 10)
    assert np.abs(J - _fd(contracted, x, 1e-4)).max() <= 1e-9 * np.abs(J).max()


def test_affine_alignment_jacobian_matches_finite_differences():
    M, N = 6, 5
    truth = truth_net(3, M, N)
    target = target_of(truth, 4)
    lvl = _level(target, M, N, F.FitWeights(), np.zeros((0, 5)), 0.0)
    f0 = target.to_local(truth) * 1.05
    p = np.concatenate([np.eye(3).ravel(), np.zeros(3)]) + 0.01 * np.random.default_rng(0).normal(size=12)
    r, J = lvl.affine_residuals(p, f0)
    Jfd = _fd(lambda q: lvl.affine_residuals(q, f0, jacobian=False)[0], p)
    assert np.abs(J - Jfd).max() <= 1e-6 * np.abs(J).max()


# --------------------------------------------------------------------------- the theorems


@pytest.mark.parametrize("seed", [1, 4])
def test_recovers_an_affine_minimal_net_from_its_surface(seed):
    """The fit (regularisers off) finds, by itself, the net whose surface the target is (to <= 1e-6 of the diagonal).

    The target is the truth's bilinear surface triangulated with 8 x 8 cells per patch, so its vertices
    include the points the fit samples (vertices, edge midpoints, patch centres): the triangulation adds no
    chord error there. No part of the truth is given to the solver."""
    M, N = 9, 8
    truth = truth_net(seed, M, N)
    target = target_of(truth, 8)
    res = F.fit(target, M, N, weights=F.FitWeights(fairness=0.0, spacing=0.0), tolerance=1e-14, max_iterations=300)
    assert error_modulo_labelling(res.net.points, truth) <= 1e-6 * target.scale
    assert res.start == "cold" and res.converged
    hypar_error = error_modulo_labelling(res.hypar.points, truth)
    assert hypar_error > 1e-3 * target.scale  # the start was not the answer
    s = g.smoothness(res.net)
    assert max(s.values()) <= 1e-9
    assert len(g.singular_faces(res.net.conormals)) == 0
    # the result is its co-normals' Lelievre net (what refinement relies on)
    f = g.lelievre(res.net.conormals)
    assert np.abs(f - f[0, 0] + res.net.points[0, 0] - res.net.points).max() <= 1e-9 * target.scale


def test_a_target_that_is_not_affine_minimal():
    target = saddle_roof()
    res = F.fit(target, 13, 11)
    rep = res.report
    s = g.smoothness(res.net)
    assert max(s.values()) <= 1e-9  # stays smooth, whatever the target
    assert rep["fit"]["rms"] < 0.5 * rep["best_hypar"]["rms"]
    assert rep["kinked"]["rms"] < rep["fit"]["rms"]  # on the target at the vertices, but kinked:
    assert rep["kinked"]["kink_deg"] > 10 * max(rep["fit"]["kink_deg"], 1e-9)
    assert rep["kinked"]["kink_deg"] > 0.1
    assert res.deviation.shape == (13, 11) and np.isfinite(res.deviation).all()
    assert res.rms == pytest.approx(rep["fit"]["rms"]) and res.max >= res.rms
    assert rep["fit"]["coverage"] < 0.02 * target.scale  # the net reaches the target's border
    # negative control: the kinked patchwork (vertices on the target) fails the certificates
    assert max(g.smoothness(res.kinked).values()) > 1e-3


def test_plan_rectangle_and_boundary_curves():
    target = saddle_roof(25, 19)
    res = F.fit(target, 9, 7, boundary_mode="plan", plan=(-12, -9, 12, 9))
    f = res.net.points
    border = np.concatenate([f[0], f[-1], f[:, 0], f[:, -1]])[:, :2]
    gap = np.minimum.reduce([np.abs(border[:, 0] + 12), np.abs(border[:, 0] - 12), np.abs(border[:, 1] + 9),
                             np.abs(border[:, 1] - 9)])
    assert gap.max() < 0.05  # every boundary vertex on a side of the plan rectangle (m)
    sides = [((-12, -9), (12, -9)), ((12, -9), (12, 9)), ((12, 9), (-12, 9)), ((-12, 9), (-12, -9))]
    curves = []
    for (x0, y0), (x1, y1) in sides:
        t = np.linspace(0, 1, 25)
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        curves.append(np.stack([x, y, roof_z(x, y)], axis=1))
    res2 = F.fit(target, 9, 7, boundary_mode="curves", boundary=curves)
    assert max(g.smoothness(res2.net).values()) <= 1e-9
    assert res2.rms < res2.report["best_hypar"]["rms"]


def test_point_cloud_target():
    truth = truth_net(6, 7, 7)
    V, _, _ = g.bilinear_mesh(truth, k=6)
    target = F.prepare_target(V)  # no triangles: triangulated in the principal plane
    res = F.fit(target, 7, 7, weights=F.FitWeights(fairness=0.0, spacing=0.0))
    assert res.rms < 2e-3 * target.scale


# --------------------------------------------------------------------------- handles and warm starts


def test_handles_and_warm_restart():
    target = saddle_roof(25, 19)
    cold = F.fit(target, 11, 9)
    p = cold.net.points[5, 4]
    moved = p + np.array([0.0, 0.0, 0.3])  # 1 % of the size
    handles = [[5, 4, *moved]]
    warm = F.fit(target, 11, 9, handles=handles, initial=cold)
    fresh = F.fit(target, 11, 9, handles=handles)
    assert warm.start == "warm"
    assert np.linalg.norm(warm.net.points[5, 4] - moved) < np.linalg.norm(p - moved)  # the vertex follows
    assert warm.cost <= fresh.cost * (1 + 1e-9)  # kept only because it is at least as good as the cold start
    assert max(g.smoothness(warm.net).values()) <= 1e-9
    # a wrong warm start (another net of the same size, far away) changes nothing but the time
    k = math.sqrt(0.2)
    far = g.AffineMinimalNet(cold.net.points * 0.2 + 50.0, g.TranslationalNet(cold.net.conormals.u * k,
                                                                              cold.net.conormals.v * k))
    wrong = F.fit(target, 11, 9, handles=handles, initial=far)
    assert wrong.start == "cold"
    assert np.abs(wrong.net.points - fresh.net.points).max() <= 1e-9 * target.scale


def test_corners_pull_the_corners():
    target = saddle_roof(25, 19)
    free = F.fit(target, 7, 7)
    c = g.corner_points(free.net) + np.array([0.0, 0.0, 0.5])
    res = F.fit(target, 7, 7, corners=c, weights=F.FitWeights(handles=100.0))
    assert np.abs(g.corner_points(res.net) - c).max() < np.abs(g.corner_points(free.net) - c).max()


def test_callback_sees_every_iteration_and_can_cancel():
    target = saddle_roof(25, 19)
    seen = []
    F.fit(target, 7, 7, callback=lambda stage, it, cost: seen.append((stage, it, cost)))
    assert seen and all(np.isfinite(c) for _, _, c in seen)

    class Stop(Exception):
        pass

    def cancel(stage, it, cost):
        if it >= 2:
            raise Stop()

    with pytest.raises(Stop):
        F.fit(target, 7, 7, callback=cancel)


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_named():
    target = saddle_roof(13, 11)
    with pytest.raises(GeometryError, match="target: needs at least 3 points"):
        F.prepare_target(np.zeros((0, 3)))
    with pytest.raises(GeometryError, match=r"target: points: non-finite value at index \(1, 2\)"):
        F.prepare_target([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]])
    with pytest.raises(GeometryError, match="fit: rows must be an integer >= 3, got 2"):
        F.fit(target, 2, 5)
    few = F.prepare_target(*g.bilinear_mesh(truth_net(1, 3, 3), k=1)[:2])
    with pytest.raises(GeometryError, match="fewer than the 60 unknowns"):
        F.fit(few, 10, 10)
    with pytest.raises(GeometryError, match=r"handles row 0: vertex \(i, j\) = \(9, 0\) is outside the 9 x 7 net"):
        F.fit(target, 9, 7, handles=[[9, 0, 0, 0, 0]])
    with pytest.raises(GeometryError, match="boundary polyline 1: needs at least 2 points"):
        F.fit(target, 9, 7, boundary_mode="curves", boundary=[np.zeros((3, 3)), np.zeros((1, 3))])
    with pytest.raises(GeometryError, match="boundary_mode must be one of"):
        F.fit(target, 9, 7, boundary_mode="round")
    with pytest.raises(GeometryError, match="more than 40000 vertices"):
        F.fit(target, 1000, 1000)
    with pytest.raises(GeometryError, match="weight surface must be >= 0"):
        F.fit(target, 5, 5, weights=F.FitWeights(surface=-1))
