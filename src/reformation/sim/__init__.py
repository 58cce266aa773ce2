"""The simulation: a model built once from a scenario, a pure step, and one rollout loop.

* :mod:`reformation.sim.model`: :class:`Model`, :class:`SimState`, :func:`build_model`, :func:`initial_state`;
* :mod:`reformation.sim.step`: :func:`step`, composed of named stages, and :class:`StepInfo`;
* :mod:`reformation.sim.rollout`: :func:`simulate`, the only time loop, and :class:`SimulationResult`.
"""

from reformation.sim.model import Model, SimState, build_model, initial_state
from reformation.sim.rollout import SimulationResult, simulate
from reformation.sim.step import StepInfo, step

__all__ = ["Model", "SimState", "StepInfo", "SimulationResult", "build_model", "initial_state", "step", "simulate"]
