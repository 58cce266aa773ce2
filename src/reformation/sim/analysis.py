"""What a run is measured against: the predictions and checks printed beside its metrics.

* ``gain_dt``: ``formation.gain * simulation.dt``, against the step bounds;
* ``predicted_resilience``: the arcs A may lose while the leader still reaches everyone
  (Theorem 2, :func:`reformation.topology.resilience.fixed_root_resilience`), and
  ``outage_exceeded_resilience``: whether the run lost more at once after settling;
* ``step_bound_gershgorin``, ``step_bound_spectral``: the sufficient and the exact bound on
  ``gain * dt`` (``None`` where unbounded);
* with intruders: :func:`intruder_effect`, the deviation they cause.

Up to ``DENSE_CHECK_MAX_AGENTS`` agents Theorem 2 is the dense max-flow computation and the
spectral bound a dense eigen-solve; above, the resilience comes from the merged-source
flows of :mod:`reformation.topology.flows` (exact, certificate checked) and the spectral
bound from a sparse Lanczos solve for a symmetric graph (``None`` for a directed one, whose
Gershgorin bound is reported).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reformation.config.scenario import Scenario
from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS
from reformation.sim.model import build_model, initial_state
from reformation.sim.rollout import rollout
from reformation.sim.trajectory import TrajectoryRecorder
from reformation.topology.resilience import fixed_root_resilience, step_bound_gershgorin, step_bound_spectral

__all__ = ["run_analysis", "intruder_effect"]


def _finite(x: float):
    return None if x == float("inf") else float(x)


def run_analysis(scenario: Scenario, metrics: dict) -> dict:
    """The predictions for ``scenario`` and how the run's ``metrics`` (one episode) compare."""
    s = scenario
    out = {"gain_dt": s.formation.gain * s.simulation.dt, "predicted_resilience": None}
    if len(s.agents.leaders) > 1:
        out.update(_formations_theorem2(s, metrics))
    elif s.agents.count <= DENSE_CHECK_MAX_AGENTS:     # max-flow per agent and a dense eigen-solve
        A, root = s.adjacency_matrix(), s.agents.leader_index
        predicted = fixed_root_resilience(A, root)
        out.update({"predicted_resilience": predicted,
                    "outage_exceeded_resilience": metrics["max_simultaneous_outage"] > predicted,
                    "step_bound_gershgorin": _finite(step_bound_gershgorin(A)),
                    "step_bound_spectral": _finite(step_bound_spectral(A, root))})
    else:
        out.update(_sparse_theorem2(s, metrics))
    if s.intruders:
        out.update(intruder_effect(s))
    return out


def _formations_theorem2(s: Scenario, metrics: dict) -> dict:
    """Theorem 2 and the step bounds of several formations, each on its leader's component
    (``formations``: one entry each, :func:`reformation.topology.formations.component_reports`);
    the run's ``predicted_resilience`` is the smallest (any that many arc losses at once
    leave every leader reaching its formation), the step bounds the smallest too."""
    from reformation.topology.formations import component_reports

    rows = [{k: v for k, v in r.items() if not k.startswith("_")} for r in component_reports(s, metrics)]
    known = [r["predicted_resilience"] for r in rows if r["predicted_resilience"] is not None]
    predicted = min(known) if known else None

    def smallest(key):
        values = [r[key] for r in rows if r[key] is not None]
        return min(values) if values else None

    out = {"predicted_resilience": predicted, "formations": rows,
           "step_bound_gershgorin": smallest("step_bound_gershgorin"),
           "step_bound_spectral": smallest("step_bound_spectral")}
    if predicted is not None:
        out["outage_exceeded_resilience"] = any(r.get("outage_exceeded_resilience", False) for r in rows)
    return out


def _sparse_theorem2(s: Scenario, metrics: dict) -> dict:
    """Theorem 2 and the step bounds of a swarm, on its arc list."""
    from reformation.topology.flows import SparseDigraph, rooted_connectivity, sparse_step_bound, verify_certificate

    g = SparseDigraph.from_entries(s.agents.count, s.formation.arc_array())
    root = s.agents.leader_index
    result = rooted_connectivity(g, root)
    if not verify_certificate(g, root, result):          # pragma: no cover - the search guarantees it
        raise RuntimeError("the resilience certificate does not check; this is a bug")
    predicted = result.k - 1
    bound, kind = sparse_step_bound(g, root)
    d_max = int(g.in_degree().max()) if g.n else 0
    return {"predicted_resilience": predicted,
            "outage_exceeded_resilience": metrics["max_simultaneous_outage"] > predicted,
            "step_bound_gershgorin": None if d_max == 0 else 1.0 / d_max,
            "step_bound_spectral": _finite(bound) if kind == "spectral" else None}


def _recorded_positions(scenario: Scenario) -> np.ndarray:
    """``(T, N, 2)``: the recorded positions of a single run of ``scenario``."""
    model = build_model(scenario)
    s = model.scenario
    recorder = TrajectoryRecorder(model, every=s.simulation.record_every, steps=s.simulation.steps)
    rollout(model, initial_state(model), np.random.default_rng(s.simulation.seed), observers=[recorder])
    return recorder.finalize().positions[:, 0]


def intruder_effect(scenario: Scenario) -> dict:
    """Deviation of each agent from the same run without the intruders.

    Returns ``intruder_deviation_max`` and ``intruder_deviation_final`` (lists over agents,
    m) and ``bit_identical`` (every recorded position equal).
    """
    with_them = _recorded_positions(scenario)
    without = _recorded_positions(dataclasses.replace(scenario, intruders=()))
    dev = np.linalg.norm(with_them - without, axis=-1)
    return {
        "intruder_deviation_max": [float(x) for x in dev.max(axis=0)],
        "intruder_deviation_final": [float(x) for x in dev[-1]],
        "bit_identical": bool(np.array_equal(with_them, without)),
    }
