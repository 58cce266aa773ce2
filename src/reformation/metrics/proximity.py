"""Clearance, contacts and protection time: agent-obstacle and agent-agent distances.

One observer, because the three obstacle metrics share one distance computation per step
(the ``(B, N, M)`` array, or the neighbour list's nearest distances and contact pairs), and
the agent-agent pair distances serve both the separation and the contacts.

* ``min_clearance``: smallest agent-obstacle centre distance over the run (``None``: no
  obstacle); ``min_clearance_per_agent`` per agent; ``min_agent_separation``: smallest
  agent-agent distance (``None``: one agent).
* ``collisions``: (agent, obstacle) contacts ``d < collision radius``, counted at onset;
  ``collision_time``: time with at least one such contact (``dt`` per frame ``k < steps``: the
  interval ``[t_k, t_k+1)`` the run simulates from it; the final frame ends the run); ``agent_collisions`` likewise for
  pairs of agents closer than ``agents.collision_radius``.
* ``time_in_protection``: per agent, time with an obstacle at ``d <= protection radius`` (frames
  ``k < steps``, as ``collision_time``).

Each has a dense path and a pair path (KD-tree neighbour lists of
:mod:`reformation.core.spatial`), chosen by ``context.search``; both give the same numbers.
"""

from __future__ import annotations

import numpy as np

from reformation.core.geometry import norm2
from reformation.core.spatial import NearestList, SelfPairList, use_tree
from reformation.metrics.base import Metric, nan_if_not_finite

__all__ = ["Proximity"]


class Proximity(Metric):
    name = "proximity"
    keys = ("min_clearance", "min_clearance_per_agent", "min_agent_separation", "collisions",
            "collision_time", "agent_collisions", "time_in_protection")
    nullable = frozenset({"min_clearance", "min_clearance_per_agent", "min_agent_separation"})

    def init(self, context):
        B, N, M = context.batch, context.n_agents, context.n_obstacles
        self.context = context
        self.obstacle_radius = context.obstacle_radius
        self.hit_radius = context.obstacle_radius[None, None]
        self.max_radius = float(context.obstacle_radius.max()) if M else 0.0
        self.protection_radius, self.agent_radius = context.protection_radius, context.agent_radius
        self.min_clearance = np.full(B, np.inf)
        self.min_sep = np.full(B, np.inf)
        self.min_clearance_agent = np.full((B, N), np.inf)
        self.collisions = np.zeros(B, int)
        self.collision_steps = np.zeros(B, int)
        self.agent_collisions = np.zeros(B, int)
        self.protection_steps = np.zeros((B, N), int)
        self.pending = None                  # this frame's (in contact (B,), in protection (B, N)): counted
                                             # when the next frame comes, so the last frame is not
        self.in_collision = self.in_agent_collision = None          # dense: (B,N,M), (B,P) bool
        self.collision_keys = np.zeros(0, np.int64)                  # tree: (episode, agent, obstacle)
        self.agent_collision_keys = np.zeros(0, np.int64)            # tree: (episode, i, j), i < j
        self.tree_obstacles = use_tree(context.search, N, M)
        self.tree_agents = use_tree(context.search, N, N)
        self.pairs_iu = None if self.tree_agents else np.triu_indices(N, 1)
        self.nearest_list, self.pair_list = NearestList(skin=1.0), SelfPairList(skin=0.5)   # skins: measured

    def update(self, frame):
        positions, obstacles = frame.positions, frame.obstacles
        N = positions.shape[1]
        if self.pending is not None:         # the previous frame's interval [t_k-1, t_k) was simulated
            self.collision_steps += self.pending[0]
            self.protection_steps += self.pending[1]
            self.pending = None
        if obstacles.shape[1] and self.tree_obstacles:
            self._obstacles_tree(positions, obstacles)
        elif obstacles.shape[1]:
            d = norm2(positions[:, :, None] - obstacles[:, None])      # (B,N,M), once per step
            near = d.min(axis=2)                                       # (B,N)
            self.min_clearance_agent = np.minimum(self.min_clearance_agent, near)
            self.min_clearance = np.minimum(self.min_clearance, near.min(axis=1))
            hit = d < self.hit_radius
            onset = hit if self.in_collision is None else hit & ~self.in_collision
            self.collisions += onset.sum(axis=(1, 2))
            self.in_collision = hit
            self.pending = (hit.any(axis=(1, 2)), (d <= self.protection_radius).any(axis=2))
        if N > 1 and self.tree_agents:
            self._agents_tree(positions)
        elif N > 1:
            iu = self.pairs_iu
            x, y = positions[..., 0], positions[..., 1]            # gathers on 2-D arrays are faster
            dx, dy = x[:, iu[0]] - x[:, iu[1]], y[:, iu[0]] - y[:, iu[1]]
            pair = np.sqrt(dx * dx + dy * dy)                        # (B, N(N-1)/2)
            self.min_sep = np.minimum(self.min_sep, pair.min(axis=1))
            hit = pair < self.agent_radius
            onset = hit if self.in_agent_collision is None else hit & ~self.in_agent_collision
            self.agent_collisions += onset.sum(axis=1)
            self.in_agent_collision = hit

    def _obstacles_tree(self, positions, obstacles):
        """From each agent's nearest obstacle and the pairs within the largest collision
        radius, through a neighbour list (exact: the dense path's distances, see
        :class:`reformation.core.spatial.NearestList`)."""
        B, N, M = positions.shape[0], positions.shape[1], obstacles.shape[1]
        near, close = self.nearest_list.update(positions, obstacles, self.max_radius)
        self.min_clearance_agent = np.minimum(self.min_clearance_agent, near)
        self.min_clearance = np.minimum(self.min_clearance, near.min(axis=1))
        protected = near <= self.protection_radius
        hit = close.distance < self.obstacle_radius[close.j]
        keys = close.key(N, M)[hit]                                                # sorted
        _count_onsets(keys, self.collision_keys, self.collisions, N * M)
        self.pending = (np.bincount(close.episode[hit], minlength=B) > 0, protected)
        self.collision_keys = keys

    def _agents_tree(self, positions):
        """From the pairs within ``max(agent_radius, smallest separation so far)``: every pair
        that can lower the minimum or be in contact is among them (a neighbour list; the first
        step finds each agent's nearest neighbour with a KD-tree)."""
        B, N = positions.shape[:2]
        if not np.isfinite(self.min_sep).all():
            from scipy.spatial import cKDTree
            for b in range(B):
                _, j = cKDTree(positions[b]).query(positions[b], k=2)
                self.min_sep[b] = min(self.min_sep[b], norm2(positions[b, j[:, 1]] - positions[b]).min())
        pairs = self.pair_list.pairs(positions, max(self.agent_radius, float(self.min_sep.max())))
        if len(pairs):
            low = np.full(B, np.inf)
            np.minimum.at(low, pairs.episode, pairs.distance)
            self.min_sep = np.minimum(self.min_sep, low)
        hit = pairs.distance < self.agent_radius
        keys = pairs.key(N, N)[hit]
        _count_onsets(keys, self.agent_collision_keys, self.agent_collisions, N * N)
        self.agent_collision_keys = keys

    def finalize(self):
        rows = {
            "min_clearance": nan_if_not_finite(self.min_clearance),
            "min_agent_separation": nan_if_not_finite(self.min_sep),
            "collisions": self.collisions,
            "collision_time": self.collision_steps * self.context.dt,
            "agent_collisions": self.agent_collisions,
        }
        arrays = {
            "min_clearance_per_agent": nan_if_not_finite(self.min_clearance_agent),
            "time_in_protection": self.protection_steps * self.context.dt,
        }
        return rows, arrays


def _count_onsets(keys, previous, counter, per_episode):
    """Add to ``counter`` (B,) the contacts in ``keys`` that were not in ``previous``."""
    if len(keys):
        onset = ~np.isin(keys, previous, assume_unique=True)
        counter += np.bincount(keys[onset] // per_episode, minlength=len(counter))
