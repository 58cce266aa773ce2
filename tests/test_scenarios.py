"""Regression tests of the three paper scenarios (Section V).

The qualitative assertions are what the paper reports (Figs. 5, 6, 8); the numbers are
what `reformation run` gave for the built-in scenarios on 2026-12-14 (reformation 0.1.0,
NumPy 2.4): recorded from the model, not tuned toward the paper.
"""

import math

import numpy as np
import pytest

from reformation.config.scenario import load_scenario
from reformation.sim import simulate
from reformation.core.links import dense_adjacency


@pytest.fixture(scope="module")
def runs():
    return {name: simulate(load_scenario(name)) for name in ("paper-linear", "paper-circular", "paper-broken")}


@pytest.fixture(scope="module")
def runs_without_avoidance():
    return {name: simulate(load_scenario(name, law="none"), record=False).metrics
            for name in ("paper-linear", "paper-circular")}


@pytest.mark.parametrize("name", ["paper-linear", "paper-circular"])
def test_recoverable_scenarios_match_the_paper(runs, runs_without_avoidance, name):
    m = runs[name].metrics
    assert sum(m["avoidance_active_steps"]) > 0                     # avoidance triggers
    assert m["links_broken"] >= 1                                    # a link of A breaks ...
    assert runs_without_avoidance[name]["links_broken"] == 0         # ... because of the avoidance
    assert m["links_recovered"] == m["links_broken"]                 # every link recovers
    assert m["links_down_at_end"] == 0 and m["extra_links"] == 0
    assert m["final_formation_error"] < 0.01
    assert m["formation_restored"]


def test_paper_linear_recorded(runs):
    m = runs["paper-linear"].metrics
    # The paper (Fig. 5(b)) shows links 4-2 and 4-1 breaking; the model breaks 1-4 only
    # (two arcs), once, and agents 1 and 4 are the ones that avoid.
    broken = {k for k, v in m["link_events"].items() if v["breaks"]}
    assert broken == {"1-4"}
    assert m["link_events"]["1-4"]["arc_breaks"] == 2
    assert [n > 0 for n in m["avoidance_active_steps"]] == [True, False, False, True, False]
    assert m["collisions"] == 0
    # Recorded numbers (they guard against change: 0.21572 m to rounding, 2 arcs, 13.2 s, 10.1 s = frame 202) ...
    assert m["min_clearance"] == pytest.approx(0.21572181836329132, abs=1e-12)
    assert m["max_simultaneous_outage"] == 2
    assert m["recovery_time"] == pytest.approx(13.2, abs=1e-9)
    assert m["settle_time"] == pytest.approx(10.1, abs=1e-9)
    # ... each cross-checked here from the recorded trajectory, by the definitions of docs/metrics.md
    tr, tol = runs["paper-linear"].trajectory, runs["paper-linear"].scenario.metrics.settle_tolerance
    t, up, emax = tr["t"], tr["up"][:, 0], tr["error"][:, 0].max(axis=1)
    k_s = next(k for k in range(len(t)) if emax[k] <= tol and up[k].all())
    assert m["settle_time"] == t[k_s]
    down = (~up).sum(axis=1)
    assert m["max_simultaneous_outage"] == down[k_s + 1:].max()
    k_break = next(k for k in range(k_s + 1, len(t)) if (up[k - 1] & ~up[k]).any())
    k_up = next(k for k in range(len(t)) if up[k:].all())
    assert m["recovery_time"] == t[k_up] - t[k_break]
    pos, obs = tr["positions"][:, 0], tr["obstacles"][:, 0]
    assert m["min_clearance"] == pytest.approx(np.linalg.norm(pos[:, :, None] - obs[:, None], axis=-1).min(), rel=1e-15)


def _hand_min_centre_distance_without_avoidance():
    """paper-linear with law "none", by hand from the scenario file's numbers: no link leaves
    R_c = 3 m without avoidance (asserted above: links_broken == 0), so every step is eq. (2)
    over A for the followers and the leader's drive v_ref + 1 * (p_ref - p) (tracking gain 1),
    p_ref moving from the leader's start at 0.1 sqrt(2) m/s toward (6, 6) from t = 30 s; Euler
    steps of 0.05 s to 150 s; the obstacle at (5, 7) + t (-0.1, -0.1). Plain floats, no
    reformation code."""
    x = [[1.0, -2.0], [-2.0, 1.0], [1.0, 1.0], [-2.0, -1.0], [-1.0, -1.0]]
    h = [[-1.5, 1.2], [-3.0, 1.2], [-1.5, -1.2], [-3.0, -1.2], [0.0, 0.0]]
    A = [[0, 1, 1, 1, 1], [1, 0, 0, 1, 0], [1, 0, 0, 1, 1], [1, 1, 1, 0, 0], [0, 0, 0, 0, 0]]
    lead, dt, steps = 4, 0.05, 3000
    start, speed = list(x[lead]), math.hypot(0.1, 0.1)
    length = math.hypot(6.0 - start[0], 6.0 - start[1])
    d = [(6.0 - start[0]) / length, (6.0 - start[1]) / length]
    best = math.inf
    for k in range(steps + 1):
        t = k * dt
        o = [5.0 - 0.1 * t, 7.0 - 0.1 * t]
        best = min(best, min(math.hypot(p[0] - o[0], p[1] - o[1]) for p in x))
        if k == steps:
            break
        s = min(speed * max(t - 30.0, 0.0), length)
        p_ref = [start[0] + s * d[0], start[1] + s * d[1]]
        v_ref = [speed * d[0], speed * d[1]] if t >= 30.0 and s < length else [0.0, 0.0]
        u = [[sum(A[i][j] * ((x[j][c] - h[j][c]) - (x[i][c] - h[i][c])) for j in range(5)) for c in range(2)]
             for i in range(5)]
        u[lead] = [u[lead][c] + v_ref[c] + (p_ref[c] - x[lead][c]) for c in range(2)]
        x = [[x[i][c] + dt * u[i][c] for c in range(2)] for i in range(5)]
    return best


def test_paper_linear_without_avoidance_collides(runs_without_avoidance):
    # With law "none" agent 4 passes through the obstacle: closest 0.141 m < 0.2 m radius.
    m = runs_without_avoidance["paper-linear"]
    assert m["collisions"] == 1
    # against the hand loop, to rounding (its sums run in another order: 5e-13 m apart here)
    assert m["min_clearance"] == pytest.approx(_hand_min_centre_distance_without_avoidance(), abs=1e-11)


def test_paper_circular_recorded(runs):
    m = runs["paper-circular"].metrics
    broken = {k for k, v in m["link_events"].items() if v["breaks"]}
    assert broken == {"1-4"}
    # The leader (agent 5) and agent 3 meet the circle and avoid.
    assert [n > 0 for n in m["avoidance_active_steps"]] == [False, False, True, False, True]
    assert m["collisions"] == 0
    # Recorded (guards against change only: the avoiding run has no hand reference; the compiled
    # engine reproduces it independently, tests/sim/test_compiled.py) to rounding, and
    # cross-checked against the recorded trajectory by the definition of docs/metrics.md.
    assert m["min_clearance"] == pytest.approx(0.7838087340947508, abs=1e-12)
    tr = runs["paper-circular"].trajectory
    pos, obs = tr["positions"][:, 0], tr["obstacles"][:, 0]
    assert m["min_clearance"] == np.linalg.norm(pos[:, :, None] - obs[:, None], axis=-1).min()


def test_paper_circular_head_on_heading_collides():
    # The heading (1, 1) to (10, 10) (docs/paper.md): the circle meets the leader and
    # agent 3 head-on, the paper law lets it through and no link breaks.
    s = load_scenario("paper-circular", {"leader.goal": [10.0, 10.0], "leader.velocity": [0.1, 0.1]})
    m = simulate(s, record=False).metrics
    assert m["collisions"] >= 1
    assert m["min_clearance"] < 0.2
    assert m["links_broken"] == 0


def test_paper_broken_matches_the_paper(runs):
    r = runs["paper-broken"]
    m = r.metrics
    assert m["max_simultaneous_outage"] == 3                          # three arcs break
    assert m["arcs_down_at_end"] == 3 and m["links_down_at_end"] == 2
    assert not m["formation_restored"]
    assert m["final_formation_error"] > 1.0
    # Agents 1 and 2 (indices 0, 1) are cut off from the leader at the end.
    import networkx as nx
    A_end = dense_adjacency(r.trajectory["up"][-1], r.trajectory["arcs"], 5)[0]
    g = nx.DiGraph([(j, i) for i, j in zip(*np.nonzero(A_end))])
    g.add_nodes_from(range(5))
    reached = nx.descendants(g, 4)
    assert {0, 1}.isdisjoint(reached)
    # Recorded: so are agents 3 and 4 (arc 5 -> 3 broke too), which the paper does not report.
    assert reached == set()
    assert {k for k, v in m["link_events"].items() if v["down_at_end"]} == {"1-4", "3-5"}


@pytest.mark.parametrize("name", ["paper-linear", "paper-circular", "paper-broken"])
def test_links_never_outside_A(runs, name):
    r = runs[name]
    A = r.scenario.formation.matrix
    dense = dense_adjacency(r.trajectory["up"].reshape(-1, r.trajectory["up"].shape[-1]), r.trajectory["arcs"], A.shape[0])
    assert np.all(dense <= A[None])
    assert r.metrics["extra_links"] == 0


@pytest.mark.parametrize("name", ["paper-linear", "paper-broken"])
def test_rerun_is_bit_identical(runs, name):
    again = simulate(load_scenario(name), record=False).metrics
    assert again == runs[name].metrics
