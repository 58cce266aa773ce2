"""The compiled engine: batched episodes of small formations as machine code (numba).

``simulation.backend`` chooses the engine of :func:`reformation.sim.simulate`:

* ``"numpy"``: the reference engine, :func:`reformation.sim.step.step` in
  :func:`reformation.sim.rollout.rollout`, every feature;
* ``"compiled"``: :mod:`reformation.sim._kernel`, whole episodes one after another in
  compiled loops, for what it covers (below); anything else is an error that says what;
* ``"auto"`` (the default): the compiled engine where it applies, else the NumPy engine;
  the result says which ran, and why not the compiled one (``result.engine``,
  ``result.engine_note``).

It covers the laws ``paper``, ``corrected``, ``apf`` and ``none``; estimate and oracle
sensing with noise and missed samples; eq. (11) with hysteresis and dwell under the
whitelist; packet loss (Bernoulli, Gilbert-Elliott), delay, drop and hold; agents that stop
moving or transmitting; single-integrator and unicycle dynamics; obstacles on static,
linear, circular and waypoint tracks (patrol and loop motions are looping waypoint tracks);
every default metric (the wall metrics are ``None`` and 0: no walls). Walls, the
``profile``, ``random_walk`` and bouncing tracks and ``agents.non_reactive`` run on the NumPy
engine. It needs the run to be
recorded as metrics only (no trajectory) with the default metric set and no observers;
dense neighbour search (the swarm paths are NumPy's); and, when the run draws random
numbers, one generator per episode (:func:`reformation.studies.episodes.simulate_episodes`)
or a batch of one: episode ``b`` then draws exactly what it draws in the NumPy engine, in
the same order, from its own stream.

Two kernels run it: :mod:`reformation.sim._kernel` one episode at a time (every feature
above), and :mod:`reformation.sim._lanes` 64 episodes side by side in SIMD lanes, for the
runs without a random draw and with ideal links, the single integrator and the sign laws or
none (the paper's scenarios). A batch of 64 episodes or more goes to the lanes alone, in
groups of 64, the last one filled up with copies of episode 0 whose results are dropped (so
that a batch compiles one kernel, not two); a smaller batch to the scalar kernel. The lanes
give the scalar kernel's results to the bit (``tests/sim/test_lanes.py``), so the choice
changes no number. The scalar kernel itself has two compiled variants: for the runs the
lanes cover it gets no generator, and numba compiles it without the code of the features
those runs lack (a quarter less to compile); every other run compiles it whole.

Results agree with the NumPy engine to rounding (positions within 1e-12 m over whole runs,
the same discrete metrics: ``tests/sim/test_compiled.py``); the two differ only in the order
of some floating-point sums (NumPy's eq. (2) is a matrix product).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from reformation.core.tracks import KINDS, evaluate
from reformation.metrics import EpisodeTable, Metrics
from reformation.metrics.base import nan_if_not_finite, registered_metrics
from reformation.metrics.defaults import DEFAULT_METRICS
from reformation.sim.model import Model, SimState

__all__ = ["BACKENDS", "why_not_compiled", "simulate_compiled", "draws_random_numbers", "available"]

BACKENDS = ("auto", "numpy", "compiled")

#: Above this many agents the NumPy engine's sparse paths are the better engine.
MAX_AGENTS = 64
_LAWS = {"none": 0, "paper": 1, "corrected": 1, "apf": 2}
_DYNAMICS = {"single_integrator": 0, "unicycle": 1}
_LOSS = {"none": 0, "bernoulli": 1, "gilbert_elliott": 2}
#: The obstacle tracks the kernel evaluates (patrol and loop motions are polylines that loop).
_TRACK_KINDS = ("static", "linear", "circular", "polyline")


def available() -> str | None:
    """``None`` if numba imports, else why not."""
    try:
        import numba  # noqa: F401
    except Exception as exc:        # ImportError, or a numba that does not load on this NumPy
        return f"numba is not available ({type(exc).__name__}: {exc})"
    return None


def draws_random_numbers(model: Model) -> bool:
    """Whether a run of ``model`` draws during the run (sensor noise, missed samples, loss)."""
    s = model.scenario
    estimate = s.sensing.mode == "estimate"
    return (estimate and (s.sensing.noise_std > 0 or s.faults.missed_sample_probability > 0)
            or s.faults.loss_model != "none")


def why_not_compiled(model: Model, *, batch: int, record: bool, rng=None, metrics=None, observers=()) -> str | None:
    """``None`` if the compiled engine runs ``model`` exactly as the NumPy engine would, else
    the first reason it does not (one line)."""
    s = model.scenario
    law = s.avoidance.law
    if law not in _LAWS:
        return f"avoidance.law '{law}' (the compiled engine has {', '.join(_LAWS)})"
    if s.agents.dynamics not in _DYNAMICS:
        return f"agents.dynamics '{s.agents.dynamics}' (the compiled engine has {', '.join(_DYNAMICS)})"
    if type(model.dynamics).__module__.split(".")[1:2] != ["dynamics"]:
        return f"agents.dynamics '{s.agents.dynamics}' is registered from outside"
    if law in ("paper", "corrected") and type(model.law).__module__ != "reformation.avoidance.sign_laws":
        return f"avoidance.law '{law}' is registered from outside"
    if s.topology.trust != "whitelist":
        return f"topology.trust '{s.topology.trust}' (the compiled engine has the whitelist)"
    if model.intruders.count:
        return "intruders"
    if model.several:
        return (f"several formations (agents.leader = {list(s.agents.leaders)}: the compiled engine has one "
                "leader)")
    if model.walls:
        return "walls ([[walls]]: the compiled engine has no walls)"
    odd = [k for k in set(model.obstacles.kind.tolist()) if KINDS[k] not in _TRACK_KINDS]
    if odd:
        which = [f"{i}" for i, kind in enumerate(model.obstacles.kind.tolist()) if kind in odd]
        return (f"obstacles[{which[0]}] moves on a '{KINDS[odd[0]]}' track (the compiled engine has "
                f"{', '.join(_TRACK_KINDS)})")
    if len(s.agents.non_reactive):
        return "agents.non_reactive (the compiled engine has every agent avoid)"
    if record:
        return "a trajectory is recorded (the compiled engine keeps the metrics only)"
    if metrics is not None or registered_metrics() != DEFAULT_METRICS:
        return "a metric set other than the default one"
    if observers:
        return "rollout observers"
    n = s.agents.count
    if n > MAX_AGENTS:
        return f"{n} agents (the compiled engine runs formations of up to {MAX_AGENTS})"
    if model.pair_sensing or s.simulation.neighbor_search == "tree":
        return "neighbour search by KD-tree (simulation.neighbor_search)"
    if draws_random_numbers(model) and batch > 1 and not hasattr(rng, "generators"):
        return ("one random generator shared by a batch of episodes (the NumPy engine interleaves their draws "
                "step by step; simulate_episodes gives each episode its own stream)")
    reason = available()
    if reason:
        return reason
    return None


def pack(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's integer and real parameters (:mod:`reformation.sim._kernel`'s ``I_*``, ``F_*``)."""
    from reformation.sim import _kernel as K

    s = model.scenario
    law, dyn, f = model.law, model.dynamics, s.faults
    ip = np.zeros(K.I_COUNT, np.int64)
    fp = np.zeros(K.F_COUNT, float)
    ip[K.I_N], ip[K.I_M], ip[K.I_E], ip[K.I_L] = s.agents.count, model.obstacles.count, len(model.arcs), len(model.link_pairs)
    ip[K.I_STEPS], ip[K.I_LEADER] = s.simulation.steps, model.leader
    ip[K.I_FEEDFORWARD] = s.formation.feedforward
    ip[K.I_DWELL], ip[K.I_SAMPLE_EVERY] = model.dwell_steps, model.sample_every
    ip[K.I_MEMORYLESS] = s.topology.hysteresis == 0 and model.dwell_steps == 0
    ip[K.I_ORACLE] = s.sensing.mode == "oracle"
    ip[K.I_LOSS_MODEL], ip[K.I_HOLD], ip[K.I_DELAY] = _LOSS[f.loss_model], f.on_loss == "hold", f.delay_steps
    ip[K.I_IDEAL] = model.ideal_links
    ip[K.I_LAW] = _LAWS[s.avoidance.law]
    ip[K.I_DYNAMICS] = _DYNAMICS[s.agents.dynamics]
    fp[K.F_DT], fp[K.F_GAIN], fp[K.F_TRACKING] = model.dt, s.formation.gain, s.leader.tracking_gain
    fp[K.F_RC], fp[K.F_HYST] = s.topology.comm_range, s.topology.hysteresis
    fp[K.F_R], fp[K.F_NOISE], fp[K.F_MISSED] = s.sensing.detection_radius, s.sensing.noise_std, f.missed_sample_probability
    fp[K.F_LOSS_P], fp[K.F_G2B], fp[K.F_B2G] = f.loss_probability, f.good_to_bad, f.bad_to_good
    fp[K.F_LOSS_GOOD], fp[K.F_LOSS_BAD] = f.loss_good, f.loss_bad
    if ip[K.I_LAW] == K.LAW_SIGN:
        ip[K.I_APPROACH_GATE], ip[K.I_AVOIDING] = law.approach_gate, law.cross_sign == "avoiding"
        ip[K.I_AXIS_FACTOR] = law.axis_factor
        fp[K.F_ETA], fp[K.F_PROT], fp[K.F_Q] = law.gain, law.protection_radius, law.min_axis_distance
    elif ip[K.I_LAW] == K.LAW_APF:
        fp[K.F_APF_K], fp[K.F_APF_RHO0] = law.gain, law.influence_distance
        fp[K.F_APF_KV], fp[K.F_APF_MAX] = law.velocity_gain, law.max_speed
    if ip[K.I_DYNAMICS] == K.DYN_UNICYCLE:
        fp[K.F_L] = dyn.projection_distance
        fp[K.F_VMAX] = np.inf if dyn.max_speed is None else dyn.max_speed
        fp[K.F_WMAX] = np.inf if dyn.max_turn_rate is None else dyn.max_turn_rate
    from reformation.metrics.deadlock import deadlock_window
    from reformation.sim.rollout import metric_context

    ctx = metric_context(model, 1)
    fp[K.F_AGENT_RADIUS], fp[K.F_METRIC_PROT] = ctx.agent_radius, ctx.protection_radius
    fp[K.F_SETTLE_TOL], fp[K.F_RESTORE_TOL] = ctx.settle_tolerance, ctx.restore_tolerance
    m = s.metrics
    ip[K.I_DEADLOCK_WINDOW] = deadlock_window(m.deadlock_time, model.dt)
    fp[K.F_DEADLOCK_DISTANCE], fp[K.F_DEADLOCK_PROGRESS] = m.deadlock_distance, m.deadlock_progress
    return ip, fp


def simulate_compiled(model: Model, state: SimState, rng, *, threads: int | None = None,
                      positions: np.ndarray | None = None, lanes: bool | None = None) -> EpisodeTable:
    """The metrics table of the episodes of ``state`` (batch ``B``) run by the compiled
    kernel; ``rng``: a generator (one episode, or a run without draws) or per-episode
    streams (``.generators``). ``threads``: episodes split over this many threads (default:
    the CPUs this process may use). ``positions``, if given, an array ``(B, steps + 1, N, 2)``
    filled with the positions at every step (for tests: the NumPy engine's trajectory).
    ``lanes``: run the batch in groups of :data:`reformation.sim._lanes.LANES` episodes in
    the lane kernel (the scalar kernel's results, to the bit, faster), the last group filled
    up with copies of episode 0 whose results are dropped, so that such a batch compiles one
    kernel, not two; default: where the lane kernel covers the run
    (:func:`reformation.sim._lanes.covers`) and the batch holds a group (smaller batches run
    in the scalar kernel). ``False`` runs the scalar kernel alone; ``True`` where the lane
    kernel does not cover the run is an error."""
    from reformation.sim import _kernel as K
    from reformation.sim import _lanes
    from reformation.sim.rollout import metric_context

    s = model.scenario
    ip, fp = pack(model)
    B, N = state.positions.shape[:2]
    M, E, L, steps = model.obstacles.count, len(model.arcs), len(model.link_pairs), s.simulation.steps
    times = np.arange(steps + 1) * model.dt
    ref_pos, ref_vel = evaluate(model.leader_track, times)            # (T, 1, 2): the same in every episode
    tr = model.obstacles
    seg, seg_len, cum = tr.segments
    headings = state.body.headings if state.body.headings is not None else np.zeros((B, N))
    arrays = (np.ascontiguousarray(model.arcs, np.int64), np.ascontiguousarray(model.link_of_arc, np.int64),
              np.ascontiguousarray(model.offsets, float), np.asarray(model.stop_moving_time, float),
              np.asarray(model.stop_transmitting_time, float),
              np.ascontiguousarray(ref_pos[:, 0]), np.ascontiguousarray(ref_vel[:, 0]),
              np.ascontiguousarray(tr.kind, np.int64), *(np.ascontiguousarray(a, float) for a in (
                  tr.origin, tr.velocity, tr.center, tr.radius, tr.omega, tr.phase, tr.start_time, tr.speed,
                  tr.vertices)),
              np.ascontiguousarray(tr.loop, np.bool_), np.ascontiguousarray(seg, float),
              np.ascontiguousarray(seg_len, float), np.ascontiguousarray(cum, float),
              np.asarray([o.collision_radius for o in s.obstacles], float).reshape(M),
              np.ascontiguousarray(state.positions, float), np.ascontiguousarray(headings, float))
    gens = getattr(rng, "generators", None)
    own = gens is not None and draws_random_numbers(model)        # each episode from its own stream
    from reformation.sim.rollout import references

    reference = np.ascontiguousarray(references(model, times), float)              # (T, N, 2)
    no_traj = np.zeros((0, steps + 1, N, 2))

    # the per-episode arrays: origin, velocity, center, radius, omega, phase, start_time, speed;
    # pos0, head0
    per_episode = (*range(8, 16), len(arrays) - 2, len(arrays) - 1)

    def sliced(lo, hi):
        """The kernel's arguments for episodes lo .. hi - 1 as episodes 0 .. hi - lo - 1."""
        per = list(arrays)
        for at in per_episode:
            per[at] = per[at][lo:hi]
        return per, [o[lo:hi] for o in out]

    W = _lanes.LANES
    covered = _lanes.covers(ip, fp[K.F_NOISE], fp[K.F_MISSED])
    # the scalar kernel's generator: None where the lane kernel covers the run (it then compiles
    # without the code of the features such a run lacks); never drawn from if not own
    one = None if covered else (rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0))
    if lanes and not covered:
        raise ValueError("lanes=True: the lane kernel covers ideal links, the single integrator, the sign laws or "
                         "none and no random draw during a run; this run is outside it")
    grouped = W * -(-B // W) if (covered and lanes is not False and B >= W) else 0   # episodes run in lanes
    if grouped > B:
        # the last group filled up with copies of episode 0 (their rows are dropped at the end)
        fill = np.concatenate([np.arange(B), np.zeros(grouped - B, np.int64)])
        arrays = list(arrays)
        for at in per_episode:
            arrays[at] = np.ascontiguousarray(arrays[at][fill])
    runs = max(B, grouped)                                          # episodes run, the fill included
    out = (np.zeros((runs, K.O_F_COUNT)), np.zeros((runs, K.O_I_COUNT), np.int64),
           np.zeros((runs, N, K.A_F_COUNT)), np.zeros((runs, N, K.A_I_COUNT), np.int64),
           np.zeros((runs, E, K.E_COUNT), np.int64), np.zeros((runs, L, K.K_COUNT), np.int64))
    caller_positions = positions
    if positions is not None and runs > B:
        positions = np.empty((runs,) + positions.shape[1:])

    def run(lo, hi):
        """Episodes lo .. hi - 1: groups of lanes (lo a multiple of W), then one by one."""
        split = min(max(lo, grouped), hi)
        if split > lo:
            per, outs = sliced(lo, split)
            per = [a for at, a in enumerate(per) if at not in (4, len(per) - 1)]   # no stop_tx, no headings
            traj = positions[lo:split] if positions is not None else no_traj
            _lanes.run_lanes(0, (split - lo) // W, ip, fp, *per, reference, *outs, traj)
        if hi > split:
            lo = split
            per, outs = sliced(lo, hi)
            traj = positions[lo:hi] if positions is not None else no_traj
            if own:
                for b in range(lo, hi):
                    K.run_episodes(b - lo, b - lo + 1, gens[b], ip, fp, *per, reference, *outs, traj)
            else:
                K.run_episodes(0, hi - lo, one, ip, fp, *per, reference, *outs, traj)

    threads = _threads(threads, B)
    if threads == 1 or (not own and isinstance(rng, np.random.Generator) and draws_random_numbers(model)):
        run(0, runs)
    else:
        # each kernel runs its first chunk in this thread: numba compiles (or loads) on the first
        # call, and compiling from two threads at once crashes; the rest is split over the threads
        chunks, lo = [], 0
        if grouped:
            run(0, W)
            cuts = np.linspace(1, grouped // W, threads + 1).astype(int) * W
            chunks += [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
            lo = grouped
        if lo < runs:
            run(lo, lo + 1)
            cuts = np.linspace(lo + 1, runs, threads + 1).astype(int)
            chunks += [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
        if chunks:
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(run, *zip(*chunks)))
    if runs > B:
        out = tuple(o[:B] for o in out)
        if caller_positions is not None:
            caller_positions[...] = positions[:B]
    return _table(model, metric_context(model, B), out, out[1][:, K.O_DEADLOCKED])


def _threads(threads, batch) -> int:
    if threads is None:
        threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(int(threads), batch))


def _table(model: Model, context, out, dead) -> EpisodeTable:
    """The :class:`EpisodeTable` the NumPy engine's metrics would give, from the kernel's
    accumulators (each column as the metric's own ``finalize`` computes it)."""
    from reformation.sim import _kernel as K
    from reformation.metrics.links import _per_link

    of, oi, af, ai, arc, link = out
    s = model.scenario
    dt, steps, L = model.dt, s.simulation.steps, len(model.link_pairs)
    B = of.shape[0]
    skeleton = Metrics(context).finalize(steps * dt)      # names, order, dtypes and None-columns of the default set
    first, none_down = of[:, K.O_FIRST_BREAK], oi[:, K.O_FINAL_ALL_UP].astype(bool)
    final = of[:, K.O_FINAL_EMAX]
    link_breaks, down = link[:, :, K.K_BREAKS], link[:, :, K.K_DOWN_END].astype(bool)
    broken = link_breaks > 0
    lost, sent = oi[:, K.O_LOST], oi[:, K.O_SENT]
    M, N = model.obstacles.count, s.agents.count
    values = {
        "min_clearance": nan_if_not_finite(of[:, K.O_MIN_CLEARANCE]),
        "min_agent_separation": nan_if_not_finite(of[:, K.O_MIN_SEP]),
        "collisions": oi[:, K.O_COLLISIONS], "collision_time": oi[:, K.O_COLLISION_STEPS] * dt,
        "agent_collisions": oi[:, K.O_AGENT_COLLISIONS],
        "min_clearance_per_agent": nan_if_not_finite(af[:, :, K.A_MIN_CLEARANCE]),
        "time_in_protection": ai[:, :, K.A_PROTECTION_STEPS] * dt,
        "avoidance_active_steps": ai[:, :, K.A_AVOID_STEPS], "intervention_effort": af[:, :, K.A_EFFORT],
        "path_length": af[:, :, K.A_PATH],
        "settle_time": nan_if_not_finite(of[:, K.O_SETTLE_TIME]),
        "peak_formation_error": of[:, K.O_PEAK], "peak_formation_error_after_settle": of[:, K.O_PEAK_AFTER],
        "final_formation_error": final,
        "mean_formation_error_max": of[:, K.O_SUM_MAX] / (steps + 1),
        "mean_formation_error_rms": of[:, K.O_SUM_RMS] / (steps + 1),
        "links_broken": broken.sum(axis=1), "link_break_events": link_breaks.sum(axis=1),
        "arc_break_events": arc[:, :, K.E_BREAKS].sum(axis=1), "links_recovered": (broken & ~down).sum(axis=1),
        "transient_link_breaks": link[:, :, K.K_TRANSIENT].sum(axis=1), "links_down_at_end": down.sum(axis=1),
        "arcs_down_at_end": oi[:, K.O_ARCS_DOWN_END], "max_simultaneous_outage": oi[:, K.O_MAX_OUTAGE],
        "max_simultaneous_link_outage": oi[:, K.O_MAX_LINK_OUTAGE],
        "link_events/breaks": link_breaks,
        "link_events/arc_breaks": _per_link(arc[:, :, K.E_BREAKS], model.link_of_arc, L),
        "link_events/arc_recoveries": _per_link(arc[:, :, K.E_RECOVERIES], model.link_of_arc, L),
        "link_events/transient_breaks": link[:, :, K.K_TRANSIENT], "link_events/down_at_end": down,
        "extra_links": np.zeros(B, np.int64), "intruder_links": np.zeros(B, np.int64),
        "packets_lost": lost, "packet_loss_rate": np.divide(lost, sent, out=np.zeros(B), where=sent > 0),
        "max_simultaneous_loss": oi[:, K.O_MAX_LOSS],
        "infeasible_steps": np.zeros((B, N), np.int64),
        "formation_restored": (final <= context.restore_tolerance) & none_down,
        "recovery_time": np.where(~np.isnan(first) & none_down, of[:, K.O_ALL_UP_SINCE] - first, np.nan),
        "restore_time": of[:, K.O_WITHIN_SINCE],
        "min_wall_clearance": np.full(B, np.nan), "wall_collisions": np.zeros(B, np.int64),     # no walls here
        "deadlocked_agents": dead,
    }
    if M == 0:       # no obstacle: the NumPy metrics never touch these
        values["min_clearance"] = np.full(B, np.nan)
    rows, arrays = {}, {}
    for name, ref in skeleton.rows.items():
        rows[name] = ref if name in ("steps", "dt", "duration") else np.asarray(values[name]).astype(ref.dtype)
    rows["steps"] = np.full(B, steps, np.int64)
    for name, ref in skeleton.arrays.items():
        arrays[name] = np.asarray(values[name]).astype(ref.dtype)
    return EpisodeTable(rows=rows, arrays=arrays, order=skeleton.order, nullable=skeleton.nullable,
                        link_pairs=skeleton.link_pairs)
