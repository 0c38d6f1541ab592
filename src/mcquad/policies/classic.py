"""Hand-made policies for the classic-control envs (``mcquad.envs.classic``).

Each is a picklable callable ``policy(obs, t=None) -> (batch,) int64`` with a
``name`` and ``needs_time`` attribute.  Arithmetic is element-wise (no matrix
products), so a row's action never depends on the batch it is evaluated in
and the batched simulator agrees exactly with stepping the Env one at a time.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import InvalidArgument

# Gymnasium CartPole's physical constants (mcquad.envs.classic uses the same).
_G, _M_CART, _M_POLE, _L = 9.8, 1.0, 0.1, 0.5


def cartpole_lqr_gain(q=(1.0, 1.0, 10.0, 1.0), r: float = 1.0) -> np.ndarray:
    """(4,) gain K of the continuous LQR for CartPole linearised upright: force = −K·(x, ẋ, θ, θ̇)."""
    m = _M_CART + _M_POLE
    denom = _L * (4.0 / 3.0 - _M_POLE / m)
    a_tt, b_t = _G / denom, -1.0 / (m * denom)  # θ̈ = a_tt θ + b_t F
    a_xt, b_x = -_M_POLE * _L / m * a_tt, 1.0 / m - _M_POLE * _L / m * b_t  # ẍ = a_xt θ + b_x F
    A = np.array([[0, 1, 0, 0], [0, 0, a_xt, 0], [0, 0, 0, 1], [0, 0, a_tt, 0]], dtype=float)
    B = np.array([[0], [b_x], [0], [b_t]], dtype=float)
    P = scipy.linalg.solve_continuous_are(A, B, np.diag(q), np.array([[r]]))
    return (B.T @ P / r).ravel()


def _as_obs(obs, dim: int) -> np.ndarray:
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != dim:
        raise InvalidArgument(f"obs must have shape (batch, {dim}), got {obs.shape}")
    return obs


class CartPoleBalance:
    """Bang-bang LQR: push right (1) when the LQR force −K·s is positive, else left (0)."""

    needs_time = False

    def __init__(self, gain=None, name: str = "cartpole/balance"):
        self.gain = tuple(float(g) for g in (cartpole_lqr_gain() if gain is None else gain))
        self.name = name

    def __call__(self, obs, t=None) -> np.ndarray:
        s = _as_obs(obs, 4)
        k0, k1, k2, k3 = self.gain
        force = -(k0 * s[:, 0] + k1 * s[:, 1] + k2 * s[:, 2] + k3 * s[:, 3])
        return (force > 0).astype(np.int64)

    def __repr__(self) -> str:
        return f"CartPoleBalance(gain={self.gain})"


class CartPoleDrop(CartPoleBalance):
    """Balance until ``t >= drop_time`` seconds, then always push left (0), so the pole falls.

    The start state alone decides the exact fall time.  ``t`` (batch,) is required.
    """

    needs_time = True

    def __init__(self, drop_time: float = 0.9, gain=None, name: str = "cartpole/drop"):
        super().__init__(gain, name)
        self.drop_time = float(drop_time)

    def __call__(self, obs, t=None) -> np.ndarray:
        if t is None:
            raise InvalidArgument(f"policy {self.name!r} needs t, the simulated time of each row (seconds)")
        actions = super().__call__(obs)
        t = np.asarray(t, dtype=np.float64)
        if t.shape != actions.shape:
            raise InvalidArgument(f"t must have shape {actions.shape}, got {t.shape}")
        # t is i * tau, so step i with exact time drop_time may round just below it;
        # 1e-9 s is far below any fine step.
        actions[t >= self.drop_time - 1e-9] = 0
        return actions

    def __repr__(self) -> str:
        return f"CartPoleDrop(drop_time={self.drop_time}, gain={self.gain})"


class MountainCarEnergy:
    """Pump energy: push in the direction of the velocity (2 right, 0 left).

    At rest (v = 0, e.g. every start state) push the way gravity pulls, downhill,
    so the first swing already adds energy.
    """

    needs_time = False

    def __init__(self, name: str = "mountaincar/energy"):
        self.name = name

    def __call__(self, obs, t=None) -> np.ndarray:
        s = _as_obs(obs, 2)
        x, v = s[:, 0], s[:, 1]
        downhill_right = np.cos(3.0 * x) < 0  # gravity term −0.0025 cos 3x > 0
        right = np.where(v == 0, downhill_right, v > 0)
        return np.where(right, 2, 0).astype(np.int64)

    def __repr__(self) -> str:
        return "MountainCarEnergy()"


def cartpole_balance() -> CartPoleBalance:
    """The ``"cartpole/balance"`` policy."""
    return CartPoleBalance()


def cartpole_drop() -> CartPoleDrop:
    """The ``"cartpole/drop"`` policy (balance, then push left from t = 0.9 s)."""
    return CartPoleDrop()


def mountaincar_energy() -> MountainCarEnergy:
    """The ``"mountaincar/energy"`` policy."""
    return MountainCarEnergy()


def linear_zero():
    """The ``"linear/zero"`` policy of ``mcquad/LinearQuadratic-v0``: offset 0, so the closed loop is
    the env's own feedback ``u = −k x``."""
    def policy(obs, t=None):
        return np.zeros((len(obs), 1), dtype=np.float32)

    policy.name = "linear/zero"
    return policy
