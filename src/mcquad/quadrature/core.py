"""Public quadrature functions: ground truth, Uniform(h), Adaptive(tol), their batch forms, and ĥ.

Units: ``rewards`` are reward *rates* sampled at ``t_i = i*dt``; ``dt`` defaults
to 1.0 (time in fine steps, the paper's units, in which its tolerances are
given), so a value is in reward x time units.  ``dt`` is never read from a
TrajectorySet: pass ``dt=ts.dt`` to integrate in the set's own time unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..errors import InvalidArgument
from ..trajectories import TrajectorySet
from . import lazy
from . import trapezoid as _trapezoid  # noqa: F401  (registers the "trapezoid" rule)
from .validate import validate



@dataclass(frozen=True, eq=False)
class QuadResult:
    """The outcome of one quadrature of one trajectory.

    value : float, the estimated integral of ``w(t) r(t)`` over ``[0, (L-1)*dt]``.
    n_points : int, observations charged against the budget, ``== len(pivots)``.
    pivots : (n_points,) int64, sorted unique indices observed; includes 0 and L-1.
    """

    value: float
    n_points: int
    pivots: np.ndarray

    def __post_init__(self):
        self.pivots.setflags(write=False)

    def __repr__(self) -> str:
        return f"QuadResult(value={self.value!r}, n_points={self.n_points})"


def _parallel(parallel) -> bool:
    # Serial unless asked: on a shared machine (or inside joblib workers) a
    # parallel loop whose threads get descheduled was measured up to 40x slower
    # than serial, against at best 2x faster on 2 free cores.
    return bool(parallel) and numba.get_num_threads() > 1


def full(rewards, *, dt=1.0, gamma=1.0) -> float:
    """Ground-truth return G: the trapezoid over all L points (0.0 when L == 1).

    rewards : (L,) reward rate at ``t_i = i*dt``; dt : > 0; gamma : in (0, 1],
    discount weight ``w_i = gamma**(i*dt)``.  Equals ``uniform(rewards, 1).value`` bitwise.
    """
    a = validate(rewards=rewards, dt=dt, gamma=gamma)
    return float(_trapezoid._uniform_core(a.rewards, 1, a.dt, a.gamma))


def uniform(rewards, h, *, dt=1.0, gamma=1.0, rule="trapezoid") -> QuadResult:
    """Uniform(h) (Algorithm 2): pivots 0, h, 2h, ..., with L-1 appended if missing.

    rewards : (L,) reward rate; h : int >= 1, the step in samples; the last
    interval may be shorter.  The value is ``rule``'s composite estimate over the pivots.
    """
    a = validate(rewards=rewards, h=h, dt=dt, gamma=gamma, rule=rule)
    value, pivots = a.rule.uniform(a.rewards, a.h, a.dt, a.gamma)
    return QuadResult(float(value), int(len(pivots)), pivots)


def adaptive(rewards, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine") -> QuadResult:
    """Adaptive(tol) (Algorithm 1) by bisection of index intervals, starting from [0, L-1].

    An interval [i, j] with ``j - i <= 1`` returns Q(i, j); otherwise it is split
    at ``c = (i + j) // 2`` (each half with tol/2) when
    ``|Q(i,j) - Q(i,c) - Q(c,j)| > tol`` or tol == 0, else accepted:
    ``accept="fine"`` returns Q(i,c) + Q(c,j) (what the paper's authors ran),
    ``accept="coarse"`` returns Q(i,j) (Algorithm 1 as printed); both charge c.
    ``tol = 0`` observes every point and equals :func:`full` up to rounding.

    rewards : (L,) reward rate; tol : >= 0, in value units (reward x time).
    """
    a = validate(rewards=rewards, tol=tol, dt=dt, gamma=gamma, rule=rule, accept=accept)
    value, pivots = a.rule.adaptive(a.rewards, a.tol, a.dt, a.gamma, a.accept)
    return QuadResult(float(value), int(len(pivots)), pivots)


def full_many(trajectories, *, dt=1.0, gamma=1.0, parallel=False) -> np.ndarray:
    """(S,) float64 ground-truth returns of S trajectories, each bitwise equal to :func:`full`.

    trajectories : a TrajectorySet, a sequence of 1-D reward arrays, or an (S, L) array.
    parallel : run a prange over trajectories (Numba threads); results are bitwise
        identical either way.  Off by default: see ``_parallel``.
    """
    a = validate(trajectories=trajectories, dt=dt, gamma=gamma)
    par = _parallel(parallel)
    if a.source is not None:
        return lazy.full_many(lazy.Observed(a.source),
                              lambda r, o: _trapezoid.uniform_many(r, o, 1, a.dt, a.gamma, par)[0])
    rg = a.ragged
    values, _ = _trapezoid.uniform_many(rg.rewards, rg.offsets, 1, a.dt, a.gamma, par)
    return values


def uniform_many(trajectories, h, *, dt=1.0, gamma=1.0, rule="trapezoid", parallel=False):
    """Uniform(h) on S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    Bitwise equal to :func:`uniform` one trajectory at a time; no pivots are built.
    """
    a = validate(trajectories=trajectories, h=h, dt=dt, gamma=gamma, rule=rule)
    if a.source is not None:
        values, counts = _lazy_uniform(a, [a.h], parallel)
        return values[0], counts[0]
    rg = a.ragged
    return a.rule.uniform_many(rg.rewards, rg.offsets, a.h, a.dt, a.gamma, _parallel(parallel))


def _lazy_uniform(a, hs, parallel):
    par = _parallel(parallel)
    return lazy.uniform_many_hs(lazy.Observed(a.source), hs,
                                lambda r, o, h: a.rule.uniform_many(r, o, h, a.dt, a.gamma, par))


def uniform_many_hs(trajectories, hs, *, dt=1.0, gamma=1.0, rule="trapezoid", parallel=False):
    """Uniform on S trajectories for each step in ``hs``: ``(values (n_h, S), n_points (n_h, S))``."""
    a = validate(trajectories=trajectories, hs=hs, dt=dt, gamma=gamma, rule=rule)
    if a.source is not None:
        return _lazy_uniform(a, a.hs, parallel)
    rg = a.ragged
    par = _parallel(parallel)
    S = len(rg.offsets) - 1
    values = np.empty((len(a.hs), S), np.float64)
    counts = np.empty((len(a.hs), S), np.int64)
    for k, h in enumerate(a.hs):
        values[k], counts[k] = a.rule.uniform_many(rg.rewards, rg.offsets, h, a.dt, a.gamma, par)
    return values, counts


def adaptive_many(trajectories, tol, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine", parallel=False):
    """Adaptive(tol) on S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    Bitwise equal to :func:`adaptive` one trajectory at a time; no pivots are built.
    """
    a = validate(trajectories=trajectories, tol=tol, dt=dt, gamma=gamma, rule=rule, accept=accept)
    if a.source is not None:
        values, counts = _lazy_adaptive(a, np.array([a.tol]), parallel)
        return values[0], counts[0]
    rg = a.ragged
    values, counts = a.rule.adaptive_many(rg.rewards, rg.offsets, np.array([a.tol]), a.dt, a.gamma,
                                          a.accept, _parallel(parallel))
    return values[0], counts[0]


def _lazy_adaptive(a, tols, parallel):
    if a.rule.split is None or a.rule.points is None:
        raise InvalidArgument(f"rule {a.rule.name!r} does not support lazy reward sources (no split/points)")
    par = _parallel(parallel)
    return lazy.adaptive_many(lazy.Observed(a.source), tols, a.dt, a.gamma, a.rule.split, a.rule.points,
                              lambda r, o: a.rule.adaptive_many(r, o, tols, a.dt, a.gamma, a.accept, par))


def adaptive_many_tols(trajectories, tols, *, dt=1.0, gamma=1.0, rule="trapezoid", accept="fine", parallel=False):
    """Adaptive on S trajectories for each tolerance: ``(values (n_tol, S), n_points (n_tol, S))``."""
    a = validate(trajectories=trajectories, tols=tols, dt=dt, gamma=gamma, rule=rule, accept=accept)
    if a.source is not None:
        return _lazy_adaptive(a, a.tols, parallel)
    rg = a.ragged
    return a.rule.adaptive_many(rg.rewards, rg.offsets, a.tols, a.dt, a.gamma, a.accept, _parallel(parallel))


def h_hat(lengths, n_points):
    """ĥ (Eq. 16): the mean over start states of ``(L_s - 1) / (n_s - 1)``, in samples (fine steps).

    lengths : (S,) int trajectory lengths L_s, or a TrajectorySet.
    n_points : (S,) or (..., S) points used per trajectory (e.g. from adaptive_many[_tols]).
    Returns a float for (S,) input, else an array of shape (...,).  Trajectories
    with L_s == 1 (no interval to step over) are left out of the mean; if all
    are, the result is NaN.
    """
    if isinstance(lengths, TrajectorySet):
        lengths = lengths.lengths
    L = np.asarray(lengths)
    n = np.asarray(n_points)
    if L.ndim != 1 or L.dtype.kind not in "iu":
        raise InvalidArgument(f"lengths must be a 1-D integer array, got shape {L.shape} dtype {L.dtype}")
    if n.ndim < 1 or n.shape[-1] != L.shape[0] or n.dtype.kind not in "iu":
        raise InvalidArgument(f"n_points must be an integer array of shape (..., {L.shape[0]}), "
                              f"got shape {n.shape} dtype {n.dtype}")
    if np.any(L < 1):
        raise InvalidArgument("lengths must all be >= 1")
    keep = L > 1
    nk = n[..., keep]
    if np.any(nk < 2) or np.any(n > L):
        raise InvalidArgument("n_points must satisfy 2 <= n_s <= L_s (1 when L_s == 1)")
    if not keep.any():
        out = np.full(n.shape[:-1], np.nan)
    else:
        out = ((L[keep] - 1) / (nk - 1)).mean(axis=-1)
    return float(out) if out.ndim == 0 else out
