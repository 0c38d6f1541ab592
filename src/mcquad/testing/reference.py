"""Slow, obvious pure-Python references of every sampler in :mod:`mcquad.quadrature`.

One trajectory at a time, indexing the NumPy array, recursion where the
algorithm is recursive (Algorithm 1 as printed), a ``heapq`` for global
adaptive.  Every expression is written in the same order as in the compiled
kernels, so the results are expected to be bitwise equal, not just close.
``float(r[i])`` matters: under NumPy 2 a float32 scalar times a Python float
stays float32, and the library computes in float64.

Shared by the test suite and the benchmarks (and usable to check a rule of
one's own); it imports nothing of mcquad.
"""

from __future__ import annotations

import functools
import heapq
import math
import operator

import numpy as np

LENGTHS = (1, 2, 3, 4, 5, 6, 7, 9, 17, 100, 1000)
"""Trajectory lengths the references are checked on: every short case, then a few long ones."""
SETTINGS = [(1.0, 1.0), (0.01, 1.0), (3.0, 0.999), (1.0, 0.9)]
"""(dt, gamma) pairs the references are checked on."""


def check_pivots(res, L):
    """Assert that a QuadResult's pivots are sorted unique int64 indices with both ends, and its
    cost their count."""
    p = res.pivots
    assert p.dtype == np.int64
    assert res.n_points == len(p) <= L
    assert p[0] == 0 and p[-1] == L - 1
    assert np.all(np.diff(p) > 0)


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


# -- Simpson, global adaptive, causal -------------------------------------------------------------

def wr(r, i, dt, gamma):
    """w_i r_i in float64."""
    return gamma ** (i * dt) * float(r[i])


def simp(xa, xm, xb, h0, h1, dt):
    H = h0 + h1
    return H * dt / 6 * ((2 - h1 / h0) * xa + (H * H) / (h0 * h1) * xm + (2 - h0 / h1) * xb)


def exact_trapezoid(r, i, j, dt, gamma):
    """The trapezoid over every sample of [i, j]: the interval's share of G."""
    s = 0.0
    for k in range(i, j):
        s += dt * (wr(r, k, dt, gamma) + wr(r, k + 1, dt, gamma)) / 2
    return s


def composite_simpson(r, piv, dt, gamma):
    """Simpson pairs, Cartwright's last interval when odd; fully observed stretches by the trapezoid."""
    n = len(piv)
    if n < 2:
        return 0.0
    if n == 2:
        return Q(r, piv[0], piv[1], dt, gamma)
    s = 0.0
    k = 0
    while k + 2 <= n - 1:
        a, m, b = piv[k:k + 3]
        if b - a == 2:
            s += exact_trapezoid(r, a, b, dt, gamma)
        else:
            s += simp(wr(r, a, dt, gamma), wr(r, m, dt, gamma), wr(r, b, dt, gamma), m - a, b - m, dt)
        k += 2
    if k < n - 1:
        a, m, b = piv[n - 3:]
        if b - m == 1:
            s += exact_trapezoid(r, m, b, dt, gamma)
        else:
            h0, h1 = m - a, b - m
            alpha = (2 * h1 * h1 + 3 * h0 * h1) / (6 * (h1 + h0))
            beta = (h1 * h1 + 3 * h0 * h1) / (6 * h0)
            eta = (h1 * h1 * h1) / (6 * h0 * (h0 + h1))
            s += dt * (alpha * wr(r, b, dt, gamma) + beta * wr(r, m, dt, gamma) - eta * wr(r, a, dt, gamma))
    return s


def adaptive_simpson(r, tol, dt=1.0, gamma=1.0, accept="fine"):
    L = len(r)
    seen = {0, L - 1}

    def rec(i, j, t):
        if j - i <= 4:
            seen.update(range(i, j + 1))
            return exact_trapezoid(r, i, j, dt, gamma)
        c = (i + j) // 2
        c1, c2 = (i + c) // 2, (c + j) // 2
        seen.update((c1, c, c2))
        xi, xc, xj = wr(r, i, dt, gamma), wr(r, c, dt, gamma), wr(r, j, dt, gamma)
        s1 = simp(xi, xc, xj, c - i, j - c, dt)
        s2 = simp(xi, wr(r, c1, dt, gamma), xc, c1 - i, c - c1, dt) + simp(xc, wr(r, c2, dt, gamma), xj,
                                                                           c2 - c, j - c2, dt)
        if abs(s2 - s1) > 15.0 * t or t == 0.0:
            return rec(i, c, t / 2) + rec(c, j, t / 2)
        return {"fine": s2, "coarse": s1, "richardson": s2 + (s2 - s1) / 15.0}[accept]

    if L == 1:
        return 0.0, [0]
    return rec(0, L - 1, tol), sorted(seen)


def global_ref(r, tol, max_points, dt=1.0, gamma=1.0, rule="trapezoid"):
    """QAG over indices with heapq: (value, sorted pivots).  tol None/0: no tolerance stop."""
    simpson = rule == "simpson"
    L = len(r)
    if L == 1:
        return 0.0, [0]
    last = L - 1
    budget = L if max_points is None else min(max_points, L)
    tol = 0.0 if tol is None else tol
    seen = {0, last}
    if simpson and last >= 2:
        seen.add(last // 2)

    def cost(m):
        if simpson:
            return 0 if m <= 2 else (1 if m == 3 else 2)
        return 0 if m <= 1 else 1

    def coarse(i, j):
        if simpson and j - i >= 2:
            c = (i + j) // 2
            return simp(wr(r, i, dt, gamma), wr(r, c, dt, gamma), wr(r, j, dt, gamma), c - i, j - c, dt)
        return Q(r, i, j, dt, gamma)

    def evaluate_node(i, j):
        """(value, error, exact); observes the node's new points."""
        m = j - i
        c = (i + j) // 2
        if simpson:
            if m <= 4:
                seen.update(range(i, j + 1))
                return exact_trapezoid(r, i, j, dt, gamma), 0.0, True
            c1, c2 = (i + c) // 2, (c + j) // 2
            seen.update((c1, c2))
            xi, xc, xj = wr(r, i, dt, gamma), wr(r, c, dt, gamma), wr(r, j, dt, gamma)
            s1 = simp(xi, xc, xj, c - i, j - c, dt)
            s2 = simp(xi, wr(r, c1, dt, gamma), xc, c1 - i, c - c1, dt) + simp(xc, wr(r, c2, dt, gamma), xj,
                                                                               c2 - c, j - c2, dt)
            return s2, abs(s2 - s1) / 15.0, False
        if m <= 1:
            return Q(r, i, j, dt, gamma), 0.0, True
        seen.add(c)
        xi, xc, xj = wr(r, i, dt, gamma), wr(r, c, dt, gamma), wr(r, j, dt, gamma)
        f = (c - i) * dt * (xi + xc) / 2 + (j - c) * dt * (xc + xj) / 2
        if m == 2:
            return f, 0.0, True
        return f, abs((j - i) * dt * (xi + xj) / 2 - f), False

    leaves = []
    heap = []
    esum = 0.0

    def place(i, j):
        """[i, j] evaluated when its points fit what is left of the budget, else its coarse value."""
        nonlocal esum
        if cost(j - i) > budget - len(seen):
            return leaves.append((i, coarse(i, j)))
        v, e, exact = evaluate_node(i, j)
        if exact:
            return leaves.append((i, v))
        heapq.heappush(heap, (-e, i, j, v))
        esum += e

    place(0, last)
    while heap and len(seen) < budget and not (tol > 0 and esum <= tol):
        e, i, j, _ = heapq.heappop(heap)
        esum -= -e
        c = (i + j) // 2
        full_split = cost(c - i) + cost(j - c) <= budget - len(seen)
        place(i, c)
        place(c, j)
        if not full_split:
            break
    ordered = sorted(leaves + [(i, v) for _, i, _, v in heap])  # left to right
    return functools.reduce(operator.add, [v for _, v in ordered], 0.0), sorted(seen)


def divided(ts, ys, dt):
    """p! times the p-th divided difference of the points (ts[k] * dt, ys[k]), by its recursive definition."""
    tt = [t * dt for t in ts]

    def dd(a, b):  # f[t_a, ..., t_b]
        if a == b:
            return ys[a]
        return (dd(a + 1, b) - dd(a, b - 1)) / (tt[b] - tt[a])

    return float(math.factorial(len(ts) - 1)) * dd(0, len(ts) - 1)


def causal_ref(r, tol, dt=1.0, gamma=1.0, rule="trapezoid", min_step=1, order=None):
    """Reads r only through wr at the observed indices; returns (value, pivots).

    A step whose error estimate, from the divided difference through its end, exceeds twice its
    share of tol is refined: its end is kept for later and the step is halved.  ``order``, a list,
    receives the indices in the order they are read."""
    simpson = rule == "simpson"
    L = len(r)
    order = [] if order is None else order
    order.append(0)
    piv, ys = [0], [wr(r, 0, dt, gamma)]
    if L == 1:
        return 0.0, piv
    p, C, period = (4, 180.0, 2) if simpson else (2, 12.0, 1)
    T = (L - 1) * dt
    step, hf, ramp = min_step, float(min_step), True
    ahead = []  # (index, weighted value) read but not yet reached, nearest last
    while piv[-1] < L - 1:
        t = piv[-1]
        nxt = min(t + step, L - 1)
        if ahead and ahead[-1][0] <= nxt:
            nxt, y = ahead.pop()
        else:
            y = wr(r, nxt, dt, gamma)
            order.append(nxt)
        piv.append(nxt)
        ys.append(y)
        k = len(piv) - 1
        if k >= p:
            TD = T * abs(divided(piv[-p - 1:], ys[-p - 1:], dt))
            gap = nxt - t
            if (tol > 0 and gap >= 2 and gap > min_step and (period == 1 or nxt == L - 1)
                    and TD * (gap * dt) ** p / C > 2.0 * tol):
                ahead.append((piv.pop(), ys.pop()))
                step = max(gap // 2, min_step)
                hf, ramp = float(step), False
                continue
            if k % period:
                continue
            if tol == 0:
                hf, ramp, step = float(min_step), False, min_step
                continue
            grow = 4.0 if ramp else 1.1
            want = hf * grow if TD == 0.0 else 0.9 * (C * tol / TD) ** (1.0 / p) / dt
            if TD != 0.0 and want <= hf * grow:
                ramp = False
            hf = max(min(max(want, hf * 0.9), hf * grow), float(min_step))
            step = math.floor(hf)
    if simpson:
        return composite_simpson(r, piv, dt, gamma), piv
    s = 0.0
    for a, b, ya, yb in zip(piv[:-1], piv[1:], ys[:-1], ys[1:]):
        s += (b - a) * dt * (ya + yb) / 2
    return s, piv


# -- neighbour refinement ------------------------------------------------------------------------

# -- the slow reference --------------------------------------------------------------------------

def _lam(a, b, nodes, y, dt):
    """Λ of the module docstring: the trapezoid sum at unit spacing of the polynomial through
    (a, b, *nodes) over [a, b] (nodes: 0, 1 or 2 extra indices)."""
    H = b - a
    T = H * dt * (y[a] + y[b]) / 2
    if not nodes or H == 1:
        return T
    c = nodes[0]
    t2 = (c - a) / H
    f01 = y[b] - y[a]
    f12 = (y[c] - y[b]) / (t2 - 1.0)
    d2 = (f12 - f01) / t2
    corr = d2 * (1.0 / H - H) / 6.0
    if len(nodes) == 2:
        d = nodes[1]
        t3 = (d - a) / H
        f23 = (y[d] - y[c]) / (t3 - t2)
        f123 = (f23 - f12) / (t3 - 1.0)
        d3 = (f123 - d2) / t3
        corr += d3 * (H * (t2 / 6.0 - 1.0 / 12.0) + (1.0 - 2.0 * t2) / (12.0 * H))
    return T + dt * corr


def _indicator(P, k, y, dt):
    a, b = P[k], P[k + 1]
    if b - a <= 1:
        return 0.0
    T = (b - a) * dt * (y[a] + y[b]) / 2
    left, right = k > 0, k + 2 < len(P)
    if left and right:
        p, r = P[k - 1], P[k + 2]
        ql, qr, c4 = _lam(a, b, [p], y, dt), _lam(a, b, [r], y, dt), _lam(a, b, [p, r], y, dt)
        return math.sqrt((abs(ql - T) + abs(qr - T)) / 2 * ((abs(c4 - ql) + abs(c4 - qr)) / 2))
    if left:
        return abs(_lam(a, b, [P[k - 1]], y, dt) - T)
    if right:
        return abs(_lam(a, b, [P[k + 2]], y, dt) - T)
    return 0.0


def neighbour_ref(r, max_points=None, tol=None, dt=1.0, gamma=1.0, rule="cubic"):
    """(value, pivots) of neighbour refinement (:mod:`mcquad.quadrature.neighbour`'s docstring), O(n^2):
    every indicator recomputed at every step, reading r only at the pivots."""
    L = len(r)
    y = {}

    def observe(i):
        x = float(r[i])
        y[i] = x if gamma == 1.0 else gamma ** (i * dt) * x

    observe(0)
    if L == 1:
        return 0.0, [0]
    mp = L if max_points is None else min(max_points, L)
    P = [0, L - 1] if mp < 3 or L < 3 else [0, (L - 1) // 2, L - 1]
    for i in P[1:]:
        observe(i)
    tol = tol or 0.0
    while len(P) < mp:
        errs = [_indicator(P, k, y, dt) for k in range(len(P) - 1)]
        if tol > 0 and sum(errs) <= tol:
            break
        cand = [k for k in range(len(P) - 1) if P[k + 1] - P[k] >= 2]
        if not cand:
            break
        k = max(cand, key=lambda k: (errs[k], -P[k]))  # largest; ties: leftmost
        c = (P[k] + P[k + 1]) // 2
        observe(c)
        P.insert(k + 1, c)
    n = len(P)
    if rule == "simpson":
        return composite_simpson(_dense(y, L), P, dt, 1.0), P  # y is already weighted
    s = 0.0
    for k in range(n - 1):
        a, b = P[k], P[k + 1]
        if rule == "trapezoid" or n == 2:
            s += (b - a) * dt * (y[a] + y[b]) / 2
        elif n == 3:
            s += _lam(a, b, [P[2] if k == 0 else P[0]], y, dt)
        elif k == 0:
            s += _lam(a, b, [P[2], P[3]], y, dt)
        elif k == n - 2:
            s += _lam(a, b, [P[k - 1], P[k - 2]], y, dt)
        else:
            s += _lam(a, b, [P[k - 1], P[k + 2]], y, dt)
    return s, P


def _dense(y, L):
    """The observed weighted values at their indices, 0 elsewhere (never read by Simpson)."""
    out = np.zeros(L)
    for i, v in y.items():
        out[i] = v
    return out


# -- signals for benchmarks -------------------------------------------------------------------------

def smooth_rewards(rng, S, L):
    """Smooth, MuJoCo-like reward rates: a level plus a few random slow oscillations, float32."""
    t = np.arange(L) / L
    k = 6
    amp = rng.normal(size=(S, k)) / np.arange(1, k + 1)
    freq = rng.uniform(1, 40, size=(S, k))
    phase = rng.uniform(0, 2 * np.pi, size=(S, k))
    out = np.ones((S, L), dtype=np.float32)
    for m in range(k):
        wave = amp[:, m:m + 1] * np.sin(2 * np.pi * freq[:, m:m + 1] * t + phase[:, m:m + 1])
        out += wave.astype(np.float32)
    return out


def plain_returns(env, policy, seeds, gamma: float = 1.0):
    """What a user writes: ``reset(seed=s)``, step until terminated or truncated, ``total += gamma**k * r``.

    ``env`` a Gymnasium ``Env``; ``policy(obs) -> action`` for one observation. Returns
    ``(returns (len(seeds),), steps)``, ``steps`` the env steps taken in all. The reference that
    ``mcquad.evaluate``'s returns are checked and timed against.
    """
    out, steps = [], 0
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        total, w, done = 0.0, 1.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += w * float(r)
            w *= gamma
            steps += 1
            done = term or trunc
        out.append(total)
    return np.array(out), steps
