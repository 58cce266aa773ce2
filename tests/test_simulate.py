"""The time loop: batch axis, leader motion, feed-forward, metrics bookkeeping."""

import numpy as np
import pytest

from reformation.config.scenario import parse_scenario, load_scenario
from reformation.sim import build_model, initial_state, simulate, step


def two_agent(**sections):
    """Leader 1 at the origin, follower 2 with slot (-1, 0), one arc 1 -> 2."""
    raw = {
        "simulation": {"dt": 0.05, "duration": 20.0},
        "agents": {"positions": [[0.0, 0.0], [-3.0, 1.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
        "formation": {"gain": 1.0, "adjacency": [[0, 0], [1, 0]]},
        "avoidance": {"law": "none"},
        "topology": {"comm_range": 10.0},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return parse_scenario(raw)


def test_euler_step_by_hand():
    # Follower error e = (p2 - D2) - (p1 - D1) = (-2, 1); u2 = eps * (-e) = (2, -1);
    # p2(1) = p2 + dt u2 = (-3, 1) + 0.05 (2, -1) = (-2.9, 0.95).
    s = two_agent()
    model = build_model(s)
    state, info = step(initial_state(model), model, np.random.default_rng(0))
    np.testing.assert_allclose(info.nominal[0], [[0.0, 0.0], [2.0, -1.0]])
    np.testing.assert_allclose(state.positions[0, 1], [-2.9, 0.95])


def test_error_decays_geometrically():
    # One arc: e(k) = (1 - eps dt)^k e(0) = 0.95^k (2, -1)... |e(0)| = sqrt(5).
    r = simulate(two_agent(simulation={"duration": 1.0}))
    err = r.trajectory["error"][:, 0, 1]
    k = np.arange(len(err))
    np.testing.assert_allclose(err, np.sqrt(5) * 0.95 ** k, rtol=1e-12)


def test_batch_equals_single_runs():
    s = load_scenario("paper-linear", {"simulation.duration": 40.0})
    one = simulate(s, record=False).episode_metrics
    three = simulate(s, batch=3, record=False).episode_metrics
    assert len(three) == 3 and all(m == one[0] for m in three)


def test_batched_initial_positions():
    s = two_agent(simulation={"duration": 5.0})
    p0 = np.asarray(s.agents.positions)[None].repeat(2, 0)
    p0[1, 1] += [0.0, 0.5]
    batched = simulate(s, initial_positions=p0).trajectory["positions"]
    single = simulate(s).trajectory["positions"]
    np.testing.assert_array_equal(batched[:, 0], single[:, 0])
    assert not np.allclose(batched[:, 1], single[:, 0])


def test_leader_stops_at_goal_and_lag_without_feedforward():
    # Leader at 0.2 m/s along x to (4, 0), reached at t = 20 s; follower lags by v/eps = 0.2 m.
    s = two_agent(leader={"motion": "constant_velocity", "velocity": [0.2, 0.0], "goal": [4.0, 0.0],
                          "tracking_gain": 1.0}, simulation={"duration": 40.0})
    r = simulate(s)
    t = r.trajectory["t"]
    lead = r.trajectory["positions"][:, 0, 0]
    np.testing.assert_allclose(lead[-1], [4.0, 0.0], atol=1e-6)
    k = int(np.argmin(np.abs(t - 15.0)))
    # steady-state lag of a first-order follower behind a ramp: v / eps (discrete: v dt / (1 - (1 - eps dt))) = 0.2.
    # By hand: the leader starts on its reference and stays on it (drive v + (p_ref - p)), so the
    # follower's error e = xi_2 - xi_1 obeys e(k+1) = 0.95 e(k) - 0.01 (1, 0) from e(0) = (-2, 1):
    # e(k) = 0.95^k (-2, 1) - 0.2 (1 - 0.95^k) (1, 0), 0.2 + 3.7e-7 m at k = 300
    q = 0.95 ** k
    assert r.trajectory["error"][k, 0, 1] == pytest.approx(np.hypot(-2 * q - 0.2 * (1 - q), q), abs=1e-12)
    assert r.metrics["final_formation_error"] < 1e-6


def test_feedforward_removes_the_lag():
    s = two_agent(leader={"motion": "constant_velocity", "velocity": [0.2, 0.0], "tracking_gain": 1.0},
                  formation={"feedforward": True}, simulation={"duration": 30.0})
    r = simulate(s)
    assert r.trajectory["error"][-1, 0, 1] < 1e-6


def test_waypoint_leader():
    s = two_agent(leader={"motion": "waypoints", "waypoints": [[1.0, 0.0], [1.0, 1.0]], "speed": 0.5})
    r = simulate(s)
    np.testing.assert_allclose(r.trajectory["positions"][-1, 0, 0], [1.0, 1.0], atol=1e-6)


def test_link_out_of_range_freezes_follower_and_counts_outage():
    # comm_range 1 m: the follower starts sqrt(10) m away, never hears the leader, never moves.
    s = two_agent(topology={"comm_range": 1.0})
    r = simulate(s)
    np.testing.assert_array_equal(r.trajectory["positions"][-1, 0, 1], [-3.0, 1.0])
    m = r.metrics
    assert m["settle_time"] is None and m["arcs_down_at_end"] == 1 and not m["formation_restored"]


def test_collision_counted_once_per_contact():
    # A static obstacle on the follower's path to its slot, no avoidance: one contact.
    from reformation.config.scenario import apply_overrides, scenario_to_dict
    raw_obs = [{"motion": "static", "position": [-2.0, 0.5], "collision_radius": 0.2}]
    s = parse_scenario(apply_overrides(scenario_to_dict(two_agent()), {"obstacles": raw_obs}))
    m = simulate(s, record=False).metrics
    # the follower moves along the straight line from (-3, 1) to (-1, 0), which passes (-2, 0.5)
    assert m["collisions"] == 1
    assert m["min_clearance"] < 0.05


def test_unstable_step_refused_unless_allowed():
    from reformation.config.validation import InputError
    unstable = two_agent(simulation={"dt": 2.5}, sensing={"sampling_period": 2.5}, leader={"tracking_gain": 0.0})
    with pytest.raises(InputError, match="formation.gain \\* simulation.dt must be < 2"):
        simulate(unstable)                  # the graph checks run when the model is built
    s = two_agent(simulation={"dt": 2.5, "allow_unstable": True, "duration": 25.0}, sensing={"sampling_period": 2.5},
                  leader={"tracking_gain": 0.0})
    err = simulate(s).trajectory["error"][:, 0, 1]
    assert err[-1] > err[0]       # |1 - 2.5| = 1.5 > 1: it diverges, as the bound says


def test_time_averaged_formation_error_by_hand():
    # Follower error sqrt(5) 0.95^k, leader 0, k = 0..20 (21 samples over 1 s):
    # mean max = sqrt(5) sum 0.95^k / 21, RMS over two agents = max / sqrt(2).
    m = simulate(two_agent(simulation={"duration": 1.0}), record=False).metrics
    mean_max = np.sqrt(5) * (1 - 0.95 ** 21) / (1 - 0.95) / 21
    assert m["mean_formation_error_max"] == pytest.approx(mean_max, rel=1e-12)
    assert m["mean_formation_error_rms"] == pytest.approx(mean_max / np.sqrt(2), rel=1e-12)


def test_cbf_infeasibility_is_counted_in_the_metrics():
    # Two obstacles pinch a parked agent from both sides at 1 m/s. With gamma = 1,
    # D_s = 0.5 at distance 1: h = 0.75, and the barrier constraints read
    # v_x >= 1 - h/2 = 0.625 (left) and v_x <= -0.625 (right): no safe command exists.
    raw = {
        "simulation": {"dt": 0.05, "duration": 0.5},
        "agents": {"positions": [[0.0, 0.0]], "offsets": [[0.0, 0.0]], "leader": 1},
        "formation": {"adjacency": [[0]]},
        "sensing": {"mode": "oracle", "detection_radius": 1.5},
        "avoidance": {"law": "cbf", "safety_distance": 0.5, "gamma": 1.0},
        "obstacles": [{"motion": "linear", "position": [-1.0, 0.0], "velocity": [1.0, 0.0]},
                      {"motion": "linear", "position": [1.0, 0.0], "velocity": [-1.0, 0.0]}],
    }
    m = simulate(parse_scenario(raw), record=False).metrics
    assert m["infeasible_steps"][0] >= 1
    free = {**raw, "obstacles": raw["obstacles"][:1]}
    assert simulate(parse_scenario(free), record=False).metrics["infeasible_steps"] == [0]


def test_where_episodes_merges_batch_fields_row_by_row():
    # Episodes on clocks of their own (a vector environment after an autoreset): the new state
    # in the masked episodes, the old one elsewhere; fields without the batch axis (or of
    # another shape) come from the new state.
    import dataclasses

    from reformation.sim.step import where_episodes

    @dataclasses.dataclass(frozen=True)
    class S:
        per_episode: np.ndarray      # (B, 2)
        count: np.ndarray            # (B,)
        shared: np.ndarray           # (2,): not per episode
        label: str

    new = S(np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), np.array([1, 2, 3]), np.array([7.0, 7.0]), "new")
    old = S(np.zeros((3, 2)), np.zeros(3, int), np.array([0.0, 0.0]), "old")
    out = where_episodes(np.array([True, False, True]), new, old)
    np.testing.assert_array_equal(out.per_episode, [[1.0, 1.0], [0.0, 0.0], [3.0, 3.0]])
    np.testing.assert_array_equal(out.count, [1, 0, 3])
    np.testing.assert_array_equal(out.shared, [7.0, 7.0])
    assert out.label == "new"


def test_an_action_is_added_to_the_command_or_replaces_it():
    # The slot of a learning agent's correction: with action a, the desired velocity is
    # nominal + u_obs + a (u_obs = 0 here: law none); with replace=True it is a alone.
    # By hand from test_euler_step_by_hand: nominal (0, 0) and (2, -1).
    model = build_model(two_agent())
    a = np.array([[[0.5, 0.0], [0.0, 1.0]]])
    _, info = step(initial_state(model), model, np.random.default_rng(0), action=a)
    np.testing.assert_array_equal(info.desired[0], [[0.5, 0.0], [2.0, 0.0]])
    nxt, info = step(initial_state(model), model, np.random.default_rng(0), action=a, replace=True)
    np.testing.assert_array_equal(info.desired[0], a[0])
    np.testing.assert_allclose(nxt.positions[0], [[0.025, 0.0], [-3.0, 1.05]], rtol=0, atol=1e-15)
    _, info = step(initial_state(model), model, np.random.default_rng(0))
    np.testing.assert_array_equal(info.desired[0], [[0.0, 0.0], [2.0, -1.0]])
    # and with an avoidance push: nominal + u_obs + a (paper-linear, the first step with a push)
    model = build_model(load_scenario("paper-linear"))
    state, rng = initial_state(model), np.random.default_rng(0)
    while True:
        nxt, info = step(state, model, rng)
        if np.any(info.u_obs != 0):
            break
        state = nxt
    a = np.full(info.u_obs.shape, 0.25)
    _, acted = step(state, model, np.random.default_rng(0), action=a)
    np.testing.assert_array_equal(acted.u_obs, info.u_obs)
    np.testing.assert_array_equal(acted.desired, info.nominal + info.u_obs + a)


@pytest.mark.parametrize("mode", ["estimate", "oracle"])
def test_pair_keyed_sensing_in_the_loop_equals_the_dense_one(mode):
    # neighbor_search = "tree" keeps the sensing state per (agent, obstacle) pair; the run must
    # be the dense one's, for the estimate (eq. 3) and for the oracle alike.
    over = {"sensing.mode": mode, "simulation.duration": 60.0}
    dense = simulate(load_scenario("paper-linear", {**over, "simulation.neighbor_search": "dense"}))
    tree = simulate(load_scenario("paper-linear", {**over, "simulation.neighbor_search": "tree"}))
    assert build_model(tree.scenario).pair_sensing and not build_model(dense.scenario).pair_sensing
    assert sum(dense.metrics["avoidance_active_steps"]) > 0
    np.testing.assert_allclose(tree.trajectory["positions"], dense.trajectory["positions"], rtol=0, atol=1e-12)
