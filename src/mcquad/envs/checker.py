"""``check_batched_env``: an env class's batched simulator against its own ``Env``, check by check.

In the spirit of Gymnasium's ``check_env``: small named checks whose messages say
what was expected.  Each env's tests call :func:`check_batched_env` once per
configuration instead of bringing their own batched-vs-Env helper.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from gymnasium import spaces

from ..engines import ENGINES
from ..errors import InvalidArgument
from .protocol import BatchedEnv


class BatchedEnvError(AssertionError):
    """A batched simulator breaks the protocol (the message names the check)."""


def _expect(ok, check: str, detail: str) -> None:
    if not ok:
        raise BatchedEnvError(f"{check}: {detail}")


def probe_policy(env, seed: int = 1, scale: float = 0.5):
    """A fixed deterministic policy for ``env``'s action space, computed row by row.

    Discrete(n): an integer hash of the first observation entries that flips often.
    Box: ``tanh(obs W + b)`` mapped onto the action bounds, the product an explicit
    per-row sum (no BLAS), so a row's action never depends on its batch.
    ``policy(obs (n, obs_dim), t=None) -> (n,)`` ints or ``(n, act_dim)`` floats.
    """
    obs_dim = int(np.prod(env.observation_space.shape))
    space = env.action_space
    if isinstance(space, spaces.Discrete):
        n = int(space.n)

        def discrete(obs, t=None):
            o = np.abs(np.asarray(obs, np.float64).reshape(len(obs), obs_dim))
            return (np.floor(o[:, 0] * 1e4 + o[:, min(1, obs_dim - 1)] * 1e3).astype(np.int64) % n
                    + int(space.start))

        return discrete
    if not isinstance(space, spaces.Box):
        raise InvalidArgument(f"probe_policy supports Discrete and Box action spaces, not {space}")
    act_dim = int(np.prod(space.shape))
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(obs_dim, act_dim)) * scale / np.sqrt(obs_dim)
    b = rng.normal(size=act_dim) * 0.1
    low, high = (np.where(np.isfinite(v), v, s) for v, s in ((space.low, -1.0), (space.high, 1.0)))
    low, high = np.asarray(low, np.float64).reshape(-1), np.asarray(high, np.float64).reshape(-1)

    def box(obs, t=None):
        o = np.asarray(obs, np.float64).reshape(len(obs), obs_dim)
        u = np.tanh((o[:, :, None] * w[None]).sum(axis=1) + b)
        return np.clip(low + (u + 1.0) * 0.5 * (high - low), low, high)

    return box


def _env_rewards(env, seed: int, policy, steps: int, fine_dt: float):
    """The rewards of ``env`` stepped one fine step at a time from ``reset(seed)``."""
    obs, info = env.reset(seed=int(seed))
    rewards = []
    for k in range(steps):
        t = info.get("t", k * fine_dt)
        obs, r, terminated, truncated, info = env.step(policy(np.asarray(obs)[None], np.array([t]))[0])
        rewards.append(float(r))
        if terminated:
            break
        _expect(not truncated or k == steps - 1, "truncation",
                f"seed {seed}: the Env truncated at step {k + 1}, before the horizon {steps}")
    return np.array(rewards)


def _check_attributes(cls, env_kwargs: dict) -> None:
    _expect(isinstance(cls, type) and isinstance(cls, BatchedEnv), "protocol",
            f"{cls!r} lacks a name of mcquad.envs.protocol.BatchedEnv")
    _expect(cls.default_engine in ENGINES, "default_engine",
            f"{cls.default_engine!r} is not one of {ENGINES}")
    n = cls.default_chunk_size
    _expect(isinstance(n, numbers.Integral) and not isinstance(n, bool) and n >= 1, "default_chunk_size",
            f"expected a positive int, got {n!r}")
    _expect(np.dtype(cls.reward_dtype).kind == "f", "reward_dtype",
            f"expected a float dtype, got {cls.reward_dtype!r}")
    for name in ("fine_dt", "trajectory_dt"):
        v = getattr(cls, name)(**env_kwargs)
        _expect(isinstance(v, float) and math.isfinite(v) and v > 0, name,
                f"expected a positive float, got {v!r}")
    full = cls.trajectory_steps(None, **env_kwargs)
    _expect(isinstance(full, int) and full >= 1, "trajectory_steps", f"expected a positive int, got {full!r}")


def _check_bad_arguments(cls, policy, env_kwargs: dict) -> None:
    for bad in (0, -1, 1.5, True, "10"):
        try:
            cls.rollout_batch([0], policy, horizon=bad, **env_kwargs)
        except InvalidArgument as e:
            _expect("horizon" in str(e), "bad horizon",
                    f"horizon={bad!r}: the message {str(e)!r} names no horizon")
        else:
            _expect(False, "bad horizon", f"horizon={bad!r} was accepted")
    for bad in ([-1], [0.5], [[0, 1]], ["a"]):
        try:
            cls.rollout_batch(bad, policy, horizon=2, **env_kwargs)
        except InvalidArgument as e:
            _expect("seeds" in str(e), "bad seeds", f"seeds={bad!r}: the message {str(e)!r} names no seeds")
        else:
            _expect(False, "bad seeds", f"seeds={bad!r} were accepted")


def check_batched_env(cls, policy=None, *, seeds=range(10), horizon: int | None = 200, rtol: float = 0.0,
                      atol: float = 0.0, **env_kwargs) -> list[np.ndarray]:
    """Check ``cls`` (an env class) against the batched-env protocol; return its batched rewards.

    - the protocol's names are there, with values of the right kinds;
    - ``rollout_batch(seeds, policy, horizon=horizon)`` gives one 1-D float array per seed,
      of length ``trajectory_steps(horizon)`` unless the episode terminated;
    - each equals the rewards of ``cls(**env_kwargs)`` stepped one fine step at a time from
      ``reset(seed=s)`` under the same policy, terminating at the same step (exactly,
      or to ``rtol``/``atol`` for envs that document a tolerance);
    - batch invariance, bit for bit: a start collected alone, in a prefix of the seeds, or
      in a permuted batch with a duplicate gives the same rewards as in the full batch;
    - ``on_steps`` adds up to ``len(seeds) * trajectory_steps(horizon)``; no seeds gives ``[]``;
    - a bad horizon or bad seeds raise :class:`~mcquad.errors.InvalidArgument` naming them.

    ``policy`` defaults to :func:`probe_policy` of the env; ``horizon=None`` runs the env's
    own.  Raises :class:`BatchedEnvError` (an ``AssertionError``) naming the failed check.
    """
    _check_attributes(cls, env_kwargs)
    env = cls(**env_kwargs)
    policy = probe_policy(env) if policy is None else policy
    seeds = [int(s) for s in seeds]
    steps = cls.trajectory_steps(horizon, **env_kwargs)
    _expect(1 <= steps <= (horizon or steps), "trajectory_steps", f"trajectory_steps({horizon}) = {steps!r}")
    calls = []
    batch = cls.rollout_batch(seeds, policy, horizon=horizon, on_steps=calls.append, **env_kwargs)
    _expect(isinstance(batch, list) and len(batch) == len(seeds), "output",
            f"expected a list of {len(seeds)} arrays, got {type(batch).__name__} of {len(batch)}")
    for s, r in zip(seeds, batch):
        _expect(isinstance(r, np.ndarray) and r.ndim == 1 and r.dtype.kind == "f", "output",
                f"seed {s}: expected a 1-D float array, got {getattr(r, 'dtype', type(r))} {np.shape(r)}")
        _expect(1 <= len(r) <= steps, "lengths", f"seed {s}: {len(r)} rewards, expected 1 .. {steps}")
    _expect(sum(calls) == len(seeds) * steps and min(calls, default=0) >= 0, "on_steps",
            f"the calls add up to {sum(calls)}, expected {len(seeds)} x {steps}")
    fine_dt = cls.fine_dt(**env_kwargs)
    exact = rtol == atol == 0
    for s, r in zip(seeds, batch):
        ref = _env_rewards(env, s, policy, steps, fine_dt)
        _expect(len(r) == len(ref), "termination",
                f"seed {s}: {len(r)} batched rewards, the Env gave {len(ref)}")
        bad = np.flatnonzero(r != ref if exact else ~np.isclose(r, ref, rtol=rtol, atol=atol))
        if len(bad):
            k = int(bad[0])
            _expect(False, "rewards equal env.step's",
                    f"seed {s}: step {k}: batched {r[k]!r}, env.step {ref[k]!r} (rtol={rtol}, atol={atol})")
    _check_invariance(cls, policy, seeds, batch, horizon, env_kwargs)
    _expect(cls.rollout_batch([], policy, horizon=horizon, **env_kwargs) == [], "no seeds", "expected []")
    _check_bad_arguments(cls, policy, env_kwargs)
    return batch


def _check_invariance(cls, policy, seeds, batch, horizon, env_kwargs) -> None:
    by_seed = dict(zip(seeds, batch))

    def same(subset, got, how):
        for s, r in zip(subset, got, strict=True):
            _expect(np.array_equal(r, by_seed[s]), "batch invariance", f"seed {s}: rewards differ {how}")

    same(seeds, [cls.rollout_batch([s], policy, horizon=horizon, **env_kwargs)[0] for s in seeds],
         "collected alone and in the batch")
    k = max(1, len(seeds) // 3)
    same(seeds[:k], cls.rollout_batch(seeds[:k], policy, horizon=horizon, **env_kwargs),
         f"in the first {k} seeds and in all {len(seeds)}")
    mixed = seeds[::-1] + seeds[:1]
    same(mixed, cls.rollout_batch(mixed, policy, horizon=horizon, **env_kwargs),
         "in a permuted batch with a duplicate")
