"""The swarm engine's kernels: one step of a large formation and its online metrics, compiled
by numba (:mod:`reformation.sim.swarm` drives them, one call per stage and step).

Each function mirrors a stage of :func:`reformation.sim.step.step` on the tree paths, or the
tree path of a metric, with the same arithmetic in the same order (``tests/test_swarm_engine.py``
checks positions and metrics against the NumPy tree path and the dense reference):

* proximity comes from a uniform grid (a cell list) instead of KD-trees, and from neighbour
  lists (Verlet lists) built on it: each agent's obstacles within ``max(nearest distance,
  detection radius, largest collision radius) + 2 skin`` at the build, kept while the largest
  agent move plus the largest obstacle move since then stays within the skin; the agent pairs
  within ``max(collision radius, smallest separation so far) + 2 skin``, kept while the two
  largest agent moves add up to at most ``2 skin``. Every list is exact, not approximate: an
  obstacle or an agent that is not on it is farther than anything that matters
  (docs/swarms.md);
* eq. (2) is summed per receiver over its arcs in arc order, as SciPy's sparse product does
  (``A xi - D xi``), and over the active arcs for a receiver with an arc down, as
  :func:`reformation.core.formation._operator_velocity` does;
* the sign laws' push (eqs. 4-8) is summed per agent over its known pairs in (agent, obstacle)
  order, as ``np.bincount`` does.

numba's cache cannot load recursive functions (it crashes): everything here is iterative.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from reformation.sim._kernel import _sqrt_le, _sqrt_lt, sign_push

# numba's disk cache sees this file's text only: the lines below change with the sources of
# _jit.py and _kernel.py (tests/test_kernel_cache.py), so that a change there recompiles this
# module's kernels.
# numba cache: compiled with reformation.sim._jit sha256 876f11098b4aaea4
# numba cache: compiled with reformation.sim._kernel sha256 30f616363ab0b8fb

_INF = np.inf
_FAR = -(1 << 40)          # the cell index of a coordinate no grid can reach


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def inflated(radius):
    """``reformation.core.spatial._inflated``: a radius enlarged against rounding."""
    return radius * (1 + 1e-9) + 1e-12


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _le(d2, r):
    """``sqrt(d2) <= r``, exactly as computed with the root (:func:`reformation.sim._kernel._sqrt_le`)."""
    return _sqrt_le(d2, r, r * r)


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _lt(d2, r):
    """``sqrt(d2) < r`` (:func:`reformation.sim._kernel._sqrt_lt`)."""
    return _sqrt_lt(d2, r, r * r)


# --- the uniform grid -------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model='numpy')
def grid_build(points, h_target, max_cells):
    """A cell list of ``points`` ``(n, 2)``: cells of side ``h`` (``h_target``, enlarged until
    the bounding box has at most ``max_cells`` cells) over the points' bounding box.
    Returns ``(x0, y0, h, nx, ny, start, items)``: the points of cell ``c = cy * nx + cx`` are
    ``items[start[c]:start[c + 1]]``, in increasing index."""
    n = points.shape[0]
    x0, y0, x1, y1 = _INF, _INF, -_INF, -_INF
    for i in range(n):
        x0 = min(x0, points[i, 0])
        x1 = max(x1, points[i, 0])
        y0 = min(y0, points[i, 1])
        y1 = max(y1, points[i, 1])
    if n == 0 or not (math.isfinite(x1 - x0) and math.isfinite(y1 - y0)):
        x0 = y0 = x1 = y1 = 0.0          # nothing, or a diverged run: one cell (slow, never out of bounds)
    h = max(h_target, 1e-9)
    while True:
        nx = int((x1 - x0) / h) + 1
        ny = int((y1 - y0) / h) + 1
        if nx * ny <= max_cells:
            break
        h *= 1.5
    cell = np.empty(n, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        fx, fy = (points[i, 0] - x0) / h, (points[i, 1] - y0) / h
        cx = min(int(fx), nx - 1) if fx >= 0 else 0          # NaN, inf: cell 0 (a diverged run)
        cy = min(int(fy), ny - 1) if fy >= 0 else 0
        if not fx < nx:
            cx = nx - 1 if fx >= nx else 0
        if not fy < ny:
            cy = ny - 1 if fy >= ny else 0
        c = cy * nx + cx
        cell[i] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        c = cell[i]
        items[fill[c]] = i
        fill[c] += 1
    return x0, y0, h, nx, ny, start, items


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _cell_of(x, x0, h):
    """The (unclamped) cell index of coordinate ``x``."""
    f = (x - x0) / h
    if not abs(f) < 4e18:               # NaN or far out: a cell index no range can reach
        return _FAR
    return int(math.floor(f))  # noqa: RUF046 (numba: the int cell index, explicitly)


@njit(cache=True, nogil=True, error_model='numpy')
def _nearest_in_grid(x, y, pts, x0, y0, h, nx, ny, start, items, skip):
    """The squared distance from ``(x, y)`` to the nearest point of the grid other than
    ``skip`` (``inf`` if none), by rings of cells: after the rings up to ``r`` every point
    not yet seen is at least ``r h`` away."""
    cx, cy = _cell_of(x, x0, h), _cell_of(y, y0, h)
    best = _INF
    if cx == _FAR or cy == _FAR:                # NaN or astronomically far (a diverged run)
        return best
    r = 0
    reach = max(max(cx, nx - 1 - cx), max(cy, ny - 1 - cy))        # the ring that covers the grid
    while True:
        ylo, yhi = max(cy - r, 0), min(cy + r, ny - 1)
        for gy in range(ylo, yhi + 1):
            edge = gy == cy - r or gy == cy + r
            gx = max(cx - r, 0)
            gxe = min(cx + r, nx - 1)
            while gx <= gxe:
                c = gy * nx + gx
                for q in range(start[c], start[c + 1]):
                    j = items[q]
                    if j == skip:
                        continue
                    dx = pts[j, 0] - x
                    dy = pts[j, 1] - y
                    best = min(best, dx * dx + dy * dy)
                if edge or gx == cx + r:
                    gx += 1
                else:                                    # inside rows: the two border cells only
                    gx = cx + r if cx + r > gx else gx + 1
        if r >= reach:
            return best
        bound = r * h * (1 - 1e-9)
        if best <= bound * bound:
            return best
        r += 1


# --- agent-obstacle neighbour lists ------------------------------------------------------------


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _obstacles_near(x, y, rad, o, x0, y0, h, nx, ny, start, items, out, at):
    """The obstacles within ``rad`` of ``(x, y)`` (the cells it reaches), written to
    ``out[at:]`` unless ``out`` is empty; returns how many."""
    reach = int(math.ceil(rad / h + 1e-9))  # noqa: RUF046
    cx, cy = _cell_of(x, x0, h), _cell_of(y, y0, h)
    n = 0
    for gy in range(max(cy - reach, 0), min(cy + reach, ny - 1) + 1):
        for gx in range(max(cx - reach, 0), min(cx + reach, nx - 1) + 1):
            c = gy * nx + gx
            for q in range(start[c], start[c + 1]):
                j = items[q]
                dx = o[j, 0] - x
                dy = o[j, 1] - y
                if _le(dx * dx + dy * dy, rad):
                    if out.shape[0]:
                        out[at + n] = j
                    n += 1
    return n


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _sort_run(a, lo, hi):
    """``a[lo:hi]`` sorted in place (insertion sort: a few members each)."""
    for k in range(lo + 1, hi):
        v = a[k]
        b = k - 1
        while b >= lo and a[b] > v:
            a[b + 1] = a[b]
            b -= 1
        a[b + 1] = v


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def obstacle_lists(p, o, floor_radius, skin, h_target):
    """Each agent's obstacles within ``inflated(max(nearest, floor_radius) + 2 skin)`` at the
    build, in increasing obstacle index: ``(start (N + 1,), members (C,))``."""
    N, M = p.shape[0], o.shape[0]
    x0, y0, h, nx, ny, start, items = grid_build(o, h_target, max(4 * M, 16))
    radius = np.empty(N)
    count = np.zeros(N + 1, np.int64)
    none = np.zeros(0, np.int64)
    for i in prange(N):
        x, y = p[i, 0], p[i, 1]
        near = math.sqrt(_nearest_in_grid(x, y, o, x0, y0, h, nx, ny, start, items, -1))
        radius[i] = inflated(max(near, floor_radius) + 2 * skin)
        count[i + 1] = _obstacles_near(x, y, radius[i], o, x0, y0, h, nx, ny, start, items, none, 0)
    for i in range(N):
        count[i + 1] += count[i]
    members = np.empty(count[N], np.int64)
    for i in prange(N):
        lo = count[i]
        at = lo + _obstacles_near(p[i, 0], p[i, 1], radius[i], o, x0, y0, h, nx, ny, start, items, members, lo)
        _sort_run(members, lo, at)
    return count, members


# --- agent-agent neighbour lists ---------------------------------------------------------------


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def nearest_separation(p, h_target):
    """The smallest distance between two agents (``inf`` for one agent): each agent's nearest
    other agent, by rings of grid cells."""
    N = p.shape[0]
    x0, y0, h, nx, ny, start, items = grid_build(p, h_target, max(4 * N, 16))
    best = np.empty(N)
    for i in prange(N):
        best[i] = _nearest_in_grid(p[i, 0], p[i, 1], p, x0, y0, h, nx, ny, start, items, i)
    low = _INF
    for i in range(N):
        low = min(low, best[i])
    return math.sqrt(low)


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _pairs_of(i, p, radius, x0, y0, h, nx, ny, start, items, out_j, at):
    """The agents ``j > i`` within ``radius`` of agent ``i`` (the 3 x 3 cells around it), written
    to ``out_j[at:]`` unless ``out_j`` is empty; returns how many."""
    x, y = p[i, 0], p[i, 1]
    cx, cy = _cell_of(x, x0, h), _cell_of(y, y0, h)
    n = 0
    for gy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
        for gx in range(max(cx - 1, 0), min(cx + 1, nx - 1) + 1):
            c = gy * nx + gx
            for q in range(start[c], start[c + 1]):
                j = items[q]
                if j <= i:
                    continue
                dx = p[j, 0] - x
                dy = p[j, 1] - y
                if _le(dx * dx + dy * dy, radius):
                    if out_j.shape[0]:
                        out_j[at + n] = j
                    n += 1
    return n


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def agent_pairs(p, radius):
    """The pairs ``i < j`` within ``radius`` (sorted by ``(i, j)``): ``(i (P,), j (P,))``."""
    N = p.shape[0]
    # cells a little wider than the radius: a pair within it is in neighbouring cells, rounding included
    x0, y0, h, nx, ny, start, items = grid_build(p, radius * (1 + 1e-9) + 1e-12, max(4 * N, 16))
    count = np.zeros(N + 1, np.int64)
    none = np.zeros(0, np.int64)
    for i in prange(N):
        count[i + 1] = _pairs_of(i, p, radius, x0, y0, h, nx, ny, start, items, none, 0)
    for i in range(N):
        count[i + 1] += count[i]
    pi = np.empty(count[N], np.int64)
    pj = np.empty(count[N], np.int64)
    for i in prange(N):
        lo = count[i]
        at = lo + _pairs_of(i, p, radius, x0, y0, h, nx, ny, start, items, pj, lo)
        for a in range(lo, at):
            pi[a] = i
        _sort_run(pj, lo, at)
    return pi, pj


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _seen(key, contacts, old, n_old):
    """A contact ``key`` of this frame (keys come in increasing order) against last frame's
    sorted ``contacts[:n_old]``, scanned from ``old``: ``(old, 1)`` at its onset, else ``(old, 0)``."""
    while old < n_old and contacts[old] < key:
        old += 1
    return old, 0 if old < n_old and contacts[old] == key else 1


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _top_two(d, first, second):
    """``(first, second)``, the largest and second largest so far, after ``d``."""
    if d > first:
        return d, first
    if d > second:
        return first, d
    return first, second


@njit(cache=True, nogil=True, error_model='numpy')
def displacements(a, ref1, ref2):
    """The largest ``|a_i - ref1_i|``, and the largest and second largest ``|a_i - ref2_i|``."""
    top, first, second = 0.0, 0.0, 0.0
    for i in range(a.shape[0]):
        dx = a[i, 0] - ref1[i, 0]
        dy = a[i, 1] - ref1[i, 1]
        top = max(top, dx * dx + dy * dy)
        dx = a[i, 0] - ref2[i, 0]
        dy = a[i, 1] - ref2[i, 1]
        first, second = _top_two(dx * dx + dy * dy, first, second)
    return math.sqrt(top), math.sqrt(first), math.sqrt(second)


@njit(cache=True, nogil=True, error_model='numpy')
def displacement(a, ref):
    """The largest and second largest ``|a_i - ref_i|``."""
    first, second = 0.0, 0.0
    for i in range(a.shape[0]):
        dx = a[i, 0] - ref[i, 0]
        dy = a[i, 1] - ref[i, 1]
        first, second = _top_two(dx * dx + dy * dy, first, second)
    return math.sqrt(first), math.sqrt(second)


# --- the step ------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def links(p, link_pairs, link_of_arc, comm_range, hysteresis, dwell, memoryless, up, streak, link_len):
    """Eq. (11) on the arcs, in place: ``up`` and ``streak`` (E,); ``link_len`` (L,) the
    squared lengths, measured once per unordered pair (:func:`reformation.core.links.update_links`)."""
    L, E = link_pairs.shape[0], link_of_arc.shape[0]
    for ll in prange(L):
        a, b = link_pairs[ll, 0], link_pairs[ll, 1]
        dx = p[a, 0] - p[b, 0]
        dy = p[a, 1] - p[b, 1]
        link_len[ll] = dx * dx + dy * dy             # squared; compared as its root would be
    restore_at = comm_range - hysteresis
    for e in prange(E):
        d2 = link_len[link_of_arc[e]]
        if memoryless:
            up[e] = _le(d2, comm_range)
        else:
            was = up[e]
            restorable = _le(d2, restore_at) if restore_at >= 0 else False
            s = streak[e] + 1 if (not was) and restorable else 0
            now = _le(d2, comm_range) if was else (restorable and s > dwell)
            up[e] = now
            streak[e] = 0 if now else s


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def nominal_velocity(p, offsets, indptr, senders, degree, up, prev_up, fuse_links, comm_range, gain, leader, ref_pos,
                     ref_vel, tracking, feedforward, out):
    """Eq. (2) and the leader's drive (:func:`reformation.sim.step.consensus_stage`,
    :func:`~reformation.sim.step.leader_stage`): the nominal velocity into ``out`` (N, 2).
    ``fuse_links``: eq. (11) without memory computed here first, arc by arc (the length of arc
    ``(i, j)`` is the length of its link: the squares of ``x_i - x_j`` and ``x_j - x_i`` are the
    same numbers), into ``up``. Returns ``(arcs down, arcs changed against prev_up)``."""
    N = p.shape[0]
    n_down = 0
    n_changed = 0
    for i in prange(N):
        xi0 = p[i, 0] - offsets[i, 0]
        xi1 = p[i, 1] - offsets[i, 1]
        lo, hi = indptr[i], indptr[i + 1]
        every = True
        down_here = 0
        changed_here = 0
        a0, a1 = 0.0, 0.0                # sum of xi_j over the arcs (every arc up)
        s0, s1 = 0.0, 0.0                # sum of (xi_j - xi_i) a'_ij (an arc down)
        for e in range(lo, hi):
            j = senders[e]
            pj0, pj1 = p[j, 0], p[j, 1]
            if fuse_links:
                dx = p[i, 0] - pj0
                dy = p[i, 1] - pj1
                up[e] = _le(dx * dx + dy * dy, comm_range)
            w = 1.0
            if not up[e]:
                every = False
                down_here += 1
                w = 0.0
            if up[e] != prev_up[e]:
                changed_here += 1
            x0, x1 = pj0 - offsets[j, 0], pj1 - offsets[j, 1]
            a0 += x0
            a1 += x1
            s0 += (x0 - xi0) * w
            s1 += (x1 - xi1) * w
        n_down += down_here
        n_changed += changed_here
        if every:            # A xi - D xi, A xi summed over the columns in order (scipy's csr product)
            s0 = a0 - degree[i] * xi0
            s1 = a1 - degree[i] * xi1
        # else: the sum over the arcs of (xi_j - xi_i) * a'_ij from 0, as for the receivers with an
        # arc down in reformation.core.formation._operator_velocity
        u0, u1 = gain * s0, gain * s1
        if feedforward:
            u0 = u0 + ref_vel[0]
            u1 = u1 + ref_vel[1]
        out[i, 0], out[i, 1] = u0, u1
    d0 = ref_vel[0] + tracking * (ref_pos[0] - p[leader, 0])
    d1 = ref_vel[1] + tracking * (ref_pos[1] - p[leader, 1])
    if feedforward:
        out[leader, 0] += d0 - ref_vel[0]
        out[leader, 1] += d1 - ref_vel[1]
    else:
        out[leader, 0] += d0
        out[leader, 1] += d1
    return n_down, n_changed


@njit(cache=True, nogil=True, error_model='numpy')
def sample(p, o, ostart, members, radius, t, key, spos, stime, svel, scount):
    """One sampling instant of eq. (3) (:func:`reformation.core.sensing.sample_pairs`, no noise,
    no missed samples): the pairs within ``radius`` from the neighbour lists, sorted by
    ``agent * M + obstacle``, merged with the previous state (sorted the same way).
    Returns the new ``(key, sample_pos, sample_time, velocity, count)``."""
    N, M = p.shape[0], o.shape[0]
    n_new = 0
    for i in range(N):
        for q in range(ostart[i], ostart[i + 1]):
            j = members[q]
            dx = o[j, 0] - p[i, 0]
            dy = o[j, 1] - p[i, 1]
            if _le(dx * dx + dy * dy, radius):
                n_new += 1
    nkey = np.empty(n_new, np.int64)
    npos = np.empty((n_new, 2))
    ntime = np.empty(n_new)
    nvel = np.empty((n_new, 2))
    ncount = np.empty(n_new, np.int8)
    at, old, n_old = 0, 0, key.shape[0]
    for i in range(N):
        for q in range(ostart[i], ostart[i + 1]):
            j = members[q]
            dx = o[j, 0] - p[i, 0]
            dy = o[j, 1] - p[i, 1]
            if not _le(dx * dx + dy * dy, radius):
                continue
            k = i * M + j
            while old < n_old and key[old] < k:
                old += 1
            found = old < n_old and key[old] == k
            c0 = scount[old] if found else 0
            px = spos[old, 0] if found else 0.0
            py = spos[old, 1] if found else 0.0
            t_old = stime[old] if found else 0.0
            vx = svel[old, 0] if found else 0.0
            vy = svel[old, 1] if found else 0.0
            elapsed = t - t_old
            mx, my = o[j, 0], o[j, 1]
            if c0 >= 1 and elapsed > 0:
                vx = (mx - px) / elapsed
                vy = (my - py) / elapsed
            nkey[at] = k
            npos[at, 0], npos[at, 1] = mx, my
            ntime[at] = t
            nvel[at, 0], nvel[at, 1] = vx, vy
            ncount[at] = min(c0 + 1, 2)
            at += 1
    return nkey, npos, ntime, nvel, ncount


@njit(cache=True, nogil=True, error_model='numpy')
def avoidance(p, nominal, t, oracle, key, spos, stime, svel, scount, M, o, ov, ostart, members, radius,
              law, gain, prot, q, approach_gate, avoiding, axis_factor, u_obs):
    """The sign laws' push on the known pairs, summed per agent from 0 in pair order, into
    ``u_obs`` (N, 2): estimate sensing from the state (count >= 2, the last sample advanced by
    the estimate); ``oracle``: the true obstacles within ``radius`` (from the lists)."""
    N = p.shape[0]
    for i in range(N):
        u_obs[i, 0], u_obs[i, 1] = 0.0, 0.0
    if law == 0:
        return
    if oracle:
        for i in range(N):
            for qq in range(ostart[i], ostart[i + 1]):
                j = members[qq]
                dx = o[j, 0] - p[i, 0]
                dy = o[j, 1] - p[i, 1]
                if not _le(dx * dx + dy * dy, radius):
                    continue
                a, b = sign_push(o[j, 0] - p[i, 0], o[j, 1] - p[i, 1], nominal[i, 0] - ov[j, 0], nominal[i, 1] - ov[j, 1],
                             gain, prot, q, approach_gate, avoiding, axis_factor)
                u_obs[i, 0] += a
                u_obs[i, 1] += b
        return
    for k in range(key.shape[0]):
        if scount[k] < 2:
            continue
        i = key[k] // M
        dt = t - stime[k]
        x = spos[k, 0] + svel[k, 0] * dt
        y = spos[k, 1] + svel[k, 1] * dt
        a, b = sign_push(x - p[i, 0], y - p[i, 1], nominal[i, 0] - svel[k, 0], nominal[i, 1] - svel[k, 1],
                     gain, prot, q, approach_gate, avoiding, axis_factor)
        u_obs[i, 0] += a
        u_obs[i, 1] += b


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def advance(p, nominal, u_obs, dt, velocity, p_next):
    """``desired = nominal + u_obs`` and the Euler step ``p + dt desired`` (single integrator)."""
    for i in prange(p.shape[0]):
        v0 = nominal[i, 0] + u_obs[i, 0]
        v1 = nominal[i, 1] + u_obs[i, 1]
        velocity[i, 0], velocity[i, 1] = v0, v1
        p_next[i, 0] = p[i, 0] + dt * v0
        p_next[i, 1] = p[i, 1] + dt * v1


# --- the online metrics --------------------------------------------------------------------------

# scalar accumulators (reformation.sim._kernel's O_* columns are filled from these by the engine)
(S_MIN_SEP, S_SETTLE_TIME, S_PEAK, S_PEAK_AFTER, S_EMAX, S_SUM_MAX, S_SUM_RMS, S_FIRST_BREAK,
 S_WITHIN_SINCE, S_ALL_UP_SINCE, S_SETTLED, S_ALL_UP, S_COUNT) = range(13)
(C_COLLISIONS, C_COLLISION_STEPS, C_AGENT_COLLISIONS, C_MAX_OUTAGE, C_MAX_LINK_OUTAGE, C_SENT, C_ARCS_DOWN,
 C_N_CONTACTS, C_N_AGENT_CONTACTS, C_LINKS_DOWN, C_COUNT) = range(11)


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def obstacle_metrics(k, steps, p, o, obstacle_radius, ostart, members, prot, min_clear, prot_steps,
                     contacts, new_contacts, any_hit, ci):
    """Clearance, contacts and protection time of one frame (the tree path of
    :class:`reformation.metrics.proximity.Proximity`): each agent's nearest obstacle from its
    list; the contacts ``d < r_j``, as sorted keys ``agent * M + obstacle``, counted at onset
    against ``contacts[:ci[C_N_CONTACTS]]``; time counted for frames ``k < steps``.
    ``new_contacts`` has room for every listed pair; ``any_hit`` (N,) is scratch."""
    N, M = p.shape[0], o.shape[0]
    for i in prange(N):
        best2 = _INF
        hit = False
        for q in range(ostart[i], ostart[i + 1]):
            j = members[q]
            dx = o[j, 0] - p[i, 0]
            dy = o[j, 1] - p[i, 1]
            d2 = dx * dx + dy * dy
            best2 = min(best2, d2)
            if _lt(d2, obstacle_radius[j]):
                hit = True
        best = math.sqrt(best2)                  # the root of the smallest square is the smallest root
        any_hit[i] = hit
        min_clear[i] = min(min_clear[i], best)
        if k < steps and best <= prot:
            prot_steps[i] += 1
    n, old, n_old, onsets = 0, 0, ci[C_N_CONTACTS], 0
    for i in range(N):
        if not any_hit[i]:
            continue
        for q in range(ostart[i], ostart[i + 1]):
            j = members[q]
            dx = o[j, 0] - p[i, 0]
            dy = o[j, 1] - p[i, 1]
            if _lt(dx * dx + dy * dy, obstacle_radius[j]):
                old, onset = _seen(i * M + j, contacts, old, n_old)
                onsets += onset
                new_contacts[n] = i * M + j
                n += 1
    ci[C_COLLISIONS] += onsets
    if k < steps and n > 0:
        ci[C_COLLISION_STEPS] += 1
    ci[C_N_CONTACTS] = n
    return n


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def agent_metrics(p, pi, pj, radius, agent_radius, contacts, new_contacts, cf, ci):
    """The smallest separation and the agent contacts of one frame, from the candidate pairs
    (:class:`reformation.metrics.proximity.Proximity`'s tree path): the pairs within
    ``radius`` lower the minimum, those ``< agent_radius`` are contacts (sorted keys ``i * N +
    j``), counted at onset."""
    N, P = p.shape[0], pi.shape[0]
    low = _INF
    n_hit = 0
    for q in prange(P):
        i, j = pi[q], pj[q]
        dx = p[j, 0] - p[i, 0]
        dy = p[j, 1] - p[i, 1]
        d2 = dx * dx + dy * dy
        if _le(d2, radius):
            low = min(low, d2)
        if _lt(d2, agent_radius):
            n_hit += 1
    cf[S_MIN_SEP] = min(cf[S_MIN_SEP], math.sqrt(low))
    n, old, n_old, onsets = 0, 0, ci[C_N_AGENT_CONTACTS], 0
    if n_hit:
        for q in range(P):
            i, j = pi[q], pj[q]
            dx = p[j, 0] - p[i, 0]
            dy = p[j, 1] - p[i, 1]
            if _lt(dx * dx + dy * dy, agent_radius):
                old, onset = _seen(i * N + j, contacts, old, n_old)
                onsets += onset
                new_contacts[n] = i * N + j
                n += 1
    ci[C_AGENT_COLLISIONS] += onsets
    ci[C_N_AGENT_CONTACTS] = n
    return n


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def agent_frame_metrics(k, steps, t, p, leader, rel_offsets, ref_pos, nominal, u_obs, velocity, p_next, dt,
                        window, dead_distance, dead_progress, effort, path, avoid_steps,
                        peak, since, place, dead, err2, emax_part):
    """:func:`advance` and the effort, formation error and deadlock of the frame, per agent, in
    one pass (``err2`` (N,) gets the squared errors, ``emax_part`` (N,) the errors); returns
    ``emax``."""
    N = p.shape[0]
    lx, ly = p[leader, 0], p[leader, 1]
    for i in prange(N):
        v0 = nominal[i, 0] + u_obs[i, 0]
        v1 = nominal[i, 1] + u_obs[i, 1]
        velocity[i, 0], velocity[i, 1] = v0, v1
        p_next[i, 0] = p[i, 0] + dt * v0
        p_next[i, 1] = p[i, 1] + dt * v1
        if k < steps:
            ox, oy = u_obs[i, 0], u_obs[i, 1]
            if ox != 0 or oy != 0:               # else |u_obs| = 0 adds nothing
                push = math.sqrt(ox * ox + oy * oy)
                if push > 0:
                    avoid_steps[i] += 1
                effort[i] += push * dt
            path[i] += math.sqrt(velocity[i, 0] * velocity[i, 0] + velocity[i, 1] * velocity[i, 1]) * dt
        # formation error |p_i - p_leader - (Delta_i - Delta_leader)|
        ex = (p[i, 0] - lx) - rel_offsets[i, 0]
        ey = (p[i, 1] - ly) - rel_offsets[i, 1]
        e = math.sqrt(ex * ex + ey * ey)
        emax_part[i] = e
        err2[i] = e * e
        # deadlock (reformation.metrics.deadlock.Deadlock)
        rx = ref_pos[0] + rel_offsets[i, 0]
        ry = ref_pos[1] + rel_offsets[i, 1]
        dx, dy = p[i, 0] - rx, p[i, 1] - ry
        d2 = dx * dx + dy * dy
        if _le(d2, dead_distance):               # near the reference: no stall
            peak[i] = np.nan
            continue
        d = math.sqrt(d2)
        away = True
        mx, my = p[i, 0] - place[i, 0], p[i, 1] - place[i, 1]
        fresh = away and (np.isnan(peak[i]) or d < peak[i] - dead_progress
                          or not _le(mx * mx + my * my, dead_distance))
        if fresh:
            peak[i] = d
            since[i] = k
            place[i, 0], place[i, 1] = p[i, 0], p[i, 1]
        elif away:
            peak[i] = d if np.isnan(peak[i]) else max(peak[i], d)
        else:
            peak[i] = np.nan
        if away and k - since[i] >= window:
            dead[i] = True
    emax = emax_part[0]
    for i in range(1, N):
        emax = max(emax, emax_part[i])
    return emax


@njit(cache=True, nogil=True, error_model='numpy')
def link_metrics(k, t, up, prev_up, link_of_arc, link_down, prev_link_down, arc_out, link_out, n_down, changed, cf, ci):
    """Link events of one frame (:class:`reformation.metrics.links.LinkEvents`, settling's
    ``all_up``), with ``cf[S_SETTLED]`` the settled-before flag; ``arc_out`` (E, 2) breaks and
    recoveries, ``link_out`` (L, 3) breaks, transient breaks, down at the end. ``n_down``: arcs
    down now; ``changed``: whether any arc changed since the previous frame (``prev_up``; the
    links are looked at only then: ``ci[C_LINKS_DOWN]`` keeps their count)."""
    E, L = up.shape[0], link_down.shape[0]
    before = cf[S_SETTLED] > 0
    changed = changed and k > 0
    if changed or k == 0:
        n_link_down = 0
        for ll in range(L):
            link_down[ll] = False
        for e in range(E):
            if not up[e]:
                link_down[link_of_arc[e]] = True
        for ll in range(L):
            if link_down[ll]:
                n_link_down += 1
        ci[C_LINKS_DOWN] = n_link_down
    if changed:
        any_broke = False
        for e in range(E):
            if prev_up[e] and not up[e]:
                any_broke = True
                if before:
                    arc_out[e, 0] += 1
            if (not prev_up[e]) and up[e] and before:
                arc_out[e, 1] += 1
        for ll in range(L):
            if (not prev_link_down[ll]) and link_down[ll]:
                if before:
                    link_out[ll, 0] += 1
                else:
                    link_out[ll, 1] += 1
        if before and any_broke and np.isnan(cf[S_FIRST_BREAK]):
            cf[S_FIRST_BREAK] = t
    if before:
        ci[C_MAX_OUTAGE] = max(ci[C_MAX_OUTAGE], n_down)
        ci[C_MAX_LINK_OUTAGE] = max(ci[C_MAX_LINK_OUTAGE], ci[C_LINKS_DOWN])
    ci[C_SENT] += E - n_down
    ci[C_ARCS_DOWN] = n_down
    if changed or k == 0:
        for ll in range(L):
            prev_link_down[ll] = link_down[ll]
    cf[S_ALL_UP] = 1.0 if n_down == 0 else 0.0


@njit(cache=True, nogil=True, error_model='numpy')
def arc_changes(up, prev_up):
    """``(arcs down, arcs changed against prev_up)``."""
    n_down, n_changed = 0, 0
    for e in range(up.shape[0]):
        if not up[e]:
            n_down += 1
        if up[e] != prev_up[e]:
            n_changed += 1
    return n_down, n_changed
