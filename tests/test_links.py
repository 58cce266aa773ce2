"""Communication links, eq. (11): A'(k) = A o 1[d_ij(k) <= R_c], hysteresis and dwell."""

from __future__ import annotations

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


def test_memoryless_fast_path_equals_general_rule():
    # h = 0, dwell 0 takes a shortcut; the general update with a tiny hysteresis and the
    # definition A' = A o 1[d <= R_c] must agree with it step after step.
    from reformation.core.links import arc_lengths, init_links, update_links

    rng = np.random.default_rng(3)
    arcs = np.array([[0, 1], [1, 0], [2, 1], [3, 2], [0, 3]])
    p = rng.normal(size=(4, 4, 2)) * 2
    st = init_links(p, arcs, comm_range=2.5)
    for _ in range(30):
        p = p + rng.normal(size=p.shape) * 0.4
        st = update_links(st, p, arcs, comm_range=2.5)
        np.testing.assert_array_equal(st.up, arc_lengths(p, arcs) <= 2.5)
