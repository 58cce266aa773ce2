"""Consensus formation law, eq. (2), and the formation error.

Arrays carry a leading batch axis ``B``:

=================  ============  =============================================
name               shape         meaning
=================  ============  =============================================
positions          (B, N, 2)     agent positions p_i
offsets            (N, 2)        formation slots Delta_i relative to the leader
arcs               (E, 2) int    arc e = (i, j): a_ij = 1, agent j sends to i
arc_active         (B, E) bool   real-time adjacency A'(k) restricted to arcs
=================  ============  =============================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reformation.core import sizes
from reformation.core.geometry import norm2, sum_by_index


__all__ = ["arcs_from_adjacency", "formation_velocity", "dense_consensus_velocity", "formation_error", "scatter_add",
           "ConsensusOperator", "consensus_operator", "admitted_consensus_velocity"]


@dataclass(frozen=True)
class ConsensusOperator:
    """``A`` as a sparse ``(N, N)`` matrix and the in-degrees, for eq. (2) in large swarms:
    ``u = eps (A xi - D xi)`` with every arc up is one sparse product; the arcs that are
    down are then taken back out one by one (they are few)."""

    matrix: object          # scipy.sparse.csr_matrix, a_ij
    degree: np.ndarray      # (N,) in-degree
    indptr: np.ndarray      # (N + 1,) the arcs of receiver i are arcs[indptr[i]:indptr[i + 1]]
    dense: np.ndarray | None = None   # (N, N) A - D for small N: one broadcast matmul over B


def consensus_operator(arcs: np.ndarray, n: int) -> ConsensusOperator:
    from scipy.sparse import csr_matrix

    w = csr_matrix((np.ones(len(arcs)), (arcs[:, 0], arcs[:, 1])), shape=(n, n))
    counts = np.bincount(arcs[:, 0], minlength=n)
    if len(arcs) > 1 and not np.all(np.diff(arcs[:, 0] * n + arcs[:, 1]) > 0):
        raise ValueError("consensus_operator needs the arcs sorted row-major, each once")
    dense = w.toarray() - np.diag(counts) if n <= sizes.CONSENSUS_DENSE_MAX_AGENTS else None
    return ConsensusOperator(matrix=w, degree=counts.astype(float), indptr=np.r_[0, np.cumsum(counts)], dense=dense)


def arcs_from_adjacency(adjacency: np.ndarray) -> np.ndarray:
    """Arc list ``(E, 2)`` of ``(receiver i, sender j)`` for every ``a_ij = 1``, row-major."""
    i, j = np.nonzero(np.asarray(adjacency))
    return np.stack([i, j], axis=1).astype(np.intp)


def scatter_add(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """Sum ``values`` of shape ``(B, E, D)`` into ``(B, n, D)`` by ``index`` ``(E,)``.

    Sorted ``index`` (the arcs of A, row-major): ``np.add.reduceat`` over the segments;
    otherwise one ``np.bincount`` over flattened (batch, target, component) indices. No
    Python loop over arcs either way, and much faster than ``np.add.at``.
    """
    b, e, d = values.shape
    if e == 0:
        return np.zeros((b, n, d))
    if np.all(index[1:] >= index[:-1]):
        # sorted targets (arcs of A come row-major): segment sums, no index arrays to build
        starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
        out = np.zeros((b, n, d))
        out[:, index[starts]] = np.add.reduceat(values, starts, axis=1)
        return out
    flat = (np.arange(b)[:, None, None] * n + index[None, :, None]) * d + np.arange(d)[None, None, :]
    out = np.bincount(flat.ravel(), weights=values.ravel(), minlength=b * n * d)
    return out.reshape(b, n, d)


def formation_velocity(
    positions: np.ndarray,
    offsets: np.ndarray,
    arcs: np.ndarray,
    arc_active: np.ndarray,
    *,
    gain: float,
    received: np.ndarray | None = None,
    operator: ConsensusOperator | None = None,
) -> np.ndarray:
    """Eq. (2) over the real-time adjacency: ``u_i = eps * sum_j a'_ij (p_j - p_i - r_ij)``.

    ``r_ij = Delta_j - Delta_i`` (docs/paper.md, eq. 2), so the summand is the disagreement
    ``xi_j - xi_i`` of the formation references ``xi = p - Delta``. ``received``
    ``(B, E, 2)``, if given, is the ``xi_j`` each arc delivered (delayed, held: see
    ``communication.py``); by default the senders' current ones. Returns a velocity
    ``(B, N, 2)``; the explicit Euler step multiplies it by ``dt``. ``operator`` (from
    :func:`consensus_operator`, for the same ``arcs``) takes the operator path: every arc up
    as one product, the arcs down taken back out (equal to the arc sums up to rounding:
    ``tests/test_swarm.py``).
    """
    n = positions.shape[1]
    if arcs.shape[0] == 0:
        return np.zeros_like(positions)
    shifted = positions - offsets[None]          # xi_i = p_i - Delta_i
    i, j = arcs[:, 0], arcs[:, 1]
    if received is None and operator is not None:
        if operator.dense is None:
            return gain * _operator_velocity(shifted, arcs, arc_active, operator)
        # a small formation: the sums over the arcs in arc order, eq. (2) as written, which is
        # also the compiled engine's order (a matrix product's rounding differs in the last bit,
        # and a sensitive closed loop, a saturated unicycle, amplifies that)
    elif received is None and n <= sizes.CONSENSUS_DENSE_MAX_AGENTS and np.unique(i * n + j).size == i.size:
        # small formations (arcs without repeats): the real-time adjacency as dense
        # (B, N, N) weights, one matmul
        w = np.zeros((positions.shape[0], n, n))
        w[:, i, j] = arc_active
        return gain * (w @ shifted - w.sum(axis=2)[..., None] * shifted)
    sender = np.take(shifted, j, axis=1) if received is None else received
    term = (sender - np.take(shifted, i, axis=1)) * arc_active[..., None]
    return gain * scatter_add(term, i, n)


def _operator_velocity(shifted, arcs, arc_active, operator):
    """``sum_j a'_ij (xi_j - xi_i)``: ``A xi - D xi`` for the receivers whose arcs are all up;
    the receivers with an arc down (few) summed over their arcs again, as the arc-sum path
    does, so a receiver with every arc down gets exactly 0."""
    B, n, _ = shifted.shape
    if operator.dense is not None:
        out = operator.dense @ shifted                                # (N, N) @ (B, N, 2)
    else:
        cols = shifted.transpose(1, 0, 2).reshape(n, 2 * B)         # episodes side by side
        out = (operator.matrix @ cols).reshape(n, B, 2).transpose(1, 0, 2) - operator.degree[None, :, None] * shifted
    down_b, down_e = np.nonzero(~np.asarray(arc_active, dtype=bool))     # no copy for a bool array
    if down_b.size:
        keys = down_b * n + arcs[down_e, 0]          # flat (episode, receiver), already sorted: nonzero
        rows = keys[np.r_[True, keys[1:] != keys[:-1]]]  # runs row-major and the arcs are sorted by receiver
        rb, ri = np.divmod(rows, n)
        start, counts = operator.indptr[ri], operator.indptr[ri + 1] - operator.indptr[ri]
        owner = np.repeat(np.arange(len(rows)), counts)
        e = np.repeat(start, counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        b = rb[owner]
        term = (shifted[b, arcs[e, 1]] - shifted[b, arcs[e, 0]]) * arc_active[b, e][:, None]
        flat = out.reshape(B * n, 2)
        flat[rows] = sum_by_index(owner, term, len(rows))
        out = flat.reshape(B, n, 2)
    return out


def dense_consensus_velocity(xi_self: np.ndarray, xi_others: np.ndarray, admitted: np.ndarray, *, gain: float) -> np.ndarray:
    """``eps * sum_k admitted_ik (xi_k - xi_i)`` over a dense admission mask.

    ``xi_self`` ``(B, N, 2)``, ``xi_others`` ``(B, K, 2)``, ``admitted`` ``(B, N, K)``: the
    extra terms an ``open`` trust policy adds (links outside A, intruders).
    """
    w = admitted.astype(float)
    return gain * (np.einsum("bnk,bkd->bnd", w, xi_others) - w.sum(axis=2)[..., None] * xi_self)


def admitted_consensus_velocity(xi_self: np.ndarray, xi_others: np.ndarray, admitted, *, gain: float) -> np.ndarray:
    """:func:`dense_consensus_velocity` over admitted pairs: ``admitted`` has ``episode``,
    ``i`` (receiver) and ``j`` (sender, an index into ``xi_others``) arrays, e.g. a
    :class:`reformation.core.spatial.Pairs`. Cost linear in the number of pairs."""
    B, n, _ = xi_self.shape
    term = xi_others[admitted.episode, admitted.j] - xi_self[admitted.episode, admitted.i]
    flat = admitted.episode * n + admitted.i
    return gain * sum_by_index(flat, term, B * n).reshape(B, n, 2)


def formation_error(positions: np.ndarray, offsets: np.ndarray, leader) -> np.ndarray:
    """Per-agent error ``|p_i - p_leader - Delta_i|``, shape ``(B, N)``; ``leader``: an int,
    or ``(N,)`` each agent's own leader (several formations: measured from its own)."""
    if np.ndim(leader):
        leader = np.asarray(leader)
        return norm2(positions - positions[:, leader] - (offsets - offsets[leader])[None])
    rel = positions - positions[:, leader : leader + 1] - (offsets - offsets[leader])[None]
    return norm2(rel)
