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

from . import bisection, simpson, trapezoid
from .bisection import SIMPSON, TRAPEZOID
from .kernels import batch_loop, batch_outputs, jit, stacks, trapezoid_over
from .rules import Rule, register_rule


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
    dummy = np.empty(1, np.int64)  # never written: record is False, the walk is not lazy
    known = np.empty(1, np.bool_)
    li = np.empty((2, 1), np.int64)
    lv = np.empty(1, np.float64)
    for s in numba.prange(S):
        r = rewards[offsets[s] : offsets[s + 1]]
        wi, wf = stacks()
        stt = np.empty(bisection.STATE, np.int64)
        for k in range(T):
            stt[:] = 0
            bisection.machine(code, r, known, False, tols[k], dt, gamma, mode, False, dummy, wi, wf, li, lv,
                              stt, dummy)
            values[k, s] = wf[4, 0]
            counts[k, s] = stt[bisection.N]
    return values, counts


def uniform_batch(code, rewards, offsets, h, dt, gamma, parallel):
    """(values (S,), n_points (S,)) of Uniform(h) under the compiled rule ``code``."""
    return _uniform_many(code, rewards, offsets, h, dt, gamma, parallel=parallel)


def adaptive_batch(code, rewards, offsets, tols, dt, gamma, mode, parallel):
    """(values (T, S), n_points (T, S)) of Adaptive(tols[k]); ``mode`` the accept mode's index."""
    return _adaptive_many(code, rewards, offsets, tols, dt, gamma, mode, parallel=parallel)


_ALL = np.arange(0, dtype=np.int64)


def _all_pivots(L):
    """A read-only view of arange(L), shared: tol = 0 needs no fresh L-sized array per call."""
    global _ALL
    if L > _ALL.shape[0]:
        if L > 1 << 24:
            return np.arange(L, dtype=np.int64)
        _ALL = np.arange(max(L, 2 * _ALL.shape[0]), dtype=np.int64)
        _ALL.setflags(write=False)
    return _ALL[:L]


def _adaptive_single(code, modes):
    """The Rule's ``adaptive(r, tol, dt, gamma, accept) -> (value, pivots)``: the bisection machine
    on one trajectory, recording its pivots."""
    def adaptive(r, tol, dt, gamma, accept):
        L = r.shape[0]
        if tol == 0.0 and code == TRAPEZOID:  # every point is a pivot: no pivot buffer
            return float(trapezoid.tree_sum(r, dt, gamma)), _all_pivots(L)
        piv = np.empty(L, np.int64)
        wi, wf = stacks()
        stt = np.zeros(bisection.STATE, np.int64)
        one = np.empty(1, np.int64)
        bisection.machine(code, r, np.empty(1, np.bool_), False, tol, dt, gamma, modes.index(accept), True, piv,
                          wi, wf, np.empty((2, 1), np.int64), np.empty(1), stt, one)
        n = int(stt[bisection.N])
        # Copy a short prefix so a result does not pin an L-sized buffer.
        return float(wf[4, 0]), (piv[:n].copy() if 2 * n < L else piv[:n])
    return adaptive


def _register(module, name, code, **kw) -> Rule:
    """Register the compiled rule whose pieces are the functions of ``module`` (same names as Rule's)."""
    pieces = ("composite", "split", "points", "accepted", "node", "node_points", "root_points", "coarse",
              "uniform")
    return register_rule(Rule(name=name, code=code, accept_modes=module.ACCEPT_MODES,
                              adaptive=_adaptive_single(code, module.ACCEPT_MODES),
                              **{k: getattr(module, k) for k in pieces}, **kw))


TRAPEZOID_RULE = _register(trapezoid, "trapezoid", TRAPEZOID, order=2, error_constant=12.0, panel=1,
                           min_points=2, description="trapezoid rule; adaptive bisection with the strict "
                           "|Q(i,j) - Q(i,c) - Q(c,j)| > tol test")
SIMPSON_RULE = _register(simpson, "simpson", SIMPSON, order=4, error_constant=180.0, panel=2, min_points=3,
                         description="composite Simpson (Cartwright's last interval); adaptive bisection "
                         "with |S2 - S1| > 15 tol")
