"""agents.positions, agents.offsets, agents.headings, formation.adjacency and formation.arcs
are held as read-only NumPy arrays; equality, hashing and the TOML-ready dict still work."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from reformation.config.scenario import (
    AgentsConfig,
    FormationConfig,
    Scenario,
    apply_overrides,
    dumps,
    load_scenario,
    parse_scenario,
    scenario_to_dict,
    validate,
    with_overrides,
)
from reformation.config.validation import InputError
from reformation.studies.swarm import lattice_swarm


def _no_arrays(node):
    if isinstance(node, dict):
        return all(_no_arrays(v) for v in node.values())
    if isinstance(node, list):
        return all(_no_arrays(v) for v in node)
    return not isinstance(node, (np.ndarray, np.generic, tuple))


def test_fields_are_read_only_arrays():
    s = load_scenario("paper-linear")
    for arr, dtype, shape in [(s.agents.positions, np.float64, (5, 2)), (s.agents.offsets, np.float64, (5, 2)),
                              (s.agents.headings, np.float64, (5,)), (s.formation.adjacency, np.int8, (5, 5)),
                              (s.formation.arcs, np.int64, (0, 2))]:
        assert isinstance(arr, np.ndarray) and arr.dtype == dtype and arr.shape == shape
        assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        s.agents.positions[0, 0] = 9.0
    with pytest.raises(ValueError, match="read-only"):
        s.formation.adjacency[0, 1] = 0
    sw = lattice_swarm(9, 0)
    assert sw.formation.arcs.dtype == np.int64 and not sw.formation.arcs.flags.writeable
    assert sw.formation.adjacency.shape == (0, 0)


def test_empty_arrays_behave_like_the_empty_tuple():
    s = load_scenario("paper-linear")
    assert len(s.formation.arcs) == 0 and s.formation.arcs.size == 0 and s.formation.arcs.tolist() == []
    assert s.formation.field_name == "formation.adjacency"
    sw = lattice_swarm(9, 0)
    assert len(sw.formation.adjacency) == 0 and sw.formation.field_name == "formation.arcs"
    assert scenario_to_dict(sw)["formation"]["adjacency"] == [] and scenario_to_dict(s)["formation"]["arcs"] == []


@pytest.mark.parametrize("name", ["paper-linear", "paper-circular", "paper-broken"])
def test_scenario_to_dict_gives_plain_lists(name):
    raw = scenario_to_dict(load_scenario(name))
    assert _no_arrays(raw)
    assert raw["agents"]["positions"][0] == [1.0, -2.0] and type(raw["agents"]["positions"][0][0]) is float
    assert all(type(x) is int for row in raw["formation"]["adjacency"] for x in row)
    assert raw["agents"]["headings"] == [0.0, 0.0, math.pi / 4, -math.pi / 4, math.pi / 2]
    assert tomllib.loads(dumps(load_scenario(name))) == raw


def test_arcs_round_trip_as_plain_ints_in_the_given_order():
    s = lattice_swarm(9, 1)
    raw = scenario_to_dict(s)
    assert _no_arrays(raw) and all(type(x) is int for pair in raw["formation"]["arcs"] for x in pair)
    assert raw["formation"]["arcs"] == s.formation.arcs.tolist()
    assert parse_scenario(tomllib.loads(dumps(s))) == s


def test_arc_array_is_sorted_0_based_and_a_fresh_copy():
    s = lattice_swarm(16, 0)
    a = s.formation.arc_array()
    assert a.flags.writeable and a.dtype == np.intp
    expect = np.asarray(s.formation.arcs) - 1
    np.testing.assert_array_equal(a, expect[np.lexsort((expect[:, 1], expect[:, 0]))])
    a[:] = 0                                                  # the caller's copy: the scenario keeps its arcs
    np.testing.assert_array_equal(s.formation.arc_array(), expect[np.lexsort((expect[:, 1], expect[:, 0]))])
    A = s.adjacency_matrix()
    assert A.shape == (16, 16) and A.flags.writeable and A.sum() == len(s.formation.arcs)


def test_the_caller_s_arrays_are_copied():
    raw = scenario_to_dict(load_scenario("paper-linear"))
    pos = np.array(raw["agents"]["positions"])
    raw["agents"]["positions"] = pos
    s = parse_scenario(raw)
    pos[0] = [7.0, 7.0]
    assert s.agents.positions[0].tolist() == [1.0, -2.0]


def test_lists_and_arrays_give_equal_scenarios():
    raw = scenario_to_dict(lattice_swarm(25, 2))
    arr = {**raw, "agents": {**raw["agents"], "positions": np.array(raw["agents"]["positions"]),
                             "offsets": np.array(raw["agents"]["offsets"])},
           "formation": {**raw["formation"], "arcs": np.array(raw["formation"]["arcs"])}}
    assert parse_scenario(arr) == parse_scenario(raw)


def test_overrides_into_an_array_field():
    s = load_scenario("paper-linear")
    t = with_overrides(s, {"agents.positions.0": [9.0, -9.0], "formation.adjacency.4": [0, 0, 1, 0, 0]})
    assert t.agents.positions[0].tolist() == [9.0, -9.0] and t.agents.positions[1:].tolist() == s.agents.positions[1:].tolist()
    assert t.formation.adjacency[4].tolist() == [0, 0, 1, 0, 0]
    assert s.agents.positions[0].tolist() == [1.0, -2.0] and s.formation.adjacency[4].tolist() == [0] * 5
    with pytest.raises(InputError) as err:
        with_overrides(s, {"agents.positions.1": [1.0, 2.0, 3.0]})
    assert str(err.value) == ("agents.positions must be numeric with shape (*, 2); got "
                              "[[1.0, -2.0], [1.0, 2.0, 3.0], [1.0, 1.0], [-2.0, -1.0], [-1.0, -1.0]]")


def test_apply_overrides_copies_lists_and_shares_read_only_arrays():
    arr = np.zeros((2, 2))
    arr.setflags(write=False)
    raw = {"agents": {"positions": arr, "list": [[1, 2], [3, 4]]}}
    out = apply_overrides(raw, {"agents.list.0.1": 9, "agents.leader": 2})
    assert out["agents"]["positions"] is arr                # immutable: shared
    assert out["agents"]["list"] == [[1, 9], [3, 4]] and raw["agents"]["list"] == [[1, 2], [3, 4]]
    assert "leader" not in raw["agents"]
    out = apply_overrides(raw, {"agents.positions.0": [5.0, 5.0]})   # into the array: its list, a copy
    assert out["agents"]["positions"] == [[5.0, 5.0], [0.0, 0.0]] and arr.tolist() == [[0.0, 0.0]] * 2


def test_python_construction_holds_arrays_and_checks_them():
    a = AgentsConfig(positions=[[0, 0], [1, 1]], offsets=((0.0, 0.0), (1.0, 1.0)), headings=[0.0, 1.0])
    assert isinstance(a.positions, np.ndarray) and not a.positions.flags.writeable and a.positions.dtype == float
    assert isinstance(a.headings, np.ndarray) and a.count == 2
    f = FormationConfig(arcs=[[2, 1]])
    assert f.arcs.tolist() == [[2, 1]] and f.adjacency.shape == (0, 0)
    f = FormationConfig(adjacency=[[0, 1], [1, 0]])
    assert f.adjacency.dtype == np.int8 and f.matrix.tolist() == [[0, 1], [1, 0]]
    with pytest.raises(InputError) as err:
        FormationConfig(arcs=[[1, 1]])
    assert str(err.value) == "formation.arcs must have no self-loop [i, i]; got [1, 1]"
    with pytest.raises(InputError) as err:
        AgentsConfig(positions=[[0.0, math.nan]])
    assert str(err.value) == "agents.positions must be finite; got [[0.0, nan]]"
    s = Scenario(agents=a, formation=FormationConfig(adjacency=[[0, 0], [1, 0]]))
    assert validate(s) is s


def test_validate_of_a_python_built_scenario_still_checks_every_field():
    s = load_scenario("paper-linear")
    bad = dataclasses.replace(s, agents=dataclasses.replace(s.agents, leader=9))
    with pytest.raises(InputError) as err:
        validate(bad)
    assert str(err.value) == "agents.leader must be between 1 and 5; got 9"
    with pytest.raises(InputError) as err:
        s.replace(formation=dataclasses.replace(s.formation, gain=-1.0))
    assert str(err.value) == "formation.gain must be > 0; got -1.0"
    with pytest.raises(InputError) as err:
        validate(dataclasses.replace(s, agents=dataclasses.replace(s.agents, headings=np.zeros(4))))
    assert str(err.value) == "agents.headings must have one angle per agent (5); got 4"


def test_neither_adjacency_nor_arcs_message_is_unchanged():
    with pytest.raises(InputError) as err:
        load_scenario("paper-linear", {"formation.adjacency": []})
    assert str(err.value) == "formation.adjacency must be 5 x 5 (one row per agent); got shape (0,)"


def test_a_read_only_array_of_the_caller_s_is_validated_and_copied_too():
    mine = np.array([[0, 0], [1, 1]])
    mine.setflags(write=False)
    a = AgentsConfig(positions=mine)
    assert a.positions is not mine and a.positions.dtype == np.float64 and not a.positions.flags.writeable
    bad = np.array([[0.0, 0.0, 0.0]])
    bad.setflags(write=False)
    with pytest.raises(InputError) as err:
        AgentsConfig(positions=bad)
    assert str(err.value) == "agents.positions must have shape (*, 2); got shape (1, 3)"
    held = load_scenario("paper-linear").agents
    assert dataclasses.replace(held, leader=1).positions is held.positions      # a validated array: no copy
