"""Environments for DAU training, NumPy + Gymnasium only (no torch).

A *task* is one of the five MuJoCo tasks of the paper, Pusher (in the
authors' data), or ``"Linear"``, a tiny single integrator used by the tests.
Training always uses the model timestep of the evaluation (0.001 s) with
``frame_skip = round(dt / 0.001)``, so the only difference between training
and evaluation is how long an action is held.  The training envs are a
:class:`gymnasium.vector.SyncVectorEnv` that resets an env on the step its
episode ends (:class:`TrainEnvs`).

Reward convention: the Gymnasium v5 per-step reward of these tasks is already
a rate (forward velocity, a constant per-step healthy bonus, Pusher's
distances, control costs not multiplied by dt), and it barely depends on
``frame_skip``.  DAU uses it as the reward rate ``r`` (per second, in units
of "v5 reward per step"), so a return in the paper's units (sum of per-1-ms
step rewards) is ``1000 * integral r dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeLimit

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
    eval_seconds: float | None = None  # horizon of the training evaluation (None: one episode)

    @property
    def eval_horizon(self) -> float:
        """Seconds each training evaluation episode runs (what ``best.pt`` is ranked over)."""
        return self.max_episode_seconds if self.eval_seconds is None else self.eval_seconds


TASKS = {
    "InvertedDoublePendulum": Task("InvertedDoublePendulum-v5", dt=0.02, gamma=0.8,
                                   max_episode_seconds=50.0),
    "Swimmer": Task("Swimmer-v5", dt=0.04, gamma=0.995, lr=0.0075, max_episode_seconds=40.0),
    "Hopper": Task("Hopper-v5", dt=0.008, gamma=0.5, lr=0.0375, max_episode_seconds=50.0),
    # HalfCheetah at 0.9 per second (a 9.5 s horizon): at 0.8 its best policy ran 2.7 m/s after
    # 880k transitions (resumed runs), at 0.9 5.6 m/s after 400k (a fresh run).
    "HalfCheetah": Task("HalfCheetah-v5", dt=0.02, gamma=0.9),
    "Ant": Task("Ant-v5", {"include_cfrc_ext_in_observation": False}, dt=0.02, gamma=0.8,
                max_episode_seconds=50.0),
    # Gymnasium's own Pusher steps 0.05 s for 5 s episodes, usually trained at gamma 0.99 per
    # step = 0.82 per second; here 0.02 s steps and 10 s episodes, so that episodes also show
    # the object held at the goal, ranked over 50 s, the horizon the policy is judged at (over
    # 10 s a policy whose object drifts off the goal later ranked best).
    "Pusher": Task("Pusher-v5", dt=0.02, gamma=0.8, max_episode_seconds=10.0, eval_seconds=50.0),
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
    env = gymnasium.make(env_id, frame_skip=frame_skip, max_episode_steps=max_episode_steps,
                         **env_kwargs)
    env.unwrapped.model.opt.timestep = timestep
    return env


class LinearEnv(gymnasium.Env):
    """A single integrator, a fast sanity task for the tests.

    State x with x' = u (u in [-1, 1]); reward rate ``-(x**2 + 0.01 u**2)`` at the
    state a step starts from; x0 ~ U(-1, 1); u held over ``dt`` seconds; never
    terminates.  Good policies push x to 0 within a second (return rate about
    -0.05 over 5 s); a policy pushing the wrong way scores below -1.
    """

    def __init__(self, dt: float):
        self.dt = float(dt)
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.state = np.zeros(1)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-1, 1, 1)
        return self.state.copy(), {}

    def step(self, action):
        u = np.clip(np.asarray(action, np.float64), -1, 1)
        r = float(-(self.state[0] ** 2 + 0.01 * u[0] ** 2))
        self.state = self.state + u * self.dt
        return self.state.copy(), r, False, False, {}


class TrainEnvs:
    """``n`` envs of a task in a :class:`gymnasium.vector.SyncVectorEnv`, autoreset on the same step.

    Env ``i`` starts from ``reset(seed=seed + i)``; an env whose episode ends
    (termination, or truncation after ``seconds``, default the task's ``max_episode_seconds``)
    is reset in the same ``step`` without a seed, continuing its own generator.

    ``step(actions (n, act_dim) in [-1, 1])`` returns ``(next_obs, reward,
    terminated, truncated, obs)``, each ``(n, ...)``: ``next_obs`` is the
    observation the transition ended in (the real final observation of an ended
    episode), ``obs`` the one to act on next (the reset observation there).  Only
    ``terminated`` ends the return; a truncation is not terminal.
    """

    def __init__(self, task_: Task, n: int, seed: int, dt: float | None = None,
                 seconds: float | None = None):
        dt = task_.dt if dt is None else dt
        seconds = task_.max_episode_seconds if seconds is None else seconds
        linear = task_.env_id == "Linear"
        self.frame_skip = 1 if linear else max(1, round(dt / EVAL_TIMESTEP))
        self.dt = dt if linear else self.frame_skip * EVAL_TIMESTEP
        self.max_steps = max(1, round(seconds / self.dt))
        if linear:
            def make():
                return TimeLimit(LinearEnv(self.dt), self.max_steps)
        else:
            def make():
                return make_gym_env(task_.env_id, task_.env_kwargs, self.frame_skip, self.max_steps)
        self.vec = SyncVectorEnv([make] * n, copy=False, autoreset_mode=AutoresetMode.SAME_STEP)
        self.envs = self.vec.envs
        space = self.vec.single_action_space
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.obs_dim = self.vec.single_observation_space.shape[0]
        self.act_dim = space.shape[0]
        self.reset(seed)

    def reset(self, seed: int) -> None:
        """Start every env afresh, env ``i`` from ``reset(seed=seed + i)``."""
        self.obs = self.vec.reset(seed=int(seed))[0].astype(np.float64)

    def step(self, actions: np.ndarray):
        a = self.low + (np.asarray(actions, np.float64) + 1.0) * 0.5 * (self.high - self.low)
        obs, rew, term, trunc, info = self.vec.step(a)  # obs: the vector env's own buffer
        self.obs = np.array(obs, np.float64)  # a new array each step, never written in place
        next_obs = self.obs
        if (term | trunc).any():
            next_obs = self.obs.copy()
            for i in np.flatnonzero(term | trunc):
                next_obs[i] = info["final_obs"][i]
        return next_obs, rew, term, trunc, self.obs

    # -- state for exact resumption ------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue bit for bit (numbers and arrays only)."""
        out = {"obs": self.obs.copy(), "physics": [], "rng": [], "elapsed": []}
        for env in self.envs:
            out["physics"].append(_physics(env.unwrapped))
            out["rng"].append(env.unwrapped.np_random.bit_generator.state)
            out["elapsed"].append(env.get_wrapper_attr("_elapsed_steps"))
        return out

    def restore(self, state) -> bool:
        """Set the state :meth:`get_state` returned; False (envs unchanged) when it does
        not fit these envs (another number of envs, another MuJoCo state size, a
        format of older code)."""
        try:
            obs = np.array(state["obs"], np.float64)
            physics = [np.asarray(s, np.float64) for s in state["physics"]]
            rngs, elapsed = list(state["rng"]), [int(e) for e in state["elapsed"]]
        except (KeyError, TypeError, ValueError):
            return False
        n = len(self.envs)
        fits = (obs.shape == (n, self.obs_dim) and len(physics) == len(rngs) == len(elapsed) == n
                and all(p.shape == _physics(e.unwrapped).shape for p, e in zip(physics, self.envs))
                and all(isinstance(r, dict) and r.get("bit_generator") ==
                        e.unwrapped.np_random.bit_generator.state["bit_generator"]
                        for r, e in zip(rngs, self.envs)))
        if not fits:
            return False
        for env, p, rng, el in zip(self.envs, physics, rngs, elapsed):
            _set_physics(env.unwrapped, p)
            env.unwrapped.np_random.bit_generator.state = rng
            env.set_wrapper_attr("_elapsed_steps", el)
        self.obs = obs
        return True


def _physics(u) -> np.ndarray:
    """The simulator state of an unwrapped env: MuJoCo's integration state, else ``u.state``."""
    if isinstance(u, LinearEnv):
        return u.state.copy()
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    s = np.empty(mujoco.mj_stateSize(u.model, spec))
    mujoco.mj_getState(u.model, u.data, s, spec)
    return s


def _set_physics(u, s: np.ndarray) -> None:
    if isinstance(u, LinearEnv):
        u.state = s.copy()
        return
    import mujoco

    mujoco.mj_setState(u.model, u.data, s, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(u.model, u.data)


def make_batch(name: str, n: int, seed: int, dt: float | None = None,
               seconds: float | None = None) -> TrainEnvs:
    """The ``n`` training envs of task ``name`` with control step ``dt`` seconds and episodes of
    ``seconds`` (default: the task's ``max_episode_seconds``)."""
    return TrainEnvs(task(name), n, seed, dt, seconds)
