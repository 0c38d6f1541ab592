"""Soft actor-critic (Stable-Baselines3) on a task's fine-step env: the trainer of a task DAU did not learn.

DAU is the paper's trainer and ships five of the six policies.  On Pusher (in the authors'
data, not in the paper's text) DAU reached for the object but never pushed it in more than
1M updates, so ``dau/Pusher`` is trained by SB3's SAC instead, on the same env as DAU's
(the model timestep of the evaluation, 0.001 s, each action held ``frame_skip`` steps),
with the discount given per second of simulated time (``gamma ** dt`` per step).  Everything
else is SB3's default SAC (two 256-unit ReLU layers, Adam 3e-4, batch 256, a 1M buffer,
entropy tuned automatically) but ``learning_starts``.

A run directory holds ``log.csv`` (one row per evaluation), ``last.zip`` and ``replay.pkl``
(to ``--resume`` a killed run), ``best.zip`` (best training evaluation) and
``snapshots/<step>.zip`` (every evaluation, to rank afterwards at 1 ms control).
:func:`export_npz` writes the actor as the ``.npz`` that :class:`mcquad.policies.mlp.MLPPolicy`
reads, the deterministic action ``tanh(mu(obs))`` scaled to the action range.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from ..errors import DataError, OutputExists
from ..policies.mlp import save_npz
from .envs import EVAL_TIMESTEP, make_gym_env, task

FIELDS = ("step", "episodes", "train_return", "eval_return_rate", "eval_final_distance",
          "eval_within_0.05", "updates_per_s", "wall_seconds")
EVAL_SEEDS = 1_000_003  # training evaluations start here, away from the seeds policies are judged on


def _env(name: str, dt: float, seconds: float):
    t = task(name)
    frame_skip = max(1, round(dt / EVAL_TIMESTEP))
    return make_gym_env(t.env_id, t.env_kwargs, frame_skip, max(1, round(seconds / (frame_skip * EVAL_TIMESTEP))))


def _evaluate(model, name: str, dt: float, episodes: int) -> tuple[float, float, float]:
    """Deterministic episodes over the task's evaluation horizon: (return rate per second, mean final
    object-goal distance (Pusher) or nan, fraction within 0.05 m)."""
    from ..envs.mujoco import object_goal_distance

    t = task(name)
    env = _env(name, dt, t.eval_horizon)
    rates, dists = [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEEDS + k)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total, steps, done = total + float(r), steps + 1, term or trunc
        rates.append(total / max(steps, 1))  # the v5 reward is a rate: its mean over steps
        if t.env_id.startswith("Pusher"):
            dists.append(float(object_goal_distance(obs[None])[0]))
    env.close()
    if not dists:
        return float(np.mean(rates)), math.nan, math.nan
    d = np.asarray(dists)
    return float(np.mean(rates)), float(d.mean()), float((d <= 0.05).mean())


def train(name: str, out, *, steps: int, seed: int = 0, gamma: float = 0.9, dt: float | None = None,
          learning_starts: int = 10_000, eval_every: int = 25_000, eval_episodes: int = 8,
          resume: bool = False, quiet: bool = False):
    """Train (or with ``resume`` continue) SAC on task ``name`` into ``out`` until ``steps`` transitions.

    ``gamma`` is the discount per second; ``dt`` the control step in seconds (default: the task's)."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    out = Path(out)
    t = task(name)
    dt = t.dt if dt is None else dt
    env = _env(name, dt, t.max_episode_seconds)
    real_dt = env.unwrapped.dt
    last, replay = out / "last.zip", out / "replay.pkl"
    if resume:
        if not last.is_file():
            raise DataError(f"--resume: no {last}")
        model = SAC.load(last, env=env, device="cpu")
        if replay.is_file():
            model.load_replay_buffer(replay)
    else:
        if last.exists():
            raise OutputExists(f"out {out} already holds a run; pass --resume or another --out")
        model = SAC("MlpPolicy", env, gamma=gamma ** real_dt, learning_starts=learning_starts, seed=seed,
                    device="cpu", verbose=0)
    (out / "snapshots").mkdir(parents=True, exist_ok=True)
    meta = {"env": name, "env_id": t.env_id, "env_kwargs": t.env_kwargs, "dt": real_dt, "seed": seed,
            "gamma_per_second": model.gamma ** (1 / real_dt),
            "gamma_per_step": model.gamma, "learning_starts": learning_starts, "trainer": "sb3.SAC"}
    (out / "config.json").write_text(json.dumps(meta, indent=1))
    log = out / "log.csv"
    if not log.exists():
        with open(log, "w", newline="") as f:
            csv.writer(f).writerow(FIELDS)

    class Every(BaseCallback):
        def __init__(self):
            super().__init__()
            self.best = -math.inf
            self.t0, self.n0 = time.perf_counter(), model.num_timesteps
            self.returns = []

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                if "episode" in info:
                    self.returns.append(info["episode"]["r"])
            n = self.num_timesteps
            if n % eval_every:
                return True
            rate, dist, within = _evaluate(self.model, name, real_dt, eval_episodes)
            wall = time.perf_counter() - self.t0
            ups = (n - self.n0) / wall if wall > 0 else math.nan
            score = -dist if not math.isnan(dist) else rate
            self.model.save(out / "snapshots" / f"{n:09d}.zip")
            self.model.save(out / "last.tmp.zip")
            os.replace(out / "last.tmp.zip", last)
            self.model.save_replay_buffer(out / "replay.tmp.pkl")
            os.replace(out / "replay.tmp.pkl", replay)
            if score > self.best:
                self.best = score
                self.model.save(out / "best.zip")
            with open(log, "a", newline="") as f:
                csv.writer(f).writerow([n, len(self.returns), np.mean(self.returns[-20:]) if self.returns else math.nan,
                                        rate, dist, within, round(ups, 1), round(wall, 1)])
            if not quiet:
                print(f"{n} transitions: eval rate {rate:.4g}/s, final distance {dist:.3f} m, within 0.05 m "
                      f"{within:.0%}, {ups:.0f} steps/s", flush=True)
            return True

    from stable_baselines3.common.monitor import Monitor

    model.set_env(Monitor(env))
    model.learn(total_timesteps=max(0, steps - model.num_timesteps), callback=Every(),
                reset_num_timesteps=not resume, progress_bar=False)
    model.save(out / "last.tmp.zip")
    os.replace(out / "last.tmp.zip", last)
    if not (out / "best.zip").exists():
        model.save(out / "best.zip")
    return model


def export_npz(zip_path, name: str, out) -> Path:
    """Write the deterministic actor of the SAC model ``zip_path`` as an ``.npz`` for
    :class:`mcquad.policies.mlp.MLPPolicy` (layers Linear, (ReLU, Linear)*, no normalisation)."""
    from stable_baselines3 import SAC

    model = SAC.load(zip_path, device="cpu")
    actor = model.policy.actor
    linears = [m for m in actor.latent_pi if hasattr(m, "weight")] + [actor.mu]
    arrays = {f"layer{2 * i:02d}_{k}": getattr(m, k).detach().numpy().astype(np.float32)
              for i, m in enumerate(linears) for k in ("weight", "bias")}
    run = Path(zip_path).parent
    run = run.parent if run.name == "snapshots" else run
    if not (run / "config.json").is_file():
        raise DataError(f"{zip_path}: no config.json in its run directory {run}")
    cfg = json.loads((run / "config.json").read_text())
    space = model.action_space
    od = int(model.observation_space.shape[0])
    meta = {"name": name, "env_id": cfg["env_id"], "env_kwargs": cfg["env_kwargs"], "obs_dim": od,
            "act_dim": int(space.shape[0]), "obs_clip": 1e30, "train_dt": cfg["dt"],
            "train_steps": int(model.num_timesteps), "gamma_per_second": cfg["gamma_per_second"],
            "trainer": "sb3.SAC", "layer_norm": False}
    return save_npz(out, meta, obs_mean=np.zeros(od), obs_std=np.ones(od), act_low=space.low, act_high=space.high,
                    layers=arrays)
