"""Fine-time-step environments, registered with Gymnasium under ``mcquad/``.

Every environment class is a real ``gymnasium.Env`` and also offers a batched
simulator for fast collection, the classmethod::

    rollout_batch(seeds, policy, *, horizon=None, on_steps=None, **env_kwargs) -> list[np.ndarray]

which returns, for each reset seed, the 1-D array of per-fine-step rewards of
the episode (until termination or the horizon), equal to what stepping the
``Env`` itself would give.  The whole contract is :mod:`mcquad.envs.protocol`;
:func:`check_batched_env` checks a class against it.
"""

from __future__ import annotations

import gymnasium

from .checker import check_batched_env, probe_policy
from .protocol import BatchedEnv, BatchedEnvBase

_ENVS = {
    # id: (entry point, default max_episode_steps or None when the env sets its own horizon)
    "mcquad/CartPole-v0": "mcquad.envs.classic:CartPoleEnv",
    "mcquad/MountainCar-v0": "mcquad.envs.classic:MountainCarEnv",
    "mcquad/InvertedDoublePendulum-v0": "mcquad.envs.mujoco:InvertedDoublePendulumEnv",
    "mcquad/Swimmer-v0": "mcquad.envs.mujoco:SwimmerEnv",
    "mcquad/Hopper-v0": "mcquad.envs.mujoco:HopperEnv",
    "mcquad/HalfCheetah-v0": "mcquad.envs.mujoco:HalfCheetahEnv",
    "mcquad/Ant-v0": "mcquad.envs.mujoco:AntEnv",
    "mcquad/Pusher-v0": "mcquad.envs.mujoco:PusherEnv",
    "mcquad/LinearQuadratic-v0": "mcquad.envs.linear:LinearQuadraticEnv",
}


__all__ = ["BatchedEnv", "BatchedEnvBase", "check_batched_env", "env_class", "env_ids", "probe_policy"]


def _register() -> None:
    for env_id, entry_point in _ENVS.items():
        if env_id not in gymnasium.registry:
            # The horizon is enforced inside each env (it depends on kwargs such
            # as refine), so no TimeLimit wrapper is added here.
            gymnasium.register(id=env_id, entry_point=entry_point, disable_env_checker=True)


def env_ids() -> list[str]:
    """The ids of all mcquad environments."""
    return list(_ENVS)


def env_class(env_id: str):
    """The batched env class for ``env_id``: an mcquad env's own class, else (any other id registered
    with Gymnasium) :func:`mcquad.envs.gymnasium_any.adapter`; InvalidArgument for an unknown id."""
    from importlib import import_module

    from ..errors import InvalidArgument

    if env_id not in _ENVS:
        if isinstance(env_id, str) and env_id in gymnasium.registry:
            from .gymnasium_any import adapter

            return adapter(env_id)
        raise InvalidArgument(f"unknown env {env_id!r}: neither an mcquad env ({', '.join(_ENVS)}) "
                              "nor a registered Gymnasium id")
    module, name = _ENVS[env_id].split(":")
    return getattr(import_module(module), name)


_register()
