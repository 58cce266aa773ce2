"""Neighbour search for large swarms: the pairs within a radius, through a KD-tree.

The dense reference computes every distance (``B x Na x Nb``); the tree path
(:class:`scipy.spatial.cKDTree`, one tree per episode on the larger set, queried with the
points of the smaller one) touches only the candidates near each point, so its cost grows
with ``Na + Nb`` and the number of pairs found rather than with ``Na x Nb``.

Both paths return the same pairs in the same order: candidates from the tree are taken in a
slightly inflated radius and then filtered with the distance the dense path computes,
``sqrt(dx^2 + dy^2)`` of ``b[j] - a[i]``, so a pair exactly on the radius is in or out
identically (``tests/test_spatial.py``).

Pairs are ``(episode, i, j)`` index arrays sorted by ``(episode, i, j)``; ``key`` gives the
flat index ``(episode * Na + i) * Nb + j`` they are sorted by.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from reformation.geometry import norm2

__all__ = ["Pairs", "pairs_within", "pairs_within_dense", "self_pairs_within", "self_pairs_within_dense",
           "nearest_distance", "nearest_distance_dense", "use_tree"]

# A tree pays off once the dense pair count is this large (measured: benchmarks/bench_swarm.py).
TREE_MIN_PAIRS = 20_000


def use_tree(mode: str, n_a: int, n_b: int) -> bool:
    """Whether ``mode`` (``"dense"``, ``"tree"`` or ``"auto"``) takes the tree for an
    ``n_a x n_b`` search."""
    if mode == "auto":
        return n_a * n_b >= TREE_MIN_PAIRS
    return mode == "tree"


@dataclass(frozen=True)
class Pairs:
    """Pairs ``(episode[k], i[k], j[k])`` sorted by that triple, with their distances."""

    episode: np.ndarray     # (P,) int64
    i: np.ndarray           # (P,) int64, index into the first set
    j: np.ndarray           # (P,) int64, index into the second set
    distance: np.ndarray    # (P,) float

    def key(self, n_a: int, n_b: int) -> np.ndarray:
        return (self.episode * n_a + self.i) * n_b + self.j

    def __len__(self) -> int:
        return len(self.episode)


def _empty() -> Pairs:
    z = np.zeros(0, np.int64)
    return Pairs(z, z, z, np.zeros(0))


def _finish(a, b, e, i, j, radius) -> Pairs:
    """Exact filter (the dense path's distance) and the sort by (episode, i, j)."""
    d = norm2(b[e, j] - a[e, i])
    keep = d <= radius
    e, i, j, d = e[keep], i[keep], j[keep], d[keep]
    order = np.argsort((e * a.shape[1] + i) * b.shape[1] + j, kind="stable")
    return Pairs(e[order], i[order], j[order], d[order])


def _flatten(lists) -> tuple[np.ndarray, np.ndarray]:
    """Owner index and member of each entry of a list of index lists."""
    counts = np.fromiter(map(len, lists), np.int64, len(lists))
    members = np.fromiter((x for lst in lists for x in lst), np.int64, int(counts.sum()))
    return np.repeat(np.arange(len(lists)), counts), members


def _inflated(radius: float) -> float:
    return radius * (1 + 1e-9) + 1e-12


def pairs_within_dense(a: np.ndarray, b: np.ndarray, radius: float) -> Pairs:
    """Reference: every ``(episode, i, j)`` with ``|b[e, j] - a[e, i]| <= radius`` from the full
    ``(B, Na, Nb)`` distance array."""
    d = norm2(b[:, None] - a[:, :, None])
    e, i, j = np.nonzero(d <= radius)
    return Pairs(e.astype(np.int64), i.astype(np.int64), j.astype(np.int64), d[e, i, j])


def pairs_within(a: np.ndarray, b: np.ndarray, radius: float, *, mode: str = "auto") -> Pairs:
    """The pairs of ``a`` ``(B, Na, 2)`` and ``b`` ``(B, Nb, 2)`` within ``radius``, per episode.

    ``mode``: ``"tree"`` (KD-tree), ``"dense"`` (the reference) or ``"auto"`` (by size).
    """
    B, na, nb = a.shape[0], a.shape[1], b.shape[1]
    if not use_tree(mode, na, nb):
        return pairs_within_dense(a, b, radius)
    if na == 0 or nb == 0:
        return _empty()
    r = _inflated(radius)
    es, is_, js = [], [], []
    for e in range(B):
        big_is_a = na >= nb
        tree = cKDTree(a[e] if big_is_a else b[e], balanced_tree=False, compact_nodes=False, leafsize=32)
        owner, member = _flatten(tree.query_ball_point(b[e] if big_is_a else a[e], r, return_sorted=False))
        i, j = (member, owner) if big_is_a else (owner, member)
        es.append(np.full(len(i), e, np.int64))
        is_.append(i)
        js.append(j)
    return _finish(a, b, np.concatenate(es), np.concatenate(is_), np.concatenate(js), radius)


def self_pairs_within_dense(a: np.ndarray, radius: float) -> Pairs:
    """Reference: every ``(episode, i, j)``, ``i < j``, with ``|a[e, j] - a[e, i]| <= radius``."""
    n = a.shape[1]
    iu, ju = np.triu_indices(n, 1)
    d = norm2(a[:, ju] - a[:, iu])
    e, k = np.nonzero(d <= radius)
    return Pairs(e.astype(np.int64), iu[k].astype(np.int64), ju[k].astype(np.int64), d[e, k])


def self_pairs_within(a: np.ndarray, radius: float, *, mode: str = "auto") -> Pairs:
    """The unordered pairs ``i < j`` of ``a`` ``(B, N, 2)`` within ``radius``, per episode."""
    B, n = a.shape[:2]
    if not use_tree(mode, n, n):
        return self_pairs_within_dense(a, radius)
    r = _inflated(radius)
    es, is_, js = [], [], []
    for e in range(B):
        tree = cKDTree(a[e], balanced_tree=False, compact_nodes=False, leafsize=32)
        ij = tree.query_pairs(r, output_type="ndarray").astype(np.int64)
        i, j = np.minimum(ij[:, 0], ij[:, 1]), np.maximum(ij[:, 0], ij[:, 1])
        es.append(np.full(len(i), e, np.int64))
        is_.append(i)
        js.append(j)
    if not es:
        return _empty()
    return _finish(a, a, np.concatenate(es), np.concatenate(is_), np.concatenate(js), radius)


def nearest_distance_dense(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Reference: ``(B, Na)`` distance from each point of ``a`` to the nearest of ``b``."""
    if b.shape[1] == 0:
        return np.full(a.shape[:2], np.inf)
    return norm2(b[:, None] - a[:, :, None]).min(axis=2)


def nearest_distance(a: np.ndarray, b: np.ndarray, *, mode: str = "auto") -> np.ndarray:
    """``(B, Na)`` distance from each point of ``a`` to the nearest point of ``b`` (``inf`` if
    ``b`` is empty); the distance is recomputed as the dense path computes it."""
    B, na, nb = a.shape[0], a.shape[1], b.shape[1]
    if not use_tree(mode, na, nb) or nb == 0 or na == 0:
        return nearest_distance_dense(a, b)
    out = np.empty((B, na))
    for e in range(B):
        _, j = cKDTree(b[e]).query(a[e], k=1)
        out[e] = norm2(b[e, j] - a[e])
    return out
