"""Optimal Reciprocal Collision Avoidance (ORCA), vectorised over all agents of a batch.

The construction follows van den Berg, Guy, Lin and Manocha (ISRR 2011) and the RVO2
library (``Agent::computeNewVelocity``, ``linearProgram1/2/3``); the comments name the RVO2
function each block mirrors. Every agent of every batch element solves its own LP at the same
time: the incremental algorithms iterate over the constraint index ``k = 0..K-1`` with masks
(``K = M + max_neighbors``), never over agents.

A line is ``(point, direction)``; the permitted half-plane lies to its left:
``det(direction, point - v) <= 0``.

Array shapes of the public functions (``A`` agents solved at once, ``K`` lines):

=========  =========  ===============================================
name       shape      meaning
=========  =========  ===============================================
point      (A, K, 2)  a point on each ORCA line, m/s
direction  (A, K, 2)  unit direction of each line
valid      (A, K)     the line exists (padding is ``False``)
result     (A, 2)     the new velocity, m/s
fail       (A,)       index of the first line LP2 could not satisfy, K if none
=========  =========  ===============================================

Internally the kernels work on components in line-major layout, ``px, py, dx, dy, valid``
each ``(K, A)``, so that line ``k`` of every agent is one contiguous row; the public
functions convert. :func:`solve_orca_lp` first packs each agent's valid lines to the front
(order kept) and drops the all-padding tail, which changes no result: LP2 and LP3 skip
invalid lines, and the bounds of LP1 ignore them.

Neighbours (:func:`neighbors`) come from a dense distance matrix for small swarms and from a
KD-tree (``scipy.spatial.cKDTree``) above ``reformation.core.sizes.ORCA_TREE_MIN_AGENTS``
agents; both give the same neighbours in the same order. :func:`orca_step` is RVO2's ``doStep``
(current and preferred velocities apart); :class:`ORCALaw` uses the same kernels, the current
velocity from its :class:`~reformation.avoidance.base.LawContext` where the dynamics keeps one,
else the nominal velocity as both.

This module is the readable reference. :mod:`reformation.avoidance._orca_kernel` computes the
same per agent, compiled by numba (grid neighbours, the same lines and LPs in the same
arithmetic, agents in parallel over numba's threads); :func:`orca_velocity`, :func:`orca_step`
(``engine``) and :meth:`ORCALaw.velocity` (:data:`LAW_ENGINE`) take it where numba imports
(``auto``), :func:`kernel_engine` says why not otherwise. ``tests/test_orca_kernel.py`` checks
the two agree (to the bit on the machines tested).
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass, field

import numpy as np

from reformation.config.registry import register
from reformation.core import sizes
from reformation.avoidance.base import AvoidanceLaw, LawContext, dense_perception
from reformation.config.validation import number, one_of, optional

__all__ = ["ORCALaw", "orca_lines", "wall_lines", "linear_program2", "linear_program3", "solve_orca_lp", "neighbors",
           "orca_velocity", "orca_step", "kernel_engine"]

# RVO2's RVO_EPSILON (float32, 1e-5), tightened for float64: lines whose directions have a
# cross product at most this are treated as parallel.
_EPS = 1e-12

# neighbors(method="auto") uses the KD-tree when an episode has more agents than this
# (benchmarks/bench_orca.py measures the crossover; see docs/laws.md).


def _det(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


# --- ORCA lines (RVO2 computeNewVelocity, the agent part) -------------------------------------


def _lines_xy(rx, ry, vx, vy, cx, cy, combined_radius, time_horizon, time_step, responsibility):
    """:func:`orca_lines` on components (arrays of one shape, or broadcastable).

    Returns ``px, py, dx, dy, valid``; ``valid`` is ``None`` where every line is valid (no
    two discs overlap). As RVO2, divisions by a vector's length multiply by its inverse."""
    R = combined_radius
    r_sq = R * R
    dist_sq = rx * rx + ry * ry
    collide = dist_sq <= r_sq
    any_collide = bool(collide.any())
    # w: the truncated-cone case uses the cut-off circle of time tau; overlapping discs use
    # the circle of time time_step (RVO2 computes w anew there).
    inv_t = np.where(collide, 1.0 / time_step, 1.0 / time_horizon) if any_collide else 1.0 / time_horizon
    wx = vx - inv_t * rx
    wy = vy - inv_t * ry
    w_sq = wx * wx + wy * wy
    w_len = np.sqrt(w_sq)
    dot1 = wx * rx + wy * ry
    circle = (dot1 < 0) & (dot1 * dot1 > r_sq * w_sq)        # project on the cut-off circle
    with np.errstate(divide="ignore", invalid="ignore"):
        # w = 0 only off the circle case (dot1 < 0 there) or for overlapping discs, whose
        # line is then dropped: the inf and nan it makes are never selected.
        if any_collide:
            circle |= collide
        n_circle = np.count_nonzero(circle)
        if n_circle or circle.size == 0:
            inv_w = 1.0 / w_len
            unit_x = wx * inv_w
            unit_y = wy * inv_w
            scale = R * inv_t - w_len                          # u = scale * unit_w
            cdx, cdy, cux, cuy = unit_y, -unit_x, scale * unit_x, scale * unit_y
        if n_circle < circle.size:
            # Legs: the left one where det(p, w) > 0, else the right one. (det - 5e-324 is
            # negative at det = 0 and keeps every other sign: copysign is then det > 0.)
            leg = np.sqrt(np.maximum(dist_sq - r_sq, 0.0) if any_collide else dist_sq - r_sq)
            signed_leg = np.copysign(leg, (rx * wy - ry * wx) - 5e-324)
            inv_d = 1.0 / dist_sq
            lx = (signed_leg * rx - R * ry) * inv_d
            ly = (R * rx + signed_leg * ry) * inv_d
            along = vx * lx + vy * ly                          # u = (v . d) d - v
            ldx, ldy, lux, luy = lx, ly, along * lx - vx, along * ly - vy
        if n_circle == circle.size:                            # every pair on its cut-off circle
            dx, dy, ux, uy = cdx, cdy, cux, cuy
        elif n_circle == 0:
            dx, dy, ux, uy = ldx, ldy, lux, luy
        else:
            dx, dy = np.where(circle, cdx, ldx), np.where(circle, cdy, ldy)
            ux, uy = np.where(circle, cux, lux), np.where(circle, cuy, luy)
    px = cx + responsibility * ux
    py = cy + responsibility * uy
    valid = (~collide | (w_len > 0)) if any_collide else None
    return px, py, dx, dy, valid


def orca_lines(rel_pos, rel_vel, velocity, combined_radius, time_horizon, time_step, responsibility):
    """ORCA half-planes of one agent against one other disc (RVO2 ``computeNewVelocity``).

    Parameters
    ----------
    rel_pos : ndarray, shape (..., 2)
        Other minus self position, m.
    rel_vel : ndarray, shape (..., 2)
        Self minus other velocity, m/s.
    velocity : ndarray, shape (..., 2)
        The agent's current velocity, m/s.
    combined_radius : float
        Sum of the two radii, m.
    time_horizon : float
        ``tau``, s: collisions within ``tau`` are avoided.
    time_step : float
        The ``w`` of the overlapping case: project on the cut-off circle of time ``time_step``.
    responsibility : float or ndarray, shape (...)
        Share of the velocity change this agent takes: 1/2 reciprocal, 1 against an obstacle.

    Returns
    -------
    point, direction : ndarray, shape (..., 2)
        The line ``point = velocity + responsibility * u`` with the permitted side on its left.
    valid : ndarray of bool, shape (...)
        False where the two discs overlap with ``rel_vel = rel_pos / time_step`` exactly
        (``w = 0``: no direction is defined; the line is dropped).
    """
    rel_pos, rel_vel, velocity = np.broadcast_arrays(np.asarray(rel_pos, float), np.asarray(rel_vel, float),
                                                     np.asarray(velocity, float))
    px, py, dx, dy, valid = _lines_xy(rel_pos[..., 0], rel_pos[..., 1], rel_vel[..., 0], rel_vel[..., 1],
                                      velocity[..., 0], velocity[..., 1], combined_radius, time_horizon,
                                      time_step, np.asarray(responsibility, float))
    valid = np.ones(np.shape(px), bool) if valid is None else valid
    return np.stack([px, py], axis=-1), np.stack([dx, dy], axis=-1), valid


# --- the LPs (RVO2 linearProgram1/2/3), line-major components ---------------------------------


def _lp1(px, py, dx, dy, valid, k, radius, ox, oy, rows, direction_opt, packed=False):
    """RVO2 ``linearProgram1`` for line ``k`` on the agents ``rows``: the best point on line
    ``k`` inside the disc and the half-planes of the valid lines ``i < k``.

    ``ox, oy`` are the rows' optimisation vectors; ``packed``: every line before ``k`` of
    these rows is valid (:func:`_pack`). Returns ``(ok, x, y)``."""
    pkx, pky, dkx, dky = px[k, rows], py[k, rows], dx[k, rows], dy[k, rows]
    dot = pkx * dkx + pky * dky
    disc = dot * dot + radius * radius - (pkx * pkx + pky * pky)
    ok = disc >= 0                                   # else the speed disc invalidates line k
    root = np.sqrt(np.maximum(disc, 0.0))
    t_left, t_right = -dot - root, -dot + root
    if k > 0:
        dix, diy = dx[:k, rows], dy[:k, rows]
        den = dkx * diy - dky * dix                  # det(d_k, d_i)
        num = dix * (pky - py[:k, rows]) - diy * (pkx - px[:k, rows])   # det(d_i, p_k - p_i)
        parallel = np.abs(den) <= _EPS
        if packed and not parallel.any():
            # Every line i < k bounds t, from the right where det(d_k, d_i) > 0, else from
            # the left: inf of the other sign takes it out of the other bound, no masks.
            t = num / den
            other = np.copysign(np.inf, -den)
            t_right = np.minimum(t_right, np.maximum(t, other).min(axis=0))
            t_left = np.maximum(t_left, np.minimum(t, other).max(axis=0))
        else:
            vi = valid[:k, rows]
            ok &= ~np.any(vi & parallel & (num < 0), axis=0)
            t = num / np.where(parallel, 1.0, den)
            bounds = vi & ~parallel
            t_right = np.minimum(t_right, np.where(bounds & (den >= 0), t, np.inf).min(axis=0))
            t_left = np.maximum(t_left, np.where(bounds & (den < 0), t, -np.inf).max(axis=0))
        ok &= t_left <= t_right
    if direction_opt:
        t = np.where(ox * dkx + oy * dky > 0, t_right, t_left)
    else:
        t = np.clip(dkx * (ox - pkx) + dky * (oy - pky), t_left, t_right)
    return ok, pkx + t * dkx, pky + t * dky


def _lp2(px, py, dx, dy, valid, radius, ox, oy, direction_opt=False, packed=False):
    """RVO2 ``linearProgram2`` on line-major components; returns ``(x, y, fail)``.

    ``packed``: each column's valid lines come first (:func:`_pack`)."""
    K, A = valid.shape
    if direction_opt:
        rx, ry = ox * radius, oy * radius
    else:
        speed = np.hypot(ox, oy)
        s = np.where(speed > 0, speed, 1.0)
        big = speed > radius
        rx = np.where(big, ox / s * radius, ox)
        ry = np.where(big, oy / s * radius, oy)
    fail = np.full(A, K)
    alive = None                                     # fail == K; None while every row is
    for k in range(K):
        violated = valid[k] & (dx[k] * (py[k] - ry) - dy[k] * (px[k] - rx) > 0)
        if alive is not None:
            violated &= alive
        rows = np.flatnonzero(violated)
        if rows.size == 0:
            continue
        ok, x, y = _lp1(px, py, dx, dy, valid, k, radius, ox[rows], oy[rows], rows, direction_opt, packed)
        if ok.all():
            rx[rows], ry[rows] = x, y
            continue
        rx[rows[ok]], ry[rows[ok]] = x[ok], y[ok]
        failed = rows[~ok]
        fail[failed] = k
        if alive is None:
            alive = np.ones(A, bool)
        alive[failed] = False
    return rx, ry, fail


def _projected(px, py, dx, dy, i, rows):
    """RVO2's ``projLines`` of line ``i`` in the columns ``rows``: for each earlier line ``j < i``
    the point ``(qx, qy)`` and unit direction ``(ux, uy)`` of its projection, and ``same``
    (parallel and the same direction: no constraint), each ``(i, len(rows))``."""
    pix, piy, dix, diy = px[i, rows], py[i, rows], dx[i, rows], dy[i, rows]
    pjx, pjy, djx, djy = px[:i, rows], py[:i, rows], dx[:i, rows], dy[:i, rows]
    determinant = dix * djy - diy * djx
    parallel = np.abs(determinant) <= _EPS
    same = parallel & (dix * djx + diy * djy > 0)
    along = (djx * (piy - pjy) - djy * (pix - pjx)) / np.where(parallel, 1.0, determinant)
    qx = np.where(parallel, 0.5 * (pix + pjx), pix + along * dix)
    qy = np.where(parallel, 0.5 * (piy + pjy), piy + along * diy)
    ex, ey = djx - dix, djy - diy
    e_len = np.hypot(ex, ey)
    e_len = np.where(e_len > 0, e_len, 1.0)
    return qx, qy, ex / e_len, ey / e_len, same


def _lp3(px, py, dx, dy, valid, begin, radius, rx, ry, hard=None):
    """RVO2 ``linearProgram3`` on line-major components; returns ``(x, y)``.

    ``hard`` ``(K, A)``: the lines kept as they are in every projected LP (RVO2's obstacle
    lines, the first ``numObstLines``: each column's hard lines come first); ``None``: none."""
    if hard is not None and hard.any():
        return _lp3_hard(px, py, dx, dy, valid, begin, radius, rx, ry, hard)
    rx, ry = rx.copy(), ry.copy()
    K, A = valid.shape
    distance = np.zeros(A)
    for i in range(K):
        need = (i >= begin) & valid[i] & (dx[i] * (py[i] - ry) - dy[i] * (px[i] - rx) > distance)
        rows = np.flatnonzero(need)
        if rows.size == 0:
            continue
        pix, piy, dix, diy = px[i, rows], py[i, rows], dx[i, rows], dy[i, rows]
        qx, qy, ux, uy, same = _projected(px, py, dx, dy, i, rows)
        x, y, fail = _lp2(qx, qy, ux, uy, valid[:i, rows] & ~same, radius, -diy, dix, direction_opt=True)
        # fail < i "should in principle not happen" (RVO2): floating point; keep the result.
        take = fail >= i
        rx[rows[take]], ry[rows[take]] = x[take], y[take]
        distance[rows] = dix * (piy - ry[rows]) - diy * (pix - rx[rows])
    return rx, ry


def _lp3_hard(px, py, dx, dy, valid, begin, radius, rx, ry, hard):
    """:func:`_lp3` with hard lines: the projected LP of line ``i`` holds every hard line, then
    the lines projected from the soft lines ``j < i`` (RVO2's ``projLines``)."""
    rx, ry = rx.copy(), ry.copy()
    K, A = valid.shape
    distance = np.zeros(A)
    for i in range(K):
        need = (i >= begin) & valid[i] & (dx[i] * (py[i] - ry) - dy[i] * (px[i] - rx) > distance)
        rows = np.flatnonzero(need)
        if rows.size == 0:
            continue
        pix, piy, dix, diy = px[i, rows], py[i, rows], dx[i, rows], dy[i, rows]
        soft = valid[:i, rows] & ~hard[:i, rows]
        qx, qy, ux, uy, same = _projected(px, py, dx, dy, i, rows)
        lx = np.concatenate([px[:, rows], qx])
        ly = np.concatenate([py[:, rows], qy])
        ldx = np.concatenate([dx[:, rows], ux])
        ldy = np.concatenate([dy[:, rows], uy])
        lv = np.concatenate([valid[:, rows] & hard[:, rows], soft & ~same])
        x, y, fail = _lp2(lx, ly, ldx, ldy, lv, radius, -diy, dix, direction_opt=True)
        take = fail >= lv.shape[0]                    # RVO2 keeps the last result where this LP fails
        rx[rows[take]], ry[rows[take]] = x[take], y[take]
        distance[rows] = dix * (piy - ry[rows]) - diy * (pix - rx[rows])
    return rx, ry


def _pack(valid, *arrays):
    """Each column's valid lines moved to the front (order kept), the all-invalid tail cut."""
    K, A = valid.shape
    if K == 0 or A == 0:
        return valid[:0], [a[:0] for a in arrays]
    count = valid.sum(axis=0)
    keep = int(count.max())
    if not np.any(valid[1:] & ~valid[:-1]):                     # already a prefix in every column
        return valid[:keep], [a[:keep] for a in arrays]
    line, col = np.nonzero(valid)
    rank = (np.cumsum(valid, axis=0) - 1)[line, col]
    out_valid = np.zeros((keep, A), bool)
    out_valid[rank, col] = True
    out = []
    for a in arrays:
        o = np.zeros((keep, A))
        o[rank, col] = a[line, col]
        out.append(o)
    return out_valid, out


def _solve(px, py, dx, dy, valid, radius, ox, oy, hard=None):
    """LP2, then LP3 where LP2 failed; line-major. Returns ``(x, y, infeasible)``. ``hard``
    ``(K, A)``: lines that stay hard in LP3 (RVO2's obstacle lines; they come first)."""
    if hard is None:
        valid, (px, py, dx, dy) = _pack(valid, px, py, dx, dy)
    else:
        valid, (px, py, dx, dy, h) = _pack(valid, px, py, dx, dy, hard.astype(float))
        hard = h > 0
    K = valid.shape[0]
    rx, ry, fail = _lp2(px, py, dx, dy, valid, radius, ox, oy, packed=True)
    bad = np.flatnonzero(fail < K)
    if bad.size:
        rx[bad], ry[bad] = _lp3(px[:, bad], py[:, bad], dx[:, bad], dy[:, bad], valid[:, bad], fail[bad],
                                radius, rx[bad], ry[bad], None if hard is None else hard[:, bad])
    return rx, ry, fail < K


# --- walls: RVO2's obstacle lines (Agent::computeNewVelocity, the obstacle part) ---------------

# RVO2's RVO_EPSILON: an obstacle whose velocity obstacle the lines so far already cover is skipped.
_COVERED_EPS = 1e-5


def _walls_in_sight(perception):
    """``(B, N)``: the agents that perceive a wall (its slot known), dense or pairs."""
    from reformation.core.sensing import PairPerception

    if isinstance(perception, PairPerception):
        B, N, MW = perception.shape
        wall = perception.obstacle >= MW - perception.walls
        return (np.bincount(perception.flat_agent[wall], minlength=B * N) > 0).reshape(B, N)
    return perception.known[:, :, -perception.walls:].any(axis=2)


def wall_lines(positions, velocities, walls, *, radius, time_horizon, range_=None):
    """RVO2's obstacle ORCA lines of every agent against the walls: line-major ``(px, py, dx,
    dy, valid)`` each ``(J, A)`` (``J`` the most obstacle edges any agent has in range),
    in RVO2's order (nearest edge first).

    The walls are RVO2 obstacles (:meth:`reformation.core.walls.Walls.rvo`): a polygon
    counter-clockwise, a polyline as the thin polygon along it and back, a closed ring both
    ways (an obstacle from outside, a boundary from inside); a wall's half-thickness ``h``
    is added to the agent's radius (the disc against the thick wall is the disc of radius
    ``r + h`` against its centreline). An agent's obstacle neighbours are the edges it sees
    from their right side within ``time_horizon * v_max + r + h`` (``range_``, RVO2's
    ``computeNeighbors``; default ``time_horizon``... the caller gives it), nearest first
    (equal distances: in edge order, where RVO2's obstacle tree order may differ). Each line
    then as ``Agent::computeNewVelocity``: skipped when already covered, the collision cases,
    the legs (foreign legs, non-convex vertices), the cut-off circles and line.

    Parameters
    ----------
    positions, velocities : ndarray, shape (A, 2)
        Agents, m; their current velocities, m/s.
    walls : reformation.core.walls.Walls
    radius : float
        The agents' radius ``r``, m.
    time_horizon : float
        ``tau_obst``, s.
    range_ : float
        ``tau_obst v_max + r``, m: RVO2's obstacle neighbour range (``h`` is added per wall).
    """
    A = len(positions)
    rvo = walls.rvo
    V = len(rvo.point)
    if A == 0 or V == 0:
        z = np.zeros((0, A))
        return z, z, z, z, np.zeros((0, A), bool)
    p1, p2 = rvo.point, rvo.point[rvo.next]
    r_e = radius + rvo.half                                       # (V,) per edge
    reach = (range_ if range_ is not None else np.inf) + rvo.half
    # neighbours: edges seen from their right side within range (dense over edges)
    rel1 = p1[None] - positions[:, None]                          # (A, V, 2)
    e = p2 - p1
    left = e[None, :, 0] * (positions[:, None, 1] - p1[None, :, 1]) - e[None, :, 1] * (positions[:, None, 0] - p1[None, :, 0])
    t = np.clip(-(rel1[..., 0] * e[None, :, 0] + rel1[..., 1] * e[None, :, 1]) / (e[:, 0] ** 2 + e[:, 1] ** 2)[None],
                0.0, 1.0)
    off = -rel1 - t[..., None] * e[None]
    dist_sq = off[..., 0] ** 2 + off[..., 1] ** 2                  # distSqPointLineSegment
    seen = (left < 0) & (dist_sq < (reach * reach)[None])
    counts = seen.sum(axis=1)
    J = int(counts.max()) if A else 0
    out = [np.zeros((J, A)) for _ in range(4)]
    valid = np.zeros((J, A), bool)
    if J == 0:
        return (*out, valid)
    key = np.where(seen, dist_sq, np.inf)
    order = np.lexsort((np.broadcast_to(np.arange(V), (A, V)), key), axis=1)[:, :J]     # nearest first, then edge order
    has = np.take_along_axis(seen, order, axis=1)                  # (A, J)
    lpx, lpy, ldx, ldy = out
    n_lines = np.zeros(A, np.intp)
    rows_all = np.arange(A)
    for j in range(J):
        rows = rows_all[has[:, j]]
        if not rows.size:
            continue
        edge = order[rows, j]
        _rvo_obstacle_line(j, rows, edge, positions[rows], velocities[rows], rvo, r_e[edge], 1.0 / time_horizon,
                           lpx, lpy, ldx, ldy, valid, n_lines)
    # the lines of each agent are in the order they were made: pack them to the front
    return lpx, lpy, ldx, ldy, valid


def _rvo_obstacle_line(j, rows, edge, pos, vel, rvo, r, inv_tau, lpx, lpy, ldx, ldy, valid, n_lines):
    """The obstacle line of each agent ``rows`` against its ``j``-th edge (RVO2, line by line),
    written at slot ``n_lines[row]`` (which then advances) where a line is made."""
    i1 = edge
    i2 = rvo.next[edge]
    P1, P2 = rvo.point[i1], rvo.point[i2]
    rel1, rel2 = P1 - pos, P2 - pos
    R = len(rows)
    # already covered by the lines made so far?
    covered = np.zeros(R, bool)
    k = n_lines[rows]
    for m in range(int(k.max()) if R else 0):
        have = m < k
        px, py, dx, dy = lpx[m, rows], lpy[m, rows], ldx[m, rows], ldy[m, rows]
        d1 = (inv_tau * rel1[:, 0] - px) * dy - (inv_tau * rel1[:, 1] - py) * dx - inv_tau * r
        d2 = (inv_tau * rel2[:, 0] - px) * dy - (inv_tau * rel2[:, 1] - py) * dx - inv_tau * r
        covered |= have & (d1 >= -_COVERED_EPS) & (d2 >= -_COVERED_EPS)
    dist_sq1 = (rel1 ** 2).sum(axis=1)
    dist_sq2 = (rel2 ** 2).sum(axis=1)
    r_sq = r * r
    ov = P2 - P1
    s = (-(rel1 * ov).sum(axis=1)) / (ov ** 2).sum(axis=1)
    line_off = -rel1 - s[:, None] * ov
    dist_sq_line = (line_off ** 2).sum(axis=1)
    convex1, convex2 = rvo.convex[i1], rvo.convex[i2]
    unit1, unit2 = rvo.unit[i1], rvo.unit[i2]
    point = np.zeros((R, 2))
    direction = np.zeros((R, 2))
    make = np.zeros(R, bool)
    done = covered.copy()

    def emit(mask, pt, dr):
        nonlocal make
        point[mask] = pt[mask] if np.ndim(pt) == 2 else pt
        direction[mask] = dr[mask]
        make |= mask

    def normalize(v):
        return v / np.hypot(v[:, 0], v[:, 1])[:, None]

    # collisions
    c_left = ~done & (s < 0) & (dist_sq1 <= r_sq)
    emit(c_left & convex1, np.zeros((R, 2)), normalize(np.stack([-rel1[:, 1], rel1[:, 0]], axis=1)))
    done |= c_left
    c_right = ~done & (s > 1) & (dist_sq2 <= r_sq)
    det2 = rel2[:, 0] * unit2[:, 1] - rel2[:, 1] * unit2[:, 0]
    emit(c_right & convex2 & (det2 >= 0), np.zeros((R, 2)), normalize(np.stack([-rel2[:, 1], rel2[:, 0]], axis=1)))
    done |= c_right
    c_seg = ~done & (s >= 0) & (s < 1) & (dist_sq_line <= r_sq)
    emit(c_seg, np.zeros((R, 2)), -unit1)
    done |= c_seg
    # legs
    oblique_left = ~done & (s < 0) & (dist_sq_line <= r_sq)
    oblique_right = ~done & ~oblique_left & (s > 1) & (dist_sq_line <= r_sq)
    done |= (oblique_left & ~convex1) | (oblique_right & ~convex2)             # ignore the obstacle
    same = oblique_left | oblique_right                                          # obstacle1 == obstacle2
    # obstacle1, obstacle2 after the oblique cases
    o1 = np.where(oblique_right, i2, i1)
    o2 = np.where(oblique_left, i1, i2)
    Q1, Q2 = rvo.point[o1], rvo.point[o2]
    q1, q2 = Q1 - pos, Q2 - pos
    cv1, cv2 = rvo.convex[o1], rvo.convex[o2]
    u1, u2 = rvo.unit[o1], rvo.unit[o2]
    dq1 = (q1 ** 2).sum(axis=1)
    dq2 = (q2 ** 2).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        leg1 = np.sqrt(np.maximum(dq1 - r_sq, 0.0))
        leg2 = np.sqrt(np.maximum(dq2 - r_sq, 0.0))
        left_of_1 = np.stack([q1[:, 0] * leg1 - q1[:, 1] * r, q1[:, 0] * r + q1[:, 1] * leg1], axis=1) / dq1[:, None]
        right_of_1 = np.stack([q1[:, 0] * leg1 + q1[:, 1] * r, -q1[:, 0] * r + q1[:, 1] * leg1], axis=1) / dq1[:, None]
        right_of_2 = np.stack([q2[:, 0] * leg2 + q2[:, 1] * r, -q2[:, 0] * r + q2[:, 1] * leg2], axis=1) / dq2[:, None]
    # oblique left: both legs from vertex 1 (= o1 = o2); oblique right: both from vertex 2 (= o1 = o2)
    left_leg = np.where(same[:, None], left_of_1, np.where(cv1[:, None], left_of_1, -u1))
    right_leg = np.where(same[:, None], right_of_1, np.where(cv2[:, None], right_of_2, u1))
    # legs pointing into the neighbouring edge (convex vertex): its cut-off line instead
    prev_unit = rvo.unit[rvo.prev[o1]]
    left_foreign = cv1 & ((left_leg[:, 0] * -prev_unit[:, 1] - left_leg[:, 1] * -prev_unit[:, 0]) >= 0)
    left_leg = np.where(left_foreign[:, None], -prev_unit, left_leg)
    right_foreign = cv2 & ((right_leg[:, 0] * u2[:, 1] - right_leg[:, 1] * u2[:, 0]) <= 0)
    right_leg = np.where(right_foreign[:, None], u2, right_leg)
    rr = (r * inv_tau)[:, None]
    left_cut = inv_tau * q1
    right_cut = inv_tau * q2
    cut_vec = right_cut - left_cut
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(same, 0.5, ((vel - left_cut) * cut_vec).sum(axis=1) / (cut_vec ** 2).sum(axis=1))
    t_left = ((vel - left_cut) * left_leg).sum(axis=1)
    t_right = ((vel - right_cut) * right_leg).sum(axis=1)
    live = ~done
    on_left = live & (((t < 0) & (t_left < 0)) | (same & (t_left < 0) & (t_right < 0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        unit_w = normalize(vel - left_cut)
        emit(on_left, left_cut + rr * unit_w, np.stack([unit_w[:, 1], -unit_w[:, 0]], axis=1))
        live &= ~on_left
        on_right = live & (t > 1) & (t_right < 0)
        unit_w = normalize(vel - right_cut)
        emit(on_right, right_cut + rr * unit_w, np.stack([unit_w[:, 1], -unit_w[:, 0]], axis=1))
    live &= ~on_right
    inf = np.inf
    d_cut = np.where((t < 0) | (t > 1) | same, inf, ((vel - (left_cut + t[:, None] * cut_vec)) ** 2).sum(axis=1))
    d_left = np.where(t_left < 0, inf, ((vel - (left_cut + t_left[:, None] * left_leg)) ** 2).sum(axis=1))
    d_right = np.where(t_right < 0, inf, ((vel - (right_cut + t_right[:, None] * right_leg)) ** 2).sum(axis=1))
    on_cut = live & (d_cut <= d_left) & (d_cut <= d_right)
    cut_dir = -u1
    emit(on_cut, left_cut + rr * np.stack([-cut_dir[:, 1], cut_dir[:, 0]], axis=1), cut_dir)
    live &= ~on_cut
    on_left_leg = live & (d_left <= d_right)
    emit(on_left_leg & ~left_foreign, left_cut + rr * np.stack([-left_leg[:, 1], left_leg[:, 0]], axis=1),
         left_leg)
    on_right_leg = live & ~on_left_leg
    rdir = -right_leg
    emit(on_right_leg & ~right_foreign, right_cut + rr * np.stack([-rdir[:, 1], rdir[:, 0]], axis=1), rdir)
    # write the lines made
    w = rows[make]
    slot = n_lines[w]
    lpx[slot, w], lpy[slot, w] = point[make, 0], point[make, 1]
    ldx[slot, w], ldy[slot, w] = direction[make, 0], direction[make, 1]
    valid[slot, w] = True
    n_lines[w] += 1


def _line_major(point, direction, valid):
    point, direction = np.asarray(point, float), np.asarray(direction, float)
    return (point[..., 0].T.copy(), point[..., 1].T.copy(), direction[..., 0].T.copy(),
            direction[..., 1].T.copy(), np.asarray(valid, bool).T.copy())


def linear_program2(point, direction, valid, radius, opt, direction_opt=False):
    """RVO2 ``linearProgram2``: the velocity closest to ``opt`` (or, with ``direction_opt``,
    furthest along the unit vector ``opt``) inside the disc of ``radius`` and every valid
    half-plane, built up line by line in index order.

    Parameters
    ----------
    point, direction : ndarray, shape (A, K, 2)
    valid : ndarray of bool, shape (A, K)
    radius : float
        The speed disc, m/s.
    opt : ndarray, shape (A, 2)
        Preferred velocity (or unit direction with ``direction_opt``).

    Returns
    -------
    result : ndarray, shape (A, 2)
        The optimum where ``fail == K``; else the partial result before line ``fail``.
    fail : ndarray of int, shape (A,)
        First line that could not be satisfied, ``K`` if all were.
    """
    opt = np.asarray(opt, float)
    x, y, fail = _lp2(*_line_major(point, direction, valid), radius, opt[:, 0], opt[:, 1], direction_opt)
    return np.stack([x, y], axis=-1), fail


def linear_program3(point, direction, valid, begin, radius, result):
    """RVO2 ``linearProgram3``: where LP2 failed, the velocity in the disc that minimises the
    largest penetration ``max_k det(direction_k, point_k - v)`` over the valid lines.

    All lines are soft here (RVO2 keeps its static polygon-obstacle lines hard; our moving
    obstacles can make their own lines jointly infeasible, so they are relaxed too).

    Parameters
    ----------
    point, direction, valid : see :func:`linear_program2`
    begin : ndarray of int, shape (A,)
        LP2's ``fail``: lines before it are satisfied by ``result``.
    radius : float
    result : ndarray, shape (A, 2)
        LP2's partial result.

    Returns
    -------
    ndarray, shape (A, 2)
    """
    result = np.asarray(result, float)
    x, y = _lp3(*_line_major(point, direction, valid), np.asarray(begin), radius, result[:, 0], result[:, 1])
    return np.stack([x, y], axis=-1)


def solve_orca_lp(point, direction, valid, radius, opt):
    """LP2, then LP3 where LP2 is infeasible. Returns ``(velocity (A, 2), infeasible (A,))``.

    Each row's valid lines are packed to the front first (order kept): the same result, less
    work where many lines are padding."""
    opt = np.asarray(opt, float)
    x, y, bad = _solve(*_line_major(point, direction, valid), radius, opt[:, 0], opt[:, 1])
    return np.stack([x, y], axis=-1), bad


# --- neighbours (RVO2 computeNeighbors / KdTree::queryAgentTree) ------------------------------


def _neighbors_dense(agent_pos, k, neighbor_distance):
    B, N, _ = agent_pos.shape
    diff = agent_pos[:, None, :] - agent_pos[:, :, None]                # (B, i, j, 2)
    dist_sq = _dot(diff, diff)
    dist_sq[:, np.arange(N), np.arange(N)] = np.inf
    if k < N - 1:
        # The k-th smallest distance; all nearer, and of those at it the lowest indices (an
        # argpartition would cut such a tie arbitrarily).
        kth = np.partition(dist_sq, k - 1, axis=2)[:, :, k - 1:k]
        nearer = dist_sq < kth
        tie = dist_sq == kth
        take = nearer | (tie & (np.cumsum(tie, axis=2) <= k - nearer.sum(axis=2, keepdims=True)))
    else:
        take = np.ones((B, N, N), bool)
        take[:, np.arange(N), np.arange(N)] = False
    idx = np.nonzero(take)[2].reshape(B, N, k)                          # by index
    d = np.take_along_axis(dist_sq, idx, axis=2)
    order = np.argsort(d, axis=2, kind="stable")                        # by distance, then index
    idx = np.take_along_axis(idx, order, axis=2)
    d = np.take_along_axis(d, order, axis=2)
    return idx, d < neighbor_distance**2


def _sort_nearly_sorted(d, j):
    """Sort each row by ``d``, then ``j``, in place, by odd-even transposition passes over
    the rows still out of order: cheap for rows sorted but for a few local swaps."""
    n = d.shape[1]
    rows = np.flatnonzero((d[:, 1:] <= d[:, :-1]).any(axis=1))         # maybe out of order
    for _ in range(n):
        dr, jr = d[rows], j[rows]
        out = (dr[:, 1:] < dr[:, :-1]) | ((dr[:, 1:] == dr[:, :-1]) & (jr[:, 1:] < jr[:, :-1]))
        bad = out.any(axis=1)
        if not bad.any():
            return
        rows, dr, jr = rows[bad], dr[bad], jr[bad]
        for start in (0, 1):
            a, b = slice(start, n - 1, 2), slice(start + 1, n, 2)
            da, db, ja, jb = dr[:, a], dr[:, b], jr[:, a], jr[:, b]
            swap = (db < da) | ((db == da) & (jb < ja))
            dr[:, a], dr[:, b] = np.where(swap, db, da), np.where(swap, da, db)
            jr[:, a], jr[:, b] = np.where(swap, jb, ja), np.where(swap, ja, jb)
        d[rows], j[rows] = dr, jr


def _neighbors_exact(tree, p, rows, tree_d, cand, want, k, neighbor_distance):
    """The dense path's neighbours of the agents ``rows`` from the tree's candidates
    ``(tree_d, cand)`` (``want`` asked for, maybe fewer columns kept): their squared
    distances, computed as the dense path does, decide and order; where a tie may reach past
    the last candidate, more candidates are asked for. Returns ``(idx, present)`` of ``rows``."""
    N = len(p)
    x, y = p[:, 0], p[:, 1]
    range_sq = neighbor_distance**2
    m_out = min(k, cand.shape[1] - 1)
    idx = np.empty((len(rows), m_out), np.intp)
    present = np.zeros((len(rows), m_out), bool)
    at = np.arange(len(rows))                                           # rows still open
    while True:
        c = cand.shape[1]
        me = cand == rows[:, None]
        safe = np.minimum(cand, N - 1)                                  # the tree's no-one is N
        if len(rows) == N:                                              # rows == arange(N)
            d = (x[safe] - x[:, None]) ** 2 + (y[safe] - y[:, None]) ** 2
        else:
            d = (x[safe] - x[rows, None]) ** 2 + (y[safe] - y[rows, None]) ** 2
        d[me] = -1.0                                                    # self first,
        d[cand == N] = np.inf                                           # no-one last
        j = cand.copy()
        _sort_nearly_sorted(d, j)
        m = min(m_out, c - 1)
        has_self = me.any(axis=1)
        if has_self.all():
            d, j = d[:, 1:m + 1], j[:, 1:m + 1]
        else:
            cols = has_self[:, None] + np.arange(m)
            d, j = np.take_along_axis(d, cols, axis=1), np.take_along_axis(j, cols, axis=1)
        near = d < range_sq
        j = np.where(near, j, rows[:, None])
        # Complete if the tree's farthest candidate lies beyond every neighbour that counts
        # (the k-th, or neighbor_distance if that is nearer); else ask for more candidates.
        # (``c < want``: the columns cut off were empty for every agent, all within range seen.)
        if c < want or want >= N:
            done = None
        else:
            need = np.sqrt(np.minimum(d[:, -1], range_sq)) if m else np.zeros(len(rows))
            done = tree_d[:, -1] > need * (1 + 1e-9) + 1e-300
            if done.all():
                done = None
        if done is None and len(at) == len(idx):                        # all at once: no gathers
            return j, near
        if done is None:
            done = np.ones(len(rows), bool)
        r = at[done]
        idx[r, :m], idx[r, m:], present[r, :m] = j[done], rows[done, None], near[done]
        if done.all():
            return idx, present
        at, rows = at[~done], rows[~done]
        want = min(2 * want, N)
        tree_d, cand = tree.query(p[rows], k=want, distance_upper_bound=neighbor_distance * (1 + 1e-9))
        tree_d, cand = tree_d.reshape(len(rows), want), cand.reshape(len(rows), want)


def _neighbors_kdtree_one(p, k, neighbor_distance):
    """One episode, ``p (N, 2)``: ``(idx (N, m), present (N, m))``, ``m <= k``, the dense
    path's result (the columns past ``m`` would hold no neighbour).

    The tree's distances order the candidates. A strict order of them, by more than 1e-12
    relative, is the strict order of the squared distances the dense path compares. Where
    two neighbours are closer than that (a symmetric ring: the two either side), their
    squared distances and indices order the pair. Where more are, or the agent's own
    distance, or the k-th and the next candidate's, or one is within 1e-9 relative of
    ``neighbor_distance``, :func:`_neighbors_exact` decides the whole row."""
    from scipy.spatial import cKDTree

    N = len(p)
    tree = cKDTree(p, leafsize=16, balanced_tree=False, compact_nodes=False)
    want = min(k + 2, N)                       # self, k neighbours, one more to see a tie
    tree_d, cand = tree.query(p, k=want, distance_upper_bound=neighbor_distance * (1 + 1e-9))
    # Only the columns where some agent has a candidate (a sparse swarm needs few).
    c = max(int(np.isfinite(tree_d).any(axis=0).sum()), 1)
    if c == 1:                                   # no-one within range of anyone
        return np.zeros((N, 0), np.intp), np.zeros((N, 0), bool)
    tree_d, cand = tree_d[:, :c], cand[:, :c]
    # Column 0 is the agent itself (the only point at distance 0 unless another coincides).
    others, m = tree_d[:, 1:], min(k, c - 1)
    close = (others <= tree_d[:, :-1] * (1 + 1e-12)) & (others < np.inf)   # tie with the previous
    unsure = close[:, 0] | (close[:, 1:] & close[:, :-1]).any(axis=1)
    if m < c - 1:
        unsure |= close[:, m]
    unsure |= (np.abs(others[:, :m] - neighbor_distance) <= 1e-9 * neighbor_distance).any(axis=1)
    rows = np.flatnonzero(unsure)
    if 2 * rows.size > N:                        # all rows the exact way
        return _neighbors_exact(tree, p, np.arange(N), tree_d, cand, want, k, neighbor_distance)
    present = others[:, :m] < neighbor_distance
    idx = cand[:, 1:m + 1].copy()
    x, y = p[:, 0], p[:, 1]
    for col in range(1, m):                      # isolated ties of neighbours col - 1, col
        r = np.flatnonzero(close[:, col] & ~unsure)
        if r.size == 0:
            continue
        a, b = idx[r, col - 1], idx[r, col]
        da = (x[a] - x[r]) ** 2 + (y[a] - y[r]) ** 2
        db = (x[b] - x[r]) ** 2 + (y[b] - y[r]) ** 2
        swap = (db < da) | ((db == da) & (b < a))
        r = r[swap]
        idx[r, col - 1], idx[r, col] = b[swap], a[swap]
    idx = np.where(present, idx, np.arange(N)[:, None])
    if rows.size:
        idx[rows], present[rows] = _neighbors_exact(tree, p, rows, tree_d[rows], cand[rows], want, k,
                                                    neighbor_distance)
    return idx, present


def _neighbor_lists(agent_pos, *, neighbor_distance, max_neighbors, method="auto"):
    """:func:`neighbors`, maybe with fewer than ``k`` columns: the columns cut off hold no
    neighbour of any agent."""
    B, N, _ = agent_pos.shape
    k = min(max_neighbors, N - 1)
    if k <= 0:
        return np.zeros((B, N, 0), dtype=np.intp), np.zeros((B, N, 0), bool)
    if method == "auto":
        method = "kdtree" if N > sizes.ORCA_TREE_MIN_AGENTS else "dense"
    if method == "dense":
        return _neighbors_dense(agent_pos, k, neighbor_distance)
    if method != "kdtree":
        raise ValueError(f"method must be 'auto', 'dense' or 'kdtree'; got {method!r}")
    parts = [_neighbors_kdtree_one(agent_pos[b], k, neighbor_distance) for b in range(B)]
    if B == 1:
        return parts[0][0][None], parts[0][1][None]
    m = max(i.shape[1] for i, _ in parts)
    idx = np.broadcast_to(np.arange(N)[None, :, None], (B, N, m)).copy()
    present = np.zeros((B, N, m), bool)
    for b, (i, pr) in enumerate(parts):
        idx[b, :, :i.shape[1]], present[b, :, :i.shape[1]] = i, pr
    return idx, present


def neighbors(agent_pos, *, neighbor_distance, max_neighbors, method="auto"):
    """The ``max_neighbors`` nearest other agents of the same batch element strictly within
    ``neighbor_distance`` (RVO2's ``distSq < rangeSq``), nearest first, ties by index.

    Parameters
    ----------
    agent_pos : ndarray, shape (B, N, 2)
    method : {"auto", "dense", "kdtree"}
        ``dense``: an ``(B, N, N)`` distance matrix and ``np.argpartition``. ``kdtree``: one
        ``scipy.spatial.cKDTree`` per batch element; candidates from the tree, decided and
        ordered by the same squared distances as the dense path, more candidates asked for
        where a tie reaches past the last one. ``auto``: ``kdtree`` for more than
        ``reformation.core.sizes.ORCA_TREE_MIN_AGENTS`` agents. The neighbours and their order are the same.

    Returns
    -------
    index : ndarray of int, shape (B, N, k)
        ``k = min(max_neighbors, N - 1)``. Where ``present`` is False the index is only a
        valid filler (dense: the next nearest agents beyond the distance; kdtree: the agent
        itself): mask with ``present``.
    present : ndarray of bool, shape (B, N, k)
        The neighbour is within ``neighbor_distance``; a prefix of each row.
    """
    agent_pos = np.asarray(agent_pos, float)
    B, N, _ = agent_pos.shape
    k = max(min(max_neighbors, N - 1), 0)
    idx, present = _neighbor_lists(agent_pos, neighbor_distance=neighbor_distance, max_neighbors=max_neighbors,
                                   method=method)
    if idx.shape[2] < k:                         # pad: not present, the agent itself
        m = idx.shape[2]
        full = np.broadcast_to(np.arange(N)[None, :, None], (B, N, k)).copy()
        full[:, :, :m] = idx
        idx, present = full, np.concatenate([present, np.zeros((B, N, k - m), bool)], axis=2)
    return idx, present


# --- one ORCA step for every agent ------------------------------------------------------------


# Pairs per chunk of the line computation: the ~20 temporaries of a chunk stay in cache
# (one pass over 100,000 pairs at once runs from memory and is several times slower).
_CHUNK = 65536


def _agent_block(pos, cur_vel, idx, present, share, combined_radius, time_horizon, time_step, pad):
    """The neighbour lines, line-major ``(px, py, dx, dy, valid)`` each ``(k, B*N)``.

    Lines are computed for present neighbours only. With ``pad`` the block keeps all ``k``
    rows; else it stops after the last present neighbour of any agent."""
    B, N, k = idx.shape
    A = B * N
    gid = (idx + (np.arange(B) * N)[:, None, None]).reshape(A, k).T       # (k, A) global index
    pres = present.reshape(A, k).T
    if not isinstance(share, float):
        share = share.reshape(A, k).T
    if not pad:
        keep = int(pres.sum(axis=0).max()) if A and k else 0
        gid, pres = gid[:keep], pres[:keep]
        if not isinstance(share, float):
            share = share[:keep]
    K = gid.shape[0]
    gid = gid.reshape(-1)
    x, y = pos[..., 0].reshape(A), pos[..., 1].reshape(A)
    vx, vy = cur_vel[..., 0].reshape(A), cur_vel[..., 1].reshape(A)
    if not isinstance(share, float):
        share = share.reshape(-1)
    pres = pres.reshape(-1)
    flat = np.flatnonzero(pres)
    if 2 * flat.size >= pres.size:
        # Mostly neighbours: every slot, line by line (the agent's own data unpermuted),
        # the empty slots masked afterwards.
        out = [np.empty(K * A) for _ in range(4)]
        valid = np.empty(K * A, bool)
        step = max(_CHUNK, 1)
        for line in range(K):
            for a0 in range(0, A, step):
                mine = slice(a0, min(a0 + step, A))
                at = slice(line * A + a0, line * A + mine.stop)
                other = gid[at]
                resp = share if isinstance(share, float) else share[at]
                lines = _lines_xy(x[other] - x[mine], y[other] - y[mine], vx[mine] - vx[other],
                                  vy[mine] - vy[other], vx[mine], vy[mine], combined_radius, time_horizon,
                                  time_step, resp)
                for o, a in zip(out + [valid], lines):
                    o[at] = True if a is None else a
        valid &= pres
    else:
        # Mostly empty slots: the neighbour pairs only, scattered into place.
        out = [np.zeros(K * A) for _ in range(4)]
        valid = np.zeros(K * A, bool)
        for start in range(0, flat.size, _CHUNK):
            slots = flat[start:start + _CHUNK]
            me, other = slots % A, gid[slots]
            mvx, mvy = vx[me], vy[me]
            resp = share if isinstance(share, float) else share[slots]
            lines = _lines_xy(x[other] - x[me], y[other] - y[me], mvx - vx[other], mvy - vy[other], mvx, mvy,
                              combined_radius, time_horizon, time_step, resp)
            for o, a in zip(out + [valid], lines):
                o[slots] = True if a is None else a
    return (*(o.reshape(K, A) for o in out), valid.reshape(K, A))


def _as_batch(positions, velocities, pref_velocities):
    pos = np.asarray(positions, float)
    single = pos.ndim == 2
    arrays = [pos] + [np.broadcast_to(np.asarray(a, float), pos.shape) for a in (velocities, pref_velocities)]
    return (single, *[a[None] if single else a for a in arrays])


def orca_velocity(positions, velocities, pref_velocities, *, radius, max_speed, neighbor_distance, max_neighbors,
                  time_horizon, time_step, neighbor_method="auto", reactive=None, walls=None,
                  obstacle_time_horizon=None, engine="auto"):
    """RVO2's ``computeNeighbors`` and ``computeNewVelocity`` for every agent at once
    (responsibility 1/2 between reacting agents).

    Parameters
    ----------
    positions, velocities, pref_velocities : ndarray, shape (B, N, 2) or (N, 2)
        Positions, m; the current velocities (RVO2's ``velocity_``: the last step's new
        velocity), from which the lines are built; the preferred velocities the LP moves
        toward, m/s.
    radius, max_speed, neighbor_distance, max_neighbors, time_horizon, time_step
        As :class:`ORCALaw` (``radius`` of every agent, m).
    neighbor_method : {"auto", "dense", "kdtree"}
        See :func:`neighbors`.
    reactive : ndarray of bool, shape (B, N) or (N,), optional
        Agents that react (default: all). A non-reacting agent keeps its preferred velocity
        (a scripted agent, an obstacle that is an agent) and the others take all of the
        responsibility toward it (lines with responsibility 1, not 1/2).
    walls : reformation.core.walls.Walls, optional
        Static obstacles: RVO2's obstacle lines against the walls' segments
        (:func:`wall_lines`), before the agents' lines, with ``obstacle_time_horizon``
        (default: ``time_horizon``).
    engine : {"auto", "numba", "numpy"}
        ``numpy``: the vectorised kernels of this module (the reference). ``numba``: the
        compiled per-agent kernel (:mod:`reformation.avoidance._orca_kernel`: grid neighbours,
        the same lines and LPs in the same arithmetic, agents in parallel over numba's
        threads), the same result to rounding. ``auto`` (default): ``numba`` where numba
        imports and ``neighbor_method`` is ``auto``, else ``numpy``; :func:`kernel_engine`
        says which.

    Returns
    -------
    velocity : ndarray, shape of ``positions``
        The new velocities, m/s.
    infeasible : ndarray of bool, shape (B, N) or (N,)
        Agents whose half-planes did not meet inside the speed disc (3-D LP).
    """
    single, pos, vel, pref = _as_batch(positions, velocities, pref_velocities)
    B, N, _ = pos.shape
    if _use_kernel(engine, neighbor_method) and (engine == "numba" or _finite(pos, vel, pref)):
        react = np.ones((B, N), bool) if reactive is None else np.broadcast_to(np.asarray(reactive, bool), (B, N))
        pre = None
        if walls is not None and walls.count:
            tau = time_horizon if obstacle_time_horizon is None else obstacle_time_horizon
            w = wall_lines(pos.reshape(-1, 2), vel.reshape(-1, 2), walls, radius=radius, time_horizon=tau,
                           range_=tau * max_speed + radius)
            pre = (*w, w[4])                               # every wall line hard
        v, bad = _kernel_velocity(pos, vel, pref, react, pre, combined_radius=2.0 * radius,
                                  time_horizon=time_horizon, time_step=time_step, max_speed=max_speed,
                                  neighbor_distance=neighbor_distance, max_neighbors=max_neighbors)
        return (v[0], bad[0]) if single else (v, bad)
    idx, present = _neighbor_lists(pos, neighbor_distance=neighbor_distance, max_neighbors=max_neighbors,
                                   method=neighbor_method)
    share = 0.5
    react = None
    if reactive is not None:
        react = np.broadcast_to(np.asarray(reactive, bool), (B, N))
        other = np.take_along_axis(np.broadcast_to(react[:, None, :], (B, N, N)), idx, axis=2)
        share = np.where(other, 0.5, 1.0)
    px, py, dx, dy, valid = _agent_block(pos, vel, idx, present, share, 2.0 * radius, time_horizon, time_step,
                                         pad=False)
    if walls is not None and walls.count:
        tau = time_horizon if obstacle_time_horizon is None else obstacle_time_horizon
        w = wall_lines(pos.reshape(-1, 2), vel.reshape(-1, 2), walls, radius=radius, time_horizon=tau,
                       range_=tau * max_speed + radius)
        px, py, dx, dy = (np.concatenate([a, b]) for a, b in zip(w[:4], (px, py, dx, dy)))
        hard = np.concatenate([w[4], np.zeros(valid.shape, bool)])
        valid = np.concatenate([w[4], valid])
    else:
        hard = None
    x, y, bad = _solve(px, py, dx, dy, valid, max_speed, pref[..., 0].reshape(-1), pref[..., 1].reshape(-1),
                       hard=hard)
    v = np.stack([x, y], axis=-1).reshape(B, N, 2)
    bad = bad.reshape(B, N)
    if react is not None:
        v = np.where(react[..., None], v, pref)
        bad = bad & react
    return (v[0], bad[0]) if single else (v, bad)


# --- the compiled kernel (reformation.avoidance._orca_kernel) ---------------------------------

#: The engine of :meth:`ORCALaw.velocity` (``orca_velocity``'s ``engine``): ``auto`` (the numba
#: kernel where numba imports), ``numba`` or ``numpy``.
LAW_ENGINE = "auto"
_KERNEL_LOCK = threading.Lock()      # numba compiles on the first call: never from two threads at once


def kernel_engine() -> str | None:
    """``None`` if the compiled ORCA kernel can run (numba imports), else why not (one line)."""
    try:
        import numba  # noqa: F401
    except Exception as exc:        # ImportError, or a numba that does not load on this NumPy
        return f"numba is not available ({type(exc).__name__}: {exc})"
    return None


def _use_kernel(engine, neighbor_method):
    if engine == "numpy":
        return False
    if engine == "numba":
        why = kernel_engine()
        if why is not None:
            raise RuntimeError(f"engine='numba': {why}")
        return True
    if engine != "auto":
        raise ValueError(f"engine must be 'auto', 'numba' or 'numpy'; got {engine!r}")
    return neighbor_method == "auto" and kernel_engine() is None and not _forked_after_kernel()


_KERNEL_PID = None                   # the process that first ran the kernel


def _forked_after_kernel():
    """In a child forked after the kernel ran on numba's OpenMP or TBB threads, which do not
    survive a fork (numba stops such a child): ``auto`` takes the NumPy path there."""
    import os

    if _KERNEL_PID is None or os.getpid() == _KERNEL_PID:
        return False
    import numba

    try:
        return numba.threading_layer() != "workqueue"
    except ValueError:                                   # no parallel region ran
        return False


def _finite(*arrays):
    return all(np.isfinite(a).all() for a in arrays)


def _kernel_velocity(pos, vel, pref, active, pre, *, combined_radius, time_horizon, time_step, max_speed,
                     neighbor_distance, max_neighbors, want_neighbors=False):
    """The compiled kernel on ``(B, N, 2)`` arrays: ``(velocity (B, N, 2), infeasible (B, N))``.

    ``active (B, N)``: the agents that solve ORCA (the others keep ``pref``; lines toward them
    with responsibility 1); ``pre``: ``(px, py, dx, dy, valid, hard)`` each ``(J, B*N)``,
    the lines before the neighbours' (hard ones first), or None. ``want_neighbors``: also the
    grid's neighbours, ``(index, present)`` each ``(B, N, k)`` as :func:`neighbors`."""
    from reformation.avoidance import _orca_kernel

    B, N, _ = pos.shape
    A = B * N
    if not np.isfinite(pos).all():                        # (engine "auto" takes the NumPy path there)
        raise ValueError("the numba engine needs finite positions")
    flat = lambda a, i: np.ascontiguousarray(a[..., i].reshape(A))  # noqa: E731
    k = max(min(max_neighbors, N - 1), 0)
    if pre is None:
        z = np.zeros((0, A))
        pre = (z, z, z, z, np.zeros((0, A), bool), np.zeros((0, A), bool))
    pre = [np.ascontiguousarray(a, dtype=bool if i >= 4 else float) for i, a in enumerate(pre)]
    out_x, out_y, bad = np.empty(A), np.empty(A), np.empty(A, bool)
    lists = (np.empty((A if want_neighbors else 0, k), np.int64), np.empty((A if want_neighbors else 0, k), bool))
    batch = np.repeat(np.arange(B, dtype=np.int64), N)
    offsets = np.arange(B + 1, dtype=np.int64) * N
    global _KERNEL_PID
    with _KERNEL_LOCK:
        if _KERNEL_PID is None:
            import os

            _KERNEL_PID = os.getpid()
        _orca_kernel.orca_solve(flat(pos, 0), flat(pos, 1), flat(vel, 0), flat(vel, 1), flat(pref, 0),
                                flat(pref, 1), np.ascontiguousarray(active, dtype=bool).reshape(A), batch, offsets,
                                *pre, float(combined_radius), float(time_horizon), float(time_step),
                                float(max_speed), float(neighbor_distance), k, out_x, out_y, bad, *lists)
    out = np.stack([out_x, out_y], axis=-1).reshape(B, N, 2), bad.reshape(B, N)
    if want_neighbors:                                   # flat indices back to the element's
        return (*out, (lists[0] - batch[:, None] * N).reshape(B, N, k), lists[1].reshape(B, N, k))
    return out


def orca_step(positions, velocities, pref_velocities, *, time_step, **params):
    """RVO2's ``doStep``: the new velocities (:func:`orca_velocity`, walls as its obstacles),
    then ``position += velocity * time_step``.

    Returns ``(positions, velocities, infeasible)``, shapes as :func:`orca_velocity`."""
    v, bad = orca_velocity(positions, velocities, pref_velocities, time_step=time_step, **params)
    return np.asarray(positions, float) + v * time_step, v, bad



@register("orca")
@dataclass(frozen=True)
class ORCALaw(AvoidanceLaw):
    r"""Optimal Reciprocal Collision Avoidance against the perceived obstacles and the other agents.

    For agent ``i`` with preferred velocity ``v_pref = v_i`` (the nominal velocity) and another
    disc ``j`` at relative position ``p = p_j - p_i`` and relative velocity ``v = v_i - v_j``,
    the truncated velocity obstacle :math:`VO^\tau = \{v : \exists t \in [0, \tau],\
    |t v - p| < r_i + r_j\}`; ``w`` is the smallest change of ``v`` that leaves it, with
    outward normal ``n``, and

    .. math::

        ORCA^\tau_{i|j} = \{v : (v - (v_i + \lambda w)) \cdot n \ge 0\},

    ``lambda = 1/2`` against another agent (reciprocal: each takes half) and ``lambda = 1``
    against an obstacle (it does not react). Overlapping discs (``|p| <= r_i + r_j``) use the
    cut-off circle of time ``time_step`` instead of ``tau``, as RVO2. The new velocity solves

    .. math::

        v_i^{new} = \arg\min_{v \in \cap_j ORCA_{i|j},\ |v| \le v_{max}} |v - v_{pref}|

    by RVO2's incremental 2-D LP (``linearProgram2``); where the half-planes and the disc do not
    meet, by the 3-D LP (``linearProgram3``) that minimises the largest penetration. The push
    is ``u = v_i^{new} - v_{pref}``.

    Parameters
    ----------
    time_horizon : float
        ``tau > 0`` against other agents, s. Default 2.0.
    obstacle_time_horizon : float
        ``tau > 0`` against obstacles, s. Default 2.0.
    radius : float or None
        Agent radius ``> 0``, m. Default ``None``: in a simulation, ``agents.collision_radius``
        (:class:`~reformation.avoidance.base.LawContext`); called on its own, 0.2.
    obstacle_radius : float
        Obstacle radius ``>= 0``, m, the same for every obstacle (the law sees only perceived
        centres). Default 0.2.
    max_speed : float
        ``v_max > 0``, m/s, the speed disc of the LP. Default 2.0.
    neighbor_distance : float
        ``> 0``, m: other agents farther away are ignored. Default 3.0.
    max_neighbors : int
        ``>= 0``: at most this many nearest agents are considered (0: obstacles only).
        Default 10.
    time_step : float or None
        ``> 0``, s, the ``w`` of the overlapping case. Default ``None``: in a simulation,
        ``simulation.dt``; called on its own, 0.05.
    activation : {"always", "obstacle"}
        ``always`` (default): every agent solves ORCA at every step, as RVO2 does. Agents
        avoid each other reciprocally with no obstacle in sight, and the speed disc always
        binds. ``obstacle``: an agent that perceives no known obstacle keeps its nominal
        velocity; an agent that perceives one solves ORCA against the obstacles and its
        neighbours, taking half of the responsibility toward neighbours that solve ORCA too
        and all of it toward those that do not.

    Notes
    -----
    The law is stateless. RVO2's "current velocity" is the agents' real velocity where the
    dynamics keeps one (``context.velocity``: the double integrator's, the unicycle's point
    velocity), both for the agent itself and for its neighbours; for the single integrator,
    whose velocity is what is commanded, it is the nominal velocity, so reciprocity assumes the
    neighbours move at their nominal velocities. The LP always optimises toward the nominal
    velocity. :func:`orca_step` is RVO2's stateful step (lines from the current velocities, the LP toward the preferred ones) on the same kernels. Obstacles are
    discs of ``obstacle_radius`` moving at their perceived velocities. All lines, obstacle
    lines included, are soft in the 3-D LP; RVO2's wall lines are hard. Neighbours: :func:`neighbors`
    (``auto``). :meth:`velocity` runs on the compiled kernel where numba imports (:data:`LAW_ENGINE`).

    References
    ----------
    J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance",
    Robotics Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 3-19, 2011.
    RVO2 Library, https://gamma.cs.unc.edu/RVO2/ (``Agent.cpp``).

    Examples
    --------
    Two agents head-on at 1 m/s, 2 m apart: each takes half of the change.

    >>> law = ORCALaw(activation="always", time_horizon=2.0, radius=0.5)
    >>> from reformation.core.sensing import Perception
    >>> none = Perception(np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0), bool))
    >>> u = law(np.array([[[0.0, 0.0], [2.0, 0.0]]]), np.array([[[1.0, 0.0], [-1.0, 0.0]]]), none)
    >>> np.allclose(u[0, 0], -u[0, 1])
    True
    """

    time_horizon: float = field(default=2.0, metadata={"rule": number(gt=0)})
    obstacle_time_horizon: float = field(default=2.0, metadata={"rule": number(gt=0)})
    radius: float | None = field(default=None, metadata={"rule": optional(number(gt=0))})
    obstacle_radius: float = field(default=0.2, metadata={"rule": number(ge=0)})
    max_speed: float = field(default=2.0, metadata={"rule": number(gt=0)})
    neighbor_distance: float = field(default=3.0, metadata={"rule": number(gt=0)})
    max_neighbors: int = field(default=10, metadata={"rule": number(ge=0, integer=True)})
    time_step: float | None = field(default=None, metadata={"rule": optional(number(gt=0))})
    activation: str = field(default="always", metadata={"rule": one_of("obstacle", "always")})

    reference = "van den Berg, Guy, Lin, Manocha, ISRR 2011; RVO2 library"
    rotation_equivariant = True
    agent_interaction = True        # reciprocal among agents: pushes without any obstacle known

    def resolve(self, context: LawContext) -> "ORCALaw":
        """A copy with ``radius`` and ``time_step`` from ``context`` where they are ``None``."""
        radius, time_step = self.resolved(context)
        return dataclasses.replace(self, radius=radius, time_step=time_step)

    def resolved(self, context: LawContext | None) -> tuple[float, float]:
        """``(radius, time_step)``: as given, else from ``context``, else 0.2 m and 0.05 s."""
        radius = self.radius if self.radius is not None else (context.agent_radius if context else 0.2)
        time_step = self.time_step if self.time_step is not None else (context.dt if context else 0.05)
        return radius, time_step

    def _blocks(self, agent_pos, nominal_vel, perception, pad, context=None, walls_seen=None, with_agents=True):
        """Line-major ``(px, py, dx, dy, valid)`` each ``(K, B*N)``, ``active (B, N)`` and ``hard``
        ``(K, B*N)`` (the wall lines, first: hard in the 3-D LP, as RVO2's obstacle lines) or None.
        ``with_agents=False``: the walls' and the obstacles' lines only, ``hard`` never None."""
        radius, time_step = self.resolved(context)
        current = nominal_vel if context is None or context.velocity is None else context.velocity
        walls = None if context is None else context.walls
        if walls is not None and walls.count and perception.walls:
            walls_seen = perception.known[:, :, -perception.walls:].any(axis=2)
            perception = perception.without_walls()       # walls by their segments, not their nearest points
        known = perception.known
        B, N, M = known.shape
        A = B * N
        if self.activation == "always":
            active = np.ones((B, N), bool)
        else:                                             # a wall in sight counts as an obstacle known
            active = known.any(axis=2) if walls_seen is None else known.any(axis=2) | walls_seen
        reactive = None if context is None or context.reactive is None else \
            np.broadcast_to(np.asarray(context.reactive, bool), (B, N))
        if reactive is not None:
            active = active & reactive                   # a non-reacting agent keeps its nominal velocity
        line_major = lambda a: a.reshape(A, M).T  # noqa: E731  (B, N, M) -> (M, A)
        vx, vy = current[..., 0], current[..., 1]
        rel = perception.position - agent_pos[:, :, None]
        obs = _lines_xy(line_major(rel[..., 0]), line_major(rel[..., 1]),
                        line_major(vx[..., None] - perception.velocity[..., 0]),
                        line_major(vy[..., None] - perception.velocity[..., 1]), vx.reshape(A), vy.reshape(A),
                        radius + self.obstacle_radius, self.obstacle_time_horizon, time_step, 1.0)
        obs_valid = line_major(known) if obs[4] is None else obs[4] & line_major(known)
        if with_agents:
            find = neighbors if pad else _neighbor_lists
            idx, present = find(agent_pos, neighbor_distance=self.neighbor_distance,
                                max_neighbors=self.max_neighbors)
            if self.activation == "always" and reactive is None:
                share = 0.5
            else:
                # half toward a neighbour that solves ORCA too, all of it toward one that does not
                # (activation "obstacle" and no obstacle in sight, or not reacting: non-reciprocal)
                other_active = np.take_along_axis(np.broadcast_to(active[:, None, :], (B, N, N)), idx, axis=2) \
                    if idx.shape[2] else present
                share = np.where(other_active, 0.5, 1.0)
            agents = _agent_block(agent_pos, current, idx, present, share, 2 * radius, self.time_horizon,
                                  time_step, pad)
            px, py, dx, dy = (np.concatenate([o, a]) for o, a in zip(obs[:4], agents[:4]))
            valid = np.concatenate([obs_valid, agents[4]]) & active.reshape(A)
        else:                                             # the obstacles' lines only (the kernel adds the agents')
            px, py, dx, dy = (np.broadcast_to(o, (M, A)) for o in obs[:4])
            valid = obs_valid & active.reshape(A)
        hard = None
        if walls is not None and walls.count:
            w = wall_lines(agent_pos.reshape(A, 2), current.reshape(A, 2), walls, radius=radius,
                           time_horizon=self.obstacle_time_horizon,
                           range_=self.obstacle_time_horizon * self.max_speed + radius)
            px, py, dx, dy = (np.concatenate([a, b]) for a, b in zip(w[:4], (px, py, dx, dy)))
            wall_valid = w[4] & active.reshape(A)
            hard = np.concatenate([wall_valid, np.zeros(valid.shape, bool)])
            valid = np.concatenate([wall_valid, valid])
        elif not with_agents:
            hard = np.zeros(valid.shape, bool)
        return px, py, dx, dy, valid, active, hard

    def lines(self, agent_pos, nominal_vel, perception, context=None):
        """The ORCA lines of every agent: ``(point, direction (B, N, K, 2), valid (B, N, K),
        active (B, N))`` with ``K = J + M + min(max_neighbors, N - 1)``: the walls' obstacle
        lines first (``J`` of them where ``context.walls`` has walls; :func:`wall_lines`), then
        the obstacles (perception order), then neighbours, nearest first. Where ``valid`` is
        False the slot holds no line (its numbers mean nothing)."""
        B, N = perception.known.shape[:2]
        px, py, dx, dy, valid, active, _ = self._blocks(agent_pos, nominal_vel, perception, pad=True, context=context)
        K = valid.shape[0]
        point = np.stack([px.T, py.T], axis=-1).reshape(B, N, K, 2)
        direction = np.stack([dx.T, dy.T], axis=-1).reshape(B, N, K, 2)
        return point, direction, valid.T.reshape(B, N, K), active

    def velocity(self, agent_pos, nominal_vel, perception, context=None, walls_seen=None):
        """New velocities ``(B, N, 2)`` of the active agents (nominal elsewhere) and the mask
        ``(B, N)`` of agents whose half-planes did not meet inside the speed disc (3-D LP)."""
        B, N, _ = agent_pos.shape
        if _use_kernel(LAW_ENGINE, "auto") and (LAW_ENGINE == "numba" or _finite(agent_pos, nominal_vel)):
            *pre, active, hard = self._blocks(agent_pos, nominal_vel, perception, pad=False, context=context,
                                              walls_seen=walls_seen, with_agents=False)
            radius, time_step = self.resolved(context)
            current = nominal_vel if context is None or context.velocity is None else context.velocity
            return _kernel_velocity(np.asarray(agent_pos, float), np.asarray(current, float),
                                    np.asarray(nominal_vel, float), active, (*pre, hard),
                                    combined_radius=2 * radius, time_horizon=self.time_horizon, time_step=time_step,
                                    max_speed=self.max_speed, neighbor_distance=self.neighbor_distance,
                                    max_neighbors=self.max_neighbors)
        px, py, dx, dy, valid, active, hard = self._blocks(agent_pos, nominal_vel, perception, pad=False,
                                                           context=context, walls_seen=walls_seen)
        out = nominal_vel.reshape(-1, 2).copy()
        infeasible = np.zeros(B * N, bool)
        rows = np.flatnonzero(active.reshape(-1))
        if rows.size == B * N:
            x, y, infeasible = _solve(px, py, dx, dy, valid, self.max_speed, out[:, 0].copy(), out[:, 1].copy(),
                                      hard=hard)
            out[:, 0], out[:, 1] = x, y
        elif rows.size:
            x, y, bad = _solve(px[:, rows], py[:, rows], dx[:, rows], dy[:, rows], valid[:, rows], self.max_speed,
                               out[rows, 0], out[rows, 1], hard=None if hard is None else hard[:, rows])
            out[rows, 0], out[rows, 1] = x, y
            infeasible[rows] = bad
        return out.reshape(B, N, 2), infeasible.reshape(B, N)

    def push(self, agent_pos, nominal_vel, perception, context=None):
        """``(u_obs, infeasible)``: the push and the agents that fell back to the 3-D LP."""
        seen = None
        if context is not None and context.walls is not None and perception.walls:
            seen = _walls_in_sight(perception)             # (activation "obstacle": a wall in sight counts)
            perception = perception.without_walls()        # the walls by their segments (wall_lines)
        v, infeasible = self.velocity(agent_pos, nominal_vel, dense_perception(perception), context, walls_seen=seen)
        return v - nominal_vel, infeasible

    def __call__(self, agent_pos, nominal_vel, perception):
        return self.push(agent_pos, nominal_vel, perception)[0]
