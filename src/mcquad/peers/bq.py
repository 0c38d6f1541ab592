"""Bayesian quadrature per trajectory (emukit's ``VanillaBayesianQuadrature`` over a GPy Gaussian process).

Each trajectory's discounted reward curve ``f(t) = gamma**t r(t)`` on ``t = i * dt`` is observed at
``n_points`` indices spread evenly over the grid, the two ends included (a fixed design: the
variance-reducing design of a stationary kernel is nearly even, and a fixed one costs the same on
every trajectory).  A GP with a Matérn-3/2 kernel (less smooth, and so less overconfident on
rewards with kinks, than the squared exponential) is fitted to the observations minus their mean
(its lengthscale and variance by maximum marginal likelihood, :func:`_max_likelihood`; the
observation noise held at 1e-8 of the variance: rewards are exact), and emukit integrates its
posterior over ``[0, (L - 1) dt]`` with the Lebesgue measure.  The value is
``mean(y) (L - 1) dt`` plus the posterior mean of the integral; ``std`` the posterior standard
deviation of the integral.

The posterior is about one integral under the GP prior: its ``std`` is a per-trajectory error
bar, valid as far as the prior fits the curve.  A mean over trajectories whose quadrature errors
share a sign (a bias) needs a bound on their mean, not on their root mean square; the benchmark
``benchmarks/intervals.py`` measures the interval ``V̂ ± (t_{M-1} s / √M + z mean(std))``
(errors taken as fully dependent) against mcquad's bias probe.

Needs the optional dependencies ``emukit`` and ``GPy`` (extra ``bq``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import InvalidArgument


class BQResult(NamedTuple):
    """Per-trajectory Bayesian-quadrature results, each (S,)."""

    values: np.ndarray  # posterior means of the integrals
    n_points: np.ndarray  # distinct indices observed (int64)
    std: np.ndarray  # posterior standard deviations of the integrals


def design(L: int, n_points: int) -> np.ndarray:
    """The ``min(n_points, L)`` indices of a trajectory of ``L`` samples, evenly spread, both ends in."""
    return np.unique(np.round(np.linspace(0, L - 1, max(2, min(int(n_points), L)))).astype(np.int64))


NOISE = 1e-8  # observation-noise variance relative to the kernel's (rewards are exact; for the solves)
SCALES = 24  # lengthscales tried, log-spaced from dt to 10 (L - 1) dt


def _matern32(t, scale):
    d = np.sqrt(3.0) * np.abs(t[:, None] - t[None, :]) / scale
    return (1.0 + d) * np.exp(-d)


def _max_likelihood(t, y, dt: float, T: float) -> tuple[float, float]:
    """The Matérn-3/2 ``(lengthscale, variance)`` of largest marginal likelihood for observations ``y``.

    For a lengthscale the likelihood's maximiser in the variance is ``yᵀ A⁻¹ y / n`` (``A`` the
    unit-variance kernel matrix plus the noise), leaving the profile ``-n/2 log σ² - 1/2 log|A|``,
    maximised over :data:`SCALES` log-spaced lengthscales: the same maximum as a gradient search, in
    microseconds instead of GPy's optimiser's second per trajectory."""
    best = (-np.inf, T, float(np.var(y)))
    n = len(y)
    for scale in np.geomspace(dt, 10 * T, SCALES):
        A = _matern32(t, scale) + NOISE * np.eye(n)
        try:
            chol = np.linalg.cholesky(A)
        except np.linalg.LinAlgError:
            continue
        z = np.linalg.solve(chol, y)
        var = float(z @ z) / n
        if var <= 0:
            continue
        ll = -0.5 * n * np.log(var) - np.log(np.diag(chol)).sum()
        if ll > best[0]:
            best = (ll, float(scale), var)
    return best[1], best[2]


def bq_one(r, n_points: int, *, dt: float = 1.0, gamma: float = 1.0) -> tuple[float, int, float]:
    """``(value, points, std)`` of one trajectory ``r`` (L,) by Bayesian quadrature at ``n_points``."""
    import GPy
    from emukit.model_wrappers.gpy_quadrature_wrappers import create_emukit_model_from_gpy_model
    from emukit.quadrature.methods import VanillaBayesianQuadrature

    r = np.asarray(r, np.float64)
    L = len(r)
    idx = design(L, n_points)
    t = idx * dt
    y = gamma ** t * r[idx]
    T = (L - 1) * dt
    if len(idx) < 3 or np.ptp(y) == 0:  # two points, or a constant: the trapezoid is exact for a line
        return float(np.trapezoid(y, t)) if len(idx) > 1 else 0.0, len(idx), 0.0
    c = float(y.mean())
    Y = (y - c)[:, None]
    scale, variance = _max_likelihood(t, Y[:, 0], dt, T)
    kern = GPy.kern.Matern32(1, variance=variance, lengthscale=scale)
    gp = GPy.models.GPRegression(t[:, None], Y, kern, noise_var=NOISE * variance)
    model = create_emukit_model_from_gpy_model(gp, integral_bounds=[(0.0, T)])
    mean, var = VanillaBayesianQuadrature(base_gp=model, X=t[:, None], Y=Y).integrate()
    return c * T + float(mean), len(idx), float(np.sqrt(max(float(var), 0.0)))


def bq_many(trajectories, n_points: int, *, dt: float = 1.0, gamma: float = 1.0) -> BQResult:
    """:func:`bq_one` of every trajectory: a :class:`BQResult` of (S,) arrays.

    Example::

        >>> import numpy as np
        >>> res = bq_many([np.sin(np.linspace(0, 3, 301))], 9, dt=0.01)
        >>> bool(abs(res.values[0] - (1 - np.cos(3))) < 3 * res.std[0] + 1e-3)
        True
    """
    if isinstance(n_points, bool) or int(n_points) != n_points or n_points < 2:
        raise InvalidArgument(f"n_points must be an integer >= 2, got {n_points!r}")
    out = [bq_one(r, int(n_points), dt=dt, gamma=gamma) for r in trajectories]
    v, n, s = (np.array(col) for col in zip(*out)) if out else (np.zeros(0),) * 3
    return BQResult(v.astype(np.float64), n.astype(np.int64), s.astype(np.float64))
