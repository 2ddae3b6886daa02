"""Panel families: which panels of a net are the same part, up to a rigid motion, within a tolerance.

A fabricator makes one mould, one cutting pattern or one bending set-up per
*family*.  Two panels belong to one family when a rigid motion (a rotation
and a translation; with ``mirror=True`` also a reflection) brings every corner
of one within ``tolerance`` of the corresponding corner of the other, the
corners taken in their order around the quad, up to the quad's own
symmetries (the 8 relabellings of the cycle c0 c1 c2 c3 that start at any
corner and run either way).

The search has two stages:

1. *Invariants.*  A rigid motion keeps the six pairwise distances of the
   corners (the four edges, the two diagonals) and, when it is proper, the
   oriented volume det(c1 - c0, c2 - c0, c3 - c0) (a reflection flips its
   sign).  Moving each corner by at most t changes each distance by at most
   2t and the volume by at most a bound of :func:`volume_bound`, so panels
   of one family have their sorted edge lengths, sorted diagonals and means
   within 2t.  The panels are hashed on a grid of the mean edge and the mean
   diagonal with cells of 4t; a panel's candidates are in its own cell and
   the neighbouring cells on the sides it lies nearest (four cells), and
   their invariants must agree within 2t.
2. *Verification.*  For every relabelling whose distances (and, without
   ``mirror``, signed volume) agree, the exact least-squares rigid alignment
   of the four corners (Kabsch: the SVD of the 3 x 3 correlation matrix,
   its last singular direction flipped when needed for a proper rotation)
   is computed and the largest remaining corner distance compared with t.

Families are formed in row-major panel order: a panel that matches no
earlier family's first panel (its *representative*) starts a new family;
otherwise it joins the earliest one it matches.  So every panel is within the
tolerance of its family's representative (two members are within twice the
tolerance of each other), and the result does not depend on how the panels
were hashed.
"""
from __future__ import annotations

from typing import overload

import numpy as np

from ._vec import CHUNK_ELEMENTS, Check
from .errors import GeometryError, ShapeError, as_points, as_real

__all__ = ["RELABELLINGS", "corner_distances", "signed_volumes", "volume_bound", "congruent", "panel_families",
           "TOLERANCE_FLOOR"]

#: The relabellings of a quad's corner cycle (c0, c1, c2, c3): the four rotations, then the four reversals.
RELABELLINGS = np.array([[0, 1, 2, 3], [1, 2, 3, 0], [2, 3, 0, 1], [3, 0, 1, 2],
                         [0, 3, 2, 1], [3, 2, 1, 0], [2, 1, 0, 3], [1, 0, 3, 2]])

#: Smallest tolerance used, relative to the size of the corners' bounding box: below it, rounding decides.
TOLERANCE_FLOOR = 1e-12

# the six corner pairs, in the order of corner_distances: the edges c0c1, c1c2, c2c3, c3c0, the diagonals c0c2, c1c3
_PAIRS = ((0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3))
_SLOT = {frozenset(p): k for k, p in enumerate(_PAIRS)}
_PAIR_TAIL, _PAIR_HEAD = np.array([p[0] for p in _PAIRS]), np.array([p[1] for p in _PAIRS])
# distances of the relabelled panel: d(panel[sigma]) = d(panel)[_DIST_PERM[sigma]]
_DIST_PERM = np.array([[_SLOT[frozenset((s[a], s[b]))] for a, b in _PAIRS] for s in RELABELLINGS])
# a relabelling multiplies the oriented volume by its parity (a 4-cycle and a transposition are odd)
_PARITY = np.array([round(float(np.linalg.det(np.eye(4)[s]))) for s in RELABELLINGS], dtype=np.float64)


def _corners(corners, name: str = "corners") -> np.ndarray:
    c = as_points(name, corners, ndim=3)
    if c.shape[1] != 4:
        raise ShapeError(f"{name}: expected shape (P, 4, 3) (four corners per panel), got {c.shape}")
    return c


def _centred(c: np.ndarray) -> np.ndarray:
    """Corners with each panel's centroid at the origin (the best alignment is then a rotation about 0)."""
    return c - c.mean(axis=1, keepdims=True)


def corner_distances(corners) -> np.ndarray:
    """The six corner distances of every panel, (P, 6): edges c0c1, c1c2, c2c3, c3c0, diagonals c0c2, c1c3.

    >>> q = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]], float)
    >>> corner_distances(q).round(6).tolist()
    [[1.0, 1.0, 1.0, 1.0, 1.414214, 1.414214]]
    """
    c = np.asarray(corners, dtype=np.float64)
    e = c[:, _PAIR_HEAD] - c[:, _PAIR_TAIL]  # (P, 6, 3), all six at once: the same sums as one norm per pair
    return np.sqrt(np.add.reduce(e * e, axis=-1))


def signed_volumes(corners) -> np.ndarray:
    """det(c1 - c0, c2 - c0, c3 - c0) of every panel (six times the oriented volume of its tetrahedron), (P,).

    A rotation keeps it, a reflection flips its sign; 0 for a planar panel.

    >>> q = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 0]]], float)
    >>> signed_volumes(q).tolist(), signed_volumes(q * [1, 1, -1]).tolist()
    ([-1.0], [1.0])
    """
    c = np.asarray(corners, dtype=np.float64)
    a, b, d = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0], c[:, 3] - c[:, 0]
    return np.einsum("pi,pi->p", a, np.cross(b, d))


@overload
def volume_bound(t: float, length: float) -> float: ...
@overload
def volume_bound(t: float, length: np.ndarray) -> np.ndarray: ...
def volume_bound(t: float, length: np.ndarray | float) -> np.ndarray | float:
    """How far :func:`signed_volumes` can move when each corner moves by at most ``t``.

    ``length`` bounds the corner distances.  The three edge vectors from c0
    change by at most 2t each; expanding the determinant and Hadamard's
    inequality give 3 (2t) L^2 + 3 (2t)^2 L + (2t)^3.

    >>> volume_bound(0.5, 1.0)
    7.0
    """
    return 6.0 * t * length * length + 12.0 * t * t * length + 8.0 * t ** 3


def _det3(M: np.ndarray) -> np.ndarray:
    """The determinants of a stack of 3 x 3 matrices (n, 3, 3), by the cofactor expansion along the first row."""
    a, b, c = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    return (a * (M[:, 1, 1] * M[:, 2, 2] - M[:, 1, 2] * M[:, 2, 1])
            - b * (M[:, 1, 0] * M[:, 2, 2] - M[:, 1, 2] * M[:, 2, 0])
            + c * (M[:, 1, 0] * M[:, 2, 1] - M[:, 1, 1] * M[:, 2, 0]))


def _kabsch_deviation(a: np.ndarray, b: np.ndarray, *, mirror: bool) -> np.ndarray:
    """The largest corner distance after the least-squares rigid alignment of each centred b[n] onto centred a.

    ``a`` (4, 3) or (n, 4, 3), ``b`` (n, 4, 3), all with their centroid at the origin.  With ``mirror`` the
    better of the best proper and the best improper alignment.
    """
    a = np.broadcast_to(a, b.shape)
    H = np.einsum("nki,nkj->nij", b, a)  # sum_k b_k a_k^T
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, 1, 2)
    d = np.sign(_det3(V) * _det3(U))  # the signs of +-1 determinants: the explicit formula is exact enough
    d[d == 0] = 1.0
    out = None
    for sign in ((1.0, -1.0) if mirror else (1.0,)):
        D = np.ones((len(b), 3))
        D[:, 2] = sign * d
        R = np.einsum("nij,nj,nkj->nik", V, D, U)  # V diag(D) U^T
        moved = np.einsum("nkj,nij->nki", b, R)  # R b_k
        dev = np.linalg.norm(moved - a, axis=-1).max(axis=1)
        out = dev if out is None else np.minimum(out, dev)
    assert out is not None  # one sign at least
    return out


def congruent(a, b, tolerance: float, *, mirror: bool = False) -> bool:
    """Whether the quads ``a`` and ``b`` ((4, 3) corners in cycle order) are congruent within ``tolerance``.

    True when some relabelling of b (see :data:`RELABELLINGS`) and a rigid
    motion (proper, or with ``mirror`` also improper) bring every corner of b
    within ``tolerance`` of the corresponding corner of a.

    >>> a = np.array([[0, 0, 0], [1, 0, 0], [1.2, 0.9, 0.3], [0, 1.1, 0]])  # a twisted, irregular quad
    >>> turn = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    >>> congruent(a, a[[2, 3, 0, 1]] @ turn.T + 5.0, 1e-9)
    True
    >>> congruent(a, a * [1, 1, -1], 1e-9), congruent(a, a * [1, 1, -1], 1e-9, mirror=True)
    (False, True)
    """
    a = _corners(np.asarray(a, dtype=np.float64)[None], "congruent: a")[0]
    b = _corners(np.asarray(b, dtype=np.float64)[None], "congruent: b")[0]
    t = float(as_real("congruent: tolerance", tolerance))
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    dev = _kabsch_deviation(a, np.stack([b[s] for s in RELABELLINGS]), mirror=mirror)
    return bool(dev.min() <= t)


def _sorted_distances(dist: np.ndarray) -> np.ndarray:
    """Each panel's edge lengths sorted, then its diagonals sorted, (P, 6): any relabelling permutes the edges
    among themselves and the diagonals among themselves, so these are kept by it."""
    out = np.empty_like(dist)
    out[:, :4] = np.sort(dist[:, :4], axis=1)
    out[:, 4:] = np.sort(dist[:, 4:], axis=1)
    return out


def _near(sa: np.ndarray, sb: np.ndarray, r: float) -> np.ndarray:
    """Whether the sorted edge lengths and sorted diagonals (:func:`_sorted_distances`) of two panels all agree
    within r."""
    return np.abs(sa - sb).max(axis=1) <= r


def _grid(g: np.ndarray, h: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell (int64) of every value of g on a grid of step h, and the side (-1 or +1) of the neighbour cell that
    can hold values within r (h = 2r: each value is within r of exactly one of its cell's two walls)."""
    c = np.floor(g / h)
    side = np.where(g - c * h < r, -1, 1).astype(np.int8)
    return c.astype(np.int64), side


def _rank(values: np.ndarray, table: np.ndarray) -> np.ndarray:
    """The index of each value in the sorted ``table``, or -1 where it is not in it."""
    k = np.searchsorted(table, values)
    k = np.minimum(k, len(table) - 1)
    return np.where(table[k] == values, k, -1)


def panel_families(corners, tolerance: float, *, mirror: bool = False, check: Check = None) -> np.ndarray:
    """The family of every panel: panels congruent up to a rigid motion within ``tolerance`` share one.

    Parameters
    ----------
    corners : (P, 4, 3) array
        The corners of each panel around the quad (for a net's patch P_ij:
        f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1, as in ``panel_table``).
    tolerance : float
        The largest corner distance after the best alignment (same unit as
        the corners); at least :data:`TOLERANCE_FLOOR` times the size of the
        corners' bounding box is used.
    mirror : bool
        Whether a panel and its mirror image are one family (a reflection
        counts as a rigid motion).

    Returns
    -------
    (P,) int64 array
        Family numbers 0, 1, ... in the order of their first panel (see the
        module docstring for how families are formed).

    Examples
    --------
    Nine squares, one of them stretched:

    >>> i, j = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    >>> f = np.stack([i, j, 0 * i], axis=-1)
    >>> f[3, :, 0] += 0.5
    >>> q = np.stack([f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]], axis=2).reshape(-1, 4, 3)
    >>> panel_families(q, 1e-9).tolist()
    [0, 0, 0, 0, 0, 0, 1, 1, 1]
    """
    C = _corners(corners)
    t = float(as_real("panel_families: tolerance", tolerance))
    if t < 0.0:
        raise GeometryError(f"panel_families: tolerance must be >= 0, got {t!r}")
    P = len(C)
    if P == 0:
        return np.zeros(0, dtype=np.int64)
    lo, hi = C.reshape(-1, 3).min(axis=0), C.reshape(-1, 3).max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    t = max(t, TOLERANCE_FLOOR * size, np.finfo(float).tiny)
    r = 2.0 * t

    # stage 1: invariants, in chunks of panels
    X = np.empty_like(C)  # the centred corners, kept for the alignments
    dist = np.empty((P, 6))
    vol = np.empty(P)
    step = max(1, CHUNK_ELEMENTS // 4)
    for a in range(0, P, step):
        if check is not None:
            check()
        b = min(a + step, P)
        Xa = X[a:b] = _centred(C[a:b])
        dist[a:b] = corner_distances(Xa)
        vol[a:b] = signed_volumes(Xa)
    reach = dist.max(axis=1)  # bounds the corner distances, for the volume bound

    c1, s1 = _grid(dist[:, :4].mean(axis=1), 2.0 * r, r)
    c2, s2 = _grid(dist[:, 4:].mean(axis=1), 2.0 * r, r)
    u1, u2 = np.unique(c1), np.unique(c2)
    n2 = len(u2)
    cell = _rank(c1, u1) * n2 + _rank(c2, u2)
    order = np.argsort(cell, kind="stable")
    cells, starts, counts = np.unique(cell[order], return_index=True, return_counts=True)
    probes = np.full((P, 4), -1, dtype=np.int32)  # the (up to) four cells where a panel's family can be
    population = np.zeros(P, dtype=np.int64)  # how many panels those cells hold
    rank1 = (cell // n2, _rank(c1 + s1, u1))  # the rank of each panel's own cell and of its neighbour, per axis
    rank2 = (cell % n2, _rank(c2 + s2, u2))
    del cell, c1, s1, c2, s2
    key = np.empty((4, P), dtype=np.int64)
    for k, (d1, d2) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        r1, r2 = rank1[d1], rank2[d2]
        key[k] = np.where((r1 >= 0) & (r2 >= 0), r1 * n2 + r2, -1)  # -1: no such cell (cells are >= 0)
    del rank1, rank2
    found = _rank(key, cells)
    del key
    for k in range(4):
        probes[:, k] = found[k]
        population += np.where(found[k] >= 0, counts[found[k]], 0)
    del found
    # stage 2: families in panel order; a panel alone in its cells is a family of its own
    leader = np.full(P, -1, dtype=np.int64)
    alone = population <= 1
    leader[alone] = np.flatnonzero(alone)
    pending = np.flatnonzero(~alone)
    inv = (X, dist, vol, reach)
    if not pending.size:
        pass
    elif population.max() <= _PAIRWISE_POPULATION:
        _families_by_pairs(leader, pending, probes, order, starts, counts, inv, t, r, mirror, check)
    else:
        _families_one_by_one(leader, pending, probes, order, starts, counts, inv, t, r, mirror, check)
    _, family = np.unique(leader, return_inverse=True)  # leaders are their family's first panel: numbered in order
    return family.astype(np.int64).reshape(P)


#: Below this many panels in a panel's cells, candidate pairs are listed and verified all at once.
_PAIRWISE_POPULATION = 64


def _families_by_pairs(leader, pending, probes, order, starts, counts, inv, t, r, mirror, check) -> None:
    """Families when every cell is small: the candidate pairs verified a chunk of panels at a time (only the
    matching pairs are kept), then resolved in rounds."""
    X, dist, vol, reach = inv
    sdist = _sorted_distances(dist)
    step = max(1, CHUNK_ELEMENTS // 8)
    if len(pending) <= step:  # one chunk: its pairs are all at hand, verify only those that can decide
        if check is not None:
            check()
        lo, hi = _pairs(pending, probes, order, starts, counts, sdist, r)
        _families_lazily(leader, pending, lo, hi, inv, t, r, mirror)
        return
    hits_lo, hits_hi = [], []
    for a in range(0, len(pending), step):
        if check is not None:
            check()
        lo, hi = _pairs(pending[a : a + step], probes, order, starts, counts, sdist, r)
        hit = _matches(X[lo], dist[lo], vol[lo], reach[lo], X[hi], dist[hi], vol[hi], reach[hi], t, r, mirror)
        hits_lo.append(lo[hit])
        hits_hi.append(hi[hit])
    lo, hi = np.concatenate(hits_lo), np.concatenate(hits_hi)
    _resolve(leader, pending, lo, hi)


def _pairs(ks, probes, order, starts, counts, sdist, r) -> tuple[np.ndarray, np.ndarray]:
    """The candidate pairs (lo, hi), lo < hi, of the panels ``ks``: lo in ks, hi in one of its probed cells, their
    distances near."""
    slot_k, slot = np.nonzero(probes[ks] >= 0)
    k_of = ks[slot_k]
    c_of = probes[k_of, slot]
    n_of = counts[c_of]
    # the members of every probed cell, as pairs (lo, hi): a ragged arange over the cells
    lo = np.repeat(k_of, n_of)
    first = np.repeat(starts[c_of] - np.cumsum(n_of) + n_of, n_of)
    hi = order[first + np.arange(len(lo))]
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    keep = _near(sdist[lo], sdist[hi], r)
    return lo[keep], hi[keep]


def _families_lazily(leader, pending, lo, hi, inv, t, r, mirror) -> None:
    """Families from the candidate pairs (lo, hi) of all the ``pending`` panels, verifying as few as the rule needs.

    A pending panel with no earlier candidate leads (nothing earlier can take it), so its pairs are verified
    first; a panel whose earliest matching such leader comes before all its other undecided earlier candidates
    joins it, and its own pairs never matter (members take no one).  The pairs left (both ends undecided) are
    verified at once and resolved as :func:`_resolve` does: two batches of alignments at most, and for a net of
    exact copies the first decides everything.
    """
    X, dist, vol, reach = inv
    none = np.iinfo(np.int64).max
    P = len(leader)
    undecided = np.zeros(P, dtype=bool)
    undecided[pending] = True
    keep = undecided[hi]  # a panel alone in its cells leads already; its pairs do not matter
    lo, hi = lo[keep], hi[keep]
    has_earlier = np.zeros(P, dtype=bool)
    has_earlier[hi] = True
    heads = pending[~has_earlier[pending]]
    leader[heads] = heads
    undecided[heads] = False
    first = ~undecided[lo]
    a, b = lo[first], hi[first]
    hit = _matches(X[a], dist[a], vol[a], reach[a], X[b], dist[b], vol[b], reach[b], t, r, mirror)
    a, b = a[hit], b[hit]
    lead_of = np.full(P, none)
    np.minimum.at(lead_of, b, a)
    lo, hi = lo[~first], hi[~first]
    early = np.full(P, none)
    np.minimum.at(early, hi, lo)  # the earliest undecided candidate of each panel
    todo = pending[undecided[pending]]
    join = todo[lead_of[todo] < early[todo]]
    leader[join] = lead_of[join]
    undecided[join] = False
    todo = todo[undecided[todo]]
    if not todo.size:
        return
    keep = undecided[lo] & undecided[hi]
    lo, hi = lo[keep], hi[keep]
    hit = _matches(X[lo], dist[lo], vol[lo], reach[lo], X[hi], dist[hi], vol[hi], reach[hi], t, r, mirror)
    # the leaders' matches with the panels left, and the matches among those
    led = undecided[b]
    _resolve(leader, todo, np.concatenate([a[led], lo[hit]]), np.concatenate([b[led], hi[hit]]))


def _resolve(leader: np.ndarray, pending: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """The families of the ``pending`` panels from their matching pairs (lo < hi), in rounds, as panel order gives them.

    The rule (that of a pass in panel order): a panel leads a family unless it matches an earlier leader, and
    then joins the earliest one it matches.  Each round, a panel with no undecided earlier match and no leader
    among its matches leads; a panel whose earliest matching leader comes before all its undecided earlier
    matches (which might still lead) joins it; the rest wait.  The first undecided panel is always decided, so
    the rounds end; usually one or two suffice.
    """
    none = np.iinfo(np.int64).max
    P = len(leader)
    undecided = np.zeros(P, dtype=bool)
    undecided[pending] = True
    lead_of = np.full(P, none)  # the earliest leader each panel matches
    led = ~undecided[lo] & (leader[lo] == lo) & undecided[hi]  # pairs with leaders decided before
    np.minimum.at(lead_of, hi[led], lo[led])
    todo = pending

    def blocked():
        both = undecided[lo] & undecided[hi]
        out = np.full(P, none)
        np.minimum.at(out, hi[both], lo[both])  # the earliest undecided panel each panel matches
        return out

    while todo.size:
        heads = todo[(blocked()[todo] == none) & (lead_of[todo] == none)]
        leader[heads] = heads
        undecided[heads] = False
        led = ~undecided[lo] & (leader[lo] == lo) & undecided[hi]
        np.minimum.at(lead_of, hi[led], lo[led])
        early = blocked()
        join = todo[undecided[todo] & (lead_of[todo] < early[todo])]
        leader[join] = lead_of[join]
        undecided[join] = False
        todo = todo[undecided[todo]]
        keep = undecided[hi] & undecided[lo]  # the leaders' pairs are in lead_of; members' pairs no longer matter
        lo, hi = lo[keep], hi[keep]


def _families_one_by_one(leader, pending, probes, order, starts, counts, inv, t, r, mirror, check) -> None:
    """Families when some cells are crowded: one leader at a time takes its matches (no pair list)."""
    X, dist, vol, reach = inv
    sdist = _sorted_distances(dist)
    done = leader >= 0
    live: dict[int, np.ndarray] = {}  # the undecided members of large cells, shrunk as they are decided
    step = max(1, CHUNK_ELEMENTS // 8)
    for n, k in enumerate(pending.tolist()):
        if done[k]:
            continue
        if check is not None and n % 1024 == 0:
            check()
        leader[k] = k
        done[k] = True
        parts = []
        for c in probes[k].tolist():
            if c < 0:
                continue
            members = live.get(c)
            if members is None:
                members = order[starts[c] : starts[c] + counts[c]]
            members = members[~done[members]]
            if counts[c] > _PAIRWISE_POPULATION:
                live[c] = members
            parts.append(members)
        cand = np.concatenate(parts)
        cand = cand[_near(sdist[cand], sdist[k : k + 1], r)]
        a0 = X[k : k + 1]
        for a in range(0, len(cand), step):
            sub = cand[a : a + step]
            m = len(sub)
            sub = sub[_matches(np.broadcast_to(a0, (m, 4, 3)), np.broadcast_to(dist[k], (m, 6)),
                               np.broadcast_to(vol[k], (m,)), np.broadcast_to(reach[k], (m,)),
                               X[sub], dist[sub], vol[sub], reach[sub], t, r, mirror)]
            leader[sub] = k
            done[sub] = True


def _matches(A, dA, vA, lA, B, dB, vB, lB, t: float, r: float, mirror: bool) -> np.ndarray:
    """Whether each panel B[n] matches A[n] within t (centred corners, distances, volumes and reaches of both)."""
    n = len(B)
    # (n, 8): the relabellings whose six distances (and, without mirror, signed volume) agree
    mismatch = np.abs(dB[:, _DIST_PERM] - dA[:, None, :]).max(axis=2)
    agree = mismatch <= r
    beta = volume_bound(t, np.maximum(lA, lB) + 2.0 * t)
    if mirror:
        agree &= (np.abs(np.abs(vB) - np.abs(vA)) <= beta)[:, None]
    else:
        agree &= np.abs(vB[:, None] * _PARITY - vA[:, None]) <= beta[:, None]
    ok = np.zeros(n, dtype=bool)
    # first the relabelling whose distances agree best (the one that matches, nearly always), then the other
    # agreeing ones of the pairs it did not match: the same answer as trying them all, with a fraction of the SVDs
    # (a near-symmetric panel has up to eight agreeing relabellings)
    rows = np.flatnonzero(agree.any(axis=1))
    if not rows.size:
        return ok
    best = np.where(agree[rows], mismatch[rows], np.inf).argmin(axis=1)
    hit = _deviation(A, B, rows, best, mirror) <= t
    ok[rows[hit]] = True
    agree[rows, best] = False
    agree[ok] = False
    rows, perms = np.nonzero(agree)
    if rows.size:
        hit = _deviation(A, B, rows, perms, mirror) <= t
        ok[rows[hit]] = True
    return ok


def _deviation(A, B, rows: np.ndarray, perms: np.ndarray, mirror: bool) -> np.ndarray:
    """:func:`_kabsch_deviation` of A[rows] and B[rows] relabelled by ``perms``."""
    return _kabsch_deviation(A[rows], B[rows[:, None], RELABELLINGS[perms]], mirror=mirror)
