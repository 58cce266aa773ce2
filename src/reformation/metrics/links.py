"""Link events: arcs of A going down (break) and up (recovery), counted against the previous step.

A link (unordered pair) is down while any of its arcs is. Events at steps where the episode
had not settled as of the previous step (``settling.settled_before``) are the initial
transient, counted apart.

* ``links_broken``: distinct links broken after settling; ``links_recovered``: of those, the
  ones up at the end; ``link_break_events`` / ``arc_break_events``: break events after
  settling; ``transient_link_breaks``: link breaks before settling;
* ``links_down_at_end``, ``arcs_down_at_end``;
* ``max_simultaneous_outage`` / ``max_simultaneous_link_outage``: most arcs / links down at
  once after settling (steps whose episode had settled as of the previous step);
* per link (``link_events/...``, ``(B, L)``): ``breaks``, ``arc_breaks``, ``arc_recoveries``,
  ``transient_breaks``, ``down_at_end``.

Exposes ``first_break`` (B,): the time of the first arc break after settling (NaN if none),
read by ``recovery``.
"""

from __future__ import annotations

import numpy as np

from reformation.core.links import links_down
from reformation.metrics.base import Metric

__all__ = ["LinkEvents"]


class LinkEvents(Metric):
    name = "link_events"
    requires = ("settling",)

    def init(self, context):
        B, E, L = context.batch, context.n_arcs, context.n_links
        self.settling = self.upstream["settling"]
        self.link_of_arc, self.n_links = context.link_of_arc, L
        self.breaks = np.zeros((B, E), int)
        self.recoveries = np.zeros((B, E), int)
        self.link_breaks = np.zeros((B, L), int)
        self.link_transient_breaks = np.zeros((B, L), int)
        self.max_outage = np.zeros(B, int)
        self.max_link_outage = np.zeros(B, int)
        self.first_break = np.full(B, np.nan)
        self.prev_up = None
        self.prev_link_down = np.zeros((B, L), bool)

    def update(self, frame):
        up, t = frame.up, frame.t
        settled_before = self.settling.settled_before
        link_down = links_down(up, self.link_of_arc, self.n_links)
        if self.prev_up is not None:
            rows = np.flatnonzero((self.prev_up != up).any(axis=1))     # link events are rare: only
            if rows.size:                                                # the episodes that have one
                prev, now = self.prev_up[rows], up[rows]
                broke, came = prev & ~now, ~prev & now
                lbroke = ~self.prev_link_down[rows] & link_down[rows]
                post = settled_before[rows, None]
                self.breaks[rows] += broke & post
                self.recoveries[rows] += came & post
                self.link_breaks[rows] += lbroke & post
                self.link_transient_breaks[rows] += lbroke & ~post
                first = settled_before[rows] & broke.any(axis=1) & np.isnan(self.first_break[rows])
                self.first_break[rows] = np.where(first, t, self.first_break[rows])
        outage = (~up).sum(axis=1)
        self.max_outage = np.where(settled_before, np.maximum(self.max_outage, outage), self.max_outage)
        self.max_link_outage = np.where(settled_before, np.maximum(self.max_link_outage, link_down.sum(axis=1)),
                                        self.max_link_outage)
        self.prev_up, self.prev_link_down = up, link_down

    def finalize(self):
        B, L = self.link_breaks.shape
        down = self.prev_link_down
        arcs_down = (~self.prev_up).sum(axis=1) if self.prev_up is not None else np.zeros(B, int)
        broken = self.link_breaks > 0
        rows = {
            "links_broken": broken.sum(axis=1),
            "link_break_events": self.link_breaks.sum(axis=1),
            "arc_break_events": self.breaks.sum(axis=1),
            "links_recovered": (broken & ~down).sum(axis=1),
            "transient_link_breaks": self.link_transient_breaks.sum(axis=1),
            "links_down_at_end": down.sum(axis=1),
            "arcs_down_at_end": arcs_down,
            "max_simultaneous_outage": self.max_outage,
            "max_simultaneous_link_outage": self.max_link_outage,
        }
        arrays = {
            "link_events/breaks": self.link_breaks,
            "link_events/arc_breaks": _per_link(self.breaks, self.link_of_arc, L),
            "link_events/arc_recoveries": _per_link(self.recoveries, self.link_of_arc, L),
            "link_events/transient_breaks": self.link_transient_breaks,
            "link_events/down_at_end": down,
        }
        return rows, arrays


def _per_link(per_arc: np.ndarray, link_of_arc: np.ndarray, n_links: int) -> np.ndarray:
    """``(B, L)`` sums of the arcs' counts ``(B, E)`` per link (exact integer sums)."""
    out = np.zeros((per_arc.shape[0], n_links), per_arc.dtype)
    np.add.at(out.T, link_of_arc, per_arc.T)
    return out
