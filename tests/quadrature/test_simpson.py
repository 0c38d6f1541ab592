"""The Simpson rule (uniform and adaptive) against its slow reference, closed forms and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.testing.reference import LENGTHS, SETTINGS, adaptive_simpson, composite_simpson, signals, uniform_pivots

EPS = np.finfo(np.float64).eps


# -- Simpson ------------------------------------------------------------------------------------

CLOSED_FORMS = {
    "exp": (np.exp, lambda T: math.exp(T) - 1, 3.0),
    "sin": (np.sin, lambda T: 1 - math.cos(T), 4.0),
    "quartic": (lambda t: t**4 - t, lambda T: T**5 / 5 - T**2 / 2, 2.0),
}


@pytest.mark.parametrize("name", sorted(CLOSED_FORMS))
@pytest.mark.parametrize("L", [2**12 + 1, 3 * 2**11 + 17])  # an even, then an odd number of intervals
def test_uniform_simpson_converges_at_order_four(name, L):
    f, exact, T = CLOSED_FORMS[name]
    dt = T / (L - 1)
    r = f(np.arange(L) * dt)
    hs = np.array([8, 16, 32, 64])
    res = [q.uniform(r, int(h), dt=dt, rule="simpson") for h in hs]
    assert all(x.pivots[-1] - x.pivots[-2] > 1 for x in res)  # no unit last interval: pure Simpson
    errors = np.array([abs(x.value - exact(T)) for x in res])
    order = np.polyfit(np.log(hs * dt), np.log(errors), 1)[0]
    # Composite Simpson: error = -(T/180) f''''(xi) h^4 + O(h^6).  With an odd number of intervals
    # Cartwright's last interval adds an O(h^4) term of another constant, present for some h and
    # not others (which h give an odd count varies), bending the fit a little: measured 3.81-3.86.
    lo = 3.95 if (L - 1) % 128 == 0 else 3.6
    assert lo < order < 4.2, (order, errors)


def test_uniform_simpson_is_exact_on_cubics_and_matches_scipy():
    L = 4097
    x = np.arange(L, dtype=np.float64)
    r = 2 * x**3 - x**2 + 3
    exact = (L - 1) ** 4 / 2 - (L - 1) ** 3 / 3 + 3 * (L - 1)
    for h in (2, 8, 64, 512):  # equal halves: Simpson integrates cubics exactly
        assert q.uniform(r, h, rule="simpson").value == pytest.approx(exact, rel=1e-13)
    rng = np.random.default_rng(5)
    for L in (3, 4, 5, 17, 1000, 1001):
        r = rng.normal(size=L)
        for dt, gamma in [(1.0, 1.0), (0.05, 0.97)]:
            for h in (2, 3, 10, 64):
                res = q.uniform(r, h, dt=dt, gamma=gamma, rule="simpson")
                p = res.pivots
                assert p.tolist() == q.uniform(r, h).pivots.tolist()  # same cost as the trapezoid
                if len(p) > 2 and p[-1] - p[-2] == 1:
                    continue  # documented: a unit last interval is the trapezoid, not Cartwright's
                expected = scipy.integrate.simpson(gamma ** (p * dt) * r[p], x=p * dt)
                # Same formulas, different association: agree to a few ulps of the sum of |terms|.
                scale = dt * h * np.abs(r).sum() + 1e-300
                assert abs(res.value - expected) <= 100 * EPS * scale, (L, h)


@pytest.mark.parametrize("L", LENGTHS)
def test_simpson_matches_reference_exactly(L):
    rng = np.random.default_rng(L)
    for name, r in signals(rng, L).items():
        for dt, gamma in SETTINGS:
            for h in (1, 2, 3, 5, 16, 999, 5000):
                res = q.uniform(r, h, dt=dt, gamma=gamma, rule="simpson")
                piv = uniform_pivots(L, h)
                assert res.value == composite_simpson(r, piv, dt, gamma), (name, h)
                assert res.pivots.tolist() == piv
            for tol in (0.0, 1e-9, 1e-3, 0.3, 10.0, math.inf):
                for accept in ("fine", "coarse", "richardson"):
                    res = q.adaptive(r, tol, dt=dt, gamma=gamma, rule="simpson", accept=accept)
                    value, pivots = adaptive_simpson(r, tol, dt, gamma, accept)
                    ctx = (name, dt, gamma, tol, accept)
                    assert res.value == value, ctx
                    assert res.pivots.tolist() == pivots, ctx
                    assert res.n_points == len(pivots)


def test_simpson_sees_every_point_gives_the_ground_truth():
    rng = np.random.default_rng(2)
    for L in (1, 2, 3, 6, 1001):
        r = rng.normal(size=L)
        G = q.full(r, dt=0.1)
        bound = 4 * L * EPS * 0.1 * np.abs(r).sum() + 1e-300  # summation order only
        assert abs(q.uniform(r, 1, dt=0.1, rule="simpson").value - G) <= bound
        res = q.adaptive(np.ones(L) if L > 3 else r, 0.0, rule="simpson")
        assert res.n_points == L
        assert abs(q.adaptive(r, 0.0, dt=0.1, rule="simpson").value - G) <= bound


@pytest.mark.parametrize("name", ["exp", "sin"])
def test_adaptive_simpson_error_follows_n_to_the_minus_four(name):
    f, exact, T = CLOSED_FORMS[name]
    L = 2**16 + 1
    dt = T / (L - 1)
    r = f(np.arange(L) * dt)
    tols = 10.0 ** -np.arange(4, 11)
    res = [q.adaptive(r, tol, dt=dt, rule="simpson") for tol in tols]
    n = np.array([x.n_points for x in res])
    err = np.array([abs(x.value - exact(T)) for x in res])
    assert np.all(np.diff(n) > 0)
    assert np.all(err <= 2 * tols), (err, tols)  # the 15 tol test bounds S2's error by ~tol
    order = np.polyfit(np.log(n), np.log(err), 1)[0]
    assert -4.6 < order < -3.4, (order, n, err)


@pytest.mark.parametrize("parallel", [False, True])
def test_simpson_many_equal_single(parallel):
    rng = np.random.default_rng(3)
    trajs = [np.cumsum(rng.normal(size=L)) for L in (1, 2, 3, 5, 17, 1000, 4097)]
    for source in (trajs, TrajectorySet.from_list(trajs)):
        v, n = q.uniform_many(source, 7, dt=0.1, gamma=0.9, rule="simpson", parallel=parallel)
        singles = [q.uniform(r, 7, dt=0.1, gamma=0.9, rule="simpson") for r in trajs]
        assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]
        tols = [0.0, 1e-3, 0.5]
        V, N = q.adaptive_many_tols(source, tols, rule="simpson", accept="richardson", parallel=parallel)
        for k, tol in enumerate(tols):
            singles = [q.adaptive(r, tol, rule="simpson", accept="richardson") for r in trajs]
            assert V[k].tolist() == [s.value for s in singles]
            assert N[k].tolist() == [s.n_points for s in singles]
