"""Metrics as observers: the context, the per-step frame, the registry, the collection, the table.

A metric is a small class (an *observer*) with three methods:

* ``init(context)``: allocate its state for a :class:`MetricContext` (the fixed things of a run);
* ``update(frame)``: fold in one :class:`MetricFrame` (the state at one step);
* ``finalize() -> (rows, arrays)``: ``rows`` maps column names to arrays of shape ``(B,)``
  (one flat scalar per episode: float, int or bool), ``arrays`` maps names to arrays of shape
  ``(B, N)`` (per agent) or ``(B, L)`` (per link; named ``"group/field"``, see
  :class:`EpisodeTable`).

Class attributes: ``name`` (the registry key), ``requires`` (names of observers it reads),
``keys`` (optional: the order of its outputs in :meth:`EpisodeTable.to_dicts`) and
``nullable`` (outputs where NaN stands for ``None``).

Dependencies are explicit and one-way: an observer lists in ``requires`` the observers it
reads; :class:`Metrics` checks that each of them comes *earlier* in the list, hands them to it
as ``self.upstream[name]`` before ``init`` and updates the observers in list order, so during
``update(frame)`` an upstream observer has already folded in the same frame. Example: the
``settling`` observer sets ``settled_before`` (settled as of the previous step) and ``emax``
(this step's max error) in its ``update``; ``link_events`` and ``formation_error`` read them.
There is no other shared state.

Adding a metric is one class and one registration::

    @register_metric
    class MaxSpeed(Metric):
        name = "max_speed"

        def init(self, context):
            self.peak = np.zeros(context.batch)

        def update(self, frame):
            np.maximum(self.peak, norm2(frame.velocity).max(axis=1), out=self.peak)

        def finalize(self):
            return {"max_speed": self.peak}, {}

Registered metrics run wherever the default set runs (``Metrics(context)``, the
:class:`~reformation.metrics.accumulate.MetricsAccumulator` of the rollout); pass
``metrics=[...]`` for an explicit list, and :func:`unregister_metric` to take one out again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Iterable, Mapping

import numpy as np

__all__ = ["MetricContext", "MetricFrame", "Metric", "Metrics", "EpisodeTable", "BOOKKEEPING",
           "register_metric", "unregister_metric", "metric_names", "metric_class", "registered_metrics"]

# Columns the collection itself writes, last in every row: steps taken, time step, duration.
BOOKKEEPING = ("steps", "dt", "duration")


@dataclass(frozen=True, eq=False)
class MetricContext:
    """The fixed things of a run of ``batch`` episodes (shapes: ``E`` arcs, ``L`` links,
    ``M`` obstacles)."""

    batch: int                          # B
    n_agents: int                       # N
    arcs: np.ndarray                    # (E, 2) receiver, sender: the arcs of A
    link_of_arc: np.ndarray             # (E,) link of each arc
    n_links: int                        # L
    dt: float
    obstacle_radius: np.ndarray         # (M,) collision radius of each obstacle
    agent_radius: float                 # agent-agent collision radius
    protection_radius: float
    settle_tolerance: float
    restore_tolerance: float
    search: str = "auto"                # neighbour search: "dense", "tree" or "auto"
    n_intruders: int = 0
    adjacency: np.ndarray | None = None  # (N, N) A, or None (large swarms: no dense matrix)
    link_pairs: np.ndarray | None = None  # (L, 2) agents of each link, i < j (names in to_dicts)
    walls: Any = None                   # reformation.core.walls.Walls, or None: no walls
    deadlock_time: float = 10.0         # metrics.deadlock_time, s
    deadlock_distance: float = 0.5      # metrics.deadlock_distance, m
    deadlock_progress: float = 0.05     # metrics.deadlock_progress, m
    formation_of: np.ndarray | None = None  # (N,) each agent's formation (several leaders); None: one formation

    def __post_init__(self):
        object.__setattr__(self, "obstacle_radius", np.asarray(self.obstacle_radius, float).reshape(-1))
        object.__setattr__(self, "arcs", np.asarray(self.arcs).reshape(-1, 2))
        object.__setattr__(self, "link_of_arc", np.asarray(self.link_of_arc).reshape(-1))

    @property
    def n_arcs(self) -> int:
        return self.arcs.shape[0]

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacle_radius)


@dataclass(frozen=True, eq=False)
class MetricFrame:
    """The state at time ``t`` and the command applied from it, for every episode."""

    t: float
    positions: np.ndarray               # (B, N, 2)
    obstacles: np.ndarray               # (B, M, 2) true obstacle positions
    up: np.ndarray                      # (B, E) bool: A'(k) on the arcs of A
    u_obs: np.ndarray                   # (B, N, 2) avoidance term of the command
    velocity: np.ndarray                # (B, N, 2)
    error: np.ndarray                   # (B, N) formation error |p_i - p_leader - Delta_i|
    lost: np.ndarray | None = None      # (B, E) in range, message lost
    silent: np.ndarray | None = None    # (B, E) in range, sender not transmitting (with lost)
    admitted_extra: Any = None          # reformation.core.spatial.Pairs (episode, receiver, sender) or None
    infeasible: np.ndarray | None = None  # (B, N) the law found no safe command
    reference: np.ndarray | None = None   # (B or 1, N, 2) each agent's reference p_ref(t) + Delta_i - Delta_leader;
                                          # None (frames built by hand): deadlock measures the formation error


class Metric:
    """Base class of the observers (optional: any class with the same attributes works)."""

    name: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()
    keys: ClassVar[tuple[str, ...] | None] = None
    nullable: ClassVar[frozenset[str]] = frozenset()
    upstream: Mapping[str, Any]         # set by Metrics before init: {name: observer} of requires

    def init(self, context: MetricContext) -> None:
        self.context = context

    def update(self, frame: MetricFrame) -> None:
        pass

    def finalize(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        return {}, {}


# --- registry ------------------------------------------------------------------------------

_REGISTRY: dict[str, type] = {}


def register_metric(cls: type) -> type:
    """Add ``cls`` (an observer class with a ``name``) to the default set, last; returns it
    (so it works as a decorator). Its ``requires`` must already be registered."""
    name = getattr(cls, "name", "")
    if not isinstance(name, str) or not name:
        raise ValueError(f"metric class {cls.__qualname__} needs a non-empty string attribute 'name'")
    if _REGISTRY.get(name, cls) is not cls:
        raise ValueError(f"a metric named {name!r} is already registered ({_REGISTRY[name].__qualname__})")
    missing = [r for r in getattr(cls, "requires", ()) if r not in _REGISTRY]
    if missing:
        raise ValueError(f"metric {name!r} requires {missing}, which are not registered")
    _REGISTRY[name] = cls
    return cls


def unregister_metric(name: str) -> None:
    """Remove the metric ``name`` from the default set (an error if another registered metric
    requires it)."""
    if name not in _REGISTRY:
        raise KeyError(f"no metric named {name!r} is registered")
    users = [n for n, c in _REGISTRY.items() if name in getattr(c, "requires", ())]
    if users:
        raise ValueError(f"metric {name!r} is required by {users}")
    del _REGISTRY[name]


def metric_names() -> tuple[str, ...]:
    """Names of the registered metrics, in the order they are updated."""
    return tuple(_REGISTRY)


def metric_class(name: str) -> type:
    return _REGISTRY[name]


def registered_metrics() -> tuple[type, ...]:
    return tuple(_REGISTRY.values())


# --- the table -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class EpisodeTable:
    """Per-episode results of a batch of ``B`` episodes.

    * ``rows``: ``{column: array (B,)}``, flat scalars only (dtype bool, int64 or float64), the
      same columns for every episode; ``pandas.DataFrame(table.rows)`` is the table in one call.
    * ``arrays``: ``{name: array (B, N) or (B, L)}``: per-agent arrays (e.g.
      ``"time_in_protection"``) and per-link arrays, named ``"group/field"`` (e.g.
      ``"link_events/breaks"``), whose column ``k`` belongs to ``link_pairs[k]``.
    * ``order``: the keys of a :meth:`to_dicts` entry up to the per-link groups (row columns
      and per-agent arrays, observer by observer; the bookkeeping columns ``steps``, ``dt``,
      ``duration`` are not in it).
    * ``nullable``: the names whose NaN entries are ``None`` in :meth:`to_dicts`; in these
      columns a value that is not finite (no obstacle: no clearance; never settled; never
      recovered) is stored as NaN. NaN elsewhere is a real NaN (e.g. a diverged run).
    """

    rows: dict[str, np.ndarray]
    arrays: dict[str, np.ndarray]
    order: tuple[str, ...]
    nullable: frozenset[str]
    link_pairs: np.ndarray | None = None

    def __len__(self) -> int:
        return len(next(iter(self.rows.values()))) if self.rows else 0

    @property
    def groups(self) -> dict[str, tuple[str, ...]]:
        """Per-link groups: ``{group: (field, ...)}`` in the order of ``arrays``."""
        out: dict[str, list[str]] = {}
        for name in self.arrays:
            if "/" in name:
                g, f = name.split("/", 1)
                out.setdefault(g, []).append(f)
        return {g: tuple(f) for g, f in out.items()}

    def to_dicts(self, link_pairs: np.ndarray | None = None) -> list[dict]:
        """One dict per episode, plain Python types (JSON-ready): the keys of ``order`` (row
        columns as scalars, per-agent arrays as lists), then each per-link group as
        ``{"i-j": {field: value}}`` (agents numbered from 1), then ``steps``, ``dt``,
        ``duration``. NaN in a ``nullable`` name is ``None``."""
        link_pairs = self.link_pairs if link_pairs is None else link_pairs
        B = len(self)
        cols = {}
        for name in (*self.order, *(n for n in BOOKKEEPING if n in self.rows)):
            src = self.rows[name] if name in self.rows else self.arrays[name]
            cols[name] = _py(src, name in self.nullable)
        groups = self.groups
        if groups and link_pairs is None:
            raise ValueError("per-link arrays need link_pairs (in the context or as the argument)")
        names = [f"{i + 1}-{j + 1}" for i, j in link_pairs] if groups else []
        group_cols = {g: [(f, _py(self.arrays[f"{g}/{f}"], f"{g}/{f}" in self.nullable)) for f in fields]
                      for g, fields in groups.items()}
        out = []
        for b in range(B):
            d = {name: cols[name][b] for name in self.order}
            for g, fields in group_cols.items():
                per = [(f, v[b]) for f, v in fields]
                d[g] = {name: {f: v[k] for f, v in per} for k, name in enumerate(names)}
            for name in BOOKKEEPING:
                if name in cols:
                    d[name] = cols[name][b]
            out.append(d)
        return out


def _py(a: np.ndarray, nullable: bool) -> list:
    """Python scalars (or nested lists) of ``a`` row by row; NaN -> None if ``nullable``."""
    values = a.tolist()
    if nullable and a.dtype.kind == "f" and np.isnan(a).any():
        def fix(x):
            return [fix(y) for y in x] if isinstance(x, list) else (None if x != x else x)
        values = [fix(v) for v in values]
    return values


# --- the collection ------------------------------------------------------------------------


class Metrics:
    """The observers of one batch run: ``update(frame)`` once per step, ``finalize()`` once.

    ``metrics``: observer classes or registered names, in update order; ``None``: the
    registered set (:func:`metric_names`)."""

    def __init__(self, context: MetricContext, metrics: Iterable[type | str] | None = None):
        classes = registered_metrics() if metrics is None else tuple(
            _REGISTRY[m] if isinstance(m, str) else m for m in metrics)
        self.context = context
        self.observers: list = []
        by_name: dict[str, Any] = {}
        for cls in classes:
            name = getattr(cls, "name", "")
            if not name or name in by_name:
                raise ValueError(f"metric {cls.__qualname__}: name {name!r} missing or given twice")
            missing = [r for r in getattr(cls, "requires", ()) if r not in by_name]
            if missing:
                raise ValueError(f"metric {name!r} requires {missing} earlier in the list")
            obs = cls()
            obs.upstream = {r: by_name[r] for r in getattr(cls, "requires", ())}
            obs.init(context)
            by_name[name] = obs
            self.observers.append(obs)
        self.by_name = by_name
        self._updates = [o.update for o in self.observers]
        self.steps = 0
        self.t = None

    def __getitem__(self, name: str):
        return self.by_name[name]

    def update(self, frame: MetricFrame) -> None:
        self.steps += 1
        self.t = frame.t
        for update in self._updates:
            update(frame)

    def finalize(self, duration: float | None = None) -> EpisodeTable:
        """The table; ``duration`` defaults to the time of the last frame."""
        B = self.context.batch
        rows: dict[str, np.ndarray] = {}
        arrays: dict[str, np.ndarray] = {}
        order: list[str] = []
        nullable: set[str] = set()
        for obs in self.observers:
            r, a = obs.finalize()
            for name, v in r.items():
                v = np.asarray(v)
                if v.shape != (B,) or v.dtype.kind not in "biuf":
                    raise ValueError(f"metric {type(obs).name!r}: row column {name!r} must be bool, int or "
                                     f"float of shape ({B},); got {v.dtype} {v.shape}")
                if name in rows or name in arrays or name in BOOKKEEPING:
                    raise ValueError(f"metric {type(obs).name!r}: column {name!r} given twice")
                rows[name] = v
            for name, v in a.items():
                v = np.asarray(v)
                if v.ndim < 2 or v.shape[0] != B:
                    raise ValueError(f"metric {type(obs).name!r}: array {name!r} must be ({B}, ...); got {v.shape}")
                if name in rows or name in arrays:
                    raise ValueError(f"metric {type(obs).name!r}: array {name!r} given twice")
                arrays[name] = v
            flat = [n for n in (*r, *a) if "/" not in n]
            keys = getattr(type(obs), "keys", None)
            if keys is None:
                keys = flat
            elif sorted(keys) != sorted(flat):
                raise ValueError(f"metric {type(obs).name!r}: keys {keys} do not match its outputs {flat}")
            order.extend(keys)
            nullable.update(getattr(obs, "nullable", ()))      # the class's, or the observer's own (per run)
        t_end = (self.t if self.t is not None else 0.0) if duration is None else duration
        rows["steps"] = np.full(B, self.steps - 1, np.int64)
        rows["dt"] = np.full(B, float(self.context.dt))
        rows["duration"] = np.full(B, float(t_end))
        return EpisodeTable(rows=rows, arrays=arrays, order=tuple(order), nullable=frozenset(nullable),
                            link_pairs=self.context.link_pairs)


def nan_if_not_finite(x: np.ndarray) -> np.ndarray:
    """``x`` with every non-finite entry NaN (the ``None`` of a nullable column)."""
    x = np.asarray(x, float)
    return np.where(np.isfinite(x), x, np.nan)
