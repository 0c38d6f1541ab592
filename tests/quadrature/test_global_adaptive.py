"""Global adaptive quadrature against its slow reference (heapq), budgets and exact cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mcquad import quadrature as q
from mcquad.testing.reference import LENGTHS, SETTINGS, check_pivots, global_ref, signals

EPS = np.finfo(np.float64).eps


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
                    check_pivots(res, L)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 300), elements=st.floats(-1e3, 1e3)),
       st.integers(3, 400), st.sampled_from(["trapezoid", "simpson"]))
def test_prop_global_adaptive_never_exceeds_max_points(r, mp, rule):
    res = q.global_adaptive(r, max_points=mp, rule=rule)
    check_pivots(res, len(r))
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
    as_float = q.global_adaptive(r, max_points=9.0).pivots.tolist()
    assert as_float == q.global_adaptive(r, max_points=9).pivots.tolist()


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
