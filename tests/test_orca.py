"""ORCA (avoidance/orca.py): hand-computed geometry, and the vectorised LP kernels against a
slow reference that enumerates every candidate optimum of the small 2-D problems."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from reformation.avoidance import make_law
from reformation.avoidance.checker import check_law
from reformation.avoidance.orca import ORCALaw, linear_program2, neighbors, orca_lines, solve_orca_lp
from reformation.core.sensing import Perception

S3 = math.sqrt(3.0)


def nothing(B, N):
    return Perception(np.zeros((B, N, 0, 2)), np.zeros((B, N, 0, 2)), np.zeros((B, N, 0), bool))


def one_obstacle(pos, vel, B=1, N=1, known=True):
    shape = (B, N, 1, 2)
    return Perception(np.broadcast_to(np.asarray(pos, float), shape).copy(),
                      np.broadcast_to(np.asarray(vel, float), shape).copy(), np.full((B, N, 1), known))


# --- hand-computed cases ---------------------------------------------------------------------


def test_head_on_two_agents_reciprocal():
    # Agents at (0,0), (2,0) at +-1 m/s, radius 0.5 each (R = 1), tau = 2 s. Agent 0:
    # w = v - p / tau = (2,0) - (1,0) = (1,0); w . p > 0, so the leg case; det(p, w) = 0 picks
    # the right leg d = -(2 sqrt3, -2) / 4 = (-sqrt3/2, 1/2); u = (v.d) d - v = (-1/2, -sqrt3/2),
    # |u| = 1; the line passes through v_0 + u/2 = (3/4, -sqrt3/4), where the projection of
    # v_pref = (1, 0) lands (d . (v_pref - point) = 0). Agent 1 is the mirror image.
    law = ORCALaw(activation="always", time_horizon=2.0, radius=0.5)
    u = law(np.array([[[0.0, 0.0], [2.0, 0.0]]]), np.array([[[1.0, 0.0], [-1.0, 0.0]]]), nothing(1, 2))
    np.testing.assert_allclose(u[0, 0], [-0.25, -S3 / 4], atol=1e-15)
    np.testing.assert_allclose(u[0, 1], [0.25, S3 / 4], atol=1e-15)
    assert np.hypot(*u[0, 0]) == pytest.approx(0.5, abs=1e-15)        # half of |u| = 1 each


def test_head_on_full_responsibility_toward_an_agent_that_does_not_react():
    # activation "obstacle": only agent 0 perceives an obstacle (far behind it, irrelevant), so
    # only it is active and takes all of u: v_0 + u = (1/2, -sqrt3/2); agent 1 keeps its
    # nominal velocity.
    far = Perception(np.array([[[[-50.0, 0.0]], [[-50.0, 0.0]]]]), np.zeros((1, 2, 1, 2)),
                     np.array([[[True], [False]]]))
    law = ORCALaw(time_horizon=2.0, radius=0.5, obstacle_radius=0.1, activation="obstacle")
    u = law(np.array([[[0.0, 0.0], [2.0, 0.0]]]), np.array([[[1.0, 0.0], [-1.0, 0.0]]]), far)
    np.testing.assert_allclose(u[0, 0], [-0.5, -S3 / 2], atol=1e-15)
    np.testing.assert_array_equal(u[0, 1], [0.0, 0.0])


def test_static_obstacle_new_velocity_on_the_orca_line_and_tangent():
    # Full responsibility against a static disc: the new velocity lies on the ORCA line, and
    # (leg case) it is the tangent from the agent to the enlarged disc: the distance from the
    # obstacle centre to the ray {t v_new} equals the combined radius.
    law = ORCALaw(radius=0.2, obstacle_radius=0.3, obstacle_time_horizon=2.0, max_speed=5.0)
    pos, vel, obs = np.zeros((1, 1, 2)), np.array([[[1.0, 0.0]]]), one_obstacle((2.0, 0.3), (0.0, 0.0))
    point, direction, valid, active = law.lines(pos, vel, obs)
    v_new = vel[0, 0] + law(pos, vel, obs)[0, 0]
    p, d = point[0, 0, 0], direction[0, 0, 0]
    assert valid[0, 0, 0] and active[0, 0]
    assert (d[0] * (p - v_new)[1] - d[1] * (p - v_new)[0]) == pytest.approx(0.0, abs=1e-15)
    rel = np.array([2.0, 0.3])
    assert abs(rel[0] * v_new[1] - rel[1] * v_new[0]) / np.hypot(*v_new) == pytest.approx(0.5, abs=1e-12)
    assert v_new[1] < 0                                                 # passes below the obstacle


@pytest.mark.parametrize(("max_speed", "expected"), [(10.0, (-4.0, 0.0)), (2.0, (-2.0, 0.0))])
def test_overlapping_uses_the_time_step(max_speed, expected):
    # Agent at rest at 0.2 m from a static obstacle, R = 0.4: w = -p / dt = (-4, 0), |w| = 4,
    # u = (R / dt - |w|) w/|w| = (-4, 0): the half-plane x <= -4 separates the discs in one step.
    # With max_speed 2 the LP is infeasible; the 3-D LP gives the least penetration, (-2, 0).
    law = ORCALaw(radius=0.2, obstacle_radius=0.2, time_step=0.05, max_speed=max_speed)
    u = law(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), one_obstacle((0.2, 0.0), (0.0, 0.0)))
    np.testing.assert_allclose(u[0, 0], expected, atol=1e-12)


def test_line_dropped_when_no_direction_is_defined():
    # Coincident discs with zero relative velocity: w = 0, no direction; the line is dropped.
    _, _, valid = orca_lines(np.zeros(2), np.zeros(2), np.zeros(2), 0.4, 2.0, 0.05, 1.0)
    assert not valid


def test_max_speed_respected(rng):
    law = ORCALaw(activation="always", max_speed=0.7, radius=0.3)
    pos = rng.uniform(-2, 2, (4, 8, 2))
    vel = rng.uniform(-1.5, 1.5, (4, 8, 2))
    obs = Perception(pos[:, :, None] + rng.uniform(-1, 1, (4, 8, 3, 2)), rng.uniform(-1, 1, (4, 8, 3, 2)),
                     rng.random((4, 8, 3)) < 0.7)
    v = vel + law(pos, vel, obs)
    assert np.all(np.hypot(v[..., 0], v[..., 1]) <= 0.7 + 1e-9)


def test_feasible_law_output_satisfies_every_half_plane(rng):
    law = ORCALaw(activation="always")
    pos = rng.uniform(-4, 4, (6, 8, 2))
    vel = rng.uniform(-1, 1, (6, 8, 2))
    obs = Perception(pos[:, :, None] + rng.uniform(-1, 1, (6, 8, 2, 2)), rng.uniform(-1, 1, (6, 8, 2, 2)),
                     rng.random((6, 8, 2)) < 0.8)
    v, infeasible = law.velocity(pos, vel, obs)
    point, direction, valid, _ = law.lines(pos, vel, obs)
    pen = direction[..., 0] * (point - v[:, :, None])[..., 1] - direction[..., 1] * (point - v[:, :, None])[..., 0]
    feasible = ~infeasible
    assert feasible.sum() > 20
    assert np.all(np.where(valid & feasible[..., None], pen, -np.inf) <= 1e-9)


# --- LP kernels against a slow reference -----------------------------------------------------


def penetration(lines, v):
    """max_k det(d_k, p_k - v) (<= 0: v satisfies every half-plane)."""
    return max((d[0] * (p - v)[1] - d[1] * (p - v)[0] for p, d in lines), default=-np.inf)


def reference_lp(lines, radius, opt):
    """Slow, obviously correct: enumerate every candidate optimum.

    Returns ``(t_star, v_closest)``: the least achievable largest penetration over the disc
    (min-max candidates: triples with equal penetration, pairs with equal penetration on the
    circle, the circle point best for one line), and, if ``t_star <= 0``, the feasible point
    closest to ``opt`` (candidates: opt, its projections on the circle and on each line, the
    line-line and line-circle intersections)."""
    def in_disc(v):
        return v @ v <= radius**2 * (1 + 1e-12)

    def circle_meets(a, c):        # points v on the circle with a . v = c
        na = np.hypot(*a)
        if na == 0 or abs(c) > radius * na:
            return []
        foot = c * a / na**2
        h = math.sqrt(max(radius**2 - foot @ foot, 0.0))
        t = np.array([-a[1], a[0]]) / na
        return [foot + h * t, foot - h * t]

    # penetration_k(v) = det(d, p) - det(d, v) = c_k - g_k . v with g_k = (-d_y, d_x)
    g = [np.array([-d[1], d[0]]) for _, d in lines]
    c = [d[0] * p[1] - d[1] * p[0] for p, d in lines]
    cands = [radius * gk for gk in g]
    for i, j in itertools.combinations(range(len(lines)), 2):
        cands += circle_meets(g[i] - g[j], c[i] - c[j])
    for i, j, k in itertools.combinations(range(len(lines)), 3):
        A = np.array([[*g[i], 1.0], [*g[j], 1.0], [*g[k], 1.0]])
        if abs(np.linalg.det(A)) > 1e-12:
            cands.append(np.linalg.solve(A, [c[i], c[j], c[k]])[:2])
    t_star = min(penetration(lines, v) for v in cands if in_disc(v))
    if t_star > 0:
        return t_star, None
    cands = [opt, radius * opt / max(np.hypot(*opt), 1e-300)]
    for p, d in lines:
        cands.append(p + d * (d @ (opt - p)))
        cands += circle_meets(np.array([-d[1], d[0]]), d[0] * p[1] - d[1] * p[0])
    for (p1, d1), (p2, d2) in itertools.combinations(lines, 2):
        den = d1[0] * d2[1] - d1[1] * d2[0]
        if abs(den) > 1e-12:
            cands.append(p1 + d1 * ((d2[0] * (p1 - p2)[1] - d2[1] * (p1 - p2)[0]) / den))
    ok = [v for v in cands if in_disc(v) and penetration(lines, v) <= 1e-10]
    return t_star, min(ok, key=lambda v: (v - opt) @ (v - opt))


def random_instances(seed, count, K):
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, (count, K))
    direction = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    point = rng.uniform(-1.5, 1.5, (count, K, 2))
    valid = rng.random((count, K)) < 0.85
    opt = rng.uniform(-2.0, 2.0, (count, 2))
    return point, direction, valid, opt


@pytest.mark.parametrize("K", [1, 2, 3, 5])
def test_lp_matches_slow_reference(K):
    radius = 1.2
    point, direction, valid, opt = random_instances(100 + K, 300, K)
    v, infeasible = solve_orca_lp(point, direction, valid, radius, opt)
    n_infeasible = 0
    for a in range(len(opt)):
        lines = [(point[a, k], direction[a, k]) for k in range(K) if valid[a, k]]
        t_star, closest = reference_lp(lines, radius, opt[a]) if lines else (-np.inf, None)
        assert np.hypot(*v[a]) <= radius + 1e-9          # rounding only (LP3's far projected lines)
        if not lines:
            np.testing.assert_allclose(v[a], opt[a] if opt[a] @ opt[a] <= radius**2 else radius * opt[a] / np.hypot(*opt[a]))
            continue
        if abs(t_star) < 1e-7:
            continue                                   # borderline: feasibility decided by rounding
        assert infeasible[a] == (t_star > 0), a
        if t_star > 0:                                 # 3-D LP: least largest penetration
            n_infeasible += 1
            assert penetration(lines, v[a]) == pytest.approx(t_star, abs=1e-9), a
        else:                                          # 2-D LP: the closest feasible velocity
            assert penetration(lines, v[a]) <= 1e-9
            np.testing.assert_allclose(v[a], closest, atol=1e-8, err_msg=str(a))
    if K >= 3:
        assert n_infeasible > 10                       # the 3-D fallback is exercised


def test_lp_rows_are_independent():
    point, direction, valid, opt = random_instances(7, 40, 4)
    whole, _ = linear_program2(point, direction, valid, 1.0, opt)
    for a in (0, 13, 39):
        alone, _ = linear_program2(point[a : a + 1], direction[a : a + 1], valid[a : a + 1], 1.0, opt[a : a + 1])
        np.testing.assert_array_equal(alone[0], whole[a])


# --- neighbours, registry, checker -----------------------------------------------------------


@pytest.mark.parametrize(("N", "k", "dist"), [(1, 10, 3.0), (5, 10, 3.0), (9, 3, 2.0), (9, 0, 3.0), (12, 11, 10.0)])
def test_neighbors_against_sorting(rng, N, k, dist):
    pos = np.round(rng.uniform(-3, 3, (2, N, 2)), 3)
    idx, present = neighbors(pos, neighbor_distance=dist, max_neighbors=k)
    kk = min(k, N - 1)
    assert idx.shape == present.shape == (2, N, max(kk, 0))
    for b in range(2):
        for i in range(N):
            d = {j: float(np.sum((pos[b, j] - pos[b, i]) ** 2)) for j in range(N) if j != i}
            expected = sorted(d, key=lambda j: (d[j], j))[:kk]
            assert idx[b, i].tolist() == expected
            assert present[b, i].tolist() == [d[j] < dist**2 for j in expected]


def test_registered_with_defaults():
    law = make_law("orca")
    assert law == ORCALaw()
    assert (law.time_step, law.radius, law.max_neighbors, law.activation) == (None, None, 10, "always")


def test_time_step_and_radius_come_from_the_context_unless_given():
    from reformation.avoidance.base import LawContext

    ctx = LawContext(dt=0.02, agent_radius=0.15, detection_radius=1.0)
    assert ORCALaw().resolved(ctx) == (0.15, 0.02)
    assert ORCALaw().resolved(None) == (0.2, 0.05)                 # called on its own
    assert ORCALaw(radius=0.3, time_step=0.1).resolved(ctx) == (0.3, 0.1)


def test_reciprocal_among_agents_without_any_obstacle():
    # Two agents 1 m apart head-on at 1 m/s each, nothing known: RVO2 semantics avoid
    # (each takes half), "obstacle" activation does not.
    pos = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    vel = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    none = Perception(np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0), bool))
    u = make_law("orca")(pos, vel, none)
    assert np.abs(u).max() > 0
    np.testing.assert_allclose(u[0, 0], -u[0, 1], atol=1e-12)         # reciprocal: mirror images
    assert np.all(make_law("orca", {"activation": "obstacle"})(pos, vel, none) == 0)


@pytest.mark.parametrize("params", [{"max_neighbors": 0}, {"max_neighbors": 1}, {"time_horizon": 10.0, "radius": 0.5}])
def test_variants_pass_checker(params):
    check_law(make_law("orca", params), seed=5)


def test_in_the_simulator_keeps_the_discs_apart():
    # paper-linear with ORCA (estimated obstacle velocities): the closest centre distance stays
    # at the combined radius 0.2 + 0.2 m, to within the Euler step's discretisation.
    from reformation.config.scenario import load_scenario
    from reformation.sim import simulate

    m = simulate(load_scenario("paper-linear", law="orca"), record=False).metrics
    assert m["min_clearance"] >= 0.4 - 1e-3
