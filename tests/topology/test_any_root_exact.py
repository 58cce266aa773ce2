"""The exact any-root search (every root in turn) against the dense pair-flow reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reformation.topology.flows import SparseDigraph, any_root_exact, any_root_value, rooted_connectivity
from reformation.topology.report import sparse_report
from reformation.topology.resilience import any_root_resilience


def digraph(A) -> SparseDigraph:
    A = np.asarray(A)
    i, j = np.nonzero(A)                       # a_ij = 1: agent j sends to agent i, the arc j -> i
    return SparseDigraph.from_arcs(len(A), j, i)


# Agent 1 sends to agent 2 only; agents 2, 3, 4 send to each other and to agent 1. In-degrees
# 3, 3, 2, 2; root 1 has k = 1 (one arc out), so the root's bound 2 k = 2 cannot decide. By hand:
# X = {3}, Y = {4} cost d_in 2 + 2 = 4; no pair costs less (a set without agent 1 has d_in >= 2:
# agents 2-4 are a complete digraph and agent 1 adds in-arcs; X = {2, 3, 4} costs 1 but then Y
# must be {1}, d_in 3). So c = 4, any-root resilience 3, against fixed-root resilience 0.
A_HAND = [[0, 1, 1, 1],
          [1, 0, 1, 1],
          [0, 1, 0, 1],
          [0, 1, 1, 0]]


def test_a_root_whose_bound_does_not_decide():
    g = digraph(A_HAND)
    k = rooted_connectivity(g, 0).k
    assert k == 1
    assert any_root_value(g, 0, k) is None                     # c = 4 > 2 k: the root alone does not decide
    assert any_root_exact(g, 0) == (4, 4, 4)
    assert any_root_resilience(np.asarray(A_HAND)) == 3          # the dense reference agrees
    entries = np.array([(i, j) for i in range(4) for j in range(4) if A_HAND[i][j]])
    r = sparse_report(4, entries, 1)
    assert r["fixed_root_resilience"] == 0 and r["any_root_resilience"] == 3 and "any_root_bounds" not in r


@settings(max_examples=300, deadline=None)
@given(n=st.integers(2, 9), p=st.floats(0.15, 0.95), seed=st.integers(0, 2**32 - 1), first=st.integers(0, 8))
def test_exact_equals_the_dense_pair_flows(n, p, seed, first):
    rng = np.random.default_rng(seed)
    A = (rng.random((n, n)) < p).astype(int)
    np.fill_diagonal(A, 0)
    c, low, high = any_root_exact(digraph(A), first % n)
    assert c - 1 == any_root_resilience(A) and low == high == c


@pytest.mark.parametrize("seed", range(5))
def test_out_of_budget_gives_bounds_that_hold(seed):
    rng = np.random.default_rng(seed)
    n = 12
    A = (rng.random((n, n)) < 0.5).astype(int)
    np.fill_diagonal(A, 0)
    truth = any_root_resilience(A) + 1
    c, low, high = any_root_exact(digraph(A), 0, budget=30)
    assert c is None and low <= truth <= high
    assert any_root_exact(digraph(A), 0) == (truth, truth, truth)
