"""``shared``: one non-uniform schedule of ``n`` points, learnt from a pilot, applied to every later draw."""

from __future__ import annotations

import numpy as np

from ... import quadrature as quad
from ...errors import InvalidArgument
from ...estimator import Trials
from .. import schema
from .base import Method, MethodResult
from .per_start import RULE
from .pilots import level_table, observe_pilots, points_per_trajectory, pooled_std, spend
from .registry import register_method


def schedule_from_pilots(pivot_sets, n: int) -> np.ndarray:
    """A schedule of ``n`` sample indices following the density of the pilots' adaptive pivots.

    The pilots' pivots are merged and ``n`` of them taken at equal ranks, so the
    schedule is dense where the pilots needed points (large local error) and sparse elsewhere.
    """
    merged = np.unique(np.concatenate([np.asarray(p, np.int64) for p in pivot_sets]))
    if len(merged) <= n:
        return merged
    return np.unique(merged[np.round(np.linspace(0, len(merged) - 1, n)).astype(np.int64)])


def shared_trials(ts, n, budget, generators, *, dt, gamma, pilot=4, pilot_points=None,
                  rule="trapezoid") -> MethodResult:
    """Shared-schedule trials: one fixed non-uniform schedule of ``n`` points from a pilot.

    Each trial draws ``pilot`` start states with its generator and observes them by
    global adaptive within ``pilot_points`` each (default ``2 n``), charged to the
    budget; their pivots, merged, give a schedule of ``n`` indices
    (:func:`schedule_from_pilots`), which is applied unchanged to every later draw
    (cost ``<= n + 1``: the end of each trajectory is always observed).  Later draws
    are made with the same generator until the rest of the budget is spent.  The
    estimate averages the pilot returns and the scheduled ones.  If the pilot does
    not fit in the budget the trial is infeasible.  The schedule is fixed before any
    later trajectory starts, so those can be observed live, on a system that cannot
    go back in time (the pilot itself is observed adaptively: recorded or simulated runs).

    ``details``: ``schedule_points`` (points per later trajectory), ``pilot_points`` (pilot cost).
    """
    n = int(n)
    pilot, pp = int(pilot), int(pilot_points or 2 * n)
    if n < 2 or pilot < 1 or pp < 2:
        raise InvalidArgument(f"shared needs n >= 2, pilot >= 1, pilot_points >= 2; got {n}, {pilot}, {pp}")
    T = len(generators)
    est, m_used, pts = np.full(T, np.nan), np.zeros(T, np.int64), np.zeros(T, np.int64)
    std, levels = np.full(T, np.nan), [None] * T
    sched_points, pilot_cost, memo = [], [], {}
    for t, g in enumerate(generators):
        starts, pvals, pivs, cost = observe_pilots(ts, g.integers(0, len(ts), size=pilot), pp, dt=dt,
                                                   gamma=gamma, rule=rule)
        pilot_cost.append(cost)
        if cost > budget:
            continue
        sched = schedule_from_pilots(pivs, n)
        vals, costs = quad.fixed_many(ts, sched, dt=dt, gamma=gamma, rule=rule)
        total, m, used, sd = spend(vals, costs, budget - cost, g)
        sched_points.append(float(np.mean(costs)))
        m_used[t], pts[t] = pilot + m, cost + used
        est[t] = (pvals.sum() + total) / (pilot + m)
        psd = float(np.std(pvals, ddof=1)) if pilot > 1 else np.nan
        std[t] = pooled_std([(pvals.sum(), pilot, psd), (total, m, sd)])
        levels[t] = ((pilot / (pilot + m), *level_table(ts, pp, dt=dt, gamma=gamma, rule=rule, _memo=memo)),
                     (m / (pilot + m), vals, costs))
    tr = Trials(est, m_used, pts, std)
    return MethodResult(tr, points_per_trajectory(tr), levels=tuple(levels), details={
        "pilot_points": float(np.mean(pilot_cost)),
        "schedule_points": float(np.mean(sched_points)) if sched_points else np.nan})


SHARED = register_method(Method("shared", "n", schema.integer(min=2, integral_float=True), trials=shared_trials,
                                options={"pilot": schema.integer(min=1), "pilot_points": schema.integer(min=2),
                                         "rule": RULE}, adaptive=True))
