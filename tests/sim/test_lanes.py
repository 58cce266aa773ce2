"""The lane kernel (:mod:`reformation.sim._lanes`) against the scalar kernel, its reference.

The lane kernel runs 64 episodes side by side with each episode's branches turned into
selects; it must give the scalar kernel's results to the bit (positions at every step and
every metric column), on randomized scenarios over every feature it covers, in any batch
and on any number of threads. The scalar kernel is held to the NumPy engine by
``tests/sim/test_compiled.py``; one test here holds the lanes to NumPy directly too.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.config.scenario import with_overrides
from reformation.sim import _kernel as K
from reformation.sim import _lanes
from reformation.sim import compiled as C
from reformation.sim.compiled import simulate_compiled
from reformation.sim.model import build_model, initial_state
from reformation.studies.episodes import EpisodeStreams

from .test_compiled import POSITION_TOL, assert_tables_agree, build, fresh, numpy_run, starts

W = _lanes.LANES


def run(scenario, positions, *, lanes, threads=1, obstacle_specs=None):
    B = positions.shape[0]
    model = build_model(scenario, B, obstacle_specs=obstacle_specs)
    state = initial_state(model, positions)
    traj = np.zeros((B, scenario.simulation.steps + 1, scenario.agents.count, 2))
    table = simulate_compiled(model, state, EpisodeStreams(fresh(1, B)), threads=threads, positions=traj, lanes=lanes)
    return table, traj


def assert_identical(a, b):
    """Every column equal to the bit (NaN where NaN)."""
    assert list(a.rows) == list(b.rows) and list(a.arrays) == list(b.arrays)
    for name in (*a.rows, *a.arrays):
        x = a.rows[name] if name in a.rows else a.arrays[name]
        y = b.rows[name] if name in b.rows else b.arrays[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


# --- what the lane kernel covers ----------------------------------------------------------

covered = st.fixed_dictionaries({
    "base": st.sampled_from(["paper-linear", "paper-circular", "paper-broken"]),
    "avoidance.law": st.sampled_from(["paper", "corrected", "none"]),
    "sensing.mode": st.sampled_from(["estimate", "oracle"]),
    "sensing.noise_std": st.just(0.0),
    "faults.missed_sample_probability": st.just(0.0),
    "topology.hysteresis": st.sampled_from([0.0, 0.25]),
    "topology.dwell_time": st.sampled_from([0.0, 0.5]),
    "faults.loss_model": st.just("none"),
    "faults.on_loss": st.just("drop"),
    "faults.delay_steps": st.just(0),
    "agents.dynamics": st.just("single_integrator"),
    "formation.feedforward": st.booleans(),
    "failure": st.sampled_from([None, "stop_moving"]),
    "obstacle": st.sampled_from(["scenario", "waypoints", "waypoints-once", "static"]),
    "comm_range": st.sampled_from([None, 2.9]),
    "apf": st.just("default"),
    "offset_shift": st.booleans(),
})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(f=covered, seed=st.integers(0, 2**16), std=st.sampled_from([0.1, 0.4]))
def test_lanes_equal_the_scalar_kernel_on_random_scenarios(f, seed, std):
    """One group of lanes and three episodes after it (a second group, filled up with copies
    of episode 0), every episode from its own start, so that lanes take different branches at
    different steps; against the scalar kernel, episode by episode."""
    scenario = build(f, duration=90.0)
    model = build_model(scenario, 1)
    ip, fp = C.pack(model)
    assert _lanes.covers(ip, fp[K.F_NOISE], fp[K.F_MISSED])
    positions, _ = starts(scenario, W + 3, seed, std)
    ref, ref_traj = run(scenario, positions, lanes=False)
    got, traj = run(scenario, positions, lanes=True)
    assert np.array_equal(traj, ref_traj)
    assert_identical(got, ref)


def test_the_random_scenarios_reach_the_branches():
    """The paper's scenarios push, break and restore links, collide and stall somewhere in a
    batch of lanes (else a test over them could not see a wrong push or a wrong link rule)."""
    total = {}
    for base, links in (("paper-linear", {}), ("paper-broken", {"topology.hysteresis": 0.25, "topology.dwell_time": 0.5})):
        s = with_overrides(rf.load_scenario(base), links)
        positions, _ = starts(s, W, 3, 0.4)
        table, _ = run(s, positions, lanes=True)
        for name in ("avoidance_active_steps", "link_break_events", "transient_link_breaks", "links_recovered",
                     "agent_collisions", "collisions", "deadlocked_agents"):
            column = table.rows[name] if name in table.rows else table.arrays[name]
            total[name] = total.get(name, 0) + int(column.sum())
    assert all(v > 0 for v in total.values()), total


def test_lanes_equal_numpy_on_a_batch_of_paper_linear():
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 30.0})
    positions, _ = starts(s, W, 8, 0.3)
    ref, ref_traj = numpy_run(s, positions, fresh(1, W))
    got, traj = run(s, positions, lanes=True)
    assert np.abs(traj - ref_traj).max() <= POSITION_TOL
    assert_tables_agree(got, ref)


@pytest.mark.parametrize("n", [8, 12])
def test_a_dense_formation_in_lanes(n):
    """n agents, the complete graph: eq. (2) sums of n - 1 terms and the RMS error of n take
    NumPy's pairwise order, per lane; 8 is the first count that NumPy sums pairwise (with 8
    accumulators), 7 the last it sums in order."""
    angle = np.arange(n) * 2 * np.pi / n
    offsets = np.c_[1.2 * np.cos(angle), 1.2 * np.sin(angle)]
    offsets -= offsets[-1]
    leader_start = np.asarray(rf.load_scenario("paper-linear").agents.positions)[-1]
    s = with_overrides(rf.load_scenario("paper-linear"), {
        "agents.positions": (offsets + leader_start).tolist(), "agents.offsets": offsets.tolist(),
        "agents.headings": [0.0] * n, "formation.adjacency": (np.ones((n, n)) - np.eye(n)).tolist(),
        "agents.leader": n, "topology.comm_range": 3.0, "simulation.duration": 20.0, "leader.start_time": 5.0})
    positions, _ = starts(s, W, 5, 0.3)
    ref, ref_traj = run(s, positions, lanes=False)
    got, traj = run(s, positions, lanes=True)
    assert np.array_equal(traj, ref_traj)
    assert_identical(got, ref)


def test_no_obstacle_and_several_obstacles():
    base = rf.load_scenario("paper-linear")
    for obstacles in ([], [{"motion": "static", "position": [2.0, 2.0], "collision_radius": 0.3},
                           {"motion": "linear", "position": [4.0, 5.0], "velocity": [-0.1, -0.12], "start_time": 3.0},
                           {"motion": "circular", "center": [3.0, 3.0], "radius": 1.5, "angular_velocity": 0.3}]):
        s = with_overrides(base, {"simulation.duration": 20.0, "obstacles": obstacles})
        positions, _ = starts(s, W + 1, 2, 0.3)
        ref, ref_traj = run(s, positions, lanes=False)
        got, traj = run(s, positions, lanes=True)
        assert np.array_equal(traj, ref_traj)
        assert_identical(got, ref)


def test_every_lane_follows_its_own_episodes_obstacles():
    """Per-episode tracks (what ``simulate_episodes`` randomises): a static, a linear and a
    circular obstacle whose origin, velocity, start time, centre and phase differ in every
    episode, some linear ones starting exactly at a step (``t >= start`` decides that step's
    velocity), over two groups of lanes; against the scalar kernel, episode by episode. The
    lanes evaluate static and linear tracks lane by lane, the circular one through
    ``_tracks`` per episode."""
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 20.0, "sensing.mode": "oracle"})
    B = 2 * W + 3
    rng = np.random.default_rng(21)
    dt = s.simulation.dt
    start = np.where(rng.random(B) < 0.5, rng.integers(0, 6, B) * dt, rng.uniform(0.0, 0.3, B))
    specs = [
        {"kind": "static", "origin": [2.0, 2.0] + rng.normal(0.0, 0.4, (B, 2))},
        {"kind": "linear", "origin": [1.6, 1.5] + rng.normal(0.0, 0.1, (B, 2)),    # in agent 2's sensing range
         "velocity": [-0.25, -0.3] + rng.normal(0.0, 0.05, (B, 2)), "start_time": start},
        {"kind": "circular", "center": [3.0, 3.0] + rng.normal(0.0, 0.4, (B, 2)), "radius": 1.5, "omega": 0.3,
         "phase": rng.uniform(0.0, 2 * np.pi, B)},
    ]
    s = with_overrides(s, {"obstacles": [
        {"motion": "static", "position": [2.0, 2.0], "collision_radius": 0.3},
        {"motion": "linear", "position": [4.0, 5.0], "velocity": [-0.25, -0.3], "collision_radius": 0.3},
        {"motion": "circular", "center": [3.0, 3.0], "radius": 1.5, "angular_velocity": 0.3,
         "collision_radius": 0.3}]})
    positions, _ = starts(s, B, 6, 0.3)
    ref, ref_traj = run(s, positions, lanes=False, obstacle_specs=specs)
    got, traj = run(s, positions, lanes=True, obstacle_specs=specs)
    assert np.array_equal(traj, ref_traj)
    assert_identical(got, ref)
    # the tracks differ from lane to lane where it counts: in what the agents saw and did
    same, same_traj = run(s, positions, lanes=True)
    assert not np.array_equal(got.rows["min_clearance"], same.rows["min_clearance"])
    assert not np.array_equal(traj, same_traj)


def test_any_batch_on_any_number_of_threads_is_the_scalar_kernels():
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 15.0})
    positions, _ = starts(s, 3 * W + 5, 4, 0.3)
    ref, _ = run(s, positions, lanes=False, threads=1)
    for threads in (1, 2, 3):
        got, _ = run(s, positions, lanes=None, threads=threads)
        assert_identical(got, ref)


# --- the comparisons: the squared test, and the root within rounding of the boundary -------

def test_a_lane_within_rounding_of_the_boundary_is_decided_by_its_root():
    """The root decides where the squared comparison and the root disagree, as in the NumPy
    engine. Radius 1: the next double above 1 is 1 + 2.2e-16, its root 1 + 1.1e-16 rounds
    (to even) to 1, so that lane is within though its square is past 1. Radius 0.8:
    0.8 * 0.8 is 0.6400000000000001, and sqrt(0.64) is 0.8, so a lane at 0.64 is not
    closer than 0.8 though its square is below the radius' square."""
    past_one = np.nextafter(1.0, 2.0)
    assert past_one > 1.0 * 1.0 and math.sqrt(past_one) == 1.0
    assert 0.64 < 0.8 * 0.8 and math.sqrt(0.64) == 0.8
    out = np.empty(W, np.bool_)
    a = np.full((2, W), 100.0)
    a[0, 5], a[0, 6], a[0, 7], a[0, 8] = past_one, 1.0, np.nan, 0.25
    _lanes._row_within(a, 0, 1.0, 1.0, _lanes.LE, out)
    assert out[5] and out[6] and not out[7] and out[8] and out.sum() == 3
    a[0, 5], a[0, 6] = 0.64, 0.6
    r, r2 = 0.8, 0.8 * 0.8
    _lanes._row_within(a, 0, r, r2, _lanes.LT, out)
    assert not out[5] and out[6] and not out[7] and out[8] and out.sum() == 2
    assert _lanes._row_gt(a, 0, r, r2, out)
    assert not out[5] and not out[6] and not out[7] and not out[8] and out.sum() == W - 4
    assert not _lanes._row_gt(np.full((1, W), 0.25), 0, r, r2, out) and not out.any()
    _lanes._row_within(a, 1, r, r2, _lanes.LE, out)                      # no lane near the boundary: the squares decide
    assert not out.any()


near_boundary = st.lists(st.one_of(st.integers(-6, 6).map(lambda u: ("ulps", u)),
                                   st.floats(0.0, 50.0).map(lambda x: ("any", x)),
                                   st.just(("nan", 0))), min_size=W, max_size=W)


@settings(max_examples=80, deadline=None)
@given(values=near_boundary, r=st.sampled_from([0.2, 0.5, 0.7, 0.8, 1.0, 1.1, 2.5, 2.9, 3.0, 0.1 + 0.2]))
def test_the_lane_comparisons_are_the_comparisons_of_the_root(values, r):
    r2 = r * r
    d2 = []
    for kind, v in values:
        if kind == "ulps":
            x = r2
            for _ in range(abs(v)):
                x = np.nextafter(x, np.inf if v > 0 else -np.inf)
            d2.append(x)
        else:
            d2.append(np.nan if kind == "nan" else v)
    a = np.asarray([d2])
    out = np.empty(W, np.bool_)
    _lanes._row_within(a, 0, r, r2, _lanes.LE, out)
    assert out.tolist() == [math.sqrt(x) <= r if not math.isnan(x) else False for x in d2]
    _lanes._row_within(a, 0, r, r2, _lanes.LT, out)
    assert out.tolist() == [math.sqrt(x) < r if not math.isnan(x) else False for x in d2]
    some = _lanes._row_gt(a, 0, r, r2, out)
    expect = [math.sqrt(x) > r if not math.isnan(x) else False for x in d2]
    assert out.tolist() == expect and some == any(expect)


# --- which runs go to lanes ----------------------------------------------------------------

@pytest.mark.parametrize("override, covered_", [
    ({}, True),
    ({"sensing.mode": "oracle", "sensing.noise_std": 0.05}, True),        # oracle sensing draws nothing
    ({"avoidance.law": "apf"}, False),
    ({"agents.dynamics": "unicycle"}, False),
    ({"sensing.noise_std": 0.05}, False),
    ({"faults.missed_sample_probability": 0.1}, False),
    ({"faults.loss_model": "bernoulli", "faults.loss_probability": 0.1}, False),
    ({"faults.delay_steps": 2}, False),
])
def test_the_lane_kernel_covers_ideal_links_and_no_draws(override, covered_):
    s = with_overrides(rf.load_scenario("paper-linear"), override)
    ip, fp = C.pack(build_model(s, 1))
    assert _lanes.covers(ip, fp[K.F_NOISE], fp[K.F_MISSED]) is covered_


def test_lanes_true_outside_the_lanes_is_an_error():
    s = with_overrides(rf.load_scenario("paper-linear"), {"avoidance.law": "apf", "simulation.duration": 1.0})
    model = build_model(s, W)
    with pytest.raises(ValueError, match="lanes=True: the lane kernel covers"):
        simulate_compiled(model, initial_state(model), None, lanes=True)


def test_auto_takes_the_lanes_for_a_batch_of_a_group_or_more_and_fills_its_last_group(monkeypatch):
    """A batch of at least one group runs in the lane kernel alone (its last group filled up),
    so it compiles one kernel; a smaller batch runs in the scalar kernel."""
    calls, scalar = [], []
    real, real_scalar = _lanes.run_lanes, K.run_episodes

    def counted(g0, g1, *args):
        calls.append(g1 - g0)
        return real(g0, g1, *args)

    def counted_scalar(b0, b1, *args):
        scalar.append(b1 - b0)
        return real_scalar(b0, b1, *args)

    monkeypatch.setattr(_lanes, "run_lanes", counted)
    monkeypatch.setattr(K, "run_episodes", counted_scalar)
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 1.0})
    for batch, groups, alone in ((W - 1, [], [W - 1]), (W, [1], []), (2 * W + 1, [3], []), (3 * W - 1, [3], [])):
        calls.clear()
        scalar.clear()
        model = build_model(s, batch)
        table = simulate_compiled(model, initial_state(model), None, threads=1)
        assert (calls, scalar) == (groups, alone), batch
        assert len(table) == batch and all(len(v) == batch for v in table.rows.values())


def test_the_filled_last_group_changes_no_episode():
    """Episode b of a batch whose last group is filled up equals episode b run among whole
    groups only: the fill (copies of episode 0) is dropped, and lanes do not share state."""
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 30.0})
    positions, _ = starts(s, 2 * W, 8, 0.3)
    whole, whole_traj = run(s, positions, lanes=True)
    part, part_traj = run(s, positions[:W + 5], lanes=True)
    assert np.array_equal(part_traj, whole_traj[:W + 5])
    for name in (*part.rows, *part.arrays):
        x = part.rows[name] if name in part.rows else part.arrays[name]
        y = whole.rows[name] if name in whole.rows else whole.arrays[name]
        assert np.array_equal(x, y[:W + 5], equal_nan=x.dtype.kind == "f"), name


def test_contacts_at_the_first_frame_count_in_every_group():
    """A static obstacle whose collision disc covers the whole arena: every agent is in
    contact from the first frame to the last, so each episode counts exactly N contact
    onsets (one per agent, at k = 0) and one collision step per step taken. The second group
    of lanes starts where the first left every agent in contact: the onset at its first frame
    must still count."""
    s = with_overrides(rf.load_scenario("paper-linear"), {
        "simulation.duration": 5.0, "avoidance.law": "none",
        "obstacles": [{"motion": "static", "position": [2.0, 2.0], "collision_radius": 100.0}]})
    positions, _ = starts(s, 2 * W, 6, 0.2)
    table, _ = run(s, positions, lanes=True)
    n, steps = s.agents.count, s.simulation.steps
    assert (table.rows["collisions"] == n).all()
    assert np.allclose(table.rows["collision_time"], steps * s.simulation.dt)


# --- the scalar kernel's plain variant (gen None: compiled without what the lanes lack) --------

def _after_pruning(gen_type):
    """What numba's branch pruning (the pass :class:`reformation.sim._jit.LeanPipeline` keeps)
    leaves of the scalar kernel for a generator of type ``gen_type``: the names assigned, and
    the attributes read from ``gen``."""
    from numba.core import ir
    from numba.core.analysis import dead_branch_prune
    from numba.core.compiler import run_frontend

    func_ir = run_frontend(K.run_episodes.py_func)
    args = [numba.typeof(1)] * 2 + [gen_type] + [numba.typeof(np.zeros(1))] * (K.run_episodes.py_func.__code__.co_argcount - 3)
    dead_branch_prune(func_ir, args)
    assigns = [st for blk in func_ir.blocks.values() for st in blk.find_insts(ir.Assign)]
    drawn = {st.value.attr for st in assigns
             if isinstance(st.value, ir.Expr) and st.value.op == "getattr" and st.value.value.name == "gen"}
    return {st.target.name for st in assigns}, drawn


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(f=covered, seed=st.integers(0, 2**16), std=st.sampled_from([0.1, 0.4]))
def test_the_plain_scalar_kernel_equals_the_full_one_on_what_the_lanes_cover(f, seed, std):
    """A run the lane kernel covers goes to the scalar kernel with gen None (numba compiles
    it without the loss, noise, unicycle and apf code); the same run with a generator (the
    scalar kernel with every feature) gives the same positions and metrics to the bit."""
    scenario = build(f, duration=60.0)
    positions, _ = starts(scenario, 3, seed, std)
    plain, plain_traj = run(scenario, positions, lanes=False)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_lanes, "covers", lambda *args: False)
        full, full_traj = run(scenario, positions, lanes=False)
    assert np.array_equal(plain_traj, full_traj)
    assert_identical(plain, full)


def test_the_plain_variant_is_compiled_without_the_code_of_the_others():
    """numba's branch pruning takes the generator's draws, the unicycle, the apf push and the
    lossy links out of the kernel for gen None before typing: none of their names is left, as
    they are for a generator (a branch left in would be typed and compiled, only slower; one
    that draws would not type at all)."""
    names, drawn = _after_pruning(numba.types.none)
    full_names, full_drawn = _after_pruning(numba.typeof(np.random.default_rng(0)))
    only_full = {"across", "phi", "half", "rho", "excess", "nrm", "slot", "was_lost", "seen"}   # unicycle, apf, loss, noise
    assert only_full <= full_names
    assert not only_full & names
    assert full_drawn == {"random", "normal"} and not drawn
    assert names < full_names


@pytest.mark.parametrize("override", [{"avoidance.law": "apf"}, {"agents.dynamics": "unicycle"},
                                      {"faults.delay_steps": 2}, {"sensing.noise_std": 0.05}])
def test_the_plain_variant_refuses_a_run_outside_it(override):
    """gen None with a feature the plain variant lacks is an error in the kernel, not a run
    without it (here covers is made to answer yes for such a run)."""
    s = with_overrides(rf.load_scenario("paper-linear"), {"simulation.duration": 2.0, **override})
    model = build_model(s, 1)
    state = initial_state(model, np.asarray(s.agents.positions, float)[None])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_lanes, "covers", lambda *args: True)
        with pytest.raises(ValueError, match="gen is None only for a run without draws"):
            simulate_compiled(model, state, np.random.default_rng(0), threads=1, lanes=False)


def test_an_agent_exactly_at_the_protection_radius_counts_in_every_lane():
    """A stopped agent 0.8 m from a static obstacle, the law's protection radius: its squared
    distance is the radius' square to the bit and its root the radius, so it is in protection
    at every step taken, time_in_protection = steps dt in every lane. The lanes' pre-filter
    (some lane within the radius' square and rounding) must let that lane through."""
    s = with_overrides(rf.load_scenario("paper-linear"), {
        "simulation.duration": 5.0,
        "failures": [{"agent": 1, "mode": "stop_moving", "time": 0.0}],
        "obstacles": [{"motion": "static", "position": [1.8, -2.0], "collision_radius": 0.2}]})
    start = np.asarray(s.agents.positions, float)
    prot = s.avoidance.instance.protection_radius
    d2 = (1.8 - start[0, 0]) ** 2 + (-2.0 - start[0, 1]) ** 2
    assert prot == 0.8 and d2 == prot * prot and math.sqrt(d2) == prot        # at the boundary, to the bit
    table, _ = run(s, np.repeat(start[None], W, axis=0), lanes=True)
    model = build_model(s, 1)
    expected = s.simulation.steps * model.dt
    np.testing.assert_array_equal(table.arrays["time_in_protection"][:, 0], np.full(W, expected))
    scalar, _ = run(s, np.repeat(start[None], 2, axis=0), lanes=False)
    np.testing.assert_array_equal(scalar.arrays["time_in_protection"][:, 0], np.full(2, expected))
