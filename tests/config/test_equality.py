"""Frozen config dataclasses with array fields: a correct ==, a hash that agrees with it."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np

from reformation.config.scenario import (
    AgentsConfig,
    FormationConfig,
    dumps,
    load_scenario,
    parse_scenario,
    with_overrides,
)
from reformation.studies.swarm import lattice_swarm


def test_equal_scenarios_are_equal_and_hash_alike():
    a, b = load_scenario("paper-linear"), load_scenario("paper-linear")
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a.agents == b.agents and a.formation == b.formation and hash(a.formation) == hash(b.formation)
    s, t = lattice_swarm(100, 3), lattice_swarm(100, 3)
    assert s == t and hash(s) == hash(t)


def test_a_different_array_value_makes_them_differ():
    s = load_scenario("paper-linear")
    assert with_overrides(s, {"agents.positions.0": [1.0, -2.5]}) != s
    assert with_overrides(s, {"agents.offsets.4": [0.0, 0.1]}).agents != s.agents
    assert with_overrides(s, {"formation.adjacency.4": [0, 0, 1, 0, 0]}).formation != s.formation
    assert dataclasses.replace(s.agents, headings=None) != s.agents
    assert dataclasses.replace(s.agents, collision_radius=0.3) != s.agents
    sw = lattice_swarm(9, 0)
    assert with_overrides(sw, {"formation.arcs": sw.formation.arcs[:-1]}).formation != sw.formation


def test_equal_values_of_other_dtypes_or_shapes():
    f = FormationConfig(adjacency=[[0, 1], [1, 0]])
    assert f == FormationConfig(adjacency=np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert AgentsConfig(positions=[[0.0, 0.0]]) != AgentsConfig(positions=[[0.0, 0.0], [0.0, 0.0]])
    assert (AgentsConfig(positions=[[0.0, 0.0]]) == "agents") is False
    assert AgentsConfig(positions=[[-0.0, 0.0]]) == AgentsConfig(positions=[[0.0, 0.0]])
    assert hash(AgentsConfig(positions=[[-0.0, 0.0]])) == hash(AgentsConfig(positions=[[0.0, 0.0]]))


def test_round_trip_through_toml_is_equal():
    for s in (load_scenario("paper-circular"), lattice_swarm(30, 4), load_scenario("paper-linear", {"agents.preset": "gritsbot"})):
        assert parse_scenario(tomllib.loads(dumps(s))) == s


def test_copies_and_pickles_stay_immutable():
    import copy
    import pickle

    s = lattice_swarm(9, 1)
    s.formation.arc_array()
    assert copy.deepcopy(s) == s and copy.deepcopy(s.agents) is s.agents and copy.copy(s.formation) is s.formation
    u = pickle.loads(pickle.dumps(s))
    assert u == s
    assert not (u.agents.positions.flags.writeable or u.agents.offsets.flags.writeable or u.formation.arcs.flags.writeable)
    np.testing.assert_array_equal(u.formation.arc_array(), s.formation.arc_array())
