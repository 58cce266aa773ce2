"""reformation: formation control with moving-obstacle avoidance and topology recovery.

The curated API, ``import reformation as rf``:

* :func:`load_scenario`: a built-in scenario by name, or a TOML file, with overrides;
* :func:`simulate`: one run (or a batch) of a scenario: metrics, :class:`Trajectory`, and the
  ``analysis`` that ``reformation run`` prints (predicted resilience, step bounds, intruders);
* :func:`simulate_episodes`: randomised episodes of a scenario in one batch;
* :func:`analyze_topology`: Theorem 2 for a scenario or a graph;
* :func:`register_law`, :func:`register_metric`, :func:`register_dynamics`: plug-ins
  (``docs/extending.md``), and their ``unregister_*``;
* :class:`Trajectory`: the recorded run, ``save`` / ``load``;
* :class:`InputError`: every error about bad input.

Examples
--------
>>> import reformation as rf
>>> s = rf.load_scenario("paper-linear", {"simulation.duration": 5.0})
>>> result = rf.simulate(s)
>>> result.trajectory.positions.shape          # (T, B, N, 2)
(101, 1, 5, 2)
>>> result.analysis["predicted_resilience"]
1
"""

from reformation.avoidance import register as register_law
from reformation.avoidance import unregister as unregister_law
from reformation.config.scenario import Scenario, load_scenario
from reformation.config.validation import InputError
from reformation.dynamics import register_dynamics, unregister_dynamics
from reformation.metrics import register_metric, unregister_metric
from reformation.sim import SimulationResult, Trajectory, build_model, simulate
from reformation.studies.episodes import Randomization, simulate_episodes
from reformation.topology.report import analyze_topology

__version__ = "0.1.0"

__all__ = [
    "load_scenario", "simulate", "simulate_episodes", "analyze_topology", "register_law", "register_metric",
    "register_dynamics", "unregister_law", "unregister_metric", "unregister_dynamics", "Trajectory", "Scenario", "SimulationResult", "Randomization", "InputError",
    "build_model", "__version__",
]
