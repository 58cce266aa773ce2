"""The barrier-certificate filter (avoidance/cbf.py): closed form by hand, the vectorised
closed form against OSQP, and the whole filter against a slow vertex-enumeration reference."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from reformation.avoidance import make_law
from reformation.avoidance.cbf import BarrierLaw, barrier_constraints, cbf_filter, closest_feasible_qp
from reformation.core.sensing import Perception

DEF = dict(safety_distance=0.5, gamma=1.0, max_speed=10.0)


def obstacles(pos, vel, known=None):
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    return Perception(pos, vel, np.ones(pos.shape[:-1], bool) if known is None else np.asarray(known))


def test_single_constraint_by_hand():
    # Agent at the origin, nominal (1, 0.5); obstacle at (1, 0) moving at (-0.5, 0); D_s = 0.5,
    # gamma = 2. X = (-1, 0), h = 1 - 0.25 = 0.75, constraint 2 X . (v - v_o) >= -gamma h:
    # -2 (v_x + 0.5) >= -1.5, i.e. v_x <= 0.25. Projection: v = (0.25, 0.5), u = (-0.75, 0).
    u, bad = cbf_filter(np.zeros((1, 1, 2)), np.array([[[1.0, 0.5]]]),
                        obstacles([[[[1.0, 0.0]]]], [[[[-0.5, 0.0]]]]), safety_distance=0.5, gamma=2.0, max_speed=10.0)
    np.testing.assert_allclose(u, [[[-0.75, 0.0]]], atol=1e-15)
    assert not bad.any()


def test_inactive_constraint_leaves_nominal_exactly():
    # Moving away from the obstacle: 2 X . v = 2 > -gamma h; nothing changes, bit for bit.
    u, bad = cbf_filter(np.zeros((1, 1, 2)), np.array([[[-1.0, 0.3]]]),
                        obstacles([[[[1.0, 0.0]]]], [[[[0.0, 0.0]]]]), **DEF)
    assert np.array_equal(u, np.zeros((1, 1, 2))) and not bad.any()


def reference(n, beta, v_nom, tol=1e-9):
    """Slow, obviously correct 2-D QP: the closest feasible point among v_nom, its projections on
    every line and every pairwise vertex; None if no candidate is feasible."""
    cands = [v_nom] + [v_nom + (b - nk @ v_nom) * nk for nk, b in zip(n, beta)]
    for i, j in itertools.combinations(range(len(beta)), 2):
        M = np.array([n[i], n[j]])
        if abs(np.linalg.det(M)) > 1e-12:
            cands.append(np.linalg.solve(M, [beta[i], beta[j]]))
    ok = [c for c in cands if np.all(n @ c - beta >= -tol)]
    return min(ok, key=lambda c: (c - v_nom) @ (c - v_nom)) if ok else None


def random_scene(seed, B=4, N=6, M=4):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-2, 2, (B, N, 2))
    vel = rng.uniform(-1, 1, (B, N, 2))
    obs = obstacles(pos[:, :, None] + rng.uniform(-1.2, 1.2, (B, N, M, 2)), rng.uniform(-0.6, 0.6, (B, N, M, 2)),
                    rng.random((B, N, M)) < 0.8)
    return pos, vel, obs


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_filter_matches_reference_and_satisfies_constraints(seed):
    pos, vel, obs = random_scene(seed)
    # max_speed out of the way (the cap is tested below). Problems whose only safe velocities
    # are beyond 50 m/s (thin, far wedges) are skipped: OSQP may certify them infeasible within
    # its tolerance, which is the right answer for a robot.
    u, bad = cbf_filter(pos, vel, obs, safety_distance=0.5, gamma=1.0, max_speed=1e3)
    v = vel + u
    n, beta, usable, _ = barrier_constraints(pos, vel, obs, safety_distance=0.5, gamma=1.0)
    constrained = infeasible = 0
    for b, i in np.ndindex(*pos.shape[:2]):
        k = usable[b, i]
        ref = reference(n[b, i, k], beta[b, i, k], vel[b, i])
        if ref is None:
            assert bad[b, i]
            infeasible += 1
            continue
        if np.hypot(*ref) > 50:
            continue
        assert not bad[b, i]
        assert np.all(n[b, i, k] @ v[b, i] - beta[b, i, k] >= -1e-6)
        np.testing.assert_allclose(v[b, i], ref, atol=1e-7)
        constrained += k.any()
    assert constrained > 10 and infeasible > 0


def test_closed_form_equals_qp_when_one_constraint_is_active(rng):
    # Random single half-planes violated by v_nom: the projection (what cbf_filter computes
    # without a solver) against OSQP on the same problem.
    for _ in range(50):
        ang = rng.uniform(0, 2 * np.pi)
        n = np.array([[np.cos(ang), np.sin(ang)]])
        v_nom = rng.uniform(-1, 1, 2)
        beta = np.array([n[0] @ v_nom + rng.uniform(0.01, 1.0)])
        closed = v_nom + (beta[0] - n[0] @ v_nom) * n[0]
        qp, infeasible = closest_feasible_qp(n, beta, v_nom)
        assert not infeasible
        np.testing.assert_allclose(qp, closed, atol=1e-6)


def test_two_active_constraints_go_through_the_qp():
    # Obstacles at (1, -0.3) and (1, 0.3), heading straight between them at 1 m/s: both
    # projections violate the other constraint; the optimum is their vertex on the x axis.
    pos, vel = np.zeros((1, 1, 2)), np.array([[[1.0, 0.0]]])
    obs = obstacles([[[[1.0, -0.3], [1.0, 0.3]]]], np.zeros((1, 1, 2, 2)))
    u, bad = cbf_filter(pos, vel, obs, **DEF)
    # -2 (1, -+0.3) . v >= -(1.09 - 0.25): with v_y = 0, v_x <= 0.42
    np.testing.assert_allclose(vel + u, [[[0.42, 0.0]]], atol=1e-12)
    assert not bad.any()


def test_infeasible_pincer_is_flagged():
    # Obstacles 0.4 m either side (inside D_s = 0.5) closing at 1 m/s: v_x <= -1.1125 and
    # v_x >= 1.1125. No velocity is safe: flagged, finite, symmetric best effort v_x = 0.
    obs = obstacles([[[[0.4, 0.0], [-0.4, 0.0]]]], [[[[-1.0, 0.0], [1.0, 0.0]]]])
    u, bad = cbf_filter(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), obs, **DEF)
    assert bad.all() and np.all(np.isfinite(u))
    assert u[0, 0, 0] == pytest.approx(0.0, abs=1e-9)


def test_agent_on_the_obstacle_is_flagged():
    u, bad = cbf_filter(np.zeros((1, 1, 2)), np.array([[[0.3, 0.0]]]), obstacles([[[[0.0, 0.0]]]], [[[[0.0, 0.0]]]]), **DEF)
    assert bad.all()
    assert np.array_equal(u, np.zeros((1, 1, 2)))       # no usable constraint left: nominal


def test_speed_cap_that_breaks_the_certificate_is_flagged():
    # The barrier asks for v_x <= -0.5 (receding), more than max_speed = 0.2 allows.
    obs = obstacles([[[[0.3, 0.0]]]], [[[[-1.0, 0.0]]]])
    u, bad = cbf_filter(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), obs, safety_distance=0.5, gamma=1.0, max_speed=0.2)
    assert bad.all()
    assert np.hypot(*u[0, 0]) == pytest.approx(0.2)


def test_law_is_the_filter_without_the_mask():
    pos, vel, obs = random_scene(9)
    law = make_law("cbf", {"gamma": 2.0})
    assert law == BarrierLaw(gamma=2.0)
    u, _ = law.filter(pos, vel, obs)
    np.testing.assert_array_equal(law(pos, vel, obs), u)


def test_no_warning_escapes():
    pos, vel, obs = random_scene(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cbf_filter(pos, vel, obs, **DEF)


def test_in_the_simulator_keeps_the_safety_distance():
    # paper-linear with the barrier filter: the centre distance never drops below D_s = 0.5 m
    # (to within the Euler step and the estimated obstacle velocity).
    from reformation.config.scenario import load_scenario
    from reformation.sim import simulate

    m = simulate(load_scenario("paper-linear", law="cbf"), record=False).metrics
    assert m["min_clearance"] >= 0.5 - 1e-2
