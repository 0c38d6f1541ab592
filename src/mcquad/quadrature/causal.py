"""Causal sampling: each next observation time is chosen from past observations only.

Step-size control as in an ODE solver, on the weighted integrand ``y_i = w_i r_i``.
After observing index t (observations ``t_0 = 0 < t_1 < ... < t_k = t``), the next
index is ``min(t + n, L-1)``; the run always ends with L-1, and nothing after t is
read before t + n is chosen.  The step n (in samples) comes from a local error
model of the rule, with the time derivative D estimated by a divided difference
over the last ``p + 1`` observations (p = the rule's order):

- ``"trapezoid"`` (p = 2): local error of one step H (seconds, ``H = n dt``) is
  ``H^3 |f''| / 12``, with ``D = 2 f[t_{k-2}, t_{k-1}, t_k]``;
- ``"simpson"`` (p = 4): error of a pair of steps H is ``(2H)^5 |f''''| / 2880``,
  ``D = 24 f[t_{k-4}, ..., t_k]``; the step changes only after a completed pair,
  so each Simpson pair has equal halves (except where L-1 cuts the last one).

The step is chosen so that the error per unit time equals ``tol / T``, with
``T = (L-1) dt`` (the horizon, taken as known in advance), which minimises the
summed absolute local errors for a given number of steps: trapezoid
``H = (12 tol / (T |D|))^(1/2)``, Simpson ``H = (180 tol / (T |D|))^(1/4)``,
times a safety factor 0.9.  The step is kept as a real number of samples ``h``
(the observation step is ``floor(h) >= 1``) and limited, as ODE solvers do, so one
odd estimate cannot derail it:

- start-up: the first p steps are ``min_step`` (default 1; p + 1 observations are needed for D); then
  ``h`` may grow by up to 4x per update until the first update that does not ask
  for more than that (``D == 0`` asks for the maximum), so that an unknown
  signal is approached in ~log4(h) steps;
- afterwards ``h`` changes by a factor in ``[0.9, 1.1]`` per update: smoothly
  varying steps keep much of the cancellation of local errors that makes the
  uniform trapezoid hard to beat (measured in benchmarks/README.md).

Steps are never rejected: a live system cannot go back, so a too-large step
is corrected only from the next one on.

The value is the rule over the observed pivots: the trapezoid, or the
composite Simpson of :mod:`.simpson` (exact where the pivots are consecutive
samples).  ``tol = 0`` keeps n = 1: every sample is observed and the value is G
(bitwise, for the trapezoid).
"""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np

from ..errors import InvalidArgument
from .compiled import composite
from .kernels import batch_loop, batch_outputs, jit, wr
from . import lazy
from .validate import finite_results, validate

SAFETY = 0.9
RAMP = 4.0
GROW = 1.1
SHRINK = 0.9


@jit
def _divided(ts, ys, k, p, dt, d, tt):
    """p! times the p-th divided difference of the last p+1 entries (ring buffers of size 5), time in seconds.

    ``d`` and ``tt`` are scratch arrays of 5 (allocated once per trajectory: this runs at every step).
    """
    for q in range(p + 1):
        idx = (k - p + q) % 5
        d[q] = ys[idx]
        tt[q] = ts[idx] * dt
    for level in range(1, p + 1):
        for q in range(p, level - 1, -1):
            d[q] = (d[q] - d[q - 1]) / (tt[q] - tt[q - level])
    f = 1.0
    for q in range(2, p + 1):
        f *= q
    return f * d[p]


@jit
def _next_step(TD, hf, ramp, tol, p, C, dt, min_step):
    """The step control after an update: ``(hf, ramp, step)`` from ``TD = T |D|``, the previous
    ``hf`` and ``ramp``, and the rule's order ``p`` and error constant ``C``."""
    grow = RAMP if ramp else GROW
    want = hf * grow if TD == 0.0 else SAFETY * (C * tol / TD) ** (1.0 / p) / dt
    if TD != 0.0 and want <= hf * grow:
        ramp = False
    hf = max(min(max(want, hf * SHRINK), hf * grow), float(min_step))
    return hf, ramp, int(math.floor(hf))


@jit
def _causal_core(r, tol, dt, gamma, code, p, C, period, min_step, piv):
    """Causal sampler on one trajectory: (value, n_points); all pivots into piv (size L).

    Only ``r[t]`` for the indices t it decides to observe is read, in increasing order.
    """
    L = r.shape[0]
    piv[0] = 0
    if L == 1:
        return 0.0, 1
    last = L - 1
    T = last * dt
    ts = np.empty(5, np.int64)
    ys = np.empty(5, np.float64)
    d = np.empty(5, np.float64)
    tt = np.empty(5, np.float64)
    ts[0] = 0
    ys[0] = wr(r, 0, dt, gamma)
    k = 0  # index of the latest observation
    t = 0
    ramp = True
    hf = float(min_step)  # the step as a real number of samples: growth limits act on it, not on its floor
    step = min_step
    while t < last:
        nxt = min(t + step, last)
        y = wr(r, nxt, dt, gamma)
        k += 1
        ts[k % 5] = nxt
        ys[k % 5] = y
        piv[k] = nxt
        t = nxt
        if k >= p and k % period == 0:
            TD = T * abs(_divided(ts, ys, k, p, dt, d, tt))  # 0 also when the product underflows
            hf, ramp, step = _next_step(TD, hf, ramp, tol, p, C, dt, min_step)
    n = k + 1
    return composite(code, r, piv, n, dt, gamma), n


@batch_loop
def _many(rewards, offsets, tol, dt, gamma, code, p, C, period, min_step):
    S, values, counts = batch_outputs(offsets)
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        piv = np.empty(r.shape[0], np.int64)
        values[s], counts[s] = _causal_core(r, tol, dt, gamma, code, p, C, period, min_step, piv)
    return values, counts


def _min_step(min_step) -> int:
    if isinstance(min_step, (bool, np.bool_)) or not isinstance(min_step, numbers.Integral) or min_step < 1:
        raise InvalidArgument(f"min_step must be an integer >= 1, got {min_step!r}")
    return int(min_step)


def _rule_args(rule):
    """(code, order, error constant, panel) of ``rule`` for the kernels; InvalidArgument if unusable."""
    if not (isinstance(rule.order, int) and 1 <= rule.order <= 4) or rule.panel < 1:
        raise InvalidArgument(f"rule {rule.name!r} has order {rule.order!r}; causal needs an order in 1..4")
    return rule.code, rule.order, float(rule.error_constant), int(rule.panel)


@finite_results
def causal(rewards, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", min_step=1):
    """Causal step-size-controlled sampling of one trajectory (see the module docstring).

    rewards : (L,) reward rate at ``t_i = i*dt``; tol : >= 0 target total error in
    value units (reward x time); min_step : int >= 1, the smallest step in samples,
    which bounds the cost by ``ceil((L-1) / min_step) + 1`` points whatever the
    signal (noisy rewards drive the step down to it).  Returns a
    :class:`QuadResult`; pivot k+1 depends only on the rewards at pivots 0..k.
    """
    from .core import QuadResult

    a = validate(rewards=rewards, tol=tol, dt=dt, gamma=gamma, rule=rule)
    code, p, C, period = _rule_args(a.rule)
    ms = _min_step(min_step)
    if code is None:
        value, pivots = lazy.generic_single(a.rewards, lambda obs: lazy.causal_tasks(
            obs, a.rule, a.tol, a.dt, a.gamma, ms, _divided, _next_step))
        return QuadResult(float(value), len(pivots), pivots)
    piv = np.empty(a.rewards.shape[0], np.int64)
    value, n = _causal_core(a.rewards, a.tol, a.dt, a.gamma, code, p, C, period, ms, piv)
    return QuadResult(float(value), int(n), piv[:n].copy())


@finite_results
def causal_many(trajectories, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", min_step=1, parallel=False):
    """Causal sampling of S trajectories: ``(values (S,) float64, n_points (S,) int64)``, as
    :func:`causal`."""
    a = validate(trajectories=trajectories, tol=tol, dt=dt, gamma=gamma, rule=rule)
    code, p, C, period = _rule_args(a.rule)
    ms = _min_step(min_step)
    return lazy.run(a, lambda obs: lazy.causal_tasks(obs, a.rule, a.tol, a.dt, a.gamma, ms, _divided,
                                                     _next_step),
                    lambda r, o: _many(r, o, a.tol, a.dt, a.gamma, code, p, C, period, ms, parallel=parallel))
