"""The learning environments: the zero action is the paper's controller, the peers' own
checkers pass, the vector env agrees with Gymnasium's SyncVectorEnv (autoreset included),
and observations and rewards match values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import reformation as rf  # noqa: E402
from reformation.envs import ENV_ID, FormationBatch, parallel_env  # noqa: E402

from errors import one_line_error  # noqa: E402

SHORT = {"simulation.duration": 5.0}


def zero_rollout(s):
    core = FormationBatch(s, 1)
    core.reset()
    traj = [core.state.positions[0].copy()]
    for _ in range(core.steps):
        _, _, term, trunc, _ = core.step(np.zeros((1, s.agents.count, 2)))
        traj.append(core.state.positions[0].copy())
        if term[0] or trunc[0]:
            break
    return np.array(traj), bool(term[0]), bool(trunc[0])


@pytest.mark.parametrize("name, overrides", [
    ("paper-linear", {}), ("paper-circular", {}), ("paper-broken", {}),
    ("paper-linear", {"sensing.noise_std": 0.01, "faults.missed_sample_probability": 0.2,
                      "simulation.duration": 60.0}),
    ("paper-linear", {"agents.dynamics": "unicycle", "simulation.duration": 60.0}),
    ("paper-broken", {"faults.loss_model": "bernoulli", "faults.loss_probability": 0.1, "faults.delay_steps": 2,
                      "simulation.duration": 60.0}),
])
def test_the_zero_action_reproduces_simulate_exactly(name, overrides):
    s = rf.load_scenario(name, overrides)
    ref = rf.simulate(s).trajectory["positions"][:, 0]
    traj, terminated, truncated = zero_rollout(s)
    assert truncated and not terminated                       # no collision in any of these runs
    assert traj.shape == ref.shape
    np.testing.assert_array_equal(traj, ref)


def test_pettingzoo_parallel_api_and_seed_tests():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    parallel_api_test(parallel_env("paper-linear", overrides=SHORT), num_cycles=200)
    parallel_seed_test(lambda: parallel_env("paper-linear", overrides={**SHORT, "sensing.noise_std": 0.01}))


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, scenario="paper-linear", overrides=SHORT)
    check_env(env.unwrapped, skip_render_check=False)


def _sync(n, **kw):
    from gymnasium.vector import SyncVectorEnv

    return SyncVectorEnv([lambda: gym.make(ENV_ID, **kw) for _ in range(n)])


def test_the_vector_env_agrees_with_gymnasiums_sync_vector_env_through_autoresets():
    """Random actions that drive agents into the obstacle at different times: episodes end
    at different steps and restart on their own clocks; Gymnasium's SyncVectorEnv of the
    single environment is the reference (its autoreset is Gymnasium's own)."""
    kw = dict(scenario="paper-linear", max_action=3.0, overrides={"simulation.duration": 50.0})
    B = 4
    ours = gym.make_vec(ENV_ID, num_envs=B, vectorization_mode="vector_entry_point", **kw)
    ref = _sync(B, **kw)
    o1, _ = ours.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    core = ours.unwrapped.core
    ends = []
    for k in range(2100):
        # agent 1 of the even episodes drives at the obstacle (3 m/s on top of the paper's
        # controller): a collision; the odd episodes run the paper's controller: a truncation
        # at 50 s. The episodes end at different steps and restart on their own clocks.
        rel = core._last[0][:, 0] - core.state.positions[:, 0]                    # (B, 2)
        a = np.zeros((B, 5, 2), np.float32)
        a[:, 0] = 3.0 * rel / np.linalg.norm(rel, axis=1, keepdims=True) * (np.arange(B) % 2 == 0)[:, None]
        r1 = ours.step(a)
        r2 = ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        ends += [(k, b, bool(r1[2][b])) for b in range(B) if r1[2][b] or r1[3][b]]
    steps = {k for k, _, _ in ends}
    assert len(ends) >= B + 1 and len(steps) >= 2, ends          # autoresets, not all at once
    assert any(term for _, _, term in ends) and any(not term for _, _, term in ends)


def test_the_observation_and_reward_at_reset_by_hand():
    s = rf.load_scenario("paper-linear")
    core = FormationBatch(s, 1)
    obs = core.reset()[0]
    p = np.asarray(s.agents.positions, float)
    offsets = np.asarray(s.agents.offsets, float)
    lead = s.agents.leader_index
    xi = p - offsets
    A = s.adjacency_matrix()
    K = int(A.sum(axis=1).max())
    assert core.obs_dim == 4 + 5 * K + 5 * len(s.obstacles)
    for i in range(s.agents.count):
        np.testing.assert_allclose(obs[i, 0:2], (xi[i] - xi[lead]).astype(np.float32))
        assert np.all(obs[i, 2:4] == 0)                             # no velocity yet
        senders = np.flatnonzero(A[i])                              # in increasing order
        for slot, j in enumerate(senders):
            block = obs[i, 4 + 5 * slot: 9 + 5 * slot]
            in_range = np.linalg.norm(p[j] - p[i]) <= s.topology.comm_range
            assert block[4] == float(in_range)
            np.testing.assert_allclose(block[0:2], (p[j] - p[i]).astype(np.float32) * in_range, rtol=1e-6)
        assert np.all(obs[i, 4 + 5 * len(senders): 4 + 5 * K] == 0)   # unused slots
        assert np.all(obs[i, 4 + 5 * K:] == 0)                      # nothing perceived before a sample
    r, terms = core.reward()
    err = np.linalg.norm(xi - xi[lead], axis=1)
    d = np.linalg.norm(p[:, None] - np.asarray([o.track()["origin"] for o in s.obstacles])[None], axis=-1).min(1)
    near = np.maximum(0, 1 - d / s.avoidance.params["protection_radius"])
    np.testing.assert_allclose(r[0], -(err + near + 0.1 * terms["links_down"][0]))


def test_actions_are_bounded_and_checked():
    core = FormationBatch("paper-linear", 2, max_action=0.5)
    core.reset()
    *_, info = core.step(np.full((2, 5, 2), 0.7))
    assert info["clipped"] == 20
    assert "shape (2, 5, 2)" in one_line_error(lambda: core.step(np.zeros((5, 2))))
    assert "finite" in one_line_error(lambda: core.step(np.full((2, 5, 2), np.nan)))
    assert "action_mode" in one_line_error(lambda: FormationBatch("paper-linear", action_mode="force"))
    assert "max_action" in one_line_error(lambda: FormationBatch("paper-linear", max_action=0))
    assert "reward" in one_line_error(lambda: FormationBatch("paper-linear", reward={"speed": 1.0}))


def test_velocity_mode_moves_the_agents_by_the_action_alone():
    core = FormationBatch("paper-linear", 1, action_mode="velocity")
    core.reset()
    p0 = core.state.positions.copy()
    a = np.zeros((1, 5, 2))
    a[0, 2] = [0.4, -0.2]
    core.step(a)
    expected = p0.copy()
    expected[0, 2] += np.array([0.4, -0.2]) * core.model.dt     # single integrator: p + u dt
    np.testing.assert_allclose(core.state.positions, expected, rtol=0, atol=1e-15)


def test_render_gives_an_image_of_the_run():
    env = parallel_env("paper-linear", render_mode="rgb_array", overrides=SHORT)
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 10           # not a blank canvas


def test_pettingzoo_agents_end_together_at_a_collision():
    """Agent 1 drives at the obstacle (its true position) at 1 m/s: a contact ends the episode
    for every agent, and agent 1's reward carries the collision term."""
    env = parallel_env("paper-linear", action_mode="velocity", overrides={"simulation.duration": 80.0})
    env.reset(seed=0)
    for k in range(1600):
        obstacle = env.core._last[0][0, 0]
        p1 = env.core.state.positions[0, 0]
        acts = {a: np.zeros(2) for a in env.agents}
        acts["agent_1"] = (obstacle - p1) / np.linalg.norm(obstacle - p1)
        obs, rew, term, trunc, infos = env.step(acts)
        if not env.agents:
            break
    assert env.agents == [] and all(term.values()) and not any(trunc.values())
    assert infos["agent_1"]["contact"] and rew["agent_1"] <= -10


def test_the_examples_run(capsys):
    """examples/: the evaluation script on the three scenarios and one short training step."""
    import importlib.util
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples"
    for name, argv in (("evaluate_policy", []), ("train_linear_policy",
                                                 ["--generations", "1", "--population", "4", "--duration", "5"])):
        spec = importlib.util.spec_from_file_location(name, root / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        old = sys.argv
        sys.argv = [name, *argv]
        try:
            mod.main()
        finally:
            sys.argv = old
    out = capsys.readouterr().out
    assert "| paper-broken | " in out and "generation  1:" in out


def test_reset_mask_restarts_only_those_episodes():
    core = FormationBatch("paper-linear", 3)
    core.reset()
    for _ in range(10):
        core.step(np.zeros((3, 5, 2)))
    before = core.state.positions.copy()
    core.reset(mask=np.array([False, True, False]))
    np.testing.assert_array_equal(core.state.k, [10, 0, 10])
    np.testing.assert_array_equal(core.state.positions[[0, 2]], before[[0, 2]])
    np.testing.assert_array_equal(core.state.positions[1], np.asarray(rf.load_scenario("paper-linear").agents.positions))
