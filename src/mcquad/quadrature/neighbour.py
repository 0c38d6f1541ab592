"""Neighbour refinement: global refinement by a curvature estimate from adjacent intervals, valued by cubics.

A sampler over one trajectory ``r[0..L-1]`` (rates at ``t_i = i*dt``, weights
``w_i = gamma**(i*dt)``, integrand ``y_i = w_i r_i``).  It keeps the observed
indices as a sorted list (pivots) and the intervals between adjacent pivots.

**Local model.**  For an interval ``[a, b]`` (``H = b - a`` samples) with a
further observed index ``c`` outside it, write ``t = (x - a)/H`` and take the
divided differences of ``y`` over the nodes ``t = 0, 1, (c - a)/H, ...``.  The
interpolating polynomial ``p`` through the interval's ends and ``m`` such
neighbours gives the interval's share of G (the trapezoid over *every* sample
in ``[a, b]``) as the trapezoid sum of ``p`` at unit spacing, which by
Euler-Maclaurin is exactly ``∫_a^b p + (p'(b) - p'(a))/12`` for a cubic::

    Λ = T + dt * (d2 (1/H - H)/6 + d3 (H (t2/6 - 1/12) + (1 - 2 t2)/(12 H)))

with ``T = H dt (y_a + y_b)/2`` the interval's trapezoid, ``d2 = y[0, 1, t2]``
and ``d3 = y[0, 1, t2, t3]`` (``d3 = 0`` for the quadratic).  ``H == 1`` gives
``Λ == T``: an interval whose samples are all observed is exact.

**Error indicator** (what decides where to look next), in value units
(reward x time), so comparable between intervals.  With ``T`` the
interval's trapezoid, ``Λl``/``Λr`` the quadratic's ``Λ`` through its ends and
its left neighbour ``prv(a)`` / right neighbour ``nxt(b)``, and ``Λ4`` the
cubic through all four::

    e2 = (|Λl - T| + |Λr - T|) / 2        the trapezoid's error, ≈ H^3 |y''| dt / 12
    e3 = (|Λ4 - Λl| + |Λ4 - Λr|) / 2      the quadratics' error, ∝ H^4 |y'''| dt
    e  = sqrt(e2 * e3)

At the two ends of the trajectory (one neighbour only) ``e = |Λl - T|`` or
``|Λr - T|``; ``e = 0`` when ``H <= 1``.  ``e2`` alone is a curvature loss (as
python-adaptive's Learner1D uses): robust with few points, but it places
points for the trapezoid; ``e3`` alone tracks the higher-order value better
with many points but is fooled by coincidences with few.  Their geometric
mean was measured best of these over 5-200 points per trajectory on
CartPole-smooth and Pendulum rewards (benchmarks/peers.py).  Splitting an
interval cuts its error several-fold, so the largest indicator is also about
the largest expected gain per point.

**Algorithm.**  Observe ``0`` and ``L-1`` (and ``(L-1)//2`` when the budget
allows 3 points and ``L >= 3``); then repeatedly pick the interval with the
largest indicator (ties: the leftmost) among those with ``H >= 2`` and observe
its midpoint ``(a + b)//2``, recomputing the indicators of the four intervals
whose neighbours changed, until (checked before each observation) no interval
has ``H >= 2``, ``n == max_points``, or ``tol > 0`` and the sum of the
indicators is ``<= tol`` (a running sum; the indicator is of the size of
the lower-order rules' errors, so where the signal is resolved it overstates
the cubic's error: the tolerance is conservative).
``tol = None`` (or 0) never stops on the tolerance, so ``max_points >= L``
(or None) observes every sample.  Each step observes exactly one new index,
so ``n_points == min(max_points, L)`` whenever the tolerance does not stop it.

**Value** (``rule``), over the observed pivots, each read once:

- ``"cubic"`` (default): the sum of ``Λ`` over the intervals, with the cubic
  through the interval's ends, its left and its right neighbour (at the ends
  of the trajectory the two nearest neighbours on the one side; the quadratic
  when only 3 pivots exist, the trapezoid with 2).  Exact against G for
  reward rates that are cubic polynomials of the index.
- any registered rule (``"trapezoid"``, the paper's estimate; ``"simpson"``; a
  rule of one's own, see :mod:`.rules`): ``rule.composite`` over the pivots,
  exactly what :func:`~mcquad.quadrature.fixed` gives on the same pivots.

Every reward is read through :func:`_values` (indices in, weighted rates
out), once per observed index.  Work memory is proportional to the budget,
not to L: the pivots as a linked list of slots (index, value, indicator) and
a heap of at most ``4 max_points + 8`` entries (stale ones dropped lazily); a
run costs ``O(n log n)``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import lazy
from .bisection import FULL
from .compiled import composite
from .kernels import batch_loop, batch_outputs, heap_pop, heap_push, jit
from .results import Batch, QuadResult
from .validate import finite_results, validate

CUBIC = -1
"""The value code of the neighbour cubics; a compiled rule's value code is its ``Rule.code``."""


@jit
def _values(r, idx, dt, gamma):
    """The weighted rates ``w_i r_i`` (float64) at the indices ``idx`` (int64 array): the one reward read."""
    out = np.empty(idx.shape[0], np.float64)
    for k in range(idx.shape[0]):
        i = idx[k]
        x = np.float64(r[i])
        out[k] = x if gamma == 1.0 else gamma ** (i * dt) * x
    return out


@jit
def _d2(a, b, c, ya, yb, yc):
    """Second divided difference of y over t = 0 (a), 1 (b), (c - a)/(b - a) (c outside [a, b])."""
    H = b - a
    t2 = (c - a) / H
    return ((yc - yb) / (t2 - 1.0) - (yb - ya)) / t2


@jit
def _cubic_share(a, b, c, d, ya, yb, yc, yd, dt, m):
    """Λ of the module docstring for [a, b] with m extra nodes (0: c, d unused; 1: c; 2: c and d)."""
    H = b - a
    T = H * dt * (ya + yb) / 2
    if m == 0 or H == 1:
        return T
    t2 = (c - a) / H
    f01 = yb - ya
    f12 = (yc - yb) / (t2 - 1.0)
    d2 = (f12 - f01) / t2
    corr = d2 * (1.0 / H - H) / 6.0
    if m == 2:
        t3 = (d - a) / H
        f23 = (yd - yc) / (t3 - t2)
        f123 = (f23 - f12) / (t3 - 1.0)
        d3 = (f123 - d2) / t3
        corr += d3 * (H * (t2 / 6.0 - 1.0 / 12.0) + (1.0 - 2.0 * t2) / (12.0 * H))
    return T + dt * corr


@jit
def _indicator(sa, last, ix, prv, nxt, yv, dt):
    """The error indicator (module docstring) of the interval from slot sa to the next pivot; 0 when H <= 1.

    Pivots live in slots (the order they were observed): index ``ix[s]``, value ``yv[s]``, neighbours
    ``prv[s]``/``nxt[s]`` (slots), so the work arrays are as long as the budget, not the trajectory.
    """
    sb = nxt[sa]
    a = ix[sa]
    b = ix[sb]
    if b - a <= 1:
        return 0.0
    ya = yv[sa]
    yb = yv[sb]
    T = (b - a) * dt * (ya + yb) / 2
    if a > 0 and b < last:
        sp = prv[sa]
        sq = nxt[sb]
        p = ix[sp]
        q = ix[sq]
        ql = _cubic_share(a, b, p, p, ya, yb, yv[sp], yv[sp], dt, 1)
        qr = _cubic_share(a, b, q, q, ya, yb, yv[sq], yv[sq], dt, 1)
        c4 = _cubic_share(a, b, p, q, ya, yb, yv[sp], yv[sq], dt, 2)
        e2 = (abs(ql - T) + abs(qr - T)) / 2
        e3 = (abs(c4 - ql) + abs(c4 - qr)) / 2
        return math.sqrt(e2 * e3)
    if a > 0:
        sp = prv[sa]
        return abs(_cubic_share(a, b, ix[sp], ix[sp], ya, yb, yv[sp], yv[sp], dt, 1) - T)
    if b < last:
        sq = nxt[sb]
        return abs(_cubic_share(a, b, ix[sq], ix[sq], ya, yb, yv[sq], yv[sq], dt, 1) - T)
    return 0.0


@jit
def _update(sa, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size):
    """Recompute the indicator of the interval starting at slot sa and push it.

    Heap entries are (indicator, left index, slot, version): ordered by the indicator, ties by the
    left index (leftmost first); an entry whose version is no longer the slot's is stale and skipped.
    """
    e = _indicator(sa, last, ix, prv, nxt, yv, dt)
    esum += e - err[sa]
    err[sa] = e
    ver[sa] += 1
    if ix[nxt[sa]] - ix[sa] >= 2:
        size = heap_push(he, hi, hj, hv, size, e, ix[sa], sa, float(ver[sa]))
    return esum, size


N, SIZE, PHASE = 0, 1, 2  # stt: points observed, heap entries, phase
STATE = 3
START, LOOP, DONE = 0, 1, 2


@jit
def machine(r, known, lazy, tol, max_points, dt, gamma, ix, prv, nxt, yv, err, ver, he, hi, hj, hv, stt, fst, req):
    """Advance the neighbour selection on one trajectory; returns the number of points asked (0: finished).

    ``max_points`` is >= 2 and is clipped here to L.  The pivots live in slots (the order they
    were observed: index ``ix``, neighbours ``prv``/``nxt``, weighted value ``yv``, indicator
    ``err`` and its version ``ver``), the heap in ``he``, ``hi``, ``hj``, ``hv``: the caller's
    arrays (:func:`_arrays`); ``stt`` (STATE,) int64 and ``fst`` (1,) float64 (the indicator sum)
    its counters, zero to start.  Against a reward source (``lazy``, ``known`` the rewards read)
    it peeks at the interval to split and asks its midpoint before it pops it, one point a call
    (:data:`.bisection.FULL` when the slots must grow).  When finished, ``stt[N]`` pivots are in the
    slots; :func:`_value` values them.
    """
    L = r.shape[0]
    m = min(max_points, L)
    last = L - 1
    if stt[PHASE] == START:
        if L == 1:
            if lazy and not known[0]:
                req[0] = 0
                return 1
            ix[0] = 0
            yv[0] = 0.0
            stt[N] = 1
            stt[PHASE] = DONE
            return 0
        n = 3 if (m >= 3 and L >= 3) else 2
        ix[0] = 0
        ix[1] = last
        if n == 3:
            ix[2] = last // 2
        if lazy:
            k = 0
            for q in range(n):
                if not known[ix[q]]:
                    req[k] = ix[q]
                    k += 1
            if k:
                return k
        err[:3] = 0.0  # entries are set when a slot is filled: nothing O(L) is touched
        ver[:3] = 0
        yv[:n] = _values(r, ix[:n], dt, gamma)
        if n == 3:  # slots 0, 2, 1 from left to right
            nxt[0], prv[2], nxt[2], prv[1] = 2, 0, 1, 2
        else:
            nxt[0], prv[1] = 1, 0
        size = 0
        esum = 0.0
        esum, size = _update(0, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        if n == 3:
            esum, size = _update(2, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        stt[N], stt[SIZE], fst[0] = n, size, esum
        stt[PHASE] = LOOP
    if stt[PHASE] == DONE:
        return 0
    n, size, esum = stt[N], stt[SIZE], fst[0]
    cap = he.shape[0]
    one = np.empty(1, np.int64)
    while n < m and not (tol > 0.0 and esum <= tol):
        while size > 0 and hv[0] != ver[hj[0]]:  # drop stale entries
            size = heap_pop(he, hi, hj, hv, size)
        if size == 0:
            break
        sa = hj[0]
        sb = nxt[sa]
        one[0] = (ix[sa] + ix[sb]) // 2
        if lazy:
            if n + 1 > ix.shape[0]:
                stt[N], stt[SIZE], fst[0] = n, size, esum
                return FULL
            if not known[one[0]]:
                stt[N], stt[SIZE], fst[0] = n, size, esum
                req[0] = one[0]
                return 1
        size = heap_pop(he, hi, hj, hv, size)
        sc = n
        ix[sc] = one[0]
        yv[sc] = _values(r, one, dt, gamma)[0]
        err[sc] = 0.0
        ver[sc] = 0
        n += 1
        nxt[sa] = sc
        prv[sc] = sa
        nxt[sc] = sb
        prv[sb] = sc
        if ix[sa] > 0:
            esum, size = _update(prv[sa], last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        esum, size = _update(sa, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        esum, size = _update(sc, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        if ix[sb] < last:
            esum, size = _update(sb, last, ix, prv, nxt, yv, dt, err, ver, esum, he, hi, hj, hv, size)
        if size + 4 > cap:  # compact: keep the live entries only (the pops do not depend on the layout)
            k2 = 0
            for k in range(size):
                if hv[k] == ver[hj[k]]:
                    he[k2], hi[k2], hj[k2], hv[k2] = he[k], hi[k], hj[k], hv[k]
                    k2 += 1
            size = 0
            for k in range(k2):
                size = heap_push(he, hi, hj, hv, size, he[k], hi[k], hj[k], hv[k])
    stt[N], stt[SIZE], fst[0] = n, size, esum
    stt[PHASE] = DONE
    return 0


@jit
def _arrays(m):
    """The slots (m pivots) and the heap (4 m + 8 entries) of :func:`machine`, and its counters."""
    cap = 4 * m + 8
    return (np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.float64),
            np.empty(m, np.float64), np.empty(m, np.int64), np.empty(cap, np.float64), np.empty(cap, np.int64),
            np.empty(cap, np.int64), np.empty(cap, np.float64), np.zeros(STATE, np.int64), np.zeros(1, np.float64))


@jit
def _value(r, dt, gamma, rule, ix, nxt, yv, n, record, piv):
    """The value of the n pivots in the slots: the neighbour cubics (``rule == CUBIC``) or a compiled
    rule over them (reading r there only); the sorted pivots into ``piv`` when ``record``."""
    if n == 1:
        if record:
            piv[0] = 0
        return 0.0
    p = np.empty(n, np.int64)  # pivots left to right, and their values
    y = np.empty(n, np.float64)
    s = 0
    for k in range(n):
        p[k] = ix[s]
        y[k] = yv[s]
        if k < n - 1:
            s = nxt[s]
    if record:
        piv[:n] = p
    if rule != CUBIC:
        return composite(rule, r, p, n, dt, gamma)
    total = 0.0
    for k in range(n - 1):
        a = p[k]
        b = p[k + 1]
        if n == 2:
            total += (b - a) * dt * (y[k] + y[k + 1]) / 2
            continue
        if n == 3:  # the quadratic through all three pivots
            j = 2 if k == 0 else 0
            total += _cubic_share(a, b, p[j], p[j], y[k], y[k + 1], y[j], y[j], dt, 1)
            continue
        if k == 0:
            jc, jd = 2, 3
        elif k == n - 2:
            jc, jd = k - 1, k - 2
        else:
            jc, jd = k - 1, k + 2
        total += _cubic_share(a, b, p[jc], p[jd], y[k], y[k + 1], y[jc], y[jd], dt, 2)
    return total


@jit
def _neighbour_core(r, tol, max_points, dt, gamma, rule, record, piv):
    """One trajectory of known rewards: (value, n_points); the sorted pivots into ``piv`` when ``record``.

    ``max_points`` is >= 2; ``piv`` holds >= min(max_points, L) entries.
    """
    ix, prv, nxt, yv, err, ver, he, hi, hj, hv, stt, fst = _arrays(min(max_points, r.shape[0]))
    machine(r, np.empty(1, np.bool_), False, tol, max_points, dt, gamma, ix, prv, nxt, yv, err, ver, he, hi, hj, hv,
            stt, fst, piv)
    n = stt[N]
    return _value(r, dt, gamma, rule, ix, nxt, yv, n, record, piv), n


@batch_loop
def _many(rewards, offsets, tol, max_points, dt, gamma, rule):
    S, values, counts = batch_outputs(offsets)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s], counts[s] = _neighbour_core(r, tol, max_points, dt, gamma, rule, False, dummy)
    return values, counts


class Walk(lazy.Walk):
    """Neighbour refinement on trajectory ``s`` of a reward source (:func:`.lazy.drive` advances it);
    ``code`` the value code, ``python_rule`` a rule without compiled kernels or None."""

    def __init__(self, s, L, tol, max_points, dt, gamma, code, python_rule):
        super().__init__(s)
        self.args = (tol, max_points, dt, gamma)
        self.code, self.python_rule = code, python_rule
        self.arrays = list(_arrays.py_func(min(max_points, int(L), 64)))
        self.req = np.empty(3, np.int64)

    def ask(self, r, known):
        tol, mp, dt, gamma = self.args
        while True:
            k = machine(r, known, True, tol, mp, dt, gamma, *self.arrays, self.req)
            if k != FULL:
                break
            m = 2 * self.arrays[0].shape[0]
            grown = list(_arrays.py_func(m))
            for old, new in zip(self.arrays[:6], grown[:6]):
                new[:old.shape[0]] = old
            for old, new in zip(self.arrays[6:10], grown[6:10]):
                new[:old.shape[0]] = old
            self.arrays = grown[:10] + self.arrays[10:]
        if k:
            return self.req[:k].copy()
        ix, nxt, yv, stt = self.arrays[0], self.arrays[2], self.arrays[3], self.arrays[10]
        n = int(stt[N])
        piv = np.empty(n, np.int64)
        self.value = float(_value(r, dt, gamma, self.code, ix, nxt, yv, n, True, piv))
        if self.python_rule is not None:
            self.value = _python_rule(self.python_rule, r, piv, n, dt, gamma)
        self.n_points = n
        return None


# -- public functions ---------------------------------------------------------------------------

def _checked(sampler, **args):
    """:func:`.validate.validate` of a neighbour call, with ``(code, Rule or None)``: the value code
    (:data:`CUBIC` for the cubics and for a rule without compiled kernels, valued afterwards) and the
    registered rule (None for the cubics)."""
    # min_points 2: the pivots do not depend on the rule, and a composite rule takes any n >= 2
    a = validate(**args, extra_rules=("cubic",), min_points=2, sampler=sampler)
    rule = None if a.rule == "cubic" else a.rule
    return a, (CUBIC if rule is None or rule.code is None else rule.code), rule


def _python_rule(rule, r, piv, n, dt, gamma) -> float:
    """The value of a rule without compiled kernels over the first n sorted pivots."""
    return float(rule.composite(r, piv[:n], n, dt, gamma))


@finite_results
def neighbour(rewards, *, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="cubic"):
    """Neighbour refinement of one trajectory (see the module docstring).

    rewards : (L,) reward rate at ``t_i = i*dt``; max_points : int point budget
    (>= 2; >= L means no limit) or None; tol : >= 0 target for the sum of the
    error indicators, in value units (reward x time), or None; at least one of
    the two is required.  rule : ``"cubic"`` or any registered rule (a name or a
    :class:`~mcquad.quadrature.Rule`), the value over the pivots (the pivots do not
    depend on it).
    Returns a :class:`~mcquad.quadrature.QuadResult` (``n_points == len(pivots)``).
    """
    a, code, rule_ = _checked("neighbour", rewards=rewards, tol=tol, max_points=max_points, dt=dt, gamma=gamma,
                              rule=rule)
    L = a.rewards.shape[0]
    mp = L if a.max_points is None else min(a.max_points, L)
    piv = np.empty(mp, np.int64)
    value, n = _neighbour_core(a.rewards, a.tol, mp, a.dt, a.gamma, code, True, piv)
    if rule_ is not None and rule_.code is None:
        value = _python_rule(rule_, a.rewards, piv, n, a.dt, a.gamma)
    return QuadResult(float(value), int(n), piv[:n].copy())


@finite_results
def neighbour_many(trajectories, *, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="cubic",
                   parallel=False):
    """Neighbour refinement of S trajectories: ``(values (S,) float64, n_points (S,) int64)``.

    trajectories : a TrajectorySet, a sequence of 1-D reward arrays, or an (S, L)
    array; ``max_points`` is per trajectory.  Equal to :func:`neighbour` one
    trajectory at a time (bitwise), whether ``parallel`` or not.
    """
    a, code, rule_ = _checked("neighbour_many", trajectories=trajectories, tol=tol, max_points=max_points, dt=dt,
                              gamma=gamma, rule=rule, parallel=parallel)
    tol, mp = a.tol, np.iinfo(np.int64).max if a.max_points is None else a.max_points
    python_rule = None if rule_ is None or rule_.code is not None else rule_
    if a.source is not None:
        obs = lazy.observed(a)
        walks = [Walk(s, L, tol, mp, a.dt, a.gamma, code, python_rule) for s, L in enumerate(obs.lengths)]
        return Batch(*lazy.results(lazy.drive(obs, walks), (len(obs),)))
    rg = a.ragged
    if python_rule is not None:
        return Batch(*_python_many(rg.rewards, rg.offsets, tol, mp, a.dt, a.gamma, python_rule))
    return Batch(*_many(rg.rewards, rg.offsets, tol, mp, a.dt, a.gamma, code, parallel=a.parallel))


def _python_many(rewards, offsets, tol, mp, dt, gamma, rule):
    """:func:`neighbour_many` under a rule without compiled kernels: the compiled selection, then
    ``rule.composite`` over each trajectory's pivots."""
    S = offsets.shape[0] - 1
    values, counts = np.empty(S, np.float64), np.empty(S, np.int64)
    for s in range(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        piv = np.empty(min(mp, r.shape[0]), np.int64)
        _, counts[s] = _neighbour_core(r, tol, mp, dt, gamma, CUBIC, True, piv)
        values[s] = _python_rule(rule, r, piv, counts[s], dt, gamma)
    return values, counts
