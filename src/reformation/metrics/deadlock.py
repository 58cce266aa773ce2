"""``deadlocked_agents``: agents that make no progress toward their reference for a stated
time while away from it.

Each agent's *reference* is its place in the formation the leader's reference carries,
``r_i(t) = p_ref(t) + Delta_i - Delta_leader`` (the leader's is ``p_ref(t)`` itself), and
``d_i(k) = |p_i(k) - r_i(t_k)|`` its distance from it at frame ``k``. With ``D`` =
``metrics.deadlock_distance``, ``delta`` = ``metrics.deadlock_progress`` and
``W = ceil(deadlock_time / dt)`` steps, an agent is *away* at frame ``k`` when ``d_i(k) > D``.
While away it keeps the start of its current *stall*: the frame ``s``, its place ``p_i(s)``
and ``peak``, its largest distance from the reference since then:

* at the first away frame (after a frame near the reference, or at ``k = 0``), a stall
  starts: ``s = k``, ``peak = d_i(k)``;
* a new stall starts, the same way, at every frame where the agent *progresses*,
  ``d_i(k) < peak - delta`` (``delta`` closer than the farthest it has been since the stall
  began), or *moves on*, ``|p_i(k) - p_i(s)| > D``; at any other frame
  ``peak = max(peak, d_i(k))``;
* it is **deadlocked** at frame ``k`` when it is away and ``k - s >= W``: for ``W dt >=
  deadlock_time`` it has stayed farther than ``D`` from its reference, within ``D`` of one
  place, without coming ``delta`` closer.

So an agent held still (or shuffling in place) away from a fixed reference, or left behind
by a moving one, is deadlocked after ``deadlock_time``; one pushed off its way and coming
back is not, unless it is held off for that long; one that closes in steadily progresses
every ``delta``; one that lags a moving reference keeps moving on. ``deadlocked_agents``
counts, per episode, the agents deadlocked at some frame of the run (every frame counts,
the final one included); one that is stuck for a while and then gets through counts too.
Frames built without a reference (``MetricFrame.reference = None``, by hand) use the
formation error ``e_i`` as ``d_i``.
"""

from __future__ import annotations

import math

import numpy as np

from reformation.core.geometry import norm2
from reformation.metrics.base import Metric

__all__ = ["Deadlock", "deadlock_window"]


def deadlock_window(deadlock_time: float, dt: float) -> int:
    """``W = ceil(deadlock_time / dt)`` steps (a time a whole multiple of ``dt`` up to rounding is that many)."""
    return max(int(math.ceil(deadlock_time / dt - 1e-9)), 1)


class Deadlock(Metric):
    name = "deadlock"

    def init(self, context):
        B, N = context.batch, context.n_agents
        self.window = deadlock_window(context.deadlock_time, context.dt)
        self.distance, self.progress = context.deadlock_distance, context.deadlock_progress
        self.peak = np.full((B, N), np.nan)         # NaN: near the reference, no stall
        self.since = np.zeros((B, N), np.int64)
        self.place = np.zeros((B, N, 2))             # p_i(s), where the stall began
        self.deadlocked = np.zeros((B, N), bool)
        self.k = 0

    def update(self, frame):
        p = frame.positions
        d = frame.error if frame.reference is None else norm2(p - frame.reference)
        away = d > self.distance
        fresh = away & (np.isnan(self.peak) | (d < self.peak - self.progress)
                        | (norm2(p - self.place) > self.distance))           # a stall begins
        self.peak = np.where(fresh, d, np.where(away, np.fmax(self.peak, d), np.nan))
        self.since = np.where(fresh, self.k, self.since)
        self.place = np.where(fresh[..., None], p, self.place)
        self.deadlocked |= away & (self.k - self.since >= self.window)
        self.k += 1

    def finalize(self):
        return {"deadlocked_agents": self.deadlocked.sum(axis=1).astype(np.int64)}, {}
