"""Batched evaluation of a policy in the paper's setting, NumPy + MuJoCo only.

One ``MjData`` per run, all sharing the v5 model with timestep 0.001 s and
``frame_skip=1``; the policy is called on the whole batch of live runs at every
1 ms step and its action held for that step.  Observations, rewards and
termination re-implement Gymnasium v5 for the six tasks vectorised over runs
(``tests/dau/test_dau.py`` checks them against ``env.step``); starts are the states
after ``env.reset(seed=s)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import InvalidArgument
from .envs import make_gym_env

HORIZON_SECONDS = {"Swimmer-v5": 40.0}  # others: 50 s


def _spec(env_id):
    base = env_id.split("-v")[0]
    if base not in ("InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant", "Pusher"):
        raise InvalidArgument(f"no batched evaluator for {env_id!r}")
    return base


class BatchSim:
    """Runs of ``env_id`` from ``env.reset(seed=s)`` for each ``s`` in ``seeds``."""

    def __init__(self, env_id: str, env_kwargs: dict, seeds):
        self.kind = _spec(env_id)
        self.env = make_gym_env(env_id, env_kwargs, frame_skip=1, max_episode_steps=10**9)
        u = self.env.unwrapped
        self.u, self.model = u, u.model
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        self.datas, obs = [], []
        for s in seeds:
            o, _ = self.env.reset(seed=int(s))
            mujoco.mj_getState(self.model, u.data, state, spec)
            d = mujoco.MjData(self.model)
            mujoco.mj_setState(self.model, d, state, spec)
            mujoco.mj_forward(self.model, d)
            self.datas.append(d)
            obs.append(o)
        self.obs0 = np.array(obs)
        self.dt = self.model.opt.timestep * u.frame_skip

    # -- vectorised v5 quantities over runs `idx` ----------------------------------
    def _q(self, idx):
        d = self.datas
        return np.array([d[i].qpos for i in idx]), np.array([d[i].qvel for i in idx])

    def forward_x(self, idx):
        """x used by the v5 forward reward, (len(idx),); Pusher: the object's x."""
        if self.kind == "Pusher":
            return np.array([self.datas[i].body("object").xpos[0] for i in idx])
        if self.kind == "Ant":
            b = self.u._main_body
            return np.array([self.datas[i].body(b).xpos[0] for i in idx])
        return np.array([self.datas[i].qpos[0] for i in idx])

    def _com(self, idx, body):
        return np.array([self.datas[i].body(body).xpos for i in idx])

    def object_goal_distance(self, idx):
        """Pusher: distance from the object to the goal, (len(idx),) metres."""
        return np.linalg.norm(self._com(idx, "object") - self._com(idx, "goal"), axis=1)

    def obs(self, idx):
        qpos, qvel = self._q(idx)
        k = self.kind
        if k == "Pusher":
            return np.concatenate([qpos[:, :7], qvel[:, :7], self._com(idx, "tips_arm"),
                                   self._com(idx, "object"), self._com(idx, "goal")], 1)
        if k == "InvertedDoublePendulum":
            fc = np.array([self.datas[i].qfrc_constraint[0] for i in idx])[:, None]
            return np.concatenate([qpos[:, :1], np.sin(qpos[:, 1:]), np.cos(qpos[:, 1:]),
                                   np.clip(qvel, -10, 10), np.clip(fc, -10, 10)], 1)
        if k == "Hopper":
            return np.concatenate([qpos[:, 1:], np.clip(qvel, -10, 10)], 1)
        if k == "HalfCheetah":
            return np.concatenate([qpos[:, 1:], qvel], 1)
        if k == "Swimmer":
            return np.concatenate([qpos[:, 2:], qvel], 1)
        if self.u._include_cfrc_ext_in_observation:
            raise InvalidArgument("Ant evaluation needs include_cfrc_ext_in_observation=False")
        return np.concatenate([qpos[:, 2:], qvel], 1)

    def reward_terminated(self, idx, x_before, action):
        """v5 reward and terminated after one step of runs ``idx``."""
        u, k = self.u, self.kind
        qpos, qvel = self._q(idx)
        if k == "InvertedDoublePendulum":
            site = np.array([self.datas[i].site_xpos[0] for i in idx])
            x, y = site[:, 0], site[:, 2]
            term = y <= 1
            r = (u._healthy_reward * ~term - (0.01 * x**2 + (y - 2) ** 2)
                 - (1e-3 * qvel[:, 1] ** 2 + 5e-3 * qvel[:, 2] ** 2))
            return r, term
        if k == "Pusher":
            near = np.linalg.norm(self._com(idx, "object") - self._com(idx, "tips_arm"), axis=1)
            r = (-u._reward_near_weight * near - u._reward_dist_weight * self.object_goal_distance(idx)
                 - u._reward_control_weight * np.sum(np.square(action), 1))
            return r, np.zeros(len(idx), bool)
        vx = (self.forward_x(idx) - x_before) / self.dt
        ctrl = u._ctrl_cost_weight * np.sum(np.square(action), 1)
        if k in ("HalfCheetah", "Swimmer"):
            return u._forward_reward_weight * vx - ctrl, np.zeros(len(idx), bool)
        if k == "Hopper":
            state = np.concatenate([qpos, qvel], 1)[:, 2:]
            lo, hi = u._healthy_state_range
            zlo, zhi = u._healthy_z_range
            alo, ahi = u._healthy_angle_range
            z, ang = qpos[:, 1], qpos[:, 2]
            healthy = (np.all((lo < state) & (state < hi), 1) & (zlo < z) & (z < zhi)
                       & (alo < ang) & (ang < ahi))
            r = u._forward_reward_weight * vx + u._healthy_reward * healthy - ctrl
            return r, ~healthy
        # Ant
        state = np.concatenate([qpos, qvel], 1)
        zlo, zhi = u._healthy_z_range
        healthy = np.isfinite(state).all(1) & (zlo <= state[:, 2]) & (state[:, 2] <= zhi)
        lo, hi = u._contact_force_range
        cf = np.array([self.datas[i].cfrc_ext for i in idx])
        contact = u._contact_cost_weight * np.sum(np.square(np.clip(cf, lo, hi)), (1, 2))
        r = u._forward_reward_weight * vx + u._healthy_reward * healthy - ctrl - contact
        return r, ~healthy

    def step(self, idx, action):
        """One model step of runs ``idx`` with ``action`` (len(idx), act_dim) held."""
        m = self.model
        for i, a in zip(idx, action):
            d = self.datas[i]
            d.ctrl[:] = a
            mujoco.mj_step(m, d)
            mujoco.mj_rnePostConstraint(m, d)  # as Gymnasium does after stepping


@dataclass
class Result:
    """Per-run results of :func:`evaluate` (arrays of shape (runs,))."""

    seeds: np.ndarray
    survived_seconds: np.ndarray
    terminated: np.ndarray
    forward_velocity: np.ndarray  # mean over the run until termination, m/s (Pusher: the object's)
    ret: np.ndarray  # sum of per-1-ms-step v5 rewards (the paper's units)
    final_distance: np.ndarray  # Pusher: object-goal distance at the end, m (others NaN)


def evaluate(policy, seeds=range(100), horizon_seconds=None, progress=False) -> Result:
    """Run ``policy`` (needs ``env_id``, ``env_kwargs``) from each seed's reset state.

    Runs stop at termination (Gymnasium v5 rules) or after ``horizon_seconds``
    (default 50 s; Swimmer 40 s).
    """
    seeds = np.asarray(list(seeds))
    sim = BatchSim(policy.env_id, policy.env_kwargs, seeds)
    horizon = horizon_seconds or HORIZON_SECONDS.get(policy.env_id, 50.0)
    n_steps = round(horizon / sim.dt)
    n = len(seeds)
    alive = np.ones(n, bool)
    steps, ret = np.zeros(n, int), np.zeros(n)
    x0 = sim.forward_x(range(n))
    obs = sim.obs0.copy()
    it = range(n_steps)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=policy.env_id, unit="step", mininterval=5)
    for _ in it:
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        a = np.asarray(policy(obs[idx]), np.float64)
        xb = sim.forward_x(idx)
        sim.step(idx, a)
        r, term = sim.reward_terminated(idx, xb, a)
        ret[idx] += r
        steps[idx] += 1
        obs[idx] = sim.obs(idx)
        alive[idx[term]] = False
    x1 = sim.forward_x(range(n))
    secs = steps * sim.dt
    dist = sim.object_goal_distance(range(n)) if sim.kind == "Pusher" else np.full(n, np.nan)
    return Result(seeds, secs, ~alive, (x1 - x0) / secs, ret, dist)


def table_row(name: str, res: Result) -> dict:
    """One row of the README's policy table (survival, velocity, return; Pusher: final distance)."""
    v = res.forward_velocity
    return {"policy": name, "runs": len(v), "no_termination": int((~res.terminated).sum()),
            "v_mean": float(v.mean()), "v_std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "v_p5": float(np.percentile(v, 5)), "v_p95": float(np.percentile(v, 95)),
            "mean_seconds": float(res.survived_seconds.mean()),
            "return_mean": float(res.ret.mean()),
            "return_std": float(res.ret.std(ddof=1)) if len(v) > 1 else 0.0,
            "final_distance_mean": float(res.final_distance.mean()),
            "within_5cm": int((res.final_distance <= 0.05).sum())}
