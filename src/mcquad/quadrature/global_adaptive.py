"""Global adaptive quadrature over grid indices (QUADPACK QAG style) with a total tolerance or a point budget.

Every interval ("node") between observed indices is in one of three states:

- *exact*: every sample in it is observed; its value is the trapezoid over
  them, its exact share of G, and its error is 0;
- *evaluated*: its rule's finer estimate and an error estimate are known;
  it waits in a binary max-heap ordered by that error (ties: leftmost first);
- *coarse*: only the points its parent used are observed; its value is the
  coarse estimate from those (this happens only on the budget's last step).

Rules (value, error estimate, and what evaluating a node [i, j], m = j - i, observes):

- ``"trapezoid"``: observe ``c = (i+j)//2``; value ``Q(i,c) + Q(c,j)``, error
  ``|Q(i,j) - Q(i,c) - Q(c,j)|``; coarse value ``Q(i,j)``.  ``m == 1`` is exact at no
  cost, ``m == 2`` becomes exact.  The value is then the trapezoid over the pivots.
- ``"simpson"``: observe the quarter points ``c1 = (i+c)//2``, ``c2 = (c+j)//2``
  (c is already observed); value ``S2``, error ``|S2 - S1|/15`` (S2's estimated error,
  see :mod:`.simpson`); coarse value ``S1 = S(i, c, j)``.  ``m <= 4`` becomes exact
  (observe its remaining samples; ``m <= 2`` costs nothing).

Algorithm: observe 0 and L-1 (and, for Simpson, the root's midpoint), evaluate
the root, then repeatedly pop the worst node and evaluate its two halves,
until (checked before each split) the heap is empty, ``tol > 0`` and the sum of
the heap's error estimates is ``<= tol``, or the budget is used up.  When the
worst node's split costs more than the points left, its halves are evaluated
left to right as far as the points allow (the others stay coarse) and the run
stops: the point count never exceeds ``max_points`` and equals it whenever a
point can still be used (Simpson may stop one short: a node costs 2).
``tol=None`` or ``0`` never stops on the tolerance, so with ``max_points >= L``
(or None) every sample is observed and the value is G up to rounding.  The
error sum is kept as a running sum (parent's error out, children's in).

The value is the sum of the leaves' values, left to right.
"""

from __future__ import annotations


import numba
import numpy as np

from ..errors import InvalidArgument
from .compiled import coarse, node, node_cost
from .kernels import batch_loop, batch_outputs, heap_pop, heap_push, jit
from . import lazy
from .validate import finite_results, point_budget, validate



@jit
def _global_core(r, tol, max_points, dt, gamma, code, root_mid, record, piv):
    """Global adaptive on one trajectory: (value, n_points); pivots (unsorted) into piv when record.

    ``max_points`` is at least the rule's minimum and is clipped here to L; ``piv`` holds
    >= min(max_points, L) entries.
    """
    L = r.shape[0]
    max_points = min(max_points, L)
    if record:
        piv[0] = 0
    if L == 1:
        return 0.0, 1
    last = L - 1
    if record:
        piv[1] = last
    n = 2
    if root_mid and last >= 2:
        if record:
            piv[2] = last // 2
        n = 3
    cap = max_points + 2
    he = np.empty(cap, np.float64)
    hi = np.empty(cap, np.int64)
    hj = np.empty(cap, np.int64)
    hv = np.empty(cap, np.float64)
    li = np.empty(cap, np.int64)  # finished leaves: left end, value
    lv = np.empty(cap, np.float64)
    nl = 0
    size = 0
    esum = 0.0
    if node_cost(code, last) <= max_points - n:
        v, e, exact = node(code, r, 0, last, dt, gamma, record, piv, n)
        n += node_cost(code, last)
        if exact:
            li[nl] = 0
            lv[nl] = v
            nl += 1
        else:
            size = heap_push(he, hi, hj, hv, size, e, 0, last, v)
            esum = e
    else:
        li[nl] = 0
        lv[nl] = coarse(code, r, 0, last, dt, gamma)
        nl += 1
    while size > 0 and n < max_points and not (tol > 0.0 and esum <= tol):
        e, i, j = he[0], hi[0], hj[0]
        size = heap_pop(he, hi, hj, hv, size)
        esum -= e
        c = (i + j) // 2
        left = max_points - n
        full_split = node_cost(code, c - i) + node_cost(code, j - c) <= left
        for side in range(2):
            a = i if side == 0 else c
            b = c if side == 0 else j
            k = node_cost(code, b - a)
            if k <= max_points - n:
                v, ec, exact = node(code, r, a, b, dt, gamma, record, piv, n)
                n += k
                if exact:
                    li[nl] = a
                    lv[nl] = v
                    nl += 1
                else:
                    size = heap_push(he, hi, hj, hv, size, ec, a, b, v)
                    esum += ec
            else:
                li[nl] = a
                lv[nl] = coarse(code, r, a, b, dt, gamma)
                nl += 1
        if not full_split:
            break
    for k in range(size):
        li[nl] = hi[k]
        lv[nl] = hv[k]
        nl += 1
    order = np.argsort(li[:nl])
    s = 0.0
    for k in range(nl):
        s += lv[order[k]]
    return s, n


@batch_loop
def _many(rewards, offsets, tol, max_points, dt, gamma, code, root_mid):
    S, values, counts = batch_outputs(offsets)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s], counts[s] = _global_core(r, tol, max_points, dt, gamma, code, root_mid, False, dummy)
    return values, counts


# -- public functions ---------------------------------------------------------------------------

def _check(tol, max_points, rule):
    """(tol as float, max_points as int or None); InvalidArgument naming the argument."""
    if tol is None and max_points is None:
        raise InvalidArgument("global_adaptive needs tol or max_points (got neither)")
    tol = 0.0 if tol is None else validate(tol=tol).tol
    if max_points is not None:
        max_points = point_budget(max_points, rule.min_points, f" for rule {rule.name!r}")
    return tol, max_points


@finite_results
def global_adaptive(rewards, *, tol=None, max_points=None, dt=1.0, gamma=1.0, rule="trapezoid"):
    """Global adaptive quadrature of one trajectory (see the module docstring).

    rewards : (L,) reward rate at ``t_i = i*dt``; tol : >= 0 total error target in
    value units (reward x time), or None; max_points : int point budget (>= the
    rule's ``min_points``: 2 for the trapezoid, 3 for Simpson; >= L means no
    limit), or None.  At least one of tol and max_points is required.  Returns a
    :class:`QuadResult`.
    """
    from .core import QuadResult

    a = validate(rewards=rewards, dt=dt, gamma=gamma, rule=rule)
    tol, max_points = _check(tol, max_points, a.rule)
    L = a.rewards.shape[0]
    mp = L if max_points is None else min(max_points, L)
    if a.rule.code is None:
        value, pivots = lazy.generic_single(a.rewards, lambda obs: lazy.global_tasks(
            obs, a.rule, tol, mp, a.dt, a.gamma))
        return QuadResult(float(value), len(pivots), pivots)
    piv = np.empty(mp + 1, np.int64)
    root_mid = bool(a.rule.root_points(3))
    value, n = _global_core(a.rewards, tol, mp, a.dt, a.gamma, a.rule.code, root_mid, True, piv)
    return QuadResult(float(value), int(n), np.sort(piv[:n]))


@finite_results
def global_adaptive_many(trajectories, *, tol=None, max_points=None, dt=1.0, gamma=1.0, rule="trapezoid",
                         parallel=False):
    """Global adaptive on S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    Equal to :func:`global_adaptive` one trajectory at a time; ``max_points`` is per trajectory.
    """
    a = validate(trajectories=trajectories, dt=dt, gamma=gamma, rule=rule)
    tol, max_points = _check(tol, max_points, a.rule)
    mp = np.iinfo(np.int64).max if max_points is None else max_points
    code, root_mid = a.rule.code, bool(a.rule.root_points(3))
    return lazy.run(a, lambda obs: lazy.global_tasks(obs, a.rule, tol, mp, a.dt, a.gamma),
                    lambda r, o: _many(r, o, tol, mp, a.dt, a.gamma, code, root_mid, parallel=parallel))
