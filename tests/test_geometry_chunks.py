"""The long kernel steps work in chunks: a ``check`` hook stops them early, chunking changes no bit, and
the vectorised certificates agree with the per-sample code they replaced (tests/reference_certificates.py)."""
from __future__ import annotations

import numpy as np
import pytest
import reference_certificates as ref
from same_bits import same_bits

from nodes.geometry import (
    _vec,
    bilinear_mesh,
    c1_defect,
    conoidal_defect,
    enneper,
    lelievre,
    panel_table,
    patch_area,
    ruling_angles,
    rulings,
    singular_faces,
    smoothness,
    smoothness_fields,
    star_planarity,
    thomsen_type1,
    twist,
    warp,
)


class Stop(Exception):
    pass


def _stopper(after: int):
    calls = {"n": 0}

    def check():
        calls["n"] += 1
        if calls["n"] > after:
            raise Stop

    return check, calls


def _count(step) -> int:
    calls = {"n": 0}

    def check():
        calls["n"] += 1

    step(check)
    return calls["n"]


N = 120  # small enough to be quick, large enough for many chunks once they are shrunk


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 128)


@pytest.fixture(scope="module")
def net():
    return thomsen_type1(0.6, u_count=N, v_count=N - 7)


STEPS = {
    "lelievre": lambda n, f, check: lelievre(n, check=check),
    # an Enneper co-normal net: its determinants' bound cannot tell them from zero, so the exact pass runs
    "singular_faces": lambda n, f, check: singular_faces(enneper(u_count=N, v_count=N - 7), check=check),
    "smoothness": lambda n, f, check: smoothness(f, check=check),
    "bilinear_mesh": lambda n, f, check: bilinear_mesh(f, 3, check=check),
    "panel_table": lambda n, f, check: panel_table(f, check=check),
    "rulings": lambda n, f, check: rulings(f, 2, check=check),
    "twist": lambda n, f, check: twist(f, check=check),
}


@pytest.mark.parametrize("name", sorted(STEPS))
def test_a_raising_check_stops_the_step_early(net, small_chunks, name):
    f = lelievre(net)
    step = STEPS[name]
    total = _count(lambda check: step(net, f, check))
    assert total >= 10, total  # chunked: many chances to stop
    check, calls = _stopper(2)
    with pytest.raises(Stop):
        step(net, f, check)
    assert calls["n"] == 3  # it stopped at the first check that raised, not at the end


def test_star_shaped_nets_are_told_by_the_bound_and_the_others_face_by_face():
    """singular_faces: the bound of the determinants decides a star-shaped net with one check; a net with a face of
    the other sign (the bound cannot tell) is searched face by face and the face is found."""
    import importlib

    lel = importlib.import_module("nodes.geometry.lelievre")
    n = thomsen_type1(0.6, u_count=N, v_count=N - 7)
    left, right = lel._determinant_factors(n.u, n.v)
    bounded = lel._bounded_summary(left, right)
    d = left @ right
    assert bounded is not None and bounded[0]
    assert bounded[1] <= np.abs(d).min() and bounded[2] >= np.abs(d).max()  # bounds, not guesses
    assert _count(lambda check: singular_faces(n, check=check)) == 1 and len(singular_faces(n)) == 0
    v = n.v.copy()
    v[40] = -v[40]  # one column of faces flips its sign
    bad = singular_faces(type(n)(n.u, v))
    assert len(bad) > 0 and lel._bounded_summary(*lel._determinant_factors(n.u, v)) is None


@pytest.mark.parametrize("chunk", [1, 97, 4096])
def test_chunking_changes_no_bit(net, monkeypatch, chunk):
    rng = np.random.default_rng(5)
    f = lelievre(net) + 1e-4 * rng.standard_normal((N, N - 7, 3))  # not smooth: every certificate nonzero
    steps = {
        "lelievre": lambda: lelievre(net),
        "fields": lambda: smoothness_fields(f),
        "star": lambda: star_planarity(f),
        "conoidal": lambda: conoidal_defect(f),
        "c1": lambda: c1_defect(f, 4),
        "mesh": lambda: bilinear_mesh(f, 3),
        "panels": lambda: panel_table(f),
        "rulings": lambda: rulings(f, 3),
        "area": lambda: patch_area(f),
        "angles": lambda: ruling_angles(f),
        "warp": lambda: warp(f),
    }
    whole = {k: s() for k, s in steps.items()}
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    for k, s in steps.items():
        assert same_bits(s(), whole[k]), k


def _svd_star(f: np.ndarray) -> np.ndarray:
    """The definition itself: the smallest singular value of the unit edges at each vertex."""
    M, N = f.shape[:2]
    out = np.zeros((M, N))
    for i in range(M):
        for j in range(N):
            nb = [(i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)]
            E = np.array([f[a, b] - f[i, j] for a, b in nb if 0 <= a < M and 0 <= b < N])
            E /= np.linalg.norm(E, axis=1)[:, None]
            out[i, j] = np.linalg.svd(E, compute_uv=False)[-1] if len(E) > 2 else 0.0
    return out


@pytest.mark.parametrize("noise", [0.0, 1e-9, 1e-5, 1e-2, 0.2])
def test_certificates_agree_with_the_per_sample_code(noise):
    rng = np.random.default_rng(11)
    f = lelievre(thomsen_type1(0.7, u_count=23, v_count=17)) + noise * rng.standard_normal((23, 17, 3))
    star = star_planarity(f)
    # the star defect is the smallest singular value itself, to rounding, at any size of defect
    exact = _svd_star(f)
    assert (np.abs(star - exact) <= 1e-15 + 1e-13 * exact).all()
    if noise <= 1e-5:  # where the first code's one refinement step was accurate too
        assert np.abs(star - ref.star_planarity(f)).max() < 1e-14
    for new, old in zip(conoidal_defect(f), ref.conoidal_defect(f)):
        assert np.abs(new - old).max() < 1e-14
    _assert_bounds_the_angle_along_every_edge(f)
    s, r = smoothness(f), ref.smoothness(f, 1000)
    assert s.keys() == r.keys()
    assert abs(s["conoidal"] - r["conoidal"]) <= 1e-14
    rel = 1e-9 if noise <= 1e-5 else 1.0  # where the first code's star refinement was accurate
    assert abs(s["star_planarity"] - r["star_planarity"]) <= 1e-14 + rel * r["star_planarity"]
    assert s["c1_angle"] >= r["c1_angle"] - 1e-15  # the whole edge, not 1000 samples of it
    assert s["c1_angle"] == max(a.max() for a in c1_defect(f))  # smoothness() is the maximum of the fields
    if noise == 0.0:
        assert max(s.values()) < 1e-12  # a Lelievre net is smooth (thm 3)
    else:
        assert min(s.values()) > 1e-3 * noise  # and a perturbed one is not: the negative control


def _assert_bounds_the_angle_along_every_edge(f):
    """c1_defect is never below the angle at any of 1000 points of an edge, and is the largest one above 1e-12."""
    from nodes.geometry._certify import EXACT_ABOVE

    for new, fine in zip(c1_defect(f), ref.c1_defect(f, 1000)):
        assert new.shape == fine.shape
        assert (new >= fine - 1e-14 * (1.0 + fine)).all()
        # where the maximum is smooth in t, 1000 samples find it to ~1e-6; at a fold (pi) it is a kink
        big = (new > EXACT_ABOVE) & (new < np.pi - 1e-3)
        assert np.allclose(new[big], fine[big], rtol=1e-5, atol=0.0)
        assert (new <= np.pi).all()


@pytest.mark.parametrize("scale", [1e-60, 1.0, 1e40, 1e99])
@pytest.mark.parametrize("kind", ["smooth", "perturbed", "random"])
def test_closed_form_c1_bounds_the_sampled_angle_at_any_scale(kind, scale):
    """The closed-form C1 angle against the per-sample code on smooth, perturbed and random nets, huge and tiny."""
    rng = np.random.default_rng(7)
    if kind == "random":  # no structure at all: angles up to pi, folds, middles that decide
        i, j = np.meshgrid(np.arange(9.0), np.arange(8.0), indexing="ij")
        f = np.stack([i, j, np.zeros_like(i)], axis=-1) + 0.6 * rng.standard_normal((9, 8, 3))
    else:
        f = lelievre(thomsen_type1(0.6, u_count=11, v_count=9))
        if kind == "perturbed":
            f = f + 3e-3 * rng.standard_normal(f.shape)
    f = f * scale
    _assert_bounds_the_angle_along_every_edge(f)
    rows, cols = c1_defect(f)
    if kind == "smooth":
        assert max(rows.max(), cols.max()) < 1e-12
    else:
        assert min(np.median(rows), np.median(cols)) > 1e-4  # the negative control


def test_the_middle_of_an_edge_counts():
    """Planar stars without conoidal strips (a projective image of an A-net): the angle is 0 at both ends of every
    edge and peaks inside, where the conoidal coefficient puts it; the closed form finds the peak."""
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))
    H = np.array([[1.0, 0.1, 0.0, 0.2], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], [0.15, 0.1, 0.05, 1.0]])
    h = np.concatenate([f, np.ones(f.shape[:2] + (1,))], axis=-1) @ H.T
    g = h[..., :3] / h[..., 3:]
    ends = ref.c1_defect(g, 2)  # the angle at the two ends of each edge only
    assert max(a.max() for a in ends) < 1e-12
    for new, fine in zip(c1_defect(g), ref.c1_defect(g, 1000)):
        assert fine.max() > 1e-4
        assert np.allclose(new, fine, rtol=1e-5, atol=1e-15)


def test_panel_measures_agree_with_the_per_patch_code():
    rng = np.random.default_rng(3)
    f = lelievre(thomsen_type1(0.6, u_count=31, v_count=12)) + 1e-2 * rng.standard_normal((31, 12, 3))
    new, old = panel_table(f), ref.panel_table(f)
    assert new.keys() == old.keys()
    for k in new:
        if k == "area":  # now to 1e-10, against 30 x 30 points; the first code's 4 x 4 was off by 3e-9 here
            assert np.allclose(new[k], old[k], rtol=1e-8, atol=0.0)
            assert np.allclose(new[k], ref.patch_area(f, 30).ravel(), rtol=1e-12, atol=0.0)
        elif new[k].dtype.kind == "f":
            assert np.allclose(new[k], old[k], rtol=1e-13, atol=1e-15, equal_nan=True), k
        else:
            assert np.array_equal(new[k], old[k]), k
    assert np.array_equal(new["area"], patch_area(f).ravel())
    assert np.allclose(patch_area(f, 6), ref.patch_area(f, 6), rtol=1e-13)
    assert np.array_equal(twist(f), ref.twist(f)) and np.array_equal(warp(f), ref.warp(f))


def test_triangle_index_is_shared_per_grid_size():
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=8))
    _, t1, _ = bilinear_mesh(f, 3)
    _, t2, _ = bilinear_mesh(f + 1.0, 3)
    assert t1 is t2 and not t1.flags.writeable
    _, t3, _ = bilinear_mesh(f, 2)
    assert t3 is not t1 and t3.shape == (2 * 8 * 7 * 4, 3)


def test_panel_table_written_in_place_agrees_on_a_random_net(monkeypatch):
    """The columns written straight into the table (squared ruling ratios, strided axis) against the per-patch code,
    over many chunks, with flat patches (no axis) and right-angled corners (ruling angle pi/2) among them."""
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 200)
    rng = np.random.default_rng(5)
    i, j = np.meshgrid(np.arange(9.0), np.arange(7.0), indexing="ij")
    f = np.stack([i, j, np.zeros_like(i)], axis=-1)
    f[4:] += 0.3 * rng.standard_normal((5, 7, 3))  # rows 0..3: a flat square grid
    new, old = panel_table(f), ref.panel_table(f)
    for k in ("twist", "warp", "ruling_angle", "axis"):
        assert np.allclose(new[k], old[k], rtol=1e-13, atol=1e-15, equal_nan=True), k
    assert np.isnan(new["axis"][:18]).all() and np.allclose(new["ruling_angle"][:18], np.pi / 2)
    g = f.copy()
    g[6, 3, 2] += 0.1  # negative control: the four patches around f_63 change, no other
    moved = ~np.isclose(panel_table(g)["ruling_angle"], new["ruling_angle"], rtol=1e-12, atol=0.0)
    assert sorted(np.flatnonzero(moved).tolist()) == [5 * 6 + 2, 5 * 6 + 3, 6 * 6 + 2, 6 * 6 + 3]


def test_ruling_angles_from_the_area_coefficients_and_beyond_them():
    """The corner normals' squares from |N|^2's coefficients where the quadratic rule applies, the normals themselves
    on strongly twisted patches: both kinds in one net, every ruling angle as the per-patch code's."""
    from nodes.geometry import _area
    from nodes.geometry._vec import sdot

    rng = np.random.default_rng(11)
    i, j = np.meshgrid(np.arange(12.0), np.arange(9.0), indexing="ij")
    f = np.stack([i, j, 0.05 * i * j], axis=-1)
    f[7:] += 0.45 * rng.standard_normal((5, 9, 3))  # rows 7..: wild, twisted panels
    f[9, 3] = f[8, 3] + 0.8 * (f[8, 4] - f[8, 3]) + [0.0, 0.0, 2e-4]  # patch (8, 3): a needle-sharp corner at f_83
    g = np.moveaxis(f, -1, 0)
    f00, f10, f11, f01 = g[:, :-1, :-1], g[:, 1:, :-1], g[:, 1:, 1:], g[:, :-1, 1:]
    N0, a, b = (v.reshape(3, -1) for v in _area.affine_normals(f00, f10, f01, f11))
    _, q6 = _area.coefficients(N0, a, b, None)
    wide = np.empty(N0.shape[1], bool)
    got = _area.corner_squares(q6, np.empty((6, N0.shape[1])), wide)
    assert wide.any() and not wide.all()
    for n, v in zip(got, (N0, N0 + a, N0 + a + b, N0 + b)):
        exact = sdot(v, v)
        assert np.allclose(n[~wide], exact[~wide], rtol=1e-13, atol=0.0)
    new, old = panel_table(f)["ruling_angle"], ref.panel_table(f)["ruling_angle"]
    assert np.allclose(new, old, rtol=1e-13, atol=0.0)
    assert not np.allclose(new, panel_table(f + [0.0, 0.0, 1e-3] * rng.random(f.shape[:2] + (1,)))["ruling_angle"],
                           rtol=1e-9, atol=0.0)  # negative control: moved corners move the angles


@pytest.mark.parametrize("chunk", [1, 97, 4096])
def test_reduced_certificates_do_not_depend_on_the_blocks(net, monkeypatch, chunk):
    """smoothness() (maxima only, no per-edge arrays) gives the same floats in blocks of any size, equal to the
    maxima of the per-edge fields; the smooth net passes, the perturbed one fails every certificate."""
    rng = np.random.default_rng(7)
    smooth = lelievre(net)
    rough = smooth + 1e-4 * rng.standard_normal(smooth.shape)
    whole = {k: smoothness(g) for k, g in (("smooth", smooth), ("rough", rough))}
    fields = smoothness_fields(rough)
    assert whole["rough"] == {
        "star_planarity": float(fields["star"].max()),
        "conoidal": float(max(fields["conoidal_rows"].max(), fields["conoidal_cols"].max())),
        "c1_angle": float(max(fields["c1_along_rows"].max(), fields["c1_along_cols"].max())),
    }
    assert max(whole["smooth"].values()) <= 1e-9
    assert min(whole["rough"].values()) > 1e-7  # the negative control
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    assert {k: smoothness(g) for k, g in (("smooth", smooth), ("rough", rough))} == whole


@pytest.mark.parametrize("chunk", [1, 97, 1 << 16])
def test_panel_table_screens_miss_no_untwisted_patch_nor_parallel_diagonals(monkeypatch, chunk):
    """The two screens of a chunk (min twist against max mean edge, min |d1 x d2| against max mean edge^2) let
    through every untwisted patch (NaN axis) and every patch with parallel diagonals (the error names it), in
    chunks of any size; the negative control, the same net with the patch moved off its line, raises nothing."""
    from nodes.geometry import DegenerateError

    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    i, j = np.meshgrid(np.arange(6.0), np.arange(5.0), indexing="ij")
    f = np.stack([i, j, 0.1 * i * j], axis=-1)
    f[:2] = np.stack([i, j, np.zeros_like(i)], axis=-1)[:2]  # row 0 of patches: flat squares among twisted ones
    t = panel_table(f)
    untwisted = np.isnan(t["axis"]).any(axis=1)
    assert untwisted.tolist() == [True] * 4 + [False] * 16
    assert np.allclose(t["twist"][:4], 0.0) and (t["twist"][4:] > 1e-3).all()
    f[3, 2], f[4, 2], f[4, 3], f[3, 3] = [3, 2, 0], [4, 2, 0], [6, 2, 0], [5, 2, 0]  # patch (3, 2) on a line
    with pytest.raises(DegenerateError, match=r"patch \(i, j\) = \(3, 2\) has parallel diagonals"):
        panel_table(f)
    f[4, 3] += [0.0, 0.5, 0.3]
    assert np.isfinite(panel_table(f)["warp"]).all()


def test_star_cubic_in_place_is_the_newton_formula():
    """The stars' smallest root, in place with 2 e1 kept and no corners, is bit for bit the one from e1 alone and
    the Newton formula of the definition; reduced, it is the largest defect; it is the smallest singular value
    (numpy's SVD) of random stars, and a planar star's is zero while a bent one's is not (negative control)."""
    from nodes.geometry import _certify

    rng = np.random.default_rng(2)
    C, rows = 7, 5
    e1 = np.tile(np.r_[3.0, np.full(C - 2, 4.0), 3.0], rows)
    planar = np.arange(rows * C) % 3 == 0  # every third star planar (its edges in z = 0)
    G = []
    for n, flat in zip(e1.astype(int), planar):
        u = rng.standard_normal((n, 3))
        u[:, 2] *= 0.0 if flat else 1.0
        G.append(u / np.linalg.norm(u, axis=1)[:, None])
    e2 = np.array([sum(np.sum(np.cross(a, b) ** 2) for x, a in enumerate(u) for b in u[x + 1 :]) for u in G])
    e3 = np.array([sum(np.linalg.det(np.array([u[a], u[b], u[c]])) ** 2 for a in range(len(u))
                       for b in range(a + 1, len(u)) for c in range(b + 1, len(u))) for u in G])
    generic = _certify._star_defects(e1, e2, e3, C, 0, _certify.Deferred())
    fast = _certify._star_defects(e1, e2, e3, C, 0, _certify.Deferred(), e1x2=2.0 * e1, corners=False)
    assert same_bits(generic, fast)
    assert _certify._star_defects(e1, e2, e3, C, 0, _certify.Deferred(), reduce=True) == float(generic.max())
    x = e3 / e2  # the definition's step, written out
    x = x - (((x - e1) * x + e2) * x - e3) / ((3.0 * x - 2.0 * e1) * x + e2)
    near = ~(x > 1e-6 * e2)
    assert same_bits(generic[near], np.sqrt(np.maximum(x[near], 0.0)))
    svd = np.array([np.linalg.svd(u, compute_uv=False)[-1] for u in G])
    assert np.allclose(generic, svd, rtol=1e-10, atol=1e-12)
    assert (generic[planar] < 1e-7).all() and (generic[~planar] > 1e-3).all()


def _strip_by_itself(E: np.ndarray) -> float:
    """The conoidal defect of one strip from its edges (K, 3) alone: plane_defects of its unit edges."""
    from nodes.geometry import _certify

    U = np.ascontiguousarray(E.T)[:, None, :]  # (3, 1, K)
    return float(_certify.plane_defects(U / np.sqrt(U[0] * U[0] + U[1] * U[1] + U[2] * U[2]))[0])


@pytest.mark.parametrize("chunk", [1, 97, 4096])
@pytest.mark.parametrize("batch, rows", [(1, 1), (200, 7), (1 << 16, 256)])
def test_strips_batched_and_transposed_in_bands_are_each_strip_by_itself(net, monkeypatch, chunk, batch, rows):
    """The strips of rows, certified many chunks at a time (``_STRIP_BATCH``: a batch smaller than a chunk, one of a
    few chunks, one of the whole net), and the strips of columns, transposed a band of ``_TRANSPOSE_ROWS`` rows at
    a time, give every strip the bits of that strip certified by itself, in chunks of any size.  The negative
    control: one bent vertex f_ij makes the strips i - 1, i and j - 1, j non-conoidal, and no other."""
    from nodes.geometry import _certify

    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", chunk)
    monkeypatch.setattr(_certify, "_STRIP_BATCH", batch)
    monkeypatch.setattr(_certify, "_TRANSPOSE_ROWS", rows)
    smooth = lelievre(net)
    bent = smooth.copy()
    bent[40, 30, 2] += 0.05
    rng = np.random.default_rng(3)
    rough = smooth + 1e-4 * rng.standard_normal(smooth.shape)
    for f in (bent, rough):
        con_rows, con_cols = conoidal_defect(f)
        assert con_rows.tolist() == [_strip_by_itself(f[i + 1] - f[i]) for i in range(f.shape[0] - 1)]
        assert con_cols.tolist() == [_strip_by_itself(f[:, j + 1] - f[:, j]) for j in range(f.shape[1] - 1)]
        assert smoothness_fields(f)["conoidal_rows"].tolist() == con_rows.tolist()
        assert smoothness(f)["conoidal"] == max(con_rows.max(), con_cols.max())
    con_rows, con_cols = conoidal_defect(bent)
    assert np.flatnonzero(con_rows > 1e-4).tolist() == [39, 40]
    assert np.flatnonzero(con_cols > 1e-4).tolist() == [29, 30]
    assert max(np.delete(con_rows, [39, 40]).max(), np.delete(con_cols, [29, 30]).max()) < 1e-9


def _angles_of(cot2: np.ndarray) -> np.ndarray:
    from nodes.geometry import analysis

    k = len(cot2)
    w = cot2.copy()
    scratch = [np.full(k, np.nan) for _ in range(3)]
    return analysis.angle_from_cot2(w, *scratch, np.zeros(k, bool))


@pytest.mark.parametrize("far", [0, 3, 400])
def test_the_right_angle_series_is_within_an_ulp_of_the_arctangent(monkeypatch, far):
    """Ruling angles from the squared cotangent: near a right angle (cot^2 <= RIGHT_COT2) from the series at pi/2,
    every other one (beyond the screen, inf, NaN) from np.arctan, each within an ulp of arctan2(1, cot) whether few
    or many of its block are far from a right angle; a screen that passes every corner to the series fails this."""
    from nodes.geometry import analysis

    rng = np.random.default_rng(17)
    near = np.concatenate([[0.0, 1e-300, analysis.RIGHT_COT2, np.nextafter(analysis.RIGHT_COT2, 0.0)],
                           analysis.RIGHT_COT2 * rng.random(600), 1e-12 * rng.random(100)])
    away = np.concatenate([[np.nextafter(analysis.RIGHT_COT2, 1.0), 1.5e-4, 1e-3, 0.1, 1.0, 3.0, 1e3, 1e12, np.inf],
                           10.0 ** rng.uniform(-4, 8, 1000)])[:far]
    cot2 = rng.permutation(np.concatenate([near, away, [np.nan] if far else []]))
    got = _angles_of(cot2)
    want = np.arctan2(1.0, np.sqrt(cot2))
    ok = ~np.isnan(cot2)
    assert np.isnan(got[~ok]).all()
    ulp = np.spacing(np.maximum(want[ok], np.finfo(float).tiny))
    assert (np.abs(got[ok] - want[ok]) <= ulp).all()
    assert got[cot2 == 0.0].tolist() == [np.pi / 2]
    assert got[cot2 == np.inf].tolist() == [0.0] * int((cot2 == np.inf).sum())
    if far:  # negative control: a screen that sends every corner to the series is caught
        monkeypatch.setattr(analysis, "RIGHT_COT2", np.inf)
        broken = _angles_of(cot2[ok])
        assert not (np.abs(broken - want[ok]) <= ulp).all()


def test_the_largest_star_defect_comes_from_the_few_stars_that_can_have_it(monkeypatch):
    """Reduced, the stars' largest defect is screened: only stars whose first Newton step can reach the top take it.
    It is bit for bit the largest of every star's own defect, also where the star with the largest e3 / e2 is not
    the one whose step goes highest, with the net's corners (two edges, defect 0) among them, with all stars
    planar, and with a far star (the full path); a screen that only keeps the largest e3 / e2 fails it."""
    from nodes.geometry import _certify

    def both(e1, e2, e3, **kw):
        full = _certify._star_defects(e1, e2, e3, len(e1), 0, _certify.Deferred(), **kw)
        return _certify._star_defects(e1, e2, e3, len(e1), 0, _certify.Deferred(), reduce=True, **kw), full

    rng = np.random.default_rng(9)
    k = 500
    e1 = rng.choice([3.0, 4.0], k)
    e1[[0, 7]] = 2.0  # corners: their huge e3 / e2 must not count
    e2 = rng.uniform(0.5, 4.0, k)
    x0 = 1e-20 * rng.random(k)
    x0[[0, 7]] = 1.0
    # star 1: the largest x0; star 2 just below it, but with a small e2 its step rises above star 1's
    e1[[1, 2]], e2[[1, 2]], x0[1], x0[2] = 4.0, [4.0, 0.5], 1e-7, 1e-7 * (1.0 - 1e-7)
    e3 = x0 * e2
    got, full = both(e1, e2, e3)
    assert got == float(full.max()) and int(np.argmax(full)) == 2
    assert both(e1, e2, e3, e1x2=2.0 * e1)[0] == got
    zero = both(e1, e2, np.where(e1 <= 2, e3, 0.0))
    assert zero[0] == float(zero[1].max()) == 0.0
    far = e3.copy()
    far[3] = 0.5 * e2[3]  # a bent star: the screen gives way to the full path
    got_far, full_far = both(e1, e2, far)
    assert got_far == float(full_far.max()) > 0.1
    monkeypatch.setattr(_certify, "_NEWTON_RISE", 0.0)  # negative control: the top x0 alone
    assert both(e1, e2, e3)[0] != float(full.max())


def test_the_exact_angle_takes_sdot_coefficients_to_the_sign_of_a_zero(monkeypatch):
    """The C^1 coefficients are one einsum pass each (dot_into: +0 where sdot's sum of -0 products is -0); the edges
    taken to the exact largest angle get sdot's own, whose zeros' signs its roots see.  On a folded net of small whole
    numbers with such a -0 among them (the control: it is there), the exact path sees every bit it sees with sdot's
    passes, the signs of its zeros too."""
    from nodes.geometry import _certify

    x = [[2, 1, -1, -1], [3, 1, 3, -3], [-1, 2, 1, -3], [3, 3, 2, -1]]
    y = [[3, 0, 3, 1], [1, -3, -2, -2], [-1, -3, -2, 2], [-2, -3, -2, -2]]
    z = [[1, 0, 1, -1], [1, 1, 0, 1], [0, -1, 1, -1], [1, -1, 0, 0]]
    f = np.stack([x, y, z], axis=-1).astype(float)
    seen: list[list[np.ndarray]] = []
    largest = _certify._largest_angle

    def spy(*args):
        seen.append([a.copy() for a in args])
        return largest(*args)

    monkeypatch.setattr(_certify, "_largest_angle", spy)
    got = c1_defect(f)
    fast, seen[:] = [list(a) for a in seen], []
    monkeypatch.setattr(_vec, "EINSUM_DOTS", False)  # every dot product sdot's passes
    want = c1_defect(f)
    assert same_bits(got, want)
    assert [[a.tobytes() for a in call] for call in fast] == [[a.tobytes() for a in call] for call in seen]
    assert any(np.signbit(a[a == 0.0]).any() for call in seen for a in call[:6])


def test_the_largest_c1_bound_without_a_root_an_edge_is_each_edges_own(monkeypatch):
    """Reduced, the C^1 pass finds its largest bound max_k |D_k| / P_k |e| from the squares (D_k / P_k)^2 |e|^2 (no
    square root an edge) and computes only the edges within a margin of the largest: bit for bit the largest of every
    edge's own bound, on near-ties whose order the squares' roundings change (the control: with no margin, the edge
    of the largest square alone, it is not), with the middle coefficient deciding; beyond EXACT_ABOVE and for a
    zero maximum it gives way (None) to the full pass."""
    from nodes.geometry import _certify

    rng = np.random.default_rng(0)  # one of the draws where the square's roundings do change the order
    k = 4000
    le = rng.uniform(1e-8, 1e-6, k)
    p0, p2, px = rng.uniform(0.5, 2.0, (3, k))
    d0 = 1e-16 * rng.uniform(-1.0, 1.0, k) * p0
    d2 = 1e-16 * rng.uniform(-1.0, 1.0, k) * p2
    dx = 3e-13 / np.sqrt(le) * px * rng.choice([-1.0, 1.0], k)  # every bound 3e-13 but for its roundings
    args = (d0, dx, d2, p0, px, p2, le)

    def each(d0, dx, d2, p0, px, p2, le):
        return float((np.maximum(np.maximum(np.abs(d0) / p0, np.abs(d2) / p2), np.abs(dx) / px) * np.sqrt(le)).max())

    want = each(*args)
    assert _certify._largest_bound(*args) == want
    assert _certify._largest_bound(d0, d0, d2, p0, px, p2, le) == each(d0, d0, d2, p0, px, p2, le)  # the ends
    assert _certify._largest_bound(d0, 1e4 * dx, d2, p0, px, p2, le) is None  # beyond EXACT_ABOVE
    assert _certify._largest_bound(0 * d0, 0 * dx, 0 * d2, p0, px, p2, le) is None  # planar
    monkeypatch.setattr(_certify, "_TIE", 0.0)
    assert _certify._largest_bound(*args) != want


def test_the_padding_patches_leave_a_near_orthogonal_net_on_the_right_angle_series(monkeypatch):
    """panel_table's flat rows end in a padding patch whose edges are no patch's; its squared cotangent is set to a
    right angle's, so that a net whose corners are all within 0.01 rad of one (a fine Thomsen net) takes the series
    alone in every chunk (no gather of far corners), with the same table."""
    from nodes.geometry import analysis

    f = lelievre(thomsen_type1(0.6, u_count=200, v_count=150))
    seen: list[float] = []
    series = analysis.angle_from_cot2

    def spy(w, *args):
        seen.append(float(w.max()))
        return series(w, *args)

    monkeypatch.setattr(analysis, "angle_from_cot2", spy)
    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 4 * 150 * 20)  # chunks of 20 rows (40 on the pool)
    got = panel_table(f)
    assert len(seen) >= 5 and max(seen) <= analysis.RIGHT_COT2
    assert np.abs(got["ruling_angle"] - np.pi / 2).max() < 0.01
    monkeypatch.setattr(analysis, "RIGHT_COT2", 0.0)  # every corner by np.arctan: within an ulp
    assert np.allclose(panel_table(f)["ruling_angle"], got["ruling_angle"], rtol=3e-16, atol=0.0)
