"""``simulate``: a scenario's rollout with its metrics and, if asked, its trajectory."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from reformation.config.scenario import Scenario
from reformation.metrics import EpisodeTable
from reformation.config.validation import InputError
from reformation.sim.analysis import run_analysis
from reformation.sim.compiled import simulate_compiled, why_not_compiled
from reformation.sim.model import Model, build_model, initial_state
from reformation.sim.rollout import MetricsObserver, rollout
from reformation.sim.trajectory import Trajectory, TrajectoryRecorder

__all__ = ["SimulationResult", "simulate", "engine_of"]


@dataclass
class SimulationResult:
    """Metrics (one dict per episode), the :class:`Trajectory` if recorded, and the model.

    ``table`` is the same metrics as an :class:`~reformation.metrics.EpisodeTable`: one flat
    row of scalars per episode, the same columns for every episode (``table.rows``, a dict of
    ``(B,)`` arrays: ``pandas.DataFrame(result.table.rows)``), with per-agent and per-link
    arrays beside it (``table.arrays``). ``analysis`` holds what ``reformation run`` prints beside the metrics: the resilience
    Theorem 2 predicts, the step bounds, and the intruders' effect (computed on first use).
    ``episode_metrics`` given as ``None`` is built from ``table`` on first use (a batch of
    10,000 episodes that only needs the table's columns does not build 10,000 dicts).
    ``engine`` says which engine ran (``simulation.backend``), ``engine_note`` why not the
    compiled one where it did not.
    """

    scenario: Scenario
    episode_metrics: list | None
    trajectory: Trajectory | dict = field(default_factory=dict)
    model: Model | None = None
    table: EpisodeTable | None = None
    engine: str = "numpy"                 # which engine ran: "numpy", "compiled" or "swarm" (simulation.backend)
    engine_note: str | None = None        # why the compiled engine did not run, where it did not

    def _get_episode_metrics(self) -> list:
        if self._episode_metrics is None and self.table is not None:
            self._episode_metrics = self.table.to_dicts()
        return self._episode_metrics

    def _set_episode_metrics(self, value) -> None:
        self._episode_metrics = value

    @property
    def metrics(self) -> dict:
        """Metrics of the first (for a single run, the only) episode."""
        return self.episode_metrics[0]

    @cached_property
    def analysis(self) -> dict:
        """:func:`reformation.sim.analysis.run_analysis` of this run's scenario and metrics."""
        return run_analysis(self.scenario, self.metrics)


# one dict per episode, built when first read (the dataclass's __init__ goes through the setter)
SimulationResult.episode_metrics = property(SimulationResult._get_episode_metrics,
                                            SimulationResult._set_episode_metrics)


def simulate(scenario: Scenario, *, batch: int = 1, initial_positions: np.ndarray | None = None,
             record: bool = True, progress: bool = False, rng=None,
             obstacle_specs: list | None = None, metrics=None, observers=(),
             threads: int | None = None) -> SimulationResult:
    """Run ``scenario`` for ``simulation.duration`` and return metrics and trajectory.

    ``record=False`` keeps only the online metrics (memory independent of run length).
    ``rng`` (default: ``numpy.random.default_rng(simulation.seed)``) supplies every draw
    made during the run; :func:`reformation.studies.episodes.simulate_episodes` passes one
    stream per episode. ``obstacle_specs``: see :func:`~reformation.sim.model.build_model`.
    ``metrics``: the metric classes or names to compute (default: the registered set);
    ``observers``: more rollout observers (``update(k, state, info, error)``), called after
    the metrics and the recorder. ``simulation.backend`` picks the engine
    (:mod:`reformation.sim.compiled`); ``threads``: the compiled engine's threads (default:
    the CPUs this process may use).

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
    B = state.positions.shape[0]
    backend = s.simulation.backend
    note = None
    if backend != "numpy":
        note = why_not_compiled(model, batch=B, record=record, rng=rng, metrics=metrics, observers=observers)
        if note is None:
            table = simulate_compiled(model, state, rng, threads=threads)
            return SimulationResult(scenario=s, episode_metrics=None, model=model,
                                    table=table, engine="compiled")
        from reformation.sim.compiled import MAX_AGENTS
        if s.agents.count > MAX_AGENTS:        # a large swarm: the swarm engine where it applies (sim/swarm.py)
            from reformation.sim.swarm import simulate_swarm, why_not_swarm
            swarm_note = why_not_swarm(model, record=record, metrics=metrics, observers=observers)
            if swarm_note is None:
                return SimulationResult(scenario=s, episode_metrics=None, model=model,
                                        table=simulate_swarm(model, state, threads=threads), engine="swarm", engine_note=note)
            note = f"{note}; the swarm engine: {swarm_note}"
        if backend == "compiled":
            raise InputError(f"simulation.backend = 'compiled' does not cover this run: {note}; "
                             f"use 'auto' (falls back to numpy) or 'numpy'")
    observer = MetricsObserver(model, B, metrics=metrics)
    recorder = None
    if record:
        recorder = TrajectoryRecorder(model, every=s.simulation.record_every, steps=s.simulation.steps)
    rollout(model, state, rng, observers=[o for o in (observer, recorder, *observers) if o is not None],
            progress=progress, label=s.name)
    table = observer.finalize()
    return SimulationResult(scenario=s, episode_metrics=None,
                            trajectory=recorder.finalize() if recorder else {}, model=model, table=table,
                            engine="numpy", engine_note=note)


def engine_of(scenario, batch: int, *, record: bool = False, own_streams: bool = True) -> tuple[str, str | None]:
    """``(engine, note)``: the engine :func:`simulate` runs ``batch`` episodes
    of ``scenario`` on (``own_streams``: one generator per episode, as
    :func:`~reformation.studies.episodes.simulate_episodes` gives: ``"compiled"``, ``"swarm"``
    or ``"numpy"``), and why not the compiled one (``None`` where it runs), as
    :func:`simulate` gives them in ``result.engine`` and ``result.engine_note``."""
    from reformation.sim.compiled import MAX_AGENTS
    from reformation.sim.swarm import why_not_swarm

    if scenario.simulation.backend == "numpy":
        return "numpy", None
    model = build_model(scenario, 1)

    class _Streams:
        generators = ()

    note = why_not_compiled(model, batch=batch, record=record, rng=_Streams() if own_streams else None)
    if note is None:
        return "compiled", None
    if scenario.agents.count > MAX_AGENTS:         # as simulate: a large swarm on the swarm engine where it applies
        swarm_note = why_not_swarm(model, record=record)
        if swarm_note is None:
            return "swarm", note
        note = f"{note}; the swarm engine: {swarm_note}"
    return "numpy", note
