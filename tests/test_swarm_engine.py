"""The swarm engine (reformation.sim.swarm, reformation.sim._swarm_kernel) against the NumPy
tree path and the dense reference: positions step by step, every metric of whole runs, the
kernels' proximity searches at their boundaries, and the dispatch."""

from __future__ import annotations

import numpy as np
import pytest

from reformation.config.scenario import with_overrides
from reformation.core.links import init_links, update_links
from reformation.core.spatial import (
    nearest_distance_dense,
    pairs_within_dense,
    self_pairs_within_dense,
)
from reformation.sim import _swarm_kernel as K
from reformation.sim import build_model, initial_state, simulate, step
from reformation.sim.swarm import SwarmEpisode
from reformation.studies.swarm import lattice_swarm

TREE = {"simulation.backend": "numpy", "simulation.neighbor_search": "tree"}
DENSE = {"simulation.backend": "numpy", "simulation.neighbor_search": "dense"}


def _same_tables(a, b):
    """Every row and array equal: discrete ones exactly, real ones to rounding (1e-12)."""
    assert a.rows.keys() == b.rows.keys() and a.arrays.keys() == b.arrays.keys()
    for name in (*a.rows, *a.arrays):
        x = a.rows[name] if name in a.rows else a.arrays[name]
        y = b.rows[name] if name in b.rows else b.arrays[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def _positions_agree(scenario, steps, tol=1e-12, metrics=True):
    """The swarm engine's positions against the NumPy tree path's, step by step (``metrics``:
    the swarm engine's step with its metrics fused in, or its plain step); returns the
    largest difference and the number of steps at which some agent was pushed."""
    ref = with_overrides(scenario, TREE)
    model = build_model(ref, 1)
    state = initial_state(model)
    run = SwarmEpisode(build_model(scenario, 1), state.positions[0], metrics=metrics)
    rng = np.random.default_rng(0)
    worst, pushed = 0.0, 0
    for _ in range(steps):
        state, _ = step(state, model, rng)
        run.step()
        pushed += bool(np.any(run.u_obs != 0.0))
        if not metrics:                                   # the applied velocity, as the step reports it
            assert np.array_equal(run.velocity, run.nominal + run.u_obs)
        worst = max(worst, float(np.abs(run.p - state.positions[0]).max()))
        assert worst <= tol, (run.k, worst)
    return worst, pushed


# --- whole runs ----------------------------------------------------------------------------------


@pytest.mark.parametrize("n, m, seed, extra", [
    (180, 40, 1, None),
    (200, 30, 2, {"avoidance": {"law": "corrected"}, "topology": {"hysteresis": 0.3, "dwell_time": 0.2}}),
    (150, 30, 3, {"sensing": {"mode": "oracle"}}),
])
def test_swarm_engine_equals_the_tree_path(n, m, seed, extra):
    s = lattice_swarm(n, m, seed=seed, duration=3.0, obstacle_speed=(1.0, 3.0), extra=extra)
    got, ref = simulate(s, record=False), simulate(with_overrides(s, TREE), record=False)
    assert got.engine == "swarm" and ref.engine == "numpy"
    _same_tables(got.table, ref.table)
    r = got.table.rows
    assert r["collisions"][0] > 0 and got.table.arrays["avoidance_active_steps"].sum() > 0      # not vacuous


def test_stalled_agents_count_the_same_in_both_engines():
    """deadlocked_agents (an agent farther than deadlock_distance from its reference that
    gets no deadlock_progress closer for deadlock_time) on runs short enough to see it: a
    stall of 0.5 s, 0.1 m away, 0.01 m of progress; the obstacles push some agents off."""
    s = lattice_swarm(150, 30, seed=3, duration=3.0, obstacle_speed=(1.0, 3.0),
                      extra={"metrics": {"deadlock_time": 0.5, "deadlock_distance": 0.1, "deadlock_progress": 0.01}})
    got, ref = simulate(s, record=False), simulate(with_overrides(s, TREE), record=False)
    assert got.engine == "swarm"
    _same_tables(got.table, ref.table)
    assert 0 < got.table.rows["deadlocked_agents"][0] < 150                                 # not vacuous


def test_agent_contacts_and_link_breaks_count_the_same_in_both_engines():
    """Agent-agent contacts that last (a collision radius of 2.05 m on a lattice of 2 m: every
    lattice neighbour in contact from the start, each contact counted once at its onset) and
    links that break and come back after settling (R_c = 2.95 m, just above the diagonals'
    2.83 m, so the obstacles' pushes stretch some beyond it)."""
    s = lattice_swarm(150, 30, seed=3, duration=3.0, obstacle_speed=(1.0, 3.0),
                      extra={"agents": {"collision_radius": 2.05}, "topology": {"comm_range": 2.95}})
    got, ref = simulate(s, record=False), simulate(with_overrides(s, TREE), record=False)
    assert got.engine == "swarm"
    _same_tables(got.table, ref.table)
    a = got.table.arrays
    assert got.table.rows["agent_collisions"][0] > 0                                         # not vacuous
    assert a["link_events/arc_breaks"].sum() > 0 and a["link_events/arc_recoveries"].sum() > 0


def test_the_rebuild_rules_moves_by_hand():
    """displacement: the largest and second largest move, displacements: the largest move
    against one reference and the two largest against another (the lists' rebuild rules), on
    moves worked out by hand, one across the origin (-0.5 to 0.5: 1, where a + ref would be 0)."""
    a = np.array([[1.0, 2.0], [0.5, -3.0], [4.0, 4.0], [0.5, 0.0]])
    ref = np.array([[0.0, 0.0], [1.5, -3.0], [4.0, 1.0], [-0.5, 0.0]])      # moves sqrt(5), 1, 3, 1
    assert K.displacement(a, ref) == (3.0, np.sqrt(5.0))
    ref2 = a - [[0.0, 0.0], [0.0, 0.0], [0.0, 0.5], [-1.5, 2.0]]           # moves 0, 0, 0.5, 2.5
    assert K.displacements(a, ref, ref2) == (3.0, 2.5, 0.5)
    across = np.array([[0.5, 0.0], [0.0, 0.25]])
    assert K.displacement(across, -across) == (1.0, 0.5)


def test_swarm_engine_equals_the_dense_reference_and_a_batch():
    s = lattice_swarm(120, 20, seed=5, duration=3.0, obstacle_speed=(1.0, 3.0))
    got = simulate(s, record=False, batch=2)
    assert got.engine == "swarm"
    _same_tables(got.table, simulate(with_overrides(s, DENSE), record=False, batch=2).table)


def test_positions_within_1e_12_over_many_steps():
    s = lattice_swarm(120, 30, seed=6, duration=20.0, obstacle_speed=(0.5, 2.0))
    _positions_agree(s, 200)


def test_the_step_without_metrics_moves_the_agents_as_the_tree_path():
    """SwarmEpisode(metrics=False), the step the benchmarks time (its own Euler step instead of
    the one fused into the metrics), moves every agent as the NumPy tree path does and reports
    the velocity it applied, on a run where the obstacles push."""
    s = lattice_swarm(120, 30, seed=6, duration=20.0, obstacle_speed=(0.5, 2.0))
    _, pushed = _positions_agree(s, 60, metrics=False)
    assert pushed > 0                                                       # the pushes are in the step


def test_arc_changes_by_hand():
    """(arcs down, arcs that differ from prev_up), counted by hand; with every arc changed at
    once (a link of two arcs that breaks)."""
    up = np.array([True, False, True, False])
    assert K.arc_changes(up, np.array([True, True, False, False])) == (2, 2)
    assert K.arc_changes(np.array([False, False]), np.array([True, True])) == (2, 2)
    assert K.arc_changes(np.array([True, True]), np.array([True, True])) == (0, 0)


def test_exactly_at_comm_range_and_detection_radius():
    """Links exactly R_c long (the lattice's diagonals, sqrt(8) m) and an obstacle circling an agent at exactly
    the detection radius: in or out decided by the last bit, identically."""
    agent = 5 * 12 + 5                          # lattice 12 x 12, spacing 2: agent at (10, 10)
    obstacles = [{"motion": "circular", "center": [10.0, 10.0], "radius": 1.0, "angular_velocity": 0.7,
                  "collision_radius": 0.2},
                 {"motion": "linear", "position": [11.0, 10.0], "velocity": [0.0, 0.05], "collision_radius": 0.2}]
    s = lattice_swarm(144, 0, duration=4.0, extra={"topology": {"comm_range": float(np.sqrt(8.0))}, "obstacles": obstacles,
                                                   "leader": {"velocity": [0.0, 0.0]}})
    assert np.hypot(*(np.asarray(s.agents.positions[agent]) - [11.0, 10.0])) == 1.0
    q = np.asarray(s.agents.positions, float)
    assert np.hypot(*(q[13] - q[0])) == s.topology.comm_range                  # a diagonal link at R_c
    _positions_agree(s, 80)
    _same_tables(simulate(s, record=False).table, simulate(with_overrides(s, TREE), record=False).table)


def test_obstacles_leaving_and_entering_the_grid():
    """Fast obstacles from far outside the lattice across it and far away again (the lists are
    rebuilt around a bounding box that keeps changing; most cells empty)."""
    obstacles = [{"motion": "linear", "position": [-60.0 - 7 * k, 3.0 + 4 * k], "velocity": [12.0, 0.5 * k - 1],
                  "collision_radius": 0.3} for k in range(8)]
    s = lattice_swarm(200, 0, duration=8.0, extra={"obstacles": obstacles})
    _same_tables(simulate(s, record=False).table, simulate(with_overrides(s, TREE), record=False).table)


# --- the kernels at their boundaries ----------------------------------------------------------


def test_grid_searches_equal_the_dense_references():
    rng = np.random.default_rng(7)
    for trial in range(20):
        n, m = int(rng.integers(2, 300)), int(rng.integers(1, 60))
        p = rng.uniform(-20, 20, (n, 2))
        o = np.concatenate([rng.uniform(-25, 25, (m, 2)), rng.uniform(-1e4, 1e4, (2, 2))])   # two far outside
        o[0] = p[0] + [1.0, 0.0]                                      # exactly at the detection radius
        p[1] = p[0] + [0.0, 2.5]                                      # an agent pair exactly 2.5 apart
        start, members = K.obstacle_lists(p, o, 1.0, 1.0, float(rng.uniform(0.5, 30)))
        own = np.repeat(np.arange(n), np.diff(start))
        near = np.full(n, np.inf)
        d = o[members] - p[own]
        np.minimum.at(near, own, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))
        np.testing.assert_array_equal(near, nearest_distance_dense(p[None], o[None])[0])
        ref = pairs_within_dense(p[None], o[None], 1.0)
        key, *_ = K.sample(p, o, start, members, 1.0, 0.0, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0),
                           np.zeros((0, 2)), np.zeros(0, np.int8))
        np.testing.assert_array_equal(key, ref.i * len(o) + ref.j)
        assert 0 * len(o) + 0 in key                                  # the pair at exactly R is in
        pi, pj = K.agent_pairs(p, 2.5)
        ref = self_pairs_within_dense(p[None], 2.5)
        np.testing.assert_array_equal(pi, ref.i)
        np.testing.assert_array_equal(pj, ref.j)
        assert K.nearest_separation(p, 1.0) == ref.distance.min(initial=np.inf) or K.nearest_separation(p, 1.0) == \
            self_pairs_within_dense(p[None], 1e9).distance.min()


def test_neighbour_lists_stay_exact_while_the_moves_stay_within_the_skin():
    """The lists' promise at its edge: after moves that the rebuild rule accepts (largest agent
    move plus largest obstacle move at most the skin; the two largest agent moves at most twice
    the skin), the nearest obstacle, the pairs in range and the agent pairs are those of the
    dense references. The worst case by hand: the listed nearest obstacle recedes while one just
    outside ``nearest + 2 skin`` closes in."""
    skin, n = 1.0, 6.0
    p0, o0 = np.array([[0.0, 0.0], [50.0, 50.0]]), np.array([[n, 0.0], [-(n + 1.9 * skin), 0.0], [60.0, 50.0]])
    start, members = K.obstacle_lists(p0, o0, 1.0, skin, 5.0)
    p1, o1 = p0 - [[0.5 * skin, 0.0], [0.0, 0.0]], o0 + [[0.5 * skin, 0.0], [0.5 * skin, 0.0], [0.0, 0.0]]
    own = np.repeat(np.arange(2), np.diff(start))
    d = o1[members] - p1[own]
    near = np.full(2, np.inf)
    np.minimum.at(near, own, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))
    np.testing.assert_array_equal(near, nearest_distance_dense(p1[None], o1[None])[0])
    assert near[0] == n + 0.9 * skin                                  # the obstacle that closed in
    rng = np.random.default_rng(9)
    for trial in range(30):
        N, M = int(rng.integers(5, 200)), int(rng.integers(1, 40))
        p, o = rng.uniform(-15, 15, (N, 2)), rng.uniform(-15, 15, (M, 2))
        start, members = K.obstacle_lists(p, o, 1.0, skin, float(rng.uniform(1, 10)))
        share = rng.uniform()
        step_p, step_o = rng.normal(size=(N, 2)), rng.normal(size=(M, 2))
        p1 = p + step_p / np.hypot(*step_p.T)[:, None] * share * skin * (1 - 1e-9) * rng.uniform(size=(N, 1)) ** 0.2
        o1 = o + step_o / np.hypot(*step_o.T)[:, None] * (1 - share) * skin * (1 - 1e-9) * rng.uniform(size=(M, 1)) ** 0.2
        own = np.repeat(np.arange(N), np.diff(start))
        d = o1[members] - p1[own]
        near = np.full(N, np.inf)
        np.minimum.at(near, own, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))
        np.testing.assert_array_equal(near, nearest_distance_dense(p1[None], o1[None])[0])
        key, *_ = K.sample(p1, o1, start, members, 1.0, 0.0, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0),
                           np.zeros((0, 2)), np.zeros(0, np.int8))
        ref = pairs_within_dense(p1[None], o1[None], 1.0)
        np.testing.assert_array_equal(key, ref.i * M + ref.j)
        r, pair_skin = 1.5, 0.5                                       # agent pairs: two moves of at most the skin
        pi, pj = K.agent_pairs(p, K.inflated(r + 2 * pair_skin))
        q = p + step_p / np.hypot(*step_p.T)[:, None] * pair_skin * (1 - 1e-9)
        d = q[pj] - q[pi]
        d = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        ref = self_pairs_within_dense(q[None], r)
        keep = d <= r
        np.testing.assert_array_equal(pi[keep], ref.i)
        np.testing.assert_array_equal(pj[keep], ref.j)


def test_links_kernel_equals_update_links_at_the_range():
    """The lattice's diagonals exactly at R_c = sqrt(8) m on unperturbed steps, around it on others."""
    rng = np.random.default_rng(8)
    s = lattice_swarm(100, 0)
    model = build_model(s, 1)
    p = np.asarray(s.agents.positions, float)
    rc = float(np.sqrt(8.0))
    for hysteresis, dwell in ((0.0, 0), (0.05, 0), (0.05, 2)):
        ref = init_links(p[None], model.arcs, comm_range=rc)
        up, streak = ref.up[0].copy(), ref.streak[0].copy()
        length = np.empty(len(model.link_pairs))
        seen_down = seen_restored = False
        for _ in range(40):
            q = p if rng.random() < 0.4 else p + rng.normal(0, 0.05, p.shape)
            before = up.copy()
            ref = update_links(ref, q[None], model.arcs, comm_range=rc, hysteresis=hysteresis, dwell_steps=dwell,
                               pairs=model.link_pairs, link_of_arc=model.link_of_arc)
            K.links(q, model.link_pairs, model.link_of_arc, rc, hysteresis, dwell, hysteresis == 0 and dwell == 0,
                    up, streak, length)
            np.testing.assert_array_equal(up, ref.up[0])
            np.testing.assert_array_equal(streak, ref.streak[0])
            seen_down |= bool((before & ~up).any())
            seen_restored |= bool((~before & up).any())
        assert seen_down and seen_restored


# --- the dispatch ----------------------------------------------------------------------------------


def test_which_engine_runs_a_large_swarm():
    s = lattice_swarm(100, 5, duration=0.5)
    assert simulate(s, record=False).engine == "swarm"
    r = simulate(s, record=True)
    assert r.engine == "numpy" and "trajectory" in r.engine_note
    noisy = simulate(lattice_swarm(100, 5, duration=0.5, extra={"sensing": {"noise_std": 0.01}}), record=False)
    assert noisy.engine == "numpy" and "noise" in noisy.engine_note
    assert simulate(with_overrides(s, TREE), record=False).engine == "numpy"
    assert simulate(with_overrides(s, {"simulation.neighbor_search": "dense"}), record=False).engine == "numpy"
    assert simulate(with_overrides(s, {"simulation.backend": "compiled"}), record=False).engine == "swarm"
