"""Metrics on frames built by hand: positions, arc states and errors are set directly, so
every expected value is derived in the comment beside it. Distances are chosen exact in
binary (3-4-5 triangles scaled by powers of two), so boundaries are tested exactly."""

import numpy as np
import pytest

from reformation.metrics import DEFAULT_METRICS, MetricContext, MetricFrame, Metrics

from .frames import assert_identical
from .reference_accumulator import MetricsAccumulator as Reference

DT = 0.5


def context(B, N, arcs=((1, 0),), link_of_arc=(0,), n_links=1, link_pairs=((0, 1),), obstacle_radius=(0.5,),
            agent_radius=0.2, protection_radius=1.0, settle_tolerance=0.125, restore_tolerance=0.25,
            search="dense"):
    return MetricContext(batch=B, n_agents=N, arcs=np.array(arcs, np.int64).reshape(-1, 2),
                         link_of_arc=np.array(link_of_arc, np.int64), n_links=n_links, dt=DT,
                         obstacle_radius=np.array(obstacle_radius, float), agent_radius=agent_radius,
                         protection_radius=protection_radius, settle_tolerance=settle_tolerance,
                         restore_tolerance=restore_tolerance, search=search,
                         adjacency=None, link_pairs=np.array(link_pairs, np.int64).reshape(-1, 2))


def run(ctx, positions, obstacles=None, up=None, error=None, **frame_fields):
    """Frames k = 0..K-1 at t = k dt from per-step arrays (``positions`` (K,B,N,2), ``up``
    (K,B,E), ``error`` (K,B,N)); unset ones: every arc up, zero error, no obstacle."""
    positions = np.asarray(positions, float)
    K, B, N = positions.shape[:3]
    obstacles = np.zeros((K, B, 0, 2)) if obstacles is None else np.asarray(obstacles, float)
    up = np.ones((K, B, ctx.n_arcs), bool) if up is None else np.asarray(up, bool)
    error = np.zeros((K, B, N)) if error is None else np.asarray(error, float)
    m = Metrics(ctx, DEFAULT_METRICS)
    ref = Reference(batch=B, n_agents=N, arcs=ctx.arcs, adjacency=ctx.adjacency, link_of_arc=ctx.link_of_arc,
                    n_links=ctx.n_links, dt=ctx.dt, obstacle_radius=ctx.obstacle_radius, agent_radius=ctx.agent_radius,
                    protection_radius=ctx.protection_radius, settle_tolerance=ctx.settle_tolerance,
                    restore_tolerance=ctx.restore_tolerance, search=ctx.search)
    zero = np.zeros((B, N, 2))
    for k in range(K):
        extra = {f: v[k] for f, v in frame_fields.items()}
        m.update(MetricFrame(t=k * DT, positions=positions[k], obstacles=obstacles[k], up=up[k], u_obs=zero,
                             velocity=zero, error=error[k], **extra))
        ref.update(k * DT, positions[k], obstacles[k], up[k], zero, zero, error[k], **extra)
    table = m.finalize()
    dicts = table.to_dicts()
    _RUNS.append((dicts, ref.finalize((K - 1) * DT, ctx.link_pairs)))
    return table, dicts


_RUNS = []


@pytest.fixture(autouse=True)
def _also_equal_to_the_previous_implementation():
    """After each test (so a wrong hand value fails the test itself first): every run also
    equals the previous accumulator's."""
    _RUNS.clear()
    yield
    for new, ref in _RUNS:       # the previous accumulator has no walls or deadlock metrics (they came later)
        added = ("min_wall_clearance", "wall_collisions", "deadlocked_agents")
        assert_identical([{k: v for k, v in d.items() if k not in added} for d in new], ref)


def far_agents(K, B, N):
    """Agents 10 m apart on the y axis, beyond every radius used here."""
    p = np.zeros((K, B, N, 2))
    p[..., 1] = 10.0 * np.arange(N)
    return p


@pytest.mark.parametrize("search", ["dense", "tree"])
def test_clearance_collisions_and_protection_time(search):
    # One static obstacle at the origin, collision radius 0.5, protection radius 1.0.
    # Agent 1 (index 0) moves along the x axis; agent 2 stays at (0, 10), 10 m away.
    x = [3.0, 1.0, 0.25, 0.25, 1.0, 0.5, 0.25, 1.0 + 2 ** -20]
    #    k=0  1    2     3     4    5    6     7
    # protection d <= 1.0 at k = 1..6 (k = 1 and 4 exactly on the radius count): 6 steps,
    #   time_in_protection = 6 * 0.5 = 3.0 s; k = 7 is just outside.
    # collision d < 0.5 at k = 2, 3, 6 (k = 5 exactly on the radius does not): onsets at
    #   k = 2 and k = 6 -> collisions = 2, collision_time = 3 * 0.5 = 1.5 s.
    # min_clearance = 0.25; per agent [0.25, 10.0].
    # Episode 2: agent 1 at (4, 3) all along: d = 5, nothing inside.
    K = len(x)
    p = far_agents(K, 2, 2)
    p[:, 0, 0, 0] = x
    p[:, 1, 0] = [4.0, 3.0]
    table, d = run(context(2, 2, search=search), p, obstacles=np.zeros((K, 2, 1, 2)))
    assert table.rows["collisions"].tolist() == [2, 0]
    assert d[0]["collision_time"] == 1.5 and d[1]["collision_time"] == 0.0
    assert d[0]["time_in_protection"] == [3.0, 0.0] and d[1]["time_in_protection"] == [0.0, 0.0]
    assert d[0]["min_clearance"] == 0.25 and d[1]["min_clearance"] == 5.0
    assert d[0]["min_clearance_per_agent"] == [0.25, 10.0]


@pytest.mark.parametrize("search", ["dense", "tree"])
def test_min_agent_separation_and_agent_contacts(search):
    # Agent 2 relative to agent 1 at (3,4) -> 5, (0.75,1) -> 1.25, (0.375,0.5) -> 0.625 (exact).
    rel = [(3.0, 4.0), (0.75, 1.0), (0.375, 0.5), (0.375, 0.5), (3.0, 4.0), (0.375, 0.5)]
    # separations 5, 1.25, 0.625, 0.625, 5, 0.625: min_agent_separation = 0.625.
    # Contact radius 0.7: d < 0.7 at k = 2, 3, 5, onsets at k = 2 and 5 -> 2 agent collisions.
    # Contact radius 0.625 (episode 2 below, same motion): d = 0.625 is not < 0.625 -> 0.
    p = np.zeros((len(rel), 1, 2, 2))
    p[:, 0, 1] = rel
    _, d = run(context(1, 2, agent_radius=0.7, search=search), p)
    assert d[0]["min_agent_separation"] == 0.625 and d[0]["agent_collisions"] == 2
    _, d = run(context(1, 2, agent_radius=0.625, search=search), p)
    assert d[0]["min_agent_separation"] == 0.625 and d[0]["agent_collisions"] == 0
    # three agents, the closest pair the last one (agents 2 and 3): (0, 10) and (0.75, 11) -> 1.25;
    # the others are 10 and sqrt(0.75^2 + 11^2) > 11 apart
    p3 = np.array([[[[0.0, 0.0], [0.0, 10.0], [0.75, 11.0]]]])
    _, d = run(context(1, 3, search=search), p3)
    assert d[0]["min_agent_separation"] == 1.25
    # a single agent: no pair, separation None
    _, d = run(context(1, 1, arcs=(), link_of_arc=(), n_links=0, link_pairs=()), np.zeros((3, 1, 1, 2)))
    assert d[0]["min_agent_separation"] is None and d[0]["link_events"] == {}


def test_settle_peak_and_restore_times():
    # settle_tolerance 0.125, restore_tolerance 0.25, dt 0.5; max error e per step k = 0..6
    # (agent 1 error 0, agent 2 error e), every arc up unless said.
    e = [
        [1.0, 0.5, 0.125, 0.0625, 0.375, 0.0625, 0.0625],   # ep 0
        [1.0, 0.5, 0.125, 0.0625, 0.0625, 0.0625, 0.0625],  # ep 1
        [1.0] * 7,                                            # ep 2
        [1.0, 0.5, 0.125, 0.0625, 0.0625, 0.0625, 0.0625],  # ep 3: arc down at k = 2
    ]
    # ep 0: settles at k = 2 (e = 0.125 <= 0.125 exactly, arcs up): settle_time 1.0.
    #   peak 1.0; peak after settling = max over k >= 3 (settled as of the previous step) = 0.375;
    #   within 0.25 from k = 5 on (k = 4 is out): restore_time 2.5; final error 0.0625, restored.
    # ep 1: settles 1.0; peak after settling over k >= 3: 0.0625 (the settle step's 0.125 is
    #   not after settling); within from k = 2 on: restore_time 1.0.
    # ep 2: never settles (None), peak after settling stays 0.0, restore None, not restored.
    # ep 3: the arc is down at k = 2, so it settles at k = 3 (t = 1.5); the arc is up again
    #   at k = 3 before settling: no break after settling, recovery_time None.
    err = np.zeros((7, 4, 2))
    err[:, :, 1] = np.array(e).T
    up = np.ones((7, 4, 1), bool)
    up[2, 3] = False
    table, d = run(context(4, 2), far_agents(7, 4, 2), up=up, error=err)
    assert [m["settle_time"] for m in d] == [1.0, 1.0, None, 1.5]
    assert [m["peak_formation_error"] for m in d] == [1.0, 1.0, 1.0, 1.0]
    assert [m["peak_formation_error_after_settle"] for m in d] == [0.375, 0.0625, 0.0, 0.0625]
    assert [m["restore_time"] for m in d] == [2.5, 1.0, None, 1.0]
    assert [m["final_formation_error"] for m in d] == [0.0625, 0.0625, 1.0, 0.0625]
    assert [m["formation_restored"] for m in d] == [True, True, False, True]
    assert [m["recovery_time"] for m in d] == [None] * 4
    assert d[3]["transient_link_breaks"] == 1 and d[3]["links_broken"] == 0
    # time averages: ep 0 sum of e = 2.1875 over 7 steps; RMS over the two agents is e / sqrt(2)
    assert d[0]["mean_formation_error_max"] == pytest.approx(2.1875 / 7)
    assert d[0]["mean_formation_error_rms"] == pytest.approx(2.1875 / 7 / np.sqrt(2))
    assert np.isnan(table.rows["settle_time"][2]) and "settle_time" in table.nullable


def test_link_events_outages_and_recovery_time():
    # Three agents; arcs 0: (2 <- 1), 1: (1 <- 2) form link "1-2"; arc 2: (3 <- 1) is link "1-3".
    # Zero error: ep 0 settles at k = 0 (t = 0). Arc states per step (1 = up), k = 0..7:
    #   k:    0    1    2    3    4    5    6    7
    #   arc0  1    0    0    1    1    1    1    1
    #   arc1  1    1    0    1    1    1    1    1
    #   arc2  1    1    0    1    0    1    1    1
    # Breaks after settling: k = 1 arc0 (link 1-2 goes down), k = 2 arc1 (1-2 already down,
    #   no new link break) and arc2 (1-3 down), k = 4 arc2 (1-3 down again).
    #   link_break_events = 3 (1-2 once, 1-3 twice), links_broken = 2, arc_break_events = 4;
    #   arc recoveries: k = 3 arcs 0, 1, 2 and k = 5 arc 2 -> per link 2 and 2.
    #   max_simultaneous_outage = 3 arcs (k = 2), max_simultaneous_link_outage = 2 (k = 2).
    #   first break t = 0.5 (k = 1); all arcs up for good from k = 5 (t = 2.5):
    #   recovery_time = 2.5 - 0.5 = 2.0.
    # ep 1: error 1.0 at k = 0, 1 and arcs 0, 1 as in ep 0, arc 2 always up: first all up with
    #   error <= 0.125 at k = 3, settle_time 1.5. Arc 0 breaks at k = 1 and arc 1 at k = 2, before
    #   settling: one transient break of link 1-2. The arcs come back at k = 3, the settle step
    #   itself, where the episode had not settled as of the previous step: transient too, so
    #   arc_recoveries stays 0. Nothing breaks after settling: recovery_time None, outage 0.
    up = np.ones((8, 2, 3), bool)
    up[1, :, 0] = up[2, :, 0] = up[2, :, 1] = False
    up[2, 0, 2] = up[4, 0, 2] = False
    err = np.zeros((8, 2, 3))
    err[:2, 1, 1] = 1.0
    ctx = context(2, 3, arcs=((1, 0), (0, 1), (2, 0)), link_of_arc=(0, 0, 1), n_links=2,
                  link_pairs=((0, 1), (0, 2)))
    table, d = run(ctx, far_agents(8, 2, 3), up=up, error=err)
    a, b = d
    assert a["settle_time"] == 0.0 and b["settle_time"] == 1.5
    assert a["link_break_events"] == 3 and a["links_broken"] == 2 and a["arc_break_events"] == 4
    assert a["max_simultaneous_outage"] == 3 and a["max_simultaneous_link_outage"] == 2
    assert a["recovery_time"] == 2.0 and a["links_recovered"] == 2 and a["transient_link_breaks"] == 0
    assert a["link_events"] == {
        "1-2": {"breaks": 1, "arc_breaks": 2, "arc_recoveries": 2, "transient_breaks": 0, "down_at_end": False},
        "1-3": {"breaks": 2, "arc_breaks": 2, "arc_recoveries": 2, "transient_breaks": 0, "down_at_end": False}}
    assert b["link_break_events"] == 0 and b["transient_link_breaks"] == 1 and b["recovery_time"] is None
    assert b["max_simultaneous_outage"] == 0 and b["max_simultaneous_link_outage"] == 0
    assert b["link_events"]["1-2"] == {"breaks": 0, "arc_breaks": 0, "arc_recoveries": 0, "transient_breaks": 1,
                                       "down_at_end": False}
    np.testing.assert_array_equal(table.arrays["link_events/breaks"], [[1, 2], [0, 0]])


def test_down_at_end_means_no_recovery_and_not_restored():
    # One arc; settled at k = 0; it breaks at k = 2 and stays down: recovery_time None,
    # links_down_at_end 1, arcs_down_at_end 1, not restored although the error is 0.
    up = np.ones((4, 1, 1), bool)
    up[2:] = False
    _, d = run(context(1, 2), far_agents(4, 1, 2), up=up)
    m = d[0]
    assert m["recovery_time"] is None and m["formation_restored"] is False
    assert m["links_down_at_end"] == 1 and m["arcs_down_at_end"] == 1 and m["links_recovered"] == 0
    assert m["link_events"]["1-2"]["down_at_end"] is True


def test_packet_loss():
    # Two arcs, 4 steps. lost: k=0 arc0; k=1 arcs 0,1; k=2 none; k=3 arc1 -> 4 lost.
    # silent: k=3 arc0 -> sent (up and not silent) = 2 + 2 + 2 + 1 = 7; rate 4/7.
    # lost or silent at once: 1, 2, 0, 2 -> max 2.
    lost = np.zeros((4, 1, 2), bool)
    lost[0, 0, 0] = lost[1, 0, :] = lost[3, 0, 1] = True
    silent = np.zeros((4, 1, 2), bool)
    silent[3, 0, 0] = True
    ctx = context(1, 2, arcs=((1, 0), (0, 1)), link_of_arc=(0, 0))
    _, d = run(ctx, far_agents(4, 1, 2), lost=lost, silent=silent)
    assert d[0]["packets_lost"] == 4 and d[0]["packet_loss_rate"] == 4 / 7 and d[0]["max_simultaneous_loss"] == 2


def test_effort_path_length_and_infeasible_steps():
    # |u_obs| = 5 for agent 1 at k = 1 only, |v| = 1.25 for agent 2 at every frame (3 frames, 2
    # steps; the final frame k = 2 is never applied): avoidance_active_steps [1, 0],
    # intervention_effort [2.5, 0], path_length [0, 2 * 0.625], infeasible at k = 1 only: [1, 0].
    ctx = context(1, 2)
    m = Metrics(ctx, DEFAULT_METRICS)
    p = far_agents(1, 1, 2)[0]
    for k in range(3):
        u = np.zeros((1, 2, 2))
        if k == 1:
            u[0, 0] = [3.0, 4.0]
        v = np.zeros((1, 2, 2))
        v[0, 1] = [0.75, 1.0]
        m.update(MetricFrame(k * DT, p, np.zeros((1, 0, 2)), np.ones((1, 1), bool), u, v, np.zeros((1, 2)),
                             infeasible=np.array([[k > 0, False]])))
    d = m.finalize().to_dicts()[0]
    assert d["avoidance_active_steps"] == [1, 0] and d["intervention_effort"] == [2.5, 0.0]
    assert d["path_length"] == [0.0, 1.25] and d["infeasible_steps"] == [1, 0]
    assert d["steps"] == 2 and d["dt"] == 0.5 and d["duration"] == 1.0
