"""Optimal Reciprocal Collision Avoidance (ORCA), vectorised over all agents of a batch.

The construction follows van den Berg, Guy, Lin and Manocha (ISRR 2011) and the RVO2
library (``Agent::computeNewVelocity``, ``linearProgram1/2/3``); the comments name the RVO2
function each block mirrors. Every agent of every batch element solves its own LP at the same
time: the incremental algorithms iterate over the constraint index ``k = 0..K-1`` with masks
(``K = M + max_neighbors``), never over agents.

A line is ``(point, direction)``; the permitted half-plane lies to its left:
``det(direction, point - v) <= 0``.

Array shapes (``A`` agents solved at once, ``K`` lines):

=========  =========  ===============================================
name       shape      meaning
=========  =========  ===============================================
point      (A, K, 2)  a point on each ORCA line, m/s
direction  (A, K, 2)  unit direction of each line
valid      (A, K)     the line exists (padding is ``False``)
result     (A, 2)     the new velocity, m/s
fail       (A,)       index of the first line LP2 could not satisfy, K if none
=========  =========  ===============================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.avoidance import register
from reformation.validation import number, one_of

__all__ = ["ORCALaw", "orca_lines", "linear_program2", "linear_program3", "solve_orca_lp", "neighbors"]

# RVO2's RVO_EPSILON (float32, 1e-5), tightened for float64: lines whose directions have a
# cross product at most this are treated as parallel.
_EPS = 1e-12


def _det(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _unit(w):
    """``w / |w|`` and ``|w|``; the zero vector stays zero."""
    length = np.hypot(w[..., 0], w[..., 1])
    return w / np.where(length > 0, length, 1.0)[..., None], length


def orca_lines(rel_pos, rel_vel, velocity, combined_radius, time_horizon, time_step, responsibility):
    """ORCA half-planes of one agent against one other disc (RVO2 ``computeNewVelocity``).

    Parameters
    ----------
    rel_pos : ndarray, shape (..., 2)
        Other minus self position, m.
    rel_vel : ndarray, shape (..., 2)
        Self minus other velocity, m/s.
    velocity : ndarray, shape (..., 2)
        The agent's current velocity (here: its nominal velocity), m/s.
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
    dist_sq = _dot(rel_pos, rel_pos)
    r_sq = combined_radius**2
    collide = dist_sq <= r_sq
    # No collision: the truncated velocity obstacle with cut-off circle of time tau.
    w = rel_vel - rel_pos / time_horizon
    unit_w, w_len = _unit(w)
    dot1 = _dot(w, rel_pos)
    cutoff = (dot1 < 0) & (dot1**2 > r_sq * w_len**2)
    dir_cut = np.stack([unit_w[..., 1], -unit_w[..., 0]], axis=-1)
    u_cut = (combined_radius / time_horizon - w_len)[..., None] * unit_w
    leg = np.sqrt(np.maximum(dist_sq - r_sq, 0.0))
    safe_sq = np.where(collide, 1.0, dist_sq)
    x, y = rel_pos[..., 0], rel_pos[..., 1]
    left = np.stack([x * leg - y * combined_radius, x * combined_radius + y * leg], axis=-1)
    right = -np.stack([x * leg + y * combined_radius, -x * combined_radius + y * leg], axis=-1)
    dir_leg = np.where((_det(rel_pos, w) > 0)[..., None], left, right) / safe_sq[..., None]
    u_leg = _dot(rel_vel, dir_leg)[..., None] * dir_leg - rel_vel
    # Collision: project on the cut-off circle of time time_step.
    wc = rel_vel - rel_pos / time_step
    unit_wc, wc_len = _unit(wc)
    dir_col = np.stack([unit_wc[..., 1], -unit_wc[..., 0]], axis=-1)
    u_col = (combined_radius / time_step - wc_len)[..., None] * unit_wc

    c, k = collide[..., None], cutoff[..., None]
    direction = np.where(c, dir_col, np.where(k, dir_cut, dir_leg))
    u = np.where(c, u_col, np.where(k, u_cut, u_leg))
    point = velocity + np.asarray(responsibility)[..., None] * u
    valid = ~collide | (wc_len > 0)
    return point, direction, valid


def _linear_program1(point, direction, valid, k, radius, opt, direction_opt):
    """RVO2 ``linearProgram1`` for line ``k`` on every row: the best point on line ``k``
    inside the disc and the half-planes of the valid lines ``i < k``. Returns ``(ok, result)``."""
    p, d = point[:, k], direction[:, k]
    dot = _dot(p, d)
    disc = dot**2 + radius**2 - _dot(p, p)
    ok = disc >= 0                                   # else the speed disc invalidates line k
    root = np.sqrt(np.maximum(disc, 0.0))
    t_left, t_right = -dot - root, -dot + root
    if k > 0:
        di, pi, vi = direction[:, :k], point[:, :k], valid[:, :k]
        den = _det(d[:, None], di)
        num = _det(di, p[:, None] - pi)
        parallel = np.abs(den) <= _EPS
        ok &= ~np.any(vi & parallel & (num < 0), axis=1)
        t = num / np.where(parallel, 1.0, den)
        bounds_right = vi & ~parallel & (den >= 0)
        bounds_left = vi & ~parallel & (den < 0)
        t_right = np.minimum(t_right, np.min(np.where(bounds_right, t, np.inf), axis=1))
        t_left = np.maximum(t_left, np.max(np.where(bounds_left, t, -np.inf), axis=1))
        ok &= t_left <= t_right
    if direction_opt:
        t = np.where(_dot(opt, d) > 0, t_right, t_left)
    else:
        t = np.clip(_dot(d, opt - p), t_left, t_right)
    return ok, p + t[:, None] * d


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
    A, K = valid.shape
    if direction_opt:
        result = opt * radius
    else:
        unit, speed = _unit(opt)
        result = np.where((speed > radius)[:, None], unit * radius, opt)
    fail = np.full(A, K)
    for k in range(K):
        violated = (fail == K) & valid[:, k] & (_det(direction[:, k], point[:, k] - result) > 0)
        rows = np.flatnonzero(violated)
        if rows.size == 0:
            continue
        ok, new = _linear_program1(point[rows], direction[rows], valid[rows], k, radius, opt[rows], direction_opt)
        result[rows[ok]] = new[ok]
        fail[rows[~ok]] = k
    return result, fail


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
    result = result.copy()
    A, K = valid.shape
    distance = np.zeros(A)
    for i in range(K):
        need = (i >= begin) & valid[:, i] & (_det(direction[:, i], point[:, i] - result) > distance)
        rows = np.flatnonzero(need)
        if rows.size == 0:
            continue
        pi, di = point[rows, i], direction[rows, i]
        pj, dj, vj = point[rows, :i], direction[rows, :i], valid[rows, :i]
        determinant = _det(di[:, None], dj)
        parallel = np.abs(determinant) <= _EPS
        same = parallel & (_dot(di[:, None], dj) > 0)          # same direction: no constraint
        along = _det(dj, pi[:, None] - pj) / np.where(parallel, 1.0, determinant)
        proj_point = np.where(parallel[..., None], 0.5 * (pi[:, None] + pj), pi[:, None] + along[..., None] * di[:, None])
        proj_dir, _ = _unit(dj - di[:, None])
        proj_valid = vj & ~same
        opt = np.stack([-di[:, 1], di[:, 0]], axis=-1)
        new, fail = linear_program2(proj_point, proj_dir, proj_valid, radius, opt, direction_opt=True)
        # fail < i "should in principle not happen" (RVO2): floating point; keep the result.
        keep = fail < i
        result[rows[~keep]] = new[~keep]
        distance[rows] = _det(di, pi - result[rows])
    return result


def solve_orca_lp(point, direction, valid, radius, opt):
    """LP2, then LP3 where LP2 is infeasible. Returns ``(velocity (A, 2), infeasible (A,))``."""
    K = valid.shape[1]
    result, fail = linear_program2(point, direction, valid, radius, opt)
    bad = np.flatnonzero(fail < K)
    if bad.size:
        result[bad] = linear_program3(point[bad], direction[bad], valid[bad], fail[bad], radius, result[bad])
    return result, fail < K


def neighbors(agent_pos, *, neighbor_distance, max_neighbors):
    """The ``max_neighbors`` nearest other agents of the same batch element within
    ``neighbor_distance``, nearest first.

    Dense: an ``(B, N, N)`` distance matrix and ``np.argpartition`` (a KD-tree would scale
    better for large swarms).

    Parameters
    ----------
    agent_pos : ndarray, shape (B, N, 2)

    Returns
    -------
    index : ndarray of int, shape (B, N, k)
        ``k = min(max_neighbors, N - 1)``.
    present : ndarray of bool, shape (B, N, k)
        The neighbour is within ``neighbor_distance`` (strictly, as RVO2).
    """
    B, N, _ = agent_pos.shape
    k = min(max_neighbors, N - 1)
    if k <= 0:
        return np.zeros((B, N, 0), dtype=np.intp), np.zeros((B, N, 0), bool)
    diff = agent_pos[:, None, :] - agent_pos[:, :, None]                # (B, i, j, 2)
    dist_sq = _dot(diff, diff)
    dist_sq[:, np.arange(N), np.arange(N)] = np.inf
    idx = np.argpartition(dist_sq, k - 1, axis=2)[:, :, :k] if k < N - 1 else np.argsort(dist_sq, axis=2, kind="stable")[:, :, :k]
    d = np.take_along_axis(dist_sq, idx, axis=2)
    order = np.lexsort((idx, d), axis=2)                                # by distance, then index
    idx = np.take_along_axis(idx, order, axis=2)
    d = np.take_along_axis(d, order, axis=2)
    return idx, d < neighbor_distance**2


@register("orca")
@dataclass(frozen=True)
class ORCALaw:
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
    radius : float
        Agent radius ``> 0``, m. Default 0.2 (the scenarios' collision radius).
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
    time_step : float
        ``> 0``, s, the ``w`` of the overlapping case: should equal ``simulation.dt``.
        Default 0.05.
    activation : {"always", "obstacle"}
        ``always`` (default): every agent solves ORCA at every step, as RVO2 does. Agents
        avoid each other reciprocally with no obstacle in sight, and the speed disc always
        binds. ``obstacle``: an agent that perceives no known obstacle keeps its nominal
        velocity; an agent that perceives one solves ORCA against the obstacles and its
        neighbours, taking half of the responsibility toward neighbours that solve ORCA too
        and all of it toward those that do not.

    Notes
    -----
    The law is stateless: the "current velocity" of RVO2 is the nominal velocity, both for
    the agent itself and for its neighbours (so reciprocity assumes the neighbours would move
    at their nominal velocities). Obstacles are discs of ``obstacle_radius`` moving at their
    perceived velocities. All lines, obstacle lines included, are soft in the 3-D LP.

    References
    ----------
    J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance",
    Robotics Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 3-19, 2011.
    RVO2 Library, https://gamma.cs.unc.edu/RVO2/ (``Agent.cpp``).

    Examples
    --------
    Two agents head-on at 1 m/s, 2 m apart: each takes half of the change.

    >>> law = ORCALaw(activation="always", time_horizon=2.0, radius=0.5)
    >>> from reformation.sensing import Perception
    >>> none = Perception(np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0, 2)), np.zeros((1, 2, 0), bool))
    >>> u = law(np.array([[[0.0, 0.0], [2.0, 0.0]]]), np.array([[[1.0, 0.0], [-1.0, 0.0]]]), none)
    >>> np.allclose(u[0, 0], -u[0, 1])
    True
    """

    time_horizon: float = field(default=2.0, metadata={"rule": number(gt=0)})
    obstacle_time_horizon: float = field(default=2.0, metadata={"rule": number(gt=0)})
    radius: float = field(default=0.2, metadata={"rule": number(gt=0)})
    obstacle_radius: float = field(default=0.2, metadata={"rule": number(ge=0)})
    max_speed: float = field(default=2.0, metadata={"rule": number(gt=0)})
    neighbor_distance: float = field(default=3.0, metadata={"rule": number(gt=0)})
    max_neighbors: int = field(default=10, metadata={"rule": number(ge=0, integer=True)})
    time_step: float = field(default=0.05, metadata={"rule": number(gt=0)})
    activation: str = field(default="always", metadata={"rule": one_of("obstacle", "always")})

    reference = "van den Berg, Guy, Lin, Manocha, ISRR 2011; RVO2 library"
    rotation_equivariant = True
    agent_interaction = True        # reciprocal among agents: pushes without any obstacle known

    def lines(self, agent_pos, nominal_vel, perception):
        """The ORCA lines of every agent: ``(point, direction (B, N, K, 2), valid (B, N, K),
        active (B, N))``; obstacles first (perception order), then neighbours, nearest first."""
        known = perception.known
        active = known.any(axis=2) if self.activation == "obstacle" else np.ones(known.shape[:2], bool)
        v = nominal_vel[:, :, None]
        op, od, ov = orca_lines(perception.position - agent_pos[:, :, None], v - perception.velocity, v,
                                self.radius + self.obstacle_radius, self.obstacle_time_horizon, self.time_step, 1.0)
        idx, present = neighbors(agent_pos, neighbor_distance=self.neighbor_distance, max_neighbors=self.max_neighbors)
        take = lambda x: np.take_along_axis(x[:, None], idx[..., None], axis=2)  # noqa: E731  (B, N, k, ...)
        other_active = np.take_along_axis(active[:, None, :], idx, axis=2) if idx.shape[2] else present
        share = np.where(other_active, 0.5, 1.0)
        ap, ad, av = orca_lines(take(agent_pos) - agent_pos[:, :, None], v - take(nominal_vel), v,
                                2 * self.radius, self.time_horizon, self.time_step, share)
        point = np.concatenate([op, ap], axis=2)
        direction = np.concatenate([od, ad], axis=2)
        valid = np.concatenate([ov & known, av & present], axis=2) & active[..., None]
        return point, direction, valid, active

    def velocity(self, agent_pos, nominal_vel, perception):
        """New velocities ``(B, N, 2)`` of the active agents (nominal elsewhere) and the mask
        ``(B, N)`` of agents whose half-planes did not meet inside the speed disc (3-D LP)."""
        B, N, _ = agent_pos.shape
        point, direction, valid, active = self.lines(agent_pos, nominal_vel, perception)
        K = valid.shape[2]
        rows = np.flatnonzero(active.reshape(-1))
        out = nominal_vel.reshape(-1, 2).copy()
        infeasible = np.zeros(B * N, bool)
        if rows.size:
            v, bad = solve_orca_lp(point.reshape(B * N, K, 2)[rows], direction.reshape(B * N, K, 2)[rows],
                                   valid.reshape(B * N, K)[rows], self.max_speed, out[rows])
            out[rows] = v
            infeasible[rows] = bad
        return out.reshape(B, N, 2), infeasible.reshape(B, N)

    def push_with_status(self, agent_pos, nominal_vel, perception):
        """``(u_obs, infeasible)``: the push and the agents that fell back to the 3-D LP."""
        v, infeasible = self.velocity(agent_pos, nominal_vel, perception)
        return v - nominal_vel, infeasible

    def __call__(self, agent_pos, nominal_vel, perception):
        return self.push_with_status(agent_pos, nominal_vel, perception)[0]
