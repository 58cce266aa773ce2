"""Merged-source flows for large graphs: against brute force, the dense routine and a plain
loop of scipy's maximum flow; certificates checked and tampered with."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow

from reformation.topology.flows import (SparseDigraph, any_root_value, rooted_connectivity, sparse_step_bound,
                                        verify_certificate)
from reformation.topology.resilience import (_any_root_solve, brute_force_resilience, fixed_root_resilience,
                                             step_bound_spectral)


def random_matrix(rng, n, p):
    A = (rng.random((n, n)) < p).astype(np.int8)
    np.fill_diagonal(A, 0)
    return A


def scipy_loop(n, tail, head, root):
    """The plain reference: one scipy maximum flow from the root to every other agent."""
    g = csr_matrix((np.ones(len(tail), np.int32), (tail, head)), shape=(n, n))
    return min(maximum_flow(g, root, v).flow_value for v in range(n) if v != root)


def sparse_graph(n, d, seed):
    """A ring (so the root reaches all) plus d random in-arcs per agent."""
    rng = np.random.default_rng(seed)
    tail = np.concatenate([np.arange(n), rng.integers(0, n, n * d)])
    head = np.concatenate([(np.arange(n) + 1) % n, np.repeat(np.arange(n), d)])
    keep = tail != head
    pairs = np.unique(np.stack([tail[keep], head[keep]], 1), axis=0)
    return SparseDigraph.from_arcs(n, pairs[:, 0], pairs[:, 1])


def test_small_graphs_against_brute_force_and_the_dense_routine():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(400):
        n = int(rng.integers(2, 9))
        A = random_matrix(rng, n, rng.uniform(0.15, 0.9))
        root = int(rng.integers(n))
        g = SparseDigraph.from_entries(n, np.argwhere(A))
        r = rooted_connectivity(g, root)
        assert r.k - 1 == fixed_root_resilience(A, root)
        if A.sum() <= 16:
            assert r.k - 1 == brute_force_resilience(A, root)
            checked += 1
        assert verify_certificate(g, root, r)
        c = any_root_value(g, root, r.k)
        if c is not None:
            assert c == _any_root_solve(A)[0]
    assert checked > 100


@pytest.mark.parametrize("n, d, seed", [(200, 3, 0), (300, 4, 1), (500, 3, 2), (400, 6, 3)])
def test_larger_graphs_against_a_plain_scipy_max_flow_loop(n, d, seed):
    g = sparse_graph(n, d, seed)
    for root in (0, n // 2):
        r = rooted_connectivity(g, root)
        assert r.k == scipy_loop(n, g.tail, g.head, root)
        assert verify_certificate(g, root, r)
        assert len(r.cut_arcs) == r.k


def test_tampered_certificates_fail():
    g = sparse_graph(120, 4, 5)
    r = rooted_connectivity(g, 0)
    assert r.k >= 2 and verify_certificate(g, 0, r)
    walks = [list(map(list, ws)) for ws in r.walks]
    walks[10][0] = walks[10][0][:-1] or walks[10][1]                # a walk that misses its agent
    bad_walk = dataclasses.replace(r, walks=tuple(tuple(map(tuple, ws)) for ws in walks))
    shared = [list(ws) for ws in r.walks]
    shared[3] = [shared[3][0], shared[3][0]] + list(shared[3][2:])     # two walks on the same arcs
    bad_shared = dataclasses.replace(r, walks=tuple(tuple(ws) for ws in shared))
    for bad in (bad_walk, bad_shared, dataclasses.replace(r, k=r.k + 1), dataclasses.replace(r, cut_arcs=r.cut_arcs[1:]),
                dataclasses.replace(r, order=r.order[1:])):
        assert not verify_certificate(g, 0, bad)


def test_an_unreached_agent_gives_zero_and_the_unreached_side():
    g = SparseDigraph.from_arcs(4, [0, 1], [1, 2])                  # 0 -> 1 -> 2, agent 3 alone
    r = rooted_connectivity(g, 0)
    assert (r.k, r.sink_side, r.cut_arcs) == (0, (3,), ())
    assert verify_certificate(g, 0, r)


@pytest.mark.parametrize("grounded", [False, True])
def test_the_sparse_step_bound_equals_the_dense_one_for_symmetric_graphs(grounded):
    g = sparse_graph(300, 3, 9)
    both = np.unique(np.concatenate([np.stack([g.tail, g.head], 1), np.stack([g.head, g.tail], 1)]), axis=0)
    if grounded:                                                     # the root (agent 0) listens to nobody
        both = both[both[:, 1] != 0]
    s = SparseDigraph.from_arcs(300, both[:, 0], both[:, 1])
    A = np.zeros((300, 300), np.int8)
    A[s.head, s.tail] = 1
    bound, kind = sparse_step_bound(s, 0)
    assert kind == "spectral" and bound == pytest.approx(step_bound_spectral(A, 0), rel=1e-9)
    bound, kind = sparse_step_bound(g, 0)                            # directed: Gershgorin's
    assert kind == "gershgorin" and bound == 1 / int(g.in_degree().max())


def test_run_reports_theorem2_for_a_swarm():
    """Above the dense limit: the merged-source value, against the scipy loop on the same arcs."""
    from reformation.sim.analysis import run_analysis
    from reformation.studies.swarm import lattice_swarm

    s = lattice_swarm(1100, 0)
    arcs = s.formation.arc_array()
    ref = scipy_loop(1100, arcs[:, 1], arcs[:, 0], s.agents.leader_index)
    out = run_analysis(s, {"max_simultaneous_outage": 0})
    assert out["predicted_resilience"] == ref - 1
    assert out["step_bound_spectral"] is not None and out["step_bound_gershgorin"] == 1 / 6


def test_the_sparse_report_agrees_with_the_dense_one():
    """The report computed on the arc list against the dense report, on graphs small enough
    for both (the dense one is the reference: per-agent max flows, the exact pair search)."""
    from reformation.topology.report import sparse_report, topology_report

    rng = np.random.default_rng(11)
    decided = 0
    for trial in range(25):
        n = int(rng.integers(6, 26))
        A = random_matrix(rng, n, rng.uniform(0.1, 0.4))
        A[(np.arange(n) + 1) % n, np.arange(n)] = 1                      # a ring: the root reaches all
        if trial % 3 == 0:
            A[0] = 0                                                     # a true leader
        dense = topology_report(A, 1)
        sparse = sparse_report(n, np.argwhere(A), 1)
        for key in ("n_agents", "root", "undirected", "reaches_all", "fixed_root_resilience", "link_resilience"):
            assert sparse[key] == dense[key], (trial, key)

        def verdicts(r):                 # a minimum cut is not unique: compare its size
            return [(v["n"], v["holds"], v["cut_condition"], len(v["violating_cut"] or [])) for v in r["theorem2"]]
        assert verdicts(sparse) == verdicts(dense)
        assert len(sparse["min_cut"]) == len(dense["min_cut"])
        assert sparse["certificate_checked"] and sparse["step_bound_gershgorin"] == dense["step_bound_gershgorin"]
        if sparse["any_root_resilience"] is not None:
            assert sparse["any_root_resilience"] == dense["any_root_resilience"]
            decided += 1
        else:
            lo, hi = sparse["any_root_bounds"]
            assert lo <= dense["any_root_resilience"] <= hi
    assert decided >= 8


def test_the_cli_reports_a_large_edge_list(tmp_path, capsys):
    from reformation.cli.main import main

    g = sparse_graph(5000, 3, 4)
    path = tmp_path / "swarm.edges"
    path.write_text("".join(f"{u + 1} {v + 1}\n" for u, v in zip(g.tail.tolist(), g.head.tolist())))
    assert main(["topology", str(path)]) == 0
    out = capsys.readouterr().out
    k = scipy_loop(5000, g.tail, g.head, 0)
    assert f"fixed-root resilience : {k - 1}  (after any" in out
    assert "arc-disjoint walk" in out and "checked: yes" in out


def test_a_sparse_report_of_an_unreached_agent_has_no_stable_step():
    """The dense report's convention: an agent the root never drives leaves a mode that does not decay."""
    from reformation.topology.formats import Graph
    from reformation.topology.report import graph_report

    path = [(i, i + 1) for i in range(68)] + [(i + 1, i) for i in range(68)]       # agents 1..69, agent 70 alone
    r = graph_report(Graph(70, np.array(path)), 1)
    assert r["reaches_all"] is False and r["step_bound_spectral"] == 0.0
    assert any("no positive gain*dt" in w for w in r["warnings"])
