"""Batched Monte Carlo: many randomised episodes of one scenario in one simulation.

Episode ``b`` of a study with seed ``s`` owns the random stream
``numpy.random.default_rng([s, b])``. It draws, in this order, its initial perturbations
(agent positions, then each obstacle's position and velocity) and then every runtime draw
of its own (sensor noise, missed samples, packet loss). So episode ``b`` gives the same
result whether it runs alone or inside a batch of any size, with any other episodes: the
batch axis is only a way to run them together.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.config.scenario import Scenario
from reformation.sim import SimulationResult, simulate
from reformation.config.validation import InputError, build, check, number

__all__ = ["Randomization", "EpisodeStreams", "simulate_episodes", "episode_starts"]


@dataclass(frozen=True)
class Randomization:
    """Per-episode perturbations, Gaussian with these standard deviations (0: none).

    ``position_std`` moves each agent's initial position; ``obstacle_position_std`` the
    start of static and linear obstacles and the centre of circular ones (waypoint paths
    stay as given); ``obstacle_velocity_std`` the velocity of linear obstacles.
    """

    position_std: float = field(default=0.0, metadata={"rule": number(ge=0)})
    obstacle_position_std: float = field(default=0.0, metadata={"rule": number(ge=0)})
    obstacle_velocity_std: float = field(default=0.0, metadata={"rule": number(ge=0)})

    @classmethod
    def from_table(cls, table: dict) -> "Randomization":
        return build(cls, table, "randomization")


class EpisodeStreams:
    """One generator per episode behind the calls the simulator makes: ``random(shape)`` and
    ``normal(loc, scale, size)`` with ``shape[0]`` the batch axis, and ``ragged`` for a
    different number of draws in each episode."""

    def __init__(self, generators: list[np.random.Generator]):
        self.generators = generators

    def _split(self, shape) -> tuple:
        shape = tuple(shape)
        if not shape or shape[0] != len(self.generators):
            raise ValueError(f"draw shape must lead with the batch size {len(self.generators)}; got {shape}")
        return shape[1:]

    def random(self, shape) -> np.ndarray:
        tail = self._split(shape)
        return np.stack([g.random(tail) for g in self.generators])

    def normal(self, loc=0.0, scale=1.0, size=None) -> np.ndarray:
        tail = self._split(size)
        return np.stack([g.normal(loc, scale, tail) for g in self.generators])

    def ragged(self, method: str, counts, tail=(), **kw) -> np.ndarray:
        """``counts[b]`` draws of shape ``tail`` from episode ``b``'s stream, concatenated."""
        if len(counts) != len(self.generators):
            raise ValueError(f"counts must have one entry per episode ({len(self.generators)}); got {len(counts)}")
        parts = [getattr(g, method)(size=(int(c), *tail), **kw) for g, c in zip(self.generators, counts)]
        return np.concatenate(parts) if parts else np.zeros((0, *tail))


def simulate_episodes(scenario: Scenario, episodes, *, seed: int | None = None,
                      randomization: Randomization = Randomization(), record: bool = False,
                      progress: bool = False, threads: int | None = None) -> SimulationResult:
    """Run ``episodes`` (a count, or the episode indices) of ``scenario`` as one batch.

    ``simulation.backend`` picks the engine (the compiled one where it applies: ``auto``);
    ``threads``: the compiled engine's threads (default: the CPUs this process may use).

    Returns a :class:`~reformation.sim.SimulationResult` whose ``episode_metrics``
    follow the order of ``episodes``. ``seed`` defaults to ``simulation.seed``.
    """
    check(randomization, "randomization")
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer, list, tuple, range, np.ndarray)):
        raise InputError(f"episodes must be a positive count or a list of indices >= 0; got {episodes!r}")
    ids = list(range(episodes)) if isinstance(episodes, (int, np.integer)) else list(episodes)
    if not ids or any(not isinstance(b, (int, np.integer)) or isinstance(b, bool) or b < 0 for b in ids):
        raise InputError(f"episodes must be a positive count or a list of indices >= 0; got {episodes!r}")
    seed = scenario.simulation.seed if seed is None else seed
    gens, positions, specs = episode_starts(scenario, ids, seed, randomization)
    return simulate(scenario, initial_positions=positions, record=record, progress=progress,
                    rng=EpisodeStreams(gens), obstacle_specs=specs, threads=threads)


def episode_stream(seed: int, b: int) -> np.random.Generator:
    """Episode ``b``'s own generator: ``numpy.random.default_rng([seed, b])``. Where both fit
    in 32 bits the entropy is passed as the uint32 words NumPy would make of the list (the
    same generator, without the list's conversion: 0.18 s against 0.22 s for 10,000; one
    integer ``seed + b 2**32``, the same words, took 0.19 s)."""
    seed, b = int(seed), int(b)
    if 0 <= seed < 2**32 and 0 <= b < 2**32:
        return np.random.default_rng(np.array([seed, b], np.uint32))
    return np.random.default_rng([seed, b])


# NumPy's SeedSequence (numpy/random/bit_generator.pyx), for an entropy of two uint32 words
# and the default pool of four: its hash constants
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43b0d7e5, 0x931e8875, 0x8b51f9dd, 0x58f38ded
_MIX_L, _MIX_R, _MASK = 0xca01f9dd, 0x4973f715, 0xFFFFFFFF


class _Words(np.random.bit_generator.ISpawnableSeedSequence):
    """``SeedSequence([seed, b])`` as PCG64 sees it: the state words computed for it by
    :func:`_pcg64_words`. Anything else (``spawn``, ``entropy``, other state sizes) goes to
    the real ``SeedSequence``, made the first time it is needed."""

    __slots__ = ("words", "seed", "b", "_full")

    def __init__(self, words, seed, b):
        self.words, self.seed, self.b, self._full = words, seed, b, None

    def _sequence(self) -> np.random.SeedSequence:
        if self._full is None:
            self._full = np.random.SeedSequence([self.seed, self.b])
        return self._full

    def generate_state(self, n_words, dtype=np.uint32):
        if n_words == 4 and np.dtype(dtype) == np.uint64:
            return self.words.copy()
        return self._sequence().generate_state(n_words, dtype)

    def spawn(self, n_children):
        return self._sequence().spawn(n_children)

    def __getattr__(self, name):              # only for names that are not slots or methods
        if name.startswith("_") or name in self.__slots__:
            raise AttributeError(name)
        return getattr(self._sequence(), name)


def _pcg64_words(seed: int, ids: np.ndarray) -> np.ndarray:
    """``SeedSequence([seed, b]).generate_state(4, np.uint64)`` for every ``b`` of ``ids``
    (each below ``2**32``, as ``seed``), shape ``(B, 4)``: NumPy's hash, the same steps for
    every episode, so each step is one operation on the column of all ``B`` (uint32
    arithmetic wraps as the C code's does)."""
    const, mult = _INIT_A, _MULT_A

    def hashmix(value):                   # one step of the hash: mixing in, then the output
        nonlocal const
        value = value ^ np.uint32(const)
        const = (const * mult) & _MASK
        value = value * np.uint32(const)
        return value ^ (value >> np.uint32(16))

    def mix(x, y):
        r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
        return r ^ (r >> np.uint32(16))

    B = len(ids)
    entropy = [np.full(B, seed, np.uint32), ids.astype(np.uint32)]
    pool = [hashmix(entropy[i]) if i < 2 else hashmix(np.zeros(B, np.uint32)) for i in range(4)]
    for src in range(4):
        for dst in range(4):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    const, mult = _INIT_B, _MULT_B        # generate_state: the same step, its own constants
    state = np.stack([hashmix(pool[i % 4]) for i in range(8)], axis=1)
    return state.astype("<u4").view("<u8").astype(np.uint64)


def episode_streams(seed: int, ids) -> list[np.random.Generator]:
    """:func:`episode_stream` of every episode of ``ids``, the same generators (state and
    draws; ``tests/test_episodes.py``). Where ``seed`` and every ``b`` fit in 32 bits the
    seed sequences' hash runs once over all of them and each PCG64 takes its words as they
    are (``numpy.random.SeedSequence`` hashes one episode in about 15 us, most of a
    generator's 19 us); otherwise one :func:`episode_stream` each."""
    ids = [int(b) for b in ids]
    seed = int(seed)
    if not ids or not (0 <= seed < 2**32 and 0 <= min(ids) and max(ids) < 2**32):
        return [episode_stream(seed, b) for b in ids]
    words = _pcg64_words(seed, np.array(ids, np.int64))
    return [np.random.Generator(np.random.PCG64(_Words(w, seed, b))) for w, b in zip(words, ids)]


def episode_starts(scenario: Scenario, ids, seed: int, randomization: Randomization = Randomization()):
    """The per-episode generators of episodes ``ids`` (``default_rng([seed, b])``), their
    randomized starting positions ``(B, N, 2)`` and obstacle specs (what
    :func:`simulate_episodes` passes to :func:`~reformation.sim.simulate`), each episode's
    perturbations drawn first from its own stream."""
    gens = episode_streams(seed, ids)
    N, M = scenario.agents.count, len(scenario.obstacles)
    base = np.asarray(scenario.agents.positions, float)
    # each stream's draws in one call: the positions (N, 2), then per obstacle its position
    # and its velocity (2 each); ``normal(0, std)`` is ``0 + std z`` of the standard normal
    # ``z`` that ``standard_normal`` draws in the same order, so these are its numbers
    z = np.stack([g.standard_normal(2 * N + 4 * M) for g in gens]) if gens else np.zeros((0, 2 * N + 4 * M))
    B = len(gens)
    positions = base + (0.0 + randomization.position_std * z[:, :2 * N]).reshape(B, N, 2)
    specs = []
    for m, o in enumerate(scenario.obstacles):
        spec = o.track()
        at = 2 * N + 4 * m
        dp = 0.0 + randomization.obstacle_position_std * z[:, at:at + 2]
        dv = 0.0 + randomization.obstacle_velocity_std * z[:, at + 2:at + 4]
        if spec["kind"] in ("static", "linear", "circular"):   # waypoint paths are not perturbed
            key = "center" if spec["kind"] == "circular" else "origin"
            spec[key] = np.asarray(spec[key], float) + dp
        if spec["kind"] == "linear":
            spec["velocity"] = np.asarray(spec["velocity"], float) + dv
        specs.append(spec)
    return gens, positions, specs
