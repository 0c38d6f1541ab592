"""Sweep methods beyond the paper: global adaptive, causal, shared schedule, two-level MC, ``auto``.

Simpson needs no registration: a spec says ``name = "uniform"`` (or ``"adaptive"``)
with ``rule = "simpson"``, and the rule option reaches the quadrature functions.

Per-start methods (a fixed (estimate, cost) per start state, resampled by the
budgeted trials):

- ``global`` — :func:`mcquad.quadrature.global_adaptive_many` with param
  ``max_points`` per trajectory (options ``rule``, ``tol``).
- ``causal`` — :func:`mcquad.quadrature.causal_many` with param ``tol`` (option ``rule``).

Budget-aware methods (they spend part of each trial's budget on a pilot, so they
run the trials themselves; see :func:`shared_trials` and :mod:`.auto`):

- ``shared`` — param ``n``, the number of points of one schedule shared by all trajectories.
- ``mlmc`` — param ``max_points`` of the coarse level of a two-level Monte Carlo (:func:`mlmc_trials`).
- ``auto`` — param ``pilot_fraction``, the share of the budget its pilot may spend.

Their ``extra["mean_points"]`` is all the points a trial charged (pilot included) per
trajectory it used, averaged over the feasible trials: the cost per trajectory that
the budget actually paid.
"""

from __future__ import annotations

import numpy as np

from .. import quadrature as quad
from ..errors import InvalidArgument
from ..estimator import Trials, budgeted_trials
from .methods import Method, register_method


def global_adaptive_one(r, *, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="trapezoid"):
    """``(value, pivots)`` of global adaptive quadrature on one (L,) trajectory."""
    res = quad.global_adaptive(r, tol=tol, max_points=max_points, dt=dt, gamma=gamma, rule=rule)
    return res.value, res.pivots


# -- per-start methods --------------------------------------------------------------------------------

def _global(ts, max_points, *, dt, gamma, **options):
    return quad.global_adaptive_many(ts, max_points=max_points, dt=dt, gamma=gamma, **options)  # validated there


def _causal(ts, tol, *, dt, gamma, **options):
    return quad.causal_many(ts, float(tol), dt=dt, gamma=gamma, **options)


# -- shared schedule ----------------------------------------------------------------------------------

def schedule_from_pilots(pivot_sets, n: int) -> np.ndarray:
    """A schedule of ``n`` sample indices following the density of the pilots' adaptive pivots.

    The pilots' pivots are merged and ``n`` of them taken at equal ranks, so the
    schedule is dense where the pilots needed points (large local error) and sparse elsewhere.
    """
    merged = np.unique(np.concatenate([np.asarray(p, np.int64) for p in pivot_sets]))
    if len(merged) <= n:
        return merged
    return np.unique(merged[np.round(np.linspace(0, len(merged) - 1, n)).astype(np.int64)])


def _pilot(ts, starts, points: int, *, dt, gamma, rule):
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


def _spend(values, costs, remaining: int, generator):
    """Budgeted draws from a per-start table with what is left: ``(sum of estimates, M, points)``."""
    if remaining < int(np.min(costs)):
        return 0.0, 0, 0
    tr = budgeted_trials(values, costs, int(remaining), [generator])
    m = int(tr.n_trajectories[0])
    return (float(tr.estimate[0]) * m if m else 0.0), m, int(tr.points_used[0])


def shared_trials(ts, n, budget, generators, *, dt, gamma, pilot=4, pilot_points=None, rule="trapezoid"):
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

    Returns ``(Trials, {"mean_points": ..., "schedule_points": per later trajectory,
    "pilot_points": pilot cost})``.
    """
    n = int(n)
    pilot, pp = int(pilot), int(pilot_points or 2 * n)
    if n < 2 or pilot < 1 or pp < 2:
        raise InvalidArgument(f"shared needs n >= 2, pilot >= 1, pilot_points >= 2; got {n}, {pilot}, {pp}")
    T = len(generators)
    est, m_used, pts = np.full(T, np.nan), np.zeros(T, np.int64), np.zeros(T, np.int64)
    sched_points, pilot_cost = [], []
    for t, g in enumerate(generators):
        starts, pvals, pivs, cost = _pilot(ts, g.integers(0, len(ts), size=pilot), pp, dt=dt, gamma=gamma,
                                           rule=rule)
        pilot_cost.append(cost)
        if cost > budget:
            continue
        sched = schedule_from_pilots(pivs, n)
        vals, costs = quad.fixed_many(ts, sched, dt=dt, gamma=gamma, rule=rule)
        total, m, used = _spend(vals, costs, budget - cost, g)
        sched_points.append(float(np.mean(costs)))
        m_used[t], pts[t] = pilot + m, cost + used
        est[t] = (pvals.sum() + total) / (pilot + m)
    tr = Trials(est, m_used, pts)
    extra = {"mean_points": points_per_trajectory(tr), "pilot_points": float(np.mean(pilot_cost)),
             "schedule_points": float(np.mean(sched_points)) if sched_points else np.nan}
    return tr, extra


# -- multilevel Monte Carlo ------------------------------------------------------------------------

def mlmc_trials(ts, m, budget, generators, *, dt, gamma, fine_points=None, fine_fraction=0.25,
                rule="trapezoid", _memo=None):
    """Two-level Monte Carlo (Giles' MLMC) over global adaptive quadrature.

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

    Returns ``(Trials, {"mean_points": ..., "coarse_points": per coarse trajectory, "fine_points": F})``.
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
        total, k, used = _spend(cvals, ccosts, budget - cost, g)
        if k == 0:
            continue
        est[t] = total / k + float(np.mean(diffs))
        m_used[t], pts[t] = k + len(diffs), cost + used
    tr = Trials(est, m_used, pts)
    return tr, {"mean_points": points_per_trajectory(tr), "coarse_points": float(np.mean(ccosts)),
                "fine_points": F}


register_method(Method("global", "max_points", per_start=_global))
register_method(Method("mlmc", "max_points", trials=mlmc_trials))
register_method(Method("causal", "tol", per_start=_causal))
register_method(Method("shared", "n", trials=shared_trials))

from . import auto as _auto  # noqa: E402,F401  (registers "auto")
