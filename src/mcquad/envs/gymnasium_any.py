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
be copied) runs its episodes one after another.  A ``gymnasium.vector.VectorEnv`` is stepped whole,
its sub-envs reset each from its own seed (``reset(seed=[...])``), so each episode equals the same
seed run on a single env.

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
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium
import numpy as np

from ..errors import CheckedPolicy, InvalidArgument, McquadError, UserCodeError, checked_policy
from ..quadrature.validate import validate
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
    _vector = None  # a gymnasium.vector.VectorEnv whose sub-envs are the batch
    _vector_limited = False  # its sub-envs truncate themselves
    _vector_dt: float | None = None  # its sub-envs' unwrapped.dt
    _dt: float | None = None
    _trajectory_dt: float | None = None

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
        """Time per step: ``unwrapped.dt``, else the ``dt`` given to :func:`adapter`, else 1 (a notice).

        A ``dt`` given for an env with its own ``unwrapped.dt`` must equal it (:func:`check_dt`)."""
        key = json.dumps(env_kwargs, sort_keys=True, default=str)
        cache = cls.__dict__.get("_dt_cache")
        if cache is None:
            cache = cls._dt_cache = {}
        if key not in cache:
            if cls._vector is not None:
                if env_kwargs:
                    raise InvalidArgument(f"env kwargs {sorted(env_kwargs)} cannot apply to a VectorEnv instance")
                dt = cls._vector_dt
            else:
                env = cls._env(env_kwargs)
                dt = getattr(env.unwrapped, "dt", None)
                if env is not cls._instance:
                    env.close()
            if dt is None:
                dt = cls._dt
            else:
                check_dt(cls._dt, own=dt, env_id=cls.env_id, what="unwrapped.dt")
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
        """The TrajectorySet's ``dt``: the env's time step (see the module docstring), or the
        ``trajectory_dt`` given to :func:`adapter`."""
        step = cls.fine_dt(**env_kwargs)
        return step if cls._trajectory_dt is None else cls._trajectory_dt

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, **env_kwargs) -> int | None:
        """Steps of an episode that does not end early: ``horizon``, else the env's own, else
        None (an env without a time limit runs until it terminates)."""
        horizon = check_horizon(horizon)
        return cls.horizon if horizon is None else horizon

    @classmethod
    def rollout_batch(
        cls, seeds, policy, *, horizon: int | None = None, on_steps=None, pool=None, **env_kwargs
    ) -> list[np.ndarray]:
        """Per-step rewards ``(L_j,) float64`` of one episode per seed (the module docstring's rules).

        pool : a list (empty at first) of the Envs this class built, stepped instead of new ones: it
        grows to the chunk's size and stays open, so a caller running many chunks builds each Env
        once (``evaluate`` does; :func:`close_pool` closes them).
        """
        eps = cls._simulate(seeds, policy, horizon, on_steps, env_kwargs, record=False, pool=pool)
        return [e.rewards for e in eps]

    @classmethod
    def rollout_record(cls, seeds, policy, *, horizon: int | None = None, on_steps=None, pool=None,
                       **env_kwargs) -> list[Episode]:
        """Like :meth:`rollout_batch`, also keeping each step's ``(obs, action, next_obs)``: Episodes."""
        return cls._simulate(seeds, policy, horizon, on_steps, env_kwargs, record=True, pool=pool)

    @classmethod
    def _simulate(cls, seeds, policy, horizon, on_steps, env_kwargs, record, pool=None) -> list[Episode]:
        from ..policies import resolve

        seeds = np.asarray(seeds)
        if seeds.ndim != 1 or seeds.dtype.kind not in "iu" or np.any(seeds < 0):
            raise InvalidArgument("seeds must be a 1-D array of non-negative integers")
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1
        ):
            raise InvalidArgument(f"horizon must be a positive integer, got {horizon!r}")
        dt = cls.fine_dt(**env_kwargs)
        from ..policies.loaders import Policy

        policy = resolve(policy)
        if not isinstance(policy, Policy):  # a Policy names its own failures
            policy = checked_policy(policy)  # its failures are the policy's, not the env's
        try:
            if cls._vector is not None:
                return cls._vector_waves(seeds, policy, horizon, dt, on_steps, record)
            if cls._instance is not None:  # one Env: its episodes one after another
                out = []
                for s in seeds:
                    out += cls._lockstep([cls._instance], [int(s)], policy, horizon, dt, on_steps, record)
                return out
            if pool is not None:  # envs built once by the caller and reused
                while len(pool) < len(seeds):
                    pool.append(cls._env(env_kwargs))
                return cls._lockstep(pool[: len(seeds)], [int(s) for s in seeds], policy, horizon, dt,
                                     on_steps, record)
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
        if limit is None and time_limit(envs[0]) is None:
            raise InvalidArgument(f"env {cls.env_id!r} has no time limit (no max_episode_steps, no TimeLimit "
                                  "wrapper): pass horizon, the most steps an episode may take")
        obs = [np.asarray(env.reset(seed=s)[0]) for env, s in zip(envs, seeds)]
        if obs[0].dtype == object:
            raise InvalidArgument(
                f"env {cls.env_id!r}: observations must be arrays, got "
                f"{envs[0].observation_space}; wrap it in FlattenObservation"
            )
        act_space = envs[0].action_space
        batched = as_batched(policy)
        batched.check_spaces(envs[0].observation_space, act_space, cls.env_id)
        act = _checked(batched)
        scalar = not act_space.shape  # a Discrete action is stepped as a Python number
        # Each episode's current observation is row j of `current` (the batch is its live rows,
        # a copy); an env whose observations change dtype is batched by np.stack, as the rows were.
        current = np.stack(obs)
        dtype, shape, mixed = current.dtype, current.shape[1:], False
        step = [env.step for env in envs]
        traces = [([], [], [], []) for _ in range(n)]  # obs, actions, next_obs, rewards
        rewards = [t[3] for t in traces]
        flags = [(False, False)] * n
        alive = list(range(n))
        live = np.arange(n)
        k = 0
        while alive and (limit is None or k < limit):
            m = len(alive)
            if mixed:
                batch = np.stack([obs[j] for j in alive])
            else:
                batch = current.copy() if m == n else current[live]
            actions = _shape_actions(np.asarray(act(batch, np.full(m, k * dt))), m, act_space, cls.env_id)
            rows = list(actions)
            args = actions.tolist() if scalar else rows
            ended = False
            for row, j in enumerate(alive):
                nxt, r, term, trunc, _ = step[j](args[row])
                nxt = np.asarray(nxt)
                if record:
                    o, acts, nos, _ = traces[j]
                    o.append(obs[j])
                    acts.append(rows[row])
                    nos.append(nxt)
                rewards[j].append(float(r))
                obs[j] = nxt
                if not mixed:
                    if nxt.dtype == dtype and nxt.shape == shape:
                        current[j] = nxt
                    else:
                        mixed = True
                if term or trunc:
                    flags[j] = (bool(term), bool(trunc))
                    ended = True
            if on_steps is not None:
                on_steps(m)
            if ended:
                alive = [j for j in alive if flags[j] == (False, False)]
                live = np.array(alive, np.int64)
            k += 1
        return cls._episodes(traces, flags, record, limit)

    @classmethod
    def _episodes(cls, traces, flags, record, limit) -> list[Episode]:
        out = []
        for (o, acts, nos, rs), flag in zip(traces, flags):
            if not rs:
                raise InvalidArgument(f"env {cls.env_id!r}: an episode of 0 steps (horizon {limit!r})")
            rewards = np.asarray(rs, dtype=np.float64)
            if record:
                out.append(Episode(np.stack(o), np.stack(acts), np.stack(nos), rewards, *flag))
            else:
                empty = np.zeros((0,))
                out.append(Episode(empty, empty, empty, rewards, *flag))
        return out

    @classmethod
    def _vector_waves(cls, seeds, policy, horizon, dt, on_steps, record) -> list[Episode]:
        """Episodes of a ``VectorEnv``: waves of ``num_envs`` seeds, ``reset(seed=[...])`` (sub-env i
        from the wave's seed i, so each episode is that of ``reset(seed=s)`` on a single env, as
        ``SyncVectorEnv`` and ``AsyncVectorEnv`` do) and one ``step`` of all sub-envs per step; a
        sub-env's episode ends at its first termination or truncation (what autoreset does after it
        is ignored); a short last wave pads its seeds.  A vector env that takes one seed for all its
        sub-envs (a natively vectorised one) is refused: its episodes' starts are not their seeds'."""
        from ..policies.loaders import as_batched

        venv = cls._vector
        k = int(venv.num_envs)
        limit = horizon if horizon is not None else cls.horizon
        if limit is None and not cls._vector_limited:
            raise InvalidArgument(f"vector env {cls.env_id!r} has no time limit its adapter can see: pass "
                                  "horizon, the most steps an episode may take")
        batched = as_batched(policy)
        space = venv.single_action_space
        batched.check_spaces(venv.single_observation_space, space, cls.env_id)
        act = _checked(batched)
        same_step = "SAME" in str(venv.metadata.get("autoreset_mode", "")).upper()
        out = []
        for start in range(0, len(seeds), k):
            wave = [int(s) for s in seeds[start : start + k]]
            n = len(wave)
            try:
                obs, _ = venv.reset(seed=wave + [wave[-1]] * (k - n))
            except (gymnasium.error.Error, TypeError, ValueError, AssertionError) as e:
                raise InvalidArgument(
                    f"vector env {cls.env_id!r} takes no seed per sub-env (reset(seed=[...]) raised "
                    f"{type(e).__name__}: {' '.join(str(e).split())}), so its trajectories would not start "
                    "from the seeds reported; "
                    "pass the env id or a factory, or a gymnasium.vector.SyncVectorEnv / AsyncVectorEnv"
                ) from None
            obs = np.asarray(obs)
            traces = [([], [], [], []) for _ in range(n)]
            flags = [(False, False)] * n
            alive = np.zeros(k, bool)
            alive[:n] = True
            step = 0
            while alive.any() and (limit is None or step < limit):
                actions = _shape_actions(np.asarray(act(obs, np.full(k, step * dt))), k, space, cls.env_id)
                nxt, r, term, trunc, info = venv.step(actions)
                nxt = np.asarray(nxt)
                live = np.flatnonzero(alive)
                for j in live.tolist():
                    o, acts, nos, rs = traces[j]
                    done = bool(term[j] or trunc[j])
                    if record:
                        o.append(obs[j])
                        acts.append(actions[j])
                        nos.append(np.asarray(info["final_obs"][j]) if same_step and done else nxt[j])
                    rs.append(float(r[j]))
                    if done:
                        flags[j] = (bool(term[j]), bool(trunc[j]))
                        alive[j] = False
                if on_steps is not None:
                    on_steps(len(live))
                obs = nxt
                step += 1
            if not same_step and any(f != (False, False) for f in flags):
                # A sub-env that ended autoresets on its next step, and not every VectorEnv forgets
                # that at reset(): take that step now, so the next wave starts from its own seeds.
                venv.step(_shape_actions(np.asarray(act(obs, np.full(k, step * dt))), k, space, cls.env_id))
            out += cls._episodes(traces, flags, record, limit)
        return out


def time_limit(env) -> int | None:
    """The ``max_episode_steps`` of a TimeLimit wrapper around ``env`` (or of its spec), or the
    ``horizon`` an mcquad env class declares (it ends its episodes itself), else None."""
    own = getattr(getattr(env, "unwrapped", None), "horizon", None)
    if isinstance(own, (int, np.integer)) and own > 0:
        return int(own)
    e = env
    while e is not None:
        if isinstance(e, gymnasium.wrappers.TimeLimit):
            return int(e._max_episode_steps)
        spec = getattr(e, "spec", None)
        if spec is not None and getattr(spec, "max_episode_steps", None):
            return int(spec.max_episode_steps)
        e = getattr(e, "env", None)
    return None


def _vector_sub_env(venv) -> tuple[float | None, int | None]:
    """``(unwrapped.dt, time limit)`` of the sub-envs of ``venv``, read from a sub-env at hand (a
    ``SyncVectorEnv``'s first), else one built from its first ``env_fns`` (``AsyncVectorEnv``: its
    workers shut down when asked for an attribute a sub-env lacks), else the vector env's own
    ``dt`` and spec."""
    spec = getattr(venv, "spec", None)
    limit = int(spec.max_episode_steps) if spec is not None and getattr(spec, "max_episode_steps", None) else None
    envs = getattr(venv, "envs", None)
    fns = getattr(venv, "env_fns", None)
    if envs:
        return getattr(envs[0].unwrapped, "dt", None), limit or time_limit(envs[0])
    if fns:
        env = fns[0]()
        try:
            return getattr(env.unwrapped, "dt", None), limit or time_limit(env)
        finally:
            env.close()
    return getattr(venv.unwrapped, "dt", None), limit


def close_pool(pool) -> None:
    """Close the Envs of a ``pool`` of :meth:`GymnasiumBatched.rollout_batch`."""
    for env in pool:
        env.close()
    pool.clear()


def _checked(policy):
    """``policy`` (a :class:`mcquad.policies.loaders.Policy`) as the episode loops call it: its float
    actions refused when NaN or infinite, once per call (:class:`mcquad.errors.CheckedPolicy`; a
    policy made of one already is checked by it)."""
    return policy if isinstance(policy.fn, CheckedPolicy) else CheckedPolicy(policy, name=policy.name)


def _shape_actions(actions, n, space, env_id) -> np.ndarray:
    """The policy's output as ``(n, *action_shape)`` of the space's dtype kind, or a clear error."""
    shape = space.shape or ()
    if actions.size != n * math.prod(shape):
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


def check_dt(dt, *, own=None, env_id: str = "", what: str = "unwrapped.dt") -> float | None:
    """``dt`` (seconds, or the env's unit, per step) as a float, None kept; InvalidArgument unless it
    is a positive finite number, or when the env has its own time step ``own`` (``what`` says where
    it is read) and ``dt`` differs from it: the env's dynamics are integrated with their own step,
    which a dt given to mcquad cannot change.

    Example: ``check_dt(0.05, own=0.05, env_id="Pendulum-v1")`` is 0.05; ``own=0.02`` raises.
    """
    if dt is None:
        return None
    validate(dt=dt)  # a positive finite number, not a bool
    if own is not None and not math.isclose(float(dt), float(own), rel_tol=1e-9):
        raise InvalidArgument(
            f"dt {dt!r}: env {env_id!r} has its own time step ({what} = {own!r}), which its dynamics "
            "use; a dt given to mcquad cannot change it: omit dt, or set the env's step with its own kwargs"
        )
    return float(dt)


def adapter(env, *, dt: float | None = None, name: str | None = None,
            trajectory_dt: float | None = None) -> type[GymnasiumBatched]:
    """A batched-env class for ``env``: a registered Gymnasium id, a ``gymnasium.Env`` or a factory.

    dt : time per step when the env has no ``unwrapped.dt`` (default: 1, time in steps, with a
        notice); for an env with its own, it must equal it (:func:`check_dt`).
    name : how the env is named in messages and metadata (default: the id, or the class name).
    trajectory_dt : the TrajectorySet's time per sample when it is not the time step (an mcquad
        env stepped as an Env keeps its native class's: samples are fine steps).
    Classes for an id (and no dt) are cached, so ``adapter("Pendulum-v1") is adapter("Pendulum-v1")``.
    """
    attrs = {"_dt": check_dt(dt), "_trajectory_dt": check_dt(trajectory_dt)}
    if isinstance(env, str):
        if env in _CLASSES and dt is None and trajectory_dt is None:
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
    elif isinstance(env, gymnasium.vector.VectorEnv):
        own_dt, limit = _vector_sub_env(env)
        spec = getattr(env, "spec", None)
        attrs.update(env_id=name or (spec.id if spec else type(env).__name__), _vector=env, horizon=None,
                     _vector_limited=limit is not None, _vector_dt=own_dt)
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
            f"env must be a Gymnasium id, a gymnasium.Env, a gymnasium.vector.VectorEnv or a factory, "
            f"got {type(env).__name__}"
        )
    cls = type(f"Gymnasium[{attrs['env_id']}]", (GymnasiumBatched,), attrs)
    if isinstance(env, str) and dt is None and trajectory_dt is None:
        _CLASSES[env] = cls
    return cls
