"""Per formation, where there are several (several leaders, docs/scenario.md "Several
formations"); nothing for one formation.

For formation ``k`` (numbered from 1, in the order of ``agents.leader``), over its own agents
(the error of each measured from its own leader) and its own arcs of A, the same definitions
as the whole run's (:mod:`reformation.metrics.formation_error`, :mod:`~reformation.metrics.links`,
:mod:`~reformation.metrics.recovery`):

* ``settle_time_formation_k``: the first ``t`` with its max error ``<= settle_tolerance`` and
  every one of its arcs up;
* ``peak_formation_error_after_settle_formation_k``, ``final_formation_error_formation_k``;
* ``max_simultaneous_outage_formation_k``: most of its arcs down at once after it settled
  (compared with its Theorem 2 resilience in the run's analysis);
* ``formation_restored_formation_k``: final max error ``<= restore_tolerance`` and none of
  its arcs down at the end; ``restore_time_formation_k``: the time after which its max
  error stayed within; ``recovery_time_formation_k``: from its first arc break after it
  settled to every one of its arcs up again for good.

The run's own columns (``settle_time``, ``formation_restored``, ...) are over every agent
and arc: all formations together.
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric, nan_if_not_finite

__all__ = ["Formations"]

_FIELDS = ("settle_time", "peak_formation_error_after_settle", "final_formation_error",
           "max_simultaneous_outage", "formation_restored", "restore_time", "recovery_time")
_NULLABLE = ("settle_time", "restore_time", "recovery_time")


class Formations(Metric):
    name = "formations"
    nullable = frozenset()          # per run: the nullable columns of its formations (set by init)

    def init(self, context):
        self.context = context
        f = context.formation_of
        self.n = 0 if f is None else int(np.max(f)) + 1
        if not self.n:
            return
        B, K = context.batch, self.n
        self.nullable = frozenset(f"{n}_formation_{k + 1}" for n in _NULLABLE for k in range(K))
        f = np.asarray(f)
        self.agent_in = f[None, :] == np.arange(K)[:, None]                       # (K, N)
        self.arc_in = f[context.arcs[:, 0]][None, :] == np.arange(K)[:, None]     # (K, E): receivers' formation
        self.settle_tol, self.restore_tol = context.settle_tolerance, context.restore_tolerance
        self.settle_time = np.full((B, K), np.nan)
        self.settled = np.zeros((B, K), bool)
        self.peak_after = np.zeros((B, K))
        self.max_outage = np.zeros((B, K), int)
        self.first_break = np.full((B, K), np.nan)
        self.within_since = np.full((B, K), np.nan)
        self.all_up_since = np.full((B, K), np.nan)
        self.emax = np.zeros((B, K))
        self.all_up = np.ones((B, K), bool)
        self.prev_up = None

    def update(self, frame):
        if not self.n:
            return
        t = frame.t
        emax = np.where(self.agent_in[None], frame.error[:, None, :], -np.inf).max(axis=2)    # (B, K)
        down = (~frame.up)[:, None, :] & self.arc_in[None]                                   # (B, K, E)
        all_up = ~down.any(axis=2)
        before = self.settled
        self.peak_after = np.where(before, np.maximum(self.peak_after, emax), self.peak_after)
        self.max_outage = np.where(before, np.maximum(self.max_outage, down.sum(axis=2)), self.max_outage)
        if self.prev_up is not None:
            broke = (self.prev_up & ~frame.up)[:, None, :] & self.arc_in[None]
            first = before & broke.any(axis=2) & np.isnan(self.first_break)
            self.first_break = np.where(first, t, self.first_break)
        newly = ~before & (emax <= self.settle_tol) & all_up
        self.settle_time = np.where(newly, t, self.settle_time)
        self.settled = before | newly
        within = emax <= self.restore_tol
        self.within_since = np.where(within, np.where(np.isnan(self.within_since), t, self.within_since), np.nan)
        self.all_up_since = np.where(all_up, np.where(np.isnan(self.all_up_since), t, self.all_up_since), np.nan)
        self.emax, self.all_up, self.prev_up = emax, all_up, frame.up

    def finalize(self):
        if not self.n:
            return {}, {}
        recovery = np.where(~np.isnan(self.first_break) & self.all_up, self.all_up_since - self.first_break, np.nan)
        values = {"settle_time": nan_if_not_finite(self.settle_time), "peak_formation_error_after_settle": self.peak_after,
                  "final_formation_error": self.emax, "max_simultaneous_outage": self.max_outage,
                  "formation_restored": (self.emax <= self.restore_tol) & self.all_up,
                  "restore_time": self.within_since, "recovery_time": recovery}
        return {f"{name}_formation_{k + 1}": np.ascontiguousarray(values[name][:, k])
                for k in range(self.n) for name in _FIELDS}, {}
