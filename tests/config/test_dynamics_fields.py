"""The dynamics fields of [agents]: dynamics, headings, the limits, velocity_gain, preset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reformation.config.scenario import (
    PRESETS,
    AgentsConfig,
    load_scenario,
    scenario_to_dict,
)
from reformation.config.validation import InputError

PAPER_HEADINGS = [0.0, 0.0, math.pi / 4, -math.pi / 4, math.pi / 2]
GRITSBOT_TURN = 2 * (0.016 / 0.11) * (0.2 / 0.016)          # Robotarium: 2 (r / d) (v_max / r)


def test_defaults():
    a = load_scenario("paper-linear").agents
    assert (a.dynamics, a.projection_distance, a.max_speed, a.max_turn_rate, a.max_acceleration, a.velocity_gain,
            a.preset) == ("single_integrator", 0.05, None, None, None, 5.0, None)
    assert AgentsConfig().headings is None
    assert load_scenario("paper-linear", {"agents.headings": [0.1] * 5}).agents.headings.tolist() == [0.1] * 5


@pytest.mark.parametrize("name", ["paper-linear", "paper-circular", "paper-broken"])
def test_paper_headings(name):
    s = load_scenario(name)
    assert s.agents.headings.tolist() == PAPER_HEADINGS
    # the paper's [x y theta] rows, in the file's agent order
    assert s.agents.positions.tolist() == [[1.0, -2.0], [-2.0, 1.0], [1.0, 1.0], [-2.0, -1.0], [-1.0, -1.0]]


def test_every_field_is_documented():
    import dataclasses

    for f in dataclasses.fields(AgentsConfig):
        assert f.metadata.get("doc"), f.name


def test_gritsbot_preset_and_what_the_file_gives_wins():
    a = load_scenario("paper-linear", {"agents.preset": "gritsbot", "agents.dynamics": "unicycle"}).agents
    assert (a.max_speed, a.max_turn_rate, a.projection_distance) == (0.2, GRITSBOT_TURN, 0.05)
    assert a.max_turn_rate == pytest.approx(3.64, abs=0.005)
    a = load_scenario("paper-linear", {"agents.preset": "gritsbot", "agents.max_speed": 0.1,
                                       "agents.projection_distance": 0.03}).agents
    assert (a.max_speed, a.max_turn_rate, a.projection_distance) == (0.1, GRITSBOT_TURN, 0.03)
    assert AgentsConfig(positions=[[0.0, 0.0]], preset="gritsbot").max_speed == 0.2      # from Python too
    assert set(PRESETS) == {"gritsbot"}


def test_gritsbot_matches_the_dynamics_package():
    unicycle = pytest.importorskip("reformation.dynamics.unicycle")
    assert {k: PRESETS["gritsbot"][k] for k in unicycle.GRITSBOT} == unicycle.GRITSBOT


def test_the_resolved_file_keeps_the_preset_values():
    raw = scenario_to_dict(load_scenario("paper-linear", {"agents.preset": "gritsbot"}))["agents"]
    assert (raw["preset"], raw["max_speed"], raw["max_turn_rate"]) == ("gritsbot", 0.2, GRITSBOT_TURN)
    raw = scenario_to_dict(load_scenario("paper-linear"))["agents"]
    assert "preset" not in raw and "max_speed" not in raw          # absent: no limit (TOML has no null)


@pytest.mark.parametrize("override, message", [
    ({"agents.dynamics": "unicycel"}, ("agents.dynamics must be one of double_integrator, single_integrator, unicycle; "
                                      "got 'unicycel'; did you mean 'unicycle'?")),
    ({"agents.dynamics": 3}, "agents.dynamics must be one of double_integrator, single_integrator, unicycle; got 3"),
    ({"agents.headings": [0.0, 1.0, 2.0]}, "agents.headings must have one angle per agent (5); got 3"),
    ({"agents.headings": [math.nan, 0, 0, 0, 0]}, "agents.headings must be finite; got [nan, 0, 0, 0, 0]"),
    ({"agents.headings": [[0.0, 0.0]] * 5}, "agents.headings must be a 1-D array; got shape (5, 2)"),
    ({"agents.headings": "abc"}, "agents.headings must be numeric; got 'abc'"),
    ({"agents.max_speed": -1}, "agents.max_speed must be > 0; got -1"),
    ({"agents.max_speed": math.inf}, "agents.max_speed must be a finite number; got inf"),
    ({"agents.max_turn_rate": 0.0}, "agents.max_turn_rate must be > 0; got 0.0"),
    ({"agents.max_acceleration": True}, "agents.max_acceleration must be a finite number; got True"),
    ({"agents.projection_distance": "x"}, "agents.projection_distance must be a finite number; got 'x'"),
    ({"agents.velocity_gain": 0}, "agents.velocity_gain must be > 0; got 0"),
    ({"agents.preset": "gritbot"}, "agents.preset must be one of gritsbot; got 'gritbot'; did you mean 'gritsbot'?"),
    ({"agents.dynamic": "unicycle"}, ("unknown key 'agents.dynamic' in override 'agents.dynamic'; did you mean "
                                     "'dynamics'? (valid: positions, offsets, leader, collision_radius, dynamics, headings, projection_distance, "
                                     "max_speed, max_turn_rate, max_acceleration, velocity_gain, preset, non_reactive)")),
])
def test_exact_messages(override, message):
    with pytest.raises(InputError) as err:
        load_scenario("paper-linear", override)
    assert str(err.value) == message


def test_the_single_integrator_ignores_headings():
    from reformation.sim import simulate

    short = {"simulation.duration": 3.0}
    a = simulate(load_scenario("paper-linear", short), record=True)
    b = simulate(load_scenario("paper-linear", {**short, "agents.headings": [1.0, 2.0, 3.0, -1.0, 0.5]}), record=True)
    assert a.metrics == b.metrics
    np.testing.assert_array_equal(a.trajectory["positions"], b.trajectory["positions"])

