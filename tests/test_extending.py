"""The three plug-in seams, used from outside the package (docs/extending.md).

``tests/user_plugins`` is a small "user project": an avoidance law (``keep_out``), a metric
(``peak_speed``) and a dynamics model (``saturated_integrator``), written against the public
API only. Each is registered in a fixture that unregisters it afterwards and checks that the
registry holds the built-in names only again, so nothing leaks into other tests.
"""

from __future__ import annotations

import json
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import reformation as rf
from reformation.avoidance import law_names
from reformation.avoidance.base import LawContext
from reformation.avoidance.checker import LawCheckError, check_all_registered, check_law
from reformation.cli.main import main as cli_main
from reformation.config.registry import DYNAMICS, LAWS
from reformation.core.sensing import Perception
from reformation.dynamics import Dynamics, dynamics_names, make_dynamics
from reformation.metrics import DEFAULT_METRICS, metric_names, unregister_metric

from user_plugins.keep_out import KeepOutLaw
from user_plugins.peak_speed import PeakSpeed
from user_plugins.saturated_integrator import SaturatedIntegrator

# Rounding allowed between a speed and its cap: p + dt v, differenced and divided by dt, is
# off by a few ulp of |p| / dt (3e-15 m/s seen), and v * (cap / |v|) by one ulp of the cap.
SPEED_RTOL = 1e-12


def _builtin_only(registry) -> bool:
    """Every name of ``registry`` comes from inside the package (a built-in entry point)."""
    return all(registry.entry_point(n).startswith("reformation.") for n in registry.names())


# --- fixtures: register through the public API, unregister afterwards ------------------------


@pytest.fixture
def keep_out():
    before = law_names()
    assert "keep_out" not in before and _builtin_only(LAWS)
    cls = rf.register_law("keep_out")(KeepOutLaw)
    try:
        yield cls
    finally:
        LAWS.unregister("keep_out")
    assert law_names() == before and _builtin_only(LAWS)


@pytest.fixture
def peak_speed():
    builtin = tuple(cls.name for cls in DEFAULT_METRICS)
    assert metric_names() == builtin
    cls = rf.register_metric(PeakSpeed)
    try:
        yield cls
    finally:
        unregister_metric("peak_speed")
    assert metric_names() == builtin


@pytest.fixture
def saturated():
    before = dynamics_names()
    assert "saturated_integrator" not in before and _builtin_only(DYNAMICS)
    cls = rf.register_dynamics("saturated_integrator")(SaturatedIntegrator)
    try:
        yield cls
    finally:
        DYNAMICS.unregister("saturated_integrator")
    assert dynamics_names() == before and _builtin_only(DYNAMICS)


def _speeds(trajectory, dt):
    """``|p(k+1) - p(k)| / dt`` ``(T - 1, B, N)``: the speed of each step actually taken.
    ``positions[k]`` is recorded *before* step ``k`` moves the agents (record_every = 1)."""
    d = np.diff(trajectory.positions, axis=0)
    return np.hypot(d[..., 0], d[..., 1]) / dt


# --- 1. the avoidance law --------------------------------------------------------------------


def test_keep_out_is_registered_and_passes_the_checker(keep_out):
    assert "keep_out" in law_names() and KeepOutLaw.name == "keep_out"
    check_law(KeepOutLaw())
    check_law(KeepOutLaw(radius=2.0, gain=3.0), seed=1)
    assert "keep_out" in check_all_registered()


def test_keep_out_push_by_hand():
    # One batch, two agents, five obstacles; radius r = 0.5, gain g = 2; push = g (r - d) / r
    # along X / d with X = p_agent - p_obstacle, summed over the known obstacles with d < r.
    # Agent 0 at (0, 0):
    #   A (0.18, 0.24), known:  X = (-0.18, -0.24), d = 0.3, g (0.5 - 0.3) / 0.5 = 0.8
    #                           along (-0.6, -0.8) -> (-0.48, -0.64)
    #   B (-0.1, 0), known:     X = (0.1, 0), d = 0.1, g (0.5 - 0.1) / 0.5 = 1.6
    #                           along (1, 0) -> (1.6, 0)
    #   C (0.1, 0), NOT known:  -> 0
    #   D (0.5, 0), known:      d = 0.5 = r, the push is zero at the radius -> 0
    #   E (0, 3), known:        d = 3 > r -> 0
    #   sum: (-0.48 + 1.6, -0.64 + 0) = (1.12, -0.64)
    # Agent 1 at (5, 5): every obstacle is more than 4 m away -> (0, 0).
    law = KeepOutLaw(radius=0.5, gain=2.0)
    obstacles = np.array([[0.18, 0.24], [-0.1, 0.0], [0.1, 0.0], [0.5, 0.0], [0.0, 3.0]])
    perception = Perception(position=np.broadcast_to(obstacles, (1, 2, 5, 2)).copy(),
                            velocity=np.zeros((1, 2, 5, 2)),
                            known=np.array([[[True, True, False, True, True]] * 2]))
    agent_pos = np.array([[[0.0, 0.0], [5.0, 5.0]]])
    nominal = np.array([[[0.3, -0.1], [0.0, 0.2]]])           # keep_out ignores the nominal velocity
    u, infeasible = law.push(agent_pos, nominal, perception, LawContext(dt=0.05, agent_radius=0.2,
                                                                         detection_radius=1.0))
    assert infeasible is None and u.shape == (1, 2, 2)
    np.testing.assert_allclose(u, [[[1.12, -0.64], [0.0, 0.0]]], rtol=1e-12, atol=1e-15)


def test_keep_out_runs_in_a_scenario(keep_out):
    s = rf.load_scenario("paper-linear", {"avoidance.law": "keep_out", "avoidance.radius": 0.6})
    assert s.avoidance.law == "keep_out" and s.avoidance.params == {"radius": 0.6, "gain": 0.5}
    result = rf.simulate(s, record=False)
    baseline = rf.simulate(rf.load_scenario("paper-linear", {"avoidance.law": "none"}), record=False)
    assert baseline.metrics["collisions"] >= 1                  # without avoidance the obstacle hits
    m = result.metrics
    assert sum(m["avoidance_active_steps"]) > 0                 # the law acted ...
    assert m["collisions"] == 0                                 # ... and kept the obstacle out
    assert m["min_clearance"] > baseline.metrics["min_clearance"]
    assert m["formation_restored"]


@pytest.mark.parametrize("overrides, message", [
    ({"avoidance.radius": -1}, "avoidance.radius must be > 0; got -1"),
    ({"avoidance.gain": "big"}, "avoidance.gain must be a finite number; got 'big'"),
    ({"avoidance.raduis": 1.0}, ("unknown key 'avoidance.raduis' in override 'avoidance.raduis' "
                                 "for law 'keep_out'; did you mean 'radius'?")),
])
def test_keep_out_bad_parameter_is_one_line_input_error(keep_out, overrides, message):
    with pytest.raises(rf.InputError) as info:
        rf.load_scenario("paper-linear", {"avoidance.law": "keep_out", **overrides})
    text = str(info.value)
    assert "\n" not in text and text.startswith(message)


def test_keep_out_unknown_once_unregistered():
    with pytest.raises(rf.InputError, match="avoidance.law must be one of .*; got 'keep_out'"):
        rf.load_scenario("paper-linear", {"avoidance.law": "keep_out"})


def test_the_checker_catches_a_law_that_ignores_known():
    @dataclass(frozen=True)
    class Careless(KeepOutLaw):                 # the push of keep_out, minus the `known` mask
        def __call__(self, agent_pos, nominal_vel, perception):
            everything = Perception(perception.position, perception.velocity, np.ones_like(perception.known))
            return super().__call__(agent_pos, nominal_vel, everything)

    with pytest.raises(LawCheckError, match="pushes when no obstacle is known"):
        check_law(Careless(radius=2.0))


# --- 2. the metric ---------------------------------------------------------------------------


def test_peak_speed_column_matches_the_trajectory(peak_speed):
    assert "peak_speed" in metric_names()
    s = rf.load_scenario("paper-linear", {"simulation.record_every": 1})
    result = rf.simulate(s)
    rows = result.table.rows
    assert rows["peak_speed"].shape == (1,) and rows["peak_speed"].dtype == np.float64
    assert result.table.arrays["peak_speed_per_agent"].shape == (1, 5)
    speeds = _speeds(result.trajectory, s.simulation.dt)         # (T - 1, 1, 5)
    # The metric also sees the frame at t = duration, whose velocity is computed but never
    # applied (no position after it). Here the formation is at rest by then, so that frame
    # cannot hold a peak and the trajectory gives the whole answer.
    assert speeds[-1].max() < 1e-6
    np.testing.assert_allclose(rows["peak_speed"], speeds.max(axis=(0, 2)), rtol=SPEED_RTOL)
    np.testing.assert_allclose(result.metrics["peak_speed"], speeds.max(), rtol=SPEED_RTOL)
    np.testing.assert_allclose(result.metrics["peak_speed_per_agent"], speeds.max(axis=0)[0], rtol=SPEED_RTOL)
    assert 1.0 < result.metrics["peak_speed"] < 100.0            # the initial pull into formation: ~10.5 m/s


def test_peak_speed_per_episode_in_a_batch(peak_speed):
    s = rf.load_scenario("paper-linear", {"simulation.record_every": 1, "simulation.duration": 20.0})
    result = rf.simulate_episodes(s, 3, randomization=rf.Randomization(position_std=0.5), record=True)
    speeds = _speeds(result.trajectory, s.simulation.dt)         # (T - 1, 3, 5)
    # the last frame (t = 20 s, never applied) is not the peak: the pull at the start is
    assert np.all(speeds[-1].max(axis=1) < speeds.max(axis=(0, 2)))
    per_episode = speeds.max(axis=(0, 2))
    assert len(set(per_episode.round(6))) == 3                   # three different episodes
    np.testing.assert_allclose(result.table.rows["peak_speed"], per_episode, rtol=SPEED_RTOL)
    np.testing.assert_allclose([m["peak_speed"] for m in result.episode_metrics], per_episode, rtol=SPEED_RTOL)


def test_peak_speed_without_registering():
    s = rf.load_scenario("paper-linear", {"simulation.duration": 5.0})
    result = rf.simulate(s, record=False, metrics=[PeakSpeed])   # an explicit list: no global state
    assert list(result.metrics) == ["peak_speed", "peak_speed_per_agent", "steps", "dt", "duration"]
    assert "peak_speed" not in metric_names()
    assert "peak_speed" not in rf.simulate(s, record=False).metrics
    both = rf.simulate(s, record=False, metrics=[*metric_names(), PeakSpeed]).metrics   # the defaults and it
    assert "collisions" in both and both["peak_speed"] == result.metrics["peak_speed"]


# --- 3. the dynamics model -------------------------------------------------------------------


def test_saturated_integrator_is_a_dynamics_model(saturated):
    assert "saturated_integrator" in dynamics_names()
    model = make_dynamics("saturated_integrator", max_speed=1.0)
    assert isinstance(model, Dynamics) and model.name == "saturated_integrator"
    assert isinstance(SaturatedIntegrator(max_speed=1.0), Dynamics)   # registered or not: it declares `name`
    state = model.init(np.zeros((1, 3, 2)))
    u = np.array([[[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]]])       # |u| = 5, 0.5, 0 with the cap at 1
    v = model.command(state, u)
    np.testing.assert_allclose(v[0, 0], [0.6, 0.8], rtol=1e-15)  # (3, 4) / 5, the direction kept
    assert np.array_equal(v[0, 1:], u[0, 1:])                    # under the cap: u itself, bit for bit
    nxt, applied = model.integrate(state, v, 0.5)
    assert np.array_equal(applied, v) and np.array_equal(nxt.positions, 0.5 * v)
    assert model.current_velocity(nxt) is None
    with pytest.raises(rf.InputError, match=r"^agents\.max_speed must be > 0; got -1$"):
        make_dynamics("saturated_integrator", max_speed=-1)


def test_saturated_integrator_needs_max_speed(saturated):
    s = rf.load_scenario("paper-linear", {"agents.dynamics": "saturated_integrator"})
    with pytest.raises(rf.InputError, match=r"^agents\.max_speed must be given for dynamics 'saturated_integrator'"):
        rf.simulate(s, record=False)


def test_saturated_integrator_caps_every_step(saturated, peak_speed):
    cap = 0.3
    free = rf.simulate(rf.load_scenario("paper-linear", {"simulation.record_every": 1}))
    assert free.metrics["peak_speed"] > 10 * cap                 # the cap will bind
    s = rf.load_scenario("paper-linear", {"agents.dynamics": "saturated_integrator", "agents.max_speed": cap,
                                          "simulation.record_every": 1})
    result = rf.simulate(s)
    speeds = _speeds(result.trajectory, s.simulation.dt)
    assert speeds.max() <= cap * (1 + SPEED_RTOL)                # at every step, every agent
    assert np.mean(speeds >= cap * (1 - 1e-9)) > 0.01            # and it binds, often
    assert result.metrics["peak_speed"] <= cap * (1 + SPEED_RTOL)  # the metric sees the capped velocity
    assert result.metrics["collisions"] == 0 and result.metrics["formation_restored"]


def test_saturated_integrator_with_a_loose_cap_is_the_single_integrator(saturated):
    base = rf.simulate(rf.load_scenario("paper-linear"))
    loose = rf.simulate(rf.load_scenario("paper-linear", {"agents.dynamics": "saturated_integrator",
                                                          "agents.max_speed": 1e3}))
    assert np.max(_speeds(base.trajectory, 0.05)) < 1e3          # no step reaches the cap
    assert list(loose.trajectory) == list(base.trajectory)
    for key in base.trajectory:
        assert np.array_equal(loose.trajectory[key], base.trajectory[key]), key
    assert loose.episode_metrics == base.episode_metrics


def test_saturated_integrator_unknown_once_unregistered():
    with pytest.raises(rf.InputError, match="agents.dynamics must be one of .*; got 'saturated_integrator'"):
        rf.load_scenario("paper-linear", {"agents.dynamics": "saturated_integrator"})


# --- all three from one scenario file ---------------------------------------------------------

# The scenario of docs/extending.md, 'All three in one scenario file'.
DEMO = textwrap.dedent("""
    name = "keep-out-demo"
    description = "two agents in a line; an obstacle comes head-on"

    [simulation]
    dt = 0.05
    duration = 40.0

    [agents]
    positions = [[0.0, 0.0], [-1.0, 0.0]]
    offsets = [[0.0, 0.0], [-1.0, 0.0]]
    leader = 1
    dynamics = "saturated_integrator"      # plug-in: tests/user_plugins/saturated_integrator.py
    max_speed = 0.5                        # read by saturated_integrator

    [formation]
    adjacency = [[0, 0], [1, 0]]

    [leader]
    motion = "constant_velocity"
    velocity = [0.2, 0.0]
    goal = [3.0, 0.0]

    [avoidance]
    law = "keep_out"                       # plug-in: tests/user_plugins/keep_out.py
    radius = 0.6
    gain = 0.8

    [[obstacles]]
    motion = "linear"
    position = [4.0, 0.1]
    velocity = [-0.2, 0.0]
""")


def test_all_three_from_a_scenario_file_through_the_cli(keep_out, peak_speed, saturated, tmp_path):
    path = tmp_path / "keep-out-demo.toml"
    path.write_text(DEMO)
    s = rf.load_scenario(path)
    assert (s.avoidance.law, s.agents.dynamics, s.agents.max_speed) == ("keep_out", "saturated_integrator", 0.5)
    unprotected = rf.simulate(rf.load_scenario(path, {"avoidance.law": "none"}), record=False)
    assert unprotected.metrics["collisions"] >= 1
    # the command line, as a user's launcher script calls it after registering the plug-ins
    assert cli_main(["run", str(path), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["law"] == "keep_out" and metrics["collisions"] == 0 and metrics["formation_restored"]
    assert 0.2 <= metrics["peak_speed"] <= 0.5 * (1 + SPEED_RTOL)
    assert len(metrics["peak_speed_per_agent"]) == 2
    assert rf.load_scenario(tmp_path / "out" / "scenario.toml").avoidance.params == {"radius": 0.6, "gain": 0.8}


# --- the page shows this code ------------------------------------------------------------------

ROOT = Path(__file__).resolve().parent.parent


def _verbatim_blocks() -> dict[str, str]:
    """``{label: code}`` of the code blocks of docs/extending.md marked ``<!-- verbatim: label -->``."""
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    pattern = r"<!-- verbatim: (\S+) -->\n```\w*\n(.*?)\n```"
    return {label: code for label, code in re.findall(pattern, text, re.S)}


def test_docs_show_the_plugins_verbatim():
    blocks = _verbatim_blocks()
    for name in ("keep_out.py", "peak_speed.py", "saturated_integrator.py"):
        label = f"tests/user_plugins/{name}"
        source = (ROOT / label).read_text(encoding="utf-8").rstrip("\n")
        assert blocks.get(label) == source, f"docs/extending.md does not show {label} as it is"
    assert blocks.get("keep-out-demo.toml") == DEMO.strip("\n")
