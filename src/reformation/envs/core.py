"""The engine behind the learning environments: B episodes of a scenario, stepped in one call.

:class:`FormationBatch` wraps :func:`reformation.sim.step.step`. Each step the engine
computes what the paper's controller would do (eq. (2) over the links up, the leader's
drive, the avoidance law on the perceived obstacles); the **action** is a velocity
correction added to it (``action_mode = "correction"``, the default: the zero action is the
paper's controller, exactly) or the whole velocity (``action_mode = "velocity"``), in m/s,
before the dynamics. Actions outside ``[-max_action, max_action]`` per component are clipped
to it (as Gymnasium's ``ClipAction`` would); ``info["clipped"]`` counts the components that
were.

Observation of agent ``i`` (a flat ``float32`` vector, ``obs_dim = 4 + 5 K + 5 M + 3 S``):

* ``e_i`` (2): its formation error, ``xi_i - xi_leader`` with ``xi = p - Delta`` (m; with
  several formations, from its own leader);
* ``v_i`` (2): its velocity over the last step (m/s; 0 at reset);
* per in-neighbour ``j`` of ``i`` in A (``K`` slots, the largest in-degree, senders in
  increasing order, unused slots zero): ``p_j - p_i`` (2), ``v_j - v_i`` (2) and the link's
  state ``a'_ij(k)`` (1: up, in range; 0: down, and the relative values are then zeroed);
* per obstacle (``M`` slots, the scenario's order): the perceived relative position
  ``\\hat p_o - p_i`` (2) and velocity ``\\hat v_o`` (2) (eq. (3) estimates, or the truth under
  ``sensing.mode = "oracle"``), and whether it is perceived (1), zeroed when not;
* walls (``S`` slots, ``wall_slots``: default the number of walls, at most 4; none without
  walls): the perceived points of the ``S`` nearest walls within the detection radius, as
  the laws perceive them (:func:`reformation.core.walls.wall_perception`: each wall's nearest
  surface point, exactly, at every step), nearest first (ties in the walls' order): ``q - p_i``
  (2) and a mask (1: a wall point in this slot; 0: none, the slot zero).

Reward of agent ``i`` per step (its terms in ``info``):

``r_i = -(w_error |e_i| + w_clearance max(0, 1 - d_i / r_p) + w_collision c_i + w_link b_i)``

with ``d_i`` the distance to the nearest obstacle, ``r_p`` the law's protection radius (or
the detection radius), ``c_i`` 1 while agent ``i`` is in contact with an obstacle (closer
than the obstacle's ``collision_radius``: a contact of the ``collisions`` metric), ``b_i`` the number of its links of A that are down. Defaults
``w_error = 1``, ``w_clearance = 1``, ``w_collision = 10``, ``w_link = 0.1``.

An episode **terminates** at the first agent-obstacle contact (``terminate_on_collision``,
default on) and is **truncated** after ``simulation.steps`` steps (the scenario's duration).

Each episode runs on its own clock (``state.k`` is ``(B,)``), so :meth:`reset` of some
episodes leaves the others where they are; the episodes' randomness (sensing noise, missed
samples, packet loss) comes from one generator seeded at :meth:`reset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reformation.config.scenario import Scenario, load_scenario
from reformation.config.validation import InputError

__all__ = ["FormationBatch", "RewardWeights", "ACTION_MODES"]

ACTION_MODES = ("correction", "velocity")
MAX_WALL_SLOTS = 4        # the default wall slots: the number of walls, at most this


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring)."""

    error: float = 1.0
    clearance: float = 1.0
    collision: float = 10.0
    link: float = 0.1


def _scenario(scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return load_scenario(scenario)
    raise InputError(f"scenario must be a built-in name, a .toml path or a Scenario; got {scenario!r}")


class FormationBatch:
    """``batch`` episodes of ``scenario`` for a learning environment (module docstring).

    Parameters
    ----------
    scenario : str or Scenario
        A built-in name, a scenario file, or a loaded scenario.
    batch : int
        Episodes stepped together.
    action_mode : {"correction", "velocity"}
    max_action : float
        Bound on each action component, m/s (default: ``agents.max_speed`` if set, else 1).
    reward : RewardWeights or dict
    terminate_on_collision : bool
    overrides : dict, optional
        Dotted scenario keys set first (as ``reformation run --set``).
    """

    def __init__(self, scenario="paper-linear", batch: int = 1, *, action_mode: str = "correction",
                 max_action: float | None = None, reward=None, terminate_on_collision: bool = True,
                 overrides: dict | None = None, wall_slots: int | None = None):
        from reformation.config.scenario import with_overrides
        from reformation.sim.model import build_model
        from reformation.topology.checks import check_formation

        s = _scenario(scenario)
        if overrides:
            s = with_overrides(s, overrides)
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise InputError(f"batch must be an integer >= 1; got {batch!r}")
        if action_mode not in ACTION_MODES:
            raise InputError(f"action_mode must be one of {', '.join(ACTION_MODES)}; got {action_mode!r}")
        if max_action is None:
            max_action = s.agents.max_speed if s.agents.max_speed is not None else 1.0
        if isinstance(max_action, bool) or not isinstance(max_action, (int, float)) or not np.isfinite(max_action) \
                or max_action <= 0:
            raise InputError(f"max_action must be a finite number > 0 (m/s); got {max_action!r}")
        if isinstance(reward, dict):
            unknown = set(reward) - set(RewardWeights.__dataclass_fields__)
            if unknown:
                raise InputError(f"reward has unknown terms {sorted(unknown)} (terms: error, clearance, collision, link)")
            reward = RewardWeights(**reward)
        check_formation(s)
        self.scenario = s
        self.batch = int(batch)
        self.action_mode = action_mode
        self.max_action = float(max_action)
        self.weights = reward or RewardWeights()
        self.terminate_on_collision = bool(terminate_on_collision)
        self.model = build_model(s, self.batch)
        if self.model.pair_sensing:
            raise InputError("scenario must use dense sensing for a learning environment "
                             "(simulation.neighbor_search = 'dense'); got a KD-tree swarm")
        m = self.model
        self.n_agents = s.agents.count
        self.n_obstacles = m.obstacles.count
        recv, send = m.arcs[:, 0], m.arcs[:, 1]
        self.k_slots = int(np.bincount(recv, minlength=self.n_agents).max()) if len(recv) else 0
        order = np.lexsort((send, recv))
        slot = np.zeros(len(recv), np.int64)
        for a, e in enumerate(order):                      # the rank of each arc among its receiver's
            slot[e] = a - np.searchsorted(recv[order], recv[e])
        self._arc_slot = slot
        n_walls = m.walls.count if m.walls else 0
        if wall_slots is None:
            wall_slots = min(n_walls, MAX_WALL_SLOTS)
        if isinstance(wall_slots, bool) or not isinstance(wall_slots, (int, np.integer)) or wall_slots < 0:
            raise InputError(f"wall_slots must be an integer >= 0 (wall points observed per agent); got {wall_slots!r}")
        self.wall_slots = int(wall_slots) if n_walls else 0
        self.obs_dim = 4 + 5 * self.k_slots + 5 * self.n_obstacles + 3 * self.wall_slots
        self.steps = s.simulation.steps
        law = m.law
        self.protection = law.protection_radius if law.protection_radius is not None else s.sensing.detection_radius
        self.contact = np.asarray([o.collision_radius for o in s.obstacles], float)   # as the collisions metric
        self.state = None
        self.velocity = np.zeros((self.batch, self.n_agents, 2))
        self.rng = np.random.default_rng(s.simulation.seed)
        self._last = None

    # --- episodes ------------------------------------------------------------------------

    def reset(self, seed: int | None = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Start the episodes of ``mask`` (default all) afresh; ``seed`` reseeds the generator
        (default at the first reset: ``simulation.seed``, so a zero action reproduces
        :func:`reformation.simulate`). Returns the observations ``(B, N, obs_dim)``."""
        from reformation.sim.model import initial_state
        from reformation.sim.step import where_episodes

        if seed is not None:
            self.rng = np.random.default_rng(seed)
        fresh = initial_state(self.model)
        fresh = _with_clock(fresh, np.zeros(self.batch, np.int64))
        if mask is None or self.state is None:
            self.state = fresh
            self.velocity = np.zeros((self.batch, self.n_agents, 2))
        else:
            mask = np.asarray(mask, bool)
            st = self.state
            self.state = _with_clock(type(st)(
                k=st.k, body=where_episodes(mask, fresh.body, st.body),
                links=where_episodes(mask, fresh.links, st.links),
                sensing=where_episodes(mask, fresh.sensing, st.sensing),
                comm=_merge_comm(mask, fresh.comm, st.comm),
                velocity=None if st.velocity is None else np.where(mask[:, None, None], 0.0, st.velocity)),
                np.where(mask, 0, st.k))
            self.velocity = np.where(mask[:, None, None], 0.0, self.velocity)
        self._last = self._perceive()
        return self.observe()

    def step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One step of every episode with ``action`` ``(B, N, 2)``; returns ``(obs (B, N, D),
        reward (B, N), terminated (B,), truncated (B,), info)``."""
        from reformation.sim.step import step

        if self.state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, float)
        if a.shape != (self.batch, self.n_agents, 2):
            raise InputError(f"action must have shape ({self.batch}, {self.n_agents}, 2); got {a.shape}")
        if not np.isfinite(a).all():
            raise InputError("action must be finite; got NaN or inf")
        clipped = int((np.abs(a) > self.max_action).sum())
        if clipped:
            a = np.clip(a, -self.max_action, self.max_action)
        nxt, info = step(self.state, self.model, self.rng, action=a, replace=self.action_mode == "velocity")
        self.state = nxt
        self.velocity = info.velocity
        self._last = self._perceive()
        reward, terms = self.reward()
        contact = terms["contact"].any(axis=1)
        terminated = contact if self.terminate_on_collision else np.zeros(self.batch, bool)
        truncated = (np.asarray(self.state.k) >= self.steps) & ~terminated
        return self.observe(), reward, terminated, truncated, {"clipped": clipped, **terms,
                                                               "t": np.asarray(self.state.k) * self.model.dt}

    # --- observation and reward ------------------------------------------------------------

    def _perceive(self):
        """What the agents perceive at the current state (the sensing state is not advanced)."""
        from reformation.core import sensing as sensing_mod
        from reformation.core.tracks import evaluate

        s, st = self.scenario, self.state
        t = np.asarray(st.k) * self.model.dt
        obs_pos, obs_vel = evaluate(self.model.obstacles, t)
        if s.sensing.mode == "oracle":
            per = sensing_mod.oracle(st.positions, obs_pos, obs_vel, detection_radius=s.sensing.detection_radius)
        else:
            per = sensing_mod.perceive(st.sensing, t)
        return obs_pos, per

    def observe(self) -> np.ndarray:
        """``(B, N, obs_dim)`` float32 (module docstring)."""
        m, st = self.model, self.state
        B, N, K, M = self.batch, self.n_agents, self.k_slots, self.n_obstacles
        p, v = st.positions, self.velocity
        xi = p - m.offsets[None]
        out = np.zeros((B, N, self.obs_dim))
        out[..., 0:2] = xi - (xi[:, m.leader_of] if m.several else xi[:, m.leader:m.leader + 1])
        out[..., 2:4] = v
        if K:
            recv, send = m.arcs[:, 0], m.arcs[:, 1]
            up = st.links.up                                       # (B, E)
            rel_p = (p[:, send] - p[:, recv]) * up[..., None]
            rel_v = (v[:, send] - v[:, recv]) * up[..., None]
            nb = np.zeros((B, N, K, 5))
            nb[:, recv, self._arc_slot, 0:2] = rel_p
            nb[:, recv, self._arc_slot, 2:4] = rel_v
            nb[:, recv, self._arc_slot, 4] = up
            out[..., 4:4 + 5 * K] = nb.reshape(B, N, 5 * K)
        if M:
            _, per = self._last
            known = per.known[..., :M, None]                       # (B, N, M, 1); the obstacles only
            ob = np.concatenate([(per.position[:, :, :M] - p[:, :, None]) * known, per.velocity[:, :, :M] * known,
                                 known], axis=-1)
            out[..., 4 + 5 * K:4 + 5 * K + 5 * M] = ob.reshape(B, N, 5 * M)
        if self.wall_slots:
            out[..., 4 + 5 * K + 5 * M:] = self.wall_observation(p).reshape(B, N, 3 * self.wall_slots)
        return out.astype(np.float32)

    def wall_observation(self, p: np.ndarray) -> np.ndarray:
        """``(B, N, S, 3)``: per agent, the ``S = wall_slots`` nearest perceived wall points
        within the detection radius, nearest first: ``q - p_i`` (2) and a mask (1); empty
        slots zero (module docstring)."""
        from reformation.core.walls import wall_perception

        S = self.wall_slots
        q, known = wall_perception(p, self.model.walls, self.scenario.sensing.detection_radius)   # (B, N, W, 2)
        rel = q - p[:, :, None]
        dist = np.where(known, np.hypot(rel[..., 0], rel[..., 1]), np.inf)
        order = np.argsort(dist, axis=-1, kind="stable")[..., :S]                               # (B, N, <=S)
        take = np.take_along_axis(known, order, axis=-1)
        out = np.zeros((*p.shape[:2], S, 3))
        k = order.shape[-1]
        out[..., :k, 0:2] = np.take_along_axis(rel, order[..., None], axis=-2) * take[..., None]
        out[..., :k, 2] = take
        return out

    def reward(self) -> tuple[np.ndarray, dict]:
        """``(reward (B, N), terms)`` of the current state (module docstring)."""
        from reformation.core.links import links_down

        m, st, w = self.model, self.state, self.weights
        p = st.positions
        xi = p - m.offsets[None]
        err = np.linalg.norm(xi - (xi[:, m.leader_of] if m.several else xi[:, m.leader:m.leader + 1]), axis=-1)
        obs_pos, _ = self._last
        if self.n_obstacles:
            d_all = np.linalg.norm(p[:, :, None] - obs_pos[:, None], axis=-1)   # (B, N, M)
            d = d_all.min(axis=-1)
            contact = (d_all < self.contact[None, None]).any(axis=-1)
            near = np.maximum(0.0, 1.0 - d / self.protection)
        else:
            d = np.full(err.shape, np.inf)
            contact = np.zeros(err.shape, bool)
            near = np.zeros(err.shape)
        broken = np.zeros(err.shape)
        if len(m.arcs):
            down = ~st.links.up                                    # (B, E): arcs of A down
            np.add.at(broken, (slice(None), m.arcs[:, 0]), down.astype(float))
        r = -(w.error * err + w.clearance * near + w.collision * contact + w.link * broken)
        return r, {"formation_error": err, "clearance": d, "contact": contact, "links_down": broken}

    def render(self, episode: int = 0, size=(480, 480)) -> np.ndarray:
        """An ``(H, W, 3)`` ``uint8`` frame of one episode (:func:`reformation.outputs.frames.frame_rgb`)."""
        from reformation.core.links import links_down
        from reformation.outputs.frames import frame_rgb

        m, st = self.model, self.state
        up = ~links_down(st.links.up[episode:episode + 1], m.link_of_arc, len(m.link_pairs))[0]
        obs_pos, _ = self._last
        headings = st.body.headings[episode] if st.body.headings is not None else None
        t = float(np.asarray(st.k).reshape(-1)[min(episode, np.size(st.k) - 1)] * m.dt)
        return frame_rgb(st.positions[episode], m.link_pairs, up, obs_pos[episode], leader=m.leader_of,
                         protection_radius=self.protection, headings=headings,
                         title=f"{self.scenario.name}  t = {t:.2f} s", size=size)


def _with_clock(state, k):
    import dataclasses

    return dataclasses.replace(state, k=k)


def _merge_comm(mask, fresh, old):
    """The communication state with the episodes of ``mask`` fresh: its delay history has
    the ring axis first and the batch second."""
    import dataclasses

    from reformation.sim.step import where_episodes

    merged = where_episodes(mask, fresh, old)
    hist = np.where(mask[None, :, None, None], fresh.history, old.history)
    return dataclasses.replace(merged, history=hist, k=old.k)
