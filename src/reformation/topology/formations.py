"""Several formations: one per leader (``agents.leader = [1, 6]`` with one ``[[leader]]``
table each, docs/scenario.md "Several formations").

The formation graph A then has one component per leader: the agents each leader reaches
along arcs of A. Every agent must be reached by exactly one leader (a leader reaching
another leader, or a follower reached from two, would mix two references in eq. (2); a
follower reached by none could never come into formation), so there are no arcs between
components and eq. (2) runs in each on its own. Each component is a formation of the
paper's kind, with its own reference motion (eq. (10)), formation error (measured from its
own leader), Theorem 2 resilience and step bound; agents of other formations are, to each
agent, moving obstacles (:func:`reformation.sim.step.sensing_stage`).
"""

from __future__ import annotations

import numpy as np

from reformation.config.validation import InputError

__all__ = ["formation_of", "components", "check_formations", "component_reports"]


def formation_of(n: int, arcs: np.ndarray, leaders, *, field: str = "formation.adjacency") -> np.ndarray:
    """``(N,)`` int: the formation (the index into ``leaders``) of every agent, the leader
    that reaches it along the arcs ``(E, 2)`` of ``(receiver, sender)``, 0-based. ``leaders``
    0-based. An :class:`InputError` naming ``field`` when an agent is reached by no leader or
    by two."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    arcs = np.asarray(arcs, np.int64).reshape(-1, 2)
    g = csr_matrix((np.ones(len(arcs), np.int8), (arcs[:, 1], arcs[:, 0])), shape=(n, n))   # sender -> receiver
    out = np.full(n, -1, np.int64)
    for k, root in enumerate(leaders):
        reached = breadth_first_order(g, int(root), directed=True, return_predecessors=False)
        clash = reached[out[reached] >= 0]
        if clash.size:
            a = int(clash[0])
            raise InputError(f"{field} must keep the formations apart (each agent reached from one leader "
                             f"only); got agent {a + 1} reached from leaders {int(leaders[out[a]]) + 1} and "
                             f"{int(root) + 1}")
        out[reached] = k
    if (out < 0).any():
        missing = (np.flatnonzero(out < 0) + 1).tolist()
        shown = missing[:10] + (["..."] if len(missing) > 10 else [])
        raise InputError(f"{field} must let a leader (agents {', '.join(str(int(r) + 1) for r in leaders)}) reach "
                         f"every agent along arcs of A; got no path from any leader to agents {shown}")
    return out


def components(s) -> list[tuple[int, np.ndarray]]:
    """``[(leader, agents), ...]`` of scenario ``s``, 0-based, one per leader, in order;
    each ``agents`` ascending (the leader among them)."""
    leaders = s.agents.leader_indices
    of = formation_of(s.agents.count, s.formation.arc_array(), leaders, field=s.formation.field_name)
    return [(int(r), np.flatnonzero(of == k)) for k, r in enumerate(leaders)]


def _sub_arcs(arcs: np.ndarray, agents: np.ndarray) -> np.ndarray:
    """The arcs among ``agents``, renumbered ``0..len(agents) - 1`` (their ascending order)."""
    local = np.full(int(max(arcs.max(initial=0), agents.max(initial=0))) + 1, -1, np.int64)
    local[agents] = np.arange(len(agents))
    a = local[arcs]
    return a[(a >= 0).all(axis=1)].reshape(-1, 2)


def component_reports(s, metrics: dict | None = None) -> list[dict]:
    """Per formation of ``s``: its leader and agents (numbered from 1), Theorem 2 (the arcs
    of its component it may lose with its leader still reaching all of it,
    :func:`reformation.topology.resilience.fixed_root_resilience` on its sub-graph) and its
    step bounds; with ``metrics`` (one episode's), whether the run lost more of its arcs at
    once after settling than that (``max_simultaneous_outage_formation_k``)."""
    from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS
    from reformation.topology.flows import SparseDigraph, rooted_connectivity, sparse_step_bound
    from reformation.topology.resilience import fixed_root_resilience, step_bound_gershgorin, step_bound_spectral

    arcs = s.formation.arc_array()
    out = []
    for k, (root, agents) in enumerate(components(s)):
        sub = _sub_arcs(arcs, agents)
        r = int(np.searchsorted(agents, root))
        m = len(agents)
        if m <= DENSE_CHECK_MAX_AGENTS:
            A = np.zeros((m, m), np.int8)
            A[sub[:, 0], sub[:, 1]] = 1
            predicted = int(fixed_root_resilience(A, r)) if m > 1 else None
            gersh, spectral = step_bound_gershgorin(A), step_bound_spectral(A, r)
            kind = "spectral"
        else:
            g = SparseDigraph.from_entries(m, sub)
            predicted = rooted_connectivity(g, r).k - 1
            d_max = int(g.in_degree().max()) if g.n else 0
            gersh = np.inf if d_max == 0 else 1.0 / d_max
            spectral, kind = sparse_step_bound(g, r)
        row = {"formation": k + 1, "leader": root + 1, "agents": (agents + 1).tolist(), "arcs": int(len(sub)),
               "predicted_resilience": predicted,
               "step_bound_gershgorin": None if gersh == np.inf else float(gersh),
               "step_bound_spectral": None if spectral == np.inf or kind != "spectral" else float(spectral),
               "_step_bound": float(spectral), "_step_bound_kind": kind}
        if metrics is not None:
            outage = metrics.get(f"max_simultaneous_outage_formation_{k + 1}")
            if outage is not None and predicted is not None:
                row["max_simultaneous_outage"] = int(outage)
                row["outage_exceeded_resilience"] = bool(outage > predicted)
        out.append(row)
    return out


def check_formations(s) -> dict:
    """:func:`reformation.topology.checks.check_formation` for several leaders: every agent
    reached by exactly one leader (:func:`formation_of`), and ``gain * dt`` below the step
    bound of every component (the bound of the block-diagonal grounded Laplacian is the
    smallest of its blocks')."""
    rows = component_reports(s)
    k = int(np.argmin([r["_step_bound"] for r in rows]))
    bound, kind = rows[k]["_step_bound"], rows[k]["_step_bound_kind"]
    h = s.formation.gain * s.simulation.dt
    if not h < bound and not s.simulation.allow_unstable:
        what = ("exact spectral bound of the grounded Laplacian" if kind == "spectral" else
                "Gershgorin bound 1 / max in-degree")
        raise InputError(
            f"formation.gain * simulation.dt must be < {bound:.6g} ({what} of formation {k + 1}, leader agent "
            f"{rows[k]['leader']}) for a stable Euler step; got {s.formation.gain} * {s.simulation.dt} = {h:.6g} "
            f"(set simulation.allow_unstable = true to run it anyway)")
    return {"step_bound": float(bound), "step_bound_kind": kind}


def formation_graphs(s) -> list[tuple[int, np.ndarray, object]]:
    """``[(leader, agents, graph), ...]`` of scenario ``s``: each formation's component as a
    :class:`~reformation.topology.formats.Graph` of its own (agents renumbered ``1..m`` in
    ascending order, ``names`` the scenario's agent numbers), to report on with its leader as
    the root (``leader`` and ``agents`` 0-based)."""
    from reformation.config.graphs import Graph

    arcs = s.formation.arc_array()
    out = []
    for k, (root, agents) in enumerate(components(s)):
        g = Graph(len(agents), _sub_arcs(arcs, agents), label=f"{s.name} formation {k + 1}",
                  names=tuple(str(a + 1) for a in agents))
        out.append((root, agents, g))
    return out
