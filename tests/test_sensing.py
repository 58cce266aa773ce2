"""Obstacle sensing: detection, the eq. (3) estimate, resets, oracle mode and noise.

Dyadic numbers (multiples of 1/64, t_s = 0.125) keep every difference and quotient exact,
so the eq. (3) estimates are compared with ``==``.
"""

from __future__ import annotations

import numpy as np
import pytest

from reformation.core.sensing import init_sensing, oracle, perceive, sample

TS = 0.125
R = 1.0
AGENT = np.zeros((1, 1, 2))          # one agent at the origin
V_OBS = np.array([0.25, -0.5])       # linear obstacle velocity
P0 = np.array([0.5, 0.25])           # its position at t = 0


def obstacle_at(t):
    """Linear obstacle p(t) = (0.5, 0.25) + (0.25, -0.5) t, shape (B=1, M=1, 2)."""
    return (P0 + V_OBS * t)[None, None]


def step(state, t, pos=None, agent=AGENT, noise=0.0, rng=None):
    return sample(state, agent, obstacle_at(t) if pos is None else pos, t,
                  detection_radius=R, noise_std=noise, rng=rng)


def test_no_estimate_until_two_in_range_samples():
    s = init_sensing(1, 1, 1)
    assert not perceive(s, 0.0).known.any()
    s = step(s, 0.0)                         # first sample, |(0.5, 0.25)| = 0.56 <= 1: in range
    assert s.count[0, 0, 0] == 1
    assert not perceive(s, 0.0).known[0, 0, 0]
    s = step(s, TS)                          # second sample
    assert s.count[0, 0, 0] == 2
    assert perceive(s, TS).known[0, 0, 0]


def test_eq3_finite_difference_exact_for_linear_obstacle():
    # p(0.125) = (0.5 + 0.03125, 0.25 - 0.0625) = (0.53125, 0.1875);
    # V = ((0.53125 - 0.5) / 0.125, (0.1875 - 0.25) / 0.125) = (0.25, -0.5), exactly.
    s = step(step(init_sensing(1, 1, 1), 0.0), TS)
    np.testing.assert_array_equal(s.velocity[0, 0, 0], [0.25, -0.5])
    np.testing.assert_array_equal(s.sample_pos[0, 0, 0], [0.53125, 0.1875])
    s = step(s, 2 * TS)                      # a third sample keeps the exact estimate
    np.testing.assert_array_equal(s.velocity[0, 0, 0], [0.25, -0.5])


def test_perceive_predicts_between_samples():
    # Half a period after the sample at t_s: 0.53125 + 0.25 * 0.0625 = 0.546875,
    # 0.1875 - 0.5 * 0.0625 = 0.15625 (the true linear position at t = 0.1875).
    s = step(step(init_sensing(1, 1, 1), 0.0), TS)
    p = perceive(s, TS + 0.0625)
    np.testing.assert_array_equal(p.position[0, 0, 0], [0.546875, 0.15625])
    np.testing.assert_array_equal(p.position[0, 0, 0], obstacle_at(TS + 0.0625)[0, 0])
    np.testing.assert_array_equal(p.velocity[0, 0, 0], V_OBS)


def test_first_detection_late_gives_no_estimate():
    # The obstacle is out of range (at (5, 0)) at t = 0 and enters at t = 0.5: the first
    # in-range sample has no predecessor, so no estimate yet, whatever the time gap.
    s = step(init_sensing(1, 1, 1), 0.0, pos=np.array([[[5.0, 0.0]]]))
    assert s.count[0, 0, 0] == 0
    s = step(s, 0.5, pos=np.array([[[0.5, 0.0]]]))
    assert s.count[0, 0, 0] == 1 and not perceive(s, 0.5).known[0, 0, 0]
    s = step(s, 0.625, pos=np.array([[[0.5, 0.125]]]))
    # (0.125 - 0) / 0.125 = 1 on y
    np.testing.assert_array_equal(s.velocity[0, 0, 0], [0.0, 1.0])
    assert perceive(s, 0.625).known[0, 0, 0]


def test_estimate_resets_when_obstacle_leaves_range():
    s = step(step(init_sensing(1, 1, 1), 0.0), TS)
    assert perceive(s, TS).known[0, 0, 0]
    s = step(s, 2 * TS, pos=np.array([[[3.0, 0.0]]]))         # out of range (3 > 1)
    assert s.count[0, 0, 0] == 0 and not perceive(s, 2 * TS).known[0, 0, 0]
    s = step(s, 3 * TS, pos=np.array([[[0.0, 0.5]]]))         # back: first new sample
    assert s.count[0, 0, 0] == 1 and not perceive(s, 3 * TS).known[0, 0, 0]
    s = step(s, 4 * TS, pos=np.array([[[0.0, 0.25]]]))
    # New estimate from the two new samples only: (0.25 - 0.5) / 0.125 = -2 on y; nothing of
    # the stale (0.25, -0.5) nor of the out-of-range sample at (3, 0).
    np.testing.assert_array_equal(s.velocity[0, 0, 0], [0.0, -2.0])
    assert perceive(s, 4 * TS).known[0, 0, 0]


def test_detection_is_per_agent_and_inclusive():
    # Agents at (0, 0), (-0.5, 0.25) and (4, 0); obstacle at (0.5, 0.25): distances 0.559,
    # exactly 1.0 (detected: d_R <= R) and 3.5 (not detected).
    agents = np.array([[[0.0, 0.0], [-0.5, 0.25], [4.0, 0.0]]])
    s = init_sensing(1, 3, 1)
    s = sample(s, agents, obstacle_at(0.0), 0.0, detection_radius=R, noise_std=0.0, rng=None)
    # first sample: agent 1 at exactly d_R = R is detected (count 1), agent 2 is not
    assert np.hypot(0.5 + 0.5, 0.25 - 0.25) == R
    np.testing.assert_array_equal(s.count[0, :, 0], [1, 1, 0])
    np.testing.assert_array_equal(s.sample_pos[0, 1, 0], [0.5, 0.25])
    s = sample(s, agents, obstacle_at(TS), TS, detection_radius=R, noise_std=0.0, rng=None)
    # second sample: obstacle at (0.53125, 0.1875); agent 1 is then 1.0312 m away -> lost.
    np.testing.assert_array_equal(s.count[0, :, 0], [2, 0, 0])
    np.testing.assert_array_equal(perceive(s, TS).known[0, :, 0], [True, False, False])


@pytest.mark.parametrize(("obstacle", "known"), [
    ((1.0, 0.0), True),          # d = R exactly: detected
    ((0.0, -1.0), True),         # d = R exactly on the other axis
    ((1.0000001, 0.0), False),
    ((0.0, 0.0), True),          # on the agent
])
def test_oracle_detection_and_true_velocity(obstacle, known):
    pos = np.array([[obstacle]])
    vel = np.array([[[0.3, -0.4]]])
    p = oracle(AGENT, pos, vel, detection_radius=R)
    assert p.known.shape == (1, 1, 1)
    assert bool(p.known[0, 0, 0]) is known
    np.testing.assert_array_equal(p.position[0, 0, 0], obstacle)
    np.testing.assert_array_equal(p.velocity[0, 0, 0], [0.3, -0.4])


def _run_noisy(seed, noise):
    rng = np.random.default_rng(seed)
    s = init_sensing(1, 1, 1)
    for k in range(4):
        s = step(s, k * TS, noise=noise, rng=rng)
    return s


def test_noise_reproducible_from_seed():
    a, b = _run_noisy(7, 0.01), _run_noisy(7, 0.01)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    np.testing.assert_array_equal(a.sample_pos, b.sample_pos)
    c = _run_noisy(8, 0.01)
    assert not np.array_equal(a.velocity, c.velocity)


def test_noise_enters_eq3_as_drawn():
    # Regression against the generator itself: the k-th sample adds the k-th draw of
    # rng.normal(0, sigma, (B, N, M, 2)); eq. (3) on the last two samples is then
    # (p(3 ts) + n_3 - p(2 ts) - n_2) / ts = V + (n_3 - n_2) / ts.
    sigma = 0.01
    draws = np.random.default_rng(7).normal(0.0, sigma, size=(4, 2))
    s = _run_noisy(7, sigma)
    expected_pos = obstacle_at(3 * TS)[0, 0] + draws[3]
    expected_vel = ((obstacle_at(3 * TS)[0, 0] + draws[3]) - (obstacle_at(2 * TS)[0, 0] + draws[2])) / TS
    np.testing.assert_allclose(s.sample_pos[0, 0, 0], expected_pos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.velocity[0, 0, 0], expected_vel, rtol=1e-12, atol=1e-12)


def test_zero_noise_is_exact_without_rng():
    s = _run_noisy(None, 0.0)
    np.testing.assert_array_equal(s.velocity[0, 0, 0], V_OBS)
    np.testing.assert_array_equal(s.sample_pos[0, 0, 0], obstacle_at(3 * TS)[0, 0])


def test_a_second_sample_at_the_same_instant_gives_no_estimate():
    # eq. (3) divides by the time between the two samples; a repeated sample at the same instant
    # (elapsed = 0) must not be taken as a second sample to difference against: the velocity
    # keeps its previous value (0 here, finite), in the dense and in the pair-keyed state alike.
    from reformation.core.sensing import init_pair_sensing, sample_pairs

    pos = obstacle_at(0.0)
    s = step(step(init_sensing(1, 1, 1), 0.0), 0.0)
    np.testing.assert_array_equal(s.velocity[0, 0, 0], [0.0, 0.0])
    q = init_pair_sensing(1, 1, 1)
    for _ in range(2):
        q = sample_pairs(q, AGENT, pos, 0.0, detection_radius=R, noise_std=0.0, rng=None, search="dense")
    np.testing.assert_array_equal(q.velocity, [[0.0, 0.0]])
    # and a later sample then differences against the last one as usual
    s = step(s, TS)
    np.testing.assert_array_equal(s.velocity[0, 0, 0], V_OBS)
