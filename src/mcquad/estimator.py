"""Budgeted Monte-Carlo value estimates (paper Eq. 8) over per-start (return, cost) tables.

Under a method with a fixed parameter, start state ``s`` has a deterministic
trajectory, hence a fixed return estimate ``g[s]`` and cost ``n[s]`` (points
observed).  A *trial* draws start states i.i.d. uniformly with replacement and
keeps the longest prefix of draws whose total cost is ``<= budget``; the
estimate is the mean of ``g`` over that prefix and ``M`` its length.  A trial
whose first draw alone costs more than the budget is infeasible: estimate NaN,
``M = 0`` (reported, never dropped).

Seeding: every (experiment seed, env, method, parameter, budget, trial) cell
has its own generator built by :func:`cell_seed` from those keys, so any cell
can be recomputed alone and results never depend on execution order.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from .errors import InvalidArgument


def cell_seed(*keys) -> np.random.SeedSequence:
    """A SeedSequence determined only by ``keys`` (ints, floats, strings).

    Keys are serialised canonically and hashed, so the same keys give the same
    stream in any process, on any engine, in any order.
    """
    blob = json.dumps([float(k) if isinstance(k, (float, np.floating)) else
                       (int(k) if isinstance(k, (int, np.integer)) else str(k)) for k in keys])
    digest = hashlib.sha256(blob.encode()).digest()
    return np.random.SeedSequence([int.from_bytes(digest[i:i + 4], "little") for i in range(0, 32, 4)])


@dataclass(frozen=True)
class Trials:
    """Outcome of T budgeted trials.

    estimate : (T,) float64 value estimates V̂ (NaN where infeasible)
    n_trajectories : (T,) int64 number M of trajectories used (0 where infeasible)
    points_used : (T,) int64 total observations charged (<= budget)
    """

    estimate: np.ndarray
    n_trajectories: np.ndarray
    points_used: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        """(T,) bool, trials that could afford at least one trajectory."""
        return self.n_trajectories > 0


def _check_table(values, costs):
    try:
        values = np.asarray(values, dtype=np.float64)
        c = np.asarray(costs)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"values and costs must be arrays of numbers: {e}") from None
    if values.ndim != 1 or values.shape != c.shape or len(values) == 0:
        raise InvalidArgument("values and costs must be 1-D arrays of the same non-zero length, got shapes "
                              f"{values.shape} and {c.shape}")
    if not np.all(np.isfinite(values)):
        raise InvalidArgument("values must be finite")
    if c.dtype.kind == "b" or c.dtype.kind not in "iuf":
        raise InvalidArgument(f"costs must be integers (points observed), got dtype {c.dtype}")
    if c.dtype.kind == "f":
        # Never truncate: a cost of 1.5 points is a caller's mistake, not 1 point.
        bad = np.flatnonzero(~np.isfinite(c) | (c != np.round(c)))
        if bad.size:
            raise InvalidArgument(f"costs must be integers (points observed), got {c[bad[0]]!r} "
                                  f"at index {bad[0]}")
    if np.any(c < 1):
        raise InvalidArgument("costs must be >= 1 (every trajectory observes at least one point)")
    if np.any(c > np.iinfo(np.int64).max // len(c)):
        raise InvalidArgument("costs must be below 2**63 / S (their sums must fit in int64)")
    return values, c.astype(np.int64)


def _count(n, name: str) -> int:
    """``n`` as a positive int (an integral float such as 3.0 included); InvalidArgument otherwise."""
    if isinstance(n, (bool, np.bool_)):
        raise InvalidArgument(f"{name} must be a positive integer, got {n!r}")
    if isinstance(n, (float, np.floating)) and np.isfinite(n) and float(n).is_integer():
        n = int(n)
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidArgument(f"{name} must be a positive integer, got {n!r}")
    return int(n)


def budgeted_trials(values, costs, budget: int, generators) -> Trials:
    """Run one budgeted trial per generator.

    Parameters
    ----------
    values : (S,) per-start return estimates ĝ_s.
    costs : (S,) int per-start costs n_s (points observed), each >= 1.
    budget : int B > 0, total observations a trial may spend.
    generators : sequence of T ``numpy.random.Generator`` (one per trial, see
        :func:`trial_generators`).

    Draws are made in blocks sized from the expected number of affordable
    trajectories, extended until every trial has exceeded its budget, so the
    draws of a trial depend only on its own generator.
    """
    values, costs = _check_table(values, costs)
    if isinstance(budget, (bool, np.bool_)) or not isinstance(budget, (int, np.integer)) or budget <= 0:
        raise InvalidArgument(f"budget must be a positive integer, got {budget!r}")
    if budget > np.iinfo(np.int64).max // 2:
        raise InvalidArgument(f"budget must be below 2**62, got {budget!r}")
    budget = int(budget)
    S = len(values)
    gens = list(generators)
    T = len(gens)
    est = np.full(T, np.nan)
    m_used = np.zeros(T, dtype=np.int64)
    pts = np.zeros(T, dtype=np.int64)
    max_draws = budget // int(costs.min()) + 1  # one draw past the budget is enough to stop
    block = int(min(max_draws, 1.25 * budget / costs.mean() + 32))
    for t, g in enumerate(gens):
        draws = g.integers(0, S, size=block)
        cum = np.cumsum(costs[draws])
        while cum[-1] <= budget and len(draws) < max_draws:
            more = g.integers(0, S, size=block)
            draws = np.concatenate([draws, more])
            cum = np.concatenate([cum, cum[-1] + np.cumsum(costs[more])])
        m = int(np.searchsorted(cum, budget, side="right"))
        if m > 0:
            m_used[t] = m
            pts[t] = cum[m - 1]
            with np.errstate(over="ignore"):
                est[t] = values[draws[:m]].mean()
    if not np.all(np.isfinite(est[m_used > 0])):
        raise InvalidArgument("the mean of the values overflows float64 (values near 1.8e308); "
                              "scale them down")
    return Trials(est, m_used, pts)


def trial_generators(n_trials: int, *keys) -> list[np.random.Generator]:
    """One independent generator per trial for the cell named by ``keys``."""
    n_trials = _count(n_trials, "n_trials")
    return [np.random.default_rng(cell_seed(*keys, t)) for t in range(n_trials)]


def estimate(values, costs, budget: int, n_trials: int = 1, *, seed=0, keys=()) -> Trials:
    """Convenience: :func:`budgeted_trials` with generators from ``(seed, *keys, trial)``."""
    return budgeted_trials(values, costs, budget, trial_generators(n_trials, seed, *keys))
