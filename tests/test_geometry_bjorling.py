"""Affine Björling (sec. 3.1, thm 7) and diagonal strips (sec. 3.2): formulas checked on known nets, certificates."""
import numpy as np
import pytest

from nodes.geometry.analysis import smoothness, star_planarity
from nodes.geometry.bjorling import (
    bjorling,
    diagonal_strip,
    initial_axes,
    initial_diagonal_normals,
    offset_axes,
    offset_normals,
)
from nodes.geometry.errors import DegenerateError, NonFiniteError, RegularityError, ShapeError
from nodes.geometry.lelievre import lelievre
from nodes.geometry.types import AffineMinimalNet, TranslationalNet

TOL = 1e-9


def reference_net(N=6):
    """Lelievre net of a perturbed Enneper co-normal net (eq. 7): regular, no symmetry."""
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, 0.2 * s**2, s**2 - 0.25 + 0.3 * s**3], 1)
    v = np.stack([0.1 * s, s, s**2 + 0.2 * s**3], 1)
    n = TranslationalNet(u, v)
    return lelievre(n) + [1.0, 2.0, 3.0], n


def printed_axes(f, P):
    """a_ij = det(n_ij, n_i,j+1, n_i+1,j)^-1 (f_ij - f_i+1,j - f_i,j+1 + f_i+1,j+1) (sec. 3.1, as printed)."""
    det = np.linalg.det(np.stack([P[:-1, :-1], P[:-1, 1:], P[1:, :-1]], axis=-2))
    return (f[:-1, :-1] - f[1:, :-1] - f[:-1, 1:] + f[1:, 1:]) / det[..., None]


def diag(a):
    return np.array([a[i, i] for i in range(min(a.shape[:2]))])


def certified(net, tol=TOL):
    s = smoothness(net)
    assert s["star_planarity"] < tol and s["conoidal"] < tol and s["c1_angle"] < tol, s


def helix(N=7):
    t = np.linspace(0.0, 1.2, N)
    return np.stack([2 * np.cos(t), 2 * np.sin(t), 0.2 * t], axis=1)


# ----------------------------------------------------------------------------- the printed formulas


def test_printed_formulas_8_9_10_12_hold_on_a_lelievre_net():
    f, n = reference_net()
    P = n.points
    df = np.diff(diag(f), axis=0)
    nd = diag(P)
    # (8)
    assert np.abs(np.einsum("ik,ik->i", nd[:-1] + nd[1:], df)).max() < 1e-14
    # (9): <n, a_ij> = 1 at the four corners of every patch
    a = printed_axes(f, P)
    for corner in (P[:-1, :-1], P[1:, :-1], P[:-1, 1:], P[1:, 1:]):
        assert np.abs(np.einsum("ijk,ijk->ij", a, corner) - 1).max() < 1e-12
    ad = diag(a)
    # (10)
    for i in range(len(ad) - 1):
        A = np.array([ad[i], ad[i + 1] - ad[i], df[i]])
        x = np.linalg.solve(A, [1.0, 0.0, -nd[i] @ df[i]])
        assert np.abs(x - nd[i + 1]).max() < 1e-10
    # (12)
    sub = 0.5 * (nd[:-1] + nd[1:] - np.cross(ad, df))
    assert np.abs(sub - np.array([P[i + 1, i] for i in range(len(sub))])).max() < 1e-14
    # sec. 3.2 initial axes: <a, n_ii> = <a, n_i+1,i+1> = 1
    a0 = initial_axes(nd)
    assert np.abs(np.einsum("ik,ik->i", a0, nd[:-1]) - 1).max() < 1e-12
    assert np.abs(np.einsum("ik,ik->i", a0, nd[1:]) - 1).max() < 1e-12


def test_bjorling_reconstructs_the_net_from_its_diagonal_data():
    f, n = reference_net()
    P = n.points
    ad = diag(printed_axes(f, P))
    last = P[-1, -1] / (P[-1, -1] @ P[-1, -1])  # any a_NN with <a_NN, n_NN> = 1
    g = bjorling(diag(f), ad, first_normal=3.7 * P[0, 0], last_axis=last)
    assert isinstance(g, AffineMinimalNet)
    assert np.abs(g.points - f).max() < 1e-11
    assert np.abs(g.conormals.points - P).max() < 1e-10
    # the N-th row of the axes is the same as last_axis
    g2 = bjorling(diag(f), np.vstack([ad, last]), first_normal=P[0, 0])
    assert np.abs(g2.points - f).max() < 1e-11


def test_bjorling_output_is_certified_and_meets_the_given_axes():
    f, n = reference_net()
    P = n.points
    ad = diag(printed_axes(f, P))
    g = bjorling(diag(f), ad, first_normal=P[0, 0] + [0.003, 0.0, 0.0])
    certified(g)
    assert np.abs(diag(g.points) - diag(f)).max() < 1e-13  # the diagonal is reproduced
    got = diag(printed_axes(g.points, g.conormals.points))
    assert np.abs(got - ad).max() < 1e-9 * np.abs(ad).max()  # eq. 9 normalisation, not just direction
    tw = g.points[:-1, :-1] - g.points[1:, :-1] - g.points[:-1, 1:] + g.points[1:, 1:]
    twd = diag(tw)
    assert np.abs(np.cross(twd, ad)).max() < 1e-9 * np.abs(twd).max() * np.abs(ad).max()


def test_the_family_is_three_dimensional():
    f, n = reference_net(5)
    P = n.points
    ad = diag(printed_axes(f, P))
    n0 = P[0, 0]
    e1 = np.cross(n0, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n0, e1)
    e2 /= np.linalg.norm(e2)
    nl = P[-1, -1]
    a_star = nl / (nl @ nl)
    w = np.cross(ad[-1], f[-1, -1] - f[-2, -2])  # direction of the line n_NN moves on
    w /= np.linalg.norm(w)

    def net(x):
        g = bjorling(diag(f), ad, first_normal=n0 + 0.02 * np.linalg.norm(n0) * (x[0] * e1 + x[1] * e2),
                     last_axis=a_star + 0.02 * np.linalg.norm(a_star) * x[2] * w)
        certified(g)
        assert np.abs(diag(g.points) - diag(f)).max() < 1e-12
        return g.points.ravel()

    h = 1e-4
    J = np.column_stack([(net(h * e) - net(-h * e)) / (2 * h) for e in np.eye(3)])
    sv = np.linalg.svd(J, compute_uv=False)
    assert sv[-1] > 1e-3 * sv[0], sv
    # and each parameter alone changes the net
    base = net(np.zeros(3))
    for e in np.eye(3):
        assert np.abs(net(0.5 * e) - base).max() > 1e-5


def test_default_end_choices_are_deterministic_and_valid():
    f, n = reference_net()
    P = n.points
    ad = diag(printed_axes(f, P))
    g = bjorling(diag(f), ad, first_normal=P[0, 0])  # last: nearest point on the solution line
    certified(g)
    assert np.abs(g.points - f).max() < 1e-3  # close to the original (the last normal moved a little)
    assert np.array_equal(g.points, bjorling(diag(f), ad, first_normal=P[0, 0]).points)


def test_regularity_condition_11_is_enforced_with_the_index():
    f, n = reference_net()
    P = n.points
    ad = diag(printed_axes(f, P)).copy()
    df = f[3, 3] - f[2, 2]
    ad[3] = 2.0 * ad[2] + 0.3 * df  # a_33 - a_22 in span(a_22, f_33 - f_22)
    with pytest.raises(RegularityError, match=r"\(11\) fails at i = 2"):
        bjorling(diag(f), ad, first_normal=P[0, 0])
    ad = diag(printed_axes(f, P))
    with pytest.raises(RegularityError, match=r"at i = 4:.*last_axis"):
        bjorling(diag(f), ad, first_normal=P[0, 0], last_axis=3.0 * ad[-1])
    with pytest.raises(RegularityError, match="orthogonal to a_00"):
        bjorling(diag(f), ad, first_normal=np.cross(ad[0], [1.0, 0.0, 0.0]))


def test_singular_nets_are_refused_unless_allowed():
    f, n = reference_net()
    P = n.points
    ad = diag(printed_axes(f, P))
    bad = P[0, 0] + [0.0, 0.0, 0.3 * np.linalg.norm(P[0, 0])]
    with pytest.raises(RegularityError, match=r"not star-shaped at face \(i, j\)"):
        bjorling(diag(f), ad, first_normal=bad)
    g = bjorling(diag(f), ad, first_normal=bad, allow_singular=True)
    assert smoothness(g)["star_planarity"] < TOL  # still an A-net, with singular edges


def test_bad_input_is_named():
    f, n = reference_net()
    ad = diag(printed_axes(f, n.points))
    with pytest.raises(ShapeError, match="diagonal_axes"):
        bjorling(diag(f), ad[:-2])
    with pytest.raises(ShapeError, match="not both"):
        bjorling(diag(f), np.vstack([ad, ad[-1]]), last_axis=ad[-1])
    p = diag(f).copy()
    p[2] = np.nan
    with pytest.raises(NonFiniteError, match="diagonal_points"):
        bjorling(p, ad)
    p = diag(f).copy()
    p[3] = p[2]
    with pytest.raises(DegenerateError, match="knots 2 and 3 coincide"):
        bjorling(p, ad)
    z = ad.copy()
    z[1] = 0
    with pytest.raises(DegenerateError, match="i = 1"):
        bjorling(diag(f), z)


def test_a_perturbed_net_fails_the_certificates():
    f, _ = reference_net()
    g = f.copy()
    g[2, 3] += [0.0, 0.0, 1e-3]
    assert star_planarity(g).max() > 1e-3


# ----------------------------------------------------------------------------- sec. 3.2


def test_initial_and_offset_normals_keep_eq_8():
    f = helix()
    df = np.diff(f, axis=0)
    n = initial_diagonal_normals(f)
    assert np.allclose(np.linalg.norm(n, axis=1), np.linalg.norm(n[0]))
    assert np.abs(np.einsum("ik,ik->i", n[:-1] + n[1:], df)).max() < 1e-13
    m = offset_normals(n, f, np.linspace(-0.2, 0.3, len(f)))
    assert np.abs(m - n).max() > 0.1
    assert np.abs(np.einsum("ik,ik->i", m[:-1] + m[1:], df)).max() < 1e-13
    # interior offsets are along (f_i-1 - f_i) x (f_i+1 - f_i)
    b = np.cross(f[1] - f[2], f[3] - f[2])
    assert np.linalg.norm(np.cross(m[2] - n[2], b)) < 1e-12
    # the default scale makes |n_ii x n_i+1,i+1| ~ |f_i+1,i+1 - f_ii|
    r = np.linalg.norm(np.cross(n[:-1], n[1:]), axis=1) / np.linalg.norm(df, axis=1)
    assert abs(np.median(r) - 1) < 1e-12


def test_initial_and_offset_axes_keep_eq_9():
    f = helix()
    n = offset_normals(initial_diagonal_normals(f), f, 0.1)
    a = initial_axes(n)
    b = offset_axes(a, n, np.linspace(0.0, 0.4, len(a)))
    assert np.abs(b - a).max() > 0.1
    for x in (a, b):
        assert np.abs(np.einsum("ik,ik->i", x, n[:-1]) - 1).max() < 1e-12
        assert np.abs(np.einsum("ik,ik->i", x, n[1:]) - 1).max() < 1e-12


@pytest.mark.parametrize("no, ao", [(None, None), (0.1, None), (-0.1, 0.05), (np.linspace(0, 0.2, 7), 0.1)])
def test_diagonal_strip_is_certified_and_equals_bjorling(no, ao):
    f = helix()
    net = diagonal_strip(f, no, ao)
    certified(net)
    assert np.abs(diag(net.points) - f).max() < 1e-13
    n = initial_diagonal_normals(f)
    if no is not None:
        n = offset_normals(n, f, no)
    a = initial_axes(n)
    if ao is not None:
        a = offset_axes(a, n, ao)
    assert np.abs(diag(net.conormals.points) - n).max() < 1e-13
    assert np.abs(diag(printed_axes(net.points, net.conormals.points)) - a).max() < 1e-9
    nl = n[-1] + 0.1 * np.cross(n[-1], a[-1])  # any a_NN with <a_NN, n_NN> = 1
    ref = bjorling(f, a, first_normal=n[0], last_axis=nl / (nl @ n[-1]))
    assert np.abs(ref.points - net.points).max() < 1e-9


def test_offsets_change_the_net():
    f = helix()
    base = diagonal_strip(f).points
    assert np.abs(diagonal_strip(f, 0.1).points - base).max() > 1e-3
    assert np.abs(diagonal_strip(f, None, 0.05).points - base).max() > 1e-3


def test_diagonal_strip_errors():
    t = np.linspace(0, 1, 5)
    straight = np.stack([t, 2 * t, 0 * t], 1)
    with pytest.raises(DegenerateError, match="collinear"):
        diagonal_strip(straight)
    with pytest.raises(ShapeError, match="offsets"):
        diagonal_strip(helix(), np.zeros(3))
    with pytest.raises(DegenerateError, match="parallel at i = 0"):
        initial_axes([[0, 0, 1], [0, 0, 2]])


# ----------------------------------------------------------------------------- property: the round trip

from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

coef = st.floats(-0.5, 0.5, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(coef, coef, coef, coef, st.tuples(coef, coef, coef), st.integers(3, 7))
def test_bjorling_round_trip_on_random_lelievre_nets(p, q, r, t, shift, N):
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, p * s**2, s**2 - 0.25 + q * s**3], 1) + 0.1 * np.array(shift)
    v = np.stack([r * s, s, s**2 + t * s**3], 1)
    n = TranslationalNet(u, v)
    f, P = lelievre(n), n.points
    ad = diag(printed_axes(f, P))
    df = np.diff(diag(f), axis=0)
    conds = [np.linalg.cond(np.array([ad[i], ad[i + 1] - ad[i], df[i]])) for i in range(N - 2)]
    assume(max(conds, default=1.0) < 1e6)
    g = bjorling(diag(f), ad, first_normal=P[0, 0], last_axis=P[-1, -1] / (P[-1, -1] @ P[-1, -1]), allow_singular=True)
    assert np.abs(g.points - f).max() < 1e-7 * (1 + np.abs(f).max())
    assert star_planarity(g).max() < TOL
