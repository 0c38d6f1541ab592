"""``auto``: choose the method and its parameter for a budget B from the data alone.

Each trial, with its own generator:

1. **Pilot** (charged to B).  At least ``pilot`` start states are drawn; each is
   observed by global adaptive within ``min(pilot_fraction * B / pilot, max_pilot_points, L̄/8)``
   points (a larger budget buys more pilot trajectories, up to ``max_pilots``, not finer ones), plus
   ``probes`` triples of consecutive samples at random places (the noise probe).
2. **Surrogates.**  From what the pilot observed only: a shape-preserving
   interpolant (PCHIP) through its pivots on the fine grid (the *clean* surrogate), and
   that plus fresh Gaussian noise of the std the probes measured (:func:`_probe_noise`:
   one- against two-step differences, robust, blind to random-walk roughness), which the
   candidates read, so that noisy rewards look noisy to them.  A candidate's error is what
   it reads minus the clean surrogate's integral: noise is an error, not part of the value.
3. **Estimated MSE per candidate**: every registered per-start method that declares an
   ``auto_grid`` (uniform h over powers of two, global adaptive point budgets; each with the
   trapezoid and Simpson rules),
   Zhang et al.'s ``h* = (σ² L̄ / (2 C_a B'))^(1/3)`` with ``C_a`` fitted from
   the uniform candidates' bias² / h², and the two-level Monte Carlo of
   :func:`.mlmc.mlmc_trials` (coarse levels ``MLMC_COARSE``, its MSE from the
   fine level's bias and the coarse and fine-minus-coarse variances on the surrogates).
   Each runs on the surrogates; its
   errors ``e`` there give the bias (as the upper bound ``|mean e| + z·se``, so that
   a candidate does not win on errors that cancel by luck) and the spread
   ``var(G) + var(e)``; with M trajectories affordable in the rest of the budget
   (plus the pilot's own, unless their expected squared error is the larger),
   ``MSE = bias² + (var(G) + var(e)) / M``.

   **What a pilot cannot judge is not a candidate, or is judged conservatively.**

   - The surrogates equal the rewards at the pilot's pivots and nowhere else.  The pilot's
     own method (global adaptive, trapezoid) run on them retraces the pilot's refinements,
     so at more than half the pilot's points it reads mostly the surrogates' own knots and
     looks nearly exact whatever its true error.  It is a candidate only up to half the
     pilot's points, and the pilot's returns are judged by the pilot's method at half its
     points.  (On compare's raw IDP rewards this candidate, at 257 points, looked exact and was
     picked, and auto's error was 5 to 18 times the oracle-best's; now 1.3 to 1.8.)
   - Tolerance-driven samplers (the paper's adaptive, with either rule) are not candidates:
     their stopping test is a threshold on each trajectory's data, and a pilot cannot see
     how close unseen trajectories come to it.  On Hopper, adaptive Simpson at a tolerance
     of 1e-3 of the return takes 14 points on average, but 6 of the 50 starts pass its first
     test and stop at 5 points with errors of -870; 8 pilot trajectories miss all six in a
     third of the trials (``benchmarks/auto_cliff.py`` in the repository).
   - Rare events a pilot does not draw (IDP's early terminations, when the policy has them)
     cannot enter the surrogates at all; only the z·se term and the between-start variance
     of the pilot's returns stand for them.
4. **Spend** the rest of the budget on the minimiser (draws with the same
   generator), and average the kept pilot returns with the new ones.

The true value is never an input: ``auto_trials`` sees only the trajectories,
the budget and the generators.  The choice of each trial is returned in
``MethodResult.choice`` (one string per trial) and shown in the compare report.
"""


from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ... import quadrature as quad
from ...errors import InvalidArgument
from ...estimator import Trials
from .. import schema
from .base import Method, MethodResult
from .mlmc import MLMC, mlmc_trials
from .per_start import GLOBAL, UNIFORM
from .pilots import MAX_PILOT_POINTS, level_table, observe_pilots, pilot_sizes, points_per_trajectory, pooled_std, spend
from .registry import per_start_methods, register_method

# The two-level candidate (see mlmc.mlmc_trials): Simpson global adaptive at both levels.
MLMC_OPTIONS = {"fine_points": 49, "fine_fraction": 0.4, "rule": "simpson"}
MLMC_COARSE = (3, 5, 9, 13, 17)


@dataclass(frozen=True)
class Candidate:
    """A per-start method with fixed options, as ``auto`` tries it (its parameter varies)."""

    method: Method
    options: tuple = ()  # sorted (name, value) pairs

    def run(self, param, trajectories, *, dt: float, gamma: float):
        """``(values (S,), n_points (S,))`` of this candidate at ``param`` on S trajectories."""
        return self.method.per_start(trajectories, param, dt=dt, gamma=gamma, **dict(self.options))

    def label(self, param) -> str:
        return self.method.label(param, dict(self.options))


class ErrorStats(NamedTuple):
    """A candidate's errors on the surrogates (:func:`_error_stats`)."""

    bias: float  # mean error
    bias_se: float  # its standard error
    error_var: float  # variance of the errors (ddof 1)
    points: float  # mean points per trajectory


class Score(NamedTuple):
    """One row of :func:`choose`: a candidate at one parameter, as judged on the surrogates."""

    candidate: Candidate
    param: object
    bias: float
    bias_se: float
    error_var: float
    points: float  # mean points per trajectory
    trajectories: float  # M, the trajectories the rest of the budget affords (the pilot's included if kept)
    keep_pilot: bool
    mse: float


class Choice(NamedTuple):
    """What :func:`choose` picks, and every row it scored."""

    candidate: Candidate
    param: object
    keep_pilot: bool
    rows: list[Score]


def candidates(methods: Sequence[Method], mean_length: float, scale: float) -> list[tuple[Candidate, float]]:
    """``(candidate, parameter)`` pairs from every method of ``methods`` that declares an ``auto_grid``.

    ``mean_length``: the trajectories' mean number of samples; ``scale`` (the pilot's mean
    |return|) sets the tolerances' units.
    """
    out = []
    for m in methods:
        for options, values in (m.auto_grid(mean_length, scale) if m.auto_grid else ()):
            c = Candidate(m, tuple(sorted(options.items())))
            out += [(c, v) for v in values]
    return out


def _probe_noise(ts, starts, probes: int, generator) -> tuple[float, int]:
    """Observation-noise std from ``probes`` triples of consecutive samples per pilot trajectory.

    Returns ``(std, points charged)``.  With one- and two-step differences
    ``d1 = r_{i+1} − r_i`` and ``d2 = r_{i+2} − r_i``, i.i.d. noise of variance σ² gives
    ``var d1 = var d2 = 2σ²`` while a random-walk-like signal (Brownian roughness, which
    integrates away and must not count as noise) gives ``var d2 = 2 var d1``; so
    ``σ² = var d1 − var d2 / 2``.  Variances are robust (``(median |d| / 0.6745)²``): a
    probe that lands on a genuine jump (a fall at the end) must not read as noise everywhere.
    """
    d1, d2, cost = [], [], 0
    for s in starts:
        r = np.asarray(ts[int(s)], np.float64)
        if len(r) < 3 or probes < 1:
            continue
        i = generator.integers(0, len(r) - 2, size=probes)
        d1.append(r[i + 1] - r[i])
        d2.append(r[i + 2] - r[i])
        cost += len(np.unique(np.concatenate([i, i + 1, i + 2])))
    return noise_from_differences(d1, d2), cost


def noise_from_differences(d1: Sequence[np.ndarray], d2: Sequence[np.ndarray]) -> float:
    """The noise std ``sqrt(var d1 - var d2 / 2)`` of :func:`_probe_noise` from its one- and two-step
    differences (lists of arrays), with robust variances; 0 without any."""
    if not d1:
        return 0.0
    v1, v2 = ((np.median(np.abs(np.concatenate(d))) / 0.6745) ** 2 for d in (d1, d2))
    return float(np.sqrt(max(0.0, v1 - v2 / 2)))


def _surrogates(ts, starts, pivots, noise: float, generator) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``(observed, clean)`` surrogates of the trajectories ``starts``, each on its own fine grid.

    ``clean``: the shape-preserving interpolant (PCHIP) through each trajectory's ``pivots`` (which
    the pilot has observed); ``observed``: the same plus fresh Gaussian noise of std ``noise``, what
    a candidate would read.  A candidate's error is its value on ``observed`` minus the integral of
    ``clean``: observation noise is an error, not part of the value.
    """
    # imported here: at module level it costs every worker ~1 s
    from scipy.interpolate import PchipInterpolator

    observed, clean = [], []
    for s, p in zip(starts, pivots):
        r = np.asarray(ts[int(s)], np.float64)
        x = np.arange(len(r))
        y = PchipInterpolator(p, r[p])(x) if len(p) >= 2 else np.full(len(r), r[p[0]])
        clean.append(y)
        # fresh noise everywhere, the pivots included: their noise is unknown too
        observed.append(y + noise * generator.standard_normal(len(r)) if noise > 0 else y)
    return observed, clean


def _error_stats(candidate: Candidate, param, surrogates, ref, *, dt, gamma):
    """On the surrogates: ``(mean error, its standard error, error variance, mean points)``."""
    v, n = candidate.run(param, surrogates, dt=dt, gamma=gamma)
    e = v - ref
    var = float(np.var(e, ddof=1)) if len(e) > 1 else 0.0
    return ErrorStats(float(np.mean(e)), float(np.sqrt(var / len(e))), var, float(np.mean(n)))


def choose(surrogates, pilot_points: int, remaining: int, sigma2: float, *, dt: float, gamma: float,
           methods: Sequence[Method], uniform: Method, global_: Method, z: float = 1.0, clean=None) -> Choice:
    """The candidate with the smallest estimated MSE: a :class:`Choice` ``(candidate, param, keep_pilot, rows)``.

    ``methods`` give the candidates (:func:`candidates`); ``uniform`` is the method Zhang et al.'s
    step ``h*`` is tried with (trapezoid), ``global_`` the pilot's own method (trapezoid) and, with
    Simpson, both levels of the two-level candidate (whose candidate is ``Candidate(MLMC)``).
    The bias enters as an upper confidence bound ``|mean error| + z * its standard error``,
    so that a candidate whose few pilot errors happen to cancel does not win by luck.
    ``clean``: the surrogates without their noise (errors are measured against their integrals;
    default: ``surrogates`` themselves).  The pilot's method is a candidate only up to
    ``pilot_points // 2`` points (the module docstring says why).
    The pilot's own returns (global adaptive within ``pilot_points``) count among the M
    trajectories of a candidate unless their expected squared error, judged at half their
    points, is larger than the candidate's (noisy rewards, where global adaptive chases the
    noise, or rewards that vary between the pilot's pivots).
    Rows are :class:`Score` ``(candidate, param, bias, bias_se, error_var, points, trajectories,
    keep_pilot, mse)``; of equal MSEs the candidate with the fewest points wins (on constant rewards
    every one is exact).
    """
    ref = quad.full_many(surrogates if clean is None else clean, dt=dt, gamma=gamma)
    n_pilot = len(surrogates)
    mean_len = float(np.mean([len(r) for r in surrogates]))
    pilot_method, uni = Candidate(global_), Candidate(uniform)
    half = max(2, pilot_points // 2)
    pilot_stats = _error_stats(pilot_method, half, surrogates, ref, dt=dt, gamma=gamma)
    pb, pvar = pilot_stats.bias, pilot_stats.error_var
    rows: list[Score] = []

    def score(candidate, param):
        b, se, var, nbar = _error_stats(candidate, param, surrogates, ref, dt=dt, gamma=gamma)
        keep = pb * pb + pvar <= b * b + var
        m = (n_pilot if keep else 0) + (remaining // nbar if remaining >= nbar else 0)
        mse = (abs(b) + z * se) ** 2 + (sigma2 + var) / m if m else np.inf
        rows.append(Score(candidate, param, b, se, var, nbar, m, keep, mse))

    for candidate, param in candidates(methods, mean_len, float(np.mean(np.abs(ref)))):
        if candidate != pilot_method or param <= half:
            score(candidate, param)
    F, frac = MLMC_OPTIONS["fine_points"], MLMC_OPTIONS["fine_fraction"]
    level = Candidate(global_, (("rule", MLMC_OPTIONS["rule"]),))
    vf, nf = level.run(F, surrogates, dt=dt, gamma=gamma)  # one fine level for every m
    ef = vf - ref
    for m in MLMC_COARSE:  # two levels: coarse returns for the variance, fine-minus-coarse for the bias
        vc, nc = level.run(m, surrogates, dt=dt, gamma=gamma)
        d = vf - vc
        n_c, n_f = (1 - frac) * remaining // float(np.mean(nc)), frac * remaining // float(np.mean(nf))
        if n_c < 1 or n_f < 1 or len(d) < 2:
            continue
        b, se = float(np.mean(ef)), float(np.std(ef, ddof=1) / np.sqrt(len(ef)))
        mse = (abs(b) + z * se) ** 2 + (sigma2 + float(np.var(vc - ref, ddof=1))) / n_c \
            + float(np.var(d, ddof=1)) / n_f
        rows.append(Score(Candidate(MLMC), m, b, se, float(np.var(d, ddof=1)), float(np.mean(nc)), n_c + n_f,
                          False, mse))
    # Zhang et al.: uniform MSE ≈ C_a h² + σ² n(h) / B', so h* = (σ² L̄ / (2 C_a B'))^(1/3)
    u = [(r.param, r.bias) for r in rows if r.candidate == uni and r.param > 1 and r.bias != 0]
    if u and remaining > 0:
        c_a = float(np.median([b * b / (p * p) for p, b in u]))
        h_star = (max(sigma2, 1e-300) * mean_len / (2 * c_a * remaining)) ** (1 / 3)
        h_star = int(np.clip(round(h_star), 1, max(1, mean_len - 1)))
        score(uni, h_star)
    # equal MSEs (constant rewards: every candidate exact, every return alike) go to the fewest points
    best = min(rows, key=lambda r: (r.mse, r.points))
    return Choice(best.candidate, best.param, best.keep_pilot, rows)


def auto_trials(ts, pilot_fraction, budget, generators, *, dt, gamma, methods: Sequence[Method] | None = None,
                uniform: Method = UNIFORM, global_: Method = GLOBAL, pilot=8, probes=4,
                max_pilot_points=MAX_PILOT_POINTS, max_pilots=64,
                z=1.0) -> MethodResult:
    """Budget-aware ``auto`` trials (see the module docstring).

    pilot_fraction : share of B the pilot's adaptive observations may use (0 < f < 1).
    methods, uniform, global_ : the candidate methods (default: the registered per-start ones, read
        when called) and the roles of :func:`choose` (a spec cannot set them).
    pilot : least pilot start states per trial (>= 2, for a variance); each is observed within
    ``min(pilot_fraction * B / pilot, max_pilot_points, L̄ / 8)`` points, and the pilot's share of the
    budget buys more of them (up to ``max_pilots``) when that cap binds.  probes : noise-probe triples each.
    ``choice`` names each trial's pick (``"uniform-simpson h=16"``, ``"infeasible"``); ``details``:
    ``choice_counts`` ({choice: trials}) and ``chosen_points`` (the chosen method's points per
    trajectory; mlmc: its coarse level).
    """
    methods = per_start_methods() if methods is None else tuple(methods)
    f = float(pilot_fraction)
    if not 0 < f < 1 or int(pilot) < 2:
        raise InvalidArgument(f"auto needs 0 < pilot_fraction < 1 and pilot >= 2, "
                              f"got {pilot_fraction!r}, {pilot!r}")
    pilot = int(pilot)
    T = len(generators)
    est, m_used, pts = np.full(T, np.nan), np.zeros(T, np.int64), np.zeros(T, np.int64)
    choices, points, cache, mlmc_memo = [], [], {}, {}
    std, levels = np.full(T, np.nan), [None] * T
    for t, g in enumerate(generators):
        # A larger budget buys more pilot trajectories rather than ever finer ones: each is
        # observed within at most an eighth of its samples (the first starts' lengths tell).
        first = g.integers(0, len(ts), size=pilot)
        per, n_pilot = pilot_sizes(np.mean(ts.lengths[first]), budget, f, pilot, max_pilot_points,
                                   max_pilots)
        starts = np.concatenate([first, g.integers(0, len(ts), size=n_pilot - pilot)])
        starts, pvals, pivs, cost = observe_pilots(ts, starts, per, dt=dt, gamma=gamma, rule="trapezoid")
        noise, probe_cost = _probe_noise(ts, starts, int(probes), g)
        cost += probe_cost
        if cost > budget:
            choices.append("infeasible")
            continue
        sur, clean = _surrogates(ts, starts, pivs, noise, g)
        sigma2 = float(np.var(pvals, ddof=1))
        cand, param, keep, _ = choose(sur, per, budget - cost, sigma2, dt=dt, gamma=gamma, methods=methods,
                                      uniform=uniform, global_=global_, z=z, clean=clean)
        if cand.method is MLMC:
            res = mlmc_trials(ts, param, budget - cost, [g], dt=dt, gamma=gamma, _memo=mlmc_memo,
                              **MLMC_OPTIONS)
            tr = res.trials
            if not tr.feasible[0]:
                choices.append("infeasible")
                continue
            est[t], m_used[t], pts[t] = tr.estimate[0], tr.n_trajectories[0], cost + tr.points_used[0]
            std[t], levels[t] = tr.std[0], res.levels[0]
            choices.append(cand.label(param))
            points.append(float(param))
            continue
        key = (cand, param)
        if key not in cache:
            cache[key] = cand.run(param, ts, dt=dt, gamma=gamma)
        vals, costs = cache[key]
        total, m, used, sd = spend(vals, costs, budget - cost, g)
        k = n_pilot if keep else 0
        if k + m == 0:
            choices.append("infeasible")
            continue
        est[t] = ((pvals.sum() if keep else 0.0) + total) / (k + m)
        m_used[t], pts[t] = k + m, cost + used
        std[t] = pooled_std([(pvals.sum(), k, float(np.std(pvals, ddof=1)) if k > 1 else np.nan),
                             (total, m, sd)])
        levels[t] = ((k / (k + m), *level_table(ts, per, dt=dt, gamma=gamma, _memo=mlmc_memo)),
                     (m / (k + m), vals, costs))
        choices.append(cand.label(param))
        points.append(float(np.mean(costs)))
    tr = Trials(est, m_used, pts, std)
    return MethodResult(tr, points_per_trajectory(tr), tuple(choices), levels=tuple(levels),
                        details={"choice_counts": dict(Counter(choices)),
                                 "chosen_points": float(np.mean(points)) if points else np.nan})


AUTO = register_method(Method(
    "auto", "pilot_fraction", schema.number(min=0.0, max=1.0, min_open=True, max_open=True, to_float=False),
    trials=auto_trials, options={"pilot": schema.integer(min=2), "probes": schema.integer(min=0),
                                 "max_pilot_points": schema.integer(min=3), "max_pilots": schema.integer(min=1),
                                 "z": schema.number(min=0.0)},
    adaptive=True, tuned=True, default=0.2))
