"""Tests of neighbour refinement (mcquad.quadrature.neighbour).

The compiled sampler is compared with a slow, obvious pure-Python reference of
the same algorithm (a sorted list of pivots, every indicator recomputed at
every step, the same expressions), with polynomials it must integrate exactly
against G, with smooth analytic signals, and with the existing fixed-schedule
rules on the pivots it chose.
"""

from __future__ import annotations

import numpy as np
import pytest

from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.testing.reference import neighbour_ref, signals

LENGTHS = (1, 2, 3, 4, 5, 6, 7, 9, 17, 100, 1000)
SETTINGS = [(1.0, 1.0), (0.01, 1.0), (3.0, 0.999), (1.0, 0.9)]


# -- against the reference -----------------------------------------------------------------------

@pytest.mark.parametrize("L", LENGTHS)
@pytest.mark.parametrize("dt,gamma", SETTINGS)
def test_matches_reference(L, dt, gamma):
    rng = np.random.default_rng(L)
    for name, r in signals(rng, L).items():
        for mp in (2, 3, 4, 5, 9, 33, L + 5):
            res = q.neighbour(r, max_points=mp, dt=dt, gamma=gamma)
            value, piv = neighbour_ref(r, max_points=mp, dt=dt, gamma=gamma)
            assert res.pivots.tolist() == piv, (name, mp)
            assert res.value == pytest.approx(value, rel=1e-12, abs=1e-12 * dt), (name, mp)


@pytest.mark.parametrize("rule", ["trapezoid", "simpson"])
def test_rules_match_reference_and_fixed_schedule(rule):
    rng = np.random.default_rng(5)
    for L in (2, 3, 5, 17, 500):
        for r in signals(rng, L).values():
            for mp in (2, 3, 6, 40):
                res = q.neighbour(r, max_points=mp, rule=rule, dt=0.5, gamma=0.99)
                value, piv = neighbour_ref(r, max_points=mp, rule=rule, dt=0.5, gamma=0.99)
                assert res.pivots.tolist() == piv
                assert res.value == pytest.approx(value, rel=1e-12, abs=1e-12)
                # the pivots do not depend on the rule; the value is the rule over them
                cubic = q.neighbour(r, max_points=mp, dt=0.5, gamma=0.99)
                assert res.pivots.tolist() == cubic.pivots.tolist()
                fixed = q.fixed(r, res.pivots, rule=rule, dt=0.5, gamma=0.99).value
                assert res.value == fixed  # the registered rule itself, over the same pivots


def test_tolerance_matches_reference_and_stops_earlier_for_larger_tol():
    rng = np.random.default_rng(2)
    r = signals(rng, 3000)["smooth"]
    counts = []
    for tol in (1e1, 1e-1, 1e-3, 1e-5):
        res = q.neighbour(r, tol=tol)
        value, piv = neighbour_ref(r, tol=tol)
        assert res.pivots.tolist() == piv
        assert res.value == pytest.approx(value, rel=1e-12)
        counts.append(res.n_points)
        both = q.neighbour(r, tol=tol, max_points=res.n_points - 1)
        assert both.n_points == res.n_points - 1  # the budget binds first
    assert counts == sorted(counts) and counts[0] < counts[-1]


# -- exactness and convergence -------------------------------------------------------------------

@pytest.mark.parametrize("dt", [1.0, 0.02])
def test_exact_for_cubic_rates_against_G(dt):
    """Λ is the trapezoid sum of the interpolating cubic: exact against G for cubic rates."""
    x = np.arange(2001.0)
    polys = {1: 3.0 - 0.002 * x, 2: (x - 700.0) ** 2 / 1e6, 3: ((x - 300.0) / 1000) ** 3 - (x / 2000) ** 2}
    for deg, r in polys.items():
        G = q.full(r, dt=dt)
        for mp in range(max(deg + 1, 2), 40):
            res = q.neighbour(r, max_points=mp, dt=dt)
            assert res.value == pytest.approx(G, rel=1e-11, abs=1e-11), (deg, mp)
    quartic = ((x - 1000.0) / 1000) ** 4
    assert q.neighbour(quartic, max_points=30).value != pytest.approx(q.full(quartic), rel=1e-11)


@pytest.mark.parametrize("f", [np.sin, np.exp, lambda t: 1.0 / (1.0 + t * t)])
def test_converges_to_G_on_smooth_signals(f):
    r = f(np.linspace(0.0, 3.0, 20001))
    G = q.full(r)
    errs = [abs(q.neighbour(r, max_points=n).value - G) for n in (9, 33, 129)]
    assert errs[0] < 1e-3 * abs(G)
    assert errs[1] < errs[0] / 20 and errs[2] < errs[1] / 20  # high order: 4x the points, > 20x smaller
    # better than the uniform trapezoid on as many points (sin, exp: > 600x; this Runge-like one: 5x)
    assert errs[1] < abs(q.uniform(r, (len(r) - 1) // 32).value - G) / 4


def test_every_sample_observed_without_limit():
    rng = np.random.default_rng(3)
    for name, r in signals(rng, 300).items():
        res = q.neighbour(r, max_points=10_000)
        assert res.pivots.tolist() == list(range(300)), name
        assert res.value == pytest.approx(q.full(r), rel=1e-12, abs=1e-12)
        assert q.neighbour(r, tol=0.0).n_points == 300


# -- accounting ----------------------------------------------------------------------------------

def test_reads_only_the_pivots():
    """Changing every unobserved sample changes nothing: each index read is a pivot (charged)."""
    rng = np.random.default_rng(4)
    r = signals(rng, 5000)["smooth"]
    for mp in (2, 3, 7, 64, 300):
        for rule in ("cubic", "trapezoid", "simpson"):
            res = q.neighbour(r, max_points=mp, rule=rule)
            other = np.full_like(r, 1e9)
            other[res.pivots] = r[res.pivots]
            again = q.neighbour(other, max_points=mp, rule=rule)
            assert again.value == res.value and again.pivots.tolist() == res.pivots.tolist()


@pytest.mark.parametrize("L", LENGTHS)
def test_point_accounting(L):
    rng = np.random.default_rng(L + 1)
    for r in signals(rng, L).values():
        for mp in (2, 3, 4, 10, 100, 10_000):
            res = q.neighbour(r, max_points=mp)
            p = res.pivots
            assert res.n_points == len(p) == min(mp, L)
            assert p[0] == 0 and p[-1] == L - 1
            assert np.all(np.diff(p) > 0)


def test_short_trajectories():
    assert q.neighbour([2.0], max_points=5).value == 0.0
    assert q.neighbour([2.0], max_points=5).pivots.tolist() == [0]
    res = q.neighbour([1.0, 3.0], max_points=2, dt=0.5)
    assert (res.value, res.pivots.tolist()) == (1.0, [0, 1])
    r = [1.0, 5.0, 2.0]
    two = q.neighbour(r, max_points=2)
    assert (two.value, two.pivots.tolist()) == (3.0, [0, 2])  # the trapezoid over the ends
    three = q.neighbour(r, max_points=3)
    assert three.pivots.tolist() == [0, 1, 2] and three.value == q.full(r)


# -- batch form ----------------------------------------------------------------------------------

@pytest.mark.parametrize("parallel", [False, True])
def test_many_equals_single(parallel):
    rng = np.random.default_rng(6)
    trajs = [signals(rng, L)[k] for L in (1, 2, 3, 50, 999) for k in ("smooth", "noise", "float32")]
    for kw in ({"max_points": 17}, {"tol": 1e-2}, {"tol": 1e-2, "max_points": 9, "rule": "simpson"},
               {"max_points": 5, "rule": "trapezoid", "dt": 0.1, "gamma": 0.95}):
        values, counts = q.neighbour_many(trajs, parallel=parallel, **kw)
        single = [q.neighbour(r, **kw) for r in trajs]
        assert values.tolist() == [s.value for s in single]
        assert counts.tolist() == [s.n_points for s in single]
    ts = TrajectorySet.from_list(trajs[:6], dtype=np.float64)
    values, counts = q.neighbour_many(ts, max_points=7, parallel=parallel)
    assert values.tolist() == [q.neighbour(np.asarray(r, np.float64), max_points=7).value for r in trajs[:6]]


def test_bad_arguments_are_one_clear_error():
    r = np.ones(10)
    cases = [({"max_points": 1}, "max_points"), ({"max_points": 2.5}, "max_points"),
             ({"max_points": True}, "max_points"), ({}, "tol or max_points"), ({"tol": -1.0}, "tol"),
             ({"max_points": 5, "rule": "bogus"}, "rule"), ({"max_points": 5, "dt": 0.0}, "dt"),
             ({"max_points": 5, "gamma": 1.5}, "gamma")]
    for kw, word in cases:
        with pytest.raises(InvalidArgument, match=word):
            q.neighbour(r, **kw)
        with pytest.raises(InvalidArgument, match=word):
            q.neighbour_many([r], **kw)
    with pytest.raises(InvalidArgument, match="finite"):
        q.neighbour([1.0, np.nan, 2.0], max_points=3)
    assert q.neighbour(r, max_points=4.0).n_points == 4


@pytest.mark.parametrize("rule", ["cubic", "trapezoid", "simpson"])
@pytest.mark.parametrize("kw", [dict(max_points=17), dict(max_points=65, tol=0.5), dict(tol=2.0),
                                dict(max_points=3)])
def test_lazy_source_reads_only_the_points_charged(rule, kw):
    """Against a CallbackSource: the array path's values and counts bitwise, and one evaluation per
    point charged (each new point of a round read once, in one request for all trajectories)."""
    rng = np.random.default_rng(5)
    trajs = [np.cumsum(rng.normal(size=L)) for L in (1, 2, 3, 5, 50, 400, 1000)]
    calls = []

    def fn(t, i):
        calls.append(len(t))
        return np.array([trajs[a][b] for a, b in zip(t, i)])

    src = q.CallbackSource(np.array([len(t) for t in trajs]), fn)
    want_v, want_n = q.neighbour_many(trajs, rule=rule, **kw)
    got_v, got_n = q.neighbour_many(src, rule=rule, **kw)
    np.testing.assert_array_equal(got_v, want_v)
    np.testing.assert_array_equal(got_n, want_n)
    assert src.n_evaluations == sum(calls) == want_n.sum()
    assert len(calls) <= want_n.max() - 1  # one request per round, the first round three points
