"""Theorem 2 on large sparse graphs: rooted arc connectivity with merged sources, certified.

The dense routines of :mod:`reformation.topology.resilience` compute ``N - 1`` maximum
flows from the root; this module computes the same minimum with far less work, and a
certificate that the code checks.

**Merged sources.** Let ``v_1, ..., v_{N-1}`` be the agents other than the root ``r`` in
breadth-first order from ``r`` and ``S_i = {r, v_1, ..., v_{i-1}}``. Then

``k = min_v maxflow(r -> v) = min_i maxflow(S_i -> v_i)``

(the flow out of the merged set ``S_i``). Proof: every ``maxflow(S_i -> v_i) >= maxflow(r ->
v_i) >= k`` (more sources, no less flow); and for a minimum cut ``X`` (``r`` not in ``X``,
``d_in(X) = k``), the first ``v_i`` of the order that lies in ``X`` has ``S_i`` outside ``X``,
so ``maxflow(S_i -> v_i) <= d_in(X) = k``. In breadth-first order the augmenting paths to
``v_i`` are searched backwards from ``v_i`` and stop at the first agent of ``S_i``, which is
usually a step or two away: each flow is local, and it is cut off at the running minimum.

**Certificate.** For every ``i``, ``k`` arc-disjoint walks from ``S_i`` to ``v_i``. They prove
``d_in(X) >= k`` for every set ``X`` without the root: take the first ``v_i`` in ``X``; its
walks start outside ``X`` and end inside, each with its own arc entering ``X``. With the cut
``X`` of ``d_in(X) = k`` arcs, they certify ``k`` exactly. :func:`verify_certificate` checks
both in time linear in their size.

**Any root.** :func:`any_root_value` computes ``c = min {d_in(X) + d_in(Y)}`` over disjoint
non-empty ``X, Y`` (see :func:`reformation.topology.resilience.any_root_resilience`) in the
two-copy network of that function with the same merged-source order: for a vertex ``r`` the
pairs with ``r`` in ``X`` (or, by symmetry, ``Y``) cost ``min_j`` of one flow per ``y_j``; the
pairs with ``r`` in neither set cost at least ``2 k_r``. When the first minimum is at most
``2 k_r`` it is ``c``. :func:`any_root_search` (behind :func:`any_root_exact` and the report)
takes every root in turn until a bound decides, exactly, and compiled
(:mod:`reformation.topology._flow_kernel`); two bounds keep its flows local:

- *the quick bound.* In round ``r``, ``k_in = min d_in(X)`` over the sets ``X`` that hold
  ``r``, miss the earlier roots and are not everything (merged sources in ``D`` reversed,
  about one rooted connectivity's work). A pair with ``y`` in ``Y`` costs at least ``k_in +
  maxflow_D(sources -> y)`` (the sources are agents outside ``Y``), and that flow, in ``D``
  alone, ends a step or two from ``y``: when it reaches ``best - k_in`` the agent is settled
  without the two-copy flow, whose paths through copy 1 must walk back to ``r`` (about ``N /
  d_in(r)`` agents each, ``O(N^2)`` a round: 2e7 visits at N = 10,000 before, 3.6e5 now).
- *the stopping bound.* A pair avoiding the processed roots ``P`` costs at least ``2 k_P``,
  ``k_P = min_v maxflow(P -> v)`` by merged sources, at least every ``k_r`` of ``P``.

The first upper bound is the better of the two smallest in-degrees (``X = {u}, Y = {v}``) and
``min_v d_in(v) + d_out(v)`` (``X`` everything but ``v``, ``Y = {v}``); the search returns a
pair that attains its value, which :func:`verify_any_root_pair` checks.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from reformation.config.validation import InputError

__all__ = ["SparseDigraph", "RootedConnectivity", "rooted_connectivity", "verify_certificate", "any_root_value",
           "any_root_exact", "any_root_search", "AnyRootSearch", "verify_any_root_pair"]

_INF = 1 << 40


@dataclass(frozen=True)
class SparseDigraph:
    """``n`` agents and ``m`` arcs ``tail[e] -> head[e]`` (sender, receiver), with CSR
    indexes of the arcs out of and into every agent."""

    n: int
    tail: np.ndarray
    head: np.ndarray
    out_ptr: np.ndarray
    out_arc: np.ndarray
    in_ptr: np.ndarray
    in_arc: np.ndarray

    @classmethod
    def from_entries(cls, n: int, entries: np.ndarray) -> "SparseDigraph":
        """From matrix entries ``(i, j)`` (``a_ij = 1``: arc ``j -> i``), 0-based, unique."""
        entries = np.asarray(entries, np.int64).reshape(-1, 2)
        return cls.from_arcs(n, entries[:, 1], entries[:, 0])

    @classmethod
    def from_arcs(cls, n: int, tail, head) -> "SparseDigraph":
        tail = np.asarray(tail, np.int64)
        head = np.asarray(head, np.int64)
        out_arc = np.argsort(tail, kind="stable")
        in_arc = np.argsort(head, kind="stable")
        out_ptr = np.concatenate([[0], np.cumsum(np.bincount(tail, minlength=n))])
        in_ptr = np.concatenate([[0], np.cumsum(np.bincount(head, minlength=n))])
        return cls(n, tail, head, out_ptr, out_arc, in_ptr, in_arc)

    @property
    def m(self) -> int:
        return len(self.tail)

    def in_degree(self) -> np.ndarray:
        return np.diff(self.in_ptr)

    def out_degree(self) -> np.ndarray:
        return np.diff(self.out_ptr)

    def bfs_order(self, root: int) -> np.ndarray:
        """Agents reachable from ``root`` in breadth-first order (``root`` first)."""
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import breadth_first_order

        g = csr_matrix((np.ones(self.m, np.int8), (self.tail, self.head)), shape=(self.n, self.n))
        return breadth_first_order(g, root, directed=True, return_predecessors=False)

    def lists(self):
        """Python lists of the CSR indexes (fast element access in the search loops)."""
        return (self.tail.tolist(), self.head.tolist(), self.out_ptr.tolist(), self.out_arc.tolist(),
                self.in_ptr.tolist(), self.in_arc.tolist())


@dataclass(frozen=True)
class RootedConnectivity:
    """``k = min_v maxflow(root -> v)``, a cut of ``k`` arcs (``cut_arcs``: arc ids entering
    ``sink_side``), and the certificate: ``order`` (agents after the root in the order used)
    and, per agent of ``order``, ``k`` arc-disjoint walks (lists of arc ids) from the agents
    before it."""

    k: int
    sink_side: tuple[int, ...]
    cut_arcs: tuple[int, ...]
    order: tuple[int, ...]
    walks: tuple[tuple[tuple[int, ...], ...], ...]


class _Residual:
    """Unit-capacity (or capacitated) flow on the arcs of a network, searched backwards."""

    def __init__(self, lists, cap=None):
        self.tail, self.head, self.out_ptr, self.out_arc, self.in_ptr, self.in_arc = lists
        self.flow = [0] * len(self.tail)
        self.cap = cap                           # None: every arc capacity 1
        self.touched: list[int] = []
        self.last_visits = 0

    def reset(self):
        for e in self.touched:
            self.flow[e] = 0
        self.touched = []

    def augment(self, sink, is_source) -> tuple[bool, list[int]]:
        """One augmenting path from a source to ``sink`` (searched backwards, breadth first);
        ``sink`` may be a list of nodes, all on the sink side (a super-sink behind them).
        Returns ``(found, visited)``: ``visited`` is the sink side when none is found."""
        flow, cap, tail, head = self.flow, self.cap, self.tail, self.head
        in_ptr, in_arc, out_ptr, out_arc = self.in_ptr, self.in_arc, self.out_ptr, self.out_arc
        sinks = sink if isinstance(sink, list) else [sink]
        via = dict.fromkeys(sinks)
        self.last_visits = 0
        queue = deque(sinks)
        while queue:
            self.last_visits += 1
            x = queue.popleft()
            for p in range(in_ptr[x], in_ptr[x + 1]):        # arc y -> x with room: y reaches x
                e = in_arc[p]
                y = tail[e]
                if y not in via and flow[e] < (1 if cap is None else cap[e]):
                    via[y] = (e, 1)
                    if is_source(y):
                        return True, self._push(y, via)
                    queue.append(y)
            for p in range(out_ptr[x], out_ptr[x + 1]):      # arc x -> y carrying flow: cancel it
                e = out_arc[p]
                y = head[e]
                if y not in via and flow[e] > 0:
                    via[y] = (e, -1)
                    if is_source(y):
                        return True, self._push(y, via)
                    queue.append(y)
        return False, list(via)

    def upto(self, limit, sink, is_source, budget) -> tuple[int, list[int] | None, int]:
        """Augmenting paths to ``sink``, one at a time, until ``limit`` are found or none is left:
        ``(found, visited, budget left)``, ``visited`` the last search's (the sink side when it
        failed); a negative budget means the work ran out (the caller resets and stops)."""
        found, visited = 0, None
        while found < limit:
            ok, visited = self.augment(sink, is_source)
            budget -= self.last_visits
            if budget < 0 or not ok:
                break
            found += 1
        return found, visited, budget

    def _push(self, start: int, via: dict) -> list[int]:
        x = start
        while via[x] is not None:
            e, sign = via[x]
            self.flow[e] += sign
            self.touched.append(e)
            x = self.head[e] if sign == 1 else self.tail[e]
        return []

    def walks(self, sink: int, is_source, count: int) -> list[list[int]]:
        """``count`` arc-disjoint walks from the sources to ``sink`` along the arcs with flow."""
        left = {}
        for e in set(self.touched):
            if self.flow[e] > 0:
                left.setdefault(self.head[e], []).append(e)
        out = []
        for _ in range(count):
            walk = []
            x = sink
            while True:                                  # in-flow = out-flow off the sources: never stuck
                e = left[x].pop()
                walk.append(e)
                x = self.tail[e]
                if is_source(x):
                    break
            out.append(walk[::-1])
        return out


def rooted_connectivity(g: SparseDigraph, root: int, *, certificate: bool = True) -> RootedConnectivity:
    """``min_v maxflow(root -> v)`` by merged sources in breadth-first order (module docstring).

    An agent the root does not reach gives ``k = 0`` with the unreached agents as the sink
    side (no arc enters it) and no walks."""
    n = g.n
    order = g.bfs_order(root)
    if len(order) < n:
        reached = np.zeros(n, bool)
        reached[order] = True
        return RootedConnectivity(0, tuple(np.flatnonzero(~reached).tolist()), (), (), ())
    if n == 1:
        return RootedConnectivity(0, (), (), (), ())
    lists = g.lists()
    indeg = g.in_degree()
    indeg_masked = indeg.copy()
    indeg_masked[root] = np.iinfo(np.int64).max
    v_min = int(np.argmin(indeg_masked))
    best = int(indeg[v_min])
    best_side: list[int] = [v_min]
    outdeg_root = int(g.out_degree()[root])
    if outdeg_root < best:
        best, best_side = outdeg_root, [v for v in range(n) if v != root]
    res = _Residual(lists)
    in_s = bytearray(n)
    in_s[root] = 1
    is_source = in_s.__getitem__
    rest = order[1:].tolist()
    walks = []
    for v in rest:
        found = 0
        while found < best:
            ok, visited = res.augment(v, is_source)
            if not ok:
                best, best_side = found, visited
                break
            found += 1
        if certificate:
            walks.append(res.walks(v, is_source, found))
        res.reset()
        in_s[v] = 1
    if certificate:                                      # walks found before the minimum dropped: keep k of them
        walks = [tuple(tuple(w) for w in ws[:best]) for ws in walks]
    side = set(best_side)
    head, tail = lists[1], lists[0]
    cut = tuple(sorted(e for x in side for e in g.in_arc[g.in_ptr[x]:g.in_ptr[x + 1]].tolist() if tail[e] not in side))
    return RootedConnectivity(best, tuple(sorted(side)), cut, tuple(rest), tuple(walks) if certificate else ())


def verify_certificate(g: SparseDigraph, root: int, result: RootedConnectivity) -> bool:
    """Check a :class:`RootedConnectivity`: the cut has ``k`` arcs, all entering a sink side
    without the root; ``order`` holds every other agent once; each agent's walks are ``k``
    arc-disjoint walks along arcs of ``g`` from the agents before it to the agent. Together
    these prove ``min_v maxflow(root -> v) = k``."""
    n, k = g.n, result.k
    side = set(result.sink_side)
    if root in side or (n > 1 and not side):
        return False
    tail, head = g.tail, g.head
    entering = {e for x in side for e in g.in_arc[g.in_ptr[x]:g.in_ptr[x + 1]].tolist() if int(tail[e]) not in side}
    if set(result.cut_arcs) != entering or len(entering) != k:
        return False
    if k == 0:
        return True
    if sorted(result.order) != [v for v in range(n) if v != root] or len(result.walks) != len(result.order):
        return False
    before = bytearray(n)
    before[root] = 1
    for v, walks in zip(result.order, result.walks):
        if len(walks) != k:
            return False
        used = set()
        for w in walks:
            if not w or int(head[w[-1]]) != v or not before[int(tail[w[0]])]:
                return False
            for a, b in zip(w, w[1:]):
                if int(head[a]) != int(tail[b]):
                    return False
            if used & set(w) or len(set(w)) != len(w):
                return False
            used |= set(w)
        before[v] = 1
    return True


def _two_copy(g: SparseDigraph) -> _Residual:
    """The two-copy network of :func:`any_root_value` as a residual graph: agent ``v`` is node
    ``v`` in copy 1 (the arcs of ``g`` reversed) and ``n + v`` in copy 2 (the arcs of ``g``),
    unit capacities, and an uncapacitated arc from ``v`` to ``n + v``."""
    n = g.n
    tail = np.concatenate([g.head, n + g.tail, np.arange(n)])       # copy 1 reversed, copy 2, twins
    head = np.concatenate([g.tail, n + g.head, n + np.arange(n)])
    return _Residual(SparseDigraph.from_arcs(2 * n, tail, head).lists(), [1] * (2 * g.m) + [_INF] * n)


def _root_round(g: SparseDigraph, res: _Residual, r: int, best: int, budget: int,
                outside: list[int] = (), quick: _Residual | None = None, k_in: int = 0
                ) -> tuple[int, int, list[int] | None]:
    """``(best, budget left, side)`` after pricing the pairs with ``r`` in ``X`` and the agents
    of ``outside`` in neither set, each flow cut off at the running ``best``; a negative budget
    means the round stopped undecided. Sources: ``r`` (both copies), the copy 2 of ``outside``
    and of the agents before ``y`` in breadth-first order from ``r``; sinks: ``n + y`` and the
    copy 1 of ``outside``. ``side``: when ``best`` dropped, the sink side of the last drop's
    minimum cut (the nodes of the two-copy network that still reach a sink), else ``None``.

    ``quick`` (a residual graph of ``g``) and ``k_in`` (a lower bound on ``d_in(X)`` over the
    sets ``X`` that hold ``r``, miss ``outside`` and are not everything): before the two-copy
    flow, ``maxflow(sources -> y)`` in ``g`` (the sources are agents outside ``Y``, so it is at
    most ``d_in(Y)``) is cut off at ``best - k_in``; when it gets there, ``y`` cannot improve
    ``best`` and its two-copy flow is skipped."""
    n = g.n
    order = _round_order(g, r)
    src = bytearray(2 * n)
    src[r] = src[n + r] = 1                              # r is in X: its copy 2 is on the source side too
    skip = set(outside)
    for p in outside:
        src[n + p] = 1
    is_source = src.__getitem__

    def outside_y(v):                                    # the sources of the quick bound, in g
        return src[n + v]

    sinks = list(outside)
    side = None
    for y in order.tolist():
        if y == r or y in skip:
            continue
        if quick is not None:
            need = best - k_in
            got, _, budget = quick.upto(need, y, outside_y, budget)
            quick.reset()
            if budget < 0:
                return best, budget, side
            if got >= need:
                src[n + y] = 1
                continue
        found, visited, budget = res.upto(best, [n + y] + sinks if sinks else n + y, is_source, budget)
        if budget < 0:
            res.reset()
            return best, budget, side
        if found < best:
            best, side = found, visited
        res.reset()
        src[n + y] = 1
    return best, budget, side


def _reverse_lists(lists):
    """The CSR lists of ``D`` reversed (the same arc ids)."""
    tail, head, out_ptr, out_arc, in_ptr, in_arc = lists
    return head, tail, in_ptr, in_arc, out_ptr, out_arc


def _in_order(g: SparseDigraph, r: int) -> np.ndarray:
    """The agents in breadth-first order from ``r`` in ``D`` reversed (those that reach ``r``,
    nearest first), the others last."""
    order = _flow_kernel().bfs_order(g.n, np.array([r], np.int64), g.in_ptr, g.in_arc, g.tail)
    if len(order) < g.n:
        order = np.concatenate([order, np.setdiff1d(np.arange(g.n), order)])
    return order


def _flow_kernel():
    from reformation.topology import _flow_kernel as kern

    return kern


def _in_connectivity(res: _Residual, r: int, outside, order, best: int, budget: int) -> tuple[int, int]:
    """``(min(best, k_in), budget left)``: ``k_in = min d_in(X)`` over the sets ``X`` that hold
    ``r``, miss ``outside`` and are not everything, ``= min d_out(W)`` over ``W = V \\ X``. In
    ``D`` reversed (``res``), by merged sources: ``min_i maxflow(r, w_1 .. w_{i-1} -> outside,
    w_i)`` over the other agents in ``order`` (any order is exact: a minimum ``W``'s first agent
    in the order has the earlier ones outside it), each flow cut off at the running minimum."""
    src = {r}
    skip = set(outside)
    sinks = list(outside)
    for w in order.tolist():
        if w == r or w in skip:
            continue
        found, _, budget = res.upto(best, [w] + sinks, src.__contains__, budget)
        if budget < 0:
            res.reset()
            return best, budget
        best = min(best, found)
        res.reset()
        src.add(w)
    return best, budget


def _round_order(g: SparseDigraph, r: int) -> np.ndarray:
    """The agents in breadth-first order from ``r``, those ``r`` misses last."""
    order = g.bfs_order(r)
    if len(order) < g.n:
        order = np.concatenate([order, np.setdiff1d(np.arange(g.n), order)])
    return order


def any_root_value(g: SparseDigraph, r: int, k_r: int, *, budget: int | None = None) -> int | None:
    """``min`` over disjoint ``X`` (holding ``r``) and ``Y`` of ``d_in(X) + d_in(Y)`` if it is
    at most ``2 k_r`` (then it is the any-root value ``c``); ``None`` otherwise (module docstring).

    Two-copy network (:func:`_two_copy`): sources ``r`` (copy 1) and the copy-2 nodes of the
    agents before ``y_j`` in breadth-first order from ``r``; sink: ``n + y_j``. ``budget``
    bounds the work (agents visited by the searches, default ``50 (n + m)``): past it the
    answer is ``None``, undecided, rather than a search that may take ``O(n m)``."""
    n = g.n
    indeg = g.in_degree()
    best = int(indeg[r] + min((int(indeg[v]) for v in range(n) if v != r), default=0))
    best, left, _ = _root_round(g, _two_copy(g), r, best, 50 * (n + g.m) if budget is None else budget)
    if left < 0:
        return None
    return best if best <= 2 * k_r else None


@dataclass(frozen=True)
class AnyRootSearch:
    """The result of :func:`any_root_search`: ``c`` (``None`` when the budget ran out), the
    bounds ``low <= c <= high`` it proved, a witness of ``high``, two disjoint non-empty agent
    sets ``x_side`` and ``y_side`` with ``d_in(X) + d_in(Y) = high``
    (:func:`verify_any_root_pair` checks it), the roots processed (``rounds``) and the work
    done (``visits``, agents taken off the search queues)."""

    c: int | None
    low: int
    high: int
    x_side: tuple[int, ...]
    y_side: tuple[int, ...]
    rounds: int
    visits: int


#: The engines of :func:`any_root_search`.
ANY_ROOT_ENGINES = ("compiled", "python")


def any_root_search(g: SparseDigraph, first: int | None = None, *, budget: int | None = None,
                    engine: str = "compiled") -> AnyRootSearch:
    """The any-root value ``c = min {d_in(X) + d_in(Y)}`` over disjoint non-empty ``X, Y``,
    with bounds and a witness pair (:class:`AnyRootSearch`); :func:`any_root_exact` explains
    the search.

    ``engine``: ``"compiled"`` (numba, :mod:`reformation.topology._flow_kernel`; default work
    budget ``max(50 (n + m), 100,000,000)`` agents visited: under a minute at the slowest rate
    measured, 2 million visits a second on a loaded two-core machine at N = 100,000) or
    ``"python"`` (the same search step for step in pure Python, the reference; default budget
    ``max(50 (n + m), 2,000,000)``, seconds). Both visit the same agents in the same order, so
    with the same budget they return the same result, visits included."""
    if engine not in ANY_ROOT_ENGINES:
        raise InputError(f"engine must be one of {', '.join(map(repr, ANY_ROOT_ENGINES))}; got {engine!r}")
    n = g.n
    if first is not None and (isinstance(first, bool) or not isinstance(first, (int, np.integer))
                              or not 0 <= first < max(n, 1)):
        raise InputError(f"first must be an agent index between 0 and {max(n, 1) - 1}; got {first!r}")
    if budget is not None and (isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 0):
        raise InputError(f"budget must be an integer >= 0; got {budget!r}")
    if n < 2:
        return AnyRootSearch(0, 0, 0, (), (), 0, 0)
    indeg = g.in_degree()
    roots = np.argsort(indeg, kind="stable").tolist()
    best = int(indeg[roots[0]] + indeg[roots[1]])        # X = {u}, Y = {v}: the two smallest in-degrees
    x_side, y_side = (roots[0],), (roots[1],)
    alone = indeg + g.out_degree()                       # X = all but v, Y = {v}: d_out(v) + d_in(v)
    v = int(np.argmin(alone))
    if alone[v] < best:
        best, x_side, y_side = int(alone[v]), tuple(u for u in range(n) if u != v), (v,)
    if first is not None:
        roots.remove(int(first))
        roots.insert(0, int(first))
    if budget is None:
        budget = max(50 * (n + g.m), 100_000_000 if engine == "compiled" else 2_000_000)
    total = budget
    search = _CompiledSearch(g) if engine == "compiled" else _PythonSearch(g)
    low = 0
    processed: list[int] = []
    for r in roots:
        if best <= low:                                   # no pair avoiding the processed roots is cheaper
            break
        best, budget, side = search.round(r, best, budget, processed)
        if side is not None:
            x_side, y_side = _pair(n, side)
        if budget < 0:                                    # pairs with a processed root cost >= best,
            return AnyRootSearch(None, min(low, best), best, x_side, y_side, len(processed), total - budget)
        processed.append(r)
        if n - len(processed) < 2:                        # no two disjoint sets avoid the processed roots
            break
        k_p, budget = search.merged(processed, -(-best // 2), budget)
        if budget < 0:                                    # pairs avoiding the earlier roots cost >= low
            return AnyRootSearch(None, min(low, best), best, x_side, y_side, len(processed), total - budget)
        low = max(low, 2 * k_p)
    return AnyRootSearch(best, best, best, x_side, y_side, len(processed), total - budget)


def _pair(n: int, side) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(X, Y)`` from the sink side of a cut of the two-copy network: ``X`` the agents whose
    copy 1 is on the source side, ``Y`` those whose copy 2 is on the sink side."""
    if isinstance(side, np.ndarray):
        t = side.astype(bool)
    else:
        t = np.zeros(2 * n, bool)
        t[list(side)] = True
    return tuple(np.flatnonzero(~t[:n]).tolist()), tuple(np.flatnonzero(t[n:]).tolist())


def verify_any_root_pair(g: SparseDigraph, x_side, y_side, value: int) -> bool:
    """Whether ``x_side`` and ``y_side`` are disjoint non-empty sets of agents with
    ``d_in(X) + d_in(Y) == value``: deleting those arcs leaves two sets that nothing enters,
    hence no spanning arborescence, so ``c <= value``."""
    n = g.n
    x = np.zeros(n, bool)
    y = np.zeros(n, bool)
    xs, ys = np.asarray(x_side, np.int64), np.asarray(y_side, np.int64)
    if not len(xs) or not len(ys) or xs.min() < 0 or ys.min() < 0 or max(xs.max(), ys.max()) >= n:
        return False
    x[xs] = True
    y[ys] = True
    if (x & y).any() or x.sum() != len(xs) or y.sum() != len(ys):
        return False
    entering = int((x[g.head] & ~x[g.tail]).sum() + (y[g.head] & ~y[g.tail]).sum())
    return entering == value


class _PythonSearch:
    """The rounds and the merged-source bound of :func:`any_root_search` in pure Python."""

    def __init__(self, g: SparseDigraph):
        self.g = g
        self.res = _two_copy(g)
        lists = g.lists()
        self.one = _Residual(lists)
        self.rev = _Residual(_reverse_lists(lists))

    def round(self, r, best, budget, outside):
        k_in, budget = _in_connectivity(self.rev, r, outside, _in_order(self.g, r), best, budget)
        if budget < 0:
            return best, budget, None
        return _root_round(self.g, self.res, r, best, budget, outside, self.one, k_in)

    def merged(self, sources, best, budget):
        """``(min(best, k_P), budget left)``, ``k_P = min_v maxflow(P -> v)`` over the agents
        outside ``P = sources``: by merged sources in breadth-first order from ``P``."""
        g = self.g
        order = _bfs_from(g, sources)
        if len(order) < g.n:
            return 0, budget
        indeg = g.in_degree()
        src = bytearray(g.n)
        for p in sources:
            src[p] = 1
        best = min(best, min(int(indeg[v]) for v in order if not src[v]))
        is_source = src.__getitem__
        res = self.one
        for v in order:
            if src[v]:
                continue
            found, _, budget = res.upto(best, v, is_source, budget)
            if budget < 0:
                res.reset()
                return best, budget
            best = min(best, found)
            res.reset()
            src[v] = 1
        return best, budget


def _bfs_from(g: SparseDigraph, starts) -> list[int]:
    """The agents reachable from ``starts``, breadth first (the order of
    ``_flow_kernel.bfs_order``)."""
    head, out_ptr, out_arc = g.head, g.out_ptr, g.out_arc
    seen = bytearray(g.n)
    order = []
    for s in starts:
        if not seen[s]:
            seen[s] = 1
            order.append(s)
    i = 0
    while i < len(order):
        x = order[i]
        i += 1
        for e in out_arc[out_ptr[x]:out_ptr[x + 1]].tolist():
            y = int(head[e])
            if not seen[y]:
                seen[y] = 1
                order.append(y)
    return order


class _CompiledSearch:
    """The same rounds and bound by :mod:`reformation.topology._flow_kernel`."""

    def __init__(self, g: SparseDigraph):
        from reformation.topology import _flow_kernel as kern

        self.kern = kern
        self.g = g
        n = g.n
        tail = np.concatenate([g.head, n + g.tail, np.arange(n)])       # as _two_copy
        head = np.concatenate([g.tail, n + g.head, n + np.arange(n)])
        h = SparseDigraph.from_arcs(2 * n, tail, head)
        cap = np.concatenate([np.ones(2 * g.m, np.int64), np.full(n, _INF, np.int64)])
        self.two = (h.tail, h.head, h.out_ptr, h.out_arc, h.in_ptr, h.in_arc, cap)
        self.two_work = kern.work(2 * n, h.m)
        self.one = (g.tail, g.head, g.out_ptr, g.out_arc, g.in_ptr, g.in_arc, np.ones(g.m, np.int64))
        self.rev = (g.head, g.tail, g.in_ptr, g.in_arc, g.out_ptr, g.out_arc, self.one[-1])
        self.one_work = kern.work(n, g.m)
        self.side = np.zeros(2 * n, np.uint8)

    def round(self, r, best, budget, outside):
        g = self.g
        out = np.asarray(outside, np.int64)
        k_in, budget = self.kern.in_connectivity(g.n, r, out, _in_order(g, r), best, budget, *self.rev,
                                                 *self.one_work)
        if budget < 0:
            return best, int(budget), None
        best, budget, improved = self.kern.root_round(
            g.n, r, _round_order(g, r).astype(np.int64), out, best, budget, k_in,
            *self.two, *self.two_work, *self.one, *self.one_work, self.side)
        return int(best), int(budget), self.side.copy() if improved else None

    def merged(self, sources, best, budget):
        g = self.g
        src = np.asarray(sources, np.int64)
        order = self.kern.bfs_order(g.n, src, g.out_ptr, g.out_arc, g.head)
        if len(order) < g.n:
            return 0, budget
        rest = np.ones(g.n, bool)
        rest[src] = False
        best = min(best, int(g.in_degree()[rest].min()))
        k, budget = self.kern.merged_connectivity(g.n, src, order, best, budget, *self.one, *self.one_work)
        return int(k), int(budget)


def any_root_exact(g: SparseDigraph, first: int | None = None, *, budget: int | None = None,
                   engine: str = "compiled") -> tuple[int | None, int, int]:
    """``(c, low, high)``: the any-root value ``c = min {d_in(X) + d_in(Y)}`` over disjoint
    non-empty ``X, Y`` exactly, or ``None`` with bounds ``low <= c <= high`` when ``budget``
    (agents visited by the searches; the default of :func:`any_root_search`'s ``engine``)
    runs out first.

    The roots ``r_1, r_2, ...`` (``first``, then the agents by increasing in-degree) are taken
    in turn. Round ``i`` finds the cheapest pair with ``r_i`` in ``X`` (or ``Y``: the problem is
    symmetric) and ``r_1 .. r_{i-1}`` in neither set: in the two-copy network of
    :func:`any_root_value`, an earlier root's copy 2 joins the sources (it is outside ``Y``)
    and its copy 1 the sink side (it is outside ``X``). A pair that holds a processed root is
    priced in the round of the first one it holds; a pair that holds none has ``d_in(X) >= k_P``
    and ``d_in(Y) >= k_P``, with ``k_P = min_v maxflow(P -> v)`` over the agents outside the set
    ``P`` of processed roots (merged sources: every path from ``P`` into ``X`` enters ``X``;
    ``k_P`` is at least every ``k_r``, ``r`` in ``P``), so the search stops, exact, once the
    best pair costs at most ``2 k_P``, or when every agent has been a root. ``k_P`` is computed
    cut off at half the best pair, all that the test needs."""
    s = any_root_search(g, first, budget=budget, engine=engine)
    return s.c, s.low, s.high


def sparse_step_bound(g: SparseDigraph, root: int) -> tuple[float, str]:
    """The bound on ``gain * dt`` for a large graph, without an ``N x N`` matrix: ``(bound, kind)``.

    The governing matrix (:func:`reformation.topology.resilience.step_bound_spectral`) is the
    grounded Laplacian when the root has no in-neighbours (a true leader), else the full
    Laplacian without its zero eigenvalue. When the graph is symmetric apart from the root's
    arcs (every link both ways), that matrix is symmetric positive (semi-)definite, its
    eigenvalues real and the exact bound ``min 2 / lambda = 2 / lambda_max``: ``lambda_max`` by ``scipy.sparse.linalg.eigsh``
    (Lanczos, relative tolerance 1e-10); ``kind = "spectral"``. For a directed graph the
    eigenvalues are complex and no sparse solver gives the minimum of ``2 Re(lambda) /
    |lambda|^2`` over all of them with a guarantee: Gershgorin's sufficient ``1 / d_max``
    (``kind = "gershgorin"``)."""
    from scipy.sparse import coo_matrix, diags
    from scipy.sparse.linalg import eigsh

    n = g.n
    indeg = g.in_degree()
    d_max = int(indeg.max()) if n else 0
    if d_max == 0 or n < 2:
        return float("inf"), "spectral"
    grounded = indeg[root] == 0                          # a true leader: the grounded Laplacian governs
    keep = g.head != root if grounded else np.ones(g.m, bool)
    keep &= (g.tail != root) if grounded else True
    tail, head = g.tail[keep], g.head[keep]
    if not np.array_equal(np.sort(head * n + tail), np.sort(tail * n + head)):
        return 1.0 / d_max, "gershgorin"
    index = np.arange(n)
    if grounded:                                         # renumber the agents other than the root
        index = np.cumsum(np.arange(n) != root) - 1
    size = n - 1 if grounded else n
    A = coo_matrix((np.ones(len(tail)), (index[head], index[tail])), shape=(size, size)).tocsr()
    diag = indeg[np.arange(n) != root] if grounded else indeg
    L = diags(diag.astype(float)) - A                    # the root's arcs stay in the degrees
    if size <= 2:
        lam = float(np.linalg.eigvalsh(L.toarray()).max())
    else:
        lam = float(eigsh(L, k=1, which="LA", tol=1e-10, return_eigenvectors=False)[0])
    return 2.0 / lam, "spectral"
