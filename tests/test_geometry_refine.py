"""3 x 3 nets from corners and diagonal normals, refinement through the co-normal net (sec. 3.4, fig. 12)."""
import numpy as np
import pytest

from nodes.geometry.analysis import smoothness
from nodes.geometry.errors import GeometryError, RegularityError, ShapeError
from nodes.geometry.lelievre import lelievre
from nodes.geometry.refine import net_from_corners_and_normals, refine
from nodes.geometry.types import AffineMinimalNet, TranslationalNet

TOL = 1e-9


def reference_net(N=3):
    """Lelievre net of cubic generating polylines sampled at equal steps on [-0.3, 0.3]."""
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, 0.2 * s**2, s**2 - 0.25 + 0.3 * s**3], 1)
    v = np.stack([0.1 * s, s, s**2 + 0.2 * s**3], 1)
    n = TranslationalNet(u, v)
    return AffineMinimalNet(lelievre(n) + [1.0, 2.0, 3.0], n)


def corners_of(f):
    return f[[0, -1, -1, 0], [0, 0, -1, -1]]  # f_00, f_M0, f_MN, f_0N: around the boundary


def certified(net):
    s = smoothness(net)
    assert max(s.values()) < TOL, s


def lelievre_consistent(net):
    g = lelievre(net.conormals)
    d = net.points - g
    return float(np.abs(d - d[0, 0]).max())


def test_recovers_a_known_3x3_net_from_corners_and_normal_directions():
    ref = reference_net()
    P = ref.conormals.points
    dirs = np.array([P[0, 0], P[1, 1], P[2, 2]]) * [[2.0], [0.5], [-3.0]]  # lengths and signs do not matter
    net = net_from_corners_and_normals(corners_of(ref.points), dirs)
    assert np.abs(net.points - ref.points).max() < 1e-10
    certified(net)


def test_corners_and_normal_directions_are_met():
    corners = np.array([[0, 0, 0], [2, 0, 0.1], [2, 2, 1.0], [0, 2, 0]])
    dirs = np.array([[0, 0, 1], [-0.2, -0.2, 1], [-0.5, -0.5, 1.0]])
    net = net_from_corners_and_normals(corners, dirs)
    assert net.shape == (3, 3)
    assert np.abs(corners_of(net.points) - corners).max() < 1e-12
    P = net.conormals.points
    for k in range(3):
        c = np.cross(P[k, k], dirs[k])
        assert np.linalg.norm(c) < 1e-12 * np.linalg.norm(P[k, k]) * np.linalg.norm(dirs[k])
    assert P[0, 0] @ dirs[0] > 0  # the sign convention
    certified(net)
    assert lelievre_consistent(net) < 1e-13
    # deterministic
    assert np.array_equal(net.points, net_from_corners_and_normals(corners, dirs).points)


def test_the_bilinear_patch_through_the_corners_is_a_solution():
    # x(s, t) = f00 + s A + t B + s t C sampled at s, t in {0, 1/2, 1}, with its co-normals
    # n(s, t) = (A x B + s A x C + t C x B) / sqrt(det(A, B, C)) (the start of the solver)
    f00, A = np.array([0.2, 0.1, 0.0]), np.array([2.0, 0.1, 0.3])
    B, C = np.array([0.2, 1.5, -0.1]), np.array([0.1, 0.0, 0.8])
    st = np.array([0.0, 0.5, 1.0])
    S, T = np.meshgrid(st, st, indexing="ij")
    f = f00 + S[..., None] * A + T[..., None] * B + (S * T)[..., None] * C
    n = np.cross(A, B) + S[..., None] * np.cross(A, C) + T[..., None] * np.cross(C, B)
    n /= np.sqrt(np.linalg.det([A, B, C]))
    assert np.abs((f[1:] - f[:-1]) - np.cross(n[:-1], n[1:])).max() < 1e-14  # eq. 5
    assert np.abs((f[:, 1:] - f[:, :-1]) - np.cross(n[:, 1:], n[:, :-1])).max() < 1e-14
    net = net_from_corners_and_normals(corners_of(f), [n[0, 0], n[1, 1], n[2, 2]])
    assert np.abs(net.points - f).max() < 1e-12
    assert np.abs(net.conormals.points - n).max() < 1e-12


def test_a_configuration_without_solution_raises():
    # all three co-normals parallel to e_z force f_22 - f_00 = n_01 x (n_00 + n_11) + ... _|_ e_z
    corners = [[0, 0, 0], [1, 0, 0], [1, 1, 1.0], [0, 1, 0]]
    with pytest.raises(GeometryError, match="no 3 x 3 affine minimal net"):
        net_from_corners_and_normals(corners, [[0, 0, 1]] * 3)


def test_input_errors():
    with pytest.raises(ShapeError, match="corners"):
        net_from_corners_and_normals(np.zeros((3, 3)), np.eye(3))
    with pytest.raises(ShapeError, match="normal_directions"):
        net_from_corners_and_normals(np.eye(4, 3), np.eye(2, 3))
    with pytest.raises(GeometryError, match="direction 1"):
        net_from_corners_and_normals(np.eye(4, 3), [[0, 0, 1], [0, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_refined_net_is_certified_and_keeps_the_coarse_conormals(levels):
    coarse = net_from_corners_and_normals([[0, 0, 0], [2, 0, 0], [2, 2, 1], [0, 2, 0]],
                                          [[0, 0, 1], [-0.2, -0.2, 1], [-0.5, -0.5, 1]])
    fine = refine(coarse, levels)
    K = 2**levels
    assert fine.shape == (2 * K + 1, 2 * K + 1)
    certified(fine)
    assert lelievre_consistent(fine) < 1e-13
    assert np.abs(fine.conormals.points[::K, ::K] - coarse.conormals.points).max() < 1e-15
    # normal directions along the coarse diagonal survive
    assert np.abs(fine.points[0, 0] - coarse.points[0, 0]).max() == 0.0


def test_vertices_move_by_a_translational_correction_given_by_the_cross_sums():
    coarse = reference_net(4)
    coarse = AffineMinimalNet(coarse.points, TranslationalNet(coarse.conormals.u + [0.0, 0.03, 0.0],
                                                              coarse.conormals.v * [1.0, 1.0, 1.4]))
    coarse = AffineMinimalNet(lelievre(coarse.conormals), coarse.conormals)  # non-polynomial generators
    fine = refine(coarse, 2)
    D = fine.points[::4, ::4] - coarse.points
    assert np.abs(D).max() > 1e-6  # not interpolatory ...
    assert np.abs(D - D[:, :1] - D[:1, :] + D[:1, :1]).max() < 1e-14  # ... but off by delta_i + epsilon_j
    u, ur = coarse.conormals.u, fine.conormals.u
    a = np.concatenate([[np.zeros(3)], np.cumsum(np.cross(u[:-1], u[1:]), axis=0)])
    ar = np.concatenate([[np.zeros(3)], np.cumsum(np.cross(ur[:-1], ur[1:]), axis=0)])
    assert np.abs(D[:, 0] - (ar[::4] - a)).max() < 1e-14


def test_cubic_generators_refine_to_the_finer_sampling():
    # the 4-point scheme (w = 1/16) reproduces cubics, so the refined net is the finer Lelievre net
    fine = refine(reference_net(4), 1)
    assert np.abs(fine.points - reference_net(7).points).max() < 1e-14


def test_corner_fit_meets_the_corners_and_keeps_valid_conormals():
    ref = reference_net()
    corners = corners_of(ref.points)
    P = ref.conormals.points
    coarse = net_from_corners_and_normals(corners, [P[0, 0] + [0.02, 0, 0], P[1, 1], P[2, 2] + [0, 0.03, 0]])
    drifted = refine(coarse, 2)
    assert np.abs(corners_of(drifted.points) - corners).max() > 1e-4  # refinement moves the corners
    fit = refine(coarse, 2, corners=corners)
    assert np.abs(corners_of(fit.points) - corners).max() < 1e-12
    certified(fit)
    # n' = sqrt(det A) A^-T n satisfies eq. 5 with f' = A f + t
    f, P = fit.points, fit.conormals.points
    assert np.abs((f[1:] - f[:-1]) - np.cross(P[:-1], P[1:])).max() < 1e-12
    assert np.abs((f[:, 1:] - f[:, :-1]) - np.cross(P[:, 1:], P[:, :-1])).max() < 1e-12


def test_orientation_reversing_fit_raises():
    corners = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 1.0], [0, 2, 0]])
    coarse = net_from_corners_and_normals(corners, [[0, 0, 1], [-0.2, -0.2, 1], [-0.5, -0.5, 1]])
    with pytest.raises(RegularityError, match="reverses orientation"):
        refine(coarse, 1, corners=corners * [1, 1, -1])


def test_refine_needs_consistent_conormals():
    ref = reference_net()
    with pytest.raises(GeometryError, match="no co-normals"):
        refine(AffineMinimalNet(ref.points), 1)
    bent = ref.points.copy()
    bent[1, 1, 2] += 0.01
    with pytest.raises(GeometryError, match="not the Lelievre net"):
        refine(AffineMinimalNet(bent, ref.conormals), 1)
    with pytest.raises(GeometryError, match="AffineMinimalNet"):
        refine(ref.points, 1)


def test_one_corner_order_for_every_corner_argument():
    # corner_points, affine_map_to_corners, net_from_corners_and_normals, refine(corners=) and
    # vertical_axis_net(corner_heights) all take f_00, f_M0, f_MN, f_0N (around the boundary)
    from nodes.geometry import affine_map_to_corners, corner_points, vertical_axis_net

    ref = reference_net()
    f = ref.points
    c = corner_points(ref)
    assert np.array_equal(c, [f[0, 0], f[-1, 0], f[-1, -1], f[0, -1]])
    assert np.abs(affine_map_to_corners(f, c) - f).max() < 1e-12
    P = ref.conormals.points
    net = net_from_corners_and_normals(c, [P[0, 0], P[1, 1], P[2, 2]])
    assert np.abs(net.points - f).max() < 1e-10
    fine = refine(net, 2, corners=c)
    assert np.abs(corner_points(fine) - c).max() < 1e-12
    # a distinct height at each corner: every one lands where corner_points puts it
    heights = np.array([0.0, 0.3, 1.7, 0.2])
    va = vertical_axis_net([[0, 0], [1, 0], [2, 0.2]], [[0, 0], [0, 1], [0.1, 2]], heights)
    assert np.abs(corner_points(va)[:, 2] - heights).max() < 1e-12
    # the orders printed in sec. 3.4 (f_11, f_31, f_13, f_33) and sec. 4.1 (f_11, f_1N, f_M1, f_MN) are not accepted
    # silently as the same thing: they describe other corners
    swapped = c[[0, 1, 3, 2]]
    try:
        other = net_from_corners_and_normals(swapped, [P[0, 0], P[1, 1], P[2, 2]], allow_singular=True)
        assert np.abs(other.points - f).max() > 1e-3
    except GeometryError:
        pass
