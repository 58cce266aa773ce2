"""Whether and when the formation came back.

* ``formation_restored``: final max error ``<= restore_tolerance`` and no arc down at the end;
* ``recovery_time``: from the first arc break after settling (``link_events.first_break``) to
  the moment every arc of A was up again for good (``None``: nothing broke, or an arc is
  down at the end);
* ``restore_time``: the time after which the max error stayed ``<= restore_tolerance``
  (``None``: not within at the end).
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric

__all__ = ["Recovery"]


class Recovery(Metric):
    name = "recovery"
    requires = ("settling", "link_events")
    nullable = frozenset({"recovery_time", "restore_time"})

    def init(self, context):
        B = context.batch
        self.settling, self.links = self.upstream["settling"], self.upstream["link_events"]
        self.tol = context.restore_tolerance
        self.within_since = np.full(B, np.nan)
        self.all_up_since = np.full(B, np.nan)

    def update(self, frame):
        t, s = frame.t, self.settling
        within = s.emax <= self.tol
        self.within_since = np.where(within, np.where(np.isnan(self.within_since), t, self.within_since), np.nan)
        self.all_up_since = np.where(s.all_up, np.where(np.isnan(self.all_up_since), t, self.all_up_since), np.nan)

    def finalize(self):
        B = len(self.within_since)
        s = self.settling
        final = s.emax if s.emax is not None else np.zeros(B)
        none_down = s.all_up if s.all_up is not None else np.ones(B, bool)
        first = self.links.first_break
        recovery = np.where(~np.isnan(first) & none_down, self.all_up_since - first, np.nan)
        return {
            "formation_restored": (final <= self.tol) & none_down,
            "recovery_time": recovery,
            "restore_time": self.within_since.copy(),
        }, {}
