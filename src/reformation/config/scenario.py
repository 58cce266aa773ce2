"""Scenario files -> validated parameters. The only module that parses files.

A scenario is a TOML file with the tables ``[simulation]``, ``[agents]``,
``[formation]``, ``[leader]``, ``[sensing]``, ``[avoidance]``, ``[topology]``,
``[metrics]`` and an array of tables ``[[obstacles]]``. Agents are numbered from 1 in
files (``agents.leader``), as in the paper; the adjacency follows the paper's
convention, ``a_ij = 1`` when agent j sends to agent i. Every key is checked: an
unknown key names the nearest valid one, a bad value names the field, the constraint
and the value. Built-in scenarios ship in ``reformation/config/scenarios``.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from reformation.avoidance import make_law, switch_law
from reformation.config.validation import (
    InputError, boolean, build, check, number, one_of, optional, points, suggest, text, vector2,
)

__all__ = [
    "Scenario", "SimulationConfig", "AgentsConfig", "FormationConfig", "LeaderConfig",
    "SensingConfig", "AvoidanceConfig", "TopologyConfig", "ObstacleConfig", "MetricsConfig",
    "builtin_names", "load_scenario", "parse_scenario", "scenario_to_dict", "dumps",
    "apply_overrides", "with_overrides", "parse_assignments", "validate",
]

_POS = number(gt=0)
_NONNEG = number(ge=0)


def _f(default, rule, doc=""):
    return field(default=default, metadata={"rule": rule, "doc": doc})


@dataclass(frozen=True)
class SimulationConfig:
    dt: float = _f(0.05, _POS, "Euler step, s")
    duration: float = _f(100.0, _POS, "simulated time, s")
    seed: int = _f(0, number(ge=0, integer=True), "seed of every random draw")
    allow_unstable: bool = _f(False, boolean, "run even if gain*dt violates the stability bound")
    record_every: int = _f(1, number(ge=1, integer=True), "keep every k-th step in the trajectory")
    neighbor_search: str = _f("auto", one_of("auto", "dense", "tree"),
                              "agent-obstacle and agent-agent pairs: KD-tree or all distances (same results); "
                              "auto: the tree for large swarms")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


def _adjacency(field_name, value):
    from reformation.topology.resilience import validate_adjacency

    if not isinstance(value, (list, tuple, np.ndarray)):
        raise InputError(f"{field_name} must be a matrix of 0/1 rows; got {value!r}")
    if len(value) == 0:
        return ()                  # not given (formation.arcs may be); validate() checks the pair
    try:
        mat = validate_adjacency(np.asarray(value, dtype=float), field=field_name)
    except InputError:
        raise
    except (TypeError, ValueError):            # ragged rows, strings: NumPy's own errors
        raise InputError(f"{field_name} must be a matrix of 0/1 rows; got {value!r}") from None
    return tuple(tuple(int(x) for x in row) for row in mat)


def _arcs(field_name, value):
    pairs_msg = f"{field_name} must be a list of [receiver, sender] pairs; got {{}}"
    if not isinstance(value, (list, tuple, np.ndarray)):
        raise InputError(pairs_msg.format(repr(value)))
    if len(value) == 0:
        return ()
    try:
        raw = np.asarray(value)
        arr = raw.astype(float)
    except (TypeError, ValueError):            # ragged rows: NumPy's own errors
        raise InputError(pairs_msg.format(repr(value))) from None
    if arr.ndim != 2 or arr.shape[1] != 2 or raw.dtype.kind not in "iuf" or any(
            isinstance(x, (bool, np.bool_)) for row in value for x in row):
        raise InputError(pairs_msg.format(repr(value)))
    bad = (~np.isfinite(arr).all(axis=1) | (arr != np.round(arr)).any(axis=1) | (arr < 1).any(axis=1)
           | (arr > 2**53).any(axis=1))
    if bad.any():
        row = np.asarray(value, dtype=object)[np.flatnonzero(bad)[0]].tolist()
        raise InputError(f"{field_name} entries must be agent numbers >= 1 (numbered from 1) and at most 2^53; got {row}")
    arr = arr.astype(np.int64)
    loops = arr[:, 0] == arr[:, 1]
    if loops.any():
        raise InputError(f"{field_name} must have no self-loop [i, i]; got {arr[loops][0].tolist()}")
    key = arr[:, 0] * (int(arr.max()) + 1) + arr[:, 1]
    u, c = np.unique(key, return_counts=True)
    if (c > 1).any():
        dup = arr[np.flatnonzero(key == u[c > 1][0])[0]].tolist()
        raise InputError(f"{field_name} must list each arc once; got {dup} more than once")
    return tuple(map(tuple, arr.tolist()))


@dataclass(frozen=True)
class AgentsConfig:
    positions: tuple = _f((), points(), "initial positions [x, y], m")
    offsets: tuple = _f((), points(), "formation slots Delta_i relative to the leader, m")
    leader: int = _f(1, number(ge=1, integer=True), "leader, numbered from 1")
    collision_radius: float = _f(0.1, _NONNEG, "agent-agent distance counted as a collision, m")

    @property
    def count(self) -> int:
        return len(self.positions)

    @property
    def leader_index(self) -> int:
        return self.leader - 1


@dataclass(frozen=True)
class FormationConfig:
    gain: float = _f(1.0, _POS, "epsilon of eq. (2), 1/s")
    adjacency: tuple = _f((), _adjacency, "a_ij = 1: agent j sends to agent i")
    arcs: tuple = _f((), _arcs, "instead of adjacency, for large swarms: [i, j] = agent j sends to agent i, from 1")
    feedforward: bool = _f(False, boolean, "broadcast the leader's reference velocity to followers")

    @property
    def matrix(self) -> np.ndarray:
        """The adjacency as given (``formation.adjacency``). A formation given as ``arcs`` has
        no size of its own: use :meth:`matrix_for` or :meth:`Scenario.adjacency_matrix`."""
        if self.arcs and not self.adjacency:
            raise ValueError("formation is given as arcs; use Scenario.adjacency_matrix() or matrix_for(n)")
        return np.asarray(self.adjacency, dtype=np.int8)

    def matrix_for(self, n: int) -> np.ndarray:
        """The dense ``(n, n)`` adjacency, from ``adjacency`` or ``arcs``."""
        if self.adjacency:
            return self.matrix
        m = np.zeros((n, n), np.int8)
        a = self.arc_array()
        m[a[:, 0], a[:, 1]] = 1
        return m

    @property
    def field_name(self) -> str:
        """``formation.arcs`` or ``formation.adjacency``: where the graph was given."""
        return "formation.arcs" if self.arcs and not self.adjacency else "formation.adjacency"

    def arc_array(self) -> np.ndarray:
        """Arcs ``(E, 2)`` of ``(receiver, sender)``, 0-based, sorted row-major (as
        :func:`reformation.core.formation.arcs_from_adjacency` gives them)."""
        if self.adjacency:
            from reformation.core.formation import arcs_from_adjacency

            return arcs_from_adjacency(self.adjacency)
        a = np.asarray(self.arcs, dtype=np.intp).reshape(-1, 2) - 1
        return a[np.lexsort((a[:, 1], a[:, 0]))]


@dataclass(frozen=True)
class LeaderConfig:
    motion: str = _f("stationary", one_of("stationary", "constant_velocity", "waypoints"))
    velocity: tuple = _f((0.0, 0.0), vector2, "constant_velocity: m/s")
    start_time: float = _f(0.0, _NONNEG, "when the reference starts moving, s")
    goal: tuple | None = _f(None, optional(vector2), "constant_velocity: where it stops (on its ray)")
    waypoints: tuple | None = _f(None, optional(points()), "waypoints: after the start position")
    speed: float = _f(0.0, _NONNEG, "waypoints: m/s")
    tracking_gain: float = _f(1.0, _NONNEG, "k in u = v_ref + k (p_ref - p_leader), 1/s")


@dataclass(frozen=True)
class SensingConfig:
    detection_radius: float = _f(1.0, _POS, "R, m")
    sampling_period: float = _f(0.1, _POS, "t_s, a multiple of dt, s")
    mode: str = _f("estimate", one_of("estimate", "oracle"), "eq. (3) estimate, or true velocity")
    noise_std: float = _f(0.0, _NONNEG, "Gaussian noise on sampled positions, m")


@dataclass(frozen=True)
class AvoidanceConfig:
    law: str = "paper"
    params: dict = field(default_factory=dict)

    def build(self):
        return make_law(self.law, self.params)


@dataclass(frozen=True)
class TopologyConfig:
    comm_range: float = _f(3.0, _POS, "R_c of eq. (11), m")
    hysteresis: float = _f(0.0, _NONNEG, "restore only at or below R_c - h, m")
    dwell_time: float = _f(0.0, _NONNEG, "a link must stay restorable this long, s")
    trust: str = _f("whitelist", one_of("whitelist", "open"),
                    "whitelist: only arcs of A, eq. (11); open: any agent within R_c (insecure)")


@dataclass(frozen=True)
class ObstacleConfig:
    motion: str = _f("static", one_of("static", "linear", "circular", "waypoints"))
    position: tuple = _f((0.0, 0.0), vector2, "static, linear: position at t = 0 (waypoints: start)")
    velocity: tuple = _f((0.0, 0.0), vector2, "linear: m/s")
    center: tuple = _f((0.0, 0.0), vector2, "circular: centre, m")
    radius: float = _f(0.0, _NONNEG, "circular: radius of the path, m")
    angular_velocity: float = _f(1.0, number(), "circular: rad/s")
    phase: float = _f(0.0, number(), "circular: angle at t = 0, rad")
    waypoints: tuple | None = _f(None, optional(points()), "waypoints: after the start position")
    speed: float = _f(0.0, _NONNEG, "waypoints: m/s")
    loop: bool = _f(False, boolean, "waypoints: loop back to the start")
    start_time: float = _f(0.0, _NONNEG, "linear, waypoints: when it starts moving, s")
    collision_radius: float = _f(0.2, _NONNEG, "agent-obstacle distance counted as a collision, m")

    def track(self) -> dict:
        kind = {"static": "static", "linear": "linear", "circular": "circular", "waypoints": "polyline"}[self.motion]
        return {
            "kind": kind, "origin": self.position, "velocity": self.velocity, "center": self.center,
            "radius": self.radius, "omega": self.angular_velocity, "phase": self.phase,
            "waypoints": (self.position,) + tuple(self.waypoints or ()), "speed": self.speed,
            "loop": self.loop, "start_time": self.start_time,
        }


_PROB = number(ge=0, le=1)


@dataclass(frozen=True)
class FaultsConfig:
    """Communication and sensor faults, drawn from ``simulation.seed``."""

    loss_model: str = _f("none", one_of("none", "bernoulli", "gilbert_elliott"), "packet loss per arc per step")
    loss_probability: float = _f(0.0, _PROB, "bernoulli: P(lost)")
    good_to_bad: float = _f(0.0, _PROB, "gilbert_elliott: P(good -> bad) per step")
    bad_to_good: float = _f(1.0, _PROB, "gilbert_elliott: P(bad -> good) per step")
    loss_good: float = _f(0.0, _PROB, "gilbert_elliott: P(lost) in the good state")
    loss_bad: float = _f(1.0, _PROB, "gilbert_elliott: P(lost) in the bad state")
    on_loss: str = _f("drop", one_of("drop", "hold"), "a lost message drops the term, or holds the last received value")
    delay_steps: int = _f(0, number(ge=0, le=100_000, integer=True),
                          "messages arrive this many steps late (a history of that many steps is kept)")
    missed_sample_probability: float = _f(0.0, number(ge=0, lt=1), "P(a sensor sample is missed)")


@dataclass(frozen=True)
class FailureConfig:
    agent: int = _f(1, number(ge=1, integer=True), "agent, numbered from 1")
    time: float = _f(0.0, _NONNEG, "from this time on, s")
    mode: str = _f("stop_moving", one_of("stop_moving", "stop_transmitting"))


@dataclass(frozen=True)
class IntruderConfig(ObstacleConfig):
    """An agent outside A that broadcasts a forged formation reference ``p + forged_offset``."""

    forged_offset: tuple = _f((0.0, 0.0), vector2, "added to its true position in what it broadcasts, m")


@dataclass(frozen=True)
class MetricsConfig:
    settle_tolerance: float = _f(0.05, _POS, "formation first settled: max error below this, m")
    restore_tolerance: float = _f(0.01, _POS, "formation restored: final max error below this, m")


@dataclass(frozen=True)
class Scenario:
    name: str = "unnamed"
    description: str = ""
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    agents: AgentsConfig = field(default_factory=AgentsConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    leader: LeaderConfig = field(default_factory=LeaderConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    topology: TopologyConfig = field(default_factory=TopologyConfig)
    obstacles: tuple = ()
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    failures: tuple = ()
    intruders: tuple = ()

    def adjacency_matrix(self) -> np.ndarray:
        """The dense ``(N, N)`` adjacency (``a_ij = 1``: agent j sends to agent i)."""
        return self.formation.matrix_for(self.agents.count)

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level fields replaced, validated again."""
        return validate(dataclasses.replace(self, **changes))


_SECTIONS = {
    "simulation": SimulationConfig, "agents": AgentsConfig, "formation": FormationConfig,
    "leader": LeaderConfig, "sensing": SensingConfig, "topology": TopologyConfig,
    "metrics": MetricsConfig, "faults": FaultsConfig,
}
_LISTS = {"obstacles": ObstacleConfig, "failures": FailureConfig, "intruders": IntruderConfig}
_TOP_KEYS = ("name", "description", *_SECTIONS, "avoidance", *_LISTS)


def parse_scenario(raw: dict, *, source: str = "scenario") -> Scenario:
    """Validate a scenario mapping (as read from TOML) into a :class:`Scenario`."""
    if not isinstance(raw, dict):
        raise InputError(f"{source} must be a table; got {raw!r}")
    for key in raw:
        if key not in _TOP_KEYS:
            raise InputError(f"unknown key '{key}' in {source}{suggest(key, _TOP_KEYS)}")
    sections = {name: build(cls, raw.get(name), name) for name, cls in _SECTIONS.items()}
    av = raw.get("avoidance", {})
    if not isinstance(av, dict):
        raise InputError(f"avoidance must be a table; got {av!r}")
    av = dict(av)
    law_name = av.pop("law", "paper")
    if not isinstance(law_name, str):
        raise InputError(f"avoidance.law must be a string; got {law_name!r}")
    law = make_law(law_name, av)                  # unknown name -> suggestion; validates parameters
    if dataclasses.is_dataclass(law):             # keep every parameter, defaults resolved
        av = {f.name: _plain(getattr(law, f.name)) for f in dataclasses.fields(law)}
    lists = {}
    for key, cls in _LISTS.items():
        items = raw.get(key, [])
        if not isinstance(items, list):
            raise InputError(f"{key} must be an array of tables ([[{key}]]); got {items!r}")
        lists[key] = tuple(build(cls, o, f"{key}[{k}]") for k, o in enumerate(items))
    name = text("name", raw.get("name", "unnamed"))
    description = text("description", raw.get("description", ""))
    scenario = Scenario(name=name, description=description, avoidance=AvoidanceConfig(law_name, av),
                        **lists, **sections)
    return validate(scenario)


def validate(s: Scenario) -> Scenario:
    """Field rules again (for objects built in Python) and every cross-field constraint."""
    for name in _SECTIONS:
        check(getattr(s, name), name)
    for key in _LISTS:
        for k, o in enumerate(getattr(s, key)):
            check(o, f"{key}[{k}]")
    law = s.avoidance.build()
    n = s.agents.count
    if n == 0:
        raise InputError("agents.positions must list at least one agent; got []")
    if len(s.agents.offsets) != n:
        raise InputError(f"agents.offsets must have one [x, y] per agent ({n}); got {len(s.agents.offsets)}")
    if not 1 <= s.agents.leader <= n:
        raise InputError(f"agents.leader must be between 1 and {n}; got {s.agents.leader}")
    if s.formation.adjacency and s.formation.arcs:
        raise InputError("formation must give either adjacency or arcs, not both; got both "
                         "(set the other to [] when overriding)")
    if s.formation.arcs:
        top = int(np.asarray(s.formation.arcs).max())
        if top > n:
            raise InputError(f"formation.arcs entries must be agent numbers between 1 and {n}; got {top}")
    else:
        A = s.formation.matrix
        if A.shape != (n, n):
            raise InputError(f"formation.adjacency must be {n} x {n} (one row per agent); got shape {A.shape}")
    ratio = s.sensing.sampling_period / s.simulation.dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise InputError(
            f"sensing.sampling_period must be a positive multiple of simulation.dt ({s.simulation.dt}); "
            f"got {s.sensing.sampling_period}")
    r = getattr(law, "protection_radius", None)
    if r is not None and r >= s.sensing.detection_radius:
        raise InputError(
            f"avoidance.protection_radius must be < sensing.detection_radius ({s.sensing.detection_radius}); got {r}")
    if s.topology.hysteresis >= s.topology.comm_range:
        raise InputError(
            f"topology.hysteresis must be < topology.comm_range ({s.topology.comm_range}); got {s.topology.hysteresis}")
    if s.simulation.steps < 1:
        raise InputError(f"simulation.duration must be at least one step dt; got {s.simulation.duration}")
    _check_leader(s)
    for key in ("obstacles", "intruders"):
        for k, o in enumerate(getattr(s, key)):
            if o.motion == "waypoints" and not o.waypoints:
                raise InputError(f"{key}[{k}].waypoints must list at least one point for motion 'waypoints'; got {o.waypoints!r}")
            if o.motion == "waypoints" and o.speed <= 0:
                raise InputError(f"{key}[{k}].speed must be > 0 for motion 'waypoints'; got {o.speed}")
    if s.faults.delay_steps > s.simulation.steps:
        raise InputError(f"faults.delay_steps must be <= the number of steps ({s.simulation.steps}); "
                         f"got {s.faults.delay_steps}")
    for k, f in enumerate(s.failures):
        if f.agent > n:
            raise InputError(f"failures[{k}].agent must be between 1 and {n}; got {f.agent}")
    _check_stability(s)
    return s


def _check_leader(s: Scenario) -> None:
    ld = s.leader
    if ld.motion == "waypoints":
        if not ld.waypoints:
            raise InputError(f"leader.waypoints must list at least one point for motion 'waypoints'; got {ld.waypoints!r}")
        if ld.speed <= 0:
            raise InputError(f"leader.speed must be > 0 for motion 'waypoints'; got {ld.speed}")
    if ld.motion == "constant_velocity" and ld.goal is not None:
        v = np.asarray(ld.velocity)
        if not np.any(v):
            raise InputError("leader.velocity must be nonzero when leader.goal is set; got (0.0, 0.0)")
        start = np.asarray(s.agents.positions[s.agents.leader_index])
        d = np.asarray(ld.goal) - start
        cross = abs(d[0] * v[1] - d[1] * v[0]) / np.linalg.norm(v)
        if cross > 1e-6 * max(1.0, np.linalg.norm(d)) or d @ v < 0:
            raise InputError(
                f"leader.goal must lie on the ray from the leader's start {tuple(start.tolist())} along "
                f"leader.velocity {ld.velocity}; got {ld.goal}")
    if ld.tracking_gain * s.simulation.dt >= 2 and not s.simulation.allow_unstable:
        raise InputError(
            f"leader.tracking_gain * simulation.dt must be < 2 for a stable Euler step; got "
            f"{ld.tracking_gain} * {s.simulation.dt} (set simulation.allow_unstable = true to run it anyway)")


# Above this many agents the dense checks (reachability through networkx, the exact spectral
# bound through a dense eigenvalue solve) give way to sparse ones.
DENSE_CHECK_MAX_AGENTS = 1000


def _check_stability(s: Scenario) -> None:
    if s.agents.count > DENSE_CHECK_MAX_AGENTS:
        return _check_stability_sparse(s)
    from reformation.topology.resilience import min_arc_cut, reaches_all, step_bound_spectral

    A, root = s.adjacency_matrix(), s.agents.leader_index
    if not reaches_all(A, root):
        missing = [a + 1 for a in min_arc_cut(A, root).cut_off]
        raise InputError(
            f"{s.formation.field_name} must let the leader (agent {root + 1}) reach every agent along arcs of A; "
            f"got no path to agents {missing}")
    h = s.formation.gain * s.simulation.dt
    bound = step_bound_spectral(A, s.agents.leader_index)
    if not h < bound and not s.simulation.allow_unstable:
        raise InputError(
            f"formation.gain * simulation.dt must be < {bound:.6g} (exact spectral bound of the grounded "
            f"Laplacian of A) for a stable Euler step; got {s.formation.gain} * {s.simulation.dt} = {h:.6g} "
            f"(set simulation.allow_unstable = true to run it anyway)")


def _check_stability_sparse(s: Scenario) -> None:
    """The checks of :func:`_check_stability` for a large swarm, on the arc list: reachability
    by breadth-first search, and Gershgorin's sufficient step bound ``gain * dt < 1 / d_max``
    (``d_max`` the largest in-degree). Every eigenvalue of the Laplacian lies in a disc of
    centre and radius ``d_i``, which ``1 - h lambda`` maps inside the unit disc, touching it only
    at ``lambda = 0`` when ``h d_i < 1``; the exact bound can be larger."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order

    n, root = s.agents.count, s.agents.leader_index
    arcs = s.formation.arc_array()
    g = coo_matrix((np.ones(len(arcs)), (arcs[:, 1], arcs[:, 0])), shape=(n, n)).tocsr()   # sender -> receiver
    reached = np.zeros(n, bool)
    reached[breadth_first_order(g, root, directed=True, return_predecessors=False)] = True
    if not reached.all():
        missing = (np.flatnonzero(~reached)[:10] + 1).tolist()
        raise InputError(
            f"{s.formation.field_name} must let the leader (agent {root + 1}) reach every agent along arcs of A; "
            f"got no path to {int((~reached).sum())} agents, first {missing}")
    h = s.formation.gain * s.simulation.dt
    d_max = int(np.bincount(arcs[:, 0], minlength=n).max()) if len(arcs) else 0
    if d_max and not h * d_max < 1 and not s.simulation.allow_unstable:
        raise InputError(
            f"formation.gain * simulation.dt must be < {1 / d_max:.6g} (Gershgorin bound 1 / max in-degree, "
            f"used above {DENSE_CHECK_MAX_AGENTS} agents) for a stable Euler step; got {s.formation.gain} * "
            f"{s.simulation.dt} = {h:.6g} (set simulation.allow_unstable = true to run it anyway)")


# --- files ---------------------------------------------------------------------------


def builtin_names() -> list[str]:
    folder = resources.files("reformation.config") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read_raw(source: str | Path) -> tuple[dict, str]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise InputError(f"scenario file {str(path)!r} does not exist")
        data = path.read_bytes()
        label = str(path)
    else:
        names = builtin_names()
        if str(source) not in names:
            raise InputError(f"unknown scenario '{source}'{suggest(str(source), names)} "
                             f"(built-in: {', '.join(names)}; or give a .toml path)")
        data = (resources.files("reformation.config") / "scenarios" / f"{source}.toml").read_bytes()
        label = str(source)
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{label} is not valid TOML: {exc}") from None
    return raw, label


def load_scenario(source: str | Path, overrides: dict | None = None, *, law: str | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, and apply ``overrides``.

    ``overrides`` maps dotted keys to values, e.g. ``{"avoidance.law": "corrected",
    "obstacles.0.velocity": [-0.2, -0.1]}``. ``law`` switches the avoidance law first,
    keeping the parameters the new law accepts (``--law`` on the command line); an
    ``avoidance.law`` override does the same.
    """
    raw, label = _read_raw(source)
    return parse_scenario(_override(raw, overrides, law), source=label)


def _override(raw: dict, overrides: dict | None, law: str | None) -> dict:
    """Switch the law (``law`` or an ``avoidance.law`` override), then set the other keys."""
    overrides = dict(overrides or {})
    law = overrides.pop("avoidance.law", law)
    if law is not None:
        raw = dict(raw)
        raw["avoidance"] = switch_law(raw.get("avoidance", {}), law)
    return apply_overrides(raw, overrides) if overrides else raw


def parse_assignments(items: list[str]) -> dict:
    """``["KEY=VALUE", ...]`` (``--set`` on the command line) as overrides; a value is read as
    TOML, a bare word as a string."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set must be KEY=VALUE (e.g. topology.comm_range=2.5); got {item!r}")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value          # a bare word: a string
    return out


def apply_overrides(raw: dict, overrides: dict) -> dict:
    """Set dotted keys in a copy of a raw scenario mapping (list items by index)."""
    raw = copy.deepcopy(raw)
    for key, value in overrides.items():
        parts = key.split(".")
        if not all(parts):
            raise InputError(f"override key must be dotted names like 'topology.comm_range'; got {key!r}")
        node = raw
        for depth, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                node = node[_list_index(node, part, parts[: depth + 1])]
            else:
                node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):
                raise InputError(f"override key {key!r}: {'.'.join(parts[: depth + 1])} is not a table")
        last = parts[-1]
        if isinstance(node, list):
            node[_list_index(node, last, parts)] = value
        else:
            node[last] = value
    return raw


def _list_index(node: list, part: str, parts: list) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise InputError(f"override key {'.'.join(parts)!r} must index an existing item (0 to {len(node) - 1}); got {part!r}")
    return int(part)


def with_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """A copy of ``scenario`` with dotted-key overrides, validated again."""
    return parse_scenario(_override(scenario_to_dict(scenario), overrides, None), source=scenario.name)


def scenario_to_dict(s: Scenario) -> dict:
    """The resolved scenario as a plain mapping (``None`` fields left out), TOML-ready."""
    def table(obj):
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            out[f.name] = _plain(v)
        return out

    raw = {"name": s.name, "description": s.description}
    for name in _SECTIONS:
        raw[name] = table(getattr(s, name))
    law = s.avoidance.build()
    params = {f.name: _plain(getattr(law, f.name)) for f in dataclasses.fields(law)} if dataclasses.is_dataclass(law) else {}
    raw["avoidance"] = {"law": s.avoidance.law, **params}
    for key in _LISTS:
        if getattr(s, key):
            raw[key] = [table(o) for o in getattr(s, key)]
    return raw


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def dumps(s: Scenario) -> str:
    import tomli_w

    return tomli_w.dumps(scenario_to_dict(s))
