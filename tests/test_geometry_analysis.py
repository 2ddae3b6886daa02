"""The smoothness certificates, proven on the paper's constructions and failed by negative controls."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nodes.geometry import (
    DegenerateError,
    GeometryError,
    NonFiniteError,
    ShapeError,
    TranslationalNet,
    c1_defect,
    conoidal_defect,
    enneper,
    lelievre,
    lelievre_net,
    panel_table,
    patch_area,
    ruling_angles,
    singular_faces,
    smoothness,
    star_planarity,
    thomsen_type1,
    twist,
    warp,
)

SMOOTH = 1e-10  # star planarity / conoidal defect of exact constructions
C1 = 1e-9  # radians


def grid_paraboloid(M=4, N=5):
    i, j = np.meshgrid(np.arange(float(M)), np.arange(float(N)), indexing="ij")
    return np.stack([i, j, i * j], axis=-1)


def assert_smooth(f):
    s = smoothness(f)
    assert s["star_planarity"] <= SMOOTH, s
    assert s["conoidal"] <= SMOOTH, s
    assert s["c1_angle"] <= C1, s


# ------------------------------------------------------------------ theorems on the paper's nets


@pytest.mark.parametrize("alpha", [0.1, 0.6, 1.0, 1.4])
def test_thomsen_type1_lelievre_net_is_c1(alpha):
    n = thomsen_type1(alpha, u_count=13, v_count=11)
    assert len(singular_faces(n)) == 0
    f = lelievre(n)
    assert_smooth(f)
    rows, cols = conoidal_defect(f)
    assert rows.shape == (12,) and cols.shape == (10,)
    ar, ac = c1_defect(f, samples=7)
    assert ar.shape == (11, 10) and ac.shape == (12, 9)


def test_enneper_lelievre_net_is_c1():
    n = enneper(u_count=12, v_count=14)
    assert len(singular_faces(n)) == 0
    assert_smooth(lelievre(n))


def test_single_paraboloid_cut_into_patches_is_c1():
    assert_smooth(grid_paraboloid(5, 6))


def polyline_strategy(base, direction, count):
    """Smooth-ish random polylines: a straight run plus two random low-frequency modes."""

    @st.composite
    def build(draw):
        coef = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6))).reshape(2, 3)
        t = np.linspace(-1.0, 1.0, count)[:, None]
        return np.asarray(base) + t * np.asarray(direction) + coef[0] * np.sin(2 * t) + coef[1] * (t * t - 0.3)

    return build()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(u=polyline_strategy((0.0, 0.0, -1.5), (1.0, 0.0, 0.0), 9),
       v=polyline_strategy((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 8))
def test_random_translational_nets_give_c1_patchworks(u, v):
    n = TranslationalNet(u, v)
    assume(len(singular_faces(n)) == 0)
    f = lelievre(n)
    ang = ruling_angles(f)
    assume(np.minimum(ang, np.pi - ang).min() > 0.05)  # well-conditioned patches
    assert_smooth(f)


# ------------------------------------------------------------------ negative controls


def test_perturbed_vertex_fails_star_planarity_and_c1():
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9)).copy()
    f[4, 5] += np.array([0.0, 0.0, 1e-3])
    sp = star_planarity(f)
    assert sp[4, 5] > 1e-4  # the perturbed star
    assert sp[4, 3] < SMOOTH  # a star that does not touch the perturbed vertex
    ar, ac = c1_defect(f)
    assert max(ar.max(), ac.max()) > 1e-4  # >> 1e-6
    s = smoothness(f)
    assert s["star_planarity"] > 1e-4 and s["c1_angle"] > 1e-4


def test_planar_stars_without_conoidal_strips_are_not_c1():
    # A projective map keeps every vertex star planar (an A-net stays an A-net) but
    # destroys the common directing planes: Lemma 1 (2.) fails and so does C1.
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))
    H = np.array([[1.0, 0.1, 0.0, 0.2], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], [0.15, 0.1, 0.05, 1.0]])
    h = np.concatenate([f, np.ones(f.shape[:2] + (1,))], axis=-1) @ H.T
    g = h[..., :3] / h[..., 3:]
    s = smoothness(g)
    assert s["star_planarity"] <= SMOOTH
    assert s["conoidal"] > 1e-4
    assert s["c1_angle"] > 1e-4


def test_random_net_is_not_smooth():
    rng = np.random.default_rng(5)
    f = grid_paraboloid(4, 4) + 0.05 * rng.standard_normal((4, 4, 3))
    s = smoothness(f)
    assert min(s.values()) > 1e-3


def test_star_planarity_of_a_tilted_edge():
    i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    f = np.stack([i, j, 0 * i], axis=-1)
    f[2, 1, 2] = np.tan(0.01)  # the edge (1,1)->(2,1) leaves the plane by 0.01 rad
    sp = star_planarity(f)
    # exact value for one tilted edge of four: sigma_min of [(c, 0, s), (0, 1, 0), (-1, 0, 0), (0, -1, 0)]
    E = np.array([[np.cos(0.01), 0, np.sin(0.01)], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    assert sp[1, 1] == pytest.approx(np.linalg.svd(E, compute_uv=False)[-1], rel=1e-9)
    assert sp[0, 0] == 0.0 and sp[2, 2] == 0.0  # corners: two edges


def test_conoidal_defect_measures_the_worst_strip():
    f = grid_paraboloid(4, 5).copy()
    f[2, :, 1] += np.linspace(0, 1, 5) ** 2 * 0.3  # bend the edges between rows 1|2 and 2|3
    rows, cols = conoidal_defect(f)
    assert rows[0] < SMOOTH and rows[1] > 1e-3 and rows[2] > 1e-3


# ------------------------------------------------------------------ panel measures


def test_twist_and_warp_vanish_for_planar_nets_and_scale_freely():
    flat = grid_paraboloid(3, 3) * np.array([1.0, 1.0, 0.0])
    assert np.allclose(twist(flat), 0) and np.allclose(warp(flat), 0)
    f = grid_paraboloid(3, 4)
    assert np.allclose(twist(7.0 * f), twist(f)) and np.allclose(warp(7.0 * f), warp(f))
    # z = ij on unit cells: twist vector (0,0,1) over mean edge (2 + 2 sqrt 2)/4 at patch (0,0)
    assert twist(f)[0, 0] == pytest.approx(4 / (2 + 2 * np.sqrt(2)))


def test_patch_area_of_parallelograms_and_of_z_equals_xy():
    par = np.array([[[0, 0, 0], [1, 2, 0]], [[3, 0, 1], [4, 2, 1]]], float)
    assert patch_area(par)[0, 0] == pytest.approx(np.linalg.norm(np.cross([3, 0, 1], [1, 2, 0])), rel=1e-14)
    # int_0^1 int_0^1 sqrt(1 + x^2 + y^2) dx dy
    ref = patch_area(grid_paraboloid(2, 2), order=40)[0, 0]
    x = (np.arange(2000) + 0.5) / 2000
    midpoint = np.sqrt(1 + x[:, None] ** 2 + x[None, :] ** 2).mean()
    assert ref == pytest.approx(midpoint, abs=1e-7)
    assert abs(patch_area(grid_paraboloid(2, 2))[0, 0] - ref) < 1e-6


def test_ruling_angles_of_thomsen_nets_are_near_right_angles():
    ang = ruling_angles(lelievre(thomsen_type1(0.6, u_count=25, v_count=25)))
    assert ang.shape == (24, 24, 4)
    assert np.abs(ang - np.pi / 2).max() < 0.15  # Euclidean minimal: orthogonal asymptotic lines


def test_panel_table_rows():
    f = grid_paraboloid(3, 4)
    t = panel_table(f)
    P = 2 * 3
    assert set(t) == {"i", "j", "corners", "axis", "twist", "area", "ruling_angle", "warp"}
    assert all(len(v) == P for v in t.values())
    assert t["i"].tolist() == [0, 0, 0, 1, 1, 1] and t["j"].tolist() == [0, 1, 2, 0, 1, 2]
    assert np.array_equal(t["corners"][4], [f[1, 1], f[2, 1], f[2, 2], f[1, 2]])
    assert np.allclose(np.abs(t["axis"]), [0, 0, 1])
    assert np.allclose(t["area"], patch_area(f).ravel())
    flat = panel_table(f * np.array([1.0, 1.0, 0.0]))
    assert np.isnan(flat["axis"]).all()  # parallelograms have no axis
    assert np.allclose(flat["ruling_angle"], np.pi / 2)


def test_certificates_accept_affine_minimal_nets():
    net = lelievre_net(thomsen_type1(0.6, u_count=5, v_count=5))
    assert smoothness(net)["c1_angle"] <= C1
    assert star_planarity(net).shape == (5, 5)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "fn", [star_planarity, conoidal_defect, c1_defect, smoothness, ruling_angles, twist, warp, patch_area, panel_table]
)
def test_bad_nets_raise_named_errors(fn):
    f = grid_paraboloid(4, 4)
    bad = f.copy()
    bad[2, 3, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"net.*\(2, 3, 1\)"):
        fn(bad)
    with pytest.raises(ShapeError, match=r"net.*shape"):
        fn(f[..., :2])
    with pytest.raises(ShapeError, match=r"at least 2"):
        fn(f[:1])
    dup = f.copy()
    dup[2, 1] = dup[1, 1]
    with pytest.raises(DegenerateError, match=r"zero-length edge f\[i\+1,j\] - f\[i,j\] at index \(i, j\) = \(1, 1\)"):
        fn(dup)
    dup = f.copy()
    dup[3, 3] = dup[3, 2]
    with pytest.raises(DegenerateError, match=r"f\[i,j\+1\] - f\[i,j\] at index \(i, j\) = \(3, 2\)"):
        fn(dup)
    assert issubclass(DegenerateError, GeometryError)


def test_collinear_star_is_named():
    f = grid_paraboloid(3, 3) * np.array([1.0, 1.0, 0.0])
    # all four neighbours of f_11 = (1, 1, 0) on the line y = 1
    f[0, 1], f[2, 1], f[1, 0], f[1, 2] = [0.0, 1.0, 0.0], [2.0, 1.0, 0.0], [0.5, 1.0, 0.0], [1.5, 1.0, 0.0]
    with pytest.raises(DegenerateError, match=r"\(1, 1\).*collinear"):
        star_planarity(f)
    with pytest.raises(ShapeError, match="samples"):
        c1_defect(grid_paraboloid(), samples=0)


def test_singular_point_on_an_edge_is_named():
    # the lower patch's x_s at t = 0 is parallel to the shared edge f_10 f_11: no tangent plane there
    f = np.array(
        [
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.3]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            [[0.0, 1.0, 0.2], [1.0, 1.0, 0.5]],
        ]
    )
    with pytest.raises(DegenerateError, match=r"f\[i,j\] f\[i,j\+1\] at \(i, j\) = \(1, 0\).*t = 0"):
        c1_defect(f)


@pytest.mark.parametrize("scale", [1e-60, 1e40, 1e99])
def test_dimensionless_measures_hold_at_any_scale(scale):
    """Certificates and panel ratios are scale-invariant: no overflow for huge nets, no underflow for tiny ones."""
    import warnings

    from nodes.geometry import lelievre, ruling_angles, smoothness, thomsen_type1, twist, warp

    f = lelievre(thomsen_type1(0.6, u_count=6, v_count=5))
    bent = f.copy()
    bent[2, 2, 2] += 0.05
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = smoothness(f * scale)
        assert max(s.values()) < 1e-12, s
        assert smoothness(bent * scale)["c1_angle"] > 1e-3  # negative control at the same scale
        np.testing.assert_allclose(twist(f * scale), twist(f), rtol=1e-12)
        np.testing.assert_allclose(warp(f * scale), warp(f), rtol=1e-12)
        np.testing.assert_allclose(ruling_angles(f * scale), ruling_angles(f), rtol=1e-12)
