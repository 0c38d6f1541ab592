"""The Simpson rule: Numba kernels for Uniform(h) and Adaptive(tol), registered as ``"simpson"``.

Integrand ``w_i r_i`` with ``w_i = gamma**(i*dt)`` on index intervals, as in
:mod:`.trapezoid`.  The three-point rule on indices ``a < m < b`` (gaps
``h0 = m - a``, ``h1 = b - m``, not necessarily equal) integrates the parabola
through the three points over ``[a, b]``::

    S(a, m, b) = (h0 + h1) dt / 6 * ((2 - h1/h0) x_a + (h0 + h1)^2/(h0 h1) x_m + (2 - h0/h1) x_b)

which is ``2h dt/6 (x_a + 4 x_m + x_b)`` when ``h0 == h1 == h``.

**Composite Simpson on pivots** ``p_0 < ... < p_n`` (:func:`composite`), used by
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
level off at that size once Simpson's own error is smaller (measured in
benchmarks/README.md).
"""

from __future__ import annotations

from .kernels import exact_trapezoid, jit, uniform_pivots, wr

ACCEPT_MODES = ("fine", "coarse", "richardson")


@jit
def simp(xa, xm, xb, h0, h1, dt):
    """Three-point Simpson over index gaps h0, h1 (ints) of already weighted values."""
    H = h0 + h1
    return H * dt / 6 * ((2 - h1 / h0) * xa + (H * H) / (h0 * h1) * xm + (2 - h0 / h1) * xb)


@jit
def _last_interval(xa, xm, xb, h0, h1, dt):
    """Cartwright: the parabola through (a, m, b) integrated over [m, b] only (h1 = b - m)."""
    alpha = (2 * h1 * h1 + 3 * h0 * h1) / (6 * (h1 + h0))
    beta = (h1 * h1 + 3 * h0 * h1) / (6 * h0)
    eta = (h1 * h1 * h1) / (6 * h0 * (h0 + h1))
    return dt * (alpha * xb + beta * xm - eta * xa)


@jit
def _pair(r, a, m, b, dt, gamma):
    if b - a == 2:
        return exact_trapezoid(r, a, b, dt, gamma)
    return simp(wr(r, a, dt, gamma), wr(r, m, dt, gamma), wr(r, b, dt, gamma), m - a, b - m, dt)


@jit
def composite(r, piv, n, dt, gamma):
    """Composite Simpson over the first ``n`` entries of ``piv`` (sorted indices); see the module doc."""
    if n < 2:
        return 0.0
    if n == 2:
        return (piv[1] - piv[0]) * dt * (wr(r, piv[0], dt, gamma) + wr(r, piv[1], dt, gamma)) / 2
    s = 0.0
    k = 0
    while k + 2 <= n - 1:
        s += _pair(r, piv[k], piv[k + 1], piv[k + 2], dt, gamma)
        k += 2
    if k < n - 1:  # odd number of intervals: the last one alone
        a, m, b = piv[n - 3], piv[n - 2], piv[n - 1]
        if b - m == 1:
            s += exact_trapezoid(r, m, b, dt, gamma)
        else:
            s += _last_interval(wr(r, a, dt, gamma), wr(r, m, dt, gamma), wr(r, b, dt, gamma),
                                m - a, b - m, dt)
    return s


@jit
def judge(r, i, j, t, dt, gamma, mode):
    """Adaptive: (kind, value) of [i, j] at tolerance t: 0, a leaf (j - i <= 4, the exact trapezoid);
    1, accepted (:func:`_accept` of ``mode``: 0 fine, 1 coarse, 2 richardson); 2, split."""
    if j - i <= 4:
        return 0, exact_trapezoid(r, i, j, dt, gamma)
    s1, s2 = panel(r, i, j, dt, gamma)
    if abs(s2 - s1) > 15.0 * t or t == 0.0:
        return 2, 0.0
    return 1, _accept(s1, s2, mode)


@jit
def emit(i, j, kind, record, piv, n):
    """Adaptive: the pivots a finished [i, j] adds: i+1..j (a leaf), or c1, c, c2, j (accepted)."""
    if kind == 0:
        if record:
            for k in range(i + 1, j + 1):
                piv[n + k - i - 1] = k
        return n + j - i
    if record:
        c = (i + j) // 2
        piv[n] = (i + c) // 2
        piv[n + 1] = c
        piv[n + 2] = (c + j) // 2
        piv[n + 3] = j
    return n + 4


@jit
def panel(r, i, j, dt, gamma):
    """(S1, S2) on [i, j] (j - i > 4): S1 = S(i, c, j), S2 = S(i, c1, c) + S(c, c2, j)."""
    c = (i + j) // 2
    c1 = (i + c) // 2
    c2 = (c + j) // 2
    xi = wr(r, i, dt, gamma)
    xc = wr(r, c, dt, gamma)
    xj = wr(r, j, dt, gamma)
    x1 = wr(r, c1, dt, gamma)
    x2 = wr(r, c2, dt, gamma)
    s1 = simp(xi, xc, xj, c - i, j - c, dt)
    s2 = simp(xi, x1, xc, c1 - i, c - c1, dt) + simp(xc, x2, xj, c2 - c, j - c2, dt)
    return s1, s2


@jit
def _accept(s1, s2, mode):
    """The value of an accepted interval: S2 (fine), S1 (coarse) or S2 + (S2 - S1)/15 (richardson)."""
    if mode == 0:
        return s2
    if mode == 1:
        return s1
    return s2 + (s2 - s1) / 15.0


@jit
def split(r, i, j, t, dt, gamma):
    """Adaptive: the test on [i, j] (j - i > 4) at tolerance t."""
    s1, s2 = panel(r, i, j, dt, gamma)
    return abs(s2 - s1) > 15.0 * t or t == 0.0


def points(i, j):
    """Adaptive: the indices [i, j]'s test observes beyond its ends, or None for a leaf (j - i <= 4)."""
    if j - i <= 4:
        return None
    c = (i + j) // 2
    return [(i + c) // 2, c, (c + j) // 2]


@jit
def accepted(r, i, j, dt, gamma, mode):
    """Adaptive: the value of an accepted interval (j - i > 4), ``mode`` an index in ACCEPT_MODES."""
    s1, s2 = panel(r, i, j, dt, gamma)
    return _accept(s1, s2, mode)


def node_points(i, j):
    """Global: the indices evaluating node [i, j] observes beyond its ends and midpoint."""
    c = (i + j) // 2
    if j - i <= 4:
        return [k for k in range(i + 1, j) if k != c]
    return [(i + c) // 2, (c + j) // 2]


def root_points(L):
    """Global: the root's midpoint, observed before the root is evaluated (besides 0 and L-1)."""
    return [(L - 1) // 2] if L >= 3 else []


@jit
def uniform_core(r, h, dt, gamma):
    """Uniform(h) on one trajectory: (value, n_points)."""
    piv = uniform_pivots(r.shape[0], h)
    return composite(r, piv, piv.shape[0], dt, gamma), piv.shape[0]


@jit
def node(r, i, j, dt, gamma, record, piv, n):
    """Global adaptive: evaluate node [i, j] (its ends and midpoint observed).

    ``j - i <= 4``: observe its remaining samples (into piv[n:] when record), exact;
    else observe the quarter points: (S2, |S2 - S1| / 15, False)."""
    m = j - i
    if m <= 4:
        if record:
            c = (i + j) // 2
            for k in range(i + 1, j):
                if k != c:
                    piv[n] = k
                    n += 1
        return exact_trapezoid(r, i, j, dt, gamma), 0.0, True
    c = (i + j) // 2
    c1 = (i + c) // 2
    c2 = (c + j) // 2
    if record:
        piv[n] = c1
        piv[n + 1] = c2
    s1, s2 = panel(r, i, j, dt, gamma)
    return s2, abs(s2 - s1) / 15.0, False


@jit
def node_cost(m):
    """Points that evaluating a node of length m observes (its ends and midpoint are observed)."""
    if m <= 2:
        return 0
    if m == 3:
        return 1
    return 2


@jit
def coarse(r, i, j, dt, gamma):
    """A node's value from its ends and midpoint: S1 = S(i, c, j) (the trapezoid when j - i < 2)."""
    if j - i >= 2:
        c = (i + j) // 2
        return simp(wr(r, i, dt, gamma), wr(r, c, dt, gamma), wr(r, j, dt, gamma), c - i, j - c, dt)
    return (j - i) * dt * (wr(r, i, dt, gamma) + wr(r, j, dt, gamma)) / 2


# -- the Rule's Python-level kernels (arguments already validated) -------------------------------

def uniform(r, h, dt, gamma):
    pivots = uniform_pivots(r.shape[0], h)
    return float(composite(r, pivots, pivots.shape[0], dt, gamma)), pivots
