"""The simulation: a model built once from a scenario, a pure step, and one rollout loop.

* :mod:`reformation.sim.model`: :class:`Model`, :class:`SimState`, :func:`build_model`, :func:`initial_state`;
* :mod:`reformation.sim.step`: :func:`step`, composed of named stages, and :class:`StepInfo`;
* :mod:`reformation.sim.rollout`: :func:`rollout`, the only time loop, feeding observers;
* :mod:`reformation.sim.simulate`: :func:`simulate` and :class:`SimulationResult`;
* :mod:`reformation.sim.trajectory`: :class:`Trajectory`, the recorded run and its file schema;
* :mod:`reformation.sim.analysis`: the predictions a run is measured against (Theorem 2,
  step bounds, intruders).
"""

from reformation.sim.model import Model, SimState, build_model, initial_state
from reformation.sim.rollout import rollout
from reformation.sim.simulate import SimulationResult, simulate
from reformation.sim.step import StepInfo, step
from reformation.sim.trajectory import Trajectory

__all__ = ["Model", "SimState", "StepInfo", "SimulationResult", "Trajectory", "build_model", "initial_state", "step",
           "rollout", "simulate"]
