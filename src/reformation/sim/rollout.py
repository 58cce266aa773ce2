"""The rollout: the only time loop, over :func:`reformation.sim.step.step`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.config.scenario import DENSE_CHECK_MAX_AGENTS, Scenario
from reformation.core.formation import formation_error
from reformation.metrics import MetricsAccumulator
from reformation.sim.model import Model, build_model, initial_state
from reformation.sim.step import step

__all__ = ["SimulationResult", "simulate"]


@dataclass
class SimulationResult:
    """Metrics (one dict per episode) and, if recorded, the trajectory arrays."""

    scenario: Scenario
    episode_metrics: list
    trajectory: dict = field(default_factory=dict)
    model: Model | None = None

    @property
    def metrics(self) -> dict:
        """Metrics of the first (for a single run, the only) episode."""
        return self.episode_metrics[0]


def simulate(scenario: Scenario, *, batch: int = 1, initial_positions: np.ndarray | None = None,
             record: bool = True, progress: bool = False, rng=None,
             obstacle_specs: list | None = None) -> SimulationResult:
    """Run ``scenario`` for ``simulation.duration`` and return metrics and trajectory.

    ``record=False`` keeps only the online metrics (memory independent of run length).
    ``rng`` (default: ``numpy.random.default_rng(simulation.seed)``) supplies every draw
    made during the run; :func:`reformation.studies.episodes.simulate_episodes` passes one stream per
    episode. ``obstacle_specs``: see :func:`build_model`.
    """
    model = build_model(scenario, batch if initial_positions is None else initial_positions.shape[0],
                        obstacle_specs=obstacle_specs)
    s = model.scenario
    if rng is None:
        rng = np.random.default_rng(s.simulation.seed)
    state = initial_state(model, initial_positions)
    B, N, _ = state.positions.shape
    law = model.law
    acc = MetricsAccumulator(
        batch=B, n_agents=N, arcs=model.arcs, link_of_arc=model.link_of_arc,
        adjacency=s.adjacency_matrix() if N <= DENSE_CHECK_MAX_AGENTS else None,
        search=s.simulation.neighbor_search, n_intruders=model.intruders.count,
        n_links=len(model.link_pairs), dt=model.dt,
        obstacle_radius=[o.collision_radius for o in s.obstacles], agent_radius=s.agents.collision_radius,
        protection_radius=getattr(law, "protection_radius", s.sensing.detection_radius),
        settle_tolerance=s.metrics.settle_tolerance, restore_tolerance=s.metrics.restore_tolerance,
    )
    steps = s.simulation.steps
    every = s.simulation.record_every
    rec: dict[str, list] = {k: [] for k in ("t", "positions", "obstacles", "up", "u_obs", "error")}
    iterator = range(steps + 1)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=s.name, unit="step", leave=False, mininterval=0.5)
    for k in iterator:
        nxt, info = step(state, model, rng)
        error = formation_error(state.positions, model.offsets, model.leader)
        acc.update(info.t, state.positions, info.obstacle_pos, info.up, info.u_obs, info.velocity, error,
                   lost=info.lost, silent=info.silent, admitted_extra=info.admitted_extra,
                   infeasible=info.infeasible)
        if record and (k % every == 0 or k == steps):
            rec["t"].append(info.t)
            rec["positions"].append(state.positions)
            rec["obstacles"].append(info.obstacle_pos)
            rec["up"].append(info.up)
            rec["u_obs"].append(info.u_obs)
            rec["error"].append(error)
        if k < steps:
            state = nxt
    metrics = acc.finalize(steps * model.dt, model.link_pairs)
    trajectory = {}
    if record:
        trajectory = {k: np.asarray(v) for k, v in rec.items()}
        trajectory["arcs"] = model.arcs
        trajectory["offsets"] = model.offsets
        trajectory["leader"] = np.asarray(model.leader)
        trajectory["link_pairs"] = model.link_pairs
        trajectory["link_of_arc"] = model.link_of_arc
    return SimulationResult(scenario=s, episode_metrics=metrics, trajectory=trajectory, model=model)
