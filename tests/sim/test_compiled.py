"""The compiled engine against the NumPy engine, the reference (``simulation.backend``).

The NumPy engine is the independent reference here: a different program (array stages,
BLAS products, observers) computing the same model. Over randomized scenarios covering
every feature the compiled engine claims, the two must give positions within 1e-12 m at
every step, the same discrete metrics, and real metrics equal to rounding; episode ``b``
must draw the same random numbers in both (its own stream).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.config.scenario import with_overrides
from reformation.config.validation import InputError
from reformation.dynamics.base import wrap_angle
from reformation.sim import _kernel as K
from reformation.sim.compiled import simulate_compiled, why_not_compiled
from reformation.sim.model import build_model, initial_state
from reformation.studies.episodes import EpisodeStreams, Randomization, simulate_episodes

POSITION_TOL = 1e-12      # m, the bound over whole runs
REAL_RTOL = 1e-12         # sums over thousands of steps of numbers that differ in the last bit


class Positions:
    """A rollout observer keeping the positions at every step (the NumPy engine's trajectory)."""

    def __init__(self):
        self.steps = []

    def update(self, k, state, info, error):
        self.steps.append(state.positions.copy())

    def finalize(self):
        return np.stack(self.steps, axis=1)           # (B, T, N, 2)


def numpy_run(scenario, positions, gens):
    obs = Positions()
    result = rf.simulate(with_overrides(scenario, {"simulation.backend": "numpy"}), initial_positions=positions,
                         record=False, rng=EpisodeStreams(gens), observers=(obs,))
    return result.table, obs.finalize()


def compiled_run(scenario, positions, gens, threads=1):
    model = build_model(scenario, positions.shape[0])
    state = initial_state(model, positions)
    traj = np.zeros((positions.shape[0], scenario.simulation.steps + 1, scenario.agents.count, 2))
    assert why_not_compiled(model, batch=positions.shape[0], record=False, rng=EpisodeStreams(gens)) is None
    table = simulate_compiled(model, state, EpisodeStreams(gens), threads=threads, positions=traj)
    return table, traj


def assert_tables_agree(a, b):
    assert list(a.rows) == list(b.rows) and list(a.arrays) == list(b.arrays)
    assert a.order == b.order and a.nullable == b.nullable
    for name in (*a.rows, *a.arrays):
        x = a.rows[name] if name in a.rows else a.arrays[name]
        y = b.rows[name] if name in b.rows else b.arrays[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        if x.dtype.kind == "f":
            assert np.array_equal(np.isnan(x), np.isnan(y)), name
            np.testing.assert_allclose(x, y, rtol=REAL_RTOL, atol=1e-12, equal_nan=True, err_msg=name)
        else:
            assert np.array_equal(x, y), name


def starts(scenario, batch, seed, std):
    gens = [np.random.default_rng([seed, b]) for b in range(batch)]
    base = np.asarray(scenario.agents.positions, float)
    return np.stack([base + g.normal(0.0, std, base.shape) for g in gens]), gens


def fresh(seed, batch):
    return [np.random.default_rng([seed, b, 7]) for b in range(batch)]


# --- randomized scenarios over every claimed feature -------------------------------------

features = st.fixed_dictionaries({
    "base": st.sampled_from(["paper-linear", "paper-circular", "paper-broken"]),
    "avoidance.law": st.sampled_from(["paper", "corrected", "apf", "none"]),
    "sensing.mode": st.sampled_from(["estimate", "oracle"]),
    "sensing.noise_std": st.sampled_from([0.0, 0.03]),
    "faults.missed_sample_probability": st.sampled_from([0.0, 0.3]),
    "topology.hysteresis": st.sampled_from([0.0, 0.25]),
    "topology.dwell_time": st.sampled_from([0.0, 0.5]),
    "faults.loss_model": st.sampled_from(["none", "bernoulli", "gilbert_elliott"]),
    "faults.on_loss": st.sampled_from(["drop", "hold"]),
    "faults.delay_steps": st.sampled_from([0, 3]),
    "agents.dynamics": st.sampled_from(["single_integrator", "unicycle"]),
    "formation.feedforward": st.booleans(),
    "failure": st.sampled_from([None, "stop_moving", "stop_transmitting"]),
    "obstacle": st.sampled_from(["scenario", "waypoints", "waypoints-once", "static"]),
    "comm_range": st.sampled_from([None, 2.9]),
    "apf": st.sampled_from(["default", "capped"]),      # capped: the push saturates, k_v > 0
    "offset_shift": st.booleans(),                      # every slot moved: the leader's is not (0, 0)
})


def build(f, duration=45.0):
    o = {k: v for k, v in f.items() if "." in k}
    o["simulation.duration"] = duration
    o["leader.start_time"] = 5.0
    if f["faults.loss_model"] == "bernoulli":
        o["faults.loss_probability"] = 0.2
    if f["faults.loss_model"] == "gilbert_elliott":
        o.update({"faults.good_to_bad": 0.1, "faults.bad_to_good": 0.3, "faults.loss_bad": 0.9, "faults.loss_good": 0.05})
    if f["agents.dynamics"] == "unicycle":
        o.update({"agents.max_speed": 0.6, "agents.max_turn_rate": 3.0, "agents.projection_distance": 0.1})
    if f["failure"]:
        o["failures"] = [{"agent": 2, "mode": f["failure"], "time": 20.0}]
    if f["obstacle"].startswith("waypoints"):          # once: 7.7 m at 0.3 m/s, at rest from t = 25.6 s on
        o["obstacles"] = [{"motion": "waypoints", "position": [3.0, 5.0], "waypoints": [[0.0, 1.0], [2.5, 2.0]],
                           "speed": 0.3, "loop": f["obstacle"] == "waypoints", "collision_radius": 0.2}]
    elif f["obstacle"] == "static":
        o["obstacles"] = [{"motion": "static", "position": [2.0, 2.0], "collision_radius": 0.3},
                          {"motion": "linear", "position": [4.0, 5.0], "velocity": [-0.1, -0.12], "start_time": 3.0}]
    if f["apf"] == "capped" and f["avoidance.law"] == "apf":
        o.update({"avoidance.gain": 0.2, "avoidance.max_speed": 0.25, "avoidance.velocity_gain": 0.5})
    if f["offset_shift"]:
        o["agents.offsets"] = (np.asarray(rf.load_scenario(f["base"]).agents.offsets) + [0.7, -0.3]).tolist()
    if f["comm_range"]:
        o["topology.comm_range"] = f["comm_range"]
        o["topology.hysteresis"] = min(f["topology.hysteresis"], 0.2)
    return with_overrides(rf.load_scenario(f["base"]), o)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(f=features, seed=st.integers(0, 2**16))
def test_compiled_equals_numpy_on_random_scenarios(f, seed):
    try:
        scenario = build(f)
    except InputError:                       # a combination the scenario rules refuse (for example R_c)
        return
    positions, _ = starts(scenario, 3, seed, 0.3)
    ref, ref_traj = numpy_run(scenario, positions, fresh(seed, 3))
    got, traj = compiled_run(scenario, positions, fresh(seed, 3))
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)


def test_an_obstacle_at_the_end_of_its_path_is_at_rest():
    """A waypoint obstacle that runs its path once (5.1 m at 0.5 m/s) and stops at (0.5, 0.5),
    on the leader's way: with oracle sensing the laws see its velocity, zero once it is there."""
    scenario = with_overrides(rf.load_scenario("paper-linear"), {
        "obstacles": [{"motion": "waypoints", "position": [3.0, 5.0], "waypoints": [[0.5, 0.5]], "speed": 0.5,
                       "loop": False, "collision_radius": 0.2}],
        "sensing.mode": "oracle", "simulation.duration": 50.0, "leader.start_time": 5.0})
    positions, _ = starts(scenario, 2, 3, 0.1)
    ref, ref_traj = numpy_run(scenario, positions, fresh(3, 2))
    got, traj = compiled_run(scenario, positions, fresh(3, 2))
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)
    assert ref.arrays["avoidance_active_steps"].sum() > 0          # the formation does meet it


@pytest.mark.parametrize("n", [8, 12])
def test_a_dense_formation_sums_long_runs_in_numpys_order(n):
    """n agents on a ring, every arc of the complete graph: each receiver sums n - 1 terms of
    eq. (2), and the RMS error sums n squared errors, in NumPy's order: with 8 terms or more
    NumPy sums pairwise (8 accumulators), below 8 in order (the kernel's two paths)."""
    angle = np.arange(n) * 2 * np.pi / n
    offsets = np.c_[1.2 * np.cos(angle), 1.2 * np.sin(angle)]
    offsets -= offsets[-1]                                   # the leader, agent 12, at its own slot
    leader_start = np.asarray(rf.load_scenario("paper-linear").agents.positions)[-1]
    scenario = with_overrides(rf.load_scenario("paper-linear"), {
        "agents.positions": (offsets + leader_start).tolist(), "agents.offsets": offsets.tolist(),
        "agents.headings": [0.0] * n, "formation.adjacency": (np.ones((n, n)) - np.eye(n)).tolist(),
        "agents.leader": n, "topology.comm_range": 3.0, "simulation.duration": 40.0, "leader.start_time": 5.0})
    positions, _ = starts(scenario, 2, 5, 0.3)
    ref, ref_traj = numpy_run(scenario, positions, fresh(5, 2))
    got, traj = compiled_run(scenario, positions, fresh(5, 2))
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)


def test_every_episode_draws_from_its_own_stream():
    """Episode b of a batch equals episode b run alone, in both engines, with every kind of draw."""
    s = with_overrides(rf.load_scenario("paper-linear"), {
        "simulation.duration": 40.0, "leader.start_time": 5.0, "sensing.noise_std": 0.05,
        "faults.missed_sample_probability": 0.2, "faults.loss_model": "gilbert_elliott", "faults.good_to_bad": 0.2,
        "faults.bad_to_good": 0.3})
    rz = Randomization(position_std=0.2, obstacle_position_std=0.3, obstacle_velocity_std=0.02)
    batch = {b: simulate_episodes(with_overrides(s, {"simulation.backend": b}), [0, 3, 5], seed=11, randomization=rz)
             for b in ("numpy", "compiled")}
    assert batch["compiled"].engine == "compiled" and batch["numpy"].engine == "numpy"
    for i, ep in enumerate([0, 3, 5]):
        alone = simulate_episodes(with_overrides(s, {"simulation.backend": "compiled"}), [ep], seed=11,
                                  randomization=rz)
        assert alone.episode_metrics[0] == batch["compiled"].episode_metrics[i]
        assert alone.metrics["packets_lost"] == batch["numpy"].episode_metrics[i]["packets_lost"]
        assert alone.metrics["link_break_events"] == batch["numpy"].episode_metrics[i]["link_break_events"]
    assert_tables_agree(batch["compiled"].table, batch["numpy"].table)
    # the draws matter: a different seed changes what was lost
    other = simulate_episodes(with_overrides(s, {"simulation.backend": "compiled"}), [0], seed=12, randomization=rz)
    assert other.metrics["packets_lost"] != batch["compiled"].episode_metrics[0]["packets_lost"]


def test_paper_scenarios_full_length_agree():
    """The paper's three scenarios, full length, one episode each: the numbers users rely on."""
    for name in ("paper-linear", "paper-circular", "paper-broken"):
        s = rf.load_scenario(name)
        ref = rf.simulate(with_overrides(s, {"simulation.backend": "numpy"}), record=False)
        got = rf.simulate(with_overrides(s, {"simulation.backend": "compiled"}), record=False)
        assert got.engine == "compiled" and ref.engine == "numpy"
        assert_tables_agree(got.table, ref.table)


def test_threads_give_the_same_table():
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 30.0, "leader.start_time": 2.0})
    positions, _ = starts(s, 9, 3, 0.4)
    one, _ = compiled_run(s, positions, fresh(3, 9), threads=1)
    two, _ = compiled_run(s, positions, fresh(3, 9), threads=2)
    three, _ = compiled_run(s, positions, fresh(3, 9), threads=3)
    for t in (two, three):
        for name in one.rows:
            assert np.array_equal(one.rows[name], t.rows[name], equal_nan=True)


# --- where it applies, and what the result says ----------------------------------------

@pytest.mark.parametrize("overrides, reason", [
    ({"avoidance.law": "orca"}, "avoidance.law 'orca'"),
    ({"avoidance.law": "cbf"}, "avoidance.law 'cbf'"),
    ({"agents.dynamics": "double_integrator"}, "agents.dynamics 'double_integrator'"),
    ({"topology.trust": "open"}, "topology.trust 'open'"),
    ({"simulation.neighbor_search": "tree"}, "KD-tree"),
])
def test_auto_falls_back_and_says_why(overrides, reason):
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 2.0, **overrides})
    result = rf.simulate(s, record=False)
    assert result.engine == "numpy" and reason in result.engine_note
    with pytest.raises(InputError, match=r"simulation.backend = 'compiled' does not cover this run: .*" + reason[:12]):
        rf.simulate(with_overrides(s, {"simulation.backend": "compiled"}), record=False)


def test_recording_and_shared_generators_fall_back():
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 2.0})
    assert rf.simulate(s).engine == "numpy"                                  # a trajectory is recorded
    assert "trajectory" in rf.simulate(s).engine_note
    assert rf.simulate(s, record=False).engine == "compiled"
    noisy = with_overrides(s, {"sensing.noise_std": 0.1})
    assert "shared" in rf.simulate(noisy, batch=2, record=False).engine_note
    assert rf.simulate(noisy, batch=1, record=False).engine == "compiled"   # one episode: one stream
    assert rf.simulate(with_overrides(s, {"simulation.backend": "numpy"}), record=False).engine_note is None


def test_backend_is_validated():
    with pytest.raises(InputError, match="simulation.backend"):
        with_overrides(rf.load_scenario("paper-linear"), {"simulation.backend": "gpu"})


# --- the kernel's helpers against NumPy, bit for bit ------------------------------------

@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 1e3), min_size=1, max_size=129))
# long runs of distinct values whose sums round (Hypothesis draws mostly short lists, often of
# repeated values, where a term read from the wrong place or added in another order can give
# the same sum): the unrolled loop from 16 terms on, and every leftover count after it
@example([1.0 / (i + 1) for i in range(129)])
@example([0.1 * (i + 1) for i in range(23)])
def test_numpy_sum_is_numpys_own_order(values):
    a = np.asarray(values[:128])
    assert K.numpy_sum(a) == np.add.reduce(a)
    b = np.asarray(values[:64])[None]                 # the metric's case: the mean over agents, axis 1
    assert K.numpy_sum(b[0]) == b.sum(axis=1)[0]
    # a run inside a longer array (eq. (2)'s terms of one receiver): nothing before or after it counts
    padded = np.concatenate([[1e300, -3e299], a, [7e299]])
    assert K._pairwise_sum(padded, 2, a.size) == np.add.reduce(a)


@numba.njit
def _kernel_max_min(a, b):
    return K._max(a, b), K._min(a, b)


@numba.njit
def _numba_max_min(a, b):
    return max(a, b), min(a, b)


numbers = st.one_of(st.floats(allow_nan=True), st.sampled_from([0.0, -0.0, math.inf, -math.inf, math.nan]),
                    st.integers(-2**62, 2**62))


@settings(max_examples=300, deadline=None)
@given(a=numbers, b=numbers)
@example(a=0.0, b=-0.0)
@example(a=-0.0, b=0.0)
@example(a=math.nan, b=1.0)
@example(a=1.0, b=math.nan)
@example(a=3, b=2.5)
def test_the_kernels_max_and_min_are_numbas_max_and_min(a, b):
    """``_max`` and ``_min`` (one LLVM comparison and a select) give numba's ``max`` and ``min``
    to the bit: the first argument where the comparison is false (a NaN, equal zeros of two
    signs), a float where one argument is."""
    got, expected = _kernel_max_min(a, b), _numba_max_min(a, b)
    for x, y in zip(got, expected):
        assert type(x) is type(y)
        assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


@settings(max_examples=300, deadline=None)
@given(st.floats(-50, 50))
def test_wrap_and_sinc_match_numpy(a):
    assert K._wrap_angle(a) == wrap_angle(np.array([a]))[0]
    assert K._sinc_half(a) == np.sinc(np.array([0.5 * a]) / np.pi)[0]


@settings(max_examples=300, deadline=None)
@given(st.floats(0, 20), st.floats(0.01, 5))
def test_root_comparisons_are_exact(d2, r):
    assert K._sqrt_le(d2, r, r * r) == (math.sqrt(d2) <= r)
    assert K._sqrt_lt(d2, r, r * r) == (math.sqrt(d2) < r)
    # exactly at the boundary, where the margin does not decide
    assert K._sqrt_le(r * r, r, r * r) == (math.sqrt(r * r) <= r)
    assert K._sqrt_lt(r * r, r, r * r) == (math.sqrt(r * r) < r)


@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_tie_breaks_agree(law):
    """A head-on approach at exactly the agent's y with the formation exactly at rest: the cross
    product, V_y and the axis factors are exactly 0, so every sgn(0) := +1 of the law decides
    the push (corrected: L = (1, -1); a tie broken the other way gives (1, 1))."""
    s = rf.load_scenario("paper-linear")
    s = with_overrides(s, {
        "agents.positions": [list(o) for o in s.agents.offsets],        # each agent in its slot, leader at 0
        "leader.motion": "stationary", "sensing.mode": "oracle", "simulation.duration": 25.0,
        "avoidance.law": law,
        "obstacles": [{"motion": "linear", "position": [2.0, 1.2], "velocity": [-0.2, 0.0], "collision_radius": 0.2}]})
    positions = np.asarray(s.agents.positions, float)[None]
    ref, ref_traj = numpy_run(s, positions, fresh(0, 1))
    got, traj = compiled_run(s, positions, fresh(0, 1))
    assert ref.arrays["avoidance_active_steps"][0, 0] > 0                # agent 1 was pushed
    first = np.flatnonzero(np.abs(ref_traj[0, 1:, 0] - ref_traj[0, :-1, 0]).sum(axis=1) > 0)[0]
    assert ref_traj[0, first + 1, 0, 1] < 1.2                          # the tie sent it to -y (L_y = -1)
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)


def test_an_agent_on_an_obstacles_centre_gets_no_apf_direction():
    """APF's direction ``e = X / rho`` has no value at ``rho = 0``; both engines take it as 0
    there (``reformation.avoidance.apf``), so an agent that starts exactly on a static
    obstacle's centre is not pushed at that step, and no NaN enters the run."""
    s = rf.load_scenario("paper-linear")
    s = with_overrides(s, {
        "avoidance.law": "apf", "sensing.mode": "oracle", "simulation.duration": 3.0,
        "obstacles": [{"motion": "static", "position": list(s.agents.positions[0]), "collision_radius": 0.2}]})
    positions = np.asarray(s.agents.positions, float)[None]
    ref, ref_traj = numpy_run(s, positions, fresh(0, 1))
    got, traj = compiled_run(s, positions, fresh(0, 1))
    assert np.isfinite(ref_traj).all() and np.isfinite(traj).all()
    assert ref.arrays["avoidance_active_steps"][0, 0] > 0                # agent 1 was pushed, after step 0
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)
