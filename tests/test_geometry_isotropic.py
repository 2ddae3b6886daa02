"""Vertical-axis nets in isotropic space (sec. 4): construction, torsion +-tau, K = -tau^2, Clifford sweeps."""
import numpy as np
import pytest

from nodes.geometry.analysis import smoothness
from nodes.geometry.errors import DegenerateError, GeometryError, RegularityError, ShapeError
from nodes.geometry.isotropic import (
    clifford_sweep,
    clifford_translation,
    duality_plane,
    i_angle,
    i_distance,
    isotropic_torsion,
    relative_curvature,
    tangent_planes,
    vertical_axis_net,
)
from nodes.geometry.lelievre import lelievre
from nodes.geometry.types import TranslationalNet

TOL = 1e-9


def top_views(M=6, N=5):
    s = np.linspace(0.0, 1.0, M)
    t = np.linspace(0.0, 1.0, N)
    return np.stack([s, 0.3 * s**2], 1), np.stack([-0.2 * t**2, t], 1)


def twist_vectors(f):
    return f[:-1, :-1] - f[1:, :-1] - f[:-1, 1:] + f[1:, 1:]


def certified(net):
    s = smoothness(net)
    assert max(s.values()) < TOL, s


def corner_z(f):
    return f[[0, -1, -1, 0], [0, 0, -1, -1], 2]  # f_00, f_M0, f_MN, f_0N: around the boundary


@pytest.mark.parametrize("heights", [[0.1, -0.2, 1.5, 0.3], [0.0, 0.0, 0.05, 0.0], [5.0, 2.0, 9.0, -1.0]])
def test_vertical_axis_net(heights):
    tu, tv = top_views()
    net = vertical_axis_net(tu, tv, heights)
    f = net.points
    assert np.abs(corner_z(f) - heights).max() < 1e-12
    assert np.abs(f[..., :2] - (tu[:, None] + tv[None, :] - tu[0])).max() < 1e-14  # the top view
    tw = twist_vectors(f)
    assert np.abs(tw[..., :2]).max() < 1e-12 * np.abs(tw[..., 2]).min()  # all axes vertical
    certified(net)
    n = net.conormals.points
    assert np.ptp(n[..., 2]) < 1e-12  # co-normals in one horizontal plane
    d = f - lelievre(net.conormals)
    assert np.abs(d - d[0, 0]).max() < 1e-12
    # eq. 19: torsion +tau on the first family, -tau on the second; K = -tau^2
    t1, t2 = isotropic_torsion(net)
    tau = t1.mean()
    assert tau > 0
    assert np.abs(t1 - tau).max() < 1e-9 * tau and np.abs(t2 + tau).max() < 1e-9 * tau
    assert np.abs(relative_curvature(net) + tau**2).max() < 1e-9 * tau**2


def _smooth_K_error(M):
    s = np.linspace(0.0, 1.0, M)
    tu = np.stack([s, 0.3 * np.sin(s)], 1)
    tv = np.stack([-0.2 * s**2, s], 1)
    net = vertical_axis_net(tu, tv, [0.0, -0.1, 0.6, 0.2])
    tau = isotropic_torsion(net)[0].mean()
    f = net.points
    i0 = j0 = M // 2
    P = f[i0 - 3 : i0 + 4, j0 - 3 : j0 + 4].reshape(-1, 3)
    x, y = P[:, 0] - f[i0, j0, 0], P[:, 1] - f[i0, j0, 1]
    A = np.column_stack([np.ones_like(x), x, y, x * x / 2, x * y, y * y / 2])
    c, *_ = np.linalg.lstsq(A, P[:, 2], rcond=None)
    return abs(c[3] * c[5] - c[4] ** 2 + tau**2) / tau**2  # eq. 17 for the fitted z = f(x, y)


def test_relative_curvature_agrees_with_the_smooth_hessian():
    e21, e41 = _smooth_K_error(21), _smooth_K_error(41)
    assert e41 < 2e-4
    assert e21 / e41 > 3.5  # O(h^2)


def test_non_vertical_nets_have_varying_torsion():
    s = np.linspace(-0.3, 0.3, 6)
    n = TranslationalNet(np.stack([s, 0.2 * s**2, s**2 - 0.25 + 0.3 * s**3], 1),
                         np.stack([0.1 * s, s, s**2 + 0.2 * s**3], 1))
    t1, t2 = isotropic_torsion(lelievre(n))
    assert np.ptp(t1) > 1e-2 * np.abs(t1).max()


def test_vertical_axis_net_errors():
    tu, tv = top_views()
    with pytest.raises(RegularityError, match="opposite to the top view"):
        vertical_axis_net(tu, tv, [0.0, 0.0, -1.0, 0.0])
    certified(vertical_axis_net(tv, tu, [0.0, 0.0, -1.0, 0.0]))  # swapping the families fixes it
    with pytest.raises(DegenerateError, match="zero twist"):
        vertical_axis_net(tu, tv, [1.0, 3.0, 4.0, 2.0])
    with pytest.raises(GeometryError, match="same point"):
        vertical_axis_net(tu + 0.1, tv, [0.0, 0.0, 1.0, 0.0])
    with pytest.raises(ShapeError, match="corner_heights"):
        vertical_axis_net(tu, tv, [0.0, 1.0])
    folded = tu.copy()
    folded[3:, 1] = -folded[3:, 1] * 8 + 1.0
    folded[3:, 0] = folded[2, 0] - (folded[3:, 0] - folded[2, 0])
    with pytest.raises((RegularityError, DegenerateError), match="patch"):
        vertical_axis_net(folded, tv, [0.0, 0.0, 1.0, 0.0])


# ----------------------------------------------------------------------------- isotropic metric and duality


def test_duality_maps_distances_to_angles():
    rng = np.random.default_rng(3)
    p, q = rng.normal(size=(2, 20, 3))
    assert np.allclose(i_angle(duality_plane(p), duality_plane(q)), i_distance(p, q), atol=1e-14)
    # a point of the sphere 2z = x^2 + y^2 goes to its tangent plane
    x, y = rng.normal(size=2)
    P = duality_plane([x, y, (x * x + y * y) / 2])
    assert np.isclose(P[0] * x + P[1] * y + P[2], (x * x + y * y) / 2)
    assert np.allclose(P[:2], [x, y])


def _plane_through(pts):
    A = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
    c, res, *_ = np.linalg.lstsq(A, pts[:, 2], rcond=None)
    return c, (pts[:, 2] - A @ c)


@pytest.mark.parametrize("eps", [1, -1])
def test_clifford_translation_is_an_i_motion(eps):
    rng = np.random.default_rng(5)
    p = rng.normal(size=(10, 3))
    q = clifford_translation(p, 0.3, -0.7, 0.2, eps, tau=1.3)
    assert np.allclose(i_distance(p[:, None], p[None]), i_distance(q[:, None], q[None]))
    planes = []
    for abc in ([0.5, -1.0, 0.3], [2.0, 0.1, -1.0]):
        xy = rng.normal(size=(6, 2))
        pts = np.column_stack([xy, xy @ abc[:2] + abc[2]])
        c, res = _plane_through(clifford_translation(pts, 0.3, -0.7, 0.2, eps, tau=1.3))
        assert np.abs(res).max() < 1e-12  # planes go to planes
        planes.append((np.array(abc), c))
    (P, P2), (Q, Q2) = planes
    assert np.isclose(i_angle(P, Q), i_angle(P2, Q2))


def test_clifford_translations_form_commuting_groups():
    p = np.random.default_rng(7).normal(size=(5, 3))
    R = clifford_translation(clifford_translation(p, 0.3, 0.1, 0.0, 1), -0.5, 0.4, 0.2, 1)
    # a composition of right translations is a right translation (with the combined top-view step)
    c = R[0, 2] - p[0, 2] - (0.5 * p[0, 0] - (-0.2) * p[0, 1])  # the shift, solved from one point
    assert np.allclose(clifford_translation(p, -0.2, 0.5, c, 1), R)
    LR = clifford_translation(clifford_translation(p, 0.3, 0.1, 0.2, 1), -0.5, 0.4, -0.1, -1)
    RL = clifford_translation(clifford_translation(p, -0.5, 0.4, -0.1, -1), 0.3, 0.1, 0.2, 1)
    assert np.allclose(LR, RL)
    with pytest.raises(GeometryError, match="epsilon"):
        clifford_translation(p, 0, 0, 0, 0)


# ----------------------------------------------------------------------------- Theorem 12


@pytest.mark.parametrize("tau", [0.7, -0.7, 2.5])
def test_clifford_sweep(tau):
    s = np.linspace(0.0, 1.0, 6)
    gen = np.stack([s, 0.2 * s**2], 1)
    steps = np.array([[0.1, 0.2], [0.05, 0.25], [0.0, 0.2], [-0.05, 0.22]])
    net = clifford_sweep(gen, steps, tau)
    f = net.points
    certified(net)
    tw = twist_vectors(f)
    assert np.abs(tw[..., :2]).max() < 1e-12 * np.abs(tw[..., 2]).min()
    t1, t2 = isotropic_torsion(net)
    assert np.abs(t1 - abs(tau)).max() < 1e-9 and np.abs(t2 + abs(tau)).max() < 1e-9
    assert np.abs(relative_curvature(net) + tau**2).max() < 1e-8
    # the generator and its sweep: columns (tau > 0, right) or rows (tau < 0, left) are Clifford translates
    polys = [f[:, j] for j in range(f.shape[1])] if tau > 0 else [f[i] for i in range(f.shape[0])]
    eps = 1 if tau > 0 else -1
    assert np.allclose(polys[0][:, :2], gen)
    for k, (a, b) in enumerate(steps):
        p, q = polys[k], polys[k + 1]
        c = q[0, 2] - p[0, 2] - eps * abs(tau) * (b * p[0, 0] - a * p[0, 1])
        assert np.abs(clifford_translation(p, a, b, c, eps, tau=abs(tau)) - q).max() < 1e-12


def test_clifford_sweep_with_heights():
    s = np.linspace(0.0, 1.0, 6)
    steps = [[0.1, 0.2], [0.05, 0.25]]
    ref = clifford_sweep(np.stack([s, 0.2 * s**2], 1), steps, 0.7)
    gen = ref.points[:, 0].copy()
    gen[:, 2] += 0.3 + 0.4 * gen[:, 0] - 0.2 * gen[:, 1]  # an i-motion keeps the torsion
    net = clifford_sweep(gen, steps, 0.7)
    assert np.abs(net.points[:, 0] - gen).max() < 1e-12
    certified(net)
    bent = gen.copy()
    bent[:, 2] += gen[:, 0] ** 3
    with pytest.raises(RegularityError, match="constant isotropic torsion"):
        clifford_sweep(bent, steps, 0.7)
    with pytest.raises(RegularityError, match="constant isotropic torsion"):
        clifford_sweep(gen, steps, 0.9)  # the right polygon, the wrong tau
    with pytest.raises(GeometryError, match="tau"):
        clifford_sweep(gen, steps, 0.0)
    with pytest.raises(DegenerateError, match="patch"):
        clifford_sweep(gen, [[1.0, 0.2]], 0.7)  # step parallel to the first generator edge


def test_tangent_planes_of_a_vertical_axis_net_are_its_conormal_planes():
    tu, tv = top_views()
    net = vertical_axis_net(tu, tv, [0.1, -0.2, 1.5, 0.3])
    g = tangent_planes(net)
    n = net.conormals.points
    assert np.allclose(g[..., :2], -n[..., :2] / n[..., 2:3])


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.integers(2, 6), st.integers(2, 6),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3), st.floats(0.05, 3.0),
)
def test_corner_heights_are_met_for_any_admissible_heights(a, b, M, N, h3, twist):
    s, t = np.linspace(0, 1, M), np.linspace(0, 1, N)
    tu, tv = np.stack([s, a * s**2], 1), np.stack([b * t**2, t], 1)
    du, dv = tu[-1] - tu[0], tv[-1] - tv[0]
    sign = np.sign(du[0] * dv[1] - du[1] * dv[0])
    h = np.array([h3[0], h3[2], h3[1] + h3[2] - h3[0] + sign * twist, h3[1]])  # twist of the top view's sign
    net = vertical_axis_net(tu, tv, h)
    assert np.abs(corner_z(net.points) - h).max() < 1e-9 * (1 + np.abs(h).max())
    t1, t2 = isotropic_torsion(net)
    assert np.ptp(t1) < 1e-8 * t1.max() and np.abs(t1[0, 0] + t2).max() < 1e-8 * t1.max()
