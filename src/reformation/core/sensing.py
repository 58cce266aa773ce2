"""Obstacle sensing: detection radius, sampling period and the velocity estimate of eq. (3).

Each agent scans every ``t_s`` seconds and sees the obstacles within the detection
radius ``R``. An obstacle's velocity is the finite difference of two consecutive
samples taken while it was in range, ``V_o(t2) = (P_o(t2) - P_o(t1)) / t_s`` (eq. 3).
Until two such samples exist the agent does not avoid that obstacle (docs/paper.md, eq. 3).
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

from reformation.core.geometry import norm2, sum_by_index

__all__ = ["SensingState", "Perception", "with_walls", "with_wall_pairs", "init_sensing", "sample", "perceive", "oracle",
           "PairSensingState", "PairPerception", "init_pair_sensing", "sample_pairs", "perceive_pairs", "oracle_pairs"]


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
    walls: int = 0                # the last ``walls`` slots are walls (their nearest points, at rest)

    def without_walls(self) -> "Perception":
        """The moving obstacles only (laws that treat walls by their segments)."""
        if not self.walls:
            return self
        M = self.known.shape[2] - self.walls
        return Perception(self.position[:, :, :M], self.velocity[:, :, :M], self.known[:, :, :M])


def with_wall_pairs(perception: "PairPerception", n_walls: int, episode: np.ndarray, agent: np.ndarray,
                    wall: np.ndarray, position: np.ndarray) -> "PairPerception":
    """:func:`with_walls` for a pair perception, from the (episode, agent, wall) pairs and
    their perceived points ``position`` ``(Q, 2)`` directly (no ``(B, N, W)`` array)."""
    B, N, M = perception.shape
    W = n_walls
    # both lists are sorted by (episode, agent, obstacle) and every wall index is past the
    # obstacles': merge them, each wall pair after its agent's obstacle pairs
    mine = perception.episode.astype(np.int64) * N + perception.agent
    theirs = np.asarray(episode, np.int64) * N + np.asarray(agent)
    at = np.searchsorted(mine, theirs, side="right") + np.arange(len(theirs))
    total = len(mine) + len(theirs)
    old = np.ones(total, bool)
    old[at] = False

    def merged(a, b, tail=()):
        out = np.empty((total, *tail), np.result_type(a, b))
        out[old], out[at] = a, b
        return out

    return PairPerception(shape=(B, N, M + W), episode=merged(perception.episode, episode),
                          agent=merged(perception.agent, agent), obstacle=merged(perception.obstacle, M + np.asarray(wall)),
                          position=merged(perception.position, position, (2,)),
                          velocity=merged(perception.velocity, np.zeros((len(theirs), 2)), (2,)),
                          walls=perception.walls + W)


def with_walls(perception, wall_position: np.ndarray, wall_known: np.ndarray):
    """``perception`` (dense or pairs) with the walls' perceived points appended after the
    obstacles, at zero velocity: ``wall_position`` ``(B, N, W, 2)``, ``wall_known`` ``(B, N, W)``
    (:func:`reformation.core.walls.wall_perception`)."""
    W = wall_known.shape[2]
    if isinstance(perception, PairPerception):
        B, N, M = perception.shape
        e, i, w = np.nonzero(wall_known)
        episode = np.concatenate([perception.episode, e])
        agent = np.concatenate([perception.agent, i])
        obstacle = np.concatenate([perception.obstacle, M + w])
        order = np.argsort((episode * N + agent) * (M + W) + obstacle, kind="stable")
        return PairPerception(shape=(B, N, M + W), episode=episode[order], agent=agent[order],
                              obstacle=obstacle[order],
                              position=np.concatenate([perception.position, wall_position[e, i, w]])[order],
                              velocity=np.concatenate([perception.velocity, np.zeros((len(e), 2))])[order],
                              walls=perception.walls + W)
    B, N = wall_known.shape[:2]
    position = np.concatenate([np.broadcast_to(perception.position, perception.known.shape + (2,)), wall_position], axis=2)
    velocity = np.concatenate([np.broadcast_to(perception.velocity, perception.known.shape + (2,)),
                               np.zeros(wall_position.shape)], axis=2)
    known = np.concatenate([perception.known, wall_known], axis=2)
    return Perception(position=position, velocity=velocity, known=known, walls=perception.walls + W)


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
    order: from each episode's own stream under :class:`reformation.studies.episodes.EpisodeStreams`,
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


def _times(t):
    """``t`` as it broadcasts against ``(B, N, M)``: a float, or ``(B,)`` per-episode times."""
    return t if np.ndim(t) == 0 else np.asarray(t, float)[:, None, None]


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
    t = _times(t)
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
    position = state.sample_pos + state.velocity * (_times(t) - state.sample_time)[..., None]
    return Perception(position=position, velocity=state.velocity, known=known)


def oracle(agent_pos: np.ndarray, obstacle_pos: np.ndarray, obstacle_vel: np.ndarray, *, detection_radius: float) -> Perception:
    """True positions and velocities of the obstacles within the detection radius."""
    shape = (agent_pos.shape[0], agent_pos.shape[1], obstacle_pos.shape[1], 2)
    position = np.broadcast_to(obstacle_pos[:, None], shape)
    known = norm2(position - agent_pos[:, :, None]) <= detection_radius
    return Perception(position=position, velocity=np.broadcast_to(obstacle_vel[:, None], shape), known=known)


# --- pair-keyed sensing for large swarms -----------------------------------------------
#
# The same model as above with state kept only for the (episode, agent, obstacle) pairs in
# range at the last sample, keyed by ``(episode * N + agent) * M + obstacle`` and sorted.
# A pair out of range has count 0 in the dense state, which is what leaving it out means, so
# both paths give the same perception (tests/test_sensing_pairs.py); the pairs come from the
# KD-tree search of :mod:`reformation.core.spatial`.


@dataclass(frozen=True)
class PairSensingState:
    """Sensing state of the pairs in range at the last sample, sorted by ``key``."""

    shape: tuple                  # (B, N, M)
    key: np.ndarray               # (P,) int64
    sample_pos: np.ndarray        # (P, 2)
    sample_time: np.ndarray       # (P,)
    velocity: np.ndarray          # (P, 2)
    count: np.ndarray             # (P,) int8


@dataclass(frozen=True)
class PairPerception:
    """The known (agent, obstacle) pairs: ``episode``, ``agent``, ``obstacle`` ``(P,)`` and the
    believed obstacle ``position`` and ``velocity`` ``(P, 2)``, sorted by (episode, agent,
    obstacle). ``shape`` is ``(B, N, M)``.

    Laws that define ``pair_push`` work on the pairs directly; :meth:`padded` gives the
    ``(B, N, K)`` :class:`Perception` (``K`` the most obstacles any agent knows) to the others.
    """

    shape: tuple
    episode: np.ndarray
    agent: np.ndarray
    obstacle: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    walls: int = 0                # obstacle indices from shape[2] - walls on are walls

    def without_walls(self) -> "PairPerception":
        """The moving obstacles' pairs only."""
        if not self.walls:
            return self
        B, N, MW = self.shape
        keep = self.obstacle < MW - self.walls
        return PairPerception(shape=(B, N, MW - self.walls), episode=self.episode[keep], agent=self.agent[keep],
                              obstacle=self.obstacle[keep], position=self.position[keep], velocity=self.velocity[keep])

    @property
    def flat_agent(self) -> np.ndarray:
        """``episode * N + agent``: the row of each pair in a ``(B * N, ...)`` agent array."""
        return self.episode * self.shape[1] + self.agent

    def gather(self, agent_values: np.ndarray) -> np.ndarray:
        """``agent_values`` ``(B, N, ...)`` at each pair's agent: ``(P, ...)``."""
        B, N = self.shape[:2]
        return agent_values.reshape(B * N, *agent_values.shape[2:])[self.flat_agent]

    def scatter_sum(self, values: np.ndarray) -> np.ndarray:
        """Per-agent sums ``(B, N, 2)`` of per-pair vectors ``values`` ``(P, 2)``, in pair order."""
        B, N = self.shape[:2]
        flat = self.flat_agent
        return sum_by_index(flat, values, B * N).reshape(B, N, 2)

    def dense(self) -> Perception:
        """The ``(B, N, M)`` :class:`Perception` (zeros where not known)."""
        B, N, M = self.shape
        pos, vel = np.zeros((B, N, M, 2)), np.zeros((B, N, M, 2))
        known = np.zeros((B, N, M), bool)
        pos[self.episode, self.agent, self.obstacle] = self.position
        vel[self.episode, self.agent, self.obstacle] = self.velocity
        known[self.episode, self.agent, self.obstacle] = True
        return Perception(position=pos, velocity=vel, known=known, walls=self.walls)

    def padded(self) -> Perception:
        """A ``(B, N, K)`` :class:`Perception`: each agent's known obstacles in obstacle order,
        padded with ``known = False``; ``K`` is the most any agent knows."""
        B, N, _ = self.shape
        flat = self.flat_agent
        counts = np.bincount(flat, minlength=B * N)
        K = int(counts.max()) if len(flat) else 0
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        slot = np.arange(len(flat)) - starts[flat]
        pos, vel = np.zeros((B * N, K, 2)), np.zeros((B * N, K, 2))
        known = np.zeros((B * N, K), bool)
        pos[flat, slot], vel[flat, slot], known[flat, slot] = self.position, self.velocity, True
        return Perception(position=pos.reshape(B, N, K, 2), velocity=vel.reshape(B, N, K, 2),
                          known=known.reshape(B, N, K))


def init_pair_sensing(batch: int, n_agents: int, n_obstacles: int) -> PairSensingState:
    z = np.zeros(0)
    return PairSensingState(shape=(batch, n_agents, n_obstacles), key=np.zeros(0, np.int64),
                            sample_pos=np.zeros((0, 2)), sample_time=z, velocity=np.zeros((0, 2)),
                            count=np.zeros(0, np.int8))


def _split_key(key: np.ndarray, shape: tuple):
    _, N, M = shape
    flat, obstacle = np.divmod(key, M)
    episode, agent = np.divmod(flat, N)
    return episode, agent, obstacle


def sample_pairs(state: PairSensingState, agent_pos: np.ndarray, obstacle_pos: np.ndarray, t: float, *,
                 detection_radius: float, noise_std: float, rng, missed_probability: float = 0.0,
                 search: str = "tree") -> PairSensingState:
    """:func:`sample` on the pairs in range (found by ``search``, see
    :func:`reformation.core.spatial.pairs_within`)."""
    from reformation.core.spatial import pairs_within

    B, N, M = state.shape
    pairs = pairs_within(agent_pos, obstacle_pos, detection_radius, mode=search)
    key = pairs.key(N, M)
    measured, missed = _measure(obstacle_pos, pairs.episode, pairs.j, noise_std, rng, missed_probability, B)
    seen = ~missed
    at = np.searchsorted(state.key, key)
    found = at < len(state.key)
    found[found] = state.key[at[found]] == key[found]
    src = np.where(found, at, 0)
    old_count = np.where(found, state.count[src] if len(state.key) else 0, 0)
    old_pos = np.where(found[:, None], state.sample_pos[src] if len(state.key) else 0.0, 0.0)
    old_time = np.where(found, state.sample_time[src] if len(state.key) else 0.0, 0.0)
    old_vel = np.where(found[:, None], state.velocity[src] if len(state.key) else 0.0, 0.0)
    elapsed = t - old_time
    have_prev = (old_count >= 1) & seen & (elapsed > 0)
    fresh = np.divide(measured - old_pos, elapsed[:, None], out=np.zeros(measured.shape),
                      where=have_prev[:, None])                              # eq. (3)
    return PairSensingState(
        shape=state.shape, key=key,
        sample_pos=np.where(seen[:, None], measured, old_pos),
        sample_time=np.where(seen, t, old_time),
        velocity=np.where(have_prev[:, None], fresh, old_vel),
        count=np.where(seen, np.minimum(old_count + 1, 2), old_count).astype(np.int8),
    )


def perceive_pairs(state: PairSensingState, t: float) -> PairPerception:
    """:func:`perceive` on the pairs: the known ones (two samples in a row)."""
    known = state.count >= 2
    key = state.key[known]
    e, i, m = _split_key(key, state.shape)
    position = state.sample_pos[known] + state.velocity[known] * (t - state.sample_time[known])[:, None]
    return PairPerception(shape=state.shape, episode=e, agent=i, obstacle=m, position=position,
                          velocity=state.velocity[known])


def oracle_pairs(agent_pos: np.ndarray, obstacle_pos: np.ndarray, obstacle_vel: np.ndarray, *,
                 detection_radius: float, search: str = "tree") -> PairPerception:
    """:func:`oracle` on the pairs within the detection radius."""
    from reformation.core.spatial import pairs_within

    pairs = pairs_within(agent_pos, obstacle_pos, detection_radius, mode=search)
    shape = (agent_pos.shape[0], agent_pos.shape[1], obstacle_pos.shape[1])
    return PairPerception(shape=shape, episode=pairs.episode, agent=pairs.i, obstacle=pairs.j,
                          position=obstacle_pos[pairs.episode, pairs.j],
                          velocity=obstacle_vel[pairs.episode, pairs.j])
