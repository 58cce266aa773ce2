"""One step of the closed loop, a pure function of the state and the model, composed of
named stages in this order (per step ``k`` at ``t = k dt``):

===================  ===========================================================================
stage                what it computes
===================  ===========================================================================
``obstacles``        the obstacles' true positions and velocities on their exact tracks
``links``            ``A'(k) = A o 1[d_ij <= R_c]`` (eq. 11, optional hysteresis / dwell)
``sensing``          at each sampling instant (every ``t_s``) the eq. (3) estimates; the
                     walls' nearest points (at rest) at every step
``communication``    which arcs deliver (loss, delay, silent senders)
``consensus``        eq. (2) over the delivering arcs of ``A'(k)`` (plus admitted senders
                     under open trust)
``leader``           the leader's drive ``v_ref + k_track (p_ref - p_leader)``, and ``v_ref``
                     for followers with feed-forward: the nominal velocity
``avoidance``        the law's push, from the nominal (pre-avoidance) relative velocity
``action``           an outside correction (a learning agent's action), added; none by default
``dynamics``         the desired velocity ``nominal + u_obs + action`` through the dynamics
                     (single integrator: ``p(k+1) = p(k) + dt v``, eq. 10); agents that have
                     stopped moving keep their place
===================  ===========================================================================

Each stage is a plain function below; :func:`step` calls them in order.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from reformation.core import sensing as sensing_mod
from reformation.core.communication import deliver
from reformation.core.formation import admitted_consensus_velocity, formation_velocity
from reformation.core.links import update_links
from reformation.core.spatial import Pairs, pairs_within
from reformation.core.tracks import evaluate
from reformation.core.walls import wall_pairs, wall_perception
from reformation.dynamics.base import DynamicsState
from reformation.sim.model import Model, SimState

__all__ = ["StepInfo", "step", "obstacles_stage", "links_stage", "sensing_stage", "communication_stage",
           "consensus_stage", "leader_stage", "avoidance_stage", "dynamics_stage", "where_episodes"]


@dataclass(frozen=True)
class StepInfo:
    t: float
    obstacle_pos: np.ndarray      # (B, M, 2) true
    obstacle_vel: np.ndarray      # (B, M, 2) true
    up: np.ndarray                # (B, E) A'(k) on the arcs of A
    nominal: np.ndarray           # (B, N, 2)
    u_obs: np.ndarray             # (B, N, 2)
    velocity: np.ndarray          # (B, N, 2) the velocity the agents moved with over the step
    perception: sensing_mod.Perception | sensing_mod.PairPerception
    lost: np.ndarray              # (B, E) in range but the packet was lost
    silent: np.ndarray            # (B, E) in range but the sender had stopped transmitting
    admitted_extra: Pairs | None  # (episode, receiver, sender) admitted outside A under open trust
    infeasible: np.ndarray | None = None  # (B, N) the law could not find a safe command
    desired: np.ndarray | None = None     # (B, N, 2) nominal + u_obs + action, the dynamics' input


def obstacles_stage(model: Model, t: float) -> tuple[np.ndarray, np.ndarray]:
    """True obstacle positions and velocities ``(B, M, 2)`` at ``t``."""
    return evaluate(model.obstacles, t)


def links_stage(state: SimState, model: Model):
    """``A'(k)`` (eq. 11) from the current positions."""
    top = model.scenario.topology
    return update_links(state.links, state.positions, model.arcs, comm_range=top.comm_range,
                        hysteresis=top.hysteresis, dwell_steps=model.dwell_steps,
                        pairs=model.link_pairs, link_of_arc=model.link_of_arc)


def sensing_stage(state: SimState, model: Model, rng, t: float, obs_pos: np.ndarray, obs_vel: np.ndarray):
    """``(sensing state, perception)``: eq. (3) samples every ``t_s``, or the oracle; then the
    walls' nearest points within the detection radius, at rest, after the obstacles
    (:func:`reformation.core.walls.wall_perception`)."""
    if model.rival_sensing:          # several formations: the other formations' agents are moving obstacles
        sens, perception = _rival_sensing(state, model, rng, t, obs_pos, obs_vel)
    else:
        sens, perception = _obstacle_sensing(state, model, rng, t, obs_pos, obs_vel)
    if model.walls:
        R = model.scenario.sensing.detection_radius
        if isinstance(perception, sensing_mod.PairPerception):     # large swarms: the pairs, no (B, N, W) array
            B, N = state.positions.shape[:2]
            flat = state.positions.reshape(B * N, 2)
            pairs = wall_pairs(flat, model.walls, R)
            episode, agent = np.divmod(pairs.point, N)
            perception = sensing_mod.with_wall_pairs(perception, model.walls.count, episode, agent, pairs.wall,
                                                     pairs.perceived(flat))
        else:
            position, known = wall_perception(state.positions, model.walls, R)
            perception = sensing_mod.with_walls(perception, position, known)
    return sens, perception


def _obstacle_sensing(state: SimState, model: Model, rng, t: float, obs_pos: np.ndarray, obs_vel: np.ndarray):
    s = model.scenario
    p, sens = state.positions, state.sensing
    R = s.sensing.detection_radius
    if s.sensing.mode == "oracle" and model.pair_sensing:
        return sens, sensing_mod.oracle_pairs(p, obs_pos, obs_vel, detection_radius=R, search="tree")
    if s.sensing.mode == "oracle":
        return sens, sensing_mod.oracle(p, obs_pos, obs_vel, detection_radius=R)
    due = state.k % model.sample_every == 0          # one clock, or (B,) clocks of their own
    if np.any(due):
        kw = dict(detection_radius=R, noise_std=s.sensing.noise_std, rng=rng,
                  missed_probability=s.faults.missed_sample_probability)
        if model.pair_sensing:
            if np.ndim(t):
                raise ValueError("per-episode clocks need dense sensing (neighbor_search = 'dense')")
            sens = sensing_mod.sample_pairs(sens, p, obs_pos, t, search="tree", **kw)
        else:
            new = sensing_mod.sample(sens, p, obs_pos, t, **kw)
            sens = new if np.all(due) else where_episodes(due, new, sens)
    return sens, (sensing_mod.perceive_pairs if model.pair_sensing else sensing_mod.perceive)(sens, t)


def _rival_sensing(state: SimState, model: Model, rng, t, obs_pos: np.ndarray, obs_vel: np.ndarray):
    """:func:`_obstacle_sensing` with every agent after the M obstacles (slot ``M + j``: agent j,
    sensed as any obstacle: eq. (3) samples, or in oracle mode its true position and its
    velocity over the last step), each agent's own formation masked out (never known)."""
    p = state.positions
    B = p.shape[0]
    vel = state.velocity if state.velocity is not None else np.zeros_like(p)
    pos = np.concatenate([np.broadcast_to(obs_pos, (B, *obs_pos.shape[1:])), p], axis=1)
    vel = np.concatenate([np.broadcast_to(obs_vel, (B, *obs_vel.shape[1:])), vel], axis=1)
    sens, perception = _obstacle_sensing(state, model, rng, t, pos, vel)
    M, f = obs_pos.shape[1], model.formation_of
    if isinstance(perception, sensing_mod.PairPerception):
        keep = (perception.obstacle < M) | (f[perception.agent] != f[np.maximum(perception.obstacle - M, 0)])
        return sens, dataclasses.replace(perception, **{name: getattr(perception, name)[keep] for name in
                                                          ("episode", "agent", "obstacle", "position", "velocity")})
    rival = f[:, None] != f[None, :]                                        # (N, N): j in another formation
    known = np.concatenate([perception.known[:, :, :M], perception.known[:, :, M:] & rival[None]], axis=2)
    return sens, dataclasses.replace(perception, known=known)


def communication_stage(state: SimState, model: Model, rng, t: float, up: np.ndarray):
    """``(comm state, active, received, lost, silent, transmitting)``: which arcs of ``A'(k)``
    deliver, and what (``received`` ``None``: every active arc delivers ``xi_j(k)``)."""
    p = state.positions
    xi = p - model.offsets[None]
    transmitting = np.broadcast_to(_per_episode(t) < model.stop_transmitting_time, p.shape[:2])
    if model.ideal_links:            # no loss, delay or silent sender: every arc in range delivers xi_j(k)
        nothing = np.zeros_like(up)
        return state.comm, up, None, nothing, nothing, transmitting
    comm, delivery = deliver(state.comm, xi, up, transmitting, model.arcs, model.scenario.faults, rng)
    return comm, delivery.active, delivery.value, delivery.lost, delivery.silent, transmitting


def consensus_stage(state: SimState, model: Model, t: float, active, received, transmitting):
    """``(u_form (B, N, 2), admitted_extra)``: eq. (2) over the delivering arcs, plus, under
    ``open`` trust, every sender admitted outside A."""
    s = model.scenario
    p = state.positions
    u = formation_velocity(p, model.offsets, model.arcs, active, gain=s.formation.gain, received=received,
                           operator=model.consensus)
    admitted_extra = None
    if s.topology.trust == "open":      # under the whitelist nothing outside A is ever admitted (eq. 11)
        admitted_extra = _admit_extra(model, p, transmitting, t)
        if len(admitted_extra):
            xi = p - model.offsets[None]
            u = u + admitted_consensus_velocity(
                xi, np.concatenate([xi, _forged(model, t)], axis=1), admitted_extra, gain=s.formation.gain)
    return u, admitted_extra


def leader_stage(state: SimState, model: Model, t: float, u_form: np.ndarray) -> np.ndarray:
    """The nominal velocity: ``u_form`` plus the leader's drive (and ``v_ref`` for followers
    with feed-forward). Modifies ``u_form`` in place and returns it."""
    s = model.scenario
    if model.several:
        return _leaders_stage(state, model, t, u_form)
    ref_pos, ref_vel = evaluate(model.leader_track, t)                  # (1, 1, 2), broadcast over B
    drive = ref_vel[:, 0] + s.leader.tracking_gain * (ref_pos[:, 0] - state.positions[:, model.leader])
    nominal = u_form
    if s.formation.feedforward:
        nominal = nominal + ref_vel
        nominal[:, model.leader] += drive - ref_vel[:, 0]
    else:
        nominal[:, model.leader] += drive
    return nominal


def _leaders_stage(state: SimState, model: Model, t, u_form: np.ndarray) -> np.ndarray:
    """:func:`leader_stage` of several formations: each leader driven by its own reference
    (``leader[k]``, its own tracking gain), each follower fed its own leader's ``v_ref``."""
    ref_pos, ref_vel = evaluate(model.leader_track, t)                  # (1 or B, L, 2)
    gain = np.asarray([ld.tracking_gain for ld in model.scenario.leader], float)[None, :, None]
    drive = ref_vel + gain * (ref_pos - state.positions[:, model.leaders])
    if model.scenario.formation.feedforward:
        nominal = u_form + ref_vel[:, model.formation_of]
        nominal[:, model.leaders] += drive - ref_vel
    else:
        nominal = u_form
        nominal[:, model.leaders] += drive
    return nominal


def avoidance_stage(state: SimState, model: Model, nominal: np.ndarray, perception, t=None):
    """``(u_obs, infeasible)`` of the model's law, which sees the current velocity where the
    dynamics has one, and which agents react: not the ``agents.non_reactive`` ones, whose push
    is zero, nor those that have stopped moving (``failures``; ORCA takes all of the
    responsibility toward both)."""
    velocity = model.dynamics.current_velocity(state.body)
    context = model.law_context if velocity is None else dataclasses.replace(model.law_context, velocity=velocity)
    reactive = ~model.non_reactive
    if t is not None:
        reactive = reactive & ~(_per_episode(t) >= model.stop_moving_time)            # (N,) or (B, N)
    if not reactive.all():
        context = dataclasses.replace(context, reactive=reactive)
    u_obs, infeasible = model.law.push(state.positions, nominal, perception, context)
    if model.non_reactive.any():
        u_obs = np.where(model.non_reactive[:, None], 0.0, u_obs)
        if infeasible is not None:
            infeasible = infeasible & ~model.non_reactive
    return u_obs, infeasible


def dynamics_stage(state: SimState, model: Model, t: float, desired: np.ndarray):
    """``(next body, applied velocity (B, N, 2))``: the desired velocity through the dynamics;
    an agent that has stopped moving (``failures``) keeps its place, with zero velocity."""
    dyn = model.dynamics
    stopped = np.atleast_2d(_per_episode(t) >= model.stop_moving_time)    # (1, N), or (B, N) on own clocks
    if stopped.any():
        desired = np.where(stopped[..., None], 0.0, desired)
    body, velocity = dyn.integrate(state.body, dyn.command(state.body, desired), model.dt)
    if stopped.any():
        body = _hold(body, state.body, stopped)
        velocity = np.where(stopped[..., None], 0.0, velocity)
    return body, velocity


def _per_episode(t):
    """``t`` as it broadcasts against ``(B, N)``: a float, or ``(B,)`` per-episode times."""
    return t if np.ndim(t) == 0 else np.asarray(t, float)[:, None]


def where_episodes(mask: np.ndarray, new, old):
    """The state dataclass ``new`` in the episodes of ``mask`` (B,), ``old`` elsewhere: every
    array field with the batch axis first is merged row by row; other fields come from ``new``."""
    B = len(mask)
    out = {}
    for f in dataclasses.fields(new):
        a, b = getattr(new, f.name), getattr(old, f.name)
        if isinstance(a, np.ndarray) and a.ndim >= 1 and a.shape[0] == B and np.shape(b) == a.shape:
            out[f.name] = np.where(mask.reshape((B,) + (1,) * (a.ndim - 1)), a, b)
        else:
            out[f.name] = a
    return dataclasses.replace(new, **out)


def _hold(body: DynamicsState, before: DynamicsState, stopped: np.ndarray) -> DynamicsState:
    """``body`` with the ``stopped`` agents ((1 or B), N) put back where they were, at rest."""
    keep = {"positions": np.where(stopped[..., None], before.positions, body.positions)}
    if body.headings is not None:
        keep["headings"] = np.where(stopped, before.headings, body.headings)
    if body.velocities is not None:
        keep["velocities"] = np.where(stopped[..., None], 0.0, body.velocities)
    return dataclasses.replace(body, **keep)


def step(state: SimState, model: Model, rng: np.random.Generator, *,
         action: np.ndarray | None = None, replace: bool = False) -> tuple[SimState, StepInfo]:
    """Advance one step; returns the next state and what was computed at this one.

    ``action`` ``(B, N, 2)``, optional: a velocity added to ``nominal + u_obs`` before the
    dynamics (the slot of a learning agent's correction); with ``replace``, the whole
    desired velocity instead (nominal and avoidance are still computed, for the record).
    ``state.k`` is one step count for the batch, or ``(B,)`` counts: episodes on clocks of
    their own (a vector environment after an autoreset), each at ``t = k_b dt``.
    """
    t = state.k * model.dt
    obs_pos, obs_vel = obstacles_stage(model, t)
    links = links_stage(state, model)
    sens, perception = sensing_stage(state, model, rng, t, obs_pos, obs_vel)
    comm, active, received, lost, silent, transmitting = communication_stage(state, model, rng, t, links.up)
    u_form, admitted_extra = consensus_stage(state, model, t, active, received, transmitting)
    nominal = leader_stage(state, model, t, u_form)
    u_obs, infeasible = avoidance_stage(state, model, nominal, perception, t)
    desired = nominal + u_obs if action is None else action if replace else nominal + u_obs + action
    body, velocity = dynamics_stage(state, model, t, desired)
    nxt = SimState(k=state.k + 1, body=body, links=links, sensing=sens, comm=comm,
                   velocity=None if state.velocity is None else velocity)
    info = StepInfo(t=t, obstacle_pos=obs_pos, obstacle_vel=obs_vel, up=links.up, nominal=nominal,
                    u_obs=u_obs, velocity=velocity, perception=perception, lost=lost,
                    silent=silent, admitted_extra=admitted_extra, infeasible=infeasible, desired=desired)
    return nxt, info


def _forged(model: Model, t: float) -> np.ndarray:
    """What the intruders broadcast: their position plus the forged offset, ``(B, I, 2)``."""
    pos, _ = evaluate(model.intruders, t)
    return pos + model.forged_offset[None]


def _admit_extra(model: Model, p: np.ndarray, transmitting: np.ndarray, t: float) -> Pairs:
    """Senders each agent admits outside A under ``open`` trust: any transmitting sender
    (agent or intruder) within R_c whose arc is not in A. Pairs ``(episode, receiver i,
    sender k)``, ``k >= N`` an intruder, from :func:`reformation.core.spatial.pairs_within`."""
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


