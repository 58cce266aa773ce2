"""Eq. (2), the formation law over the real-time adjacency, and the formation error."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from degenerate import ARC_CASES
from reformation.core.formation import arcs_from_adjacency, formation_error, formation_velocity, scatter_add

# --- a 3-agent hand example -------------------------------------------------------------
# Offsets Delta_0 = (0, 0), Delta_1 = (1, 0), Delta_2 = (0, 1); positions p_0 = (0, 0),
# p_1 = (2, 0), p_2 = (0, 3); so p_i - Delta_i = s_0 = (0, 0), s_1 = (1, 0), s_2 = (0, 2).
# Arcs (receiver i, sender j): 1 -> 0, 2 -> 0, 0 -> 1, 1 -> 2.  eps = 0.5.
OFFSETS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
POS = np.array([[[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]])
ARCS = np.array([[0, 1], [0, 2], [1, 0], [2, 1]], dtype=np.intp)


def test_formation_velocity_hand_example():
    # u_0 = 0.5 ((s_1 - s_0) + (s_2 - s_0)) = 0.5 ((1, 0) + (0, 2)) = (0.5, 1.0)
    # u_1 = 0.5 (s_0 - s_1) = 0.5 (-1, 0)                            = (-0.5, 0.0)
    # u_2 = 0.5 (s_1 - s_2) = 0.5 (1, -2)                            = (0.5, -1.0)
    u = formation_velocity(POS, OFFSETS, ARCS, np.ones((1, 4), bool), gain=0.5)
    np.testing.assert_allclose(u, [[[0.5, 1.0], [-0.5, 0.0], [0.5, -1.0]]], rtol=0, atol=1e-15)


def test_inactive_arc_contributes_nothing():
    # Arc 2 -> 0 down: u_0 = 0.5 (s_1 - s_0) = (0.5, 0.0); the other agents as before.
    active = np.array([[True, False, True, True]])
    u = formation_velocity(POS, OFFSETS, ARCS, active, gain=0.5)
    np.testing.assert_allclose(u, [[[0.5, 0.0], [-0.5, 0.0], [0.5, -1.0]]], rtol=0, atol=1e-15)


def test_all_arcs_inactive_gives_zero():
    u = formation_velocity(POS, OFFSETS, ARCS, np.zeros((1, 4), bool), gain=0.5)
    np.testing.assert_array_equal(u, np.zeros((1, 3, 2)))


def test_arcs_from_adjacency_receiver_sender_row_major():
    # a_ij = 1: j sends to i. Rows 0: a_01, a_02; row 1: a_10; row 2: a_21 -> the ARCS above.
    A = np.array([[0, 1, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(arcs_from_adjacency(A), ARCS)


@pytest.mark.parametrize(("leader", "expected"), [
    # leader 0: agent 1: (2,0) - (0,0) - (1,0) = (1, 0) -> 1; agent 2: (0,3) - (0,1) = (0, 2) -> 2
    (0, [0.0, 1.0, 2.0]),
    # leader 1: agent 0: (0,0) - (2,0) - ((0,0) - (1,0)) = (-1, 0) -> 1;
    #           agent 2: (0,3) - (2,0) - ((0,1) - (1,0)) = (-2,3) - (-1,1) = (-1, 2) -> sqrt(5)
    (1, [1.0, 0.0, np.sqrt(5.0)]),
])
def test_formation_error_hand_example(leader, expected):
    np.testing.assert_allclose(formation_error(POS, OFFSETS, leader), [expected], rtol=1e-15, atol=0)


# --- scatter_add: fast kernel against the slow references -------------------------------


def _scatter_loop(values, index, n):
    """Slow reference: explicit Python loops."""
    b, e, d = values.shape
    out = np.zeros((b, n, d))
    for bb in range(b):
        for ee in range(e):
            for dd in range(d):
                out[bb, index[ee], dd] += values[bb, ee, dd]
    return out


def _scatter_add_at(values, index, n):
    """Slow reference: np.add.at (unbuffered)."""
    out = np.zeros((values.shape[0], n, values.shape[2]))
    np.add.at(out, (slice(None), index), values)
    return out


@pytest.mark.parametrize("reference", [_scatter_loop, _scatter_add_at], ids=["loops", "add.at"])
@pytest.mark.parametrize(("b", "e", "n", "d"), [
    (1, 0, 3, 2),     # E = 0
    (2, 0, 1, 2),     # E = 0, one target
    (1, 1, 1, 1),
    (3, 7, 4, 2),
    (2, 50, 3, 2),    # many repeated indices (50 arcs into 3 targets)
    (4, 9, 9, 3),
])
def test_scatter_add_matches_slow_reference(reference, b, e, n, d):
    rng = np.random.default_rng(1000 * b + 100 * e + 10 * n + d)
    values = rng.normal(size=(b, e, d))
    index = rng.integers(0, n, size=e).astype(np.intp)
    got = scatter_add(values, index, n)
    assert got.shape == (b, n, d)
    # Same additions, possibly in another order: agree to a few ulp of the largest partial sum.
    np.testing.assert_allclose(got, reference(values, index, n), rtol=1e-12, atol=1e-12)


def test_scatter_add_all_into_one_target():
    # 1 + 2 + 3 = 6 into target 1; targets 0 and 2 get nothing.
    values = np.array([[[1.0], [2.0], [3.0]]])
    np.testing.assert_array_equal(scatter_add(values, np.array([1, 1, 1]), 3), [[[0.0], [6.0], [0.0]]])


@pytest.mark.parametrize(("name", "n", "arcs"), ARC_CASES, ids=[c[0] for c in ARC_CASES])
def test_formation_velocity_degenerate_arcs_match_reference(name, n, arcs):
    rng = np.random.default_rng(7)
    pos = rng.normal(size=(2, n, 2))
    off = rng.normal(size=(n, 2))
    active = np.ones((2, arcs.shape[0]), bool)
    u = formation_velocity(pos, off, arcs, active, gain=1.5)
    ref = np.zeros((2, n, 2))
    for i, j in arcs:
        ref[:, i] += 1.5 * ((pos[:, j] - off[j]) - (pos[:, i] - off[i]))
    assert u.shape == (2, n, 2)
    np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12)


# --- properties ---------------------------------------------------------------------------

coord = st.floats(-100, 100, allow_nan=False, allow_infinity=False)


@st.composite
def formations(draw, max_n=6, max_b=3):
    n = draw(st.integers(1, max_n))
    b = draw(st.integers(1, max_b))
    mask = draw(hnp.arrays(bool, (n, n)))
    np.fill_diagonal(mask, False)
    arcs = arcs_from_adjacency(mask.astype(int))
    pos = draw(hnp.arrays(float, (b, n, 2), elements=coord))
    off = draw(hnp.arrays(float, (n, 2), elements=coord))
    active = draw(hnp.arrays(bool, (b, arcs.shape[0])))
    gain = draw(st.floats(0.01, 10))
    return pos, off, arcs, active, gain


@settings(max_examples=60)
@given(formations(), hnp.arrays(float, (2,), elements=coord))
def test_translation_invariance(f, shift):
    # u depends on differences only: adding c to every p_i leaves u unchanged. Float: each
    # difference carries an error <= 2 ulp(300) ~ 1e-13; summed over <= 5 arcs, times gain
    # <= 10: below 1e-10.
    pos, off, arcs, active, gain = f
    u = formation_velocity(pos, off, arcs, active, gain=gain)
    v = formation_velocity(pos + shift, off, arcs, active, gain=gain)
    np.testing.assert_allclose(v, u, rtol=0, atol=1e-10)


@settings(max_examples=60)
@given(formations())
def test_laplacian_rows_sum_to_zero_and_match_arcs(f):
    # Eq. (2) is u = -eps L (p - Delta) per coordinate, L = D - A' over the active arcs.
    # Recover L column by column from the kernel (p - Delta = e_k on x) and compare it with
    # L built from the arc list; its rows must sum to zero (consensus p - Delta = c is a fixed point).
    pos, off, arcs, active, gain = f
    b, n, _ = pos.shape
    zero_off = np.zeros((n, 2))
    L_kernel = np.zeros((b, n, n))
    for k in range(n):
        basis = np.zeros((b, n, 2))
        basis[:, k, 0] = 1.0
        L_kernel[:, :, k] = -formation_velocity(basis, zero_off, arcs, active, gain=1.0)[..., 0]
    L_arcs = np.zeros((b, n, n))
    for bb in range(b):
        for e, (i, j) in enumerate(arcs):
            if active[bb, e]:
                L_arcs[bb, i, i] += 1
                L_arcs[bb, i, j] -= 1
    np.testing.assert_array_equal(L_kernel, L_arcs)
    np.testing.assert_array_equal(L_kernel.sum(axis=2), 0.0)


@settings(max_examples=60)
@given(formations())
def test_batch_consistency(f):
    # Episode b alone gives exactly the rows it gives inside the batch.
    pos, off, arcs, active, gain = f
    u = formation_velocity(pos, off, arcs, active, gain=gain)
    for b in range(pos.shape[0]):
        ub = formation_velocity(pos[b : b + 1], off, arcs, active[b : b + 1], gain=gain)
        np.testing.assert_array_equal(ub, u[b : b + 1])


@settings(max_examples=40)
@given(formations())
def test_formation_error_zero_in_formation(f):
    # p_i = p_leader + Delta_i - Delta_leader for all i -> error 0 up to rounding of |p| <= 300.
    pos, off, _, _, _ = f
    leader = 0
    placed = pos[:, leader : leader + 1] + (off - off[leader])[None]
    np.testing.assert_allclose(formation_error(placed, off, leader), 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("e, n", [(1, 1), (7, 5), (40, 9), (300, 12)])
def test_scatter_add_sorted_fast_path_matches_bincount_path(e, n):
    # The segment-sum path (sorted targets, with gaps) against the bincount path (same
    # values, shuffled order) and a per-arc loop.
    rng = np.random.default_rng(e * n)
    index = np.sort(rng.integers(0, n, size=e)).astype(np.intp)
    values = rng.normal(size=(3, e, 2))
    perm = rng.permutation(e)
    fast = scatter_add(values, index, n)
    shuffled = scatter_add(values[:, perm], index[perm], n)
    slow = np.zeros((3, n, 2))
    for k in range(e):
        slow[:, index[k]] += values[:, k]
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(shuffled, slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [3, 8, 32])
def test_dense_small_formation_path_matches_arc_path(n):
    # n <= DENSE_MAX_AGENTS takes the dense (B, N, N) matmul; passing the senders' values
    # explicitly (received=) forces the per-arc path. Same numbers up to rounding.
    rng = np.random.default_rng(n)
    A = (rng.random((n, n)) < 0.4).astype(int)
    np.fill_diagonal(A, 0)
    arcs = arcs_from_adjacency(A)
    pos = rng.normal(size=(4, n, 2))
    off = rng.normal(size=(n, 2))
    active = rng.random((4, len(arcs))) < 0.7
    dense = formation_velocity(pos, off, arcs, active, gain=0.7)
    xi = pos - off[None]
    per_arc = formation_velocity(pos, off, arcs, active, gain=0.7, received=xi[:, arcs[:, 1]])
    np.testing.assert_allclose(dense, per_arc, rtol=1e-12, atol=1e-12)


# --- the operator path (large swarms) and the trust-policy extra terms ------------------


def _eq2_by_hand(xi, arcs, active, gain):
    """eq. (2) in plain Python floats: u_i = eps sum_j a'_ij (xi_j - xi_i), each receiver's terms
    (0 for an arc down) added in the order np.add.reduceat adds a segment, which is also the
    compiled engine's: the first term plus the sum of the others, left to right (fewer than 8)."""
    B, n, _ = xi.shape
    out = np.zeros((B, n, 2))
    for b in range(B):
        for i in range(n):
            for c in range(2):
                terms = [(float(xi[b, j, c]) - float(xi[b, i, c])) * (1.0 if active[b, e] else 0.0)
                         for e, (r, j) in enumerate(arcs) if r == i]
                if terms:
                    assert len(terms) < 9
                    rest = 0.0
                    for k, x in enumerate(terms[1:]):
                        rest = x if k == 0 else rest + x
                    out[b, i, c] = terms[0] + rest if len(terms) > 1 else terms[0]
    return gain * out


def _ring(n):
    """A ring with chords to every other agent: in-degrees 2 to 4, not equal to the out-degrees."""
    A = np.zeros((n, n), int)
    for a in range(n):
        A[a, (a + 1) % n] = A[a, (a - 1) % n] = 1
        if a % 2 == 0:
            A[a, (a + 5) % n] = A[a, (a + 8) % n] = 1
    np.fill_diagonal(A, 0)
    return A


@pytest.mark.parametrize("n", [5, 32, 33, 40])
def test_operator_path_equals_eq2_by_hand(n, rng):
    # consensus_operator is the large-swarm path (a sparse product, the receivers with a down arc
    # summed again) above CONSENSUS_DENSE_MAX_AGENTS agents, and the arc sums in arc order below
    # it: both against the hand loop, with some arcs down and one receiver with all its arcs down.
    from reformation.core import sizes
    from reformation.core.formation import consensus_operator

    arcs = arcs_from_adjacency(_ring(n))
    op = consensus_operator(arcs, n)
    assert (op.dense is None) == (n > sizes.CONSENSUS_DENSE_MAX_AGENTS)
    pos, off = rng.normal(size=(3, n, 2)), rng.normal(size=(n, 2))
    active = rng.random((3, len(arcs))) < 0.8
    active[0, [0, len(arcs) - 1]] = False                   # an arc of the first and of the last receiver down
    active[1, arcs[:, 0] == 2] = False                      # receiver 2 of episode 1: every arc down
    active[2] = True                                        # episode 2: every arc up
    got = formation_velocity(pos, off, arcs, active, gain=0.3, operator=op)
    want = _eq2_by_hand(pos - off[None], arcs, active, 0.3)
    if op.dense is not None:
        np.testing.assert_array_equal(got, want)            # the arc sums, in the order written above
    else:
        # to rounding: a sparse product's order is not the hand loop's; the values are O(1), so
        # 1e-13 is a few hundred ulps of the largest term
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(got[1, 2], [0.0, 0.0])
    all_up = formation_velocity(pos[2:], off, arcs, np.ones((1, len(arcs)), bool), gain=0.3, operator=op)
    np.testing.assert_allclose(all_up[0], want[2], rtol=0, atol=1e-13)
    # with delivered messages (delay, hold) the operator is not used: the received xi_j enter
    received = rng.normal(size=(3, len(arcs), 2))
    got = formation_velocity(pos, off, arcs, active, gain=0.3, received=received, operator=op)
    xi = pos - off[None]
    by_hand = np.zeros((3, n, 2))
    for b in range(3):
        for e, (i, j) in enumerate(arcs):
            if active[b, e]:
                by_hand[b, i] += received[b, e] - xi[b, i]
    np.testing.assert_allclose(got, 0.3 * by_hand, rtol=0, atol=1e-13)


def test_dense_and_admitted_consensus_terms_by_hand(rng):
    # The extra terms of an open trust policy: eps sum_k admitted_ik (xi_k - xi_i), on a dense
    # mask and on the same pairs as arrays, against the sum written out.
    from types import SimpleNamespace

    from reformation.core.formation import admitted_consensus_velocity, dense_consensus_velocity

    B, N, K = 2, 3, 4
    xi_self, xi_others = rng.normal(size=(B, N, 2)), rng.normal(size=(B, K, 2))
    mask = rng.random((B, N, K)) < 0.5
    mask[0, 0] = [True, True, False, True]
    want = np.zeros((B, N, 2))
    for b in range(B):
        for i in range(N):
            for k in range(K):
                if mask[b, i, k]:
                    want[b, i] += xi_others[b, k] - xi_self[b, i]
    want *= 0.7
    np.testing.assert_allclose(dense_consensus_velocity(xi_self, xi_others, mask, gain=0.7), want, rtol=0, atol=1e-14)
    e, i, k = np.nonzero(mask)
    pairs = SimpleNamespace(episode=e, i=i, j=k)
    np.testing.assert_allclose(admitted_consensus_velocity(xi_self, xi_others, pairs, gain=0.7), want, rtol=0,
                               atol=1e-14)


def test_consensus_operator_needs_sorted_arcs_each_once():
    from reformation.core.formation import consensus_operator

    consensus_operator(np.array([[0, 1], [1, 0]]), 2)                   # row-major: fine
    consensus_operator(np.array([[1, 0]]), 2)                           # one arc: sorted
    for bad in ([[1, 0], [0, 1]], [[0, 1], [0, 1]]):                     # two unsorted; one arc twice
        with pytest.raises(ValueError, match="sorted row-major, each once"):
            consensus_operator(np.array(bad), 2)


def test_one_arc_and_the_received_messages_enter_eq2():
    # A single arc (agent 0 hears agent 1), and the received (delayed/held) xi_j in place of the
    # sender's current one: u_0 = eps (xi_received - xi_0), u_1 = 0.
    pos = np.array([[[0.0, 0.0], [2.0, 1.0]]])
    off = np.array([[0.0, 0.0], [1.0, 0.0]])
    arcs = np.array([[0, 1]])
    up = np.array([[True]])
    np.testing.assert_array_equal(formation_velocity(pos, off, arcs, up, gain=0.5), [[[0.5, 0.5], [0.0, 0.0]]])
    received = np.array([[[3.0, -1.0]]])                               # xi_1 as it arrived, (B, E, 2)
    np.testing.assert_array_equal(formation_velocity(pos, off, arcs, up, gain=0.5, received=received),
                                  [[[1.5, -0.5], [0.0, 0.0]]])
