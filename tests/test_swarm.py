"""Large swarms: the lattice workload, the sparse graph input, and tree == dense end to end."""

import numpy as np
import pytest

from reformation.episodes import Randomization, simulate_episodes
from reformation.formation import consensus_operator, formation_velocity
from reformation.scenario import InputError, with_overrides
from reformation.simulate import build_model, simulate
from reformation.swarm import lattice_swarm
from reformation.topology.links import arc_lengths, link_pairs, links_down


def test_lattice_swarm_by_hand():
    s = lattice_swarm(4, 1, seed=3)
    # 2 x 2 lattice, links right, up, diagonal: 0-1, 0-2, 0-3, 1-3, 2-3; leader = agent 0
    # (nearest the centre, first on ties) listens to nobody: 10 arcs minus the 3 into agent 0
    assert s.agents.leader == 1
    arcs = {tuple(a) for a in s.formation.arcs}
    assert arcs == {(2, 1), (3, 1), (4, 1), (4, 2), (2, 4), (4, 3), (3, 4)}
    assert s.topology.comm_range == pytest.approx(3.2)


def test_about_three_links_per_agent():
    s = lattice_swarm(400, 0)
    pairs, _ = link_pairs(s.formation.arc_array())
    assert 2.7 < len(pairs) / 400 < 3.0        # 3 per agent minus the lattice border


def test_arcs_input_equals_the_adjacency_input():
    s = lattice_swarm(25, 3, duration=4.0)
    a = with_overrides(s, {"formation.arcs": [], "formation.adjacency": s.formation.matrix.tolist()})
    assert np.array_equal(a.formation.arc_array(), s.formation.arc_array())
    assert simulate(a, record=False).metrics == simulate(s, record=False).metrics


@pytest.mark.parametrize("bad,message", [
    ([[1, 1]], "formation.arcs must have no self-loop [i, i]; got [1, 1]"),
    ([[1, 2], [1, 2]], "formation.arcs must list each arc once; got [1, 2] more than once"),
    ([[0, 2]], "formation.arcs entries must be agent numbers >= 1 (numbered from 1); got (0.0, 2.0)"),
    ([[1, 2, 3]], "formation.arcs must be a list of [receiver, sender] pairs; got [[1, 2, 3]]"),
])
def test_bad_arcs_get_one_line_errors(bad, message):
    s = lattice_swarm(4, 0)
    with pytest.raises(InputError) as err:
        with_overrides(s, {"formation.arcs": bad})
    assert str(err.value) == message


def test_arcs_out_of_range_and_both_forms():
    s = lattice_swarm(4, 0)
    with pytest.raises(InputError, match=r"^formation.arcs entries must be agent numbers between 1 and 4; got 9$"):
        with_overrides(s, {"formation.arcs": [[2, 1], [9, 1]]})
    with pytest.raises(InputError, match=r"^formation must give either adjacency or arcs, not both; got both$"):
        with_overrides(s, {"formation.adjacency": s.formation.matrix.tolist()})


def test_large_swarm_checks_are_sparse():
    s = lattice_swarm(1100, 0)                        # above DENSE_CHECK_MAX_AGENTS
    cut = [a for a in s.formation.arcs if a[0] != 1100]   # nobody sends to agent 1100
    with pytest.raises(InputError, match=r"no path to 1 agents, first \[1100\]"):
        with_overrides(s, {"formation.arcs": cut})
    # in-degree 6 (interior lattice agents): Gershgorin needs gain * dt < 1/6
    with pytest.raises(InputError, match=r"Gershgorin bound 1 / max in-degree"):
        with_overrides(s, {"formation.gain": 4.0})
    with_overrides(s, {"formation.gain": 3.3})        # 3.3 * 0.05 = 0.165 < 1/6


@pytest.mark.parametrize("law", ["paper", "corrected", "apf", "cbf", "orca"])
def test_tree_equals_dense_end_to_end(law):
    """A 60-agent swarm crossed by 15 obstacles, with noise, missed samples and three
    randomised episodes: the KD-tree paths give bit-identical metrics and trajectories."""
    s = lattice_swarm(60, 15, seed=2, duration=6.0, law=law, obstacle_speed=(0.3, 0.8),
                      extra={"sensing": {"noise_std": 0.02}, "faults": {"missed_sample_probability": 0.2},
                             "agents": {"collision_radius": 1.3}})   # large, so agent contacts occur
    runs = {}
    for mode in ("dense", "tree"):
        runs[mode] = simulate_episodes(with_overrides(s, {"simulation.neighbor_search": mode}), 3,
                                       randomization=Randomization(position_std=0.3, obstacle_position_std=0.5),
                                       record=True)
    assert not runs["dense"].model.pair_sensing and runs["tree"].model.pair_sensing
    d, t = runs["dense"], runs["tree"]
    np.testing.assert_array_equal(d.trajectory["positions"], t.trajectory["positions"])
    assert d.episode_metrics == t.episode_metrics
    m = d.episode_metrics
    if law == "paper":   # the comparison covers contacts of both kinds
        assert sum(x["collisions"] for x in m) > 0
        assert sum(x["agent_collisions"] for x in m) > 0


def test_sparse_consensus_operator_equals_arc_sums():
    rng = np.random.default_rng(0)
    s = lattice_swarm(200, 0)
    arcs = s.formation.arc_array()
    p = rng.normal(0, 3, (3, 200, 2))
    off = np.asarray(s.agents.offsets)
    active = rng.random((3, len(arcs))) < 0.9
    ref = formation_velocity(p, off, arcs, active, gain=0.7)
    fast = formation_velocity(p, off, arcs, active, gain=0.7, operator=consensus_operator(arcs, 200))
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-11)
    all_up = np.ones_like(active)
    np.testing.assert_allclose(formation_velocity(p, off, arcs, all_up, gain=0.7, operator=consensus_operator(arcs, 200)),
                               formation_velocity(p, off, arcs, all_up, gain=0.7), rtol=0, atol=1e-11)


def test_link_lengths_per_pair_equal_per_arc_and_links_down_by_hand():
    rng = np.random.default_rng(1)
    arcs = lattice_swarm(50, 0).formation.arc_array()
    pairs, link_of_arc = link_pairs(arcs)
    p = rng.normal(0, 3, (2, 50, 2))
    np.testing.assert_array_equal(arc_lengths(p, arcs, pairs=pairs, link_of_arc=link_of_arc), arc_lengths(p, arcs))
    up = np.ones((2, len(arcs)), bool)
    up[1, 5] = False
    down = links_down(up, link_of_arc, len(pairs))
    assert not down[0].any() and np.flatnonzero(down[1]).tolist() == [link_of_arc[5]]


def test_model_builds_no_dense_matrix_for_a_large_swarm():
    model = build_model(lattice_swarm(5000, 10))
    assert model.in_A is None and model.consensus is not None and model.pair_sensing
