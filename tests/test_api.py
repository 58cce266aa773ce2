"""The curated API (``import reformation as rf``), the Trajectory file schema, the step's
action slot, and the analysis that comes with ``simulate()``'s result."""

import json
import subprocess
import sys

import networkx as nx
import numpy as np
import pytest

import reformation as rf
from reformation.sim import build_model, initial_state, step
from reformation.sim.trajectory import SCHEMA_VERSION
from reformation.topology.report import topology_report


def test_every_name_of_the_api_is_there():
    for name in rf.__all__:
        assert getattr(rf, name) is not None, name
    assert {"load_scenario", "simulate", "simulate_episodes", "analyze_topology", "register_law",
            "Trajectory"} <= set(rf.__all__)


@pytest.fixture(scope="module")
def linear():
    return rf.simulate(rf.load_scenario("paper-linear"))


def test_analysis_comes_with_the_result(linear):
    a = linear.analysis
    # paper-linear's graph survives one arc deletion (docs/topology.md); the exact spectral
    # bound 0.408967 and Gershgorin's 1 / max in-degree = 1/4 are quoted in docs/paper.md.
    assert a["predicted_resilience"] == 1
    assert a["step_bound_spectral"] == pytest.approx(0.408967, abs=1e-6)
    assert a["step_bound_gershgorin"] == 0.25
    assert a["gain_dt"] == 0.05
    # the run lost 2 arcs at once (link 1-4, both directions: README), more than tolerated
    assert linear.metrics["max_simultaneous_outage"] == 2 and a["outage_exceeded_resilience"] is True


def test_the_cli_prints_what_simulate_gives(linear, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "run", "paper-linear", "--out", str(tmp_path),
                           "--no-figures"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    written = json.loads((tmp_path / "metrics.json").read_text())
    for key, value in linear.analysis.items():
        assert written[key] == value, key


def test_intruder_effect_is_in_the_analysis():
    s = rf.load_scenario("paper-linear", {"simulation.duration": 5.0,
                                          "intruders": [{"motion": "static", "position": [0.0, 0.0],
                                                         "forged_offset": [5.0, 5.0]}]})
    a = rf.simulate(s, record=False).analysis
    assert a["bit_identical"] is True                 # the whitelist admits no intruder (eq. 11)
    assert a["intruder_deviation_max"] == [0.0] * 5


def test_flat_rows_have_the_same_columns_for_every_episode():
    r = rf.simulate_episodes(rf.load_scenario("paper-linear", {"simulation.duration": 2.0}), 3)
    rows = r.table.rows
    assert all(np.asarray(v).shape == (3,) for v in rows.values())
    assert rows["collisions"].tolist() == [m["collisions"] for m in r.episode_metrics]
    assert r.table.arrays["path_length"].shape == (3, 5)


def test_extra_observers_see_every_step():
    class Count:
        def __init__(self):
            self.k = []

        def update(self, k, state, info, error):
            self.k.append(k)

    c = Count()
    s = rf.load_scenario("paper-linear", {"simulation.duration": 1.0})
    rf.simulate(s, record=False, observers=[c])
    assert c.k == list(range(s.simulation.steps + 1))      # steps 0..20, the last one measured too


# --- the action slot of the step -------------------------------------------------------------


def test_an_action_is_added_to_the_desired_velocity():
    model = build_model(rf.load_scenario("paper-linear"))
    state = initial_state(model)
    rng = np.random.default_rng(0)
    plain, info = step(state, model, rng)
    c = np.array([0.25, -0.5])
    moved, info_a = step(state, model, np.random.default_rng(0), action=np.broadcast_to(c, (1, 5, 2)))
    np.testing.assert_allclose(moved.positions - plain.positions, model.dt * np.broadcast_to(c, (1, 5, 2)),
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(info_a.desired, info.desired + c)
    np.testing.assert_array_equal(info_a.nominal, info.nominal)         # the action does not feed back


# --- Trajectory: one type, a versioned schema -------------------------------------------------


def test_trajectory_round_trip(linear, tmp_path):
    traj = linear.trajectory
    assert isinstance(traj, rf.Trajectory)
    path = tmp_path / "t.npz"
    traj.save(path)
    back = rf.Trajectory.load(path)
    assert list(back) == list(traj)
    for key in traj:
        np.testing.assert_array_equal(back[key], traj[key])
    with np.load(path) as z:
        assert int(z["schema_version"]) == SCHEMA_VERSION == 1


def test_a_file_written_before_the_schema_had_a_number_loads(linear, tmp_path):
    path = tmp_path / "old.npz"
    np.savez_compressed(path, **dict(linear.trajectory))          # what save_run wrote before
    back = rf.Trajectory.load(path)
    np.testing.assert_array_equal(back.positions, linear.trajectory.positions)
    assert back.headings is None


def test_a_newer_schema_and_a_missing_array_are_refused(linear, tmp_path):
    newer = tmp_path / "newer.npz"
    np.savez_compressed(newer, schema_version=np.asarray(SCHEMA_VERSION + 1), **dict(linear.trajectory))
    with pytest.raises(rf.InputError, match=r"has schema_version 2; this reformation reads up to 1"):
        rf.Trajectory.load(newer)
    partial = tmp_path / "partial.npz"
    np.savez_compressed(partial, t=linear.trajectory.t)
    with pytest.raises(rf.InputError, match=r"must hold the arrays positions, obstacles"):
        rf.Trajectory.load(partial)
    with pytest.raises(rf.InputError, match=r"does not exist"):
        rf.Trajectory.load(tmp_path / "nothing.npz")


def test_unicycle_and_double_integrator_trajectories_carry_their_state():
    s = rf.load_scenario("paper-linear", {"simulation.duration": 1.0, "agents.dynamics": "unicycle"})
    t = rf.simulate(s).trajectory
    assert t.headings.shape == (21, 1, 5) and t.velocities.shape == (21, 1, 5, 2)
    # the paper's initial headings (its [x y th] rows), recorded at t = 0
    np.testing.assert_array_equal(t.headings[0, 0], [0.0, 0.0, np.pi / 4, -np.pi / 4, np.pi / 2])
    t = rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 1.0,
                                                      "agents.dynamics": "double_integrator"})).trajectory
    assert t.headings is None and t.velocities.shape == (21, 1, 5, 2)
    assert not np.any(t.velocities[0])                  # starts at rest
    assert "headings" not in rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 1.0})).trajectory


# --- Theorem 2 for a scenario or a graph ---------------------------------------------------


def test_analyze_topology_of_a_scenario_is_the_report_of_its_graph():
    s = rf.load_scenario("paper-broken")
    assert rf.analyze_topology(s) == topology_report(s.adjacency_matrix(), s.agents.leader)


def test_analyze_topology_reads_an_arc_j_to_i_as_j_sends_to_i():
    chain = nx.DiGraph([(1, 2), (2, 3)])                 # 1 sends to 2, 2 sends to 3
    assert rf.analyze_topology(chain)["reaches_all"] is True
    assert rf.analyze_topology(chain, root=3)["reaches_all"] is False
    A = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])      # a_21 = a_32 = 1: the same graph
    assert rf.analyze_topology(A) == rf.analyze_topology(chain)


def test_a_plugin_must_be_a_dataclass_and_built_ins_stay():
    class NotADataclass:
        pass

    with pytest.raises(TypeError, match=r"avoidance law 'nodc' must be a dataclass"):
        rf.register_law("nodc")(NotADataclass)
    from reformation.avoidance import law_names

    assert "nodc" not in law_names()
    with pytest.raises(ValueError, match=r"avoidance law 'paper' is built in and cannot be unregistered"):
        rf.unregister_law("paper")
    with pytest.raises(KeyError):
        rf.unregister_dynamics("no_such_model")


def test_a_plugin_dynamics_gets_its_own_defaults_for_fields_left_unset():
    import dataclasses as dc

    from reformation.dynamics import SingleIntegrator

    @rf.register_dynamics("slow_integrator")
    @dc.dataclass(frozen=True)
    class Slow(SingleIntegrator):
        max_speed: float = 0.5          # [agents].max_speed is unset (None): this default applies

    try:
        model = build_model(rf.load_scenario("paper-linear", {"agents.dynamics": "slow_integrator"}))
        assert model.dynamics == Slow(max_speed=0.5)
        model = build_model(rf.load_scenario("paper-linear", {"agents.dynamics": "slow_integrator",
                                                              "agents.max_speed": 0.3}))
        assert model.dynamics.max_speed == 0.3
    finally:
        rf.unregister_dynamics("slow_integrator")


@pytest.mark.parametrize(("overrides", "message"), [
    ({"agents.dynamics": "double_integrator", "agents.preset": "gritsbot"},
     "agents.preset 'gritsbot' sets max_speed, max_turn_rate, projection_distance, parameters that dynamics "
     "'double_integrator' does not have (a unicycle preset); got agents.dynamics = 'double_integrator'"),
    ({"agents.max_turn_rate": 1.0},
     "agents.max_turn_rate is not a parameter of dynamics 'single_integrator' (its parameters: none); got 1.0"),
    ({"agents.dynamics": "unicycle", "agents.max_acceleration": 2.0},
     "agents.max_acceleration is not a parameter of dynamics 'unicycle' (its parameters: max_speed, max_turn_rate, "
     "projection_distance); got 2.0"),
])
def test_a_dynamics_field_the_model_does_not_have_is_refused(overrides, message):
    with pytest.raises(rf.InputError) as info:
        build_model(rf.load_scenario("paper-linear", overrides))
    assert str(info.value) == message
