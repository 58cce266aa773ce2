"""The potential-field law (avoidance/apf.py): hand values, the push as minus the gradient of
Khatib's potential (against finite differences), and its guards."""

from __future__ import annotations

import numpy as np
import pytest

from reformation.avoidance import make_law
from reformation.avoidance.apf import MIN_DISTANCE, PotentialFieldLaw, repulsive_push
from reformation.core.sensing import Perception


def scene(obs_pos, obs_vel=None, known=None, agent=(0.0, 0.0), vel=(0.0, 0.0)):
    obs_pos = np.asarray(obs_pos, float).reshape(1, 1, -1, 2)
    obs_vel = np.zeros_like(obs_pos) if obs_vel is None else np.asarray(obs_vel, float).reshape(obs_pos.shape)
    known = np.ones(obs_pos.shape[:3], bool) if known is None else np.asarray(known).reshape(obs_pos.shape[:3])
    return np.asarray(agent, float).reshape(1, 1, 2), np.asarray(vel, float).reshape(1, 1, 2), Perception(obs_pos, obs_vel, known)


def test_hand_value():
    # k = 0.05, rho0 = 0.8, obstacle 0.4 m to the right: 0.05 (2.5 - 1.25) / 0.16 = 0.390625, to the left.
    u = make_law("apf")(*scene([[0.4, 0.0]]))
    np.testing.assert_allclose(u, [[[-0.390625, 0.0]]], rtol=1e-15)


def potential(rho, k, rho0):
    return np.where(rho <= rho0, 0.5 * k * (1 / rho - 1 / rho0) ** 2, 0.0)


def test_push_is_minus_the_gradient_of_the_potential(rng):
    k, rho0, h = 0.3, 1.0, 1e-6
    for _ in range(30):
        X = rng.uniform(-0.9, 0.9, 2)
        if not 0.1 < np.hypot(*X) < 0.95:
            continue
        grad = np.array([(potential(np.hypot(*(X + e)), k, rho0) - potential(np.hypot(*(X - e)), k, rho0)) / (2 * h)
                         for e in np.eye(2) * h])
        u = repulsive_push(X, np.zeros(2), np.array(True), gain=k, influence_distance=rho0, velocity_gain=0.0)
        np.testing.assert_allclose(u, -grad, rtol=1e-6)


def test_zero_beyond_influence_and_for_unknown():
    law = PotentialFieldLaw(influence_distance=0.5)
    assert np.array_equal(law(*scene([[0.6, 0.0]])), np.zeros((1, 1, 2)))
    assert np.array_equal(law(*scene([[0.3, 0.0]], known=[False])), np.zeros((1, 1, 2)))


def test_pushes_add_up():
    law = PotentialFieldLaw()
    both = law(*scene([[0.4, 0.0], [0.0, 0.5]]))
    one = law(*scene([[0.4, 0.0]])) + law(*scene([[0.0, 0.5]]))
    np.testing.assert_allclose(both, one, rtol=1e-15)


def test_velocity_term_only_while_approaching():
    # Obstacle 0.4 m ahead closing at 1 m/s: extra k_v * 1 * (2.5 - 1.25) = 0.125 for k_v = 0.1.
    law = PotentialFieldLaw(velocity_gain=0.1)
    static = PotentialFieldLaw()(*scene([[0.4, 0.0]], vel=(1.0, 0.0)))
    closing = law(*scene([[0.4, 0.0]], vel=(1.0, 0.0)))
    receding = law(*scene([[0.4, 0.0]], vel=(-1.0, 0.0)))
    np.testing.assert_allclose(closing - static, [[[-0.125, 0.0]]], rtol=1e-12)
    np.testing.assert_array_equal(receding, static)


def test_cap_on_the_push():
    u = PotentialFieldLaw(max_speed=0.3)(*scene([[0.1, 0.1]]))
    assert np.hypot(*u[0, 0]) == pytest.approx(0.3, rel=1e-15)
    np.testing.assert_allclose(u[0, 0] / 0.3, -np.array([1, 1]) / np.sqrt(2), rtol=1e-12)


@pytest.mark.parametrize("offset", [0.0, 1e-13, MIN_DISTANCE / 2])
def test_finite_near_and_on_the_obstacle(offset):
    u = PotentialFieldLaw()(*scene([[offset, 0.0]]))
    assert np.all(np.isfinite(u))
    assert np.hypot(*u[0, 0]) == (0.0 if offset == 0 else pytest.approx(10.0))   # no direction at rho = 0


def test_registered_defaults():
    assert make_law("apf") == PotentialFieldLaw(gain=0.05, influence_distance=0.8, velocity_gain=0.0, max_speed=10.0)
