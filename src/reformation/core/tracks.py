"""Prescribed motions: obstacle motion models and the leader's reference.

One vectorised model serves both. A *track* is one of

* ``static``: ``p(t) = p0``;
* ``linear``: ``p(t) = p0 + v * max(t - t0, 0)`` (constant velocity from ``t0``);
* ``circular``: ``p(t) = c + rho (cos(w t + phi), sin(w t + phi))``, the exact circle
  (the paper's circular obstacle is ``c = (7.6, 7)``, ``rho = 0.4``, ``w = 1``, ``phi = 0``);
* ``polyline``: along waypoints at constant speed from ``t0``; stops at the last
  waypoint, or loops back to the first when ``loop`` is set (a patrol, back and forth, is the
  polyline out and back, looping);
* ``profile``: a piecewise-constant velocity from ``t0``: ``v_j`` for ``d_j`` seconds each,
  then at rest, or the whole profile again from where it ended when ``loop`` is set (a seeded
  random walk is a profile of ``speed`` in random directions, a new one every ``period``);
* ``sampled``: positions and velocities at every step ``t_k = k dt`` of the run, computed
  when the model is built: any of the above that *bounces* off the walls (``bounce``), its
  displacement over each step reflected at every wall it meets (:func:`bounce_path`).
  Between steps the position is interpolated linearly, the velocity held.

Shapes (``B`` batch, ``K`` tracks, ``W`` waypoints, ``P`` profile pieces, ``T`` samples, padded):

==============  ==============  ==========================================
field           shape           meaning
==============  ==============  ==========================================
kind            (K,) int        index into :data:`KINDS`
origin          (B, K, 2)       p0 (static, linear, profile)
velocity        (B, K, 2)       v (linear)
center          (B, K, 2)       c (circular)
radius          (B, K)          rho (circular)
omega           (B, K)          w, rad/s (circular)
phase           (B, K)          phi, rad (circular)
start_time      (B, K)          t0 (linear, polyline, profile)
speed           (B, K)          polyline speed
vertices        (K, W, 2)       polyline vertices (closing vertex appended when looping)
loop            (K,) bool       polyline or profile loops
piece_velocity  (K, P, 2)       profile: v_j
knot_time       (K, P + 1)      profile: the time from t0 at which piece j starts (then the end)
knot_offset     (K, P + 1, 2)   profile: the displacement from p0 at those times
pieces          (K,) int        profile: P of the track
samples         (1 or B, K, T, 2)  sampled: positions at t_k
sample_velocity (1 or B, K, T, 2)  sampled: velocities at t_k
sample_dt       float           sampled: dt
==============  ==============  ==========================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["KINDS", "Tracks", "make_tracks", "evaluate", "bounce_path", "random_walk_profile"]

KINDS = ("static", "linear", "circular", "polyline", "profile", "sampled")
STATIC, LINEAR, CIRCULAR, POLYLINE, PROFILE, SAMPLED = range(6)
#: Bounces handled within one step before the rest of the step is given up (a corner).
MAX_BOUNCES_PER_STEP = 8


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
    piece_velocity: np.ndarray | None = None
    knot_time: np.ndarray | None = None
    knot_offset: np.ndarray | None = None
    pieces: np.ndarray | None = None
    samples: np.ndarray | None = None
    sample_velocity: np.ndarray | None = None
    sample_dt: float = 0.0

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


def random_walk_profile(speed: float, period: float, seed: int, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """``(velocities (P, 2), durations (P,))``: a seeded random walk as a velocity profile, ``speed``
    in a direction drawn uniformly in ``[0, 2 pi)`` for each ``period`` (``numpy.random.default_rng(seed)``,
    one ``uniform`` draw per piece), enough pieces to cover ``duration``.

    >>> v, d = random_walk_profile(0.5, 2.0, 7, 5.0)
    >>> v.shape, d.tolist(), bool(np.allclose(np.hypot(*v.T), 0.5))
    ((3, 2), [2.0, 2.0, 2.0], True)
    """
    count = max(1, int(np.ceil(duration / period - 1e-9)))
    heading = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, count)
    return speed * np.stack([np.cos(heading), np.sin(heading)], axis=1), np.full(count, float(period))


def make_tracks(specs: list[dict], batch: int = 1, *, dt: float | None = None, steps: int | None = None,
                walls=None) -> Tracks:
    """Build :class:`Tracks` from validated per-track dicts (see ``scenario.py``).

    Each dict has ``kind`` and that kind's fields; values may carry a leading batch
    axis (per-episode randomisation) or not (broadcast to ``batch``). Kinds: those of
    :data:`KINDS` but ``sampled``, and ``random_walk`` (``speed``, ``period``, ``seed``: a
    :func:`random_walk_profile`). A spec with ``bounce`` and a ``walls``
    (:class:`reformation.core.walls.Walls`) becomes ``sampled``, which needs the run's ``dt``
    and ``steps`` (a random walk needs them too, for its length).
    """
    specs = [_profile_spec(s, dt, steps) if s["kind"] == "random_walk" else s for s in specs]
    k = len(specs)
    polyline = [s["kind"] == "polyline" for s in specs]
    width = max([len(s.get("waypoints", ())) + bool(s.get("loop", False) and p) for s, p in zip(specs, polyline)]
                + [1])

    def field(name, default, tail):
        vals = [np.broadcast_to(np.asarray(s.get(name, default), float), (batch, *tail)) for s in specs]
        return np.stack(vals, axis=1) if vals else np.zeros((batch, 0, *tail))

    vertices = np.zeros((k, width, 2))
    for n, (s, p) in enumerate(zip(specs, polyline)):
        wp = np.asarray(s.get("waypoints", [(0.0, 0.0)]) if p else [(0.0, 0.0)], float).reshape(-1, 2)
        if p and s.get("loop", False):
            wp = np.vstack([wp, wp[:1]])
        vertices[n, : len(wp)] = wp
        vertices[n, len(wp) :] = wp[-1]
    pieces = np.array([len(s.get("durations", ())) if s["kind"] == "profile" else 0 for s in specs], np.intp)
    P = max(int(pieces.max()) if k else 0, 1)
    piece_velocity = np.zeros((k, P, 2))
    knot_time = np.zeros((k, P + 1))
    knot_offset = np.zeros((k, P + 1, 2))
    for n, s in enumerate(specs):
        if s["kind"] != "profile":
            continue
        v = np.asarray(s["velocities"], float).reshape(-1, 2)
        d = np.asarray(s["durations"], float).reshape(-1)
        piece_velocity[n, : len(d)] = v
        knot_time[n, 1 : len(d) + 1] = np.cumsum(d)
        knot_time[n, len(d) + 1 :] = knot_time[n, len(d)]
        knot_offset[n, 1 : len(d) + 1] = np.cumsum(v * d[:, None], axis=0)
        knot_offset[n, len(d) + 1 :] = knot_offset[n, len(d)]
    tracks = Tracks(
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
        piece_velocity=piece_velocity, knot_time=knot_time, knot_offset=knot_offset, pieces=pieces,
    )
    bouncing = [n for n, s in enumerate(specs) if s.get("bounce") and s["kind"] != "static"]
    if bouncing and walls is not None and walls.count:
        if dt is None or steps is None:
            raise ValueError("a track that bounces off walls needs the run's dt and steps")
        tracks = _bounced(tracks, bouncing, dt, steps, walls)
    return tracks


def _profile_spec(spec: dict, dt, steps) -> dict:
    """A ``random_walk`` spec as the ``profile`` it is, covering the run."""
    if dt is None or steps is None:
        raise ValueError("a random_walk track needs the run's dt and steps (its length)")
    horizon = max(steps * dt - float(np.max(spec.get("start_time", 0.0))), 0.0) + 2 * dt
    v, d = random_walk_profile(float(spec["speed"]), float(spec["period"]), int(spec.get("seed", 0)), horizon)
    out = {key: value for key, value in spec.items() if key not in ("speed", "period", "seed")}
    return {**out, "kind": "profile", "velocities": v, "durations": d, "loop": False}


def _bounced(tracks: Tracks, bouncing: list[int], dt: float, steps: int, walls) -> Tracks:
    """``tracks`` with the tracks ``bouncing`` replaced by their bounced samples (kind ``sampled``)."""
    T = steps + 2                                        # t_0 .. t_{steps + 1}: interpolation up to the end
    times = np.arange(T) * dt
    B = tracks.batch
    pos = np.empty((T, B, tracks.count, 2))
    vel = np.empty((T, B, tracks.count, 2))
    for k, t in enumerate(times):
        pos[k], vel[k] = evaluate(tracks, float(t))
    samples = np.zeros((B, tracks.count, T, 2))
    sample_velocity = np.zeros((B, tracks.count, T, 2))
    cols = np.asarray(bouncing)
    p, v = bounce_path(pos[:, :, cols].reshape(T, -1, 2), vel[:, :, cols].reshape(T, -1, 2), walls)
    samples[:, cols] = p.reshape(T, B, len(cols), 2).transpose(1, 2, 0, 3)
    sample_velocity[:, cols] = v.reshape(T, B, len(cols), 2).transpose(1, 2, 0, 3)
    kind = tracks.kind.copy()
    kind[cols] = SAMPLED
    return dataclasses.replace(tracks, kind=kind, samples=samples, sample_velocity=sample_velocity, sample_dt=float(dt))


def bounce_path(positions: np.ndarray, velocities: np.ndarray, walls) -> tuple[np.ndarray, np.ndarray]:
    """A scripted path made to bounce off ``walls``: ``positions``, ``velocities`` ``(T, R, 2)``
    of ``R`` points at the steps of a run, the same shapes back.

    Step ``k`` moves the point by its scripted displacement ``positions[k + 1] - positions[k]``
    seen through ``F_k``, the product of the reflections so far (``I`` at first): where the
    move meets a wall's surface (:func:`reformation.core.walls.first_hit`) the point stops
    there, ``F`` takes the reflection about the surface's normal ``n`` (``I - 2 n n^T``) and
    the rest of the move continues reflected, up to :data:`MAX_BOUNCES_PER_STEP` times. The
    velocity at step ``k`` is ``F_k`` times the scripted one: the pattern goes on mirrored. A
    path that meets no wall is the scripted one, to rounding (its steps added up). The point
    must start outside every wall."""
    from reformation.core.walls import first_hit

    T, R, _ = positions.shape
    out_pos = np.empty_like(positions)
    out_vel = np.empty_like(velocities)
    x = positions[0].copy()
    F = np.broadcast_to(np.eye(2), (R, 2, 2)).copy()
    for k in range(T):
        out_pos[k] = x
        out_vel[k] = np.einsum("rij,rj->ri", F, velocities[k])
        if k == T - 1:
            break
        d = np.einsum("rij,rj->ri", F, positions[k + 1] - positions[k])
        live = np.arange(R)
        for _ in range(MAX_BOUNCES_PER_STEP):
            if not live.size:
                break
            s, normal = first_hit(x[live], d[live], walls)
            hit = s <= 1.0
            free = live[~hit]
            x[free] += d[free]
            if not hit.any():
                break
            rows, s, n = live[hit], s[hit], normal[hit]
            rest = (1.0 - s)[:, None] * d[rows]
            x[rows] += s[:, None] * d[rows] + 1e-9 * (1.0 + np.abs(x[rows]).max(axis=1))[:, None] * n
            reflect = np.eye(2)[None] - 2.0 * n[:, :, None] * n[:, None, :]
            F[rows] = np.einsum("rij,rjk->rik", reflect, F[rows])
            d[rows] = np.einsum("rij,rj->ri", reflect, rest)
            live = rows
    return out_pos, out_vel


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
    if PROFILE in present:
        sel = tracks.kind == PROFILE
        p_pos, p_vel = _profile(tracks, sel, t)
        pos[:, sel] = p_pos
        vel[:, sel] = p_vel
    if SAMPLED in present:
        sel = tracks.kind == SAMPLED
        s_pos, s_vel = _sampled(tracks, sel, t_all)
        pos[:, sel] = s_pos
        vel[:, sel] = s_vel
    return pos, vel


def _profile(tracks: Tracks, sel: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
    """The profile tracks ``sel`` at ``t`` (a float or ``(B, 1)`` times)."""
    n = tracks.pieces[sel]                                          # (Ks,)
    rows = np.arange(int(sel.sum()))
    knots = tracks.knot_time[sel]                                   # (Ks, P + 1)
    total = knots[rows, n]
    end = tracks.knot_offset[sel][rows, n]                          # (Ks, 2)
    tau = np.maximum(t - tracks.start_time[:, sel], 0.0)            # (B, Ks)
    started = t >= tracks.start_time[:, sel]
    loop = tracks.loop[sel]
    cycles = np.where(loop & (total > 0), np.floor(tau / np.where(total > 0, total, 1.0)), 0.0)
    tau = tau - cycles * total
    over = ~loop & (tau >= total)
    j = np.minimum((tau[..., None] >= knots[None, :, 1:]).sum(-1), n - 1)      # (B, Ks)
    j = np.maximum(j, 0)
    kk = rows[None, :]
    v = tracks.piece_velocity[sel][kk, j]                           # (B, Ks, 2)
    into = np.where(over, total, tau) - knots[kk, j]
    pos = tracks.origin[:, sel] + cycles[..., None] * end + tracks.knot_offset[sel][kk, j] + into[..., None] * v
    pos = np.where(over[..., None], tracks.origin[:, sel] + end, pos)
    vel = np.where((started & ~over)[..., None], v, 0.0)
    return pos, vel


def _sampled(tracks: Tracks, sel: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
    """The sampled tracks ``sel`` at ``t``: the samples at ``t = k dt``, linear between them."""
    samples, velocity = tracks.samples[:, sel], tracks.sample_velocity[:, sel]       # (1 or B, Ks, T, 2)
    T = samples.shape[2]
    at = np.asarray(t, float) / tracks.sample_dt
    k = np.clip(np.floor(at + 1e-9).astype(np.intp), 0, T - 2)
    frac = np.clip(at - k, 0.0, 1.0)
    frac = np.where(np.abs(frac) < 1e-9, 0.0, frac)
    if np.ndim(t) == 0:
        p0, p1, v = samples[:, :, k], samples[:, :, k + 1], velocity[:, :, k]
        pos = p0 + frac * (p1 - p0) if frac else p0.copy()
        return np.broadcast_to(pos, (tracks.batch, *pos.shape[1:])).copy(), np.broadcast_to(v, pos.shape).copy()
    k, frac = k.reshape(-1), frac.reshape(-1)                        # (B,) clocks of their own
    B = len(k)
    pick = lambda a: np.broadcast_to(a, (B, *a.shape[1:]))[np.arange(B), :, k]      # noqa: E731
    p0 = pick(samples)
    p1 = np.broadcast_to(samples, (B, *samples.shape[1:]))[np.arange(B), :, k + 1]
    return p0 + frac[:, None, None] * (p1 - p0), pick(velocity)
