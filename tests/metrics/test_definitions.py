"""Every metric of the default set against its definition in docs/metrics.md.

Each test feeds hand-made frames (or runs a tiny real scenario whose motion is exact in
binary floating point) and compares with a value derived by hand in the comment beside
it, never with the code under test. Distances, errors and times are dyadic numbers (3-4-5
triangles scaled by powers of two, dt = 0.5 or 0.25), so every deterministic value is
compared exactly (``==``), event times to the step, and every boundary (a distance equal
to a radius, an error equal to a tolerance, an event at the first step k = 0 and at the
last step) is hit exactly. The proximity cases run through both neighbour searches
(``dense`` and ``tree``).

Conventions (docs/metrics.md): frames k = 0 .. K-1 at t_k = k dt; a run of ``steps``
steps has K = steps + 1 frames (the rollout feeds the state before each step and the
final state); ``duration`` is t of the last frame.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from reformation.config.scenario import parse_scenario
from reformation.core.spatial import Pairs
from reformation.metrics import BOOKKEEPING, DEFAULT_METRICS, MetricContext, MetricFrame, Metrics
from reformation.sim.model import build_model, initial_state
from reformation.sim.rollout import MetricsObserver, rollout

DT = 0.5
EPS = 2.0 ** -20            # "just beyond" a boundary, exact in binary
DOCS = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"
SEARCHES = ["dense", "tree"]


# --- hand-made frames --------------------------------------------------------------------------


def context(B, N, *, arcs=((1, 0),), link_of_arc=(0,), link_pairs=((0, 1),), obstacle_radius=(),
            agent_radius=0.01, protection_radius=1.0, settle_tolerance=0.125, restore_tolerance=0.25,
            search="dense", adjacency=None, n_intruders=0):
    link_pairs = np.array(link_pairs, np.int64).reshape(-1, 2)
    return MetricContext(batch=B, n_agents=N, arcs=np.array(arcs, np.int64).reshape(-1, 2),
                         link_of_arc=np.array(link_of_arc, np.int64), n_links=len(link_pairs), dt=DT,
                         obstacle_radius=np.array(obstacle_radius, float), agent_radius=agent_radius,
                         protection_radius=protection_radius, settle_tolerance=settle_tolerance,
                         restore_tolerance=restore_tolerance, search=search, n_intruders=n_intruders,
                         adjacency=adjacency, link_pairs=link_pairs)


def far_apart(K, B, N):
    """Agent i at (0, 10 i) at every step: beyond every radius used here."""
    p = np.zeros((K, B, N, 2))
    p[..., 1] = 10.0 * np.arange(N)
    return p


def collect(ctx, K, *, positions=None, obstacles=None, up=None, error=None, u_obs=None, velocity=None,
            duration=None, **per_step):
    """Feed frames k = 0 .. K-1 at t = k DT to the default metrics. Arrays are per step:
    ``positions`` (K,B,N,2), ``obstacles`` (K,B,M,2), ``up`` (K,B,E), ``error`` (K,B,N),
    ``u_obs``/``velocity`` (K,B,N,2); ``per_step``: optional frame fields as lists of K
    values (``lost``, ``silent``, ``admitted_extra``, ``infeasible``; None allowed). Unset:
    agents far apart, no obstacle, every arc up, zero error, zero commands."""
    B, N, E, M = ctx.batch, ctx.n_agents, ctx.n_arcs, ctx.n_obstacles
    positions = far_apart(K, B, N) if positions is None else np.asarray(positions, float)
    obstacles = np.zeros((K, B, M, 2)) if obstacles is None else np.asarray(obstacles, float)
    up = np.ones((K, B, E), bool) if up is None else np.asarray(up, bool)
    error = np.zeros((K, B, N)) if error is None else np.asarray(error, float)
    u_obs = np.zeros((K, B, N, 2)) if u_obs is None else np.asarray(u_obs, float)
    velocity = np.zeros((K, B, N, 2)) if velocity is None else np.asarray(velocity, float)
    m = Metrics(ctx, DEFAULT_METRICS)
    for k in range(K):
        m.update(MetricFrame(t=k * DT, positions=positions[k], obstacles=obstacles[k], up=up[k], u_obs=u_obs[k],
                             velocity=velocity[k], error=error[k], **{f: v[k] for f, v in per_step.items()}))
    table = m.finalize(duration)
    return table, table.to_dicts(), m


def check_search(m, search, obstacles=True):
    """The parametrised search is the one that ran (the tree case is not the dense one twice)."""
    prox = m["proximity"]
    assert prox.tree_agents == (search == "tree")
    if obstacles:
        assert prox.tree_obstacles == (search == "tree")


# --- the list of metrics -----------------------------------------------------------------------

# Every output of the default set: row columns, per-agent arrays, per-link arrays, bookkeeping.
ROWS = ["min_clearance", "min_agent_separation", "collisions", "collision_time", "agent_collisions",
        "settle_time", "peak_formation_error", "peak_formation_error_after_settle", "final_formation_error",
        "mean_formation_error_max", "mean_formation_error_rms", "links_broken", "link_break_events",
        "arc_break_events", "links_recovered", "transient_link_breaks", "links_down_at_end", "arcs_down_at_end",
        "max_simultaneous_outage", "max_simultaneous_link_outage", "extra_links", "intruder_links",
        "packets_lost", "packet_loss_rate", "max_simultaneous_loss", "formation_restored", "recovery_time",
        "restore_time", "min_wall_clearance", "wall_collisions", "deadlocked_agents"]
PER_AGENT = ["min_clearance_per_agent", "time_in_protection", "avoidance_active_steps", "intervention_effort",
             "path_length", "infeasible_steps"]
PER_LINK = ["breaks", "arc_breaks", "arc_recoveries", "transient_breaks", "down_at_end"]
NULLABLE = {"min_clearance", "min_clearance_per_agent", "min_agent_separation", "settle_time", "recovery_time",
            "restore_time", "min_wall_clearance"}


def test_the_default_set_produces_exactly_the_documented_metrics():
    table, _, _ = collect(context(1, 2, obstacle_radius=(0.5,)), 2, obstacles=np.full((2, 1, 1, 2), 5.0))
    assert set(table.rows) == {*ROWS, *BOOKKEEPING}
    assert set(table.arrays) == {*PER_AGENT, *(f"link_events/{f}" for f in PER_LINK)}
    assert table.nullable == NULLABLE
    # every name has an entry in docs/metrics.md, written `name` (a per-link field as `link_events/field`)
    text = DOCS.read_text()
    documented = set(re.findall(r"`([a-z_/]+)`", text))
    missing = {*ROWS, *PER_AGENT, *BOOKKEEPING, *(f"link_events/{f}" for f in PER_LINK)} - documented
    assert not missing, f"not in docs/metrics.md: {sorted(missing)}"


# --- proximity: clearance, contacts, protection time -------------------------------------------


@pytest.mark.parametrize("search", SEARCHES)
def test_obstacle_contacts_protection_and_clearance(search):
    # Obstacle o0 at (0, 0) with collision radius 0.5, o1 at (100, 0) with radius 0.25 (each
    # obstacle its own radius); protection radius R = 1.0; dt = 0.5; K = 9 frames.
    # Episode 0, distance of agent a0 (moving on the x axis) and of agent a1 (at (0, 10), 10 m
    # from o0, unless said) to the obstacles:
    #   k   a0                       a1                   contact?          in R?
    #   0   o0 0.25                  far                  a0-o0 (onset 1)   a0
    #   1   o0 0.5   (= r0)          far                  none (d < r)      a0 (d <= R)
    #   2   o0 0.375                 far                  a0-o0 (onset 2)   a0
    #   3   o0 0.375                 o0 0.25              a0-o0, a1-o0 (onset 3)  a0, a1
    #   4   o0 0.375                 far                  a0-o0             a0
    #   5   o0 1.0   (= R)           far                  none              a0 (d <= R)
    #   6   o0 1 + 2^-20             far                  none              none
    #   7   o1 0.125                 far                  a0-o1 (onset 4)   a0
    #   8   o1 0.25  (= r1)          o0 0.3125 (2-D)      a1-o0 (onset 5)   a0, a1
    # collisions = 5 onsets (the onset at the final frame k = 8 counts: an instant); contact at
    #   the frames {0, 2, 3, 4, 7, 8}, of which the steps taken are k < 8: collision_time =
    #   5 * 0.5 = 2.5 s (not the 5 onsets times dt); a contact at k = 0 is an onset.
    # time_in_protection: a0 at k = 0..5, 7 -> 7 * 0.5 = 3.5 s; a1 at k = 3 -> 0.5 s (k = 8 is
    #   the final frame). (With R halved to 0.5, a0 would count k = 0..4, 7: 3.0 s.)
    # min_clearance 0.125 (a0, k = 7); per agent [0.125, 0.25].
    # Episode 1: a0 at (0.75, 1.0) (d = 1.25 > R) at k = 0, then at (3, 4) (d = 5); a1 at (0, 10):
    #   no contact, nothing within R; min_clearance 1.25 at the first step; per agent [1.25, 10.0].
    K = 9
    p = far_apart(K, 2, 2)
    a0 = [(0.25, 0), (0.5, 0), (0.375, 0), (0.375, 0), (0.375, 0), (1.0, 0), (1 + EPS, 0), (100.125, 0), (99.75, 0)]
    p[:, 0, 0] = a0
    p[3, 0, 1] = (-0.25, 0.0)
    p[8, 0, 1] = (-0.1875, -0.25)                       # sqrt(0.1875^2 + 0.25^2) = 0.3125 exactly
    p[:, 1, 0] = (3.0, 4.0)
    p[0, 1, 0] = (0.75, 1.0)
    obstacles = np.zeros((K, 2, 2, 2))
    obstacles[:, :, 1] = (100.0, 0.0)
    ctx = context(2, 2, obstacle_radius=(0.5, 0.25), search=search)
    table, d, m = collect(ctx, K, positions=p, obstacles=obstacles)
    check_search(m, search)
    assert [e["collisions"] for e in d] == [5, 0]
    assert [e["collision_time"] for e in d] == [2.5, 0.0]
    assert [e["time_in_protection"] for e in d] == [[3.5, 0.5], [0.0, 0.0]]
    assert [e["min_clearance"] for e in d] == [0.125, 1.25]
    assert [e["min_clearance_per_agent"] for e in d] == [[0.125, 0.25], [1.25, 10.0]]
    assert table.rows["collision_time"].dtype == np.float64


@pytest.mark.parametrize("search", SEARCHES)
def test_protection_counts_an_obstacle_exactly_on_the_radius_and_not_the_final_frame(search):
    # Protection radius 0.75 this time; one obstacle at the origin, radius 0.125; K = 4 frames,
    # 3 steps (duration 1.5 s).
    # a0 at distance 2, 2, 0.75 (exactly R, at k = 2), then 0.5 at the final frame k = 3, which
    #   ends the run and is not a step taken: 1 step -> 0.5 s (the final frame still counts
    #   for the clearance: an instant, 0.5).
    # a1 at distance 0.375 < R/2 all along: the 3 steps taken -> 1.5 s, the whole duration.
    # Two obstacles within R at once count once: a second obstacle at the same place as the first.
    p = np.zeros((4, 1, 2, 2))
    p[:, 0, 0] = (2.0, 0.0)
    p[2, 0, 0] = (0.0, 0.75)
    p[3, 0, 0] = (0.0, -0.5)
    p[:, 0, 1] = (-0.375, 0.0)
    ctx = context(1, 2, obstacle_radius=(0.125, 0.125), protection_radius=0.75, search=search)
    _, d, m = collect(ctx, 4, positions=p, obstacles=np.zeros((4, 1, 2, 2)))
    check_search(m, search)
    assert d[0]["time_in_protection"] == [0.5, 1.5]
    assert d[0]["collisions"] == 0 and d[0]["collision_time"] == 0.0
    assert d[0]["min_clearance"] == 0.375 and d[0]["min_clearance_per_agent"] == [0.5, 0.375]


@pytest.mark.parametrize("search", SEARCHES)
def test_agent_contacts_and_separation(search):
    # Three agents on the x axis (y = 0), agent contact radius 0.5; x of (a0, a1, a2) per step.
    # Episode 0:
    #   k  x                        pair distances (01, 02, 12)   contacts (d < 0.5)
    #   0  (0, 0.25, 10)            0.25, 10, 9.75                01 (onset 1, first step)
    #   1  (0, 0.25, 10)            0.25, 10, 9.75                01 (continuing)
    #   2  (0, 0.5, 10)             0.5 (= radius), 10, 9.5       none
    #   3  (0, 0.375, 0.75)         0.375, 0.75, 0.375            01, 12 (onsets 2, 3)
    #   4  (0, 10, 10.25)           10, 10.25, 0.25               12 (continuing, though both moved)
    #   5  (10.125, 10, 10.25)      0.125, 0.125, 0.25            01, 02 (onsets 4, 5), 12
    # agent_collisions = 5; min_agent_separation = 0.125 (last step).
    # Episode 1: (0, 0.0625, 20) at k = 0, then (0, 5, 20): one contact at the first step,
    #   agent_collisions = 1, min_agent_separation = 0.0625 (first step).
    x = np.array([[[0, 0.25, 10], [0, 0.25, 10], [0, 0.5, 10], [0, 0.375, 0.75], [0, 10, 10.25], [10.125, 10, 10.25]],
                  [[0, 0.0625, 20]] + [[0, 5, 20]] * 5], float).transpose(1, 0, 2)     # (K, B, N)
    p = np.zeros((6, 2, 3, 2))
    p[..., 0] = x
    _, d, m = collect(context(2, 3, agent_radius=0.5, search=search), 6, positions=p)
    check_search(m, search, obstacles=False)
    assert [e["agent_collisions"] for e in d] == [5, 1]
    assert [e["min_agent_separation"] for e in d] == [0.125, 0.0625]
    # a contact radius equal to the smallest distance: d < r is false, nothing counts
    _, d, _ = collect(context(2, 3, agent_radius=0.0625, search=search), 6, positions=p)
    # (ep 0: no pair is ever closer than 0.125 -> 0; ep 1: 0.0625 is not < 0.0625 -> 0)
    assert [e["agent_collisions"] for e in d] == [0, 0]


@pytest.mark.parametrize("search", SEARCHES)
def test_proximity_when_nothing_is_there(search):
    # No obstacle: clearance None (NaN in the table), no contact, no protection time.
    _, d, _ = collect(context(1, 2, search=search), 3)
    e = d[0]
    assert e["min_clearance"] is None and e["min_clearance_per_agent"] == [None, None]
    assert e["collisions"] == 0 and e["collision_time"] == 0.0 and e["time_in_protection"] == [0.0, 0.0]
    assert e["min_agent_separation"] == 10.0 and e["agent_collisions"] == 0
    # One agent: no pair, separation None.
    table, d, _ = collect(context(1, 1, arcs=(), link_of_arc=(), link_pairs=(), search=search), 3)
    assert d[0]["min_agent_separation"] is None and np.isnan(table.rows["min_agent_separation"][0])


# --- effort -----------------------------------------------------------------------------------


def test_avoidance_effort_and_path_length():
    # dt = 0.5, K = 4 frames, 3 steps taken (k = 0, 1, 2; the final frame k = 3 ends the run and
    # its command is never applied), two agents.
    # u_obs of a0: (3, 4) at k = 0 (|u| = 5), 0 at k = 1, (0, 2^-30) at k = 2 (tiny but > 0, the
    #   last step taken), (6, 8) at the final frame (not counted).
    #   avoidance_active_steps = 2 (k = 0 and 2); intervention_effort = (5 + 2^-30) * 0.5.
    # velocity: a0 (0.75, 1) (|v| = 1.25) at k = 0 and k = 2 (first and last step), 0 at k = 1,
    #   (30, 40) at the final frame (not counted); a1 (-3, -4) (|v| = 5) at every frame.
    #   path_length a0 = 2 * 1.25 * 0.5 = 1.25 m, a1 = 3 * 5 * 0.5 = 7.5 m.
    u = np.zeros((4, 1, 2, 2))
    u[0, 0, 0] = (3.0, 4.0)
    u[2, 0, 0] = (0.0, 2.0 ** -30)
    u[3, 0, 0] = (6.0, 8.0)
    v = np.zeros((4, 1, 2, 2))
    v[[0, 2], 0, 0] = (0.75, 1.0)
    v[3, 0, 0] = (30.0, 40.0)
    v[:, 0, 1] = (-3.0, -4.0)
    _, d, _ = collect(context(1, 2), 4, u_obs=u, velocity=v)
    assert d[0]["avoidance_active_steps"] == [2, 0]
    assert d[0]["intervention_effort"] == [(5 + 2.0 ** -30) * 0.5, 0.0]
    assert d[0]["path_length"] == [1.25, 7.5]


# --- settling and the formation error ----------------------------------------------------------


def test_settle_time():
    # settle_tolerance 0.125, dt 0.5, K = 5; the max error e_k is agent 2's (agent 1's is 0).
    #   ep 0: e = 0.125 (= tolerance) at k = 0, then 1: settles at the first step, t = 0.0, and
    #         stays settled (the first time counts).
    #   ep 1: e = 0.125 + 2^-20 until k = 3, 0.125 at k = 4: settles at the last step, t = 2.0.
    #   ep 2: e = 1 all along: never, None.
    #   ep 3: e = 1, 0, 0.5, 0, 0 with the arc down at k = 1: k = 1 has the error but not the
    #         arc, k = 2 the arc but not the error: settles at k = 3, t = 1.5.
    #   ep 4: e = 1, 0.0625, 0.5, 0.0625, 0.5: settles at k = 1, t = 0.5 (not k = 3).
    e = [[0.125, 1, 1, 1, 1], [0.125 + EPS] * 4 + [0.125], [1] * 5, [1, 0, 0.5, 0, 0], [1, 0.0625, 0.5, 0.0625, 0.5]]
    err = np.zeros((5, 5, 2))
    err[:, :, 1] = np.array(e, float).T
    up = np.ones((5, 5, 1), bool)
    up[1, 3] = False
    table, d, _ = collect(context(5, 2), 5, up=up, error=err)
    assert [x["settle_time"] for x in d] == [0.0, 2.0, None, 1.5, 0.5]
    assert np.isnan(table.rows["settle_time"][2])


def test_formation_error_peaks_final_and_means():
    # Four agents, settle_tolerance 0.125, dt 0.5, K = 4; errors (e_1, e_2, e_3, e_4) per step,
    # emax = max_i e_i, rms = sqrt(mean_i e_i^2).
    #   ep 0: k0 (0,0,0,1)      emax 1      rms sqrt(1/4) = 0.5         (peak at the first step)
    #         k1 (0,0,0,0.125)  emax 0.125  rms sqrt(0.015625/4) = 0.0625   settles here
    #         k2 (0.0625 x 4)   emax 0.0625 rms 0.0625
    #         k3 (0,0,0,0.25)   emax 0.25   rms 0.125                   (after-settle peak, last step)
    #     peak 1.0; after settle: max over k > 1 = 0.25; final 0.25;
    #     mean max (1 + 0.125 + 0.0625 + 0.25) / 4 = 0.359375; mean rms (0.5 + 0.0625 + 0.0625 + 0.125) / 4 = 0.1875.
    #   ep 1: k0 (0,0,0,0.125) settles at the first step; k1 (0.5 x 4); k2 zeros; k3 (0,0,0,2):
    #     peak 2.0 (last step); after settle: max over k > 0 = 2.0; final 2.0;
    #     mean max (0.125 + 0.5 + 0 + 2) / 4 = 0.65625; mean rms (0.0625 + 0.5 + 0 + 1) / 4 = 0.390625.
    #   ep 2: k0 (0,0,0,1), k1 (0,0,0,0.125) settles, k2 (0,0,0,0.0625), k3 zeros:
    #     after settle 0.0625 (the settle step's 0.125 is not after settling); final 0.0;
    #     mean max (1 + 0.125 + 0.0625) / 4 = 0.296875; mean rms (0.5 + 0.0625 + 0.03125 + 0) / 4 = 0.1484375.
    #   ep 3: e = 1 all along: never settles, after-settle peak 0.0 (not None).
    err = np.zeros((4, 4, 4))
    err[:, 0, 3] = [1, 0.125, 0.0625, 0.25]
    err[2, 0, :] = 0.0625
    err[:, 1, 3] = [0.125, 0.5, 0, 2]
    err[1, 1, :] = 0.5
    err[:, 2, 3] = [1, 0.125, 0.0625, 0]
    err[:, 3, :] = 1.0
    _, d, _ = collect(context(4, 4), 4, error=err, positions=far_apart(4, 4, 4))
    assert [x["settle_time"] for x in d] == [0.5, 0.0, 0.5, None]
    assert [x["peak_formation_error"] for x in d] == [1.0, 2.0, 1.0, 1.0]
    assert [x["peak_formation_error_after_settle"] for x in d] == [0.25, 2.0, 0.0625, 0.0]
    assert [x["final_formation_error"] for x in d] == [0.25, 2.0, 0.0, 1.0]
    assert [x["mean_formation_error_max"] for x in d] == [0.359375, 0.65625, 0.296875, 1.0]
    assert [x["mean_formation_error_rms"] for x in d] == [0.1875, 0.390625, 0.1484375, 1.0]


def test_settled_at_the_last_step_has_no_after_settle_peak():
    # e = 1, 1, 0.125: settles at the last step (t = 1.0); no step after it: peak after 0.0.
    err = np.zeros((3, 1, 2))
    err[:, 0, 1] = [1, 1, 0.125]
    _, d, _ = collect(context(1, 2), 3, error=err)
    assert d[0]["settle_time"] == 1.0 and d[0]["peak_formation_error_after_settle"] == 0.0
    assert d[0]["peak_formation_error"] == 1.0 and d[0]["final_formation_error"] == 0.125


# --- link events ---------------------------------------------------------------------------------

# Three agents; arcs (receiver <- sender): a0 = 2 <- 1, a1 = 1 <- 2 (link L0 "1-2"), a2 = 3 <- 1
# (link L1 "1-3"), a3 = 3 <- 2 (link L2 "2-3"). A link is down while any of its arcs is.
LINK_CTX = dict(arcs=((1, 0), (0, 1), (2, 0), (2, 1)), link_of_arc=(0, 0, 1, 2), link_pairs=((0, 1), (0, 2), (1, 2)))


def _down(up, b, k, arcs):
    up[k, b, list(arcs)] = False


def test_link_events_outages_and_recovery():
    K = 8
    up = np.ones((K, 3, 4), bool)
    err = np.zeros((K, 3, 3))
    # ep 0: zero error, every arc up at k = 0: settles at k = 0. Arcs down per step:
    #   k1 {a0}: L0 breaks (link event 1; arc break 1); first break t = 0.5
    #   k2 {a0, a1, a2}: a1 breaks (arc break 2) but L0 is already down: no new link break;
    #     a2 breaks (arc break 3), L1 breaks (event 2); outage 3 arcs, 2 links
    #   k3 {a1}: a0 and a2 recover; k4 {}: a1 recovers, L0 up again
    #   k5 {a2}: L1 breaks (event 3; arc break 4); k6 {}: a2 recovers
    #   k7 {a2, a3} (last step): L1 breaks again (event 4), L2 breaks (event 5); arc breaks 5, 6;
    #     outage 2 arcs, 2 links; both down at the end.
    # link_break_events 5, links_broken 3 (distinct), arc_break_events 6, links_recovered 1 (L0),
    # links_down_at_end 2, arcs_down_at_end 2, max_simultaneous_outage 3 (k2),
    # max_simultaneous_link_outage 2 (k2 and k7; not the 3 arcs of k2);
    # per link: breaks [1, 3, 1], arc_breaks [2, 3, 1], arc_recoveries [2, 2, 0], transient [0, 0, 0],
    # down_at_end [F, T, T]. An arc is down at the end: recovery_time None, not restored (error 0),
    # restore_time 0.0 (the error was within all along: it does not look at links).
    for k, arcs in {1: [0], 2: [0, 1, 2], 3: [1], 5: [2], 7: [2, 3]}.items():
        _down(up, 0, k, arcs)
    # ep 1: error 1 on agent 2 at k = 0..2, then 0. Arcs down per step:
    #   k0 {a0, a1}: down from the first step: not a break (nothing before it)
    #   k1 {a2, a3}: L1, L2 break before settling: 2 transient link breaks; L0 up again
    #   k2 {a2}: k3 {}: every arc up and error 0: settles at k = 3 (t = 1.5)
    #   k5 {a3}, k6 {a3}: L2 breaks after settling (event 1, arc break 1), first break t = 2.5
    #   k7 {} (last step): all up again: recovery_time = 3.5 - 2.5 = 1.0.
    # max_simultaneous_outage 1 and max_simultaneous_link_outage 1: the 2 arcs / 2 links down at
    #   k0, k1 were before settling; per link: breaks [0, 0, 1], transient [0, 1, 1],
    #   arc_recoveries [0, 0, 1] (a3 at k7; the recoveries at k1..k3 are before settling).
    for k, arcs in {0: [0, 1], 1: [2, 3], 2: [2], 5: [3], 6: [3]}.items():
        _down(up, 1, k, arcs)
    err[:3, 1, 1] = 1.0
    # ep 2: nothing happens: every arc up, zero error.
    table, d, _ = collect(context(3, 3, **LINK_CTX), K, up=up, error=err)
    a, b, c = d
    assert [x["settle_time"] for x in d] == [0.0, 1.5, 0.0]
    assert (a["link_break_events"], a["links_broken"], a["arc_break_events"]) == (5, 3, 6)
    assert (a["links_recovered"], a["links_down_at_end"], a["arcs_down_at_end"], a["transient_link_breaks"]) == (1, 2, 2, 0)
    assert (a["max_simultaneous_outage"], a["max_simultaneous_link_outage"]) == (3, 2)
    assert a["link_events"] == {
        "1-2": {"breaks": 1, "arc_breaks": 2, "arc_recoveries": 2, "transient_breaks": 0, "down_at_end": False},
        "1-3": {"breaks": 3, "arc_breaks": 3, "arc_recoveries": 2, "transient_breaks": 0, "down_at_end": True},
        "2-3": {"breaks": 1, "arc_breaks": 1, "arc_recoveries": 0, "transient_breaks": 0, "down_at_end": True}}
    assert a["recovery_time"] is None and a["formation_restored"] is False and a["restore_time"] == 0.0
    assert (b["link_break_events"], b["links_broken"], b["arc_break_events"], b["transient_link_breaks"]) == (1, 1, 1, 2)
    assert (b["max_simultaneous_outage"], b["max_simultaneous_link_outage"]) == (1, 1)
    assert (b["links_recovered"], b["links_down_at_end"], b["arcs_down_at_end"]) == (1, 0, 0)
    assert b["link_events"] == {
        "1-2": {"breaks": 0, "arc_breaks": 0, "arc_recoveries": 0, "transient_breaks": 0, "down_at_end": False},
        "1-3": {"breaks": 0, "arc_breaks": 0, "arc_recoveries": 0, "transient_breaks": 1, "down_at_end": False},
        "2-3": {"breaks": 1, "arc_breaks": 1, "arc_recoveries": 1, "transient_breaks": 1, "down_at_end": False}}
    assert b["recovery_time"] == 1.0 and b["formation_restored"] is True and b["restore_time"] == 1.5
    for name in ("link_break_events", "links_broken", "arc_break_events", "links_recovered", "transient_link_breaks",
                 "links_down_at_end", "arcs_down_at_end", "max_simultaneous_outage", "max_simultaneous_link_outage"):
        assert c[name] == 0, name
    assert c["recovery_time"] is None and c["formation_restored"] is True
    np.testing.assert_array_equal(table.arrays["link_events/down_at_end"], [[False, True, True], [False] * 3, [False] * 3])


def test_recovery_time_from_the_first_break_to_all_up_for_good():
    # One arc, zero error (settled at k = 0), dt 0.5, K = 6; arc states (1 up) per step:
    #   ep 0: 1 0 1 1 1 1: breaks at k1 (t 0.5), up for good from k2 (t 1.0): 0.5 (one step)
    #   ep 1: 1 0 1 0 1 1: first break k1, broken again at k3, up for good from k4: 2.0 - 0.5 = 1.5
    #   ep 2: 1 1 1 1 1 0: breaks at the last step, down at the end: None
    #   ep 3: 1 1 1 1 0 1: breaks at k4 (t 2.0), up at the last step (t 2.5): 0.5
    states = ["101111", "101011", "111110", "111101"]
    up = np.array([[[c == "1"] for c in s] for s in states]).transpose(1, 0, 2)
    _, d, _ = collect(context(4, 2), 6, up=up)
    assert [x["recovery_time"] for x in d] == [0.5, 1.5, None, 0.5]
    assert [x["formation_restored"] for x in d] == [True, True, False, True]
    assert [x["link_break_events"] for x in d] == [1, 2, 1, 1]


# --- restore time ------------------------------------------------------------------------------


def test_restore_time_and_formation_restored():
    # restore_tolerance 0.25, settle_tolerance 0.125, dt 0.5, K = 5; max error per step:
    #   ep 0: 0.5, 0.25, 0.5, 0.25, 0.25: within (<= 0.25) from k3 on for good: 1.5; restored (0.25 <= 0.25)
    #   ep 1: 0.25 all along: within from the first step: 0.0
    #   ep 2: 0, 0, 0, 0, 0.25 + 2^-20: not within at the end: None, not restored
    #   ep 3: 0.5, 0.5, 0.5, 0.5, 0.25: within at the last step only: 2.0, restored
    #   ep 4: 0 all along, the arc down at the last step: restore_time 0.0 but not restored
    e = [[0.5, 0.25, 0.5, 0.25, 0.25], [0.25] * 5, [0, 0, 0, 0, 0.25 + EPS], [0.5] * 4 + [0.25], [0] * 5]
    err = np.zeros((5, 5, 2))
    err[:, :, 1] = np.array(e, float).T
    up = np.ones((5, 5, 1), bool)
    up[4, 4] = False
    table, d, _ = collect(context(5, 2), 5, up=up, error=err)
    assert [x["restore_time"] for x in d] == [1.5, 0.0, None, 2.0, 0.0]
    assert [x["formation_restored"] for x in d] == [True, True, False, True, False]
    assert table.rows["formation_restored"].dtype == bool and np.isnan(table.rows["restore_time"][2])


# --- admission, communication, infeasible -----------------------------------------------------


def test_extra_and_intruder_links():
    # Three agents and one intruder (sender index 3). A has arcs a0 = 2 <- 1 and a1 = 3 <- 1; the
    # link model also has a2 = 1 <- 2, which A does not contain (adjacency[0, 1] = 0). K = 3.
    #   ep 0: a2 up at k0 and k1 (one distinct arc outside A: 1); admitted pairs (receiver, sender):
    #         k1 (1 <- intruder), k2 (1 <- intruder) again and (3 <- 2): 2 distinct.
    #         extra_links = 1 + 2 = 3; intruder_links = 1.
    #   ep 1: a2 down all along; admitted (2 <- intruder) at k0, (3 <- intruder) at k2 (last step),
    #         (1 <- 3) at k2: extra_links 3, intruder_links 2.
    A = np.zeros((3, 3), int)
    A[1, 0] = A[2, 0] = 1
    ctx = context(2, 3, arcs=((1, 0), (2, 0), (0, 1)), link_of_arc=(0, 1, 0), link_pairs=((0, 1), (0, 2)),
                  adjacency=A, n_intruders=1)
    up = np.ones((3, 2, 3), bool)
    up[2, 0, 2] = False
    up[:, 1, 2] = False

    def pairs(*triples):
        e, i, j = (np.array(x, np.int64) for x in zip(*triples)) if triples else (np.zeros(0, np.int64),) * 3
        return Pairs(e, i, j, np.zeros(len(e)))

    admitted = [pairs((1, 1, 3)), pairs((0, 0, 3)), pairs((0, 0, 3), (0, 2, 1), (1, 0, 2), (1, 2, 3))]
    _, d, _ = collect(ctx, 3, up=up, admitted_extra=admitted)
    assert [x["extra_links"] for x in d] == [3, 3]
    assert [x["intruder_links"] for x in d] == [1, 2]
    # nothing admitted (frames without admitted_extra, no arc outside A up): 0, 0
    up[:, :, 2] = False
    _, d, _ = collect(ctx, 3, up=up)
    assert [(x["extra_links"], x["intruder_links"]) for x in d] == [(0, 0), (0, 0)]


def test_packet_loss_counts():
    # Two arcs, K = 3. lost is in range and sent; silent is in range, sender not transmitting.
    #   ep 0: k0 a0 lost (first step); k1 a0 out of range (down), a1 silent; k2 a0 and a1 lost (last).
    #     packets_lost 3; sent (up and not silent) 2 + 0 + 2 = 4; rate 3/4 = 0.75;
    #     lost or silent at once 1, 1, 2: max_simultaneous_loss 2.
    #   ep 1: both arcs silent all along: lost 0, sent 0: rate 0.0 (not NaN); max_simultaneous_loss 2.
    ctx = context(2, 2, arcs=((1, 0), (0, 1)), link_of_arc=(0, 0))
    up = np.ones((3, 2, 2), bool)
    up[1, 0, 0] = False
    lost = np.zeros((3, 2, 2), bool)
    lost[0, 0, 0] = lost[2, 0, :] = True
    silent = np.zeros((3, 2, 2), bool)
    silent[1, 0, 1] = True
    silent[:, 1, :] = True
    _, d, _ = collect(ctx, 3, up=up, lost=list(lost), silent=list(silent))
    assert [x["packets_lost"] for x in d] == [3, 0]
    assert [x["packet_loss_rate"] for x in d] == [0.75, 0.0]
    assert [x["max_simultaneous_loss"] for x in d] == [2, 2]
    # frames without a communication model (lost None) count nothing
    _, d, _ = collect(ctx, 3, lost=[None] * 3, silent=[None] * 3)
    assert (d[0]["packets_lost"], d[0]["packet_loss_rate"], d[0]["max_simultaneous_loss"]) == (0, 0.0, 0)


def test_infeasible_steps():
    # Per agent, steps whose infeasible flag is set; a frame with infeasible None counts nothing;
    # the final frame is not a step taken.
    #   k0 [T, F] (first step), k1 None, k2 [T, T] (last step), k3 [T, T] (final frame): [2, 1].
    flags = [np.array([[True, False]]), None, np.array([[True, True]]), np.array([[True, True]])]
    _, d, _ = collect(context(1, 2), 4, infeasible=flags)
    assert d[0]["infeasible_steps"] == [2, 1]


def test_bookkeeping_and_nothing_happens():
    # K = 5 frames at dt 0.5: steps 4, duration = t of the last frame 2.0 (or the one given).
    # Nothing happens: agents (0, 0) and (0, 10) at rest at their slots, an obstacle at (24, 10),
    # sqrt(24^2 + 10^2) = 26 m and 24 m from them.
    table, d, _ = collect(context(1, 2, obstacle_radius=(0.5,)), 5, obstacles=np.full((5, 1, 1, 2), (24.0, 10.0)))
    e = d[0]
    assert (e["steps"], e["dt"], e["duration"]) == (4, 0.5, 2.0)
    assert e["min_clearance"] == 24.0 and e["min_clearance_per_agent"] == [26.0, 24.0]
    assert (e["collisions"], e["collision_time"], e["agent_collisions"]) == (0, 0.0, 0)
    assert e["min_agent_separation"] == 10.0 and e["time_in_protection"] == [0.0, 0.0]
    assert e["avoidance_active_steps"] == [0, 0] and e["intervention_effort"] == [0.0, 0.0]
    assert e["path_length"] == [0.0, 0.0] and e["infeasible_steps"] == [0, 0]
    assert e["settle_time"] == 0.0 and e["restore_time"] == 0.0 and e["recovery_time"] is None
    assert e["formation_restored"] is True and e["final_formation_error"] == 0.0
    assert e["peak_formation_error"] == 0.0 and e["peak_formation_error_after_settle"] == 0.0
    assert (e["extra_links"], e["intruder_links"], e["packets_lost"], e["packet_loss_rate"]) == (0, 0, 0, 0.0)
    _, d, _ = collect(context(1, 2), 5, duration=2.25)
    assert d[0]["duration"] == 2.25 and d[0]["steps"] == 4


# --- tiny real scenarios ------------------------------------------------------------------------
# The numpy engine through the rollout (reformation.sim.rollout), as `reformation run` feeds the
# metrics. dt = 0.25 and speeds of 0.5 m/s: every position is a multiple of 0.125 m, exact.

REAL = {"simulation": {"dt": 0.25, "duration": 10.0}, "sensing": {"sampling_period": 0.25},
        "avoidance": {"law": "none"}}


class _Track:
    """A rollout observer keeping the positions, obstacles and arc states of episode 0."""

    def __init__(self):
        self.positions, self.obstacles, self.up = [], [], []

    def update(self, k, state, info, error):
        self.positions.append(state.positions[0].copy())
        self.obstacles.append(info.obstacle_pos[0].copy())
        self.up.append(info.up[0].copy())


def run_real(raw):
    model = build_model(parse_scenario(raw))
    observer, track = MetricsObserver(model, 1), _Track()
    rollout(model, initial_state(model), np.random.default_rng(model.scenario.simulation.seed),
            observers=[observer, track])
    table = observer.finalize()
    return table.to_dicts(model.link_pairs)[0], observer, track


@pytest.mark.parametrize("search", SEARCHES)
def test_real_run_leader_out_and_back_breaks_and_restores_a_link(search):
    # Leader (agent 1) from (0, 0) along the waypoints (2, 0) then (0, 0) at 0.5 m/s; agent 2
    # stops moving at t = 0 at its slot (-1, 0); agent 2 listens to the leader (one arc).
    # R_c = 2.5, hysteresis 0.5 (break above 2.5, restore at or below 2.0); dt 0.25, 10 s: K = 41.
    # Leader x_k = 0.125 k (k <= 16), 4 - 0.125 k (16 <= k <= 32), 0 after; d_k = 1 + x_k.
    #   up while d <= 2.5: k <= 12 (k = 12: d = 2.5 exactly, up); breaks at k = 13 (t 3.25).
    #   restored at d <= 2.0: x <= 1 on the way back: k = 24 (d = 2.0 exactly), t 6.0.
    #   recovery_time = 6.0 - 3.25 = 2.75 s.
    # Error: agent 2's e = x_k (the leader's 0), settle_tolerance 0.05: settles at k = 0 (t 0.0).
    #   peak 2.0 (k = 16), after settle 2.0, final 0.0.
    #   mean max = sum x_k / 41 = (0.125 * 136 + (64 - 0.125 * 392)) / 41 = (17 + 15) / 41 = 32 / 41.
    #   restore_tolerance 0.25: within from x = 0.25 on the way back: k = 30, t 7.5.
    # path_length: leader 0.5 m/s for k = 0..31 (stopped from k = 32): 32 * 0.125 = 4.0 m; agent 2 0.
    raw = {**REAL, "simulation": {**REAL["simulation"], "neighbor_search": search},
           "agents": {"positions": [[0.0, 0.0], [-1.0, 0.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
           "formation": {"adjacency": [[0, 0], [1, 0]]},
           "leader": {"motion": "waypoints", "waypoints": [[2.0, 0.0], [0.0, 0.0]], "speed": 0.5},
           "topology": {"comm_range": 2.5, "hysteresis": 0.5},
           "failures": [{"agent": 2, "time": 0.0, "mode": "stop_moving"}],
           "metrics": {"settle_tolerance": 0.05, "restore_tolerance": 0.25}}
    m, observer, track = run_real(raw)
    check_search(observer.metrics, search, obstacles=False)
    # the premise: the motion is the hand one, exactly, and the arc is up where the rule says
    x = [0.125 * k if k <= 16 else max(4 - 0.125 * k, 0.0) for k in range(41)]
    assert [p[0, 0] for p in track.positions] == x and all(p[1, 0] == -1.0 for p in track.positions)
    assert [bool(u[0]) for u in track.up] == [k <= 12 or k >= 24 for k in range(41)]
    assert (m["steps"], m["duration"], m["settle_time"]) == (40, 10.0, 0.0)
    assert (m["link_break_events"], m["arc_break_events"], m["links_broken"], m["links_recovered"]) == (1, 1, 1, 1)
    assert (m["max_simultaneous_outage"], m["max_simultaneous_link_outage"], m["links_down_at_end"]) == (1, 1, 0)
    assert m["recovery_time"] == 2.75 and m["restore_time"] == 7.5 and m["formation_restored"] is True
    assert (m["peak_formation_error"], m["peak_formation_error_after_settle"], m["final_formation_error"]) == (2.0, 2.0, 0.0)
    assert m["mean_formation_error_max"] == 32 / 41
    assert m["mean_formation_error_rms"] == pytest.approx(32 / 41 / 2 ** 0.5, rel=1e-15, abs=1e-12)
    assert m["path_length"] == [4.0, 0.0] and m["min_agent_separation"] == 1.0


@pytest.mark.parametrize("search", SEARCHES)
def test_real_run_obstacle_crossing_at_constant_speed(search):
    # Agents at rest at their slots (0, 0) and (0, -10) (law "none", zero error). One obstacle from
    # (-3, 0) at (0.5, 0) m/s, collision radius 0.25; the protection radius of a law without one is
    # sensing.detection_radius = 1.0. dt 0.25, 10 s: K = 41, obstacle x_k = -3 + 0.125 k.
    #   d to agent 1 = |x_k|: within R (<= 1) for -1 <= x <= 1: k = 16..32 (both ends exactly on R),
    #     17 steps: time_in_protection 17 * 0.25 = 4.25 s (agent 2 is >= 10 m away: 0).
    #   contact (d < 0.25): x = -0.125, 0, 0.125: k = 23..25 (k = 22, 26 exactly on the radius do
    #     not count): one collision, collision_time 3 * 0.25 = 0.75 s.
    #   min_clearance 0.0 at k = 24; per agent [0.0, 10.0]; min_agent_separation 10.0.
    raw = {**REAL, "simulation": {**REAL["simulation"], "neighbor_search": search},
           "agents": {"positions": [[0.0, 0.0], [0.0, -10.0]], "offsets": [[0.0, 0.0], [0.0, -10.0]], "leader": 1},
           "formation": {"adjacency": [[0, 0], [1, 0]]}, "topology": {"comm_range": 20.0},
           "obstacles": [{"motion": "linear", "position": [-3.0, 0.0], "velocity": [0.5, 0.0],
                          "collision_radius": 0.25}]}
    m, observer, track = run_real(raw)
    check_search(observer.metrics, search)
    assert observer.context.protection_radius == 1.0
    assert [o[0, 0] for o in track.obstacles] == [-3 + 0.125 * k for k in range(41)]
    assert m["time_in_protection"] == [4.25, 0.0]
    assert (m["collisions"], m["collision_time"]) == (1, 0.75)
    assert m["min_clearance"] == 0.0 and m["min_clearance_per_agent"] == [0.0, 10.0]
    assert m["min_agent_separation"] == 10.0 and m["agent_collisions"] == 0
    assert m["settle_time"] == 0.0 and m["recovery_time"] is None and m["restore_time"] == 0.0


def test_real_run_bernoulli_packet_loss_within_its_binomial_band():
    # Two agents at rest at their slots, linked both ways; Bernoulli loss p = 0.25 per arc and step;
    # agent 2 stops transmitting at t = 1250 s. dt 0.25, 2500 s: K = 10001 frames, 2 arcs.
    #   silent arc-steps: arc 1 <- 2 from k = 5000 to 10000: 5001; sent = 2 * 10001 - 5001 = 15001.
    #   packets_lost ~ Binomial(15001, 0.25): mean 3750.25, sd sqrt(15001 * 0.1875) = 53.0;
    #   band 5 sd (false alarm ~ 6e-7): |rate - 0.25| <= 5 * sqrt(0.1875 / 15001) = 0.0177.
    #   (Silent arc-steps in the denominator give 3750 / 20002 = 0.19, as lost 0.58: both far outside.)
    #   packet_loss_rate = packets_lost / 15001 exactly; max_simultaneous_loss 2 (both arcs at once:
    #   once the sender is silent, any loss on the other arc; P(never in 5000 steps) = 0.75^5000).
    raw = {**REAL, "simulation": {"dt": 0.25, "duration": 2500.0},
           "agents": {"positions": [[0.0, 0.0], [-1.0, 0.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
           "formation": {"adjacency": [[0, 1], [1, 0]]},
           "faults": {"loss_model": "bernoulli", "loss_probability": 0.25},
           "failures": [{"agent": 2, "time": 1250.0, "mode": "stop_transmitting"}]}
    m, _, _ = run_real(raw)
    sent, p = 2 * 10001 - 5001, 0.25
    assert m["packet_loss_rate"] == m["packets_lost"] / sent
    assert abs(m["packet_loss_rate"] - p) <= 5 * (p * (1 - p) / sent) ** 0.5
    assert m["max_simultaneous_loss"] == 2 and m["link_break_events"] == 0


# --- over the steps taken: a whole-run time is the duration, a path the distance travelled ---------


def test_time_in_protection_is_at_most_the_duration():
    # A static obstacle 0.125 m from agent 1 (collision radius 0.25, R = 1) for a 1.0 s run at dt 0.25:
    # 4 steps, 5 frames; in protection and in contact all along: 4 steps * 0.25 = 1.0 s, the
    # duration (counting the final frame too gave 1.25 s, before the definition was fixed).
    raw = {**REAL, "simulation": {"dt": 0.25, "duration": 1.0},
           "agents": {"positions": [[0.0, 0.0], [-1.0, 0.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
           "formation": {"adjacency": [[0, 0], [1, 0]]},
           "obstacles": [{"position": [0.125, 0.0], "collision_radius": 0.25}]}
    m, _, _ = run_real(raw)
    assert m["time_in_protection"][0] == m["duration"] == 1.0 and m["collision_time"] == 1.0


def test_path_length_is_the_distance_travelled():
    # The leader at a constant 0.5 m/s for a 1.0 s run (dt 0.25): it goes from x = 0 to x = 0.5,
    # 0.5 m = 4 steps * 0.5 * 0.25 (adding the final frame's command gave 0.625 m, before the fix).
    raw = {**REAL, "simulation": {"dt": 0.25, "duration": 1.0},
           "agents": {"positions": [[0.0, 0.0], [-1.0, 0.0]], "offsets": [[0.0, 0.0], [-1.0, 0.0]], "leader": 1},
           "formation": {"adjacency": [[0, 0], [1, 0]]},
           "leader": {"motion": "constant_velocity", "velocity": [0.5, 0.0]},
           "failures": [{"agent": 2, "time": 0.0, "mode": "stop_moving"}]}
    m, _, track = run_real(raw)
    assert [p[0, 0] for p in track.positions] == [0.0, 0.125, 0.25, 0.375, 0.5]
    assert m["path_length"][0] == 0.5
