"""What the budget-aware methods share: observing pilot trajectories, spending the rest of a budget.

A budget-aware method spends part of each trial's budget B on a *pilot* (a few start states
observed by global adaptive quadrature), decides something from it, and spends the rest on
budgeted draws from a per-start table, with the same generator.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ... import quadrature as quad
from ...estimator import Trials, budgeted_trials

MAX_PILOT_POINTS = 257  # points per pilot trajectory at most (auto's and evaluate's default)


class Pilots(NamedTuple):
    """What :func:`observe_pilots` observed."""

    starts: np.ndarray  # (P,) the start states
    values: np.ndarray  # (P,) float64, each one's global adaptive value
    pivots: list  # P sorted int64 arrays, the indices each observed
    cost: int  # points charged in all


class Spent(NamedTuple):
    """What :func:`spend` drew with the rest of a budget."""

    total: float  # sum of the drawn estimates
    n_trajectories: int  # M, draws made
    points: int  # points they charged
    std: float  # the draws' standard deviation (ddof 1; NaN when M < 2)


def global_adaptive_one(r, *, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="trapezoid"):
    """``(value, pivots)`` of global adaptive quadrature on one (L,) trajectory."""
    res = quad.global_adaptive(r, tol=tol, max_points=max_points, dt=dt, gamma=gamma, rule=rule)
    return res.value, res.pivots


def pilot_sizes(mean_length: float, budget: int, fraction: float, pilot: int, max_points: int,
                max_pilots: int) -> tuple[int, int]:
    """``(points per pilot trajectory, pilot trajectories)`` for a pilot of ``fraction * budget``.

    Each pilot trajectory is observed within ``min(fraction * budget / pilot, max_points,
    mean_length / 8)`` points (at least 3), ``mean_length`` the first ``pilot`` drawn trajectories'
    mean number of samples; when that cap binds, the pilot's share buys more trajectories (up to
    ``max_pilots``), not finer ones.
    """
    cap = min(max_points, max(3, int(mean_length // 8)))
    per = int(np.clip(fraction * budget // pilot, 3, cap))
    return per, int(np.clip(fraction * budget // per, pilot, max(pilot, max_pilots)))


def observe_pilots(ts, starts, points: int, *, dt, gamma, rule) -> Pilots:
    """Observe the trajectories ``starts`` (P,) by global adaptive within ``points`` each.

    Returns :class:`Pilots` ``(starts (P,), values (P,), pivots list, cost)``.
    """
    vals, pivs = [], []
    for s in starts:
        v, p = global_adaptive_one(ts[int(s)], max_points=points, dt=dt, gamma=gamma, rule=rule)
        vals.append(v)
        pivs.append(p)
    return Pilots(starts, np.array(vals), pivs, int(sum(len(p) for p in pivs)))


def points_per_trajectory(trials: Trials) -> float:
    """Mean over feasible trials of points charged / trajectories used (NaN if none is feasible)."""
    ok = trials.feasible
    return float(np.mean(trials.points_used[ok] / trials.n_trajectories[ok])) if ok.any() else np.nan


def spend(values, costs, remaining: int, generator) -> Spent:
    """Budgeted draws from a per-start table with what is left: :class:`Spent` ``(total, M, points, std)``."""
    if remaining < int(np.min(costs)):
        return Spent(0.0, 0, 0, np.nan)
    tr = budgeted_trials(values, costs, int(remaining), [generator])
    m = int(tr.n_trajectories[0])
    return Spent((float(tr.estimate[0]) * m if m else 0.0), m, int(tr.points_used[0]), float(tr.std[0]))


def pooled_std(parts) -> float:
    """The standard deviation (ddof 1) of the union of groups given as ``(sum, count, std)`` each
    (a group of one or none has no std of its own; NaN when fewer than 2 values in all)."""
    parts = [(float(s), int(n), float(sd)) for s, n, sd in parts if n > 0]
    N = sum(n for _, n, _ in parts)
    if N < 2:
        return np.nan
    mean = sum(s for s, _, _ in parts) / N
    ss = sum((n - 1) * sd * sd if n > 1 else 0.0 for _, n, sd in parts)
    ss += sum(n * (s / n - mean) ** 2 for s, n, _ in parts)
    return float(np.sqrt(ss / (N - 1)))


def level_table(ts, points: int, *, dt, gamma, rule="trapezoid", _memo=None):
    """``(values (S,), costs (S,))`` of global adaptive within ``points`` on every start of ``ts``: what a
    pilot observed this way averages in expectation (for the bias probe), memoised in ``_memo``."""
    key = ("level", int(points), rule)
    if _memo is None or key not in _memo:
        out = quad.global_adaptive_many(ts, max_points=int(points), dt=dt, gamma=gamma, rule=rule)
        if _memo is None:
            return out
        _memo[key] = out
    return _memo[key]
