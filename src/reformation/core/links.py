"""Communication links and whitelist recovery, eq. (11).

The real-time adjacency is ``A'(k) = A o 1[d_ij(k) <= R_c]`` (the paper's memoryless
rule): a link of the initial adjacency ``A`` is down while its agents are farther apart
than the communication range and is re-admitted as soon as they are back in range.
Nothing outside ``A`` is ever admitted: the state lives on the arcs of ``A`` only, so
``A'(k) <= A`` holds by construction (and is tested).

Options beyond the paper: hysteresis ``h`` (break above ``R_c``, restore only at or
below ``R_c - h``) and a dwell time (a down link is restored only after it has met the
restore condition for ``dwell_steps`` consecutive steps).

Shapes: ``arcs`` ``(E, 2)`` (receiver i, sender j); ``up`` and ``streak`` ``(B, E)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


__all__ = ["LinkState", "arc_lengths", "init_links", "update_links", "dense_adjacency", "link_pairs", "links_down"]


@dataclass(frozen=True)
class LinkState:
    up: np.ndarray       # (B, E) bool: a'_ij for each arc of A
    streak: np.ndarray   # (B, E) int: consecutive steps a down arc met the restore condition


def arc_lengths(positions: np.ndarray, arcs: np.ndarray, *, pairs: np.ndarray | None = None,
                link_of_arc: np.ndarray | None = None) -> np.ndarray:
    """Distances ``d_ij`` on the arcs only, ``(B, E)``: cost linear in the number of links.

    With ``pairs`` and ``link_of_arc`` (from :func:`link_pairs`) each unordered pair is measured
    once and copied to its arcs (``d_ij = d_ji`` exactly: the squares of ``x_i - x_j`` and
    ``x_j - x_i`` are the same numbers)."""
    if pairs is not None and link_of_arc is not None:
        return np.take(arc_lengths(positions, pairs), link_of_arc, axis=1)
    d = np.take(positions, arcs[:, 0], axis=1)            # np.take: ~5x faster than fancy indexing here
    d -= np.take(positions, arcs[:, 1], axis=1)
    d *= d
    return np.sqrt(d[..., 0] + d[..., 1])


def init_links(positions: np.ndarray, arcs: np.ndarray, *, comm_range: float) -> LinkState:
    up = arc_lengths(positions, arcs) <= comm_range
    return LinkState(up=up, streak=np.zeros(up.shape, dtype=np.int64))


def update_links(
    state: LinkState,
    positions: np.ndarray,
    arcs: np.ndarray,
    *,
    comm_range: float,
    hysteresis: float = 0.0,
    dwell_steps: int = 0,
    pairs: np.ndarray | None = None,
    link_of_arc: np.ndarray | None = None,
) -> LinkState:
    """One step of eq. (11) with optional hysteresis and dwell time (``pairs``, ``link_of_arc``:
    see :func:`arc_lengths`)."""
    d = arc_lengths(positions, arcs, pairs=pairs, link_of_arc=link_of_arc)
    if hysteresis == 0 and dwell_steps == 0:          # the paper's memoryless rule
        return LinkState(up=d <= comm_range, streak=state.streak)
    restorable = d <= comm_range - hysteresis
    streak = np.where(~state.up & restorable, state.streak + 1, 0)
    restore = ~state.up & restorable & (streak > dwell_steps)
    up = np.where(state.up, d <= comm_range, restore)
    return LinkState(up=up, streak=np.where(up, 0, streak))


def dense_adjacency(up: np.ndarray, arcs: np.ndarray, n_agents: int) -> np.ndarray:
    """``A'(k)`` as a dense ``(B, N, N)`` 0/1 array (for figures and tests)."""
    out = np.zeros((up.shape[0], n_agents, n_agents), dtype=np.int8)
    out[:, arcs[:, 0], arcs[:, 1]] = up
    return out


def link_pairs(arcs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unordered links of ``A``: ``pairs`` ``(L, 2)`` with i < j, and ``arc_link`` ``(E,)``
    mapping each arc to its link (a bidirectional link owns two arcs)."""
    lo = np.minimum(arcs[:, 0], arcs[:, 1])
    hi = np.maximum(arcs[:, 0], arcs[:, 1])
    m = int(hi.max()) + 1 if len(arcs) else 0
    if len(arcs) and lo.min() >= 0 and m <= 2**31:
        # one int64 key per pair, lo * m + hi, sorts as (lo, hi) does: a 1-D unique, ~10x faster
        # than np.unique(axis=0) (which sorts rows as opaque bytes), same pairs, same inverse
        keys, arc_link = np.unique(lo.astype(np.int64) * m + hi, return_inverse=True)
        pairs = np.stack([keys // m, keys % m], axis=1).astype(lo.dtype, copy=False)
        return pairs, arc_link.reshape(-1)
    pairs, arc_link = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    return pairs.reshape(-1, 2), arc_link.reshape(-1)


def links_down(up: np.ndarray, link_of_arc: np.ndarray, n_links: int) -> np.ndarray:
    """Which links are down, ``(..., L)`` from arc states ``up`` ``(..., E)``: a link is
    down while any of its arcs is."""
    lead = up.shape[:-1]
    out = np.zeros((*lead, n_links), bool)
    if up.shape[-1] == 0:
        return out
    rows, arcs_down = np.nonzero(~up.reshape(-1, up.shape[-1]))   # down arcs are few: mark their links
    out.reshape(-1, n_links)[rows, link_of_arc[arcs_down]] = True
    return out
