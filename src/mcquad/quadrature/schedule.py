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

from ..errors import InvalidArgument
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


def check_pivots(pivots) -> np.ndarray:
    """``pivots`` as a (P,) int64 array, strictly increasing and >= 0; InvalidArgument otherwise."""
    try:
        arr = np.asarray(pivots)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"pivots must be a 1-D array of integers: {e}") from None
    if arr.ndim != 1:
        raise InvalidArgument(f"pivots must be a 1-D array of integers, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, np.int64)
    if arr.dtype.kind not in "iu":
        raise InvalidArgument(f"pivots must be integers (fine-step indices), got dtype {arr.dtype}")
    if arr.dtype.kind == "u" and arr.max() > np.iinfo(np.int64).max:
        raise InvalidArgument("pivots must fit in int64")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr[0] < 0:
        raise InvalidArgument(f"pivots must be >= 0, got {arr[0]}")
    bad = np.flatnonzero(np.diff(arr) <= 0)
    if bad.size:
        k = int(bad[0])
        raise InvalidArgument(f"pivots must be strictly increasing, got {arr[k]} then {arr[k + 1]} "
                              f"at index {k + 1}")
    return arr


@finite_results
def fixed(rewards, pivots, *, dt=1.0, gamma=1.0, rule="trapezoid"):
    """The rule over a given schedule on one trajectory.

    rewards : (L,) reward rate at ``t_i = i*dt``; pivots : (P,) strictly increasing
    int indices >= 0 (fine steps; entries >= L-1 are dropped, 0 and L-1 added).
    Returns a :class:`QuadResult` whose pivots are the ones observed.
    """
    a = validate(rewards=rewards, dt=dt, gamma=gamma, rule=rule)
    p = check_pivots(pivots)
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
    a = validate(trajectories=trajectories, dt=dt, gamma=gamma, rule=rule)
    p = check_pivots(pivots)
    return Batch(*lazy.run(a, lambda lengths: lazy.schedule_pivot_sets(lengths, p),
                           lambda r, o: _many(r, o, p, a.dt, a.gamma, a.rule.code, parallel=parallel)))
