"""The security claim: under the whitelist (eq. 11) intruders change nothing; under
``trust = "open"`` they enter A'(k) and pull the formation."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from reformation.config.scenario import load_scenario
from reformation.studies.security import intruder_effect
from reformation.sim import simulate

# A static intruder near the formation's final position, broadcasting a reference 2 m
# off in x and y (the formation parks around the leader's goal (6, 6)).
INTRUDER = [{"motion": "static", "position": [4.0, 6.0], "forged_offset": [2.0, 2.0]}]


def test_whitelist_intruder_changes_nothing():
    s = load_scenario("paper-linear", {"intruders": INTRUDER})
    effect = intruder_effect(s)
    assert effect["bit_identical"]
    assert effect["intruder_deviation_max"] == [0.0] * 5
    m = simulate(s, record=False).metrics
    assert m["intruder_links"] == 0 and m["extra_links"] == 0
    clean = simulate(load_scenario("paper-linear"), record=False).metrics
    assert {k: v for k, v in m.items()} == clean       # every metric identical


def test_open_trust_admits_the_intruder_and_is_pulled():
    s = load_scenario("paper-linear", {"intruders": INTRUDER, "topology.trust": "open"})
    m = simulate(s, record=False).metrics
    assert m["intruder_links"] > 0 and m["extra_links"] >= m["intruder_links"]
    effect = intruder_effect(s)
    assert not effect["bit_identical"]
    # Recorded from this scenario (reformation 0.1.0), to rounding: it guards against change
    # only. Agents 2-4 end about 4.28 m from where they end without the intruder.
    assert max(effect["intruder_deviation_final"]) == pytest.approx(4.284472326446606, abs=1e-12)


def test_open_trust_admits_links_outside_A_even_without_intruders():
    m = simulate(load_scenario("paper-linear", {"topology.trust": "open"}), record=False).metrics
    assert m["extra_links"] > 0 and m["intruder_links"] == 0


@settings(max_examples=10, deadline=None)
@given(x=st.floats(-5, 8), y=st.floats(-5, 8), fx=st.floats(-3, 3), fy=st.floats(-3, 3),
       vx=st.floats(-0.3, 0.3), vy=st.floats(-0.3, 0.3))
def test_whitelist_intruders_never_enter(x, y, fx, fy, vx, vy):
    intr = [{"motion": "linear", "position": [x, y], "velocity": [vx, vy], "forged_offset": [fx, fy]}]
    over = {"simulation.duration": 15.0}
    r = simulate(load_scenario("paper-linear", {**over, "intruders": intr}))
    ref = simulate(load_scenario("paper-linear", over))
    assert r.metrics["intruder_links"] == 0
    np.testing.assert_array_equal(r.trajectory["positions"], ref.trajectory["positions"])
