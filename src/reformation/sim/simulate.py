"""``simulate``: a scenario's rollout with its metrics and, if asked, its trajectory."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from reformation.config.scenario import Scenario
from reformation.metrics import EpisodeTable
from reformation.sim.analysis import run_analysis
from reformation.sim.model import Model, build_model, initial_state
from reformation.sim.rollout import MetricsObserver, rollout
from reformation.sim.trajectory import Trajectory, TrajectoryRecorder

__all__ = ["SimulationResult", "simulate"]


@dataclass
class SimulationResult:
    """Metrics (one dict per episode), the :class:`Trajectory` if recorded, and the model.

    ``table`` is the same metrics as an :class:`~reformation.metrics.EpisodeTable`: one flat
    row of scalars per episode, the same columns for every episode (``table.rows``, a dict of
    ``(B,)`` arrays: ``pandas.DataFrame(result.table.rows)``), with per-agent and per-link
    arrays beside it (``table.arrays``). ``analysis`` holds what ``reformation run`` prints beside the metrics: the resilience
    Theorem 2 predicts, the step bounds, and the intruders' effect (computed on first use).
    """

    scenario: Scenario
    episode_metrics: list
    trajectory: Trajectory | dict = field(default_factory=dict)
    model: Model | None = None
    table: EpisodeTable | None = None

    @property
    def metrics(self) -> dict:
        """Metrics of the first (for a single run, the only) episode."""
        return self.episode_metrics[0]

    @cached_property
    def analysis(self) -> dict:
        """:func:`reformation.sim.analysis.run_analysis` of this run's scenario and metrics."""
        return run_analysis(self.scenario, self.metrics)


def simulate(scenario: Scenario, *, batch: int = 1, initial_positions: np.ndarray | None = None,
             record: bool = True, progress: bool = False, rng=None,
             obstacle_specs: list | None = None, metrics=None, observers=()) -> SimulationResult:
    """Run ``scenario`` for ``simulation.duration`` and return metrics and trajectory.

    ``record=False`` keeps only the online metrics (memory independent of run length).
    ``rng`` (default: ``numpy.random.default_rng(simulation.seed)``) supplies every draw
    made during the run; :func:`reformation.studies.episodes.simulate_episodes` passes one
    stream per episode. ``obstacle_specs``: see :func:`~reformation.sim.model.build_model`.
    ``metrics``: the metric classes or names to compute (default: the registered set);
    ``observers``: more rollout observers (``update(k, state, info, error)``), called after
    the metrics and the recorder.

    Examples
    --------
    >>> import reformation as rf
    >>> result = rf.simulate(rf.load_scenario("paper-linear"), record=False)
    >>> result.metrics["collisions"], result.metrics["formation_restored"]
    (0, True)
    """
    model = build_model(scenario, batch if initial_positions is None else initial_positions.shape[0],
                        obstacle_specs=obstacle_specs)
    s = model.scenario
    if rng is None:
        rng = np.random.default_rng(s.simulation.seed)
    state = initial_state(model, initial_positions)
    observer = MetricsObserver(model, state.positions.shape[0], metrics=metrics)
    recorder = None
    if record:
        recorder = TrajectoryRecorder(model, every=s.simulation.record_every, steps=s.simulation.steps)
    rollout(model, state, rng, observers=[o for o in (observer, recorder, *observers) if o is not None],
            progress=progress, label=s.name)
    table = observer.finalize()
    return SimulationResult(scenario=s, episode_metrics=table.to_dicts(model.link_pairs),
                            trajectory=recorder.finalize() if recorder else {}, model=model, table=table)
