"""Scenario files -> validated parameters. The only module that parses files.

A scenario is a TOML file with the tables ``[simulation]``, ``[agents]``,
``[formation]``, ``[leader]``, ``[sensing]``, ``[avoidance]``, ``[topology]``,
``[metrics]`` and an array of tables ``[[obstacles]]``. Agents are numbered from 1 in
files (``agents.leader``), as in the paper; the adjacency follows the paper's
convention, ``a_ij = 1`` when agent j sends to agent i. Every key is checked: an
unknown key names the nearest valid one, a bad value names the field, the constraint
and the value. Built-in scenarios ship in ``reformation/config/scenarios``. Every key,
with its type, default, unit, constraint and equation, is in ``docs/scenario.md``,
generated from the fields' metadata by :mod:`reformation.config.schema`.

The leader, the obstacles and the intruders move by a ``motion``; each field of theirs
belongs to some motions (metadata ``motions``) and some are needed by a motion
(``required_for``): a field of another motion is refused, from a file if it is given, from
Python if it differs from its default, and a needed one must be given. ``static`` and
``stationary`` name the same motion in both tables (the resolved file writes ``static``
for obstacles, ``stationary`` for the leader). ``topology.comm_range`` must reach the
longest arc of A in the desired formation (the offsets), or that arc could never hold.

What is checked here is fields and how they fit together; no algorithm runs and none is
imported. The avoidance law and the dynamics model are looked up by name in the
registries of :mod:`reformation.config.registry` (the law's parameters are validated as
the file loads, the law class loaded by name on first use); the checks on the formation
graph (the leader reaches every agent, the gain * dt step bound) are
:func:`reformation.topology.checks.check_formation`, run by
:func:`reformation.sim.model.build_model`.

Arrays (``agents.positions``, ``agents.offsets``, ``agents.headings``,
``formation.adjacency``, ``formation.arcs``) are held as read-only NumPy arrays, checked
vectorised; the dataclasses holding them compare arrays by value.
:func:`scenario_to_dict` gives plain lists again (TOML-ready).
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import re
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS  # re-exported: older code imports it from here
from reformation.config.registry import DYNAMICS, LAWS, law_class, make_law, switch_law
from reformation.config.validation import (
    InputError,
    is_number,
    boolean,
    build,
    check,
    described,
    float_array,
    is_held,
    number,
    one_of,
    optional,
    point_array,
    points,
    readonly,
    suggest,
    text,
    validate_adjacency,
    vector2,
)

__all__ = [
    "Scenario", "SimulationConfig", "AgentsConfig", "FormationConfig", "LeaderConfig",
    "SensingConfig", "AvoidanceConfig", "TopologyConfig", "ObstacleConfig", "MetricsConfig", "WallConfig",
    "builtin_names", "load_scenario", "parse_scenario", "scenario_to_dict", "dumps",
    "apply_overrides", "with_overrides", "parse_assignments", "validate", "PRESETS", "DENSE_CHECK_MAX_AGENTS",
]

_POS = number(gt=0)
_NONNEG = number(ge=0)


def _meta(rule, doc, unit, eq, motions, required_for, constraint=None, **more) -> dict:
    meta = {"rule": rule, "doc": doc, **more}
    for key, value in (("unit", unit), ("eq", eq), ("motions", motions), ("required_for", required_for),
                       ("constraint", constraint)):
        if value is not None:
            meta[key] = value
    return meta


def _f(default, rule, doc="", *, unit=None, eq=None, motions=None, required_for=None, constraint=None):
    """A field with its rule and documentation. ``unit`` (``"m"``, ``"1/s"``; ``""``: none),
    ``eq`` (the paper's equation, ``"(2)"``) and ``constraint`` (where a cross-field check
    says more than the rule) go to the scenario reference (:mod:`reformation.config.schema`);
    ``motions``: the motions the field belongs to (a field of another motion is refused);
    ``required_for``: the motions that need it given."""
    return field(default=default, metadata=_meta(rule, doc, unit, eq, motions, required_for, constraint))


def _fa(empty_shape, dtype, rule, doc="", *, unit=None, eq=None, required=False, constraint=None):
    """An array field: a read-only ndarray, by default empty of shape ``empty_shape``
    (``required``: a scenario must give it, as agents.positions)."""
    more = {"default_text": "required"} if required else {}
    return field(default_factory=lambda: readonly(np.zeros(empty_shape, dtype)),
                 metadata=_meta(rule, doc, unit, eq, None, None, constraint, array=True, **more))


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and bool(np.array_equal(a, b)))
    return a == b


class _ArrayFields:
    """``==`` and ``hash`` for a frozen dataclass with ndarray fields (declare it with
    ``eq=False``): arrays compare by shape and values (:func:`numpy.array_equal`) and hash
    by shape; every other field as usual. An array field given as a list, a tuple or an
    array of the caller's is validated by its rule and stored as a read-only copy
    (:meth:`_hold_arrays`); being immutable, ``copy`` and ``deepcopy`` give the object itself."""

    def __eq__(self, other):
        if other.__class__ is not self.__class__:
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in dataclasses.fields(self) if f.compare)

    def __hash__(self):
        return hash(tuple(v.shape if isinstance(v, np.ndarray) else v
                          for v in (getattr(self, f.name) for f in dataclasses.fields(self) if f.compare)))

    def __copy__(self):
        return self                      # immutable (frozen, read-only arrays): a copy is itself

    def __deepcopy__(self, memo):
        return self

    def __setstate__(self, state):
        for v in state.values():         # unpickled arrays come back writable
            if isinstance(v, np.ndarray):
                readonly(v)
        self.__dict__.update(state)

    def _hold_arrays(self, section: str) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if (f.metadata.get("array") or (v is not None and f.metadata.get("optional_array"))) and not is_held(v):
                object.__setattr__(self, f.name, f.metadata["rule"](f"{section}.{f.name}", v))


@dataclass(frozen=True)
class SimulationConfig:
    dt: float = _f(0.05, _POS, "Euler step of p' = u, s", eq="(1)")
    duration: float = _f(100.0, _POS, "simulated time, s", constraint="> 0, at least one step dt")
    seed: int = _f(0, number(ge=0, integer=True), "seed of every random draw (sensing noise, faults)")
    allow_unstable: bool = _f(False, boolean, "run even if formation.gain * dt or leader.tracking_gain * dt "
                                              "violates the stability bound of the Euler step", eq="(1)")
    record_every: int = _f(1, number(ge=1, integer=True),
                           "keep every k-th step in the trajectory (metrics see every step)")
    neighbor_search: str = _f("auto", one_of("auto", "dense", "tree"),
                              "agent-obstacle and agent-agent pairs: KD-tree or all distances (same results); "
                              "auto: the tree for large swarms")
    backend: str = _f("auto", one_of("auto", "numpy", "compiled"),
                      "engine: numpy (the reference), compiled (numba; batched small formations, the features "
                      "docs/performance.md lists), auto: compiled where it applies", unit="")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


@described("[[0 or 1, ...], ...]", "N x N, entries 0 or 1, zero diagonal")
def _adjacency(field_name, value):
    if not isinstance(value, (list, tuple, np.ndarray)) or (isinstance(value, np.ndarray) and value.ndim == 0):
        raise InputError(f"{field_name} must be a matrix of 0/1 rows; got {value!r}")
    if len(value) == 0:
        return readonly(np.zeros((0, 0), np.int8))   # not given (formation.arcs may be); validate() checks the pair
    try:
        mat = validate_adjacency(np.asarray(value, dtype=float), field=field_name)
    except InputError:
        raise
    except (TypeError, ValueError):            # ragged rows, strings: NumPy's own errors
        raise InputError(f"{field_name} must be a matrix of 0/1 rows; got {value!r}") from None
    return readonly(mat)


def _has_bool(value) -> bool:
    """Whether a list of rows holds a bool (NumPy would read ``True`` as 1): one pass in C."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind == "b"
    kinds = set(map(type, itertools.chain.from_iterable(value)))
    return bool in kinds or np.bool_ in kinds


@described("[[i, j], ...]", "agent numbers from 1, no self-loop [i, i], each arc once")
def _arcs(field_name, value):
    pairs_msg = f"{field_name} must be a list of [receiver, sender] pairs; got {{}}"
    if not isinstance(value, (list, tuple, np.ndarray)) or (isinstance(value, np.ndarray) and value.ndim == 0):
        raise InputError(pairs_msg.format(repr(value)))
    if len(value) == 0:
        return readonly(np.zeros((0, 2), np.int64))
    def shown():                                # as the messages show it: an array as its nested list
        return value.tolist() if isinstance(value, np.ndarray) else value

    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iu":
            raw.astype(float)                   # strings that are no numbers: NumPy's own error
    except (TypeError, ValueError):            # ragged rows: NumPy's own errors
        raise InputError(pairs_msg.format(repr(shown()))) from None
    if raw.ndim != 2 or raw.shape[1] != 2 or raw.dtype.kind not in "iuf" or _has_bool(value):
        raise InputError(pairs_msg.format(repr(shown())))
    if raw.dtype.kind == "f":
        bad = (~np.isfinite(raw).all(axis=1) | (raw != np.round(raw)).any(axis=1) | (raw < 1).any(axis=1)
               | (raw > 2**53).any(axis=1))
    else:
        bad = (raw < 1).any(axis=1) | (raw > 2**53).any(axis=1)
    if bad.any():
        row = np.asarray(shown(), dtype=object)[np.flatnonzero(bad)[0]].tolist()
        raise InputError(f"{field_name} entries must be agent numbers >= 1 (numbered from 1) and at most 2^53; got {row}")
    arr = raw.astype(np.int64)                  # a copy, also of an int64 array
    loops = arr[:, 0] == arr[:, 1]
    if loops.any():
        raise InputError(f"{field_name} must have no self-loop [i, i]; got {arr[loops][0].tolist()}")
    key = arr[:, 0] * (int(arr.max()) + 1) + arr[:, 1]
    if len(key) > 1 and not (key[1:] > key[:-1]).all():     # sorted and distinct: nothing to look for
        sk = np.sort(key)
        same = sk[1:] == sk[:-1]
        if same.any():
            dup = arr[np.flatnonzero(key == sk[1:][same][0])[0]].tolist()
            raise InputError(f"{field_name} must list each arc once; got {dup} more than once")
    return readonly(arr)


@described("[integer, ...]", "agent numbers from 1, each once")
def _agent_numbers(field_name, value):
    """A list of agent numbers (from 1), each once; held as a read-only int64 array, 1-based."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise InputError(f"{field_name} must be a list of agent numbers (from 1); got {value!r}")
    bad = [v for v in value if v < 1]
    if bad:
        raise InputError(f"{field_name} entries must be agent numbers >= 1 (numbered from 1); got {bad[0]}")
    if len(set(value)) != len(value):
        dup = next(v for v in value if value.count(v) > 1)
        raise InputError(f"{field_name} must list each agent once; got {dup} more than once")
    return readonly(np.asarray(sorted(value), np.int64).reshape(-1))


def _leaders(field_name, value):
    """One leader (an agent number from 1), or a list of leaders, each once: several
    formations, one per leader (docs/scenario.md, "Several formations"). A list of one is that
    leader; held as an int, or a tuple of ints in the order given (that of the ``[[leader]]``
    tables)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        if not value or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            raise InputError(f"{field_name} must be an agent number (from 1) or a non-empty list of them; "
                             f"got {value!r}")
        bad = [v for v in value if v < 1]
        if bad:
            raise InputError(f"{field_name} entries must be agent numbers >= 1 (numbered from 1); got {bad[0]}")
        if len(set(value)) != len(value):
            dup = next(v for v in value if list(value).count(v) > 1)
            raise InputError(f"{field_name} must list each leader once; got {dup} more than once")
        return int(value[0]) if len(value) == 1 else tuple(int(v) for v in value)
    return number(ge=1, integer=True)(field_name, value)


_leaders.kind, _leaders.constraint = "integer or list of integers", (
    ">= 1, <= the number of agents; a list: several formations, each leader once")


#: Named sets of [agents] fields; the fields a file gives override its preset's.
#: gritsbot: Robotarium's GRITSbot (rps/robotarium_abc.py): max linear velocity 0.2 m/s, max
#: angular velocity 2 (r / d) (0.2 / r) = 3.636 rad/s with wheel radius r = 0.016 m and
#: diameter d = 0.11 m, and create_si_to_uni_mapping's projection distance 0.05 m (the same
#: numbers as reformation.dynamics.unicycle.GRITSBOT).
PRESETS = {
    "gritsbot": {"max_speed": 0.2, "max_turn_rate": 2 * (0.016 / 0.11) * (0.2 / 0.016), "projection_distance": 0.05},
}

#: The [agents] fields that are parameters of a dynamics model, with the defaults they take
#: when neither the file nor its preset gives them; a model reads those of its own.
DYNAMICS_FIELD_DEFAULTS = _DYNAMICS_DEFAULTS = {"projection_distance": 0.05, "max_speed": None, "max_turn_rate": None,
                      "max_acceleration": None, "velocity_gain": 5.0}


def _dynamics_name(field_name, value):
    return DYNAMICS.check_name(value, field_name)


_dynamics_name.kind, _dynamics_name.registry = "string", DYNAMICS     # the reference lists its names


@dataclass(frozen=True, eq=False)
class AgentsConfig(_ArrayFields):
    positions: np.ndarray = _fa((0, 2), float, point_array(), "initial positions [x, y], one per agent, m",
                                eq="(1)", required=True)
    offsets: np.ndarray = _fa((0, 2), float, point_array(), "formation slots Delta_i relative to the leader "
                              "(p_i* = p_leader + Delta_i; the leader's is [0, 0]), m", eq="(2)",
                              required=True, constraint="one [x, y] per agent (as positions), finite")
    leader: int | tuple = _f(1, _leaders, "leader, numbered from 1; a list of leaders: one formation per "
                             "leader, each with its own [[leader]] table (docs/scenario.md, Several formations)",
                             constraint=">= 1, <= the number of agents; a list: each leader once, one [[leader]] "
                                        "table each")
    collision_radius: float = _f(0.1, _NONNEG, "agent-agent distance counted as a collision, and ORCA's agent "
                                                "radius unless avoidance.radius is given, m")
    dynamics: str = _f("single_integrator", _dynamics_name,
                       "robot model, a name of reformation.config.registry.DYNAMICS: single_integrator "
                       "(p' = u), unicycle, double_integrator")
    headings: np.ndarray | None = field(default=None, metadata={
        "rule": optional(float_array), "optional_array": True,
        "doc": "initial heading theta per agent (only the unicycle uses them); absent: 0 rad for every agent",
        "unit": "rad", "constraint": "one angle per agent, finite"})
    projection_distance: float = _f(None, _POS, "unicycle: the controlled point is this far ahead of the axle "
                                                "(default 0.05, or the preset's)", unit="m")
    max_speed: float | None = _f(None, optional(_POS), "unicycle, double integrator: |v| limit "
                                                       "(absent: no limit, or the preset's)", unit="m/s")
    max_turn_rate: float | None = _f(None, optional(_POS), "unicycle: |omega| limit (absent: no limit, "
                                                           "or the preset's)", unit="rad/s")
    max_acceleration: float | None = _f(None, optional(_POS), "double integrator: |a| limit "
                                                              "(absent: no limit)", unit="m/s^2")
    velocity_gain: float = _f(None, _POS, "double integrator: k in a = sat(k (u - v), max_acceleration) "
                                          "(default 5.0)", unit="1/s")
    preset: str | None = _f(None, optional(one_of(*PRESETS)),
                            "named set of dynamics fields; gritsbot: Robotarium's GRITSbot, max_speed 0.2 m/s, "
                            "max_turn_rate 3.636 rad/s, projection_distance 0.05 m; the fields given override it",
                            unit="")

    non_reactive: np.ndarray = _fa((0,), np.int64, _agent_numbers,
                                   "agents that do not avoid: they keep their nominal velocity (no push), and ORCA "
                                   "takes all of the responsibility toward them (non-reciprocal), as toward an "
                                   "agent that has stopped moving (failures)", unit="",
                                   constraint="agent numbers from 1, each once, <= the number of agents")

    def __post_init__(self):
        self._hold_arrays("agents")
        if isinstance(self.leader, (list, np.ndarray)):       # from Python: held as an int or a tuple
            object.__setattr__(self, "leader", _leaders("agents.leader", self.leader))
        preset = PRESETS.get(self.preset, {}) if isinstance(self.preset, str) else {}
        for name, default in _DYNAMICS_DEFAULTS.items():       # not given: the preset's, else the default
            if getattr(self, name) is None:
                object.__setattr__(self, name, preset.get(name, default))

    @property
    def count(self) -> int:
        return len(self.positions)

    @property
    def leader_index(self) -> int:
        """The leader, 0-based; with several leaders, the first."""
        return self.leaders[0] - 1

    @property
    def leaders(self) -> tuple[int, ...]:
        """Every leader, numbered from 1, in the order given (one for a single formation)."""
        return self.leader if isinstance(self.leader, tuple) else (self.leader,)

    @property
    def leader_indices(self) -> tuple[int, ...]:
        """Every leader, 0-based."""
        return tuple(v - 1 for v in self.leaders)


@dataclass(frozen=True, eq=False)
class FormationConfig(_ArrayFields):
    gain: float = _f(1.0, _POS, "epsilon of eq. (2), 1/s", eq="(2)")
    adjacency: np.ndarray = _fa((0, 0), np.int8, _adjacency, "A: a_ij = 1 when agent j sends to agent i "
                                "(give this or arcs)", eq="(2), (11)")
    arcs: np.ndarray = _fa((0, 2), np.int64, _arcs,
                           "instead of adjacency, for large swarms: [i, j] = agent j sends to agent i, "
                           "numbered from 1", eq="(2), (11)")
    feedforward: bool = _f(False, boolean, "broadcast the leader's reference velocity to the followers, which "
                                           "add it to eq. (2) (no lag behind a moving leader)", eq="(10)")

    def __post_init__(self):
        self._hold_arrays("formation")

    @property
    def matrix(self) -> np.ndarray:
        """The adjacency as given (``formation.adjacency``), a fresh ``int8`` array. A formation
        given as ``arcs`` has no size of its own: use :meth:`matrix_for` or
        :meth:`Scenario.adjacency_matrix`."""
        if self.arcs.size and not self.adjacency.size:
            raise ValueError("formation is given as arcs; use Scenario.adjacency_matrix() or matrix_for(n)")
        return np.array(self.adjacency, dtype=np.int8)

    def matrix_for(self, n: int) -> np.ndarray:
        """The dense ``(n, n)`` adjacency, from ``adjacency`` or ``arcs``."""
        if self.adjacency.size:
            return self.matrix
        m = np.zeros((n, n), np.int8)
        a = self._sorted_arcs
        m[a[:, 0], a[:, 1]] = 1
        return m

    @property
    def field_name(self) -> str:
        """``formation.arcs`` or ``formation.adjacency``: where the graph was given."""
        return "formation.arcs" if self.arcs.size and not self.adjacency.size else "formation.adjacency"

    def arc_array(self) -> np.ndarray:
        """Arcs ``(E, 2)`` of ``(receiver, sender)``, 0-based, sorted row-major (as
        :func:`reformation.core.formation.arcs_from_adjacency` gives them); a fresh array."""
        return self._sorted_arcs.copy()

    @cached_property
    def _sorted_arcs(self) -> np.ndarray:
        """:meth:`arc_array`, computed once (the formation is immutable), read-only."""
        if self.adjacency.size:
            from reformation.core.formation import arcs_from_adjacency

            return readonly(arcs_from_adjacency(self.adjacency))
        a = np.asarray(self.arcs, dtype=np.intp).reshape(-1, 2) - 1
        if len(a) > 1:
            key = a[:, 0] * (int(a.max()) + 1) + a[:, 1]      # distinct (validated): any sort gives one order
            if not (key[1:] > key[:-1]).all():
                a = a[np.argsort(key)]
        return readonly(a)


_LEADER_MOTION = one_of("stationary", "constant_velocity", "waypoints", aliases={"static": "stationary"})


@dataclass(frozen=True)
class LeaderConfig:
    """The leader's reference p_ref(t), from its start position (``agents.positions``)."""

    motion: str = _f("stationary", _LEADER_MOTION,
                     "stationary (or static): stays at its start; constant_velocity: from start_time at "
                     "velocity, stopping at goal if given; waypoints: from start_time along the waypoints at "
                     "speed", unit="", eq="(10)")
    velocity: tuple | None = _f(None, optional(vector2), "reference velocity; [0, 0] is allowed and stands "
                                "still", unit="m/s", eq="(10)", motions=("constant_velocity",),
                                required_for=("constant_velocity",))
    start_time: float = _f(0.0, _NONNEG, "when the reference starts moving, s", eq="(10)",
                           motions=("constant_velocity", "waypoints"))
    goal: tuple | None = _f(None, optional(vector2), "where it stops, on the ray from the start along velocity "
                            "(absent: it never stops)", unit="m", eq="(10)", motions=("constant_velocity",))
    waypoints: tuple | None = _f(None, optional(points()), "the points visited after the start position", unit="m",
                                 eq="(10)", motions=("waypoints",), required_for=("waypoints",))
    speed: float = _f(0.0, _NONNEG, "speed along the waypoints, m/s", eq="(10)", motions=("waypoints",),
                      required_for=("waypoints",), constraint="> 0")
    tracking_gain: float = _f(1.0, _NONNEG, "k in u = v_ref + k (p_ref - p_leader), 1/s", eq="(10)")

    def __post_init__(self):
        _canonical_motion(self, _LEADER_MOTION)


@dataclass(frozen=True)
class SensingConfig:
    detection_radius: float = _f(1.0, _POS, "R: an obstacle is detected within this distance, m",
                                 eq="(3), Algorithm 1", constraint="> 0, > avoidance.protection_radius")
    sampling_period: float = _f(0.1, _POS, "t_s between position samples, s", eq="(3)",
                                constraint="> 0, a whole multiple of simulation.dt")
    mode: str = _f("estimate", one_of("estimate", "oracle"),
                   "estimate: the velocity of eq. (3) from two samples; oracle: the true position and velocity",
                   unit="", eq="(3)")
    noise_std: float = _f(0.0, _NONNEG, "standard deviation of Gaussian noise on sampled positions, m", eq="(3)")


@dataclass(frozen=True)
class AvoidanceConfig:
    """The avoidance law: its registered name and the law itself, a frozen dataclass of its
    parameters (built and validated once, by :func:`~reformation.config.registry.make_law`).

    ``instance`` may also be given as ``None`` (the law's defaults) or as a parameter table
    (a ``dict``); either is built into the law on construction.
    """

    law: str = "paper"
    instance: object = None

    def __post_init__(self):
        if self.instance is None or isinstance(self.instance, dict):
            object.__setattr__(self, "instance", make_law(self.law, self.instance))

    def build(self):
        """The law (immutable: the same object every time, nothing rebuilt)."""
        return self.instance

    @property
    def params(self) -> dict:
        """Every parameter of the law, resolved, as plain values (tuples as lists): what
        ``[avoidance]`` of the resolved scenario file holds besides ``law``. A new dict."""
        inst = self.instance
        if not dataclasses.is_dataclass(inst):
            return {}
        return {f.name: _plain(getattr(inst, f.name)) for f in dataclasses.fields(inst)}


@dataclass(frozen=True)
class TopologyConfig:
    comm_range: float = _f(3.0, _POS, "R_c of eq. (11): an arc of A is up while its agents are at most this far "
                           "apart, m", eq="(11)", constraint="> 0, and at least the longest arc of A in the desired "
                           "formation (the distance of its agents' offsets)")
    hysteresis: float = _f(0.0, _NONNEG, "a broken link is restored only at or below R_c - h, m",
                           eq="(11)", constraint=">= 0, < comm_range")
    dwell_time: float = _f(0.0, _NONNEG, "a broken link must stay restorable this long before it is restored, s",
                           eq="(11)")
    trust: str = _f("whitelist", one_of("whitelist", "open"),
                    "whitelist: only arcs of A, eq. (11); open: any agent within R_c (insecure)", unit="", eq="(11)")


_OBSTACLE_MOTION = one_of("static", "linear", "circular", "waypoints", "patrol", "loop", "profile", "random_walk",
                          aliases={"stationary": "static"})
_MOVING_MOTIONS = ("linear", "circular", "waypoints", "patrol", "loop", "profile", "random_walk")
_PATH_MOTIONS = ("waypoints", "patrol", "loop")


def _canonical_motion(obj, rule) -> None:
    """``motion`` given as an alias (``stationary`` for ``static``): the canonical word."""
    if isinstance(obj.motion, str) and obj.motion in rule.aliases:
        object.__setattr__(obj, "motion", rule.aliases[obj.motion])


@described("[float, ...]", "at least 1, each > 0")
def _durations(field_name, value):
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value:
        raise InputError(f"{field_name} must be a list of at least 1 duration > 0 (s); got {value!r}")
    out = []
    for v in value:
        if not is_number(v) or v <= 0:
            raise InputError(f"{field_name} entries must be finite durations > 0 (s); got {v!r}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class ObstacleConfig:
    """A moving obstacle (and, as :class:`IntruderConfig`, an intruder). Each motion has its own
    fields (:meth:`track`); a field of another motion is refused."""

    motion: str = _f("static", _OBSTACLE_MOTION,
                     "static (or stationary): at position; linear: from position at velocity from start_time; "
                     "circular: on the circle of radius about center; waypoints: from position along the "
                     "waypoints at speed from start_time, looping if loop; patrol: from position along the "
                     "waypoints and back, again and again; loop: from position along the waypoints and back to "
                     "position, again and again; profile: from position at velocities[j] for durations[j] each, "
                     "then at rest (again from where it ended if loop); random_walk: from position at speed in a "
                     "direction drawn anew every period, from seed (docs/walls.md)", unit="")
    position: tuple = _f((0.0, 0.0), vector2, "position at t = 0 (waypoints, patrol, loop, profile, random_walk: "
                         "the start), m", motions=("static", "linear", *_PATH_MOTIONS, "profile", "random_walk"))
    velocity: tuple | None = _f(None, optional(vector2), "constant velocity from start_time; [0, 0] is allowed "
                                "and stands still, as static", unit="m/s", motions=("linear",),
                                required_for=("linear",))
    center: tuple = _f((0.0, 0.0), vector2, "centre of the circle, m", motions=("circular",))
    radius: float | None = _f(None, optional(_NONNEG), "radius of the circle (0: at rest at center), m",
                              motions=("circular",), required_for=("circular",))
    angular_velocity: float = _f(1.0, number(), "angular velocity on the circle, counter-clockwise > 0, rad/s",
                                 motions=("circular",))
    phase: float = _f(0.0, number(), "angle on the circle at t = 0, rad", motions=("circular",))
    waypoints: tuple | None = _f(None, optional(points()), "the points visited after position", unit="m",
                                 motions=_PATH_MOTIONS, required_for=_PATH_MOTIONS)
    speed: float = _f(0.0, _NONNEG, "speed along the waypoints (random_walk: its speed), m/s",
                      motions=(*_PATH_MOTIONS, "random_walk"), required_for=(*_PATH_MOTIONS, "random_walk"),
                      constraint="> 0")
    loop: bool = _f(False, boolean, "waypoints: after the last waypoint, go back to position and round again; "
                    "profile: after the last piece, the profile again from where it ended",
                    motions=("waypoints", "profile"))
    velocities: tuple | None = _f(None, optional(points()), "profile: the velocity of each piece, [vx, vy]",
                                  unit="m/s", motions=("profile",), required_for=("profile",),
                                  constraint="at least 1, finite, one per duration")
    durations: tuple | None = _f(None, optional(_durations), "profile: how long each piece lasts", unit="s",
                                 motions=("profile",), required_for=("profile",))
    period: float = _f(1.0, _POS, "random_walk: a new direction every period, s", motions=("random_walk",))
    seed: int = _f(0, number(ge=0, integer=True), "random_walk: the seed of its directions (the same walk in "
                   "every run and episode)", motions=("random_walk",))
    start_time: float = _f(0.0, _NONNEG, "when it starts moving (at rest before), s",
                           motions=("linear", *_PATH_MOTIONS, "profile", "random_walk"))
    bounce: bool = _f(False, boolean, "reflect off the walls' surfaces ([[walls]]): its motion goes on mirrored "
                      "(its centre bounces; it must start outside every wall)", motions=_MOVING_MOTIONS)
    collision_radius: float = _f(0.2, _NONNEG, "agent-obstacle distance counted as a collision (reported, "
                                               "not prevented), m")

    def __post_init__(self):
        _canonical_motion(self, _OBSTACLE_MOTION)

    def track(self) -> dict:
        """The track dict of :func:`reformation.core.tracks.make_tracks`."""
        base = {"origin": self.position, "start_time": self.start_time, "bounce": self.bounce}
        motion = self.motion
        if motion == "static":
            return {"kind": "static", "origin": self.position}
        if motion == "linear":
            return {**base, "kind": "linear", "velocity": self.velocity or (0.0, 0.0)}
        if motion == "circular":
            return {"kind": "circular", "center": self.center, "radius": self.radius or 0.0,
                    "omega": self.angular_velocity, "phase": self.phase, "bounce": self.bounce}
        if motion in _PATH_MOTIONS:
            path = (self.position,) + tuple(self.waypoints or ())
            loop = self.loop if motion == "waypoints" else True
            if motion == "patrol":                       # out and back: the way back, then the loop closes it
                path = path + path[-2:0:-1]
            return {**base, "kind": "polyline", "waypoints": path, "speed": self.speed, "loop": loop}
        if motion == "profile":
            return {**base, "kind": "profile", "velocities": self.velocities, "durations": self.durations,
                    "loop": self.loop}
        return {**base, "kind": "random_walk", "speed": self.speed, "period": self.period, "seed": self.seed}


_PROB = number(ge=0, le=1)


@dataclass(frozen=True)
class FaultsConfig:
    """Communication and sensor faults, drawn from ``simulation.seed``."""

    loss_model: str = _f("none", one_of("none", "bernoulli", "gilbert_elliott"), "packet loss per arc per step: "
                         "none, independent (bernoulli) or bursty (a two-state Gilbert-Elliott chain)", unit="",
                         eq="(11)")
    loss_probability: float = _f(0.0, _PROB, "bernoulli: P(a message is lost)", unit="")
    good_to_bad: float = _f(0.0, _PROB, "gilbert_elliott: P(good -> bad) per step", unit="")
    bad_to_good: float = _f(1.0, _PROB, "gilbert_elliott: P(bad -> good) per step", unit="")
    loss_good: float = _f(0.0, _PROB, "gilbert_elliott: P(lost) in the good state", unit="")
    loss_bad: float = _f(1.0, _PROB, "gilbert_elliott: P(lost) in the bad state", unit="")
    on_loss: str = _f("drop", one_of("drop", "hold"), "a lost message drops its term of eq. (2), or holds the "
                      "last value received", unit="", eq="(2)")
    delay_steps: int = _f(0, number(ge=0, le=100_000, integer=True),
                          "messages arrive this many steps late (a history of that many steps is kept)",
                          unit="steps", constraint=">= 0, <= 100000 and <= the number of steps")
    missed_sample_probability: float = _f(0.0, number(ge=0, lt=1), "P(a sensor sample is missed)", unit="",
                                          eq="(3)")


@dataclass(frozen=True)
class FailureConfig:
    agent: int = _f(1, number(ge=1, integer=True), "the agent that fails, numbered from 1",
                    constraint=">= 1, <= the number of agents")
    time: float = _f(0.0, _NONNEG, "from this time on, s")
    mode: str = _f("stop_moving", one_of("stop_moving", "stop_transmitting"),
                   "stop_moving: it stays where it is (and still transmits); stop_transmitting: it moves but "
                   "sends nothing", unit="")


@dataclass(frozen=True)
class IntruderConfig(ObstacleConfig):
    """An agent outside A that broadcasts a forged formation reference ``p + forged_offset``."""

    forged_offset: tuple = _f((0.0, 0.0), vector2, "added to its true position in what it broadcasts, m",
                              eq="(11)")


_WALL_SHAPE = one_of("polyline", "polygon")


@dataclass(frozen=True, eq=False)
class WallConfig(_ArrayFields):
    """A static wall: an open polyline (a closed ring when its last point is its first) or a
    solid polygon, convex or not, with a thickness centred on its points
    (:mod:`reformation.core.walls`)."""

    shape: str = _f("polyline", _WALL_SHAPE,
                    "polyline: the segments through points (a closed ring, a room's boundary, when the last "
                    "point is the first; nothing solid inside); polygon: the solid polygon through points, convex "
                    "or not, closed implicitly", unit="")
    points: np.ndarray = _fa((0, 2), float, point_array(min_count=2), "the wall's centreline, [x, y] points, m",
                             required=True, constraint="at least 2 points (a polygon: 3), finite, no two consecutive "
                             "equal, a polygon enclosing an area")
    thickness: float = _f(0.0, _NONNEG, "the wall's thickness, centred on its points (0: a line), m")
    collision_radius: float = _f(0.1, _NONNEG, "agent centre to wall surface distance counted as a contact "
                                               "(reported, not prevented), m")

    def __post_init__(self):
        self._hold_arrays("walls")


@dataclass(frozen=True)
class MetricsConfig:
    settle_tolerance: float = _f(0.05, _POS, "formation first settled: max error below this, m")
    restore_tolerance: float = _f(0.01, _POS, "formation restored: final max error below this, m")
    deadlock_time: float = _f(10.0, _POS, "deadlocked_agents: an agent away from its reference that makes no "
                              "progress for this long is deadlocked (docs/metrics.md), s")
    deadlock_distance: float = _f(0.5, _POS, "deadlocked_agents: away means farther than this from the reference "
                                  "p_ref(t) + Delta_i - Delta_leader, and stuck within this of one place, m")
    deadlock_progress: float = _f(0.05, _POS, "deadlocked_agents: progress means getting this much closer to the "
                                  "reference than the farthest since the stall began, m")


@dataclass(frozen=True)
class Scenario:
    name: str = "unnamed"
    description: str = ""
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    agents: AgentsConfig = field(default_factory=AgentsConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    leader: LeaderConfig | tuple = field(default_factory=LeaderConfig)   # a tuple: one per agents.leader
    sensing: SensingConfig = field(default_factory=SensingConfig)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    topology: TopologyConfig = field(default_factory=TopologyConfig)
    obstacles: tuple = ()
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    failures: tuple = ()
    intruders: tuple = ()
    walls: tuple = ()

    @property
    def leaders(self) -> tuple:
        """The reference motion of every leader (:class:`LeaderConfig`), in the order of
        ``agents.leaders``: ``[leader]``, or the ``[[leader]]`` tables of several formations."""
        return self.leader if isinstance(self.leader, tuple) else (self.leader,)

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
_LISTS = {"obstacles": ObstacleConfig, "failures": FailureConfig, "intruders": IntruderConfig, "walls": WallConfig}
_TOP_KEYS = ("name", "description", *_SECTIONS, "avoidance", *_LISTS)


def parse_scenario(raw: dict, *, source: str = "scenario") -> Scenario:
    """Validate a scenario mapping (as read from TOML) into a :class:`Scenario`.

    Besides every field rule and cross-field constraint (:func:`validate`), what the table
    gives is checked: a field of another motion (``radius`` on a ``linear`` obstacle) is
    refused even at its default value, and a motion's defining field (``velocity`` of a
    ``linear`` obstacle) must be given.
    """
    if not isinstance(raw, dict):
        raise InputError(f"{source} must be a table; got {raw!r}")
    if isinstance(raw.get("formation"), dict) and "graph" in raw["formation"]:
        raw = {**raw, "formation": dict(raw["formation"])}          # a graph file relative to the working folder
        _expand_graph(raw, None, source)
    for key in raw:
        if key not in _TOP_KEYS:
            raise InputError(f"unknown key '{key}' in {source}{suggest(key, _TOP_KEYS)}")
    if raw.get("agents") is None:
        raise InputError(f"[agents] is missing: {_NEEDS_AGENTS}")
    lead = raw.get("leader")
    if isinstance(lead, list) and len(lead) == 1:     # one [[leader]] table: the [leader] table
        raw, lead = {**raw, "leader": lead[0]}, lead[0]
    sections = {name: build(cls, raw.get(name), name) for name, cls in _SECTIONS.items()
                if not (name == "leader" and isinstance(lead, list))}
    for key in ("positions", "offsets"):
        if raw["agents"].get(key) is None:
            raise InputError(f"agents.{key} is missing: {_NEEDS_AGENTS}")
    if isinstance(lead, list):                    # [[leader]]: one table per leader (several formations)
        sections["leader"] = tuple(build(LeaderConfig, t, f"leader[{k}]") for k, t in enumerate(lead))
        for k, (o, t) in enumerate(zip(sections["leader"], lead)):
            _check_motion(o, f"leader[{k}]", t)
    else:
        _check_motion(sections["leader"], "leader", raw.get("leader") or {})
    av = raw.get("avoidance", {})
    if not isinstance(av, dict):
        raise InputError(f"avoidance must be a table; got {av!r}")
    av = dict(av)
    law_name = av.pop("law", "paper")
    if not isinstance(law_name, str):
        raise InputError(f"avoidance.law must be a string; got {law_name!r}")
    law = make_law(law_name, av)                  # unknown name -> suggestion; validates parameters
    lists = {}
    for key, cls in _LISTS.items():
        items = raw.get(key, [])
        if not isinstance(items, list):
            raise InputError(f"{key} must be an array of tables ([[{key}]]); got {items!r}")
        lists[key] = tuple(build(cls, o, f"{key}[{k}]") for k, o in enumerate(items))
        if key in _MOVING:
            for k, (o, table) in enumerate(zip(lists[key], items)):
                _check_motion(o, f"{key}[{k}]", table)
    name = text("name", raw.get("name", "unnamed"))
    description = text("description", raw.get("description", ""))
    scenario = Scenario(name=name, description=description, avoidance=AvoidanceConfig(law_name, law),
                        **lists, **sections)
    _check_together(scenario)                     # every field rule has just run in build()
    return _mark_valid(scenario)


_NEEDS_AGENTS = "a scenario needs agents.positions and agents.offsets"
_MOVING = ("obstacles", "intruders")             # the arrays of tables with a motion (and [leader])


def _motions_text(motions) -> str:
    names = [f"'{m}'" for m in motions]
    if len(names) == 1:
        return f"motion {names[0]}"
    return f"motions {', '.join(names[:-1])} and {names[-1]}"


def motion_fields(cls, motion: str) -> list[str]:
    """The fields of dataclass ``cls`` (:class:`ObstacleConfig`, :class:`IntruderConfig`,
    :class:`LeaderConfig`) that belong to ``motion``: its own and those of every motion."""
    return [f.name for f in dataclasses.fields(cls) if motion in f.metadata.get("motions", (motion,))]


def _check_motion(obj, path: str, given: dict | None) -> None:
    """A field of another motion is refused and a field the motion needs must be given.
    ``given``: the table as given (the keys it holds, from a file or a dict); ``None`` for an
    object built in Python, whose fields are compared with their defaults instead."""
    motion = obj.motion
    fields = dataclasses.fields(obj)
    for f in fields:
        motions = f.metadata.get("motions")
        if motions is None or motion in motions:
            continue
        if given is not None:
            if f.name not in given:
                continue
            value = given[f.name]
        else:
            value = getattr(obj, f.name)
            default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            if _same(value, default):
                continue
        raise InputError(f"{path}.{f.name} applies to {_motions_text(motions)} only; got {value!r} with "
                         f"motion '{motion}'")
    for f in fields:
        if motion not in f.metadata.get("required_for", ()):
            continue
        if (given.get(f.name) is None) if given is not None else (getattr(obj, f.name) is None):
            raise InputError(f"{path}.{f.name} must be given for motion '{motion}'; got nothing")


def validate(s: Scenario) -> Scenario:
    """Field rules again (for objects built in Python) and every cross-field constraint.

    Built in Python, a field of another motion is refused when it differs from its default
    (a file's table is checked for the keys it gives, by :func:`parse_scenario`).

    Checks the fields only: no algorithm runs here. The checks on the formation graph (the
    leader reaches every agent, the gain * dt step bound) need graph algorithms and live in
    :func:`reformation.topology.checks.check_formation`, which
    :func:`reformation.sim.model.build_model` runs. A scenario is immutable (frozen
    dataclasses, read-only arrays), so one that passed is not checked again.
    """
    if s.__dict__.get("_valid"):
        return s
    if any(not isinstance(w, WallConfig) for w in s.walls):
        s = dataclasses.replace(s, walls=_wall_configs(s.walls))
    if isinstance(s.leader, (list, tuple)):          # from Python: a tuple; one of them: itself
        s = dataclasses.replace(s, leader=s.leader[0] if len(s.leader) == 1 else tuple(s.leader))
    for name in _SECTIONS:
        if name == "leader" and isinstance(s.leader, tuple):
            for k, ld in enumerate(s.leader):
                if not isinstance(ld, LeaderConfig):
                    raise InputError(f"leader[{k}] must be a LeaderConfig; got {type(ld).__name__}")
                check(ld, f"leader[{k}]")
            continue
        check(getattr(s, name), name)
    for key in _LISTS:
        for k, o in enumerate(getattr(s, key)):
            check(o, f"{key}[{k}]")
    av = s.avoidance
    if not isinstance(av.law, str):
        raise InputError(f"avoidance.law must be a string; got {av.law!r}")
    cls = law_class(av.law)
    if type(av.instance) is not cls:
        raise InputError(f"avoidance.instance must be a {cls.__name__} (the parameters of law '{av.law}'); "
                         f"got {type(av.instance).__name__}")
    check(av.instance, "avoidance")
    for path, ld in _leader_paths(s):
        _check_motion(ld, path, None)
    for key in _MOVING:
        for k, o in enumerate(getattr(s, key)):
            _check_motion(o, f"{key}[{k}]", None)
    _check_together(s)
    return _mark_valid(s)


def _wall_configs(walls) -> tuple:
    """``walls`` as :class:`WallConfig` items: a dict is a ``[[walls]]`` table, a shapely
    geometry is read by :func:`reformation.core.walls.walls_from_geometry` (a collection gives
    one wall per part)."""
    from reformation.core.walls import walls_from_geometry

    if not isinstance(walls, (list, tuple)):
        raise InputError(f"walls must be a list of walls ([[walls]] tables or shapely geometries); got {walls!r}")
    out = []
    for k, w in enumerate(walls):
        if isinstance(w, WallConfig):
            out.append(w)
        elif isinstance(w, dict):
            out.append(build(WallConfig, w, f"walls[{k}]"))
        elif hasattr(w, "geom_type"):
            try:
                tables = walls_from_geometry(w)
            except (TypeError, ValueError) as exc:
                raise InputError(f"walls[{k}] {exc}") from None
            out += [build(WallConfig, t, f"walls[{k}]") for t in tables]
        else:
            raise InputError(f"walls[{k}] must be a [[walls]] table, a WallConfig or a shapely geometry; got {w!r}")
    return tuple(out)


def _check_walls(s: Scenario) -> None:
    _check_wall_shapes(s)
    bouncing = [(key, k, o) for key in _MOVING for k, o in enumerate(getattr(s, key)) if o.bounce]
    if not (bouncing and s.walls):
        return
    from reformation.core.walls import make_walls, nearest_wall

    walls = make_walls(s.walls)
    for key, k, o in bouncing:
        if o.motion == "circular":
            start = (o.center[0] + (o.radius or 0.0) * np.cos(o.phase), o.center[1] + (o.radius or 0.0) * np.sin(o.phase))
            where = f"{key}[{k}] (on its circle at t = 0)"
        else:
            start, where = o.position, f"{key}[{k}].position"
        signed, wall = nearest_wall(np.asarray([start], float), walls)
        if signed[0] <= 0:
            raise InputError(f"{where} must be outside every wall for bounce = true; got "
                             f"{[round(float(x), 6) for x in start]}, inside walls[{int(wall[0])}]")


def _check_wall_shapes(s: Scenario) -> None:
    for k, w in enumerate(s.walls):
        pts = np.asarray(w.points, float)
        polygon = w.shape == "polygon"
        if polygon and len(pts) > 3 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]
        need = 3 if polygon else 2
        if len(pts) < need:
            raise InputError(f"walls[{k}].points must list at least {need} [x, y] points for shape '{w.shape}'; "
                             f"got {pts.tolist()}")
        step = np.diff(np.vstack([pts, pts[:1]]) if polygon else pts, axis=0)
        same = np.flatnonzero(~step.any(axis=1))
        if same.size:
            i = int(same[0])
            raise InputError(f"walls[{k}].points must have no two consecutive equal points; got "
                             f"{pts[i].tolist()} at {i} and {(i + 1) % len(pts)}")
        if polygon:
            nxt = np.roll(pts, -1, axis=0)
            area = 0.5 * float(np.sum(pts[:, 0] * nxt[:, 1] - nxt[:, 0] * pts[:, 1]))
            if abs(area) <= 1e-12 * max(1.0, float(np.abs(pts).max()) ** 2):
                raise InputError(f"walls[{k}].points must enclose an area for shape 'polygon'; got {pts.tolist()} "
                                 f"(area {area:g})")


def _mark_valid(s: Scenario) -> Scenario:
    object.__setattr__(s, "_valid", True)         # not a field: no part of ==, hash or replace()
    return s


def _check_together(s: Scenario) -> None:
    """The cross-field constraints (the field rules have passed)."""
    law = s.avoidance.instance
    n = s.agents.count
    if n == 0:
        raise InputError("agents.positions must list at least one agent; got []")
    if len(s.agents.offsets) != n:
        raise InputError(f"agents.offsets must have one [x, y] per agent ({n}); got {len(s.agents.offsets)}")
    if s.agents.headings is not None and len(s.agents.headings) != n:
        raise InputError(f"agents.headings must have one angle per agent ({n}); got {len(s.agents.headings)}")
    if len(s.agents.non_reactive) and int(s.agents.non_reactive.max()) > n:
        raise InputError(f"agents.non_reactive entries must be agent numbers between 1 and {n}; got "
                         f"{int(s.agents.non_reactive.max())}")
    for v in s.agents.leaders:
        if not 1 <= v <= n:
            what = "" if len(s.agents.leaders) == 1 else " entries"
            raise InputError(f"agents.leader{what} must be between 1 and {n}; got {v}")
    if len(s.agents.leaders) != len(s.leaders) or (len(s.agents.leaders) > 1) != isinstance(s.leader, tuple):
        raise InputError(f"leader must be one [[leader]] table per entry of agents.leader "
                         f"({len(s.agents.leaders)}: {list(s.agents.leaders)}); got "
                         f"{len(s.leaders) if isinstance(s.leader, tuple) else 'one [leader] table'}")
    form = s.formation
    if form.adjacency.size and form.arcs.size:
        raise InputError("formation must give either adjacency or arcs, not both; got both "
                         "(set the other to [] when overriding)")
    if form.arcs.size:
        top = int(form.arcs.max())
        if top > n:
            raise InputError(f"formation.arcs entries must be agent numbers between 1 and {n}; got {top}")
    elif form.adjacency.shape != (n, n):
        shape = form.adjacency.shape if form.adjacency.size else (0,)      # neither given
        raise InputError(f"formation.adjacency must be {n} x {n} (one row per agent); got shape {shape}")
    ratio = s.sensing.sampling_period / s.simulation.dt
    if not np.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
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
    _check_range(s)
    if not np.isfinite(s.simulation.duration / s.simulation.dt):
        raise InputError(f"simulation.duration must be a finite number of steps simulation.dt ({s.simulation.dt}); "
                         f"got {s.simulation.duration}")
    if s.simulation.steps < 1:
        raise InputError(f"simulation.duration must be at least one step dt; got {s.simulation.duration}")
    _check_leader(s)
    for key in ("obstacles", "intruders"):
        for k, o in enumerate(getattr(s, key)):
            if o.motion in (*_PATH_MOTIONS, "random_walk") and o.speed <= 0:
                raise InputError(f"{key}[{k}].speed must be > 0 for motion '{o.motion}'; got {o.speed}")
            if o.motion == "profile" and len(o.velocities) != len(o.durations):
                raise InputError(f"{key}[{k}].velocities must have one [vx, vy] per duration ({len(o.durations)}); "
                                 f"got {len(o.velocities)}")
    if s.faults.delay_steps > s.simulation.steps:
        raise InputError(f"faults.delay_steps must be <= the number of steps ({s.simulation.steps}); "
                         f"got {s.faults.delay_steps}")
    for k, f in enumerate(s.failures):
        if f.agent > n:
            raise InputError(f"failures[{k}].agent must be between 1 and {n}; got {f.agent}")
    _check_walls(s)


def _check_range(s: Scenario) -> None:
    """``topology.comm_range`` at least the longest arc of A in the desired formation (the
    offsets): otherwise that arc is down even with every agent on its slot, and the formation
    cannot hold it. Vectorised over the arcs."""
    arcs = s.formation._sorted_arcs                # (E, 2) receiver, sender; 0-based
    if not len(arcs):
        return
    d = s.agents.offsets[arcs[:, 0]] - s.agents.offsets[arcs[:, 1]]
    length = np.hypot(d[:, 0], d[:, 1])
    k = int(np.argmax(length))
    rc = s.topology.comm_range
    if length[k] <= rc * (1 + 1e-12):
        return
    i, j = (int(x) for x in arcs[k])
    both = bool(np.any((arcs[:, 0] == j) & (arcs[:, 1] == i)))
    which = f"link {min(i, j) + 1}-{max(i, j) + 1}" if both else f"arc {j + 1}->{i + 1}"
    shown = f"{round(float(length[k]), 2):g}"
    if float(shown) <= rc:                        # rounding would hide the difference
        shown = f"{float(length[k]):.6g}"
    raise InputError(f"topology.comm_range must be at least the longest desired link of A ({shown} m, {which}) "
                     f"so the formation can hold its links; got {rc}")


def _leader_paths(s: Scenario):
    """``(path, LeaderConfig)`` of every leader: ``leader``, or ``leader[k]`` of several."""
    if isinstance(s.leader, tuple):
        return [(f"leader[{k}]", ld) for k, ld in enumerate(s.leader)]
    return [("leader", s.leader)]


def _check_leader(s: Scenario) -> None:
    for (path, ld), index in zip(_leader_paths(s), s.agents.leader_indices):
        _check_one_leader(s, path, ld, index)


def _check_one_leader(s: Scenario, path: str, ld: LeaderConfig, index: int) -> None:
    if ld.motion == "waypoints":
        if ld.speed <= 0:
            raise InputError(f"{path}.speed must be > 0 for motion 'waypoints'; got {ld.speed}")
    if ld.motion == "constant_velocity" and ld.goal is not None:
        v = np.asarray(ld.velocity)
        if not np.any(v):
            raise InputError(f"{path}.velocity must be nonzero when {path}.goal is set; got (0.0, 0.0)")
        start = np.asarray(s.agents.positions[index])
        d = np.asarray(ld.goal) - start
        cross = abs(d[0] * v[1] - d[1] * v[0]) / np.linalg.norm(v)
        if cross > 1e-6 * max(1.0, np.linalg.norm(d)) or d @ v < 0:
            raise InputError(
                f"{path}.goal must lie on the ray from the leader's start {tuple(start.tolist())} along "
                f"{path}.velocity {ld.velocity}; got {ld.goal}")
    if ld.tracking_gain * s.simulation.dt >= 2 and not s.simulation.allow_unstable:
        raise InputError(
            f"{path}.tracking_gain * simulation.dt must be < 2 for a stable Euler step; got "
            f"{ld.tracking_gain} * {s.simulation.dt} (set simulation.allow_unstable = true to run it anyway)")



# --- files ---------------------------------------------------------------------------


def builtin_names() -> list[str]:
    folder = resources.files("reformation.config") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read_raw(source: str | Path) -> tuple[dict, str, str | None]:
    """The raw table of a built-in name or a file path, its label in messages, and the
    file's stem (``None`` for a built-in): a file without ``name`` is named after itself."""
    path = Path(source)
    text_source = str(source)
    if path.is_dir():
        raise InputError(f"scenario path {text_source!r} is a directory, not a scenario file{_toml_files_in(path)}")
    looks_like_path = path.suffix != "" or "/" in text_source or "\\" in text_source or path.exists()
    if looks_like_path:
        if not path.is_file():
            raise InputError(f"scenario file {text_source!r} does not exist{_near_file(path)}")
        data = path.read_bytes()
        label, stem = text_source, path.stem
    else:
        names = builtin_names()
        if text_source not in names:
            hint = suggest(text_source, names) or _near_file(path)      # a built-in, else a file here
            raise InputError(f"unknown scenario '{source}'{hint} "
                             f"(built-in: {', '.join(names)}; or give a .toml path)")
        data = (resources.files("reformation.config") / "scenarios" / f"{source}.toml").read_bytes()
        label, stem = text_source, None
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{label} is not valid TOML: {exc}") from None
    return raw, label, stem


_LOOK_AT = 1000          # entries of a folder looked at for a suggestion (a huge folder is not listed)


def _tomls(folder: Path) -> list[Path]:
    try:
        entries = list(itertools.islice(folder.iterdir(), _LOOK_AT))
    except OSError:
        return []
    return sorted(p for p in entries if p.suffix == ".toml" and p.is_file())


def _toml_files_in(folder: Path) -> str:
    found = _tomls(folder)
    if len(found) == 1:
        return f"; did you mean {str(found[0])!r}?"
    if not found:
        return " (it holds no .toml file)"
    shown = ", ".join(p.name for p in found[:5]) + (", ..." if len(found) > 5 else "")
    return f" (it holds {len(found)} .toml files: {shown})"


def _near_file(path: Path) -> str:
    """``"; did you mean 'hex7.toml'?"`` for a .toml file of the same folder with a near
    name (``hex7.tml``, ``hex8.toml``, ``hex7``), or ``""``. Names compare without their
    suffix, which every candidate shares."""
    folder = path.parent
    if not folder.is_dir():
        return ""
    found = {p.stem: p for p in _tomls(folder)}
    hint = suggest(path.stem, found)
    if not hint:
        return ""
    match = found[hint[len("; did you mean '"):-2]]
    return f"; did you mean {str(match)!r}?"


def load_scenario(source: str | Path, overrides: dict | None = None, *, law: str | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, and apply ``overrides``.

    ``overrides`` maps dotted keys to values, e.g. ``{"avoidance.law": "corrected",
    "obstacles.0.velocity": [-0.2, -0.1]}`` (a list item also as ``obstacles[0].velocity``).
    ``law`` switches the avoidance law first, keeping the parameters the new law accepts
    (``--law`` on the command line); an ``avoidance.law`` override does the same. An
    override of a ``motion`` (``leader.motion``, ``obstacles.0.motion``) likewise drops the
    fields of the old motion that the new one does not have. A file without ``name`` is
    named after the file (``hex7.toml``: ``hex7``).
    """
    raw, label, stem = _read_raw(source)
    if stem is not None and "name" not in raw:
        raw["name"] = stem
    _expand_graph(raw, Path(source).parent if stem is not None else None, label)
    return parse_scenario(_override(raw, overrides, law), source=label)


def _expand_graph(raw: dict, base: Path | None, label: str) -> None:
    """``formation.graph`` (a graph file, relative to the scenario file) replaced by the arcs it
    holds (numbered from 1), so that the scenario and its resolved file carry the graph itself."""
    formation = raw.get("formation")
    if not isinstance(formation, dict) or "graph" not in formation:
        return
    from reformation.config.graphs import read_graph

    path = formation.pop("graph")
    if not isinstance(path, str) or not path.strip():
        raise InputError(f"formation.graph must be a path to a graph file; got {path!r}")
    if any(np.size(formation.get(k, [])) for k in ("adjacency", "arcs")):          # an empty one is not given
        raise InputError(f"formation.graph must be given instead of adjacency and arcs, not with them; {label} "
                         "gives both")
    file = Path(path) if base is None or Path(path).is_absolute() else base / path
    if not file.is_file():
        raise InputError(f"formation.graph must name an existing graph file; got {path!r} ({str(file)!r} does not exist)")
    graph = read_graph(file)
    formation.pop("adjacency", None)
    formation["arcs"] = (np.asarray(graph.arcs) + 1).tolist()


def _override(raw: dict, overrides: dict | None, law: str | None) -> dict:
    """Check the override keys against the schema, switch the law (``law`` or an
    ``avoidance.law`` override) and the motions (a ``motion`` override), then set the other
    keys. ``raw`` is private to the caller (just read, or just built): it is changed in place."""
    overrides = dict(overrides or {})
    law = overrides.pop("avoidance.law", law)
    table = raw.get("avoidance", {})
    law_now = law if law is not None else table.get("law", "paper") if isinstance(table, dict) else None
    for key in overrides:
        _check_override_key(key, law_now)
    if law is not None:
        raw["avoidance"] = switch_law(raw.get("avoidance", {}), law)
    _switch_motions(raw, overrides)
    return _set_keys(raw, overrides) if overrides else raw


_BRACKETS = re.compile(r"\[(\d+)\]")


def _dotted(key: str) -> str:
    """``obstacles[0].motion`` as ``obstacles.0.motion`` (the two spellings of an index)."""
    return _BRACKETS.sub(r".\1", key) if "[" in key else key


def _check_override_key(key, law: str | None) -> None:
    """An override key names a field of the schema (an index is checked when it is set):
    else an error naming the override, with the nearest valid name."""
    if not isinstance(key, str):
        return                                    # _set_keys says what is wrong
    parts = _dotted(key).split(".")
    if not all(parts):
        return
    top = parts[0]
    if top not in _TOP_KEYS:
        raise InputError(f"unknown key '{top}' in override '{key}'{suggest(top, _TOP_KEYS)}")
    if top == "leader" and len(parts) > 2 and parts[1].isdigit():       # [[leader]]: several formations
        cls, name, shown, context = LeaderConfig, parts[2], f"leader[{parts[1]}].{parts[2]}", ""
    elif top in _SECTIONS and len(parts) > 1:
        cls, name, shown, context = _SECTIONS[top], parts[1], f"{top}.{parts[1]}", ""
    elif top in _LISTS and len(parts) > 2 and parts[1].isdigit():
        cls, name, shown, context = _LISTS[top], parts[2], f"{top}[{parts[1]}].{parts[2]}", ""
    elif top == "avoidance" and len(parts) > 1 and isinstance(law, str) and law in LAWS:
        cls, name, shown, context = law_class(law), parts[1], f"avoidance.{parts[1]}", f" for law '{law}'"
        if name == "law":
            return
    else:
        return
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    if name not in fields:
        valid = f" (valid: {', '.join(fields)})" if fields else " (it takes no parameters)"
        raise InputError(f"unknown key '{shown}' in override '{key}'{context}{suggest(name, fields)}{valid}")


_MOTION_CLASSES = {"leader": LeaderConfig, "obstacles": ObstacleConfig, "intruders": IntruderConfig}


def _switch_motions(raw: dict, overrides: dict) -> None:
    """For each override that changes a ``motion``, drop from its table the fields of the
    old motion that the new one does not have (and that no override sets): as switching the
    law drops the old law's parameters. A field of another motion set by an override stays,
    to be refused."""
    tables = {}
    for key in overrides:
        parts = _dotted(key).split(".") if isinstance(key, str) else []
        if len(parts) == 2 and parts[0] == "leader":
            tables.setdefault(("leader",), set()).add(parts[1])
        elif len(parts) == 3 and parts[0] in ("obstacles", "intruders", "leader") and parts[1].isdigit():
            tables.setdefault((parts[0], int(parts[1])), set()).add(parts[2])
    for where, names in tables.items():
        if "motion" not in names:
            continue
        cls = _MOTION_CLASSES[where[0]]
        node = raw.get(where[0])
        if len(where) == 2:
            node = node[where[1]] if isinstance(node, list) and where[1] < len(node) else None
        if not isinstance(node, dict):
            continue
        key = ".".join(map(str, where)) + ".motion"
        rule = dataclasses.fields(cls)[0].metadata["rule"]
        new = overrides[next(k for k in overrides if _dotted(k) == key)]
        old = node.get("motion", dataclasses.fields(cls)[0].default)
        new, old = (rule.aliases.get(m, m) if isinstance(m, str) else m for m in (new, old))
        if new == old or new not in rule.choices:
            continue                               # nothing switched, or a bad motion: refused later
        keep = set(motion_fields(cls, new)) | names
        for field_name in [k for k in node if k not in keep]:
            del node[field_name]


def parse_assignments(items: list[str]) -> dict:
    """``["KEY=VALUE", ...]`` (``--set`` on the command line) as overrides; a value is read as
    TOML, a bare word as a string."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set must be KEY=VALUE (e.g. topology.comm_range=2.5 or obstacles[0].motion=linear); "
                             f"got {item!r}")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value          # a bare word: a string
        except ValueError as exc:             # e.g. an integer past Python's 4,300-digit limit
            raise InputError(f"--set {key.strip()} must be a TOML value or a bare word; got {value[:40]!r}... "
                             f"({exc})") from None
    return out


def apply_overrides(raw: dict, overrides: dict) -> dict:
    """Set dotted keys in a copy of a raw scenario mapping (list items by index, as
    ``obstacles.0.velocity`` or ``obstacles[0].velocity``)."""
    # read-only arrays (a scenario's own) are immutable: shared, not copied
    memo = {id(v): v for v in _leaves(raw) if isinstance(v, np.ndarray) and not v.flags.writeable}
    return _set_keys(copy.deepcopy(raw, memo), overrides)


def _leaves(node):
    if isinstance(node, dict):
        for v in node.values():
            yield from _leaves(v) if isinstance(v, (dict, list)) else (v,)
    elif isinstance(node, list):
        for v in node:
            if isinstance(v, (dict, list)):
                yield from _leaves(v)


def _set_keys(raw: dict, overrides: dict) -> dict:
    """:func:`apply_overrides` in place. An array on the path of a key (``agents.positions.0``)
    becomes its nested list first; the array itself is left as it is."""
    for key, value in overrides.items():
        parts = _dotted(key).split(".") if isinstance(key, str) else [""]
        if not all(parts):
            raise InputError(f"override key must be dotted names like 'topology.comm_range' or "
                             f"'obstacles[0].motion'; got {key!r}")
        node = raw
        for depth, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                at = _list_index(node, part, key)
            else:
                at = part
                node.setdefault(part, {})
            if isinstance(node[at], np.ndarray):
                node[at] = node[at].tolist()
            node = node[at]
            if not isinstance(node, (dict, list)):
                raise InputError(f"override key {key!r}: {'.'.join(parts[: depth + 1])} is not a table")
        last = parts[-1]
        if isinstance(node, list):
            node[_list_index(node, last, key)] = value
        else:
            node[last] = value
    return raw


def _list_index(node: list, part: str, key: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        span = f"0 to {len(node) - 1}" if node else "the list is empty"
        raise InputError(f"override key {key!r} must index an existing item ({span}); got {part!r}")
    return int(part)


def with_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """A copy of ``scenario`` with dotted-key overrides, validated again."""
    return parse_scenario(_override(_tables(scenario, plain=False), overrides, None), source=scenario.name)


def scenario_to_dict(s: Scenario) -> dict:
    """The resolved scenario as a plain mapping, TOML-ready: ``None`` fields and the fields
    of other motions than a table's own are left out."""
    return _tables(s, plain=True)


def _tables(s: Scenario, *, plain: bool) -> dict:
    """The scenario as raw tables; ``plain=False`` keeps the arrays as they are (read-only,
    already validated), for a round trip through :func:`parse_scenario` without lists."""
    conv = _plain if plain else _plain_but_arrays

    def table(obj):
        out = {}
        motion = getattr(obj, "motion", None)
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is None or motion not in f.metadata.get("motions", (motion,)):
                continue                          # absent, or a field of another motion (at its default)
            out[f.name] = conv(v)
        return out

    raw = {"name": s.name, "description": s.description}
    for name in _SECTIONS:
        value = getattr(s, name)
        raw[name] = [table(ld) for ld in value] if isinstance(value, tuple) else table(value)
    raw["avoidance"] = {"law": s.avoidance.law, **s.avoidance.params}
    for key in _LISTS:
        if getattr(s, key):
            raw[key] = [table(o) for o in getattr(s, key)]
    return raw


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _plain_but_arrays(v):
    return v if isinstance(v, np.ndarray) else _plain(v)


def dumps(s: Scenario) -> str:
    """The resolved scenario as TOML text, one point or arc per row (``None`` left out)."""
    from reformation.core.files import toml_text

    return toml_text(scenario_to_dict(s))
