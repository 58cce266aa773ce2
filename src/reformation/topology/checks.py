"""The checks on a scenario's formation graph that need graph algorithms.

:func:`reformation.config.scenario.validate` checks fields only (shapes, ranges, a square 0/1
adjacency, arcs within 1..N). What needs an algorithm is here, run once per model by
:func:`reformation.sim.model.build_model`:

* the leader reaches every agent along arcs of A (eq. (2) cannot bring an unreached agent
  into formation);
* the explicit Euler step of eq. (2) is stable, ``gain * dt`` below the bound: exact (the
  spectral bound of the grounded Laplacian, :func:`reformation.topology.resilience.step_bound_spectral`)
  up to :data:`~reformation.core.sizes.DENSE_CHECK_MAX_AGENTS` agents, Gershgorin's
  sufficient ``1 / max in-degree`` above, on the arc list (no ``N x N`` matrix). Refused
  unless ``simulation.allow_unstable``.

Each failure is an :class:`~reformation.config.validation.InputError`, one line naming the
field, the constraint and the value.
"""

from __future__ import annotations

import numpy as np

from reformation.config.scenario import Scenario
from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS
from reformation.config.validation import InputError

__all__ = ["check_formation"]


def check_formation(s: Scenario) -> dict:
    """Check the formation graph of the validated scenario ``s``; return what was computed.

    Returns
    -------
    dict
        ``step_bound``: the bound on ``gain * dt`` (``inf`` when nothing limits it, e.g. one
        agent or no arcs); ``step_bound_kind``: ``"spectral"`` (exact: up to
        ``DENSE_CHECK_MAX_AGENTS`` agents, and above for a symmetric graph whose step
        Gershgorin's bound does not already prove stable) or ``"gershgorin"`` (sufficient:
        above, when ``gain * dt < 1 / max in-degree``, or for a directed graph).

    Raises
    ------
    InputError
        The leader does not reach every agent; or ``gain * dt`` is not below the bound and
        ``simulation.allow_unstable`` is false.
    """
    if len(s.agents.leaders) > 1:      # several formations: one component per leader
        from reformation.topology.formations import check_formations

        return check_formations(s)
    if s.agents.count > DENSE_CHECK_MAX_AGENTS:
        return _check_sparse(s)
    from reformation.topology.resilience import (
        min_arc_cut,
        reaches_all,
        step_bound_spectral,
    )

    A, root = s.adjacency_matrix(), s.agents.leader_index
    if not reaches_all(A, root):
        missing = [a + 1 for a in min_arc_cut(A, root).cut_off]
        raise InputError(
            f"{s.formation.field_name} must let the leader (agent {root + 1}) reach every agent along arcs of A; "
            f"got no path to agents {missing}")
    h = s.formation.gain * s.simulation.dt
    bound = step_bound_spectral(A, root)
    if not h < bound and not s.simulation.allow_unstable:
        raise InputError(
            f"formation.gain * simulation.dt must be < {bound:.6g} (exact spectral bound of the grounded "
            f"Laplacian of A) for a stable Euler step; got {s.formation.gain} * {s.simulation.dt} = {h:.6g} "
            f"(set simulation.allow_unstable = true to run it anyway)")
    return {"step_bound": float(bound), "step_bound_kind": "spectral"}


def _check_sparse(s: Scenario) -> dict:
    """The checks for a large swarm, on the arc list: reachability by breadth-first search,
    and, unless Gershgorin's sufficient bound below already holds (then nothing more is
    computed: the exact bound can only be larger), the step bound of
    :func:`reformation.topology.flows.sparse_step_bound`: exact
    (``2 / lambda_max``, a sparse Lanczos solve) for a symmetric graph, Gershgorin's
    sufficient ``gain * dt < 1 / d_max`` (``d_max`` the largest in-degree) for a directed one:
    every eigenvalue of the Laplacian lies in a disc of centre and radius ``d_i``, which
    ``1 - h lambda`` maps inside the unit disc, touching it only at ``lambda = 0`` when
    ``h d_i < 1``; the exact bound can be larger."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    n, root = s.agents.count, s.agents.leader_index
    arcs = s.formation.arc_array()
    g = csr_matrix((np.ones(len(arcs), np.int8), (arcs[:, 1], arcs[:, 0])), shape=(n, n))   # sender -> receiver
    reached = np.zeros(n, bool)
    reached[breadth_first_order(g, root, directed=True, return_predecessors=False)] = True
    if not reached.all():
        missing = (np.flatnonzero(~reached)[:10] + 1).tolist()
        raise InputError(
            f"{s.formation.field_name} must let the leader (agent {root + 1}) reach every agent along arcs of A; "
            f"got no path to {int((~reached).sum())} agents, first {missing}")
    h = s.formation.gain * s.simulation.dt
    from reformation.topology.flows import SparseDigraph, sparse_step_bound

    d_max = int(np.bincount(arcs[:, 0], minlength=n).max()) if len(arcs) else 0
    if d_max > 0 and h < 1.0 / d_max:
        # Gershgorin's sufficient bound already proves the step stable: the exact bound (a
        # Lanczos solve, minutes at 100,000 agents) could only be larger, so it is not computed
        return {"step_bound": 1.0 / d_max, "step_bound_kind": "gershgorin"}
    bound, kind = sparse_step_bound(SparseDigraph.from_entries(n, arcs), root)
    if not h < bound and not s.simulation.allow_unstable:
        what = ("exact spectral bound 2 / lambda_max, sparse Lanczos solve" if kind == "spectral" else
                f"Gershgorin bound 1 / max in-degree, used for a directed graph above {DENSE_CHECK_MAX_AGENTS} agents")
        raise InputError(
            f"formation.gain * simulation.dt must be < {bound:.6g} ({what}) for a stable Euler step; got "
            f"{s.formation.gain} * {s.simulation.dt} = {h:.6g} (set simulation.allow_unstable = true to run it anyway)")
    return {"step_bound": float(bound), "step_bound_kind": kind}
