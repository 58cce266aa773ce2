"""Walls: the agents' clearance to the walls and their contacts.

* ``min_wall_clearance``: the smallest signed distance from an agent to a wall's surface
  over the run (negative: an agent inside a wall, by its depth; ``None``: no walls);
* ``wall_collisions``: (agent, wall) contacts, signed distance ``< collision_radius`` of
  the wall, counted at onset as ``collisions`` (a contact lasting many frames once).

Every frame counts (instants, the final one included). The distances are those of
:mod:`reformation.core.walls` (dense, or through the segment index for many agents and
segments: the same numbers); only the pairs within ``max(largest collision radius,
smallest clearance so far)`` are looked at after the first frame, which finds each agent's
nearest wall exactly.
"""

from __future__ import annotations

import numpy as np

from reformation.core.walls import INDEX_MIN_PAIRS, nearest_wall, wall_pairs
from reformation.metrics.base import Metric, nan_if_not_finite

__all__ = ["WallProximity"]


class WallProximity(Metric):
    name = "walls"
    nullable = frozenset({"min_wall_clearance"})

    def init(self, context):
        B = context.batch
        self.context = context
        self.walls = context.walls if context.walls is not None and context.walls.count else None
        self.min_clearance = np.full(B, np.inf)
        self.collisions = np.zeros(B, np.int64)
        self.contact_keys = np.zeros(0, np.int64)          # (episode * N + agent) * W + wall, sorted
        self.first = True

    def update(self, frame):
        walls = self.walls
        if walls is None:
            return
        B, N = frame.positions.shape[:2]
        W = walls.count
        flat = frame.positions.reshape(B * N, 2)
        if self.first:
            if len(flat) * walls.n_segments >= INDEX_MIN_PAIRS:
                # an upper bound on each episode's smallest clearance (its agents' nearest pieces of
                # wall): the pairs within it, looked at below, hold the exact minimum
                bound = walls._index.nearest_bound(flat).reshape(B, N).min(axis=1)
                self.min_clearance = np.minimum(self.min_clearance, bound + 1e-9 * (1.0 + bound))
            else:                      # each agent's nearest wall, exactly
                near, _ = nearest_wall(flat, walls)
                self.min_clearance = np.minimum(self.min_clearance, near.reshape(B, N).min(axis=1))
            self.first = False
        reach = max(float(walls.collision_radius.max()), float(self.min_clearance.max()))
        pairs = wall_pairs(flat, walls, reach)
        episode = pairs.point // N
        np.minimum.at(self.min_clearance, episode, pairs.signed)
        hit = pairs.signed < walls.collision_radius[pairs.wall]
        keys = (pairs.point.astype(np.int64) * W + pairs.wall)[hit]          # sorted: pairs by (point, wall)
        if len(keys):
            onset = ~np.isin(keys, self.contact_keys, assume_unique=True)
            self.collisions += np.bincount(keys[onset] // (N * W), minlength=B)
        self.contact_keys = keys

    def finalize(self):
        B = len(self.collisions)
        clearance = nan_if_not_finite(self.min_clearance) if self.walls is not None else np.full(B, np.nan)
        return {"min_wall_clearance": clearance, "wall_collisions": self.collisions}, {}
