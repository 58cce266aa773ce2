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
from typing import TYPE_CHECKING

import numpy as np

from reformation.core.geometry import norm2
from reformation.core.sizes import use_tree

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

__all__ = ["Pairs", "pairs_within", "pairs_within_dense", "self_pairs_within", "self_pairs_within_dense",
           "nearest_distance", "nearest_distance_dense", "use_tree"]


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


def _kdtree(points: np.ndarray, **options) -> cKDTree:
    """``scipy.spatial.cKDTree(points, **options)``, scipy.spatial imported on first use: it is
    a third of ``import reformation`` (0.25 s of 0.62 s), which every fresh process pays."""
    from scipy.spatial import cKDTree

    return cKDTree(points, **options)


def _tree(points: np.ndarray) -> cKDTree:
    """A tree for one query: unbalanced and uncompacted builds twice as fast (measured)."""
    return _kdtree(points, balanced_tree=False, compact_nodes=False, leafsize=32)


def _per_episode(B: int, pairs_of) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(episode, i, j)`` from ``pairs_of(e) -> (i, j)`` for each episode, concatenated."""
    found = [pairs_of(e) for e in range(B)]
    if not found:
        z = np.zeros(0, np.int64)
        return z, z, z
    episode = np.concatenate([np.full(len(i), e, np.int64) for e, (i, _) in enumerate(found)])
    return (episode, np.concatenate([i for i, _ in found]).astype(np.int64),
            np.concatenate([j for _, j in found]).astype(np.int64))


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
    big_is_a = na >= nb                     # the tree on the larger set, queried with the smaller

    def pairs_of(e):
        owner, member = _flatten(_tree(a[e] if big_is_a else b[e]).query_ball_point(
            b[e] if big_is_a else a[e], r, return_sorted=False))
        return (member, owner) if big_is_a else (owner, member)

    return _finish(a, b, *_per_episode(B, pairs_of), radius)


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

    def pairs_of(e):
        ij = _tree(a[e]).query_pairs(r, output_type="ndarray").astype(np.int64)
        return ij.min(axis=1), ij.max(axis=1)

    return _finish(a, a, *_per_episode(B, pairs_of), radius)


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
        _, j = _kdtree(b[e]).query(a[e], k=1)
        out[e] = norm2(b[e, j] - a[e])
    return out


# --- neighbour lists (Verlet lists) for per-step metrics --------------------------------
#
# A per-step query of a large tree costs more than the whole simulation step. Distances
# change by at most how far the points moved, so candidates found once within a radius
# enlarged by a skin stay a superset of the pairs that matter until some point has moved
# more than the skin (Verlet, Phys. Rev. 159, 98, 1967; the neighbour lists of molecular
# dynamics). Each step then only measures the candidates, exactly as the dense path does.


class SelfPairList:
    """The pairs ``i < j`` of one point set within a radius, from a list rebuilt only when
    needed. ``pairs(a, radius)`` equals :func:`self_pairs_within_dense` ``(a, radius)``."""

    def __init__(self, skin: float = 0.5, mode: str = "tree"):
        self.skin, self.mode = float(skin), mode
        self.ref = None
        self.built_radius = -1.0
        self.candidates = None
        self.rebuilds = 0

    def pairs(self, a: np.ndarray, radius: float) -> Pairs:
        same = self.ref is not None and self.ref.shape == a.shape
        moved = float(norm2(a - self.ref).max(initial=0.0)) if same else np.inf
        if moved > self.skin or radius > self.built_radius:
            # a pair within radius now was within radius + 2 * skin when the list was built
            # (inflated: the two distances are rounded, and the bound must hold for the rounded ones)
            c = self.candidates = self_pairs_within(a, _inflated(radius + 2 * self.skin), mode=self.mode)
            self.flat = (c.episode * a.shape[1] + c.i, c.episode * a.shape[1] + c.j)
            self.ref, self.built_radius = a.copy(), radius
            self.rebuilds += 1
        c, flat = self.candidates, a.reshape(-1, 2)
        d = norm2(np.take(flat, self.flat[1], axis=0) - np.take(flat, self.flat[0], axis=0))
        keep = d <= radius
        return Pairs(c.episode[keep], c.i[keep], c.j[keep], d[keep])


class NearestList:
    """Each point's nearest other-set point and the pairs within a contact radius, from a
    list rebuilt only when needed. ``update(a, b, contact_radius)`` returns ``(nearest,
    contacts)``: ``nearest`` equals :func:`nearest_distance_dense` ``(a, b)`` and ``contacts``
    :func:`pairs_within_dense` ``(a, b, contact_radius)``."""

    def __init__(self, skin: float = 0.5):
        self.skin = float(skin)
        self.ref_a = self.ref_b = None
        self.built_contact = -1.0
        self.rebuilds = 0

    def _build(self, a, b, contact_radius, k: int = 8):
        def pairs_of(e):
            tree = _kdtree(b[e])
            # the k nearest of each point cover its candidates unless the k-th is within too
            kk = min(k, b.shape[1])
            dist, idx = tree.query(a[e], k=kk)
            dist, idx = dist.reshape(len(a[e]), kk), idx.reshape(len(a[e]), kk)
            near = norm2(b[e][idx[:, 0]] - a[e])
            # the nearest point now, and any contact now, was within this radius at the build
            radius = _inflated(1.0) * (np.maximum(near, contact_radius) + 2 * self.skin) + 1e-12
            inside = dist <= radius[:, None]
            more = np.flatnonzero(inside[:, -1]) if kk < b.shape[1] else np.zeros(0, np.int64)
            inside[more] = False
            owner, member = np.nonzero(inside)
            member = idx[owner, member]
            if more.size:        # crowded points: all within their radius, by ball query
                o2, m2 = _flatten(tree.query_ball_point(a[e][more], radius[more], return_sorted=False))
                owner, member = np.concatenate([owner, more[o2]]), np.concatenate([member, m2])
            return owner, member

        e, i, j = _per_episode(a.shape[0], pairs_of)
        order = np.lexsort((j, i, e))
        self.e, self.i, self.j = e[order], i[order], j[order]
        self.flat_a, self.flat_b = self.e * a.shape[1] + self.i, self.e * b.shape[1] + self.j
        self.starts = np.flatnonzero(np.r_[True, self.flat_a[1:] != self.flat_a[:-1]])
        self.ref_a, self.ref_b, self.built_contact = a.copy(), b.copy(), contact_radius
        self.rebuilds += 1

    def update(self, a: np.ndarray, b: np.ndarray, contact_radius: float):
        B, na, nb = a.shape[0], a.shape[1], b.shape[1]
        if nb == 0 or na == 0:
            return nearest_distance_dense(a, b), _empty()
        if self.ref_a is None or self.ref_a.shape != a.shape or self.ref_b.shape != b.shape:
            moved = np.inf
        else:
            moved = float(norm2(a - self.ref_a).max(initial=0.0) + norm2(b - self.ref_b).max(initial=0.0))
        if moved > self.skin or contact_radius > self.built_contact:
            self._build(a, b, contact_radius)
        d = norm2(np.take(b.reshape(-1, 2), self.flat_b, axis=0) - np.take(a.reshape(-1, 2), self.flat_a, axis=0))
        near = np.minimum.reduceat(d, self.starts).reshape(B, na)    # every point has a candidate
        keep = d <= contact_radius
        return near, Pairs(self.e[keep], self.i[keep], self.j[keep], d[keep])
