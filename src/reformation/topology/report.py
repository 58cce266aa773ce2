"""Resilience report for the CLI: :func:`analyze` renumbered from 1, and its text form.

Agents are numbered from 1 in the report, as in the paper; each ``[i, j]`` pair of a
cut is the matrix entry ``a_ij`` (arc j -> i).
"""

from __future__ import annotations

import numpy as np

from reformation.config.validation import InputError
from reformation.topology.formats import Graph, graph_from_networkx
from reformation.topology.resilience import analyze, theorem2_verdict, validate_adjacency

__all__ = ["analyze_topology", "topology_report", "report_text", "formation_topology_reports"]


def analyze_topology(source, *, root: int | None = None) -> dict:
    """Theorem 2 for a scenario or a graph: the :func:`topology_report` of ``source``.

    Parameters
    ----------
    source : Scenario, Graph, array_like of shape (N, N), networkx.DiGraph or networkx.Graph
        A scenario (its ``formation`` graph; the root defaults to its leader; with several
        leaders and no ``root``, ``{"formations": [report, ...]}``, one per leader's component,
        :func:`formation_topology_reports`), a
        :class:`~reformation.topology.formats.Graph` (:func:`~reformation.topology.formats.read_graph`),
        an adjacency matrix with ``a_ij = 1`` when agent j sends to agent i, a directed graph
        whose arc ``j -> i`` means j sends to i, or an undirected graph (each edge is both
        arcs). A networkx graph is read by :func:`~reformation.topology.formats.graph_from_networkx`:
        nodes ``1..N`` are the agent numbers, other labels are numbered 1..N in sorted order;
        weights other than 1 are refused.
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
    >>> analyze_topology(nx.cycle_graph([1, 2, 3]))["fixed_root_resilience"]     # undirected: the same
    1
    """
    import networkx as nx

    from reformation.config.scenario import Scenario

    if isinstance(source, Scenario) and root is None and len(source.agents.leaders) > 1:
        return {"formations": formation_topology_reports(source)}
    if isinstance(source, Scenario):
        graph = Graph(source.agents.count, source.formation.arc_array(), label=source.name)
        return graph_report(graph, source.agents.leader if root is None else root)
    if isinstance(source, Graph):
        return graph_report(source, 1 if root is None else root)
    if isinstance(source, nx.Graph):
        return graph_report(graph_from_networkx(source), 1 if root is None else root)
    return topology_report(source, 1 if root is None else root)


#: Above this many agents a report is computed on the arc list (:func:`sparse_report`):
#: merged-source flows, walks as the certificate, no N x N matrix. Up to it, the dense report
#: with its Edmonds packing (Lovász's construction: 0.5 s at 30 agents, 2.9 s at 60, 13 s at
#: 100 on random graphs of 4 arcs per agent; the packing dominates).
DENSE_REPORT_MAX_AGENTS = 60


def graph_report(graph: Graph, root: int) -> dict:
    """:func:`topology_report` of a :class:`~reformation.topology.formats.Graph`: the dense
    report up to :data:`DENSE_REPORT_MAX_AGENTS` agents, :func:`sparse_report` above."""
    if graph.n <= DENSE_REPORT_MAX_AGENTS:
        return topology_report(graph.dense(), root)
    return sparse_report(graph.n, graph.arcs, root)


def sparse_report(n: int, entries, root: int) -> dict:
    """The report of a large graph from its arcs (matrix entries ``(i, j)``, 0-based), root from 1.

    The same keys as :func:`topology_report`, computed by
    :mod:`reformation.topology.flows`: the fixed-root and link resilience exactly, with a
    checked certificate (``certificate`` is empty; ``certificate_kind`` says
    ``"merged-source walks"`` and ``certificate_checked`` that the code verified it); the
    any-root resilience exactly when the root has no in-neighbours (it then equals the
    fixed-root one), else by :func:`~reformation.topology.flows.any_root_search` (compiled;
    the root first, then every root in turn, stopping as soon as the bound decides; its
    witness pair, two disjoint sets whose entering arcs number the value, is checked);
    ``None`` with ``any_root_bounds`` ``[low, high]`` only when that search runs out of its
    work budget; the spectral step bound by a
    sparse solve for a symmetric graph, ``None`` for a directed one (Gershgorin's is given).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    from reformation.topology.flows import (SparseDigraph, any_root_search, rooted_connectivity, sparse_step_bound,
                                            verify_any_root_pair, verify_certificate)

    if isinstance(root, bool) or not isinstance(root, (int, np.integer)) or not 1 <= root <= n:
        raise InputError(f"root must be an agent number between 1 and {n}; got {root!r}")
    r0 = int(root) - 1
    g = SparseDigraph.from_entries(n, entries)
    res = rooted_connectivity(g, r0)
    checked = verify_certificate(g, r0, res)
    if not checked:                                      # pragma: no cover - the search guarantees it
        raise RuntimeError("the resilience certificate does not check; this is a bug")
    k = res.k
    reach = not (k == 0 and res.sink_side and not res.cut_arcs)
    tail, head = g.tail, g.head

    def cut_off(removed: set[int]) -> list[int]:
        keep = np.ones(g.m, bool)
        keep[list(removed)] = False
        m = csr_matrix((np.ones(int(keep.sum()), np.int8), (tail[keep], head[keep])), shape=(n, n))
        seen = np.zeros(n, bool)
        seen[breadth_first_order(m, r0, directed=True, return_predecessors=False)] = True
        return (np.flatnonzero(~seen) + 1).tolist()

    cut = [[int(head[e]) + 1, int(tail[e]) + 1] for e in res.cut_arcs]
    off = cut_off(set(res.cut_arcs)) if reach else [a + 1 for a in res.sink_side]
    links = sorted({(min(i, j), max(i, j)) for i, j in cut})
    pair_key = {(int(head[e]) + 1, int(tail[e]) + 1): e for e in range(g.m)}
    link_arcs = {pair_key[(a, b)] for i, j in links for a, b in ((i, j), (j, i)) if (a, b) in pair_key}
    link_off = cut_off(link_arcs) if reach else off
    symmetric = np.array_equal(np.sort(head * n + tail), np.sort(tail * n + head))
    warnings = []
    if g.in_degree()[r0] == 0:
        any_root, bounds = (k - 1 if reach else _any_root_unreached(g)), None
    else:
        warnings.append(f"root {root} has in-neighbours: eq. (2) moves it too; fixed-root and any-root resilience "
                        "may differ")
        c = low = high = None
        if reach:                                        # the root first, then every root in turn
            search = any_root_search(g, r0)
            if not verify_any_root_pair(g, search.x_side, search.y_side, search.high):   # pragma: no cover
                raise RuntimeError("the any-root witness pair does not check; this is a bug")
            c, low, high = search.c, search.low, search.high
        if c is not None:
            any_root, bounds = c - 1, None
        else:
            indeg = np.sort(g.in_degree())
            high = int(indeg[0] + indeg[1]) if high is None else high
            any_root, bounds = None, [max(k, low or 0) - 1, high - 1]
    if not reach:
        warnings.append(f"root {root} does not reach agents {off[:10]}{' ...' if len(off) > 10 else ''}")
    bound, kind = sparse_step_bound(g, r0)
    if not reach:                                       # a mode the root never drives: no step is stable
        bound, kind = 0.0, "spectral"
        warnings.append("no positive gain*dt gives a stable Euler step (a Laplacian mode does not decay)")
    d_max = int(g.in_degree().max()) if n else 0
    if kind != "spectral":
        warnings.append("directed graph: no exact sparse step bound; Gershgorin's sufficient 1 / max in-degree "
                        "is the one given")
    verdicts = []
    if reach:
        for n_del in (k - 1, k):
            holds = k - 1 >= n_del
            verdicts.append({"n": n_del, "holds": holds, "cut_condition": len(cut) >= n_del + 1,
                             "violating_cut": None if holds else cut})
    out = {
        "n_agents": n, "root": int(root), "undirected": bool(symmetric), "reaches_all": bool(reach),
        "fixed_root_resilience": k - 1 if reach else -1,
        "any_root_resilience": any_root, "link_resilience": k - 1 if reach else -1,
        "min_cut": cut, "cut_off": off, "min_link_cut": [list(x) for x in links], "link_cut_off": link_off,
        "certificate": [], "certificate_kind": "merged-source walks", "certificate_checked": checked,
        "theorem2": verdicts,
        "step_bound_gershgorin": None if d_max == 0 else 1.0 / d_max,
        "step_bound_spectral": (None if bound == float("inf") else bound) if kind == "spectral" else None,
        "step_bound_spectral_computed": kind == "spectral",
        "warnings": warnings,
    }
    if bounds is not None:
        out["any_root_bounds"] = bounds
    return out


def _any_root_unreached(g) -> int:
    """Any-root resilience of a graph whose root has no in-neighbours and misses agents: -1
    (the root is the only possible root of a spanning tree, and it misses agents)."""
    return -1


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


#: Agents a line of :func:`report_text` lists before "and K more".
AGENTS_SHOWN = 10


def _agents(numbers) -> str:
    """``agent 3``, ``agents 4 and 7``, ``agents 1, 2, ... and 5 more`` (from 1)."""
    numbers = list(numbers)
    if len(numbers) == 1:
        return f"agent {numbers[0]}"
    shown = ", ".join(str(a) for a in numbers[:AGENTS_SHOWN])
    if len(numbers) <= AGENTS_SHOWN:
        head, _, last = shown.rpartition(", ")
        return f"agents {head} and {last}"
    return f"agents {shown} and {len(numbers) - AGENTS_SHOWN} more"


def report_text(r: dict, label: str) -> str:
    """The text form of a :func:`topology_report` ``r`` of the graph ``label``.

    A resilience of -1 (the property fails with no deletion) reads as what fails, e.g.
    ``not resilient: agents 4 and 7 never hear agent 1``; the report itself keeps -1.
    """
    def arcs(pairs):
        return ", ".join(f"{j}->{i}" for i, j in pairs) or "none"

    def count(n, word):
        return f"{n} {word if n == 1 else word + 's'}"

    def bound(x):
        return "inf" if x is None else f"{x:.6g}"

    def deaf(cut_off):
        if not cut_off:
            return f"not resilient: agent {r['root']} does not reach every agent"
        verb = "hears" if len(cut_off) == 1 else "hear"
        return f"not resilient: {_agents(cut_off)} never {verb} agent {r['root']}"

    fixed, link, any_root = r["fixed_root_resilience"], r["link_resilience"], r["any_root_resilience"]
    lines = [
        f"topology of {label}: {count(r['n_agents'], 'agent')}, root {r['root']}, {'undirected' if r['undirected'] else 'directed'}",
        f"  fixed-root resilience : {deaf(r['cut_off'])}" if fixed < 0 else
        f"  fixed-root resilience : {fixed}  (after any {count(fixed, 'arc deletion')} every agent still hears agent {r['root']})",
        f"  link resilience       : {deaf(r['link_cut_off'])}" if link < 0 else
        f"  link resilience       : {link}  (counting a broken two-way link once)",
        (f"  any-root resilience   : between {r['any_root_bounds'][0]} and {r['any_root_bounds'][1]}  (not decided "
         "exactly on a graph this large: at least the fixed-root value, at most what two agents' in-arcs allow)")
        if any_root is None else
        "  any-root resilience   : not resilient: no agent reaches all the others (no spanning tree)" if any_root < 0 else
        f"  any-root resilience   : {any_root}  (some spanning tree, any root, survives)",
        f"  weakest cut           : none needed: {_agents(r['cut_off'])} {'is' if len(r['cut_off']) == 1 else 'are'} cut off already" if not r["min_cut"] and r["cut_off"] else
        f"  weakest cut           : {count(len(r['min_cut']), 'arc')} {arcs(r['min_cut'])} cut off agents {r['cut_off']}",
    ]
    for v in r["theorem2"]:
        verdict = "holds" if v["holds"] else f"fails (cut {arcs(v['violating_cut'])})"
        lines.append(f"  Theorem 2, n = {v['n']}     : {verdict}")
    if r.get("certificate_kind") == "merged-source walks" and r["reaches_all"]:
        k = r["fixed_root_resilience"] + 1
        lines.append(f"  certificate           : {count(k, 'arc-disjoint walk')} to every agent from the agents before it "
                     f"in breadth-first order, checked: {'yes' if r.get('certificate_checked') else 'NO'}")
    if r["certificate"]:
        lines.append(f"  certificate           : {count(len(r['certificate']), 'arc-disjoint spanning arborescence')} from agent {r['root']} (Edmonds)")
        for k, tree in enumerate(r["certificate"], 1):
            lines.append(f"    T{k}: {arcs(tree)}")
    if r.get("step_bound_spectral_computed", True):
        lines.append(f"  step bound gain*dt <   {bound(r['step_bound_spectral'])} (exact, spectral); {bound(r['step_bound_gershgorin'])} (Gershgorin, sufficient)")
    else:
        lines.append(f"  step bound gain*dt <   {bound(r['step_bound_gershgorin'])} (Gershgorin, sufficient; the exact bound "
                     "is not computed for a large directed graph)")
    for w in r["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def formation_topology_reports(s) -> list[dict]:
    """The topology report (:func:`graph_report`) of each
    formation of ``s``, its leader the root: Theorem 2 for each root's component. Each report
    gains ``formation`` (from 1), ``leader`` and ``agents`` (the scenario's numbers; the
    report's own numbers are ``1..m`` over ``agents``, in order)."""
    from reformation.topology.formations import formation_graphs

    out = []
    for k, (root, agents, g) in enumerate(formation_graphs(s)):
        report = graph_report(g, int(np.searchsorted(agents, root)) + 1)
        out.append({"formation": k + 1, "leader": root + 1, "agents": (agents + 1).tolist(), **report})
    return out
