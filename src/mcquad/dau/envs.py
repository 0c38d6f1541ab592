"""Environments for DAU training, NumPy only.

A *task* is one of the five MuJoCo tasks of the paper (or ``"Linear"``, a tiny
batched linear system used by the tests).  Training always uses the model
timestep of the evaluation (0.001 s) with ``frame_skip = round(dt / 0.001)``, so
the only difference between training and evaluation is how long an action is
held.

Reward convention: the Gymnasium v5 per-step reward of these tasks is already a
rate (forward velocity, a constant per-step healthy bonus, control costs not
multiplied by dt), and it barely depends on ``frame_skip``.  DAU uses it as the
reward rate ``r`` (per second, in units of "v5 reward per step"), so a return in
the paper's units (sum of per-1 ms-step rewards) is ``1000 * integral r dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidArgument

EVAL_TIMESTEP = 0.001  # model timestep of the paper's runs, seconds


@dataclass(frozen=True)
class Task:
    """Training defaults for one task (rates per second of simulated time)."""

    env_id: str
    env_kwargs: dict = field(default_factory=dict)
    dt: float = 0.02  # training control step, seconds
    gamma: float = 0.8  # discount per second
    lr: float = 0.015  # RMSprop learning rate per second (applied as lr * dt)
    hidden: int = 128
    max_episode_seconds: float = 20.0


TASKS = {
    "InvertedDoublePendulum": Task("InvertedDoublePendulum-v5", dt=0.02, gamma=0.8),
    "Swimmer": Task("Swimmer-v5", dt=0.04, gamma=0.97, lr=0.0075, max_episode_seconds=40.0),
    "Hopper": Task("Hopper-v5", dt=0.008, gamma=0.5, lr=0.0375, max_episode_seconds=8.0),
    "HalfCheetah": Task("HalfCheetah-v5", dt=0.02, gamma=0.8),
    "Ant": Task("Ant-v5", {"include_cfrc_ext_in_observation": False}, dt=0.02, gamma=0.8),
    "Linear": Task("Linear", dt=0.05, gamma=0.5, lr=0.02, hidden=32, max_episode_seconds=5.0),
}


def task(name: str) -> Task:
    """The :class:`Task` called ``name`` (``"Hopper"`` or ``"Hopper-v5"``)."""
    key = name.split("-v")[0]
    if key not in TASKS:
        raise InvalidArgument(f"env must be one of {', '.join(TASKS)}, got {name!r}")
    return TASKS[key]


def make_gym_env(env_id: str, env_kwargs: dict, frame_skip: int, max_episode_steps: int,
                 timestep: float = EVAL_TIMESTEP):
    """A Gymnasium v5 env with the given model timestep (seconds) and frame skip."""
    import gymnasium

    env = gymnasium.make(env_id, frame_skip=frame_skip, max_episode_steps=max_episode_steps,
                         **env_kwargs)
    env.unwrapped.model.opt.timestep = timestep
    return env


class GymBatch:
    """``n`` Gymnasium MuJoCo envs stepped together, autoreset on the same step.

    ``step(actions (n, act_dim) in [-1, 1])`` returns ``(next_obs, reward,
    terminated, truncated, obs)``: ``next_obs`` is the observation the
    transition ended in (before any reset) and ``obs`` the one to act on next.
    """

    def __init__(self, task_: Task, n: int, seed: int, dt: float | None = None):
        dt = task_.dt if dt is None else dt
        self.frame_skip = max(1, round(dt / EVAL_TIMESTEP))
        self.dt = self.frame_skip * EVAL_TIMESTEP
        self.max_steps = max(1, round(task_.max_episode_seconds / self.dt))
        self.envs = [make_gym_env(task_.env_id, task_.env_kwargs, self.frame_skip, self.max_steps)
                     for _ in range(n)]
        space = self.envs[0].action_space
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.obs_dim = self.envs[0].observation_space.shape[0]
        self.act_dim = space.shape[0]
        self.obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(self.envs)])

    def step(self, actions: np.ndarray):
        a = self.low + (np.asarray(actions, np.float64) + 1.0) * 0.5 * (self.high - self.low)
        n = len(self.envs)
        next_obs = np.empty_like(self.obs)
        rew, term, trunc = np.empty(n), np.zeros(n, bool), np.zeros(n, bool)
        for i, env in enumerate(self.envs):
            o, r, te, tr, _ = env.step(a[i])
            next_obs[i], rew[i], term[i], trunc[i] = o, r, te, tr
            if te or tr:
                o, _ = env.reset()
            self.obs[i] = o
        return next_obs, rew, term, trunc, self.obs.copy()

    def get_state(self) -> dict:
        """Everything needed to continue bit-for-bit (numbers and arrays only)."""
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        out = {"obs": self.obs.copy(), "physics": [], "rng": [], "elapsed": []}
        for env in self.envs:
            u = env.unwrapped
            s = np.empty(mujoco.mj_stateSize(u.model, spec))
            mujoco.mj_getState(u.model, u.data, s, spec)
            out["physics"].append(s)
            out["rng"].append(u.np_random.bit_generator.state)
            out["elapsed"].append(env.get_wrapper_attr("_elapsed_steps"))
        return out

    def set_state(self, state: dict) -> None:
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.obs = np.array(state["obs"], dtype=self.obs.dtype)
        for env, s, rng, el in zip(self.envs, state["physics"], state["rng"], state["elapsed"]):
            u = env.unwrapped
            mujoco.mj_setState(u.model, u.data, np.asarray(s, np.float64), spec)
            mujoco.mj_forward(u.model, u.data)
            u.np_random.bit_generator.state = rng
            env.set_wrapper_attr("_elapsed_steps", int(el))


class LinearBatch:
    """Batched double integrator, a fast sanity task for the tests.

    State (x, v) with x' = v, v' = u (u in [-1, 1]); reward rate
    ``-(x**2 + 0.1 v**2 + 0.01 u**2)``; episodes of ``max_episode_seconds`` with
    x0 ~ U(-1, 1), v0 = 0; exact discretisation with u held over ``dt``.
    """

    def __init__(self, task_: Task, n: int, seed: int, dt: float | None = None):
        self.dt = task_.dt if dt is None else dt
        self.frame_skip = 1
        self.max_steps = max(1, round(task_.max_episode_seconds / self.dt))
        self.obs_dim, self.act_dim = 2, 1
        self.low, self.high = -np.ones(1), np.ones(1)
        self.rng = np.random.default_rng(seed)
        self.obs = np.zeros((n, 2))
        self.elapsed = np.zeros(n, int)
        self._reset(np.ones(n, bool))

    def _reset(self, mask):
        self.obs[mask, 0] = self.rng.uniform(-1, 1, mask.sum())
        self.obs[mask, 1] = 0.0
        self.elapsed[mask] = 0

    def step(self, actions):
        u = np.clip(np.asarray(actions, np.float64)[:, 0], -1, 1)
        x, v, dt = self.obs[:, 0], self.obs[:, 1], self.dt
        rew = -(x**2 + 0.1 * v**2 + 0.01 * u**2)
        next_obs = np.stack([x + v * dt + 0.5 * u * dt**2, v + u * dt], 1)
        self.elapsed += 1
        trunc = self.elapsed >= self.max_steps
        term = np.zeros_like(trunc)
        self.obs = next_obs.copy()
        self._reset(trunc)
        return next_obs, rew, term, trunc, self.obs.copy()

    def get_state(self):
        return {"obs": self.obs.copy(), "elapsed": self.elapsed.copy(),
                "rng": self.rng.bit_generator.state}

    def set_state(self, state):
        self.obs = np.array(state["obs"], np.float64)
        self.elapsed = np.array(state["elapsed"], int)
        self.rng.bit_generator.state = state["rng"]


def make_batch(name: str, n: int, seed: int, dt: float | None = None):
    """A batch of ``n`` envs for task ``name`` with training step ``dt`` seconds."""
    t = task(name)
    return (LinearBatch if t.env_id == "Linear" else GymBatch)(t, n, seed, dt)
