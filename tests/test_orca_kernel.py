"""ORCA's compiled kernel (avoidance/_orca_kernel.py) against the NumPy reference (avoidance/orca.py)
and against RVO2 written out in double precision (a per-agent transcription of RVO2's
``Agent::computeNeighbors``, ``Agent::computeNewVelocity`` and ``linearProgram1/2/3``, below).

The kernel computes the reference's arithmetic in the reference's order, so the two agree to
rounding; on this machine they are equal to the bit, and the tests ask for 1e-12 m/s and the
same infeasible agents. Inputs: random crowds, packed discs (RVO2's crossing), walls (RVO2's
obstacle lines), non-reactive agents, batches, and the degenerate cases: coincident agents,
agents in collision, infeasible LPs (LP3), neighbours at exactly the distance, ties."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from reformation.avoidance import orca as O  # noqa: E402
from reformation.avoidance.orca import ORCALaw, neighbors, orca_step, orca_velocity  # noqa: E402
from reformation.core.sensing import Perception  # noqa: E402

TOL = 1e-12          # m/s, kernel against the NumPy reference


def both(pos, vel, pref, **params):
    a = orca_velocity(pos, vel, pref, engine="numpy", **params)
    b = orca_velocity(pos, vel, pref, engine="numba", **params)
    return a, b


def assert_same(a, b):
    (va, bad_a), (vb, bad_b) = a, b
    assert va.shape == vb.shape and bad_a.shape == bad_b.shape
    np.testing.assert_array_equal(bad_a, bad_b)
    assert np.abs(va - vb).max(initial=0.0) <= TOL


def kernel_neighbors(pos, nd, k):
    pos = np.asarray(pos, float)
    B, N, _ = pos.shape
    *_, idx, present = O._kernel_velocity(pos, np.zeros_like(pos), np.zeros_like(pos), np.zeros((B, N), bool), None,
                                          combined_radius=1.0, time_horizon=1.0, time_step=0.1, max_speed=1.0,
                                          neighbor_distance=nd, max_neighbors=k, want_neighbors=True)
    return idx, present


# --- against the NumPy reference -------------------------------------------------------------


@pytest.mark.parametrize(("seed", "B", "N", "spread"), [(0, 1, 300, 8.0), (1, 3, 120, 4.0), (2, 1, 2, 1.0),
                                                        (3, 2, 60, 2.0), (4, 1, 1, 1.0)])
def test_random_crowds(seed, B, N, spread):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, (B, N, 2))
    vel, pref = rng.uniform(-1.5, 1.5, (2, B, N, 2))
    params = dict(radius=0.4, max_speed=1.5, neighbor_distance=3.0, max_neighbors=10, time_horizon=5.0,
                  time_step=0.1)
    a, b = both(pos, vel, pref, **params)
    assert_same(a, b)
    if N > 50:
        assert a[1].any() and not a[1].all()                 # some agents through LP3, not all
        assert np.abs(a[0] - pref).max() > 0.1


def test_packed_disc_crossing_and_the_circle():
    """RVO2's crossing (benchmarks/bench_orca.py): a packed disc heading through its centre,
    stepped by the reference; every step's velocities from the kernel too."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_orca as bench

    for start, steps in ((bench.crowd, 12), (bench.circle, 3)):
        pos, goals = start(400)
        vel = np.zeros_like(pos)
        for _ in range(steps):
            pref = bench.preferred(pos, goals)
            a, b = both(pos, vel, pref, time_step=bench.TIME_STEP, **bench.PARAMS)
            assert_same(a, b)
            vel = a[0]
            pos = pos + vel * bench.TIME_STEP
        if start is bench.crowd:
            assert np.abs(vel - bench.preferred(pos, goals)).max() > 0.05      # the LPs bind


def test_non_reactive_agents():
    rng = np.random.default_rng(7)
    pos = rng.uniform(-4, 4, (2, 80, 2))
    vel, pref = rng.uniform(-1, 1, (2, 2, 80, 2))
    reactive = rng.random((2, 80)) < 0.7
    params = dict(radius=0.35, max_speed=1.2, neighbor_distance=2.5, max_neighbors=8, time_horizon=3.0,
                  time_step=0.1, reactive=reactive)
    a, b = both(pos, vel, pref, **params)
    assert_same(a, b)
    np.testing.assert_array_equal(b[0][~reactive], pref[~reactive])
    assert not b[1][~reactive].any()
    # responsibility 1 toward the non-reactive: not the all-reactive result
    c = orca_velocity(pos, vel, pref, engine="numba", **{**params, "reactive": None})
    assert np.abs(c[0] - b[0])[reactive].max() > 1e-3


def test_degenerate_coincident_colliding_infeasible():
    # coincident agents (equal velocities: no line; different: a line), overlapping discs, an
    # agent boxed in so that its LP is infeasible (LP3), a pair at exactly neighbor_distance
    pos = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.3, 0.0], [-0.3, 0.1], [0.0, 0.35], [0.1, -0.3],
                    [5.0, 5.0], [8.0, 5.0], [20.0, 20.0], [20.0, 20.0]])
    vel = np.array([[0.5, 0.0], [0.5, 0.0], [-0.5, 0.2], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0],
                    [1.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    pref = vel.copy()
    params = dict(radius=0.3, max_speed=1.0, neighbor_distance=3.0, max_neighbors=10, time_horizon=2.0,
                  time_step=0.1)
    a, b = both(pos, vel, pref, **params)
    assert_same(a, b)
    assert a[1][:7].any()                                         # the pile-up needs LP3
    # the pair 3 m apart is out of range (strictly within): both keep their preferred velocity
    np.testing.assert_array_equal(b[0][7:9], pref[7:9])
    # max_neighbors 0 (no lines at all), and 1
    for k in (0, 1):
        assert_same(*both(pos, vel, pref, **{**params, "max_neighbors": k}))


def test_walls_as_rvo2_obstacle_lines():
    """RVO2's Blocks example (four square blocks, 100 agents), 40 steps of the reference."""
    from test_walls_laws import BLOCKS, walls

    w = walls(*({"shape": "polygon", "points": b} for b in BLOCKS))
    pos, goals = [], []
    for i in range(5):
        for j in range(5):
            for sx, sy in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
                pos.append((sx * (55.0 + i * 10.0), sy * (55.0 + j * 10.0)))
                goals.append((-sx * 75.0, -sy * 75.0))
    pos, goals = np.array(pos), np.array(goals)
    vel = np.zeros_like(pos)
    params = dict(radius=2.0, max_speed=2.0, neighbor_distance=15.0, max_neighbors=10, time_horizon=5.0,
                  time_step=0.25, walls=w, obstacle_time_horizon=5.0)
    near = lp3 = 0
    for step in range(160):
        d = goals - pos
        ln = np.hypot(*d.T)
        pref = np.where((ln > 1)[:, None], d / np.maximum(ln, 1e-300)[:, None], d)
        if step % 4 == 0:
            a, b = both(pos, vel, pref, **params)
            assert_same(a, b)
            lp3 += a[1].sum()
            near += (O.wall_lines(pos, vel, w, radius=2.0, time_horizon=5.0, range_=12.0)[4].any(axis=0)).sum()
        else:
            a = orca_velocity(pos, vel, pref, engine="numpy", **params)
        vel = a[0]
        pos = pos + 0.25 * vel
    assert near > 400                                             # walls in range of many agents


def test_lp3_with_hard_wall_lines():
    # agents squeezed against a wall by others: LP3 with hard obstacle lines
    from test_walls_laws import walls

    w = walls({"shape": "polyline", "points": [[-5.0, 0.0], [5.0, 0.0]]})
    rng = np.random.default_rng(3)
    pos = np.stack([rng.uniform(-3, 3, 40), rng.uniform(0.25, 1.5, 40)], axis=1)
    vel = np.stack([rng.uniform(-0.3, 0.3, 40), rng.uniform(-1.0, -0.5, 40)], axis=1)
    params = dict(radius=0.2, max_speed=1.0, neighbor_distance=2.0, max_neighbors=10, time_horizon=2.0,
                  time_step=0.1, walls=w, obstacle_time_horizon=1.0)
    a, b = both(pos, vel, vel, **params)
    assert_same(a, b)
    assert a[1].sum() >= 3


def test_neighbors_match_the_dense_path():
    rng = np.random.default_rng(9)
    cases = [rng.uniform(-5, 5, (2, 200, 2)),
             np.stack(np.meshgrid(np.arange(12.0), np.arange(12.0)), -1).reshape(1, -1, 2),   # exact ties
             np.repeat(rng.uniform(-1, 1, (1, 30, 2)), 2, axis=1),                        # coincident pairs
             rng.uniform(-50, 50, (1, 300, 2)),                                            # sparse
             np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0]]])]                # at exactly 1
    for pos in cases:
        for nd, k in ((1.0, 4), (2.5, 10), (0.3, 3), (100.0, 5)):
            dense = neighbors(pos, neighbor_distance=nd, max_neighbors=k, method="dense")
            grid = kernel_neighbors(pos, nd, k)
            np.testing.assert_array_equal(dense[1], grid[1])
            np.testing.assert_array_equal(np.where(dense[1], dense[0], -1), np.where(grid[1], grid[0], -1))


@pytest.mark.parametrize(("x0", "y0", "di", "dj"), [(0.0, 0.0, 2e-10, 1e-10), (1e4, 0.0, 5e-9, 2e-9),
                                                    (0.0, 1e4, 5e-9, 2e-9)])
def test_a_neighbour_just_inside_the_range_across_a_cell_edge(x0, y0, di, dj):
    """The grid skips a cell only where even the cell widened by its rounding margin lies
    beyond the neighbour distance (1 here). Agent 2 is ``1 + dj - di`` (just under 1) from
    agent 1, so a neighbour (the dense path compares the squared distance with 1); its cell's
    near edge lies at exactly 1 from agent 0 (cells of side 1/4 from ``x0``), ``1 - di`` from
    agent 1. The margin is ``1e-9 h + 1e-12 (|x0| + |y0| + extent)``: about 2.5e-10 at the
    origin, 1e-8 at 10 km in x or in y, where the second term dominates. A cell narrowed by
    it instead of widened (either term's sign flipped, or ``|x0| - |y0|``) puts the edge beyond
    1 and loses the pair."""
    pos = np.array([[[x0, y0], [x0 + di, y0], [x0 + 1.0 + dj, y0]]])
    dense = neighbors(pos, neighbor_distance=1.0, max_neighbors=4, method="dense")
    grid = kernel_neighbors(pos, 1.0, 4)
    assert dense[1][0, 1].sum() == 2                # hand-checked: agent 1 sees agents 0 and 2
    np.testing.assert_array_equal(dense[1], grid[1])
    np.testing.assert_array_equal(np.where(dense[1], dense[0], -1), np.where(grid[1], grid[0], -1))


@pytest.mark.parametrize("activation", ["always", "obstacle"])
def test_the_law_through_both_engines(monkeypatch, activation):
    """ORCALaw.velocity: perceived obstacles (moving discs, soft), walls (hard), non-reacting
    agents and the double integrator's own velocities, through the kernel and the reference."""
    from reformation.avoidance.base import LawContext
    from test_walls_laws import walls

    rng = np.random.default_rng(21)
    B, N, M = 2, 90, 3
    pos = rng.uniform(-4, 4, (B, N, 2))
    nominal, current = rng.uniform(-1, 1, (2, B, N, 2))
    per = Perception(pos[:, :, None] + rng.uniform(-1.5, 1.5, (B, N, M, 2)), rng.uniform(-1, 1, (B, N, M, 2)),
                     rng.random((B, N, M)) < 0.4)
    w = walls({"shape": "polyline", "points": [[-4.0, 1.0], [4.0, 1.5]]})
    law = ORCALaw(activation=activation, radius=0.25, neighbor_distance=2.0, max_neighbors=6, max_speed=1.2,
                  time_step=0.1)
    contexts = [None, LawContext(dt=0.1, agent_radius=0.25, detection_radius=2.0, velocity=current,
                                 reactive=rng.random((B, N)) < 0.8),
                LawContext(dt=0.1, agent_radius=0.25, detection_radius=2.0, walls=w)]
    for ctx in contexts:
        got = []
        for engine in ("numpy", "numba"):
            monkeypatch.setattr(O, "LAW_ENGINE", engine)
            got.append(law.velocity(pos, nominal, per, ctx))
        assert_same(*got)
        assert np.abs(got[1][0] - nominal).max() > 0.1
    assert got[0][1].any()                                       # LP3 with the wall's hard lines


def test_engine_choice():
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    params = dict(radius=0.3, max_speed=1.0, neighbor_distance=2.0, max_neighbors=3, time_horizon=2.0, time_step=0.1)
    assert O.kernel_engine() is None
    assert O._use_kernel("auto", "auto") and not O._use_kernel("auto", "dense") and not O._use_kernel("numpy", "auto")
    with pytest.raises(ValueError, match="engine"):
        orca_velocity(pos, pos, pos, engine="fast", **params)
    p1, v1, _ = orca_step(pos, -pos, pos, engine="numba", **params)
    p2, v2, _ = orca_step(pos, -pos, pos, engine="numpy", **params)
    np.testing.assert_array_equal(p1, p2)


# --- against RVO2 in double precision ----------------------------------------------------------

RVO_EPSILON = 1e-5          # RVO2's (float32); kept in this transcription


def _det(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _lin1(lines, no, radius, opt, direction_opt, result):
    p, d = lines[no]
    dot = p[0] * d[0] + p[1] * d[1]
    disc = dot * dot + radius * radius - (p[0] * p[0] + p[1] * p[1])
    if disc < 0:
        return False
    root = math.sqrt(disc)
    t_left, t_right = -dot - root, -dot + root
    for i in range(no):
        pi, di = lines[i]
        den = _det(d, di)
        num = _det(di, (p[0] - pi[0], p[1] - pi[1]))
        if abs(den) <= RVO_EPSILON:
            if num < 0:
                return False
            continue
        t = num / den
        if den >= 0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False
    if direction_opt:
        t = t_right if opt[0] * d[0] + opt[1] * d[1] > 0 else t_left
    else:
        t = d[0] * (opt[0] - p[0]) + d[1] * (opt[1] - p[1])
        t = t_left if t < t_left else (t_right if t > t_right else t)
    result[:] = [p[0] + t * d[0], p[1] + t * d[1]]
    return True


def _lin2(lines, radius, opt, direction_opt, result):
    if direction_opt:
        result[:] = [opt[0] * radius, opt[1] * radius]
    elif opt[0] ** 2 + opt[1] ** 2 > radius * radius:
        n = math.sqrt(opt[0] ** 2 + opt[1] ** 2)
        result[:] = [opt[0] / n * radius, opt[1] / n * radius]
    else:
        result[:] = list(opt)
    for i, (p, d) in enumerate(lines):
        if _det(d, (p[0] - result[0], p[1] - result[1])) > 0:
            temp = list(result)
            if not _lin1(lines, i, radius, opt, direction_opt, result):
                result[:] = temp
                return i
    return len(lines)


def _lin3(lines, begin, radius, result):
    distance = 0.0
    for i in range(begin, len(lines)):
        pi, di = lines[i]
        if _det(di, (pi[0] - result[0], pi[1] - result[1])) > distance:
            proj = []
            for j in range(i):
                pj, dj = lines[j]
                determinant = _det(di, dj)
                if abs(determinant) <= RVO_EPSILON:
                    if di[0] * dj[0] + di[1] * dj[1] > 0:
                        continue
                    point = (0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]))
                else:
                    s = _det(dj, (pi[0] - pj[0], pi[1] - pj[1])) / determinant
                    point = (pi[0] + s * di[0], pi[1] + s * di[1])
                e = (dj[0] - di[0], dj[1] - di[1])
                n = math.sqrt(e[0] ** 2 + e[1] ** 2)
                proj.append((point, (e[0] / n, e[1] / n)))
            temp = list(result)
            if _lin2(proj, radius, (-di[1], di[0]), True, result) < len(proj):
                result[:] = temp
            distance = _det(di, (pi[0] - result[0], pi[1] - result[1]))


def rvo2_double(pos, vel, pref, *, radius, max_speed, neighbor_distance, max_neighbors, time_horizon, time_step):
    """RVO2's doStep velocities (agents only, every radius ``radius``), per agent, in float64."""
    N = len(pos)
    out = np.zeros((N, 2))
    bad = np.zeros(N, bool)
    inv_tau, R = 1.0 / time_horizon, 2.0 * radius
    for a in range(N):
        # computeNeighbors: insertAgentNeighbor over the agents in index order
        near, range_sq = [], neighbor_distance ** 2
        for b in range(N):
            if b == a:
                continue
            d2 = (pos[a, 0] - pos[b, 0]) ** 2 + (pos[a, 1] - pos[b, 1]) ** 2
            if d2 < range_sq:
                if len(near) < max_neighbors:
                    near.append((d2, b))
                i = len(near) - 1
                while i != 0 and d2 < near[i - 1][0]:
                    near[i] = near[i - 1]
                    i -= 1
                near[i] = (d2, b)
                if len(near) == max_neighbors:
                    range_sq = near[-1][0]
        lines = []
        for _, b in near:
            rp = (pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1])
            rv = (vel[a, 0] - vel[b, 0], vel[a, 1] - vel[b, 1])
            dist_sq = rp[0] ** 2 + rp[1] ** 2
            r_sq = R * R
            if dist_sq > r_sq:
                w = (rv[0] - inv_tau * rp[0], rv[1] - inv_tau * rp[1])
                w_sq = w[0] ** 2 + w[1] ** 2
                dot1 = w[0] * rp[0] + w[1] * rp[1]
                if dot1 < 0 and dot1 * dot1 > r_sq * w_sq:
                    wl = math.sqrt(w_sq)
                    unit = (w[0] / wl, w[1] / wl)
                    direction = (unit[1], -unit[0])
                    u = ((R * inv_tau - wl) * unit[0], (R * inv_tau - wl) * unit[1])
                else:
                    leg = math.sqrt(dist_sq - r_sq)
                    if _det(rp, w) > 0:
                        direction = ((rp[0] * leg - rp[1] * R) / dist_sq, (rp[0] * R + rp[1] * leg) / dist_sq)
                    else:
                        direction = (-(rp[0] * leg + rp[1] * R) / dist_sq, -(-rp[0] * R + rp[1] * leg) / dist_sq)
                    dot2 = rv[0] * direction[0] + rv[1] * direction[1]
                    u = (dot2 * direction[0] - rv[0], dot2 * direction[1] - rv[1])
            else:
                inv_dt = 1.0 / time_step
                w = (rv[0] - inv_dt * rp[0], rv[1] - inv_dt * rp[1])
                wl = math.sqrt(w[0] ** 2 + w[1] ** 2)
                unit = (w[0] / wl, w[1] / wl)
                direction = (unit[1], -unit[0])
                u = ((R * inv_dt - wl) * unit[0], (R * inv_dt - wl) * unit[1])
            lines.append(((vel[a, 0] + 0.5 * u[0], vel[a, 1] + 0.5 * u[1]), direction))
        result = [0.0, 0.0]
        fail = _lin2(lines, max_speed, (pref[a, 0], pref[a, 1]), False, result)
        if fail < len(lines):
            _lin3(lines, fail, max_speed, result)
        out[a], bad[a] = result, fail < len(lines)
    return out, bad


def test_one_step_agrees_with_rvo2_in_double_precision():
    """One step from the same states: the packed disc of RVO2's crossing (every LP binds), a
    random crowd with overlapping discs and infeasible LPs: within 1e-9 m/s of RVO2 itself
    (transcribed above, in float64), the same agents through LP3."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_orca as bench

    pos, goals = bench.crowd(150)
    vel = np.zeros_like(pos)
    states = []
    for step in range(8):
        pref = bench.preferred(pos, goals)
        if step in (0, 3, 7):
            states.append((pos, vel, pref, dict(time_step=bench.TIME_STEP, **bench.PARAMS)))
        vel = orca_velocity(pos, vel, pref, time_step=bench.TIME_STEP, **bench.PARAMS)[0]
        pos = pos + vel * bench.TIME_STEP
    rng = np.random.default_rng(12)
    states.append((rng.uniform(-3, 3, (120, 2)), rng.uniform(-1, 1, (120, 2)), rng.uniform(-1.5, 1.5, (120, 2)),
                   dict(radius=0.3, max_speed=1.2, neighbor_distance=2.0, max_neighbors=8, time_horizon=2.0,
                        time_step=0.1)))
    lp3 = 0
    for pos, vel, pref, params in states:
        ours, bad = orca_velocity(pos, vel, pref, engine="numba", **params)
        theirs, their_bad = rvo2_double(pos, vel, pref, **params)
        np.testing.assert_array_equal(bad, their_bad)
        assert np.abs(ours - theirs).max() <= 1e-9
        lp3 += bad.sum()
    assert lp3 > 5


def test_a_forked_child_takes_the_numpy_path():
    import multiprocessing
    import os

    pos = np.random.default_rng(1).uniform(-2, 2, (30, 2))
    params = dict(radius=0.2, max_speed=1.0, neighbor_distance=1.5, max_neighbors=5, time_horizon=2.0, time_step=0.1)
    want = orca_velocity(pos, -pos, pos, engine="numba", **params)[0]          # the kernel ran in this process
    assert O._KERNEL_PID == os.getpid() and not O._forked_after_kernel()
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork here")
    with multiprocessing.get_context("fork").Pool(1) as pool:     # numba would stop the child on its kernel
        got = pool.apply_async(_in_child, (pos, params)).get(timeout=120)
    assert np.abs(got - want).max() <= TOL


def _in_child(pos, params):
    return orca_velocity(pos, -pos, pos, **params)[0]


@pytest.mark.parametrize("hard_lines", [0, 2])
def test_the_lps_on_degenerate_line_sets(hard_lines):
    """The kernel's LPs alone (lines given as pre-lines, no neighbours) against the reference's
    ``_solve`` on random line sets with duplicated, opposite and nearly parallel lines (within
    the 1e-12 parallel tolerance), most of them infeasible; the first ``hard_lines`` hard."""
    rng = np.random.default_rng(30 + hard_lines)
    A, K = 3000, 7
    ang = rng.uniform(0, 2 * np.pi, (K, A))
    pick = rng.integers(0, 5, (K, A))
    for k in range(1, K):
        src = rng.integers(0, k, A)
        prev = ang[src, np.arange(A)]
        ang[k] = np.select([pick[k] == 1, pick[k] == 2, pick[k] == 3, pick[k] == 4],
                           [prev, prev + np.pi, prev + rng.choice([-1, 1], A) * 3e-13, prev + np.pi + 4e-13], ang[k])
    dx, dy = np.cos(ang), np.sin(ang)
    off = rng.uniform(-0.5, 1.5, (K, A))                        # distance of the line from the origin
    px, py = dy * off, -dx * off                                # the origin on the permitted side where off > 0
    px = np.where(pick == 1, px + 0.3 * dx, px)
    valid = rng.random((K, A)) < 0.9
    hard = np.zeros((K, A), bool)
    hard[:hard_lines] = valid[:hard_lines]
    opt = rng.uniform(-1.5, 1.5, (2, A))
    x, y, bad = O._solve(px, py, dx, dy, valid, 1.0, opt[0].copy(), opt[1].copy(),
                         hard=hard if hard_lines else None)
    pos = np.zeros((A, 1, 2))
    pref = opt.T[:, None, :].copy()
    v, bad_k = O._kernel_velocity(pos, pos, pref, np.ones((A, 1), bool), (px, py, dx, dy, valid, hard),
                                  combined_radius=1.0, time_horizon=1.0, time_step=0.1, max_speed=1.0,
                                  neighbor_distance=1.0, max_neighbors=10)
    np.testing.assert_array_equal(bad_k[:, 0], bad)
    assert np.abs(v[:, 0, 0] - x).max() <= TOL and np.abs(v[:, 0, 1] - y).max() <= TOL
    assert 0.3 * A < bad.sum() < A                              # LP3 for many, not all
