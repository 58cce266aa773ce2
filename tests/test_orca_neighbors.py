"""ORCA neighbours (avoidance/orca.py): the KD-tree path against the dense one, the law through
both, orca_step against the law, and a small agreement check against pyrvo (RVO2 C++)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


from reformation.core import sizes
from reformation.avoidance.orca import ORCALaw, neighbors, orca_step, orca_velocity
from reformation.core.sensing import Perception


def both(pos, nd, k):
    dense = neighbors(pos, neighbor_distance=nd, max_neighbors=k, method="dense")
    tree = neighbors(pos, neighbor_distance=nd, max_neighbors=k, method="kdtree")
    return dense, tree


def assert_same(dense, tree):
    """Same shape, same presence, same neighbour in every present slot (the index of an
    absent slot is only a filler, different between the paths)."""
    (i_d, p_d), (i_t, p_t) = dense, tree
    assert i_d.shape == i_t.shape == p_d.shape == p_t.shape
    np.testing.assert_array_equal(p_d, p_t)
    np.testing.assert_array_equal(np.where(p_d, i_d, -1), np.where(p_t, i_t, -1))
    N = i_t.shape[1]
    assert np.all((i_t >= 0) & (i_t < max(N, 1)))                     # fillers are valid indices
    assert np.all(p_t[..., 1:] <= p_t[..., :-1])                       # present is a prefix


def reference(pos, nd, k):
    """By definition: sort the others by (squared distance, index), keep k, strictly inside."""
    B, N, _ = pos.shape
    kk = max(min(k, N - 1), 0)
    out = []
    for b in range(B):
        rows = []
        for i in range(N):
            d = {j: float(np.sum((pos[b, j] - pos[b, i]) ** 2)) for j in range(N) if j != i}
            rows.append([j for j in sorted(d, key=lambda j: (d[j], j))[:kk] if d[j] < nd**2])
        out.append(rows)
    return out


def as_lists(idx, present):
    return [[idx[b, i][present[b, i]].tolist() for i in range(idx.shape[1])] for b in range(idx.shape[0])]


# --- KD-tree against dense -------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("B", "N", "k", "nd"),
                         [(1, 200, 10, 1.0), (3, 90, 4, 2.5), (2, 70, 12, 0.6), (1, 300, 1, 0.4)])
def test_kdtree_matches_dense_random(seed, B, N, k, nd):
    pos = np.random.default_rng(seed).uniform(-5, 5, (B, N, 2))
    dense, tree = both(pos, nd, k)
    assert_same(dense, tree)
    assert tree[1].sum() > 0


def test_matches_the_definition_with_ties():
    # A small integer grid: many equal distances, some at exactly neighbor_distance.
    pos = np.random.default_rng(1).integers(0, 6, (2, 40, 2)).astype(float)
    for nd, k in ((1.0, 3), (2.0, 5), (np.sqrt(2.0), 4), (3.0, 10)):
        dense, tree = both(pos, nd, k)
        assert_same(dense, tree)
        assert as_lists(*tree) == reference(pos, nd, k)


def test_coincident_agents():
    # 30 agents on 3 points: zero distances, ties everywhere; more coincident agents than
    # the tree's first candidates, so it must ask for more.
    pos = np.repeat(np.array([[0.0, 0.0], [0.5, 0.0], [5.0, 5.0]]), 10, axis=0)[None]
    for k in (2, 9, 10, 15):
        dense, tree = both(pos, 1.0, k)
        assert_same(dense, tree)
        assert as_lists(*tree) == reference(pos, 1.0, k)
    idx, present = tree
    assert idx[0, 0][present[0, 0]].tolist()[:9] == list(range(1, 10))  # the coincident, by index


def test_exactly_at_neighbor_distance_is_not_a_neighbor():
    # A lattice of spacing 2: the 4 nearest are exactly at neighbor_distance 2 (strict, as
    # RVO2's distSq < rangeSq): not neighbours; a hair farther and they are.
    g = 2.0 * np.stack(np.meshgrid(np.arange(9.0), np.arange(9.0)), axis=-1).reshape(1, -1, 2)
    dense, tree = both(g, 2.0, 8)
    assert_same(dense, tree)
    assert not tree[1].any()
    dense, tree = both(g, 2.0 + 1e-12, 8)
    assert_same(dense, tree)
    assert tree[1].sum(-1).max() == 4


def test_ring_symmetric_ties():
    # Evenly spaced on a circle: the two neighbours either side are at equal distance (to
    # rounding); the order is by squared distance, then index, in both paths.
    a = 2 * np.pi * np.arange(500) / 500
    pos = (400.0 * np.stack([np.cos(a), np.sin(a)], axis=-1))[None]
    dense, tree = both(pos, 15.0, 10)
    assert_same(dense, tree)
    assert tree[1].sum(-1).min() == 4


@pytest.mark.parametrize("N", [1, 2, 3, 11, 12])
def test_fewer_agents_than_neighbours(N):
    pos = np.random.default_rng(N).uniform(-1, 1, (2, N, 2))
    dense, tree = both(pos, 5.0, 10)
    assert_same(dense, tree)
    assert tree[0].shape == (2, N, max(min(10, N - 1), 0))
    if N > 1:
        assert tree[1].all()                                           # all within 5 m


def test_max_neighbors_zero():
    pos = np.random.default_rng(0).uniform(-1, 1, (2, 100, 2))
    for method in ("dense", "kdtree", "auto"):
        idx, present = neighbors(pos, neighbor_distance=3.0, max_neighbors=0, method=method)
        assert idx.shape == present.shape == (2, 100, 0)


def test_batch_elements_are_separate():
    # Two episodes at the same place: neighbours only within each.
    pos = np.random.default_rng(3).uniform(-2, 2, (1, 80, 2))
    pos = np.concatenate([pos, pos + 1e-3], axis=0)
    dense, tree = both(pos, 1.0, 6)
    assert_same(dense, tree)
    np.testing.assert_array_equal(np.where(tree[1][0], tree[0][0], -1), np.where(tree[1][1], tree[0][1], -1))


def test_unknown_method():
    with pytest.raises(ValueError, match="method"):
        neighbors(np.zeros((1, 3, 2)), neighbor_distance=1.0, max_neighbors=2, method="grid")


@settings(max_examples=60)
@given(st.integers(0, 2**32 - 1), st.integers(1, 2), st.integers(1, 90), st.integers(0, 12),
       st.sampled_from([0.5, 1.0, 1.5, 2.0, 3.0]), st.booleans())
def test_property_kdtree_equals_dense(seed, B, N, k, nd, grid):
    rng = np.random.default_rng(seed)
    pos = rng.integers(-4, 5, (B, N, 2)).astype(float) * 0.5 if grid else rng.normal(0, 2, (B, N, 2))
    assert_same(*both(pos, nd, k))


# --- the law and orca_step through both paths ------------------------------------------------


def no_obstacles(B, N):
    return Perception(np.zeros((B, N, 0, 2)), np.zeros((B, N, 0, 2)), np.zeros((B, N, 0), bool))


@pytest.mark.parametrize("activation", ["always", "obstacle"])
def test_law_output_equal_through_both_paths(monkeypatch, activation):
    rng = np.random.default_rng(11)
    B, N, M = 2, 150, 3
    pos = rng.uniform(-6, 6, (B, N, 2))
    vel = rng.uniform(-1, 1, (B, N, 2))
    per = Perception(pos[:, :, None] + rng.uniform(-1, 1, (B, N, M, 2)), rng.uniform(-1, 1, (B, N, M, 2)),
                     rng.random((B, N, M)) < 0.5)
    law = ORCALaw(activation=activation, radius=0.3, neighbor_distance=2.0, max_neighbors=6)
    from reformation.avoidance import orca

    monkeypatch.setattr(orca, "LAW_ENGINE", "numpy")                     # the NumPy paths (not the kernel)
    monkeypatch.setattr(sizes, "ORCA_TREE_MIN_AGENTS", 10**9)          # dense
    v_dense, bad_dense = law.velocity(pos, vel, per)
    lines_dense = law.lines(pos, vel, per)
    monkeypatch.setattr(sizes, "ORCA_TREE_MIN_AGENTS", 0)              # KD-tree
    v_tree, bad_tree = law.velocity(pos, vel, per)
    lines_tree = law.lines(pos, vel, per)
    np.testing.assert_array_equal(v_dense, v_tree)
    np.testing.assert_array_equal(bad_dense, bad_tree)
    valid = lines_dense[2]
    np.testing.assert_array_equal(valid, lines_tree[2])
    for a, b in zip(lines_dense[:2], lines_tree[:2]):
        np.testing.assert_array_equal(a[valid], b[valid])
    assert np.abs(v_tree - vel).max() > 0.1                            # the agents do interact


def test_orca_velocity_equal_through_both_paths():
    rng = np.random.default_rng(5)
    pos, vel, pref = rng.uniform(-8, 8, (300, 2)), rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))
    params = dict(radius=0.4, max_speed=1.5, neighbor_distance=3.0, max_neighbors=10, time_horizon=5.0,
                  time_step=0.1)
    a = orca_velocity(pos, vel, pref, neighbor_method="dense", **params)
    b = orca_velocity(pos, vel, pref, neighbor_method="kdtree", **params)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_orca_velocity_is_the_law_when_current_equals_preferred():
    # The law is orca_velocity with the nominal velocity as both (no obstacles, "always").
    rng = np.random.default_rng(2)
    pos, vel = rng.uniform(-3, 3, (2, 40, 2)), rng.uniform(-1, 1, (2, 40, 2))
    law = ORCALaw(radius=0.3, time_horizon=3.0, max_speed=1.2, neighbor_distance=2.5, max_neighbors=7,
                  time_step=0.1)
    v_law, bad_law = law.velocity(pos, vel, no_obstacles(2, 40))
    v, bad = orca_velocity(pos, vel, vel, radius=0.3, max_speed=1.2, neighbor_distance=2.5, max_neighbors=7,
                           time_horizon=3.0, time_step=0.1)
    np.testing.assert_array_equal(v, v_law)
    np.testing.assert_array_equal(bad, bad_law)


def test_orca_step_shapes_and_integration():
    rng = np.random.default_rng(4)
    pos, vel = rng.uniform(-3, 3, (25, 2)), rng.uniform(-1, 1, (25, 2))
    params = dict(radius=0.2, max_speed=1.0, neighbor_distance=2.0, max_neighbors=5, time_horizon=2.0)
    p1, v1, bad = orca_step(pos, vel, -vel, time_step=0.1, **params)
    assert p1.shape == v1.shape == (25, 2) and bad.shape == (25,)
    np.testing.assert_allclose(p1, pos + 0.1 * v1)
    assert np.all(np.hypot(v1[:, 0], v1[:, 1]) <= 1.0 + 1e-12)
    pb, vb, badb = orca_step(pos[None], vel[None], -vel[None], time_step=0.1, **params)
    np.testing.assert_array_equal(pb[0], p1)
    np.testing.assert_array_equal(badb[0], bad)


# --- against RVO2 (pyrvo) --------------------------------------------------------------------


@pytest.mark.parametrize(("N", "R"), [(8, 5.0), (12, 6.0), (20, 10.0)])
def test_agrees_with_pyrvo_on_the_circle(N, R):
    """RVO2's circle scenario (Circle.cpp settings), small: positions agree after 30 steps.

    RVO2 computes in float32 (2^-23 relative): each step rounds positions of size <= R by
    about R * 2^-23, and the differences add up over the steps, so the tolerance is
    ``steps * R * 2^-23`` (observed: about 10 times smaller)."""
    pyrvo = pytest.importorskip("pyrvo")
    dt, steps = 0.25, 30
    params = dict(radius=1.5, max_speed=2.0, neighbor_distance=15.0, max_neighbors=10, time_horizon=10.0)
    a = 2 * np.pi * np.arange(N) / N
    pos = R * np.stack([np.cos(a), np.sin(a)], axis=1)
    goals = -pos
    sim = pyrvo.RVOSimulator(dt, 15.0, 10, 10.0, 10.0, 1.5, 2.0)
    for x in pos.tolist():
        sim.add_agent(tuple(x))
    vel = np.zeros_like(pos)
    for _ in range(steps):
        to_goal = goals - pos
        length = np.hypot(to_goal[:, 0], to_goal[:, 1])
        pref = np.where((length > 1)[:, None], to_goal / np.maximum(length, 1e-300)[:, None], to_goal)
        # pyrvo: its own positions (float32) for its preferred velocities, as RVO2's example.
        theirs = np.array([sim.get_agent_position(i).to_tuple() for i in range(N)])
        d = goals - theirs
        ln = np.hypot(d[:, 0], d[:, 1])
        for i, v in enumerate(np.where((ln > 1)[:, None], d / np.maximum(ln, 1e-300)[:, None], d).tolist()):
            sim.set_agent_pref_velocity(i, v)
        sim.do_step()
        pos, vel, _ = orca_step(pos, vel, pref, time_step=dt, **params)
    theirs = np.array([sim.get_agent_position(i).to_tuple() for i in range(N)])
    their_vel = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(N)])
    assert np.abs(theirs - pos).max() <= steps * R * 2.0**-23
    assert np.abs(their_vel - vel).max() <= steps * 2.0 * 2.0**-23
    assert np.abs(vel - pref).max() > 0.05                             # the agents avoid each other
