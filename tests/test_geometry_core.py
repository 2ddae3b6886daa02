"""Curves, translational nets, co-normals, affine maps and tessellation, checked by their theorems."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nodes.geometry import (
    AffineMinimalNet,
    DegenerateError,
    GeometryError,
    NonFiniteError,
    RegularityError,
    ShapeError,
    TranslationalNet,
    affine_map_to_corners,
    affine_normals,
    apply_affine,
    bilinear_mesh,
    conormal_determinants,
    conormals,
    ellipse_arc,
    enneper,
    fit_corners,
    gauss_image,
    hyperbola,
    lelievre,
    lelievre_net,
    line,
    parabola,
    patch_axes,
    polyline,
    rulings,
    shift_origin,
    singular_faces,
    smoothness,
    subdivide_4pt,
    thomsen_type1,
    translational_net,
)


def bilinear(f, i, j, s, t):
    return (1 - s) * (1 - t) * f[i, j] + s * (1 - t) * f[i + 1, j] + (1 - s) * t * f[i, j + 1] + s * t * f[i + 1, j + 1]


def same_up_to_translation(a, b, tol=1e-11):
    d = (a - a.reshape(-1, 3)[0]) - (b - b.reshape(-1, 3)[0])
    return np.abs(d).max() <= tol * max(1.0, np.abs(a).max())


# ------------------------------------------------------------------ curves


def test_conics_lie_on_their_curves():
    c = np.array([1.0, 2.0, 3.0])
    a, b = np.array([2.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0])
    circ = ellipse_arc(c, a, b, 0.0, math.pi, 9)
    assert circ.shape == (9, 3) and np.allclose(np.linalg.norm(circ - c, axis=1), 2.0)
    assert np.allclose(circ[[0, -1]], [c + a, c - a])
    h = hyperbola(c, [0, 0, 1.0], [0, 1.0, 0], -2, 2, 11) - c
    assert np.allclose(h[:, 2] ** 2 - h[:, 1] ** 2, 1.0) and (h[:, 2] > 0).all()
    p = parabola(c, [1.0, 0, 0], [0, 0, 1.0], -1, 1, 5) - c
    assert np.allclose(p[:, 2], p[:, 0] ** 2)
    assert np.allclose(line([0, 0, 0], [1, 1, 1], 4)[1], [1 / 3] * 3)


@pytest.mark.parametrize(
    "call, err, pattern",
    [
        (lambda: line([0, 0, 0], [1, 0, 0], 1), ShapeError, "samples"),
        (lambda: line([0, 0, 0], [0, 0, 0]), DegenerateError, "coincide"),
        (lambda: ellipse_arc([0, 0, 0], [1, 0, 0], [0, 1, 0], 1.0, 1.0), GeometryError, "t_max > t_min"),
        (lambda: ellipse_arc([0, 0, 0], [1, 0, 0], [2, 0, 0]), DegenerateError, "linearly independent"),
        (lambda: ellipse_arc([0, 0, 0], [1, 0, 0], [0, 1, 0], samples=0), ShapeError, "samples"),
        (lambda: hyperbola([0, 0, np.nan], [1, 0, 0], [0, 1, 0]), NonFiniteError, "center"),
        (lambda: parabola([0, 0, 0], [1, 0, 0], [0, 1, 0], 0, np.inf), NonFiniteError, "finite"),
        (lambda: polyline([[0, 0, 0]]), ShapeError, "at least 2"),
        (lambda: polyline([[0, 0, 0], [1, 0, 0], [1, 0, 0]]), DegenerateError, "points 1 and 2"),
        (lambda: polyline([[0, 0, 0], [1, np.nan, 0]]), NonFiniteError, r"\(1, 1\)"),
        (lambda: polyline([[0, 0], [1, 0]]), ShapeError, "shape"),
        (lambda: subdivide_4pt([[0, 0, 0], [1, 0, 0]], levels=-1), ShapeError, "levels"),
        (lambda: subdivide_4pt([[0, 0, 0], [1, 0, 0]], w=np.nan), NonFiniteError, "w"),
    ],
)
def test_curve_errors_name_the_quantity(call, err, pattern):
    with pytest.raises(err, match=pattern):
        call()


def cubic(t, c):
    return np.stack([c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3 for c in c], axis=-1)


@settings(max_examples=20, deadline=None)
@given(
    coef=st.lists(st.floats(-3, 3), min_size=12, max_size=12),
    K=st.integers(4, 9),
    levels=st.integers(1, 3),
)
def test_subdivision_reproduces_cubics_and_interpolates(coef, K, levels):
    c = np.array(coef).reshape(3, 4)
    t = np.arange(K, dtype=float)
    p = cubic(t, c)
    assume(np.linalg.norm(np.diff(p, axis=0), axis=1).min() > 1e-6)
    q = subdivide_4pt(p, levels)
    assert q.shape == ((K - 1) * 2**levels + 1, 3)
    assert np.array_equal(q[:: 2**levels], p)  # interpolatory
    fine = np.linspace(0.0, K - 1.0, q.shape[0])
    assert np.allclose(q, cubic(fine, c), atol=1e-9 * (1 + np.abs(p).max()))  # cubic precision, ends included


def test_subdivision_end_rule_weights_and_small_inputs():
    p = np.eye(4, 3) * 16.0  # rows e0, e1, e2, 0 scaled
    p[3] = [1.0, 1.0, 1.0]
    q = subdivide_4pt(p)
    assert np.allclose(q[1], (5 * p[0] + 15 * p[1] - 5 * p[2] + p[3]) / 16)
    assert np.allclose(q[3], (-p[0] + 9 * p[1] + 9 * p[2] - p[3]) / 16)
    two = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    assert np.allclose(subdivide_4pt(two, 2)[:, 0], [0, 0.5, 1, 1.5, 2])  # linear
    t = np.arange(3.0)
    three = np.stack([t, t**2, 0 * t], axis=1)
    q3 = subdivide_4pt(three, 2)
    assert np.allclose(q3[:, 1], q3[:, 0] ** 2)  # quadratic precision with three points
    z = subdivide_4pt(three, 0)
    assert np.array_equal(z, three) and z is not three
    # w changes the interior rule: w = 0 is linear interpolation
    assert np.allclose(subdivide_4pt(three, 1, w=0.0)[1], (three[0] + three[1]) / 2)


# ------------------------------------------------------------------ translational nets


def test_translational_net_and_its_errors():
    n = translational_net([[0, 0, 1], [1, 0, 1]], [[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    assert isinstance(n, TranslationalNet) and n.shape == (2, 3)
    with pytest.raises(DegenerateError, match=r"v.*points 0 and 1"):
        translational_net([[0, 0, 1], [1, 0, 1]], [[0, 0, 0], [0, 0, 0]])
    with pytest.raises(ShapeError, match="u"):
        translational_net([[0, 0, 1]], [[0, 0, 0], [0, 1, 0]])


def test_thomsen_eq6_is_translational_and_matches_formula():
    alpha = 0.6
    n = thomsen_type1(alpha, (-1.0, 1.0), (-0.5, 0.7), 7, 5)
    u = np.linspace(-1.0, 1.0, 7)[:, None]
    v = np.linspace(-0.5, 0.7, 5)[None, :]
    ref = np.stack(
        [np.sin(u) + 0 * v, np.sinh(v) + 0 * u, -(np.cos(u) + np.sin(alpha) * np.cosh(v)) / np.cos(alpha)], axis=-1
    )
    assert np.allclose(n.points, ref, atol=1e-14)
    # translational: n_ij + n_{i+1,j+1} = n_{i+1,j} + n_{i,j+1}
    p = n.points
    assert np.abs(p[:-1, :-1] + p[1:, 1:] - p[1:, :-1] - p[:-1, 1:]).max() < 1e-14
    # the smooth determinant det(n, n_u, n_v) = -(cosh v + sin a cos u)/cos a < 0: no singular faces
    assert (conormal_determinants(thomsen_type1(alpha)) < 0).all()


@pytest.mark.parametrize("alpha", [0.0, -0.1, math.pi / 2, 2.0])
def test_thomsen_alpha_out_of_range(alpha):
    with pytest.raises(GeometryError, match="alpha"):
        thomsen_type1(alpha)


def test_enneper_eq7_and_range_errors():
    n = enneper((-1, 1), (-1, 1), 3, 3)
    assert np.allclose(n.points[0, 2], [-1, 1, 1 + 1 - 0.25])
    assert len(singular_faces(enneper())) == 0
    with pytest.raises(GeometryError, match="range"):
        enneper((1, -1))
    with pytest.raises(ShapeError, match="count"):
        enneper(u_count=1)


# ------------------------------------------------------------------ Lelievre-related theorems


def star_shaped_net(seed, M=6, N=7):
    rng = np.random.default_rng(seed)
    u = np.arange(M)[:, None] * [0.4, 0.0, 0.0] + [-1.0, 0.0, 3.0] + 0.08 * rng.standard_normal((M, 3))
    v = np.arange(N)[:, None] * [0.0, 0.4, 0.0] + [0.0, -1.2, 0.0] + 0.08 * rng.standard_normal((N, 3))
    n = TranslationalNet(u, v)
    assert len(singular_faces(n)) == 0
    return n


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shift_origin_adds_v_cross_reflected_n(seed):
    # Sec. 3 prints f' = f + v x n.  With eq. 5 as printed the true relation is
    # f'_ij = f_ij + v x (n^1_i - n^2_j) + const: (n + v) x (n' + v) = n x n' + v x (n' - n)
    # along i, but the reversed factor order along j flips the sign of the v x (n' - n) term.
    n = star_shaped_net(seed)
    vec = np.array([0.3, -0.2, 0.5])
    f = lelievre(n)
    f2 = lelievre(shift_origin(n, vec))
    reflected = n.u[:, None, :] - n.v[None, :, :]
    assert same_up_to_translation(f2, f + np.cross(vec, reflected))
    assert not same_up_to_translation(f2, f + np.cross(vec, n.points), tol=1e-3)
    # v x (n^1 - n^2) is a flat net in the plane orthogonal to v
    assert np.abs(np.cross(vec, reflected) @ vec).max() < 1e-13


def test_singular_faces_of_a_non_star_shaped_net():
    # fig. 3: seen from the origin the cylinder over the circle folds over; the faces in its
    # "attached shadow" (det(n, n_u, n_v) ~ -(1 + 2 sin s) > 0, s < -pi/6) flip orientation
    u = ellipse_arc([0, 0, 2.0], [1.0, 0, 0], [0, 0, 1.0], -2.0, 2.0, 9)
    v = line([0, -1.0, 0], [0, 1.0, 0], 7)
    n = TranslationalNet(u, v)
    d = conormal_determinants(n)
    bad = singular_faces(n)
    assert 0 < len(bad) < d.size
    flipped = np.argwhere(np.sign(d) != np.sign(np.median(d)))
    assert {tuple(x) for x in bad} == {tuple(x) for x in flipped}
    assert len(singular_faces(thomsen_type1(0.6))) == 0


# ------------------------------------------------------------------ co-normals and affine normals


@pytest.mark.parametrize("seed", [0, 3])
def test_conormals_round_trip(seed):
    n = star_shaped_net(seed)
    f = lelievre(n)
    m, orient = conormals(f, return_orientation=True)
    assert orient == 1
    assert same_up_to_translation(lelievre(m), f)
    # n is recovered up to the global sign
    d = min(np.abs(m.points - n.points).max(), np.abs(m.points + n.points).max())
    assert d < 1e-10


def test_conormals_of_thomsen_and_of_a_non_star_shaped_net():
    f = lelievre(thomsen_type1(0.9, u_count=8, v_count=6))
    assert same_up_to_translation(lelievre(conormals(f)), f)
    u = ellipse_arc([0, 0, 2.0], [1.0, 0, 0], [0, 0, 1.0], -2.0, 2.0, 9)
    n = TranslationalNet(u, line([0, -1.0, 0], [0, 1.0, 0], 7))
    from nodes.geometry import SingularFacesWarning

    with pytest.warns(SingularFacesWarning):
        g = lelievre(n)
    assert same_up_to_translation(lelievre(conormals(g), warn=False), g)  # signs restored across singular faces


def test_conormals_mirror_image_and_rejections():
    f = lelievre(star_shaped_net(1))
    mirrored = f * np.array([1.0, 1.0, -1.0])
    m, orient = conormals(mirrored, return_orientation=True)
    assert orient == -1 and same_up_to_translation(lelievre(m), -mirrored)
    bent = f.copy()
    bent[2, 3] += [0.0, 0.01, 0.0]
    with pytest.raises(RegularityError, match="not affine minimal"):
        conormals(bent)
    assert isinstance(conormals(bent, rtol=None), TranslationalNet)  # least-squares fit on request
    flat = np.stack([*np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij"), np.zeros((3, 3))], axis=-1)
    with pytest.raises(DegenerateError, match=r"patch \(i, j\) = \(0, 0\) is flat"):
        conormals(flat)


@pytest.mark.parametrize("make", [lambda: star_shaped_net(2), lambda: thomsen_type1(0.6, u_count=6, v_count=5)])
def test_affine_normals_eq9(make):
    n = make()
    f = lelievre(n)
    a = affine_normals(f, n)
    p = n.points
    for corner in (p[:-1, :-1], p[1:, :-1], p[1:, 1:], p[:-1, 1:]):
        assert np.allclose(np.einsum("ijk,ijk->ij", corner, a), 1.0, atol=1e-11)
    # the axes are the normals of the faces of n (Remark 5) and parallel to patch_axes
    ax = patch_axes(f)
    unit = a / np.linalg.norm(a, axis=-1, keepdims=True)
    assert np.allclose(np.abs(np.einsum("ijk,ijk->ij", unit, ax)), 1.0)
    assert np.abs(np.einsum("ijk,ijk->ij", ax, p[1:, :-1] - p[:-1, :-1])).max() < 1e-10
    with pytest.raises(ShapeError, match="shape"):
        affine_normals(f, n.points[:-1])


def test_patch_axes_and_gauss_image_errors():
    flat = np.stack([*np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij"), np.zeros((3, 3))], axis=-1)
    with pytest.raises(DegenerateError, match=r"\(0, 0\).*parallelogram"):
        patch_axes(flat)
    g = gauss_image(thomsen_type1(0.6, u_count=4, v_count=4))
    assert np.allclose(np.linalg.norm(g, axis=-1), 1.0)
    p = np.ones((2, 2, 3))
    p[1, 0] = 0.0
    with pytest.raises(DegenerateError, match=r"\(1, 0\)"):
        gauss_image(p)


# ------------------------------------------------------------------ affine maps


def test_affine_map_to_corners_keeps_smoothness():
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=7))
    target = np.array([[0.0, 0, 0], [10, 0, 1], [10, 8, 4], [0, 8, -1]])
    g = affine_map_to_corners(f, target)
    assert np.allclose([g[0, 0], g[-1, 0], g[-1, -1], g[0, -1]], target)
    s = smoothness(g)
    assert s["star_planarity"] < 1e-10 and s["conoidal"] < 1e-10 and s["c1_angle"] < 1e-9


def test_apply_affine_carries_the_conormals():
    net = lelievre_net(star_shaped_net(4))
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.5, 0.1], [0.3, 0.0, 0.8]])
    out = apply_affine(net, A, [1.0, 2.0, 3.0])
    assert isinstance(out, AffineMinimalNet)
    assert np.allclose(out.points, net.points @ A.T + [1.0, 2.0, 3.0])
    assert same_up_to_translation(lelievre(out.conormals), out.points)
    assert apply_affine(net, np.diag([1.0, 1.0, -1.0])).conormals is None  # orientation reversed
    with pytest.raises(ShapeError, match="A"):
        apply_affine(net, np.eye(2))


def test_fit_corners_general_and_coplanar():
    rng = np.random.default_rng(7)
    src = rng.standard_normal((4, 3))
    A0, t0 = rng.standard_normal((3, 3)), rng.standard_normal(3)
    A, t = fit_corners(src, src @ A0.T + t0)
    assert np.allclose(A, A0) and np.allclose(t, t0)
    # coplanar source: the plane's normal direction is kept, consistent targets are met
    sq = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    tgt = sq * [2.0, 3.0, 0.0] + [0, 0, 5.0]
    A, t = fit_corners(sq, tgt)
    assert np.allclose(sq @ A.T + t, tgt)
    assert np.allclose(A @ [0, 0, 1.0], [0, 0, 1.0])
    with pytest.raises(ShapeError, match=r"\(4, 3\)"):
        fit_corners(sq[:3], tgt[:3])


# ------------------------------------------------------------------ tessellation


@pytest.mark.parametrize("k", [1, 3])
def test_bilinear_mesh_is_exact_and_watertight(k):
    f = lelievre(thomsen_type1(0.6, u_count=5, v_count=4))
    M, N = f.shape[:2]
    V, T, Nv = bilinear_mesh(f, k)
    R, C = (M - 1) * k + 1, (N - 1) * k + 1
    assert V.shape == (R * C, 3) and Nv.shape == (R * C, 3) and T.shape == (2 * (R - 1) * (C - 1), 3)
    assert T.dtype == np.int32 and T.min() == 0 and T.max() == R * C - 1  # 32-bit below 2^31 vertices
    G = V.reshape(R, C, 3)
    # every grid point lies on its patch, from either side at patch borders
    for I in range(R):  # noqa: E741 - I, J: a grid point; i, j: its patch
        for J in range(C):
            i, j = min(I // k, M - 2), min(J // k, N - 2)
            assert np.allclose(G[I, J], bilinear(f, i, j, I / k - i, J / k - j), atol=1e-13)
            if I % k == 0 and 0 < I < R - 1:
                assert np.allclose(G[I, J], bilinear(f, i - 1, j, 1.0, J / k - j), atol=1e-13)
    # watertight disk: each interior edge in two triangles, boundary edges once, Euler characteristic 1
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert set(counts.tolist()) <= {1, 2}
    assert (counts == 1).sum() == 2 * ((R - 1) + (C - 1))
    assert len(V) - len(counts) + len(T) == 1
    # unit normals, equal to the exact x_s x x_t and consistent with the triangle orientation
    assert np.allclose(np.linalg.norm(Nv, axis=1), 1.0)
    tn = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    assert (np.einsum("ij,ij->i", tn, Nv[T[:, 0]]) > 0).all()
    i, j, s, t = 1, 2, 1 / 3, 0.0
    xs = (1 - t) * (f[i + 1, j] - f[i, j]) + t * (f[i + 1, j + 1] - f[i, j + 1])
    xt = (1 - s) * (f[i, j + 1] - f[i, j]) + s * (f[i + 1, j + 1] - f[i + 1, j])
    nn = np.cross(xs, xt)
    if k == 3:
        assert np.allclose(Nv.reshape(R, C, 3)[i * k + 1, j * k], nn / np.linalg.norm(nn))
    # the net's own vertices are grid points bit for bit; every normal is the owning patch's x_s x x_t
    assert np.array_equal(G[::k, ::k], f)
    I, J = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")  # noqa: E741 - grid points, as above
    i, j = np.minimum(I // k, M - 2), np.minimum(J // k, N - 2)
    s, t = (I / k - i)[..., None], (J / k - j)[..., None]
    xs = (1 - t) * (f[i + 1, j] - f[i, j]) + t * (f[i + 1, j + 1] - f[i, j + 1])
    xt = (1 - s) * (f[i, j + 1] - f[i, j]) + s * (f[i + 1, j + 1] - f[i + 1, j])
    nn = np.cross(xs, xt)
    assert np.allclose(Nv.reshape(R, C, 3), nn / np.linalg.norm(nn, axis=-1, keepdims=True), atol=1e-14)


def test_bilinear_mesh_normals_agree_across_c1_borders():
    f = lelievre(thomsen_type1(0.6, u_count=5, v_count=5))
    k = 2
    _, _, Nv = bilinear_mesh(f, k)
    Nv = Nv.reshape(9, 9, 3)
    # at the border row I = 2 (patch rows 0 | 1) recompute from the lower patch (s = 1)
    for J in range(9):
        j, t = min(J // k, 3), J / k - min(J // k, 3)
        xs = (1 - t) * (f[1, j] - f[0, j]) + t * (f[1, j + 1] - f[0, j + 1])
        xt = f[1, j + 1] - f[1, j]
        nn = np.cross(xs, xt)
        assert np.allclose(Nv[2, J], nn / np.linalg.norm(nn), atol=1e-12)


def test_bilinear_mesh_errors():
    f = lelievre(thomsen_type1(0.6, u_count=3, v_count=3))
    with pytest.raises(ShapeError, match="k"):
        bilinear_mesh(f, 0)
    g = f.copy()
    g[1, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"\(1, 1, 0\)"):
        bilinear_mesh(g)


def test_rulings_are_straight_lines_of_the_patches():
    f = lelievre(thomsen_type1(0.6, u_count=4, v_count=3))
    L = rulings(f, 2)
    P = 3 * 2
    assert L.shape == (2 * 2 * P, 2, 3)
    c = [0.25, 0.75]
    # the first block: s = c fixed, t from 0 to 1, patches in (i, j) order
    for idx, (i, j, kk) in enumerate((i, j, kk) for i in range(3) for j in range(2) for kk in range(2)):
        seg = L[idx]
        assert np.allclose(seg[0], bilinear(f, i, j, c[kk], 0.0)) and np.allclose(seg[1], bilinear(f, i, j, c[kk], 1.0))
        assert np.allclose(0.5 * (seg[0] + seg[1]), bilinear(f, i, j, c[kk], 0.5))  # the ruling is on the patch
        seg = L[2 * P + idx]
        assert np.allclose(seg[0], bilinear(f, i, j, 0.0, c[kk])) and np.allclose(seg[1], bilinear(f, i, j, 1.0, c[kk]))
    with pytest.raises(ShapeError, match="count"):
        rulings(f, 0)


# ------------------------------------------------------------------ docstring examples


def test_every_public_kernel_module_shows_examples():
    """pytest --doctest-modules (pyproject) runs them; each public module of the kernel has some."""
    import nodes.geometry

    modules = Path(nodes.geometry.__file__).parent.glob("*.py")
    bare = [p.name for p in modules if not p.name.startswith("_") and ">>>" not in p.read_text(encoding="utf-8")]
    assert bare == []


def test_lelievre_warns_about_singular_faces_and_still_returns_the_net():
    import warnings

    from nodes.geometry import SingularFacesWarning

    u = ellipse_arc([0, 0, 2.0], [1.0, 0, 0], [0, 0, 1.0], -2.0, 2.0, 9)
    n = TranslationalNet(u, line([0, -1.0, 0], [0, 1.0, 0], 7))
    with pytest.warns(SingularFacesWarning, match=r"not star-shaped .* first \(i, j\) = \(\d, \d\)") as rec:
        f = lelievre(n)
    assert f.shape == (9, 7, 3) and np.isfinite(f).all()
    faces = rec[0].message.faces
    assert {tuple(x) for x in faces} == {tuple(x) for x in singular_faces(n)}
    with pytest.warns(SingularFacesWarning):
        lelievre_net(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lelievre(n, warn=False)
        lelievre(thomsen_type1(0.6))  # star-shaped: silent
    # the determinants by the two-product formula agree with det(n_ij, n_i+1,j, n_i,j+1) from the points
    p = n.points
    direct = np.einsum("...k,...k->...", p[:-1, :-1], np.cross(p[1:, :-1], p[:-1, 1:]))
    assert np.abs(conormal_determinants(n) - direct).max() < 1e-13
