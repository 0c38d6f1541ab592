"""DAU trainer (PyTorch, CPU).

Structure of Deep Advantage Updating (Tallec, Blier & Ollivier 2019, "Making Deep
Q-learning methods robust to time discretization"):

* Q(s, a) = V(s) + dt * A(s, a) with A(s, a) = Abar(s, a) - Abar(s, pi(s)), so
  A(s, pi(s)) = 0 exactly;
* critic target r * dt + gamma**dt * (1 - terminated) * V'(s'), ``r`` the
  reward rate (see :mod:`.envs`); time-limit truncations are not terminal;
  loss ``mean(((Q - target) / dt)**2)`` through both V and Abar;
* RMSprop with learning rate ``lr * dt`` and smoothing ``alpha = 1 - dt``;
* deterministic tanh actor maximising Abar(s, pi(s));
* Ornstein-Uhlenbeck exploration X <- X (1 - theta dt) + sigma sqrt(dt) N(0, 1),
  coherent in physical time, reset to 0 at each episode start;
* Linear -> LayerNorm -> ReLU MLPs; a replay buffer; ``n_envs`` envs stepped
  together by Gymnasium's vector API (:class:`.envs.TrainEnvs`).

Deviations from pure DAU, to learn within hours on one core: V' is a Polyak
copy of V (``tau`` per update; ``tau=1`` gives plain DAU), the per-second
learning rate ``lr`` is chosen per task so that ``lr * dt`` ~ 3e-4, updates
run on minibatches of ``batch`` transitions with ``utd`` updates per collected
transition, and the first ``warmup`` transitions use uniform random actions.
Observations are normalised with running statistics (baked into exports).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..errors import DataError, InvalidArgument, OutputExists
from ..policies.mlp import save_npz
from .envs import make_batch, task

OBS_CLIP = 10.0
CSV_FIELDS = ["step", "sim_seconds", "episodes", "train_return_rate", "train_episode_seconds",
              "eval_return_rate", "eval_episode_seconds", "critic_loss", "actor_loss", "v_mean",
              "updates", "env_steps_per_s", "updates_per_s", "wall_seconds"]


@dataclass
class Config:
    """Training configuration; rates are per second of simulated time."""

    env: str = "InvertedDoublePendulum"
    dt: float | None = None  # seconds per control step (task default if None)
    steps: int = 200_000  # collected transitions, summed over envs
    seed: int = 0
    n_envs: int = 8
    gamma: float | None = None  # discount per second
    lr: float | None = None  # RMSprop lr per second; applied as lr * dt
    hidden: int | None = None
    layers: int = 2
    batch: int = 256
    utd: float = 0.5  # gradient updates per collected transition
    buffer_size: int = 1_000_000
    warmup: int = 10_000  # transitions with uniform random actions
    sigma: float = 1.5
    theta: float = 7.5
    tau: float = 0.005
    log_every: int = 5_000
    eval_every: int = 25_000
    eval_episodes: int = 4
    ckpt_every: int = 25_000

    def resolved(self) -> Config:
        t = task(self.env)
        c = Config(**asdict(self))
        c.dt = t.dt if c.dt is None else c.dt
        c.gamma = t.gamma if c.gamma is None else c.gamma
        c.lr = t.lr if c.lr is None else c.lr
        c.hidden = t.hidden if c.hidden is None else c.hidden
        if c.dt <= 0 or c.steps <= 0 or c.n_envs <= 0 or c.batch <= 0:
            raise InvalidArgument("dt, steps, n_envs and batch must be positive")
        if not 0 < c.gamma <= 1:
            raise InvalidArgument(f"gamma must be in (0, 1], got {c.gamma}")
        return c


def mlp(n_in: int, hidden: int, n_out: int, layers: int) -> nn.Sequential:
    """Linear -> LayerNorm -> ReLU blocks, then a Linear head."""
    mods, d = [], n_in
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.ReLU()]
        d = hidden
    return nn.Sequential(*mods, nn.Linear(d, n_out))


class Actor(nn.Module):
    """Deterministic policy: normalised obs (B, obs_dim) -> action (B, act_dim) in [-1, 1]."""

    def __init__(self, obs_dim, act_dim, hidden, layers):
        super().__init__()
        self.net = mlp(obs_dim, hidden, act_dim, layers)

    def forward(self, s):
        return torch.tanh(self.net(s))


class DAU(nn.Module):
    """V, Abar and the actor, with the dt-aware losses."""

    def __init__(self, obs_dim, act_dim, dt, gamma, hidden=256, layers=2):
        super().__init__()
        self.dt, self.gamma = float(dt), float(gamma)
        self.v = mlp(obs_dim, hidden, 1, layers)
        self.v_target = mlp(obs_dim, hidden, 1, layers)
        self.v_target.load_state_dict(self.v.state_dict())
        self.v_target.requires_grad_(False)
        self.abar = mlp(obs_dim + act_dim, hidden, 1, layers)
        self.actor = Actor(obs_dim, act_dim, hidden, layers)

    def advantage(self, s, a):
        """A(s, a) = Abar(s, a) - Abar(s, pi(s)), shape (B,); pi is not trained through it."""
        with torch.no_grad():
            pi = self.actor(s)
        return (self.abar(torch.cat([s, a], 1)) - self.abar(torch.cat([s, pi], 1)))[:, 0]

    def q(self, s, a):
        """Q(s, a) = V(s) + dt A(s, a), shape (B,)."""
        return self.v(s)[:, 0] + self.dt * self.advantage(s, a)

    def target(self, r, terminated, s2):
        """r dt + gamma**dt (1 - terminated) V'(s'), shape (B,); ``r`` is a rate."""
        with torch.no_grad():
            return r * self.dt + self.gamma**self.dt * (1.0 - terminated) * self.v_target(s2)[:, 0]

    def critic_loss(self, s, a, r, terminated, s2):
        return (((self.q(s, a) - self.target(r, terminated, s2)) / self.dt) ** 2).mean()

    def actor_loss(self, s):
        return -self.abar(torch.cat([s, self.actor(s)], 1)).mean()

    def optimizers(self, lr):
        """RMSprop with learning rate lr * dt and smoothing 1 - dt (actor, critic)."""
        kw = dict(lr=lr * self.dt, alpha=1.0 - self.dt, eps=1e-6)
        critic = torch.optim.RMSprop(list(self.v.parameters()) + list(self.abar.parameters()), **kw)
        return torch.optim.RMSprop(self.actor.parameters(), **kw), critic

    def polyak(self, tau):
        with torch.no_grad():
            for p, q in zip(self.v.parameters(), self.v_target.parameters()):
                q.mul_(1 - tau).add_(p, alpha=tau)


class ObsNorm:
    """Running mean / variance of observations (float64)."""

    def __init__(self, dim):
        self.count, self.mean, self.m2 = 0, np.zeros(dim), np.zeros(dim)

    def update(self, x):
        x = np.asarray(x, np.float64)
        n = len(x)
        if n == 0:
            return
        mean_b, m2_b = x.mean(0), ((x - x.mean(0)) ** 2).sum(0)
        tot = self.count + n
        delta = mean_b - self.mean
        self.mean = self.mean + delta * n / tot
        self.m2 = self.m2 + m2_b + delta**2 * self.count * n / tot
        self.count = tot

    @property
    def std(self):
        return np.sqrt(self.m2 / max(self.count, 1) + 1e-8)

    def __call__(self, x):
        return np.clip((x - self.mean) / self.std, -OBS_CLIP, OBS_CLIP)

    def state(self):
        return {"count": self.count, "mean": torch.from_numpy(self.mean.copy()),
                "m2": torch.from_numpy(self.m2.copy())}

    def load(self, st):
        self.count, self.mean, self.m2 = int(st["count"]), st["mean"].numpy().copy(), st["m2"].numpy().copy()


class Replay:
    """Ring buffer of (s, a, r, terminated, s') in float32."""

    def __init__(self, size, obs_dim, act_dim):
        self.size, self.n, self.i = size, 0, 0
        self.s = np.zeros((size, obs_dim), np.float32)
        self.a = np.zeros((size, act_dim), np.float32)
        self.r = np.zeros(size, np.float32)
        self.d = np.zeros(size, np.float32)
        self.s2 = np.zeros((size, obs_dim), np.float32)

    def add(self, s, a, r, d, s2):
        idx = (self.i + np.arange(len(s))) % self.size
        self.s[idx], self.a[idx], self.r[idx], self.d[idx], self.s2[idx] = s, a, r, d, s2
        self.i = int((self.i + len(s)) % self.size)
        self.n = min(self.n + len(s), self.size)

    def state(self):
        n = self.n
        return {"i": self.i, "n": n, **{k: torch.from_numpy(getattr(self, k)[:n].copy())
                                        for k in ("s", "a", "r", "d", "s2")}}

    def load(self, st):
        self.i, self.n = int(st["i"]), int(st["n"])
        for k in ("s", "a", "r", "d", "s2"):
            getattr(self, k)[: self.n] = st[k].numpy()


def _rng_state(rng):
    return json.dumps(rng.bit_generator.state)


def resume_point(out) -> tuple[Path, bool]:
    """The checkpoint ``--resume`` continues from and whether its replay buffer is on disk.

    ``out/last.pt`` with ``out/replay.pt`` (a killed run) continues exactly; a
    checkpoint without its buffer (``last.pt`` alone, or ``best.pt`` alone as
    committed under ``checkpoints/dau/<Env>/``) continues from its weights,
    optimiser and normalisation and refills the buffer with the policy's own
    exploring transitions before updating again.

    The envs continue from the state the checkpoint saved (MuJoCo integration
    state, generators, episode clocks of each env).  Where that state does not
    fit the envs built here (a MuJoCo whose state size differs, a checkpoint
    format these envs cannot read), every env starts a new episode instead, env
    ``i`` from ``reset(seed=restart_seed(seed, t) + i)`` with zero exploration
    noise: deterministic, but not the path an uninterrupted run would take."""
    out = Path(out)
    last, best = out / "last.pt", out / "best.pt"
    if last.is_file():
        return last, (out / "replay.pt").is_file()
    if best.is_file():
        return best, False
    raise DataError(f"--resume: no checkpoint in {out} (looked for last.pt and best.pt)")


class Trainer:
    """One DAU run writing into ``out``: ``log.csv``, ``last.pt`` (+ ``replay.pt``),
    ``best.pt`` (best training evaluation so far), ``snapshots/<step>.pt`` (the weights at
    every evaluation, to rank afterwards by the 1 ms evaluation) and ``curves.png``."""

    def __init__(self, cfg: Config, out, *, resume=False, quiet=False, refill=None):
        torch.set_num_threads(1)
        self.out = Path(out)
        self.quiet = quiet
        last = self.out / "last.pt"
        if resume:  # the run's own settings; only the number of steps and the discount may change
            ckpt, with_replay = resume_point(self.out)
            saved = torch.load(ckpt, weights_only=True)["config"]
            gamma = saved["gamma"] if cfg.gamma is None else cfg.gamma
            if gamma != saved["gamma"] and not quiet:
                print(f"resume: discount {saved['gamma']:g} -> {gamma:g} per second; the critic "
                      "adapts from the saved weights")
            cfg = Config(**{**saved, "steps": cfg.steps, "gamma": gamma})
        self.cfg = cfg = cfg.resolved()
        if not resume and last.exists():
            raise OutputExists(f"out {self.out} already holds a run; pass --resume or another --out")
        self.out.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.envs = make_batch(cfg.env, cfg.n_envs, cfg.seed, cfg.dt)
        self.dt = self.envs.dt  # rounded to whole model timesteps
        od, ad = self.envs.obs_dim, self.envs.act_dim
        self.agent = DAU(od, ad, self.dt, cfg.gamma, cfg.hidden, cfg.layers)
        self.opt_actor, self.opt_critic = self.agent.optimizers(cfg.lr)
        self.norm = ObsNorm(od)
        self.buffer = Replay(cfg.buffer_size, od, ad)  # pages untouched until filled
        self.noise = np.zeros((cfg.n_envs, ad))
        self.ep_ret = np.zeros(cfg.n_envs)
        self.ep_len = np.zeros(cfg.n_envs, int)
        self.t = self.updates = 0
        self.credit = 0.0
        self.sim_seconds = 0.0
        self.done_returns, self.done_lengths = [], []
        self.losses = []
        self.best = -math.inf
        self.last_eval = (math.nan, math.nan)
        self.fill = cfg.batch  # transitions in the buffer before updates start (after warm-up)
        if resume:
            self._load(ckpt, with_replay, refill)

    # -- acting ----------------------------------------------------------------
    def act(self, obs):
        """Deterministic actions (n, act_dim) in [-1, 1] for raw observations (n, obs_dim)."""
        with torch.no_grad():
            a = self.agent.actor(torch.as_tensor(self.norm(obs), dtype=torch.float32)).numpy()
        return a.astype(np.float64)

    def _explore(self, obs):
        c, dt = self.cfg, self.dt
        kick = c.sigma * math.sqrt(dt) * self.rng.standard_normal(self.noise.shape)
        self.noise = self.noise * (1 - c.theta * dt) + kick
        if self.t < c.warmup:
            return self.rng.uniform(-1, 1, self.noise.shape)
        return np.clip(self.act(obs) + self.noise, -1, 1)

    # -- learning ----------------------------------------------------------------
    def update(self):
        c, b = self.cfg, self.buffer
        idx = self.rng.integers(0, b.n, c.batch)
        s, s2, a, r, d = (torch.as_tensor(x, dtype=torch.float32) for x in
                          (self.norm(b.s[idx]), self.norm(b.s2[idx]), b.a[idx], b.r[idx], b.d[idx]))
        loss_c = self.agent.critic_loss(s, a, r, d, s2)
        self.opt_critic.zero_grad()
        loss_c.backward()
        self.opt_critic.step()
        loss_a = self.agent.actor_loss(s)
        self.opt_actor.zero_grad()
        loss_a.backward()
        self.opt_actor.step()
        self.agent.polyak(c.tau)
        self.updates += 1
        self.losses.append((loss_c.item(), loss_a.item()))

    def eval_episodes(self):
        """Deterministic episodes from fixed seeds, each of the task's ``eval_horizon`` (one
        training episode unless the task sets ``eval_seconds``).

        Returns (return per second of the horizon, rewards after a termination
        counting 0 so that it also rewards survival; mean seconds survived)."""
        c = self.cfg
        envs = make_batch(c.env, c.eval_episodes, 1_000_003, c.dt, task(c.env).eval_horizon)
        obs, alive = envs.obs, np.ones(c.eval_episodes, bool)
        ret, length = np.zeros(c.eval_episodes), np.zeros(c.eval_episodes)
        for _ in range(envs.max_steps):
            _, r, te, tr, obs = envs.step(self.act(obs))
            ret += alive * r * self.dt
            length += alive * self.dt
            alive &= ~(te | tr)
            if not alive.any():
                break
        return float(ret.mean() / (envs.max_steps * self.dt)), float(length.mean())

    # -- loop --------------------------------------------------------------------
    def run(self):
        from tqdm import tqdm

        c = self.cfg
        t0, u0, w0 = self.t, self.updates, time.perf_counter()
        bar = tqdm(total=c.steps, initial=self.t, unit="step", disable=self.quiet,
                   desc=f"DAU {c.env}", smoothing=0.05)
        obs = self.envs.obs.copy()
        last_plot = time.perf_counter()
        while self.t < c.steps:
            a = self._explore(obs)
            s2, r, te, tr, nxt = self.envs.step(a)
            self.norm.update(s2)
            self.buffer.add(obs, a, r, te, s2)
            n = len(r)
            self.t += n
            self.sim_seconds += n * self.dt
            self.ep_ret += r * self.dt
            self.ep_len += 1
            for i in np.flatnonzero(te | tr):
                self.done_returns.append(self.ep_ret[i] / (self.ep_len[i] * self.dt))
                self.done_lengths.append(self.ep_len[i] * self.dt)
                self.ep_ret[i], self.ep_len[i], self.noise[i] = 0.0, 0, 0.0
            obs = nxt
            if self.t >= c.warmup and self.buffer.n >= self.fill:
                self.credit += n * c.utd
                while self.credit >= 1:
                    self.update()
                    self.credit -= 1
            bar.update(n)
            if self.t % c.eval_every < n:
                self.last_eval = self.eval_episodes()
                self._save(self.out / "snapshots" / f"{self.t:09d}.pt", replay=False)
                if self.last_eval[0] > self.best:
                    self.best = self.last_eval[0]
                    self._save(self.out / "best.pt", replay=False)
            if self.t % c.log_every < n:
                w = time.perf_counter() - w0
                self._log(w, (self.t - t0) / max(w, 1e-9), (self.updates - u0) / max(w, 1e-9))
                bar.set_postfix(ret=f"{self._recent()[0]:.3g}", ev=f"{self.last_eval[0]:.3g}")
            if self.t % c.ckpt_every < n or self.t >= c.steps:
                self._save(self.out / "last.pt", replay=True)
                if time.perf_counter() - last_plot > 300:
                    self.plot()
                    last_plot = time.perf_counter()
        bar.close()
        self.plot()
        return self

    def _recent(self, k=20):
        if not self.done_returns:
            return math.nan, math.nan
        return float(np.mean(self.done_returns[-k:])), float(np.mean(self.done_lengths[-k:]))

    def _log(self, wall, sps, ups):
        path = self.out / "log.csv"
        new = not path.exists()
        lc = np.mean(self.losses, 0) if self.losses else (math.nan, math.nan)
        self.losses = []
        with torch.no_grad():
            b = self.buffer
            k = min(b.n, 1024)
            v = self.agent.v(torch.as_tensor(self.norm(b.s[:k]), dtype=torch.float32)).mean().item()
        row = dict(step=self.t, sim_seconds=round(self.sim_seconds, 3), episodes=len(self.done_returns),
                   train_return_rate=self._recent()[0], train_episode_seconds=self._recent()[1],
                   eval_return_rate=self.last_eval[0], eval_episode_seconds=self.last_eval[1],
                   critic_loss=lc[0], actor_loss=lc[1], v_mean=v, updates=self.updates,
                   env_steps_per_s=round(sps, 1), updates_per_s=round(ups, 1), wall_seconds=round(wall, 1))
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, CSV_FIELDS)
            if new:
                w.writeheader()
            w.writerow(row)

    def plot(self):
        path = self.out / "log.csv"
        if not path.exists():
            return
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import pandas as pd

        df = pd.read_csv(path)
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
        ax[0].plot(df.sim_seconds / 3600, df.train_return_rate, label="train (exploring)")
        ax[0].plot(df.sim_seconds / 3600, df.eval_return_rate, ".-", label="eval (deterministic)")
        ax[0].set(xlabel="simulated hours", ylabel="return per simulated second",
                  title=f"DAU {self.cfg.env}, dt={self.dt:g} s")
        ax[0].legend()
        ax[1].semilogy(df.sim_seconds / 3600, df.critic_loss, label="critic loss")
        ax[1].set(xlabel="simulated hours", ylabel="loss")
        ax[1].legend()
        fig.tight_layout()
        fig.savefig(self.out / "curves.png", dpi=80)
        plt.close(fig)

    # -- checkpoints -------------------------------------------------------------
    def _restart_envs(self):
        """New episodes in every env, env i from ``reset(seed=restart_seed(seed, t) + i)``."""
        self.envs.reset(restart_seed(self.cfg.seed, self.t))
        self.noise[:], self.ep_ret[:], self.ep_len[:] = 0.0, 0.0, 0
        print(f"resume: the saved env state does not fit these envs; new episodes from seed "
              f"{restart_seed(self.cfg.seed, self.t)} (from seed {self.cfg.seed}, step {self.t})",
              file=sys.stderr)

    def _save(self, path, replay):
        ck = {"config": asdict(self.cfg), "dt": self.dt, "obs_dim": self.envs.obs_dim,
              "act_dim": self.envs.act_dim, "low": torch.from_numpy(self.envs.low.copy()),
              "high": torch.from_numpy(self.envs.high.copy()),
              "agent": self.agent.state_dict(), "norm": self.norm.state(),
              "opt_actor": self.opt_actor.state_dict(), "opt_critic": self.opt_critic.state_dict(),
              "t": self.t, "updates": self.updates, "credit": self.credit,
              "sim_seconds": self.sim_seconds, "best": self.best, "best_metric": self._best_metric(),
              "last_eval": list(self.last_eval),
              "done_returns": [float(x) for x in self.done_returns[-100:]],
              "done_lengths": [float(x) for x in self.done_lengths[-100:]],
              "n_done": len(self.done_returns), "losses": [list(x) for x in self.losses],
              "noise": torch.from_numpy(self.noise.copy()), "ep_ret": torch.from_numpy(self.ep_ret.copy()),
              "ep_len": torch.from_numpy(self.ep_len.copy()), "rng": _rng_state(self.rng),
              "torch_rng": torch.get_rng_state(), "envs": json.dumps(_jsonable(self.envs.get_state()))}
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(ck, tmp)
        os.replace(tmp, path)
        if replay:
            torch.save(self.buffer.state(), self.out / "replay.tmp")
            os.replace(self.out / "replay.tmp", self.out / "replay.pt")

    def _best_metric(self) -> str:
        """What ``best`` ranks: the return rate over the evaluation horizon (see :meth:`eval_episodes`)."""
        return f"horizon_rate/{task(self.cfg.env).eval_horizon:g}s"

    def _load(self, path, with_replay, refill=None):
        ck = torch.load(path, weights_only=True)
        self.agent.load_state_dict(ck["agent"])
        self.opt_actor.load_state_dict(ck["opt_actor"])
        self.opt_critic.load_state_dict(ck["opt_critic"])
        self.norm.load(ck["norm"])
        self.t, self.updates, self.credit = ck["t"], ck["updates"], ck["credit"]
        self.sim_seconds, self.best, self.last_eval = ck["sim_seconds"], ck["best"], tuple(ck["last_eval"])
        if ck.get("best_metric") != self._best_metric():
            # ranked by another measure, or over another evaluation horizon: rank again from here
            self.best = -math.inf
        self.losses = [tuple(x) for x in ck.get("losses", [])]
        pad = ck["n_done"] - len(ck["done_returns"])
        self.done_returns = [math.nan] * pad + list(ck["done_returns"])
        self.done_lengths = [math.nan] * pad + list(ck["done_lengths"])
        self.noise, self.ep_ret = ck["noise"].numpy().copy(), ck["ep_ret"].numpy().copy()
        self.ep_len = ck["ep_len"].numpy().copy()
        self.rng.bit_generator.state = json.loads(ck["rng"])
        torch.set_rng_state(ck["torch_rng"])
        envs = _unjson(json.loads(ck["envs"])) if "envs" in ck else None
        if not self.envs.restore(envs):
            self._restart_envs()
        if with_replay:
            self.buffer.load(torch.load(self.out / "replay.pt", weights_only=True))
        else:  # refill with the policy's own exploring transitions before updating
            self.fill = max(self.cfg.batch, self.cfg.warmup if refill is None else refill)
        log = self.out / "log.csv"
        if log.exists():  # drop rows written after the checkpoint (killed run)
            with open(log) as f:
                rows = list(csv.DictReader(f))
            with open(log, "w", newline="") as f:
                w = csv.DictWriter(f, CSV_FIELDS)
                w.writeheader()
                w.writerows(r for r in rows if int(r["step"]) <= self.t)


def restart_seed(seed: int, t: int) -> int:
    """The reset seed of envs whose saved state cannot be restored, from (run seed, transitions)."""
    return int(np.random.SeedSequence([seed, t]).generate_state(1)[0])


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return {"__array__": x.tolist(), "dtype": str(x.dtype)}
    if isinstance(x, np.generic):
        return x.item()
    return x


def _unjson(x):
    if isinstance(x, dict):
        if "__array__" in x:
            return np.array(x["__array__"], dtype=x["dtype"])
        return {k: _unjson(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_unjson(v) for v in x]
    return x


def train(cfg: Config, out, *, resume=False, quiet=False, refill=None) -> Trainer:
    """Run (or continue) DAU training; returns the finished :class:`Trainer`.

    ``refill``: with ``resume`` from a checkpoint without its replay buffer, the transitions the
    policy collects (exploring) before updates start again (default: the run's warm-up length).
    A buffer of a few thousand transitions of one policy lets the critic overfit it: an Ant run
    resumed with 10,000 fell from a training evaluation of 1.24 to -0.24 within 75,000 transitions."""
    return Trainer(cfg, out, resume=resume, quiet=quiet, refill=refill).run()


def export_npz(checkpoint, name: str, out) -> Path:
    """Write the actor of ``checkpoint`` with its observation normalisation as a
    NumPy ``.npz`` readable by :func:`mcquad.policies.mlp.load_npz`."""
    ck = torch.load(checkpoint, weights_only=True)
    cfg = ck["config"]
    t = task(cfg["env"])
    sd = {k: v for k, v in ck["agent"].items() if k.startswith("actor.net.")}
    arrays = {}
    for k, v in sd.items():  # actor.net.<index>.<weight|bias>
        _, _, idx, kind = k.split(".")
        arrays[f"layer{int(idx):02d}_{kind}"] = v.numpy().astype(np.float32)
    norm = ck["norm"]
    count = max(int(norm["count"]), 1)
    meta = {"name": name, "env_id": t.env_id, "env_kwargs": t.env_kwargs, "obs_dim": ck["obs_dim"],
            "act_dim": ck["act_dim"], "obs_clip": OBS_CLIP, "train_dt": ck["dt"],
            "train_steps": ck["t"], "gamma_per_second": cfg["gamma"], "layers": cfg["layers"],
            "hidden": cfg["hidden"]}
    return save_npz(out, meta, obs_mean=norm["mean"].numpy(), obs_std=np.sqrt(norm["m2"].numpy() / count + 1e-8),
                    act_low=ck["low"].numpy(), act_high=ck["high"].numpy(), layers=arrays)
