"""``deadlocked_agents`` (docs/metrics.md, Deadlock): the rule on frames computed by hand, at
each of its boundaries, through the NumPy observer and the compiled engine's own
implementation (:mod:`reformation.sim._deadlock_kernel`), and on real runs."""

from __future__ import annotations

import numpy as np
import pytest

import reformation as rf
from reformation.config.scenario import parse_scenario, scenario_to_dict, with_overrides
from reformation.metrics import DEFAULT_METRICS, MetricContext, MetricFrame, Metrics
from reformation.metrics.deadlock import deadlock_window
from reformation.sim._deadlock_kernel import deadlocked

DT = 0.5


def run(positions, reference, *, time=2.0, distance=0.5, progress=0.05, error=None):
    """``deadlocked_agents`` of frames k = 0 .. K-1: ``positions`` (K, N, 2), ``reference``
    (K, N, 2) (or None: the ``error`` (K, N) stands for the distance), one episode; by the
    observer and, with a reference, by the compiled engine's function (they must agree)."""
    positions = np.asarray(positions, float)
    K, N = positions.shape[:2]
    ctx = MetricContext(batch=1, n_agents=N, arcs=np.zeros((0, 2), int), link_of_arc=np.zeros(0, int), n_links=0,
                        dt=DT, obstacle_radius=[], agent_radius=0.01, protection_radius=1.0, settle_tolerance=0.1,
                        restore_tolerance=0.1, link_pairs=np.zeros((0, 2), int), deadlock_time=time,
                        deadlock_distance=distance, deadlock_progress=progress)
    m = Metrics(ctx, DEFAULT_METRICS)
    for k in range(K):
        m.update(MetricFrame(t=k * DT, positions=positions[k][None], obstacles=np.zeros((1, 0, 2)),
                             up=np.zeros((1, 0), bool), u_obs=np.zeros((1, N, 2)), velocity=np.zeros((1, N, 2)),
                             error=np.zeros((1, N)) if error is None else np.asarray(error, float)[k][None],
                             reference=None if reference is None else np.asarray(reference, float)[k][None]))
    got = m.finalize().to_dicts()[0]["deadlocked_agents"]
    if reference is not None:
        out = np.zeros(1, np.int64)
        deadlocked(positions[None].copy(), np.asarray(reference, float), deadlock_window(time, DT), distance,
                   progress, out)
        assert int(out[0]) == got, "the compiled engine's rule disagrees with the observer's"
    return got


def still(K, d=1.0):
    """One agent at (d, 0), its reference at the origin, for K frames."""
    return np.tile([[[d, 0.0]]], (K, 1, 1)), np.zeros((K, 1, 2))


def test_the_window_in_steps():
    assert deadlock_window(2.0, 0.5) == 4
    assert deadlock_window(2.1, 0.5) == 5            # rounded up: at least deadlock_time
    assert deadlock_window(0.3, 0.1) == 3            # 0.3 / 0.1 = 2.9999999999999996: still 3
    assert deadlock_window(10.0, 0.05) == 200


def test_held_still_away_counts_after_exactly_the_window():
    # W = 4 steps: the stall starts at k = 0; k - s >= 4 first at k = 4, the fifth frame
    assert run(*still(4)) == 0
    assert run(*still(5)) == 1


def test_near_the_reference_is_no_stall_and_exactly_D_is_near():
    assert run(*still(20, d=0.5)) == 0              # d = D: not away (strict >)
    assert run(*still(20, d=0.5 + 1e-12)) == 1
    # away at k = 0 .. 2, near at k = 3 (the stall ends), away again from k = 4: a new stall,
    # deadlocked at k = 8 (8 - 4 = 4), the ninth frame
    p, r = still(9)
    p[3] = [0.25, 0.0]
    assert run(p, r) == 1
    assert run(p[:8], r[:8]) == 0


def test_progress_restarts_the_stall():
    # closing in by 0.06 m per step (more than delta = 0.05): progress every step, never deadlocked
    d = 3.0 - 0.06 * np.arange(30)
    p = np.stack([d, np.zeros(30)], axis=1)[:, None]
    assert run(p, np.zeros((30, 1, 2))) == 0
    # by 0.04 m per step: progress (0.05 below the peak) every second step... 0.08 > 0.05: still none
    d = 3.0 - 0.04 * np.arange(30)
    p = np.stack([d, np.zeros(30)], axis=1)[:, None]
    assert run(p, np.zeros((30, 1, 2))) == 0
    # by 0.01 m per step: progress every sixth step (0.06 > 0.05), the stall never reaches 4 steps? It
    # does: steps 0..5 are one stall (k - s = 4 at k = 4, before the 0.05 is gained at k = 6)
    d = 3.0 - 0.01 * np.arange(30)
    p = np.stack([d, np.zeros(30)], axis=1)[:, None]
    assert run(p, np.zeros((30, 1, 2))) == 1
    # with a larger window (W = 8), the same approach progresses in time: none
    assert run(p, np.zeros((30, 1, 2)), time=4.0) == 0


def test_progress_is_measured_from_the_farthest_since_the_stall_began():
    # pushed away from 1.0 to 2.0 over 3 steps, then back at 0.3 m per step: the first frame
    # 0.05 below the peak 2.0 (k = 4, d = 1.7) is progress; no 4-step stall anywhere
    d = np.array([1.0, 1.5, 1.8, 2.0, 1.7, 1.4, 1.1, 0.8, 0.5, 0.2])
    p = np.stack([d, np.zeros(len(d))], axis=1)[:, None]
    assert run(p, np.zeros((len(d), 1, 2))) == 0
    # held off: pushed 0.4 m away (less than D, so not moving on) and held there, no progress
    # for 4 steps: deadlocked at k = 4
    d = np.array([1.0, 1.2, 1.4, 1.4, 1.4, 1.0, 0.5])
    p = np.stack([d, np.zeros(len(d))], axis=1)[:, None]
    assert run(p, np.zeros((len(d), 1, 2))) == 1
    # pushed away farther than D is moving on (a new stall at k = 3, 0.6 m from k = 0)
    d = np.array([1.0, 1.2, 1.4, 1.6, 1.8, 1.5, 1.0, 0.5])
    p = np.stack([d, np.zeros(len(d))], axis=1)[:, None]
    assert run(p, np.zeros((len(d), 1, 2))) == 0


def test_an_agent_that_moves_on_is_not_deadlocked():
    # lagging 1 m behind a reference moving at 0.3 m per step: the distance never falls, but the
    # agent is 0.6 m (> D) from where the stall began every second step: a new stall each time
    K = 30
    r = np.stack([0.3 * np.arange(K), np.zeros(K)], axis=1)[:, None]
    p = r - [[1.0, 0.0]]
    assert run(p, r) == 0
    # shuffling in place (0.3 m back and forth) while the reference runs off: deadlocked
    p = np.stack([np.where(np.arange(K) % 2, 0.3, 0.0), np.zeros(K)], axis=1)[:, None]
    assert run(p, r) == 1
    # a step of exactly D (0.5 m) from where the stall began is not moving on (strict >): the
    # reference steps with it, the distance stays 5 m, the stall from k = 0 reaches W = 4 at
    # k = 4 (the fifth frame); a step of more starts a new stall at k = 1 (deadlocked at k = 5)
    for jump, want in ((0.5, 1), (0.5 + 1e-9, 0)):
        x = np.minimum(np.arange(5), 1) * jump
        p = np.stack([x, np.zeros(5)], axis=1)[:, None]
        r = np.stack([x + 5.0, np.zeros(5)], axis=1)[:, None]
        assert run(p, r) == want, jump


def test_agents_count_separately_and_a_stuck_then_freed_agent_counts():
    K = 12
    p = np.zeros((K, 3, 2))
    p[:, 0] = [2.0, 0.0]                                   # stuck all along
    p[:, 1] = [0.1, 0.0]                                   # at its reference
    p[:6, 2] = [3.0, 0.0]                                  # stuck for 6 frames (k - s = 5 >= 4), then arrives
    p[6:, 2] = [0.0, 0.0]
    assert run(p, np.zeros((K, 3, 2))) == 2


def test_frames_without_a_reference_use_the_formation_error():
    K = 6
    err = np.ones((K, 1))
    assert run(np.zeros((K, 1, 2)), None, error=err) == 1
    assert run(np.zeros((K, 1, 2)), None, error=0.5 * err) == 0


# --- real runs -------------------------------------------------------------------------------


def blocked(law="apf", **over):
    """The paper's formation sent at 0.2 m/s to x = 9 through a solid wall across its way at x = 3."""
    raw = scenario_to_dict(rf.load_scenario("paper-linear", {"simulation.duration": 60.0}))
    raw["obstacles"] = []
    raw["walls"] = [{"shape": "polygon", "points": [[3.0, -8.0], [3.4, -8.0], [3.4, 8.0], [3.0, 8.0]]}]
    raw["leader"] = {"motion": "constant_velocity", "velocity": [0.2, 0.0], "goal": [9.0, -1.0]}
    raw["avoidance"] = {"law": law}
    raw["formation"]["feedforward"] = True
    s = parse_scenario(raw)
    return with_overrides(s, over) if over else s


def test_a_formation_held_by_a_wall_is_deadlocked():
    # the barrier filter holds every agent 0.5 m (its safety distance) off the wall: all five stuck
    m = rf.simulate(blocked("cbf"), record=False).metrics
    assert m["deadlocked_agents"] == 5 and m["wall_collisions"] == 0
    assert m["min_wall_clearance"] == pytest.approx(0.5, abs=1e-9)
    # the potential field too, chattering at the wall (contacts, within 0.1 m, come and go)
    m = rf.simulate(blocked("apf"), record=False).metrics
    assert m["deadlocked_agents"] == 5 and m["wall_collisions"] > 5 and m["min_wall_clearance"] > 0
    # without avoidance the agents walk through the wall (a wall is no physics): no deadlock,
    # one contact each
    m = rf.simulate(blocked("none"), record=False).metrics
    assert m["deadlocked_agents"] == 0 and m["wall_collisions"] == 5
    assert m["min_wall_clearance"] == pytest.approx(-0.2, abs=1e-9)       # half the wall's 0.4 m
    # and a longer deadlock_time than the run (60 s) finds none
    m = rf.simulate(blocked("cbf", **{"metrics.deadlock_time": 100.0}), record=False).metrics
    assert m["deadlocked_agents"] == 0


def test_the_paper_scenarios_have_no_deadlock_in_either_engine():
    for name in ("paper-linear", "paper-circular", "paper-broken"):
        s = rf.load_scenario(name)
        a = rf.simulate(s, record=False)
        b = rf.simulate(with_overrides(s, {"simulation.backend": "numpy"}), record=False)
        assert a.engine == "compiled"
        assert a.metrics["deadlocked_agents"] == b.metrics["deadlocked_agents"] == 0, name


def test_both_engines_count_a_deadlock_alike():
    # a static obstacle on the leader's goal and a strong potential field (k = 1): the leader
    # rests where its tracking gain balances the push, about 0.64 m off its reference, and the
    # formation with it: all five stuck
    s = rf.load_scenario("paper-linear", {"obstacles": [{"motion": "static", "position": [6.0, 6.0]}],
                                          "simulation.duration": 120.0, "avoidance.law": "apf",
                                          "avoidance.gain": 1.0})
    a = rf.simulate(s, record=False, batch=1)
    b = rf.simulate(with_overrides(s, {"simulation.backend": "numpy"}), record=False)
    assert a.engine == "compiled"
    assert a.metrics["deadlocked_agents"] == b.metrics["deadlocked_agents"] == 5


def test_the_deadlock_keys_are_validated():
    from tests.errors import one_line_error

    assert one_line_error(rf.load_scenario, "paper-linear", {"metrics.deadlock_time": 0.0}) == (
        "metrics.deadlock_time must be > 0; got 0.0")
    assert one_line_error(rf.load_scenario, "paper-linear", {"metrics.deadlock_progress": -1.0}) == (
        "metrics.deadlock_progress must be > 0; got -1.0")
