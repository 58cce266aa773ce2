"""The KD-tree neighbour search against the dense reference (reformation.core.spatial)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from reformation.core.spatial import (
    nearest_distance, nearest_distance_dense, pairs_within, pairs_within_dense, self_pairs_within,
    self_pairs_within_dense, use_tree,
)


def _same(p, q):
    for name in ("episode", "i", "j", "distance"):
        np.testing.assert_array_equal(getattr(p, name), getattr(q, name), err_msg=name)


def _lattice_points(rng, B, n, spacing=0.5):
    """Points on a coarse lattice: many distances exactly equal, and exactly on the radius."""
    return rng.integers(0, 6, (B, n, 2)) * spacing


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("B,na,nb", [(1, 30, 7), (3, 12, 40), (2, 1, 1), (2, 0, 5), (1, 5, 0)])
def test_pairs_within_tree_equals_dense(seed, B, na, nb):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-3, 3, (B, na, 2)), rng.uniform(-3, 3, (B, nb, 2))
    _same(pairs_within(a, b, 1.0, mode="tree"), pairs_within_dense(a, b, 1.0))


def test_pairs_exactly_on_the_radius_and_coincident_points():
    rng = np.random.default_rng(1)
    a, b = _lattice_points(rng, 2, 40), _lattice_points(rng, 2, 25)
    for r in (0.0, 0.5, 1.0, np.hypot(0.5, 0.5), 1.5):
        ref = pairs_within_dense(a, b, r)
        _same(pairs_within(a, b, r, mode="tree"), ref)
        _same(self_pairs_within(a, r, mode="tree"), self_pairs_within_dense(a, r))
    # the boundary is in: two points 0.5 apart are a pair at radius 0.5
    assert len(pairs_within(np.zeros((1, 1, 2)), np.array([[[0.5, 0.0]]]), 0.5, mode="tree")) == 1


def test_hand_computed_pairs():
    a = np.array([[[0.0, 0.0], [3.0, 0.0]]])
    b = np.array([[[0.0, 0.9], [3.0, 1.1], [2.5, 0.0]]])
    p = pairs_within(a, b, 1.0, mode="tree")
    assert list(zip(p.i.tolist(), p.j.tolist())) == [(0, 0), (1, 2)]
    np.testing.assert_allclose(p.distance, [0.9, 0.5])
    np.testing.assert_allclose(nearest_distance(a, b, mode="tree"), [[0.9, 0.5]])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3), st.integers(0, 25), st.integers(0, 25), st.floats(0.0, 3.0), st.integers(0, 2**31))
def test_property_tree_equals_dense(B, na, nb, r, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-2, 2, (B, na, 2)), rng.uniform(-2, 2, (B, nb, 2))
    _same(pairs_within(a, b, r, mode="tree"), pairs_within_dense(a, b, r))
    _same(self_pairs_within(a, r, mode="tree"), self_pairs_within_dense(a, r))
    np.testing.assert_array_equal(nearest_distance(a, b, mode="tree"), nearest_distance_dense(a, b))


def test_pairs_are_sorted_by_episode_then_indices():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-1, 1, (3, 50, 2)), rng.uniform(-1, 1, (3, 20, 2))
    p = pairs_within(a, b, 0.7, mode="tree")
    key = p.key(50, 20)
    assert np.all(np.diff(key) > 0)


def test_auto_picks_the_tree_only_when_large():
    assert not use_tree("auto", 5, 1)
    assert use_tree("auto", 10_000, 100)
    assert use_tree("tree", 1, 1) and not use_tree("dense", 10**6, 10**6)


from reformation.core.spatial import NearestList, SelfPairList  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 2), st.integers(1, 60), st.integers(1, 12),
       st.floats(0.05, 1.0), st.floats(0.0, 3.0))
def test_property_neighbour_lists_equal_the_dense_search_along_random_walks(seed, B, N, M, skin, contact):
    """Neighbour lists rebuilt only when points moved more than the skin give, at every step,
    the dense results: nearest distances, contact pairs, self pairs within a changing radius."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0, 6, (B, N, 2)), rng.uniform(0, 6, (B, M, 2))
    if M > 2:
        b[:, 1] = b[:, 0]                                   # coincident obstacles
    nl, sl = NearestList(skin), SelfPairList(skin)
    for k in range(30):
        a = a + rng.normal(0, 0.08, a.shape)
        b = b + rng.normal(0, 0.08, b.shape)
        near, close = nl.update(a, b, contact)
        np.testing.assert_array_equal(near, nearest_distance_dense(a, b))
        _same(close, pairs_within_dense(a, b, contact))
        radius = 0.3 + 0.2 * np.sin(k / 3)
        _same(sl.pairs(a, radius), self_pairs_within_dense(a, radius))


def test_neighbour_list_rebuilds_only_after_moving_more_than_the_skin():
    a = np.zeros((1, 3, 2))
    a[0, :, 0] = [0.0, 1.0, 5.0]
    b = np.array([[[0.0, 2.0]]])
    nl = NearestList(skin=0.5)
    for dx in (0.0, 0.2, 0.4):             # total motion 0.4 <= skin: one build
        near, _ = nl.update(a + [dx, 0.0], b, 0.1)
    assert nl.rebuilds == 1
    np.testing.assert_allclose(near[0], np.hypot([0.4, 1.4, 5.4], 2.0))
    nl.update(a + [0.6, 0.0], b, 0.1)       # 0.6 > skin: rebuilt
    assert nl.rebuilds == 2


def test_self_pair_list_keeps_a_pair_that_rounding_puts_on_the_bound():
    """Found by review: both points moved exactly the skin; without inflating the build radius
    the pair rounded out of the list at the build and in at the query."""
    sl = SelfPairList(skin=0.5)
    a0 = np.array([[[2.7051457066515567, 5.8847344621594715], [4.1282853855103445, 7.289965209922168]]])
    a1 = np.array([[[3.0609306263662535, 6.236042149100146], [3.772500465795648, 6.938657522981494]]])
    sl.pairs(a0, 1.0)
    _same(sl.pairs(a1, 1.0), self_pairs_within_dense(a1, 1.0))
    assert sl.rebuilds == 1 and len(self_pairs_within_dense(a1, 1.0)) == 1


def test_neighbour_lists_rebuild_when_the_shapes_change():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 3, (1, 30, 2))
    sl = SelfPairList(skin=0.5)
    sl.pairs(a, 0.8)
    a3 = np.repeat(a, 3, axis=0) + rng.normal(0, 0.01, (3, 30, 2))
    _same(sl.pairs(a3, 0.8), self_pairs_within_dense(a3, 0.8))
    nl = NearestList(skin=0.5)
    nl.update(a, np.zeros((1, 1, 2)), 0.1)
    b2 = np.array([[[0.0, 0.0], [0.3, 0.0]]])
    near, _ = nl.update(a, b2, 0.1)
    np.testing.assert_array_equal(near, nearest_distance_dense(a, b2))


def test_empty_batch():
    assert len(pairs_within(np.zeros((0, 3, 2)), np.zeros((0, 2, 2)), 1.0, mode="tree")) == 0
    assert len(self_pairs_within(np.zeros((0, 3, 2)), 1.0, mode="tree")) == 0
