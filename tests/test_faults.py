"""Faults: packet loss (Bernoulli, Gilbert-Elliott), drop vs hold, delay, agent failures,
missed sensor samples. Expected values are computed by hand in the comments."""

import numpy as np
import pytest

from reformation.core.communication import deliver, init_comm
from reformation.config.scenario import FaultsConfig, load_scenario, parse_scenario, with_overrides
from reformation.sim import build_model, initial_state, simulate, step

ARCS = np.array([[1, 0], [0, 1]])        # a_21 and a_12: agents 1 <-> 2


def xi2():
    return np.array([[[0.0, 0.0], [1.0, 2.0]]])     # (B=1, N=2, 2)


@pytest.mark.parametrize("p, expect_lost", [(0.0, False), (1.0, True)])
def test_bernoulli_extremes(p, expect_lost):
    f = FaultsConfig(loss_model="bernoulli", loss_probability=p)
    st = init_comm(xi2(), 2, delay_steps=0)
    _, d = deliver(st, xi2(), np.ones((1, 2), bool), np.ones((1, 2), bool), ARCS, f, np.random.default_rng(0))
    assert d.lost.all() == expect_lost and d.active.all() == (not expect_lost)


def test_hold_uses_last_received_and_drop_removes():
    rng = np.random.default_rng(0)
    up, tx = np.ones((1, 2), bool), np.ones((1, 2), bool)
    for mode in ("hold", "drop"):
        ok = FaultsConfig(on_loss=mode)
        lossy = FaultsConfig(loss_model="bernoulli", loss_probability=1.0, on_loss=mode)
        st = init_comm(xi2(), 2, delay_steps=0)
        st, d0 = deliver(st, xi2(), up, tx, ARCS, ok, rng)              # delivered: (1, 2) on arc 0
        moved = xi2() + 5.0
        st, d1 = deliver(st, moved, up, tx, ARCS, lossy, rng)           # lost
        if mode == "hold":
            assert d1.active.all()
            np.testing.assert_array_equal(d1.value, d0.value)           # the old values, not +5
        else:
            assert not d1.active.any()


def test_range_break_always_removes_the_term():
    f = FaultsConfig(on_loss="hold")
    st = init_comm(xi2(), 2, delay_steps=0)
    st, _ = deliver(st, xi2(), np.ones((1, 2), bool), np.ones((1, 2), bool), ARCS, f, None)
    _, d = deliver(st, xi2(), np.zeros((1, 2), bool), np.ones((1, 2), bool), ARCS, f, None)
    assert not d.active.any() and not d.lost.any()


def test_delay_by_hand():
    # d = 2: at step k the message carries xi(k - 2), xi(0) for k < 2.
    f = FaultsConfig(delay_steps=2)
    seq = [xi2() + k for k in range(5)]
    st = init_comm(seq[0], 2, delay_steps=2)
    got = []
    for k in range(5):
        st, d = deliver(st, seq[k], np.ones((1, 2), bool), np.ones((1, 2), bool), ARCS, f, None)
        got.append(d.value[0, 0, 0])        # arc 0 carries agent 1's xi_x = 0 + k'
    assert got == [0.0, 0.0, 0.0, 1.0, 2.0]


def test_gilbert_elliott_stationary_loss_rate():
    # Stationary P(bad) = g / (g + b) = 0.05 / 0.25 = 0.2; loss 1 in bad, 0 in good -> rate 0.2.
    # Bursty: mean bad-run length 1 / b = 5 steps.
    f = FaultsConfig(loss_model="gilbert_elliott", good_to_bad=0.05, bad_to_good=0.2, loss_good=0.0, loss_bad=1.0)
    rng = np.random.default_rng(1)
    e = 400
    arcs = np.stack([np.ones(e, int), np.zeros(e, int)], axis=1)
    xi = np.zeros((1, 2, 2))
    st = init_comm(xi, e, delay_steps=0)
    lost = []
    for _ in range(500):
        st, d = deliver(st, xi, np.ones((1, e), bool), np.ones((1, 2), bool), arcs, f, rng)
        lost.append(d.lost[0])
    lost = np.array(lost)                       # (T, E)
    # Every chain starts good and steps before its first delivery, so P(bad at step t) =
    # pi (1 - rho^t), pi = 0.2, rho = 1 - g - b = 0.75: the mean over t = 1..T is
    # pi (1 - rho (1 - rho^T) / ((1 - rho) T)). The time average of one two-state chain has
    # variance pi (1 - pi) (1 + rho) / ((1 - rho) T); the E arcs are independent chains.
    T, pi, rho = 500, 0.2, 0.75
    expected = pi * (1 - rho * (1 - rho**T) / ((1 - rho) * T))
    sd = np.sqrt(pi * (1 - pi) * (1 + rho) / ((1 - rho) * T) / e)
    assert abs(lost.mean() - expected) < 4 * sd             # 4 sd = 0.0095
    # burstiness: P(lost at k+1 | lost at k) = 1 - b = 0.8, far above the rate 0.2; given the
    # past each step out of bad is a Bernoulli(b) draw, so the ratio's sd is sqrt(0.16 / n)
    n = lost[:-1].sum()
    both = (lost[1:] & lost[:-1]).sum() / n
    assert abs(both - 0.8) < 4 * np.sqrt(0.8 * 0.2 / n)    # 4 sd = 0.008 at n = 39,700


def two_agent(**sections):
    raw = {
        "simulation": {"dt": 0.05, "duration": 10.0},
        "agents": {"positions": [[0.0, 0.0], [-3.0, 1.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
        "formation": {"adjacency": [[0, 0], [1, 0]]},
        "avoidance": {"law": "none"},
        "topology": {"comm_range": 10.0},
    }
    raw.update(sections)
    return parse_scenario(raw)


def test_loss_counted_apart_from_range_breaks():
    # Parked formation, every arc in range: loss never counts as a link break.
    s = two_agent(faults={"loss_model": "bernoulli", "loss_probability": 0.5}, simulation={"dt": 0.05, "duration": 100.0})
    m = simulate(s, record=False).metrics
    assert m["links_broken"] == 0 and m["transient_link_breaks"] == 0 and m["arcs_down_at_end"] == 0
    # one arc in range at every frame k = 0..2000 (docs/metrics.md: every frame counts): 2001 sent
    sent = 2001
    assert m["packet_loss_rate"] == pytest.approx(m["packets_lost"] / sent, rel=1e-15)
    assert abs(m["packet_loss_rate"] - 0.5) < 4 * np.sqrt(0.25 / sent)   # 4 sd = 0.045


def test_stop_moving_freezes_the_agent():
    s = two_agent(failures=[{"agent": 2, "time": 2.0, "mode": "stop_moving"}])
    traj = simulate(s).trajectory
    k = int(round(2.0 / 0.05))
    np.testing.assert_array_equal(traj["positions"][k:, 0, 1], np.repeat(traj["positions"][k:k + 1, 0, 1], len(traj["t"]) - k, 0))
    assert not np.allclose(traj["positions"][k, 0, 1], traj["positions"][0, 0, 1])


@pytest.mark.parametrize("on_loss", ["drop", "hold"])
def test_stop_transmitting(on_loss):
    # The leader (agent 1) moves from t = 0 and falls silent at t = 3 s. Drop: the follower
    # loses its only term and stops; hold: it converges to the last value it heard.
    s = two_agent(failures=[{"agent": 1, "time": 3.0, "mode": "stop_transmitting"}],
                  leader={"motion": "constant_velocity", "velocity": [0.2, 0.0]},
                  faults={"on_loss": on_loss}, simulation={"dt": 0.05, "duration": 20.0})
    r = simulate(s)
    p = r.trajectory["positions"][:, 0, 1]
    t = r.trajectory["t"]
    late = t > 3.0 + 0.05
    if on_loss == "drop":
        assert np.all(p[late] == p[late][0])
    else:
        # held reference: leader's xi at the last delivered step k = 59 (t = 2.95): x = 0.2 * 2.95,
        # approached as (1 - eps dt)^k = 0.95^k from the follower's position at k = 59
        target = np.array([0.2 * 2.95 - 1.0, 0.0])
        np.testing.assert_allclose(p[-1] - target, 0.95 ** (len(t) - 1 - 59) * (p[59] - target), rtol=0, atol=1e-15)
        assert np.linalg.norm(p[-1] - target) < 1e-7
    assert r.metrics["max_simultaneous_loss"] == 1


FIRST_KNOWN_WITH_MISSES = 18  # recorded from this test's run with seed 0 (rng below); replayed by hand in the test


def test_missed_samples_delay_detection():
    # A static obstacle in range of the agent from t = 0: with no misses the estimate exists
    # after two samples; with misses it can take longer, but never fails to arrive.
    base = {"obstacles": [{"motion": "static", "position": [0.5, 0.0]}],
            "agents": {"positions": [[0.0, 0.0]], "offsets": [[0.0, 0.0]], "leader": 1},
            "formation": {"adjacency": [[0]]}, "simulation": {"dt": 0.05, "duration": 2.0},
            "avoidance": {"law": "none"}}
    clean = parse_scenario(base)
    model = build_model(clean)
    st = initial_state(model)
    rng = np.random.default_rng(0)
    st, _ = step(st, model, rng); st, _ = step(st, model, rng); st, info = step(st, model, rng)
    assert info.perception.known.all()            # samples at k = 0 and k = 2 (t_s = 0.1)
    missed = parse_scenario({**base, "faults": {"missed_sample_probability": 0.9}})
    model = build_model(missed)
    st = initial_state(model)
    known_at = []
    for _ in range(200):
        st, info = step(st, model, rng)
        known_at.append(bool(info.perception.known.all()))
    first = known_at.index(True)
    # Two in-range samples must be seen (a miss leaves the state as it was); each sampling
    # instant is seen with P = 0.1, so the first estimate comes later than step 2.
    assert first > 2
    assert first == FIRST_KNOWN_WITH_MISSES
    # Cross-check, by the model rather than by the record: the clean run above drew nothing from
    # rng (no noise, no misses), and with misses each sampling instant (every 2nd step, t_s =
    # 0.1 s) draws one uniform for the one in-range pair, missed when below 0.9; the estimate
    # exists from the step of the second seen sample.
    replay, seen = np.random.default_rng(0), 0
    for k in range(0, 200, 2):
        seen += replay.random() >= 0.9
        if seen == 2:
            break
    assert k == first


def test_faults_rerun_bit_identical():
    s = load_scenario("paper-linear", {"faults": {"loss_model": "gilbert_elliott", "good_to_bad": 0.1,
                                                   "bad_to_good": 0.3, "missed_sample_probability": 0.2},
                                      "sensing.noise_std": 0.02, "simulation.duration": 60.0})
    assert simulate(s, record=False).metrics == simulate(s, record=False).metrics


@pytest.mark.parametrize("dynamics", ["double_integrator", "unicycle"])
def test_stop_moving_freezes_position_heading_and_velocity(dynamics):
    # With dynamics that carry a velocity or a heading, a stopped agent keeps its place and its
    # heading and is at rest from the failure time on (its own state held, not only its command).
    s = two_agent(failures=[{"agent": 2, "time": 2.0, "mode": "stop_moving"}],
                  leader={"motion": "constant_velocity", "velocity": [0.2, 0.1]})
    s = with_overrides(s, {"agents.dynamics": dynamics})
    tr = simulate(s).trajectory
    k = int(round(2.0 / 0.05))
    p = tr["positions"][:, 0, 1]
    assert not np.array_equal(p[k - 1], p[k - 2])                    # it was moving before
    np.testing.assert_array_equal(p[k:], np.repeat(p[k:k + 1], len(p) - k, 0))
    if "headings" in tr:
        h = tr["headings"][:, 0, 1]
        np.testing.assert_array_equal(h[k:], np.full(len(h) - k, h[k]))


def test_a_stopped_agent_is_at_rest_in_the_dynamics_state():
    # The held body of a stopped double integrator has zero velocity (what velocity-aware laws
    # read as the agent's current velocity), not the velocity it had when it stopped.
    s = with_overrides(two_agent(failures=[{"agent": 2, "time": 1.0, "mode": "stop_moving"}],
                                 leader={"motion": "constant_velocity", "velocity": [0.2, 0.1]}),
                       {"agents.dynamics": "double_integrator"})
    model = build_model(s)
    state = initial_state(model)
    rng = np.random.default_rng(0)
    for _ in range(int(round(1.0 / 0.05)) + 3):
        state, _ = step(state, model, rng)
    np.testing.assert_array_equal(state.body.velocities[0, 1], [0.0, 0.0])
    assert np.any(state.body.velocities[0, 0] != 0.0)                 # the leader moves on
