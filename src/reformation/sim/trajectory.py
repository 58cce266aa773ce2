"""The recorded run: one :class:`Trajectory` type, its file schema, and its recorder.

Schema (version 1), the arrays of ``trajectory.npz``; ``T`` recorded steps (every
``simulation.record_every``-th and the last), ``B`` episodes, ``N`` agents, ``M`` obstacles,
``E`` arcs of A, ``L`` links (unordered pairs):

==================  =============  ==========================================================
key                 shape          meaning
==================  =============  ==========================================================
``schema_version``  ()             1
``t``               (T,)           time, s
``positions``       (T, B, N, 2)   the agents' controlled points, m
``obstacles``       (T, B, M, 2)   true obstacle positions, m
``up``              (T, B, E)      ``A'(k)`` on the arcs of A
``u_obs``           (T, B, N, 2)   the avoidance push, m/s
``error``           (T, B, N)      formation error ``|p_i - p_leader - Delta_i|``, m
``arcs``            (E, 2)         (receiver, sender), 0-based
``offsets``         (N, 2)         ``Delta_i``, m
``leader``          ()             the leader, 0-based (several formations: the first)
``leader_of``       (N,)           each agent's leader, 0-based: only with several formations
``link_pairs``      (L, 2)         the links, ``i < j``, 0-based
``link_of_arc``     (E,)           the link of each arc
``headings``        (T, B, N)      rad, only where the dynamics has headings (unicycle)
``velocities``      (T, B, N, 2)   m/s, only where the dynamics keeps a velocity
                                   (double integrator, unicycle)
``wall_points``     (P, 2)         the walls' points, wall after wall, m (only with walls)
``wall_first``      (W,)           the index of each wall's first point in ``wall_points``
``wall_solid``      (W,)           bool: a polygon (solid; its ring closes implicitly)
``wall_thickness``  (W,)           m
==================  =============  ==========================================================

A file without ``schema_version`` was written before the schema had a number; its arrays
are those of version 1. A file of a newer version is refused with a clear error.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from reformation.config.validation import InputError
from reformation.core.files import atomic_write_bytes

__all__ = ["SCHEMA_VERSION", "Trajectory", "TrajectoryRecorder"]

SCHEMA_VERSION = 1
_OPTIONAL = ("headings", "velocities")
_WALLS = ("wall_points", "wall_first", "wall_solid", "wall_thickness")


@dataclass(frozen=True)
class Trajectory(Mapping):
    """The arrays of one recorded run (see the module docstring for shapes).

    A read-only mapping too (``traj["positions"]``, ``dict(traj)``), as the trajectory was a
    dict before it had a type.
    """

    t: np.ndarray
    positions: np.ndarray
    obstacles: np.ndarray
    up: np.ndarray
    u_obs: np.ndarray
    error: np.ndarray
    arcs: np.ndarray
    offsets: np.ndarray
    leader: np.ndarray
    link_pairs: np.ndarray
    link_of_arc: np.ndarray
    headings: np.ndarray | None = None
    velocities: np.ndarray | None = None
    wall_points: np.ndarray | None = None
    wall_first: np.ndarray | None = None
    wall_solid: np.ndarray | None = None
    wall_thickness: np.ndarray | None = None
    leader_of: np.ndarray | None = None      # (N,) each agent's leader; only with several formations

    def walls(self) -> list[tuple[np.ndarray, bool, float]]:
        """Each wall as ``(points (P_w, 2), solid, thickness)`` (``[]``: no walls)."""
        if self.wall_points is None:
            return []
        ends = [*self.wall_first[1:].tolist(), len(self.wall_points)]
        return [(self.wall_points[a:b], bool(s), float(h))
                for a, b, s, h in zip(self.wall_first.tolist(), ends, self.wall_solid, self.wall_thickness)]

    def _keys(self) -> list[str]:
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def save(self, path) -> bytes:
        """Write ``path`` (``.npz``, compressed) through a temporary file renamed into place, so
        an interrupted save leaves no half-written file. Returns the bytes written."""
        data = self.to_bytes()
        atomic_write_bytes(Path(path), data)
        return data

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, schema_version=np.asarray(SCHEMA_VERSION), **dict(self))
        return buf.getvalue()

    @classmethod
    def load(cls, path) -> "Trajectory":
        """Read a ``trajectory.npz`` written by :meth:`save` (or by an earlier version)."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"trajectory file {str(path)!r} does not exist")
        with np.load(path) as z:
            version = int(z["schema_version"]) if "schema_version" in z.files else 1
            if version > SCHEMA_VERSION:
                raise InputError(f"trajectory file {str(path)!r} has schema_version {version}; this reformation "
                                 f"reads up to {SCHEMA_VERSION} (upgrade reformation)")
            names = [f.name for f in fields(cls)]
            missing = [k for k in names if k not in _OPTIONAL and k not in _WALLS and k != "leader_of"
                       and k not in z.files]
            if missing:
                raise InputError(f"trajectory file {str(path)!r} must hold the arrays {', '.join(missing)}; "
                                 f"got only {', '.join(sorted(z.files))}")
            return cls(**{k: z[k] for k in names if k in z.files})


class TrajectoryRecorder:
    """The observer that records every ``every``-th step and the last one (``steps``)."""

    def __init__(self, model, *, every: int, steps: int):
        self.model, self.every, self.steps = model, every, steps
        self.rows: dict[str, list] = {k: [] for k in ("t", "positions", "obstacles", "up", "u_obs", "error",
                                                      *_OPTIONAL)}

    def update(self, k: int, state, info, error: np.ndarray) -> None:
        """Record step ``k``: ``state`` before the step, ``info`` what it computed."""
        if k % self.every and k != self.steps:
            return
        rows = self.rows
        rows["t"].append(info.t)
        rows["positions"].append(state.positions)
        rows["obstacles"].append(info.obstacle_pos)
        rows["up"].append(info.up)
        rows["u_obs"].append(info.u_obs)
        rows["error"].append(error)
        for key in _OPTIONAL:
            value = getattr(state.body, key)
            if value is not None:
                rows[key].append(value)

    def finalize(self) -> Trajectory:
        m = self.model
        arrays = {k: np.asarray(v) for k, v in self.rows.items() if v}
        walls = getattr(m, "walls", None)
        if walls:
            sizes = [len(v) for v in walls.vertices]
            arrays.update(wall_points=np.concatenate(walls.vertices), wall_first=np.cumsum([0, *sizes[:-1]]),
                          wall_solid=np.asarray(walls.solid), wall_thickness=2.0 * walls.half_thickness)
        if getattr(m, "formation_of", None) is not None:         # several formations
            arrays["leader_of"] = np.asarray(m.leader_of)
        return Trajectory(arcs=m.arcs, offsets=m.offsets, leader=np.asarray(m.leader), link_pairs=m.link_pairs,
                          link_of_arc=m.link_of_arc, **arrays)
