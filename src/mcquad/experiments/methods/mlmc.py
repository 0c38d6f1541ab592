"""``mlmc``: two-level Monte Carlo (Giles' MLMC) over global adaptive quadrature."""

from __future__ import annotations

import numpy as np

from ... import quadrature as quad
from ...errors import InvalidArgument
from ...estimator import Trials
from .. import schema
from .base import Method, MethodResult
from .per_start import RULE
from .pilots import global_adaptive_one, level_table, points_per_trajectory, spend
from .registry import register_method


def mlmc_trials(ts, m, budget, generators, *, dt, gamma, fine_points=None, fine_fraction=0.25,
                rule="trapezoid", _memo=None) -> MethodResult:
    """Two-level Monte Carlo over global adaptive quadrature.

    ``V̂ = mean_coarse(ĝ_m) + mean_fine(ĝ_F − ĝ_m)``: many cheap coarse returns ĝ_m
    (global adaptive within ``m`` points) carry the variance of the returns, and a few
    trajectories observed at both levels (``F = fine_points``, default ``4m + 1``)
    correct the coarse level's bias, which is systematic and varies little between
    trajectories.  Each trial first draws fine trajectories with its generator until
    ``fine_fraction`` of the budget is spent (at least one; each is charged the union
    of its fine and coarse pivots), then coarse ones with the rest.  Both means are
    unbiased for their level, so V̂ has the fine level's bias.  Infeasible when one
    fine trajectory does not fit.  ``_memo`` (a dict) may carry the per-start work
    across calls on the same set and options.

    ``details``: ``coarse_points`` (per coarse trajectory), ``fine_points`` (F).
    """
    m = int(m)
    F = int(fine_points or 4 * m + 1)
    if m < 2 or F <= m or not 0 < fine_fraction < 1:
        raise InvalidArgument(f"mlmc needs 2 <= m < fine_points and 0 < fine_fraction < 1, got {m}, {F}, "
                              f"{fine_fraction}")
    memo = {} if _memo is None else _memo
    if ("coarse", m) not in memo:
        memo["coarse", m] = quad.global_adaptive_many(ts, max_points=m, dt=dt, gamma=gamma, rule=rule)
    cvals, ccosts = memo["coarse", m]
    T = len(generators)
    est, m_used, pts = np.full(T, np.nan), np.zeros(T, np.int64), np.zeros(T, np.int64)
    std, levels = np.full(T, np.nan), [None] * T
    fine = (1.0, *level_table(ts, F, dt=dt, gamma=gamma, rule=rule, _memo=memo)),  # what V̂ averages
    for t, g in enumerate(generators):
        diffs, cost = [], 0
        while cost < fine_fraction * budget or not diffs:
            s = int(g.integers(0, len(ts)))
            if (s, m, F) not in memo:  # fine minus coarse, and the points both levels observe
                fv, fp = global_adaptive_one(ts[s], max_points=F, dt=dt, gamma=gamma, rule=rule)
                cv, cp = global_adaptive_one(ts[s], max_points=m, dt=dt, gamma=gamma, rule=rule)
                memo[s, m, F] = (fv - cv, len(np.union1d(fp, cp)))
            d, c = memo[s, m, F]
            if cost + c > budget:
                break
            diffs.append(d)
            cost += c
        if not diffs:
            continue
        total, k, used, sd = spend(cvals, ccosts, budget - cost, g)
        if k == 0:
            continue
        est[t] = total / k + float(np.mean(diffs))
        m_used[t], pts[t] = k + len(diffs), cost + used
        # the two means are independent: se^2 = s_c^2 / k + s_d^2 / n_f, given as sqrt(M) se
        if k > 1 and len(diffs) > 1:
            std[t] = np.sqrt(m_used[t] * (sd * sd / k + float(np.var(diffs, ddof=1)) / len(diffs)))
        levels[t] = fine
    tr = Trials(est, m_used, pts, std)
    return MethodResult(tr, points_per_trajectory(tr), levels=tuple(levels),
                        details={"coarse_points": float(np.mean(ccosts)), "fine_points": F})


MLMC = register_method(Method(
    "mlmc", "max_points", schema.integer(min=2, integral_float=True), trials=mlmc_trials,
    options={"fine_points": schema.integer(min=3),
             "fine_fraction": schema.number(min=0.0, max=1.0, min_open=True, max_open=True), "rule": RULE},
    adaptive=True))
