"""Classic control at a fine time step: CartPole and MountainCar.

Both are Gymnasium's own dynamics with the time step divided by ``refine``
(default 100, the paper's setting), so ``refine = 1`` agrees step for step
with Gymnasium's ``CartPole-v1`` / ``MountainCar-v0`` from the same state
under the same actions, and ``reset(seed=s)`` gives the same start state as
theirs (the same ``np_random`` calls).  ``env.unwrapped.state`` holds the
physical state exactly as theirs does and may be set.

**Reward samples.**  ``r[i]`` (``i = 0 .. L-1``) is the reward of fine step
``i``, the transition from fine state ``i`` to ``i + 1``; the episode ends at
termination (the terminating step's reward included) or at the horizon.  The
ground-truth return of a trajectory is the trapezoid over these samples in
units of fine steps (DESIGN.md "Semantics").

**Time.**  The simulated time of fine state ``i`` is ``i * fine_dt`` — seconds
for CartPole (``tau``), base steps for MountainCar (which has no physical
time: ``fine_dt = 1 / refine``).  ``info["t"]`` from ``reset``/``step`` is the
time of the returned observation, and the batched simulator passes the same
value (computed the same way) to time-dependent policies.

The step is one Numba kernel over a batch of states, used both by ``Env.step``
(a batch of one) and by the batched simulator ``rollout_batch``, so the two
agree bit for bit.
"""

from __future__ import annotations

import math
import numbers

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control import utils
from gymnasium.utils import seeding
from numba import njit

from ..errors import InvalidArgument
from .protocol import BatchedEnvBase, StepCounter, check_horizon, check_seeds

# Gymnasium CartPole-v1 constants, spelled and combined exactly as there so
# that every floating-point operation is the same one.
_GRAVITY = 9.8
_MASSCART = 1.0
_MASSPOLE = 0.1
_TOTAL_MASS = _MASSPOLE + _MASSCART
_LENGTH = 0.5  # half the pole's length
_POLEMASS_LENGTH = _MASSPOLE * _LENGTH
_FORCE_MAG = 10.0
_BASE_TAU = 0.02
THETA_THRESHOLD = 12 * 2 * math.pi / 360
X_THRESHOLD = 2.4

# Gymnasium MountainCar-v0 constants.
_MIN_POSITION = -1.2
_MAX_POSITION = 0.6
_MAX_SPEED = 0.07
_GOAL_POSITION = 0.5
_GOAL_VELOCITY = 0.0
_FORCE = 0.001
_MC_GRAVITY = 0.0025

CARTPOLE_REWARDS = ("constant", "smooth")


def _check_refine(refine) -> int:
    if isinstance(refine, bool) or not isinstance(refine, numbers.Integral) or refine < 1:
        raise InvalidArgument(f"refine must be a positive integer, got {refine!r}")
    return int(refine)


def _check_reward(reward) -> bool:
    """True for the smooth CartPole reward."""
    if reward not in CARTPOLE_REWARDS:
        raise InvalidArgument(f"unknown reward {reward!r}; choose one of {', '.join(CARTPOLE_REWARDS)}")
    return reward == "smooth"


def _no_unknown(kwargs: dict) -> None:
    if kwargs:
        raise InvalidArgument(f"unknown env argument {next(iter(kwargs))!r}")


@njit(cache=True)
def _cartpole_kernel(states, actions, tau, smooth, alive, k, rewards):
    """Advance every row of ``states`` (n, 4) by one fine step, in place.

    ``actions`` (n,) in {0, 1}; the reward of row j goes to
    ``rewards[alive[j], k]``.  Returns ``(terminated (n,) bool, bad)`` where
    ``bad`` is the first row with an invalid action (nothing stepped) or -1.
    """
    n = states.shape[0]
    terminated = np.zeros(n, dtype=np.bool_)
    for j in range(n):
        a = actions[j]
        if a != 0 and a != 1:
            return terminated, j
    for j in range(n):
        a = actions[j]
        x = states[j, 0]
        x_dot = states[j, 1]
        theta = states[j, 2]
        theta_dot = states[j, 3]
        force = _FORCE_MAG if a == 1 else -_FORCE_MAG
        costheta = math.cos(theta)
        sintheta = math.sin(theta)
        temp = (force + _POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / _TOTAL_MASS
        thetaacc = (_GRAVITY * sintheta - costheta * temp) / (
            _LENGTH * (4.0 / 3.0 - _MASSPOLE * (costheta * costheta) / _TOTAL_MASS))
        xacc = temp - _POLEMASS_LENGTH * thetaacc * costheta / _TOTAL_MASS
        x = x + tau * x_dot
        x_dot = x_dot + tau * xacc
        theta = theta + tau * theta_dot
        theta_dot = theta_dot + tau * thetaacc
        states[j, 0] = x
        states[j, 1] = x_dot
        states[j, 2] = theta
        states[j, 3] = theta_dot
        terminated[j] = (x < -X_THRESHOLD or x > X_THRESHOLD
                         or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD)
        if smooth:
            frac = (THETA_THRESHOLD * THETA_THRESHOLD - theta * theta) / (THETA_THRESHOLD * THETA_THRESHOLD)
            rewards[alive[j], k] = math.sqrt(frac) if frac > 0.0 else 0.0
        else:
            rewards[alive[j], k] = 1.0
    return terminated, -1


@njit(cache=True)
def _mountaincar_kernel(states, actions, delta, smooth, alive, k, rewards):
    """Advance every row of ``states`` (n, 2) by ``delta`` base steps; see ``_cartpole_kernel``."""
    n = states.shape[0]
    terminated = np.zeros(n, dtype=np.bool_)
    for j in range(n):
        a = actions[j]
        if a < 0 or a > 2:
            return terminated, j
    for j in range(n):
        a = actions[j]
        position = states[j, 0]
        velocity = states[j, 1]
        # delta * (...) is exactly Gymnasium's increment when delta == 1.
        velocity = velocity + delta * ((a - 1) * _FORCE - _MC_GRAVITY * math.cos(3 * position))
        velocity = min(max(velocity, -_MAX_SPEED), _MAX_SPEED)
        position = position + delta * velocity
        position = min(max(position, _MIN_POSITION), _MAX_POSITION)
        if position == _MIN_POSITION and velocity < 0:
            velocity = 0.0
        states[j, 0] = position
        states[j, 1] = velocity
        terminated[j] = position >= _GOAL_POSITION and velocity >= _GOAL_VELOCITY
        rewards[alive[j], k] = -1.0
    return terminated, -1


class _FineEnv(BatchedEnvBase, gymnasium.Env):
    """Shared step/reset/batched-rollout machinery; subclasses set the physics.

    ``horizon`` (class) is the horizon at the default ``refine``; an instance's is its own.
    """

    metadata = {"render_modes": []}
    _obs_dim: int
    _kernel = None
    _base_horizon: int

    def __init__(self, refine: int = 100, horizon: int | None = None, render_mode: str | None = None):
        self.refine = _check_refine(refine)
        horizon = check_horizon(horizon)
        self.horizon = self._base_horizon * self.refine if horizon is None else horizon
        if render_mode is not None:
            raise InvalidArgument(f"render_mode {render_mode!r} is not supported (no rendering)")
        self.render_mode = None
        self.state = None
        self._steps = 0
        self._terminated = False
        self._buf = np.zeros((1, 1))
        self._alive = np.zeros(1, dtype=np.int64)

    # -- per-env hooks -----------------------------------------------------
    @classmethod
    def _start_state(cls, np_random, low=None, high=None) -> np.ndarray:
        raise NotImplementedError

    @classmethod
    def _params(cls, **kw) -> tuple[float, bool]:
        """(step size passed to the kernel, smooth flag)."""
        raise NotImplementedError

    # -- gymnasium API -----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        low, high = utils.maybe_parse_reset_bounds(options, *self._reset_bounds)
        self.state = self._start_state(self.np_random, low, high)
        self._steps = 0
        self._terminated = False
        return np.array(self.state, dtype=np.float32), {"t": 0.0}

    def step(self, action):
        if not self.action_space.contains(action):
            raise InvalidArgument(f"action {action!r} is not in {self.action_space}")
        if self.state is None:
            raise InvalidArgument("call reset before step")
        states = np.array(self.state, dtype=np.float64).reshape(1, self._obs_dim)
        terminated, _ = type(self)._kernel(states, np.array([int(action)], dtype=np.int64), self._step_size,
                                           self._smooth, self._alive, 0, self._buf)
        self.state = states[0]
        # After termination Gymnasium's CartPole pays 0 and MountainCar keeps paying its reward.
        reward = 0.0 if self._terminated and self._zero_after_end else float(self._buf[0, 0])
        self._terminated = self._terminated or bool(terminated[0])
        self._steps += 1
        truncated = self._steps >= self.horizon
        return (np.array(self.state, dtype=np.float32), reward, bool(terminated[0]), truncated,
                {"t": self._steps * self._step_time})

    # -- batched simulator ------------------------------------------------
    @classmethod
    def start_states(cls, seeds) -> np.ndarray:
        """(n, obs_dim) float64: the state after ``reset(seed=s)`` for each seed."""
        seeds = check_seeds(seeds)
        low, high = cls._reset_bounds
        return np.array([cls._start_state(seeding.np_random(int(s))[0], low, high) for s in seeds],
                        dtype=np.float64).reshape(len(seeds), cls._obs_dim)

    @classmethod
    def trajectory_steps(cls, horizon: int | None = None, refine: int = 100, **kw) -> int:
        """``horizon`` if given, else the env's ``base horizon * refine`` fine steps."""
        cls._params(refine=refine, **kw)
        horizon = check_horizon(horizon)
        return cls._base_horizon * refine if horizon is None else horizon

    @classmethod
    def rollout_batch(cls, seeds, policy, *, horizon: int | None = None, on_steps=None, refine: int = 100,
                      **kw) -> list[np.ndarray]:
        """Roll out ``policy`` from the reset state of every seed, all in lock-step.

        Parameters
        ----------
        seeds : (n,) non-negative ints; start ``j`` is the state after ``reset(seed=seeds[j])``.
        policy : ``policy(obs, t) -> actions`` with ``obs`` (n_alive, obs_dim) float32
            (the Env's observations), ``t`` (n_alive,) float64 simulated time of
            each row (see the module docstring for units); called once per fine step.
        horizon : maximum fine steps (default: the env's horizon at this ``refine``).
        on_steps : optional progress callback (:mod:`mcquad.envs.protocol`).

        Returns
        -------
        list of n 1-D float64 arrays, the rewards of each fine step until
        termination (inclusive) or the horizon: exactly what stepping the Env
        from the same reset gives.
        """
        horizon = cls.trajectory_steps(horizon, refine=refine, **kw)
        step_size, smooth = cls._params(refine=refine, **kw)
        step_time = cls.fine_dt(refine=refine, **kw)
        states = cls.start_states(seeds)
        n = len(states)
        counter = StepCounter(on_steps, n)
        rewards = np.empty((n, horizon), dtype=np.float64)
        lengths = np.full(n, horizon, dtype=np.int64)
        alive = np.arange(n, dtype=np.int64)
        kernel = cls._kernel
        for k in range(horizon):
            if not len(alive):
                break
            actions = np.asarray(policy(states.astype(np.float32), np.full(len(alive), k * step_time)))
            if actions.shape != (len(alive),) or actions.dtype.kind not in "iu":
                raise InvalidArgument(f"policy must return ({len(alive)},) integer actions, "
                                      f"got {actions.dtype} {actions.shape}")
            terminated, bad = kernel(states, actions.astype(np.int64, copy=False), step_size, smooth,
                                     alive, k, rewards)
            if bad >= 0:
                raise InvalidArgument(f"policy returned action {actions[bad]!r}, not in {cls._action_space}")
            if terminated.any():
                lengths[alive[terminated]] = k + 1
                keep = ~terminated
                states, alive = states[keep], alive[keep]
            counter.tick(k)
        counter.close(n * horizon)
        return [rewards[j, :lengths[j]].copy() for j in range(n)]


class CartPoleEnv(_FineEnv):
    """Gymnasium CartPole-v1 with ``tau = 0.02 / refine``.

    Parameters
    ----------
    refine : fine steps per base step (default 100).
    reward : ``"constant"`` (1 per fine step, Gymnasium's) or ``"smooth"``:
        ``sqrt(max(0, (θmax² − θ²) / θmax²))`` of the new pole angle θ,
        θmax = 12° in radians, so quadrature is not trivially exact.
    horizon : fine steps before truncation (default ``500 * refine``).

    Observation (4,) float32 ``(x, ẋ, θ, θ̇)`` (m, m/s, rad, rad/s); action
    0 (push left) or 1 (push right); terminates when |x| > 2.4 or |θ| > 12°.
    ``fine_dt`` is ``tau`` in seconds.
    """

    _obs_dim = 4
    _kernel = staticmethod(_cartpole_kernel)
    _base_horizon = 500
    horizon = 500 * 100
    _reset_bounds = (-0.05, 0.05)
    _zero_after_end = True
    _action_space = spaces.Discrete(2)

    def __init__(self, refine: int = 100, reward: str = "constant", horizon: int | None = None,
                 render_mode: str | None = None):
        super().__init__(refine, horizon, render_mode)
        self._step_size, self._smooth = self._params(refine=self.refine, reward=reward)
        self._step_time = self._step_size
        self.reward = reward
        self.tau = self._step_size
        self.theta_threshold_radians = THETA_THRESHOLD
        self.x_threshold = X_THRESHOLD
        high = np.array([X_THRESHOLD * 2, np.inf, THETA_THRESHOLD * 2, np.inf], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Discrete(2)

    @classmethod
    def _start_state(cls, np_random, low=-0.05, high=0.05):
        return np_random.uniform(low=low, high=high, size=(4,))

    @classmethod
    def _params(cls, refine=100, reward="constant", **unknown):
        _no_unknown(unknown)
        return _BASE_TAU / _check_refine(refine), _check_reward(reward)

    @classmethod
    def fine_dt(cls, refine: int = 100, reward: str = "constant", **unknown) -> float:
        """Seconds per fine step: ``tau = 0.02 / refine``."""
        return cls._params(refine=refine, reward=reward, **unknown)[0]


class MountainCarEnv(_FineEnv):
    """Gymnasium MountainCar-v0 with the step divided by ``refine``.

    ``v += δ((a − 1)·0.001 − 0.0025 cos 3x)``, ``v`` clipped to ±0.07,
    ``x += δ v``, ``x`` clipped to [−1.2, 0.6] with ``v = 0`` when the car hits
    the left wall moving left, ``δ = 1 / refine``.  Reward −1 per fine step;
    terminates at ``x ≥ 0.5`` with ``v ≥ 0``; horizon ``200 * refine`` fine steps.

    Observation (2,) float32 ``(x, v)``; actions 0 (left), 1 (none), 2 (right).
    MountainCar has no physical time: ``fine_dt = 1 / refine`` in base steps.
    """

    _obs_dim = 2
    _kernel = staticmethod(_mountaincar_kernel)
    _base_horizon = 200
    horizon = 200 * 100
    _reset_bounds = (-0.6, -0.4)
    _zero_after_end = False
    _action_space = spaces.Discrete(3)

    def __init__(self, refine: int = 100, horizon: int | None = None, render_mode: str | None = None):
        super().__init__(refine, horizon, render_mode)
        self._step_size, self._smooth = self._params(refine=self.refine)
        self._step_time = self._step_size
        self.min_position, self.max_position = _MIN_POSITION, _MAX_POSITION
        self.max_speed, self.goal_position, self.goal_velocity = _MAX_SPEED, _GOAL_POSITION, _GOAL_VELOCITY
        self.observation_space = spaces.Box(np.array([_MIN_POSITION, -_MAX_SPEED], dtype=np.float32),
                                            np.array([_MAX_POSITION, _MAX_SPEED], dtype=np.float32),
                                            dtype=np.float32)
        self.action_space = spaces.Discrete(3)

    @classmethod
    def _start_state(cls, np_random, low=-0.6, high=-0.4):
        return np.array([np_random.uniform(low=low, high=high), 0])

    @classmethod
    def _params(cls, refine=100, **unknown):
        _no_unknown(unknown)
        return 1.0 / _check_refine(refine), False

    @classmethod
    def fine_dt(cls, refine: int = 100, **unknown) -> float:
        """Base steps per fine step, ``1 / refine`` (MountainCar has no physical time)."""
        return cls._params(refine=refine, **unknown)[0]
