"""Public quadrature functions: ground truth, Uniform(h), Adaptive(tol), their batch forms, and ĥ.

Units: ``rewards`` are reward *rates* sampled at ``t_i = i*dt``; ``dt`` defaults
to 1.0 (time in fine steps, the paper's units, in which its tolerances are
given), so a value is in reward x time units.  ``dt`` is never read from a
TrajectorySet: pass ``dt=ts.dt`` to integrate in the set's own time unit.
"""

from __future__ import annotations

import numpy as np

from . import bisection, compiled, lazy, trapezoid
from .kernels import uniform_pivots, use_parallel
from .results import Batch, QuadResult
from .validate import finite_results, lengths_and_counts, validate


@finite_results
def full(rewards, *, dt=1.0, gamma=1.0) -> float:
    """Ground-truth return G: the trapezoid over all L points (0.0 when L == 1).

    rewards : (L,) reward rate at ``t_i = i*dt``; dt : > 0; gamma : in (0, 1],
    discount weight ``w_i = gamma**(i*dt)``.  Equals ``uniform(rewards, 1).value`` bitwise.
    """
    a = validate(rewards=rewards, dt=dt, gamma=gamma)
    return float(trapezoid.uniform_core(a.rewards, 1, a.dt, a.gamma)[0])


@finite_results
def uniform(rewards, h, *, dt=1.0, gamma=1.0, rule="trapezoid") -> QuadResult:
    """Uniform(h) (Algorithm 2): pivots 0, h, 2h, ..., with L-1 appended if missing.

    rewards : (L,) reward rate; h : int >= 1, the step in samples; the last
    interval may be shorter.  The value is ``rule``'s composite estimate over the pivots.
    """
    a = validate(rewards=rewards, h=h, dt=dt, gamma=gamma, rule=rule)
    if a.rule.code is None:
        value, pivots = lazy.generic_single(a.rewards, uniform_pivots(len(a.rewards), a.h), a.rule,  # type: ignore[arg-type]
                                            a.dt, a.gamma)
    else:
        value, pivots = a.rule.uniform(a.rewards, a.h, a.dt, a.gamma)
    return QuadResult(float(value), int(len(pivots)), pivots)


@finite_results
def adaptive(rewards, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine") -> QuadResult:
    """Adaptive(tol) (Algorithm 1) by bisection of index intervals, starting from [0, L-1].

    An interval [i, j] with ``j - i <= 1`` returns Q(i, j); otherwise it is split
    at ``c = (i + j) // 2`` (each half with tol/2) when
    ``|Q(i,j) - Q(i,c) - Q(c,j)| > tol`` or tol == 0, else accepted:
    ``accept="fine"`` returns Q(i,c) + Q(c,j) (what the paper's authors ran),
    ``accept="coarse"`` returns Q(i,j) (Algorithm 1 as printed); both charge c.
    ``tol = 0`` observes every point and equals :func:`full` up to rounding.
    (That is the trapezoid; other rules bring their own test, see :mod:`.rules`.)

    rewards : (L,) reward rate; tol : >= 0, in value units (reward x time).
    """
    a = validate(rewards=rewards, tol=tol, dt=dt, gamma=gamma, rule=rule, accept=accept)
    if a.rule.code is None:
        mode = a.rule.accept_modes.index(a.accept)
        value, pivots = bisection.python_single(a.rule, a.rewards, a.tol, a.dt, a.gamma, mode)
    else:
        value, pivots = a.rule.adaptive(a.rewards, a.tol, a.dt, a.gamma, a.accept)
    return QuadResult(float(value), int(len(pivots)), pivots)


@finite_results
def full_many(trajectories, *, dt=1.0, gamma=1.0, parallel=False) -> np.ndarray:
    """(S,) float64 ground-truth returns of S trajectories, each bitwise equal to :func:`full`.

    trajectories : a TrajectorySet, a reward source, a sequence of 1-D reward arrays,
        or an (S, L) array.
    parallel : run a prange over trajectories (Numba threads); results are bitwise
        identical either way.  Off by default: see :func:`.kernels.use_parallel`.
    """
    a = validate(trajectories=trajectories, dt=dt, gamma=gamma, rule="trapezoid", parallel=parallel)
    par = use_parallel(a.parallel)
    return lazy.run(a, lazy.full_pivot_sets,
                    lambda r, o: compiled.uniform_batch(a.rule.code, r, o, 1, a.dt, a.gamma, par))[0]


@finite_results
def uniform_many(trajectories, h, *, dt=1.0, gamma=1.0, rule="trapezoid", parallel=False):
    """Uniform(h) on S trajectories: a :class:`Batch` ``(values (S,) float64, n_points (S,) int64)``.

    Bitwise equal to :func:`uniform` one trajectory at a time; no pivots are built.
    """
    a = validate(h=h)  # named "h" in the message, not "hs[0]"
    values, counts = uniform_many_hs(trajectories, [a.h], dt=dt, gamma=gamma, rule=rule, parallel=parallel)
    return Batch(values[0], counts[0])


@finite_results
def uniform_many_hs(trajectories, hs, *, dt=1.0, gamma=1.0, rule="trapezoid", parallel=False):
    """Uniform on S trajectories for each step in ``hs``: a :class:`Batch` ``(values (n_h, S), n_points (n_h, S))``."""
    a = validate(trajectories=trajectories, hs=hs, dt=dt, gamma=gamma, rule=rule, parallel=parallel)
    par = use_parallel(a.parallel)

    def kernel(r, o):
        out = [compiled.uniform_batch(a.rule.code, r, o, h, a.dt, a.gamma, par) for h in a.hs]
        S = len(o) - 1
        return (np.array([v for v, _ in out], np.float64).reshape(len(a.hs), S),
                np.array([c for _, c in out], np.int64).reshape(len(a.hs), S))

    return Batch(*lazy.run(a, lambda lengths: lazy.uniform_pivot_sets(lengths, a.hs), kernel,
                           shape=(len(a.hs), a.n_trajectories)))


@finite_results
def adaptive_many(trajectories, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine", parallel=False):
    """Adaptive(tol) on S trajectories: a :class:`Batch` ``(values (S,) float64, n_points (S,) int64)``.

    Bitwise equal to :func:`adaptive` one trajectory at a time; no pivots are built.
    """
    a = validate(tol=tol)  # named "tol" in the message, not "tols[0]"
    values, counts = adaptive_many_tols(trajectories, [a.tol], dt=dt, gamma=gamma, rule=rule, accept=accept,
                                        parallel=parallel)
    return Batch(values[0], counts[0])


@finite_results
def adaptive_many_tols(trajectories, tols, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine",
                       parallel=False):
    """Adaptive on S trajectories for each tolerance: a :class:`Batch` ``(values (n_tol, S), n_points (n_tol, S))``."""
    a = validate(trajectories=trajectories, tols=tols, dt=dt, gamma=gamma, rule=rule, accept=accept,
                 parallel=parallel)
    par = use_parallel(a.parallel)
    mode = a.rule.accept_modes.index(a.accept)
    if a.rule.code is not None and a.source is None:
        return Batch(*compiled.adaptive_batch(a.rule.code, a.ragged.rewards, a.ragged.offsets, a.tols, a.dt,
                                              a.gamma, mode, par))
    return Batch(*bisection.many(a, mode, (len(a.tols), a.n_trajectories)))


def h_hat(lengths, n_points):
    """ĥ (Eq. 16): the mean over start states of ``(L_s - 1) / (n_s - 1)``, in samples (fine steps).

    lengths : (S,) int trajectory lengths L_s, or a TrajectorySet.
    n_points : (S,) or (..., S) points used per trajectory (e.g. from adaptive_many[_tols]).
    Returns a float for (S,) input, else an array of shape (...,).  Trajectories
    with L_s == 1 (no interval to step over) are left out of the mean; if all
    are, the result is NaN.
    """
    L, n = lengths_and_counts(lengths, n_points)
    keep = L > 1
    nk = n[..., keep]
    if not keep.any():
        out = np.full(n.shape[:-1], np.nan)
    else:
        out = ((L[keep] - 1) / (nk - 1)).mean(axis=-1)
    return float(out) if out.ndim == 0 else out
