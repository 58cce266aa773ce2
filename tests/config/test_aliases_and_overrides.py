"""Issue 14, item 4: one vocabulary, and overrides that say they are overrides.

Obstacles said ``static`` where the leader said ``stationary``; ``--set
'obstacles[0].motion=...'`` answered ``unknown key 'obstacles[0]' in hex7.toml`` (blaming
the file, while only ``obstacles.0.motion`` worked); ``feedforward``, ``record_every``,
``neighbor_search`` and the ``waypoints`` motion were in no built-in file.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest

from reformation.config.scenario import (
    LeaderConfig, ObstacleConfig, apply_overrides, builtin_names, dumps, load_scenario, scenario_to_dict,
)

from errors import one_line_error


_message = one_line_error


# --- static / stationary -------------------------------------------------------------------


def test_static_and_stationary_are_synonyms_in_both_tables():
    s = load_scenario("paper-linear", {"obstacles.0.motion": "stationary", "leader.motion": "static"})
    assert s.obstacles[0].motion == "static" and s.leader.motion == "stationary"     # the canonical words
    raw = tomllib.loads(dumps(s))
    assert raw["obstacles"][0]["motion"] == "static" and raw["leader"]["motion"] == "stationary"
    assert ObstacleConfig(motion="stationary").motion == "static"                    # from Python too
    assert LeaderConfig(motion="static").motion == "stationary"


def test_the_motion_message_lists_both_words():
    assert _message(load_scenario, "paper-linear", {"obstacles.0.motion": "statik"}) == (
        "obstacles[0].motion must be one of static (or stationary), linear, circular, waypoints, patrol, loop, "
        "profile, random_walk; got 'statik'; did you mean 'static'?")
    assert _message(load_scenario, "paper-linear", {"leader.motion": "stationnary"}) == (
        "leader.motion must be one of stationary (or static), constant_velocity, waypoints; "
        "got 'stationnary'; did you mean 'stationary'?")


# --- obstacles[0].motion --------------------------------------------------------------------


def test_brackets_index_a_list_as_the_dotted_index_does():
    raw = scenario_to_dict(load_scenario("paper-linear"))
    dotted = apply_overrides(raw, {"obstacles.0.velocity": [0.2, 0.0], "agents.positions.1": [0.0, 0.0]})
    bracketed = apply_overrides(raw, {"obstacles[0].velocity": [0.2, 0.0], "agents.positions[1]": [0.0, 0.0]})
    assert bracketed == dotted
    s = load_scenario("paper-linear", {"obstacles[0].motion": "static", "formation.adjacency[4][0]": 0})
    assert s.obstacles[0].motion == "static" and s.obstacles[0].velocity is None


def test_set_with_brackets_from_the_command_line_words():
    from reformation.config.scenario import parse_assignments

    overrides = parse_assignments(["obstacles[0].motion=waypoints", "obstacles[0].waypoints=[[1.0, 1.0]]",
                                   "obstacles[0].speed=0.2"])
    o = load_scenario("paper-linear", overrides).obstacles[0]
    assert (o.motion, o.waypoints, o.speed, o.position, o.velocity) == (
        "waypoints", ((1.0, 1.0),), 0.2, (5.0, 7.0), None)


@pytest.mark.parametrize("key, message", [
    ("obstacle[0].motion", "unknown key 'obstacle' in override 'obstacle[0].motion'; did you mean 'obstacles'?"),
    ("simulation.dtt", "unknown key 'simulation.dtt' in override 'simulation.dtt'; did you mean 'dt'?"),
    ("obstacles[0].moton", "unknown key 'obstacles[0].moton' in override 'obstacles[0].moton'; "
                           "did you mean 'motion'?"),
    ("avoidance.gian", "unknown key 'avoidance.gian' in override 'avoidance.gian' for law 'paper'; "
                       "did you mean 'gain'?"),
])
def test_an_unknown_override_key_names_the_override_not_the_file(key, message):
    msg = _message(load_scenario, "paper-linear", {key: 1.0})
    assert msg.startswith(message), msg
    assert "in paper-linear" not in msg


def test_an_unknown_key_of_the_file_still_names_the_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(dumps(load_scenario("paper-linear")) + "\n[metrcs]\nsettle_tolerance = 0.1\n")
    assert f"unknown key 'metrcs' in {path}" in _message(load_scenario, path, {"simulation.dt": 0.05})


def test_a_bad_index_in_brackets_is_one_line():
    msg = _message(load_scenario, "paper-linear", {"obstacles[3].motion": "static"})
    assert msg == "override key 'obstacles[3].motion' must index an existing item (0 to 0); got '3'"


# --- the built-in files show the keys they leave at their defaults ----------------------------


@pytest.mark.parametrize("name", builtin_names())
def test_built_in_files_document_the_quiet_keys(name):
    text = (resources.files("reformation.config") / "scenarios" / f"{name}.toml").read_text()
    for word in ("record_every", "neighbor_search", "feedforward", "waypoints", "stationary",
                 "docs/scenario.md"):
        assert word in text, word
