"""Sweep methods beyond the paper: global adaptive, causal, shared schedule, and ``auto``.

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
- ``auto`` — param ``pilot_fraction``, the share of the budget its pilot may spend.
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
    return quad.global_adaptive_many(ts, max_points=int(max_points), dt=dt, gamma=gamma, **options)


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


def _pilot(ts, generator, n_pilot: int, points: int, *, dt, gamma, rule):
    """Draw ``n_pilot`` starts with ``generator`` and observe each by global adaptive within ``points``.

    Returns ``(starts (P,), values (P,), pivots list, cost)``.
    """
    starts = generator.integers(0, len(ts), size=n_pilot)
    vals, pivs = [], []
    for s in starts:
        v, p = global_adaptive_one(ts[int(s)], max_points=points, dt=dt, gamma=gamma, rule=rule)
        vals.append(v)
        pivs.append(p)
    return starts, np.array(vals), pivs, int(sum(len(p) for p in pivs))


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
    not fit in the budget the trial is infeasible.  Only past trajectories choose
    the schedule, so it can run on a system that cannot go back in time.

    Returns ``(Trials, {"mean_points": schedule points per later trajectory, "pilot_points": ...})``.
    """
    n = int(n)
    pilot, pp = int(pilot), int(pilot_points or 2 * n)
    if n < 2 or pilot < 1 or pp < 2:
        raise InvalidArgument(f"shared needs n >= 2, pilot >= 1, pilot_points >= 2; got {n}, {pilot}, {pp}")
    T = len(generators)
    est, m_used, pts = np.full(T, np.nan), np.zeros(T, np.int64), np.zeros(T, np.int64)
    sched_points, pilot_cost = [], []
    for t, g in enumerate(generators):
        starts, pvals, pivs, cost = _pilot(ts, g, pilot, pp, dt=dt, gamma=gamma, rule=rule)
        pilot_cost.append(cost)
        if cost > budget:
            continue
        sched = schedule_from_pilots(pivs, n)
        vals, costs = quad.fixed_many(ts, sched, dt=dt, gamma=gamma, rule=rule)
        total, m, used = _spend(vals, costs, budget - cost, g)
        sched_points.append(float(np.mean(costs)))
        m_used[t], pts[t] = pilot + m, cost + used
        est[t] = (pvals.sum() + total) / (pilot + m)
    extra = {"mean_points": float(np.mean(sched_points)) if sched_points else np.nan,
             "pilot_points": float(np.mean(pilot_cost))}
    return Trials(est, m_used, pts), extra


register_method(Method("global", "max_points", per_start=_global))
register_method(Method("causal", "tol", per_start=_causal))
register_method(Method("shared", "n", trials=shared_trials))

from . import auto as _auto  # noqa: E402,F401  (registers "auto")
