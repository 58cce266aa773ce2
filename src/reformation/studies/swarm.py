"""Large-swarm scenarios: a lattice formation on a sparse graph crossed by moving obstacles.

:func:`lattice_swarm` builds a :class:`~reformation.config.scenario.Scenario` with ``N`` agents on a
square lattice (spacing ``spacing``), each linked to its right, upper and upper-right
neighbours (both directions), so about three links (six arcs) per agent, and ``M`` obstacles in
linear motion with random headings. The leader sits at the lattice centre and listens to
nobody; the graph is given as ``formation.arcs`` (no ``N x N`` matrix is ever built). The
leader moves at (0.1, 0.1) m/s and broadcasts that velocity (``formation.feedforward``):
without it the motion reaches the lattice only by diffusion through eq. (2), and the links
around the leader stretch past R_c and break (7 links within 20 s with no obstacles, at
N = 400 as at N = 1,100; none with feed-forward; ``tests/test_swarm.py``).

It is the workload of ``benchmarks/bench_swarm.py`` and of the large-swarm equivalence tests.
"""

from __future__ import annotations

import numpy as np

from reformation.config.scenario import Scenario, parse_scenario
from reformation.config.validation import InputError

__all__ = ["lattice_swarm"]


def _count(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InputError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def lattice_swarm(n_agents: int, n_obstacles: int, *, seed: int = 0, spacing: float = 2.0,
                  obstacle_speed: tuple = (0.1, 0.5), duration: float = 10.0, law: str = "paper",
                  feedforward: bool = True, extra: dict | None = None) -> Scenario:
    """A swarm of ``n_agents`` on a lattice with ``n_obstacles`` linear obstacles.

    Parameters
    ----------
    n_agents : int
        ``N >= 2``; the lattice has ``ceil(sqrt(N))`` columns, filled row by row.
    n_obstacles : int
        ``M >= 0`` obstacles, uniform over the lattice's bounding box (plus one spacing),
        headings uniform, speeds uniform in ``obstacle_speed``, m/s.
    seed : int
        Seed of the obstacle draws and of ``simulation.seed``.
    spacing : float
        Lattice spacing, m; the communication range is ``1.6 * spacing`` (the diagonal
        links are ``1.41 * spacing`` long).
    duration : float
        Simulated time, s (dt = 0.05 s).
    law : str
        Avoidance law.
    feedforward : bool
        Broadcast the leader's reference velocity to the followers (see above).
    extra : dict, optional
        Further tables merged into the scenario (e.g. ``{"sensing": {"noise_std": 0.01}}``);
        a list (``{"intruders": [...]}``) replaces that array of tables.

    Examples
    --------
    >>> s = lattice_swarm(9, 2)
    >>> s.agents.count, len(s.obstacles), len(s.formation.arcs)
    (9, 2, 26)
    """
    n = _count("n_agents", n_agents, 2)
    m = _count("n_obstacles", n_obstacles, 0)
    _count("seed", seed, 0)
    if not spacing > 0:
        raise InputError(f"spacing must be > 0; got {spacing!r}")
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    grid = np.stack([idx % cols, idx // cols], axis=1)
    pos = grid * float(spacing)
    leader = int(np.argmin(np.abs(grid - grid.mean(axis=0)).sum(axis=1)))
    # links of agent k to its right, upper and upper-right neighbours, in the order (k, direction)
    step = np.array([(1, 0), (0, 1), (1, 1)])
    tx, ty = grid[:, :1] + step[:, 0], grid[:, 1:] + step[:, 1]          # (N, 3) neighbour cells
    target = ty * cols + tx
    on = (tx < cols) & (target < n)                                       # the cell holds an agent
    links = np.stack([np.broadcast_to(idx[:, None], on.shape)[on], target[on]], axis=1)
    both = np.stack([links, links[:, ::-1]], axis=1).reshape(-1, 2)      # (a, b) then (b, a)
    arcs = both[both[:, 0] != leader]                                     # (receiver, sender)
    rng = np.random.default_rng(seed)
    lo, hi = pos.min(axis=0) - spacing, pos.max(axis=0) + spacing
    o_pos = rng.uniform(lo, hi, (m, 2))
    heading = rng.uniform(0, 2 * np.pi, m)
    speed = rng.uniform(*obstacle_speed, m)
    o_vel = np.stack([np.cos(heading), np.sin(heading)], axis=1) * speed[:, None]
    raw = {
        "name": f"lattice-swarm-{n}x{m}",
        "description": f"{n} agents on a lattice, sparse graph (about 3 links per agent), {m} linear obstacles",
        "simulation": {"dt": 0.05, "duration": float(duration), "seed": int(seed)},
        "agents": {"positions": pos, "offsets": pos - pos[leader], "leader": leader + 1,
                   "collision_radius": 0.1},
        "formation": {"gain": 1.0, "arcs": arcs + 1, "feedforward": bool(feedforward)},
        "leader": {"motion": "constant_velocity", "velocity": [0.1, 0.1]},
        "sensing": {"detection_radius": 1.0, "sampling_period": 0.1},
        "avoidance": {"law": law},
        "topology": {"comm_range": 1.6 * float(spacing)},
        "obstacles": [{"motion": "linear", "position": p, "velocity": v, "collision_radius": 0.2}
                      for p, v in zip(o_pos.tolist(), o_vel.tolist())],
    }
    for table, values in (extra or {}).items():
        # tables are merged key by key; lists of tables ([[failures]], [[intruders]], ...) replace
        raw[table] = {**raw.get(table, {}), **values} if isinstance(values, dict) else values
    return parse_scenario(raw)
