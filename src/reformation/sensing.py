"""Obstacle sensing: detection radius, sampling period and the velocity estimate of eq. (3).

Each agent scans every ``t_s`` seconds and sees the obstacles within the detection
radius ``R``. An obstacle's velocity is the finite difference of two consecutive
samples taken while it was in range, ``V_o(t2) = (P_o(t2) - P_o(t1)) / t_s`` (eq. 3).
Until two such samples exist the agent does not avoid that obstacle (NOTES.md).
A sample may be missed (a sensor fault): the pair's state is then left as it was.
Between samples the agent predicts the obstacle's position with the estimated velocity.
``oracle`` mode gives the true position and velocity of every obstacle in range.

State shapes (``B`` batch, ``N`` agents, ``M`` obstacles):

============  =============  ================================================
field         shape          meaning
============  =============  ================================================
sample_pos    (B, N, M, 2)   last sampled obstacle position (with noise)
sample_time   (B, N, M)      time of the pair's last sample
velocity      (B, N, M, 2)   velocity estimate, eq. (3)
count         (B, N, M) int  consecutive in-range samples, capped at 2
============  =============  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reformation.geometry import norm2

__all__ = ["SensingState", "Perception", "init_sensing", "sample", "perceive", "oracle"]


@dataclass(frozen=True)
class SensingState:
    sample_pos: np.ndarray
    sample_time: np.ndarray
    velocity: np.ndarray
    count: np.ndarray


@dataclass(frozen=True)
class Perception:
    """What each agent believes about each obstacle at the current step.

    ``position`` and ``velocity`` are ``(B, N, M, 2)``; ``known`` ``(B, N, M)`` is true where
    the obstacle is detected and its velocity is available.
    """

    position: np.ndarray
    velocity: np.ndarray
    known: np.ndarray


def init_sensing(batch: int, n_agents: int, n_obstacles: int) -> SensingState:
    shape = (batch, n_agents, n_obstacles)
    return SensingState(
        sample_pos=np.zeros(shape + (2,)),
        sample_time=np.zeros(shape),
        velocity=np.zeros(shape + (2,)),
        count=np.zeros(shape, dtype=np.int8),
    )


def _draws(rng, method: str, counts: np.ndarray, tail: tuple, **kw) -> np.ndarray:
    """``counts[b]`` draws of shape ``tail`` for each episode ``b``, concatenated in episode
    order: from each episode's own stream under :class:`reformation.episodes.EpisodeStreams`,
    else from ``rng`` in one call (the same numbers as one call per episode in turn)."""
    if hasattr(rng, "ragged"):
        return rng.ragged(method, counts, tail, **kw)
    return getattr(rng, method)(size=(int(counts.sum()), *tail), **kw)


def _measure(obstacle_pos, episode, obstacle, noise_std, rng, missed_probability, batch):
    """Measured positions ``(P, 2)`` and the missed mask ``(P,)`` of the in-range pairs, in
    (episode, agent, obstacle) order. Noise and misses are drawn for in-range pairs only, so
    the dense and the pair path draw the same numbers."""
    measured = obstacle_pos[episode, obstacle]
    counts = np.bincount(episode, minlength=batch)
    if noise_std > 0:
        measured = measured + _draws(rng, "normal", counts, (2,), loc=0.0, scale=noise_std)
    if missed_probability > 0:
        missed = _draws(rng, "random", counts, ()) < missed_probability
    else:
        missed = np.zeros(len(episode), bool)
    return measured, missed


def sample(
    state: SensingState,
    agent_pos: np.ndarray,
    obstacle_pos: np.ndarray,
    t: float,
    *,
    detection_radius: float,
    noise_std: float,
    rng: np.random.Generator | None,
    missed_probability: float = 0.0,
) -> SensingState:
    """One sampling instant: measure the obstacles in range and update eq. (3)."""
    in_range = norm2(obstacle_pos[:, None] - agent_pos[:, :, None]) <= detection_radius
    e, _, m = np.nonzero(in_range)
    values, missed_pairs = _measure(obstacle_pos, e, m, noise_std, rng, missed_probability, in_range.shape[0])
    measured = np.zeros(state.sample_pos.shape)
    measured[in_range] = values
    missed = np.zeros(in_range.shape, bool)
    missed[in_range] = missed_pairs
    seen = in_range & ~missed
    elapsed = t - state.sample_time
    have_prev = (state.count >= 1) & seen & (elapsed > 0)
    fresh = np.divide(measured - state.sample_pos, elapsed[..., None], out=np.zeros(measured.shape),
                      where=have_prev[..., None])                            # eq. (3)
    velocity = np.where(have_prev[..., None], fresh, state.velocity)
    count = np.where(seen, np.minimum(state.count + 1, 2), np.where(in_range & missed, state.count, 0)).astype(np.int8)
    sample_pos = np.where(seen[..., None], measured, state.sample_pos)
    sample_time = np.where(seen, t, state.sample_time)
    return SensingState(sample_pos=sample_pos, sample_time=sample_time, velocity=velocity, count=count)


def perceive(state: SensingState, t: float) -> Perception:
    """Estimated obstacles between samples: last sample advanced by the velocity estimate."""
    known = state.count >= 2
    position = state.sample_pos + state.velocity * (t - state.sample_time)[..., None]
    return Perception(position=position, velocity=state.velocity, known=known)


def oracle(agent_pos: np.ndarray, obstacle_pos: np.ndarray, obstacle_vel: np.ndarray, *, detection_radius: float) -> Perception:
    """True positions and velocities of the obstacles within the detection radius."""
    shape = (agent_pos.shape[0], agent_pos.shape[1], obstacle_pos.shape[1], 2)
    position = np.broadcast_to(obstacle_pos[:, None], shape)
    known = norm2(position - agent_pos[:, :, None]) <= detection_radius
    return Perception(position=position, velocity=np.broadcast_to(obstacle_vel[:, None], shape), known=known)
