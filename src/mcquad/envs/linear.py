"""A stochastic linear system with a linear feedback policy and an exactly known value.

``dx = (a x + b u) dt + σ dW``, ``u = −k x + offset``, reward rate ``−(q x² + r u²)``,
``x0 ~ N(x0_mean, x0_std²)``, integrated by Euler–Maruyama at the fine step ``dt``
(seconds) over ``[0, T]``.  The feedback ``u = −k x`` is part of the plant: the
Env's action is an additive control offset in [−1, 1] (shape (1,)), and the shipped policy
``"linear/zero"`` sends 0, so the closed loop is the Ornstein–Uhlenbeck-type
process with ``a_cl = a − b k`` whose value :meth:`LinearQuadraticEnv.true_value_of`
gives in closed form.

**Reward samples.**  Step ``i`` returns the reward rate at the state it starts
from, ``r_i = −(q x_i² + r u_i²)`` at ``t_i = i dt`` (``u_i`` uses that step's
action), then advances ``x``.  An episode has ``L = T/dt + 1`` steps, so the
samples cover ``t = 0 .. T`` and the set's ``dt`` is the physical step:
sweeps integrate in seconds and the ground-truth trapezoid approximates
``∫_0^T r(t) dt``.

**Names.**  Throughout mcquad ``horizon`` counts fine steps (samples); this
env's length in seconds is the kwarg ``T`` (a horizon in seconds).
``horizon`` (samples) truncates it further when given.

**Randomness.**  ``reset(seed=s)`` draws ``x0`` then one standard normal per
step from the Env's ``np_random``; the batched simulator draws the same
numbers from a generator seeded the same way, and performs the same float64
operations in the same order, so the two agree bit for bit.
"""

from __future__ import annotations

import math
import numbers

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from ..errors import InvalidArgument
from .protocol import BatchedEnvBase, StepCounter, check_horizon, check_seeds

DEFAULTS = dict(a=1.0, b=1.0, sigma=0.5, k=2.0, q=1.0, r=0.1, x0_mean=1.0, x0_std=0.5, T=2.0, dt=1e-3)
_NONNEG = ("sigma", "x0_std", "q", "r")


def _params(**kw) -> dict:
    """Checked float parameters (defaults filled in); unknown names raise InvalidArgument."""
    for name in kw:
        if name not in DEFAULTS:
            raise InvalidArgument(f"unknown env argument {name!r}; known: {', '.join(DEFAULTS)}")
    p = {**DEFAULTS, **kw}
    for name, v in p.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise InvalidArgument(f"{name} must be a finite number, got {v!r}")
        p[name] = float(v)
        if name in _NONNEG and v < 0:
            raise InvalidArgument(f"{name} must be >= 0, got {v!r}")
    if p["dt"] <= 0 or p["T"] <= 0:
        raise InvalidArgument(f"dt and T must be > 0, got dt={p['dt']!r}, T={p['T']!r}")
    n = p["T"] / p["dt"]
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise InvalidArgument(f"T must be a whole number of steps dt, got T={p['T']!r}, dt={p['dt']!r}")
    return p


def _length(p: dict, horizon) -> int:
    """Samples per episode: ``T/dt + 1``, or ``horizon`` when that is smaller."""
    full = int(round(p["T"] / p["dt"])) + 1
    horizon = check_horizon(horizon)
    return full if horizon is None else min(horizon, full)


def _check_gamma(gamma) -> float:
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real) or not 0 < gamma <= 1:
        raise InvalidArgument(f"gamma must be in (0, 1], got {gamma!r}")
    return float(gamma)


def _int_exp(lam: float, t: float) -> float:
    """∫_0^t e^{λs} ds."""
    return t if lam == 0 else math.expm1(lam * t) / lam


def _int_t_exp(lam: float, t: float) -> float:
    """∫_0^t s e^{λs} ds."""
    if abs(lam * t) < 1e-6:  # series, avoids cancellation
        return t * t / 2 + lam * t ** 3 / 3
    return (math.exp(lam * t) * (lam * t - 1) + 1) / (lam * lam)


class LinearQuadraticEnv(BatchedEnvBase, gymnasium.Env):
    """Stochastic scalar linear system under linear feedback (see the module docstring).

    Parameters (all floats; defaults in :data:`DEFAULTS`)
    ----------
    a, b : drift ``a x + b u`` (1/s and control gain).
    sigma : diffusion σ >= 0 (state units / sqrt(s)).
    k : feedback gain, ``u = −k x + action``.
    q, r : state and control cost weights >= 0; reward rate ``−(q x² + r u²)``.
    x0_mean, x0_std : start state ``x0 ~ N(x0_mean, x0_std²)``.
    T : length of an episode in seconds (a whole number of steps).
    dt : Euler–Maruyama step in seconds.
    horizon : optional cap on the number of samples (fine steps), like every mcquad env.

    Observation (1,) float32 ``x``; action (1,) float32 control offset in [−1, 1] added to ``−k x``.
    ``info["t"]`` is the time in seconds of the returned observation.
    """

    metadata = {"render_modes": []}
    horizon = 2001  # samples at the defaults: T / dt + 1
    default_engine = "serial"  # vectorised NumPy: a chunk takes milliseconds, worker start-up would dominate
    default_chunk_size = 1000

    def __init__(self, horizon: int | None = None, render_mode: str | None = None, **kw):
        if render_mode is not None:
            raise InvalidArgument(f"render_mode {render_mode!r} is not supported (no rendering)")
        self.render_mode = None
        self.params = _params(**kw)
        self.length = _length(self.params, horizon)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.x = None
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        p = self.params
        self.x = p["x0_mean"] + p["x0_std"] * self.np_random.standard_normal()
        self._steps = 0
        return np.array([self.x], dtype=np.float32), {"t": 0.0}

    def step(self, action):
        if self.x is None:
            raise InvalidArgument("call reset before step")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (1,) or not np.all(np.abs(action) <= 1):
            raise InvalidArgument(f"action must be a (1,) offset in [-1, 1], got {action!r}")
        p = self.params
        x = np.array([self.x])
        u = -p["k"] * x + action.astype(np.float64)
        reward = -(p["q"] * x * x + p["r"] * u * u)
        xi = np.array([self.np_random.standard_normal()])
        x = x + (p["a"] * x + p["b"] * u) * p["dt"] + (p["sigma"] * math.sqrt(p["dt"])) * xi
        self.x = float(x[0])
        self._steps += 1
        return (np.array([self.x], dtype=np.float32), float(reward[0]), False, self._steps >= self.length,
                {"t": self._steps * p["dt"]})

    def true_value(self, gamma: float = 1.0) -> float:
        """The exact expected return of this env's episodes under the zero offset (:meth:`true_value_of`)."""
        return self.true_value_of(gamma=gamma, horizon=self.length, **self.params)

    # -- protocol for collection and sweeps --------------------------------------------------

    @classmethod
    def fine_dt(cls, **kw) -> float:
        """Seconds per fine step: ``dt``."""
        return _params(**kw)["dt"]

    @classmethod
    def trajectory_dt(cls, **kw) -> float:
        """The sample spacing of collected sets, in seconds (``dt``): sweeps integrate in physical time."""
        return _params(**kw)["dt"]

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, **kw) -> int:
        """Samples per episode: ``T/dt + 1``, or ``horizon`` when that is smaller."""
        return _length(_params(**kw), horizon)

    @classmethod
    def rollout_batch(cls, seeds, policy, *, horizon: int | None = None, on_steps=None,
                      **kw) -> list[np.ndarray]:
        """The reward-rate samples of one episode per reset seed, all in lock-step.

        seeds : (n,) non-negative ints.  policy : ``policy(obs (n, 1) float32, t (n,) seconds) ->
        (n, 1)`` offsets, called once per step.  Returns n float64 arrays of length
        ``L = T/dt + 1`` (or ``horizon``), equal to stepping the Env from ``reset(seed=s)``.
        ``on_steps``: optional progress callback (:mod:`mcquad.envs.protocol`).
        """
        p = _params(**kw)
        L = _length(p, horizon)
        seeds = check_seeds(seeds)
        n = len(seeds)
        if n == 0:
            return []
        counter = StepCounter(on_steps, n)
        x = np.empty(n)
        noise = np.empty((n, max(L - 1, 0)))
        for j, s in enumerate(seeds):
            rng = seeding.np_random(int(s))[0]
            x[j] = p["x0_mean"] + p["x0_std"] * rng.standard_normal()
            noise[j] = rng.standard_normal(L - 1)
        rewards = np.empty((n, L))
        a, b, k, q, r, dt = p["a"], p["b"], p["k"], p["q"], p["r"], p["dt"]
        sdt = p["sigma"] * math.sqrt(dt)
        for i in range(L):
            act = np.asarray(policy(x.astype(np.float32).reshape(n, 1), np.full(n, i * dt)))
            if act.shape != (n, 1) or not np.all(np.abs(act) <= 1):
                raise InvalidArgument(f"policy must return ({n}, 1) offsets in [-1, 1], "
                                      f"got {act.dtype} {act.shape}")
            u = -k * x + act[:, 0].astype(np.float32).astype(np.float64)
            rewards[:, i] = -(q * x * x + r * u * u)
            if i < L - 1:
                x = x + (a * x + b * u) * dt + sdt * noise[:, i]
            counter.tick(i)
        counter.close(n * L)
        return list(rewards)

    @classmethod
    def true_value_of(cls, gamma: float = 1.0, horizon: int | None = None, **kw) -> float:
        """Exact expected return ``∫_0^τ γ^t E[−(q x² + r u²)] dt`` under ``u = −k x``, τ = (L−1) dt.

        With ``α = a − b k``, ``E[x²](t) = P0 e^{2αt} + σ² (e^{2αt} − 1)/(2α)`` (``P0 + σ² t`` at α = 0),
        ``P0 = x0_mean² + x0_std²``, and the reward rate is ``−(q + r k²) E[x²]``; the integral
        against ``e^{t ln γ}`` is taken analytically.  This is the continuous-time value, so
        it also measures the Euler–Maruyama fine grid's own bias (:meth:`fine_grid_value_of`).
        """
        p = _params(**kw)
        rho = math.log(_check_gamma(gamma))
        tau = (_length(p, horizon) - 1) * p["dt"]
        alpha = p["a"] - p["b"] * p["k"]
        c = p["q"] + p["r"] * p["k"] ** 2
        P0 = p["x0_mean"] ** 2 + p["x0_std"] ** 2
        s2 = p["sigma"] ** 2
        if abs(alpha) * tau < 1e-9:
            second = P0 * _int_exp(rho, tau) + s2 * _int_t_exp(rho, tau)
        else:
            lam = 2 * alpha + rho
            second = P0 * _int_exp(lam, tau) + s2 * (_int_exp(lam, tau) - _int_exp(rho, tau)) / (2 * alpha)
        return -c * second

    @classmethod
    def fine_grid_value_of(cls, gamma: float = 1.0, horizon: int | None = None, **kw) -> float:
        """Exact expectation of the fine-grid trapezoid return of the Euler–Maruyama chain.

        ``E[x_{i+1}²] = (1 + α dt)² E[x_i²] + σ² dt``; the trapezoid over the L samples with
        weights ``γ^{i dt}``.  Its gap to :meth:`true_value_of` is the fine grid's bias.
        """
        p = _params(**kw)
        gamma = _check_gamma(gamma)
        L = _length(p, horizon)
        if L == 1:
            return 0.0
        dt = p["dt"]
        alpha = p["a"] - p["b"] * p["k"]
        c = p["q"] + p["r"] * p["k"] ** 2
        P = np.empty(L)
        P[0] = p["x0_mean"] ** 2 + p["x0_std"] ** 2
        g, s = (1 + alpha * dt) ** 2, p["sigma"] ** 2 * dt
        for i in range(1, L):  # a plain recurrence: exact in the same sense as the chain itself
            P[i] = g * P[i - 1] + s
        w = gamma ** (np.arange(L) * dt)
        f = -c * P * w
        return float(dt * (f.sum() - (f[0] + f[-1]) / 2))
