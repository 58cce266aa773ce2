"""The model: arrays and parameters derived once from a scenario, and the state at t = 0.

``build_model`` is where a scenario meets the algorithms: it builds the law (bound to a
:class:`~reformation.avoidance.base.LawContext`), the dynamics, the tracks and the
operators once; the step only reads them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from reformation.avoidance.base import AvoidanceLaw, LawContext
from reformation.config.scenario import DYNAMICS_FIELD_DEFAULTS, PRESETS, Scenario, validate
from reformation.config.validation import InputError, build
from reformation.core import sensing as sensing_mod
from reformation.core.communication import CommState, init_comm
from reformation.core.formation import ConsensusOperator, consensus_operator
from reformation.core.links import LinkState, init_links, link_pairs
from reformation.core.spatial import use_tree
from reformation.core.tracks import Tracks, evaluate, make_tracks
from reformation.core.walls import Walls, make_walls, no_walls
from reformation.dynamics.base import Dynamics, DynamicsState, check_step, dynamics_class
from reformation.topology.checks import check_formation

__all__ = ["Model", "SimState", "build_model", "initial_state", "law_context", "leader_reference"]


@dataclass(frozen=True)
class Model:
    """Arrays and parameters derived once from a validated scenario."""

    scenario: Scenario
    arcs: np.ndarray              # (E, 2)
    offsets: np.ndarray           # (N, 2)
    leader: int
    obstacles: Tracks             # M tracks
    leader_track: Tracks          # 1 track, batch 1: the reference is the same in every episode
    law: AvoidanceLaw
    law_context: LawContext       # what the law sees besides the perception (velocity: per step)
    dynamics: Dynamics            # agents.dynamics: single integrator, unicycle, double integrator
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
    walls: Walls = dataclasses.field(default_factory=no_walls)   # [[walls]]: W walls as S segments
    non_reactive: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))  # (N,) agents.non_reactive
    # several formations (agents.leader a list): leader_track has one track per leader
    leaders: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))  # (L,) 0-based
    formation_of: np.ndarray | None = None   # (N,) each agent's formation (index into leaders); None: one formation
    rival_sensing: bool = False   # agents of other formations are perceived as moving obstacles (slots M..M+N-1)

    @property
    def several(self) -> bool:
        """Several formations (several leaders)."""
        return self.formation_of is not None

    @property
    def leader_of(self) -> np.ndarray | int:
        """Each agent's leader, 0-based, ``(N,)``; the leader (an int) for one formation."""
        return self.leader if self.formation_of is None else self.leaders[self.formation_of]


@dataclass(frozen=True)
class SimState:
    k: int
    body: DynamicsState           # positions (B, N, 2); headings (B, N) and velocities (B, N, 2) where the dynamics has them
    links: LinkState
    sensing: sensing_mod.SensingState
    comm: CommState
    velocity: np.ndarray | None = None   # (B, N, 2) of the last step: only kept for rival_sensing in oracle mode

    @property
    def positions(self) -> np.ndarray:
        """``(B, N, 2)``: the points the controller drives (what formation, sensing and metrics see)."""
        return self.body.positions


def _leader_track(s: Scenario, batch: int) -> Tracks:
    if isinstance(s.leader, tuple):                 # several formations: one track per leader
        return make_tracks([_leader_spec(s.agents.positions[i], ld) for i, ld in zip(s.agents.leader_indices, s.leader)],
                           batch)
    return make_tracks([_leader_spec(s.agents.positions[s.agents.leader_index], s.leader)], batch)


def _leader_spec(start, ld) -> dict:
    if ld.motion == "stationary":
        spec = {"kind": "static", "origin": start}
    elif ld.motion == "constant_velocity" and ld.goal is None:
        spec = {"kind": "linear", "origin": start, "velocity": ld.velocity, "start_time": ld.start_time}
    elif ld.motion == "constant_velocity":
        spec = {"kind": "polyline", "waypoints": [start, ld.goal], "speed": float(np.hypot(*ld.velocity)),
                "start_time": ld.start_time}
    else:
        spec = {"kind": "polyline", "waypoints": [start, *ld.waypoints], "speed": ld.speed, "start_time": ld.start_time}
    return spec


def leader_reference(s: Scenario, t: float, formation: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The leader's reference position and velocity ``(2,)`` at time ``t`` (eq. 10's
    ``p_ref``, ``v_ref``): where the formation is asked to be; ``formation``: which leader's
    (0-based, in the order of ``agents.leader``) where there are several."""
    pos, vel = evaluate(_leader_track(s, 1), float(t))
    return pos[0, formation], vel[0, formation]


def _dynamics(agents) -> Dynamics:
    """The model named by ``agents.dynamics``, built from the ``[agents]`` fields of the same
    names as its parameters (so a dynamics registered from outside takes its own fields too);
    a field left unset gives the model's own default, and the model's field rules apply. A
    dynamics field set for a model that does not have it (``max_turn_rate`` on a double
    integrator, the GRITSbot preset on anything but a unicycle) is an error, not ignored."""
    cls = dynamics_class(agents.dynamics)
    own = {f.name for f in dataclasses.fields(cls) if f.init}
    if agents.preset is not None and not set(PRESETS[agents.preset]) <= own:
        raise InputError(f"agents.preset '{agents.preset}' sets {', '.join(sorted(PRESETS[agents.preset]))}, "
                         f"parameters that dynamics '{agents.dynamics}' does not have (a unicycle preset); "
                         f"got agents.dynamics = '{agents.dynamics}'")
    for name, default in DYNAMICS_FIELD_DEFAULTS.items():
        value = getattr(agents, name)
        if name not in own and value != default:
            raise InputError(f"agents.{name} is not a parameter of dynamics '{agents.dynamics}' "
                             f"(its parameters: {', '.join(sorted(own)) or 'none'}); got {value}")
    given = {name: getattr(agents, name) for name in own if getattr(agents, name, None) is not None}
    return build(cls, given, "agents", context=f" for dynamics '{agents.dynamics}'")


def _dwell_steps(s: Scenario) -> int:
    """``topology.dwell_time`` in steps, rounded up; a dwell longer than the run (up to 1e308 s
    is valid) is the run's step count plus one, which restores nothing within the run either."""
    steps = s.topology.dwell_time / s.simulation.dt
    return int(np.ceil(steps - 1e-9)) if steps <= s.simulation.steps + 1 else s.simulation.steps + 1


def law_context(s: Scenario, walls: Walls | None = None) -> LawContext:
    """What the law of ``s`` sees besides the perception (the current velocity: per step)."""
    walls = make_walls(s.walls) if walls is None else walls
    return LawContext(dt=s.simulation.dt, agent_radius=s.agents.collision_radius,
                      detection_radius=s.sensing.detection_radius, walls=walls if walls else None)


def build_model(scenario: Scenario, batch: int = 1, *, obstacle_specs: list | None = None) -> Model:
    """Arrays of ``scenario`` for ``batch`` episodes; ``obstacle_specs`` (track dicts whose
    values may carry a leading batch axis) replace the scenario's obstacle tracks."""
    s = validate(scenario)
    check_formation(s)            # the graph checks (leader reaches all, gain * dt bound): InputError
    several = _formations(s, scenario.avoidance)
    dynamics = _dynamics(s.agents)
    walls = make_walls(s.walls)
    context = law_context(s, walls)
    check_step(dynamics, s.simulation.dt)
    arcs = s.formation.arc_array()
    pairs, link_of_arc = link_pairs(arcs)
    n = s.agents.count
    fail = {mode: np.full(n, np.inf) for mode in ("stop_moving", "stop_transmitting")}
    for f in s.failures:
        fail[f.mode][f.agent - 1] = min(fail[f.mode][f.agent - 1], f.time)
    return Model(
        scenario=s, arcs=arcs, offsets=np.asarray(s.agents.offsets, float), leader=s.agents.leader_index,
        obstacles=make_tracks(obstacle_specs if obstacle_specs is not None else [o.track() for o in s.obstacles], batch,
                              dt=s.simulation.dt, steps=s.simulation.steps, walls=walls),
        leader_track=_leader_track(s, 1),
        law=s.avoidance.build().resolve(context), dt=s.simulation.dt, law_context=context,
        dynamics=dynamics,
        sample_every=int(round(s.sensing.sampling_period / s.simulation.dt)),
        dwell_steps=_dwell_steps(s),
        link_pairs=pairs, link_of_arc=link_of_arc,
        intruders=make_tracks([o.track() for o in s.intruders], batch, dt=s.simulation.dt,
                              steps=s.simulation.steps, walls=walls),
        forged_offset=np.asarray([o.forged_offset for o in s.intruders], float).reshape(-1, 2),
        arc_keys=arcs[:, 0].astype(np.int64) * n + arcs[:, 1],      # sorted: arcs are row-major sorted
        stop_moving_time=fail["stop_moving"], stop_transmitting_time=fail["stop_transmitting"],
        ideal_links=(s.faults.loss_model == "none" and s.faults.delay_steps == 0
                     and not np.isfinite(fail["stop_transmitting"]).any()),
        pair_sensing=use_tree(s.simulation.neighbor_search, n, len(s.obstacles)),
        consensus=consensus_operator(arcs, n),
        walls=walls,
        non_reactive=np.isin(np.arange(n), np.asarray(s.agents.non_reactive, int) - 1),
        **several,
    )


def _formations(s: Scenario, avoidance) -> dict:
    """The Model fields of several formations (none for one): the leaders, each agent's
    formation, and whether the law perceives the agents of other formations as moving
    obstacles: every law but one that already avoids every agent (``agent_interaction``, ORCA)."""
    if len(s.agents.leaders) == 1:
        return {}
    from reformation.config.registry import law_class
    from reformation.topology.formations import formation_of

    leaders = np.asarray(s.agents.leader_indices, np.int64)
    return {"leaders": leaders,
            "formation_of": formation_of(s.agents.count, s.formation.arc_array(), leaders, field=s.formation.field_name),
            "rival_sensing": not law_class(s.avoidance.law).agent_interaction}


def initial_state(model: Model, positions: np.ndarray | None = None) -> SimState:
    """State at ``t = 0``; ``positions`` ``(B, N, 2)`` defaults to the scenario's, batch of one."""
    if positions is None:
        positions = np.asarray(model.scenario.agents.positions, float)[None].repeat(model.obstacles.batch, 0)
    B, N, _ = positions.shape
    headings = model.scenario.agents.headings
    return SimState(
        k=0, body=model.dynamics.init(positions, None if headings is None else np.asarray(headings, float)),
        links=init_links(positions, model.arcs, comm_range=model.scenario.topology.comm_range),
        sensing=(sensing_mod.init_pair_sensing if model.pair_sensing else sensing_mod.init_sensing)(
            B, N, model.obstacles.count + (N if model.rival_sensing else 0)),
        comm=init_comm(positions - model.offsets[None], model.arcs.shape[0],
                       delay_steps=model.scenario.faults.delay_steps),
        velocity=np.zeros((B, N, 2)) if model.rival_sensing and model.scenario.sensing.mode == "oracle" else None,
    )


