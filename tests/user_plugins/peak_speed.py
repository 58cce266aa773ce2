"""``peak_speed``: the highest speed any agent reaches in an episode, and each agent's own.

Outputs (``finalize``):

* row ``peak_speed`` ``(B,)``: ``max over steps and agents of |v_i|``, m/s;
* array ``peak_speed_per_agent`` ``(B, N)``: ``max over steps of |v_i|`` per agent, m/s.

``v_i`` is ``MetricFrame.velocity``: the velocity the agents moved with over the step
(after the dynamics: a speed limit shows here).
"""

from __future__ import annotations

import numpy as np

from reformation.metrics import Metric

__all__ = ["PeakSpeed"]


class PeakSpeed(Metric):
    """Peak agent speed per episode (module docstring)."""

    name = "peak_speed"
    keys = ("peak_speed", "peak_speed_per_agent")      # their order in result.metrics

    def init(self, context):
        self.peak = np.zeros((context.batch, context.n_agents))            # (B, N)

    def update(self, frame):
        v = frame.velocity                                                 # (B, N, 2)
        np.maximum(self.peak, np.hypot(v[..., 0], v[..., 1]), out=self.peak)

    def finalize(self):
        return {"peak_speed": self.peak.max(axis=1)}, {"peak_speed_per_agent": self.peak.copy()}
