"""The compiled engine's kernel: whole episodes of a small formation, one after another,
compiled by numba (:mod:`reformation.sim.compiled` prepares the arrays and reads the results).

Each function here mirrors a stage of :mod:`reformation.sim.step` or a metric of
:mod:`reformation.metrics` for one episode, with the same arithmetic in the same order
where NumPy's order is known (so results agree to rounding: ``tests/sim/test_compiled.py``)
and the same random draws in the same order from the episode's own generator.

Parameters arrive packed: integers in ``ip`` and reals in ``fp``, at the indices named
below (``I_*``, ``F_*``), filled by :func:`reformation.sim.compiled.pack`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from reformation.sim._jit import LeanPipeline

# numba's disk cache sees this file's text only: the line below changes with _jit.py's source
# (tests/test_kernel_cache.py), so that a change there recompiles this module's kernels.
# numba cache: compiled with reformation.sim._jit sha256 876f11098b4aaea4

# --- packed parameters ------------------------------------------------------------------

(I_N, I_M, I_E, I_L, I_STEPS, I_LEADER, I_FEEDFORWARD, I_DWELL, I_SAMPLE_EVERY, I_ORACLE, I_LOSS_MODEL,
 I_HOLD, I_DELAY, I_IDEAL, I_LAW, I_APPROACH_GATE, I_AVOIDING, I_AXIS_FACTOR, I_DYNAMICS, I_MEMORYLESS,
 I_DEADLOCK_WINDOW, I_COUNT) = range(22)
(F_DT, F_GAIN, F_TRACKING, F_RC, F_HYST, F_R, F_NOISE, F_MISSED, F_LOSS_P, F_G2B, F_B2G, F_LOSS_GOOD,
 F_LOSS_BAD, F_ETA, F_PROT, F_Q, F_APF_K, F_APF_RHO0, F_APF_KV, F_APF_MAX, F_L, F_VMAX, F_WMAX,
 F_AGENT_RADIUS, F_METRIC_PROT, F_SETTLE_TOL, F_RESTORE_TOL, F_DEADLOCK_DISTANCE, F_DEADLOCK_PROGRESS,
 F_COUNT) = range(30)

LAW_NONE, LAW_SIGN, LAW_APF = 0, 1, 2
LOSS_NONE, LOSS_BERNOULLI, LOSS_GILBERT_ELLIOTT = 0, 1, 2
DYN_SINGLE, DYN_UNICYCLE = 0, 1
STATIC, LINEAR, CIRCULAR, POLYLINE = 0, 1, 2, 3         # reformation.core.tracks.KINDS

# per-episode outputs: reals, integers (columns of out_f, out_i)
(O_MIN_CLEARANCE, O_MIN_SEP, O_SETTLE_TIME, O_PEAK, O_PEAK_AFTER, O_FINAL_EMAX, O_SUM_MAX, O_SUM_RMS,
 O_FIRST_BREAK, O_WITHIN_SINCE, O_ALL_UP_SINCE, O_F_COUNT) = range(12)
(O_COLLISIONS, O_COLLISION_STEPS, O_AGENT_COLLISIONS, O_MAX_OUTAGE, O_MAX_LINK_OUTAGE, O_LOST, O_SENT,
 O_MAX_LOSS, O_FINAL_ALL_UP, O_ARCS_DOWN_END, O_DEADLOCKED, O_I_COUNT) = range(12)
# per-agent outputs (out_agent_f[..., c], out_agent_i[..., c]); per-arc and per-link counts
A_MIN_CLEARANCE, A_EFFORT, A_PATH, A_F_COUNT = range(4)
A_PROTECTION_STEPS, A_AVOID_STEPS, A_I_COUNT = range(3)
E_BREAKS, E_RECOVERIES, E_COUNT = range(3)
K_BREAKS, K_TRANSIENT, K_DOWN_END, K_COUNT = range(4)


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def _sgn0(x):
    return 1.0 if x >= 0 else -1.0


@intrinsic
def _root(typingctx, x):
    """``math.sqrt`` of a float as LLVM's ``llvm.sqrt`` (IEEE's correctly rounded square root,
    the same number): numba's ``math.sqrt`` calls libm's ``sqrt``, which LLVM does not
    vectorise where it cannot show the argument is not negative (the lane kernel's loops)."""
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [args[0].type])
        return builder.call(fn, args)

    return sig, codegen


def _select_compared(op):
    """An intrinsic ``(a, b) -> b if b op a else a`` over two numbers (both cast to their
    unified type first, as numba's conditional expression does), one LLVM comparison and a
    select: inlined without numba's inlining pass, which costs a few hundredths of a second of
    compile at each of the lane kernel's 31 calls."""

    def compared(typingctx, a, b):
        ty = typingctx.unify_types(types.unliteral(a), types.unliteral(b))
        if not isinstance(ty, (types.Integer, types.Float)):
            return None

        def codegen(context, builder, signature, args):
            x = context.cast(builder, args[0], signature.args[0], ty)
            y = context.cast(builder, args[1], signature.args[1], ty)
            take = builder.fcmp_ordered(op, y, x) if isinstance(ty, types.Float) else builder.icmp_signed(op, y, x)
            return builder.select(take, y, x)

        return ty(a, b), codegen

    return compared


#: ``max(a, b)`` as numba computes it (``b if b > a else a``), which numba lowers through a call
#: that LLVM does not inline before it vectorises.
_max = intrinsic(_select_compared(">"))
#: ``min(a, b)`` as numba computes it (``b if b < a else a``).
_min = intrinsic(_select_compared("<"))


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def push_select(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor):
    """Eqs. (4)-(8) of one agent-obstacle pair (:func:`reformation.avoidance.sign_laws.sign_push`):
    ``P`` the obstacle relative to the agent, ``V`` the relative velocity; the push ``(x, y)``,
    ``(0, 0)`` outside the gate. Written without a branch (the gate is a select), so that the
    lane kernel's loop over 64 episodes of it vectorises."""
    cross = Vx * Py - Vy * Px if avoiding else Px * Vy - Py * Vx
    s = _sgn0(cross)
    if axis_factor:
        H, J = _sgn0(Px * Vx * Vy), _sgn0(Py * Vy * Vx)
    else:
        H, J = _sgn0(Vy), _sgn0(Vx)
    mc = Px * Vy - Py * Vx
    speed = _root(Vx * Vx + Vy * Vy)
    dm = abs(mc) / speed if speed > 1e-12 else np.inf
    gate = dm <= prot
    if approach_gate:
        gate = gate & ((Px * Vx + Py * Vy) > 0)
    ex = gain * (s * H) / _max(abs(Px), q)
    ey = gain * (-s * J) / _max(abs(Py), q)
    return (ex if gate else 0.0), (ey if gate else 0.0)


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def sign_push(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor):
    """Eqs. (4)-(8) of one agent-obstacle pair (:func:`push_select`)."""
    return push_select(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor)


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _pairwise_sum(a, lo, n):
    """NumPy's pairwise summation of ``a[lo:lo + n]`` (``pairwise_sum`` in its loops), for
    ``n <= 128``."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    # NumPy splits longer runs in halves, recursively; formations here have at most 64 agents
    # (compiled.MAX_AGENTS), and numba's cache cannot load recursive functions (it crashes)
    raise ValueError("pairwise sums of more than 128 terms are not compiled")


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def numpy_sum(a):
    """``a.sum()`` of a 1-D float array (at most 128 terms) as NumPy's add.reduce computes it:
    its pairwise summation from ``0.0``. (``np.int64(0)``, not ``0``: numba would compile
    ``_pairwise_sum`` a second time for the literal.)"""
    return _pairwise_sum(a, np.int64(0), a.shape[0])


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _tracks(b, k0, k1, dt, kind, origin, tvel, center, radius, omega, phase, t0, speed, vertices, loop, seg,
            seg_len, cum, pos, vel):
    """The obstacles' exact positions and velocities (``reformation.core.tracks.evaluate``) at
    ``t = k dt`` for ``k = k0 .. k1 - 1``, into ``pos[k - k0]``, ``vel[k - k0]``."""
    M = kind.shape[0]
    nseg = seg.shape[1]
    for kk in range(k1 - k0):
        t = (k0 + kk) * dt
        for m in range(M):
            kd = kind[m]
            if kd == STATIC:
                pos[kk, m, 0], pos[kk, m, 1] = origin[b, m, 0], origin[b, m, 1]
                vel[kk, m, 0], vel[kk, m, 1] = 0.0, 0.0
            elif kd == LINEAR:
                elapsed = _max(t - t0[b, m], 0.0)
                pos[kk, m, 0] = origin[b, m, 0] + tvel[b, m, 0] * elapsed
                pos[kk, m, 1] = origin[b, m, 1] + tvel[b, m, 1] * elapsed
                if t >= t0[b, m]:
                    vel[kk, m, 0], vel[kk, m, 1] = tvel[b, m, 0], tvel[b, m, 1]
                else:
                    vel[kk, m, 0], vel[kk, m, 1] = 0.0, 0.0
            elif kd == CIRCULAR:
                angle = omega[b, m] * t + phase[b, m]
                rho = radius[b, m]
                c, s = math.cos(angle), math.sin(angle)
                pos[kk, m, 0] = center[b, m, 0] + rho * c
                pos[kk, m, 1] = center[b, m, 1] + rho * s
                rw = rho * omega[b, m]
                vel[kk, m, 0] = rw * -s
                vel[kk, m, 1] = rw * c
            else:
                if nseg == 0:
                    pos[kk, m, 0], pos[kk, m, 1] = vertices[m, 0, 0], vertices[m, 0, 1]
                    vel[kk, m, 0], vel[kk, m, 1] = 0.0, 0.0
                    continue
                total = cum[m, nseg]
                s = speed[b, m] * _max(t - t0[b, m], 0.0)
                moving = (t >= t0[b, m]) and (speed[b, m] > 0)
                if loop[m]:
                    s = (s % total) if total > 0 else 0.0
                else:
                    s = _min(s, total)
                moving = moving and (loop[m] or s < total)
                idx = 0
                for w in range(nseg):
                    if s >= cum[m, w + 1]:
                        idx += 1
                idx = _min(idx, nseg - 1)
                length = seg_len[m, idx]
                dx = seg[m, idx, 0] / length if length > 0 else 0.0
                dy = seg[m, idx, 1] / length if length > 0 else 0.0
                along = s - cum[m, idx]
                pos[kk, m, 0] = vertices[m, idx, 0] + along * dx
                pos[kk, m, 1] = vertices[m, idx, 1] + along * dy
                if moving:
                    vel[kk, m, 0], vel[kk, m, 1] = speed[b, m] * dx, speed[b, m] * dy
                else:
                    vel[kk, m, 0], vel[kk, m, 1] = 0.0, 0.0


#: Steps of obstacle tracks evaluated at a time (one call per block, not per step).
TRACK_BLOCK = 256

_LOW, _HIGH = 1.0 - 1e-14, 1.0 + 1e-14


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def _sqrt_le(d2, r, r2):
    """``sqrt(d2) <= r`` exactly as computed with the square root (``r2 = r * r``), taking the
    root only within rounding of the boundary."""
    if d2 < r2 * _LOW:
        return True
    if d2 > r2 * _HIGH:
        return False
    return math.sqrt(d2) <= r


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def _sqrt_lt(d2, r, r2):
    """``sqrt(d2) < r`` exactly as computed with the square root (see :func:`_sqrt_le`)."""
    if d2 < r2 * _LOW:
        return True
    if d2 > r2 * _HIGH:
        return False
    return math.sqrt(d2) < r


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def _sqrt_gt(d2, r, r2):
    """``sqrt(d2) > r`` exactly as computed with the square root (see :func:`_sqrt_le`); false
    for a NaN ``d2``, as the comparison is."""
    if d2 > r2 * _HIGH:
        return True
    if d2 < r2 * _LOW:
        return False
    return math.sqrt(d2) > r


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def deadlock_step(k, x, y, rx, ry, distance, distance2, progress, window, peak, since, px, py):
    """One frame ``k`` of the rule of :mod:`reformation.metrics.deadlock` for one agent at
    ``(x, y)``, its reference at ``(rx, ry)``: from its stall (``peak``, NaN for none; ``since``;
    the stall's place ``(px, py)``) the new stall and whether it is deadlocked at this frame
    (the same operations, in the same order, as :class:`~reformation.metrics.deadlock.Deadlock`)."""
    dx = x - rx
    dy = y - ry
    d2 = dx * dx + dy * dy
    if not _sqrt_gt(d2, distance, distance2):            # near the reference: no stall
        return np.nan, since, px, py, False
    d = math.sqrt(d2)
    mx, my = x - px, y - py
    if math.isnan(peak) or d < peak - progress or math.sqrt(mx * mx + my * my) > distance:
        peak, since, px, py = d, k, x, y
    elif d > peak:
        peak = d
    return peak, since, px, py, k - since >= window


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline, inline='always')
def arc_index(arcs, N):
    """For arcs ``(receiver, sender)`` sorted by receiver: the agent pair of each arc (its
    index among the pairs ``i < j`` in order, where the squared distances are kept) and the
    first arc of each receiver (the arcs of ``i`` are ``first_arc[i] .. first_arc[i + 1] - 1``)."""
    E = arcs.shape[0]
    arc_pair = np.empty(E, np.int64)
    for e in range(E):
        i, j = _min(arcs[e, 0], arcs[e, 1]), _max(arcs[e, 0], arcs[e, 1])
        arc_pair[e] = i * N - i * (i + 1) // 2 + (j - i - 1)
    first_arc = np.empty(N + 1, np.int64)       # not np.zeros: one numba function less to compile
    for i in range(N + 1):
        first_arc[i] = 0
    for e in range(E):
        first_arc[arcs[e, 0] + 1] += 1
    for i in range(N):
        first_arc[i + 1] += first_arc[i]
    return arc_pair, first_arc


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _wrap_angle(a):
    """``reformation.dynamics.base.wrap_angle`` of one angle."""
    if a > -math.pi and a <= math.pi:
        return a
    out = math.pi - ((math.pi - a) % (2 * math.pi))
    if out <= -math.pi:
        out += 2 * math.pi
    return out


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def _sinc_half(phi):
    """``np.sinc((0.5 phi) / pi)`` as NumPy computes it."""
    y = math.pi * ((0.5 * phi) / math.pi)
    if y == 0:
        y = 2.220446049250313e-16
    return math.sin(y) / y


@njit(cache=True, nogil=True, error_model='numpy', pipeline_class=LeanPipeline)
def run_episodes(b0, b1, gen, ip, fp, arcs, link_of_arc, offsets, stop_move, stop_tx, ref_pos, ref_vel,
                 kind, origin, tvel, center, radius, omega, phase, t0, speed, vertices, loop, seg, seg_len, cum,
                 obstacle_radius, pos0, head0, reference, out_f, out_i, out_agent_f, out_agent_i, out_arc, out_link,
                 traj):
    """Episodes ``b0 .. b1 - 1``, each from its start to ``simulation.steps``, drawing from
    ``gen`` in the order of :func:`reformation.sim.step.step`; results into the ``out_*``
    arrays at row ``b``; ``reference`` ``(steps + 1, N, 2)``: every agent's place in the
    formation the leader's reference carries (for ``deadlocked_agents``); ``traj``
    ``(B, steps + 1, N, 2)``, unless it is empty, gets the positions at every step.

    Each quantity is computed once per step where several stages use it (the squared distances
    of agent pairs serve the links and the separation metric, those of agents and obstacles the
    sensing and the proximity metrics), and the link metrics are recounted only at a step where
    some arc changed; the arithmetic of each value is the NumPy engine's.

    ``gen`` is ``None`` for a run in the lane kernel's set
    (:func:`reformation.sim._lanes.covers`): no draw, ideal links, the single integrator and a
    law other than ``apf``. numba then compiles this function without the code of the others
    (its branches on ``plain`` are pruned before typing: :mod:`reformation.sim._jit`), about a
    quarter less to compile; given anything else, it raises."""
    keep = traj.shape[0] > 0
    plain = gen is None
    N, M, E, L = ip[I_N], ip[I_M], ip[I_E], ip[I_L]
    steps, leader = ip[I_STEPS], ip[I_LEADER]
    dt, gain, Rc, R = fp[F_DT], fp[F_GAIN], fp[F_RC], fp[F_R]
    span = ip[I_DELAY] + 1
    law = ip[I_LAW]
    ideal = ip[I_IDEAL] == 1
    noise, missed_p = fp[F_NOISE], fp[F_MISSED]
    draws_sensing = noise > 0 or missed_p > 0
    loss_model = ip[I_LOSS_MODEL]
    n_pairs = N * (N - 1) // 2
    Rc2, R2 = Rc * Rc, R * R
    hyst_r = Rc - fp[F_HYST]
    hyst_r2 = hyst_r * hyst_r
    memoryless, dwell = ip[I_MEMORYLESS] == 1, ip[I_DWELL]
    oracle, sample_every, hold = ip[I_ORACLE] == 1, ip[I_SAMPLE_EVERY], ip[I_HOLD] == 1
    loss_p, g2b, b2g, loss_good, loss_bad = fp[F_LOSS_P], fp[F_G2B], fp[F_B2G], fp[F_LOSS_GOOD], fp[F_LOSS_BAD]
    tracking, feedforward = fp[F_TRACKING], ip[I_FEEDFORWARD] == 1
    avoiding, axis_factor, approach_gate = ip[I_AVOIDING] == 1, ip[I_AXIS_FACTOR] == 1, ip[I_APPROACH_GATE] == 1
    eta, prot_r, q_clip = fp[F_ETA], fp[F_PROT], fp[F_Q]
    apf_k, apf_rho0, apf_kv, apf_max = fp[F_APF_K], fp[F_APF_RHO0], fp[F_APF_KV], fp[F_APF_MAX]
    unicycle, ell, vmax, wmax = ip[I_DYNAMICS] == DYN_UNICYCLE, fp[F_L], fp[F_VMAX], fp[F_WMAX]
    agent_r = fp[F_AGENT_RADIUS]
    agent_r2 = agent_r * agent_r
    metric_prot = fp[F_METRIC_PROT]
    metric_prot2 = metric_prot * metric_prot
    settle_tol, restore_tol = fp[F_SETTLE_TOL], fp[F_RESTORE_TOL]
    window, dl_distance, dl_progress = ip[I_DEADLOCK_WINDOW], fp[F_DEADLOCK_DISTANCE], fp[F_DEADLOCK_PROGRESS]
    dl_distance2 = dl_distance * dl_distance
    if plain and ((not oracle and draws_sensing) or not ideal or unicycle or law == LAW_APF):
        raise ValueError("run_episodes: gen is None only for a run without draws, with ideal links, the single "
                         "integrator and a law other than apf")
    hit_r2 = np.empty(M)
    for m in range(M):
        hit_r2[m] = obstacle_radius[m] * obstacle_radius[m]
    min_d2_agent = np.empty(N)
    effort = np.empty(N)
    path = np.empty(N)
    prot_steps = np.empty(N, np.int64)
    avoid_steps = np.empty(N, np.int64)
    dl_peak = np.empty(N)
    dl_since = np.empty(N, np.int64)
    dl_place = np.empty((N, 2))
    dl_dead = np.empty(N, np.bool_)

    p = np.empty((N, 2))
    theta = np.empty(N)
    xi = np.empty((N, 2))
    err2 = np.empty(N)
    obs_pos = np.empty((TRACK_BLOCK, M, 2))        # the obstacles at the steps of this block
    obs_vel = np.empty((TRACK_BLOCK, M, 2))
    pd2 = np.empty(max(n_pairs, 1))              # squared distances of the agent pairs i < j, in that order
    od2 = np.empty((N, M))                       # squared distances of agents and obstacles
    arc_pair, first_arc = arc_index(arcs, N)
    up = np.empty(E, np.bool_)
    streak = np.empty(E, np.int64)
    prev_up = np.empty(E, np.bool_)
    active = np.empty(E, np.bool_)
    lost = np.empty(E, np.bool_)
    value = np.empty((E, 2))
    term_x = np.empty(E)
    term_y = np.empty(E)
    history = np.empty((span, N, 2))
    bad = np.empty(E, np.bool_)
    held = np.empty((E, 2))
    have_held = np.empty(E, np.bool_)
    draws = np.empty(E)
    s_pos = np.empty((N, M, 2))
    s_time = np.empty((N, M))
    s_vel = np.empty((N, M, 2))
    s_count = np.empty((N, M), np.int8)
    in_range = np.empty((N, M), np.bool_)
    meas = np.empty((N, M, 2))
    missed = np.empty((N, M), np.bool_)
    in_hit = np.empty((N, M), np.bool_)
    in_agent_hit = np.empty(max(n_pairs, 1), np.bool_)
    link_down = np.empty(L, np.bool_)
    prev_link_down = np.empty(L, np.bool_)

    for b in range(b0, b1):
        for i in range(N):
            p[i, 0], p[i, 1] = pos0[b, i, 0], pos0[b, i, 1]
            theta[i] = head0[b, i]
        for e in range(E):
            dx = p[arcs[e, 0], 0] - p[arcs[e, 1], 0]
            dy = p[arcs[e, 0], 1] - p[arcs[e, 1], 1]
            up[e] = _sqrt_le(dx * dx + dy * dy, Rc, Rc2)
            streak[e] = 0
            bad[e] = False
            held[e, 0], held[e, 1] = 0.0, 0.0
            have_held[e] = False
        for h in range(span):
            for i in range(N):
                history[h, i, 0] = p[i, 0] - offsets[i, 0]
                history[h, i, 1] = p[i, 1] - offsets[i, 1]
        comm_k = 0
        to_sample = 0                            # steps to the next sample (k % sample_every)
        for i in range(N):
            for m in range(M):
                s_pos[i, m, 0] = s_pos[i, m, 1] = 0.0
                s_time[i, m] = 0.0
                s_vel[i, m, 0] = s_vel[i, m, 1] = 0.0
                s_count[i, m] = 0
        # metric state
        min_d2_sep = np.inf
        collisions = collision_steps = agent_collisions = 0
        for i in range(N):
            min_d2_agent[i] = np.inf
            effort[i] = 0.0
            path[i] = 0.0
            prot_steps[i] = 0
            avoid_steps[i] = 0
            dl_peak[i] = np.nan
            dl_since[i] = 0
            dl_place[i, 0] = dl_place[i, 1] = 0.0
            dl_dead[i] = False
        for e in range(E):
            out_arc[b, e, E_BREAKS] = 0
            out_arc[b, e, E_RECOVERIES] = 0
        for ll in range(L):
            out_link[b, ll, K_BREAKS] = 0
            out_link[b, ll, K_TRANSIENT] = 0
            prev_link_down[ll] = False
        settle_time = np.nan
        settled = False
        peak = peak_after = sum_max = sum_rms = 0.0
        emax = 0.0
        max_outage = max_link_outage = 0
        outage = link_outage = 0
        first_break = np.nan
        n_lost = n_sent = max_loss = 0
        within_since = np.nan
        all_up_since = np.nan

        for k in range(steps + 1):
            t = k * dt
            if keep:
                for i in range(N):
                    traj[b, k, i, 0], traj[b, k, i, 1] = p[i, 0], p[i, 1]
            # --- obstacles
            kk = k % TRACK_BLOCK
            if kk == 0:
                _tracks(b, k, min(k + TRACK_BLOCK, steps + 1), dt, kind, origin, tvel, center, radius, omega, phase,
                        t0, speed, vertices, loop, seg, seg_len, cum, obs_pos, obs_vel)
            # --- the squared distances of this frame: agent pairs, agents and obstacles
            q = 0
            for i in range(N):
                for j in range(i + 1, N):
                    dx = p[i, 0] - p[j, 0]
                    dy = p[i, 1] - p[j, 1]
                    pd2[q] = dx * dx + dy * dy
                    q += 1
                for m in range(M):
                    dx = obs_pos[kk, m, 0] - p[i, 0]
                    dy = obs_pos[kk, m, 1] - p[i, 1]
                    od2[i, m] = dx * dx + dy * dy
            # --- links, eq. (11) (an arc's squared length is its pair's: the negation is exact)
            changed = False
            if memoryless:
                for e in range(E):
                    now = _sqrt_le(pd2[arc_pair[e]], Rc, Rc2)
                    prev_up[e] = up[e]
                    changed |= now != up[e]
                    up[e] = now
            else:
                for e in range(E):
                    d2 = pd2[arc_pair[e]]
                    restorable = _sqrt_le(d2, hyst_r, hyst_r2)
                    st = streak[e] + 1 if (not up[e]) and restorable else 0
                    if up[e]:
                        now = _sqrt_le(d2, Rc, Rc2)
                    else:
                        now = restorable and st > dwell
                    prev_up[e] = up[e]
                    changed |= now != up[e]
                    up[e] = now
                    streak[e] = 0 if now else st
            # --- sensing, eq. (3): samples (the perception itself is read where the law uses it)
            sampling = to_sample == 0
            to_sample = sample_every - 1 if sampling else to_sample - 1
            if not oracle and sampling:
                if plain or not draws_sensing:
                    for i in range(N):
                        for m in range(M):
                            if _sqrt_le(od2[i, m], R, R2):
                                elapsed = t - s_time[i, m]
                                if s_count[i, m] >= 1 and elapsed > 0:
                                    s_vel[i, m, 0] = (obs_pos[kk, m, 0] - s_pos[i, m, 0]) / elapsed
                                    s_vel[i, m, 1] = (obs_pos[kk, m, 1] - s_pos[i, m, 1]) / elapsed
                                s_count[i, m] = min(s_count[i, m] + 1, 2)
                                s_pos[i, m, 0], s_pos[i, m, 1] = obs_pos[kk, m, 0], obs_pos[kk, m, 1]
                                s_time[i, m] = t
                            else:
                                s_count[i, m] = 0
                else:
                    for i in range(N):
                        for m in range(M):
                            in_range[i, m] = _sqrt_le(od2[i, m], R, R2)
                            meas[i, m, 0], meas[i, m, 1] = obs_pos[kk, m, 0], obs_pos[kk, m, 1]
                            missed[i, m] = False
                    if noise > 0:
                        for i in range(N):
                            for m in range(M):
                                if in_range[i, m]:
                                    meas[i, m, 0] = meas[i, m, 0] + gen.normal(0.0, noise)
                                    meas[i, m, 1] = meas[i, m, 1] + gen.normal(0.0, noise)
                    if missed_p > 0:
                        for i in range(N):
                            for m in range(M):
                                if in_range[i, m]:
                                    missed[i, m] = gen.random() < missed_p
                    for i in range(N):
                        for m in range(M):
                            seen = in_range[i, m] and not missed[i, m]
                            elapsed = t - s_time[i, m]
                            if s_count[i, m] >= 1 and seen and elapsed > 0:
                                s_vel[i, m, 0] = (meas[i, m, 0] - s_pos[i, m, 0]) / elapsed
                                s_vel[i, m, 1] = (meas[i, m, 1] - s_pos[i, m, 1]) / elapsed
                            if seen:
                                s_count[i, m] = min(s_count[i, m] + 1, 2)
                                s_pos[i, m, 0], s_pos[i, m, 1] = meas[i, m, 0], meas[i, m, 1]
                                s_time[i, m] = t
                            elif not in_range[i, m]:
                                s_count[i, m] = 0
            # --- communication (and this step's packet counts)
            for i in range(N):
                xi[i, 0] = p[i, 0] - offsets[i, 0]
                xi[i, 1] = p[i, 1] - offsets[i, 1]
            lost_now = sent_now = loss_now = 0
            if not (plain or ideal):
                if span == 1:
                    slot = -1
                else:
                    for i in range(N):
                        history[comm_k % span, i, 0], history[comm_k % span, i, 1] = xi[i, 0], xi[i, 1]
                    slot = (comm_k + 1) % span
                if loss_model == LOSS_BERNOULLI:
                    for e in range(E):
                        lost[e] = gen.random() < loss_p
                elif loss_model == LOSS_GILBERT_ELLIOTT:
                    for e in range(E):
                        draws[e] = gen.random()
                    for e in range(E):
                        bad[e] = draws[e] >= b2g if bad[e] else draws[e] < g2b
                    for e in range(E):
                        lost[e] = gen.random() < (loss_bad if bad[e] else loss_good)
                else:
                    for e in range(E):
                        lost[e] = False
                for e in range(E):
                    j = arcs[e, 1]
                    if slot < 0:
                        mx, my = xi[j, 0], xi[j, 1]
                    else:
                        mx, my = history[slot, j, 0], history[slot, j, 1]
                    sending = t < stop_tx[j]
                    delivered = up[e] and sending and not lost[e]
                    if hold:
                        if delivered:
                            held[e, 0], held[e, 1] = mx, my
                        have_held[e] = have_held[e] or delivered
                        active[e] = up[e] and have_held[e]
                        value[e, 0], value[e, 1] = held[e, 0], held[e, 1]
                    else:
                        active[e] = delivered
                        value[e, 0], value[e, 1] = mx, my
                    was_lost = up[e] and sending and lost[e]
                    silent = up[e] and not sending
                    if was_lost:
                        lost_now += 1
                    if up[e] and not silent:
                        sent_now += 1
                    if was_lost or silent:
                        loss_now += 1
                comm_k += 1
            # --- per agent: consensus, eq. (2), and the leader; avoidance; the metrics of this
            # frame (state before the step, command from it); dynamics; the step itself. Each
            # agent's values depend on the others only through xi (a copy), the leader's
            # position (kept here) and the squared distances computed above, so each agent
            # moves as soon as its own values are done.
            rvx, rvy = ref_vel[k, 0], ref_vel[k, 1]
            lx, ly = p[leader, 0], p[leader, 1]
            drive_x = rvx + tracking * (ref_pos[k, 0] - lx)
            drive_y = rvy + tracking * (ref_pos[k, 1] - ly)
            olx, oly = offsets[leader, 0], offsets[leader, 1]
            any_hit = False
            emax = 0.0
            sq_sum = 0.0                     # sum of the squared errors, NumPy's order for N < 8
            for i in range(N):
                # consensus: each receiver's terms summed as np.add.reduceat sums a segment:
                # the first term plus the pairwise sum of the others (the NumPy engine's
                # scatter_add), which for fewer than 8 others is a sum from 0.0 in order
                lo, hi = first_arc[i], first_arc[i + 1]
                nx = ny = 0.0
                if hi > lo:
                    fx = fy = 0.0
                    sx = sy = 0.0
                    short = hi - lo - 1 < 8
                    for e in range(lo, hi):
                        if plain or ideal:
                            j = arcs[e, 1]
                            a = 1.0 if up[e] else 0.0
                            tx = (xi[j, 0] - xi[i, 0]) * a
                            ty = (xi[j, 1] - xi[i, 1]) * a
                        else:
                            a = 1.0 if active[e] else 0.0
                            tx = (value[e, 0] - xi[i, 0]) * a
                            ty = (value[e, 1] - xi[i, 1]) * a
                        if e == lo:
                            fx, fy = tx, ty
                        elif short:
                            sx += tx
                            sy += ty
                        else:
                            term_x[e], term_y[e] = tx, ty
                    if not short:
                        sx = _pairwise_sum(term_x, lo + 1, hi - lo - 1)
                        sy = _pairwise_sum(term_y, lo + 1, hi - lo - 1)
                    nx = gain * (fx + sx)
                    ny = gain * (fy + sy)
                if feedforward:
                    nx = nx + rvx
                    ny = ny + rvy
                    if i == leader:
                        nx += drive_x - rvx
                        ny += drive_y - rvy
                elif i == leader:
                    nx += drive_x
                    ny += drive_y
                pix, piy = p[i, 0], p[i, 1]
                # avoidance, on the perceived obstacles (oracle: the true ones in range;
                # estimate: the last sample carried forward at the estimated velocity)
                ux = uy = 0.0
                if law != LAW_NONE:
                    for m in range(M):
                        if oracle:
                            known = _sqrt_le(od2[i, m], R, R2)
                            cx, cy = obs_pos[kk, m, 0], obs_pos[kk, m, 1]
                            vx, vy = obs_vel[kk, m, 0], obs_vel[kk, m, 1]
                        else:
                            known = s_count[i, m] >= 2
                            ago = t - s_time[i, m]
                            vx, vy = s_vel[i, m, 0], s_vel[i, m, 1]
                            cx = s_pos[i, m, 0] + vx * ago
                            cy = s_pos[i, m, 1] + vy * ago
                        px, py = 0.0, 0.0
                        if known and law == LAW_SIGN:
                            px, py = sign_push(cx - pix, cy - piy, nx - vx, ny - vy,
                                               eta, prot_r, q_clip, approach_gate, avoiding, axis_factor)
                        elif known and not plain:     # apf
                            Xx = pix - cx
                            Xy = piy - cy
                            rho = math.hypot(Xx, Xy)
                            if rho <= apf_rho0:
                                ex = Xx / (rho if rho > 0 else 1.0)
                                ey = Xy / (rho if rho > 0 else 1.0)
                                rf = max(rho, 1e-6)
                                excess = 1.0 / rf - 1.0 / apf_rho0
                                mag = apf_k * excess / (rf * rf)
                                if apf_kv > 0:
                                    Vx = nx - vx
                                    Vy = ny - vy
                                    appr = max(0.0, -(ex * Vx + ey * Vy))
                                    mag = mag + apf_kv * appr * excess
                                px, py = mag * ex, mag * ey
                        if m == 0:               # the pushes summed from the first (a -0.0 kept as NumPy's sum keeps it)
                            ux, uy = px, py
                        else:
                            ux += px
                            uy += py
                    if not plain and law == LAW_APF:
                        nrm = math.hypot(ux, uy)
                        if nrm > apf_max:
                            sc = apf_max / nrm
                            ux, uy = ux * sc, uy * sc
                # formation error and deadlock
                rx = (pix - lx) - (offsets[i, 0] - olx)
                ry = (piy - ly) - (offsets[i, 1] - oly)
                ei = math.sqrt(rx * rx + ry * ry)
                err2[i] = ei * ei
                sq_sum += err2[i]
                emax = ei if i == 0 else max(emax, ei)
                pk, sn, px, py, dead = deadlock_step(k, pix, piy, reference[k, i, 0], reference[k, i, 1],
                                                     dl_distance, dl_distance2, dl_progress, window, dl_peak[i],
                                                     dl_since[i], dl_place[i, 0], dl_place[i, 1])
                dl_peak[i], dl_since[i], dl_place[i, 0], dl_place[i, 1] = pk, sn, px, py
                dl_dead[i] = dl_dead[i] or dead
                # dynamics: the applied velocity (ax, ay), the next heading
                stopped = t >= stop_move[i]
                dxv = 0.0 if stopped else nx + ux
                dyv = 0.0 if stopped else ny + uy
                if plain or not unicycle:
                    ax, ay = dxv, dyv
                else:
                    c, s = math.cos(theta[i]), math.sin(theta[i])
                    v = c * dxv + s * dyv
                    w = (-s * dxv + c * dyv) / ell
                    v = min(max(v, -vmax), vmax)
                    w = min(max(w, -wmax), wmax)
                    phi = w * dt
                    half = theta[i] + 0.5 * phi
                    sc = _sinc_half(phi)
                    across = ell * w
                    c2, s2 = math.cos(half), math.sin(half)
                    ax = sc * (v * c2 - across * s2)
                    ay = sc * (v * s2 + across * c2)
                    if stopped:
                        ax, ay = 0.0, 0.0
                    elif k < steps:
                        theta[i] = _wrap_angle(theta[i] + phi)
                # proximity; minima of squared distances (the root of the minimum is the
                # minimum of the roots: sqrt is monotonic and correctly rounded)
                if M > 0:
                    near2 = np.inf
                    prot = False
                    for m in range(M):
                        d2 = od2[i, m]
                        near2 = min(near2, d2)
                        hit = _sqrt_lt(d2, obstacle_radius[m], hit_r2[m])
                        if hit and (k == 0 or not in_hit[i, m]):
                            collisions += 1
                        in_hit[i, m] = hit
                        any_hit = any_hit or hit
                        prot = prot or _sqrt_le(d2, metric_prot, metric_prot2)
                    min_d2_agent[i] = min(min_d2_agent[i], near2)
                    if prot and k < steps:          # times over the steps taken: not the final frame
                        prot_steps[i] += 1
                # effort, over the steps taken (the final frame's command is never applied); the step
                if k < steps:
                    if ux != 0 or uy != 0:
                        push = math.sqrt(ux * ux + uy * uy)
                        if push > 0:
                            avoid_steps[i] += 1
                        effort[i] += push * dt
                    path[i] += math.sqrt(ax * ax + ay * ay) * dt
                    p[i, 0] = pix + dt * ax
                    p[i, 1] = piy + dt * ay
            if any_hit and k < steps:
                collision_steps += 1
            near2 = np.inf
            for q in range(n_pairs):
                d2 = pd2[q]
                near2 = min(near2, d2)
                hit = _sqrt_lt(d2, agent_r, agent_r2)
                if hit and (k == 0 or not in_agent_hit[q]):
                    agent_collisions += 1
                in_agent_hit[q] = hit
            min_d2_sep = min(min_d2_sep, near2)
            # link state: recounted at the first frame and wherever an arc changed
            before = settled
            if k == 0 or changed:
                for ll in range(L):
                    link_down[ll] = False
                outage = 0
                for e in range(E):
                    if not up[e]:
                        link_down[link_of_arc[e]] = True
                        outage += 1
                link_outage = 0
                for ll in range(L):
                    if link_down[ll]:
                        link_outage += 1
            all_up = outage == 0
            if ideal:
                sent_now = E - outage
            # settling
            if not before and emax <= settle_tol and all_up:
                settle_time = t
                settled = True
            # formation error
            peak = max(peak, emax)
            sum_max += emax
            sum_rms += math.sqrt((sq_sum if N < 8 else numpy_sum(err2)) / N)
            if before:
                peak_after = max(peak_after, emax)
            # link events
            if k > 0 and changed:
                any_broke = False
                for e in range(E):
                    if prev_up[e] and not up[e]:
                        any_broke = True
                        if before:
                            out_arc[b, e, E_BREAKS] += 1
                    if (not prev_up[e]) and up[e] and before:
                        out_arc[b, e, E_RECOVERIES] += 1
                for ll in range(L):
                    if (not prev_link_down[ll]) and link_down[ll]:
                        if before:
                            out_link[b, ll, K_BREAKS] += 1
                        else:
                            out_link[b, ll, K_TRANSIENT] += 1
                if before and any_broke and np.isnan(first_break):
                    first_break = t
            if before:
                max_outage = max(max_outage, outage)
                max_link_outage = max(max_link_outage, link_outage)
            if k == 0 or changed:
                for ll in range(L):
                    prev_link_down[ll] = link_down[ll]
            # communication loss
            n_lost += lost_now
            n_sent += sent_now
            max_loss = max(max_loss, loss_now)
            # recovery
            if emax <= restore_tol:
                if np.isnan(within_since):
                    within_since = t
            else:
                within_since = np.nan
            if all_up:
                if np.isnan(all_up_since):
                    all_up_since = t
            else:
                all_up_since = np.nan

        min_clear = np.inf
        n_dead = 0
        for i in range(N):
            min_clear = min(min_clear, math.sqrt(min_d2_agent[i]))
            out_agent_f[b, i, A_MIN_CLEARANCE] = math.sqrt(min_d2_agent[i])
            out_agent_f[b, i, A_EFFORT] = effort[i]
            out_agent_f[b, i, A_PATH] = path[i]
            out_agent_i[b, i, A_PROTECTION_STEPS] = prot_steps[i]
            out_agent_i[b, i, A_AVOID_STEPS] = avoid_steps[i]
            if dl_dead[i]:
                n_dead += 1
        out_f[b, O_MIN_CLEARANCE] = min_clear
        out_f[b, O_MIN_SEP] = math.sqrt(min_d2_sep)
        out_f[b, O_SETTLE_TIME] = settle_time
        out_f[b, O_PEAK] = peak
        out_f[b, O_PEAK_AFTER] = peak_after
        out_f[b, O_FINAL_EMAX] = emax
        out_f[b, O_SUM_MAX] = sum_max
        out_f[b, O_SUM_RMS] = sum_rms
        out_f[b, O_FIRST_BREAK] = first_break
        out_f[b, O_WITHIN_SINCE] = within_since
        out_f[b, O_ALL_UP_SINCE] = all_up_since
        out_i[b, O_COLLISIONS] = collisions
        out_i[b, O_COLLISION_STEPS] = collision_steps
        out_i[b, O_AGENT_COLLISIONS] = agent_collisions
        out_i[b, O_MAX_OUTAGE] = max_outage
        out_i[b, O_MAX_LINK_OUTAGE] = max_link_outage
        out_i[b, O_LOST] = n_lost
        out_i[b, O_SENT] = n_sent
        out_i[b, O_MAX_LOSS] = max_loss
        out_i[b, O_FINAL_ALL_UP] = 1 if outage == 0 else 0
        out_i[b, O_ARCS_DOWN_END] = outage
        out_i[b, O_DEADLOCKED] = n_dead
        for ll in range(L):
            out_link[b, ll, K_DOWN_END] = 1 if link_down[ll] else 0
