"""Properties of every model on random inputs (Hypothesis): the limits hold at every step,
headings stay in (-pi, pi], nothing turns NaN for zero, coincident or huge inputs, one step
of the unicycle stays within its stated bound of the single integrator, and a batch equals
its episodes run one by one."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from reformation.dynamics import DoubleIntegrator, SingleIntegrator, Unicycle

PI = math.pi
REL = 1e-12          # a norm scaled to its limit lands on it up to a few ulps

shapes = st.tuples(st.integers(1, 3), st.integers(1, 4))
limits = st.floats(1e-3, 1e3)
steps_dt = st.floats(1e-4, 2.0)
moderate = st.floats(-1e6, 1e6, allow_nan=False)
wide = st.one_of(st.floats(-1e150, 1e150, allow_nan=False), st.sampled_from([0.0, -0.0, 1e150, -1e150, 5e-324]))
angles = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([PI, -PI, 0.0, 3 * PI, -3 * PI, PI / 2]))


@st.composite
def episode(draw, elements, steps=st.integers(1, 5)):
    """``(positions (B, N, 2), headings (B, N), desired (K, B, N, 2))``."""
    b, n = draw(shapes)
    k = draw(steps)
    p = draw(arrays(float, (b, n, 2), elements=st.floats(-1e3, 1e3)))
    th = draw(arrays(float, (b, n), elements=angles))
    u = draw(arrays(float, (k, b, n, 2), elements=elements))
    return p, th, u


def norm(x):
    return np.hypot(x[..., 0], x[..., 1])


def in_half_open(th):
    return bool(np.all((th > -PI) & (th <= PI)))


@given(episode(wide), st.floats(1e-3, 10.0), limits, limits, steps_dt)
def test_unicycle_limits_every_step(ep, l, vmax, wmax, dt):
    p, th, us = ep
    model = Unicycle(projection_distance=l, max_speed=vmax, max_turn_rate=wmax)
    state = model.init(p, th)
    assert in_half_open(state.headings)
    reach = math.hypot(vmax, l * wmax)           # the fastest the point can move
    for u in us:
        cmd = model.command(state, u)
        assert np.all(np.abs(cmd[..., 0]) <= vmax) and np.all(np.abs(cmd[..., 1]) <= wmax)
        new, applied = model.integrate(state, cmd, dt)
        assert np.all(np.isfinite(new.positions)) and np.all(np.isfinite(applied))
        assert in_half_open(new.headings)
        assert np.all(norm(applied) <= reach * (1 + REL))
        state = new


@given(episode(moderate), st.floats(1e-2, 10.0), steps_dt)
def test_unicycle_unlimited_one_step_bound(ep, l, dt):
    # |(p' - p) - dt u| <= |u|^2 dt^2 / (2 l) with no limits (unicycle module docstring), up to
    # the rounding of p + dt w (relative 1e-15 of |p| and dt |u|).
    p, th, us = ep
    model = Unicycle(projection_distance=l)
    state = model.init(p, th)
    for u in us:
        new, applied = model.integrate(state, model.command(state, u), dt)
        assert np.all(np.isfinite(new.positions)) and in_half_open(new.headings)
        err = norm(new.positions - state.positions - dt * u)
        slack = 1e-13 * (1 + norm(state.positions) + dt * norm(u))
        assert np.all(err <= norm(u) ** 2 * dt**2 / (2 * l) * (1 + 1e-9) + slack)
        assert np.all(norm(applied) <= norm(u) * (1 + REL) + 1e-300)   # a turning point is never faster
        state = new


@given(episode(wide), st.one_of(st.none(), limits), st.floats(1e-2, 1e2), st.one_of(st.none(), limits), steps_dt)
def test_double_integrator_limits_every_step(ep, amax, k, vmax, dt):
    p, _, us = ep
    model = DoubleIntegrator(max_acceleration=amax, velocity_gain=k, max_speed=vmax)
    state = model.init(p)
    for u in us:
        a = model.command(state, u)
        assert np.all(np.isfinite(a))
        if amax is not None:
            assert np.all(norm(a) <= amax * (1 + REL))
        new, applied = model.integrate(state, a, dt)
        assert np.all(np.isfinite(new.positions)) and np.all(np.isfinite(new.velocities))
        if vmax is not None:
            assert np.all(norm(new.velocities) <= vmax * (1 + REL))
        np.testing.assert_array_equal(applied, new.velocities)
        np.testing.assert_array_equal(model.current_velocity(new), new.velocities)
        state = new


MODELS = [SingleIntegrator(), Unicycle(), Unicycle(projection_distance=0.3, max_speed=0.2, max_turn_rate=3.6),
          DoubleIntegrator(), DoubleIntegrator(max_acceleration=2.0, velocity_gain=4.0, max_speed=1.0)]


def rollout(model, p, th, us, dt):
    state = model.init(p, th)
    out = []
    for u in us:
        state, applied = model.integrate(state, model.command(state, u), dt)
        out.append((state.positions, state.headings, state.velocities, applied))
    return out


@settings(max_examples=60)
@given(episode(moderate, steps=st.integers(1, 4)), st.sampled_from(range(len(MODELS))), st.floats(1e-3, 0.2))
def test_batch_equals_episodes_one_by_one(ep, which, dt):
    p, th, us = ep
    model = MODELS[which]
    together = rollout(model, p, th, us, dt)
    for b in range(p.shape[0]):
        alone = rollout(model, p[b:b + 1], th[b:b + 1], us[:, b:b + 1], dt)
        for step_all, step_one in zip(together, alone):
            for x_all, x_one in zip(step_all, step_one):
                if x_all is None:
                    assert x_one is None
                else:
                    np.testing.assert_array_equal(x_all[b:b + 1], x_one)


@given(st.sampled_from(range(len(MODELS))), shapes, angles, st.floats(1e-3, 1.0))
def test_zero_desired_velocity_keeps_agents_still(which, shape, heading, dt):
    model = MODELS[which]
    p = np.zeros(shape + (2,))                      # coincident agents, all at the origin
    state = model.init(p, np.full(shape, heading))
    for _ in range(3):
        new, applied = model.integrate(state, model.command(state, np.zeros_like(p)), dt)
        np.testing.assert_array_equal(new.positions, p)
        np.testing.assert_array_equal(applied, 0.0)
        if new.headings is not None:
            np.testing.assert_array_equal(new.headings, state.headings)
        state = new


@given(st.sampled_from(range(len(MODELS))), st.sampled_from([1e100, 1e150, -1e150]), angles)
def test_coincident_agents_with_huge_commands_stay_finite_and_alike(which, big, heading):
    model = MODELS[which]
    p = np.ones((2, 3, 2))
    state = model.init(p, np.full((2, 3), heading))
    u = np.full((2, 3, 2), big)
    for _ in range(3):
        state, applied = model.integrate(state, model.command(state, u), 0.05)
        assert np.all(np.isfinite(state.positions)) and np.all(np.isfinite(applied))
        assert np.all(state.positions == state.positions[0, 0])          # coincident agents move alike
        if state.headings is not None:
            assert in_half_open(state.headings)
