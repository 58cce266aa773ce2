"""Issue 14, item 3: nothing silently accepted in the motion tables.

A motion's defining field must be given (a ``linear`` obstacle without ``velocity`` used to
become static); a field of another motion is refused (``radius = 3`` on a linear obstacle
used to be ignored), for obstacles, intruders and the leader; from a file (the keys given)
and from Python (a value other than the default).
"""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from reformation.config.scenario import (
    IntruderConfig, LeaderConfig, ObstacleConfig, dumps, load_scenario, parse_scenario, scenario_to_dict,
    with_overrides,
)

from errors import one_line_error

BUILTINS = ["paper-broken", "paper-circular", "paper-linear"]


def _raw(**tables):
    raw = scenario_to_dict(load_scenario("paper-linear"))
    raw.update(tables)
    return raw


_message = one_line_error


# --- required fields -----------------------------------------------------------------------


def test_linear_obstacle_without_velocity_is_refused():
    raw = _raw(obstacles=[{"motion": "linear", "position": [5.0, 7.0]}])
    assert _message(parse_scenario, raw) == "obstacles[0].velocity must be given for motion 'linear'; got nothing"


def test_linear_obstacle_with_explicit_zero_velocity_stands_still():
    raw = _raw(obstacles=[{"motion": "linear", "position": [5.0, 7.0], "velocity": [0.0, 0.0]}])
    s = parse_scenario(raw)
    assert s.obstacles[0].velocity == (0.0, 0.0)
    from reformation.core.tracks import evaluate, make_tracks

    pos, vel = evaluate(make_tracks([s.obstacles[0].track()]), 50.0)
    assert pos.tolist() == [[[5.0, 7.0]]] and vel.tolist() == [[[0.0, 0.0]]]


def test_circular_obstacle_without_radius_is_refused():
    raw = _raw(obstacles=[{"motion": "circular", "center": [7.6, 7.0]}])
    assert _message(parse_scenario, raw) == "obstacles[0].radius must be given for motion 'circular'; got nothing"


def test_leader_constant_velocity_without_velocity_is_refused():
    raw = _raw(leader={"motion": "constant_velocity", "start_time": 30.0})
    assert _message(parse_scenario, raw) == ("leader.velocity must be given for motion 'constant_velocity'; "
                                             "got nothing")


def test_waypoints_without_points_says_nothing_was_given():
    raw = _raw(leader={"motion": "waypoints", "speed": 0.2})
    assert _message(parse_scenario, raw) == "leader.waypoints must be given for motion 'waypoints'; got nothing"
    raw = _raw(obstacles=[{"motion": "waypoints", "waypoints": [[1.0, 1.0]]}])
    assert _message(parse_scenario, raw) == "obstacles[0].speed must be given for motion 'waypoints'; got nothing"


def test_required_fields_from_python_too():
    s = load_scenario("paper-linear")
    assert _message(s.replace, obstacles=(ObstacleConfig(motion="linear"),)) == (
        "obstacles[0].velocity must be given for motion 'linear'; got nothing")
    assert _message(s.replace, intruders=(IntruderConfig(motion="circular"),)) == (
        "intruders[0].radius must be given for motion 'circular'; got nothing")
    assert _message(s.replace, leader=LeaderConfig(motion="constant_velocity")) == (
        "leader.velocity must be given for motion 'constant_velocity'; got nothing")


# --- fields of another motion ------------------------------------------------------------------


def test_radius_on_a_linear_obstacle_is_refused():
    raw = _raw(obstacles=[{"motion": "linear", "position": [5.0, 7.0], "velocity": [-0.1, -0.1], "radius": 3}])
    assert _message(parse_scenario, raw) == ("obstacles[0].radius applies to motion 'circular' only; "
                                             "got 3 with motion 'linear'")


@pytest.mark.parametrize("table, message", [
    ({"motion": "circular", "center": [1.0, 1.0], "radius": 0.4, "start_time": 5.0},
     "obstacles[0].start_time applies to motions 'linear', 'waypoints', 'patrol', 'loop', 'profile' and "
     "'random_walk' only; got 5.0 with motion 'circular'"),
    ({"motion": "circular", "center": [1.0, 1.0], "radius": 0.4, "position": [1.0, 1.0]},
     "obstacles[0].position applies to motions 'static', 'linear', 'waypoints', 'patrol', 'loop', 'profile' and "
     "'random_walk' only; got [1.0, 1.0] with motion 'circular'"),
    ({"motion": "static", "position": [1.0, 1.0], "velocity": [0.0, 0.0]},
     "obstacles[0].velocity applies to motion 'linear' only; got [0.0, 0.0] with motion 'static'"),
    ({"motion": "linear", "velocity": [1.0, 0.0], "loop": True},
     "obstacles[0].loop applies to motions 'waypoints' and 'profile' only; got True with motion 'linear'"),
    ({"motion": "static", "speed": 0.0},        # a key given is refused even at its default value
     "obstacles[0].speed applies to motions 'waypoints', 'patrol', 'loop' and 'random_walk' only; got 0.0 with "
     "motion 'static'"),
])
def test_a_field_of_another_motion_is_refused(table, message):
    assert _message(parse_scenario, _raw(obstacles=[table])) == message


def test_intruder_and_leader_fields_of_another_motion_are_refused():
    raw = _raw(intruders=[{"motion": "static", "position": [4.0, 6.0], "phase": 1.0, "forged_offset": [2.0, 2.0]}])
    assert _message(parse_scenario, raw) == ("intruders[0].phase applies to motion 'circular' only; "
                                             "got 1.0 with motion 'static'")
    raw = _raw(leader={"motion": "stationary", "velocity": [0.1, 0.1]})
    assert _message(parse_scenario, raw) == ("leader.velocity applies to motion 'constant_velocity' only; "
                                             "got [0.1, 0.1] with motion 'stationary'")
    raw = _raw(leader={"motion": "waypoints", "waypoints": [[1.0, 1.0]], "speed": 0.2, "goal": [6.0, 6.0]})
    assert _message(parse_scenario, raw) == ("leader.goal applies to motion 'constant_velocity' only; "
                                             "got [6.0, 6.0] with motion 'waypoints'")


def test_fields_of_another_motion_from_python_compare_with_the_default():
    s = load_scenario("paper-linear")
    bad = ObstacleConfig(motion="linear", velocity=(-0.1, -0.1), radius=3.0)
    assert _message(s.replace, obstacles=(bad,)) == ("obstacles[0].radius applies to motion 'circular' only; "
                                                     "got 3.0 with motion 'linear'")
    assert _message(s.replace, leader=dataclasses.replace(s.leader, motion="stationary", goal=None)) == (
        "leader.velocity applies to motion 'constant_velocity' only; got (0.1, 0.1) with motion 'stationary'")
    # the fields shared by every motion, and those at their defaults, are fine
    ok = ObstacleConfig(motion="static", position=(1.0, 2.0), collision_radius=0.3)
    assert s.replace(obstacles=(ok,)).obstacles == (ok,)


# --- the resolved file and overrides --------------------------------------------------------


@pytest.mark.parametrize("name", BUILTINS)
def test_the_resolved_file_writes_the_motion_s_own_fields_only(name):
    s = load_scenario(name)
    raw = tomllib.loads(dumps(s))
    assert parse_scenario(raw) == s
    shared = {"motion", "collision_radius"}
    own = {"linear": {"position", "velocity", "start_time", "bounce"},
           "circular": {"center", "radius", "angular_velocity", "phase", "bounce"}}
    for table, o in zip(raw["obstacles"], s.obstacles):
        assert set(table) == shared | own[o.motion]
    assert set(raw["leader"]) == {"motion", "velocity", "start_time", "goal", "tracking_gain"}


def test_an_override_that_switches_the_motion_drops_the_old_motion_s_fields():
    s = load_scenario("paper-circular")
    w = with_overrides(s, {"obstacles.0.motion": "linear", "obstacles.0.velocity": [0.1, 0.0]})
    o = w.obstacles[0]
    assert (o.motion, o.velocity, o.radius, o.center) == ("linear", (0.1, 0.0), None, (0.0, 0.0))
    # a field of another motion given with the switch is still refused
    assert _message(with_overrides, s, {"obstacles.0.motion": "linear", "obstacles.0.velocity": [0.1, 0.0],
                                        "obstacles.0.phase": 1.0}) == (
        "obstacles[0].phase applies to motion 'circular' only; got 1.0 with motion 'linear'")
    # without the switch, the file's fields stay, so a missing velocity is said
    assert _message(load_scenario, "paper-circular", {"obstacles.0.motion": "linear"}) == (
        "obstacles[0].velocity must be given for motion 'linear'; got nothing")
    lead = load_scenario("paper-linear", {"leader.motion": "stationary"}).leader
    assert (lead.motion, lead.velocity, lead.goal) == ("stationary", None, None)


def test_tables_without_a_motion_are_left_alone():
    # [[failures]] has no motion: nothing to check, from a file or from Python
    s = load_scenario("paper-linear", {"failures": [{"agent": 2, "time": 1.0, "mode": "stop_moving"}]})
    assert s.failures[0].agent == 2
    assert dataclasses.replace(s).replace(name="again").failures == s.failures
