"""The two value conventions of a trajectory, and how a sampler's estimate becomes either.

A trajectory is ``L`` rewards ``r_0 .. r_{L-1}``, ``r_k`` the reward of step ``k`` (sample ``k``
at time ``k * dt``).  mcquad reports one of two values, named by ``value_kind``:

``"return"``  (``evaluate``'s and ``estimate``'s default)
    ``G = sum_k gamma**k r_k``, gamma per **step**: what a plain Gymnasium loop
    (``total += gamma**k * reward``) and Stable-Baselines3's ``evaluate_policy`` (gamma = 1) report.
``"integral"``  (the paper's, and every sweep's and figure's)
    ``V = integral_0^{(L-1) dt} gamma**t r(t) dt``, gamma per **unit of time**, ``r`` the reward
    rate; the ground truth is the trapezoid over every sample (:func:`mcquad.quadrature.full`).

A sampler estimates the integral of the weighted rewards ``w_k r_k`` from the points it observes.
The return is recovered from it exactly: run the sampler in steps (``dt = 1``, ``w_k = gamma**k``),
which gives the integral ``I`` of an interpolant through the observed points, and add half the
weighted end rewards, which every sampler observes::

    G_hat = I + (r_0 + gamma**(L-1) r_{L-1}) / 2

For the trapezoid rule this is *exactly* the sum at every step of the piecewise-linear interpolant
through the observed points (the sum of a linear segment over its integer points is its trapezoid
plus half its ends; the inner ends cancel), so with every step observed it is the loop's sum up to
rounding.  Rules of higher order (Simpson, neighbour's cubics) estimate the integral of a smoother
interpolant, whose sum at the steps differs from its integral plus half its ends by the
Euler-Maclaurin term ``(f'(L-1) - f'(0)) / 12`` (f = w r, per step) and smaller ones; where a
trajectory has every step observed nothing is left to interpolate and ``G_hat`` is the observed sum
itself, so every method with every rule gives the loop's number there.  The correction adds no
error (the ends are observed), so a sampler's bias, variance and cost are those of the integral it
runs on.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .errors import InvalidArgument

VALUE_KINDS = ("return", "integral")


def check_value_kind(value) -> str:
    """``value`` if it is one of :data:`VALUE_KINDS`; InvalidArgument naming them otherwise."""
    if value not in VALUE_KINDS:
        raise InvalidArgument(f"value must be one of {', '.join(map(repr, VALUE_KINDS))}, got {value!r}")
    return value


def sampler_dt(value_kind: str, dt: float) -> float:
    """The ``dt`` a sampler runs with for ``value_kind``: 1 (steps) for a return, ``dt`` for the integral."""
    return 1.0 if check_value_kind(value_kind) == "return" else float(dt)


def returns_from_integrals(
    integrals, n_points, lengths, rewards_at: Callable[[int, np.ndarray], np.ndarray], gamma: float
) -> np.ndarray:
    """Per-trajectory returns ``G_hat (S,)`` from a sampler's integrals run with ``dt = 1``.

    integrals : (S,) the sampler's values (dt = 1, weight ``gamma**k``); n_points : (S,) the
    distinct points each observed; lengths : (S,) L of each trajectory; ``rewards_at(j, idx)``:
    the (k,) rewards of trajectory j at the steps ``idx``, only ever asked for observed steps (both
    ends; every step where ``n_points == L``); gamma : per step.  See the module docstring.
    """
    out = np.asarray(integrals, np.float64).copy()
    for j, (n, L) in enumerate(zip(np.asarray(n_points).tolist(), np.asarray(lengths).tolist())):
        L = int(L)
        if n >= L:  # every step observed: the sum itself
            w = gamma ** np.arange(L, dtype=np.float64)
            out[j] = float(np.dot(w, np.asarray(rewards_at(j, np.arange(L)), np.float64)))
        else:
            r0, r1 = np.asarray(rewards_at(j, np.array([0, L - 1])), np.float64)
            out[j] += (r0 + gamma ** (L - 1) * r1) / 2
    return out


def returns_from_arrays(integrals, n_points, trajectories: Sequence[np.ndarray], gamma: float) -> np.ndarray:
    """:func:`returns_from_integrals` with every trajectory's (L,) rewards in memory (a list of
    arrays, a TrajectorySet)."""
    return returns_from_integrals(integrals, n_points, [len(trajectories[j]) for j in range(len(trajectories))],
                                  lambda j, idx: np.asarray(trajectories[j], np.float64)[idx], gamma)


