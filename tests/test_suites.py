"""Scenario suites: reproducible from the seed, validated, with the documented geometry."""

import numpy as np
import pytest

from reformation.config.scenario import load_scenario, parse_scenario, scenario_to_dict
from reformation.studies.suites import PAPER_NOISE_STD, make_suite, suite_names
from reformation.topology.resilience import step_bound_spectral
from reformation.config.validation import InputError


def _dicts(suite):
    return [(label, k, scenario_to_dict(s)) for label, k, s in suite]


@pytest.mark.parametrize("name", suite_names())
def test_same_seed_same_scenarios(name):
    assert _dicts(make_suite(name, seeds=2, seed=3)) == _dicts(make_suite(name, seeds=2, seed=3))


@pytest.mark.parametrize("name", suite_names())
def test_different_seed_different_scenarios(name):
    assert _dicts(make_suite(name, seeds=2, seed=0)) != _dicts(make_suite(name, seeds=2, seed=1))


@pytest.mark.parametrize("name", suite_names())
def test_more_seeds_extend_fewer(name):
    few, many = _dicts(make_suite(name, seeds=1, seed=5)), _dicts(make_suite(name, seeds=2, seed=5))
    assert few == [item for item in many if item[1] == 0]


@pytest.mark.parametrize("name", suite_names())
def test_every_scenario_validates_and_is_stable(name):
    suite = make_suite(name, seeds=3, seed=0)
    assert [k for _, k, _ in suite] == [0, 1, 2] * (len(suite) // 3)
    for _, _, s in suite:
        assert parse_scenario(scenario_to_dict(s)) == s                  # round trip through the validator
        assert s.simulation.dt == 0.05 and s.formation.gain == 1.0 and not s.simulation.allow_unstable
        assert s.formation.gain * s.simulation.dt < step_bound_spectral(s.formation.matrix, s.agents.leader_index)
        assert 30.0 <= s.simulation.duration <= 200.0
        assert s.obstacles


def test_paper_suite_is_the_builtins_then_noisy_replicates():
    suite = make_suite("paper", seeds=2)
    for label, k, s in suite:
        builtin = load_scenario(label)
        assert s.sensing.noise_std == (PAPER_NOISE_STD if k else 0.0)
        same = s.replace(name=builtin.name, simulation=builtin.simulation, sensing=builtin.sensing)
        assert same == builtin                                             # only name, seed and noise differ


def test_encounter_geometry():
    """Nominal motion (no avoidance): closest leader-obstacle distance is the drawn |miss| <= 0.6 m,
    reached after the start and before the end; the obstacle starts out of detection range."""
    for label, _, s in make_suite("encounters", seeds=4, seed=2):
        assert s.agents.count == 2 and len(s.obstacles) == 1
        o = s.obstacles[0]
        p0, v = np.subtract(o.position, s.agents.positions[0]), np.subtract(o.velocity, s.leader.velocity)
        t_close = -(p0 @ v) / (v @ v)
        miss = np.linalg.norm(p0 + t_close * v)
        assert miss <= 0.6 + 1e-9 and np.linalg.norm(p0) > s.sensing.detection_radius
        assert 0 < t_close < s.simulation.duration
        heading = np.asarray(s.leader.velocity) / np.linalg.norm(s.leader.velocity)
        cosine = np.asarray(o.velocity) @ heading / np.linalg.norm(o.velocity)
        expected = {"head-on": -1.0, "crossing": 0.0, "overtaking": 1.0}[label]
        assert cosine == pytest.approx(expected, abs=1e-9)
        if label == "overtaking":
            assert np.linalg.norm(o.velocity) < np.linalg.norm(s.leader.velocity)


def test_crowd_uses_the_paper_formation():
    base = load_scenario("paper-linear")
    for _, _, s in make_suite("crowd", seeds=4):
        assert 4 <= len(s.obstacles) <= 8
        assert all(o.motion == "linear" for o in s.obstacles)
        assert (s.agents, s.formation, s.leader, s.topology) == (base.agents, base.formation, base.leader, base.topology)


def test_unknown_suite_suggests():
    with pytest.raises(InputError, match="did you mean 'crowd'"):
        make_suite("crowds", seeds=1)


@pytest.mark.parametrize("seeds", [0, -1, 1.5, True])
def test_bad_seed_count(seeds):
    with pytest.raises(InputError, match="seeds must be an integer"):
        make_suite("paper", seeds=seeds)


@pytest.mark.parametrize("name", ["encounters", "crowd"])
def test_generated_suites_carry_no_law_parameters(name):
    """So that every law compared on them runs with its own defaults."""
    for _, _, s in make_suite(name, seeds=1):
        assert (s.avoidance.law, s.avoidance.params) == ("none", {})
