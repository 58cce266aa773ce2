"""Communication loss, counted apart from range breaks.

* ``packets_lost``: arc-steps in range whose message was lost;
* ``packet_loss_rate``: their share of the arc-steps in range with a transmitting sender (0
  if there were none);
* ``max_simultaneous_loss``: most arcs in range but without a message at once (lost, or
  silent sender).

Frames without ``lost`` (no communication model) count nothing.
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric

__all__ = ["CommunicationLoss"]


class CommunicationLoss(Metric):
    name = "communication"

    def init(self, context):
        B = context.batch
        self.lost = np.zeros(B, int)
        self.sent = np.zeros(B, int)
        self.max_loss = np.zeros(B, int)

    def update(self, frame):
        lost = frame.lost
        if lost is not None:
            silent = frame.silent
            self.lost += lost.sum(axis=1)
            self.sent += (frame.up & ~silent).sum(axis=1)
            self.max_loss = np.maximum(self.max_loss, (lost | silent).sum(axis=1))

    def finalize(self):
        rate = np.divide(self.lost, self.sent, out=np.zeros(len(self.lost)), where=self.sent > 0)
        return {"packets_lost": self.lost, "packet_loss_rate": rate, "max_simultaneous_loss": self.max_loss}, {}
