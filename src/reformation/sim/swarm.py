"""The swarm engine: large formations stepped by compiled kernels, metrics fused in.

:func:`reformation.sim.simulate` runs a large swarm (more agents than the compiled engine's
:data:`reformation.sim.compiled.MAX_AGENTS`, neighbour search not ``"dense"``) on this engine
where it applies, and on the NumPy tree paths otherwise; ``result.engine`` is ``"swarm"``
where it ran, and ``result.engine_note`` says why not where it did not
(:func:`why_not_swarm`). ``simulation.backend = "numpy"`` always takes the NumPy engine, the
readable reference.

Each step runs the stages of :func:`reformation.sim.step.step` as the kernels of
:mod:`reformation.sim._swarm_kernel`: eq. (11) on the links, the agent-obstacle neighbour
lists (a uniform grid instead of KD-trees, rebuilt only when something has moved more than
the skin), eq. (3) at the sampling instants, eq. (2) over the arcs, the leader's drive, the
sign laws' push, the Euler step; then the online metrics of the frame (clearance, contacts,
protection time, separation, effort, formation error, settling, link events, recovery,
deadlock) from the same lists. Results equal the NumPy engine's to rounding: positions
within 1e-12 m and the same discrete metrics (``tests/test_swarm_engine.py``).

What it covers: the laws ``paper``, ``corrected`` and ``none`` (the package's own);
estimate sensing without noise or missed samples, and oracle sensing; eq. (11) with
hysteresis and dwell under the whitelist; ideal links (no loss, delay or silent sender);
single-integrator dynamics; obstacles on any track (evaluated by
:func:`reformation.core.tracks.evaluate`); one formation, no walls, intruders, failures or
non-reactive agents; metrics only (no trajectory), the default metric set and no observers.
Episodes of a batch run one after another.
"""

from __future__ import annotations

import math

import numpy as np

from reformation.core.tracks import evaluate
from reformation.sim.model import Model, SimState

__all__ = ["SKIN_AGENTS", "SKIN_OBSTACLES", "SwarmEpisode", "simulate_swarm", "why_not_swarm"]

#: Skins of the neighbour lists, m (as the NumPy tree path's metrics: reformation.metrics.proximity).
SKIN_OBSTACLES, SKIN_AGENTS = 1.0, 0.5
_LAWS = {"none": 0, "paper": 1, "corrected": 1}


def why_not_swarm(model: Model, *, record: bool, metrics=None, observers=()) -> str | None:
    """``None`` if the swarm engine runs ``model`` exactly as the NumPy engine would, else the
    first reason it does not (one line)."""
    from reformation.metrics.base import registered_metrics
    from reformation.metrics.defaults import DEFAULT_METRICS
    from reformation.sim.compiled import available

    s = model.scenario
    law = s.avoidance.law
    if s.simulation.neighbor_search == "dense":
        return "simulation.neighbor_search = 'dense' (the swarm engine finds pairs by grid)"
    if law not in _LAWS:
        return f"avoidance.law '{law}' (the swarm engine has {', '.join(_LAWS)})"
    if law != "none" and type(model.law).__module__ != "reformation.avoidance.sign_laws":
        return f"avoidance.law '{law}' is registered from outside"
    if s.agents.dynamics != "single_integrator" or type(model.dynamics).__module__.split(".")[1:2] != ["dynamics"]:
        return f"agents.dynamics '{s.agents.dynamics}' (the swarm engine has single_integrator)"
    if getattr(model, "several", False) or getattr(model, "rival_sensing", False):
        return "several formations"
    if s.topology.trust != "whitelist":
        return f"topology.trust '{s.topology.trust}' (the swarm engine has the whitelist)"
    if model.intruders.count:
        return "intruders"
    if model.walls:
        return "walls"
    if not model.ideal_links or np.isfinite(model.stop_moving_time).any():
        return "packet loss, delay or failures (the swarm engine has ideal links)"
    if len(s.agents.non_reactive):
        return "agents.non_reactive"
    if s.sensing.mode == "estimate" and (s.sensing.noise_std > 0 or s.faults.missed_sample_probability > 0):
        return "sensor noise or missed samples (the swarm engine draws no random numbers)"
    if record:
        return "a trajectory is recorded (the swarm engine keeps the metrics only)"
    if metrics is not None or registered_metrics() != DEFAULT_METRICS:
        return "a metric set other than the default one"
    if observers:
        return "rollout observers"
    return available()


def _rel_offsets(model: Model) -> np.ndarray:
    return np.ascontiguousarray(model.offsets - model.offsets[model.leader], float)


class SwarmEpisode:
    """One episode of ``model`` from ``positions`` ``(N, 2)`` (episode ``b`` of the model's
    obstacle batch), stepped by :meth:`step`; ``metrics=False`` skips the online metrics (for
    timing the step alone)."""

    def __init__(self, model: Model, positions: np.ndarray, b: int = 0, *, metrics: bool = True):
        from reformation.sim import _swarm_kernel as K

        self.K, self.model, self.b, self.with_metrics = K, model, b, metrics
        s = model.scenario
        self.p = np.array(positions, float, order="C")
        self.p_next = np.empty_like(self.p)
        N, M = self.p.shape[0], model.obstacles.count
        self.N, self.M, self.k, self.steps = N, M, 0, s.simulation.steps
        arcs = np.ascontiguousarray(model.arcs, np.int64)
        self.senders = np.ascontiguousarray(arcs[:, 1])
        self.indptr = np.ascontiguousarray(model.consensus.indptr, np.int64)
        self.degree = np.ascontiguousarray(model.consensus.degree, float)
        self.link_pairs = np.ascontiguousarray(model.link_pairs, np.int64)
        self.link_of_arc = np.ascontiguousarray(model.link_of_arc, np.int64)
        self.offsets = np.ascontiguousarray(model.offsets, float)
        self.rel_offsets = _rel_offsets(model)
        E, L = len(arcs), len(self.link_pairs)
        top = s.topology
        self.comm_range, self.hysteresis, self.dwell = top.comm_range, top.hysteresis, model.dwell_steps
        self.memoryless = top.hysteresis == 0 and model.dwell_steps == 0
        self.up = np.ascontiguousarray(model_init_up(model, self.p))
        self.streak = np.zeros(E, np.int64)
        self.link_len = np.empty(L)
        self.nominal, self.u_obs, self.velocity = np.empty((N, 2)), np.empty((N, 2)), np.empty((N, 2))
        self.R = s.sensing.detection_radius
        self.oracle = s.sensing.mode == "oracle"
        self.sensing = (np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0, np.int8))
        law = model.law
        self.law = _LAWS[s.avoidance.law]
        if self.law:
            self.law_args = (float(law.gain), float(law.protection_radius), float(law.min_axis_distance),
                             bool(law.approach_gate), law.cross_sign == "avoiding", bool(law.axis_factor))
        else:
            self.law_args = (0.0, 0.0, 0.0, False, False, False)
        self.radius = np.asarray([o.collision_radius for o in s.obstacles], float).reshape(M)
        self.max_radius = float(self.radius.max()) if M else 0.0
        self.floor = max(self.R, self.max_radius)
        span = np.ptp(self.p, axis=0) if N else np.zeros(2)
        self.h_obstacles = max(math.sqrt(max(float(span[0] + 1) * float(span[1] + 1), 1.0) / max(M, 1)), 2 * self.floor)
        self.lists = None                 # (start, members, agents at the build, obstacles at the build)
        self.rebuilds = {"obstacles": 0, "agents": 0}
        # metrics
        from reformation.sim.rollout import metric_context

        ctx = metric_context(model, 1)
        self.dt = model.dt
        self.prot, self.agent_radius = ctx.protection_radius, ctx.agent_radius
        self.settle_tol, self.restore_tol = ctx.settle_tolerance, ctx.restore_tolerance
        from reformation.metrics.deadlock import deadlock_window

        m = s.metrics
        self.window = deadlock_window(m.deadlock_time, model.dt)
        self.dead_distance, self.dead_progress = m.deadlock_distance, m.deadlock_progress
        self.cf = np.zeros(K.S_COUNT)
        self.cf[[K.S_MIN_SEP]] = np.inf
        self.cf[[K.S_SETTLE_TIME, K.S_FIRST_BREAK, K.S_WITHIN_SINCE, K.S_ALL_UP_SINCE]] = np.nan
        self.ci = np.zeros(K.C_COUNT, np.int64)
        self.min_clear = np.full(N, np.inf)
        self.prot_steps = np.zeros(N, np.int64)
        self.effort, self.path = np.zeros(N), np.zeros(N)
        self.avoid_steps = np.zeros(N, np.int64)
        self.peak, self.since = np.full(N, np.nan), np.zeros(N, np.int64)
        self.place, self.dead = np.zeros((N, 2)), np.zeros(N, bool)
        self.err2, self.err, self.any_hit = np.empty(N), np.empty(N), np.zeros(N, bool)
        self.prev_up = self.up.copy()
        self.link_down, self.prev_link_down = np.zeros(L, bool), np.zeros(L, bool)
        self.arc_out, self.link_out = np.zeros((E, 2), np.int64), np.zeros((L, 3), np.int64)
        self.contacts = self.new_contacts = np.zeros(0, np.int64)
        self.agent_contacts = self.new_agent_contacts = np.zeros(0, np.int64)
        self.pairs = None                 # (i, j, positions at the build, radius at the build)
        self.pair_moves = None            # (k, largest, second largest agent move since the pairs' build)

    # --- neighbour lists
    def _obstacle_lists(self, o):
        K = self.K
        if self.lists is not None:
            if self.pairs is not None and self.with_metrics:     # both agent moves in one pass
                da, first, second = K.displacements(self.p, self.lists[2], self.pairs[2])
                self.pair_moves = (self.k, first, second)
            else:
                da, _ = K.displacement(self.p, self.lists[2])
            do, _ = K.displacement(o, self.lists[3])
            if da + do <= SKIN_OBSTACLES:
                return self.lists
        start, members = K.obstacle_lists(self.p, o, self.floor, SKIN_OBSTACLES, self.h_obstacles)
        self.lists = (start, members, self.p.copy(), o.copy())
        self.new_contacts = np.empty(len(members), np.int64)
        self.rebuilds["obstacles"] += 1
        return self.lists

    def _agent_pairs(self):
        K = self.K
        if not np.isfinite(self.cf[K.S_MIN_SEP]):
            self.cf[K.S_MIN_SEP] = min(self.cf[K.S_MIN_SEP], K.nearest_separation(self.p, 2.0 * max(self.agent_radius, 0.5)))
        r = max(self.agent_radius, float(self.cf[K.S_MIN_SEP]))
        if self.pairs is not None:
            if self.pair_moves is not None and self.pair_moves[0] == self.k:
                _, first, second = self.pair_moves
            else:
                first, second = K.displacement(self.p, self.pairs[2])
            if first + second <= 2 * SKIN_AGENTS and r <= self.pairs[3]:
                return r, self.pairs
        pi, pj = K.agent_pairs(self.p, K.inflated(r + 2 * SKIN_AGENTS))
        self.pairs = (pi, pj, self.p.copy(), r)
        self.new_agent_contacts = np.empty(len(pi), np.int64)
        self.rebuilds["agents"] += 1
        return r, self.pairs

    # --- one step
    def step(self) -> None:
        """Step ``k``: from the positions at ``t = k dt`` to those at ``t + dt``, and frame
        ``k``'s metrics."""
        K, model, k = self.K, self.model, self.k
        t = k * self.dt
        obs_pos, obs_vel = evaluate(model.obstacles, t)
        o = np.ascontiguousarray(obs_pos[min(self.b, obs_pos.shape[0] - 1)], float)
        ov = np.ascontiguousarray(obs_vel[min(self.b, obs_vel.shape[0] - 1)], float)
        ref_pos, ref_vel = evaluate(model.leader_track, t)
        ref_pos, ref_vel = np.ascontiguousarray(ref_pos[0, 0]), np.ascontiguousarray(ref_vel[0, 0])
        if not self.memoryless:           # eq. (11) with hysteresis or dwell; without: fused into eq. (2) below
            K.links(self.p, self.link_pairs, self.link_of_arc, self.comm_range, self.hysteresis, self.dwell,
                    self.memoryless, self.up, self.streak, self.link_len)
        due = (not self.oracle) and k % model.sample_every == 0
        lists = None
        if self.M and (self.with_metrics or due or self.oracle):
            lists = self._obstacle_lists(o)
        start, members = (lists[0], lists[1]) if lists is not None else (np.zeros(self.N + 1, np.int64), np.zeros(0, np.int64))
        if due:
            self.sensing = K.sample(self.p, o, start, members, self.R, t, *self.sensing)
        s = model.scenario
        n_down, n_changed = K.nominal_velocity(
            self.p, self.offsets, self.indptr, self.senders, self.degree, self.up, self.prev_up, self.memoryless,
            self.comm_range, s.formation.gain, model.leader, ref_pos, ref_vel, s.leader.tracking_gain,
            s.formation.feedforward, self.nominal)
        if not self.memoryless:
            n_down, n_changed = K.arc_changes(self.up, self.prev_up)
        K.avoidance(self.p, self.nominal, t, self.oracle, *self.sensing, self.M, o, ov, start, members, self.R,
                    self.law, *self.law_args, self.u_obs)
        if not self.with_metrics:        # else fused into the frame's metrics
            K.advance(self.p, self.nominal, self.u_obs, self.dt, self.velocity, self.p_next)
        if self.with_metrics:
            self._metrics(k, t, o, start, members, ref_pos, n_down, n_changed > 0)
        if n_changed:
            self.prev_up[:] = self.up
        if k < self.steps:
            self.p, self.p_next = self.p_next, self.p
        self.k += 1

    def _metrics(self, k, t, o, start, members, ref_pos, n_down, changed):
        K, cf, ci = self.K, self.cf, self.ci
        if self.M:
            n = K.obstacle_metrics(k, self.steps, self.p, o, self.radius, start, members, self.prot, self.min_clear,
                                   self.prot_steps, self.contacts, self.new_contacts, self.any_hit, ci)
            self.contacts = self.new_contacts[:n].copy()
        if self.N > 1:
            r, (pi, pj, _, _) = self._agent_pairs()
            n = K.agent_metrics(self.p, pi, pj, r, self.agent_radius, self.agent_contacts, self.new_agent_contacts, cf, ci)
            self.agent_contacts = self.new_agent_contacts[:n].copy()
        emax = K.agent_frame_metrics(k, self.steps, t, self.p, self.model.leader, self.rel_offsets, ref_pos,
                                     self.nominal, self.u_obs, self.velocity, self.p_next, self.dt, self.window,
                                     self.dead_distance, self.dead_progress, self.effort, self.path, self.avoid_steps,
                                     self.peak, self.since, self.place, self.dead, self.err2, self.err)
        K.link_metrics(k, t, self.up, self.prev_up, self.link_of_arc, self.link_down, self.prev_link_down,
                       self.arc_out, self.link_out, n_down, changed, cf, ci)
        all_up = cf[K.S_ALL_UP] > 0
        before = cf[K.S_SETTLED] > 0
        if not before and emax <= self.settle_tol and all_up:          # settling
            cf[K.S_SETTLE_TIME] = t
            cf[K.S_SETTLED] = 1.0
        cf[K.S_EMAX] = emax                                              # formation error
        cf[K.S_PEAK] = max(cf[K.S_PEAK], emax)
        cf[K.S_SUM_MAX] += emax
        cf[K.S_SUM_RMS] += np.sqrt(self.err2.mean())
        if before:
            cf[K.S_PEAK_AFTER] = max(cf[K.S_PEAK_AFTER], emax)
        if emax <= self.restore_tol:                                     # recovery
            if np.isnan(cf[K.S_WITHIN_SINCE]):
                cf[K.S_WITHIN_SINCE] = t
        else:
            cf[K.S_WITHIN_SINCE] = np.nan
        if all_up:
            if np.isnan(cf[K.S_ALL_UP_SINCE]):
                cf[K.S_ALL_UP_SINCE] = t
        else:
            cf[K.S_ALL_UP_SINCE] = np.nan

    def run(self) -> None:
        """Every step of the run (``simulation.steps + 1`` frames)."""
        while self.k <= self.steps:
            self.step()

    def results(self, out, b: int, dead) -> None:
        """This episode's accumulators into row ``b`` of the compiled engine's output arrays
        (:func:`reformation.sim.compiled._table` reads them)."""
        from reformation.sim import _kernel as C

        K, cf, ci = self.K, self.cf, self.ci
        of, oi, af, ai, arc, link = out
        of[b, C.O_MIN_CLEARANCE] = self.min_clear.min(initial=np.inf)
        of[b, C.O_MIN_SEP] = cf[K.S_MIN_SEP]
        of[b, C.O_SETTLE_TIME] = cf[K.S_SETTLE_TIME]
        of[b, C.O_PEAK], of[b, C.O_PEAK_AFTER] = cf[K.S_PEAK], cf[K.S_PEAK_AFTER]
        of[b, C.O_FINAL_EMAX], of[b, C.O_SUM_MAX], of[b, C.O_SUM_RMS] = cf[K.S_EMAX], cf[K.S_SUM_MAX], cf[K.S_SUM_RMS]
        of[b, C.O_FIRST_BREAK], of[b, C.O_WITHIN_SINCE] = cf[K.S_FIRST_BREAK], cf[K.S_WITHIN_SINCE]
        of[b, C.O_ALL_UP_SINCE] = cf[K.S_ALL_UP_SINCE]
        oi[b, C.O_COLLISIONS], oi[b, C.O_COLLISION_STEPS] = ci[K.C_COLLISIONS], ci[K.C_COLLISION_STEPS]
        oi[b, C.O_AGENT_COLLISIONS] = ci[K.C_AGENT_COLLISIONS]
        oi[b, C.O_MAX_OUTAGE], oi[b, C.O_MAX_LINK_OUTAGE] = ci[K.C_MAX_OUTAGE], ci[K.C_MAX_LINK_OUTAGE]
        oi[b, C.O_LOST], oi[b, C.O_SENT], oi[b, C.O_MAX_LOSS] = 0, ci[K.C_SENT], 0
        oi[b, C.O_FINAL_ALL_UP] = int(cf[K.S_ALL_UP] > 0)
        oi[b, C.O_ARCS_DOWN_END] = ci[K.C_ARCS_DOWN]
        af[b, :, C.A_MIN_CLEARANCE], af[b, :, C.A_EFFORT], af[b, :, C.A_PATH] = self.min_clear, self.effort, self.path
        ai[b, :, C.A_PROTECTION_STEPS], ai[b, :, C.A_AVOID_STEPS] = self.prot_steps, self.avoid_steps
        arc[b, :, C.E_BREAKS], arc[b, :, C.E_RECOVERIES] = self.arc_out[:, 0], self.arc_out[:, 1]
        link[b, :, C.K_BREAKS], link[b, :, C.K_TRANSIENT] = self.link_out[:, 0], self.link_out[:, 1]
        link[b, :, C.K_DOWN_END] = self.link_down if ci[K.C_ARCS_DOWN] else 0
        dead[b] = int(self.dead.sum())


def model_init_up(model: Model, p: np.ndarray) -> np.ndarray:
    """``A'(0)`` before the first step: the initial link state (``init_links``) of one episode."""
    from reformation.core.links import init_links

    return init_links(p[None], model.arcs, comm_range=model.scenario.topology.comm_range).up[0].copy()


def simulate_swarm(model: Model, state: SimState, *, threads: int | None = None) -> EpisodeTable:  # noqa: F821
    """The metrics table of the episodes of ``state`` run on the swarm engine, one after another;
    ``threads``: numba threads of the kernels' parallel loops (default 1: see docs/swarms.md)."""
    import numba

    from reformation.sim import _kernel as C
    from reformation.sim.compiled import _table
    from reformation.sim.rollout import metric_context

    B, N = state.positions.shape[:2]
    E, L = len(model.arcs), len(model.link_pairs)
    out = (np.zeros((B, C.O_F_COUNT)), np.zeros((B, C.O_I_COUNT), np.int64),
           np.zeros((B, N, C.A_F_COUNT)), np.zeros((B, N, C.A_I_COUNT), np.int64),
           np.zeros((B, E, C.E_COUNT), np.int64), np.zeros((B, L, C.K_COUNT), np.int64))
    dead = np.zeros(B, np.int64)
    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads or 1), numba.config.NUMBA_NUM_THREADS)))
    try:
        for b in range(B):
            run = SwarmEpisode(model, state.positions[b], b)
            run.run()
            run.results(out, b, dead)
            del run
    finally:
        numba.set_num_threads(previous)
    return _table(model, metric_context(model, B), out, dead)
