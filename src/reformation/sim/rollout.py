"""The rollout: the only time loop, over :func:`reformation.sim.step.step`, feeding observers.

Observers see every step: the metrics (:mod:`reformation.metrics`) and, when recording,
the :class:`~reformation.sim.trajectory.TrajectoryRecorder`. Each has ``update(k, state,
info, error)`` and ``finalize()``; :func:`rollout` takes any number of them.
:func:`reformation.sim.simulate.simulate` is the rollout of a scenario with both.
"""

from __future__ import annotations

import numpy as np

from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS
from reformation.core.formation import formation_error
from reformation.core.tracks import evaluate
from reformation.metrics import EpisodeTable, MetricContext, MetricFrame, Metrics
from reformation.sim.model import Model
from reformation.sim.step import step

__all__ = ["rollout", "MetricsObserver", "metric_context", "references"]


def metric_context(model: Model, batch: int) -> MetricContext:
    """The fixed things the metrics of ``batch`` episodes of ``model`` need; a law without a
    protection radius counts time within ``sensing.detection_radius``."""
    s = model.scenario
    n = s.agents.count
    law = model.law
    return MetricContext(
        batch=batch, n_agents=n, arcs=model.arcs, link_of_arc=model.link_of_arc,
        n_links=len(model.link_pairs), dt=model.dt,
        obstacle_radius=np.asarray([o.collision_radius for o in s.obstacles], float),
        agent_radius=s.agents.collision_radius,
        protection_radius=law.protection_radius if law.protection_radius is not None else s.sensing.detection_radius,
        settle_tolerance=s.metrics.settle_tolerance, restore_tolerance=s.metrics.restore_tolerance,
        search=s.simulation.neighbor_search, n_intruders=model.intruders.count,
        adjacency=s.adjacency_matrix() if n <= DENSE_CHECK_MAX_AGENTS else None, link_pairs=model.link_pairs,
        walls=model.walls if model.walls else None, deadlock_time=s.metrics.deadlock_time,
        deadlock_distance=s.metrics.deadlock_distance, deadlock_progress=s.metrics.deadlock_progress,
        formation_of=model.formation_of)


def references(model: Model, t) -> np.ndarray:
    """Each agent's reference ``p_ref(t) + Delta_i - Delta_leader``: ``(1, N, 2)``, or ``(B, N, 2)``
    for per-episode times ``t`` (B,); the leader's is ``p_ref(t)``."""
    ref_pos, _ = evaluate(model.leader_track, t)                 # (1 or B, 1, 2); several formations: (1 or B, L, 2)
    if model.several:                                            # each agent's own leader's reference
        return ref_pos[:, model.formation_of] + (model.offsets - model.offsets[model.leader_of])[None]
    return ref_pos + (model.offsets - model.offsets[model.leader])[None]


class MetricsObserver:
    """The online metrics of every episode (:class:`reformation.metrics.Metrics`) as a rollout
    observer; ``metrics``: the metric classes or names (default: the registered set)."""

    def __init__(self, model: Model, batch: int, *, metrics=None):
        self.context = metric_context(model, batch)
        self.metrics = Metrics(self.context, metrics)
        self.model = model

    def update(self, k, state, info, error) -> None:
        self.metrics.update(MetricFrame(
            t=info.t, positions=state.positions, obstacles=info.obstacle_pos, up=info.up, u_obs=info.u_obs,
            velocity=info.velocity, error=error, lost=info.lost, silent=info.silent,
            admitted_extra=info.admitted_extra, infeasible=info.infeasible, reference=references(self.model, info.t)))

    def finalize(self) -> EpisodeTable:
        m = self.model
        return self.metrics.finalize(m.scenario.simulation.steps * m.dt)


def rollout(model: Model, state, rng, *, observers=(), progress: bool = False, label: str = "") -> None:
    """Step ``model`` from ``state`` for ``simulation.duration``, feeding every observer
    ``update(k, state, info, error)`` with the state before step ``k`` and what it computed."""
    steps = model.scenario.simulation.steps
    iterator = range(steps + 1)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=label, unit="step", leave=False, mininterval=0.5)
    for k in iterator:
        nxt, info = step(state, model, rng)
        error = formation_error(state.positions, model.offsets, model.leader_of)
        for obs in observers:
            obs.update(k, state, info, error)
        if k < steps:
            state = nxt
