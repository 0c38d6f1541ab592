"""``corrected``: a per-start method's estimate less the bias a probe measures, the probe charged to B.

The bias-corrected estimator of DESIGN.md "Intervals": each trial first observes ``probes`` start
states (drawn with its generator) both by the base method and by the reference level
(:func:`mcquad.estimator.reference_table`), charged to the budget, then spends the rest on the base
method; the estimate is ``mean(ĝ) - b̂``, ``b̂`` the probe's mean of (base - reference).  Its
interval is the corrected one, ``V̂ - b̂ ± (t_ν sqrt(s²/M + s_b²) + ρ)``.  Unbiased for the
reference level's value, whose own bias is what ρ bounds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ...errors import InvalidArgument
from ...estimator import PROBES, Probe, Trials, probe, reference_table
from .. import schema
from .base import Method, MethodResult
from .per_start import RULE
from .pilots import points_per_trajectory, spend
from .registry import per_start_methods, register_method


def corrected_trials(ts, value, budget, generators, *, dt, gamma, methods: Sequence[Method] | None = None,
                     base="uniform",
                     probes=PROBES, _memo=None, **options) -> MethodResult:
    """Bias-corrected trials of the per-start method ``base`` at parameter ``value`` (module docstring).

    methods : the per-start methods ``base`` may name (default: the registered ones, read when called).
    probes : probe starts per trial (>= 2), each charged its reference points plus the base's.
    options : the base method's own (``rule``, ``accept``, ...).
    ``details``: ``uncorrected`` ((T,) the mean of the base draws), ``probe`` (the :class:`Probe`).
    A trial is infeasible when its probe, or the probe and one more trajectory, does not fit.
    """
    by_name = {m.name: m for m in (per_start_methods() if methods is None else methods)}
    if base not in by_name:
        raise InvalidArgument(f"corrected: unknown base method {base!r}; known: {', '.join(sorted(by_name))}")
    probes = int(probes)
    if probes < 2:
        raise InvalidArgument(f"corrected needs probes >= 2 (for a standard error), got {probes}")
    m = by_name[base]
    bad = set(options) - set(m.options)
    if bad:
        raise InvalidArgument(f"corrected: option {sorted(bad)[0]!r} does not apply to {base!r}")
    value = m.check_value(value, f"corrected's {m.parameter}")
    memo = {} if _memo is None else _memo
    key = (base, value, tuple(sorted(options.items())))
    if key not in memo:
        vals, costs = m.per_start(ts, value, dt=dt, gamma=gamma, **options)
        memo[key] = vals, costs, reference_table(ts, float(np.mean(costs)), dt=dt, gamma=gamma)
    vals, costs, ref = memo[key]
    T = len(generators)
    est, raw, std = np.full(T, np.nan), np.full(T, np.nan), np.full(T, np.nan)
    m_used, pts = np.zeros(T, np.int64), np.zeros(T, np.int64)
    fields = [np.full(T, np.nan) for _ in range(4)]
    for t, g in enumerate(generators):
        # the probe draws with the trial's generator, before the rest is spent
        pr = probe([((1.0, vals, costs),)], ref, [g], n_probes=probes)
        cost = int(pr.points[0])
        if cost > budget:
            continue
        total, k, used, sd = spend(vals, costs, budget - cost, g)
        if k == 0:
            continue
        for f, x in zip(fields, (pr.bias, pr.bias_se, pr.residual, pr.points)):
            f[t] = x[0]
        raw[t] = total / k
        est[t] = raw[t] - pr.bias[0]
        std[t], m_used[t], pts[t] = sd, k, cost + used
    tr = Trials(est, m_used, pts, std)
    levels = tuple(((1.0, vals, costs),) if ok else None for ok in tr.feasible)  # what the base draws average
    return MethodResult(tr, points_per_trajectory(tr), levels=levels,
                        details={"uncorrected": raw, "probe": Probe(*fields, probes)})


CORRECTED = register_method(Method(
    "corrected", "param", schema.number(min=0.0, to_float=False), trials=corrected_trials,
    options={"base": schema.choice(lambda: tuple(m.name for m in per_start_methods())),
             "probes": schema.integer(min=2), "rule": RULE, "accept": schema.choice(("fine", "coarse")),
             "tol": schema.number(min=0.0)},
    adaptive=True))
