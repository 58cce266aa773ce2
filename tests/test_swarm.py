"""Large swarms: the lattice workload, the sparse graph input, and tree == dense end to end."""

import numpy as np
import pytest

from reformation.studies.episodes import Randomization, simulate_episodes
from reformation.core.formation import consensus_operator, formation_velocity
from reformation.config.scenario import InputError, with_overrides
from reformation.sim import build_model, simulate
from reformation.studies.swarm import lattice_swarm
from reformation.core.links import arc_lengths, link_pairs, links_down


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
    a = with_overrides(s, {"formation.arcs": [], "formation.adjacency": s.adjacency_matrix().tolist()})
    assert np.array_equal(a.formation.arc_array(), s.formation.arc_array())
    assert simulate(a, record=False).metrics == simulate(s, record=False).metrics


@pytest.mark.parametrize("bad,message", [
    ([[1, 1]], "formation.arcs must have no self-loop [i, i]; got [1, 1]"),
    ([[1, 2], [1, 2]], "formation.arcs must list each arc once; got [1, 2] more than once"),
    ([[0, 2]], "formation.arcs entries must be agent numbers >= 1 (numbered from 1) and at most 2^53; got [0, 2]"),
    ([[1, 2, 3]], "formation.arcs must be a list of [receiver, sender] pairs; got [[1, 2, 3]]"),
    ([[1, 2, 3, 4]], "formation.arcs must be a list of [receiver, sender] pairs; got [[1, 2, 3, 4]]"),
    ([[1, 2], [3]], "formation.arcs must be a list of [receiver, sender] pairs; got [[1, 2], [3]]"),
    ([[1.5, 2]], "formation.arcs entries must be agent numbers >= 1 (numbered from 1) and at most 2^53; got [1.5, 2]"),
    ([["a", 2]], "formation.arcs must be a list of [receiver, sender] pairs; got [['a', 2]]"),
    ("12", "formation.arcs must be a list of [receiver, sender] pairs; got '12'"),
])
def test_bad_arcs_get_one_line_errors(bad, message):
    s = lattice_swarm(4, 0)
    with pytest.raises(InputError) as err:
        with_overrides(s, {"formation.arcs": bad})
    assert str(err.value) == message


def test_arcs_that_leave_agents_unreached_are_rejected_with_the_field_given():
    """Found by review: the check used a matrix sized by the largest agent in the arcs."""
    s = lattice_swarm(9, 0)
    cut = with_overrides(s, {"agents.leader": 1, "formation.arcs": [[2, 1], [3, 2]]})   # the fields are fine
    with pytest.raises(InputError, match=r"^formation.arcs must let the leader \(agent 1\) reach every agent along "
                                         r"arcs of A; got no path to agents \[4, 5, 6, 7, 8, 9\]$"):
        build_model(cut)
    assert s.adjacency_matrix().shape == (9, 9)
    with pytest.raises(ValueError, match="use Scenario.adjacency_matrix"):
        s.formation.matrix


@pytest.mark.parametrize("bad,message", [
    ([[True, 2]], "formation.arcs must be a list of [receiver, sender] pairs; got [[True, 2]]"),
    ([["2", "1"]], "formation.arcs must be a list of [receiver, sender] pairs; got [['2', '1']]"),
    ([[2, 1e19]], "formation.arcs entries must be agent numbers >= 1 (numbered from 1) and at most 2^53; got [2, 1e+19]"),
])
def test_arcs_reject_booleans_strings_and_huge_numbers(bad, message):
    with pytest.raises(InputError) as err:
        with_overrides(lattice_swarm(4, 0), {"formation.arcs": bad})
    assert str(err.value) == message


def test_lattice_swarm_takes_lists_of_tables_and_checks_the_seed():
    s = lattice_swarm(9, 1, extra={"intruders": [{"motion": "static", "position": [1.0, 1.0]}]})
    assert len(s.intruders) == 1
    with pytest.raises(InputError, match=r"^seed must be an integer >= 0; got -1$"):
        lattice_swarm(9, 1, seed=-1)


def test_arcs_out_of_range_and_both_forms():
    s = lattice_swarm(4, 0)
    with pytest.raises(InputError, match=r"^formation.arcs entries must be agent numbers between 1 and 4; got 9$"):
        with_overrides(s, {"formation.arcs": [[2, 1], [9, 1]]})
    with pytest.raises(InputError, match=r"^formation must give either adjacency or arcs, not both; got both \(set the other to \[\] when overriding\)$"):
        with_overrides(s, {"formation.adjacency": s.adjacency_matrix().tolist()})


def test_large_swarm_checks_are_sparse():
    s = lattice_swarm(1100, 0)                        # above DENSE_CHECK_MAX_AGENTS
    cut = [a for a in s.formation.arcs if a[0] != 1100]   # nobody sends to agent 1100
    with pytest.raises(InputError, match=r"no path to 1 agents, first \[1100\]"):
        build_model(with_overrides(s, {"formation.arcs": cut}))
    # symmetric but for the leader's arcs: the exact bound 2 / lambda_max = 0.2227 (sparse), not
    # Gershgorin's 1/6, which would refuse the stable gain 4 (4 * 0.05 = 0.2)
    build_model(with_overrides(s, {"formation.gain": 4.0}))
    with pytest.raises(InputError, match=r"exact spectral bound 2 / lambda_max, sparse Lanczos solve"):
        build_model(with_overrides(s, {"formation.gain": 4.5}))     # 0.225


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
    assert model.consensus.dense is None and model.pair_sensing


def _admitted_dense_reference(p, senders, transmitting, arcs, comm_range):
    """The admission rule of open trust written out densely: in range, not oneself, sending,
    and not an arc of A."""
    B, n = p.shape[:2]
    in_range = np.linalg.norm(p[:, :, None] - senders[:, None], axis=-1) <= comm_range
    in_range[:, np.arange(n), np.arange(n)] = False
    sending = np.concatenate([transmitting, np.ones((B, senders.shape[1] - n), bool)], axis=1)
    in_A = np.zeros((n, senders.shape[1]), bool)
    in_A[arcs[:, 0], arcs[:, 1]] = True
    return in_range & sending[:, None] & ~in_A[None]


@pytest.mark.parametrize("mode", ["dense", "tree"])
def test_open_trust_admission_equals_the_dense_rule(mode):
    from reformation.sim.step import _admit_extra
    s = with_overrides(lattice_swarm(40, 0), {"topology.trust": "open", "simulation.neighbor_search": mode,
                                              "intruders": [{"motion": "static", "position": [3.0, 3.0]}]})
    model = build_model(s, batch=2)
    rng = np.random.default_rng(4)
    p = np.asarray(s.agents.positions)[None] + rng.normal(0, 0.6, (2, 40, 2))
    transmitting = rng.random((2, 40)) < 0.8
    got = _admit_extra(model, p, transmitting, 0.0)
    dense = np.zeros((2, 40, 41), bool)
    dense[got.episode, got.i, got.j] = True
    senders = np.concatenate([p, np.broadcast_to([[[3.0, 3.0]]], (2, 1, 2))], axis=1)
    ref = _admitted_dense_reference(p, senders, transmitting, model.arcs, s.topology.comm_range)
    np.testing.assert_array_equal(dense, ref)
    assert ref.any() and ref[:, :, 40].any()              # agents and the intruder were admitted


def test_admitted_consensus_equals_the_dense_sum():
    from reformation.core.formation import admitted_consensus_velocity, dense_consensus_velocity
    from reformation.core.spatial import Pairs
    rng = np.random.default_rng(7)
    mask = rng.random((3, 20, 23)) < 0.2
    xi, others = rng.normal(0, 1, (3, 20, 2)), rng.normal(0, 1, (3, 23, 2))
    e, i, j = np.nonzero(mask)
    got = admitted_consensus_velocity(xi, others, Pairs(e, i, j, np.zeros(len(e))), gain=0.8)
    np.testing.assert_allclose(got, dense_consensus_velocity(xi, others, mask, gain=0.8), rtol=0, atol=1e-12)


def test_open_trust_swarm_tree_equals_dense():
    s = with_overrides(lattice_swarm(50, 8, seed=1, duration=5.0), {
        "topology.trust": "open", "topology.comm_range": 3.5,
        "intruders": [{"motion": "linear", "position": [0.0, 0.0], "velocity": [0.3, 0.3], "forged_offset": [2.0, 0.0]}]})
    runs = [simulate(with_overrides(s, {"simulation.neighbor_search": m}), record=True) for m in ("dense", "tree")]
    np.testing.assert_array_equal(runs[0].trajectory["positions"], runs[1].trajectory["positions"])
    assert runs[0].metrics == runs[1].metrics
    assert runs[0].metrics["extra_links"] > 0 and runs[0].metrics["intruder_links"] > 0


@pytest.mark.parametrize("seed", range(4))
def test_small_formation_operator_equals_arc_sums(seed):
    """N <= 32: the (A - D) matmul broadcast over the batch, with down arcs taken back out."""
    from reformation.config.scenario import load_scenario
    rng = np.random.default_rng(seed)
    s = load_scenario("paper-linear")
    arcs, off = s.formation.arc_array(), np.asarray(s.agents.offsets)
    op = consensus_operator(arcs, 5)
    assert op.dense is not None
    p = rng.normal(0, 3, (64, 5, 2))
    active = rng.random((64, len(arcs))) < 0.8
    ref = formation_velocity(p, off, arcs, active, gain=1.3)
    np.testing.assert_allclose(formation_velocity(p, off, arcs, active, gain=1.3, operator=op), ref, rtol=0, atol=1e-12)


def _links_down_reference(up, link_of_arc, n_links):
    out = np.zeros((up.shape[0], n_links), bool)
    for b in range(up.shape[0]):
        for e, link in enumerate(link_of_arc):
            out[b, link] |= not up[b, e]
    return out


@pytest.mark.parametrize("seed", range(4))
def test_links_down_equals_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    arcs = lattice_swarm(30, 0).formation.arc_array()
    pairs, link_of_arc = link_pairs(arcs)
    up = rng.random((5, len(arcs))) < 0.9
    np.testing.assert_array_equal(links_down(up, link_of_arc, len(pairs)), _links_down_reference(up, link_of_arc, len(pairs)))


@pytest.mark.parametrize("n", [5, 200])
def test_operator_gives_exactly_zero_to_a_receiver_with_every_arc_down(n):
    """Found by review: A xi - D xi minus the down arcs left about 1e-13 m/s at 1 km."""
    s = lattice_swarm(n, 0)
    arcs = s.formation.arc_array()
    op = consensus_operator(arcs, n)
    p = 1000.0 + np.random.default_rng(0).normal(0, 3, (2, n, 2))
    active = np.ones((2, len(arcs)), bool)
    receiver = arcs[0, 0]
    active[1, arcs[:, 0] == receiver] = False
    u = formation_velocity(p, np.asarray(s.agents.offsets), arcs, active, gain=1.0, operator=op)
    assert np.all(u[1, receiver] == 0.0) and np.any(u[0, receiver] != 0.0)
    ref = formation_velocity(p, np.asarray(s.agents.offsets), arcs, active, gain=1.0)
    np.testing.assert_array_equal(u[1, receiver], ref[1, receiver])


def test_a_moving_leader_tears_the_lattice_without_feedforward():
    """Recorded behaviour of eq. (2) on a lattice: the leader's motion spreads only by
    diffusion, so the links around it stretch past R_c; feed-forward keeps every link."""
    without = simulate(lattice_swarm(400, 0, duration=20.0, feedforward=False), record=False).metrics
    with_ff = simulate(lattice_swarm(400, 0, duration=20.0), record=False).metrics
    assert without["links_broken"] == 7 and without["links_down_at_end"] == 5
    assert with_ff["links_broken"] == 0 and with_ff["final_formation_error"] < 1e-9
