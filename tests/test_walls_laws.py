"""The laws against walls (docs/walls.md): ORCA with RVO2's obstacle lines, against pyrvo
(RVO2's C++) on RVO2's Blocks example; APF and CBF against each wall segment's nearest point;
the sign laws as the paper's law treats a static obstacle. Hand-computed cases for each."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reformation as rf
from reformation.avoidance.apf import PotentialFieldLaw
from reformation.avoidance.base import LawContext
from reformation.avoidance.cbf import BarrierLaw
from reformation.avoidance.orca import ORCALaw, orca_step, orca_velocity, wall_lines
from reformation.avoidance.sign_laws import CorrectedLaw, PaperLaw
from reformation.core.walls import make_walls, segment_perception, wall_perception
from reformation.core.sensing import Perception, with_walls

BLOCKS = [[(-10, 40), (-40, 40), (-40, 10), (-10, 10)], [(10, 40), (10, 10), (40, 10), (40, 40)],
          [(10, -40), (40, -40), (40, -10), (10, -10)], [(-10, -40), (-10, -10), (-40, -10), (-40, -40)]]


def walls(*specs):
    return make_walls([dict(s) for s in specs])


def perceive(agent_pos, w, R=1.0, obstacles=0):
    """What the simulator gives a law: no obstacle, the walls' nearest points (as sensing_stage)."""
    B, N, _ = agent_pos.shape
    empty = Perception(np.zeros((B, N, obstacles, 2)), np.zeros((B, N, obstacles, 2)),
                       np.zeros((B, N, obstacles), bool))
    return with_walls(empty, *wall_perception(agent_pos, w, R))


def context(w, R=1.0, **more):
    return LawContext(dt=0.05, agent_radius=0.2, detection_radius=R, walls=w, **more)


# --- ORCA: RVO2's obstacle lines -------------------------------------------------------------


def test_an_orca_line_in_front_of_a_wall_by_hand():
    # agent at the origin, radius 1, tau_obst = 2 s, a wall along y = 5 from x = -10 to 10.
    # The velocity obstacle's cut-off line is (wall - p) / tau less r / tau: y = 5/2 - 1/2 = 2;
    # RVO2's point is leftCutoff + (r / tau) (0, -1) = (-5, 2.5) - (0, 0.5), direction -unitDir.
    w = walls({"points": [[-10.0, 5.0], [10.0, 5.0]]})
    px, py, dx, dy, valid = wall_lines(np.zeros((1, 2)), np.array([[0.0, 3.0]]), w, radius=1.0, time_horizon=2.0,
                                       range_=2.0 * 10.0 + 1.0)
    assert valid[:, 0].sum() == 1                          # one edge seen from its right side (the other faces away)
    k = int(np.flatnonzero(valid[:, 0])[0])
    assert (px[k, 0], py[k, 0], dx[k, 0], dy[k, 0]) == (-5.0, 2.0, -1.0, -0.0)
    # the new velocity toward (0, 3) stops on that line: (0, 2)
    v, bad = orca_velocity(np.zeros((1, 2)), np.array([[0.0, 3.0]]), np.array([[0.0, 3.0]]), radius=1.0,
                           max_speed=10.0, neighbor_distance=5.0, max_neighbors=5, time_horizon=2.0, time_step=0.1,
                           walls=w, obstacle_time_horizon=2.0)
    np.testing.assert_allclose(v, [[0.0, 2.0]], atol=1e-15)
    assert not bad.any()
    # a wall 0.4 m thick is the disc of radius 1.2 against its centreline: y = (5 - 1.2) / 2 = 1.9
    thick = walls({"points": [[-10.0, 5.0], [10.0, 5.0]], "thickness": 0.4})
    v, _ = orca_velocity(np.zeros((1, 2)), np.array([[0.0, 3.0]]), np.array([[0.0, 3.0]]), radius=1.0,
                         max_speed=10.0, neighbor_distance=5.0, max_neighbors=5, time_horizon=2.0, time_step=0.1,
                         walls=thick, obstacle_time_horizon=2.0)
    np.testing.assert_allclose(v, [[0.0, 1.9]], atol=1e-15)


def test_the_walls_as_rvo2_obstacles():
    # a polygon given clockwise is stored counter-clockwise; a polyline is one two-vertex obstacle
    # per segment; a closed ring both ways
    w = walls({"shape": "polygon", "points": [[0, 0], [0, 1], [1, 1], [1, 0]]},
              {"points": [[5, 0], [6, 0], [6, 1]]},
              {"points": [[10, 0], [12, 0], [12, 2], [10, 0]]})
    rvo = w.rvo
    np.testing.assert_array_equal(rvo.point[:4], [[1, 0], [1, 1], [0, 1], [0, 0]])
    np.testing.assert_array_equal(rvo.point[4:8], [[5, 0], [6, 0], [6, 0], [6, 1]])
    assert rvo.convex[:8].tolist() == [True] * 8
    np.testing.assert_array_equal(rvo.point[8:11], [[10, 0], [12, 0], [12, 2]])
    np.testing.assert_array_equal(rvo.point[11:14], [[12, 2], [12, 0], [10, 0]])
    assert rvo.next[:8].tolist() == [1, 2, 3, 0, 5, 4, 7, 6] and rvo.prev[4:8].tolist() == [5, 4, 7, 6]


def blocks_sim(pyrvo):
    """RVO2's Blocks example (examples/Blocks.cpp): 100 agents in four groups, four square blocks,
    time step 0.25 s, neighborDist 15, maxNeighbors 10, timeHorizon 5, timeHorizonObst 5,
    radius 2, maxSpeed 2; goals across (without the example's 1e-4 random perturbation)."""
    sim = pyrvo.RVOSimulator(0.25, 15.0, 10, 5.0, 5.0, 2.0, 2.0)
    goals = []
    for i in range(5):
        for j in range(5):
            for sx, sy in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
                sim.add_agent((sx * (55.0 + i * 10.0), sy * (55.0 + j * 10.0)))
                goals.append((-sx * 75.0, -sy * 75.0))
    for b in BLOCKS:
        sim.add_obstacle([tuple(map(float, v)) for v in b])
    sim.process_obstacles()
    return sim, np.array(goals)


def test_orca_agrees_with_rvo2_on_its_blocks_example():
    """One step from each of pyrvo's states over 700 steps of Blocks, all 100 agents.

    RVO2 computes in float32. Our obstacle lines equal pyrvo's (``get_agent_orca_line``: 52,646
    agent-steps with walls in range, their lines within 6e-5) to float32 rounding; our LP on pyrvo's own lines gives pyrvo's velocity to float32 rounding;
    so the new velocities agree to float32 rounding except where the LP is ill-conditioned
    (two nearly opposite lines: a rounding of the lines moves the optimum; between agents alone
    too). Observed: 33 agent-steps of 70,000 above 1e-4 (at most 0.04 m/s), each explained that
    way."""
    pyrvo = pytest.importorskip("pyrvo")
    from reformation.avoidance import orca as O

    sim, goals = blocks_sim(pyrvo)
    assert sim.get_num_obstacle_vertices() == 16          # RVO2's obstacle tree split no edge here
    w = walls(*({"shape": "polygon", "points": b} for b in BLOCKS))
    N = sim.get_num_agents()
    params = dict(radius=2.0, max_speed=2.0, neighbor_distance=15.0, max_neighbors=10, time_horizon=5.0,
                  time_step=0.25, walls=w, obstacle_time_horizon=5.0)
    off, near, compared_lines = [], 0, 0
    for step in range(700):
        pos = np.array([sim.get_agent_position(i).to_tuple() for i in range(N)])
        vel = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(N)])
        d = goals - pos
        ln = np.hypot(*d.T)
        for i, v in enumerate(np.where((ln > 1)[:, None], d / np.maximum(ln, 1e-300)[:, None], d).tolist()):
            sim.set_agent_pref_velocity(i, tuple(v))
        pref = np.array([sim.get_agent_pref_velocity(i).to_tuple() for i in range(N)])
        sim.do_step()
        theirs = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(N)])
        ours, _ = orca_velocity(pos, vel, pref, **params)
        err = np.abs(ours - theirs).max(axis=1)
        lines = wall_lines(pos, vel, w, radius=2.0, time_horizon=5.0, range_=5.0 * 2.0 + 2.0)
        for a in range(N):
            mine = [(lines[2][j, a], lines[3][j, a], lines[0][j, a], lines[1][j, a]) for j in range(lines[0].shape[0])
                    if lines[4][j, a]]
            if mine:
                near += 1
                got = [sim.get_agent_orca_line(a, k) for k in range(len(mine))]
                # float32: the median difference 7e-8, the largest 6e-5 (a leg near tangency, where
                # sqrt(|p|^2 - r^2) amplifies the rounding)
                np.testing.assert_allclose(np.array([(*g[0], *g[1]) for g in got]), np.array(mine), atol=1e-4, rtol=0)
                compared_lines += len(mine)
            if err[a] > 1e-4:
                # the LP on pyrvo's own lines (the first len(mine) hard, as RVO2's obstacle lines)
                n = sim.get_agent_num_orca_lines(a)
                L = [sim.get_agent_orca_line(a, k) for k in range(n)]
                px, py, dx, dy, vv = O._line_major(np.array([[l[1] for l in L]]), np.array([[l[0] for l in L]]),
                                                    np.ones((1, n), bool))
                hard = np.zeros((n, 1), bool)
                hard[:len(mine)] = True
                x, y, _ = O._solve(px, py, dx, dy, vv, 2.0, pref[a:a + 1, 0].copy(), pref[a:a + 1, 1].copy(), hard=hard)
                np.testing.assert_allclose([x[0], y[0]], theirs[a], atol=1e-5)
                off.append(float(err[a]))
    assert near > 30_000 and compared_lines > near                  # most agent-steps had walls in range
    assert len(off) <= 50 and max(off, default=0.0) < 0.1, off


def test_orca_keeps_off_a_wall_across_the_way():
    from tests.test_deadlock import blocked

    m = rf.simulate(blocked("orca"), record=False).metrics
    # the wall is hard: every agent stops at its radius (agents.collision_radius 0.2 m) from it
    assert m["min_wall_clearance"] == pytest.approx(0.2, abs=1e-6) and m["wall_collisions"] == 0
    assert m["deadlocked_agents"] == 5


# --- APF and CBF: each wall segment's nearest point ------------------------------------------


def test_the_segments_an_agent_sees_by_hand():
    # an L-shaped notch: the agent at (1.5, 1.5) is 0.5 m from both inner sides, (1.5, 1) on
    # y = 1 and (1, 1.5) on x = 1; the sides x = 2 (y 0..1) and y = 2 (x 0..1) are 0.707 m away,
    # at their ends (2, 1) and (1, 2)
    ell = walls({"shape": "polygon", "points": [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]})
    pos, known = segment_perception(np.array([[[1.5, 1.5]]]), ell, 0.6)
    assert sorted(map(tuple, pos[0, 0][known[0, 0]].tolist())) == [(1.0, 1.5), (1.5, 1.0)]
    pos, known = segment_perception(np.array([[[1.5, 1.5]]]), ell, 0.75)
    assert sorted(map(tuple, pos[0, 0][known[0, 0]].tolist())) == [(1.0, 1.5), (1.0, 2.0), (1.5, 1.0), (2.0, 1.0)]
    # past a convex corner, the two sides meeting there share their nearest point: one point
    pos, known = segment_perception(np.array([[[3.0, 2.0]]]), ell, 2.0)
    got = sorted(map(tuple, pos[0, 0][known[0, 0]].tolist()))
    assert got.count((2.0, 1.0)) == 1 and (2.0, 1.0) in got
    # the wall's single nearest point (what the sign laws see) is one of the two sides only
    one, k1 = wall_perception(np.array([[[1.5, 1.5]]]), ell, 0.75)
    assert k1.sum() == 1 and tuple(one[0, 0, 0]) == (1.5, 1.0)


def test_apf_in_a_concave_corner_feels_both_sides():
    ell = walls({"shape": "polygon", "points": [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]})
    p = np.array([[[1.5, 1.5]]])
    law = PotentialFieldLaw(gain=1.0, influence_distance=0.6)
    u, _ = law.push(p, np.zeros((1, 1, 2)), perceive(p, ell, R=1.0), context(ell, R=1.0))
    # two sides at 0.5 m (within rho0 = 0.6; the third point at 0.707 m is not): each
    # k (1/0.5 - 1/0.6) / 0.5^2 = (2 - 5/3) * 4 = 4/3, along +x and +y
    np.testing.assert_allclose(u[0, 0], [4 / 3, 4 / 3], rtol=1e-12)
    # the wall's nearest point alone (no walls in the context: a law that knows nothing of walls)
    u1, _ = law.push(p, np.zeros((1, 1, 2)), perceive(p, ell, R=1.0), None)
    np.testing.assert_allclose(u1[0, 0], [0.0, 4 / 3], rtol=1e-12)


def test_cbf_against_a_wall_by_hand():
    # the agent at the origin heading at 1 m/s for a wall x = 1 (the doctest of cbf_filter with the
    # obstacle at (1, 0)): -2 v_x >= -0.75 caps the approach at 0.375 m/s
    w = walls({"points": [[1.0, -5.0], [1.0, 5.0]]})
    p = np.zeros((1, 1, 2))
    law = BarrierLaw(safety_distance=0.5, gamma=1.0)
    u, bad = law.push(p, np.array([[[1.0, 0.0]]]), perceive(p, w, R=2.0), context(w, R=2.0))
    np.testing.assert_allclose(u, [[[-0.625, 0.0]]], atol=1e-15)
    assert not bad.any()
    # in a corner of two walls, both barriers: heading into (1, 1) at (1, 1) m/s is capped on both axes
    corner = walls({"points": [[1.0, -5.0], [1.0, 1.0], [-5.0, 1.0]]})
    u, _ = law.push(p, np.array([[[1.0, 1.0]]]), perceive(p, corner, R=2.0), context(corner, R=2.0))
    np.testing.assert_allclose(u, [[[-0.625, -0.625]]], atol=1e-12)


def test_cbf_keeps_its_safety_distance_off_every_wall_in_a_run():
    from tests.test_deadlock import blocked

    m = rf.simulate(blocked("cbf"), record=False).metrics
    assert m["min_wall_clearance"] == pytest.approx(0.5, abs=1e-9) and m["wall_collisions"] == 0


# --- the sign laws: a wall as a static obstacle ----------------------------------------------


@pytest.mark.parametrize("law", [PaperLaw(), CorrectedLaw()])
def test_the_sign_laws_against_a_wall_head_on(law):
    # heading straight at a wall 0.5 m ahead: P = (0, 0.5), V = (0, 1): d_m = 0, P . V > 0.
    # cross = V_x P_y - V_y P_x = 0 -> s = +1; paper: H = sgn(P_x V_x V_y) = +1, J = sgn(P_y V_y V_x)
    # = +1 (sgn(0) = +1); corrected: H = sgn(V_y) = +1, J = sgn(V_x) = +1: L = (1, -1) for both, and
    # u = eta L / max(|P_l|, q) = 0.5 (1, -1) / (0.5, 0.5) = (1, -1): sideways and back
    w = walls({"points": [[-5.0, 0.5], [5.0, 0.5]]})
    p = np.zeros((1, 1, 2))
    u, _ = law.push(p, np.array([[[0.0, 1.0]]]), perceive(p, w), context(w))
    np.testing.assert_allclose(u, [[[1.0, -1.0]]], atol=1e-15)


@pytest.mark.parametrize("law", [PaperLaw(), CorrectedLaw()])
def test_the_sign_laws_do_not_see_a_wall_they_move_along(law):
    # moving parallel to a wall 0.05 m away: P . V = 0, not approaching: no push at all (the
    # approach gate); without it, d_m = |P x V| / |V| = 0.05 <= r acts
    w = walls({"points": [[-5.0, 0.05], [5.0, 0.05]]})
    p = np.zeros((1, 1, 2))
    u, _ = law.push(p, np.array([[[1.0, 0.0]]]), perceive(p, w), context(w))
    assert not u.any()
    ungated = type(law)(approach_gate=False)
    u, _ = ungated.push(p, np.array([[[1.0, 0.0]]]), perceive(p, w), context(w))
    assert u.any()


def test_the_sign_laws_go_through_a_wall_across_their_way():
    # the law turns the relative velocity; it never cancels the nominal approach: a formation
    # driven at a wall is pushed along it and through it (recorded, docs/walls.md)
    from tests.test_deadlock import blocked

    for law in ("paper", "corrected"):
        m = rf.simulate(blocked(law), record=False).metrics
        assert m["wall_collisions"] == 5 and m["min_wall_clearance"] < -0.19, law


def test_orca_non_reacting_agents_and_walls_together():
    # orca_step with walls and a scripted agent: the scripted one keeps its velocity, even into the wall
    w = walls({"points": [[3.0, -5.0], [3.0, 5.0]]})
    p = np.array([[0.0, 0.0], [0.0, 2.0]])
    v = np.array([[1.0, 0.0], [1.0, 0.0]])
    pos, vel = p, v
    for _ in range(80):
        pos, vel, _ = orca_step(pos, vel, v, time_step=0.05, radius=0.3, max_speed=2.0, neighbor_distance=5.0,
                                max_neighbors=5, time_horizon=2.0, walls=w, obstacle_time_horizon=2.0,
                                reactive=np.array([True, False]))
    assert pos[1, 0] == pytest.approx(4.0)                       # through the wall: it does not react
    assert pos[0, 0] <= 3.0 - 0.3 + 1e-9                          # the reacting one stops at its radius
