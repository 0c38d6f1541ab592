"""Slow, obvious pure-Python reference of mcquad.quadrature (DESIGN.md "Semantics").

One trajectory at a time, indexing the NumPy array, recursion as Algorithm 1 is
printed.  Every expression is written in the same order as in the compiled
kernels, so the results are expected to be bitwise equal, not just close.
``float(r[i])`` matters: under NumPy 2 a float32 scalar times a Python float
stays float32, and the library computes in float64.
Used by tests/test_quadrature.py and benchmarks/quadrature.py.
"""

from __future__ import annotations

import numpy as np


def weight(i, dt, gamma):
    return gamma ** (i * dt)


def Q(r, a, b, dt, gamma):
    """Trapezoid on the index interval [a, b]: (b - a) * dt * (w_a r_a + w_b r_b) / 2."""
    return (b - a) * dt * (weight(a, dt, gamma) * float(r[a]) + weight(b, dt, gamma) * float(r[b])) / 2


def uniform_pivots(L, h):
    pivots = list(range(0, L, h))
    if pivots[-1] != L - 1:
        pivots.append(L - 1)
    return pivots


def uniform(r, h, dt=1.0, gamma=1.0):
    """(value, pivots) of Uniform(h): trapezoid over 0, h, 2h, ..., L-1, summed left to right."""
    pivots = uniform_pivots(len(r), h)
    value = 0.0
    for a, b in zip(pivots[:-1], pivots[1:]):
        value += Q(r, a, b, dt, gamma)
    return value, pivots


def full(r, dt=1.0, gamma=1.0):
    return uniform(r, 1, dt, gamma)[0]


def adaptive(r, tol, dt=1.0, gamma=1.0, accept="fine"):
    """(value, sorted pivots) of Adaptive(tol), Algorithm 1 by recursion.

    Split when ``|Q(i,j) - Q(i,c) - Q(c,j)| > tol`` (strict) or ``tol == 0``
    (DESIGN: tol = 0 visits every point); on acceptance return the fine or the
    coarse estimate; the midpoint c is charged either way.
    """
    L = len(r)
    observed = {0, L - 1}

    def rec(i, j, tol):
        if j - i <= 1:
            return Q(r, i, j, dt, gamma)
        c = (i + j) // 2
        observed.add(c)
        qij = Q(r, i, j, dt, gamma)
        qic = Q(r, i, c, dt, gamma)
        qcj = Q(r, c, j, dt, gamma)
        if abs(qij - qic - qcj) > tol or tol == 0:
            return rec(i, c, tol / 2) + rec(c, j, tol / 2)
        return qic + qcj if accept == "fine" else qij

    return rec(0, L - 1, tol), sorted(observed)


def signals(rng, L):
    """A few kinds of trajectory: noise, smooth, piecewise constant, a spike, float32 noise."""
    t = np.arange(L, dtype=np.float64)
    spike = np.zeros(L)
    spike[rng.integers(L)] = 5.0
    return {
        "noise": rng.normal(size=L),
        "smooth": np.sin(t / max(L, 1) * 7.0) + 0.1 * t / max(L, 1),
        "steps": np.repeat(rng.integers(-3, 4, size=L // 7 + 1), 7)[:L].astype(np.float64),
        "spike": spike,
        "float32": rng.normal(size=L).astype(np.float32),
    }
