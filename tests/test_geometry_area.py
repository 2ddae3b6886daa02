"""Panel areas good to 1e-9 relative for any panel, from flat to twisted by pi/2, against nested adaptive quadrature."""
from __future__ import annotations

import numpy as np
import pytest

from nodes.geometry import panel_table, patch_area, twist

_X10, _W10 = np.polynomial.legendre.leggauss(10)
_X20, _W20 = np.polynomial.legendre.leggauss(20)


def _adaptive(fun, lo: float, hi: float, rtol: float) -> np.ndarray:
    """Adaptive Gauss-Legendre on [lo, hi] of m functions at once, fun(x) -> (len(x), m).

    A piece is accepted when its 10- and 20-point rules agree to ``rtol`` for
    every function (the 20-point value, far more accurate, is kept).
    """
    total, stack = 0.0, [(lo, hi)]
    while stack:
        a, b = stack.pop()
        m, h = 0.5 * (a + b), 0.5 * (b - a)
        g10 = h * (_W10 @ fun(m + h * _X10))
        g20 = h * (_W20 @ fun(m + h * _X20))
        if np.all(np.abs(g20 - g10) <= rtol * np.abs(g20)) or b - a < 1e-9:
            total = total + g20
        else:
            stack += [(a, m), (m, b)]
    return total


def reference_area(f) -> float:
    """The integral of |x_s x x_t| over the unit square, nested adaptive quadrature (inner to 1e-15, outer 1e-14)."""
    f00, f10, f01, f11 = (np.asarray(f[i, j], float) for i, j in ((0, 0), (1, 0), (0, 1), (1, 1)))

    def normal_length(s, t):  # (len(s), len(t)) values of |x_s x x_t|
        # x_s = (1-t)(f10 - f00) + t(f11 - f01), x_t = (1-s)(f01 - f00) + s(f11 - f10)
        xs = (1 - t)[None, :, None] * (f10 - f00) + t[None, :, None] * (f11 - f01)
        xt = (1 - s)[:, None, None] * (f01 - f00) + s[:, None, None] * (f11 - f10)
        return np.linalg.norm(np.cross(xs, xt), axis=2)

    def inner(ts):  # the inner integrals at the outer nodes ts, all at once
        return _adaptive(lambda s: normal_length(s, ts), 0.0, 1.0, 1e-15)[:, None]

    return float(_adaptive(inner, 0.0, 1.0, 1e-14)[0])


def hypar(c: float) -> np.ndarray:
    """z = c x y on the unit square."""
    return np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, c]]], float)


# a random panel twisted by pi/2 whose normal nearly vanishes inside: the 4-point rule is 5 % off
NEAR_SINGULAR = np.array([[[-1.17926836, 0.23275061, 0.03895849], [0.70704489, -0.79578127, -0.47662292]],
                          [[-0.98288829, -0.67562008, 0.2656159], [0.06914383, 0.9673601, -0.87627307]]])


def _panels():
    rng = np.random.default_rng(2024)
    out = [hypar(c) for c in (0.0, 1e-6, 1e-3, 0.05, 0.3, 1.0, 1.5, 2.5)]
    out += [np.array([[[0, 0, 0], [0.2, 1, 0]], [[1, 0, 0], [1.5, 1.3, 0]]], float)]  # planar, not a parallelogram
    out += [NEAR_SINGULAR]
    while len(out) < 40:  # random panels, twist spread from 0 to beyond pi/2
        f = rng.standard_normal((2, 2, 3))
        f[1, 1] += rng.uniform(0, 2.0) * rng.standard_normal(3)
        out.append(f)
    return out


PANELS = _panels()


def test_the_panels_cover_flat_to_twisted_by_half_pi():
    tw = np.array([float(twist(f)[0, 0]) for f in PANELS])
    assert tw.min() == 0.0 and tw.max() > np.pi / 2 and (np.abs(tw - np.pi / 2) < 0.1).sum() >= 2


@pytest.mark.parametrize("k", range(len(PANELS)))
def test_area_is_good_to_1e_9_relative(k):
    f = PANELS[k]
    ref = reference_area(f)
    assert abs(float(patch_area(f)[0, 0]) - ref) <= 1e-9 * ref
    assert abs(float(panel_table(f)["area"][0]) - ref) <= 1e-9 * ref


def test_the_fixed_four_point_rule_is_not_enough():
    """The negative control: the former rule is off by 5 % on a panel twisted by pi/2 (the new one by < 1e-9)."""
    ref = reference_area(NEAR_SINGULAR)
    assert abs(float(twist(NEAR_SINGULAR)[0, 0]) - np.pi / 2) < 0.01
    assert abs(float(patch_area(NEAR_SINGULAR, order=4)[0, 0]) - ref) > 1e-2 * ref
    assert abs(float(patch_area(hypar(1.5), order=4)[0, 0]) - reference_area(hypar(1.5))) > 1e-8


def test_parallelograms_and_the_hypar_z_xy_in_closed_form():
    par = np.array([[[0, 0, 0], [1, 2, 0]], [[3, 0, 1], [4, 2, 1]]], float)
    assert float(patch_area(par)[0, 0]) == pytest.approx(np.linalg.norm(np.cross([3, 0, 1], [1, 2, 0])), rel=1e-15)
    # z = xy: the integral of sqrt(1 + x^2 + y^2) over the unit square is (sqrt 3 + 2 ln(2 + sqrt 3)) / 3 - pi / 18
    s3 = np.sqrt(3.0)
    exact = (s3 + 2.0 * np.log(2.0 + s3)) / 3.0 - np.pi / 18.0
    assert float(patch_area(hypar(1.0))[0, 0]) == pytest.approx(exact, rel=1e-14)
    assert reference_area(hypar(1.0)) == pytest.approx(exact, rel=1e-14)  # and the reference agrees


@pytest.mark.parametrize("scale", [1e-60, 1e99])
def test_area_scales_as_the_square_at_any_size(scale):
    f = NEAR_SINGULAR
    assert float(patch_area(f * scale)[0, 0]) == pytest.approx(float(patch_area(f)[0, 0]) * scale * scale, rel=1e-13)


def test_a_net_of_mixed_panels_is_computed_panel_by_panel():
    """Panels needing different rules in one net give the same areas as one at a time (and as the table)."""
    net = np.zeros((3, 4, 3))
    i, j = np.meshgrid(np.arange(3.0), np.arange(4.0), indexing="ij")
    net[..., 0], net[..., 1] = i, j
    net[1, 2, 2] = 1.6  # strongly twisted patches next to flat ones
    net[2, 3, 2] = 0.01
    whole = patch_area(net)
    for a in range(2):
        for b in range(3):
            assert whole[a, b] == float(patch_area(net[a : a + 2, b : b + 2])[0, 0])
    assert np.array_equal(panel_table(net)["area"], whole.ravel())


def _mixed_block(seed: int = 7, k: int = 3000):
    """(N0, a, b) of k patches of every quadratic order 1..QUADRATIC_MAX, shuffled (a few parallelograms too)."""
    from nodes.geometry import _area

    rng = np.random.default_rng(seed)
    N0 = rng.standard_normal((3, k))
    d = rng.standard_normal((3, 2, k))
    d /= np.linalg.norm(d, axis=0)
    top = 0.9 * float(np.sqrt(_area._KAPPA2[_area.QUADRATIC_MAX - 1]))  # kappa = |a| / |Nc| here (|a| = |b|)
    kappa = rng.uniform(0.0, top, k) * np.linalg.norm(N0, axis=0)
    a, b = d[:, 0] * kappa, d[:, 1] * kappa
    a[:, ::97], b[:, ::97] = 0.0, 0.0  # parallelograms: one point
    return N0 - 0.5 * (a + b), a, b  # Nc = N0 of the draw


def test_a_block_of_mixed_orders_gives_each_patch_its_own_area():
    """Patches of orders 1 .. 6 in one block, gathered order by order (into scratch or not, with the coefficients
    stacked or as six arrays): each area is bit for bit the one the patch gets alone."""
    from nodes.geometry import _area

    N0, a, b = _mixed_block()
    Nc, q6 = _area.coefficients(N0, a, b, None)
    orders = _area._order_for_squared(_area._kappa2(q6[3], q6[5], q6[0]))
    assert set(orders.tolist()) == set(range(1, _area.QUADRATIC_MAX + 1))
    alone = np.array([_area.areas(N0[:, i : i + 1], a[:, i : i + 1], b[:, i : i + 1])[0] for i in range(N0.shape[1])])
    work = np.full((_area.AREA_WORK, N0.shape[1] + 5), np.nan)
    assert np.array_equal(_area.areas(N0, a, b), alone)
    assert np.array_equal(_area.areas(N0, a, b, Nc, q6), alone)
    assert np.array_equal(_area.areas(N0, a, b, Nc, np.stack(q6), work=work), alone)
    assert np.array_equal(_area.areas(N0, a, b, Nc, q6, work=work[:-2]), alone)  # too small: its own scratch
    # two neighbouring orders (one wave of twist across a block), the case of fine nets
    two = np.flatnonzero((orders == 2) | (orders == 3))
    assert np.array_equal(_area.areas(N0[:, two], a[:, two], b[:, two], work=work), alone[two])


def test_the_order_bound_of_degenerate_patches_is_unchanged():
    """kappa^2: 0 for a parallelogram (with or without area), inf where it is undefined (a NaN, a zero normal)."""
    from nodes.geometry import _area

    aa = np.array([1.0, 0.0, 0.0, 1.0, np.nan, 0.0, 2.0])
    bb = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0])
    cc = np.array([4.0, 4.0, 0.0, 0.0, 1.0, np.nan, np.inf])
    assert _area._kappa2(aa, bb, cc).tolist() == [0.25, 0.0, 0.0, np.inf, np.inf, 0.0, 0.0]
    assert _area._kappa2(aa[:1], bb[:1], cc[:1]).tolist() == [0.25]


def test_the_order_span_is_the_orders_of_kappa():
    """order_span: |a|^2 + |b|^2, twice kappa^2 (0 for a parallelogram, inf where it is undefined) and the extreme
    orders, the ones kappa^2 gives patch by patch; a block of one degenerate kind too."""
    from nodes.geometry import _area

    N0, a, b = _mixed_block()
    _, q6 = _area.coefficients(N0, a, b, None)
    cc, aa, bb = q6[0].copy(), q6[3].copy(), q6[5].copy()
    aa[:4], bb[:4], cc[:4] = [0.0, np.nan, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [4.0, 1.0, 0.0, 0.0]
    q6 = (cc, q6[1], q6[2], aa, q6[4], bb)
    kappa2 = _area._kappa2(aa, bb, cc)
    out = np.full((2, len(cc) + 3), -1.0)
    for span in (_area.order_span(q6), _area.order_span(q6, out)):
        spread, ratio, lo, hi = span
        assert np.array_equal(spread, aa + bb, equal_nan=True)
        assert np.array_equal(ratio, 2.0 * kappa2)
        orders = _area._order_for_squared(kappa2)
        assert (lo, hi) == (int(orders.min()), int(orders.max())) == (1, _area.N_MAX + 1)
    assert np.shares_memory(span[1], out)
    tame = slice(4, None)  # without the degenerate ones: the orders of the mixed block, 1 .. QUADRATIC_MAX
    assert _area.order_span(tuple(c[tame] for c in q6))[2:] == (1, _area.QUADRATIC_MAX)
    assert _area.order_span(tuple(c[:1] for c in q6))[2:] == (1, 1)  # a parallelogram
    assert _area.order_span(tuple(c[1:2] for c in q6))[2:] == (_area.N_MAX + 1,) * 2  # a NaN: split


def test_corner_squares_without_the_screen_are_the_same_numbers():
    """corner_squares given the spread of order_span and no screen (a block within the quadratic rule) gives the
    corners' squares of the screened call, bit for bit, and close to the corner normals' own."""
    from nodes.geometry import _area
    from nodes.geometry._vec import sdot

    N0, a, b = _mixed_block()
    _, q6 = _area.coefficients(N0, a, b, None)
    k = N0.shape[1]
    wide = np.ones(k, bool)
    screened = [c.copy() for c in _area.corner_squares(q6, np.empty((6, k)), wide)]
    assert not wide.any()  # every patch of the block within the quadratic rule
    spread = _area.order_span(q6)[0]
    for got, want, v in zip(_area.corner_squares(q6, np.empty((6, k)), None, spread), screened,
                            (N0, N0 + a, N0 + a + b, N0 + b)):
        assert np.array_equal(got, want)
        assert np.allclose(got, sdot(v, v), rtol=1e-13, atol=0.0)


@pytest.mark.parametrize("chunk", [60, 200, 1 << 16])
def test_only_chunks_beyond_the_quadratic_rule_screen_their_corners(monkeypatch, chunk):
    """A net of tame rows and wild ones, in chunks of several sizes: the ruling angles (corner normals from the
    coefficients in tame chunks, screened ones in wild chunks) are the per-patch code's to 1e-13; chunks that take
    the quadratic rule alone skip the screen, the wild ones do not (a chunk that skipped it would be off)."""
    import reference_certificates as ref

    from nodes.geometry import _vec

    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    rng = np.random.default_rng(11)
    i, j = np.meshgrid(np.arange(14.0), np.arange(9.0), indexing="ij")
    f = np.stack([i, j, 0.05 * i * j], axis=-1)
    f[9:] += 0.45 * rng.standard_normal((5, 9, 3))  # rows 9..: twisted panels, some beyond the quadratic rule
    f[11, 3] = f[10, 3] + 0.8 * (f[10, 4] - f[10, 3]) + [0.0, 0.0, 2e-4]  # patch (10, 3): a needle-sharp corner
    assert np.allclose(panel_table(f)["ruling_angle"], ref.panel_table(f)["ruling_angle"], rtol=1e-13, atol=0.0)


def test_a_table_whose_chunks_mix_orders_matches_patch_area():
    """A net whose twist grows along its rows (chunks of two neighbouring orders together): the table's areas are
    patch_area's, each the patch's own, and good to 1e-9."""
    from nodes.geometry import lelievre, thomsen_type1

    f = lelievre(thomsen_type1(0.6, u_count=120, v_count=120))
    whole = patch_area(f)
    assert np.array_equal(panel_table(f)["area"], whole.ravel())
    for i, j in ((0, 0), (30, 57), (60, 1), (118, 118), (90, 40)):
        assert whole[i, j] == float(patch_area(f[i : i + 2, j : j + 2])[0, 0])
        assert whole[i, j] == pytest.approx(reference_area(f[i : i + 2, j : j + 2]), rel=1e-9)


@pytest.mark.parametrize("einsum", [True, False])
def test_dot_into_is_sdot_bit_for_bit(monkeypatch, einsum):
    """dot_into (one einsum pass) gives sdot's (a0 b0 + a1 b1) + a2 b2 bit for bit on views of any strides, with
    infinities, NaNs, subnormals and cancelling terms; the one difference, the sign of a zero sum of -0 products, is
    +0 (and a NaN may come with another sign).  The negative control: a sum in another order moves bits."""
    from nodes.geometry import _vec
    from nodes.geometry._vec import sdot

    if einsum and not _vec.EINSUM_DOTS:
        pytest.skip("this build's einsum fuses multiply and add: dot_into takes sdot's passes")
    monkeypatch.setattr(_vec, "EINSUM_DOTS", einsum)
    rng = np.random.default_rng(2)
    k = 5000
    a, b = rng.standard_normal((3, k + 7)) * 10.0 ** rng.integers(-30, 30, (3, k + 7)), rng.standard_normal((3, k + 7))
    a[:, :3], b[:, 3:6] = [[np.inf], [-np.inf], [np.nan]], 1e-310
    a[2, 6:40] = -(a[0, 6:40] * b[0, 6:40]) / b[2, 6:40]  # cancelling
    out = np.full(k + 7, np.nan)
    for x, y in ((a, b), (a[:, 7:], b[:, :-7]), (a[::-1, :4000:2], b[:, 1:4000:2]), (a, a)):
        with np.errstate(all="ignore"):
            want = sdot(x, y)
            got = _vec.dot_into(x, y, out[: x.shape[1]])
        assert np.shares_memory(got, out)
        nan = np.isnan(want)
        assert np.array_equal(np.isnan(got), nan)  # a NaN's sign is not kept
        assert got[~nan].tobytes() == want[~nan].tobytes()
    zeros = -np.zeros((3, 4))
    assert np.signbit(sdot(zeros, np.ones((3, 4)))).all()
    assert np.signbit(_vec.dot_into(zeros, np.ones((3, 4)), np.empty(4))).all() != einsum
    a, b = a[:, 7:], b[:, 7:]  # finite
    assert (a[0] * b[0] + (a[1] * b[1] + a[2] * b[2])).tobytes() != _vec.dot_into(a, b, out[:k]).tobytes()
