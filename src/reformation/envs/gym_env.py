"""Gymnasium environments: one controller for all agents, and B episodes in one engine call.

``gymnasium.make("reformation/FormationAvoidance-v0", scenario="paper-linear")``:
observation ``(N, obs_dim)``, action ``(N, 2)``, reward the sum of the agents' rewards
(:mod:`reformation.envs.core`).

``gymnasium.make_vec("reformation/FormationAvoidance-v0", num_envs=B,
vectorization_mode="vector_entry_point")``: :class:`FormationAvoidanceVectorEnv`, the B
episodes stepped together by one engine call, each on its own clock, with Gymnasium's
next-step autoreset (the step after an episode ends resets that episode and ignores its
action; its reward is 0 and it is neither terminated nor truncated).
"""

from __future__ import annotations

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from reformation.envs.core import FormationBatch

__all__ = ["FormationAvoidanceEnv", "FormationAvoidanceVectorEnv", "ENV_ID"]

ENV_ID = "reformation/FormationAvoidance-v0"


class FormationAvoidanceEnv(gym.Env):
    """One episode; ``options`` go to :class:`~reformation.envs.core.FormationBatch`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scenario="paper-linear", render_mode: str | None = None, **options):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            from reformation.config.validation import InputError

            raise InputError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.core = FormationBatch(scenario, 1, **options)
        self.render_mode = render_mode
        n, d = self.core.n_agents, self.core.obs_dim
        self.observation_space = spaces.Box(-np.inf, np.inf, (n, d), np.float32)
        self.action_space = spaces.Box(-self.core.max_action, self.core.max_action, (n, 2), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed)
        return obs[0], {}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.core.step(np.asarray(action, float)[None])
        extra = {"agent_rewards": reward[0], "formation_error": info["formation_error"][0],
                 "clearance": info["clearance"][0], "contact": info["contact"][0],
                 "links_down": info["links_down"][0], "clipped": info["clipped"]}
        return obs[0], float(reward[0].sum()), bool(terminated[0]), bool(truncated[0]), extra

    def render(self):
        return self.core.render(0) if self.render_mode == "rgb_array" else None


class FormationAvoidanceVectorEnv(VectorEnv):
    """``num_envs`` episodes in one :class:`~reformation.envs.core.FormationBatch`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario="paper-linear", render_mode: str | None = None, **options):
        self.core = FormationBatch(scenario, num_envs, **options)
        self.num_envs = num_envs
        self.render_mode = render_mode
        n, d = self.core.n_agents, self.core.obs_dim
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n, d), np.float32)
        self.single_action_space = spaces.Box(-self.core.max_action, self.core.max_action, (n, 2), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._done = np.zeros(num_envs, bool)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if isinstance(seed, (list, tuple)):
            seed = None if seed[0] is None else int(seed[0])
        mask = None
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool)
        obs = self.core.reset(seed=seed, mask=mask)
        self._done = np.zeros(self.num_envs, bool) if mask is None else self._done & ~mask
        return obs, {}

    def step(self, actions):
        actions = np.asarray(actions, float)
        ended = self._done.copy()
        if ended.any():                               # next-step autoreset: these episodes start again
            actions = np.where(ended[:, None, None], 0.0, actions)
        obs, reward, terminated, truncated, info = self.core.step(actions)
        if ended.any():
            obs = self.core.reset(mask=ended)
            reward = np.where(ended[:, None], 0.0, reward)
            terminated = terminated & ~ended
            truncated = truncated & ~ended
        self._done = terminated | truncated
        total = reward.sum(axis=1)
        return obs, total, terminated, truncated, {"agent_rewards": reward, "clipped": info["clipped"]}

    def render(self):
        return self.core.render(0) if self.render_mode == "rgb_array" else None


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done when :mod:`reformation.envs` is imported)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="reformation.envs.gym_env:FormationAvoidanceEnv",
                     vector_entry_point="reformation.envs.gym_env:FormationAvoidanceVectorEnv")
