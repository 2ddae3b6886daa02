"""Zigzag nets (sec. 3.3, thm 9, remark 10): exact reconstruction, certificates, the torsion condition."""
import numpy as np
import pytest

from nodes.geometry.analysis import smoothness
from nodes.geometry.errors import DegenerateError, GeometryError, RegularityError, ShapeError
from nodes.geometry.lelievre import lelievre
from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.geometry.zigzag import zigzag_net, zigzag_parameter_window, zigzag_polygon

TOL = 1e-9


def reference_net(N=6):
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, 0.2 * s**2, s**2 - 0.25 + 0.3 * s**3], 1)
    v = np.stack([0.1 * s, s, s**2 + 0.2 * s**3], 1)
    n = TranslationalNet(u, v)
    return lelievre(n) + [1.0, 2.0, 3.0], n


def staircase(f):
    N = f.shape[0]
    out = []
    for i in range(N):
        out.append(f[i, i])
        if i < N - 1:
            out.append(f[i, i + 1])
    return np.array(out)


def ratio(f):
    return np.linalg.norm(f[1, 0] - f[0, 1]) / np.linalg.norm(f[1, 1] - f[0, 0])


def certified(net):
    s = smoothness(net)
    assert max(s.values()) < TOL, s


def parabola(t):
    return np.array([0.3 * t, 0.0, (0.3 * t) ** 2])


def circle(t):
    return 3.0 * np.array([np.cos(0.3 * t), np.sin(0.3 * t), 0.0])


def test_zigzag_polygon_from_callable_and_samples():
    v = np.array([0.0, -0.05, 0.0])
    z = zigzag_polygon(parabola, v, 4)
    assert z.shape == (7, 3)
    for k in range(7):
        assert np.allclose(z[k], parabola(k / 2) + (v if k % 2 == 0 else -v))
    samples = np.array([parabola(k / 2) for k in range(7)])
    assert np.array_equal(zigzag_polygon(samples, v), z)
    with pytest.raises(ShapeError, match="odd number"):
        zigzag_polygon(samples[:6], v)
    with pytest.raises(ShapeError, match="count"):
        zigzag_polygon(parabola, v)
    with pytest.raises(GeometryError, match="t = 0.5"):
        zigzag_polygon(lambda t: 1 / 0 if t == 0.5 else [t, 0, 0], v, 3)


def test_reconstructs_a_known_net_from_its_staircase():
    f, n = reference_net()
    P = n.points
    g = zigzag_net(staircase(f), P[0, 0], -2.0 * P[-1, -1], ratio(f))  # sign and length of the normals are irrelevant
    assert isinstance(g, AffineMinimalNet)
    assert np.abs(g.points - f).max() < 1e-12
    # co-normals up to the global sign (n and -n give the same net)
    assert min(np.abs(g.conormals.points - P).max(), np.abs(g.conormals.points + P).max()) < 1e-12


@pytest.mark.parametrize(
    "curve, vector", [(parabola, [0.0, -0.05, 0.0]), (circle, [0.0, 0.0, 0.2])], ids=["parabola", "circle"]
)
def test_polygon_reproduced_end_normals_met_and_certified(curve, vector):
    z = zigzag_polygon(curve, vector, 6)
    e = np.diff(z, axis=0)
    d0 = np.cross(2 * e[1] - e[3], e[0]) + [0.0, 0.0, 0.02]  # a direction, not orthogonal to e_0 on purpose
    net = zigzag_net(z, first_normal=d0)
    certified(net)
    f, P = net.points, net.conormals.points
    assert np.abs(staircase(f) - z).max() < 1e-13
    # n_00 along the component of the given direction orthogonal to f_01 - f_00
    d0p = d0 - (d0 @ e[0]) / (e[0] @ e[0]) * e[0]
    assert np.linalg.norm(np.cross(P[0, 0], d0p)) < 1e-12 * np.linalg.norm(P[0, 0]) * np.linalg.norm(d0p)
    # every star plane contains the polygon's edges: the knot planes
    for k in range(1, len(z) - 1):
        i, j = k // 2, k // 2 + k % 2
        m = P[i, j]
        assert abs(m @ e[k - 1]) < 1e-12 * np.linalg.norm(m) * np.linalg.norm(e[k - 1])
        assert abs(m @ e[k]) < 1e-12 * np.linalg.norm(m) * np.linalg.norm(e[k])


def test_given_last_normal_is_met():
    f, n = reference_net()
    P = n.points
    last = P[-1, -1] + [0.01, -0.02, 0.0]
    net = zigzag_net(staircase(f), P[0, 0], last, ratio(f), allow_singular=True)
    e = f[-1, -1] - f[-2, -1]
    lp = last - (last @ e) / (e @ e) * e
    n_end = net.conormals.points[-1, -1]
    assert np.linalg.norm(np.cross(n_end, lp)) < 1e-12 * np.linalg.norm(n_end) * np.linalg.norm(lp)


def test_the_parameter_moves_f10_on_the_knot_plane_line_and_changes_the_net():
    f, n = reference_net()
    P = n.points
    z = staircase(f)
    nets = [zigzag_net(z, P[0, 0], P[-1, -1], r * ratio(f)) for r in (0.9, 1.0, 1.1)]
    line = np.cross(P[0, 0], P[1, 1])  # the knot planes at f_00 and f_11 meet along f_01 + t line
    for r, g in zip((0.9, 1.0, 1.1), nets):
        certified(g)
        assert abs(ratio(g.points) - r * ratio(f)) < 1e-12
        d = g.points[1, 0] - g.points[0, 1]
        assert np.linalg.norm(np.cross(d, line)) < 1e-12 * np.linalg.norm(d) * np.linalg.norm(line)
        assert np.abs(staircase(g.points) - z).max() < 1e-13
    assert np.abs(nets[0].points - nets[2].points).max() > 1e-3
    # the balanced default is a valid member of the family
    certified(zigzag_net(z, P[0, 0], P[-1, -1]))


def test_torsion_signs_alternate_as_derived():
    f, _ = reference_net()
    e = np.diff(staircase(f), axis=0)
    tau = np.einsum("ik,ik->i", np.cross(e[:-2], e[1:-1]), e[2:])
    k = np.arange(1, len(e) - 1)
    assert np.array_equal(np.sign(tau), np.where(k % 2 == 0, 1.0, -1.0))


def test_an_inflected_planar_curve_raises_at_the_inflection():
    z = zigzag_polygon(lambda t: [0.3 * t, 0.0, (0.3 * t - 0.6) ** 3], [0.0, -0.05, 0.0], 6)  # inflection at t = 2
    with pytest.raises(RegularityError, match=r"stop alternating at edge 4 \(f\[2,2\]"):
        zigzag_net(z)


def test_the_mirror_phase_raises_and_reversing_fixes_it():
    z = zigzag_polygon(parabola, [0.0, 0.05, 0.0], 6)
    with pytest.raises(RegularityError, match="reverse the order"):
        zigzag_net(z)
    certified(zigzag_net(z[::-1]))


def test_degenerate_polygons_name_the_place():
    z = zigzag_polygon(parabola, [0.0, -0.05, 0.0], 5)
    flat = z.copy()
    flat[:, 1] = 0.0  # a planar polygon: knot planes all parallel
    with pytest.raises(DegenerateError, match="coplanar"):
        zigzag_net(flat)
    dup = z.copy()
    dup[3] = dup[2]
    with pytest.raises(DegenerateError, match=r"vertices 2 and 3 \(f\[1,1\], f\[1,2\]\) coincide"):
        zigzag_net(dup)
    col = z.copy()
    col[3] = 2 * col[2] - col[1]
    with pytest.raises(DegenerateError, match=r"vertex 2 \(f\[1,1\]\) are collinear"):
        zigzag_net(col)
    with pytest.raises(DegenerateError, match="first_normal is parallel"):
        zigzag_net(z, first_normal=z[1] - z[0])
    with pytest.raises(ShapeError, match="odd number"):
        zigzag_net(z[:-1])
    with pytest.raises(GeometryError, match="parameter"):
        zigzag_net(z, parameter=-1.0)
    with pytest.raises(ShapeError, match="required"):
        zigzag_net(z[:3])


def test_singular_members_are_refused_unless_allowed():
    f, n = reference_net()
    P = n.points
    z = staircase(f)
    with pytest.raises(RegularityError, match="not star-shaped"):
        zigzag_net(z, P[0, 0], P[-1, -1], 0.3 * ratio(f))
    g = zigzag_net(z, P[0, 0], P[-1, -1], 0.3 * ratio(f), allow_singular=True)
    assert smoothness(g)["star_planarity"] < TOL


@pytest.mark.parametrize(
    "curve, vector", [(parabola, [0.0, -0.05, 0.0]), (circle, [0.0, 0.0, 0.2])], ids=["parabola", "circle"]
)
def test_the_parameter_window_is_exact(curve, vector):
    z = zigzag_polygon(curve, vector, 6)
    win = zigzag_parameter_window(z)
    assert len(win) >= 1
    for lo, hi in win:
        hi_ = hi if np.isfinite(hi) else 4 * lo
        for r in np.linspace(lo, hi_, 7)[1:-1]:
            certified(zigzag_net(z, parameter=r))
        for r in (lo * (1 - 1e-3), hi * (1 + 1e-3)):
            if 0 < r < np.inf and not any(a < r < b for a, b in win):
                with pytest.raises(RegularityError, match="regular nets for parameter in"):
                    zigzag_net(z, parameter=r)
    # the balanced default lies in the window
    f = zigzag_net(z).points
    assert any(a < ratio(f) < b for a, b in win)


def test_the_window_contains_the_true_parameter_of_a_known_net():
    f, n = reference_net()
    P = n.points
    win = zigzag_parameter_window(staircase(f), P[0, 0], P[-1, -1])
    assert any(a < ratio(f) < b for a, b in win)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

coef = st.floats(-0.5, 0.5, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(coef, coef, coef, coef, st.tuples(coef, coef, coef), st.integers(2, 7))
def test_zigzag_round_trip_on_random_lelievre_nets(p, q, r, t, shift, N):
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, p * s**2, s**2 - 0.25 + q * s**3], 1) + 0.1 * np.array(shift)
    v = np.stack([r * s, s, s**2 + t * s**3], 1)
    n = TranslationalNet(u, v)
    f, P = lelievre(n), n.points
    g = zigzag_net(staircase(f), P[0, 0], P[-1, -1], ratio(f), allow_singular=True)
    assert np.abs(g.points - f).max() < 1e-9 * (1 + np.abs(f).max())
