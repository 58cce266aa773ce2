"""Links admitted outside A (open trust).

* ``extra_links``: distinct arcs (receiver, sender) ever admitted that are not in A, agents
  and intruders alike: arcs of the link model outside A that were up (none under the
  whitelist rule), plus the pairs of ``frame.admitted_extra``;
* ``intruder_links``: those whose sender is an intruder (sender index ``>= N``).
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import Metric

__all__ = ["ExtraLinks"]


class ExtraLinks(Metric):
    name = "admission"

    def init(self, context):
        B, N, E, arcs = context.batch, context.n_agents, context.n_arcs, context.arcs
        # arcs of the link model that A does not contain (the check is on the arcs themselves,
        # so its cost is linear in the number of links)
        self.outside_A = (context.adjacency[arcs[:, 0], arcs[:, 1]] == 0
                          if E and context.adjacency is not None else np.zeros(E, bool))
        self.any_outside = bool(self.outside_A.any())
        self.extra = np.zeros((B, E), bool)
        self.admitted = np.zeros(0, np.int64)  # (episode, receiver, sender) ever admitted outside A
        self.n_agents, self.n_senders = N, N + context.n_intruders

    def update(self, frame):
        a = frame.admitted_extra
        if a is not None:
            keys = (a.episode * self.n_agents + a.i) * self.n_senders + a.j
            self.admitted = np.union1d(self.admitted, keys)
        if self.any_outside:
            self.extra |= frame.up & self.outside_A[None]

    def finalize(self):
        B = self.extra.shape[0]
        episode_of = self.admitted // (self.n_agents * self.n_senders)
        extra_episode = np.bincount(episode_of, minlength=B)
        intruder_episode = np.bincount(episode_of[self.admitted % self.n_senders >= self.n_agents], minlength=B)
        return {"extra_links": self.extra.sum(axis=1) + extra_episode, "intruder_links": intruder_episode}, {}
