"""What the budget-aware methods share: observing pilot trajectories, spending the rest of a budget.

A budget-aware method spends part of each trial's budget B on a *pilot* (a few start states
observed by global adaptive quadrature), decides something from it, and spends the rest on
budgeted draws from a per-start table, with the same generator.
"""

from __future__ import annotations

import numpy as np

from ... import quadrature as quad
from ...estimator import Trials, budgeted_trials


def global_adaptive_one(r, *, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="trapezoid"):
    """``(value, pivots)`` of global adaptive quadrature on one (L,) trajectory."""
    res = quad.global_adaptive(r, tol=tol, max_points=max_points, dt=dt, gamma=gamma, rule=rule)
    return res.value, res.pivots


def observe_pilots(ts, starts, points: int, *, dt, gamma, rule):
    """Observe the trajectories ``starts`` (P,) by global adaptive within ``points`` each.

    Returns ``(starts (P,), values (P,), pivots list, cost)``.
    """
    vals, pivs = [], []
    for s in starts:
        v, p = global_adaptive_one(ts[int(s)], max_points=points, dt=dt, gamma=gamma, rule=rule)
        vals.append(v)
        pivs.append(p)
    return starts, np.array(vals), pivs, int(sum(len(p) for p in pivs))


def points_per_trajectory(trials: Trials) -> float:
    """Mean over feasible trials of points charged / trajectories used (NaN if none is feasible)."""
    ok = trials.feasible
    return float(np.mean(trials.points_used[ok] / trials.n_trajectories[ok])) if ok.any() else np.nan


def spend(values, costs, remaining: int, generator):
    """Budgeted draws from a per-start table with what is left: ``(sum of estimates, M, points)``."""
    if remaining < int(np.min(costs)):
        return 0.0, 0, 0
    tr = budgeted_trials(values, costs, int(remaining), [generator])
    m = int(tr.n_trajectories[0])
    return (float(tr.estimate[0]) * m if m else 0.0), m, int(tr.points_used[0])
