"""The previous interface of the metrics, on top of the observers of :mod:`reformation.metrics.base`.

:class:`MetricsAccumulator` keeps its keyword constructor, ``update(t, positions, ...)`` and
``finalize(t_end, link_pairs) -> list[dict]`` (one JSON-ready dict per episode, the format
of ``metrics.json``); it builds a :class:`~reformation.metrics.base.MetricContext`, wraps each
step in a :class:`~reformation.metrics.base.MetricFrame` and runs the registered metrics
(or ``metrics=[...]``) through :class:`~reformation.metrics.base.Metrics`.

The definitions of the metrics are in the observers' modules: ``proximity`` (clearance,
contacts, protection time), ``effort``, ``formation_error`` (settling and the error
statistics), ``links`` (link events, outages), ``admission`` (links outside A),
``communication`` (packet loss), ``infeasible``, ``recovery`` (restored, recovery and
restore times).
"""

from __future__ import annotations

import numpy as np

from reformation.metrics.base import EpisodeTable, MetricContext, MetricFrame, Metrics

__all__ = ["MetricsAccumulator"]


class MetricsAccumulator:
    """Online metrics for ``B`` episodes; ``update`` once per step, ``finalize`` at the end."""

    def __init__(self, *, batch, n_agents, arcs, adjacency, link_of_arc, n_links, dt,
                 obstacle_radius, agent_radius, protection_radius, settle_tolerance, restore_tolerance,
                 search="auto", n_intruders=0, metrics=None):
        self.context = MetricContext(
            batch=batch, n_agents=n_agents, arcs=arcs, link_of_arc=link_of_arc, n_links=n_links, dt=dt,
            obstacle_radius=np.asarray(obstacle_radius, float), agent_radius=agent_radius,
            protection_radius=protection_radius, settle_tolerance=settle_tolerance,
            restore_tolerance=restore_tolerance, search=search, n_intruders=n_intruders, adjacency=adjacency)
        self.metrics = Metrics(self.context, metrics)
        self.table: EpisodeTable | None = None

    @property
    def settled(self) -> np.ndarray:
        return ~np.isnan(self.metrics["settling"].settle_time)

    def update(self, t, positions, obstacles, up, u_obs, velocity, error, *, lost=None, silent=None,
               admitted_extra=None, infeasible=None):
        """``positions`` (B,N,2), ``obstacles`` (B,M,2), ``up`` (B,E), ``u_obs``/``velocity``
        (B,N,2), ``error`` (B,N): the state at time ``t`` and the command applied from it;
        ``lost``/``silent`` (B,E) from communication and ``admitted_extra`` (pairs of episode,
        receiver, sender; senders ``>= N`` are intruders) from the open-trust admission."""
        self.metrics.update(MetricFrame(t, positions, obstacles, up, u_obs, velocity, error, lost, silent,
                                        admitted_extra, infeasible))

    def finalize(self, t_end, link_pairs) -> list[dict]:
        """One metrics dict per episode (plain Python types, JSON-ready); the table itself is
        kept as ``self.table``."""
        self.table = self.metrics.finalize(duration=t_end)
        return self.table.to_dicts(link_pairs)
