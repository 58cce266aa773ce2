"""Scripted obstacles: patrol, loop, velocity profiles, seeded random walks, bouncing off
walls; agents that do not react (non-reciprocal in ORCA). docs/walls.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.avoidance.base import LawContext
from reformation.avoidance.orca import ORCALaw, orca_step
from reformation.config.scenario import parse_scenario, scenario_to_dict, with_overrides
from reformation.core.sensing import Perception
from reformation.core.tracks import evaluate, make_tracks, random_walk_profile
from reformation.core.walls import make_walls, wall_distances
from reformation.sim.compiled import why_not_compiled
from reformation.sim.model import build_model

from tests.errors import one_line_error


def track(obstacle: dict, *, dt=0.05, steps=400, walls=None):
    """The track of one ``[[obstacles]]`` table, as the model builds it."""
    raw = scenario_to_dict(rf.load_scenario("paper-linear", {"simulation.duration": 1.0}))
    raw["obstacles"] = [obstacle]
    if walls:
        raw["walls"] = walls
    o = parse_scenario(raw).obstacles[0]
    return make_tracks([o.track()], 1, dt=dt, steps=steps, walls=make_walls(walls or []))


def at(tr, t):
    p, v = evaluate(tr, t)
    return p[0, 0], v[0, 0]


# --- hand-computed motions ------------------------------------------------------------------


def test_patrol_goes_back_and_forth():
    # (0, 0) -> (2, 0) -> (2, 1) and back, at 1 m/s: 3 m out, 3 m back, period 6 s
    tr = track({"motion": "patrol", "position": [0.0, 0.0], "waypoints": [[2.0, 0.0], [2.0, 1.0]], "speed": 1.0})
    expect = {0.0: ((0, 0), (1, 0)), 1.0: ((1, 0), (1, 0)), 2.5: ((2, 0.5), (0, 1)), 3.0: ((2, 1), (0, -1)),
              3.5: ((2, 0.5), (0, -1)), 4.5: ((1.5, 0), (-1, 0)), 6.0: ((0, 0), (1, 0)), 7.0: ((1, 0), (1, 0))}
    for t, (p, v) in expect.items():
        pos, vel = at(tr, t)
        np.testing.assert_allclose(pos, p, atol=1e-12, err_msg=str(t))
        np.testing.assert_allclose(vel, v, atol=1e-12, err_msg=str(t))


def test_loop_goes_round_and_starts_later():
    # a 3-4-5 triangle (0,0) -> (3,0) -> (3,4) -> back, 12 m at 2 m/s from t = 1 s: period 6 s
    tr = track({"motion": "loop", "position": [0.0, 0.0], "waypoints": [[3.0, 0.0], [3.0, 4.0]], "speed": 2.0,
                "start_time": 1.0})
    np.testing.assert_allclose(at(tr, 0.5)[0], [0, 0])
    np.testing.assert_allclose(at(tr, 0.5)[1], [0, 0])                 # at rest before start_time
    np.testing.assert_allclose(at(tr, 3.0)[0], [3, 1], atol=1e-12)     # 4 m: 3 along x, 1 up
    np.testing.assert_allclose(at(tr, 5.0)[0], [2.4, 3.2], atol=1e-12)  # 8 m: 1 m down the hypotenuse from (3, 4)
    np.testing.assert_allclose(at(tr, 5.0)[1], [-1.2, -1.6], atol=1e-12)
    np.testing.assert_allclose(at(tr, 7.0)[0], [0, 0], atol=1e-12)     # round once


def test_a_velocity_profile_by_hand():
    ob = {"motion": "profile", "position": [1.0, 1.0], "velocities": [[1.0, 0.0], [0.0, 2.0]],
          "durations": [2.0, 1.0], "start_time": 1.0}
    tr = track(ob)
    cases = {0.5: ((1, 1), (0, 0)), 2.0: ((2, 1), (1, 0)), 3.0: ((3, 1), (0, 2)), 3.5: ((3, 2), (0, 2)),
             4.0: ((3, 3), (0, 0)), 20.0: ((3, 3), (0, 0))}
    for t, (p, v) in cases.items():
        pos, vel = at(tr, t)
        np.testing.assert_allclose(pos, p, atol=1e-12, err_msg=str(t))
        np.testing.assert_allclose(vel, v, atol=1e-12, err_msg=str(t))
    # looping: the profile again from where it ended, every 3 s: (3, 3) + 0.5 (1, 0) at t = 4.5
    tr = track({**ob, "loop": True})
    np.testing.assert_allclose(at(tr, 4.5)[0], [3.5, 3.0], atol=1e-12)
    # t = 9.5: 8.5 s in, two cycles and 2.5 s: (1, 1) + 2 (2, 2) + 2 (1, 0) + 0.5 (0, 2)
    np.testing.assert_allclose(at(tr, 9.5)[0], [7.0, 6.0], atol=1e-12)


def test_a_bounce_off_a_wall_by_hand():
    # from (1, 1) at (1, 0.3) m/s toward the wall x = 4 (zero thickness): it meets it at t = 3
    # (y = 1.9), then goes on mirrored: at t = 5, x = 4 - 2 = 2, y = 1 + 1.5 = 2.5.
    walls = [{"points": [[4.0, -10.0], [4.0, 10.0]]}]
    tr = track({"motion": "linear", "position": [1.0, 1.0], "velocity": [1.0, 0.3], "bounce": True},
               dt=0.1, steps=100, walls=walls)
    p, v = at(tr, 2.0)
    np.testing.assert_allclose(p, [3.0, 1.6], atol=1e-9)
    np.testing.assert_allclose(v, [1.0, 0.3], atol=1e-12)
    p, v = at(tr, 5.0)
    np.testing.assert_allclose(p, [2.0, 2.5], atol=1e-8)
    np.testing.assert_allclose(v, [-1.0, 0.3], atol=1e-12)
    # a thick wall (0.4 m: surface at x = 3.8) is met 0.2 m earlier and the path shifts by 0.4
    tr = track({"motion": "linear", "position": [1.0, 1.0], "velocity": [1.0, 0.3], "bounce": True},
               dt=0.1, steps=100, walls=[{**walls[0], "thickness": 0.4}])
    np.testing.assert_allclose(at(tr, 5.0)[0], [1.6, 2.5], atol=1e-8)


def test_a_bounce_that_meets_no_wall_is_the_scripted_track():
    ob = {"motion": "circular", "center": [0.0, 0.0], "radius": 1.0, "angular_velocity": 0.5, "bounce": True}
    walls = [{"points": [[5.0, -1.0], [5.0, 1.0]]}]
    bounced = track(ob, walls=walls)
    plain = track({k: v for k, v in ob.items() if k != "bounce"})
    assert bounced.kind.tolist() == [5] and plain.kind.tolist() == [2]         # sampled, circular
    for t in np.arange(0, 20, 0.05):
        np.testing.assert_allclose(at(bounced, t)[0], at(plain, t)[0], atol=1e-12)
        np.testing.assert_allclose(at(bounced, t)[1], at(plain, t)[1], atol=1e-12)


# --- properties --------------------------------------------------------------------------------

coord = st.floats(-4, 4, allow_nan=False, width=32).map(float)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(coord, coord), min_size=2, max_size=6, unique=True), st.floats(0.1, 3.0),
       st.lists(st.floats(0, 60), min_size=1, max_size=20))
def test_a_patrol_stays_on_its_polyline_and_comes_back(path, speed, times):
    line = shapely.LineString(path)
    assert line.length > 0
    tr = track({"motion": "patrol", "position": list(path[0]), "waypoints": [list(p) for p in path[1:]],
                "speed": speed})
    for t in times:
        p, v = at(tr, t)
        assert line.distance(shapely.Point(p)) <= 1e-9
        assert np.hypot(*v) == pytest.approx(speed)
    period = 2 * line.length / speed
    np.testing.assert_allclose(at(tr, 3 * period)[0], path[0], atol=1e-9)
    np.testing.assert_allclose(at(tr, period / 2)[0], path[-1], atol=1e-9)       # the far end, half way


ROOM = [{"points": [[-3.0, -2.0], [3.0, -2.0], [3.0, 2.0], [-3.0, 2.0], [-3.0, -2.0]], "thickness": 0.2},
        {"shape": "polygon", "points": [[0.5, -0.5], [1.5, -0.5], [1.5, 0.5], [0.5, 0.5]]}]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31), st.floats(0.2, 3.0), st.floats(0.1, 2.0))
def test_a_seeded_random_walk_is_reproducible_and_stays_inside_the_walls(seed, speed, period):
    ob = {"motion": "random_walk", "position": [-1.5, 0.0], "speed": speed, "period": period, "seed": seed,
          "bounce": True}
    a = track(ob, dt=0.05, steps=600, walls=ROOM)
    b = track(ob, dt=0.05, steps=600, walls=ROOM)
    np.testing.assert_array_equal(a.samples, b.samples)                      # the same walk from the same seed
    path = a.samples[0, 0]
    d = wall_distances(path, make_walls(ROOM)).signed
    assert (d > 0).all(), d.min()                                            # never in a wall...
    assert (np.abs(path[:, 0]) < 2.9).all() and (np.abs(path[:, 1]) < 1.9).all()   # ...and inside the room
    speeds = np.hypot(*a.sample_velocity[0, 0].T)
    np.testing.assert_allclose(speeds, speed, rtol=1e-12)
    steps = np.diff(path, axis=0)
    assert (np.hypot(*steps.T) <= speed * 0.05 * (1 + 1e-9) + 1e-8).all()     # no jump: it moves at its speed


def test_random_walks_with_other_seeds_differ_and_without_walls_are_profiles():
    v1, d1 = random_walk_profile(1.0, 1.0, 1, 10.0)
    v2, _ = random_walk_profile(1.0, 1.0, 2, 10.0)
    assert not np.allclose(v1, v2) and d1.tolist() == [1.0] * 10
    tr = track({"motion": "random_walk", "position": [0.0, 0.0], "speed": 1.0, "period": 1.0, "seed": 1})
    assert tr.kind.tolist() == [4]                                           # a profile: no walls to bounce off
    # the documented draw: default_rng(seed).uniform(0, 2 pi), one direction per period
    heading = np.random.default_rng(1).uniform(0.0, 2 * np.pi, 30)
    for j in range(3):
        np.testing.assert_allclose(at(tr, j + 0.5)[1], [np.cos(heading[j]), np.sin(heading[j])], atol=1e-15)
    np.testing.assert_allclose(at(tr, 0.5)[0], 0.5 * np.array([np.cos(heading[0]), np.sin(heading[0])]), atol=1e-12)


# --- configuration -----------------------------------------------------------------------------


def scenario(obstacles, walls=None, **over):
    raw = scenario_to_dict(rf.load_scenario("paper-linear", {"simulation.duration": 10.0}))
    raw["obstacles"] = obstacles
    if walls is not None:
        raw["walls"] = walls
    s = parse_scenario(raw)
    return with_overrides(s, over) if over else s


@pytest.mark.parametrize("obstacle, message", [
    ({"motion": "patrol", "speed": 1.0}, "obstacles[0].waypoints must be given for motion 'patrol'; got nothing"),
    ({"motion": "loop", "waypoints": [[1, 1]]}, "obstacles[0].speed must be given for motion 'loop'; got nothing"),
    ({"motion": "patrol", "waypoints": [[1, 1]], "speed": 0.0},
     "obstacles[0].speed must be > 0 for motion 'patrol'; got 0.0"),
    ({"motion": "profile", "velocities": [[1, 0]], "durations": [1.0, 2.0]},
     "obstacles[0].velocities must have one [vx, vy] per duration (2); got 1"),
    ({"motion": "profile", "velocities": [[1, 0]], "durations": [0.0]},
     "obstacles[0].durations entries must be finite durations > 0 (s); got 0.0"),
    ({"motion": "profile", "durations": [1.0]}, "obstacles[0].velocities must be given for motion 'profile'"),
    ({"motion": "random_walk", "speed": 1.0, "period": 0.0}, "obstacles[0].period must be > 0; got 0.0"),
    ({"motion": "random_walk", "speed": 1.0, "seed": -1}, "obstacles[0].seed must be >= 0; got -1"),
    ({"motion": "static", "bounce": True},
     "obstacles[0].bounce applies to motions 'linear', 'circular', 'waypoints', 'patrol', 'loop', 'profile' and "
     "'random_walk' only; got True with motion 'static'"),
    ({"motion": "linear", "velocity": [1, 0], "seed": 3},
     "obstacles[0].seed applies to motion 'random_walk' only; got 3 with motion 'linear'"),
])
def test_bad_scripted_obstacles_are_one_line_errors(obstacle, message):
    assert message in one_line_error(scenario, [obstacle])


def test_a_bouncing_obstacle_must_start_outside_the_walls():
    msg = one_line_error(scenario, [{"motion": "linear", "position": [1.0, 0.0], "velocity": [1, 0], "bounce": True}],
                         ROOM)
    assert msg == ("obstacles[0].position must be outside every wall for bounce = true; got [1.0, 0.0], "
                   "inside walls[1]")
    # without bounce it may pass through walls (a scripted path)
    scenario([{"motion": "linear", "position": [1.0, 0.0], "velocity": [1, 0]}], ROOM)


def test_the_resolved_file_keeps_the_new_motions():
    import tomllib

    from reformation.config.scenario import dumps

    s = scenario([{"motion": "patrol", "position": [0, 5], "waypoints": [[4, 5]], "speed": 0.5},
                  {"motion": "profile", "velocities": [[0.1, 0.0]], "durations": [3.0], "loop": True},
                  {"motion": "random_walk", "position": [-1, 0], "speed": 0.3, "seed": 9, "bounce": True}], ROOM)
    again = parse_scenario(tomllib.loads(dumps(s)))
    assert again == s
    assert scenario_to_dict(s)["obstacles"][2] == {"motion": "random_walk", "position": [-1.0, 0.0], "speed": 0.3,
                                                   "period": 1.0, "seed": 9, "start_time": 0.0, "bounce": True,
                                                   "collision_radius": 0.2}


# --- engines ---------------------------------------------------------------------------------


def test_patrol_and_loop_run_compiled_and_agree_with_numpy():
    s = scenario([{"motion": "patrol", "position": [3, 3], "waypoints": [[6, 3], [6, 6]], "speed": 0.4},
                  {"motion": "loop", "position": [0, 4], "waypoints": [[1, 4], [1, 5]], "speed": 0.3}],
                 **{"simulation.duration": 40.0})
    compiled = rf.simulate(s, record=False)
    numpy = rf.simulate(with_overrides(s, {"simulation.backend": "numpy"}), record=False)
    assert compiled.engine == "compiled" and numpy.engine == "numpy"
    for key in ("collisions", "min_clearance", "links_broken", "deadlocked_agents", "final_formation_error"):
        assert compiled.metrics[key] == pytest.approx(numpy.metrics[key], rel=1e-12, abs=1e-12), key


@pytest.mark.parametrize("obstacle, kind", [
    ({"motion": "profile", "velocities": [[0.1, 0.0]], "durations": [3.0]}, "profile"),
    ({"motion": "random_walk", "position": [-1, 0], "speed": 0.3}, "profile"),
    ({"motion": "linear", "position": [-1, 0], "velocity": [0.3, 0.0], "bounce": True}, "sampled"),
])
def test_the_compiled_engine_falls_back_on_the_new_tracks(obstacle, kind):
    s = scenario([obstacle], ROOM if obstacle.get("bounce") else None)
    note = why_not_compiled(build_model(s), batch=1, record=False)
    if obstacle.get("bounce"):
        assert note == "walls ([[walls]]: the compiled engine has no walls)"
        s = s.replace(walls=())                          # without walls a bounce is the scripted track
        assert build_model(s).obstacles.kind.tolist() == [1]
    else:
        assert note == f"obstacles[0] moves on a '{kind}' track (the compiled engine has static, linear, circular, polyline)"


# --- agents that do not react ---------------------------------------------------------------

NONE = Perception(np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0), bool))


def test_orca_takes_all_of_the_responsibility_toward_an_agent_that_does_not_react():
    # Two agents 2 m apart head-on at 1 m/s, radius 0.5, tau 2 (ORCALaw's own example): the
    # reciprocal push is shared; with agent 2 not reacting, agent 1 alone takes the whole of it
    # (responsibility 1 instead of 1/2) and agent 2 keeps its velocity.
    law = ORCALaw(activation="always", time_horizon=2.0, radius=0.5, max_speed=10.0)
    p = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    v = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    ctx = LawContext(dt=0.05, agent_radius=0.5, detection_radius=1.0)
    both, _ = law.push(p, v, NONE, ctx)
    alone, _ = law.push(p, v, NONE, ctx.__class__(**{**ctx.__dict__, "reactive": np.array([True, False])}))
    assert not alone[0, 1].any()
    np.testing.assert_allclose(alone[0, 0], 2 * both[0, 0], atol=1e-12)
    # the ORCA line of agent 1 toward agent 2: its point moves by u instead of u / 2
    pt, d, valid, _ = law.lines(p, v, NONE, ctx)
    pt2, d2, _, _ = law.lines(p, v, NONE, ctx.__class__(**{**ctx.__dict__, "reactive": np.array([True, False])}))
    np.testing.assert_allclose(pt2[0, 0, 0] - v[0, 0], 2 * (pt[0, 0, 0] - v[0, 0]), atol=1e-12)
    np.testing.assert_array_equal(d2[0, 0, 0], d[0, 0, 0])


def test_orca_step_with_a_scripted_agent():
    # RVO2's doStep with agent 2 scripted: it keeps its preferred velocity, agent 1 clears it alone
    p = np.array([[0.0, 0.0], [2.0, 0.05]])
    v = np.array([[1.0, 0.0], [-1.0, 0.0]])
    params = dict(radius=0.5, max_speed=2.0, neighbor_distance=5.0, max_neighbors=5, time_horizon=2.0)
    pos = p.copy()
    vel = v.copy()
    closest = np.inf
    for _ in range(60):
        pos, vel, _ = orca_step(pos, vel, v, time_step=0.05, reactive=np.array([True, False]), **params)
        np.testing.assert_array_equal(vel[1], v[1])
        closest = min(closest, float(np.hypot(*(pos[0] - pos[1]))))
    assert closest >= 1.0 - 1e-3                                     # no overlap of the two discs


def test_non_reactive_agents_get_no_push_and_orca_does_not_count_on_them():
    # a static obstacle 0.3 m from the leader (agent 5, at rest at (-1, -1) until t = 30 s), in
    # the potential field's reach: the leader is pushed, unless it does not react
    ob = [{"motion": "static", "position": [-0.7, -1.0]}]
    pushed = rf.simulate(scenario(ob, **{"avoidance.law": "apf", "simulation.duration": 5.0}), record=True)
    assert np.abs(pushed.trajectory.u_obs[:, 0, 4]).max() > 0.5
    s = scenario(ob, **{"agents.non_reactive": [5], "avoidance.law": "apf", "simulation.duration": 5.0})
    r = rf.simulate(s, record=True)
    assert not r.trajectory.u_obs[:, 0, 4].any()
    assert r.engine == "numpy" and r.engine_note == "agents.non_reactive (the compiled engine has every agent avoid)"
    assert one_line_error(scenario, [], **{"agents.non_reactive": [9]}) == (
        "agents.non_reactive entries must be agent numbers between 1 and 5; got 9")
    assert one_line_error(scenario, [], **{"agents.non_reactive": [1, 1]}) == (
        "agents.non_reactive must list each agent once; got 1 more than once")
