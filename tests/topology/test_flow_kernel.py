"""The compiled any-root search (reformation.topology._flow_kernel) against its references.

References, none of them the code under test: the dense pair search of
``resilience._any_root_solve`` (networkx, one maximum flow per pair of agents), brute force
over deletion sets (``brute_force_resilience(..., mode="any")``), a loop of scipy's maximum
flow over every pair in a two-copy network built here, and sets' in-arcs counted here from
the matrix. Beside them, the pure-Python engine, which runs the same search step for step:
both engines must return the same result, the work done and the bounds of a search cut off
by its budget included.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow

from reformation.config.validation import InputError
from reformation.topology.flows import (
    SparseDigraph,
    _Residual,
    any_root_exact,
    any_root_search,
    verify_any_root_pair,
)
from reformation.topology.report import sparse_report
from reformation.topology.resilience import _any_root_solve, brute_force_resilience


def digraph(A) -> SparseDigraph:
    i, j = np.nonzero(np.asarray(A))              # a_ij = 1: agent j sends to agent i, the arc j -> i
    return SparseDigraph.from_arcs(len(A), j, i)


def entering(A, S) -> int:
    """Arcs entering the agent set ``S``, counted from the matrix (rows receive)."""
    inside = np.zeros(len(A), bool)
    inside[list(S)] = True
    return int(np.asarray(A)[np.ix_(inside, ~inside)].sum())


def scipy_pairs(A) -> int:
    """``min d_in(X) + d_in(Y)`` by one scipy maximum flow per pair of agents in the two-copy
    network: copy 1 the arcs reversed, copy 2 the arcs, an arc of capacity more than every
    cut from each agent's copy 1 to its copy 2."""
    A = np.asarray(A)
    n = len(A)
    i, j = np.nonzero(A)
    big = int(A.sum()) + 1
    rows = np.concatenate([i, n + j, np.arange(n)])
    cols = np.concatenate([j, n + i, n + np.arange(n)])
    caps = np.concatenate([np.ones(2 * len(i), np.int32), np.full(n, big, np.int32)])
    h = csr_matrix((caps, (rows, cols)), shape=(2 * n, 2 * n))
    return min(maximum_flow(h, x, n + y).flow_value for x, y in combinations(range(n), 2))


def ring_plus(n, d, seed):
    """The benchmark's graphs: a directed ring plus ``d`` random in-arcs per agent (agent 0
    has in-neighbours), as a matrix."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n), np.int8)
    A[(np.arange(n) + 1) % n, np.arange(n)] = 1
    A[np.repeat(np.arange(n), d), rng.integers(0, n, n * d)] = 1
    np.fill_diagonal(A, 0)
    return A


def both(g, first=None, truth=None, **kw):
    """The compiled search, checked against ``truth`` (an independent reference) when given,
    then to equal the pure-Python one and to carry a valid witness."""
    fast = any_root_search(g, first, engine="compiled", **kw)
    if truth is not None:
        assert fast.c == truth
    slow = any_root_search(g, first, engine="python", **kw)
    assert fast == slow
    if g.n >= 2:
        assert verify_any_root_pair(g, fast.x_side, fast.y_side, fast.high)
    return fast


def test_small_random_digraphs_against_the_dense_reference_and_brute_force():
    rng = np.random.default_rng(2026)
    seen = {"brute": 0, "no tree": 0, "root in-neighbours": 0, "true leader": 0, "rounds > 1": 0}
    for trial in range(400):
        n = int(rng.integers(2, 10))
        A = (rng.random((n, n)) < rng.uniform(0.05, 0.95)).astype(np.int8)
        np.fill_diagonal(A, 0)
        first = int(rng.integers(n))
        if trial % 5 == 0:
            A[first] = 0                           # the first root has no in-neighbours
        truth = _any_root_solve(A)[0]
        s = both(digraph(A), first, truth)
        assert s.c == s.low == s.high == truth, trial
        X, Y = s.x_side, s.y_side                  # the witness, counted from the matrix
        assert X and Y and not set(X) & set(Y) and entering(A, X) + entering(A, Y) == truth
        if A.sum() <= 16:
            assert truth - 1 == brute_force_resilience(A, mode="any")
            seen["brute"] += 1
        seen["no tree"] += truth == 0
        seen["root in-neighbours"] += bool(A[first].any())
        seen["true leader"] += not A[first].any()
        seen["rounds > 1"] += s.rounds > 1
    assert min(seen.values()) >= 25, seen


def two_clusters(rng):
    """Two dense clusters (and up to two agents apart) joined by a few arcs: the cheapest pair
    is the clusters (or parts of them), not an agent's in- and out-arcs, so the rounds decide."""
    n1, n2 = (int(x) for x in rng.integers(3, 8, 2))
    n = n1 + n2 + int(rng.integers(0, 3))
    A = np.zeros((n, n), np.int8)
    p = rng.uniform(0.5, 1.0)
    A[:n1, :n1] = rng.random((n1, n1)) < p
    A[n1:, n1:] = rng.random((n - n1, n - n1)) < p
    for _ in range(int(rng.integers(1, 6))):
        if rng.random() < 0.5:
            A[rng.integers(0, n1), rng.integers(n1, n)] = 1
        else:
            A[rng.integers(n1, n), rng.integers(0, n1)] = 1
    np.fill_diagonal(A, 0)
    perm = rng.permutation(n)
    return A[np.ix_(perm, perm)]


def test_clustered_digraphs_against_the_dense_reference():
    rng = np.random.default_rng(13)
    below_trivial = 0
    for trial in range(150):
        A = two_clusters(rng)
        truth = _any_root_solve(A)[0]
        both(digraph(A), int(rng.integers(len(A))), truth)
        indeg, outdeg = A.sum(1), A.sum(0)
        below_trivial += truth < min(np.sort(indeg)[:2].sum(), (indeg + outdeg).min())
    assert below_trivial >= 60                    # the pair is found by the flows, not the first bound


@pytest.mark.parametrize("A, c", [
    ([[0]], 0),                                    # one agent: no pair, 0 by convention
    ([[0, 0], [0, 0]], 0),                         # two agents, no arc: two sources already
    ([[0, 0], [1, 0]], 1),                         # 1 -> 2: the arc is the only tree
    ([[0, 1], [1, 0]], 2),                         # both ways: either arc alone is a tree
    ([[0, 0, 0], [0, 0, 0], [1, 1, 0]], 0),        # 1 and 2 send, nobody sends to them
    ([[0, 1, 1], [1, 0, 1], [1, 1, 0]], 4),        # complete on 3: X = {1}, Y = {2}
])
def test_degenerate_graphs(A, c):
    g = digraph(A)
    for first in range(len(A)):
        assert both(g, first, c).c == c
    assert both(g, None, c).c == c
    if len(A) >= 2:
        assert c == _any_root_solve(np.asarray(A))[0]


def test_disconnected_graphs_cost_nothing():
    """Two components (or an agent alone): two sets that nothing enters, c = 0, whichever root."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        n1, n2 = (int(x) for x in rng.integers(1, 8, 2))
        A = np.zeros((n1 + n2, n1 + n2), np.int8)
        A[:n1, :n1] = rng.random((n1, n1)) < 0.6
        A[n1:, n1:] = rng.random((n2, n2)) < 0.6
        np.fill_diagonal(A, 0)
        s = both(digraph(A), int(rng.integers(n1 + n2)), 0)
        assert s.c == 0 and entering(A, s.x_side) + entering(A, s.y_side) == 0


@pytest.mark.parametrize("n, d, seed", [(40, 2, 0), (50, 3, 1), (60, 3, 2), (45, 4, 3)])
def test_ring_graphs_against_a_scipy_pair_loop(n, d, seed):
    """The benchmark's family of graphs (the root has in-neighbours) at sizes where every pair
    can be priced by scipy."""
    A = ring_plus(n, d, seed)
    truth = scipy_pairs(A)
    for first in (0, n // 2, None):
        assert both(digraph(A), first, truth).c == truth


@pytest.mark.parametrize("seed", range(4))
def test_graphs_that_need_many_rounds_against_a_scipy_pair_loop(seed):
    """A dense graph whose first root sends one arc only (its bound 2 k_r = 2 decides nothing),
    and agents of both small in- and out-degree: the search has to take several roots."""
    rng = np.random.default_rng(seed)
    n = 24
    A = (rng.random((n, n)) < 0.5).astype(np.int8)
    A[:, 0] = 0
    A[1, 0] = 1                                    # agent 1 sends to agent 2 only
    A[5, :] = 0
    A[5, [2, 3, 4]] = 1                            # agent 6 hears three agents
    np.fill_diagonal(A, 0)
    truth = scipy_pairs(A)
    s = both(digraph(A), 0, truth)
    assert s.c == truth and s.rounds > 1
    assert s.c == _any_root_solve(A)[0]


@pytest.mark.parametrize("seed", range(6))
def test_a_search_cut_off_by_its_budget_gives_the_same_bounds_in_both_engines(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 16))
    A = (rng.random((n, n)) < 0.5).astype(np.int8)
    np.fill_diagonal(A, 0)
    truth = _any_root_solve(A)[0]
    g = digraph(A)
    cut_off = 0
    for budget in (0, 5, 30, 100, 300, 1000, 10_000):
        s = both(g, 0, budget=budget)
        assert s.low <= truth <= s.high
        if s.c is None:
            cut_off += 1
            assert s.visits > budget
        else:
            assert s.c == truth and s.visits <= budget
    assert cut_off >= 1
    assert any_root_exact(g, 0) == (truth, truth, truth)


def test_the_benchmark_graph_at_10000_agents_is_exact():
    """The graph that got bounds [3, 5] before (the first round alone took 2e7 visits): exact
    now and the same in both engines. Only the upper bound has a reference independent of the
    search at this size (the witness pair, counted here from the arcs); the value 5 is the
    one both engines find, within the old bounds [4, 6]."""
    n = 10_000
    rng = np.random.default_rng(0)                 # benchmarks/bench_topology.py's graph(10_000)
    tail = np.concatenate([np.arange(n), rng.integers(0, n, n * 3)])
    head = np.concatenate([(np.arange(n) + 1) % n, np.repeat(np.arange(n), 3)])
    keep = tail != head
    pairs = np.unique(np.stack([tail[keep], head[keep]], 1), axis=0)
    g = SparseDigraph.from_arcs(n, pairs[:, 0], pairs[:, 1])
    s = both(g, 0)
    assert s.c == s.low == s.high == 5
    x = np.zeros(n, bool)
    x[list(s.x_side)] = True
    y = np.zeros(n, bool)
    y[list(s.y_side)] = True
    t, h = pairs[:, 0], pairs[:, 1]
    assert not (x & y).any() and int((x[h] & ~x[t]).sum() + (y[h] & ~y[t]).sum()) == 5
    assert s.visits < 1_000_000


def test_the_sparse_report_is_exact_where_the_root_has_in_neighbours():
    A = ring_plus(70, 3, 4)
    truth = scipy_pairs(A)
    r = sparse_report(70, np.argwhere(A), 1)
    assert r["any_root_resilience"] == truth - 1 and "any_root_bounds" not in r


def test_the_compiled_flow_search_is_a_maximum_flow():
    """The kernel's augmenting paths alone (merged_connectivity with one sink and no cut-off)
    against scipy's maximum flow from a super-source, on random digraphs where the shortest
    paths found first must be partly undone (cancelled) to reach the maximum."""
    from reformation.topology import _flow_kernel as kern

    rng = np.random.default_rng(3)
    positive = 0
    for _ in range(150):
        n = int(rng.integers(6, 40))
        A = (rng.random((n, n)) < rng.uniform(2, 6) / n).astype(np.int8)
        np.fill_diagonal(A, 0)
        g = digraph(A)
        sources = rng.choice(n, int(rng.integers(1, 4)), replace=False)
        t = int(rng.choice(np.setdiff1d(np.arange(n), sources)))
        value, left = kern.merged_connectivity(n, sources.astype(np.int64), np.array([t], np.int64), n * n, 10**9,
                                               g.tail, g.head, g.out_ptr, g.out_arc, g.in_ptr, g.in_arc,
                                               np.ones(g.m, np.int64), *kern.work(n, g.m))
        i, j = np.nonzero(A)                       # arc j -> i; node n is the super-source
        rows = np.concatenate([j, np.full(len(sources), n)])
        cols = np.concatenate([i, sources])
        caps = np.concatenate([np.ones(len(i), np.int32), np.full(len(sources), n * n, np.int32)])
        h = csr_matrix((caps, (rows, cols)), shape=(n + 1, n + 1))
        assert value == maximum_flow(h, n, t).flow_value and left >= 0
        positive += value >= 2
    assert positive >= 50


def test_a_cancelled_arc_is_free_again():
    """A flow whose first shortest path ``s -> x -> y -> t`` must be undone on ``x -> y``: the
    second path cancels it (``s -> w -> y``, back along ``x -> y``, ``x -> z3 -> t``). Had the
    cancelled arc kept its flow, a third search would cancel it again (``s -> w2 -> y -> x ->
    z1 -> z2 -> t``) and count 3, past the cut ``{s -> x, y -> t}``. The arcs are listed so that
    the searches (arcs into a node in this order) take exactly those paths."""
    from reformation.topology import _flow_kernel as kern

    s_, x, y, t, w, w2, z1, z2, z3 = range(9)
    arcs = [(y, t), (z2, t), (z3, t), (x, y), (w, y), (w2, y), (s_, x), (s_, w), (s_, w2), (x, z1), (z1, z2),
            (x, z3)]
    tail, head = (np.array(a) for a in zip(*arcs))
    g = SparseDigraph.from_arcs(9, tail, head)
    value, _ = kern.merged_connectivity(9, np.array([s_]), np.array([t]), 10, 10**6, g.tail, g.head, g.out_ptr,
                                        g.out_arc, g.in_ptr, g.in_arc, np.ones(g.m, np.int64), *kern.work(9, g.m))
    h = csr_matrix((np.ones(g.m, np.int32), (tail, head)), shape=(9, 9))
    assert value == maximum_flow(h, s_, t).flow_value == 2
    res = _Residual(g.lists())                     # the pure-Python search, the same paths
    found = 0
    while found < 10 and res.augment(t, lambda v: v == s_)[0]:
        found += 1
    assert found == 2


@pytest.mark.parametrize("kw, message", [
    ({"engine": "fast"}, "engine must be one of 'compiled', 'python'; got 'fast'"),
    ({"first": 3}, "first must be an agent index between 0 and 2; got 3"),
    ({"first": -1}, "first must be an agent index between 0 and 2; got -1"),
    ({"first": True}, "first must be an agent index between 0 and 2; got True"),
    ({"budget": -1}, "budget must be an integer >= 0; got -1"),
    ({"budget": 1.5}, "budget must be an integer >= 0; got 1.5"),
])
def test_bad_arguments_are_refused(kw, message):
    g = digraph([[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    with pytest.raises(InputError) as e:
        any_root_search(g, **kw)
    assert str(e.value) == message
