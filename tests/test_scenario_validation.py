"""Scenario files and their validation (scenario.py, validation.py)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from reformation.config.scenario import (
    Scenario, apply_overrides, builtin_names, dumps, load_scenario, parse_scenario, scenario_to_dict,
    with_overrides,
)
from reformation.config.validation import InputError
from reformation.sim import build_model

BUILTINS = ["corridor", "doorway", "encounter", "paper-broken", "paper-circular", "paper-linear", "two-formations"]


def raw_of(name):
    return scenario_to_dict(load_scenario(name))


def test_builtin_names():
    assert builtin_names() == BUILTINS


PAPER = [name for name in BUILTINS if name.startswith("paper-")]


@pytest.mark.parametrize("name", PAPER)
def test_load_builtin(name):
    s = load_scenario(name)
    assert isinstance(s, Scenario) and s.name == name
    # The paper's scenarios. Values quoted from the paper (and the scenario files): 5 agents, leader 5, eta = 0.5,
    # R = 1, r = 0.8, q = 0.5, eps = 1, dt = 0.05, R_c = 3.
    assert s.agents.count == 5 and s.agents.leader == 5 and s.agents.leader_index == 4
    assert s.formation.gain == 1.0 and s.simulation.dt == 0.05
    assert s.sensing.detection_radius == 1.0 and s.topology.comm_range == 3.0
    law = s.avoidance.build()
    assert (law.gain, law.protection_radius, law.min_axis_distance) == (0.5, 0.8, 0.5)
    assert s.formation.matrix.shape == (5, 5)
    assert s.agents.positions[0].tolist() == [1.0, -2.0]


def _one_line_error(fn, *args, must_contain=()):
    with pytest.raises(InputError) as info:
        fn(*args)
    msg = str(info.value)
    assert "\n" not in msg, msg
    for part in must_contain:
        assert part in msg, f"{part!r} not in {msg!r}"
    return msg


# --- unknown keys: name the key and suggest the nearest valid one ----------------------------


@pytest.mark.parametrize(("override", "key", "hint"), [
    ({"simulaton": {"dt": 0.05}}, "simulaton", "did you mean 'simulation'?"),           # top level
    ({"simulation.dtt": 0.1}, "simulation.dtt", "did you mean 'dt'?"),                  # in a section
    ({"topology.comm_rang": 3.0}, "topology.comm_rang", "did you mean 'comm_range'?"),
    ({"obstacles.0.velocty": [1.0, 1.0]}, "obstacles[0].velocty", "did you mean 'velocity'?"),  # obstacle
    ({"avoidance.gian": 0.5}, "avoidance.gian", "did you mean 'gain'?"),                # avoidance table
    ({"avoidance.protection_radus": 0.5}, "avoidance.protection_radus", "did you mean 'protection_radius'?"),
])
def test_unknown_key_names_key_and_suggests(override, key, hint):
    _one_line_error(load_scenario, "paper-linear", override, must_contain=(key, hint))


# --- bad values: one line, naming the field ---------------------------------------------------

BAD = [
    ("negative dt", {"simulation.dt": -0.05}, "simulation.dt"),
    ("zero dt", {"simulation.dt": 0.0}, "simulation.dt"),
    ("NaN gain", {"formation.gain": math.nan}, "formation.gain"),
    ("inf gain", {"formation.gain": math.inf}, "formation.gain"),
    ("NaN avoidance gain", {"avoidance.gain": math.nan}, "avoidance.gain"),
    ("string gain", {"formation.gain": "1"}, "formation.gain"),
    ("bool seed", {"simulation.seed": True}, "simulation.seed"),
    ("comm_range 0", {"topology.comm_range": 0}, "topology.comm_range"),
    ("r = R", {"avoidance.protection_radius": 1.0}, "avoidance.protection_radius"),
    ("r > R", {"sensing.detection_radius": 0.5}, "avoidance.protection_radius"),
    ("non-square adjacency", {"formation.adjacency": [[0, 1, 1, 1, 1]] * 4}, "formation.adjacency"),
    ("ragged adjacency", {"formation.adjacency": [[0, 1], [1]]}, "formation.adjacency"),
    ("wrong-size adjacency", {"formation.adjacency": [[0, 1], [1, 0]]}, "formation.adjacency"),
    ("non-binary adjacency", {"formation.adjacency.4": [0, 0, 0, 0.5, 0]}, "formation.adjacency"),
    ("self loop", {"formation.adjacency.0": [1, 1, 1, 1, 1]}, "formation.adjacency"),
    ("leader 6 of 5", {"agents.leader": 6}, "agents.leader"),
    ("leader 0", {"agents.leader": 0}, "agents.leader"),
    ("offsets count", {"agents.offsets": [[0.0, 0.0]]}, "agents.offsets"),
    ("position not 2-D", {"agents.positions.0": [1.0, 2.0, 3.0]}, "agents.positions"),
    ("sampling_period 0.125 vs dt 0.05", {"sensing.sampling_period": 0.125}, "sensing.sampling_period"),
    ("sampling_period below dt", {"sensing.sampling_period": 0.025}, "sensing.sampling_period"),
    ("unknown sensing mode", {"sensing.mode": "orcale"}, "sensing.mode"),
    ("unknown cross sign", {"avoidance.cross_sign": "text"}, "avoidance.cross_sign"),
    ("negative noise", {"sensing.noise_std": -0.1}, "sensing.noise_std"),
    ("hysteresis >= R_c", {"topology.hysteresis": 3.0}, "topology.hysteresis"),
    ("obstacle velocity NaN", {"obstacles.0.velocity": [math.nan, 0.0]}, "obstacles[0].velocity"),
    ("goal off the ray", {"leader.goal": [6.0, -6.0]}, "leader.goal"),
    ("unstable tracking gain", {"leader.tracking_gain": 40.0}, "leader.tracking_gain"),  # 40 * 0.05 = 2 >= 2
    ("section not a table", {"simulation": 5}, "simulation"),
    ("avoidance not a table", {"avoidance": "paper"}, "avoidance"),
    ("obstacles not an array", {"obstacles": {"motion": "static"}}, "obstacles"),
    ("obstacle not a table", {"obstacles.0": 5}, "obstacles[0]"),
    ("waypoints without speed", {"obstacles.0.motion": "waypoints", "obstacles.0.waypoints": [[1.0, 1.0]]},
     "obstacles[0].speed"),
    ("law name not a string", {"avoidance.law": 3}, "avoidance.law"),
]


@pytest.mark.parametrize(("case", "override", "field"), BAD, ids=[b[0] for b in BAD])
def test_bad_value_one_line_naming_field(case, override, field):
    _one_line_error(load_scenario, "paper-linear", override, must_contain=(field,))


# The graph checks need graph algorithms: build_model runs them (reformation.topology.checks),
# load_scenario does not.
GRAPH_BAD = [
    # Stability: for paper-linear the grounded Laplacian of A (agents 1-4) has the Rayleigh
    # quotient x'Lx/x'x = (4 + 3 + 2 * 1) / 2 = 4.5 at x = (1, 0, 0, -1), so lambda_max >= 4.5 and
    # the exact bound 2/lambda_max <= 0.444 < 9 * 0.05 = 0.45.
    ("unstable gain*dt", {"formation.gain": 9.0}, "formation.gain"),
    ("leader reaches nobody", {"formation.adjacency": [[0] * 5] * 5}, "formation.adjacency"),
]


@pytest.mark.parametrize(("case", "override", "field"), GRAPH_BAD, ids=[b[0] for b in GRAPH_BAD])
def test_bad_graph_one_line_naming_field_when_the_model_is_built(case, override, field):
    s = load_scenario("paper-linear", override)            # the fields are fine
    _one_line_error(build_model, s, must_contain=(field,))


def test_unknown_law_suggests_nearest():
    _one_line_error(load_scenario, "paper-linear", {"avoidance.law": "papr"}, must_contain=("did you mean 'paper'",))
    _one_line_error(lambda: load_scenario("paper-linear", law="corected"), must_contain=("did you mean 'corrected'",))


def test_unknown_law_message_names_field():
    _one_line_error(load_scenario, "paper-linear", {"avoidance.law": "papr"}, must_contain=("avoidance.law",))


@pytest.mark.parametrize("override", [
    {"formation.gain": 9.0, "simulation.allow_unstable": True},     # the override accepts it
    # Gershgorin: h < 1 / d_in,max = 1/4 is sufficient (agent 1 hears 4 agents): 4.9 * 0.05 = 0.245.
    {"formation.gain": 4.9},
    {"leader.tracking_gain": 40.0, "simulation.allow_unstable": True},
])
def test_allow_unstable_and_stable_steps_accepted(override):
    s = load_scenario("paper-linear", override)
    build_model(s)                                           # the graph checks pass too
    assert s.formation.gain == override.get("formation.gain", 1.0)
    assert s.leader.tracking_gain == override.get("leader.tracking_gain", 1.0)
    assert s.simulation.allow_unstable is override.get("simulation.allow_unstable", False)


@pytest.mark.parametrize(("period", "ratio"), [(0.15, 3), (0.05, 1), (0.3, 6)])
def test_sampling_period_multiple_of_dt_accepted_despite_rounding(period, ratio):
    # 0.15 / 0.05 = 2.9999999999999996 in floating point: still a multiple (3).
    s = load_scenario("paper-linear", {"sensing.sampling_period": period})
    assert round(s.sensing.sampling_period / s.simulation.dt) == ratio


def test_unstable_message_mentions_override():
    _one_line_error(build_model, load_scenario("paper-linear", {"formation.gain": 9.0}),
                    must_contain=("formation.gain", "simulation.dt", "allow_unstable"))


@pytest.mark.parametrize("text", [
    "name = \"x\"\n[simulation\ndt = 0.05\n",     # unclosed table header
    "name = \n",                                 # missing value
    "a = 1\na = 2\n",                            # duplicate key
])
def test_malformed_toml_raises_input_error(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    _one_line_error(load_scenario, path, must_contain=(str(path), "not valid TOML"))


def test_missing_file_and_unknown_builtin(tmp_path):
    _one_line_error(load_scenario, tmp_path / "nope.toml", must_contain=("nope.toml",))
    _one_line_error(load_scenario, "paper-linaer", must_contain=("did you mean 'paper-linear'",))


def test_toml_file_from_disk(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(dumps(load_scenario("paper-linear")).replace('name = "paper-linear"', 'name = "mine"'))
    s = load_scenario(path, {"topology.comm_range": 4.0})
    assert s.name == "mine" and s.topology.comm_range == 4.0


def test_unknown_key_in_toml_file(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text(dumps(load_scenario("paper-linear")) + "\n[metrcs]\nsettle_tolerance = 0.1\n")
    _one_line_error(load_scenario, path, must_contain=("metrcs", "did you mean 'metrics'?"))


# --- overrides ------------------------------------------------------------------------------


def test_apply_overrides_dotted_and_list_index():
    raw = {"a": {"b": 1}, "obstacles": [{"v": [0, 0]}, {"v": [1, 1]}]}
    out = apply_overrides(raw, {"a.b": 2, "a.c.d": 3, "obstacles.1.v": [5, 5], "obstacles.0.v.1": 9})
    assert out == {"a": {"b": 2, "c": {"d": 3}}, "obstacles": [{"v": [0, 9]}, {"v": [5, 5]}]}
    assert raw == {"a": {"b": 1}, "obstacles": [{"v": [0, 0]}, {"v": [1, 1]}]}    # input untouched


@pytest.mark.parametrize("key", ["obstacles.3.velocity", "obstacles.x.velocity", "a..b", "simulation.dt.x"])
def test_apply_overrides_bad_keys(key):
    raw = raw_of("paper-linear")
    with pytest.raises(InputError) as info:
        apply_overrides(raw, {key: 1.0})
    assert "\n" not in str(info.value)


def test_with_overrides():
    s = load_scenario("paper-linear")
    t = with_overrides(s, {"avoidance.law": "corrected", "obstacles.0.velocity": [-0.2, -0.1],
                           "topology.comm_range": 3.5})
    assert t.avoidance.law == "corrected"
    assert t.obstacles[0].velocity == (-0.2, -0.1)
    assert t.topology.comm_range == 3.5
    assert s.topology.comm_range == 3.0          # original untouched
    _one_line_error(with_overrides, s, {"topology.comm_range": -1.0}, must_contain=("topology.comm_range",))


def test_with_overrides_can_switch_to_law_none():
    assert with_overrides(load_scenario("paper-linear"), {"avoidance.law": "none"}).avoidance.law == "none"


def test_load_with_law_switch_keeps_accepted_params():
    s = load_scenario("paper-linear", law="none")
    assert s.avoidance.law == "none"
    s = load_scenario("paper-linear", law="corrected")
    assert s.avoidance.build().gain == 0.5


# --- round trip -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUILTINS)
def test_dumps_parse_round_trip_is_a_fixed_point(name):
    # dumps(parse(dumps(s))) == dumps(s), and the laws built from both are equal.
    s = load_scenario(name)
    again = parse_scenario(tomllib.loads(dumps(s)), source=name)
    assert dumps(again) == dumps(s)
    assert again.avoidance.build() == s.avoidance.build()
    assert (again.simulation, again.agents, again.formation, again.leader, again.sensing, again.topology,
            again.obstacles, again.metrics) == (s.simulation, s.agents, s.formation, s.leader, s.sensing,
                                                s.topology, s.obstacles, s.metrics)
    np.testing.assert_array_equal(again.formation.matrix, s.formation.matrix)


@pytest.mark.parametrize("name", BUILTINS)
def test_dumps_parse_gives_equal_scenario(name):
    # Was a bug (parsed AvoidanceConfig.params kept only the keys the file gave, while dumps writes
    # every law parameter); parse_scenario now stores the resolved parameters.
    s = load_scenario(name)
    assert parse_scenario(tomllib.loads(dumps(s)), source=name) == s


def test_round_trip_of_edited_scenario_is_equal():
    # Built from a dump, params hold every law field, so a second round trip is exact.
    s = parse_scenario(tomllib.loads(dumps(load_scenario("paper-circular"))))
    t = with_overrides(s, {"topology.hysteresis": 0.25, "sensing.mode": "oracle"})
    assert parse_scenario(tomllib.loads(dumps(t))) == t
    # optional fields (waypoints) present, and leader goal absent (None is left out of the dump)
    w = with_overrides(s, {"obstacles.0.motion": "waypoints", "obstacles.0.waypoints": [[1.0, 1.0], [2.0, 2.0]],
                           "obstacles.0.speed": 0.5, "obstacles.0.loop": True, "leader.motion": "waypoints",
                           "leader.waypoints": [[0.0, 0.0]], "leader.speed": 0.2})
    assert w.obstacles[0].waypoints == ((1.0, 1.0), (2.0, 2.0))
    assert parse_scenario(tomllib.loads(dumps(w))) == w
