"""Resilience of a communication topology to broken links (the paper's Theorem 2, done right).

Convention
----------
``A`` is an ``N x N`` 0/1 adjacency matrix with ``a_ij = 1`` when agent ``j`` sends to agent
``i``: information flows along the **arc** ``j -> i``.  Agents are 0-based here.  Wherever this
module reports an arc as a pair ``(i, j)`` it means the *matrix entry* ``a_ij`` (receiver ``i``,
sender ``j``); the :class:`networkx.DiGraph` of :func:`to_digraph` has the edge ``(j, i)``.

Notions of resilience
---------------------
``fixed_root_resilience(A, root)``
    Largest ``n`` such that deleting *any* ``n`` arcs leaves every agent reachable from the
    root (the leader).  By Menger's theorem (Menger 1927; Ford and Fulkerson 1956) this is
    ``min_{v != root} maxflow(root -> v) - 1`` with unit capacities, and it equals the smallest
    number of arcs leaving a set ``S`` that contains the root, minus one: Theorem 2's cut
    condition is necessary *and sufficient*, for directed graphs too.
``link_resilience(A, root)``
    The same, counted in broken **links**: a broken link ``{i, j}`` removes both arcs
    ``i -> j`` and ``j -> i`` (a distance break is symmetric).  It always equals the arc
    resilience (see :func:`link_resilience` for the proof).
``any_root_resilience(A)``
    Largest ``n`` such that after deleting any ``n`` arcs the graph still has a spanning
    arborescence with *some* root (what consensus without a designated leader needs).  It is
    never smaller than ``fixed_root_resilience(A, r)`` for any ``r`` and equals it when ``r`` has
    no in-neighbours (see :func:`any_root_resilience`).

Conventions for degenerate graphs: a disconnected graph (the property already fails with no
deletion) has resilience ``-1``; a single agent (``N == 1``, no arcs to delete) has resilience
``0`` by convention, and :func:`theorem2_verdict` treats it as surviving every ``n``.

References
----------
.. [Menger1927] K. Menger, "Zur allgemeinen Kurventheorie", *Fundamenta Mathematicae* 10
   (1927) 96-115.
.. [FordFulkerson1956] L. R. Ford and D. R. Fulkerson, "Maximal flow through a network",
   *Canadian Journal of Mathematics* 8 (1956) 399-404.
.. [Edmonds1973] J. Edmonds, "Edge-disjoint branchings", in R. Rustin (ed.), *Combinatorial
   Algorithms*, Algorithmics Press, New York, 1973, pp. 91-96.
.. [Tarjan1974] R. E. Tarjan, "A good algorithm for edge-disjoint branching", *Information
   Processing Letters* 3 (1974) 51-53.
.. [Lovasz1976] L. Lovász, "On two minimax theorems in graph", *Journal of Combinatorial Theory,
   Series B* 21 (1976) 96-103.
.. [Schrijver2003] A. Schrijver, *Combinatorial Optimization: Polyhedra and Efficiency*,
   Springer, 2003, chapters 9 and 53.
.. [Gershgorin1931] S. Gerschgorin, "Über die Abgrenzung der Eigenwerte einer Matrix",
   *Izv. Akad. Nauk SSSR, Ser. Mat.* 6 (1931) 749-754.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from itertools import combinations

import networkx as nx
import numpy as np
from networkx.algorithms.flow import edmonds_karp

from reformation.config.validation import InputError, validate_adjacency  # validate_adjacency: re-exported

__all__ = [
    "ArcCut",
    "LinkCut",
    "AnyRootCut",
    "Verdict",
    "validate_adjacency",
    "to_digraph",
    "is_undirected",
    "validate_root",
    "reaches_all",
    "fixed_root_resilience",
    "min_arc_cut",
    "link_resilience",
    "min_link_cut",
    "any_root_resilience",
    "min_any_root_cut",
    "theorem2_verdict",
    "arborescence_packing",
    "verify_packing",
    "brute_force_resilience",
    "step_bound_gershgorin",
    "step_bound_spectral",
    "analyze",
    "BRUTE_FORCE_MAX_ARCS",
]

#: Largest number of arcs :func:`brute_force_resilience` accepts (it enumerates subsets).
BRUTE_FORCE_MAX_ARCS = 16

Arc = tuple[int, int]


# ---------------------------------------------------------------------------------------
# Result types
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArcCut:
    """A set of arcs whose deletion disconnects some agents from the root.

    Attributes
    ----------
    arcs : tuple of (int, int)
        Deleted arcs as matrix entries ``(i, j)`` (``a_ij = 1``: sender ``j``, receiver ``i``),
        0-based, sorted.
    cut_off : tuple of int
        Agents no longer reachable from the root once ``arcs`` are deleted, sorted.
    """

    arcs: tuple[Arc, ...]
    cut_off: tuple[int, ...]


@dataclass(frozen=True)
class LinkCut:
    """A set of links (unordered agent pairs) whose breaking disconnects agents from the root.

    Attributes
    ----------
    links : tuple of (int, int)
        Broken links ``(i, j)`` with ``i < j``, sorted.
    arcs : tuple of (int, int)
        Every arc the broken links carry, as matrix entries ``(i, j)`` (both directions where
        both exist), sorted.
    cut_off : tuple of int
        Agents no longer reachable from the root, sorted.
    """

    links: tuple[Arc, ...]
    arcs: tuple[Arc, ...]
    cut_off: tuple[int, ...]


@dataclass(frozen=True)
class AnyRootCut:
    """A smallest arc set whose deletion leaves no spanning arborescence at all.

    Attributes
    ----------
    arcs : tuple of (int, int)
        Deleted arcs as matrix entries ``(i, j)``, sorted.
    sources : tuple of (tuple of int, tuple of int)
        Two disjoint non-empty agent sets that receive no arc from outside after the deletion
        (two "source components"; no single root can reach both).  Empty for ``N == 1``.
    """

    arcs: tuple[Arc, ...]
    sources: tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class Verdict:
    """Theorem 2 checked for one ``n``.

    Attributes
    ----------
    n : int
        Number of arcs deleted.
    holds : bool
        The graph survives the deletion of any ``n`` arcs (every agent stays reachable from
        the root).  Computed from arc-disjoint paths (maximum flow).
    cut_condition : bool
        Every cut separating a set ``S`` that contains the root from the rest is crossed by at
        least ``n + 1`` arcs leaving ``S``.  Computed from a minimum cut.  Equal to ``holds``
        by Menger's theorem.
    violating_cut : ArcCut or None
        A cut crossed by at most ``n`` arcs leaving the root's side, when the condition fails.
    """

    n: int
    holds: bool
    cut_condition: bool
    violating_cut: ArcCut | None


# ---------------------------------------------------------------------------------------
# Validation and conversion
# ---------------------------------------------------------------------------------------


def validate_root(A, root, *, field: str = "root") -> int:
    """Check that ``root`` is an agent index of ``A`` and return it as ``int``.

    Parameters
    ----------
    A : array_like
        Adjacency matrix (validated with :func:`validate_adjacency`).
    root : int
        0-based agent index; ``bool`` and non-integral values are rejected.
    field : str, optional
        Name used in error messages.

    Raises
    ------
    InputError
        If ``root`` is not an integer or not in ``[0, N)``.
    """
    n = validate_adjacency(A).shape[0]
    return _check_root(n, root, field)


def _check_root(n: int, root, field: str = "root") -> int:
    if isinstance(root, (bool, np.bool_)) or not isinstance(root, numbers.Integral):
        raise InputError(f"{field} must be an integer agent index; got {root!r}")
    if not 0 <= int(root) < n:
        raise InputError(f"{field} must be in [0, {n}); got {int(root)}")
    return int(root)


def _check_count(value, field: str, *, minimum: int = 0) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InputError(f"{field} must be an integer; got {value!r}")
    if int(value) < minimum:
        raise InputError(f"{field} must be >= {minimum}; got {int(value)}")
    return int(value)


def to_digraph(A) -> nx.DiGraph:
    """Return the directed graph of ``A``: nodes ``0..N-1``, edge ``(j, i)`` for each ``a_ij = 1``.

    Edges carry no attributes (networkx flow routines would read a missing ``capacity`` as
    infinite; this module's flow code builds its own unit-capacity graphs).
    """
    A = validate_adjacency(A)
    return _digraph(A)


def _digraph(A: np.ndarray) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(A.shape[0]))
    g.add_edges_from((int(j), int(i)) for i, j in np.argwhere(A))
    return g


def _unit_graph(A: np.ndarray) -> nx.DiGraph:
    g = _digraph(A)
    nx.set_edge_attributes(g, 1, "capacity")
    return g


def is_undirected(A) -> bool:
    """Whether ``A`` is symmetric (every link carries arcs in both directions)."""
    A = validate_adjacency(A)
    return bool(np.array_equal(A, A.T))


def _reachable(A: np.ndarray, root: int) -> set[int]:
    g = _digraph(A)
    return nx.descendants(g, root) | {root}


def reaches_all(A, root) -> bool:
    """Whether every agent is reachable from ``root`` along arcs ``j -> i`` (``a_ij = 1``).

    Equivalently, ``A`` has a spanning arborescence rooted at ``root`` (a spanning tree of
    the paper's Assumption 1 with the leader as root).
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    return len(_reachable(A, root)) == A.shape[0]


def _arc_pairs(edges) -> tuple[Arc, ...]:
    """Graph edges ``(sender, receiver)`` -> sorted matrix entries ``(receiver, sender)``."""
    return tuple(sorted((int(v), int(u)) for u, v in edges))


# ---------------------------------------------------------------------------------------
# Fixed-root (leader) resilience: Menger
# ---------------------------------------------------------------------------------------


def _root_flows(A: np.ndarray, root: int) -> dict[int, int]:
    """``maxflow(root -> v)`` (number of arc-disjoint paths) for every ``v != root``."""
    g = _unit_graph(A)
    return {
        v: int(nx.maximum_flow_value(g, root, v, flow_func=edmonds_karp))
        for v in range(A.shape[0])
        if v != root
    }


def _fixed_value(A: np.ndarray, root: int) -> int:
    """``min_v maxflow(root -> v)``; ``0`` if the root misses an agent; ``-1`` sentinel N == 1."""
    if A.shape[0] == 1:
        return -1
    if len(_reachable(A, root)) < A.shape[0]:
        return 0
    return min(_root_flows(A, root).values())


def fixed_root_resilience(A, root) -> int:
    """Largest ``n`` such that deleting any ``n`` arcs keeps every agent reachable from ``root``.

    Parameters
    ----------
    A : array_like
        Adjacency matrix, ``a_ij = 1`` for the arc ``j -> i``.
    root : int
        The leader, 0-based.

    Returns
    -------
    int
        ``min_{v != root} maxflow(root -> v) - 1`` with unit arc capacities; ``-1`` if the root
        already misses some agent; ``0`` for a single agent (no arcs exist to delete; by
        convention).

    Notes
    -----
    By Menger's theorem [Menger1927]_ (arc version; equivalently the max-flow min-cut
    theorem [FordFulkerson1956]_), ``maxflow(root -> v)`` is both the largest number of
    arc-disjoint root-``v`` paths and the smallest number of arcs whose deletion separates
    ``v`` from the root, i.e. ``min {d_out(S) : root in S, v not in S}``.  Deleting ``n`` arcs
    destroys at most ``n`` of ``n + 1`` disjoint paths, so every agent survives iff all these
    minima exceed ``n``.  This is exactly Theorem 2's cut condition ("at least ``n + 1`` arcs
    leave every set containing the root"), which is therefore necessary and sufficient for
    directed graphs as well.  Cost: ``N - 1`` maximum flows.
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    if A.shape[0] == 1:
        return 0
    return _fixed_value(A, root) - 1


def _min_cut(A: np.ndarray, root: int) -> ArcCut:
    n = A.shape[0]
    if n == 1:
        return ArcCut((), ())
    reach = _reachable(A, root)
    if len(reach) < n:
        return ArcCut((), tuple(sorted(set(range(n)) - reach)))
    flows = _root_flows(A, root)
    target = min(flows, key=lambda v: (flows[v], v))
    g = _unit_graph(A)
    value, (side, _) = nx.minimum_cut(g, root, target, flow_func=edmonds_karp)
    edges = [(u, v) for u, v in g.edges if u in side and v not in side]
    if len(edges) != value:  # pragma: no cover - max-flow min-cut guarantees equality
        raise RuntimeError("minimum cut size differs from maximum flow value")
    arcs = _arc_pairs(edges)
    return ArcCut(arcs, _cut_off(A, root, arcs))


def _cut_off(A: np.ndarray, root: int, arcs) -> tuple[int, ...]:
    B = A.copy()
    for i, j in arcs:
        B[i, j] = 0
    return tuple(sorted(set(range(A.shape[0])) - _reachable(B, root)))


def min_arc_cut(A, root) -> ArcCut:
    """A smallest set of arcs whose deletion disconnects some agent from ``root``.

    Parameters
    ----------
    A : array_like
        Adjacency matrix.
    root : int
        The leader, 0-based.

    Returns
    -------
    ArcCut
        ``len(arcs) == fixed_root_resilience(A, root) + 1``.  The target agent is the one of
        least ``maxflow(root -> v)`` (smallest index on ties) and the cut is the one
        :func:`networkx.minimum_cut` returns (the root's side is what the root still reaches
        in the residual network).  If the root already misses agents, ``arcs`` is empty and
        ``cut_off`` lists them.  For ``N == 1`` both are empty.
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    return _min_cut(A, root)


# ---------------------------------------------------------------------------------------
# Link (distance-break) resilience
# ---------------------------------------------------------------------------------------


def _links(A: np.ndarray) -> list[Arc]:
    """Unordered pairs ``(i, j)``, ``i < j``, carrying at least one arc."""
    S = (A | A.T).astype(bool)
    return [(int(i), int(j)) for i, j in np.argwhere(np.triu(S, 1))]


def link_resilience(A, root) -> int:
    """Largest ``n`` such that breaking any ``n`` links keeps every agent reachable from ``root``.

    A broken link ``{i, j}`` removes both arcs ``i -> j`` and ``j -> i`` where present.

    Returns
    -------
    int
        Always equal to :func:`fixed_root_resilience` (same conventions: ``-1`` if already
        disconnected, ``0`` for a single agent).

    Notes
    -----
    *Claim.* The smallest number of links whose breaking disconnects some agent from the
    root equals the smallest number of arcs doing so, ``c = min {d_out(S) : root in S != V}``.

    *Proof.* (``<=``) Breaking the links that carry the ``c`` arcs of a minimum arc cut
    ``d_out(S)`` removes at least those arcs, so at most ``c`` links disconnect ``V \\ S``.
    (``>=``) Suppose breaking a link set ``F`` disconnects some agent; let ``S`` be the set the
    root still reaches.  Every arc leaving ``S`` belongs to a link of ``F``.  A link
    ``{u, v}`` with ``u in S``, ``v not in S`` carries at most one arc leaving ``S``
    (``u -> v``; its reverse ``v -> u`` enters ``S``), and links inside or outside ``S`` carry
    none, so ``d_out(S) <= |F|``, i.e. ``|F| >= c``.  Hence the two minima coincide, and so do
    the resiliences (``minimum - 1``).  The reverse arcs a broken link also removes enter the
    root's side and never matter for reachability from the root.

    For an undirected (symmetric) ``A`` the value is the edge connectivity
    ``lambda(G) - 1`` of the undirected graph (for any fixed ``r``, ``lambda(G) =
    min_v lambda(r, v)``), which is Theorem 2's undirected statement.
    """
    return fixed_root_resilience(A, root)


def min_link_cut(A, root) -> LinkCut:
    """A smallest set of links whose breaking disconnects some agent from ``root``.

    Built from :func:`min_arc_cut`: one link per cut arc (distinct arcs of a cut belong to
    distinct links, see :func:`link_resilience`), ``len(links) == link_resilience + 1``.
    ``arcs`` lists every arc those links carry, including reverse arcs that enter the root's
    side.
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    cut = _min_cut(A, root)
    links = tuple(sorted({(min(i, j), max(i, j)) for i, j in cut.arcs}))
    arcs = tuple(sorted(
        (a, b) for i, j in links for a, b in ((i, j), (j, i)) if A[a, b]
    ))
    return LinkCut(links, arcs, _cut_off(A, root, arcs))


# ---------------------------------------------------------------------------------------
# Any-root resilience
# ---------------------------------------------------------------------------------------


def _any_root_network(A: np.ndarray) -> nx.DiGraph:
    """Two-copy network whose ``(x, N + y)`` cuts are pairs of disjoint in-closed sets.

    Node ``v`` is copy 1 (the reverse of ``D``), node ``N + v`` copy 2 (``D`` itself), both with
    unit capacities, plus an uncapacitated (infinite) arc ``v -> N + v`` for every ``v``.
    """
    n = A.shape[0]
    h = nx.DiGraph()
    h.add_nodes_from(range(2 * n))
    for i, j in np.argwhere(A):  # arc j -> i of D
        i, j = int(i), int(j)
        h.add_edge(i, j, capacity=1)  # copy 1, reversed
        h.add_edge(n + j, n + i, capacity=1)  # copy 2, forward
    for v in range(n):
        h.add_edge(v, n + v)  # no capacity attribute: infinite
    return h


def _any_root_solve(A: np.ndarray) -> tuple[int, tuple[int, int] | None]:
    """Return ``(c, (x, y))``: ``c = min_{X, Y} d_in(X) + d_in(Y)`` and the pair attaining it."""
    n = A.shape[0]
    if n == 1:
        return -1, None
    indeg = A.sum(axis=1).astype(int)
    sources = [int(v) for v in np.flatnonzero(indeg == 0)]
    if len(sources) >= 2:  # two agents nobody sends to: no spanning arborescence at all
        return 0, (sources[0], sources[1])
    if len(sources) == 1:  # the only possible root: c = k_r (see any_root_resilience)
        r = sources[0]
        if len(_reachable(A, r)) < n:
            unreached = min(set(range(n)) - _reachable(A, r))
            return 0, (r, unreached)
        flows = _root_flows(A, r)
        t = min(flows, key=lambda v: (flows[v], v))
        return flows[t], (r, t)
    # Upper bound: the two agents of least in-degree, as singletons.
    order = np.argsort(indeg, kind="stable")
    best = int(indeg[order[0]] + indeg[order[1]])
    best_pair = (int(order[0]), int(order[1]))
    h = _any_root_network(A)
    for x, y in combinations(range(n), 2):
        value = int(nx.maximum_flow_value(h, x, n + y, flow_func=edmonds_karp, cutoff=best))
        if value < best:
            best, best_pair = value, (x, y)
            if best == 0:
                break
    return best, best_pair


def any_root_resilience(A) -> int:
    """Largest ``n`` such that after deleting any ``n`` arcs a spanning arborescence remains.

    The root of the surviving arborescence may be any agent (and may depend on which arcs
    were deleted).

    Returns
    -------
    int
        ``c - 1`` with ``c = min {d_in(X) + d_in(Y) : X, Y disjoint, non-empty}``, where
        ``d_in(S)`` counts the arcs entering ``S`` from outside; ``-1`` if ``A`` has no spanning
        arborescence; ``0`` for a single agent (by convention).

    Notes
    -----
    *Characterisation.* A digraph has a spanning arborescence iff its condensation has
    exactly one source strongly connected component, iff there are no two disjoint non-empty
    sets ``X``, ``Y`` with ``d_in(X) = d_in(Y) = 0``: a root outside ``X`` cannot reach ``X``,
    and one inside ``X`` cannot reach ``Y``; conversely two source components are such sets.
    Deleting an arc set ``F`` creates such ``X``, ``Y`` iff ``F`` contains every arc entering
    ``X`` and every arc entering ``Y``; no arc enters both (it has one head), so the cheapest
    ``F`` for given ``X``, ``Y`` has ``d_in(X) + d_in(Y)`` arcs, and the minimum ``c`` over all
    pairs is the smallest fatal deletion.

    *Computing c exactly.*  Fix ``x in X`` and ``y in Y`` and write ``Y' = V \\ Y``, so that
    ``x in X ⊆ Y' ⊆ V \\ {y}`` and ``d_in(Y) = d_out(Y')``.  In a network made of the reverse of
    ``D`` (copy 1) and ``D`` itself (copy 2), unit capacities, and an infinite arc from every
    copy-1 node to its copy-2 twin, a finite cut with source ``x`` (copy 1) and sink ``y``
    (copy 2) has as source side ``X`` in copy 1 and ``Y'`` in copy 2 (the infinite arcs force
    ``X ⊆ Y'``), and its capacity is ``d_in(X) + d_out(Y')``.  So by max-flow min-cut
    [FordFulkerson1956]_ the minimum for the pair is one maximum flow, and ``c`` is the least
    of ``N (N - 1) / 2`` flows (the problem is symmetric in ``X``, ``Y``).  In flow terms each
    unit is a common ancestor ``w`` with a path ``w -> x`` and a path ``w -> y``; the ``w -> x``
    paths are arc-disjoint among themselves, and so are the ``w -> y`` paths.  Two bounds
    prune the search: ``c <= d_in(u) + d_in(v)`` for any two agents, and an agent with no
    in-neighbours settles it with ``N - 1`` flows (below).

    *Relation to the fixed root.*  Let ``k_r = min_v maxflow(r -> v)``.  For any disjoint
    ``X``, ``Y`` the root ``r`` misses one of them, say ``Y``, and ``d_in(Y) >= k_r``; so
    ``c >= max_r k_r`` and the any-root resilience is never below the fixed-root one, for any
    root.  If ``r`` has no in-neighbours then ``X = {r}`` costs nothing and ``Y`` = the far side
    of a minimum ``r``-cut gives ``c <= k_r``: the two notions coincide (every spanning
    arborescence must then be rooted at ``r``).  Otherwise they may differ, e.g. a directed
    cycle (fixed-root 0, any-root 1: deleting one arc leaves a Hamiltonian path) or any
    connected undirected graph with ``N >= 2`` (fixed-root ``lambda - 1``, any-root at least
    ``2 lambda - 1``).
    """
    A = validate_adjacency(A)
    if A.shape[0] == 1:
        return 0
    return _any_root_solve(A)[0] - 1


def min_any_root_cut(A) -> AnyRootCut:
    """A smallest arc set whose deletion leaves no spanning arborescence with any root.

    ``len(arcs) == any_root_resilience(A) + 1`` (for ``N >= 2``); ``sources`` are the two
    disjoint sets that no arc enters afterwards.  If ``A`` already has no spanning
    arborescence, ``arcs`` is empty and ``sources`` are two source components.
    """
    A = validate_adjacency(A)
    n = A.shape[0]
    if n == 1:
        return AnyRootCut((), ())
    value, (x, y) = _any_root_solve(A)
    h = _any_root_network(A)
    _, (side, _) = nx.minimum_cut(h, x, n + y, flow_func=edmonds_karp)
    X = sorted(v for v in range(n) if v in side)
    Y = sorted(v for v in range(n) if n + v not in side)
    arcs = tuple(sorted(
        (int(i), int(j)) for i, j in np.argwhere(A) if (i in X and j not in X) or (i in Y and j not in Y)
    ))
    if len(arcs) != value:  # pragma: no cover - guaranteed by the construction
        raise RuntimeError("any-root cut size differs from flow value")
    return AnyRootCut(arcs, (tuple(X), tuple(Y)))


# ---------------------------------------------------------------------------------------
# Theorem 2
# ---------------------------------------------------------------------------------------


def theorem2_verdict(A, root, n) -> Verdict:
    """Check Theorem 2 for ``n`` deletions: the cut condition and actual survival.

    Parameters
    ----------
    A : array_like
        Adjacency matrix.
    root : int
        The leader, 0-based.
    n : int
        Number of arcs deleted, ``>= 0``.

    Returns
    -------
    Verdict
        ``cut_condition``: every set ``S`` containing the root, ``S != V``, has at least
        ``n + 1`` arcs leaving it (from the minimum cut, :func:`min_arc_cut`).  ``holds``: every
        agent has at least ``n + 1`` arc-disjoint paths from the root (maximum flows), i.e.
        any ``n`` deletions leave the root connected to everyone.  By Menger's theorem
        [Menger1927]_ the two always agree, in both directions, for directed graphs; the
        paper's Theorem 2 asserts only one direction for directed graphs, and its Fig. 4
        counter-example counts arcs crossing the curve in both directions.
        ``violating_cut`` is a minimum cut when the condition fails (at most ``n`` arcs leave
        the root's side).  A single agent survives every ``n`` (no cut exists).
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    n = _check_count(n, "n")
    if A.shape[0] == 1:
        return Verdict(n, True, True, None)
    cut = _min_cut(A, root)
    cut_condition = len(cut.arcs) >= n + 1
    holds = _fixed_value(A, root) - 1 >= n
    return Verdict(n, holds, cut_condition, None if cut_condition else cut)


# ---------------------------------------------------------------------------------------
# Arc-disjoint arborescences: Edmonds' branching theorem, Lovász's constructive proof
# ---------------------------------------------------------------------------------------


def _merged_source_flow(g: nx.DiGraph, root: int, u: int, v: int, cutoff: int) -> int:
    """``maxflow({root, u} -> v)`` in unit-capacity ``g``, stopping once ``cutoff`` is reached."""
    if u == root:
        return int(nx.maximum_flow_value(g, root, v, flow_func=edmonds_karp, cutoff=cutoff))
    h = g.copy()
    h.add_edge(root, u, capacity=g.number_of_edges() + 1)  # merges u into the source
    return int(nx.maximum_flow_value(h, root, v, flow_func=edmonds_karp, cutoff=cutoff))


def arborescence_packing(A, root, k) -> list[list[Arc]]:
    """``k`` arc-disjoint spanning arborescences rooted at ``root``.

    Parameters
    ----------
    A : array_like
        Adjacency matrix.
    root : int
        Root of every arborescence, 0-based.
    k : int
        Number of arborescences, ``>= 0``.

    Returns
    -------
    list of list of (int, int)
        ``k`` arborescences, each a sorted list of ``N - 1`` arcs given as matrix entries
        ``(i, j)`` (arc ``j -> i``); every agent other than the root has exactly one incoming
        arc in each.

    Raises
    ------
    InputError
        If ``k`` exceeds ``min_v maxflow(root -> v)`` (then no such packing exists).

    Notes
    -----
    Edmonds' branching theorem [Edmonds1973]_: ``k`` arc-disjoint spanning ``root``-
    arborescences exist iff every set ``X ⊆ V \\ {root}``, ``X`` non-empty, has
    ``d_in(X) >= k``, i.e. iff ``min_v maxflow(root -> v) >= k``.  The construction follows
    Lovász's proof [Lovasz1976]_ (see also [Schrijver2003]_, Thm. 53.1; [Tarjan1974]_ gives a
    faster algorithm).  With ``D`` the remaining arcs, ``d_in_D(X) >= k`` for all ``X``, grow
    one arborescence ``T`` from ``{root}`` keeping the invariant
    ``d_in_{D - T}(X) >= k - 1`` for all ``X``.  Adding an arc ``u -> v`` (``u`` in ``T``, ``v``
    not) lowers ``d_in`` only for sets containing ``v`` and not ``u``, so it keeps the
    invariant iff ``maxflow_{D - T}({root, u} -> v) >= k`` — one maximum flow per candidate.
    Lovász's lemma guarantees a valid candidate: take a minimal "tight" set ``X`` (``d_in = k -
    1``, not inside ``T``); since arcs entering ``X \\ T`` from outside ``X`` number at most
    ``k - 1 < k <= d_in_{D-T}(X \\ T)``, some arc goes from ``X ∩ T`` to ``X \\ T``, and by
    submodularity every tight set containing its head contains ``X``, hence its tail.  When
    ``T`` spans, ``D - T`` satisfies the hypothesis with ``k - 1``; repeat.  The algorithm
    uses ``O(k N m)`` maximum flows in the worst case (usually far fewer), fine for the
    small formations of this project.
    """
    A = validate_adjacency(A)
    n_agents = A.shape[0]
    root = _check_root(n_agents, root)
    k = _check_count(k, "k")
    if k == 0:
        return []
    if n_agents == 1:
        return [[] for _ in range(k)]
    available = _fixed_value(A, root)
    if k > available:
        raise InputError(
            f"k must be <= {available} (the fewest arc-disjoint paths from root {root} "
            f"to an agent) for a packing of arc-disjoint arborescences; got {k}"
        )
    g = _unit_graph(A)
    packing: list[list[Arc]] = []
    for remaining in range(k, 0, -1):
        tree: list[tuple[int, int]] = []
        in_tree = {root}
        while len(in_tree) < n_agents:
            chosen = None
            candidates = sorted(
                (u, v) for u in in_tree for v in g.successors(u) if v not in in_tree
            )
            for u, v in candidates:
                if remaining == 1:
                    chosen = (u, v)
                    break
                if _merged_source_flow(g, root, u, v, remaining) >= remaining:
                    chosen = (u, v)
                    break
            if chosen is None:  # pragma: no cover - excluded by Lovász's lemma
                raise RuntimeError("no arc keeps the packing invariant; this is a bug")
            g.remove_edge(*chosen)
            tree.append(chosen)
            in_tree.add(chosen[1])
        packing.append(list(_arc_pairs(tree)))
    return packing


def verify_packing(A, root, packing) -> bool:
    """Check a packing: spanning ``root``-arborescences of arcs of ``A``, pairwise arc-disjoint.

    Parameters
    ----------
    A : array_like
        Adjacency matrix.
    root : int
        Required root, 0-based.
    packing : sequence of sequences of (int, int)
        Arborescences as lists of matrix entries ``(i, j)`` (arc ``j -> i``).

    Returns
    -------
    bool
        ``True`` iff each arborescence has ``N - 1`` distinct arcs of ``A``, gives every agent
        other than ``root`` exactly one incoming arc and the root none, reaches every agent
        from ``root``, and no arc is used twice across the packing.  Malformed entries give
        ``False``.
    """
    A = validate_adjacency(A)
    n = A.shape[0]
    root = _check_root(n, root)
    used: set[Arc] = set()
    try:
        trees = [list(t) for t in packing]
    except TypeError:
        return False
    for tree in trees:
        arcs: list[Arc] = []
        for arc in tree:
            try:
                i, j = arc
            except (TypeError, ValueError):
                return False
            if not all(isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_)) for x in (i, j)):
                return False
            i, j = int(i), int(j)
            if not (0 <= i < n and 0 <= j < n) or not A[i, j]:
                return False
            arcs.append((i, j))
        if len(arcs) != n - 1 or len(set(arcs)) != n - 1:
            return False
        heads = [i for i, _ in arcs]
        if root in heads or len(set(heads)) != n - 1:
            return False
        t = nx.DiGraph()
        t.add_nodes_from(range(n))
        t.add_edges_from((j, i) for i, j in arcs)
        if len(nx.descendants(t, root)) != n - 1:
            return False
        if used & set(arcs):
            return False
        used |= set(arcs)
    return True


# ---------------------------------------------------------------------------------------
# Brute force (reference for tests)
# ---------------------------------------------------------------------------------------


def _reach_mask(out: list[int], start: int) -> int:
    seen = frontier = 1 << start
    while frontier:
        nxt = 0
        f = frontier
        while f:
            low = f & -f
            nxt |= out[low.bit_length() - 1]
            f ^= low
        frontier = nxt & ~seen
        seen |= frontier
    return seen


def brute_force_resilience(A, root=None, *, mode: str = "fixed") -> int:
    """Resilience by exhaustive enumeration of deletion sets (reference for small graphs).

    Parameters
    ----------
    A : array_like
        Adjacency matrix with at most ``BRUTE_FORCE_MAX_ARCS`` (16) arcs.
    root : int, optional
        The leader; required for ``mode="fixed"`` and ``mode="link"``, ignored (but checked if
        given) for ``mode="any"``.
    mode : {"fixed", "any", "link"}
        ``"fixed"``: delete arcs, every agent must stay reachable from ``root``.  ``"any"``:
        delete arcs, some spanning arborescence (any root) must remain.  ``"link"``: break
        links (both arcs of an unordered pair), every agent must stay reachable from ``root``.

    Returns
    -------
    int
        The largest ``n`` such that every deletion set of size ``n`` (hence every smaller one)
        keeps the property; ``-1`` if it fails already; ``0`` for a single agent.

    Raises
    ------
    InputError
        For more than 16 arcs, an unknown mode or a bad root.
    """
    A = validate_adjacency(A)
    n = A.shape[0]
    if mode not in ("fixed", "any", "link"):
        raise InputError(f"mode must be one of 'fixed', 'any', 'link'; got {mode!r}")
    if mode != "any" or root is not None:
        root = _check_root(n, root)
    arcs = [(int(j), int(i)) for i, j in np.argwhere(A)]  # (sender, receiver)
    if len(arcs) > BRUTE_FORCE_MAX_ARCS:
        raise InputError(
            f"adjacency must have at most {BRUTE_FORCE_MAX_ARCS} arcs for brute force; got {len(arcs)}"
        )
    if mode == "link":
        items = [[(u, v) for u, v in ((i, j), (j, i)) if A[v, u]] for i, j in _links(A)]
    else:
        items = [[arc] for arc in arcs]
    full = (1 << n) - 1
    base = [0] * n
    for u, v in arcs:
        base[u] |= 1 << v

    def ok(out: list[int]) -> bool:
        if mode == "any":
            return any(_reach_mask(out, r) == full for r in range(n))
        return _reach_mask(out, root) == full

    for size in range(len(items) + 1):
        for combo in combinations(items, size):
            out = base.copy()
            for item in combo:
                for u, v in item:
                    out[u] &= ~(1 << v)
            if not ok(out):
                return size - 1
    return len(items)  # reached only when nothing can fail: N == 1, no arcs


# ---------------------------------------------------------------------------------------
# Step-size bounds for the explicit Euler step of eq. (2)
# ---------------------------------------------------------------------------------------


def step_bound_gershgorin(A) -> float:
    """Sufficient bound on ``gain * dt`` for the explicit Euler step of eq. (2).

    The step ``p(k+1) = p(k) - h L p(k) + ...`` with ``h = gain * dt`` and ``L = D - A`` is
    stable for ``h < 1 / d_in,max`` (``d_in,i`` = row sum of ``A``).

    Returns
    -------
    float
        ``1 / max_i d_in,i``; ``math.inf`` if ``A`` has no arcs.

    Notes
    -----
    By Gershgorin's theorem [Gershgorin1931]_ each eigenvalue of ``I - h L`` (or of its grounded
    version) lies in a disc centred at ``1 - h d_i`` of radius at most ``h d_i``; for ``h d_i <= 1``
    the disc lies in the closed unit disc and touches the unit circle only at ``1``, which is
    not an eigenvalue of the grounded matrix when the root reaches everyone.  The bound is
    conservative; :func:`step_bound_spectral` is exact.  Removing links only lowers degrees,
    so a bound computed on ``A`` holds for every topology the recovery rule (eq. 11) produces.
    """
    A = validate_adjacency(A)
    dmax = int(A.sum(axis=1).max())
    return math.inf if dmax == 0 else 1.0 / dmax


def _laplacian(A: np.ndarray) -> np.ndarray:
    return np.diag(A.sum(axis=1)).astype(float) - A.astype(float)


def _spectral_matrix_eigs(A: np.ndarray, root: int) -> np.ndarray:
    """Eigenvalues that govern the disagreement dynamics (see :func:`step_bound_spectral`)."""
    L = _laplacian(A)
    if A[root].any():
        eig = np.linalg.eigvals(L)
        drop = int(np.argmin(np.abs(eig)))  # the consensus eigenvalue 0 (L 1 = 0)
        return np.delete(eig, drop)
    keep = [i for i in range(A.shape[0]) if i != root]
    return np.linalg.eigvals(L[np.ix_(keep, keep)])


def step_bound_spectral(A, root) -> float:
    """Exact bound on ``gain * dt`` for the explicit Euler step of eq. (2).

    Parameters
    ----------
    A : array_like
        Adjacency matrix.
    root : int
        The leader, 0-based.

    Returns
    -------
    float
        ``min_λ 2 Re(λ) / |λ|^2`` over the governing eigenvalues ``λ``; the error dynamics
        ``e(k+1) = (I - h M) e(k)`` decay iff ``0 < h <`` this value.  ``math.inf`` when there is
        nothing to govern (single agent); ``0.0`` when some ``Re λ <= 0`` (no step is stable:
        the root does not reach everyone, or there is no spanning arborescence).

    Notes
    -----
    ``|1 - h λ| < 1  <=>  h (h |λ|^2 - 2 Re λ) < 0  <=>  0 < h < 2 Re λ / |λ|^2``.

    Choice of ``M``: if the root has no in-neighbours (row ``root`` of ``A`` is zero) it is a
    true leader, the followers' errors obey the *grounded* Laplacian (``L = D - A`` with the
    root's row and column removed), and ``λ`` ranges over its eigenvalues.  If the root has
    in-neighbours it is pulled by eq. (2) too; then the disagreement is governed by the full
    Laplacian without its consensus eigenvalue ``0`` (``L 1 = 0``), so ``λ`` ranges over all
    eigenvalues of ``L`` except the one closest to zero.  Eigenvalues with ``Re λ <= 1e-9``
    count as not stable.
    """
    A = validate_adjacency(A)
    root = _check_root(A.shape[0], root)
    eig = _spectral_matrix_eigs(A, root)
    if eig.size == 0:
        return math.inf
    tol = 1e-9 * max(1.0, float(A.sum(axis=1).max()))
    if np.any(eig.real <= tol):
        return 0.0
    return float(np.min(2.0 * eig.real / np.abs(eig) ** 2))


# ---------------------------------------------------------------------------------------
# Everything at once
# ---------------------------------------------------------------------------------------


def _finite_or_none(x: float) -> float | None:
    return None if math.isinf(x) else float(x)


def analyze(A, root) -> dict:
    """All resilience figures of ``A`` with leader ``root``, as a JSON-serialisable dict.

    Keys (0-based indices throughout): ``n_agents``, ``root``, ``undirected``,
    ``reaches_all``, ``fixed_root_resilience``, ``any_root_resilience``, ``link_resilience``,
    ``min_cut`` (list of ``[i, j]`` matrix entries), ``cut_off``, ``min_link_cut`` (list of
    ``[i, j]`` with ``i < j``), ``link_cut_off``, ``packing`` (``fixed_root_resilience + 1``
    arc-disjoint spanning arborescences as lists of ``[i, j]``; empty if the root misses an
    agent), ``step_bound_gershgorin``, ``step_bound_spectral`` (``None`` for infinity),
    ``warnings`` (list of strings).
    """
    A = validate_adjacency(A)
    n = A.shape[0]
    root = _check_root(n, root)
    reach = len(_reachable(A, root)) == n
    fixed = fixed_root_resilience(A, root)
    cut = _min_cut(A, root)
    link_cut = min_link_cut(A, root)
    packing = arborescence_packing(A, root, fixed + 1) if reach else []
    spectral = step_bound_spectral(A, root)
    warnings: list[str] = []
    if n == 1:
        warnings.append("single agent: no arcs to delete; resilience reported as 0 by convention")
    in_nbrs = [int(j) for j in np.flatnonzero(A[root])]
    if in_nbrs:
        warnings.append(
            f"root {root} has in-neighbours {in_nbrs}: eq. (2) moves it too; "
            "fixed-root and any-root resilience may differ"
        )
    if not reach:
        warnings.append(f"root {root} does not reach agents {list(cut.cut_off)}")
    if spectral == 0.0:
        warnings.append("no positive gain*dt gives a stable Euler step (a Laplacian mode does not decay)")
    return {
        "n_agents": n,
        "root": root,
        "undirected": bool(np.array_equal(A, A.T)),
        "reaches_all": reach,
        "fixed_root_resilience": fixed,
        "any_root_resilience": any_root_resilience(A),
        "link_resilience": fixed,
        "min_cut": [list(a) for a in cut.arcs],
        "cut_off": list(cut.cut_off),
        "min_link_cut": [list(link) for link in link_cut.links],
        "link_cut_off": list(link_cut.cut_off),
        "packing": [[list(a) for a in tree] for tree in packing],
        "step_bound_gershgorin": _finite_or_none(step_bound_gershgorin(A)),
        "step_bound_spectral": _finite_or_none(spectral),
        "warnings": warnings,
    }
