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


def episode_starts(scenario: Scenario, ids, seed: int, randomization: Randomization = Randomization()):
    """The per-episode generators of episodes ``ids`` (``default_rng([seed, b])``), their
    randomized starting positions ``(B, N, 2)`` and obstacle specs (what
    :func:`simulate_episodes` passes to :func:`~reformation.sim.simulate`), each episode's
    perturbations drawn first from its own stream."""
    gens = [episode_stream(seed, b) for b in ids]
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
