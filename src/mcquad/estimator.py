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
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from .errors import InvalidArgument
from .memory import check_memory

MAX_BUDGET = 2**40  # observations per trial: beyond this the draws no longer fit in memory
MAX_TRIALS = 10**7  # trials of one cell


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
    std : (T,) float64 standard deviation (ddof 1) of the M per-trajectory estimates, NaN where
        M < 2 (a two-level estimate gives ``sqrt(M)`` times its standard error); None if not known
    """

    estimate: np.ndarray
    n_trajectories: np.ndarray
    points_used: np.ndarray
    std: np.ndarray | None = None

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
    draws of a trial depend only on its own generator.  The memory they need (a block's draws
    and the T results) is checked before any is allocated (:func:`mcquad.memory.check_memory`).
    """
    values, costs = _check_table(values, costs)
    if isinstance(budget, (bool, np.bool_)) or not isinstance(budget, (int, np.integer)) or budget <= 0:
        raise InvalidArgument(f"budget must be a positive integer, got {budget!r}")
    if budget > np.iinfo(np.int64).max // 2:
        raise InvalidArgument(f"budget must be below 2**62, got {budget!r}")
    budget = int(budget)
    S = len(values)
    gens = generators if isinstance(generators, Sequence) else list(generators)
    T = len(gens)
    max_draws = budget // int(costs.min()) + 1  # one draw past the budget is enough to stop
    block = int(min(max_draws, 1.25 * budget / costs.mean() + 32))
    check_trial_memory(budget, block, T)
    est, std = np.full(T, np.nan), np.full(T, np.nan)
    m_used = np.zeros(T, dtype=np.int64)
    pts = np.zeros(T, dtype=np.int64)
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
                if m > 1:  # beside the estimate, which stays exactly the mean it always was
                    std[t] = values[draws[:m]].std(ddof=1)
    if not np.all(np.isfinite(est[m_used > 0])):
        raise InvalidArgument("the mean of the values overflows float64 (values near 1.8e308); "
                              "scale them down")
    return Trials(est, m_used, pts, std)


def check_trial_memory(budget: int, draws: int, n_trials: int) -> None:
    """Refuse, before drawing, trials whose draws or results would not fit in memory.

    A trial holds, per draw, its index, its cost, the running total and the value (4 x 8
    bytes), twice over while a block of ``draws`` grows: 64 bytes a draw.  The results of
    ``n_trials`` trials and their intervals take about 30 float64 columns: 240 bytes a trial.
    """
    check_memory(64 * draws + 240 * n_trials,
                 f"{n_trials:,} trials of budget {budget:,} ({draws:,} trajectories drawn per trial)",
                 "ask for a smaller budget or fewer trials")


class TrialGenerators(Sequence):
    """The ``n`` trial generators of one cell, each made when asked for (``gens[t]``, iteration),
    so that many trials never hold as many generators at once (about 1 kB each)."""

    on_make = None  # called once per generator made: a progress bar's update, say

    def __init__(self, n: int, keys: tuple):
        self.n, self.keys = n, keys

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, t):
        if isinstance(t, slice):
            return [self[i] for i in range(*t.indices(self.n))]
        if not -self.n <= t < self.n:
            raise IndexError(t)
        if self.on_make is not None:
            self.on_make()
        return np.random.default_rng(cell_seed(*self.keys, t % self.n))


def trial_generators(n_trials: int, *keys) -> TrialGenerators:
    """One independent generator per trial for the cell named by ``keys`` (a lazy sequence)."""
    n_trials = _count(n_trials, "n_trials")
    if n_trials > MAX_TRIALS:
        raise InvalidArgument(f"n_trials must be at most {MAX_TRIALS:,}, got {n_trials:,}")
    return TrialGenerators(n_trials, keys)


def estimate(values, costs, budget: int, n_trials: int = 1, *, seed=0, keys=()) -> Trials:
    """Convenience: :func:`budgeted_trials` with generators from ``(seed, *keys, trial)``."""
    return budgeted_trials(values, costs, budget, trial_generators(n_trials, seed, *keys))


# -- intervals ------------------------------------------------------------------------------------
#
# The Student-t interval of the M per-trajectory estimates holds only the Monte-Carlo error.  Under
# few points per trajectory the quadrature bias beta = E[g] - v dominates it, so the default interval
# ("total") adds what a *bias probe* measures: a few start states, drawn independently of the trial,
# observed both by the method and by a much finer *reference* level (global adaptive, trapezoid,
# within max(257, 8 n̄) points, every point where that is the whole trajectory).  DESIGN.md
# "Intervals" states what it assumes.

PROBES = 16  # probe trajectories per trial
REFERENCE_MIN_POINTS = 257  # the reference level observes at least this many points per trajectory ...
REFERENCE_FACTOR = 8  # ... and at least this many times the method's mean points
INTERVALS = ("total", "mc")


@dataclass(frozen=True)
class Reference:
    """A per-start reference level for the bias probe.

    values : (S,) float64 reference returns (global adaptive, trapezoid, within ``points``).
    residual : (S,) float64 reference minus the same at half its points (0 where the reference
        observed the whole trajectory and so is the fine-grid return exactly).
    costs : (S,) int64 points the reference observes per start.
    points : the reference's point budget per trajectory.
    """

    values: np.ndarray
    residual: np.ndarray
    costs: np.ndarray
    points: int


def reference_points(mean_points: float, max_length: int) -> int:
    """The reference level's points per trajectory: ``max(257, 8 n̄)``, at most the longest length."""
    want = max(REFERENCE_MIN_POINTS, REFERENCE_FACTOR * int(np.ceil(float(mean_points))))
    return int(max(2, min(want, int(max_length))))


def reference_table(trajectories, mean_points: float, *, dt: float = 1.0, gamma: float = 1.0) -> Reference:
    """The :class:`Reference` of S trajectories for a method observing ``mean_points`` per trajectory.

    Example::

        >>> import numpy as np
        >>> ref = reference_table([np.sin(np.linspace(0, 3, 1001))] * 2, 9)
        >>> ref.points, bool(ref.residual[0] != 0)
        (257, True)
    """
    from . import quadrature as quad

    lengths = np.array([len(r) for r in trajectories] if not hasattr(trajectories, "lengths")
                       else trajectories.lengths, dtype=np.int64)
    R = reference_points(mean_points, int(lengths.max()))
    g, n = quad.global_adaptive_many(trajectories, max_points=R, dt=dt, gamma=gamma)
    if R >= 3:
        gh, _ = quad.global_adaptive_many(trajectories, max_points=(R + 1) // 2, dt=dt, gamma=gamma)
    else:
        gh = g
    whole = n >= lengths  # observed whole: the fine-grid return itself, as the ground truth defines it
    g = np.where(whole, quad.full_many(trajectories, dt=dt, gamma=gamma) if whole.any() else g, g)
    return Reference(np.asarray(g, np.float64), np.where(whole, 0.0, g - gh), np.asarray(n, np.int64), R)


@dataclass(frozen=True)
class Probe:
    """What a bias probe measured, per trial (each field (T,)).

    bias : mean over the probe starts of (the method's return - the reference's): the bias estimate.
    bias_se : its standard error (sample std / sqrt(P)).
    residual : an upper confidence bound on the reference's own |bias| (``|mean r| + t se(r)`` of its
        embedded differences ``r``; 0 where every probe was observed whole).
    points : what the probe observed: the reference's points plus the method's on each probe start.
    n : probe starts per trial (P).
    """

    bias: np.ndarray
    bias_se: np.ndarray
    residual: np.ndarray
    points: np.ndarray
    n: int


def probe_of(errors, residuals, points, *, confidence: float = 0.95) -> Probe:
    """The :class:`Probe` of one trial from what its P probe trajectories gave.

    errors : (P,) the method's return minus the reference's, per probe trajectory.
    residuals : (P,) the reference minus the same at half its points (0 where observed whole).
    points : what the probe observed in all.
    For a caller that observes its own probe trajectories (``evaluate``, say), then
    :func:`interval` with ``probe=``.
    """
    from scipy import stats

    e, r = np.asarray(errors, np.float64), np.asarray(residuals, np.float64)
    P = len(e)
    if P < 2 or r.shape != e.shape:
        raise InvalidArgument(f"a probe needs errors and residuals of the same length >= 2, got {e.shape} and "
                              f"{r.shape}")
    t_q = stats.t.ppf((1 + confidence) / 2, P - 1)
    rse = r.std(ddof=1) / np.sqrt(P)
    residual = abs(r.mean()) + (t_q * rse if rse > 0 else 0.0)
    return Probe(np.array([e.mean()]), np.array([e.std(ddof=1) / np.sqrt(P)]), np.array([residual]),
                 np.array([float(points)]), P)


def probe(levels, reference: Reference, generators, *, n_probes: int = PROBES,
          confidence: float = 0.95) -> Probe:
    """Measure the bias of each trial's method against ``reference`` on ``n_probes`` starts.

    levels : one entry per trial: a sequence of ``(weight, values (S,), costs (S,))`` whose weighted
        sum is what the trial's estimate averages in expectation (one ``(1.0, values, costs)`` for a
        per-start method; a pilot and what follows it for a budget-aware one), or None (no probe: NaN).
    generators : one per trial, independent of the trial's own draws.
    """
    n_probes = _count(n_probes, "n_probes")
    if n_probes < 2:
        raise InvalidArgument(f"a probe needs n_probes >= 2 (for a standard error), got {n_probes}")
    T = len(levels)
    bias, se, res, pts = (np.full(T, np.nan) for _ in range(4))
    S = len(reference.values)
    for t, (lev, g) in enumerate(zip(levels, generators)):
        if lev is None:
            continue
        idx = g.integers(0, S, size=n_probes)
        e = sum(w * np.asarray(v, np.float64)[idx] for w, v, _ in lev) - reference.values[idx]
        points = reference.costs[idx].sum() + sum(np.asarray(c)[idx].sum() for w, _, c in lev if w > 0)
        one = probe_of(e, reference.residual[idx], points, confidence=confidence)
        bias[t], se[t], res[t], pts[t] = one.bias[0], one.bias_se[0], one.residual[0], one.points[0]
    return Probe(bias, se, res, pts, n_probes)


@dataclass(frozen=True)
class Interval:
    """A confidence interval for the value, with its parts (each field (T,), or a float for one trial).

    value : the centre: the estimate, or the bias-corrected estimate (``correct=True``).
    low, high : the interval.
    half_width : ``high - value``.
    mc_half_width : the Monte-Carlo part alone, ``t_{M-1} s / sqrt(M)`` (the ``"mc"`` interval's).
    quad_term : what the quadrature adds, ``half_width - mc_half_width`` (0 for ``"mc"``).
    bias_estimate, bias_se : the probe's bias estimate of the estimate and its standard error (NaN
        without a probe).
    residual : the bound on the reference's own bias.
    correction : what was added to the estimate to give ``value`` (``-bias_estimate`` or 0).
    kind : ``"total"`` or ``"mc"``.
    """

    value: np.ndarray
    low: np.ndarray
    high: np.ndarray
    half_width: np.ndarray
    mc_half_width: np.ndarray
    quad_term: np.ndarray
    bias_estimate: np.ndarray
    bias_se: np.ndarray
    residual: np.ndarray
    correction: np.ndarray
    kind: str

    def covers(self, truth) -> np.ndarray:
        """(T,) bool, whether ``truth`` lies in the interval (up to rounding of the bounds)."""
        with np.errstate(invalid="ignore"):
            big = np.maximum(np.abs(self.low), np.abs(self.high))
            slack = np.where(np.isfinite(big), 4 * np.spacing(np.where(np.isfinite(big), big, 0.0)), 0.0)
            return (self.low - slack <= truth) & (truth <= self.high + slack)


def interval(estimate, std, n, *, probe: Probe | None = None, kind: str = "total",
             confidence: float = 0.95, correct: bool = False) -> Interval:
    """The confidence interval of budgeted estimates, every method's: the one function for it.

    Parameters
    ----------
    estimate : (T,) or float, the value estimates V̂ (NaN where infeasible).
    std : (T,) or float, the standard deviation of the estimate's per-trajectory terms (ddof 1),
        so that ``std / sqrt(n)`` is its Monte-Carlo standard error; a two-level estimate passes
        ``sqrt(n) * se``.
    n : (T,) or int, trajectories behind each estimate (M; its Student-t degrees of freedom are
        ``M - 1``).
    probe : the bias probe of each trial (:func:`probe`); required for ``kind="total"``.
    kind : ``"total"`` (the default): Monte-Carlo and quadrature error; ``"mc"``: the Student-t
        interval ``V̂ ± t_{M-1} s/√M`` of the Monte-Carlo error alone.
    confidence : nominal coverage c.
    correct : centre the interval on the bias-corrected ``V̂ - b̂`` (``"total"`` only).

    With ``b̂`` the probe's bias estimate, ``s_b`` its standard error and ``ρ`` the residual bound:
    the corrected estimate ``V̂ - b̂`` has the variance ``s²/M + s_b²`` (the probe is independent of
    the trial), so ``V̂ - b̂ ± (t_ν sqrt(s²/M + s_b²) + ρ)`` holds the value with probability about
    c (ν by Welch-Satterthwaite); the default, centred on the estimate itself, is the smallest
    symmetric interval around ``V̂`` that contains it: ``V̂ ± (|b̂| + t_ν sqrt(s²/M + s_b²) + ρ)``.
    A run whose trajectories all return the same value (``s = 0``) keeps the probe's part.
    M < 2 gives an infinite Monte-Carlo part (no variance from one trajectory).

    Example::

        >>> iv = interval(10.0, 2.0, 100, kind="mc")
        >>> round(float(iv.half_width), 3)
        0.397
    """
    from scipy import stats

    if kind not in INTERVALS:
        raise InvalidArgument(f"interval must be one of {', '.join(INTERVALS)}, got {kind!r}")
    if not (isinstance(confidence, (int, float, np.floating)) and 0 < float(confidence) < 1):
        raise InvalidArgument(f"confidence must be in (0, 1), got {confidence!r}")
    if kind == "mc" and correct:
        raise InvalidArgument("correct=True needs the total interval (the bias probe)")
    if kind == "total" and probe is None:
        raise InvalidArgument("the total interval needs a bias probe (or use interval='mc')")
    scalar = np.ndim(estimate) == 0
    est = np.atleast_1d(np.asarray(estimate, np.float64))
    n = np.broadcast_to(np.atleast_1d(np.asarray(n, np.float64)), est.shape)
    std = np.broadcast_to(np.atleast_1d(np.asarray(std, np.float64)), est.shape)
    q = (1 + float(confidence)) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.where(n >= 2, std / np.sqrt(np.maximum(n, 1)), np.inf)
        mc = np.where(n >= 2, stats.t.ppf(q, np.maximum(n - 1, 1)) * se, np.inf)
        nan = np.full(est.shape, np.nan)
        if kind == "mc":
            zero = np.zeros(est.shape)
            out = Interval(est, est - mc, est + mc, mc, mc, zero, nan, nan, nan, zero, kind)
        else:
            assert probe is not None  # checked above
            b = np.broadcast_to(np.asarray(probe.bias, np.float64), est.shape)
            sb = np.broadcast_to(np.asarray(probe.bias_se, np.float64), est.shape)
            rho = np.broadcast_to(np.asarray(probe.residual, np.float64), est.shape)
            v = se * se + sb * sb
            den = np.where(n >= 2, se ** 4 / np.maximum(n - 1, 1), 0.0) + sb ** 4 / max(probe.n - 1, 1)
            dof = np.where(den > 0, v * v / np.where(den > 0, den, 1.0), np.maximum(n - 1, 1))
            spread = np.where(v > 0, stats.t.ppf(q, np.maximum(dof, 1)) * np.sqrt(v), 0.0)
            spread = np.where(np.isfinite(se), np.maximum(spread, mc), np.inf)  # never inside "mc"'s
            centre = est - b if correct else est
            half = spread + rho + (0.0 if correct else np.abs(b))
            quad_term = np.where(np.isfinite(mc), half - mc, rho + (0.0 if correct else np.abs(b)))
            out = Interval(centre, centre - half, centre + half, half, mc, quad_term, b, sb, rho,
                           -b if correct else np.zeros(est.shape), kind)
    if scalar:
        scalars: dict[str, Any] = {f.name: float(np.asarray(getattr(out, f.name))[0]) for f in fields(out)
                                   if f.name != "kind"}
        out = replace(out, **scalars)
    return out
