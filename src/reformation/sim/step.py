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

from dataclasses import dataclass

import numpy as np

from reformation.avoidance import apply_law
from reformation.core import sensing as sensing_mod
from reformation.core.communication import deliver
from reformation.core.formation import admitted_consensus_velocity, formation_velocity
from reformation.core.links import update_links
from reformation.core.spatial import Pairs, pairs_within
from reformation.core.tracks import evaluate
from reformation.sim.model import Model, SimState

__all__ = ["StepInfo", "step"]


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


