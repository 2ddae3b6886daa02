"""Panel families: exact counts on nets of known symmetry, invariance under rigid motions, negative controls.

The hypar z = c x y sampled on a square grid symmetric about 0 (n x n panels,
n even) has the symmetry group D2d of the hyperbolic paraboloid restricted to
the grid: the proper part (rotations by pi about x, y and z) maps panel
(alpha, beta) -> (+-alpha, +-beta), alpha, beta the half-integer panel
centres; the improper part (the mirrors x = +-y, the rotoreflections) swaps
alpha and beta.  A panel's edges and diagonals (h sqrt(1 + c^2 h^2 (|alpha|
+- 1/2)^2), ..., h sqrt(2 + c^2 h^2 (alpha +- beta)^2)) tell (|alpha|, |beta|)
apart, so there are exactly (n/2)^2 families up to proper motions and
(n/2)(n/2 + 1)/2 when mirror images count as one.
"""
from __future__ import annotations

import numpy as np
import pytest
from node_helpers import run

import nodes.geometry.panels as pn
from graph_engine.node import ParamError
from nodes.geometry import GeometryError, lelievre, panel_table, thomsen_type1


def _quads(f: np.ndarray) -> np.ndarray:
    return np.stack([f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]], axis=2).reshape(-1, 4, 3)


def _hypar(n: int, c: float = 0.3, h: float = 0.5) -> np.ndarray:
    x = (np.arange(n + 1) - n / 2) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.stack([X, Y, c * X * Y], axis=-1)


def _rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.fixture(params=["pairs", "one by one"])
def method(request, monkeypatch):
    """Both ways of forming families: all candidate pairs at once, and leader by leader (crowded cells)."""
    if request.param == "one by one":
        monkeypatch.setattr(pn, "_PAIRWISE_POPULATION", -1)
    return request.param


@pytest.mark.parametrize("n", [4, 8, 10])
def test_the_hypar_has_its_symmetry_count(n, method):
    q = _quads(_hypar(n))
    proper = pn.panel_families(q, 1e-9)
    mirrored = pn.panel_families(q, 1e-9, mirror=True)
    assert proper.max() + 1 == (n // 2) ** 2
    assert mirrored.max() + 1 == (n // 2) * (n // 2 + 1) // 2
    # the families are the orbits: panel (i, j) with its images (n-1-i, j), (i, n-1-j), and (j, i) for mirror
    fam = proper.reshape(n, n)
    assert (fam == fam[::-1]).all() and (fam == fam[:, ::-1]).all()
    assert not (fam == fam.T).all()
    mfam = mirrored.reshape(n, n)
    assert (mfam == mfam.T).all() and (mfam == mfam[::-1]).all()
    # numbered in the order of their first panel
    first = [int(np.flatnonzero(proper == k)[0]) for k in range(proper.max() + 1)]
    assert first == sorted(first)


def _by_hand(q: np.ndarray, t: float, mirror: bool) -> list[int]:
    """The rule, one panel at a time: a panel joins the earliest family whose first panel it matches, or starts one."""
    leaders, out = [], []
    for p in range(len(q)):
        k = next((n for n, lead in enumerate(leaders) if pn.congruent(q[lead], q[p], t, mirror=mirror)), None)
        if k is None:
            leaders.append(p)
            k = len(leaders) - 1
        out.append(k)
    return out


@pytest.mark.parametrize("mirror", [False, True])
def test_families_follow_the_rule_where_tolerance_chains(method, mirror):
    """Shapes scattered by about the tolerance, so that matches chain (A ~ B ~ C, A !~ C): the families are
    still exactly those of the rule taken one panel at a time."""
    rng = np.random.default_rng(11)
    base = rng.normal(size=(3, 4, 3))
    t = 0.05
    q = []
    for k in range(90):
        shape = base[k % 3] + rng.normal(size=(4, 3)) * 0.03
        shape = shape * (-1 if mirror and k % 2 else 1)  # some mirror images
        q.append((shape @ _rotation(k).T + rng.normal(size=3))[pn.RELABELLINGS[k % 8]])
    q = np.array(q)
    want = _by_hand(q, t, mirror)
    assert len(set(want)) < 60 and len(set(want)) > 6  # neither all apart nor all together: chains exist
    assert pn.panel_families(q, t, mirror=mirror).tolist() == want


def test_a_panel_joins_the_earliest_leader_even_when_a_later_one_is_decided_first(method):
    """Five panels along a chain of shapes, each matching only its neighbours in shape, in the index order
    y, x, h2, h1, c with the shapes y - x - h2 - c - h1: y leads, x joins y, h2 leads (x is no leader), h1
    leads, and c, matching h2 and h1, joins h2, the earlier of the two."""
    def quad(s):
        return np.array([[0, 0, 0], [1 + s, 0, 0], [1.1 + s, 0.9, 0.3], [0, 1.2, 0]])

    t = 1e-3
    lo, hi = 0.0, 0.1  # the step in s at which two of these quads stop matching
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pn.congruent(quad(0), quad(mid), t) else (lo, mid)
    step = 0.6 * lo
    shapes = {"y": 0, "x": 1, "h2": 2, "c": 3, "h1": 4}
    order = ["y", "x", "h2", "h1", "c"]
    q = np.array([quad(step * shapes[name]) for name in order])
    for a in range(5):  # the chain: neighbours in shape match, panels two steps apart do not
        for b in range(5):
            near = abs(shapes[order[a]] - shapes[order[b]]) <= 1
            assert pn.congruent(q[a], q[b], t) == near, (order[a], order[b])
    assert _by_hand(q, t, False) == [0, 0, 1, 2, 1]
    assert pn.panel_families(q, t).tolist() == [0, 0, 1, 2, 1]


def test_a_perturbed_panel_leaves_its_family(method):
    """Negative control: one vertex moved by 10 tolerances takes its four panels out of their families."""
    f = _hypar(8)
    t = 1e-4
    base = pn.panel_families(_quads(f), t)
    g = f.copy()
    g[3, 5, 2] += 10 * t
    moved = pn.panel_families(_quads(g), t)
    touched = [2 * 8 + 4, 2 * 8 + 5, 3 * 8 + 4, 3 * 8 + 5]  # the panels with corner f_35
    others = np.setdiff1d(np.arange(64), touched)
    assert moved.max() + 1 == base.max() + 1 + 4
    for k in touched:  # alone now: no other panel shares its family
        assert np.count_nonzero(moved == moved[k]) == 1
    _, same = np.unique(moved[others], return_inverse=True)
    _, was = np.unique(base[others], return_inverse=True)
    assert np.array_equal(same, was)  # the other panels keep their families
    g[3, 5, 2] = f[3, 5, 2] + 0.4 * t  # within the tolerance: nothing changes
    assert np.array_equal(pn.panel_families(_quads(g), t), base)


def test_families_do_not_care_where_or_how_a_panel_lies():
    """A rigid motion of every panel on its own, and a relabelling of its corners, change nothing."""
    f = lelievre(thomsen_type1(0.6, u_count=9, v_count=9))
    q = _quads(f)
    base = pn.panel_families(q, 1e-9)
    rng = np.random.default_rng(7)
    moved = np.empty_like(q)
    for k in range(len(q)):
        R = _rotation(k)
        moved[k] = (q[k] @ R.T + rng.normal(size=3) * 100.0)[pn.RELABELLINGS[rng.integers(8)]]
    assert np.array_equal(pn.panel_families(moved, 1e-9), base)
    mirrored = moved * [1.0, 1.0, -1.0]  # every panel mirrored: one family each still, proper or not
    assert np.array_equal(pn.panel_families(mirrored, 1e-9), base)
    half = np.where((np.arange(len(q)) % 2 == 0)[:, None, None], moved, mirrored)
    assert pn.panel_families(half, 1e-9).max() >= base.max()  # chiral twins apart without mirror ...
    assert np.array_equal(pn.panel_families(half, 1e-9, mirror=True), pn.panel_families(q, 1e-9, mirror=True))


def test_thomsen_has_far_fewer_families_than_panels():
    f = lelievre(thomsen_type1(0.6, u_count=17, v_count=17))
    fam = pn.panel_families(panel_table(f)["corners"], 1e-9)
    assert fam.max() + 1 == 64  # 256 panels in orbits of four (the rotations by pi about three axes)
    assert np.bincount(fam).tolist() == [4] * 64


def test_a_grid_of_equal_panels_is_one_family_and_a_mirror_twin_is_not():
    i, j = np.meshgrid(np.arange(40.0), np.arange(30.0), indexing="ij")
    f = np.stack([1.5 * i, j, 0.0 * i], axis=-1)
    f[1::2, 1::2, 2] += 0.2  # every panel a rectangle with one corner lifted: that quad or its mirror image
    fam = pn.panel_families(_quads(f), 1e-9).reshape(39, 29)
    i, j = np.meshgrid(np.arange(39), np.arange(29), indexing="ij")
    assert np.array_equal(fam, (i + j) % 2)  # lifted c0 or c2 (a rotation apart), or c1 or c3 (mirror images)
    assert pn.panel_families(_quads(f), 1e-9, mirror=True).max() == 0
    a = np.array([[0, 0, 0], [1, 0, 0], [1.2, 0.9, 0.3], [0, 1.1, 0]])
    assert pn.congruent(a, a[[1, 2, 3, 0]] @ _rotation(1).T + 3.0, 1e-12)
    assert not pn.congruent(a, a * [-1, 1, 1], 1e-6) and pn.congruent(a, a * [-1, 1, 1], 1e-12, mirror=True)
    assert not pn.congruent(a, a[[0, 2, 1, 3]], 1e-6)  # not a relabelling of the quad's cycle
    twins = np.stack([a, a * [-1, 1, 1]])
    assert pn.panel_families(twins, 1e-6).tolist() == [0, 1]
    assert pn.panel_families(twins, 1e-6, mirror=True).tolist() == [0, 0]


def test_the_tolerance_is_a_corner_distance():
    a = np.array([[0, 0, 0], [1, 0, 0], [1.2, 0.9, 0.3], [0, 1.1, 0]])
    b = a.copy()
    b[2, 2] += 1e-3  # one corner 1 mm off: after the best alignment all four corners share it, about 0.75 mm
    assert pn.panel_families(np.stack([a, b]), 1e-3).tolist() == [0, 0]
    assert pn.panel_families(np.stack([a, b]), 1e-4).tolist() == [0, 1]
    assert pn.panel_families(np.stack([a, a + 1e-13]), 0.0).tolist() == [0, 0]  # the floor: rounding only
    assert pn.volume_bound(0.0, 2.0) == 0.0


def test_bad_corners_are_named():
    with pytest.raises(GeometryError, match=r"corners: expected shape \(P, 4, 3\)"):
        pn.panel_families(np.zeros((3, 3, 3)), 1e-3)
    with pytest.raises(GeometryError, match="corners: non-finite value at index"):
        pn.panel_families(np.full((1, 4, 3), np.nan), 1e-3)
    with pytest.raises(GeometryError, match="tolerance must be >= 0"):
        pn.panel_families(np.zeros((1, 4, 3)), -1.0)
    assert pn.panel_families(np.zeros((0, 4, 3)), 1e-3).tolist() == []
    one = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0]]], float)
    assert pn.panel_families(one, 1e-3).tolist() == [0]
    assert pn.panel_families(np.concatenate([one, one * 2, one * 3]), 1e-3).tolist() == [0, 1, 2]  # all different


def test_analyze_panels_reports_families():
    pts = _hypar(8).reshape(-1, 3).tolist()
    nodes = {"p": ("net.points", {"points": pts, "columns": 9}),
             "t": ("analyze.panels", {"tolerance": 1e-6}), "m": ("analyze.panels", {"mirror": True})}
    ev, st = run(nodes, [("p.net", "t.net"), ("p.net", "m.net")])
    assert st["t"].status == "ok" and st["m"].status == "ok", (st["t"].messages, st["m"].messages)
    assert (ev.value("t", "unique_panels"), ev.value("m", "unique_panels")) == (16, 10)
    table = ev.value("t", "table")
    assert table.columns["family"].tolist() == pn.panel_families(_quads(_hypar(8)), 1e-6).tolist()
    assert table.units["area"] == "m^2" and table.units["c00_x"] == "m" and "family" not in table.units
    with pytest.raises(ParamError, match="param 'tolerance': must be >= 0"):
        run({"p": nodes["p"], "t": ("analyze.panels", {"tolerance": -1.0})}, [("p.net", "t.net")])


@pytest.mark.parametrize("mirror", [False, True])
def test_the_best_relabelling_first_answers_as_trying_every_agreeing_one(mirror):
    """Near-squares (many relabellings agree on the distances), moved, relabelled and shaken by about t."""
    rng = np.random.default_rng(5)
    n, t = 4000, 0.02
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    A = sq + rng.normal(scale=0.01, size=(n, 4, 3))
    B = A[np.arange(n)[:, None], pn.RELABELLINGS[rng.integers(0, 8, n)]] @ _rotation(3).T + 2.0
    B = B + rng.normal(scale=0.6 * t, size=B.shape)
    if mirror:
        B[::3, :, 2] *= -1.0
    A, B = pn._centred(A), pn._centred(B)
    dA, dB = pn.corner_distances(A), pn.corner_distances(B)
    vA, vB = pn.signed_volumes(A), pn.signed_volumes(B)
    lA, lB = dA.max(axis=1), dB.max(axis=1)
    got = pn._matches(A, dA, vA, lA, B, dB, vB, lB, t, 2 * t, mirror)
    # every relabelling whose distances (and volume) agree, verified by Kabsch
    mismatch = np.abs(dB[:, pn._DIST_PERM] - dA[:, None, :]).max(axis=2)
    beta = pn.volume_bound(t, np.maximum(lA, lB) + 2 * t)
    vol_ok = (np.abs(np.abs(vB) - np.abs(vA)) <= beta)[:, None] if mirror else \
        np.abs(vB[:, None] * pn._PARITY - vA[:, None]) <= beta[:, None]
    dev = np.stack([pn._kabsch_deviation(A, B[:, s], mirror=mirror) for s in pn.RELABELLINGS], axis=1)
    agree = (mismatch <= 2 * t) & vol_ok
    want = (agree & (dev <= t)).any(axis=1)
    assert np.array_equal(got, want)
    assert 0 < want.sum() < n  # some pairs match and some do not
    best = np.where(agree, mismatch, np.inf).argmin(axis=1)
    assert ((dev[np.arange(n), best] > t) & want).any()  # and the best relabelling alone would have missed some


def _flagship_corners() -> np.ndarray:
    from pathlib import Path

    import graph_engine
    from graph_engine import Evaluator

    ev = Evaluator(graph_engine.load(Path(__file__).resolve().parents[1] / "examples" / "thomsen.json"))
    ev.evaluate()
    return np.asarray(panel_table(ev.values("surface")["net"].points)["corners"])


def _copies_net() -> np.ndarray:
    """Random panels with moved, relabelled, mirrored and slightly shaken copies, in a shuffled order."""
    rng = np.random.default_rng(11)
    base = rng.normal(size=(20, 4, 3))
    q = np.concatenate([base, base @ _rotation(1).T + 3.0, base[:, [2, 3, 0, 1]] @ _rotation(2).T,
                        base * [1, 1, -1], base + rng.normal(scale=3e-4, size=base.shape)])
    return q[rng.permutation(len(q))]


def _planar_net() -> np.ndarray:
    i, j = np.meshgrid(np.arange(12.0), np.arange(12.0), indexing="ij")
    return _quads(np.stack([i + 0.01 * (i % 3), j + 0.02 * (j % 2), 0 * i], axis=-1))


@pytest.mark.parametrize("mirror", [False, True])
@pytest.mark.parametrize("net", ["flagship", "copies", "planar", "hypar"])
def test_every_way_of_verifying_gives_the_same_families(net, mirror, monkeypatch):
    """The lazy verification of one chunk (only the pairs that can decide), the chunked verification of every
    pair and the leader-by-leader search agree; on the small nets with the rule applied by hand too."""
    q = {"flagship": _flagship_corners, "copies": _copies_net, "planar": _planar_net,
         "hypar": lambda: _quads(_hypar(12))}[net]()
    for t in (1e-9, 1e-3, 5e-3):
        lazy = pn.panel_families(q, t, mirror=mirror)
        with monkeypatch.context() as m:
            m.setattr(pn, "CHUNK_ELEMENTS", 64)  # many chunks: every candidate pair verified, then resolved
            chunked = pn.panel_families(q, t, mirror=mirror)
        with monkeypatch.context() as m:
            m.setattr(pn, "_PAIRWISE_POPULATION", -1)
            one_by_one = pn.panel_families(q, t, mirror=mirror)
        assert np.array_equal(lazy, chunked) and np.array_equal(lazy, one_by_one), (t, mirror)
        if net in ("copies", "planar"):
            assert lazy.tolist() == _by_hand(q, t, mirror), (t, mirror)
    if net == "copies":  # the copies are found, and mirror images only with mirror
        fam = pn.panel_families(q, 1e-3, mirror=mirror)
        assert fam.max() + 1 == (20 if mirror else 40)
