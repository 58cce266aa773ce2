"""Settling and the formation error statistics.

The formation error is ``e_i = |p_i - p_leader - Delta_i|``, ``emax = max_i e_i``.

* ``settling`` owns the settle time: the first ``t`` with ``emax <= settle_tolerance`` and every
  arc of A up (link events before it are the initial transient). Other observers read, during
  their own ``update`` of the same frame (they come after it), ``settled_before`` (B,) bool:
  settled as of the *previous* step, ``emax`` (B,) and ``all_up`` (B,) of this step.
* ``formation_error``: ``peak_formation_error``, the peak after settling (over the steps after
  the settle step), ``final_formation_error`` (``emax`` of the last step), and the time
  averages of ``emax`` and of the RMS over agents.
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric, nan_if_not_finite

__all__ = ["Settling", "FormationError"]


class Settling(Metric):
    name = "settling"
    nullable = frozenset({"settle_time"})

    def init(self, context):
        self.tol = context.settle_tolerance
        self.settle_time = np.full(context.batch, np.nan)
        self.settled = np.zeros(context.batch, bool)          # settled as of the last update
        self.settled_before = self.settled
        self.emax = self.all_up = None

    def update(self, frame):
        self.emax = emax = frame.error.max(axis=1)
        self.all_up = all_up = frame.up.all(axis=1)
        self.settled_before = before = self.settled              # not modified in place: a new array below
        newly = ~before & (emax <= self.tol) & all_up
        if newly.any():
            self.settle_time = np.where(newly, frame.t, self.settle_time)
            self.settled = before | newly

    def finalize(self):
        return {"settle_time": nan_if_not_finite(self.settle_time)}, {}


class FormationError(Metric):
    name = "formation_error"
    requires = ("settling",)

    def init(self, context):
        B = context.batch
        self.settling = self.upstream["settling"]
        self.peak = np.zeros(B)
        self.peak_after_settle = np.zeros(B)
        self.sum_max = np.zeros(B)
        self.sum_rms = np.zeros(B)
        self.steps = 0

    def update(self, frame):
        emax = self.settling.emax
        self.steps += 1
        self.peak = np.maximum(self.peak, emax)
        self.sum_max += emax
        self.sum_rms += np.sqrt((frame.error ** 2).mean(axis=1))
        before = self.settling.settled_before
        self.peak_after_settle = np.where(before, np.maximum(self.peak_after_settle, emax), self.peak_after_settle)

    def finalize(self):
        B = len(self.peak)
        final = self.settling.emax if self.settling.emax is not None else np.zeros(B)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_max, mean_rms = self.sum_max / self.steps, self.sum_rms / self.steps
        return {
            "peak_formation_error": self.peak,
            "peak_formation_error_after_settle": self.peak_after_settle,
            "final_formation_error": np.asarray(final, float),
            "mean_formation_error_max": mean_max,
            "mean_formation_error_rms": mean_rms,
        }, {}
