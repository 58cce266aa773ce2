"""``infeasible_steps``: per agent, steps where the law reported no safe command (the barrier
QP or the ORCA LP infeasible); never silently dropped. Over the steps the run takes (frames
``k < steps``; the final frame's command is never applied)."""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric

__all__ = ["InfeasibleSteps"]


class InfeasibleSteps(Metric):
    name = "infeasible"

    def init(self, context):
        self.steps = np.zeros((context.batch, context.n_agents), int)
        self.pending = None

    def update(self, frame):
        if self.pending is not None:
            self.steps += self.pending
        self.pending = frame.infeasible

    def finalize(self):
        return {}, {"infeasible_steps": self.steps}
