"""Learning environments on the paper's scenarios (``pip install 'reformation[rl]'``).

* :func:`parallel_env`: a PettingZoo ``ParallelEnv``, one agent per formation member;
* ``gymnasium.make("reformation/FormationAvoidance-v0", scenario=...)``: one controller for
  all agents, and ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``: B
  episodes stepped in one engine call (registered when this module is imported; or use the
  id ``"reformation.envs:reformation/FormationAvoidance-v0"``, which imports it);
* :class:`~reformation.envs.core.FormationBatch`: the batched engine behind both (observation,
  action, reward and episode ends are documented there).

The zero action is the paper's controller: an episode with zero actions is the run of
:func:`reformation.simulate`, exactly. ``docs/envs.md`` has the details.
"""

from __future__ import annotations

from reformation.envs.core import FormationBatch, RewardWeights

__all__ = ["FormationBatch", "RewardWeights", "parallel_env", "ENV_ID"]

ENV_ID = "reformation/FormationAvoidance-v0"


def _need(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:                    # the optional extra is not installed
        raise ImportError(f"reformation.envs needs {module.split('.')[0]}: pip install 'reformation[rl]' ({exc})") from None


def parallel_env(scenario="paper-linear", **options):
    """The PettingZoo ``ParallelEnv`` (:class:`reformation.envs.pettingzoo_env.FormationParallelEnv`)."""
    return _need("reformation.envs.pettingzoo_env").parallel_env(scenario, **options)


try:                                              # register with Gymnasium when it is there
    from reformation.envs.gym_env import register as _register
except ImportError:
    pass
else:
    _register()
