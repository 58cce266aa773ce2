"""Whole runs under each robot dynamics: the command line with ``agents.dynamics``, the limits
at every recorded step, the single integrator untouched by ``agents.headings``, and ORCA
reading the real velocity of a model that has one.

The step-level properties of the models are in ``tests/dynamics``; here they are checked on
what a run records (``trajectory.npz``), so a stage that bypassed the model would show.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import reformation as rf
from reformation.avoidance import make_law
from reformation.avoidance.base import LawContext
from reformation.core.sensing import Perception
from reformation.dynamics import GRITSBOT
from reformation.sim import Trajectory
from reformation.sim.model import build_model, initial_state
from reformation.sim.step import step

PAPER = ("paper-linear", "paper-circular", "paper-broken")
N = 5
# The command-line runs only check that a run goes through and what it writes, so they are
# short; the limit and identity tests run paper-linear in full (150 s: the initial transient,
# the leader's motion and the encounter) and the other two scenarios over their first 20 s
# (the transient, where the limits bind hardest), to keep the suite quick.
CLI_DURATION = 10.0
DURATION = {"paper-linear": None, "paper-circular": 20.0, "paper-broken": 20.0}


def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reformation.cli", "run", *args],
                          capture_output=True, text=True, check=False)


@pytest.fixture(scope="module", params=["unicycle", "double_integrator"])
def cli_runs(request, tmp_path_factory):
    """``(dynamics, {scenario: its output folder})``: the three paper scenarios in one command
    without figures, and, for the unicycle, paper-broken again with its figures."""
    dynamics = request.param
    out = tmp_path_factory.mktemp(dynamics)
    proc = run_cli(*PAPER, "--set", f"agents.dynamics={dynamics}", "--set", f"simulation.duration={CLI_DURATION}",
                   "--out", str(out), "--no-figures")
    assert proc.returncode == 0, proc.stderr
    folders = {name: out / name for name in PAPER}
    if dynamics == "unicycle":
        fig = out / "with-figures"
        proc = run_cli("paper-broken", "--set", "agents.dynamics=unicycle", "--set",
                       f"simulation.duration={CLI_DURATION}", "--out", str(fig))
        assert proc.returncode == 0, proc.stderr
        folders["paper-broken (figures)"] = fig
    return dynamics, folders


def test_cli_runs_write_the_model_state(cli_runs):
    dynamics, folders = cli_runs
    for name, folder in folders.items():
        traj = Trajectory.load(folder / "trajectory.npz")
        T = len(traj.t)
        assert T == round(CLI_DURATION / 0.05) + 1                       # record_every = 1: every step
        assert traj.positions.shape == (T, 1, N, 2)
        assert traj.velocities is not None and traj.velocities.shape == (T, 1, N, 2), name
        if dynamics == "unicycle":
            assert traj.headings is not None and traj.headings.shape == (T, 1, N), name
            assert np.all((traj.headings > -np.pi) & (traj.headings <= np.pi))
            # the first row is the scenario's initial headings (the paper's theta_i), wrapped
            scenario = rf.load_scenario(name.split()[0])
            np.testing.assert_array_equal(traj.headings[0, 0], scenario.agents.headings)
        else:
            assert traj.headings is None, name
            np.testing.assert_array_equal(traj.velocities[0], 0.0)       # starts at rest
        # the resolved scenario names the model, so the run can be repeated from it
        resolved = tomllib.loads((folder / "scenario.toml").read_text())
        assert resolved["agents"]["dynamics"] == dynamics


def test_cli_figures_only_where_asked(cli_runs):
    _, folders = cli_runs
    for name, folder in folders.items():
        figures = {p.name for p in folder.glob("*.png")}
        if name.endswith("(figures)"):
            assert figures == {"snapshots.png", "formation_error.png", "formation_error_xy.png", "links.png",
                               "clearance.png"}
        else:
            assert not figures, name


# --- the limits hold at every recorded step of a full run ----------------------------------


def _run(name: str, overrides: dict) -> rf.SimulationResult:
    """``name`` with ``overrides``, recording every step, over ``DURATION[name]`` (None: in full)."""
    short = {} if DURATION[name] is None else {"simulation.duration": DURATION[name]}
    return rf.simulate(rf.load_scenario(name, {"simulation.record_every": 1, **short, **overrides}))


@pytest.mark.parametrize("name", PAPER)
def test_gritsbot_limits_hold_at_every_recorded_step(name):
    # The recorded velocity of a unicycle is its controlled point's, v h + l omega h_perp (h,
    # h_perp orthonormal), so |p'| = sqrt(v^2 + (l omega)^2) <= sqrt(v_max^2 + (l omega_max)^2):
    # not v_max. Each channel is read back from the velocity at the recorded heading.
    res = _run(name, {"agents.dynamics": "unicycle", "agents.preset": "gritsbot"})
    traj, dt = res.trajectory, res.scenario.simulation.dt
    v_max, w_max, l = GRITSBOT["max_speed"], GRITSBOT["max_turn_rate"], GRITSBOT["projection_distance"]
    bound = math.hypot(v_max, l * w_max)
    vel, theta = traj.velocities[:, 0], traj.headings[:, 0]                # (T, N, 2), (T, N)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    tol = 1e-12
    assert speed.max() <= bound + tol
    c, s = np.cos(theta), np.sin(theta)
    v = c * vel[..., 0] + s * vel[..., 1]
    w = (-s * vel[..., 0] + c * vel[..., 1]) / l
    assert np.abs(v).max() <= v_max + tol
    assert np.abs(w).max() <= w_max + tol
    # the heading turns at most omega_max dt per step
    dtheta = np.angle(np.exp(1j * np.diff(theta, axis=0)))
    assert np.abs(dtheta).max() <= w_max * dt + 1e-12
    # and the recorded points move no faster than the bound (the step's chord is shorter than its arc)
    step_speed = np.linalg.norm(np.diff(traj.positions[:, 0], axis=0), axis=-1) / dt
    assert step_speed.max() <= bound + 1e-9
    # the limits bind in these runs: the initial transient asks for metres per second
    assert speed.max() > 0.99 * bound
    assert np.abs(v).max() > 0.99 * v_max and np.abs(w).max() > 0.99 * w_max


@pytest.mark.parametrize("name", PAPER)
def test_double_integrator_acceleration_limit_holds_at_every_recorded_step(name):
    a_max = 0.5
    res = _run(name, {"agents.dynamics": "double_integrator", "agents.max_acceleration": a_max})
    traj, dt = res.trajectory, res.scenario.simulation.dt
    vel = traj.velocities[:, 0]
    dv = np.linalg.norm(np.diff(vel, axis=0), axis=-1)                    # record_every = 1
    assert dv.max() <= a_max * dt * res.scenario.simulation.record_every + 1e-12
    assert dv.max() > 0.99 * a_max * dt                                   # the limit binds
    # semi-implicit Euler: the point moved by dt times the new velocity
    np.testing.assert_allclose(np.diff(traj.positions[:, 0], axis=0), dt * vel[1:], rtol=0, atol=1e-12)


def test_double_integrator_speed_limit_holds_at_every_recorded_step():
    res = rf.simulate(rf.load_scenario("paper-linear", {"agents.dynamics": "double_integrator",
                                                        "agents.max_speed": 0.3, "simulation.duration": 20.0}))
    speed = np.linalg.norm(res.trajectory.velocities, axis=-1)
    assert speed.max() <= 0.3 + 1e-12
    assert speed.max() > 0.99 * 0.3


# --- the single integrator ignores agents.headings ------------------------------------------


@pytest.mark.parametrize("name", PAPER)
def test_single_integrator_is_bit_identical_without_headings(name):
    with_headings = rf.load_scenario(name, {} if DURATION[name] is None else {"simulation.duration": DURATION[name]})
    assert with_headings.agents.dynamics == "single_integrator" and with_headings.agents.headings is not None
    without = dataclasses.replace(with_headings, agents=dataclasses.replace(with_headings.agents, headings=None))
    assert without.agents.headings is None
    a, b = rf.simulate(with_headings), rf.simulate(without)
    assert a.metrics == b.metrics
    assert list(a.trajectory) == list(b.trajectory)
    assert "headings" not in a.trajectory and "velocities" not in a.trajectory
    for key in a.trajectory:
        assert np.array_equal(a.trajectory[key], b.trajectory[key]), key


# --- ORCA reads the real velocity ------------------------------------------------------------


@pytest.mark.parametrize("dynamics", ["double_integrator", "unicycle"])
def test_orca_in_the_loop_uses_the_state_velocity(dynamics):
    # A few steps in, the agents (reciprocal in ORCA even with no obstacle in sight) move at a
    # velocity that lags the nominal one; the push the step applies is the one computed from
    # that velocity, not the one from the nominal velocity (the single integrator's reading).
    model = build_model(rf.load_scenario("paper-linear", {"agents.dynamics": dynamics, "avoidance.law": "orca"}))
    state, rng = initial_state(model), np.random.default_rng(0)
    for _ in range(5):
        state, _ = step(state, model, rng)
    current = model.dynamics.current_velocity(state.body)
    _, info = step(state, model, np.random.default_rng(0))
    assert current is not None and not np.allclose(current, info.nominal)
    real, _ = model.law.push(state.positions, info.nominal, info.perception,
                             dataclasses.replace(model.law_context, velocity=current))
    nominal, _ = model.law.push(state.positions, info.nominal, info.perception,
                                dataclasses.replace(model.law_context, velocity=info.nominal))
    np.testing.assert_array_equal(info.u_obs, real)
    assert np.abs(real - nominal).max() > 1e-3


def test_orca_obstacle_push_depends_on_the_current_velocity():
    # One agent 0.8 m short of a static obstacle, asked to drive at it at 0.5 m/s: the push
    # differs with the velocity the agent has now (at rest, as a double integrator starts,
    # or already at the nominal velocity, as a single integrator is).
    law = make_law("orca")
    context = LawContext(dt=0.05, agent_radius=0.2, detection_radius=1.0)
    position, nominal = np.zeros((1, 1, 2)), np.array([[[0.5, 0.0]]])
    perception = Perception(np.array([[[[0.8, 0.05]]]]), np.zeros((1, 1, 1, 2)), np.ones((1, 1, 1), bool))
    at_nominal, _ = law.push(position, nominal, perception, dataclasses.replace(context, velocity=nominal))
    default, _ = law.push(position, nominal, perception, context)               # velocity None: nominal
    at_rest, _ = law.push(position, nominal, perception, dataclasses.replace(context, velocity=np.zeros_like(nominal)))
    np.testing.assert_array_equal(at_nominal, default)
    assert np.abs(at_rest - at_nominal).max() > 0.05
