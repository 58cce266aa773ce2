"""Prescribed motions: obstacle motion models and the leader's reference.

One vectorised model serves both. A *track* is one of

* ``static``: ``p(t) = p0``;
* ``linear``: ``p(t) = p0 + v * max(t - t0, 0)`` (constant velocity from ``t0``);
* ``circular``: ``p(t) = c + rho (cos(w t + phi), sin(w t + phi))``, the exact circle
  (the paper's circular obstacle is ``c = (7.6, 7)``, ``rho = 0.4``, ``w = 1``, ``phi = 0``);
* ``polyline``: along waypoints at constant speed from ``t0``; stops at the last
  waypoint, or loops back to the first when ``loop`` is set.

Shapes (``B`` batch, ``K`` tracks, ``W`` waypoints, padded):

==========  ===========  ==================================
field       shape        meaning
==========  ===========  ==================================
kind        (K,) int     index into :data:`KINDS`
origin      (B, K, 2)    p0 (static, linear), unused otherwise
velocity    (B, K, 2)    v (linear)
center      (B, K, 2)    c (circular)
radius      (B, K)       rho (circular)
omega       (B, K)       w, rad/s (circular)
phase       (B, K)       phi, rad (circular)
start_time  (B, K)       t0 (linear, polyline)
speed       (B, K)       polyline speed
vertices    (K, W, 2)    polyline vertices (closing vertex appended when looping)
loop        (K,) bool    polyline loops
==========  ===========  ==================================
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["KINDS", "Tracks", "make_tracks", "evaluate"]

KINDS = ("static", "linear", "circular", "polyline")
STATIC, LINEAR, CIRCULAR, POLYLINE = range(4)


@dataclass(frozen=True)
class Tracks:
    kind: np.ndarray
    origin: np.ndarray
    velocity: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    start_time: np.ndarray
    speed: np.ndarray
    vertices: np.ndarray
    loop: np.ndarray

    @property
    def count(self) -> int:
        return int(self.kind.shape[0])

    @cached_property
    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(seg (K, W-1, 2), seg_len (K, W-1), cum (K, W))`` of the polylines, computed once:
        the segments, their lengths and the arc length at each vertex."""
        seg = np.diff(self.vertices, axis=1)
        seg_len = np.linalg.norm(seg, axis=-1)
        cum = np.concatenate([np.zeros((self.count, 1)), np.cumsum(seg_len, axis=1)], axis=1)
        return seg, seg_len, cum

    @property
    def batch(self) -> int:
        return int(self.origin.shape[0])


def make_tracks(specs: list[dict], batch: int = 1) -> Tracks:
    """Build :class:`Tracks` from validated per-track dicts (see ``scenario.py``).

    Each dict has ``kind`` and that kind's fields; values may carry a leading batch
    axis (per-episode randomisation) or not (broadcast to ``batch``).
    """
    k = len(specs)
    width = max([len(s.get("waypoints", ())) + bool(s.get("loop", False)) for s in specs] + [1])

    def field(name, default, tail):
        vals = [np.broadcast_to(np.asarray(s.get(name, default), float), (batch, *tail)) for s in specs]
        return np.stack(vals, axis=1) if vals else np.zeros((batch, 0, *tail))

    vertices = np.zeros((k, width, 2))
    for n, s in enumerate(specs):
        wp = np.asarray(s.get("waypoints", [s.get("origin", (0.0, 0.0))]), float).reshape(-1, 2)
        if s.get("loop", False):
            wp = np.vstack([wp, wp[:1]])
        vertices[n, : len(wp)] = wp
        vertices[n, len(wp) :] = wp[-1]
    return Tracks(
        kind=np.array([KINDS.index(s["kind"]) for s in specs], dtype=np.intp),
        origin=field("origin", (0.0, 0.0), (2,)),
        velocity=field("velocity", (0.0, 0.0), (2,)),
        center=field("center", (0.0, 0.0), (2,)),
        radius=field("radius", 0.0, ()),
        omega=field("omega", 0.0, ()),
        phase=field("phase", 0.0, ()),
        start_time=field("start_time", 0.0, ()),
        speed=field("speed", 0.0, ()),
        vertices=vertices,
        loop=np.array([bool(s.get("loop", False)) for s in specs], dtype=bool),
    )


def _clock(t):
    """``t`` as it broadcasts against ``(B, K)`` arrays: a float, or ``(B,)`` times as ``(B, 1)``."""
    return t if np.ndim(t) == 0 else np.asarray(t, float)[:, None]


def _polyline(tracks: Tracks, t) -> tuple[np.ndarray, np.ndarray]:
    seg, seg_len, cum = tracks.segments                         # (K, W-1, 2), (K, W-1), (K, W)
    t = _clock(t)
    total = cum[:, -1]                                          # (K,)
    s = tracks.speed * np.maximum(t - tracks.start_time, 0.0)   # (B, K)
    moving = (t >= tracks.start_time) & (tracks.speed > 0)
    looped = np.where(total > 0, np.mod(s, np.where(total > 0, total, 1.0)), 0.0)
    s = np.where(tracks.loop, looped, np.minimum(s, total))
    moving &= tracks.loop | (s < total)
    if seg.shape[1] == 0:
        pos = np.broadcast_to(tracks.vertices[:, 0], s.shape + (2,)).copy()
        return pos, np.zeros_like(pos)
    idx = np.minimum((s[..., None] >= cum[None, :, 1:]).sum(-1), seg.shape[1] - 1)  # (B, K)
    kk = np.arange(tracks.count)[None, :]
    length = seg_len[kk, idx]
    direction = np.divide(seg[kk, idx], length[..., None], out=np.zeros(s.shape + (2,)), where=length[..., None] > 0)
    pos = tracks.vertices[kk, idx] + (s - cum[kk, idx])[..., None] * direction
    vel = np.where(moving[..., None], tracks.speed[..., None] * direction, 0.0)
    return pos, vel


def evaluate(tracks: Tracks, t) -> tuple[np.ndarray, np.ndarray]:
    """Exact position and velocity of every track at time ``t``: two ``(B, K, 2)`` arrays.

    ``t`` is one time for every episode, or ``(B,)`` times, one per episode (episodes on
    their own clocks, as a vector environment's after an autoreset); tracks of batch 1 are
    then evaluated at each of the ``B`` times."""
    if np.ndim(t) == 0:
        pos = np.array(tracks.origin)                       # static
    else:
        pos = np.broadcast_to(tracks.origin, (len(t),) + tracks.origin.shape[1:]).copy()
    vel = np.zeros_like(pos)
    t_all = t
    t = _clock(t)
    present = set(tracks.kind.tolist())                     # evaluate only the kinds in use
    if LINEAR in present:
        sel = tracks.kind == LINEAR
        elapsed = np.maximum(t - tracks.start_time[:, sel], 0.0)[..., None]
        pos[:, sel] = tracks.origin[:, sel] + tracks.velocity[:, sel] * elapsed
        vel[:, sel] = np.where((t >= tracks.start_time[:, sel])[..., None], tracks.velocity[:, sel], 0.0)
    if CIRCULAR in present:
        sel = tracks.kind == CIRCULAR
        angle = (tracks.omega[:, sel] * t + tracks.phase[:, sel])[..., None]
        rho = tracks.radius[:, sel][..., None]
        pos[:, sel] = tracks.center[:, sel] + rho * np.concatenate([np.cos(angle), np.sin(angle)], axis=-1)
        vel[:, sel] = (rho * tracks.omega[:, sel][..., None]) * np.concatenate([-np.sin(angle), np.cos(angle)], axis=-1)
    if POLYLINE in present:
        sel = tracks.kind == POLYLINE
        poly_pos, poly_vel = _polyline(tracks, t_all)
        pos[:, sel] = poly_pos[:, sel]
        vel[:, sel] = poly_vel[:, sel]
    return pos, vel
