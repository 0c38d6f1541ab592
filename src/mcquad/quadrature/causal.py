"""Causal sampling: each next observation is chosen from the observations read before it.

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

A step is refined when what it skipped shows: after each observation the
error estimate of the step just taken, ``T |D| H^p / C`` with D through its
end, is compared with its share of the tolerance; above ``REFINE`` (2) times
that share, the observation is kept for later (it is charged, and reached
again at no cost), the sampler goes back to the step's start and halves the
step.  So a jump that a long step jumps over is found: with the trapezoid at
every step, with Simpson (whose pairs must keep their halves) at the last one,
where a terminal jump is.  Each observation is still chosen from the
observations read before it (``tests/quadrature/test_causal.py`` checks the
order a reward source is asked in), but observations are no longer in time
order.

The value is the rule over the observed pivots: the trapezoid, or the
composite Simpson of :mod:`.simpson` (exact where the pivots are consecutive
samples).  ``tol = 0`` keeps ``n = min_step`` whatever the signal (a constant
one included): with ``min_step = 1`` every sample is observed and the value is
G (bitwise, for the trapezoid).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import lazy
from .bisection import FULL
from .compiled import composite
from .kernels import batch_loop, batch_outputs, jit, wr
from .results import Batch, QuadResult
from .validate import finite_results, validate

SAFETY = 0.9
RAMP = 4.0
GROW = 1.1
SHRINK = 0.9
REFINE = 2.0
"""A step whose error estimate, from the divided difference through its end, exceeds REFINE times its
share of tol is refined (see the module docstring)."""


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
    ``hf`` and ``ramp``, and the rule's order ``p`` and error constant ``C``.  ``tol = 0`` keeps the
    smallest step: the finest setting observes every ``min_step``-th sample whatever the signal."""
    if tol == 0.0:
        return float(min_step), False, min_step
    grow = RAMP if ramp else GROW
    want = hf * grow if TD == 0.0 else SAFETY * (C * tol / TD) ** (1.0 / p) / dt
    if TD != 0.0 and want <= hf * grow:
        ramp = False
    hf = max(min(max(want, hf * SHRINK), hf * grow), float(min_step))
    return hf, ramp, int(math.floor(hf))


K, T, RAMPING, STEP, PHASE, NF = 0, 1, 2, 3, 4, 5  # stt: the latest observation's number and index, the step
STATE = 6  # control, the number of observations ahead of t (kept by refinements)
FUTURE = 64  # refinements halve a step: at most log2(L) <= 63 observations are ever ahead of t
START, STEPPING, DONE = 0, 1, 2


@jit
def machine(r, known, lazy, tol, dt, gamma, p, C, period, min_step, piv, ts, ys, d, tt, fi, fy, stt, fst, req):
    """Advance the causal sampler on one trajectory; returns the number of points asked (0: finished).

    ``p``, ``C``, ``period``: the rule's order, error constant and panel; ``piv`` receives the
    pivots in order (L entries on arrays; against a reward source, ``lazy``, it may be shorter and
    :data:`.bisection.FULL` asks for a longer one, contents kept); ``ts``, ``ys`` (5,) the ring of
    the last observations, ``d``, ``tt`` (5,) scratch, ``fi``, ``fy`` (FUTURE,) the observations
    ahead of t kept by refinements (a stack, nearest on top); ``stt`` (STATE,) int64, zero to start, and
    ``fst`` (1,) float64 the step control.  Only ``r[t]`` for the indices t it decides to observe
    is read, in increasing order: the one point a call asks is the next observation.  When finished
    the pivots are ``piv[:stt[K] + 1]``.
    """
    L = r.shape[0]
    if stt[PHASE] == START:
        if lazy and not known[0]:
            req[0] = 0
            return 1
        piv[0] = 0
        stt[K] = 0
        if L == 1:
            stt[PHASE] = DONE
            return 0
        ts[0] = 0
        ys[0] = wr(r, 0, dt, gamma)
        stt[T] = 0
        stt[RAMPING] = 1
        fst[0] = float(min_step)  # the step as a real number of samples: growth limits act on it, not its floor
        stt[STEP] = min_step
        stt[PHASE] = STEPPING
    if stt[PHASE] == DONE:
        return 0
    last = L - 1
    Tsec = last * dt
    k, t, ramp, step, hf, nf = stt[K], stt[T], stt[RAMPING] == 1, stt[STEP], fst[0], stt[NF]
    while t < last:
        nxt = min(t + step, last)
        if lazy and k + 2 > piv.shape[0]:
            return FULL
        if nf > 0 and fi[nf - 1] <= nxt:  # an observation kept by a refinement: already read
            nf -= 1
            nxt = fi[nf]
            y = fy[nf]
        else:
            if lazy:
                if not known[nxt]:
                    stt[NF] = nf
                    req[0] = nxt
                    return 1
            y = wr(r, nxt, dt, gamma)
        k += 1
        ts[k % 5] = nxt
        ys[k % 5] = y
        piv[k] = nxt
        prev = t
        t = nxt
        if k >= p:
            TD = Tsec * abs(_divided(ts, ys, k, p, dt, d, tt))  # 0 also when the product underflows
            gap = nxt - prev
            if (tol > 0.0 and gap >= 2 and gap > min_step and (period == 1 or t == last)
                    and TD * (gap * dt) ** p / C > REFINE * tol):
                # The step just taken missed more than its share: keep its end for later, go back, halve it.
                fi[nf] = nxt
                fy[nf] = y
                nf += 1
                k -= 1
                t = prev
                step = max(gap // 2, min_step)
                hf = float(step)
                ramp = False
            elif k % period == 0:
                hf, ramp, step = _next_step(TD, hf, ramp, tol, p, C, dt, min_step)
        stt[K], stt[T], stt[RAMPING], stt[STEP], fst[0], stt[NF] = k, t, 1 if ramp else 0, step, hf, nf
    stt[PHASE] = DONE
    return 0


@jit
def _ring():
    """The machine's small arrays: ``ts, ys, d, tt, fi, fy, stt, fst``."""
    return (np.empty(5, np.int64), np.empty(5, np.float64), np.empty(5, np.float64), np.empty(5, np.float64),
            np.empty(FUTURE, np.int64), np.empty(FUTURE, np.float64), np.zeros(STATE, np.int64),
            np.zeros(1, np.float64))


@jit
def _core(r, tol, dt, gamma, code, p, C, period, min_step, piv):
    """Causal sampler on one trajectory of known rewards: (value, n_points); all pivots into piv (size L)."""
    ts, ys, d, tt, fi, fy, stt, fst = _ring()
    machine(r, np.empty(1, np.bool_), False, tol, dt, gamma, p, C, period, min_step, piv, ts, ys, d, tt, fi, fy, stt,
            fst, piv)
    n = stt[K] + 1
    return composite(code, r, piv, n, dt, gamma), n


@batch_loop
def _many(rewards, offsets, tol, dt, gamma, code, p, C, period, min_step):
    S, values, counts = batch_outputs(offsets)
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        piv = np.empty(r.shape[0], np.int64)
        values[s], counts[s] = _core(r, tol, dt, gamma, code, p, C, period, min_step, piv)
    return values, counts


class Walk(lazy.Walk):
    """The causal sampler on trajectory ``s`` of a reward source (:func:`.lazy.drive` advances it)."""

    def __init__(self, s, rule, tol, dt, gamma, min_step):
        super().__init__(s)
        self.rule, self.args = rule, (tol, dt, gamma, *_rule_args(rule)[1:], min_step)
        self.piv = np.empty(64, np.int64)
        self.ring = _ring()
        self.req = np.empty(1, np.int64)

    def ask(self, r, known):
        tol, dt, gamma, p, C, period, min_step = self.args
        while True:
            k = machine(r, known, True, tol, dt, gamma, p, C, period, min_step, self.piv, *self.ring, self.req)
            if k != FULL:
                break
            self.piv = np.concatenate([self.piv, np.empty_like(self.piv)])
        stt = self.ring[6]
        if k:
            return self.req.copy()
        n = int(stt[K]) + 1
        rule = self.rule
        if rule.code is None:
            self.value = float(rule.composite(r, self.piv[:n], n, dt, gamma))
        else:
            self.value = float(composite(rule.code, r, self.piv, n, dt, gamma))
        self.n_points = n
        return None


ORDERS = (1, 4)
"""The rule orders the step-size control handles (:func:`.validate.validate`'s ``order_in``)."""


def _rule_args(rule):
    """(code, order, error constant, panel) of a validated ``rule`` for the kernels."""
    return rule.code, rule.order, float(rule.error_constant), int(rule.panel)


@finite_results
def causal(rewards, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", min_step=1):
    """Causal step-size-controlled sampling of one trajectory (see the module docstring).

    rewards : (L,) reward rate at ``t_i = i*dt``; tol : >= 0 target total error in
    value units (reward x time); min_step : int >= 1, the smallest step in samples,
    which bounds the cost by ``ceil((L-1) / min_step) + 1`` points whatever the
    signal (noisy rewards drive the step down to it).  Returns a
    :class:`QuadResult`; each observation depends only on the rewards read before it.
    """
    a = validate(rewards=rewards, tol=tol, dt=dt, gamma=gamma, rule=rule, min_step=min_step, order_in=ORDERS,
                 sampler="causal")
    code, p, C, period = _rule_args(a.rule)
    ms = a.min_step
    piv = np.empty(a.rewards.shape[0], np.int64)
    if code is None:
        ts, ys, d, tt, fi, fy, stt, fst = _ring()
        machine(a.rewards, np.empty(1, np.bool_), False, a.tol, a.dt, a.gamma, p, C, period, ms, piv, ts, ys, d, tt,
                fi, fy, stt, fst, piv)
        n = int(stt[K]) + 1
        value = a.rule.composite(a.rewards, piv[:n], n, a.dt, a.gamma)
    else:
        value, n = _core(a.rewards, a.tol, a.dt, a.gamma, code, p, C, period, ms, piv)
    return QuadResult(float(value), int(n), piv[:n].copy())


@finite_results
def causal_many(trajectories, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", min_step=1, parallel=False):
    """Causal sampling of S trajectories: ``(values (S,) float64, n_points (S,) int64)``, as
    :func:`causal`."""
    a = validate(trajectories=trajectories, tol=tol, dt=dt, gamma=gamma, rule=rule, min_step=min_step,
                 order_in=ORDERS, parallel=parallel, sampler="causal_many")
    code, p, C, period = _rule_args(a.rule)
    ms = a.min_step
    if code is not None and a.source is None:
        return Batch(*_many(a.ragged.rewards, a.ragged.offsets, a.tol, a.dt, a.gamma, code, p, C, period, ms,
                            parallel=a.parallel))
    obs = lazy.observed(a)
    walks = [Walk(s, a.rule, a.tol, a.dt, a.gamma, ms) for s in range(len(obs))]
    return Batch(*lazy.results(lazy.drive(obs, walks), (len(obs),)))
