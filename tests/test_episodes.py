"""Batched Monte Carlo: episodes equal their separate runs, whatever the batch."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reformation.studies.episodes import EpisodeStreams, Randomization, simulate_episodes
from reformation.config.scenario import load_scenario
from reformation.sim import simulate
from reformation.config.validation import InputError

NOISY = {"sensing.noise_std": 0.02, "simulation.duration": 60.0,
         "faults": {"loss_model": "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.3,
                    "missed_sample_probability": 0.1}}
RAND = Randomization(position_std=0.3, obstacle_position_std=0.3, obstacle_velocity_std=0.02)


def test_batch_equals_separate_runs_with_noise_and_loss():
    s = load_scenario("paper-linear", NOISY)
    ids = [0, 1, 3, 7]
    batch = simulate_episodes(s, ids, randomization=RAND).episode_metrics
    for k, b in enumerate(ids):
        assert simulate_episodes(s, [b], randomization=RAND).episode_metrics[0] == batch[k]


def test_episodes_differ_and_reproduce():
    s = load_scenario("paper-linear", NOISY)
    a = simulate_episodes(s, 3, randomization=RAND).episode_metrics
    b = simulate_episodes(s, 3, randomization=RAND).episode_metrics
    assert a == b
    assert len({m["min_clearance"] for m in a}) == 3
    other = simulate_episodes(s, 3, seed=99, randomization=RAND).episode_metrics
    assert other != a


def test_no_randomization_no_noise_equals_plain_run():
    s = load_scenario("paper-linear", {"simulation.duration": 60.0})
    plain = simulate(s, record=False).metrics
    assert all(m == plain for m in simulate_episodes(s, 4).episode_metrics)


def test_obstacle_randomization_moves_the_obstacle():
    s = load_scenario("paper-linear", {"simulation.duration": 5.0})
    r = simulate_episodes(s, 2, randomization=Randomization(obstacle_position_std=1.0), record=True)
    obs0 = r.trajectory["obstacles"][0, :, 0]          # (B, 2) at t = 0
    assert not np.allclose(obs0[0], obs0[1])
    assert not np.allclose(obs0[0], [5.0, 7.0])


@pytest.mark.parametrize("episodes", [0, [], [-1], [1.5], True])
def test_bad_episodes(episodes):
    with pytest.raises(InputError, match="episodes must be"):
        simulate_episodes(load_scenario("paper-linear"), episodes)


def test_bad_randomization():
    with pytest.raises(InputError, match="randomization.position_std must be >= 0; got -1"):
        simulate_episodes(load_scenario("paper-linear"), 1, randomization=Randomization(position_std=-1.0))


def test_streams_split_along_the_batch_axis():
    gens = [np.random.default_rng([0, b]) for b in range(3)]
    draws = EpisodeStreams(gens).random((3, 4))
    for b in range(3):
        np.testing.assert_array_equal(draws[b], np.random.default_rng([0, b]).random(4))
    with pytest.raises(ValueError, match="batch size 3"):
        EpisodeStreams(gens).random((2, 4))


def test_a_negative_zero_std_is_zero():
    """``--position-std=-0`` (found by tests/test_cli_fuzz.py): -0.0 passes ">= 0" but numpy's
    normal refuses a scale whose sign bit is set; the rules hand on 0.0."""
    import math

    from reformation.studies.episodes import Randomization, simulate_episodes
    from reformation.config.scenario import load_scenario

    r = Randomization.from_table({"position_std": -0.0})
    assert r.position_std == 0.0 and math.copysign(1.0, r.position_std) == 1.0
    simulate_episodes(load_scenario("paper-linear", {"simulation.duration": 0.5}), 2, randomization=r)


@settings(max_examples=50, deadline=None)
@given(seed=st.one_of(st.integers(0, 2**32 - 1), st.integers(2**32, 2**70)),
       b=st.one_of(st.just(0), st.integers(0, 2**33), st.integers(2**64, 2**200)))
def test_an_episodes_stream_is_default_rng_of_seed_and_index(seed, b):
    """episode_stream passes the entropy as uint32 words where it can: the generator must be
    numpy.random.default_rng([seed, b]) itself, state and draws (b = 0 and b of more than one
    word included)."""
    from reformation.studies.episodes import episode_stream

    got, ref = episode_stream(seed, b), np.random.default_rng([seed, b])
    assert got.bit_generator.state == ref.bit_generator.state
    assert np.array_equal(got.random(3), ref.random(3))


@settings(max_examples=40, deadline=None)
@given(seed=st.one_of(st.sampled_from([0, 1, 2**31, 2**32 - 1]), st.integers(0, 2**32 - 1), st.integers(2**32, 2**70)),
       ids=st.lists(st.one_of(st.sampled_from([0, 1, 2**16, 2**31, 2**32 - 1]), st.integers(0, 2**32 - 1),
                              st.integers(2**32, 2**40)), min_size=1, max_size=12))
def test_a_batchs_streams_are_each_episodes_default_rng(seed, ids):
    """episode_streams hashes the seed sequences of a whole batch at once (NumPy's
    SeedSequence, written over columns): each generator must be default_rng([seed, b]) itself,
    state and draws, for word-sized seeds and indices (the hashed path) and larger ones."""
    from reformation.studies.episodes import episode_streams

    gens = episode_streams(seed, ids)
    assert len(gens) == len(ids)
    for b, got in zip(ids, gens):
        ref = np.random.default_rng([seed, b])
        assert got.bit_generator.state == ref.bit_generator.state
        assert np.array_equal(got.standard_normal(3), ref.standard_normal(3))


def test_a_hashed_stream_spawns_pickles_and_reports_its_entropy_as_numpys():
    """The hashed path's generators behave as default_rng([seed, b]) beyond their draws:
    spawned children, the seed sequence's entropy and other state sizes, a pickle round trip."""
    import pickle

    from reformation.studies.episodes import episode_streams

    got = episode_streams(11, [0, 2**32 - 1])
    assert all(type(g.bit_generator.seed_seq).__name__ == "_Words" for g in got)   # the hashed path ran
    for b, g in zip([0, 2**32 - 1], got):
        ref = np.random.default_rng([11, b])
        assert [c.bit_generator.state for c in g.spawn(2)] == [c.bit_generator.state for c in ref.spawn(2)]
        assert list(g.bit_generator.seed_seq.entropy) == [11, b]
        assert np.array_equal(g.bit_generator.seed_seq.generate_state(3), ref.bit_generator.seed_seq.generate_state(3))
        g.random(2), ref.random(2)
        again = pickle.loads(pickle.dumps(g))
        assert again.bit_generator.state == ref.bit_generator.state
        assert np.array_equal(again.random(3), ref.random(3))


@pytest.mark.parametrize("std", [(0.2, 0.3, 0.05), (0.0, 0.1, 0.0)])
def test_episode_starts_are_the_draws_one_call_at_a_time(std):
    """episode_starts draws each stream's numbers in one call; the reference here draws them
    one ``normal`` call at a time, in the documented order (positions, then per obstacle its
    position and velocity), from ``default_rng([seed, b])``: the same bits."""
    from reformation.studies.episodes import Randomization, episode_starts

    s = load_scenario("paper-linear", {"obstacles": [
        {"motion": "linear", "position": [5.0, 7.0], "velocity": [-0.1, -0.1]},
        {"motion": "circular", "center": [3.0, 3.0], "radius": 1.0},
        {"motion": "static", "position": [1.0, 6.0]},
        {"motion": "waypoints", "waypoints": [[0.0, 0.0], [1.0, 1.0]], "speed": 0.2}]})
    r = Randomization(position_std=std[0], obstacle_position_std=std[1], obstacle_velocity_std=std[2])
    ids = [0, 3, 7]
    _, positions, specs = episode_starts(s, ids, 11, r)
    base = np.asarray(s.agents.positions, float)
    for row, b in enumerate(ids):
        g = np.random.default_rng([11, b])
        assert np.array_equal(positions[row], base + g.normal(0.0, r.position_std, (s.agents.count, 2)))
        for o, spec in zip(s.obstacles, specs):
            dp, dv = g.normal(0.0, r.obstacle_position_std, 2), g.normal(0.0, r.obstacle_velocity_std, 2)
            ref = o.track()
            if ref["kind"] == "circular":
                assert np.array_equal(spec["center"][row], np.asarray(ref["center"], float) + dp)
            elif ref["kind"] in ("static", "linear"):
                assert np.array_equal(spec["origin"][row], np.asarray(ref["origin"], float) + dp)
            if ref["kind"] == "linear":
                assert np.array_equal(spec["velocity"][row], np.asarray(ref["velocity"], float) + dv)
