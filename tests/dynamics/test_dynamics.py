"""reformation.dynamics: hand-computed steps, exact integration against a fine reference, the
stated approach of the unicycle to the single integrator, and the one-line errors.

Robotarium's own code is the reference in ``test_robotarium.py``; the random-input
properties are in ``test_properties.py``.
"""

from __future__ import annotations

import dataclasses
import doctest
import math

import numpy as np
import pytest

from reformation.config.validation import InputError, check
from reformation.dynamics import (
    GRITSBOT, DoubleIntegrator, Dynamics, DynamicsState, SingleIntegrator, Unicycle, check_step, dynamics_class,
    dynamics_names, make_dynamics, register_dynamics, saturate_norm, wrap_angle,
)

PI = math.pi


def one(x):
    """``(1, 1, ...)``: a single agent of a single episode."""
    return np.asarray(x, dtype=float)[None, None]


# --- the seam -----------------------------------------------------------------------


def test_registry_and_protocol():
    assert dynamics_names() == ["double_integrator", "single_integrator", "unicycle"]
    for name in dynamics_names():
        model = make_dynamics(name)
        assert isinstance(model, Dynamics) and model.name == name
        assert dataclasses.is_dataclass(model)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(model, "velocity_gain" if name == "double_integrator" else "projection_distance", 1.0)
    assert make_dynamics("single_integrator") == SingleIntegrator()
    assert make_dynamics("unicycle") == Unicycle()
    assert dynamics_class("double_integrator") is DoubleIntegrator


def test_register_twice_is_refused():
    with pytest.raises(ValueError, match="already registered"):
        register_dynamics("unicycle")(type("Other", (), {}))


def test_state_shapes_and_defaults(rng):
    p = rng.normal(size=(3, 4, 2))
    s = SingleIntegrator().init(p)
    assert s.positions is p and s.headings is None and s.velocities is None
    u = Unicycle().init(p)
    np.testing.assert_array_equal(u.headings, np.zeros((3, 4)))             # default 0 rad
    np.testing.assert_array_equal(u.velocities, np.zeros((3, 4, 2)))        # starts at rest
    u = Unicycle().init(p, np.array([0.0, PI, -PI, 3 * PI]))                # (N,) broadcast over B
    np.testing.assert_array_equal(u.headings, np.broadcast_to([0.0, PI, PI, PI], (3, 4)))
    d = DoubleIntegrator().init(p)
    np.testing.assert_array_equal(d.velocities, np.zeros((3, 4, 2)))        # initial velocity 0
    assert d.headings is None
    assert SingleIntegrator().current_velocity(s) is None
    np.testing.assert_array_equal(Unicycle().current_velocity(u), np.zeros_like(u.positions))   # at rest
    assert DoubleIntegrator().current_velocity(d) is d.velocities


def test_unicycle_current_velocity_is_the_point_velocity_at_the_end_of_the_step():
    # v = 1, omega = pi/2 held for dt = 1 from heading 0: heading pi/2 at the end, so the
    # point (l = 0.1) moves at v h(pi/2) + l omega h_perp(pi/2) = (0, 1) + 0.1 (pi/2) (-1, 0).
    uni = Unicycle(projection_distance=0.1)
    state = uni.init(np.zeros((1, 1, 2)))
    nxt, _ = uni.integrate(state, np.array([[[1.0, np.pi / 2]]]), 1.0)
    np.testing.assert_allclose(uni.current_velocity(nxt)[0, 0], [-0.1 * np.pi / 2, 1.0], atol=1e-15)


def test_init_rejects_bad_arrays():
    with pytest.raises(InputError, match=r"^positions must have shape \(\*, \*, 2\); got shape \(4, 2\)$"):
        Unicycle().init(np.zeros((4, 2)))
    with pytest.raises(InputError, match=r"^headings must have shape \(4,\) or \(3, 4\); got shape \(3,\)$"):
        Unicycle().init(np.zeros((3, 4, 2)), np.zeros(3))
    with pytest.raises(InputError, match=r"^positions must be finite"):
        SingleIntegrator().init(np.full((1, 1, 2), np.nan))


def test_doctests():
    import reformation.dynamics.base as base

    assert doctest.testmod(base, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


# --- single integrator: today's step, bit for bit -----------------------------------


def test_single_integrator_is_todays_euler_step(rng):
    model = SingleIntegrator()
    p, u, dt = rng.normal(size=(2, 5, 2)), rng.normal(size=(2, 5, 2)), 0.05
    state = model.init(p)
    cmd = model.command(state, u)
    assert cmd is u
    new, applied = model.integrate(state, cmd, dt)
    assert applied is u
    np.testing.assert_array_equal(new.positions, p + dt * u)


# --- unicycle by hand ---------------------------------------------------------------


@pytest.mark.parametrize("l", [0.05, 0.3])
def test_unicycle_quarter_circle(l):
    # v = 1, omega = pi/2, dt = 1 from the origin heading 0: the axle runs a quarter of the
    # circle of radius v / omega = 2 / pi centred at (0, 2/pi), ending at (2/pi, 2/pi) heading
    # pi/2; the point, l ahead, goes from (l, 0) to (2/pi, 2/pi + l).
    model = Unicycle(projection_distance=l)
    state = model.state_from_axle(one([0.0, 0.0]), np.zeros(1))
    np.testing.assert_allclose(state.positions, one([l, 0.0]), atol=0)
    new, applied = model.integrate(state, one([1.0, PI / 2]), 1.0)
    np.testing.assert_allclose(model.axle_positions(new), one([2 / PI, 2 / PI]), rtol=0, atol=1e-15)
    assert new.headings[0, 0] == pytest.approx(PI / 2, abs=1e-15)
    np.testing.assert_allclose(new.positions, one([2 / PI, 2 / PI + l]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(applied, one([2 / PI - l, 2 / PI + l]), rtol=0, atol=1e-15)   # dt = 1


def test_unicycle_axle_formula_of_the_brief(rng):
    # The step equals the textbook exact form: a' = a + v/omega (sin(th+phi) - sin th,
    # -cos(th+phi) + cos th), p' = a' + l h(th'), away from small omega where it is well
    # conditioned.
    model = Unicycle(projection_distance=0.07)
    th = rng.uniform(-PI, PI, size=(4, 6))
    a = rng.normal(size=(4, 6, 2))
    v, w, dt = rng.uniform(-2, 2, (4, 6)), rng.choice([-1, 1], (4, 6)) * rng.uniform(0.5, 3, (4, 6)), 0.3
    new, _ = model.integrate(model.state_from_axle(a, th), np.stack([v, w], -1), dt)
    th1 = th + w * dt
    ax = a[..., 0] + v / w * (np.sin(th1) - np.sin(th))
    ay = a[..., 1] - v / w * (np.cos(th1) - np.cos(th))
    np.testing.assert_allclose(model.axle_positions(new), np.stack([ax, ay], -1), rtol=0, atol=1e-13)
    np.testing.assert_allclose(new.positions[..., 0], ax + 0.07 * np.cos(th1), rtol=0, atol=1e-13)
    np.testing.assert_allclose(new.positions[..., 1], ay + 0.07 * np.sin(th1), rtol=0, atol=1e-13)


def test_unicycle_straight_line_and_no_jump_at_small_turn_rate():
    model = Unicycle(projection_distance=0.05)
    th = PI / 4
    state = model.state_from_axle(one([1.0, -1.0]), np.full(1, th))
    new, applied = model.integrate(state, one([0.5, 0.0]), 2.0)              # 1 m along 45 degrees
    np.testing.assert_allclose(model.axle_positions(new), one([1 + 1 / math.sqrt(2), -1 + 1 / math.sqrt(2)]),
                               rtol=0, atol=1e-15)
    assert new.headings[0, 0] == th
    np.testing.assert_allclose(applied, one([0.5 * math.cos(th), 0.5 * math.sin(th)]), rtol=0, atol=1e-16)
    # omega -> 0: the exact step is continuous at 0 (the textbook v/omega form would divide
    # 0 by 0 at omega = 0 and lose all digits at 1e-12); the displacement moves by
    # O(v omega dt^2 + l omega dt), far below 1e-9 here.
    for w in (1e-300, 1e-15, 1e-12):
        tiny, _ = model.integrate(state, one([0.5, w]), 2.0)
        np.testing.assert_allclose(tiny.positions, new.positions, rtol=0, atol=1e-11)


def test_unicycle_wraps_headings_to_the_half_open_interval():
    model = Unicycle(projection_distance=0.05)
    state = model.init(np.zeros((1, 4, 2)), np.array([PI - 0.1, PI, -PI + 0.1, 0.0]))
    np.testing.assert_array_equal(state.headings[0, :2], [PI - 0.1, PI])
    cmd = np.array([[[1.0, 0.2], [1.0, 0.0], [1.0, -0.1], [1.0, 2 * PI]]])
    new, _ = model.integrate(state, cmd, 1.0)
    h = new.headings[0]
    assert h[0] == pytest.approx(-PI + 0.1, abs=1e-15)        # past +pi: comes back from -pi
    assert h[1] == PI                                         # +pi is kept
    assert h[2] == pytest.approx(PI, abs=1e-15) and h[2] > 0  # reaching -pi (up to rounding) gives +pi
    assert h[3] == pytest.approx(0.0, abs=1e-15)              # a full turn
    assert np.all((h > -PI) & (h <= PI))
    # turning past +pi by one ulp (the case where np.mod rounds to 2 pi) gives +pi, not -pi
    ulp, _ = model.integrate(model.init(np.zeros((1, 1, 2)), np.full(1, PI)), one([0.0, 4.5e-16]), 1.0)
    assert ulp.headings[0, 0] == PI


def test_wrap_angle_edges():
    a = np.array([-PI, PI, 3 * PI, -3 * PI, 0.0, -0.0, PI + 1e-15, -PI - 1e-15, -1e-20, 1e-20, 7.0, -7.0])
    w = wrap_angle(a)
    assert np.all((w > -PI) & (w <= PI))
    np.testing.assert_array_equal(w[:4], [PI, PI, PI, PI])
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-14)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-14)
    # the rounding case wrap_angle corrects: one ulp above pi, pi - mod(pi - a, 2 pi) is -pi
    # exactly (mod returns 2 pi itself); it must come out as +pi
    up = np.nextafter(PI, 4.0)
    assert PI - np.mod(PI - up, 2 * PI) == -PI
    assert wrap_angle(np.array(up)) == PI
    assert np.mod(-1e-20, 2 * PI) == 2 * PI
    inside = (a > -PI) & (a <= PI)
    np.testing.assert_array_equal(w[inside], a[inside])   # angles already in (-pi, pi] are kept bit for bit
    assert wrap_angle(np.array(-PI - 1e-15)) == pytest.approx(PI - 1e-15, abs=1e-15)


def test_unicycle_command_by_hand():
    # heading pi/2 (facing +y), u = (1, 2): v = u . h = 2, omega = u . h_perp / l = -1 / 0.5 = -2.
    model = Unicycle(projection_distance=0.5)
    state = model.init(np.zeros((1, 1, 2)), np.full(1, PI / 2))
    np.testing.assert_allclose(model.command(state, one([1.0, 2.0])), one([2.0, -2.0]), atol=1e-15)
    lim = Unicycle(projection_distance=0.5, max_speed=1.5, max_turn_rate=1.0)
    np.testing.assert_allclose(lim.command(state, one([1.0, 2.0])), one([1.5, -1.0]), atol=1e-15)
    np.testing.assert_allclose(lim.command(state, one([-1.0, -2.0])), one([-1.5, 1.0]), atol=1e-15)
    # unsaturated, the command drives the point at exactly u
    np.testing.assert_allclose(model.point_velocity(state, model.command(state, one([1.0, 2.0]))),
                               one([1.0, 2.0]), atol=1e-15)


def test_gritsbot_preset():
    assert GRITSBOT["max_speed"] == 0.2 and GRITSBOT["projection_distance"] == 0.05
    assert GRITSBOT["max_turn_rate"] == pytest.approx(2 * 0.2 / 0.11, rel=1e-15)
    assert round(GRITSBOT["max_turn_rate"], 2) == 3.64
    assert make_dynamics("unicycle", preset="gritsbot") == Unicycle(**GRITSBOT)
    m = make_dynamics("unicycle", preset="gritsbot", projection_distance=0.1)   # given keys override
    assert m == Unicycle(**{**GRITSBOT, "projection_distance": 0.1})


# --- exact integration against a fine reference ---------------------------------------


def _unicycle_rhs(a, th, v, w):
    return np.stack([v * np.cos(th), v * np.sin(th)], -1), w


def _reference(a, th, v, w, dt, n, method):
    h = dt / n
    for _ in range(n):
        if method == "euler":
            da, dth = _unicycle_rhs(a, th, v, w)
            a, th = a + h * da, th + h * dth
        else:                                               # classical RK4
            k1, m1 = _unicycle_rhs(a, th, v, w)
            k2, m2 = _unicycle_rhs(a + h / 2 * k1, th + h / 2 * m1, v, w)
            k3, m3 = _unicycle_rhs(a + h / 2 * k2, th + h / 2 * m2, v, w)
            k4, m4 = _unicycle_rhs(a + h * k3, th + h * m3, v, w)
            a, th = a + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), th + h / 6 * (m1 + 2 * m2 + 2 * m3 + m4)
    return a, th


def test_exact_step_against_fine_euler_and_rk4(rng):
    # 10,000 substeps. Explicit Euler's global error on the axle is at most |v||omega| dt h / 2
    # (per substep |v||omega| h^2 / 2: the axle velocity turns at omega at constant length |v|;
    # theta itself is exact), about 1e-4 |v||omega| dt^2 here, so Euler confirms the step to
    # that bound; RK4 (error O(h^4)) confirms it to 1e-10.
    model = Unicycle(projection_distance=0.08)
    B, N, n = 3, 5, 10_000
    a0, th0 = rng.normal(size=(B, N, 2)), rng.uniform(-PI, PI, (B, N))
    v, w = rng.uniform(-1.5, 1.5, (B, N)), rng.uniform(-4, 4, (B, N))
    w[0, 0] = 0.0                                            # a straight line among them
    for dt in (0.05, 0.5, 1.3):
        new, _ = model.integrate(model.state_from_axle(a0, th0), np.stack([v, w], -1), dt)
        axle, th = model.axle_positions(new), new.headings
        for method, tol in (("euler", np.abs(v * w)[..., None] * dt * (dt / n) / 2 + 1e-12), ("rk4", 1e-10)):
            a_ref, th_ref = _reference(a0, th0, v, w, dt, n, method)
            assert np.all(np.abs(axle - a_ref) <= tol)
            np.testing.assert_allclose(np.cos(th), np.cos(th_ref), atol=1e-10)
            np.testing.assert_allclose(np.sin(th), np.sin(th_ref), atol=1e-10)
            p_ref = a_ref + 0.08 * np.stack([np.cos(th_ref), np.sin(th_ref)], -1)
            assert np.all(np.abs(new.positions - p_ref) <= tol + 1e-10)


# --- approach to the single integrator ------------------------------------------------


def test_one_step_bound_and_its_tightness(rng):
    # |(p' - p) - dt pdot0| <= |omega| |pdot0| dt^2 / 2 for any (v, omega) (unicycle module
    # docstring), and >= (1 - phi^2/18) times that for |phi| = |omega dt| <= 1: the error is
    # |pdot0| dt f(phi) with f^2 = phi^2/4 - phi^4/72 + ... (alternating, decreasing).
    model = Unicycle(projection_distance=0.1)
    B, N = 50, 8
    state = model.init(rng.normal(size=(B, N, 2)), rng.uniform(-PI, PI, (B, N)))
    cmd = np.stack([rng.uniform(-2, 2, (B, N)), rng.uniform(-5, 5, (B, N))], -1)
    pdot0 = model.point_velocity(state, cmd)
    speed = np.hypot(pdot0[..., 0], pdot0[..., 1])
    for dt in (1e-3, 0.05, 0.2):
        new, applied = model.integrate(state, cmd, dt)
        err = np.hypot(*np.moveaxis(new.positions - state.positions - dt * pdot0, -1, 0))
        bound = np.abs(cmd[..., 1]) * speed * dt**2 / 2
        assert np.all(err <= bound * (1 + 1e-9) + 1e-15)
        phi = np.abs(cmd[..., 1]) * dt
        small = phi <= 1
        assert small.any()
        assert np.all(err[small] >= bound[small] * (1 - phi[small] ** 2 / 18) * (1 - 1e-6) - 1e-15)
        # the applied velocity is the displacement / dt, no longer than |pdot0|
        np.testing.assert_allclose(applied * dt, new.positions - state.positions, rtol=0, atol=1e-15)
        assert np.all(np.hypot(applied[..., 0], applied[..., 1]) <= speed * (1 + 1e-12))


def test_one_step_with_loose_limits_is_within_u_squared_dt_squared_over_2l(rng):
    # Unsaturated, pdot0 = u and |omega| <= |u| / l: |(p' - p) - dt u| <= |u|^2 dt^2 / (2 l).
    for l in (0.02, 0.05, 0.5):
        model = Unicycle(projection_distance=l)
        state = model.init(rng.normal(size=(20, 6, 2)), rng.uniform(-PI, PI, (20, 6)))
        u = rng.normal(size=(20, 6, 2))
        for dt in (0.01, 0.1):
            new, _ = model.integrate(state, model.command(state, u), dt)
            err = np.hypot(*np.moveaxis(new.positions - state.positions - dt * u, -1, 0))
            usq = (u**2).sum(-1)
            assert np.all(err <= usq * dt**2 / (2 * l) * (1 + 1e-9) + 1e-15)


def _closed_loop(model, p0, th0, target, k, dt, steps):
    """``u = -k (p - target)`` driven through ``model``; the points ``(steps + 1, B, N, 2)``
    and the per-step ``|omega_j| |u_j|`` ``(steps, B, N)`` (unicycle) or ``None``."""
    state = model.init(p0, th0)
    out, turn = [state.positions], []
    for _ in range(steps):
        u = -k * (state.positions - target)
        cmd = model.command(state, u)
        if isinstance(model, Unicycle):
            turn.append(np.abs(cmd[..., 1]) * np.hypot(u[..., 0], u[..., 1]))
        state, _ = model.integrate(state, cmd, dt)
        out.append(state.positions)
    return np.array(out), (np.array(turn) if turn else None)


def test_closed_loop_unicycle_approaches_single_integrator_with_the_stated_bound(rng):
    # u = -k (p - target), 0 < k dt <= 1, k dt |p0 - target| / l <= 2 pi / 3, loose limits:
    #   max_k |p_k - q_k| <= k dt |p0 - target|^2 / (2 l)      (a priori, unicycle docstring)
    #   |p_K - q_K| <= sum_j (1 - k dt)^(K-1-j) |omega_j| |u_j| dt^2 / 2   (a posteriori)
    # with q the single integrator from the same start: linear in dt and in 1 / l.
    B, N, k, T = 16, 3, 1.0, 6.0
    target = np.array([0.3, -0.2])
    r = 0.1                                                   # |p0 - target|
    ang = rng.uniform(-PI, PI, (B, N))
    p0 = target + r * np.stack([np.cos(ang), np.sin(ang)], -1)
    th0 = rng.uniform(-PI, PI, (B, N))
    for l in (0.05, 0.1, 0.4):
        for dt in (0.2, 0.1, 0.05, 0.025):
            assert 0 < k * dt <= 1 and k * dt * r / l <= 2 * PI / 3       # the premises
            steps = int(round(T / dt))
            p, turn = _closed_loop(Unicycle(projection_distance=l), p0, th0, target, k, dt, steps)
            q, _ = _closed_loop(SingleIntegrator(), p0, None, target, k, dt, steps)
            gap = np.hypot(*np.moveaxis(p - q, -1, 0))                   # (steps + 1, B, N)
            a_priori = k * dt * r**2 / (2 * l)
            assert gap.max() <= a_priori * (1 + 1e-9) + 1e-15
            # a posteriori, step by step: d_{j+1} <= (1 - k dt) d_j + |omega_j||u_j| dt^2 / 2
            post = np.zeros((B, N))
            for j in range(steps):
                post = (1 - k * dt) * post + turn[j] * dt**2 / 2
                assert np.all(gap[j + 1] <= post * (1 + 1e-9) + 1e-15)


# --- double integrator by hand ----------------------------------------------------------


def test_double_integrator_steps_by_hand():
    # p = (1, 2), v = 0, u = (3, 4), k = 2, a_max = 5, dt = 0.1:
    # a = sat((6, 8), 5) = (3, 4); v' = (0.3, 0.4); p' = (1.03, 2.04);
    # a = sat(2 ((3, 4) - (0.3, 0.4)), 5) = sat((5.4, 7.2), 5) = (3, 4); v'' = (0.6, 0.8);
    # p'' = (1.09, 2.12). With max_speed = 0.5 the second v'' is capped to (0.3, 0.4).
    model = DoubleIntegrator(max_acceleration=5.0, velocity_gain=2.0)
    s = model.init(one([1.0, 2.0]))
    u = one([3.0, 4.0])
    a = model.command(s, u)
    np.testing.assert_allclose(a, one([3.0, 4.0]), rtol=1e-15)
    s, applied = model.integrate(s, a, 0.1)
    np.testing.assert_allclose(s.velocities, one([0.3, 0.4]), rtol=1e-15)
    np.testing.assert_allclose(s.positions, one([1.03, 2.04]), rtol=1e-15)
    assert applied is s.velocities
    a = model.command(s, u)
    np.testing.assert_allclose(a, one([3.0, 4.0]), rtol=1e-15)
    s2, _ = model.integrate(s, a, 0.1)
    np.testing.assert_allclose(s2.velocities, one([0.6, 0.8]), rtol=1e-15)
    np.testing.assert_allclose(s2.positions, one([1.09, 2.12]), rtol=1e-15)
    capped = DoubleIntegrator(max_acceleration=5.0, velocity_gain=2.0, max_speed=0.5)
    s3, applied = capped.integrate(s, a, 0.1)
    np.testing.assert_allclose(s3.velocities, one([0.3, 0.4]), rtol=1e-15)
    np.testing.assert_allclose(s3.positions, one([1.06, 2.08]), rtol=1e-15)
    # unsaturated: a = k (u - v)
    free = DoubleIntegrator(velocity_gain=2.0)
    np.testing.assert_allclose(free.command(s, u), one([5.4, 7.2]), rtol=1e-15)


def test_double_integrator_no_overshoot_when_gain_dt_at_most_one(rng):
    # u constant, k dt <= 1: e' = e (1 - dt min(k, a_max / |e|)) is a non-negative multiple of e.
    for k, dt, amax in ((10.0, 0.1, None), (4.0, 0.25, 0.5), (1.0, 0.05, 3.0)):
        model = DoubleIntegrator(velocity_gain=k, max_acceleration=amax)
        s = model.init(rng.normal(size=(4, 5, 2)))
        u = rng.normal(size=(4, 5, 2)) * 3
        e = u - s.velocities
        for _ in range(30):
            s, _ = model.integrate(s, model.command(s, u), dt)
            e1 = u - s.velocities
            cross = e[..., 0] * e1[..., 1] - e[..., 1] * e1[..., 0]
            dot = (e * e1).sum(-1)
            assert np.all(np.abs(cross) <= 1e-14 * (1 + (e**2).sum(-1) + (u**2).sum(-1)))
            assert np.all(np.abs(cross) <= 1e-12 * (1 + (e**2).sum(-1)))
            scale = 1 + (e**2).sum(-1) + (u**2).sum(-1)        # rounding where k dt = 1 lands on u
            assert np.all(dot >= -1e-14 * scale)
            assert np.all((e1**2).sum(-1) <= (e**2).sum(-1) * (1 + 1e-12) + 1e-30)
            e = e1


def test_double_integrator_unstable_beyond_gain_dt_two():
    # k dt = 2.5: e' = -1.5 e, the oscillation check_step rules out
    model = DoubleIntegrator(velocity_gain=50.0)
    s = model.init(np.zeros((1, 1, 2)))
    u = one([1.0, 0.0])
    for _ in range(10):
        s, _ = model.integrate(s, model.command(s, u), 0.05)
    assert abs(s.velocities[0, 0, 0] - 1.0) == pytest.approx(1.5**10, rel=1e-9)


# --- errors -----------------------------------------------------------------------------


def test_unknown_model_name_suggests():
    with pytest.raises(InputError) as e:
        make_dynamics("unicyle")
    assert str(e.value) == ("agents.dynamics must be one of double_integrator, single_integrator, unicycle; "
                            "got 'unicyle'; did you mean 'unicycle'?")
    with pytest.raises(InputError) as e:
        make_dynamics("double-integrator")
    assert str(e.value).endswith("got 'double-integrator'; did you mean 'double_integrator'?")
    with pytest.raises(InputError) as e:
        make_dynamics("zzz")
    assert str(e.value) == "agents.dynamics must be one of double_integrator, single_integrator, unicycle; got 'zzz'"


RULES = [
    ("unicycle", "projection_distance"), ("unicycle", "max_speed"), ("unicycle", "max_turn_rate"),
    ("double_integrator", "max_acceleration"), ("double_integrator", "velocity_gain"),
    ("double_integrator", "max_speed"),
]


@pytest.mark.parametrize("name,field", RULES)
@pytest.mark.parametrize("value,constraint,shown", [
    (-1.0, "> 0", "-1.0"), (0, "> 0", "0"), (0.0, "> 0", "0.0"),
    ("fast", "a finite number", "'fast'"), (True, "a finite number", "True"),
    (float("nan"), "a finite number", "nan"), (float("inf"), "a finite number", "inf"),
    ([1.0], "a finite number", "[1.0]"),
])
def test_each_parameter_rule(name, field, value, constraint, shown):
    with pytest.raises(InputError) as e:
        make_dynamics(name, **{field: value})
    assert str(e.value) == f"agents.{field} must be {constraint}; got {shown}"
    assert "\n" not in str(e.value)


def test_the_brief_example_message_and_the_path():
    with pytest.raises(InputError, match=r"^agents\.max_speed must be > 0; got -1\.0$"):
        make_dynamics("unicycle", max_speed=-1.0)
    with pytest.raises(InputError, match=r"^robots\.max_speed must be > 0; got 0$"):
        make_dynamics("unicycle", path="robots", max_speed=0)
    # a model built in Python: the same rules through validation.check
    with pytest.raises(InputError, match=r"^agents\.max_turn_rate must be > 0; got -2\.0$"):
        check(Unicycle(max_turn_rate=-2.0), "agents")
    # None ("no limit") passes the optional rules; valid values are converted to float
    assert make_dynamics("double_integrator", max_speed=None, velocity_gain=3) == DoubleIntegrator(velocity_gain=3.0)


def test_unknown_parameter_and_preset_messages():
    with pytest.raises(InputError) as e:
        make_dynamics("unicycle", max_sped=1.0)
    assert str(e.value) == ("unknown key 'agents.max_sped' for dynamics 'unicycle'; did you mean 'max_speed'? "
                            "(valid: projection_distance, max_speed, max_turn_rate)")
    with pytest.raises(InputError) as e:
        make_dynamics("single_integrator", max_speed=1.0)
    assert str(e.value) == "unknown key 'agents.max_speed' for dynamics 'single_integrator' (it takes no parameters)"
    with pytest.raises(InputError) as e:
        make_dynamics("unicycle", preset="gritbot")
    assert str(e.value) == "agents.preset must be one of gritsbot; got 'gritbot'; did you mean 'gritsbot'?"
    with pytest.raises(InputError) as e:
        make_dynamics("double_integrator", preset="gritsbot")
    assert str(e.value) == "unknown key 'agents.preset' for dynamics 'double_integrator' (it has no presets); got 'gritsbot'"
    with pytest.raises(InputError, match=r"^agents\.max_speed must be > 0; got -0\.2$"):
        make_dynamics("unicycle", preset="gritsbot", max_speed=-0.2)


def test_check_step():
    with pytest.raises(InputError) as e:
        check_step(make_dynamics("double_integrator", velocity_gain=40.0), 0.05)
    assert str(e.value) == "agents.velocity_gain * simulation.dt must be < 2 for a stable step; got 40.0 * 0.05 = 2"
    with pytest.raises(InputError, match=r"got 50\.0 \* 0\.05 = 2\.5$"):
        check_step(DoubleIntegrator(velocity_gain=50.0), 0.05)
    check_step(DoubleIntegrator(velocity_gain=39.9), 0.05)          # 1.995 < 2
    for model in (SingleIntegrator(), Unicycle(**GRITSBOT)):
        check_step(model, 100.0)                                    # nothing to check


def test_saturate_norm():
    x = np.array([[3.0, 4.0], [0.0, 0.0], [0.3, 0.4], [1e200, 1e200]])
    out = saturate_norm(x, 1.0)
    np.testing.assert_allclose(out[0], [0.6, 0.8], rtol=1e-15)
    np.testing.assert_array_equal(out[1:3], x[1:3])                 # zero and short vectors kept
    np.testing.assert_allclose(out[3], [math.sqrt(0.5)] * 2, rtol=1e-15)
    assert saturate_norm(x, None) is x


def test_dynamics_state_is_frozen():
    s = DynamicsState(positions=np.zeros((1, 1, 2)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.positions = None
