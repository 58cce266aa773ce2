"""Tests for reformation.topology.resilience: exact algorithms against brute force."""

from __future__ import annotations

import functools
import itertools
import json
import math

import networkx as nx
import numpy as np

from reformation.config.scenario import load_scenario
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reformation.topology import resilience as R
from reformation.config.validation import InputError

# ---------------------------------------------------------------------------------------
# Graphs (0-based; a_ij = 1 means arc j -> i)
# ---------------------------------------------------------------------------------------


def from_arcs(n, arcs):
    """Adjacency from arcs given as (sender, receiver)."""
    A = np.zeros((n, n), dtype=int)
    for s, r in arcs:
        A[r, s] = 1
    return A


def from_links(n, links):
    A = np.zeros((n, n), dtype=int)
    for i, j in links:
        A[i, j] = A[j, i] = 1
    return A


PATH3 = from_arcs(3, [(0, 1), (1, 2)])
RING4 = from_links(4, [(0, 1), (1, 2), (2, 3), (3, 0)])
K4 = 1 - np.eye(4, dtype=int)
CYCLE4 = from_arcs(4, [(0, 1), (1, 2), (2, 3), (3, 0)])
# Root 0 with no in-neighbours feeding a bidirectional triangle twice.
SOURCE_ROOT = from_arcs(4, [(0, 1), (0, 2), (1, 2), (2, 1), (2, 3), (3, 2), (1, 3), (3, 1), (0, 3)])
SINGLE = np.zeros((1, 1), dtype=int)
DISCONNECTED = from_arcs(3, [(0, 1)])  # agent 2 is isolated

# Paper graphs, 0-based (agent k of the paper is index k - 1), leader = index 4: the
# adjacency matrices of the built-in scenarios (their TOML files say why each was chosen).
PAPER_RECOVERABLE = load_scenario("paper-linear").formation.matrix.astype(int)
PAPER_BROKEN = load_scenario("paper-broken").formation.matrix.astype(int)
LEADER = 4


def random_digraph(seed):
    """Seeded random digraph with 3-7 agents and at most 16 arcs; a quarter have a pure leader."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    m = int(rng.integers(n - 1, min(len(pairs), R.BRUTE_FORCE_MAX_ARCS) + 1))
    A = np.zeros((n, n), dtype=int)
    for c in rng.choice(len(pairs), size=m, replace=False):
        A[pairs[c]] = 1
    root = int(rng.integers(0, n))
    if rng.random() < 0.25:
        A[root] = 0  # the root hears nobody: any-root must equal fixed-root
    return A, root


def random_undirected(seed):
    rng = np.random.default_rng(10_000 + seed)
    n = int(rng.integers(3, 8))
    pairs = list(itertools.combinations(range(n), 2))
    m = int(rng.integers(n - 1, min(len(pairs), R.BRUTE_FORCE_MAX_ARCS // 2) + 1))
    chosen = rng.choice(len(pairs), size=m, replace=False)
    return from_links(n, [pairs[c] for c in chosen]), int(rng.integers(0, n))


@functools.lru_cache(maxsize=None)
def brute(key, kind):
    A, root = GRAPHS[key]
    return R.brute_force_resilience(A, root, mode=kind)


DIGRAPH_SEEDS = range(300)
UNDIRECTED_SEEDS = range(100)
GRAPHS = {("d", s): random_digraph(s) for s in DIGRAPH_SEEDS}
GRAPHS.update({("u", s): random_undirected(s) for s in UNDIRECTED_SEEDS})
RANDOM_KEYS = list(GRAPHS)


def reachable(A, root):
    return nx.descendants(R.to_digraph(A), root) | {root}


def delete(A, arcs):
    B = np.array(A, copy=True)
    for i, j in arcs:
        B[i, j] = 0
    return B


def has_spanning_arborescence(A):
    return any(len(reachable(A, r)) == A.shape[0] for r in range(A.shape[0]))


# ---------------------------------------------------------------------------------------
# Hand-computed values
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("A", "root", "fixed", "any_root"),
    [
        pytest.param(PATH3, 0, 0, 0, id="path 0->1->2"),
        pytest.param(RING4, 0, 1, 3, id="bidirectional ring of 4"),
        pytest.param(K4, 0, 2, 5, id="complete digraph K4"),
        pytest.param(CYCLE4, 0, 0, 1, id="directed 4-cycle (root has an in-neighbour)"),
        pytest.param(SOURCE_ROOT, 0, 2, 2, id="root without in-neighbours"),
        pytest.param(DISCONNECTED, 0, -1, -1, id="disconnected"),
        pytest.param(SINGLE, 0, 0, 0, id="single agent"),
    ],
)
def test_named_graphs(A, root, fixed, any_root):
    assert R.fixed_root_resilience(A, root) == fixed
    assert R.link_resilience(A, root) == fixed
    assert R.any_root_resilience(A) == any_root
    assert R.brute_force_resilience(A, root) == fixed
    assert R.brute_force_resilience(A, root, mode="link") == fixed
    assert R.brute_force_resilience(A, mode="any") == any_root


def test_directed_cycle_any_root_exceeds_fixed_root():
    # Deleting any single arc of a cycle leaves a Hamiltonian path rooted at the arc's head;
    # but deleting the arc into the leader's successor cuts the leader off from everyone.
    assert R.fixed_root_resilience(CYCLE4, 0) == 0
    assert R.any_root_resilience(CYCLE4) == 1
    cut = R.min_any_root_cut(CYCLE4)
    assert len(cut.arcs) == 2
    assert not has_spanning_arborescence(delete(CYCLE4, cut.arcs))


def test_path_cut():
    cut = R.min_arc_cut(PATH3, 0)
    assert cut == R.ArcCut(arcs=((1, 0),), cut_off=(1, 2))


def test_disconnected_cut_is_empty():
    assert R.min_arc_cut(DISCONNECTED, 0) == R.ArcCut((), (2,))
    assert R.min_link_cut(DISCONNECTED, 0).cut_off == (2,)
    assert R.min_any_root_cut(DISCONNECTED).arcs == ()


def test_single_agent_conventions():
    assert R.min_arc_cut(SINGLE, 0) == R.ArcCut((), ())
    assert R.arborescence_packing(SINGLE, 0, 2) == [[], []]
    assert R.verify_packing(SINGLE, 0, [[], []])
    assert R.theorem2_verdict(SINGLE, 0, 5) == R.Verdict(5, True, True, None)
    assert R.step_bound_spectral(SINGLE, 0) == math.inf
    assert R.step_bound_gershgorin(SINGLE) == math.inf
    out = R.analyze(SINGLE, 0)
    assert out["step_bound_spectral"] is None and out["step_bound_gershgorin"] is None
    json.dumps(out)


def test_to_digraph_direction():
    g = R.to_digraph(PATH3)
    assert sorted(g.nodes) == [0, 1, 2]
    assert sorted(g.edges) == [(0, 1), (1, 2)]  # a_10 = 1 is the arc 0 -> 1


def test_is_undirected():
    assert R.is_undirected(RING4) and R.is_undirected(K4)
    assert not R.is_undirected(PATH3)


# ---------------------------------------------------------------------------------------
# Exact algorithms against brute force on random graphs
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", RANDOM_KEYS, ids=lambda k: f"{k[0]}{k[1]}")
def test_fixed_and_link_match_brute_force(key):
    A, root = GRAPHS[key]
    fixed = R.fixed_root_resilience(A, root)
    assert fixed == brute(key, "fixed")
    assert R.link_resilience(A, root) == fixed == brute(key, "link")
    if R.is_undirected(A) and R.reaches_all(A, root):
        assert fixed == nx.edge_connectivity(R.to_digraph(A).to_undirected()) - 1


@pytest.mark.parametrize("key", RANDOM_KEYS, ids=lambda k: f"{k[0]}{k[1]}")
def test_any_root_matches_brute_force(key):
    A, root = GRAPHS[key]
    value = R.any_root_resilience(A)
    assert value == brute(key, "any")
    n = A.shape[0]
    # Never below the fixed-root value of any root; equal for a root without in-neighbours.
    fixed = [R.fixed_root_resilience(A, r) for r in range(n)]
    assert value >= max(fixed)
    for r in range(n):
        if not A[r].any():
            assert value == fixed[r]
    cut = R.min_any_root_cut(A)
    assert len(cut.arcs) == value + 1
    B = delete(A, cut.arcs)
    assert not has_spanning_arborescence(B)
    X, Y = cut.sources
    assert X and Y and not set(X) & set(Y)
    for S in (X, Y):
        outside = [j for j in range(n) if j not in S]
        assert not B[np.ix_(list(S), outside)].any()  # nothing enters S any more


@pytest.mark.parametrize("key", RANDOM_KEYS, ids=lambda k: f"{k[0]}{k[1]}")
def test_cuts_are_minimum_and_cut_off_is_right(key):
    A, root = GRAPHS[key]
    fixed = R.fixed_root_resilience(A, root)
    n = A.shape[0]
    cut = R.min_arc_cut(A, root)
    assert len(cut.arcs) == fixed + 1
    assert all(A[i, j] for i, j in cut.arcs)
    unreached = tuple(sorted(set(range(n)) - reachable(delete(A, cut.arcs), root)))
    assert cut.cut_off == unreached and unreached and root not in unreached
    link_cut = R.min_link_cut(A, root)
    assert len(link_cut.links) == fixed + 1
    assert all(i < j for i, j in link_cut.links)
    assert set(cut.arcs) <= set(link_cut.arcs)
    assert {(min(i, j), max(i, j)) for i, j in link_cut.arcs} == set(link_cut.links)
    assert link_cut.cut_off == tuple(sorted(set(range(n)) - reachable(delete(A, link_cut.arcs), root)))
    assert link_cut.cut_off


@pytest.mark.parametrize("key", RANDOM_KEYS, ids=lambda k: f"{k[0]}{k[1]}")
def test_packing_is_verified(key):
    A, root = GRAPHS[key]
    if not R.reaches_all(A, root):
        with pytest.raises(InputError, match="^k must be <= 0"):
            R.arborescence_packing(A, root, 1)
        return
    k = R.fixed_root_resilience(A, root) + 1
    packing = R.arborescence_packing(A, root, k)
    assert len(packing) == k
    assert all(len(tree) == A.shape[0] - 1 for tree in packing)
    assert R.verify_packing(A, root, packing)
    with pytest.raises(InputError, match="^k must be <="):
        R.arborescence_packing(A, root, k + 1)


def cut_condition_by_enumeration(A, root, n):
    """Theorem 2's condition checked over every set S containing the root."""
    others = [v for v in range(A.shape[0]) if v != root]
    for size in range(len(others)):
        for rest in itertools.combinations(others, size):
            S = [root, *rest]
            T = [v for v in range(A.shape[0]) if v not in S]
            if A[np.ix_(T, S)].sum() < n + 1:  # arcs S -> T are entries a_ts
                return False
    return True


@pytest.mark.parametrize("key", RANDOM_KEYS[::3], ids=lambda k: f"{k[0]}{k[1]}")
def test_theorem2_both_directions(key):
    A, root = GRAPHS[key]
    truth = brute(key, "fixed")
    for n in range(0, truth + 3):
        verdict = R.theorem2_verdict(A, root, n)
        assert verdict.n == n
        assert verdict.holds == (truth >= n)
        assert verdict.cut_condition == cut_condition_by_enumeration(A, root, n)
        assert verdict.holds == verdict.cut_condition  # Menger
        if verdict.cut_condition:
            assert verdict.violating_cut is None
        else:
            assert len(verdict.violating_cut.arcs) <= n
            assert verdict.violating_cut.cut_off


# Hypothesis: independent random digraphs, including sparse and disconnected ones.
@st.composite
def digraphs(draw):
    n = draw(st.integers(2, 6))
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=min(len(pairs), 12)))
    A = np.zeros((n, n), dtype=int)
    for i, j in chosen:
        A[i, j] = 1
    return A, draw(st.integers(0, n - 1))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(digraphs())
def test_hypothesis_all_notions(graph):
    A, root = graph
    fixed = R.fixed_root_resilience(A, root)
    assert fixed == R.brute_force_resilience(A, root)
    assert fixed == R.brute_force_resilience(A, root, mode="link")
    assert R.any_root_resilience(A) == R.brute_force_resilience(A, mode="any")
    if fixed >= 0:
        assert R.verify_packing(A, root, R.arborescence_packing(A, root, fixed + 1))


# ---------------------------------------------------------------------------------------
# verify_packing rejects bad packings
# ---------------------------------------------------------------------------------------


def test_verify_packing_accepts_k4_packing():
    packing = R.arborescence_packing(K4, 0, 3)
    assert R.verify_packing(K4, 0, packing)


@pytest.mark.parametrize(
    "packing",
    [
        pytest.param([[(1, 0), (2, 1), (3, 2)], [(1, 0), (2, 0), (3, 0)]], id="shared arc"),
        pytest.param([[(1, 0), (2, 1)]], id="too few arcs"),
        pytest.param([[(1, 0), (2, 1), (3, 2), (0, 3)]], id="too many arcs"),
        pytest.param([[(0, 1), (2, 1), (3, 1)]], id="wrong root"),
        pytest.param([[(1, 0), (1, 2), (3, 2)]], id="agent with two parents"),
        pytest.param([[(1, 0), (2, 3), (3, 2)]], id="cycle not reached from root"),
        pytest.param([[(1, 0), (2, 1), (2, 1)]], id="repeated arc"),
        pytest.param([[(1, 0), (2, 1), (3, 9)]], id="index out of range"),
        pytest.param([[(1, 0), (2, 1), "ab"]], id="malformed arc"),
        pytest.param([[(1, 0), (2, 1), (3.0, 2)]], id="float index"),
    ],
)
def test_verify_packing_rejects(packing):
    assert not R.verify_packing(K4, 0, packing)


def test_verify_packing_rejects_non_arc():
    assert not R.verify_packing(PATH3, 0, [[(1, 0), (2, 0)]])  # a_20 = 0


def test_packing_zero_and_negative_k():
    assert R.arborescence_packing(K4, 0, 0) == []
    with pytest.raises(InputError, match="^k must be >= 0; got -1$"):
        R.arborescence_packing(K4, 0, -1)


# ---------------------------------------------------------------------------------------
# Step-size bounds
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("A", "root", "gershgorin", "spectral"),
    [
        pytest.param(PATH3, 0, 1.0, 2.0, id="path: grounded eigenvalues 1, 1"),
        pytest.param(from_arcs(3, [(0, 1), (0, 2)]), 0, 1.0, 2.0, id="star from root"),
        pytest.param(RING4, 0, 0.5, 0.5, id="ring: full L eigenvalues 0, 2, 2, 4"),
        pytest.param(CYCLE4, 0, 1.0, 1.0, id="directed cycle: 1 - i^k"),
        pytest.param(from_arcs(3, [(0, 1), (0, 2), (1, 2)]), 0, 0.5, 1.0, id="grounded eigenvalues 1, 2"),
        pytest.param(DISCONNECTED, 0, 1.0, 0.0, id="root misses an agent"),
    ],
)
def test_step_bounds(A, root, gershgorin, spectral):
    assert R.step_bound_gershgorin(A) == pytest.approx(gershgorin)
    assert R.step_bound_spectral(A, root) == pytest.approx(spectral)


def test_gershgorin_no_arcs_is_inf():
    assert R.step_bound_gershgorin(np.zeros((3, 3))) == math.inf


def grounded_laplacian(A, root):
    L = np.diag(A.sum(axis=1)) - A
    keep = [i for i in range(A.shape[0]) if i != root]
    return L[np.ix_(keep, keep)].astype(float)


def leader_graph(seed):
    """Random graph whose root 0 has no in-neighbours and reaches everyone."""
    rng = np.random.default_rng(500 + seed)
    while True:
        n = int(rng.integers(3, 8))
        A = (rng.random((n, n)) < 0.5).astype(int)
        np.fill_diagonal(A, 0)
        A[0] = 0
        if R.reaches_all(A, 0):
            return A


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize(("factor", "stable"), [(0.97, True), (1.03, False)])
def test_spectral_bound_separates_stable_from_unstable(seed, factor, stable):
    A = leader_graph(seed)
    bound = R.step_bound_spectral(A, 0)
    assert 0 < bound < math.inf
    assert R.step_bound_gershgorin(A) <= bound + 1e-12
    h = factor * bound
    M = np.eye(A.shape[0] - 1) - h * grounded_laplacian(A, 0)
    x = np.random.default_rng(seed).standard_normal(A.shape[0] - 1)
    x0 = np.linalg.norm(x)
    for _ in range(4000):
        x = M @ x
    if stable:
        assert np.linalg.norm(x) < 1e-3 * x0
    else:
        assert np.linalg.norm(x) > 1e3 * x0


@pytest.mark.parametrize(("factor", "stable"), [(0.97, True), (1.03, False)])
def test_spectral_bound_with_listening_root(factor, stable):
    # The root of the ring has in-neighbours: the full Laplacian governs the disagreement.
    h = factor * R.step_bound_spectral(RING4, 0)
    L = (np.diag(RING4.sum(axis=1)) - RING4).astype(float)
    x = np.array([1.0, -0.3, 0.5, 2.0])
    for _ in range(4000):
        x = x - h * (L @ x)
    spread = x.max() - x.min()
    assert (spread < 1e-6) if stable else (spread > 1e3)


# ---------------------------------------------------------------------------------------
# Paper graphs
# ---------------------------------------------------------------------------------------


def test_paper_recoverable():
    A = PAPER_RECOVERABLE
    assert not R.is_undirected(A)            # the leader sends to 1 and 3 and listens to nobody
    assert R.any_root_resilience(A) == R.fixed_root_resilience(A, LEADER)   # leader has no in-arcs
    # The paper's Fig. 5(b): links 4-2 and 4-1 (1-based) break; every agent still hears the leader.
    broken = delete(A, [(3, 1), (1, 3), (3, 0), (0, 3)])
    assert R.reaches_all(broken, LEADER)
    # Hand count: the leader has out-degree 2, and every follower has two arc-disjoint
    # paths from it (e.g. agent 2: 5-1-2 and 5-3-4-2), so the resilience is exactly 1.
    assert R.fixed_root_resilience(A, LEADER) == 1 == R.brute_force_resilience(A, LEADER)
    assert R.link_resilience(A, LEADER) == 1 == R.brute_force_resilience(A, LEADER, mode="link")
    cut = R.min_arc_cut(A, LEADER)
    assert cut.arcs == ((0, 4), (2, 4)) and cut.cut_off == (0, 1, 2, 3)
    assert R.theorem2_verdict(A, LEADER, 1).holds
    assert not R.theorem2_verdict(A, LEADER, 2).holds
    # Gershgorin: max in-degree 4 (agent 1); spectral: eigenvalues of the grounded Laplacian.
    assert R.step_bound_gershgorin(A) == pytest.approx(0.25)
    Lg = (np.diag(A.sum(1)) - A)[:4, :4]
    lam = np.linalg.eigvals(Lg)
    assert R.step_bound_spectral(A, LEADER) == pytest.approx(min(2 * lam.real / abs(lam) ** 2))


def test_paper_broken():
    A = PAPER_BROKEN
    into_12 = [(0, 2), (0, 3), (1, 3)]  # arcs 3->1, 4->1, 4->2 (1-based) as entries a_ij
    assert A[np.ix_([0, 1], [2, 3, 4])].sum() == 3
    assert sorted(map(tuple, np.argwhere(A[np.ix_([0, 1], [2, 3, 4])]) + [0, 2])) == sorted(into_12)
    # Breaking those three arcs separates agents 1 and 2 (indices 0, 1) from the leader.
    assert set(range(5)) - reachable(delete(A, into_12), LEADER) == {0, 1}
    # The leader sends to agent 3 only, so one lost arc already cuts everyone off.
    assert R.fixed_root_resilience(A, LEADER) == 0 == R.brute_force_resilience(A, LEADER)
    assert R.min_arc_cut(A, LEADER) == R.ArcCut(arcs=((2, 4),), cut_off=(0, 1, 2, 3))
    verdict = R.theorem2_verdict(A, LEADER, 3)
    assert not verdict.holds and not verdict.cut_condition


@pytest.mark.parametrize("A", [PAPER_RECOVERABLE, PAPER_BROKEN], ids=["recoverable", "broken"])
def test_analyze_paper_graphs(A):
    out = R.analyze(A, LEADER)
    assert json.loads(json.dumps(out)) == out
    assert set(out) == {
        "n_agents", "root", "undirected", "reaches_all", "fixed_root_resilience",
        "any_root_resilience", "link_resilience", "min_cut", "cut_off", "min_link_cut",
        "link_cut_off", "packing", "step_bound_gershgorin", "step_bound_spectral", "warnings",
    }
    assert out["n_agents"] == 5 and out["root"] == LEADER and out["reaches_all"]
    assert len(out["packing"]) == out["fixed_root_resilience"] + 1
    assert R.verify_packing(A, LEADER, [[tuple(a) for a in t] for t in out["packing"]])
    assert len(out["min_cut"]) == out["fixed_root_resilience"] + 1
    assert out["warnings"] == []


def test_analyze_disconnected_warns():
    out = R.analyze(DISCONNECTED, 0)
    assert out["reaches_all"] is False and out["packing"] == []
    assert out["fixed_root_resilience"] == -1 and out["cut_off"] == [2]
    assert out["step_bound_spectral"] == 0.0
    assert any("does not reach agents [2]" in w for w in out["warnings"])


# ---------------------------------------------------------------------------------------
# Input errors
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("A", "message"),
    [
        pytest.param(np.zeros((3, 4)), r"^adjacency must be square; got shape \(3, 4\)$", id="non-square"),
        pytest.param(np.zeros(3), r"^adjacency must be a 2-D matrix; got shape \(3,\)$", id="1-D"),
        pytest.param(np.zeros((0, 0)), r"^adjacency must have at least one agent; got shape \(0, 0\)$", id="empty"),
        pytest.param([[0, 2], [1, 0]], r"^adjacency entries must be 0 or 1; got 2 at \(0, 1\)$", id="non-binary"),
        pytest.param([[0, 0.5], [1, 0]], r"^adjacency entries must be 0 or 1; got 0.5 at \(0, 1\)$", id="fraction"),
        pytest.param([[1, 1], [1, 0]], r"^adjacency must have a zero diagonal \(no self-loops\); got 1 at \(0, 0\)$", id="self-loop"),
        pytest.param([[0, np.nan], [1, 0]], r"^adjacency must be finite; got nan at \(0, 1\)$", id="NaN"),
        pytest.param([[0, np.inf], [1, 0]], r"^adjacency must be finite; got inf at \(0, 1\)$", id="inf"),
        pytest.param([["a", 0], [1, 0]], r"^adjacency must be a numeric matrix", id="non-numeric"),
    ],
)
def test_bad_adjacency(A, message):
    with pytest.raises(InputError, match=message):
        R.validate_adjacency(A)
    with pytest.raises(InputError, match=message):
        R.analyze(A, 0)


def test_validate_adjacency_field_name_and_dtype():
    with pytest.raises(InputError, match=r"^topology\.adjacency must be square"):
        R.validate_adjacency(np.zeros((2, 3)), field="topology.adjacency")
    out = R.validate_adjacency([[False, True], [True, False]])
    assert out.dtype == np.int8 and out.tolist() == [[0, 1], [1, 0]]


@pytest.mark.parametrize(
    ("root", "message"),
    [
        pytest.param(4, r"^root must be in \[0, 4\); got 4$", id="too large"),
        pytest.param(-1, r"^root must be in \[0, 4\); got -1$", id="negative"),
        pytest.param(1.0, r"^root must be an integer agent index; got 1.0$", id="float"),
        pytest.param("0", r"^root must be an integer agent index; got '0'$", id="string"),
        pytest.param(True, r"^root must be an integer agent index; got True$", id="bool"),
        pytest.param(None, r"^root must be an integer agent index; got None$", id="None"),
    ],
)
@pytest.mark.parametrize(
    "call",
    [
        R.validate_root, R.reaches_all, R.fixed_root_resilience, R.min_arc_cut,
        R.link_resilience, R.min_link_cut, R.step_bound_spectral, R.analyze,
        lambda A, r: R.theorem2_verdict(A, r, 1),
        lambda A, r: R.arborescence_packing(A, r, 1),
        lambda A, r: R.verify_packing(A, r, []),
        lambda A, r: R.brute_force_resilience(A, r),
    ],
)
def test_bad_root(call, root, message):
    with pytest.raises(InputError, match=message):
        call(K4, root)


def test_numpy_integer_root_accepted():
    assert R.validate_root(K4, np.int64(3)) == 3


def test_root_field_name():
    with pytest.raises(InputError, match=r"^leader must be in \[0, 4\); got 7$"):
        R.validate_root(K4, 7, field="leader")


@pytest.mark.parametrize(("n", "message"), [(-1, r"^n must be >= 0; got -1$"), (1.5, r"^n must be an integer; got 1.5$")])
def test_theorem2_bad_n(n, message):
    with pytest.raises(InputError, match=message):
        R.theorem2_verdict(K4, 0, n)


def test_brute_force_refuses_large_graphs_and_bad_mode():
    with pytest.raises(InputError, match=r"^adjacency must have at most 16 arcs for brute force; got 20$"):
        R.brute_force_resilience(1 - np.eye(5), 0)
    with pytest.raises(InputError, match=r"^mode must be one of 'fixed', 'any', 'link'; got 'all'$"):
        R.brute_force_resilience(K4, 0, mode="all")
    with pytest.raises(InputError, match=r"^root must be an integer agent index; got None$"):
        R.brute_force_resilience(K4, mode="fixed")
    assert R.brute_force_resilience(K4, mode="any") == 5  # root not needed


@pytest.mark.parametrize("n", [5, 6, 8])
def test_complete_digraphs(n):
    K = 1 - np.eye(n, dtype=int)
    assert R.fixed_root_resilience(K, 0) == n - 2  # every agent hears n - 1 others
    assert R.any_root_resilience(K) == 2 * (n - 1) - 1  # two singletons, n - 1 arcs each
    assert R.verify_packing(K, 0, R.arborescence_packing(K, 0, n - 1))


# ---------------------------------------------------------------------------------------
# Cases found by mutation testing (tools/mutate.py, docs/testing.md)
# ---------------------------------------------------------------------------------------


def any_root_by_enumeration(A) -> int:
    """Largest n such that every deletion of n arcs leaves a spanning arborescence (networkx
    reachability, no code of resilience.py)."""
    arcs = [tuple(a) for a in np.argwhere(A)]
    n = -1
    while n + 1 <= len(arcs) and all(has_spanning_arborescence(delete(A, gone))
                                     for gone in itertools.combinations(arcs, n + 1)):
        n += 1
    return n


# No agent without in-neighbours, and the pair search improves on the in-degree bound twice
# (first to 2, then to 1): the search must not stop at the first improvement.
TWO_IMPROVEMENTS = np.array([[0, 1, 0, 0, 0, 1], [0, 0, 1, 0, 0, 1], [0, 1, 0, 0, 0, 1], [0, 1, 0, 0, 0, 1],
                             [0, 1, 0, 0, 0, 0], [0, 1, 0, 1, 0, 0]])


# Two source components {1, 3} and {4, 5, 6} (2 hears 3; no agent without in-neighbours): no
# spanning arborescence, c = 0, which the pair search reaches only after an improvement to 1.
TWO_SOURCES = np.array([[0, 0, 1, 0, 0, 0], [0, 0, 1, 0, 0, 0], [1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1],
                        [0, 0, 0, 1, 0, 1], [0, 0, 0, 0, 1, 0]])


def test_any_root_search_runs_past_its_first_improvement():
    assert not (TWO_IMPROVEMENTS.sum(axis=1) == 0).any()
    assert R.any_root_resilience(TWO_IMPROVEMENTS) == any_root_by_enumeration(TWO_IMPROVEMENTS) == 0
    assert len(R.min_any_root_cut(TWO_IMPROVEMENTS).arcs) == 1
    assert not (TWO_SOURCES.sum(axis=1) == 0).any() and not has_spanning_arborescence(TWO_SOURCES)
    assert R.any_root_resilience(TWO_SOURCES) == any_root_by_enumeration(TWO_SOURCES) == -1
    assert R.min_any_root_cut(TWO_SOURCES).arcs == ()


@pytest.mark.parametrize("bad", [[(1.0, 0)], [(True, 0)], [(np.bool_(True), 0)], [(2, 0)], [(0, 2)], [(1, 0, 0)], [5]])
def test_verify_packing_refuses_malformed_arcs(bad):
    two = np.array([[0, 1], [1, 0]])
    assert R.verify_packing(two, 1, [[(0, 1)]])
    assert R.verify_packing(two, 1, [bad]) is False


def test_min_any_root_cut_of_one_and_two_agents():
    assert R.min_any_root_cut(np.zeros((1, 1), int)) == R.AnyRootCut((), ())
    two = np.array([[0, 1], [1, 0]])                      # 1 <-> 2: either arc alone keeps a tree
    cut = R.min_any_root_cut(two)
    assert R.any_root_resilience(two) == any_root_by_enumeration(two) == 1
    assert sorted(cut.arcs) == [(0, 1), (1, 0)] and sorted(cut.sources) == [(0,), (1,)]


def test_analyze_warns_when_no_step_is_stable():
    # the root (0) reaches nobody: the spectral bound is 0 and analyze says so
    A = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0]])
    out = R.analyze(A, 0)
    assert out["step_bound_spectral"] == 0.0
    assert "no positive gain*dt gives a stable Euler step (a Laplacian mode does not decay)" in out["warnings"]
    assert not any("stable Euler step" in w for w in R.analyze(from_links(3, [(0, 1), (1, 2)]), 0)["warnings"])
