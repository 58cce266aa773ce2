"""ORCA compiled by numba: neighbours, lines and LPs of one agent at a time, agents in parallel.

:mod:`reformation.avoidance.orca` is the readable reference (NumPy, vectorised over agents);
this module computes the same thing agent by agent, the way RVO2's ``Agent::computeNeighbors``
and ``Agent::computeNewVelocity`` do, in float64 and with the reference's arithmetic in the
reference's order, so that the results agree to rounding (``tests/test_orca_kernel.py``; in
practice they are equal to the bit).

* Neighbours: a uniform grid per batch element, hashed (a table of buckets, a power of two at
  least twice the agents; a counting sort of the agents by bucket, each bucket's agents in
  index order), searched ring by ring from the agent's own cell. A cell is skipped where even
  its nearest point lies beyond the bound (``neighbor_distance``, or the k-th neighbour's
  distance once ``k`` are found), the cell widened by a margin for rounding, so every agent
  the dense path would take is seen; agents of other cells in the same bucket are skipped.
  The candidates are kept sorted by the squared distance the dense path compares,
  ``(x_j - x_i)^2 + (y_j - y_i)^2``, ties by index: the neighbours of
  :func:`reformation.avoidance.orca.neighbors`, in its order.
* Lines: the "pre-lines" computed by the caller (RVO2's obstacle lines against walls, hard in
  the 3-D LP, then the law's perceived obstacles, soft), then one line per neighbour
  (:func:`reformation.avoidance.orca._lines_xy`, pair by pair).
* LPs: RVO2's ``linearProgram1/2/3`` (the reference's ``_lp1``, ``_lp2``, ``_lp3`` and
  ``_lp3_hard``), written as loops (numba's cache cannot load recursive functions).

The agents are split in chunks (``prange``), each with its own scratch arrays: with numba's
``set_num_threads(2)`` two cores share the work. Every function is iterative and compiled with
``cache=True``; :func:`reformation.avoidance.orca._kernel_velocity` calls the kernel under a
lock (numba must not compile from two threads at once).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_EPS = 1e-12                 # the reference's parallel-line tolerance (orca._EPS)
_CHUNK = 128                 # agents per parallel task


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _bucket(cx, cy, mask):
    return ((cx * 73856093) ^ (cy * 19349663)) & mask


@njit(cache=True, nogil=True, error_model='numpy')
def build_grids(x, y, offsets, neighbor_distance):
    """One hashed grid per batch element: agents ``offsets[b]:offsets[b + 1]`` of the flat
    ``x, y``, in cells of side ``h`` (about two agents a cell where they spread evenly over their
    bounding box, between ``neighbor_distance / 4`` and ``neighbor_distance``); a cell's agents
    lie in bucket :func:`_bucket` of its element's table (a power of two, at least twice the
    agents), with the agents of other cells that hash there.

    Returns ``(geo, shape, cell, table_off, start, order, xs, ys, cs)``: ``geo[b] = (x0, y0, h,
    margin)``, ``shape[b] = (nx, ny, mask)``, ``cell (A, 2)`` each agent's cell, element ``b``'s
    buckets at ``table_off[b]:table_off[b + 1]`` of ``start`` (``start[c]:start[c + 1]`` the
    slots in ``order`` of bucket ``c``'s agents, in index order); ``xs, ys, cs``: each slot's
    position and cell ``(cx << 32) | cy``."""
    B = len(offsets) - 1
    A = len(x)
    geo = np.zeros((B, 4))
    shape = np.zeros((B, 3), np.int64)
    table_off = np.zeros(B + 1, np.int64)
    cell = np.zeros((A, 2), np.int64)
    for b in range(B):
        lo, hi = offsets[b], offsets[b + 1]
        n = hi - lo
        T = 2
        while T < 2 * n:
            T *= 2
        table_off[b + 1] = table_off[b] + T
        shape[b, 2] = T - 1
        if n == 0:
            geo[b, 2] = 1.0
            continue
        x0, x1, y0, y1 = x[lo], x[lo], y[lo], y[lo]
        for i in range(lo, hi):
            x0 = min(x0, x[i])
            x1 = max(x1, x[i])
            y0 = min(y0, y[i])
            y1 = max(y1, y[i])
        sx, sy = x1 - x0, y1 - y0
        h = min(max(math.sqrt(2.0 * sx * sy / n), neighbor_distance / 4.0), neighbor_distance)
        h = max(h, 1e-300, max(sx, sy) / 2.0**30)          # cells numbered below 2^31 (cs)
        geo[b, 0], geo[b, 1], geo[b, 2] = x0, y0, h
        # an agent's cell comes from rounded arithmetic: widen each cell by this for the bounds
        geo[b, 3] = 1e-9 * h + 1e-12 * (abs(x0) + abs(y0) + sx + sy)
        nx = int(sx / h) + 1
        ny = int(sy / h) + 1
        shape[b, 0], shape[b, 1] = nx, ny
        for i in range(lo, hi):
            cell[i, 0] = min(max(int((x[i] - x0) / h), 0), nx - 1)
            cell[i, 1] = min(max(int((y[i] - y0) / h), 0), ny - 1)
    C = table_off[B]
    start = np.zeros(C + 1, np.int64)
    key = np.empty(A, np.int64)
    for b in range(B):
        mask = shape[b, 2]
        for i in range(offsets[b], offsets[b + 1]):
            c = table_off[b] + _bucket(cell[i, 0], cell[i, 1], mask)
            key[i] = c
            start[c + 1] += 1
    for c in range(C):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(A, np.int64)
    # the agents in bucket order, for the scan to read memory in sequence: positions and cells
    # (cx << 32 | cy)
    xs = np.empty(A)
    ys = np.empty(A)
    cs = np.empty(A, np.int64)
    for i in range(A):                            # ascending: each bucket in index order
        c = key[i]
        f = fill[c]
        order[f] = i
        xs[f] = x[i]
        ys[f] = y[i]
        cs[f] = (cell[i, 0] << 32) | cell[i, 1]
        fill[c] += 1
    return geo, shape, cell, table_off, start, order, xs, ys, cs


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _lp1(px, py, dx, dy, k, radius, ox, oy, direction_opt):
    """RVO2 ``linearProgram1`` (the reference's ``_lp1``): ``(ok, x, y)``."""
    pkx, pky, dkx, dky = px[k], py[k], dx[k], dy[k]
    dot = pkx * dkx + pky * dky
    disc = dot * dot + radius * radius - (pkx * pkx + pky * pky)
    if disc < 0:
        return False, 0.0, 0.0
    root = math.sqrt(disc)
    t_left = -dot - root
    t_right = -dot + root
    for i in range(k):
        den = dkx * dy[i] - dky * dx[i]
        num = dx[i] * (pky - py[i]) - dy[i] * (pkx - px[i])
        if abs(den) <= _EPS:
            if num < 0:
                return False, 0.0, 0.0
            continue
        t = num / den
        if den >= 0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
    if not t_left <= t_right:
        return False, 0.0, 0.0
    if direction_opt:
        t = t_right if ox * dkx + oy * dky > 0 else t_left
    else:
        t = min(max(dkx * (ox - pkx) + dky * (oy - pky), t_left), t_right)
    return True, pkx + t * dkx, pky + t * dky


@njit(cache=True, nogil=True, error_model='numpy')
def _lp2(px, py, dx, dy, n, radius, ox, oy, direction_opt):
    """RVO2 ``linearProgram2`` on lines ``0..n-1``: ``(x, y, fail)``, ``fail = n`` if none."""
    if direction_opt:
        rx, ry = ox * radius, oy * radius
    else:
        speed = math.hypot(ox, oy)
        if speed > radius:
            rx, ry = ox / speed * radius, oy / speed * radius
        else:
            rx, ry = ox, oy
    for k in range(n):
        if dx[k] * (py[k] - ry) - dy[k] * (px[k] - rx) > 0:
            ok, x, y = _lp1(px, py, dx, dy, k, radius, ox, oy, direction_opt)
            if not ok:
                return rx, ry, k
            rx, ry = x, y
    return rx, ry, n


@njit(cache=True, nogil=True, error_model='numpy')
def _lp3(px, py, dx, dy, n, n_hard, begin, radius, rx, ry, qx, qy, ux, uy):
    """RVO2 ``linearProgram3`` with the first ``n_hard`` lines hard (the reference's ``_lp3``,
    ``_lp3_hard``); ``qx, qy, ux, uy``: scratch for the projected lines."""
    distance = 0.0
    for i in range(begin, n):
        pix, piy, dix, diy = px[i], py[i], dx[i], dy[i]
        if dix * (piy - ry) - diy * (pix - rx) > distance:
            m = 0
            for j in range(n_hard):
                qx[m], qy[m], ux[m], uy[m] = px[j], py[j], dx[j], dy[j]
                m += 1
            for j in range(n_hard, i):
                pjx, pjy, djx, djy = px[j], py[j], dx[j], dy[j]
                determinant = dix * djy - diy * djx
                if abs(determinant) <= _EPS:
                    if dix * djx + diy * djy > 0:
                        continue                          # the same direction: no constraint
                    qx[m] = 0.5 * (pix + pjx)
                    qy[m] = 0.5 * (piy + pjy)
                else:
                    along = (djx * (piy - pjy) - djy * (pix - pjx)) / determinant
                    qx[m] = pix + along * dix
                    qy[m] = piy + along * diy
                ex, ey = djx - dix, djy - diy
                e_len = math.hypot(ex, ey)
                if not e_len > 0:
                    e_len = 1.0
                ux[m] = ex / e_len
                uy[m] = ey / e_len
                m += 1
            x, y, fail = _lp2(qx, qy, ux, uy, m, radius, -diy, dix, True)
            if fail >= m:                                 # else keep the last result (RVO2)
                rx, ry = x, y
            distance = dix * (piy - ry) - diy * (pix - rx)
    return rx, ry


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _pair_line(rx, ry, vx, vy, cx, cy, R, inv_tau, inv_dt, resp):
    """The reference's ``_lines_xy`` for one pair: ``(ok, px, py, dx, dy)``."""
    r_sq = R * R
    dist_sq = rx * rx + ry * ry
    collide = dist_sq <= r_sq
    inv_t = inv_dt if collide else inv_tau
    wx = vx - inv_t * rx
    wy = vy - inv_t * ry
    w_sq = wx * wx + wy * wy
    w_len = math.sqrt(w_sq)
    dot1 = wx * rx + wy * ry
    if collide or (dot1 < 0 and dot1 * dot1 > r_sq * w_sq):
        if collide and not w_len > 0:
            return False, 0.0, 0.0, 0.0, 0.0
        inv_w = 1.0 / w_len
        unit_x = wx * inv_w
        unit_y = wy * inv_w
        scale = R * inv_t - w_len
        ddx, ddy, uxx, uyy = unit_y, -unit_x, scale * unit_x, scale * unit_y
    else:
        leg = math.sqrt(max(dist_sq - r_sq, 0.0))
        signed_leg = math.copysign(leg, (rx * wy - ry * wx) - 5e-324)
        inv_d = 1.0 / dist_sq
        lx = (signed_leg * rx - R * ry) * inv_d
        ly = (R * rx + signed_leg * ry) * inv_d
        along = vx * lx + vy * ly
        ddx, ddy, uxx, uyy = lx, ly, along * lx - vx, along * ly - vy
    return True, cx + resp * uxx, cy + resp * uyy, ddx, ddy


# The per-agent hot path below is written out in one function: a call that passes arrays costs
# about 100 ns in numba (reference counts), more than the work of a grid cell or an LP1.


@njit(cache=True, nogil=True, error_model='numpy', parallel=True)
def orca_solve(x, y, vx, vy, ox, oy, active, batch, offsets, pre_px, pre_py, pre_dx, pre_dy, pre_valid, pre_hard,
               combined_radius, time_horizon, time_step, max_speed, neighbor_distance, k, out_x, out_y, out_bad,
               out_idx, out_present):
    """New velocities of the flat agents (``batch[i]`` their element, ``offsets`` its range).

    ``x, y``: positions; ``vx, vy``: current velocities (the lines); ``ox, oy``: the preferred
    velocities (the LP's optimum). ``active[i]``: agent ``i`` solves ORCA (else it keeps its
    preferred velocity), takes half of the responsibility toward an active neighbour and all of
    it toward an inactive one. ``pre_*`` ``(J, A)``: lines before the neighbours' (``pre_hard``:
    hard in the 3-D LP, a prefix of each agent's valid ones). Writes ``out_x, out_y, out_bad``;
    where ``out_idx`` ``(A, k)`` has rows (else ``(0, k)``), the neighbours too (flat indices,
    the agent itself where ``out_present`` is False), for every agent, active or not."""
    A = len(x)
    J = pre_px.shape[0]
    geo, shape, cell, table_off, start, order, xs, ys, cs = build_grids(x, y, offsets, neighbor_distance)
    range_sq = neighbor_distance * neighbor_distance
    inv_tau = 1.0 / time_horizon
    inv_dt = 1.0 / time_step
    R = combined_radius
    shrink = 1.0 - 1e-12
    want_lists = out_idx.shape[0] > 0
    L = J + k
    n_chunks = (A + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        nd = np.empty(max(k, 1))
        nj = np.empty(max(k, 1), np.int64)
        px = np.empty(max(L, 1))
        py = np.empty(max(L, 1))
        dx = np.empty(max(L, 1))
        dy = np.empty(max(L, 1))
        qx = np.empty(max(L, 1))
        qy = np.empty(max(L, 1))
        ux = np.empty(max(L, 1))
        uy = np.empty(max(L, 1))
        for i in range(chunk * _CHUNK, min((chunk + 1) * _CHUNK, A)):
            if not (active[i] or want_lists):
                out_x[i], out_y[i], out_bad[i] = ox[i], oy[i], False
                continue
            # --- neighbours (RVO2 computeNeighbors): the grid, ring by ring ---------------
            b = batch[i]
            x0, y0, h, margin = geo[b, 0], geo[b, 1], geo[b, 2], geo[b, 3]
            nx, ny, mask = shape[b, 0], shape[b, 1], shape[b, 2]
            base = table_off[b]
            xi, yi = x[i], y[i]
            ci, cj = cell[i, 0], cell[i, 1]
            count = 0
            if k > 0:
                rings = min(int(neighbor_distance / h) + 2, max(nx, ny))
                for ring in range(rings + 1):
                    if ring >= 2:                     # every cell of this ring lies at least gap away
                        bound = range_sq if count < k else nd[k - 1]
                        gap = (ring - 1) * h - 2.0 * margin
                        if gap > 0 and gap * gap * shrink > bound:
                            break
                    a0, a1 = max(ci - ring, 0), min(ci + ring, nx - 1)
                    for cb in range(max(cj - ring, 0), min(cj + ring, ny - 1) + 1):
                        if cb == cj - ring or cb == cj + ring:       # a whole row of the ring
                            ca, step = a0, 1
                        else:                                         # its two ends
                            ca, step = ci - ring, 2 * ring
                            if ca < a0:
                                ca += step
                        while ca <= a1:
                            # skip the cell where even its nearest point (the cell widened by
                            # the margin) lies beyond the bound
                            lox = x0 + ca * h - margin
                            hix = x0 + (ca + 1) * h + margin
                            loy = y0 + cb * h - margin
                            hiy = y0 + (cb + 1) * h + margin
                            gx = lox - xi if xi < lox else (xi - hix if xi > hix else 0.0)
                            gy = loy - yi if yi < loy else (yi - hiy if yi > hiy else 0.0)
                            bound = range_sq if count < k else nd[k - 1]
                            if (gx * gx + gy * gy) * shrink <= bound:
                                c = base + _bucket(ca, cb, mask)
                                here = (ca << 32) | cb
                                for s in range(start[c], start[c + 1]):
                                    if cs[s] != here:                 # another cell's, in the same bucket
                                        continue
                                    ddx = xs[s] - xi
                                    ddy = ys[s] - yi
                                    d2 = ddx * ddx + ddy * ddy
                                    if not d2 < range_sq:
                                        continue
                                    j = order[s]
                                    if j == i:
                                        continue
                                    # insert (d2, j) into the sorted candidates, ties by index
                                    if count == k:
                                        if d2 > nd[k - 1] or (d2 == nd[k - 1] and j > nj[k - 1]):
                                            continue
                                        at = k - 1
                                    else:
                                        at = count
                                        count += 1
                                    while at > 0 and (nd[at - 1] > d2 or (nd[at - 1] == d2 and nj[at - 1] > j)):
                                        nd[at] = nd[at - 1]
                                        nj[at] = nj[at - 1]
                                        at -= 1
                                    nd[at] = d2
                                    nj[at] = j
                            if step == 0:
                                break
                            ca += step
            if want_lists:
                for s in range(k):
                    out_idx[i, s] = nj[s] if s < count else i
                    out_present[i, s] = s < count
                if not active[i]:
                    out_x[i], out_y[i], out_bad[i] = ox[i], oy[i], False
                    continue
            # --- lines: the pre-lines, then the neighbours' (computeNewVelocity) ----------
            n = 0
            n_hard = 0
            for j in range(J):
                if pre_valid[j, i]:
                    px[n], py[n], dx[n], dy[n] = pre_px[j, i], pre_py[j, i], pre_dx[j, i], pre_dy[j, i]
                    n += 1
                    if pre_hard[j, i]:
                        n_hard = n
            cvx, cvy = vx[i], vy[i]
            for s in range(count):
                j = nj[s]
                ok, lpx, lpy, ldx, ldy = _pair_line(x[j] - xi, y[j] - yi, cvx - vx[j], cvy - vy[j], cvx, cvy,
                                                    R, inv_tau, inv_dt, 0.5 if active[j] else 1.0)
                if ok:
                    px[n], py[n], dx[n], dy[n] = lpx, lpy, ldx, ldy
                    n += 1
            # --- LP2, then LP3 where it fails
            rx, ry, fail = _lp2(px, py, dx, dy, n, max_speed, ox[i], oy[i], False)
            if fail < n:
                rx, ry = _lp3(px, py, dx, dy, n, n_hard, fail, max_speed, rx, ry, qx, qy, ux, uy)
            out_x[i], out_y[i], out_bad[i] = rx, ry, fail < n
