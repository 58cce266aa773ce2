"""The unicycle model against Robotarium's own code (``robotarium-python-simulator``, the
``test`` extra): the single-integrator-to-unicycle map, the controlled point, the point's
velocity, the GRITSbot limits and the simulator's step.

Robotarium works on ``2 x N`` / ``3 x N`` arrays, the poses being ``(x, y, theta)`` of the
axle; our arrays are ``(B, N, 2)`` of the controlled point and ``(B, N)`` headings, so each
comparison flattens ``(B, N)`` into Robotarium's ``N``.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

transformations = pytest.importorskip("rps.utilities.transformations")

from rps.robotarium import Robotarium  # noqa: E402  (after the importorskip)

from reformation.dynamics import GRITSBOT, Unicycle, make_dynamics  # noqa: E402

B, N = 4, 7


def robotarium_poses(model: Unicycle, state) -> np.ndarray:
    """Our state as Robotarium's ``3 x (B N)`` axle poses."""
    axle = model.axle_positions(state).reshape(-1, 2)
    return np.vstack([axle.T, state.headings.reshape(1, -1)])


def ours(x: np.ndarray) -> np.ndarray:
    """Robotarium's ``2 x (B N)`` back to ``(B, N, 2)``."""
    return x.T.reshape(B, N, 2)


def random_state(rng, model):
    return model.state_from_axle(rng.uniform(-1.5, 1.5, (B, N, 2)), rng.uniform(-math.pi, math.pi, (B, N)))


@pytest.mark.parametrize("l,w", [(0.05, math.pi), (0.05, 3.0), (0.2, 0.5), (0.01, 100.0)])
def test_command_is_si_to_uni_dyn(rng, l, w):
    # create_si_to_uni_mapping(projection_distance=l, angular_velocity_limit=w) -> si_to_uni_dyn;
    # ours before the max_speed clip (max_speed=None), max_turn_rate = w.
    si_to_uni_dyn, uni_to_si_states = transformations.create_si_to_uni_mapping(
        projection_distance=l, angular_velocity_limit=w)
    model = Unicycle(projection_distance=l, max_turn_rate=w)
    for scale in (0.01, 0.3, 5.0):                     # mostly unsaturated ... mostly saturated
        state = random_state(rng, model)
        u = rng.normal(size=(B, N, 2)) * scale
        poses = robotarium_poses(model, state)
        expected = si_to_uni_dyn(u.reshape(-1, 2).T.copy(), poses)
        np.testing.assert_allclose(model.command(state, u), ours(expected), rtol=1e-13, atol=1e-15)
        # the controlled point is Robotarium's single-integrator state
        np.testing.assert_allclose(state.positions, ours(uni_to_si_states(poses)), rtol=0, atol=1e-15)


def test_point_velocity_is_uni_to_si_dyn(rng):
    # create_uni_to_si_dynamics(projection_distance=l) -> uni_to_si_dyn(dxu, poses): the velocity
    # of the point under (v, omega); ours at the start of a step, and the applied velocity of a
    # short step, which differs from it by at most |omega| |pdot0| dt / 2.
    l = 0.05
    uni_to_si_dyn = transformations.create_uni_to_si_dynamics(projection_distance=l)
    model = Unicycle(projection_distance=l)
    state = random_state(rng, model)
    dxu = np.stack([rng.uniform(-0.3, 0.3, (B, N)), rng.uniform(-4, 4, (B, N))], -1)
    expected = ours(uni_to_si_dyn(dxu.reshape(-1, 2).T.copy(), robotarium_poses(model, state)))
    np.testing.assert_allclose(model.point_velocity(state, dxu), expected, rtol=1e-13, atol=1e-15)
    dt = 1e-4
    _, applied = model.integrate(state, dxu, dt)
    speed = np.hypot(expected[..., 0], expected[..., 1])
    bound = np.abs(dxu[..., 1]) * speed * dt / 2
    assert np.all(np.hypot(*np.moveaxis(applied - expected, -1, 0)) <= bound * (1 + 1e-6) + 1e-12)


def test_round_trip_through_robotarium(rng):
    # si_to_uni_dyn then uni_to_si_dyn is the identity below the turn-rate limit: our command
    # drives the point at exactly u, as Robotarium's maps do.
    l = 0.05
    si_to_uni_dyn, _ = transformations.create_si_to_uni_mapping(projection_distance=l, angular_velocity_limit=1e9)
    uni_to_si_dyn = transformations.create_uni_to_si_dynamics(projection_distance=l)
    model = Unicycle(projection_distance=l)
    state = random_state(rng, model)
    u = rng.normal(size=(B, N, 2))
    poses = robotarium_poses(model, state)
    np.testing.assert_allclose(ours(uni_to_si_dyn(si_to_uni_dyn(u.reshape(-1, 2).T.copy(), poses), poses)), u,
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(model.point_velocity(state, model.command(state, u)), u, rtol=1e-12, atol=1e-14)


def _robotarium(poses):
    return Robotarium(number_of_robots=poses.shape[1], show_figure=False, sim_in_real_time=False,
                      initial_conditions=poses.copy())


def test_gritsbot_limits_are_robotariums():
    r = _robotarium(np.zeros((3, 2)))
    assert GRITSBOT["max_speed"] == r.max_linear_velocity
    assert GRITSBOT["max_turn_rate"] == r.max_angular_velocity        # same expression, bit for bit
    assert GRITSBOT["max_turn_rate"] == 2 * (r.wheel_radius / r.robot_diameter) * (r.max_linear_velocity / r.wheel_radius)
    default = inspect.signature(transformations.create_si_to_uni_mapping).parameters["projection_distance"].default
    assert GRITSBOT["projection_distance"] == default == 0.05


@pytest.mark.parametrize("limit", [math.pi, 2.0])
def test_gritsbot_command_is_si_to_uni_dyn_then_set_velocities(rng, limit):
    # Robotarium's pipeline: si_to_uni_dyn (omega clipped at angular_velocity_limit), then
    # Robotarium.set_velocities clips v at max_linear_velocity and omega at
    # max_angular_velocity, each channel apart. Ours: both limits in one command; the
    # tighter of the two omega limits is the one that acts.
    model = make_dynamics("unicycle", preset="gritsbot", max_turn_rate=min(limit, GRITSBOT["max_turn_rate"]))
    si_to_uni_dyn, _ = transformations.create_si_to_uni_mapping(projection_distance=0.05, angular_velocity_limit=limit)
    for scale in (0.01, 0.1, 1.0):
        state = random_state(rng, model)
        u = rng.normal(size=(B, N, 2)) * scale
        poses = robotarium_poses(model, state)
        r = _robotarium(poses)
        r.get_poses()
        r.set_velocities(np.arange(B * N), si_to_uni_dyn(u.reshape(-1, 2).T.copy(), poses))
        np.testing.assert_allclose(model.command(state, u), ours(r.velocities), rtol=1e-13, atol=1e-15)


def test_step_against_robotarium_euler(rng):
    # Robotarium.step moves the poses by explicit Euler over time_step = 0.033 s; our exact arc
    # step differs from it by at most |v| |omega| dt^2 / 2 on the axle (its velocity turns at
    # omega with constant length |v|), with the same heading up to the wrap. A closed loop of
    # 40 steps, both started from Robotarium's poses at every step.
    model = make_dynamics("unicycle", preset="gritsbot")
    si_to_uni_dyn, _ = transformations.create_si_to_uni_mapping(projection_distance=0.05,
                                                                 angular_velocity_limit=GRITSBOT["max_turn_rate"])
    state = random_state(rng, model)
    r = _robotarium(robotarium_poses(model, state))
    target = rng.uniform(-1, 1, (B, N, 2))
    dt = r.time_step
    for _ in range(40):
        poses = r.get_poses().copy()
        state = model.state_from_axle(poses[:2].T.reshape(B, N, 2), poses[2].reshape(B, N))
        u = -1.0 * (state.positions - target)
        cmd = model.command(state, u)
        r.set_velocities(np.arange(B * N), si_to_uni_dyn(u.reshape(-1, 2).T.copy(), poses))
        r.step()
        new, _ = model.integrate(state, cmd, dt)
        axle_r = r.poses[:2].T.reshape(B, N, 2)
        bound = np.abs(cmd[..., 0] * cmd[..., 1]) * dt**2 / 2
        assert np.all(np.hypot(*np.moveaxis(model.axle_positions(new) - axle_r, -1, 0)) <= bound * (1 + 1e-9) + 1e-14)
        th_r = r.poses[2].reshape(B, N)
        np.testing.assert_allclose(np.cos(new.headings), np.cos(th_r), atol=1e-13)
        np.testing.assert_allclose(np.sin(new.headings), np.sin(th_r), atol=1e-13)
