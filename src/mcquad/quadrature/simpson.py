"""The Simpson rule: Numba kernels for Uniform(h) and Adaptive(tol), registered as ``"simpson"``.

Integrand ``w_i r_i`` with ``w_i = gamma**(i*dt)`` on index intervals, as in
:mod:`.trapezoid`.  The three-point rule on indices ``a < m < b`` (gaps
``h0 = m - a``, ``h1 = b - m``, not necessarily equal) integrates the parabola
through the three points over ``[a, b]``::

    S(a, m, b) = (h0 + h1) dt / 6 * ((2 - h1/h0) x_a + (h0 + h1)^2/(h0 h1) x_m + (2 - h0/h1) x_b)

which is ``2h dt/6 (x_a + 4 x_m + x_b)`` when ``h0 == h1 == h``.

**Composite Simpson on pivots** ``p_0 < ... < p_n`` (:func:`_composite`), used by
``uniform`` and by the fixed schedules: pairs of intervals ``(p_0, p_1, p_2)``,
``(p_2, p_3, p_4)``, ... get ``S``; with an odd number ``n`` of intervals the last
one gets Cartwright's correction (the parabola through the last three pivots
integrated over the last interval only, as ``scipy.integrate.simpson`` does), so
the order stays four; ``n == 1`` is the trapezoid.  One exception makes every
method agree with the ground truth G where it has seen every sample: a pair
spanning two unit intervals (``p_2 - p_0 == 2``) and a last odd interval of
length 1 are integrated by the trapezoid, exactly as G does.  Hence
``uniform(r, 1, rule="simpson")`` equals G up to rounding (summation order), and
for ``h >= 2`` the value is ``scipy.integrate.simpson`` on the pivots unless the
last interval has length 1.  Pivots (cost) are those of the trapezoid's Uniform(h).

**Adaptive Simpson** on ``[i, j]`` (``m = j - i``), starting from ``[0, L-1]`` with tol:

- ``m <= 4``: observe every index in ``[i, j]`` and return the trapezoid over them,
  the interval's exact share of G (too short for two Simpson halves);
- else ``c = (i+j)//2``, ``c1 = (i+c)//2``, ``c2 = (c+j)//2``;
  ``S1 = S(i, c, j)``, ``S2 = S(i, c1, c) + S(c, c2, j)``;
- split (each half with tol/2, as the trapezoid does) when ``|S2 - S1| > 15 tol``
  or ``tol == 0``.  The 15: for a smooth integrand and equal halves
  ``I - S2 ≈ (S2 - S1)/15`` (S has error ∝ h^5 per panel, the halves 2^4 = 16
  times smaller), so the test asks that S2's estimated error be at most tol;
- else accept: ``accept="fine"`` (default) returns S2, ``"coarse"`` S1 and
  ``"richardson"`` ``S2 + (S2 - S1)/15`` (Boole-like, order six on equal halves).
  All three charge c1, c, c2.

``tol = 0`` observes every point and equals G up to rounding.  Every index a
test looks at is a pivot; halves reuse their parent's quarter points.

What Simpson converges to: the integral of the underlying smooth rate, not G.
G, the trapezoid over every sample, differs from that integral by about
``(dt^2 / 12) (f'(T) - f'(0))`` (Euler-Maclaurin), so errors measured against G
level off at that size once Simpson's own error is smaller (on the 50,000-sample
smooth signals of benchmarks/quadrature_extra.py, |G - I| ~ 2e-4 for |G| ~ 5e4,
and uniform Simpson reaches it at ~2,000 points).
"""

from __future__ import annotations

import numba
import numpy as np

from .rules import Rule, register_rule

_jit = numba.njit(cache=True, nogil=True)

# Bisection depth is at most ceil(log2(L)) <= 63: one stack entry per level plus one.
_STACK = 130

# The helpers below repeat the trapezoid's on purpose (its private names may change):
# the same expressions keep the two rules' weights and sum trees identical.


def use_parallel(parallel) -> bool:
    """The batch kernels run serially unless asked (as mcquad.quadrature.core does: on a shared
    machine a parallel loop with descheduled threads is far slower than serial)."""
    return bool(parallel) and numba.get_num_threads() > 1


@_jit
def _wr(r, i, dt, gamma):
    """w_i * r_i in float64 (gamma == 1 skips pow: 1.0 * x == x exactly)."""
    x = np.float64(r[i])
    if gamma == 1.0:
        return x
    return gamma ** (i * dt) * x


@_jit
def _uniform_count(L, h):
    """len(pivots) of Uniform(h): the multiples of h below L, plus L-1 when it is not one."""
    n = (L - 1) // h + 1
    if (L - 1) % h != 0:
        n += 1
    return n


@_jit
def _push_value(vs, vd, nv, v, d):
    """Push a finished node value at depth d; fold adjacent equal-depth siblings (the recursion's sum tree)."""
    vs[nv] = v
    vd[nv] = d
    nv += 1
    while nv >= 2 and vd[nv - 1] == vd[nv - 2]:
        vs[nv - 2] = vs[nv - 2] + vs[nv - 1]
        vd[nv - 2] -= 1
        nv -= 1
    return nv

ACCEPT_MODES = ("fine", "coarse", "richardson")
_MODE = {m: k for k, m in enumerate(ACCEPT_MODES)}


@_jit
def _simp(xa, xm, xb, h0, h1, dt):
    """Three-point Simpson over index gaps h0, h1 (ints) of already weighted values."""
    H = h0 + h1
    return H * dt / 6 * ((2 - h1 / h0) * xa + (H * H) / (h0 * h1) * xm + (2 - h0 / h1) * xb)


@_jit
def _last_interval(xa, xm, xb, h0, h1, dt):
    """Cartwright: the parabola through (a, m, b) integrated over [m, b] only (h1 = b - m)."""
    alpha = (2 * h1 * h1 + 3 * h0 * h1) / (6 * (h1 + h0))
    beta = (h1 * h1 + 3 * h0 * h1) / (6 * h0)
    eta = (h1 * h1 * h1) / (6 * h0 * (h0 + h1))
    return dt * (alpha * xb + beta * xm - eta * xa)


@_jit
def _fine(r, i, j, dt, gamma):
    """Trapezoid over every sample of [i, j], left to right: the interval's share of G."""
    s = 0.0
    xa = _wr(r, i, dt, gamma)
    for k in range(i + 1, j + 1):
        xb = _wr(r, k, dt, gamma)
        s += dt * (xa + xb) / 2
        xa = xb
    return s


@_jit
def _pair(r, a, m, b, dt, gamma):
    if b - a == 2:
        return _fine(r, a, b, dt, gamma)
    return _simp(_wr(r, a, dt, gamma), _wr(r, m, dt, gamma), _wr(r, b, dt, gamma), m - a, b - m, dt)


@_jit
def _composite(r, piv, n, dt, gamma):
    """Composite Simpson over the first ``n`` entries of ``piv`` (sorted indices); see the module doc."""
    if n < 2:
        return 0.0
    if n == 2:
        return (piv[1] - piv[0]) * dt * (_wr(r, piv[0], dt, gamma) + _wr(r, piv[1], dt, gamma)) / 2
    s = 0.0
    k = 0
    while k + 2 <= n - 1:
        s += _pair(r, piv[k], piv[k + 1], piv[k + 2], dt, gamma)
        k += 2
    if k < n - 1:  # odd number of intervals: the last one alone
        a, m, b = piv[n - 3], piv[n - 2], piv[n - 1]
        if b - m == 1:
            s += _fine(r, m, b, dt, gamma)
        else:
            s += _last_interval(_wr(r, a, dt, gamma), _wr(r, m, dt, gamma), _wr(r, b, dt, gamma),
                                m - a, b - m, dt)
    return s


@_jit
def _uniform_pivots(L, h):
    n = _uniform_count(L, h)
    piv = np.empty(n, np.int64)
    for k in range(n):
        piv[k] = min(k * h, L - 1)
    return piv


@_jit
def _uniform_core(r, h, dt, gamma):
    piv = _uniform_pivots(r.shape[0], h)
    return _composite(r, piv, piv.shape[0], dt, gamma)


@_jit
def _adaptive_core(r, tol, dt, gamma, mode, record, piv):
    """Adaptive Simpson on one trajectory: (value, n_points); pivots into ``piv`` when ``record``.

    Explicit stack, depth first and left first, so leaves come out left to
    right and each leaf emits its new indices in increasing order after the
    initial 0 (sorted, unique).  ``mode``: 0 fine, 1 coarse, 2 richardson.
    """
    L = r.shape[0]
    if record:
        piv[0] = 0
    if L == 1:
        return 0.0, 1
    si = np.empty(_STACK, np.int64)
    sj = np.empty(_STACK, np.int64)
    st = np.empty(_STACK, np.float64)
    sd = np.empty(_STACK, np.int64)
    vs = np.empty(_STACK, np.float64)
    vd = np.empty(_STACK, np.int64)
    nv = 0
    n = 1
    si[0] = 0
    sj[0] = L - 1
    st[0] = tol
    sd[0] = 0
    top = 1
    while top > 0:
        top -= 1
        i = si[top]
        j = sj[top]
        t = st[top]
        d = sd[top]
        if j - i <= 4:
            v = _fine(r, i, j, dt, gamma)
            if record:
                for k in range(i + 1, j + 1):
                    piv[n + k - i - 1] = k
            n += j - i
        else:
            c = (i + j) // 2
            c1 = (i + c) // 2
            c2 = (c + j) // 2
            xi = _wr(r, i, dt, gamma)
            xc = _wr(r, c, dt, gamma)
            xj = _wr(r, j, dt, gamma)
            x1 = _wr(r, c1, dt, gamma)
            x2 = _wr(r, c2, dt, gamma)
            s1 = _simp(xi, xc, xj, c - i, j - c, dt)
            s2 = _simp(xi, x1, xc, c1 - i, c - c1, dt) + _simp(xc, x2, xj, c2 - c, j - c2, dt)
            if abs(s2 - s1) > 15.0 * t or t == 0.0:
                si[top] = c
                sj[top] = j
                st[top] = t / 2
                sd[top] = d + 1
                si[top + 1] = i
                sj[top + 1] = c
                st[top + 1] = t / 2
                sd[top + 1] = d + 1
                top += 2
                continue
            if mode == 0:
                v = s2
            elif mode == 1:
                v = s1
            else:
                v = s2 + (s2 - s1) / 15.0
            if record:
                piv[n] = c1
                piv[n + 1] = c
                piv[n + 2] = c2
                piv[n + 3] = j
            n += 4
        nv = _push_value(vs, vd, nv, v, d)
    return vs[0], n


@_jit
def _split(r, i, j, t, dt, gamma):
    """The adaptive kernel's test on [i, j] (j - i > 4) at tolerance t, with its expressions."""
    c = (i + j) // 2
    c1 = (i + c) // 2
    c2 = (c + j) // 2
    xi = _wr(r, i, dt, gamma)
    xc = _wr(r, c, dt, gamma)
    xj = _wr(r, j, dt, gamma)
    x1 = _wr(r, c1, dt, gamma)
    x2 = _wr(r, c2, dt, gamma)
    s1 = _simp(xi, xc, xj, c - i, j - c, dt)
    s2 = _simp(xi, x1, xc, c1 - i, c - c1, dt) + _simp(xc, x2, xj, c2 - c, j - c2, dt)
    return abs(s2 - s1) > 15.0 * t or t == 0.0


def _points(i, j):
    if j - i <= 4:
        return None
    c = (i + j) // 2
    return [(i + c) // 2, c, (c + j) // 2]


@_jit
def _uniform_many_serial(rewards, offsets, h, dt, gamma):
    S = offsets.shape[0] - 1
    values = np.empty(S, np.float64)
    counts = np.empty(S, np.int64)
    for s in range(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s] = _uniform_core(r, h, dt, gamma)
        counts[s] = _uniform_count(r.shape[0], h)
    return values, counts


@numba.njit(cache=True, nogil=True, parallel=True)
def _uniform_many_parallel(rewards, offsets, h, dt, gamma):
    S = offsets.shape[0] - 1
    values = np.empty(S, np.float64)
    counts = np.empty(S, np.int64)
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s] = _uniform_core(r, h, dt, gamma)
        counts[s] = _uniform_count(r.shape[0], h)
    return values, counts


@_jit
def _adaptive_many_serial(rewards, offsets, tols, dt, gamma, mode):
    S = offsets.shape[0] - 1
    T = tols.shape[0]
    values = np.empty((T, S), np.float64)
    counts = np.empty((T, S), np.int64)
    dummy = np.empty(1, np.int64)
    for s in range(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        for k in range(T):
            values[k, s], counts[k, s] = _adaptive_core(r, tols[k], dt, gamma, mode, False, dummy)
    return values, counts


@numba.njit(cache=True, nogil=True, parallel=True)
def _adaptive_many_parallel(rewards, offsets, tols, dt, gamma, mode):
    S = offsets.shape[0] - 1
    T = tols.shape[0]
    values = np.empty((T, S), np.float64)
    counts = np.empty((T, S), np.int64)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        for k in range(T):
            values[k, s], counts[k, s] = _adaptive_core(r, tols[k], dt, gamma, mode, False, dummy)
    return values, counts


# -- the Rule's Python-level kernels (arguments already validated) -------------------------------

def uniform(r, h, dt, gamma):
    pivots = _uniform_pivots(r.shape[0], h)
    return float(_composite(r, pivots, pivots.shape[0], dt, gamma)), pivots


def uniform_many(rewards, offsets, h, dt, gamma, parallel):
    kernel = _uniform_many_parallel if parallel else _uniform_many_serial
    return kernel(rewards, offsets, h, dt, gamma)


def adaptive(r, tol, dt, gamma, accept):
    L = r.shape[0]
    piv = np.empty(L, np.int64)
    value, n = _adaptive_core(r, tol, dt, gamma, _MODE[accept], True, piv)
    return float(value), (piv[:n].copy() if 2 * n < L else piv[:n])


def adaptive_many(rewards, offsets, tols, dt, gamma, accept, parallel):
    kernel = _adaptive_many_parallel if parallel else _adaptive_many_serial
    return kernel(rewards, offsets, tols, dt, gamma, _MODE[accept])


SIMPSON = register_rule(Rule(
    name="simpson",
    uniform=uniform,
    uniform_many=uniform_many,
    adaptive=adaptive,
    adaptive_many=adaptive_many,
    accept_modes=ACCEPT_MODES,
    split=_split,
    points=_points,
    description="composite Simpson (Cartwright's last interval); adaptive bisection with |S2 - S1| > 15 tol",
))
