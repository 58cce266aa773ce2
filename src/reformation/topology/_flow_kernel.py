"""Compiled flow searches of :mod:`reformation.topology.flows` (numba).

The same searches as the pure-Python ``flows._Residual`` and ``flows._root_round``, step for
step: augmenting paths found backwards from the sinks, breadth first, arcs into a node
scanned before the arcs out of it in the order of the CSR indexes, the search stopping at
the first source it discovers; every node taken off the queue counts one visit against the
work budget. Same visits, same decisions: the compiled search and the pure-Python one return
the same values, bounds included (``tests/topology/test_flow_kernel.py``).

Networks arrive as arrays: ``tail``, ``head`` (the arcs), ``out_ptr``, ``out_arc``,
``in_ptr``, ``in_arc`` (CSR indexes of the arcs out of and into every node) and ``cap`` (the
capacities). The work arrays (:func:`work`) hold the flow, a visit stamp per node (a node is
visited in the current search when its stamp is the current one: no clearing between
searches), the arc a node was reached by, the queue and the arcs whose flow is not zero.
All loops are iterative (numba's cache does not take recursive functions).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["bfs_order", "in_connectivity", "merged_connectivity", "root_round", "work"]


def work(n_nodes: int, n_arcs: int):
    """Fresh work arrays for a network of ``n_nodes`` nodes and ``n_arcs`` arcs:
    ``(flow, mark, via, queue, dirty, touched, state)``; ``state[0]`` is the visit stamp."""
    return (np.zeros(n_arcs, np.int64), np.zeros(n_nodes, np.int64), np.zeros(n_nodes, np.int64),
            np.zeros(n_nodes, np.int64), np.zeros(n_arcs, np.uint8), np.zeros(max(n_arcs, 1), np.int64),
            np.zeros(2, np.int64))


@njit(cache=True, nogil=True)
def _push(start, via, flow, tail, head, dirty, touched, nt):
    """Push one unit along the path ``via`` records from ``start`` (a source) to a sink;
    returns the new count of ``touched`` arcs."""
    x = start
    while via[x] != 0:
        code = via[x]
        if code > 0:                                     # a forward arc tail -> head with room
            e = code - 1
            flow[e] += 1
            x = head[e]
        else:                                            # an arc carrying flow, cancelled
            e = -code - 1
            flow[e] -= 1
            x = tail[e]
        if dirty[e] == 0:
            dirty[e] = 1
            touched[nt] = e
            nt += 1
    return nt


@njit(cache=True, nogil=True)
def _augment(sinks, n_sinks, is_src, tail, head, out_ptr, out_arc, in_ptr, in_arc, cap,
             flow, mark, stamp, via, queue, dirty, touched, nt):
    """One augmenting path from a source to one of ``sinks[:n_sinks]``, searched backwards:
    ``(found, visits, nt)``. When none is found the nodes stamped ``stamp`` are the sink side."""
    qt = 0
    for i in range(n_sinks):
        s = sinks[i]
        mark[s] = stamp
        via[s] = 0
        queue[qt] = s
        qt += 1
    qh = 0
    visits = 0
    while qh < qt:
        x = queue[qh]
        qh += 1
        visits += 1
        for p in range(in_ptr[x], in_ptr[x + 1]):        # arc y -> x with room: y reaches x
            e = in_arc[p]
            y = tail[e]
            if mark[y] != stamp and flow[e] < cap[e]:
                mark[y] = stamp
                via[y] = e + 1
                if is_src[y]:
                    return True, visits, _push(y, via, flow, tail, head, dirty, touched, nt)
                queue[qt] = y
                qt += 1
        for p in range(out_ptr[x], out_ptr[x + 1]):      # arc x -> y carrying flow: cancel it
            e = out_arc[p]
            y = head[e]
            if mark[y] != stamp and flow[e] > 0:
                mark[y] = stamp
                via[y] = -(e + 1)
                if is_src[y]:
                    return True, visits, _push(y, via, flow, tail, head, dirty, touched, nt)
                queue[qt] = y
                qt += 1
    return False, visits, nt


@njit(cache=True, nogil=True)
def _reset(flow, dirty, touched, nt):
    for i in range(nt):
        e = touched[i]
        flow[e] = 0
        dirty[e] = 0
    return 0


@njit(cache=True, nogil=True)
def _flow_upto(limit, sinks, n_sinks, src, tail, head, out_ptr, out_arc, in_ptr, in_arc, cap, flow, mark, stamp,
               via, queue, dirty, touched, nt, budget):
    """Augmenting paths from ``src`` to ``sinks``, one at a time, until ``limit`` are found or
    none is left: ``(found, stamp, nt, budget left)``; a negative budget means the work ran out
    (the caller resets the flow and stops)."""
    found = 0
    while found < limit:
        stamp += 1
        ok, visits, nt = _augment(sinks, n_sinks, src, tail, head, out_ptr, out_arc, in_ptr, in_arc, cap,
                                  flow, mark, stamp, via, queue, dirty, touched, nt)
        budget -= visits
        if budget < 0 or not ok:
            break
        found += 1
    return found, stamp, nt, budget


@njit(cache=True, nogil=True)
def root_round(n, r, order, outside, best, budget, k_in,
               tail, head, out_ptr, out_arc, in_ptr, in_arc, cap, flow, mark, via, queue, dirty, touched, state,
               d_tail, d_head, d_out_ptr, d_out_arc, d_in_ptr, d_in_arc, d_cap, d_flow, d_mark, d_via, d_queue,
               d_dirty, d_touched, d_state, side):
    """``flows._root_round``: the pairs with ``r`` in ``X`` and the agents of ``outside`` in
    neither set, each flow cut off at the running ``best``, in the two-copy network (``2 n``
    nodes; the first network) after the quick bound in ``D`` (the second network): with ``k_in``
    a lower bound on ``d_in(X)``, an agent ``y`` whose ``maxflow_D(sources -> y)`` reaches
    ``best - k_in`` cannot improve ``best``. Returns ``(best, budget left, improved)``; a
    negative budget means undecided. When ``best`` drops, ``side`` gets the sink side of that
    flow's minimum cut (1 on the nodes that still reach the sink in the residual network)."""
    src = np.zeros(2 * n, np.uint8)
    skip = np.zeros(n, np.uint8)
    src[r] = 1
    src[n + r] = 1
    n_out = len(outside)
    sinks = np.empty(n_out + 1, np.int64)
    for i in range(n_out):
        p = outside[i]
        src[n + p] = 1
        skip[p] = 1
        sinks[i + 1] = p
    d_src = src[n:]                                      # agents outside Y: the sources of the quick bound
    d_sink = np.empty(1, np.int64)
    improved = False
    nt = 0
    d_nt = 0
    stamp = state[0]
    d_stamp = d_state[0]
    for j in range(len(order)):
        y = order[j]
        if y == r or skip[y]:
            continue
        need = best - k_in                               # d_in(Y) >= need rules y out
        d_sink[0] = y
        quick, d_stamp, d_nt, budget = _flow_upto(need, d_sink, 1, d_src, d_tail, d_head, d_out_ptr, d_out_arc,
                                                  d_in_ptr, d_in_arc, d_cap, d_flow, d_mark, d_stamp, d_via,
                                                  d_queue, d_dirty, d_touched, d_nt, budget)
        d_nt = _reset(d_flow, d_dirty, d_touched, d_nt)
        if budget < 0:
            state[0] = stamp
            d_state[0] = d_stamp
            return best, budget, improved
        if quick >= need:
            src[n + y] = 1
            continue
        sinks[0] = n + y
        found, stamp, nt, budget = _flow_upto(best, sinks, n_out + 1, src, tail, head, out_ptr, out_arc, in_ptr,
                                              in_arc, cap, flow, mark, stamp, via, queue, dirty, touched, nt, budget)
        if budget < 0:
            nt = _reset(flow, dirty, touched, nt)
            state[0] = stamp
            d_state[0] = d_stamp
            return best, budget, improved
        if found < best:                                 # the last search failed: its stamps are the sink side
            best = found
            improved = True
            for v in range(2 * n):
                side[v] = 1 if mark[v] == stamp else 0
        nt = _reset(flow, dirty, touched, nt)
        src[n + y] = 1
    state[0] = stamp
    d_state[0] = d_stamp
    return best, budget, improved


@njit(cache=True, nogil=True)
def _merged_scan(order, src, skip, sinks, n_sinks, best, budget, tail, head, out_ptr, out_arc, in_ptr, in_arc,
                 cap, flow, mark, via, queue, dirty, touched, state):
    """The merged-source scan of :func:`in_connectivity` and :func:`merged_connectivity`: for
    each agent ``w`` of ``order`` neither a source nor skipped, ``maxflow(src -> w and
    sinks[1:n_sinks])`` cut off at the running ``best``, then ``w`` joins the sources.
    Returns ``(best, budget left)``; a negative budget means undecided."""
    nt = 0
    stamp = state[0]
    for j in range(len(order)):
        w = order[j]
        if src[w] or skip[w]:
            continue
        sinks[0] = w
        found, stamp, nt, budget = _flow_upto(best, sinks, n_sinks, src, tail, head, out_ptr, out_arc, in_ptr,
                                              in_arc, cap, flow, mark, stamp, via, queue, dirty, touched, nt, budget)
        if budget < 0:
            nt = _reset(flow, dirty, touched, nt)
            state[0] = stamp
            return best, budget
        if found < best:
            best = found
        nt = _reset(flow, dirty, touched, nt)
        src[w] = 1
    state[0] = stamp
    return best, budget


@njit(cache=True, nogil=True)
def in_connectivity(n, r, outside, order, best, budget, tail, head, out_ptr, out_arc, in_ptr, in_arc, cap,
                    flow, mark, via, queue, dirty, touched, state):
    """``min(best, min d_out(W))`` over the sets ``W`` that hold ``outside`` and some agent and
    miss ``r``, in the network given, which is ``D`` reversed (so ``d_out`` in ``D`` is the flow
    from ``r``'s side here): by merged sources, ``min_i maxflow(r, w_1 .. w_{i-1} -> outside,
    w_i)`` over ``order`` (breadth first from ``r`` here, ``outside`` skipped), each flow cut
    off at the running minimum. Returns ``(value, budget left)``; a negative budget means
    undecided."""
    src = np.zeros(n, np.uint8)
    skip = np.zeros(n, np.uint8)
    src[r] = 1
    n_out = len(outside)
    sinks = np.empty(n_out + 1, np.int64)
    for i in range(n_out):
        skip[outside[i]] = 1
        sinks[i + 1] = outside[i]
    return _merged_scan(order, src, skip, sinks, n_out + 1, best, budget, tail, head, out_ptr, out_arc, in_ptr,
                        in_arc, cap, flow, mark, via, queue, dirty, touched, state)


@njit(cache=True, nogil=True)
def merged_connectivity(n, sources, order, best, budget, tail, head, out_ptr, out_arc, in_ptr, in_arc, cap,
                        flow, mark, via, queue, dirty, touched, state):
    """``min(best, min_v maxflow(sources -> v))`` over the agents ``v`` of ``order`` outside
    ``sources`` (a breadth-first order from them), by merged sources, each flow cut off at the
    running minimum. Returns ``(value, budget left)``; a negative budget means undecided."""
    src = np.zeros(n, np.uint8)
    for i in range(len(sources)):
        src[sources[i]] = 1
    return _merged_scan(order, src, np.zeros(n, np.uint8), np.empty(1, np.int64), 1, best, budget, tail, head,
                        out_ptr, out_arc, in_ptr, in_arc, cap, flow, mark, via, queue, dirty, touched, state)


@njit(cache=True, nogil=True)
def bfs_order(n, starts, out_ptr, out_arc, head):
    """The agents reachable from ``starts``, breadth first (``starts`` first, then the arcs
    out of every agent in the order of the CSR index)."""
    seen = np.zeros(n, np.uint8)
    order = np.empty(n, np.int64)
    qt = 0
    for i in range(len(starts)):
        s = starts[i]
        if seen[s] == 0:
            seen[s] = 1
            order[qt] = s
            qt += 1
    qh = 0
    while qh < qt:
        x = order[qh]
        qh += 1
        for p in range(out_ptr[x], out_ptr[x + 1]):
            y = head[out_arc[p]]
            if seen[y] == 0:
                seen[y] = 1
                order[qt] = y
                qt += 1
    return order[:qt]
