"""The only time loop. ``step`` is a pure function of the state and the model.

Per step ``k`` at ``t = k dt`` (explicit Euler, the paper's gains as continuous-time gains):

1. obstacles move along their exact tracks;
2. links: ``A'(k) = A o 1[d_ij <= R_c]`` (eq. 11, with optional hysteresis / dwell);
3. sensing: at each sampling instant (every ``t_s``) eq. (3) updates the estimates;
4. nominal velocity: eq. (2) over ``A'(k)``, plus the leader's drive
   ``v_ref + k_track (p_ref - p_leader)``, plus ``v_ref`` for followers with feed-forward;
5. avoidance push from the law, from the nominal (pre-avoidance) relative velocity;
6. ``p(k+1) = p(k) + dt (u_nominal + u_obs)`` (eq. 10).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.geometry import norm2

from reformation import sensing as sensing_mod
from reformation.communication import CommState, deliver, init_comm
from reformation.avoidance import apply_law
from reformation.formation import (
    ConsensusOperator, admitted_consensus_velocity, consensus_operator, formation_error,
    formation_velocity,
)
from reformation.metrics import MetricsAccumulator
from reformation.scenario import DENSE_CHECK_MAX_AGENTS, Scenario, validate
from reformation.spatial import Pairs, pairs_within, use_tree
from reformation.topology.links import LinkState, init_links, link_pairs, update_links
from reformation.trajectories import Tracks, evaluate, make_tracks

__all__ = ["Model", "SimState", "StepInfo", "SimulationResult", "build_model", "initial_state", "step", "simulate"]


@dataclass(frozen=True)
class Model:
    """Arrays and parameters derived once from a validated scenario."""

    scenario: Scenario
    arcs: np.ndarray              # (E, 2)
    offsets: np.ndarray           # (N, 2)
    leader: int
    obstacles: Tracks             # M tracks
    leader_track: Tracks          # 1 track, batch 1: the reference is the same in every episode
    law: object
    dt: float
    sample_every: int
    dwell_steps: int
    link_pairs: np.ndarray        # (L, 2)
    link_of_arc: np.ndarray       # (E,)
    intruders: Tracks             # I tracks
    forged_offset: np.ndarray     # (I, 2)
    arc_keys: np.ndarray          # (E,) sorted i * N + j of the arcs of A (the whitelist)
    stop_moving_time: np.ndarray  # (N,) inf where the agent never fails
    stop_transmitting_time: np.ndarray  # (N,)
    ideal_links: bool             # no loss, no delay, nobody stops transmitting
    pair_sensing: bool            # sensing state keyed by (agent, obstacle) pair, pairs from a KD-tree
    consensus: ConsensusOperator  # A for eq. (2): every arc up as one product


@dataclass(frozen=True)
class SimState:
    k: int
    positions: np.ndarray         # (B, N, 2)
    links: LinkState
    sensing: sensing_mod.SensingState
    comm: CommState


@dataclass(frozen=True)
class StepInfo:
    t: float
    obstacle_pos: np.ndarray      # (B, M, 2) true
    obstacle_vel: np.ndarray      # (B, M, 2) true
    up: np.ndarray                # (B, E) A'(k) on the arcs of A
    nominal: np.ndarray           # (B, N, 2)
    u_obs: np.ndarray             # (B, N, 2)
    velocity: np.ndarray          # (B, N, 2)
    perception: sensing_mod.Perception | sensing_mod.PairPerception
    lost: np.ndarray              # (B, E) in range but the packet was lost
    silent: np.ndarray            # (B, E) in range but the sender had stopped transmitting
    admitted_extra: Pairs | None  # (episode, receiver, sender) admitted outside A under open trust
    infeasible: np.ndarray | None = None  # (B, N) the law could not find a safe command


def _leader_track(s: Scenario, batch: int) -> Tracks:
    start = s.agents.positions[s.agents.leader_index]
    ld = s.leader
    if ld.motion == "stationary":
        spec = {"kind": "static", "origin": start}
    elif ld.motion == "constant_velocity" and ld.goal is None:
        spec = {"kind": "linear", "origin": start, "velocity": ld.velocity, "start_time": ld.start_time}
    elif ld.motion == "constant_velocity":
        spec = {"kind": "polyline", "waypoints": [start, ld.goal], "speed": float(np.hypot(*ld.velocity)),
                "start_time": ld.start_time}
    else:
        spec = {"kind": "polyline", "waypoints": [start, *ld.waypoints], "speed": ld.speed, "start_time": ld.start_time}
    return make_tracks([spec], batch)


def build_model(scenario: Scenario, batch: int = 1, *, obstacle_specs: list | None = None) -> Model:
    """Arrays of ``scenario`` for ``batch`` episodes; ``obstacle_specs`` (track dicts whose
    values may carry a leading batch axis) replace the scenario's obstacle tracks."""
    s = validate(scenario)
    arcs = s.formation.arc_array()
    pairs, link_of_arc = link_pairs(arcs)
    n = s.agents.count
    fail = {mode: np.full(n, np.inf) for mode in ("stop_moving", "stop_transmitting")}
    for f in s.failures:
        fail[f.mode][f.agent - 1] = min(fail[f.mode][f.agent - 1], f.time)
    return Model(
        scenario=s, arcs=arcs, offsets=np.asarray(s.agents.offsets, float), leader=s.agents.leader_index,
        obstacles=make_tracks(obstacle_specs if obstacle_specs is not None else [o.track() for o in s.obstacles], batch),
        leader_track=_leader_track(s, 1),
        law=s.avoidance.build(), dt=s.simulation.dt,
        sample_every=int(round(s.sensing.sampling_period / s.simulation.dt)),
        dwell_steps=int(np.ceil(s.topology.dwell_time / s.simulation.dt - 1e-9)),
        link_pairs=pairs, link_of_arc=link_of_arc,
        intruders=make_tracks([o.track() for o in s.intruders], batch),
        forged_offset=np.asarray([o.forged_offset for o in s.intruders], float).reshape(-1, 2),
        arc_keys=np.sort(arcs[:, 0].astype(np.int64) * n + arcs[:, 1]),
        stop_moving_time=fail["stop_moving"], stop_transmitting_time=fail["stop_transmitting"],
        ideal_links=(s.faults.loss_model == "none" and s.faults.delay_steps == 0
                     and not np.isfinite(fail["stop_transmitting"]).any()),
        pair_sensing=use_tree(s.simulation.neighbor_search, n, len(s.obstacles)),
        consensus=consensus_operator(arcs, n),
    )


def initial_state(model: Model, positions: np.ndarray | None = None) -> SimState:
    """State at ``t = 0``; ``positions`` ``(B, N, 2)`` defaults to the scenario's, batch of one."""
    if positions is None:
        positions = np.asarray(model.scenario.agents.positions, float)[None].repeat(model.obstacles.batch, 0)
    B, N, _ = positions.shape
    return SimState(
        k=0, positions=positions,
        links=init_links(positions, model.arcs, comm_range=model.scenario.topology.comm_range),
        sensing=(sensing_mod.init_pair_sensing if model.pair_sensing else sensing_mod.init_sensing)(
            B, N, model.obstacles.count),
        comm=init_comm(positions - model.offsets[None], model.arcs.shape[0],
                       delay_steps=model.scenario.faults.delay_steps),
    )


def step(state: SimState, model: Model, rng: np.random.Generator) -> tuple[SimState, StepInfo]:
    """Advance one Euler step; returns the next state and what was computed at this one."""
    s = model.scenario
    t = state.k * model.dt
    p = state.positions
    obs_pos, obs_vel = evaluate(model.obstacles, t)
    links = update_links(state.links, p, model.arcs, comm_range=s.topology.comm_range,
                         hysteresis=s.topology.hysteresis, dwell_steps=model.dwell_steps,
                         pairs=model.link_pairs, link_of_arc=model.link_of_arc)
    sens = state.sensing
    R = s.sensing.detection_radius
    if s.sensing.mode == "oracle" and model.pair_sensing:
        perception = sensing_mod.oracle_pairs(p, obs_pos, obs_vel, detection_radius=R, search="tree")
    elif s.sensing.mode == "oracle":
        perception = sensing_mod.oracle(p, obs_pos, obs_vel, detection_radius=R)
    else:
        if state.k % model.sample_every == 0:
            kw = dict(detection_radius=R, noise_std=s.sensing.noise_std, rng=rng,
                      missed_probability=s.faults.missed_sample_probability)
            if model.pair_sensing:
                sens = sensing_mod.sample_pairs(sens, p, obs_pos, t, search="tree", **kw)
            else:
                sens = sensing_mod.sample(sens, p, obs_pos, t, **kw)
        perception = (sensing_mod.perceive_pairs if model.pair_sensing else sensing_mod.perceive)(sens, t)
    xi = p - model.offsets[None]
    transmitting = np.broadcast_to(t < model.stop_transmitting_time, p.shape[:2])
    if model.ideal_links:            # no loss, delay or silent sender: every arc in range delivers xi_j(k)
        comm, active, received = state.comm, links.up, None
        lost = silent = np.zeros_like(links.up)
    else:
        comm, delivery = deliver(state.comm, xi, links.up, transmitting, model.arcs, s.faults, rng)
        active, received, lost, silent = delivery.active, delivery.value, delivery.lost, delivery.silent
    nominal = formation_velocity(p, model.offsets, model.arcs, active, gain=s.formation.gain, received=received,
                                 operator=model.consensus)
    admitted_extra = None
    if s.topology.trust == "open":      # under the whitelist nothing outside A is ever admitted (eq. 11)
        admitted_extra = _admit_extra(model, p, transmitting, t)
        if len(admitted_extra):
            nominal = nominal + admitted_consensus_velocity(
                xi, np.concatenate([xi, _forged(model, t)], axis=1), admitted_extra, gain=s.formation.gain)
    ref_pos, ref_vel = evaluate(model.leader_track, t)                  # (1, 1, 2), broadcast over B
    drive = ref_vel[:, 0] + s.leader.tracking_gain * (ref_pos[:, 0] - p[:, model.leader])
    if s.formation.feedforward:
        nominal = nominal + ref_vel
        nominal[:, model.leader] += drive - ref_vel[:, 0]
    else:
        nominal[:, model.leader] += drive
    u_obs, infeasible = apply_law(model.law, p, nominal, perception)
    velocity = nominal + u_obs
    velocity = np.where((t >= model.stop_moving_time)[None, :, None], 0.0, velocity)
    nxt = SimState(k=state.k + 1, positions=p + model.dt * velocity, links=links, sensing=sens, comm=comm)
    info = StepInfo(t=t, obstacle_pos=obs_pos, obstacle_vel=obs_vel, up=links.up, nominal=nominal,
                    u_obs=u_obs, velocity=velocity, perception=perception, lost=lost,
                    silent=silent, admitted_extra=admitted_extra, infeasible=infeasible)
    return nxt, info


def _forged(model: Model, t: float) -> np.ndarray:
    """What the intruders broadcast: their position plus the forged offset, ``(B, I, 2)``."""
    pos, _ = evaluate(model.intruders, t)
    return pos + model.forged_offset[None]


def _admit_extra(model: Model, p: np.ndarray, transmitting: np.ndarray, t: float) -> Pairs:
    """Senders each agent admits outside A under ``open`` trust: any transmitting sender
    (agent or intruder) within R_c whose arc is not in A. Pairs ``(episode, receiver i,
    sender k)``, ``k >= N`` an intruder, from :func:`reformation.spatial.pairs_within`."""
    s = model.scenario
    intr, _ = evaluate(model.intruders, t)
    senders = np.concatenate([p, intr], axis=1)
    n = p.shape[1]
    pr = pairs_within(p, senders, s.topology.comm_range, mode=s.simulation.neighbor_search)
    sending = np.concatenate([transmitting, np.ones((p.shape[0], senders.shape[1] - n), bool)], axis=1)
    keep = (pr.i != pr.j) & sending[pr.episode, pr.j]
    agent_sender = keep & (pr.j < n)
    arc_key = pr.i[agent_sender] * n + pr.j[agent_sender]
    at = np.minimum(np.searchsorted(model.arc_keys, arc_key), max(len(model.arc_keys) - 1, 0))
    keep[agent_sender] = ~(model.arc_keys[at] == arc_key) if len(model.arc_keys) else True
    return Pairs(pr.episode[keep], pr.i[keep], pr.j[keep], pr.distance[keep])


@dataclass
class SimulationResult:
    """Metrics (one dict per episode) and, if recorded, the trajectory arrays."""

    scenario: Scenario
    episode_metrics: list
    trajectory: dict = field(default_factory=dict)
    model: Model | None = None

    @property
    def metrics(self) -> dict:
        """Metrics of the first (for a single run, the only) episode."""
        return self.episode_metrics[0]


def simulate(scenario: Scenario, *, batch: int = 1, initial_positions: np.ndarray | None = None,
             record: bool = True, progress: bool = False, rng=None,
             obstacle_specs: list | None = None) -> SimulationResult:
    """Run ``scenario`` for ``simulation.duration`` and return metrics and trajectory.

    ``record=False`` keeps only the online metrics (memory independent of run length).
    ``rng`` (default: ``numpy.random.default_rng(simulation.seed)``) supplies every draw
    made during the run; :func:`reformation.episodes.simulate_episodes` passes one stream per
    episode. ``obstacle_specs``: see :func:`build_model`.
    """
    model = build_model(scenario, batch if initial_positions is None else initial_positions.shape[0],
                        obstacle_specs=obstacle_specs)
    s = model.scenario
    if rng is None:
        rng = np.random.default_rng(s.simulation.seed)
    state = initial_state(model, initial_positions)
    B, N, _ = state.positions.shape
    law = model.law
    acc = MetricsAccumulator(
        batch=B, n_agents=N, arcs=model.arcs, link_of_arc=model.link_of_arc,
        adjacency=s.adjacency_matrix() if N <= DENSE_CHECK_MAX_AGENTS else None,
        search=s.simulation.neighbor_search, n_intruders=model.intruders.count,
        n_links=len(model.link_pairs), dt=model.dt,
        obstacle_radius=[o.collision_radius for o in s.obstacles], agent_radius=s.agents.collision_radius,
        protection_radius=getattr(law, "protection_radius", s.sensing.detection_radius),
        settle_tolerance=s.metrics.settle_tolerance, restore_tolerance=s.metrics.restore_tolerance,
    )
    steps = s.simulation.steps
    every = s.simulation.record_every
    rec: dict[str, list] = {k: [] for k in ("t", "positions", "obstacles", "up", "u_obs", "error")}
    iterator = range(steps + 1)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=s.name, unit="step", leave=False, mininterval=0.5)
    for k in iterator:
        nxt, info = step(state, model, rng)
        error = formation_error(state.positions, model.offsets, model.leader)
        acc.update(info.t, state.positions, info.obstacle_pos, info.up, info.u_obs, info.velocity, error,
                   lost=info.lost, silent=info.silent, admitted_extra=info.admitted_extra,
                   infeasible=info.infeasible)
        if record and (k % every == 0 or k == steps):
            rec["t"].append(info.t)
            rec["positions"].append(state.positions)
            rec["obstacles"].append(info.obstacle_pos)
            rec["up"].append(info.up)
            rec["u_obs"].append(info.u_obs)
            rec["error"].append(error)
        if k < steps:
            state = nxt
    metrics = acc.finalize(steps * model.dt, model.link_pairs)
    trajectory = {}
    if record:
        trajectory = {k: np.asarray(v) for k, v in rec.items()}
        trajectory["arcs"] = model.arcs
        trajectory["offsets"] = model.offsets
        trajectory["leader"] = np.asarray(model.leader)
        trajectory["link_pairs"] = model.link_pairs
        trajectory["link_of_arc"] = model.link_of_arc
    return SimulationResult(scenario=s, episode_metrics=metrics, trajectory=trajectory, model=model)
