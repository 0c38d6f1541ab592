"""The compiled rules: dispatch on a rule's ``code``, the uniform and adaptive batch loops, registration.

Numba caches a compiled function on disk only when it calls other compiled
functions by name: a loop that takes its kernel as an argument, or a closure
over it, is recompiled in every process (benchmarks/README.md).  So the
compiled samplers dispatch on a small integer, ``Rule.code``, through the
functions below: this module is the one place that lists the compiled rules.
A rule registered without a code (plain Python callables, see
:mod:`.rules`) runs every sampler through the generic implementation of
:mod:`.lazy` instead.

Each sampler's batch loop is written once as a :class:`.kernels.batch_loop`
(compiled serial and parallel, each with its own cache entry); each trajectory
is computed by the same serial code either way, so results are bitwise identical.
"""

from __future__ import annotations

import numba
import numpy as np

from . import simpson, trapezoid
from .kernels import batch_loop, batch_outputs, jit, stacks, trapezoid_over
from .rules import Rule, register_rule

TRAPEZOID = 0
SIMPSON = 1


@jit
def composite(code, r, piv, n, dt, gamma):
    """The rule over the first n entries of the sorted pivots ``piv``."""
    if code == SIMPSON:
        return simpson.composite(r, piv, n, dt, gamma)
    return trapezoid_over(r, piv, n, dt, gamma)


@jit
def uniform_core(code, r, h, dt, gamma):
    if code == SIMPSON:
        return simpson.uniform_core(r, h, dt, gamma)
    return trapezoid.uniform_core(r, h, dt, gamma)


@jit
def adaptive_core(code, r, tol, dt, gamma, mode, record, piv, wi, wf):
    if code == SIMPSON:
        return simpson.adaptive_core(r, tol, dt, gamma, mode, record, piv, wi, wf)
    return trapezoid.adaptive_core(r, tol, dt, gamma, mode, record, piv, wi, wf)


@jit
def node(code, r, i, j, dt, gamma, record, piv, n):
    """Global adaptive: evaluate node [i, j]; (value, error, exact)."""
    if code == SIMPSON:
        return simpson.node(r, i, j, dt, gamma, record, piv, n)
    return trapezoid.node(r, i, j, dt, gamma, record, piv, n)


@jit
def node_cost(code, m):
    if code == SIMPSON:
        return simpson.node_cost(m)
    return trapezoid.node_cost(m)


@jit
def coarse(code, r, i, j, dt, gamma):
    if code == SIMPSON:
        return simpson.coarse(r, i, j, dt, gamma)
    return trapezoid.coarse(r, i, j, dt, gamma)


@batch_loop
def _uniform_many(code, rewards, offsets, h, dt, gamma):
    S, values, counts = batch_outputs(offsets)
    for s in numba.prange(S):
        values[s], counts[s] = uniform_core(code, rewards[offsets[s] : offsets[s + 1]], h, dt, gamma)
    return values, counts


@batch_loop
def _adaptive_many(code, rewards, offsets, tols, dt, gamma, mode):
    S = offsets.shape[0] - 1
    T = tols.shape[0]
    values = np.empty((T, S), np.float64)
    counts = np.empty((T, S), np.int64)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s] : offsets[s + 1]]
        wi, wf = stacks()
        for k in range(T):
            values[k, s], counts[k, s] = adaptive_core(
                code, r, tols[k], dt, gamma, mode, False, dummy, wi, wf
            )
    return values, counts


def uniform_many(code, rewards, offsets, h, dt, gamma, parallel):
    """(values (S,), n_points (S,)) of Uniform(h) under the compiled rule ``code``."""
    return _uniform_many(code, rewards, offsets, h, dt, gamma, parallel=parallel)


def adaptive_many(code, rewards, offsets, tols, dt, gamma, mode, parallel):
    """(values (T, S), n_points (T, S)) of Adaptive(tols[k]); ``mode`` the accept mode's index."""
    return _adaptive_many(code, rewards, offsets, tols, dt, gamma, mode, parallel=parallel)


def _register(module, name, code, **kw) -> Rule:
    """Register the compiled rule whose pieces are the functions of ``module`` (same names as Rule's)."""
    pieces = ("composite", "split", "points", "accepted", "node", "node_points", "root_points", "coarse",
              "uniform", "adaptive")
    return register_rule(Rule(name=name, code=code, accept_modes=module.ACCEPT_MODES,
                              **{k: getattr(module, k) for k in pieces}, **kw))


TRAPEZOID_RULE = _register(trapezoid, "trapezoid", TRAPEZOID, order=2, error_constant=12.0, panel=1,
                           min_points=2, description="trapezoid rule; adaptive bisection with the strict "
                           "|Q(i,j) - Q(i,c) - Q(c,j)| > tol test")
SIMPSON_RULE = _register(simpson, "simpson", SIMPSON, order=4, error_constant=180.0, panel=2, min_points=3,
                         description="composite Simpson (Cartwright's last interval); adaptive bisection "
                         "with |S2 - S1| > 15 tol")
