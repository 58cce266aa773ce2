"""Resilience report for the CLI: :func:`analyze` renumbered from 1, and its text form.

Agents are numbered from 1 in the report, as in the paper; each ``[i, j]`` pair of a
cut is the matrix entry ``a_ij`` (arc j -> i).
"""

from __future__ import annotations

import numpy as np

from reformation.topology.resilience import analyze, theorem2_verdict, validate_adjacency
from reformation.config.validation import InputError

__all__ = ["analyze_topology", "topology_report", "report_text"]


def analyze_topology(source, *, root: int | None = None) -> dict:
    """Theorem 2 for a scenario or a graph: the :func:`topology_report` of ``source``.

    Parameters
    ----------
    source : Scenario, array_like of shape (N, N), or networkx.DiGraph
        A scenario (its ``formation`` graph; the root defaults to its leader), an adjacency
        matrix with ``a_ij = 1`` when agent j sends to agent i, or a directed graph whose arc
        ``j -> i`` means j sends to i (nodes in sorted order are agents 1..N).
    root : int, optional
        The root, numbered from 1; default the scenario's leader, else 1.

    Examples
    --------
    A directed ring of three agents survives no arc deletion; with both directions it
    survives one.

    >>> import networkx as nx
    >>> analyze_topology(nx.DiGraph([(1, 2), (2, 3), (3, 1)]))["fixed_root_resilience"]
    0
    >>> analyze_topology(nx.DiGraph([(1, 2), (2, 3), (3, 1), (2, 1), (3, 2), (1, 3)]))["fixed_root_resilience"]
    1
    """
    import networkx as nx

    from reformation.config.scenario import Scenario

    if isinstance(source, Scenario):
        A, default_root = source.adjacency_matrix(), source.agents.leader
    elif isinstance(source, nx.DiGraph):
        A, default_root = nx.to_numpy_array(source, nodelist=sorted(source.nodes), weight=None).T, 1
    else:
        A, default_root = source, 1
    return topology_report(A, default_root if root is None else root)


def topology_report(A, root: int) -> dict:
    """Report for adjacency ``A`` with ``root`` numbered from 1."""
    A = validate_adjacency(np.asarray(A, dtype=float))
    n = A.shape[0]
    if isinstance(root, bool) or not isinstance(root, (int, np.integer)) or not 1 <= root <= n:
        raise InputError(f"root must be an agent number between 1 and {n}; got {root!r}")
    out = analyze(A, int(root) - 1)

    def one(pairs):
        return [[int(i) + 1, int(j) + 1] for i, j in pairs]

    n_res = out["fixed_root_resilience"]
    verdicts = []
    if out["reaches_all"]:
        for n_del in (n_res, n_res + 1):
            v = theorem2_verdict(A, int(root) - 1, n_del)
            verdicts.append({
                "n": n_del, "holds": v.holds, "cut_condition": v.cut_condition,
                "violating_cut": one(v.violating_cut.arcs) if v.violating_cut else None,
            })
    return {
        "n_agents": n,
        "root": int(root),
        "undirected": out["undirected"],
        "reaches_all": out["reaches_all"],
        "fixed_root_resilience": n_res,
        "any_root_resilience": out["any_root_resilience"],
        "link_resilience": out["link_resilience"],
        "min_cut": one(out["min_cut"]),
        "cut_off": [a + 1 for a in out["cut_off"]],
        "min_link_cut": one(out["min_link_cut"]),
        "link_cut_off": [a + 1 for a in out["link_cut_off"]],
        "certificate": [one(tree) for tree in out["packing"]],
        "theorem2": verdicts,
        "step_bound_gershgorin": out["step_bound_gershgorin"],
        "step_bound_spectral": out["step_bound_spectral"],
        "warnings": _warnings(A, int(root) - 1, out),
    }


def _warnings(A: np.ndarray, root: int, out: dict) -> list[str]:
    """The warnings of :func:`analyze`, with agents numbered from 1."""
    warnings = []
    if A.shape[0] == 1:
        warnings.append("single agent: no arcs to delete; resilience reported as 0 by convention")
    in_nbrs = [int(j) + 1 for j in np.flatnonzero(A[root])]
    if in_nbrs:
        warnings.append(f"root {root + 1} has in-neighbours {in_nbrs}: eq. (2) moves it too; "
                        "fixed-root and any-root resilience may differ")
    if not out["reaches_all"]:
        warnings.append(f"root {root + 1} does not reach agents {[a + 1 for a in out['cut_off']]}")
    if out["step_bound_spectral"] == 0.0:
        warnings.append("no positive gain*dt gives a stable Euler step (a Laplacian mode does not decay)")
    return warnings


def report_text(r: dict, label: str) -> str:
    def arcs(pairs):
        return ", ".join(f"{j}->{i}" for i, j in pairs) or "none"

    def count(n, word):
        return f"{n} {word if n == 1 else word + 's'}"

    def bound(x):
        return "inf" if x is None else f"{x:.6g}"

    lines = [
        f"topology of {label}: {count(r['n_agents'], 'agent')}, root {r['root']}, {'undirected' if r['undirected'] else 'directed'}",
        f"  fixed-root resilience : {r['fixed_root_resilience']}  (after any {count(r['fixed_root_resilience'], 'arc deletion')} every agent still hears agent {r['root']})",
        f"  link resilience       : {r['link_resilience']}  (counting a broken two-way link once)",
        f"  any-root resilience   : {r['any_root_resilience']}  (some spanning tree, any root, survives)",
        f"  weakest cut           : {count(len(r['min_cut']), 'arc')} {arcs(r['min_cut'])} cut off agents {r['cut_off']}",
    ]
    for v in r["theorem2"]:
        verdict = "holds" if v["holds"] else f"fails (cut {arcs(v['violating_cut'])})"
        lines.append(f"  Theorem 2, n = {v['n']}     : {verdict}")
    if r["certificate"]:
        lines.append(f"  certificate           : {count(len(r['certificate']), 'arc-disjoint spanning arborescence')} from agent {r['root']} (Edmonds)")
        for k, tree in enumerate(r["certificate"], 1):
            lines.append(f"    T{k}: {arcs(tree)}")
    lines.append(f"  step bound gain*dt <   {bound(r['step_bound_spectral'])} (exact, spectral); {bound(r['step_bound_gershgorin'])} (Gershgorin, sufficient)")
    for w in r["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)
