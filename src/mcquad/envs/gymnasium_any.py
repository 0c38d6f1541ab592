"""Any Gymnasium environment as an mcquad batched environment (the ``rollout_batch`` contract).

:func:`adapter` turns a registered Gymnasium id, a ``gymnasium.Env`` instance or a factory
returning one into a class with the classmethods every mcquad env offers (``rollout_batch``,
``fine_dt``, ``trajectory_dt``) plus :meth:`GymnasiumBatched.rollout_record`, which also keeps
each step's ``(obs, action, next_obs)`` so that a reward function can be evaluated later, only
where a sampler observes.

Simulation: the episodes of a chunk of seeds run in lock-step, one ``Env`` per seed (built by
``gymnasium.make(id, **env_kwargs)`` or the factory), with the policy called once per step on
the batch of the episodes still running.  This is what ``gymnasium.vector.SyncVectorEnv`` does
with autoreset disabled; it is written out here because each episode must stop at its own
termination or truncation, unlike a vector env's shared step.  An ``Env`` instance (which cannot
be copied) runs its episodes one after another.

Conventions:

- episode ``j`` starts from ``env.reset(seed=seeds[j])``; reward ``r_i`` is the reward of step
  ``i`` (from ``obs_i`` under ``action_i`` to ``next_obs_i``); the episode ends at the first step
  that terminates or truncates (Gymnasium's ``TimeLimit`` included) or after ``horizon`` steps,
  and both flags are kept as Gymnasium returned them;
- the time step is ``env.unwrapped.dt`` where the env defines it (MuJoCo envs, Pendulum), else
  the ``dt`` given to :func:`adapter`, else 1 (time in steps) with a one-line notice on stderr;
  ``trajectory_dt`` equals it, so a value is the trapezoid of the reward rate over time in the
  env's own unit (``dt * sum(r) - dt * (r_0 + r_{L-1}) / 2`` at gamma = 1);
- observations must be arrays (Box, Discrete, MultiBinary, ...); wrap a Dict space with
  ``gymnasium.wrappers.FlattenObservation``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium
import numpy as np

from ..errors import InvalidArgument, McquadError, UserCodeError, checked_policy
from .protocol import check_horizon


@dataclass(frozen=True, eq=False)
class Episode:
    """One recorded episode of L steps.

    obs : (L, *obs_shape) observation before each step; actions : (L, *act_shape);
    next_obs : (L, *obs_shape) observation after each step (the terminal one at the end);
    rewards : (L,) float64 the env's rewards; terminated, truncated : Gymnasium's flags of the last step.
    """

    obs: np.ndarray
    actions: np.ndarray
    next_obs: np.ndarray
    rewards: np.ndarray
    terminated: bool
    truncated: bool

    def __len__(self) -> int:
        return len(self.rewards)


_NOTICED: set[str] = set()


class GymnasiumBatched:
    """Base of the classes :func:`adapter` builds; ``_make(**env_kwargs) -> Env`` is set there."""

    env_id: str = "?"
    reward_dtype = np.float64
    default_engine = "serial"  # episodes step one Python Env each; worker processes would re-import the env
    default_chunk_size = 64
    horizon: int | None = None  # the env's max_episode_steps, when it has one
    _make: Callable = None
    _instance: gymnasium.Env | None = None
    _dt: float | None = None

    @classmethod
    def _env(cls, env_kwargs):
        if cls._instance is not None:
            if env_kwargs:
                raise InvalidArgument(
                    f"env kwargs {sorted(env_kwargs)} cannot apply to an Env instance; "
                    "pass a factory or an id"
                )
            return cls._instance
        try:
            env = cls._make(**env_kwargs)
        except McquadError:
            raise
        except TypeError as e:
            raise InvalidArgument(f"env {cls.env_id!r}: bad env kwargs {sorted(env_kwargs)}: {e}") from None
        except Exception as e:  # the env's constructor on the user's kwargs (a render_mode of 7, ...)
            kw = f" with env kwargs {env_kwargs!r}" if env_kwargs else ""
            raise UserCodeError(f"env {cls.env_id!r}{kw} raised {type(e).__name__}: {e}") from e
        except gymnasium.error.Error as e:
            raise InvalidArgument(f"env {cls.env_id!r}: {e}") from None
        if not isinstance(env, gymnasium.Env):
            raise InvalidArgument(
                f"env factory {cls.env_id!r} returned a {type(env).__name__}, not a gymnasium.Env"
            )
        return env

    @classmethod
    def fine_dt(cls, **env_kwargs) -> float:
        """Time per step: ``unwrapped.dt``, else the ``dt`` given to :func:`adapter`, else 1 (a notice)."""
        key = json.dumps(env_kwargs, sort_keys=True, default=str)
        cache = cls.__dict__.get("_dt_cache")
        if cache is None:
            cache = cls._dt_cache = {}
        if key not in cache:
            env = cls._env(env_kwargs)
            dt = getattr(env.unwrapped, "dt", None)
            if env is not cls._instance:
                env.close()
            if dt is None:
                dt = cls._dt
            if dt is None:
                if cls.env_id not in _NOTICED:
                    _NOTICED.add(cls.env_id)
                    print(
                        f"mcquad: env {cls.env_id!r} has no unwrapped.dt and no dt was given; "
                        "time is in steps (dt = 1)",
                        file=sys.stderr,
                    )
                dt = 1.0
            dt = float(dt)
            if not (np.isfinite(dt) and dt > 0):
                raise InvalidArgument(f"env {cls.env_id!r}: dt must be a positive finite number, got {dt!r}")
            cache[key] = dt
        return cache[key]

    @classmethod
    def trajectory_dt(cls, **env_kwargs) -> float:
        """The TrajectorySet's ``dt``: the env's time step (see the module docstring)."""
        return cls.fine_dt(**env_kwargs)

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, **env_kwargs) -> int | None:
        """Steps of an episode that does not end early: ``horizon``, else the env's own, else
        None (an env without a time limit runs until it terminates)."""
        horizon = check_horizon(horizon)
        return cls.horizon if horizon is None else horizon

    @classmethod
    def rollout_batch(
        cls, seeds, policy, *, horizon: int | None = None, on_steps=None, **env_kwargs
    ) -> list[np.ndarray]:
        """Per-step rewards ``(L_j,) float64`` of one episode per seed (the module docstring's rules)."""
        return [e.rewards for e in cls._simulate(seeds, policy, horizon, on_steps, env_kwargs, record=False)]

    @classmethod
    def rollout_record(cls, seeds, policy, *, horizon: int | None = None, **env_kwargs) -> list[Episode]:
        """Like :meth:`rollout_batch`, also keeping each step's ``(obs, action, next_obs)``: Episodes."""
        return cls._simulate(seeds, policy, horizon, None, env_kwargs, record=True)

    @classmethod
    def _simulate(cls, seeds, policy, horizon, on_steps, env_kwargs, record) -> list[Episode]:
        from ..policies import resolve

        seeds = np.asarray(seeds)
        if seeds.ndim != 1 or seeds.dtype.kind not in "iu" or np.any(seeds < 0):
            raise InvalidArgument("seeds must be a 1-D array of non-negative integers")
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1
        ):
            raise InvalidArgument(f"horizon must be a positive integer, got {horizon!r}")
        dt = cls.fine_dt(**env_kwargs)
        policy = checked_policy(resolve(policy))  # its failures are the policy's, not the env's
        try:
            if cls._instance is not None:  # one Env: its episodes one after another
                out = []
                for s in seeds:
                    out += cls._lockstep([cls._instance], [int(s)], policy, horizon, dt, on_steps, record)
                return out
            envs = []
            try:
                envs += [cls._env(env_kwargs) for _ in seeds]
                return cls._lockstep(envs, [int(s) for s in seeds], policy, horizon, dt, on_steps, record)
            finally:
                for env in envs:
                    env.close()
        except McquadError:
            raise
        except Exception as e:  # the env's own code, run with the user's kwargs: one line naming both
            kw = f" with env kwargs {env_kwargs!r}" if env_kwargs else ""
            raise UserCodeError(f"env {cls.env_id!r}{kw} raised {type(e).__name__}: {e}") from e

    @classmethod
    def _lockstep(cls, envs, seeds, policy, horizon, dt, on_steps, record) -> list[Episode]:
        from ..policies.loaders import as_batched

        n = len(envs)
        limit = horizon if horizon is not None else cls.horizon
        if limit is None:
            spec_limit = getattr(envs[0].spec, "max_episode_steps", None) if envs[0].spec else None
            limit = spec_limit
        obs = [np.asarray(env.reset(seed=s)[0]) for env, s in zip(envs, seeds)]
        if obs[0].dtype == object:
            raise InvalidArgument(
                f"env {cls.env_id!r}: observations must be arrays, got "
                f"{envs[0].observation_space}; wrap it in FlattenObservation"
            )
        act_space = envs[0].action_space
        batched = as_batched(policy, np.stack(obs))
        traces = [([], [], [], []) for _ in range(n)]  # obs, actions, next_obs, rewards
        flags = [(False, False)] * n
        alive = list(range(n))
        k = 0
        while alive and (limit is None or k < limit):
            batch = np.stack([obs[j] for j in alive])
            actions = np.asarray(batched(batch, np.full(len(alive), k * dt)))
            actions = _shape_actions(actions, len(alive), act_space, cls.env_id)
            still = []
            for row, j in enumerate(alive):
                a = actions[row]
                nxt, r, term, trunc, _ = envs[j].step(a.item() if a.ndim == 0 else a)
                nxt = np.asarray(nxt)
                o, acts, nos, rs = traces[j]
                if record:
                    o.append(obs[j])
                    acts.append(a)
                    nos.append(nxt)
                rs.append(float(r))
                obs[j] = nxt
                if term or trunc:
                    flags[j] = (bool(term), bool(trunc))
                else:
                    still.append(j)
            if on_steps is not None:
                on_steps(len(alive))
            alive = still
            k += 1
        if limit is None and alive:
            raise InvalidArgument(f"env {cls.env_id!r} sets no max_episode_steps; pass horizon")
        out = []
        for j in range(n):
            o, acts, nos, rs = traces[j]
            if not rs:
                raise InvalidArgument(f"env {cls.env_id!r}: an episode of 0 steps (horizon {limit!r})")
            rewards = np.asarray(rs, dtype=np.float64)
            if record:
                out.append(Episode(np.stack(o), np.stack(acts), np.stack(nos), rewards, *flags[j]))
            else:
                empty = np.zeros((0,))
                out.append(Episode(empty, empty, empty, rewards, *flags[j]))
        return out


def _shape_actions(actions, n, space, env_id) -> np.ndarray:
    """The policy's output as ``(n, *action_shape)`` of the space's dtype kind, or a clear error."""
    shape = space.shape or ()
    if actions.size != n * int(np.prod(shape, dtype=np.int64)):
        raise InvalidArgument(
            f"env {env_id!r}: the policy returned actions of shape {actions.shape} for "
            f"{n} observations; expected ({n}, {', '.join(map(str, shape))}) for {space}"
        )
    actions = actions.reshape((n, *shape))
    if isinstance(space, gymnasium.spaces.Box):
        actions = actions.astype(space.dtype, copy=False)
    elif actions.dtype.kind not in "iub":
        if not np.all(actions == np.round(actions)):
            raise InvalidArgument(f"env {env_id!r}: the policy returned non-integer actions for {space}")
        actions = actions.astype(np.int64)
    return actions


_CLASSES: dict[str, type] = {}


def adapter(env, *, dt: float | None = None, name: str | None = None) -> type[GymnasiumBatched]:
    """A batched-env class for ``env``: a registered Gymnasium id, a ``gymnasium.Env`` or a factory.

    dt : time per step when the env has no ``unwrapped.dt`` (default: 1, time in steps, with a notice).
    name : how the env is named in messages and metadata (default: the id, or the class name).
    Classes for an id (and no dt) are cached, so ``adapter("Pendulum-v1") is adapter("Pendulum-v1")``.
    """
    if dt is not None and not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InvalidArgument(f"dt must be a positive finite number, got {dt!r}")
    attrs = {"_dt": None if dt is None else float(dt)}
    if isinstance(env, str):
        if env in _CLASSES and dt is None:
            return _CLASSES[env]
        try:
            spec = gymnasium.spec(env)
        except gymnasium.error.Error as e:
            raise InvalidArgument(f"unknown env {env!r}: {e}") from None
        env_id = env
        attrs.update(
            env_id=name or env,
            horizon=spec.max_episode_steps,
            _make=staticmethod(lambda **kw: gymnasium.make(env_id, **kw)),
        )
    elif isinstance(env, gymnasium.Env):
        spec = env.spec
        attrs.update(
            env_id=name or (spec.id if spec else type(env.unwrapped).__name__),
            _instance=env,
            horizon=spec.max_episode_steps if spec else None,
        )
    elif callable(env):
        attrs.update(env_id=name or getattr(env, "__name__", type(env).__name__), _make=staticmethod(env))
    else:
        raise InvalidArgument(
            f"env must be a Gymnasium id, a gymnasium.Env or a factory, got {type(env).__name__}"
        )
    cls = type(f"Gymnasium[{attrs['env_id']}]", (GymnasiumBatched,), attrs)
    if isinstance(env, str) and dt is None:
        _CLASSES[env] = cls
    return cls
