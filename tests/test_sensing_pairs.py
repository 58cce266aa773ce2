"""Pair-keyed sensing and pair perception against the dense reference (reformation.core.sensing)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from reformation.core import sensing as S
from reformation.avoidance import apply_law, law_names, make_law
from reformation.studies.episodes import EpisodeStreams


def _run_both(seed, B=2, N=12, M=5, steps=12, noise=0.05, missed=0.3, streams=False):
    """The same sampling sequence through both paths; returns the per-step perceptions."""
    rng = np.random.default_rng(seed)
    agents = rng.uniform(-2, 2, (B, N, 2))
    obstacles = rng.uniform(-2, 2, (B, M, 2))
    vel_a, vel_o = rng.normal(0, 0.3, (B, N, 2)), rng.normal(0, 0.5, (B, M, 2))

    def gen():
        if streams:
            return EpisodeStreams([np.random.default_rng([seed, b]) for b in range(B)])
        return np.random.default_rng(seed + 1)

    g_dense, g_pair = gen(), gen()
    dense, pairs = S.init_sensing(B, N, M), S.init_pair_sensing(B, N, M)
    out = []
    for k in range(steps):
        t = 0.1 * k
        a, o = agents + vel_a * t, obstacles + vel_o * t
        kw = dict(detection_radius=1.0, noise_std=noise, missed_probability=missed)
        dense = S.sample(dense, a, o, t, rng=g_dense, **kw)
        pairs = S.sample_pairs(pairs, a, o, t, rng=g_pair, search="tree", **kw)
        out.append((S.perceive(dense, t + 0.05), S.perceive_pairs(pairs, t + 0.05)))
    return out


def _assert_same(d: S.Perception, p: S.PairPerception):
    back = p.dense()
    np.testing.assert_array_equal(back.known, d.known)
    np.testing.assert_array_equal(back.position[d.known], d.position[d.known])
    np.testing.assert_array_equal(back.velocity[d.known], d.velocity[d.known])


@pytest.mark.parametrize("streams", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_pair_sensing_equals_dense_with_noise_and_missed_samples(seed, streams):
    seen_known = 0
    for d, p in _run_both(seed, streams=streams):
        _assert_same(d, p)
        seen_known += int(d.known.sum())
    assert seen_known > 0                       # the comparison covered known pairs


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 3), st.integers(1, 15), st.integers(0, 6),
       st.sampled_from([0.0, 0.02]), st.sampled_from([0.0, 0.5]))
def test_property_pair_sensing_equals_dense(seed, B, N, M, noise, missed):
    for d, p in _run_both(seed, B=B, N=N, M=M, steps=6, noise=noise, missed=missed):
        _assert_same(d, p)


def test_hand_computed_velocity_estimate():
    """Two samples 0.1 s apart of an obstacle moving at (1, 0): eq. (3) gives (1, 0)."""
    st_ = S.init_pair_sensing(1, 1, 1)
    a = np.zeros((1, 1, 2))
    st_ = S.sample_pairs(st_, a, np.array([[[0.5, 0.0]]]), 0.0, detection_radius=1.0, noise_std=0.0, rng=None)
    assert len(S.perceive_pairs(st_, 0.0).episode) == 0        # one sample: not known yet
    st_ = S.sample_pairs(st_, a, np.array([[[0.6, 0.0]]]), 0.1, detection_radius=1.0, noise_std=0.0, rng=None)
    per = S.perceive_pairs(st_, 0.15)
    np.testing.assert_allclose(per.velocity, [[1.0, 0.0]])
    np.testing.assert_allclose(per.position, [[0.65, 0.0]])
    # out of range: the pair is forgotten, as the dense count drops to 0
    st_ = S.sample_pairs(st_, a, np.array([[[1.5, 0.0]]]), 0.2, detection_radius=1.0, noise_std=0.0, rng=None)
    assert len(st_.key) == 0


def test_oracle_pairs_equal_dense_oracle():
    rng = np.random.default_rng(5)
    a, o, v = rng.uniform(-2, 2, (2, 20, 2)), rng.uniform(-2, 2, (2, 6, 2)), rng.normal(0, 1, (2, 6, 2))
    _assert_same(S.oracle(a, o, v, detection_radius=1.0), S.oracle_pairs(a, o, v, detection_radius=1.0))


def test_padded_perception_holds_each_agents_obstacles_in_order():
    p = S.PairPerception(shape=(1, 3, 4), episode=np.array([0, 0, 0]), agent=np.array([0, 0, 2]),
                         obstacle=np.array([1, 3, 0]), position=np.array([[1.0, 0], [3, 0], [0, 0]]),
                         velocity=np.zeros((3, 2)))
    pad = p.padded()
    assert pad.known.shape == (1, 3, 2)
    np.testing.assert_array_equal(pad.known[0], [[True, True], [False, False], [True, False]])
    np.testing.assert_array_equal(pad.position[0, 0, :, 0], [1.0, 3.0])


def _random_pairs(seed, B=2, N=15, M=6):
    rng = np.random.default_rng(seed)
    known = rng.random((B, N, M)) < 0.3
    pos = rng.uniform(-1, 1, (B, N, M, 2))
    vel = rng.normal(0, 0.5, (B, N, M, 2))
    e, i, m = np.nonzero(known)
    pairs = S.PairPerception(shape=(B, N, M), episode=e, agent=i, obstacle=m, position=pos[e, i, m], velocity=vel[e, i, m])
    agents = rng.uniform(-1, 1, (B, N, 2)) * 0.3
    nominal = rng.normal(0, 0.4, (B, N, 2))
    return agents, nominal, pairs


@pytest.mark.parametrize("name", law_names())
@pytest.mark.parametrize("seed", range(3))
def test_every_law_gives_the_same_push_from_pairs_as_from_the_dense_perception(name, seed):
    law = make_law(name)
    agents, nominal, pairs = _random_pairs(seed)
    u_pairs, _ = apply_law(law, agents, nominal, pairs)
    u_dense, _ = apply_law(law, agents, nominal, pairs.dense())
    np.testing.assert_allclose(u_pairs, u_dense, rtol=0, atol=1e-12)   # summation order only
    assert name == "none" or np.any(u_dense != 0)                       # a push was compared


@pytest.mark.parametrize("name", ["paper", "corrected"])
@pytest.mark.parametrize("share", [0.05, 0.2, 0.6])
def test_sign_law_on_the_known_pairs_only_equals_the_full_evaluation(name, share):
    """The dense call evaluates only the known pairs when they are few: bit-identical to
    evaluating every pair and masking."""
    law = make_law(name)
    rng = np.random.default_rng(int(share * 100))
    B, N, M = 50, 6, 3
    known = rng.random((B, N, M)) < share
    per = S.Perception(position=rng.uniform(-1, 1, (B, N, M, 2)), velocity=rng.normal(0, 0.5, (B, N, M, 2)), known=known)
    agents, nominal = rng.uniform(-0.5, 0.5, (B, N, 2)), rng.normal(0, 0.4, (B, N, 2))
    P = per.position - agents[:, :, None]
    V = nominal[:, :, None] - per.velocity
    full = law.pairwise(P, V, known).sum(axis=2)
    np.testing.assert_array_equal(law(agents, nominal, per), full)
    assert np.any(full != 0)
