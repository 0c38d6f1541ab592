"""Tests of the Simpson rule, global adaptive, the causal sampler and fixed schedules.

Each compiled method is compared with a slow, obvious pure-Python reference
below (same expressions in the same order, so results are bitwise equal),
with closed forms (fitted convergence orders) and with scipy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp


from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.testing.reference import (adaptive_simpson, causal_ref, composite_simpson, global_ref,
                                      signals, uniform_pivots)

EPS = np.finfo(np.float64).eps
LENGTHS = (1, 2, 3, 4, 5, 6, 7, 9, 17, 100, 1000)
SETTINGS = [(1.0, 1.0), (0.01, 1.0), (3.0, 0.999), (1.0, 0.9)]


def _check_pivots(res, L):
    p = res.pivots
    assert p.dtype == np.int64
    assert res.n_points == len(p) <= L
    assert p[0] == 0 and p[-1] == L - 1
    assert np.all(np.diff(p) > 0)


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
            assert V[k].tolist() == [s.value for s in singles] and N[k].tolist() == [s.n_points for s in singles]


# -- global adaptive --------------------------------------------------------------------------

@pytest.mark.parametrize("L", LENGTHS)
def test_global_adaptive_matches_reference_exactly(L):
    rng = np.random.default_rng(50 + L)
    for name, r in signals(rng, L).items():
        for dt, gamma in SETTINGS[:3]:
            for rule in ("trapezoid", "simpson"):
                for tol, mp in [(None, 3), (None, 4), (None, 7), (None, 40), (None, 10**6), (1e-3, None),
                                (0.5, 20), (0.0, None), (math.inf, 5)]:
                    res = q.global_adaptive(r, tol=tol, max_points=mp, dt=dt, gamma=gamma, rule=rule)
                    value, pivots = global_ref(r, tol, mp, dt, gamma, rule)
                    ctx = (name, dt, gamma, rule, tol, mp)
                    assert res.value == value, ctx
                    assert res.pivots.tolist() == pivots, ctx
                    _check_pivots(res, L)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 300), elements=st.floats(-1e3, 1e3)),
       st.integers(3, 400), st.sampled_from(["trapezoid", "simpson"]))
def test_prop_global_adaptive_never_exceeds_max_points(r, mp, rule):
    res = q.global_adaptive(r, max_points=mp, rule=rule)
    _check_pivots(res, len(r))
    assert res.n_points <= mp
    if rule == "trapezoid":
        assert res.n_points == min(mp, len(r))  # one point per evaluation: the budget is used exactly
    else:
        assert res.n_points >= min(mp, len(r)) - 1
    v, n = q.global_adaptive_many([r, r[: len(r) // 2 + 1]], max_points=mp, rule=rule)
    assert (v[0], n[0]) == (res.value, res.n_points)


def test_global_adaptive_full_budget_and_zero_tol_give_the_ground_truth():
    rng = np.random.default_rng(8)
    for L in (1, 2, 5, 64, 1001):
        r = rng.normal(size=L)
        G = q.full(r)
        bound = 4 * L * EPS * np.abs(r).sum() + 1e-300
        for rule in ("trapezoid", "simpson"):
            for kw in ({"max_points": max(L, 3)}, {"max_points": 10 * L + 3}, {"tol": 0.0}):
                res = q.global_adaptive(r, rule=rule, **kw)
                assert res.n_points == L and abs(res.value - G) <= bound, (L, rule, kw)


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 3000), st.floats(0, 1), st.integers(-20, 20), st.sampled_from(["trapezoid", "simpson"]))
def test_prop_global_adaptive_is_exact_on_piecewise_linear_signals(L, u, slope, rule):
    # One kink at a grid index k: every node containing k inside has a nonzero error estimate
    # (three points of the trapezoid's test are not collinear), so refinement closes in on k,
    # and the linear pieces are integrated exactly.  Integer data and dt = 1 keep the
    # trapezoid exact in binary; Simpson's 1/6 leaves a rounding error.
    x = np.arange(L, dtype=np.float64)
    k = int(u * (L - 1))
    r = 3.0 + slope * np.maximum(x - k, 0.0)
    res = q.global_adaptive(r, tol=1e-9, max_points=L, rule=rule)
    if rule == "trapezoid":
        assert res.value == q.full(r)
    else:
        assert res.value == pytest.approx(q.full(r), rel=1e-13, abs=1e-12)
    assert res.n_points <= 5 + 6 * math.ceil(math.log2(L))  # refines only around the kink


def test_global_adaptive_with_several_kinks_and_a_full_budget_is_exact():
    x = np.arange(4001, dtype=np.float64)
    r = 1.0 + 2 * np.maximum(x - 1234, 0) - 5 * np.maximum(x - 2900, 0) + 3 * np.maximum(x - 3333, 0)
    for rule in ("trapezoid", "simpson"):
        res = q.global_adaptive(r, tol=1e-9, max_points=4001, rule=rule)
        assert res.value == pytest.approx(q.full(r), rel=1e-14) and res.n_points < 200, rule
    # Several kinks inside one node can cancel in an error estimate (S1 == S2 by coincidence):
    # then only observing everything is sure to be exact.
    r = 3.0 + np.maximum(x[:65] - 5, 0) + np.maximum(x[:65] - 7, 0)
    assert q.global_adaptive(r, tol=1e-9, rule="simpson").value != q.full(r)
    assert q.global_adaptive(r, max_points=65, rule="simpson").value == pytest.approx(q.full(r), rel=1e-15)
    assert q.global_adaptive(r, max_points=9.0).pivots.tolist() == q.global_adaptive(r, max_points=9).pivots.tolist()


def test_global_adaptive_beats_uniform_at_equal_points_on_a_jump():
    L = 50001
    t = np.arange(L) / (L - 1)
    r = np.sin(3 * t) + (t > 0.3137)
    G = q.full(r)
    for rule in ("trapezoid", "simpson"):
        g = q.global_adaptive(r, max_points=101, rule=rule)
        u = q.uniform(r, 500, rule=rule)
        assert g.n_points <= u.n_points
        assert abs(g.value - G) < 0.1 * abs(u.value - G), rule


# -- causal -------------------------------------------------------------------------------------

@pytest.mark.parametrize("L", LENGTHS)
def test_causal_matches_reference_exactly(L):
    rng = np.random.default_rng(70 + L)
    for name, r in signals(rng, L).items():
        for dt, gamma in SETTINGS:
            for rule in ("trapezoid", "simpson"):
                for tol, ms in [(0.0, 1), (1e-6, 1), (1e-2, 1), (1.0, 1), (1e3, 1), (math.inf, 1), (0.0, 3),
                                (1e-2, 7)]:
                    res = q.causal(r, tol, dt=dt, gamma=gamma, rule=rule, min_step=ms)
                    value, pivots = causal_ref(r, tol, dt, gamma, rule, ms)
                    ctx = (name, dt, gamma, rule, tol, ms)
                    assert res.value == value, ctx
                    assert res.pivots.tolist() == pivots, ctx
                    _check_pivots(res, L)


@settings(max_examples=80, deadline=None)
@given(hnp.arrays(np.float64, st.integers(2, 400), elements=st.floats(-100, 100)),
       st.floats(0, 1), st.floats(1e-6, 1e3), st.integers(0, 2**32 - 1), st.sampled_from(["trapezoid", "simpson"]))
def test_prop_causal_pivots_before_t_ignore_the_future(r, u, tol, seed, rule):
    L = len(r)
    t = int(u * (L - 1))
    changed = r.copy()
    changed[t + 1:] = np.random.default_rng(seed).normal(scale=50, size=L - t - 1)
    a = q.causal(r, tol, rule=rule).pivots
    b = q.causal(changed, tol, rule=rule).pivots
    assert a[a <= t].tolist() == b[b <= t].tolist()
    # Even the first observation after t is decided before it is read.
    assert a[a > t][:1].tolist() == b[b > t][:1].tolist()


def test_causal_zero_tol_is_the_ground_truth_and_smooth_signals_grow_the_step():
    rng = np.random.default_rng(9)
    r = rng.normal(size=777)
    res = q.causal(r, 0.0, dt=0.3, gamma=0.9)
    assert res.n_points == 777 and res.value == q.full(r, dt=0.3, gamma=0.9)
    L = 50001
    smooth = np.sin(np.arange(L) / L * 6.0) + 1.0
    noise = rng.normal(size=10_001)
    assert q.causal(noise, 1e-3).n_points > 9000  # noise looks like curvature everywhere
    for ms in (2, 10, 333):
        assert q.causal(noise, 1e-3, min_step=ms).n_points <= math.ceil(10_000 / ms) + 1
    G = q.full(smooth)  # ~5e4
    for rule in ("trapezoid", "simpson"):
        n_prev = 0
        for tol in (1.0, 0.1):
            c = q.causal(smooth, tol, rule=rule)
            assert n_prev < c.n_points < L / 20
            assert abs(c.value - G) <= 2 * tol, (rule, tol)  # errors per step add up to ~tol at most
            n_prev = c.n_points


@settings(max_examples=80, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 300), elements=st.floats(-1e3, 1e3)),
       st.one_of(st.just(0.0), st.floats(0, 1e4)), st.integers(1, 400), st.integers(3, 400),
       st.sampled_from([(1.0, 1.0), (0.01, 1.0), (2.5, 0.5)]))
def test_prop_every_method_observes_valid_pivots_and_many_equals_single(r, tol, h, mp, setting):
    dt, gamma = setting
    L = len(r)
    trajs = [r, r[: L // 2 + 1]]
    for rule in ("trapezoid", "simpson"):
        calls = [
            (lambda x: q.uniform(x, h, dt=dt, gamma=gamma, rule=rule),
             lambda: q.uniform_many(trajs, h, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.adaptive(x, tol, dt=dt, gamma=gamma, rule=rule),
             lambda: q.adaptive_many(trajs, tol, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.global_adaptive(x, tol=tol, max_points=mp, dt=dt, gamma=gamma, rule=rule),
             lambda: q.global_adaptive_many(trajs, tol=tol, max_points=mp, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.causal(x, tol, dt=dt, gamma=gamma, rule=rule),
             lambda: q.causal_many(trajs, tol, dt=dt, gamma=gamma, rule=rule)),
        ]
        for single, many in calls:
            res = [single(x) for x in trajs]
            for x, one in zip(trajs, res):
                _check_pivots(one, len(x))
            v, n = many()
            assert v.tolist() == [x.value for x in res] and n.tolist() == [x.n_points for x in res]


# -- fixed schedules ----------------------------------------------------------------------------

def test_fixed_clips_to_each_trajectory_and_matches_numpy():
    rng = np.random.default_rng(11)
    sched = np.array([0, 3, 10, 50, 200, 999, 1000, 5000])
    trajs = [rng.normal(size=L) for L in (1, 2, 4, 11, 51, 1000, 1001, 6000)]
    for r in trajs:
        L = len(r)
        res = q.fixed(r, sched, dt=0.5, gamma=0.99)
        expected = sorted({0, L - 1} | {int(p) for p in sched if p < L - 1})
        assert res.pivots.tolist() == expected
        p = res.pivots
        np.testing.assert_allclose(res.value, np.trapezoid(0.99 ** (p * 0.5) * r[p], x=p * 0.5), rtol=1e-12,
                                   atol=1e-12)
        s = q.fixed(r, sched, rule="simpson")
        assert s.value == composite_simpson(r, expected, 1.0, 1.0)
    for parallel in (False, True):
        for rule in ("trapezoid", "simpson"):
            v, n = q.fixed_many(trajs, sched, dt=0.5, gamma=0.99, rule=rule, parallel=parallel)
            singles = [q.fixed(r, sched, dt=0.5, gamma=0.99, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]
    r = rng.normal(size=300)
    assert q.fixed(r, np.arange(300)).value == q.full(r)
    assert q.fixed(r, []).pivots.tolist() == [0, 299]
    assert q.fixed(r, q.uniform(r, 7).pivots).value == q.uniform(r, 7).value


@pytest.mark.parametrize("parallel", [False, True])
def test_global_and_causal_many_equal_single(parallel):
    rng = np.random.default_rng(12)
    trajs = [np.cumsum(rng.normal(size=L)).astype(np.float32) for L in (1, 2, 3, 5, 17, 1000, 4097)]
    for source in (trajs, TrajectorySet.from_list(trajs, dtype=np.float32)):
        for rule in ("trapezoid", "simpson"):
            v, n = q.global_adaptive_many(source, tol=1e-2, max_points=60, dt=0.1, rule=rule, parallel=parallel)
            singles = [q.global_adaptive(r, tol=1e-2, max_points=60, dt=0.1, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]
            v, n = q.causal_many(source, 0.1, dt=0.1, gamma=0.95, rule=rule, parallel=parallel)
            singles = [q.causal(r, 0.1, dt=0.1, gamma=0.95, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]


# -- bad inputs ---------------------------------------------------------------------------------

GOOD = np.arange(5.0)
BAD_CALLS = [
    (lambda: q.global_adaptive(GOOD), r"needs tol or max_points"),
    (lambda: q.global_adaptive_many([GOOD]), r"needs tol or max_points"),
    (lambda: q.global_adaptive(GOOD, max_points=1), r"max_points must be an integer >= 2 for rule 'trapezoid', got 1"),
    (lambda: q.global_adaptive(GOOD, max_points=2, rule="simpson"),
     r"max_points must be an integer >= 3 for rule 'simpson', got 2"),
    (lambda: q.global_adaptive(GOOD, max_points=4.5),
     r"max_points must be an integer >= 2 for rule 'trapezoid', got 4.5"),
    (lambda: q.global_adaptive(GOOD, max_points="4"), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, max_points=float("nan")), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, max_points=True), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, tol=-1.0), r"tol must be a number >= 0"),
    (lambda: q.global_adaptive(GOOD, tol=float("nan")), r"tol must be a number >= 0"),
    (lambda: q.global_adaptive(GOOD, tol=1.0, rule="xyz"), r"unknown rule 'xyz'"),
    (lambda: q.global_adaptive(np.array([1.0, np.nan]), tol=1.0), r"rewards must be finite"),
    (lambda: q.global_adaptive(GOOD, tol=1.0, dt=0.0), r"dt must be a positive finite number"),
    (lambda: q.causal(GOOD, -1.0), r"tol must be a number >= 0"),
    (lambda: q.causal(GOOD, None), r"tol must be a number >= 0"),
    (lambda: q.causal(GOOD, 1.0, gamma=2.0), r"gamma must be in \(0, 1\]"),
    (lambda: q.causal_many([GOOD, np.zeros(0)], 1.0), r"trajectories\[1\] is empty"),
    (lambda: q.causal(np.zeros((2, 2)), 1.0), r"rewards must be 1-D"),
    (lambda: q.causal(GOOD, 1.0, min_step=0), r"min_step must be an integer >= 1, got 0"),
    (lambda: q.causal_many([GOOD], 1.0, min_step=2.5), r"min_step must be an integer >= 1, got 2.5"),
    (lambda: q.fixed(GOOD, [3, 1]), r"pivots must be strictly increasing, got 3 then 1 at index 1"),
    (lambda: q.fixed(GOOD, [1, 1]), r"pivots must be strictly increasing"),
    (lambda: q.fixed(GOOD, [-1, 2]), r"pivots must be >= 0, got -1"),
    (lambda: q.fixed(GOOD, [0.5, 2.0]), r"pivots must be integers"),
    (lambda: q.fixed(GOOD, [[1, 2]]), r"pivots must be a 1-D array"),
    (lambda: q.fixed_many([GOOD], [2, 1]), r"pivots must be strictly increasing"),
    (lambda: q.fixed(GOOD, [1], rule="nope"), r"unknown rule 'nope'"),
    (lambda: q.uniform(GOOD, 0, rule="simpson"), r"h must be an integer >= 1, got 0"),
    (lambda: q.adaptive(GOOD, 1.0, rule="simpson", accept="xyz"),
     r"unknown accept mode 'xyz' for rule 'simpson' \(valid: 'fine', 'coarse', 'richardson'\)"),
]


@pytest.mark.parametrize("call,match", BAD_CALLS, ids=[m for _, m in BAD_CALLS])
def test_bad_input_raises_invalid_argument(call, match):
    with pytest.raises(InvalidArgument, match=match):
        call()
