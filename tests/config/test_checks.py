"""Validation checks fields; the graph checks (reachability, gain * dt bound) run once, when
the model is built (reformation.topology.checks)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import pytest

from reformation.config.scenario import AvoidanceConfig, load_scenario, validate
from reformation.config.validation import InputError
from reformation.sim import build_model
from reformation.studies.swarm import lattice_swarm
from reformation.topology.checks import check_formation
from reformation.topology.resilience import step_bound_spectral


def test_check_formation_returns_what_it_computed():
    s = load_scenario("paper-linear")
    got = check_formation(s)
    assert got == {"step_bound": step_bound_spectral(s.formation.matrix, 4), "step_bound_kind": "spectral"}
    swarm = lattice_swarm(1100, 0)                 # symmetric but for the leader's arcs
    # gain * dt = 0.05 < 1 / 6 (in-degrees at most 6): Gershgorin's bound proves it, nothing more is computed
    assert int(swarm.adjacency_matrix().sum(axis=1).max()) == 6
    assert check_formation(swarm) == {"step_bound": 1 / 6, "step_bound_kind": "gershgorin"}
    # at gain 4 (0.2 > 1 / 6) only the exact bound (sparse Lanczos) decides: stable
    got = check_formation(load_scenario_like(swarm, {"formation.gain": 4.0}))
    assert got["step_bound_kind"] == "spectral"
    assert got["step_bound"] == pytest.approx(step_bound_spectral(swarm.adjacency_matrix(), swarm.agents.leader_index),
                                              rel=1e-9)
    single = load_scenario("paper-linear", {"agents.positions": [[0.0, 0.0]], "agents.offsets": [[0.0, 0.0]],
                                            "agents.headings": [0.0], "agents.leader": 1, "formation.adjacency": [[0]],
                                            "leader.goal": [1.0, 1.0]})
    assert check_formation(single)["step_bound"] == float("inf")


@pytest.mark.parametrize("override, message", [
    ({"formation.adjacency": [[0] * 5] * 5},
     "formation.adjacency must let the leader (agent 5) reach every agent along arcs of A; got no path to agents [1, 2, 3, 4]"),
    ({"formation.gain": 9.0},
     ("formation.gain * simulation.dt must be < 0.408967 (exact spectral bound of the grounded Laplacian of A) for a "
     "stable Euler step; got 9.0 * 0.05 = 0.45 (set simulation.allow_unstable = true to run it anyway)")),
])
def test_graph_errors_come_from_build_model_not_from_loading(override, message):
    s = load_scenario("paper-linear", override)        # the fields are fine
    assert validate(s) is s
    for fn in (check_formation, build_model):
        with pytest.raises(InputError) as err:
            fn(s)
        assert str(err.value) == message


def test_sparse_messages():
    """A symmetric swarm gets the exact bound (sparse Lanczos), checked against the dense
    eigen-solve; Gershgorin's 1/6 would have refused gain 4 (h = 0.2), which is stable."""
    from reformation.topology.resilience import step_bound_spectral

    s = lattice_swarm(1100, 0)
    exact = step_bound_spectral(s.adjacency_matrix(), s.agents.leader_index)     # dense, 1100 x 1100
    assert 0.2 < exact < 0.25 and 1 / 6 < 0.2
    got = check_formation(load_scenario_like(s, {"formation.gain": 4.0}))
    assert got["step_bound_kind"] == "spectral" and got["step_bound"] == pytest.approx(exact, rel=1e-9)
    gain = round(1.01 * exact / 0.05, 3)
    with pytest.raises(InputError) as err:
        check_formation(load_scenario_like(s, {"formation.gain": gain}))
    assert str(err.value).startswith(f"formation.gain * simulation.dt must be < {exact:.6g} (exact spectral bound "
                                     "2 / lambda_max, sparse Lanczos solve)")


def test_sparse_messages_directed():
    """One arc made one-way: no exact sparse bound for a directed graph, Gershgorin's instead."""
    s = lattice_swarm(1100, 0)
    arcs = s.formation.arc_array()
    keep = ~((arcs[:, 0] == arcs[-1, 1]) & (arcs[:, 1] == arcs[-1, 0]))        # drop the reverse of the last arc
    d = load_scenario_like(s, {"formation.arcs": (arcs[keep] + 1).tolist(), "formation.gain": 4.0})
    with pytest.raises(InputError) as err:
        check_formation(d)
    assert str(err.value) == ("formation.gain * simulation.dt must be < 0.166667 (Gershgorin bound 1 / max in-degree, "
                              "used for a directed graph above 1000 agents) for a stable Euler step; got 4.0 * 0.05 = 0.2 "
                              "(set simulation.allow_unstable = true to run it anyway)")
    assert check_formation(load_scenario_like(d, {"simulation.allow_unstable": True}))


def load_scenario_like(s, overrides):
    from reformation.config.scenario import with_overrides

    return with_overrides(s, overrides)


def test_validation_runs_no_graph_algorithm():
    code = textwrap.dedent("""
        import sys
        from reformation.config.scenario import load_scenario, validate
        import dataclasses
        import reformation.topology.resilience as R
        calls = []
        for name in ("reaches_all", "min_arc_cut", "step_bound_spectral", "step_bound_gershgorin"):
            setattr(R, name, lambda *a, _n=name, **k: calls.append(_n))
        import scipy.sparse.csgraph as G
        G.breadth_first_order = lambda *a, **k: calls.append("bfs")
        s = load_scenario("paper-linear", {"formation.gain": 9.0})
        validate(dataclasses.replace(s))
        from reformation.studies.swarm import lattice_swarm
        validate(dataclasses.replace(lattice_swarm(1100, 0)))
        print(calls)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_avoidance_holds_the_law_itself():
    s = load_scenario("paper-linear")
    law = s.avoidance.build()
    assert s.avoidance.build() is law is s.avoidance.instance               # not rebuilt
    assert type(law).__name__ == "PaperLaw" and law.gain == 0.5
    assert s.avoidance.params == {f.name: getattr(law, f.name) for f in dataclasses.fields(law)}
    assert s.avoidance.params is not s.avoidance.params                     # a new dict each time
    assert AvoidanceConfig("paper", {"gain": 0.3}).build().gain == 0.3
    assert AvoidanceConfig("none").params == {} and AvoidanceConfig() == AvoidanceConfig("paper")
    with pytest.raises(InputError) as err:
        AvoidanceConfig("paper", {"gian": 1.0})
    assert str(err.value).startswith("unknown key 'avoidance.gian' for law 'paper'; did you mean 'gain'?")
    wrong = dataclasses.replace(s, avoidance=AvoidanceConfig("corrected", law))
    with pytest.raises(InputError) as err:
        validate(wrong)
    assert str(err.value) == ("avoidance.instance must be a CorrectedLaw (the parameters of law 'corrected'); "
                              "got PaperLaw")


def test_validate_adjacency_lives_in_config_and_is_re_exported():
    from reformation.config import validation
    from reformation.topology import resilience

    assert resilience.validate_adjacency is validation.validate_adjacency
