"""Communication links, eq. (11): A'(k) = A o 1[d_ij(k) <= R_c], hysteresis and dwell."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reformation.core.formation import arcs_from_adjacency
from reformation.core.links import (
    arc_lengths, dense_adjacency, init_links, link_pairs, update_links,
)

RC = 3.0

# Hand example, 3 agents at (0, 0), (2, 0), (2, 3.5): d_01 = 2, d_12 = 3.5, d_02 = sqrt(4 + 12.25) = 4.03.
# A: a_01 = a_10 = 1 (bidirectional 0-1), a_21 = 1 (1 sends to 2), a_02 = 1 (2 sends to 0).
A3 = np.array([[0, 1, 1], [1, 0, 0], [0, 1, 0]])
ARCS3 = arcs_from_adjacency(A3)                      # (0,1), (0,2), (1,0), (2,1)
POS3 = np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 3.5]]])


def test_memoryless_rule_hand_example():
    # Only the arcs of the 0-1 link (d = 2 <= 3) survive: A' = [[0,1,0],[1,0,0],[0,0,0]].
    st0 = init_links(POS3, ARCS3, comm_range=RC)
    np.testing.assert_array_equal(arc_lengths(POS3, ARCS3), [[2.0, np.hypot(2.0, 3.5), 2.0, 3.5]])
    expected = np.array([[[0, 1, 0], [1, 0, 0], [0, 0, 0]]])
    np.testing.assert_array_equal(dense_adjacency(st0.up, ARCS3, 3), expected)
    np.testing.assert_array_equal(dense_adjacency(update_links(st0, POS3, ARCS3, comm_range=RC).up, ARCS3, 3),
                                  expected)
    # Agent 2 moves to (2, 2.5): d_12 = 2.5, d_02 = sqrt(4 + 6.25) = 3.2 -> arc 1 -> 2 restored,
    # arc 2 -> 0 still down. The pair (2, 1) not in A (a_12 = 0) never appears.
    moved = np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.5]]])
    up = update_links(st0, moved, ARCS3, comm_range=RC).up
    np.testing.assert_array_equal(dense_adjacency(up, ARCS3, 3), [[[0, 1, 0], [1, 0, 0], [0, 1, 0]]])


@pytest.mark.parametrize(("d", "up"), [(3.0, True), (3.0 + 2.0**-40, False), (0.0, True)])
def test_range_boundary_inclusive(d, up):
    pos = np.array([[[0.0, 0.0], [d, 0.0]]])
    arcs = np.array([[0, 1]], dtype=np.intp)
    assert bool(init_links(pos, arcs, comm_range=RC).up[0, 0]) is up


def _pair(d):
    return np.array([[[0.0, 0.0], [d, 0.0]]])


ARC = np.array([[1, 0]], dtype=np.intp)


def _walk(distances, *, hysteresis=0.0, dwell_steps=0, start=2.0):
    s = init_links(_pair(start), ARC, comm_range=RC)
    out = []
    for d in distances:
        s = update_links(s, _pair(d), ARC, comm_range=RC, hysteresis=hysteresis, dwell_steps=dwell_steps)
        out.append(bool(s.up[0, 0]))
    return out


def test_memoryless_restores_as_soon_as_back_in_range():
    assert _walk([3.5, 2.9, 3.1, 3.0]) == [False, True, False, True]


def test_hysteresis():
    # h = 0.5: break above R_c = 3, restore only at d <= R_c - h = 2.5.
    # 2.9: up stays up (between 2.5 and 3); 3.5: down; 2.75 = R_c - h/2: stays down;
    # 2.5 = R_c - h: restored; 2.9: stays up; 3.01: down.
    assert _walk([2.9, 3.5, 2.75, 2.5, 2.9, 3.01], hysteresis=0.5) == [True, False, False, True, True, False]


def test_dwell_steps():
    # dwell_steps = 2: a down link must meet the restore condition on 2 consecutive steps and is
    # restored on the next one (the 3rd); an out-of-range step resets the count.
    # 3.5 down | 2.0 (1) | 2.0 (2) | 3.2 reset | 2.0 (1) | 2.0 (2) | 2.0 (3: up) | 2.0 up
    got = _walk([3.5, 2.0, 2.0, 3.2, 2.0, 2.0, 2.0, 2.0], dwell_steps=2)
    assert got == [False, False, False, False, False, False, True, True]


def test_dwell_zero_is_memoryless():
    assert _walk([3.5, 2.0], dwell_steps=0) == [False, True]


def test_hysteresis_and_dwell_together():
    # h = 0.5, dwell 1: 2.75 is not restorable (> 2.5) and does not count; 2.5 counts 1; 2.4 counts 2 -> up.
    assert _walk([3.5, 2.75, 2.5, 2.4], hysteresis=0.5, dwell_steps=1) == [False, False, False, True]


def test_link_pairs():
    # arcs (0,1), (0,2), (1,0), (2,1): links {0,1} (two arcs), {0,2}, {1,2}.
    pairs, arc_link = link_pairs(ARCS3)
    np.testing.assert_array_equal(pairs, [[0, 1], [0, 2], [1, 2]])
    np.testing.assert_array_equal(arc_link, [0, 1, 0, 2])


def test_link_pairs_no_arcs():
    pairs, arc_link = link_pairs(np.zeros((0, 2), dtype=np.intp))
    assert pairs.shape == (0, 2) and arc_link.shape == (0,)


def test_dense_adjacency_batched():
    up = np.array([[True, False, True, True], [False, False, False, True]])
    dense = dense_adjacency(up, ARCS3, 3)
    assert dense.shape == (2, 3, 3)
    np.testing.assert_array_equal(dense[0], [[0, 1, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(dense[1], [[0, 0, 0], [0, 0, 0], [0, 1, 0]])


@st.composite
def graphs_and_walks(draw):
    n = draw(st.integers(2, 6))
    mask = draw(hnp.arrays(bool, (n, n)))
    np.fill_diagonal(mask, False)
    b = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    h = draw(st.sampled_from([0.0, 0.3]))
    dwell = draw(st.integers(0, 3))
    return mask.astype(np.int8), b, seed, h, dwell


@settings(max_examples=60)
@given(graphs_and_walks())
def test_links_never_outside_A(args):
    # Random positions, random binary A without self loops, 40 steps of random motion:
    # A'(k) <= A elementwise at every step; with h = 0 and dwell 0, A'(k) = A o 1[d <= R_c].
    A, b, seed, h, dwell = args
    n = A.shape[0]
    rng = np.random.default_rng(seed)
    arcs = arcs_from_adjacency(A)
    pos = rng.uniform(-4, 4, (b, n, 2))
    s = init_links(pos, arcs, comm_range=RC)
    for _ in range(40):
        pos = pos + rng.normal(0, 0.5, pos.shape)
        s = update_links(s, pos, arcs, comm_range=RC, hysteresis=h, dwell_steps=dwell)
        dense = dense_adjacency(s.up, arcs, n)
        assert np.all(dense <= A[None])
        assert np.all(np.diagonal(dense, axis1=1, axis2=2) == 0)
        if h == 0.0 and dwell == 0:
            d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
            np.testing.assert_array_equal(dense, A[None] * (d <= RC))


def test_links_down_matches_slow_reference():
    # Fast kernel (bincount) against a per-link loop: a link is down while any arc is.
    from reformation.core.links import link_pairs, links_down

    rng = np.random.default_rng(7)
    arcs = np.array([[0, 1], [1, 0], [2, 0], [1, 2], [2, 1], [3, 2]])
    pairs, link_of_arc = link_pairs(arcs)
    up = rng.random((6, 4, len(arcs))) < 0.6
    slow = np.stack([~up[..., link_of_arc == k].all(axis=-1) for k in range(len(pairs))], axis=-1)
    np.testing.assert_array_equal(links_down(up, link_of_arc, len(pairs)), slow)
    assert links_down(np.zeros((3, 0), bool), np.zeros(0, int), 0).shape == (3, 0)


def _rule_by_hand(up, streak, d, rc, h, dwell):
    """Eq. (11) with hysteresis and dwell, one arc at a time in plain Python (the reference of
    the tests below; it shares nothing with reformation.core.links but the definitions)."""
    new_up, new_streak = [], []
    for was_up, count, dist in zip(up, streak, d):
        if was_up:
            new_up.append(dist <= rc)                   # an up link stays up while d <= R_c
            new_streak.append(0)
            continue
        count = count + 1 if dist <= rc - h else 0      # consecutive restorable steps
        restored = count > dwell
        new_up.append(restored)
        new_streak.append(0 if restored else count)
    return new_up, new_streak


def _distances_by_hand(p, arcs):
    return [[math.sqrt((p[b, i, 0] - p[b, j, 0]) ** 2 + (p[b, i, 1] - p[b, j, 1]) ** 2) for i, j in arcs]
            for b in range(p.shape[0])]


def test_memoryless_fast_path_equals_general_rule():
    # h = 0, dwell 0 takes a shortcut (d <= R_c alone). Two references, step after step:
    # * the general update (the hysteresis/dwell branch), reached with the smallest positive
    #   hysteresis, 5e-324: R_c - 5e-324 == R_c in floating point, so its restore condition is
    #   exactly d <= R_c and, with dwell 0, a down link in range is restored at once;
    # * the rule written out per arc in plain Python (_rule_by_hand) on distances computed
    #   per arc in plain Python.
    rng = np.random.default_rng(3)
    rc, tiny = 2.5, 5e-324
    assert tiny > 0 and rc - tiny == rc
    arcs = np.array([[0, 1], [1, 0], [2, 1], [3, 2], [0, 3]])
    p = rng.normal(size=(4, 4, 2)) * 2
    fast = general = init_links(p, arcs, comm_range=rc)
    hand_up = [[d <= rc for d in row] for row in _distances_by_hand(p, arcs)]
    hand_streak = [[0] * len(arcs) for _ in range(p.shape[0])]
    changes = 0
    for _ in range(30):
        p = p + rng.normal(size=p.shape) * 0.4
        before = fast.up.copy()
        fast = update_links(fast, p, arcs, comm_range=rc)
        general = update_links(general, p, arcs, comm_range=rc, hysteresis=tiny)
        for b, row in enumerate(_distances_by_hand(p, arcs)):
            hand_up[b], hand_streak[b] = _rule_by_hand(hand_up[b], hand_streak[b], row, rc, 0.0, 0)
        np.testing.assert_array_equal(fast.up, general.up)
        np.testing.assert_array_equal(fast.up, np.array(hand_up))
        np.testing.assert_array_equal(general.streak, np.array(hand_streak))
        changes += int((fast.up != before).sum())
    assert changes > 10                                  # the walk really breaks and restores links


@settings(max_examples=60)
@given(graphs_and_walks())
def test_general_update_equals_the_rule_by_hand(args):
    # The hysteresis/dwell update against _rule_by_hand, arc by arc, on random walks (h, dwell
    # drawn; h = 0 with dwell = 0 is the fast path, compared all the same).
    A, b, seed, h, dwell = args
    rng = np.random.default_rng(seed)
    arcs = arcs_from_adjacency(A)
    pos = rng.uniform(-4, 4, (b, A.shape[0], 2))
    s = init_links(pos, arcs, comm_range=RC)
    up = [[d <= RC for d in row] for row in _distances_by_hand(pos, arcs)]
    streak = [[0] * len(arcs) for _ in range(b)]
    for _ in range(25):
        pos = pos + rng.normal(0, 0.5, pos.shape)
        s = update_links(s, pos, arcs, comm_range=RC, hysteresis=h, dwell_steps=dwell)
        for e, row in enumerate(_distances_by_hand(pos, arcs)):
            up[e], streak[e] = _rule_by_hand(up[e], streak[e], row, RC, h, dwell)
        np.testing.assert_array_equal(s.up, np.array(up, bool).reshape(s.up.shape))
        if h or dwell:
            np.testing.assert_array_equal(s.streak, np.array(streak, int).reshape(s.streak.shape))


@pytest.mark.parametrize(("hysteresis", "dwell"), [(0.5, 0), (0.0, 2), (0.5, 2)])
def test_an_up_link_stays_up_at_exactly_the_range(hysteresis, dwell):
    # The keep-up condition of the hysteresis/dwell branch is d <= R_c, inclusive like eq. (11):
    # at d = R_c exactly an up link stays up; one ulp beyond, it breaks.
    assert _walk([3.0, 3.0], hysteresis=hysteresis, dwell_steps=dwell) == [True, True]
    assert _walk([3.0, np.nextafter(3.0, 4.0)], hysteresis=hysteresis, dwell_steps=dwell) == [True, False]


def test_arc_lengths_through_the_pairs_equal_the_direct_ones():
    # arc_lengths with pairs/link_of_arc measures each unordered pair once and copies it to its
    # arcs: the same numbers as measuring every arc, and both equal the plain-Python distances.
    rng = np.random.default_rng(11)
    arcs = np.array([[0, 1], [1, 0], [2, 0], [1, 2], [2, 1], [3, 2]])
    pairs, link_of_arc = link_pairs(arcs)
    p = rng.normal(size=(3, 4, 2))
    direct = arc_lengths(p, arcs)
    np.testing.assert_array_equal(arc_lengths(p, arcs, pairs=pairs, link_of_arc=link_of_arc), direct)
    np.testing.assert_allclose(direct, _distances_by_hand(p, arcs), rtol=1e-15, atol=0)


def test_link_pairs_wide_indices_take_the_general_path():
    # Agent numbers past 2**31 do not fit the one-key sort (lo * m + hi); the np.unique(axis=0)
    # path must give the same pairs and arc map.
    big = 2**31 + 5
    arcs = np.array([[big, 3], [3, big], [7, 3]], dtype=np.int64)
    pairs, arc_link = link_pairs(arcs)
    np.testing.assert_array_equal(pairs, [[3, 7], [3, big]])
    np.testing.assert_array_equal(arc_link, [1, 1, 0])


@pytest.mark.parametrize(("hysteresis", "dwell", "expected"), [
    # h = 1: restore only at d <= R_c - 1 = 2; 2.5 stays down, 2.0 restores
    (1.0, 0, [False, False, True]),
    # dwell 1, no hysteresis: the first step back in range counts 1, the second restores
    (0.0, 1, [False, False, True]),
])
def test_unit_hysteresis_and_unit_dwell_are_not_the_memoryless_rule(hysteresis, dwell, expected):
    # h = 1 and dwell = 1 (not only 0.5 and 2): the memoryless shortcut is for h = 0 with dwell 0 only.
    d = [3.5, 2.5, 2.0] if hysteresis else [3.5, 2.5, 2.5]
    assert _walk(d, hysteresis=hysteresis, dwell_steps=dwell) == expected
