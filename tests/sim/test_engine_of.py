"""reformation.sim.simulate.engine_of (what `reformation run --episodes` writes into metrics.json) says what
simulate runs: the engine and the note of result.engine / result.engine_note."""

import pytest

import reformation as rf
from reformation.config.scenario import with_overrides
from reformation.sim.simulate import engine_of
from reformation.studies.swarm import lattice_swarm


@pytest.mark.parametrize("make, want", [
    (lambda: rf.load_scenario("paper-linear"), "compiled"),
    (lambda: rf.load_scenario("paper-linear", law="orca"), "numpy"),
    (lambda: lattice_swarm(200, 2, duration=1.0), "swarm"),
    (lambda: with_overrides(lattice_swarm(200, 2, duration=1.0), {"avoidance.law": "apf"}), "numpy"),
    (lambda: with_overrides(lattice_swarm(200, 2, duration=1.0), {"simulation.backend": "numpy"}), "numpy"),
])
def test_engine_of_is_what_simulate_runs(make, want):
    s = with_overrides(make(), {"simulation.duration": 1.0})
    result = rf.simulate(s, record=False)
    assert (result.engine, result.engine_note) == engine_of(s, 1)
    assert result.engine == want
    if want == "numpy" and s.agents.count > 64 and s.simulation.backend != "numpy":
        assert "; the swarm engine: avoidance.law 'apf'" in result.engine_note
