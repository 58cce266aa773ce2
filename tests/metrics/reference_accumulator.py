# Reference for tests/metrics/test_observers.py: the MetricsAccumulator of reformation.metrics.accumulate
# as of git HEAD 7aed489, before the observer redesign (verbatim below this header). The
# previous, independently tested implementation: the new observers must reproduce it bit for bit.

"""What a run is judged by, accumulated online: memory does not grow with run length.

Definitions (all per episode of the batch):

* ``min_clearance``: smallest agent-obstacle centre distance over the run, m;
  ``min_agent_separation``: smallest agent-agent distance.
* ``collisions``: number of (agent, obstacle) contacts, counted at onset, where the
  distance fell below the obstacle's collision radius; ``agent_collisions`` likewise
  for pairs of agents closer than ``agents.collision_radius``.
* ``time_in_protection``: per agent, time with an obstacle within the protection radius.
* formation error ``e_i = |p_i - p_leader - Delta_i|``: max and RMS over agents, their
  time averages, the peak, and the final max.
* settled: the first time ``max_i e_i <= settle_tolerance`` with every arc of A up; link
  events before it are the initial transient, counted apart.
* link events: an arc of A going down (break) or up (recovery); a link (unordered pair)
  is down while any of its arcs is. ``links_broken``: distinct links of A broken after
  settling; ``links_recovered``: of those, the ones up at the end.
* ``max_simultaneous_outage``: most arcs of A down at once after settling.
* ``infeasible_steps``: per agent, steps where the law reported no safe command (the
  barrier QP or the ORCA LP infeasible); never silently dropped.
* ``extra_links``: distinct arcs (receiver, sender) ever admitted that are not in A, agents
  and intruders alike; ``intruder_links``: those whose sender is an intruder.
* ``packets_lost``: arc-steps in range whose message was lost (counted apart from range
  breaks); ``packet_loss_rate``: their share of the arc-steps in range with a transmitting
  sender; ``max_simultaneous_loss``: most arcs in range but without a message at once
  (lost, or silent sender).
* ``recovery_time``: from the first break after settling to the moment every arc of A was
  up again for good; ``None`` if nothing broke or it never recovered.
* ``formation_restored``: final max error <= ``restore_tolerance`` and no arc down at the end.
* ``restore_time``: the time after which the max error stayed within ``restore_tolerance``.
"""

from __future__ import annotations

import numpy as np

from reformation.core.geometry import norm2

from reformation.core.spatial import NearestList, SelfPairList, use_tree
from reformation.core.links import links_down

__all__ = ["MetricsAccumulator"]


#: Sums over the steps the run takes: frames k < steps (the final frame's command is never applied).
_STEP_SUMS = ("collision_steps", "protection_steps", "avoid_steps", "effort", "path_length", "infeasible_steps")


class MetricsAccumulator:
    """Online metrics for ``B`` episodes; ``update`` once per step, ``finalize`` at the end."""

    def __init__(self, *, batch, n_agents, arcs, adjacency, link_of_arc, n_links, dt,
                 obstacle_radius, agent_radius, protection_radius, settle_tolerance, restore_tolerance,
                 search="auto", n_intruders=0):
        B, N, E = batch, n_agents, arcs.shape[0]
        self.arcs, self.adjacency, self.link_of_arc, self.n_links = arcs, adjacency, link_of_arc, n_links
        self.dt, self.obstacle_radius, self.agent_radius = dt, np.asarray(obstacle_radius, float), agent_radius
        self.protection_radius, self.settle_tol, self.restore_tol = protection_radius, settle_tolerance, restore_tolerance
        inf = np.full(B, np.inf)
        self.min_clearance, self.min_sep = inf.copy(), inf.copy()
        self.min_clearance_agent = np.full((B, N), np.inf)
        self.collisions = np.zeros(B, int)
        self.collision_steps = np.zeros(B, int)
        self.agent_collisions = np.zeros(B, int)
        self.in_collision = None
        self.in_agent_collision = None
        self.protection_steps = np.zeros((B, N), int)
        self.avoid_steps = np.zeros((B, N), int)
        self.effort = np.zeros((B, N))
        self.path_length = np.zeros((B, N))
        self.peak_error = np.zeros(B)
        self.sum_max_error = np.zeros(B)
        self.sum_rms_error = np.zeros(B)
        self.peak_error_after_settle = np.zeros(B)
        self.settle_time = np.full(B, np.nan)
        self.prev_up = None
        self.breaks = np.zeros((B, E), int)
        self.recoveries = np.zeros((B, E), int)
        self.transient_breaks = np.zeros((B, E), int)
        self.transient_recoveries = np.zeros((B, E), int)
        self.link_breaks = np.zeros((B, n_links), int)
        self.link_transient_breaks = np.zeros((B, n_links), int)
        self.max_outage = np.zeros(B, int)
        self.max_link_outage = np.zeros(B, int)
        self.first_break = np.full(B, np.nan)
        self.all_up_since = np.full(B, np.nan)
        # arcs of the link model that A does not contain (none for the whitelist rule; the
        # check is on the arcs themselves, so its cost is linear in the number of links)
        self.outside_A = (adjacency[arcs[:, 0], arcs[:, 1]] == 0 if E and adjacency is not None
                          else np.zeros(E, bool))
        self.extra = np.zeros((B, E), bool)
        self.extra_keys = np.zeros(0, np.int64)   # (episode, receiver, sender) ever admitted outside A
        self.n_senders = N + n_intruders
        self.n_agents = N
        # large swarms: distances through KD-trees (reformation.core.spatial), same values as dense
        M = len(self.obstacle_radius)
        self.tree_obstacles = use_tree(search, N, M)
        self.tree_agents = use_tree(search, N, N)
        self.pairs_iu = None if self.tree_agents else np.triu_indices(N, 1)
        self.nearest_list, self.pair_list = NearestList(skin=1.0), SelfPairList(skin=0.5)   # skins: measured
        self.collision_keys = np.zeros(0, np.int64)      # (episode, agent, obstacle) in contact
        self.agent_collision_keys = np.zeros(0, np.int64)  # (episode, i, j), i < j
        self.packets_lost = np.zeros(B, int)
        self.packets_sent = np.zeros(B, int)
        self.max_loss = np.zeros(B, int)
        self.infeasible_steps = np.zeros((B, N), int)
        self.within_since = np.full(B, np.nan)
        self.last_error = None
        self.steps = 0

    @property
    def settled(self) -> np.ndarray:
        return ~np.isnan(self.settle_time)

    def update(self, t, positions, obstacles, up, u_obs, velocity, error, *, lost=None, silent=None,
               admitted_extra=None, infeasible=None):
        """``positions`` (B,N,2), ``obstacles`` (B,M,2), ``up`` (B,E), ``u_obs``/``velocity``
        (B,N,2), ``error`` (B,N): the state at time ``t`` and the command applied from it;
        ``lost``/``silent`` (B,E) from communication and ``admitted_extra`` (pairs of episode,
        receiver, sender; senders ``>= N`` are intruders) from the open-trust admission."""
        # the step sums as they stand before this frame: finalize reports these, so the final
        # frame (whose command is never applied) does not count (docs/metrics.md, Conventions)
        self.before_last = {name: getattr(self, name).copy() for name in _STEP_SUMS}
        if lost is not None:
            self.packets_lost += lost.sum(axis=1)
            self.packets_sent += (up & ~silent).sum(axis=1)
            self.max_loss = np.maximum(self.max_loss, (lost | silent).sum(axis=1))
        if infeasible is not None:
            self.infeasible_steps += infeasible
        if admitted_extra is not None:
            keys = (admitted_extra.episode * self.n_agents + admitted_extra.i) * self.n_senders + admitted_extra.j
            self.extra_keys = np.union1d(self.extra_keys, keys)
        B, N = error.shape
        self.steps += 1
        # clearance and collisions
        if obstacles.shape[1] and self.tree_obstacles:
            self._obstacles_tree(positions, obstacles)
        elif obstacles.shape[1]:
            d = norm2(positions[:, :, None] - obstacles[:, None])      # (B,N,M)
            self.min_clearance_agent = np.minimum(self.min_clearance_agent, d.min(axis=2))
            self.min_clearance = np.minimum(self.min_clearance, d.min(axis=(1, 2)))
            hit = d < self.obstacle_radius[None, None]
            onset = hit if self.in_collision is None else hit & ~self.in_collision
            self.collisions += onset.sum(axis=(1, 2))
            self.collision_steps += hit.any(axis=(1, 2))
            self.in_collision = hit
            self.protection_steps += (d <= self.protection_radius).any(axis=2)
        if N > 1 and self.tree_agents:
            self._agents_tree(positions)
        elif N > 1:
            iu = self.pairs_iu
            x, y = positions[..., 0], positions[..., 1]            # gathers on 2-D arrays are faster
            dx, dy = x[:, iu[0]] - x[:, iu[1]], y[:, iu[0]] - y[:, iu[1]]
            pair = np.sqrt(dx * dx + dy * dy)                        # (B, N(N-1)/2)
            self.min_sep = np.minimum(self.min_sep, pair.min(axis=1))
            hit = pair < self.agent_radius
            onset = hit if self.in_agent_collision is None else hit & ~self.in_agent_collision
            self.agent_collisions += onset.sum(axis=1)
            self.in_agent_collision = hit
        push = norm2(u_obs)
        self.avoid_steps += push > 0
        self.effort += push * self.dt
        self.path_length += norm2(velocity) * self.dt
        # formation error
        emax = error.max(axis=1)
        self.peak_error = np.maximum(self.peak_error, emax)
        self.sum_max_error += emax
        self.sum_rms_error += np.sqrt((error ** 2).mean(axis=1))
        all_up = up.all(axis=1)
        settled_before = self.settled
        newly = ~settled_before & (emax <= self.settle_tol) & all_up
        self.settle_time = np.where(newly, t, self.settle_time)
        self.peak_error_after_settle = np.where(settled_before, np.maximum(self.peak_error_after_settle, emax), self.peak_error_after_settle)
        within = emax <= self.restore_tol
        self.within_since = np.where(within, np.where(np.isnan(self.within_since), t, self.within_since), np.nan)
        self.last_error = error
        # links (events counted against the previous step)
        link_down = links_down(up, self.link_of_arc, self.n_links)
        if self.prev_up is not None:
            rows = np.flatnonzero((self.prev_up != up).any(axis=1))     # link events are rare: only
            if rows.size:                                                # the episodes that have one
                prev, now = self.prev_up[rows], up[rows]
                broke, came = prev & ~now, ~prev & now
                lbroke = ~self.prev_link_down[rows] & link_down[rows]
                post = settled_before[rows, None]
                self.breaks[rows] += broke & post
                self.recoveries[rows] += came & post
                self.transient_breaks[rows] += broke & ~post
                self.transient_recoveries[rows] += came & ~post
                self.link_breaks[rows] += lbroke & post
                self.link_transient_breaks[rows] += lbroke & ~post
                first = settled_before[rows] & broke.any(axis=1) & np.isnan(self.first_break[rows])
                self.first_break[rows] = np.where(first, t, self.first_break[rows])
        self.all_up_since = np.where(all_up, np.where(np.isnan(self.all_up_since), t, self.all_up_since), np.nan)
        outage = (~up).sum(axis=1)
        self.max_outage = np.where(settled_before, np.maximum(self.max_outage, outage), self.max_outage)
        self.max_link_outage = np.where(settled_before, np.maximum(self.max_link_outage, link_down.sum(axis=1)), self.max_link_outage)
        self.prev_up, self.prev_link_down = up, link_down
        if self.outside_A.any():
            self.extra |= up & self.outside_A[None]

    def _obstacles_tree(self, positions, obstacles):
        """Clearance, contacts and protection time from each agent's nearest obstacle and the
        pairs within the largest collision radius, through a neighbour list (exact: the same
        distances as the dense path, see :class:`reformation.core.spatial.NearestList`)."""
        B, N, M = positions.shape[0], positions.shape[1], obstacles.shape[1]
        near, close = self.nearest_list.update(positions, obstacles, float(self.obstacle_radius.max()))
        self.min_clearance_agent = np.minimum(self.min_clearance_agent, near)
        self.min_clearance = np.minimum(self.min_clearance, near.min(axis=1))
        self.protection_steps += near <= self.protection_radius
        hit = close.distance < self.obstacle_radius[close.j]
        keys = close.key(N, M)[hit]                                                # sorted
        self._count_onsets(keys, self.collision_keys, self.collisions, N * M)
        self.collision_steps += np.bincount(close.episode[hit], minlength=B) > 0
        self.collision_keys = keys

    def _agents_tree(self, positions):
        """Smallest separation and agent contacts from the pairs within
        ``max(agent_radius, smallest separation so far)``: every pair that can lower the
        minimum or be in contact is among them (a neighbour list; the first step finds each
        agent's nearest neighbour with a KD-tree)."""
        B, N = positions.shape[:2]
        if not np.isfinite(self.min_sep).all():
            from scipy.spatial import cKDTree
            for b in range(B):
                _, j = cKDTree(positions[b]).query(positions[b], k=2)
                self.min_sep[b] = min(self.min_sep[b], norm2(positions[b, j[:, 1]] - positions[b]).min())
        pairs = self.pair_list.pairs(positions, max(self.agent_radius, float(self.min_sep.max())))
        if len(pairs):
            low = np.full(B, np.inf)
            np.minimum.at(low, pairs.episode, pairs.distance)
            self.min_sep = np.minimum(self.min_sep, low)
        hit = pairs.distance < self.agent_radius
        keys = pairs.key(N, N)[hit]
        self._count_onsets(keys, self.agent_collision_keys, self.agent_collisions, N * N)
        self.agent_collision_keys = keys

    @staticmethod
    def _count_onsets(keys, previous, counter, per_episode):
        """Add to ``counter`` (B,) the contacts in ``keys`` that were not in ``previous``."""
        if len(keys):
            onset = ~np.isin(keys, previous, assume_unique=True)
            counter += np.bincount(keys[onset] // per_episode, minlength=len(counter))

    def finalize(self, t_end, link_pairs) -> list[dict]:
        """One metrics dict per episode (plain Python types, JSON-ready)."""
        for name, value in getattr(self, "before_last", {}).items():
            setattr(self, name, value)
        out = []
        pairs_txt = [f"{i + 1}-{j + 1}" for i, j in link_pairs]
        B = len(self.min_clearance)
        episode_of = self.extra_keys // (self.n_agents * self.n_senders)
        extra_episode = np.bincount(episode_of, minlength=B)
        intruder_episode = np.bincount(episode_of[self.extra_keys % self.n_senders >= self.n_agents], minlength=B)
        for b in range(len(self.min_clearance)):
            final_error = float(self.last_error[b].max()) if self.last_error is not None else 0.0
            arcs_down = int((~self.prev_up[b]).sum()) if self.prev_up is not None else 0
            n_links_down = int(self.prev_link_down[b].sum()) if self.prev_up is not None else 0
            broken = self.link_breaks[b] > 0
            recovered = broken & ~self.prev_link_down[b]
            first = self.first_break[b]
            rec = None
            if not np.isnan(first) and arcs_down == 0:
                rec = float(self.all_up_since[b] - first)
            # per-link sums of the arcs' events (bincount: linear in the number of arcs)
            arc_breaks = np.bincount(self.link_of_arc, self.breaks[b], minlength=self.n_links)
            arc_recoveries = np.bincount(self.link_of_arc, self.recoveries[b], minlength=self.n_links)
            down = self.prev_link_down[b] if self.prev_up is not None else np.zeros(self.n_links, bool)
            link_events = {
                name: {
                    "breaks": int(self.link_breaks[b, k]),
                    "arc_breaks": int(arc_breaks[k]),
                    "arc_recoveries": int(arc_recoveries[k]),
                    "transient_breaks": int(self.link_transient_breaks[b, k]),
                    "down_at_end": bool(down[k]),
                }
                for k, name in enumerate(pairs_txt)
            }
            restored = final_error <= self.restore_tol and arcs_down == 0
            within = self.within_since[b]
            out.append({
                "min_clearance": _num(self.min_clearance[b]),
                "min_clearance_per_agent": [_num(x) for x in self.min_clearance_agent[b]],
                "min_agent_separation": _num(self.min_sep[b]),
                "collisions": int(self.collisions[b]),
                "collision_time": float(self.collision_steps[b] * self.dt),
                "agent_collisions": int(self.agent_collisions[b]),
                "time_in_protection": [float(x * self.dt) for x in self.protection_steps[b]],
                "avoidance_active_steps": [int(x) for x in self.avoid_steps[b]],
                "intervention_effort": [float(x) for x in self.effort[b]],
                "path_length": [float(x) for x in self.path_length[b]],
                "settle_time": _num(self.settle_time[b]),
                "peak_formation_error": float(self.peak_error[b]),
                "peak_formation_error_after_settle": float(self.peak_error_after_settle[b]),
                "final_formation_error": final_error,
                "mean_formation_error_max": float(self.sum_max_error[b] / self.steps),
                "mean_formation_error_rms": float(self.sum_rms_error[b] / self.steps),
                "links_broken": int(broken.sum()),
                "link_break_events": int(self.link_breaks[b].sum()),
                "arc_break_events": int(self.breaks[b].sum()),
                "links_recovered": int(recovered.sum()),
                "transient_link_breaks": int(self.link_transient_breaks[b].sum()),
                "links_down_at_end": n_links_down,
                "arcs_down_at_end": arcs_down,
                "max_simultaneous_outage": int(self.max_outage[b]),
                "max_simultaneous_link_outage": int(self.max_link_outage[b]),
                "extra_links": int(self.extra[b].sum()) + int(extra_episode[b]),
                "intruder_links": int(intruder_episode[b]),
                "packets_lost": int(self.packets_lost[b]),
                "packet_loss_rate": float(self.packets_lost[b] / self.packets_sent[b]) if self.packets_sent[b] else 0.0,
                "max_simultaneous_loss": int(self.max_loss[b]),
                "infeasible_steps": [int(x) for x in self.infeasible_steps[b]],
                "formation_restored": bool(restored),
                "recovery_time": rec,
                "restore_time": None if np.isnan(within) else float(within),
                "link_events": link_events,
                "steps": int(self.steps - 1),
                "dt": float(self.dt),
                "duration": float(t_end),
            })
        return out


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else x
