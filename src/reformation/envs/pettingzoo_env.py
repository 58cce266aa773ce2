"""A PettingZoo ``ParallelEnv``: one agent per formation member (``agent_1``, ...).

Observations, actions, reward, terminations and truncations are those of
:class:`reformation.envs.core.FormationBatch` with one episode: each agent sees its own
row and acts with its own 2-vector (a velocity correction, m/s, or the whole velocity).
When the episode ends (a collision, or the scenario's duration) every agent is done and
``agents`` becomes empty, as PettingZoo expects.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from reformation.envs.core import FormationBatch

__all__ = ["FormationParallelEnv", "parallel_env"]


class FormationParallelEnv(ParallelEnv):
    """See the module docstring; ``options`` go to :class:`~reformation.envs.core.FormationBatch`."""

    metadata = {"name": "reformation_formation_v0", "render_modes": ["rgb_array"], "is_parallelizable": True,
                "render_fps": 20}

    def __init__(self, scenario="paper-linear", render_mode: str | None = None, **options):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            from reformation.config.validation import InputError

            raise InputError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.core = FormationBatch(scenario, 1, **options)
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i + 1}" for i in range(self.core.n_agents)]
        self.agents = []
        self._obs_space = spaces.Box(-np.inf, np.inf, (self.core.obs_dim,), np.float32)
        self._act_space = spaces.Box(-self.core.max_action, self.core.max_action, (2,), np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def _split(self, obs) -> dict:
        return {a: obs[0, i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed=None, options=None):
        obs = self.core.reset(seed=seed)
        self._act_space.seed(None if seed is None else seed + 1)     # one space shared by every agent
        self.agents = list(self.possible_agents)
        return self._split(obs), {a: {} for a in self.agents}

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset()")
        a = np.zeros((1, self.core.n_agents, 2))
        for i, name in enumerate(self.possible_agents):
            if name in actions and actions[name] is not None:
                a[0, i] = actions[name]
        obs, reward, terminated, truncated, info = self.core.step(a)
        out = self._split(obs)
        rewards = {n: float(reward[0, i]) for i, n in enumerate(self.possible_agents)}
        terms = {n: bool(terminated[0]) for n in self.possible_agents}
        truncs = {n: bool(truncated[0]) for n in self.possible_agents}
        infos = {n: {"formation_error": float(info["formation_error"][0, i]),
                     "clearance": float(info["clearance"][0, i]), "contact": bool(info["contact"][0, i]),
                     "links_down": int(info["links_down"][0, i])} for i, n in enumerate(self.possible_agents)}
        if terminated[0] or truncated[0]:
            self.agents = []
        return out, rewards, terms, truncs, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return self.core.render(0)
        return None

    def close(self):
        pass

    def state(self) -> np.ndarray:
        """The global state: every agent's observation, concatenated."""
        return self.core.observe()[0].reshape(-1)


def parallel_env(scenario="paper-linear", **options) -> FormationParallelEnv:
    """``FormationParallelEnv(scenario, **options)``: the PettingZoo entry point."""
    return FormationParallelEnv(scenario, **options)
