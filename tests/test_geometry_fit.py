"""Fitting affine minimal nets to targets (nodes.geometry.fit): closest points, Jacobian, normal equations,
recovery, an honest measure, certificates, warm starts, bad input."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes import geometry as g
from nodes.geometry import fit as F
from nodes.geometry._closest import Footpoints, TriangleSet, closest_on_triangles
from nodes.geometry.errors import GeometryError

LABELLINGS = [(slice(None), slice(None)), (slice(None, None, -1), slice(None)), (slice(None), slice(None, None, -1)),
              (slice(None, None, -1), slice(None, None, -1))]
_spec = importlib.util.spec_from_file_location(
    "make_roof", Path(__file__).resolve().parents[1] / "examples" / "make_roof.py")
make_roof = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_roof)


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
    """Largest vertex distance, up to reversing i and/or j (the same net, labelled otherwise)."""
    return min(float(np.abs(f[lab] - truth).max()) for lab in LABELLINGS)


def target_of(net: np.ndarray, k: int = 8) -> F.FitTarget:
    V, T, _ = g.bilinear_mesh(net, k=k)
    return F.prepare_target(V, T)


def grid_mesh(P: np.ndarray):
    """Vertices and triangles of an (nx, ny, 3) grid of points."""
    nx, ny = P.shape[:2]
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return P.reshape(-1, 3), np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def roof(ns: int = 49, nt: int = 37) -> F.FitTarget:
    """The shipped roof (examples/make_roof.py): an affine minimal saddle with a sag, not affine minimal."""
    return F.prepare_target(*grid_mesh(make_roof.roof_points(ns, nt)))


def straight_roof_z(x, y):
    """A saddle over 24 m x 18 m with straight edges: the hypar z = 6 - x y / 30 and a sag vanishing on its border."""
    return 6.0 - x * y / 30.0 + 0.8 * (1 - x * x / 144) * (1 - y * y / 81)


def straight_roof(nx: int = 25, ny: int = 19) -> F.FitTarget:
    x, y = np.meshgrid(np.linspace(-12, 12, nx), np.linspace(-9, 9, ny), indexing="ij")
    return F.prepare_target(*grid_mesh(np.stack([x, y, straight_roof_z(x, y)], axis=-1)))


# --------------------------------------------------------------------------- closest points


def test_closest_points_are_exact_and_reused_while_they_move_little():
    rng = np.random.default_rng(3)
    mesh = TriangleSet(*g.bilinear_mesh(truth_net(1, 6, 5), k=6)[:2])

    def brute(p):
        return np.array([np.linalg.norm(closest_on_triangles(np.repeat(p[r:r + 1], len(mesh), 0), mesh.a, mesh.b,
                                                             mesh.c) - p[r], axis=1).min() for r in range(len(p))])

    p = np.concatenate([rng.uniform(-4, 12, (60, 3)), mesh.vertices[rng.integers(0, len(mesh.vertices), 140)]
                        + rng.normal(0, 0.05, (140, 3))])
    q, t, d, region = mesh.closest(p)
    assert np.abs(d - brute(p)).max() <= 1e-12
    assert np.allclose(np.linalg.norm(q - p, axis=1), d)
    near = d < 0.5  # points that follow a moving net: measured against their old candidates, the same answers
    feet = Footpoints(mesh)
    pts = p[near]
    feet.closest(pts)
    for step in range(4):
        pts = pts + rng.normal(0, 0.003 * (step + 1), pts.shape)
        assert np.abs(feet.closest(pts)[2] - brute(pts)).max() <= 1e-12
    assert feet.searched < 2 * len(pts)  # most of them reused their candidates
    # the border: a point beyond an open edge has its closest point there
    out = mesh.vertices[mesh.boundary[:, 0]][:5] * 1.5 - 0.5 * mesh.vertices.mean(axis=0)
    q, t, d, region = mesh.closest(out)
    assert mesh.on_border(t, region).all()
    assert not mesh.on_border(*mesh.closest(mesh.centroids[:5] + 1e-3 * mesh.normals[:5])[1::2]).any()


# --------------------------------------------------------------------------- the Jacobian and the normal equations


def _level(target, M, N, weights, handles, angle, mode="free", pins=None):
    (ba, bb), bs = F._border_data(target, mode, None, None, M, N)
    spec = F._Spec(target, M, N, weights, mode, (ba, bb), bs, handles, math.cos(math.radians(angle)),
                   np.zeros((0, 5)) if pins is None else pins)
    return F._Level(spec, M, N)


def _fd(fun, x, eps=1e-6):
    J = np.zeros((len(fun(x)), len(x)))
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = eps
        J[:, k] = (fun(x + e) - fun(x - e)) / (2 * eps)
    return J


def test_analytic_jacobian_and_normal_equations(monkeypatch):
    """J = finite differences to 1e-6 relative, every residual group active; the normal equations gathered
    patch by patch in z and lifted by suffix sums equal J^T J and J^T r of that dense J."""
    rng = np.random.default_rng(1)
    M, N = 7, 6
    truth = truth_net(2, M, N)
    target = target_of(truth, 6)
    handles = np.array([[2, 3, *target.to_local(truth[2, 3] + 0.3)], [6, 0, *target.to_local(truth[6, 0])]])
    pins = np.array([[4, 2, *target.to_local(truth[4, 2] - 0.2)], [0, 5, *target.to_local(truth[0, 5])]])
    lvl = _level(target, M, N, F.FitWeights(fairness=1e-2, spacing=1e-1, ruling=1.0, star=1.0, pins=3.0), handles,
                 75.0, pins=pins)
    n = g.conormals(truth)
    sc = 1 / math.sqrt(target.scale)
    nn = g.TranslationalNet(n.u * sc + 0.02 * rng.normal(size=(M, 3)), n.v * sc + 0.02 * rng.normal(size=(N, 3)))
    x = F._gauge(nn, target.to_local(truth[0, 0]) + 0.01 * rng.normal(size=3))
    r, J = lvl.jacobian(x)
    Jfd = _fd(lambda y: lvl.evaluate(y, target.footpoints()).r, x)
    assert np.abs(J - Jfd).max() <= 1e-6 * np.abs(J).max()
    G, grad, scale = lvl.normal(lvl.evaluate(x))
    assert np.abs(G - J.T @ J).max() <= 1e-12 * np.abs(G).max()
    assert np.abs(grad - J.T @ r).max() <= 1e-12 * np.abs(grad).max()
    # formed in scratch kept between calls: another system (another point, in chunks of 3 patches) leaves the
    # first as it was, and is the one formed in a single piece
    G_first = G.copy()
    x2 = x + 1e-2 * rng.normal(size=x.shape)
    G2 = lvl.normal(lvl.evaluate(x2))[0]
    monkeypatch.setattr(F, "_SCATTER_CHUNK", 3)
    G2c = lvl.normal(lvl.evaluate(x2))[0]
    monkeypatch.undo()
    assert np.array_equal(G, G_first) and np.abs(G2 - G).max() > 1e-6 * np.abs(G).max()
    assert np.abs(G2c - G2).max() <= 1e-12 * np.abs(G2).max()
    # the gradient alone (the stopping test after a step) is the same J^T r
    assert np.abs(lvl.gradient(lvl.evaluate(x)) - J.T @ r).max() <= 1e-12 * np.abs(grad).max()
    Jn = J[:len(r) - 6]  # Marquardt's scaling: the diagonal of J^T J without the pins' rows
    assert np.abs(scale - np.einsum("rk,rk->k", Jn, Jn)).max() <= 1e-12 * np.abs(G).max()
    terms = lvl.evaluate(x)
    assert terms.n_pin == 6 and np.count_nonzero(terms.r[-6:]) == 6
    assert np.count_nonzero(terms.r[:terms.n_data]) > 0.5 * terms.n_data
    assert np.count_nonzero(terms.chain_vals) > 0
    # the ruling hinge and the star hinge are active somewhere, and their Jacobians are right too
    only = dict(surface=0, boundary=0, handles=0, fairness=0, spacing=0)
    lvl2 = _level(target, M, N, F.FitWeights(**only, ruling=1.0, star=0), np.zeros((0, 5)), 75.0)
    assert np.count_nonzero(lvl2.evaluate(x).r) > 0
    lvl3 = _level(target, M, N, F.FitWeights(**only, ruling=0, star=1.0), np.zeros((0, 5)), 0.0)
    x3 = F._pack(np.zeros(3), rng.normal(size=(M, 3)), rng.normal(size=(N, 3)))
    r3, J3 = lvl3.jacobian(x3)
    assert np.count_nonzero(r3) > 0
    assert np.abs(J3 - _fd(lambda y: lvl3.evaluate(y).r, x3)).max() <= 1e-6 * np.abs(J3).max()
    # negative control: the lift without its cross-product blocks is not the Jacobian
    lift = lvl._lift
    lvl._lift = lambda u, v, patches=slice(None), scratch=None: np.where(np.abs(lift(u, v, patches)) == 1.0,
                                                                         lift(u, v, patches), 0.0)
    assert np.abs(lvl.normal(lvl.evaluate(x))[0] - J.T @ J).max() > 1e-3 * np.abs(G).max()
    # and pins at fractional vertices of a coarser level: the same exact Jacobian
    coarse = F._Level(lvl.spec, 4, 4)
    xc = F._refine_x(x, M, N, 4, 4)
    rc, Jc = coarse.jacobian(xc)
    assert np.abs(Jc - _fd(lambda y: coarse.evaluate(y, target.footpoints()).r, xc)).max() <= 1e-6 * np.abs(Jc).max()


def test_the_lift_is_the_exact_jacobian_of_the_lelievre_net():
    """f = lelievre(n) is quadratic in the unknowns: central differences of f are exact up to rounding, and
    d f / d x = (d f / d z) T with T from the suffix sums."""
    rng = np.random.default_rng(5)
    M, N = 5, 4
    x = rng.normal(size=3 * (M + N))
    target = target_of(truth_net(1, M, N), 2)
    lvl = _level(target, M, N, F.FitWeights(), np.zeros((0, 5)), 0.0)
    _, u, v = F._unpack(x, M, N)
    Z = F._z_size(M, N)
    T = F._transpose_lift(u, v, np.eye(Z)).T
    L = lvl._lift(u, v)
    D = np.zeros((M * N * 3, len(x)))
    smp = lvl.samples
    for q in range(lvl.Q):
        for s, (di, dj) in enumerate(zip(F._SLOT_I, F._SLOT_J)):
            vert = (smp.patch_i[q] + di) * N + smp.patch_j[q] + dj
            D[3 * vert:3 * vert + 3] = L[q, 3 * s:3 * s + 3] @ T[lvl.zidx[q]]
    Dfd = _fd(lambda z: F._net(z, M, N).ravel(), x, 1e-4)
    assert np.abs(D - Dfd).max() <= 1e-9 * np.abs(D).max()


def test_affine_alignment_normal_equations():
    M, N = 6, 5
    truth = truth_net(3, M, N)
    target = target_of(truth, 4)
    lvl = _level(target, M, N, F.FitWeights(), np.zeros((0, 5)), 0.0)
    f0 = target.to_local(truth) * 1.05
    evaluate, normal = lvl.affine(f0)
    p = np.concatenate([np.eye(3).ravel(), np.zeros(3)]) + 0.01 * np.random.default_rng(0).normal(size=12)
    terms = evaluate(p)
    G, grad = normal(terms)
    Jfd = _fd(lambda q: evaluate(q).r, p)
    assert np.abs(G - Jfd.T @ Jfd).max() <= 1e-6 * np.abs(G).max()
    assert np.abs(grad - Jfd.T @ terms.r).max() <= 1e-6 * np.abs(grad).max()


# --------------------------------------------------------------------------- the theorems


@pytest.mark.parametrize("seed", [1, 4])
def test_recovers_an_affine_minimal_net_from_its_surface(seed):
    """The fit (regularisers off) finds, by itself, the net whose surface the target is (to <= 1e-6 of the diagonal).

    The target is the truth's bilinear surface triangulated with 8 x 8 cells per patch, so its vertices
    include the points the fit samples (vertices, edge midpoints, patch centres, quarters): the
    triangulation adds no chord error there. No part of the truth is given to the solver."""
    M, N = 9, 8
    truth = truth_net(seed, M, N)
    target = target_of(truth, 8)
    res = F.fit(target, M, N, weights=F.FitWeights(fairness=0.0, spacing=0.0), tolerance=1e-14, max_iterations=300)
    assert error_modulo_labelling(res.net.points, truth) <= 1e-6 * target.scale
    assert res.start == "cold" and res.converged
    assert error_modulo_labelling(res.hypar.points, truth) > 1e-3 * target.scale  # the start was not the answer
    assert max(g.smoothness(res.net).values()) <= 1e-9
    assert len(g.singular_faces(res.net.conormals)) == 0
    f = g.lelievre(res.net.conormals)  # the result is its co-normals' Lelievre net (what refinement relies on)
    assert np.abs(f - f[0, 0] + res.net.points[0, 0] - res.net.points).max() <= 1e-9 * target.scale


def test_the_deviation_is_a_property_of_the_surface_not_of_its_vertices():
    """One hypar z = x y / 10 sampled on an even grid and on a crowded one is the same surface (a hypar is
    bilinear over any grid): its area-weighted rms to a target is the same to quadrature accuracy, whereas a
    mean over the vertex grid's samples rewards putting the vertices where the target is close."""
    x, y = np.meshgrid(np.linspace(-3, 3, 41), np.linspace(-3, 3, 41), indexing="ij")
    target = F.prepare_target(*grid_mesh(np.stack([x, y, np.zeros_like(x)], axis=-1)))
    even = np.linspace(-2.0, 2.0, 9)
    crowded = 2.0 * np.sign(even) * (np.abs(even) / 2.0) ** 3  # vertices crowded where the hypar is flat

    def hypar(s, t):
        S, T = np.meshgrid(s, t, indexing="ij")
        return np.stack([S, T, S * T / 10.0], axis=-1)

    a = F.net_deviation(target, hypar(even, even), samples=8)["rms"]
    b = F.net_deviation(target, hypar(crowded, crowded), samples=8)["rms"]
    assert abs(a - b) <= 0.02 * a
    smp = F._Samples(9, 9, 8)  # negative control: the plain mean over the samples
    means = []
    for s in (even, crowded):
        X, _, _ = smp.points(target.to_local(hypar(s, s)))
        means.append(math.sqrt(float(np.mean(target.closest(X)[2] ** 2))) * target.scale)
    assert means[1] < 0.6 * means[0]


def test_a_target_that_is_not_affine_minimal():
    target = roof()
    res = F.fit(target, 13, 11)
    rep = res.report
    assert max(g.smoothness(res.net).values()) <= 1e-9  # stays smooth, whatever the target
    assert rep["fit"]["rms"] < 0.5 * rep["best_hypar"]["rms"]
    assert rep["kinked"]["rms"] < rep["fit"]["rms"]  # on the target at the vertices, but kinked:
    assert rep["kinked"]["kink_deg"] > 10 * max(rep["fit"]["kink_deg"], 1e-9)
    assert rep["kinked"]["kink_deg"] > 0.1
    assert res.deviation.shape == (13, 11) and np.isfinite(res.deviation).all()
    assert res.rms == pytest.approx(rep["fit"]["rms"]) and res.max >= res.rms
    assert rep["fit"]["coverage"] < 0.01 * target.scale  # the net reaches the target's border
    assert max(g.smoothness(res.kinked).values()) > 1e-3  # negative control: the kinked patchwork fails
    # its panels stay even: edges along every row and column within a factor 3 of each other
    e = [np.linalg.norm(np.diff(res.net.points, axis=a), axis=-1) for a in (0, 1)]
    assert all(x.max() < 3 * x.min() for x in e)


def test_plan_rectangle_and_boundary_curves():
    target = straight_roof()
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
        curves.append(np.stack([x, y, straight_roof_z(x, y)], axis=1))
    res2 = F.fit(target, 9, 7, boundary_mode="curves", boundary=curves)
    assert max(g.smoothness(res2.net).values()) <= 1e-9
    assert res2.rms <= res2.report["best_hypar"]["rms"] * (1 + 1e-6)
    assert res2.report["fit"]["coverage"] < 0.05


def test_the_kernel_exports_the_fitting_api():
    assert g.fit_net is F.fit and g.prepare_target is F.prepare_target and g.FitWeights is F.FitWeights
    assert {"fit_net", "prepare_target", "FitResult", "net_deviation", "kinked_patchwork"} <= set(g.__all__)
    with pytest.raises(AttributeError, match="no attribute 'fit_nets'"):
        g.fit_nets  # noqa: B018


def test_point_cloud_target():
    truth = truth_net(6, 7, 7)
    V, _, _ = g.bilinear_mesh(truth, k=6)
    target = F.prepare_target(V)  # no triangles: triangulated in the principal plane
    res = F.fit(target, 7, 7, weights=F.FitWeights(fairness=0.0, spacing=0.0))
    assert res.rms < 2e-3 * target.scale


# --------------------------------------------------------------------------- handles and warm starts


def test_handles_and_warm_restart():
    target = roof(37, 29)
    cold = F.fit(target, 11, 9)
    p = cold.net.points[5, 4]
    moved = p + np.array([0.0, 0.0, 0.01 * target.scale])  # 1 % of the size
    handles = [[5, 4, *moved]]
    warm = F.fit(target, 11, 9, handles=handles, initial=cold)
    fresh = F.fit(target, 11, 9, handles=handles)
    assert warm.start == "warm" and warm.converged
    assert warm.iterations <= 6 and warm.iterations < fresh.iterations
    assert np.linalg.norm(warm.net.points[5, 4] - moved) < np.linalg.norm(p - moved)  # the vertex follows
    assert warm.cost <= fresh.cost * 1.01  # the re-fit lands where a fit from scratch does
    assert error_modulo_labelling(warm.net.points, fresh.net.points) < 0.05 * target.scale
    assert max(g.smoothness(warm.net).values()) <= 1e-9
    assert warm.report["best_hypar"] == cold.report["best_hypar"]  # the hypar came with the warm start
    # the closest points came with it too, with their count of points searched in the k-d tree
    assert cold.memo["feet"].searched >= len(cold.net.points.reshape(-1, 3))
    assert warm.memo["feet"].searched >= cold.memo["feet"].searched
    # a warm start that truly fails (it cannot converge in the iterations allowed) falls back to the cold start
    again = F.fit(target, 11, 9, handles=[[5, 4, *(moved + 0.05 * target.scale)]], initial=cold, max_iterations=2)
    assert again.start == "cold"
    # the initial net must be what its co-normals give (eq. 5)
    bad = g.AffineMinimalNet(cold.net.points[::-1].copy(), cold.net.conormals)
    with pytest.raises(GeometryError, match="initial: its co-normals do not give its points"):
        F.fit(target, 11, 9, initial=bad)


def test_a_warm_report_is_the_report_measured_afresh():
    target = roof(37, 29)
    cold = F.fit(target, 11, 9)
    handles = [[5, 4, *(cold.net.points[5, 4] + np.array([0.0, 0.0, 0.01 * target.scale]))]]
    lent = F.fit(target, 11, 9, handles=handles, initial=cold)  # the hypar and closest points lent by cold
    afresh = F.fit(target, 11, 9, handles=handles, initial=cold.net)  # the same start, nothing lent
    assert lent.start == afresh.start == "warm"
    assert lent.iterations == afresh.iterations
    # the result lends its own unknowns; the net's are found again from its world points (round-off apart)
    assert lent.report.keys() == afresh.report.keys()
    for name in ("fit", "best_hypar", "kinked"):
        assert lent.report[name].keys() == afresh.report[name].keys()
        for k, v in lent.report[name].items():
            assert v == pytest.approx(afresh.report[name][k], rel=1e-9, abs=1e-12 * target.scale), (name, k)
    assert lent.report["best_hypar"] == afresh.report["best_hypar"]
    assert np.abs(lent.net.points - afresh.net.points).max() <= 1e-12 * target.scale
    # negative control: a result of another target lends nothing (its hypar is not this target's)
    other = F.fit(roof(31, 23), 11, 9)
    borrowed = F.fit(target, 11, 9, handles=handles, initial=other)
    assert borrowed.report["best_hypar"] == afresh.report["best_hypar"] != other.report["best_hypar"]


def test_pins_hold_their_vertices_and_replace_handles():
    target = roof(37, 29)
    tol = 1e-5
    cold = F.fit(target, 11, 9, tolerance=tol)
    p = cold.net.points[3, 2] + np.array([0.0, 0.0, 0.02 * target.scale])  # 2 % of the size up
    soft = F.fit(target, 11, 9, handles=[[3, 2, *p]], initial=cold, tolerance=tol)
    pinned = F.fit(target, 11, 9, pins=[[3, 2, *p]], initial=cold, tolerance=tol)
    assert pinned.converged and pinned.start == "warm"
    assert np.linalg.norm(pinned.net.points[3, 2] - p) <= tol * target.scale  # the vertex is where it was put
    assert np.linalg.norm(soft.net.points[3, 2] - p) > 0.1 * np.linalg.norm(cold.net.points[3, 2] - p)  # a handle pulls
    assert max(g.smoothness(pinned.net).values()) <= 1e-9
    # a pin replaces a handle on its vertex (the handle elsewhere stays); of two pins on one vertex the last counts
    both = F.fit(target, 11, 9, handles=[[3, 2, *(p + 5.0)], [7, 7, *cold.net.points[7, 7]]],
                 pins=[[3, 2, *(p - 5.0)], [3, 2, *p]], initial=cold, tolerance=tol)
    assert np.linalg.norm(both.net.points[3, 2] - p) <= tol * target.scale
    # from scratch: the same vertex on the same point, the same surface
    fresh = F.fit(target, 11, 9, pins=[[3, 2, *p]], tolerance=tol)
    assert np.linalg.norm(fresh.net.points[3, 2] - p) <= tol * target.scale
    assert abs(fresh.rms - pinned.rms) <= 1e-3 * target.scale
    with pytest.raises(GeometryError, match=r"pins row 1: vertex \(i, j\) = \(11, 0\) is outside the 11 x 9 net"):
        F.fit(target, 11, 9, pins=[[0, 0, *p], [11, 0, *p]])
    with pytest.raises(GeometryError, match=r"pins row 0: \(i, j\) = \(1.5, 0\) names no vertex"):
        F.fit(target, 11, 9, pins=[[1.5, 0, *p]])


def test_corners_pull_the_corners():
    target = straight_roof()
    free = F.fit(target, 7, 7)
    c = g.corner_points(free.net) + np.array([0.0, 0.0, 0.5])
    res = F.fit(target, 7, 7, corners=c, weights=F.FitWeights(handles=100.0))
    assert np.abs(g.corner_points(res.net) - c).max() < np.abs(g.corner_points(free.net) - c).max()


def test_callback_sees_every_iteration_and_can_cancel():
    target = straight_roof(13, 11)
    seen = []
    F.fit(target, 7, 7, callback=lambda stage, it, cost: seen.append((stage, it, cost)))
    assert seen and all(np.isfinite(c) for _, _, c in seen)
    assert {"align", "fit"} <= {s for s, _, _ in seen}

    class Stop(Exception):
        pass

    def cancel(stage, it, cost):
        if it >= 2:
            raise Stop()

    with pytest.raises(Stop):
        F.fit(target, 7, 7, callback=cancel)


def test_normal_equations_of_a_large_net_without_its_jacobian():
    """On a 60 x 50 net the gradient J^T r of the patch-wise normal equations is the derivative of the cost
    along random directions (J itself, 20,000 rows by 330 columns, is never formed)."""
    M, N = 60, 50
    truth = truth_net(8, M, N, amp=0.02)
    target = target_of(truth, 2)
    lvl = _level(target, M, N, F.FitWeights(), np.zeros((0, 5)), 0.0)
    n = g.conormals(truth)
    rng = np.random.default_rng(2)
    sc = 1 / math.sqrt(target.scale)
    x = F._gauge(g.TranslationalNet(n.u * sc + 1e-3 * rng.normal(size=(M, 3)), n.v * sc), target.to_local(truth[0, 0]))
    G, grad, _ = lvl.normal(lvl.evaluate(x))
    assert G.shape == (3 * (M + N),) * 2 and np.allclose(G, G.T)
    for _ in range(2):
        e = rng.normal(size=x.shape) * 1e-7
        slope = (lvl.evaluate(x + e).cost - lvl.evaluate(x - e).cost) / 2
        assert slope == pytest.approx(float(grad @ e), rel=1e-4)


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_named():
    target = straight_roof(13, 11)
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
    with pytest.raises(GeometryError, match="tolerance must lie in"):
        F.fit(target, 5, 5, tolerance=0.0)


# --------------------------------------------------------------------------- folds


def patch_normal_sides(net) -> np.ndarray:
    """The side of each patch's normal (at its centre) with respect to the mean normal: +1 or -1 per patch."""
    f = np.asarray(net.points if hasattr(net, "points") else net)
    nrm = np.cross(f[1:, 1:] - f[:-1, :-1], f[:-1, 1:] - f[1:, :-1]).reshape(-1, 3)
    return np.sign(nrm @ nrm.sum(axis=0))


def test_the_fold_detector_flags_a_folded_net():
    """Negative control: a co-normal net whose generator turns back is a net whose patches fold over."""
    target = roof(37, 29)
    net = F.fit(target, 11, 9).net
    assert len(F.folded_faces(net)) == 0 and (patch_normal_sides(net) > 0).all()
    u, v = net.conormals.u.copy(), net.conormals.v.copy()
    u[6] = 2 * u[5] - u[6]  # du_5 reversed: the faces of row 5 turn their co-normal stars the other way
    u[7:] += u[6] - net.conormals.u[6]
    folded = g.AffineMinimalNet(g.lelievre(g.TranslationalNet(u, v), warn=False), g.TranslationalNet(u, v))
    faces = F.folded_faces(folded)
    assert sorted({int(i) for i in faces[:, 0]}) == [5] and len(faces) == 8
    assert g.smoothness(folded)["c1_angle"] > 3.0  # the join across row 5's edges: the surface turned over
    assert (patch_normal_sides(folded) < 0).sum() == 8


def test_a_far_pin_moves_the_surface_without_folding_it():
    """A pin 3 m up (a tenth of the size) is met by a net that does not fold (the star barrier keeps every
    co-normal star turned one way), dragged there and from scratch; a moderate pin (1 %) lands as before."""
    target = roof(37, 29)
    tol = 1e-5
    cold = F.fit(target, 11, 9, tolerance=tol)
    p = cold.net.points[5, 4] + np.array([0.0, 0.0, 0.01 * target.scale])
    moderate = F.fit(target, 11, 9, pins=[[5, 4, *p]], initial=cold, tolerance=tol)
    assert moderate.start == "warm" and moderate.converged and not F.fit_messages(moderate)
    assert np.linalg.norm(moderate.net.points[5, 4] - p) <= tol * target.scale
    far = cold.net.points[5, 4] + np.array([0.0, 0.0, 3.0])
    for start in (cold, None):  # dragged there, and from scratch
        res = F.fit(target, 11, 9, pins=[[5, 4, *far]], initial=start, tolerance=tol)
        assert len(F.folded_faces(res.net)) == 0 and (patch_normal_sides(res.net) > 0).all()
        assert max(g.smoothness(res.net).values()) <= 1e-9
        assert np.linalg.norm(res.net.points[5, 4] - far) <= tol * target.scale
        assert res.converged and not res.pins_short and not F.fit_messages(res)


def test_a_step_stops_short_of_the_star_barrier():
    """A step that would turn a face over (or run deep into the barrier) is shortened along its direction until
    every face keeps a fraction of its star measure; a step that stays clear of the barrier is taken whole."""
    target = roof(37, 29)
    M, N = 7, 6
    cold = F.fit(target, M, N)
    lvl = _level(target, M, N, F.FitWeights(), np.zeros((0, 5)), 0.0)
    x = cold.x
    orient = lvl.orientation(x)
    s0 = lvl.star_measure(x, orient)
    assert (s0 > 0).all()
    # a step that turns the u-generator back between u_2 and u_3: face row 2 folds
    step = np.zeros_like(x)
    _, u, _ = F._unpack(x, M, N)
    step[3 + 3 * 3:3 + 3 * 4] = 2.5 * (u[2] - u[3])
    assert F._has_singular(x + step, M, N)  # negative control: the whole step folds the net
    short = lvl.step_limit(x, step, orient)
    t = float(short @ step) / float(step @ step)
    assert 0 < t < 1 and np.allclose(short, t * step)
    floor = F._STEP_FRACTION * np.minimum(s0, F._STAR_TAU)
    assert (lvl.star_measure(x + short, orient) >= floor).all() and not F._has_singular(x + short, M, N)
    assert (lvl.star_measure(x + 2 * short, orient) < floor).any()  # and no longer than it must be
    small = 1e-3 * step
    assert lvl.step_limit(x, small, orient) is small


def test_a_pin_beyond_reach_stops_short_of_a_fold_and_says_so():
    """Vertex (5, 4) pinned beyond (7, 4) with (6, 4) and (7, 4) held: the row would have to turn back on
    itself, which only a folded net does.  The fit stops short (unfolded, exactly smooth) and names the pins."""
    target = roof(37, 29)
    cold = F.fit(target, 11, 9)
    f = cold.net.points
    pins = [[6, 4, *f[6, 4]], [7, 4, *f[7, 4]], [5, 4, *(2 * f[7, 4] - f[6, 4])]]
    res = F.fit(target, 11, 9, pins=pins, initial=cold)
    assert len(F.folded_faces(res.net)) == 0 and (patch_normal_sides(res.net) > 0).all() and not res.folded
    assert max(g.smoothness(res.net).values()) <= 1e-9
    short = {v: d for v, d, _ in res.pins_short}
    assert {v for v, _, cause in res.pins_short if cause == "fold"} >= {(5, 4), (6, 4)}
    d54 = float(np.linalg.norm(res.net.points[5, 4] - pins[2][2:]))
    assert short[(5, 4)] == pytest.approx(d54) and 0.1 < d54 < np.linalg.norm(f[5, 4] - pins[2][2:])
    msg = F.fit_messages(res, " m")
    assert f"the pin of vertex (5, 4) cannot be reached without folding the surface; held {d54:.2g} m short" in msg


def gauss_newton_gain(target: F.FitTarget, res: F.FitResult, M: int, N: int, pins, x=None) -> float:
    """What one Gauss-Newton step from the result (or from x) could still gain in |r|, with the normal
    equations formed afresh at its point (the fit's stopping rule, default weights, free boundary)."""
    (ba, bb), bs = F._border_data(target, "free", None, None, M, N)
    pl = np.array(pins, dtype=float)
    pl[:, 2:] = target.to_local(pl[:, 2:])
    spec = F._Spec(target, M, N, F.FitWeights(), "free", (ba, bb), bs, np.zeros((0, 5)), 1.0, pl)
    lvl = F._Level(spec, M, N)
    terms = lvl.evaluate(res.x if x is None else x)
    G, grad, scale = lvl.normal(terms)
    s = F._solve_damped(G, grad, np.maximum(scale, 1e-12 * scale.max()), 1e-10)
    model = max(terms.cost + float(grad @ s) + 0.5 * float(s @ G @ s), 0.0)
    return math.sqrt(2.0 * terms.cost) - math.sqrt(2.0 * model)


def test_a_pinned_drag_keeps_its_normal_equations_and_every_step_converges(monkeypatch):
    """A vertex's pin dragged step by step, each warm from the last (what the studio does): a step starts
    from the last step's normal equations (their pins' rows formed afresh) and damping, and forms them anew
    only when a kept model stops predicting well; yet every step ends converged to the tolerance by normal
    equations formed at its point, on its pin, exactly smooth and unfolded."""
    target = roof(37, 29)
    tol = 1e-5
    M, N = 11, 9
    res = F.fit(target, M, N, tolerance=tol)
    assert res.memo["state"] is not None  # a cold fit hands its last normal equations on
    formed, warm_given = [0], []
    normal_kept, lm = F._Level.normal_kept, F._levenberg_marquardt

    def counting(self, terms):
        formed[0] += 1
        return normal_kept(self, terms)

    def recording(*a, **kw):
        if kw["stage"] == "warm":
            warm_given.append(kw.get("warm"))
        return lm(*a, **kw)

    monkeypatch.setattr(F._Level, "normal_kept", counting)
    monkeypatch.setattr(F, "_levenberg_marquardt", recording)
    step = np.array([0.3, 0.4, 0.87]) * 0.004 * target.scale
    p0, iterations = res.net.points[5, 4], 0
    for k in range(1, 7):
        pins = [[5, 4, *(p0 + k * step)]]
        prev, res = res, F.fit(target, M, N, pins=pins, initial=res, tolerance=tol)
        iterations += res.iterations
        assert res.start == "warm" and res.converged and not res.folded
        assert gauss_newton_gain(target, res, M, N, pins) <= tol
        # negative control: where the step started (the last step's net, the new pin) is far from converged
        assert gauss_newton_gain(target, res, M, N, pins, x=prev.x) > 100 * tol
        assert np.linalg.norm(res.net.points[5, 4] - pins[0][2:]) <= tol * target.scale
        assert max(g.smoothness(res.net).values()) <= 1e-9 and len(F.folded_faces(res.net)) == 0
    assert all(w is not None for w in warm_given) and len(warm_given) == 6
    assert formed[0] < iterations  # kept models served some iterations
    # a handle on another vertex changes the normal equations: its fit starts from none kept
    F.fit(target, M, N, pins=pins, handles=[[2, 2, *res.net.points[2, 2]]], initial=res, tolerance=tol)
    assert warm_given[-1] is None


def test_a_live_drag_is_bounded_smooth_at_every_step_and_its_release_converges():
    """live_iterations = K: every step of a pinned drag takes at most K iterations (counted by the callback,
    which sees every one) and is an exactly smooth, unfolded net; the release (K = 0 from the last live step)
    converges to the tolerance with the pins where they are. Negative control: the same step with the bound
    off takes more than K iterations."""
    target = roof(37, 29)
    tol, K = 1e-5, 2
    M, N = 11, 9
    res = F.fit(target, M, N, tolerance=tol)
    step = np.array([0.3, 0.4, 0.87]) * 0.004 * target.scale
    p0 = res.net.points[5, 4]
    # negative control: a fast mouse (five steps at once) with the bound off takes more than K iterations
    fast = [[5, 4, *(p0 + 5 * step)]]
    unbounded = F.fit(target, M, N, pins=fast, initial=res, tolerance=tol)
    bounded = F.fit(target, M, N, pins=fast, initial=res, tolerance=tol, live_iterations=K)
    assert unbounded.iterations > K and unbounded.converged and bounded.iterations == K and bounded.live
    for k in range(1, 7):
        pins = [[5, 4, *(p0 + k * step)]]
        seen = []
        before, res = res, F.fit(target, M, N, pins=pins, initial=res, tolerance=tol, live_iterations=K,
                    callback=lambda stage, it, cost, seen=seen: seen.append(stage))
        assert res.start == "warm" and res.iterations == len(seen) <= K and set(seen) == {"warm"}
        assert res.live == (not res.converged)
        assert max(g.smoothness(res.net).values()) <= 1e-9 and len(F.folded_faces(res.net)) == 0
    live = res
    assert live.live and gauss_newton_gain(target, live, M, N, pins) > tol   # the last live step is not converged
    released = F.fit(target, M, N, pins=pins, initial=live, tolerance=tol)
    assert released.start == "warm" and released.converged and not released.live
    assert gauss_newton_gain(target, released, M, N, pins) <= tol
    assert np.linalg.norm(released.net.points[5, 4] - pins[0][2:]) <= tol * target.scale
    assert max(g.smoothness(released.net).values()) <= 1e-9
    # the same pins solved to convergence from the step before the last ends on the same surface, to the tolerance
    full = F.fit(target, M, N, pins=pins, initial=before, tolerance=tol)
    assert full.converged and abs(released.rms - full.rms) <= 10 * tol * target.scale
    # without a warm start a live solve is a full one
    cold = F.fit(target, M, N, pins=pins, tolerance=tol, live_iterations=K)
    assert cold.start == "cold" and cold.converged and not cold.live
    with pytest.raises(GeometryError, match="live_iterations"):
        F.fit(target, M, N, live_iterations=-1)
