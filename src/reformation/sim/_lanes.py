"""The compiled engine's lane kernel: ``LANES`` episodes side by side, one in each lane of
every array, so that the loops over the lanes compile to SIMD instructions.

It runs what :func:`reformation.sim._kernel.run_episodes` runs for one common case (see
:func:`covers`): ideal links (no loss, delay or silent agents), the single integrator, the
laws ``paper``, ``corrected`` and ``none``, oracle sensing or estimates without noise or
missed samples, so no random draw during a run. Each lane computes the same operations in the
same order as the scalar kernel, with the branches of one episode turned into selects, so
the results are the scalar kernel's to the bit (``tests/sim/test_lanes.py``). What differs is
the layout: every per-episode quantity is an array whose last axis is the lane, and each
stage is a loop over the lanes that LLVM vectorises (with ``LANES = 64`` it does; with 8 it
unrolls the loop and does not).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from reformation.sim._jit import LeanPipeline
from reformation.sim._kernel import (
    DYN_SINGLE, E_BREAKS, E_RECOVERIES, F_AGENT_RADIUS, F_DEADLOCK_DISTANCE, F_DEADLOCK_PROGRESS, F_DT, F_ETA,
    F_GAIN, F_HYST, F_METRIC_PROT, F_PROT, F_Q, F_R, F_RC, F_RESTORE_TOL, F_SETTLE_TOL, F_TRACKING, I_APPROACH_GATE,
    I_AVOIDING, I_AXIS_FACTOR, I_DEADLOCK_WINDOW, I_DWELL, I_DYNAMICS, I_E, I_FEEDFORWARD, I_IDEAL, I_L, I_LAW,
    I_LEADER, I_M, I_MEMORYLESS, I_N, I_ORACLE, I_SAMPLE_EVERY, I_STEPS, K_BREAKS, K_DOWN_END, K_TRANSIENT, LAW_APF,
    LAW_SIGN, LINEAR, O_AGENT_COLLISIONS, O_ALL_UP_SINCE, O_ARCS_DOWN_END, O_COLLISION_STEPS, O_COLLISIONS,
    O_DEADLOCKED, O_FINAL_ALL_UP, O_FINAL_EMAX, O_FIRST_BREAK, O_LOST, O_MAX_LINK_OUTAGE, O_MAX_LOSS, O_MAX_OUTAGE,
    O_MIN_CLEARANCE, O_MIN_SEP, O_PEAK, O_PEAK_AFTER, O_SENT, O_SETTLE_TIME, O_SUM_MAX, O_SUM_RMS,
    O_WITHIN_SINCE, A_AVOID_STEPS, A_EFFORT, A_MIN_CLEARANCE, A_PATH, A_PROTECTION_STEPS, STATIC, TRACK_BLOCK,
    _HIGH, _LOW, _max, _min, _pairwise_sum, _root, _sqrt_gt, _sqrt_le, _sqrt_lt, _tracks, arc_index, numpy_sum,
    push_select,
)

# numba cache: compiled with reformation.sim._jit sha256 876f11098b4aaea4
# numba cache: compiled with reformation.sim._kernel sha256 30f616363ab0b8fb

#: Episodes side by side. LLVM vectorises a loop of 64 (four AVX2 registers of 4 doubles per
#: operation, 16 times); a loop of 8 it unrolls into scalar code instead.
LANES = 64


def covers(ip, noise: float, missed: float) -> bool:
    """Whether the lane kernel runs the packed parameters ``ip`` (with sensor noise ``noise``
    and missed-sample probability ``missed``): ideal links, the single integrator, the sign
    laws or none, and no random draw during a run."""
    estimate_draws = ip[I_ORACLE] == 0 and (noise > 0 or missed > 0)
    return bool(ip[I_IDEAL] == 1 and ip[I_DYNAMICS] == DYN_SINGLE and ip[I_LAW] != LAW_APF and not estimate_draws)


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _row_within(a, row, r, r2, strict, out):
    """``out[l] = sqrt(a[row, l]) <= r`` (``< r`` if ``strict``) for every lane (``r2 = r * r``):
    the squared comparison in every lane, then the root in the lanes within rounding of the
    boundary (if any: where none is, no root is taken)."""
    lo2, hi2 = r2 * _LOW, r2 * _HIGH
    near = False
    for l in range(LANES):
        d2 = a[row, l]
        out[l] = d2 < lo2
        near |= (d2 >= lo2) & (d2 <= hi2)
    if near:
        for l in range(LANES):
            out[l] = _sqrt_lt(a[row, l], r, r2) if strict else _sqrt_le(a[row, l], r, r2)


#: ``strict`` of :func:`_row_within`: ``<=`` and ``<``, NumPy booleans rather than literals, so
#: that numba compiles one ``_row_within`` for both
LE, LT = np.bool_(False), np.bool_(True)


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _row_gt(a, row, r, r2, out):
    """``out[l] = sqrt(a[row, l]) > r`` for every lane (see :func:`_row_within`); false for NaN.
    Returns whether any lane is."""
    lo2, hi2 = r2 * _LOW, r2 * _HIGH
    near = False
    for l in range(LANES):
        d2 = a[row, l]
        out[l] = d2 > hi2
        near |= (d2 >= lo2) & (d2 <= hi2)
    if near:
        for l in range(LANES):
            out[l] = _sqrt_gt(a[row, l], r, r2)
    some = False
    for l in range(LANES):
        some |= out[l]
    return some


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def _perceived(oracle, l, i, m, kk, t, ox, oy, ovx, ovy, s_px, s_py, s_vx, s_vy, s_time):
    """Obstacle ``m`` as agent ``i`` of lane ``l`` perceives it: its place and velocity
    (oracle: the true ones; estimate: the last sample carried forward at its estimated
    velocity)."""
    if oracle:
        return ox[kk, m, l], oy[kk, m, l], ovx[kk, m, l], ovy[kk, m, l]
    ago = t - s_time[i, m, l]
    vx, vy = s_vx[i, m, l], s_vy[i, m, l]
    return s_px[i, m, l] + vx * ago, s_py[i, m, l] + vy * ago, vx, vy


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def run_lanes(g0, g1, ip, fp, arcs, link_of_arc, offsets, stop_move, ref_pos, ref_vel, kind, origin, tvel, center,
              radius, omega, phase, t0, speed, vertices, loop, seg, seg_len, cum, obstacle_radius, pos0, reference,
              out_f, out_i, out_agent_f, out_agent_i, out_arc, out_link, traj):
    """Groups ``g0 .. g1 - 1`` of ``LANES`` episodes: group ``g`` is episodes ``g LANES ..
    (g + 1) LANES - 1``, with the arguments and outputs of
    :func:`reformation.sim._kernel.run_episodes` (less the generator, the transmission stop
    times and the headings, which the runs it covers do not use)."""
    W = LANES
    keep = traj.shape[0] > 0
    N, M, E, L = ip[I_N], ip[I_M], ip[I_E], ip[I_L]
    steps, leader = ip[I_STEPS], ip[I_LEADER]
    dt, gain, Rc, R = fp[F_DT], fp[F_GAIN], fp[F_RC], fp[F_R]
    sign_law = ip[I_LAW] == LAW_SIGN
    n_pairs = N * (N - 1) // 2
    Rc2, R2 = Rc * Rc, R * R
    hyst_r = Rc - fp[F_HYST]
    hyst_r2 = hyst_r * hyst_r
    memoryless, dwell = ip[I_MEMORYLESS] == 1, ip[I_DWELL]
    oracle, sample_every = ip[I_ORACLE] == 1, ip[I_SAMPLE_EVERY]
    tracking, feedforward = fp[F_TRACKING], ip[I_FEEDFORWARD] == 1
    avoiding, axis_factor, approach_gate = ip[I_AVOIDING] == 1, ip[I_AXIS_FACTOR] == 1, ip[I_APPROACH_GATE] == 1
    eta, prot_r, q_clip = fp[F_ETA], fp[F_PROT], fp[F_Q]
    agent_r = fp[F_AGENT_RADIUS]
    agent_r2 = agent_r * agent_r
    metric_prot = fp[F_METRIC_PROT]
    metric_prot2 = metric_prot * metric_prot
    prot_high2 = metric_prot2 * _HIGH
    agent_high2 = agent_r2 * _HIGH
    settle_tol, restore_tol = fp[F_SETTLE_TOL], fp[F_RESTORE_TOL]
    window, dl_distance, dl_progress = ip[I_DEADLOCK_WINDOW], fp[F_DEADLOCK_DISTANCE], fp[F_DEADLOCK_PROGRESS]
    dl_distance2 = dl_distance * dl_distance
    dl_low2 = dl_distance2 * _LOW
    hit_r2 = np.empty(M)
    for m in range(M):
        hit_r2[m] = obstacle_radius[m] * obstacle_radius[m]
    arc_pair, first_arc = arc_index(arcs, N)

    # the state of W episodes: the lane is the last axis
    px = np.empty((N, W))
    py = np.empty((N, W))
    xix = np.empty((N, W))
    xiy = np.empty((N, W))
    err2 = np.empty((N, W))
    pd2 = np.empty((_max(n_pairs, 1), W))
    od2 = np.empty((N * _max(M, 1), W))        # row i M + m: agent i, obstacle m
    flag = np.empty(W, np.bool_)
    flag2 = np.empty(W, np.bool_)
    dd2 = np.empty((1, W))                              # squared distances to the reference
    mark2 = np.empty((1, W))                            # to the stall's mark (row 0 too: one compile of _row_gt)
    ox = np.empty((TRACK_BLOCK, _max(M, 1), W))    # the obstacles over this block of steps
    oy = np.empty((TRACK_BLOCK, _max(M, 1), W))
    ovx = np.empty((TRACK_BLOCK, _max(M, 1), W))
    ovy = np.empty((TRACK_BLOCK, _max(M, 1), W))
    block_pos = np.empty((TRACK_BLOCK, M, 2))
    block_vel = np.empty((TRACK_BLOCK, M, 2))
    lane_track = np.empty((5, W))                       # one static or linear track by lane
    up = np.empty((E, W), np.bool_)
    prev_up = np.empty((E, W), np.bool_)
    streak = np.empty((E, W), np.int64)
    changed = np.empty(W, np.bool_)
    s_px = np.empty((N, _max(M, 1), W))
    s_py = np.empty((N, _max(M, 1), W))
    s_vx = np.empty((N, _max(M, 1), W))
    s_vy = np.empty((N, _max(M, 1), W))
    s_time = np.empty((N, _max(M, 1), W))
    s_count = np.empty((N, _max(M, 1), W), np.int64)
    in_hit = np.empty((N, _max(M, 1), W), np.bool_)       # contact at the last frame
    in_agent_hit = np.empty((_max(n_pairs, 1), W), np.bool_)
    stalls = np.empty(N, np.bool_)                      # some lane's agent i has a stall (a peak)
    term_x = np.empty((W, _max(E, 1)))             # eq. (2) terms of dense receivers, per lane
    term_y = np.empty((W, _max(E, 1)))
    column = np.empty(N)
    fx = np.empty(W)
    fy = np.empty(W)
    sx = np.empty(W)
    sy = np.empty(W)
    nx = np.empty(W)
    ny = np.empty(W)
    ux = np.empty(W)
    uy = np.empty(W)
    lx = np.empty(W)
    ly = np.empty(W)
    drive_x = np.empty(W)
    drive_y = np.empty(W)
    emax = np.empty(W)
    sq_sum = np.empty(W)
    any_hit = np.empty(W, np.bool_)
    near2 = np.empty(W)
    prot = np.empty(W, np.bool_)
    # metric state
    min_d2_agent = np.empty((N, W))
    effort = np.empty((N, W))
    path = np.empty((N, W))
    prot_steps = np.empty((N, W), np.int64)
    avoid_steps = np.empty((N, W), np.int64)
    dl_peak = np.empty((N, W))
    dl_since = np.empty((N, W), np.int64)
    dl_x = np.empty((N, W))
    dl_y = np.empty((N, W))
    dl_dead = np.empty((N, W), np.bool_)
    min_d2_sep = np.empty(W)
    collisions = np.empty(W, np.int64)
    collision_steps = np.empty(W, np.int64)
    agent_collisions = np.empty(W, np.int64)
    settle_time = np.empty(W)
    settled = np.empty(W, np.bool_)
    peak = np.empty(W)
    peak_after = np.empty(W)
    sum_max = np.empty(W)
    sum_rms = np.empty(W)
    max_outage = np.empty(W, np.int64)
    max_link_outage = np.empty(W, np.int64)
    outage = np.empty(W, np.int64)
    link_outage = np.empty(W, np.int64)
    first_break = np.empty(W)
    n_sent = np.empty(W, np.int64)
    within_since = np.empty(W)
    all_up_since = np.empty(W)
    link_down = np.empty((W, _max(L, 1)), np.bool_)
    prev_link_down = np.empty((W, _max(L, 1)), np.bool_)

    for g in range(g0, g1):
        b0 = g * W
        for i in range(N):
            for l in range(W):
                px[i, l], py[i, l] = pos0[b0 + l, i, 0], pos0[b0 + l, i, 1]
        for e in range(E):
            receiver, sender = arcs[e, 0], arcs[e, 1]
            for l in range(W):
                dx = px[receiver, l] - px[sender, l]
                dy = py[receiver, l] - py[sender, l]
                up[e, l] = _sqrt_le(dx * dx + dy * dy, Rc, Rc2)
                streak[e, l] = 0
        for i in range(N):
            for m in range(M):
                for l in range(W):
                    s_px[i, m, l] = s_py[i, m, l] = 0.0
                    s_time[i, m, l] = 0.0
                    s_vx[i, m, l] = s_vy[i, m, l] = 0.0
                    s_count[i, m, l] = 0
            for l in range(W):
                min_d2_agent[i, l] = np.inf
                effort[i, l] = 0.0
                path[i, l] = 0.0
                prot_steps[i, l] = 0
                avoid_steps[i, l] = 0
                dl_peak[i, l] = np.nan
                dl_since[i, l] = 0
                dl_x[i, l] = dl_y[i, l] = 0.0
                dl_dead[i, l] = False
            stalls[i] = False
            for m in range(M):
                for l in range(W):
                    in_hit[i, m, l] = False
        for q in range(n_pairs):
            for l in range(W):
                in_agent_hit[q, l] = False
        for l in range(W):
            b = b0 + l
            for e in range(E):
                out_arc[b, e, E_BREAKS] = 0
                out_arc[b, e, E_RECOVERIES] = 0
            for ll in range(L):
                out_link[b, ll, K_BREAKS] = 0
                out_link[b, ll, K_TRANSIENT] = 0
                prev_link_down[l, ll] = False
            min_d2_sep[l] = np.inf
            collisions[l] = collision_steps[l] = agent_collisions[l] = 0
            settle_time[l] = np.nan
            settled[l] = False
            peak[l] = peak_after[l] = sum_max[l] = sum_rms[l] = 0.0
            emax[l] = 0.0
            max_outage[l] = max_link_outage[l] = 0
            outage[l] = link_outage[l] = 0
            first_break[l] = np.nan
            n_sent[l] = 0
            within_since[l] = np.nan
            all_up_since[l] = np.nan
        to_sample = 0

        for k in range(steps + 1):
            t = k * dt
            first = k == 0
            if keep:
                for l in range(W):
                    for i in range(N):
                        traj[b0 + l, k, i, 0], traj[b0 + l, k, i, 1] = px[i, l], py[i, l]
            # --- obstacles, a block of steps at a time, laid out by lane
            kk = k % TRACK_BLOCK
            if kk == 0:
                k1 = _min(k + TRACK_BLOCK, steps + 1)
                curved = False                      # some track that _tracks evaluates lane by lane
                for m in range(M):
                    kd = kind[m]
                    curved |= (kd != STATIC) & (kd != LINEAR)
                    if (kd == STATIC) | (kd == LINEAR):
                        for l in range(W):          # _tracks' static and linear rules, lane-major
                            b = b0 + l
                            lane_track[0, l], lane_track[1, l] = origin[b, m, 0], origin[b, m, 1]
                            lane_track[2, l], lane_track[3, l] = tvel[b, m, 0], tvel[b, m, 1]
                            lane_track[4, l] = t0[b, m]
                        linear = kd == LINEAR
                        for h in range(k1 - k):
                            th = (k + h) * dt
                            for l in range(W):
                                wx, wy, start = lane_track[2, l], lane_track[3, l], lane_track[4, l]
                                elapsed = _max(th - start, 0.0)
                                moves = linear & (th >= start)
                                ox[h, m, l] = lane_track[0, l] + wx * elapsed if linear else lane_track[0, l]
                                oy[h, m, l] = lane_track[1, l] + wy * elapsed if linear else lane_track[1, l]
                                ovx[h, m, l] = wx if moves else 0.0
                                ovy[h, m, l] = wy if moves else 0.0
                if curved:
                    for l in range(W):
                        _tracks(b0 + l, k, k1, dt, kind, origin, tvel, center, radius, omega, phase, t0, speed,
                                vertices, loop, seg, seg_len, cum, block_pos, block_vel)
                        for h in range(k1 - k):
                            for m in range(M):
                                if (kind[m] != STATIC) & (kind[m] != LINEAR):
                                    ox[h, m, l], oy[h, m, l] = block_pos[h, m, 0], block_pos[h, m, 1]
                                    ovx[h, m, l], ovy[h, m, l] = block_vel[h, m, 0], block_vel[h, m, 1]
            # --- squared distances: agent pairs, agents and obstacles
            q = 0
            for i in range(N):
                for j in range(i + 1, N):
                    for l in range(W):
                        dx = px[i, l] - px[j, l]
                        dy = py[i, l] - py[j, l]
                        pd2[q, l] = dx * dx + dy * dy
                    q += 1
                for m in range(M):
                    for l in range(W):
                        dx = ox[kk, m, l] - px[i, l]
                        dy = oy[kk, m, l] - py[i, l]
                        od2[i * M + m, l] = dx * dx + dy * dy
            # --- links, eq. (11)
            for l in range(W):
                changed[l] = False
            if memoryless:
                for e in range(E):
                    qq = arc_pair[e]
                    _row_within(pd2, qq, Rc, Rc2, LE, flag)
                    for l in range(W):
                        now = flag[l]
                        was = up[e, l]
                        prev_up[e, l] = was
                        changed[l] |= now != was
                        up[e, l] = now
            else:
                for e in range(E):
                    qq = arc_pair[e]
                    _row_within(pd2, qq, Rc, Rc2, LE, flag)
                    _row_within(pd2, qq, hyst_r, hyst_r2, LE, flag2)
                    for l in range(W):
                        was = up[e, l]
                        restorable = flag2[l]
                        st = streak[e, l] + 1 if (~was) & restorable else 0
                        now = flag[l] if was else (restorable & (st > dwell))
                        prev_up[e, l] = was
                        changed[l] |= now != was
                        up[e, l] = now
                        streak[e, l] = 0 if now else st
            # --- sensing, eq. (3)
            sampling = to_sample == 0
            to_sample = sample_every - 1 if sampling else to_sample - 1
            if not oracle and sampling:
                for i in range(N):
                    for m in range(M):
                        _row_within(od2, i * M + m, R, R2, LE, flag)
                        some = False
                        for l in range(W):
                            some |= flag[l]
                        if not some:                # out of range in every lane: no sample
                            for l in range(W):
                                s_count[i, m, l] = 0
                            continue
                        for l in range(W):
                            inr = flag[l]
                            elapsed = t - s_time[i, m, l]
                            fresh = inr & (s_count[i, m, l] >= 1) & (elapsed > 0)
                            vx = (ox[kk, m, l] - s_px[i, m, l]) / elapsed
                            vy = (oy[kk, m, l] - s_py[i, m, l]) / elapsed
                            s_vx[i, m, l] = vx if fresh else s_vx[i, m, l]
                            s_vy[i, m, l] = vy if fresh else s_vy[i, m, l]
                            s_count[i, m, l] = _min(s_count[i, m, l] + 1, 2) if inr else 0
                            s_px[i, m, l] = ox[kk, m, l] if inr else s_px[i, m, l]
                            s_py[i, m, l] = oy[kk, m, l] if inr else s_py[i, m, l]
                            s_time[i, m, l] = t if inr else s_time[i, m, l]
            for i in range(N):
                for l in range(W):
                    xix[i, l] = px[i, l] - offsets[i, 0]
                    xiy[i, l] = py[i, l] - offsets[i, 1]
            # --- per agent: consensus, the leader, avoidance, the metrics of this frame, the step
            rvx, rvy = ref_vel[k, 0], ref_vel[k, 1]
            rpx, rpy = ref_pos[k, 0], ref_pos[k, 1]
            for l in range(W):
                lx[l], ly[l] = px[leader, l], py[leader, l]
                drive_x[l] = rvx + tracking * (rpx - lx[l])
                drive_y[l] = rvy + tracking * (rpy - ly[l])
                any_hit[l] = False
                emax[l] = 0.0
                sq_sum[l] = 0.0
            olx, oly = offsets[leader, 0], offsets[leader, 1]
            for i in range(N):
                lo, hi = first_arc[i], first_arc[i + 1]
                if hi > lo:
                    short = hi - lo - 1 < 8
                    for l in range(W):
                        sx[l] = sy[l] = 0.0
                    for e in range(lo, hi):
                        j = arcs[e, 1]
                        if e == lo:
                            for l in range(W):
                                a = 1.0 if up[e, l] else 0.0
                                fx[l] = (xix[j, l] - xix[i, l]) * a
                                fy[l] = (xiy[j, l] - xiy[i, l]) * a
                        elif short:
                            for l in range(W):
                                a = 1.0 if up[e, l] else 0.0
                                sx[l] += (xix[j, l] - xix[i, l]) * a
                                sy[l] += (xiy[j, l] - xiy[i, l]) * a
                        else:
                            for l in range(W):
                                a = 1.0 if up[e, l] else 0.0
                                term_x[l, e] = (xix[j, l] - xix[i, l]) * a
                                term_y[l, e] = (xiy[j, l] - xiy[i, l]) * a
                    if not short:
                        for l in range(W):
                            sx[l] = _pairwise_sum(term_x[l], lo + 1, hi - lo - 1)
                            sy[l] = _pairwise_sum(term_y[l], lo + 1, hi - lo - 1)
                    for l in range(W):
                        nx[l] = gain * (fx[l] + sx[l])
                        ny[l] = gain * (fy[l] + sy[l])
                else:
                    for l in range(W):
                        nx[l] = ny[l] = 0.0
                if feedforward:
                    for l in range(W):
                        nx[l] = nx[l] + rvx
                        ny[l] = ny[l] + rvy
                    if i == leader:
                        for l in range(W):
                            nx[l] += drive_x[l] - rvx
                            ny[l] += drive_y[l] - rvy
                elif i == leader:
                    for l in range(W):
                        nx[l] += drive_x[l]
                        ny[l] += drive_y[l]
                # avoidance, eqs. (4)-(8) (sign_push of every lane, kept where the pair is known)
                for l in range(W):
                    ux[l] = uy[l] = 0.0
                if sign_law:
                    for m in range(M):
                        if oracle:
                            _row_within(od2, i * M + m, R, R2, LE, flag)
                        else:
                            for l in range(W):
                                flag[l] = s_count[i, m, l] >= 2
                        some = False
                        for l in range(W):
                            some |= flag[l]
                        if not some:                # no lane knows obstacle m: every push is 0.0
                            if m > 0:
                                for l in range(W):
                                    ux[l] = ux[l] + 0.0
                                    uy[l] = uy[l] + 0.0
                            continue
                        for l in range(W):          # the law in every lane, kept where known
                            cx, cy, vx, vy = _perceived(oracle, l, i, m, kk, t, ox, oy, ovx, ovy, s_px, s_py, s_vx,
                                                        s_vy, s_time)
                            ex, ey = push_select(cx - px[i, l], cy - py[i, l], nx[l] - vx, ny[l] - vy, eta, prot_r,
                                                 q_clip, approach_gate, avoiding, axis_factor)
                            ex = ex if flag[l] else 0.0
                            ey = ey if flag[l] else 0.0
                            ux[l] = ex if m == 0 else ux[l] + ex
                            uy[l] = ey if m == 0 else uy[l] + ey
                # formation error, deadlock, proximity, effort and the step
                offx, offy = offsets[i, 0] - olx, offsets[i, 1] - oly
                stopped = t >= stop_move[i]
                last = k == steps
                for l in range(W):
                    rx = (px[i, l] - lx[l]) - offx
                    ry = (py[i, l] - ly[l]) - offy
                    ei = _root(rx * rx + ry * ry)
                    e2 = ei * ei
                    err2[i, l] = e2
                    sq_sum[l] += e2
                    emax[l] = ei if i == 0 else _max(emax[l], ei)
                rix, riy = reference[k, i, 0], reference[k, i, 1]
                maybe = False                       # some lane may be farther than dl_distance
                for l in range(W):
                    dx = px[i, l] - rix
                    dy = py[i, l] - riy
                    d2 = dx * dx + dy * dy
                    dd2[0, l] = d2
                    maybe |= d2 >= dl_low2
                if not (maybe and _row_gt(dd2, 0, dl_distance, dl_distance2, flag)):
                    if stalls[i]:                   # every lane near its reference: no stall
                        for l in range(W):
                            dl_peak[i, l] = np.nan
                        stalls[i] = False
                else:
                    stalls[i] = True
                    for l in range(W):
                        mx, my = px[i, l] - dl_x[i, l], py[i, l] - dl_y[i, l]
                        mark2[0, l] = mx * mx + my * my
                    _row_gt(mark2, 0, dl_distance, dl_distance2, flag2)  # moved farther than dl_distance
                    for l in range(W):              # deadlock_step, its branches as selects
                        pix, piy = px[i, l], py[i, l]
                        d2 = dd2[0, l]
                        far = flag[l]
                        d = _root(d2)
                        pk = dl_peak[i, l]
                        reset = math.isnan(pk) | (d < pk - dl_progress) | flag2[l]
                        grown = d if d > pk else pk
                        dl_peak[i, l] = (d if reset else grown) if far else np.nan
                        since = k if far & reset else dl_since[i, l]
                        dl_since[i, l] = since
                        dl_x[i, l] = pix if far & reset else dl_x[i, l]
                        dl_y[i, l] = piy if far & reset else dl_y[i, l]
                        dl_dead[i, l] = dl_dead[i, l] | (far & (k - since >= window))
                if not last:                        # effort and path over the steps taken; the step
                    pushed = False
                    for l in range(W):
                        pushed |= (ux[l] != 0) | (uy[l] != 0)
                    if pushed:
                        for l in range(W):
                            nonzero = (ux[l] != 0) | (uy[l] != 0)
                            push = _root(ux[l] * ux[l] + uy[l] * uy[l])
                            avoid_steps[i, l] += 1 if nonzero & (push > 0) else 0
                            effort[i, l] = effort[i, l] + push * dt if nonzero else effort[i, l]
                    for l in range(W):
                        ax = 0.0 if stopped else nx[l] + ux[l]
                        ay = 0.0 if stopped else ny[l] + uy[l]
                        path[i, l] += _root(ax * ax + ay * ay) * dt
                        px[i, l] = px[i, l] + dt * ax
                        py[i, l] = py[i, l] + dt * ay
                if M > 0:
                    for l in range(W):
                        near2[l] = np.inf
                        prot[l] = False
                    for m in range(M):
                        row = i * M + m
                        hit_high2 = hit_r2[m] * _HIGH
                        maybe = False               # a lane in contact, or that may be, or in protection
                        for l in range(W):
                            d2 = od2[row, l]
                            near2[l] = _min(near2[l], d2)
                            maybe |= (d2 <= hit_high2) | (d2 <= prot_high2) | in_hit[i, m, l]
                        if not maybe:               # none: no contact, no onset, no protection from m
                            continue
                        _row_within(od2, row, obstacle_radius[m], hit_r2[m], LT, flag)
                        _row_within(od2, row, metric_prot, metric_prot2, LE, flag2)
                        for l in range(W):
                            hit = flag[l]
                            collisions[l] += 1 if hit & ~in_hit[i, m, l] else 0
                            in_hit[i, m, l] = hit
                            any_hit[l] = any_hit[l] | hit
                            prot[l] = prot[l] | flag2[l]
                    for l in range(W):
                        min_d2_agent[i, l] = _min(min_d2_agent[i, l], near2[l])
                        prot_steps[i, l] += 1 if prot[l] & (not last) else 0
            last = k == steps
            for l in range(W):
                collision_steps[l] += 1 if any_hit[l] & (not last) else 0
                near2[l] = np.inf
            for q in range(n_pairs):
                maybe = False
                for l in range(W):
                    d2 = pd2[q, l]
                    near2[l] = _min(near2[l], d2)
                    maybe |= (d2 <= agent_high2) | in_agent_hit[q, l]
                if not maybe:
                    continue
                _row_within(pd2, q, agent_r, agent_r2, LT, flag)
                for l in range(W):
                    hit = flag[l]
                    agent_collisions[l] += 1 if hit & ~in_agent_hit[q, l] else 0
                    in_agent_hit[q, l] = hit
            for l in range(W):
                min_d2_sep[l] = _min(min_d2_sep[l], near2[l])
            # the link state, recounted in a lane where an arc changed, and its events (against
            # the settling state of the frame before this one's)
            for l in range(W):
                if not (first or changed[l]):
                    continue
                b = b0 + l
                before = settled[l]
                for ll in range(L):
                    link_down[l, ll] = False
                n_out = 0
                for e in range(E):
                    if not up[e, l]:
                        link_down[l, link_of_arc[e]] = True
                        n_out += 1
                outage[l] = n_out
                n_link = 0
                for ll in range(L):
                    if link_down[l, ll]:
                        n_link += 1
                link_outage[l] = n_link
                if not first:
                    any_broke = False
                    for e in range(E):
                        if prev_up[e, l] and not up[e, l]:
                            any_broke = True
                            if before:
                                out_arc[b, e, E_BREAKS] += 1
                        if (not prev_up[e, l]) and up[e, l] and before:
                            out_arc[b, e, E_RECOVERIES] += 1
                    for ll in range(L):
                        if (not prev_link_down[l, ll]) and link_down[l, ll]:
                            if before:
                                out_link[b, ll, K_BREAKS] += 1
                            else:
                                out_link[b, ll, K_TRANSIENT] += 1
                    if before and any_broke and np.isnan(first_break[l]):
                        first_break[l] = t
                for ll in range(L):
                    prev_link_down[l, ll] = link_down[l, ll]
            if N >= 8:                          # NumPy's pairwise sum of the squared errors
                for l in range(W):
                    for i in range(N):
                        column[i] = err2[i, l]
                    sq_sum[l] = numpy_sum(column)
            # settling, the error metrics, outages, recovery
            for l in range(W):
                before = settled[l]
                all_up = outage[l] == 0
                em = emax[l]
                now_settled = (~before) & (em <= settle_tol) & all_up
                settle_time[l] = t if now_settled else settle_time[l]
                settled[l] = before | now_settled
                peak[l] = _max(peak[l], em)
                sum_max[l] += em
                sum_rms[l] += _root(sq_sum[l] / N)
                peak_after[l] = _max(peak_after[l], em) if before else peak_after[l]
                max_outage[l] = _max(max_outage[l], outage[l]) if before else max_outage[l]
                max_link_outage[l] = _max(max_link_outage[l], link_outage[l]) if before else max_link_outage[l]
                n_sent[l] += E - outage[l]
                ws = within_since[l]
                within_since[l] = (t if math.isnan(ws) else ws) if em <= restore_tol else np.nan
                us = all_up_since[l]
                all_up_since[l] = (t if math.isnan(us) else us) if all_up else np.nan

        for l in range(W):
            b = b0 + l
            min_clear = np.inf
            n_dead = 0
            for i in range(N):
                min_clear = _min(min_clear, _root(min_d2_agent[i, l]))
                out_agent_f[b, i, A_MIN_CLEARANCE] = _root(min_d2_agent[i, l])
                out_agent_f[b, i, A_EFFORT] = effort[i, l]
                out_agent_f[b, i, A_PATH] = path[i, l]
                out_agent_i[b, i, A_PROTECTION_STEPS] = prot_steps[i, l]
                out_agent_i[b, i, A_AVOID_STEPS] = avoid_steps[i, l]
                if dl_dead[i, l]:
                    n_dead += 1
            out_f[b, O_MIN_CLEARANCE] = min_clear
            out_f[b, O_MIN_SEP] = _root(min_d2_sep[l])
            out_f[b, O_SETTLE_TIME] = settle_time[l]
            out_f[b, O_PEAK] = peak[l]
            out_f[b, O_PEAK_AFTER] = peak_after[l]
            out_f[b, O_FINAL_EMAX] = emax[l]
            out_f[b, O_SUM_MAX] = sum_max[l]
            out_f[b, O_SUM_RMS] = sum_rms[l]
            out_f[b, O_FIRST_BREAK] = first_break[l]
            out_f[b, O_WITHIN_SINCE] = within_since[l]
            out_f[b, O_ALL_UP_SINCE] = all_up_since[l]
            out_i[b, O_COLLISIONS] = collisions[l]
            out_i[b, O_COLLISION_STEPS] = collision_steps[l]
            out_i[b, O_AGENT_COLLISIONS] = agent_collisions[l]
            out_i[b, O_MAX_OUTAGE] = max_outage[l]
            out_i[b, O_MAX_LINK_OUTAGE] = max_link_outage[l]
            out_i[b, O_LOST] = 0
            out_i[b, O_SENT] = n_sent[l]
            out_i[b, O_MAX_LOSS] = 0
            out_i[b, O_FINAL_ALL_UP] = 1 if outage[l] == 0 else 0
            out_i[b, O_ARCS_DOWN_END] = outage[l]
            out_i[b, O_DEADLOCKED] = n_dead
            for ll in range(L):
                out_link[b, ll, K_DOWN_END] = 1 if link_down[l, ll] else 0
