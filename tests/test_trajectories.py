"""Prescribed motions (trajectories.py) at hand-picked times."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from reformation.core.tracks import evaluate, make_tracks


def at(spec, t, batch=1):
    pos, vel = evaluate(make_tracks([spec], batch=batch), t)
    return pos[0, 0], vel[0, 0]


@pytest.mark.parametrize("t", [0.0, 3.5, 100.0])
def test_static(t):
    pos, vel = at({"kind": "static", "origin": (1.5, -2.0)}, t)
    np.testing.assert_array_equal(pos, [1.5, -2.0])
    np.testing.assert_array_equal(vel, [0.0, 0.0])


@pytest.mark.parametrize(("t", "pos", "vel"), [
    # paper's linear obstacle: (5, 7) + (-0.1, -0.1) t
    (0.0, (5.0, 7.0), (-0.1, -0.1)),
    (10.0, (4.0, 6.0), (-0.1, -0.1)),        # 5 - 0.1*10 = 4, 7 - 1 = 6
    (25.0, (2.5, 4.5), (-0.1, -0.1)),        # 5 - 2.5, 7 - 2.5
])
def test_linear_paper_obstacle(t, pos, vel):
    p, v = at({"kind": "linear", "origin": (5.0, 7.0), "velocity": (-0.1, -0.1)}, t)
    np.testing.assert_allclose(p, pos, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(v, vel)


@pytest.mark.parametrize(("t", "pos", "vel"), [
    (1.0, (0.0, 0.0), (0.0, 0.0)),           # before t0 = 2: parked at p0, at rest
    (2.0, (0.0, 0.0), (0.5, -1.0)),          # starts at t0 (t >= t0 counts as started)
    (4.0, (1.0, -2.0), (0.5, -1.0)),         # (0.5, -1) * (4 - 2)
])
def test_linear_start_time(t, pos, vel):
    p, v = at({"kind": "linear", "origin": (0.0, 0.0), "velocity": (0.5, -1.0), "start_time": 2.0}, t)
    np.testing.assert_array_equal(p, pos)
    np.testing.assert_array_equal(v, vel)


CIRCLE = {"kind": "circular", "center": (7.6, 7.0), "radius": 0.4, "omega": 1.0, "phase": 0.0}


@pytest.mark.parametrize("t", [0.0, math.pi / 2, math.pi, 1.0, 2.5, 10.0])
def test_circular_matches_paper_formula(t):
    # The paper: x = 8 + 0.4 (cos t - 1), y = 7 + 0.4 sin t; velocity (-0.4 sin t, 0.4 cos t).
    p, v = at(CIRCLE, t)
    np.testing.assert_allclose(p, [8 + 0.4 * (math.cos(t) - 1), 7 + 0.4 * math.sin(t)], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v, [-0.4 * math.sin(t), 0.4 * math.cos(t)], rtol=0, atol=1e-15)


@pytest.mark.parametrize(("t", "pos", "vel"), [
    (0.0, (8.0, 7.0), (0.0, 0.4)),            # starts at (8, 7), as in the paper
    (math.pi / 2, (7.6, 7.4), (-0.4, 0.0)),   # quarter turn: top of the circle
    (math.pi, (7.2, 7.0), (0.0, -0.4)),       # half turn: 7.6 - 0.4
])
def test_circular_hand_points(t, pos, vel):
    p, v = at(CIRCLE, t)
    np.testing.assert_allclose(p, pos, rtol=0, atol=1e-14)
    np.testing.assert_allclose(v, vel, rtol=0, atol=1e-15)


# Polyline (0,0) -> (3,0) -> (3,4) at 1 m/s: segments of length 3 and 4, corners at t = 3, 7.
POLY = {"kind": "polyline", "waypoints": ((0.0, 0.0), (3.0, 0.0), (3.0, 4.0)), "speed": 1.0}


@pytest.mark.parametrize(("t", "pos", "vel"), [
    (0.0, (0.0, 0.0), (1.0, 0.0)),
    (1.0, (1.0, 0.0), (1.0, 0.0)),
    (4.0, (3.0, 1.0), (0.0, 1.0)),            # s = 4: 1 m up the second segment
    (6.5, (3.0, 3.5), (0.0, 1.0)),
    (7.0, (3.0, 4.0), (0.0, 0.0)),            # s = 7 = total: arrived, stopped
    (50.0, (3.0, 4.0), (0.0, 0.0)),           # stays at the end
])
def test_polyline_stops_at_end(t, pos, vel):
    p, v = at(POLY, t)
    np.testing.assert_allclose(p, pos, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(v, vel)


@pytest.mark.parametrize(("t", "pos", "vel"), [
    # Looping adds the closing segment (3,4) -> (0,0) of length 5: total 3 + 4 + 5 = 12.
    (9.5, (1.5, 2.0), (-0.6, -0.8)),          # s - 7 = 2.5 along (-0.6, -0.8): (3 - 1.5, 4 - 2)
    (12.0, (0.0, 0.0), (1.0, 0.0)),           # s = 12 = 0 mod 12: back at the start
    (13.0, (1.0, 0.0), (1.0, 0.0)),           # 13 mod 12 = 1
    (28.0, (3.0, 1.0), (0.0, 1.0)),           # 28 mod 12 = 4
])
def test_polyline_loop(t, pos, vel):
    p, v = at({**POLY, "loop": True}, t)
    np.testing.assert_allclose(p, pos, rtol=0, atol=1e-13)
    np.testing.assert_allclose(v, vel, rtol=0, atol=1e-15)


def test_polyline_start_time_and_speed():
    # speed 2 from t0 = 1: at t = 0.5 parked at the start; at t = 3, s = 2 * 2 = 4 -> (3, 1).
    spec = {**POLY, "speed": 2.0, "start_time": 1.0}
    p, v = at(spec, 0.5)
    np.testing.assert_array_equal(p, [0.0, 0.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])
    p, v = at(spec, 3.0)
    np.testing.assert_allclose(p, [3.0, 1.0], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(v, [0.0, 2.0])


def test_mixed_tracks_with_padding_and_batch():
    # A 2-vertex polyline padded next to a 3-vertex one, a circle and a per-episode linear
    # origin (leading batch axis). At t = 2: short polyline (0,0)->(0,1) at 1 m/s has stopped at
    # (0, 1); POLY is at s = 2 -> (2, 0); the circle at angle 2; linear (b, 0) + (1, 0) * 2.
    specs = [
        {"kind": "polyline", "waypoints": ((0.0, 0.0), (0.0, 1.0)), "speed": 1.0},
        POLY,
        CIRCLE,
        {"kind": "linear", "origin": np.array([[0.0, 0.0], [1.0, 0.0]]), "velocity": (1.0, 0.0)},
    ]
    pos, vel = evaluate(make_tracks(specs, batch=2), 2.0)
    assert pos.shape == vel.shape == (2, 4, 2)
    circ = [7.6 + 0.4 * math.cos(2.0), 7.0 + 0.4 * math.sin(2.0)]
    for b in range(2):
        np.testing.assert_allclose(pos[b], [[0.0, 1.0], [2.0, 0.0], circ, [2.0 + b, 0.0]], rtol=0, atol=1e-14)
        np.testing.assert_allclose(vel[b], [[0.0, 0.0], [1.0, 0.0],
                                            [-0.4 * math.sin(2.0), 0.4 * math.cos(2.0)], [1.0, 0.0]],
                                   rtol=0, atol=1e-15)


def test_no_tracks():
    pos, vel = evaluate(make_tracks([], batch=3), 1.0)
    assert pos.shape == vel.shape == (3, 0, 2)


# --- velocity = d/dt position -------------------------------------------------------------

H = 1e-5
# Central difference: truncation |p'''| h^2 / 6 <= 0.4 * 1e-10 / 6 (circle, |p'''| = rho w^3),
# rounding 2 eps |p| / (2h) ~ 2.2e-16 * 12 / 1e-5 ~ 3e-10 (|p| <= 12): 1e-8 covers both.
FD_ATOL = 1e-8
CORNERS = {"poly": (3.0, 7.0), "loop": (3.0, 7.0, 12.0, 15.0, 19.0, 24.0), "linear": (1.0,)}
FD_SPECS = {
    "linear": {"kind": "linear", "origin": (5.0, 7.0), "velocity": (-0.1, -0.1), "start_time": 1.0},
    "circle": CIRCLE,
    "circle_fast": {"kind": "circular", "center": (1.0, -1.0), "radius": 2.0, "omega": -0.7, "phase": 0.3},
    "poly": POLY,
    "loop": {**POLY, "loop": True},
}


@pytest.mark.parametrize("name", sorted(FD_SPECS))
@settings(max_examples=40)
@given(t=st.floats(0.0, 24.0))
def test_velocity_is_central_difference_of_position(name, t):
    # at a corner (or t = 0, where one-sided motion starts) the derivative jumps
    assume(t >= 2 * H and all(abs(t - c) >= 2 * H for c in CORNERS.get(name, ())))
    spec = FD_SPECS[name]
    p_plus, _ = at(spec, t + H)
    p_minus, _ = at(spec, t - H)
    _, v = at(spec, t)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * H), v, rtol=0, atol=FD_ATOL)


def test_mixed_tracks_equal_each_track_alone():
    # evaluate() computes only the kinds present; mixing kinds must not change any track.
    from reformation.core.tracks import evaluate, make_tracks

    specs = [dict(kind="circular", center=(7.6, 7.0), radius=0.4, omega=1.0),
             dict(kind="linear", origin=(5.0, 7.0), velocity=(-0.1, -0.1), start_time=1.0),
             dict(kind="static", origin=(3.0, 3.0)),
             dict(kind="polyline", waypoints=[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], speed=0.5)]
    together = make_tracks(specs)
    for t in (0.0, 0.7, 2.5, 9.0):
        pos, vel = evaluate(together, t)
        for k, spec in enumerate(specs):
            p1, v1 = evaluate(make_tracks([spec]), t)
            np.testing.assert_array_equal(pos[:, k], p1[:, 0])
            np.testing.assert_array_equal(vel[:, k], v1[:, 0])
