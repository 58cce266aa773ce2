"""Issue 14, item 3: a communication range below a desired link of A is refused.

``topology.comm_range = 1.0`` on paper-linear used to run, and its summary contradicted
itself (``links broken / recovered 0 / 0`` beside ``links down at end 10``): every arc of A
is longer than 1 m in the desired formation, so none could ever hold.
"""

from __future__ import annotations

import pytest

from reformation.config.scenario import builtin_names, load_scenario, validate
from reformation.config.validation import InputError
from reformation.studies.suites import make_suite, suite_names
from reformation.studies.swarm import lattice_swarm


def _message(fn, *args, **kwargs) -> str:
    with pytest.raises(InputError) as err:
        fn(*args, **kwargs)
    return str(err.value)


def test_comm_range_below_the_longest_desired_link_is_refused():
    assert _message(load_scenario, "paper-linear", {"topology.comm_range": 1.0}) == (
        "topology.comm_range must be at least the longest desired link of A (2.83 m, link 1-4) so the "
        "formation can hold its links; got 1.0")


def test_a_one_way_arc_is_named_as_an_arc():
    # paper-broken's offsets; a link both ways is "link i-j", a one-way arc "arc j->i" (j sends)
    A = [[0, 1, 1, 0, 0], [1, 0, 0, 0, 0], [1, 0, 0, 0, 1], [0, 0, 1, 0, 0], [0, 0, 0, 0, 0]]
    msg = _message(load_scenario, "paper-broken", {"formation.adjacency": A, "topology.comm_range": 1.8})
    assert msg == ("topology.comm_range must be at least the longest desired link of A (2.4 m, link 1-3) so the "
                   "formation can hold its links; got 1.8")
    A = [[0, 1, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 0, 1], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]
    msg = _message(load_scenario, "paper-broken", {"formation.adjacency": A, "topology.comm_range": 1.8})
    assert msg == ("topology.comm_range must be at least the longest desired link of A (1.92 m, arc 5->3) so the "
                   "formation can hold its links; got 1.8")


def test_a_range_equal_to_the_longest_link_is_enough():
    r = (1.5 ** 2 + 2.4 ** 2) ** 0.5                        # the longest desired link, 2.83 m
    s = load_scenario("paper-linear", {"topology.comm_range": r})
    assert s.topology.comm_range == r


def test_arcs_and_python_objects_are_checked_too():
    s = lattice_swarm(9, 0)                      # spacing 2 m, diagonals 2.83 m, R_c = 3.2 m
    assert _message(s.replace, topology=type(s.topology)(comm_range=2.5)).startswith(
        "topology.comm_range must be at least the longest desired link of A (2.83 m, ")


def test_the_built_ins_suites_and_swarms_hold_their_links():
    for name in builtin_names():
        validate(load_scenario(name))
    for name in suite_names():
        assert make_suite(name, seeds=2)
    for n in (2, 9, 50, 401):
        lattice_swarm(n, 3)
