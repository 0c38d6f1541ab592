"""The batched-env protocol: what :func:`mcquad.collect.collect` needs from an env class.

Every mcquad env class is a ``gymnasium.Env`` whose class also offers a batched
simulator of the same episodes.  Collection reads only the names below, directly
(:class:`BatchedEnv`); :class:`BatchedEnvBase` supplies the defaults, and
:func:`check_batched_env` checks a class against the contract the way
Gymnasium's ``check_env`` checks an ``Env``.

The contract
------------
``rollout_batch(seeds, policy, *, horizon=None, on_steps=None, **env_kwargs)``
    For each reset seed ``s`` in ``seeds`` ((S,) non-negative ints), the 1-D
    float array of per-fine-step rewards of the episode that starts at
    ``env.reset(seed=s)`` and follows ``policy``: element ``i`` is the reward of
    fine step ``i``; the episode ends at (and includes) its terminating step, or
    after ``trajectory_steps(horizon, **env_kwargs)`` steps.  These are exactly
    the rewards ``env.step`` gives (to a tolerance the env documents, if any).
    ``policy(obs (n, obs_dim), t (n,)) -> actions`` is called on the unfinished
    rows.  A start's rewards are a function of its seed, the policy and the
    kwargs only, never of the other seeds in the call (batch invariance).
    ``on_steps(k)``, if given, is called with the number of (start, fine step)
    pairs done since the last call; a trajectory that ends early counts its
    remaining steps as done, so the calls add up to
    ``S * trajectory_steps(horizon, **env_kwargs)``.
``trajectory_steps(horizon=None, **env_kwargs)``
    Fine steps of an episode that does not terminate: the validated ``horizon``
    (see :func:`check_horizon`), or the env's own horizon when it is None.
``horizon``
    The env's own horizon in fine steps at its default kwargs.
``fine_dt(**env_kwargs)``
    Seconds per fine step (validates the kwargs: collection calls it first).
``trajectory_dt(**env_kwargs)``
    The sample spacing ``dt`` of collected sets (1.0 = time in fine steps).
``default_engine``, ``default_chunk_size``
    How :func:`~mcquad.collect.collect` runs the class unless told otherwise.
``reward_dtype``
    The storage dtype of collected rewards.
``true_value_of(gamma=1.0, horizon=None, **env_kwargs)`` (optional)
    The exact expected return, for envs that know it (sweeps with ``truth = "exact"``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from ..errors import InvalidArgument


@runtime_checkable
class BatchedEnv(Protocol):
    """The batched simulator of an env class (see the module docstring)."""

    horizon: ClassVar[int]
    default_engine: ClassVar[str]
    default_chunk_size: ClassVar[int]
    reward_dtype: ClassVar[type]

    @classmethod
    def rollout_batch(cls, seeds, policy, *, horizon: int | None = None,
                      on_steps: Callable[[int], object] | None = None, **env_kwargs) -> list[np.ndarray]: ...

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, **env_kwargs) -> int: ...

    @classmethod
    def fine_dt(cls, **env_kwargs) -> float: ...

    @classmethod
    def trajectory_dt(cls, **env_kwargs) -> float: ...


def check_seeds(seeds) -> np.ndarray:
    """``seeds`` as a (S,) int64 array; InvalidArgument unless a 1-D sequence of non-negative integers."""
    arr = np.asarray(seeds)
    if arr.ndim != 1 or (arr.size and (arr.dtype.kind not in "iu" or arr.min() < 0)):
        raise InvalidArgument(f"seeds must be a 1-D sequence of non-negative integers, got {seeds!r}")
    return arr.astype(np.int64)


def check_horizon(horizon) -> int | None:
    """``horizon`` (fine steps) as an int, or None; InvalidArgument unless a positive integer or None."""
    if horizon is None:
        return None
    if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or horizon < 1:
        raise InvalidArgument(f"horizon must be a positive integer (fine steps), got {horizon!r}")
    return int(horizon)


class BatchedEnvBase:
    """Defaults of the protocol, for env classes to inherit (put it before ``gymnasium.Env``)."""

    horizon: ClassVar[int]
    default_engine: ClassVar[str] = "joblib"
    default_chunk_size: ClassVar[int] = 100
    reward_dtype: ClassVar[type] = np.float64

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, **env_kwargs) -> int:
        """``horizon`` if given, else the class's ``horizon`` (InvalidArgument if it has none)."""
        horizon = check_horizon(horizon)
        if horizon is None and getattr(cls, "horizon", None) is None:
            raise InvalidArgument(f"{cls.__name__} has no horizon of its own: pass horizon (fine steps)")
        return cls.horizon if horizon is None else horizon

    @classmethod
    def trajectory_dt(cls, **env_kwargs) -> float:
        """1.0: collected sets keep time in fine steps."""
        cls.fine_dt(**env_kwargs)  # validates the kwargs
        return 1.0


class StepCounter:
    """Reports progress to an ``on_steps`` callback every ``every`` fine steps of ``n`` starts.

    ``tick(k)`` after fine step ``k`` (0-based) of all ``n``; ``close(total)`` reports what
    is left of ``total`` pairs (trajectories that ended early count as done).
    """

    def __init__(self, on_steps, n: int, every: int = 1000):
        self.on_steps, self.n, self.every, self.done = on_steps, n, every, 0

    def tick(self, k: int) -> None:
        if self.on_steps is not None and k % self.every == self.every - 1:
            self.on_steps(self.n * self.every)
            self.done += self.n * self.every

    def close(self, total: int) -> None:
        if self.on_steps is not None:
            self.on_steps(total - self.done)
            self.done = total
