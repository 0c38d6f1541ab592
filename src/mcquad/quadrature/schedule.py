"""Fixed (non-uniform) observation schedules: the same pivot times applied to every trajectory.

A *schedule* is one sorted int64 array of fine-step indices, chosen in advance
(e.g. once from a pilot set of trajectories: a "shared schedule").  On a
trajectory of length L the observed pivots are ``{0} ∪ {p in pivots : p < L-1} ∪ {L-1}``:
indices at or past the end are dropped and the two ends are always observed,
so a shorter trajectory uses the pivots before its end plus its last index.
The value is the rule over those pivots: the trapezoid (default) or the
composite Simpson of :mod:`.simpson`.
"""

from __future__ import annotations

import numba
import numpy as np

from . import lazy
from .compiled import composite
from .kernels import batch_loop, batch_outputs, jit
from .results import Batch, QuadResult
from .validate import finite_results, validate


@jit
def _clip(pivots, L, out):
    """Write the trajectory's pivots (0, the schedule's entries in (0, L-1), L-1) into out; return
    the count (as :func:`.lazy.clip_schedule`)."""
    out[0] = 0
    n = 1
    for k in range(pivots.shape[0]):
        p = pivots[k]
        if p >= L - 1:
            break
        if p > 0:
            out[n] = p
            n += 1
    if L > 1:
        out[n] = L - 1
        n += 1
    return n


@jit
def _fixed_core(r, pivots, dt, gamma, code, out):
    n = _clip(pivots, r.shape[0], out)
    return composite(code, r, out, n, dt, gamma), n


@batch_loop
def _many(rewards, offsets, pivots, dt, gamma, code):
    S, values, counts = batch_outputs(offsets)
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        out = np.empty(pivots.shape[0] + 2, np.int64)
        values[s], counts[s] = _fixed_core(r, pivots, dt, gamma, code, out)
    return values, counts


@finite_results
def fixed(rewards, pivots, *, dt=1.0, gamma=1.0, rule="trapezoid"):
    """The rule over a given schedule on one trajectory.

    rewards : (L,) reward rate at ``t_i = i*dt``; pivots : (P,) strictly increasing
    int indices >= 0 (fine steps; entries >= L-1 are dropped, 0 and L-1 added).
    Returns a :class:`QuadResult` whose pivots are the ones observed.
    """
    a = validate(rewards=rewards, pivots=pivots, dt=dt, gamma=gamma, rule=rule)
    p = a.pivots
    if a.rule.code is None:
        value, piv = lazy.generic_single(a.rewards, lazy.clip_schedule(p, a.rewards.shape[0]), a.rule, a.dt,
                                         a.gamma)
        return QuadResult(float(value), len(piv), piv)
    out = np.empty(p.shape[0] + 2, np.int64)
    value, n = _fixed_core(a.rewards, p, a.dt, a.gamma, a.rule.code, out)
    return QuadResult(float(value), int(n), out[:n].copy())


@finite_results
def fixed_many(trajectories, pivots, *, dt=1.0, gamma=1.0, rule="trapezoid", parallel=False):
    """One schedule applied to S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    Equal to :func:`fixed` one trajectory at a time.
    """
    a = validate(trajectories=trajectories, pivots=pivots, dt=dt, gamma=gamma, rule=rule, parallel=parallel)
    p = a.pivots
    return Batch(*lazy.run(a, lambda lengths: lazy.schedule_pivot_sets(lengths, p),
                           lambda r, o: _many(r, o, p, a.dt, a.gamma, a.rule.code, parallel=a.parallel)))
