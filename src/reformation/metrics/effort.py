"""Avoidance effort and path length, per agent.

* ``avoidance_active_steps``: steps with a nonzero avoidance term ``|u_obs| > 0``;
* ``intervention_effort``: ``sum |u_obs| dt``; ``path_length``: ``sum |v| dt``.

Each over the steps the run takes, frames ``k < steps``: the final frame's command is never
applied (a frame's values are added when the next frame comes).
"""

from __future__ import annotations

import numpy as np

from reformation.core.geometry import norm2
from reformation.metrics.base import Metric

__all__ = ["Effort"]


class Effort(Metric):
    name = "effort"

    def init(self, context):
        B, N = context.batch, context.n_agents
        self.dt = context.dt
        self.avoid_steps = np.zeros((B, N), int)
        self.effort = np.zeros((B, N))
        self.path_length = np.zeros((B, N))
        self.pending = None                  # (|u_obs|, |v|) of the last frame, not yet applied

    def update(self, frame):
        if self.pending is not None:
            push, speed = self.pending
            self.avoid_steps += push > 0
            self.effort += push * self.dt
            self.path_length += speed * self.dt
        self.pending = (norm2(frame.u_obs), norm2(frame.velocity))

    def finalize(self):
        return {}, {"avoidance_active_steps": self.avoid_steps, "intervention_effort": self.effort,
                    "path_length": self.path_length}
