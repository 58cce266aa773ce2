"""Recorded runs for the metrics tests: the frames a rollout feeds the metrics, from
:func:`reformation.sim.step`, and the context of the run (as the rollout builds it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reformation.core.formation import formation_error
from reformation.metrics import MetricContext, MetricFrame
from reformation.sim import build_model, initial_state, step
from reformation.sim.rollout import metric_context


@dataclass
class Run:
    context: MetricContext
    frames: list
    link_pairs: np.ndarray
    t_end: float

    def reference_kwargs(self) -> dict:
        """The constructor arguments of the (reference) MetricsAccumulator for this run."""
        c = self.context
        return dict(batch=c.batch, n_agents=c.n_agents, arcs=c.arcs, adjacency=c.adjacency,
                    link_of_arc=c.link_of_arc, n_links=c.n_links, dt=c.dt, obstacle_radius=c.obstacle_radius,
                    agent_radius=c.agent_radius, protection_radius=c.protection_radius,
                    settle_tolerance=c.settle_tolerance, restore_tolerance=c.restore_tolerance,
                    search=c.search, n_intruders=c.n_intruders)


def record(scenario, *, batch: int = 1, position_std: float = 0.0, seed: int = 0) -> Run:
    """Step ``scenario`` for its duration with ``batch`` episodes (initial positions perturbed
    by ``position_std``), keeping every frame."""
    s = scenario
    start = np.asarray(s.agents.positions, float)[None].repeat(batch, 0)
    start = start + np.random.default_rng(seed).normal(0.0, position_std, start.shape)
    model = build_model(s, batch)
    state = initial_state(model, start)
    rng = np.random.default_rng(s.simulation.seed)
    B, N, _ = state.positions.shape
    context = metric_context(model, B)
    frames = []
    steps = s.simulation.steps
    for k in range(steps + 1):
        nxt, info = step(state, model, rng)
        error = formation_error(state.positions, model.offsets, model.leader)
        frames.append(MetricFrame(info.t, state.positions, info.obstacle_pos, info.up, info.u_obs, info.velocity,
                                  error, info.lost, info.silent, info.admitted_extra, info.infeasible))
        if k < steps:
            state = nxt
    return Run(context, frames, model.link_pairs, steps * model.dt)


def assert_identical(a, b, path: str = "") -> None:
    """``a`` and ``b`` equal bit for bit: same types, same keys in the same order, floats
    with the same bits (NaN and -0.0 included)."""
    assert type(a) is type(b), f"{path}: {type(a).__name__} != {type(b).__name__} ({a!r} vs {b!r})"
    if isinstance(a, dict):
        assert list(a) == list(b), f"{path}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_identical(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_identical(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert a.hex() == b.hex(), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"
