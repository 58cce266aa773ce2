"""Several formations (``agents.leader`` a list, one ``[[leader]]`` table each): the schema and
its errors, each leader's drive and its followers' feed-forward by hand, the formation error
from each agent's own leader, the other formation's agents perceived as obstacles, the
per-formation metrics on frames built by hand, Theorem 2 per leader's component, and a
formation far from the other moving exactly as it does alone."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.config.scenario import dumps, parse_scenario, with_overrides
from reformation.topology.formations import component_reports, formation_of
from reformation.metrics import DEFAULT_METRICS, MetricContext, MetricFrame, Metrics
from reformation.sim.model import build_model, initial_state
from reformation.sim.step import sensing_stage, step

from errors import one_line_error


def two(**over):
    """Formation 1: agents 1 (leader) and 2 (follows 1); formation 2: agents 3 (leader) and 4
    (follows 3). Leader 1 at 0.2 m/s along +x, leader 3 at 0.1 m/s along -y, tracking gain 2."""
    raw = {
        "simulation": {"dt": 0.1, "duration": 1.0},
        "agents": {"positions": [[0.0, 0.0], [-1.0, 0.5], [10.0, 10.0], [10.3, 11.0]],
                   "offsets": [[0.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [0.0, 1.0]], "leader": [1, 3]},
        "formation": {"adjacency": [[0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0]], "feedforward": True},
        "leader": [{"motion": "constant_velocity", "velocity": [0.2, 0.0]},
                   {"motion": "constant_velocity", "velocity": [0.0, -0.1], "tracking_gain": 2.0}],
        "sensing": {"detection_radius": 1.5, "sampling_period": 0.1},
        "avoidance": {"law": "none"},
        "topology": {"comm_range": 5.0},
    }
    for key, value in over.items():           # "section.name", or a whole top-level entry ("leader")
        if "." not in key:
            raw[key] = value
            continue
        section, name = key.split(".")
        raw[section] = {**raw[section], name: value}
    return parse_scenario(raw)


# --- the schema ------------------------------------------------------------------------------


def test_several_leaders_parse_and_round_trip():
    s = two()
    assert s.agents.leader == (1, 3) and s.agents.leaders == (1, 3) and s.agents.leader_indices == (0, 2)
    assert s.agents.leader_index == 0 and len(s.leaders) == 2 and s.leaders[1].tracking_gain == 2.0
    text = dumps(s)
    assert "leader = [1, 3]" in text and text.count("[[leader]]") == 2
    import tomllib

    assert parse_scenario(tomllib.loads(text)) == s
    assert rf.load_scenario("two-formations").agents.leaders == (1, 6)


def test_a_list_of_one_leader_is_that_leader():
    one = rf.load_scenario("paper-linear")
    assert rf.load_scenario("paper-linear", {"agents.leader": [5]}) == one and one.agents.leaders == (5,)


def test_an_override_reaches_one_leader_table():
    s = with_overrides(two(), {"leader.1.velocity": [0.0, -0.3], "leader[0].motion": "stationary"})
    assert s.leaders[1].velocity == (0.0, -0.3) and s.leaders[0].motion == "stationary"
    assert s.leaders[0].velocity is None                    # the old motion's field dropped with the switch
    assert "unknown key 'leader[1].sped'" in one_line_error(with_overrides, two(), {"leader.1.sped": 1.0})


@pytest.mark.parametrize("over, build, words", [
    ({"agents.leader": [1, 5]}, False, "agents.leader entries must be between 1 and 4; got 5"),
    ({"agents.leader": [3, 3]}, False, "agents.leader must list each leader once; got 3 more than once"),
    ({"agents.leader": [0, 3]}, False, "agents.leader entries must be agent numbers >= 1 (numbered from 1); got 0"),
    ({"agents.leader": []}, False, "agents.leader must be an agent number (from 1) or a non-empty list of them; got []"),
    ({"agents.leader": [1, 3, 4]}, False, "leader must be one [[leader]] table per entry of agents.leader (3: [1, 3, 4]); got 2"),
    ({"leader": {"motion": "stationary"}}, False,
     "leader must be one [[leader]] table per entry of agents.leader (2: [1, 3]); got one [leader] table"),
    ({"agents.leader": 1}, False, "leader must be one [[leader]] table per entry of agents.leader (1: [1]); got 2"),
    ({"leader": [{"motion": "stationary"}, {"motion": "waypoints", "waypoints": [[0.0, 0.0]], "speed": 0.0}]}, False,
     "leader[1].speed must be > 0 for motion 'waypoints'; got 0.0"),
    ({"leader": [{"motion": "stationary"}, {"motion": "stationary", "speed": 1.0}]}, False,
     "leader[1].speed applies to motion 'waypoints' only; got 1.0 with motion 'stationary'"),
    ({"formation.adjacency": [[0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]}, True,
     "formation.adjacency must let a leader (agents 1, 3) reach every agent along arcs of A; got no path from "
     "any leader to agents [4]"),
    ({"formation.adjacency": [[0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 1, 1, 0]]}, True,
     "formation.adjacency must keep the formations apart (each agent reached from one leader only); got agent 4 "
     "reached from leaders 1 and 3"),
    ({"formation.adjacency": [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}, True,
     "formation.adjacency must keep the formations apart (each agent reached from one leader only); got agent 3 "
     "reached from leaders 1 and 3"),
])
def test_bad_leaders_are_one_line_errors(over, build, words):
    if build:
        msg = one_line_error(build_model, two(**over))
    else:
        msg = one_line_error(two, **over)
    assert msg == words


def test_the_step_bound_is_each_formations():
    # formation 2's follower hears its leader only: the grounded Laplacian [1], bound 2 / 1;
    # gain * dt = 2.5 * 0.9 is past it
    msg = one_line_error(build_model, two(**{"formation.gain": 2.5, "simulation.dt": 0.9, "sensing.sampling_period": 0.9}))
    assert msg.startswith("formation.gain * simulation.dt must be < 2 (exact spectral bound of the grounded "
                          "Laplacian of formation 1, leader agent 1)")


# --- the closed loop by hand ------------------------------------------------------------------


def test_each_leader_its_own_reference_and_gain_each_follower_its_own_leader():
    model = build_model(two())
    assert model.several and model.leaders.tolist() == [0, 2] and model.formation_of.tolist() == [0, 0, 1, 1]
    p0 = np.array([[[0.0, 0.0], [-1.0, 0.5], [10.5, 10.0], [10.3, 11.0]]])      # leader 3 off its reference by 0.5
    nxt, info = step(initial_state(model, p0), model, np.random.default_rng(0))
    # agent 1: v_ref1 = (0.2, 0), on its reference; agent 2: eq. (2) xi_1 - xi_2 = (0, -0.5), + v_ref1
    # agent 3: v_ref2 + 2 ((10, 10) - (10.5, 10)) = (-1, -0.1); agent 4: xi_3 - xi_4 = (0.2, 0), + v_ref2
    want = np.array([[0.2, 0.0], [0.2, -0.5], [-1.0, -0.1], [0.2, -0.1]])
    np.testing.assert_allclose(info.nominal[0], want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(nxt.positions[0], p0[0] + 0.1 * want, rtol=0, atol=1e-15)


def test_without_feedforward_the_followers_get_no_reference_velocity():
    model = build_model(two(**{"formation.feedforward": False}))
    _, info = step(initial_state(model), model, np.random.default_rng(0))
    np.testing.assert_allclose(info.nominal[0], [[0.2, 0.0], [0.0, -0.5], [0.0, -0.1], [-0.3, 0.0]], rtol=0, atol=1e-15)


def test_the_formation_error_is_from_each_agents_own_leader():
    r = rf.simulate(two(**{"simulation.duration": 0.1}))
    # at t = 0: agent 2 is (0, 0.5) off its slot behind agent 1, agent 4 (0.3, 0) off its slot behind agent 3
    np.testing.assert_allclose(r.trajectory["error"][0, 0], [0.0, 0.5, 0.0, 0.3], rtol=0, atol=1e-15)
    assert r.trajectory["leader_of"].tolist() == [0, 0, 2, 2] and int(r.trajectory["leader"]) == 0
    ref = [[0.0, 0.0], [-1.0, 0.0], [10.0, 10.0], [10.0, 11.0]]                 # each one's reference at t = 0
    from reformation.sim.rollout import references

    np.testing.assert_allclose(references(r.model, 0.0)[0], ref, rtol=0, atol=0)


def test_the_compiled_engine_falls_back_with_a_note():
    r = rf.simulate(two(**{"avoidance.law": "paper"}), record=False)
    assert r.engine == "numpy"
    assert r.engine_note == "several formations (agents.leader = [1, 3]: the compiled engine has one leader)"


# --- the other formation's agents are obstacles -----------------------------------------------


def near(**over):
    """Agent 1 at (0, 0); agent 3 (the other formation) at (1, 0), within R = 1.5; agent 4 at
    (1, 1.2), 1.56 m away; agent 2 (its own formation) at (-1, 0.5), 1.12 m away."""
    return two(**{"agents.positions": [[0.0, 0.0], [-1.0, 0.5], [1.0, 0.0], [1.0, 1.2]],
                  "agents.offsets": [[0.0, 0.0], [-1.0, 0.5], [0.0, 0.0], [0.0, 1.2]],
                  "avoidance.law": "paper", **over})


def test_oracle_perceives_the_other_formation_within_range_and_never_its_own():
    model = build_model(near(**{"sensing.mode": "oracle"}))
    assert model.rival_sensing and model.obstacles.count == 0
    state = initial_state(model)
    _, per = sensing_stage(state, model, np.random.default_rng(0), 0.0, np.zeros((1, 0, 2)), np.zeros((1, 0, 2)))
    assert per.known.shape == (1, 4, 4)                   # M = 0 obstacles, then the 4 agents
    known = [[int(x) for x in row] for row in per.known[0]]
    assert known == [[0, 0, 1, 0],      # agent 1 sees agent 3 (1 m); agent 4 is 1.56 m away; agent 2 is its own
                     [0, 0, 0, 0],      # agent 2: agent 3 is 2.06 m away
                     [1, 0, 0, 0],      # agent 3 sees agent 1; agent 2 is 2.06 m away
                     [0, 0, 0, 0]]      # agent 4: agent 1 1.56 m, agent 2 2.10 m
    np.testing.assert_array_equal(per.position[0, 0, 2], [1.0, 0.0])
    np.testing.assert_array_equal(per.velocity[0, 0, 2], [0.0, 0.0])      # at t = 0: at rest
    nxt, info = step(state, model, np.random.default_rng(0))
    _, per = sensing_stage(nxt, model, np.random.default_rng(0), 0.1, np.zeros((1, 0, 2)), np.zeros((1, 0, 2)))
    # after a step: agent 3's true position and the velocity it moved with over that step
    np.testing.assert_array_equal(per.position[0, 0, 2], nxt.positions[0, 2])
    np.testing.assert_array_equal(per.velocity[0, 0, 2], info.velocity[0, 2])
    assert np.any(info.velocity[0, 2])


def test_estimate_mode_senses_the_other_formation_as_eq_3():
    model = build_model(near())
    state = initial_state(model)
    rng = np.random.default_rng(0)
    positions = [state.positions[0].copy()]
    for _ in range(2):
        state, info = step(state, model, rng)
        positions.append(state.positions[0].copy())
    # the samples at t = 0.1 and 0.2 (this call's): the velocity their difference over t_s
    _, per = sensing_stage(state, model, rng, 0.2, np.zeros((1, 0, 2)), np.zeros((1, 0, 2)))
    v = (positions[2][2] - positions[1][2]) / 0.1
    np.testing.assert_allclose(per.velocity[0, 0, 2], v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(per.position[0, 0, 2], positions[2][2], rtol=0, atol=1e-12)
    assert not per.known[0, 0, 1] and not per.known[0, 2, 3]          # its own formation: never


def test_the_first_step_knows_nothing_in_estimate_mode_and_the_law_then_pushes():
    model = build_model(near())
    state = initial_state(model)
    state, info = step(state, model, np.random.default_rng(0))
    assert not info.perception.known.any()                # one sample only (eq. (3) needs two)
    state, info = step(state, model, np.random.default_rng(0))
    assert info.perception.known[0, 0, 2] and np.any(info.u_obs[0, 0])


def test_orca_avoids_every_agent_already_and_gets_no_agent_slots():
    model = build_model(near(**{"avoidance.law": "orca"}))
    assert model.several and not model.rival_sensing
    assert initial_state(model).sensing.count.shape == (1, 4, 0)


# --- per-formation metrics, by hand --------------------------------------------------------------


def test_per_formation_metrics_on_frames_by_hand():
    ctx = MetricContext(batch=1, n_agents=4, arcs=np.array([[1, 0], [3, 2]]), link_of_arc=np.array([0, 1]), n_links=2,
                        dt=1.0, obstacle_radius=[], agent_radius=0.1, protection_radius=1.0, settle_tolerance=0.05,
                        restore_tolerance=0.01, link_pairs=np.array([[0, 1], [2, 3]]), formation_of=np.array([0, 0, 1, 1]))
    m = Metrics(ctx, DEFAULT_METRICS)
    frames = [  # t, errors, arcs up
        (0.0, [0.0, 0.10, 0.0, 0.02], [True, True]),     # formation 2 settles (0.02 <= 0.05), formation 1 not
        (1.0, [0.0, 0.04, 0.0, 0.03], [True, False]),    # formation 1 settles; formation 2's arc breaks
        (2.0, [0.0, 0.005, 0.0, 0.005], [True, True]),   # both within 0.01; formation 2's arc back
    ]
    p = np.zeros((1, 4, 2))
    for t, e, up in frames:
        m.update(MetricFrame(t=t, positions=p + np.arange(4)[None, :, None], obstacles=np.zeros((1, 0, 2)),
                             up=np.array([up]), u_obs=p, velocity=p, error=np.array([e])))
    table = m.finalize()
    d = table.to_dicts()[0]
    assert d["settle_time_formation_1"] == 1.0 and d["settle_time_formation_2"] == 0.0
    assert d["settle_time"] == 2.0                 # the run's: every agent within and every arc up
    assert d["max_simultaneous_outage_formation_1"] == 0 and d["max_simultaneous_outage_formation_2"] == 1
    assert d["peak_formation_error_after_settle_formation_1"] == 0.005
    assert d["peak_formation_error_after_settle_formation_2"] == 0.03
    assert d["final_formation_error_formation_1"] == d["final_formation_error_formation_2"] == 0.005
    assert d["formation_restored_formation_1"] and d["formation_restored_formation_2"]
    assert d["restore_time_formation_1"] == 2.0 and d["restore_time_formation_2"] == 2.0
    assert d["recovery_time_formation_1"] is None and d["recovery_time_formation_2"] == 1.0
    assert {"settle_time_formation_1", "recovery_time_formation_2"} <= table.nullable


def test_one_formation_adds_no_columns():
    r = rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 1.0}), record=False)
    assert not [k for k in r.metrics if "formation_1" in k or "formation_2" in k]


# --- Theorem 2 per leader ---------------------------------------------------------------------


def chain_and_wedge():
    """Formation 1: the two-formations wedge (agents 1-5); formation 2: a chain 6 -> 7 -> 8."""
    base = rf.load_scenario("two-formations")
    A = np.zeros((8, 8), np.int8)
    A[:5, :5] = base.adjacency_matrix()[:5, :5]
    A[6, 5] = A[7, 6] = 1
    pos = [*base.agents.positions[:5].tolist(), [8.0, 8.0], [8.0, 9.0], [8.0, 10.0]]
    off = [*base.agents.offsets[:5].tolist(), [0.0, 0.0], [0.0, 1.0], [0.0, 2.0]]
    return with_overrides(base, {"agents.positions": pos, "agents.offsets": off, "formation.adjacency": A.tolist()})


def test_theorem_2_for_each_leaders_component():
    from reformation.topology.report import analyze_topology
    from reformation.topology.resilience import fixed_root_resilience

    s = chain_and_wedge()
    rows = component_reports(s)
    assert [(r["leader"], r["agents"], r["arcs"]) for r in rows] == [(1, [1, 2, 3, 4, 5], 8), (6, [6, 7, 8], 2)]
    wedge = s.adjacency_matrix()[:5, :5]
    assert rows[0]["predicted_resilience"] == fixed_root_resilience(wedge, 0) == 1   # two arc-disjoint trees
    assert rows[1]["predicted_resilience"] == 0                                    # a chain: any arc cuts it
    assert fixed_root_resilience(s.adjacency_matrix(), 0) == -1                    # the whole graph from leader 1: not all reached
    analysis = rf.simulate(s, record=False).analysis
    assert analysis["predicted_resilience"] == 0 and [f["predicted_resilience"] for f in analysis["formations"]] == [1, 0]
    assert analysis["step_bound_spectral"] == pytest.approx(2 / 3)                 # the wedge's, the smaller
    report = analyze_topology(s)
    assert [f["fixed_root_resilience"] for f in report["formations"]] == [1, 0]
    assert [f["leader"] for f in report["formations"]] == [1, 6]
    assert analyze_topology(s, root=6)["fixed_root_resilience"] == -1               # a root given: the whole graph


def test_the_topology_command_reports_each_formation(capsys):
    from reformation.cli.main import main

    assert main(["topology", "two-formations"]) == 0
    out = capsys.readouterr().out
    assert "formation 1 (leader agent 1)" in out and "formation 2 (leader agent 6)" in out
    assert "5 = agent 10" in out and out.count("fixed-root resilience : 1") == 2


# --- properties --------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9), st.integers(1, 3), st.data())
def test_formation_of_is_reachability(n, k, data):
    """On random digraphs: every agent reached from exactly one leader gets that leader's
    index; otherwise an InputError (checked against networkx reachability)."""
    import networkx as nx

    from reformation.config.validation import InputError

    k = min(k, n)
    leaders = data.draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
    arcs = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n))
    arcs = np.array(sorted({a for a in arcs if a[0] != a[1]}), np.int64).reshape(-1, 2)
    g = nx.DiGraph()
    g.add_nodes_from(range(n))
    g.add_edges_from((j, i) for i, j in arcs)                    # (receiver, sender): j -> i
    reach = [nx.descendants(g, r) | {r} for r in leaders]
    counts = np.array([sum(a in R for R in reach) for a in range(n)])
    if (counts == 1).all():
        got = formation_of(n, arcs, leaders)
        assert all(a in reach[got[a]] for a in range(n))
    else:
        with pytest.raises(InputError):
            formation_of(n, arcs, leaders)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.sampled_from(["paper", "corrected", "apf", "cbf"]))
def test_a_formation_far_from_the_other_moves_as_it_does_alone(vx, vy, law):
    """Formation 2 100 m away (never within R): formation 1 moves exactly as in its own
    single-leader scenario, and so does formation 2, for every law that perceives agents as
    obstacles (ORCA's neighbours are agents within its neighbour distance: none either)."""
    alone1 = two(**{"agents.positions": [[0.0, 0.0], [-1.0, 0.5]], "agents.offsets": [[0.0, 0.0], [-1.0, 0.0]],
                    "agents.leader": 1, "formation.adjacency": [[0, 0], [1, 0]],
                    "leader": {"motion": "constant_velocity", "velocity": [vx, vy]},
                    "avoidance.law": law, "simulation.duration": 3.0})
    alone2 = two(**{"agents.positions": [[100.0, 10.0], [100.3, 11.0]], "agents.offsets": [[0.0, 0.0], [0.0, 1.0]],
                    "agents.leader": 1, "formation.adjacency": [[0, 0], [1, 0]],
                    "leader": {"motion": "constant_velocity", "velocity": [0.0, -0.1], "tracking_gain": 2.0},
                    "avoidance.law": law, "simulation.duration": 3.0})
    both = two(**{"agents.positions": [[0.0, 0.0], [-1.0, 0.5], [100.0, 10.0], [100.3, 11.0]],
                  "leader": [{"motion": "constant_velocity", "velocity": [vx, vy]},
                             {"motion": "constant_velocity", "velocity": [0.0, -0.1], "tracking_gain": 2.0}],
                  "avoidance.law": law, "simulation.duration": 3.0})
    p = rf.simulate(both).trajectory["positions"][:, 0]
    np.testing.assert_array_equal(p[:, :2], rf.simulate(alone1).trajectory["positions"][:, 0])
    np.testing.assert_array_equal(p[:, 2:], rf.simulate(alone2).trajectory["positions"][:, 0])
    e = rf.simulate(both).trajectory["error"][:, 0]
    np.testing.assert_array_equal(e[:, :2], rf.simulate(alone1).trajectory["error"][:, 0])


def test_the_run_command_writes_figures_and_a_trajectory_that_keeps_each_agents_leader(tmp_path, capsys):
    from reformation.cli.main import main
    from reformation.sim.trajectory import Trajectory

    assert main(["run", "two-formations", "--set", "simulation.duration=2.0", "--out", str(tmp_path)]) == 0
    for name in ("snapshots.png", "formation_error.png", "formation_error_xy.png", "metrics.json", "trajectory.npz"):
        assert (tmp_path / name).is_file(), name
    traj = Trajectory.load(tmp_path / "trajectory.npz")
    assert traj.leader_of.tolist() == [0] * 5 + [5] * 5 and int(traj.leader) == 0
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())
    text = json.dumps(m)
    assert "settle_time_formation_2" in text and "formations" in text


@pytest.mark.parametrize("mode", ["estimate", "oracle"])
def test_the_learning_environment_runs_two_formations_as_simulate_does(mode):
    pytest.importorskip("gymnasium")
    from reformation.envs import FormationBatch

    s = rf.load_scenario("two-formations", {"simulation.duration": 50.0, "sensing.mode": mode})
    ref = rf.simulate(s).trajectory["positions"][:, 0]
    core = FormationBatch(s, 2, terminate_on_collision=False)
    obs = core.reset()
    xi = core.state.positions[0] - s.agents.offsets
    np.testing.assert_array_equal(obs[0, :, 0:2], (xi - xi[[0] * 5 + [5] * 5]).astype(np.float32))   # own leader
    traj = [core.state.positions.copy()]
    for _ in range(core.steps):
        core.step(np.zeros((2, 10, 2)))
        traj.append(core.state.positions.copy())
    traj = np.array(traj)
    np.testing.assert_array_equal(traj[:, 0], ref)
    np.testing.assert_array_equal(traj[:, 1], ref)
    assert np.linalg.norm(ref[:, 0] - ref[:, 5], axis=-1).min() < 1.5       # they did meet within R


def test_leaders_given_from_python_are_held_as_a_tuple():
    from reformation.config.scenario import AgentsConfig, validate

    a = AgentsConfig(positions=[[0.0, 0.0], [1.0, 1.0]], offsets=[[0.0, 0.0], [0.0, 0.0]], leader=[1, 2])
    assert a.leader == (1, 2) and a.leaders == (1, 2)
    assert AgentsConfig(positions=[[0.0, 0.0]], offsets=[[0.0, 0.0]], leader=[1]).leader == 1
    s = two()
    import dataclasses

    again = validate(dataclasses.replace(s, leader=list(s.leader)))          # a list of LeaderConfig: a tuple
    assert again == s


@pytest.mark.parametrize("law", ["paper", "apf"])
def test_the_tree_search_gives_the_same_run_as_the_dense_one(law):
    """With a KD-tree (pair perception) the other formation's agents are filtered as pairs:
    the same trajectory as the dense perception's, through the crossing."""
    over = {"simulation.duration": 60.0, "avoidance.law": law}
    dense = rf.simulate(rf.load_scenario("two-formations", {**over, "simulation.neighbor_search": "dense"}))
    tree = rf.simulate(rf.load_scenario("two-formations", {**over, "simulation.neighbor_search": "tree"}))
    assert build_model(tree.scenario).pair_sensing
    np.testing.assert_array_equal(tree.trajectory["positions"], dense.trajectory["positions"])
    assert np.abs(dense.trajectory["u_obs"]).max() > 0


def test_an_encounter_is_placed_on_the_agents_own_leaders_reference():
    from reformation.studies.encounter import encounter_overrides

    s = two(obstacles=[{"motion": "static", "position": [50.0, 50.0]}])
    values = {"encounter.approach_angle": 90.0, "encounter.speed_ratio": 1.0, "encounter.miss_distance": 0.0}
    over, rel = encounter_overrides(s, {"obstacle": 1, "agent": 4, "time": 0.5}, values)
    # agent 4's reference at t_c = 0.5: leader 3's p_ref (10, 9.95) + (0, 1); v_ref (0, -0.1) turned
    # by 90 degrees: v_o = (0.1, 0); the obstacle starts at q - v_o t_c = (9.95, 10.95)
    assert over["obstacles[0].position"] == pytest.approx([9.95, 10.95], abs=1e-12)
    assert over["obstacles[0].velocity"] == pytest.approx([0.1, 0.0], abs=1e-12)
    assert rel == pytest.approx(np.hypot(0.1, 0.1), abs=1e-12)


def test_one_leader_table_in_double_brackets_is_the_leader_table():
    import tomllib

    text = dumps(rf.load_scenario("paper-linear")).replace("[leader]", "[[leader]]")
    assert parse_scenario(tomllib.loads(text)) == rf.load_scenario("paper-linear")
