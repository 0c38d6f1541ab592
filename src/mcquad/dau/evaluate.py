"""Evaluation of a policy in the paper's setting: collection's own batched simulator.

The v5 task at frame_skip 1 and timestep 0.001 s, the policy called at every
1 ms step on the batch of live runs, starts the states after
``env.reset(seed=s)``: exactly :meth:`rollout_episodes` of the task's
``mcquad/<Task>-v0`` class in :mod:`mcquad.envs.mujoco`, which holds the one
definition of each task's observation, reward and termination.  So an
evaluation's returns are the sums of the rewards a collection stores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs import env_class
from ..errors import InvalidArgument

TASKS = ("InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant", "Pusher")


def _env_class(env_id: str):
    """The mcquad class of Gymnasium id ``env_id`` (e.g. ``"Hopper-v5"`` -> HopperEnv)."""
    base = env_id.split("-v")[0]
    if base not in TASKS:
        raise InvalidArgument(f"no batched evaluator for {env_id!r}; tasks: {', '.join(TASKS)}")
    return env_class(f"mcquad/{base}-v0")


@dataclass
class Result:
    """Per-run results of :func:`run_policy` (arrays of shape (runs,))."""

    seeds: np.ndarray
    survived_seconds: np.ndarray
    terminated: np.ndarray
    forward_velocity: np.ndarray  # mean over the run until it ends, m/s
    ret: np.ndarray  # sum of per-1-ms-step v5 rewards (the paper's units)
    object_goal_distance: np.ndarray  # Pusher: at the run's end, m (NaN for the other tasks)


def run_policy(policy, seeds=range(100), horizon_seconds=None, progress=False) -> Result:
    """Run ``policy`` (needs ``env_id``, ``env_kwargs``) from each seed's reset state.

    Runs stop at termination (Gymnasium v5 rules) or after ``horizon_seconds``
    (default: the env's horizon, 50 s; Swimmer 40 s).
    """
    seeds = np.asarray(list(seeds))
    cls = _env_class(policy.env_id)
    dt = cls.fine_dt()
    horizon = cls.horizon if horizon_seconds is None else round(horizon_seconds / dt)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(seeds) * horizon, desc=policy.env_id, unit="step", unit_scale=True,
                   mininterval=5)
    try:
        ep = cls.rollout_episodes(seeds, policy, horizon=horizon, on_steps=bar and bar.update,
                                  **policy.env_kwargs)
    finally:
        if bar is not None:
            bar.close()
    secs = np.array([len(r) for r in ep.rewards]) * dt
    distance = np.full(len(seeds), np.nan)
    if cls.__name__ == "PusherEnv":
        from ..envs.mujoco import object_goal_distance

        distance = object_goal_distance(ep.final_obs)
    return Result(seeds, secs, ep.terminated, (ep.x_end - ep.x_start) / secs,
                  np.array([r.sum() for r in ep.rewards]), distance)


def table_row(name: str, res: Result) -> dict:
    """The policy table's entries for one policy (benchmarks/policies.py)."""
    v = res.forward_velocity
    return {"policy": name, "runs": len(v), "no_termination": int((~res.terminated).sum()),
            "v_mean": float(v.mean()), "v_std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "v_p5": float(np.percentile(v, 5)), "v_p95": float(np.percentile(v, 95)),
            "mean_seconds": float(res.survived_seconds.mean()),
            "return_mean": float(res.ret.mean()),
            "return_std": float(res.ret.std(ddof=1)) if len(v) > 1 else 0.0,
            **_distances(res.object_goal_distance)}


def _distances(d) -> dict:
    """Pusher's object-goal distances at the end (m): mean and runs within the 0.05 m target."""
    if np.isnan(d).all():
        return {}
    return {"distance_mean": float(d.mean()), "within_0.05m": int((d <= 0.05).sum())}
