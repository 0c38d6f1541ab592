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

import types

import numba
import numpy as np

from . import lazy
from .bisection import FULL, SIMPSON
from .compiled import coarse, node, node_cost
from .kernels import batch_loop, batch_outputs, heap_pop, heap_push, jit
from .results import Batch, QuadResult
from .validate import finite_results, validate

START, ROOT, LOOP, FINISH, DONE = 0, 1, 2, 3, 4
N, NL, SIZE, PHASE = 0, 1, 2, 3  # stt, the machine's counters
STATE = 4
ESUM, VALUE = 0, 1  # fst


@jit
def _cost(code, i, j):
    """Points that evaluating node [i, j] observes (its ends, and for Simpson its midpoint, observed)."""
    return node_cost(code, j - i)


@jit
def _need(code, i, j, known, req, nreq):
    """Append to ``req[nreq:]`` the points evaluating node [i, j] observes that are not known; the new count."""
    m = j - i
    c = (i + j) // 2
    if code == SIMPSON:
        if m <= 4:
            for k in range(i + 1, j):
                if k != c and not known[k]:
                    req[nreq] = k
                    nreq += 1
            return nreq
        for k in ((i + c) // 2, (c + j) // 2):
            if not known[k]:
                req[nreq] = k
                nreq += 1
        return nreq
    if m > 1 and not known[c]:
        req[nreq] = c
        nreq += 1
    return nreq


@jit
def _root_need(code, L, root_mid, known, req, nreq):
    """Append the unknown points observed before the root is evaluated: 0, L-1 (and Simpson's midpoint)."""
    for k in (0, L - 1):
        if not known[k]:
            req[nreq] = k
            nreq += 1
    if root_mid and L >= 3 and not known[(L - 1) // 2]:
        req[nreq] = (L - 1) // 2
        nreq += 1
    return nreq


@jit
def machine(code, r, known, lazy, tol, max_points, dt, gamma, root_mid, record, piv, he, hi, hj, hv, li, lv,
            stt, fst, req):
    """Advance global adaptive on one trajectory; returns the number of points asked (0: finished).

    ``max_points`` is at least the rule's minimum and is clipped here to L.  The heap (``he``,
    ``hi``, ``hj``, ``hv``) and the finished leaves (``li``, ``lv``) are the caller's arrays;
    ``stt`` (STATE,) int64 and ``fst`` (2,) float64 the counters, zero to start.  When
    ``record`` (arrays only), the pivots (unsorted) go into ``piv`` (>= min(max_points, L) + 1
    entries).  Against a reward source (``lazy``, ``known`` the rewards read) the machine peeks at
    the worst node and asks the points its halves need before it pops it, so a call asks at most
    one split's points; :data:`.bisection.FULL` when an array must grow.  When finished the value
    is ``fst[VALUE]`` and the point count ``stt[N]``.
    """
    L = r.shape[0]
    mp = min(max_points, L)
    last = L - 1
    if stt[PHASE] == START:
        if lazy:
            m = _root_need(code, L, root_mid, known, req, 0)
            if m:
                return m
        if record:
            piv[0] = 0
        if L == 1:
            fst[VALUE] = 0.0
            stt[N] = 1
            stt[PHASE] = DONE
            return 0
        if record:
            piv[1] = last
        n = 2
        if root_mid and last >= 2:
            if record:
                piv[2] = last // 2
            n = 3
        stt[N] = n
        stt[PHASE] = ROOT
    if stt[PHASE] == ROOT:
        n = stt[N]
        k = _cost(code, 0, last)
        if k <= mp - n:
            if lazy:
                m = _need(code, 0, last, known, req, 0)
                if m:
                    return m
            v, e, exact = node(code, r, 0, last, dt, gamma, record, piv, n)
            n += k
            if exact:
                li[0] = 0
                lv[0] = v
                stt[NL] = 1
            else:
                stt[SIZE] = heap_push(he, hi, hj, hv, 0, e, 0, last, v)
                fst[ESUM] = e
        else:
            li[0] = 0
            lv[0] = coarse(code, r, 0, last, dt, gamma)
            stt[NL] = 1
        stt[N] = n
        stt[PHASE] = LOOP
    n, nl, size, esum = stt[N], stt[NL], stt[SIZE], fst[ESUM]
    if stt[PHASE] == LOOP:
        while size > 0 and n < mp and not (tol > 0.0 and esum <= tol):
            if lazy and (size + 2 > he.shape[0] or nl + 2 > li.shape[0]):
                stt[N], stt[NL], stt[SIZE], fst[ESUM] = n, nl, size, esum
                return FULL
            e, i, j = he[0], hi[0], hj[0]
            c = (i + j) // 2
            left = mp - n
            k0 = _cost(code, i, c)
            k1 = _cost(code, c, j)
            full_split = k0 + k1 <= left
            if lazy:
                m = 0
                if k0 <= left:
                    m = _need(code, i, c, known, req, m)
                if k1 <= left - (k0 if k0 <= left else 0):
                    m = _need(code, c, j, known, req, m)
                if m:
                    stt[N], stt[NL], stt[SIZE], fst[ESUM] = n, nl, size, esum
                    return m
            size = heap_pop(he, hi, hj, hv, size)
            esum -= e
            for side in range(2):
                a = i if side == 0 else c
                b = c if side == 0 else j
                k = k0 if side == 0 else k1
                if k <= mp - n:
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
        stt[N], stt[NL], stt[SIZE], fst[ESUM] = n, nl, size, esum
        stt[PHASE] = FINISH
    if stt[PHASE] == FINISH:
        if nl + size > li.shape[0]:
            return FULL
        for k in range(size):
            li[nl] = hi[k]
            lv[nl] = hv[k]
            nl += 1
        order = np.argsort(li[:nl])
        s = 0.0
        for k in range(nl):
            s += lv[order[k]]
        fst[VALUE] = s
        stt[PHASE] = DONE
    return 0


@jit
def _arrays(cap):
    """Heap (e, i, j, value) and leaves (i, value) with room for ``cap`` entries, and the counters."""
    return (np.empty(cap, np.float64), np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.float64),
            np.empty(cap, np.int64), np.empty(cap, np.float64), np.zeros(STATE, np.int64), np.zeros(2, np.float64))


@jit
def _core(r, tol, max_points, dt, gamma, code, root_mid, record, piv):
    """Global adaptive on one trajectory of known rewards: (value, n_points); pivots (unsorted) into piv
    when record."""
    he, hi, hj, hv, li, lv, stt, fst = _arrays(min(max_points, r.shape[0]) + 2)
    known = np.empty(1, np.bool_)
    machine(code, r, known, False, tol, max_points, dt, gamma, root_mid, record, piv, he, hi, hj, hv, li, lv,
            stt, fst, piv)
    return fst[VALUE], stt[N]


@batch_loop
def _many(rewards, offsets, tol, max_points, dt, gamma, code, root_mid):
    S, values, counts = batch_outputs(offsets)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s], counts[s] = _core(r, tol, max_points, dt, gamma, code, root_mid, False, dummy)
    return values, counts


def python_machine(rule):
    """:func:`machine` as plain Python with the pieces of ``rule`` (a Rule without compiled kernels)."""
    def need(code, i, j, known, req, nreq):
        for k in rule.node_points(i, j):
            if not known[k]:
                req[nreq] = k
                nreq += 1
        return nreq

    def root_need(code, L, root_mid, known, req, nreq):
        for k in [0, L - 1] + list(rule.root_points(L)):
            if not known[k]:
                req[nreq] = k
                nreq += 1
        return nreq

    f = machine.py_func
    g = dict(f.__globals__, _cost=lambda code, i, j: len(rule.node_points(i, j)), _need=need, _root_need=root_need,
             node=lambda code, *a: rule.node(*a), coarse=lambda code, *a: rule.coarse(*a))
    return types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)


class Walk(lazy.Walk):
    """Global adaptive on trajectory ``s`` of a reward source (:func:`.lazy.drive` advances it)."""

    def __init__(self, s, L, code, tol, max_points, dt, gamma, root_mid, run=machine):
        super().__init__(s)
        self.args = (code, tol, max_points, dt, gamma, root_mid)
        cap = min(max_points, int(L), 62) + 2
        self.arrays = list(_arrays.py_func(cap))
        self.req = np.empty(int(L) + 2 if code is None else 8, np.int64)
        self.run = run

    def ask(self, r, known):
        code, tol, mp, dt, gamma, root_mid = self.args
        while True:
            he, hi, hj, hv, li, lv, stt, fst = self.arrays
            k = self.run(code, r, known, True, tol, mp, dt, gamma, root_mid, False, self.req, he, hi, hj, hv, li,
                         lv, stt, fst, self.req)
            if k != FULL:
                break
            self.arrays = [np.concatenate([x, np.empty_like(x)]) for x in self.arrays[:6]] + [stt, fst]
        if k:
            return self.req[:k].copy()
        self.value, self.n_points = float(fst[VALUE]), int(stt[N])
        return None


# -- public functions ---------------------------------------------------------------------------

@finite_results
def global_adaptive(rewards, *, tol=None, max_points=None, dt=1.0, gamma=1.0, rule="trapezoid"):
    """Global adaptive quadrature of one trajectory (see the module docstring).

    rewards : (L,) reward rate at ``t_i = i*dt``; tol : >= 0 total error target in
    value units (reward x time), or None; max_points : int point budget (>= the
    rule's ``min_points``: 2 for the trapezoid, 3 for Simpson; >= L means no
    limit), or None.  At least one of tol and max_points is required.  Returns a
    :class:`QuadResult`.
    """
    a = validate(rewards=rewards, tol=tol, max_points=max_points, dt=dt, gamma=gamma, rule=rule,
                 sampler="global_adaptive")
    L = a.rewards.shape[0]
    mp = L if a.max_points is None else min(a.max_points, L)
    piv = np.empty(mp + 1, np.int64)
    root_mid = bool(a.rule.root_points(3))
    if a.rule.code is None:
        he, hi, hj, hv, li, lv, stt, fst = _arrays.py_func(mp + 2)
        python_machine(a.rule)(None, a.rewards, None, False, a.tol, mp, a.dt, a.gamma, root_mid, True, piv, he, hi,
                               hj, hv, li, lv, stt, fst, piv)
        value, n = fst[VALUE], stt[N]
    else:
        value, n = _core(a.rewards, a.tol, mp, a.dt, a.gamma, a.rule.code, root_mid, True, piv)
    return QuadResult(float(value), int(n), np.sort(piv[:n]))


@finite_results
def global_adaptive_many(trajectories, *, tol=None, max_points=None, dt=1.0, gamma=1.0, rule="trapezoid",
                         parallel=False):
    """Global adaptive on S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    Equal to :func:`global_adaptive` one trajectory at a time; ``max_points`` is per trajectory.
    """
    a = validate(trajectories=trajectories, tol=tol, max_points=max_points, dt=dt, gamma=gamma, rule=rule,
                 parallel=parallel, sampler="global_adaptive_many")
    mp = np.iinfo(np.int64).max if a.max_points is None else a.max_points
    code, root_mid = a.rule.code, bool(a.rule.root_points(3))
    if code is not None and a.source is None:
        return Batch(*_many(a.ragged.rewards, a.ragged.offsets, a.tol, mp, a.dt, a.gamma, code, root_mid,
                            parallel=a.parallel))
    obs = lazy.observed(a)
    run = machine if code is not None else python_machine(a.rule)
    walks = [Walk(s, L, code, a.tol, mp, a.dt, a.gamma, root_mid, run) for s, L in enumerate(obs.lengths)]
    return Batch(*lazy.results(lazy.drive(obs, walks), (len(obs),)))
