"""The built-in scenarios with walls and scripted formations: ``corridor``, ``doorway`` and
``two-formations``, each law's behaviour on them (docs/walls.md shows the same table).

The expected values are regression values: this implementation's results when the scenarios
were written (the NumPy engine, the compiled one for two-formations where it applies; they
agree). Counts and yes/no are compared exactly, distances to 1e-3 m (recorded to 4 decimals).
Besides the numbers, each row's story is asserted in words (who touches a wall, who gets
through)."""

from __future__ import annotations

import pytest

import reformation as rf
from reformation.config.scenario import with_overrides

# (scenario, law): collisions, wall collisions, agent collisions, deadlocked agents, formation
# restored, links broken, min clearance, min wall clearance, final formation error
EXPECTED = {
    ("corridor", "paper"): (2, 0, 0, 0, False, 0, 0.0278, 0.2684, 0.4616),
    ("corridor", "corrected"): (0, 0, 0, 0, False, 0, 0.4035, 0.4666, 0.1737),
    ("corridor", "apf"): (0, 0, 0, 0, True, 0, 0.3430, 0.6184, 0.0),
    ("corridor", "cbf"): (0, 0, 1, 2, False, 2, 0.5, 0.5, 7.6892),
    ("corridor", "orca"): (0, 0, 0, 0, True, 0, 0.35, 0.6497, 0.0),
    ("corridor", "none"): (1, 0, 0, 0, True, 0, 0.2001, 0.8, 0.0),
    ("doorway", "paper"): (0, 16, 0, 0, True, 0, None, -0.0999, 0.0),
    ("doorway", "corrected"): (0, 47, 0, 0, True, 0, None, -0.0997, 0.0),
    ("doorway", "apf"): (0, 0, 0, 0, True, 0, None, 0.1821, 0.0),
    ("doorway", "cbf"): (0, 0, 0, 5, False, 0, None, 0.5, 0.1496),
    ("doorway", "orca"): (0, 0, 0, 0, True, 0, None, 0.15, 0.0),
    ("doorway", "none"): (0, 8, 0, 0, True, 0, None, -0.1, 0.0),
    # two formations (two leaders), no obstacles: what counts is agent_collisions between them
    ("two-formations", "paper"): (0, 0, 11, 0, True, 0, None, None, 0.0),
    ("two-formations", "corrected"): (0, 0, 9, 0, True, 0, None, None, 0.0),
    ("two-formations", "apf"): (0, 0, 0, 0, True, 0, None, None, 0.0),
    ("two-formations", "cbf"): (0, 0, 0, 0, True, 0, None, None, 0.0),
    ("two-formations", "orca"): (0, 0, 0, 0, True, 0, None, None, 0.0),
    ("two-formations", "none"): (0, 0, 7, 0, True, 0, None, None, 0.0),
}
# two-formations: min_agent_separation and the peak formation error after settling of
# formation 1 and formation 2 (the same metric over each formation's agents, from its leader)
TWO_FORMATIONS = {
    "paper": (0.0048, 1.6521, 1.6521),
    "corrected": (0.0010, 1.1416, 1.1416),
    "apf": (0.2856, 0.7635, 0.7655),
    "cbf": (0.3925, 1.6041, 1.6151),
    "orca": (0.2927, 0.2915, 0.2640),
    "none": (0.0, 0.0, 0.0),
}
KEYS = ("collisions", "wall_collisions", "agent_collisions", "deadlocked_agents", "formation_restored",
        "links_broken", "min_clearance", "min_wall_clearance", "final_formation_error")

_RESULTS: dict = {}


def metrics(name, law):
    if (name, law) not in _RESULTS:
        s = with_overrides(rf.load_scenario(name), {"avoidance.law": law})
        _RESULTS[(name, law)] = rf.simulate(s, record=False).metrics
    return _RESULTS[(name, law)]


@pytest.mark.parametrize("name, law", list(EXPECTED))
def test_each_law_on_the_built_in_scenarios(name, law):
    m = metrics(name, law)
    for key, want in zip(KEYS, EXPECTED[(name, law)]):
        got = m[key]
        if want is None or isinstance(want, (bool, int)) and not isinstance(want, float):
            assert got == want, (key, got)
        else:
            assert got == pytest.approx(want, abs=1e-3), (key, got)


@pytest.mark.parametrize("law", list(TWO_FORMATIONS))
def test_each_law_on_two_formations(law):
    m = metrics("two-formations", law)
    separation, peak1, peak2 = TWO_FORMATIONS[law]
    assert m["min_agent_separation"] == pytest.approx(separation, abs=1e-3)
    assert m["peak_formation_error_after_settle_formation_1"] == pytest.approx(peak1, abs=1e-3)
    assert m["peak_formation_error_after_settle_formation_2"] == pytest.approx(peak2, abs=1e-3)
    assert m["peak_formation_error_after_settle"] == pytest.approx(max(peak1, peak2), abs=1e-3)
    for k in (1, 2):        # both start in formation, cross, and re-form, every arc up throughout
        assert m[f"settle_time_formation_{k}"] == 0.0 and m[f"formation_restored_formation_{k}"]
        assert m[f"max_simultaneous_outage_formation_{k}"] == 0


def test_the_stories():
    # ORCA's obstacle lines are hard: it never touches a wall, keeps its radius (0.15 m) and gets
    # every formation through, the doorway included, and re-formed
    for name in ("corridor", "doorway", "two-formations"):
        m = metrics(name, "orca")
        assert m["wall_collisions"] == m["collisions"] == m["agent_collisions"] == 0 and m["formation_restored"]
    # two formations crossing: the laws that keep a distance (apf, cbf, orca) cross without a contact
    # and deform on the way (peak error 0.26-1.6 m); the sign laws, each agent pushing sideways from
    # the other formation's agents as from obstacles, do not (contacts, down to 0.001-0.005 m); without
    # avoidance the two wedges, timed to meet, walk through each other (the leaders on one point at t = 45 s)
    for law in ("apf", "cbf", "orca"):
        m = metrics("two-formations", law)
        assert m["agent_collisions"] == 0 and m["min_agent_separation"] > 2 * 0.1 and m["formation_restored"]
    for law in ("paper", "corrected", "none"):
        m = metrics("two-formations", law)
        assert m["agent_collisions"] > 0 and m["min_agent_separation"] < 0.01 and m["formation_restored"]
    assert metrics("doorway", "orca")["min_wall_clearance"] >= 0.15 - 1e-9
    # the barrier filter keeps its 0.5 m from walls and obstacles: too much for the 0.8 m door
    # (every agent stuck at the funnel) and for the corridor's obstacle (two left behind)
    assert metrics("doorway", "cbf")["deadlocked_agents"] == 5 and not metrics("doorway", "cbf")["formation_restored"]
    assert metrics("corridor", "cbf")["min_clearance"] == pytest.approx(0.5)
    # the sign laws and no avoidance walk through the doorway's walls (their push is sideways)
    for law in ("paper", "corrected", "none"):
        assert metrics("doorway", law)["wall_collisions"] > 0 and metrics("doorway", law)["min_wall_clearance"] < 0


def test_a_smaller_safety_distance_takes_the_barrier_filter_through_the_door():
    m = rf.simulate(rf.load_scenario("doorway", {"avoidance.law": "cbf", "avoidance.safety_distance": 0.3}),
                    record=False).metrics
    assert m["deadlocked_agents"] == 0 and m["formation_restored"] and m["wall_collisions"] == 0
    assert m["min_wall_clearance"] == pytest.approx(0.3, abs=1e-6)


def test_the_built_ins_run_on_the_right_engine():
    for name, note in (("corridor", "walls"), ("doorway", "walls")):
        assert rf.simulate(rf.load_scenario(name, {"simulation.duration": 1.0}), record=False).engine_note.startswith(note)
    r = rf.simulate(rf.load_scenario("two-formations", {"simulation.duration": 1.0}), record=False)
    assert r.engine == "numpy" and r.engine_note.startswith("several formations (agents.leader = [1, 6]")
